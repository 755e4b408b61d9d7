//! Where a fit may work on less than the whole recording, and with a cheaper
//! engine configuration, without changing its result.
//!
//! - An excerpt is a prefix of the recording (simulation is causal, so the
//!   prefix's samples are exactly those of the whole run). It is long enough
//!   when it holds `min_samples` of the mask and reaches the excursion range
//!   of the whole mask (both signs, to `coverage` of the peak), so that the
//!   curves see every part of their range.
//! - The iteration configuration (e.g. `Oversampling::Factor(1)`) is used
//!   for the last, whole-data iterations only when its output differs from
//!   the default configuration's by at least 10 dB less than the noise floor
//!   (−80 dB when the noise cannot be estimated).

use crate::compare::{self, ratio_db};
use crate::engine::Frame;
use crate::measurement::recording::{Mask, Recording};

/// Assumed noise floor when the recording has no silence to estimate it from, dB.
pub const DEFAULT_FLOOR_DB: f64 = -80.0;

/// Margin below the noise floor that the cheap configuration's own error must keep, dB.
pub const CHEAP_MARGIN_DB: f64 = 10.0;

/// End (exclusive sample index) of the shortest prefix that holds at least
/// `min_samples` of `mask` and in which `excursion_m` reaches `coverage`
/// (0…1) of both its extremes over the mask. `excursion_m` may be empty (no
/// coverage condition). Returns `n` when no shorter prefix qualifies.
pub fn prefix_end(mask: &Mask, min_samples: usize, excursion_m: &[f64], coverage: f64) -> usize {
    let n = mask.indices.last().map_or(0, |i| i + 1);
    if mask.len() <= min_samples {
        return n;
    }
    let by_count = mask.indices[min_samples.max(1) - 1] + 1;
    if excursion_m.is_empty() {
        return by_count;
    }
    let (mut lo, mut hi) = (0.0f64, 0.0f64);
    for &i in &mask.indices {
        if let Some(x) = excursion_m.get(i) {
            lo = lo.min(*x);
            hi = hi.max(*x);
        }
    }
    let (lo_t, hi_t) = (coverage * lo, coverage * hi);
    let (mut got_lo, mut got_hi) = (lo_t >= 0.0, hi_t <= 0.0);
    let mut by_range = n;
    for &i in &mask.indices {
        let x = excursion_m.get(i).copied().unwrap_or(0.0);
        got_lo |= x <= lo_t;
        got_hi |= x >= hi_t;
        if got_lo && got_hi {
            by_range = i + 1;
            break;
        }
    }
    by_count.max(by_range).min(n)
}

/// Noise floor of each channel of `rec` re its RMS (dB), from the silences of
/// the voltage; `None` per channel when not estimable.
pub fn noise_floors_db(rec: &Recording) -> Vec<Option<f64>> {
    let seg = compare::segment(
        &rec.voltage,
        rec.sample_rate_hz,
        &compare::SegmentOptions::default(),
    );
    rec.channels
        .iter()
        .map(|(_, d)| {
            compare::noise::noise_rms_from_silences(d, &seg.silences)
                .map(|n| ratio_db(n, compare::rms(d)))
        })
        .collect()
}

/// True when two simulations of the same model (`cheap`, `reference`) agree on
/// every channel of `rec` (over `mask`) to [`CHEAP_MARGIN_DB`] below its floor.
pub fn cheap_is_accurate(
    rec: &Recording,
    mask: &Mask,
    cheap: &[Frame],
    reference: &[Frame],
    floors_db: &[Option<f64>],
) -> bool {
    rec.channels.iter().zip(floors_db).all(|((c, _), floor)| {
        let (mut e, mut s) = (0.0, 0.0);
        for &i in &mask.indices {
            let (a, b) = (c.of(&cheap[i]), c.of(&reference[i]));
            e += (a - b) * (a - b);
            s += b * b;
        }
        let floor = floor
            .unwrap_or(DEFAULT_FLOOR_DB)
            .min(DEFAULT_FLOOR_DB + 20.0);
        e.is_finite() && ratio_db(e.sqrt(), s.sqrt()) <= floor - CHEAP_MARGIN_DB
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn prefix_needs_the_count_and_both_extremes() {
        let mask = Mask::all(1000, 0);
        // Excursion: small until 600, its negative peak at 700, positive at 300.
        let mut x = vec![0.1; 1000];
        x[300] = 1.0;
        x[700] = -1.0;
        assert_eq!(prefix_end(&mask, 100, &[], 0.9), 100);
        assert_eq!(prefix_end(&mask, 100, &x, 0.9), 701);
        assert_eq!(prefix_end(&mask, 800, &x, 0.9), 800);
        assert_eq!(prefix_end(&mask, 2000, &x, 0.9), 1000);
        // Only the positive side is ever reached: the negative condition is void.
        let y: Vec<f64> = (0..1000)
            .map(|i| if i == 400 { 2.0 } else { 0.5 })
            .collect();
        assert_eq!(prefix_end(&mask, 10, &y, 0.9), 401);
    }
}
