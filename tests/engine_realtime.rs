//! Real-time contract of the Processor (issue 2):
//! - `process` and `reset` never allocate — a counting global allocator around them, across
//!   effect toggles, parameter changes, extreme values and every preset and enclosure;
//! - NaN never leaves the engine; a divergent state is reset and counted;
//! - block sizes 1, 17, 64, 511 give identical output; reset returns to the same output;
//! - strength 0 equals the effect switched off (the curve replaced by its rest value);
//! - switching an effect while audio runs makes no click;
//! - the meters agree with the rendered signals;
//! - a stereo pair stepping as two lanes (`process_pair`) equals two processors bit for bit;
//! - a fresh copy of a processor that has run renders as a new one, with meters of its own.

mod common;
use common::{mean, preset, rms};
use std::f64::consts::PI;
use voicecoil::engine::{process_pair, render_offline, Frame, Processor, ProcessorConfig};
use voicecoil::model::{Curve, Effect, Enclosure, Speaker, Strengths};

#[global_allocator]
static ALLOC: common::counting::Counting = common::counting::Counting;
use common::counting::allocations;

const FS: f64 = 48_000.0;

fn sine(n: usize, f: f64, amp: f64) -> Vec<f32> {
    (0..n)
        .map(|k| (amp * (2.0 * PI * f * k as f64 / FS).sin()) as f32)
        .collect()
}

fn every_speaker() -> Vec<Speaker> {
    let mut out = vec![preset("driver-a"), preset("driver-b"), preset("tweeter")];
    for spec in ["sealed 20L", "vented 50L 35Hz", "bandpass 10L 20L 60Hz"] {
        let mut s = preset("driver-b");
        s.enclosure = Enclosure::parse(spec).unwrap();
        out.push(s);
    }
    out
}

#[test]
fn process_and_reset_never_allocate_and_never_emit_nan() {
    for spk in every_speaker() {
        let mut p = Processor::new(&spk, &ProcessorConfig::new(FS)).unwrap();
        let input = sine(4096, 73.0, 1.0);
        let mut out = vec![Frame::default(); 4096];
        let extremes = [0.0, 1.0, 8.0, 1e3, 1e9, f64::NAN, f64::INFINITY, -1e9];
        let n = allocations(|| {
            for (k, chunk) in input.chunks(256).enumerate() {
                let e = Effect::ALL[k % Effect::ALL.len()];
                p.set_strength(e, if k % 2 == 0 { 0.0 } else { 1.0 });
                p.set_drive_gain(extremes[k % extremes.len()]);
                p.set_coil_shift_m(extremes[(k + 3) % extremes.len()] * 1e-3);
                let o = &mut out[..chunk.len()];
                p.process(chunk, o);
                if k == 7 {
                    p.reset();
                }
            }
            // Every effect off: when the ramp ends the processor reads its step off the
            // integrator as one matrix and steps that (engine::linear_step), extremes too.
            p.set_strengths(Strengths::none());
            for (k, chunk) in input.chunks(256).enumerate() {
                p.set_drive_gain(extremes[k % extremes.len()]);
                p.process(chunk, &mut out[..chunk.len()]);
            }
            let mut nan_in = [0.0f32; 64];
            nan_in[3] = f32::NAN;
            nan_in[9] = f32::INFINITY;
            p.process(&nan_in, &mut out[..64]);
        });
        assert_eq!(n, 0, "{}: {n} allocations in process/reset", spk.name());
        assert!(
            out.iter().all(|f| [
                f.voltage,
                f.current,
                f.displacement,
                f.velocity,
                f.pressure,
                f.temperature_rise
            ]
            .iter()
            .all(|v| v.is_finite())),
            "{}: non-finite output",
            spk.name()
        );
    }
}

#[test]
fn a_divergent_state_is_reset_and_counted() {
    let spk = preset("driver-b");
    let mut p = Processor::new(&spk, &ProcessorConfig::new(FS)).unwrap();
    p.set_drive_gain(5e4);
    p.snap_controls();
    let input = sine(4800, 100.0, 1.0);
    let mut out = vec![Frame::default(); input.len()];
    p.process(&input, &mut out);
    assert!(p.meters().divergence_count() > 0, "50 kV must diverge");
    assert!(out
        .iter()
        .all(|f| f.current.is_finite() && f.pressure.is_finite()));
    // and it recovers at a sane drive
    p.set_drive_gain(1.0);
    p.snap_controls();
    p.reset();
    p.process(&input, &mut out);
    let count = p.meters().divergence_count();
    p.process(&input, &mut out);
    assert_eq!(p.meters().divergence_count(), count);
    assert!(rms(&out.iter().map(|f| f.current).collect::<Vec<_>>()) > 0.01);
}

fn run_blocks(spk: &Speaker, input: &[f32], block: usize) -> Vec<Frame> {
    let mut p = Processor::new(spk, &ProcessorConfig::new(FS)).unwrap();
    let mut out = vec![Frame::default(); input.len()];
    let mut start = 0;
    while start < input.len() {
        let end = (start + block).min(input.len());
        // A control change at a fixed sample index, whatever the block size.
        if start <= 2000 && 2000 < end {
            p.process(&input[start..2000], &mut out[start..2000]);
            p.set_strength(Effect::Bl, 0.3);
            p.set_drive_gain(1.5);
            p.process(&input[2000..end], &mut out[2000..end]);
        } else {
            p.process(&input[start..end], &mut out[start..end]);
        }
        start = end;
    }
    out
}

#[test]
fn block_size_does_not_change_the_output() {
    let spk = preset("driver-a");
    let input = sine(6000, 55.0, 9.0);
    let reference = run_blocks(&spk, &input, 64);
    for block in [1, 17, 511] {
        assert_eq!(
            run_blocks(&spk, &input, block),
            reference,
            "block size {block}"
        );
    }
}

#[test]
fn reset_returns_to_the_same_output() {
    let spk = preset("driver-b");
    let input = sine(5000, 40.0, 6.0);
    let mut p = Processor::new(&spk, &ProcessorConfig::new(FS)).unwrap();
    let mut a = vec![Frame::default(); input.len()];
    let mut b = a.clone();
    p.process(&input, &mut a);
    p.reset();
    p.process(&input, &mut b);
    assert_eq!(a, b);
}

#[test]
fn a_fresh_copy_renders_as_a_new_processor_and_meters_apart() {
    // The oracle is `Processor::new` with the same controls: a copy taken from a processor
    // that has run (state moved, a divergence limit set) must start from rest like it.
    let spk = preset("driver-a");
    let input = sine(5000, 70.0, 15.0);
    let run = |p: &mut Processor| {
        let mut out = vec![Frame::default(); input.len()];
        p.process(&input, &mut out);
        out
    };
    let mut used = Processor::new(&spk, &ProcessorConfig::new(FS)).unwrap();
    used.set_strength(Effect::Kms, 0.4);
    used.set_divergence_limit(Some(1));
    run(&mut used);
    let before = used.meters().peak_excursion_m();
    let mut new = Processor::new(&spk, &ProcessorConfig::new(FS)).unwrap();
    new.set_strength(Effect::Kms, 0.4);
    new.snap_controls();
    let mut copy = used.fresh_copy();
    assert_eq!(run(&mut copy), run(&mut new));
    assert!(copy.meters().peak_excursion_m() > 0.0);
    assert_eq!(
        used.meters().peak_excursion_m(),
        before,
        "the copy wrote to the original's meters"
    );
    assert!(!std::sync::Arc::ptr_eq(&copy.meters(), &used.meters()));
}

#[test]
fn strength_zero_equals_the_curve_replaced_by_its_rest_value() {
    let spk = preset("driver-a");
    let input = sine(9600, 45.0, 12.0);
    let cfg = ProcessorConfig::new(FS);
    type Flatten = Box<dyn Fn(&mut Speaker)>;
    let cases: Vec<(Effect, Flatten)> = vec![
        (
            Effect::Bl,
            Box::new(|s: &mut Speaker| s.bl = Curve::constant(s.bl.rest())),
        ),
        (
            Effect::Kms,
            Box::new(|s: &mut Speaker| s.kms = Curve::constant(s.kms.rest())),
        ),
        (
            Effect::Le,
            Box::new(|s: &mut Speaker| s.le = Curve::constant(s.le.rest())),
        ),
        (
            Effect::FluxModulation,
            Box::new(|s: &mut Speaker| s.bf = Curve::constant(0.0)),
        ),
        (
            Effect::Heating,
            Box::new(|s: &mut Speaker| s.thermal.alpha_per_k = 0.0),
        ),
    ];
    for (effect, flatten) in cases {
        // The reluctance force follows the curves' slopes whatever the Le strength, so for Le
        // both runs leave it out.
        let base = if effect == Effect::Le {
            Strengths::all().with(Effect::Reluctance, 0.0)
        } else {
            Strengths::all()
        };
        let off = render_offline(&spk, &cfg, base.with(effect, 0.0), &input).unwrap();
        let mut flat = spk.clone();
        flatten(&mut flat);
        let replaced = render_offline(&flat, &cfg, base, &input).unwrap();
        let diff: Vec<f64> = off
            .iter()
            .zip(&replaced)
            .map(|(a, b)| a.current - b.current)
            .collect();
        let scale = rms(&off.iter().map(|f| f.current).collect::<Vec<_>>());
        assert!(
            rms(&diff) < 1e-12 * scale.max(1.0),
            "{effect}: strength 0 differs from a flat curve"
        );
        // and the effect matters at this level, so the comparison is not vacuous
        let on = render_offline(&spk, &cfg, Strengths::all(), &input).unwrap();
        // (for Le the comparison is against "all", so it includes the reluctance change)
        let d_on: Vec<f64> = on
            .iter()
            .zip(&off)
            .map(|(a, b)| a.current - b.current)
            .collect();
        assert!(rms(&d_on) > 1e-6 * scale, "{effect} has no effect at 12 V");
    }
}

/// Energy above 4 kHz in a Hann-windowed 2048-sample window centred at `centre` (naive DFT).
fn hf_energy(x: &[f64], centre: usize) -> f64 {
    let n = 2048;
    let start = centre - n / 2;
    let w: Vec<f64> = (0..n)
        .map(|k| x[start + k] * (0.5 - 0.5 * (2.0 * PI * k as f64 / n as f64).cos()))
        .collect();
    let k0 = (4000.0 / FS * n as f64) as usize;
    (k0..n / 2)
        .map(|k| {
            let (mut re, mut im) = (0.0, 0.0);
            for (j, v) in w.iter().enumerate() {
                let a = 2.0 * PI * (k * j) as f64 / n as f64;
                re += v * a.cos();
                im -= v * a.sin();
            }
            re * re + im * im
        })
        .sum()
}

fn toggled(smoothing_ms: f64, effect: Effect) -> (Vec<f64>, Vec<f64>) {
    let spk = preset("driver-a");
    let input = sine(48_000, 30.0, 8.0);
    let mut cfg = ProcessorConfig::new(FS);
    cfg.smoothing_ms = smoothing_ms;
    let mut p = Processor::new(&spk, &cfg).unwrap();
    let mut out = vec![Frame::default(); input.len()];
    let t = 24_000;
    p.process(&input[..t], &mut out[..t]);
    p.set_strength(effect, 0.0);
    p.process(&input[t..], &mut out[t..]);
    let steady = render_offline(&spk, &cfg, Strengths::without(effect), &input).unwrap();
    let latency = p.latency_samples();
    (
        out[latency..].iter().map(|f| f.pressure).collect(),
        steady.iter().map(|f| f.pressure).collect(),
    )
}

/// HF energy (above 4 kHz) around the switch relative to the window's total energy, in dB.
fn click_db(x: &[f64], centre: usize) -> f64 {
    let n = 2048;
    let total: f64 = x[centre - n / 2..centre + n / 2]
        .iter()
        .map(|v| v * v)
        .sum::<f64>()
        * n as f64
        * 0.375;
    10.0 * (hf_energy(x, centre) / total).log10()
}

#[test]
fn switching_an_effect_while_audio_runs_makes_no_click() {
    // A 30 Hz tone at 8 V (±5 mm; its harmonics above 4 kHz are far below −100 dB) with an
    // effect switched off at t = 0.5 s. With 20 ms smoothing the energy above 4 kHz around the
    // switch stays below −90 dB of the window's energy; switched without smoothing the step
    // in the force is a click well above that (shown for Bl(x): about −54 dB), so the measure can
    // fail.
    let t = 24_000;
    for effect in [Effect::Bl, Effect::Kms, Effect::Le, Effect::Doppler] {
        let (smooth, steady) = toggled(20.0, effect);
        let e_smooth = click_db(&smooth, t + 480);
        let e_steady = click_db(&steady, t + 480);
        println!("{effect}: HF around the switch {e_smooth:.1} dB (steady {e_steady:.1} dB)");
        assert!(
            e_smooth < -90.0,
            "{effect}: click with smoothing ({e_smooth:.1} dB)"
        );
        // The toggled output converges to the offline output with that effect off.
        let tail = 40_000..47_000;
        let d: Vec<f64> = tail.clone().map(|k| smooth[k] - steady[k]).collect();
        let rel = rms(&d) / rms(&steady[tail]);
        assert!(
            rel < 0.02,
            "{effect}: toggled output does not converge ({rel:.3})"
        );
    }
    let (hard, _) = toggled(0.0, Effect::Bl);
    let e_hard = click_db(&hard, t + 480);
    println!("bl: HF around an unsmoothed switch {e_hard:.1} dB");
    assert!(
        e_hard > -80.0,
        "an unsmoothed switch should click ({e_hard:.1} dB)"
    );
}

#[test]
fn meters_agree_with_the_rendered_signals() {
    let spk = preset("driver-b");
    let input = sine(96_000, 30.0, 8.0);
    let mut p = Processor::new(&spk, &ProcessorConfig::new(FS)).unwrap();
    let meters = p.meters();
    let mut out = vec![Frame::default(); input.len()];
    for (i, o) in input.chunks(512).zip(out.chunks_mut(512)) {
        p.process(i, o);
    }
    let tail = &out[out.len() - 24_000..];
    let x: Vec<f64> = tail.iter().map(|f| f.displacement).collect();
    let i: Vec<f64> = tail.iter().map(|f| f.current).collect();
    let peak = x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let dc = mean(&x);
    println!(
        "meters: peak {:.3} mm (signal {:.3}), dc {:.3} mm (signal {:.3}), rms i {:.3} A (signal {:.3}), T {:.3} K, out of range {}",
        meters.peak_excursion_m() * 1e3, peak * 1e3, meters.dc_excursion_m() * 1e3, dc * 1e3,
        meters.rms_current_a(), rms(&i), meters.temperature_rise_k(), meters.out_of_range()
    );
    assert!((meters.peak_excursion_m() - peak).abs() < 0.03 * peak);
    assert!((meters.dc_excursion_m() - dc).abs() < 0.05 * dc.abs() + 0.02e-3);
    assert!((meters.rms_current_a() - rms(&i)).abs() < 0.03 * rms(&i));
    // The meter shows the coil now; the last frame lags it by the latency (~1 ms, ≪ 1 mK here).
    assert!((meters.temperature_rise_k() - tail.last().unwrap().temperature_rise).abs() < 1e-3);
    assert!(
        dc > 0.3e-3,
        "Driver B at 8 V, 30 Hz has a positive DC displacement"
    );
    // 8 V at 30 Hz drives Driver B to about ±11 mm: inside its ±12 mm curves.
    assert_eq!(meters.out_of_range(), peak > 0.012);
    assert_eq!(meters.divergence_count(), 0);
}

/// The outputs of lanes a and b.
type Stereo = (Vec<Frame>, Vec<Frame>);
/// As a pair, one by one, the pair's allocation count, whether they paired at the start.
type PairRun = (Stereo, Stereo, usize, bool);

/// Runs `a`, `b` as a pair and `a1`, `b1` (built alike) one by one over the same blocks, with
/// the same automation, and returns both results and the pair's allocation count. In block
/// 9 the strengths start to move; from block 30 to 70 lane `a` is driven at 50 kV (it
/// diverges and is reset, `b` must not notice).
fn pair_and_single(spk: &Speaker, strengths_b: Strengths) -> PairRun {
    let cfg = ProcessorConfig::new(FS);
    let make = |strengths: Strengths, volts: f64| {
        let mut p = Processor::new(spk, &cfg).unwrap();
        p.set_strengths(strengths);
        p.set_drive_gain(volts);
        p.snap_controls();
        p
    };
    let (mut a, mut a1) = (make(Strengths::all(), 10.0), make(Strengths::all(), 10.0));
    let (mut b, mut b1) = (make(strengths_b, 4.0), make(strengths_b, 4.0));
    let paired = a.can_pair(&b);
    let n = 6_000;
    let in_a = sine(n, 73.0, 1.0);
    let in_b: Vec<f32> = sine(n, 1_234.0, 0.7)
        .iter()
        .zip(sine(n, 41.0, 0.3))
        .map(|(x, y)| x + y)
        .collect();
    let mut pair = (vec![Frame::default(); n], vec![Frame::default(); n]);
    let mut single = (vec![Frame::default(); n], vec![Frame::default(); n]);
    let mut allocs = 0;
    let (mut start, mut block) = (0, 0);
    while start < n {
        let end = (start + [64, 37, 100, 1][block % 4]).min(n);
        for p in [&mut a, &mut b, &mut a1, &mut b1] {
            if block == 9 {
                p.set_strength(Effect::Le, 0.3);
                p.set_coil_shift_m(0.5e-3);
            }
        }
        let volts_a = if (30..70).contains(&block) { 5e4 } else { 10.0 };
        a.set_drive_gain(volts_a);
        a1.set_drive_gain(volts_a);
        let r = start..end;
        allocs += allocations(|| {
            process_pair(
                &mut a,
                &mut b,
                &in_a[r.clone()],
                &in_b[r.clone()],
                &mut pair.0[r.clone()],
                &mut pair.1[r.clone()],
            )
        });
        a1.process(&in_a[r.clone()], &mut single.0[r.clone()]);
        b1.process(&in_b[r.clone()], &mut single.1[r.clone()]);
        start = end;
        block += 1;
    }
    assert!(
        a.meters().divergence_count() > 0,
        "lane a must diverge at 50 kV"
    );
    assert_eq!(
        a.meters().divergence_count(),
        a1.meters().divergence_count()
    );
    assert_eq!(b.meters().divergence_count(), 0, "lane b must not diverge");
    assert_eq!(
        a.meters().peak_excursion_m(),
        a1.meters().peak_excursion_m()
    );
    assert_eq!(
        b.meters().peak_excursion_m(),
        b1.meters().peak_excursion_m()
    );
    (pair, single, allocs, paired)
}

#[test]
fn a_stereo_pair_equals_two_processors_bit_for_bit() {
    for spk in every_speaker() {
        let (pair, single, allocs, paired) = pair_and_single(&spk, Strengths::all());
        assert!(
            paired,
            "{}: equal processors must step as a pair",
            spk.name()
        );
        assert_eq!(allocs, 0, "{}: the pair allocated", spk.name());
        for (lane, (p, s)) in [(&pair.0, &single.0), (&pair.1, &single.1)]
            .into_iter()
            .enumerate()
        {
            let first = p.iter().zip(s).position(|(p, s)| p != s);
            assert_eq!(first, None, "{}: lane {lane} differs", spk.name());
        }
        assert!(pair.1.iter().any(|f| f.pressure != 0.0));
    }
}

#[test]
fn processors_with_different_controls_run_one_after_the_other() {
    let spk = preset("driver-b");
    let mut b_strengths = Strengths::all();
    b_strengths.set(Effect::Bl, 0.0);
    let (pair, single, allocs, paired) = pair_and_single(&spk, b_strengths);
    assert!(!paired, "different strengths cannot share one step");
    assert_eq!(allocs, 0);
    assert!(pair == single);
}
