//! Errors of the small-signal importers and fit. Every error names the file (or folder, or the
//! data's origin) and, where there is one, the key, line or curve.

use std::path::PathBuf;

use super::data::TransferKind;

/// Small-signal data that could not be read, was refused, or could not be fitted.
///
/// Display: `<file or origin>: [key, line or curve: ]<problem>`.
#[derive(Debug, thiserror::Error)]
pub enum SmallSignalError {
    /// A file could not be read, or a folder listed, or a file opened as an npz archive.
    #[error("{}: {action}: {source}", .path.display())]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// What was attempted: `cannot read`, `cannot list`, `cannot open as npz`.
        action: &'static str,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// An array of an npz archive could not be read.
    #[error("{}: key `{key}`: {source}", .path.display())]
    NpzKey {
        /// The archive.
        path: PathBuf,
        /// The array's key.
        key: String,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// A required array of an npz archive is absent.
    #[error("{}: key `{key}` is missing", .path.display())]
    MissingKey {
        /// The archive.
        path: PathBuf,
        /// The array's key.
        key: String,
    },
    /// An array of an npz archive does not have one value per frequency of `f_axis`.
    #[error("{}: key `{key}` has {len} values, `f_axis` has {f_axis_len}", .path.display())]
    LengthMismatch {
        /// The archive.
        path: PathBuf,
        /// The array's key.
        key: String,
        /// Its length.
        len: usize,
        /// The length of `f_axis`.
        f_axis_len: usize,
    },
    /// The `f_axis` array of an npz archive is not a frequency grid.
    #[error(
        "{}: key `f_axis` must be finite, non-negative and strictly increasing",
        .path.display()
    )]
    InvalidAxis {
        /// The archive.
        path: PathBuf,
    },
    /// An array of an npz archive holds a NaN or an infinity at a kept frequency.
    #[error("{}: key `{key}` is not finite at {freq_hz} Hz", .path.display())]
    NonFinite {
        /// The archive.
        path: PathBuf,
        /// The array's key.
        key: String,
        /// The frequency of the first such value (Hz).
        freq_hz: f64,
    },
    /// A header line of an LPM export is absent.
    #[error("{}: missing the {line} header line", .path.display())]
    MissingHeader {
        /// The export.
        path: PathBuf,
        /// Which header line: `title`, `curve-name` or `unit`.
        line: &'static str,
    },
    /// The unit line (line 3) of an LPM export has no (frequency, value) column pair.
    #[error("{}: line 3 has no unit columns", .path.display())]
    NoUnitColumns {
        /// The export.
        path: PathBuf,
    },
    /// A cell of an LPM export is not a finite number.
    #[error("{}: line {line}: curve `{curve}`: `{cell}` is not a number", .path.display())]
    NotANumber {
        /// The export.
        path: PathBuf,
        /// The 1-based line.
        line: usize,
        /// The curve of the cell's column.
        curve: String,
        /// The cell as written.
        cell: String,
    },
    /// An LPM curve's unit is not one of the transfer function it is read as.
    #[error("{origin}: curve `{curve}`: unit `{unit}` does not fit {}", .kind.label())]
    UnitMismatch {
        /// Where the curve came from (its file).
        origin: String,
        /// The curve.
        curve: String,
        /// Its unit as written (lower case).
        unit: String,
        /// The transfer function it was to be read as.
        kind: TransferKind,
    },
    /// An LPM curve's frequencies are not positive and strictly increasing.
    #[error("{origin}: curve `{curve}`: frequencies must be positive and increasing")]
    InvalidFrequencies {
        /// Where the curve came from (its file).
        origin: String,
        /// The curve.
        curve: String,
    },
    /// An LPM export has no `Measured` curve.
    #[error("{}: no `Measured` curve", .path.display())]
    NoMeasuredCurve {
        /// The export.
        path: PathBuf,
    },
    /// A folder holds no LPM impedance export.
    #[error(
        "{}: no LPM impedance export (title `Magnitude of electric impedance Z(f)`) found",
        .dir.display()
    )]
    NoImpedanceExport {
        /// The folder.
        dir: PathBuf,
    },
    /// A key of a Thiele–Small parameter list is absent or not a positive number.
    #[error("{}: key `{key}` missing or not a positive number", .path.display())]
    MissingParameter {
        /// The parameter list.
        path: PathBuf,
        /// The key (its first accepted spelling, lower case).
        key: &'static str,
    },
    /// The data holds no impedance, which the fit starts from.
    #[error("{origin}: no impedance data")]
    NoImpedance {
        /// The data's origin ([`super::SmallSignalData::source`]).
        origin: String,
    },
    /// The data holds no cone motion, without which Bl and Mms cannot be separated.
    #[error(
        "{origin}: no velocity or displacement data: Bl and Mms cannot be separated from Z alone"
    )]
    NoMotion {
        /// The data's origin.
        origin: String,
    },
    /// Too few impedance points in the band the start values are taken from.
    #[error("{origin}: fewer than 8 impedance points in {lo_hz}…{hi_hz} Hz")]
    TooFewImpedancePoints {
        /// The data's origin.
        origin: String,
        /// Lower band edge (Hz).
        lo_hz: f64,
        /// Upper band edge (Hz).
        hi_hz: f64,
    },
    /// The start values derived from the data are not positive and finite.
    #[error(
        "{origin}: cannot form start values from the data \
         (Re {re_ohm}, Bl {bl_n_per_a}, Mms {mms_kg})"
    )]
    NoStartValues {
        /// The data's origin.
        origin: String,
        /// Re (Ω).
        re_ohm: f64,
        /// Bl (N/A).
        bl_n_per_a: f64,
        /// Mms (kg).
        mms_kg: f64,
    },
    /// Fewer measured points in the fitted bands than twice the fitted parameters.
    #[error("{origin}: only {points} measured points in the fitted bands")]
    TooFewPoints {
        /// The data's origin.
        origin: String,
        /// The points in the bands.
        points: usize,
    },
    /// The fit's residuals could not be evaluated at its start.
    #[error("{origin}: the fit could not evaluate its start")]
    StartNotEvaluable {
        /// The data's origin.
        origin: String,
    },
}
