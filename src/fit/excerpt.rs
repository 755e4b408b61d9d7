//! Where a fit may work with a cheaper engine configuration without changing
//! its result.
//!
//! - The iteration configuration (e.g. `Oversampling::Factor(1)`) is used
//!   for the last, whole-data iterations only when its output differs from
//!   the default configuration's by at least 10 dB less than the noise floor
//!   (−80 dB when the noise cannot be estimated).

use crate::compare::{self, ratio_db};
use crate::engine::Frame;
use crate::measurement::recording::{Mask, Recording};

/// Assumed noise floor when the recording has no silence to estimate it from, dB.
pub(crate) const DEFAULT_FLOOR_DB: f64 = -80.0;

/// Margin below the noise floor that the cheap configuration's own error must keep, dB.
pub(crate) const CHEAP_MARGIN_DB: f64 = 10.0;

/// Noise floor of each channel of `rec` re its RMS (dB), from the silences of
/// the voltage; `None` per channel when not estimable.
pub(crate) fn noise_floors_db(rec: &Recording) -> Vec<Option<f64>> {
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
pub(crate) fn cheap_is_accurate(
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
