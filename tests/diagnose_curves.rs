//! Diagnosis from distortion curves (issue 14) on engine-made curves: a "true" driver with
//! one hidden effect renders HD2…HD5 at three levels and seven frequencies (0.3 dB of
//! Gaussian "measurement" noise); the diagnosis starts from the driver without it.
//! Asserted: the hidden effect is named, and the held-out median |error| of the worst
//! (component, band) group falls by at least 6 dB; a level-independent floor added to HD3
//! above 500 Hz is reported as outside the lumped model (and no effect is claimed); the
//! control (the model is the truth) claims nothing. Short steady-state blocks at 1×
//! oversampling keep each case to a few seconds of CPU.

use voicecoil::compare::distortion::SteadyPlan;
use voicecoil::diagnose::curves::data::{CurveSet, FrequencyGrid, TestKind};
use voicecoil::diagnose::curves::score::floored_db;
use voicecoil::diagnose::curves::{
    diagnose_curves, fit_curves, synthetic_set, CurveDiagnosis, CurveOptions, CurveVerdictKind,
};
use voicecoil::engine::Oversampling;
use voicecoil::model::{Curve, Speaker, Strengths};
use voicecoil::synthetic::test_driver;

const FS: f64 = 48_000.0;

fn plan() -> SteadyPlan {
    SteadyPlan {
        settle_s: 0.1,
        block_low_s: 0.2,
        block_high_s: 0.1,
        block_two_tone_s: 0.1,
        ramp_s: 0.03,
        oversampling: Oversampling::Factor(1),
    }
}

fn opts() -> CurveOptions {
    CurveOptions {
        plan: plan(),
        max_evaluations: 12,
        ..CurveOptions::default()
    }
}

/// 40 Hz … 2.56 kHz, one point per octave: 40, 160, 640, 2560 Hz train; 80, 320, 1280 held out.
const GRID: FrequencyGrid = FrequencyGrid {
    f_lo_hz: 40.0,
    f_hi_hz: 2560.0,
    per_octave: 1.0,
};

fn curves_of(truth: &Speaker, seed: u64) -> CurveSet {
    synthetic_set(
        truth,
        Strengths::all(),
        TestKind::Harmonic,
        &[("1V", 1.0), ("2V", 2.0), ("3.5V", 3.5)],
        GRID,
        &plan(),
        FS,
        0.3,
        seed,
        "synthetic_hd.csv",
    )
    .unwrap()
}

fn run(truth: &Speaker, seed: u64) -> CurveDiagnosis {
    let set = curves_of(truth, seed);
    let d = diagnose_curves(&test_driver(), Strengths::all(), &[set], &opts(), &|l| {
        println!("{l}")
    })
    .unwrap();
    print!("{}", voicecoil::diagnose::curves::report::text(&d, false));
    d
}

fn assert_named(d: &CurveDiagnosis, key: &str) {
    assert_eq!(
        d.verdict.kind,
        CurveVerdictKind::MissingEffect,
        "{}",
        d.verdict.text
    );
    assert_eq!(
        d.verdict.effect_key.as_deref(),
        Some(key),
        "{}",
        d.verdict.text
    );
    let (_, c, b, before, after) = d.worst_group.unwrap();
    assert!(
        before - after >= 6.0,
        "worst group {c} {b}: held-out median |error| {before:.1} → {after:.1} dB"
    );
}

#[test]
fn hidden_le_of_current_is_named() {
    let mut truth = test_driver();
    // L(i)/L(0) = 1 − 0.02·i − 0.15·i² (i in A): 0.83 at 1 A.
    truth.le_i = Curve::polynomial(vec![1.0, -0.02, -0.15], (-1.2, 1.2)).positive();
    let d = run(&truth, 1);
    assert_named(&d, "le_i");
}

#[test]
fn hidden_flux_modulation_is_named() {
    let mut truth = test_driver();
    truth.bf = Curve::polynomial(vec![0.3], (-6e-3, 6e-3));
    let d = run(&truth, 2);
    assert_named(&d, "bf");
}

#[test]
fn hidden_richer_stiffness_is_named() {
    let mut truth = test_driver();
    let k0 = truth.kms.rest();
    // The model's Kms(x) = K0·(1 + 0.02·x²) (x in mm); the truth adds 0.004·x⁴ (+32 % at 3 mm).
    truth.kms = Curve::polynomial(
        vec![k0, 0.0, k0 * 0.02e6, 0.0, k0 * 0.004e12],
        (-6e-3, 6e-3),
    )
    .positive();
    let d = run(&truth, 3);
    assert_named(&d, "kms");
}

#[test]
fn a_level_independent_floor_is_outside_the_lumped_model_and_the_control_claims_nothing() {
    let truth = test_driver();
    // Control: the model is the truth.
    let d = run(&truth, 4);
    assert_eq!(
        d.verdict.kind,
        CurveVerdictKind::ModelRight,
        "{}",
        d.verdict.text
    );
    assert!(d.verdict.effect_key.is_none());
    assert!(d.candidates.iter().all(|c| !c.significant));
    assert!(d.slope_before.iter().all(|s| !s.outside));
    // A floor at −60 dB re the fundamental on HD3 above 500 Hz, at every level.
    let mut set = curves_of(&truth, 5);
    for p in set.curves.points.iter_mut() {
        if p.component == "HD3" && p.freq_hz > 500.0 {
            p.value_db = floored_db(p.value_db, -60.0);
        }
    }
    let d = diagnose_curves(&truth, Strengths::all(), &[set], &opts(), &|_| {}).unwrap();
    print!("{}", voicecoil::diagnose::curves::report::text(&d, false));
    assert!(d.verdict.effect_key.is_none(), "{}", d.verdict.text);
    assert_eq!(
        d.verdict.kind,
        CurveVerdictKind::OutsideLumpedModel,
        "{}",
        d.verdict.text
    );
    let outside: Vec<_> = d.slope_before.iter().filter(|s| s.outside).collect();
    assert_eq!(outside.len(), 1, "{outside:?}");
    let s = outside[0];
    assert_eq!((s.component, s.band), ("HD3", 2));
    assert!(s.excess_slope_db_per_db.abs() < 0.3, "{s:?}");
    assert!((s.excess_level_db + 60.0).abs() < 2.0, "{s:?}");
}

#[test]
fn fit_from_curves_writes_a_preset_that_renders_the_hidden_effect() {
    let mut truth = test_driver();
    truth.bf = Curve::polynomial(vec![0.3], (-6e-3, 6e-3));
    let set = curves_of(&truth, 6);
    let f = fit_curves(&test_driver(), Strengths::all(), &[set], &opts(), &|_| {}).unwrap();
    assert!(
        f.changed.iter().any(|c| c.contains("flux")),
        "{:?}",
        f.changed
    );
    assert!(
        f.after.rms_db < f.before.rms_db - 6.0,
        "{:?} → {:?}",
        f.before,
        f.after
    );
    let text =
        voicecoil::fit::preset_out::preset_toml(&f.fitted.speaker, &f.fitted.strengths, "test")
            .unwrap();
    let back = Speaker::from_preset_str(&text, "fitted.toml").unwrap();
    // The fitted flux modulation is the hidden one at rest (0.3 N/A²) within 15 %.
    let bf0 = back.bf.value(0.0);
    assert!((bf0 - 0.3).abs() < 0.045, "bf(0) = {bf0}");
    let frames = voicecoil::engine::render_offline(
        &back,
        &voicecoil::engine::ProcessorConfig::new(FS),
        f.fitted.strengths,
        &vec![0.5f32; 480],
    )
    .unwrap();
    assert_eq!(frames.len(), 480);
}

#[test]
fn the_command_line_refuses_a_test_signal_that_contradicts_the_csv() {
    let dir = std::env::temp_dir().join(format!("vc-curves-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let csv = dir.join("imd_bass30Hz_88dB.csv");
    std::fs::write(
        &csv,
        "# two_tone_ratio = 4\nfreq_hz,curve,value,unit,level,voltage_v_rms\n300,Ld2,-40,dB,88dB,2.8\n",
    )
    .unwrap();
    let preset = dir.join("m.toml");
    std::fs::write(&preset, voicecoil::synthetic::TEST_DRIVER_TOML).unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_voicecoil"))
        .args(["diagnose", "--model"])
        .arg(&preset)
        .arg("--distortion")
        .arg(&csv)
        .args(["--two-tone-ratio", "1"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        err.contains("imd_bass30Hz_88dB.csv") && err.contains("two_tone_ratio"),
        "{err}"
    );
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_voicecoil"))
        .args(["diagnose", "--model"])
        .arg(&preset)
        .arg("--distortion")
        .arg(&csv)
        .args(["--level-voltage-is", "peak"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("--level-voltage-is"),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).ok();
}
