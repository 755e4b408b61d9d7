//! How it moves: everything the audio thread touches. No allocation, no locks.
//!
//! [`Processor`] is the real-time engine; [`render_offline`] runs it offline with its latency
//! removed. [`dynamics`] holds the state equations as a pure function, [`integrator`] the RK4
//! step, [`stability`] the choice of the internal rate, [`divergence`] what happens when the
//! model cannot be integrated, [`oversample`] the anti-alias filters, [`doppler`] the
//! variable delay of the radiated pressure, [`cpu`] the capability that lets the fused
//! (AVX2 + FMA) build run.

pub(crate) mod arith;
pub mod compensate;
pub mod cpu;
pub mod divergence;
pub mod doppler;
pub mod dynamics;
pub mod integrator;
pub(crate) mod lanes;
pub mod lut;
pub mod meters;
pub mod oversample;
pub mod processor;
pub mod protect;
pub mod render;
pub mod smoothing;
pub mod stability;
pub mod stage;

pub use divergence::Divergence;
pub use meters::Meters;
pub use processor::{
    process_pair, EngineError, Frame, Output, Oversampling, Processor, ProcessorConfig,
};
pub use render::{
    check_drive, render_checked, render_offline, render_stream, render_until, render_with,
    STREAM_BLOCK,
};
