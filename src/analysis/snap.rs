//! Stimulus frequencies on FFT bins: choose a block length that holds an integer number
//! of periods, snap the tones to its bins, and keep the measured intermodulation products
//! clear of every other low-order product (harmonics of either tone, mixed products).
//!
//! A product of the two tones is a pair `(a, b)`: frequency `a·f_high + b·f_low`, its bin
//! `a·k_high + b·k_low` folded onto `0..=N/2` (negative frequencies mirror, no aliasing is
//! assumed away: a fold is a fold). Its order is `|a| + |b|`.

/// Block and bin of a single tone.
#[derive(Clone, Debug, PartialEq)]
pub struct SingleTonePlan {
    /// Sample rate the plan is for, in Hz.
    pub(crate) sample_rate_hz: f64,
    /// Analysis block length N in samples (an integer number of periods).
    pub block_len: usize,
    /// FFT bin of the tone (= number of periods in the block).
    pub bin: usize,
    /// The snapped tone frequency `bin·fs/N`, in Hz.
    pub freq_hz: f64,
}

/// Block and bins of a two-tone stimulus.
#[derive(Clone, Debug, PartialEq)]
pub struct TwoTonePlan {
    /// Sample rate the plan is for, in Hz.
    pub(crate) sample_rate_hz: f64,
    /// Analysis block length N in samples.
    pub block_len: usize,
    /// FFT bin of the low tone.
    pub low_bin: usize,
    /// FFT bin of the high tone.
    pub high_bin: usize,
    /// Snapped low-tone frequency in Hz.
    pub low_hz: f64,
    /// Snapped high-tone frequency in Hz.
    pub high_hz: f64,
    /// Notes on what could not be kept clean (empty when every measured product is clean).
    pub warnings: Vec<String>,
}

/// Errors of planning: the request cannot be put on bins.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SnapError {
    /// A frequency is not in `(0, fs/2)`.
    #[error("{what} = {freq_hz} Hz is not in (0, {nyquist_hz}) Hz")]
    OutOfBand {
        what: &'static str,
        freq_hz: f64,
        nyquist_hz: f64,
    },
    /// The high tone must lie above the low tone.
    #[error("high tone {high_hz} Hz must be above the low tone {low_hz} Hz")]
    Order { low_hz: f64, high_hz: f64 },
}

fn check_band(what: &'static str, freq_hz: f64, fs: f64) -> Result<(), SnapError> {
    if !(freq_hz > 0.0 && freq_hz < fs / 2.0 && freq_hz.is_finite()) {
        return Err(SnapError::OutOfBand {
            what,
            freq_hz,
            nyquist_hz: fs / 2.0,
        });
    }
    Ok(())
}

/// Block length holding `ceil(min_block_s·f)` (at least 1) periods of `freq_hz`, and the
/// tone snapped onto it: `N = round(P·fs/f)`, `f' = P·fs/N` (relative error ≤ 1/(2N)).
pub fn plan_single_tone(
    sample_rate_hz: f64,
    freq_hz: f64,
    min_block_s: f64,
) -> Result<SingleTonePlan, SnapError> {
    check_band("tone frequency", freq_hz, sample_rate_hz)?;
    let periods = ((min_block_s * freq_hz).ceil() as usize).max(1);
    let block_len =
        ((periods as f64 * sample_rate_hz / freq_hz).round() as usize).max(2 * periods + 1);
    Ok(SingleTonePlan {
        sample_rate_hz,
        block_len,
        bin: periods,
        freq_hz: periods as f64 * sample_rate_hz / block_len as f64,
    })
}

/// Folds bin `k` of an N-point block onto `0..=N/2`.
pub(crate) fn fold(k: i64, block_len: usize) -> usize {
    let n = block_len as i64;
    let r = k.rem_euclid(n);
    (if r > n / 2 { n - r } else { r }) as usize
}

/// The products `(a, b)` that a two-tone analysis reads: the two tones and
/// `f_high ± m·f_low` for `m = 1..=imd_order−1` (so `imd_order = 3` covers d2 and d3).
pub(crate) fn measured_products(imd_order: usize) -> Vec<(i64, i64)> {
    let mut v = vec![(0, 1), (1, 0)];
    for m in 1..imd_order.max(2) as i64 {
        v.push((1, -m));
        v.push((1, m));
    }
    v
}

/// The measured products (see [`measured_products`]) that share their folded bin with
/// another product of order `≤ collision_order`, or with a harmonic of the low tone of any
/// order, for bins `k_low`, `k_high` in an N block.
pub fn collisions(
    k_low: usize,
    k_high: usize,
    block_len: usize,
    imd_order: usize,
    collision_order: usize,
) -> Vec<((i64, i64), (i64, i64))> {
    let (kl, kh) = (k_low as i64, k_high as i64);
    let m = collision_order as i64;
    let mut out = Vec::new();
    for c in measured_products(imd_order) {
        let target = fold(c.0 * kh + c.1 * kl, block_len);
        // Harmonics of the low tone of any order (a large low tone makes many): a measured
        // product other than the low tone itself must not sit on a multiple of k_low.
        if c != (0, 1) && target % k_low == 0 {
            out.push((c, (0, (target / k_low) as i64)));
        }
        for a in -m..=m {
            for b in -(m - a.abs())..=(m - a.abs()) {
                if (a, b) == c || (a, b) == (-c.0, -c.1) {
                    continue;
                }
                if fold(a * kh + b * kl, block_len) == target {
                    out.push((c, (a, b)));
                }
            }
        }
    }
    out
}

/// Plans a two-tone block: the low tone gets `P = ceil(min_block_s·f_low)` (≥ 2, so that
/// its harmonics do not cover every bin) periods, `N = round(P·fs/f_low)`; the high tone goes
/// to the nearest bin `k` such that no measured product (tones, `f_high ± m·f_low`,
/// `m < imd_order`) collides with any harmonic of the low tone or any other product of
/// order `≤ collision_order` (see [`collisions`]). Nearest first, searching up to ±`max(k_low, 8)` bins; if no
/// clean bin exists there, the nearest bin is kept and the collisions go to `warnings`.
pub fn plan_two_tone(
    sample_rate_hz: f64,
    low_hz: f64,
    high_hz: f64,
    min_block_s: f64,
    imd_order: usize,
    collision_order: usize,
) -> Result<TwoTonePlan, SnapError> {
    check_band("low tone frequency", low_hz, sample_rate_hz)?;
    check_band("high tone frequency", high_hz, sample_rate_hz)?;
    if high_hz <= low_hz {
        return Err(SnapError::Order { low_hz, high_hz });
    }
    let periods = ((min_block_s * low_hz).ceil() as usize).max(2);
    let block_len = (periods as f64 * sample_rate_hz / low_hz).round() as usize;
    let df = sample_rate_hz / block_len as f64;
    let k0 = ((high_hz / df).round() as usize).max(periods + 1);
    let reach = periods.max(8) as i64;
    let mut chosen = None;
    'search: for step in 0..=reach {
        for sign in [1i64, -1] {
            if step == 0 && sign < 0 {
                continue;
            }
            let k = k0 as i64 + sign * step;
            if k <= periods as i64 || k as usize >= block_len / 2 {
                continue;
            }
            if collisions(periods, k as usize, block_len, imd_order, collision_order).is_empty() {
                chosen = Some(k as usize);
                break 'search;
            }
        }
    }
    let mut warnings = Vec::new();
    let high_bin = match chosen {
        Some(k) => k,
        None => {
            let k = k0.min(block_len / 2 - 1);
            for (c, other) in collisions(periods, k, block_len, imd_order, collision_order) {
                warnings.push(format!(
                    "product {}·f_high{:+}·f_low shares bin with {}·f_high{:+}·f_low (f_low {:.3} Hz, f_high {:.3} Hz)",
                    c.0,
                    c.1,
                    other.0,
                    other.1,
                    periods as f64 * df,
                    k as f64 * df
                ));
            }
            k
        }
    };
    let top = high_bin + (imd_order.max(2) - 1) * periods;
    if top > block_len / 2 {
        warnings.push(format!(
            "sum tone f_high+{}·f_low = {:.1} Hz is above Nyquist {:.1} Hz",
            imd_order.max(2) - 1,
            top as f64 * df,
            sample_rate_hz / 2.0
        ));
    }
    Ok(TwoTonePlan {
        sample_rate_hz,
        block_len,
        low_bin: periods,
        high_bin,
        low_hz: periods as f64 * df,
        high_hz: high_bin as f64 * df,
        warnings,
    })
}
