//! Fit round trips on noise-free synthetic data: the engine renders a known
//! driver, the fitter starts from a perturbed copy and must recover the
//! linear parameters within 1 % and the Bl(x), Kms(x) curves within 2 % over
//! the covered excursion range (issue 4).

use voicecoil::engine::Output;
use voicecoil::fit::{self, FitOptions, FitPlan};
use voicecoil::measurement::recording::Mask;
use voicecoil::model::{Curve, Strengths};
use voicecoil::synthetic::{self, Imperfections};

#[test]
fn linear_and_curves_are_recovered_from_noise_free_data() {
    let truth = synthetic::test_driver();
    let rec =
        synthetic::standard_recording(&truth, Strengths::all(), 0.35, 1, &Imperfections::none(), 1)
            .unwrap();
    let mut start = synthetic::perturbed(&truth);
    // Bl's shape is off too (−0.7 %/mm² instead of −1 %/mm²).
    start.bl =
        Curve::polynomial(vec![6.0 * 0.97, 0.0, -0.007 * 6.0 * 1e6], (-6e-3, 6e-3)).positive();
    let mask = Mask::all(rec.len(), 0);
    let t = std::time::Instant::now();
    let out = fit::fit_staged(
        &start,
        Strengths::all(),
        &rec,
        &mask,
        &FitPlan::All,
        &FitOptions {
            max_evaluations: 80,
            estimate_gain: false,
            estimate_delay: false,
            ..Default::default()
        },
        &|_, _| {},
    )
    .unwrap();
    for s in &out.stages {
        eprintln!(
            "{} {:?} -> {:?} ({} evals, {:.1}s) {}",
            s.stage, s.before, s.after, s.evaluations, s.seconds, s.termination
        );
    }
    eprintln!("total {:.1}s", t.elapsed().as_secs_f64());
    let f = &out.speaker;
    eprintln!(
        "re {} {} mms {} {} bl0 {} {} kms0 {} {}",
        f.re_ohm,
        truth.re_ohm,
        f.mms_kg,
        truth.mms_kg,
        f.bl.rest(),
        truth.bl.rest(),
        f.kms.rest(),
        truth.kms.rest()
    );
    eprintln!("{:?}", out.stages[1].params);
    let rel = |a: f64, b: f64| (a / b - 1.0).abs();
    assert!(rel(f.re_ohm, truth.re_ohm) < 0.01, "Re {}", f.re_ohm);
    assert!(rel(f.mms_kg, truth.mms_kg) < 0.01, "Mms {}", f.mms_kg);
    assert!(
        rel(f.rms_kg_per_s, truth.rms_kg_per_s) < 0.01,
        "Rms {}",
        f.rms_kg_per_s
    );
    assert!(
        rel(f.le.rest(), truth.le.rest()) < 0.01,
        "Le {}",
        f.le.rest()
    );
    let x_max = rec
        .channel(Output::Displacement)
        .unwrap()
        .iter()
        .fold(0.0f64, |a, v| a.max(v.abs()));
    for i in 0..=20 {
        let x = -x_max + 2.0 * x_max * i as f64 / 20.0;
        assert!(
            rel(f.bl.value(x), truth.bl.value(x)) < 0.02,
            "Bl({x}) {} vs {}",
            f.bl.value(x),
            truth.bl.value(x)
        );
        assert!(
            rel(f.kms.value(x), truth.kms.value(x)) < 0.02,
            "Kms({x}) {} vs {}",
            f.kms.value(x),
            truth.kms.value(x)
        );
    }
}
