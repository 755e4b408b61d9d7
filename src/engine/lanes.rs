//! Lanes: the state equations and RK4 written once for a number type that is either one
//! channel ([`f64`]) or two channels side by side ([`F64x2`], one SIMD register on x86-64),
//! so that a stereo pair of speakers with the same model and controls steps in one pass
//! ([`super::processor::process_pair`]).
//!
//! Every [`F64x2`] operation is the [`f64`] operation on each lane, in the same order, so a
//! lane's result is bit for bit the one-channel result (tested in `processor`). Only the curve
//! tables and the current law are read lane by lane.
//!
//! Real-time contract: pure arithmetic; never allocates or panics.

use super::arith::mul_add;
use super::lut::{CurrentLaw, Lut};
use std::ops::{Add, Div, Mul, Neg, Sub};

/// A number type the state equations run on: one channel or several in lock step.
pub(crate) trait Lane:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
{
    /// Every lane `v`.
    fn splat(v: f64) -> Self;
    /// `a·b + c` per lane, fused when `FUSED` (see [`mul_add`]).
    fn mul_add<const FUSED: bool>(a: Self, b: Self, c: Self) -> Self;
    /// [`f64::max`] per lane.
    fn max(self, other: Self) -> Self;
    /// Values and slopes of every curve of `lut` at each lane's `x_m` ([`Lut::eval_with`]).
    fn curves<const C: usize, const FUSED: bool>(lut: &Lut<C>, x_m: Self)
        -> ([Self; C], [Self; C]);
    /// The current law at each lane's `i_a` ([`CurrentLaw::eval`]).
    fn current_law(law: &CurrentLaw, i_a: Self) -> (Self, Self, Self);
    /// `Σ_c columns[c][r]·x[c]` for the rows `r < R` (`R ≤ W`, a multiple of 4), the
    /// columns summed in order, each term multiply-added ([`mul_add`]): a matrix stored by
    /// column times a vector (`columns` and `x` of one length).
    #[inline(always)]
    fn columns_times<const FUSED: bool, const R: usize, const W: usize>(
        columns: &[[f64; W]],
        x: &[Self],
    ) -> [Self; R] {
        let mut acc = [Self::splat(0.0); R];
        for (column, &v) in columns.iter().zip(x) {
            for r in 0..R {
                acc[r] = Self::mul_add::<FUSED>(Self::splat(column[r]), v, acc[r]);
            }
        }
        acc
    }
}

impl Lane for f64 {
    #[inline(always)]
    fn splat(v: f64) -> f64 {
        v
    }
    #[inline(always)]
    fn mul_add<const FUSED: bool>(a: f64, b: f64, c: f64) -> f64 {
        mul_add::<FUSED>(a, b, c)
    }
    #[inline(always)]
    fn max(self, other: f64) -> f64 {
        f64::max(self, other)
    }
    #[inline(always)]
    fn curves<const C: usize, const FUSED: bool>(lut: &Lut<C>, x_m: f64) -> ([f64; C], [f64; C]) {
        lut.eval_with::<FUSED>(x_m)
    }
    #[inline(always)]
    fn columns_times<const FUSED: bool, const R: usize, const W: usize>(
        columns: &[[f64; W]],
        x: &[f64],
    ) -> [f64; R] {
        #[cfg(target_arch = "x86_64")]
        if FUSED {
            return avx2::columns_times::<R, W>(columns, x);
        }
        let mut acc = [0.0; R];
        for (column, &v) in columns.iter().zip(x) {
            for r in 0..R {
                acc[r] = mul_add::<FUSED>(column[r], v, acc[r]);
            }
        }
        acc
    }
    #[inline(always)]
    fn current_law(law: &CurrentLaw, i_a: f64) -> (f64, f64, f64) {
        law.eval(i_a)
    }
}

/// Two channels in lock step (lane 0, lane 1): one SSE2 register on x86-64 (so the pair
/// stays packed through the whole step), two `f64` elsewhere.
#[derive(Clone, Copy, Debug)]
#[repr(transparent)]
pub(crate) struct F64x2(imp::Raw);

impl F64x2 {
    /// Lane 0 from `a`, lane 1 from `b`.
    #[inline(always)]
    pub(crate) fn new(a: f64, b: f64) -> F64x2 {
        F64x2(imp::new(a, b))
    }

    /// Both lanes.
    #[inline(always)]
    pub(crate) fn to_array(self) -> [f64; 2] {
        imp::to_array(self.0)
    }

    /// Lane `lane` (0 or 1; any other value reads lane 1).
    #[inline(always)]
    pub(crate) fn lane(self, lane: usize) -> f64 {
        self.to_array()[lane.min(1)]
    }
}

impl PartialEq for F64x2 {
    fn eq(&self, other: &F64x2) -> bool {
        self.to_array() == other.to_array()
    }
}

/// `impl $trait for F64x2` by the lane-wise `imp::$method`.
macro_rules! lane_op {
    ($($trait:ident $method:ident),*) => {$(
        impl $trait for F64x2 {
            type Output = F64x2;
            #[inline(always)]
            fn $method(self, other: F64x2) -> F64x2 {
                F64x2(imp::$method(self.0, other.0))
            }
        }
    )*};
}
lane_op!(Add add, Sub sub, Mul mul, Div div);

impl Neg for F64x2 {
    type Output = F64x2;
    #[inline(always)]
    fn neg(self) -> F64x2 {
        F64x2(imp::neg(self.0))
    }
}

impl Lane for F64x2 {
    #[inline(always)]
    fn splat(v: f64) -> F64x2 {
        F64x2(imp::splat(v))
    }
    #[inline(always)]
    fn mul_add<const FUSED: bool>(a: F64x2, b: F64x2, c: F64x2) -> F64x2 {
        if FUSED {
            F64x2(imp::fused_mul_add(a.0, b.0, c.0))
        } else {
            a * b + c
        }
    }
    #[inline(always)]
    fn max(self, other: F64x2) -> F64x2 {
        F64x2(imp::max(self.0, other.0))
    }
    #[inline(always)]
    fn curves<const C: usize, const FUSED: bool>(
        lut: &Lut<C>,
        x_m: F64x2,
    ) -> ([F64x2; C], [F64x2; C]) {
        let [xa, xb] = x_m.to_array();
        let (va, da) = lut.eval_with::<FUSED>(xa);
        let (vb, db) = lut.eval_with::<FUSED>(xb);
        (
            std::array::from_fn(|j| F64x2::new(va[j], vb[j])),
            std::array::from_fn(|j| F64x2::new(da[j], db[j])),
        )
    }
    #[inline(always)]
    fn current_law(law: &CurrentLaw, i_a: F64x2) -> (F64x2, F64x2, F64x2) {
        let [ia, ib] = i_a.to_array();
        let (ga, dga, ba) = law.eval(ia);
        let (gb, dgb, bb) = law.eval(ib);
        (F64x2::new(ga, gb), F64x2::new(dga, dgb), F64x2::new(ba, bb))
    }
}

/// SSE2 (part of every x86-64 CPU): each operation is the IEEE operation per lane, as the
/// scalar one.
#[cfg(target_arch = "x86_64")]
mod imp {
    use std::arch::x86_64::*;

    pub(crate) type Raw = __m128d;

    #[inline(always)]
    pub(crate) fn new(a: f64, b: f64) -> Raw {
        // SAFETY: SSE2 is part of every x86-64 CPU.
        unsafe { _mm_set_pd(b, a) }
    }
    #[inline(always)]
    pub(crate) fn splat(v: f64) -> Raw {
        // SAFETY: SSE2 is part of every x86-64 CPU.
        unsafe { _mm_set1_pd(v) }
    }
    #[inline(always)]
    pub(crate) fn to_array(v: Raw) -> [f64; 2] {
        // SAFETY: SSE2 is part of every x86-64 CPU.
        unsafe { [_mm_cvtsd_f64(v), _mm_cvtsd_f64(_mm_unpackhi_pd(v, v))] }
    }
    #[inline(always)]
    pub(crate) fn add(a: Raw, b: Raw) -> Raw {
        // SAFETY: SSE2 is part of every x86-64 CPU.
        unsafe { _mm_add_pd(a, b) }
    }
    #[inline(always)]
    pub(crate) fn sub(a: Raw, b: Raw) -> Raw {
        // SAFETY: SSE2 is part of every x86-64 CPU.
        unsafe { _mm_sub_pd(a, b) }
    }
    #[inline(always)]
    pub(crate) fn mul(a: Raw, b: Raw) -> Raw {
        // SAFETY: SSE2 is part of every x86-64 CPU.
        unsafe { _mm_mul_pd(a, b) }
    }
    #[inline(always)]
    pub(crate) fn div(a: Raw, b: Raw) -> Raw {
        // SAFETY: SSE2 is part of every x86-64 CPU.
        unsafe { _mm_div_pd(a, b) }
    }
    /// Flips the sign bit, as scalar negation does.
    #[inline(always)]
    pub(crate) fn neg(a: Raw) -> Raw {
        // SAFETY: SSE2 is part of every x86-64 CPU.
        unsafe { _mm_xor_pd(a, _mm_set1_pd(-0.0)) }
    }
    /// [`f64::max`] per lane: a NaN lane of `a` gives `b`'s (`maxpd` returns its second
    /// operand when either is NaN), and a NaN lane of `b` gives `a`'s (the mask).
    #[inline(always)]
    pub(crate) fn max(a: Raw, b: Raw) -> Raw {
        // SAFETY: SSE2 is part of every x86-64 CPU.
        unsafe {
            let m = _mm_max_pd(a, b);
            let b_nan = _mm_cmpunord_pd(b, b);
            _mm_or_pd(_mm_and_pd(b_nan, a), _mm_andnot_pd(b_nan, m))
        }
    }
    /// `a·b + c` with one rounding.
    #[inline(always)]
    pub(crate) fn fused_mul_add(a: Raw, b: Raw, c: Raw) -> Raw {
        // SAFETY: only reached with `FUSED`, which is crate-private and set only inside
        // functions compiled for AVX2 + FMA that the processor calls through the
        // `cpu::Avx2Fma` it holds, i.e. on CPUs that have them.
        unsafe { _mm_fmadd_pd(a, b, c) }
    }
}

/// Two `f64` per value where there is no x86-64 SIMD.
#[cfg(not(target_arch = "x86_64"))]
mod imp {
    pub(crate) type Raw = [f64; 2];

    #[inline(always)]
    pub(crate) fn new(a: f64, b: f64) -> Raw {
        [a, b]
    }
    #[inline(always)]
    pub(crate) fn splat(v: f64) -> Raw {
        [v, v]
    }
    #[inline(always)]
    pub(crate) fn to_array(v: Raw) -> [f64; 2] {
        v
    }
    #[inline(always)]
    pub(crate) fn add(a: Raw, b: Raw) -> Raw {
        [a[0] + b[0], a[1] + b[1]]
    }
    #[inline(always)]
    pub(crate) fn sub(a: Raw, b: Raw) -> Raw {
        [a[0] - b[0], a[1] - b[1]]
    }
    #[inline(always)]
    pub(crate) fn mul(a: Raw, b: Raw) -> Raw {
        [a[0] * b[0], a[1] * b[1]]
    }
    #[inline(always)]
    pub(crate) fn div(a: Raw, b: Raw) -> Raw {
        [a[0] / b[0], a[1] / b[1]]
    }
    #[inline(always)]
    pub(crate) fn neg(a: Raw) -> Raw {
        [-a[0], -a[1]]
    }
    #[inline(always)]
    pub(crate) fn max(a: Raw, b: Raw) -> Raw {
        [a[0].max(b[0]), a[1].max(b[1])]
    }
    #[inline(always)]
    pub(crate) fn fused_mul_add(a: Raw, b: Raw, c: Raw) -> Raw {
        [a[0].mul_add(b[0], c[0]), a[1].mul_add(b[1], c[1])]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The AVX2 column sums are the generic fused loop written out: the same bits, for every
    /// size the linear step uses (a load off by a row, or the columns summed in another
    /// order, would differ).
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn avx2_column_sums_equal_the_fused_loop_bit_for_bit() {
        if !(is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma")) {
            return; // nothing to compare on this CPU
        }
        #[target_feature(enable = "avx2,fma")]
        fn compare<const R: usize>(columns: usize) {
            let value = |k: usize| ((k * 7919 % 1000) as f64 - 499.5) * 1.37e-3;
            let m: Vec<[f64; 20]> = (0..columns)
                .map(|c| std::array::from_fn(|r| value(20 * c + r)))
                .collect();
            let x: Vec<f64> = (0..columns).map(|c| value(977 * c + 13)).collect();
            let got = <f64 as Lane>::columns_times::<true, R, 20>(&m, &x);
            let mut want = [0.0f64; R];
            for (column, v) in m.iter().zip(&x) {
                for r in 0..R {
                    want[r] = column[r].mul_add(*v, want[r]);
                }
            }
            assert_eq!(
                got.map(f64::to_bits),
                want.map(f64::to_bits),
                "{R} × {columns}"
            );
            assert!(got.iter().all(|v| *v != 0.0));
        }
        // SAFETY: AVX2 and FMA were detected above.
        unsafe {
            compare::<12>(7);
            compare::<16>(10);
            compare::<20>(13);
        }
    }

    /// Each packed operation is the scalar one per lane, NaN and infinities included (a
    /// `maxpd` with the operands swapped, or a negation by subtraction, would differ).
    #[test]
    fn packed_operations_equal_the_scalar_ones_lane_by_lane() {
        let values = [
            0.0,
            -0.0,
            1.5,
            -2.25,
            1e300,
            f64::INFINITY,
            -f64::INFINITY,
            f64::NAN,
        ];
        let same = |x: f64, y: f64| x.to_bits() == y.to_bits() || (x.is_nan() && y.is_nan());
        for &a in &values {
            for &b in &values {
                for &c in &values {
                    let (pa, pb, pc) = (F64x2::new(a, b), F64x2::new(b, c), F64x2::new(c, a));
                    let lanes = |v: F64x2| v.to_array();
                    let checks: [(F64x2, [f64; 2]); 6] = [
                        (pa + pb, [a + b, b + c]),
                        (pa - pb, [a - b, b - c]),
                        (pa * pb, [a * b, b * c]),
                        (pa / pb, [a / b, b / c]),
                        (-pa, [-a, -b]),
                        (F64x2::mul_add::<false>(pa, pb, pc), [a * b + c, b * c + a]),
                    ];
                    for (got, want) in checks {
                        let got = lanes(got);
                        assert!(
                            same(got[0], want[0]) && same(got[1], want[1]),
                            "{a} {b} {c}"
                        );
                    }
                    if !(a == 0.0 && b == 0.0) {
                        // (max of +0 and −0 is either sign, for f64::max too)
                        let got = lanes(pa.max(pb));
                        assert!(same(got[0], a.max(b)), "max({a}, {b}) = {}", got[0]);
                    }
                    if !(b == 0.0 && c == 0.0) {
                        let got = lanes(pa.max(pb));
                        assert!(same(got[1], b.max(c)), "max({b}, {c}) = {}", got[1]);
                    }
                }
            }
        }
    }
}

/// [`Lane::columns_times`] of [`f64`] in AVX2 + FMA for the fused build: four rows per
/// register, the same multiply-adds in the same order as the generic loop (LLVM vectorised
/// that loop for some sizes and not others).
#[cfg(target_arch = "x86_64")]
mod avx2 {
    use std::arch::x86_64::*;

    #[inline(always)]
    pub(super) fn columns_times<const R: usize, const W: usize>(
        columns: &[[f64; W]],
        x: &[f64],
    ) -> [f64; R] {
        const { assert!(R % 4 == 0 && R <= W) };
        let mut out = [0.0; R];
        let n = columns.len().min(x.len());
        // SAFETY: reached only with the crate-private `FUSED`, i.e. in code compiled for
        // AVX2 + FMA that runs through a detected `cpu::Avx2Fma`; every load reads
        // columns[c][4q..4q + 4] with 4q + 4 ≤ R ≤ W, every store out[4q..4q + 4].
        unsafe {
            for q in 0..R / 4 {
                let mut acc = _mm256_setzero_pd();
                for c in 0..n {
                    let column = _mm256_loadu_pd(columns[c].as_ptr().add(4 * q));
                    acc = _mm256_fmadd_pd(column, _mm256_set1_pd(x[c]), acc);
                }
                _mm256_storeu_pd(out.as_mut_ptr().add(4 * q), acc);
            }
        }
        out
    }
}
