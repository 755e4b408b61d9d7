//! `voicecoil fit`: identify the model's parameters from a measurement
//! (linear first, then the nonlinear curves over the covered range), print
//! the parameters with uncertainties and the error before/after, and write
//! the fitted model as a preset.

use super::compare::{load_recording_for, write_file, ModelArgs};
use clap::Args;
use std::path::PathBuf;
use voicecoil::fit::{self, FitOptions, FitPlan};
use voicecoil::measurement::recording::Mask;
use voicecoil::model::{Effect, Strengths};

/// Arguments of `fit`.
#[derive(Args, Debug)]
pub struct FitArgs {
    #[command(flatten)]
    pub model: ModelArgs,
    /// Measurement bundle manifest (TOML); or give `--distortion` curves instead.
    #[arg(long, required_unless_present = "distortion")]
    pub measurement: Option<PathBuf>,
    #[command(flatten)]
    pub curves: super::curves::CurveArgs,
    /// Write the fitted model (preset TOML) here.
    #[arg(long)]
    pub out: PathBuf,
    /// What to fit: `linear`, `all` (every effect the model has) or a list of effects (`bl,kms`).
    #[arg(long, default_value = "all")]
    pub params: String,
    /// Add these effects (absent from the model) and fit them too, e.g. `le`.
    #[arg(long, default_value = "")]
    pub add: String,
    /// Fit these curves (present in the model) in a richer family: more orders, both
    /// parities, e.g. `kms` for an asymmetric suspension.
    #[arg(long, default_value = "")]
    pub richer: String,
    /// Most residual evaluations per stage.
    #[arg(long, default_value_t = 60)]
    pub max_evaluations: usize,
    /// Write the fit report as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

fn effects(list: &str) -> Result<Vec<Effect>, String> {
    list.split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|k| Effect::from_key(k).ok_or_else(|| format!("unknown effect `{k}`")))
        .collect()
}

/// Progress of a long fit on stderr: an indicatif spinner on a terminal;
/// otherwise (a log, a pipe) one plain line per Jacobian, never `\r`.
struct Progress {
    bar: Option<indicatif::ProgressBar>,
    last: std::sync::Mutex<(String, usize)>,
}

impl Progress {
    fn new() -> Progress {
        use std::io::IsTerminal;
        let bar = std::io::stderr().is_terminal().then(|| {
            let pb = indicatif::ProgressBar::new_spinner();
            if let Ok(style) = indicatif::ProgressStyle::with_template("{spinner} {elapsed} {msg}")
            {
                pb.set_style(style);
            }
            pb.enable_steady_tick(std::time::Duration::from_millis(200));
            pb
        });
        Progress {
            bar,
            last: std::sync::Mutex::new((String::new(), usize::MAX)),
        }
    }

    fn update(&self, stage: &str, p: &voicecoil::lm::Progress) {
        let msg = format!(
            "{stage}: {} evaluations, {} Jacobians, cost {:.3e} (best {:.3e})",
            p.evaluations, p.jacobians, p.cost, p.best_cost
        );
        match &self.bar {
            Some(b) => b.set_message(msg),
            None => {
                let Ok(mut last) = self.last.lock() else {
                    return;
                };
                if last.0 != stage || last.1 != p.jacobians {
                    *last = (stage.to_string(), p.jacobians);
                    eprintln!("{msg}");
                }
            }
        }
    }

    fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}

/// Run `fit`.
pub fn run(a: &FitArgs) -> Result<(), String> {
    if !a.curves.distortion.is_empty() {
        if a.measurement.is_some() {
            return Err("give --measurement or --distortion, not both".into());
        }
        return super::curves::run_fit(&a.model, &a.curves, &a.out, a.json.as_deref());
    }
    let measurement = a
        .measurement
        .as_ref()
        .ok_or("give --measurement or --distortion")?;
    let (spk, st) = a.model.load()?;
    let rec = load_recording_for(&a.model, measurement)?;
    println!(
        "{}",
        voicecoil::compare::run::mic_distance_text(&rec.mic_distance_for(&spk))
    );
    let added = effects(&a.add).map_err(|e| format!("--add: {e}"))?;
    let richer = effects(&a.richer).map_err(|e| format!("--richer: {e}"))?;
    let plan = match a.params.as_str() {
        "linear" if added.is_empty() => FitPlan::Linear,
        "linear" => FitPlan::Effects(added.clone()),
        "all" if added.is_empty() && richer.is_empty() => FitPlan::All,
        "all" => FitPlan::Grow {
            add: added.clone(),
            richer,
        },
        list => {
            let mut e = effects(list).map_err(|e| format!("--params: {e}"))?;
            e.extend(added.iter().copied());
            FitPlan::Effects(e)
        }
    };
    let opts = FitOptions {
        max_evaluations: a.max_evaluations,
        ..Default::default()
    };
    let mask = Mask::all(rec.len(), 0);
    let reporter = Progress::new();
    let progress = |stage: &str, p: &voicecoil::lm::Progress| reporter.update(stage, p);
    let out = fit::fit_staged(&spk, st, &rec, &mask, &plan, &opts, &progress)
        .map_err(|e| e.to_string())?;
    reporter.finish();
    for s in &out.stages {
        println!(
            "stage {} ({} evaluations, {:.1} s, {}):",
            s.stage, s.evaluations, s.seconds, s.termination
        );
        for (b, af) in s.before.iter().zip(&s.after) {
            println!(
                "  {:13} error {:7.1} dB → {:7.1} dB",
                b.channel.key(),
                b.error_db,
                af.error_db
            );
        }
        for p in &s.params {
            println!(
                "  {:14} {:+.5} → {:+.5} ± {:.1e}",
                p.name, p.start, p.value, p.std_error
            );
        }
    }
    for e in &out.physics_only {
        println!(
            "physics alone (no nuisance delay or gain) {:13} error {:7.1} dB",
            e.channel.key(),
            e.error_db
        );
    }
    for (c, d, g) in &out.nuisance {
        println!(
            "nuisance {:13} delay {:+.1} µs  gain {:.4}",
            c.key(),
            d * 1e6,
            g
        );
    }
    let f = &out.speaker;
    println!(
        "fitted: Re {:.4} Ω  Bl {:.4} N/A  Kms {:.1} N/m  Mms {:.3} g  Rms {:.4} kg/s  Le {:.4} mH",
        f.re_ohm,
        f.bl.rest(),
        f.kms.rest(),
        f.mms_kg * 1e3,
        f.rms_kg_per_s,
        f.le.rest() * 1e3
    );
    let enabled: Vec<&str> = out.strengths.enabled().map(|e| e.key()).collect();
    let note = format!(
        "fitted by voicecoil fit to {} ({}); effects on: {}",
        measurement.display(),
        a.params,
        if out.strengths == Strengths::all() {
            "all".to_string()
        } else {
            enabled.join(",")
        }
    );
    let text = voicecoil::fit::preset_out::preset_toml(f, &out.strengths, &note)
        .map_err(|e| format!("{}: {e}", a.out.display()))?;
    write_file(&a.out, &text)?;
    println!("wrote {}", a.out.display());
    if let Some(j) = &a.json {
        let v = serde_json::json!({ "stages": out.stages, "nuisance": out.nuisance });
        write_file(
            j,
            &serde_json::to_string_pretty(&v).map_err(|e| e.to_string())?,
        )?;
    }
    Ok(())
}
