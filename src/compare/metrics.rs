//! Error measures between a measured and a predicted signal: normalised RMS
//! error in dB overall, by fractional-octave band, over time windows and by
//! level segment. All errors are `20·log10(rms(residual)/rms(measured))`
//! over the stated part, so −40 dB means the residual is 1 % of the signal.

use super::fft;
use super::segments::{Segment, Span};
use serde::Serialize;

/// Floor for logarithms of zero error, dB.
pub(crate) const FLOOR_DB: f64 = -300.0;

/// `20·log10(a/b)`, clamped at [`FLOOR_DB`]; +∞-safe.
pub(crate) fn ratio_db(a: f64, b: f64) -> f64 {
    if b <= 0.0 || !b.is_finite() {
        return if a > 0.0 { f64::INFINITY } else { FLOOR_DB };
    }
    let r = a / b;
    if r <= 0.0 {
        FLOOR_DB
    } else {
        (20.0 * r.log10()).max(FLOOR_DB)
    }
}

/// RMS of a slice (0 for empty).
pub(crate) fn rms(x: &[f64]) -> f64 {
    if x.is_empty() {
        return 0.0;
    }
    (x.iter().map(|v| v * v).sum::<f64>() / x.len() as f64).sqrt()
}

/// Normalised RMS error, dB: `20·log10(rms(m − p) / rms(m))`.
pub(crate) fn nrmse_db(measured: &[f64], predicted: &[f64]) -> f64 {
    let n = measured.len().min(predicted.len());
    let res: f64 = measured[..n]
        .iter()
        .zip(&predicted[..n])
        .map(|(m, p)| (m - p).powi(2))
        .sum();
    let sig: f64 = measured[..n].iter().map(|m| m * m).sum();
    ratio_db(res.sqrt(), sig.sqrt())
}

/// The error in one frequency band.
#[derive(Clone, Copy, Debug, Serialize)]
pub(crate) struct BandError {
    /// Centre frequency (geometric), Hz.
    pub(crate) centre_hz: f64,
    /// Lower edge, Hz.
    pub(crate) lo_hz: f64,
    /// Upper edge, Hz.
    pub(crate) hi_hz: f64,
    /// Residual re measured, in this band, dB.
    pub(crate) error_db: f64,
    /// Measured energy in this band re the whole measured signal, dB
    /// (where the signal lives).
    pub(crate) measured_share_db: f64,
    /// Residual energy in this band re the whole measured signal, dB
    /// (where the error lives).
    pub(crate) residual_share_db: f64,
}

/// Error by fractional-octave band (`bands_per_octave`, e.g. 3) from `f_lo_hz`
/// up to Nyquist, centred on 1 kHz·2^(k/bands_per_octave). Bands with no FFT
/// bin are skipped.
pub(crate) fn band_errors(
    measured: &[f64],
    residual: &[f64],
    sample_rate_hz: f64,
    bands_per_octave: u32,
    f_lo_hz: f64,
) -> Vec<BandError> {
    let n = measured.len().min(residual.len());
    if n < 8 {
        return Vec::new();
    }
    let n_fft = fft::padded_len(n, 0);
    let m = fft::spectrum(&measured[..n], n_fft);
    let r = fft::spectrum(&residual[..n], n_fft);
    let df = sample_rate_hz / n_fft as f64;
    let total_m: f64 = m
        .iter()
        .map(|c| c.norm_sqr())
        .sum::<f64>()
        .max(f64::MIN_POSITIVE);
    let b = bands_per_octave.max(1) as f64;
    let half = 2f64.powf(0.5 / b);
    let nyq = sample_rate_hz / 2.0;
    let k_lo = (b * (f_lo_hz / 1000.0).log2()).round() as i32;
    let mut out = Vec::new();
    let mut k = k_lo;
    loop {
        let fc = 1000.0 * 2f64.powf(k as f64 / b);
        let (lo, hi) = (fc / half, (fc * half).min(nyq));
        if lo >= nyq {
            break;
        }
        let (b_lo, b_hi) = (
            (lo / df).ceil() as usize,
            ((hi / df).floor() as usize).min(m.len() - 1),
        );
        if b_hi >= b_lo {
            let em: f64 = m[b_lo..=b_hi].iter().map(|c| c.norm_sqr()).sum();
            let er: f64 = r[b_lo..=b_hi].iter().map(|c| c.norm_sqr()).sum();
            out.push(BandError {
                centre_hz: fc,
                lo_hz: lo,
                hi_hz: hi,
                error_db: ratio_db(er.sqrt(), em.sqrt()),
                measured_share_db: ratio_db(em.sqrt(), total_m.sqrt()),
                residual_share_db: ratio_db(er.sqrt(), total_m.sqrt()),
            });
        }
        k += 1;
    }
    out
}

/// The error in one time window.
#[derive(Clone, Copy, Debug, Serialize)]
pub(crate) struct TimeError {
    /// Window start, s.
    pub(crate) start_s: f64,
    /// Window length, s.
    pub(crate) length_s: f64,
    /// Residual RMS in the window re the RMS of the whole measured signal, dB
    /// (comparable across windows: drift, heating and creep show as a trend).
    pub(crate) error_re_overall_db: f64,
    /// Measured RMS in the window re the whole measured signal, dB.
    pub(crate) level_re_overall_db: f64,
}

/// Error over consecutive windows of `window_s`.
pub(crate) fn time_errors(
    measured: &[f64],
    residual: &[f64],
    sample_rate_hz: f64,
    window_s: f64,
) -> Vec<TimeError> {
    let n = measured.len().min(residual.len());
    let win = ((window_s * sample_rate_hz).round() as usize).max(1);
    let overall = rms(&measured[..n]);
    (0..n / win)
        .map(|w| {
            let s = w * win..(w + 1) * win;
            TimeError {
                start_s: (w * win) as f64 / sample_rate_hz,
                length_s: win as f64 / sample_rate_hz,
                error_re_overall_db: ratio_db(rms(&residual[s.clone()]), overall),
                level_re_overall_db: ratio_db(rms(&measured[s]), overall),
            }
        })
        .collect()
}

/// The error in one level segment.
#[derive(Clone, Copy, Debug, Serialize)]
pub(crate) struct SegmentError {
    /// The segment's samples.
    pub(crate) span: Span,
    /// Start, s.
    pub(crate) start_s: f64,
    /// RMS terminal voltage, V.
    pub(crate) voltage_rms_v: f64,
    /// Residual re measured within the segment, dB.
    pub(crate) error_db: f64,
}

/// Error per level segment.
pub(crate) fn segment_errors(
    measured: &[f64],
    residual: &[f64],
    sample_rate_hz: f64,
    segments: &[Segment],
) -> Vec<SegmentError> {
    let n = measured.len().min(residual.len());
    segments
        .iter()
        .filter(|s| s.span.end <= n)
        .map(|s| {
            let r = s.span.start..s.span.end;
            SegmentError {
                span: s.span,
                start_s: s.span.start as f64 / sample_rate_hz,
                voltage_rms_v: s.voltage_rms_v,
                error_db: ratio_db(rms(&residual[r.clone()]), rms(&measured[r])),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nrmse_of_one_percent_is_minus_40() {
        let m: Vec<f64> = (0..1000).map(|i| (i as f64 * 0.1).sin()).collect();
        let p: Vec<f64> = m.iter().map(|v| v * 0.99).collect();
        assert!((nrmse_db(&m, &p) + 40.0).abs() < 1e-9);
    }

    #[test]
    fn band_error_sits_where_the_residual_is() {
        let fs = 8000.0;
        let n = 8192;
        let tone = |f: f64, a: f64| -> Vec<f64> {
            (0..n)
                .map(|i| a * (2.0 * std::f64::consts::PI * f * i as f64 / fs).sin())
                .collect()
        };
        let m: Vec<f64> = tone(100.0, 1.0)
            .iter()
            .zip(tone(1000.0, 1.0))
            .map(|(a, b)| a + b)
            .collect();
        let res = tone(1000.0, 0.1);
        let bands = band_errors(&m, &res, fs, 3, 20.0);
        let at = |f: f64| bands.iter().find(|b| b.lo_hz <= f && f < b.hi_hz).unwrap();
        assert!((at(1000.0).error_db + 20.0).abs() < 0.5, "{:?}", at(1000.0));
        assert!(at(100.0).error_db < -100.0);
    }
}
