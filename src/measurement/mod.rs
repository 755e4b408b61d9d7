//! Measurement bundles (`../shared/spec/measurement-bundle.md`): read, validate, write.
//!
//! A bundle is a TOML manifest plus WAV files beside it. [`Bundle::read`] converts every
//! signal to SI once at load and refuses anything that breaks the spec with a [`BundleError`]
//! naming the manifest, the field and the file. [`Bundle::write`] writes the manifest and one
//! multi-channel 32-bit float WAV (`<stem>.wav`, SI units, scale 1), atomically
//! ([`atomic`]: temporary file in the same folder, renamed into place).

pub mod atomic;
mod bundle;
mod error;
mod float_wav;
mod frames;
mod manifest;
mod pcm;
mod quantity;
pub mod recording;
mod stream;
mod wav;

pub use bundle::{Bundle, Setup, SignalData};
pub use error::FileError;
pub use error::{BundleError, Problem, WavWriteError};
pub use float_wav::max_float_wav_frames;
pub use frames::{
    bundle_from_frames, frame_values, read_drive_wav, rendered_setup, DriveWavReader,
    FRAME_QUANTITIES,
};
pub use quantity::{Quantity, Unit};
pub use stream::{BundleWriter, ListeningWavWriter};
pub use wav::write_wav_mono;

/// The `format` string of the manifest version this module reads and writes.
pub(crate) const FORMAT: &str = "speaker-measurement/1";

/// Enclosure names accepted in `[setup] enclosure`.
pub(crate) const ENCLOSURES: [&str; 4] = ["infinite_baffle", "sealed", "vented", "bandpass"];
