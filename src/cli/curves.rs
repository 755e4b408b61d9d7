//! `diagnose --distortion …` and `fit --distortion …`: the model against measured
//! distortion curves (HD, two-tone IMD) instead of a time-domain recording.

use super::compare::{write_file, ModelArgs};
use clap::Args;
use std::path::{Path, PathBuf};
use voicecoil::diagnose::curves::data::{self, CurveSet, FrequencyGrid, SetOptions};
use voicecoil::diagnose::curves::{self, report, CurveOptions};
use voicecoil::model::{Speaker, Strengths};

/// Arguments shared by `diagnose` and `fit` for measured distortion curves.
#[derive(Args, Debug, Clone, Default)]
pub struct CurveArgs {
    /// Measured distortion curves (CSV: HD2…HD5 or Ld2/Ld3 in dB or %, long or wide);
    /// repeat for several files (e.g. an HD and two IMD sets).
    #[arg(long)]
    pub distortion: Vec<PathBuf>,
    /// Two-tone bass:voice amplitude ratio (e.g. 4 for 4:1); must agree with a
    /// `# two_tone_ratio` line of the CSV; default 4 when neither states it.
    #[arg(long)]
    pub two_tone_ratio: Option<f64>,
    /// What a two-tone level's voltage is: `total` (RMS of the whole signal) or `each`
    /// (the bass tone's RMS); must agree with a `# level_voltage_is` line of the CSV.
    #[arg(long)]
    pub level_voltage_is: Option<String>,
    /// Voltage (V rms) of each level, e.g. `88dB=2.8,94dB=5.58` (default: the CSV's).
    #[arg(long, default_value = "")]
    pub level_voltage: String,
    /// Harmonic grid: lowest, highest fundamental (Hz) and points per octave, e.g. `25,1600,3`.
    #[arg(long)]
    pub hd_grid: Option<String>,
    /// Two-tone grid (voice tone): e.g. `200,3200,2`.
    #[arg(long)]
    pub imd_grid: Option<String>,
    /// Also print the table per component, band and level.
    #[arg(long)]
    pub table: bool,
}

fn grid(text: &Option<String>, flag: &str) -> Result<Option<FrequencyGrid>, String> {
    let Some(t) = text else { return Ok(None) };
    let v: Vec<f64> = t
        .split(',')
        .map(|s| s.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| format!("{flag}: `{t}` is not LO,HI,PER_OCTAVE"))?;
    match v[..] {
        [lo, hi, n] if lo > 0.0 && hi > lo && n > 0.0 => Ok(Some(FrequencyGrid {
            f_lo_hz: lo,
            f_hi_hz: hi,
            per_octave: n,
        })),
        _ => Err(format!(
            "{flag}: `{t}` must be LO,HI,PER_OCTAVE with 0 < LO < HI"
        )),
    }
}

impl CurveArgs {
    /// The curve sets, with the stated test signals (errors name the file and the key).
    pub fn sets(&self) -> Result<Vec<CurveSet>, String> {
        let level_voltage_is = match &self.level_voltage_is {
            Some(t) => Some(data::parse_level_voltage(t).ok_or_else(|| {
                format!("--level-voltage-is: `{t}` is neither `each` nor `total`")
            })?),
            None => None,
        };
        if let Some(r) = self.two_tone_ratio {
            if !(r.is_finite() && r > 0.0) {
                return Err(format!("--two-tone-ratio: `{r}` must be a positive number"));
            }
        }
        let opts = SetOptions {
            two_tone_ratio: self.two_tone_ratio,
            level_voltage_is,
            level_voltage_v_rms: data::parse_level_map(&self.level_voltage)
                .map_err(|e| format!("--level-voltage: {e}"))?,
            harmonic_grid: grid(&self.hd_grid, "--hd-grid")?,
            two_tone_grid: grid(&self.imd_grid, "--imd-grid")?,
        };
        self.distortion
            .iter()
            .map(|f| CurveSet::read(f, &opts).map_err(|e| e.to_string()))
            .collect()
    }
}

fn load(model: &ModelArgs, a: &CurveArgs) -> Result<(Speaker, Strengths, Vec<CurveSet>), String> {
    let (spk, st) = model.load()?;
    let sets = a.sets()?;
    Ok((spk, st, sets))
}

/// `diagnose --distortion …`.
pub fn run_diagnose(
    model: &ModelArgs,
    a: &CurveArgs,
    report_path: Option<&Path>,
    json: Option<&Path>,
) -> Result<(), String> {
    let (spk, st, sets) = load(model, a)?;
    let d = curves::diagnose_curves(&spk, st, &sets, &CurveOptions::default(), &|l| {
        eprintln!("{l}")
    })
    .map_err(|e| e.to_string())?;
    print!("{}", report::text(&d, a.table));
    if let Some(p) = report_path {
        write_file(p, &report::html(&d, &sets))?;
    }
    if let Some(p) = json {
        write_file(
            p,
            &serde_json::to_string_pretty(&d).map_err(|e| e.to_string())?,
        )?;
    }
    Ok(())
}

/// `fit --distortion … --out fitted.toml`.
pub fn run_fit(
    model: &ModelArgs,
    a: &CurveArgs,
    out: &Path,
    json: Option<&Path>,
) -> Result<(), String> {
    let (spk, st, sets) = load(model, a)?;
    let f = curves::fit_curves(&spk, st, &sets, &CurveOptions::default(), &|l| {
        eprintln!("{l}")
    })
    .map_err(|e| e.to_string())?;
    print!("{}", report::text(&f.diagnosis, false));
    if f.changed.is_empty() {
        println!("nothing significant to add: the preset is the input model");
    } else {
        println!(
            "fitted {}: RMS error over every point {:.1} dB → {:.1} dB, median |error| {:.1} dB → {:.1} dB",
            f.changed.join(" + "),
            f.before.rms_db,
            f.after.rms_db,
            f.before.median_abs_db,
            f.after.median_abs_db
        );
    }
    let enabled: Vec<&str> = f.fitted.strengths.enabled().map(|e| e.key()).collect();
    let files: Vec<String> = a
        .distortion
        .iter()
        .map(|p| p.display().to_string())
        .collect();
    let note = format!(
        "fitted by voicecoil fit --distortion to {} ({}); effects on: {}",
        files.join(", "),
        if f.changed.is_empty() {
            "nothing changed".to_string()
        } else {
            f.changed.join(" + ")
        },
        if f.fitted.strengths == Strengths::all() {
            "all".to_string()
        } else {
            enabled.join(",")
        }
    );
    write_file(
        out,
        &voicecoil::fit::preset_out::preset_toml(&f.fitted.speaker, &f.fitted.strengths, &note)
            .map_err(|e| format!("{}: {e}", out.display()))?,
    )?;
    println!("wrote {}", out.display());
    if f.fitted.strengths != Strengths::all() {
        println!("note: use --effects {} with this model", enabled.join(","));
    }
    if let Some(j) = json {
        let v = serde_json::json!({
            "changed": f.changed,
            "before": f.before,
            "after": f.after,
            "diagnosis": f.diagnosis,
        });
        write_file(
            j,
            &serde_json::to_string_pretty(&v).map_err(|e| e.to_string())?,
        )?;
    }
    Ok(())
}
