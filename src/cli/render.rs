//! `voicecoil render`: a stimulus or a WAV through a preset, written as a measurement bundle
//! (every predicted signal) or as one normalised WAV for listening.

use super::common::{parse_oversampling, SpeakerArgs};
use clap::{Args, ValueEnum};
use std::path::PathBuf;
use voicecoil::engine::{render_offline, Frame, ProcessorConfig};
use voicecoil::measurement::{bundle_from_frames, read_drive_wav, write_wav_mono};
use voicecoil::stimulus::Stimulus;

/// Which signal `--wav-only` writes.
#[derive(ValueEnum, Clone, Copy, Debug)]
pub enum SignalChoice {
    /// Far-field pressure.
    Pressure,
    /// Coil current.
    Current,
    /// Coil displacement.
    Displacement,
    /// Coil velocity.
    Velocity,
    /// Terminal voltage.
    Voltage,
    /// Coil temperature rise.
    TemperatureRise,
}

/// Arguments of `render`.
#[derive(Args, Debug)]
pub struct RenderArgs {
    #[command(flatten)]
    pub speaker: SpeakerArgs,
    /// Stimulus: `sine 70Hz 15V`, `two-tone 20Hz@8V 1kHz@4V`, `pink 3Vrms 20Hz..2kHz`.
    #[arg(long, conflicts_with = "input")]
    pub stimulus: Option<String>,
    /// Drive WAV (mono; several channels are mixed to mono).
    #[arg(long)]
    pub input: Option<PathBuf>,
    /// Volts peak per digital full scale of --input.
    #[arg(long, default_value_t = 1.0)]
    pub drive_volts: f64,
    /// Duration for --stimulus (s).
    #[arg(long, default_value_t = 2.0)]
    pub seconds: f64,
    /// Sample rate for --stimulus (Hz); --input keeps the WAV's rate.
    #[arg(long, default_value_t = 48_000)]
    pub sample_rate: u32,
    /// Internal oversampling: `auto` (from the model) or a factor.
    #[arg(long, default_value = "auto")]
    pub oversampling: String,
    /// Leave out the propagation delay r/c from the pressure.
    #[arg(long)]
    pub no_propagation_delay: bool,
    /// Output: a bundle manifest (.toml), or with --wav-only a .wav.
    #[arg(long)]
    pub out: PathBuf,
    /// Write only one signal as a peak-normalised WAV (-1 dBFS) for listening.
    #[arg(long)]
    pub wav_only: bool,
    /// The signal for --wav-only.
    #[arg(long, value_enum, default_value = "pressure")]
    pub signal: SignalChoice,
}

/// Runs `render`.
pub fn run(a: &RenderArgs) -> Result<(), String> {
    let (speaker, strengths) = a.speaker.load()?;
    voicecoil::measurement::atomic::check_target(&a.out).map_err(|e| format!("--out: {e}"))?;
    let (volts, rate, what) = match (&a.stimulus, &a.input) {
        (Some(text), None) => {
            let stim = Stimulus::parse(text).map_err(|e| format!("--stimulus: {e}"))?;
            super::sizes::sample_rate("--sample-rate", f64::from(a.sample_rate))?;
            stim.check(f64::from(a.sample_rate))
                .map_err(|e| format!("--stimulus: {e}"))?;
            if !(a.seconds.is_finite() && a.seconds > 0.0 && a.seconds <= 3600.0) {
                return Err(format!(
                    "--seconds must be within (0, 3600], is {}",
                    a.seconds
                ));
            }
            let n = (a.seconds * a.sample_rate as f64).round() as usize;
            (
                stim.render(a.sample_rate as f64, n),
                a.sample_rate,
                text.clone(),
            )
        }
        (None, Some(path)) => {
            let (samples, rate, channels) = read_drive_wav(path)?;
            if channels > 1 {
                eprintln!(
                    "note: {} has {channels} channels; mixed to mono by averaging",
                    path.display()
                );
            }
            if !a.drive_volts.is_finite() {
                return Err("--drive-volts must be finite".into());
            }
            let v = samples.iter().map(|s| s * a.drive_volts as f32).collect();
            (
                v,
                rate,
                format!(
                    "{} at {} V peak per full scale",
                    path.display(),
                    a.drive_volts
                ),
            )
        }
        _ => return Err("give --stimulus TEXT or --input FILE.wav".into()),
    };
    let mut cfg = ProcessorConfig::new(rate as f64);
    cfg.oversampling = parse_oversampling(&a.oversampling)?;
    cfg.propagation_delay = !a.no_propagation_delay;
    let proc = voicecoil::engine::Processor::new(&speaker, &cfg).map_err(|e| e.to_string())?;
    let factor = proc.oversampling_factor();
    let frames = render_offline(&speaker, &cfg, strengths, &volts).map_err(|e| e.to_string())?;
    report(&speaker, &frames, rate, factor);
    if let Some(dir) = a.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    }
    if a.wav_only {
        let pick: fn(&Frame) -> f64 = match a.signal {
            SignalChoice::Pressure => |f| f.pressure,
            SignalChoice::Current => |f| f.current,
            SignalChoice::Displacement => |f| f.displacement,
            SignalChoice::Velocity => |f| f.velocity,
            SignalChoice::Voltage => |f| f.voltage,
            SignalChoice::TemperatureRise => |f| f.temperature_rise,
        };
        let samples: Vec<f32> = frames.iter().map(|f| pick(f) as f32).collect();
        let gain = write_wav_mono(&a.out, &samples, rate, true).map_err(|e| e.to_string())?;
        println!(
            "wrote {} ({:?}, gain {gain:.4e} per SI unit)",
            a.out.display(),
            a.signal
        );
    } else {
        let mut b = bundle_from_frames(speaker.name(), rate, &speaker, &frames);
        let on: Vec<&str> = strengths.enabled().map(|e| e.key()).collect();
        b.note = Some(format!(
            "voicecoil render: {what}; effects: {}; oversampling {factor}x; pressure {} the propagation delay r/c",
            if on.is_empty() { "none".to_string() } else { on.join(",") },
            if cfg.propagation_delay { "includes" } else { "excludes" }
        ));
        b.write(&a.out).map_err(|e| e.to_string())?;
        println!("wrote {} (+ WAV beside it)", a.out.display());
    }
    Ok(())
}

fn report(speaker: &voicecoil::model::Speaker, frames: &[Frame], rate: u32, factor: u32) {
    let n = frames.len().max(1);
    let tail = &frames[n - n.min(rate as usize / 2)..];
    let peak = frames
        .iter()
        .fold(0.0f64, |m, f| m.max(f.displacement.abs()));
    let dc = tail.iter().map(|f| f.displacement).sum::<f64>() / tail.len().max(1) as f64;
    let t_max = frames.iter().fold(0.0f64, |m, f| m.max(f.temperature_rise));
    let (lo, hi) = speaker.curve_range_m();
    let outside = frames
        .iter()
        .filter(|f| f.displacement < lo || f.displacement > hi)
        .count();
    println!(
        "{}: {} samples at {rate} Hz, internal {factor}x; peak |x| {:.2} mm, mean x over the last 0.5 s {:+.3} mm, max coil temperature rise {:.2} K",
        speaker.name(),
        frames.len(),
        peak * 1e3,
        dc * 1e3,
        t_max
    );
    if outside > 0 {
        eprintln!(
            "warning: the coil left the curves' data range ({:.1}…{:.1} mm) in {outside} samples; the curves were extrapolated there",
            lo * 1e3,
            hi * 1e3
        );
    }
}
