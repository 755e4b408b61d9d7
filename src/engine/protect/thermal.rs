//! The thermal part of the protection: the gain that keeps the coil's predicted temperature
//! rise within its target over the next [`THERMAL_HORIZON_S`], from the two-node thermal
//! network of model.md (coil ΔT_v over magnet ΔT_m over ambient).
//!
//! At each knot the coil's mean power over the last knot spacing is read off the predictor's
//! own temperatures (`P = C_tv·dΔT_v/dt + (ΔT_v − ΔT_m)/R_tv`: every heating term the model
//! has, Re(T)·i² and the R2 branch's, without knowing them), averaged over
//! [`POWER_AVERAGE_S`], and divided by the mean square gain it was played with: the power per
//! unit gain². The network is linear in the power, so the rise at each future instant τ is
//! the free response of today's temperatures plus `g²·P_unit` times the response to 1 W; the
//! largest `g` that keeps every τ up to the horizon at or below the target is the cap, and
//! the thermal gain moves toward it (falling over [`super::THERMAL_ATTACK_MS`], rising with
//! ten times the release). Re-solved at every knot (receding horizon), it adapts to the
//! music's power as it changes.
//!
//! Real-time contract: [`ThermalPlanner::knot`] never allocates, locks or panics.

/// How far ahead the coil's rise is kept within its target (s).
pub(crate) const THERMAL_HORIZON_S: f64 = 10.0;

/// Over how long the coil's power per unit gain² is averaged (s).
pub(crate) const POWER_AVERAGE_S: f64 = 1.0;

/// Step of the horizon's grid (s).
const GRID_S: f64 = 0.05;

/// The two-node network's constants: 1/R_tv (W/K), 1/C_tv (K/J), 1/R_tm (W/K), 1/C_tm (K/J).
pub(crate) type Network = [f64; 4];

/// See the module docs.
#[derive(Clone, Debug)]
pub(crate) struct ThermalPlanner {
    net: Network,
    /// The network's exact step over [`GRID_S`]: (ΔT_v, ΔT_m) from each unit start, and the
    /// coil's rise from rest under 1 W at each grid instant up to the horizon.
    phi: [[f64; 2]; 2],
    unit_rise: Vec<f64>,
    knot_s: f64,
    average: f64,
    power_w: f64,
    gain_sq: f64,
    last: (f64, f64),
    gain: f64,
    attack: f64,
    release: f64,
}

/// `(ΔT_v, ΔT_m)` after `dt_s` from `t` under `power_w` (RK4, 100 steps).
fn advance(net: &Network, t: [f64; 2], power_w: f64, dt_s: f64) -> [f64; 2] {
    let [g_tv, inv_ctv, g_tm, inv_ctm] = *net;
    let rate = |t: [f64; 2]| {
        let flow = (t[0] - t[1]) * g_tv;
        [(power_w - flow) * inv_ctv, (flow - t[1] * g_tm) * inv_ctm]
    };
    let h = dt_s / 100.0;
    let mut t = t;
    for _ in 0..100 {
        let add = |a: [f64; 2], k: [f64; 2], s: f64| [a[0] + s * k[0], a[1] + s * k[1]];
        let k1 = rate(t);
        let k2 = rate(add(t, k1, 0.5 * h));
        let k3 = rate(add(t, k2, 0.5 * h));
        let k4 = rate(add(t, k3, h));
        for j in 0..2 {
            t[j] += h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j]);
        }
    }
    t
}

impl ThermalPlanner {
    /// A planner for `net` deciding every `knot_s` seconds. Allocates.
    pub(crate) fn new(net: Network, knot_s: f64) -> ThermalPlanner {
        let phi = [
            advance(&net, [1.0, 0.0], 0.0, GRID_S),
            advance(&net, [0.0, 1.0], 0.0, GRID_S),
        ];
        let steps = (THERMAL_HORIZON_S / GRID_S).round() as usize;
        let mut unit_rise = Vec::with_capacity(steps);
        let mut t = [0.0; 2];
        for _ in 0..steps {
            t = advance(&net, t, 1.0, GRID_S);
            unit_rise.push(t[0]);
        }
        ThermalPlanner {
            net,
            phi,
            unit_rise,
            knot_s,
            average: (-knot_s / POWER_AVERAGE_S).exp(),
            power_w: 0.0,
            gain_sq: 0.0,
            last: (0.0, 0.0),
            gain: 1.0,
            attack: 0.0,
            release: 0.0,
        }
    }

    /// Per-knot factors with which the gain falls and rises (0 … 1).
    pub(crate) fn set_factors(&mut self, attack: f64, release: f64) {
        self.attack = attack;
        self.release = release;
    }

    /// Back to rest.
    pub(crate) fn reset(&mut self) {
        self.power_w = 0.0;
        self.gain_sq = 0.0;
        self.last = (0.0, 0.0);
        self.gain = 1.0;
    }

    /// At a knot: the predicted coil and magnet rises now (K), the mean square gain of the
    /// knot spacing that led here, and the target rise (K). Returns the thermal gain. Never
    /// allocates.
    pub(crate) fn knot(&mut self, t_v: f64, t_m: f64, gain_sq: f64, target_k: f64) -> f64 {
        let [g_tv, inv_ctv, ..] = self.net;
        let (v0, m0) = self.last;
        self.last = (t_v, t_m);
        let power = (t_v - v0) / (inv_ctv * self.knot_s) + 0.5 * ((t_v + v0) - (t_m + m0)) * g_tv;
        let a = self.average;
        self.power_w = a * self.power_w + (1.0 - a) * power.max(0.0);
        self.gain_sq = a * self.gain_sq + (1.0 - a) * gain_sq;
        if !target_k.is_finite() {
            self.gain = 1.0;
            return 1.0;
        }
        let per_unit = self.power_w / self.gain_sq.max(1e-6);
        let mut allowed_sq = 1.0f64;
        let mut t = [t_v, t_m];
        for unit in &self.unit_rise {
            t = [
                self.phi[0][0] * t[0] + self.phi[1][0] * t[1],
                self.phi[0][1] * t[0] + self.phi[1][1] * t[1],
            ];
            let room = target_k - t[0];
            let need = per_unit * unit;
            if room <= 0.0 {
                allowed_sq = 0.0;
                break;
            }
            if need > 0.0 {
                allowed_sq = allowed_sq.min(room / need);
            }
        }
        let want = allowed_sq.clamp(0.0, 1.0).sqrt();
        let f = if want < self.gain {
            self.attack
        } else {
            self.release
        };
        self.gain = want + (self.gain - want) * f;
        if !self.gain.is_finite() {
            self.gain = 1.0;
        }
        self.gain
    }
}
