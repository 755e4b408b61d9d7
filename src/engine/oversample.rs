//! Internal rate and anti-alias filtering: linear-phase Kaiser-windowed FIR filters in
//! polyphase form.
//!
//! - [`Upsampler`]: host rate → `R` times the host rate (band-limited interpolation of the
//!   drive voltage; `R = 2M` so RK4 gets the voltage at every half step). Passband to 0.4·fs,
//!   stopband from 0.6·fs, 100 dB. Delay: [`UP_TAPS_PER_PHASE`]/2 host samples.
//! - [`Decimator`]: internal rate `M·fs` → host rate, several channels at once. Passband to
//!   0.4·fs, stopband from 0.5·fs (so nothing above the host Nyquist folds back below it),
//!   100 dB. Delay: [`DOWN_TAPS_PER_PHASE`]/2 host samples. At factor 1 (no rate change, so
//!   nothing to stop) it is a pure delay of the same length.
//!
//! Both are block-size invariant and never allocate after construction. The kernels are written
//! so that every output is one fixed sequence of operations; on CPUs with AVX2 and FMA the same
//! sequence runs four phases or taps per instruction with fused multiply-adds (equal to
//! the portable build to rounding; the processor dispatches once per block, see
//! `Processor::process`).

use super::arith::mul_add;

/// Taps per polyphase branch of the upsampler (even: integer host-sample delay).
pub(crate) const UP_TAPS_PER_PHASE: usize = 32;
/// Taps per host sample of the decimator (even: integer host-sample delay).
pub(crate) const DOWN_TAPS_PER_PHASE: usize = 64;
/// Stopband attenuation of both filters (dB).
pub(crate) const ATTENUATION_DB: f64 = 100.0;

/// Modified Bessel function of the first kind, order 0 (power series).
fn bessel_i0(x: f64) -> f64 {
    let mut sum = 1.0;
    let mut term = 1.0;
    let q = 0.25 * x * x;
    for k in 1..200 {
        term *= q / (k * k) as f64;
        sum += term;
        if term < 1e-17 * sum {
            break;
        }
    }
    sum
}

/// Kaiser-windowed sinc low-pass, `taps` long (odd), cutoff `cutoff` as a fraction of the
/// filter's sample rate, DC gain `gain`.
pub(crate) fn kaiser_lowpass(taps: usize, cutoff: f64, attenuation_db: f64, gain: f64) -> Vec<f64> {
    let beta = if attenuation_db > 50.0 {
        0.1102 * (attenuation_db - 8.7)
    } else {
        0.5842 * (attenuation_db - 21.0).max(0.0).powf(0.4) + 0.07886 * (attenuation_db - 21.0)
    };
    let centre = (taps - 1) as f64 / 2.0;
    let i0_beta = bessel_i0(beta);
    let mut h: Vec<f64> = (0..taps)
        .map(|n| {
            let t = n as f64 - centre;
            let sinc = if t == 0.0 {
                2.0 * cutoff
            } else {
                (2.0 * std::f64::consts::PI * cutoff * t).sin() / (std::f64::consts::PI * t)
            };
            let r = t / centre.max(1.0);
            let w = bessel_i0(beta * (1.0 - r * r).max(0.0).sqrt()) / i0_beta;
            sinc * w
        })
        .collect();
    let sum: f64 = h.iter().sum();
    for v in &mut h {
        *v *= gain / sum;
    }
    h
}

/// Host rate → `ratio` × host rate, polyphase. Output `j` of input sample `n` is the
/// interpolated signal at time `n/fs + j/(ratio·fs)`, delayed by `UP_TAPS_PER_PHASE/2` host
/// samples.
#[derive(Clone, Debug)]
pub(crate) struct Upsampler {
    ratio: usize,
    /// `coeffs[k·ratio + j]` = h[k·ratio + j]: the taps of every phase for history sample `k`
    /// side by side (padded to `ratio·UP_WINDOW`), so one history sample feeds all phases.
    coeffs: Vec<f64>,
    /// Input history, doubled so a contiguous window always exists.
    history: Vec<f64>,
    pos: usize,
    /// At ratio 2 the filter is a half-band one (cutoff at a quarter of its rate): its
    /// sinc vanishes at every even offset from the centre, so the phase on the host samples
    /// is the centre tap times the sample `UP_TAPS_PER_PHASE/2` back (the other even taps are
    /// rounding, below 1e-15 of it), and only the odd phase is a filter. `None` otherwise.
    half_band: Option<HalfBand>,
}

/// The two phases of a half-band upsampler by 2.
const _: () = assert!(UP_TAPS_PER_PHASE % DOT_LANES == 0);
#[derive(Clone, Debug)]
struct HalfBand {
    /// The centre tap (the host-sample phase's gain).
    centre: f64,
    /// The odd phase's taps, newest history sample first.
    odd: [f64; UP_TAPS_PER_PHASE],
}

impl HalfBand {
    /// The half-band form of the interleaved ratio-2 `coeffs`, if the even taps but the
    /// centre are below 1e-15 of it.
    fn of(coeffs: &[f64]) -> Option<HalfBand> {
        let centre = coeffs[2 * (UP_TAPS_PER_PHASE / 2)];
        let even_vanish = (0..UP_WINDOW)
            .filter(|&k| k != UP_TAPS_PER_PHASE / 2)
            .all(|k| coeffs[2 * k].abs() <= 1e-15 * centre.abs());
        even_vanish.then(|| HalfBand {
            centre,
            odd: std::array::from_fn(|k| coeffs[2 * k + 1]),
        })
    }
}

const UP_WINDOW: usize = UP_TAPS_PER_PHASE + 1;

/// All phases of the upsampler for one input window (newest sample first): two interleaved
/// partial sums per phase (even and odd history samples), summed at the end.
#[inline(always)]
fn up_kernel<const R: usize, const FUSED: bool>(coeffs: &[f64], window: &[f64], out: &mut [f64]) {
    let mut even = [0.0; R];
    let mut odd = [0.0; R];
    let pairs = UP_WINDOW / 2;
    let (coeffs, window) = (&coeffs[..R * UP_WINDOW], &window[..UP_WINDOW]);
    for k in 0..pairs {
        let (x0, x1) = (window[2 * k], window[2 * k + 1]);
        let c0 = &coeffs[2 * k * R..2 * k * R + R];
        let c1 = &coeffs[(2 * k + 1) * R..(2 * k + 1) * R + R];
        for j in 0..R {
            even[j] = mul_add::<FUSED>(c0[j], x0, even[j]);
            odd[j] = mul_add::<FUSED>(c1[j], x1, odd[j]);
        }
    }
    if UP_WINDOW % 2 == 1 {
        let x = window[UP_WINDOW - 1];
        let c = &coeffs[(UP_WINDOW - 1) * R..UP_WINDOW * R];
        for j in 0..R {
            even[j] = mul_add::<FUSED>(c[j], x, even[j]);
        }
    }
    for (j, o) in out.iter_mut().take(R).enumerate() {
        *o = even[j] + odd[j];
    }
}

/// [`up_kernel`] for a ratio only known at run time (large ratios).
#[inline(always)]
fn up_kernel_any<const FUSED: bool>(ratio: usize, coeffs: &[f64], window: &[f64], out: &mut [f64]) {
    let out = &mut out[..ratio];
    out.iter_mut().for_each(|o| *o = 0.0);
    for (k, x) in window.iter().take(UP_WINDOW).enumerate() {
        let c = &coeffs[k * ratio..(k + 1) * ratio];
        for (o, h) in out.iter_mut().zip(c) {
            *o = mul_add::<FUSED>(*h, *x, *o);
        }
    }
}

#[inline(always)]
fn up_dispatch<const FUSED: bool>(ratio: usize, coeffs: &[f64], window: &[f64], out: &mut [f64]) {
    match ratio {
        // (Ratio 2 is a half-band filter, see `HalfBand`.)
        2 => up_kernel::<2, FUSED>(coeffs, window, out),
        #[cfg(target_arch = "x86_64")]
        4 if FUSED => avx2::up_kernel_4(coeffs, window, out),
        4 => up_kernel::<4, FUSED>(coeffs, window, out),
        8 => up_kernel::<8, FUSED>(coeffs, window, out),
        16 => up_kernel::<16, FUSED>(coeffs, window, out),
        _ => up_kernel_any::<FUSED>(ratio, coeffs, window, out),
    }
}

impl Upsampler {
    /// A new upsampler by `ratio` (≥ 1). Allocates.
    pub(crate) fn new(ratio: usize) -> Upsampler {
        let taps = ratio * UP_TAPS_PER_PHASE + 1;
        let mut coeffs = kaiser_lowpass(taps, 0.5 / ratio as f64, ATTENUATION_DB, ratio as f64);
        coeffs.resize(ratio * UP_WINDOW, 0.0);
        Upsampler {
            ratio,
            half_band: if ratio == 2 {
                HalfBand::of(&coeffs)
            } else {
                None
            },
            coeffs,
            history: vec![0.0; 2 * UP_WINDOW],
            pos: 0,
        }
    }

    /// Clears the history (never allocates).
    pub(crate) fn reset(&mut self) {
        self.history.iter_mut().for_each(|v| *v = 0.0);
        self.pos = 0;
    }

    /// Pushes one host sample and writes `ratio` interpolated samples into `out`
    /// (`out.len() >= ratio`). Never allocates.
    #[cfg(test)]
    #[inline(always)]
    pub(crate) fn push(&mut self, sample: f64, out: &mut [f64]) {
        self.push_with::<false>(sample, out);
    }

    /// [`Upsampler::push`] with the multiply-adds fused or not ([`mul_add`]).
    #[inline(always)]
    pub(crate) fn push_with<const FUSED: bool>(&mut self, sample: f64, out: &mut [f64]) {
        // Newest sample at history[pos] and history[pos + W]; window = history[pos..pos+W],
        // ordered newest first.
        self.pos = if self.pos == 0 {
            UP_WINDOW - 1
        } else {
            self.pos - 1
        };
        self.history[self.pos] = sample;
        self.history[self.pos + UP_WINDOW] = sample;
        let window = &self.history[self.pos..self.pos + UP_WINDOW];
        if let Some(hb) = &self.half_band {
            out[0] = hb.centre * window[UP_TAPS_PER_PHASE / 2];
            out[1] = dot_dispatch::<FUSED>(&hb.odd, &window[..UP_TAPS_PER_PHASE]);
            return;
        }
        up_dispatch::<FUSED>(self.ratio, &self.coeffs, window, out);
    }
}

/// Number of channels the decimator filters together.
pub(crate) const DECIMATED_CHANNELS: usize = 4;

/// A frame of the decimated channels.
type Channels = [f64; DECIMATED_CHANNELS];

/// Independent partial sums of [`dot`]: tap `k` goes to sum `k mod DOT_LANES`, so the
/// sums are sixteen scalar chains that vectorise without reordering anything.
const DOT_LANES: usize = 16;

/// `Σ taps[k]·window[k]` over whole chunks of [`DOT_LANES`], in a fixed order: the same
/// operations, and so the same result, whichever channel or build width runs it.
#[inline(always)]
fn dot<const FUSED: bool>(taps: &[f64], window: &[f64]) -> f64 {
    let mut acc = [0.0; DOT_LANES];
    for (h, w) in taps
        .chunks_exact(DOT_LANES)
        .zip(window.chunks_exact(DOT_LANES))
    {
        for l in 0..DOT_LANES {
            acc[l] = mul_add::<FUSED>(h[l], w[l], acc[l]);
        }
    }
    let mut width = DOT_LANES;
    while width > 1 {
        width /= 2;
        for l in 0..width {
            acc[l] += acc[l + width];
        }
    }
    acc[0]
}

#[inline(always)]
fn dot_dispatch<const FUSED: bool>(taps: &[f64], window: &[f64]) -> f64 {
    #[cfg(target_arch = "x86_64")]
    if FUSED {
        return avx2::dot(taps, window);
    }
    dot::<FUSED>(taps, window)
}

/// The hottest kernels written out in AVX2 + FMA for the fused build (LLVM packs the
/// generic ones two lanes wide and keeps their loop counters): the same operations in the
/// same order as [`up_kernel`]`::<2, true>`, [`up_kernel`]`::<4, true>` and
/// [`dot`]`::<true>`, so bit for bit their results (tested below).
///
/// Real-time contract: never allocate; the slice lengths are checked once up front.
#[cfg(target_arch = "x86_64")]
mod avx2 {
    use super::{DOT_LANES, UP_WINDOW};
    use std::arch::x86_64::*;

    /// [`super::up_kernel`]`::<4, true>`.
    #[inline(always)]
    pub(crate) fn up_kernel_4(coeffs: &[f64], window: &[f64], out: &mut [f64]) {
        let (c, w, out) = (
            &coeffs[..4 * UP_WINDOW],
            &window[..UP_WINDOW],
            &mut out[..4],
        );
        // SAFETY: reached only with the crate-private `FUSED`, i.e. in code compiled for
        // AVX2 + FMA that runs through a detected `cpu::Avx2Fma`; every load reads inside
        // the slices above (4·UP_WINDOW coefficients, UP_WINDOW samples) and the store
        // writes out[..4].
        unsafe {
            let (cp, wp) = (c.as_ptr(), w.as_ptr());
            let mut even = _mm256_setzero_pd();
            let mut odd = _mm256_setzero_pd();
            for k in 0..UP_WINDOW / 2 {
                let x0 = _mm256_set1_pd(*wp.add(2 * k));
                let x1 = _mm256_set1_pd(*wp.add(2 * k + 1));
                even = _mm256_fmadd_pd(_mm256_loadu_pd(cp.add(8 * k)), x0, even);
                odd = _mm256_fmadd_pd(_mm256_loadu_pd(cp.add(8 * k + 4)), x1, odd);
            }
            if UP_WINDOW % 2 == 1 {
                let x = _mm256_set1_pd(*wp.add(UP_WINDOW - 1));
                even = _mm256_fmadd_pd(_mm256_loadu_pd(cp.add(4 * (UP_WINDOW - 1))), x, even);
            }
            _mm256_storeu_pd(out.as_mut_ptr(), _mm256_add_pd(even, odd));
        }
    }

    /// [`super::dot`]`::<true>`: sums `l = 4q + j` live in lane `j` of register `q`.
    #[inline(always)]
    pub(crate) fn dot(taps: &[f64], window: &[f64]) -> f64 {
        const _: () = assert!(super::DOT_LANES == 16);
        let n = taps.len().min(window.len()) / DOT_LANES * DOT_LANES;
        let (t, w) = (&taps[..n], &window[..n]);
        // SAFETY: as in `up_kernel_4`; the loads read t[k..k + 16] and w[k..k + 16] with
        // k + 16 ≤ n.
        unsafe {
            let (tp, wp) = (t.as_ptr(), w.as_ptr());
            let mut acc = [_mm256_setzero_pd(); 4];
            let mut k = 0;
            while k < n {
                for (q, a) in acc.iter_mut().enumerate() {
                    let h = _mm256_loadu_pd(tp.add(k + 4 * q));
                    let x = _mm256_loadu_pd(wp.add(k + 4 * q));
                    *a = _mm256_fmadd_pd(h, x, *a);
                }
                k += DOT_LANES;
            }
            // The tree of `dot`: l += l + 8, then l += l + 4, then l += l + 2, then l += l + 1.
            let s8 = [_mm256_add_pd(acc[0], acc[2]), _mm256_add_pd(acc[1], acc[3])];
            let s4 = _mm256_add_pd(s8[0], s8[1]);
            let s2 = _mm_add_pd(_mm256_castpd256_pd128(s4), _mm256_extractf128_pd(s4, 1));
            _mm_cvtsd_f64(_mm_add_sd(s2, _mm_unpackhi_pd(s2, s2)))
        }
    }
}

/// Internal rate → host rate for [`DECIMATED_CHANNELS`] channels. Each channel keeps its
/// own contiguous history, so one output is one dot product of the window with the taps
/// ([`dot`]), whether one channel is wanted or all of them. At factor 1 there is no rate
/// change and nothing to remove, so the decimator is a pure delay of the same length
/// (`DOWN_TAPS_PER_PHASE/2` samples).
#[derive(Clone, Debug)]
pub(crate) struct Decimator {
    /// h[0..L] of the length-L filter, zero-padded to `len`, a multiple of [`DOT_LANES`].
    taps: Vec<f64>,
    /// Padded filter length.
    len: usize,
    /// Index of the filter's centre tap, (L − 1)/2: the delay of the bypass.
    centre: usize,
    /// `DECIMATED_CHANNELS` histories of `2·len` samples each, one after the other, every
    /// sample written twice so that the window `[pos, pos + len)` (newest first) is
    /// contiguous.
    history: Vec<f64>,
    pos: usize,
    bypass: bool,
}

impl Decimator {
    /// A new decimator by `factor` (≥ 1). Allocates.
    pub(crate) fn new(factor: usize) -> Decimator {
        let taps_len = factor * DOWN_TAPS_PER_PHASE + 1;
        let mut taps = kaiser_lowpass(taps_len, 0.45 / factor as f64, ATTENUATION_DB, 1.0);
        let len = taps_len.div_ceil(DOT_LANES) * DOT_LANES;
        taps.resize(len, 0.0);
        Decimator {
            taps,
            len,
            centre: taps_len / 2,
            history: vec![0.0; DECIMATED_CHANNELS * 2 * len],
            pos: 0,
            bypass: factor == 1,
        }
    }

    /// Clears the history (never allocates).
    pub(crate) fn reset(&mut self) {
        self.history.iter_mut().for_each(|v| *v = 0.0);
        self.pos = 0;
    }

    /// Pushes one internal-rate frame. Never allocates.
    #[inline]
    pub(crate) fn push(&mut self, frame: Channels) {
        self.pos = if self.pos == 0 {
            self.len - 1
        } else {
            self.pos - 1
        };
        let (pos, len) = (self.pos, self.len);
        for (c, v) in frame.into_iter().enumerate() {
            let at = 2 * len * c + pos;
            self.history[at] = v;
            self.history[at + len] = v;
        }
    }

    /// The filtered value at the newest pushed frame. Never allocates.
    #[cfg(test)]
    #[inline]
    pub(crate) fn output(&self) -> Channels {
        self.output_masked([true; DECIMATED_CHANNELS])
    }

    /// Like [`Decimator::output`], computing only the channels whose `mask` entry is true
    /// (the others are 0). Never allocates.
    #[cfg(test)]
    #[inline(always)]
    pub(crate) fn output_masked(&self, mask: [bool; DECIMATED_CHANNELS]) -> Channels {
        self.output_masked_with::<false>(mask)
    }

    /// [`Decimator::output_masked`] with the multiply-adds fused or not ([`mul_add`]).
    #[inline(always)]
    pub(crate) fn output_masked_with<const FUSED: bool>(
        &self,
        mask: [bool; DECIMATED_CHANNELS],
    ) -> Channels {
        let mut out = [0.0; DECIMATED_CHANNELS];
        let (pos, len) = (self.pos, self.len);
        if self.bypass {
            let at = pos + self.centre;
            for (c, (o, m)) in out.iter_mut().zip(mask).enumerate() {
                if m {
                    *o = self.history[2 * len * c + at];
                }
            }
            return out;
        }
        for (c, (o, m)) in out.iter_mut().zip(mask).enumerate() {
            if m {
                let at = 2 * len * c + pos;
                *o = dot_dispatch::<FUSED>(&self.taps, &self.history[at..at + len]);
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn response(h: &[f64], f_over_rate: f64) -> f64 {
        let (mut re, mut im) = (0.0, 0.0);
        for (n, v) in h.iter().enumerate() {
            let w = 2.0 * std::f64::consts::PI * f_over_rate * n as f64;
            re += v * w.cos();
            im -= v * w.sin();
        }
        (re * re + im * im).sqrt()
    }

    #[test]
    fn decimation_filter_meets_its_specification() {
        for m in [2usize, 4] {
            let len = m * DOWN_TAPS_PER_PHASE + 1;
            let h = kaiser_lowpass(len, 0.45 / m as f64, ATTENUATION_DB, 1.0);
            // passband 0..0.4 fs (fs = host rate = internal/m): ripple < 0.001 dB
            for k in 0..=40 {
                let f = 0.4 * k as f64 / 40.0 / m as f64;
                let g = response(&h, f);
                assert!((20.0 * g.log10()).abs() < 1e-3, "m={m} f={f} g={g}");
            }
            // stopband from 0.5 fs up to the internal Nyquist: below −95 dB
            for k in 0..=200 {
                let f = (0.5 + (0.5 * m as f64 - 0.5) * k as f64 / 200.0) / m as f64;
                let g = response(&h, f);
                assert!(
                    20.0 * g.log10() < -95.0,
                    "m={m} f={f} g={}",
                    20.0 * g.log10()
                );
            }
        }
    }

    #[test]
    fn decimator_equals_the_direct_convolution() {
        for m in [1usize, 2, 4] {
            let len = m * DOWN_TAPS_PER_PHASE + 1;
            let h = kaiser_lowpass(len, 0.45 / m as f64, ATTENUATION_DB, 1.0);
            let mut dec = Decimator::new(m);
            let signal = |n: usize, c: usize| ((n * 7 + c * 13) % 17) as f64 - 8.0 + 0.1 * c as f64;
            let total = 3 * len;
            for n in 0..total {
                dec.push([signal(n, 0), signal(n, 1), signal(n, 2), signal(n, 3)]);
            }
            let full = dec.output();
            let only_p = dec.output_masked([false, false, false, true]);
            for (c, got) in full.iter().enumerate() {
                let want = if m == 1 {
                    signal(total - 1 - len / 2, c)
                } else {
                    (0..len)
                        .map(|k| h[k] * signal(total - 1 - k, c))
                        .sum::<f64>()
                };
                assert!((got - want).abs() < 1e-12, "m={m} c={c}: {got} vs {want}");
            }
            assert_eq!(
                only_p[3], full[3],
                "one channel equals the same channel of all four"
            );
            assert_eq!(only_p[0], 0.0);
        }
    }

    #[test]
    fn upsampler_interpolates_a_sine_with_its_stated_delay() {
        for ratio in [2usize, 4, 8, 32] {
            let mut up = Upsampler::new(ratio);
            let f = 0.05; // cycles per host sample
            let mut out = vec![0.0; ratio];
            let delay = (UP_TAPS_PER_PHASE / 2) as f64;
            let mut worst: f64 = 0.0;
            for n in 0..400 {
                up.push((2.0 * std::f64::consts::PI * f * n as f64).sin(), &mut out);
                if n > 100 {
                    for (j, v) in out.iter().enumerate() {
                        let t = n as f64 + j as f64 / ratio as f64 - delay;
                        let want = (2.0 * std::f64::consts::PI * f * t).sin();
                        worst = worst.max((v - want).abs());
                    }
                }
            }
            assert!(
                worst < 1e-4,
                "ratio {ratio}: worst interpolation error {worst}"
            );
        }
    }

    /// At ratio 2 the upsampler runs as a half-band filter (the host-sample phase a scaled
    /// delay, the odd phase one dot product); its outputs are the full polyphase kernel's to
    /// rounding, portable and fused, on noise (a wrong centre, an odd tap off by one or a
    /// phase swapped would differ by the signal itself).
    #[test]
    fn the_half_band_upsampler_is_the_polyphase_one() {
        let mut up = Upsampler::new(2);
        let hb = up.half_band.clone().expect("ratio 2 is half-band");
        #[cfg(target_arch = "x86_64")]
        let fused = is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma");
        #[cfg(not(target_arch = "x86_64"))]
        let fused = false;
        let mut worst: f64 = 0.0;
        for n in 0..300 {
            let x = (((n * 7919) % 1000) as f64 - 499.5) * 1.37e-3;
            let mut out = [0.0; 2];
            up.push(x, &mut out);
            let window = &up.history[up.pos..up.pos + UP_WINDOW];
            let mut full = [0.0; 2];
            up_kernel::<2, false>(&up.coeffs, window, &mut full);
            let scale: f64 = up.coeffs.iter().map(|h| h.abs()).sum::<f64>() * 0.5;
            for j in 0..2 {
                worst = worst.max((out[j] - full[j]).abs() / scale);
            }
            if fused {
                let odd = dot::<true>(&hb.odd, &window[..UP_TAPS_PER_PHASE]);
                worst = worst.max((odd - full[1]).abs() / scale);
            }
        }
        assert!(worst < 1e-14, "{worst:e}");
        assert!(Upsampler::new(4).half_band.is_none());
    }

    /// The AVX2 kernels are the generic fused ones written out: equal bit for bit (a wrong
    /// reduction order or an off-by-one coefficient offset would differ).
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn avx2_kernels_equal_the_generic_fused_ones_bit_for_bit() {
        if !(is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma")) {
            return; // nothing to compare on this CPU
        }
        #[target_feature(enable = "avx2,fma")]
        fn compare() {
            let noise = |n: usize, seed: usize| -> Vec<f64> {
                (0..n)
                    .map(|k| (((k * 7919 + seed * 104_729) % 1000) as f64 - 499.5) * 1.37e-3)
                    .collect()
            };
            let up = Upsampler::new(4);
            let window = noise(UP_WINDOW, 1);
            let (mut a, mut b) = ([0.0; 4], [0.0; 4]);
            up_kernel::<4, true>(&up.coeffs, &window, &mut a);
            avx2::up_kernel_4(&up.coeffs, &window, &mut b);
            assert_eq!(a.map(f64::to_bits), b.map(f64::to_bits));
            for factor in [2, 4] {
                let dec = Decimator::new(factor);
                let window = noise(dec.len, factor);
                let (a, b) = (
                    dot::<true>(&dec.taps, &window),
                    avx2::dot(&dec.taps, &window),
                );
                assert_eq!(a.to_bits(), b.to_bits(), "factor {factor}");
                assert!(a != 0.0);
            }
        }
        // SAFETY: AVX2 and FMA were detected above.
        unsafe { compare() };
    }
}
