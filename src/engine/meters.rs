//! Lock-free meters for other threads: one writer (the audio thread, once per `process`
//! call), any number of readers, relaxed atomics, scalars only.
//!
//! - peak excursion: `max |x|` with a release of [`PEAK_RELEASE_S`];
//! - DC excursion: `x` through two cascaded one-pole low-passes of [`DC_TIME_CONSTANT_S`] each
//!   (ripple of a 20 Hz tone ≈ 0.2 % of its amplitude);
//! - coil temperature rise ΔT_v (K), instantaneous;
//! - RMS current: one-pole mean of `i²` over [`RMS_TIME_CONSTANT_S`], square-rooted;
//! - out of range: the coil has left some curve's data range since the last reset;
//! - divergence count: resets of a non-finite or absurd state since construction.

use atomic_float::AtomicF32;
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, Ordering};

/// Release time of the peak meter (s).
pub(crate) const PEAK_RELEASE_S: f64 = 3.0;
/// Time constant of each DC low-pass stage (s).
pub(crate) const DC_TIME_CONSTANT_S: f64 = 0.2;
/// Averaging time of the RMS current (s).
pub(crate) const RMS_TIME_CONSTANT_S: f64 = 0.3;

/// Meter values shared with other threads.
#[derive(Debug, Default)]
pub struct Meters {
    peak_excursion_m: AtomicF32,
    dc_excursion_m: AtomicF32,
    temperature_rise_k: AtomicF32,
    rms_current_a: AtomicF32,
    out_of_range: AtomicBool,
    out_of_range_samples: AtomicU64,
    divergence_count: AtomicU32,
}

impl Meters {
    /// Peak |x| with release (m).
    pub fn peak_excursion_m(&self) -> f64 {
        self.peak_excursion_m.load(Ordering::Relaxed) as f64
    }
    /// Low-passed x (m).
    pub fn dc_excursion_m(&self) -> f64 {
        self.dc_excursion_m.load(Ordering::Relaxed) as f64
    }
    /// Voice-coil temperature rise (K).
    pub fn temperature_rise_k(&self) -> f64 {
        self.temperature_rise_k.load(Ordering::Relaxed) as f64
    }
    /// RMS current (A).
    pub fn rms_current_a(&self) -> f64 {
        self.rms_current_a.load(Ordering::Relaxed) as f64
    }
    /// Whether the coil left a curve's data range since the last reset.
    pub fn out_of_range(&self) -> bool {
        self.out_of_range.load(Ordering::Relaxed)
    }
    /// Number of host samples with the coil outside a curve's data range since the last reset.
    pub fn out_of_range_samples(&self) -> u64 {
        self.out_of_range_samples.load(Ordering::Relaxed)
    }
    /// Number of divergent states reset to rest since construction.
    pub fn divergence_count(&self) -> u32 {
        self.divergence_count.load(Ordering::Relaxed)
    }
}

/// The writer's side: per-sample accumulators, published once per block.
#[derive(Clone, Debug)]
pub(crate) struct MeterState {
    peak_decay: f64,
    dc_coeff: f64,
    rms_coeff: f64,
    peak: f64,
    dc1: f64,
    dc2: f64,
    mean_sq: f64,
    temperature: f64,
    pub(crate) out_of_range_samples: u64,
    pub(crate) divergences: u32,
}

impl MeterState {
    pub(crate) fn new(sample_rate_hz: f64) -> MeterState {
        MeterState {
            peak_decay: (-1.0 / (PEAK_RELEASE_S * sample_rate_hz)).exp(),
            dc_coeff: 1.0 - (-1.0 / (DC_TIME_CONSTANT_S * sample_rate_hz)).exp(),
            rms_coeff: 1.0 - (-1.0 / (RMS_TIME_CONSTANT_S * sample_rate_hz)).exp(),
            peak: 0.0,
            dc1: 0.0,
            dc2: 0.0,
            mean_sq: 0.0,
            temperature: 0.0,
            out_of_range_samples: 0,
            divergences: 0,
        }
    }

    pub(crate) fn reset(&mut self) {
        let divergences = self.divergences;
        *self = MeterState {
            divergences,
            ..MeterState::new(1.0)
        }
        .with_coeffs(self);
    }

    fn with_coeffs(mut self, from: &MeterState) -> MeterState {
        self.peak_decay = from.peak_decay;
        self.dc_coeff = from.dc_coeff;
        self.rms_coeff = from.rms_coeff;
        self
    }

    #[inline]
    pub(crate) fn observe(&mut self, x_m: f64, i_a: f64, temperature_k: f64) {
        self.peak = (self.peak * self.peak_decay).max(x_m.abs());
        self.dc1 += self.dc_coeff * (x_m - self.dc1);
        self.dc2 += self.dc_coeff * (self.dc1 - self.dc2);
        self.mean_sq += self.rms_coeff * (i_a * i_a - self.mean_sq);
        self.temperature = temperature_k;
    }

    pub(crate) fn publish(&self, m: &Meters) {
        let r = Ordering::Relaxed;
        m.peak_excursion_m.store(self.peak as f32, r);
        m.dc_excursion_m.store(self.dc2 as f32, r);
        m.temperature_rise_k.store(self.temperature as f32, r);
        m.rms_current_a
            .store(self.mean_sq.max(0.0).sqrt() as f32, r);
        m.out_of_range.store(self.out_of_range_samples > 0, r);
        m.out_of_range_samples.store(self.out_of_range_samples, r);
        m.divergence_count.store(self.divergences, r);
    }
}
