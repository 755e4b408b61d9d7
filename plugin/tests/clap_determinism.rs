//! Two renders of the same automation are the same file: two instances of the BUILT `.clap`,
//! fed the same random parameter events (driver, enclosure and quality switches included)
//! block-interleaved, produce bit-identical output, offline (CLAP `render` extension) and in
//! real time when the builder thread delivers in time; and an engine swap lands at the
//! documented sample: offline at the change, in real time `SWAP_DELAY_MS` after it.

mod common;
use common::automation::*;
use common::signals::*;
use common::*;
use std::time::Duration;
use voicecoil_plugin::clap_param_id;
use voicecoil_plugin::swap::SWAP_DELAY_MS;

/// 2 s at [`FS`].
const N: usize = 96_000;

fn stereo_tone(n: usize) -> Vec<Vec<f32>> {
    let a = sine(55.0, 0.8, n);
    let b = sine(2_000.0, 0.3, n);
    vec![
        a.iter().zip(&b).map(|(x, y)| x + y).collect(),
        sine(80.0, 0.9, n),
    ]
}

/// Random block sizes (1..=`max`) covering `n` frames.
fn random_blocks(rng: &mut Rng, n: usize, max: u64) -> Vec<std::ops::Range<usize>> {
    let mut blocks = Vec::new();
    let mut start = 0;
    while start < n {
        let end = (start + 1 + rng.below(max) as usize).min(n);
        blocks.push(start..end);
        start = end;
    }
    blocks
}

/// `count` random events at random frames of `0..n` over the parameters `ids`.
fn random_events(
    rng: &mut Rng,
    host: &Host,
    ids: &[&str],
    count: usize,
    n: usize,
) -> Vec<ParamChange> {
    let mut events: Vec<ParamChange> = (0..count)
        .map(|_| {
            let id = ids[rng.below(ids.len() as u64) as usize];
            let p = host.param(clap_param_id(id));
            ParamChange {
                time: rng.below(n as u64) as u32,
                id: p.id,
                value: random_value(rng, p.max, p.stepped),
            }
        })
        .collect();
    events.sort_by_key(|e| e.time);
    events
}

/// Runs two fresh instances (`offline` render mode or real time) over `input` in `blocks`,
/// block-interleaved: block k of the first, then block k of the second. After a block that
/// holds one of the frames in `pause_after`, the host waits `pause` (wall clock) before the
/// next, as a real-time host's clock would give the builder thread time.
fn run_two(
    offline: bool,
    input: &[Vec<f32>],
    blocks: &[std::ops::Range<usize>],
    changes: &[ParamChange],
    pause_after: &[usize],
    pause: Duration,
) -> [Vec<Vec<f32>>; 2] {
    let mut instances: Vec<Active> = (0..2)
        .map(|_| {
            let mut host = Host::load();
            host.set_offline(offline);
            host.activate(FS, 512, 2)
        })
        .collect();
    let mut outs = [vec![Vec::new(); 2], vec![Vec::new(); 2]];
    for b in blocks {
        for (active, out) in instances.iter_mut().zip(outs.iter_mut()) {
            let o = active.process_range(input, b.clone(), changes);
            for (dst, src) in out.iter_mut().zip(o) {
                dst.extend_from_slice(&src);
            }
        }
        if pause_after.iter().any(|t| b.contains(t)) {
            std::thread::sleep(pause);
        }
    }
    for a in instances {
        a.deactivate();
    }
    outs
}

/// How two outputs differ: (differing samples, max |difference|, first differing frame).
fn difference(a: &[Vec<f32>], b: &[Vec<f32>]) -> (usize, f32, Option<usize>) {
    let (mut count, mut max, mut first) = (0, 0.0f32, None::<usize>);
    for (ca, cb) in a.iter().zip(b) {
        for (k, (x, y)) in ca.iter().zip(cb).enumerate() {
            if x.to_bits() != y.to_bits() {
                count += 1;
                max = max.max((x - y).abs());
                first = Some(first.map_or(k, |f| f.min(k)));
            }
        }
    }
    (count, max, first)
}

/// Offline: 2,000 random events over every parameter (driver, enclosure, quality included)
/// in 2 s, random block sizes, two instances block-interleaved: bit-identical.
#[test]
fn offline_renders_of_the_same_automation_are_bit_identical() {
    require_bundle!();
    let mut rng = Rng::new(0xD1CE_5EED);
    let host = Host::load();
    let changes = random_events(&mut rng, &host, &FROZEN_IDS, 2_000, N);
    drop(host);
    let rebuilds = changes
        .iter()
        .filter(|c| REBUILD_IDS.iter().any(|id| clap_param_id(id) == c.id))
        .count();
    let blocks = random_blocks(&mut rng, N, 512);
    let input = stereo_tone(N);
    let [a, b] = run_two(true, &input, &blocks, &changes, &[], Duration::ZERO);
    let (count, max, first) = difference(&a, &b);
    assert_eq!(
        count, 0,
        "{count} samples differ (max {max:e}, first at {first:?}); {rebuilds} switch events"
    );
    assert!(a[0].iter().all(|x| x.is_finite()));
}

/// Real time: 2,000 random events over the parameters that do not rebuild the engine, plus a
/// driver, enclosure or quality switch every 0.2 s, random block sizes, two instances
/// block-interleaved; the host pauses 300 ms after each switch (the builder delivers within
/// `SWAP_DELAY_MS` of audio): bit-identical.
#[test]
fn realtime_renders_are_bit_identical_when_the_builder_is_in_time() {
    require_bundle!();
    let mut rng = Rng::new(0x5EED_F717);
    let host = Host::load();
    let others: Vec<&str> = FROZEN_IDS
        .iter()
        .copied()
        .filter(|id| !REBUILD_IDS.contains(id))
        .collect();
    let mut changes = random_events(&mut rng, &host, &others, 2_000, N);
    let mut switches = Vec::new();
    for k in 1..10 {
        let t = k * 9_600 + rng.below(2_000) as usize;
        let id = REBUILD_IDS[rng.below(3) as usize];
        let p = host.param(clap_param_id(id));
        changes.push(ParamChange {
            time: t as u32,
            id: p.id,
            value: rng.below(p.max as u64 + 1) as f64,
        });
        switches.push(t);
    }
    changes.sort_by_key(|c| c.time);
    drop(host);
    let blocks = random_blocks(&mut rng, N, 512);
    let input = stereo_tone(N);
    let pause = Duration::from_millis(300);
    let [a, b] = run_two(false, &input, &blocks, &changes, &switches, pause);
    let (count, max, first) = difference(&a, &b);
    assert_eq!(
        count, 0,
        "{count} samples differ (max {max:e}, first at {first:?})"
    );
}

/// Where a driver switch lands: the output equals the no-switch output up to exactly the
/// documented sample and differs from it there: offline the new set's latency after the
/// change's frame, in real time `SWAP_DELAY_MS` later still (with the host pausing after the
/// change, so the builder is in time), whatever the block size.
#[test]
fn a_switch_lands_at_the_change_offline_and_swap_delay_later_in_real_time() {
    require_bundle!();
    let n = 24_000;
    let t = 5_003usize;
    let input = stereo_tone(n);
    let change = [ParamChange {
        time: t as u32,
        id: clap_param_id("preset"),
        value: 0.0, // Driver A
    }];
    let delay = (SWAP_DELAY_MS * 1e-3 * FS).round() as usize;
    // The old set plays alone for the new one's latency (it starts from rest), then fades.
    let heard =
        common::reference::plugin_latency(voicecoil_plugin::presets::PresetChoice::DriverA, FS);
    let run = |offline: bool, block: usize, changes: &[ParamChange]| {
        let blocks: Vec<_> = (0..n)
            .step_by(block)
            .map(|s| s..(s + block).min(n))
            .collect();
        let pause_after: &[usize] = if offline || changes.is_empty() {
            &[]
        } else {
            &[t]
        };
        let pause = Duration::from_millis(300);
        let [a, _] = run_two(offline, &input, &blocks, changes, pause_after, pause);
        a
    };
    for (offline, expect) in [(true, t + heard), (false, t + delay + heard)] {
        let mut firsts = Vec::new();
        for block in [256, 100] {
            let base = run(offline, block, &[]);
            let switched = run(offline, block, &change);
            let (_, _, first) = difference(&switched, &base);
            firsts.push(first);
        }
        let mode = if offline { "offline" } else { "real time" };
        assert_eq!(
            firsts,
            vec![Some(expect); 2],
            "{mode}: first frame that differs from the no-switch output, blocks 256 and 100"
        );
    }
}
