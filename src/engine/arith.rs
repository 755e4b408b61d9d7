//! Multiply-add with the rounding chosen at compile time.
//!
//! The per-sample loop is compiled twice ([`super::processor::Processor::process`] picks one
//! per block): `FUSED = true` inside a function built for AVX2 + FMA, where `a·b + c` is one
//! instruction with one rounding; `FUSED = false` everywhere else (two roundings, no library
//! call). The two builds therefore agree to rounding, not bit for bit.
//!
//! Real-time contract: pure arithmetic; never allocates or panics.

/// `a·b + c`, fused when `FUSED` (callers set it only in code compiled with the `fma` target
/// feature, where it lowers to one instruction; elsewhere it would be a slow library call).
#[inline(always)]
pub(crate) fn mul_add<const FUSED: bool>(a: f64, b: f64, c: f64) -> f64 {
    if FUSED {
        a.mul_add(b, c)
    } else {
        a * b + c
    }
}
