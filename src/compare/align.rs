//! Nuisance parameters of one measured channel: a constant delay (interface
//! latency, the acoustic path r/c) and a gain (shunt or laser calibration).
//! They are estimated and reported separately so that they cannot
//! masquerade as physics.
//!
//! Model: `measured(t) ≈ gain · predicted(t − delay)`. The delay maximises
//! the band-limited cross-correlation (integer peak, then Newton steps on the
//! analytic interpolation `c(τ) = Σ_k Re(M_k P_k* e^{jω_k τ})`); the gain is
//! then the least-squares scale. Allocating; offline only.

use super::fft;
use realfft::num_complex::Complex64;
use serde::Serialize;

/// What to estimate.
#[derive(Clone, Copy, Debug)]
pub(crate) struct NuisanceOptions {
    /// Estimate a constant delay.
    pub(crate) estimate_delay: bool,
    /// Estimate a gain (least squares).
    pub(crate) estimate_gain: bool,
    /// Largest delay searched, s (either sign). Default 20 ms.
    pub(crate) max_delay_s: f64,
}

impl Default for NuisanceOptions {
    fn default() -> Self {
        Self {
            estimate_delay: true,
            estimate_gain: true,
            max_delay_s: 0.02,
        }
    }
}

/// Estimated nuisance parameters of one channel.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Nuisance {
    /// Delay of the measurement relative to the prediction, s (positive: measured lags).
    pub delay_s: f64,
    /// Gain of the measurement relative to the prediction (1 = calibrated).
    pub gain: f64,
}

impl Default for Nuisance {
    fn default() -> Self {
        Self {
            delay_s: 0.0,
            gain: 1.0,
        }
    }
}

impl Nuisance {
    /// `predicted` with this delay and gain applied (what the measurement should look like).
    pub(crate) fn apply(&self, predicted: &[f64], sample_rate_hz: f64) -> Vec<f64> {
        let mut y = fft::delayed(predicted, self.delay_s * sample_rate_hz);
        y.iter_mut().for_each(|v| *v *= self.gain);
        y
    }
}

/// Least-squares gain `g` minimising `|m − g·p|²` (1 when `p` is zero).
pub(crate) fn ls_gain(measured: &[f64], predicted: &[f64]) -> f64 {
    let (mut mp, mut pp) = (0.0, 0.0);
    for (m, p) in measured.iter().zip(predicted) {
        mp += m * p;
        pp += p * p;
    }
    if pp > 0.0 && mp.is_finite() {
        mp / pp
    } else {
        1.0
    }
}

/// Delay (in samples, fractional) that best aligns `predicted` to `measured`.
pub(crate) fn estimate_delay_samples(
    measured: &[f64],
    predicted: &[f64],
    max_delay_samples: f64,
) -> f64 {
    let n = measured.len().min(predicted.len());
    if n < 4 {
        return 0.0;
    }
    let n_fft = fft::padded_len(n, n);
    let m = fft::spectrum(&measured[..n], n_fft);
    let p = fft::spectrum(&predicted[..n], n_fft);
    let g: Vec<Complex64> = m.iter().zip(&p).map(|(a, b)| a * b.conj()).collect();
    let r = fft::inverse(&g, n_fft);
    let max_lag = (max_delay_samples.abs().floor() as usize).min(n - 1);
    let mut best = (0i64, f64::NEG_INFINITY);
    for lag in 0..=max_lag {
        for l in [lag as i64, -(lag as i64)] {
            let idx = l.rem_euclid(n_fft as i64) as usize;
            if r[idx] > best.1 {
                best = (l, r[idx]);
            }
        }
    }
    if best.1 <= 0.0 {
        return 0.0;
    }
    newton_on_correlation(&g, n_fft, best.0 as f64, 0.5)
}

/// Newton iterations maximising `c(τ) = Σ_k w_k Re(G_k e^{jω_k τ})` from `tau0`,
/// steps limited to `max_step` samples; stops at 1e-9 samples.
fn newton_on_correlation(g: &[Complex64], n_fft: usize, tau0: f64, max_step: f64) -> f64 {
    let omega = |k: usize| 2.0 * std::f64::consts::PI * k as f64 / n_fft as f64;
    let half = n_fft / 2;
    let mut tau = tau0;
    for _ in 0..12 {
        let (mut d1, mut d2) = (0.0, 0.0);
        for (k, gk) in g.iter().enumerate().take(half + 1).skip(1) {
            let w = omega(k);
            let weight = if k == half { 1.0 } else { 2.0 };
            let z = gk * Complex64::from_polar(1.0, w * tau);
            d1 += weight * (-w * z.im);
            d2 += weight * (-w * w * z.re);
        }
        if d2 >= 0.0 {
            break; // not at a maximum: keep the current estimate
        }
        let step = (-d1 / d2).clamp(-max_step, max_step);
        tau += step;
        if step.abs() < 1e-9 {
            break;
        }
    }
    tau
}

/// Estimate the nuisance parameters of one channel.
pub(crate) fn estimate(
    measured: &[f64],
    predicted: &[f64],
    sample_rate_hz: f64,
    opts: &NuisanceOptions,
) -> Nuisance {
    let mut out = Nuisance::default();
    if opts.estimate_delay {
        out.delay_s =
            estimate_delay_samples(measured, predicted, opts.max_delay_s * sample_rate_hz)
                / sample_rate_hz;
    }
    if opts.estimate_gain {
        let shifted = fft::delayed(predicted, out.delay_s * sample_rate_hz);
        out.gain = ls_gain(measured, &shifted);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn burst(n: usize) -> Vec<f64> {
        // Band-limited noise-like signal: a sum of incommensurate tones.
        (0..n)
            .map(|i| {
                let t = i as f64;
                (t * 0.031).sin() + 0.7 * (t * 0.117 + 1.0).sin() + 0.4 * (t * 0.29 + 2.0).sin()
            })
            .collect()
    }

    #[test]
    fn recovers_fractional_delay_and_gain() {
        let p = burst(4000);
        let m: Vec<f64> = fft::delayed(&p, 12.37).iter().map(|v| 0.995 * v).collect();
        let est = estimate(
            &m,
            &p,
            1.0,
            &NuisanceOptions {
                max_delay_s: 100.0,
                ..Default::default()
            },
        );
        assert!((est.delay_s - 12.37).abs() < 0.01, "{est:?}");
        assert!((est.gain - 0.995).abs() < 1e-3, "{est:?}");
        let neg = estimate_delay_samples(&p, &m, 100.0);
        assert!((neg + 12.37).abs() < 0.01, "{neg}");
    }
}
