//! The model-based protection stage (issue 15, `engine::protect`): on both paper drivers,
//! driven with pink noise 12 dB above the level at which they first pass their Xmax, the
//! excursion of the speaker model fed with the protected drive stays within 2 % of the limit,
//! and a thermal limit holds the coil's temperature rise; a drive inside the limits passes
//! unchanged; the stage never allocates, is block-size invariant, survives NaN, and names the
//! setting it refuses. The limits are checked on the engine's own excursion and temperature
//! (the speaker the stage protects), not on the stage's prediction.

mod common;

use voicecoil::engine::protect::{ProtectSettings, Protector, MAX_LOOKAHEAD_MS};
use voicecoil::engine::{render_offline, ProcessorConfig};
use voicecoil::model::{Speaker, Strengths};
use voicecoil::stimulus::Stimulus;

#[global_allocator]
static ALLOC: common::counting::Counting = common::counting::Counting;

const FS: f64 = 48_000.0;

fn pink(rms_v: f64, seconds: f64) -> Vec<f32> {
    Stimulus::parse(&format!("pink {rms_v}Vrms 20Hz..2kHz"))
        .unwrap()
        .render(FS, (seconds * FS) as usize)
}

/// (peak |x| (m), max temperature rise (K)) of the speaker model driven by `volts`.
fn peaks(spk: &Speaker, volts: &[f32]) -> (f64, f64) {
    let f = render_offline(spk, &ProcessorConfig::new(FS), Strengths::all(), volts).unwrap();
    f.iter().fold((0.0f64, 0.0f64), |(x, t), f| {
        (x.max(f.displacement.abs()), t.max(f.temperature_rise))
    })
}

fn protect(spk: &Speaker, settings: &str, volts: &[f32]) -> (Vec<f32>, Protector) {
    let s = ProtectSettings::parse(settings).unwrap();
    let mut p = Protector::new(spk, Strengths::all(), FS, &s).unwrap();
    let mut out = vec![0.0f32; volts.len()];
    p.process(volts, &mut out);
    (out, p)
}

/// The pink-noise level (V rms) at which `spk` first passes `xmax_m` (bisection on 3 s).
fn first_exceeding(spk: &Speaker, xmax_m: f64) -> f64 {
    let (mut lo, mut hi) = (0.3f64, 30.0f64);
    for _ in 0..10 {
        let mid = (lo * hi).sqrt();
        if peaks(spk, &pink(mid, 3.0)).0 > xmax_m {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    hi
}

fn holds_the_excursion(preset: &str, xmax_mm: f64) {
    let spk = common::preset(preset);
    let xmax = xmax_mm * 1e-3;
    let level = first_exceeding(&spk, xmax) * 4.0;
    let drive = pink(level, 10.0);
    let (bare, _) = peaks(&spk, &drive);
    assert!(
        bare > 1.5 * xmax,
        "{preset}: unprotected only {:.2} mm",
        bare * 1e3
    );
    let (out, stage) = protect(&spk, &format!("x={xmax_mm}mm"), &drive);
    let (x, _) = peaks(&spk, &out);
    assert!(
        x <= 1.02 * xmax,
        "{preset} at {level:.2} V rms: protected peak {:.3} mm, limit {xmax_mm} mm",
        x * 1e3
    );
    // It limits, it does not mute: the deepest reduction stays a dip.
    assert!(
        stage.min_gain() > 1e-4,
        "{preset}: gain fell to {}",
        stage.min_gain()
    );
}

#[test]
fn driver_a_pink_noise_12_db_over_stays_within_its_excursion_limit() {
    // Driver A has no Xmax in the paper: 4 mm, a limit chosen here (its unprotected peak at
    // this drive is three times that).
    holds_the_excursion("driver-a", 4.0);
}

#[test]
fn driver_b_pink_noise_12_db_over_stays_within_its_xmax() {
    holds_the_excursion("driver-b", 8.0);
}

#[test]
fn a_thermal_limit_holds_the_coil_temperature() {
    let spk = common::preset("driver-a");
    let drive = pink(12.0, 20.0);
    let (_, bare_rise) = peaks(&spk, &drive);
    let limit = 0.5 * bare_rise;
    assert!(limit > 5.0, "the coil heats only {bare_rise:.1} K");
    let (out, _) = protect(&spk, &format!("x=50mm,dT={limit}K"), &drive);
    let (_, rise) = peaks(&spk, &out);
    assert!(rise <= 1.02 * limit, "rise {rise:.2} K, limit {limit:.2} K");
}

#[test]
fn a_drive_inside_the_limits_passes_unchanged_after_the_look_ahead() {
    let spk = common::preset("driver-a");
    let drive = Stimulus::parse("sine 70Hz 2V").unwrap().render(FS, 24_000);
    let (out, stage) = protect(&spk, "x=6mm", &drive);
    let l = stage.latency_samples();
    assert_eq!(l, (0.010 * FS) as usize);
    assert!(out[..l].iter().all(|v| *v == 0.0));
    assert_eq!(out[l..], drive[..drive.len() - l]);
    assert_eq!(stage.min_gain(), 1.0);
}

#[test]
fn process_never_allocates_survives_nan_and_ignores_block_size() {
    let spk = common::preset("driver-b");
    let mut drive = pink(12.0, 1.0);
    drive[1000] = f32::NAN;
    let s = ProtectSettings::parse("x=8mm,dT=20K,lookahead=8ms").unwrap();
    let run = |block: usize| {
        let mut p = Protector::new(&spk, Strengths::all(), FS, &s).unwrap();
        let mut out = vec![0.0f32; drive.len()];
        let n = common::counting::allocations(|| {
            for (i, o) in drive.chunks(block).zip(out.chunks_mut(block)) {
                p.process(i, o);
            }
        });
        assert_eq!(n, 0, "process allocated (block size {block})");
        out
    };
    let reference = run(64);
    assert!(reference.iter().all(|v| v.is_finite()));
    for block in [1, 17, 511] {
        assert_eq!(run(block), reference, "block size {block}");
    }
}

#[test]
fn bad_settings_name_the_setting_and_the_plugin_form_clamps() {
    for (text, field) in [
        ("x=0mm", "x"),
        ("x=-3mm", "x"),
        ("x=nanmm", "x"),
        ("dT=100K", "x"),
        ("x=6mm,dT=0K", "dT"),
        ("x=6mm,lookahead=500ms", "lookahead"),
        ("x=6mm,release=0ms", "release"),
        ("x=6mm,margin=2", "margin"),
        ("x=6mm,attack=1ms", "attack"),
        ("x6mm", "x6mm"),
    ] {
        let e = ProtectSettings::parse(text).unwrap_err();
        assert_eq!(e.field, field, "{text}: {e}");
    }
    let wild = ProtectSettings {
        x_limit_m: f64::NAN,
        dt_limit_k: -1.0,
        lookahead_ms: 1e9,
        release_ms: f64::NAN,
        margin: 7.0,
    }
    .clamped();
    wild.validate().unwrap();
    assert_eq!(wild.lookahead_ms, MAX_LOOKAHEAD_MS);
}

#[test]
fn switched_off_it_only_delays_and_switched_on_again_it_limits() {
    let spk = common::preset("driver-a");
    let drive = pink(12.0, 2.0);
    let s = ProtectSettings::parse("x=4mm").unwrap();
    let mut p = Protector::new(&spk, Strengths::all(), FS, &s).unwrap();
    let l = p.latency_samples();
    let mut out = vec![0.0f32; drive.len()];
    p.set_enabled(false);
    p.process(&drive, &mut out);
    // Off from the start: the crossfade (20 ms) runs while nothing is limited yet (the first
    // 30 ms stay under the limit), then the drive only goes through the delay.
    assert_eq!(out[l..], drive[..drive.len() - l]);
    assert_eq!(p.min_gain(), 1.0);
    p.set_enabled(true);
    p.process(&drive, &mut out);
    assert!(
        p.min_gain() < 0.5,
        "on again, the gain stays at {}",
        p.min_gain()
    );
}
