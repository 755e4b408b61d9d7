//! The CPU capability the fused build needs, as a type: a value of [`Avx2Fma`] exists only
//! after runtime detection found AVX2 and FMA on this CPU ([`Avx2Fma::detect`]), so code that
//! holds one may run the per-sample loop compiled for those instructions.
//!
//! Everything generic over `const FUSED: bool` (the state equations, RK4, the filter kernels,
//! the curve tables, the lanes) is private to the crate, and its only `FUSED = true`
//! instantiations sit inside functions compiled with `#[target_feature(enable = "avx2,fma")]`,
//! which the processor calls only through an [`Avx2Fma`] it holds. Safe code outside the crate
//! therefore cannot execute an FMA instruction on a CPU without it.
//!
//! Neither the token nor the fused kernels can be reached from outside:
//!
//! ```compile_fail
//! // The field is private: no capability without detection.
//! let forged = voicecoil::engine::cpu::Avx2Fma { _detected: () };
//! ```
//!
//! ```compile_fail
//! // The lane arithmetic (whose fused multiply-add is an FMA instruction) is crate-private.
//! use voicecoil::engine::lanes::Lane;
//! ```
//!
//! ```compile_fail
//! // So is RK4 over lanes with the `FUSED` switch.
//! let _ = voicecoil::engine::integrator::rk4_lanes::<f64, true>;
//! ```
//!
//! Real-time contract: the value is `Copy` and zero-sized; detection runs once, when a
//! processor is built (not on the audio thread's hot path).

/// Proof that this CPU supports AVX2 and FMA (x86-64 only). Obtainable only from
/// [`Avx2Fma::detect`]: the private field keeps safe code from constructing one.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Avx2Fma {
    _detected: (),
}

impl Avx2Fma {
    /// `Some` when the running CPU supports AVX2 and FMA; `None` on other CPUs and off
    /// x86-64.
    pub(crate) fn detect() -> Option<Avx2Fma> {
        #[cfg(target_arch = "x86_64")]
        {
            let found = std::arch::is_x86_feature_detected!("avx2")
                && std::arch::is_x86_feature_detected!("fma");
            found.then_some(Avx2Fma { _detected: () })
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            None
        }
    }
}
