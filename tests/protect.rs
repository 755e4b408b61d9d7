//! The model-based protection stage (issue 15, `engine::protect`), judged where the limits
//! are: on the engine's own excursion and coil temperature fed with the protected drive (the
//! speaker the stage protects), not on the stage's prediction.
//!
//! On both paper drivers, on pink noise and on music-like bursts (crest factor over 12 dB),
//! driven 12 dB above the level at which they first pass their limit, for 60 s: the peak
//! excursion stays within 2 % of the limit; the RMS given away is within 1 dB of the offline
//! oracle's (the largest gain of the same smoothness, found by search with the whole signal
//! known); the gain's power above 20 Hz is 40 dB below its mean's. The textbook linear
//! predictor with the same gain law passes the limit where the issue expects it to. On the
//! same drives (where they heat the coil by more than a few K), a thermal limit at half the
//! rise they give holds the coil with the excursion limit; a drive inside the limits passes unchanged; the stage never
//! allocates, is block-size invariant, survives NaN, and names the setting it refuses.

mod common;

use voicecoil::analysis::protection::{
    first_exceeding_level, gain_energy_above_db, oracle_outcome, outcome, protect_with_gains,
};
use voicecoil::engine::protect::{ProtectSettings, Protector, MAX_LOOKAHEAD_MS};
use voicecoil::model::{Speaker, Strengths};
use voicecoil::stimulus::Stimulus;

#[global_allocator]
static ALLOC: common::counting::Counting = common::counting::Counting;

const FS: f64 = 48_000.0;

fn signal(kind: &str, rms_v: f64, seconds: f64) -> Vec<f32> {
    Stimulus::parse(&format!("{kind} {rms_v}Vrms 20Hz..2kHz"))
        .unwrap()
        .render(FS, (seconds * FS) as usize)
}

fn pink(rms_v: f64, seconds: f64) -> Vec<f32> {
    signal("pink", rms_v, seconds)
}

/// (peak |x| (m), max temperature rise (K)) of the speaker model driven by `volts`.
fn peaks(spk: &Speaker, volts: &[f32]) -> (f64, f64) {
    let o = outcome(spk, volts, volts, FS).unwrap();
    (o.peak_m, o.rise_k)
}

fn protect(spk: &Speaker, settings: &str, volts: &[f32]) -> (Vec<f32>, Protector) {
    let s = ProtectSettings::parse(settings).unwrap();
    let mut p = Protector::new(spk, Strengths::all(), FS, &s).unwrap();
    let mut out = vec![0.0f32; volts.len()];
    p.process(volts, &mut out);
    (out, p)
}

/// 60 s of `kind` 12 dB above the level at which `preset` first passes `x_mm`, protected:
/// the limit, the loudness against the oracle, the gain's smoothness; and the linear
/// predictor's peak / limit on the same drive.
fn holds_60_s(preset: &str, kind: &str, x_mm: f64) -> f64 {
    let spk = common::preset(preset);
    let x_limit = x_mm * 1e-3;
    let seconds = 60.0;
    let at = |v: f64| signal(kind, v, seconds);
    let level = 4.0 * first_exceeding_level(&spk, FS, x_limit, at).unwrap();
    let drive = at(level);
    let bare = outcome(&spk, &drive, &drive, FS).unwrap();
    assert!(
        bare.peak_m > 2.0 * x_limit,
        "{preset} {kind}: unprotected only {:.2} mm",
        bare.peak_m * 1e3
    );
    let settings = ProtectSettings::parse(&format!("x={x_mm}mm")).unwrap();
    let mut stage = Protector::new(&spk, Strengths::all(), FS, &settings).unwrap();
    let (out, gains) = protect_with_gains(&mut stage, &drive);
    let got = outcome(&spk, &drive, &out, FS).unwrap();
    assert!(
        got.peak_m <= 1.02 * x_limit,
        "{preset} {kind} at {level:.2} V rms: protected peak {:.3} mm, limit {x_mm} mm",
        got.peak_m * 1e3
    );
    let hf = gain_energy_above_db(&gains, FS, 20.0);
    assert!(
        hf <= -40.0,
        "{preset} {kind}: the gain's power above 20 Hz is {hf:.1} dB"
    );

    let (oracle, _) = oracle_outcome(&spk, &drive, FS, x_limit).unwrap();
    // The oracle is inside the limit too (on the engine, not only on its own predictor), or
    // it would be no bound.
    assert!(
        oracle.peak_m <= 1.02 * x_limit,
        "{preset} {kind}: oracle {:.3} mm",
        oracle.peak_m * 1e3
    );
    assert!(
        got.rms_loss_db <= oracle.rms_loss_db + 1.0,
        "{preset} {kind}: the stage gives away {:.2} dB, the oracle {:.2} dB",
        got.rms_loss_db,
        oracle.rms_loss_db
    );

    let mut linear = Protector::linear(&spk, FS, &settings).unwrap();
    let (lin_out, _) = protect_with_gains(&mut linear, &drive);
    outcome(&spk, &drive, &lin_out, FS).unwrap().peak_m / x_limit
}

#[test]
fn driver_a_pink_noise_12_db_over_for_60_s() {
    // Driver A has no Xmax in the paper: 4 mm, a limit chosen here. The linear predictor
    // misses the coil's DC drift above resonance (paper Figs. 13-14): it passes the limit.
    let linear = holds_60_s("driver-a", "pink", 4.0);
    assert!(
        linear > 1.2,
        "the linear predictor held Driver A at {linear:.3} of the limit"
    );
}

#[test]
fn driver_a_music_like_bursts_12_db_over_for_60_s() {
    let linear = holds_60_s("driver-a", "bursts", 4.0);
    assert!(
        linear > 1.2,
        "the linear predictor held Driver A at {linear:.3} of the limit"
    );
}

#[test]
fn driver_b_pink_noise_12_db_over_for_60_s() {
    // Driver B's soft side (its Kms(x) is asymmetric, its Bl(x) falls to half at Xmax): the
    // linear predictor expects the stiff rest value and passes Xmax.
    let linear = holds_60_s("driver-b", "pink", 8.0);
    assert!(
        linear > 1.2,
        "the linear predictor held Driver B at {linear:.3} of Xmax"
    );
}

#[test]
fn driver_b_music_like_bursts_12_db_over_for_60_s() {
    let linear = holds_60_s("driver-b", "bursts", 8.0);
    assert!(
        linear > 1.2,
        "the linear predictor held Driver B at {linear:.3} of Xmax"
    );
}

/// 60 s of `kind` at `v_rms` (the level the excursion runs find, 12 dB over the limit's: the
/// input, so it is not searched again), protected for excursion alone, heats the coil by a few
/// to tens of K; a thermal limit at half that rise must hold as well as the excursion limit,
/// on the engine.
fn thermal_holds_60_s(preset: &str, kind: &str, v_rms: f64, x_mm: f64) {
    let spk = common::preset(preset);
    let x_limit = x_mm * 1e-3;
    let drive = signal(kind, v_rms, 60.0);
    let (x_only, _) = protect(&spk, &format!("x={x_mm}mm"), &drive);
    let (_, rise_x_only) = peaks(&spk, &x_only);
    let limit = 0.5 * rise_x_only;
    assert!(
        limit > 2.0,
        "{preset} {kind}: the coil heats only {rise_x_only:.1} K"
    );
    let (out, stage) = protect(&spk, &format!("x={x_mm}mm,dT={limit}K"), &drive);
    let (x, rise) = peaks(&spk, &out);
    assert!(
        rise <= 1.02 * limit,
        "{preset} {kind}: rise {rise:.2} K, limit {limit:.2} K"
    );
    assert!(
        x <= 1.02 * x_limit,
        "{preset} {kind}: peak {:.3} mm",
        x * 1e3
    );
    assert!(
        stage.temperature_ratio() > 0.5,
        "{preset} {kind}: the meter reads {}",
        stage.temperature_ratio()
    );
}

#[test]
fn a_thermal_limit_holds_the_coil_with_the_excursion_limit_on_driver_a_for_60_s() {
    // (Not on the bursts: held at 4 mm, Driver A's coil heats by 2.7 K in their minute.)
    thermal_holds_60_s("driver-a", "pink", 11.03, 4.0);
}

#[test]
fn a_thermal_limit_holds_the_coil_with_the_excursion_limit_on_driver_b_for_60_s() {
    thermal_holds_60_s("driver-b", "pink", 14.70, 8.0);
    thermal_holds_60_s("driver-b", "bursts", 10.81, 8.0);
}

#[test]
fn a_drive_inside_the_limits_passes_unchanged_after_the_look_ahead() {
    let spk = common::preset("driver-a");
    let drive = Stimulus::parse("sine 70Hz 2V").unwrap().render(FS, 24_000);
    let (out, stage) = protect(&spk, "x=6mm", &drive);
    let l = stage.latency_samples();
    assert_eq!(
        l,
        (ProtectSettings::default().lookahead_ms * 1e-3 * FS) as usize
    );
    assert!(out[..l].iter().all(|v| *v == 0.0));
    assert_eq!(out[l..], drive[..drive.len() - l]);
    assert_eq!(stage.min_gain(), 1.0);
    assert!(stage.excursion_ratio() > 0.0 && stage.excursion_ratio() < 1.0);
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
    // Off from the start: after the crossfade (20 ms) the drive only goes through the delay;
    // during it, the drive is only ever lowered.
    let fade = (0.020 * FS) as usize + 1;
    assert_eq!(out[l + fade..], drive[fade..drive.len() - l]);
    assert!(out[l..l + fade]
        .iter()
        .zip(&drive)
        .all(|(o, d)| o.abs() <= d.abs()));
    p.set_enabled(true);
    p.process(&drive, &mut out);
    assert!(
        p.min_gain() < 0.5,
        "on again, the gain stays at {}",
        p.min_gain()
    );
}
