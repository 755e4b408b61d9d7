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
//! that, and the caller keeps the integrator. Variables a configuration carries but never
//! moves (the box and port of a baffle with creep) are dropped from the map.
//!
//! The processor needs the temperatures too (an output, and the meters), so the map also
//! holds, as rows over the same columns, dq/dt at the step's start (the Doppler line's input)
//! and the currents i, i2 at RK4's stages 2–4. RK4 of the thermal circuit is linear in the
//! temperatures and the four stage powers Re·i² + R2·(i − i2)² ([`rest_coil_power`]), a map
//! read off [`thermal_rates`] the same way: [`LinearStep::advance`] steps ΔT_v, ΔT_m with it,
//! without heating reading them back.
//!
//! Real-time contract: [`LinearStep::step`] and [`LinearStep::advance`] never allocate or
//! panic. [`LinearStep::probe`] never allocates (fixed arrays) but costs about 30 integrator
//! steps: it is for when the controls settle, not for every sample.

use super::arith::mul_add;
use super::dynamics::{
    derivative_lanes, idx, rest_coil_power, thermal_rates, Controls, LaneConsts, Plant, State,
    N_STATE,
};
use super::integrator::{rk4_lanes, rk4_stage_states};
use super::lanes::Lane;

/// Columns of a row of the map: the state variables of the map (zero from `n` on), then from
/// [`U`] the three voltages.
const COLS: usize = N_STATE + 3;
/// The column of a row's first voltage.
const U: usize = N_STATE;

/// Relative agreement with the integrator that [`LinearStep::probe`] asks of its map.
const AGREEMENT: f64 = 1e-9;
/// Rows of [`LinearStep::stage_currents`]: i and i2 at RK4's stages 2, 3 and 4.
const STAGE_ROWS: usize = 6;
/// Rows of [`LinearStep::outputs`]: i at RK4's stages 2–4, dq/dt, the state variables of the
/// map (as many as [`width`] gives), i2 at the stages 2–4, padded to whole AVX2 registers.
/// The rows a speaker may not read (i2 without an L2 ∥ R2 branch, the padding) come last.
const OUT_ROWS: usize = (OUT_STATE + N_STATE - 2 + 3).div_ceil(4) * 4;
/// The row of dq/dt in [`LinearStep::outputs`], and of the first state variable.
const OUT_Q_DOT: usize = 3;
const OUT_STATE: usize = 4;

/// The number of state variables [`LinearStep::advance`] runs for a map of `n`: one loop
/// length per size.
const fn width(n: usize) -> usize {
    match n {
        0..=4 => 4,
        5..=8 => n,
        _ => N_STATE - 2,
    }
}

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
    /// dq/dt (m³/s²) of the radiating volume velocity at the step's start: columns 0..n over
    /// the state, column [`U`] over the start voltage.
    q_dot: [f64; COLS],
    /// i, then i2 (A), at RK4's stage 2, 3, 4 (rows 0–1, 2–3, 4–5), over the columns of `m`.
    stage_currents: [[f64; COLS]; STAGE_ROWS],
    /// The RK4 step of ΔT_v, ΔT_m (rows): columns over ΔT_v, ΔT_m and the coil power (W) at
    /// the four stages.
    heat: [[f64; 6]; 2],
    /// `stage_currents`, `q_dot` and the rows of `m` stacked ([`OUT_Q_DOT`], [`OUT_STATE`])
    /// and stored by column: the columns of the first [`width`]`(n)` state variables, then
    /// of the three voltages. [`LinearStep::advance`] adds column by column, four rows per
    /// instruction.
    outputs: [[f64; OUT_ROWS]; COLS],
}

/// One RK4 step of length `h_s` of the thermal circuit from the temperature rises `t` (K)
/// with the coil power (W) at the four stages, formed as [`rk4_lanes`] forms it.
fn thermal_step(kc: &LaneConsts<f64>, t: (f64, f64), power: [f64; 4], h_s: f64) -> (f64, f64) {
    let k1 = thermal_rates::<f64, false>(kc, power[0], t.0, t.1);
    let k2 =
        thermal_rates::<f64, false>(kc, power[1], t.0 + 0.5 * h_s * k1.0, t.1 + 0.5 * h_s * k1.1);
    let k3 =
        thermal_rates::<f64, false>(kc, power[2], t.0 + 0.5 * h_s * k2.0, t.1 + 0.5 * h_s * k2.1);
    let k4 = thermal_rates::<f64, false>(kc, power[3], t.0 + h_s * k3.0, t.1 + h_s * k3.1);
    let w = h_s / 6.0;
    (
        t.0 + w * (2.0 * (k2.0 + k3.0) + k1.0 + k4.0),
        t.1 + w * (2.0 * (k2.1 + k3.1) + k1.1 + k4.1),
    )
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
            rk4_lanes::<f64, false>(plant, controls, kc, z, u[0], u[1], u[2], h_s)
        };
        let rates = |z: &State, u: f64| derivative_lanes::<f64, false>(plant, controls, kc, z, u);
        let stages = |z: &State, u: [f64; 3]| {
            let s = rk4_stage_states(plant, controls, kc, z, u[0], u[1], h_s);
            std::array::from_fn::<f64, STAGE_ROWS, _>(|r| {
                s[r / 2][if r % 2 == 0 { idx::I } else { idx::I2 }]
            })
        };
        let mut map = LinearStep {
            rows: [0; N_STATE],
            n: 0,
            m: [[0.0; COLS]; N_STATE],
            accel: [0.0; COLS],
            q_dot: [0.0; COLS],
            stage_currents: [[0.0; COLS]; STAGE_ROWS],
            heat: [[0.0; 6]; 2],
            outputs: [[0.0; OUT_ROWS]; COLS],
        };
        for c in 0..6 {
            let mut t = [0.0; 2];
            let mut power = [0.0; 4];
            if c < 2 {
                t[c] = 1.0;
            } else {
                power[c - 2] = 1.0;
            }
            let (t_v, t_m) = thermal_step(kc, (t[0], t[1]), power, h_s);
            (map.heat[0][c], map.heat[1][c]) = (t_v, t_m);
        }
        // Columns over every active variable but the temperatures first; those that nothing
        // moves and that move nothing are dropped below.
        let mut all = [0; N_STATE];
        let mut count = 0;
        for state in (0..plant.active_states).filter(|&s| s != idx::TV && s != idx::TM) {
            all[count] = state;
            count += 1;
        }
        let mut m = [[0.0; COLS]; N_STATE];
        for c in 0..count {
            let size = probe_size(all[c]);
            let mut z = [0.0; N_STATE];
            z[all[c]] = size;
            let next = step(&z, [0.0; 3]).0;
            for j in 0..count {
                m[j][c] = next[all[j]] / size;
            }
        }
        // A variable is inert when its step is the identity on it and no other variable's
        // step reads it (the inputs are probed below and must not move it either).
        let inert = |c: usize| {
            m[c][c] == 1.0 && (0..count).all(|j| j == c || (m[c][j] == 0.0 && m[j][c] == 0.0))
        };
        for (c, &state) in all[..count].iter().enumerate() {
            if !inert(c) {
                map.rows[map.n] = state;
                map.n += 1;
            }
        }
        let n = map.n;
        for c in 0..n {
            let size = probe_size(map.rows[c]);
            let mut z = [0.0; N_STATE];
            z[map.rows[c]] = size;
            let next = step(&z, [0.0; 3]).0;
            for j in 0..n {
                map.m[j][c] = next[map.rows[j]] / size;
            }
            let (dz, q_dot) = rates(&z, 0.0);
            map.accel[c] = dz[idx::V] / size;
            map.q_dot[c] = q_dot / size;
            for (row, i) in map.stage_currents.iter_mut().zip(stages(&z, [0.0; 3])) {
                row[c] = i / size;
            }
        }
        for k in 0..3 {
            let mut u = [0.0; 3];
            u[k] = 1.0;
            let next = step(&[0.0; N_STATE], u).0;
            for j in 0..n {
                map.m[j][U + k] = next[map.rows[j]];
            }
            for (row, i) in map
                .stage_currents
                .iter_mut()
                .zip(stages(&[0.0; N_STATE], u))
            {
                row[U + k] = i;
            }
        }
        let (dz, q_dot) = rates(&[0.0; N_STATE], 1.0);
        map.accel[U] = dz[idx::V];
        map.q_dot[U] = q_dot;
        // Columns: the state variables 0..width(n), then the three voltages.
        let i2_rows = OUT_STATE + width(n);
        for (c, column) in map.outputs.iter_mut().enumerate() {
            let c = match c.checked_sub(width(n)) {
                Some(k) if k < 3 => U + k,
                Some(_) => continue,
                None => c,
            };
            for s in 0..3 {
                column[s] = map.stage_currents[2 * s][c];
                column[i2_rows + s] = map.stage_currents[2 * s + 1][c];
            }
            column[OUT_Q_DOT] = map.q_dot[c];
            for j in 0..n {
                column[OUT_STATE + j] = map.m[j][c];
            }
        }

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
        let (exact, q_exact) = step(&z, u);
        let (mapped, a) = map.step::<false>(&z, u[0], u[1], u[2]);
        let zc = map.gather(&z, u);
        let agrees = |got: f64, want: f64, row: &[f64; COLS], zc: &[f64; COLS]| {
            let scale: f64 = (0..COLS).map(|c| (row[c] * zc[c]).abs()).sum();
            (got - want).abs() <= AGREEMENT * scale // (NaN: no)
        };
        // Every variable the map leaves out stands still in the integrator too.
        for s in 0..plant.active_states {
            let mapped_row = map.rows[..n].contains(&s);
            if !mapped_row && s != idx::TV && s != idx::TM && exact[s] != z[s] {
                return None;
            }
        }
        for j in 0..n {
            let r = map.rows[j];
            if !agrees(mapped[r], exact[r], &map.m[j], &zc) {
                return None;
            }
        }
        let (heated, q) = map.advance::<f64, false>(plant, kc, &z, [u[0], u[1], u[2]]);
        let mut start = zc;
        start[U + 1..].fill(0.0);
        if !agrees(q, q_exact, &map.q_dot, &start) {
            return None;
        }
        // The temperatures: their change over the step, to 1e-9 of it (and the rounding of
        // the sum).
        for s in [idx::TV, idx::TM] {
            let change = (exact[s] - z[s]).abs();
            let tolerance = AGREEMENT * change + 4.0 * f64::EPSILON * z[s].abs();
            let agrees = (heated[s] - exact[s]).abs() <= tolerance; // (NaN: no)
            if !agrees {
                return None;
            }
        }
        let mut next = [0.0; COLS];
        for j in 0..n {
            next[j] = exact[map.rows[j]];
        }
        next[U] = u[2];
        let a_exact = rates(&exact, u[2]).0[idx::V];
        agrees(a, a_exact, &map.accel, &next).then_some(map)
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

impl LinearStep {
    /// One step of the processor from `z` with the voltages `u` (V) at its start, middle and
    /// end, for one state per lane of `L`: the new state (the temperatures stepped by RK4
    /// from the stage currents, the variables outside the map as in `z`) and dq/dt
    /// (m³/s²) at the step's start, as [`rk4_lanes`] returns them to rounding. `kc` is cooked
    /// from the controls the map was probed under. Never allocates or panics.
    #[inline(always)]
    pub(crate) fn advance<L: Lane, const FUSED: bool>(
        &self,
        plant: &Plant,
        kc: &LaneConsts<L>,
        z: &[L; N_STATE],
        u: [L; 3],
    ) -> ([L; N_STATE], L) {
        // N = width(n); R: the rows of `outputs` for N variables, in whole registers.
        match width(self.n) {
            4 => self.advance_n::<L, FUSED, 4, 12>(plant, kc, z, u),
            5 => self.advance_n::<L, FUSED, 5, 12>(plant, kc, z, u),
            6 => self.advance_n::<L, FUSED, 6, 16>(plant, kc, z, u),
            7 => self.advance_n::<L, FUSED, 7, 16>(plant, kc, z, u),
            8 => self.advance_n::<L, FUSED, 8, 16>(plant, kc, z, u),
            _ => self.advance_n::<L, FUSED, { N_STATE - 2 }, OUT_ROWS>(plant, kc, z, u),
        }
    }

    /// [`LinearStep::advance`] over `N = width(n)` variables and the first
    /// `R ≥ OUT_STATE + N + 3` rows of `outputs`.
    #[inline(always)]
    fn advance_n<L: Lane, const FUSED: bool, const N: usize, const R: usize>(
        &self,
        plant: &Plant,
        kc: &LaneConsts<L>,
        z: &[L; N_STATE],
        u: [L; 3],
    ) -> ([L; N_STATE], L) {
        let n = self.n.min(N);
        let mut zc = [L::splat(0.0); N];
        for (c, &state) in zc.iter_mut().zip(&self.rows[..n]) {
            *c = z[state];
        }
        // Σ over the columns, in the order of a row-by-row sum (so its bits): the state
        // columns, then the voltages' (stored right after them, see `probe`).
        let mut x = [L::splat(0.0); COLS];
        x[..N].copy_from_slice(&zc);
        x[N..N + 3].copy_from_slice(&u);
        let acc = L::columns_times::<FUSED, R, OUT_ROWS>(&self.outputs[..N + 3], &x[..N + 3]);
        let mut out = *z;
        for (&state, new) in self.rows[..n].iter().zip(&acc[OUT_STATE..]) {
            out[state] = *new;
        }
        let (i, i2, q_dot) = (&acc[..3], &acc[OUT_STATE + N..], acc[OUT_Q_DOT]);
        // The temperatures from the coil power at the four stages (no closures: one not
        // inlined would lose the fused build's target features).
        let power = [
            rest_coil_power::<L, FUSED>(plant, kc, z[idx::I], z[idx::I2]),
            rest_coil_power::<L, FUSED>(plant, kc, i[0], i2[0]),
            rest_coil_power::<L, FUSED>(plant, kc, i[1], i2[1]),
            rest_coil_power::<L, FUSED>(plant, kc, i[2], i2[2]),
        ];
        for (s, row) in [idx::TV, idx::TM].into_iter().zip(&self.heat) {
            let mut sum =
                L::mul_add::<FUSED>(L::splat(row[1]), z[idx::TM], z[idx::TV] * L::splat(row[0]));
            for (c, p) in row[2..].iter().zip(power) {
                sum = L::mul_add::<FUSED>(L::splat(*c), p, sum);
            }
            out[s] = sum;
        }
        (out, q_dot)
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
    /// two-tone drive (x, v and dv/dt to 1e-9 of their peaks); its `step` leaves the
    /// temperatures standing, its `advance` steps them and dq/dt as the integrator does (to
    /// 1e-9 of their peaks). A map read off wrongly (a voltage column swapped, a row or a
    /// stage current missing) drifts away at once. The box and port of a baffle with creep
    /// (Driver B) are not in the map; a vented box's are.
    #[test]
    fn the_map_is_the_integrators_step_for_a_linear_model() {
        for (name, s) in speakers() {
            let plant = Plant::new(&s);
            let controls = Controls::cook(&plant, [0.0; EFFECT_COUNT], 0.0);
            let kc = LaneConsts::cook(&plant, &controls);
            let h = 1.0 / 96_000.0;
            let map = LinearStep::probe(&plant, &controls, &kc, h).expect(&name);
            let boxed = map.rows[..map.n].contains(&idx::PB);
            assert_eq!(
                boxed,
                !matches!(s.enclosure, Enclosure::InfiniteBaffle),
                "{name}"
            );
            let drive = |t: f64| {
                let w = 2.0 * std::f64::consts::PI;
                12.0 * (w * 45.0 * t).sin() + 4.0 * (w * 2_300.0 * t).sin()
            };
            let (mut z_rk, mut z_map, mut z_adv) = ([0.0; N_STATE], [0.0; N_STATE], [0.0; N_STATE]);
            let (mut peak, mut worst) = ([0.0f64; 6], [0.0f64; 6]);
            for k in 0..4_000 {
                let t = k as f64 * h;
                let u = [drive(t), drive(t + 0.5 * h), drive(t + h)];
                let q_rk;
                (z_rk, q_rk) =
                    rk4_lanes::<f64, false>(&plant, &controls, &kc, &z_rk, u[0], u[1], u[2], h);
                let q_adv;
                (z_adv, q_adv) = map.advance::<f64, false>(&plant, &kc, &z_adv, u);
                let a_rk =
                    derivative_lanes::<f64, false>(&plant, &controls, &kc, &z_rk, u[2]).0[idx::V];
                let (z, a) = map.step::<false>(&z_map, u[0], u[1], u[2]);
                z_map = z;
                let pairs = [
                    (z_rk[idx::X], z_map[idx::X]),
                    (z_rk[idx::V], z_map[idx::V]),
                    (a_rk, a),
                    (z_rk[idx::TV], z_adv[idx::TV]),
                    (z_rk[idx::TM], z_adv[idx::TM]),
                    (q_rk, q_adv),
                ];
                for (q, (want, got)) in pairs.into_iter().enumerate() {
                    peak[q] = peak[q].max(want.abs());
                    worst[q] = worst[q].max((want - got).abs());
                }
            }
            for q in 0..6 {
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
