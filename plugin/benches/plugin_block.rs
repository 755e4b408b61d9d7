//! The plugin's per-block cost and its output's aliasing, per quality. A measurement, not a
//! test (no assertions on time).
//!
//! - CPU: share of one 64-sample stereo block at 48 kHz (1.333 ms) spent in the plugin's
//!   per-block work (two channels, every effect on, 8 V drive, a 50 Hz tone; the input is made
//!   before timing), best and median of 7 one-second runs, for each bundled preset and quality,
//!   with the linear model idle (plain output) and running (distortion-only).
//! - Aliasing: a 5 kHz tone at high drive (tweeter 4 V, Driver A 20 V) through the plugin's
//!   channel (pressure output), 1 s analysed after 1 s of settling. Harmonics of 5 kHz above
//!   24 kHz fold onto multiples of 1 kHz that are not multiples of 5 kHz; the largest such
//!   component relative to the fundamental is the aliasing level (dB).
//!
//! `cargo bench -p voicecoil-plugin --bench plugin_block`

use std::time::Instant;
use voicecoil::analysis::spectrum::alias_and_harmonic_db;
use voicecoil::model::Strengths;
use voicecoil_plugin::channel::{ChannelEngine, Controls, OutputMode, ProtectionControls};
use voicecoil_plugin::params::{OutputSignal, Quality};
use voicecoil_plugin::presets::PresetChoice;
use voicecoil_plugin::processor_config;

const FS: f64 = 48_000.0;
const QUALITIES: [Quality; 3] = [Quality::Eco, Quality::Auto, Quality::X4];
/// The protection's look-ahead (ms; it is off in every run).
const LOOKAHEAD_MS: f64 = 10.0;

fn mode(distortion_only: bool) -> OutputMode {
    OutputMode {
        signal: OutputSignal::Pressure,
        distortion_only,
        level_match: false,
    }
}

fn controls(drive_v: f64) -> Controls {
    Controls {
        drive_v,
        strengths: Strengths::all(),
        coil_shift_m: 0.0,
        compensate: false,
        compensation: Strengths::all(),
        protection: ProtectionControls::default(),
    }
}

/// Timed runs per configuration, and the audio each run processes (s). This VM's speed drifts
/// from minute to minute, so the table gives the best run (the machine's speed) and the median.
const RUNS: usize = 7;
const RUN_SECONDS: f64 = 1.0;

/// Seconds per 64-sample stereo block: best and median of [`RUNS`] runs; and the factor.
/// `compensate`: with the compensation on (every effect).
fn block_seconds(
    preset: PresetChoice,
    quality: Quality,
    dist_only: bool,
    compensate: bool,
) -> ((f64, f64), u32) {
    let block = 64;
    let blocks = (RUN_SECONDS * FS) as usize / block;
    let spk = preset.speaker().unwrap();
    let cfg = processor_config(FS, quality);
    let c = Controls {
        compensate,
        ..controls(8.0)
    };
    let [mut left, mut right] = [(); 2].map(|_| {
        ChannelEngine::new(&spk, &spk, &cfg, c, mode(dist_only), block, LOOKAHEAD_MS).unwrap()
    });
    let factor = voicecoil::engine::Processor::new(&spk, &cfg)
        .unwrap()
        .oversampling_factor();
    let gain = vec![1.0f32; block];
    // The host's input, made before the clock starts: the timed loop only copies each block
    // into the in-place buffer, as a host hands it over.
    let input: Vec<f32> = (0..blocks * block)
        .map(|n| (2.0 * std::f64::consts::PI * 50.0 * n as f64 / FS).sin() as f32)
        .collect();
    let (mut io_l, mut io_r) = (vec![0.0f32; block], vec![0.0f32; block]);
    let mut per_block: Vec<f64> = (0..RUNS)
        .map(|_| {
            let start = Instant::now();
            for host_block in input.chunks_exact(block) {
                io_l.copy_from_slice(host_block);
                io_r.copy_from_slice(host_block);
                // As the plugin runs a stereo layout (swap.rs): the pair steps together.
                ChannelEngine::process_pair(
                    &mut left,
                    &mut right,
                    &mut io_l,
                    &mut io_r,
                    &gain,
                    mode(dist_only),
                );
            }
            start.elapsed().as_secs_f64() / blocks as f64
        })
        .collect();
    per_block.sort_by(f64::total_cmp);
    ((per_block[0], per_block[RUNS / 2]), factor)
}

/// |DFT| at `f_hz` of a Hann-windowed `x`.
fn magnitude(x: &[f64], f_hz: f64) -> f64 {
    let n = x.len() as f64;
    let (mut re, mut im) = (0.0, 0.0);
    for (k, v) in x.iter().enumerate() {
        let w = 0.5 - 0.5 * (2.0 * std::f64::consts::PI * k as f64 / n).cos();
        let ph = 2.0 * std::f64::consts::PI * f_hz * k as f64 / FS;
        re += w * v * ph.cos();
        im -= w * v * ph.sin();
    }
    (re * re + im * im).sqrt()
}

/// Largest alias relative to the fundamental, and largest harmonic, dB.
fn aliasing_db(preset: PresetChoice, drive_v: f64, quality: Quality) -> (f64, f64) {
    let spk = preset.speaker().unwrap();
    let cfg = processor_config(FS, quality);
    let n = 2 * FS as usize;
    let mut ch = ChannelEngine::new(
        &spk,
        &spk,
        &cfg,
        controls(drive_v),
        mode(false),
        4096,
        LOOKAHEAD_MS,
    )
    .unwrap();
    let mut io: Vec<f32> = (0..n)
        .map(|k| (2.0 * std::f64::consts::PI * 5000.0 * k as f64 / FS).sin() as f32)
        .collect();
    let gain = vec![1.0f32; n];
    ch.process(&mut io, &gain, mode(false));
    let y: Vec<f64> = io[FS as usize..].iter().map(|v| f64::from(*v)).collect();
    alias_and_harmonic_db(5000.0, 1000.0, FS, |f_hz| magnitude(&y, f_hz))
}

fn main() {
    let probe = voicecoil::machine::add_throughput_ns;
    println!(
        "machine probe before: {:.3} ns per f64 add (32 independent chains)",
        probe()
    );
    let block_s = 64.0 / FS;
    println!(
        "CPU: one 64-sample stereo block at 48 kHz ({:.3} ms), every effect on",
        block_s * 1e3
    );
    println!("best (median) of {RUNS} runs of {RUN_SECONDS} s");
    println!(
        "preset      quality  factor  plain us       plain %        dist-only us   dist-only %    compensated us  compensated %"
    );
    let cell = |(best, median): (f64, f64), scale: f64| {
        format!("{:.2} ({:.2})", best * scale, median * scale)
    };
    for preset in PresetChoice::ALL {
        for quality in QUALITIES {
            let (plain, factor) = block_seconds(preset, quality, false, false);
            let (dist, _) = block_seconds(preset, quality, true, false);
            let (comp, _) = block_seconds(preset, quality, false, true);
            let percent = 100.0 / block_s;
            let name = preset.source().1;
            println!(
                "{:<12}{:<9}{:>6}  {:<13}  {:<13}  {:<13}  {:<13}  {:<14}  {:<13}",
                name.trim_start_matches("presets/")
                    .trim_end_matches(".toml"),
                format!("{quality:?}"),
                factor,
                cell(plain, 1e6),
                cell(plain, percent),
                cell(dist, 1e6),
                cell(dist, percent),
                cell(comp, 1e6),
                cell(comp, percent),
            );
        }
    }
    println!(
        "machine probe after: {:.3} ns per f64 add (32 independent chains)",
        probe()
    );
    println!();
    println!("Aliasing: 5 kHz tone at high drive, plugin pressure output, 48 kHz");
    println!("preset      drive  quality  largest alias dB  largest harmonic dB");
    for (preset, drive_v) in [(PresetChoice::Tweeter, 4.0), (PresetChoice::DriverA, 20.0)] {
        for quality in QUALITIES {
            let (a, h) = aliasing_db(preset, drive_v, quality);
            println!(
                "{:<12}{:>4} V  {:<9}{:>16.1}  {:>19.1}",
                preset
                    .source()
                    .1
                    .trim_start_matches("presets/")
                    .trim_end_matches(".toml"),
                drive_v,
                format!("{quality:?}"),
                a,
                h
            );
        }
    }
}
