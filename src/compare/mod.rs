//! Model vs measurement on plain signals: per-channel nuisance parameters
//! (delay, gain), normalised RMS error overall, by band, by level segment and
//! over time, a noise-floor estimate, and spectral components where the
//! stimulus is a sine or a two-tone.
//!
//! Everything here works on `f64` slices at one sample rate; the CLI
//! (`voicecoil compare`) feeds it with a bundle and the engine's prediction.

pub(crate) mod align;
pub(crate) mod components;
pub mod distortion;
pub mod distortion_csv;
pub(crate) mod fft;
pub(crate) mod metrics;
pub(crate) mod noise;
pub mod report;
pub mod run;
pub(crate) mod segments;
pub(crate) mod summary;

use serde::Serialize;

pub use align::Nuisance;
pub(crate) use align::NuisanceOptions;
pub(crate) use metrics::{nrmse_db, ratio_db, rms};
pub(crate) use segments::{segment, SegmentOptions, Segmentation};

/// Options of a channel comparison.
#[derive(Clone, Copy, Debug)]
pub struct CompareOptions {
    /// Nuisance parameters to estimate.
    pub(crate) nuisance: NuisanceOptions,
    /// Bands per octave for the band errors (default 3).
    pub(crate) bands_per_octave: u32,
    /// Lowest band centre, Hz (default 20).
    pub(crate) f_lo_hz: f64,
    /// Window of the error over time, s (default 0.1).
    pub(crate) time_window_s: f64,
}

impl Default for CompareOptions {
    fn default() -> Self {
        Self {
            nuisance: NuisanceOptions::default(),
            bands_per_octave: 3,
            f_lo_hz: 20.0,
            time_window_s: 0.1,
        }
    }
}

/// Components of one tonal segment.
#[derive(Clone, Debug, Serialize)]
pub(crate) struct SegmentComponents {
    /// Index into the segment list.
    pub(crate) segment: usize,
    /// The detected stimulus.
    pub(crate) kind: components::ToneKind,
    /// The components.
    pub(crate) components: Vec<components::Component>,
}

/// The comparison of one channel.
#[derive(Clone, Debug, Serialize)]
pub struct ChannelReport {
    /// Quantity ("current", "displacement", …).
    pub quantity: String,
    /// SI unit.
    pub(crate) unit: String,
    /// Estimated delay and gain (applied to the prediction before the errors).
    pub nuisance: Nuisance,
    /// RMS of the measured channel, SI.
    pub(crate) measured_rms: f64,
    /// Normalised RMS error over the whole recording, dB.
    pub error_db: f64,
    /// Normalised RMS error before nuisance correction, dB.
    pub error_raw_db: f64,
    /// Noise floor re the measured RMS, dB (what error is explainable by noise).
    pub noise_floor_db: Option<f64>,
    /// Error by fractional-octave band.
    pub(crate) bands: Vec<metrics::BandError>,
    /// Error by level segment.
    pub(crate) segments: Vec<metrics::SegmentError>,
    /// Error over time.
    pub(crate) time: Vec<metrics::TimeError>,
    /// Components of tonal segments.
    pub(crate) components: Vec<SegmentComponents>,
}

/// One channel to compare: measured and predicted samples of one quantity.
#[derive(Clone, Copy, Debug)]
pub(crate) struct ChannelInput<'a> {
    /// Quantity ("current", "displacement", …).
    pub(crate) quantity: &'a str,
    /// SI unit.
    pub(crate) unit: &'a str,
    /// Measured samples, SI.
    pub(crate) measured: &'a [f64],
    /// Predicted samples, SI.
    pub(crate) predicted: &'a [f64],
}

/// Compare one channel. `segmentation` comes from the voltage (see
/// [`segments::segment`]); `voltage` is used to detect tonal segments.
pub(crate) fn compare_channel(
    channel: ChannelInput<'_>,
    voltage: &[f64],
    sample_rate_hz: f64,
    segmentation: &Segmentation,
    opts: &CompareOptions,
) -> ChannelReport {
    let ChannelInput {
        quantity,
        unit,
        measured,
        predicted,
    } = channel;
    let n = measured.len().min(predicted.len());
    let (measured, predicted) = (&measured[..n], &predicted[..n]);
    let nuisance = align::estimate(measured, predicted, sample_rate_hz, &opts.nuisance);
    let aligned = nuisance.apply(predicted, sample_rate_hz);
    let residual: Vec<f64> = measured.iter().zip(&aligned).map(|(m, p)| m - p).collect();
    let measured_rms = rms(measured);
    let noise_floor_db = noise::noise_rms_from_silences(measured, &segmentation.silences)
        .map(|nr| ratio_db(nr, measured_rms));
    let mut comps = Vec::new();
    for (i, seg) in segmentation.segments.iter().enumerate() {
        // Steady state: the second half of the segment.
        let s = seg.span.start + seg.span.len() / 2..seg.span.end.min(n);
        if s.len() < 256 || s.end > voltage.len() {
            continue;
        }
        if let Some(kind) = components::detect_tones(&voltage[s.clone()], sample_rate_hz) {
            comps.push(SegmentComponents {
                segment: i,
                kind,
                components: components::components(
                    &measured[s.clone()],
                    &aligned[s],
                    sample_rate_hz,
                    kind,
                ),
            });
        }
    }
    ChannelReport {
        quantity: quantity.to_string(),
        unit: unit.to_string(),
        nuisance,
        measured_rms,
        error_db: nrmse_db(measured, &aligned),
        error_raw_db: nrmse_db(measured, predicted),
        noise_floor_db,
        bands: metrics::band_errors(
            measured,
            &residual,
            sample_rate_hz,
            opts.bands_per_octave,
            opts.f_lo_hz,
        ),
        segments: metrics::segment_errors(
            measured,
            &residual,
            sample_rate_hz,
            &segmentation.segments,
        ),
        time: metrics::time_errors(measured, &residual, sample_rate_hz, opts.time_window_s),
        components: comps,
    }
}
