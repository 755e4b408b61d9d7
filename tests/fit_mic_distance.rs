//! The microphone distance a measurement states (bundle `setup.mic_distance_m`) is the truth
//! about the set-up (issue 4): compare, fit and diagnose simulate the pressure there, not at
//! the model's `[radiation] mic_distance_m`; `--mic-distance-m` wins over both; the fitted
//! preset keeps the model's own distance.
//!
//! Oracle: driver-b rendered with its microphone at 2 m is the measurement; the model is the
//! same preset with its microphone at 1 m. Simulated at the bundle's 2 m the model is the
//! measurement, so every error sits at the numerical floor (f32 WAV round trip). Simulated at
//! the model's 1 m the pressure is twice as loud and 1 m / c ≈ 2.9 ms early (pressure ∝ 1/r,
//! delay r/c): raw error ≥ 0 dB, and the nuisance estimate finds gain 1/2 and delay 1 m / c.

mod common;
use common::{assert_stage_errors_below, fit_linear};
use std::path::{Path, PathBuf};
use std::process::Command;
use voicecoil::compare::run::compare_recording;
use voicecoil::compare::CompareOptions;
use voicecoil::engine::Output;
use voicecoil::engine::{render_offline, Oversampling};
use voicecoil::measurement::recording::{MicDistanceSource, Recording};
use voicecoil::measurement::{bundle_from_frames, Bundle};
use voicecoil::model::{Speaker, Strengths, SPEED_OF_SOUND_M_S};

const FS_HZ: f64 = 48_000.0;
const BUNDLE_DISTANCE_M: f64 = 2.0;

fn preset_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("presets/driver-b.toml")
}

/// driver-b as its preset says (microphone at 1 m).
fn model() -> Speaker {
    let s = Speaker::from_preset_file(&preset_path()).unwrap();
    assert_eq!(s.mic_distance_m, 1.0, "the test needs the preset at 1 m");
    s
}

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!(
        "voicecoil-fit-mic-distance-{}-{name}",
        std::process::id()
    ));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// driver-b with its microphone at 2 m, 0.4 s of a 3 V 80 Hz sine, rendered as `compare`
/// simulates (automatic oversampling, with r/c), written as a bundle to `dir` (the writer
/// records `setup.mic_distance_m = 2`) and read back.
fn measurement_at_2_m(dir: &Path) -> (PathBuf, Bundle) {
    let mut truth = model();
    truth.mic_distance_m = BUNDLE_DISTANCE_M;
    let volts: Vec<f32> = (0..(0.4 * FS_HZ) as usize)
        .map(|n| (3.0 * (2.0 * std::f64::consts::PI * 80.0 * n as f64 / FS_HZ).sin()) as f32)
        .collect();
    let cfg = voicecoil::engine::ProcessorConfig::for_measurement(FS_HZ, Oversampling::Auto);
    let frames = render_offline(&truth, &cfg, Strengths::all(), &volts).unwrap();
    let b = bundle_from_frames("driver-b at 2 m", FS_HZ as u32, &truth, &frames);
    let manifest = dir.join("at-2m.toml");
    b.write(&manifest).unwrap();
    let back = Bundle::read(&manifest).unwrap();
    assert_eq!(back.setup.mic_distance_m, Some(BUNDLE_DISTANCE_M));
    (manifest, back)
}

fn channel<'a>(
    r: &'a voicecoil::compare::run::CompareReport,
    q: &str,
) -> &'a voicecoil::compare::ChannelReport {
    r.channels.iter().find(|c| c.quantity == q).unwrap()
}

#[test]
fn compare_puts_the_microphone_where_the_bundle_says_not_where_the_model_says() {
    let d = dir("compare");
    let (manifest, bundle) = measurement_at_2_m(&d);
    let rec = Recording::from_bundle(&bundle, &manifest.display().to_string()).unwrap();
    let spk = model();
    let run = |rec: &Recording| {
        compare_recording(
            &spk,
            Strengths::all(),
            rec,
            &CompareOptions::default(),
            Oversampling::Auto,
        )
        .unwrap()
    };

    // Bundle distance honoured: the model is the measurement.
    let honoured = run(&rec);
    assert_eq!(honoured.mic_distance.distance_m, BUNDLE_DISTANCE_M);
    assert_eq!(honoured.mic_distance.source, MicDistanceSource::Measurement);
    for c in &honoured.channels {
        assert!(
            c.error_raw_db < -60.0 && c.error_db < -60.0,
            "{}: raw {:.1} dB, after nuisance {:.1} dB",
            c.quantity,
            c.error_raw_db,
            c.error_db
        );
    }
    let p = channel(&honoured, "pressure");
    assert!(
        (p.nuisance.gain - 1.0).abs() < 1e-3,
        "gain {}",
        p.nuisance.gain
    );
    assert!(
        p.nuisance.delay_s.abs() < 2e-6,
        "delay {} s",
        p.nuisance.delay_s
    );
    // The model itself is untouched.
    assert_eq!(spk.mic_distance_m, 1.0);

    // The model's distance forced (the old behaviour): the bundle states none.
    let mut forced = rec.clone();
    forced.mic_distance = None;
    let wrong = run(&forced);
    assert_eq!(wrong.mic_distance.distance_m, 1.0);
    assert_eq!(wrong.mic_distance.source, MicDistanceSource::Model);
    let p = channel(&wrong, "pressure");
    assert!(
        p.error_raw_db > -10.0,
        "pressure raw {:.1} dB",
        p.error_raw_db
    );
    // 1/r and r/c, seen by the nuisance estimate.
    assert!(
        (p.nuisance.gain - 0.5).abs() < 5e-3,
        "gain {}",
        p.nuisance.gain
    );
    let dt = (BUNDLE_DISTANCE_M - 1.0) / SPEED_OF_SOUND_M_S;
    assert!(
        (p.nuisance.delay_s - dt).abs() < 0.05 * dt,
        "delay {} s, expected {dt} s",
        p.nuisance.delay_s
    );
    // The electrical and mechanical channels do not depend on the microphone.
    for q in ["current", "displacement", "velocity"] {
        assert!(channel(&wrong, q).error_raw_db < -60.0, "{q}");
    }
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn fit_simulates_at_the_bundle_distance_and_keeps_the_presets_own_distance() {
    let d = dir("fit");
    let (manifest, bundle) = measurement_at_2_m(&d);
    let rec = Recording::from_bundle(&bundle, &manifest.display().to_string()).unwrap();
    let out = fit_linear(&model(), &rec, 6);
    let stage = &out.stages[0];
    // Started at the truth (up to the distance), the fit sees no error on any channel:
    // at the model's 1 m the pressure alone would be ≥ 0 dB off (no gain in the fit).
    assert_stage_errors_below(stage, -60.0);
    assert!(stage.before.iter().any(|e| e.channel == Output::Pressure));
    // The microphone belongs to the set-up: the fitted model keeps the preset's 1 m.
    assert_eq!(out.speaker.mic_distance_m, 1.0);
    let _ = std::fs::remove_dir_all(&d);
}

fn voicecoil(args: &[&str]) -> (String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_voicecoil"))
        .args(args)
        .output()
        .unwrap();
    let (o, e) = (
        String::from_utf8_lossy(&out.stdout).to_string(),
        String::from_utf8_lossy(&out.stderr).to_string(),
    );
    assert!(out.status.success(), "{args:?}: {e}");
    (o, e)
}

fn compare_json(d: &Path, manifest: &Path, extra: &[&str]) -> (String, String, serde_json::Value) {
    let json = d.join("compare.json");
    let (p, m, j) = (
        preset_path().display().to_string(),
        manifest.display().to_string(),
        json.display().to_string(),
    );
    let mut args = vec!["compare", "--model", &p, "--measurement", &m, "--json", &j];
    args.extend_from_slice(extra);
    let (o, e) = voicecoil(&args);
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    (o, e, v["recording"].clone())
}

fn pressure_raw_db(rec: &serde_json::Value) -> f64 {
    rec["channels"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["quantity"] == "pressure")
        .unwrap()["error_raw_db"]
        .as_f64()
        .unwrap()
}

#[test]
fn compare_cli_names_the_distance_and_its_source_and_the_command_line_wins_with_one_warning() {
    let d = dir("cli");
    let (manifest, mut bundle) = measurement_at_2_m(&d);

    // The bundle's distance, named in text and JSON.
    let (out, err, rec) = compare_json(&d, &manifest, &[]);
    assert!(
        out.contains(
            "pressure simulated at mic distance 2 m (from the measurement's setup.mic_distance_m)"
        ),
        "{out}"
    );
    assert!(!err.contains("warning"), "{err}");
    assert_eq!(rec["mic_distance"]["distance_m"], 2.0);
    assert_eq!(rec["mic_distance"]["source"], "measurement");
    assert!(pressure_raw_db(&rec) < -60.0);

    // An explicit --mic-distance-m wins; both given and different: one warning naming both.
    let (out, err, rec) = compare_json(&d, &manifest, &["--mic-distance-m", "1"]);
    let warnings: Vec<&str> = err.lines().filter(|l| l.contains("warning")).collect();
    assert_eq!(warnings.len(), 1, "{err}");
    assert!(
        warnings[0].contains("--mic-distance-m 1 m")
            && warnings[0].contains("setup.mic_distance_m = 2 m"),
        "{err}"
    );
    assert!(
        out.contains("mic distance 1 m (from --mic-distance-m)"),
        "{out}"
    );
    assert_eq!(rec["mic_distance"]["source"], "command_line");
    assert!(pressure_raw_db(&rec) > -10.0);
    // The same value as the bundle's: no warning.
    let (_, err, _) = compare_json(&d, &manifest, &["--mic-distance-m", "2"]);
    assert!(!err.contains("warning"), "{err}");

    // A bundle without a distance: the model's, and the report says so.
    bundle.setup.mic_distance_m = None;
    let bare = d.join("no-distance.toml");
    bundle.write(&bare).unwrap();
    let (out, _, rec) = compare_json(&d, &bare, &[]);
    assert!(
        out.contains("mic distance 1 m (from the model's [radiation] mic_distance_m)"),
        "{out}"
    );
    assert_eq!(rec["mic_distance"]["source"], "model");
    assert!(pressure_raw_db(&rec) > -10.0);
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn fit_cli_writes_the_presets_distance_unless_the_user_gave_one() {
    let d = dir("fit-cli");
    let (manifest, _) = measurement_at_2_m(&d);
    let (p, m) = (
        preset_path().display().to_string(),
        manifest.display().to_string(),
    );
    for (extra, expected_m) in [(None, 1.0), (Some("3"), 3.0)] {
        let out = d.join("fitted.toml");
        let o = out.display().to_string();
        let mut args = vec![
            "fit",
            "--model",
            &p,
            "--measurement",
            &m,
            "--out",
            &o,
            "--params",
            "linear",
            "--max-evaluations",
            "2",
        ];
        if let Some(r) = extra {
            args.extend_from_slice(&["--mic-distance-m", r]);
        }
        voicecoil(&args);
        let fitted = Speaker::from_preset_file(&out).unwrap();
        assert_eq!(fitted.mic_distance_m, expected_m, "{extra:?}");
    }
    let _ = std::fs::remove_dir_all(&d);
}
