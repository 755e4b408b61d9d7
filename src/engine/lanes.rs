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
pub trait Lane:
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
    fn current_law(law: &CurrentLaw, i_a: f64) -> (f64, f64, f64) {
        law.eval(i_a)
    }
}

/// Two channels in lock step (lane 0, lane 1).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[repr(C, align(16))]
pub struct F64x2(pub [f64; 2]);

impl F64x2 {
    /// Lane 0 from `a`, lane 1 from `b`.
    #[inline(always)]
    pub fn new(a: f64, b: f64) -> F64x2 {
        F64x2([a, b])
    }

    #[inline(always)]
    fn map2(self, other: F64x2, f: impl Fn(f64, f64) -> f64) -> F64x2 {
        F64x2([f(self.0[0], other.0[0]), f(self.0[1], other.0[1])])
    }
}

macro_rules! lane_op {
    ($trait:ident, $method:ident, $op:tt) => {
        impl $trait for F64x2 {
            type Output = F64x2;
            #[inline(always)]
            fn $method(self, other: F64x2) -> F64x2 {
                self.map2(other, |a, b| a $op b)
            }
        }
    };
}
lane_op!(Add, add, +);
lane_op!(Sub, sub, -);
lane_op!(Mul, mul, *);
lane_op!(Div, div, /);

impl Neg for F64x2 {
    type Output = F64x2;
    #[inline(always)]
    fn neg(self) -> F64x2 {
        F64x2([-self.0[0], -self.0[1]])
    }
}

impl Lane for F64x2 {
    #[inline(always)]
    fn splat(v: f64) -> F64x2 {
        F64x2([v, v])
    }
    #[inline(always)]
    fn mul_add<const FUSED: bool>(a: F64x2, b: F64x2, c: F64x2) -> F64x2 {
        F64x2([
            mul_add::<FUSED>(a.0[0], b.0[0], c.0[0]),
            mul_add::<FUSED>(a.0[1], b.0[1], c.0[1]),
        ])
    }
    #[inline(always)]
    fn max(self, other: F64x2) -> F64x2 {
        self.map2(other, f64::max)
    }
    #[inline(always)]
    fn curves<const C: usize, const FUSED: bool>(
        lut: &Lut<C>,
        x_m: F64x2,
    ) -> ([F64x2; C], [F64x2; C]) {
        let (va, da) = lut.eval_with::<FUSED>(x_m.0[0]);
        let (vb, db) = lut.eval_with::<FUSED>(x_m.0[1]);
        (
            std::array::from_fn(|j| F64x2([va[j], vb[j]])),
            std::array::from_fn(|j| F64x2([da[j], db[j]])),
        )
    }
    #[inline(always)]
    fn current_law(law: &CurrentLaw, i_a: F64x2) -> (F64x2, F64x2, F64x2) {
        let (ga, dga, ba) = law.eval(i_a.0[0]);
        let (gb, dgb, bb) = law.eval(i_a.0[1]);
        (F64x2([ga, gb]), F64x2([dga, dgb]), F64x2([ba, bb]))
    }
}
