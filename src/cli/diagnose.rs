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
    /// The whole loop: fit, diagnose, add the winner, refit, diagnose again, until the model
    /// is already right or the residual is outside the catalogue.
    #[arg(long)]
    pub iterate: bool,
    /// Most diagnoses of `--iterate`.
    #[arg(long, default_value_t = 4, requires = "iterate")]
    pub max_rounds: usize,
    /// With `--iterate`: write the final model (preset TOML) here.
    #[arg(long, requires = "iterate")]
    pub out: Option<PathBuf>,
    /// Screen every candidate jointly with all of the base's parameters (about 3× slower);
    /// by default the screening fits the candidate's own and the linear parameters, and
    /// only the finalists refit everything jointly.
    #[arg(long)]
    pub joint_screening: bool,
}

impl DiagnoseArgs {
    /// The diagnosis options these arguments ask for.
    fn options(&self) -> DiagnoseOptions {
        DiagnoseOptions {
            screen_jointly: self.joint_screening,
            ..DiagnoseOptions::default()
        }
    }
}

/// The candidate table as text.
pub fn table_text(d: &Diagnosis) -> String {
    let mut s = format!(
        "base (every parameter refitted): held-out {:.1} dB; noise floor {:.1} dB\n{:30} {:>9} {:>10} {:>7} {:>10} {:>7}\n",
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
    for (label, why) in &d.failed {
        s.push_str(&format!("{label:30} failed fit, not ranked: {why}\n"));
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
        "<p>Base model (every parameter it has refitted): held-out error {:.1} dB; noise floor {:.1} dB.</p>",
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
    if a.iterate {
        return run_iterate(a, &spk, st, &rec);
    }
    let d = diagnose::diagnose(&spk, st, &rec, &a.options(), &|l| eprintln!("{l}"))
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

/// `diagnose --iterate`.
fn run_iterate(
    a: &DiagnoseArgs,
    spk: &voicecoil::model::Speaker,
    st: voicecoil::model::Strengths,
    rec: &voicecoil::measurement::recording::Recording,
) -> Result<(), String> {
    let it = diagnose::iterate::iterate(spk, st, rec, &a.options(), a.max_rounds, &|l| {
        eprintln!("{l}")
    })
    .map_err(|e| e.to_string())?;
    for (k, d) in it.diagnoses.iter().enumerate() {
        println!("diagnosis {}:", k + 1);
        print!("{}", table_text(d));
        println!("{}", d.verdict.text);
    }
    println!(
        "\nthe error on all data, step by step:\n{}",
        it.story.table()
    );
    println!("{:.0} s", it.seconds);
    if let Some(p) = &a.out {
        let note = format!(
            "voicecoil diagnose --iterate: {}",
            if it.added.is_empty() {
                "nothing added".to_string()
            } else {
                format!("added {}", it.added.join(", "))
            }
        );
        let text = voicecoil::fit::preset_out::preset_toml(&it.speaker, &it.strengths, &note)
            .map_err(|e| format!("{}: {e}", p.display()))?;
        write_file(p, &text)?;
        println!("wrote {}", p.display());
    }
    if let Some(p) = &a.report {
        let mut body = String::new();
        for d in &it.diagnoses {
            body.push_str(&html_body(d));
        }
        body.push_str(&format!(
            "<pre>{}</pre>",
            it.story.table().replace('<', "&lt;")
        ));
        write_file(p, &html_page("voicecoil diagnose --iterate", &body))?;
    }
    if let Some(p) = &a.json {
        let v =
            serde_json::json!({ "story": it.story, "diagnoses": it.diagnoses, "added": it.added });
        write_file(
            p,
            &serde_json::to_string_pretty(&v).map_err(|e| e.to_string())?,
        )?;
    }
    Ok(())
}
