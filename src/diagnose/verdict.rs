//! The plain-text judgement of a diagnosis.

use super::{Candidate, DiagnoseOptions};
use crate::compare::{self, CompareOptions};
use crate::engine::{render_offline, ProcessorConfig};
use crate::fit::ChannelError;
use crate::measurement::recording::Recording;
use crate::model::{Speaker, Strengths};
use serde::Serialize;

/// The kind of verdict.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum VerdictKind {
    /// The base error is at the noise floor: nothing is claimed.
    ModelRight,
    /// A catalogue effect explains the residual.
    MissingEffect,
    /// Nothing in the catalogue explains a residual well above noise.
    OutsideCatalogue,
}

/// Where a residual lives.
#[derive(Clone, Debug, Serialize)]
pub struct ResidualLocation {
    /// Channel with the largest excess over its noise floor.
    pub channel: String,
    /// Its error over the whole recording, dB.
    pub(crate) error_db: f64,
    /// The 1/3-octave bands holding most residual energy: (centre Hz, share dB).
    pub bands: Vec<(f64, f64)>,
    /// The level segment with the largest error: (V rms, error dB).
    pub worst_segment: Option<(f64, f64)>,
    /// The spectral component with the largest |predicted − measured| (name, f Hz, diff dB).
    pub(crate) worst_component: Option<(String, f64, f64)>,
}

/// The judgement.
#[derive(Clone, Debug, Serialize)]
pub struct Verdict {
    /// What was found.
    pub kind: VerdictKind,
    /// Key of the missing effect.
    pub effect_key: Option<String>,
    /// The sentence for the user.
    pub text: String,
    /// Where the residual lives (for "outside the catalogue", and for a remainder).
    pub residual: Option<ResidualLocation>,
}

/// Locate the residual of `spk` on `rec`.
pub(crate) fn locate_residual(
    rec: &Recording,
    spk: &Speaker,
    st: Strengths,
    cfg: &ProcessorConfig,
    delays: &[f64],
) -> Option<ResidualLocation> {
    let frames = render_offline(&rec.speaker_at_setup(spk), cfg, st, &rec.voltage_f32()).ok()?;
    let seg = compare::segment(
        &rec.voltage,
        rec.sample_rate_hz,
        &compare::SegmentOptions::default(),
    );
    let mut best: Option<(f64, ResidualLocation)> = None;
    for ((c, m), d) in rec.channels.iter().zip(delays) {
        let p: Vec<f64> = frames.iter().map(|f| c.of(f)).collect();
        let p = compare::fft::delayed(&p, *d);
        let opts = CompareOptions {
            nuisance: compare::NuisanceOptions {
                estimate_delay: false,
                ..Default::default()
            },
            ..Default::default()
        };
        let r = compare::run::compare_recorded_channel(rec, *c, m, &p, &seg, &opts);
        let excess = r.error_db - r.noise_floor_db.unwrap_or(-120.0);
        let mut bands: Vec<(f64, f64)> = r
            .bands
            .iter()
            .map(|b| (b.centre_hz, b.residual_share_db))
            .collect();
        bands.sort_by(|a, b| b.1.total_cmp(&a.1));
        bands.truncate(3);
        let worst_segment = r
            .segments
            .iter()
            .max_by(|a, b| a.error_db.total_cmp(&b.error_db))
            .map(|s| (s.voltage_rms_v, s.error_db));
        let worst_component = r
            .components
            .iter()
            .flat_map(|s| s.components.iter())
            .filter(|c| c.name != "H1" && c.name != "f1" && c.name != "f2")
            .max_by(|a, b| a.diff_db.abs().total_cmp(&b.diff_db.abs()))
            .map(|c| (c.name.clone(), c.freq_hz, c.diff_db));
        let loc = ResidualLocation {
            channel: c.key().to_string(),
            error_db: r.error_db,
            bands,
            worst_segment,
            worst_component,
        };
        if best.as_ref().is_none_or(|(e, _)| excess > *e) {
            best = Some((excess, loc));
        }
    }
    best.map(|b| b.1)
}

fn describe(loc: &ResidualLocation) -> String {
    let bands: Vec<String> = loc
        .bands
        .iter()
        .map(|(f, s)| format!("{} ({s:.1} dB)", fmt_hz(*f)))
        .collect();
    let mut t = format!(
        "the residual lives in {} (error {:.1} dB), mostly in the 1/3-octave bands {}",
        loc.channel,
        loc.error_db,
        bands.join(", ")
    );
    if let Some((v, e)) = loc.worst_segment {
        t.push_str(&format!("; worst level segment {v:.2} V rms ({e:.1} dB)"));
    }
    if let Some((n, f, d)) = &loc.worst_component {
        t.push_str(&format!(
            "; component {n} at {} off by {d:+.1} dB",
            fmt_hz(*f)
        ));
    }
    t
}

fn fmt_hz(f: f64) -> String {
    if f >= 1000.0 {
        format!("{:.2} kHz", f / 1000.0)
    } else {
        format!("{f:.0} Hz")
    }
}

fn channel_with_largest_drop(base: &[ChannelError], cand: &Candidate) -> (String, f64, f64) {
    base.iter()
        .zip(&cand.heldout)
        .map(|(b, c)| (b.channel.key().to_string(), b.error_db, c.error_db))
        .max_by(|a, b| (a.1 - a.2).total_cmp(&(b.1 - b.2)))
        .unwrap_or_default()
}

/// Judge a diagnosis (see the module docs of [`super`]).
#[allow(clippy::too_many_arguments)]
pub(crate) fn judge(
    base: &[ChannelError],
    base_db: f64,
    noise_db: f64,
    candidates: &[Candidate],
    opts: &DiagnoseOptions,
    rec: &Recording,
    base_spk: &Speaker,
    st: Strengths,
    cfg: &ProcessorConfig,
    delays: &[f64],
) -> Verdict {
    let gap = base_db - noise_db;
    let best = candidates.first();
    match best {
        Some(b) if b.significant && b.explained >= opts.min_explained => {
            let (ch, before, after) = channel_with_largest_drop(base, b);
            let mut text = format!(
                "missing effect: {} — held-out {ch} error {before:.1} dB → {after:.1} dB",
                b.label
            );
            if let Some(n) = candidates.get(1) {
                let (ch2, _, after2) = channel_with_largest_drop(base, n);
                text.push_str(&format!("; next best: {} {ch2} {after2:.1} dB", n.label));
            }
            let remaining = b.combined_db - noise_db;
            let residual = if remaining > 6.0 {
                text.push_str(&format!(
                    "; after adding it the error still stands {remaining:.1} dB above the noise floor: diagnose again"
                ));
                b.fitted
                    .as_ref()
                    .and_then(|(s, st)| locate_residual(rec, s, *st, cfg, delays))
            } else {
                None
            };
            Verdict {
                kind: VerdictKind::MissingEffect,
                effect_key: Some(b.effect_key.clone()),
                text,
                residual,
            }
        }
        _ => {
            let loc = locate_residual(rec, base_spk, st, cfg, delays);
            let best_text = best
                .map(|b| {
                    format!(
                        "best candidate {} explains {:.0} % of it",
                        b.label,
                        100.0 * b.explained
                    )
                })
                .unwrap_or_else(|| "no candidate applies".into());
            let mut text = format!(
                "outside the catalogue: held-out error {base_db:.1} dB stands {gap:.1} dB above the noise floor ({noise_db:.1} dB) and no catalogue effect explains it ({best_text})"
            );
            if let Some(l) = &loc {
                text.push_str("; ");
                text.push_str(&describe(l));
            }
            Verdict {
                kind: VerdictKind::OutsideCatalogue,
                effect_key: None,
                text,
                residual: loc,
            }
        }
    }
}
