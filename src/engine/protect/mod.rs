//! Model-based excursion and thermal protection (issue 15): the speaker's own nonlinear model
//! runs ahead of the signal by a look-ahead and a smooth gain keeps the *predicted* peak
//! excursion below `x_limit` and the predicted coil temperature rise below `dT_limit`.
//!
//! How (docs/protection.md): the drive is delayed by the look-ahead `L = 2H` host samples.
//! The gain is a chain of knots `H` samples apart, joined by raised-cosine ramps, so it moves
//! smoothly and never faster than one ramp per `H`. When the sample of a knot goes out, the
//! next knot's gain is chosen: a [`Predictor`] of the speaker is copied from its state at this
//! knot (the state the speaker is in, since the predictor was fed exactly what went out) and
//! run over the next `2H` samples — all of them already in the delay line — with the ramp to
//! the candidate gain and the candidate held after it. The candidate is the last gain released
//! toward 1 (and capped by the thermal gain); while the predicted peak |x| over the `2H`
//! exceeds the target, it is lowered (the ratio, then the secant through the last two
//! trials), at most [`MAX_TRIALS`] runs. The accepted run's state at the next knot is where
//! the speaker will be: nothing the speaker gets is ever left out of the prediction, which is
//! what let the first version of this stage drift from the truth (its gains were lowered
//! after the predictor had seen them).
//!
//! The coil temperature is slow: at every knot a thermal gain caps the candidate, the
//! largest that keeps the coil's rise within its target over the next seconds by the
//! model's own thermal network ([`thermal`]).
//!
//! The excursion control is a broadband gain, not a dynamic high-pass: the predictor is the
//! whole nonlinear model (the coil's DC drift, the asymmetric suspension), which a filter
//! designed on the linear model is not, and one gain keeps the signal's timbre.
//!
//! Real-time contract: [`Protector::process`] never allocates, locks or panics; NaN in the
//! drive is passed as silence (as the engine treats it); the latency is
//! [`Protector::latency_samples`]. The work comes in bursts: each knot runs the predictor over
//! `2H` samples one to [`MAX_TRIALS`] times, on the sample the knot goes out.

pub(crate) mod oracle;
pub(crate) mod predictor;
pub(crate) mod thermal;

pub use predictor::{ModelPredictor, Predictor, SecondOrderPredictor};

use super::processor::EngineError;
use crate::model::{Effect, Speaker, Strengths};
use std::f64::consts::PI;

/// Most predictor runs per knot.
pub(crate) const MAX_TRIALS: usize = 4;

/// Time constant with which the thermal gain moves toward what holds the coil (ms).
pub(crate) const THERMAL_ATTACK_MS: f64 = 200.0;

/// Crossfade of [`Protector::set_enabled`] (ms).
pub(crate) const BYPASS_FADE_MS: f64 = 20.0;

/// Longest look-ahead (ms).
pub const MAX_LOOKAHEAD_MS: f64 = 200.0;

/// The settings of a protection stage.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ProtectSettings {
    /// Largest allowed |x| (m), > 0.
    pub x_limit_m: f64,
    /// Largest allowed coil temperature rise ΔT_v (K), > 0 (`f64::INFINITY`: no thermal limit).
    pub dt_limit_k: f64,
    /// How far the predictor runs ahead of the signal (ms), within (0, [`MAX_LOOKAHEAD_MS`]];
    /// it is the stage's latency, and half of it is the gain's fastest ramp
    /// (docs/protection.md).
    pub lookahead_ms: f64,
    /// Time constant with which the gain returns toward 1 (ms), > 0.
    pub release_ms: f64,
    /// The predicted excursion is held at `margin · x_limit` (0.5 … 1): room for the
    /// prediction's own error.
    pub margin: f64,
}

impl Default for ProtectSettings {
    fn default() -> Self {
        Self {
            x_limit_m: 0.005,
            dt_limit_k: f64::INFINITY,
            lookahead_ms: 100.0,
            release_ms: 300.0,
            margin: 0.97,
        }
    }
}

/// A protection setting that is not usable: which one and why.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("protection setting `{field}`: {reason}")]
pub struct ProtectError {
    /// The setting (`x`, `dT`, `lookahead`, `release`, `margin`, or the text's item).
    pub field: String,
    /// What is wrong.
    pub(crate) reason: String,
}

fn bad(field: &str, reason: impl Into<String>) -> ProtectError {
    ProtectError {
        field: field.into(),
        reason: reason.into(),
    }
}

impl ProtectSettings {
    /// Parses `x=6mm,dT=100K[,lookahead=10ms,release=200ms,margin=0.97]` (`x` is required;
    /// units as shown, `x` also in `m`). Validated.
    pub fn parse(text: &str) -> Result<ProtectSettings, ProtectError> {
        let mut s = ProtectSettings::default();
        let mut has_x = false;
        for item in text.split(',').map(str::trim).filter(|i| !i.is_empty()) {
            let (key, value) = item
                .split_once('=')
                .ok_or_else(|| bad(item, "write key=value, e.g. x=6mm"))?;
            let (key, value) = (key.trim(), value.trim().to_ascii_lowercase());
            let number = |unit: &str, scale: f64| -> Result<f64, ProtectError> {
                value
                    .strip_suffix(unit)
                    .unwrap_or(&value)
                    .trim()
                    .parse::<f64>()
                    .map(|v| v * scale)
                    .map_err(|_| bad(key, format!("`{value}` is not a number of {unit}")))
            };
            match key.to_ascii_lowercase().as_str() {
                "x" | "xmax" => {
                    s.x_limit_m = if value.ends_with("mm") {
                        number("mm", 1e-3)?
                    } else {
                        number("m", 1.0)?
                    };
                    has_x = true;
                }
                "dt" | "temperature" => s.dt_limit_k = number("k", 1.0)?,
                "lookahead" => s.lookahead_ms = number("ms", 1.0)?,
                "release" => s.release_ms = number("ms", 1.0)?,
                "margin" => s.margin = number("", 1.0)?,
                _ => {
                    return Err(bad(
                        key,
                        "unknown setting (known: x, dT, lookahead, release, margin)",
                    ))
                }
            }
        }
        if !has_x {
            return Err(bad("x", "the excursion limit is required, e.g. x=6mm"));
        }
        s.validate()?;
        Ok(s)
    }

    /// Refuses settings the stage cannot honour, naming the setting.
    pub fn validate(&self) -> Result<(), ProtectError> {
        if !(self.x_limit_m.is_finite() && self.x_limit_m > 0.0 && self.x_limit_m < 0.1) {
            return Err(bad(
                "x",
                format!("must be within (0, 100) mm, is {} m", self.x_limit_m),
            ));
        }
        if self.dt_limit_k.is_nan() || self.dt_limit_k <= 0.0 {
            return Err(bad("dT", format!("must be > 0 K, is {}", self.dt_limit_k)));
        }
        if !(self.lookahead_ms > 0.0 && self.lookahead_ms <= MAX_LOOKAHEAD_MS) {
            return Err(bad(
                "lookahead",
                format!(
                    "must be within (0, {MAX_LOOKAHEAD_MS}] ms, is {}",
                    self.lookahead_ms
                ),
            ));
        }
        if !(self.release_ms.is_finite() && self.release_ms > 0.0) {
            return Err(bad(
                "release",
                format!("must be > 0 ms, is {}", self.release_ms),
            ));
        }
        if !(self.margin >= 0.5 && self.margin <= 1.0) {
            return Err(bad(
                "margin",
                format!("must be within [0.5, 1], is {}", self.margin),
            ));
        }
        Ok(())
    }

    /// The nearest usable settings (the plugin's parameters are clamped, never refused).
    pub fn clamped(&self) -> ProtectSettings {
        let or = |v: f64, lo: f64, hi: f64, default: f64| {
            if v.is_nan() {
                default
            } else {
                v.clamp(lo, hi)
            }
        };
        let d = ProtectSettings::default();
        ProtectSettings {
            x_limit_m: or(self.x_limit_m, 1e-5, 0.099, d.x_limit_m),
            dt_limit_k: or(self.dt_limit_k, 0.1, f64::INFINITY, d.dt_limit_k),
            lookahead_ms: or(self.lookahead_ms, 0.1, MAX_LOOKAHEAD_MS, d.lookahead_ms),
            release_ms: or(self.release_ms, 0.1, 1e6, d.release_ms),
            margin: or(self.margin, 0.5, 1.0, d.margin),
        }
    }
}

/// The protection stage, predicting with `P` (the speaker's nonlinear model by default). See
/// the module docs.
pub struct Protector<P: Predictor = ModelPredictor> {
    predictor: P,
    /// Knot spacing `H` and look-ahead `2H` (host samples).
    hop: usize,
    look: usize,
    /// Ring of `look + 1`: the drive (V) of the last `look + 1` samples.
    drive: Vec<f64>,
    /// The raised-cosine ramp at the `hop + 1` samples of a knot spacing (0 … 1).
    ramp: Vec<f64>,
    /// Ring of `look + 1`: the predicted |x| (m) of the samples of the accepted runs.
    predicted_x: Vec<f64>,
    /// Samples taken in.
    n: usize,
    /// The gains of the knot before the one going out, of that one, and of the next.
    g_before: f64,
    g_from: f64,
    g_to: f64,
    /// The predictor's state at the knot going out and, from the accepted run, at the next.
    z_knot: P::State,
    z_next: P::State,
    /// The thermal gain (`None`: a predictor without temperature).
    thermal: Option<thermal::ThermalPlanner>,
    /// The excursion gain's per-knot release factor.
    release: f64,
    /// The peak |x| (m) of the accepted run's hold part (the next run's first half, at the
    /// gain it held): the first guess of the next knot does not raise the gain past what
    /// that allows.
    hold_peak_m: f64,
    x_target_m: f64,
    dt_target_k: f64,
    /// The limits themselves (meters) and the margin.
    x_limit_m: f64,
    dt_limit_k: f64,
    margin: f64,
    /// The gain of the last sample sent out, and the smallest since the reset.
    gain_out: f64,
    gain_min: f64,
    /// The predicted |x| of the sample last sent out (m); the predicted rise at the knot going
    /// out (K).
    x_out_m: f64,
    rise_k: f64,
    sample_rate_hz: f64,
    /// How much of the gain is applied (1 = protecting, 0 = bypassed, the drive only
    /// delayed), moving toward `mix_target` by `mix_step` per sample.
    mix: f64,
    mix_target: f64,
    mix_step: f64,
    /// Predictor runs made (a measure of the stage's cost).
    runs: u64,
}

impl Protector<ModelPredictor> {
    /// A stage protecting `speaker` (with `strengths`) at `sample_rate_hz`, predicting with
    /// its whole nonlinear model. Allocates.
    pub fn new(
        speaker: &Speaker,
        strengths: Strengths,
        sample_rate_hz: f64,
        settings: &ProtectSettings,
    ) -> Result<Protector, EngineError> {
        check_rate(sample_rate_hz)?;
        speaker.validate().map_err(EngineError::InvalidSpeaker)?;
        let predictor = ModelPredictor::new(speaker, strengths, sample_rate_hz);
        Ok(Protector::with_predictor(
            predictor,
            sample_rate_hz,
            settings,
        ))
    }
}

impl Protector<SecondOrderPredictor> {
    /// The same stage predicting with the textbook linear X/U model of `speaker` (the
    /// baseline the nonlinear stage is measured against; it knows no temperature, so its
    /// thermal limit never acts). Allocates.
    pub fn linear(
        speaker: &Speaker,
        sample_rate_hz: f64,
        settings: &ProtectSettings,
    ) -> Result<Protector<SecondOrderPredictor>, EngineError> {
        check_rate(sample_rate_hz)?;
        speaker.validate().map_err(EngineError::InvalidSpeaker)?;
        let predictor = SecondOrderPredictor::new(speaker, sample_rate_hz);
        Ok(Protector::with_predictor(
            predictor,
            sample_rate_hz,
            settings,
        ))
    }
}

fn check_rate(fs: f64) -> Result<(), EngineError> {
    if fs.is_finite() && (1_000.0..=1_000_000.0).contains(&fs) {
        Ok(())
    } else {
        Err(EngineError::InvalidConfig(format!(
            "sample_rate_hz must be within 1 kHz … 1 MHz, is {fs}"
        )))
    }
}

/// The knot spacing (host samples) of a look-ahead (ms) at `sample_rate_hz`: half of it (the
/// rest is [`verify_samples`]), rounded to an even number (the predictor strides two samples
/// at a time), at least 2.
pub fn hop_samples(lookahead_ms: f64, sample_rate_hz: f64) -> usize {
    2 * ((0.25 * lookahead_ms * 1e-3 * sample_rate_hz).round() as usize).max(1)
}

/// How far past the next knot a run checks the held gain (host samples): one knot spacing,
/// which is what lets the next knot's decision find a gain that holds (half of it let Driver
/// B pass its limit by 3 % on music-like bursts; docs/protection.md).
pub(crate) fn verify_samples(hop: usize) -> usize {
    hop
}

/// The raised-cosine ramp from 0 at `t = 0` to 1 at `t = 1`.
#[inline(always)]
fn ramp(t: f64) -> f64 {
    0.5 - 0.5 * (PI * t).cos()
}

impl<P: Predictor> Protector<P> {
    /// The stage around any predictor (`settings` clamped). Allocates.
    pub(crate) fn with_predictor(
        predictor: P,
        sample_rate_hz: f64,
        settings: &ProtectSettings,
    ) -> Protector<P> {
        let s = settings.clamped();
        let hop = hop_samples(s.lookahead_ms, sample_rate_hz);
        let look = hop + verify_samples(hop);
        let rest = predictor.rest();
        let knot_s = hop as f64 / sample_rate_hz;
        let thermal = predictor
            .thermal_network()
            .map(|net| thermal::ThermalPlanner::new(net, knot_s));
        let mut p = Protector {
            predictor,
            hop,
            look,
            drive: vec![0.0; look + 1],
            ramp: (0..=hop).map(|k| ramp(k as f64 / hop as f64)).collect(),
            predicted_x: vec![0.0; look + 1],
            n: 0,
            g_before: 1.0,
            g_from: 1.0,
            g_to: 1.0,
            z_knot: rest,
            z_next: rest,
            thermal,
            release: 0.0,
            hold_peak_m: 0.0,
            x_target_m: 0.0,
            dt_target_k: 0.0,
            x_limit_m: 0.0,
            dt_limit_k: 0.0,
            margin: s.margin,
            gain_out: 1.0,
            gain_min: 1.0,
            x_out_m: 0.0,
            rise_k: 0.0,
            sample_rate_hz,
            mix: 1.0,
            mix_target: 1.0,
            mix_step: 1.0 / (BYPASS_FADE_MS * 1e-3 * sample_rate_hz).max(1.0),
            runs: 0,
        };
        p.set_limits(s.x_limit_m, s.dt_limit_k);
        p.set_release_ms(s.release_ms);
        p
    }

    /// Host samples by which the protected drive lags the input (the look-ahead, `2H`).
    pub fn latency_samples(&self) -> usize {
        self.look
    }

    /// The knot spacing `H` (host samples): the gain's fastest ramp.
    pub fn hop_samples(&self) -> usize {
        self.hop
    }

    /// The gain applied to the last sample sent out (0 … 1): 1 − this is the gain reduction.
    pub fn gain(&self) -> f64 {
        self.gain_out
    }

    /// The smallest gain sent out since the start or the last reset: the deepest reduction.
    pub fn min_gain(&self) -> f64 {
        self.gain_min
    }

    /// Predictor runs of `2H` samples made since the start or the last reset (one to
    /// [`MAX_TRIALS`] per knot): what the stage costs.
    pub fn predictor_runs(&self) -> u64 {
        self.runs
    }

    /// How close the predicted excursion of the sample last sent out is to the limit:
    /// |x| / `x_limit` (≥ 0; a meter).
    pub fn excursion_ratio(&self) -> f64 {
        self.x_out_m / self.x_limit_m
    }

    /// How close the predicted coil temperature rise is to its limit: ΔT_v / `dT_limit`
    /// (≥ 0; 0 without a thermal limit; a meter).
    pub fn temperature_ratio(&self) -> f64 {
        if self.dt_limit_k.is_finite() {
            self.rise_k.max(0.0) / self.dt_limit_k
        } else {
            0.0
        }
    }

    /// Whether the protection is off and its crossfade over: the output is then the input
    /// delayed by the latency, and a host may stop running the stage (feeding it with
    /// [`Protector::feed_bypassed`]) and call [`Protector::start_faded_in`] to take it up
    /// again.
    pub fn is_bypassed(&self) -> bool {
        self.mix == 0.0 && self.mix_target == 0.0
    }

    /// While bypassed and not run: keeps the input's history (V), so that
    /// [`Protector::start_faded_in`] goes on from the delayed drive seamlessly. Never
    /// allocates.
    pub fn feed_bypassed(&mut self, input: &[f32]) {
        let len = self.look + 1;
        for u in input {
            self.drive[self.n % len] = if u.is_finite() { f64::from(*u) } else { 0.0 };
            self.n += 1;
        }
    }

    /// The predictor back at rest and the protection switched on, fading in from nothing over
    /// [`BYPASS_FADE_MS`]; the input's history is kept. Never allocates.
    pub fn start_faded_in(&mut self) {
        self.rest_model();
        self.mix = 0.0;
        self.mix_target = 1.0;
    }

    /// Switches the protection on or off while audio runs: off, the drive only goes through
    /// the look-ahead delay (the latency stays, so nothing jumps); the change crossfades over
    /// [`BYPASS_FADE_MS`]. The predictor keeps running either way, fed what goes out. Never
    /// allocates.
    pub fn set_enabled(&mut self, on: bool) {
        self.mix_target = if on { 1.0 } else { 0.0 };
    }

    /// New limits while audio runs (clamped as [`ProtectSettings::clamped`]; NaN ignored):
    /// the excursion limit (m) and the coil temperature rise limit (K, `f64::INFINITY`:
    /// none). They act from the next knot on. Never allocates.
    pub fn set_limits(&mut self, x_limit_m: f64, dt_limit_k: f64) {
        let keep = |new: f64, old: f64| if new.is_nan() { old } else { new };
        let s = ProtectSettings {
            x_limit_m: keep(x_limit_m, self.x_limit_m),
            dt_limit_k: keep(dt_limit_k, self.dt_limit_k),
            margin: self.margin,
            ..ProtectSettings::default()
        }
        .clamped();
        self.x_limit_m = s.x_limit_m;
        self.dt_limit_k = s.dt_limit_k;
        self.x_target_m = s.margin * s.x_limit_m;
        self.dt_target_k = s.margin * s.dt_limit_k;
    }

    /// A new release time (ms, clamped as [`ProtectSettings::clamped`]; NaN ignored). Never
    /// allocates.
    pub fn set_release_ms(&mut self, release_ms: f64) {
        if release_ms.is_nan() {
            return;
        }
        let ms = release_ms.clamp(0.1, 1e6);
        let per_knot = |ms: f64| (-(self.hop as f64) / (ms * 1e-3 * self.sample_rate_hz)).exp();
        self.release = per_knot(ms);
        let (attack, release) = (per_knot(THERMAL_ATTACK_MS), per_knot(10.0 * ms));
        if let Some(t) = &mut self.thermal {
            t.set_factors(attack, release);
        }
    }

    /// The strength with which the speaker plays `effect` (what its engine was told), clamped
    /// to `[0, 1]`, for the prediction (from the next knot on); NaN ignored. Never allocates.
    pub fn set_played_strength(&mut self, effect: Effect, strength: f64) {
        self.predictor.set_played_strength(effect, strength);
    }

    /// Runtime coil shift (m, added to the preset's, clamped to ±50 mm as the engine's), for
    /// the prediction (from the next knot on); NaN ignored. Never allocates.
    pub fn set_coil_shift_m(&mut self, shift_m: f64) {
        self.predictor.set_coil_shift_m(shift_m);
    }

    /// Returns to rest: no history, gain 1, the on/off crossfade at its end. Never allocates.
    pub fn reset(&mut self) {
        self.mix = self.mix_target;
        self.drive.iter_mut().for_each(|v| *v = 0.0);
        self.n = 0;
        self.rest_model();
        self.gain_min = 1.0;
        self.runs = 0;
    }

    fn rest_model(&mut self) {
        self.z_knot = self.predictor.rest();
        self.z_next = self.z_knot;
        self.predicted_x.iter_mut().for_each(|v| *v = 0.0);
        self.g_before = 1.0;
        self.g_from = 1.0;
        self.g_to = 1.0;
        if let Some(t) = &mut self.thermal {
            t.reset();
        }
        self.hold_peak_m = 0.0;
        self.gain_out = 1.0;
        self.x_out_m = 0.0;
        self.rise_k = 0.0;
    }

    /// Protects a block of drive (V): `out[k]` is the protected drive `latency_samples()`
    /// samples earlier. Never allocates, locks or panics; non-finite input is silence.
    pub fn process(&mut self, input: &[f32], out: &mut [f32]) {
        for (u, o) in input.iter().zip(out.iter_mut()) {
            *o = self.tick(*u);
        }
    }

    fn tick(&mut self, u: f32) -> f32 {
        let len = self.look + 1;
        let n = self.n;
        self.drive[n % len] = if u.is_finite() { f64::from(u) } else { 0.0 };
        self.n = n + 1;
        if n < self.look {
            return 0.0;
        }
        let m = n - self.look;
        let phase = m % self.hop;
        if phase == 0 {
            if m > 0 {
                self.z_knot = self.z_next;
                self.g_from = self.g_to;
            }
            self.plan_next_knot(m);
        }
        if self.mix != self.mix_target {
            let d = (self.mix_target - self.mix).clamp(-self.mix_step, self.mix_step);
            self.mix = (self.mix + d).clamp(0.0, 1.0);
        }
        let g = self.g_from + (self.g_to - self.g_from) * self.ramp[phase];
        self.gain_out = 1.0 - self.mix * (1.0 - g);
        self.gain_min = self.gain_min.min(self.gain_out);
        self.x_out_m = self.predicted_x[m % len];
        (self.gain_out * self.drive[m % len]) as f32
    }

    /// Chooses the gain of the knot `H` after output sample `m` (whose knot gain is `g_from`
    /// and predictor state `z_knot`). See the module docs.
    fn plan_next_knot(&mut self, m: usize) {
        let g_thermal = self.thermal_knot();
        let mut candidate = (1.0 - (1.0 - self.g_from) * self.release).min(g_thermal);
        if self.hold_peak_m > 0.0 {
            candidate = candidate.min(self.g_from * self.x_target_m / self.hold_peak_m);
        }
        let mut trials: [(f64, f64); 2] = [(f64::NAN, f64::NAN); 2];
        let mut c = candidate;
        for trial in 0..MAX_TRIALS {
            let peak = self.run(m, c);
            if peak <= self.x_target_m || trial + 1 == MAX_TRIALS {
                break;
            }
            trials = [trials[1], (c, peak)];
            let (c0, p0) = trials[0];
            let (c1, p1) = trials[1];
            let next = if trial > 0 && p1 != p0 && (c1 - c0).abs() > 1e-9 {
                // The secant through the last two: the peak is about affine in the gain (the
                // cone's momentum at the knot is the part no gain changes).
                c1 + (self.x_target_m - p1) * (c1 - c0) / (p1 - p0)
            } else {
                c1 * self.x_target_m / p1
            };
            // At most −12 dB per run: where lowering hardly moves the peak (the cone's
            // momentum at the knot), the secant would cut the gain to nothing for no gain.
            c = if next.is_finite() {
                next.clamp(0.25 * c1, 0.98 * c1)
            } else {
                0.25 * c1
            };
        }
        self.g_to = c;
    }

    /// Runs the predictor from the knot at output sample `m` over the next `2H` samples with
    /// the ramp from `g_from` to `gain` and `gain` held after it; keeps the state at the next
    /// knot and the predicted |x| of the ramp's samples. Returns the peak |x| (m).
    fn run(&mut self, m: usize, gain: f64) -> f64 {
        self.runs += 1;
        let len = self.look + 1;
        let hop = self.hop;
        let (g_from, mix_now, mix_target, mix_step) =
            (self.g_from, self.mix, self.mix_target, self.mix_step);
        let mixing = mix_now != mix_target;
        // The drive the speaker gets at sample k of the run (V).
        let drive = &self.drive;
        let ramp = &self.ramp;
        let start = m % len;
        let eff = |k: usize| {
            let g = if k >= hop {
                gain
            } else {
                g_from + (gain - g_from) * ramp[k]
            };
            let g = if mixing {
                let d = (mix_target - mix_now).clamp(-(k as f64) * mix_step, k as f64 * mix_step);
                1.0 - (mix_now + d).clamp(0.0, 1.0) * (1.0 - g)
            } else {
                1.0 - mix_now * (1.0 - g)
            };
            let at = start + k;
            g * drive[if at >= len { at - len } else { at }]
        };
        let mut z = self.z_knot;
        let mut peak = 0.0f64;
        let mut hold_peak = 0.0f64;
        let mut u0 = eff(0);
        let mut z_next = z;
        for k in (2..=self.look).step_by(2) {
            let (u1, u2) = (eff(k - 1), eff(k));
            self.predictor.step2(&mut z, u0, u1, u2);
            u0 = u2;
            let x = P::excursion_m(&z).abs();
            peak = peak.max(x);
            if k > hop {
                hold_peak = hold_peak.max(x);
            } else {
                // The meter: the stride's excursion for both of its samples.
                let at = start + k;
                let i = if at >= len { at - len } else { at };
                self.predicted_x[i] = x;
                self.predicted_x[if i == 0 { len - 1 } else { i - 1 }] = x;
                if k == hop {
                    z_next = z;
                }
            }
        }
        self.z_next = z_next;
        self.hold_peak_m = hold_peak;
        peak
    }

    /// The thermal gain at the knot going out (see [`thermal`]).
    fn thermal_knot(&mut self) -> f64 {
        self.rise_k = P::rise_k(&self.z_knot);
        let magnet = P::magnet_rise_k(&self.z_knot);
        // The mean square of the raised-cosine ramp that led here, from the last knot's gain.
        let (a, b) = (self.g_before, self.g_from);
        let gain_sq = (3.0 * a * a + 2.0 * a * b + 3.0 * b * b) / 8.0;
        self.g_before = self.g_from;
        match &mut self.thermal {
            Some(t) => t.knot(self.rise_k, magnet, gain_sq, self.dt_target_k),
            None => 1.0,
        }
    }
}

impl<P: Predictor> super::stage::DriveStage for Protector<P> {
    fn latency_samples(&self) -> usize {
        Protector::latency_samples(self)
    }
    fn process(&mut self, input: &[f32], out: &mut [f32]) {
        Protector::process(self, input, out)
    }
}
