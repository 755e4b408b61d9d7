//! The whole loop in one command (issue 11): diagnose (its base is the model with every
//! parameter it has fitted), add the winner, refit everything, diagnose again, until the model is "already right" or
//! the residual is "outside the catalogue" (or a round limit). Every step's error on all
//! data goes into a [`Story`] (start → fitted → + effect 1 → …).

use super::story::Story;
use super::{diagnose, noise_floors, DiagnoseOptions, Diagnosis, VerdictKind};
use crate::fit::{self, FitError, FitPlan, FitResult};
use crate::lm;
use crate::measurement::recording::{Mask, Recording};
use crate::model::{Speaker, Strengths};

/// The outcome of [`iterate`].
#[derive(Clone, Debug)]
pub struct Iteration {
    /// The error per step, on all data.
    pub story: Story,
    /// Every diagnosis, in order.
    pub diagnoses: Vec<Diagnosis>,
    /// Effects added (labels), in order.
    pub added: Vec<String>,
    /// The final model.
    pub speaker: Speaker,
    /// Its strengths.
    pub strengths: Strengths,
    /// Wall time, s.
    pub seconds: f64,
}

impl Iteration {
    /// The last verdict's kind.
    pub fn final_kind(&self) -> Option<VerdictKind> {
        self.diagnoses.last().map(|d| d.verdict.kind)
    }
}

/// The error (dB per channel) of `s` on `mask` with delays estimated, as a fit reports it.
fn errors_on(
    s: &Speaker,
    st: Strengths,
    rec: &Recording,
    mask: &Mask,
    opts: &fit::FitOptions,
) -> Result<Vec<(crate::engine::Output, f64)>, FitError> {
    let map = crate::fit::params::ParamMap::new(s.clone(), st, (-1e-3, 1e-3), 1.0);
    let cfg =
        crate::engine::ProcessorConfig::for_measurement(rec.sample_rate_hz, opts.oversampling);
    let mut o = fit::objective::Objective::new(&map, rec, mask, cfg, opts);
    o.estimate_delays(&[])?;
    let f = o.simulate(&[])?;
    Ok(o.errors_of_frames(&f, &o.delays_samples, mask).0)
}

fn after(f: &FitResult) -> Vec<(crate::engine::Output, f64)> {
    f.stages
        .last()
        .map(|s| s.after.iter().map(|c| (c.channel, c.error_db)).collect())
        .unwrap_or_default()
}

/// Run the loop from `model` on `rec`, at most `max_rounds` diagnoses. `progress` receives a
/// line per finished step.
pub fn iterate(
    model: &Speaker,
    strengths: Strengths,
    rec: &Recording,
    opts: &DiagnoseOptions,
    max_rounds: usize,
    progress: &(dyn Fn(&str) + Sync),
) -> Result<Iteration, FitError> {
    let t0 = std::time::Instant::now();
    let all = Mask::all(rec.len(), 0);
    let quiet = |_: &str, _: &lm::Progress| {};
    let mut story = Story {
        noise_floor: noise_floors(rec),
        ..Default::default()
    };
    story.push(
        "start model",
        errors_on(model, strengths, rec, &all, &opts.fit)?,
    );
    let (mut spk, mut st) = (model.clone(), strengths);
    let mut dopts = *opts;
    let mut diagnoses = Vec::new();
    let mut added = Vec::new();
    for round in 0..max_rounds {
        let d = diagnose(&spk, st, rec, &dopts, progress)?;
        progress(&format!("verdict: {}", d.verdict.text));
        if let Some((b, bst)) = &d.base_fitted {
            let label = if round == 0 {
                "fitted (its own parameters)".to_string()
            } else {
                "refitted".to_string()
            };
            story.push(label, errors_on(b, *bst, rec, &all, &opts.fit)?);
            // The diagnosis's fitted base is the model from here on (the final one when
            // the verdict is "already right" or "outside the catalogue").
            (spk, st) = (b.clone(), *bst);
        }
        let next = match d.verdict.kind {
            VerdictKind::MissingEffect => d
                .candidates
                .first()
                .and_then(|c| c.fitted.clone().map(|(s, cst)| (s, cst, c.label.clone()))),
            _ => None,
        };
        diagnoses.push(d);
        let Some((cand, cst, label)) = next else {
            break;
        };
        // The winner, fitted on the training half, refitted with everything on all data; it
        // is a fitted model now, so later fits skip the continuation.
        dopts.fit.continuation = false;
        let f = fit::fit_staged(&cand, cst, rec, &all, &FitPlan::All, &dopts.fit, &quiet)?;
        story.push(format!("+ {label}"), after(&f));
        progress(&format!(
            "added {label} and refitted everything ({:.0} s)",
            t0.elapsed().as_secs_f64()
        ));
        added.push(label);
        (spk, st) = (f.speaker, f.strengths);
    }
    Ok(Iteration {
        story,
        diagnoses,
        added,
        speaker: spk,
        strengths: st,
        seconds: t0.elapsed().as_secs_f64(),
    })
}
