//! The fixed-step scheme: classical fourth-order Runge–Kutta (the paper's "classical explicit
//! Runge–Kutta method"), made stable for every valid preset by choosing the internal rate from
//! the model's fastest eigenvalue (see [`super::stability`]).
//!
//! Real-time contract: [`rk4_step`] never allocates or panics.

use super::dynamics::{derivative, Controls, Plant, State, N_STATE};

#[inline(always)]
fn axpy(z: &State, h: f64, k: &State) -> State {
    let mut out = *z;
    for n in 0..N_STATE {
        out[n] += h * k[n];
    }
    out
}

/// One RK4 step of length `h_s` from state `z` at time t, with the voltage at t, t + h/2 and
/// t + h. Returns the new state and dq/dt at time t (from the first stage).
#[inline(always)]
pub fn rk4_step(
    plant: &Plant,
    controls: &Controls,
    z: &State,
    u_start: f64,
    u_mid: f64,
    u_end: f64,
    h_s: f64,
) -> (State, f64) {
    let (k1, q_dot) = derivative(plant, controls, z, u_start);
    let (k2, _) = derivative(plant, controls, &axpy(z, 0.5 * h_s, &k1), u_mid);
    let (k3, _) = derivative(plant, controls, &axpy(z, 0.5 * h_s, &k2), u_mid);
    let (k4, _) = derivative(plant, controls, &axpy(z, h_s, &k3), u_end);
    let mut out = *z;
    let w = h_s / 6.0;
    for n in 0..N_STATE {
        out[n] += w * (k1[n] + 2.0 * (k2[n] + k3[n]) + k4[n]);
    }
    (out, q_dot)
}
