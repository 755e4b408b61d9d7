//! Frequency-domain least-squares fit of the linear parameters to measured transfer functions.
//!
//! # Residual
//! For every measured point in the fitted band the residual is the complex log ratio
//! `ln(model/measured) = ln|model/measured| + j·∠(model/measured)`: its real part is the
//! log-magnitude error (1 neper = 8.7 dB), its imaginary part the phase error in rad (dropped for
//! magnitude-only data). Each point is weighted by `√(Δln f / ln(f_hi/f_lo))`, its share of the
//! band on a log-frequency axis, so a dense linear grid (1 Hz bins) does not let the top octave
//! dominate, and each measured transfer function (Z, V/U or X/U) carries the same total weight.
//!
//! # Parameters and bounds
//! Every parameter is fitted as `value = start·e^p`, so it stays positive, with `p` clamped to
//! `±ln 20` around the start (creep λ: 1e-4 … 0.5). The optimiser is `crate::lm::minimize`
//! (levenberg-marquardt 0.15, MINPACK lmder with finite-difference Jacobians). Standard
//! errors `σ_p` are relative errors of the values.
//!
//! # Variants
//! `Le` (Re, Le, Bl, Mms, Kms, Rms), `L2R2` (+ L2, R2), `Creep` (+ Knudsen–Jensen λ as the
//! three Kelvin–Voigt elements of [`knudsen_jensen_creep`]). Each variant starts from the
//! previous one's optimum; the first starts from [`initial_guess`].

use super::data::{SmallSignalData, Transfer, TransferKind};
use super::model::{knudsen_jensen_creep, LinearModel};
use super::SmallSignalError;
use crate::lm::{minimize, LmOptions};
use std::f64::consts::PI;

/// The model variants, in order of increasing detail.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Variant {
    /// Re + jωLe only.
    Le,
    /// Le plus the para-inductance branch L2 ∥ R2.
    L2R2,
    /// L2R2 plus Knudsen–Jensen suspension creep.
    Creep,
}

impl Variant {
    /// All variants in fitting order.
    pub(crate) const ALL: [Variant; 3] = [Variant::Le, Variant::L2R2, Variant::Creep];

    /// Label for tables.
    pub fn label(self) -> &'static str {
        match self {
            Variant::Le => "Le",
            Variant::L2R2 => "Le+L2R2",
            Variant::Creep => "Le+L2R2+creep",
        }
    }

    /// Key for the command line: `le`, `l2r2`, `creep`.
    pub(crate) fn key(self) -> &'static str {
        match self {
            Variant::Le => "le",
            Variant::L2R2 => "l2r2",
            Variant::Creep => "creep",
        }
    }

    /// The variant with this key.
    pub fn from_key(key: &str) -> Option<Variant> {
        Variant::ALL.into_iter().find(|v| v.key() == key)
    }

    fn params(self) -> &'static [Param] {
        use Param::*;
        match self {
            Variant::Le => &[Re, Le, Bl, Mms, Kms, Rms],
            Variant::L2R2 => &[Re, Le, L2, R2, Bl, Mms, Kms, Rms],
            Variant::Creep => &[Re, Le, L2, R2, Bl, Mms, Kms, Rms, Lambda],
        }
    }
}

/// One fitted parameter.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Param {
    /// Re (Ω).
    Re,
    /// Le (H).
    Le,
    /// L2 (H).
    L2,
    /// R2 (Ω).
    R2,
    /// Bl (N/A).
    Bl,
    /// Mms (kg).
    Mms,
    /// Kms (N/m).
    Kms,
    /// Rms (N·s/m).
    Rms,
    /// Knudsen–Jensen creep λ (1).
    Lambda,
}

impl Param {
    /// Name and display unit (values are shown in this unit by [`Param::display`]).
    pub fn name_unit(self) -> (&'static str, &'static str) {
        match self {
            Param::Re => ("Re", "Ω"),
            Param::Le => ("Le", "mH"),
            Param::L2 => ("L2", "mH"),
            Param::R2 => ("R2", "Ω"),
            Param::Bl => ("Bl", "N/A"),
            Param::Mms => ("Mms", "g"),
            Param::Kms => ("Kms", "N/mm"),
            Param::Rms => ("Rms", "kg/s"),
            Param::Lambda => ("λ creep", "1"),
        }
    }

    /// The SI value in the display unit.
    pub fn display(self, si: f64) -> f64 {
        match self {
            Param::Le | Param::L2 | Param::Mms => si * 1e3,
            Param::Kms => si * 1e-3,
            _ => si,
        }
    }
}

/// Parameters of a variant as an SI vector, creep as λ.
#[derive(Clone, Debug, PartialEq)]
pub struct ParamSet {
    /// The model (its creep elements follow λ).
    pub model: LinearModel,
    /// Knudsen–Jensen λ; 0 = no creep.
    pub(crate) lambda: f64,
}

impl ParamSet {
    fn get(&self, p: Param) -> f64 {
        let m = &self.model;
        match p {
            Param::Re => m.re_ohm,
            Param::Le => m.le_h,
            Param::L2 => m.l2_h,
            Param::R2 => m.r2_ohm,
            Param::Bl => m.bl_n_per_a,
            Param::Mms => m.mms_kg,
            Param::Kms => m.kms_n_per_m,
            Param::Rms => m.rms_kg_per_s,
            Param::Lambda => self.lambda,
        }
    }

    fn set(&mut self, p: Param, v: f64) {
        let m = &mut self.model;
        match p {
            Param::Re => m.re_ohm = v,
            Param::Le => m.le_h = v,
            Param::L2 => m.l2_h = v,
            Param::R2 => m.r2_ohm = v,
            Param::Bl => m.bl_n_per_a = v,
            Param::Mms => m.mms_kg = v,
            Param::Kms => m.kms_n_per_m = v,
            Param::Rms => m.rms_kg_per_s = v,
            Param::Lambda => self.lambda = v,
        }
    }

    /// Rebuilds the creep elements from λ, Kms and fs.
    fn sync_creep(&mut self) {
        self.model.creep = if self.lambda > 0.0 {
            knudsen_jensen_creep(self.lambda, self.model.kms_n_per_m, self.model.fs_hz())
        } else {
            Vec::new()
        };
    }
}

/// The frequency bands fitted (Hz).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FitBands {
    /// Band of the impedance.
    pub impedance_hz: (f64, f64),
    /// Band of the velocity or displacement per volt (keep below cone break-up).
    pub motion_hz: (f64, f64),
}

impl FitBands {
    fn of(&self, kind: TransferKind) -> (f64, f64) {
        if kind.is_motion() {
            self.motion_hz
        } else {
            self.impedance_hz
        }
    }
}

/// Error of a model against one measured transfer over one band.
#[derive(Clone, Debug, PartialEq)]
pub struct BandError {
    /// The transfer function.
    pub kind: TransferKind,
    /// The band (Hz).
    pub band_hz: (f64, f64),
    /// RMS over log frequency of `|model|/|measured| − 1` (%).
    pub rms_magnitude_pct: f64,
    /// Largest `||model|/|measured| − 1|` (%).
    pub max_magnitude_pct: f64,
    /// RMS over log frequency of the phase error (degrees), when the phase is measured.
    pub rms_phase_deg: Option<f64>,
    /// Measured points in the band.
    pub(crate) points: usize,
}

/// A fitted variant.
#[derive(Clone, Debug, PartialEq)]
pub struct Fitted {
    /// Which variant.
    pub variant: Variant,
    /// The fitted parameters.
    pub set: ParamSet,
    /// (parameter, SI value, relative standard error).
    pub params: Vec<(Param, f64, f64)>,
    /// Weighted cost `½Σr²` at the start and the optimum.
    pub cost: (f64, f64),
    /// Whether the optimiser reported success.
    pub converged: bool,
    /// Errors per transfer and band (see [`error_table`]).
    pub errors: Vec<BandError>,
}

/// Weights `√(Δln f/ln(f_hi/f_lo))` of the points `range` of `t` (trapezoidal on ln f).
fn log_weights(t: &Transfer, range: std::ops::Range<usize>) -> Vec<f64> {
    let idx: Vec<usize> = range.collect();
    if idx.len() < 2 {
        return vec![1.0; idx.len()];
    }
    let lnf = |k: usize| t.f_hz[idx[k]].ln();
    let span = lnf(idx.len() - 1) - lnf(0);
    (0..idx.len())
        .map(|k| {
            let lo = lnf(k.saturating_sub(1));
            let hi = lnf((k + 1).min(idx.len() - 1));
            (0.5 * (hi - lo) / span).max(0.0).sqrt()
        })
        .collect()
}

struct Point {
    kind: TransferKind,
    f_hz: f64,
    measured: super::model::C64,
    weight: f64,
    has_phase: bool,
}

fn points(data: &SmallSignalData, bands: &FitBands) -> Vec<Point> {
    let mut out = Vec::new();
    for t in &data.transfers {
        let (lo, hi) = bands.of(t.kind);
        let range = t.band(lo, hi);
        for (k, w) in range.clone().zip(log_weights(t, range)) {
            out.push(Point {
                kind: t.kind,
                f_hz: t.f_hz[k],
                measured: t.value[k],
                weight: w,
                has_phase: t.has_phase,
            });
        }
    }
    out
}

fn residuals(model: &LinearModel, pts: &[Point]) -> Vec<f64> {
    let mut r = Vec::with_capacity(2 * pts.len());
    for p in pts {
        let d = (p.kind.of(&model.response(p.f_hz)) / p.measured).ln();
        r.push(p.weight * d.re);
        if p.has_phase {
            r.push(p.weight * d.im);
        }
    }
    r
}

/// Error of `model` against `t` over `band_hz`.
pub(crate) fn band_error(model: &LinearModel, t: &Transfer, band_hz: (f64, f64)) -> BandError {
    let range = t.band(band_hz.0, band_hz.1);
    let w = log_weights(t, range.clone());
    let (mut sum_w, mut sum_mag, mut sum_ph, mut max_mag) = (0.0, 0.0, 0.0, 0.0f64);
    for (k, w) in range.clone().zip(w) {
        let ratio = t.kind.of(&model.response(t.f_hz[k])) / t.value[k];
        let mag = ratio.norm() - 1.0;
        let w2 = w * w;
        sum_w += w2;
        sum_mag += w2 * mag * mag;
        sum_ph += w2 * ratio.arg().powi(2);
        max_mag = max_mag.max(mag.abs());
    }
    let norm = if sum_w > 0.0 { sum_w } else { f64::NAN };
    BandError {
        kind: t.kind,
        band_hz,
        rms_magnitude_pct: 100.0 * (sum_mag / norm).sqrt(),
        max_magnitude_pct: 100.0 * max_mag,
        rms_phase_deg: t.has_phase.then(|| (sum_ph / norm).sqrt().to_degrees()),
        points: range.len(),
    }
}

/// The error table of a model: impedance below and above 1 kHz (within its band), motion over
/// its band and over its part below half the resonance (where creep shows).
pub(crate) fn error_table(
    model: &LinearModel,
    data: &SmallSignalData,
    bands: &FitBands,
    fs_hz: f64,
) -> Vec<BandError> {
    let mut out = Vec::new();
    for t in &data.transfers {
        let (lo, hi) = bands.of(t.kind);
        let split = if t.kind.is_motion() {
            0.5 * fs_hz
        } else {
            1000.0
        };
        if t.kind.is_motion() {
            out.push(band_error(model, t, (lo, hi)));
            if split > lo {
                out.push(band_error(model, t, (lo, split.min(hi))));
            }
        } else {
            out.push(band_error(model, t, (lo, split.min(hi))));
            if hi > split {
                out.push(band_error(model, t, (split, hi)));
            }
        }
    }
    out
}

/// Start values from the impedance peak and the motion at resonance: Re from the minimum of
/// |Z| below the peak, fs and Zmax from the peak, Qms and Qes from the −3 dB-type points at
/// `|Z| = √(Re·Zmax)`, Le from |Z| at the top of the band (≤ 1 kHz), Bl from
/// `|V/U|(fs) = (Zmax − Re)/(Zmax·Bl)`, then Rms, Mms, Kms.
pub(crate) fn initial_guess(
    data: &SmallSignalData,
    bands: &FitBands,
) -> Result<LinearModel, SmallSignalError> {
    let z = data
        .get(TransferKind::Impedance)
        .ok_or_else(|| SmallSignalError::NoImpedance {
            origin: data.source.clone(),
        })?;
    let motion = data.motion().ok_or_else(|| SmallSignalError::NoMotion {
        origin: data.source.clone(),
    })?;
    let (lo, hi) = bands.impedance_hz;
    let range = z.band(lo, hi.min(1000.0));
    if range.len() < 8 {
        return Err(SmallSignalError::TooFewImpedancePoints {
            origin: data.source.clone(),
            lo_hz: lo,
            hi_hz: hi,
        });
    }
    let mag = |k: usize| z.value[k].norm();
    let k_peak = range
        .clone()
        .max_by(|a, b| mag(*a).total_cmp(&mag(*b)))
        .unwrap_or(range.start);
    let fs = z.f_hz[k_peak];
    let z_max = mag(k_peak);
    let re = (range.start..=k_peak)
        .map(mag)
        .fold(f64::INFINITY, f64::min);
    let level = (re * z_max).sqrt();
    let f1 = (range.start..k_peak)
        .rev()
        .find(|&k| mag(k) < level)
        .map_or(z.f_hz[range.start], |k| z.f_hz[k]);
    let f2 = (k_peak..range.end)
        .find(|&k| mag(k) < level)
        .map_or(z.f_hz[range.end - 1], |k| z.f_hz[k]);
    let r0 = z_max / re;
    let qms = (fs * r0.sqrt() / (f2 - f1).max(1e-3)).clamp(0.3, 50.0);
    let k_top = range.end - 1;
    let w_top = 2.0 * PI * z.f_hz[k_top];
    let le = ((mag(k_top).powi(2) - re * re).max(0.0).sqrt() / w_top).max(1e-5);
    let ws = 2.0 * PI * fs;
    let v_per_u = motion.magnitude_at(fs)
        * if motion.kind == TransferKind::DisplacementPerVolt {
            ws
        } else {
            1.0
        };
    let bl = (z_max - re) / (z_max * v_per_u);
    let rms = bl * bl / (z_max - re).max(1e-3);
    let mms = qms * rms / ws;
    let model = LinearModel {
        re_ohm: re,
        le_h: le,
        l2_h: 0.0,
        r2_ohm: 0.0,
        bl_n_per_a: bl,
        mms_kg: mms,
        kms_n_per_m: ws * ws * mms,
        rms_kg_per_s: rms,
        creep: Vec::new(),
        creep_parallel: Vec::new(),
        sd_m2: data.sd_m2.unwrap_or(0.0),
        enclosure: crate::model::Enclosure::InfiniteBaffle,
    };
    if [re, le, bl, mms, rms]
        .iter()
        .any(|v| !v.is_finite() || *v <= 0.0)
    {
        return Err(SmallSignalError::NoStartValues {
            origin: data.source.clone(),
            re_ohm: re,
            bl_n_per_a: bl,
            mms_kg: mms,
        });
    }
    Ok(model)
}

/// Options of [`fit_variant`].
#[derive(Clone, Copy, Debug)]
pub struct SmallSignalFitOptions {
    /// Bands fitted.
    pub bands: FitBands,
    /// Most residual evaluations per variant.
    pub max_evaluations: usize,
}

fn bounds(p: Param, start: f64) -> (f64, f64) {
    match p {
        Param::Lambda => (1e-4, 0.5),
        _ => (start / 20.0, start * 20.0),
    }
}

/// Fits `variant` from `start` (its L2, R2, λ are given start values when they are 0).
/// `split_fs_hz` places the low-frequency motion band of the error table (below its half).
pub(crate) fn fit_variant(
    data: &SmallSignalData,
    variant: Variant,
    start: &ParamSet,
    opts: &SmallSignalFitOptions,
    split_fs_hz: f64,
) -> Result<Fitted, SmallSignalError> {
    let mut start = start.clone();
    if variant != Variant::Le && start.model.l2_h <= 0.0 {
        // Split the inductance: half stays Le, half becomes L2 shunted by R2 ≈ Re.
        start.model.l2_h = 0.5 * start.model.le_h;
        start.model.le_h *= 0.5;
        start.model.r2_ohm = start.model.re_ohm;
    }
    if variant == Variant::Creep && start.lambda <= 0.0 {
        start.lambda = 0.05;
    }
    if variant != Variant::Creep {
        start.lambda = 0.0;
    }
    start.sync_creep();
    let params = variant.params();
    let pts = points(data, &opts.bands);
    if pts.len() < 2 * params.len() {
        return Err(SmallSignalError::TooFewPoints {
            origin: data.source.clone(),
            points: pts.len(),
        });
    }
    let limits: Vec<(f64, f64)> = params
        .iter()
        .map(|&p| {
            let (lo, hi) = bounds(p, start.get(p));
            ((lo / start.get(p)).ln(), (hi / start.get(p)).ln())
        })
        .collect();
    let build = |x: &[f64]| -> ParamSet {
        let mut s = start.clone();
        for ((&p, &v), &(lo, hi)) in params.iter().zip(x).zip(&limits) {
            s.set(p, start.get(p) * v.clamp(lo, hi).exp());
        }
        s.sync_creep();
        s
    };
    let objective = |x: &[f64]| Some(residuals(&build(x).model, &pts));
    let lm = LmOptions {
        max_evaluations: opts.max_evaluations,
        fd_step: 1e-6,
        tol: 1e-10,
        stepbound: 1.0,
    };
    let out = minimize(&objective, &vec![0.0; params.len()], &lm, &|_| {}).ok_or_else(|| {
        SmallSignalError::StartNotEvaluable {
            origin: data.source.clone(),
        }
    })?;
    let set = build(&out.params);
    Ok(Fitted {
        variant,
        params: params
            .iter()
            .zip(&out.std_errors)
            .map(|(&p, &e)| (p, set.get(p), e))
            .collect(),
        errors: error_table(&set.model, data, &opts.bands, split_fs_hz),
        set,
        cost: (out.cost_start, out.cost_end),
        converged: out.converged,
    })
}

/// Fits every variant in order, each from the previous optimum; the error tables share the
/// bands (split at the start value's fs).
pub fn fit_all(
    data: &SmallSignalData,
    opts: &SmallSignalFitOptions,
) -> Result<Vec<Fitted>, SmallSignalError> {
    let guess = initial_guess(data, &opts.bands)?;
    let split_fs_hz = guess.fs_hz();
    let mut start = ParamSet {
        model: guess,
        lambda: 0.0,
    };
    let mut out: Vec<Fitted> = Vec::new();
    for v in Variant::ALL {
        let f = fit_variant(data, v, &start, opts, split_fs_hz)?;
        start = f.set.clone();
        out.push(f);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::small_signal::data::Transfer;

    /// Noise-free data from a known model with L2R2 and creep: the full variant recovers every
    /// parameter within 0.1 % from the data-derived start.
    #[test]
    fn noise_free_round_trip_recovers_the_parameters() {
        let mut truth = ParamSet {
            model: LinearModel {
                re_ohm: 5.2,
                le_h: 0.25e-3,
                l2_h: 0.35e-3,
                r2_ohm: 3.5,
                bl_n_per_a: 10.9,
                mms_kg: 11.4e-3,
                kms_n_per_m: 12.0e3,
                rms_kg_per_s: 1.6,
                creep: Vec::new(),
                creep_parallel: Vec::new(),
                sd_m2: 0.0,
                enclosure: crate::model::Enclosure::InfiniteBaffle,
            },
            lambda: 0.2,
        };
        truth.sync_creep();
        let f_hz: Vec<f64> = (0..400)
            .map(|k| 10.0 * 1000f64.powf(k as f64 / 399.0))
            .collect();
        let transfer = |kind: TransferKind| Transfer {
            kind,
            f_hz: f_hz.clone(),
            value: f_hz
                .iter()
                .map(|f| kind.of(&truth.model.response(*f)))
                .collect(),
            has_phase: true,
        };
        let data = SmallSignalData {
            source: "synthetic".into(),
            transfers: vec![
                transfer(TransferKind::Impedance),
                transfer(TransferKind::VelocityPerVolt),
            ],
            sd_m2: None,
        };
        let opts = SmallSignalFitOptions {
            bands: FitBands {
                impedance_hz: (10.0, 10_000.0),
                motion_hz: (10.0, 1000.0),
            },
            max_evaluations: 800,
        };
        let fits = fit_all(&data, &opts).unwrap();
        let full = &fits[2];
        for &(p, v, _) in &full.params {
            let want = truth.get(p);
            assert!((v / want - 1.0).abs() < 1e-3, "{:?}: {v:e} vs {want:e}", p);
        }
        assert!(full.errors.iter().all(|e| e.rms_magnitude_pct < 1e-3));
    }
}
