//! Switching effects while a tone plays (no click, convergence to the offline render with the
//! effect off) and random automation (no NaN/Inf, no panic), through the BUILT `.clap`.

mod common;
use common::reference::*;
use common::signals::*;
use common::*;
use voicecoil::engine::{render_offline, Processor, ProcessorConfig};
use voicecoil::model::{Effect, Strengths};
use voicecoil_plugin::params::Quality;
use voicecoil_plugin::presets::PresetChoice;
use voicecoil_plugin::{clap_param_id, processor_config};

/// The switch happens here (samples).
const SWITCH: usize = 19_200;
/// Total length (samples): 1 s.
const N: usize = 48_000;

/// How much more energy above 5 kHz than the steady states the switch's window may hold
/// (+10 dB).
const CLICK_BOUND: f64 = 10.0;

/// The window around the switch where a click would be: 5 ms before to 45 ms after.
fn around_switch(x: &[f32]) -> &[f32] {
    &x[SWITCH - 240..SWITCH + 2160]
}

/// The same tone with `effect` switched off at `SWITCH`, run through a bare Processor with
/// `smoothing_ms` (0 = an unsmoothed, clicking switch), latency not removed.
fn processor_switch(effect: Effect, smoothing_ms: f64, input: &[f32]) -> Vec<f32> {
    let speaker = PresetChoice::DriverB.speaker().unwrap();
    let cfg = ProcessorConfig {
        smoothing_ms,
        ..processor_config(FS, Quality::Auto)
    };
    let mut p = Processor::new(&speaker, &cfg).unwrap();
    p.set_drive_gain(8.0);
    p.snap_controls();
    let mut frames = vec![Default::default(); input.len()];
    p.process(&input[..SWITCH], &mut frames[..SWITCH]);
    p.set_strength(effect, 0.0);
    p.process(&input[SWITCH..], &mut frames[SWITCH..]);
    frames.iter().map(|f| f.pressure as f32).collect()
}

/// For each effect, switched off at 0.4 s while a 45 Hz, 8 V tone plays on Driver B:
/// - no click: the energy above 5 kHz in the 50 ms around the switch is at most
///   [`CLICK_BOUND`]× the larger of the two steady states' (plus 1e-9 of the window's energy,
///   for states whose HF is ~0). Measured: Bl 7.6×, Kms 3.6× (its stiffness change moves the
///   coil), the others within 1.03×. The Bl ramp's HF depends on the tone's phase when it
///   lands, which the plugin's latency sets: a bare Processor switching Bl over 20 ms gives
///   0.1× … 28× over one period of the tone (at the plugin's earlier 66 samples of latency the
///   plugin measured 2.8×). An unsmoothed Bl(x) switch through a bare Processor gives 6900×
///   (asserted > 100× the bound), so the bound does catch a click;
/// - convergence: 0.4 s after the switch the output equals `render_offline` with the effect
///   off to −50 dB of the peak (the slowest is Kms: the DC offset of the asymmetric suspension
///   settles with its low-frequency time constant, 1.7e-2 after 50 ms, 1.0e-3 after 0.4 s).
#[test]
fn toggling_each_effect_is_click_free_and_converges_to_the_effect_off() {
    require_bundle!();
    let input = sine(45.0, 1.0, N);
    let speaker = PresetChoice::DriverB.speaker().unwrap();
    let cfg = processor_config(FS, Quality::Auto);
    let volts: Vec<f32> = input.iter().map(|x| x * 8.0).collect();
    let on = reference_pressure(PresetChoice::DriverB, FS, &input, &[]);
    let latency = Processor::new(&speaker, &cfg).unwrap().latency_samples()
        + compensation_latency(FS)
        + protection_latency(FS);
    let mut report = Vec::new();
    for effect in Effect::ALL {
        let id = format!("s_{}", effect.key());
        let changes = [Change::new(SWITCH, &id, 0.0)];
        let mut active = Host::load().activate(FS, 512, 1 + 1);
        let out = active.process_signal(
            &[input.clone(), input.clone()],
            256,
            &host_changes(&changes),
        )[0]
        .clone();
        active.deactivate();
        let off_frames =
            render_offline(&speaker, &cfg, Strengths::all().with(effect, 0.0), &volts).unwrap();
        let off: Vec<f32> = off_frames.iter().map(|f| f.pressure as f32).collect();
        // Latency: plugin output n is the state at input n − latency.
        let off_delayed: Vec<f32> = (0..N)
            .map(|n| if n >= latency { off[n - latency] } else { 0.0 })
            .collect();

        let total = around_switch(&out)
            .iter()
            .map(|v| f64::from(*v).powi(2))
            .sum::<f64>();
        let e_switch = hf_energy(around_switch(&out));
        let e_steady = hf_energy(around_switch(&on)).max(hf_energy(around_switch(&off_delayed)));
        let bound = CLICK_BOUND * e_steady + 1e-9 * total;
        report.push(format!(
            "{}: HF switch {e_switch:.3e} steady {e_steady:.3e}",
            effect.key()
        ));
        let diag = std::env::var("DIAG").is_ok();
        assert!(
            diag || e_switch <= bound,
            "{}: click: HF energy {e_switch:e} > bound {bound:e}",
            effect.key()
        );

        let e0 = SWITCH + 2400;
        let d_early = max_rel_diff(&out[e0..e0 + 2400], &off_delayed[e0..e0 + 2400]);
        let tail = SWITCH + 19_200;
        let d = max_rel_diff(&out[tail..], &off_delayed[tail..]);
        report.push(format!(
            "   converge: 50 ms after {d_early:.2e}, 0.4 s after {d:.2e}"
        ));
        assert!(
            diag || d < 3e-3,
            "{}: 0.4 s after the switch still {d:e} off the effect-off render",
            effect.key()
        );
    }
    eprintln!("{}", report.join("\n"));

    // The bound discriminates: an unsmoothed switch of Bl(x) clicks.
    let hard = processor_switch(Effect::Bl, 0.0, &input);
    let soft = processor_switch(Effect::Bl, 20.0, &input);
    let total = around_switch(&hard)
        .iter()
        .map(|v| f64::from(*v).powi(2))
        .sum::<f64>();
    let e_hard = hf_energy(around_switch(&hard));
    let e_soft = hf_energy(around_switch(&soft));
    let e_steady = hf_energy(around_switch(&on));
    eprintln!("bl hard {e_hard:.3e} soft {e_soft:.3e} steady {e_steady:.3e}");
    assert!(
        e_hard > 100.0 * (CLICK_BOUND * e_steady + 1e-9 * total),
        "an unsmoothed switch should exceed the bound by far"
    );
}

/// Thousands of random parameter events (every automatable parameter, extreme values
/// included), random block sizes: the output stays finite and the plugin never fails.
#[test]
fn random_automation_never_produces_nan_or_fails() {
    require_bundle!();
    let mut rng = common::automation::Rng::new(0x9E37_79B9_7F4A_7C15);
    let mut next = move || rng.next_u64();
    let ids: Vec<&str> = FROZEN_IDS.to_vec();
    let host = Host::load();
    let maxes: Vec<f64> = ids
        .iter()
        .map(|id| host.param(clap_param_id(id)).max)
        .collect();
    let mut active = host.activate(FS, 1024, 2);
    let n_total = 96_000;
    let input = [sine(55.0, 1.0, n_total), sine(2_000.0, 1.0, n_total)];
    let mut pos = 0;
    let mut events = 0;
    while pos < n_total {
        let block = 1 + (next() % 256) as usize;
        let block = block.min(n_total - pos);
        let mut changes = Vec::new();
        for _ in 0..(next() % 32) {
            let k = (next() % ids.len() as u64) as usize;
            let r = next() % 4;
            // Extremes half of the time, else uniform; stepped params get integer indices.
            let v = match r {
                0 => 0.0,
                1 => maxes[k],
                _ => {
                    let u = (next() % 1_000_001) as f64 / 1e6;
                    if maxes[k] > 1.0 {
                        (u * maxes[k]).round()
                    } else {
                        u
                    }
                }
            };
            changes.push(ParamChange {
                time: (next() % block as u64) as u32,
                id: clap_param_id(ids[k]),
                value: v,
            });
        }
        events += changes.len();
        let chunk = [
            input[0][pos..pos + block].to_vec(),
            input[1][pos..pos + block].to_vec(),
        ];
        let out = active.process(&chunk, &changes);
        for ch in &out {
            assert!(
                ch.iter().all(|x| x.is_finite()),
                "non-finite output at {pos}"
            );
        }
        pos += block;
    }
    assert!(events > 2_000, "only {events} events");
    active.deactivate();
}
