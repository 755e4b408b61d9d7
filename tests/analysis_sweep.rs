//! The sweep pipeline end to end: the linear model against its analytic response, continuation
//! against cold starts, the settling detector's honesty, compression of the fundamental.

mod common;
use common::preset;
use std::f64::consts::PI;

use num_complex::Complex64;
use voicecoil::analysis::steady;
use voicecoil::analysis::sweep::{run_sweep, EffectSet, Excitation, SweepSettings};
use voicecoil::model::Strengths;

fn settings() -> SweepSettings {
    let mut s = SweepSettings::new(48_000.0);
    s.progress = false;
    s
}

/// Linear driver in an infinite baffle (model.md with every effect off):
///   U = Ze·I + Bl·v,  Bl·I = Zm·v,  Ze = Re + jωLe + (jωL2 ∥ R2),  Zm = Rms + jωMms + Kms/(jω)
///   ⇒ x = Bl·U / ((Ze·Zm + Bl²)·jω). The fundamental of x (peak) must match to 0.2 %.
#[test]
fn linear_model_matches_analytic_displacement() {
    let spk = preset("driver-b");
    let freqs = [20.0, spk.fs_hz(), 100.0, 400.0];
    let volts = 2.0;
    let pts: Vec<Excitation> = freqs
        .iter()
        .map(|&f| Excitation::Single { freq_hz: f, volts })
        .collect();
    let mut s = settings();
    s.compression = false;
    let t = run_sweep(&spk, &pts, &[EffectSet::none()], &s).unwrap();
    assert_eq!(t.unsettled(), 0);
    for (f, x) in t.curve("none", "x", "fundamental", volts) {
        let jw = Complex64::new(0.0, 2.0 * PI * f);
        let (l2, r2) = (spk.l2.rest(), spk.r2.rest());
        let z_l2 = if l2 > 0.0 {
            jw * l2 * r2 / (jw * l2 + r2)
        } else {
            Complex64::new(0.0, 0.0)
        };
        let ze = spk.re_ohm + jw * spk.le.rest() + z_l2;
        let zm = spk.rms_kg_per_s + jw * spk.mms_kg + spk.kms.rest() / jw;
        let bl = spk.bl.rest();
        let x_ref = (bl * volts / ((ze * zm + bl * bl) * jw)).norm();
        assert!(
            (x / x_ref - 1.0).abs() < 2e-3,
            "{f:.1} Hz: {x:.6e} vs analytic {x_ref:.6e}"
        );
    }
    // The linear model makes no harmonics: h2 below 1e-5 everywhere.
    for (f, h2) in t.curve("none", "p", "h2", volts) {
        assert!(h2 < 1e-5, "{f:.1} Hz: linear h2 = {h2:e}");
    }
}

/// Continuing each point from the previous point's state reaches the same steady state as
/// starting from rest (d2, d3 and DC of Driver B, every effect on incl. creep, to 1 %).
#[test]
fn continuation_equals_cold_start() {
    let spk = preset("driver-b");
    let pts: Vec<Excitation> = [300.0, 700.0, 1500.0]
        .iter()
        .map(|&f| Excitation::TwoTone {
            low_hz: 20.0,
            low_volts: 8.0,
            high_hz: f,
            high_volts: 4.0,
        })
        .collect();
    let mut warm = settings();
    warm.compression = false;
    let mut cold = warm;
    cold.continuation = false;
    let a = run_sweep(&spk, &pts, &[EffectSet::all()], &warm).unwrap();
    let b = run_sweep(&spk, &pts, &[EffectSet::all()], &cold).unwrap();
    assert_eq!(a.unsettled() + b.unsettled(), 0);
    for (signal, component) in [("p", "d2"), ("p", "d3"), ("x", "dc")] {
        for (pa, pb) in a
            .curve("all", signal, component, 4.0)
            .iter()
            .zip(b.curve("all", signal, component, 4.0))
        {
            assert!(
                (pa.1 / pb.1 - 1.0).abs() < 1e-2,
                "{component} of {signal} at {:.0} Hz: {} vs {}",
                pa.0,
                pa.1,
                pb.1
            );
        }
    }
}

/// The detector never claims steady state it has not reached: three blocks cannot meet 1e-12
/// right after start-up.
#[test]
fn settling_detector_reports_unsettled_runs() {
    let spk = preset("driver-b");
    let mut cfg = steady::SteadyConfig::new(48_000.0);
    cfg.tolerance = 1e-12;
    cfg.max_blocks = 3;
    let block = steady::tone_block(4800, &[(3, 4.0)]);
    let st = steady::run_to_steady_state(&spk, &cfg, Strengths::all(), &block).unwrap();
    assert!(!st.settled && st.residual > 1e-12);
    assert_eq!(st.frames.len(), 4800);
    cfg.tolerance = 1e-5;
    cfg.max_blocks = 200;
    let st = steady::run_to_steady_state(&spk, &cfg, Strengths::none(), &block).unwrap();
    assert!(st.settled && st.residual <= 1e-5);
}

/// Fig. 24: the fundamental displacement of Driver B is compressed at 8 V near and below fs
/// (more than 1 dB below the linear model), and not at 1 V (within 0.5 dB).
#[test]
fn fundamental_compression_against_linear_model() {
    let spk = preset("driver-b");
    let pts: Vec<Excitation> = [1.0, 8.0]
        .iter()
        .map(|&u| Excitation::Single {
            freq_hz: 20.0,
            volts: u,
        })
        .collect();
    let t = run_sweep(&spk, &pts, &[EffectSet::all()], &settings()).unwrap();
    let c = t.over_level("all", "x", "compression_db", 20.0);
    assert_eq!(c.len(), 2);
    assert!(c[0].1.abs() < 0.5, "1 V: {:.2} dB", c[0].1);
    assert!(c[1].1 < -1.0, "8 V: {:.2} dB", c[1].1);
}
