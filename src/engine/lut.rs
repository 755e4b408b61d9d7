//! Curves cooked for the audio thread: several curves tabulated on one uniform grid with exact
//! knot values and slopes, evaluated by cubic Hermite interpolation that shares the index and
//! the basis functions. Outside the grid each curve falls back to its own sane extrapolation
//! ([`Curve::eval`]).
//!
//! With 1024 intervals over the data range the interpolation error of the smooth preset and
//! reference curves is below 1e-10 relative (Hermite error ∝ h⁴·P''''/384), far under every
//! tolerance; the tests compare against the exact curves through the reference renders.
//!
//! Real-time contract: [`Lut::eval`] never allocates or panics.

use super::arith::mul_add;
use crate::model::Curve;

/// Number of grid intervals.
pub(crate) const LUT_INTERVALS: usize = 1024;

/// The cubic of every curve on one grid interval, in the local coordinate `t ∈ [0, 1]`:
/// value `a0 + t·(a1 + t·(a2 + t·a3))`, slope per metre `b0 + t·(b1 + t·b2)`. Stored
/// coefficient-major (`value[n][j]` = a_n of curve j), so all curves evaluate side by side.
#[derive(Clone, Copy, Debug)]
struct Cell<const C: usize> {
    value: [[f64; C]; 4],
    slope: [[f64; C]; 3],
}

/// `C` curves on one grid.
#[derive(Clone, Debug)]
pub(crate) struct Lut<const C: usize> {
    x0: f64,
    x1: f64,
    inv_h: f64,
    /// The Hermite cubic of each interval (knot values and slopes of the exact curves).
    cells: Box<[Cell<C>; LUT_INTERVALS]>,
    curves: Vec<Curve>,
}

impl<const C: usize> Lut<C> {
    /// Tabulates `curves` over the union of their data ranges (±20 mm when all are constant).
    /// Allocates.
    pub(crate) fn new(curves: [&Curve; C]) -> Lut<C> {
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for c in &curves {
            let (a, b) = c.range_m();
            if a.is_finite() && b.is_finite() {
                lo = lo.min(a);
                hi = hi.max(b);
            }
        }
        if lo.is_nan() || hi.is_nan() || lo >= hi {
            lo = -0.02;
            hi = 0.02;
        }
        let h = (hi - lo) / LUT_INTERVALS as f64;
        let inv_h = 1.0 / h;
        // Knot values y and slopes × h (m), then the Hermite cubic of each interval:
        // a0 = y0, a1 = m0, a2 = 3(y1 − y0) − 2m0 − m1, a3 = 2(y0 − y1) + m0 + m1.
        let knots: Vec<[(f64, f64); C]> = (0..=LUT_INTERVALS)
            .map(|k| {
                let x = lo + h * k as f64;
                let mut knot = [(0.0, 0.0); C];
                for (k, c) in knot.iter_mut().zip(&curves) {
                    let (v, s) = c.eval(x);
                    *k = (v, s * h);
                }
                knot
            })
            .collect();
        let cells: Vec<Cell<C>> = (0..LUT_INTERVALS)
            .map(|k| {
                let mut cell = Cell {
                    value: [[0.0; C]; 4],
                    slope: [[0.0; C]; 3],
                };
                for (j, (&(y0, m0), &(y1, m1))) in knots[k].iter().zip(&knots[k + 1]).enumerate() {
                    let a = [
                        y0,
                        m0,
                        3.0 * (y1 - y0) - 2.0 * m0 - m1,
                        2.0 * (y0 - y1) + m0 + m1,
                    ];
                    let b = [a[1] * inv_h, 2.0 * a[2] * inv_h, 3.0 * a[3] * inv_h];
                    for (row, an) in cell.value.iter_mut().zip(a) {
                        row[j] = an;
                    }
                    for (row, bn) in cell.slope.iter_mut().zip(b) {
                        row[j] = bn;
                    }
                }
                cell
            })
            .collect();
        let cells: Box<[Cell<C>; LUT_INTERVALS]> = cells
            .into_boxed_slice()
            .try_into()
            .unwrap_or_else(|_| unreachable!("exactly LUT_INTERVALS cells"));
        Lut {
            x0: lo,
            x1: hi,
            inv_h,
            cells,
            curves: curves.iter().map(|c| (*c).clone()).collect(),
        }
    }

    /// Values and slopes (unit per metre) of every curve at `x_m`.
    #[inline(always)]
    pub(crate) fn eval(&self, x_m: f64) -> ([f64; C], [f64; C]) {
        self.eval_with::<false>(x_m)
    }

    /// [`Lut::eval`] with the multiply-adds fused or not ([`mul_add`]).
    #[inline(always)]
    pub(crate) fn eval_with<const FUSED: bool>(&self, x_m: f64) -> ([f64; C], [f64; C]) {
        let mut v = [0.0; C];
        let mut d = [0.0; C];
        // NaN takes the exact path, whose result is NaN (caught by the guard).
        if x_m.is_nan() || x_m < self.x0 || x_m > self.x1 {
            for (j, c) in self.curves.iter().enumerate() {
                (v[j], d[j]) = c.eval(x_m);
            }
            return (v, d);
        }
        let u = (x_m - self.x0) * self.inv_h;
        // SAFETY: x0 ≤ x_m ≤ x1 (checked above, NaN excluded), so 0 ≤ u ≤ LUT_INTERVALS
        // (+ rounding), finite and far inside i32.
        let k = (unsafe { u.to_int_unchecked::<i32>() } as usize).min(LUT_INTERVALS - 1);
        let t = u - k as f64;
        let cell = &self.cells[k];
        let [a0, a1, a2, a3] = &cell.value;
        let [b0, b1, b2] = &cell.slope;
        let t2 = t * t;
        for j in 0..C {
            // Estrin's scheme, (a0 + t·a1) + t²·(a2 + t·a3): two independent halves, so the
            // value is ready two multiply-adds after t (Horner needs three in a row).
            let low = mul_add::<FUSED>(t, a1[j], a0[j]);
            let high = mul_add::<FUSED>(t, a3[j], a2[j]);
            v[j] = mul_add::<FUSED>(t2, high, low);
            d[j] = mul_add::<FUSED>(t, mul_add::<FUSED>(t, b2[j], b1[j]), b0[j]);
        }
        (v, d)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_the_exact_curves_inside_and_outside_the_grid() {
        let a =
            Curve::polynomial(vec![7.43, 413.0, -1.0e5, -5.4e6, 8.7e8], (-0.012, 0.012)).positive();
        let b = Curve::table(
            vec![-0.01, -0.004, 0.0, 0.006, 0.01],
            vec![2.0, 1.2, 1.0, 1.1, 3.0],
        )
        .positive();
        let lut = Lut::new([&a, &b]);
        for k in 0..=400 {
            let x = -0.015 + 0.03 * k as f64 / 400.0;
            let (v, d) = lut.eval(x);
            for (j, c) in [&a, &b].iter().enumerate() {
                let (ve, de) = c.eval(x);
                assert!(
                    (v[j] - ve).abs() <= 1e-9 * ve.abs().max(1.0),
                    "value {j} at {x}"
                );
                assert!(
                    (d[j] - de).abs() <= 1e-5 * de.abs().max(10.0),
                    "slope {j} at {x}: {} vs {de}",
                    d[j]
                );
            }
        }
    }
}

/// The current law of the inductance, `g(i) = L(i)/L(0)`, cooked for an energy-consistent
/// model: piecewise linear on a fine uniform grid (so its co-energy integral is exact), held
/// at the edge values outside the data range. Returns `g`, `dg/di` and
/// `G(i) = ∫₀ⁱ g(j)·j dj`, with which the flux linkage is `ψ = Le(x)·g(i)·i`, the incremental
/// inductance `∂ψ/∂i = Le(x)·(g + i·g')`, the co-energy `W' = Le(x)·G(i)` and the reluctance
/// force `∂W'/∂x = Le'(x)·G(i)`.
#[derive(Clone, Debug)]
pub(crate) struct CurrentLaw {
    lo: f64,
    hi: f64,
    inv_h: f64,
    /// One cell per grid interval, everything its evaluation needs side by side.
    cells: Box<[CurrentCell; CURRENT_INTERVALS]>,
    /// `(g, G)` at the lower and the upper edge of the range.
    edges: [(f64, f64); 2],
}

/// Segment `k` of [`CurrentLaw`] in its local coordinate `u = i − i_k` (A): `g = g0 + s·u`
/// and `G = big0 + u·(c1 + u·(c2 + u·c3))`, the exact integral of `g(j)·j` from `i_k`
/// (`c1 = g0·i_k`, `c2 = (g0 + s·i_k)/2`, `c3 = s/3`).
#[derive(Clone, Copy, Debug, Default)]
struct CurrentCell {
    i0: f64,
    g0: f64,
    s: f64,
    c1: f64,
    c2: f64,
    c3: f64,
    big0: f64,
}

/// Intervals of the current grid.
pub(crate) const CURRENT_INTERVALS: usize = 512;

impl CurrentLaw {
    /// Tabulates `curve` (over current, A) on its range. Allocates.
    pub(crate) fn new(curve: &Curve) -> CurrentLaw {
        let (lo, hi) = curve.range_m();
        let (lo, hi) = if lo.is_finite() && hi.is_finite() && lo < hi {
            (lo, hi)
        } else {
            (-1.0, 1.0)
        };
        let h = (hi - lo) / CURRENT_INTERVALS as f64;
        let inv_h = 1.0 / h;
        let g: Vec<f64> = (0..=CURRENT_INTERVALS)
            .map(|k| curve.value(lo + h * k as f64))
            .collect();
        let mut cells = Box::new([CurrentCell::default(); CURRENT_INTERVALS]);
        let mut big = 0.0;
        for (k, cell) in cells.iter_mut().enumerate() {
            let i0 = lo + h * k as f64;
            let (g0, s) = (g[k], (g[k + 1] - g[k]) * inv_h);
            *cell = CurrentCell {
                i0,
                g0,
                s,
                c1: g0 * i0,
                c2: 0.5 * (g0 + s * i0),
                c3: s / 3.0,
                big0: big,
            };
            big += cell.integral(lo + h * (k + 1) as f64 - i0);
        }
        let mut law = CurrentLaw {
            lo,
            hi,
            inv_h,
            cells,
            edges: [(g[0], 0.0), (g[CURRENT_INTERVALS], big)],
        };
        // G is counted from i = 0.
        let offset = law.eval(0.0).2;
        law.cells.iter_mut().for_each(|c| c.big0 -= offset);
        law.edges.iter_mut().for_each(|e| e.1 -= offset);
        law
    }

    /// `(g, dg/di, G)` at current `i_a`. Never allocates or panics.
    #[inline(always)]
    pub(crate) fn eval(&self, i_a: f64) -> (f64, f64, f64) {
        if i_a.is_nan() {
            return (f64::NAN, f64::NAN, f64::NAN);
        }
        let edge =
            |(g, big): (f64, f64), i_e: f64| (g, 0.0, big + g * 0.5 * (i_a * i_a - i_e * i_e));
        if i_a <= self.lo {
            return edge(self.edges[0], self.lo);
        }
        if i_a >= self.hi {
            return edge(self.edges[1], self.hi);
        }
        // lo < i_a < hi, so the index is in range (`min` guards the rounding at the top).
        let k = (((i_a - self.lo) * self.inv_h) as usize).min(CURRENT_INTERVALS - 1);
        let c = &self.cells[k];
        let u = i_a - c.i0;
        (c.g0 + c.s * u, c.s, c.big0 + c.integral(u))
    }
}

impl CurrentCell {
    /// ∫ from `i0` to `i0 + u` of g(j)·j dj.
    #[inline(always)]
    fn integral(&self, u: f64) -> f64 {
        u * (self.c1 + u * (self.c2 + u * self.c3))
    }
}

#[cfg(test)]
mod current_tests {
    use super::*;

    #[test]
    fn co_energy_is_the_integral_of_the_flux() {
        // g(i) = 1 − 0.01 i² (a typical falling L(i)): G(i) = i²/2 − 0.0025 i⁴.
        let xs: Vec<f64> = (-40..=40).map(|k| k as f64 * 0.2).collect();
        let ys: Vec<f64> = xs.iter().map(|i: &f64| 1.0 - 0.01 * i * i).collect();
        let law = CurrentLaw::new(&Curve::table(xs, ys));
        for i in [-7.5, -3.0, 0.0, 1.3, 6.9] {
            let (g, _, big) = law.eval(i);
            let want = i * i / 2.0 - 0.0025 * i * i * i * i;
            assert!((g - (1.0 - 0.01 * i * i)).abs() < 1e-3);
            assert!(
                (big - want).abs() < 1e-3 * want.abs().max(0.01),
                "G({i}) {big} vs {want}"
            );
        }
        // beyond the range: g held, G continues with g·i
        let (g, dg, big) = law.eval(10.0);
        let (_, _, big8) = law.eval(8.0);
        assert_eq!(dg, 0.0);
        assert!((big - big8 - g * 0.5 * (100.0 - 64.0)).abs() < 1e-9);
    }
}
