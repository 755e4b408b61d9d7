//! What the protection stage predicts the speaker with: a model it can copy and run ahead
//! from any state, host sample by host sample, without filters or latency.
//!
//! [`ModelPredictor`] is the speaker's whole nonlinear model (the state equations of
//! [`crate::engine::dynamics`], RK4 at the host rate times the model's stability factor).
//! [`SecondOrderPredictor`] is the textbook linear X/U predictor (mass, damping, stiffness and
//! the motor's small-signal Bl/Re; no inductance, no temperature): the baseline the issue asks
//! the nonlinear one to be compared with.
//!
//! Real-time contract: [`Predictor::step`] never allocates, locks or panics; a state that
//! leaves the finite numbers is put back at rest.

use crate::engine::cpu::Avx2Fma;
use crate::engine::dynamics::{idx, Controls, LaneConsts, Plant, State, N_STATE};
use crate::engine::integrator::rk4_lanes;
use crate::engine::stability;
use crate::model::{Effect, Enclosure, Speaker, Strengths, EFFECT_COUNT};

/// A model the protection runs ahead of the signal.
pub trait Predictor {
    /// The model's state: copied freely (the planner keeps one per decision).
    type State: Copy;
    /// The state at rest.
    fn rest(&self) -> Self::State;
    /// Advances `z` by one host sample, the drive (V) moving linearly from `u0_v` at its start
    /// to `u1_v` at its end.
    fn step(&self, z: &mut Self::State, u0_v: f64, u1_v: f64);
    /// Advances `z` by two host samples, the drive (V) at their start, middle and end (the
    /// planner's stride: the excursion it watches is far below the host's Nyquist). By
    /// default two [`Predictor::step`]s.
    fn step2(&self, z: &mut Self::State, u0_v: f64, u1_v: f64, u2_v: f64) {
        self.step(z, u0_v, u1_v);
        self.step(z, u1_v, u2_v);
    }
    /// The excursion x of `z` (m).
    fn excursion_m(z: &Self::State) -> f64;
    /// The coil's temperature rise ΔT_v of `z` (K); 0 for a model without temperature.
    fn rise_k(z: &Self::State) -> f64;
    /// The magnet's temperature rise ΔT_m of `z` (K); 0 for a model without temperature.
    fn magnet_rise_k(_z: &Self::State) -> f64 {
        0.0
    }
    /// The two-node thermal network the temperatures follow, if the model has one.
    fn thermal_network(&self) -> Option<super::thermal::Network> {
        None
    }
    /// The strength with which the speaker plays `effect` (0 … 1). Never allocates.
    fn set_played_strength(&mut self, _effect: Effect, _strength: f64) {}
    /// The runtime coil shift (m, added to the preset's). Never allocates.
    fn set_coil_shift_m(&mut self, _shift_m: f64) {}
}

/// The largest `h·ρ` of the predictor's two-sample stride: RK4's stability limit on the
/// negative real axis (2.785), not the engine's 2.0 ([`stability::MAX_H_RHO`]). The model's
/// fastest mode is the coil's electrical one (real, `(Re + R2)/Le(x)`), whose transient need
/// only stay bounded for the excursion to be right; ρ is the bound over the whole curve
/// range and beyond, with a hot coil. Driver B needs 2.76 at 48 kHz: with the engine's bound
/// its stride would cost two steps (docs/protection.md).
pub(crate) const STRIDE_MAX_H_RHO: f64 = 2.78;

/// The speaker's own nonlinear model. See the module docs.
#[derive(Clone)]
pub struct ModelPredictor {
    plant: Plant,
    strengths: [f64; EFFECT_COUNT],
    /// Runtime coil shift (m).
    shift_m: f64,
    controls: Controls,
    consts: LaneConsts<f64>,
    substeps: usize,
    h_s: f64,
    /// Internal steps per two host samples (RK4 with the middle sample as its midpoint).
    substeps2: usize,
    /// `Some` when this CPU has AVX2 and FMA: the steps then run the fused build (as the
    /// engine's do; equal to the portable one to rounding).
    #[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
    fused: Option<Avx2Fma>,
}

/// One RK4 step of `h_s` with the drive at its start, middle and end; a state that left the
/// finite numbers is put back at rest.
#[inline(always)]
fn rk4_at<const FUSED: bool>(
    p: &ModelPredictor,
    z: &mut State,
    (u0, um, u1): (f64, f64, f64),
    h_s: f64,
) {
    let (next, _) = rk4_lanes::<f64, FUSED>(&p.plant, &p.controls, &p.consts, z, u0, um, u1, h_s);
    *z = if next[idx::X].is_finite() && next[idx::I].is_finite() && next[idx::TV].is_finite() {
        next
    } else {
        [0.0; N_STATE]
    };
}

/// [`rk4_at`] compiled for AVX2 and FMA.
///
/// # Safety
/// The CPU must support AVX2 and FMA, which the [`Avx2Fma`] value proves.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn rk4_fused(
    p: &ModelPredictor,
    _cpu: Avx2Fma,
    z: &mut State,
    u: (f64, f64, f64),
    h_s: f64,
) {
    rk4_at::<true>(p, z, u, h_s);
}

impl ModelPredictor {
    /// The model of a validated `speaker` played with `strengths`, at `sample_rate_hz`.
    /// Allocates.
    pub(crate) fn new(
        speaker: &Speaker,
        strengths: Strengths,
        sample_rate_hz: f64,
    ) -> ModelPredictor {
        let plant = Plant::new(speaker);
        let all_on = Controls::cook(&plant, [1.0; EFFECT_COUNT], 0.0);
        let range = speaker.bl.range_m();
        let rho = stability::max_eigenvalue_per_s(&plant, &all_on, range);
        let substeps = stability::required_factor(rho, sample_rate_hz, 1) as usize;
        let substeps2 = if 2.0 * rho / sample_rate_hz <= STRIDE_MAX_H_RHO {
            1
        } else {
            stability::required_factor(rho, 0.5 * sample_rate_hz, 1) as usize
        };
        let s: [f64; EFFECT_COUNT] = std::array::from_fn(|k| strengths.get(Effect::ALL[k]));
        let controls = Controls::cook(&plant, s, 0.0);
        ModelPredictor {
            consts: LaneConsts::cook(&plant, &controls),
            controls,
            plant,
            strengths: s,
            shift_m: 0.0,
            substeps,
            h_s: 1.0 / (substeps as f64 * sample_rate_hz),
            substeps2,
            fused: Avx2Fma::detect(),
        }
    }

    fn recook(&mut self) {
        self.controls = Controls::cook(&self.plant, self.strengths, self.shift_m);
        self.consts = LaneConsts::cook(&self.plant, &self.controls);
    }

    #[inline(always)]
    fn rk4(&self, z: &mut State, u: (f64, f64, f64), h_s: f64) {
        #[cfg(target_arch = "x86_64")]
        if let Some(cpu) = self.fused {
            // SAFETY: `cpu` exists, so AVX2 and FMA were detected on this CPU.
            unsafe { rk4_fused(self, cpu, z, u, h_s) };
            return;
        }
        rk4_at::<false>(self, z, u, h_s);
    }
}

impl Predictor for ModelPredictor {
    type State = State;

    fn rest(&self) -> State {
        [0.0; N_STATE]
    }

    #[inline]
    fn step(&self, z: &mut State, u0_v: f64, u1_v: f64) {
        let du = (u1_v - u0_v) / self.substeps as f64;
        for k in 0..self.substeps {
            let a = u0_v + du * k as f64;
            self.rk4(z, (a, a + 0.5 * du, a + du), self.h_s);
        }
    }

    #[inline]
    fn step2(&self, z: &mut State, u0_v: f64, u1_v: f64, u2_v: f64) {
        if self.substeps2 == 1 {
            self.rk4(z, (u0_v, u1_v, u2_v), 2.0 * self.h_s * self.substeps as f64);
        } else {
            self.step(z, u0_v, u1_v);
            self.step(z, u1_v, u2_v);
        }
    }

    #[inline]
    fn excursion_m(z: &State) -> f64 {
        z[idx::X]
    }

    #[inline]
    fn rise_k(z: &State) -> f64 {
        z[idx::TV]
    }

    #[inline]
    fn magnet_rise_k(z: &State) -> f64 {
        z[idx::TM]
    }

    fn thermal_network(&self) -> Option<super::thermal::Network> {
        let [g_tv, inv_ctv, g_tm, inv_ctm, _] = self.plant.thermal;
        Some([g_tv, inv_ctv, g_tm, inv_ctm])
    }

    fn set_played_strength(&mut self, effect: Effect, strength: f64) {
        if strength.is_nan() {
            return;
        }
        let s = strength.clamp(0.0, 1.0);
        if self.strengths[effect.index()] != s {
            self.strengths[effect.index()] = s;
            self.recook();
        }
    }

    fn set_coil_shift_m(&mut self, shift_m: f64) {
        if shift_m.is_finite() && shift_m.clamp(-0.05, 0.05) != self.shift_m {
            self.shift_m = shift_m.clamp(-0.05, 0.05);
            self.recook();
        }
    }
}

/// The textbook linear excursion predictor: `Mms·ẍ = (Bl/Re)·u − (Rms + Bl²/Re)·ẋ − K·x`
/// with the small-signal Bl(0), Kms(0) (plus a sealed box's air stiffness), Mms, Rms, Re;
/// integrated by RK4 at the host rate (the mechanical mode is far below it). See the module
/// docs.
#[derive(Clone, Copy, Debug)]
pub struct SecondOrderPredictor {
    /// Force per volt (N/V), damping (N·s/m), stiffness (N/m), 1/Mms (1/kg).
    force_per_volt: f64,
    damping: f64,
    stiffness: f64,
    inv_mass: f64,
    h_s: f64,
}

/// Substeps of [`SecondOrderPredictor`] per host sample.
const LINEAR_SUBSTEPS: usize = 1;

impl SecondOrderPredictor {
    /// The small-signal predictor of a validated `speaker` at `sample_rate_hz`.
    pub(crate) fn new(speaker: &Speaker, sample_rate_hz: f64) -> SecondOrderPredictor {
        let bl = speaker.bl.value(speaker.coil_shift_m);
        let box_k = match &speaker.enclosure {
            Enclosure::Sealed(chamber) => {
                speaker.sd_m2 * speaker.sd_m2 / chamber.compliance_m3_per_pa()
            }
            _ => 0.0,
        };
        SecondOrderPredictor {
            force_per_volt: bl / speaker.re_ohm,
            damping: speaker.rms_kg_per_s + bl * bl / speaker.re_ohm,
            stiffness: speaker.kms.value(0.0) + box_k,
            inv_mass: 1.0 / speaker.mms_kg,
            h_s: 1.0 / (LINEAR_SUBSTEPS as f64 * sample_rate_hz),
        }
    }

    #[inline(always)]
    fn rate(&self, z: [f64; 2], u: f64) -> [f64; 2] {
        [
            z[1],
            (self.force_per_volt * u - self.damping * z[1] - self.stiffness * z[0]) * self.inv_mass,
        ]
    }
}

impl Predictor for SecondOrderPredictor {
    type State = [f64; 2];

    fn rest(&self) -> [f64; 2] {
        [0.0; 2]
    }

    #[inline]
    fn step(&self, z: &mut [f64; 2], u0_v: f64, u1_v: f64) {
        let du = (u1_v - u0_v) / LINEAR_SUBSTEPS as f64;
        let h = self.h_s;
        let add = |a: [f64; 2], k: [f64; 2], s: f64| [a[0] + s * k[0], a[1] + s * k[1]];
        for n in 0..LINEAR_SUBSTEPS {
            let a = u0_v + du * n as f64;
            let k1 = self.rate(*z, a);
            let k2 = self.rate(add(*z, k1, 0.5 * h), a + 0.5 * du);
            let k3 = self.rate(add(*z, k2, 0.5 * h), a + 0.5 * du);
            let k4 = self.rate(add(*z, k3, h), a + du);
            for j in 0..2 {
                z[j] += h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j]);
            }
        }
        if !(z[0].is_finite() && z[1].is_finite()) {
            *z = [0.0; 2];
        }
    }

    #[inline]
    fn excursion_m(z: &[f64; 2]) -> f64 {
        z[0]
    }

    #[inline]
    fn rise_k(_z: &[f64; 2]) -> f64 {
        0.0
    }
}
