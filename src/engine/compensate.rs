//! Nonlinear compensation from the model (issue 16): the drive voltage that makes the speaker
//! move as its *reference* model would — the same model with the compensated effects switched
//! off — by exact input–output linearisation of the state equations (Klippel's mirror filter,
//! derived for this model in docs/compensation.md).
//!
//! How, at each internal instant (the host rate times the model's stability factor):
//!
//! 1. The reference model (the compensator's model with each compensated effect's strength
//!    lowered by its compensation strength) is integrated (RK4) on the input: it gives the
//!    desired motion x_d, v_d and acceleration a_d. While that model is linear in its motion
//!    (every effect that acts compensated) and the controls stand still, its RK4 step runs as
//!    one matrix ([`LinearStep`], the same step to rounding).
//! 2. The speaker's other states (the L2 current i2, the creep deflections, the box and port,
//!    the coil and magnet temperatures) are integrated by Heun's method *along the desired
//!    motion*: they are what the speaker's states will be once it moves so.
//! 3. The current is solved from the mechanical equation: the speaker's dv/dt at
//!    (x_d, v_d, i, the states of 2.) equals a_d. The equation is [`dynamics::derivative`]'s
//!    own, so every force term (Bl(x), bf(x)·i, the reluctance force, Kms(x), creep, the box)
//!    is inverted where it is written (dv/dt is quadratic in the current but for Le(i): its
//!    root on the branch through 0, one Newton step with Le(i); where there is no root, the
//!    motor cannot give the force and the drive falls back).
//! 4. The voltage is solved from the electrical equation: di/dt of the current of 3. (a
//!    central difference, one instant of latency) equals the speaker's di/dt, which is affine
//!    in the voltage (Re(T), Le(x)·g(i), the motional Le'(x)·v·i, R2(x)·(i − i2), Bl(x)·v).
//!
//! Doppler is compensated by time-warping the desired motion: the reference runs `delay` host
//! samples ahead of the inverse, and the inverse reads its acceleration earlier by `x/c`,
//! with x where the cone will be when the sound is received (the engine reads the cone's
//! position then: model.md, p(t) = ρ/(2πr)·q̇(t − D0 + x(t)/c)), displacement and velocity
//! kept consistent with it ([`doppler_spring_hz`]). The cone then emits at τ what the
//! reference emits at τ − x/c, and the listener hears the reference delayed by a constant.
//!
//! The compensator is open loop: it never measures the speaker, so a model mismatch can only
//! leave distortion, never make the loop unstable. Where the inverse needs more than the
//! amplifier's voltage or current, the drive is blended back toward the uncompensated drive
//! just enough (the blend releases over [`LIMIT_RELEASE_MS`]), and the samples are counted.
//!
//! Real-time contract: [`Compensator::process`] never allocates, locks or panics; non-finite
//! input is silence; a non-finite internal result resets the compensator and passes the
//! uncompensated drive; the latency is [`Compensator::latency_samples`].

use super::cpu::Avx2Fma;
use super::doppler::DOPPLER_GUARD_M;
use super::dynamics::{
    accel_per_current, current_rate_per_volt, curves_at, derivative_lanes, derivative_with_curves,
    idx, Controls, Curves, LaneConsts, Plant, State, N_STATE,
};
use super::integrator::rk4_lanes_from;
use super::linear_step::LinearStep;
use super::processor::{EngineError, ProcessorConfig};
use super::smoothing::Smoother;
use super::stability;
use crate::model::{Effect, Speaker, Strengths, EFFECT_COUNT, SPEED_OF_SOUND_M_S};

/// How fast the blend toward the uncompensated drive returns once the amplifier's limits
/// allow the full compensation again (ms).
pub(crate) const LIMIT_RELEASE_MS: f64 = 5.0;

/// Ramp of a compensation strength or of [`Compensator::set_enabled`] (ms).
pub(crate) const STRENGTH_RAMP_MS: f64 = 20.0;

/// Lowest corner of the spring that keeps the Doppler warp's change of the desired
/// displacement from drifting (Hz); see [`doppler_spring_hz`].
pub(crate) const DOPPLER_SPRING_HZ: f64 = 2.0;

/// The corner of that spring as a fraction of the driver's resonance (when above
/// [`DOPPLER_SPRING_HZ`]); see [`doppler_spring_hz`].
pub(crate) const DOPPLER_SPRING_PER_RESONANCE: f64 = 1.0 / 16.0;

/// The corner (Hz) of the spring of the Doppler warp for a driver whose resonance is
/// `resonance_hz`: 1/16 of the resonance, at least 2 Hz (the paper's woofers, resonances near
/// 30 Hz, get 2 Hz). Far below the band where Doppler matters, so that there the change of the
/// displacement is the double integral of the warped acceleration; not lower, because the
/// warp's acceleration has a slow part (the engine reads the cone's position at reception, so
/// −⟨a·v(t + r/c)⟩/c is not zero), which the spring turns into a displacement offset of that
/// part over ω² until its mean is removed. Relative to the motion that offset grows as
/// f³·X/(c·f_spring²): with 2 Hz, a 25 mm tweeter (resonance 1.5 kHz) at 3 kHz and 1 V is
/// pushed 1.5 mm off, 300 times its excursion, where Bl(x) changes sign and the inverse runs
/// away; with 94 Hz the offset is 1/2,200 of that, and the compensated drive stays within 1 V
/// of the plain one at 3 V while the pressure's HD2 falls by more than 20 dB
/// (tests/compensate.rs, `a_tweeters_doppler_compensation_stays_bounded_and_works`).
pub(crate) fn doppler_spring_hz(resonance_hz: f64) -> f64 {
    (DOPPLER_SPRING_PER_RESONANCE * resonance_hz).max(DOPPLER_SPRING_HZ)
}

/// Largest current the compensator will ask for (A): beyond it the model is being asked for
/// something no amplifier gives.
const CURRENT_CAP_A: f64 = 1.0e3;

/// The settings of a compensator.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CompensateSettings {
    /// How much of each effect is removed, in `[0, 1]` (1: the speaker moves as if the effect
    /// were off; 0: not compensated).
    pub strength: Strengths,
    /// Largest voltage the amplifier gives (V, peak), > 0; `f64::INFINITY`: no limit.
    pub max_volts: f64,
    /// Largest current the amplifier gives (A, peak), > 0; `f64::INFINITY`: no limit.
    pub max_amps: f64,
}

impl Default for CompensateSettings {
    fn default() -> Self {
        CompensateSettings {
            strength: Strengths::all(),
            max_volts: f64::INFINITY,
            max_amps: f64::INFINITY,
        }
    }
}

/// A compensation setting that is not usable: which one and why.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("compensation setting `{field}`: {reason}")]
pub struct CompensateError {
    /// The setting (`effects`, `max_volts`, `max_amps`, or the text's item).
    pub field: String,
    /// What is wrong.
    pub(crate) reason: String,
}

fn bad(field: &str, reason: impl Into<String>) -> CompensateError {
    CompensateError {
        field: field.into(),
        reason: reason.into(),
    }
}

impl CompensateSettings {
    /// Parses the compensated effects: `all`, or a comma list of effect keys, each optionally
    /// with a strength (`bl,kms=0.5,le`). Effects not named are not compensated.
    pub fn parse_effects(text: &str) -> Result<Strengths, CompensateError> {
        let text = text.trim();
        if text.is_empty() || text.eq_ignore_ascii_case("all") {
            return Ok(Strengths::all());
        }
        let mut s = Strengths::none();
        for item in text.split(',').map(str::trim).filter(|i| !i.is_empty()) {
            let (key, value) = match item.split_once('=') {
                Some((k, v)) => (k.trim(), Some(v.trim())),
                None => (item, None),
            };
            let effect = Effect::from_key(key).ok_or_else(|| {
                bad(
                    "effects",
                    crate::model::UnknownEffect { key: key.into() }.to_string(),
                )
            })?;
            let strength = match value {
                None => 1.0,
                Some(v) => v
                    .parse::<f64>()
                    .ok()
                    .filter(|v| (0.0..=1.0).contains(v))
                    .ok_or_else(|| {
                        bad(
                            key,
                            format!("strength `{v}` must be a number within [0, 1]"),
                        )
                    })?,
            };
            s = s.with(effect, strength);
        }
        Ok(s)
    }

    /// Parses the amplifier's limits `60V,20A` (either may be left out) into `self`.
    pub fn parse_amplifier(mut self, text: &str) -> Result<CompensateSettings, CompensateError> {
        for item in text.split(',').map(str::trim).filter(|i| !i.is_empty()) {
            let lower = item.to_ascii_lowercase();
            let (field, number) = if let Some(n) = lower.strip_suffix('v') {
                ("max_volts", n)
            } else if let Some(n) = lower.strip_suffix('a') {
                ("max_amps", n)
            } else {
                return Err(bad(item, "write a voltage or a current, e.g. 60V,20A"));
            };
            let value = number
                .trim()
                .parse::<f64>()
                .map_err(|_| bad(field, format!("`{item}` is not a number")))?;
            if field == "max_volts" {
                self.max_volts = value;
            } else {
                self.max_amps = value;
            }
        }
        self.validate()?;
        Ok(self)
    }

    /// Refuses settings the compensator cannot honour, naming the setting.
    pub(crate) fn validate(&self) -> Result<(), CompensateError> {
        for (field, v) in [("max_volts", self.max_volts), ("max_amps", self.max_amps)] {
            if v.is_nan() || v <= 0.0 {
                return Err(bad(field, format!("must be > 0, is {v}")));
            }
        }
        for e in Effect::ALL {
            let s = self.strength.get(e);
            if !(0.0..=1.0).contains(&s) {
                return Err(bad(
                    e.key(),
                    format!("strength must be within [0, 1], is {s}"),
                ));
            }
        }
        Ok(())
    }
}

/// What the solve of one instant leaves for the voltage of that instant.
#[derive(Clone, Copy, Debug, Default)]
struct Instant {
    /// The current the speaker must carry (A).
    current_a: f64,
    /// The speaker's di/dt at 0 V (A/s) and its rise per volt (A/(s·V)).
    di_at_0v: f64,
    di_per_volt: f64,
}

/// The compensator. See the module docs.
pub struct Compensator {
    plant: Plant,
    /// The speaker's strengths (as played) and the compensation strengths (smoothed).
    speaker: [Smoother; EFFECT_COUNT],
    comp: [Smoother; EFFECT_COUNT],
    full: Controls,
    reference: Controls,
    kc_full: LaneConsts<f64>,
    kc_reference: LaneConsts<f64>,
    /// Doppler warp (samples per metre of x), 0 when Doppler is not compensated.
    warp_samples_per_m: f64,
    /// Corner of the warp's spring (rad/s), [`doppler_spring_hz`].
    doppler_spring_w: f64,
    /// Internal steps per host sample and their length (s).
    substeps: usize,
    h_s: f64,
    /// Reference state and the drive it was last fed (V).
    z_ref: State,
    u_ref: f64,
    /// The reference's rates at `z_ref` and the voltage they were taken at (V): the next
    /// step's first stage when it starts at that voltage (`None` after the controls moved).
    k_ref: Option<(f64, State)>,
    /// The reference's step as a matrix while it is linear in its motion and its controls
    /// stand still (every effect that acts compensated): the same step to rounding, at a
    /// fraction of the cost ([`LinearStep`]).
    linear: Option<LinearStep>,
    /// Tests: never use the matrix step.
    #[cfg(test)]
    no_linear_step: bool,
    /// The reference's trajectory (x, v, a) of the last internal instants, newest at
    /// `traj_pos`: the inverse reads it `delay` host samples back, time-warped for Doppler.
    traj: Vec<[f64; 3]>,
    traj_pos: usize,
    /// The Doppler warp's change of the desired displacement (m) and velocity (m/s).
    dx: f64,
    dv: f64,
    /// The slow mean of the warp's change of acceleration (m/s²).
    da_mean: f64,
    /// The speaker's states along the desired motion, and their rates.
    shadow: State,
    shadow_rate: State,
    /// The last two internal instants (older first).
    last: [Instant; 2],
    /// The instant of the host sample waiting for the next current (one instant of latency).
    pending: Instant,
    pending_before_a: f64,
    /// Input ring (V, host rate) for the uncompensated drive, `delay + 1` samples back.
    ring: Vec<f64>,
    pos: usize,
    /// How far the inverse runs behind the reference (host samples), the largest Doppler warp
    /// (host samples), and the delay (host samples) from the emission of a sound to the
    /// instant the engine reads the cone's position for it.
    delay: usize,
    warp: usize,
    reception: f64,
    /// Amplifier limits, the blend toward the uncompensated drive (1 = fully compensated) and
    /// its per-sample release.
    max_volts: f64,
    max_amps: f64,
    blend: f64,
    blend_release: f64,
    limited_samples: u64,
    /// Whether an instant of this host sample asked for more force than the motor gives.
    unreached: bool,
    /// Crossfade of [`Compensator::set_enabled`].
    mix: Smoother,
    /// Whether a strength is ramping (the controls are cooked anew each sample until none is).
    controls_moving: bool,
    /// `Some` when this CPU has AVX2 and FMA: the compensator then runs the fused build, as
    /// the engine does (the same operations, every multiply-add rounded once).
    fused: Option<Avx2Fma>,
}

impl Compensator {
    /// A compensator for a speaker modelled by `model`, played with `strengths` by an engine
    /// configured as `speaker_config` (its sample rate; whether its pressure carries the
    /// propagation delay r/c, which sets when the cone's position is read for the Doppler
    /// effect). Allocates.
    pub fn new(
        model: &Speaker,
        strengths: Strengths,
        speaker_config: &ProcessorConfig,
        settings: &CompensateSettings,
    ) -> Result<Compensator, EngineError> {
        let sample_rate_hz = speaker_config.sample_rate_hz;
        model.validate().map_err(EngineError::InvalidSpeaker)?;
        settings
            .validate()
            .map_err(|e| EngineError::InvalidConfig(e.to_string()))?;
        let fs = sample_rate_hz;
        if !(fs.is_finite() && (1_000.0..=1_000_000.0).contains(&fs)) {
            return Err(EngineError::InvalidConfig(format!(
                "sample_rate_hz must be within 1 kHz … 1 MHz, is {fs}"
            )));
        }
        let plant = Plant::new(model);
        let resonance_hz = (plant.rest[0] * plant.inv_mms).sqrt() / (2.0 * std::f64::consts::PI);
        let all_on = Controls::cook(&plant, [1.0; EFFECT_COUNT], 0.0);
        let range = (model.bl.range_m().0, model.bl.range_m().1);
        let rho = stability::max_eigenvalue_per_s(&plant, &all_on, range);
        let substeps = stability::required_factor(rho, fs, 1) as usize;
        let (reception, warp, delay) = Self::delays(model, speaker_config);
        let ramp = (STRENGTH_RAMP_MS * 1e-3 * fs).round() as u32;
        let mut comp = [Smoother::new(0.0, ramp); EFFECT_COUNT];
        for e in Effect::ALL {
            comp[e.index()] = Smoother::new(settings.strength.get(e), ramp);
        }
        let mut c = Compensator {
            kc_full: LaneConsts::cook(&plant, &all_on),
            kc_reference: LaneConsts::cook(&plant, &all_on),
            full: all_on,
            reference: all_on,
            plant,
            speaker: std::array::from_fn(|k| Smoother::new(strengths.get(Effect::ALL[k]), ramp)),
            comp,
            warp_samples_per_m: 0.0,
            doppler_spring_w: 2.0 * std::f64::consts::PI * doppler_spring_hz(resonance_hz),
            substeps,
            h_s: 1.0 / (substeps as f64 * fs),
            z_ref: [0.0; N_STATE],
            u_ref: 0.0,
            k_ref: None,
            linear: None,
            #[cfg(test)]
            no_linear_step: false,
            traj: vec![[0.0; 3]; substeps * (delay + warp + 4)],
            traj_pos: 0,
            dx: 0.0,
            dv: 0.0,
            da_mean: 0.0,
            shadow: [0.0; N_STATE],
            shadow_rate: [0.0; N_STATE],
            last: [Instant::default(); 2],
            pending: Instant::default(),
            pending_before_a: 0.0,
            ring: vec![0.0; delay + 2],
            pos: 0,
            delay,
            warp,
            reception,
            max_volts: settings.max_volts,
            max_amps: settings.max_amps,
            blend: 1.0,
            blend_release: 1.0 / (LIMIT_RELEASE_MS * 1e-3 * fs).max(1.0),
            limited_samples: 0,
            unreached: false,
            mix: Smoother::new(1.0, ramp),
            controls_moving: false,
            fused: Avx2Fma::detect(),
        };
        c.recook();
        c.reset();
        Ok(c)
    }

    /// (reception, largest warp, delay) in host samples: the engine reads the cone's position
    /// for the Doppler delay when the sound is received, `reception` after it was emitted
    /// (doppler.rs); the inverse runs `delay` behind the reference.
    fn delays(model: &Speaker, config: &ProcessorConfig) -> (f64, usize, usize) {
        let fs = config.sample_rate_hz;
        let reception = if config.propagation_delay {
            model.mic_distance_m.max(DOPPLER_GUARD_M) / SPEED_OF_SOUND_M_S * fs
        } else {
            (DOPPLER_GUARD_M / SPEED_OF_SOUND_M_S * fs).ceil()
        };
        let warp = (DOPPLER_GUARD_M / SPEED_OF_SOUND_M_S * fs).ceil() as usize;
        (reception, warp, reception.ceil() as usize + warp + 2)
    }

    /// [`Compensator::latency_samples`] of a compensator of `model` for an engine configured
    /// as `config`, without building one.
    pub fn latency_for(model: &Speaker, config: &ProcessorConfig) -> usize {
        Self::delays(model, config).2 + 1
    }

    /// Host samples by which the compensated drive lags the input: the Doppler warp's base
    /// delay and one sample for the current's central difference.
    pub fn latency_samples(&self) -> usize {
        self.delay + 1
    }

    /// Host samples on which the amplifier's limits made the compensator give way (since the
    /// start or the last reset): a meter.
    pub fn limited_samples(&self) -> u64 {
        self.limited_samples
    }

    /// How much of the compensation the last sample carried (0 … 1; below 1 while the
    /// amplifier's limits are reached).
    pub fn blend(&self) -> f64 {
        self.blend
    }

    /// Compensation strength of one effect, clamped to `[0, 1]`; ramped over
    /// [`STRENGTH_RAMP_MS`]; NaN ignored. Never allocates.
    pub fn set_strength(&mut self, effect: Effect, strength: f64) {
        if !strength.is_nan() {
            self.comp[effect.index()].set_target(strength.clamp(0.0, 1.0));
            self.controls_moving = true;
        }
    }

    /// The strength with which the speaker plays `effect` (what the engine was told), clamped
    /// to `[0, 1]`; ramped over [`STRENGTH_RAMP_MS`] like the engine's own controls (a plugin's
    /// smoothing); NaN ignored. Never allocates.
    pub fn set_played_strength(&mut self, effect: Effect, strength: f64) {
        if !strength.is_nan() {
            self.speaker[effect.index()].set_target(strength.clamp(0.0, 1.0));
            self.controls_moving = true;
        }
    }

    /// Whether the compensation is off and its crossfade over: the output is then the input
    /// delayed by the latency, and a host may stop running the compensator (and call
    /// [`Compensator::start_faded_in`] to take it up again).
    pub fn is_bypassed(&self) -> bool {
        self.mix.value() == 0.0 && self.mix.target() == 0.0
    }

    /// Back to rest with the compensation switched on and fading in from nothing over
    /// [`STRENGTH_RAMP_MS`] (taking it up while audio plays: the reference starts from rest,
    /// so its first milliseconds are not the steady compensation). Never allocates.
    pub fn start_faded_in(&mut self) {
        self.rest_model();
        self.mix.set_target(0.0);
        self.mix.snap();
        self.mix.set_target(1.0);
    }

    /// While bypassed and not run ([`Compensator::is_bypassed`]): keeps the input's history
    /// (V), so that [`Compensator::start_faded_in`] passes the delayed drive on seamlessly.
    /// Never allocates.
    pub fn feed_bypassed(&mut self, input: &[f32]) {
        let len = self.ring.len();
        for u in input {
            self.ring[self.pos] = if u.is_finite() { f64::from(*u) } else { 0.0 };
            self.pos = (self.pos + 1) % len;
        }
    }

    /// Switches the compensation on or off while audio runs (off: the drive is only delayed by
    /// the latency), crossfading over [`STRENGTH_RAMP_MS`]. The model keeps running either
    /// way. Never allocates.
    pub fn set_enabled(&mut self, on: bool) {
        self.mix.set_target(if on { 1.0 } else { 0.0 });
    }

    /// Returns to rest. Never allocates.
    pub fn reset(&mut self) {
        self.mix.snap();
        self.rest_model();
        self.ring.iter_mut().for_each(|v| *v = 0.0);
        self.pos = 0;
        self.limited_samples = 0;
    }

    /// The model at rest, its controls at their targets; the input's history, the meter and
    /// the crossfade kept.
    fn rest_model(&mut self) {
        for s in self.comp.iter_mut().chain(self.speaker.iter_mut()) {
            s.snap();
        }
        self.controls_moving = false;
        self.recook();
        self.settle();
        self.z_ref = [0.0; N_STATE];
        self.u_ref = 0.0;
        self.k_ref = None;
        self.shadow = [0.0; N_STATE];
        self.shadow_rate = self.rates::<false>(&self.shadow, 0.0).0;
        let shadow = self.shadow;
        let curves = self.curves::<false>(shadow[idx::X]);
        let rest = self.instant_at::<false>(&shadow, 0.0, &curves).0;
        self.last = [rest; 2];
        self.pending = rest;
        self.pending_before_a = 0.0;
        self.traj.iter_mut().for_each(|t| *t = [0.0; 3]);
        self.traj_pos = 0;
        self.dx = 0.0;
        self.dv = 0.0;
        self.da_mean = 0.0;
        self.blend = 1.0;
    }

    /// Compensates a block of drive (V): `out[k]` is the compensated drive
    /// `latency_samples()` samples earlier. Never allocates, locks or panics.
    pub fn process(&mut self, input: &[f32], out: &mut [f32]) {
        #[cfg(target_arch = "x86_64")]
        if let Some(cpu) = self.fused {
            // SAFETY: `cpu` exists, so AVX2 and FMA were detected on this CPU.
            unsafe { self.process_avx2_fma(cpu, input, out) };
            return;
        }
        self.process_samples::<false>(input, out);
    }

    /// [`Compensator::process_samples`] compiled for AVX2 and FMA (see the engine's
    /// `Processor::process_avx2_fma`).
    ///
    /// # Safety
    /// The CPU must support AVX2 and FMA, which the [`Avx2Fma`] value proves.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn process_avx2_fma(&mut self, _cpu: Avx2Fma, input: &[f32], out: &mut [f32]) {
        self.process_samples::<true>(input, out);
    }

    /// The per-sample loop; inlined, with the whole inverse, into both builds.
    #[inline(always)]
    fn process_samples<const FUSED: bool>(&mut self, input: &[f32], out: &mut [f32]) {
        for (u, o) in input.iter().zip(out.iter_mut()) {
            *o = self.tick::<FUSED>(*u) as f32;
        }
    }

    /// Cooks the speaker's and the reference's controls from the strengths.
    fn recook(&mut self) {
        let mut full = [0.0; EFFECT_COUNT];
        let mut reference = [0.0; EFFECT_COUNT];
        for e in Effect::ALL {
            let s = self.speaker[e.index()].value().clamp(0.0, 1.0);
            full[e.index()] = s;
            reference[e.index()] = s * (1.0 - self.comp[e.index()].value());
        }
        self.full = Controls::cook(&self.plant, full, 0.0);
        self.reference = Controls::cook(&self.plant, reference, 0.0);
        self.kc_full = LaneConsts::cook(&self.plant, &self.full);
        self.kc_reference = LaneConsts::cook(&self.plant, &self.reference);
        self.k_ref = None;
        if self.linear.take().is_some() {
            // The matrix step left the reference's temperatures standing; its coil is the
            // speaker's, whose temperatures the inverse has kept.
            self.z_ref[idx::TV] = self.shadow[idx::TV];
            self.z_ref[idx::TM] = self.shadow[idx::TM];
        }
        let doppler = full[Effect::Doppler.index()] - reference[Effect::Doppler.index()];
        self.warp_samples_per_m = doppler / (self.h_s * self.substeps as f64) / SPEED_OF_SOUND_M_S;
    }

    /// Once the controls stand still: the reference's matrix step, if it is linear in its
    /// motion now. About 20 integrator steps, no allocation.
    fn settle(&mut self) {
        #[cfg(test)]
        if self.no_linear_step {
            return;
        }
        self.linear = LinearStep::probe(&self.plant, &self.reference, &self.kc_reference, self.h_s);
    }

    /// The speaker's state rates at `z` under the voltage `u_v`.
    #[inline(always)]
    fn rates<const FUSED: bool>(&self, z: &State, u_v: f64) -> (State, f64) {
        derivative_lanes::<f64, FUSED>(&self.plant, &self.full, &self.kc_full, z, u_v)
    }

    /// The speaker's curves at the displacement `x_m` (m): read once per instant of the
    /// inverse, for every evaluation there.
    #[inline(always)]
    fn curves<const FUSED: bool>(&self, x_m: f64) -> Curves<f64> {
        curves_at::<f64, FUSED>(&self.plant, &self.full, x_m)
    }

    /// The electrical equation's terms at `z` (current set; `curves` at its displacement),
    /// and the state's rates at 0 V.
    #[inline(always)]
    fn instant_at<const FUSED: bool>(
        &self,
        z: &State,
        current_a: f64,
        curves: &Curves<f64>,
    ) -> (Instant, State) {
        let (p, c, kc) = (&self.plant, &self.full, &self.kc_full);
        let rates = derivative_with_curves::<f64, FUSED>(p, c, kc, z, 0.0, curves).0;
        let instant = Instant {
            current_a,
            di_at_0v: rates[idx::I],
            di_per_volt: current_rate_per_volt::<f64, FUSED>(p, c, kc, z, curves),
        };
        (instant, rates)
    }

    #[inline(always)]
    fn tick<const FUSED: bool>(&mut self, u_in: f32) -> f64 {
        if self.controls_moving {
            for s in self.comp.iter_mut().chain(self.speaker.iter_mut()) {
                s.next_value();
            }
            self.recook();
            self.controls_moving = self
                .comp
                .iter()
                .chain(&self.speaker)
                .any(Smoother::is_smoothing);
            if !self.controls_moving {
                self.settle();
            }
        }
        let u = if u_in.is_finite() {
            f64::from(u_in)
        } else {
            0.0
        };
        let len = self.ring.len();
        self.ring[self.pos] = u;
        self.pos = wrap(self.pos + 1, len);
        let uncompensated = self.ring[self.pos];

        let from = self.u_ref;
        let m = self.substeps as f64;
        let mut compensated = 0.0;
        for k in 1..=self.substeps {
            // (The last instant exactly at `u`, where the next sample's first one starts.)
            let at = |f: f64| if f == 1.0 { u } else { from + (u - from) * f };
            let kf = k as f64;
            self.advance_reference::<FUSED>(at((kf - 1.0) / m), at((kf - 0.5) / m), at(kf / m));
            self.invert::<FUSED>();
            if k == 1 {
                // The voltage of the previous host instant: its current's central difference.
                let di_dt = (self.last[1].current_a - self.pending_before_a) / (2.0 * self.h_s);
                compensated = (di_dt - self.pending.di_at_0v) / self.pending.di_per_volt;
            }
        }
        self.u_ref = u;
        self.pending = self.last[1];
        self.pending_before_a = self.last[0].current_a;

        let mix = self.mix.next_value();
        if !compensated.is_finite() || !self.shadow[idx::I].is_finite() {
            self.restart();
            return uncompensated;
        }
        self.limit(uncompensated, compensated, mix)
    }

    /// The drive blended back toward the uncompensated one where the amplifier's limits need
    /// it; counts the samples.
    fn limit(&mut self, uncompensated: f64, compensated: f64, mix: f64) -> f64 {
        let wanted = uncompensated + mix * (compensated - uncompensated);
        let mut allowed = 1.0f64;
        if wanted.abs() > self.max_volts {
            // The largest share of the correction that stays within the voltage limit (0 when
            // even the uncompensated drive exceeds it: that is then clipped).
            let room = self.max_volts - uncompensated.abs().min(self.max_volts);
            let need = (wanted - uncompensated).abs();
            allowed = allowed.min(if need > 0.0 { room / need } else { 0.0 });
        }
        let current = self.pending.current_a.abs();
        if current > self.max_amps {
            allowed = allowed.min(self.max_amps / current);
        }
        if std::mem::take(&mut self.unreached) {
            // The motor cannot give the force: no share of this inverse is right.
            allowed = 0.0;
        }
        if allowed < 1.0 {
            self.limited_samples += 1;
        }
        self.blend = allowed.min(self.blend + self.blend_release).clamp(0.0, 1.0);
        let out = uncompensated + self.blend * (wanted - uncompensated);
        out.clamp(-self.max_volts, self.max_volts)
    }

    /// After a non-finite result: back to rest, keeping the input ring and the meters.
    fn restart(&mut self) {
        self.rest_model();
        self.limited_samples += 1;
    }

    /// One internal step of the reference on the undelayed drive; its (x, v, a) go into the
    /// trajectory ring.
    #[inline(always)]
    fn advance_reference<const FUSED: bool>(&mut self, u_start: f64, u_mid: f64, u_end: f64) {
        let a = if let Some(map) = &self.linear {
            let (z, a) = map.step::<FUSED>(&self.z_ref, u_start, u_mid, u_end);
            self.z_ref = z;
            a
        } else {
            let (p, c, kc) = (&self.plant, &self.reference, &self.kc_reference);
            let h = self.h_s;
            let k1 = match self.k_ref {
                Some((u, k)) if u.to_bits() == u_start.to_bits() => k,
                _ => derivative_lanes::<f64, FUSED>(p, c, kc, &self.z_ref, u_start).0,
            };
            self.z_ref = rk4_lanes_from::<f64, FUSED>(p, c, kc, &self.z_ref, &k1, u_mid, u_end, h);
            let k_end = derivative_lanes::<f64, FUSED>(p, c, kc, &self.z_ref, u_end).0;
            self.k_ref = Some((u_end, k_end));
            k_end[idx::V]
        };
        self.traj_pos = wrap(self.traj_pos + 1, self.traj.len());
        self.traj[self.traj_pos] = [self.z_ref[idx::X], self.z_ref[idx::V], a];
    }

    /// The trajectory `back` internal instants before the newest (cubic Lagrange between
    /// instants; exact at whole instants).
    #[inline(always)]
    fn trajectory(&self, back: f64) -> [f64; 3] {
        let len = self.traj.len();
        // (Within the ring whatever the warp asked for, NaN included.)
        let back = if back.is_finite() {
            back.clamp(1.0, (len - 3) as f64)
        } else {
            1.0
        };
        let (whole, t) = (back.floor(), back - back.floor());
        // (k < len: `back` is clamped within the ring.)
        let at = |k: usize| self.traj[wrap(self.traj_pos + len - k, len)];
        let w = whole as usize;
        if t == 0.0 {
            return at(w);
        }
        let (y0, y1, y2, y3) = (at(w - 1), at(w), at(w + 1), at(w + 2));
        let (a, b, c, e) = (t + 1.0, t, t - 1.0, t - 2.0);
        let (w0, w1, w2, w3) = (
            -b * c * e / 6.0,
            a * c * e / 2.0,
            -a * b * e / 2.0,
            a * b * c / 6.0,
        );
        std::array::from_fn(|n| w0 * y0[n] + w1 * y1[n] + w2 * y2[n] + w3 * y3[n])
    }

    /// The desired motion (x, v, a) of the instant being inverted: the reference `delay` host
    /// samples back. Where Doppler is compensated, the acceleration is the reference's read
    /// earlier by `x/c` (x: the reference where the cone will be when this instant's sound is
    /// received), and the displacement and velocity are made consistent with it: the warp's
    /// change of acceleration `δa` drives `δx'' + 2ζω·δx' + ω²·δx = δa` (ω = 2π ·
    /// [`doppler_spring_hz`], ζ = 0.7; velocity Verlet; δa without its slow mean), added to
    /// the unwarped x and v, and
    /// `a = a_ref + δa − 2ζω·δv − ω²·δx` — so that x'' = a exactly, with no drift. (Reading x
    /// and v warped as well would be inconsistent with a by the warp's own size: the suspension
    /// force of that spurious x undoes the correction below resonance.)
    #[inline(always)]
    fn desired(&mut self) -> [f64; 3] {
        let m = self.substeps as f64;
        let base = self.delay as f64 * m;
        let plain = self.trajectory(base);
        if self.warp_samples_per_m == 0.0 && self.dx == 0.0 && self.dv == 0.0 {
            return plain;
        }
        let x_rx = self.trajectory(base - self.reception * m)[0];
        let warp = (self.warp_samples_per_m * x_rx).clamp(-(self.warp as f64), self.warp as f64);
        let da_full = self.trajectory(base + warp * m)[2] - plain[2];
        // Its mean is no sound (a constant acceleration is a constant pressure) but would push
        // the cone off centre: it is removed (one-pole mean at half the spring's corner).
        let w = self.doppler_spring_w;
        self.da_mean += (0.5 * w * self.h_s).min(1.0) * (da_full - self.da_mean);
        let da = da_full - self.da_mean;
        let (k1, k2, h) = (1.4 * w, w * w, self.h_s);
        let acc = |dx: f64, dv: f64| da - k1 * dv - k2 * dx;
        let a0 = acc(self.dx, self.dv);
        let dx = self.dx + h * self.dv + 0.5 * h * h * a0;
        let dv_guess = self.dv + h * a0;
        let dv = self.dv + 0.5 * h * (a0 + acc(dx, dv_guess));
        (self.dx, self.dv) = (dx, dv);
        [plain[0] + dx, plain[1] + dv, plain[2] + acc(dx, dv)]
    }

    /// One internal instant of the inverse: the speaker's states along the desired motion,
    /// the current it needs, the terms of its electrical equation.
    #[inline(always)]
    fn invert<const FUSED: bool>(&mut self) {
        let h = self.h_s;
        let [x_d, v_d, a_d] = self.desired();
        // Heun along the desired motion: predict the states, solve the current, correct.
        let active = self.plant.active_states;
        let mut z = self.shadow;
        for (zn, rn) in z[idx::I2..active]
            .iter_mut()
            .zip(&self.shadow_rate[idx::I2..])
        {
            *zn += h * rn;
        }
        z[idx::X] = x_d;
        z[idx::V] = v_d;
        // Every evaluation of this instant is at x_d: one table look-up for all (four before).
        let curves = self.curves::<FUSED>(x_d);
        let guess = 2.0 * self.last[1].current_a - self.last[0].current_a;
        let (current, reached) = self.solve_current::<FUSED>(&mut z, a_d, guess, &curves);
        self.unreached |= !reached;
        z[idx::I] = current;
        let (instant, rate) = self.instant_at::<FUSED>(&z, current, &curves);
        let (old, old_rate) = (&self.shadow[idx::I2..], &self.shadow_rate[idx::I2..]);
        for (n, zn) in z[idx::I2..active].iter_mut().enumerate() {
            *zn = old[n] + 0.5 * h * (old_rate[n] + rate[idx::I2 + n]);
        }
        self.shadow = z;
        self.shadow_rate = rate;
        self.last = [self.last[1], instant];
    }

    /// The current (A) for which the speaker's dv/dt at `z` is `a_d` (m/s²), and whether the
    /// motor can give that force at all. dv/dt is quadratic in the current but for the current
    /// law Le(i) ((Bl + bf·i)·i and the reluctance force ½·Le'·i²): it is sampled at −s, 0, s
    /// (s = |guess| or 1 A), the quadratic's root on the branch through 0 taken, and corrected
    /// once by Newton when Le(i) acts. Where the force asked for lies beyond the quadratic's
    /// vertex (flux modulation caps the force a coil far out can give), the vertex is taken.
    #[inline(always)]
    fn solve_current<const FUSED: bool>(
        &self,
        z: &mut State,
        a_d: f64,
        guess: f64,
        curves: &Curves<f64>,
    ) -> (f64, bool) {
        // (A method, not a closure: it must inline into the fused build.)
        let accel = Self::accel::<FUSED>;
        let s = if guess.is_finite() {
            guess.abs().clamp(1.0, CURRENT_CAP_A)
        } else {
            1.0
        };
        let law = self.current_law_acts();
        let a_0 = accel(self, z, 0.0, curves);
        let (b, c) = if law {
            // Le(i) makes dv/dt more than quadratic: the quadratic through −s, 0, s.
            let (a_minus, a_plus) = (accel(self, z, -s, curves), accel(self, z, s, curves));
            let b = (a_plus - a_minus) / (2.0 * s);
            (b, (a_plus + a_minus - 2.0 * a_0) / (2.0 * s * s))
        } else {
            // An exact quadratic: its coefficients from the motor force's own terms.
            accel_per_current::<f64, FUSED>(&self.plant, &self.full, &self.kc_full, z, curves)
        };
        if !(b.is_finite() && c.is_finite() && b > 0.0) {
            return (0.0, true);
        }
        let need = a_d - a_0;
        let disc = b * b + 4.0 * c * need;
        let (mut i, reached) = if disc >= 0.0 {
            (2.0 * need / (b + disc.sqrt()), true)
        } else {
            (-b / (2.0 * c), false)
        };
        if reached && law {
            let slope = b + 2.0 * c * i;
            if slope > 0.0 {
                i += (a_d - accel(self, z, i, curves)) / slope;
            }
        }
        let capped = i.clamp(-CURRENT_CAP_A, CURRENT_CAP_A);
        (capped, reached && capped == i)
    }

    /// The speaker's dv/dt (m/s²) at `z` with the current set to `i` (A), at 0 V (`curves` at
    /// `z`'s displacement).
    #[inline(always)]
    fn accel<const FUSED: bool>(&self, z: &mut State, i: f64, curves: &Curves<f64>) -> f64 {
        z[idx::I] = i;
        let (p, c, kc) = (&self.plant, &self.full, &self.kc_full);
        derivative_with_curves::<f64, FUSED>(p, c, kc, z, 0.0, curves).0[idx::V]
    }

    /// Whether the current law Le(i) is part of the speaker's model as played.
    fn current_law_acts(&self) -> bool {
        self.plant.le_i.is_some() && self.full.strength[Effect::LeCurrent.index()] > 0.0
    }
}

/// `i` into a ring of `len` slots, for `i < 2·len` (a compare, not a division).
#[inline(always)]
fn wrap(i: usize, len: usize) -> usize {
    if i >= len {
        i - len
    } else {
        i
    }
}

impl super::stage::DriveStage for Compensator {
    fn latency_samples(&self) -> usize {
        Compensator::latency_samples(self)
    }
    fn process(&mut self, input: &[f32], out: &mut [f32]) {
        Compensator::process(self, input, out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const FS: f64 = 48_000.0;

    fn preset(name: &str) -> Speaker {
        let path =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("presets/{name}.toml"));
        Speaker::from_preset_file(&path).unwrap()
    }

    /// A compensator at [`FS`] of `speaker` played with every effect, compensating every one.
    fn every_effect_compensated(speaker: &Speaker) -> Compensator {
        let config = ProcessorConfig::new(FS);
        let settings = CompensateSettings::default();
        Compensator::new(speaker, Strengths::all(), &config, &settings).unwrap()
    }

    /// `samples` of two sines at [`FS`], each (peak V, Hz).
    fn two_tones(samples: usize, tones: [(f64, f64); 2]) -> Vec<f32> {
        let w = 2.0 * std::f64::consts::PI / FS;
        (0..samples)
            .map(|n| {
                let t = n as f64;
                tones
                    .iter()
                    .map(|(v, f)| v * (w * f * t).sin())
                    .sum::<f64>() as f32
            })
            .collect()
    }

    /// The fused build (AVX2 + FMA, one rounding per multiply-add) computes the same inverse
    /// as the portable one: the drives agree to rounding through a control ramp, and the
    /// internal states differ in their last bits (else the fused build did not run).
    #[test]
    fn fused_and_portable_builds_agree_to_rounding() {
        if Avx2Fma::detect().is_none() {
            return; // nothing to compare on this CPU
        }
        let speaker = preset("driver-a");
        let input = two_tones(6_000, [(12.0, 70.0), (3.0, 1_900.0)]);
        let run = |fused: bool| {
            let mut c = every_effect_compensated(&speaker);
            c.fused = if fused { Avx2Fma::detect() } else { None };
            let mut out = vec![0.0f32; input.len()];
            c.process(&input[..2_000], &mut out[..2_000]);
            c.set_strength(Effect::Kms, 0.4); // a control ramp inside the run
            c.process(&input[2_000..], &mut out[2_000..]);
            (out, c.shadow, c.z_ref)
        };
        let (fused, portable) = (run(true), run(false));
        let peak = portable.0.iter().fold(0.0f32, |m, v| m.max(v.abs()));
        let worst = fused
            .0
            .iter()
            .zip(&portable.0)
            .fold(0.0f32, |m, (a, b)| m.max((a - b).abs()));
        assert!(peak > 10.0 && worst <= 1e-5 * peak, "{worst:e} of {peak:e}");
        assert!(
            fused.1 != portable.1 || fused.2 != portable.2,
            "the fused build gave the portable bits"
        );
    }

    /// The reference's matrix step changes the drive by rounding only, through a control
    /// ramp that makes the reference nonlinear (no matrix) and one back to linear (the
    /// matrix again); without the matrix, or with one read off wrongly, the drive is not the
    /// same.
    #[test]
    fn the_matrix_step_of_a_linear_reference_changes_only_rounding() {
        let speaker = preset("driver-b");
        let input = two_tones(9_000, [(6.0, 40.0), (2.0, 1_100.0)]);
        let run = |matrix: bool| {
            let mut c = every_effect_compensated(&speaker);
            c.no_linear_step = !matrix;
            c.rest_model();
            let mut used = vec![c.linear.is_some()];
            let mut out = vec![0.0f32; input.len()];
            c.process(&input[..3_000], &mut out[..3_000]);
            c.set_strength(Effect::Kms, 0.4);
            c.process(&input[3_000..6_000], &mut out[3_000..6_000]);
            used.push(c.linear.is_some());
            c.set_strength(Effect::Kms, 1.0);
            c.process(&input[6_000..], &mut out[6_000..]);
            used.push(c.linear.is_some());
            (out, used)
        };
        let ((with, used), (without, unused)) = (run(true), run(false));
        assert_eq!(used, [true, false, true]);
        assert_eq!(unused, [false; 3]);
        let peak = without.iter().fold(0.0f32, |m, v| m.max(v.abs()));
        let worst = with
            .iter()
            .zip(&without)
            .fold(0.0f32, |m, (a, b)| m.max((a - b).abs()));
        assert!(peak > 5.0 && worst <= 1e-5 * peak, "{worst:e} of {peak:e}");
    }

    /// Without Le(i) the mechanical equation is exactly quadratic in the current: the
    /// coefficients of `accel_per_current` (read from the curves) predict the engine's own
    /// dv/dt at currents it was not given, off centre where Bl(x), bf(x) and Le'(x) all act.
    /// A wrong sign or factor in `b` or `c` (e.g. the ½ of the reluctance force) fails it.
    #[test]
    fn analytic_current_quadratic_matches_the_sampled_one() {
        for preset in ["driver-a", "driver-b", "tweeter"] {
            let speaker = self::preset(preset);
            let config = ProcessorConfig::new(48_000.0);
            let settings = CompensateSettings::default();
            let c = Compensator::new(&speaker, Strengths::all(), &config, &settings).unwrap();
            assert!(!c.current_law_acts(), "{preset}: the test needs Le(i) off");
            for x_mm in [-3.5, 0.0, 2.0, 4.5] {
                let mut z = c.z_ref;
                z[idx::X] = x_mm * 1e-3;
                z[idx::V] = 0.2;
                z[idx::I2] = 0.5;
                let curves = c.curves::<false>(z[idx::X]);
                let (b, q) =
                    accel_per_current::<f64, false>(&c.plant, &c.full, &c.kc_full, &z, &curves);
                let a0 = c.accel::<false>(&mut z, 0.0, &curves);
                for i in [-6.0, 1.5, 8.0] {
                    let predicted = a0 + b * i + q * i * i;
                    let engine = c.accel::<false>(&mut z, i, &curves);
                    let scale = (b * i).abs() + (q * i * i).abs();
                    assert!(
                        (predicted - engine).abs() <= 1e-9 * scale,
                        "{preset} x={x_mm} mm i={i} A: {predicted} vs {engine}"
                    );
                }
                if x_mm != 0.0 && preset != "tweeter" {
                    // off centre the woofers' quadratic term is there (bf, Le'): the test sees
                    // it (the tweeter preset has neither)
                    assert!(q.abs() * 36.0 > 1e-4 * (b * 6.0).abs(), "{preset}: c = {q}");
                }
            }
        }
    }
}
