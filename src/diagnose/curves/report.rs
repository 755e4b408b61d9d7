//! Text and self-contained HTML (inline SVG from the `report` plotters stack) of a curve
//! diagnosis: the verdict, the test signals and their excursion check, the candidate
//! ranking, what the present effects contribute, the slope test, the residual per
//! component, band and level, and measured vs predicted curves per level.

use super::data::{CurveSet, Stated, TestKind};
use super::score::{ErrorStats, BANDS};
use super::{short, CurveDiagnosis};
use crate::report::html::Page;
use crate::report::plot::{render_svg, PlotSpec, Scale, Series};
use std::fmt::Write;

fn f1(v: f64) -> String {
    if v.is_finite() {
        format!("{v:+.1}")
    } else {
        "–".into()
    }
}

fn a1(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.1}")
    } else {
        "–".into()
    }
}

/// The test signal of a set, in words.
pub(crate) fn signal_text(d: &CurveDiagnosis, k: usize) -> String {
    let s = &d.sets[k];
    match s.kind {
        TestKind::Harmonic => "single sine (harmonic distortion)".into(),
        TestKind::TwoTone { bass_hz, signal } => format!(
            "two-tone: bass {bass_hz} Hz, bass:voice amplitude {}:1, level voltage = {} ({})",
            signal.ratio,
            match signal.level_voltage_is {
                crate::compare::distortion::LevelVoltage::Total => "RMS of the whole signal",
                crate::compare::distortion::LevelVoltage::Each => "the bass tone's RMS",
            },
            match s.signal_stated {
                Stated::Csv => "stated by the CSV",
                Stated::CommandLine => "stated on the command line",
                Stated::Assumed => "assumed: neither the CSV nor the command line states it",
            }
        ),
    }
}

fn band_cells(b: &[ErrorStats]) -> Vec<String> {
    b.iter().map(|s| a1(s.median_abs_db)).collect()
}

/// The candidate ranking rows.
fn ranking_rows(d: &CurveDiagnosis) -> Vec<Vec<String>> {
    let mut rows = vec![{
        let mut r = vec![
            "base model".to_string(),
            "0".into(),
            a1(d.base_heldout.rms_db),
            a1(d.base_heldout.median_abs_db),
        ];
        r.extend(band_cells(&d.base_heldout_by_band));
        r.extend(["".into(), "".into()]);
        r
    }];
    for c in &d.candidates {
        let mut r = vec![
            c.label.clone(),
            c.added_params.to_string(),
            a1(c.heldout.rms_db),
            a1(c.heldout.median_abs_db),
        ];
        r.extend(band_cells(&c.heldout_by_band));
        r.push(f1(c.reduction_db));
        r.push(if c.significant { "yes" } else { "no" }.into());
        rows.push(r);
    }
    rows
}

const RANKING_HEADER: [&str; 9] = [
    "candidate",
    "params",
    "held-out RMS dB",
    "median |err| dB",
    "<100 Hz",
    "100-500 Hz",
    ">500 Hz",
    "reduction dB",
    "significant",
];

fn contribution_rows(d: &CurveDiagnosis) -> Vec<Vec<String>> {
    d.contributions
        .iter()
        .map(|c| {
            let mut r = vec![
                c.label.clone(),
                a1(c.heldout_without.rms_db),
                a1(c.heldout_without.median_abs_db),
            ];
            r.extend(band_cells(&c.by_band_without));
            r.push(
                c.top_level_by_band
                    .get(2)
                    .map(|(w, b)| format!("{} → {}", a1(*w), a1(*b)))
                    .unwrap_or_default(),
            );
            r
        })
        .collect()
}

const CONTRIBUTION_HEADER: [&str; 7] = [
    "switched off",
    "held-out RMS dB",
    "median |err| dB",
    "<100 Hz",
    "100-500 Hz",
    ">500 Hz",
    ">500 Hz top level: off → on",
];

fn slope_rows(d: &CurveDiagnosis, after: bool) -> Vec<Vec<String>> {
    let list = if after {
        &d.slope_after
    } else {
        &d.slope_before
    };
    list.iter()
        .filter(|s| s.gap_db > 3.0 || s.outside)
        .map(|s| {
            vec![
                short(&d.sets[s.set].origin).to_string(),
                s.component.to_string(),
                BANDS[s.band].to_string(),
                s.levels.to_string(),
                f1(s.gap_db),
                format!("{:+.2}", s.excess_slope_db_per_db),
                a1(s.excess_level_db),
                format!("{:+.2}", s.measured_slope_db_per_db),
                if s.outside {
                    "outside the lumped model"
                } else {
                    ""
                }
                .into(),
            ]
        })
        .collect()
}

const SLOPE_HEADER: [&str; 9] = [
    "set",
    "component",
    "band",
    "levels",
    "measured − predicted dB",
    "slope of the excess dB/dB",
    "excess level dB",
    "slope of measured dB/dB",
    "verdict",
];

fn group_rows(d: &CurveDiagnosis) -> Vec<Vec<String>> {
    d.groups
        .iter()
        .map(|g| {
            vec![
                short(&d.sets[g.set].origin).to_string(),
                g.level.clone(),
                g.component.to_string(),
                g.band.to_string(),
                g.before.n.to_string(),
                f1(g.before.median_db),
                f1(g.after.median_db),
                a1(g.before.median_abs_db),
                a1(g.after.median_abs_db),
                if g.excluded { "outside" } else { "" }.into(),
            ]
        })
        .collect()
}

const GROUP_HEADER: [&str; 10] = [
    "set",
    "level",
    "component",
    "band",
    "points",
    "median pred − meas before dB",
    "after dB",
    "median |pred − meas| before dB",
    "after dB",
    "note",
];

fn excursion_rows(d: &CurveDiagnosis) -> Vec<Vec<String>> {
    d.excursion_checks
        .iter()
        .map(|c| {
            let mut r = vec![
                short(&d.sets[c.set].origin).to_string(),
                c.level.clone(),
                format!("{:.2}", c.v_rms),
                format!("{:.1}", c.stated_mm),
                format!("{:.2}", c.model_mm),
                format!("{:.2}", c.ratio),
            ];
            r.extend(c.alternatives.iter().map(|(n, v)| format!("{n}: {v:.2}")));
            r
        })
        .collect()
}

fn text_table(out: &mut String, header: &[&str], rows: &[Vec<String>]) {
    let n = header.len();
    let mut w: Vec<usize> = header.iter().map(|h| h.chars().count()).collect();
    for r in rows {
        for (k, c) in r.iter().enumerate().take(n) {
            w[k] = w[k].max(c.chars().count());
        }
    }
    let line = |cells: Vec<&str>| {
        cells
            .iter()
            .enumerate()
            .map(|(k, c)| format!("{c:<width$}", width = w.get(k).copied().unwrap_or(0)))
            .collect::<Vec<_>>()
            .join("  ")
    };
    let _ = writeln!(out, "{}", line(header.to_vec()));
    for r in rows {
        let _ = writeln!(out, "{}", line(r.iter().map(|s| s.as_str()).collect()));
    }
}

/// The diagnosis as text (the ranking, the contributions, the slope test; `groups`: also
/// the per component, band and level table).
pub fn text(d: &CurveDiagnosis, groups: bool) -> String {
    let mut s = String::new();
    for k in 0..d.sets.len() {
        let _ = writeln!(s, "{}: {}", short(&d.sets[k].origin), signal_text(d, k));
    }
    if !d.excursion_checks.is_empty() {
        let _ = writeln!(
            s,
            "\nbass-tone excursion, stated vs the model (ratio stated/model; other signals):"
        );
        text_table(
            &mut s,
            &[
                "set",
                "level",
                "V rms",
                "stated mm",
                "model mm",
                "ratio",
                "alternatives",
            ],
            &excursion_rows(d),
        );
    }
    let _ = writeln!(s, "\ncandidates (held-out, median |error| per band in dB):");
    text_table(&mut s, &RANKING_HEADER, &ranking_rows(d));
    if !d.contributions.is_empty() {
        let _ = writeln!(s, "\npresent effects switched off (held-out):");
        text_table(&mut s, &CONTRIBUTION_HEADER, &contribution_rows(d));
    }
    let rows = slope_rows(d, false);
    if !rows.is_empty() {
        let _ = writeln!(
            s,
            "\nlevel-slope test of the base model (groups where it is ≥ 3 dB too low):"
        );
        text_table(&mut s, &SLOPE_HEADER, &rows);
    }
    if groups {
        let _ = writeln!(s, "\nper component, band and level (all points):");
        text_table(&mut s, &GROUP_HEADER, &group_rows(d));
    }
    if let Some((k, c, b, before, after)) = d.worst_group {
        let _ = writeln!(
            s,
            "\nworst held-out group: {} {c} {b}: median |error| {before:.1} dB → {after:.1} dB",
            short(&d.sets[k].origin)
        );
    }
    let _ = writeln!(s, "\n{}", d.verdict.text);
    s
}

fn curve_figure(d: &CurveDiagnosis, sets: &[CurveSet], k: usize, level: &str) -> Option<String> {
    let set = &sets[k];
    let comps = set.kind.components();
    let (lo, hi) = (set.grid.f_lo_hz / 1.2, set.grid.f_hi_hz * 1.2);
    let after = d.best_predictions.as_ref().unwrap_or(&d.base_predictions);
    let mut series = Vec::new();
    for (c, name) in comps.iter().enumerate() {
        let measured: Vec<(f64, f64)> = set
            .curves
            .curve(level, name)
            .into_iter()
            .filter(|p| p.0 >= lo && p.0 <= hi)
            .collect();
        series.push(Series {
            label: format!("{name} measured"),
            points: measured,
            dashed: false,
        });
        let pred: Vec<(f64, f64)> = d
            .excitations
            .iter()
            .zip(after)
            .filter(|(e, _)| e.set == k && e.level == level)
            .map(|(_, p)| (p.freq_hz, p.components_db[c].max(-100.0)))
            .collect();
        series.push(Series {
            label: format!("{name} predicted"),
            points: pred,
            dashed: true,
        });
    }
    let spec = PlotSpec {
        title: format!("{} {level}", short(&set.origin)),
        x_label: "frequency (fundamental or voice tone) / Hz".into(),
        y_label: "distortion / dB re fundamental or voice tone".into(),
        x_scale: Scale::Log,
        y_scale: Scale::Linear,
        markers: vec![(100.0, "100 Hz".into()), (500.0, "500 Hz".into())],
    };
    render_svg(&spec, &series).ok()
}

/// The self-contained HTML report.
pub fn html(d: &CurveDiagnosis, sets: &[CurveSet]) -> String {
    let mut p = Page::new("voicecoil diagnose: measured distortion curves");
    p.paragraph(&d.verdict.text);
    p.heading("Test signals");
    for k in 0..d.sets.len() {
        p.paragraph(&format!(
            "{}: {}",
            short(&d.sets[k].origin),
            signal_text(d, k)
        ));
    }
    if !d.excursion_checks.is_empty() {
        p.paragraph("Bass-tone excursion stated by the data against the model's (steady-state amplitude at the bass tone). A ratio that is the same at every level says the level voltages are consistent; its value says how the stated excursion is defined or which bass amplitude the test used. The alternatives scale the model's excursion to other test signals.");
        p.table(
            &[
                "set",
                "level",
                "V rms",
                "stated mm",
                "model mm",
                "stated/model",
                "4:1 total",
                "4:1 each",
                "1:1 total",
            ],
            &excursion_rows(d),
        );
    }
    p.heading("Candidates (held-out frequencies)");
    p.paragraph(&format!(
        "Each candidate is fitted on alternate grid frequencies and scored on the others: RMS and median of |predicted − measured| in dB (floored softly at {:.0} dB), per band the median |error|.",
        -90.0
    ));
    p.table(&RANKING_HEADER, &ranking_rows(d));
    if !d.contributions.is_empty() {
        p.heading("What the present effects contribute");
        p.table(&CONTRIBUTION_HEADER, &contribution_rows(d));
    }
    p.heading("Level-slope test");
    p.paragraph("Per component and band: the part of the measured component the model does not explain (measured minus predicted, as power) against the drive level. The lumped model's n-th order components grow by n − 1 dB per dB of drive; an excess growing by at most 0.5 dB per dB and standing at least 6 dB above the prediction is reported as outside the lumped model and left out of the fits.");
    p.table(&SLOPE_HEADER, &slope_rows(d, false));
    p.heading("Residual per component, band and level (before → after the best candidate)");
    p.table(&GROUP_HEADER, &group_rows(d));
    p.heading("Measured (solid) and predicted (dashed) curves");
    for (k, set) in sets.iter().enumerate() {
        for (level, _) in set.levels() {
            if let Some(svg) = curve_figure(d, sets, k, &level) {
                p.figure(&svg);
            }
        }
    }
    p.finish()
}

/// Markdown: median |predicted − measured| (dB) per set, level and component (rows) and
/// band (columns), "before → after" the best candidate, signed median in brackets
/// (negative: under-predicted); `*` marks a group outside the lumped model.
pub fn markdown_band_table(d: &CurveDiagnosis) -> String {
    let mut s = String::from("| test | level | component |");
    for b in BANDS {
        let _ = write!(s, " {b} |");
    }
    s.push_str("\n|---|---|---|---|---|---|\n");
    let mut keys: Vec<(usize, String, &'static str)> = Vec::new();
    for (k, set) in d.sets.iter().enumerate() {
        for (level, _) in &set.levels {
            for g in d.groups.iter().filter(|g| g.set == k && &g.level == level) {
                let key = (k, level.clone(), g.component);
                if !keys.contains(&key) {
                    keys.push(key);
                }
            }
        }
    }
    for (k, level, comp) in keys {
        let _ = write!(s, "| {} | {level} | {comp} |", short(&d.sets[k].origin));
        for b in BANDS {
            match d
                .groups
                .iter()
                .find(|g| g.set == k && g.level == level && g.component == comp && g.band == b)
            {
                Some(g) => {
                    let _ = write!(
                        s,
                        " {} → {} ({} → {}){} |",
                        a1(g.before.median_abs_db),
                        a1(g.after.median_abs_db),
                        f1(g.before.median_db),
                        f1(g.after.median_db),
                        if g.excluded { " *" } else { "" }
                    );
                }
                None => s.push_str(" |"),
            }
        }
        s.push('\n');
    }
    s
}
