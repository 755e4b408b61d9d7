//! What a loudspeaker is: parameters, curves, effects. No notion of time step.

pub mod curve;
pub mod effects;
pub mod model_json;
pub mod preset;
pub mod speaker;

pub use curve::{Curve, TableError};
pub use effects::{Effect, EffectInfo, Owns, Strengths, UnknownEffect, EFFECT_COUNT};
pub use preset::PresetError;
pub use speaker::{
    Chamber, Creep, CreepElement, CreepForm, Enclosure, EnclosureParseError, Invalid, Port,
    Speaker, Thermal, AIR_DENSITY_KG_M3, GAMMA_AIR, MAX_MIC_DISTANCE_M, PLAUSIBLE_RANGES,
    SPEED_OF_SOUND_M_S, STATIC_PRESSURE_PA,
};
