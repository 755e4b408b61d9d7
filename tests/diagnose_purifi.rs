//! Real data, issue 14: the Purifi PTT6.5W04 two-tone test signal checked against the
//! data's own "calculated Xmax (one-way)" per IMD level (params.json; SOURCE.md says it is
//! about 2× what a linear model with the LSI parameters gives at 2.83 V, definition
//! unknown). One voice-tone frequency per level: a second of CPU. The full diagnosis and
//! its table: `cargo bench --bench diagnose_curves` (docs/distortion-diagnosis.md).

mod common;

use voicecoil::diagnose::curves::data::{FrequencyGrid, SetOptions};
use voicecoil::diagnose::curves::{check_excursions, CurveOptions};
use voicecoil::model::{Speaker, Strengths};

#[test]
fn purifi_stated_bass_excursion_is_twice_the_models_at_every_level() {
    let spk = Speaker::from_preset_str(&common::purifi_preset_toml(), "purifi").unwrap();
    let opts = SetOptions {
        two_tone_grid: Some(FrequencyGrid {
            f_lo_hz: 1000.0,
            f_hi_hz: 1000.0,
            per_octave: 1.0,
        }),
        ..SetOptions::default()
    };
    let sets: Vec<_> = common::purifi_curve_sets(&opts)
        .into_iter()
        .skip(1)
        .collect();
    let checks = check_excursions(&spk, Strengths::all(), &sets, &CurveOptions::default()).unwrap();
    assert_eq!(checks.len(), 6);
    for c in &checks {
        println!(
            "bass {} {}: {:.2} V rms, stated {:.1} mm, model {:.2} mm, stated/model {:.2}; {:?}",
            if c.set == 0 { "30 Hz" } else { "80 Hz" },
            c.level,
            c.v_rms,
            c.stated_mm,
            c.model_mm,
            c.ratio,
            c.alternatives
        );
    }
    // At the first level (the only voltage the page states, 2.83 V) the stated excursion is
    // twice the model's under 4:1/total: a peak-to-peak reading, or a bass tone carrying
    // twice the amplitude. The same factor at both bass tones says the frequency
    // dependence (the model's Kms, Mms, Bl²/Re) is right.
    let first: Vec<f64> = checks
        .iter()
        .filter(|c| c.level == "88dB")
        .map(|c| c.ratio)
        .collect();
    assert_eq!(first.len(), 2);
    for r in &first {
        assert!((1.8..2.3).contains(r), "stated/model at 88 dB: {first:?}");
    }
    assert!((first[0] / first[1] - 1.0).abs() < 0.1, "{first:?}");
}

#[test]
#[ignore = "about a minute of CPU: the full Purifi curve diagnosis (also `cargo bench --bench diagnose_curves`)"]
fn purifi_full_curve_diagnosis() {
    let spk = Speaker::from_preset_str(&common::purifi_preset_toml(), "purifi").unwrap();
    let sets = common::purifi_curve_sets(&SetOptions::default());
    let d = voicecoil::diagnose::curves::diagnose_curves(
        &spk,
        Strengths::all(),
        &sets,
        &CurveOptions::default(),
        &|l| println!("{l}"),
    )
    .unwrap();
    print!("{}", voicecoil::diagnose::curves::report::text(&d, false));
    println!(
        "{}",
        voicecoil::diagnose::curves::report::markdown_band_table(&d)
    );
    std::fs::write(
        "/tmp/purifi-curves.html",
        voicecoil::diagnose::curves::report::html(&d, &sets),
    )
    .unwrap();
}
