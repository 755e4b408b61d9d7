//! The effect catalogue (`model::effects`, issue 17): every effect registered there is known to
//! every layer. Each check fails for a layer that misses one: a key or alias that does not
//! parse back, a live key that clashes, the preset writer dropping what an effect acts on, the
//! fitter unable to give a model the effect, a diagnosis that never proposes it. The plugin's
//! frozen parameter ids are checked in `plugin/tests/clap_host.rs`, and every effect is
//! switched through a real host in `plugin/tests/clap_toggles.rs`.

mod common;

use voicecoil::diagnose::curves::candidate_list as curve_candidates;
use voicecoil::diagnose::{candidate_list, CandidateKind};
use voicecoil::engine::Output;
use voicecoil::fit::params::{effect_params, ParamMap};
use voicecoil::fit::preset_out::preset_toml;
use voicecoil::measurement::recording::Recording;
use voicecoil::model::{Curve, Effect, Enclosure, Owns, Speaker, Strengths};

/// Driver B (creep, L2/R2, heating) in a sealed box, with a flux modulation and an L(i) curve
/// added: a model with data for every effect (checked).
fn with_every_effect() -> Speaker {
    let mut s = common::preset("driver-b");
    s.enclosure = Enclosure::parse("sealed 20L").unwrap();
    if !s.has_effect_data(Effect::FluxModulation) {
        s.bf = Curve::polynomial(vec![0.0, 40.0], (-0.008, 0.008));
    }
    if !s.has_effect_data(Effect::LeCurrent) {
        s.le_i = Curve::table(vec![-6.0, 0.0, 6.0], vec![0.9, 1.0, 0.85]).positive();
    }
    for e in Effect::ALL {
        assert!(s.has_effect_data(e), "the test model lacks {e}");
    }
    s
}

/// `s` with what `e` acts on removed (where a model can lack it).
fn without(s: &Speaker, e: Effect) -> Speaker {
    let mut s = s.clone();
    let flat = |c: &Curve| Curve::constant(c.rest());
    match e.info().owns {
        Owns::Curve("bl") => s.bl = flat(&s.bl),
        Owns::Curve("kms") => s.kms = flat(&s.kms),
        Owns::Curve("le") => s.le = flat(&s.le),
        Owns::Curve("l2") => s.l2 = flat(&s.l2),
        Owns::Curve("r2") => s.r2 = flat(&s.r2),
        Owns::Curve("bf") => s.bf = Curve::constant(0.0),
        Owns::CurrentCurve(_) => s.le_i = Curve::constant(1.0),
        Owns::Thermal => s.thermal.alpha_per_k = 0.0,
        Owns::CreepElements => s.creep = None,
        Owns::Enclosure => s.enclosure = Enclosure::InfiniteBaffle,
        Owns::Radiation | Owns::SlopesOf(_) => {}
        Owns::Curve(other) => panic!("{e} owns curve `{other}`, unknown to this test"),
    }
    s
}

#[test]
fn keys_aliases_labels_and_live_keys_are_unique_and_parse_back() {
    let mut seen_keys = Vec::new();
    let mut seen_live = vec!['q', '[', ']'];
    for e in Effect::ALL {
        let info = e.info();
        assert_eq!(Effect::from_key(info.key), Some(e));
        assert_eq!(Effect::from_key(&info.key.to_uppercase()), Some(e));
        for a in info.aliases {
            assert_eq!(Effect::from_key(a), Some(e), "alias {a}");
            seen_keys.push(*a);
        }
        assert!(!info.label.is_empty());
        seen_keys.push(info.key);
        assert!(
            !seen_live.contains(&info.live_key),
            "live key {}",
            info.live_key
        );
        seen_live.push(info.live_key);
    }
    let n = seen_keys.len();
    seen_keys.sort_unstable();
    seen_keys.dedup();
    assert_eq!(seen_keys.len(), n, "a key or alias names two effects");
}

#[test]
fn the_preset_writer_keeps_what_every_effect_acts_on() {
    let s = with_every_effect();
    let text = preset_toml(&s, &Strengths::all(), "registry").unwrap();
    let (back, st) = Speaker::from_preset_str_with_strengths(&text, "written.toml").unwrap();
    assert_eq!(st, Strengths::all());
    for e in Effect::ALL {
        assert!(
            back.has_effect_data(e),
            "{e} lost in the written preset:\n{text}"
        );
    }
}

#[test]
fn the_fitter_can_give_a_model_every_effect_it_lacks() {
    let full = with_every_effect();
    for e in Effect::ALL {
        // A switch (the radiation, the slopes of other curves, the box's air) has no data of
        // its own to fit: the fitter switches it on in a model that has what it acts on.
        let switch = matches!(
            e.info().owns,
            Owns::Radiation | Owns::SlopesOf(_) | Owns::Enclosure
        );
        let base = if switch {
            full.clone()
        } else {
            without(&full, e)
        };
        let st = Strengths::all().with(e, 0.0);
        let mut map = ParamMap::new(base.clone(), st, (-0.006, 0.006), 5.0);
        let ps = effect_params(&mut map, e);
        assert!(map.strengths.get(e) > 0.0, "{e} not switched on");
        if switch {
            assert!(base.has_effect_data(e), "{e}");
            continue;
        }
        assert!(!base.has_effect_data(e), "{e} was not removed");
        assert!(!ps.is_empty(), "the fitter has no parameter for {e}");
        map.extend(ps);
        let moved: Vec<f64> = map.start_vector().iter().map(|v| v + 0.05).collect();
        assert!(
            map.speaker(&moved).has_effect_data(e),
            "the fitter's {e} acts on nothing"
        );
    }
}

#[test]
fn both_diagnoses_propose_every_effect_a_model_lacks() {
    let full = with_every_effect();
    let n = 4800;
    let rec = Recording {
        sample_rate_hz: 48_000.0,
        voltage: vec![0.0; n],
        channels: [Output::Current, Output::Displacement, Output::Pressure]
            .map(|c| (c, vec![0.0; n]))
            .to_vec(),
        origin: "registry".into(),
        mic_distance: None,
    };
    // Steady-state curves cannot show heating (the coil's temperature is the test's, not the
    // model's): the one effect the curve diagnosis leaves out by design.
    let not_from_curves = [Effect::Heating];
    for e in Effect::ALL {
        let st = Strengths::all().with(e, 0.0);
        let time = candidate_list(&full, &st, &rec);
        assert!(
            time.contains(&(e, CandidateKind::Add)),
            "the time-domain diagnosis never proposes {e}: {time:?}"
        );
        let curves = curve_candidates(&full, &st, true);
        assert_eq!(
            curves.iter().any(|(c, _)| *c == e),
            !not_from_curves.contains(&e),
            "the curve diagnosis and {e}: {curves:?}"
        );
    }
}
