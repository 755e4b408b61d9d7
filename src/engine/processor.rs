//! [`Processor`]: the one engine behind every front end (offline render, analysis, fitting,
//! plugin, live stream).
//!
//! Per host sample: advance the smoothers (re-cooking the controls only while one moves),
//! upsample the drive voltage to `2M·fs` (RK4 needs it at half steps), run `M` RK4 steps at
//! `M·fs`, push `q̇` into the Doppler line and read the pressure at the delayed instant, and
//! decimate voltage, current, displacement, velocity, pressure and coil temperature back to
//! `fs` with a linear-phase anti-alias filter. A non-finite or absurd state is reset to rest
//! and counted; NaN never leaves the engine.
//!
//! Lifecycle: [`Processor::new`] allocates; [`Processor::reset`], the setters and
//! [`Processor::process`] never allocate, lock or panic.

use super::cpu::Avx2Fma;
use super::divergence::{self, GiveUp};
use super::doppler::Radiation;
use super::dynamics::{idx, Controls, LaneConsts, Plant, State, N_STATE};
use super::integrator::rk4_lanes;
use super::lanes::F64x2;
use super::linear_step::LinearStep;
use super::meters::{MeterState, Meters};
use super::oversample::{
    Decimator, Upsampler, DECIMATED_CHANNELS, DOWN_TAPS_PER_PHASE, UP_TAPS_PER_PHASE,
};
use super::smoothing::Smoother;
use super::stability;
use crate::model::{Effect, Invalid, Speaker, Strengths, EFFECT_COUNT, SPEED_OF_SOUND_M_S};
use std::fmt;
use std::sync::Arc;

pub(crate) use super::doppler::DOPPLER_GUARD_M;
/// Internal rate that `Oversampling::Auto` reaches at least (Hz).
pub(crate) const AUTO_MIN_INTERNAL_RATE_HZ: f64 = 88_000.0;

/// |x| (m), |i| (A), |ΔT| (K) beyond which the state is taken as divergent.
const ABSURD_X_M: f64 = 0.5;
const ABSURD_I_A: f64 = 1.0e4;
const ABSURD_T_K: f64 = 1.0e4;
/// Largest drive voltage passed to the model (V); beyond it the input is clipped.
pub(crate) const MAX_VOLTS: f64 = 1.0e5;

/// How the internal rate is chosen.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Oversampling {
    /// From the model: the smallest power of two that keeps RK4 stable and reaches
    /// [`AUTO_MIN_INTERNAL_RATE_HZ`].
    Auto,
    /// At least this factor (rounded up to a power of two); raised if the model needs more for
    /// stability. Factor 1 runs the model at the host rate (fastest; harmonics above the host
    /// Nyquist alias).
    Factor(u32),
}

/// Configuration fixed for a processor's lifetime.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ProcessorConfig {
    /// Host sample rate (Hz), 1 kHz … 1 MHz.
    pub sample_rate_hz: f64,
    /// Internal rate choice.
    pub oversampling: Oversampling,
    /// `true`: the pressure includes the propagation delay `r/c` (as a microphone records and
    /// as the reference renders do). `false`: only a small guard delay, counted in
    /// [`Processor::latency_samples`] for every channel.
    pub propagation_delay: bool,
    /// Ramp time of every smoothed control (ms).
    pub smoothing_ms: f64,
}

impl ProcessorConfig {
    /// Defaults: automatic oversampling, no propagation delay, 20 ms smoothing.
    pub fn new(sample_rate_hz: f64) -> ProcessorConfig {
        ProcessorConfig {
            sample_rate_hz,
            oversampling: Oversampling::Auto,
            propagation_delay: false,
            smoothing_ms: 20.0,
        }
    }

    /// The configuration that reproduces a measurement at `sample_rate_hz` (compare, fit,
    /// diagnose): the pressure includes the propagation delay `r/c`, as a microphone at
    /// distance `r` records it and as `render` writes it by default (with Doppler on, the
    /// pressure without it is not a pure shift of the pressure with it: the cone position is
    /// read at the reception instant, so a nuisance delay cannot absorb the difference);
    /// controls ramp in 1 ms.
    pub fn for_measurement(sample_rate_hz: f64, oversampling: Oversampling) -> ProcessorConfig {
        ProcessorConfig {
            sample_rate_hz,
            oversampling,
            propagation_delay: true,
            smoothing_ms: 1.0,
        }
    }
}

/// Why a processor could not be built.
#[derive(Clone, Debug, PartialEq)]
pub enum EngineError {
    /// The speaker is unphysical (or cannot be integrated: [`divergence::check_integrable`]).
    InvalidSpeaker(Invalid),
    /// An offline render diverged and gave up ([`super::render_checked`]).
    Diverged(divergence::Divergence),
    /// An offline drive sample is non-finite or beyond ±[`MAX_VOLTS`]
    /// ([`super::render::check_drive`]).
    InvalidDrive {
        /// Index of the first such sample.
        sample: usize,
        /// Its value (V).
        volts: f32,
    },
    /// The configuration is out of range.
    InvalidConfig(String),
}

impl fmt::Display for EngineError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            EngineError::InvalidSpeaker(i) => write!(f, "unphysical speaker: {i}"),
            EngineError::InvalidConfig(s) => write!(f, "invalid processor configuration: {s}"),
            EngineError::Diverged(d) => write!(f, "{d}"),
            EngineError::InvalidDrive { sample, volts } => write!(
                f,
                "drive sample {sample} is {volts:e} V: beyond ±{MAX_VOLTS:e} V, where the \
                 engine clips its input (or not finite); lower the drive level or its scale"
            ),
        }
    }
}

impl std::error::Error for EngineError {}

/// One host-rate output sample, SI units.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Frame {
    /// Terminal voltage as the model saw it (band-limited drive) (V).
    pub voltage: f64,
    /// Current into the positive terminal (A).
    pub current: f64,
    /// Voice-coil displacement, positive = out (m).
    pub displacement: f64,
    /// Velocity (m/s).
    pub velocity: f64,
    /// Far-field pressure at the mic distance, half space (Pa).
    pub pressure: f64,
    /// Voice-coil temperature rise above ambient (K).
    pub temperature_rise: f64,
}

/// Channel order inside the decimator.
const CH_I: usize = 0;
const CH_X: usize = 1;
const CH_V: usize = 2;
const CH_P: usize = 3;

/// The band-limited outputs a processor can compute (voltage and temperature rise are always
/// there: the first is the input delayed, the second varies slowly and is delayed unfiltered).
/// The same type names the response channels of a measurement
/// (`measurement::Recording::channels`), which are what the engine predicts; the serde names
/// are the variant names.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub enum Output {
    /// `Frame::current`, A.
    Current,
    /// `Frame::displacement`, m.
    Displacement,
    /// `Frame::velocity`, m/s.
    Velocity,
    /// `Frame::pressure`, Pa.
    Pressure,
}

impl Output {
    /// Every output, in report order.
    pub const ALL: [Output; 4] = [
        Output::Current,
        Output::Displacement,
        Output::Velocity,
        Output::Pressure,
    ];

    /// This output's sample in an engine frame.
    pub fn of(self, f: &Frame) -> f64 {
        match self {
            Output::Current => f.current,
            Output::Displacement => f.displacement,
            Output::Velocity => f.velocity,
            Output::Pressure => f.pressure,
        }
    }

    /// SI unit.
    pub fn unit(self) -> &'static str {
        match self {
            Output::Current => "A",
            Output::Displacement => "m",
            Output::Velocity => "m/s",
            Output::Pressure => "Pa",
        }
    }
}

/// A fixed delay of host-rate samples (FIFO). Never allocates after construction.
#[derive(Clone, Debug)]
struct HostDelay {
    buf: Vec<f64>,
    pos: usize,
}

impl HostDelay {
    fn new(samples: usize) -> HostDelay {
        HostDelay {
            buf: vec![0.0; samples],
            pos: 0,
        }
    }
    #[inline]
    fn push(&mut self, v: f64) -> f64 {
        if self.buf.is_empty() {
            return v;
        }
        let out = std::mem::replace(&mut self.buf[self.pos], v);
        self.pos = if self.pos + 1 == self.buf.len() {
            0
        } else {
            self.pos + 1
        };
        out
    }
    fn clear(&mut self) {
        self.buf.iter_mut().for_each(|v| *v = 0.0);
        self.pos = 0;
    }
}

/// The real-time large-signal engine. See the module docs.
///
/// A clone is an exact copy of the processor's state and controls that publishes to meters
/// of its own (see [`Processor::meters`]). Cloning allocates; it is how many offline runs of
/// one model skip cooking it again ([`Processor::fresh_copy`]).
#[derive(Clone)]
pub struct Processor {
    plant: Plant,
    sample_rate_hz: f64,
    factor: usize,
    step_s: f64,
    up: Upsampler,
    up_buf: Vec<f64>,
    carry: [f64; 2],
    dec: Decimator,
    /// The pressure path (paper eq. 4): q̇ through the Doppler delay.
    radiation: Radiation,
    /// Host-rate delay of the non-pressure channels (RT mode): ring of frames.
    ring: Vec<[f64; DECIMATED_CHANNELS]>,
    ring_pos: usize,
    /// Whether the ring delays the non-pressure channels (no propagation delay).
    ring_active: bool,
    /// Which decimated channels are computed.
    outputs: [bool; DECIMATED_CHANNELS],
    /// The drive voltage delayed by the latency.
    voltage_delay: HostDelay,
    /// The coil temperature delayed to line up with the filtered channels.
    temperature_delay: HostDelay,
    /// Internal x, i, ΔT at the last emission (for meters and the out-of-range check).
    emitted_state: [f64; 3],
    z: State,
    /// The drive voltage of the current host sample (V).
    u: f64,
    phase: usize,
    drive: Smoother,
    strength: [Smoother; EFFECT_COUNT],
    shift: Smoother,
    controls: Controls,
    /// The state equations' constants under `controls`.
    consts: LaneConsts<f64>,
    /// The RK4 step as one matrix while the controls stand still and leave the model linear
    /// in its motion (every effect off but Doppler, which acts outside the equations):
    /// the same step to rounding at a fifth of the cost ([`LinearStep`]).
    linear: Option<LinearStep>,
    /// The controls `linear` was probed under (`None`: not probed since they last moved).
    probed: Option<Controls>,
    /// Whether `linear` may be used (tests compare it with the integrator).
    linear_allowed: bool,
    /// Host samples for which the strengths and the shift still move (a ramp is under way, or
    /// a target was set since the controls were last cooked); 0 = controls are still.
    moving_samples: u32,
    /// Ramp length of every smoother (host samples).
    ramp_samples: u32,
    bl_range_m: (f64, f64),
    other_range_m: (f64, f64),
    range_m: (f64, f64),
    meter_state: MeterState,
    meters: OwnMeters,
    latency: usize,
    /// `Some` when this CPU has AVX2 and FMA: the processor then runs the fused variant of the
    /// per-sample loop (always `None` off x86-64).
    #[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
    fused: Option<Avx2Fma>,
    /// The speaker the plant was cooked from: two processors with equal speakers, rate and
    /// controls can step as one pair ([`process_pair`]). (A hash of its debug form cost 3 %
    /// of a curve diagnosis, which builds a processor per excitation and evaluation.)
    model: Speaker,
    /// Offline: stop integrating after a number of resets ([`Processor::set_divergence_limit`]).
    give_up: GiveUp,
}

fn intersect(a: (f64, f64), b: (f64, f64)) -> (f64, f64) {
    (a.0.max(b.0), a.1.min(b.1))
}

/// The meters a processor publishes to; a clone gets fresh ones, so two processors never
/// write to one set.
#[derive(Default)]
struct OwnMeters(Arc<Meters>);

impl Clone for OwnMeters {
    fn clone(&self) -> Self {
        Self::default()
    }
}

impl Processor {
    /// Builds a processor for `speaker` (validated here). Allocates.
    pub fn new(speaker: &Speaker, config: &ProcessorConfig) -> Result<Processor, EngineError> {
        speaker.validate().map_err(EngineError::InvalidSpeaker)?;
        let fs = config.sample_rate_hz;
        if !(fs.is_finite() && (1_000.0..=1_000_000.0).contains(&fs)) {
            return Err(EngineError::InvalidConfig(format!(
                "sample_rate_hz must be within 1 kHz … 1 MHz, is {fs}"
            )));
        }
        if !(config.smoothing_ms.is_finite() && (0.0..=10_000.0).contains(&config.smoothing_ms)) {
            return Err(EngineError::InvalidConfig(format!(
                "smoothing_ms must be within 0 … 10000, is {}",
                config.smoothing_ms
            )));
        }
        let plant = Plant::new(speaker);
        let controls = Controls::cook(&plant, [1.0; EFFECT_COUNT], 0.0);
        let mut bl_range_m = speaker.bl.range_m();
        bl_range_m = (
            bl_range_m.0 - plant.coil_shift_m,
            bl_range_m.1 - plant.coil_shift_m,
        );
        let mut other_range_m = (f64::NEG_INFINITY, f64::INFINITY);
        for c in [
            &speaker.kms,
            &speaker.le,
            &speaker.l2,
            &speaker.r2,
            &speaker.bf,
        ] {
            if !c.is_constant() {
                other_range_m = intersect(other_range_m, c.range_m());
            }
        }
        let rho = stability::max_eigenvalue_per_s(
            &plant,
            &controls,
            intersect(bl_range_m, other_range_m),
        );
        let min_factor = match config.oversampling {
            Oversampling::Auto => (AUTO_MIN_INTERNAL_RATE_HZ / fs).ceil().max(1.0) as u32,
            Oversampling::Factor(n) => n.max(1),
        };
        divergence::check_integrable(speaker, fs).map_err(EngineError::InvalidSpeaker)?;
        let factor = stability::required_factor(rho, fs, min_factor) as usize;
        let internal_hz = factor as f64 * fs;

        let guard_host = (DOPPLER_GUARD_M / SPEED_OF_SOUND_M_S * fs).ceil().max(1.0) as usize;
        let (base_delay, ring_len) = if config.propagation_delay {
            let d =
                (speaker.mic_distance_m.max(DOPPLER_GUARD_M) / SPEED_OF_SOUND_M_S) * internal_hz;
            (d, 0)
        } else {
            ((guard_host * factor) as f64, guard_host)
        };
        let ramp = (config.smoothing_ms * 1e-3 * fs).round() as u32;
        // Emission happens at internal step s = M·n (n = host sample), which lies inside the
        // batch of host sample n for M ≥ 2; for M = 1 it is the step before, one sample later.
        let schedule = usize::from(factor == 1);
        let latency = UP_TAPS_PER_PHASE / 2 + DOWN_TAPS_PER_PHASE / 2 + ring_len + schedule;
        let mut p = Processor {
            sample_rate_hz: fs,
            factor,
            step_s: 1.0 / internal_hz,
            up: Upsampler::new(2 * factor),
            up_buf: vec![0.0; 2 * factor],
            carry: [0.0; 2],
            dec: Decimator::new(factor),
            radiation: Radiation::new(base_delay, internal_hz, speaker.mic_distance_m),
            ring: vec![[0.0; DECIMATED_CHANNELS]; ring_len.max(1)],
            ring_pos: 0,
            ring_active: !config.propagation_delay,
            outputs: [true; DECIMATED_CHANNELS],
            voltage_delay: HostDelay::new(latency),
            temperature_delay: HostDelay::new(DOWN_TAPS_PER_PHASE / 2 + ring_len),
            emitted_state: [0.0; 3],
            z: [0.0; N_STATE],
            u: 0.0,
            phase: factor - 1,
            drive: Smoother::new(1.0, ramp),
            strength: [Smoother::new(1.0, ramp); EFFECT_COUNT],
            shift: Smoother::new(0.0, ramp),
            consts: LaneConsts::cook(&plant, &controls),
            controls,
            linear: None,
            probed: None,
            linear_allowed: true,
            moving_samples: 0,
            ramp_samples: ramp,
            bl_range_m,
            other_range_m,
            range_m: intersect(bl_range_m, other_range_m),
            meter_state: MeterState::new(fs),
            meters: OwnMeters::default(),
            latency,
            fused: Avx2Fma::detect(),
            model: speaker.clone(),
            give_up: GiveUp::never(),
            plant,
        };
        p.recook();
        Ok(p)
    }

    /// What [`Processor::new`] returns for this processor's speaker and configuration, with
    /// this processor's controls and outputs, at rest, with its own meters and no divergence
    /// count or limit: the cooked model (curve tables, stability bound, oversampling factor)
    /// is copied instead of built again. For many offline runs of one model (a curve
    /// diagnosis builds one per excitation and evaluation). Allocates.
    pub fn fresh_copy(&self) -> Processor {
        let mut p = self.clone();
        p.give_up = GiveUp::never();
        p.meter_state = MeterState::new(p.sample_rate_hz);
        p.reset();
        p
    }

    /// Host sample rate (Hz).
    pub(crate) fn sample_rate_hz(&self) -> f64 {
        self.sample_rate_hz
    }

    /// Internal oversampling factor `M` (internal rate = `M·fs`).
    pub fn oversampling_factor(&self) -> u32 {
        self.factor as u32
    }

    /// Host samples by which every output lags the input (anti-alias filters and, without the
    /// propagation delay, the Doppler guard).
    pub fn latency_samples(&self) -> usize {
        self.latency
    }

    /// The meters, for other threads.
    pub fn meters(&self) -> Arc<Meters> {
        Arc::clone(&self.meters.0)
    }

    /// Volts per input unit (digital full scale → volts peak); smoothed; NaN ignored.
    pub fn set_drive_gain(&mut self, volts_per_unit: f64) {
        if volts_per_unit.is_finite() {
            self.drive
                .set_target(volts_per_unit.clamp(-MAX_VOLTS, MAX_VOLTS));
        }
    }

    /// Strength of one effect, clamped to `[0, 1]`; smoothed; NaN ignored.
    pub fn set_strength(&mut self, effect: Effect, strength: f64) {
        if !strength.is_nan() {
            let smoother = &mut self.strength[effect.index()];
            let before = smoother.target();
            smoother.set_target(strength.clamp(0.0, 1.0));
            let changed = smoother.target() != before;
            self.touch_controls(changed);
        }
    }

    /// Every strength at once; smoothed.
    pub fn set_strengths(&mut self, strengths: Strengths) {
        for e in Effect::ALL {
            self.set_strength(e, strengths.get(e));
        }
    }

    /// Runtime coil shift (m), added to the preset's; Bl(x) is evaluated at `x + shift`;
    /// clamped to ±50 mm; smoothed; NaN ignored.
    pub fn set_coil_shift_m(&mut self, shift_m: f64) {
        if shift_m.is_finite() {
            let before = self.shift.target();
            self.shift.set_target(shift_m.clamp(-0.05, 0.05));
            let changed = self.shift.target() != before;
            self.touch_controls(changed);
        }
    }

    /// Jumps every smoothed control to its target.
    pub fn snap_controls(&mut self) {
        self.drive.snap();
        self.shift.snap();
        for s in &mut self.strength {
            s.snap();
        }
        self.moving_samples = 0;
        self.recook();
    }

    /// Returns to rest: state, filters, delay lines and meters (not the divergence count);
    /// controls jump to their targets. Never allocates.
    pub fn reset(&mut self) {
        self.give_up.resume();
        self.z = [0.0; N_STATE];
        self.clear_history();
        self.voltage_delay.clear();
        self.meter_state.reset();
        self.snap_controls();
        self.meter_state.publish(&self.meters.0);
    }

    fn clear_history(&mut self) {
        self.up.reset();
        self.dec.reset();
        self.radiation.reset();
        self.carry = [0.0; 2];
        self.phase = self.factor - 1;
        self.ring
            .iter_mut()
            .for_each(|f| *f = [0.0; DECIMATED_CHANNELS]);
        self.ring_pos = 0;
        self.temperature_delay.clear();
        self.emitted_state = [0.0; 3];
    }

    /// Offline renders: after `resets` resets of a divergent state (counted since
    /// construction) the processor stops integrating and outputs rest (zeros) until
    /// [`Processor::reset`]; `None` (the default, for real time): reset as often as needed.
    /// See [`divergence`]. Never allocates.
    pub fn set_divergence_limit(&mut self, resets: Option<u32>) {
        self.give_up.set_limit(resets);
    }

    /// Restricts the band-limited outputs to `outputs` (the others read 0), which saves their
    /// anti-alias filtering (and, without the pressure, the Doppler line); e.g. a plugin that
    /// plays only the pressure, or a fit to current and displacement. Voltage, temperature
    /// rise and the meters are always computed. Never allocates.
    pub fn set_outputs(&mut self, outputs: &[Output]) {
        let had_pressure = self.outputs[CH_P];
        self.outputs = [false; DECIMATED_CHANNELS];
        for o in outputs {
            let c = match o {
                Output::Current => CH_I,
                Output::Displacement => CH_X,
                Output::Velocity => CH_V,
                Output::Pressure => CH_P,
            };
            self.outputs[c] = true;
        }
        if self.outputs[CH_P] && !had_pressure {
            // The Doppler line stood still while the pressure was off: it restarts from
            // silence (the pressure of the first path delay's samples is then zero).
            self.radiation.reset();
        }
    }

    /// Marks the controls as moving: for a whole ramp if a target changed, else until the next
    /// sample re-cooks them.
    fn touch_controls(&mut self, changed: bool) {
        let samples = if changed { self.ramp_samples.max(1) } else { 1 };
        self.moving_samples = self.moving_samples.max(samples);
    }

    fn recook(&mut self) {
        let mut s = [0.0; EFFECT_COUNT];
        for (k, sm) in self.strength.iter().enumerate() {
            s[k] = sm.value();
        }
        self.controls = Controls::cook(&self.plant, s, self.shift.value());
        self.consts = LaneConsts::cook(&self.plant, &self.controls);
        let shift = self.shift.value();
        let bl = (self.bl_range_m.0 - shift, self.bl_range_m.1 - shift);
        self.range_m = intersect(bl, self.other_range_m);
        if self.moving_samples > 0 || !self.linear_allowed {
            (self.linear, self.probed) = (None, None);
        } else if self.probed != Some(self.controls) {
            // The controls came to rest: about 30 integrator steps, once.
            self.linear = LinearStep::probe(&self.plant, &self.controls, &self.consts, self.step_s);
            self.probed = Some(self.controls);
        }
    }

    /// Processes one block: `input[n] × drive gain` volts in, `out[n]` out (the shorter length
    /// counts). Never allocates, locks or panics; outputs are always finite.
    pub fn process(&mut self, input: &[f32], out: &mut [Frame]) {
        if self.give_up.halted {
            divergence::silence(input.len(), out);
            self.meter_state.publish(&self.meters.0);
            return;
        }
        // The controls stand still for the whole block (only a setter, between blocks, moves
        // them), so the matrix, when there is one, serves every step of it.
        let linear = self.linear.is_some() && self.moving_samples == 0;
        #[cfg(target_arch = "x86_64")]
        if let Some(cpu) = self.fused {
            // SAFETY: `cpu` exists, so AVX2 and FMA were detected on this CPU.
            unsafe {
                if linear {
                    self.process_avx2_fma::<true>(cpu, input, out);
                } else {
                    self.process_avx2_fma::<false>(cpu, input, out);
                }
            }
            self.meter_state.publish(&self.meters.0);
            return;
        }
        if linear {
            self.process_samples::<false, true>(input, out);
        } else {
            self.process_samples::<false, false>(input, out);
        }
        self.meter_state.publish(&self.meters.0);
    }

    /// [`Processor::process_samples`] compiled for AVX2 and FMA: the same operations in the
    /// same order with every multiply-add fused (one rounding instead of two), so the output
    /// equals the portable build's to rounding; the filters, the state updates and the curve
    /// look-ups run several lanes per instruction. One function for each `LINEAR` (the
    /// matrix of [`LinearStep`] or the integrator): with the matrix as a branch inside the
    /// integrator's loop the full model cost 5–6 % more (its state no longer stayed in
    /// registers).
    ///
    /// # Safety
    /// The CPU must support AVX2 and FMA, which the [`Avx2Fma`] value proves.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn process_avx2_fma<const LINEAR: bool>(
        &mut self,
        _cpu: Avx2Fma,
        input: &[f32],
        out: &mut [Frame],
    ) {
        self.process_samples::<true, LINEAR>(input, out);
    }

    /// The per-sample loop; inlined, with everything it calls, into both variants. The state
    /// lives in a local for the whole block (as the pair's does), not in `self`: no copy in
    /// and out of the processor at every step.
    #[inline(always)]
    fn process_samples<const FUSED: bool, const LINEAR: bool>(
        &mut self,
        input: &[f32],
        out: &mut [Frame],
    ) {
        let mut z = self.z;
        for (x, frame) in input.iter().zip(out.iter_mut()) {
            *frame = self.tick::<FUSED, LINEAR>(&mut z, *x as f64);
        }
        self.z = z;
    }

    #[inline(always)]
    fn tick<const FUSED: bool, const LINEAR: bool>(&mut self, z: &mut State, input: f64) -> Frame {
        self.tick_begin::<FUSED>(input);
        let mut emitted = [0.0; DECIMATED_CHANNELS];
        self.steps::<FUSED, LINEAR>(z, &mut emitted);
        self.tick_end(emitted)
    }

    /// The internal steps of one host sample: by the matrix when `LINEAR` (and it exists),
    /// else by the integrator.
    #[inline(always)]
    fn steps<const FUSED: bool, const LINEAR: bool>(
        &mut self,
        z: &mut State,
        emitted: &mut [f64; DECIMATED_CHANNELS],
    ) {
        for k in 0..self.factor {
            let (u0, uh, u1) = self.step_voltages(k);
            let (p, c, kc, h) = (&self.plant, &self.controls, &self.consts, self.step_s);
            let (next, q_dot) = match &self.linear {
                Some(map) if LINEAR => map.advance::<f64, FUSED>(p, kc, z, [u0, uh, u1]),
                _ => rk4_lanes::<f64, FUSED>(p, c, kc, z, u0, uh, u1, h),
            };
            let start = StepStart::of(z);
            *z = if self.step_end::<FUSED>(start, is_sane(&next), q_dot, emitted) {
                next
            } else {
                [0.0; N_STATE]
            };
        }
    }

    /// The start of a host sample: the smoothers advance, and the drive voltage `u` (V) is
    /// upsampled into `up_buf`.
    #[inline(always)]
    fn tick_begin<const FUSED: bool>(&mut self, input: f64) {
        let gain = self.drive.next_value();
        if self.moving_samples > 0 {
            self.moving_samples -= 1;
            self.shift.next_value();
            for s in &mut self.strength {
                s.next_value();
            }
            self.recook();
        }
        let u = input * gain;
        self.u = if u.is_finite() {
            u.clamp(-MAX_VOLTS, MAX_VOLTS)
        } else {
            0.0
        };
        self.up.push_with::<FUSED>(self.u, &mut self.up_buf);
    }

    /// Voltages at the start, middle and end of internal step `k` of this host sample: step
    /// s = M·n − 1 uses the carried half-step values, then come steps M·n … M·n + M − 2.
    #[inline(always)]
    fn step_voltages(&self, k: usize) -> (f64, f64, f64) {
        let b = &self.up_buf;
        if k == 0 {
            (self.carry[0], self.carry[1], b[0])
        } else {
            (b[2 * k - 2], b[2 * k - 1], b[2 * k])
        }
    }

    /// The end of a host sample: carry the last half step, delay, meter, and emit.
    #[inline(always)]
    fn tick_end(&mut self, emitted: [f64; DECIMATED_CHANNELS]) -> Frame {
        let m = self.factor;
        self.carry = [self.up_buf[2 * m - 2], self.up_buf[2 * m - 1]];
        let out = if self.ring_active {
            // Delay every channel but pressure by the Doppler guard (pressure is delayed by the
            // Doppler line itself).
            let delayed = self.ring[self.ring_pos];
            self.ring[self.ring_pos] = emitted;
            self.ring_pos = if self.ring_pos + 1 == self.ring.len() {
                0
            } else {
                self.ring_pos + 1
            };
            let mut o = delayed;
            o[CH_P] = emitted[CH_P];
            o
        } else {
            emitted
        };
        let [x_now, i_now, t_now] = self.emitted_state;
        let frame = Frame {
            voltage: self.voltage_delay.push(self.u),
            current: out[CH_I],
            displacement: out[CH_X],
            velocity: out[CH_V],
            pressure: out[CH_P],
            temperature_rise: self.temperature_delay.push(t_now),
        };
        self.meter_state.observe(x_now, i_now, t_now);
        if x_now < self.range_m.0 || x_now > self.range_m.1 {
            self.meter_state.out_of_range_samples += 1;
        }
        frame
    }

    /// Everything of one internal step after RK4 took the state from `start` to a new state
    /// (`sane` if it passed [`is_sane`]), with `q_dot` at the step's start: the Doppler line,
    /// the decimator, the emission, and the guard. Returns whether the new state is to be
    /// kept; if not, the state and the filters have been reset to rest and the divergence
    /// counted.
    #[inline(always)]
    fn step_end<const FUSED: bool>(
        &mut self,
        start: StepStart,
        sane: bool,
        q_dot: f64,
        emitted: &mut [f64; DECIMATED_CHANNELS],
    ) -> bool {
        // The Doppler line only feeds the pressure: without that output it stands still.
        let pressure = if self.outputs[CH_P] {
            let doppler = self.controls.strength[Effect::Doppler.index()];
            self.radiation.pressure(q_dot, start.x, doppler)
        } else {
            0.0
        };
        let mut frame = [0.0; DECIMATED_CHANNELS];
        frame[CH_I] = start.i;
        frame[CH_X] = start.x;
        frame[CH_V] = start.v;
        frame[CH_P] = pressure;
        self.dec.push(frame);
        if self.phase == 0 {
            *emitted = self.dec.output_masked_with::<FUSED>(self.outputs);
            self.emitted_state = [start.x, start.i, start.t];
        }
        self.phase = if self.phase + 1 == self.factor {
            0
        } else {
            self.phase + 1
        };
        if !sane {
            self.z = [0.0; N_STATE];
            self.meter_state.divergences = self.meter_state.divergences.saturating_add(1);
            if self.give_up.after_reset(self.meter_state.divergences) {
                self.clear_history();
            }
            self.phase = if self.phase == 0 {
                self.factor - 1
            } else {
                self.phase - 1
            };
            *emitted = [0.0; DECIMATED_CHANNELS];
            self.emitted_state = [0.0; 3];
        }
        sane
    }

    /// Whether `self` and `other` step as one pair in [`process_pair`] now: the same speaker
    /// model, rate and build, and controls in lock step (equal now, and moving the same way).
    pub fn can_pair(&self, other: &Processor) -> bool {
        self.model == other.model
            && !self.give_up.halted
            && !other.give_up.halted
            && self.factor == other.factor
            && self.step_s == other.step_s
            && self.fused == other.fused
            && self.controls == other.controls
            && self.strength == other.strength
            && self.shift == other.shift
            && self.moving_samples == other.moving_samples
            && self.linear.is_some() == other.linear.is_some()
    }
}

/// Processes one block of two processors, e.g. the left and right speakers of a stereo
/// plugin: the same as `a.process(input_a, out_a)` followed by `b.process(input_b, out_b)`,
/// bit for bit, but when both run the same speaker model at the same rate with the same
/// controls (strengths and coil shift; the drive gains may differ) their states step as the
/// two lanes of one vector ([`F64x2`]), which costs little more than one processor. Otherwise
/// (or if the block lengths differ) they run one after the other. Never allocates, locks or
/// panics.
pub fn process_pair(
    a: &mut Processor,
    b: &mut Processor,
    input_a: &[f32],
    input_b: &[f32],
    out_a: &mut [Frame],
    out_b: &mut [Frame],
) {
    let n = input_a.len().min(out_a.len());
    if !a.can_pair(b) || input_b.len().min(out_b.len()) != n {
        a.process(input_a, out_a);
        b.process(input_b, out_b);
        return;
    }
    let (input_a, input_b, out_a, out_b) = (
        &input_a[..n],
        &input_b[..n],
        &mut out_a[..n],
        &mut out_b[..n],
    );
    // As in `Processor::process`: the matrix serves the whole block or none of it.
    let linear = a.linear.is_some() && a.moving_samples == 0;
    #[cfg(target_arch = "x86_64")]
    if let Some(cpu) = a.fused {
        // SAFETY: `cpu` exists, so AVX2 and FMA were detected on this CPU.
        unsafe {
            if linear {
                process_pair_avx2_fma::<true>(cpu, a, b, input_a, input_b, out_a, out_b);
            } else {
                process_pair_avx2_fma::<false>(cpu, a, b, input_a, input_b, out_a, out_b);
            }
        }
    } else if linear {
        process_pair_samples::<false, true>(a, b, input_a, input_b, out_a, out_b);
    } else {
        process_pair_samples::<false, false>(a, b, input_a, input_b, out_a, out_b);
    }
    #[cfg(not(target_arch = "x86_64"))]
    if linear {
        process_pair_samples::<false, true>(a, b, input_a, input_b, out_a, out_b);
    } else {
        process_pair_samples::<false, false>(a, b, input_a, input_b, out_a, out_b);
    }
    a.meter_state.publish(&a.meters.0);
    b.meter_state.publish(&b.meters.0);
}

/// [`process_pair_samples`] compiled for AVX2 and FMA (see `Processor::process_avx2_fma`),
/// one function for each `LINEAR`.
///
/// # Safety
/// The CPU must support AVX2 and FMA, which the [`Avx2Fma`] value proves.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn process_pair_avx2_fma<const LINEAR: bool>(
    _cpu: Avx2Fma,
    a: &mut Processor,
    b: &mut Processor,
    input_a: &[f32],
    input_b: &[f32],
    out_a: &mut [Frame],
    out_b: &mut [Frame],
) {
    process_pair_samples::<true, LINEAR>(a, b, input_a, input_b, out_a, out_b);
}

/// The per-sample loop of a pair ([`Processor::can_pair`] holds, and all four slices have
/// one length): each processor's own smoothing, filters, Doppler line, guard and meters, and
/// one RK4 step on both states per internal step. The controls stay equal because both
/// smoothers start equal and advance alike.
#[inline(always)]
fn process_pair_samples<const FUSED: bool, const LINEAR: bool>(
    a: &mut Processor,
    b: &mut Processor,
    input_a: &[f32],
    input_b: &[f32],
    out_a: &mut [Frame],
    out_b: &mut [Frame],
) {
    // The pair's state lives packed for the whole block, and its constants while the
    // controls stand still.
    let mut z: [F64x2; N_STATE] = std::array::from_fn(|s| F64x2::new(a.z[s], b.z[s]));
    let mut kc = LaneConsts::<F64x2>::cook(&a.plant, &a.controls);
    for n in 0..out_a.len() {
        let moving = a.moving_samples > 0;
        a.tick_begin::<FUSED>(input_a[n] as f64);
        b.tick_begin::<FUSED>(input_b[n] as f64);
        if moving {
            kc = LaneConsts::cook(&a.plant, &a.controls);
        }
        let mut emitted_a = [0.0; DECIMATED_CHANNELS];
        let mut emitted_b = [0.0; DECIMATED_CHANNELS];
        for k in 0..a.factor {
            let (ua0, uah, ua1) = a.step_voltages(k);
            let (ub0, ubh, ub1) = b.step_voltages(k);
            let u = [
                F64x2::new(ua0, ub0),
                F64x2::new(uah, ubh),
                F64x2::new(ua1, ub1),
            ];
            // Equal controls (`can_pair`): `b`'s map is `a`'s.
            let (next, q_dot) = match &a.linear {
                Some(map) if LINEAR => map.advance::<F64x2, FUSED>(&a.plant, &kc, &z, u),
                _ => {
                    let (p, c) = (&a.plant, &a.controls);
                    rk4_lanes::<F64x2, FUSED>(p, c, &kc, &z, u[0], u[1], u[2], a.step_s)
                }
            };
            let sane = sane_lanes(&next);
            let keep_a = a.step_end::<FUSED>(
                StepStart::lane(&z, 0),
                sane[0],
                q_dot.lane(0),
                &mut emitted_a,
            );
            let keep_b = b.step_end::<FUSED>(
                StepStart::lane(&z, 1),
                sane[1],
                q_dot.lane(1),
                &mut emitted_b,
            );
            z = next;
            for (lane, keep) in [keep_a, keep_b].into_iter().enumerate() {
                if !keep {
                    z.iter_mut().for_each(|v| {
                        let mut both = v.to_array();
                        both[lane] = 0.0;
                        *v = F64x2::new(both[0], both[1]);
                    });
                }
            }
        }
        out_a[n] = a.tick_end(emitted_a);
        out_b[n] = b.tick_end(emitted_b);
    }
    a.z = std::array::from_fn(|s| z[s].lane(0));
    b.z = std::array::from_fn(|s| z[s].lane(1));
}

/// What the per-step bookkeeping reads of the state at a step's start.
#[derive(Clone, Copy)]
struct StepStart {
    /// Displacement (m).
    x: f64,
    /// Current (A).
    i: f64,
    /// Velocity (m/s).
    v: f64,
    /// Coil temperature rise (K).
    t: f64,
}

impl StepStart {
    #[inline(always)]
    fn of(z: &State) -> StepStart {
        StepStart {
            x: z[idx::X],
            i: z[idx::I],
            v: z[idx::V],
            t: z[idx::TV],
        }
    }

    #[inline(always)]
    fn lane(z: &[F64x2; N_STATE], lane: usize) -> StepStart {
        StepStart {
            x: z[idx::X].lane(lane),
            i: z[idx::I].lane(lane),
            v: z[idx::V].lane(lane),
            t: z[idx::TV].lane(lane),
        }
    }
}

/// Whether each lane of a pair's state is sane ([`is_sane`]).
#[inline(always)]
fn sane_lanes(z: &[F64x2; N_STATE]) -> [bool; 2] {
    let mut sum = z[0];
    for v in &z[1..] {
        sum = sum + *v;
    }
    std::array::from_fn(|l| {
        sum.lane(l).is_finite()
            && z[idx::X].lane(l).abs() < ABSURD_X_M
            && z[idx::I].lane(l).abs() < ABSURD_I_A
            && z[idx::I2].lane(l).abs() < ABSURD_I_A
            && z[idx::TV].lane(l).abs() < ABSURD_T_K
    })
}

/// Whether a state may be kept: every variable finite (their sum is finite only then; an
/// overflow of the sum to ±∞ is absurd as well) and x, i, i2, ΔT_v within the absurd limits.
#[inline(always)]
fn is_sane(z: &State) -> bool {
    let mut sum = z[0];
    for v in &z[1..] {
        sum += *v;
    }
    sum.is_finite()
        && z[idx::X].abs() < ABSURD_X_M
        && z[idx::I].abs() < ABSURD_I_A
        && z[idx::I2].abs() < ABSURD_I_A
        && z[idx::TV].abs() < ABSURD_T_K
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{Enclosure, Strengths};

    /// Per channel (current, displacement, velocity, pressure, temperature rise): the largest
    /// difference between `a` and `b`, and the peak of `b`.
    fn channel_differences(a: &[Frame], b: &[Frame]) -> [(f64, f64); 5] {
        let channels: [fn(&Frame) -> f64; 5] = [
            |f| f.current,
            |f| f.displacement,
            |f| f.velocity,
            |f| f.pressure,
            |f| f.temperature_rise,
        ];
        channels.map(|get| {
            let peak = b.iter().map(|f| get(f).abs()).fold(0.0, f64::max);
            let worst = a
                .iter()
                .zip(b)
                .map(|(x, y)| (get(x) - get(y)).abs())
                .fold(0.0, f64::max);
            (worst, peak)
        })
    }

    /// With the coil at rest position Bl(x) comes from the shared curve table, with any shift
    /// from its own table at x + shift: a shift of a nanometre must change nothing but the
    /// rounding (a wrong column or a stale flag would change everything).
    #[test]
    fn bl_from_the_shared_table_equals_bl_from_its_own() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("presets/driver-a.toml");
        let speaker = Speaker::from_preset_file(&path).unwrap();
        let render = |shift_m: f64| {
            let mut p = Processor::new(&speaker, &ProcessorConfig::new(48_000.0)).unwrap();
            p.set_strengths(Strengths::all());
            p.set_drive_gain(15.0);
            p.set_coil_shift_m(shift_m);
            p.snap_controls();
            assert_eq!(p.controls.bl_in_table, shift_m == 0.0);
            let input: Vec<f32> = (0..9_600)
                .map(|n| (2.0 * std::f64::consts::PI * 70.0 * n as f64 / 48_000.0).sin() as f32)
                .collect();
            let mut out = vec![Frame::default(); input.len()];
            p.process(&input, &mut out);
            out
        };
        let (rest, shifted) = (render(0.0), render(1e-9));
        let peak = rest.iter().map(|f| f.current.abs()).fold(0.0, f64::max);
        let worst = rest
            .iter()
            .zip(&shifted)
            .map(|(a, b)| (a.current - b.current).abs())
            .fold(0.0, f64::max);
        assert!(peak > 1.0 && worst < 1e-6 * peak, "{worst:e} of {peak:e}");
    }

    /// The AVX2 + FMA variant must be the portable loop packed wider with fused multiply-adds,
    /// not a different computation: every output equal to rounding (a swapped operand or a
    /// missing term would differ by orders of magnitude more).
    #[test]
    fn fused_and_portable_loops_agree_to_rounding() {
        if Avx2Fma::detect().is_none() {
            return; // nothing to compare on this CPU
        }
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("presets/driver-b.toml");
        let mut speaker = Speaker::from_preset_file(&path).unwrap();
        let render = |speaker: &Speaker, factor: u32, fused: bool| {
            let mut config = ProcessorConfig::new(48_000.0);
            config.oversampling = Oversampling::Factor(factor);
            let mut p = Processor::new(speaker, &config).unwrap();
            p.fused = if fused { Avx2Fma::detect() } else { None };
            p.set_strengths(Strengths::all());
            p.snap_controls();
            let input: Vec<f32> = (0..4_000)
                .map(|n| {
                    let t = n as f64 / 48_000.0;
                    (6.0 * (2.0 * std::f64::consts::PI * 35.0 * t).sin()
                        + 2.0 * (2.0 * std::f64::consts::PI * 2_900.0 * t).sin())
                        as f32
                })
                .collect();
            let mut out = vec![Frame::default(); input.len()];
            p.process(&input[..1_000], &mut out[..1_000]);
            p.set_strength(Effect::Bl, 0.3); // a control ramp inside the run
            p.process(&input[1_000..], &mut out[1_000..]);
            out
        };
        // Per channel: the largest difference relative to the channel's peak, and whether any
        // bit differs (it must: else the fused build did not run).
        let compare = |a: &[Frame], b: &[Frame], case: &str| {
            for (k, (worst, peak)) in channel_differences(a, b).into_iter().enumerate() {
                assert!(
                    peak > 0.0 && worst <= 1e-9 * peak,
                    "{case} channel {k}: {worst:e} of {peak:e}"
                );
            }
            assert!(a != b, "{case}: the fused build gave the portable bits");
        };
        for factor in [1, 2, 4] {
            let (fused, portable) = (
                render(&speaker, factor, true),
                render(&speaker, factor, false),
            );
            compare(&fused, &portable, &format!("factor {factor}"));
        }
        speaker.enclosure = Enclosure::InfiniteBaffle;
        let (fused, portable) = (render(&speaker, 2, true), render(&speaker, 2, false));
        compare(&fused, &portable, "infinite baffle");
    }

    /// The portable build of the pair (the fused one is tested in tests/engine_realtime.rs):
    /// each lane equals its processor run alone, bit for bit.
    #[test]
    fn portable_pair_equals_two_processors() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("presets/driver-b.toml");
        let speaker = Speaker::from_preset_file(&path).unwrap();
        let make = |volts: f64| {
            let mut p = Processor::new(&speaker, &ProcessorConfig::new(48_000.0)).unwrap();
            p.fused = None;
            p.set_strengths(Strengths::all());
            p.set_drive_gain(volts);
            p.snap_controls();
            p
        };
        let (mut a, mut b, mut a1, mut b1) = (make(12.0), make(3.0), make(12.0), make(3.0));
        assert!(a.can_pair(&b));
        let tone = |f: f64| -> Vec<f32> {
            (0..4_000)
                .map(|n| (2.0 * std::f64::consts::PI * f * n as f64 / 48_000.0).sin() as f32)
                .collect()
        };
        let (in_a, in_b) = (tone(55.0), tone(2_345.0));
        let mut out = [(); 4].map(|_| vec![Frame::default(); 4_000]);
        let [pa, pb, sa, sb] = &mut out;
        for (k, r) in (0..4_000).step_by(64).map(|s| s..s + 64).enumerate() {
            if k == 5 {
                for p in [&mut a, &mut b, &mut a1, &mut b1] {
                    p.set_strength(Effect::Kms, 0.5);
                }
            }
            let r = r.start..r.end.min(4_000);
            process_pair(
                &mut a,
                &mut b,
                &in_a[r.clone()],
                &in_b[r.clone()],
                &mut pa[r.clone()],
                &mut pb[r.clone()],
            );
            a1.process(&in_a[r.clone()], &mut sa[r.clone()]);
            b1.process(&in_b[r.clone()], &mut sb[r.clone()]);
        }
        assert!(pa == sa && pb == sb);
        assert!(pa != pb);
    }

    /// With every effect off but Doppler (which acts outside the state equations) the
    /// processor steps the matrix of [`LinearStep`]; every channel, the coil temperature
    /// included, is the integrator's to 1e-10 of its peak, through a drive ramp and at 1× and
    /// 2×, for a baffle, Driver B's creep and a vented box; an effect switched on leaves the
    /// matrix at once, and back off returns to it after the ramp. A pair steps its lanes
    /// with the map bit for bit as each processor alone. A wrong stage current (the heat), a
    /// missing q̇ term (the pressure) or a dropped variable would show orders above it.
    #[test]
    fn the_linear_map_is_the_integrator() {
        let preset = |name: &str| {
            let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
                .join(format!("presets/{name}.toml"));
            Speaker::from_preset_file(&path).unwrap()
        };
        let mut vented = preset("driver-a");
        let chamber = crate::model::Chamber {
            volume_m3: 0.05,
            leak_r_al: Some(2.0e5),
            absorption_r_ab: 3.0e3,
        };
        let port = crate::model::Port::tuned(&chamber, 35.0, 8.0);
        vented.enclosure = Enclosure::Vented(chamber, port);
        let mut off = Strengths::none();
        off.set(Effect::Doppler, 1.0);
        let n = 9_600;
        let input: Vec<f32> = (0..n)
            .map(|k| {
                let t = k as f64 / 48_000.0;
                let w = 2.0 * std::f64::consts::PI;
                (0.7 * (w * 40.0 * t).sin() + 0.3 * (w * 3_100.0 * t).sin()) as f32
            })
            .collect();
        for (name, speaker) in [
            ("driver-a", preset("driver-a")),
            ("driver-b", preset("driver-b")),
            ("vented", vented),
        ] {
            for factor in [1, 2] {
                let make = |allowed: bool| {
                    let mut config = ProcessorConfig::new(48_000.0);
                    config.oversampling = Oversampling::Factor(factor);
                    let mut p = Processor::new(&speaker, &config).unwrap();
                    p.linear_allowed = allowed;
                    p.set_strengths(off);
                    p.set_drive_gain(14.0);
                    p.snap_controls();
                    assert_eq!(p.linear.is_some(), allowed, "{name}");
                    p
                };
                let render = |allowed: bool| {
                    let mut p = make(allowed);
                    let mut out = vec![Frame::default(); n];
                    p.process(&input[..3_000], &mut out[..3_000]);
                    p.set_drive_gain(20.0);
                    p.process(&input[3_000..], &mut out[3_000..]);
                    assert_eq!(p.linear.is_some(), allowed, "{name}: after the ramp");
                    out
                };
                let (mapped, exact) = (render(true), render(false));
                let differences = channel_differences(&mapped, &exact);
                for (k, (worst, peak)) in differences.into_iter().enumerate() {
                    assert!(
                        peak > 0.0 && worst <= 1e-10 * peak,
                        "{name} {factor}x channel {k}: {worst:e} of {peak:e}"
                    );
                }
                // An effect on leaves the map during its ramp and after; off again, back.
                let mut p = make(true);
                let mut out = vec![Frame::default(); 2_000];
                p.set_strength(Effect::Kms, 1.0);
                p.process(&input[..1_000], &mut out[..1_000]);
                assert!(p.linear.is_none(), "{name}: Kms on");
                p.set_strength(Effect::Kms, 0.0);
                p.process(&input[..2_000], &mut out);
                assert!(p.linear.is_some(), "{name}: Kms off again");
                // A pair with the map: each lane as its processor alone.
                let (mut a, mut b, mut a1, mut b1) =
                    (make(true), make(true), make(true), make(true));
                b.set_drive_gain(3.0);
                b1.set_drive_gain(3.0);
                assert!(a.can_pair(&b));
                let mut o = [(); 4].map(|_| vec![Frame::default(); 2_000]);
                let [pa, pb, sa, sb] = &mut o;
                let other: Vec<f32> = input[..2_000].iter().rev().copied().collect();
                process_pair(&mut a, &mut b, &input[..2_000], &other, pa, pb);
                a1.process(&input[..2_000], sa);
                b1.process(&other, sb);
                assert!(pa == sa && pb == sb, "{name}: pair");
            }
        }
    }

    /// Without the pressure output the Doppler line stands still (a fit to current and
    /// displacement spares it): the other channels are bit for bit those of a processor with
    /// every output, and the pressure switched back on restarts from a silent line, so after
    /// the line's and the decimator's lengths it is again bit for bit the pressure of a
    /// processor that always had it (the line holds q̇ only; the state never depends on it).
    #[test]
    fn the_pressure_output_off_changes_no_other_channel() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("presets/driver-b.toml");
        let speaker = Speaker::from_preset_file(&path).unwrap();
        let make = || {
            let mut p = Processor::new(&speaker, &ProcessorConfig::new(48_000.0)).unwrap();
            p.set_strengths(Strengths::all());
            p.set_drive_gain(8.0);
            p.snap_controls();
            p
        };
        let n = 6_000;
        let input: Vec<f32> = (0..n)
            .map(|k| (2.0 * std::f64::consts::PI * 45.0 * k as f64 / 48_000.0).sin() as f32)
            .collect();
        let (mut all, mut some) = (make(), make());
        some.set_outputs(&[Output::Current, Output::Displacement, Output::Velocity]);
        let (mut a, mut b) = (vec![Frame::default(); n], vec![Frame::default(); n]);
        let half = n / 2;
        all.process(&input, &mut a);
        some.process(&input[..half], &mut b[..half]);
        some.set_outputs(&[
            Output::Current,
            Output::Displacement,
            Output::Velocity,
            Output::Pressure,
        ]);
        some.process(&input[half..], &mut b[half..]);
        for k in 0..n {
            assert_eq!(
                (a[k].current, a[k].displacement, a[k].velocity),
                (b[k].current, b[k].displacement, b[k].velocity),
                "sample {k}"
            );
        }
        assert!(b[..half].iter().all(|f| f.pressure == 0.0));
        assert!(a[half..].iter().any(|f| f.pressure != 0.0));
        // The line's length, then the decimator's window, in host samples.
        let settled =
            half + (all.radiation.max_delay() as usize + 4) / all.factor + DOWN_TAPS_PER_PHASE + 2;
        assert!(settled < n);
        for k in settled..n {
            assert_eq!(a[k].pressure, b[k].pressure, "pressure at sample {k}");
        }
    }
}
