//! Malformed inputs give named errors through `voicecoil fit` / `compare` /
//! `diagnose` (issue 4): missing voltage, wrong rate, NaN, unknown unit,
//! missing file, short channel, no response signal, unknown effect, bad
//! distortion CSV. Each asserts the message names the file and the field.

use std::path::{Path, PathBuf};
use std::process::Command;
use voicecoil::measurement::{Bundle, Quantity};

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!(
        "voicecoil-fit-inputs-{}-{name}",
        std::process::id()
    ));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn good_bundle(d: &Path) -> PathBuf {
    let mut b = Bundle::new("t", 8000);
    let v: Vec<f64> = (0..800).map(|i| (i as f64 * 0.05).sin()).collect();
    b.push(Quantity::Voltage, v.clone());
    b.push(Quantity::Current, v.iter().map(|x| x * 0.1).collect());
    let m = d.join("good.toml");
    b.write(&m).unwrap();
    m
}

fn run(args: &[&str]) -> (bool, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_voicecoil"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stderr).to_string(),
    )
}

fn preset() -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("presets/driver-a.toml")
        .display()
        .to_string()
}

fn expect_error(manifest: &Path, words: &[&str]) {
    let m = manifest.display().to_string();
    for cmd in ["compare", "diagnose"] {
        let (ok, err) = run(&[cmd, "--model", &preset(), "--measurement", &m]);
        assert!(!ok, "{cmd} accepted {m}");
        assert!(
            err.contains(&m) || err.contains(manifest.file_name().unwrap().to_str().unwrap()),
            "{cmd}: file not named: {err}"
        );
        for w in words {
            assert!(err.contains(w), "{cmd}: `{w}` not in: {err}");
        }
    }
    let out = manifest.with_extension("fitted.toml").display().to_string();
    let (ok, err) = run(&[
        "fit",
        "--model",
        &preset(),
        "--measurement",
        &m,
        "--out",
        &out,
    ]);
    assert!(!ok && words.iter().all(|w| err.contains(w)), "fit: {err}");
}

fn variant(d: &Path, name: &str, edit: impl Fn(String) -> String) -> PathBuf {
    let text = std::fs::read_to_string(d.join("good.toml")).unwrap();
    let p = d.join(name);
    std::fs::write(&p, edit(text)).unwrap();
    p
}

#[test]
fn malformed_bundles_are_refused_with_named_fields() {
    let d = dir("bundles");
    let good = good_bundle(&d);
    // Missing voltage: drop the first [[signal]] block.
    let no_v = variant(&d, "no_voltage.toml", |t| {
        let first = t.find("[[signal]]").unwrap();
        let second = t[first + 1..].find("[[signal]]").unwrap() + first + 1;
        format!("{}{}", &t[..first], &t[second..])
    });
    expect_error(&no_v, &["voltage"]);
    let rate = variant(&d, "rate.toml", |t| {
        t.replace("sample_rate = 8000", "sample_rate = 48000")
    });
    expect_error(&rate, &["sample_rate", "8000"]);
    let unit = variant(&d, "unit.toml", |t| {
        t.replacen("unit = \"A\"", "unit = \"furlong\"", 1)
    });
    expect_error(&unit, &["unit", "furlong"]);
    let missing = variant(&d, "missing.toml", |t| t.replace("good.wav", "absent.wav"));
    expect_error(&missing, &["absent.wav"]);
    // NaN: a float WAV with a NaN sample.
    let spec = hound::WavSpec {
        channels: 2,
        sample_rate: 8000,
        bits_per_sample: 32,
        sample_format: hound::SampleFormat::Float,
    };
    let mut w = hound::WavWriter::create(d.join("nan.wav"), spec).unwrap();
    for i in 0..800 {
        w.write_sample(if i == 17 { f32::NAN } else { 0.1 })
            .unwrap();
        w.write_sample(0.01f32).unwrap();
    }
    w.finalize().unwrap();
    let nan = variant(&d, "nan.toml", |t| t.replace("good.wav", "nan.wav"));
    expect_error(&nan, &["NaN"]);
    // Short channel: the current in its own, shorter file.
    let spec1 = hound::WavSpec {
        channels: 1,
        ..spec
    };
    let mut w = hound::WavWriter::create(d.join("short.wav"), spec1).unwrap();
    for _ in 0..500 {
        w.write_sample(0.01f32).unwrap();
    }
    w.finalize().unwrap();
    let short = variant(&d, "short.toml", |t| {
        let at = t.rfind("good.wav").unwrap();
        let mut s = t.clone();
        s.replace_range(at..at + 8, "short.wav");
        s.replace("channel = 1", "channel = 0")
    });
    expect_error(&short, &["500"]);
    assert!(good.exists());
}

#[test]
fn a_bundle_without_response_and_bad_options_are_named() {
    let d = dir("options");
    let mut b = Bundle::new("v-only", 8000);
    b.push(Quantity::Voltage, vec![0.1; 800]);
    let m = d.join("v.toml");
    b.write(&m).unwrap();
    let (ok, err) = run(&[
        "compare",
        "--model",
        &preset(),
        "--measurement",
        &m.display().to_string(),
    ]);
    assert!(
        !ok && err.contains("no response signal") && err.contains("v.toml"),
        "{err}"
    );
    let good = good_bundle(&d).display().to_string();
    let (ok, err) = run(&[
        "fit",
        "--model",
        &preset(),
        "--measurement",
        &good,
        "--out",
        "/dev/null",
        "--add",
        "wobble",
    ]);
    assert!(
        !ok && err.contains("--add") && err.contains("wobble"),
        "{err}"
    );
    let csv = d.join("bad.csv");
    std::fs::write(&csv, "freq_hz,HD2_dB\n100,loud\n").unwrap();
    let (ok, err) = run(&[
        "compare",
        "--model",
        &preset(),
        "--distortion",
        &csv.display().to_string(),
    ]);
    assert!(
        !ok && err.contains("bad.csv:2") && err.contains("HD2_dB"),
        "{err}"
    );
}

/// Data that cannot identify a model gets a named refusal from fit and diagnose, never a
/// preset or a verdict (issue 11 item 7, issue 13 class 6): 0.05 s, one sample, zero voltage,
/// an all-zero response, a response that is only noise.
#[test]
fn degenerate_data_is_refused_by_fit_and_diagnose_with_the_reason() {
    use voicecoil::diagnose::{self, DiagnoseOptions};
    use voicecoil::fit::{self, FitOptions, FitPlan};
    use voicecoil::measurement::recording::Mask;
    use voicecoil::model::Strengths;
    use voicecoil::synthetic::{self, Gauss, Imperfections};
    let truth = synthetic::test_driver();
    let good = synthetic::standard_recording(
        &truth,
        Strengths::all(),
        0.3,
        1,
        &Imperfections::default(),
        3,
    )
    .unwrap();
    let mut cases = Vec::new();
    cases.push(("0.05 s", good.prefix(2400), "at least 0.25 s"));
    cases.push(("one sample", good.prefix(1), "at least 0.25 s"));
    let mut zero_u = good.clone();
    zero_u.voltage.iter_mut().for_each(|v| *v = 0.0);
    cases.push(("zero voltage", zero_u, "voltage is zero"));
    let mut zero_i = good.clone();
    zero_i.channels[0].1.iter_mut().for_each(|v| *v = 0.0);
    cases.push(("all-zero current", zero_i, "current is zero"));
    let mut noise = good.clone();
    let mut g = Gauss::new(5);
    noise.channels[1]
        .1
        .iter_mut()
        .for_each(|v| *v = 1e-4 * g.sample());
    cases.push(("displacement only noise", noise, "above its noise"));
    for (what, rec, words) in cases {
        let st = Strengths::all();
        let e = fit::fit_staged(
            &truth,
            st,
            &rec,
            &Mask::all(rec.len(), 0),
            &FitPlan::Linear,
            &FitOptions::default(),
            &|_, _| {},
        )
        .err()
        .unwrap_or_else(|| panic!("fit accepted {what}"));
        assert!(e.to_string().contains(words), "fit, {what}: {e}");
        let e = diagnose::diagnose(&truth, st, &rec, &DiagnoseOptions::default(), &|_| {})
            .err()
            .unwrap_or_else(|| panic!("diagnose accepted {what}"));
        assert!(e.to_string().contains(words), "diagnose, {what}: {e}");
    }
}

/// A fitted preset loads back as the same model (issue 11): the writer is lossless (each
/// curve in its own family: an 8th-order polynomial with its range, a table's knots, Le(i),
/// parallel Maxwell creep, the switched-off effects) and refuses a non-finite number by the
/// name of its field instead of writing it. Independent argument: the reloaded model must
/// give the same value at every x as the one written, and render bit for bit the same.
#[test]
fn a_fitted_preset_loads_back_as_the_same_model_and_nan_is_refused() {
    use voicecoil::fit::preset_out::preset_toml;
    use voicecoil::model::{Creep, CreepElement, CreepForm, Curve, Effect, Speaker, Strengths};
    let mut s = voicecoil::synthetic::test_driver();
    s.bl = Curve::polynomial(
        vec![
            7.43, 413.0, -1.01e5, -5.4e6, 8.7e8, 2.2e10, -4.8e12, -1.35e13, 1.2e16,
        ],
        (-8.1e-3, 8.2e-3),
    )
    .positive();
    s.kms = Curve::table(
        vec![-6e-3, -3e-3, 0.0, 2e-3, 6e-3],
        vec![2100.0, 1600.0, 1500.0, 1580.0, 2300.0],
    )
    .positive();
    s.le_i = Curve::table(vec![-3.0, 0.0, 3.0], vec![1.1, 1.0, 0.85]).positive();
    s.creep = Some(Creep {
        form: CreepForm::ParallelMaxwell,
        elements: vec![
            CreepElement {
                k_n_per_m: 45.0,
                r_kg_per_s: 45.0 * 0.005,
            },
            CreepElement {
                k_n_per_m: 30.0,
                r_kg_per_s: 30.0 * 0.5,
            },
        ],
    });
    let st = Strengths::all().with(Effect::Doppler, 0.0);
    let text = preset_toml(&s, &st, "round trip").unwrap();
    let (back, back_st) = Speaker::from_preset_str_with_strengths(&text, "fitted.toml").unwrap();
    assert_eq!(back_st, st, "{text}");
    for k in 0..=40 {
        let x = -9e-3 + 18e-3 * k as f64 / 40.0;
        for (a, b) in [(&s.bl, &back.bl), (&s.kms, &back.kms)] {
            let (va, vb) = (a.value(x), b.value(x));
            assert!((va - vb).abs() <= 1e-12 * va.abs(), "x {x}: {va} vs {vb}");
        }
    }
    for i in [-2.5, -1.0, 0.0, 0.7, 2.9] {
        assert!((s.le_i.value(i) - back.le_i.value(i)).abs() < 1e-12);
    }
    let volts: Vec<f32> = (0..4800).map(|n| 8.0 * (n as f32 * 0.01).sin()).collect();
    let cfg = voicecoil::engine::ProcessorConfig::new(48_000.0);
    let a = voicecoil::engine::render_offline(&s, &cfg, st, &volts).unwrap();
    let b = voicecoil::engine::render_offline(&back, &cfg, back_st, &volts).unwrap();
    assert!(a
        .iter()
        .zip(&b)
        .all(|(p, q)| p.displacement == q.displacement && p.current == q.current));
    // A NaN anywhere is refused by name.
    let mut bad = s.clone();
    bad.xmax_m = Some(f64::NAN);
    let e = preset_toml(&bad, &st, "nan").unwrap_err().to_string();
    assert!(e.contains("driver.xmax_mm"), "{e}");
    let mut bad = s.clone();
    bad.bl = Curve::polynomial(vec![7.0, f64::NAN], (-1e-3, 1e-3)).positive();
    let e = preset_toml(&bad, &st, "nan").unwrap_err().to_string();
    assert!(e.contains("`bl`"), "{e}");
}

/// Cheap multiple starts (issue 11 item 1): from a prior whose Kms is 25 % stiff, the start
/// that scores best on the small-signal prefix is the one that divides Kms by the spread,
/// which is the truth. Independent argument: the recording was rendered from the truth, so
/// of the seven starts the truth has the lowest cost; a scorer that mixed up the starts or
/// their signs would pick another.
#[test]
fn the_linear_stage_starts_from_the_best_of_the_cheap_starts() {
    use voicecoil::engine::Oversampling;
    use voicecoil::fit::params::ParamMap;
    use voicecoil::fit::{self, FitOptions, START_SPREAD};
    use voicecoil::measurement::recording::Mask;
    use voicecoil::model::Strengths;
    use voicecoil::synthetic::{self, Imperfections};
    let truth = synthetic::test_driver();
    let st = Strengths::all();
    let rec =
        synthetic::standard_recording(&truth, st, 0.3, 1, &Imperfections::default(), 3).unwrap();
    let mut prior = truth.clone();
    prior.kms = prior.kms.scaled(START_SPREAD);
    let cfg =
        voicecoil::engine::ProcessorConfig::for_measurement(rec.sample_rate_hz, Oversampling::Auto);
    let (range, i_peak) = fit::covered_range(&prior, st, &rec, &cfg).unwrap();
    let mut map = ParamMap::new(prior.clone(), st, range, i_peak);
    map.extend(fit::linear_params(&prior, &rec));
    let all = Mask::all(rec.len(), 0);
    let small = fit::small_signal_mask(&rec, &all).expect("a multi-level recording");
    let best = fit::best_linear_start(&map, &rec, &small, cfg, &FitOptions::default());
    let (got, want) = (best.kms.rest(), truth.kms.rest());
    assert!(
        (got / want - 1.0).abs() < 1e-9,
        "Kms(0) of the chosen start {got} N/m, truth {want} N/m (prior {})",
        prior.kms.rest()
    );
    assert_eq!(best.mms_kg, prior.mms_kg, "only Kms moves");
}

#[test]
fn a_trial_that_needs_a_far_higher_rate_is_a_bad_step_not_a_render() {
    // An optimiser step to a Bl(x) that rises steeply towards the ends of the range (its
    // second Chebyshev coefficient 30× the rest value) makes the model stiff:
    // `Oversampling::Auto` would render it at 16× (at 10⁴, 256×: minutes for a diagnosis). The objective scores it as a bad step instead: the
    // same residual as an unphysical model.
    use voicecoil::engine::{Oversampling, ProcessorConfig};
    use voicecoil::fit::objective::{required_factor, Objective, MAX_TRIAL_FACTOR_GROWTH};
    use voicecoil::fit::params::{CurveId, Param, ParamMap};
    use voicecoil::fit::{self, FitOptions};
    use voicecoil::lm::Residuals;
    use voicecoil::measurement::recording::Mask;
    use voicecoil::model::Strengths;
    use voicecoil::synthetic::{self, Imperfections};
    let truth = synthetic::test_driver();
    let st = Strengths::all();
    let rec =
        synthetic::standard_recording(&truth, st, 0.1, 1, &Imperfections::default(), 5).unwrap();
    let cfg = ProcessorConfig::for_measurement(rec.sample_rate_hz, Oversampling::Auto);
    let (range, i_peak) = fit::covered_range(&truth, st, &rec, &cfg).unwrap();
    let mut map = ParamMap::new(truth.clone(), st, range, i_peak);
    map.extend([Param::Shape(CurveId::Bl, 2), Param::Shape(CurveId::Bl, 1)]);
    let mask = Mask::all(rec.len(), 0);
    let obj = Objective::new(&map, &rec, &mask, cfg, &FitOptions::default());
    let at_start = obj.residuals(&[0.0, 0.0]).unwrap();
    // The stiff trial needs far more than the allowed growth of the start's internal rate.
    let start_factor = required_factor(&rec.speaker_at_setup(&truth), &cfg).unwrap();
    let wild_v = [30.0, 0.0];
    let stiff = map.speaker(&wild_v);
    let needed = required_factor(&rec.speaker_at_setup(&stiff), &cfg).unwrap();
    assert!(
        needed > MAX_TRIAL_FACTOR_GROWTH * start_factor,
        "the stiff trial needs {needed}×, the start {start_factor}×: no test"
    );
    let wild = obj.residuals(&wild_v).unwrap();
    // A Bl(x) that falls below 5 % of its rest value: unphysical, the objective's bad step.
    let unphysical = obj.residuals(&[0.0, 50.0]).unwrap();
    let n = wild.len() - 1; // the last residual is the curve penalty
    assert!(wild[..n] == unphysical[..n], "the wild trial was rendered");
    assert!(wild[..n] != at_start[..n]);
}
