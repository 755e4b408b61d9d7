//! Small real-FFT helpers (realfft): spectra with zero padding, fractional
//! delays applied in the frequency domain. Allocating; offline use only.

use realfft::num_complex::Complex64;
use realfft::RealFftPlanner;
use std::cell::RefCell;

thread_local! {
    /// One planner per thread: realfft caches its plans (twiddle tables), so a fit that
    /// delays a channel at every evaluation plans each length once, not every time.
    static PLANNER: RefCell<RealFftPlanner<f64>> = RefCell::new(RealFftPlanner::new());
}

/// Spectrum of `x` zero-padded to `n_fft` samples (`n_fft >= x.len()`).
/// Returns `n_fft/2 + 1` bins; bin k is at `k * sample_rate / n_fft` Hz.
pub(crate) fn spectrum(x: &[f64], n_fft: usize) -> Vec<Complex64> {
    let fft = PLANNER.with(|p| p.borrow_mut().plan_fft_forward(n_fft));
    let mut input = vec![0.0; n_fft];
    let n = x.len().min(n_fft);
    input[..n].copy_from_slice(&x[..n]);
    let mut out = fft.make_output_vec();
    fft.process(&mut input, &mut out)
        .expect("realfft buffer sizes are made by the plan");
    out
}

/// Inverse of [`spectrum`]: time signal of length `n_fft`, scaled so that
/// `inverse(spectrum(x, n), n) == x` (zero-padded).
pub(crate) fn inverse(spec: &[Complex64], n_fft: usize) -> Vec<f64> {
    let ifft = PLANNER.with(|p| p.borrow_mut().plan_fft_inverse(n_fft));
    let mut input = spec.to_vec();
    // A real signal has real DC and Nyquist bins; realfft refuses others.
    input[0].im = 0.0;
    if n_fft % 2 == 0 {
        if let Some(last) = input.last_mut() {
            last.im = 0.0;
        }
    }
    let mut out = ifft.make_output_vec();
    ifft.process(&mut input, &mut out)
        .expect("realfft buffer sizes are made by the plan");
    let scale = 1.0 / n_fft as f64;
    out.iter_mut().for_each(|v| *v *= scale);
    out
}

/// The smallest `2^a·3^b ≥ n`: a length rustfft transforms about as fast per sample as a
/// power of two, at up to 25 % less padding than the next power of two (a 6 s recording at
/// 48 kHz: 294,912 instead of 524,288), for transforms whose bin spacing does not matter.
pub(crate) fn smooth_len(n: usize) -> usize {
    let n = n.max(2);
    let mut best = n.next_power_of_two();
    let mut three = 1usize;
    while three < best {
        let mut m = three;
        while m < n {
            m *= 2;
        }
        best = best.min(m);
        three *= 3;
    }
    best
}

/// A good FFT length for linear (non-circular) operations on `n` samples
/// with up to `pad` extra samples: the next power of two of `n + pad`.
pub(crate) fn padded_len(n: usize, pad: usize) -> usize {
    (n + pad).max(2).next_power_of_two()
}

/// `x` delayed by `delay_samples` (fractional, either sign): `y[n] = x(n - d)`,
/// band-limited interpolation by a linear phase in the frequency domain, with
/// zero padding so nothing wraps around. Same length as `x`.
pub(crate) fn delayed(x: &[f64], delay_samples: f64) -> Vec<f64> {
    if delay_samples == 0.0 || x.is_empty() {
        return x.to_vec();
    }
    let pad = delay_samples.abs().ceil() as usize + 64;
    let n_fft = smooth_len(x.len() + 2 * pad);
    // Centre the signal in the padded buffer so both signs of shift fit.
    let mut buf = vec![0.0; n_fft];
    buf[pad..pad + x.len()].copy_from_slice(x);
    let mut spec = spectrum(&buf, n_fft);
    // The linear phase e^{−iωd} by recurrence (one complex product per bin),
    // re-anchored on the exact value every 256 bins (rounding stays ~1e-14).
    let dw = -2.0 * std::f64::consts::PI * delay_samples / n_fft as f64;
    let step = Complex64::from_polar(1.0, dw);
    let mut z = Complex64::new(1.0, 0.0);
    for (k, c) in spec.iter_mut().enumerate() {
        if k % 256 == 0 {
            z = Complex64::from_polar(1.0, dw * k as f64);
        }
        *c *= z;
        z *= step;
    }
    let y = inverse(&spec, n_fft);
    y[pad..pad + x.len()].to_vec()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn smooth_lengths_are_the_smallest_of_the_form() {
        for n in [2usize, 3, 5, 7, 100, 1000, 288_128, 1 << 20] {
            let m = smooth_len(n);
            let mut r = m;
            while r % 2 == 0 {
                r /= 2;
            }
            while r % 3 == 0 {
                r /= 3;
            }
            assert!(m >= n && r == 1, "{n} → {m}");
            // No 2^a·3^b lies in [n, m).
            assert!((n..m).all(|k| {
                let mut r = k;
                while r % 2 == 0 {
                    r /= 2;
                }
                while r % 3 == 0 {
                    r /= 3;
                }
                r != 1
            }));
        }
        assert_eq!(smooth_len(288_128), 294_912);
    }

    #[test]
    fn round_trip() {
        let x: Vec<f64> = (0..100).map(|i| (i as f64 * 0.3).sin()).collect();
        let y = inverse(&spectrum(&x, 128), 128);
        for i in 0..100 {
            assert!((x[i] - y[i]).abs() < 1e-12);
        }
    }

    #[test]
    fn fractional_delay_matches_the_exact_phase() {
        // A band-limited tone delayed by 2.37 samples is the tone at t − 2.37.
        let n = 4096;
        let w = 2.0 * std::f64::consts::PI * 64.0 / n as f64;
        let x: Vec<f64> = (0..n).map(|i| (w * i as f64).sin()).collect();
        let y = delayed(&x, 2.37);
        // Away from the edges (zero padding makes the ends a transient).
        for (i, yi) in y.iter().enumerate().take(n - 600).skip(600) {
            let exact = (w * (i as f64 - 2.37)).sin();
            assert!((yi - exact).abs() < 2e-3, "{i}: {yi} vs {exact}");
        }
    }

    #[test]
    fn integer_delay_is_a_shift() {
        let x: Vec<f64> = (0..200)
            .map(|i| ((i as f64) * 0.05).sin() * (-(i as f64 - 100.0).powi(2) / 800.0).exp())
            .collect();
        let y = delayed(&x, 7.0);
        for i in 7..200 {
            assert!((y[i] - x[i - 7]).abs() < 1e-9, "{i}");
        }
    }
}
