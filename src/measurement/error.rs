//! Errors of bundle reading and writing. Every error names the manifest, the field and the file.

use std::path::{Path, PathBuf};

use thiserror::Error;

use super::quantity::{quantity_list, unit_list, Quantity, Unit};

/// A bundle was refused (reading) or could not be written.
///
/// Display: `measurement bundle <manifest>: <field> [in <file>]: <problem>`; the file is shown
/// when it is not the manifest itself (a WAV file named by a signal).
#[derive(Debug, Error)]
#[error("measurement bundle {}: {field}{}: {problem}", .manifest.display(), in_file(.manifest, .file))]
pub struct BundleError {
    /// The manifest (`.toml`) being read or written.
    pub manifest: PathBuf,
    /// The offending field, e.g. `signal[2].unit`, `sample_rate`, `signal` (the whole list).
    pub field: String,
    /// The file the problem is in: the manifest, or the WAV file of that signal.
    pub file: PathBuf,
    /// What is wrong.
    pub problem: Problem,
}

fn in_file(manifest: &Path, file: &Path) -> String {
    if manifest == file {
        String::new()
    } else {
        format!(" (file {})", file.display())
    }
}

/// What is wrong with a bundle. Matched by tests; the Display text is the "why".
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum Problem {
    #[error("cannot read the file: {0}")]
    Read(std::io::Error),
    #[error("the file does not exist")]
    FileNotFound,
    #[error("not valid TOML: {0}")]
    Syntax(String),
    #[error("required field is missing")]
    Missing,
    #[error("unknown key; expected one of {expected}")]
    UnknownKey { expected: &'static str },
    #[error("wrong type: {0}")]
    WrongType(String),
    #[error(
        "unknown format {found:?}; this reader understands {:?}",
        super::FORMAT
    )]
    UnknownFormat { found: String },
    #[error("unknown quantity {found:?}; expected one of {}", quantity_list())]
    UnknownQuantity { found: String },
    #[error("unknown unit {found:?}; expected one of {}", unit_list())]
    UnknownUnit { found: String },
    #[error("unit {unit} measures {}, not {quantity}", .unit.quantity())]
    UnitMismatch { unit: Unit, quantity: Quantity },
    #[error(
        "unknown enclosure {found:?}; expected one of infinite_baffle, sealed, vented, bandpass"
    )]
    UnknownEnclosure { found: String },
    #[error("value {value} is out of range: {why}")]
    OutOfRange { value: String, why: &'static str },
    #[error("no signal has quantity = \"voltage\"; the terminal voltage is required")]
    MissingVoltage,
    #[error("quantity {quantity} is already given by signal[{first}]")]
    DuplicateQuantity { quantity: Quantity, first: usize },
    #[error("channel {channel} of this file is already used by signal[{first}]")]
    DuplicateChannel { channel: u32, first: usize },
    #[error("not a readable WAV file: {0}")]
    Wav(String),
    #[error("unsupported WAV sample format {0}; expected 16/24/32-bit integer or 32-bit float")]
    UnsupportedSampleFormat(String),
    #[error("channel {channel} is not in the file, which has {channels} channel(s) (0-based)")]
    ChannelOutOfRange { channel: u32, channels: u16 },
    #[error("the file has {channels} channels, so `channel` must be given")]
    ChannelRequired { channels: u16 },
    #[error(
        "the file's sample rate is {file_hz} Hz but the manifest's sample_rate is {manifest_hz} Hz"
    )]
    RateMismatch { file_hz: u32, manifest_hz: u32 },
    #[error("sample {index} is {value} (NaN or infinite)")]
    NonFinite { index: usize, value: f64 },
    #[error("the signal has no samples")]
    Empty,
    #[error("the signal has {len} samples but signal[0] ({first_quantity}) has {expected}")]
    LengthMismatch {
        len: usize,
        expected: usize,
        first_quantity: Quantity,
    },
    #[error("cannot write: {0}")]
    Write(String),
}

/// A listening WAV could not be written ([`crate::measurement::write_wav_mono`]).
#[derive(Debug, Error)]
#[error("cannot write WAV {}: {reason}", .path.display())]
pub struct WavWriteError {
    /// The WAV file.
    pub(crate) path: PathBuf,
    /// Why.
    pub(crate) reason: String,
}

/// A file that could not be read or written, or whose content was refused: the file and why.
/// The error of the library's readers and writers outside bundles (drive WAVs, tables,
/// small-signal exports).
#[derive(Clone, Debug, PartialEq, Eq, Error)]
#[error("{}: {reason}", .path.display())]
pub struct FileError {
    /// The file (or folder).
    pub(crate) path: PathBuf,
    /// What went wrong, naming the field or sample where there is one.
    pub(crate) reason: String,
}

impl FileError {
    /// `path` and a reason.
    pub(crate) fn new(path: &Path, reason: impl std::fmt::Display) -> FileError {
        FileError {
            path: path.to_path_buf(),
            reason: reason.to_string(),
        }
    }
}

impl From<super::atomic::AtomicWriteError> for FileError {
    fn from(e: super::atomic::AtomicWriteError) -> FileError {
        FileError {
            path: e.path,
            reason: format!("cannot write: {}", e.reason),
        }
    }
}
