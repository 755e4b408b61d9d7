//! Where an engine swap lands, at the audio thread's side ([`EngineSlot`]) with the test
//! playing the builder thread at chosen moments, so no scheduling is involved:
//! - real time: whenever the set is delivered before the swap is due, and whatever the block
//!   sizes, the output is bit-identical and first departs from the no-switch output exactly
//!   `SWAP_DELAY_MS` after the change; delivered late, the swap starts at the first block after
//!   delivery and is counted in `late_swaps`;
//! - offline: the slot builds the set itself and the swap starts at the change's sample.
//!
//! A swap plays the old set alone for the new set's latency (the new one starts from rest: its
//! first outputs are the silence in its delay lines), then crossfades: so the output first
//! departs from the no-switch output that latency after the swap starts, and never dips.

use std::sync::Arc;
use voicecoil::model::Strengths;
use voicecoil_plugin::channel::{Controls, OutputMode, ProtectionControls};
use voicecoil_plugin::params::{EnclosureChoice, OutputSignal, Quality};
use voicecoil_plugin::presets::PresetChoice;
use voicecoil_plugin::swap::{
    build_engine_set, EngineKey, EngineSlot, Mailbox, SwapTiming, SWAP_DELAY_MS, SWAP_FADE_MS,
};

const FS: f64 = 48_000.0;
const N: usize = 12_000;
/// The change (frame).
const T: usize = 3_001;

fn key(preset: PresetChoice) -> EngineKey {
    EngineKey {
        preset,
        enclosure: EnclosureChoice::Preset,
        quality: Quality::Auto,
        sample_rate_hz: FS as f32,
        channels: 2,
        max_block: 512,
        mismatch_pct: 0.0,
        lookahead_ms: voicecoil_plugin::params::PROTECT_LOOKAHEAD_DEFAULT_MS,
    }
}

fn controls() -> Controls {
    Controls {
        drive_v: 8.0,
        strengths: Strengths::all(),
        coil_shift_m: 0.0,
        compensate: false,
        compensation: Strengths::all(),
        protection: ProtectionControls::default(),
    }
}

const MODE: OutputMode = OutputMode {
    signal: OutputSignal::Pressure,
    distortion_only: false,
    level_match: false,
};

fn input(ch: usize, k: usize) -> f32 {
    let f = [55.0, 80.0][ch];
    (0.8 * (2.0 * std::f64::consts::PI * f * k as f64 / FS).sin()) as f32
}

/// Runs a slot with `timing` over `N` frames in blocks of `block`, asking for Driver A from
/// frame `T` (if `switch`); a requested set is delivered before the first block that starts
/// at or after frame `deliver_at` of its request. Returns both channels and the slot's late
/// swaps.
fn run(timing: SwapTiming, block: usize, switch: bool, deliver_at: usize) -> (Vec<Vec<f32>>, u32) {
    let mailbox = Arc::new(Mailbox::default());
    let mut slot = EngineSlot::new(mailbox.clone());
    let k0 = key(PresetChoice::DriverB);
    slot.install(build_engine_set(k0, 1, controls(), MODE).unwrap(), timing);
    let gain = vec![1.0f32; 512];
    let mut out: Vec<Vec<f32>> = (0..2).map(|_| Vec::with_capacity(N)).collect();
    let mut pending = None;
    let mut start = 0;
    while start < N {
        // Blocks also end at the change, as a host's sample-accurate split does.
        let mut end = (start + block).min(N);
        if start < T && end > T {
            end = T;
        }
        if let Some((k, generation, at)) = pending {
            if start >= at {
                mailbox.deliver(Box::new(
                    build_engine_set(k, generation, controls(), MODE).unwrap(),
                ));
                pending = None;
            }
        }
        let want = if switch && start >= T {
            key(PresetChoice::DriverA)
        } else {
            k0
        };
        let mut bufs: Vec<Vec<f32>> = (0..2)
            .map(|ch| (start..end).map(|k| input(ch, k)).collect())
            .collect();
        let events = {
            let (a, b) = bufs.split_at_mut(1);
            let mut io: [&mut [f32]; 2] = [&mut a[0], &mut b[0]];
            slot.process(&mut io, &gain[..end - start], &controls(), MODE, want)
        };
        if let Some((k, generation)) = events.build {
            pending = Some((k, generation, start.saturating_add(deliver_at)));
        }
        if events.collect {
            mailbox.collect();
        }
        for (o, b) in out.iter_mut().zip(bufs) {
            o.extend_from_slice(&b);
        }
        start = end;
    }
    (out, slot.late_swaps())
}

fn first_difference(a: &[Vec<f32>], b: &[Vec<f32>]) -> Option<usize> {
    a.iter()
        .zip(b)
        .filter_map(|(x, y)| {
            x.iter()
                .zip(y)
                .position(|(p, q)| p.to_bits() != q.to_bits())
        })
        .min()
}

fn delay() -> usize {
    (SWAP_DELAY_MS * 1e-3 * FS).round() as usize
}

/// The latency of the set swapped to (Driver A): how long after the swap starts the new set
/// is heard.
fn new_latency() -> usize {
    build_engine_set(key(PresetChoice::DriverA), 1, controls(), MODE)
        .unwrap()
        .latency_samples as usize
}

#[test]
fn realtime_swap_lands_swap_delay_after_the_change_whenever_the_set_arrives_in_time() {
    let timing = SwapTiming::new(false, FS);
    assert_eq!(
        timing,
        SwapTiming::Realtime {
            delay_samples: delay()
        }
    );
    let (reference, late) = run(timing, 256, true, 0);
    assert_eq!(late, 0);
    let (base, _) = run(timing, 256, false, 0);
    assert_eq!(
        first_difference(&reference, &base),
        Some(T + delay() + new_latency())
    );
    // Delivered later (but in time), with other block sizes: the same bits.
    for (block, deliver_at) in [(256, delay() / 2), (97, 0), (97, delay() - 97), (512, 1000)] {
        let (out, late) = run(timing, block, true, deliver_at);
        assert_eq!(late, 0, "block {block}, delivered at +{deliver_at}");
        assert_eq!(
            first_difference(&out, &reference),
            None,
            "block {block}, delivered at +{deliver_at}"
        );
    }
    // After the crossfade the new driver plays: it differs from the old one.
    let after = T + delay() + new_latency() + (SWAP_FADE_MS * 1e-3 * FS) as usize + 100;
    assert_ne!(reference[0][after..], base[0][after..]);
}

#[test]
fn a_late_realtime_set_swaps_at_the_first_block_after_delivery_and_is_counted() {
    let timing = SwapTiming::new(false, FS);
    let (base, _) = run(timing, 256, false, 0);
    let deliver_at = delay() + 300;
    let (out, late) = run(timing, 256, true, deliver_at);
    assert_eq!(late, 1);
    let first = first_difference(&out, &base).expect("a swap");
    // The first block start at or after T + deliver_at (blocks restart at T).
    let expect = T + deliver_at.div_ceil(256) * 256 + new_latency();
    assert_eq!(first, expect);
}

#[test]
fn offline_swap_lands_at_the_change_whatever_the_block_size() {
    let (base, _) = run(SwapTiming::Offline, 256, false, 0);
    let (out, late) = run(SwapTiming::Offline, 256, true, usize::MAX);
    assert_eq!(late, 0);
    assert_eq!(first_difference(&out, &base), Some(T + new_latency()));
    let (other, _) = run(SwapTiming::Offline, 61, true, usize::MAX);
    assert_eq!(
        first_difference(&other, &out),
        None,
        "block size changed the result"
    );
}
