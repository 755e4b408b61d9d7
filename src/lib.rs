//! voicecoil — the large-signal loudspeaker model of W. Klippel,
//! "Prediction of Speaker Performance at High Amplitudes", integrated in real time.
//!
//! The flow (see `docs/architecture.md`):
//! preset → [`model::Speaker`] → [`engine::Processor`] → samples → render / analysis / plugin.

pub mod analysis;
pub mod compare;
pub mod diagnose;
pub mod engine;
pub mod fit;
#[cfg(feature = "live")]
pub mod live;
pub mod lm;
pub mod machine;
pub mod measurement;
pub mod model;
pub mod report;
pub mod small_signal;
pub mod stimulus;
pub mod synthetic;
