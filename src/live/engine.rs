//! The audio-callback side of `voicecoil play`: the whole input decoded beforehand, one
//! `Processor`, controls read from atomics. `fill` never allocates, locks or does I/O.

use std::sync::Arc;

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
    /// The protection stage (`play --protect`), and its drive in and out (V), a chunk each.
    protector: Option<Protector>,
    volts: Vec<f32>,
    protected: Vec<f32>,
    /// Digital output per pascal.
    pub output_per_pa: f64,
}

impl LiveEngine {
    /// `input`: samples in input units (volts for a stimulus at drive 1); `frame_cap`: stop
    /// after this many frames; `protector`: a protection stage between the drive and the
    /// speaker (the drive gain is then applied before it, since it predicts in volts).
    /// Allocates (call before the stream starts).
    pub fn new(
        processor: Processor,
        input: Vec<f32>,
        frame_cap: usize,
        controls: Arc<LiveControls>,
        output_per_pa: f64,
        protector: Option<Protector>,
    ) -> LiveEngine {
        let mut e = LiveEngine {
            processor,
            input,
            pos: 0,
            frame_cap,
            applied_drive: controls.drive(),
            applied: controls.strengths(),
            controls,
            frames: vec![Frame::default(); MAX_CHUNK],
            protector,
            volts: vec![0.0; MAX_CHUNK],
            protected: vec![0.0; MAX_CHUNK],
            output_per_pa,
        };
        let gain = if e.protector.is_some() {
            1.0
        } else {
            e.applied_drive
        };
        e.processor.set_drive_gain(gain);
        e.processor.set_strengths(e.applied);
        e.processor.snap_controls();
        e
    }

    /// The processor's meters.
    pub fn meters(&self) -> Arc<crate::engine::Meters> {
        self.processor.meters()
    }

    fn apply_controls(&mut self) {
        let d = self.controls.drive();
        if d != self.applied_drive {
            if self.protector.is_none() {
                self.processor.set_drive_gain(d);
            }
            self.applied_drive = d;
        }
        if let Some(p) = &mut self.protector {
            p.set_enabled(self.controls.protect_on());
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
            match &mut self.protector {
                Some(p) => {
                    // The drive in volts (a drive change steps at a block edge), protected.
                    let d = self.applied_drive as f32;
                    for (v, u) in self.volts[..n].iter_mut().zip(input) {
                        *v = u * d;
                    }
                    p.process(&self.volts[..n], &mut self.protected[..n]);
                    self.controls.set_protect_gain(p.gain());
                    self.processor
                        .process(&self.protected[..n], &mut self.frames[..n]);
                }
                None => self.processor.process(input, &mut self.frames[..n]),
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
