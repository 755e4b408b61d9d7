//! Trust on data voicecoil did not make (issue 11): the six recordings of
//! `shared/data/hidden/`, made by an independent solver (LSODA) from true models, measured
//! with a 0.5 % shunt gain error, −70 dB sensor noise and a 5 kHz laser band limit, each
//! starting from the prior a user would have (`start_model.json`: the hidden effect off and
//! **every** parameter a few percent off, each polynomial coefficient of Bl(x), Kms(x),
//! Le(x) included). The right answers are the ones `truth.json` states:
//!
//! - P1 Le(x), P2 Kms(x) asymmetry, P3 creep (three parallel Maxwell branches), P4 Doppler
//!   (it lives in the pressure): that effect ranked first, its held-out fall ≥ 10 dB where
//!   the base stands above its noise floor, and the loop (`diagnose::iterate`) ending
//!   "model is already right";
//! - P5, the control: "model is already right" at once, no effect claimed;
//! - P6, suspension friction (not in the catalogue): "outside the catalogue", no false
//!   attribution, the residual below 200 Hz and worst at the lowest level.
//!
//! Nothing here was made by voicecoil's engine, and no expected number comes from it.

mod common;

use voicecoil::diagnose::iterate::{iterate, Iteration};
use voicecoil::diagnose::{DiagnoseOptions, VerdictKind};
use voicecoil::measurement::recording::Recording;
use voicecoil::measurement::Bundle;
use voicecoil::model::Speaker;

fn case(name: &str) -> (Speaker, voicecoil::model::Strengths, Recording) {
    let dir = common::shared_dir().join("data/hidden").join(name);
    let manifest = dir.join("measurement").join(format!("{name}.toml"));
    let bundle = Bundle::read(&manifest).unwrap_or_else(|e| panic!("{e}"));
    let rec = Recording::from_bundle(&bundle, &manifest.display().to_string()).unwrap();
    let (m, st) = Speaker::from_model_json_file(&dir.join("start_model.json"))
        .unwrap_or_else(|e| panic!("{e}"));
    (m, st, rec)
}

fn run(name: &str) -> Iteration {
    let (m, st, rec) = case(name);
    let it = iterate(&m, st, &rec, &DiagnoseOptions::default(), 3, &|l| {
        eprintln!("{name}: {l}")
    })
    .unwrap();
    for (k, d) in it.diagnoses.iter().enumerate() {
        eprintln!("{name} diagnosis {}: {}", k + 1, d.verdict.text);
        for c in &d.candidates {
            eprintln!(
                "  {:28} {:6.1} dB  reduction {:5.1}  explained {:.2}  score {:5.1} ({:.0} s)",
                c.label, c.combined_db, c.reduction_db, c.explained, c.score_db, c.seconds
            );
        }
        for (l, why) in &d.failed {
            eprintln!("  {l:28} failed: {why}");
        }
    }
    eprintln!("{name}:\n{}{name}: {:.0} s", it.story.table(), it.seconds);
    it
}

/// The hidden effect ranks first in the first diagnosis with a held-out fall ≥ 10 dB, and
/// the loop ends with the model right.
fn assert_found_then_right(name: &str, key: &str) {
    let it = run(name);
    let d = &it.diagnoses[0];
    assert_eq!(
        d.verdict.kind,
        VerdictKind::MissingEffect,
        "{}",
        d.verdict.text
    );
    let best = &d.candidates[0];
    assert_eq!(best.effect_key, key, "{name}: ranked first {}", best.label);
    assert!(
        best.reduction_db >= 10.0,
        "{name}: held-out fall {:.1} dB < 10 dB",
        best.reduction_db
    );
    assert_eq!(
        it.final_kind(),
        Some(VerdictKind::ModelRight),
        "{name}: the loop ends with {}",
        it.diagnoses.last().unwrap().verdict.text
    );
}

#[test]
fn p1_hidden_le_of_x_is_found_and_the_loop_ends_right() {
    assert_found_then_right("P1", "le");
}

#[test]
fn p2_kms_asymmetry_is_found_and_the_loop_ends_right() {
    assert_found_then_right("P2", "kms");
}

#[test]
fn p3_parallel_maxwell_creep_is_found_and_the_loop_ends_right() {
    assert_found_then_right("P3", "creep");
}

#[test]
fn p4_doppler_is_found_in_the_pressure_and_the_loop_ends_right() {
    assert_found_then_right("P4", "doppler");
}

#[test]
fn p5_control_claims_nothing() {
    let it = run("P5");
    assert_eq!(it.diagnoses.len(), 1);
    let d = &it.diagnoses[0];
    assert_eq!(
        d.verdict.kind,
        VerdictKind::ModelRight,
        "{}",
        d.verdict.text
    );
    assert!(it.added.is_empty());
}

#[test]
fn p6_friction_is_outside_the_catalogue() {
    let it = run("P6");
    let d = it.diagnoses.last().unwrap();
    assert_eq!(
        d.verdict.kind,
        VerdictKind::OutsideCatalogue,
        "{}",
        d.verdict.text
    );
    assert!(it.added.is_empty(), "P6: added {:?}", it.added);
    // Where friction lives (truth.json): at low level and low frequency, where the coil
    // barely moves and the Coulomb force is a large part of the suspension's.
    let loc = d.verdict.residual.as_ref().expect("a residual location");
    assert!(
        loc.bands.iter().all(|(f, _)| *f < 200.0),
        "P6: residual bands {:?}",
        loc.bands
    );
    let (v, _) = loc.worst_segment.expect("a worst level segment");
    assert!(
        v < 1.0,
        "P6: worst segment at {v:.2} V rms, not the lowest level"
    );
}
