//! Hidden-effect tests of `diagnose` (issue 4): the engine renders a driver
//! with one effect present, realistic imperfections are added (−70 dB noise
//! on current and displacement, −60 dB on pressure, a 5 kHz low-pass on
//! displacement, +0.5 % current gain), and the diagnosis starts from a model
//! that lacks the effect and has its other parameters perturbed by a few %.
//! Each test asserts that the hidden effect ranks first and that adding it
//! and fitting lowers the held-out error by at least 10 dB; the control
//! asserts no claim, the cone-mode case "outside the catalogue".

use voicecoil::diagnose::{self, DiagnoseOptions, Diagnosis, VerdictKind};
use voicecoil::engine::Output;
use voicecoil::model::{
    Creep, CreepElement, CreepForm, Curve, Effect, Enclosure, Speaker, Strengths,
};
use voicecoil::synthetic::{self, Imperfections, Part};

const FS: f64 = 48_000.0;

use synthetic::perturbed;

fn run(
    truth: &Speaker,
    truth_st: Strengths,
    start: &Speaker,
    start_st: Strengths,
    parts: &[Part],
    channels: &[Output],
    post: Option<synthetic::PostFn<'_>>,
) -> Diagnosis {
    let volts = synthetic::stimulus(parts, FS, 4000.0, 7);
    let rec = synthetic::measure(
        truth,
        truth_st,
        &volts,
        FS,
        channels,
        &Imperfections::default(),
        3,
        post,
    )
    .unwrap();
    let d = diagnose::diagnose(start, start_st, &rec, &DiagnoseOptions::default(), &|l| {
        eprintln!("{l}")
    })
    .unwrap();
    eprintln!("verdict: {}", d.verdict.text);
    for c in &d.candidates {
        eprintln!(
            "  {:28} {:6.1} dB  reduction {:5.1}  explained {:.2} ({:.1}s)",
            c.label, c.combined_db, c.reduction_db, c.explained, c.seconds
        );
    }
    d
}

/// `truth` measured with the standard parts, current and displacement; the
/// diagnosis starts from `base` perturbed, every effect on.
fn run_standard(truth: &Speaker, base: &Speaker) -> Diagnosis {
    run(
        truth,
        Strengths::all(),
        &perturbed(base),
        Strengths::all(),
        &parts(),
        &XD,
        None,
    )
}

fn assert_found(d: &Diagnosis, key: &str) {
    let best = &d.candidates[0];
    assert_eq!(best.effect_key, key, "ranked first: {}", best.label);
    assert_eq!(
        d.verdict.kind,
        VerdictKind::MissingEffect,
        "{}",
        d.verdict.text
    );
    assert_eq!(d.verdict.effect_key.as_deref(), Some(key));
    assert!(
        best.reduction_db >= 10.0,
        "held-out reduction {:.1} dB < 10 dB",
        best.reduction_db
    );
}

const XD: [Output; 2] = [Output::Current, Output::Displacement];

fn parts() -> Vec<Part> {
    synthetic::default_parts(1.0, 0.3)
}

#[test]
fn hidden_le_of_x_is_found() {
    let base = synthetic::test_driver();
    let mut truth = base.clone();
    truth.le = synthetic::hidden_le_curve();
    let d = run_standard(&truth, &base);
    assert_found(&d, "le");
}

/// Le(i): the inductance falls with current, asymmetrically (the coil's
/// field adds to or opposes the magnet's): g(i) = 1 − 0.05·i − 0.02·i² (i in A).
/// Diagnose must name it; the fitted g(i) must match within 3 % of L(0) over
/// ±80 % of the peak current (where the data hold most of the information).
#[test]
fn hidden_le_of_i_is_found_and_fitted() {
    let base = synthetic::test_driver();
    let mut truth = base.clone();
    truth.le_i = Curve::polynomial(vec![1.0, -0.05, -0.02], (-3.0, 3.0)).positive();
    let d = run_standard(&truth, &base);
    assert_found(&d, "le_i");
    let (fitted, _) = d.candidates[0].fitted.as_ref().unwrap();
    let i_peak = d.candidates[0].i_peak_a;
    for k in 0..=20 {
        let i = 0.8 * i_peak * (2.0 * k as f64 / 20.0 - 1.0);
        let (g, t) = (fitted.le_i.value(i), truth.le_i.value(i));
        assert!((g - t).abs() < 0.03, "g({i:.2} A) = {g:.4}, truth {t:.4}");
    }
}

/// Box compression: a 2 L sealed box (its air spring is about 8 × Kms) at
/// high drive; the start model treats the box air as linear.
#[test]
fn hidden_box_compression_is_found() {
    let mut base = synthetic::test_driver();
    base.enclosure = Enclosure::parse("sealed 2L").unwrap();
    let d = run(
        &base,
        Strengths::all(),
        &perturbed(&base),
        Strengths::all().with(Effect::BoxCompression, 0.0),
        &synthetic::default_parts(2.0, 0.3),
        &XD,
        None,
    );
    assert_found(&d, "box");
}

#[test]
fn hidden_kms_asymmetry_is_found() {
    let base = synthetic::test_driver();
    let mut truth = base.clone();
    truth.kms =
        Curve::polynomial(vec![1500.0, 1500.0 * 40.0, 1500.0 * 0.02e6], (-6e-3, 6e-3)).positive();
    let d = run_standard(&truth, &base);
    assert_found(&d, "kms");
}

#[test]
fn hidden_flux_modulation_is_found() {
    let base = synthetic::test_driver();
    let mut truth = base.clone();
    truth.bf = Curve::polynomial(vec![-0.3], (-6e-3, 6e-3));
    let d = run_standard(&truth, &base);
    assert_found(&d, "bf");
}

#[test]
fn hidden_creep_is_found() {
    let base = synthetic::test_driver();
    let mut truth = base.clone();
    let k = 1500.0 / 0.25;
    truth.creep = Some(Creep {
        form: CreepForm::SeriesKelvinVoigt,
        elements: vec![CreepElement {
            k_n_per_m: k,
            r_kg_per_s: k * 0.05,
        }],
    });
    let d = run_standard(&truth, &base);
    assert_found(&d, "creep");
}

#[test]
fn hidden_heating_is_found() {
    let base = synthetic::test_driver();
    let mut truth = base.clone();
    truth.thermal.alpha_per_k = 0.00393;
    truth.thermal.c_tv_j_per_k = 0.2;
    let parts = vec![
        Part::Silence(0.05),
        Part::Pink {
            v_rms: 2.0,
            seconds: 0.3,
        },
        Part::Silence(0.1),
        Part::Pink {
            v_rms: 6.0,
            seconds: 0.6,
        },
        Part::Silence(0.1),
    ];
    let d = run(
        &truth,
        Strengths::all(),
        &perturbed(&base),
        Strengths::all(),
        &parts,
        &XD,
        None,
    );
    assert_found(&d, "thermal");
}

#[test]
fn hidden_doppler_is_found_with_pressure() {
    let base = synthetic::test_driver();
    let chans = [Output::Current, Output::Displacement, Output::Pressure];
    let start_st = Strengths::all().with(Effect::Doppler, 0.0);
    let d = run(
        &base,
        Strengths::all(),
        &perturbed(&base),
        start_st,
        &parts(),
        &chans,
        None,
    );
    assert_found(&d, "doppler");
}

#[test]
fn control_with_nothing_hidden_claims_nothing() {
    let base = synthetic::test_driver();
    let d = run_standard(&base, &base);
    assert_eq!(
        d.verdict.kind,
        VerdictKind::ModelRight,
        "{}",
        d.verdict.text
    );
    assert!(d.verdict.effect_key.is_none());
}

/// A cone mode: a series R-L-C branch across the terminals (a second,
/// electrically coupled resonance at 1.2 kHz, Q = 5) adds current the
/// lumped model cannot produce. Nothing in the catalogue explains it.
#[test]
fn cone_mode_is_outside_the_catalogue() {
    let base = synthetic::test_driver();
    let volts = synthetic::stimulus(&parts(), FS, 4000.0, 7);
    let branch = move |c: Output, d: &mut Vec<f64>| {
        if c != Output::Current {
            return;
        }
        // Admittance of series RLC: (1/R)·(s·w0/Q)/(s² + s·w0/Q + w0²), bilinear transform.
        let (f0, q, r) = (1200.0, 5.0, 60.0);
        let k = (std::f64::consts::PI * f0 / FS).tan();
        let norm = 1.0 / (1.0 + k / q + k * k);
        let (b0, b2) = (k / q * norm / r, -k / q * norm / r);
        let (a1, a2) = (2.0 * (k * k - 1.0) * norm, (1.0 - k / q + k * k) * norm);
        let (mut x1, mut x2, mut y1, mut y2) = (0.0, 0.0, 0.0, 0.0);
        for (i, v) in d.iter_mut().enumerate() {
            let x0 = volts[i];
            let y0 = b0 * x0 + b2 * x2 - a1 * y1 - a2 * y2;
            x2 = x1;
            x1 = x0;
            y2 = y1;
            y1 = y0;
            *v += y0;
        }
    };
    let d = run(
        &base,
        Strengths::all(),
        &perturbed(&base),
        Strengths::all(),
        &parts(),
        &XD,
        Some(&branch),
    );
    assert_eq!(
        d.verdict.kind,
        VerdictKind::OutsideCatalogue,
        "{}",
        d.verdict.text
    );
    let loc = d.verdict.residual.as_ref().expect("a residual location");
    assert_eq!(loc.channel, "current");
    // The residual must be located near the mode (1.2 kHz ± one third-octave band).
    assert!(
        loc.bands
            .iter()
            .any(|(f, _)| (*f / 1200.0).log2().abs() < 0.4),
        "{:?}",
        loc.bands
    );
}
