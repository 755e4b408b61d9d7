//! The output-error objective: simulate the model with the measured
//! voltage, compare every measured channel on a sample mask, after the
//! channel's nuisance delay and (optionally) least-squares gain.
//!
//! Residual of channel c at sample n: `w_c·(m_c[n] − g_c·p_c[n − d_c])` with
//! `w_c = 10^((−70 − floor_c)/20)/(rms_c·√N)`: the residual in units of the channel's own
//! noise (its floor from the silences, dB re its RMS), so the cost `½Σr²` is the maximum-
//! likelihood one, and a channel at a −70 dB floor weighs as its normalised RMS error. A penalty keeps Bl, Kms and Le above
//! 5 % of their rest values over the covered range (never unphysical curves).

use super::params::ParamMap;
use crate::compare::{align, fft, ratio_db};
use crate::engine::{EngineError, Frame, Output, Processor, ProcessorConfig};
use crate::lm::Residuals;
use crate::measurement::recording::{Mask, Recording};
use crate::model::Speaker;
use std::sync::{Arc, Mutex, OnceLock};

/// The noise floor (dB re the channel's RMS) at which a channel's residual weighs as its
/// normalised RMS error; a channel without silences to measure its floor is taken to be here.
pub(crate) const REFERENCE_FLOOR_DB: f64 = -70.0;

/// Relative floor for positive curves inside the covered range.
pub(crate) const MIN_RELATIVE_CURVE: f64 = 0.05;

/// A processor for `s` with `outputs` on and `st` applied at once (no ramps).
fn prepared(
    s: &Speaker,
    cfg: &ProcessorConfig,
    st: crate::model::Strengths,
    outputs: &[Output],
) -> Result<Processor, EngineError> {
    let mut p = Processor::new(s, cfg)?;
    p.set_outputs(outputs);
    p.set_strengths(st);
    p.snap_controls();
    Ok(p)
}

/// Renders `volts` through `p`, giving up as soon as the engine reports a divergence (an
/// unphysical trial step of the optimiser): the result is then all-NaN frames, which the
/// objective scores as a bad step.
fn render_or_nan(p: &mut Processor, volts: &[f32]) -> Vec<Frame> {
    crate::engine::render_until(p, volts, |p| p.meters().divergence_count() > 0).unwrap_or_else(
        || {
            let bad = Frame {
                current: f64::NAN,
                displacement: f64::NAN,
                ..Frame::default()
            };
            vec![bad; volts.len()]
        },
    )
}

/// Like [`render_offline`], but gives up as soon as the engine reports a
/// divergence (an unphysical trial step of the optimiser): the result is
/// then all-NaN frames, which the objective scores as a bad step.
pub(crate) fn render_checked(
    s: &Speaker,
    cfg: &ProcessorConfig,
    st: crate::model::Strengths,
    volts: &[f32],
    outputs: &[Output],
) -> Result<Vec<Frame>, EngineError> {
    Ok(render_or_nan(&mut prepared(s, cfg, st, outputs)?, volts))
}

/// A trial model of the optimiser whose stability needs more than this many times the
/// internal rate of the first model it evaluated (the start of its run) is a bad step, not a
/// render: `Oversampling::Auto` raises the rate with the model's fastest eigenvalue (up to
/// 256×), so a wild step (an inductance near zero, a creep branch at megahertz) would cost a
/// hundred ordinary renders, and one such step made a diagnosis of P4 take minutes.
pub const MAX_TRIAL_FACTOR_GROWTH: usize = 4;

/// The oversampling factor the engine would run `s` at under `cfg` (`None`: it refuses the
/// model), the quantity [`MAX_TRIAL_FACTOR_GROWTH`] bounds. Allocates (builds a processor).
pub fn required_factor(s: &Speaker, cfg: &ProcessorConfig) -> Option<usize> {
    Processor::new(s, cfg)
        .ok()
        .map(|p| p.oversampling_factor() as usize)
}

/// Per-channel errors (dB) and gains.
pub(crate) type ErrorsAndGains = (Vec<(Output, f64)>, Vec<f64>);

/// The last simulation: physical parameters and the raw predicted channels.
type LastRun = (Vec<f64>, Arc<Vec<Vec<f64>>>);

/// The objective of one fit.
pub struct Objective<'a> {
    /// Parameter vector → model.
    pub(crate) map: &'a ParamMap,
    /// The measurement.
    pub(crate) rec: &'a Recording,
    /// Voltage for the engine.
    pub(crate) volts: Vec<f32>,
    /// Engine configuration.
    pub(crate) config: ProcessorConfig,
    /// Samples compared.
    pub(crate) mask: &'a Mask,
    /// Nuisance delay per channel (samples), in `rec.channels` order.
    pub(crate) delays_samples: Vec<f64>,
    /// Estimate a gain per channel at every evaluation (least squares, clamped to
    /// ±`gain_tolerance` of 1; the reference channel keeps 1).
    pub(crate) estimate_gain: bool,
    /// Calibration tolerance of the estimated gains.
    pub(crate) gain_tolerance: f64,
    /// Index (in `rec.channels`) of the reference channel whose gain is 1.
    pub(crate) reference_channel: Option<usize>,
    /// Largest |delay|, samples.
    pub(crate) max_delay_samples: f64,
    /// The delays are optimiser parameters: the vector is `[physics…, delay per channel…]`.
    /// Their Jacobian columns reuse the last simulation (no engine run).
    pub(crate) delay_params: bool,
    weights: Vec<f64>,
    last: Mutex<Option<LastRun>>,
    /// Largest oversampling factor a trial may need: [`MAX_TRIAL_FACTOR_GROWTH`] × the factor
    /// of the first model [`Objective::raw`] simulated.
    trial_factor_limit: OnceLock<usize>,
}

impl<'a> Objective<'a> {
    /// A new objective; delays start at zero (see [`Objective::estimate_delays`]).
    pub fn new(
        map: &'a ParamMap,
        rec: &'a Recording,
        mask: &'a Mask,
        config: ProcessorConfig,
        opts: &super::FitOptions,
    ) -> Self {
        let n = mask.len().max(1) as f64;
        // Maximum likelihood: each channel's residual in units of its own noise (the floor
        // from the silences), so a noisier channel (a microphone at −60 dB against sensors
        // at −70 dB) counts for what it can tell. Scaled so a channel at the reference floor
        // weighs as its normalised RMS error.
        let floors = super::excerpt::noise_floors_db(rec);
        let weights = rec
            .channels
            .iter()
            .zip(floors)
            .map(|((_, d), floor)| {
                let ms = mask.indices.iter().map(|&i| d[i] * d[i]).sum::<f64>() / n;
                let f = floor.unwrap_or(REFERENCE_FLOOR_DB).clamp(-100.0, -20.0);
                10f64.powf((REFERENCE_FLOOR_DB - f) / 20.0) / (ms.sqrt().max(1e-300) * n.sqrt())
            })
            .collect();
        Objective {
            map,
            rec,
            volts: rec.voltage_f32(),
            config,
            mask,
            delays_samples: vec![0.0; rec.channels.len()],
            estimate_gain: opts.estimate_gain,
            gain_tolerance: opts.gain_tolerance,
            reference_channel: rec
                .channels
                .iter()
                .position(|(c, _)| *c == Output::Displacement)
                .or_else(|| rec.channels.iter().position(|(c, _)| *c == Output::Current)),
            max_delay_samples: opts.max_delay_samples,
            delay_params: false,
            weights,
            last: Mutex::new(None),
            trial_factor_limit: OnceLock::new(),
        }
    }

    /// Simulate the model of parameter vector `v`.
    pub(crate) fn simulate(&self, v: &[f64]) -> Result<Vec<Frame>, EngineError> {
        self.simulate_speaker(&self.map.speaker(v))
    }

    /// Simulate a given speaker with the map's strengths, with the microphone where the
    /// recording's set-up has it ([`Recording::speaker_at_setup`]).
    pub(crate) fn simulate_speaker(&self, s: &Speaker) -> Result<Vec<Frame>, EngineError> {
        let outputs: Vec<Output> = self.rec.channels.iter().map(|(c, _)| *c).collect();
        let s = self.rec.speaker_at_setup(s);
        render_checked(&s, &self.config, self.map.strengths, &self.volts, &outputs)
    }

    /// [`Objective::simulate_speaker`] for a trial of the optimiser: `None` when the model
    /// cannot be built or needs more than the trial factor limit
    /// ([`MAX_TRIAL_FACTOR_GROWTH`]).
    fn simulate_trial(&self, s: &Speaker) -> Option<Vec<Frame>> {
        let outputs: Vec<Output> = self.rec.channels.iter().map(|(c, _)| *c).collect();
        let s = self.rec.speaker_at_setup(s);
        let mut p = prepared(&s, &self.config, self.map.strengths, &outputs).ok()?;
        let factor = p.oversampling_factor() as usize;
        let limit = *self
            .trial_factor_limit
            .get_or_init(|| factor * MAX_TRIAL_FACTOR_GROWTH);
        if factor > limit {
            return None;
        }
        Some(render_or_nan(&mut p, &self.volts))
    }

    /// Number of physical parameters.
    pub(crate) fn n_physical(&self) -> usize {
        self.map.params.len()
    }

    /// Split a vector into its physical part and the delays it carries (or the fixed ones).
    pub(crate) fn split<'v>(&'v self, v: &'v [f64]) -> (&'v [f64], &'v [f64]) {
        let n = self.n_physical();
        if self.delay_params && v.len() == n + self.rec.channels.len() {
            (&v[..n], &v[n..])
        } else {
            (&v[..n.min(v.len())], &self.delays_samples)
        }
    }

    /// The raw (undelayed) predicted channels of physical parameters `phys`;
    /// `None` when the model is unphysical or diverged. Reuses the last run.
    fn raw(&self, phys: &[f64]) -> Option<Arc<Vec<Vec<f64>>>> {
        if let Some((k, r)) = self.last.lock().ok()?.as_ref() {
            if k.as_slice() == phys {
                return Some(r.clone());
            }
        }
        let s = self.map.speaker(phys);
        if self.penalty(&s) > 0.0 {
            return None;
        }
        let frames = self.simulate_trial(&s)?;
        if !frames
            .iter()
            .all(|f| f.current.is_finite() && f.displacement.is_finite())
        {
            return None;
        }
        let raw: Arc<Vec<Vec<f64>>> = Arc::new(
            self.rec
                .channels
                .iter()
                .map(|(c, _)| frames.iter().map(|f| c.of(f)).collect())
                .collect(),
        );
        if let Ok(mut g) = self.last.lock() {
            *g = Some((phys.to_vec(), raw.clone()));
        }
        Some(raw)
    }

    fn delay_all(&self, raw: &[Vec<f64>], delays: &[f64]) -> Vec<Vec<f64>> {
        raw.iter()
            .zip(delays)
            .map(|(p, d)| {
                if d.abs() > 1e-12 {
                    fft::delayed(p, *d)
                } else {
                    p.clone()
                }
            })
            .collect()
    }

    /// Each recorded channel's quantity taken from `frames`, in `rec.channels` order (no delay).
    fn raw_channels(&self, frames: &[Frame]) -> Vec<Vec<f64>> {
        self.rec
            .channels
            .iter()
            .map(|(c, _)| frames.iter().map(|f| c.of(f)).collect())
            .collect()
    }

    /// Whether channel `k` is the pressure while Sd is a parameter: Sd scales the pressure
    /// alone, exactly as its gain does, so the gain stays 1 and Sd carries the scale (the
    /// microphone's calibration error goes into the fitted Sd).
    fn pressure_scaled_by_sd(&self, k: usize) -> bool {
        self.rec
            .channels
            .get(k)
            .is_some_and(|(c, _)| *c == Output::Pressure)
            && self
                .map
                .params
                .contains(&super::params::Param::LogScale(super::params::Scalar::Sd))
    }

    /// The delays clamped to ±`max_delay_samples`.
    pub(crate) fn clamp_delays(&self, d: &[f64]) -> Vec<f64> {
        let m = self.max_delay_samples.abs();
        d.iter().map(|v| v.clamp(-m, m)).collect()
    }

    /// The delays (samples) of optimiser parameters `p`: `D·tanh(p/D)`, D the bound, so a
    /// delay approaches its bound smoothly and never sticks there with a zero gradient
    /// (a clamp would: a candidate starting at the base's bound could not move back).
    pub(crate) fn delays_of_params(&self, p: &[f64]) -> Vec<f64> {
        let m = self.max_delay_samples.abs().max(1e-9);
        p.iter().map(|v| m * (v / m).tanh()).collect()
    }

    /// The optimiser parameters of delays `d` (inverse of [`Self::delays_of_params`]).
    pub(crate) fn params_of_delays(&self, d: &[f64]) -> Vec<f64> {
        let m = self.max_delay_samples.abs().max(1e-9);
        d.iter()
            .map(|v| m * (v / m).clamp(-0.999, 0.999).atanh())
            .collect()
    }

    /// Estimate the nuisance delays from the prediction of `v` (all samples), within
    /// ±`max_delay_samples`.
    pub fn estimate_delays(&mut self, v: &[f64]) -> Result<(), EngineError> {
        let n = self.n_physical().min(v.len());
        let frames = self.simulate(&v[..n])?;
        let max = self.max_delay_samples;
        self.delays_samples = self
            .rec
            .channels
            .iter()
            .map(|(c, m)| {
                let p: Vec<f64> = frames.iter().map(|f| c.of(f)).collect();
                align::estimate_delay_samples(m, &p, max).clamp(-max, max)
            })
            .collect();
        Ok(())
    }

    /// Least-squares gain of each channel on the mask (1 when gains are not estimated).
    pub(crate) fn gains(&self, predicted: &[Vec<f64>]) -> Vec<f64> {
        self.rec
            .channels
            .iter()
            .zip(predicted)
            .enumerate()
            .map(|(k, ((_, m), p))| {
                if !self.estimate_gain
                    || Some(k) == self.reference_channel
                    || self.pressure_scaled_by_sd(k)
                {
                    return 1.0;
                }
                let (mut mp, mut pp) = (0.0, 0.0);
                for &i in &self.mask.indices {
                    mp += m[i] * p[i];
                    pp += p[i] * p[i];
                }
                let t = self.gain_tolerance.abs();
                if pp > 0.0 {
                    (mp / pp).clamp(1.0 - t, 1.0 + t)
                } else {
                    1.0
                }
            })
            .collect()
    }

    /// Normalised RMS error (dB) of each channel on `mask` for parameters `v`,
    /// with the gains estimated on this objective's mask.
    pub fn channel_errors_db(
        &self,
        v: &[f64],
        mask: &Mask,
    ) -> Result<Vec<(Output, f64)>, EngineError> {
        Ok(self.errors_and_gains(v, mask)?.0)
    }

    /// [`Objective::channel_errors_db`] and the gains, from one simulation.
    pub(crate) fn errors_and_gains(
        &self,
        v: &[f64],
        mask: &Mask,
    ) -> Result<ErrorsAndGains, EngineError> {
        let (phys, delays) = self.split(v);
        let frames = self.simulate(phys)?;
        Ok(self.errors_of_frames(&frames, delays, mask))
    }

    /// Errors (dB) and gains of given simulated `frames` with `delays`.
    pub(crate) fn errors_of_frames(
        &self,
        frames: &[Frame],
        delays: &[f64],
        mask: &Mask,
    ) -> ErrorsAndGains {
        let pred = self.delay_all(&self.raw_channels(frames), delays);
        let gains = self.gains(&pred);
        let errors = self
            .rec
            .channels
            .iter()
            .zip(pred.iter().zip(&gains))
            .map(|((c, m), (p, g))| {
                let (mut e, mut s) = (0.0, 0.0);
                for &i in &mask.indices {
                    e += (m[i] - g * p[i]).powi(2);
                    s += m[i] * m[i];
                }
                (*c, ratio_db(e.sqrt(), s.sqrt()))
            })
            .collect();
        (errors, gains)
    }

    fn penalty(&self, s: &Speaker) -> f64 {
        let m = self.map.min_relative(s);
        if m < MIN_RELATIVE_CURVE {
            10.0 * (MIN_RELATIVE_CURVE - m)
        } else {
            0.0
        }
    }

    fn residual_len(&self) -> usize {
        self.rec.channels.len() * self.mask.len() + 1
    }
}

impl Residuals for Objective<'_> {
    fn residuals(&self, v: &[f64]) -> Option<Vec<f64>> {
        let carried = self.delay_params && v.len() == self.n_physical() + self.rec.channels.len();
        let (phys, delays) = self.split(v);
        let delays = if carried {
            self.delays_of_params(delays)
        } else {
            self.clamp_delays(delays)
        };
        let s = self.map.speaker(phys);
        let penalty = self.penalty(&s);
        let mut out = Vec::with_capacity(self.residual_len());
        match self.raw(phys) {
            Some(raw) => {
                let pred = self.delay_all(&raw, &delays);
                let gains = self.gains(&pred);
                for (((_, m), p), (g, w)) in self
                    .rec
                    .channels
                    .iter()
                    .zip(&pred)
                    .zip(gains.iter().zip(&self.weights))
                {
                    out.extend(self.mask.indices.iter().map(|&i| w * (m[i] - g * p[i])));
                }
            }
            None => {
                // Unphysical or divergent: a bad, finite residual (as if the prediction were 0, tripled)
                // so that the trust region shrinks instead of the fit aborting.
                for ((_, m), w) in self.rec.channels.iter().zip(&self.weights) {
                    out.extend(self.mask.indices.iter().map(|&i| 3.0 * w * m[i]));
                }
            }
        }
        out.push(penalty);
        Some(out)
    }

    fn cheap_params(&self) -> std::ops::Range<usize> {
        if self.delay_params {
            self.n_physical()..self.n_physical() + self.rec.channels.len()
        } else {
            0..0
        }
    }
}
