//! What the plugin's `process` runs per block (control changes, the model pair, output
//! forming with its crossfades and the linear model's start and stop, the compensation's and
//! the protection's start, fade and stop, meter publishing, the engine-set swap with its
//! crossfade and hand-back) never allocates: a counting global allocator sees zero
//! allocations on the audio thread across toggles, mode switches, extreme controls and
//! preset/enclosure/quality/look-ahead switches. Only the calling thread is counted, so the
//! "background" work (building and dropping engine sets) may allocate.
//! (The engine's own no-allocation test covers `Processor`; the nice-plug wrapper is covered
//! by nice-plug's `assert_process_allocs` feature in its debug builds.)

mod common;
use common::alloc::{counts, set_counting, Counting};
use std::sync::Arc;

#[global_allocator]
static GLOBAL: Counting = Counting;

use voicecoil::model::{Effect, Strengths};
use voicecoil_plugin::channel::ProtectionReading;
use voicecoil_plugin::channel::{ChannelEngine, Controls, OutputMode, ProtectionControls};
use voicecoil_plugin::meters::{ProtectionHold, UiMeters};
use voicecoil_plugin::params::{EnclosureChoice, OutputSignal, Quality};
use voicecoil_plugin::presets::PresetChoice;
use voicecoil_plugin::processor_config;
use voicecoil_plugin::swap::{build_engine_set, EngineKey, EngineSlot, Mailbox, SwapTiming};

#[test]
fn the_per_block_path_never_allocates() {
    let cfg = processor_config(48_000.0, Quality::Auto);
    let base = Controls {
        drive_v: 8.0,
        strengths: Strengths::all(),
        coil_shift_m: 0.0,
        compensate: false,
        compensation: Strengths::all(),
        protection: ProtectionControls::default(),
    };
    let modes = [
        OutputMode {
            signal: OutputSignal::Pressure,
            distortion_only: false,
            level_match: false,
        },
        OutputMode {
            signal: OutputSignal::Displacement,
            distortion_only: true,
            level_match: false,
        },
        OutputMode {
            signal: OutputSignal::Current,
            distortion_only: false,
            level_match: true,
        },
    ];
    let mut bank: Vec<Vec<ChannelEngine>> = PresetChoice::ALL
        .iter()
        .map(|p| {
            let spk = p.speaker().unwrap();
            (0..2)
                .map(|_| ChannelEngine::new(&spk, &spk, &cfg, base, modes[0], 512, 10.0).unwrap())
                .collect()
        })
        .collect();
    let meters = UiMeters::default();
    let gain = vec![0.5f32; 512];
    let mut io = vec![0.0f32; 512];
    let drives = [8.0, 100.0, 0.1, f64::NAN, 1e9, 30.0];
    let mut hold = ProtectionHold::default();
    let mut protected = 0.0f64;
    set_counting(true);
    for step in 0..60usize {
        let preset = step / 20;
        let mut c = base;
        c.drive_v = drives[step % drives.len()];
        c.coil_shift_m = if step % 3 == 0 { -0.01 } else { 0.004 };
        let e = Effect::ALL[step % Effect::ALL.len()];
        c.strengths = Strengths::all().with(e, if step % 2 == 0 { 0.0 } else { 0.5 });
        // The compensation on for two steps in four (starts, fades out, stops), one effect's
        // compensation strength moving.
        c.compensate = step % 4 < 2;
        c.compensation = Strengths::all().with(e, if step % 3 == 0 { 0.0 } else { 0.7 });
        // The protection on for three steps in five (starts from rest, fades out, stops),
        // with a limit low enough to act, limits and release moving, a thermal limit on and
        // off, and NaN.
        c.protection.on = step % 5 < 3;
        c.protection.x_limit_m = [0.5e-3, 2e-3, 8e-3, f64::NAN][step % 4];
        c.protection.dt_limit_k = [f64::INFINITY, 0.5, 40.0][step % 3];
        c.protection.release_ms = [200.0, 10.0, f64::NAN, 2000.0][step % 4];
        if step % 20 == 0 {
            for ch in &mut bank[preset] {
                ch.reset(&c);
            }
        }
        let block = 1 + (step * 37) % 512;
        for ch in &mut bank[preset] {
            for (k, x) in io[..block].iter_mut().enumerate() {
                *x = ((step * 512 + k) as f32 * 0.01).sin();
            }
            ch.apply(&c);
            // The mode changes every 3 steps: fades, linear-model starts and stops.
            ch.process(&mut io[..block], &gain[..block], modes[(step / 3) % 3]);
            assert!(io[..block].iter().all(|x| x.is_finite()));
        }
        meters.publish(bank[preset].iter().map(|c| c.meters()), 8.0, 0);
        let reading = bank[preset]
            .iter_mut()
            .fold(ProtectionReading::default(), |r, c| {
                r.worst(c.take_protection())
            });
        if c.protection.on {
            protected = protected.max(1.0 - reading.gain_min);
        }
        hold.publish(&meters, reading, block, 48_000.0);
    }
    set_counting(false);
    assert_eq!(counts().0, 0, "allocations on the per-block path");
    assert!(protected > 0.1, "the protection never acted: {protected}");
}

/// The audio-thread side of an engine swap: requests, hand-over, the 20 ms crossfade and the
/// hand-back, across preset, enclosure, quality, model-error and look-ahead switches with the
/// protection on (with mode changes during fades), allocate and free nothing on the audio
/// thread. The test thread plays the background
/// thread between blocks, with counting off.
#[test]
fn engine_swaps_never_allocate_on_the_audio_thread() {
    let mailbox = Arc::new(Mailbox::default());
    let mut slot = EngineSlot::new(mailbox.clone());
    let c = Controls {
        drive_v: 8.0,
        strengths: Strengths::all(),
        coil_shift_m: 0.0,
        compensate: false,
        compensation: Strengths::all(),
        // The protection runs in both sets (the look-ahead key changes its latency).
        protection: ProtectionControls {
            on: true,
            ..ProtectionControls::default()
        },
    };
    let mode = |k: usize| OutputMode {
        signal: if k % 4 == 3 {
            OutputSignal::Displacement
        } else {
            OutputSignal::Pressure
        },
        distortion_only: k % 2 == 1,
        level_match: k % 3 == 2,
    };
    let key0 = EngineKey {
        preset: PresetChoice::DriverB,
        enclosure: EnclosureChoice::Preset,
        quality: Quality::Auto,
        sample_rate_hz: 48_000.0,
        channels: 2,
        max_block: 256,
        mismatch_pct: 0.0,
        lookahead_ms: voicecoil_plugin::params::PROTECT_LOOKAHEAD_DEFAULT_MS,
    };
    slot.install(
        build_engine_set(key0, 1, c, mode(0)).unwrap(),
        SwapTiming::new(false, 48_000.0),
    );
    let wants = [
        key0,
        EngineKey {
            preset: PresetChoice::DriverA,
            ..key0
        },
        EngineKey {
            enclosure: EnclosureChoice::Vented,
            ..key0
        },
        EngineKey {
            quality: Quality::Eco,
            ..key0
        },
        EngineKey {
            enclosure: EnclosureChoice::Sealed,
            preset: PresetChoice::Tweeter,
            ..key0
        },
        EngineKey {
            mismatch_pct: 5.0,
            ..key0
        },
        EngineKey {
            lookahead_ms: 25.0,
            ..key0
        },
    ];
    let gain = vec![1.0f32; 256];
    let mut bufs = vec![vec![0.0f32; 256]; 2];
    let (mut swaps, mut latency_changes) = (0, 0);
    let mut last_generation = 1;
    for step in 0..400usize {
        let want = wants[(step / 40) % wants.len()];
        let block = 64 + (step * 29) % 192;
        for (ch, b) in bufs.iter_mut().enumerate() {
            for (k, x) in b[..block].iter_mut().enumerate() {
                *x = ((step * 256 + k) as f32 * 0.013 + ch as f32).sin();
            }
        }
        let m = mode(step / 7);
        set_counting(true);
        let events = {
            let mut io: [&mut [f32]; 2] = {
                let (a, b) = bufs.split_at_mut(1);
                [&mut a[0][..block], &mut b[0][..block]]
            };
            slot.process(&mut io, &gain[..block], &c, m, want)
        };
        set_counting(false);
        assert!(bufs
            .iter()
            .all(|b| b[..block].iter().all(|x| x.is_finite())));
        // The background thread's part.
        if let Some((key, generation)) = events.build {
            mailbox.deliver(Box::new(build_engine_set(key, generation, c, m).unwrap()));
        }
        if events.collect {
            mailbox.collect();
        }
        if events.latency_changed.is_some() {
            latency_changes += 1;
        }
        let generation = slot.current().unwrap().generation;
        if generation != last_generation {
            swaps += 1;
            last_generation = generation;
            assert_eq!(slot.current().unwrap().key, want);
        }
    }
    assert_eq!(counts(), (0, 0), "allocations / frees on the audio thread");
    assert!(swaps >= 9, "only {swaps} swaps");
    // Eco (Factor(1)) has one sample more latency: two changes per cycle through it.
    assert!(latency_changes >= 2, "latency never changed");
}
