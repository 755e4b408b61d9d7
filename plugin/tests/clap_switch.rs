//! Switching what rebuilds the engine (preset, enclosure, quality, look-ahead) and what starts the linear
//! model (dist_only, level_match) while a tone plays, through the BUILT `.clap`:
//! no click, the right result after the stated settle, and the output bit-identical to the
//! full model whenever the linear model is idle.

mod common;
use common::reference::*;
use common::signals::*;
use common::*;
use voicecoil::engine::{Output, Processor};
use voicecoil::model::Strengths;
use voicecoil_plugin::channel::{LINEAR_FADE_MS, LINEAR_SETTLE_MS};
use voicecoil_plugin::params::{Quality, PRESSURE_FULL_SCALE_PA};
use voicecoil_plugin::presets::PresetChoice;
use voicecoil_plugin::processor_config;
use voicecoil_plugin::swap::SWAP_DELAY_MS;

const BLOCK: usize = 256;

fn energy(x: &[f32]) -> f64 {
    x.iter().map(|v| f64::from(*v).powi(2)).sum()
}

/// 5 ms before to 45 ms after `t`.
fn window(x: &[f32], t: usize) -> &[f32] {
    &x[t - 240..t + 2160]
}

/// Pressure of `preset` with `strengths`, 8 V per unit, from rest, only the pressure computed
/// (as the plugin does), plugin scale.
fn engine_pressure(preset: PresetChoice, strengths: Strengths, input: &[f32]) -> Vec<f32> {
    let speaker = preset.speaker().unwrap();
    let mut p = Processor::new(&speaker, &processor_config(FS, Quality::Auto)).unwrap();
    p.set_outputs(&[Output::Pressure]);
    p.set_drive_gain(8.0);
    p.set_strengths(strengths);
    p.snap_controls();
    let mut frames = vec![Default::default(); input.len()];
    p.process(&through_stages_latency(input, FS), &mut frames);
    frames
        .iter()
        .map(|f| (f.pressure / PRESSURE_FULL_SCALE_PA) as f32)
        .collect()
}

/// Runs `input` (both channels) in blocks of `BLOCK`; `changes` go with block `at_block`, after
/// which the test waits 500 ms so that the background build is delivered in time: a rebuilt
/// engine is then swapped in `SWAP_DELAY_MS` after the change, at [`swap_frame`]. Returns
/// channel 0 and the latency reported before and after.
fn run_switch(input: &[f32], at_block: usize, changes: &[ParamChange]) -> (Vec<f32>, u32, u32) {
    let mut active = Host::load().activate(FS, 512, 2);
    let latency_before = active.host.latency_samples();
    let mut out = Vec::with_capacity(input.len());
    for (b, chunk) in input.chunks(BLOCK).enumerate() {
        let ev: &[ParamChange] = if b == at_block { changes } else { &[] };
        let o = active.process(&[chunk.to_vec(), chunk.to_vec()], ev);
        out.extend_from_slice(&o[0]);
        if b == at_block {
            std::thread::sleep(std::time::Duration::from_millis(500));
        }
    }
    let latency_after = active.host.latency_samples();
    active.deactivate();
    (out, latency_before, latency_after)
}

/// Where the swap of a change at the start of block `at_block` starts (real time).
fn swap_frame(at_block: usize) -> usize {
    at_block * BLOCK + (SWAP_DELAY_MS * 1e-3 * FS).round() as usize
}

/// Preset (Driver B → Driver A), enclosure (preset's baffle → sealed) and quality (auto →
/// eco) switched while a 45 Hz, 8 V tone plays: the new engine is built in the background and
/// crossfaded in over 20 ms once its latency has passed (it starts from rest).
/// - no click: the energy above 5 kHz in the 50 ms around the swap is at most 4× (+6 dB) the
///   larger of the plugin's own output 200 ms before and 400 ms after (plus 1e-9 of the
///   window's energy); a hard switch (Driver B's output, then Driver A's from rest) exceeds
///   that bound for the preset switch;
/// - the switch happened: after the preset switch the output is Driver A's (closer to its
///   render than to Driver B's by 10×, 0.4 s after);
/// - the latency reported to the host follows: eco (`Factor(1)`) has one sample more, a
///   longer look-ahead (10 → 50.75 ms) 1956 samples more.
#[test]
fn preset_enclosure_and_quality_switch_without_click() {
    require_bundle!();
    let n = 48_000;
    let at_block = 75; // the swap starts at 75·256 + 2 400 = 21 600 (0.45 s)
    let t_swap = swap_frame(at_block);
    let input = sine(45.0, 1.0, n);
    let id = voicecoil_plugin::clap_param_id;
    let cases = [
        ("preset", 0.0),            // driver-a
        ("enclosure", 2.0),         // sealed
        ("quality", 4.0),           // eco
        ("prot_lookahead_ms", 0.5), // 1 + 199 · 0.5² = 50.75 ms
    ];
    let mut report = Vec::new();
    for (name, value) in cases {
        let change = [ParamChange {
            time: 0,
            id: id(name),
            value,
        }];
        let (out, lat0, lat1) = run_switch(&input, at_block, &change);
        // The old set plays alone for the new one's latency, then the crossfade runs.
        let t_swap = t_swap + lat1 as usize;
        let e_switch = hf_energy(window(&out, t_swap));
        let e_before = hf_energy(window(&out, t_swap - 9_600));
        let e_after = hf_energy(window(&out, t_swap + 19_200));
        let bound = 4.0 * e_before.max(e_after) + 1e-9 * energy(window(&out, t_swap));
        report.push(format!(
            "{name}: HF switch {e_switch:.3e} before {e_before:.3e} after {e_after:.3e}; latency {lat0} -> {lat1}"
        ));
        assert!(
            e_switch <= bound,
            "{name}: click: HF {e_switch:e} > bound {bound:e}\n{}",
            report.join("\n")
        );
        match name {
            "preset" => {
                let b = engine_pressure(PresetChoice::DriverB, Strengths::all(), &input);
                let a = engine_pressure(PresetChoice::DriverA, Strengths::all(), &input);
                let tail = t_swap + 19_200;
                let d_a = max_rel_diff(&out[tail..], &a[tail..]);
                let d_b = max_rel_diff(&out[tail..], &b[tail..]);
                report.push(format!(
                    "   tail vs Driver A {d_a:.2e}, vs Driver B {d_b:.2e}"
                ));
                assert!(
                    d_a * 10.0 < d_b,
                    "not Driver A after the switch: {d_a} vs {d_b}"
                );
                // The control: a hard switch to Driver A from rest at the same instant.
                let a_rest =
                    engine_pressure(PresetChoice::DriverA, Strengths::all(), &input[t_swap..]);
                let mut hard = out[..t_swap].to_vec();
                hard.extend_from_slice(&a_rest);
                let e_hard = hf_energy(window(&hard, t_swap));
                report.push(format!(
                    "   hard switch HF {e_hard:.3e} (bound {bound:.3e})"
                ));
                assert!(e_hard > bound, "a hard switch should exceed the bound");
                assert_eq!(lat0, lat1);
            }
            "quality" => assert_eq!(lat1, lat0 + 1, "eco has one sample more latency"),
            "prot_lookahead_ms" => {
                // The stage's latency is two knot spacings (an even number of samples each).
                let longer = 2 * voicecoil::engine::protect::hop_samples(50.75, FS) as u32;
                let default = protection_latency(FS) as u32;
                assert_eq!(lat1, lat0 + longer - default, "the look-ahead is latency");
            }
            _ => assert_eq!(lat0, lat1),
        }
    }
    eprintln!("{}", report.join("\n"));
}

/// `dist_only` switched on mid-stream (the linear model starts from rest then, its input and
/// its contribution faded in): before the switch the output is the full model bit for bit;
/// from `LINEAR_SETTLE_MS` after it, it equals full − linear (both run from the start) to
/// 1e-3 of the full model's peak; around the switch no click (the bound of the test above,
/// against both steady states), while a hard switch from full to distortion-only exceeds it.
#[test]
fn distortion_only_switched_on_mid_stream_settles_to_full_minus_linear() {
    require_bundle!();
    let n = 48_000;
    let switch = 19_200;
    let input = sine(45.0, 1.0, n);
    let changes = [Change::new(switch, "dist_only", 1.0)];
    let mut active = Host::load().activate(FS, 512, 2);
    let out = active.process_signal(
        &[input.clone(), input.clone()],
        BLOCK,
        &host_changes(&changes),
    )[0]
    .clone();
    active.deactivate();
    let full = engine_pressure(PresetChoice::DriverB, Strengths::all(), &input);
    let lin = engine_pressure(PresetChoice::DriverB, Strengths::none(), &input);
    let dist: Vec<f32> = full.iter().zip(&lin).map(|(a, b)| a - b).collect();
    assert_eq!(&out[..switch], &full[..switch], "before the switch");
    let peak = full.iter().fold(0.0f32, |m, x| m.max(x.abs()));
    let err_after = |ms: f64| {
        let from = switch + (ms * 1e-3 * FS) as usize;
        out[from..]
            .iter()
            .zip(&dist[from..])
            .fold(0.0f32, |m, (a, b)| m.max((a - b).abs()))
            / peak
    };
    let settled = err_after(LINEAR_SETTLE_MS);
    eprintln!(
        "dist_only: error vs full - linear after {LINEAR_FADE_MS} ms {:.2e}, 100 ms {:.2e}, 200 ms {:.2e}, {LINEAR_SETTLE_MS} ms {settled:.2e}",
        err_after(LINEAR_FADE_MS),
        err_after(100.0),
        err_after(200.0)
    );
    assert!(
        settled < 1e-3,
        "not settled after {LINEAR_SETTLE_MS} ms: {settled:e}"
    );
    let dist_peak = dist[switch..].iter().fold(0.0f32, |m, x| m.max(x.abs()));
    assert!(
        dist_peak > 1e-2 * peak,
        "distortion too small to test: {dist_peak}"
    );

    let e_switch = hf_energy(window(&out, switch));
    let e_steady = hf_energy(window(&full, switch)).max(hf_energy(window(&dist, switch)));
    let bound = 4.0 * e_steady + 1e-9 * energy(window(&out, switch));
    let mut hard = full[..switch].to_vec();
    hard.extend_from_slice(&dist[switch..]);
    let e_hard = hf_energy(window(&hard, switch));
    eprintln!("dist_only: HF switch {e_switch:.3e} steady {e_steady:.3e} hard {e_hard:.3e}");
    assert!(e_switch <= bound, "click: {e_switch:e} > {bound:e}");
    assert!(e_hard > bound, "a hard switch should exceed the bound");
}

/// With dist_only and level_match off the linear model is not run, and the output is the full
/// model's pressure bit for bit: from the start, and again once the linear model has been
/// used (dist_only on, then off; level_match on, then off) and its fade-out has ended.
#[test]
fn idle_linear_model_leaves_the_output_bit_identical() {
    require_bundle!();
    let n = 60_000;
    let input = sine(45.0, 1.0, n);
    let changes = [
        Change::new(9_600, "dist_only", 1.0),
        Change::new(24_000, "dist_only", 0.0),
        Change::new(30_000, "level_match", 1.0),
        Change::new(40_000, "level_match", 0.0),
    ];
    let mut active = Host::load().activate(FS, 512, 2);
    let out = active.process_signal(
        &[input.clone(), input.clone()],
        300,
        &host_changes(&changes),
    )[0]
    .clone();
    active.deactivate();
    let full = engine_pressure(PresetChoice::DriverB, Strengths::all(), &input);
    let fade = (LINEAR_FADE_MS * 1e-3 * FS) as usize + 1;
    assert_eq!(&out[..9_600], &full[..9_600]);
    assert_eq!(&out[24_000 + fade..30_000], &full[24_000 + fade..30_000]);
    assert_eq!(&out[40_000 + fade..], &full[40_000 + fade..]);
    // ...and the linear model did act in between.
    assert!(max_rel_diff(&out[12_000..24_000], &full[12_000..24_000]) > 0.1);
}
