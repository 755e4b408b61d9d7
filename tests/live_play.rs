//! `voicecoil play` through cpal on a headless ALSA sink: tests/alsa/file-sink.conf routes the
//! default PCM to the `file` plugin, so every sample the stream delivered lands in a raw file,
//! which must equal the engine's output for the same stimulus.
#![cfg(feature = "live")]

use std::path::PathBuf;
use std::process::Command;
use voicecoil::engine::compensate::{CompensateSettings, Compensator};
use voicecoil::engine::protect::{ProtectSettings, Protector};
use voicecoil::engine::{Processor, ProcessorConfig};
use voicecoil::model::{Speaker, Strengths};
use voicecoil::stimulus::Stimulus;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn play(args: &[&str], raw: &std::path::Path) -> std::process::Output {
    let _ = std::fs::remove_file(raw);
    Command::new(env!("CARGO_BIN_EXE_voicecoil"))
        .arg("play")
        .args(args)
        .current_dir(root())
        .env("ALSA_CONFIG_PATH", root().join("tests/alsa/file-sink.conf"))
        .env("VOICECOIL_ALSA_FILE", raw)
        .output()
        .expect("run voicecoil play")
}

/// What `voicecoil play --preset presets/driver-b.toml --stimulus STIM --frames N --no-keys
/// EXTRA…` delivered to the device: (rate, channels, format, interleaved samples, stderr).
fn device_output(
    stim: &str,
    frames: usize,
    extra: &[&str],
) -> (f64, usize, String, Vec<f32>, String) {
    let dir = std::env::temp_dir().join(format!(
        "voicecoil-live-{}-{}",
        std::process::id(),
        extra.len()
    ));
    std::fs::create_dir_all(&dir).unwrap();
    let raw = dir.join("out.raw");
    let n = frames.to_string();
    let mut args = vec![
        "--preset",
        "presets/driver-b.toml",
        "--stimulus",
        stim,
        "--frames",
        &n,
        "--no-keys",
    ];
    args.extend_from_slice(extra);
    let out = play(&args, &raw);
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "play failed: {stderr}");
    // "stream: NAME | RATE Hz | CH ch | FORMAT | ..."
    let line = stderr
        .lines()
        .find(|l| l.starts_with("stream:"))
        .expect("stream line");
    let fields: Vec<&str> = line.split('|').map(str::trim).collect();
    let rate: f64 = fields[1].trim_end_matches(" Hz").parse().unwrap();
    let channels: usize = fields[2].trim_end_matches(" ch").parse().unwrap();
    let format = fields[3].to_string();
    let bytes = std::fs::read(&raw).expect("raw output file");
    let samples: Vec<f32> = match format.as_str() {
        "F32" => bytes
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect(),
        "I16" => bytes
            .chunks_exact(2)
            .map(|b| f32::from(i16::from_le_bytes([b[0], b[1]])) / 32767.0)
            .collect(),
        f => panic!("unexpected format {f}"),
    };
    assert!(
        samples.len() >= frames * channels,
        "only {} samples arrived",
        samples.len()
    );
    std::fs::remove_dir_all(&dir).ok();
    (rate, channels, format, samples, stderr)
}

/// The engine run directly on `volts` (Driver B, every effect, default output scale), and
/// the device's samples checked against it on every channel, then silence after the cap.
fn assert_device_equals_engine(
    volts: &[f32],
    rate: f64,
    channels: usize,
    format: &str,
    samples: &[f32],
) {
    let frames = volts.len();
    let speaker = Speaker::from_preset_file(&root().join("presets/driver-b.toml")).unwrap();
    let mut p = Processor::new(&speaker, &ProcessorConfig::new(rate)).unwrap();
    p.set_drive_gain(1.0);
    p.set_strengths(Strengths::all());
    p.snap_controls();
    let mut f = vec![Default::default(); frames];
    p.process(volts, &mut f);
    let expect: Vec<f32> = f
        .iter()
        .map(|fr: &voicecoil::engine::Frame| (fr.pressure * 0.5).clamp(-1.0, 1.0) as f32)
        .collect();
    let peak = expect.iter().fold(0.0f32, |m, x| m.max(x.abs()));
    assert!(peak > 0.01 && peak < 1.0, "test level: peak {peak}");
    let tol = if format == "F32" { 1e-6 } else { 1.0 / 32767.0 };
    for ch in 0..channels {
        for n in 0..frames {
            let got = samples[n * channels + ch];
            assert!(
                (got - expect[n]).abs() <= tol + 1e-6 * peak,
                "channel {ch} frame {n}: {got} vs {}",
                expect[n]
            );
        }
    }
    // After the cap the stream carries silence.
    assert!(samples[frames * channels..].iter().all(|x| *x == 0.0));
}

#[test]
fn play_writes_the_engine_output_to_the_device() {
    let (frames, stim) = (24_000usize, "two-tone 20Hz@8V 1kHz@4V");
    let (rate, channels, format, samples, _) = device_output(stim, frames, &[]);
    let volts = Stimulus::parse(stim).unwrap().render(rate, frames);
    assert_device_equals_engine(&volts, rate, channels, &format, &samples);
}

/// `play --protect`: the device gets the engine fed with the protection stage's output (the
/// same stage run directly), and the status line reports the gain reduction.
#[test]
fn play_protect_puts_the_protection_stage_before_the_speaker() {
    let (frames, stim) = (24_000usize, "two-tone 20Hz@8V 1kHz@4V");
    let settings = "x=3mm";
    let (rate, channels, format, samples, stderr) =
        device_output(stim, frames, &["--protect", settings]);
    let volts = Stimulus::parse(stim).unwrap().render(rate, frames);
    let speaker = Speaker::from_preset_file(&root().join("presets/driver-b.toml")).unwrap();
    let s = ProtectSettings::parse(settings).unwrap();
    let mut stage = Protector::new(&speaker, Strengths::all(), rate, &s).unwrap();
    let mut protected = vec![0.0f32; frames];
    stage.process(&volts, &mut protected);
    assert!(
        stage.min_gain() < 0.9,
        "the stage did not act: {}",
        stage.min_gain()
    );
    assert_device_equals_engine(&protected, rate, channels, &format, &samples);
    let last = stderr.rsplit('\r').next().unwrap_or("");
    assert!(last.contains("| protection -"), "status: {last}");
}

/// `play --compensate … --protect …`: the device gets the engine fed with the compensation's
/// output put through the protection (the same stages run directly, in that order), and the
/// status line says the compensation is on.
#[test]
fn play_compensate_puts_the_compensation_before_the_protection() {
    let (frames, stim) = (24_000usize, "two-tone 50Hz@6V 1kHz@2V");
    let settings = "x=3mm";
    let (rate, channels, format, samples, stderr) = device_output(
        stim,
        frames,
        &["--compensate", "bl,kms,le", "--protect", settings],
    );
    let volts = Stimulus::parse(stim).unwrap().render(rate, frames);
    let speaker = Speaker::from_preset_file(&root().join("presets/driver-b.toml")).unwrap();
    let c = CompensateSettings {
        strength: CompensateSettings::parse_effects("bl,kms,le").unwrap(),
        ..CompensateSettings::default()
    };
    let mut comp =
        Compensator::new(&speaker, Strengths::all(), &ProcessorConfig::new(rate), &c).unwrap();
    let mut compensated = vec![0.0f32; frames];
    comp.process(&volts, &mut compensated);
    let changed = volts[..frames - 20]
        .iter()
        .zip(&compensated[comp.latency_samples()..])
        .fold(0.0f32, |m, (a, b)| m.max((a - b).abs()));
    assert!(changed > 0.05, "the compensation did not act: {changed} V");
    let s = ProtectSettings::parse(settings).unwrap();
    let mut stage = Protector::new(&speaker, Strengths::all(), rate, &s).unwrap();
    let mut protected = vec![0.0f32; frames];
    stage.process(&compensated, &mut protected);
    assert_device_equals_engine(&protected, rate, channels, &format, &samples);
    let last = stderr.rsplit('\r').next().unwrap_or("");
    assert!(last.contains("| compensation on"), "status: {last}");
}

#[test]
fn a_missing_device_is_a_clear_error_listing_devices() {
    let raw =
        std::env::temp_dir().join(format!("voicecoil-live-missing-{}.raw", std::process::id()));
    let out = play(
        &[
            "--preset",
            "presets/driver-b.toml",
            "--stimulus",
            "sine 50Hz 1V",
            "--seconds",
            "0.1",
            "--device",
            "no-such-device",
            "--no-keys",
        ],
        &raw,
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        stderr.contains("no output device `no-such-device`"),
        "{stderr}"
    );
    assert!(stderr.contains("output devices:"), "{stderr}");
    std::fs::remove_file(&raw).ok();
}
