//! The independent solver's own models, loaded from their JSON, reproduce its recordings:
//! each `truth.json` of `shared/data/hidden/` (Le(x), Kms asymmetry, parallel Maxwell creep,
//! Doppler with pressure, the control) simulated by voicecoil's engine with the measured
//! voltage must land on the measurement's noise floor (−70 dB on current and displacement,
//! −60 dB on pressure) once the stated +0.5 % shunt gain is taken out, and the compare's
//! bounded current gain must find that 0.5 %. A wrong schema reading (a polynomial in mm, a
//! switched-off curve not at its rest value, creep branches in series instead of in
//! parallel, Doppler off) misses the floor by tens of dB: `effect_size_dB` in each
//! `truth.json` is −30 to −60 dB. The friction case (P6) is refused: friction is not in the
//! model.

mod common;

use voicecoil::compare::run::compare_recording;
use voicecoil::compare::CompareOptions;
use voicecoil::engine::Oversampling;
use voicecoil::measurement::recording::Recording;
use voicecoil::measurement::Bundle;
use voicecoil::model::Speaker;

fn recording(case: &str) -> Recording {
    let dir = common::shared_dir().join("data/hidden").join(case);
    let manifest = dir.join("measurement").join(format!("{case}.toml"));
    let bundle = Bundle::read(&manifest).unwrap_or_else(|e| panic!("{e}"));
    Recording::from_bundle(&bundle, &manifest.display().to_string()).unwrap()
}

fn truth_lands_on_the_noise_floor(case: &str) {
    let dir = common::shared_dir().join("data/hidden").join(case);
    let (truth, st) =
        Speaker::from_model_json_file(&dir.join("truth.json")).unwrap_or_else(|e| panic!("{e}"));
    let rec = recording(case);
    let r = compare_recording(
        &truth,
        st,
        &rec,
        &CompareOptions::default(),
        Oversampling::Auto,
    )
    .unwrap();
    for c in &r.channels {
        let floor = c.noise_floor_db.expect("the recording has silences");
        eprintln!(
            "{case} {}: error {:.1} dB (raw {:.1} dB), floor {floor:.1} dB, gain {:.4}",
            c.quantity, c.error_db, c.error_raw_db, c.nuisance.gain
        );
        assert!(
            c.error_db < floor + 1.0,
            "{case} {}: {:.1} dB against a floor of {floor:.1} dB",
            c.quantity,
            c.error_db
        );
        if c.quantity == "current" {
            assert!(
                (c.nuisance.gain - 1.005).abs() < 1e-3,
                "{case}: current gain {}",
                c.nuisance.gain
            );
        }
    }
}

#[test]
fn p1_truth_with_le_of_x() {
    truth_lands_on_the_noise_floor("P1");
}

#[test]
fn p2_truth_with_an_asymmetric_kms() {
    truth_lands_on_the_noise_floor("P2");
}

#[test]
fn p3_truth_with_parallel_maxwell_creep() {
    truth_lands_on_the_noise_floor("P3");
}

#[test]
fn p4_truth_with_doppler_in_the_pressure() {
    truth_lands_on_the_noise_floor("P4");
}

#[test]
fn p5_truth_of_the_control() {
    truth_lands_on_the_noise_floor("P5");
}

#[test]
fn p6_friction_is_refused_naming_the_switch() {
    let dir = common::shared_dir().join("data/hidden/P6");
    let e = Speaker::from_model_json_file(&dir.join("truth.json")).unwrap_err();
    assert_eq!(e.field, "switches.friction", "{e}");
    // Its start model (friction off) loads.
    assert!(Speaker::from_model_json_file(&dir.join("start_model.json")).is_ok());
}
