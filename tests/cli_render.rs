//! The `render` command as a user runs it: bundles, WAV input, listening WAVs, named errors.

use std::path::{Path, PathBuf};
use std::process::Command;
use voicecoil::measurement::{Bundle, Quantity};

fn out_dir(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn voicecoil(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_voicecoil"))
        .args(args)
        .output()
        .unwrap()
}

/// `voicecoil render --preset <preset> <args…> --out <out>`.
fn render(preset: &str, args: &[&str], out: &Path) -> std::process::Output {
    let mut all = vec!["render", "--preset", preset];
    all.extend_from_slice(args);
    all.extend_from_slice(&["--out", out.to_str().unwrap()]);
    voicecoil(&all)
}

#[test]
fn render_writes_every_predicted_signal() {
    let d = out_dir("render_bundle");
    let out = d.join("a70.toml");
    let o = render(
        "presets/driver-a.toml",
        &["--stimulus", "sine 70Hz 15V", "--seconds", "1"],
        &out,
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let b = Bundle::read(&out).unwrap();
    assert_eq!(b.sample_rate_hz, 48_000);
    assert_eq!(b.len(), 48_000);
    assert_eq!(b.quantities().count(), 6);
    let v = b.signal(Quantity::Voltage).unwrap();
    let peak = v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    assert!((peak - 15.0).abs() < 0.05, "voltage peak {peak}");
    // Driver A above fs: negative DC displacement (paper Fig. 13), here over the last 0.5 s.
    let x = b.signal(Quantity::Displacement).unwrap();
    let dc = x[24_000..].iter().sum::<f64>() / 24_000.0;
    assert!(dc < -1e-3, "DC {dc}");
    assert_eq!(b.setup.mic_distance_m, Some(1.0));
    assert!(b.note.unwrap().contains("includes the propagation delay"));
}

#[test]
fn render_reads_a_wav_mixes_channels_and_scales_by_drive_volts() {
    let d = out_dir("render_wav");
    let wav = d.join("in.wav");
    let spec = hound::WavSpec {
        channels: 2,
        sample_rate: 44_100,
        bits_per_sample: 16,
        sample_format: hound::SampleFormat::Int,
    };
    let mut w = hound::WavWriter::create(&wav, spec).unwrap();
    for k in 0..22_050 {
        let s = (0.5 * (2.0 * std::f64::consts::PI * 100.0 * k as f64 / 44_100.0).sin() * 32767.0)
            as i16;
        w.write_sample(s).unwrap();
        w.write_sample(s).unwrap();
    }
    w.finalize().unwrap();
    let out = d.join("music.toml");
    let o = render(
        "presets/driver-b.toml",
        &["--input", wav.to_str().unwrap(), "--drive-volts", "8"],
        &out,
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stderr).contains("mixed to mono"));
    let b = Bundle::read(&out).unwrap();
    assert_eq!(b.sample_rate_hz, 44_100);
    assert_eq!(b.len(), 22_050);
    let v = b.signal(Quantity::Voltage).unwrap();
    let peak = v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    assert!(
        (peak - 4.0).abs() < 0.01,
        "0.5 FS x 8 V = 4 V peak, got {peak}"
    );
}

#[test]
fn wav_only_writes_a_normalised_listening_file() {
    let d = out_dir("render_listen");
    let out = d.join("p.wav");
    let o = render(
        "presets/driver-b.toml",
        &[
            "--stimulus",
            "two-tone 20Hz@8V 1kHz@4V",
            "--seconds",
            "0.5",
            "--wav-only",
            "--signal",
            "pressure",
            "--effects",
            "bl,kms",
        ],
        &out,
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let mut r = hound::WavReader::open(&out).unwrap();
    assert_eq!(r.spec().channels, 1);
    let peak = r
        .samples::<f32>()
        .map(|s| s.unwrap().abs())
        .fold(0.0f32, f32::max);
    assert!((20.0 * peak.log10() + 1.0).abs() < 0.01, "peak {peak}");
}

#[test]
fn errors_name_the_file_and_the_field() {
    let d = out_dir("render_errors");
    let bad = d.join("bad.toml");
    let text = std::fs::read_to_string("presets/driver-b.toml")
        .unwrap()
        .replace("mms_g = 8.21", "mms_g = -8.21");
    std::fs::write(&bad, text).unwrap();
    let o = render(
        bad.to_str().unwrap(),
        &["--stimulus", "sine 50Hz 1V"],
        &d.join("x.toml"),
    );
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("bad.toml") && err.contains("driver.mms_g"),
        "{err}"
    );

    let o = render(
        "presets/driver-a.toml",
        &["--stimulus", "sine 50Hz 1V", "--effects", "bl,wobble"],
        &d.join("x.toml"),
    );
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("wobble"));

    let o = render(
        "presets/driver-a.toml",
        &["--stimulus", "sine fast 1V"],
        &d.join("x.toml"),
    );
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--stimulus"));
}

/// A bundle longer than a RIFF length can count (4 GiB: 179 s of six channels at 1 MHz) is
/// refused before anything is rendered, naming `--seconds` and the limit; one signal
/// (`--wav-only`, a quarter of the bytes) is the way out it names.
#[test]
fn a_render_beyond_the_wav_limit_is_refused_up_front() {
    let d = out_dir("render_riff_limit");
    let out = d.join("long.toml");
    let args = ["--stimulus", "sine 70Hz 1V", "--seconds", "200"];
    let mut long = args.to_vec();
    long.extend_from_slice(&["--sample-rate", "1000000"]);
    let o = render("presets/driver-a.toml", &long, &out);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(
        err.contains("--seconds") && err.contains("6-channel") && err.contains("--wav-only"),
        "{err}"
    );
    // The writer's own refusal, had the render run into it, names neither option.
    assert!(
        std::fs::read_dir(&d).unwrap().next().is_none(),
        "nothing written"
    );
}

#[test]
fn coil_shift_on_the_command_line_changes_the_dc_displacement() {
    // Driver A's rest position is 2 mm inside the Bl maximum; shifting the coil +2 mm
    // (Bl(x) -> Bl(x + 2 mm)) removes the asymmetry that drives the DC component (paper Fig. 20).
    let d = out_dir("render_shift");
    let dc = |extra: &[&str]| {
        let out = d.join(format!("s{}.toml", extra.len()));
        let mut args = vec!["--stimulus", "sine 70Hz 15V", "--seconds", "1"];
        args.extend_from_slice(extra);
        let o = render("presets/driver-a.toml", &args, &out);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let b = Bundle::read(&out).unwrap();
        let x = b.signal(Quantity::Displacement).unwrap();
        x[24_000..].iter().sum::<f64>() / 24_000.0
    };
    let original = dc(&[]);
    let shifted = dc(&["--shift-coil-mm", "2"]);
    assert!(
        shifted.abs() < 0.5 * original.abs(),
        "DC {original:.4} -> {shifted:.4}"
    );
}

#[test]
fn every_effects_option_lists_every_effect_key() {
    // The help is made from `Effect::ALL` (issue 17: `le_i` was missing from it).
    for cmd in ["render", "sweep", "compare", "fit", "diagnose"] {
        let out = voicecoil(&[cmd, "--help"]);
        assert!(out.status.success(), "{cmd} --help failed");
        let help = String::from_utf8_lossy(&out.stdout);
        let line = help
            .split("--effects")
            .nth(1)
            .unwrap_or_else(|| panic!("{cmd} has no --effects"));
        // Its own help only: up to the next option's line.
        let line: String = line
            .lines()
            .enumerate()
            .take_while(|(k, l)| *k == 0 || !l.trim_start().starts_with('-'))
            .map(|(_, l)| l)
            .collect::<Vec<_>>()
            .join(" ");
        for e in voicecoil::model::Effect::ALL {
            assert!(
                line.contains(&format!(" {}", e.key())),
                "{cmd} --effects help lacks `{}`",
                e.key()
            );
        }
    }
}

/// `render --protect` (issue 15): the bundle's excursion stays within the limit where the
/// bare render passes it twofold, the bundle has the stimulus's length (the look-ahead is
/// compensated: the protected drive is the stimulus times a smooth gain, sample for sample),
/// and a bad setting is named.
#[test]
fn render_protect_holds_the_limit_in_the_bundle_and_names_a_bad_setting() {
    let d = out_dir("render_protect");
    let peak_x = |out: &Path| {
        let b = Bundle::read(out).unwrap();
        assert_eq!(b.len(), 3 * 48_000);
        let x = b.signal(Quantity::Displacement).unwrap();
        x.iter().fold(0.0f64, |m, v| m.max(v.abs()))
    };
    let args = ["--stimulus", "pink 12Vrms 20Hz..2kHz", "--seconds", "3"];
    let bare = d.join("bare.toml");
    let o = render("presets/driver-a.toml", &args, &bare);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let prot = d.join("protected.toml");
    let mut with = args.to_vec();
    with.extend(["--protect", "x=4mm"]);
    let o = render("presets/driver-a.toml", &with, &prot);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("deepest gain reduction"));
    assert!(peak_x(&bare) > 2.0 * 4e-3, "bare peak {}", peak_x(&bare));
    assert!(
        peak_x(&prot) <= 1.02 * 4e-3,
        "protected peak {}",
        peak_x(&prot)
    );
    // The voltage lines up with the stimulus: it is the stimulus times a gain within (0, 1]
    // that moves by less than 0.002 a sample (one sample off, the ratio would jump).
    let v = |p: &Path| {
        Bundle::read(p)
            .unwrap()
            .signal(Quantity::Voltage)
            .unwrap()
            .to_vec()
    };
    let (vb, vp) = (v(&bare), v(&prot));
    let gains: Vec<f64> = (0..4800)
        .filter(|k| vb[*k].abs() > 1e-2)
        .map(|k| vp[k] / vb[k])
        .collect();
    assert!(gains.len() > 1000);
    assert!(
        gains.iter().all(|g| *g > 0.0 && *g <= 1.0 + 1e-6),
        "{gains:?}"
    );
    assert!(gains.windows(2).all(|w| (w[1] - w[0]).abs() < 2e-3));
    let mut bad = args.to_vec();
    bad.extend(["--protect", "x=4mm,lookahead=500ms"]);
    let o = render("presets/driver-a.toml", &bad, &d.join("bad.toml"));
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("--protect") && e.contains("lookahead"), "{e}");
}

/// `render --compensate` (issue 16): Driver A at 70 Hz, 15 V, whose coil drifts 3 mm inwards
/// in the bare render (the paper's Fig. 13), drifts less than a fiftieth of that compensated
/// (everything but Doppler, so the displacement is the measure); the bundle keeps the
/// stimulus's length (the latency is removed); `--compensate-model` takes another preset; a
/// bad effect or amplifier setting is named.
#[test]
fn render_compensate_removes_the_dc_drift_and_names_a_bad_setting() {
    let d = out_dir("render_compensate");
    let mean_x_tail = |out: &Path| {
        let b = Bundle::read(out).unwrap();
        assert_eq!(b.len(), 2 * 48_000);
        let x = b.signal(Quantity::Displacement).unwrap();
        let tail = &x[x.len() - 48_000..];
        tail.iter().sum::<f64>() / tail.len() as f64
    };
    let args = ["--stimulus", "sine 70Hz 15V", "--seconds", "2"];
    let bare = d.join("bare.toml");
    let o = render("presets/driver-a.toml", &args, &bare);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let comp = d.join("compensated.toml");
    let mut with = args.to_vec();
    with.extend([
        "--compensate",
        "bl,kms,le,l2,r2,bf,reluctance,thermal,le_i",
        "--compensate-model",
        "presets/driver-a.toml",
    ]);
    let o = render("presets/driver-a.toml", &with, &comp);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("compensation:"));
    let (dc_bare, dc_comp) = (mean_x_tail(&bare), mean_x_tail(&comp));
    assert!(dc_bare < -2.5e-3, "bare DC {dc_bare}");
    assert!(
        dc_comp.abs() < dc_bare.abs() / 50.0,
        "compensated DC {dc_comp}"
    );
    for (flag, value, field) in [
        ("--compensate", "bl,warp", "warp"),
        ("--amplifier", "40W", "40W"),
    ] {
        let mut bad = args.to_vec();
        if flag == "--amplifier" {
            bad.push("--compensate");
        }
        bad.extend([flag, value]);
        let o = render("presets/driver-a.toml", &bad, &d.join("bad.toml"));
        assert!(!o.status.success());
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(e.contains(flag) && e.contains(field), "{e}");
    }
}
