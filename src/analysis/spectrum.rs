//! Spectral components of one analysis block: rectangular window, FFT bins.
//!
//! Conventions (used by everything in [`crate::analysis`]):
//! - The block `x[0..N)` is assumed to hold an integer number of periods of every
//!   tone (see [`crate::analysis::snap`]), so no window is applied (rectangular).
//! - DFT: `X_k = Σ_n x_n·exp(−2πi·k·n/N)`.
//! - **Peak amplitude** of bin `k` (the amplitude `A` of `A·cos(2π k n/N + φ)`):
//!   `2|X_k|/N` for `0 < k < N/2`; `|X_{N/2}|/N` at Nyquist (even N).
//! - **DC** value (signed mean): `Re X_0 / N`.
//! - **RMS amplitude** of bin `k`: peak/√2 for `0 < k < N/2`; `|DC|` for `k = 0`;
//!   the peak value at Nyquist. Parseval: `rms_total² = Σ_k rms_amplitude(k)²`.
//!
//! Units: those of the samples (m, A, V, Pa, m/s …). Not real-time safe (allocates).

use realfft::num_complex::Complex;
use realfft::RealFftPlanner;

/// The spectrum of one block of real samples.
#[derive(Clone, Debug)]
pub struct Spectrum {
    bins: Vec<Complex<f64>>,
    len: usize,
    rms_total: f64,
}

impl Spectrum {
    /// FFT of `block` (length ≥ 2). Also records the time-domain RMS of the whole block.
    pub fn from_block(block: &[f64]) -> Spectrum {
        let len = block.len();
        assert!(
            len >= 2,
            "Spectrum::from_block: block needs at least 2 samples"
        );
        let rms_total = (block.iter().map(|v| v * v).sum::<f64>() / len as f64).sqrt();
        let mut planner = RealFftPlanner::<f64>::new();
        let fft = planner.plan_fft_forward(len);
        let mut input = block.to_vec();
        let mut bins = fft.make_output_vec();
        fft.process(&mut input, &mut bins)
            .expect("realfft buffers have the planned lengths");
        Spectrum {
            bins,
            len,
            rms_total,
        }
    }

    /// Highest valid bin index (`N/2`, rounded down).
    pub(crate) fn max_bin(&self) -> usize {
        self.len / 2
    }

    /// The raw DFT coefficient `X_k` (k ≤ N/2), unnormalised.
    pub fn coefficient(&self, k: usize) -> Complex<f64> {
        self.bins[k]
    }

    /// Folds any integer bin (negative frequencies, aliases above Nyquist) onto `0..=N/2`.
    pub(crate) fn fold_bin(&self, k: i64) -> usize {
        let n = self.len as i64;
        let r = k.rem_euclid(n);
        (if r > n / 2 { n - r } else { r }) as usize
    }

    /// Peak amplitude of bin `k` (see module docs); `None` above Nyquist.
    pub fn peak_amplitude(&self, k: usize) -> Option<f64> {
        let half = self.len / 2;
        if k > half {
            return None;
        }
        let n = self.len as f64;
        let mag = self.bins[k].norm();
        Some(if k == 0 || (self.len % 2 == 0 && k == half) {
            mag / n
        } else {
            2.0 * mag / n
        })
    }

    /// RMS amplitude of bin `k` (see module docs); `None` above Nyquist.
    pub fn rms_amplitude(&self, k: usize) -> Option<f64> {
        let half = self.len / 2;
        let peak = self.peak_amplitude(k)?;
        Some(if k == 0 || (self.len % 2 == 0 && k == half) {
            peak
        } else {
            peak / std::f64::consts::SQRT_2
        })
    }

    /// Phase of bin `k` in rad (cosine phase: `A·cos(2πkn/N + φ)`); `None` above Nyquist.
    pub fn phase_rad(&self, k: usize) -> Option<f64> {
        (k <= self.len / 2).then(|| self.bins[k].arg())
    }

    /// Signed DC value (the block mean).
    pub fn dc(&self) -> f64 {
        self.bins[0].re / self.len as f64
    }

    /// RMS of the whole block in the time domain (DC and every component included): IEC's `P_t`.
    pub fn rms_total(&self) -> f64 {
        self.rms_total
    }
}

/// Aliasing and harmonic levels of a steady tone at `tone_hz` sampled at `sample_rate_hz`:
/// `(largest alias, largest harmonic)`, each in dB re the fundamental (−∞ when there is none).
///
/// The components are read at every multiple `k·grid_hz` (k ≥ 1) below Nyquist; `grid_hz`
/// must divide `tone_hz`, and is chosen as gcd(`tone_hz`, `sample_rate_hz`) so that the
/// harmonics above Nyquist fold back onto it. Multiples of `tone_hz` above the fundamental
/// are harmonics; every other grid point is an alias. `magnitude(f_hz)` is the caller's
/// measure of the component at `f_hz` (a single-bin DFT, windowed or not, any consistent
/// scale: only ratios are used). Allocates nothing itself.
pub fn alias_and_harmonic_db(
    tone_hz: f64,
    grid_hz: f64,
    sample_rate_hz: f64,
    magnitude: impl Fn(f64) -> f64,
) -> (f64, f64) {
    let per_tone = (tone_hz / grid_hz).round() as usize;
    let below_nyquist = (0.5 * sample_rate_hz / grid_hz).ceil() as usize;
    let fund = magnitude(tone_hz);
    let (mut alias, mut harmonic) = (0.0f64, 0.0f64);
    for k in 1..below_nyquist {
        let a = magnitude(grid_hz * k as f64) / fund;
        if k % per_tone == 0 {
            if k > per_tone {
                harmonic = harmonic.max(a);
            }
        } else {
            alias = alias.max(a);
        }
    }
    (20.0 * alias.log10(), 20.0 * harmonic.log10())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 5 kHz tone at 48 kHz with a 3rd harmonic (15 kHz, −20 dB) and the folded 5th
    /// (25 kHz → 23 kHz, −40 dB): the measure names each at its level.
    #[test]
    fn alias_and_harmonic_levels_of_a_synthetic_tone() {
        let fs = 48_000.0;
        let block: Vec<f64> = (0..48_000)
            .map(|n| {
                let t = n as f64 / fs;
                let w = 2.0 * std::f64::consts::PI * t;
                (w * 5000.0).sin() + 0.1 * (w * 15_000.0).sin() + 0.01 * (w * 25_000.0).sin()
            })
            .collect();
        let spec = Spectrum::from_block(&block);
        // 1 s at 48 kHz: bin k is k Hz.
        let at = |f_hz: f64| spec.peak_amplitude(f_hz.round() as usize);
        let (alias_db, harmonic_db) =
            alias_and_harmonic_db(5000.0, 1000.0, fs, |f| at(f).unwrap_or(0.0));
        assert!((alias_db + 40.0).abs() < 1e-6, "alias {alias_db} dB");
        assert!(
            (harmonic_db + 20.0).abs() < 1e-6,
            "harmonic {harmonic_db} dB"
        );
    }
}
