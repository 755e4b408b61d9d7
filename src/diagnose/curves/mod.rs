//! "Which physical effect is missing?" from measured distortion curves (HD2…HD5 against
//! frequency at several levels, two-tone Ld2/Ld3): the curve counterpart of the
//! time-domain diagnosis in [`crate::diagnose`].
//!
//! 1. Every level × grid frequency of every curve set is simulated in steady state with the
//!    model ([`crate::compare::distortion`], short blocks: [`SteadyPlan::short`]); alternate
//!    grid frequencies are held out.
//! 2. The slope test ([`score::slope_tests`]): per component and band, a residual (measured
//!    minus predicted, as power) that does not grow with drive (≤ 0.5 dB per dB; the lumped
//!    model's n-th order components grow n − 1 dB per dB) and stands ≥ 6 dB above the
//!    prediction is reported as *outside the lumped model* and left out of the fits.
//! 3. Candidates: every catalogue effect the model lacks (that curves can show: heating is
//!    not one, a stepped-sine curve does not hold its time course) and richer curves for
//!    Bl(x), Kms(x), Le(x) and Le(i) when present. Each is fitted
//!    ([`crate::lm`], parameters of [`crate::fit::params::ParamMap`], the linear
//!    parameters fixed) to the training frequencies, in dB with a soft floor, and scored on
//!    the held-out ones: RMS of predicted − measured (dB). Significant: the held-out RMS
//!    falls by more than 1 dB + 0.1 dB per added parameter.
//! 4. The report: per set, component, band (below 100 Hz, 100–500 Hz, above 500 Hz) and
//!    level, predicted − measured before and after the best candidate; what each present
//!    effect contributes (switched off); the test-signal check ([`ExcursionCheck`]).
//!
//! Not real-time code.

pub mod data;
pub mod report;
pub mod score;

use crate::compare::distortion::SteadyPlan;
use crate::compare::distortion_csv::{DistortionCurves, DistortionPoint};
use crate::engine::{EngineError, ProcessorConfig};
use crate::fit::objective::{required_factor, MAX_TRIAL_FACTOR_GROWTH};
use crate::fit::params::{self, Param, ParamMap};
use crate::lm::{self, LmOptions};
use crate::model::{Effect, Speaker, Strengths};
use data::{CurveSet, FrequencyGrid, TestKind};
use rayon::prelude::*;
use score::{ErrorStats, Excitation, Prediction, SlopeLimits, SlopeTest, Target, BANDS};
use serde::Serialize;

/// Options of a curve diagnosis.
#[derive(Clone, Copy, Debug)]
pub struct CurveOptions {
    /// Simulation rate, Hz.
    pub sample_rate_hz: f64,
    /// Steady-state simulation plan.
    pub plan: SteadyPlan,
    /// Soft floor of every compared level (measured and predicted), dB.
    pub floor_db: f64,
    /// Most residual evaluations of one candidate's fit.
    pub max_evaluations: usize,
    /// Penalty per added parameter, dB of held-out RMS reduction.
    pub penalty_db_per_param: f64,
    /// A candidate must reduce the held-out RMS error by more than this (after the penalty), dB.
    pub min_reduction_db: f64,
    /// A base held-out RMS error below this claims nothing ("the model is right"), dB.
    pub right_within_db: f64,
    /// The slope test.
    pub slope: SlopeLimits,
}

impl Default for CurveOptions {
    fn default() -> Self {
        Self {
            sample_rate_hz: 48_000.0,
            plan: SteadyPlan::short(),
            floor_db: -90.0,
            max_evaluations: 10,
            penalty_db_per_param: 0.1,
            min_reduction_db: 1.0,
            right_within_db: 1.5,
            slope: SlopeLimits::default(),
        }
    }
}

/// Why a curve diagnosis failed.
#[derive(Debug, thiserror::Error)]
pub enum CurveError {
    /// The engine refused the model.
    #[error("engine: {0}")]
    Engine(#[from] EngineError),
    /// Nothing to compare.
    #[error("no measured point lies on the comparison grid of {0}")]
    NoPoints(String),
}

/// What a candidate does to the model.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum Change {
    /// The effect is absent: add it.
    Add,
    /// The effect is present: refit its curve with a richer polynomial.
    Richer,
}

/// A fitted model.
#[derive(Clone, Debug)]
pub struct Fitted {
    /// The speaker.
    pub speaker: Speaker,
    /// Its strengths.
    pub strengths: Strengths,
}

/// One candidate's held-out result.
#[derive(Clone, Debug, Serialize)]
pub struct CurveCandidate {
    /// Effect key.
    pub(crate) effect_key: String,
    /// Label ("Le(i)", "Kms(x) (richer curve)").
    pub(crate) label: String,
    /// Add or refit richer.
    pub(crate) change: Change,
    /// Number of fitted parameters.
    pub(crate) added_params: usize,
    /// Fitted parameters (normalised, see [`crate::fit::params`]).
    pub(crate) params: Vec<(String, f64)>,
    /// Held-out errors.
    pub(crate) heldout: ErrorStats,
    /// Held-out errors per band.
    pub(crate) heldout_by_band: Vec<ErrorStats>,
    /// Reduction of the held-out RMS error vs the base, dB.
    pub(crate) reduction_db: f64,
    /// Reduction minus the parameter penalty, dB.
    pub(crate) score_db: f64,
    /// Passes the significance judgement.
    pub significant: bool,
    /// Residual evaluations of its fit.
    pub(crate) evaluations: usize,
    /// Wall time of its fit, s.
    pub(crate) seconds: f64,
    /// The fitted model.
    #[serde(skip)]
    pub(crate) fitted: Option<Fitted>,
}

/// What a present effect contributes: the held-out errors with it switched off.
#[derive(Clone, Debug, Serialize)]
pub(crate) struct Contribution {
    /// Effect key.
    pub(crate) effect_key: String,
    /// Label.
    pub(crate) label: String,
    /// Held-out errors without it.
    pub(crate) heldout_without: ErrorStats,
    /// Per band, without it.
    pub(crate) by_band_without: Vec<ErrorStats>,
    /// Per band at each set's highest level, without it and with it (median |error|, dB).
    pub(crate) top_level_by_band: Vec<(f64, f64)>,
}

/// The bass-tone excursion of a two-tone level: stated (e.g. a "calculated Xmax") and the
/// model's under the stated test signal.
#[derive(Clone, Debug, Serialize)]
pub struct ExcursionCheck {
    /// Curve set index.
    pub set: usize,
    /// Level label.
    pub level: String,
    /// Level voltage, V rms.
    pub v_rms: f64,
    /// Stated excursion, mm.
    pub stated_mm: f64,
    /// The model's displacement amplitude at the bass tone (steady state), mm.
    pub model_mm: f64,
    /// Stated / model.
    pub ratio: f64,
    /// Stated / model for other test signals (model scaled by the bass amplitude):
    /// (signal, ratio).
    pub alternatives: Vec<(String, f64)>,
}

/// The kind of verdict.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum CurveVerdictKind {
    /// The base error is small: nothing claimed.
    ModelRight,
    /// A catalogue effect closes the error.
    MissingEffect,
    /// What remains is outside the lumped model (slope test), and no effect is claimed.
    OutsideLumpedModel,
    /// A level-dependent error that no catalogue effect explains.
    Unexplained,
}

/// The judgement.
#[derive(Clone, Debug, Serialize)]
pub struct CurveVerdict {
    /// Kind.
    pub kind: CurveVerdictKind,
    /// The missing effect's key.
    pub effect_key: Option<String>,
    /// The sentence for the user.
    pub text: String,
}

/// One row of the report: a set, component, band and level, before and after.
#[derive(Clone, Debug, Serialize)]
pub(crate) struct GroupRow {
    /// Curve set index.
    pub(crate) set: usize,
    /// Component.
    pub(crate) component: &'static str,
    /// Band label.
    pub(crate) band: &'static str,
    /// Level label.
    pub(crate) level: String,
    /// Errors of the base model (all points of the group).
    pub(crate) before: ErrorStats,
    /// Errors after the best candidate (the base when none is significant).
    pub(crate) after: ErrorStats,
    /// Left out of the fits (outside the lumped model).
    pub(crate) excluded: bool,
}

/// A set's summary for the report.
#[derive(Clone, Debug, Serialize)]
pub(crate) struct SetInfo {
    /// File.
    pub(crate) origin: String,
    /// Test kind and signal.
    pub(crate) kind: TestKind,
    /// Where the signal came from.
    pub(crate) signal_stated: data::Stated,
    /// Levels and voltages.
    pub(crate) levels: Vec<(String, f64)>,
    /// Grid.
    pub(crate) grid: FrequencyGrid,
}

/// The outcome of a curve diagnosis.
#[derive(Clone, Debug, Serialize)]
pub struct CurveDiagnosis {
    /// The sets.
    pub(crate) sets: Vec<SetInfo>,
    /// Simulated excitations.
    pub excitations: Vec<Excitation>,
    /// Compared values.
    pub targets: Vec<Target>,
    /// Base predictions, one per excitation.
    pub(crate) base_predictions: Vec<Prediction>,
    /// Predictions of the best significant candidate, one per excitation.
    pub(crate) best_predictions: Option<Vec<Prediction>>,
    /// Held-out errors of the base (targets not excluded).
    pub(crate) base_heldout: ErrorStats,
    /// Per band.
    pub(crate) base_heldout_by_band: Vec<ErrorStats>,
    /// Candidates, best first.
    pub candidates: Vec<CurveCandidate>,
    /// What each present effect contributes.
    pub(crate) contributions: Vec<Contribution>,
    /// Slope tests of the base.
    pub slope_before: Vec<SlopeTest>,
    /// Slope tests after the best candidate.
    pub(crate) slope_after: Vec<SlopeTest>,
    /// Report rows.
    pub(crate) groups: Vec<GroupRow>,
    /// The (set, component, band) with the largest held-out median |error| of the base, and
    /// its held-out median |error| before and after (dB).
    pub worst_group: Option<(usize, &'static str, &'static str, f64, f64)>,
    /// Test-signal checks.
    pub(crate) excursion_checks: Vec<ExcursionCheck>,
    /// Covered excursion (m) and peak current (A) of the base over all excitations.
    pub(crate) range_m: (f64, f64),
    /// Peak current, A.
    pub(crate) i_peak_a: f64,
    /// The verdict.
    pub verdict: CurveVerdict,
    /// Wall time, s.
    pub(crate) seconds: f64,
}

/// Excitation lookup: `which[k]` → `preds[k]`, by excitation index.
fn lookup<'a>(n: usize, which: &[usize], preds: &'a [Prediction]) -> Vec<Option<&'a Prediction>> {
    let mut out = vec![None; n];
    for (k, &e) in which.iter().enumerate() {
        out[e] = Some(&preds[k]);
    }
    out
}

/// The candidates for curves: absent effects the curves can show, richer present curves.
pub fn candidate_list(s: &Speaker, st: &Strengths, two_tone: bool) -> Vec<(Effect, Change)> {
    let present = params::present_effects(s, st);
    let mut out = Vec::new();
    for e in Effect::ALL {
        let applicable = match e {
            Effect::L2 | Effect::R2 => s.has_l2r2(),
            Effect::Doppler => two_tone,
            Effect::BoxCompression | Effect::Reluctance => s.has_effect_data(e),
            Effect::Heating => false,
            _ => true,
        };
        if !applicable {
            continue;
        }
        if present.contains(&e) {
            if matches!(e, Effect::Bl | Effect::Kms | Effect::Le | Effect::LeCurrent) {
                out.push((e, Change::Richer));
            }
        } else {
            out.push((e, Change::Add));
        }
    }
    out
}

/// The parameters of a candidate (and its strengths switched on in `map`).
fn candidate_params(map: &mut ParamMap, effect: Effect, change: Change) -> Vec<Param> {
    match change {
        Change::Add => params::effect_params(map, effect),
        Change::Richer => match effect {
            Effect::LeCurrent => (1..=4).map(Param::LeCurrent).collect(),
            _ => params::richer_params(map, effect),
        },
    }
}

/// Everything a fit needs about the data.
struct Problem<'a> {
    sets: &'a [CurveSet],
    excs: &'a [Excitation],
    targets: &'a [Target],
    opts: &'a CurveOptions,
}

impl Problem<'_> {
    /// Excitations holding a non-excluded target selected by `part`.
    fn excitations_of(&self, part: &(dyn Fn(&Excitation) -> bool + Sync)) -> Vec<usize> {
        let mut v: Vec<usize> = self
            .targets
            .iter()
            .filter(|t| !t.excluded && part(&self.excs[t.excitation]))
            .map(|t| t.excitation)
            .collect();
        v.dedup();
        v.sort_unstable();
        v.dedup();
        v
    }

    fn predict(
        &self,
        s: &Speaker,
        st: Strengths,
        which: &[usize],
    ) -> Result<Vec<Prediction>, EngineError> {
        score::predict_many(
            s,
            st,
            self.sets,
            self.excs,
            which,
            &self.opts.plan,
            self.opts.sample_rate_hz,
        )
    }

    /// Errors (dB) of the non-excluded targets of `part`, and their bands.
    fn errors(
        &self,
        s: &Speaker,
        st: Strengths,
        part: &(dyn Fn(&Excitation) -> bool + Sync),
    ) -> Option<Vec<(usize, f64)>> {
        let which = self.excitations_of(part);
        let preds = self.predict(s, st, &which).ok()?;
        let look = lookup(self.excs.len(), &which, &preds);
        self.targets
            .iter()
            .filter(|t| !t.excluded && part(&self.excs[t.excitation]))
            .map(|t| {
                score::error_db(t, &look, self.opts.floor_db)
                    .map(|e| (score::band_of(t.freq_hz), e))
            })
            .collect()
    }

    /// Why a model cannot be simulated (`None`: it can); `min_relative` from
    /// [`ParamMap::min_relative`].
    fn unusable(&self, s: &Speaker, min_relative: f64) -> Option<String> {
        if min_relative < 0.05 {
            return Some(format!(
                "has a curve at {:.0} % of its rest value",
                100.0 * min_relative
            ));
        }
        if let Err(e) = s.validate() {
            return Some(format!("is invalid: {e}"));
        }
        None
    }

    /// Fits `ps` of `map` on the targets of `part`; returns (vector, evaluations).
    fn fit(
        &self,
        map: &ParamMap,
        ps_start: &[f64],
        part: &(dyn Fn(&Excitation) -> bool + Sync),
    ) -> Option<(Vec<f64>, usize)> {
        if ps_start.is_empty() {
            return Some((Vec::new(), 0));
        }
        // A trial that needs far more than the start's internal rate is a bad step, not a
        // simulation (as in the time-domain fit: `fit::objective::MAX_TRIAL_FACTOR_GROWTH`).
        let cfg = ProcessorConfig {
            oversampling: self.opts.plan.oversampling,
            ..ProcessorConfig::new(self.opts.sample_rate_hz)
        };
        let factor = |s: &Speaker| required_factor(s, &cfg);
        let limit = factor(&map.speaker(ps_start))? * MAX_TRIAL_FACTOR_GROWTH;
        let residual = |v: &[f64]| -> Option<Vec<f64>> {
            let s = map.speaker(v);
            if self.unusable(&s, map.min_relative(&s)).is_some() {
                return None;
            }
            if factor(&s).is_none_or(|f| f > limit) {
                return None;
            }
            self.errors(&s, map.strengths, part)
                .map(|e| e.into_iter().map(|(_, e)| e).collect())
        };
        let out = lm::minimize(
            &residual,
            ps_start,
            &LmOptions {
                max_evaluations: self.opts.max_evaluations,
                ..LmOptions::default()
            },
            &|_| {},
        )?;
        Some((out.params, out.evaluations))
    }
}

fn by_band(errs: &[(usize, f64)]) -> Vec<ErrorStats> {
    (0..BANDS.len())
        .map(|b| {
            let v: Vec<f64> = errs.iter().filter(|e| e.0 == b).map(|e| e.1).collect();
            score::stats(&v)
        })
        .collect()
}

fn all_stats(errs: &[(usize, f64)]) -> ErrorStats {
    score::stats(&errs.iter().map(|e| e.1).collect::<Vec<_>>())
}

/// Diagnose `model` against the curve `sets`. `progress` receives a line per finished step.
pub fn diagnose_curves(
    model: &Speaker,
    strengths: Strengths,
    sets: &[CurveSet],
    opts: &CurveOptions,
    progress: &(dyn Fn(&str) + Sync),
) -> Result<CurveDiagnosis, CurveError> {
    let t0 = std::time::Instant::now();
    let excs = score::excitations(sets);
    let all: Vec<usize> = (0..excs.len()).collect();
    let fs = opts.sample_rate_hz;
    let base_preds = score::predict_many(model, strengths, sets, &excs, &all, &opts.plan, fs)?;
    let mut targets = score::targets(sets, &excs, &base_preds);
    for (k, s) in sets.iter().enumerate() {
        if !targets.iter().any(|t| excs[t.excitation].set == k) {
            return Err(CurveError::NoPoints(s.origin.clone()));
        }
    }
    let base_look: Vec<Option<&Prediction>> = base_preds.iter().map(Some).collect();
    let slope_before = score::slope_tests(
        sets,
        &targets,
        &excs,
        &base_look,
        opts.floor_db,
        &opts.slope,
    );
    for t in targets.iter_mut() {
        let e = &excs[t.excitation];
        t.excluded = slope_before.iter().any(|s| {
            s.outside
                && s.set == e.set
                && s.component == t.name
                && s.band == score::band_of(t.freq_hz)
        });
    }
    let range_m = {
        let lo = base_preds
            .iter()
            .map(|p| p.peaks.x_min_m)
            .fold(0.0, f64::min);
        let hi = base_preds
            .iter()
            .map(|p| p.peaks.x_max_m)
            .fold(0.0, f64::max);
        (1.1 * lo.min(-1e-4), 1.1 * hi.max(1e-4))
    };
    let i_peak_a = base_preds
        .iter()
        .map(|p| p.peaks.i_peak_a)
        .fold(0.0, f64::max);
    let problem = Problem {
        sets,
        excs: &excs,
        targets: &targets,
        opts,
    };
    let test = |e: &Excitation| !e.train;
    let train = |e: &Excitation| e.train;
    let base_errs = problem.errors(model, strengths, &test).unwrap_or_default();
    let base_heldout = all_stats(&base_errs);
    let base_heldout_by_band = by_band(&base_errs);
    progress(&format!(
        "base model: held-out RMS error {:.1} dB, median |error| {:.1} dB ({} points)",
        base_heldout.rms_db, base_heldout.median_abs_db, base_heldout.n
    ));

    let two_tone = sets
        .iter()
        .any(|s| matches!(s.kind, TestKind::TwoTone { .. }));
    let cands = candidate_list(model, &strengths, two_tone);
    let results: Vec<Option<CurveCandidate>> = cands
        .par_iter()
        .map(|&(effect, change)| {
            let t = std::time::Instant::now();
            let mut map = ParamMap::new(model.clone(), strengths, range_m, i_peak_a);
            for p in candidate_params(&mut map, effect, change) {
                map.push(p);
            }
            let start = map.start_vector();
            let label = match change {
                Change::Add => effect.label().to_string(),
                Change::Richer => format!("{} (richer curve)", effect.label()),
            };
            let failed = |why: String| {
                progress(&format!("  {label}: not scored ({why})"));
                None
            };
            if let Some(why) =
                problem.unusable(&map.speaker(&start), map.min_relative(&map.speaker(&start)))
            {
                return failed(format!("its start model {why}"));
            }
            let Some((v, evaluations)) = problem.fit(&map, &start, &train) else {
                return failed("the fit could not simulate its start".into());
            };
            let spk = map.speaker(&v);
            if map.min_relative(&spk) < 0.05 {
                return failed("the fitted curves leave the physical range".into());
            }
            let errs = problem.errors(&spk, map.strengths, &test)?;
            let heldout = all_stats(&errs);
            let reduction_db = base_heldout.rms_db - heldout.rms_db;
            let score_db = reduction_db - opts.penalty_db_per_param * v.len() as f64;
            progress(&format!(
                "  {label}: held-out RMS {:.1} dB ({reduction_db:+.1} dB), median |error| {:.1} dB",
                heldout.rms_db, heldout.median_abs_db
            ));
            Some(CurveCandidate {
                effect_key: effect.key().to_string(),
                label,
                change,
                added_params: v.len(),
                params: map
                    .params
                    .iter()
                    .map(|p| p.name())
                    .zip(v.iter().copied())
                    .collect(),
                heldout,
                heldout_by_band: by_band(&errs),
                reduction_db,
                score_db,
                significant: score_db > opts.min_reduction_db,
                evaluations,
                seconds: t.elapsed().as_secs_f64(),
                fitted: Some(Fitted {
                    speaker: spk,
                    strengths: map.strengths,
                }),
            })
        })
        .collect();
    let mut candidates: Vec<CurveCandidate> = results.into_iter().flatten().collect();
    candidates.sort_by(|a, b| b.score_db.total_cmp(&a.score_db));

    // What the present effects contribute (switched off), on the held-out points.
    let present: Vec<Effect> = params::present_effects(model, &strengths)
        .into_iter()
        .filter(|e| !matches!(e, Effect::Heating))
        .collect();
    let top_levels: Vec<String> = excs
        .iter()
        .map(|e| e.set)
        .collect::<std::collections::BTreeSet<_>>()
        .into_iter()
        .filter_map(|k| {
            excs.iter()
                .filter(|e| e.set == k)
                .max_by(|a, b| a.v_rms.total_cmp(&b.v_rms))
                .map(|e| format!("{k}/{}", e.level))
        })
        .collect();
    let top = |e: &Excitation| !e.train && top_levels.contains(&format!("{}/{}", e.set, e.level));
    let top_with = by_band(&problem.errors(model, strengths, &top).unwrap_or_default());
    let contributions: Vec<Contribution> = present
        .par_iter()
        .filter_map(|&e| {
            let st = strengths.with(e, 0.0);
            let errs = problem.errors(model, st, &test)?;
            let top_without = by_band(&problem.errors(model, st, &top)?);
            Some(Contribution {
                effect_key: e.key().to_string(),
                label: e.label().to_string(),
                heldout_without: all_stats(&errs),
                by_band_without: by_band(&errs),
                top_level_by_band: top_without
                    .iter()
                    .zip(&top_with)
                    .map(|(w, b)| (w.median_abs_db, b.median_abs_db))
                    .collect(),
            })
        })
        .collect();

    let best = candidates.first().filter(|c| c.significant);
    let best_predictions = match best.and_then(|b| b.fitted.as_ref()) {
        Some(f) => Some(score::predict_many(
            &f.speaker,
            f.strengths,
            sets,
            &excs,
            &all,
            &opts.plan,
            fs,
        )?),
        None => None,
    };
    let after_preds = best_predictions.as_ref().unwrap_or(&base_preds);
    let after_look: Vec<Option<&Prediction>> = after_preds.iter().map(Some).collect();
    let slope_after = score::slope_tests(
        sets,
        &targets,
        &excs,
        &after_look,
        opts.floor_db,
        &opts.slope,
    );
    let g_before = score::group_stats(&targets, &excs, &base_look, opts.floor_db, &|_| true);
    let g_after = score::group_stats(&targets, &excs, &after_look, opts.floor_db, &|_| true);
    let groups: Vec<GroupRow> = g_before
        .iter()
        .map(|(k, b)| GroupRow {
            set: k.set,
            component: k.component,
            band: BANDS[k.band],
            level: k.level.clone(),
            before: *b,
            after: g_after.get(k).copied().unwrap_or_default(),
            excluded: slope_before.iter().any(|s| {
                s.outside && s.set == k.set && s.component == k.component && s.band == k.band
            }),
        })
        .collect();
    let worst_group = worst_group(&targets, &excs, &base_look, &after_look, opts.floor_db);
    let excursion_checks = excursion_checks(sets, &excs, &base_preds);
    let verdict = judge(&base_heldout, &candidates, &slope_before, sets, opts);
    Ok(CurveDiagnosis {
        sets: sets
            .iter()
            .map(|s| SetInfo {
                origin: s.origin.clone(),
                kind: s.kind,
                signal_stated: s.signal_stated,
                levels: s.levels(),
                grid: s.grid,
            })
            .collect(),
        excitations: excs.clone(),
        targets: targets.clone(),
        base_predictions: base_preds.clone(),
        best_predictions: best_predictions.clone(),
        base_heldout,
        base_heldout_by_band,
        candidates,
        contributions,
        slope_before,
        slope_after,
        groups,
        worst_group,
        excursion_checks,
        range_m,
        i_peak_a,
        verdict,
        seconds: t0.elapsed().as_secs_f64(),
    })
}

/// |error| before and after per (set, component, band index).
type GroupErrors = std::collections::BTreeMap<(usize, &'static str, usize), (Vec<f64>, Vec<f64>)>;

/// The held-out (set, component, band) group with the largest base median |error|.
fn worst_group(
    targets: &[Target],
    excs: &[Excitation],
    before: &[Option<&Prediction>],
    after: &[Option<&Prediction>],
    floor_db: f64,
) -> Option<(usize, &'static str, &'static str, f64, f64)> {
    let mut groups: GroupErrors = Default::default();
    for t in targets
        .iter()
        .filter(|t| !t.excluded && !excs[t.excitation].train)
    {
        let (Some(b), Some(a)) = (
            score::error_db(t, before, floor_db),
            score::error_db(t, after, floor_db),
        ) else {
            continue;
        };
        let g = groups
            .entry((excs[t.excitation].set, t.name, score::band_of(t.freq_hz)))
            .or_default();
        g.0.push(b.abs());
        g.1.push(a.abs());
    }
    groups
        .into_iter()
        .map(|((s, c, b), (vb, va))| (s, c, BANDS[b], score::median(vb), score::median(va)))
        .max_by(|x, y| x.3.total_cmp(&y.3))
}

/// The test-signal check alone: the stated bass-tone excursions of the two-tone `sets`
/// against the model's (one steady-state simulation per level and grid frequency).
pub fn check_excursions(
    model: &Speaker,
    strengths: Strengths,
    sets: &[CurveSet],
    opts: &CurveOptions,
) -> Result<Vec<ExcursionCheck>, CurveError> {
    let excs = score::excitations(sets);
    let all: Vec<usize> = (0..excs.len()).collect();
    let preds = score::predict_many(
        model,
        strengths,
        sets,
        &excs,
        &all,
        &opts.plan,
        opts.sample_rate_hz,
    )?;
    Ok(excursion_checks(sets, &excs, &preds))
}

/// The stated bass-tone excursions against the model's (base predictions).
fn excursion_checks(
    sets: &[CurveSet],
    excs: &[Excitation],
    preds: &[Prediction],
) -> Vec<ExcursionCheck> {
    use crate::compare::distortion::{LevelVoltage, TwoToneSignal};
    let mut out = Vec::new();
    for (k, set) in sets.iter().enumerate() {
        let TestKind::TwoTone { signal, .. } = set.kind else {
            continue;
        };
        for (level, v) in set.levels() {
            let Some(&stated_mm) = set.stated_bass_excursion_mm.get(&level) else {
                continue;
            };
            let x: Vec<f64> = excs
                .iter()
                .zip(preds)
                .filter(|(e, _)| e.set == k && e.level == level)
                .map(|(_, p)| p.peaks.x_tone_m)
                .collect();
            let model_mm = score::median(x) * 1e3;
            let a1 = signal.peaks_v(v).0;
            let alternatives = [
                (4.0, LevelVoltage::Total),
                (4.0, LevelVoltage::Each),
                (1.0, LevelVoltage::Total),
            ]
            .iter()
            .map(|&(ratio, level_voltage_is)| {
                let alt = TwoToneSignal {
                    ratio,
                    level_voltage_is,
                };
                let scale = alt.peaks_v(v).0 / a1;
                (
                    format!("{ratio}:1 {level_voltage_is:?}").to_lowercase(),
                    stated_mm / (model_mm * scale),
                )
            })
            .collect();
            out.push(ExcursionCheck {
                set: k,
                level,
                v_rms: v,
                stated_mm,
                model_mm,
                ratio: stated_mm / model_mm,
                alternatives,
            });
        }
    }
    out
}

fn judge(
    base: &ErrorStats,
    candidates: &[CurveCandidate],
    slopes: &[SlopeTest],
    sets: &[CurveSet],
    opts: &CurveOptions,
) -> CurveVerdict {
    let outside: Vec<String> = slopes
        .iter()
        .filter(|s| s.outside)
        .map(|s| {
            format!(
                "{} {} {} (plateau {:.0} dB, level slope {:+.2} dB/dB, model {:.0} dB too low)",
                short(&sets[s.set].origin),
                s.component,
                BANDS[s.band],
                s.excess_level_db,
                s.excess_slope_db_per_db,
                s.gap_db
            )
        })
        .collect();
    let outside_text = if outside.is_empty() {
        String::new()
    } else {
        format!(
            "; outside the lumped model (a residual that does not grow with drive, left out of the fits): {}",
            outside.join("; ")
        )
    };
    if base.rms_db <= opts.right_within_db {
        return CurveVerdict {
            kind: if outside.is_empty() {
                CurveVerdictKind::ModelRight
            } else {
                CurveVerdictKind::OutsideLumpedModel
            },
            effect_key: None,
            text: format!(
                "model is right where the lumped model applies: held-out RMS error {:.1} dB (median |error| {:.1} dB); no effect claimed{outside_text}",
                base.rms_db, base.median_abs_db
            ),
        };
    }
    match candidates.first() {
        Some(b) if b.significant => {
            let mut text = format!(
                "missing effect: {} — held-out RMS error {:.1} dB → {:.1} dB, median |error| {:.1} dB → {:.1} dB",
                b.label, base.rms_db, b.heldout.rms_db, base.median_abs_db, b.heldout.median_abs_db
            );
            if let Some(n) = candidates.get(1) {
                text.push_str(&format!("; next: {} {:.1} dB", n.label, n.heldout.rms_db));
            }
            text.push_str(&outside_text);
            CurveVerdict {
                kind: CurveVerdictKind::MissingEffect,
                effect_key: Some(b.effect_key.clone()),
                text,
            }
        }
        _ if !outside.is_empty() => CurveVerdict {
            kind: CurveVerdictKind::OutsideLumpedModel,
            effect_key: None,
            text: format!(
                "no catalogue effect is claimed (held-out RMS error {:.1} dB){outside_text}",
                base.rms_db
            ),
        },
        _ => CurveVerdict {
            kind: CurveVerdictKind::Unexplained,
            effect_key: None,
            text: format!(
                "unexplained: held-out RMS error {:.1} dB grows with level but no catalogue effect reduces it by more than {:.1} dB",
                base.rms_db, opts.min_reduction_db
            ),
        },
    }
}

/// The file name of a path (for compact text).
pub(crate) fn short(origin: &str) -> &str {
    std::path::Path::new(origin)
        .file_name()
        .and_then(|n| n.to_str())
        .unwrap_or(origin)
}

/// The result of `fit --distortion`.
#[derive(Clone, Debug)]
pub struct CurveFit {
    /// The fitted model (the input model when nothing is significant).
    pub fitted: Fitted,
    /// Labels of the effects added or refitted.
    pub changed: Vec<String>,
    /// Errors of the input model and of the fitted one, over every non-excluded point.
    pub before: ErrorStats,
    /// After.
    pub after: ErrorStats,
    /// The diagnosis it started from.
    pub diagnosis: CurveDiagnosis,
}

/// Fit the nonlinear curves to measured distortion curves: diagnose, take the significant
/// candidates (at most three, jointly, when together they do better held out than the best
/// alone), then refit their parameters on every point.
pub fn fit_curves(
    model: &Speaker,
    strengths: Strengths,
    sets: &[CurveSet],
    opts: &CurveOptions,
    progress: &(dyn Fn(&str) + Sync),
) -> Result<CurveFit, CurveError> {
    let d = diagnose_curves(model, strengths, sets, opts, progress)?;
    let problem = Problem {
        sets,
        excs: &d.excitations,
        targets: &d.targets,
        opts,
    };
    let every = |_: &Excitation| true;
    let before = all_stats(&problem.errors(model, strengths, &every).unwrap_or_default());
    let chosen: Vec<&CurveCandidate> = d
        .candidates
        .iter()
        .filter(|c| c.significant)
        .take(3)
        .collect();
    let unchanged = Fitted {
        speaker: model.clone(),
        strengths,
    };
    if chosen.is_empty() {
        return Ok(CurveFit {
            fitted: unchanged,
            changed: Vec::new(),
            before,
            after: before,
            diagnosis: d,
        });
    }
    let build = |list: &[&CurveCandidate]| {
        let mut map = ParamMap::new(model.clone(), strengths, d.range_m, d.i_peak_a);
        for c in list {
            let e = Effect::from_key(&c.effect_key).unwrap_or(Effect::Bl);
            for p in candidate_params(&mut map, e, c.change) {
                map.push(p);
            }
        }
        // Start from each candidate's own fit.
        let start: Vec<f64> = map
            .params
            .iter()
            .map(|p| {
                let name = p.name();
                list.iter()
                    .find_map(|c| c.params.iter().find(|(n, _)| *n == name).map(|(_, v)| *v))
                    .unwrap_or(0.0)
            })
            .collect();
        (map, start)
    };
    let train = |e: &Excitation| e.train;
    let test = |e: &Excitation| !e.train;
    let mut use_list = vec![chosen[0]];
    if chosen.len() > 1 {
        let (map, start) = build(&chosen);
        if let Some((v, _)) = problem.fit(&map, &start, &train) {
            let s = map.speaker(&v);
            let joint = problem
                .errors(&s, map.strengths, &test)
                .map(|e| all_stats(&e).rms_db);
            progress(&format!(
                "joint fit of {}: held-out RMS {:.1} dB (best alone {:.1} dB)",
                chosen
                    .iter()
                    .map(|c| c.label.as_str())
                    .collect::<Vec<_>>()
                    .join(" + "),
                joint.unwrap_or(f64::NAN),
                chosen[0].heldout.rms_db
            ));
            if joint.is_some_and(|j| j < chosen[0].heldout.rms_db - opts.min_reduction_db) {
                use_list = chosen.clone();
            }
        }
    }
    let (map, start) = build(&use_list);
    let (v, _) = problem.fit(&map, &start, &every).unwrap_or((start, 0));
    let speaker = map.speaker(&v);
    let after = all_stats(
        &problem
            .errors(&speaker, map.strengths, &every)
            .unwrap_or_default(),
    );
    progress(&format!(
        "refit on every point: RMS error {:.1} dB → {:.1} dB",
        before.rms_db, after.rms_db
    ));
    Ok(CurveFit {
        fitted: Fitted {
            speaker,
            strengths: map.strengths,
        },
        changed: use_list.iter().map(|c| c.label.clone()).collect(),
        before,
        after,
        diagnosis: d,
    })
}

/// Engine-made curves (for tests and demos): `truth` predicted at every level × grid
/// frequency of `kind`, plus Gaussian "measurement" noise of `noise_db` (dB, seeded).
#[allow(clippy::too_many_arguments)]
pub fn synthetic_set(
    truth: &Speaker,
    st: Strengths,
    kind: TestKind,
    levels: &[(&str, f64)],
    grid: FrequencyGrid,
    plan: &SteadyPlan,
    fs: f64,
    noise_db: f64,
    seed: u64,
    origin: &str,
) -> Result<CurveSet, EngineError> {
    let mut curves = DistortionCurves::default();
    let mut set = CurveSet {
        origin: origin.to_string(),
        kind,
        signal_stated: data::Stated::Csv,
        curves: DistortionCurves::default(),
        level_voltage_v_rms: levels.iter().map(|(l, v)| (l.to_string(), *v)).collect(),
        stated_bass_excursion_mm: Default::default(),
        grid,
    };
    let sets = std::slice::from_ref(&set);
    let named: Vec<(String, f64)> = levels.iter().map(|(l, v)| (l.to_string(), *v)).collect();
    let excs = score::level_grid(0, &named, &grid);
    let which: Vec<usize> = (0..excs.len()).collect();
    let preds = score::predict_many(truth, st, sets, &excs, &which, plan, fs)?;
    let mut g = crate::synthetic::Gauss::new(seed);
    for (e, p) in excs.iter().zip(&preds) {
        for (c, name) in kind.components().iter().enumerate() {
            curves.points.push(DistortionPoint {
                freq_hz: p.freq_hz,
                level: e.level.clone(),
                component: name.to_string(),
                value_db: p.components_db[c] + noise_db * g.sample(),
            });
        }
    }
    // Levels in the given order (the CSV's first-seen order).
    curves.level_voltage_v_rms = set.level_voltage_v_rms.clone();
    set.curves = curves;
    Ok(set)
}
