//! How it moves: everything the audio thread touches. No allocation, no locks.
//!
//! [`Processor`] is the real-time engine; [`render_offline`] runs it offline with its latency
//! removed. [`dynamics`] holds the state equations as a pure function, [`integrator`] the RK4
//! step (`linear_step`: that step as one matrix for a model linear in its motion),
//! [`stability`] the choice of the internal rate, [`divergence`] what happens when the
//! model cannot be integrated, [`oversample`] the anti-alias filters, [`doppler`] the
//! variable delay of the radiated pressure, [`cpu`] the capability that lets the fused
//! (AVX2 + FMA) build run.

pub(crate) mod arith;
pub mod compensate;
pub(crate) mod cpu;
pub mod divergence;
pub(crate) mod doppler;
pub mod dynamics;
pub mod integrator;
pub(crate) mod lanes;
pub(crate) mod linear_step;
pub(crate) mod lut;
pub(crate) mod meters;
pub(crate) mod oversample;
pub(crate) mod processor;
pub mod protect;
pub(crate) mod render;
pub(crate) mod smoothing;
pub(crate) mod stability;
pub mod stage;

pub use divergence::Divergence;
pub use meters::Meters;
pub use processor::{
    process_pair, EngineError, Frame, Output, Oversampling, Processor, ProcessorConfig,
};
pub use render::{check_drive, render_offline, render_stream, STREAM_BLOCK};
pub(crate) use render::{render_checked, render_until};
