//! Speed of identification and diagnosis on data voicecoil did not make (issue 11, item 5):
//! the independent solver's 6 s, 48 kHz recordings of `shared/data/hidden/`, each from the
//! prior a user would have (every parameter a few percent off):
//! 1. the full fit of the control P5 (current + displacement; Re, Mms, Rms, Bl, Kms, Le, L2,
//!    R2, the 8th-order Bl(x), Kms(x), Le(x) corrections, gains, delays);
//! 2. the whole loop (`diagnose --iterate`) on P4 (Doppler hidden; 4 channels: voltage,
//!    current, displacement, pressure: the slowest of the six), and its first diagnosis
//!    over the whole catalogue.
//!
//! Run: `cargo bench --bench fit`. Nothing is asserted; wall and CPU time are printed, with
//! the errors reached (the CPU time is the fairer figure on a shared machine).

use std::path::PathBuf;
use std::time::Instant;
use voicecoil::diagnose::{iterate, DiagnoseOptions};
use voicecoil::fit::{self, FitOptions, FitPlan};
use voicecoil::measurement::recording::{Mask, Recording};
use voicecoil::measurement::Bundle;
use voicecoil::model::{Speaker, Strengths};

fn db_list(e: &[fit::ChannelError]) -> String {
    e.iter()
        .map(|c| format!("{} {:.1} dB", c.channel.key(), c.error_db))
        .collect::<Vec<_>>()
        .join(", ")
}

fn case(name: &str) -> (Speaker, Strengths, Recording) {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/data/hidden")
        .join(name);
    let manifest = dir.join("measurement").join(format!("{name}.toml"));
    let bundle = Bundle::read(&manifest).unwrap_or_else(|e| panic!("{e}"));
    let rec = Recording::from_bundle(&bundle, &manifest.display().to_string()).unwrap();
    let (m, st) = Speaker::from_model_json_file(&dir.join("start_model.json")).unwrap();
    (m, st, rec)
}

fn main() {
    let cores = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1);
    let clock = || (Instant::now(), voicecoil::machine::cpu_time_s());
    // Issue 11's targets (s of wall time on 2 cores): the verdict is printed, not asserted.
    let since_target = |(t, c): (Instant, f64), target_s: f64| {
        let wall = t.elapsed().as_secs_f64();
        format!(
            "{wall:.1} s wall, {:.1} s CPU on {cores} cores (target ≤ {target_s:.0} s: {})",
            voicecoil::machine::cpu_time_s() - c,
            if wall <= target_s { "met" } else { "NOT met" }
        )
    };

    let (m, st, rec) = case("P5");
    let t = clock();
    let out = fit::fit_staged(
        &m,
        st,
        &rec,
        &Mask::all(rec.len(), 0),
        &FitPlan::All,
        &FitOptions::default(),
        &|_, _| {},
    )
    .unwrap();
    let n_params: usize = out.stages.iter().map(|s| s.params.len()).max().unwrap_or(0);
    println!(
        "fit P5 ({:.1} s, {n_params} parameters + gains and delays): {}; error {} → {}",
        rec.len() as f64 / rec.sample_rate_hz,
        since_target(t, 30.0),
        db_list(&out.stages[0].before),
        db_list(&out.stages.last().unwrap().after),
    );

    // The slowest case: four channels (the pressure as well), Doppler hidden. Its first
    // diagnosis (the whole catalogue) is timed inside the loop.
    let (m, st, rec) = case("P4");
    let t = clock();
    let it = iterate::iterate(&m, st, &rec, &DiagnoseOptions::default(), 3, &|_| {}).unwrap();
    let loop_time = since_target(t, 240.0);
    if let Some(d) = it.diagnoses.first() {
        println!(
            "diagnose P4 ({} channels, {} candidates): {:.1} s wall (target ≤ 120 s: {}); \
             verdict: {}",
            rec.channels.len() + 1,
            d.candidates.len() + d.failed.len(),
            d.seconds,
            if d.seconds <= 120.0 { "met" } else { "NOT met" },
            d.verdict.text
        );
    }
    println!(
        "diagnose --iterate P4: {loop_time}; added {:?}; {}\n{}",
        it.added,
        it.diagnoses
            .last()
            .map_or(String::new(), |d| d.verdict.text.clone()),
        it.story.table()
    );
}
