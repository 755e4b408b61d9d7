//! When the model cannot be integrated: refusing it up front, and giving up on it offline.
//!
//! The processor's guard resets a non-finite or absurd state (|x| ≥ 0.5 m, |i| ≥ 10 kA,
//! |ΔT| ≥ 10 kK) to rest and counts it ([`crate::engine::Meters::divergence_count`]). In real
//! time that is the right reaction: the stream goes on and recovers when the drive falls.
//! Offline a reset means that the output is no longer a solution of the model, so:
//!
//! - [`check_integrable`] refuses, when a processor is built, a model whose fastest mode RK4
//!   cannot follow even at the largest oversampling factor, naming the parameter behind it;
//! - a processor with a divergence limit ([`crate::engine::Processor::set_divergence_limit`])
//!   stops integrating after that many resets and outputs rest, so that a model that diverges
//!   at every internal step costs bounded time instead of a reset (and a filter clear) per
//!   step;
//! - [`crate::engine::render_checked`] stops at the first block with a reset and returns
//!   [`crate::engine::EngineError::Diverged`] with a [`Divergence`] saying when.

use super::processor::Frame;
use super::stability::MAX_H_RHO;
use crate::model::{Enclosure, Invalid, Speaker, SPEED_OF_SOUND_M_S};

/// Largest oversampling factor the engine uses (see [`super::stability::required_factor`]).
pub(crate) const MAX_FACTOR: u32 = 256;

/// Resets after which an offline render gives up ([`crate::engine::render_checked`]).
pub const OFFLINE_RESET_LIMIT: u32 = 8;

/// Where and how badly an offline render diverged.
#[derive(Clone, Debug, PartialEq)]
pub struct Divergence {
    /// Resets of the state to rest before the render gave up.
    pub resets: u32,
    /// The first reset lies in this interval of the drive's time axis (s).
    pub from_s: f64,
    /// End of that interval (s).
    pub to_s: f64,
}

impl std::fmt::Display for Divergence {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "the model diverged between t = {:.4} s and {:.4} s of the drive: the state became \
             non-finite or absurd (|x| ≥ 0.5 m, |i| ≥ 10 kA or ΔT ≥ 10 kK) and was reset to \
             rest {} time(s), so the output after it is not a solution of the model; the drive \
             level or a preset parameter is beyond what the model can integrate",
            self.from_s, self.to_s, self.resets
        )
    }
}

/// The processor's give-up state: a limit on resets and whether it was reached.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct GiveUp {
    limit: u32,
    /// The limit was reached: the processor outputs rest until [`GiveUp::resume`].
    pub(crate) halted: bool,
}

impl GiveUp {
    /// No limit (real time): reset as often as needed.
    pub(crate) fn never() -> GiveUp {
        GiveUp {
            limit: u32::MAX,
            halted: false,
        }
    }

    /// Sets the limit (`None`: none).
    pub(crate) fn set_limit(&mut self, resets: Option<u32>) {
        self.limit = resets.unwrap_or(u32::MAX);
    }

    /// Called after each reset with the total reset count; returns whether the filters are to
    /// be cleared too (not once halted: clearing costs the Doppler line's length per reset).
    #[cold]
    #[inline(never)]
    pub(crate) fn after_reset(&mut self, count: u32) -> bool {
        if count >= self.limit {
            self.halted = true;
        }
        !self.halted
    }

    /// Integrates again (after a reset of the processor).
    pub(crate) fn resume(&mut self) {
        self.halted = false;
    }
}

/// Fills the output of a halted processor: rest (zeros). Never allocates.
pub(crate) fn silence(input_len: usize, out: &mut [Frame]) {
    let n = input_len.min(out.len());
    out[..n].iter_mut().for_each(|f| *f = Frame::default());
}

/// Refuses a model that RK4 cannot integrate stably at `sample_rate_hz` even with
/// [`MAX_FACTOR`] times oversampling: the fastest of its simple at-rest rates
/// ([`fastest_parameter`], 1/s) must satisfy `rate / (MAX_FACTOR · fs) ≤ MAX_H_RHO`. The
/// at-rest rates, not the engine's worst case over the curves' range
/// ([`super::stability::max_eigenvalue_per_s`]): that one may exceed the limit at currents
/// and displacements a signal never reaches (a steep L(i) at ±10 A), where the guard is the
/// right answer. The error names the parameter.
pub(crate) fn check_integrable(speaker: &Speaker, sample_rate_hz: f64) -> Result<(), Invalid> {
    let limit_per_s = MAX_H_RHO * f64::from(MAX_FACTOR) * sample_rate_hz;
    let (field, rate) = fastest_parameter(speaker);
    if rate <= limit_per_s {
        return Ok(());
    }
    Err(Invalid {
        field: field.to_string(),
        reason: format!(
            "the model cannot be integrated: this parameter gives a mode of {rate:.3e} /s, \
             beyond what RK4 follows at {MAX_FACTOR} × {sample_rate_hz} Hz \
             ({limit_per_s:.3e} /s)"
        ),
    })
}

/// The parameter with the fastest own mode (1/s), by the simple rates of each part of the
/// model at rest: electrical `(Re·(1 + α·100 K) + R2)/Le` (the coil 100 K hot) and `R2/L2`,
/// mechanical `√(Kms/Mms)` and `Rms/Mms`, thermal `1/(R_TV·C_TV)` and `1/(R_TM·C_TM)`, creep
/// `K/R`, the box air spring `√(Sd²ρc²/(V·Mms))`. A NaN rate ranks first.
pub(crate) fn fastest_parameter(s: &Speaker) -> (&'static str, f64) {
    let le = s.le.rest();
    let t = &s.thermal;
    let mut rates: Vec<(&'static str, f64)> = vec![
        (
            "mms",
            (s.kms.rest() / s.mms_kg)
                .sqrt()
                .max(s.rms_kg_per_s / s.mms_kg),
        ),
        ("thermal.c_tv", 1.0 / (t.r_tv_k_per_w * t.c_tv_j_per_k)),
        ("thermal.c_tm", 1.0 / (t.r_tm_k_per_w * t.c_tm_j_per_k)),
    ];
    // Re, α and Le share one rate: name Le when it is tiny (< 1 µH), α when the hot coil
    // has over ten times Re, else Re.
    let hot = 1.0 + t.alpha_per_k * 100.0;
    let electrical = (s.re_ohm * hot + s.r2.rest()) / le;
    let culprit = if le < 1e-6 {
        "le"
    } else if hot > 10.0 {
        "thermal.alpha"
    } else {
        "re"
    };
    rates.push((culprit, electrical));
    if s.has_l2r2() {
        rates.push(("l2", s.r2.rest() / s.l2.rest()));
    }
    if let Some(c) = &s.creep {
        for e in &c.elements {
            rates.push(("creep.r", e.k_n_per_m / e.r_kg_per_s));
        }
    }
    let chamber_rate = |v: f64| {
        let rho_c2 = crate::model::AIR_DENSITY_KG_M3 * SPEED_OF_SOUND_M_S * SPEED_OF_SOUND_M_S;
        (s.sd_m2 * s.sd_m2 * rho_c2 / (v * s.mms_kg)).sqrt()
    };
    match &s.enclosure {
        Enclosure::InfiniteBaffle => {}
        Enclosure::Sealed(c) | Enclosure::Vented(c, _) => {
            rates.push(("enclosure.box.volume", chamber_rate(c.volume_m3)))
        }
        Enclosure::Bandpass { rear, front, .. } => {
            rates.push(("enclosure.rear.volume", chamber_rate(rear.volume_m3)));
            rates.push(("enclosure.front.volume", chamber_rate(front.volume_m3)));
        }
    }
    rates
        .into_iter()
        .map(|(f, r)| (f, if r.is_nan() { f64::INFINITY } else { r }))
        .fold(("re", 0.0), |best, r| if r.1 > best.1 { r } else { best })
}
