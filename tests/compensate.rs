//! The nonlinear compensator (issue 16, `engine::compensate`). Each distortion figure is
//! measured on the engine's own output when it is fed the compensated drive (the speaker), not
//! on anything the compensator computes, against the same engine fed the plain drive:
//!
//! - solving the model's equations for the voltage along the motion the model itself makes
//!   (nothing compensated) gives back the drive;
//! - with the compensator's model equal to the speaker's, Driver A's single tones at 15 V
//!   (35–200 Hz) and Driver B's two-tone (20 Hz 8 V + 1 kHz 4 V) lose ≥ 30 dB of HD2, HD3,
//!   THD, d2, d3 in displacement and pressure, and the coil's DC drift ≥ 20 dB;
//! - where the motor cannot give the force (Driver A at 20 Hz: flux modulation caps it) or the
//!   amplifier's limits are reached, the drive falls back toward the plain one: the limits
//!   hold, the samples are counted, the distortion does not grow;
//! - the compensator never allocates, is block-size invariant and survives NaN.
//!
//! Displacement is measured with Doppler left uncompensated: compensating Doppler moves the
//! cone with the inverse phase modulation on purpose, so that the *pressure* is clean.

mod common;

use voicecoil::analysis::iec::{
    harmonic_distortion, modulation_distortion, ratio_to_db as db, total_harmonic_distortion,
};
use voicecoil::analysis::spectrum::Spectrum;
use voicecoil::engine::compensate::{CompensateSettings, Compensator};
use voicecoil::engine::{render_offline, Frame, ProcessorConfig};
use voicecoil::model::{Effect, Speaker, Strengths};
use voicecoil::stimulus::Stimulus;

#[global_allocator]
static ALLOC: common::counting::Counting = common::counting::Counting;

const FS: f64 = 48_000.0;

fn drive_of(stimulus: &str, seconds: f64) -> Vec<f32> {
    let n = (seconds * FS) as usize;
    Stimulus::parse(stimulus).unwrap().render(FS, n)
}

fn settings(strength: Strengths) -> CompensateSettings {
    CompensateSettings {
        strength,
        ..CompensateSettings::default()
    }
}

fn compensate(
    model: &Speaker,
    played: Strengths,
    s: &CompensateSettings,
    drive: &[f32],
) -> (Vec<f32>, Compensator) {
    let mut c = Compensator::new(model, played, &ProcessorConfig::new(FS), s).unwrap();
    let mut out = vec![0.0f32; drive.len()];
    c.process(drive, &mut out);
    (out, c)
}

/// The speaker (the engine) driven by `volts`: the spectra of the last second's displacement
/// and pressure.
fn speaker(spk: &Speaker, played: Strengths, volts: &[f32]) -> (Spectrum, Spectrum) {
    let f = render_offline(spk, &ProcessorConfig::new(FS), played, volts).unwrap();
    let tail: &[Frame] = &f[f.len() - FS as usize..];
    let x: Vec<f64> = tail.iter().map(|f| f.displacement).collect();
    let p: Vec<f64> = tail.iter().map(|f| f.pressure).collect();
    (Spectrum::from_block(&x), Spectrum::from_block(&p))
}

fn all_but_doppler() -> Strengths {
    Strengths::all().with(Effect::Doppler, 0.0)
}

/// (HD2, HD3, THD) in dB of a tone on bin `f0` (1 Hz bins).
fn harmonics(s: &Spectrum, f0: usize) -> [f64; 3] {
    [
        db(harmonic_distortion(s, f0, 2).unwrap()),
        db(harmonic_distortion(s, f0, 3).unwrap()),
        db(total_harmonic_distortion(s, f0, 10).unwrap()),
    ]
}

#[test]
fn the_inverse_along_the_models_own_motion_gives_back_the_drive() {
    for preset in ["driver-a", "driver-b"] {
        let spk = common::preset(preset);
        let drive = drive_of("two-tone 70Hz@12V 1kHz@3V", 0.5);
        let (out, c) = compensate(&spk, Strengths::all(), &settings(Strengths::none()), &drive);
        let lat = c.latency_samples();
        let start = (0.02 * FS) as usize;
        let worst = (start..drive.len())
            .map(|k| (out[k] - drive[k - lat]).abs())
            .fold(0.0f32, f32::max);
        assert!(worst < 1e-3 * 15.0, "{preset}: |out − in| up to {worst} V");
        assert_eq!(c.limited_samples(), 0);
    }
}

#[test]
fn driver_a_single_tones_at_15_v_lose_30_db() {
    let spk = common::preset("driver-a");
    for f0 in [35usize, 70, 200] {
        let drive = drive_of(&format!("sine {f0}Hz 15V"), 3.0);
        let (x0, p0) = speaker(&spk, Strengths::all(), &drive);
        let (for_x, _) = compensate(&spk, Strengths::all(), &settings(all_but_doppler()), &drive);
        let (x1, _) = speaker(&spk, Strengths::all(), &for_x);
        let (for_p, _) = compensate(&spk, Strengths::all(), &settings(Strengths::all()), &drive);
        let (_, p1) = speaker(&spk, Strengths::all(), &for_p);
        for (what, before, after) in [
            ("displacement", harmonics(&x0, f0), harmonics(&x1, f0)),
            ("pressure", harmonics(&p0, f0), harmonics(&p1, f0)),
        ] {
            for (k, name) in ["HD2", "HD3", "THD"].iter().enumerate() {
                assert!(
                    after[k] <= before[k] - 30.0,
                    "{f0} Hz {what} {name}: {:.1} → {:.1} dB",
                    before[k],
                    after[k]
                );
            }
        }
        let (dc0, dc1) = (x0.dc().abs(), x1.dc().abs());
        assert!(
            db(dc1 / dc0) <= -20.0,
            "{f0} Hz DC {:.3} → {:.3} mm",
            dc0 * 1e3,
            dc1 * 1e3
        );
    }
}

#[test]
fn driver_b_two_tone_loses_30_db_of_modulation_distortion() {
    // Heating left out of the speaker: the exact inverse asks ~3 kV of the amplifier at this
    // level (Bl falls to 16 % and Kms rises tenfold at −12 mm), which would cook the coil.
    let spk = common::preset("driver-b");
    let played = Strengths::all().with(Effect::Heating, 0.0);
    let drive = drive_of("two-tone 20Hz@8V 1kHz@4V", 3.0);
    let (x0, p0) = speaker(&spk, played, &drive);
    let (for_x, _) = compensate(&spk, played, &settings(all_but_doppler()), &drive);
    let (x1, _) = speaker(&spk, played, &for_x);
    let (for_p, _) = compensate(&spk, played, &settings(Strengths::all()), &drive);
    let (_, p1) = speaker(&spk, played, &for_p);
    for (what, before, after) in [("displacement", &x0, &x1), ("pressure", &p0, &p1)] {
        for order in [2, 3] {
            let (b, a) = (
                db(modulation_distortion(before, 20, 1000, order).unwrap()),
                db(modulation_distortion(after, 20, 1000, order).unwrap()),
            );
            assert!(a <= b - 30.0, "{what} d{order}: {b:.1} → {a:.1} dB");
        }
    }
    assert!(db(x1.dc().abs() / x0.dc().abs()) <= -20.0);
}

/// The tweeter (resonance 1.5 kHz), every effect compensated, Doppler included: the warp's
/// spring sits at 1/16 of the resonance (`compensate::doppler_spring_hz`). With the woofers'
/// 2 Hz, the warp's slow acceleration pushed the desired motion 1.5 mm off (300 times the
/// excursion, where Bl(x) changes sign) and the drive overflowed within 0.12 s, at any level
/// from 1 V up; now the drive stays near the plain one and the pressure's HD2 falls.
#[test]
fn a_tweeters_doppler_compensation_stays_bounded_and_works() {
    let spk = common::preset("tweeter");
    let drive = drive_of("sine 3kHz 3V", 1.5);
    let (out, c) = compensate(&spk, Strengths::all(), &settings(Strengths::all()), &drive);
    let lat = c.latency_samples();
    let worst = (lat..drive.len())
        .map(|k| (out[k] - drive[k - lat]).abs())
        .fold(0.0f32, f32::max);
    assert!(
        worst < 1.0,
        "the compensation moved the drive by up to {worst} V"
    );
    assert_eq!(c.limited_samples(), 0);
    let (_, p0) = speaker(&spk, Strengths::all(), &drive);
    let (_, p1) = speaker(&spk, Strengths::all(), &out);
    let (before, after) = (harmonics(&p0, 3_000), harmonics(&p1, 3_000));
    assert!(
        after[0] <= before[0] - 20.0,
        "pressure HD2 {:.1} → {:.1} dB",
        before[0],
        after[0]
    );
}

#[test]
fn where_the_motor_cannot_give_the_force_the_drive_falls_back() {
    // Driver A at 20 Hz, 15 V: the linear motion reaches 15 mm, where Bl(x) + bf(x)·i can
    // give less force than the suspension asks for, whatever the current.
    let spk = common::preset("driver-a");
    let drive = drive_of("sine 20Hz 15V", 3.0);
    let (x0, _) = speaker(&spk, Strengths::all(), &drive);
    let (out, c) = compensate(&spk, Strengths::all(), &settings(all_but_doppler()), &drive);
    assert!(c.limited_samples() > 0);
    assert!(out.iter().all(|v| v.is_finite() && v.abs() < 200.0));
    let (x1, _) = speaker(&spk, Strengths::all(), &out);
    let (before, after) = (harmonics(&x0, 20), harmonics(&x1, 20));
    assert!(
        after[2] <= before[2] + 1.0,
        "THD {:.1} → {:.1} dB",
        before[2],
        after[2]
    );
}

#[test]
fn the_amplifiers_voltage_limit_holds_and_is_counted() {
    let spk = common::preset("driver-a");
    let drive = drive_of("sine 70Hz 15V", 1.0);
    let (free, _) = compensate(&spk, Strengths::all(), &settings(Strengths::all()), &drive);
    let peak = free.iter().fold(0.0f32, |m, v| m.max(v.abs()));
    let limited = CompensateSettings {
        max_volts: 0.9 * f64::from(peak),
        ..settings(Strengths::all())
    };
    let (out, c) = compensate(&spk, Strengths::all(), &limited, &drive);
    assert!(out
        .iter()
        .all(|v| f64::from(v.abs()) <= limited.max_volts + 1e-4));
    assert!(c.limited_samples() > 0 && c.blend() <= 1.0);
}

/// When the speaker stops playing every effect (`set_played_strength`, as a plugin's
/// strengths move), nothing is left to compensate: the reference is the speaker's own model
/// and the inverse gives back the drive, as in the first test. A compensator that ignored the
/// played strengths would keep pre-distorting.
#[test]
fn the_played_strengths_follow_the_speaker() {
    let spk = common::preset("driver-a");
    let drive = drive_of("sine 70Hz 15V", 1.0);
    let cfg = ProcessorConfig::new(FS);
    let mut c =
        Compensator::new(&spk, Strengths::all(), &cfg, &settings(Strengths::all())).unwrap();
    for e in Effect::ALL {
        c.set_played_strength(e, 0.0);
    }
    let mut out = vec![0.0f32; drive.len()];
    c.process(&drive, &mut out);
    let lat = c.latency_samples();
    let start = (0.1 * FS) as usize;
    let worst = (start..drive.len())
        .map(|k| (out[k] - drive[k - lat]).abs())
        .fold(0.0f32, f32::max);
    assert!(worst < 1e-3 * 15.0, "|out − in| up to {worst} V");
}

/// The amplifier's current limit: below the peak current the exact inverse asks for, the
/// compensator gives way (counted) and its drive moves toward the plain one.
#[test]
fn the_amplifiers_current_limit_is_counted_and_gives_way() {
    let spk = common::preset("driver-a");
    let drive = drive_of("sine 70Hz 15V", 1.0);
    let (free, c_free) = compensate(&spk, Strengths::all(), &settings(Strengths::all()), &drive);
    assert_eq!(c_free.limited_samples(), 0);
    let limited = CompensateSettings {
        max_amps: 2.0,
        ..settings(Strengths::all())
    };
    let (out, c) = compensate(&spk, Strengths::all(), &limited, &drive);
    assert!(c.limited_samples() > 0);
    let lat = c.latency_samples();
    let distance = |a: &[f32]| {
        (lat..drive.len())
            .map(|k| f64::from(a[k] - drive[k - lat]).powi(2))
            .sum::<f64>()
    };
    assert!(
        distance(&out) < distance(&free),
        "the limited drive is not closer to the plain one"
    );
}

#[test]
fn never_allocates_is_block_size_invariant_and_survives_nan() {
    let spk = common::preset("driver-b");
    let mut drive = drive_of("two-tone 50Hz@6V 700Hz@2V", 0.3);
    drive[5000] = f32::NAN;
    drive[6000] = f32::INFINITY;
    drive[7000] = 1e9;
    let s = settings(Strengths::all());
    let cfg = ProcessorConfig::new(FS);
    let mut whole = Compensator::new(&spk, Strengths::all(), &cfg, &s).unwrap();
    let mut blocks = Compensator::new(&spk, Strengths::all(), &cfg, &s).unwrap();
    let mut a = vec![0.0f32; drive.len()];
    let mut b = vec![0.0f32; drive.len()];
    let n = common::counting::allocations(|| {
        whole.process(&drive, &mut a);
        let mut k = 0;
        for size in [1usize, 7, 64, 333].iter().cycle() {
            if k >= drive.len() {
                break;
            }
            let m = (*size).min(drive.len() - k);
            blocks.process(&drive[k..k + m], &mut b[k..k + m]);
            k += m;
        }
    });
    assert_eq!(n, 0, "the compensator allocated");
    assert_eq!(a, b, "block size changed the output");
    assert!(a.iter().all(|v| v.is_finite()));
    // A strength ramp and its end (the reference's matrix step given up, then built anew when
    // the controls stand still) allocate nothing either.
    let n = common::counting::allocations(|| {
        whole.set_strength(Effect::Kms, 0.5);
        whole.process(&drive[..6_000], &mut a[..6_000]);
        whole.set_strength(Effect::Kms, 1.0);
        whole.process(&drive[6_000..], &mut a[6_000..]);
    });
    assert_eq!(n, 0, "a strength ramp allocated");
    assert!(a.iter().all(|v| v.is_finite()));
}

#[test]
fn bad_settings_name_the_field() {
    let e = CompensateSettings::parse_effects("bl,warp").unwrap_err();
    assert_eq!(e.field, "effects");
    assert!(e.to_string().contains("warp"));
    let e = CompensateSettings::parse_effects("bl=1.5").unwrap_err();
    assert_eq!(e.field, "bl");
    let e = CompensateSettings::default()
        .parse_amplifier("-3V")
        .unwrap_err();
    assert_eq!(e.field, "max_volts");
    let s = CompensateSettings::parse_effects("kms=0.5,le").unwrap();
    assert_eq!(
        (s.get(Effect::Kms), s.get(Effect::Le), s.get(Effect::Bl)),
        (0.5, 1.0, 0.0)
    );
}

/// The plugin's `comp_mismatch` goes to 10 %: every mismatched model must be a valid speaker
/// (Driver B's Bl(x), 16 % of rest at −12 mm, bent by 7.5 % or more went below zero at
/// ±16 mm and the plugin could not build it), with its levels still off by the fraction.
#[test]
fn a_mismatched_model_is_always_a_valid_speaker_with_its_levels_off() {
    for preset in ["driver-a", "driver-b", "tweeter"] {
        let s = common::preset(preset);
        for pct in [2.5, 5.0, 7.5, 10.0] {
            let m = voicecoil::synthetic::mismatched(&s, pct / 100.0, 7);
            m.validate()
                .unwrap_or_else(|e| panic!("{preset} at {pct} %: {e}"));
            let ratio = m.re_ohm / s.re_ohm;
            assert!(
                (ratio - 1.0).abs() > 0.99 * pct / 100.0,
                "{preset} at {pct} %: Re off by {ratio}"
            );
        }
    }
}
