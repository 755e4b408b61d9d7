//! Points, predictions and errors of a curve diagnosis: which excitations are simulated
//! (set × level × frequency, alternate frequencies held out), the measured value of each
//! component there, the model's prediction (`compare::distortion`), and the error
//! statistics per component, band and level, in dB with a floor.

use super::data::{CurveSet, TestKind};
use crate::compare::distortion::{SteadyPeaks, SteadyPlan, SteadySim};
use crate::engine::EngineError;
use crate::model::{Speaker, Strengths};
use rayon::prelude::*;
use serde::Serialize;

/// One simulated excitation.
#[derive(Clone, Debug, Serialize)]
pub struct Excitation {
    /// Index of its curve set.
    pub(crate) set: usize,
    /// Level label.
    pub(crate) level: String,
    /// Level voltage, V rms.
    pub(crate) v_rms: f64,
    /// Requested (grid) frequency, Hz; the simulation moves it onto a bin.
    pub(crate) f_req_hz: f64,
    /// In the training half (even grid index) or held out (odd).
    pub(crate) train: bool,
}

/// One compared value: a component of an excitation.
#[derive(Clone, Debug, Serialize)]
pub struct Target {
    /// Index of its excitation.
    pub(crate) excitation: usize,
    /// Component index in [`TestKind::components`].
    pub(crate) component: usize,
    /// Component name.
    pub(crate) name: &'static str,
    /// Frequency simulated (fundamental or voice tone), Hz.
    pub(crate) freq_hz: f64,
    /// Measured, dB.
    pub(crate) measured_db: f64,
    /// Left out of fits and scores: its group is outside the lumped model.
    pub(crate) excluded: bool,
}

/// A prediction of one excitation.
#[derive(Clone, Debug, Serialize)]
pub(crate) struct Prediction {
    /// Frequency simulated, Hz.
    pub(crate) freq_hz: f64,
    /// Components in [`TestKind::components`] order, dB.
    pub(crate) components_db: Vec<f64>,
    /// Peaks of the block.
    pub(crate) peaks: SteadyPeaks,
}

/// Frequency bands of the report: below 100 Hz, 100–500 Hz, above 500 Hz.
pub(crate) const BANDS: [&str; 3] = ["<100 Hz", "100-500 Hz", ">500 Hz"];

/// The band index of a frequency.
pub(crate) fn band_of(freq_hz: f64) -> usize {
    if freq_hz < 100.0 {
        0
    } else if freq_hz <= 500.0 {
        1
    } else {
        2
    }
}

/// A level `v` floored softly at `floor_db`: `10·log10(10^(v/10) + 10^(floor/10))`.
pub fn floored_db(v: f64, floor_db: f64) -> f64 {
    10.0 * (10f64.powf(v / 10.0) + 10f64.powf(floor_db / 10.0)).log10()
}

/// Predicts excitation `e` of `sets`.
pub(crate) fn predict_one(
    sim: &SteadySim,
    sets: &[CurveSet],
    e: &Excitation,
) -> Result<Prediction, EngineError> {
    match sets[e.set].kind {
        TestKind::Harmonic => {
            let (f, hd, peaks) = sim.hd(e.f_req_hz, e.v_rms)?;
            Ok(Prediction {
                freq_hz: f,
                components_db: hd[1..].to_vec(),
                peaks,
            })
        }
        TestKind::TwoTone { bass_hz, signal } => {
            let (f, d, peaks) = sim.imd(bass_hz, e.f_req_hz, e.v_rms, &signal)?;
            Ok(Prediction {
                freq_hz: f,
                components_db: d.to_vec(),
                peaks,
            })
        }
    }
}

/// Predicts the excitations `which` (indices into `excs`) in parallel; `None` where the
/// engine refused the model.
pub(crate) fn predict_many(
    spk: &Speaker,
    st: Strengths,
    sets: &[CurveSet],
    excs: &[Excitation],
    which: &[usize],
    plan: &SteadyPlan,
    fs: f64,
) -> Result<Vec<Prediction>, EngineError> {
    let sim = SteadySim::new(spk, st, fs, plan)?;
    which
        .par_iter()
        .map(|&k| predict_one(&sim, sets, &excs[k]))
        .collect()
}

/// The excitations of `sets`: every level with a voltage × the set's grid; alternate
/// grid points are held out.
pub(crate) fn excitations(sets: &[CurveSet]) -> Vec<Excitation> {
    let mut out = Vec::new();
    for (k, s) in sets.iter().enumerate() {
        out.extend(level_grid(k, &s.levels(), &s.grid));
    }
    out
}

/// The excitations of set `set` at `levels` (label, V rms) × `grid` (even grid indices train).
pub(crate) fn level_grid(
    set: usize,
    levels: &[(String, f64)],
    grid: &super::data::FrequencyGrid,
) -> Vec<Excitation> {
    let mut out = Vec::new();
    for (level, v) in levels {
        for (j, f) in grid.frequencies().into_iter().enumerate() {
            out.push(Excitation {
                set,
                level: level.clone(),
                v_rms: *v,
                f_req_hz: f,
                train: j % 2 == 0,
            });
        }
    }
    out
}

/// The targets: every component of every excitation that the CSV measures at the
/// simulated frequency (from a first prediction `preds`, one per excitation).
pub(crate) fn targets(sets: &[CurveSet], excs: &[Excitation], preds: &[Prediction]) -> Vec<Target> {
    let mut out = Vec::new();
    for (k, (e, p)) in excs.iter().zip(preds).enumerate() {
        let set = &sets[e.set];
        for (c, name) in set.kind.components().iter().enumerate() {
            if let Some(m) = set.measured_db(&e.level, name, p.freq_hz) {
                if p.components_db[c].is_finite() {
                    out.push(Target {
                        excitation: k,
                        component: c,
                        name,
                        freq_hz: p.freq_hz,
                        measured_db: m,
                        excluded: false,
                    });
                }
            }
        }
    }
    out
}

/// Error `floored(predicted) − floored(measured)` of a target, dB.
pub(crate) fn error_db(t: &Target, preds: &[Option<&Prediction>], floor_db: f64) -> Option<f64> {
    let p = preds[t.excitation]?;
    let v = p.components_db[t.component];
    v.is_finite()
        .then(|| floored_db(v, floor_db) - floored_db(t.measured_db, floor_db))
}

/// Median of a list (NaN when empty).
pub(crate) fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Root mean square of a list (NaN when empty).
pub(crate) fn rms(v: &[f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    (v.iter().map(|e| e * e).sum::<f64>() / v.len() as f64).sqrt()
}

/// Errors of a set of targets.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct ErrorStats {
    /// Points.
    pub(crate) n: usize,
    /// Median of predicted − measured, dB (negative: under-predicted).
    pub(crate) median_db: f64,
    /// Median of |predicted − measured|, dB.
    pub median_abs_db: f64,
    /// RMS of predicted − measured, dB.
    pub rms_db: f64,
}

/// The statistics of the errors `errs`.
pub(crate) fn stats(errs: &[f64]) -> ErrorStats {
    ErrorStats {
        n: errs.len(),
        median_db: median(errs.to_vec()),
        median_abs_db: median(errs.iter().map(|e| e.abs()).collect()),
        rms_db: rms(errs),
    }
}

/// The key of a report group: set, component, band, level.
#[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
pub(crate) struct GroupKey {
    /// Curve set index.
    pub(crate) set: usize,
    /// Component name.
    pub(crate) component: &'static str,
    /// Band index into [`BANDS`].
    pub(crate) band: usize,
    /// Level label ("" for the band over all levels).
    pub(crate) level: String,
}

/// Per group (component, band, level) errors of `preds` over `targets` selected by `keep`.
pub(crate) fn group_stats(
    targets: &[Target],
    excs: &[Excitation],
    preds: &[Option<&Prediction>],
    floor_db: f64,
    keep: &dyn Fn(&Target) -> bool,
) -> std::collections::BTreeMap<GroupKey, ErrorStats> {
    let mut groups: std::collections::BTreeMap<GroupKey, Vec<f64>> = Default::default();
    for t in targets.iter().filter(|t| keep(t)) {
        let Some(e) = error_db(t, preds, floor_db) else {
            continue;
        };
        let ex = &excs[t.excitation];
        groups
            .entry(GroupKey {
                set: ex.set,
                component: t.name,
                band: band_of(t.freq_hz),
                level: ex.level.clone(),
            })
            .or_default()
            .push(e);
    }
    groups.into_iter().map(|(k, v)| (k, stats(&v))).collect()
}

/// A level-slope finding: a residual that does not grow with drive.
#[derive(Clone, Debug, Serialize)]
pub struct SlopeTest {
    /// Curve set index.
    pub(crate) set: usize,
    /// Component.
    pub component: &'static str,
    /// Band index into [`BANDS`].
    pub band: usize,
    /// Levels used.
    pub(crate) levels: usize,
    /// Median measured − predicted over levels, dB (positive: the model is too low).
    pub(crate) gap_db: f64,
    /// Slope of the unexplained part (measured minus predicted, as power, in dB re the
    /// fundamental) against the drive level 20·log10(V), dB per dB.
    pub excess_slope_db_per_db: f64,
    /// Mean unexplained level, dB re the fundamental / voice tone (the plateau).
    pub excess_level_db: f64,
    /// Slope of the measured component itself, dB per dB.
    pub(crate) measured_slope_db_per_db: f64,
    /// The verdict: outside the lumped model.
    pub outside: bool,
}

/// Least-squares slope of y against x (NaN with fewer than two distinct x).
fn slope(xy: &[(f64, f64)]) -> f64 {
    let n = xy.len() as f64;
    let mx = xy.iter().map(|p| p.0).sum::<f64>() / n;
    let my = xy.iter().map(|p| p.1).sum::<f64>() / n;
    let sxx: f64 = xy.iter().map(|p| (p.0 - mx).powi(2)).sum();
    let sxy: f64 = xy.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    if sxx > 0.0 {
        sxy / sxx
    } else {
        f64::NAN
    }
}

/// Limits of the slope test.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct SlopeLimits {
    /// The model must be too low by at least this (median over levels), dB.
    pub(crate) min_gap_db: f64,
    /// A residual growing slower than this with drive is not a nonlinearity of the
    /// lumped model (whose n-th order components grow n − 1 dB per dB), dB per dB.
    pub(crate) max_slope_db_per_db: f64,
    /// Levels needed.
    pub(crate) min_levels: usize,
}

impl Default for SlopeLimits {
    fn default() -> Self {
        Self {
            min_gap_db: 6.0,
            max_slope_db_per_db: 0.5,
            min_levels: 3,
        }
    }
}

/// The slope test per set, component and band (all targets, train and held out).
pub(crate) fn slope_tests(
    sets: &[CurveSet],
    targets: &[Target],
    excs: &[Excitation],
    preds: &[Option<&Prediction>],
    floor_db: f64,
    limits: &SlopeLimits,
) -> Vec<SlopeTest> {
    let mut out = Vec::new();
    for (k, set) in sets.iter().enumerate() {
        for comp in set.kind.components() {
            for band in 0..BANDS.len() {
                let mut per_level = Vec::new();
                for (level, v) in set.levels() {
                    let (mut m, mut p) = (Vec::new(), Vec::new());
                    for t in targets.iter().filter(|t| {
                        let e = &excs[t.excitation];
                        e.set == k
                            && e.level == level
                            && t.name == *comp
                            && band_of(t.freq_hz) == band
                    }) {
                        if let Some(pr) = preds[t.excitation] {
                            m.push(floored_db(t.measured_db, floor_db));
                            p.push(floored_db(pr.components_db[t.component], floor_db));
                        }
                    }
                    if !m.is_empty() {
                        per_level.push((20.0 * v.log10(), median(m), median(p)));
                    }
                }
                if per_level.len() < limits.min_levels {
                    continue;
                }
                let gap = median(per_level.iter().map(|(_, m, p)| m - p).collect());
                let excess: Vec<(f64, f64)> = per_level
                    .iter()
                    .map(|(l, m, p)| {
                        let d = 10f64.powf(m / 10.0) - 10f64.powf(p / 10.0);
                        (*l, 10.0 * d.max(10f64.powf(floor_db / 10.0)).log10())
                    })
                    .collect();
                let measured: Vec<(f64, f64)> =
                    per_level.iter().map(|(l, m, _)| (*l, *m)).collect();
                let s = slope(&excess);
                let level_db = excess.iter().map(|e| e.1).sum::<f64>() / excess.len() as f64;
                out.push(SlopeTest {
                    set: k,
                    component: comp,
                    band,
                    levels: per_level.len(),
                    gap_db: gap,
                    excess_slope_db_per_db: s,
                    excess_level_db: level_db,
                    measured_slope_db_per_db: slope(&measured),
                    outside: gap >= limits.min_gap_db && s <= limits.max_slope_db_per_db,
                });
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn floor_and_slope_and_bands() {
        assert!((floored_db(-200.0, -90.0) + 90.0).abs() < 1e-9);
        assert!((floored_db(-30.0, -90.0) + 30.0).abs() < 1e-5);
        assert!((slope(&[(0.0, 1.0), (1.0, 3.0), (2.0, 5.0)]) - 2.0).abs() < 1e-12);
        assert_eq!(band_of(99.0), 0);
        assert_eq!(band_of(500.0), 1);
        assert_eq!(band_of(501.0), 2);
        let s = stats(&[-3.0, 1.0, 2.0]);
        assert_eq!((s.median_db, s.median_abs_db), (1.0, 2.0));
    }
}
