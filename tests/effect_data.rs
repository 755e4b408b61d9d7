//! `Speaker::has_effect_data` is the one answer to "does this model have what effect E acts
//! on" (the fitter's present effects, the analysis's separation, the diagnosis's candidates;
//! issue 17). Checked against the engine itself: switching an effect off changes the
//! simulation bit for bit exactly when the model has its data.

use std::path::Path;
use voicecoil::engine::{render_offline, Frame, ProcessorConfig};
use voicecoil::model::{Effect, Enclosure, Speaker, Strengths};

fn preset(name: &str) -> Speaker {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("presets/{name}.toml"));
    Speaker::from_preset_file(&p).unwrap_or_else(|e| panic!("{e}"))
}

fn render(s: &Speaker, st: Strengths) -> Vec<Frame> {
    let fs = 48_000.0;
    // 50 ms of 40 Hz at 6 V plus 1 kHz at 2 V: every mechanism moves.
    let volts: Vec<f32> = (0..2400)
        .map(|n| {
            let t = n as f64 / fs;
            (6.0 * (2.0 * std::f64::consts::PI * 40.0 * t).sin()
                + 2.0 * (2.0 * std::f64::consts::PI * 1000.0 * t).sin()) as f32
        })
        .collect();
    render_offline(s, &ProcessorConfig::new(fs), st, &volts).unwrap()
}

fn same(a: &[Frame], b: &[Frame]) -> bool {
    a.iter().zip(b).all(|(p, q)| {
        p.current.to_bits() == q.current.to_bits()
            && p.displacement.to_bits() == q.displacement.to_bits()
            && p.pressure.to_bits() == q.pressure.to_bits()
    })
}

#[test]
fn an_effect_changes_the_simulation_exactly_when_the_model_has_its_data() {
    let mut sealed = preset("driver-b");
    sealed.enclosure = Enclosure::parse("sealed 20L").unwrap();
    let mut bare = preset("driver-a");
    // No curves at all: only Doppler (and heating, which Re's coefficient drives) act.
    bare.bl = voicecoil::model::Curve::constant(bare.bl.rest());
    bare.kms = voicecoil::model::Curve::constant(bare.kms.rest());
    bare.le = voicecoil::model::Curve::constant(bare.le.rest());
    let cases = [
        ("driver-a", preset("driver-a")),
        ("driver-b", preset("driver-b")),
        ("driver-b sealed", sealed),
        ("driver-a, constant curves", bare),
    ];
    let mut seen_both = [false, false];
    for (name, s) in &cases {
        let all = render(s, Strengths::all());
        for e in Effect::ALL {
            let changes = !same(&all, &render(s, Strengths::all().with(e, 0.0)));
            let has = s.has_effect_data(e);
            seen_both[usize::from(has)] = true;
            assert_eq!(
                changes,
                has,
                "{name}: {} {} the simulation, has_effect_data says {has}",
                e.key(),
                if changes {
                    "changes"
                } else {
                    "does not change"
                }
            );
        }
    }
    assert!(
        seen_both == [true, true],
        "every case had the data of every effect: no test"
    );
}
