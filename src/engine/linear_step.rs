//! The RK4 step of a model that is linear in its motion, as one matrix: what the compensator's
//! reference does when every effect that acts on the motion is compensated.
//!
//! With the strength of every nonlinear effect and of heating at 0, the state equations of
//! [`super::dynamics`] are linear and time-invariant in the states that move the cone (x, v,
//! i, i2, the box and port, the creep deflections): ż = A·z + b·u. Classical RK4 of such a
//! system is linear in the state and in the three voltages it reads,
//! z' = M·z + n₀·u₀ + n½·u½ + n₁·u₁ with M = I + hA + (hA)²/2 + (hA)³/6 + (hA)⁴/24. The
//! matrix is not derived here but read off [`super::integrator`] itself, one step from a
//! state with one variable off rest and from each voltage alone, so the map is the same step
//! to rounding. The coil and magnet temperatures are left out: their rate (the dissipated
//! power, ∝ i²) is not linear, and without heating nothing else reads them; the map leaves
//! them standing.
//!
//! [`LinearStep::probe`] builds the map and returns it only if one step of it, from a state
//! with every variable off rest (the temperatures included) and three different voltages,
//! agrees with the integrator to 1e-9 of the terms: an effect that acts, or heating, fails
//! that, and the caller keeps the integrator.
//!
//! Real-time contract: [`LinearStep::step`] never allocates or panics. [`LinearStep::probe`]
//! never allocates (fixed arrays) but costs about 20 integrator steps: it is for when the
//! controls settle, not for every sample.

use super::arith::mul_add;
use super::dynamics::{derivative_lanes, idx, Controls, LaneConsts, Plant, State, N_STATE};
use super::integrator::rk4_lanes;

/// Columns of a row of the map: the state variables of the map (zero from `n` on), then from
/// [`U`] the three voltages.
const COLS: usize = N_STATE + 3;
/// The column of a row's first voltage.
const U: usize = N_STATE;

/// Relative agreement with the integrator that [`LinearStep::probe`] asks of its map.
const AGREEMENT: f64 = 1e-9;

/// A size each state variable reaches in a driven speaker (SI), for the probe steps: the map's
/// check then runs where a curve that acts would bend.
fn probe_size(state: usize) -> f64 {
    match state {
        idx::X => 4e-3,
        idx::V => 0.5,
        idx::I | idx::I2 => 4.0,
        idx::TV | idx::TM => 30.0,
        idx::PB | idx::PR => 200.0,
        idx::QP => 2e-3,
        _ => 1e-3, // creep deflections (m)
    }
}

/// The step of [`super::integrator::rk4_lanes`] for one model, one set of controls and one
/// step length, as a matrix over the state variables that move the cone.
#[derive(Clone, Debug)]
pub(crate) struct LinearStep {
    /// The state variables of the map (the active ones but ΔT_v and ΔT_m), in order; the
    /// first `n` entries count.
    rows: [usize; N_STATE],
    n: usize,
    /// Row j of [M | n₀ n½ n₁]: columns 0..n over the map's state variables (then zero),
    /// then [`U`], U + 1, U + 2 over the step's start, middle and end voltages; rows from n
    /// on are zero.
    m: [[f64; COLS]; N_STATE],
    /// dv/dt (m/s²) at the end of the step: columns 0..n over the new state, column [`U`]
    /// over the end voltage.
    accel: [f64; COLS],
}

impl LinearStep {
    /// The map of the step of length `h_s` (s) of `plant` under `controls` (`kc` cooked from
    /// them), or `None` when the model is not linear in its motion under these controls.
    /// Never allocates.
    pub(crate) fn probe(
        plant: &Plant,
        controls: &Controls,
        kc: &LaneConsts<f64>,
        h_s: f64,
    ) -> Option<LinearStep> {
        let step = |z: &State, u: [f64; 3]| {
            rk4_lanes::<f64, false>(plant, controls, kc, z, u[0], u[1], u[2], h_s).0
        };
        let accel =
            |z: &State, u: f64| derivative_lanes::<f64, false>(plant, controls, kc, z, u).0[idx::V];
        let mut map = LinearStep {
            rows: [0; N_STATE],
            n: 0,
            m: [[0.0; COLS]; N_STATE],
            accel: [0.0; COLS],
        };
        for state in (0..plant.active_states).filter(|&s| s != idx::TV && s != idx::TM) {
            map.rows[map.n] = state;
            map.n += 1;
        }
        let n = map.n;
        for c in 0..n {
            let size = probe_size(map.rows[c]);
            let mut z = [0.0; N_STATE];
            z[map.rows[c]] = size;
            let next = step(&z, [0.0; 3]);
            for j in 0..n {
                map.m[j][c] = next[map.rows[j]] / size;
            }
            map.accel[c] = accel(&z, 0.0) / size;
        }
        for k in 0..3 {
            let mut u = [0.0; 3];
            u[k] = 1.0;
            let next = step(&[0.0; N_STATE], u);
            for j in 0..n {
                map.m[j][U + k] = next[map.rows[j]];
            }
        }
        map.accel[U] = accel(&[0.0; N_STATE], 1.0);

        // The check: every active variable off rest (the temperatures too: with heating on,
        // Re(ΔT_v) would move the current), the three voltages different.
        let weights = [
            0.9, -0.7, 0.8, -0.5, 0.6, 0.4, -0.8, 0.7, 0.5, -0.6, 0.9, -0.4,
        ];
        let mut z = [0.0; N_STATE];
        for (s, zs) in z.iter_mut().enumerate().take(plant.active_states) {
            *zs = weights[s % weights.len()] * probe_size(s);
        }
        let u = [3.0, -2.0, 5.0];
        let exact = step(&z, u);
        let (mapped, a) = map.step::<false>(&z, u[0], u[1], u[2]);
        let zc = map.gather(&z, u);
        for j in 0..n {
            let scale: f64 = (0..COLS).map(|c| (map.m[j][c] * zc[c]).abs()).sum();
            let r = map.rows[j];
            let agrees = (mapped[r] - exact[r]).abs() <= AGREEMENT * scale; // (NaN: no)
            if !agrees {
                return None;
            }
        }
        let mut next = [0.0; COLS];
        for j in 0..n {
            next[j] = exact[map.rows[j]];
        }
        next[U] = u[2];
        let scale: f64 = (0..COLS).map(|c| (map.accel[c] * next[c]).abs()).sum();
        let a_exact = accel(&exact, u[2]);
        ((a - a_exact).abs() <= AGREEMENT * scale).then_some(map)
    }

    /// The map's state variables of `z`, then the voltages `u`.
    #[inline(always)]
    fn gather(&self, z: &State, u: [f64; 3]) -> [f64; COLS] {
        let mut zc = [0.0; COLS];
        for (c, &state) in zc.iter_mut().zip(&self.rows[..self.n]) {
            *c = z[state];
        }
        zc[U..].copy_from_slice(&u);
        zc
    }

    /// One step from `z` with the voltages (V) at its start, middle and end: the new state
    /// (ΔT_v, ΔT_m and the unused variables as in `z`) and dv/dt (m/s²) at its end. Never
    /// allocates or panics.
    #[inline(always)]
    pub(crate) fn step<const FUSED: bool>(
        &self,
        z: &State,
        u_start: f64,
        u_mid: f64,
        u_end: f64,
    ) -> (State, f64) {
        let u = [u_start, u_mid, u_end];
        // One loop of fixed length per size (unrolled), as the integrator's.
        match self.n {
            0..=4 => self.step_n::<FUSED, 4>(z, u),
            5 => self.step_n::<FUSED, 5>(z, u),
            6 => self.step_n::<FUSED, 6>(z, u),
            7 => self.step_n::<FUSED, 7>(z, u),
            8 => self.step_n::<FUSED, 8>(z, u),
            _ => self.step_n::<FUSED, { N_STATE - 2 }>(z, u),
        }
    }

    /// [`LinearStep::step`] over `N ≥ n` variables (rows and columns from `n` on are zero).
    #[inline(always)]
    fn step_n<const FUSED: bool, const N: usize>(&self, z: &State, u: [f64; 3]) -> (State, f64) {
        let n = self.n.min(N);
        let mut zc = [0.0; N];
        for (c, &state) in zc.iter_mut().zip(&self.rows[..n]) {
            *c = z[state];
        }
        let mut next = [0.0; N];
        for (new, row) in next.iter_mut().zip(&self.m) {
            let mut sum = 0.0;
            for (m, v) in row[..N].iter().zip(&zc) {
                sum = mul_add::<FUSED>(*m, *v, sum);
            }
            for k in 0..3 {
                sum = mul_add::<FUSED>(row[U + k], u[k], sum);
            }
            *new = sum;
        }
        let mut out = *z;
        for (&state, new) in self.rows[..n].iter().zip(&next) {
            out[state] = *new;
        }
        let mut a = 0.0;
        for (m, v) in self.accel[..N].iter().zip(&next) {
            a = mul_add::<FUSED>(*m, *v, a);
        }
        (out, mul_add::<FUSED>(self.accel[U], u[2], a))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{Chamber, Effect, Enclosure, Port, Speaker, EFFECT_COUNT};

    fn preset(name: &str) -> Speaker {
        let path =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("presets/{name}.toml"));
        Speaker::from_preset_file(&path).unwrap()
    }

    /// The speakers of the test: the three presets (Driver B with creep) and Driver A in a
    /// vented box (box and port states).
    fn speakers() -> Vec<(String, Speaker)> {
        let mut list: Vec<(String, Speaker)> = ["driver-a", "driver-b", "tweeter"]
            .iter()
            .map(|n| (n.to_string(), preset(n)))
            .collect();
        let mut vented = preset("driver-a");
        let c = Chamber {
            volume_m3: 0.05,
            leak_r_al: Some(2.0e5),
            absorption_r_ab: 3.0e3,
        };
        let port = Port::tuned(&c, 35.0, 8.0);
        vented.enclosure = Enclosure::Vented(c, port);
        list.push(("driver-a vented".into(), vented));
        list
    }

    /// With every effect off, the map follows the integrator through 4,000 steps of a loud
    /// two-tone drive (x, v and dv/dt to 1e-9 of their peaks); the temperatures stand still.
    /// A map read off wrongly (a voltage column swapped, a row missing) drifts away at once.
    #[test]
    fn the_map_is_the_integrators_step_for_a_linear_model() {
        for (name, s) in speakers() {
            let plant = Plant::new(&s);
            let controls = Controls::cook(&plant, [0.0; EFFECT_COUNT], 0.0);
            let kc = LaneConsts::cook(&plant, &controls);
            let h = 1.0 / 96_000.0;
            let map = LinearStep::probe(&plant, &controls, &kc, h).expect(&name);
            let drive = |t: f64| {
                let w = 2.0 * std::f64::consts::PI;
                12.0 * (w * 45.0 * t).sin() + 4.0 * (w * 2_300.0 * t).sin()
            };
            let (mut z_rk, mut z_map) = ([0.0; N_STATE], [0.0; N_STATE]);
            let (mut peak, mut worst) = ([0.0f64; 3], [0.0f64; 3]);
            for k in 0..4_000 {
                let t = k as f64 * h;
                let u = [drive(t), drive(t + 0.5 * h), drive(t + h)];
                z_rk =
                    rk4_lanes::<f64, false>(&plant, &controls, &kc, &z_rk, u[0], u[1], u[2], h).0;
                let a_rk =
                    derivative_lanes::<f64, false>(&plant, &controls, &kc, &z_rk, u[2]).0[idx::V];
                let (z, a) = map.step::<false>(&z_map, u[0], u[1], u[2]);
                z_map = z;
                let pairs = [
                    (z_rk[idx::X], z_map[idx::X]),
                    (z_rk[idx::V], z_map[idx::V]),
                    (a_rk, a),
                ];
                for (q, (want, got)) in pairs.into_iter().enumerate() {
                    peak[q] = peak[q].max(want.abs());
                    worst[q] = worst[q].max((want - got).abs());
                }
            }
            for q in 0..3 {
                assert!(
                    peak[q] > 0.0 && worst[q] <= 1e-9 * peak[q],
                    "{name} {q}: {worst:?} of {peak:?}"
                );
            }
            assert_eq!((z_map[idx::TV], z_map[idx::TM]), (0.0, 0.0), "{name}");
        }
    }

    /// Any effect that bends the motion, and heating, leave the model nonlinear: no map.
    #[test]
    fn no_map_while_an_effect_acts() {
        for (name, s) in speakers() {
            let plant = Plant::new(&s);
            for effect in [Effect::Bl, Effect::Kms, Effect::Heating] {
                let mut strength = [0.0; EFFECT_COUNT];
                strength[effect.index()] = 0.5;
                let controls = Controls::cook(&plant, strength, 0.0);
                let kc = LaneConsts::cook(&plant, &controls);
                assert!(
                    LinearStep::probe(&plant, &controls, &kc, 1.0 / 96_000.0).is_none(),
                    "{name}: {effect:?} at 0.5 gave a map"
                );
            }
        }
    }
}
