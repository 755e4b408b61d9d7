//! The audio-callback side of `voicecoil play`: the whole input decoded beforehand, one
//! `Processor`, controls read from atomics. `fill` never allocates, locks or does I/O.

use std::sync::Arc;

use crate::engine::compensate::Compensator;
use crate::engine::protect::Protector;
use crate::engine::{Frame, Processor};
use crate::model::{Effect, Strengths};

use super::controls::LiveControls;

/// Largest block the callback processes at once (longer callbacks loop).
pub const MAX_CHUNK: usize = 1024;

/// State owned by the audio callback.
pub struct LiveEngine {
    processor: Processor,
    input: Vec<f32>,
    pos: usize,
    frame_cap: usize,
    controls: Arc<LiveControls>,
    applied_drive: f64,
    applied: Strengths,
    frames: Vec<Frame>,
    /// The compensation (`play --compensate`) and the protection stage (`play --protect`),
    /// in that order between the drive and the speaker, and the drive (V) before, between and
    /// after them, a chunk each.
    compensator: Option<Compensator>,
    protector: Option<Protector>,
    volts: Vec<f32>,
    compensated: Vec<f32>,
    protected: Vec<f32>,
    /// Digital output per pascal.
    pub output_per_pa: f64,
}

impl LiveEngine {
    /// `input`: samples in input units (volts for a stimulus at drive 1); `frame_cap`: stop
    /// after this many frames; `stages`: a compensation and a protection stage between the
    /// drive and the speaker (the drive gain is then applied before them, since they work in
    /// volts). Allocates (call before the stream starts).
    pub fn new(
        processor: Processor,
        input: Vec<f32>,
        frame_cap: usize,
        controls: Arc<LiveControls>,
        output_per_pa: f64,
        stages: (Option<Compensator>, Option<Protector>),
    ) -> LiveEngine {
        let (compensator, protector) = stages;
        let mut e = LiveEngine {
            processor,
            input,
            pos: 0,
            frame_cap,
            applied_drive: controls.drive(),
            applied: controls.strengths(),
            controls,
            frames: vec![Frame::default(); MAX_CHUNK],
            compensator,
            protector,
            volts: vec![0.0; MAX_CHUNK],
            compensated: vec![0.0; MAX_CHUNK],
            protected: vec![0.0; MAX_CHUNK],
            output_per_pa,
        };
        let gain = if e.in_volts() { 1.0 } else { e.applied_drive };
        e.processor.set_drive_gain(gain);
        e.processor.set_strengths(e.applied);
        e.processor.snap_controls();
        e
    }

    /// Whether a stage needs the drive in volts before the processor.
    fn in_volts(&self) -> bool {
        self.protector.is_some() || self.compensator.is_some()
    }

    /// The processor's meters.
    pub fn meters(&self) -> Arc<crate::engine::Meters> {
        self.processor.meters()
    }

    fn apply_controls(&mut self) {
        let d = self.controls.drive();
        if d != self.applied_drive {
            if !self.in_volts() {
                self.processor.set_drive_gain(d);
            }
            self.applied_drive = d;
        }
        if let Some(p) = &mut self.protector {
            p.set_enabled(self.controls.protect_on());
        }
        if let Some(c) = &mut self.compensator {
            c.set_enabled(self.controls.compensate_on());
        }
        let s = self.controls.strengths();
        for e in Effect::ALL {
            if s.get(e) != self.applied.get(e) {
                self.processor.set_strength(e, s.get(e));
            }
        }
        self.applied = s;
    }

    /// Fills an interleaved buffer of `channels` channels with the pressure (the same on every
    /// channel), silence after the input or the cap. Never allocates.
    pub fn fill(&mut self, out: &mut [f32], channels: usize) {
        let channels = channels.max(1);
        self.apply_controls();
        let end = self.input.len().min(self.frame_cap);
        let mut written = 0;
        let frames_total = out.len() / channels;
        while written < frames_total {
            let n = (frames_total - written)
                .min(MAX_CHUNK)
                .min(end.saturating_sub(self.pos));
            if n == 0 {
                break;
            }
            let input = &self.input[self.pos..self.pos + n];
            if self.in_volts() {
                // The drive in volts (a drive change steps at a block edge), compensated, then
                // protected.
                let d = self.applied_drive as f32;
                for (v, u) in self.volts[..n].iter_mut().zip(input) {
                    *v = u * d;
                }
                let mut drive = &self.volts[..n];
                if let Some(c) = &mut self.compensator {
                    c.process(drive, &mut self.compensated[..n]);
                    self.controls
                        .compensate_limited
                        .store(c.limited_samples(), std::sync::atomic::Ordering::Relaxed);
                    drive = &self.compensated[..n];
                }
                if let Some(p) = &mut self.protector {
                    p.process(drive, &mut self.protected[..n]);
                    self.controls.set_protect_gain(p.gain());
                    drive = &self.protected[..n];
                }
                self.processor.process(drive, &mut self.frames[..n]);
            } else {
                self.processor.process(input, &mut self.frames[..n]);
            }
            for k in 0..n {
                let y = (self.frames[k].pressure * self.output_per_pa).clamp(-1.0, 1.0) as f32;
                let base = (written + k) * channels;
                out[base..base + channels].fill(y);
            }
            self.pos += n;
            written += n;
        }
        out[written * channels..].fill(0.0);
        self.controls
            .frames_done
            .store(self.pos as u64, std::sync::atomic::Ordering::Relaxed);
        if self.pos >= end {
            self.controls
                .finished
                .store(true, std::sync::atomic::Ordering::Relaxed);
        }
    }
}
