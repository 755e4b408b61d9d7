//! The offline reference the plugin must equal: the engine's `Processor` driven directly, with
//! each parameter change applied through the Processor setters at the change's sample position
//! (which is what sample-accurate automation means), and the plugin's documented output scale.

use voicecoil::engine::compensate::Compensator;
use voicecoil::engine::protect::{ProtectSettings, Protector};
use voicecoil::engine::{Output, Processor};
use voicecoil::model::{Effect, Strengths};
use voicecoil_plugin::nice_plug::prelude::Param;
use voicecoil_plugin::params::{Quality, VoicecoilParams, PRESSURE_FULL_SCALE_PA};
use voicecoil_plugin::presets::PresetChoice;
use voicecoil_plugin::processor_config;

/// A parameter change: absolute sample `time`, frozen string `id`, CLAP value.
#[derive(Clone, Debug)]
pub struct Change {
    pub time: usize,
    pub id: String,
    pub clap_value: f64,
}

impl Change {
    pub fn new(time: usize, id: &str, clap_value: f64) -> Change {
        Change {
            time,
            id: id.to_string(),
            clap_value,
        }
    }
}

/// The host events for `changes` (CLAP ids).
pub fn host_changes(changes: &[Change]) -> Vec<super::ParamChange> {
    changes
        .iter()
        .map(|c| super::ParamChange {
            time: c.time as u32,
            id: voicecoil_plugin::clap_param_id(&c.id),
            value: c.clap_value,
        })
        .collect()
}

fn effect_of(id: &str) -> Option<Effect> {
    id.strip_prefix("s_").and_then(Effect::from_key)
}

/// Plain value a continuous parameter takes for CLAP value `v` (normalised 0..1).
pub fn plain(params: &VoicecoilParams, id: &str, v: f64) -> f64 {
    let v = v as f32;
    let x = match id {
        "drive_v" => params.drive_v.preview_plain(v),
        "shift_mm" => params.shift_mm.preview_plain(v),
        _ => params
            .strength(effect_of(id).expect("engine control id"))
            .preview_plain(v),
    };
    f64::from(x)
}

/// The protection's look-ahead (host samples) at the parameters' default `prot_lookahead_ms`,
/// for Driver B (the look-ahead is in the path whether the protection is on or off).
pub fn protection_latency(sample_rate_hz: f64) -> usize {
    let speaker = PresetChoice::DriverB.speaker().unwrap();
    let settings = ProtectSettings {
        lookahead_ms: f64::from(VoicecoilParams::default().prot_lookahead_ms.value()),
        ..ProtectSettings::default()
    };
    Protector::new(&speaker, Strengths::all(), sample_rate_hz, &settings)
        .unwrap()
        .latency_samples()
}

/// The compensation's latency (host samples) for Driver B at the default quality.
pub fn compensation_latency(sample_rate_hz: f64) -> usize {
    let speaker = PresetChoice::DriverB.speaker().unwrap();
    let cfg = processor_config(sample_rate_hz, Quality::Auto);
    Compensator::latency_for(&speaker, &cfg)
}

/// The plugin's whole latency (host samples) with `preset` at the default quality and
/// look-ahead: the engine's, the compensation's and the protection's.
pub fn plugin_latency(preset: PresetChoice, sample_rate_hz: f64) -> usize {
    let speaker = preset.speaker().unwrap();
    let cfg = processor_config(sample_rate_hz, Quality::Auto);
    Processor::new(&speaker, &cfg).unwrap().latency_samples()
        + Compensator::latency_for(&speaker, &cfg)
        + protection_latency(sample_rate_hz)
}

/// `input` delayed by `delay` samples (zeros first), the same length.
pub fn delayed(input: &[f32], delay: usize) -> Vec<f32> {
    (0..input.len())
        .map(|n| if n >= delay { input[n - delay] } else { 0.0 })
        .collect()
}

/// `input` delayed as the plugin delays its drive before the processor: by the
/// compensation's latency and the protection's look-ahead, which are in the path whether
/// those stages are on or off.
pub fn through_stages_latency(input: &[f32], sample_rate_hz: f64) -> Vec<f32> {
    delayed(
        input,
        compensation_latency(sample_rate_hz) + protection_latency(sample_rate_hz),
    )
}

/// The plugin's pressure output for one channel, raw (with the plugin's latency), for the
/// default parameters plus `changes` (engine controls only: drive, strengths, shift).
pub fn reference_pressure(
    preset: PresetChoice,
    sample_rate_hz: f64,
    input: &[f32],
    changes: &[Change],
) -> Vec<f32> {
    let params = VoicecoilParams::default();
    let speaker = preset.speaker().unwrap();
    let mut p = Processor::new(&speaker, &processor_config(sample_rate_hz, Quality::Auto)).unwrap();
    // The plugin computes only the signal it outputs (which changes the filter's summation
    // order, not the result beyond rounding); so does the reference, for bitwise comparisons.
    p.set_outputs(&[Output::Pressure]);
    p.set_drive_gain(f64::from(params.drive_v.value()));
    for e in Effect::ALL {
        p.set_strength(e, f64::from(params.strength(e).value()));
    }
    p.set_coil_shift_m(f64::from(params.shift_mm.value()) * 1e-3);
    p.snap_controls();
    // The plugin's drive goes through the compensation's and the protection's latency (delay
    // lines while they are off) before the processor; the controls change at the same samples.
    let delayed = through_stages_latency(input, sample_rate_hz);
    let input = &delayed[..];
    let mut sorted: Vec<&Change> = changes.iter().collect();
    sorted.sort_by_key(|c| c.time);
    let mut frames = vec![Default::default(); input.len()];
    let mut pos = 0;
    for c in sorted {
        let t = c.time.min(input.len());
        if t > pos {
            p.process(&input[pos..t], &mut frames[pos..t]);
            pos = t;
        }
        let x = plain(&params, &c.id, c.clap_value);
        match c.id.as_str() {
            "drive_v" => p.set_drive_gain(x),
            "shift_mm" => p.set_coil_shift_m(x * 1e-3),
            id => p.set_strength(effect_of(id).unwrap(), x),
        }
    }
    if pos < input.len() {
        p.process(&input[pos..], &mut frames[pos..]);
    }
    frames
        .iter()
        .map(|f| (f.pressure / PRESSURE_FULL_SCALE_PA) as f32)
        .collect()
}

/// Largest |a − b| relative to the largest |b|.
pub fn max_rel_diff(a: &[f32], b: &[f32]) -> f64 {
    assert_eq!(a.len(), b.len());
    let scale = b
        .iter()
        .fold(0.0f64, |m, x| m.max(f64::from(x.abs())))
        .max(1e-30);
    a.iter()
        .zip(b)
        .fold(0.0f64, |m, (x, y)| m.max(f64::from((x - y).abs())))
        / scale
}
