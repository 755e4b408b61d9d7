//! `voicecoil play`: a stimulus or a WAV through a preset live on an audio device
//! ([`voicecoil::live`]), keys read from the terminal, the status line on stderr.
//!
//! Real-time contract: the input is decoded (and, for a WAV at another rate, resampled) before
//! the stream starts; the callback ([`LiveEngine::fill`]) only reads atomics
//! ([`LiveControls`]), runs the `Processor` and writes the device buffer.

use std::path::PathBuf;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::Duration;

use clap::Args;
use cpal::traits::{DeviceTrait, HostTrait, StreamTrait};

use voicecoil::engine::{Processor, ProcessorConfig};
use voicecoil::live::controls::LiveControls;
use voicecoil::live::engine::LiveEngine;
use voicecoil::live::{keys, status_line};
use voicecoil::model::{Speaker, Strengths};
use voicecoil::stimulus::Stimulus;

/// Arguments of `voicecoil play`.
#[derive(Args, Debug, Clone)]
pub struct PlayArgs {
    /// Preset file (TOML), e.g. presets/driver-b.toml.
    #[arg(long)]
    pub preset: PathBuf,
    /// A WAV file to play (mono, or mixed to mono); digital full scale = --drive-volts.
    #[arg(long, conflicts_with = "stimulus")]
    pub input: Option<PathBuf>,
    /// A stimulus in volts instead of a WAV, e.g. "two-tone 20Hz@8V 1kHz@4V".
    #[arg(long)]
    pub stimulus: Option<String>,
    /// Volts peak per digital full scale of --input (with --stimulus: a gain, default 1).
    #[arg(long)]
    pub drive_volts: Option<f64>,
    /// Effects switched on at the start: `all`, `none` or a list such as `bl,kms,le`.
    #[arg(long, default_value = "all")]
    pub effects: String,
    /// Output device name (see --list-devices); default: the host's default output.
    #[arg(long)]
    pub device: Option<String>,
    /// List the output devices and exit.
    #[arg(long)]
    pub list_devices: bool,
    /// Stop after this many frames (default: the whole input).
    #[arg(long)]
    pub frames: Option<usize>,
    /// Stop after this many seconds of audio (default: the whole input; a stimulus: 10 s).
    #[arg(long)]
    pub seconds: Option<f64>,
    /// Digital output per pascal of pressure (the output is clipped to ±1).
    #[arg(long, default_value_t = 0.5)]
    pub output_per_pa: f64,
    /// Do not read keys (also implied when stdin is not a terminal).
    #[arg(long)]
    pub no_keys: bool,
    /// Model-based protection between the drive and the speaker (experimental; key `p`
    /// toggles it): `x=6mm[,dT=100K,lookahead=10ms,release=200ms,margin=0.97]`
    /// (docs/protection.md).
    #[arg(long)]
    pub protect: Option<String>,
    /// Nonlinear compensation of the drive before the protection (key `m` toggles it): `all`
    /// (bare flag) or a list such as `bl,kms` (docs/compensation.md).
    #[arg(long, num_args = 0..=1, default_missing_value = "all")]
    pub compensate: Option<String>,
}

fn device_name(d: &cpal::Device) -> String {
    d.to_string()
}

fn output_devices(host: &cpal::Host) -> Vec<cpal::Device> {
    host.output_devices()
        .map(|it| it.collect())
        .unwrap_or_default()
}

fn pick_device(host: &cpal::Host, wanted: Option<&str>) -> Result<cpal::Device, String> {
    let names = || {
        let list: Vec<String> = output_devices(host).iter().map(device_name).collect();
        if list.is_empty() {
            "(none)".to_string()
        } else {
            list.join(", ")
        }
    };
    match wanted {
        None => host
            .default_output_device()
            .ok_or_else(|| format!("no default output device; output devices: {}", names())),
        Some(name) => output_devices(host)
            .into_iter()
            .find(|d| {
                device_name(d) == name || d.id().map(|i| i.to_string() == name).unwrap_or(false)
            })
            .ok_or_else(|| {
                format!(
                    "--device: no output device `{name}`; output devices: {}",
                    names()
                )
            }),
    }
}

/// Linear-interpolation resampling (only used when a WAV's rate differs from the device's).
fn resample_linear(x: &[f32], from_hz: f64, to_hz: f64) -> Vec<f32> {
    if (from_hz - to_hz).abs() < 1e-9 || x.is_empty() {
        return x.to_vec();
    }
    let n = ((x.len() as f64) * to_hz / from_hz).floor() as usize;
    (0..n)
        .map(|k| {
            let t = k as f64 * from_hz / to_hz;
            let i = t.floor() as usize;
            let f = (t - i as f64) as f32;
            let a = x[i.min(x.len() - 1)];
            let b = x[(i + 1).min(x.len() - 1)];
            a + (b - a) * f
        })
        .collect()
}

/// Longest stimulus `play` renders (s): it is rendered into memory before playing.
const MAX_STIMULUS_S: f64 = 3600.0;

/// The input (in input units) and the initial drive, decoded at `rate_hz`.
fn decode_input(a: &PlayArgs, rate_hz: f64) -> Result<(Vec<f32>, f64), String> {
    match (&a.stimulus, &a.input) {
        (Some(text), None) => {
            let stim = Stimulus::parse(text).map_err(|e| format!("--stimulus: {e}"))?;
            stim.check(rate_hz)
                .map_err(|e| format!("--stimulus: {e}"))?;
            let seconds = a.seconds.unwrap_or(10.0);
            if !(seconds.is_finite() && seconds > 0.0 && seconds <= MAX_STIMULUS_S) {
                return Err(format!(
                    "--seconds: {seconds} is outside (0, {MAX_STIMULUS_S}] s (the stimulus is \
                     rendered into memory first)"
                ));
            }
            let n = a
                .frames
                .unwrap_or((seconds * rate_hz).round() as usize)
                .min((seconds.max(0.0) * rate_hz).round() as usize);
            Ok((stim.render(rate_hz, n), a.drive_volts.unwrap_or(1.0)))
        }
        (None, Some(path)) => {
            let (samples, wav_rate, _ch) =
                voicecoil::measurement::read_drive_wav(path).map_err(|e| e.to_string())?;
            Ok((
                resample_linear(&samples, f64::from(wav_rate), rate_hz),
                a.drive_volts.unwrap_or(8.0),
            ))
        }
        _ => Err("give --stimulus TEXT or --input FILE.wav".into()),
    }
}

/// Runs `voicecoil play`.
pub fn run(a: &PlayArgs) -> Result<(), String> {
    let host = cpal::default_host();
    if a.list_devices {
        for d in output_devices(&host) {
            println!("{}", device_name(&d));
        }
        return Ok(());
    }
    let speaker = Speaker::from_preset_file(&a.preset).map_err(|e| e.to_string())?;
    let strengths = Strengths::parse_list(&a.effects).map_err(|e| format!("--effects: {e}"))?;
    let device = pick_device(&host, a.device.as_deref())?;
    let supported = device
        .default_output_config()
        .map_err(|e| format!("{}: no output configuration: {e}", device_name(&device)))?;
    let rate = supported.sample_rate();
    let channels = usize::from(supported.channels());
    let config = cpal::StreamConfig {
        channels: supported.channels(),
        sample_rate: rate,
        buffer_size: cpal::BufferSize::Default,
    };
    let rate_hz = f64::from(rate);
    let (input, drive) = decode_input(a, rate_hz)?;
    let cap = match (a.frames, a.seconds) {
        (Some(f), _) => f,
        (None, Some(s)) => (s.max(0.0) * rate_hz).round() as usize,
        (None, None) => input.len(),
    };
    let engine_config = ProcessorConfig::new(rate_hz);
    let processor = Processor::new(&speaker, &engine_config).map_err(|e| e.to_string())?;
    let compensator = match &a.compensate {
        Some(list) => {
            use voicecoil::engine::compensate::{CompensateSettings, Compensator};
            let settings = CompensateSettings {
                strength: CompensateSettings::parse_effects(list)
                    .map_err(|e| format!("--compensate: {e}"))?,
                ..CompensateSettings::default()
            };
            Some(
                Compensator::new(&speaker, strengths, &engine_config, &settings)
                    .map_err(|e| format!("--compensate: {e}"))?,
            )
        }
        None => None,
    };
    let compensating = compensator.is_some();
    let protector = match &a.protect {
        Some(text) => {
            let settings = voicecoil::engine::protect::ProtectSettings::parse(text)
                .map_err(|e| format!("--protect: {e}"))?;
            Some(
                voicecoil::engine::protect::Protector::new(&speaker, strengths, rate_hz, &settings)
                    .map_err(|e| format!("--protect: {e}"))?,
            )
        }
        None => None,
    };
    let protecting = protector.is_some();
    let controls = Arc::new(LiveControls::new(drive, strengths));
    let mut live = LiveEngine::new(
        processor,
        input,
        cap,
        controls.clone(),
        a.output_per_pa,
        (compensator, protector),
    );
    let meters = live.meters();
    eprintln!(
        "stream: {} | {} Hz | {} ch | {:?} | latency {} samples",
        device_name(&device),
        rate,
        channels,
        supported.sample_format(),
        meters_latency_hint(&speaker, rate_hz)
    );
    let err_fn = |e: cpal::Error| eprintln!("stream error: {e}");
    let stream = match supported.sample_format() {
        cpal::SampleFormat::F32 => device.build_output_stream::<f32, _, _>(
            config,
            move |data: &mut [f32], _| live.fill(data, channels),
            err_fn,
            None,
        ),
        cpal::SampleFormat::I16 => {
            let mut scratch = vec![0.0f32; 1 << 16];
            device.build_output_stream::<i16, _, _>(
                config,
                move |data: &mut [i16], _| {
                    for chunk in data.chunks_mut(scratch.len()) {
                        let s = &mut scratch[..chunk.len()];
                        live.fill(s, channels);
                        for (o, v) in chunk.iter_mut().zip(s.iter()) {
                            *o = (v * 32767.0) as i16;
                        }
                    }
                },
                err_fn,
                None,
            )
        }
        other => {
            return Err(format!(
                "{}: unsupported sample format {other:?}",
                device_name(&device)
            ))
        }
    }
    .map_err(|e| format!("{}: cannot open the stream: {e}", device_name(&device)))?;
    stream
        .play()
        .map_err(|e| format!("{}: cannot start: {e}", device_name(&device)))?;

    let keys = if a.no_keys { None } else { keys::Keys::start() };
    if keys.is_some() {
        eprintln!("keys: {}", keys::help());
    }
    loop {
        if controls.finished.load(Ordering::Relaxed) {
            break;
        }
        if let Some(k) = &keys {
            if k.poll(&controls, Duration::from_millis(100)) == keys::Action::Quit {
                break;
            }
        } else {
            std::thread::sleep(Duration::from_millis(20));
        }
        eprint!(
            "\r{}{}{}",
            status_line(&meters, &controls, speaker.xmax_m, rate_hz),
            compensate_status(&controls, compensating),
            protect_status(&controls, protecting)
        );
    }
    drop(keys);
    drop(stream);
    eprintln!(
        "\r{}{}{}",
        status_line(&meters, &controls, speaker.xmax_m, rate_hz),
        compensate_status(&controls, compensating),
        protect_status(&controls, protecting)
    );
    Ok(())
}

/// The compensation's part of the status line (empty without `--compensate`).
fn compensate_status(c: &LiveControls, compensating: bool) -> String {
    match (compensating, c.compensate_on()) {
        (false, _) => String::new(),
        (true, false) => "| compensation off ".into(),
        (true, true) => format!(
            "| compensation on ({} samples gave way) ",
            c.compensate_limited.load(Ordering::Relaxed)
        ),
    }
}

/// The protection's part of the status line (empty without `--protect`).
fn protect_status(c: &LiveControls, protecting: bool) -> String {
    match (protecting, c.protect_on()) {
        (false, _) => String::new(),
        (true, false) => "| protection off ".into(),
        (true, true) => format!(
            "| protection {:+5.1} dB ",
            20.0 * c.protect_gain().max(1e-6).log10()
        ),
    }
}

fn meters_latency_hint(speaker: &Speaker, rate_hz: f64) -> usize {
    Processor::new(speaker, &ProcessorConfig::new(rate_hz))
        .map(|p| p.latency_samples())
        .unwrap_or(0)
}
