//! The fit's parameter vector and how it maps onto a [`Speaker`].
//!
//! Every parameter is normalised to order 1 and is **zero at the input model**, so that
//! iteration 0 of every fit *is* the input and a fit can only improve on it (issue 11):
//! - positive scalars (Re, Mms, Rms, Sd, the rest values of Bl, Kms, Le, L2, R2, thermal and
//!   creep constants) are `log(value / input value)`;
//! - a curve `P(x)` gets an additive correction in its own family,
//!   `P(x) = e^s·[P_in(x) + P_in(0)·Σ_k d_k·(T_k(u) − T_k(0))]`, `u = x/X`, `T_k` the
//!   Chebyshev polynomials and `X` the covered excursion. `T_k(u) − T_k(0)` vanishes at rest,
//!   so `d_k` changes the shape and never the rest value; Chebyshev terms keep the columns of
//!   the Jacobian well conditioned over `|u| ≤ 1`. A polynomial input stays a polynomial of
//!   its degree and parity (an 8th-order LSI Bl(x) keeps 8 orders, an even Kms(x) stays even),
//!   a table input gets the correction at its knots ([`Family`]);
//! - flux modulation adds `(Bl0/I_ref)·Σ_k b_k·u^k` to the input's bf(x) (k ≥ 0);
//! - Le(i) adds `Σ_k c_k·(i/I_ref)^k` (k ≥ 1) to the input's `g(i) = L(i)/L(0)`, so `g(0) = 1`
//!   as the model requires.
//!
//! A richer family (higher degree, the missing parity) is only used when asked: the diagnosis
//! offers it as a candidate, `fit --richer` takes it ([`Extent::Richer`]).

use crate::model::speaker::ALPHA_COPPER_PER_K;
use crate::model::{Creep, CreepElement, CreepForm, Curve, Effect, Speaker, Strengths};
use serde::Serialize;

/// A curve of the model.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum CurveId {
    /// Bl(x).
    Bl,
    /// Kms(x).
    Kms,
    /// Le(x).
    Le,
    /// L2(x).
    L2,
    /// R2(x).
    R2,
}

impl CurveId {
    /// The curve of `s`.
    pub(crate) fn get(self, s: &Speaker) -> &Curve {
        match self {
            CurveId::Bl => &s.bl,
            CurveId::Kms => &s.kms,
            CurveId::Le => &s.le,
            CurveId::L2 => &s.l2,
            CurveId::R2 => &s.r2,
        }
    }
    fn get_mut(self, s: &mut Speaker) -> &mut Curve {
        match self {
            CurveId::Bl => &mut s.bl,
            CurveId::Kms => &mut s.kms,
            CurveId::Le => &mut s.le,
            CurveId::L2 => &mut s.l2,
            CurveId::R2 => &mut s.r2,
        }
    }
    /// Short name.
    pub(crate) fn key(self) -> &'static str {
        match self {
            CurveId::Bl => "bl",
            CurveId::Kms => "kms",
            CurveId::Le => "le",
            CurveId::L2 => "l2",
            CurveId::R2 => "r2",
        }
    }
    /// The curve of an effect (`None` for effects that are not a curve over x).
    pub(crate) fn of_effect(e: Effect) -> Option<CurveId> {
        Some(match e {
            Effect::Bl => CurveId::Bl,
            Effect::Kms => CurveId::Kms,
            Effect::Le => CurveId::Le,
            Effect::L2 => CurveId::L2,
            Effect::R2 => CurveId::R2,
            _ => return None,
        })
    }
    const ALL: [CurveId; 5] = [
        CurveId::Bl,
        CurveId::Kms,
        CurveId::Le,
        CurveId::L2,
        CurveId::R2,
    ];
}

/// A positive scalar of the model.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum Scalar {
    /// Re (Ω).
    Re,
    /// Mms (kg).
    Mms,
    /// Rms (N·s/m).
    Rms,
    /// Sd (m²): only the pressure sees it (in an infinite baffle).
    Sd,
    /// Rest value of a curve (scales the whole curve).
    Rest(CurveId),
    /// R_TV (K/W).
    ThermalR,
    /// C_TV (J/K).
    ThermalC,
    /// Creep element stiffness K (N/m).
    CreepK(usize),
    /// Creep element time constant R/K (s).
    CreepTau(usize),
}

/// One fitted parameter (zero at the input model).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub enum Param {
    /// `log(value/input)` of a positive scalar.
    LogScale(Scalar),
    /// Chebyshev correction `d_k` (k ≥ 1) of a curve, relative to its rest value.
    Shape(CurveId, u32),
    /// Flux-modulation correction `b_k` (k ≥ 0).
    FluxMod(u32),
    /// Le(i) correction `c_k` (k ≥ 1) of `g(i) = L(i)/L(0)`.
    LeCurrent(u32),
}

impl Param {
    /// A readable name: `re`, `bl.d2`, `bf.b0`, `thermal.r_tv`, `creep0.k`.
    pub(crate) fn name(&self) -> String {
        match self {
            Param::LogScale(s) => match s {
                Scalar::Re => "re".into(),
                Scalar::Mms => "mms".into(),
                Scalar::Rms => "rms".into(),
                Scalar::Sd => "sd".into(),
                Scalar::Rest(c) => c.key().into(),
                Scalar::ThermalR => "thermal.r_tv".into(),
                Scalar::ThermalC => "thermal.c_tv".into(),
                Scalar::CreepK(i) => format!("creep{i}.k"),
                Scalar::CreepTau(i) => format!("creep{i}.tau"),
            },
            Param::Shape(c, k) => format!("{}.d{k}", c.key()),
            Param::FluxMod(k) => format!("bf.b{k}"),
            Param::LeCurrent(k) => format!("le_i.c{k}"),
        }
    }
}

/// Which correction family a curve gets.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Extent {
    /// The input's own family: a polynomial's degree and parity, a table's knots (order
    /// [`TABLE_ORDER`]); nothing for a constant.
    Own,
    /// A richer family: both parities, two orders more (at least [`added_order`]).
    Richer,
}

/// Correction order of a table curve in its own family.
pub(crate) const TABLE_ORDER: u32 = 6;

/// Polynomial order of a curve newly added to a model (it was constant).
pub(crate) fn added_order(c: CurveId) -> u32 {
    match c {
        CurveId::Bl | CurveId::Kms => 4,
        CurveId::Le | CurveId::L2 | CurveId::R2 => 2,
    }
}

/// The correction orders of `curve` (curve `c` of the input) in `extent`.
pub(crate) fn shape_orders(c: CurveId, curve: &Curve, extent: Extent) -> Vec<u32> {
    if curve.is_constant() {
        return match extent {
            Extent::Own => Vec::new(),
            Extent::Richer => (1..=added_order(c)).collect(),
        };
    }
    match (curve.polynomial_coeffs(), extent) {
        (Some(p), Extent::Own) => {
            let degree = p.iter().rposition(|a| *a != 0.0).unwrap_or(0) as u32;
            let has = |parity: u32| (1..=degree).any(|k| k % 2 == parity && p[k as usize] != 0.0);
            let (odd, even) = (has(1), has(0));
            (1..=degree)
                .filter(|k| if k % 2 == 1 { odd } else { even })
                .collect()
        }
        (Some(p), Extent::Richer) => {
            let degree = p.iter().rposition(|a| *a != 0.0).unwrap_or(0) as u32;
            (1..=(degree + 2).max(added_order(c))).collect()
        }
        (None, Extent::Own) => (1..=TABLE_ORDER).collect(),
        (None, Extent::Richer) => (1..=TABLE_ORDER + 2).collect(),
    }
}

/// Largest |log-scale| of a positive scalar (e³ ≈ 20).
pub(crate) const MAX_LOG_SCALE: f64 = 3.0;

/// Order of the flux-modulation correction (b_0 … b_n).
pub(crate) const BF_ORDER: u32 = 1;

/// Order of the Le(i) correction (c_1 … c_n): an asymmetric (c_1) and a symmetric (c_2)
/// change of the inductance with current.
pub(crate) const LE_I_ORDER: u32 = 2;

/// The fitted g(i) is defined over ±this × I_ref (the peak current).
pub(crate) const LE_I_RANGE: f64 = 1.1;

/// Time constants of the creep branches a fit adds (s): one per decade over the
/// recordings' time scales (a 6 s recording cannot tell slower ones from Kms).
pub(crate) const ADDED_CREEP_TAUS_S: [f64; 3] = [0.005, 0.05, 0.5];

/// Stiffness of each added creep branch, relative to Kms(0).
pub(crate) const ADDED_CREEP_K_RATIO: f64 = 0.03;

/// The input model, the covered range and the parameter list: turns a parameter vector into
/// a [`Speaker`] and [`Strengths`].
#[derive(Clone, Debug)]
pub struct ParamMap {
    /// The input model (every parameter zero).
    pub(crate) base: Speaker,
    /// Effect strengths of the model (effects without parameters are switched here).
    pub strengths: Strengths,
    /// Covered excursion range (m): corrections are defined here.
    pub(crate) range_m: (f64, f64),
    /// Normalising excursion X (m).
    pub(crate) x_ref_m: f64,
    /// Normalising current I_ref (A) of the flux modulation and Le(i).
    pub(crate) i_ref_a: f64,
    /// The parameters, in vector order.
    pub(crate) params: Vec<Param>,
}

/// Monomial coefficients (ascending powers of u) of `Σ_k d_k·(T_k(u) − T_k(0))`.
fn chebyshev_correction(terms: &[(u32, f64)]) -> Vec<f64> {
    let n = terms.iter().map(|t| t.0).max().unwrap_or(0) as usize;
    let mut out = vec![0.0; n + 1];
    // T_0 = 1, T_1 = u, T_{k+1} = 2u·T_k − T_{k−1}.
    let mut prev = vec![1.0];
    let mut cur = vec![0.0, 1.0];
    let mut t = vec![prev.clone(), cur.clone()];
    for _ in 2..=n {
        let mut next = vec![0.0; cur.len() + 1];
        for (j, c) in cur.iter().enumerate() {
            next[j + 1] += 2.0 * c;
        }
        for (j, p) in prev.iter().enumerate() {
            next[j] -= p;
        }
        prev = std::mem::replace(&mut cur, next);
        t.push(cur.clone());
    }
    for &(k, d) in terms {
        for (j, c) in t[k as usize].iter().enumerate() {
            out[j] += d * c;
        }
        out[0] -= d * t[k as usize][0];
    }
    out
}

/// `curve + add` (SI ascending powers) in the curve's own family: a polynomial over the
/// intersection of its range with `range` (the whole `range` for a constant), a table with
/// `add` evaluated at each knot clamped into `range`. The positive flag is kept.
pub(crate) fn add_polynomial(curve: &Curve, add: &[f64], range: (f64, f64)) -> Curve {
    if add.iter().all(|a| *a == 0.0) {
        return curve.clone();
    }
    let horner = |x: f64| add.iter().rev().fold(0.0, |acc, a| acc * x + a);
    let out = if let Some((xs, ys)) = curve.table_points() {
        let ys = xs
            .iter()
            .zip(ys)
            .map(|(x, y)| y + horner(x.clamp(range.0, range.1)))
            .collect();
        Curve::table(xs.to_vec(), ys)
    } else {
        let p = curve.polynomial_coeffs().unwrap_or(&[0.0]);
        let n = p.len().max(add.len());
        let sum = (0..n)
            .map(|k| p.get(k).copied().unwrap_or(0.0) + add.get(k).copied().unwrap_or(0.0))
            .collect();
        let (lo, hi) = curve.range_m();
        let r = if curve.is_constant() {
            range
        } else {
            (lo.max(range.0), hi.min(range.1))
        };
        Curve::polynomial(sum, r)
    };
    if curve.is_positive() {
        out.positive()
    } else {
        out
    }
}

/// `s` with every non-constant polynomial curve's range narrowed to `range` (its
/// intersection with it): identical wherever the data take the coil, and no high-order
/// polynomial is trusted (or costs the engine a higher rate for stability) beyond the data.
pub(crate) fn restricted_to(s: &Speaker, range: (f64, f64)) -> Speaker {
    let mut out = s.clone();
    for c in CurveId::ALL {
        let curve = c.get(s);
        if curve.is_constant() {
            continue;
        }
        if let Some(p) = curve.polynomial_coeffs() {
            let (lo, hi) = curve.range_m();
            let r = (lo.max(range.0), hi.min(range.1));
            if r != (lo, hi) && r.0 < r.1 {
                let n = Curve::polynomial(p.to_vec(), r);
                *c.get_mut(&mut out) = if curve.is_positive() { n.positive() } else { n };
            }
        }
    }
    out
}

impl ParamMap {
    /// A map with no parameters yet.
    pub fn new(base: Speaker, strengths: Strengths, range_m: (f64, f64), i_ref_a: f64) -> ParamMap {
        let x_ref_m = range_m.0.abs().max(range_m.1.abs()).max(1e-5);
        ParamMap {
            base,
            strengths,
            range_m,
            x_ref_m,
            i_ref_a: i_ref_a.max(1e-6),
            params: Vec::new(),
        }
    }

    /// Adds a parameter (ignored if present); true when it was added.
    pub(crate) fn push(&mut self, p: Param) -> bool {
        if self.params.contains(&p) {
            return false;
        }
        self.params.push(p);
        true
    }

    /// Adds each of `ps` (ignoring those present).
    pub fn extend(&mut self, ps: impl IntoIterator<Item = Param>) {
        for p in ps {
            self.push(p);
        }
    }

    /// The start vector: zeros (the input model).
    pub fn start_vector(&self) -> Vec<f64> {
        vec![0.0; self.params.len()]
    }

    /// The speaker for parameter vector `v`.
    pub fn speaker(&self, v: &[f64]) -> Speaker {
        let mut s = self.base.clone();
        let mut rest_scale = [1.0f64; 5];
        let mut shapes: [Vec<(u32, f64)>; 5] = Default::default();
        let mut bf: Vec<f64> = Vec::new();
        let mut le_i: Vec<f64> = Vec::new();
        let mut thermal = (1.0, 1.0);
        let n_creep = s.creep.as_ref().map_or(0, |c| c.elements.len());
        let mut creep_k = vec![1.0f64; n_creep];
        let mut creep_tau = vec![1.0f64; n_creep];
        let grow = |v: &mut Vec<f64>, k: usize| {
            if v.len() <= k {
                v.resize(k + 1, 0.0);
            }
        };
        for (p, &x) in self.params.iter().zip(v) {
            match p {
                Param::LogScale(sc) => {
                    // Bounded: ×1/20…×20 of the input value (a trial step of the
                    // optimiser must not make, e.g., C_TV tiny: the engine would
                    // then raise its internal rate without limit for stability). A creep
                    // branch may vanish: its stiffness goes down to e⁻¹² of its start (a
                    // softer branch at a fixed time constant is never stiff).
                    let lo = match sc {
                        Scalar::CreepK(_) => -4.0 * MAX_LOG_SCALE,
                        _ => -MAX_LOG_SCALE,
                    };
                    let k = x.clamp(lo, MAX_LOG_SCALE).exp();
                    match sc {
                        Scalar::Re => s.re_ohm *= k,
                        Scalar::Mms => s.mms_kg *= k,
                        Scalar::Rms => s.rms_kg_per_s *= k,
                        Scalar::Sd => s.sd_m2 *= k,
                        Scalar::Rest(c) => rest_scale[*c as usize] = k,
                        Scalar::ThermalR => thermal.0 = k,
                        Scalar::ThermalC => thermal.1 = k,
                        Scalar::CreepK(i) => {
                            if let Some(c) = creep_k.get_mut(*i) {
                                *c = k;
                            }
                        }
                        Scalar::CreepTau(i) => {
                            if let Some(c) = creep_tau.get_mut(*i) {
                                *c = k;
                            }
                        }
                    }
                }
                Param::Shape(c, k) => shapes[*c as usize].push((*k, x)),
                Param::FluxMod(k) => {
                    grow(&mut bf, *k as usize);
                    bf[*k as usize] = x;
                }
                Param::LeCurrent(k) => {
                    grow(&mut le_i, *k as usize);
                    le_i[*k as usize] = x;
                }
            }
        }
        let x_ref = self.x_ref_m;
        for c in CurveId::ALL {
            let idx = c as usize;
            if rest_scale[idx] == 1.0 && shapes[idx].is_empty() {
                continue;
            }
            let base = c.get(&self.base);
            let p0 = base.rest();
            let add: Vec<f64> = chebyshev_correction(&shapes[idx])
                .iter()
                .enumerate()
                .map(|(j, m)| p0 * m / x_ref.powi(j as i32))
                .collect();
            *c.get_mut(&mut s) = add_polynomial(base, &add, self.range_m).scaled(rest_scale[idx]);
        }
        if !bf.is_empty() {
            let scale = self.base.bl.rest() / self.i_ref_a;
            let add: Vec<f64> = bf
                .iter()
                .enumerate()
                .map(|(k, b)| scale * b / x_ref.powi(k as i32))
                .collect();
            s.bf = add_polynomial(&self.base.bf, &add, self.range_m);
        }
        if !le_i.is_empty() {
            let i_ref = self.i_ref_a;
            let add: Vec<f64> = le_i
                .iter()
                .enumerate()
                .map(|(k, c)| c / i_ref.powi(k as i32))
                .collect();
            let r = LE_I_RANGE * i_ref;
            s.le_i = add_polynomial(&self.base.le_i, &add, (-r, r)).positive();
        }
        s.thermal.r_tv_k_per_w *= thermal.0;
        s.thermal.c_tv_j_per_k *= thermal.1;
        if let Some(c) = &mut s.creep {
            for (i, e) in c.elements.iter_mut().enumerate() {
                let tau = e.r_kg_per_s / e.k_n_per_m * creep_tau[i];
                e.k_n_per_m *= creep_k[i];
                e.r_kg_per_s = e.k_n_per_m * tau;
            }
        }
        s
    }

    /// Minimum over the covered range of each fitted positive curve relative
    /// to its rest value (Bl, Kms, Le); used to keep fits physical.
    pub(crate) fn min_relative(&self, s: &Speaker) -> f64 {
        let mut m = f64::INFINITY;
        for c in [CurveId::Bl, CurveId::Kms, CurveId::Le] {
            let curve = c.get(s);
            let r = curve.rest();
            if r <= 0.0 {
                continue;
            }
            for i in 0..=40 {
                let x = self.range_m.0 + (self.range_m.1 - self.range_m.0) * i as f64 / 40.0;
                m = m.min(curve.value(x) / r);
            }
        }
        // Le(i): g(i) and the incremental dψ/di = g + i·g' over the current range.
        if !s.le_i.is_constant() {
            for k in 0..=40 {
                let i = LE_I_RANGE * self.i_ref_a * (2.0 * k as f64 / 40.0 - 1.0);
                let (g, dg) = s.le_i.eval(i);
                m = m.min(g).min(g + i * dg);
            }
        }
        m
    }
}

/// Which effects a model has: switched on, with what they act on
/// ([`Speaker::has_effect_data`]).
pub(crate) fn present_effects(s: &Speaker, st: &Strengths) -> Vec<Effect> {
    Effect::ALL
        .into_iter()
        .filter(|e| st.get(*e) > 0.0 && s.has_effect_data(*e))
        .collect()
}

/// The parameters of an effect the model has, in its own family.
pub(crate) fn own_params(map: &ParamMap, effect: Effect) -> Vec<Param> {
    if let Some(c) = CurveId::of_effect(effect) {
        return shape_orders(c, c.get(&map.base), Extent::Own)
            .into_iter()
            .map(|k| Param::Shape(c, k))
            .collect();
    }
    match effect {
        Effect::FluxModulation => (0..=BF_ORDER).map(Param::FluxMod).collect(),
        Effect::LeCurrent => (1..=LE_I_ORDER).map(Param::LeCurrent).collect(),
        Effect::Heating => vec![
            Param::LogScale(Scalar::ThermalR),
            Param::LogScale(Scalar::ThermalC),
        ],
        Effect::Creep => creep_params(&map.base),
        _ => Vec::new(),
    }
}

/// Creep parameters: each branch's stiffness; the time constants too for a single series
/// element (a few parallel branches at fixed, spread time constants are better determined).
fn creep_params(s: &Speaker) -> Vec<Param> {
    let Some(c) = &s.creep else {
        return Vec::new();
    };
    let mut out = Vec::new();
    for i in 0..c.elements.len() {
        out.push(Param::LogScale(Scalar::CreepK(i)));
        if c.form == CreepForm::SeriesKelvinVoigt && c.elements.len() == 1 {
            out.push(Param::LogScale(Scalar::CreepTau(i)));
        }
    }
    out
}

/// The parameters of every effect `map`'s model has, in their own families.
pub(crate) fn present_params(map: &ParamMap) -> Vec<Param> {
    present_effects(&map.base, &map.strengths)
        .into_iter()
        .flat_map(|e| own_params(map, e))
        .collect()
}

/// A richer family for a curve effect the model has (more orders, both parities).
pub(crate) fn richer_params(map: &ParamMap, effect: Effect) -> Vec<Param> {
    match CurveId::of_effect(effect) {
        Some(c) => shape_orders(c, c.get(&map.base), Extent::Richer)
            .into_iter()
            .map(|k| Param::Shape(c, k))
            .collect(),
        None => Vec::new(),
    }
}

/// Compliance ratio (Kms/K) and time constant (s) of the series Kelvin–Voigt creep element
/// [`series_creep_params`] adds.
pub(crate) const ADDED_SERIES_CREEP: (f64, f64) = (0.1, 0.1);

/// Prepare `map` for adding creep in its series Kelvin–Voigt form: one element, its
/// stiffness and time constant fitted (the other form of [`effect_params`]'s creep).
pub(crate) fn series_creep_params(map: &mut ParamMap) -> Vec<Param> {
    map.strengths.set(Effect::Creep, 1.0);
    let k = map.base.kms.rest() / ADDED_SERIES_CREEP.0;
    map.base.creep = Some(Creep {
        form: CreepForm::SeriesKelvinVoigt,
        elements: vec![CreepElement {
            k_n_per_m: k,
            r_kg_per_s: k * ADDED_SERIES_CREEP.1,
        }],
    });
    creep_params(&map.base)
}

/// Prepare `map` for adding `effect`: switch it on, give it start values that leave the
/// model where it was as far as possible (copper α for heating; three parallel creep
/// branches at [`ADDED_CREEP_TAUS_S`], each [`ADDED_CREEP_K_RATIO`] × Kms(0)) and return its
/// parameters.
pub fn effect_params(map: &mut ParamMap, effect: Effect) -> Vec<Param> {
    map.strengths.set(effect, 1.0);
    if let Some(c) = CurveId::of_effect(effect) {
        let extent = if c.get(&map.base).is_constant() {
            Extent::Richer
        } else {
            Extent::Own
        };
        return shape_orders(c, c.get(&map.base), extent)
            .into_iter()
            .map(|k| Param::Shape(c, k))
            .collect();
    }
    match effect {
        Effect::Heating if map.base.thermal.alpha_per_k <= 0.0 => {
            map.base.thermal.alpha_per_k = ALPHA_COPPER_PER_K;
        }
        Effect::Creep => {
            let k0 = map.base.kms.rest();
            let creep = map.base.creep.get_or_insert(Creep {
                form: CreepForm::ParallelMaxwell,
                elements: Vec::new(),
            });
            if creep.elements.is_empty() {
                creep.form = CreepForm::ParallelMaxwell;
                for tau in ADDED_CREEP_TAUS_S {
                    let k = ADDED_CREEP_K_RATIO * k0;
                    creep.elements.push(CreepElement {
                        k_n_per_m: k,
                        r_kg_per_s: k * tau,
                    });
                }
            }
        }
        _ => {}
    }
    own_params(map, effect)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chebyshev_correction_vanishes_at_rest_and_matches_t_k() {
        // T_4(u) − T_4(0) = 8u⁴ − 8u²; T_3(u) − T_3(0) = 4u³ − 3u.
        let m = chebyshev_correction(&[(4, 1.0), (3, 0.5)]);
        let want = [0.0, -1.5, -8.0, 2.0, 8.0];
        for (a, b) in m.iter().zip(want) {
            assert!((a - b).abs() < 1e-12, "{m:?}");
        }
    }

    #[test]
    fn zero_parameters_are_the_input_model_exactly() {
        let mut base = crate::synthetic::test_driver();
        base.bl = Curve::polynomial(
            vec![5.0, 0.0, -3e4, 0.0, -1.2e9, 0.0, 1.3e13],
            (-0.01, 0.01),
        )
        .positive();
        let mut map = ParamMap::new(base.clone(), Strengths::all(), (-4e-3, 4e-3), 2.0);
        let ps = own_params(&map, Effect::Bl);
        // An even 6th-order polynomial keeps its family: d2, d4, d6.
        assert_eq!(
            ps,
            vec![
                Param::Shape(CurveId::Bl, 2),
                Param::Shape(CurveId::Bl, 4),
                Param::Shape(CurveId::Bl, 6)
            ]
        );
        map.extend(ps);
        map.extend(effect_params(&mut map.clone(), Effect::LeCurrent));
        let s = map.speaker(&map.start_vector());
        for x in [-4e-3, -1e-3, 0.0, 2.5e-3, 4e-3] {
            assert_eq!(s.bl.value(x), base.bl.value(x), "{x}");
        }
        // A correction changes the shape, never the rest value, and keeps the parity.
        let mut v = map.start_vector();
        v[1] = 0.1;
        let s = map.speaker(&v);
        assert!((s.bl.rest() - 5.0).abs() < 1e-12);
        assert!((s.bl.value(3e-3) - s.bl.value(-3e-3)).abs() < 1e-12);
        // d4 = 0.1 at u = 0.5: P0·0.1·(T4(0.5) − T4(0)) = 5·0.1·(−0.5 − 1) = −0.75 N/A.
        assert!((s.bl.value(2e-3) - base.bl.value(2e-3) + 0.75).abs() < 1e-9);
    }

    #[test]
    fn le_i_correction_adds_to_the_input() {
        let mut base = crate::synthetic::test_driver();
        base.le_i = Curve::polynomial(vec![1.0, -0.05, -0.02], (-3.0, 3.0)).positive();
        let mut map = ParamMap::new(base.clone(), Strengths::all(), (-4e-3, 4e-3), 2.0);
        let ps = effect_params(&mut map, Effect::LeCurrent);
        map.extend(ps);
        let s = map.speaker(&[0.0, 0.0]);
        for i in [-2.0, -0.7, 0.4, 2.1] {
            assert!((s.le_i.value(i) - base.le_i.value(i)).abs() < 1e-12, "{i}");
        }
        // u = i/2 A: c1 = 0.1 adds 0.05·i.
        let s = map.speaker(&[0.1, 0.0]);
        assert_eq!(s.le_i.rest(), 1.0);
        assert!((s.le_i.value(2.0) - (base.le_i.value(2.0) + 0.1)).abs() < 1e-12);
        assert!(s.validate().is_ok());
    }
}
