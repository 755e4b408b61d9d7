//! Tidy tables: CSV (one row per frequency × level × component × signal × effect set) and JSON.

use std::io::Write;
use std::path::Path;

use crate::analysis::sweep::{Row, SweepTable};
use crate::measurement::atomic::{self, Staged};
use crate::measurement::FileError;

/// Column header of the CSV files.
pub const CSV_HEADER: &str =
    "mode,effects,freq_hz,level_v,low_hz,low_v,signal,component,value,unit";

fn opt(v: Option<f64>) -> String {
    v.map(|x| x.to_string()).unwrap_or_default()
}

/// A CSV cell: quoted (RFC 4180) when it holds a comma, quote or line break.
fn cell(text: &str) -> String {
    if text.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", text.replace('"', "\"\""))
    } else {
        text.to_string()
    }
}

/// One CSV line (no newline) of `row`; numbers in Rust's shortest round-trip form, text
/// cells quoted when needed.
pub fn csv_line(row: &Row) -> String {
    format!(
        "{},{},{},{},{},{},{},{},{},{}",
        cell(&row.mode),
        cell(&row.effects),
        row.freq_hz,
        row.level_v,
        opt(row.low_hz),
        opt(row.low_v),
        cell(&row.signal),
        cell(&row.component),
        row.value,
        cell(&row.unit)
    )
}

fn io_err(path: &Path, e: std::io::Error) -> FileError {
    FileError::new(path, e)
}

/// Writes the rows of `table` as CSV to `path` (atomically: an older file stays intact if
/// the write fails).
pub fn write_csv(table: &SweepTable, path: &Path) -> Result<(), FileError> {
    let mut w = Staged::create(path)?;
    writeln!(w, "{CSV_HEADER}").map_err(|e| io_err(path, e))?;
    for r in &table.rows {
        writeln!(w, "{}", csv_line(r)).map_err(|e| io_err(path, e))?;
    }
    Ok(w.commit()?)
}

/// Writes `{ "meta": meta, "outcomes": […], "rows": […] }` to `path` (non-finite numbers
/// become `null`), atomically.
pub fn write_json(
    table: &SweepTable,
    meta: &serde_json::Value,
    path: &Path,
) -> Result<(), FileError> {
    let doc = serde_json::json!({ "meta": meta, "outcomes": table.outcomes, "rows": table.rows });
    let text = serde_json::to_string_pretty(&doc).map_err(|e| FileError::new(path, e))?;
    Ok(atomic::write(path, text)?)
}

/// Creates the parent folder of `path` if needed.
pub fn ensure_parent(path: &Path) -> Result<(), FileError> {
    match path.parent() {
        Some(dir) if !dir.as_os_str().is_empty() => {
            std::fs::create_dir_all(dir).map_err(|e| io_err(dir, e))
        }
        _ => Ok(()),
    }
}
