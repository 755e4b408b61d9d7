//! The measured curve sets of a curve diagnosis: one CSV each (harmonic or two-tone),
//! its level voltages, and its test signal, stated by the CSV or the command line rather
//! than assumed.
//!
//! A CSV states its test signal in comment lines (`# key = value` or `# key: value`,
//! anywhere in the file; the CSV reader skips them):
//! - `two_tone_ratio = 4` — bass:voice amplitude ratio of a two-tone test;
//! - `level_voltage_is = total` (or `each`) — whether a level's V rms is the whole
//!   two-tone signal's or the bass tone's own (the voice tone is then that / the ratio);
//! - `bass_hz = 30` — the bass tone (else from a `bass<f>Hz` in the file name);
//! - `level_voltage_v_rms = 88dB=2.8; 95dB=6.26` — level voltages (else a voltage column);
//! - `bass_excursion_mm = 88dB=5.2; 95dB=10.5` — a stated bass-tone excursion per level
//!   (e.g. a "calculated Xmax"), checked against the model's.
//!
//! When the CSV and the command line both state a quantity they must agree; a
//! disagreement is an error naming the file and the key.

use crate::compare::distortion::{bass_hz_from_name, LevelVoltage, TwoToneSignal};
use crate::compare::distortion_csv::{DistortionCsvError, DistortionCurves};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::Path;

/// What kind of test a curve set holds.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub enum TestKind {
    /// Harmonic distortion of a single sine: HD2…HD5 in dB re the fundamental.
    Harmonic,
    /// Two-tone modulation distortion: Ld2, Ld3 in dB re the voice tone.
    TwoTone {
        /// Bass tone, Hz.
        bass_hz: f64,
        /// The test signal.
        signal: TwoToneSignal,
    },
}

impl TestKind {
    /// The compared components.
    pub(crate) fn components(&self) -> &'static [&'static str] {
        match self {
            TestKind::Harmonic => &["HD2", "HD3", "HD4", "HD5"],
            TestKind::TwoTone { .. } => &["Ld2", "Ld3"],
        }
    }
}

/// Where a test-signal statement came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub(crate) enum Stated {
    /// The CSV's comment lines.
    Csv,
    /// The command line.
    CommandLine,
    /// Neither: the default (4:1, total) is assumed.
    Assumed,
}

/// One measured curve set (one CSV).
#[derive(Clone, Debug)]
pub struct CurveSet {
    /// The file (for messages and reports).
    pub(crate) origin: String,
    /// Harmonic or two-tone, with the test signal.
    pub(crate) kind: TestKind,
    /// Where the test signal came from.
    pub(crate) signal_stated: Stated,
    /// The curves (dB).
    pub curves: DistortionCurves,
    /// Voltage of each level, V rms (levels without one are not compared).
    pub(crate) level_voltage_v_rms: BTreeMap<String, f64>,
    /// Stated bass-tone excursion (one way, mm) per level, when the file states one.
    pub stated_bass_excursion_mm: BTreeMap<String, f64>,
    /// Excitation frequencies compared: from, to (Hz) and points per octave.
    pub(crate) grid: FrequencyGrid,
}

/// Excitation frequencies at which curves are compared.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct FrequencyGrid {
    /// Lowest, Hz.
    pub f_lo_hz: f64,
    /// Highest, Hz.
    pub f_hi_hz: f64,
    /// Points per octave.
    pub per_octave: f64,
}

impl FrequencyGrid {
    /// The frequencies, Hz.
    pub(crate) fn frequencies(&self) -> Vec<f64> {
        let n_oct = (self.f_hi_hz / self.f_lo_hz).log2();
        let count = (n_oct * self.per_octave + 1e-9).floor() as usize + 1;
        (0..count)
            .map(|k| self.f_lo_hz * 2f64.powf(k as f64 / self.per_octave))
            .collect()
    }
}

/// What the command line says about a curve set.
#[derive(Clone, Debug, Default)]
pub struct SetOptions {
    /// `--two-tone-ratio`.
    pub two_tone_ratio: Option<f64>,
    /// `--level-voltage-is`.
    pub level_voltage_is: Option<LevelVoltage>,
    /// `--level-voltage` (label → V rms): wins over a voltage column, must agree with a
    /// `level_voltage_v_rms` comment.
    pub level_voltage_v_rms: BTreeMap<String, f64>,
    /// Frequency grid of harmonic tests (default 25 Hz … 1.6 kHz, 2 per octave).
    pub harmonic_grid: Option<FrequencyGrid>,
    /// Frequency grid of two-tone tests (default 200 Hz … 3.2 kHz, 2 per octave).
    pub two_tone_grid: Option<FrequencyGrid>,
}

/// Default harmonic grid: 25 Hz … 1.6 kHz, 2 points per octave.
pub(crate) const HARMONIC_GRID: FrequencyGrid = FrequencyGrid {
    f_lo_hz: 25.0,
    f_hi_hz: 1600.0,
    per_octave: 2.0,
};

/// Default two-tone grid (voice tone): 200 Hz … 3.2 kHz, 2 points per octave.
pub(crate) const TWO_TONE_GRID: FrequencyGrid = FrequencyGrid {
    f_lo_hz: 200.0,
    f_hi_hz: 3200.0,
    per_octave: 2.0,
};

/// Why a curve set was refused.
#[derive(Debug, thiserror::Error)]
pub enum CurveSetError {
    /// The CSV itself.
    #[error(transparent)]
    Csv(#[from] DistortionCsvError),
    /// A statement in a comment line.
    #[error("{file}:{line}: `{key}`: {reason}")]
    Statement {
        /// File.
        file: String,
        /// 1-based line.
        line: usize,
        /// Key.
        key: String,
        /// What is wrong.
        reason: String,
    },
    /// The CSV and the command line disagree.
    #[error("{file}: `{key}` is {in_file} in the file but {on_command_line} on the command line")]
    Conflict {
        /// File.
        file: String,
        /// Key.
        key: String,
        /// The file's value.
        in_file: String,
        /// The command line's value.
        on_command_line: String,
    },
    /// Nothing to compare.
    #[error("{file}: no level has a voltage (give --level-voltage LEVEL=V or a voltage column)")]
    NoVoltage {
        /// File.
        file: String,
    },
}

/// The statements found in a CSV's comment lines.
#[derive(Clone, Debug, Default, PartialEq)]
pub(crate) struct CsvStatements {
    /// `two_tone_ratio`.
    pub(crate) two_tone_ratio: Option<f64>,
    /// `level_voltage_is`.
    pub(crate) level_voltage_is: Option<LevelVoltage>,
    /// `bass_hz`.
    pub(crate) bass_hz: Option<f64>,
    /// `level_voltage_v_rms`.
    pub(crate) level_voltage_v_rms: BTreeMap<String, f64>,
    /// `bass_excursion_mm`.
    pub(crate) bass_excursion_mm: BTreeMap<String, f64>,
}

/// Parses `each` / `total`.
pub fn parse_level_voltage(text: &str) -> Option<LevelVoltage> {
    match text.trim().to_ascii_lowercase().as_str() {
        "each" | "bass" | "per_tone" => Some(LevelVoltage::Each),
        "total" | "sum" => Some(LevelVoltage::Total),
        _ => None,
    }
}

fn positive(text: &str) -> Option<f64> {
    text.trim()
        .parse::<f64>()
        .ok()
        .filter(|v| v.is_finite() && *v > 0.0)
}

/// An item of a `LABEL=VALUE` list ([`parse_level_map`]) that cannot be read; the caller
/// names the file and key, or the option.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum LevelMapError {
    /// An item without `=`.
    #[error("`{item}` is not LEVEL=VALUE")]
    NotAPair {
        /// The item as written (trimmed).
        item: String,
    },
    /// A value that is not a positive finite number.
    #[error("`{value}` is not a positive number")]
    NotPositive {
        /// The value as written (trimmed).
        value: String,
    },
}

/// Parses `LABEL=VALUE` items separated by `;` or `,` (values positive).
pub fn parse_level_map(text: &str) -> Result<BTreeMap<String, f64>, LevelMapError> {
    let mut out = BTreeMap::new();
    for item in text.split([';', ',']).filter(|s| !s.trim().is_empty()) {
        let (l, v) = item
            .split_once('=')
            .ok_or_else(|| LevelMapError::NotAPair {
                item: item.trim().to_string(),
            })?;
        let v = positive(v).ok_or_else(|| LevelMapError::NotPositive {
            value: v.trim().to_string(),
        })?;
        out.insert(l.trim().to_string(), v);
    }
    Ok(out)
}

impl CsvStatements {
    /// Reads the statements of `text` (`origin` names the file in errors).
    pub(crate) fn parse(text: &str, origin: &str) -> Result<CsvStatements, CurveSetError> {
        let mut s = CsvStatements::default();
        for (idx, line) in text.lines().enumerate() {
            let Some(body) = line.trim_start().strip_prefix('#') else {
                continue;
            };
            let Some(pos) = body.find(['=', ':']) else {
                continue;
            };
            let key = body[..pos].trim().to_ascii_lowercase();
            let value = body[pos + 1..].trim();
            let err = |reason: String| CurveSetError::Statement {
                file: origin.to_string(),
                line: idx + 1,
                key: key.clone(),
                reason,
            };
            match key.as_str() {
                "two_tone_ratio" => {
                    s.two_tone_ratio = Some(positive(value).ok_or_else(|| {
                        err(format!("`{value}` is not a positive number (bass:voice)"))
                    })?)
                }
                "level_voltage_is" => {
                    s.level_voltage_is = Some(
                        parse_level_voltage(value)
                            .ok_or_else(|| err(format!("`{value}` is neither each nor total")))?,
                    )
                }
                "bass_hz" => {
                    s.bass_hz = Some(
                        positive(value)
                            .ok_or_else(|| err(format!("`{value}` is not a frequency in Hz")))?,
                    )
                }
                "level_voltage_v_rms" => {
                    s.level_voltage_v_rms =
                        parse_level_map(value).map_err(|e| err(e.to_string()))?
                }
                "bass_excursion_mm" => {
                    s.bass_excursion_mm = parse_level_map(value).map_err(|e| err(e.to_string()))?
                }
                _ => {}
            }
        }
        Ok(s)
    }
}

fn agree<T: PartialEq + std::fmt::Debug>(
    file: &str,
    key: &str,
    in_file: Option<T>,
    cli: Option<T>,
) -> Result<Option<(T, Stated)>, CurveSetError> {
    match (in_file, cli) {
        (Some(a), Some(b)) if a != b => Err(CurveSetError::Conflict {
            file: file.to_string(),
            key: key.to_string(),
            in_file: format!("{a:?}"),
            on_command_line: format!("{b:?}"),
        }),
        (Some(a), _) => Ok(Some((a, Stated::Csv))),
        (None, Some(b)) => Ok(Some((b, Stated::CommandLine))),
        (None, None) => Ok(None),
    }
}

impl CurveSet {
    /// Reads a CSV and resolves its test signal and voltages.
    pub fn read(path: &Path, opts: &SetOptions) -> Result<CurveSet, CurveSetError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| DistortionCsvError::Io {
            file: file.clone(),
            source,
        })?;
        let stem = path.file_stem().and_then(|s| s.to_str()).unwrap_or("level");
        let level = crate::compare::distortion_csv::level_from_stem(stem);
        let curves = DistortionCurves::parse(&text, &file, &level)?;
        let statements = CsvStatements::parse(&text, &file)?;
        CurveSet::from_parts(&file, curves, &statements, opts)
    }

    /// A set from parsed curves and statements (`origin` names the source).
    pub(crate) fn from_parts(
        origin: &str,
        curves: DistortionCurves,
        st: &CsvStatements,
        opts: &SetOptions,
    ) -> Result<CurveSet, CurveSetError> {
        let file = origin;
        let is_two_tone = curves
            .components()
            .iter()
            .any(|c| c.starts_with("Ld") || c.starts_with("AMD"));
        let bass = st.bass_hz.or_else(|| {
            let name = Path::new(origin)
                .file_name()
                .and_then(|n| n.to_str())
                .unwrap_or(origin);
            bass_hz_from_name(name)
        });
        let kind = match (is_two_tone, bass) {
            (false, _) => TestKind::Harmonic,
            (true, None) => {
                return Err(CurveSetError::Statement {
                    file: file.to_string(),
                    line: 0,
                    key: "bass_hz".into(),
                    reason: "a two-tone test needs its bass tone (`# bass_hz = 30` or bass30Hz in the file name)".into(),
                })
            }
            (true, Some(bass_hz)) => TestKind::TwoTone { bass_hz, signal: TwoToneSignal::default() },
        };
        let ratio = agree(
            file,
            "two_tone_ratio",
            st.two_tone_ratio,
            opts.two_tone_ratio,
        )?;
        let meaning = agree(
            file,
            "level_voltage_is",
            st.level_voltage_is,
            opts.level_voltage_is,
        )?;
        let mut signal_stated = Stated::Assumed;
        let kind = match kind {
            TestKind::TwoTone {
                bass_hz,
                mut signal,
            } => {
                if let Some((r, s)) = ratio {
                    signal.ratio = r;
                    signal_stated = s;
                }
                if let Some((m, s)) = meaning {
                    signal.level_voltage_is = m;
                    if signal_stated != Stated::Csv {
                        signal_stated = s;
                    }
                }
                TestKind::TwoTone { bass_hz, signal }
            }
            k => k,
        };
        let mut volts = curves.level_voltage_v_rms.clone();
        for (l, v) in &st.level_voltage_v_rms {
            volts.insert(l.clone(), *v);
        }
        for (l, v) in &opts.level_voltage_v_rms {
            if let Some(f) = st.level_voltage_v_rms.get(l) {
                if (f - v).abs() > 1e-9 * v {
                    return Err(CurveSetError::Conflict {
                        file: file.to_string(),
                        key: format!("level_voltage_v_rms {l}"),
                        in_file: format!("{f} V"),
                        on_command_line: format!("{v} V"),
                    });
                }
            }
            volts.insert(l.clone(), *v);
        }
        let levels = curves.levels();
        volts.retain(|l, _| levels.contains(l));
        if volts.is_empty() {
            return Err(CurveSetError::NoVoltage {
                file: file.to_string(),
            });
        }
        let grid = match kind {
            TestKind::Harmonic => opts.harmonic_grid.unwrap_or(HARMONIC_GRID),
            TestKind::TwoTone { .. } => opts.two_tone_grid.unwrap_or(TWO_TONE_GRID),
        };
        Ok(CurveSet {
            origin: origin.to_string(),
            kind,
            signal_stated,
            curves,
            level_voltage_v_rms: volts,
            stated_bass_excursion_mm: st.bass_excursion_mm.clone(),
            grid,
        })
    }

    /// Levels with a voltage, in the file's order.
    pub(crate) fn levels(&self) -> Vec<(String, f64)> {
        self.curves
            .levels()
            .into_iter()
            .filter_map(|l| self.level_voltage_v_rms.get(&l).map(|v| (l, *v)))
            .collect()
    }

    /// The measured value (dB) of `component` at `level` and `freq_hz`: the digitised
    /// curve, else the reconstructed one (`Ld2_reconstructed`), interpolated in log f
    /// across gaps of at most 1/12 octave.
    pub(crate) fn measured_db(&self, level: &str, component: &str, freq_hz: f64) -> Option<f64> {
        use crate::compare::distortion_csv::interpolate_log_f;
        let max_gap = 1.0 / 12.0;
        interpolate_log_f(&self.curves.curve(level, component), freq_hz, max_gap).or_else(|| {
            let alt = format!("{component}_reconstructed");
            interpolate_log_f(&self.curves.curve(level, &alt), freq_hz, max_gap)
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn statements_are_read_and_conflicts_named() {
        let text = "# two_tone_ratio = 1\n# level_voltage_is: each\n# bass_excursion_mm = 88dB=5.2; 95dB=10.5\nfreq_hz,curve,value,unit,level\n300,Ld2,-40,dB,88dB\n";
        let st = CsvStatements::parse(text, "imd_bass30Hz.csv").unwrap();
        assert_eq!(st.two_tone_ratio, Some(1.0));
        assert_eq!(st.level_voltage_is, Some(LevelVoltage::Each));
        assert_eq!(st.bass_excursion_mm["95dB"], 10.5);
        let curves = DistortionCurves::parse(text, "imd_bass30Hz.csv", "x").unwrap();
        let mut opts = SetOptions::default();
        opts.level_voltage_v_rms.insert("88dB".into(), 2.83);
        let set = CurveSet::from_parts("imd_bass30Hz.csv", curves.clone(), &st, &opts).unwrap();
        assert_eq!(set.signal_stated, Stated::Csv);
        match set.kind {
            TestKind::TwoTone { bass_hz, signal } => {
                assert_eq!(bass_hz, 30.0);
                assert_eq!(signal.ratio, 1.0);
                // each: the bass tone carries the level's voltage.
                let (a1, a2) = signal.peaks_v(2.0);
                assert!((a1 - 2.0 * 2f64.sqrt()).abs() < 1e-12 && (a2 - a1).abs() < 1e-12);
            }
            TestKind::Harmonic => panic!("two-tone expected"),
        }
        opts.two_tone_ratio = Some(4.0);
        let e = CurveSet::from_parts("imd_bass30Hz.csv", curves, &st, &opts).unwrap_err();
        assert!(
            e.to_string().contains("imd_bass30Hz.csv") && e.to_string().contains("two_tone_ratio"),
            "{e}"
        );
        let bad = CsvStatements::parse("# level_voltage_is = peak\n", "b.csv").unwrap_err();
        assert!(bad.to_string().starts_with("b.csv:1"), "{bad}");
    }

    #[test]
    fn total_and_each_split_the_voltage_as_stated() {
        let total = TwoToneSignal::default();
        let (a1, a2) = total.peaks_v(1.0);
        // 4:1 and the RMS of the sum is 1 V.
        assert!((a1 / a2 - 4.0).abs() < 1e-12);
        assert!(((a1 * a1 + a2 * a2) / 2.0 - 1.0).abs() < 1e-12);
    }
}
