//! Spectral components where the stimulus allows: when a level segment's
//! voltage is a sine or a two-tone, the DC, fundamental(s), harmonics and IMD
//! products of each signal, measured vs predicted.
//!
//! Kept deliberately small (one Hann-windowed DFT at each named frequency);
//! the full analysis module (`src/analysis`) is the place for sweeps.

use super::fft;
use serde::Serialize;
use std::f64::consts::PI;

/// The kind of stimulus found in a segment.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub(crate) enum ToneKind {
    /// One sine at `f_hz`.
    Sine {
        /// Frequency, Hz.
        f_hz: f64,
    },
    /// Two sines, `f_low_hz < f_high_hz`.
    TwoTone {
        /// The low (bass) tone, Hz.
        f_low_hz: f64,
        /// The high (voice) tone, Hz.
        f_high_hz: f64,
    },
}

/// One component: measured vs predicted amplitude.
#[derive(Clone, Debug, Serialize)]
pub(crate) struct Component {
    /// Name: "DC", "H1", "H2", … or "f2-f1", "f2+2f1", ….
    pub(crate) name: String,
    /// Frequency, Hz.
    pub(crate) freq_hz: f64,
    /// Amplitude (peak; DC: mean) of the measured signal, signal unit.
    pub(crate) measured: f64,
    /// Same for the prediction.
    pub(crate) predicted: f64,
    /// `20·log10(predicted/measured)`, dB.
    pub(crate) diff_db: f64,
}

/// Detect a sine or two-tone in `voltage` (≥ 97 % of the AC energy in one or
/// two narrow peaks). `None` for broadband stimuli.
pub(crate) fn detect_tones(voltage: &[f64], sample_rate_hz: f64) -> Option<ToneKind> {
    let n = voltage.len();
    if n < 64 {
        return None;
    }
    let w = hann(n);
    let xw: Vec<f64> = voltage.iter().zip(&w).map(|(a, b)| a * b).collect();
    let spec = fft::spectrum(&xw, n);
    let pow: Vec<f64> = spec.iter().map(|c| c.norm_sqr()).collect();
    let total: f64 = pow[1..].iter().sum();
    if total <= 0.0 {
        return None;
    }
    let peak_energy = |k: usize| {
        pow[k.saturating_sub(3).max(1)..(k + 4).min(pow.len())]
            .iter()
            .sum::<f64>()
    };
    let argmax = |excl: &[usize]| {
        (1..pow.len())
            .filter(|k| excl.iter().all(|e| k.abs_diff(*e) > 4))
            .max_by(|a, b| pow[*a].total_cmp(&pow[*b]))
    };
    let k1 = argmax(&[])?;
    let e1 = peak_energy(k1);
    let refine = |k: usize| {
        // Parabolic interpolation of the log magnitude.
        if k == 0 || k + 1 >= pow.len() {
            return k as f64;
        }
        let (a, b, c) = (
            pow[k - 1].max(1e-300).ln(),
            pow[k].max(1e-300).ln(),
            pow[k + 1].max(1e-300).ln(),
        );
        let d = a - 2.0 * b + c;
        k as f64 + if d < 0.0 { 0.5 * (a - c) / d } else { 0.0 }
    };
    let hz = |k: f64| k * sample_rate_hz / n as f64;
    if e1 >= 0.97 * total {
        return Some(ToneKind::Sine {
            f_hz: hz(refine(k1)),
        });
    }
    let k2 = argmax(&[k1])?;
    if e1 + peak_energy(k2) >= 0.97 * total {
        let (fa, fb) = (hz(refine(k1)), hz(refine(k2)));
        return Some(ToneKind::TwoTone {
            f_low_hz: fa.min(fb),
            f_high_hz: fa.max(fb),
        });
    }
    None
}

fn hann(n: usize) -> Vec<f64> {
    (0..n)
        .map(|i| 0.5 - 0.5 * (2.0 * PI * i as f64 / n as f64).cos())
        .collect()
}

/// Peak amplitude of the component of `x` at `freq_hz` (Hann-windowed DFT;
/// the mean for `freq_hz == 0`).
pub(crate) fn amplitude_at(x: &[f64], sample_rate_hz: f64, freq_hz: f64) -> f64 {
    if x.is_empty() {
        return 0.0;
    }
    if freq_hz == 0.0 {
        return x.iter().sum::<f64>() / x.len() as f64;
    }
    let w = hann(x.len());
    let (mut re, mut im, mut sw) = (0.0, 0.0, 0.0);
    let dphi = 2.0 * PI * freq_hz / sample_rate_hz;
    for (i, (v, wi)) in x.iter().zip(&w).enumerate() {
        let ph = dphi * i as f64;
        re += v * wi * ph.cos();
        im -= v * wi * ph.sin();
        sw += wi;
    }
    2.0 * (re * re + im * im).sqrt() / sw
}

/// The named frequencies of a stimulus below Nyquist: DC, H1…H5 for a sine;
/// DC, f1, f2, f2±f1, f2±2f1 for a two-tone (f1 low, f2 high).
pub(crate) fn component_frequencies(kind: ToneKind, sample_rate_hz: f64) -> Vec<(String, f64)> {
    let nyq = sample_rate_hz / 2.0;
    let mut out = vec![("DC".to_string(), 0.0)];
    match kind {
        ToneKind::Sine { f_hz } => {
            for h in 1..=5 {
                out.push((format!("H{h}"), h as f64 * f_hz));
            }
        }
        ToneKind::TwoTone {
            f_low_hz: f1,
            f_high_hz: f2,
        } => {
            out.push(("f1".into(), f1));
            out.push(("f2".into(), f2));
            out.push(("f2-f1".into(), f2 - f1));
            out.push(("f2+f1".into(), f2 + f1));
            out.push(("f2-2f1".into(), f2 - 2.0 * f1));
            out.push(("f2+2f1".into(), f2 + 2.0 * f1));
        }
    }
    out.retain(|(_, f)| *f >= 0.0 && *f < nyq * 0.98);
    out
}

/// Components of `measured` and `predicted` (same segment, steady-state part).
pub(crate) fn components(
    measured: &[f64],
    predicted: &[f64],
    sample_rate_hz: f64,
    kind: ToneKind,
) -> Vec<Component> {
    component_frequencies(kind, sample_rate_hz)
        .into_iter()
        .map(|(name, f)| {
            let m = amplitude_at(measured, sample_rate_hz, f);
            let p = amplitude_at(predicted, sample_rate_hz, f);
            Component {
                name,
                freq_hz: f,
                measured: m,
                predicted: p,
                diff_db: super::metrics::ratio_db(p.abs(), m.abs()),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn detects_two_tone_and_measures_amplitudes() {
        let fs = 8000.0;
        let x: Vec<f64> = (0..8000)
            .map(|i| {
                let t = i as f64 / fs;
                2.0 * (2.0 * PI * 40.0 * t).sin()
                    + 0.5 * (2.0 * PI * 700.0 * t).sin()
                    + 0.01 * (2.0 * PI * 740.0 * t).sin()
            })
            .collect();
        let kind = detect_tones(&x, fs).unwrap();
        match kind {
            ToneKind::TwoTone {
                f_low_hz,
                f_high_hz,
            } => {
                assert!((f_low_hz - 40.0).abs() < 0.1 && (f_high_hz - 700.0).abs() < 0.1);
            }
            _ => panic!("{kind:?}"),
        }
        assert!((amplitude_at(&x, fs, 740.0) - 0.01).abs() < 1e-4);
        assert!((amplitude_at(&x, fs, 40.0) - 2.0).abs() < 1e-3);
    }
}
