//! Loads the BUILT `.clap` (target/bundled/voicecoil-plugin.clap) through clack-host and drives
//! it like a DAW: parameters, activation at several rates, sample-accurate automation, state.
//! Every output is checked against the engine run offline (tests/common/reference.rs).

mod common;
use common::reference::*;
use common::*;
use voicecoil::engine::render_offline;
use voicecoil::model::{Effect, Strengths};
use voicecoil_plugin::params::{Quality, PRESSURE_FULL_SCALE_PA};
use voicecoil_plugin::presets::PresetChoice;
use voicecoil_plugin::{clap_param_id, processor_config};

fn tone(sample_rate_hz: f64, n: usize, parts: &[(f64, f64)]) -> Vec<f32> {
    (0..n)
        .map(|i| {
            let t = i as f64 / sample_rate_hz;
            parts
                .iter()
                .map(|(f, a)| a * (2.0 * std::f64::consts::PI * f * t).sin())
                .sum::<f64>() as f32
        })
        .collect()
}

fn stereo_input(sample_rate_hz: f64, n: usize) -> Vec<Vec<f32>> {
    vec![
        tone(sample_rate_hz, n, &[(50.0, 0.5), (1500.0, 0.2)]),
        tone(sample_rate_hz, n, &[(80.0, 0.7)]),
    ]
}

#[test]
fn parameters_have_the_frozen_ids() {
    require_bundle!();
    let host = Host::load();
    assert_eq!(host.params.len(), FROZEN_IDS.len(), "{:?}", host.params);
    // In the frozen order too: the per-effect parameters are generated from the catalogue
    // (`EffectParams`), and a host's generic editor lists them where they always were.
    let order: Vec<u32> = host.params.iter().map(|p| p.id).collect();
    let frozen: Vec<u32> = FROZEN_IDS.iter().map(|id| clap_param_id(id)).collect();
    assert_eq!(
        order, frozen,
        "the host sees the parameters in another order"
    );
    for id in FROZEN_IDS {
        let p = host.param(clap_param_id(id));
        assert!(p.max > p.min, "{id}: range {}..{}", p.min, p.max);
    }
    // Stepped parameters report index ranges: 3 presets, 3 signals, 5 qualities, 4 enclosures.
    assert_eq!(host.param(clap_param_id("preset")).max, 2.0);
    assert_eq!(host.param(clap_param_id("signal")).max, 2.0);
    assert_eq!(host.param(clap_param_id("quality")).max, 4.0);
    assert_eq!(host.param(clap_param_id("enclosure")).max, 3.0);
    assert_eq!(host.param(clap_param_id("s_doppler")).name, "Doppler");
}

/// Sample-accurate automation of drive, strengths and coil shift, at 44.1/48/96 kHz, stereo:
/// the plugin's output equals the engine driven with the same changes at the same samples.
#[test]
fn output_equals_engine_under_sample_accurate_automation() {
    require_bundle!();
    for sample_rate_hz in [44_100.0, 48_000.0, 96_000.0] {
        let n = (0.25 * sample_rate_hz) as usize;
        let input = stereo_input(sample_rate_hz, n);
        let changes = vec![
            Change::new(1000, "drive_v", 0.8),
            Change::new(1000 + 37, "s_bl", 0.0),
            Change::new(3001, "shift_mm", 0.65),
            Change::new(5003, "s_kms", 0.25),
            Change::new(5003, "s_doppler", 0.0),
            Change::new(7777, "s_bl", 1.0),
            Change::new(9001, "drive_v", 0.3),
            Change::new(n - 300, "s_thermal", 0.0),
        ];
        let mut active = Host::load().activate(sample_rate_hz, 512, 2);
        let out = active.process_signal(&input, 256, &host_changes(&changes));
        for ch in 0..2 {
            let expect =
                reference_pressure(PresetChoice::DriverB, sample_rate_hz, &input[ch], &changes);
            let d = max_rel_diff(&out[ch], &expect);
            assert!(
                d < 1e-6,
                "{sample_rate_hz} Hz, channel {ch}: max relative difference {d:e}"
            );
        }
        active.deactivate();
    }
}

/// With fixed parameters, the plugin is `render_offline` delayed by the latency it reports.
#[test]
fn output_is_render_offline_delayed_by_reported_latency() {
    require_bundle!();
    let sample_rate_hz = 48_000.0;
    let n = 12_000;
    let input = stereo_input(sample_rate_hz, n);
    let host = Host::load();
    let mut active = host.activate(sample_rate_hz, 512, 2);
    let out = active.process_signal(&input, 333, &[]);
    let mut host = active.deactivate();
    let latency = host.latency_samples() as usize;
    let speaker = PresetChoice::DriverB.speaker().unwrap();
    let cfg = processor_config(sample_rate_hz, Quality::Auto);
    let engine_latency = voicecoil::engine::Processor::new(&speaker, &cfg)
        .unwrap()
        .latency_samples();
    // The compensation's latency and the protection's look-ahead are always in the path
    // (delay lines while they are off).
    let comp_latency = voicecoil::engine::compensate::Compensator::latency_for(&speaker, &cfg);
    let prot_latency = protection_latency(sample_rate_hz);
    assert_eq!(
        latency,
        engine_latency + comp_latency + prot_latency,
        "reported latency"
    );
    for ch in 0..2 {
        let volts: Vec<f32> = input[ch].iter().map(|x| x * 8.0).collect();
        let frames = render_offline(&speaker, &cfg, Strengths::all(), &volts).unwrap();
        let expect: Vec<f32> = frames[..n - latency]
            .iter()
            .map(|f| (f.pressure / PRESSURE_FULL_SCALE_PA) as f32)
            .collect();
        let d = max_rel_diff(&out[ch][latency..], &expect);
        assert!(d < 1e-5, "channel {ch}: {d:e}");
    }
}

/// `comp_on` switched on at the first sample: the plugin's output is the engine fed with the
/// compensator's drive (the library's `Compensator` run directly, taken up at that sample as
/// the plugin does, then through the protection's look-ahead), delayed by the engine's
/// latency; the compensation acted.
#[test]
fn compensation_on_is_the_engine_fed_with_the_compensators_drive() {
    require_bundle!();
    use voicecoil::engine::compensate::{CompensateSettings, Compensator};
    let sample_rate_hz = 48_000.0;
    let n = 12_000;
    let input = stereo_input(sample_rate_hz, n);
    let changes = [Change::new(0, "comp_on", 1.0)];
    let mut active = Host::load().activate(sample_rate_hz, 512, 2);
    let out = active.process_signal(&input, 333, &host_changes(&changes));
    active.deactivate();
    let speaker = PresetChoice::DriverB.speaker().unwrap();
    let cfg = processor_config(sample_rate_hz, Quality::Auto);
    let engine_latency = voicecoil::engine::Processor::new(&speaker, &cfg)
        .unwrap()
        .latency_samples();
    for ch in 0..2 {
        let volts: Vec<f32> = input[ch].iter().map(|x| x * 8.0).collect();
        let mut comp = Compensator::new(
            &speaker,
            Strengths::all(),
            &cfg,
            &CompensateSettings {
                strength: Strengths::all(),
                ..CompensateSettings::default()
            },
        )
        .unwrap();
        comp.set_enabled(false);
        comp.reset();
        comp.start_faded_in();
        let mut drive = vec![0.0f32; n];
        comp.process(&volts, &mut drive);
        let drive = delayed(&drive, protection_latency(sample_rate_hz));
        let frames = render_offline(&speaker, &cfg, Strengths::all(), &drive).unwrap();
        let expect: Vec<f32> = frames[..n - engine_latency]
            .iter()
            .map(|f| (f.pressure / PRESSURE_FULL_SCALE_PA) as f32)
            .collect();
        let d = max_rel_diff(&out[ch][engine_latency..], &expect);
        assert!(d < 1e-5, "channel {ch}: {d:e}");
        let plain = render_offline(&speaker, &cfg, Strengths::all(), &volts).unwrap();
        let lat = engine_latency + comp.latency_samples() + protection_latency(sample_rate_hz);
        let moved = plain[..n - lat]
            .iter()
            .zip(&out[ch][lat..])
            .fold(0.0f64, |m, (p, o)| {
                m.max((p.pressure - f64::from(*o)).abs())
            });
        assert!(
            moved > 1e-3,
            "channel {ch}: the compensation changed nothing ({moved:e})"
        );
    }
}

/// `prot_on` switched on at the first sample with an excursion limit the tones pass (CLAP
/// 0.2: 1.68 mm): the plugin's output is the engine fed with the protected drive (the
/// library's `Protector` of the same speaker run directly on the drive delayed by the
/// compensation's latency, taken up at that sample as the plugin does), delayed by the
/// engine's latency; the protection acted.
#[test]
fn protection_on_is_the_engine_fed_with_the_protectors_drive() {
    require_bundle!();
    use voicecoil::engine::protect::{ProtectSettings, Protector};
    use voicecoil_plugin::nice_plug::prelude::Param;
    use voicecoil_plugin::params::{dt_limit_k, VoicecoilParams};
    let sample_rate_hz = 48_000.0;
    let n = 12_000;
    let input = stereo_input(sample_rate_hz, n);
    let x_clap = 0.2;
    let changes = [
        Change::new(0, "prot_on", 1.0),
        Change::new(0, "prot_x_mm", x_clap),
    ];
    let mut active = Host::load().activate(sample_rate_hz, 512, 2);
    let out = active.process_signal(&input, 333, &host_changes(&changes));
    active.deactivate();
    let params = VoicecoilParams::default();
    let settings = ProtectSettings {
        x_limit_m: f64::from(params.prot_x_mm.preview_plain(x_clap as f32)) * 1e-3,
        dt_limit_k: dt_limit_k(params.prot_dt_k.value()),
        lookahead_ms: f64::from(params.prot_lookahead_ms.value()),
        release_ms: f64::from(params.prot_release_ms.value()),
        ..ProtectSettings::default()
    };
    assert!((settings.x_limit_m - 1.68e-3).abs() < 1e-6, "{settings:?}");
    let speaker = PresetChoice::DriverB.speaker().unwrap();
    let cfg = processor_config(sample_rate_hz, Quality::Auto);
    let engine_latency = voicecoil::engine::Processor::new(&speaker, &cfg)
        .unwrap()
        .latency_samples();
    for ch in 0..2 {
        let volts: Vec<f32> = input[ch].iter().map(|x| x * 8.0).collect();
        let volts = delayed(&volts, compensation_latency(sample_rate_hz));
        let mut prot =
            Protector::new(&speaker, Strengths::all(), sample_rate_hz, &settings).unwrap();
        prot.set_enabled(false);
        prot.reset();
        prot.start_faded_in();
        let mut drive = vec![0.0f32; n];
        prot.process(&volts, &mut drive);
        let frames = render_offline(&speaker, &cfg, Strengths::all(), &drive).unwrap();
        let expect: Vec<f32> = frames[..n - engine_latency]
            .iter()
            .map(|f| (f.pressure / PRESSURE_FULL_SCALE_PA) as f32)
            .collect();
        let d = max_rel_diff(&out[ch][engine_latency..], &expect);
        assert!(d < 1e-5, "channel {ch}: {d:e}");
        assert!(
            prot.min_gain() < 0.8,
            "channel {ch}: the protection did not act (gain {})",
            prot.min_gain()
        );
    }
}

/// Mono layout: one independent speaker; the same engine result as stereo channel 0.
#[test]
fn mono_layout_processes_one_speaker() {
    require_bundle!();
    let sample_rate_hz = 48_000.0;
    let input = vec![stereo_input(sample_rate_hz, 6000).remove(0)];
    let mut host = Host::load();
    host.select_layout(1);
    let mut active = host.activate(sample_rate_hz, 256, 1);
    let changes = vec![Change::new(2000, "s_le", 0.0)];
    let out = active.process_signal(&input, 128, &host_changes(&changes));
    let expect = reference_pressure(PresetChoice::DriverB, sample_rate_hz, &input[0], &changes);
    assert!(max_rel_diff(&out[0], &expect) < 1e-6);
    active.deactivate();
}

/// State: what was set by automation comes back in a new instance, and the new instance then
/// sounds the same. A corrupt blob is refused and leaves the defaults, and processing goes on.
#[test]
fn state_round_trips_and_corrupt_state_falls_back_to_defaults() {
    require_bundle!();
    let sample_rate_hz = 48_000.0;
    let set = [
        ("preset", 0.0),
        ("drive_v", 0.7),
        ("s_doppler", 0.0),
        ("shift_mm", 0.3),
        ("signal", 1.0),
        ("level_match", 1.0),
        ("out_gain", 0.4),
    ];
    let mut active = Host::load().activate(sample_rate_hz, 256, 2);
    let ev: Vec<ParamChange> = set
        .iter()
        .map(|(id, v)| ParamChange {
            time: 0,
            id: clap_param_id(id),
            value: *v,
        })
        .collect();
    active.process(&[vec![0.0; 64], vec![0.0; 64]], &ev);
    let mut host = active.deactivate();
    let values: Vec<f64> = FROZEN_IDS
        .iter()
        .map(|id| host.param_value(clap_param_id(id)))
        .collect();
    for (id, v) in set {
        let got = host.param_value(clap_param_id(id));
        assert!((got - v).abs() < 1e-3, "{id}: {got} after setting {v}");
    }
    let blob = host.save_state();

    let mut fresh = Host::load();
    fresh.load_state(&blob).expect("load saved state");
    for (id, v) in FROZEN_IDS.iter().zip(&values) {
        let got = fresh.param_value(clap_param_id(id));
        assert!((got - v).abs() < 1e-6, "{id}: {got} != saved {v}");
    }
    // Both instances, activated fresh, produce the same output.
    let input = stereo_input(sample_rate_hz, 4000);
    let out_a = host
        .activate(sample_rate_hz, 256, 2)
        .process_signal(&input, 256, &[]);
    let out_b = fresh
        .activate(sample_rate_hz, 256, 2)
        .process_signal(&input, 256, &[]);
    assert_eq!(out_a, out_b);

    let mut corrupt = Host::load();
    let defaults: Vec<f64> = FROZEN_IDS
        .iter()
        .map(|id| corrupt.param_value(clap_param_id(id)))
        .collect();
    let mut garbage = (200u64).to_le_bytes().to_vec();
    garbage.extend(
        b"{\"fields\": not json at all ]]]"
            .iter()
            .copied()
            .cycle()
            .take(200),
    );
    assert!(corrupt.load_state(&garbage).is_err(), "garbage accepted");
    assert!(
        corrupt.load_state(&[1, 2, 3]).is_err(),
        "truncated blob accepted"
    );
    for (id, v) in FROZEN_IDS.iter().zip(&defaults) {
        assert_eq!(
            corrupt.param_value(clap_param_id(id)),
            *v,
            "{id} changed by a corrupt state"
        );
    }
    let out = corrupt
        .activate(sample_rate_hz, 256, 2)
        .process_signal(&input, 256, &[]);
    let expect = reference_pressure(PresetChoice::DriverB, sample_rate_hz, &input[0], &[]);
    assert!(max_rel_diff(&out[0], &expect) < 1e-6);
}

/// Isolated distortion = full model − linear model, sample by sample (after the linear
/// model's settle, 2 × `LINEAR_SETTLE_MS`, since `dist_only` is switched on by an event).
#[test]
fn distortion_output_is_full_minus_linear_model() {
    require_bundle!();
    let sample_rate_hz = 48_000.0;
    let n = 24_000;
    let input = vec![tone(sample_rate_hz, n, &[(45.0, 1.0)]); 2];
    let mut active = Host::load().activate(sample_rate_hz, 512, 2);
    let ev = host_changes(&[Change::new(0, "dist_only", 1.0)]);
    let out = active.process_signal(&input, 512, &ev);
    let full = reference_pressure(PresetChoice::DriverB, sample_rate_hz, &input[0], &[]);
    let off: Vec<Change> = Effect::ALL
        .iter()
        .map(|e| Change::new(0, &format!("s_{}", e.key()), 0.0))
        .collect();
    // The linear model: every strength 0 from the first sample, no ramp.
    let speaker = PresetChoice::DriverB.speaker().unwrap();
    let mut lin = voicecoil::engine::Processor::new(
        &speaker,
        &processor_config(sample_rate_hz, Quality::Auto),
    )
    .unwrap();
    lin.set_drive_gain(8.0);
    lin.set_strengths(Strengths::none());
    lin.snap_controls();
    let mut frames = vec![Default::default(); n];
    lin.process(
        &through_stages_latency(&input[0], sample_rate_hz),
        &mut frames,
    );
    let expect: Vec<f32> = full
        .iter()
        .zip(&frames)
        .map(|(a, f): (&f32, &voicecoil::engine::Frame)| (f64::from(*a) - f.pressure) as f32)
        .collect();
    let scale = full.iter().fold(0.0f32, |m, x| m.max(x.abs()));
    // The switch at sample 0 starts the linear model with a fade: compare after twice its
    // settle time (the stated settle is to 1e-3; this comparison is to 1e-5).
    let settle =
        (2.0 * voicecoil_plugin::channel::LINEAR_SETTLE_MS * 1e-3 * sample_rate_hz) as usize;
    let err = out[0][settle..]
        .iter()
        .zip(&expect[settle..])
        .fold(0.0f32, |m, (a, b)| m.max((a - b).abs()))
        / scale;
    assert!(
        err < 1e-5,
        "distortion output differs by {err:e} of full scale"
    );
    let dist_peak = expect.iter().fold(0.0f32, |m, x| m.max(x.abs()));
    assert!(
        dist_peak > 1e-3 * scale,
        "the distortion is not negligible at this drive: {dist_peak}"
    );
    drop(off);
}

/// Level matching: at a drive where the nonlinear model is audibly compressed, the matched
/// output's RMS equals the linear model's RMS (0.1 dB), and without matching it does not.
/// Heating is off in all runs so that the level is stationary (a level still drifting, as
/// under heating, is followed with the averaging time's lag, 0.3 s).
#[test]
fn level_matching_follows_the_linear_model() {
    require_bundle!();
    let sample_rate_hz = 48_000.0;
    let n = 96_000;
    let input = vec![tone(sample_rate_hz, n, &[(40.0, 1.0)]); 2];
    let rms_tail = |x: &[f32]| {
        let t = &x[x.len() / 2..];
        (t.iter().map(|v| f64::from(*v).powi(2)).sum::<f64>() / t.len() as f64).sqrt()
    };
    let drive = Change::new(0, "drive_v", 0.6); // 13 V via the skewed range
    let run = |extra: Vec<Change>| {
        let mut c = vec![drive.clone(), Change::new(0, "s_thermal", 0.0)];
        c.extend(extra);
        let mut a = Host::load().activate(sample_rate_hz, 512, 2);
        let o = a.process_signal(&input, 512, &host_changes(&c));
        o[0].clone()
    };
    let full = rms_tail(&run(vec![]));
    let matched = rms_tail(&run(vec![Change::new(0, "level_match", 1.0)]));
    let linear = rms_tail(&run(Effect::ALL
        .iter()
        .map(|e| Change::new(0, &format!("s_{}", e.key()), 0.0))
        .collect()));
    let db = |a: f64, b: f64| 20.0 * (a / b).log10();
    let (d_full, d_matched) = (db(full, linear), db(matched, linear));
    assert!(d_full.abs() > 1.0, "no compression to match: {d_full} dB");
    assert!(
        d_matched.abs() < 0.1,
        "matched {d_matched} dB off the linear model (unmatched {d_full} dB)"
    );
}
