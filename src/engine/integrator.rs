//! The fixed-step scheme: classical fourth-order Runge–Kutta (the paper's "classical explicit
//! Runge–Kutta method"), made stable for every valid preset by choosing the internal rate from
//! the model's fastest eigenvalue (see [`super::stability`]).
//!
//! Real-time contract: [`rk4_step`] never allocates or panics.

use super::dynamics::{derivative_lanes, Controls, LaneConsts, Plant, State, N_STATE};
use super::lanes::Lane;

/// `z + h·k` over the first `N` state variables (the others are copied).
#[inline(always)]
fn axpy<L: Lane, const FUSED: bool, const N: usize>(
    z: &[L; N_STATE],
    h: f64,
    k: &[L; N_STATE],
) -> [L; N_STATE] {
    let mut out = *z;
    for n in 0..N {
        out[n] = L::mul_add::<FUSED>(L::splat(h), k[n], z[n]);
    }
    out
}

/// The states at which the RK4 step of length `h_s` from `z` (voltages `u_start`, `u_mid`
/// at its start and middle) evaluates its stages 2, 3 and 4 (the first is `z`), formed as
/// [`rk4_lanes`] forms them: what [`super::linear_step`] reads the stage currents off. Not for
/// the audio path's every step (a probe).
pub(crate) fn rk4_stage_states(
    plant: &Plant,
    controls: &Controls,
    kc: &LaneConsts<f64>,
    z: &State,
    u_start: f64,
    u_mid: f64,
    h_s: f64,
) -> [State; 3] {
    let rates = |z: &State, u: f64| derivative_lanes::<f64, false>(plant, controls, kc, z, u).0;
    let z2 = axpy::<f64, false, N_STATE>(z, 0.5 * h_s, &rates(z, u_start));
    let z3 = axpy::<f64, false, N_STATE>(z, 0.5 * h_s, &rates(&z2, u_mid));
    let z4 = axpy::<f64, false, N_STATE>(z, h_s, &rates(&z3, u_mid));
    [z2, z3, z4]
}

/// One RK4 step of length `h_s` from state `z` at time t, with the voltage at t, t + h/2 and
/// t + h. Returns the new state and dq/dt at time t (from the first stage). Portable
/// arithmetic (no fused multiply-add): the processor's own fused build is private to the
/// crate (see [`super::cpu`]).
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
    let kc = LaneConsts::cook(plant, controls);
    rk4_lanes::<f64, false>(plant, controls, &kc, z, u_start, u_mid, u_end, h_s)
}

/// [`rk4_step`] for every lane of `L` at once (one model and one set of controls, one state
/// and one drive voltage per lane), with the constants `kc` cooked from them
/// ([`LaneConsts::cook`]); each lane's result is the one-lane result bit for bit.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(crate) fn rk4_lanes<L: Lane, const FUSED: bool>(
    plant: &Plant,
    controls: &Controls,
    kc: &LaneConsts<L>,
    z: &[L; N_STATE],
    u_start: L,
    u_mid: L,
    u_end: L,
    h_s: f64,
) -> ([L; N_STATE], L) {
    // Only the state variables the configuration uses are updated: the others are 0 with a
    // derivative of exactly 0, which RK4 would leave at exactly 0.
    let (p, c) = (plant, controls);
    match plant.active_states {
        0..=6 => rk4_first::<L, FUSED, 6>(p, c, kc, z, u_start, u_mid, u_end, h_s),
        7 | 8 => rk4_first::<L, FUSED, 8>(p, c, kc, z, u_start, u_mid, u_end, h_s),
        _ => rk4_first::<L, FUSED, N_STATE>(p, c, kc, z, u_start, u_mid, u_end, h_s),
    }
}

/// [`rk4_lanes`] updating the first `N` state variables.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn rk4_first<L: Lane, const FUSED: bool, const N: usize>(
    plant: &Plant,
    controls: &Controls,
    kc: &LaneConsts<L>,
    z: &[L; N_STATE],
    u_start: L,
    u_mid: L,
    u_end: L,
    h_s: f64,
) -> ([L; N_STATE], L) {
    let (k1, q_dot) = derivative_lanes::<L, FUSED>(plant, controls, kc, z, u_start);
    (
        rk4_from::<L, FUSED, N>(plant, controls, kc, z, &k1, u_mid, u_end, h_s),
        q_dot,
    )
}

/// [`rk4_lanes`] with its first stage `k1` (the state's rates at `z` and the step's first
/// voltage) already known: a caller that has just evaluated them (first same as last) saves
/// one evaluation and gets the same bits.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(crate) fn rk4_lanes_from<L: Lane, const FUSED: bool>(
    plant: &Plant,
    controls: &Controls,
    kc: &LaneConsts<L>,
    z: &[L; N_STATE],
    k1: &[L; N_STATE],
    u_mid: L,
    u_end: L,
    h_s: f64,
) -> [L; N_STATE] {
    let (p, c) = (plant, controls);
    match plant.active_states {
        0..=6 => rk4_from::<L, FUSED, 6>(p, c, kc, z, k1, u_mid, u_end, h_s),
        7 | 8 => rk4_from::<L, FUSED, 8>(p, c, kc, z, k1, u_mid, u_end, h_s),
        _ => rk4_from::<L, FUSED, N_STATE>(p, c, kc, z, k1, u_mid, u_end, h_s),
    }
}

/// Stages 2–4 and the update of RK4 over the first `N` state variables.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn rk4_from<L: Lane, const FUSED: bool, const N: usize>(
    plant: &Plant,
    controls: &Controls,
    kc: &LaneConsts<L>,
    z: &[L; N_STATE],
    k1: &[L; N_STATE],
    u_mid: L,
    u_end: L,
    h_s: f64,
) -> [L; N_STATE] {
    let (p, c) = (plant, controls);
    let z2 = axpy::<L, FUSED, N>(z, 0.5 * h_s, k1);
    let (k2, _) = derivative_lanes::<L, FUSED>(p, c, kc, &z2, u_mid);
    let z3 = axpy::<L, FUSED, N>(z, 0.5 * h_s, &k2);
    let (k3, _) = derivative_lanes::<L, FUSED>(p, c, kc, &z3, u_mid);
    let z4 = axpy::<L, FUSED, N>(z, h_s, &k3);
    let (k4, _) = derivative_lanes::<L, FUSED>(p, c, kc, &z4, u_end);
    let mut out = *z;
    let w = L::splat(h_s / 6.0);
    for n in 0..N {
        let sum = L::mul_add::<FUSED>(L::splat(2.0), k2[n] + k3[n], k1[n] + k4[n]);
        out[n] = L::mul_add::<FUSED>(w, sum, z[n]);
    }
    out
}
