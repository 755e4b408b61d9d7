//! `voicecoil sweep`: frequency sweeps, single tone or two-tone, per level or per separated
//! nonlinearity; tidy CSV + JSON + PNG/SVG plots. Also the parsing helpers the other analysis
//! subcommands share.

use std::path::{Path, PathBuf};

use voicecoil::analysis::steady::ThermalMode;
use voicecoil::analysis::sweep::{self, EffectSet, Excitation, SweepSettings, SweepTable};
use voicecoil::model::{Speaker, Strengths};
use voicecoil::report::{figures, plot, table};

/// Options common to every analysis run.
#[derive(clap::Args, Debug, Clone)]
pub struct CommonArgs {
    /// The speaker, effects and design changes (shared with `render`).
    #[command(flatten)]
    pub speaker: super::common::SpeakerArgs,
    /// Host sample rate of the engine, Hz.
    #[arg(long, default_value_t = 48_000.0)]
    pub rate: f64,
    /// Internal rate: `auto` or an oversampling factor.
    #[arg(long, default_value = "auto")]
    pub oversampling: String,
    /// Minimum analysis block, ms (integer periods are fitted; longer = finer bins).
    #[arg(long, default_value_t = 100.0)]
    pub block_ms: f64,
    /// Highest harmonic order analysed.
    #[arg(long, default_value_t = 5)]
    pub harmonics: usize,
    /// Voice-coil temperature: `held` (Heating off, Re at ambient) or `simulated`.
    #[arg(long, default_value = "held")]
    pub thermal: String,
    /// One run per active effect alone, plus all and none (the paper's dashed lines).
    #[arg(long)]
    pub separate: bool,
    /// Relative tolerance of the steady-state (periodicity) test.
    #[arg(long, default_value_t = 1e-5)]
    pub tolerance: f64,
    /// Cap on blocks per run.
    #[arg(long, default_value_t = 200)]
    pub max_blocks: usize,
    /// Distortion in dB instead of % in the plots.
    #[arg(long)]
    pub db: bool,
    /// Start every point from rest (default: continue from the previous point's state).
    #[arg(long)]
    pub cold: bool,
    /// Skip plots (tables only).
    #[arg(long)]
    pub no_plots: bool,
}

/// `voicecoil sweep`.
#[derive(clap::Args, Debug, Clone)]
pub struct SweepArgs {
    #[command(flatten)]
    pub common: CommonArgs,
    /// Single tone level(s), peak: "15V" or "1V,8V,15V".
    #[arg(long)]
    pub tone: Option<String>,
    /// Single-tone frequency range, Hz: "10..500".
    #[arg(long, default_value = "10..500")]
    pub freq: String,
    /// Number of log-spaced frequencies.
    #[arg(long, default_value_t = 20)]
    pub points: usize,
    /// Two-tone mode: `fixed-low`, `ratio R` (f_high = R·f_low) or `difference D`
    /// (f_low = f_high − D, D in Hz).
    #[arg(long, num_args = 1..=2, value_names = ["MODE", "VALUE"])]
    pub two_tone: Option<Vec<String>>,
    /// Low tone "20Hz@8V" (fixed-low), or "@8V" (level only, other modes).
    #[arg(long, default_value = "20Hz@8V")]
    pub low: String,
    /// High tone sweep "200..2000@4V" (levels may be a list: "@2V,4V").
    #[arg(long, default_value = "200..2000@4V")]
    pub high: String,
    /// Output stem: writes STEM.csv, STEM.json, STEM-<figure>.png/.svg.
    #[arg(long)]
    pub out: PathBuf,
}

/// Parses "200", "200Hz", "2kHz", "1.5k" into Hz.
pub fn parse_hz(s: &str) -> Result<f64, String> {
    let t = s.trim().trim_end_matches("Hz").trim_end_matches("hz");
    let (num, mul) = match t.strip_suffix(['k', 'K']) {
        Some(n) => (n, 1e3),
        None => (t, 1.0),
    };
    num.trim()
        .parse::<f64>()
        .map(|v| v * mul)
        .map_err(|_| format!("`{s}` is not a frequency (e.g. 70Hz, 2kHz)"))
}

/// Parses "15V", "0.5", "4 V" into volts.
pub fn parse_volts(s: &str) -> Result<f64, String> {
    let t = s.trim().trim_end_matches(['V', 'v']).trim();
    t.parse::<f64>()
        .map_err(|_| format!("`{s}` is not a voltage (e.g. 8V)"))
}

/// Parses a list of voltages "1V,8V,15V".
pub fn parse_volt_list(s: &str) -> Result<Vec<f64>, String> {
    s.split(',')
        .filter(|p| !p.trim().is_empty())
        .map(parse_volts)
        .collect()
}

/// Parses "lo..hi" (frequencies) into (lo, hi) Hz.
pub fn parse_hz_range(s: &str) -> Result<(f64, f64), String> {
    match s.split_once("..") {
        Some((a, b)) => Ok((parse_hz(a)?, parse_hz(b)?)),
        None => {
            let f = parse_hz(s)?;
            Ok((f, f))
        }
    }
}

/// Splits "FREQ@LEVELS" into its parts (either may be empty).
pub fn split_at_level(s: &str) -> (&str, &str) {
    s.split_once('@').unwrap_or((s, ""))
}

/// Loads the preset with the command-line changes; returns it and the --effects strengths.
pub fn load_speaker(common: &CommonArgs) -> Result<(Speaker, Strengths), String> {
    common.speaker.load()
}

/// The thermal mode named on the command line.
pub fn thermal_mode(s: &str) -> Result<ThermalMode, String> {
    match s {
        "held" => Ok(ThermalMode::Held),
        "simulated" => Ok(ThermalMode::Simulated),
        other => Err(format!("--thermal: `{other}` (use held or simulated)")),
    }
}

/// Sweep settings from the common options.
pub fn settings(common: &CommonArgs) -> Result<SweepSettings, String> {
    super::sizes::check_analysis(common)?;
    let mut s = SweepSettings::new(common.rate);
    s.min_block_s = common.block_ms * 1e-3;
    s.max_harmonic = common.harmonics.max(2);
    s.steady.tolerance = common.tolerance;
    s.steady.max_blocks = common.max_blocks.max(3);
    s.steady.thermal = thermal_mode(&common.thermal)?;
    s.continuation = !common.cold;
    s.steady.processor.oversampling = super::common::parse_oversampling(&common.oversampling)?;
    Ok(s)
}

/// The effect sets: separated (all, none, each active effect) or the one given by
/// --effects/--without.
pub fn effect_sets(
    common: &CommonArgs,
    spk: &Speaker,
    strengths: Strengths,
    thermal: ThermalMode,
) -> Vec<EffectSet> {
    if common.separate {
        return sweep::separated_sets(spk, thermal);
    }
    // Keys go into CSV cells: lists are joined with '+', not ','.
    let key = if common.speaker.without.trim().is_empty() {
        common.speaker.effects.replace(',', "+")
    } else {
        format!(
            "{}-without-{}",
            common.speaker.effects, common.speaker.without
        )
        .replace(',', "+")
    };
    vec![EffectSet {
        key: key.clone(),
        label: key,
        strengths,
    }]
}

/// The excitation points of `voicecoil sweep`.
pub fn sweep_points(args: &SweepArgs) -> Result<Vec<Excitation>, String> {
    let mut points = Vec::new();
    match &args.two_tone {
        None => {
            let levels = parse_volt_list(args.tone.as_deref().unwrap_or("1V"))?;
            super::sizes::sweep_points(args.points, levels.len())?;
            let (lo, hi) = parse_hz_range(&args.freq)?;
            for &volts in &levels {
                for f in sweep::log_space(lo, hi, args.points) {
                    points.push(Excitation::Single { freq_hz: f, volts });
                }
            }
        }
        Some(mode) => {
            let (low_f, low_level) = split_at_level(&args.low);
            let low_volts = parse_volts(if low_level.is_empty() {
                "8V"
            } else {
                low_level
            })?;
            let (high_range, high_levels) = split_at_level(&args.high);
            let (lo, hi) = parse_hz_range(high_range)?;
            let levels = parse_volt_list(if high_levels.is_empty() {
                "4V"
            } else {
                high_levels
            })?;
            super::sizes::sweep_points(args.points, levels.len())?;
            let value = || -> Result<f64, String> {
                mode.get(1)
                    .ok_or_else(|| format!("--two-tone {} needs a value", mode[0]))
                    .and_then(|v| parse_hz(v))
            };
            for &high_volts in &levels {
                for f in sweep::log_space(lo, hi, args.points) {
                    let low_hz = match mode[0].as_str() {
                        "fixed-low" => parse_hz(low_f)?,
                        "ratio" => f / value()?,
                        "difference" => f - value()?,
                        other => {
                            return Err(format!(
                                "--two-tone: `{other}` (use fixed-low, ratio R, difference D)"
                            ))
                        }
                    };
                    points.push(Excitation::TwoTone {
                        low_hz,
                        low_volts,
                        high_hz: f,
                        high_volts,
                    });
                }
            }
        }
    }
    Ok(points)
}

/// Writes STEM.csv, STEM.json and the figures; returns the figures' SVG text by name.
pub fn write_outputs(
    table_data: &SweepTable,
    meta: &serde_json::Value,
    stem: &Path,
    figures: &[figures::Figure],
    plots: bool,
) -> Result<Vec<(String, String)>, String> {
    table::ensure_parent(stem).map_err(|e| e.to_string())?;
    let with_ext = |ext: &str| PathBuf::from(format!("{}.{ext}", stem.display()));
    table::write_csv(table_data, &with_ext("csv")).map_err(|e| e.to_string())?;
    table::write_json(table_data, meta, &with_ext("json")).map_err(|e| e.to_string())?;
    let mut svgs = Vec::new();
    if plots {
        for fig in figures {
            let fig_stem = PathBuf::from(format!("{}-{}", stem.display(), fig.name));
            match plot::write_plot(&fig_stem, &fig.spec, &fig.series) {
                Ok(svg) => svgs.push((fig.name.clone(), svg)),
                Err(e) => eprintln!("warning: {e}"),
            }
        }
    }
    Ok(svgs)
}

/// Meta data written beside every table.
pub fn meta(
    spk: &Speaker,
    common: &CommonArgs,
    s: &SweepSettings,
    table_data: &SweepTable,
) -> serde_json::Value {
    serde_json::json!({
        "preset": common.speaker.preset.display().to_string(),
        "speaker": spk.name(),
        "sample_rate_hz": s.steady.processor.sample_rate_hz,
        "min_block_s": s.min_block_s,
        "thermal": s.steady.thermal,
        "coil_shift_m": spk.coil_shift_m,
        "tolerance": s.steady.tolerance,
        "continuation": s.continuation,
        "max_blocks": s.steady.max_blocks,
        "unsettled_runs": table_data.unsettled(),
        "conventions": "fundamental/low/high/diff/sum/dc: peak amplitude (dc: signed mean) in SI units; h_n, thd, d2, d3: IEC 60268-5 ratios (h_n, thd: RMS of component over RMS of the whole signal; d2, d3: sidebands over the high tone); compression_db: fundamental re the linear model",
    })
}

pub fn report_unsettled(t: &SweepTable) {
    let n = t.unsettled();
    if n > 0 {
        eprintln!(
            "warning: {n} of {} runs did not reach steady state within the block cap",
            t.outcomes.len()
        );
    }
    let oor = t.outcomes.iter().filter(|o| o.out_of_range).count();
    if oor > 0 {
        eprintln!("warning: in {oor} runs the coil left the curves' data range");
    }
}

/// Runs `voicecoil sweep`.
pub fn run(args: &SweepArgs) -> Result<(), String> {
    let (spk, strengths) = load_speaker(&args.common)?;
    let s = settings(&args.common)?;
    let sets = effect_sets(&args.common, &spk, strengths, s.steady.thermal);
    let points = sweep_points(args)?;
    let t0 = std::time::Instant::now();
    let t = sweep::run_sweep(&spk, &points, &sets, &s).map_err(|e| e.to_string())?;
    report_unsettled(&t);
    let m = meta(&spk, &args.common, &s, &t);
    let figs = figures::sweep_figures(&t, args.common.db, &format!("{}: ", spk.name()));
    write_outputs(&t, &m, &args.out, &figs, !args.common.no_plots)?;
    eprintln!(
        "{} points × {} effect sets in {:.2} s → {}.csv",
        points.len(),
        sets.len(),
        t0.elapsed().as_secs_f64(),
        args.out.display()
    );
    Ok(())
}
