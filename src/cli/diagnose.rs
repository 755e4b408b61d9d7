//! `voicecoil diagnose`: which catalogue effect is the model missing?
//! Prints the ranked candidates and a plain verdict; JSON and HTML reports.

use super::compare::{load_recording_for, write_file, ModelArgs};
use clap::Args;
use std::path::PathBuf;
use voicecoil::compare::report::{db, html_page, html_table};
use voicecoil::diagnose::{self, DiagnoseOptions, Diagnosis};

/// Arguments of `diagnose`.
#[derive(Args, Debug)]
pub struct DiagnoseArgs {
    #[command(flatten)]
    pub model: ModelArgs,
    /// Measurement bundle manifest (TOML); or give `--distortion` curves instead.
    #[arg(long, required_unless_present = "distortion")]
    pub measurement: Option<PathBuf>,
    #[command(flatten)]
    pub curves: super::curves::CurveArgs,
    /// Write an HTML report here.
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// Write the diagnosis as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

/// The candidate table as text.
pub fn table_text(d: &Diagnosis) -> String {
    let mut s = format!(
        "base (linear refitted): held-out {:.1} dB; noise floor {:.1} dB\n{:30} {:>9} {:>10} {:>7} {:>10} {:>7}\n",
        d.base_combined_db, d.noise_combined_db, "candidate", "held-out", "reduction", "params", "explained", "signif."
    );
    for c in &d.candidates {
        s.push_str(&format!(
            "{:30} {:>6.1} dB {:>7.1} dB {:>7} {:>9.0} % {:>7}\n",
            c.label,
            c.combined_db,
            c.reduction_db,
            c.added_params,
            100.0 * c.explained,
            if c.significant { "yes" } else { "no" }
        ));
    }
    s
}

/// The diagnosis as an HTML body.
pub fn html_body(d: &Diagnosis) -> String {
    let mut b = format!(
        "<p class=\"verdict\">{}</p>",
        d.verdict.text.replace('<', "&lt;")
    );
    let rows: Vec<Vec<String>> = d
        .candidates
        .iter()
        .map(|c| {
            vec![
                c.label.clone(),
                db(c.combined_db),
                format!("{:+.1}", c.reduction_db),
                c.added_params.to_string(),
                format!("{:.0} %", 100.0 * c.explained),
                if c.significant {
                    "yes".into()
                } else {
                    "no".into()
                },
            ]
        })
        .collect();
    b.push_str(&format!(
        "<p>Base model (linear parameters refitted): held-out error {:.1} dB; noise floor {:.1} dB.</p>",
        d.base_combined_db, d.noise_combined_db
    ));
    b.push_str(&html_table(
        &[
            "candidate",
            "held-out dB",
            "reduction dB",
            "added params",
            "explained",
            "significant",
        ],
        &rows,
    ));
    b
}

/// Run `diagnose`.
pub fn run(a: &DiagnoseArgs) -> Result<(), String> {
    if !a.curves.distortion.is_empty() {
        if a.measurement.is_some() {
            return Err("give --measurement or --distortion, not both".into());
        }
        return super::curves::run_diagnose(
            &a.model,
            &a.curves,
            a.report.as_deref(),
            a.json.as_deref(),
        );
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
    let d = diagnose::diagnose(&spk, st, &rec, &DiagnoseOptions::default(), &|l| {
        eprintln!("{l}")
    })
    .map_err(|e| e.to_string())?;
    print!("{}", table_text(&d));
    println!("{}", d.verdict.text);
    if let Some(p) = &a.report {
        write_file(p, &html_page("voicecoil diagnose", &html_body(&d)))?;
    }
    if let Some(p) = &a.json {
        write_file(
            p,
            &serde_json::to_string_pretty(&d).map_err(|e| e.to_string())?,
        )?;
    }
    Ok(())
}
