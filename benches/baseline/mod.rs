//! The naive baseline of issue 12: the 6-state polynomial model of the paper written plainly,
//! as one would write it first. Fixed-step classical RK4 at twice the host rate, the drive
//! voltage held through each host sample, no resampling filters, no Doppler, no meters, no
//! guards; the pressure is the plain far-field `ρ·Sd·a/(2π·r)`.
//!
//! States: x (m), v (m/s), i (A), i2 (A, through L2), ΔT_v, ΔT_m (K). Bl(x), Kms(x), Le(x),
//! L2(x), R2(x) are polynomials in x (m), evaluated by Horner's rule with their slopes;
//! Re(T) = Re·(1 + α·ΔT_v). Equations as in `../shared/spec/model.md` without flux
//! modulation, creep and enclosure (paper eqs. 1–3, Fig. 2):
//!
//! ```text
//! Le·di/dt  = u − Re(T)·i − R2·(i − i2) − Bl·v − Le'·v·i
//! L2·di2/dt = R2·(i − i2) − L2'·v·i2
//! Mms·dv/dt = Bl·i + ½·Le'·i² + ½·L2'·i2² − Kms·x − Rms·v
//! C_TV·dΔT_v/dt = Re(T)·i² + R2·(i − i2)² − (ΔT_v − ΔT_m)/R_TV
//! C_TM·dΔT_m/dt = (ΔT_v − ΔT_m)/R_TV − ΔT_m/R_TM
//! ```
//!
//! The polynomials are least-squares fits to a preset's curves over their data ranges, of
//! the orders a large-signal identification reports (Bl order 8, Kms order 4, Le, L2, R2
//! order 3); for Driver A the Kms, Le, L2, R2 fits return the preset's own polynomials.
//! It is a yardstick for cost, not a second engine: nothing but the bench uses it.

use nalgebra::{DMatrix, DVector};
use voicecoil::model::{Curve, Speaker, AIR_DENSITY_KG_M3};

/// A polynomial in x (m), ascending powers.
#[derive(Clone, Debug)]
pub struct Poly {
    coeffs: Vec<f64>,
}

impl Poly {
    /// Least-squares fit of `curve` by a polynomial of `order` over the curve's data range
    /// (±12 mm for a constant curve). x is scaled to the range for the solve.
    pub fn fit(curve: &Curve, order: usize) -> Poly {
        let (mut lo, mut hi) = curve.range_m();
        if !(lo.is_finite() && hi.is_finite() && lo < hi) {
            (lo, hi) = (-0.012, 0.012);
        }
        let half = 0.5 * (hi - lo);
        let mid = 0.5 * (hi + lo);
        let points = 201;
        let mut a = DMatrix::zeros(points, order + 1);
        let mut b = DVector::zeros(points);
        for k in 0..points {
            let s = -1.0 + 2.0 * k as f64 / (points - 1) as f64;
            for n in 0..=order {
                a[(k, n)] = s.powi(n as i32);
            }
            b[k] = curve.value(mid + half * s);
        }
        let c = a
            .svd(true, true)
            .solve(&b, 1e-14)
            .expect("least-squares solve");
        // Back from s = (x − mid)/half to powers of x: expand Σ c_n ((x − mid)/half)^n.
        let mut coeffs = vec![0.0; order + 1];
        for (n, cn) in c.iter().enumerate() {
            // (x − mid)^n = Σ_k binom(n, k) x^k (−mid)^(n−k)
            let mut binom = 1.0;
            for (k, ck) in coeffs.iter_mut().enumerate().take(n + 1) {
                *ck += cn / half.powi(n as i32) * binom * (-mid).powi((n - k) as i32);
                binom = binom * (n - k) as f64 / (k + 1) as f64;
            }
        }
        Poly { coeffs }
    }

    /// Value and slope at `x` (Horner).
    fn eval(&self, x: f64) -> (f64, f64) {
        let mut value = 0.0;
        let mut slope = 0.0;
        for c in self.coeffs.iter().rev() {
            slope = slope * x + value;
            value = value * x + c;
        }
        (value, slope)
    }
}

/// The model's parameters.
#[derive(Clone, Debug)]
pub struct Model {
    re: f64,
    mms: f64,
    rms: f64,
    bl: Poly,
    kms: Poly,
    le: Poly,
    l2: Poly,
    r2: Poly,
    r_tv: f64,
    c_tv: f64,
    r_tm: f64,
    c_tm: f64,
    alpha: f64,
    /// ρ·Sd/(2π·r) (Pa per m/s²).
    pressure_per_accel: f64,
}

impl Model {
    /// The polynomial model of `s` (see the module docs).
    pub fn from_speaker(s: &Speaker) -> Model {
        Model {
            re: s.re_ohm,
            mms: s.mms_kg,
            rms: s.rms_kg_per_s,
            bl: Poly::fit(&s.bl, 8),
            kms: Poly::fit(&s.kms, 4),
            le: Poly::fit(&s.le, 3),
            l2: Poly::fit(&s.l2, 3),
            r2: Poly::fit(&s.r2, 3),
            r_tv: s.thermal.r_tv_k_per_w,
            c_tv: s.thermal.c_tv_j_per_k,
            r_tm: s.thermal.r_tm_k_per_w,
            c_tm: s.thermal.c_tm_j_per_k,
            alpha: s.thermal.alpha_per_k,
            pressure_per_accel: AIR_DENSITY_KG_M3 * s.sd_m2
                / (2.0 * std::f64::consts::PI * s.mic_distance_m),
        }
    }

    /// dz/dt at state `z` = [x, v, i, i2, ΔT_v, ΔT_m] and voltage `u`.
    fn derivative(&self, z: &[f64; 6], u: f64) -> [f64; 6] {
        let [x, v, i, i2, tv, tm] = *z;
        let (bl, _) = self.bl.eval(x);
        let (kms, _) = self.kms.eval(x);
        let (le, dle) = self.le.eval(x);
        let (l2, dl2) = self.l2.eval(x);
        let (r2, _) = self.r2.eval(x);
        let re = self.re * (1.0 + self.alpha * tv);
        let di = (u - re * i - r2 * (i - i2) - bl * v - dle * v * i) / le;
        let di2 = (r2 * (i - i2) - dl2 * v * i2) / l2;
        let force = bl * i + 0.5 * dle * i * i + 0.5 * dl2 * i2 * i2 - kms * x - self.rms * v;
        let dv = force / self.mms;
        let power = re * i * i + r2 * (i - i2) * (i - i2);
        let dtv = (power - (tv - tm) / self.r_tv) / self.c_tv;
        let dtm = ((tv - tm) / self.r_tv - tm / self.r_tm) / self.c_tm;
        [v, dv, di, di2, dtv, dtm]
    }
}

/// One output sample: current (A), displacement (m), velocity (m/s), pressure (Pa).
#[derive(Clone, Copy, Debug, Default)]
pub struct Sample {
    pub current: f64,
    pub displacement: f64,
    pub velocity: f64,
    pub pressure: f64,
}

/// Renders `volts` (one value per host sample at `fs` Hz) with two RK4 steps per sample.
pub fn render(model: &Model, fs: f64, volts: &[f32], out: &mut [Sample]) {
    let h = 0.5 / fs;
    let mut z = [0.0; 6];
    for (u, o) in volts.iter().zip(out.iter_mut()) {
        let u = *u as f64;
        let mut accel = 0.0;
        for _ in 0..2 {
            let k1 = model.derivative(&z, u);
            let k2 = model.derivative(&add(&z, 0.5 * h, &k1), u);
            let k3 = model.derivative(&add(&z, 0.5 * h, &k2), u);
            let k4 = model.derivative(&add(&z, h, &k3), u);
            for n in 0..6 {
                z[n] += h / 6.0 * (k1[n] + 2.0 * k2[n] + 2.0 * k3[n] + k4[n]);
            }
            accel = k1[1];
        }
        *o = Sample {
            current: z[2],
            displacement: z[0],
            velocity: z[1],
            pressure: model.pressure_per_accel * accel,
        };
    }
}

fn add(z: &[f64; 6], h: f64, k: &[f64; 6]) -> [f64; 6] {
    let mut out = *z;
    for n in 0..6 {
        out[n] += h * k[n];
    }
    out
}
