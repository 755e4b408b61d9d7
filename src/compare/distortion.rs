//! Predicted vs measured distortion curves: for every level of a CSV (with
//! its voltage) and a subset of its frequencies, simulate a steady sine
//! (harmonic distortion) or a two-tone (modulation distortion) and compare
//! the components, in dB re the fundamental / voice tone (IEC 60268-5
//! definitions of model.md, rectangular window on whole periods).
//!
//! Kept small on purpose: one DFT bin per component; the analysis module
//! owns sweeps. Computed on the far-field pressure.

use super::distortion_csv::{interpolate_log_f, DistortionCurves};
use super::report::{html_table, svg_plot, Axes, Series};
use crate::engine::{
    render_checked, EngineError, Output, Oversampling, Processor, ProcessorConfig,
};
use crate::model::{Speaker, Strengths};
use crate::stimulus::Rotation;
use serde::Serialize;
use std::collections::BTreeMap;
use std::f64::consts::PI;
use std::fmt::Write;

/// One compared point.
#[derive(Clone, Debug, Serialize)]
pub struct Point {
    /// Level label.
    pub level: String,
    /// Component ("HD2", "THD", "Ld2", …).
    pub component: String,
    /// Excitation frequency, Hz.
    pub freq_hz: f64,
    /// Measured, dB.
    pub measured_db: f64,
    /// Predicted, dB.
    pub predicted_db: f64,
}

/// The comparison of one CSV.
#[derive(Clone, Debug, Serialize)]
pub struct DistortionComparison {
    /// Source (file).
    pub origin: String,
    /// Bass tone of a modulation test, Hz (None: harmonic distortion).
    pub(crate) bass_hz: Option<f64>,
    /// Points.
    pub points: Vec<Point>,
    /// Median of (predicted − measured) per level and component, dB, and the count.
    pub median_error_db: Vec<(String, String, f64, usize)>,
}

/// Amplitude of the component at `f` (Hz) of `x` (rectangular window, one DFT bin), the
/// phasor `e^{−iωn}` by [`Rotation`].
fn rect_amp(x: &[f64], fs: f64, f: f64) -> f64 {
    let (mut re, mut im) = (0.0, 0.0);
    for (v, (sin, cos)) in x.iter().zip(Rotation::new(2.0 * PI * f / fs)) {
        re += v * cos;
        im -= v * sin;
    }
    2.0 * (re * re + im * im).sqrt() / x.len() as f64
}

fn db(x: f64) -> f64 {
    20.0 * x.max(1e-300).log10()
}

/// How a steady-state prediction is simulated: settling time, analysis block, fade-in, the
/// engine's oversampling. The default is what `compare --distortion` uses; the curve
/// diagnosis uses [`SteadyPlan::short`] (a few hundred ms per point) in its fits.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SteadyPlan {
    /// Settling time before the analysed block, s.
    pub settle_s: f64,
    /// Analysis block of a sine below 100 Hz, s (its inverse is the frequency grid).
    pub block_low_s: f64,
    /// Analysis block of a sine at or above 100 Hz, s.
    pub block_high_s: f64,
    /// Analysis block of a two-tone, s (must hold whole periods of the bass tone).
    pub block_two_tone_s: f64,
    /// Raised-cosine fade-in of the stimulus, s.
    pub ramp_s: f64,
    /// Engine oversampling.
    pub oversampling: Oversampling,
}

impl Default for SteadyPlan {
    fn default() -> Self {
        Self {
            settle_s: 0.4,
            block_low_s: 0.5,
            block_high_s: 0.25,
            block_two_tone_s: 0.5,
            ramp_s: 0.05,
            oversampling: Oversampling::Auto,
        }
    }
}

impl SteadyPlan {
    /// Short steady-state runs for fitting: 0.2 s settling (the mechanical resonance of
    /// woofers decays in tens of ms), 0.2 s blocks below 100 Hz, 0.1 s above and for
    /// two-tones (10 Hz grid: bass tones at multiples of 10 Hz stay on bins), the engine at
    /// the host rate (1×, raised only if the model needs it for stability; the aliasing of
    /// woofers at 1× is below −120 dB, README "Speed").
    pub(crate) fn short() -> Self {
        Self {
            settle_s: 0.2,
            block_low_s: 0.2,
            block_high_s: 0.1,
            block_two_tone_s: 0.1,
            ramp_s: 0.04,
            oversampling: Oversampling::Factor(1),
        }
    }
}

/// Peak values of one steady-state block.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub(crate) struct SteadyPeaks {
    /// Largest displacement (signed extremes), m.
    pub(crate) x_min_m: f64,
    /// Largest positive displacement, m.
    pub(crate) x_max_m: f64,
    /// Largest |current|, A.
    pub(crate) i_peak_a: f64,
    /// Amplitude of the displacement at the (bass or single) tone, m.
    pub(crate) x_tone_m: f64,
}

struct Steady {
    p: Vec<f64>,
    peaks: SteadyPeaks,
}

/// One speaker model ready for many steady-state runs: the processor is built (the model
/// cooked, its stability bound found) once and copied at rest for each run
/// ([`Processor::fresh_copy`]).
pub(crate) struct SteadySim {
    proto: Processor,
    plan: SteadyPlan,
}

impl SteadySim {
    /// `spk` with strengths `st` at host rate `fs` (Hz), simulated as `plan` says.
    pub(crate) fn new(
        spk: &Speaker,
        st: Strengths,
        fs: f64,
        plan: &SteadyPlan,
    ) -> Result<SteadySim, EngineError> {
        let cfg = ProcessorConfig {
            oversampling: plan.oversampling,
            ..ProcessorConfig::new(fs)
        };
        let mut proto = Processor::new(spk, &cfg)?;
        proto.set_outputs(&[Output::Pressure, Output::Displacement, Output::Current]);
        proto.set_strengths(st);
        proto.snap_controls();
        Ok(SteadySim { proto, plan: *plan })
    }

    fn fs(&self) -> f64 {
        self.proto.sample_rate_hz()
    }

    /// Runs `volts` from rest; the last `block` samples' pressure and peaks.
    fn block(&self, volts: &[f64], block: usize, tone_hz: f64) -> Result<Steady, EngineError> {
        let v32: Vec<f32> = volts.iter().map(|v| *v as f32).collect();
        let mut p = self.proto.fresh_copy();
        let frames = render_checked(&mut p, &v32)?;
        let tail = &frames[frames.len() - block..];
        let x: Vec<f64> = tail.iter().map(|f| f.displacement).collect();
        let peaks = SteadyPeaks {
            x_min_m: x.iter().cloned().fold(0.0, f64::min),
            x_max_m: x.iter().cloned().fold(0.0, f64::max),
            i_peak_a: tail.iter().fold(0.0f64, |m, f| m.max(f.current.abs())),
            x_tone_m: rect_amp(&x, self.fs(), tone_hz),
        };
        Ok(Steady {
            p: tail.iter().map(|f| f.pressure).collect(),
            peaks,
        })
    }
}

/// Raised-cosine fade-in: the gain (0…1) of sample `i` of a stimulus that ramps up over its
/// first `ramp` samples, 1 afterwards.
fn fade_in_gain(i: usize, ramp: usize) -> f64 {
    if i < ramp {
        0.5 - 0.5 * (PI * i as f64 / ramp as f64).cos()
    } else {
        1.0
    }
}

/// THD, HD2…HD5 in dB re the fundamental (THD re the whole RMS, IEC), for a
/// sine of `v_rms` at (about) `f_hz`; the frequency is moved onto a bin of
/// the analysis block. Returns (frequency used, [THD, HD2, HD3, HD4, HD5]).
pub(crate) fn predict_hd(
    spk: &Speaker,
    st: Strengths,
    f_hz: f64,
    v_rms: f64,
    fs: f64,
) -> Result<(f64, [f64; 5]), EngineError> {
    predict_hd_with(spk, st, f_hz, v_rms, fs, &SteadyPlan::default()).map(|(f, h, _)| (f, h))
}

/// [`predict_hd`] with a simulation plan; also returns the block's peaks.
pub(crate) fn predict_hd_with(
    spk: &Speaker,
    st: Strengths,
    f_hz: f64,
    v_rms: f64,
    fs: f64,
    plan: &SteadyPlan,
) -> Result<(f64, [f64; 5], SteadyPeaks), EngineError> {
    SteadySim::new(spk, st, fs, plan)?.hd(f_hz, v_rms)
}

impl SteadySim {
    /// [`predict_hd_with`] of this model.
    pub(crate) fn hd(
        &self,
        f_hz: f64,
        v_rms: f64,
    ) -> Result<(f64, [f64; 5], SteadyPeaks), EngineError> {
        let (fs, plan) = (self.fs(), &self.plan);
        let t_block = if f_hz < 100.0 {
            plan.block_low_s
        } else {
            plan.block_high_s
        };
        let block = (t_block * fs) as usize;
        let f = (f_hz * t_block).round().max(1.0) / t_block;
        let settle = (plan.settle_s * fs) as usize;
        let n = settle + block;
        let amp = v_rms * 2f64.sqrt();
        let ramp = (plan.ramp_s * fs) as usize;
        let volts: Vec<f64> = Rotation::new(2.0 * PI * f / fs)
            .take(n)
            .enumerate()
            .map(|(i, (sin, _))| fade_in_gain(i, ramp) * amp * sin)
            .collect();
        let s = self.block(&volts, block, f)?;
        let p = &s.p;
        let h: Vec<f64> = (1..=5)
            .map(|k| {
                if k as f64 * f < fs / 2.0 {
                    rect_amp(p, fs, k as f64 * f)
                } else {
                    0.0
                }
            })
            .collect();
        let total_rms =
            (p.iter().map(|v| v * v).sum::<f64>() / p.len() as f64).sqrt() * 2f64.sqrt();
        let thd = (h[1..].iter().map(|a| a * a).sum::<f64>()).sqrt() / total_rms;
        Ok((
            f,
            [
                db(thd),
                db(h[1] / h[0]),
                db(h[2] / h[0]),
                db(h[3] / h[0]),
                db(h[4] / h[0]),
            ],
            s.peaks,
        ))
    }
}

/// What a two-tone level's voltage means (the test signal, stated rather than assumed).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum LevelVoltage {
    /// The level's V rms is the RMS of the whole two-tone signal.
    Total,
    /// The level's V rms is the bass tone's own RMS; the voice tone is that / the ratio.
    Each,
}

/// A two-tone test signal: bass:voice amplitude ratio and the meaning of the level voltage.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct TwoToneSignal {
    /// Bass-tone amplitude / voice-tone amplitude (4 = the DIS default 4:1; 1 = equal).
    pub(crate) ratio: f64,
    /// What the level's voltage is.
    pub(crate) level_voltage_is: LevelVoltage,
}

impl Default for TwoToneSignal {
    fn default() -> Self {
        Self {
            ratio: 4.0,
            level_voltage_is: LevelVoltage::Total,
        }
    }
}

impl TwoToneSignal {
    /// Peak amplitudes (bass, voice), V, for a level of `v_rms`.
    pub(crate) fn peaks_v(&self, v_rms: f64) -> (f64, f64) {
        let r = self.ratio;
        match self.level_voltage_is {
            // rms of a1 sin + a2 sin with a1 = r a2: sqrt((r² + 1)/2)·a2.
            LevelVoltage::Total => {
                let a2 = v_rms / ((r * r + 1.0) / 2.0).sqrt();
                (r * a2, a2)
            }
            LevelVoltage::Each => {
                let a1 = v_rms * 2f64.sqrt();
                (a1, a1 / r)
            }
        }
    }
}

/// Second- and third-order modulation distortion (dB re the voice tone) for
/// a bass tone `f1` and voice tone `f2` with amplitude ratio 4:1 and total
/// RMS `v_rms` (the DIS default ratio; the page does not state its ratio).
pub(crate) fn predict_imd(
    spk: &Speaker,
    st: Strengths,
    f1: f64,
    f2: f64,
    v_rms: f64,
    fs: f64,
) -> Result<(f64, [f64; 2]), EngineError> {
    let plan = SteadyPlan::default();
    predict_imd_with(spk, st, f1, f2, v_rms, &TwoToneSignal::default(), fs, &plan)
        .map(|(f, d, _)| (f, d))
}

/// [`predict_imd`] with a stated test signal and a simulation plan; also returns the
/// block's peaks (`x_tone_m`: the displacement amplitude at the bass tone).
#[allow(clippy::too_many_arguments)]
pub(crate) fn predict_imd_with(
    spk: &Speaker,
    st: Strengths,
    f1: f64,
    f2: f64,
    v_rms: f64,
    signal: &TwoToneSignal,
    fs: f64,
    plan: &SteadyPlan,
) -> Result<(f64, [f64; 2], SteadyPeaks), EngineError> {
    SteadySim::new(spk, st, fs, plan)?.imd(f1, f2, v_rms, signal)
}

impl SteadySim {
    /// [`predict_imd_with`] of this model.
    pub(crate) fn imd(
        &self,
        f1: f64,
        f2: f64,
        v_rms: f64,
        signal: &TwoToneSignal,
    ) -> Result<(f64, [f64; 2], SteadyPeaks), EngineError> {
        let (fs, plan) = (self.fs(), &self.plan);
        let t_block = plan.block_two_tone_s;
        let block = (t_block * fs) as usize;
        let f1 = (f1 * t_block).round().max(1.0) / t_block;
        let f2 = (f2 * t_block).round() / t_block;
        let settle = (plan.settle_s * fs) as usize;
        let n = settle + block;
        let (a1, a2) = signal.peaks_v(v_rms);
        let ramp = (plan.ramp_s * fs) as usize;
        let volts: Vec<f64> = Rotation::new(2.0 * PI * f1 / fs)
            .zip(Rotation::new(2.0 * PI * f2 / fs))
            .take(n)
            .enumerate()
            .map(|(i, ((s1, _), (s2, _)))| fade_in_gain(i, ramp) * (a1 * s1 + a2 * s2))
            .collect();
        let s = self.block(&volts, block, f1)?;
        let a = |f: f64| rect_amp(&s.p, fs, f);
        let pf2 = a(f2);
        let d2 = (a(f2 - f1) + a(f2 + f1)) / pf2;
        let d3 = (a(f2 - 2.0 * f1) + a(f2 + 2.0 * f1)) / pf2;
        Ok((f2, [db(d2), db(d3)], s.peaks))
    }
}

fn median(mut v: Vec<f64>) -> f64 {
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

/// Compare `curves` with the model's prediction at `freqs_per_octave` points per
/// octave between `f_lo` and `f_hi`. Level voltages from `volts` (label → V rms),
/// else from the CSV. HD components: THD, HD2…HD5; IMD (when `bass_hz`): Ld2, Ld3.
#[allow(clippy::too_many_arguments)]
pub fn compare_curves_at(
    spk: &Speaker,
    st: Strengths,
    curves: &DistortionCurves,
    volts: &BTreeMap<String, f64>,
    bass_hz: Option<f64>,
    f_lo: f64,
    f_hi: f64,
    per_octave: f64,
    fs: f64,
    origin: &str,
) -> Result<DistortionComparison, EngineError> {
    let mut points = Vec::new();
    for level in curves.levels() {
        let Some(v) = volts
            .get(&level)
            .or_else(|| curves.level_voltage_v_rms.get(&level))
            .copied()
        else {
            continue;
        };
        let n_oct = (f_hi / f_lo).log2();
        let count = (n_oct * per_octave).floor() as usize + 1;
        for k in 0..count {
            let f_req = f_lo * 2f64.powf(k as f64 / per_octave);
            let (f, names, values): (f64, Vec<&str>, Vec<f64>) = match bass_hz {
                None => {
                    let (f, hd) = predict_hd(spk, st, f_req, v, fs)?;
                    (f, vec!["THD", "HD2", "HD3", "HD4", "HD5"], hd.to_vec())
                }
                Some(fb) => {
                    let (f, d) = predict_imd(spk, st, fb, f_req, v, fs)?;
                    (f, vec!["Ld2", "Ld3"], d.to_vec())
                }
            };
            for (name, pred) in names.iter().zip(values) {
                // Prefer the digitised curve; use the reconstructed one where it is hidden.
                let mut meas = interpolate_log_f(&curves.curve(&level, name), f, 1.0 / 12.0);
                if meas.is_none() {
                    let alt = match *name {
                        "THD" => "THD_rss_HD2toHD5",
                        "Ld2" => "Ld2_reconstructed",
                        "Ld3" => "Ld3_reconstructed",
                        _ => "",
                    };
                    meas = interpolate_log_f(&curves.curve(&level, alt), f, 1.0 / 12.0);
                }
                if let Some(m) = meas {
                    if pred.is_finite() {
                        points.push(Point {
                            level: level.clone(),
                            component: name.to_string(),
                            freq_hz: f,
                            measured_db: m,
                            predicted_db: pred,
                        });
                    }
                }
            }
        }
    }
    let mut groups: BTreeMap<(String, String), Vec<f64>> = BTreeMap::new();
    for p in &points {
        groups
            .entry((p.level.clone(), p.component.clone()))
            .or_default()
            .push(p.predicted_db - p.measured_db);
    }
    let median_error_db = groups
        .into_iter()
        .map(|((l, c), v)| {
            let n = v.len();
            (l, c, median(v), n)
        })
        .collect();
    Ok(DistortionComparison {
        origin: origin.to_string(),
        bass_hz,
        points,
        median_error_db,
    })
}

/// As [`compare_curves`], `origin` naming the file (a `bass<f>Hz` in it makes it an IMD test).
pub fn compare_curves_named(
    spk: &Speaker,
    st: Strengths,
    curves: &DistortionCurves,
    volts: &BTreeMap<String, f64>,
    fs: f64,
    origin: &str,
) -> Result<DistortionComparison, EngineError> {
    let bass = bass_hz_from_name(origin);
    let (lo, hi) = if bass.is_some() {
        (200.0, 4000.0)
    } else {
        (20.0, 2000.0)
    };
    compare_curves_at(spk, st, curves, volts, bass, lo, hi, 3.0, fs, origin)
}

/// The bass tone of a two-tone test named in a file name (`imd_bass30Hz_…` → 30 Hz).
pub(crate) fn bass_hz_from_name(name: &str) -> Option<f64> {
    name.split("bass")
        .nth(1)
        .and_then(|r| r.split("Hz").next())
        .and_then(|n| n.parse::<f64>().ok())
}

/// Text summary: median error per level and component.
pub fn summary_text(r: &DistortionComparison) -> String {
    let mut s = format!("distortion {}: median predicted − measured\n", r.origin);
    for (l, c, m, n) in &r.median_error_db {
        let _ = writeln!(s, "  {l:>8} {c:5} {m:+6.1} dB  ({n} points)");
    }
    s
}

/// HTML: a plot per level and a median table.
pub fn html_body(r: &DistortionComparison) -> String {
    let mut b = format!("<h2>distortion: {}</h2>", r.origin);
    let colors = ["#d33", "#36c", "#393", "#c90", "#939"];
    let mut levels: Vec<String> = r.points.iter().map(|p| p.level.clone()).collect();
    levels.dedup();
    for l in levels {
        let mut comps: Vec<String> = r
            .points
            .iter()
            .filter(|p| p.level == l)
            .map(|p| p.component.clone())
            .collect();
        comps.sort();
        comps.dedup();
        let mut series = Vec::new();
        for (k, c) in comps.iter().enumerate() {
            let pts: Vec<&Point> = r
                .points
                .iter()
                .filter(|p| p.level == l && &p.component == c)
                .collect();
            series.push(Series {
                label: "",
                color: colors[k % 5],
                points: pts.iter().map(|p| (p.freq_hz, p.measured_db)).collect(),
            });
            series.push(Series {
                label: "",
                color: colors[k % 5],
                points: pts.iter().map(|p| (p.freq_hz, p.predicted_db)).collect(),
            });
        }
        let title = format!("{l}: measured and predicted {}", comps.join(", "));
        b.push_str(&svg_plot(
            &Axes {
                title: &title,
                x_label: "Hz",
                y_label: "dB",
                log_x: true,
            },
            &series,
        ));
    }
    let rows: Vec<Vec<String>> = r
        .median_error_db
        .iter()
        .map(|(l, c, m, n)| vec![l.clone(), c.clone(), format!("{m:+.1}"), n.to_string()])
        .collect();
    b.push_str(&html_table(
        &["level", "component", "median pred − meas dB", "points"],
        &rows,
    ));
    b
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_rotating_phasor_equals_the_direct_dft_bin() {
        // A tone of 0.7 at bin 37 plus one of 0.01 at bin 111 of a 9,600-sample block (nine
        // re-anchorings), read at both and at an empty bin: the direct sum as the oracle.
        let (fs, n) = (48_000.0, 9_600);
        let x: Vec<f64> = (0..n)
            .map(|i| {
                let t = i as f64 / fs;
                0.7 * (2.0 * PI * 185.0 * t + 0.3).sin() + 0.01 * (2.0 * PI * 555.0 * t).cos()
            })
            .collect();
        let direct = |f: f64| {
            let w = 2.0 * PI * f / fs;
            let (re, im) = x.iter().enumerate().fold((0.0, 0.0), |(re, im), (i, v)| {
                (re + v * (w * i as f64).cos(), im - v * (w * i as f64).sin())
            });
            2.0 * (re * re + im * im).sqrt() / n as f64
        };
        for f in [185.0, 555.0, 370.0] {
            let (a, b) = (rect_amp(&x, fs, f), direct(f));
            assert!((a - b).abs() < 1e-12, "{f} Hz: {a} vs {b}");
        }
        assert!((rect_amp(&x, fs, 185.0) - 0.7).abs() < 1e-9);
        assert!((rect_amp(&x, fs, 555.0) - 0.01).abs() < 1e-9);
    }
}
