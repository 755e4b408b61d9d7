//! Speed of identification and diagnosis (issue 4): (1) the full nonlinear
//! model (linear parameters, Bl(x), Kms(x), Le(x) shapes, nuisance delays)
//! from 10 s of 48 kHz current + displacement; (2) diagnosis over the whole
//! catalogue on 2.1 s. Run: `cargo bench --bench fit`. Nothing is asserted;
//! wall and CPU time are printed (the CPU time is the fairer figure on a
//! shared machine).

use std::time::Instant;
use voicecoil::diagnose::synthetic::{self, Imperfections};
use voicecoil::diagnose::{self, DiagnoseOptions};
use voicecoil::fit::recording::Mask;
use voicecoil::fit::{self, FitOptions, FitPlan};
use voicecoil::model::{Effect, Strengths};

fn db_list(e: &[fit::ChannelError]) -> String {
    e.iter()
        .map(|c| format!("{} {:.1} dB", c.channel.key(), c.error_db))
        .collect::<Vec<_>>()
        .join(", ")
}

fn main() {
    let cores = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1);
    let base = synthetic::test_driver();
    let mut truth = base.clone();
    truth.le = synthetic::hidden_le_curve();
    let start = synthetic::perturbed(&base);

    // (1) 10 s: pink 1 V / 4 V, two-tone, three times.
    let rec = synthetic::standard_recording(
        &truth,
        Strengths::all(),
        0.95,
        3,
        &Imperfections::default(),
        11,
    )
    .unwrap();
    let (t, c) = (Instant::now(), voicecoil::machine::cpu_time_s());
    let out = fit::fit_staged(
        &start,
        Strengths::all(),
        &rec,
        &Mask::all(rec.len(), 0),
        &FitPlan::Effects(vec![Effect::Bl, Effect::Kms, Effect::Le]),
        &FitOptions::default(),
        &|_, _| {},
    )
    .unwrap();
    let (secs, cpu) = (
        t.elapsed().as_secs_f64(),
        voicecoil::machine::cpu_time_s() - c,
    );
    for s in &out.stages {
        println!(
            "  stage {}: {} parameters, {} evaluations, {} Jacobians, {:.1} s; {}",
            s.stage,
            s.params.len(),
            s.evaluations,
            s.jacobians,
            s.seconds,
            s.termination
        );
    }
    let n_params: usize = out.stages.iter().map(|s| s.params.len()).max().unwrap_or(0);
    let rel = |a: f64, b: f64| 100.0 * (a / b - 1.0);
    let f = &out.speaker;
    println!(
        "identification: {:.1} s of 48 kHz data, {n_params} parameters + {} delays: {secs:.1} s wall, {cpu:.1} s CPU on {cores} cores; error {} → {}; Re {:+.2} %, Bl {:+.2} %, Kms {:+.2} %, Le {:+.2} % (the +0.5 % current gain shows as −0.5 % on Re and Le, +0.5 % on Mms/Kms/Rms)",
        rec.len() as f64 / rec.sample_rate_hz,
        rec.channels.len(),
        db_list(&out.stages[0].before),
        db_list(&out.stages.last().unwrap().after),
        rel(f.re_ohm, truth.re_ohm),
        rel(f.bl.rest(), truth.bl.rest()),
        rel(f.kms.rest(), truth.kms.rest()),
        rel(f.le.rest(), truth.le.rest()),
    );

    // (2) diagnosis over the catalogue, 2.1 s.
    let rec = synthetic::standard_recording(
        &truth,
        Strengths::all(),
        0.6,
        1,
        &Imperfections::default(),
        7,
    )
    .unwrap();
    let (t, c) = (Instant::now(), voicecoil::machine::cpu_time_s());
    let d = diagnose::diagnose(
        &start,
        Strengths::all(),
        &rec,
        &DiagnoseOptions::default(),
        &|_| {},
    )
    .unwrap();
    println!(
        "diagnosis: {:.1} s of data, {} candidates: {:.1} s wall, {:.1} s CPU on {cores} cores; verdict: {}",
        rec.len() as f64 / rec.sample_rate_hz,
        d.candidates.len(),
        t.elapsed().as_secs_f64(),
        voicecoil::machine::cpu_time_s() - c,
        d.verdict.text
    );
}
