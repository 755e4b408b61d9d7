//! `voicecoil compare`: simulate a model with a measurement's voltage and
//! report the error per signal (overall, by band, level, time; components;
//! nuisance delay and gain; noise floor), as text, JSON and HTML. Also
//! measured distortion curves (CSV) vs the model's prediction.

use clap::Args;
use std::path::{Path, PathBuf};
use voicecoil::compare::distortion_csv::DistortionCurves;
use voicecoil::compare::run::{compare_recording, html_report, summary_text};
use voicecoil::compare::CompareOptions;
use voicecoil::engine::Oversampling;
use voicecoil::measurement::recording::Recording;
use voicecoil::measurement::Bundle;
use voicecoil::model::{Speaker, Strengths};

/// The model: a preset and the effects switched on.
#[derive(Args, Debug, Clone)]
pub struct ModelArgs {
    /// Model preset (TOML), e.g. presets/driver-b.toml or a fitted model; or a model JSON
    /// (`reference-speaker-model/1`, e.g. shared/data/hidden/P1/start_model.json).
    #[arg(long)]
    pub model: PathBuf,
    /// Effects switched on (see [`super::common::effects_help`]).
    #[arg(long, default_value = "all", help = super::common::effects_help())]
    pub effects: String,
    /// Effects switched off (after --effects), e.g. `doppler`.
    #[arg(long, default_value = "")]
    pub without: String,
    /// Microphone distance (m, on axis, half space) of the measurement: wins over the
    /// measurement's setup.mic_distance_m and the model's [radiation] mic_distance_m, and is
    /// written into a fitted model (default: the measurement's, else the model's).
    #[arg(long)]
    pub mic_distance_m: Option<f64>,
}

impl ModelArgs {
    /// Load the preset (with `--mic-distance-m` when given) and the strengths; errors name
    /// the file and field.
    pub fn load(&self) -> Result<(Speaker, Strengths), String> {
        let is_json = self
            .model
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("json"));
        // A model JSON (the independent solver's schema) and a preset with `effects_off` carry
        // their own switches: they are the strengths unless --effects names others.
        let (mut s, json_st) = if is_json {
            let (s, st) = Speaker::from_model_json_file(&self.model).map_err(|e| e.to_string())?;
            (s, Some(st))
        } else {
            let (s, st) =
                Speaker::from_preset_file_with_strengths(&self.model).map_err(|e| e.to_string())?;
            (s, (st != Strengths::all()).then_some(st))
        };
        if let Some(r) = self.mic_distance_m {
            let max = voicecoil::model::MAX_MIC_DISTANCE_M;
            if !(r.is_finite() && r > 0.0 && r <= max) {
                return Err(format!(
                    "--mic-distance-m: `{r}` must be above 0 and at most {max} m"
                ));
            }
            s.mic_distance_m = r;
        }
        let base = match json_st {
            Some(st) if self.effects.trim().eq_ignore_ascii_case("all") => Ok(st),
            _ => Strengths::parse_list(&self.effects),
        };
        let st = base
            .and_then(|st| st.without_list(&self.without))
            .map_err(|m| format!("--effects/--without: {m}"))?;
        Ok((s, st))
    }
}

/// Read a measurement bundle as a recording (errors name manifest, field and file).
pub fn load_recording(path: &Path) -> Result<Recording, String> {
    let b = Bundle::read(path).map_err(|e| e.to_string())?;
    Recording::from_bundle(&b, &path.display().to_string()).map_err(|e| e.to_string())
}

/// Read a measurement for `model`: an explicit `--mic-distance-m` replaces the bundle's
/// `setup.mic_distance_m` (one warning line on stderr when both are given and differ).
pub fn load_recording_for(model: &ModelArgs, path: &Path) -> Result<Recording, String> {
    let mut rec = load_recording(path)?;
    if let Some(r) = model.mic_distance_m {
        if let Some(stated) = rec.override_mic_distance(r) {
            eprintln!(
                "warning: --mic-distance-m {r} m overrides setup.mic_distance_m = {stated} m of {}",
                path.display()
            );
        }
    }
    Ok(rec)
}

/// Write a text file atomically, creating its directory; the error names the file. A failed
/// write leaves an older file intact; a folder as `path` is refused.
pub fn write_file(path: &Path, text: &str) -> Result<(), String> {
    voicecoil::measurement::atomic::write(path, text).map_err(|e| e.to_string())
}

/// Says on stderr which rows of a distortion CSV take no part: empty cells, and levels with no
/// voltage (neither in the file nor in `--level-voltage`); refuses a file in which no level
/// has a voltage (nothing could be compared).
fn report_dropped(
    path: &Path,
    curves: &DistortionCurves,
    volts: &std::collections::BTreeMap<String, f64>,
) -> Result<(), String> {
    if let Some(s) = curves.dropped_summary() {
        eprintln!("warning: {}: {s}", path.display());
    }
    let levels = curves.levels();
    let without: Vec<&String> = levels
        .iter()
        .filter(|l| !volts.contains_key(*l) && !curves.level_voltage_v_rms.contains_key(*l))
        .collect();
    if without.is_empty() {
        return Ok(());
    }
    let rows = curves
        .points
        .iter()
        .filter(|p| without.contains(&&p.level))
        .count();
    let names: Vec<&str> = without.iter().map(|l| l.as_str()).collect();
    let names = names.join(", ");
    let how = "add a voltage column or --level-voltage LEVEL=VOLTS";
    if without.len() == levels.len() {
        return Err(format!(
            "{}: {rows} point(s) of level(s) {names} have no voltage ({how}): nothing to compare",
            path.display()
        ));
    }
    eprintln!(
        "warning: {}: dropped {rows} point(s) of level(s) {names}: they have no voltage ({how})",
        path.display()
    );
    Ok(())
}

/// Arguments of `compare`.
#[derive(Args, Debug)]
pub struct CompareArgs {
    #[command(flatten)]
    pub model: ModelArgs,
    /// Measurement bundle manifest (TOML).
    #[arg(long)]
    pub measurement: Option<PathBuf>,
    /// Measured distortion curves (CSV: frequency, level, component, value in dB or %).
    #[arg(long)]
    pub distortion: Vec<PathBuf>,
    /// Voltage (V rms) of each distortion level, e.g. `88dB=2.8,94dB=5.58`
    /// (default: the voltage column of a long CSV).
    #[arg(long, default_value = "")]
    pub level_voltage: String,
    /// Write an HTML report here.
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// Write the report as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

/// Run `compare`.
pub fn run(a: &CompareArgs) -> Result<(), String> {
    let (spk, st) = a.model.load()?;
    if a.measurement.is_none() && a.distortion.is_empty() {
        return Err("compare: give --measurement and/or --distortion".into());
    }
    let mut json = serde_json::Map::new();
    let mut html = String::new();
    if let Some(m) = &a.measurement {
        let rec = load_recording_for(&a.model, m)?;
        let r = compare_recording(
            &spk,
            st,
            &rec,
            &CompareOptions::default(),
            Oversampling::Auto,
        )
        .map_err(|e| e.to_string())?;
        print!("{}", summary_text(&r));
        json.insert(
            "recording".into(),
            serde_json::to_value(&r).map_err(|e| e.to_string())?,
        );
        html.push_str(&voicecoil::compare::run::html_body(&r));
        if let Some(p) = &a.report {
            if a.distortion.is_empty() {
                write_file(p, &html_report(&r))?;
            }
        }
    }
    if !a.distortion.is_empty() {
        let mut volts = std::collections::BTreeMap::new();
        for item in a.level_voltage.split(',').filter(|s| !s.trim().is_empty()) {
            let (l, v) = item
                .split_once('=')
                .ok_or_else(|| format!("--level-voltage: `{item}` is not LEVEL=VOLTS"))?;
            let v: f64 = v
                .trim()
                .parse()
                .ok()
                .filter(|v: &f64| v.is_finite() && *v > 0.0)
                .ok_or_else(|| format!("--level-voltage: `{v}` is not a positive voltage"))?;
            volts.insert(l.trim().to_string(), v);
        }
        let mut all = Vec::new();
        for f in &a.distortion {
            let curves = DistortionCurves::read(f, None).map_err(|e| e.to_string())?;
            report_dropped(f, &curves, &volts)?;
            let r = voicecoil::compare::distortion::compare_curves_named(
                &spk,
                st,
                &curves,
                &volts,
                48_000.0,
                &f.display().to_string(),
            )
            .map_err(|e| e.to_string())?;
            print!("{}", voicecoil::compare::distortion::summary_text(&r));
            html.push_str(&voicecoil::compare::distortion::html_body(&r));
            all.push(r);
        }
        json.insert(
            "distortion".into(),
            serde_json::to_value(&all).map_err(|e| e.to_string())?,
        );
        if let Some(p) = &a.report {
            write_file(
                p,
                &voicecoil::compare::report::html_page("voicecoil compare", &html),
            )?;
        }
    }
    if let Some(p) = &a.json {
        write_file(
            p,
            &serde_json::to_string_pretty(&json).map_err(|e| e.to_string())?,
        )?;
    }
    Ok(())
}
