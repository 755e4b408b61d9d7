//! Aliasing of the oversampled path (issue 2: "measure the aliasing level and document it").
//!
//! A 5 kHz tone at high drive through the tweeter-like preset (whose nonlinearities act at
//! 5 kHz) and through Driver A with Doppler, 1 s at 48 kHz. Harmonics of 5 kHz above 24 kHz
//! fold onto multiples of 1 kHz (gcd(5000, 48000) = 1000) that are not multiples of 5 kHz: the
//! largest of those bins relative to the fundamental is the aliasing level. It must fall as
//! the internal rate rises, and at the automatic choice be far below audibility.

mod common;
use common::{preset, tone};
use voicecoil::analysis::spectrum::alias_and_harmonic_db;
use voicecoil::engine::{render_offline, Oversampling, ProcessorConfig};
use voicecoil::model::Strengths;

const FS: f64 = 48_000.0;

fn levels_db(name: &str, volts: f64, os: Oversampling) -> (f64, f64) {
    let spk = preset(name);
    let n = 2 * FS as usize;
    let u: Vec<f32> = (0..n)
        .map(|k| (volts * (2.0 * std::f64::consts::PI * 5000.0 * k as f64 / FS).sin()) as f32)
        .collect();
    let mut cfg = ProcessorConfig::new(FS);
    cfg.oversampling = os;
    let f = render_offline(&spk, &cfg, Strengths::all(), &u).unwrap();
    let p: Vec<f64> = f[FS as usize..].iter().map(|f| f.pressure).collect();
    alias_and_harmonic_db(5000.0, 1000.0, FS, |f_hz| tone(&p, f_hz, FS).norm())
}

#[test]
fn aliasing_falls_with_the_internal_rate_and_is_negligible_by_default() {
    for (name, volts) in [("tweeter", 4.0), ("driver-a", 20.0)] {
        let (a1, h) = levels_db(name, volts, Oversampling::Factor(1));
        let (a_auto, _) = levels_db(name, volts, Oversampling::Auto);
        let (a4, _) = levels_db(name, volts, Oversampling::Factor(4));
        println!("{name} 5 kHz at {volts} V: largest harmonic {h:.1} dB; aliases: 1x {a1:.1} dB, auto {a_auto:.1} dB, 4x {a4:.1} dB");
        assert!(
            a_auto < -100.0,
            "{name}: aliasing {a_auto:.1} dB at the automatic rate"
        );
        assert!(
            a4 <= a_auto + 1.0,
            "{name}: more oversampling must not alias more"
        );
    }
}
