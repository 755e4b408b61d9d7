//! The protection's meters through the plugin's CLAP entry (the nice-plug wrapper and the
//! plugin compiled into this test, `Host::load_in_process`, so that the instance's meters can
//! be read; no bundle needed): off they rest; on, with an excursion limit a tone passes, the
//! speaker stays inside the limit, the predicted excursion meter reads near it and the gain
//! reduction shows; a thermal limit shows its ratio; off again they rest.

mod common;
use common::signals::{sine, FS};
use common::*;
use std::sync::atomic::Ordering;
use voicecoil_plugin::clap_param_id;

/// Runs `input` (both channels) in blocks of 256 with `changes`, and returns the three
/// protection meters after each block: (gain reduction dB, x ratio, ΔT ratio), and the
/// output of channel 0.
fn meter_trace(
    active: &mut Active,
    meters: &voicecoil_plugin::meters::UiMeters,
    input: &[f32],
    changes: &[ParamChange],
) -> (Vec<(f32, f32, f32)>, Vec<f32>) {
    let stereo = vec![input.to_vec(), input.to_vec()];
    let mut trace = Vec::new();
    let mut out = Vec::new();
    for start in (0..input.len()).step_by(256) {
        let end = (start + 256).min(input.len());
        out.extend(
            active
                .process_range(&stereo, start..end, changes)
                .swap_remove(0),
        );
        let r = Ordering::Relaxed;
        trace.push((
            meters.protection_reduction_db.load(r),
            meters.protection_excursion_ratio.load(r),
            meters.protection_temperature_ratio.load(r),
        ));
    }
    (trace, out)
}

#[test]
fn protection_meters_show_the_held_limit_and_the_gain_it_took() {
    let host = Host::load_in_process();
    let meters = voicecoil_plugin::meters::live_meters()
        .pop()
        .expect("the instance's meters");
    let mut active = host.activate(FS, 512, 2);
    // Driver B at 8 V per full scale, 45 Hz at 0.8: about 5 mm peak unprotected.
    let n = FS as usize;
    let tone = sine(45.0, 0.8, n);

    let (off, _) = meter_trace(&mut active, &meters, &tone, &[]);
    assert!(
        off.iter().all(|m| *m == (0.0, 0.0, 0.0)),
        "meters move while the protection is off: {:?}",
        off.iter().find(|m| **m != (0.0, 0.0, 0.0))
    );

    // On, with a 1.68 mm limit (CLAP 0.2), no thermal limit; the output is the displacement
    // (1 = 10 mm).
    let limit_mm = 1.68;
    let on = [
        ParamChange {
            time: 0,
            id: clap_param_id("signal"),
            value: 1.0,
        },
        ParamChange {
            time: 0,
            id: clap_param_id("prot_on"),
            value: 1.0,
        },
        ParamChange {
            time: 0,
            id: clap_param_id("prot_x_mm"),
            value: 0.2,
        },
    ];
    let (trace, out) = meter_trace(&mut active, &meters, &tone, &on);
    // After the 20 ms fade-in and the hold of its start (2 × 100 ms).
    let settle = (0.25 * FS) as usize;
    let settled = &trace[settle / 256..];
    let reduction = settled.iter().map(|m| m.0).fold(f32::INFINITY, f32::min);
    let x_ratio = settled.iter().map(|m| m.1).fold(0.0f32, f32::max);
    let peak_mm = out[settle..].iter().fold(0.0f32, |m, x| m.max(x.abs())) * 10.0;
    eprintln!(
        "smallest held reduction {reduction:.2} dB, largest held predicted x/limit \
         {x_ratio:.3}, speaker's peak {peak_mm:.3} mm (limit {limit_mm} mm)"
    );
    assert!(reduction > 1.0, "gain reduction {reduction} dB");
    // The speaker stays inside the limit (measured 0.95 of it) ...
    assert!(
        peak_mm <= limit_mm,
        "the speaker's peak {peak_mm} mm passes the {limit_mm} mm limit"
    );
    // ... and so does the meter, `Protector::excursion_ratio`: the accepted prediction of the
    // sample going out, held at the margin (0.97).
    assert!(
        x_ratio > 0.8 && x_ratio <= 0.975,
        "predicted excursion / limit {x_ratio}"
    );
    assert!(settled.iter().all(|m| m.2 == 0.0), "no thermal limit set");

    // A thermal limit of 10 K (CLAP 0): its ratio shows.
    let thermal = [ParamChange {
        time: 0,
        id: clap_param_id("prot_dt_k"),
        value: 0.0,
    }];
    let (trace, _) = meter_trace(&mut active, &meters, &tone, &thermal);
    let t_ratio = trace.last().unwrap().2;
    assert!(t_ratio > 0.0 && t_ratio.is_finite(), "ΔT / limit {t_ratio}");

    // Off again: after the fade-out and the hold the meters rest.
    let off = [ParamChange {
        time: 0,
        id: clap_param_id("prot_on"),
        value: 0.0,
    }];
    let (trace, _) = meter_trace(&mut active, &meters, &tone, &off);
    assert_eq!(*trace.last().unwrap(), (0.0, 0.0, 0.0));
    active.deactivate();
}
