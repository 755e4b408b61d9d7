//! `voicecoil render`: a stimulus or a WAV through a preset, written as a measurement bundle
//! (every predicted signal) or as one normalised WAV for listening.
//!
//! The render streams: the drive is produced (or read) a block at a time, and every block of
//! output goes straight to a temporary file beside the destination, renamed into place when
//! complete (so a failed run leaves an older result intact). Memory does not grow with the
//! duration, except for pink noise, which is generated whole (one inverse FFT).

use super::common::{parse_oversampling, SpeakerArgs};
use clap::{Args, ValueEnum};
use std::path::PathBuf;
use voicecoil::engine::compensate::{CompensateSettings, Compensator};
use voicecoil::engine::protect::{ProtectSettings, Protector};
use voicecoil::engine::stage::staged_source;
use voicecoil::engine::{render_stream, Frame, Processor, ProcessorConfig};
use voicecoil::measurement::{
    frame_values, rendered_setup, BundleWriter, DriveWavReader, ListeningWavWriter,
    FRAME_QUANTITIES,
};
use voicecoil::model::Speaker;
use voicecoil::stimulus::{Samples, Stimulus};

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
    /// Model-based protection of the drive: the speaker's excursion held below `x`, its coil
    /// temperature rise below `dT`: `x=6mm[,dT=100K,lookahead=100ms,release=300ms,margin=0.97]`
    /// (docs/protection.md); the look-ahead is compensated in the bundle.
    #[arg(long)]
    pub protect: Option<String>,
    /// Nonlinear compensation of the drive (docs/compensation.md): the drive that makes the
    /// speaker move as its model would with these effects off: `all` (the default when the
    /// flag is given bare) or a list such as `bl,kms,le` or `bl,kms=0.5`. Before --protect.
    #[arg(long, num_args = 0..=1, default_missing_value = "all")]
    pub compensate: Option<String>,
    /// The compensator's model (default: the --preset itself): compensate with one preset,
    /// play through another, to see what a model mismatch leaves.
    #[arg(long, requires = "compensate")]
    pub compensate_model: Option<PathBuf>,
    /// The amplifier's limits for --compensate, e.g. `60V,20A`: where the inverse needs more,
    /// the drive falls back toward the uncompensated one.
    #[arg(long, requires = "compensate")]
    pub amplifier: Option<String>,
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

/// A source of drive blocks (V), as `render_stream` takes it.
type BlockSource<'a> = dyn FnMut(&mut [f32]) -> Result<usize, String> + 'a;

/// Where the drive samples come from, block by block (V).
enum Drive {
    /// A stimulus, block by block in bounded memory ([`Stimulus::samples`]).
    Stimulus(Samples),
    /// A WAV file, times `volts_per_unit`.
    Wav {
        reader: DriveWavReader,
        volts_per_unit: f32,
    },
}

impl Drive {
    /// Fills `out` with the next samples; returns how many (fewer only at the end).
    fn fill(&mut self, out: &mut [f32]) -> Result<usize, String> {
        match self {
            Drive::Stimulus(samples) => Ok(samples.fill(out)),
            Drive::Wav {
                reader,
                volts_per_unit,
            } => {
                let n = reader.fill(out).map_err(|e| e.to_string())?;
                out[..n].iter_mut().for_each(|v| *v *= *volts_per_unit);
                Ok(n)
            }
        }
    }
}

/// What `render` prints about the run, gathered frame by frame: peak |x|, the mean x over
/// the last 0.5 s (a ring of that length), the largest temperature rise, and the samples
/// outside the curves' data range.
struct Summary {
    frames: usize,
    peak_x_m: f64,
    max_rise_k: f64,
    outside: usize,
    range_m: (f64, f64),
    tail: Vec<f64>,
    tail_pos: usize,
}

impl Summary {
    fn new(speaker: &Speaker, rate: u32) -> Summary {
        Summary {
            frames: 0,
            peak_x_m: 0.0,
            max_rise_k: 0.0,
            outside: 0,
            range_m: speaker.curve_range_m(),
            tail: vec![0.0; (rate as usize / 2).max(1)],
            tail_pos: 0,
        }
    }

    fn observe(&mut self, frames: &[Frame]) {
        let (lo, hi) = self.range_m;
        for f in frames {
            self.peak_x_m = self.peak_x_m.max(f.displacement.abs());
            self.max_rise_k = self.max_rise_k.max(f.temperature_rise);
            if f.displacement < lo || f.displacement > hi {
                self.outside += 1;
            }
            self.tail[self.tail_pos] = f.displacement;
            self.tail_pos = (self.tail_pos + 1) % self.tail.len();
        }
        self.frames += frames.len();
    }

    fn print(&self, speaker: &Speaker, rate: u32, factor: u32) {
        // The last min(frames, tail) displacements, oldest first.
        let kept = self.frames.min(self.tail.len());
        let start = (self.tail_pos + self.tail.len() - kept) % self.tail.len();
        let dc = (0..kept)
            .map(|k| self.tail[(start + k) % self.tail.len()])
            .sum::<f64>()
            / kept.max(1) as f64;
        println!(
            "{}: {} samples at {rate} Hz, internal {factor}x; peak |x| {:.2} mm, mean x over the last 0.5 s {:+.3} mm, max coil temperature rise {:.2} K",
            speaker.name(),
            self.frames,
            self.peak_x_m * 1e3,
            dc * 1e3,
            self.max_rise_k
        );
        if self.outside > 0 {
            let (lo, hi) = self.range_m;
            eprintln!(
                "warning: the coil left the curves' data range ({:.1}…{:.1} mm) in {} samples; the curves were extrapolated there",
                lo * 1e3,
                hi * 1e3,
                self.outside
            );
        }
    }
}

/// Runs `render`.
pub fn run(a: &RenderArgs) -> Result<(), String> {
    let (speaker, strengths) = a.speaker.load()?;
    voicecoil::measurement::atomic::check_target(&a.out).map_err(|e| format!("--out: {e}"))?;
    let protect = match &a.protect {
        Some(text) => Some(ProtectSettings::parse(text).map_err(|e| format!("--protect: {e}"))?),
        None => None,
    };
    let stimulus = match (&a.stimulus, &a.input) {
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
            Some(stim)
        }
        (None, Some(_)) => None,
        _ => return Err("give --stimulus TEXT or --input FILE.wav".into()),
    };
    let wav = match &a.input {
        Some(path) if stimulus.is_none() => {
            if !a.drive_volts.is_finite() {
                return Err("--drive-volts must be finite".into());
            }
            Some(DriveWavReader::open(path).map_err(|e| e.to_string())?)
        }
        _ => None,
    };
    let rate = wav.as_ref().map_or(a.sample_rate, |r| r.sample_rate_hz());
    let mut cfg = ProcessorConfig::new(rate as f64);
    cfg.oversampling = parse_oversampling(&a.oversampling)?;
    cfg.propagation_delay = !a.no_propagation_delay;
    // The processor first: it checks the rate before anything is sized by it.
    let mut p = Processor::new(&speaker, &cfg).map_err(|e| e.to_string())?;
    p.set_strengths(strengths);
    p.snap_controls();
    // Offline: give up after a bounded number of divergence resets and say so (exit status).
    p.set_divergence_limit(Some(voicecoil::engine::divergence::OFFLINE_RESET_LIMIT));
    let factor = p.oversampling_factor();
    // Refused before the render, not when the WAV reaches the most RIFF can count.
    let (frames, from) = match &wav {
        Some(r) => (r.frames(), "--input"),
        None => ((a.seconds * f64::from(rate)).round() as u64, "--seconds"),
    };
    let channels = if a.wav_only {
        1
    } else {
        FRAME_QUANTITIES.len() as u16
    };
    let max = voicecoil::measurement::max_float_wav_frames(channels);
    if frames > max {
        return Err(format!(
            "{from}: {frames} samples at {rate} Hz do not fit a {channels}-channel float WAV \
             (at most {max}, {:.0} s, the 4 GiB a RIFF file can count): render less, at a \
             lower rate, or only one signal (--wav-only)",
            max as f64 / f64::from(rate)
        ));
    }
    let (mut drive, what) = match (stimulus, wav) {
        (Some(stimulus), _) => {
            let total = (a.seconds * rate as f64).round() as usize;
            let what = a.stimulus.clone().unwrap_or_default();
            (Drive::Stimulus(stimulus.samples(rate as f64, total)), what)
        }
        (None, Some(reader)) => {
            let path = a.input.as_deref().unwrap_or(std::path::Path::new(""));
            let channels = reader.channels();
            if channels > 1 {
                eprintln!(
                    "note: {} has {channels} channels; mixed to mono by averaging",
                    path.display()
                );
            }
            let what = format!(
                "{} at {} V peak per full scale",
                path.display(),
                a.drive_volts
            );
            let drive = Drive::Wav {
                reader,
                volts_per_unit: a.drive_volts as f32,
            };
            (drive, what)
        }
        (None, None) => return Err("give --stimulus TEXT or --input FILE.wav".into()),
    };
    let mut summary = Summary::new(&speaker, rate);
    let mut done = 0usize;
    // Every drive sample is checked as it streams in (NaN or beyond the engine's clip is
    // refused, naming the sample), as `render_checked` does for a drive held in memory.
    let mut read = 0usize;
    let checked = |buf: &mut [f32]| {
        let n = drive.fill(buf)?;
        if let Err(voicecoil::engine::EngineError::InvalidDrive { sample, volts }) =
            voicecoil::engine::check_drive(&buf[..n])
        {
            return Err(voicecoil::engine::EngineError::InvalidDrive {
                sample: read + sample,
                volts,
            }
            .to_string());
        }
        read += n;
        Ok(n)
    };
    let mut compensator = match &a.compensate {
        Some(list) => {
            let mut settings = CompensateSettings {
                strength: CompensateSettings::parse_effects(list)
                    .map_err(|e| format!("--compensate: {e}"))?,
                ..CompensateSettings::default()
            };
            if let Some(text) = &a.amplifier {
                settings = settings
                    .parse_amplifier(text)
                    .map_err(|e| format!("--amplifier: {e}"))?;
            }
            let model = match &a.compensate_model {
                Some(path) => Speaker::from_preset_file(path)
                    .map_err(|e| format!("--compensate-model: {e}"))?,
                None => speaker.clone(),
            };
            Some(
                Compensator::new(&model, strengths, &cfg, &settings)
                    .map_err(|e| format!("--compensate: {e}"))?,
            )
        }
        None => None,
    };
    let compensated: Box<BlockSource<'_>> = match &mut compensator {
        Some(comp) => Box::new(staged_source(comp, checked)),
        None => Box::new(checked),
    };
    let mut protector = match &protect {
        Some(settings) => Some(
            Protector::new(&speaker, strengths, rate as f64, settings)
                .map_err(|e| format!("--protect: {e}"))?,
        ),
        None => None,
    };
    let source: Box<BlockSource<'_>> = match &mut protector {
        Some(prot) => Box::new(staged_source(prot, compensated)),
        None => compensated,
    };
    if a.wav_only {
        let pick: fn(&Frame) -> f64 = match a.signal {
            SignalChoice::Pressure => |f| f.pressure,
            SignalChoice::Current => |f| f.current,
            SignalChoice::Displacement => |f| f.displacement,
            SignalChoice::Velocity => |f| f.velocity,
            SignalChoice::Voltage => |f| f.voltage,
            SignalChoice::TemperatureRise => |f| f.temperature_rise,
        };
        let mut w = ListeningWavWriter::create(&a.out, rate, true).map_err(|e| e.to_string())?;
        let mut block = Vec::new();
        render_stream(&mut p, source, |p, frames: &[Frame]| {
            diverged(p, &mut done, frames.len(), rate)?;
            summary.observe(frames);
            block.clear();
            block.extend(frames.iter().map(|f| pick(f) as f32));
            w.push(&block).map_err(|e| e.to_string())
        })?;
        let gain = w.finish().map_err(|e| e.to_string())?;
        summary.print(&speaker, rate, factor);
        println!(
            "wrote {} ({:?}, gain {gain:.4e} per SI unit)",
            a.out.display(),
            a.signal
        );
    } else {
        let mut w = BundleWriter::create(
            &a.out,
            speaker.name(),
            rate,
            rendered_setup(&speaker),
            &FRAME_QUANTITIES,
        )
        .map_err(|e| e.to_string())?;
        let mut block = Vec::new();
        render_stream(&mut p, source, |p, frames: &[Frame]| {
            diverged(p, &mut done, frames.len(), rate)?;
            summary.observe(frames);
            block.clear();
            block.extend(frames.iter().flat_map(frame_values));
            w.push_frames(&block).map_err(|e| e.to_string())
        })?;
        let on: Vec<&str> = strengths.enabled().map(|e| e.key()).collect();
        let note = format!(
            "voicecoil render: {what}; effects: {}; oversampling {factor}x; pressure {} the propagation delay r/c",
            if on.is_empty() { "none".to_string() } else { on.join(",") },
            if cfg.propagation_delay { "includes" } else { "excludes" }
        );
        w.finish(Some(note)).map_err(|e| e.to_string())?;
        summary.print(&speaker, rate, factor);
        println!("wrote {} (+ WAV beside it)", a.out.display());
    }
    if let Some(comp) = &compensator {
        println!(
            "compensation: {} samples where the amplifier's limits or the motor's force made it give way (latency {} samples, compensated)",
            comp.limited_samples(),
            comp.latency_samples()
        );
    }
    if let Some(prot) = &protector {
        println!(
            "protection: deepest gain reduction {:.1} dB (look-ahead {:.1} ms, compensated)",
            -20.0 * prot.min_gain().max(1e-12).log10(),
            prot.latency_samples() as f64 * 1e3 / rate as f64
        );
    }
    Ok(())
}

/// An error once the processor has had to reset a diverging state: the render stops (the
/// output is not committed, an older file stays as it was) and the exit status says so,
/// with the interval of the drive (s) the block that diverged covers: `done` frames were
/// written before it, `block` frames are in it.
fn diverged(
    p: &voicecoil::engine::Processor,
    done: &mut usize,
    block: usize,
    rate_hz: u32,
) -> Result<(), String> {
    let from = *done;
    *done += block;
    match p.meters().divergence_count() {
        0 => Ok(()),
        n => Err(format!(
            "the model diverged ({n} resets to rest) between t = {:.3} s and t = {:.3} s: \
             it cannot be integrated with this drive (a parameter or the drive level is \
             unphysical); nothing was written",
            from as f64 / f64::from(rate_hz),
            *done as f64 / f64::from(rate_hz)
        )),
    }
}
