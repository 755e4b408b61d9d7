//! "Which physical effect is missing?" (issue 11)
//!
//! 1. **Base**: the input model with every parameter it already has refitted in its own
//!    family ([`fit::fit_staged`], [`FitPlan::All`]) on the training half of the data
//!    (alternating blocks). A curve a few percent off in shape must not pass for a missing
//!    effect.
//! 2. **Already right?** When the base's held-out error is within
//!    [`DiagnoseOptions::right_within_db`] of each channel's own noise floor, nothing is
//!    claimed.
//! 3. **Candidates**: the base plus one catalogue effect it lacks (or a present curve in a
//!    richer family), fitted on the training half: a screening of a few Jacobians with the
//!    candidate's own and the linear parameters free (the base's curves were fitted in step
//!    1; [`DiagnoseOptions::screen_jointly`] frees them too, at about 3× the cost), then the
//!    best [`DiagnoseOptions::finalists`] refitted jointly with every base parameter. The
//!    ranking at the top is that of the joint fits.
//! 4. **Score**, per channel on the held-out half, over the channels whose base error stands
//!    clearly above their own floor (an effect that lives in one channel, Doppler in the
//!    pressure, is not drowned by the others); penalised per added parameter. A candidate
//!    that ends worse than the base it started from is a failed fit: reported, never ranked.
//! 5. **Verdict** ([`verdict::judge`]): the best significant candidate, or "outside the
//!    catalogue" when none explains most of the excess over noise.

pub mod curves;
pub mod iterate;
pub mod story;
pub(crate) mod verdict;

use crate::engine::Output;
use crate::fit::params::{self, ParamMap};
use crate::fit::{self, ChannelError, FitError, FitOptions};
use crate::lm;
use crate::measurement::recording::{Mask, Recording};
use crate::model::{Effect, Speaker, Strengths};
use rayon::prelude::*;
use serde::Serialize;
pub use verdict::VerdictKind;
pub use verdict::{ResidualLocation, Verdict};

/// Options of a diagnosis.
#[derive(Clone, Copy, Debug)]
pub struct DiagnoseOptions {
    /// Length of the alternating train / held-out blocks, s.
    pub block_s: f64,
    /// Fit options of the base and of every candidate.
    pub fit: FitOptions,
    /// Jacobians of each candidate's fit (from the fitted base): a screening.
    pub candidate_jacobians: usize,
    /// Whether the screening fits every base parameter with the candidate's (else only the
    /// linear ones: the base's curves were fitted already, and the finalists refit
    /// everything jointly). Holding the base's curves makes a screening ~3× cheaper.
    pub screen_jointly: bool,
    /// The best this many candidates of the screening fit on ...
    pub finalists: usize,
    /// ... for this many more Jacobians before the final ranking.
    pub finalist_jacobians: usize,
    /// Penalty per added parameter, dB of held-out reduction.
    pub penalty_db_per_param: f64,
    /// A candidate must reduce the held-out error by more than this (after the penalty), dB.
    pub min_reduction_db: f64,
    /// Within this distance of its noise floor a channel is explained, dB; the model is
    /// called right when every channel is.
    pub right_within_db: f64,
    /// A best candidate explaining less than this fraction of the excess
    /// (residual power above noise) leaves the cause outside the catalogue.
    pub min_explained: f64,
}

impl Default for DiagnoseOptions {
    fn default() -> Self {
        Self {
            block_s: 0.2,
            fit: FitOptions::default(),
            candidate_jacobians: 4,
            screen_jointly: false,
            finalists: 3,
            finalist_jacobians: 8,
            penalty_db_per_param: 0.1,
            min_reduction_db: 1.0,
            right_within_db: 3.0,
            min_explained: 0.5,
        }
    }
}

/// A candidate whose held-out error ends this much (dB) above the base it started from is a
/// failed fit (diverged, or fitted the training blocks' noise): reported, never ranked. A
/// smaller loss is an ordinary, insignificant candidate.
pub(crate) const FAILED_FIT_DB: f64 = 3.0;

/// A screening leader explaining at least this fraction of the base's excess over noise,
/// while no other candidate explains [`CONTENDER_EXPLAINED`] of it, is the only finalist
/// (P4's Doppler explains all of the pressure's excess, the next 1 %: polishing the others
/// cost a fifth of the diagnosis).
pub(crate) const CLEAR_WINNER_EXPLAINED: f64 = 0.95;

/// A candidate explaining this fraction of the excess in the screening contests the leader
/// and is polished with it.
pub(crate) const CONTENDER_EXPLAINED: f64 = 0.5;

/// What a candidate does to the model.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum CandidateKind {
    /// The effect is absent: add it.
    Add,
    /// The effect is present: refit its curve with a richer polynomial.
    Richer,
    /// Creep in its other physical form: one series Kelvin–Voigt element (stiffness and
    /// time constant fitted) instead of three parallel Maxwell branches (issue 11, item 4).
    AddSeriesCreep,
}

/// One candidate's held-out result.
#[derive(Clone, Debug, Serialize)]
pub struct Candidate {
    /// The effect.
    pub effect_key: String,
    /// Label for text ("Le(x)").
    pub label: String,
    /// Add or refit richer.
    pub(crate) kind: CandidateKind,
    /// Number of added parameters.
    pub added_params: usize,
    /// Held-out error per channel after adding and fitting, dB.
    pub(crate) heldout: Vec<ChannelError>,
    /// Combined held-out error (mean of normalised powers over channels), dB.
    pub combined_db: f64,
    /// Held-out reduction vs the base over the channels that stand above their noise floor,
    /// each channel's error power in units of its own floor's (`10·log10(Σ base/Σ cand)`),
    /// dB; positive = better.
    pub reduction_db: f64,
    /// Reduction minus the parameter penalty, dB.
    pub score_db: f64,
    /// Fraction of the base's excess over noise that it explains (0…1).
    pub explained: f64,
    /// Whether it passes the significance judgement.
    pub significant: bool,
    /// Wall time of its fit, s.
    pub seconds: f64,
    /// Peak measured current (A): the fitted Le(i) is defined over ±1.1 × this.
    pub i_peak_a: f64,
    #[serde(skip)]
    /// The fitted model with this effect (for `fit --add`).
    pub fitted: Option<(Speaker, Strengths)>,
    #[serde(skip)]
    /// Its nuisance delays (samples, per channel).
    pub(crate) delays_samples: Vec<f64>,
}

/// The outcome of a diagnosis.
#[derive(Clone, Debug, Serialize)]
pub struct Diagnosis {
    /// Held-out error of the base model (every parameter it has refitted), per channel, dB.
    pub(crate) base_heldout: Vec<ChannelError>,
    /// Combined held-out error of the base, dB.
    pub base_combined_db: f64,
    /// Noise floor per channel (re the channel RMS), dB, when estimable.
    pub(crate) noise_floor: Vec<(Output, Option<f64>)>,
    /// Combined noise floor, dB.
    pub noise_combined_db: f64,
    /// Candidates, best first.
    pub candidates: Vec<Candidate>,
    /// Candidates whose fit failed (could not simulate, or ended worse than the base it
    /// started from), with the reason: never ranked.
    pub failed: Vec<(String, String)>,
    /// The verdict.
    pub verdict: Verdict,
    /// Wall time, s.
    pub seconds: f64,
    #[serde(skip)]
    /// The base model after its refit.
    pub(crate) base_fitted: Option<(Speaker, Strengths)>,
}

/// Combined error: `10·log10(mean_c 10^(e_c/10))`.
pub(crate) fn combine_db(errors: &[f64]) -> f64 {
    if errors.is_empty() {
        return f64::NAN;
    }
    let p = errors.iter().map(|e| 10f64.powf(e / 10.0)).sum::<f64>() / errors.len() as f64;
    10.0 * p.max(1e-30).log10()
}

/// The candidates for a model: absent effects (that the data can show) and
/// present curves (richer refit).
pub fn candidate_list(
    s: &Speaker,
    st: &Strengths,
    rec: &Recording,
) -> Vec<(Effect, CandidateKind)> {
    let present = params::present_effects(s, st);
    let has = |c: Output| rec.channel(c).is_some();
    let mut out = Vec::new();
    for e in Effect::ALL {
        let applicable = match e {
            Effect::L2 | Effect::R2 => s.has_l2r2(),
            Effect::Doppler => has(Output::Pressure),
            Effect::BoxCompression | Effect::Reluctance => s.has_effect_data(e),
            Effect::LeCurrent => has(Output::Current),
            _ => true,
        };
        if !applicable {
            continue;
        }
        if present.contains(&e) {
            if matches!(e, Effect::Bl | Effect::Kms | Effect::Le) {
                out.push((e, CandidateKind::Richer));
            }
        } else {
            out.push((e, CandidateKind::Add));
            if e == Effect::Creep {
                out.push((e, CandidateKind::AddSeriesCreep));
            }
        }
    }
    out
}

/// Noise floor of each channel, from the silences of the voltage.
pub fn noise_floors(rec: &Recording) -> Vec<(Output, Option<f64>)> {
    rec.channels
        .iter()
        .map(|(c, _)| *c)
        .zip(fit::excerpt::noise_floors_db(rec))
        .collect()
}

/// Held-out errors (dB, per channel) of `spk` with `delays`: gains estimated on `train`,
/// errors on `test`, default engine configuration.
fn heldout_errors(
    spk: &Speaker,
    st: Strengths,
    rec: &Recording,
    train: &Mask,
    test: &Mask,
    delays: &[f64],
    opts: &FitOptions,
) -> Result<Vec<ChannelError>, FitError> {
    let map = ParamMap::new(spk.clone(), st, (-1e-3, 1e-3), 1.0);
    let cfg =
        crate::engine::ProcessorConfig::for_measurement(rec.sample_rate_hz, opts.oversampling);
    let obj = fit::objective::Objective::new(&map, rec, train, cfg, opts);
    let frames = obj.simulate(&[])?;
    Ok(obj
        .errors_of_frames(&frames, delays, test)
        .0
        .into_iter()
        .map(|(channel, error_db)| ChannelError { channel, error_db })
        .collect())
}

/// The channels (indices) whose base error stands more than `within_db` above their floor.
fn channels_above_floor(
    base: &[ChannelError],
    floors: &[(Output, Option<f64>)],
    within_db: f64,
) -> Vec<usize> {
    base.iter()
        .zip(floors)
        .enumerate()
        .filter(|(_, (b, (_, f)))| b.error_db - f.unwrap_or(-120.0) > within_db)
        .map(|(i, _)| i)
        .collect()
}

fn power(db: f64) -> f64 {
    10f64.powf(db / 10.0)
}

/// Diagnose `model` against `rec`. `progress` receives a line per finished step.
pub fn diagnose(
    model: &Speaker,
    strengths: Strengths,
    rec: &Recording,
    opts: &DiagnoseOptions,
    progress: &(dyn Fn(&str) + Sync),
) -> Result<Diagnosis, FitError> {
    let t0 = std::time::Instant::now();
    model
        .validate()
        .map_err(|e| FitError::Model(e.to_string()))?;
    fit::check_data(rec)?;
    let n = rec.len();
    let block = (opts.block_s * rec.sample_rate_hz) as usize;
    let train = Mask::alternating(n, block, 0, 0);
    let test = Mask::alternating(n, block, 1, 0);
    let cfg =
        crate::engine::ProcessorConfig::for_measurement(rec.sample_rate_hz, opts.fit.oversampling);
    let quiet = |_: &str, _: &lm::Progress| {};
    // A fit of `map` on the training blocks, reported on the held-out ones: the null
    // candidate, each candidate and each finalist.
    let fit_on_train =
        |name: &str, map: &ParamMap, delays: &[f64], before: &[ChannelError], jacobians: usize| {
            fit::fit_stage(
                name,
                map,
                rec,
                &train,
                &test,
                &opts.fit,
                &fit::StageStart {
                    delays: fit::Delays::Start(delays),
                    before: Some(before),
                },
                jacobians,
                &quiet,
            )
        };

    // 1. Base: every parameter the model has, refitted on the training part; a line per
    // Jacobian (the base is the longest single fit of a diagnosis).
    let last_reported = std::sync::Mutex::new((String::new(), 0usize));
    let base_progress = |stage: &str, p: &lm::Progress| {
        if let Ok(mut last) = last_reported.lock() {
            if last.0 != stage || last.1 != p.jacobians {
                *last = (stage.to_string(), p.jacobians);
                progress(&format!(
                    "  base, {stage}: {} Jacobians, cost {:.3e} ({:.0} s)",
                    p.jacobians,
                    p.best_cost,
                    t0.elapsed().as_secs_f64()
                ));
            }
        }
    };
    let base = fit::fit_staged(
        model,
        strengths,
        rec,
        &train,
        &fit::FitPlan::All,
        &opts.fit,
        &base_progress,
    )?;
    let (mut base_spk, st) = (base.speaker, base.strengths);
    let mut delays: Vec<f64> = base
        .nuisance
        .iter()
        .map(|(_, d, _)| d * rec.sample_rate_hz)
        .collect();
    let (range, i_peak) = fit::covered_range(&base_spk, st, rec, &cfg)?;
    let mut base_heldout = heldout_errors(&base_spk, st, rec, &train, &test, &delays, &opts.fit)?;
    // The null candidate: the base with nothing added, fitted on for the budget a
    // candidate gets. Without it an unconverged base makes every candidate look like the
    // missing effect (each just fits on), and the control would claim one. It also restarts
    // the nuisance delays at zero. It runs even when the base's last stage converged by
    // MINPACK's own test: skipped then, P3's second diagnosis stayed 6 dB above the floor in
    // the displacement at 2.5–4 kHz and ended "outside the catalogue".
    {
        let map = fit::refit_map(&base_spk, st, rec, range, i_peak);
        let zeros = vec![0.0; rec.channels.len()];
        let o = fit_on_train(
            "base, fitted on",
            &map,
            &zeros,
            &base_heldout,
            opts.candidate_jacobians,
        )?;
        let mean =
            |e: &[ChannelError]| combine_db(&e.iter().map(|c| c.error_db).collect::<Vec<_>>());
        if mean(&o.report.after) < mean(&base_heldout) {
            base_spk = o.speaker;
            delays = o.delays_samples;
            base_heldout = o.report.after;
        }
    }
    let base_combined_db = combine_db(&base_heldout.iter().map(|c| c.error_db).collect::<Vec<_>>());
    let noise_floor = noise_floors(rec);
    let noise_combined_db = combine_db(
        &noise_floor
            .iter()
            .map(|(_, n)| n.unwrap_or(-120.0))
            .collect::<Vec<_>>(),
    );
    let per_channel: Vec<String> = base_heldout
        .iter()
        .zip(&noise_floor)
        .map(|(b, (_, f))| {
            format!(
                "{} {:.1} dB (floor {})",
                b.channel.key(),
                b.error_db,
                f.map_or("unknown".into(), |f| format!("{f:.1} dB"))
            )
        })
        .collect();
    progress(&format!(
        "base model (every parameter it has refitted, {:.0} s): held-out {}",
        t0.elapsed().as_secs_f64(),
        per_channel.join(", ")
    ));
    let above = channels_above_floor(&base_heldout, &noise_floor, opts.right_within_db);
    if above.is_empty() {
        let text = format!(
            "model is already right: every channel's held-out error is within {:.0} dB of its \
             noise floor ({}); no effect claimed",
            opts.right_within_db,
            per_channel.join(", ")
        );
        return Ok(Diagnosis {
            base_heldout,
            base_combined_db,
            noise_floor,
            noise_combined_db,
            candidates: Vec::new(),
            failed: Vec::new(),
            verdict: Verdict {
                kind: VerdictKind::ModelRight,
                effect_key: None,
                text,
                residual: None,
            },
            seconds: t0.elapsed().as_secs_f64(),
            base_fitted: Some((base_spk, st)),
        });
    }

    // Held-out reduction (dB) and explained fraction of the excess over noise, over the
    // channels that stand above their floor.
    // Both in units of each channel's own noise (its floor): the maximum-likelihood measure
    // the fit minimises, so one channel's large excess (Doppler in the pressure) counts as
    // much as it says.
    let score = |heldout: &[ChannelError]| {
        let (mut base, mut cand, mut base_excess, mut cand_excess) = (0.0, 0.0, 0.0, 0.0);
        for &c in &above {
            let f = power(noise_floor[c].1.unwrap_or(-120.0));
            let (b, p) = (
                power(base_heldout[c].error_db) / f,
                power(heldout[c].error_db) / f,
            );
            base += b;
            cand += p;
            base_excess += b - 1.0;
            cand_excess += (p - 1.0).max(0.0);
        }
        (
            10.0 * (base / cand).log10(),
            (1.0 - cand_excess / base_excess).clamp(0.0, 1.0),
        )
    };

    // 2. Candidates: the base plus one effect, fitted jointly with every base parameter
    //    ([`DiagnoseOptions::candidate_jacobians`] from the base: a screening).
    let cands = candidate_list(&base_spk, &st, rec);
    let zero_delays = vec![0.0; rec.channels.len()];
    let results: Vec<Result<Candidate, (String, String)>> = cands
        .par_iter()
        .map(|&(effect, kind)| {
            let t = std::time::Instant::now();
            let label = match kind {
                CandidateKind::Add if effect == Effect::Creep => {
                    format!("{} (parallel Maxwell)", effect.label())
                }
                CandidateKind::Add => effect.label().to_string(),
                CandidateKind::Richer => format!("{} (richer curve)", effect.label()),
                CandidateKind::AddSeriesCreep => {
                    format!("{} (series Kelvin–Voigt)", effect.label())
                }
            };
            let mut map = ParamMap::new(base_spk.clone(), st, range, i_peak);
            let n_base = {
                let mut ps = fit::linear_params(&base_spk, rec);
                if opts.screen_jointly {
                    ps.extend(
                        params::present_effects(&base_spk, &st)
                            .into_iter()
                            .filter(|e| !(kind == CandidateKind::Richer && *e == effect))
                            .flat_map(|e| params::own_params(&map, e)),
                    );
                }
                map.extend(ps);
                map.params.len()
            };
            let added = match kind {
                CandidateKind::Add => params::effect_params(&mut map, effect),
                CandidateKind::Richer => params::richer_params(&map, effect),
                CandidateKind::AddSeriesCreep => params::series_creep_params(&mut map),
            };
            map.extend(added);
            let n_added = map.params.len() - n_base;
            let fail = |why: String| {
                progress(&format!("  {label}: failed fit ({why})"));
                (label.clone(), why)
            };
            // Nuisance delays start at zero, the sensors' truth when the bundle states no
            // latency: the base's may sit at their bound standing in for the very effect
            // this candidate adds (a creep's phase near resonance).
            let o = fit_on_train(
                effect.key(),
                &map,
                &zero_delays,
                &base_heldout,
                opts.candidate_jacobians,
            )
            .map_err(|e| fail(e.to_string()))?;
            let heldout = o.report.after;
            let combined_db = combine_db(&heldout.iter().map(|c| c.error_db).collect::<Vec<_>>());
            if combined_db > base_combined_db + FAILED_FIT_DB {
                return Err(fail(format!(
                    "held-out {combined_db:.1} dB, far worse than the base it started from \
                     ({base_combined_db:.1} dB): the fit diverged or overfitted"
                )));
            }
            let (reduction_db, explained) = score(&heldout);
            let score_db = reduction_db - opts.penalty_db_per_param * n_added as f64;
            progress(&format!(
                "  {label}: held-out {combined_db:.1} dB ({reduction_db:+.1} dB where the base \
                 stands above its floor, explains {:.0} %, {:.0} s)",
                100.0 * explained,
                t.elapsed().as_secs_f64()
            ));
            Ok(Candidate {
                effect_key: effect.key().to_string(),
                label,
                kind,
                added_params: n_added,
                heldout,
                combined_db,
                reduction_db,
                score_db,
                explained,
                significant: score_db > opts.min_reduction_db,
                seconds: t.elapsed().as_secs_f64(),
                i_peak_a: i_peak,
                fitted: Some((o.speaker, map.strengths)),
                delays_samples: o.delays_samples,
            })
        })
        .collect();
    let mut candidates = Vec::new();
    let mut failed = Vec::new();
    for r in results {
        match r {
            Ok(c) => candidates.push(c),
            Err(f) => failed.push(f),
        }
    }
    candidates.sort_by(|a, b| b.score_db.total_cmp(&a.score_db));
    // 3. The finalists' fits run on from where the screening left them, so the winner's
    //    held-out fall is that of a converged fit, and the ranking is re-decided.
    // A clear winner is the only finalist: its screening explains nearly all of the excess
    // over noise, and no other explains even half of it (a residual that another effect
    // explains as well stays a contest: Le(x) against R2(x) in P1).
    let clear_winner = match candidates.as_slice() {
        [first, rest @ ..] => {
            first.explained >= CLEAR_WINNER_EXPLAINED
                && rest.iter().all(|c| c.explained < CONTENDER_EXPLAINED)
        }
        [] => false,
    };
    let n_final = if clear_winner {
        1
    } else {
        opts.finalists.min(candidates.len())
    };
    let polished: Vec<Candidate> = candidates[..n_final]
        .par_iter()
        .map(|c| {
            let t = std::time::Instant::now();
            let Some((spk, cst)) = c.fitted.clone() else {
                return c.clone();
            };
            let map = fit::refit_map(&spk, cst, rec, range, i_peak);
            let o = match fit_on_train(
                &c.effect_key,
                &map,
                &c.delays_samples,
                &c.heldout,
                opts.finalist_jacobians,
            ) {
                Ok(o) => o,
                Err(e) => {
                    progress(&format!(
                        "  {} (finalist): the joint refit failed ({e}); its screening stands",
                        c.label
                    ));
                    return c.clone();
                }
            };
            let heldout = o.report.after;
            let (reduction_db, explained) = score(&heldout);
            let score_db = reduction_db - opts.penalty_db_per_param * c.added_params as f64;
            progress(&format!(
                "  {} (finalist, {} more Jacobians): {:+.1} dB → {reduction_db:+.1} dB",
                c.label, opts.finalist_jacobians, c.reduction_db
            ));
            Candidate {
                combined_db: combine_db(&heldout.iter().map(|c| c.error_db).collect::<Vec<_>>()),
                heldout,
                reduction_db,
                score_db,
                explained,
                significant: score_db > opts.min_reduction_db,
                seconds: c.seconds + t.elapsed().as_secs_f64(),
                fitted: Some((o.speaker, map.strengths)),
                delays_samples: o.delays_samples,
                ..c.clone()
            }
        })
        .collect();
    for (k, c) in polished.into_iter().enumerate() {
        candidates[k] = c;
    }
    candidates.sort_by(|a, b| b.score_db.total_cmp(&a.score_db));
    let verdict = verdict::judge(
        &base_heldout,
        base_combined_db,
        noise_combined_db,
        &candidates,
        opts,
        rec,
        &base_spk,
        st,
        &cfg,
        &delays,
    );
    Ok(Diagnosis {
        base_heldout,
        base_combined_db,
        noise_floor,
        noise_combined_db,
        candidates,
        failed,
        verdict,
        seconds: t0.elapsed().as_secs_f64(),
        base_fitted: Some((base_spk, st)),
    })
}
