//! The fixed-step scheme: classical fourth-order Runge–Kutta (the paper's "classical explicit
//! Runge–Kutta method"), made stable for every valid preset by choosing the internal rate from
//! the model's fastest eigenvalue (see [`super::stability`]).
//!
//! Real-time contract: [`rk4_step`] never allocates or panics.

use super::arith::mul_add;
use super::dynamics::{derivative_with, Controls, Plant, State, N_STATE};

#[inline(always)]
fn axpy<const FUSED: bool>(z: &State, h: f64, k: &State) -> State {
    let mut out = *z;
    for n in 0..N_STATE {
        out[n] = mul_add::<FUSED>(h, k[n], z[n]);
    }
    out
}

/// One RK4 step of length `h_s` from state `z` at time t, with the voltage at t, t + h/2 and
/// t + h. Returns the new state and dq/dt at time t (from the first stage). `FUSED` chooses
/// fused multiply-adds ([`mul_add`]): `false` except in code compiled for FMA.
#[inline(always)]
pub fn rk4_step<const FUSED: bool>(
    plant: &Plant,
    controls: &Controls,
    z: &State,
    u_start: f64,
    u_mid: f64,
    u_end: f64,
    h_s: f64,
) -> (State, f64) {
    let (p, c) = (plant, controls);
    let (k1, q_dot) = derivative_with::<FUSED>(p, c, z, u_start);
    let (k2, _) = derivative_with::<FUSED>(p, c, &axpy::<FUSED>(z, 0.5 * h_s, &k1), u_mid);
    let (k3, _) = derivative_with::<FUSED>(p, c, &axpy::<FUSED>(z, 0.5 * h_s, &k2), u_mid);
    let (k4, _) = derivative_with::<FUSED>(p, c, &axpy::<FUSED>(z, h_s, &k3), u_end);
    let mut out = *z;
    let w = h_s / 6.0;
    for n in 0..N_STATE {
        let sum = mul_add::<FUSED>(2.0, k2[n] + k3[n], k1[n] + k4[n]);
        out[n] = mul_add::<FUSED>(w, sum, z[n]);
    }
    (out, q_dot)
}
