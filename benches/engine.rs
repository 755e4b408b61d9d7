//! Engine throughput against a naive baseline (issue 12): ns per host sample at 48 kHz on one
//! core, per preset, effect set and oversampling choice, the ratio to a plain fixed-step RK4
//! of the 6-state polynomial model at twice the host rate ([`baseline`]) timed in the same
//! run, and the error against a high-accuracy (32×) render beside each.
//! Run: `cargo bench --bench engine`. Not a test: nothing is asserted.
//!
//! Instruction counts (deterministic, unlike the clock of a shared VM): build with
//! `cargo bench --bench engine --no-run`, then run the bench binary under callgrind with
//! `--case PRESET EFFECTS OVERSAMPLING OUTPUTS` (e.g. `--case driver-a all auto all`;
//! EFFECTS `all` or `linear`, OVERSAMPLING `auto` or a factor, OUTPUTS `all` or
//! `pressure`) or `--case baseline`: it renders the bench's second of audio once, and the
//! inclusive cost of `Processor::process` (or `baseline::render`) divided by 48,000 is the
//! instructions per host sample (`docs/speed.md` has the script).
//!
//! Each figure is the fastest of [`RUNS`] runs over one second of audio in 64-sample blocks,
//! with the median beside it. The baseline runs alternate with the engine's, so both see the
//! same machine; the ratio (fastest engine run / fastest baseline run) is what compares
//! across runs and machines. The machine probe before and after tells how fast the machine
//! was (on a shared VM the minimum and the median can differ by 1.5×).

mod baseline;

use std::f64::consts::PI;
use std::hint::black_box;
use std::path::Path;
use std::time::Instant;
use voicecoil::engine::{render_offline, Frame, Output, Oversampling, Processor, ProcessorConfig};
use voicecoil::model::{Effect, Speaker, Strengths};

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

/// 40 Hz (2 kHz for the tweeter) at `amp` V + 3.1 kHz at 0.3·`amp` V, one second.
fn drive(preset: &str, amp: f64, n: usize) -> Vec<f32> {
    let f_low = if preset == "tweeter" { 2000.0 } else { 40.0 };
    (0..n)
        .map(|k| {
            let t = k as f64 / FS;
            (amp * (2.0 * PI * f_low * t).sin() + 0.3 * amp * (2.0 * PI * 3100.0 * t).sin()) as f32
        })
        .collect()
}

/// Seconds of the fastest and the median of `times`.
fn best_median(mut times: Vec<f64>) -> (f64, f64) {
    times.sort_by(f64::total_cmp);
    (times[0], times[times.len() / 2])
}

/// One measured row.
struct Row {
    preset: &'static str,
    effects: &'static str,
    os: Oversampling,
    all: (f64, f64),
    pressure: (f64, f64),
    baseline: f64,
}

/// `--case …` (see the module docs): one render of the bench's signal, for callgrind.
fn run_case(args: &[String]) {
    let n = FS as usize;
    let words: Vec<&str> = args.iter().map(String::as_str).collect();
    if words == ["baseline"] {
        let spk = Speaker::from_preset_file(Path::new("presets/driver-a.toml")).unwrap();
        let model = baseline::Model::from_speaker(&spk);
        let input = drive("driver-a", 10.0, n);
        let mut out = vec![baseline::Sample::default(); n];
        baseline::render(&model, FS, black_box(&input), &mut out);
        black_box(&out);
        return;
    }
    let [preset, effects, os, outputs] = words[..] else {
        panic!("--case PRESET EFFECTS OVERSAMPLING OUTPUTS, or --case baseline");
    };
    let spk = Speaker::from_preset_file(Path::new(&format!("presets/{preset}.toml"))).unwrap();
    let amp = match preset {
        "driver-a" => 10.0,
        "driver-b" => 6.0,
        _ => 2.0,
    };
    let input = drive(preset, amp, n);
    let mut cfg = ProcessorConfig::new(FS);
    cfg.oversampling = match os {
        "auto" => Oversampling::Auto,
        f => Oversampling::Factor(f.parse().expect("oversampling factor")),
    };
    let mut p = Processor::new(&spk, &cfg).unwrap();
    p.set_strengths(match effects {
        "all" => Strengths::all(),
        _ => Strengths::none(),
    });
    p.snap_controls();
    if outputs == "pressure" {
        p.set_outputs(&[Output::Pressure]);
    }
    let mut out = vec![Frame::default(); n];
    for (i, o) in input.chunks(64).zip(out.chunks_mut(64)) {
        p.process(i, o);
    }
    black_box(&out);
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if let Some(k) = args.iter().position(|a| a == "--case") {
        run_case(&args[k + 1..]);
        return;
    }
    println!(
        "machine probe before: {:.3} ns per f64 add (32 independent chains)",
        voicecoil::machine::add_throughput_ns()
    );
    let seconds = 1.0;
    let n = (seconds * FS) as usize;
    // The baseline: Driver A as polynomials, driven like the Driver A rows.
    let driver_a = Speaker::from_preset_file(Path::new("presets/driver-a.toml")).unwrap();
    let naive = baseline::Model::from_speaker(&driver_a);
    let naive_input = drive("driver-a", 10.0, n);
    let mut naive_out = vec![baseline::Sample::default(); n];
    let mut time_baseline = || {
        let t0 = Instant::now();
        baseline::render(&naive, FS, black_box(&naive_input), &mut naive_out);
        black_box(&naive_out);
        t0.elapsed().as_secs_f64()
    };
    time_baseline(); // warm-up
    let mut rows = Vec::new();
    println!("| preset | effects | oversampling | internal rate | ns/sample, all outputs: best (median) | ratio to baseline | ns/sample, pressure only: best (median) | ratio to baseline | baseline ns/sample | real-time factor, all outputs | error vs 32x |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    for (preset, amp) in [("driver-a", 10.0), ("driver-b", 6.0), ("tweeter", 2.0)] {
        let spk = Speaker::from_preset_file(Path::new(&format!("presets/{preset}.toml"))).unwrap();
        let input = drive(preset, amp, n);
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
                let mut baseline_times = Vec::new();
                let mut time = |outputs: &[Output]| {
                    let mut p = Processor::new(&spk, &cfg).unwrap();
                    p.set_strengths(strengths);
                    p.snap_controls();
                    p.set_outputs(outputs);
                    let mut out = vec![Frame::default(); n];
                    // warm-up, then RUNS timed runs in 64-sample blocks, each after a
                    // baseline run
                    p.process(&input[..4800], &mut out[..4800]);
                    let mut times = Vec::new();
                    for _ in 0..RUNS {
                        baseline_times.push(time_baseline());
                        p.reset();
                        let t0 = Instant::now();
                        for (i, o) in input.chunks(64).zip(out.chunks_mut(64)) {
                            p.process(i, o);
                        }
                        times.push(t0.elapsed().as_secs_f64());
                    }
                    (best_median(times), p.oversampling_factor())
                };
                let (all, factor) = time(&[
                    Output::Current,
                    Output::Displacement,
                    Output::Velocity,
                    Output::Pressure,
                ]);
                let (pressure, _) = time(&[Output::Pressure]);
                let base = best_median(baseline_times).0;
                let rendered = render_offline(&spk, &cfg, strengths, &input).unwrap();
                let ns = |t: f64| t / n as f64 * 1e9;
                println!(
                    "| {preset} | {label} | {os:?} | {} kHz | {:.0} ({:.0}) | {:.2} | {:.0} ({:.0}) | {:.2} | {:.0} | {:.0}x | {:.1} dB |",
                    factor as f64 * FS / 1e3,
                    ns(all.0),
                    ns(all.1),
                    all.0 / base,
                    ns(pressure.0),
                    ns(pressure.1),
                    pressure.0 / base,
                    ns(base),
                    seconds / all.0,
                    rel_db(&rendered, &reference)
                );
                rows.push(Row {
                    preset,
                    effects: label,
                    os,
                    all,
                    pressure,
                    baseline: base,
                });
            }
        }
    }
    println!(
        "machine probe after: {:.3} ns per f64 add (32 independent chains)",
        voicecoil::machine::add_throughput_ns()
    );
    print_targets(&rows);
    print_baseline_accuracy(&driver_a, &naive, &naive_input);
}

/// The targets of issue 12, per paper driver, from the rows above.
fn print_targets(rows: &[Row]) {
    let find = |preset: &str, effects: &str, os: Oversampling| {
        rows.iter()
            .find(|r| r.preset == preset && r.effects == effects && r.os == os)
    };
    let verdict = |ok: bool| if ok { "met" } else { "NOT met" };
    println!("\nTargets of issue 12 (ratios of the fastest runs):");
    for preset in ["driver-a", "driver-b"] {
        for (os, limit) in [(Oversampling::Factor(1), 0.4), (Oversampling::Auto, 0.8)] {
            let (Some(all), Some(linear)) = (find(preset, "all", os), find(preset, "linear", os))
            else {
                continue;
            };
            let ratio = all.all.0 / all.baseline;
            let off = linear.all.0 / all.all.0;
            println!(
                "- {preset} {os:?}: full model {ratio:.2}x the baseline (target <= {limit}: {}); every effect off {off:.2}x the full model (target <= 0.5: {}); pressure only {:.2}x the full model (target < 1: {})",
                verdict(ratio <= limit),
                verdict(off <= 0.5),
                all.pressure.0 / all.all.0,
                verdict(all.pressure.0 < all.all.0),
            );
        }
    }
}

/// That the baseline is a working model: its current and displacement against the engine's
/// 32× render of Driver A (flux modulation off, which the baseline lacks; its curves are
/// polynomial fits and its drive is held per sample, so a few tenths of a percent is expected).
fn print_baseline_accuracy(spk: &Speaker, naive: &baseline::Model, input: &[f32]) {
    let mut fine = ProcessorConfig::new(FS);
    fine.oversampling = Oversampling::Factor(32);
    let strengths = Strengths::all().with(Effect::FluxModulation, 0.0);
    let reference = render_offline(spk, &fine, strengths, input).unwrap();
    let mut out = vec![baseline::Sample::default(); input.len()];
    baseline::render(naive, FS, input, &mut out);
    let err = |get: fn(&baseline::Sample) -> f64, want: fn(&Frame) -> f64| {
        let (mut d, mut s) = (0.0, 0.0);
        for (a, b) in out.iter().zip(&reference) {
            d += (get(a) - want(b)).powi(2);
            s += want(b).powi(2);
        }
        10.0 * (d / s).log10()
    };
    println!(
        "baseline vs the engine at 32x (Driver A, flux modulation off): current {:.1} dB, displacement {:.1} dB, velocity {:.1} dB, pressure {:.1} dB",
        err(|s| s.current, |f| f.current),
        err(|s| s.displacement, |f| f.displacement),
        err(|s| s.velocity, |f| f.velocity),
        err(|s| s.pressure, |f| f.pressure)
    );
}
