//! Engine throughput: ns per sample and real-time factor at 48 kHz on one core, per preset,
//! effect set and oversampling choice, with the error against a high-accuracy (32×) render
//! beside each. Run: `cargo bench --bench engine`. Not a test: nothing is asserted.
//!
//! Each figure is the fastest of [`RUNS`] runs over one second of audio, with the median beside
//! it: the minimum estimates the engine's own cost, the median shows what the machine's
//! clock and neighbours made of it (on a shared VM the two can differ by 1.5×).

use std::f64::consts::PI;
use std::path::Path;
use std::time::Instant;
use voicecoil::engine::{render_offline, Frame, Output, Oversampling, Processor, ProcessorConfig};
use voicecoil::model::{Speaker, Strengths};

const FS: f64 = 48_000.0;

fn rel_db(a: &[Frame], b: &[Frame]) -> f64 {
    let (mut d, mut n) = (0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        d += (x.current - y.current).powi(2) + (x.pressure - y.pressure).powi(2) / 1e2;
        n += y.current.powi(2) + y.pressure.powi(2) / 1e2;
    }
    10.0 * (d / n).log10()
}

/// Timed runs per figure.
const RUNS: usize = 7;

fn main() {
    println!(
        "machine probe before: {:.3} ns per f64 add (32 independent chains)",
        voicecoil::machine::add_throughput_ns()
    );
    let seconds = 1.0;
    let n = (seconds * FS) as usize;
    println!("| preset | effects | oversampling | internal rate | ns/sample, all outputs: best (median) | real-time factor | ns/sample, pressure only: best (median) | real-time factor | error vs 32x |");
    println!("|---|---|---|---|---|---|---|---|---|");
    for (preset, amp) in [("driver-a", 10.0), ("driver-b", 6.0), ("tweeter", 2.0)] {
        let spk = Speaker::from_preset_file(Path::new(&format!("presets/{preset}.toml"))).unwrap();
        let f_low = if preset == "tweeter" { 2000.0 } else { 40.0 };
        let input: Vec<f32> = (0..n)
            .map(|k| {
                let t = k as f64 / FS;
                (amp * (2.0 * PI * f_low * t).sin() + 0.3 * amp * (2.0 * PI * 3100.0 * t).sin())
                    as f32
            })
            .collect();
        for (label, strengths) in [("linear", Strengths::none()), ("all", Strengths::all())] {
            let mut fine = ProcessorConfig::new(FS);
            fine.oversampling = Oversampling::Factor(32);
            let reference = render_offline(&spk, &fine, strengths, &input).unwrap();
            for os in [
                Oversampling::Factor(1),
                Oversampling::Auto,
                Oversampling::Factor(4),
                Oversampling::Factor(8),
            ] {
                let mut cfg = ProcessorConfig::new(FS);
                cfg.oversampling = os;
                let time = |outputs: &[Output]| {
                    let mut p = Processor::new(&spk, &cfg).unwrap();
                    p.set_strengths(strengths);
                    p.snap_controls();
                    p.set_outputs(outputs);
                    let mut out = vec![Frame::default(); n];
                    // warm-up, then RUNS timed runs in 64-sample blocks
                    p.process(&input[..4800], &mut out[..4800]);
                    let mut times = [0.0; RUNS];
                    for t in &mut times {
                        p.reset();
                        let t0 = Instant::now();
                        for (i, o) in input.chunks(64).zip(out.chunks_mut(64)) {
                            p.process(i, o);
                        }
                        *t = t0.elapsed().as_secs_f64();
                    }
                    times.sort_by(f64::total_cmp);
                    ((times[0], times[RUNS / 2]), p.oversampling_factor())
                };
                let (all, factor) = time(&[
                    Output::Current,
                    Output::Displacement,
                    Output::Velocity,
                    Output::Pressure,
                ]);
                let (pressure, _) = time(&[Output::Pressure]);
                let rendered = render_offline(&spk, &cfg, strengths, &input).unwrap();
                let ns = |t: f64| t / n as f64 * 1e9;
                println!(
                    "| {preset} | {label} | {os:?} | {} kHz | {:.0} ({:.0}) | {:.0}x ({:.0}x) | {:.0} ({:.0}) | {:.0}x ({:.0}x) | {:.1} dB |",
                    factor as f64 * FS / 1e3,
                    ns(all.0),
                    ns(all.1),
                    seconds / all.0,
                    seconds / all.1,
                    ns(pressure.0),
                    ns(pressure.1),
                    seconds / pressure.0,
                    seconds / pressure.1,
                    rel_db(&rendered, &reference)
                );
            }
        }
    }
    println!(
        "machine probe after: {:.3} ns per f64 add (32 independent chains)",
        voicecoil::machine::add_throughput_ns()
    );
}
