//! The state equations of model.md as a pure function of (parameters, controls, state, voltage).
//!
//! No `&mut self`, no sample rate, no allocation: integrators call [`derivative`].
//!
//! State vector (SI): `x` (m), `v` (m/s), `i` (A), `i2` (A, current through L2), `ΔT_v`,
//! `ΔT_m` (K), `p_b` (Pa, compliance pressure of the box behind the cone; of the front chamber
//! for band-pass), `q_p` (m³/s, port volume velocity, outwards), `p_r` (Pa, rear chamber of a
//! band-pass), and up to three creep deflections `x_c` (m). States a configuration does not
//! use stay at zero; they come last, so a configuration uses the first
//! [`Plant::active_states`] of them (the integrator skips the rest).
//!
//! Equations (model.md, "State and equations"; paper eqs. 1–4, Figs. 1–2):
//! ```text
//! u   = Re(T)·i + Le(x)·di/dt + Le'(x)·v·i + R2(x)·(i − i2) + Bl(x)·v
//! L2(x)·di2/dt + L2'(x)·v·i2 = R2(x)·(i − i2)
//! Mms·dv/dt = (Bl(x) + bf(x)·i)·i + ½·i²·Le'(x) + ½·i2²·L2'(x) − Kms(x)·(x − Σx_c) − Rms·v + Sd·p_cone
//! K_k·x_ck + R_k·dx_ck/dt = Kms(x)·(x − Σx_c)                     (creep, Kelvin–Voigt)
//!   or, Maxwell branches in parallel: Kms(x)·x + Σ K_k·(x − x_ck) in place of Kms(x)·(x − Σx_c),
//!   R_k·dx_ck/dt = K_k·(x − x_ck)
//! P = Re(T)·i² + R2(x)·(i − i2)²,  C_TV·dΔT_v/dt = P − (ΔT_v − ΔT_m)/R_TV,
//! C_TM·dΔT_m/dt = (ΔT_v − ΔT_m)/R_TV − ΔT_m/R_TM,  Re(T) = Re·(1 + α·ΔT_v)
//! box: dp/dt = −(U + p/R_AL)/C_AB (linear) or −γ(P0 + p)/(V + Sd·x)·(U + p/R_AL) (adiabatic),
//!      U = Sd·v + q_p the volume flow out of the box, p_box = p − R_AB·U,
//!      M_AP·dq_p/dt = p_box − R_AP·q_p
//! ```

#[cfg(doc)]
use super::arith::mul_add;
use super::lanes::Lane;
use super::lut::{CurrentLaw, Lut};
use crate::model::speaker::MAX_CREEP_ELEMENTS;
use crate::model::{Effect, Enclosure, Speaker, EFFECT_COUNT, GAMMA_AIR, STATIC_PRESSURE_PA};

/// Number of state variables.
pub const N_STATE: usize = 9 + MAX_CREEP_ELEMENTS;
/// Index of each state variable.
pub mod idx {
    /// Displacement x (m), positive = coil out.
    pub const X: usize = 0;
    /// Velocity v (m/s).
    pub const V: usize = 1;
    /// Current i (A).
    pub const I: usize = 2;
    /// Current through L2 (A).
    pub const I2: usize = 3;
    /// Voice-coil temperature rise ΔT_v (K).
    pub const TV: usize = 4;
    /// Magnet temperature rise ΔT_m (K).
    pub(crate) const TM: usize = 5;
    /// Box (band-pass: front chamber) compliance pressure (Pa).
    pub(crate) const PB: usize = 6;
    /// Port volume velocity (m³/s).
    pub(crate) const QP: usize = 7;
    /// Rear chamber pressure of a band-pass (Pa).
    pub(crate) const PR: usize = 8;
    /// First creep deflection (m); the others follow.
    pub(crate) const C0: usize = 9;
}

/// The state vector.
pub type State = [f64; N_STATE];

/// Number of columns of [`Plant::lut`].
pub(crate) const CURVE_COLUMNS: usize = 6;
/// Column of each curve in [`Plant::lut`].
pub(crate) mod col {
    /// Kms(x) (N/m).
    pub(crate) const KMS: usize = 0;
    /// Le(x) (H).
    pub(crate) const LE: usize = 1;
    /// L2(x) (H).
    pub(crate) const L2: usize = 2;
    /// R2(x) (Ω).
    pub(crate) const R2: usize = 3;
    /// bf(x) (N/A²).
    pub(crate) const BF: usize = 4;
    /// Bl(x) (T·m), read here when the coil is not shifted.
    pub(crate) const BL: usize = 5;
}

/// One air chamber with cooked constants.
#[derive(Clone, Copy, Debug)]
pub(crate) struct ChamberK {
    /// 1/C_A (Pa/m³), with C_A = V/(ρc²).
    pub(crate) inv_compliance: f64,
    /// V (m³).
    pub(crate) volume_m3: f64,
    /// 1/R_AL (m³/(Pa·s)); 0 = airtight.
    pub(crate) leak_conductance: f64,
    /// R_AB (Pa·s/m³).
    pub(crate) absorption: f64,
}

impl ChamberK {
    fn new(c: &crate::model::Chamber) -> ChamberK {
        ChamberK {
            inv_compliance: 1.0 / c.compliance_m3_per_pa(),
            volume_m3: c.volume_m3,
            leak_conductance: c.leak_r_al.map_or(0.0, |r| 1.0 / r),
            absorption: c.absorption_r_ab,
        }
    }

    /// dp/dt of the compliance pressure `p` for the volume flow `flow_out_m3_s` leaving the
    /// chamber, when the cone has enlarged the chamber by `sd_x_m3`; `s_box` blends the linear
    /// and the adiabatic law.
    #[inline(always)]
    fn pressure_rate<L: Lane, const FUSED: bool>(
        &self,
        p: L,
        flow_out_m3_s: L,
        sd_x_m3: L,
        s_box: f64,
    ) -> L {
        let k = L::splat;
        let flow = L::mul_add::<FUSED>(p, k(self.leak_conductance), flow_out_m3_s);
        let linear = -flow * k(self.inv_compliance);
        if s_box == 0.0 {
            return linear;
        }
        let volume = (k(self.volume_m3) + sd_x_m3).max(k(0.05 * self.volume_m3));
        let adiabatic = -k(GAMMA_AIR) * (k(STATIC_PRESSURE_PA) + p) / volume * flow;
        L::mul_add::<FUSED>(k(s_box), adiabatic - linear, linear)
    }
}

/// The acoustic load with cooked constants.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Acoustic {
    /// Infinite baffle.
    Baffle,
    /// Sealed box behind the cone.
    Sealed(ChamberK),
    /// Vented box: chamber, 1/M_AP, R_AP.
    Vented(ChamberK, f64, f64),
    /// Band-pass: rear chamber, front chamber, 1/M_AP, R_AP.
    Bandpass(ChamberK, ChamberK, f64, f64),
}

/// The parameters the equations read, cooked once from a [`Speaker`].
#[derive(Clone, Debug)]
pub struct Plant {
    /// Re at ambient (Ω).
    pub(crate) re_ohm: f64,
    /// 1/Mms (1/kg).
    pub(crate) inv_mms: f64,
    /// Rms (N·s/m).
    pub(crate) rms: f64,
    /// Sd (m²).
    pub(crate) sd_m2: f64,
    /// Rest values Kms(0) (N/m), Le(0) (H), L2(0) (H), R2(0) (Ω).
    pub(crate) rest: [f64; 4],
    /// Rest values of the tabulated columns in table order (Kms, Le, L2, R2, bf, Bl).
    pub(crate) rest_curves: [f64; CURVE_COLUMNS],
    /// Whether the L2 ∥ R2 branch exists.
    pub(crate) has_l2r2: bool,
    /// 1/R_TV, 1/C_TV, 1/R_TM, 1/C_TM, α.
    pub(crate) thermal: [f64; 5],
    /// Creep elements (K, 1/R); unused ones have K = 0, 1/R = 0.
    pub(crate) creep: [(f64, f64); MAX_CREEP_ELEMENTS],
    /// Number of creep elements.
    pub(crate) creep_count: usize,
    /// The creep elements are Maxwell branches in parallel with Kms(x) (else Kelvin–Voigt
    /// elements in series with it), see [`crate::model::CreepForm`].
    pub(crate) creep_parallel: bool,
    /// Acoustic load.
    pub(crate) acoustic: Acoustic,
    /// Static coil shift of the preset (m).
    pub(crate) coil_shift_m: f64,
    /// Bl(x) tabulated for the audio thread, read at `x + shift` when the coil is shifted.
    pub(crate) bl_lut: Lut<1>,
    /// Kms, Le, L2, R2, bf, Bl tabulated on one grid.
    pub(crate) lut: Lut<CURVE_COLUMNS>,
    /// Le(i) current law, if the speaker has one.
    pub(crate) le_i: Option<CurrentLaw>,
    /// How many leading state variables this configuration uses (the others stay 0): 6
    /// (x, v, i, i2, ΔT_v, ΔT_m) in a baffle, 7 sealed, 8 vented, 9 band-pass, 9 + n with n
    /// creep elements.
    pub(crate) active_states: usize,
}

impl Plant {
    /// Cooks the constants of a validated speaker.
    pub fn new(s: &Speaker) -> Plant {
        let t = &s.thermal;
        let mut creep = [(0.0, 0.0); MAX_CREEP_ELEMENTS];
        let mut creep_count = 0;
        if let Some(c) = &s.creep {
            for (slot, e) in creep.iter_mut().zip(&c.elements) {
                *slot = (e.k_n_per_m, 1.0 / e.r_kg_per_s);
                creep_count += 1;
            }
        }
        let acoustic = match &s.enclosure {
            Enclosure::InfiniteBaffle => Acoustic::Baffle,
            Enclosure::Sealed(c) => Acoustic::Sealed(ChamberK::new(c)),
            Enclosure::Vented(c, p) => {
                Acoustic::Vented(ChamberK::new(c), 1.0 / p.mass_kg_per_m4, p.resistance_r_ap)
            }
            Enclosure::Bandpass { rear, front, port } => Acoustic::Bandpass(
                ChamberK::new(rear),
                ChamberK::new(front),
                1.0 / port.mass_kg_per_m4,
                port.resistance_r_ap,
            ),
        };
        Plant {
            re_ohm: s.re_ohm,
            inv_mms: 1.0 / s.mms_kg,
            rms: s.rms_kg_per_s,
            sd_m2: s.sd_m2,
            rest: [s.kms.rest(), s.le.rest(), s.l2.rest(), s.r2.rest()],
            rest_curves: [
                s.kms.rest(),
                s.le.rest(),
                s.l2.rest(),
                s.r2.rest(),
                s.bf.rest(),
                s.bl.rest(),
            ],
            has_l2r2: s.has_l2r2(),
            thermal: [
                1.0 / t.r_tv_k_per_w,
                1.0 / t.c_tv_j_per_k,
                1.0 / t.r_tm_k_per_w,
                1.0 / t.c_tm_j_per_k,
                t.alpha_per_k,
            ],
            creep,
            creep_count,
            creep_parallel: s
                .creep
                .as_ref()
                .is_some_and(|c| c.form == crate::model::CreepForm::ParallelMaxwell),
            acoustic,
            coil_shift_m: s.coil_shift_m,
            bl_lut: Lut::new([&s.bl]),
            lut: Lut::new([&s.kms, &s.le, &s.l2, &s.r2, &s.bf, &s.bl]),
            le_i: (!s.le_i.is_constant() || s.le_i.rest() != 1.0).then(|| CurrentLaw::new(&s.le_i)),
            active_states: if creep_count > 0 {
                idx::C0 + creep_count
            } else {
                match acoustic {
                    Acoustic::Baffle => idx::TM + 1,
                    Acoustic::Sealed(..) => idx::PB + 1,
                    Acoustic::Vented(..) => idx::QP + 1,
                    Acoustic::Bandpass(..) => idx::PR + 1,
                }
            },
        }
    }
}

/// Effect strengths and the coil shift, with the rest values they imply, cooked whenever a
/// control moves.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Controls {
    /// Strength of each effect in `[0, 1]`, indexed by [`Effect::index`].
    pub(crate) strength: [f64; EFFECT_COUNT],
    /// Total coil shift (preset + runtime) (m): Bl(x) is evaluated at `x + shift`.
    pub(crate) coil_shift_m: f64,
    /// Rest values P(0) used when an effect is (partly) off.
    pub(crate) bl_rest: f64,
    /// Kms(0) (N/m).
    pub(crate) kms_rest: f64,
    /// Le(0) (H).
    pub(crate) le_rest: f64,
    /// L2(0) (H).
    pub(crate) l2_rest: f64,
    /// R2(0) (Ω).
    pub(crate) r2_rest: f64,
    /// Whether any effect reads the shared table (else its look-up is skipped: every blend
    /// then yields the rest value exactly).
    pub(crate) curves_on: bool,
    /// Whether Bl is read from the shared table's Bl(x) column (total coil shift exactly 0,
    /// so Bl is wanted at x like the other curves) rather than from [`Plant::bl_lut`] at
    /// `x + shift`: one look-up per stage instead of two.
    pub(crate) bl_in_table: bool,
}

impl Controls {
    /// Cooks strengths and a runtime coil shift (m, added to the preset's) for `plant`.
    pub fn cook(plant: &Plant, strength: [f64; EFFECT_COUNT], runtime_shift_m: f64) -> Controls {
        let shift = plant.coil_shift_m + runtime_shift_m;
        let bl_in_table = shift == 0.0;
        Controls {
            strength,
            coil_shift_m: shift,
            bl_rest: plant.bl_lut.eval(shift).0[0],
            kms_rest: plant.rest[0],
            le_rest: plant.rest[1],
            l2_rest: plant.rest[2],
            r2_rest: plant.rest[3],
            curves_on: bl_in_table && strength[Effect::Bl.index()] != 0.0
                || [
                    Effect::Kms,
                    Effect::Le,
                    Effect::L2,
                    Effect::R2,
                    Effect::FluxModulation,
                    Effect::Reluctance,
                ]
                .iter()
                .any(|e| strength[e.index()] != 0.0),
            bl_in_table,
        }
    }

    #[inline]
    fn s(&self, e: Effect) -> f64 {
        self.strength[e.index()]
    }
}

/// The constants the state equations multiply by, as lanes, cooked from a plant and its
/// controls ([`LaneConsts::cook`]) whenever a control moves. For one channel they are the plain
/// values; for a pair each is one register-wide operand that the arithmetic reads from memory,
/// instead of broadcasting a scalar anew at every stage.
#[derive(Clone, Copy, Debug)]
pub(crate) struct LaneConsts<L> {
    /// Bl at the rest position (T·m), its strength, and the total coil shift (m).
    bl_rest: L,
    s_bl: L,
    coil_shift_m: L,
    /// (strength, rest value) of Kms, Le, L2, R2.
    kms: (L, L),
    le: (L, L),
    l2: (L, L),
    r2: (L, L),
    /// Strength of the flux modulation, of the reluctance force.
    s_bf: L,
    s_reluctance: L,
    /// Re (Ω) and strength × α (1/K) of the heating.
    re_ohm: L,
    heating_per_k: L,
    /// −Rms (N·s/m), 1/Mms (1/kg), Sd (m²).
    neg_rms: L,
    inv_mms: L,
    sd_m2: L,
    /// 1/R_TV, 1/C_TV, 1/R_TM, 1/C_TM.
    thermal: [L; 4],
    one: L,
    half: L,
}

impl<L: Lane> LaneConsts<L> {
    /// Cooks the constants of `plant` under the controls `c`.
    #[inline(always)]
    pub(crate) fn cook(plant: &Plant, c: &Controls) -> LaneConsts<L> {
        let k = L::splat;
        let [g_tv, inv_ctv, g_tm, inv_ctm, alpha] = plant.thermal;
        LaneConsts {
            bl_rest: k(c.bl_rest),
            s_bl: k(c.s(Effect::Bl)),
            coil_shift_m: k(c.coil_shift_m),
            kms: (k(c.s(Effect::Kms)), k(c.kms_rest)),
            le: (k(c.s(Effect::Le)), k(c.le_rest)),
            l2: (k(c.s(Effect::L2)), k(c.l2_rest)),
            r2: (k(c.s(Effect::R2)), k(c.r2_rest)),
            s_bf: k(c.s(Effect::FluxModulation)),
            s_reluctance: k(c.s(Effect::Reluctance)),
            re_ohm: k(plant.re_ohm),
            heating_per_k: k(c.s(Effect::Heating) * alpha),
            neg_rms: k(-plant.rms),
            inv_mms: k(plant.inv_mms),
            sd_m2: k(plant.sd_m2),
            thermal: [k(g_tv), k(inv_ctv), k(g_tm), k(inv_ctm)],
            one: k(1.0),
            half: k(0.5),
        }
    }
}

/// Blends a curve value with its rest value: `P(0) + s·(P(x) − P(0))`, slope `s·P'(x)`, with
/// `(s, P(0)) = strength_rest`.
#[inline(always)]
fn blend<L: Lane, const FUSED: bool>(value: L, slope: L, strength_rest: (L, L)) -> (L, L) {
    let (s, rest) = strength_rest;
    (L::mul_add::<FUSED>(s, value - rest, rest), s * slope)
}

/// Time derivative of the state, and `dq/dt` (m³/s²) of the radiating volume velocity
/// (cone for baffle and sealed, cone + port for vented, port alone for band-pass).
///
/// Pure and allocation-free; a non-finite input yields a non-finite output that the caller's
/// guard catches.
#[inline(always)]
pub fn derivative(plant: &Plant, c: &Controls, z: &State, u: f64) -> (State, f64) {
    derivative_with::<false>(plant, c, z, u)
}

/// [`derivative`] with the multiply-adds fused or not ([`mul_add`]).
#[inline(always)]
pub(crate) fn derivative_with<const FUSED: bool>(
    plant: &Plant,
    c: &Controls,
    z: &State,
    u: f64,
) -> (State, f64) {
    derivative_lanes::<f64, FUSED>(plant, c, &LaneConsts::cook(plant, c), z, u)
}

/// [`derivative_with`] for every lane of `L` at once (one speaker model and one set of
/// controls, one state per lane), with the constants `kc` cooked from them: each lane's result
/// is the one-lane result bit for bit.
///
/// Each force and voltage term is one function below (`force_factor`, `parallel_branch`,
/// `current_law`, `suspension`, `acoustic_load`, `motor_force`, `thermal_rates`); this one
/// reads the curves, calls them and sums the equations of the module docs.
#[inline(always)]
pub(crate) fn derivative_lanes<L: Lane, const FUSED: bool>(
    plant: &Plant,
    c: &Controls,
    kc: &LaneConsts<L>,
    z: &[L; N_STATE],
    u: L,
) -> ([L; N_STATE], L) {
    let curves = curves_at::<L, FUSED>(plant, c, z[idx::X]);
    derivative_with_curves::<L, FUSED>(plant, c, kc, z, u, &curves)
}

/// [`derivative_lanes`] with the curves at `z`'s displacement already read
/// ([`curves_at`]): for several evaluations at one position (the compensator's inverse).
#[inline(always)]
pub(crate) fn derivative_with_curves<L: Lane, const FUSED: bool>(
    plant: &Plant,
    c: &Controls,
    kc: &LaneConsts<L>,
    z: &[L; N_STATE],
    u: L,
    curves: &Curves<L>,
) -> ([L; N_STATE], L) {
    use idx::*;
    let k = L::splat;
    let fma = |a: L, b: L, c: L| L::mul_add::<FUSED>(a, b, c);
    let (x, v, i, i2) = (z[X], z[V], z[I], z[I2]);
    let mut dz = [k(0.0); N_STATE];

    // Kms, Le, L2, R2, bf (and Bl when the coil is not shifted) at x, one table look-up.
    let (cv, cd) = (&curves.0, &curves.1);
    let bl = force_factor::<L, FUSED>(plant, c, kc, x, cv);
    let (kms, _) = blend::<L, FUSED>(cv[col::KMS], cd[col::KMS], kc.kms);
    let (le, dle) = blend::<L, FUSED>(cv[col::LE], cd[col::LE], kc.le);
    let bf = kc.s_bf * cv[col::BF];
    let re = kc.re_ohm * fma(kc.heating_per_k, z[TV], kc.one);

    // Electrical branch (series Re, Le(x)·g(i); L2(x) ∥ R2(x)).
    let branch = parallel_branch::<L, FUSED>(plant, kc, cv, cd, v, i, i2);
    dz[I2] = branch.di2_dt;
    let law = current_law::<L>(plant, c, kc, i);
    // u − Re·i − R2·(i − i2) − Bl·v − Le'·g·v·i, as two independent halves.
    let drive = fma(-re, i, u);
    let losses = fma(bl, v, branch.r2 * branch.i_r2);
    dz[I] = (drive - losses - dle * law.g * v * i) / (le * law.g_inc);

    // Mechanics (paper eqs. 1–2): motor force, suspension with creep, damping, acoustic load.
    let f_suspension = suspension::<L, FUSED>(plant, c, kms, x, z, &mut dz);
    let (p_cone, port_accel) = acoustic_load::<L, FUSED>(plant, c, kc, x, v, z, &mut dz);
    let f_motor = motor_force::<L, FUSED>(kc, bl, bf, i, law.co_energy, cd[col::LE], branch.fm2);
    let f_load = fma(kc.neg_rms, v, fma(kc.sd_m2, p_cone, -f_suspension));
    dz[X] = v;
    dz[V] = (f_motor + f_load) * kc.inv_mms;

    let power = coil_power::<L, FUSED>(re, i, &branch);
    (dz[TV], dz[TM]) = thermal_rates::<L, FUSED>(kc, power, z[TV], z[TM]);

    let q_dot = match plant.acoustic {
        Acoustic::Bandpass(..) => port_accel,
        _ => fma(kc.sd_m2, dz[V], port_accel),
    };
    (dz, q_dot)
}

/// The values and the slopes of the tabulated curves at one displacement, in the columns of
/// [`col`].
pub(crate) type Curves<L> = ([L; CURVE_COLUMNS], [L; CURVE_COLUMNS]);

/// Kms, Le, L2, R2, bf (and Bl when the coil is not shifted) and their slopes at `x` in one
/// table look-up; the rest values and zero slopes when no curve effect is on.
#[inline(always)]
pub(crate) fn curves_at<L: Lane, const FUSED: bool>(
    plant: &Plant,
    c: &Controls,
    x: L,
) -> Curves<L> {
    if c.curves_on {
        L::curves::<CURVE_COLUMNS, FUSED>(&plant.lut, x)
    } else {
        (
            plant.rest_curves.map(L::splat),
            [L::splat(0.0); CURVE_COLUMNS],
        )
    }
}

/// How di/dt (A/s) of [`derivative_lanes`] rises per volt of drive (A/(s·V)) at the state `z`:
/// the electrical equation is affine in the voltage, with the slope 1/(Le(x)·g_inc(i)) (the
/// incremental inductance). `curves`: [`curves_at`] `z`'s displacement. The compensator's
/// inverse of the electrical equation uses it.
#[inline(always)]
pub(crate) fn current_rate_per_volt<L: Lane, const FUSED: bool>(
    plant: &Plant,
    c: &Controls,
    kc: &LaneConsts<L>,
    z: &[L; N_STATE],
    curves: &Curves<L>,
) -> L {
    let (cv, cd) = curves;
    let (le, _) = blend::<L, FUSED>(cv[col::LE], cd[col::LE], kc.le);
    let law = current_law::<L>(plant, c, kc, z[idx::I]);
    kc.one / (le * law.g_inc)
}

/// dv/dt of [`derivative_lanes`] as a function of the current alone, the other states held:
/// without the current law Le(i) (`g = 1`) the motor force `(Bl + bf·i)·i + s·½·i²·Le'(x)`
/// (plus terms free of i) makes it the quadratic `a(0) + b·i + c·i²`. Returns
/// `(b, c)` in (m/s²)/A and (m/s²)/A²: `b = Bl(x)/Mms`, `c = (bf(x) + s·½·Le'(x))/Mms`, the
/// same terms as [`motor_force`]. Meaningless while Le(i) acts (the caller checks).
/// `curves`: [`curves_at`] `z`'s displacement. The compensator solves the current from it.
#[inline(always)]
pub(crate) fn accel_per_current<L: Lane, const FUSED: bool>(
    plant: &Plant,
    c: &Controls,
    kc: &LaneConsts<L>,
    z: &[L; N_STATE],
    curves: &Curves<L>,
) -> (L, L) {
    let x = z[idx::X];
    let (cv, cd) = curves;
    let bl = force_factor::<L, FUSED>(plant, c, kc, x, cv);
    let bf = kc.s_bf * cv[col::BF];
    let quadratic = L::mul_add::<FUSED>(kc.s_reluctance * kc.half, cd[col::LE], bf);
    (bl * kc.inv_mms, quadratic * kc.inv_mms)
}

/// Force factor Bl(x) (T·m) at the coil position `x + shift`, blended with its strength: from
/// the shared table `cv` when the coil is not shifted, else from its own table.
#[inline(always)]
fn force_factor<L: Lane, const FUSED: bool>(
    plant: &Plant,
    c: &Controls,
    kc: &LaneConsts<L>,
    x: L,
    cv: &[L; CURVE_COLUMNS],
) -> L {
    if c.s(Effect::Bl) == 0.0 {
        return kc.bl_rest;
    }
    let b = if c.bl_in_table {
        cv[col::BL]
    } else {
        L::curves::<1, FUSED>(&plant.bl_lut, x + kc.coil_shift_m).0[0]
    };
    L::mul_add::<FUSED>(kc.s_bl, b - kc.bl_rest, kc.bl_rest)
}

/// The L2(x) ∥ R2(x) branch of the electrical circuit (zero when the speaker has none).
struct Branch<L> {
    /// R2(x) (Ω) and the current through it, i − i2 (A).
    r2: L,
    i_r2: L,
    /// ½·i2²·L2'(x) (N): the branch's reluctance force, from the curve's own slope.
    fm2: L,
    /// di2/dt (A/s) from `L2(x)·di2/dt + L2'(x)·v·i2 = R2(x)·(i − i2)`.
    di2_dt: L,
}

#[inline(always)]
fn parallel_branch<L: Lane, const FUSED: bool>(
    plant: &Plant,
    kc: &LaneConsts<L>,
    cv: &[L; CURVE_COLUMNS],
    cd: &[L; CURVE_COLUMNS],
    v: L,
    i: L,
    i2: L,
) -> Branch<L> {
    let zero = L::splat(0.0);
    if !plant.has_l2r2 {
        return Branch {
            r2: zero,
            i_r2: zero,
            fm2: zero,
            di2_dt: zero,
        };
    }
    let (l2, dl2) = blend::<L, FUSED>(cv[col::L2], cd[col::L2], kc.l2);
    let (r2, _) = blend::<L, FUSED>(cv[col::R2], cd[col::R2], kc.r2);
    let i_r2 = i - i2;
    Branch {
        r2,
        i_r2,
        // Reluctance uses the curve's own slope (see `motor_force`), not the blended one.
        fm2: kc.half * i2 * i2 * cd[col::L2],
        di2_dt: L::mul_add::<FUSED>(r2, i_r2, -(dl2 * v * i2)) / l2,
    }
}

/// Inductance versus current, blended with its strength (flux linkage ψ = Le(x)·g(i)·i).
struct LawTerms<L> {
    /// g(i) = L(i)/L(0): the motional term is Le'(x)·g·i·v.
    g: L,
    /// g + i·g': the incremental inductance is Le(x)·g_inc.
    g_inc: L,
    /// G(i) = ∫₀ⁱ g(j)·j dj (A²): the co-energy is Le(x)·G (½·i² without Le(i)).
    co_energy: L,
}

#[inline(always)]
fn current_law<L: Lane>(plant: &Plant, c: &Controls, kc: &LaneConsts<L>, i: L) -> LawTerms<L> {
    match &plant.le_i {
        Some(law) if c.s(Effect::LeCurrent) > 0.0 => {
            let s_li = L::splat(c.s(Effect::LeCurrent));
            let (gv, dg, big) = L::current_law(law, i);
            let g = kc.one + s_li * (gv - kc.one);
            let half_i2 = kc.half * i * i;
            LawTerms {
                g,
                g_inc: g + s_li * dg * i,
                co_energy: half_i2 + s_li * (big - half_i2),
            }
        }
        _ => LawTerms {
            g: kc.one,
            g_inc: kc.one,
            co_energy: kc.half * i * i,
        },
    }
}

/// The suspension's restoring force (N, pulling the cone back) with creep, and the creep
/// states' rates into `dz`.
#[inline(always)]
fn suspension<L: Lane, const FUSED: bool>(
    plant: &Plant,
    c: &Controls,
    kms: L,
    x: L,
    z: &[L; N_STATE],
    dz: &mut [L; N_STATE],
) -> L {
    use idx::C0;
    let k = L::splat;
    let fma = |a: L, b: L, c: L| L::mul_add::<FUSED>(a, b, c);
    let s_creep = c.s(Effect::Creep);
    if plant.creep_parallel {
        // Maxwell branches in parallel with Kms(x): F = Kms(x)·x + s·Σ K_k·(x − x_ck),
        // R_k·dx_ck/dt = K_k·(x − x_ck).
        let mut f_branches = k(0.0);
        for n in 0..plant.creep_count {
            let (kc, inv_rc) = plant.creep[n];
            let stretch = x - z[C0 + n];
            dz[C0 + n] = stretch * k(kc * inv_rc);
            f_branches = fma(k(kc), stretch, f_branches);
        }
        fma(k(s_creep), f_branches, kms * x)
    } else {
        // Kelvin–Voigt elements in series: F = Kms(x)·(x − Σx_c), K_k·x_ck + R_k·dx_ck/dt = F.
        let mut x_creep = k(0.0);
        for n in 0..plant.creep_count {
            x_creep = x_creep + z[C0 + n];
        }
        let f_spring = kms * (x - x_creep);
        for n in 0..plant.creep_count {
            let (kc, inv_rc) = plant.creep[n];
            dz[C0 + n] = fma(k(-kc), z[C0 + n], f_spring) * k(inv_rc);
        }
        if s_creep == 1.0 {
            f_spring
        } else {
            kms * fma(k(-s_creep), x_creep, x)
        }
    }
}

/// The acoustic load: the pressure (Pa) pushing the cone outwards and the port's dq/dt
/// (m³/s²), with the chambers' and the port's rates into `dz`.
#[inline(always)]
fn acoustic_load<L: Lane, const FUSED: bool>(
    plant: &Plant,
    c: &Controls,
    kc: &LaneConsts<L>,
    x: L,
    v: L,
    z: &[L; N_STATE],
    dz: &mut [L; N_STATE],
) -> (L, L) {
    use idx::{PB, PR, QP};
    let k = L::splat;
    let fma = |a: L, b: L, c: L| L::mul_add::<FUSED>(a, b, c);
    let s_box = c.s(Effect::BoxCompression);
    let sd = kc.sd_m2;
    match plant.acoustic {
        Acoustic::Baffle => (k(0.0), k(0.0)),
        Acoustic::Sealed(ch) => {
            let flow = sd * v;
            dz[PB] = ch.pressure_rate::<L, FUSED>(z[PB], flow, sd * x, s_box);
            (fma(k(-ch.absorption), flow, z[PB]), k(0.0))
        }
        Acoustic::Vented(ch, inv_map, rap) => {
            let flow = fma(sd, v, z[QP]);
            dz[PB] = ch.pressure_rate::<L, FUSED>(z[PB], flow, sd * x, s_box);
            let p_box = fma(k(-ch.absorption), flow, z[PB]);
            dz[QP] = fma(k(-rap), z[QP], p_box) * k(inv_map);
            (p_box, dz[QP])
        }
        Acoustic::Bandpass(rear, front, inv_map, rap) => {
            let rear_flow = sd * v;
            dz[PR] = rear.pressure_rate::<L, FUSED>(z[PR], rear_flow, sd * x, s_box);
            let p_rear = fma(k(-rear.absorption), rear_flow, z[PR]);
            let front_flow = fma(-sd, v, z[QP]);
            dz[PB] = front.pressure_rate::<L, FUSED>(z[PB], front_flow, -sd * x, s_box);
            let p_front = fma(k(-front.absorption), front_flow, z[PB]);
            dz[QP] = fma(k(-rap), z[QP], p_front) * k(inv_map);
            (p_rear - p_front, dz[QP])
        }
    }
}

/// The motor force (N): `(Bl(x) + bf(x)·i)·i` plus the reluctance force from the co-energy,
/// `Le'(x)·G(i) + ½·i2²·L2'(x)`. The reluctance force uses the slopes of the Le(x), L2(x)
/// curves themselves (`dle_curve`, `fm2`), so that "reluctance alone" (the paper's separated
/// nonlinearity, every other parameter at rest) is the force of the real curves; with Le(x),
/// L2(x) and the reluctance force all on, the model is conservative (tests/engine_numerics.rs).
#[inline(always)]
fn motor_force<L: Lane, const FUSED: bool>(
    kc: &LaneConsts<L>,
    bl: L,
    bf: L,
    i: L,
    co_energy: L,
    dle_curve: L,
    fm2: L,
) -> L {
    let fma = |a: L, b: L, c: L| L::mul_add::<FUSED>(a, b, c);
    let f_reluctance = kc.s_reluctance * fma(co_energy, dle_curve, fm2);
    fma(fma(bf, i, bl), i, f_reluctance)
}

/// The power (W) dissipated in the coil, `Re·i² + R2(0)·(i − i2)²`, of a model at rest in
/// every curve with heating off (the power of [`derivative_lanes`] under those controls, the
/// same operations): what [`super::linear_step`] steps the temperatures with.
#[inline(always)]
pub(crate) fn rest_coil_power<L: Lane, const FUSED: bool>(
    plant: &Plant,
    kc: &LaneConsts<L>,
    i: L,
    i2: L,
) -> L {
    let zero = L::splat(0.0);
    let branch = Branch {
        r2: if plant.has_l2r2 { kc.r2.1 } else { zero },
        i_r2: if plant.has_l2r2 { i - i2 } else { zero },
        fm2: zero,
        di2_dt: zero,
    };
    coil_power::<L, FUSED>(kc.re_ohm, i, &branch)
}

/// `Re(T)·i² + R2(x)·(i − i2)²` (W), the power dissipated in the coil.
#[inline(always)]
fn coil_power<L: Lane, const FUSED: bool>(re: L, i: L, branch: &Branch<L>) -> L {
    L::mul_add::<FUSED>(re * i, i, branch.r2 * branch.i_r2 * branch.i_r2)
}

/// The thermal circuit (paper Fig. 2): (dΔT_v/dt, dΔT_m/dt) (K/s) for the power (W)
/// dissipated in the coil ([`coil_power`]) and the temperature rises (K).
#[inline(always)]
pub(crate) fn thermal_rates<L: Lane, const FUSED: bool>(
    kc: &LaneConsts<L>,
    power: L,
    t_v: L,
    t_m: L,
) -> (L, L) {
    let [g_tv, inv_ctv, g_tm, inv_ctm] = kc.thermal;
    let flow_vm = (t_v - t_m) * g_tv;
    (
        (power - flow_vm) * inv_ctv,
        L::mul_add::<FUSED>(-t_m, g_tm, flow_vm) * inv_ctm,
    )
}
