//! Levenberg–Marquardt on an output-error objective, with parallel
//! finite-difference Jacobians and parameter uncertainties.
//!
//! # Why `levenberg-marquardt` 0.15
//! The objective is a sum of squares of simulated-minus-measured samples, so a
//! Gauss–Newton-type trust-region method is the natural choice. The
//! `levenberg-marquardt` crate is a careful port of MINPACK's `lmder`
//! (pivoted QR, scaled trust region, the MINPACK termination tests), is
//! maintained, has no dependencies beyond `nalgebra` 0.34 (which we already
//! use) and lets us supply our own Jacobian. Alternatives considered:
//! `argmin` (general, heavier, its LM needs extra glue) and hand-written
//! Gauss–Newton (no trust region: fragile far from the optimum).
//!
//! # Jacobian
//! Each column is a forward difference `(r(p + h·e_j) − r(p)) / h`, one
//! simulation per parameter, evaluated in parallel with rayon. Parameters are
//! expected to be normalised (order 1: log-scales, relative shape
//! coefficients), so one step `h` fits all.
//!
//! # Uncertainty
//! `cov = σ²·(JᵀJ)⁻¹` with `σ² = Σr²/(m − n)` at the optimum, J the last
//! Jacobian the optimiser formed (at most one accepted step before the
//! optimum; a fresh one only when none was formed). Residual
//! samples of a band-limited measurement are correlated, so these standard
//! errors are a lower bound (optimistic by roughly √(samples per correlation
//! length)); they rank which parameters the data determine.

use levenberg_marquardt::{LeastSquaresProblem, LevenbergMarquardt};
use nalgebra::{storage::Owned, DMatrix, DVector, Dyn};
use rayon::prelude::*;
use std::cell::RefCell;

/// A residual function of normalised parameters.
pub trait Residuals: Sync {
    /// The residual vector at `params`; `None` when the simulation failed
    /// (the optimiser then treats the step as bad).
    fn residuals(&self, params: &[f64]) -> Option<Vec<f64>>;

    /// Parameters whose Jacobian columns are cheap (they reuse the last
    /// evaluation at the same point): evaluated first, in order, before the
    /// parallel columns.
    fn cheap_params(&self) -> std::ops::Range<usize> {
        0..0
    }
}

impl<F: Fn(&[f64]) -> Option<Vec<f64>> + Sync> Residuals for F {
    fn residuals(&self, params: &[f64]) -> Option<Vec<f64>> {
        self(params)
    }
}

/// Options of the optimiser.
#[derive(Clone, Copy, Debug)]
pub(crate) struct LmOptions {
    /// Most residual evaluations (excluding Jacobian columns) before stopping.
    pub(crate) max_evaluations: usize,
    /// Forward-difference step in normalised parameter units.
    pub(crate) fd_step: f64,
    /// Relative tolerance on the cost and the step (MINPACK ftol/xtol).
    pub(crate) tol: f64,
    /// Initial trust-region radius in scaled parameter units (MINPACK `factor`,
    /// default 100 there; 1 here: normalised parameters are order 1 and a
    /// far first step can make the simulated driver diverge).
    pub(crate) stepbound: f64,
}

impl Default for LmOptions {
    fn default() -> Self {
        Self {
            max_evaluations: 40,
            fd_step: 1e-5,
            tol: 1e-6,
            stepbound: 1.0,
        }
    }
}

/// One progress report: after every residual evaluation.
#[derive(Clone, Copy, Debug)]
pub struct Progress {
    /// Residual evaluations so far.
    pub evaluations: usize,
    /// Jacobians so far.
    pub jacobians: usize,
    /// Cost `½Σr²` at this evaluation.
    pub cost: f64,
    /// Best cost so far.
    pub best_cost: f64,
}

/// The outcome of a minimisation.
#[derive(Clone, Debug)]
pub(crate) struct LmOutcome {
    /// Parameters at the optimum (normalised).
    pub(crate) params: Vec<f64>,
    /// Standard errors of the parameters (normalised units); NaN when not determined.
    pub(crate) std_errors: Vec<f64>,
    /// Cost `½Σr²` at the start.
    pub(crate) cost_start: f64,
    /// Cost at the optimum.
    pub(crate) cost_end: f64,
    /// Residual evaluations (without Jacobian columns).
    pub(crate) evaluations: usize,
    /// Jacobian evaluations.
    pub(crate) jacobians: usize,
    /// Why it stopped (MINPACK wording).
    pub(crate) termination: String,
    /// True when the optimiser reports success.
    pub(crate) converged: bool,
    /// True when MINPACK's own convergence tests stopped it (not a Jacobian or evaluation
    /// budget): fitting on from here changes the cost by less than the tolerance.
    pub(crate) settled: bool,
}

struct Problem<'a, R: Residuals> {
    target: &'a R,
    params: DVector<f64>,
    cache: RefCell<Option<(Vec<f64>, Vec<f64>)>>,
    fd_step: f64,
    counters: RefCell<(usize, usize, f64)>,
    progress: &'a (dyn Fn(&Progress) + Sync),
    m: usize,
    max_jacobians: Option<usize>,
    /// The last Jacobian and the point where it was formed (reused for the uncertainties).
    last_jacobian: RefCell<Option<(Vec<f64>, DMatrix<f64>)>>,
    /// The Jacobian budget ran out (as opposed to a failed column).
    budget_used: RefCell<bool>,
}

impl<R: Residuals> Problem<'_, R> {
    fn eval(&self, p: &[f64]) -> Option<Vec<f64>> {
        if let Some((cp, r)) = self.cache.borrow().as_ref() {
            if cp.as_slice() == p {
                return Some(r.clone());
            }
        }
        let r = self
            .target
            .residuals(p)
            .filter(|r| r.len() == self.m && r.iter().all(|v| v.is_finite()))?;
        let cost = 0.5 * r.iter().map(|v| v * v).sum::<f64>();
        let mut c = self.counters.borrow_mut();
        c.0 += 1;
        c.2 = c.2.min(cost);
        (self.progress)(&Progress {
            evaluations: c.0,
            jacobians: c.1,
            cost,
            best_cost: c.2,
        });
        *self.cache.borrow_mut() = Some((p.to_vec(), r.clone()));
        Some(r)
    }
}

impl<R: Residuals> LeastSquaresProblem<f64, Dyn, Dyn> for Problem<'_, R> {
    type ResidualStorage = Owned<f64, Dyn>;
    type JacobianStorage = Owned<f64, Dyn, Dyn>;
    type ParameterStorage = Owned<f64, Dyn>;

    fn set_params(&mut self, x: &DVector<f64>) {
        self.params.copy_from(x);
    }

    fn params(&self) -> DVector<f64> {
        self.params.clone()
    }

    fn residuals(&self) -> Option<DVector<f64>> {
        self.eval(self.params.as_slice()).map(DVector::from_vec)
    }

    fn jacobian(&self) -> Option<DMatrix<f64>> {
        if self
            .max_jacobians
            .is_some_and(|max| self.counters.borrow().1 >= max)
        {
            *self.budget_used.borrow_mut() = true;
            return None;
        }
        let p = self.params.as_slice().to_vec();
        let base = self.eval(&p)?;
        self.counters.borrow_mut().1 += 1;
        let jac = jacobian_fd(self.target, &p, &base, self.fd_step)?;
        *self.last_jacobian.borrow_mut() = Some((p, jac.clone()));
        Some(jac)
    }
}

/// Forward-difference Jacobian, columns in parallel. `None` if a column's simulation fails.
pub(crate) fn jacobian_fd<R: Residuals>(
    target: &R,
    p: &[f64],
    base: &[f64],
    h: f64,
) -> Option<DMatrix<f64>> {
    let m = base.len();
    let cheap = target.cheap_params();
    let column = |j: usize| -> Option<Vec<f64>> {
        let mut q = p.to_vec();
        q[j] += h;
        let r = target.residuals(&q)?;
        (r.len() == m && r.iter().all(|v| v.is_finite()))
            .then(|| r.iter().zip(base).map(|(a, b)| (a - b) / h).collect())
    };
    let cheap_cols: Vec<(usize, Option<Vec<f64>>)> =
        cheap.clone().map(|j| (j, column(j))).collect();
    let mut cols: Vec<Option<Vec<f64>>> = (0..p.len())
        .into_par_iter()
        .map(|j| {
            if cheap.contains(&j) {
                return None;
            }
            column(j)
        })
        .collect();
    for (j, c) in cheap_cols {
        cols[j] = c;
    }
    let mut jac = DMatrix::zeros(m, p.len());
    for (j, c) in cols.into_iter().enumerate() {
        jac.set_column(j, &DVector::from_vec(c?));
    }
    Some(jac)
}

/// Standard errors `sqrt(diag(σ²(JᵀJ)⁻¹))`, `σ² = Σr²/(m − n)`.
pub(crate) fn std_errors(jac: &DMatrix<f64>, residuals: &[f64]) -> Vec<f64> {
    let (m, n) = jac.shape();
    let dof = m.saturating_sub(n).max(1) as f64;
    let sigma2 = residuals.iter().map(|r| r * r).sum::<f64>() / dof;
    let jtj = jac.transpose() * jac;
    match jtj.try_inverse() {
        Some(inv) => (0..n)
            .map(|i| (inv[(i, i)] * sigma2).max(0.0).sqrt())
            .collect(),
        None => vec![f64::NAN; n],
    }
}

/// Minimise `½Σr(p)²` from `p0`. `progress` is called after every residual evaluation.
pub(crate) fn minimize<R: Residuals>(
    target: &R,
    p0: &[f64],
    opts: &LmOptions,
    progress: &(dyn Fn(&Progress) + Sync),
) -> Option<LmOutcome> {
    minimize_with_budget(target, p0, opts, None, progress)
}

/// [`minimize`] with at most `max_jacobians` Jacobians (a polish from a good
/// start: e.g. 1); `None`: no limit beyond `opts.max_evaluations`.
pub(crate) fn minimize_with_budget<R: Residuals>(
    target: &R,
    p0: &[f64],
    opts: &LmOptions,
    max_jacobians: Option<usize>,
    progress: &(dyn Fn(&Progress) + Sync),
) -> Option<LmOutcome> {
    let r0 = target.residuals(p0)?;
    let m = r0.len();
    let cost_start = 0.5 * r0.iter().map(|v| v * v).sum::<f64>();
    if p0.is_empty() {
        return Some(LmOutcome {
            params: Vec::new(),
            std_errors: Vec::new(),
            cost_start,
            cost_end: cost_start,
            evaluations: 1,
            jacobians: 0,
            termination: "no parameters".into(),
            converged: true,
            settled: true,
        });
    }
    let problem = Problem {
        target,
        params: DVector::from_column_slice(p0),
        cache: RefCell::new(Some((p0.to_vec(), r0))),
        fd_step: opts.fd_step,
        counters: RefCell::new((1, 0, cost_start)),
        progress,
        m,
        max_jacobians,
        last_jacobian: RefCell::new(None),
        budget_used: RefCell::new(false),
    };
    let n = p0.len();
    let patience = (opts.max_evaluations / (n + 1)).max(1);
    let lm = LevenbergMarquardt::new()
        .with_ftol(opts.tol)
        .with_xtol(opts.tol)
        .with_patience(patience)
        .with_stepbound(opts.stepbound);
    let (problem, report) = lm.minimize(problem);
    let params = problem.params.as_slice().to_vec();
    let r = problem.eval(&params)?;
    let cost_end = 0.5 * r.iter().map(|v| v * v).sum::<f64>();
    let (evaluations, mut jacobians, _) = *problem.counters.borrow();
    // Uncertainties from the last Jacobian when it was formed at (or one
    // accepted step before) the optimum: near convergence that step is small
    // against the parameters' own uncertainty, and a new Jacobian costs one
    // simulation per parameter. Otherwise a fresh one.
    let last = problem.last_jacobian.borrow_mut().take();
    let std = match last {
        Some((_, j)) => std_errors(&j, &r),
        None => {
            jacobians += 1;
            jacobian_fd(target, &params, &r, opts.fd_step)
                .map(|j| std_errors(&j, &r))
                .unwrap_or_else(|| vec![f64::NAN; n])
        }
    };
    let budget_used = *problem.budget_used.borrow();
    Some(LmOutcome {
        params,
        std_errors: std,
        cost_start,
        cost_end,
        evaluations,
        jacobians,
        termination: if budget_used {
            "Jacobian budget used".to_string()
        } else {
            format!("{:?}", report.termination)
        },
        settled: !budget_used && report.termination.was_successful(),
        converged: budget_used
            || report.termination.was_successful()
            || matches!(
                report.termination,
                levenberg_marquardt::TerminationReason::LostPatience
            ),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fits_an_exponential_and_its_uncertainty_scales_with_noise() {
        // y = a·exp(−b t) + noise; the residual in normalised parameters.
        let t: Vec<f64> = (0..200).map(|i| i as f64 * 0.02).collect();
        let mut s = 7u64;
        let noise: Vec<f64> = t
            .iter()
            .map(|_| {
                s = s.wrapping_mul(6364136223846793005).wrapping_add(1);
                ((s >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 0.02
            })
            .collect();
        let y: Vec<f64> = t
            .iter()
            .zip(&noise)
            .map(|(t, n)| 2.0 * (-1.5 * t).exp() + n)
            .collect();
        let f = |p: &[f64]| -> Option<Vec<f64>> {
            Some(
                t.iter()
                    .zip(&y)
                    .map(|(t, y)| p[0] * (-p[1] * t).exp() - y)
                    .collect(),
            )
        };
        let out = minimize(
            &f,
            &[1.0, 0.5],
            &LmOptions {
                max_evaluations: 200,
                ..Default::default()
            },
            &|_| {},
        )
        .unwrap();
        assert!(out.converged, "{}", out.termination);
        assert!(
            (out.params[0] - 2.0).abs() < 0.01 && (out.params[1] - 1.5).abs() < 0.02,
            "{:?}",
            out.params
        );
        // Independent noise: the standard error must be honest (true error within 4σ, σ small).
        for (k, truth) in [2.0, 1.5].iter().enumerate() {
            let se = out.std_errors[k];
            assert!(se > 0.0 && se < 0.02, "{se}");
            assert!(
                (out.params[k] - truth).abs() < 4.0 * se,
                "{k}: {} ± {se}",
                out.params[k]
            );
        }
        assert!(out.cost_end < out.cost_start);
    }
}
