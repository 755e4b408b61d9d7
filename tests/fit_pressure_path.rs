//! The fitter simulates the microphone pressure as `render` writes it and as a microphone
//! records it: with the propagation delay r/c. With Doppler on, the pressure without r/c is
//! not a pure shift of the pressure with it, so before this was consistent a model fitted to
//! its own render could not reach its own pressure (about −47 dB) and the mismatch pulled the
//! physics (current −62 dB). Independent argument: a model fitted to its own noise-free
//! render must reproduce it to the numerical floor.

mod common;
use common::{assert_stage_errors_below, fit_linear};
use std::path::Path;
use voicecoil::engine::{render_offline, Oversampling, ProcessorConfig};
use voicecoil::measurement::bundle_from_frames;
use voicecoil::measurement::recording::Recording;
use voicecoil::model::{Speaker, Strengths};

#[test]
fn a_model_fitted_to_its_own_render_with_propagation_delay_stays_exact() {
    let speaker = Speaker::from_preset_file(Path::new("presets/driver-a.toml")).unwrap();
    let fs = 48_000.0;
    let volts: Vec<f32> = (0..(0.6 * fs) as usize)
        .map(|n| (15.0 * (2.0 * std::f64::consts::PI * 70.0 * n as f64 / fs).sin()) as f32)
        .collect();
    // As `voicecoil render` writes a bundle: automatic oversampling, pressure with r/c.
    let mut config = ProcessorConfig::new(fs);
    config.oversampling = Oversampling::Auto;
    config.propagation_delay = true;
    let frames = render_offline(&speaker, &config, Strengths::all(), &volts).unwrap();
    let bundle = bundle_from_frames("own render", fs as u32, &speaker, &frames);
    let rec = Recording::from_bundle(&bundle, "own render").unwrap();
    let out = fit_linear(&speaker, &rec, 10);
    assert_stage_errors_below(&out.stages[0], -100.0);
}
