//! Model-based excursion and thermal protection (issue 15): the speaker's own nonlinear model
//! runs ahead of the signal by a look-ahead and a smooth gain keeps the *predicted* peak
//! excursion below `x_limit` and the predicted coil temperature rise below `dT_limit`.
//!
//! How: the drive is delayed by the look-ahead `L` (host samples). Each new sample is given a
//! planned gain (the last one, released toward 1 with the release time) and fed, so gained,
//! to a predictor (a [`Processor`] of the same model at the host rate). When the predictor's
//! excursion — which belongs to the sample `lat` earlier (its filters' latency) — exceeds the
//! target, the gains still in the delay line are lowered: a raised-cosine ramp from the gain
//! going out now to `target/|x|` times the gain of the sample at fault, held after it. Gains
//! are only ever lowered after the predictor saw them, so the speaker gets less than was
//! predicted; the predictor's state errs on the high side (the limiter gives away a little
//! loudness, never the limit). The coil temperature is slow: a thermal gain moves toward
//! `√(dT_target/dT_predicted)` of itself (power ∝ gain²) while the prediction is above the
//! target and releases ten times slower than the excursion gain.
//!
//! The excursion control is a broadband gain, not a dynamic high-pass: the predictor sees the
//! whole nonlinear model (the coil's DC drift, the asymmetric suspension), which a filter
//! designed on the linear model would not, and one gain keeps the signal's timbre; a
//! frequency-selective stage can be added on top of the same predictor.
//!
//! Real-time contract: [`Protector::process`] never allocates, locks or panics; NaN in the
//! drive is passed as silence (as the engine treats it); the latency is
//! [`Protector::latency_samples`].

use super::processor::{EngineError, Output, Oversampling, Processor, ProcessorConfig};
use crate::model::{Speaker, Strengths};
use std::f64::consts::PI;

/// How far repeated detections of one excess may lower a sample's gain below `ratio ×` the
/// gain the predictor was fed for it (docs/protection.md: with 0 the limit holds at the margin
/// but the gain drops to nothing for a moment in each large swing; with 1 — no repeated
/// lowering — Driver B overshoots by 29 %; 0.6 holds both paper drivers within 2 % and keeps
/// the dips above −70 dB).
pub const RELOWER_FLOOR: f64 = 0.6;

/// How far ahead the thermal control projects the coil's predicted rise along its slope (s).
pub const THERMAL_ANTICIPATION_S: f64 = 0.5;

/// Crossfade of [`Protector::set_enabled`] (ms).
pub const BYPASS_FADE_MS: f64 = 20.0;

/// Longest look-ahead (ms).
pub const MAX_LOOKAHEAD_MS: f64 = 100.0;

/// The settings of a protection stage.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ProtectSettings {
    /// Largest allowed |x| (m), > 0.
    pub x_limit_m: f64,
    /// Largest allowed coil temperature rise ΔT_v (K), > 0 (`f64::INFINITY`: no thermal limit).
    pub dt_limit_k: f64,
    /// How far the predictor runs ahead of the signal (ms), within (0, [`MAX_LOOKAHEAD_MS`]];
    /// it is the stage's latency. 10 ms holds both paper drivers on pink noise 12 dB over
    /// their limit's level within 2 % (docs/protection.md); 5 ms lets Driver B overshoot.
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
            lookahead_ms: 10.0,
            release_ms: 200.0,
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
    pub reason: String,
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

/// The protection stage. See the module docs.
pub struct Protector {
    predictor: Processor,
    /// Look-ahead (host samples) and the predictor's latency (host samples), `lat < look`.
    look: usize,
    lat: usize,
    /// Rings of `look + 1`: the drive (V), the planned gain (lowered since) and the gain the
    /// predictor was fed with, of the last `look + 1` samples.
    drive: Vec<f64>,
    plan: Vec<f64>,
    fed: Vec<f64>,
    /// Samples taken in.
    n: usize,
    /// The excursion gain planned for the newest sample, and the thermal gain.
    g_excursion: f64,
    g_thermal: f64,
    /// Per-sample release factors of the excursion and the thermal gain, and the thermal
    /// gain's attack factor.
    release: f64,
    thermal_release: f64,
    thermal_attack: f64,
    x_target_m: f64,
    dt_target_k: f64,
    /// The limits themselves (meters), and the predicted |x| of the sample last sent out.
    x_limit_m: f64,
    dt_limit_k: f64,
    x_out_m: f64,
    margin: f64,
    /// The gain of the last sample sent out, and the smallest since the reset.
    gain_out: f64,
    gain_min: f64,
    /// The predicted rise of the previous sample (K), and the host rate (Hz).
    last_rise_k: f64,
    sample_rate_hz: f64,
    /// How much of the gain is applied (1 = protecting, 0 = bypassed, the drive only
    /// delayed), moving toward `mix_target` by `mix_step` per sample.
    mix: f64,
    mix_target: f64,
    mix_step: f64,
    frame: [super::Frame; 1],
}

impl Protector {
    /// A stage protecting `speaker` (with `strengths`) at `sample_rate_hz`. Allocates.
    pub fn new(
        speaker: &Speaker,
        strengths: Strengths,
        sample_rate_hz: f64,
        settings: &ProtectSettings,
    ) -> Result<Protector, EngineError> {
        let s = settings.clamped();
        let cfg = ProcessorConfig {
            oversampling: Oversampling::Factor(1),
            ..ProcessorConfig::new(sample_rate_hz)
        };
        let mut predictor = Processor::new(speaker, &cfg)?;
        predictor.set_outputs(&[Output::Displacement]);
        predictor.set_strengths(strengths);
        predictor.snap_controls();
        let lat = predictor.latency_samples();
        let look = ((s.lookahead_ms * 1e-3 * sample_rate_hz).round() as usize).max(lat + 1);
        let per_sample = |ms: f64| (-1.0 / (ms * 1e-3 * sample_rate_hz)).exp();
        Ok(Protector {
            predictor,
            look,
            lat,
            drive: vec![0.0; look + 1],
            plan: vec![1.0; look + 1],
            fed: vec![1.0; look + 1],
            n: 0,
            g_excursion: 1.0,
            g_thermal: 1.0,
            release: per_sample(s.release_ms),
            thermal_release: per_sample(10.0 * s.release_ms),
            thermal_attack: per_sample(s.release_ms.min(20.0)),
            x_target_m: s.margin * s.x_limit_m,
            dt_target_k: s.margin * s.dt_limit_k,
            x_limit_m: s.x_limit_m,
            dt_limit_k: s.dt_limit_k,
            x_out_m: 0.0,
            margin: s.margin,
            gain_out: 1.0,
            gain_min: 1.0,
            last_rise_k: 0.0,
            sample_rate_hz,
            mix: 1.0,
            mix_target: 1.0,
            mix_step: 1.0 / (BYPASS_FADE_MS * 1e-3 * sample_rate_hz).max(1.0),
            frame: [super::Frame::default()],
        })
    }

    /// Host samples by which the protected drive lags the input (the look-ahead).
    pub fn latency_samples(&self) -> usize {
        self.look
    }

    /// The gain applied to the last sample sent out (0 … 1): 1 − this is the gain reduction.
    pub fn gain(&self) -> f64 {
        self.gain_out
    }

    /// The smallest gain sent out since the start or the last reset: the deepest reduction.
    pub fn min_gain(&self) -> f64 {
        self.gain_min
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
            self.last_rise_k.max(0.0) / self.dt_limit_k
        } else {
            0.0
        }
    }

    /// Switches the protection on or off while audio runs: off, the drive only goes through
    /// the look-ahead delay (the latency stays, so nothing jumps); the change crossfades over
    /// [`BYPASS_FADE_MS`]. The predictor keeps running either way. Never allocates.
    pub fn set_enabled(&mut self, on: bool) {
        self.mix_target = if on { 1.0 } else { 0.0 };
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
            let k = self.n % len;
            self.drive[k] = if u.is_finite() { f64::from(*u) } else { 0.0 };
            self.plan[k] = 1.0;
            self.fed[k] = 1.0;
            self.n += 1;
        }
    }

    /// The predictor back at rest and the protection switched on, fading in from nothing over
    /// [`BYPASS_FADE_MS`]; the input's history is kept. Never allocates.
    pub fn start_faded_in(&mut self) {
        self.predictor.reset();
        self.g_excursion = 1.0;
        self.g_thermal = 1.0;
        self.last_rise_k = 0.0;
        self.plan.iter_mut().for_each(|v| *v = 1.0);
        self.fed.iter_mut().for_each(|v| *v = 1.0);
        self.mix = 0.0;
        self.mix_target = 1.0;
    }

    /// New limits while audio runs (clamped as [`ProtectSettings::clamped`]; NaN ignored):
    /// the excursion limit (m) and the coil temperature rise limit (K, `f64::INFINITY`:
    /// none). Never allocates.
    pub fn set_limits(&mut self, x_limit_m: f64, dt_limit_k: f64) {
        let s = ProtectSettings {
            x_limit_m: if x_limit_m.is_nan() { self.x_limit_m } else { x_limit_m },
            dt_limit_k: if dt_limit_k.is_nan() { self.dt_limit_k } else { dt_limit_k },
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
        let per_sample = |ms: f64| (-1.0 / (ms * 1e-3 * self.sample_rate_hz)).exp();
        self.release = per_sample(ms);
        self.thermal_release = per_sample(10.0 * ms);
        self.thermal_attack = per_sample(ms.min(20.0));
    }

    /// The strength with which the speaker plays `effect` (what its engine was told), clamped
    /// to `[0, 1]`, for the prediction; smoothed like the engine's controls; NaN ignored.
    /// Never allocates.
    pub fn set_played_strength(&mut self, effect: crate::model::Effect, strength: f64) {
        self.predictor.set_strength(effect, strength);
    }

    /// Returns to rest: no history, gain 1. Never allocates.
    pub fn reset(&mut self) {
        self.predictor.reset();
        self.drive.iter_mut().for_each(|v| *v = 0.0);
        self.plan.iter_mut().for_each(|v| *v = 1.0);
        self.fed.iter_mut().for_each(|v| *v = 1.0);
        self.n = 0;
        self.g_excursion = 1.0;
        self.g_thermal = 1.0;
        self.gain_out = 1.0;
        self.gain_min = 1.0;
        self.last_rise_k = 0.0;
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
        let u = if u.is_finite() { f64::from(u) } else { 0.0 };
        self.g_excursion = 1.0 - (1.0 - self.g_excursion) * self.release;
        let planned = self.g_excursion * self.g_thermal;
        self.drive[n % len] = u;
        self.plan[n % len] = planned;
        self.fed[n % len] = planned;
        self.predictor
            .process(&[(planned * u) as f32], &mut self.frame);
        let f = self.frame[0];
        let x = f.displacement.abs();
        self.x_out_m = x;
        if x > self.x_target_m && n >= self.lat {
            self.lower_plan(n, self.x_target_m / x);
        }
        self.thermal(f.temperature_rise);
        self.n = n + 1;
        if n < self.look {
            return 0.0;
        }
        let k = (n - self.look) % len;
        if self.mix != self.mix_target {
            let d = (self.mix_target - self.mix).clamp(-self.mix_step, self.mix_step);
            self.mix = (self.mix + d).clamp(0.0, 1.0);
        }
        self.gain_out = if self.mix == 1.0 {
            self.plan[k]
        } else {
            1.0 - self.mix * (1.0 - self.plan[k])
        };
        self.gain_min = self.gain_min.min(self.gain_out);
        (self.gain_out * self.drive[k]) as f32
    }

    /// The predicted excursion of sample `n − lat` is `1/ratio` too large: lower the gains
    /// of the samples still in the line, a raised-cosine ramp from the one going out next to
    /// `ratio ×` the gain planned for the sample at fault, held from there to the newest. While
    /// the cone swings on (its inertia: the prediction stays high for a while whatever the
    /// newest gains), each sample lowers the plan again; [`RELOWER_FLOOR`] bounds that at
    /// `RELOWER_FLOOR · ratio ×` the gain the predictor was fed.
    fn lower_plan(&mut self, n: usize, ratio: f64) {
        let len = self.look + 1;
        let fault = n - self.lat;
        let target =
            (ratio * self.plan[fault % len]).max(RELOWER_FLOOR * ratio * self.fed[fault % len]);
        let first = (n + 1).saturating_sub(self.look);
        let from = self.plan[first % len].max(target);
        let span = (fault + 1 - first.min(fault)) as f64;
        for k in first..=n {
            let shape = if k >= fault {
                0.0
            } else {
                0.5 + 0.5 * (PI * (k - first) as f64 / span).cos()
            };
            let cap = target + (from - target) * shape;
            let slot = &mut self.plan[k % len];
            *slot = slot.min(cap);
        }
        self.g_excursion = self.g_excursion.min(target / self.g_thermal.max(1e-12));
    }

    /// Moves the thermal gain toward what keeps the predicted rise at the target; the rise is
    /// projected [`THERMAL_ANTICIPATION_S`] ahead along its present slope (the coil goes on
    /// heating for a while after its power falls).
    fn thermal(&mut self, rise_now_k: f64) {
        if !self.dt_target_k.is_finite() {
            return;
        }
        let slope = (rise_now_k - self.last_rise_k) * self.sample_rate_hz;
        self.last_rise_k = rise_now_k;
        let rise_k = rise_now_k + (slope * THERMAL_ANTICIPATION_S).max(0.0);
        if rise_k > self.dt_target_k {
            let want = self.g_thermal * (self.dt_target_k / rise_k).sqrt();
            self.g_thermal = want + (self.g_thermal - want) * self.thermal_attack;
        } else {
            self.g_thermal = 1.0 - (1.0 - self.g_thermal) * self.thermal_release;
        }
    }
}

impl super::stage::DriveStage for Protector {
    fn latency_samples(&self) -> usize {
        Protector::latency_samples(self)
    }
    fn process(&mut self, input: &[f32], out: &mut [f32]) {
        Protector::process(self, input, out)
    }
}
