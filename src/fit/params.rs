//! The fit's parameter vector and how it maps onto a [`Speaker`].
//!
//! Every parameter is normalised to order 1 so one finite-difference step and
//! one trust region fit all:
//! - positive scalars (Re, Mms, Rms, the rest values of Bl, Kms, Le, L2, R2,
//!   thermal and creep constants) are `log(value / start value)`;
//! - curve shapes are relative polynomials over the covered excursion `X`:
//!   `P(x) = P0·e^s·(1 + Σ_k a_k·(x/X)^k)`, so `a_k` is the relative change
//!   at full excursion;
//! - flux modulation is `bf(x) = (Bl0/I_ref)·Σ_k b_k·(x/X)^k` (it has no
//!   rest value to be relative to), `I_ref` the peak current;
//! - Le(i) is `g(i) = L(i)/L(0) = 1 + Σ_k c_k·(i/I_ref)^k` over ±1.1·I_ref
//!   (g(0) = 1 by construction, as the model requires).
//!
//! A curve whose shape is not fitted keeps the start model's shape, scaled.

use crate::model::speaker::ALPHA_COPPER_PER_K;
use crate::model::{Creep, CreepElement, Curve, Effect, Speaker, Strengths};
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
    fn get(self, s: &Speaker) -> &Curve {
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
    pub fn key(self) -> &'static str {
        match self {
            CurveId::Bl => "bl",
            CurveId::Kms => "kms",
            CurveId::Le => "le",
            CurveId::L2 => "l2",
            CurveId::R2 => "r2",
        }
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

/// One fitted parameter.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub enum Param {
    /// `log(value/start)` of a positive scalar.
    LogScale(Scalar),
    /// Relative shape coefficient `a_k` of a curve (k ≥ 1).
    Shape(CurveId, u32),
    /// Flux modulation coefficient `b_k` (k ≥ 0).
    FluxMod(u32),
    /// Le(i) coefficient `c_k` (k ≥ 1) of `g(i) = L(i)/L(0) = 1 + Σ_k c_k·(i/I_ref)^k`.
    LeCurrent(u32),
}

impl Param {
    /// A readable name: `re`, `bl.a2`, `bf.b0`, `thermal.r_tv`, `creep0.k`.
    pub fn name(&self) -> String {
        match self {
            Param::LogScale(s) => match s {
                Scalar::Re => "re".into(),
                Scalar::Mms => "mms".into(),
                Scalar::Rms => "rms".into(),
                Scalar::Rest(c) => c.key().into(),
                Scalar::ThermalR => "thermal.r_tv".into(),
                Scalar::ThermalC => "thermal.c_tv".into(),
                Scalar::CreepK(i) => format!("creep{i}.k"),
                Scalar::CreepTau(i) => format!("creep{i}.tau"),
            },
            Param::Shape(c, k) => format!("{}.a{k}", c.key()),
            Param::FluxMod(k) => format!("bf.b{k}"),
            Param::LeCurrent(k) => format!("le_i.c{k}"),
        }
    }
}

/// Polynomial orders used when an effect's curve is fitted.
pub fn shape_order(c: CurveId) -> u32 {
    match c {
        CurveId::Bl | CurveId::Kms => 4,
        CurveId::Le | CurveId::L2 | CurveId::R2 => 2,
    }
}

/// Largest |log-scale| of a positive scalar (e³ ≈ 20).
pub const MAX_LOG_SCALE: f64 = 3.0;

/// Order of the flux-modulation polynomial (b_0 … b_n).
pub const BF_ORDER: u32 = 1;

/// Order of the Le(i) polynomial g(i) (c_1 … c_n): an asymmetric (c_1) and a
/// symmetric (c_2) change of the inductance with current.
pub const LE_I_ORDER: u32 = 2;

/// The fitted g(i) is defined over ±this × I_ref (the peak current).
pub const LE_I_RANGE: f64 = 1.1;

/// The start model, the covered range and the parameter list: turns a
/// parameter vector into a [`Speaker`] and [`Strengths`].
#[derive(Clone, Debug)]
pub struct ParamMap {
    /// The start model.
    pub base: Speaker,
    /// Effect strengths of the model (effects without parameters are switched here).
    pub strengths: Strengths,
    /// Covered excursion range (m): fitted curves are defined here.
    pub range_m: (f64, f64),
    /// Normalising excursion X (m).
    pub x_ref_m: f64,
    /// Normalising current I_ref (A) of the flux modulation.
    pub i_ref_a: f64,
    /// The parameters, in vector order.
    pub params: Vec<Param>,
}

/// Least-squares relative polynomial `c(x)/c0 − 1 ≈ Σ_{k=1..n} a_k u^k`, u = x/X, on a grid.
fn project_shape(curve: &Curve, range: (f64, f64), x_ref: f64, order: u32) -> Vec<f64> {
    let c0 = curve.rest();
    if curve.is_constant() || c0 == 0.0 || order == 0 {
        return vec![0.0; order as usize];
    }
    let n = 61;
    let n_c = order as usize;
    let mut ata = nalgebra::DMatrix::<f64>::zeros(n_c, n_c);
    let mut atb = nalgebra::DVector::<f64>::zeros(n_c);
    for i in 0..n {
        let x = range.0 + (range.1 - range.0) * i as f64 / (n - 1) as f64;
        let u = x / x_ref;
        let y = curve.value(x) / c0 - 1.0;
        let row: Vec<f64> = (1..=order).map(|k| u.powi(k as i32)).collect();
        for a in 0..n_c {
            atb[a] += row[a] * y;
            for b in 0..n_c {
                ata[(a, b)] += row[a] * row[b];
            }
        }
    }
    ata.lu()
        .solve(&atb)
        .map(|v| v.as_slice().to_vec())
        .unwrap_or_else(|| vec![0.0; n_c])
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

    /// Adds a parameter (ignored if present) and returns its start value.
    pub fn push(&mut self, p: Param) -> Option<f64> {
        if self.params.contains(&p) {
            return None;
        }
        self.params.push(p);
        Some(self.start_value(&p))
    }

    /// The start value of a parameter: 0 for scales, the projection of the
    /// start curve for shapes, the start model's bf for flux modulation.
    pub fn start_value(&self, p: &Param) -> f64 {
        match p {
            Param::LogScale(_) => 0.0,
            Param::Shape(c, k) => {
                let order = shape_order(*c).max(*k);
                project_shape(c.get(&self.base), self.range_m, self.x_ref_m, order)[*k as usize - 1]
            }
            Param::FluxMod(k) => {
                let scale = self.base.bl.rest() / self.i_ref_a;
                // Least squares of bf(x)/scale on the same basis (order BF_ORDER).
                let n = 41;
                let order = BF_ORDER.max(*k) as usize;
                let mut ata = nalgebra::DMatrix::<f64>::zeros(order + 1, order + 1);
                let mut atb = nalgebra::DVector::<f64>::zeros(order + 1);
                for i in 0..n {
                    let x = self.range_m.0
                        + (self.range_m.1 - self.range_m.0) * i as f64 / (n - 1) as f64;
                    let u = x / self.x_ref_m;
                    let y = self.base.bf.value(x) / scale;
                    for a in 0..=order {
                        atb[a] += u.powi(a as i32) * y;
                        for b in 0..=order {
                            ata[(a, b)] += u.powi((a + b) as i32);
                        }
                    }
                }
                ata.lu().solve(&atb).map(|v| v[*k as usize]).unwrap_or(0.0)
            }
            Param::LeCurrent(k) => self.le_i_start(LE_I_ORDER.max(*k))[*k as usize - 1],
        }
    }

    /// Least-squares `g(i) − 1 ≈ Σ_{k=1..order} c_k u^k`, u = i/I_ref, of the start model's Le(i).
    fn le_i_start(&self, order: u32) -> Vec<f64> {
        let g = &self.base.le_i;
        let n_c = order as usize;
        if g.is_constant() || n_c == 0 {
            return vec![0.0; n_c];
        }
        let n = 41;
        let mut ata = nalgebra::DMatrix::<f64>::zeros(n_c, n_c);
        let mut atb = nalgebra::DVector::<f64>::zeros(n_c);
        for j in 0..n {
            let u = LE_I_RANGE * (2.0 * j as f64 / (n - 1) as f64 - 1.0);
            let y = g.value(u * self.i_ref_a) - 1.0;
            for a in 0..n_c {
                atb[a] += u.powi(a as i32 + 1) * y;
                for b in 0..n_c {
                    ata[(a, b)] += u.powi((a + b) as i32 + 2);
                }
            }
        }
        ata.lu()
            .solve(&atb)
            .map(|v| v.as_slice().to_vec())
            .unwrap_or_else(|| vec![0.0; n_c])
    }

    /// Start values of all parameters.
    pub fn start_vector(&self) -> Vec<f64> {
        self.params.iter().map(|p| self.start_value(p)).collect()
    }

    /// The speaker for parameter vector `v`.
    pub fn speaker(&self, v: &[f64]) -> Speaker {
        self.build(v).0
    }

    /// The speaker for `v` and the polynomial coefficients (SI) of its fitted curves.
    pub fn build(&self, v: &[f64]) -> (Speaker, super::preset_out::KnownPolys) {
        let mut polys: super::preset_out::KnownPolys = Vec::new();
        let mut s = self.base.clone();
        let mut rest_scale = [1.0f64; 5];
        let mut shapes: [Option<Vec<f64>>; 5] = Default::default();
        let mut bf: Option<Vec<f64>> = None;
        let mut le_i: Option<Vec<f64>> = None;
        let mut thermal = (1.0, 1.0);
        let mut creep_k = [1.0f64; 3];
        let mut creep_tau = [1.0f64; 3];
        for (p, &x) in self.params.iter().zip(v) {
            match p {
                Param::LogScale(sc) => {
                    // Bounded: ×1/20…×20 of the start value (a trial step of the
                    // optimiser must not make, e.g., C_TV tiny: the engine would
                    // then raise its internal rate without limit for stability).
                    let k = x.clamp(-MAX_LOG_SCALE, MAX_LOG_SCALE).exp();
                    match sc {
                        Scalar::Re => s.re_ohm *= k,
                        Scalar::Mms => s.mms_kg *= k,
                        Scalar::Rms => s.rms_kg_per_s *= k,
                        Scalar::Rest(c) => rest_scale[*c as usize] = k,
                        Scalar::ThermalR => thermal.0 = k,
                        Scalar::ThermalC => thermal.1 = k,
                        Scalar::CreepK(i) => creep_k[*i] = k,
                        Scalar::CreepTau(i) => creep_tau[*i] = k,
                    }
                }
                Param::Shape(c, k) => {
                    let order = shape_order(*c).max(*k) as usize;
                    let sh = shapes[*c as usize].get_or_insert_with(|| {
                        project_shape(c.get(&self.base), self.range_m, self.x_ref_m, order as u32)
                    });
                    if sh.len() < *k as usize {
                        sh.resize(*k as usize, 0.0);
                    }
                    sh[*k as usize - 1] = x;
                }
                Param::FluxMod(k) => {
                    let b = bf.get_or_insert_with(|| vec![0.0; BF_ORDER as usize + 1]);
                    if b.len() <= *k as usize {
                        b.resize(*k as usize + 1, 0.0);
                    }
                    b[*k as usize] = x;
                }
                Param::LeCurrent(k) => {
                    let c = le_i.get_or_insert_with(|| self.le_i_start(LE_I_ORDER.max(*k)));
                    if c.len() < *k as usize {
                        c.resize(*k as usize, 0.0);
                    }
                    c[*k as usize - 1] = x;
                }
            }
        }
        if let Some(c) = le_i {
            let i_ref = self.i_ref_a;
            let mut coeffs = vec![1.0];
            coeffs.extend(
                c.iter()
                    .enumerate()
                    .map(|(k, ck)| ck / i_ref.powi(k as i32 + 1)),
            );
            let r = LE_I_RANGE * i_ref;
            s.le_i = Curve::polynomial(coeffs, (-r, r)).positive();
        }
        for c in CurveId::ALL {
            let idx = c as usize;
            let base = c.get(&self.base);
            let new = match &shapes[idx] {
                Some(a) => {
                    let p0 = base.rest() * rest_scale[idx];
                    let mut coeffs = vec![p0];
                    coeffs.extend(
                        a.iter()
                            .enumerate()
                            .map(|(k, ak)| p0 * ak / self.x_ref_m.powi(k as i32 + 1)),
                    );
                    polys.push((c.key(), coeffs.clone(), self.range_m));
                    Curve::polynomial(coeffs, self.range_m).positive()
                }
                None if rest_scale[idx] != 1.0 => base.scaled(rest_scale[idx]),
                None => continue,
            };
            *c.get_mut(&mut s) = new;
        }
        if let Some(b) = bf {
            let scale = self.base.bl.rest() / self.i_ref_a;
            let coeffs: Vec<f64> = b
                .iter()
                .enumerate()
                .map(|(k, bk)| scale * bk / self.x_ref_m.powi(k as i32))
                .collect();
            polys.push(("bf", coeffs.clone(), self.range_m));
            s.bf = Curve::polynomial(coeffs, self.range_m);
        }
        s.thermal.r_tv_k_per_w *= thermal.0;
        s.thermal.c_tv_j_per_k *= thermal.1;
        if let Some(c) = &mut s.creep {
            for (i, e) in c.elements.iter_mut().enumerate().take(3) {
                let tau = e.r_kg_per_s / e.k_n_per_m * creep_tau[i];
                e.k_n_per_m *= creep_k[i];
                e.r_kg_per_s = e.k_n_per_m * tau;
            }
        }
        (s, polys)
    }

    /// Minimum over the covered range of each fitted positive curve relative
    /// to its rest value (Bl, Kms, Le, L2, R2); used to keep fits physical.
    pub fn min_relative(&self, s: &Speaker) -> f64 {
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

/// Which effects a model has (curves non-constant, creep present, heating on, switches on).
pub fn present_effects(s: &Speaker, st: &Strengths) -> Vec<Effect> {
    Effect::ALL
        .into_iter()
        .filter(|e| st.get(*e) > 0.0)
        .filter(|e| match e {
            Effect::Bl => !s.bl.is_constant(),
            Effect::Kms => !s.kms.is_constant(),
            Effect::Le => !s.le.is_constant(),
            Effect::L2 => s.has_l2r2() && !s.l2.is_constant(),
            Effect::R2 => s.has_l2r2() && !s.r2.is_constant(),
            Effect::FluxModulation => {
                let (a, b) = s.bf.min_max_in_range();
                a != 0.0 || b != 0.0
            }
            Effect::Heating => s.thermal.alpha_per_k > 0.0,
            Effect::Creep => s.creep.as_ref().is_some_and(|c| !c.elements.is_empty()),
            Effect::LeCurrent => !s.le_i.is_constant(),
            Effect::Reluctance | Effect::Doppler | Effect::BoxCompression => true,
        })
        .collect()
}

/// Prepare `map` for adding `effect`: switch it on, give it start values
/// (copper α for heating, one creep element with 10 % compliance and a
/// 0.3 s time constant) and return its parameters.
pub fn effect_params(map: &mut ParamMap, effect: Effect) -> Vec<Param> {
    map.strengths.set(effect, 1.0);
    match effect {
        Effect::Bl => shape_params(CurveId::Bl),
        Effect::Kms => shape_params(CurveId::Kms),
        Effect::Le => shape_params(CurveId::Le),
        Effect::L2 => shape_params(CurveId::L2),
        Effect::R2 => shape_params(CurveId::R2),
        Effect::FluxModulation => (0..=BF_ORDER).map(Param::FluxMod).collect(),
        Effect::Heating => {
            if map.base.thermal.alpha_per_k <= 0.0 {
                map.base.thermal.alpha_per_k = ALPHA_COPPER_PER_K;
            }
            vec![
                Param::LogScale(Scalar::ThermalR),
                Param::LogScale(Scalar::ThermalC),
            ]
        }
        Effect::Creep => {
            let k0 = map.base.kms.rest();
            let creep = map.base.creep.get_or_insert(Creep {
                form: crate::model::CreepForm::SeriesKelvinVoigt,
                elements: Vec::new(),
            });
            if creep.elements.is_empty() {
                let k = k0 / 0.1;
                creep.elements.push(CreepElement {
                    k_n_per_m: k,
                    r_kg_per_s: k * 0.3,
                });
            }
            vec![
                Param::LogScale(Scalar::CreepK(0)),
                Param::LogScale(Scalar::CreepTau(0)),
            ]
        }
        Effect::LeCurrent => (1..=LE_I_ORDER).map(Param::LeCurrent).collect(),
        Effect::Reluctance | Effect::Doppler | Effect::BoxCompression => Vec::new(),
    }
}

fn shape_params(c: CurveId) -> Vec<Param> {
    (1..=shape_order(c)).map(|k| Param::Shape(c, k)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn le_i_round_trips_through_its_parameters() {
        let mut base = crate::diagnose::synthetic::test_driver();
        base.le_i = Curve::polynomial(vec![1.0, -0.05, -0.02], (-3.0, 3.0)).positive();
        let mut map = ParamMap::new(base.clone(), Strengths::all(), (-4e-3, 4e-3), 2.0);
        for p in effect_params(&mut map, Effect::LeCurrent) {
            map.push(p);
        }
        // u = i/2 A: c1 = −0.05·2, c2 = −0.02·4.
        let v = map.start_vector();
        assert!(
            (v[0] + 0.1).abs() < 1e-9 && (v[1] + 0.08).abs() < 1e-9,
            "{v:?}"
        );
        let s = map.speaker(&v);
        assert_eq!(s.le_i.rest(), 1.0);
        for i in [-2.0, -0.7, 0.4, 2.1] {
            assert!((s.le_i.value(i) - base.le_i.value(i)).abs() < 1e-9, "{i}");
        }
        // A changed coefficient changes g where it should: c2 → 0 leaves the odd part.
        let s = map.speaker(&[v[0], 0.0]);
        assert!((s.le_i.value(2.0) - (1.0 - 0.1)).abs() < 1e-9);
        assert!(s.validate().is_ok());
    }
}
