//! A million hostile automation events through the plugin's CLAP entry (the nice-plug
//! wrapper and the plugin, compiled into this test binary: `Host::load_in_process`, no bundle
//! needed): every parameter, in-range values, ends, NaN, infinities and far out-of-range
//! values, densely packed into short blocks, driver/enclosure/quality/model-error/look-ahead
//! switches among them.
//! Checked: every output sample is finite and never a denormal (also through a silent tail
//! after it), no allocation or free inside `process` (the counting global allocator), and
//! the meters stay finite and within the engine's divergence bounds.

mod common;
use common::alloc::{counts, Counting};
use common::automation::*;
use common::signals::FS;
use common::*;
use std::sync::atomic::Ordering;
use voicecoil_plugin::clap_param_id;

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Events sent in total (`VOICECOIL_FUZZ_EVENTS` overrides, e.g. a longer run).
const EVENTS: usize = 1_000_000;
/// Largest block (frames); blocks are 1..=this, with 0..=128 events each (about 7 per frame).
const MAX_BLOCK: u64 = 16;
/// Largest number of events in a block.
const MAX_EVENTS_PER_BLOCK: u64 = 128;
/// The engine's divergence bounds (src/engine/processor.rs): a state beyond them is reset to
/// rest, so no meter may exceed them: |x| 0.5 m, |i| 1e4 A, |ΔT| 1e4 K.
const BOUND_X_MM: f32 = 500.0;
const BOUND_I_A: f32 = 1e4;
const BOUND_T_K: f32 = 1e4;

fn tone(frame: usize) -> [f32; 2] {
    let t = frame as f64 / FS;
    let w = 2.0 * std::f64::consts::PI;
    [
        (0.7 * (w * 55.0 * t).sin() + 0.2 * (w * 1_500.0 * t).sin()) as f32,
        (0.9 * (w * 80.0 * t).sin()) as f32,
    ]
}

fn check_output(out: &[Vec<f32>], at: usize) {
    for ch in out {
        for (k, x) in ch.iter().enumerate() {
            assert!(
                x.is_finite() && !x.is_subnormal(),
                "output {x:e} at frame {}",
                at + k
            );
        }
    }
}

#[test]
fn a_million_hostile_events_give_no_nan_no_denormal_no_allocation_and_bounded_meters() {
    let host = Host::load_in_process();
    let meters = voicecoil_plugin::meters::live_meters()
        .pop()
        .expect("the instance's meters");
    let params = host.params.clone();
    let rebuild: Vec<u32> = REBUILD_IDS.iter().map(|id| clap_param_id(id)).collect();
    let (switchers, others): (Vec<_>, Vec<_>) =
        params.iter().partition(|p| rebuild.contains(&p.id));
    let mut active = host.activate(FS, MAX_BLOCK as u32, 2);
    active.count_allocs = true;
    let mut rng = Rng::new(0xF022_1E55);
    let (mut events, mut hostile, mut switches, mut pos) = (0usize, 0usize, 0usize, 0usize);
    let total: usize = std::env::var("VOICECOIL_FUZZ_EVENTS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(EVENTS);
    let mut next_switch = 2_400;
    let mut worst = [0.0f32; 4];
    while events < total {
        let block = 1 + rng.below(MAX_BLOCK) as usize;
        let mut changes = Vec::with_capacity(MAX_EVENTS_PER_BLOCK as usize + 1);
        // A switch of driver, enclosure, quality, model error or look-ahead every 50..150 ms
        // (so that some land).
        if pos >= next_switch {
            let p = switchers[rng.below(switchers.len() as u64) as usize];
            // No latency change: nice-plug logs a warning (which allocates, in a build with
            // debug assertions) when a plugin reports one to a host without the latency
            // extension, as this one. So not `1x (eco)` (the last quality, one sample more),
            // and the look-ahead only between its default and 0.0001 above it (6 µs at the
            // default 10 ms: the same number of samples, a rebuild without a latency change).
            let value = if p.id == clap_param_id("prot_lookahead_ms") {
                p.default + 1e-4 * rng.below(2) as f64
            } else if p.id == clap_param_id("quality") {
                random_value(&mut rng, p.max - 1.0, p.stepped)
            } else {
                random_value(&mut rng, p.max, p.stepped)
            };
            changes.push(ParamChange {
                time: rng.below(block as u64) as u32,
                id: p.id,
                value,
            });
            switches += 1;
            next_switch = pos + 2_400 + rng.below(4_800) as usize;
        }
        for _ in 0..rng.below(MAX_EVENTS_PER_BLOCK + 1) {
            let p = others[rng.below(others.len() as u64) as usize];
            let value = if rng.below(8) == 0 {
                hostile += 1;
                hostile_value(&mut rng, p.max)
            } else {
                random_value(&mut rng, p.max, p.stepped)
            };
            changes.push(ParamChange {
                time: rng.below(block as u64) as u32,
                id: p.id,
                value,
            });
        }
        events += changes.len();
        let frames: Vec<[f32; 2]> = (pos..pos + block).map(tone).collect();
        let input: Vec<Vec<f32>> = vec![
            frames.iter().map(|f| f[0]).collect(),
            frames.iter().map(|f| f[1]).collect(),
        ];
        let out = active.process(&input, &changes);
        check_output(&out, pos);
        let r = Ordering::Relaxed;
        let now = [
            meters.peak_excursion_mm.load(r),
            meters.dc_excursion_mm.load(r).abs(),
            meters.rms_current_a.load(r),
            meters.temperature_rise_k.load(r).abs(),
        ];
        for (w, m) in worst.iter_mut().zip(now) {
            assert!(m.is_finite(), "meter {now:?} at frame {pos}");
            *w = w.max(m);
        }
        pos += block;
    }
    // A silent tail: the decaying model must not hand out denormals.
    let silence = vec![vec![0.0f32; MAX_BLOCK as usize]; 2];
    for _ in 0..(FS as usize / MAX_BLOCK as usize) {
        let out = active.process(&silence, &[]);
        check_output(&out, pos);
        pos += MAX_BLOCK as usize;
    }
    let late = meters.late_swaps.load(Ordering::Relaxed);
    let divergences = meters.divergence_count.load(Ordering::Relaxed);
    eprintln!(
        "{events} events ({hostile} hostile, {switches} switches) over {pos} frames; \
         worst peak {:.3} mm, |dc| {:.3} mm, rms {:.3} A, |ΔT| {:.3} K; \
         {divergences} divergences, {late} late swaps",
        worst[0], worst[1], worst[2], worst[3]
    );
    assert_eq!(counts(), (0, 0), "allocations / frees inside process");
    assert!(
        worst[0] <= BOUND_X_MM && worst[1] <= BOUND_X_MM,
        "{worst:?}"
    );
    assert!(worst[2] <= BOUND_I_A && worst[3] <= BOUND_T_K, "{worst:?}");
    active.deactivate();
}
