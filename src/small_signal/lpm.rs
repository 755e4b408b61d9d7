//! Importer for Klippel LPM (linear parameter measurement) text exports and for a TS
//! parameter list written as Python assignments (the layout of
//! `../shared/data/real/xmax-protection-peerless-hdsp830860/`).
//!
//! An LPM export is tab-separated: line 1 the quoted title, line 2 the curve names (one per
//! column pair, e.g. `"Measured"`, `"Fitted without creep"`, `"Fitted"`), line 3 the units
//! (`"Frequency [Hz]"`, `"[Ohm]"` or `"[mm/V]"`), then rows of (frequency, value) pairs; empty
//! cells (an unused `"Imported"` curve) are skipped.

use super::data::{SmallSignalData, Transfer, TransferKind};
use super::model::{LinearModel, C64};
use super::SmallSignalError;
use crate::model::Enclosure;
use std::path::Path;

/// One curve of an LPM export.
#[derive(Clone, Debug, PartialEq)]
pub struct LpmCurve {
    /// Its name in the export (`Measured`, `Fitted`, …).
    pub(crate) name: String,
    /// Its unit as written (`Ohm`, `mm/V`).
    pub(crate) unit: String,
    /// Frequencies (Hz).
    pub(crate) f_hz: Vec<f64>,
    /// Values in `unit`.
    pub values: Vec<f64>,
}

/// A parsed LPM export file.
#[derive(Clone, Debug, PartialEq)]
pub struct LpmExport {
    /// The file's title line.
    pub(crate) title: String,
    /// The curves, in column order.
    pub(crate) curves: Vec<LpmCurve>,
}

/// The text of `path`; the error names the file.
fn read_text(path: &Path) -> Result<String, SmallSignalError> {
    std::fs::read_to_string(path).map_err(|source| SmallSignalError::Io {
        path: path.to_path_buf(),
        action: "cannot read",
        source,
    })
}

fn unquote(s: &str) -> String {
    s.trim().trim_matches('"').trim().to_string()
}

impl LpmExport {
    /// Reads an export; errors name the file and the line.
    pub fn read(path: &Path) -> Result<LpmExport, SmallSignalError> {
        let text = read_text(path)?;
        let mut lines = text.lines();
        let mut header = |line: &'static str| {
            lines
                .next()
                .map(|l| l.split('\t').map(unquote).collect::<Vec<_>>())
                .ok_or_else(|| SmallSignalError::MissingHeader {
                    path: path.to_path_buf(),
                    line,
                })
        };
        let title = header("title")?.join(" ").trim().to_string();
        let names = header("curve-name")?;
        let units = header("unit")?;
        let pairs = units.len() / 2;
        if pairs == 0 {
            return Err(SmallSignalError::NoUnitColumns {
                path: path.to_path_buf(),
            });
        }
        let mut curves: Vec<LpmCurve> = (0..pairs)
            .map(|k| LpmCurve {
                name: names.get(2 * k).cloned().unwrap_or_default(),
                unit: units[2 * k + 1]
                    .trim_start_matches('[')
                    .trim_end_matches(']')
                    .to_string(),
                f_hz: Vec::new(),
                values: Vec::new(),
            })
            .collect();
        for (n, line) in text.lines().enumerate().skip(3) {
            if line.trim().is_empty() {
                continue;
            }
            let cells: Vec<&str> = line.split('\t').collect();
            for (k, curve) in curves.iter_mut().enumerate() {
                let cell = |j: usize| cells.get(j).map(|c| c.trim()).unwrap_or("");
                let (fc, vc) = (cell(2 * k), cell(2 * k + 1));
                if fc.is_empty() && vc.is_empty() {
                    continue;
                }
                let parse = |c: &str| {
                    c.parse::<f64>()
                        .ok()
                        .filter(|v| v.is_finite())
                        .ok_or_else(|| SmallSignalError::NotANumber {
                            path: path.to_path_buf(),
                            line: n + 1,
                            curve: curve.name.clone(),
                            cell: c.to_string(),
                        })
                };
                curve.f_hz.push(parse(fc)?);
                curve.values.push(parse(vc)?);
            }
        }
        curves.retain(|c| !c.f_hz.is_empty());
        Ok(LpmExport { title, curves })
    }

    /// The curve called `name` (case-insensitive).
    pub fn curve(&self, name: &str) -> Option<&LpmCurve> {
        self.curves
            .iter()
            .find(|c| c.name.eq_ignore_ascii_case(name))
    }

    /// Which transfer function the export holds, from its title and unit.
    pub(crate) fn kind(&self) -> Option<TransferKind> {
        let t = self.title.to_ascii_lowercase();
        if t.contains("impedance") {
            Some(TransferKind::Impedance)
        } else if t.contains("x(f)/u(f)") || t.contains("hx(f)") {
            Some(TransferKind::DisplacementPerVolt)
        } else {
            None
        }
    }
}

impl LpmCurve {
    /// The curve as a magnitude-only transfer in SI units (`Ohm`, `mm/V` → m/V, `m/V`).
    pub fn to_transfer(
        &self,
        kind: TransferKind,
        origin: &str,
    ) -> Result<Transfer, SmallSignalError> {
        let scale = match (kind, self.unit.to_ascii_lowercase().as_str()) {
            (TransferKind::Impedance, "ohm" | "Ω") => 1.0,
            (TransferKind::DisplacementPerVolt, "mm/v") => 1e-3,
            (TransferKind::DisplacementPerVolt, "m/v") => 1.0,
            (TransferKind::VelocityPerVolt, "m/s/v" | "(m/s)/v") => 1.0,
            (_, u) => {
                return Err(SmallSignalError::UnitMismatch {
                    origin: origin.to_string(),
                    curve: self.name.clone(),
                    unit: u.to_string(),
                    kind,
                })
            }
        };
        if !super::data::valid_grid(&self.f_hz) || self.f_hz[0] <= 0.0 {
            return Err(SmallSignalError::InvalidFrequencies {
                origin: origin.to_string(),
                curve: self.name.clone(),
            });
        }
        Ok(Transfer {
            kind,
            f_hz: self.f_hz.clone(),
            value: self
                .values
                .iter()
                .map(|v| C64::new(v * scale, 0.0))
                .collect(),
            has_phase: false,
        })
    }
}

/// Reads every LPM export (`*.txt` with a recognised title) in `dir` and takes its `Measured`
/// curve: |Z(f)| and |X/U(f)|.
pub fn read_lpm_dir(dir: &Path) -> Result<SmallSignalData, SmallSignalError> {
    let mut transfers = Vec::new();
    let mut entries: Vec<_> = std::fs::read_dir(dir)
        .map_err(|source| SmallSignalError::Io {
            path: dir.to_path_buf(),
            action: "cannot list",
            source,
        })?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "txt"))
        .collect();
    entries.sort();
    for path in entries {
        let Ok(export) = LpmExport::read(&path) else {
            continue;
        };
        let Some(kind) = export.kind() else { continue };
        let origin = path.display().to_string();
        let measured = export
            .curve("Measured")
            .ok_or_else(|| SmallSignalError::NoMeasuredCurve { path: path.clone() })?;
        transfers.push(measured.to_transfer(kind, &origin)?);
    }
    if !transfers.iter().any(|t| t.kind == TransferKind::Impedance) {
        return Err(SmallSignalError::NoImpedanceExport {
            dir: dir.to_path_buf(),
        });
    }
    Ok(SmallSignalData {
        source: dir.display().to_string(),
        transfers,
        sd_m2: None,
    })
}

/// Thiele–Small parameters as a Klippel report lists them (SI).
#[derive(Clone, Debug, PartialEq)]
pub struct KlippelTs {
    /// Resonance frequency as stated (Hz).
    pub fs_hz: f64,
    /// Re (Ω).
    pub re_ohm: f64,
    /// Le (H).
    pub(crate) le_h: f64,
    /// Qms.
    pub(crate) qms: f64,
    /// Mms (kg).
    pub mms_kg: f64,
    /// Cms (m/N).
    pub cms_m_per_n: f64,
    /// Bl (N/A).
    pub bl_n_per_a: f64,
    /// Sd (m²), if listed.
    pub(crate) sd_m2: Option<f64>,
}

impl KlippelTs {
    /// Reads `name = number` lines (Python assignments; lines whose value is not a plain
    /// number, such as a formula for Rms, are ignored). Keys: fs, Rec (or Re), Lec (or Le),
    /// Qms, Mms, Cms, Bl, optional Sd. Errors name the file and the key.
    pub fn read(path: &Path) -> Result<KlippelTs, SmallSignalError> {
        let text = read_text(path)?;
        let values: Vec<(String, f64)> = text
            .lines()
            .filter_map(|l| l.split_once('='))
            .filter_map(|(k, v)| Some((k.trim().to_ascii_lowercase(), v.trim().parse().ok()?)))
            .collect();
        let find = |keys: &[&str]| {
            values
                .iter()
                .find(|(k, _)| keys.contains(&k.as_str()))
                .map(|(_, v)| *v)
        };
        let need = |keys: &[&'static str]| {
            find(keys)
                .filter(|v| v.is_finite() && *v > 0.0)
                .ok_or_else(|| SmallSignalError::MissingParameter {
                    path: path.to_path_buf(),
                    key: keys[0],
                })
        };
        Ok(KlippelTs {
            fs_hz: need(&["fs"])?,
            re_ohm: need(&["rec", "re"])?,
            le_h: need(&["lec", "le"])?,
            qms: need(&["qms"])?,
            mms_kg: need(&["mms"])?,
            cms_m_per_n: need(&["cms"])?,
            bl_n_per_a: need(&["bl"])?,
            sd_m2: find(&["sd"]),
        })
    }

    /// The linear model of these parameters, infinite baffle, no L2R2, no creep;
    /// `Rms = 1/(2π·fs·Cms·Qms)` with the stated fs (the report's own relation).
    pub fn to_model(&self) -> LinearModel {
        LinearModel {
            re_ohm: self.re_ohm,
            le_h: self.le_h,
            l2_h: 0.0,
            r2_ohm: 0.0,
            bl_n_per_a: self.bl_n_per_a,
            mms_kg: self.mms_kg,
            kms_n_per_m: 1.0 / self.cms_m_per_n,
            rms_kg_per_s: 1.0
                / (2.0 * std::f64::consts::PI * self.fs_hz * self.cms_m_per_n * self.qms),
            creep: Vec::new(),
            creep_parallel: Vec::new(),
            sd_m2: self.sd_m2.unwrap_or(0.0),
            enclosure: Enclosure::InfiniteBaffle,
        }
    }
}
