//! The analytic small-signal (linear) model of the lumped circuit of model.md in the frequency
//! domain: electrical impedance, velocity and displacement per volt.
//!
//! With every nonlinearity at its rest value the state equations of model.md are linear, and at
//! the angular frequency ω (`s = jω`):
//!
//! ```text
//! Ze_block(s) = Re + s·Le + (s·L2 ∥ R2)
//! K(s)        = 1 / (1/Kms + Σ_k 1/(K_k + s·R_k))          (suspension in series with creep)
//! Zm(s)       = s·Mms + Rms + K(s)/s + Sd²·Zbox(s)
//! Z(s)        = Ze_block(s) + Bl²/Zm(s)                     (electrical input impedance)
//! V/U         = Bl / (Z(s)·Zm(s)),   X/U = V/U / s
//! ```
//!
//! `Zbox` is the acoustic load on the cone as the engine defines it (`engine::dynamics`): a
//! chamber is `Zch = R_AB + 1/(s·C_AB + 1/R_AL)`; sealed `Zbox = Zch`; vented
//! `Zbox = Zch ∥ (s·M_AP + R_AP)`; band-pass `Zbox = Zch_rear + Zch_front ∥ (s·M_AP + R_AP)`.
//!
//! This is an independent argument from the time-domain engine (RK4 over the state equations):
//! tests/engine_small_signal.rs checks one against the other.

use crate::model::{Chamber, Creep, CreepElement, CreepForm, Curve, Enclosure, Port, Speaker};
use nalgebra::Complex;
use std::f64::consts::PI;

/// Complex number, f64.
pub type C64 = Complex<f64>;

/// Number of Kelvin–Voigt elements that approximate Knudsen–Jensen creep (as the preset does).
pub(crate) const KNUDSEN_JENSEN_ELEMENTS: usize = 3;

/// The linear parameters of the lumped model, SI units.
#[derive(Clone, Debug, PartialEq)]
pub struct LinearModel {
    /// DC resistance Re (Ω).
    pub re_ohm: f64,
    /// Voice-coil inductance Le (H).
    pub le_h: f64,
    /// Para-inductance L2 (H); 0 = no L2R2 branch.
    pub(crate) l2_h: f64,
    /// Eddy-current resistance R2 parallel to L2 (Ω).
    pub(crate) r2_ohm: f64,
    /// Force factor Bl (N/A).
    pub bl_n_per_a: f64,
    /// Moving mass Mms (kg).
    pub mms_kg: f64,
    /// Suspension stiffness Kms (N/m).
    pub kms_n_per_m: f64,
    /// Mechanical resistance Rms (N·s/m).
    pub rms_kg_per_s: f64,
    /// Creep elements in series with the suspension (empty = no creep).
    pub(crate) creep: Vec<CreepElement>,
    /// Creep branches (Maxwell) in parallel with the suspension (empty = none).
    pub(crate) creep_parallel: Vec<CreepElement>,
    /// Effective radiating area Sd (m²); used only by an enclosure.
    pub(crate) sd_m2: f64,
    /// Acoustic load.
    pub enclosure: Enclosure,
}

/// One frequency point of the small-signal response.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Response {
    /// Electrical input impedance U/I (Ω).
    pub impedance_ohm: C64,
    /// Cone velocity per terminal volt V/U ((m/s)/V).
    pub velocity_per_volt: C64,
    /// Cone displacement per terminal volt X/U (m/V).
    pub displacement_per_volt: C64,
}

/// Knudsen–Jensen creep `C(f) = C0·(1 − λ·log10(f/fs))` approximated as the preset loader
/// does (`[creep] lambda`, model.md): three Kelvin–Voigt elements, one per decade below fs with
/// corners at fs/√10, fs/10^1.5, fs/10^2.5, each adding the compliance λ·Cms(0) at DC.
pub(crate) fn knudsen_jensen_creep(lambda: f64, kms_n_per_m: f64, fs_hz: f64) -> Vec<CreepElement> {
    let k_n_per_m = kms_n_per_m / lambda;
    (0..KNUDSEN_JENSEN_ELEMENTS)
        .map(|decade| {
            let corner_hz = fs_hz / 10f64.powf(decade as f64 + 0.5);
            CreepElement {
                k_n_per_m,
                r_kg_per_s: k_n_per_m / (2.0 * PI * corner_hz),
            }
        })
        .collect()
}

fn chamber_impedance(c: &Chamber, s: C64) -> C64 {
    let admittance = s * c.compliance_m3_per_pa() + c.leak_r_al.map_or(0.0, |r| 1.0 / r);
    c.absorption_r_ab + admittance.inv()
}

fn port_impedance(p: &Port, s: C64) -> C64 {
    s * p.mass_kg_per_m4 + p.resistance_r_ap
}

fn parallel(a: C64, b: C64) -> C64 {
    a * b / (a + b)
}

/// Acoustic impedance the enclosure presents to the cone (Pa·s/m³); 0 for an infinite baffle.
pub(crate) fn box_impedance(e: &Enclosure, s: C64) -> C64 {
    match e {
        Enclosure::InfiniteBaffle => C64::new(0.0, 0.0),
        Enclosure::Sealed(c) => chamber_impedance(c, s),
        Enclosure::Vented(c, p) => parallel(chamber_impedance(c, s), port_impedance(p, s)),
        Enclosure::Bandpass { rear, front, port } => {
            chamber_impedance(rear, s)
                + parallel(chamber_impedance(front, s), port_impedance(port, s))
        }
    }
}

impl LinearModel {
    /// The small-signal model of `s` at rest: Bl at the coil shift, Kms, Le, L2, R2 at x = 0,
    /// the preset's creep elements and enclosure.
    pub fn from_speaker(s: &Speaker) -> LinearModel {
        LinearModel {
            re_ohm: s.re_ohm,
            le_h: s.le.rest(),
            l2_h: s.l2.rest(),
            r2_ohm: s.r2.rest(),
            bl_n_per_a: s.bl.value(s.coil_shift_m),
            mms_kg: s.mms_kg,
            kms_n_per_m: s.kms.rest(),
            rms_kg_per_s: s.rms_kg_per_s,
            creep: s
                .creep
                .as_ref()
                .filter(|c| c.form == CreepForm::SeriesKelvinVoigt)
                .map_or(Vec::new(), |c| c.elements.clone()),
            creep_parallel: s
                .creep
                .as_ref()
                .filter(|c| c.form == CreepForm::ParallelMaxwell)
                .map_or(Vec::new(), |c| c.elements.clone()),
            sd_m2: s.sd_m2,
            enclosure: s.enclosure.clone(),
        }
    }

    /// The same model without creep (what the engine runs with the creep effect off).
    pub fn without_creep(mut self) -> LinearModel {
        self.creep.clear();
        self.creep_parallel.clear();
        self
    }

    /// Writes these parameters into `s` as constant curves (a linear driver): Re, Le, L2, R2,
    /// Bl, Kms, Mms, Rms, creep, Sd (when this model has one) and enclosure; the coil shift
    /// is reset to 0.
    pub fn apply_to(&self, s: &mut Speaker) {
        s.re_ohm = self.re_ohm;
        s.le = Curve::constant(self.le_h);
        s.l2 = Curve::constant(self.l2_h);
        s.r2 = Curve::constant(if self.l2_h > 0.0 { self.r2_ohm } else { 0.0 });
        s.bl = Curve::constant(self.bl_n_per_a);
        s.kms = Curve::constant(self.kms_n_per_m);
        s.bf = Curve::constant(0.0);
        s.le_i = Curve::constant(1.0);
        s.mms_kg = self.mms_kg;
        s.rms_kg_per_s = self.rms_kg_per_s;
        s.creep = if !self.creep.is_empty() {
            Some(Creep {
                form: CreepForm::SeriesKelvinVoigt,
                elements: self.creep.clone(),
            })
        } else {
            (!self.creep_parallel.is_empty()).then(|| Creep {
                form: CreepForm::ParallelMaxwell,
                elements: self.creep_parallel.clone(),
            })
        };
        if self.sd_m2 > 0.0 {
            s.sd_m2 = self.sd_m2;
        }
        s.enclosure = self.enclosure.clone();
        s.coil_shift_m = 0.0;
    }

    /// Free-air resonance `√(Kms/Mms)/2π` (Hz), creep locked.
    pub fn fs_hz(&self) -> f64 {
        (self.kms_n_per_m / self.mms_kg).sqrt() / (2.0 * PI)
    }

    /// Electrical Q at fs: `ωs·Mms·Re/Bl²`.
    pub fn qes(&self) -> f64 {
        2.0 * PI * self.fs_hz() * self.mms_kg * self.re_ohm / (self.bl_n_per_a * self.bl_n_per_a)
    }

    /// Mechanical Q at fs: `ωs·Mms/Rms`.
    pub fn qms(&self) -> f64 {
        2.0 * PI * self.fs_hz() * self.mms_kg / self.rms_kg_per_s
    }

    /// Suspension stiffness with the creep elements, `K(s)` (N/m, complex): the series
    /// Kelvin–Voigt elements add compliances `1/(K_k + s·R_k)`, the parallel Maxwell branches
    /// stiffnesses `K_k·s·R_k/(K_k + s·R_k)`.
    pub fn stiffness(&self, s: C64) -> C64 {
        let compliance = self
            .creep
            .iter()
            .fold(C64::new(1.0 / self.kms_n_per_m, 0.0), |acc, e| {
                acc + (s * e.r_kg_per_s + e.k_n_per_m).inv()
            });
        self.creep_parallel.iter().fold(compliance.inv(), |acc, e| {
            acc + e.k_n_per_m * s * e.r_kg_per_s / (s * e.r_kg_per_s + e.k_n_per_m)
        })
    }

    /// Mechanical impedance `Zm(s)` seen by the force Bl·i, box included (N·s/m).
    pub(crate) fn mechanical_impedance(&self, s: C64) -> C64 {
        s * self.mms_kg
            + self.rms_kg_per_s
            + self.stiffness(s) / s
            + box_impedance(&self.enclosure, s) * (self.sd_m2 * self.sd_m2)
    }

    /// Blocked electrical impedance `Re + s·Le + (s·L2 ∥ R2)` (Ω).
    pub(crate) fn blocked_impedance(&self, s: C64) -> C64 {
        let l2r2 = if self.l2_h > 0.0 {
            parallel(s * self.l2_h, C64::new(self.r2_ohm, 0.0))
        } else {
            C64::new(0.0, 0.0)
        };
        self.re_ohm + s * self.le_h + l2r2
    }

    /// The response at `f_hz` (> 0).
    pub fn response(&self, f_hz: f64) -> Response {
        let s = C64::new(0.0, 2.0 * PI * f_hz);
        let zm = self.mechanical_impedance(s);
        let z = self.blocked_impedance(s) + self.bl_n_per_a * self.bl_n_per_a / zm;
        let v = self.bl_n_per_a / (z * zm);
        Response {
            impedance_ohm: z,
            velocity_per_volt: v,
            displacement_per_volt: v / s,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn driver() -> LinearModel {
        LinearModel {
            re_ohm: 5.5,
            le_h: 0.3e-3,
            l2_h: 0.4e-3,
            r2_ohm: 3.0,
            bl_n_per_a: 10.6,
            mms_kg: 11.3e-3,
            kms_n_per_m: 10.7e3,
            rms_kg_per_s: 2.6,
            creep: Vec::new(),
            creep_parallel: Vec::new(),
            sd_m2: 0.02,
            enclosure: Enclosure::InfiniteBaffle,
        }
    }

    #[test]
    fn impedance_peak_is_re_plus_bl_squared_over_rms_at_fs() {
        // Without inductance, Z(fs) = Re + Bl²/Rms exactly (Zm = Rms at fs).
        let mut m = driver();
        m.le_h = 0.0;
        m.l2_h = 0.0;
        let z = m.response(m.fs_hz()).impedance_ohm;
        let want = m.re_ohm + m.bl_n_per_a.powi(2) / m.rms_kg_per_s;
        assert!((z - want).norm() < 1e-9 * want, "{z} vs {want}");
        // Far below fs the displacement per volt tends to Bl/(Re·Kms).
        let x = m.response(0.01).displacement_per_volt;
        let lim = m.bl_n_per_a / (m.re_ohm * m.kms_n_per_m);
        assert!((x.norm() / lim - 1.0).abs() < 1e-4, "{x} vs {lim}");
    }

    #[test]
    fn creep_adds_its_compliance_at_dc_and_locks_at_high_frequency() {
        let m = LinearModel {
            creep: knudsen_jensen_creep(0.1, 10.7e3, 155.0),
            creep_parallel: Vec::new(),
            ..driver()
        };
        let k_dc = m.stiffness(C64::new(0.0, 2.0 * PI * 1e-5));
        // Three elements of λ·Cms each: compliance (1 + 3λ)/Kms at DC.
        assert!((k_dc.re * 1.3 / 10.7e3 - 1.0).abs() < 1e-4, "{k_dc}");
        let k_hf = m.stiffness(C64::new(0.0, 2.0 * PI * 1e5));
        assert!((k_hf.re / 10.7e3 - 1.0).abs() < 1e-3, "{k_hf}");
        // Lossy: the stiffness has a positive imaginary part (a dashpot) in between.
        assert!(m.stiffness(C64::new(0.0, 2.0 * PI * 20.0)).im > 0.0);
    }

    #[test]
    fn sealed_box_raises_the_resonance_by_the_air_spring() {
        let mut m = driver();
        let c = Chamber {
            volume_m3: 0.01,
            leak_r_al: None,
            absorption_r_ab: 0.0,
        };
        let k_air = m.sd_m2 * m.sd_m2 / c.compliance_m3_per_pa();
        m.enclosure = Enclosure::Sealed(c);
        m.le_h = 0.0;
        m.l2_h = 0.0;
        let fc = ((m.kms_n_per_m + k_air) / m.mms_kg).sqrt() / (2.0 * PI);
        // At fc the mechanical reactance vanishes: Z is real and maximal.
        let z = m.response(fc).impedance_ohm;
        assert!(z.im.abs() < 1e-6 * z.re, "{z}");
    }
}
