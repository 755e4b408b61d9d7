//! A parameter over displacement: `Bl(x)`, `Kms(x)`, `Le(x)`, … as a polynomial or a table.
//!
//! Every curve is defined by data over a finite range `[x_lo, x_hi]` (metres). Inside it a
//! polynomial is evaluated by Horner's rule and a table by monotone cubic Hermite interpolation
//! (Fritsch–Carlson), so value and slope are continuous. Outside it the curve is extrapolated
//! sanely (model.md, "Numerics to respect"): the value and slope at the edge are held, and a
//! curve of a positive quantity that falls towards zero decays smoothly towards half its edge
//! value instead of crossing zero. No polynomial is ever evaluated outside its range.
//!
//! Real-time contract: [`Curve::eval`] never allocates, locks or panics.

/// How the inner part of a curve is computed.
#[derive(Clone, Debug, PartialEq)]
enum Shape {
    /// Ascending powers of x in metres: `value = Σ c[k]·x^k`.
    Polynomial(Vec<f64>),
    /// Monotone cubic Hermite table: knots `xs` (m, strictly increasing), values, knot slopes.
    Table {
        xs: Vec<f64>,
        ys: Vec<f64>,
        slopes: Vec<f64>,
        /// `Some(1/dx)` when the knots are equidistant (fast index), else `None`.
        inv_step: Option<f64>,
    },
}

/// Value and slope held at one end of the range, used to extrapolate beyond it.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Edge {
    x: f64,
    value: f64,
    slope: f64,
}

/// Why table data (x values and curve values) cannot make a [`Curve::table`]. The caller
/// (the preset reader) names the file and the field.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub(crate) enum TableError {
    /// The two lists differ in length.
    #[error("{xs} x values but {ys} curve values")]
    LengthMismatch {
        /// Number of x values.
        xs: usize,
        /// Number of curve values.
        ys: usize,
    },
    /// Fewer than two points.
    #[error("a table needs at least two points")]
    TooFewPoints,
    /// A NaN or an infinity.
    #[error("non-finite number at position {position}")]
    NonFinite {
        /// Its position in the x values followed by the curve values (0-based).
        position: usize,
    },
    /// An x value not above the one before it.
    #[error(
        "x values must increase strictly (x[{index}] = {x} after x[{}] = {previous})",
        .index - 1
    )]
    NotIncreasing {
        /// The index of the offending x value (≥ 1).
        index: usize,
        /// Its value.
        x: f64,
        /// The value before it.
        previous: f64,
    },
}

/// A parameter as a function of voice-coil displacement `x` (m).
#[derive(Clone, Debug, PartialEq)]
pub struct Curve {
    shape: Shape,
    lo: Edge,
    hi: Edge,
    /// A positive quantity (Bl, Kms, Le, L2, R2): extrapolation never reaches zero.
    positive: bool,
}

impl Curve {
    /// A constant curve (defined everywhere, never out of range).
    pub fn constant(value: f64) -> Curve {
        Curve::polynomial(vec![value], (f64::NEG_INFINITY, f64::INFINITY))
    }

    /// A polynomial in x (metres), ascending powers, defined over `range_m`.
    pub fn polynomial(coeffs_si: Vec<f64>, range_m: (f64, f64)) -> Curve {
        let coeffs = if coeffs_si.is_empty() {
            vec![0.0]
        } else {
            coeffs_si
        };
        let shape = Shape::Polynomial(coeffs);
        Curve::with_shape(shape, range_m)
    }

    /// A table of points `(xs_m[k], ys[k])`, `xs_m` strictly increasing, at least two points,
    /// interpolated by a monotone cubic (Fritsch–Carlson). Caller validates the inputs
    /// (see [`Curve::check_table`]).
    pub fn table(xs_m: Vec<f64>, ys: Vec<f64>) -> Curve {
        let slopes = fritsch_carlson_slopes(&xs_m, &ys);
        let n = xs_m.len();
        let step = (xs_m[n - 1] - xs_m[0]) / (n - 1) as f64;
        let uniform = xs_m
            .windows(2)
            .all(|w| ((w[1] - w[0]) - step).abs() <= 1e-9 * step.abs().max(1e-12));
        let inv_step = uniform.then(|| 1.0 / step);
        let range = (xs_m[0], xs_m[n - 1]);
        Curve::with_shape(
            Shape::Table {
                xs: xs_m,
                ys,
                slopes,
                inv_step,
            },
            range,
        )
    }

    /// Checks table data; returns the reason it is unusable.
    pub(crate) fn check_table(xs: &[f64], ys: &[f64]) -> Result<(), TableError> {
        if xs.len() != ys.len() {
            return Err(TableError::LengthMismatch {
                xs: xs.len(),
                ys: ys.len(),
            });
        }
        if xs.len() < 2 {
            return Err(TableError::TooFewPoints);
        }
        if let Some(position) = xs.iter().chain(ys).position(|v| !v.is_finite()) {
            return Err(TableError::NonFinite { position });
        }
        if let Some(k) = xs.windows(2).position(|w| w[1] <= w[0]) {
            return Err(TableError::NotIncreasing {
                index: k + 1,
                x: xs[k + 1],
                previous: xs[k],
            });
        }
        Ok(())
    }

    fn with_shape(shape: Shape, range_m: (f64, f64)) -> Curve {
        let mut c = Curve {
            shape,
            lo: Edge {
                x: range_m.0,
                value: 0.0,
                slope: 0.0,
            },
            hi: Edge {
                x: range_m.1,
                value: 0.0,
                slope: 0.0,
            },
            positive: false,
        };
        c.refresh_edges();
        c
    }

    fn refresh_edges(&mut self) {
        for edge in [&mut self.lo, &mut self.hi] {
            if edge.x.is_finite() {
                let (v, s) = inner_eval(&self.shape, edge.x);
                edge.value = v;
                edge.slope = s;
            }
        }
    }

    /// Marks the curve as a positive quantity (Bl, Kms, Le, L2, R2): outside its range it
    /// decays smoothly towards half the edge value instead of crossing zero.
    pub fn positive(mut self) -> Curve {
        self.positive = true;
        self
    }

    /// Whether the curve is marked as a positive quantity.
    pub(crate) fn is_positive(&self) -> bool {
        self.positive
    }

    /// The range (m) over which data define the curve; `(-inf, inf)` for a constant.
    pub fn range_m(&self) -> (f64, f64) {
        (self.lo.x, self.hi.x)
    }

    /// Whether the curve does not depend on x.
    pub(crate) fn is_constant(&self) -> bool {
        matches!(&self.shape, Shape::Polynomial(c) if c.len() == 1)
    }

    /// Value at rest, `P(0)`.
    pub fn rest(&self) -> f64 {
        self.value(0.0)
    }

    /// Value at `x_m`.
    #[inline]
    pub fn value(&self, x_m: f64) -> f64 {
        self.eval(x_m).0
    }

    /// Value and slope `dP/dx` (unit per metre) at `x_m`. Never allocates or panics; a
    /// non-finite `x_m` yields a non-finite result, which the engine's guard catches.
    #[inline]
    pub fn eval(&self, x_m: f64) -> (f64, f64) {
        if x_m < self.lo.x {
            self.extrapolate(&self.lo, x_m)
        } else if x_m > self.hi.x {
            self.extrapolate(&self.hi, x_m)
        } else {
            inner_eval(&self.shape, x_m)
        }
    }

    #[inline]
    fn extrapolate(&self, edge: &Edge, x_m: f64) -> (f64, f64) {
        let dx = x_m - edge.x;
        let linear = edge.value + edge.slope * dx;
        if self.positive && edge.slope * dx < 0.0 {
            // Falling away from the range: approach floor = value/2 exponentially, with the
            // edge slope held at the edge (C¹).
            let floor = 0.5 * edge.value;
            let span = edge.value - floor;
            if span <= 0.0 {
                return (edge.value, 0.0);
            }
            let e = (edge.slope * dx / span).exp();
            (floor + span * e, edge.slope * e)
        } else {
            (linear, edge.slope)
        }
    }

    /// The curve with every value multiplied by `k`.
    pub fn scaled(&self, k: f64) -> Curve {
        let shape = match &self.shape {
            Shape::Polynomial(c) => Shape::Polynomial(c.iter().map(|v| v * k).collect()),
            Shape::Table {
                xs,
                ys,
                slopes,
                inv_step,
            } => Shape::Table {
                xs: xs.clone(),
                ys: ys.iter().map(|v| v * k).collect(),
                slopes: slopes.iter().map(|v| v * k).collect(),
                inv_step: *inv_step,
            },
        };
        let mut c = Curve { shape, ..*self };
        c.refresh_edges();
        c
    }

    /// The even part `(P(x) + P(−x))/2` over the largest symmetric range inside the data
    /// range: the paper's "symmetrical spider" remedy for Kms(x) (Fig. 33).
    pub fn even_part(&self) -> Curve {
        let half = self.lo.x.abs().min(self.hi.x.abs());
        let out = match &self.shape {
            Shape::Polynomial(c) => {
                let even = c
                    .iter()
                    .enumerate()
                    .map(|(k, v)| if k % 2 == 0 { *v } else { 0.0 })
                    .collect();
                Curve::polynomial(even, (-half, half))
            }
            Shape::Table { xs, .. } => {
                let n = xs.len().max(3) | 1;
                let grid: Vec<f64> = (0..n)
                    .map(|k| -half + 2.0 * half * k as f64 / (n - 1) as f64)
                    .collect();
                let ys = grid
                    .iter()
                    .map(|&x| 0.5 * (self.value(x) + self.value(-x)))
                    .collect();
                Curve::table(grid, ys)
            }
        };
        Curve {
            positive: self.positive,
            ..out
        }
    }

    /// The polynomial coefficients (ascending powers of x in m) when the curve is a polynomial
    /// (a constant is one of degree 0).
    pub(crate) fn polynomial_coeffs(&self) -> Option<&[f64]> {
        match &self.shape {
            Shape::Polynomial(c) => Some(c),
            Shape::Table { .. } => None,
        }
    }

    /// The knots `(x_m, values)` when the curve is a table.
    pub(crate) fn table_points(&self) -> Option<(&[f64], &[f64])> {
        match &self.shape {
            Shape::Table { xs, ys, .. } => Some((xs, ys)),
            Shape::Polynomial(_) => None,
        }
    }

    /// Minimum and maximum of the value over the data range (sampled densely; for a constant
    /// the value itself).
    pub(crate) fn min_max_in_range(&self) -> (f64, f64) {
        if !self.lo.x.is_finite() || !self.hi.x.is_finite() {
            let v = self.rest();
            return (v, v);
        }
        let n = 2001;
        (0..n)
            .map(|k| self.value(self.lo.x + (self.hi.x - self.lo.x) * k as f64 / (n - 1) as f64))
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                (lo.min(v), hi.max(v))
            })
    }
}

#[inline]
fn inner_eval(shape: &Shape, x: f64) -> (f64, f64) {
    match shape {
        Shape::Polynomial(c) => horner_with_slope(c, x),
        Shape::Table {
            xs,
            ys,
            slopes,
            inv_step,
        } => hermite(xs, ys, slopes, *inv_step, x),
    }
}

/// Value and derivative of `Σ c[k] x^k` by Horner's rule.
#[inline]
fn horner_with_slope(c: &[f64], x: f64) -> (f64, f64) {
    let mut value = 0.0;
    let mut slope = 0.0;
    for &ck in c.iter().rev() {
        slope = slope * x + value;
        value = value * x + ck;
    }
    (value, slope)
}

#[inline]
fn hermite(xs: &[f64], ys: &[f64], m: &[f64], inv_step: Option<f64>, x: f64) -> (f64, f64) {
    let n = xs.len();
    let (k, inv_h) = match inv_step {
        Some(inv) => ((((x - xs[0]) * inv) as usize).min(n - 2), inv),
        None => {
            let k = xs.partition_point(|&xk| xk <= x).clamp(1, n - 1) - 1;
            (k, 1.0 / (xs[k + 1] - xs[k]))
        }
    };
    let x0 = xs[k];
    let h = xs[k + 1] - x0;
    let t = ((x - x0) * inv_h).clamp(0.0, 1.0);
    let (t2, t3) = (t * t, t * t * t);
    let h00 = 2.0 * t3 - 3.0 * t2 + 1.0;
    let h10 = t3 - 2.0 * t2 + t;
    let h01 = -2.0 * t3 + 3.0 * t2;
    let h11 = t3 - t2;
    let value = h00 * ys[k] + h10 * h * m[k] + h01 * ys[k + 1] + h11 * h * m[k + 1];
    let d00 = 6.0 * t2 - 6.0 * t;
    let d10 = 3.0 * t2 - 4.0 * t + 1.0;
    let d01 = -6.0 * t2 + 6.0 * t;
    let d11 = 3.0 * t2 - 2.0 * t;
    let slope = (d00 * ys[k] + d01 * ys[k + 1]) * inv_h + d10 * m[k] + d11 * m[k + 1];
    (value, slope)
}

/// Knot slopes of the monotone cubic interpolant (Fritsch & Carlson, 1980).
fn fritsch_carlson_slopes(xs: &[f64], ys: &[f64]) -> Vec<f64> {
    let n = xs.len();
    let secant: Vec<f64> = (0..n - 1)
        .map(|k| (ys[k + 1] - ys[k]) / (xs[k + 1] - xs[k]))
        .collect();
    let mut m = vec![0.0; n];
    m[0] = secant[0];
    m[n - 1] = secant[n - 2];
    for k in 1..n - 1 {
        m[k] = if secant[k - 1] * secant[k] <= 0.0 {
            0.0
        } else {
            0.5 * (secant[k - 1] + secant[k])
        };
    }
    for k in 0..n - 1 {
        if secant[k] == 0.0 {
            m[k] = 0.0;
            m[k + 1] = 0.0;
            continue;
        }
        let a = m[k] / secant[k];
        let b = m[k + 1] / secant[k];
        let r = a * a + b * b;
        if r > 9.0 {
            let tau = 3.0 / r.sqrt();
            m[k] = tau * a * secant[k];
            m[k + 1] = tau * b * secant[k];
        }
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn polynomial_value_and_slope_match_closed_form() {
        // p(x) = 1 + 2x + 3x^2, p'(x) = 2 + 6x
        let c = Curve::polynomial(vec![1.0, 2.0, 3.0], (-1.0, 1.0));
        let (v, s) = c.eval(0.5);
        assert!((v - 2.75).abs() < 1e-15);
        assert!((s - 5.0).abs() < 1e-15);
    }

    #[test]
    fn check_table_says_what_is_wrong() {
        let msg = |xs: &[f64], ys: &[f64]| Curve::check_table(xs, ys).unwrap_err().to_string();
        assert_eq!(msg(&[1.0, 2.0], &[1.0]), "2 x values but 1 curve values");
        assert_eq!(msg(&[1.0], &[1.0]), "a table needs at least two points");
        assert_eq!(
            msg(&[1.0, 2.0], &[1.0, f64::NAN]),
            "non-finite number at position 3"
        );
        assert_eq!(
            msg(&[1.0, 2.0, 2.0], &[1.0; 3]),
            "x values must increase strictly (x[2] = 2 after x[1] = 2)"
        );
        assert_eq!(Curve::check_table(&[1.0, 2.0], &[3.0, 4.0]), Ok(()));
    }

    #[test]
    fn table_reproduces_knots_and_is_c1() {
        let xs: Vec<f64> = (0..11).map(|k| -0.01 + 0.002 * k as f64).collect();
        let ys: Vec<f64> = xs
            .iter()
            .map(|x: &f64| 5.0 / (1.0 + (x / 0.006).powi(4)))
            .collect();
        let c = Curve::table(xs.clone(), ys.clone());
        for (x, y) in xs.iter().zip(&ys) {
            assert!((c.value(*x) - y).abs() < 1e-12);
        }
        // slope continuity at an interior knot
        let e = 1e-9;
        let (_, sl) = c.eval(xs[3] - e);
        let (_, sr) = c.eval(xs[3] + e);
        assert!((sl - sr).abs() < 1e-3 * sl.abs().max(1.0));
        // slope agrees with a finite difference of the value
        let x = 0.0031;
        let fd = (c.value(x + 1e-7) - c.value(x - 1e-7)) / 2e-7;
        assert!((fd - c.eval(x).1).abs() < 1e-5 * fd.abs().max(1.0));
    }

    #[test]
    fn monotone_data_gives_monotone_curve() {
        let xs = vec![0.0, 1.0, 2.0, 3.0, 4.0];
        let ys = vec![0.0, 0.1, 5.0, 5.1, 5.2];
        let c = Curve::table(xs, ys);
        let mut prev = c.value(0.0);
        for k in 1..=400 {
            let v = c.value(k as f64 * 0.01);
            assert!(v >= prev - 1e-12, "not monotone at {k}");
            prev = v;
        }
    }

    #[test]
    fn extrapolation_holds_slope_and_never_crosses_zero_for_positive_curves() {
        // Falls steeply beyond +1: a polynomial would go negative; the curve must not.
        let c = Curve::polynomial(vec![1.0, 0.0, -0.9], (-1.0, 1.0)).positive();
        let (v_edge, s_edge) = c.eval(1.0);
        let (v, s) = c.eval(1.0 + 1e-9);
        assert!((v - v_edge).abs() < 1e-8 && (s - s_edge).abs() < 1e-6);
        for k in 1..100 {
            let v = c.value(1.0 + k as f64);
            assert!(v > 0.5 * v_edge - 1e-12, "crossed the floor at {k}: {v}");
        }
        // Rising side is linear with the held slope.
        let up = Curve::polynomial(vec![1.0, 0.0, 1.0], (-1.0, 1.0)).positive();
        assert!((up.value(3.0) - (2.0 + 2.0 * 2.0)).abs() < 1e-12);
    }

    #[test]
    fn even_part_is_symmetric_and_keeps_rest_value() {
        let c = Curve::polynomial(vec![2.0, 0.5, 3.0, -4.0], (-0.5, 0.8));
        let e = c.even_part();
        assert_eq!(e.range_m(), (-0.5, 0.5));
        for x in [0.1, 0.3, 0.45] {
            assert!((e.value(x) - e.value(-x)).abs() < 1e-14);
            assert!((e.value(x) - 0.5 * (c.value(x) + c.value(-x))).abs() < 1e-14);
        }
        let t = Curve::table(vec![-1.0, 0.0, 1.0, 2.0], vec![3.0, 1.0, 2.0, 5.0]).even_part();
        assert!((t.value(0.5) - t.value(-0.5)).abs() < 1e-12);
    }
}
