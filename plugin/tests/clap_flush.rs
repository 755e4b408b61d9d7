//! Parameters set through `params.flush` while the BUILT `.clap` is inactive (as a host does
//! when it loads a project or edits a stopped track) are applied exactly: every one reads
//! back what was sent (to f32), and the engine controls take the sent value from the first
//! sample, in a fresh instance and in one that was active before.

mod common;
use common::automation::Rng;
use common::signals::*;
use common::*;
use voicecoil::engine::{Output, Processor};
use voicecoil::model::Effect;
use voicecoil_plugin::clap_param_id;
use voicecoil_plugin::params::{Quality, PRESSURE_FULL_SCALE_PA};
use voicecoil_plugin::presets::PresetChoice;
use voicecoil_plugin::processor_config;

/// Every parameter, flushed while inactive with values a host may send (for continuous ones
/// 0.3 and 40 random values in 0..1, for stepped ones each index), reads back as sent: a
/// stepped one exactly, a continuous one to 1e-6 of its plain value (nice-plug keeps the
/// plain value as f32 and derives the normalised one from it: near 0 V the drive's v⁴ skew
/// is so flat that f32 cannot hold the normalised value better).
#[test]
fn every_parameter_flushed_while_inactive_reads_back_as_sent() {
    require_bundle!();
    let mut rng = Rng::new(0x00F1_0511);
    let mut host = Host::load();
    let params = host.params.clone();
    let mut worst = Vec::new();
    for p in &params {
        let values: Vec<f64> = if p.stepped {
            (0..=p.max as u64).map(|k| k as f64).collect()
        } else {
            std::iter::once(0.3)
                .chain((0..40).map(|_| rng.unit()))
                .collect()
        };
        let mut err = 0.0f64;
        for v in values {
            host.flush_inactive(&[(p.id, v)]);
            let got = host.param_value(p.id);
            err = err.max(if p.stepped {
                (got - v).abs()
            } else {
                let (a, b) = (plain_of(&p.name, got), plain_of(&p.name, v));
                (a - b).abs() / b.abs().max(1e-3)
            });
        }
        worst.push((p.name.clone(), err));
    }
    let bad: Vec<_> = worst.iter().filter(|(_, e)| *e > 1e-6).collect();
    assert!(
        bad.is_empty(),
        "read back differs from the value sent: {bad:?}"
    );
}

/// The plain value of CLAP value `v` of the continuous parameter named `name`, computed as
/// nice-plug maps the ranges in `plugin/src/params.rs` (in f32): drive `0.1 + 99.9 v⁴` V,
/// shift `−10 + 20 v` mm, output gain `−60 + 100 v` dB, excursion limit `0.5 + 29.5 v²` mm,
/// temperature limit `10 + 190 v` K, look-ahead `1 + 99 v²` ms, release `10 + 1990 v⁴` ms,
/// strengths `v`.
fn plain_of(name: &str, v: f64) -> f64 {
    let v = (v as f32).clamp(0.0, 1.0);
    f64::from(match name {
        "Drive" => v.powf(4.0) * 99.9 + 0.1,
        "Coil shift" => v * 20.0 - 10.0,
        "Output gain" => v * 100.0 - 60.0,
        "Excursion limit" => v.powf(2.0) * 29.5 + 0.5,
        "Temperature limit" => v * 190.0 + 10.0,
        "Look-ahead" => v.powf(2.0) * 99.0 + 1.0,
        "Release" => v.powf(4.0) * 1990.0 + 10.0,
        _ => v,
    })
}

/// Drive, every strength and the coil shift flushed while inactive to values off any step
/// grid: the output from the first sample equals the engine started with exactly those
/// plain values ([`plain_of`]) to 1e-6 of its peak; in a fresh instance and in one that was
/// activated, played and deactivated before the flush.
#[test]
fn engine_controls_flushed_while_inactive_apply_exactly_from_the_first_sample() {
    require_bundle!();
    let mut rng = Rng::new(0x00F1_0512);
    let drive = 0.3 + 0.4 * rng.unit();
    let shift = rng.unit();
    let strengths: Vec<(Effect, f64)> = Effect::ALL.iter().map(|e| (*e, rng.unit())).collect();
    let mut sent = vec![
        (clap_param_id("drive_v"), drive),
        (clap_param_id("shift_mm"), shift),
    ];
    for (e, v) in &strengths {
        sent.push((clap_param_id(&format!("s_{}", e.key())), *v));
    }
    let n = 4_800;
    let input = vec![sine(45.0, 0.9, n), sine(70.0, 0.6, n)];

    // The reference: the engine at exactly the plain values, from rest.
    let speaker = PresetChoice::DriverB.speaker().unwrap();
    let reference = |x: &[f32]| -> Vec<f32> {
        let mut p = Processor::new(&speaker, &processor_config(FS, Quality::Auto)).unwrap();
        p.set_outputs(&[Output::Pressure]);
        p.set_drive_gain(plain_of("Drive", drive));
        p.set_coil_shift_m(plain_of("Coil shift", shift) * 1e-3);
        for (e, v) in &strengths {
            p.set_strength(*e, plain_of("strength", *v));
        }
        p.snap_controls();
        let mut frames = vec![Default::default(); x.len()];
        p.process(
            &common::reference::through_stages_latency(x, FS),
            &mut frames,
        );
        frames
            .iter()
            .map(|f| (f.pressure / PRESSURE_FULL_SCALE_PA) as f32)
            .collect()
    };
    let expect: Vec<Vec<f32>> = input.iter().map(|x| reference(x)).collect();

    let mut fresh = Host::load();
    fresh.flush_inactive(&sent);
    let out_fresh = fresh.activate(FS, 256, 2).process_signal(&input, 256, &[]);

    let mut used = Host::load().activate(FS, 256, 2);
    used.process_signal(&input, 256, &[]);
    let mut used = used.deactivate();
    used.flush_inactive(&sent);
    let out_used = used.activate(FS, 256, 2).process_signal(&input, 256, &[]);

    for (name, out) in [("fresh", &out_fresh), ("used", &out_used)] {
        for ch in 0..2 {
            let d = common::reference::max_rel_diff(&out[ch], &expect[ch]);
            assert!(
                d < 1e-6,
                "{name} instance, channel {ch}: {d:e} off the engine"
            );
        }
    }
}
