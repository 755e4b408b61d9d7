//! Meters the audio thread publishes for the editor: plain relaxed atomics, written once per
//! `process` call, read by the GUI thread at its own pace. Lock-free, allocation-free.

use atomic_float::AtomicF32;
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::sync::{Arc, Mutex, Weak};
use voicecoil::engine::Meters;

use crate::channel::ProtectionReading;

/// How long a protection meter holds a reading at least (ms; at most twice this): longer than
/// an editor's refresh, so that the deepest gain reduction of a short dip is seen.
pub const PROTECTION_HOLD_MS: f64 = 100.0;

/// The deepest gain reduction the meter shows (dB): a gain of 0 reads as this.
pub const PROTECTION_REDUCTION_MAX_DB: f64 = 120.0;

/// The editor's view of the engine (the worst channel of the active driver).
#[derive(Default)]
pub struct UiMeters {
    /// Peak |excursion| over the last block window (mm).
    pub peak_excursion_mm: AtomicF32,
    /// DC (mean) excursion (mm), the largest in magnitude over the channels.
    pub dc_excursion_mm: AtomicF32,
    /// Voice-coil temperature rise (K).
    pub temperature_rise_k: AtomicF32,
    /// RMS current (A).
    pub rms_current_a: AtomicF32,
    /// The coil left the range where the preset's curves are defined by data.
    pub out_of_range: AtomicBool,
    /// Divergent states reset to rest since activation (all channels).
    pub divergence_count: AtomicU32,
    /// The active preset's stated Xmax (mm), NaN if it states none.
    pub xmax_mm: AtomicF32,
    /// Real-time engine swaps whose set the builder thread delivered after the swap was due
    /// (landed later than `swap::SWAP_DELAY_MS` after their change; 0 = every swap landed at
    /// its deterministic sample). Since activation.
    pub late_swaps: AtomicU32,
    /// Samples on which the compensation gave way to the amplifier or the motor (the most of
    /// the channels, since the engine set was built or reset).
    pub compensation_limited: AtomicU32,
    /// The protection's deepest gain reduction (dB, 0 … [`PROTECTION_REDUCTION_MAX_DB`]),
    /// the worst channel, held for [`PROTECTION_HOLD_MS`] … twice that. 0 while it is off.
    pub protection_reduction_db: AtomicF32,
    /// The protection's largest predicted |x| / excursion limit (≥ 0), held likewise.
    pub protection_excursion_ratio: AtomicF32,
    /// The protection's largest predicted coil temperature rise / its limit (≥ 0; 0 without
    /// a thermal limit), held likewise.
    pub protection_temperature_ratio: AtomicF32,
}

/// The meters of every instance alive in this process (weak: an instance owns its meters).
/// Only the main thread touches it (instance creation, inspection), never the audio thread.
static LIVE: Mutex<Vec<Weak<UiMeters>>> = Mutex::new(Vec::new());

/// New meters, registered for [`live_meters`]. Main thread (allocates, locks).
pub fn new_registered() -> Arc<UiMeters> {
    let m = Arc::new(UiMeters::default());
    if let Ok(mut live) = LIVE.lock() {
        live.retain(|w| w.strong_count() > 0);
        live.push(Arc::downgrade(&m));
    }
    m
}

/// The meters of the instances alive in this process, oldest first: for a host that links
/// the plugin crate (the in-process host tests read them). Main thread.
pub fn live_meters() -> Vec<Arc<UiMeters>> {
    LIVE.lock()
        .map(|live| live.iter().filter_map(Weak::upgrade).collect())
        .unwrap_or_default()
}

impl UiMeters {
    /// Publishes the worst of `channels`' engine meters. Never allocates.
    pub fn publish<'a>(
        &self,
        channels: impl Iterator<Item = &'a Meters>,
        xmax_mm: f32,
        late_swaps: u32,
    ) {
        let (mut peak, mut dc, mut temp, mut rms) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
        let (mut oor, mut div) = (false, 0u32);
        for m in channels {
            peak = peak.max(m.peak_excursion_m());
            if m.dc_excursion_m().abs() > dc.abs() {
                dc = m.dc_excursion_m();
            }
            temp = temp.max(m.temperature_rise_k());
            rms = rms.max(m.rms_current_a());
            oor |= m.out_of_range();
            div = div.saturating_add(m.divergence_count());
        }
        let r = Ordering::Relaxed;
        self.peak_excursion_mm.store((peak * 1e3) as f32, r);
        self.dc_excursion_mm.store((dc * 1e3) as f32, r);
        self.temperature_rise_k.store(temp as f32, r);
        self.rms_current_a.store(rms as f32, r);
        self.out_of_range.store(oor, r);
        self.divergence_count.store(div, r);
        self.xmax_mm.store(xmax_mm, r);
        self.late_swaps.store(late_swaps, r);
    }

    /// Publishes the compensation's count of samples that gave way. Never allocates.
    pub fn publish_compensation(&self, limited_samples: u64) {
        self.compensation_limited.store(
            limited_samples.min(u64::from(u32::MAX)) as u32,
            Ordering::Relaxed,
        );
    }
}

/// The audio thread's hold of the protection meters: a reading is shown for at least
/// [`PROTECTION_HOLD_MS`] (the worse of the present window and the one before it).
#[derive(Clone, Copy, Debug, Default)]
pub struct ProtectionHold {
    current: ProtectionReading,
    previous: ProtectionReading,
    /// Samples in the present window.
    age: usize,
}

impl ProtectionHold {
    /// Takes the reading of `samples` host samples at `sample_rate_hz` and publishes the held
    /// values into `meters`. Audio thread; never allocates.
    pub fn publish(
        &mut self,
        meters: &UiMeters,
        reading: ProtectionReading,
        samples: usize,
        sample_rate_hz: f64,
    ) {
        let window = (PROTECTION_HOLD_MS * 1e-3 * sample_rate_hz) as usize;
        if self.age >= window {
            self.previous = self.current;
            self.current = reading;
            self.age = 0;
        } else {
            self.current = self.current.worst(reading);
        }
        self.age += samples;
        let held = self.current.worst(self.previous);
        let reduction_db =
            (-20.0 * held.gain_min.max(0.0).log10()).clamp(0.0, PROTECTION_REDUCTION_MAX_DB);
        let finite = |v: f64| {
            if v.is_finite() {
                v.max(0.0) as f32
            } else {
                0.0
            }
        };
        let r = Ordering::Relaxed;
        meters
            .protection_reduction_db
            .store(finite(reduction_db), r);
        meters
            .protection_excursion_ratio
            .store(finite(held.excursion_ratio), r);
        meters
            .protection_temperature_ratio
            .store(finite(held.temperature_ratio), r);
    }
}
