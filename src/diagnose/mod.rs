//! "Which physical effect is missing?" For every catalogue effect the model
//! lacks (and every present curve that may be too simple), add it, fit it
//! with the base (linear) parameters on the training half of the data
//! (alternating blocks), and measure the error on the held-out half. Rank by
//! held-out error reduction, judged against the noise floor and penalised
//! per added parameter; then say plainly what was found.

pub mod curves;
pub mod story;
pub mod synthetic;
pub mod verdict;

use crate::fit::params::{self, CurveId, Param, ParamMap};
use crate::fit::recording::{Channel, Mask, Recording};
use crate::fit::{self, lm, ChannelError, FitError, FitOptions};
use crate::model::{Effect, Speaker, Strengths};
use rayon::prelude::*;
use serde::Serialize;
pub use verdict::{Verdict, VerdictKind};

/// Options of a diagnosis.
#[derive(Clone, Copy, Debug)]
pub struct DiagnoseOptions {
    /// Length of the alternating train / held-out blocks, s.
    pub block_s: f64,
    /// Fit options of every candidate.
    pub fit: FitOptions,
    /// Penalty per added parameter, dB of held-out reduction.
    pub penalty_db_per_param: f64,
    /// A candidate must reduce the held-out error by more than this (after the penalty), dB.
    pub min_reduction_db: f64,
    /// Below this distance to the noise floor the model is called right, dB.
    pub right_within_db: f64,
    /// A best candidate explaining less than this fraction of the excess
    /// (residual power above noise) leaves the cause outside the catalogue.
    pub min_explained: f64,
}

impl Default for DiagnoseOptions {
    fn default() -> Self {
        Self {
            block_s: 0.2,
            fit: FitOptions {
                max_evaluations: 40,
                ..FitOptions::default()
            },
            penalty_db_per_param: 0.1,
            min_reduction_db: 1.0,
            right_within_db: 3.0,
            min_explained: 0.5,
        }
    }
}

/// What a candidate does to the model.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum CandidateKind {
    /// The effect is absent: add it.
    Add,
    /// The effect is present: refit its curve with a richer polynomial.
    Richer,
}

/// One candidate's held-out result.
#[derive(Clone, Debug, Serialize)]
pub struct Candidate {
    /// The effect.
    pub effect_key: String,
    /// Label for text ("Le(x)").
    pub label: String,
    /// Add or refit richer.
    pub kind: CandidateKind,
    /// Number of added parameters.
    pub added_params: usize,
    /// Held-out error per channel after adding and fitting, dB.
    pub heldout: Vec<ChannelError>,
    /// Combined held-out error (mean of normalised powers over channels), dB.
    pub combined_db: f64,
    /// Reduction of the combined held-out error vs the base, dB (positive = better).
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
}

/// The outcome of a diagnosis.
#[derive(Clone, Debug, Serialize)]
pub struct Diagnosis {
    /// Held-out error of the base model (linear parameters refitted), per channel, dB.
    pub base_heldout: Vec<ChannelError>,
    /// Combined held-out error of the base, dB.
    pub base_combined_db: f64,
    /// Noise floor per channel (re the channel RMS), dB, when estimable.
    pub noise_floor: Vec<(Channel, Option<f64>)>,
    /// Combined noise floor, dB.
    pub noise_combined_db: f64,
    /// Candidates, best first.
    pub candidates: Vec<Candidate>,
    /// The verdict.
    pub verdict: Verdict,
    /// Wall time, s.
    pub seconds: f64,
    #[serde(skip)]
    /// The base model after its linear refit.
    pub base_fitted: Option<(Speaker, Strengths)>,
}

/// Combined error: `10·log10(mean_c 10^(e_c/10))`.
pub fn combine_db(errors: &[f64]) -> f64 {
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
    let has = |c: Channel| rec.channel(c).is_some();
    let mut out = Vec::new();
    for e in Effect::ALL {
        let applicable = match e {
            Effect::L2 | Effect::R2 => s.has_l2r2(),
            Effect::Doppler => has(Channel::Pressure),
            Effect::BoxCompression => {
                !matches!(s.enclosure, crate::model::Enclosure::InfiniteBaffle)
            }
            Effect::Reluctance => !s.le.is_constant() || (s.has_l2r2() && !s.l2.is_constant()),
            Effect::LeCurrent => has(Channel::Current),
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
        }
    }
    out
}

fn richer_params(e: Effect) -> Vec<Param> {
    let (c, order) = match e {
        Effect::Bl => (CurveId::Bl, 6),
        Effect::Kms => (CurveId::Kms, 6),
        Effect::Le => (CurveId::Le, 4),
        _ => return Vec::new(),
    };
    (1..=order).map(|k| Param::Shape(c, k)).collect()
}

/// Noise floor of each channel, from the silences of the voltage.
pub fn noise_floors(rec: &Recording) -> Vec<(Channel, Option<f64>)> {
    rec.channels
        .iter()
        .map(|(c, _)| *c)
        .zip(fit::excerpt::noise_floors_db(rec))
        .collect()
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
    let cfg = fit::engine_config(rec.sample_rate_hz, opts.fit.oversampling);
    let (range, i_peak) = fit::covered_range(model, strengths, rec, &cfg)?;
    let quiet = |_: &str, _: &lm::Progress| {};

    // Base: linear parameters refitted on the training part.
    let mut base_map = ParamMap::new(model.clone(), strengths, range, i_peak);
    for p in fit::linear_params(model, rec) {
        base_map.push(p);
    }
    let o = fit::fit_stage(
        "base",
        &base_map,
        rec,
        &train,
        &test,
        &opts.fit,
        &fit::StageStart::ESTIMATE,
        &quiet,
    )?;
    let (base_spk, delays, rep) = (o.speaker, o.delays_samples, o.report);
    let base_heldout = rep.after.clone();
    let base_combined_db = combine_db(&base_heldout.iter().map(|c| c.error_db).collect::<Vec<_>>());
    progress(&format!(
        "base model (linear parameters refitted): held-out error {base_combined_db:.1} dB"
    ));
    let noise_floor = noise_floors(rec);
    let noise_combined_db = combine_db(
        &noise_floor
            .iter()
            .map(|(_, n)| n.unwrap_or(-120.0))
            .collect::<Vec<_>>(),
    );

    let cands = candidate_list(&base_spk, &strengths, rec);
    let p_base = 10f64.powf(base_combined_db / 10.0);
    let p_noise = 10f64.powf(noise_combined_db / 10.0);
    let results: Vec<Result<Candidate, FitError>> = cands
        .par_iter()
        .map(|&(effect, kind)| {
            let t = std::time::Instant::now();
            let mut map = ParamMap::new(base_spk.clone(), strengths, range, i_peak);
            let mut ps = fit::linear_params(&base_spk, rec);
            let added = match kind {
                CandidateKind::Add => params::effect_params(&mut map, effect),
                CandidateKind::Richer => richer_params(effect),
            };
            let n_added = added.len();
            ps.extend(added);
            for p in ps {
                map.push(p);
            }
            let o = fit::fit_stage(
                effect.key(),
                &map,
                rec,
                &train,
                &test,
                &opts.fit,
                // The candidates' own "before" is not reported: the base's stands in.
                &fit::StageStart {
                    delays: fit::Delays::Fixed(&delays),
                    before: Some(&base_heldout),
                },
                &quiet,
            )?;
            let (spk, rep) = (o.speaker, o.report);
            let combined_db = combine_db(&rep.after.iter().map(|c| c.error_db).collect::<Vec<_>>());
            let reduction_db = base_combined_db - combined_db;
            let score_db = reduction_db - opts.penalty_db_per_param * n_added as f64;
            let p_c = 10f64.powf(combined_db / 10.0);
            let explained = if p_base > p_noise {
                ((p_base - p_c) / (p_base - p_noise)).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let label = match kind {
                CandidateKind::Add => effect.label().to_string(),
                CandidateKind::Richer => format!("{} (richer curve)", effect.label()),
            };
            progress(&format!(
                "  {label}: held-out {combined_db:.1} dB ({reduction_db:+.1} dB)"
            ));
            Ok(Candidate {
                effect_key: effect.key().to_string(),
                label,
                kind,
                added_params: n_added,
                heldout: rep.after,
                combined_db,
                reduction_db,
                score_db,
                explained,
                significant: score_db > opts.min_reduction_db,
                seconds: t.elapsed().as_secs_f64(),
                i_peak_a: i_peak,
                fitted: Some((spk, map.strengths)),
            })
        })
        .collect();
    let mut candidates = Vec::new();
    for r in results {
        candidates.push(r?);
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
        strengths,
        &cfg,
        &delays,
    );
    Ok(Diagnosis {
        base_heldout,
        base_combined_db,
        noise_floor,
        noise_combined_db,
        candidates,
        verdict,
        seconds: t0.elapsed().as_secs_f64(),
        base_fitted: Some((base_spk, strengths)),
    })
}
