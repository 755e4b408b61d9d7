//! `voicecoil demo`: the whole story on synthetic data made with the engine,
//! in well under a minute: a measurement of a driver whose Le(x) the model
//! does not know, compare, fit, diagnose, add the named effect, fit, and
//! watch the error fall. Optional HTML report with the plot.

use super::compare::write_file;
use clap::Args;
use std::path::PathBuf;
use voicecoil::compare::report::html_page;
use voicecoil::diagnose::story::Story;
use voicecoil::diagnose::{self, DiagnoseOptions};
use voicecoil::engine::Output;
use voicecoil::fit::objective::Objective;
use voicecoil::fit::params::ParamMap;
use voicecoil::fit::{self, FitOptions, FitPlan};
use voicecoil::measurement::recording::{Mask, Recording};
use voicecoil::model::{Effect, Speaker, Strengths};
use voicecoil::synthetic::{self, Imperfections};

/// Arguments of `demo`.
#[derive(Args, Debug)]
pub struct DemoArgs {
    /// Write an HTML report (the story, the table, the plot) here.
    #[arg(long)]
    pub report: Option<PathBuf>,
}

fn errors(spk: &Speaker, st: Strengths, rec: &Recording) -> Result<Vec<(Output, f64)>, String> {
    let map = ParamMap::new(spk.clone(), st, (-0.01, 0.01), 1.0);
    let mask = Mask::all(rec.len(), 0);
    let mut obj = Objective::new(
        &map,
        rec,
        &mask,
        voicecoil::engine::ProcessorConfig::for_measurement(
            rec.sample_rate_hz,
            voicecoil::engine::Oversampling::Auto,
        ),
        &FitOptions::default(),
    );
    obj.estimate_delays(&[]).map_err(|e| e.to_string())?;
    obj.channel_errors_db(&[], &mask).map_err(|e| e.to_string())
}

/// Run `demo`.
pub fn run(a: &DemoArgs) -> Result<(), String> {
    let t0 = std::time::Instant::now();
    let truth_base = synthetic::test_driver();
    let mut truth = truth_base.clone();
    truth.le = synthetic::hidden_le_curve();
    println!("1. A lab measures a 5-inch woofer: pink noise at 1 V and 4 V rms, a 50 Hz + 1.5 kHz two-tone,");
    println!("   current and laser displacement, −70 dB sensor noise, a 5 kHz laser low-pass, a +0.5 % shunt error.");
    println!("   (Synthetic: the engine renders a driver whose inductance depends on x: Le(x) falls 20 % at +5 mm.)");
    let rec = synthetic::standard_recording(
        &truth,
        Strengths::all(),
        0.3,
        1,
        &Imperfections::default(),
        7,
    )
    .map_err(|e| e.to_string())?;
    let mut start = synthetic::perturbed(&truth_base);
    start.name = "datasheet model (Le constant, parameters a few % off)".into();
    let st = Strengths::all();
    let mut story = Story {
        noise_floor: diagnose::noise_floors(&rec),
        ..Default::default()
    };
    println!("2. compare the datasheet model with the measurement");
    story.push("start model", errors(&start, st, &rec)?);
    println!("3. fit its parameters (linear, then its Bl(x), Kms(x) curves)");
    let mask = Mask::all(rec.len(), 0);
    let opts = FitOptions {
        max_evaluations: 30,
        ..Default::default()
    };
    let fitted = fit::fit_staged(&start, st, &rec, &mask, &FitPlan::Linear, &opts, &|_, _| {})
        .map_err(|e| e.to_string())?;
    story.push("fitted (linear)", errors(&fitted.speaker, st, &rec)?);
    println!("4. diagnose: which effect is missing?");
    let dopts = DiagnoseOptions {
        fit: FitOptions {
            max_evaluations: 24,
            ..Default::default()
        },
        ..Default::default()
    };
    let d = diagnose::diagnose(&fitted.speaker, st, &rec, &dopts, &|l| println!("   {l}"))
        .map_err(|e| e.to_string())?;
    println!("   verdict: {}", d.verdict.text);
    let mut after = fitted.speaker.clone();
    if let Some(key) = d.verdict.effect_key.as_deref() {
        let e = Effect::from_key(key).ok_or("unknown effect key")?;
        println!("5. add {} and fit it with the linear parameters", e.label());
        let f2 = fit::fit_staged(
            &fitted.speaker,
            st,
            &rec,
            &mask,
            &FitPlan::Grow {
                add: vec![e],
                richer: vec![e],
            },
            &opts,
            &|_, _| {},
        )
        .map_err(|e| e.to_string())?;
        after = f2.speaker;
        story.push(format!("+ {}", e.label()), errors(&after, st, &rec)?);
    }
    println!("\nwatch the error fall:\n{}", story.table());
    println!(
        "Le(x)/Le(0) at +5 mm: truth {:.3}, fitted {:.3}",
        truth.le.value(5e-3) / truth.le.rest(),
        after.le.value(5e-3) / after.le.rest()
    );
    println!("(demo took {:.1} s)", t0.elapsed().as_secs_f64());
    if let Some(p) = &a.report {
        let body = format!(
            "<p class=\"verdict\">{}</p>{}<pre>{}</pre>{}",
            d.verdict.text,
            super::diagnose::html_body(&d),
            story.table(),
            story.svg()
        );
        write_file(p, &html_page("voicecoil demo: watch the error fall", &body))?;
        println!("wrote {}", p.display());
    }
    Ok(())
}
