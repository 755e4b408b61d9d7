//! Import of measured distortion curves from CSV (a Klippel or REW export, or
//! digitised plots): frequency, level, component, value in % or dB.
//!
//! Two layouts are accepted, recognised from the header:
//! - **long**: columns `freq…` (Hz), `curve` or `component`, `value`, and
//!   optionally `unit` (`dB…`, `%`/`percent`), `level…` (a label such as
//!   `88dB`) and a voltage column (`…voltage…`, V rms of that level);
//! - **wide**: a `freq…` column and one column per component, named with a
//!   unit suffix (`HD2_dB`, `THD_%`, `HD3_pct`); the level label comes from
//!   the caller (or the file stem).
//!
//! Values are stored in dB (relative to the reference of the export, e.g. the
//! fundamental or the voice tone); percent is converted with `20·log10(p/100)`.
//! Refused, naming the file, the line and the column: a cell that is not a finite number
//! (`nan`, `inf`), a frequency ≤ 0 Hz, a percentage ≤ 0 % (no dB value). Empty cells are
//! skipped (hidden or unplotted points) and counted in [`DistortionCurves::dropped`], so the
//! caller can say how many rows were left out and why.

use std::collections::BTreeMap;
use std::path::Path;
use thiserror::Error;

/// Why a distortion CSV was refused.
#[derive(Debug, Error)]
pub enum DistortionCsvError {
    /// The file could not be read.
    #[error("{file}: cannot read: {source}")]
    Io {
        /// File.
        file: String,
        /// Cause.
        source: std::io::Error,
    },
    /// No header or no data.
    #[error("{file}: empty (no header or no data rows)")]
    Empty {
        /// File.
        file: String,
    },
    /// A required column is missing.
    #[error("{file}: missing column `{column}` in the header")]
    MissingColumn {
        /// File.
        file: String,
        /// The column that is needed.
        column: String,
    },
    /// A cell is not a number.
    #[error("{file}:{line}: column `{column}`: `{text}` is not a number")]
    BadNumber {
        /// File.
        file: String,
        /// 1-based line.
        line: usize,
        /// Column name.
        column: String,
        /// The cell.
        text: String,
    },
    /// A unit that is neither dB nor percent.
    #[error("{file}:{line}: column `{column}`: unknown unit `{text}` (expected dB or %)")]
    UnknownUnit {
        /// File.
        file: String,
        /// 1-based line (0: header).
        line: usize,
        /// Column name.
        column: String,
        /// The unit text.
        text: String,
    },
    /// A number that cannot be a value of its column (non-finite, frequency ≤ 0, % ≤ 0).
    #[error("{file}:{line}: column `{column}`: `{text}` {why}")]
    OutOfRange {
        /// File.
        file: String,
        /// 1-based line.
        line: usize,
        /// Column name.
        column: String,
        /// The cell.
        text: String,
        /// Why it is refused.
        why: &'static str,
    },
    /// A row with fewer cells than the header.
    #[error("{file}:{line}: {found} cells, the header has {expected}")]
    ShortRow {
        /// File.
        file: String,
        /// 1-based line.
        line: usize,
        /// Cells found.
        found: usize,
        /// Cells in the header.
        expected: usize,
    },
}

/// One point of a distortion curve.
#[derive(Clone, Debug, PartialEq)]
pub struct DistortionPoint {
    /// Excitation frequency (fundamental or voice tone), Hz.
    pub freq_hz: f64,
    /// Level label, e.g. "88dB".
    pub level: String,
    /// Component name, e.g. "HD2", "THD", "Ld2".
    pub component: String,
    /// Value, dB re the export's reference.
    pub value_db: f64,
}

/// A set of measured distortion curves.
#[derive(Clone, Debug, Default)]
pub struct DistortionCurves {
    /// All points in file order.
    pub points: Vec<DistortionPoint>,
    /// Voltage (V rms) per level label, when the file states it.
    pub level_voltage_v_rms: BTreeMap<String, f64>,
    /// Data lines (1-based) left out because their frequency or every value was empty.
    pub dropped: Vec<usize>,
}

enum Unit {
    Db,
    Percent,
}

fn parse_unit(text: &str) -> Option<Unit> {
    let t = text.trim().to_ascii_lowercase();
    if t.starts_with("db") {
        Some(Unit::Db)
    } else if t == "%" || t.starts_with("percent") || t == "pct" {
        Some(Unit::Percent)
    } else {
        None
    }
}

/// The value in dB; `None` for a percentage ≤ 0 (it has no dB value).
fn to_db(v: f64, unit: &Unit) -> Option<f64> {
    match unit {
        Unit::Db => Some(v),
        Unit::Percent if v > 0.0 => Some(20.0 * (v / 100.0).log10()),
        Unit::Percent => None,
    }
}

impl DistortionCurves {
    /// Read a CSV file; `level` names the level of a wide file (default: the file stem).
    pub fn read(path: &Path, level: Option<&str>) -> Result<Self, DistortionCsvError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| DistortionCsvError::Io {
            file: file.clone(),
            source,
        })?;
        let stem = path.file_stem().and_then(|s| s.to_str()).unwrap_or("level");
        let default_level = level
            .map(str::to_string)
            .unwrap_or_else(|| level_from_stem(stem));
        Self::parse(&text, &file, &default_level)
    }

    /// Parse CSV text; `origin` names the source in errors.
    pub fn parse(
        text: &str,
        origin: &str,
        default_level: &str,
    ) -> Result<Self, DistortionCsvError> {
        let file = origin.to_string();
        let mut lines = text
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty() && !l.starts_with('#'));
        let (_, header) = lines
            .next()
            .ok_or(DistortionCsvError::Empty { file: file.clone() })?;
        let cols: Vec<String> = header.split(',').map(|c| c.trim().to_string()).collect();
        let find =
            |pred: &dyn Fn(&str) -> bool| cols.iter().position(|c| pred(&c.to_ascii_lowercase()));
        let freq =
            find(&|c| c.starts_with("freq") || c == "f_hz" || c == "hz").ok_or_else(|| {
                DistortionCsvError::MissingColumn {
                    file: file.clone(),
                    column: "freq_hz".into(),
                }
            })?;
        let comp_col = find(&|c| c == "curve" || c == "component");
        let value_col = find(&|c| c == "value");
        let mut out = DistortionCurves::default();
        let out_of_range = |cell: &str, line: usize, col: usize, why: &'static str| {
            DistortionCsvError::OutOfRange {
                file: file.clone(),
                line,
                column: cols[col].clone(),
                text: cell.trim().to_string(),
                why,
            }
        };
        let number =
            |cell: &str, line: usize, col: usize| -> Result<Option<f64>, DistortionCsvError> {
                let t = cell.trim();
                if t.is_empty() {
                    return Ok(None);
                }
                let v = t
                    .parse::<f64>()
                    .map_err(|_| DistortionCsvError::BadNumber {
                        file: file.clone(),
                        line,
                        column: cols[col].clone(),
                        text: t.to_string(),
                    })?;
                if !v.is_finite() {
                    return Err(out_of_range(cell, line, col, "is not a finite number"));
                }
                Ok(Some(v))
            };
        let frequency = |cell: &str, line: usize| -> Result<Option<f64>, DistortionCsvError> {
            match number(cell, line, freq)? {
                Some(f) if f <= 0.0 => Err(out_of_range(
                    cell,
                    line,
                    freq,
                    "is not a positive frequency (Hz)",
                )),
                f => Ok(f),
            }
        };
        let in_db = |v: f64, unit: &Unit, cell: &str, line: usize, col: usize| {
            to_db(v, unit).ok_or_else(|| {
                out_of_range(cell, line, col, "is not above 0 % (it has no dB value)")
            })
        };
        let mut rows = 0usize;
        match (comp_col, value_col) {
            (Some(cc), Some(vc)) => {
                let unit_col = find(&|c| c == "unit");
                let level_col = find(&|c| c.starts_with("level"));
                let volt_col = find(&|c| c.contains("voltage"));
                for (idx, line) in lines {
                    let ln = idx + 1;
                    let cells = row_cells(line, ln, cols.len(), &file)?;
                    let (Some(f), Some(v)) =
                        (frequency(cells[freq], ln)?, number(cells[vc], ln, vc)?)
                    else {
                        out.dropped.push(ln);
                        continue;
                    };
                    let unit = match unit_col {
                        Some(uc) => parse_unit(cells[uc]).ok_or_else(|| {
                            DistortionCsvError::UnknownUnit {
                                file: file.clone(),
                                line: ln,
                                column: cols[uc].clone(),
                                text: cells[uc].trim().to_string(),
                            }
                        })?,
                        None => Unit::Db,
                    };
                    let level = level_col
                        .map(|l| cells[l].trim().to_string())
                        .unwrap_or_else(|| default_level.to_string());
                    if let Some(vcol) = volt_col {
                        if let Some(volts) = number(cells[vcol], ln, vcol)? {
                            if volts <= 0.0 {
                                return Err(out_of_range(
                                    cells[vcol],
                                    ln,
                                    vcol,
                                    "is not a positive voltage (V rms)",
                                ));
                            }
                            out.level_voltage_v_rms.insert(level.clone(), volts);
                        }
                    }
                    out.points.push(DistortionPoint {
                        freq_hz: f,
                        level,
                        component: cells[cc].trim().to_string(),
                        value_db: in_db(v, &unit, cells[vc], ln, vc)?,
                    });
                    rows += 1;
                }
            }
            _ => {
                // Wide: every other column is a component with a unit suffix.
                let mut comps = Vec::new();
                for (i, c) in cols.iter().enumerate() {
                    if i == freq {
                        continue;
                    }
                    let (name, unit_text) = match c.rsplit_once('_') {
                        Some((n, u)) => (n.to_string(), u.to_string()),
                        None => (c.clone(), String::new()),
                    };
                    let unit =
                        parse_unit(&unit_text).ok_or_else(|| DistortionCsvError::UnknownUnit {
                            file: file.clone(),
                            line: 0,
                            column: c.clone(),
                            text: unit_text.clone(),
                        })?;
                    comps.push((i, name, unit));
                }
                for (idx, line) in lines {
                    let ln = idx + 1;
                    let cells = row_cells(line, ln, cols.len(), &file)?;
                    let Some(f) = frequency(cells[freq], ln)? else {
                        out.dropped.push(ln);
                        continue;
                    };
                    let before = out.points.len();
                    for (i, name, unit) in &comps {
                        if let Some(v) = number(cells[*i], ln, *i)? {
                            out.points.push(DistortionPoint {
                                freq_hz: f,
                                level: default_level.to_string(),
                                component: name.clone(),
                                value_db: in_db(v, unit, cells[*i], ln, *i)?,
                            });
                        }
                    }
                    if out.points.len() == before {
                        out.dropped.push(ln);
                    }
                    rows += 1;
                }
            }
        }
        if rows == 0 {
            return Err(DistortionCsvError::Empty { file });
        }
        Ok(out)
    }

    /// "dropped N rows (lines a, b, c…): empty frequency or value", or `None` when none were.
    pub fn dropped_summary(&self) -> Option<String> {
        if self.dropped.is_empty() {
            return None;
        }
        let shown: Vec<String> = self
            .dropped
            .iter()
            .take(10)
            .map(|l| l.to_string())
            .collect();
        let more = if self.dropped.len() > 10 { ", …" } else { "" };
        Some(format!(
            "dropped {} row(s) with an empty frequency or value (line {}{more})",
            self.dropped.len(),
            shown.join(", ")
        ))
    }

    /// Level labels in first-seen order.
    pub fn levels(&self) -> Vec<String> {
        let mut v: Vec<String> = Vec::new();
        for p in &self.points {
            if !v.contains(&p.level) {
                v.push(p.level.clone());
            }
        }
        v
    }

    /// Component names in first-seen order.
    pub(crate) fn components(&self) -> Vec<String> {
        let mut v: Vec<String> = Vec::new();
        for p in &self.points {
            if !v.contains(&p.component) {
                v.push(p.component.clone());
            }
        }
        v
    }

    /// The curve `(freq_hz, value_db)` of one level and component, sorted by frequency.
    pub(crate) fn curve(&self, level: &str, component: &str) -> Vec<(f64, f64)> {
        let mut c: Vec<(f64, f64)> = self
            .points
            .iter()
            .filter(|p| p.level == level && p.component == component)
            .map(|p| (p.freq_hz, p.value_db))
            .collect();
        c.sort_by(|a, b| a.0.total_cmp(&b.0));
        c
    }
}

/// A level label from a file stem: the last `_`-separated part
/// (`hd_88dB` → `88dB`).
pub(crate) fn level_from_stem(stem: &str) -> String {
    stem.rsplit('_').next().unwrap_or(stem).to_string()
}

/// Value of a sorted curve at `freq_hz` by linear interpolation in log f;
/// `None` outside the curve or across a gap wider than `max_gap_oct` octaves.
pub(crate) fn interpolate_log_f(
    curve: &[(f64, f64)],
    freq_hz: f64,
    max_gap_oct: f64,
) -> Option<f64> {
    let i = curve.partition_point(|p| p.0 < freq_hz);
    if i < curve.len() && (curve[i].0 - freq_hz).abs() < 1e-9 * freq_hz {
        return Some(curve[i].1);
    }
    if i == 0 || i >= curve.len() {
        return None;
    }
    let (a, b) = (curve[i - 1], curve[i]);
    if (b.0 / a.0).log2() > max_gap_oct {
        return None;
    }
    let t = (freq_hz / a.0).ln() / (b.0 / a.0).ln();
    Some(a.1 + t * (b.1 - a.1))
}

/// The comma-separated cells of data line `line` (1-based `line_no` of `file`); a
/// [`DistortionCsvError::ShortRow`] when it has fewer than the header's `n_cols` cells.
fn row_cells<'a>(
    line: &'a str,
    line_no: usize,
    n_cols: usize,
    file: &str,
) -> Result<Vec<&'a str>, DistortionCsvError> {
    let cells: Vec<&str> = line.split(',').collect();
    if cells.len() < n_cols {
        return Err(DistortionCsvError::ShortRow {
            file: file.to_string(),
            line: line_no,
            found: cells.len(),
            expected: n_cols,
        });
    }
    Ok(cells)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn long_and_wide_and_percent() {
        let long = "freq_hz,curve,value,unit,level_label,est_voltage_V_rms\n100,HD2,1,%,88dB,2.8\n100,HD3,-50,dB_re_fundamental,88dB,2.8\n";
        let c = DistortionCurves::parse(long, "t.csv", "x").unwrap();
        assert_eq!(c.points.len(), 2);
        assert!((c.points[0].value_db + 40.0).abs() < 1e-12);
        assert_eq!(c.level_voltage_v_rms["88dB"], 2.8);
        let wide = "freq_hz,THD_dB,HD2_dB\n100,,-40\n200,-30,-31\n";
        let c = DistortionCurves::parse(wide, "w.csv", "94dB").unwrap();
        assert_eq!(c.curve("94dB", "HD2"), vec![(100.0, -40.0), (200.0, -31.0)]);
        assert_eq!(c.curve("94dB", "THD").len(), 1);
    }

    #[test]
    fn malformed_inputs_are_named() {
        let bad_unit = "freq_hz,curve,value,unit\n100,HD2,1,volts\n";
        assert!(matches!(
            DistortionCurves::parse(bad_unit, "b.csv", "x"),
            Err(DistortionCsvError::UnknownUnit { line: 2, .. })
        ));
        let bad_num = "freq_hz,HD2_dB\n100,abc\n";
        let e = DistortionCurves::parse(bad_num, "n.csv", "x").unwrap_err();
        assert!(
            e.to_string().contains("n.csv:2") && e.to_string().contains("HD2_dB"),
            "{e}"
        );
        assert!(matches!(
            DistortionCurves::parse("HD2_dB\n1\n", "m.csv", "x"),
            Err(DistortionCsvError::MissingColumn { .. })
        ));
        assert!(matches!(
            DistortionCurves::parse("", "e.csv", "x"),
            Err(DistortionCsvError::Empty { .. })
        ));
    }
}
