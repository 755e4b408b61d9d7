//! The paper's reported behaviour (Klippel, Figs. 13–15, 18, 20, 27, 29–30) reproduced by sweeps
//! of the engine on the presets. Each test states its tolerance; runs are short (48 kHz,
//! 0.1 s blocks, a few points) and parallel.

mod common;
use common::preset;
use voicecoil::analysis::sweep::{run_sweep, EffectSet, Excitation, SweepSettings, SweepTable};
use voicecoil::model::{Effect, Speaker};

fn settings() -> SweepSettings {
    let mut s = SweepSettings::new(48_000.0);
    s.compression = false;
    s.progress = false;
    s
}

fn run(spk: &Speaker, points: &[Excitation], sets: &[EffectSet], s: &SweepSettings) -> SweepTable {
    let t = run_sweep(spk, points, sets, s).expect("sweep runs");
    assert_eq!(t.unsettled(), 0, "every run reaches steady state");
    t
}

fn db(r: f64) -> f64 {
    20.0 * r.log10()
}

fn single_tones(freqs_hz: &[f64], volts: f64) -> Vec<Excitation> {
    freqs_hz
        .iter()
        .map(|&freq_hz| Excitation::Single { freq_hz, volts })
        .collect()
}

fn two_tone(low_hz: f64, low_volts: f64, highs: &[f64], high_volts: f64) -> Vec<Excitation> {
    highs
        .iter()
        .map(|&high_hz| Excitation::TwoTone {
            low_hz,
            low_volts,
            high_hz,
            high_volts,
        })
        .collect()
}

fn value_at(curve: &[(f64, f64)], freq_hz: f64) -> f64 {
    curve
        .iter()
        .min_by(|a, b| {
            (a.0 / freq_hz)
                .ln()
                .abs()
                .total_cmp(&(b.0 / freq_hz).ln().abs())
        })
        .expect("curve has points")
        .1
}

/// Fig. 15: Driver A at 15 V has THD above 50 % below fs (30.5 Hz) and falls at higher f.
#[test]
fn driver_a_thd_high_below_fs_and_falling() {
    let spk = preset("driver-a");
    let freqs = [15.0, 22.0, 60.0, 120.0, 240.0];
    let pts = single_tones(&freqs, 15.0);
    let t = run(&spk, &pts, &[EffectSet::all()], &settings());
    let thd = t.curve("all", "p", "thd", 15.0);
    for &(f, v) in thd.iter().filter(|p| p.0 < spk.fs_hz()) {
        assert!(
            v > 0.5,
            "THD at {f:.1} Hz is {:.1} % (paper: > 50 %)",
            100.0 * v
        );
    }
    let above: Vec<f64> = thd
        .iter()
        .filter(|p| p.0 > 2.0 * spk.fs_hz())
        .map(|p| p.1)
        .collect();
    assert!(
        above.windows(2).all(|w| w[1] < w[0]),
        "THD falls above fs: {thd:?}"
    );
    assert!(
        above.last().unwrap() * 5.0 < thd[0].1,
        "THD at 240 Hz well below the value under fs: {thd:?}"
    );
}

/// Fig. 18: Driver A, f2 = 70 Hz fixed: d2 is dominated by Bl(x) (the largest separated
/// contribution, within 6 dB of all effects) and roughly flat over f1 (spread < 6 dB from
/// 300 Hz to 1.2 kHz).
#[test]
fn driver_a_d2_dominated_by_bl_and_flat() {
    let spk = preset("driver-a");
    let highs = [300.0, 600.0, 1200.0];
    let pts = two_tone(70.0, 15.0, &highs, 7.5);
    let mut sets = vec![EffectSet::all()];
    sets.extend([Effect::Bl, Effect::Kms, Effect::Le, Effect::Doppler].map(EffectSet::only));
    let t = run(&spk, &pts, &sets, &settings());
    let all = t.curve("all", "p", "d2", 7.5);
    let bl = t.curve("bl", "p", "d2", 7.5);
    for (j, &(f, v_all)) in all.iter().enumerate() {
        let v_bl = bl[j].1;
        assert!(
            (db(v_all) - db(v_bl)).abs() < 6.0,
            "at {f:.0} Hz all {v_all:.4} vs Bl alone {v_bl:.4}"
        );
        for key in ["kms", "le", "doppler"] {
            let other = t.curve(key, "p", "d2", 7.5)[j].1;
            assert!(
                v_bl > other,
                "at {f:.0} Hz Bl alone {v_bl:.4} must exceed {key} alone {other:.4}"
            );
        }
    }
    let (lo, hi) = all.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), p| {
        (lo.min(p.1), hi.max(p.1))
    });
    assert!(db(hi) - db(lo) < 6.0, "d2 roughly flat over f1: {all:?}");
}

/// Figs. 18, 20: Doppler d2 rises by about 6 dB per octave of f1 (5 … 7 dB/oct from 250 Hz to 2 kHz).
#[test]
fn driver_a_doppler_d2_rises_6_db_per_octave() {
    let spk = preset("driver-a");
    let highs = [250.0, 500.0, 1000.0, 2000.0];
    let t = run(
        &spk,
        &two_tone(70.0, 15.0, &highs, 7.5),
        &[EffectSet::only(Effect::Doppler)],
        &settings(),
    );
    let d2 = t.curve("doppler", "p", "d2", 7.5);
    for w in d2.windows(2) {
        let slope = (db(w[1].1) - db(w[0].1)) / (w[1].0 / w[0].0).log2();
        assert!(
            (5.0..7.0).contains(&slope),
            "Doppler slope {slope:.2} dB/oct between {:.0} and {:.0} Hz",
            w[0].0,
            w[1].0
        );
    }
}

/// Fig. 27: Driver B's HD2 from Kms(x) alone falls by about 24 dB/octave above fs: the mean
/// slope from 4·fs to 16·fs at 8 V lies within 24 ± 4 dB/oct (closer to fs it is shallower:
/// the displacement has not yet reached its mass-controlled 1/f² law).
#[test]
fn driver_b_kms_hd2_falls_24_db_per_octave() {
    let spk = preset("driver-b");
    let fs = spk.fs_hz();
    let freqs = [4.0 * fs, 16.0 * fs];
    let pts = single_tones(&freqs, 8.0);
    let t = run(&spk, &pts, &[EffectSet::only(Effect::Kms)], &settings());
    let h2 = t.curve("kms", "p", "h2", 8.0);
    let slope = (db(h2[1].1) - db(h2[0].1)) / (h2[1].0 / h2[0].0).log2();
    assert!(
        (-28.0..-20.0).contains(&slope),
        "Kms HD2 slope {slope:.1} dB/oct ({h2:?})"
    );
}

/// Figs. 29–30: Driver B, f2 = 20 Hz at 8 V, f1 = 200 Hz at 4 V: d2 with every effect on
/// exceeds the sum of the separated contributions (the Kms–Bl interaction).
#[test]
fn driver_b_d2_interaction_exceeds_sum_of_parts() {
    let spk = preset("driver-b");
    let pts = two_tone(20.0, 8.0, &[200.0], 4.0);
    let mut sets = vec![EffectSet::all()];
    let separated: Vec<Effect> = [
        Effect::Bl,
        Effect::Kms,
        Effect::Le,
        Effect::L2,
        Effect::R2,
        Effect::Reluctance,
        Effect::Doppler,
    ]
    .into_iter()
    .filter(|&e| {
        voicecoil::analysis::sweep::effect_is_active(
            &spk,
            e,
            voicecoil::analysis::steady::ThermalMode::Held,
        )
    })
    .collect();
    sets.extend(separated.iter().map(|&e| EffectSet::only(e)));
    let t = run(&spk, &pts, &sets, &settings());
    let all = t.curve("all", "p", "d2", 4.0)[0].1;
    let sum: f64 = separated
        .iter()
        .map(|e| t.curve(e.key(), "p", "d2", 4.0)[0].1)
        .sum();
    assert!(
        all > 1.5 * sum,
        "all effects d2 {all:.4} vs sum of separated {sum:.4}"
    );
}

/// Fig. 20: shifting Driver A's coil by +2 mm lowers d2 (f2 = 70 Hz) by several dB (≥ 4 dB).
#[test]
fn driver_a_coil_shift_lowers_d2() {
    let spk = preset("driver-a");
    let pts = two_tone(70.0, 15.0, &[500.0, 1000.0], 7.5);
    let s0 = settings();
    let mut s2 = settings();
    s2.steady.coil_shift_m = Some(0.002);
    let before = run(&spk, &pts, &[EffectSet::all()], &s0).curve("all", "p", "d2", 7.5);
    let after = run(&spk, &pts, &[EffectSet::all()], &s2).curve("all", "p", "d2", 7.5);
    for (b, a) in before.iter().zip(&after) {
        assert!(
            db(b.1) - db(a.1) >= 4.0,
            "at {:.0} Hz d2 {:.4} → {:.4} with +2 mm",
            b.0,
            b.1,
            a.1
        );
    }
}

/// Figs. 13–14: Driver A at 15 V rectifies to a positive DC displacement below fs (towards the
/// Bl maximum) and a negative one above fs, which at 70 Hz is of the order of the fundamental
/// (|DC| > 0.4 × fundamental).
#[test]
fn driver_a_dc_displacement_changes_sign_at_fs() {
    let spk = preset("driver-a");
    let pts = single_tones(&[15.0, 22.0, 70.0, 100.0], 15.0);
    let t = run(&spk, &pts, &[EffectSet::all()], &settings());
    let dc = t.curve("all", "x", "dc", 15.0);
    let fund = t.curve("all", "x", "fundamental", 15.0);
    for &(f, d) in &dc {
        if f < spk.fs_hz() {
            assert!(
                d > 0.0,
                "DC at {f:.0} Hz is {:.2} mm, paper: positive below fs",
                d * 1e3
            );
        } else {
            assert!(
                d < 0.0,
                "DC at {f:.0} Hz is {:.2} mm, paper: negative above fs",
                d * 1e3
            );
        }
    }
    let (d70, x70) = (value_at(&dc, 70.0), value_at(&fund, 70.0));
    assert!(
        d70.abs() > 0.4 * x70,
        "at 70 Hz DC {:.2} mm vs fundamental {:.2} mm",
        d70 * 1e3,
        x70 * 1e3
    );
}

/// Fig. 33: a symmetrical spider (the even part of Driver B's Kms(x)) lowers d2 by up to 20 dB
/// at low and middle f1 (≥ 12 dB at 200 Hz), less at 2 kHz where Doppler remains (the gain
/// there is at least 6 dB smaller than at 200 Hz).
#[test]
fn driver_b_symmetric_spider_lowers_d2() {
    let spk = preset("driver-b");
    let mut sym = spk.clone();
    sym.kms = sym.kms.even_part();
    let pts = two_tone(20.0, 8.0, &[200.0, 2000.0], 4.0);
    let before = run(&spk, &pts, &[EffectSet::all()], &settings()).curve("all", "p", "d2", 4.0);
    let after = run(&sym, &pts, &[EffectSet::all()], &settings()).curve("all", "p", "d2", 4.0);
    let gain: Vec<f64> = before
        .iter()
        .zip(&after)
        .map(|(b, a)| db(b.1) - db(a.1))
        .collect();
    assert!(gain[0] >= 12.0, "gain at 200 Hz {:.1} dB", gain[0]);
    assert!(
        gain[1] < gain[0] - 6.0,
        "gain at 2 kHz {:.1} dB vs {:.1} dB at 200 Hz",
        gain[1],
        gain[0]
    );
}
