//! Choosing the internal rate from the model (model.md, "Numerics to respect").
//!
//! RK4 is stable for `h·|λ| ≲ 2.78` on the negative real axis and `2.83` on the imaginary
//! axis. We linearise the state equations (numerical Jacobian) at rest and at displacements
//! across — and beyond — every curve's range, take the largest eigenvalue magnitude `ρ`, and
//! require `h·ρ ≤ 2.0`. The stiff mode is usually the electrical one, `(Re + R2)/Le(x)`:
//! tens of µH in a tweeter give ρ ≈ 10⁵ /s.

use super::dynamics::{derivative, idx, Controls, Plant, State, N_STATE};
use nalgebra::SMatrix;

/// Largest `h·ρ` we accept for RK4.
pub(crate) const MAX_H_RHO: f64 = 2.0;

/// The largest eigenvalue magnitude (1/s) of the linearised model over the displacement range,
/// with every effect at full strength and the coil 100 K hot (hot coil: larger Re).
pub(crate) fn max_eigenvalue_per_s(plant: &Plant, controls: &Controls, range_m: (f64, f64)) -> f64 {
    let (lo, hi) = (
        if range_m.0.is_finite() {
            range_m.0
        } else {
            -0.02
        },
        if range_m.1.is_finite() {
            range_m.1
        } else {
            0.02
        },
    );
    let mut rho: f64 = 0.0;
    let points = [lo - 0.01, lo, 0.5 * lo, 0.0, 0.5 * hi, hi, hi + 0.01];
    // Currents: at rest, and where a current law makes the incremental inductance smallest.
    let currents: &[f64] = if plant.le_i.is_some() {
        &[0.0, -10.0, -3.0, 3.0, 10.0]
    } else {
        &[0.0]
    };
    for &x in &points {
        for &i in currents {
            let mut z: State = [0.0; N_STATE];
            z[idx::X] = x;
            z[idx::I] = i;
            z[idx::TV] = 100.0;
            z[idx::TM] = 50.0;
            let jac = jacobian(plant, controls, &z);
            for ev in jac.complex_eigenvalues().iter() {
                let m = ev.norm();
                if m.is_finite() {
                    rho = rho.max(m);
                }
            }
        }
    }
    rho
}

fn jacobian(plant: &Plant, c: &Controls, z: &State) -> SMatrix<f64, N_STATE, N_STATE> {
    // Scales for the finite-difference step of each state.
    let scale = [
        1e-3, 1e-2, 1e-1, 1e-1, 1.0, 1e-4, 1.0, 1.0, 1.0, 1e-4, 1e-4, 1e-4,
    ];
    let mut j = SMatrix::<f64, N_STATE, N_STATE>::zeros();
    for col in 0..N_STATE {
        let h = 1e-6 * scale[col];
        let mut zp = *z;
        let mut zm = *z;
        zp[col] += h;
        zm[col] -= h;
        let (fp, _) = derivative(plant, c, &zp, 0.0);
        let (fm, _) = derivative(plant, c, &zm, 0.0);
        for row in 0..N_STATE {
            j[(row, col)] = (fp[row] - fm[row]) / (2.0 * h);
        }
    }
    j
}

/// The smallest power-of-two oversampling factor (≥ `min_factor`) for which RK4 at
/// `factor · sample_rate_hz` has `h·ρ ≤ MAX_H_RHO`; capped at 256.
pub(crate) fn required_factor(rho_per_s: f64, sample_rate_hz: f64, min_factor: u32) -> u32 {
    let mut m = min_factor.max(1).next_power_of_two();
    while m < 256 && rho_per_s / (m as f64 * sample_rate_hz) > MAX_H_RHO {
        m *= 2;
    }
    m
}
