//! Importer for complex U, I, V spectra stored as a numpy `.npz` archive (the layout of the
//! Novak IMDEA lecture measurement, `../shared/data/real/novak-imdea-lecture/SOURCE.md`):
//! keys `f_axis` (Hz, float64), `U` (V), `I` (A) and optionally `V` (cone velocity, m/s), each
//! complex128 of the same length. Z = U/I and V/U are formed bin by bin; the DC bin and bins
//! with U or I exactly zero are dropped.
//!
//! `V` is used as stored, in m/s: the Novak file already applies its velocity sensor's
//! 25e-3 (m/s)/V (its |V/U| at the impedance peak, 0.083 (m/s)/V, gives
//! Bl = (Zmax − Re)/(Zmax·|V/U|) ≈ 10.8 N/A, consistent with SOURCE.md). Bl, Mms, Kms and Rms
//! scale directly with that sensitivity (Z alone fixes only Bl²/Mms, Bl²/Kms, Bl²/Rms): a
//! sensor scale error `a` moves Bl by 1/a and Mms, Kms, Rms by 1/a².

use super::data::{SmallSignalData, Transfer, TransferKind};
use super::model::C64;
use super::SmallSignalError;
use std::path::Path;

/// Reads one array of `key` from the archive; errors name the file and the key.
fn array<T: npyz::Deserialize>(
    archive: &mut npyz::npz::NpzArchive<std::io::BufReader<std::fs::File>>,
    path: &Path,
    key: &str,
) -> Result<Option<Vec<T>>, SmallSignalError> {
    let fail = |source| SmallSignalError::NpzKey {
        path: path.to_path_buf(),
        key: key.to_string(),
        source,
    };
    match archive.by_name(key).map_err(fail)? {
        None => Ok(None),
        Some(f) => f.into_vec::<T>().map(Some).map_err(fail),
    }
}

fn required<T>(v: Option<T>, path: &Path, key: &str) -> Result<T, SmallSignalError> {
    v.ok_or_else(|| SmallSignalError::MissingKey {
        path: path.to_path_buf(),
        key: key.to_string(),
    })
}

/// Reads the archive at `path` into impedance and (if `V` is present) velocity per volt.
pub fn read_npz(path: &Path) -> Result<SmallSignalData, SmallSignalError> {
    let mut archive = npyz::npz::NpzArchive::open(path).map_err(|source| SmallSignalError::Io {
        path: path.to_path_buf(),
        action: "cannot open as npz",
        source,
    })?;
    let f_hz: Vec<f64> = required(array(&mut archive, path, "f_axis")?, path, "f_axis")?;
    let u: Vec<C64> = required(array(&mut archive, path, "U")?, path, "U")?;
    let i: Vec<C64> = required(array(&mut archive, path, "I")?, path, "I")?;
    let v: Option<Vec<C64>> = array(&mut archive, path, "V")?;
    for (key, n) in [("U", u.len()), ("I", i.len())]
        .into_iter()
        .chain(v.as_ref().map(|v| ("V", v.len())))
    {
        if n != f_hz.len() {
            return Err(SmallSignalError::LengthMismatch {
                path: path.to_path_buf(),
                key: key.to_string(),
                len: n,
                f_axis_len: f_hz.len(),
            });
        }
    }
    if !super::data::valid_grid(&f_hz) {
        return Err(SmallSignalError::InvalidAxis {
            path: path.to_path_buf(),
        });
    }
    let keep: Vec<usize> = (0..f_hz.len())
        .filter(|&k| f_hz[k] > 0.0 && u[k].norm() > 0.0 && i[k].norm() > 0.0)
        .filter(|&k| u[k].is_finite() && i[k].is_finite())
        .collect();
    let freqs: Vec<f64> = keep.iter().map(|&k| f_hz[k]).collect();
    let mut transfers = vec![Transfer {
        kind: TransferKind::Impedance,
        f_hz: freqs.clone(),
        value: keep.iter().map(|&k| u[k] / i[k]).collect(),
        has_phase: true,
    }];
    if let Some(v) = v {
        if let Some(k) = keep.iter().find(|&&k| !v[k].is_finite()) {
            return Err(SmallSignalError::NonFinite {
                path: path.to_path_buf(),
                key: "V".to_string(),
                freq_hz: f_hz[*k],
            });
        }
        transfers.push(Transfer {
            kind: TransferKind::VelocityPerVolt,
            f_hz: freqs,
            value: keep.iter().map(|&k| v[k] / u[k]).collect(),
            has_phase: true,
        });
    }
    Ok(SmallSignalData {
        source: path.display().to_string(),
        transfers,
        sd_m2: None,
    })
}
