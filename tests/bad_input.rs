//! What bad input gets (issue 13, `docs/bad-input.md`): one test per class.
//!
//! 1. divergence is detected early and reported (error, non-zero exit), an unintegrable
//!    preset is refused at load naming the parameter;
//! 2. every size-setting value has a limit checked before allocating;
//! 3. silent wrong results are refused: tones at/above Nyquist, clipping, bad Xmax/ambient,
//!    relative curves not 1 at x = 0, distortion CSV rows that cannot be values;
//! 4. errors name the input and field that caused them;
//! 5. writes are atomic: a failed write leaves the old result intact; a folder as `--out` is
//!    refused.

mod common;

use std::path::PathBuf;
use std::process::{Command, Output};
use voicecoil::compare::distortion_csv::{DistortionCsvError, DistortionCurves};
use voicecoil::engine::{render_offline, EngineError, Processor, ProcessorConfig};
use voicecoil::measurement::{Bundle, Quantity};
use voicecoil::model::{Speaker, Strengths};

/// `presets/driver-a.toml` with `from` replaced by `to` (which must occur).
fn driver_a_with(from: &str, to: &str) -> String {
    let text = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("presets/driver-a.toml"),
    )
    .unwrap();
    assert!(text.contains(from), "driver-a.toml has no `{from}`");
    text.replacen(from, to, 1)
}

/// Driver A's relative Kms(x)/Kms(0) polynomial (x in mm).
const KMS_POLY: &str = "poly = [1.0, -0.008641975308641974, 0.006172839506172838, \
                        0.00017636684303350966, 0.00012551759236715805]";

/// The presets the commands run.
const A: &str = "presets/driver-a.toml";
const TWEETER: &str = "presets/tweeter.toml";

/// A path as a command-line argument.
fn st(p: &std::path::Path) -> &str {
    p.to_str().unwrap()
}

fn out_dir(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join("bad_input")
        .join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn voicecoil(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_voicecoil"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(args)
        .output()
        .unwrap()
}

/// `voicecoil SUB --preset PRESET ARGS…` (`--model` for `compare`).
fn run(sub: &str, preset: &str, args: &[&str]) -> Output {
    let flag = if sub == "compare" {
        "--model"
    } else {
        "--preset"
    };
    let mut all = vec![sub, flag, preset];
    all.extend_from_slice(args);
    voicecoil(&all)
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Asserts that the command failed with an error that contains every one of `words`.
fn assert_refused(o: &Output, words: &[&str]) {
    let e = stderr(o);
    assert!(!o.status.success(), "exit 0; stderr: {e}");
    for w in words {
        assert!(e.contains(w), "`{w}` not in: {e}");
    }
}

fn preset_error(text: &str) -> voicecoil::model::PresetError {
    Speaker::from_preset_str(text, "bad.toml").unwrap_err()
}

// ---- 1. Divergence -----------------------------------------------------------------------

#[test]
fn unintegrable_presets_are_refused_at_load_naming_the_parameter() {
    for (from, to, field) in [
        ("mms_g = 21.1", "mms_g = 1e-300", "driver.mms_g"),
        ("le_mh = 0.47", "le_h = 1e-300", "driver.le_h"),
        (
            "alpha_per_k = 0.00393",
            "alpha_per_k = 1e300",
            "thermal.alpha_per_k",
        ),
        ("re_ohm = 3.54", "re_ohm = 1e300", "driver.re_ohm"),
    ] {
        let e = preset_error(&driver_a_with(from, to));
        assert_eq!(e.field, field, "{e}");
        assert_eq!(e.file, "bad.toml");
        assert!(e.reason.contains("plausible range"), "{e}");
    }
}

#[test]
fn a_model_too_fast_for_rk4_at_the_rate_is_refused_naming_the_parameter() {
    // Re/Le = 3 Ω / 10 nH = 3e8 /s: beyond RK4 at 256 × 48 kHz (2.5e7 /s), within 256 × 1 MHz.
    let mut s = common::preset("tweeter");
    s.le = voicecoil::model::Curve::constant(1e-8);
    match Processor::new(&s, &ProcessorConfig::new(48_000.0)) {
        Err(EngineError::InvalidSpeaker(i)) => {
            assert_eq!(i.field, "le", "{i}");
            assert!(i.reason.contains("cannot be integrated"), "{i}");
        }
        Err(e) => panic!("{e}"),
        Ok(_) => panic!("10 nH at 48 kHz accepted"),
    }
    assert!(Processor::new(&s, &ProcessorConfig::new(1_000_000.0)).is_ok());
}

#[test]
fn a_diverging_render_is_an_error_saying_when_and_gives_up_early() {
    let tweeter = common::preset("tweeter");
    let fs = 48_000.0;
    // 1000 V at 20 Hz drives a tweeter far beyond any state the model can hold.
    let volts: Vec<f32> = (0..(0.5 * fs) as usize)
        .map(|k| (1000.0 * (2.0 * std::f64::consts::PI * 20.0 * k as f64 / fs).sin()) as f32)
        .collect();
    let cfg = ProcessorConfig::new(fs);
    let e = render_offline(&tweeter, &cfg, Strengths::all(), &volts).unwrap_err();
    let EngineError::Diverged(d) = &e else {
        panic!("expected a divergence, got {e}");
    };
    // Early: the render stops in the first 4096-sample block with a reset (here the first:
    // the tweeter cannot hold 1000 V for a period of 20 Hz), not after the whole drive.
    assert!(d.resets >= 1, "{d:?}");
    assert!(
        d.from_s < d.to_s && d.to_s - d.from_s <= 4096.0 / fs,
        "{d:?}"
    );
    assert!(d.to_s < 0.1, "{d:?}");
    assert!(e.to_string().contains("diverged"), "{e}");
    // A sane drive of the same speaker renders.
    let quiet: Vec<f32> = volts.iter().map(|v| v * 1e-3).collect();
    assert!(render_offline(&tweeter, &cfg, Strengths::all(), &quiet).is_ok());
}

#[test]
fn the_cli_reports_divergence_and_absurd_drives_with_a_non_zero_exit() {
    let d = out_dir("divergence");
    let out = d.join("t.toml");
    let o = run(
        "render",
        TWEETER,
        &[
            "--stimulus",
            "sine 20Hz 1000V",
            "--seconds",
            "0.3",
            "--out",
            st(&out),
        ],
    );
    assert_refused(&o, &["diverged", "t = "]);
    assert!(!out.exists(), "no bundle is written for a diverged render");

    // --drive-volts 1e300 overflows every sample of the drive.
    let wav = d.join("in.wav");
    voicecoil::measurement::write_wav_mono(&wav, &[0.5; 480], 48_000, false).unwrap();
    let o = run(
        "render",
        A,
        &[
            "--input",
            st(&wav),
            "--drive-volts",
            "1e300",
            "--out",
            st(&out),
        ],
    );
    assert_refused(&o, &["drive sample 0"]);
    assert!(!out.exists());
}

#[test]
fn compare_refuses_a_measurement_whose_voltage_the_engine_cannot_take() {
    let d = out_dir("compare_scale");
    let mut b = Bundle::new("m", 48_000);
    let v: Vec<f64> = (0..4800).map(|k| (k as f64 * 0.01).sin()).collect();
    b.push(Quantity::Voltage, v.clone())
        .push(Quantity::Current, v.iter().map(|x| x * 0.1).collect());
    let m = d.join("m.toml");
    b.write(&m).unwrap();
    // The same recording, with the voltage scaled by 1e300 in the manifest.
    let text = std::fs::read_to_string(&m).unwrap();
    let scaled = text.replacen("scale = 1.0", "scale = 1e300", 1);
    assert_ne!(text, scaled);
    std::fs::write(&m, scaled).unwrap();
    let o = run("compare", A, &["--measurement", st(&m)]);
    assert_refused(&o, &["drive sample"]);
}

// ---- 2. Memory bounds --------------------------------------------------------------------

#[test]
fn size_setting_values_are_limited_before_anything_is_allocated() {
    let d = out_dir("sizes");
    let out = d.join("x.toml");
    let out = st(&out);
    let render = |extra: &[&str]| {
        let mut a = vec!["--out", out];
        a.extend_from_slice(extra);
        run("render", A, &a)
    };
    // 4e9 Hz × 2 s would be 8e9 samples (main asked for them before checking the rate).
    let o = render(&["--stimulus", "sine 70Hz 1V", "--sample-rate", "4000000000"]);
    assert_refused(&o, &["--sample-rate", "1000000"]);
    // 1e9 m of propagation delay would be a 4 TB delay line.
    let o = render(&["--stimulus", "sine 70Hz 1V", "--mic-distance-m", "1e9"]);
    assert_refused(&o, &["mic_distance", "20"]);
    let o = run("sweep", A, &["--points", "100000000", "--out", out]);
    assert_refused(&o, &["--points", "10000"]);
    let o = run("sweep", A, &["--rate", "1e12", "--out", out]);
    assert_refused(&o, &["--rate"]);

    // A bundle whose setup sizes a delay line of 4 TB.
    let mut b = Bundle::new("m", 48_000);
    b.push(Quantity::Voltage, vec![0.0; 16]);
    let m = d.join("m.toml");
    b.write(&m).unwrap();
    let text = std::fs::read_to_string(&m).unwrap();
    std::fs::write(
        &m,
        text.replacen(
            "[[signal]]",
            "[setup]\nmic_distance_m = 1e9\n\n[[signal]]",
            1,
        ),
    )
    .unwrap();
    let e = Bundle::read(&m).unwrap_err();
    assert_eq!(e.field, "setup.mic_distance_m", "{e}");
}

// ---- 3. Silent wrong results -------------------------------------------------------------

#[test]
fn stimuli_that_would_alias_vanish_or_clip_are_refused() {
    let d = out_dir("stimuli");
    let out = d.join("x.toml");
    for (stimulus, words) in [
        ("sine 30kHz 5V", &["Nyquist", "24000"][..]),
        ("two-tone 20Hz@8V 25kHz@4V", &["Nyquist"][..]),
        ("pink 3Vrms 30kHz..40kHz", &["Nyquist", "upper edge"][..]),
        ("sine 70Hz 1000000V", &["clips"][..]),
    ] {
        let o = run(
            "render",
            A,
            &[
                "--stimulus",
                stimulus,
                "--seconds",
                "0.1",
                "--out",
                st(&out),
            ],
        );
        assert_refused(&o, words);
        assert!(!out.exists(), "{stimulus}: nothing is written");
    }
}

#[test]
fn presets_with_unusable_values_are_refused() {
    let ambient = "ambient_c = 20.0";
    let e = preset_error(&driver_a_with(ambient, "ambient_c = 20.0\nxmax_mm = -5"));
    assert_eq!(e.field, "driver.xmax_mm", "{e}");
    let e = preset_error(&driver_a_with(ambient, "ambient_c = nan"));
    assert_eq!(e.field, "driver.ambient_c", "{e}");
    // Kms(x)/Kms(0) written with the wrong scale: the curve is 0.001 at x = 0, so the rest
    // value would become 0.78 N/m instead of 781 N/m.
    let e = preset_error(&driver_a_with(
        KMS_POLY,
        &KMS_POLY.replace("[1.0,", "[0.001,"),
    ));
    assert_eq!(e.field, "kms", "{e}");
    assert!(e.reason.contains("0.00100"), "the number is named: {e}");
    // Within 2 % of 1 is accepted (digitised curves).
    let ok = driver_a_with(KMS_POLY, &KMS_POLY.replace("[1.0,", "[0.99,"));
    Speaker::from_preset_str(&ok, "ok.toml").unwrap();
}

#[test]
fn distortion_rows_that_cannot_be_values_are_refused_and_empty_ones_counted() {
    let parse = |t: &str| DistortionCurves::parse(t, "d.csv", "88dB");
    for (text, line, column) in [
        ("freq_hz,HD2_dB\n100,nan\n", 2, "HD2_dB"),
        ("freq_hz,HD2_%\n100,0\n", 2, "HD2_%"),
        ("freq_hz,HD2_%\n100,-1\n", 2, "HD2_%"),
        ("freq_hz,HD2_dB\n0,-40\n", 2, "freq_hz"),
        ("freq_hz,HD2_dB\n100,-40\n-50,-40\n", 3, "freq_hz"),
        ("freq_hz,curve,value,unit\n100,HD2,inf,dB\n", 2, "value"),
    ] {
        match parse(text) {
            Err(DistortionCsvError::OutOfRange {
                line: l, column: c, ..
            }) => assert_eq!((l, c.as_str()), (line, column), "{text}"),
            other => panic!("{text}: {other:?}"),
        }
    }
    let c = parse("freq_hz,HD2_dB,HD3_dB\n100,-40,-50\n,-41,-51\n200,,\n300,-42,\n").unwrap();
    assert_eq!(c.dropped, vec![3, 4]);
    assert!(c.dropped_summary().unwrap().contains("dropped 2 row(s)"));
}

#[test]
fn compare_says_which_distortion_levels_it_drops_for_want_of_a_voltage() {
    let d = out_dir("distortion_levels");
    let csv = d.join("hd.csv");
    std::fs::write(
        &csv,
        "freq_hz,curve,value,unit,level,voltage\n100,HD2,-40,dB,88dB,2.8\n100,HD2,-30,dB,94dB,\n",
    )
    .unwrap();
    // Only 88dB has a voltage: 94dB is dropped, and said so. (Fails after the warning when the
    // model cannot run that fast in a test; only the warning matters here.)
    let o = run(
        "compare",
        A,
        &["--distortion", st(&csv), "--level-voltage", "88dB=0.01"],
    );
    let e = stderr(&o);
    assert!(e.contains("dropped 1 point(s) of level(s) 94dB"), "{e}");
    // No level has a voltage: nothing to compare, an error.
    std::fs::write(&csv, "freq_hz,HD2_dB\n100,-40\n").unwrap();
    let o = run("compare", A, &["--distortion", st(&csv)]);
    assert_refused(&o, &["have no voltage"]);
}

// ---- 4. Errors name the input and field --------------------------------------------------

#[test]
fn errors_name_the_input_and_field_that_caused_them() {
    // A Kms coefficient that overflows in SI (times Kms(0) = 781 N/m, divided by 1 mm⁴).
    let e = preset_error(&driver_a_with(
        KMS_POLY,
        &KMS_POLY.replace("0.00012551759236715805]", "1e300]"),
    ));
    assert_eq!(e.field, "kms.poly", "{e}");
    assert!(e.reason.contains("coefficient 4"), "{e}");
    // A bad ambient temperature is the preset's, not the output bundle's.
    let d = out_dir("names");
    let preset = d.join("hot.toml");
    std::fs::write(
        &preset,
        driver_a_with("ambient_c = 20.0", "ambient_c = -300"),
    )
    .unwrap();
    let out = d.join("x.toml");
    let o = run(
        "render",
        st(&preset),
        &["--stimulus", "sine 70Hz 1V", "--out", st(&out)],
    );
    assert_refused(&o, &["hot.toml", "driver.ambient_c"]);
    assert!(!stderr(&o).contains("x.toml"), "{}", stderr(&o));
}

// ---- 5. Atomic writes --------------------------------------------------------------------

fn small_bundle(n: usize, value: f64) -> Bundle {
    let mut b = Bundle::new("b", 48_000);
    b.push(Quantity::Voltage, vec![value; n]);
    b
}

#[test]
fn a_failed_bundle_write_leaves_the_old_bundle_intact() {
    let d = out_dir("atomic");
    // The manifest path is a folder: refused, and the WAV beside it untouched.
    let m = d.join("x.toml");
    std::fs::create_dir_all(&m).unwrap();
    std::fs::write(d.join("x.wav"), b"old").unwrap();
    assert!(small_bundle(100, 1.0).write(&m).is_err());
    assert_eq!(std::fs::read(d.join("x.wav")).unwrap(), b"old");
    // A folder given with a trailing slash is refused, not written as `DIR.wav`.
    let dir = format!("{}/", d.join("out").display());
    std::fs::create_dir_all(&dir).unwrap();
    assert!(small_bundle(100, 1.0).write(&dir).is_err());
    assert!(!d.join("out.wav").exists());
    let o = run("render", A, &["--stimulus", "sine 70Hz 1V", "--out", &dir]);
    assert_refused(&o, &["--out"]);
    assert!(!d.join("out.wav").exists());
    // A write that fails midway (here: the file-size limit) keeps the older good bundle.
    #[cfg(unix)]
    {
        let good = d.join("good.toml");
        small_bundle(480, 0.25).write(&good).unwrap();
        let script = format!(
            "trap '' XFSZ; ulimit -f 64; exec '{}' render --preset presets/driver-a.toml \
             --stimulus 'sine 70Hz 1V' --seconds 1 --out '{}'",
            env!("CARGO_BIN_EXE_voicecoil"),
            good.display()
        );
        let o = Command::new("sh")
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .args(["-c", &script])
            .output()
            .unwrap();
        assert!(
            !o.status.success(),
            "a 1 s bundle does not fit in 64 blocks"
        );
        let b = Bundle::read(&good).unwrap();
        assert_eq!(b.len(), 480);
        assert_eq!(b.signal(Quantity::Voltage).unwrap()[0], 0.25);
        let litter: Vec<_> = std::fs::read_dir(&d)
            .unwrap()
            .filter_map(|e| e.ok())
            .filter(|e| e.file_name().to_string_lossy().ends_with(".tmp"))
            .collect();
        assert!(litter.is_empty(), "temporary files left: {litter:?}");
    }
}

#[test]
fn text_outputs_are_replaced_atomically() {
    let d = out_dir("atomic_text");
    let p = d.join("r.json");
    voicecoil::measurement::atomic::write(&p, "old").unwrap();
    assert_eq!(std::fs::read_to_string(&p).unwrap(), "old");
    voicecoil::measurement::atomic::write(&p, "new").unwrap();
    assert_eq!(std::fs::read_to_string(&p).unwrap(), "new");
    // A folder is refused and nothing beside it appears.
    assert!(voicecoil::measurement::atomic::write(&d, "x").is_err());
    let names: Vec<String> = std::fs::read_dir(&d)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names, vec!["r.json".to_string()]);
}
