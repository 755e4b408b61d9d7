//! Parameter identification: output-error least squares on the engine's
//! simulation of the measured voltage (the paper's back-EMF route: voltage
//! and current suffice; displacement, velocity and pressure are used when
//! present).
//!
//! Stages (see [`fit_staged`]): the linear parameters first, on the
//! small-signal part of the recording when it has several levels; then the
//! nonlinear curves over the excursion range the data cover, thermal and
//! creep parameters when those effects are in the model. Every stage uses
//! [`lm::minimize`] (Levenberg–Marquardt, parallel finite-difference
//! Jacobians) and reports parameter uncertainties and the error before and
//! after. Curves stay physical (Bl, Kms, Le > 5 % of rest over the range);
//! a result that is not is refused with [`FitError::Unphysical`].

pub mod excerpt;
pub mod lm;
pub mod objective;
pub mod params;
pub mod preset_out;
pub mod recording;

use crate::compare::{segment, SegmentOptions};
use crate::engine::{EngineError, Oversampling, ProcessorConfig};
use crate::model::{Effect, Speaker, Strengths};
use objective::Objective;
use params::{CurveId, Param, ParamMap, Scalar};
use recording::{Channel, Mask, Recording};
use serde::Serialize;
use thiserror::Error;

/// Why a fit failed.
#[derive(Debug, Error)]
pub enum FitError {
    /// The engine refused the model.
    #[error("engine: {0}")]
    Engine(#[from] EngineError),
    /// The start model is not usable.
    #[error("model: {0}")]
    Model(String),
    /// The measurement is not usable.
    #[error("measurement: {0}")]
    Measurement(String),
    /// The optimiser could not evaluate the start point.
    #[error("fit: the start model could not be simulated")]
    NoStart,
    /// The result would be unphysical.
    #[error("fit: the result is unphysical: {0}")]
    Unphysical(String),
}

/// Options of a fit.
#[derive(Clone, Copy, Debug)]
pub struct FitOptions {
    /// Most residual evaluations per stage.
    pub max_evaluations: usize,
    /// Estimate a gain per channel (calibration nuisance) inside the fit.
    /// Off by default: a current gain is exactly degenerate with a common
    /// scale of the electrical and mechanical impedances (Re, Le, and
    /// Kms, Rms, Mms with Bl fixed), and a displacement gain with the scale
    /// (Bl·a, Mms·a², Kms·a², Rms·a²); with both the linear parameters are not
    /// identifiable. The gains are reported by `compare` after the fit.
    pub estimate_gain: bool,
    /// Estimate a delay per channel (latency nuisance).
    pub estimate_delay: bool,
    /// Largest nuisance delay, s.
    pub max_delay_s: f64,
    /// Samples skipped at the start (start transient of the simulation), s.
    pub skip_s: f64,
    /// Engine oversampling of the result: the reported errors are computed
    /// with it, and the last iterations use it unless the iteration
    /// configuration is accurate enough (see [`excerpt`]).
    pub oversampling: Oversampling,
    /// Engine oversampling inside the iterations (cheaper; its own error is
    /// checked against the default configuration before it is trusted on the
    /// whole data).
    pub iteration_oversampling: Oversampling,
    /// Seconds of (masked) data the first iterations of a stage use: the
    /// shortest prefix holding this much that also reaches the excursion
    /// range of the whole data. A stage then polishes on all data with at
    /// most `polish_jacobians` Jacobians. `f64::INFINITY`: always all data.
    pub excerpt_s: f64,
    /// Jacobians of the polish on all data after an excerpt.
    pub polish_jacobians: usize,
}

impl Default for FitOptions {
    fn default() -> Self {
        Self {
            max_evaluations: 60,
            estimate_gain: false,
            estimate_delay: true,
            max_delay_s: 0.02,
            skip_s: 0.0,
            oversampling: Oversampling::Auto,
            iteration_oversampling: Oversampling::Factor(1),
            excerpt_s: 2.0,
            polish_jacobians: 1,
        }
    }
}

/// A nonlinear stage whose mean channel error ends this much (dB) above the model it started
/// from is rejected and that model kept.
const STAGE_REJECT_DB: f64 = 0.5;

/// An excerpt shorter than this fraction of the data is worth fitting first.
const EXCERPT_WORTH: f64 = 0.8;

/// Fraction of both excursion extremes an excerpt must reach when curves are fitted.
const EXCERPT_COVERAGE: f64 = 0.75;

/// Engine configuration used for comparing and fitting at `sample_rate_hz`. The pressure
/// includes the propagation delay `r/c`, as a microphone at distance `r` records it (the
/// measurement's distance when it states one, see [`recording::Recording::speaker_at_setup`]) and as `render` writes it by default: with Doppler on, the pressure without it
/// is not a pure shift of the pressure with it (the cone position is read at the reception
/// instant), so a nuisance delay cannot absorb the difference.
pub fn engine_config(sample_rate_hz: f64, oversampling: Oversampling) -> ProcessorConfig {
    ProcessorConfig {
        sample_rate_hz,
        oversampling,
        propagation_delay: true,
        smoothing_ms: 1.0,
    }
}

/// One fitted parameter in a report.
#[derive(Clone, Debug, Serialize)]
pub struct ParamReport {
    /// Name (`re`, `bl.a2`, …).
    pub name: String,
    /// Normalised start value.
    pub start: f64,
    /// Normalised fitted value.
    pub value: f64,
    /// Standard error (normalised).
    pub std_error: f64,
}

/// Per-channel error in dB.
#[derive(Clone, Debug, Serialize)]
pub struct ChannelError {
    /// Channel.
    pub channel: Channel,
    /// Normalised RMS error, dB.
    pub error_db: f64,
}

/// Report of one stage.
#[derive(Clone, Debug, Serialize)]
pub struct StageReport {
    /// Stage name ("linear", "nonlinear", …).
    pub stage: String,
    /// Parameters fitted.
    pub params: Vec<ParamReport>,
    /// Error before the stage.
    pub before: Vec<ChannelError>,
    /// Error after the stage.
    pub after: Vec<ChannelError>,
    /// Residual evaluations.
    pub evaluations: usize,
    /// Jacobians.
    pub jacobians: usize,
    /// Optimiser's termination.
    pub termination: String,
    /// Wall time, s.
    pub seconds: f64,
}

/// The outcome of a fit.
#[derive(Clone, Debug)]
pub struct FitResult {
    /// The fitted model.
    pub speaker: Speaker,
    /// Its strengths.
    pub strengths: Strengths,
    /// Nuisance delays per channel (s) and gains, in recording order.
    pub nuisance: Vec<(Channel, f64, f64)>,
    /// Stage reports.
    pub stages: Vec<StageReport>,
    /// Coefficients of the fitted curves (for writing the preset).
    pub polys: preset_out::KnownPolys,
}

/// What to fit.
#[derive(Clone, Debug, PartialEq)]
pub enum FitPlan {
    /// Only the linear parameters.
    Linear,
    /// Linear, then every effect the model has.
    All,
    /// Linear, then the curves/parameters of these effects (added if absent).
    Effects(Vec<Effect>),
}

/// The linear parameters identifiable from `rec`: Re, Bl, Kms, Rms, Le
/// (+ L2, R2 when the model has that branch); Mms only when a mechanical or
/// acoustic channel is present (from the current alone Bl, Kms, Mms are not
/// separately identifiable at small signal: Mms stays at the start value).
pub fn linear_params(s: &Speaker, rec: &Recording) -> Vec<Param> {
    let mut p = vec![
        Param::LogScale(Scalar::Re),
        Param::LogScale(Scalar::Rest(CurveId::Bl)),
        Param::LogScale(Scalar::Rest(CurveId::Kms)),
        Param::LogScale(Scalar::Rms),
        Param::LogScale(Scalar::Rest(CurveId::Le)),
    ];
    if rec.channels.iter().any(|(c, _)| *c != Channel::Current) {
        p.push(Param::LogScale(Scalar::Mms));
    }
    if s.has_l2r2() {
        p.push(Param::LogScale(Scalar::Rest(CurveId::L2)));
        p.push(Param::LogScale(Scalar::Rest(CurveId::R2)));
    }
    p
}

/// Covered excursion range (m) and peak current (A): from the measured
/// displacement when present, else from a simulation of the start model.
pub fn covered_range(
    s: &Speaker,
    st: Strengths,
    rec: &Recording,
    cfg: &ProcessorConfig,
) -> Result<((f64, f64), f64), FitError> {
    let x = excursion_trace(s, st, rec, cfg)?;
    let lo = x.iter().cloned().fold(0.0, f64::min);
    let hi = x.iter().cloned().fold(0.0, f64::max);
    let i_peak = match rec.channel(Channel::Current) {
        Some(c) => c.iter().fold(0.0f64, |a, v| a.max(v.abs())),
        None => 1.0,
    };
    let margin = 1.1;
    let lo = (lo * margin).min(-1e-5);
    let hi = (hi * margin).max(1e-5);
    Ok(((lo, hi), i_peak))
}

/// The excursion over the recording (m): the measured displacement when
/// present, else a simulation of `s`.
pub fn excursion_trace(
    s: &Speaker,
    st: Strengths,
    rec: &Recording,
    cfg: &ProcessorConfig,
) -> Result<Vec<f64>, FitError> {
    Ok(match rec.channel(Channel::Displacement) {
        Some(d) => d.to_vec(),
        None => {
            crate::engine::render_offline(&rec.speaker_at_setup(s), cfg, st, &rec.voltage_f32())?
                .iter()
                .map(|f| f.displacement)
                .collect()
        }
    })
}

/// Parameters of the effects present in `s` (its nonlinear curves, bf, thermal, creep).
pub fn present_nonlinear_params(map: &mut ParamMap) -> Vec<Param> {
    let present = params::present_effects(&map.base, &map.strengths);
    let mut out = Vec::new();
    for e in present {
        out.extend(params::effect_params(map, e));
    }
    out
}

/// Shortest recording a fit accepts, s: a few periods of a woofer's resonance plus the
/// settling of its start transient.
pub const MIN_DURATION_S: f64 = 0.25;

/// A response channel must stand this far above its noise floor, dB.
pub const MIN_SIGNAL_TO_NOISE_DB: f64 = 10.0;

/// Refuses data that cannot identify a model, naming the reason: shorter than
/// [`MIN_DURATION_S`], a voltage that is zero (no drive), a response channel that is zero
/// everywhere or stands less than [`MIN_SIGNAL_TO_NOISE_DB`] above its own noise (silence),
/// non-finite samples.
pub fn check_data(rec: &Recording) -> Result<(), FitError> {
    let bad = |m: String| Err(FitError::Measurement(format!("{}: {m}", rec.origin)));
    let duration = rec.len() as f64 / rec.sample_rate_hz;
    if duration.is_nan() || duration < MIN_DURATION_S {
        return bad(format!(
            "{duration:.3} s of data ({} samples): a fit needs at least {MIN_DURATION_S} s",
            rec.len()
        ));
    }
    let rms = |d: &[f64]| (d.iter().map(|v| v * v).sum::<f64>() / d.len().max(1) as f64).sqrt();
    let u = rms(&rec.voltage);
    if !u.is_finite() {
        return bad("the voltage holds non-finite samples".into());
    }
    if u == 0.0 {
        return bad("the voltage is zero everywhere: nothing drives the speaker".into());
    }
    let floors = excerpt::noise_floors_db(rec);
    for ((c, d), floor) in rec.channels.iter().zip(floors) {
        let r = rms(d);
        if !r.is_finite() {
            return bad(format!("the {} holds non-finite samples", c.key()));
        }
        if r == 0.0 {
            return bad(format!(
                "the measured {} is zero everywhere: no response to fit",
                c.key()
            ));
        }
        if let Some(f) = floor.filter(|f| *f > -MIN_SIGNAL_TO_NOISE_DB) {
            return bad(format!(
                "the measured {} stands only {:.1} dB above its noise (from the silences): \
                 it holds no response to fit",
                c.key(),
                -f
            ));
        }
    }
    Ok(())
}

/// A mask of the small-signal part: samples of the segments whose RMS
/// voltage is at most half the loudest one (intersected with `mask`);
/// `None` when the recording has a single level.
pub fn small_signal_mask(rec: &Recording, mask: &Mask) -> Option<Mask> {
    let seg = segment(&rec.voltage, rec.sample_rate_hz, &SegmentOptions::default());
    let max = seg
        .segments
        .iter()
        .map(|s| s.voltage_rms_v)
        .fold(0.0, f64::max);
    let small: Vec<_> = seg
        .segments
        .iter()
        .filter(|s| s.voltage_rms_v <= 0.5 * max)
        .collect();
    if small.is_empty() {
        return None;
    }
    let indices: Vec<usize> = mask
        .indices
        .iter()
        .copied()
        .filter(|i| small.iter().any(|s| s.span.start <= *i && *i < s.span.end))
        .collect();
    (indices.len() > 1000).then_some(Mask { indices })
}

/// The result of one stage.
#[derive(Clone, Debug)]
pub struct StageOutcome {
    /// The fitted speaker.
    pub speaker: Speaker,
    /// Coefficients of its fitted curves.
    pub polys: preset_out::KnownPolys,
    /// Nuisance delays (samples) per channel.
    pub delays_samples: Vec<f64>,
    /// Gains per channel.
    pub gains: Vec<f64>,
    /// The report.
    pub report: StageReport,
}

/// The nuisance delays at the start of a stage.
#[derive(Clone, Copy, Debug)]
pub enum Delays<'a> {
    /// Estimate them from the start model (when [`FitOptions::estimate_delay`]), then fit them.
    Estimate,
    /// Start from these (samples, per channel) and fit them (when estimating delays).
    Start(&'a [f64]),
    /// Hold these fixed.
    Fixed(&'a [f64]),
}

/// How a stage starts: its delays, and its error before (when the caller
/// knows it, e.g. the previous stage's error after; saves a simulation).
#[derive(Clone, Copy, Debug)]
pub struct StageStart<'a> {
    /// Delays.
    pub delays: Delays<'a>,
    /// Error before the stage, as reported.
    pub before: Option<&'a [ChannelError]>,
}

impl StageStart<'_> {
    /// Estimate the delays, compute the error before.
    pub const ESTIMATE: StageStart<'static> = StageStart {
        delays: Delays::Estimate,
        before: None,
    };
}

/// One Levenberg–Marquardt run of `map`'s parameters (plus the delays when
/// `fit_delays`) on `rec`/`mask` with engine configuration `cfg`, from `p0`
/// and `delays`. Returns the outcome (physical parameters only) and the delays.
#[allow(clippy::too_many_arguments)]
fn run_lm(
    map: &ParamMap,
    rec: &Recording,
    mask: &Mask,
    cfg: ProcessorConfig,
    opts: &FitOptions,
    lm_opts: &lm::LmOptions,
    max_jacobians: Option<usize>,
    p0: &[f64],
    delays: &[f64],
    fit_delays: bool,
    progress: &(dyn Fn(&lm::Progress) + Sync),
) -> Result<(lm::LmOutcome, Vec<f64>), FitError> {
    let mut obj = Objective::new(map, rec, mask, cfg, opts.estimate_gain);
    obj.delays_samples = delays.to_vec();
    // The delays are fitted jointly with the physics (their columns reuse the
    // simulation). Alternating "estimate delay, fit physics" zig-zags: a far
    // start model's phase error near resonance looks like delay.
    let mut p = p0.to_vec();
    if fit_delays {
        obj.delay_params = true;
        p.extend(delays.iter().copied());
    }
    let full = lm::minimize_with_budget(&obj, &p, lm_opts, max_jacobians, progress)
        .ok_or(FitError::NoStart)?;
    let n = p0.len();
    let delays = if fit_delays {
        full.params[n..].to_vec()
    } else {
        delays.to_vec()
    };
    let out = lm::LmOutcome {
        params: full.params[..n].to_vec(),
        std_errors: full.std_errors[..n].to_vec(),
        ..full
    };
    Ok((out, delays))
}

/// Run one stage: fit the parameters of `map` on `mask` (errors reported on
/// `report_mask`). When the mask holds much more than
/// [`FitOptions::excerpt_s`], the stage first iterates on an excerpt (a
/// prefix reaching the whole excursion range) with the iteration engine
/// configuration, then polishes on all data with a few Jacobians; the
/// polish uses the cheap configuration only when it agrees with the default
/// one well below the noise floor. Errors are always reported with the
/// default configuration.
#[allow(clippy::too_many_arguments)]
pub fn fit_stage(
    stage: &str,
    map: &ParamMap,
    rec: &Recording,
    mask: &Mask,
    report_mask: &Mask,
    opts: &FitOptions,
    start: &StageStart<'_>,
    progress: &(dyn Fn(&str, &lm::Progress) + Sync),
) -> Result<StageOutcome, FitError> {
    let t0 = std::time::Instant::now();
    let fs = rec.sample_rate_hz;
    let full_cfg = engine_config(fs, opts.oversampling);
    let iter_cfg = engine_config(fs, opts.iteration_oversampling);
    let p0 = map.start_vector();
    let report_obj = Objective::new(map, rec, mask, full_cfg, opts.estimate_gain);
    let (mut delays, fit_delays) = match start.delays {
        Delays::Fixed(d) => (d.to_vec(), false),
        Delays::Start(d) => (d.to_vec(), opts.estimate_delay),
        Delays::Estimate if opts.estimate_delay => {
            let mut o = Objective::new(map, rec, mask, iter_cfg, false);
            o.estimate_delays(&p0, opts.max_delay_s)?;
            (o.delays_samples, true)
        }
        Delays::Estimate => (vec![0.0; rec.channels.len()], false),
    };
    let mut start_frames = None;
    let before = match start.before {
        Some(b) => b.iter().map(|c| (c.channel, c.error_db)).collect(),
        None => {
            let f = report_obj.simulate(&p0)?;
            let b = report_obj.errors_of_frames(&f, &delays, report_mask).0;
            start_frames = Some(f);
            b
        }
    };
    let cb = |p: &lm::Progress| progress(stage, p);
    let lm_opts = lm::LmOptions {
        max_evaluations: opts.max_evaluations,
        ..Default::default()
    };
    let (mut evaluations, mut jacobians) = (0, 0);
    let mut p = p0.clone();
    let mut terminations = Vec::new();
    // 1. An excerpt, when it is much shorter than the data.
    let min_samples = (opts.excerpt_s * fs).min(usize::MAX as f64) as usize;
    let mut excerpt_used: Option<(Recording, Mask)> = None;
    let mut excerpt_std = None;
    if opts.excerpt_s.is_finite() && (mask.len() as f64) > min_samples as f64 / EXCERPT_WORTH {
        // Curves must see their range; linear parameters need no coverage.
        let curves = map.params.iter().any(|p| {
            matches!(
                p,
                Param::Shape(..) | Param::FluxMod(_) | Param::LeCurrent(_)
            )
        });
        let x = if curves {
            excursion_trace(&map.base, map.strengths, rec, &iter_cfg)?
        } else {
            Vec::new()
        };
        let end = excerpt::prefix_end(mask, min_samples, &x, EXCERPT_COVERAGE);
        let n_all = mask.indices.last().map_or(0, |i| i + 1);
        if (end as f64) < EXCERPT_WORTH * n_all as f64 {
            let sub = rec.prefix(end);
            let sub_mask = mask.before(end);
            let (out, d) = run_lm(
                map, &sub, &sub_mask, iter_cfg, opts, &lm_opts, None, &p, &delays, fit_delays, &cb,
            )?;
            evaluations += out.evaluations;
            jacobians += out.jacobians;
            terminations.push(format!(
                "first {:.2} s: {}",
                end as f64 / fs,
                out.termination
            ));
            p = out.params;
            excerpt_std = Some(out.std_errors);
            delays = d;
            excerpt_used = Some((sub, sub_mask));
        }
    }
    // 2. All data (unless the caller wants no polish after an excerpt): the
    // cheap configuration if it is accurate here.
    let mut out = lm::LmOutcome {
        params: p.clone(),
        std_errors: vec![f64::NAN; p.len()],
        cost_start: f64::NAN,
        cost_end: f64::NAN,
        evaluations: 0,
        jacobians: 0,
        termination: String::new(),
        converged: true,
    };
    if !(excerpt_used.is_some() && opts.polish_jacobians == 0) {
        // The check runs on the excerpt when there is one (it reaches the
        // whole excursion range), else on all data.
        let cfg = if iter_cfg == full_cfg {
            iter_cfg
        } else {
            let (r, m) = match &excerpt_used {
                Some((r, m)) => (r, m),
                None => (rec, mask),
            };
            let cheap = Objective::new(map, r, m, iter_cfg, false).simulate(&p)?;
            let reference = match start_frames.take() {
                Some(f) if excerpt_used.is_none() => f,
                _ => Objective::new(map, r, m, full_cfg, false).simulate(&p)?,
            };
            let floors = excerpt::noise_floors_db(rec);
            if excerpt::cheap_is_accurate(r, m, &cheap, &reference, &floors) {
                iter_cfg
            } else {
                full_cfg
            }
        };
        let budget = excerpt_used.as_ref().map(|_| opts.polish_jacobians);
        let (o, d) = run_lm(
            map, rec, mask, cfg, opts, &lm_opts, budget, &p, &delays, fit_delays, &cb,
        )?;
        evaluations += o.evaluations;
        jacobians += o.jacobians;
        terminations.push(format!(
            "{}{}",
            if cfg == full_cfg {
                "all data: "
            } else {
                "all data, iteration configuration: "
            },
            o.termination
        ));
        delays = d;
        out = o;
    } else if let Some(se) = excerpt_std.take() {
        out.std_errors = se;
    }
    let (speaker, polys) = map.build(&out.params);
    let frames = report_obj.simulate(&out.params)?;
    let (after, gains) = report_obj.errors_of_frames(&frames, &delays, report_mask);
    let report = StageReport {
        stage: stage.to_string(),
        params: map
            .params
            .iter()
            .zip(p0.iter().zip(out.params.iter().zip(&out.std_errors)))
            .map(|(p, (s, (v, e)))| {
                let clamped = matches!(p, Param::LogScale(_)) && v.abs() > params::MAX_LOG_SCALE;
                ParamReport {
                    name: if clamped {
                        format!("{} (at its bound)", p.name())
                    } else {
                        p.name()
                    },
                    start: *s,
                    value: if matches!(p, Param::LogScale(_)) {
                        v.clamp(-params::MAX_LOG_SCALE, params::MAX_LOG_SCALE)
                    } else {
                        *v
                    },
                    std_error: *e,
                }
            })
            .collect(),
        before: before
            .into_iter()
            .map(|(channel, error_db)| ChannelError { channel, error_db })
            .collect(),
        after: after
            .into_iter()
            .map(|(channel, error_db)| ChannelError { channel, error_db })
            .collect(),
        evaluations,
        jacobians,
        termination: terminations.join("; "),
        seconds: t0.elapsed().as_secs_f64(),
    };
    Ok(StageOutcome {
        speaker,
        polys,
        delays_samples: delays,
        gains,
        report,
    })
}

/// Check the physical constraints of a fitted model over `range_m`.
pub fn check_physical(s: &Speaker, range_m: (f64, f64)) -> Result<(), FitError> {
    s.validate()
        .map_err(|e| FitError::Unphysical(e.to_string()))?;
    for (name, c) in [("Bl", &s.bl), ("Kms", &s.kms)] {
        for i in 0..=100 {
            let x = range_m.0 + (range_m.1 - range_m.0) * i as f64 / 100.0;
            let v = c.value(x);
            if v.is_nan() || v <= 0.0 {
                return Err(FitError::Unphysical(format!(
                    "{name}({:.2} mm) = {v:.4e} ≤ 0",
                    x * 1e3
                )));
            }
        }
    }
    Ok(())
}

/// The staged fit: linear parameters, then the effects of `plan`.
pub fn fit_staged(
    start: &Speaker,
    strengths: Strengths,
    rec: &Recording,
    mask: &Mask,
    plan: &FitPlan,
    opts: &FitOptions,
    progress: &(dyn Fn(&str, &lm::Progress) + Sync),
) -> Result<FitResult, FitError> {
    start
        .validate()
        .map_err(|e| FitError::Model(e.to_string()))?;
    check_data(rec)?;
    let cfg = engine_config(rec.sample_rate_hz, opts.oversampling);
    let (range, i_peak) = covered_range(start, strengths, rec, &cfg)?;
    let mut stages = Vec::new();
    // Stage 1: linear.
    let mut map = ParamMap::new(start.clone(), strengths, range, i_peak);
    for p in linear_params(start, rec) {
        map.push(p);
    }
    let small = small_signal_mask(rec, mask);
    let lin_mask = small.as_ref().unwrap_or(mask);
    // The linear parameters need less data than the curves; when the curves
    // follow (and refit the linear parameters on all data) no polish here.
    let lin_opts = FitOptions {
        excerpt_s: opts.excerpt_s / 4.0,
        polish_jacobians: if *plan == FitPlan::Linear {
            opts.polish_jacobians
        } else {
            0
        },
        ..*opts
    };
    let o = fit_stage(
        "linear",
        &map,
        rec,
        lin_mask,
        mask,
        &lin_opts,
        &StageStart::ESTIMATE,
        progress,
    )?;
    let (mut spk, mut polys, mut delays, mut gains) =
        (o.speaker, o.polys, o.delays_samples, o.gains);
    stages.push(o.report);
    let mut st = map.strengths;
    // Stage 2: nonlinear (+ linear again, on all data).
    if *plan != FitPlan::Linear {
        let mut map2 = ParamMap::new(spk.clone(), st, range, i_peak);
        let mut ps = linear_params(&spk, rec);
        match plan {
            FitPlan::All => ps.extend(present_nonlinear_params(&mut map2)),
            FitPlan::Effects(list) => {
                for e in list {
                    ps.extend(params::effect_params(&mut map2, *e));
                }
            }
            FitPlan::Linear => {}
        }
        for p in ps {
            map2.push(p);
        }
        let before = stages.last().map(|s: &StageReport| s.after.clone());
        let o = fit_stage(
            "nonlinear",
            &map2,
            rec,
            mask,
            mask,
            opts,
            &StageStart {
                delays: Delays::Start(&delays),
                before: before.as_deref(),
            },
            progress,
        )?;
        // The stage re-expresses the curves in its own families (polynomials over the
        // covered range); when the model it was given already fits better than anything in
        // those families, keep that model instead of a worse fit.
        let mean_db =
            |e: &[ChannelError]| e.iter().map(|c| c.error_db).sum::<f64>() / e.len().max(1) as f64;
        let worse = before
            .as_deref()
            .is_some_and(|b| mean_db(&o.report.after) > mean_db(b) + STAGE_REJECT_DB);
        let mut report = o.report;
        if worse {
            report.termination = format!(
                "{}; rejected: its curve families fit worse than the input model \
                 ({:.1} dB against {:.1} dB, mean over channels), the input model is kept",
                report.termination,
                mean_db(&report.after),
                before.as_deref().map_or(f64::NAN, mean_db)
            );
            stages.push(report);
        } else {
            stages.push(report);
            spk = o.speaker;
            delays = o.delays_samples;
            gains = o.gains;
            polys.extend(o.polys);
            st = map2.strengths;
        }
    }
    check_physical(&spk, range)?;
    let nuisance = rec
        .channels
        .iter()
        .zip(delays.iter().zip(&gains))
        .map(|((c, _), (d, g))| (*c, d / rec.sample_rate_hz, *g))
        .collect();
    Ok(FitResult {
        polys,
        speaker: spk,
        strengths: st,
        nuisance,
        stages,
    })
}
