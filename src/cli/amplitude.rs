//! `voicecoil amplitude`: a sweep over the input voltage at fixed frequencies (Figs. 14, 31).

use std::path::PathBuf;

use voicecoil::analysis::sweep::{self, Excitation};
use voicecoil::report::figures;

use super::sweep::{
    effect_sets, load_speaker, meta, parse_hz, parse_hz_range, settings, write_outputs, CommonArgs,
};

/// `voicecoil amplitude`.
#[derive(clap::Args, Debug, Clone)]
pub struct AmplitudeArgs {
    #[command(flatten)]
    pub common: CommonArgs,
    /// Two-tone stimulus (--low, --high) instead of a single tone (--tone).
    #[arg(long)]
    pub two_tone: bool,
    /// Single tone frequency.
    #[arg(long, default_value = "70Hz")]
    pub tone: String,
    /// Two-tone low tone frequency.
    #[arg(long, default_value = "30Hz")]
    pub low: String,
    /// Two-tone high tone frequency.
    #[arg(long, default_value = "200Hz")]
    pub high: String,
    /// Voltage range "0.5..10" (peak V of the single tone, or of the low tone).
    #[arg(long, default_value = "0.5..10")]
    pub volts: String,
    /// Number of linearly spaced voltages.
    #[arg(long, default_value_t = 12)]
    pub points: usize,
    /// Two-tone: high-tone voltage as a fraction of the low-tone voltage (paper: 4 V / 8 V).
    #[arg(long, default_value_t = 0.5)]
    pub high_fraction: f64,
    /// Output stem.
    #[arg(long)]
    pub out: PathBuf,
}

/// Runs `voicecoil amplitude`.
pub fn run(args: &AmplitudeArgs) -> Result<(), String> {
    let (spk, strengths) = load_speaker(&args.common)?;
    let s = settings(&args.common)?;
    let sets = effect_sets(&args.common, &spk, strengths, s.steady.thermal);
    let (u0, u1) = parse_hz_range(&args.volts.replace(['V', 'v'], ""))?;
    let n = super::sizes::count("--points", args.points, super::sizes::MAX_SWEEP_POINTS)?;
    let volts: Vec<f64> = (0..n)
        .map(|j| {
            if n == 1 {
                u0
            } else {
                u0 + (u1 - u0) * j as f64 / (n - 1) as f64
            }
        })
        .collect();
    let points: Vec<Excitation> = if args.two_tone {
        let (low_hz, high_hz) = (parse_hz(&args.low)?, parse_hz(&args.high)?);
        volts
            .iter()
            .map(|&u| Excitation::TwoTone {
                low_hz,
                low_volts: u,
                high_hz,
                high_volts: u * args.high_fraction,
            })
            .collect()
    } else {
        let f = parse_hz(&args.tone)?;
        volts
            .iter()
            .map(|&u| Excitation::Single {
                freq_hz: f,
                volts: u,
            })
            .collect()
    };
    let t = sweep::run_sweep(&spk, &points, &sets, &s).map_err(|e| e.to_string())?;
    super::sweep::report_unsettled(&t);
    let m = meta(&spk, &args.common, &s, &t);
    let mut figs = figures::amplitude_figures(&t, args.common.db, &format!("{}: ", spk.name()));
    if args.two_tone {
        for f in &mut figs {
            f.spec.x_label = format!(
                "peak voltage U_high / V (U_low = U_high / {})",
                args.high_fraction
            );
        }
    }
    write_outputs(&t, &m, &args.out, &figs, !args.common.no_plots)?;
    eprintln!(
        "{} voltages × {} effect sets → {}.csv",
        points.len(),
        sets.len(),
        args.out.display()
    );
    Ok(())
}
