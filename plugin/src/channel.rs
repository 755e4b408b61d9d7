//! One audio channel of one driver: the full model and, beside it, the same driver with every
//! effect off (the linear model), needed only for the isolated-distortion output and for level
//! matching. Both are built (allocating) off the audio thread; `process` never allocates.
//!
//! CPU: each processor computes only the signal the output uses (`Processor::set_outputs`),
//! and the linear model runs only while `dist_only` or `level_match` needs it. Switching
//! either on resets the linear model to rest and fades its contribution in over
//! [`LINEAR_FADE_MS`]; after [`LINEAR_SETTLE_MS`] the distortion output is full − linear as if
//! the linear model had always run (its start-from-rest transient has decayed). With both
//! off and no fade running, the output is exactly the full model's selected signal. Level
//! matching holds its gain at 1 for the linear model's first [`LINEAR_SETTLE_MS`], then
//! follows with its averaging time.
//! Every mode change (signal, dist_only, level_match) is a crossfade, never a jump.
//!
//! Compensation (`comp_on`): the drive goes through a [`Compensator`] (of the compensator's
//! model, which may differ from the speaker's) before the full model; its latency is always
//! in the path, so that switching it is a crossfade and never moves the output in time: off,
//! the drive only goes through a delay line of that latency (the compensator does not run);
//! switched on, the compensator starts from rest and fades in over 20 ms.
//!
//! Protection (`prot_on`): after the compensation, the drive goes through a [`Protector`] of
//! the speaker itself (the played model and strengths, not the compensator's) before the full
//! model, as `render --compensate --protect` does. Its look-ahead is in the path the same way:
//! off, a delay line of that length stands in and the protector only keeps the input's
//! history (`Protector::feed_bypassed`); switched on, its predictor starts from rest and the
//! gain fades in over `protect::BYPASS_FADE_MS`; switched off, it fades out and stops.
//!
//! The linear model is fed the plain drive delayed by both stages' latencies: `dist_only` then
//! plays what the compensation and the protection leave, sample-aligned.

use crate::ramp::Ramp;
use std::sync::Arc;
use voicecoil::engine::compensate::{CompensateSettings, Compensator};
use voicecoil::engine::protect::{ProtectSettings, Protector};
use voicecoil::engine::{
    process_pair, EngineError, Frame, Meters, Output, Processor, ProcessorConfig,
};
use voicecoil::model::{Effect, Speaker, Strengths};

use crate::params::{
    OutputSignal, CURRENT_FULL_SCALE_A, DISPLACEMENT_FULL_SCALE_M, PRESSURE_FULL_SCALE_PA,
};

/// Engine controls as the host automates them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Controls {
    /// Volts peak per digital full scale.
    pub drive_v: f64,
    /// Strength of every effect, 0..1, in `Effect::ALL` order.
    pub strengths: Strengths,
    /// Coil shift (m).
    pub coil_shift_m: f64,
    /// Whether the drive is compensated.
    pub compensate: bool,
    /// How much of each effect the compensation removes, 0..1.
    pub compensation: Strengths,
    /// The protection stage's switch, limits and release.
    pub protection: ProtectionControls,
}

/// The protection stage's controls that change while audio runs (its look-ahead, the
/// latency, is fixed per engine set: `swap::EngineKey::lookahead_ms`). Out-of-range values
/// are clamped by the stage (`ProtectSettings::clamped`), never refused.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ProtectionControls {
    /// Whether the drive is protected (a crossfade of `protect::BYPASS_FADE_MS`).
    pub on: bool,
    /// Largest allowed |x| (m).
    pub x_limit_m: f64,
    /// Largest allowed coil temperature rise (K); `f64::INFINITY`: no thermal limit.
    pub dt_limit_k: f64,
    /// Time constant with which the gain returns toward 1 (ms).
    pub release_ms: f64,
}

impl Default for ProtectionControls {
    /// Off, with `ProtectSettings::default()`'s limits and release.
    fn default() -> Self {
        let s = ProtectSettings::default();
        ProtectionControls {
            on: false,
            x_limit_m: s.x_limit_m,
            dt_limit_k: s.dt_limit_k,
            release_ms: s.release_ms,
        }
    }
}

/// What the protection did over the samples since it was last read
/// ([`ChannelEngine::take_protection`]); at rest (gain 1, ratios 0) while it does not run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ProtectionReading {
    /// The smallest gain sent out (0 … 1).
    pub gain_min: f64,
    /// The largest predicted |x| / limit (`Protector::excursion_ratio`, ≥ 0).
    pub excursion_ratio: f64,
    /// The largest predicted coil temperature rise / limit (`Protector::temperature_ratio`,
    /// ≥ 0; 0 without a thermal limit).
    pub temperature_ratio: f64,
}

impl Default for ProtectionReading {
    fn default() -> Self {
        ProtectionReading {
            gain_min: 1.0,
            excursion_ratio: 0.0,
            temperature_ratio: 0.0,
        }
    }
}

impl ProtectionReading {
    /// The worse of two readings (the deeper gain, the larger ratios).
    pub fn worst(self, other: ProtectionReading) -> ProtectionReading {
        ProtectionReading {
            gain_min: self.gain_min.min(other.gain_min),
            excursion_ratio: self.excursion_ratio.max(other.excursion_ratio),
            temperature_ratio: self.temperature_ratio.max(other.temperature_ratio),
        }
    }
}

/// How the output sample is formed from the model's frames.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OutputMode {
    pub signal: OutputSignal,
    /// Subtract the linear model's signal.
    pub distortion_only: bool,
    /// Scale to the linear model's RMS.
    pub level_match: bool,
}

/// Level-matching averaging time (s): long enough to be steady on music, short enough to follow
/// a drive change.
pub const LEVEL_MATCH_TIME_S: f64 = 0.3;
/// Level matching never changes the level by more than this factor (±24 dB).
pub const LEVEL_MATCH_MAX_GAIN: f64 = 16.0;
/// Crossfade time of an output-signal change (ms).
pub const SIGNAL_FADE_MS: f64 = 20.0;
/// Fade time of the linear model's contribution (distortion-only, level matching), in and
/// out (ms). Fading in, the linear model starts from rest at the fade's start.
pub const LINEAR_FADE_MS: f64 = 50.0;
/// Input fade-in of a model started from rest (ms): the linear model here, and a newly
/// swapped-in engine set (`swap.rs`), get their input raised over this time (raised cosine),
/// so that the start from rest is no voltage step (which would click).
pub const START_RAMP_MS: f64 = 5.0;
/// After switching `dist_only` on, the output equals full − linear (the linear model run from
/// the beginning) to 1e-3 of the full model's peak from this time on (ms). Measured through
/// the host on Driver B, 45 Hz, 8 V (`tests/clap_switch.rs`): 1.5e-3 after 50 ms, 4e-5 after
/// 100 ms, 1e-7 after 200 ms: the linear model's start-from-rest transient decays with its
/// slowest pole (a lower-resonance driver or a vented box settles more slowly).
pub const LINEAR_SETTLE_MS: f64 = 100.0;

/// Output samples smaller than this in magnitude are written as 0 (−600 dB FS): a silent
/// tail never hands the host denormal samples (f32 denormals start at 1.2e-38).
pub const OUTPUT_FLOOR: f64 = 1e-30;

/// The engine output a signal needs.
pub fn engine_output(signal: OutputSignal) -> Output {
    match signal {
        OutputSignal::Pressure => Output::Pressure,
        OutputSignal::Displacement => Output::Displacement,
        OutputSignal::Current => Output::Current,
    }
}

const SIGNALS: [OutputSignal; 3] = [
    OutputSignal::Pressure,
    OutputSignal::Displacement,
    OutputSignal::Current,
];

/// The scalar output of a frame for `signal`, in digital units.
pub fn select(signal: OutputSignal, f: &Frame) -> f64 {
    match signal {
        OutputSignal::Pressure => f.pressure / PRESSURE_FULL_SCALE_PA,
        OutputSignal::Displacement => f.displacement / DISPLACEMENT_FULL_SCALE_M,
        OutputSignal::Current => f.current / CURRENT_FULL_SCALE_A,
    }
}

/// `out[k]` = `input[k]` delayed by `line.len()` (≥ 1) samples through the ring `line`, whose
/// next slot is `*pos`. Never allocates.
fn delay(line: &mut [f32], pos: &mut usize, input: &[f32], out: &mut [f32]) {
    let len = line.len();
    for (x, y) in input.iter().zip(out.iter_mut()) {
        *y = std::mem::replace(&mut line[*pos], *x);
        *pos = if *pos + 1 == len { 0 } else { *pos + 1 };
    }
}

/// The model pair for one channel, with its compensation, its protection and its output
/// stage.
pub struct ChannelEngine {
    main: Processor,
    /// The compensation, whether it runs (on, or fading out), the delay line that stands in for
    /// it when it does not (its latency), and, a block each: the drive in volts, the drive
    /// delayed by the compensation's latency (digital), the compensation stage's output
    /// (digital, and in volts for the protector).
    compensator: Compensator,
    compensating: bool,
    delay_line: Vec<f32>,
    delay_pos: usize,
    comp_volts: Vec<f32>,
    comp_delayed: Vec<f32>,
    comp_drive: Vec<f32>,
    stage_volts: Vec<f32>,
    /// The protection, whether it runs (on, or fading out), the delay line that stands in for
    /// it when it does not (its look-ahead), the delay line of the plain drive for the linear
    /// model (the same length), the protector's output (V) and the drive of the full model
    /// (digital), a block each, and what it did since it was last read.
    protector: Protector,
    protecting: bool,
    prot_line: Vec<f32>,
    prot_pos: usize,
    plain_line: Vec<f32>,
    plain_pos: usize,
    prot_volts: Vec<f32>,
    main_drive: Vec<f32>,
    prot_reading: ProtectionReading,
    /// The plain drive delayed by both stages (digital): the linear model's input.
    plain_drive: Vec<f32>,
    linear: Processor,
    /// Whether the linear model is being run (else it is idle and out of date).
    linear_running: bool,
    meters: Arc<Meters>,
    applied: Controls,
    main_frames: Vec<Frame>,
    linear_frames: Vec<Frame>,
    ms_main: f64,
    ms_linear: f64,
    level_alpha: f64,
    /// The selected signal (target of `signal_w`).
    signal: OutputSignal,
    /// Weights of pressure, displacement, current in the output.
    signal_w: [Ramp; 3],
    /// Weight of the linear model subtracted (distortion-only).
    dist_w: Ramp,
    /// Weight of level matching.
    match_w: Ramp,
    /// Which engine outputs the processors compute now.
    outputs: [bool; 3],
    /// Input fade-in of the linear model after its start from rest (raised cosine of this).
    linear_in_w: Ramp,
    /// The linear model's (faded-in) input.
    linear_in: Vec<f32>,
    /// Samples the linear model has run since its start from rest (saturating).
    linear_age: u32,
    /// [`LINEAR_SETTLE_MS`] in samples: until then level matching holds the gain at 1
    /// (the linear model's start-up transient is not taken for its level).
    settle_samples: u32,
}

/// Raised-cosine shape of a 0..1 ramp value.
#[inline]
pub fn raised_cosine(t: f64) -> f64 {
    0.5 - 0.5 * (std::f64::consts::PI * t.clamp(0.0, 1.0)).cos()
}

impl ChannelEngine {
    /// Builds both processors of `speaker`, the compensator of `model` and the protector of
    /// `speaker` (look-ahead `lookahead_ms`, clamped to (0, `protect::MAX_LOOKAHEAD_MS`])
    /// with `controls` applied and snapped, output stage at `mode`. Allocates.
    pub fn new(
        speaker: &Speaker,
        model: &Speaker,
        config: &ProcessorConfig,
        controls: Controls,
        mode: OutputMode,
        max_block: usize,
        lookahead_ms: f64,
    ) -> Result<ChannelEngine, EngineError> {
        let mut main = Processor::new(speaker, config)?;
        let mut linear = Processor::new(speaker, config)?;
        linear.set_strengths(Strengths::none());
        for p in [&mut main, &mut linear] {
            p.set_drive_gain(controls.drive_v);
            p.set_coil_shift_m(controls.coil_shift_m);
        }
        main.set_strengths(controls.strengths);
        main.snap_controls();
        linear.snap_controls();
        let block = max_block.clamp(1, 8192);
        let fs = config.sample_rate_hz;
        let settings = CompensateSettings {
            strength: controls.compensation,
            ..CompensateSettings::default()
        };
        let mut compensator = Compensator::new(model, controls.strengths, config, &settings)?;
        compensator.set_enabled(controls.compensate);
        compensator.reset();
        let comp_latency = compensator.latency_samples();
        let p = controls.protection;
        let protect = ProtectSettings {
            x_limit_m: p.x_limit_m,
            dt_limit_k: p.dt_limit_k,
            lookahead_ms,
            release_ms: p.release_ms,
            ..ProtectSettings::default()
        };
        let mut protector = Protector::new(speaker, controls.strengths, fs, &protect)?;
        protector.set_coil_shift_m(controls.coil_shift_m);
        protector.set_enabled(p.on);
        let prot_latency = protector.latency_samples().max(1);
        let samples = |ms: f64| (ms * 1e-3 * fs).round() as u32;
        let mut ch = ChannelEngine {
            meters: main.meters(),
            main,
            compensator,
            compensating: controls.compensate,
            delay_line: vec![0.0; comp_latency.max(1)],
            delay_pos: 0,
            comp_volts: vec![0.0; block],
            comp_delayed: vec![0.0; block],
            comp_drive: vec![0.0; block],
            stage_volts: vec![0.0; block],
            protector,
            protecting: p.on,
            prot_line: vec![0.0; prot_latency],
            prot_pos: 0,
            plain_line: vec![0.0; prot_latency],
            plain_pos: 0,
            prot_volts: vec![0.0; block],
            main_drive: vec![0.0; block],
            prot_reading: ProtectionReading::default(),
            plain_drive: vec![0.0; block],
            linear,
            linear_running: false,
            applied: controls,
            main_frames: vec![Frame::default(); block],
            linear_frames: vec![Frame::default(); block],
            ms_main: 0.0,
            ms_linear: 0.0,
            level_alpha: 1.0 - (-1.0 / (LEVEL_MATCH_TIME_S * fs)).exp(),
            signal: mode.signal,
            signal_w: [Ramp::new(0.0, samples(SIGNAL_FADE_MS)); 3],
            dist_w: Ramp::new(0.0, samples(LINEAR_FADE_MS)),
            match_w: Ramp::new(0.0, samples(LINEAR_FADE_MS)),
            outputs: [false; 3],
            linear_in_w: Ramp::new(1.0, samples(START_RAMP_MS)),
            linear_in: vec![0.0; block],
            linear_age: 0,
            settle_samples: samples(LINEAR_SETTLE_MS),
        };
        ch.snap_mode(mode);
        Ok(ch)
    }

    /// Host samples of latency (the compensation's and the protection's, on or off, and the
    /// processors').
    pub fn latency_samples(&self) -> usize {
        self.main.latency_samples() + self.delay_line.len() + self.prot_line.len()
    }

    /// What the protection did since the last call (at rest while it did not run), and
    /// starts a new reading. Never allocates.
    pub fn take_protection(&mut self) -> ProtectionReading {
        std::mem::take(&mut self.prot_reading)
    }

    /// Samples on which the compensation gave way to the amplifier or the motor (since the
    /// last reset or start).
    pub fn compensation_limited(&self) -> u64 {
        self.compensator.limited_samples()
    }

    /// The full model's meters.
    pub fn meters(&self) -> &Meters {
        &self.meters
    }

    /// Whether the linear model is running (dist_only or level_match on, or fading).
    pub fn linear_running(&self) -> bool {
        self.linear_running
    }

    /// Passes changed controls to the processors (which ramp them). Never allocates.
    pub fn apply(&mut self, c: &Controls) {
        if c.drive_v != self.applied.drive_v {
            self.main.set_drive_gain(c.drive_v);
            self.linear.set_drive_gain(c.drive_v);
        }
        if c.coil_shift_m != self.applied.coil_shift_m {
            self.main.set_coil_shift_m(c.coil_shift_m);
            self.linear.set_coil_shift_m(c.coil_shift_m);
            self.protector.set_coil_shift_m(c.coil_shift_m);
        }
        for e in Effect::ALL {
            if c.strengths.get(e) != self.applied.strengths.get(e) {
                self.main.set_strength(e, c.strengths.get(e));
                self.compensator.set_played_strength(e, c.strengths.get(e));
                self.protector.set_played_strength(e, c.strengths.get(e));
            }
            if c.compensation.get(e) != self.applied.compensation.get(e) {
                self.compensator.set_strength(e, c.compensation.get(e));
            }
        }
        if c.compensate != self.applied.compensate {
            if c.compensate && !self.compensating {
                self.compensator.start_faded_in();
                self.compensating = true;
            } else {
                self.compensator.set_enabled(c.compensate);
            }
        }
        let (p, was) = (c.protection, self.applied.protection);
        if p.on != was.on {
            if p.on && !self.protecting {
                self.protector.start_faded_in();
                self.protecting = true;
            } else {
                self.protector.set_enabled(p.on);
            }
        }
        if p.x_limit_m != was.x_limit_m || p.dt_limit_k != was.dt_limit_k {
            self.protector.set_limits(p.x_limit_m, p.dt_limit_k);
        }
        if p.release_ms != was.release_ms {
            self.protector.set_release_ms(p.release_ms);
        }
        self.applied = *c;
    }

    /// Back to rest with `c` applied and snapped (no ramps; but a protection switched on here
    /// after it had faded out fades in again, `Protector::reset` keeps its crossfade). Never
    /// allocates.
    pub fn reset(&mut self, c: &Controls) {
        // The protection is set here, not toggled (no start from rest that reset undoes).
        self.applied.protection.on = c.protection.on;
        self.apply(c);
        self.main.reset();
        self.linear.reset();
        self.compensator.set_enabled(c.compensate);
        self.compensator.reset();
        self.compensating = c.compensate;
        self.delay_line.iter_mut().for_each(|v| *v = 0.0);
        self.delay_pos = 0;
        self.protector.set_enabled(c.protection.on);
        self.protector.reset();
        self.protecting = c.protection.on;
        self.prot_line.iter_mut().for_each(|v| *v = 0.0);
        self.prot_pos = 0;
        self.plain_line.iter_mut().for_each(|v| *v = 0.0);
        self.plain_pos = 0;
        self.prot_reading = ProtectionReading::default();
        self.ms_main = 0.0;
        self.ms_linear = 0.0;
    }

    /// Jumps the output stage to `mode` (no fades); a needed linear model then runs in step
    /// with the full one from their common state (call after [`ChannelEngine::reset`] for an
    /// exact distortion output from the first sample). Never allocates.
    pub fn snap_mode(&mut self, mode: OutputMode) {
        self.signal = mode.signal;
        for (w, s) in self.signal_w.iter_mut().zip(SIGNALS) {
            w.snap(if s == mode.signal { 1.0 } else { 0.0 });
        }
        let (d, l) = Self::linear_targets(mode);
        self.dist_w.snap(d);
        self.match_w.snap(l);
        self.linear_running = d > 0.0 || l > 0.0;
        self.linear_in_w.snap(1.0);
        self.linear_age = self.settle_samples;
        self.ms_linear = self.ms_main;
        self.update_outputs();
    }

    fn linear_targets(mode: OutputMode) -> (f64, f64) {
        let d = if mode.distortion_only { 1.0 } else { 0.0 };
        let l = if mode.level_match && !mode.distortion_only {
            1.0
        } else {
            0.0
        };
        (d, l)
    }

    /// Retargets the output stage; starts (reset to rest) or stops the linear model.
    fn update_mode(&mut self, mode: OutputMode) {
        if mode.signal != self.signal {
            self.signal = mode.signal;
            for (w, s) in self.signal_w.iter_mut().zip(SIGNALS) {
                w.set_target(if s == mode.signal { 1.0 } else { 0.0 });
            }
        }
        let (d, l) = Self::linear_targets(mode);
        self.dist_w.set_target(d);
        self.match_w.set_target(l);
        let needed = d > 0.0 || l > 0.0 || !self.dist_w.is_zero() || !self.match_w.is_zero();
        if needed && !self.linear_running {
            // Warm start: from rest, while its weight fades in from 0.
            self.linear.reset();
            self.ms_linear = self.ms_main;
            self.linear_running = true;
            self.linear_in_w.snap(0.0);
            self.linear_in_w.set_target(1.0);
            self.linear_age = 0;
        } else if !needed {
            self.linear_running = false;
        }
        self.update_outputs();
    }

    /// Computes exactly the signals that carry weight (or are fading in).
    fn update_outputs(&mut self) {
        let mut want = [false; 3];
        for (k, w) in self.signal_w.iter().enumerate() {
            want[k] = w.value() != 0.0 || w.target() != 0.0;
        }
        if want != self.outputs {
            self.outputs = want;
            let mut list = [Output::Pressure; 3];
            let mut n = 0;
            for (k, s) in SIGNALS.iter().enumerate() {
                if want[k] {
                    list[n] = engine_output(*s);
                    n += 1;
                }
            }
            self.main.set_outputs(&list[..n]);
            self.linear.set_outputs(&list[..n]);
        }
    }

    /// The weighted signal mix of a frame (exactly the selected signal when no fade runs).
    #[inline]
    fn mix(signal: OutputSignal, w: &[f64; 3], fading: bool, f: &Frame) -> f64 {
        if fading {
            w[0] * select(SIGNALS[0], f)
                + w[1] * select(SIGNALS[1], f)
                + w[2] * select(SIGNALS[2], f)
        } else {
            select(signal, f)
        }
    }

    /// Processes `io` in place: digital input in, output signal out, times `gain[n]`.
    /// `gain.len() >= io.len()`. Never allocates.
    pub fn process(&mut self, io: &mut [f32], gain: &[f32], mode: OutputMode) {
        self.update_mode(mode);
        let cap = self.main_frames.len();
        let mut start = 0;
        while start < io.len() {
            let n = cap.min(io.len() - start);
            let chunk = &mut io[start..start + n];
            self.drive(chunk);
            self.main
                .process(&self.main_drive[..n], &mut self.main_frames[..n]);
            self.run_linear(n);
            self.write_output(chunk, &gain[start..start + n]);
            start += n;
        }
        self.end_block();
    }

    /// [`ChannelEngine::process`] of two channels (a stereo pair of speakers), with the
    /// same result bit for bit: their processors step as one pair
    /// ([`voicecoil::engine::process_pair`]) whenever their controls are in lock step, which
    /// they are when both got the same [`ChannelEngine::apply`] calls. Never allocates.
    pub fn process_pair(
        a: &mut ChannelEngine,
        b: &mut ChannelEngine,
        io_a: &mut [f32],
        io_b: &mut [f32],
        gain: &[f32],
        mode: OutputMode,
    ) {
        let cap = a.main_frames.len();
        if io_a.len() != io_b.len() || b.main_frames.len() != cap {
            a.process(io_a, gain, mode);
            b.process(io_b, gain, mode);
            return;
        }
        a.update_mode(mode);
        b.update_mode(mode);
        let mut start = 0;
        while start < io_a.len() {
            let n = cap.min(io_a.len() - start);
            let chunk_a = &mut io_a[start..start + n];
            let chunk_b = &mut io_b[start..start + n];
            a.drive(chunk_a);
            b.drive(chunk_b);
            process_pair(
                &mut a.main,
                &mut b.main,
                &a.main_drive[..n],
                &b.main_drive[..n],
                &mut a.main_frames[..n],
                &mut b.main_frames[..n],
            );
            let steady = |c: &ChannelEngine| c.linear_running && !c.linear_in_w.is_moving();
            if steady(a) && steady(b) {
                process_pair(
                    &mut a.linear,
                    &mut b.linear,
                    &a.plain_drive[..n],
                    &b.plain_drive[..n],
                    &mut a.linear_frames[..n],
                    &mut b.linear_frames[..n],
                );
            } else {
                a.run_linear(n);
                b.run_linear(n);
            }
            a.write_output(chunk_a, &gain[start..start + n]);
            b.write_output(chunk_b, &gain[start..start + n]);
            start += n;
        }
        a.end_block();
        b.end_block();
    }

    /// The drive of `chunk` (digital) through the compensation and the protection: into
    /// `plain_drive` delayed by both latencies, into `main_drive` compensated and protected
    /// (delayed where a stage does not run). The stages work in volts: the drive times the
    /// drive setting (a drive change is ramped by the processor, so for its 20 ms the two
    /// differ a little).
    fn drive(&mut self, chunk: &[f32]) {
        let n = chunk.len();
        delay(
            &mut self.delay_line,
            &mut self.delay_pos,
            chunk,
            &mut self.comp_delayed[..n],
        );
        delay(
            &mut self.plain_line,
            &mut self.plain_pos,
            &self.comp_delayed[..n],
            &mut self.plain_drive[..n],
        );
        let volts_per_unit = self.applied.drive_v;
        let scale = if volts_per_unit.abs() > 1e-9 {
            volts_per_unit
        } else {
            1.0
        };
        for (v, x) in self.comp_volts[..n].iter_mut().zip(chunk) {
            *v = (f64::from(*x) * scale) as f32;
        }
        if self.compensating {
            self.compensator
                .process(&self.comp_volts[..n], &mut self.stage_volts[..n]);
            for (d, v) in self.comp_drive[..n].iter_mut().zip(&self.stage_volts[..n]) {
                *d = (f64::from(*v) / scale) as f32;
            }
            if self.compensator.is_bypassed() {
                self.compensating = false;
            }
        } else {
            self.compensator.feed_bypassed(&self.comp_volts[..n]);
            self.comp_drive[..n].copy_from_slice(&self.comp_delayed[..n]);
            for (v, d) in self.stage_volts[..n].iter_mut().zip(&self.comp_drive[..n]) {
                *v = (f64::from(*d) * scale) as f32;
            }
        }
        // The protection's stand-in runs always, so that it is current when the stage stops.
        delay(
            &mut self.prot_line,
            &mut self.prot_pos,
            &self.comp_drive[..n],
            &mut self.main_drive[..n],
        );
        if !self.protecting {
            self.protector.feed_bypassed(&self.stage_volts[..n]);
            return;
        }
        // Sample by sample, for the meters: the deepest gain and the largest ratios.
        let mut r = self.prot_reading;
        for k in 0..n {
            self.protector
                .process(&self.stage_volts[k..k + 1], &mut self.prot_volts[k..k + 1]);
            r.gain_min = r.gain_min.min(self.protector.gain());
            r.excursion_ratio = r.excursion_ratio.max(self.protector.excursion_ratio());
            r.temperature_ratio = r.temperature_ratio.max(self.protector.temperature_ratio());
        }
        self.prot_reading = r;
        for (d, v) in self.main_drive[..n].iter_mut().zip(&self.prot_volts[..n]) {
            *d = (f64::from(*v) / scale) as f32;
        }
        if self.protector.is_bypassed() {
            self.protecting = false;
        }
    }

    /// Runs the linear model over the first `n` delayed drive samples into `linear_frames`,
    /// if it runs.
    fn run_linear(&mut self, n: usize) {
        if !self.linear_running {
            return;
        }
        let chunk = &self.plain_drive[..n];
        if self.linear_in_w.is_moving() {
            let lin_in = &mut self.linear_in[..n];
            for (y, x) in lin_in.iter_mut().zip(chunk.iter()) {
                *y = (f64::from(*x) * raised_cosine(self.linear_in_w.next_value())) as f32;
            }
            self.linear.process(lin_in, &mut self.linear_frames[..n]);
        } else {
            self.linear.process(chunk, &mut self.linear_frames[..n]);
        }
    }

    /// Overwrites `chunk` with the output signal of the frames the processors just made,
    /// times `gain`.
    fn write_output(&mut self, chunk: &mut [f32], gain: &[f32]) {
        for k in 0..chunk.len() {
            let fading = self.signal_w.iter().any(|w| w.is_moving());
            let mut w = [0.0; 3];
            if fading {
                for (wk, r) in w.iter_mut().zip(self.signal_w.iter_mut()) {
                    *wk = r.next_value();
                }
            }
            let y_main = Self::mix(self.signal, &w, fading, &self.main_frames[k]);
            self.ms_main += self.level_alpha * (y_main * y_main - self.ms_main);
            let y = if self.linear_running {
                let y_lin = Self::mix(self.signal, &w, fading, &self.linear_frames[k]);
                if self.linear_age < self.settle_samples {
                    self.linear_age += 1;
                    self.ms_linear = self.ms_main;
                } else {
                    self.ms_linear += self.level_alpha * (y_lin * y_lin - self.ms_linear);
                }
                let d = self.dist_w.next_value();
                let l = self.match_w.next_value();
                let g = ((self.ms_linear + 1e-20) / (self.ms_main + 1e-20))
                    .sqrt()
                    .clamp(1.0 / LEVEL_MATCH_MAX_GAIN, LEVEL_MATCH_MAX_GAIN);
                (y_main - d * y_lin) * (1.0 + l * (g - 1.0))
            } else {
                y_main
            };
            let out = y * f64::from(gain[k]);
            // Non-finite → 0; below OUTPUT_FLOOR (−600 dB FS, never audible) → 0, so that
            // a decaying output never hands the host denormals.
            chunk[k] = if out.is_finite() && out.abs() >= OUTPUT_FLOOR {
                out as f32
            } else {
                0.0
            };
        }
    }

    /// Fades that ended: stop the linear model, drop outputs no longer heard.
    fn end_block(&mut self) {
        if self.dist_w.is_zero() && self.match_w.is_zero() && self.linear_running {
            self.linear_running = false;
        }
        self.update_outputs();
    }
}
