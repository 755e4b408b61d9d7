//! Controls shared between the terminal (main thread) and the audio callback: plain atomics,
//! no locks, no allocation on either side.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use crate::model::{Effect, Strengths};

/// What the keys change and what the callback reports back.
pub struct LiveControls {
    drive_bits: AtomicU64,
    enabled: [AtomicBool; Effect::ALL.len()],
    /// Frames rendered so far (written by the callback).
    pub frames_done: AtomicU64,
    /// The callback reached the end of the input or the frame cap.
    pub finished: AtomicBool,
    /// Whether the protection stage (if `play --protect` made one) is on.
    protect_on: AtomicBool,
    /// The protection's gain on the last sample sent out (written by the callback).
    protect_gain_bits: AtomicU64,
    /// Whether the compensation (if `play --compensate` made one) is on.
    compensate_on: AtomicBool,
    /// Samples on which the compensation gave way so far (written by the callback).
    pub compensate_limited: AtomicU64,
}

impl LiveControls {
    /// Controls at `drive` (V per input unit) with `strengths` (> 0 = on).
    pub fn new(drive: f64, strengths: Strengths) -> LiveControls {
        LiveControls {
            drive_bits: AtomicU64::new(drive.to_bits()),
            enabled: std::array::from_fn(|k| AtomicBool::new(strengths.get(Effect::ALL[k]) > 0.0)),
            frames_done: AtomicU64::new(0),
            finished: AtomicBool::new(false),
            protect_on: AtomicBool::new(true),
            protect_gain_bits: AtomicU64::new(1f64.to_bits()),
            compensate_on: AtomicBool::new(true),
            compensate_limited: AtomicU64::new(0),
        }
    }

    /// Drive gain (V per input unit).
    pub fn drive(&self) -> f64 {
        f64::from_bits(self.drive_bits.load(Ordering::Relaxed))
    }

    /// Sets the drive gain (V per input unit).
    pub fn set_drive(&self, drive: f64) {
        if drive.is_finite() {
            self.drive_bits.store(drive.to_bits(), Ordering::Relaxed);
        }
    }

    /// Whether `effect` is on.
    pub fn enabled(&self, effect: Effect) -> bool {
        self.enabled[effect.index()].load(Ordering::Relaxed)
    }

    /// Flips `effect`.
    pub fn toggle(&self, effect: Effect) {
        self.enabled[effect.index()].fetch_xor(true, Ordering::Relaxed);
    }

    /// Whether the protection is on.
    pub fn protect_on(&self) -> bool {
        self.protect_on.load(Ordering::Relaxed)
    }

    /// Flips the protection.
    pub fn toggle_protect(&self) {
        self.protect_on.fetch_xor(true, Ordering::Relaxed);
    }

    /// Whether the compensation is on.
    pub fn compensate_on(&self) -> bool {
        self.compensate_on.load(Ordering::Relaxed)
    }

    /// Flips the compensation.
    pub fn toggle_compensate(&self) {
        self.compensate_on.fetch_xor(true, Ordering::Relaxed);
    }

    /// The protection's last gain (0 … 1).
    pub fn protect_gain(&self) -> f64 {
        f64::from_bits(self.protect_gain_bits.load(Ordering::Relaxed))
    }

    /// Publishes the protection's gain (the callback).
    pub fn set_protect_gain(&self, gain: f64) {
        self.protect_gain_bits
            .store(gain.to_bits(), Ordering::Relaxed);
    }

    /// Every strength (1 = on, 0 = off) as the callback should apply them.
    pub fn strengths(&self) -> Strengths {
        let mut s = Strengths::none();
        for e in Effect::ALL {
            if self.enabled(e) {
                s.set(e, 1.0);
            }
        }
        s
    }
}
