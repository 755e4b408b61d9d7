//! `voicecoil report`: limits, curves, harmonic and intermodulation sweeps (with separated
//! nonlinearities) and a dominant-source table, as one self-contained HTML page.

use std::path::PathBuf;

use voicecoil::analysis::limits;
use voicecoil::analysis::sweep;
use voicecoil::report::{figures, html};

use super::sweep::{
    effect_sets, load_speaker, meta, settings, sweep_points, write_outputs, CommonArgs, SweepArgs,
};

/// `voicecoil report`.
#[derive(clap::Args, Debug, Clone)]
pub struct ReportArgs {
    #[command(flatten)]
    pub common: CommonArgs,
    /// Single-tone levels (peak): the highest is used for the separated runs.
    #[arg(long, default_value = "2V,4V,8V")]
    pub tone: String,
    /// Single-tone frequency range, Hz.
    #[arg(long, default_value = "10..500")]
    pub freq: String,
    /// Frequencies per sweep.
    #[arg(long, default_value_t = 12)]
    pub points: usize,
    /// Two-tone low tone "FREQ@LEVEL".
    #[arg(long, default_value = "20Hz@8V")]
    pub low: String,
    /// Two-tone high tone sweep "LO..HI@LEVEL".
    #[arg(long, default_value = "200..2000@4V")]
    pub high: String,
    /// High-tone frequency of the Doppler limit X_d, Hz.
    #[arg(long, default_value_t = limits::DOPPLER_HIGH_HZ)]
    pub doppler_high_hz: f64,
    /// Amplitude sweep (Fig. 31): low and high tone "30Hz,200Hz"; the low tone runs from
    /// 0.5 V to the highest --tone level, the high tone at half of it.
    #[arg(long, default_value = "30Hz,200Hz")]
    pub amplitude_tones: String,
    /// Output folder: report.html plus every table and plot.
    #[arg(long)]
    pub out: PathBuf,
}

/// Runs `voicecoil report`.
pub fn run(args: &ReportArgs) -> Result<(), String> {
    let (spk, strengths) = load_speaker(&args.common)?;
    let s = settings(&args.common)?;
    std::fs::create_dir_all(&args.out).map_err(|e| format!("{}: {e}", args.out.display()))?;
    let prefix = format!("{}: ", spk.name());
    let mut page = html::Page::new(&format!("voicecoil report: {}", spk.name()));
    page.paragraph(&format!(
        "Preset {}; host rate {} Hz; analysis blocks ≥ {} ms on FFT bins, rectangular window; \
         steady state detected to a relative tolerance of {:e} (cap {} blocks); thermal state {}; coil shift {} mm.",
        args.common.speaker.preset.display(),
        s.steady.processor.sample_rate_hz,
        s.min_block_s * 1e3,
        s.steady.tolerance,
        s.steady.max_blocks,
        match s.steady.thermal {
            voicecoil::analysis::steady::ThermalMode::Held => "held (heating off, Re at ambient)",
            voicecoil::analysis::steady::ThermalMode::Simulated => "simulated",
        },
        spk.coil_shift_m * 1e3
    ));

    // Limits and curves.
    let lim = limits::speaker_limits(&spk, args.doppler_high_hz);
    page.heading("Displacement limits");
    page.limits_table(&lim);
    for fig in html::curve_figures(&spk, &lim) {
        match voicecoil::report::plot::write_plot(&args.out.join(&fig.name), &fig.spec, &fig.series)
        {
            Ok(svg) => page.figure(&svg),
            Err(e) => eprintln!("warning: {e}"),
        }
    }

    let sweep_args = |two_tone: bool| SweepArgs {
        common: args.common.clone(),
        tone: Some(args.tone.clone()),
        freq: args.freq.clone(),
        points: args.points,
        two_tone: two_tone.then(|| vec!["fixed-low".to_string()]),
        low: args.low.clone(),
        high: args.high.clone(),
        out: PathBuf::new(),
    };
    let mut separated_common = args.common.clone();
    separated_common.separate = true;
    let mut single_common = args.common.clone();
    single_common.separate = false;
    let all_only = effect_sets(&single_common, &spk, strengths, s.steady.thermal);
    let separated = effect_sets(&separated_common, &spk, strengths, s.steady.thermal);
    let levels = super::sweep::parse_volt_list(&args.tone)?;
    let top = levels.iter().copied().fold(f64::NAN, f64::max);

    // 1. Single tone over levels, all effects.
    page.heading("Single tone: fundamental, DC, harmonic distortion over frequency and level");
    let pts = sweep_points(&sweep_args(false))?;
    let t = sweep::run_sweep(&spk, &pts, &all_only, &s).map_err(|e| e.to_string())?;
    let figs = figures::sweep_figures(&t, args.common.db, &prefix);
    for (_, svg) in write_outputs(
        &t,
        &meta(&spk, &args.common, &s, &t),
        &args.out.join("harmonics"),
        &figs,
        true,
    )? {
        page.figure(&svg);
    }
    page.run_note(&t);

    // 2. Single tone at the top level, separated nonlinearities.
    page.heading(&format!("Single tone at {top} V: separated nonlinearities"));
    let mut a = sweep_args(false);
    a.tone = Some(format!("{top}V"));
    let pts = sweep_points(&a)?;
    let t_sep = sweep::run_sweep(&spk, &pts, &separated, &s).map_err(|e| e.to_string())?;
    let figs: Vec<_> = figures::sweep_figures(&t_sep, args.common.db, &prefix)
        .into_iter()
        .filter(|f| f.name.starts_with('h') || f.name.starts_with("thd"))
        .collect();
    for (_, svg) in write_outputs(
        &t_sep,
        &meta(&spk, &args.common, &s, &t_sep),
        &args.out.join("harmonics-separated"),
        &figs,
        true,
    )? {
        page.figure(&svg);
    }
    page.run_note(&t_sep);

    // 3. Two-tone, fixed low tone, separated nonlinearities.
    page.heading(&format!(
        "Two-tone (low tone {}, high tone {}): separated nonlinearities",
        args.low, args.high
    ));
    let pts = sweep_points(&sweep_args(true))?;
    let t_imd = sweep::run_sweep(&spk, &pts, &separated, &s).map_err(|e| e.to_string())?;
    let figs = figures::sweep_figures(&t_imd, args.common.db, &prefix);
    for (_, svg) in write_outputs(
        &t_imd,
        &meta(&spk, &args.common, &s, &t_imd),
        &args.out.join("intermodulation-separated"),
        &figs,
        true,
    )? {
        page.figure(&svg);
    }
    page.run_note(&t_imd);

    // 4. Amplitude sweep of a two-tone signal (Fig. 31).
    let (fa, fb) = args.amplitude_tones.split_once(',').ok_or_else(|| {
        format!(
            "--amplitude-tones: `{}` (use LOW,HIGH)",
            args.amplitude_tones
        )
    })?;
    let (low_hz, high_hz) = (super::sweep::parse_hz(fa)?, super::sweep::parse_hz(fb)?);
    page.heading(&format!(
        "Two-tone amplitude sweep ({low_hz} Hz + {high_hz} Hz, U_high = U_low/2)"
    ));
    let pts: Vec<sweep::Excitation> = (0..8)
        .map(|j| {
            let u = 0.5 + (top - 0.5) * j as f64 / 7.0;
            sweep::Excitation::TwoTone {
                low_hz,
                low_volts: u,
                high_hz,
                high_volts: 0.5 * u,
            }
        })
        .collect();
    let t_amp = sweep::run_sweep(&spk, &pts, &all_only, &s).map_err(|e| e.to_string())?;
    let mut figs = figures::amplitude_figures(&t_amp, args.common.db, &prefix);
    for f in &mut figs {
        f.spec.x_label = "peak voltage U_high / V (U_low = 2·U_high)".into();
    }
    for (_, svg) in write_outputs(
        &t_amp,
        &meta(&spk, &args.common, &s, &t_amp),
        &args.out.join("amplitude"),
        &figs,
        true,
    )? {
        page.figure(&svg);
    }
    page.run_note(&t_amp);

    // 5. Dominant sources per band.
    page.heading("Dominant source per frequency band (sound pressure)");
    let mut rows = html::dominant_sources(&t_sep, &["h2", "h3", "thd"]);
    rows.extend(html::dominant_sources(&t_imd, &["d2", "d3"]));
    page.dominant_table(&rows);

    let path = args.out.join("report.html");
    super::compare::write_file(&path, &page.finish())?;
    eprintln!("report → {}", path.display());
    Ok(())
}
