//! What a loudspeaker is: parameters, curves, effects. No notion of time step.

pub(crate) mod curve;
pub(crate) mod effects;
pub(crate) mod model_json;
pub(crate) mod preset;
pub(crate) mod speaker;

pub use curve::Curve;
pub use effects::UnknownEffect;
pub use effects::{Effect, EffectInfo, Owns, Strengths, EFFECT_COUNT};
pub use preset::PresetError;
pub use speaker::EnclosureParseError;
pub use speaker::Invalid;
pub use speaker::{
    Chamber, Creep, CreepElement, CreepForm, Enclosure, Port, Speaker, Thermal, AIR_DENSITY_KG_M3,
    MAX_MIC_DISTANCE_M, SPEED_OF_SOUND_M_S,
};
pub(crate) use speaker::{GAMMA_AIR, STATIC_PRESSURE_PA};
