//! `voicecoil limits`: X_Bl, X_C, X_L, X_d and Xmax of a preset (definitions in
//! `voicecoil::analysis::limits`).

use std::path::PathBuf;

use voicecoil::analysis::limits::{self, Limit};

/// `voicecoil limits`.
#[derive(clap::Args, Debug, Clone)]
pub struct LimitsArgs {
    /// The speaker and design changes (shared with `render`; --effects is ignored here).
    #[command(flatten)]
    pub speaker: super::common::SpeakerArgs,
    /// High-tone frequency of the Doppler limit X_d, Hz.
    #[arg(long, default_value_t = limits::DOPPLER_HIGH_HZ)]
    pub doppler_high_hz: f64,
    /// Also write the limits as JSON here.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// The limits as text lines.
pub fn format_limits(list: &[Limit]) -> Vec<String> {
    let mut lines = Vec::new();
    for l in list {
        let value = match l.excursion_m {
            Some(x) => format!("{:7.2} mm  side {:?}", x * 1e3, l.side).to_lowercase(),
            None => format!(
                "  > {:.1} mm (not reached in the curve's range)",
                l.searched_m * 1e3
            ),
        };
        lines.push(format!("{:5} {}   [{}]", l.name, value, l.criterion));
    }
    match limits::xmax(list) {
        Some(l) => lines.push(format!(
            "Xmax  {:7.2} mm  limited by {} ({:?} side)",
            l.excursion_m.unwrap_or(f64::NAN) * 1e3,
            l.name,
            l.side
        )),
        None => lines.push("Xmax  not reached by any criterion".into()),
    }
    lines
}

/// Runs `voicecoil limits`.
pub fn run(args: &LimitsArgs) -> Result<(), String> {
    let (spk, _) = args.speaker.load()?;
    let list = limits::speaker_limits(&spk, args.doppler_high_hz);
    println!("{}", spk.name());
    for line in format_limits(&list) {
        println!("{line}");
    }
    if let Some(path) = &args.out {
        voicecoil::report::table::ensure_parent(path).map_err(|e| e.to_string())?;
        let doc = serde_json::json!({ "speaker": spk.name(), "limits": list, "xmax": limits::xmax(&list) });
        let text = serde_json::to_string_pretty(&doc).map_err(|e| e.to_string())?;
        super::compare::write_file(path, &text)?;
    }
    Ok(())
}
