//! The offline oracle the protection stage is judged against: the largest gain of the stage's
//! own shape that keeps the predicted speaker inside its limits, found by search with the
//! whole signal known in advance.
//!
//! The shape is the stage's: knots `H` samples apart joined by raised-cosine ramps (so the
//! oracle is as smooth as the stage, and no louder for being faster). The gain it starts with
//! is the largest that holds the first spacings; from then on, each knot's gain is the largest (bisection to 2⁻¹⁰ of full scale) with which the predictor
//! — started from the state the chosen gains so far lead to — stays within the excursion
//! target over the ramp to it and `hold_hops` knot spacings held after it. With a thermal
//! target, a constant ceiling on every knot is found by an outer bisection: the largest with
//! which the predicted coil rise stays within the target over the whole signal.
//!
//! The search is greedy (knot after knot, never revisiting one), so it is a strong, not a
//! proven-optimal, bound: it knows the whole future, searches each knot exactly and needs no
//! release. Offline only: it allocates and costs tens of predictor runs per knot.

use super::predictor::Predictor;
use super::ramp;

/// Bisection steps per knot (a gain to 0.1 % of full scale).
const BISECTION_STEPS: usize = 10;

/// The oracle's gain (0 … 1) of every sample of `drive` (V), see the module docs.
/// `hop` is rounded up to an even number (the predictor's stride).
pub(crate) fn oracle_gains<P: Predictor>(
    predictor: &P,
    drive: &[f32],
    hop: usize,
    hold_hops: usize,
    x_target_m: f64,
    dt_target_k: f64,
) -> Vec<f64> {
    let hop = hop.max(1).div_ceil(2) * 2;
    let (gains, rise) = greedy(predictor, drive, hop, hold_hops, x_target_m, 1.0);
    if !dt_target_k.is_finite() || rise <= dt_target_k {
        return gains;
    }
    let (mut lo, mut hi) = (0.0f64, 1.0f64);
    let mut best = greedy(predictor, drive, hop, hold_hops, x_target_m, 0.0).0;
    for _ in 0..10 {
        let mid = 0.5 * (lo + hi);
        let (g, rise) = greedy(predictor, drive, hop, hold_hops, x_target_m, mid);
        if rise <= dt_target_k {
            lo = mid;
            best = g;
        } else {
            hi = mid;
        }
    }
    best
}

/// One greedy pass with every knot at most `ceiling`: the gains and the largest predicted
/// coil rise (K).
fn greedy<P: Predictor>(
    predictor: &P,
    drive: &[f32],
    hop: usize,
    hold_hops: usize,
    x_target_m: f64,
    ceiling: f64,
) -> (Vec<f64>, f64) {
    let n = drive.len();
    let u = |k: usize| drive.get(k).map_or(0.0, |v| f64::from(*v));
    let mut gains = vec![0.0; n];
    let mut z = predictor.rest();
    let mut g_from = ceiling;
    let mut rise_max = 0.0f64;
    let mut knot = 0;
    // Peak |x| from the knot at `knot` with the ramp to `c`, held `hold_hops` spacings; and
    // the state at the next knot.
    let run = |z0: P::State, knot: usize, g_from: f64, c: f64| {
        let end = (knot + hop * (1 + hold_hops)).min(n);
        let g = |k: usize| {
            let t = k - knot;
            if t >= hop {
                c
            } else {
                g_from + (c - g_from) * ramp(t as f64 / hop as f64)
            }
        };
        let mut z = z0;
        let mut z_next = z0;
        let mut peak = 0.0f64;
        let mut rise = 0.0f64;
        // Two samples a stride (as the stage's predictor), one at an odd end.
        let mut k = knot;
        while k < end {
            if k + 2 <= end {
                let (u0, u1, u2) = (g(k) * u(k), g(k + 1) * u(k + 1), g(k + 2) * u(k + 2));
                predictor.step2(&mut z, u0, u1, u2);
                k += 2;
            } else {
                predictor.step(&mut z, g(k) * u(k), g(k + 1) * u(k + 1));
                k += 1;
            }
            peak = peak.max(P::excursion_m(&z).abs());
            if k == knot + hop {
                z_next = z;
                rise = P::rise_k(&z);
            }
        }
        (peak, z_next, rise)
    };
    // The gain before the first knot is free (the signal starts from silence): the largest
    // held one that keeps the first spacings inside the target.
    if run(z, 0, ceiling, ceiling).0 > x_target_m {
        let (mut lo, mut hi) = (0.0f64, ceiling);
        for _ in 0..BISECTION_STEPS {
            let mid = 0.5 * (lo + hi);
            if run(z, 0, mid, mid).0 <= x_target_m {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        g_from = lo;
    }
    while knot < n {
        let (peak, ..) = run(z, knot, g_from, ceiling);
        let c = if peak <= x_target_m {
            ceiling
        } else {
            let (mut lo, mut hi) = (0.0f64, ceiling);
            for _ in 0..BISECTION_STEPS {
                let mid = 0.5 * (lo + hi);
                if run(z, knot, g_from, mid).0 <= x_target_m {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            lo
        };
        let (_, z_next, rise) = run(z, knot, g_from, c);
        let span = knot..(knot + hop).min(n);
        for (t, g) in gains[span].iter_mut().enumerate() {
            *g = g_from + (c - g_from) * ramp(t as f64 / hop as f64);
        }
        rise_max = rise_max.max(rise);
        z = z_next;
        g_from = c;
        knot += hop;
    }
    (gains, rise_max)
}
