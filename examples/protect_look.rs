//! The tables of docs/protection.md: both paper drivers, on pink noise and on music-like
//! bursts 12 dB above the level at which they first pass their excursion limit, protected by
//! the stage (nonlinear predictor), by the same stage with the textbook linear predictor, and
//! by the offline oracle; measured on the engine fed with each protected drive.
//!
//! Run: `cargo run --release --example protect_look [-- SECONDS [LOOKAHEAD_MS]]` (60 s and
//! the default look-ahead if left out).

use std::time::Instant;
use voicecoil::analysis::protection::{
    first_exceeding_level, gain_energy_above_db, oracle_outcome, outcome, protect_with_gains,
    Outcome,
};
use voicecoil::engine::protect::{ProtectSettings, Protector};
use voicecoil::model::{Speaker, Strengths};
use voicecoil::stimulus::Stimulus;

const FS: f64 = 48_000.0;

fn main() {
    let mut args = std::env::args().skip(1);
    let seconds: f64 = args.next().and_then(|a| a.parse().ok()).unwrap_or(60.0);
    let look_ms: f64 = args
        .next()
        .and_then(|a| a.parse().ok())
        .unwrap_or(ProtectSettings::default().lookahead_ms);
    let release_ms: f64 = args
        .next()
        .and_then(|a| a.parse().ok())
        .unwrap_or(ProtectSettings::default().release_ms);
    let n = (seconds * FS) as usize;
    println!("{seconds} s, look-ahead {look_ms} ms, release {release_ms} ms; peaks and rises are the engine's, fed with each drive\n");
    println!("| driver, limit | signal | V rms | unprotected peak | stage: peak / limit | RMS given away | oracle's | gain above 20 Hz | deepest dip | linear predictor: peak / limit | its RMS given away | linear tuned safe: RMS given away | cost: stage / engine |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    // (preset, limit mm): Driver A has no Xmax in the paper (4 mm is chosen here); Driver B's
    // is 8 mm (paper).
    for (preset, x_mm) in [("driver-a", 4.0), ("driver-b", 8.0)] {
        let spk =
            Speaker::from_preset_file(std::path::Path::new(&format!("presets/{preset}.toml")))
                .unwrap();
        for kind in ["pink", "bursts"] {
            let drive_at = |v: f64| {
                Stimulus::parse(&format!("{kind} {v}Vrms 20Hz..2kHz"))
                    .unwrap()
                    .render(FS, n)
            };
            let x_limit = x_mm * 1e-3;
            let level = 4.0 * first_exceeding_level(&spk, FS, x_limit, drive_at).unwrap();
            let drive = drive_at(level);
            let t = Instant::now();
            let bare = outcome(&spk, &drive, &drive, FS).unwrap();
            let engine_s = t.elapsed().as_secs_f64();
            let settings = ProtectSettings::parse(&format!(
                "x={x_mm}mm,lookahead={look_ms}ms,release={release_ms}ms"
            ))
            .unwrap();
            let mut stage = Protector::new(&spk, Strengths::all(), FS, &settings).unwrap();
            let t = Instant::now();
            let mut timed = vec![0.0f32; drive.len()];
            stage.process(&drive, &mut timed);
            let stage_s = t.elapsed().as_secs_f64();
            eprintln!(
                "{preset} {kind}: {:.2} predictor runs per knot",
                stage.predictor_runs() as f64 / (drive.len() / stage.hop_samples()) as f64,
            );
            stage.reset();
            let (out, gains) = protect_with_gains(&mut stage, &drive);
            let got = outcome(&spk, &drive, &out, FS).unwrap();
            let hf = gain_energy_above_db(&gains, FS, 20.0);
            let dip = 20.0 * gains.iter().fold(1.0f64, |m, g| m.min(*g)).log10();

            let (oracle, og) = oracle_outcome(&spk, &drive, FS, x_limit).unwrap();
            let ohf = gain_energy_above_db(&og, FS, 20.0);

            let linear = |x_set_m: f64| -> Outcome {
                let s = ProtectSettings {
                    x_limit_m: x_set_m,
                    ..settings
                };
                let mut lin = Protector::linear(&spk, FS, &s).unwrap();
                let (o, _) = protect_with_gains(&mut lin, &drive);
                outcome(&spk, &drive, &o, FS).unwrap()
            };
            let lin = linear(x_limit);
            // The linear stage tuned to be safe: the largest limit setting with which the
            // engine's peak stays within 1.02 × the limit (bisection).
            let (mut lo, mut hi) = (0.1 * x_limit, x_limit);
            let mut safe = None;
            if lin.peak_m <= 1.02 * x_limit {
                safe = Some(lin);
            } else {
                for _ in 0..8 {
                    let mid = 0.5 * (lo + hi);
                    let o = linear(mid);
                    if o.peak_m <= 1.02 * x_limit {
                        lo = mid;
                        safe = Some(o);
                    } else {
                        hi = mid;
                    }
                }
            }
            println!(
                "| {preset}, {x_mm} mm | {kind} | {level:.2} | {:.1} mm | {:.3} | {:.1} dB | {:.1} dB ({:.0} dB) | {hf:.1} dB | {dip:.1} dB | {:.3} | {:.1} dB | {} | {:.2} |",
                bare.peak_m * 1e3,
                got.peak_m / x_limit,
                got.rms_loss_db,
                oracle.rms_loss_db, ohf,
                lin.peak_m / x_limit,
                lin.rms_loss_db,
                safe.map_or("—".into(), |o| format!("{:.1} dB", o.rms_loss_db)),
                stage_s / engine_s,
            );
        }
    }
}
