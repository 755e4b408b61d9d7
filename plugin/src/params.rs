//! The plugin's parameters. The string ids below are FROZEN: hosts store automation and
//! projects under them (CLAP/VST3 numeric id = [`crate::clap_param_id`] of the string).
//!
//! | id | meaning | range, unit |
//! |---|---|---|
//! | `preset` | bundled driver ([`PresetChoice`]: `driver-a`, `driver-b`, `tweeter`) | enum |
//! | `drive_v` | volts peak per digital full scale (engine-smoothed) | 0.1 … 100 V |
//! | `s_<key>` for every key of the effect catalogue ([`EffectParams`]): `s_bl` `s_kms` `s_le` `s_l2` `s_r2` `s_bf` `s_reluctance` `s_box` `s_doppler` `s_thermal` `s_creep` `s_le_i` | strength of each effect (engine-smoothed, so a toggle crossfades) | 0 … 1 |
//! | `shift_mm` | coil rest-position shift, Bl(x) → Bl(x + shift), + = out (engine-smoothed) | −10 … 10 mm |
//! | `signal` | output signal ([`OutputSignal`]: `pressure`, `displacement`, `current`) | enum |
//! | `dist_only` | output the isolated distortion: signal − the same signal of the linear model | bool |
//! | `out_gain` | output gain (smoothed 20 ms) | −60 … +40 dB |
//! | `level_match` | scale the output to the linear model's RMS (toggling an effect changes timbre, not loudness) | bool |
//! | `quality` | oversampling ([`Quality`]: `auto`, `x4`, `x8`, `x16`, `eco`); switched while playing (new engine built off the audio thread, 20 ms crossfade) | enum |
//! | `enclosure` | acoustic load ([`EnclosureChoice`]: `preset`, `infinite_baffle`, `sealed`, `vented`); switched while playing like `quality` | enum |
//! | `comp_on` | nonlinear compensation of the drive (docs/compensation.md): the drive that makes the speaker move as its model with the compensated effects off would; a 20 ms crossfade | bool |
//! | `c_<key>`, the same way: `c_bl` `c_kms` `c_le` `c_l2` `c_r2` `c_bf` `c_reluctance` `c_box` `c_doppler` `c_thermal` `c_creep` `c_le_i` | how much of each effect the compensation removes (smoothed 20 ms) | 0 … 1 |
//! | `comp_mismatch` | the compensator's model off by this much in every parameter and curve (`voicecoil::synthetic::mismatched`, seed 7), to hear what a wrong model leaves; rebuilds the engine like `quality` | 0 … 10 % |
//! | `prot_on` | the protection stage (docs/protection.md): the speaker's own model run ahead of the drive lowers a smooth gain so the predicted excursion and coil temperature rise stay inside the limits below; a 20 ms crossfade | bool |
//! | `prot_x_mm` | the excursion limit; default the default driver's Xmax ([`default_x_limit_mm`]) | 0.5 … 30 mm |
//! | `prot_dt_k` | the coil temperature rise limit; the top of the range is `off` (no thermal limit, the default) | 10 … 200 K, off |
//! | `prot_lookahead_ms` | how far the protection looks ahead, its latency (default 10 ms, `PROTECT_LOOKAHEAD_DEFAULT_MS`); not automatable, rebuilds the engine like `quality` | 1 … 200 ms |
//! | `prot_release_ms` | the time constant with which the protection's gain returns to 1 (default `ProtectSettings::default().release_ms`) | 10 … 2000 ms |
//!
//! Values the host sends are clamped to the ranges (and the protection's by
//! `ProtectSettings::clamped`), never refused.
//!
//! `preset`, `quality`, `enclosure`, `comp_mismatch` and `prot_lookahead_ms` rebuild the
//! engine: the new `Processor`s are built on the plugin's builder thread (on the audio thread
//! when the host renders offline), handed to the audio thread through a lock-free queue and
//! crossfaded in over [`crate::swap::SWAP_FADE_MS`] from a sample fixed by the automation
//! alone ([`crate::swap::SwapTiming`]); the old ones are dropped off the audio thread. A
//! changed look-ahead changes the latency reported to the host.

use crate::presets::PresetChoice;
use nice_plug::prelude::*;
use std::sync::Arc;
use voicecoil::engine::protect::{ProtectSettings, MAX_LOOKAHEAD_MS};
use voicecoil::model::{Effect, EFFECT_COUNT};

/// The driver a new instance plays.
pub const DEFAULT_PRESET: PresetChoice = PresetChoice::DriverB;

/// Range of `prot_x_mm` (mm).
pub const PROTECT_X_RANGE_MM: (f32, f32) = (0.5, 30.0);
/// Range of `prot_dt_k` (K); its top, [`PROTECT_DT_OFF_K`], means no thermal limit.
pub const PROTECT_DT_RANGE_K: (f32, f32) = (10.0, PROTECT_DT_OFF_K);
/// The value of `prot_dt_k` that switches the thermal limit off (shown `off`).
pub const PROTECT_DT_OFF_K: f32 = 200.0;
/// Default of `prot_lookahead_ms` (ms): 10, not the library's 100
/// (`ProtectSettings::default()`): the look-ahead is the plugin's latency whether the
/// protection is on or off, so the default costs every user 10 ms, not 100. The limit holds
/// at 10 ms as at 100; what a longer look-ahead buys is a smoother gain (docs/protection.md).
pub const PROTECT_LOOKAHEAD_DEFAULT_MS: f32 = 10.0;

/// Range of `prot_lookahead_ms` (ms).
pub const PROTECT_LOOKAHEAD_RANGE_MS: (f32, f32) = (1.0, MAX_LOOKAHEAD_MS as f32);
/// Range of `prot_release_ms` (ms).
pub const PROTECT_RELEASE_RANGE_MS: (f32, f32) = (10.0, 2000.0);

/// The default of `prot_x_mm` (mm): the Xmax [`DEFAULT_PRESET`] states (Driver B: 8 mm),
/// else `ProtectSettings::default().x_limit_m`; within [`PROTECT_X_RANGE_MM`]. Parses the
/// bundled preset: main thread.
pub fn default_x_limit_mm() -> f32 {
    let xmax_m = DEFAULT_PRESET.speaker().ok().and_then(|s| s.xmax_m);
    let mm = (xmax_m.unwrap_or(ProtectSettings::default().x_limit_m) * 1e3) as f32;
    mm.clamp(PROTECT_X_RANGE_MM.0, PROTECT_X_RANGE_MM.1)
}

/// The coil temperature rise limit (K) a `prot_dt_k` value means: `f64::INFINITY` (none) at
/// [`PROTECT_DT_OFF_K`] and above.
pub fn dt_limit_k(value: f32) -> f64 {
    if value >= PROTECT_DT_OFF_K {
        f64::INFINITY
    } else {
        f64::from(value)
    }
}

/// Digital full scale of each output signal: pressure 1 Pa, displacement 10 mm, current 10 A.
pub const PRESSURE_FULL_SCALE_PA: f64 = 1.0;
/// See [`PRESSURE_FULL_SCALE_PA`].
pub const DISPLACEMENT_FULL_SCALE_M: f64 = 0.010;
/// See [`PRESSURE_FULL_SCALE_PA`].
pub const CURRENT_FULL_SCALE_A: f64 = 10.0;

/// Which model output goes to the plugin's audio output.
#[derive(Enum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum OutputSignal {
    /// Far-field pressure at the preset's mic distance; 1.0 = [`PRESSURE_FULL_SCALE_PA`].
    #[id = "pressure"]
    Pressure,
    /// Voice-coil displacement; 1.0 = [`DISPLACEMENT_FULL_SCALE_M`].
    #[id = "displacement"]
    Displacement,
    /// Terminal current; 1.0 = [`CURRENT_FULL_SCALE_A`].
    #[id = "current"]
    Current,
}

/// Oversampling quality.
#[derive(Enum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Quality {
    /// Chosen from the model (`Oversampling::Auto`).
    #[id = "auto"]
    Auto,
    /// At least 4× (raised if the model needs more for stability).
    #[id = "x4"]
    #[name = "4x"]
    X4,
    /// At least 8×.
    #[id = "x8"]
    #[name = "8x"]
    X8,
    /// At least 16×.
    #[id = "x16"]
    #[name = "16x"]
    X16,
    /// The host rate (`Oversampling::Factor(1)`, raised only if the model needs it for
    /// stability): the cheapest; harmonics above the host Nyquist alias; one sample more
    /// latency. Last, so that the earlier indices stay what hosts saved.
    #[id = "eco"]
    #[name = "1x (eco)"]
    Eco,
}

/// The acoustic load behind the driver. The preset's driver parameters give the box volumes
/// (see [`EnclosureChoice::enclosure`]).
#[derive(Enum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum EnclosureChoice {
    /// Whatever the preset's `[enclosure]` section says (every bundled preset: infinite baffle).
    #[id = "preset"]
    #[name = "Preset's"]
    Preset,
    /// No box.
    #[id = "infinite_baffle"]
    #[name = "Infinite baffle"]
    InfiniteBaffle,
    /// Closed box for a total Q of 0.707: `V_B = V_AS/((0.707/Q_TS)² − 1)`, with the ratio
    /// `V_AS/V_B` held within 0.5 … 10 (a high-Q driver gets `V_B = 2 V_AS`).
    #[id = "sealed"]
    #[name = "Sealed (Qtc 0.707)"]
    Sealed,
    /// Bass reflex after Keele's approximations of the flat alignments:
    /// `V_B = 15 Q_TS^2.87 V_AS` (held within 0.2 … 5 V_AS), `f_B = 0.42 f_S Q_TS^−0.9`,
    /// port `Q_P = 50`.
    #[id = "vented"]
    #[name = "Vented (Keele)"]
    Vented,
}

impl EnclosureChoice {
    /// The enclosure for `speaker` (its own for [`EnclosureChoice::Preset`]), from the driver's
    /// small-signal parameters: `V_AS = ρc² S_D²/K_MS(0)`, `Q_TS = 2π f_S M_MS/(R_MS + Bl(0)²/R_E)`.
    pub fn enclosure(self, speaker: &voicecoil::model::Speaker) -> voicecoil::model::Enclosure {
        use voicecoil::model::{
            Chamber, Enclosure, Port, AIR_DENSITY_KG_M3 as RHO, SPEED_OF_SOUND_M_S as C,
        };
        let vas_m3 = RHO * C * C * speaker.sd_m2 * speaker.sd_m2 / speaker.kms.rest();
        let fs_hz = speaker.fs_hz();
        let bl = speaker.bl.rest();
        let qts = 2.0 * std::f64::consts::PI * fs_hz * speaker.mms_kg
            / (speaker.rms_kg_per_s + bl * bl / speaker.re_ohm);
        let chamber = |v: f64| Chamber {
            volume_m3: v,
            leak_r_al: None,
            absorption_r_ab: 0.0,
        };
        match self {
            EnclosureChoice::Preset => speaker.enclosure.clone(),
            EnclosureChoice::InfiniteBaffle => Enclosure::InfiniteBaffle,
            EnclosureChoice::Sealed => {
                let alpha = ((0.707 / qts).powi(2) - 1.0).clamp(0.5, 10.0);
                Enclosure::Sealed(chamber(vas_m3 / alpha))
            }
            EnclosureChoice::Vented => {
                let v = (15.0 * qts.powf(2.87)).clamp(0.2, 5.0) * vas_m3;
                let fb_hz = 0.42 * fs_hz * qts.powf(-0.9);
                let c = chamber(v);
                let port = Port::tuned(&c, fb_hz, 50.0);
                Enclosure::Vented(c, port)
            }
        }
    }
}

impl Quality {
    /// The engine's setting.
    pub fn oversampling(self) -> voicecoil::engine::Oversampling {
        use voicecoil::engine::Oversampling;
        match self {
            Quality::Auto => Oversampling::Auto,
            Quality::X4 => Oversampling::Factor(4),
            Quality::X8 => Oversampling::Factor(8),
            Quality::X16 => Oversampling::Factor(16),
            Quality::Eco => Oversampling::Factor(1),
        }
    }
}

/// All parameters. Continuous engine controls are NOT smoothed here: the engine's
/// `Processor` smooths drive, strengths and coil shift itself (20 ms ramps).
#[derive(Params)]
pub struct VoicecoilParams {
    #[id = "preset"]
    pub preset: EnumParam<PresetChoice>,
    #[id = "drive_v"]
    pub drive_v: FloatParam,
    /// `s_<key>` for every effect of the catalogue, in its order.
    #[nested]
    pub strengths: EffectParams,
    #[id = "shift_mm"]
    pub shift_mm: FloatParam,
    #[id = "signal"]
    pub signal: EnumParam<OutputSignal>,
    #[id = "dist_only"]
    pub dist_only: BoolParam,
    #[id = "out_gain"]
    pub out_gain_db: FloatParam,
    #[id = "level_match"]
    pub level_match: BoolParam,
    #[id = "quality"]
    pub quality: EnumParam<Quality>,
    #[id = "enclosure"]
    pub enclosure: EnumParam<EnclosureChoice>,
    #[id = "comp_on"]
    pub comp_on: BoolParam,
    /// `c_<key>` for every effect of the catalogue, in its order.
    #[nested]
    pub compensations: EffectParams,
    #[id = "comp_mismatch"]
    pub comp_mismatch_pct: FloatParam,
    #[id = "prot_on"]
    pub prot_on: BoolParam,
    #[id = "prot_x_mm"]
    pub prot_x_mm: FloatParam,
    #[id = "prot_dt_k"]
    pub prot_dt_k: FloatParam,
    #[id = "prot_lookahead_ms"]
    pub prot_lookahead_ms: FloatParam,
    #[id = "prot_release_ms"]
    pub prot_release_ms: FloatParam,
}

/// Continuous parameters have no step size: a host's value is applied as sent (to f32) and
/// reads back as sent; nice-plug would otherwise snap it to the step (a drive of CLAP value
/// 0.3 became 0.91 V instead of 0.90919 V, read back as 0.300075). The display rounds.
fn shown_with(param: FloatParam, decimals: usize) -> FloatParam {
    param.with_value_to_string(formatters::v2s_f32_rounded(decimals))
}

/// `prot_dt_k`: a number of kelvin, `off` at the top.
fn temperature_limit() -> FloatParam {
    let (min, max) = PROTECT_DT_RANGE_K;
    FloatParam::new("Temperature limit", max, FloatRange::Linear { min, max })
        .with_value_to_string(Arc::new(|v| {
            if dt_limit_k(v).is_finite() {
                format!("{v:.0} K")
            } else {
                "off".to_string()
            }
        }))
        .with_string_to_value(Arc::new(|s| {
            let s = s.trim();
            if s.eq_ignore_ascii_case("off") || s.eq_ignore_ascii_case("inf") {
                return Some(PROTECT_DT_OFF_K);
            }
            s.trim_end_matches(['K', 'k']).trim().parse::<f32>().ok()
        }))
}

/// What a family of per-effect parameters is: the id prefix (`s_`, `c_`: frozen) and the
/// display name of an effect's parameter.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct EffectFamily {
    /// Prepended to [`Effect::key`] to make the frozen string id.
    pub id_prefix: &'static str,
    /// Prepended to [`Effect::label`] to make the display name.
    pub name_prefix: &'static str,
}

impl EffectFamily {
    /// The frozen string id of `effect`'s parameter in this family.
    pub fn id(self, effect: Effect) -> String {
        format!("{}{}", self.id_prefix, effect.key())
    }
}

/// One 0 … 1 parameter per effect of the catalogue (`voicecoil::model::Effect::ALL`, in its
/// order), its ids and names made from the catalogue's keys and labels: a new effect in the
/// catalogue is a new parameter here without a line of this file. Nested into
/// [`VoicecoilParams`] with a plain `#[nested]`, so the ids are the family's own (no
/// prefix, no group) and keep their place in the host's list.
pub struct EffectParams {
    family: EffectFamily,
    params: [FloatParam; EFFECT_COUNT],
}

impl EffectParams {
    /// The effect strengths, `s_<key>`, named by the effect's label.
    pub const STRENGTH: EffectFamily = EffectFamily {
        id_prefix: "s_",
        name_prefix: "",
    };
    /// How much of each effect the compensation removes, `c_<key>`.
    pub const COMPENSATION: EffectFamily = EffectFamily {
        id_prefix: "c_",
        name_prefix: "Compensate ",
    };

    /// Every effect's parameter of `family`, default 1. Allocates (main thread).
    pub fn new(family: EffectFamily) -> EffectParams {
        EffectParams {
            family,
            params: Effect::ALL.map(|e| {
                let name = format!("{}{}", family.name_prefix, e.label());
                shown_with(
                    FloatParam::new(name, 1.0, FloatRange::Linear { min: 0.0, max: 1.0 }),
                    2,
                )
            }),
        }
    }

    /// `effect`'s parameter.
    pub fn get(&self, effect: Effect) -> &FloatParam {
        &self.params[effect.index()]
    }
}

// SAFETY: every pointer points into `self.params`, which lives as long as `self` (the
// parameters live in the plugin's `Arc<VoicecoilParams>`, which the wrapper holds while it
// uses the pointers), and each id is unique: the catalogue's keys are unique
// (`tests/effect_registry.rs`) and the family's prefix is fixed.
unsafe impl Params for EffectParams {
    fn param_map(&self) -> Vec<(String, ParamPtr, String)> {
        Effect::ALL
            .iter()
            .map(|&e| (self.family.id(e), self.get(e).as_ptr(), String::new()))
            .collect()
    }
}

impl Default for VoicecoilParams {
    fn default() -> Self {
        VoicecoilParams {
            preset: EnumParam::new("Driver", DEFAULT_PRESET),
            drive_v: shown_with(
                FloatParam::new(
                    "Drive",
                    8.0,
                    FloatRange::Skewed {
                        min: 0.1,
                        max: 100.0,
                        factor: FloatRange::skew_factor(-2.0),
                    },
                ),
                2,
            )
            .with_unit(" V"),
            strengths: EffectParams::new(EffectParams::STRENGTH),
            shift_mm: shown_with(
                FloatParam::new(
                    "Coil shift",
                    0.0,
                    FloatRange::Linear {
                        min: -10.0,
                        max: 10.0,
                    },
                ),
                2,
            )
            .with_unit(" mm"),
            signal: EnumParam::new("Output signal", OutputSignal::Pressure),
            dist_only: BoolParam::new("Distortion only", false),
            out_gain_db: shown_with(
                FloatParam::new(
                    "Output gain",
                    0.0,
                    FloatRange::Linear {
                        min: -60.0,
                        max: 40.0,
                    },
                ),
                1,
            )
            .with_unit(" dB")
            .with_smoother(SmoothingStyle::Linear(20.0)),
            level_match: BoolParam::new("Level match", false),
            quality: EnumParam::new("Oversampling", Quality::Auto).non_automatable(),
            enclosure: EnumParam::new("Enclosure", EnclosureChoice::Preset).non_automatable(),
            comp_on: BoolParam::new("Compensation", false),
            compensations: EffectParams::new(EffectParams::COMPENSATION),
            comp_mismatch_pct: shown_with(
                FloatParam::new(
                    "Compensator model error",
                    0.0,
                    FloatRange::Linear {
                        min: 0.0,
                        max: 10.0,
                    },
                ),
                1,
            )
            .with_unit(" %")
            .non_automatable(),
            prot_on: BoolParam::new("Protection", false),
            prot_x_mm: shown_with(
                FloatParam::new(
                    "Excursion limit",
                    default_x_limit_mm(),
                    FloatRange::Skewed {
                        min: PROTECT_X_RANGE_MM.0,
                        max: PROTECT_X_RANGE_MM.1,
                        factor: FloatRange::skew_factor(-1.0),
                    },
                ),
                2,
            )
            .with_unit(" mm"),
            prot_dt_k: temperature_limit(),
            prot_lookahead_ms: shown_with(
                FloatParam::new(
                    "Look-ahead",
                    PROTECT_LOOKAHEAD_DEFAULT_MS,
                    FloatRange::Skewed {
                        min: PROTECT_LOOKAHEAD_RANGE_MS.0,
                        max: PROTECT_LOOKAHEAD_RANGE_MS.1,
                        factor: FloatRange::skew_factor(-1.0),
                    },
                ),
                1,
            )
            .with_unit(" ms")
            .non_automatable(),
            prot_release_ms: shown_with(
                FloatParam::new(
                    "Release",
                    (ProtectSettings::default().release_ms as f32)
                        .clamp(PROTECT_RELEASE_RANGE_MS.0, PROTECT_RELEASE_RANGE_MS.1),
                    FloatRange::Skewed {
                        min: PROTECT_RELEASE_RANGE_MS.0,
                        max: PROTECT_RELEASE_RANGE_MS.1,
                        factor: FloatRange::skew_factor(-2.0),
                    },
                ),
                0,
            )
            .with_unit(" ms"),
        }
    }
}

impl VoicecoilParams {
    /// The strength parameter of `effect`.
    pub fn strength(&self, effect: Effect) -> &FloatParam {
        self.strengths.get(effect)
    }

    /// How much of `effect` the compensation removes.
    pub fn compensation(&self, effect: Effect) -> &FloatParam {
        self.compensations.get(effect)
    }

    /// The frozen string id of `effect`'s compensation parameter: `c_` + the effect key.
    pub fn compensation_id(effect: Effect) -> String {
        EffectParams::COMPENSATION.id(effect)
    }

    /// The frozen string id of `effect`'s strength parameter: `s_` + the effect key.
    pub fn strength_id(effect: Effect) -> String {
        EffectParams::STRENGTH.id(effect)
    }
}
