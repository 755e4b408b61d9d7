//! Speed and result of the curve diagnosis (issue 14) on the full Purifi PTT6.5W04 set:
//! HD at six levels (25 Hz … 1.6 kHz, 3 per octave) and two-tone IMD with a 30 Hz and an
//! 80 Hz bass tone at three levels (voice tone 200 Hz … 3.2 kHz, 2 per octave), every
//! candidate fitted and scored held out. Run: `cargo bench --bench diagnose_curves`.
//! Nothing is asserted; wall and CPU time are printed (CPU is the fairer figure on a shared
//! machine), then the diagnosis and the table of docs/distortion-diagnosis.md.

#[path = "../tests/common/mod.rs"]
mod common;

use std::time::Instant;
use voicecoil::diagnose::curves::{self, data::SetOptions, report, CurveOptions};
use voicecoil::model::{Speaker, Strengths};

fn main() {
    let cores = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1);
    let spk = Speaker::from_preset_str(&common::purifi_preset_toml(), "purifi").unwrap();
    let sets = common::purifi_curve_sets(&SetOptions::default());
    let probe = voicecoil::machine::add_throughput_ns();
    let (t, c) = (Instant::now(), voicecoil::machine::cpu_time_s());
    let d = curves::diagnose_curves(
        &spk,
        Strengths::all(),
        &sets,
        &CurveOptions::default(),
        &|l| eprintln!("{l}"),
    )
    .unwrap();
    let (wall, cpu) = (
        t.elapsed().as_secs_f64(),
        voicecoil::machine::cpu_time_s() - c,
    );
    println!(
        "Purifi curve diagnosis: {} excitations, {} compared values, {} candidates: wall {wall:.1} s, CPU {cpu:.1} s on {cores} cores (probe {probe:.3} ns/add)",
        d.excitations.len(),
        d.targets.len(),
        d.candidates.len()
    );
    print!("{}", report::text(&d, false));
    println!("\n{}", report::markdown_band_table(&d));
}
