//! Numerics of the integrator on the bare state equations (no filters):
//! - convergence: the error falls at RK4's order (×16 per halving of the step);
//! - energy balance: electrical energy in = losses + change of stored energy over a nonlinear
//!   run with the reluctance force on (flux modulation off: with a Bl(x)-only back-EMF it is
//!   not conservative, model.md);
//! - the tweeter-like preset (Le = 20 µH) stays stable at the rate the engine chooses.

use std::f64::consts::PI;
use std::path::Path;
use voicecoil::engine::dynamics::{idx, Controls, Plant, State, N_STATE};
use voicecoil::engine::integrator::rk4_step;
use voicecoil::engine::{render_offline, ProcessorConfig};
use voicecoil::model::{Effect, Speaker, Strengths, EFFECT_COUNT};

fn load(p: &str) -> Speaker {
    Speaker::from_preset_file(Path::new(p)).unwrap()
}

fn strengths_array(s: Strengths) -> [f64; EFFECT_COUNT] {
    let mut a = [0.0; EFFECT_COUNT];
    for e in Effect::ALL {
        a[e.index()] = s.get(e);
    }
    a
}

/// Integrates `u(t)` for `t_end` seconds with `steps` RK4 steps; returns the final state.
fn integrate(
    plant: &Plant,
    c: &Controls,
    u: &dyn Fn(f64) -> f64,
    t_end: f64,
    steps: usize,
) -> State {
    let h = t_end / steps as f64;
    let mut z = [0.0; N_STATE];
    for k in 0..steps {
        let t = k as f64 * h;
        z = rk4_step(plant, c, &z, u(t), u(t + 0.5 * h), u(t + h), h).0;
    }
    z
}

#[test]
fn error_falls_at_fourth_order() {
    let spk = load("presets/driver-a.toml");
    let plant = Plant::new(&spk);
    let c = Controls::cook(&plant, strengths_array(Strengths::all()), 0.0);
    // Two-tone drive, smooth, large enough for every nonlinearity to act.
    let u = |t: f64| 10.0 * (2.0 * PI * 40.0 * t).sin() + 3.0 * (2.0 * PI * 700.0 * t).sin();
    let t_end = 0.05;
    let exact = integrate(&plant, &c, &u, t_end, 256_000);
    let err = |steps: usize| {
        let z = integrate(&plant, &c, &u, t_end, steps);
        ((z[idx::X] - exact[idx::X]) / 1e-3).abs() + ((z[idx::I] - exact[idx::I]) / 1.0).abs()
    };
    let e: Vec<f64> = [2000, 4000, 8000].iter().map(|n| err(*n)).collect();
    let order1 = (e[0] / e[1]).log2();
    let order2 = (e[1] / e[2]).log2();
    println!("errors {e:?}, observed orders {order1:.2}, {order2:.2}");
    for o in [order1, order2] {
        assert!((3.6..4.5).contains(&o), "observed order {o:.2}, expected 4");
    }
}

/// ∫₀ˣ Kms(ξ)·ξ dξ by composite Simpson (independent of the engine).
fn suspension_energy(spk: &Speaker, x: f64) -> f64 {
    let n = 2000;
    let h = x / n as f64;
    let f = |xi: f64| spk.kms.value(xi) * xi;
    let mut s = f(0.0) + f(x);
    for k in 1..n {
        s += f(k as f64 * h) * if k % 2 == 1 { 4.0 } else { 2.0 };
    }
    s * h / 3.0
}

/// ∫₀ⁱ g(j)·j dj by composite Simpson (independent of the engine's co-energy table).
fn current_co_energy(spk: &Speaker, i: f64) -> f64 {
    let n = 2000;
    let h = i / n as f64;
    let f = |j: f64| {
        spk.le_i
            .value(j.clamp(spk.le_i.range_m().0, spk.le_i.range_m().1))
            * j
    };
    let mut s = f(0.0) + f(i);
    for k in 1..n {
        s += f(k as f64 * h) * if k % 2 == 1 { 4.0 } else { 2.0 };
    }
    s * h / 3.0
}

/// Runs 0.1 s of a two-tone drive and returns (input energy, residual of the balance).
fn energy_balance(spk: &Speaker) -> (f64, f64) {
    let plant = Plant::new(spk);
    let s = Strengths::all()
        .with(Effect::FluxModulation, 0.0)
        .with(Effect::Creep, 0.0);
    let c = Controls::cook(&plant, strengths_array(s), 0.0);
    let u = |t: f64| 14.0 * (2.0 * PI * 25.0 * t).sin() + 4.0 * (2.0 * PI * 310.0 * t).sin();
    let h = 1.0 / 384_000.0;
    let steps = 38_400; // 0.1 s
                        // Magnetic energy of the secant law ψ = Le(x)·g(i)·i: W = ψ·i − W' = Le·(g·i² − G(i)).
    let stored = |z: &State| {
        let x = z[idx::X];
        let i = z[idx::I];
        let (lo, hi) = spk.le_i.range_m();
        let g = spk.le_i.value(i.clamp(lo, hi));
        0.5 * spk.mms_kg * z[idx::V].powi(2)
            + spk.le.value(x) * (g * i * i - current_co_energy(spk, i))
            + 0.5 * spk.l2.value(x) * z[idx::I2].powi(2)
            + suspension_energy(spk, x)
    };
    let powers = |z: &State, t: f64| {
        let re = spk.re_ohm * (1.0 + spk.thermal.alpha_per_k * z[idx::TV]);
        let x = z[idx::X];
        let i_r2 = z[idx::I] - z[idx::I2];
        let loss = re * z[idx::I].powi(2)
            + spk.r2.value(x) * i_r2 * i_r2
            + spk.rms_kg_per_s * z[idx::V].powi(2);
        (u(t) * z[idx::I], loss)
    };
    let mut z = [0.0; N_STATE];
    let (mut e_in, mut e_loss) = (0.0, 0.0);
    let (mut p_prev, mut l_prev) = powers(&z, 0.0);
    for k in 0..steps {
        let t = k as f64 * h;
        z = rk4_step(&plant, &c, &z, u(t), u(t + 0.5 * h), u(t + h), h).0;
        let (p, l) = powers(&z, t + h);
        e_in += 0.5 * h * (p + p_prev);
        e_loss += 0.5 * h * (l + l_prev);
        p_prev = p;
        l_prev = l;
    }
    let balance = e_in - e_loss - stored(&z);
    println!(
        "{}: E_in {e_in:.6e} J, losses {e_loss:.6e} J, stored {:.6e} J, residual {balance:.3e} J, x at end {:.2} mm",
        spk.name(),
        stored(&z),
        z[idx::X] * 1e3
    );
    assert!(z[idx::X].abs() > 2e-3, "the run must be nonlinear");
    (e_in, balance)
}

#[test]
fn energy_in_equals_losses_plus_stored_energy() {
    let (e_in, balance) = energy_balance(&load("presets/driver-a.toml"));
    assert!(
        balance.abs() < 1e-6 * e_in,
        "energy residual {balance:e} of {e_in:e}"
    );
}

#[test]
fn inductance_versus_current_is_energy_consistent() {
    // A falling L(i) (−14 % at ±6 A) on Driver A: with the co-energy force the model stays
    // conservative; reading L(i) with the plain ½·Le'·i² force would not be.
    let mut spk = load("presets/driver-a.toml");
    let xs: Vec<f64> = (-30..=30).map(|k| k as f64 * 0.25).collect();
    let ys: Vec<f64> = xs
        .iter()
        .map(|i: &f64| 1.0 - 0.15 * (i / 6.0).powi(2) / (1.0 + 0.1 * (i / 6.0).powi(2)))
        .collect();
    spk.le_i = voicecoil::model::Curve::table(xs, ys).positive();
    spk.validate().unwrap();
    let (e_in, balance) = energy_balance(&spk);
    assert!(
        balance.abs() < 1e-6 * e_in,
        "energy residual {balance:e} of {e_in:e}"
    );
}

#[test]
fn tweeter_is_stable_at_the_chosen_rate_and_filtered_rates_agree() {
    let spk = load("presets/tweeter.toml");
    let fs = 48_000.0;
    let volts: Vec<f32> = (0..9600)
        .map(|k| (4.0 * (2.0 * PI * 3000.0 * k as f64 / fs).sin()) as f32)
        .collect();
    let auto = render_offline(&spk, &ProcessorConfig::new(fs), Strengths::all(), &volts).unwrap();
    let mut fine = ProcessorConfig::new(fs);
    fine.oversampling = voicecoil::engine::Oversampling::Factor(32);
    let reference = render_offline(&spk, &fine, Strengths::all(), &volts).unwrap();
    let diff: f64 = auto
        .iter()
        .zip(&reference)
        .map(|(a, b)| (a.current - b.current).powi(2))
        .sum();
    let norm: f64 = reference.iter().map(|b| b.current.powi(2)).sum();
    let err_db = 10.0 * (diff / norm).log10();
    println!("tweeter: auto vs 32x current error {err_db:.1} dB");
    assert!(auto
        .iter()
        .all(|f| f.current.is_finite() && f.displacement.is_finite()));
    assert!(err_db < -60.0, "tweeter auto-rate error {err_db:.1} dB");
}

#[test]
fn reluctance_alone_acts_through_the_curve_slope() {
    // The paper separates "reluctance force" as its own nonlinearity: alone (Le at its rest
    // value in the voltage equation) it must still push with ½·i²·Le'(x). With a DC current
    // i0 and the coil held near rest, the extra force is ½·i0²·Le'(0): compare the static
    // displacement with and without it.
    let spk = load("presets/driver-a.toml");
    let plant = Plant::new(&spk);
    let alone = Controls::cook(
        &plant,
        strengths_array(Strengths::only(Effect::Reluctance)),
        0.0,
    );
    let none = Controls::cook(&plant, strengths_array(Strengths::none()), 0.0);
    let z = [0.0; N_STATE];
    let mut zi = z;
    zi[idx::I] = 2.0;
    let (d_alone, _) = voicecoil::engine::dynamics::derivative(&plant, &alone, &zi, 0.0);
    let (d_none, _) = voicecoil::engine::dynamics::derivative(&plant, &none, &zi, 0.0);
    let force = (d_alone[idx::V] - d_none[idx::V]) * spk.mms_kg;
    let want = 0.5 * 4.0 * spk.le.eval(0.0).1;
    assert!(
        (force - want).abs() < 1e-9 * want.abs().max(1e-9),
        "{force} vs {want}"
    );
    assert!(want.abs() > 1e-3, "Driver A has a sloped Le(x)");
}
