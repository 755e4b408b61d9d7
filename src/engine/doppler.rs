//! The variable delay of the radiated pressure (paper eq. 4; model.md "Far-field sound
//! pressure"): `p(t) = ρ/(2π·r) · q̇(t − D0 + s·x(t)/c)`, with `D0` a constant delay (the path
//! `r/c` when the propagation delay is kept, else a small guard) and `x` taken at the reception
//! instant. A ring buffer of `q̇` at the internal rate is read at a fractional position by
//! 4-point Lagrange interpolation.
//!
//! [`Radiation`] is that equation; [`DelayLine`] its memory.
//!
//! Real-time contract: `push`/`read`/`pressure` never allocate or panic (positions are
//! clamped).

use crate::model::{AIR_DENSITY_KG_M3, SPEED_OF_SOUND_M_S};

/// Displacement (m) up to which the Doppler delay is honoured without the propagation delay;
/// it sets the pressure path's small extra latency.
pub(crate) const DOPPLER_GUARD_M: f64 = 0.03;

/// The far-field pressure of paper eq. 4 at the internal rate: `q̇` through the constant
/// delay `D0` shortened by the cone's excursion, `p = ρ/(2π·r) · q̇(t − D0 + s·x/c)`.
#[derive(Clone, Debug)]
pub(crate) struct Radiation {
    line: DelayLine,
    /// Constant delay D0 (internal samples).
    base_delay: f64,
    /// The read at D0, what the pressure is without Doppler (its weights computed once).
    rest_taps: Taps,
    /// M·fs/c: internal samples of delay per metre of displacement.
    samples_per_m: f64,
    /// ρ/(2π·r) (Pa per m³/s²).
    pressure_gain: f64,
}

impl Radiation {
    /// The pressure at `mic_distance_m` (r, m) for a constant delay of `base_delay`
    /// internal samples at `internal_hz`; excursions up to [`DOPPLER_GUARD_M`] are honoured.
    /// Allocates.
    pub(crate) fn new(base_delay: f64, internal_hz: f64, mic_distance_m: f64) -> Radiation {
        let samples_per_m = internal_hz / SPEED_OF_SOUND_M_S;
        let guard = DOPPLER_GUARD_M * samples_per_m;
        let line = DelayLine::new((base_delay + guard).ceil() as usize + 4);
        Radiation {
            rest_taps: line.taps(base_delay),
            line,
            base_delay,
            samples_per_m,
            pressure_gain: AIR_DENSITY_KG_M3 / (2.0 * std::f64::consts::PI * mic_distance_m),
        }
    }

    /// Pushes this step's `q̇` (m³/s²) and returns the pressure (Pa) heard now, the cone at
    /// `x_m` with the Doppler effect at `strength` (0 = a fixed delay). Never allocates.
    #[inline(always)]
    pub(crate) fn pressure(&mut self, q_dot: f64, x_m: f64, strength: f64) -> f64 {
        self.line.push(q_dot);
        if strength == 0.0 {
            return self.pressure_gain * self.line.read_at(self.rest_taps);
        }
        let x_doppler = (strength * x_m).clamp(-DOPPLER_GUARD_M, DOPPLER_GUARD_M);
        let delay = self.base_delay - x_doppler * self.samples_per_m;
        self.pressure_gain * self.line.read(delay)
    }

    /// Clears the memory of `q̇`. Never allocates.
    pub(crate) fn reset(&mut self) {
        self.line.reset();
    }

    /// Largest delay (internal samples) the line holds.
    #[cfg(test)]
    pub(crate) fn max_delay(&self) -> f64 {
        self.line.max_delay()
    }
}

/// Delay line for `q̇` (m³/s²) at the internal rate.
#[derive(Clone, Debug)]
pub(crate) struct DelayLine {
    buf: Vec<f64>,
    mask: usize,
    newest: usize,
}

impl DelayLine {
    /// A line able to delay by at least `max_delay_samples`. Allocates.
    pub(crate) fn new(max_delay_samples: usize) -> DelayLine {
        let size = (max_delay_samples + 8).next_power_of_two();
        DelayLine {
            buf: vec![0.0; size],
            mask: size - 1,
            newest: 0,
        }
    }

    /// Largest delay (samples) that [`DelayLine::read`] honours.
    pub(crate) fn max_delay(&self) -> f64 {
        (self.buf.len() - 4) as f64
    }

    /// Clears the line.
    pub(crate) fn reset(&mut self) {
        self.buf.iter_mut().for_each(|v| *v = 0.0);
        self.newest = 0;
    }

    /// Appends the newest sample.
    #[inline(always)]
    pub(crate) fn push(&mut self, v: f64) {
        self.newest = (self.newest + 1) & self.mask;
        self.buf[self.newest] = v;
    }

    /// The signal `delay` samples before the newest one (clamped to `[1, max_delay]`).
    #[inline(always)]
    pub(crate) fn read(&self, delay: f64) -> f64 {
        self.read_at(self.taps(delay))
    }

    /// The whole delay (samples) and the four interpolation weights of a read at `delay`
    /// ([`DelayLine::read`]).
    #[inline(always)]
    pub(crate) fn taps(&self, delay: f64) -> Taps {
        let d = if delay.is_finite() {
            delay.clamp(1.0, self.max_delay())
        } else {
            1.0
        };
        // SAFETY: 1 ≤ d ≤ max_delay (finite, far inside i32), so truncation is the floor.
        let k = unsafe { d.to_int_unchecked::<i32>() } as usize;
        let f = d - k as f64;
        let c_m1 = -f * (f - 1.0) * (f - 2.0) * (1.0 / 6.0);
        let c_0 = (f + 1.0) * (f - 1.0) * (f - 2.0) * 0.5;
        let c_1 = -(f + 1.0) * f * (f - 2.0) * 0.5;
        let c_2 = (f + 1.0) * f * (f - 1.0) * (1.0 / 6.0);
        Taps {
            whole: k,
            weights: [c_m1, c_0, c_1, c_2],
        }
    }

    /// The read of [`DelayLine::taps`]: samples at delays k−1, k, k+1, k+2 ↔ positions −1, 0,
    /// 1, 2, weighted.
    #[inline(always)]
    pub(crate) fn read_at(&self, taps: Taps) -> f64 {
        let k = taps.whole;
        let at = |n: usize| self.buf[(self.newest + self.buf.len() - n) & self.mask];
        let (ym1, y0, y1, y2) = (at(k - 1), at(k), at(k + 1), at(k + 2));
        let [c_m1, c_0, c_1, c_2] = taps.weights;
        c_m1 * ym1 + c_0 * y0 + c_1 * y1 + c_2 * y2
    }
}

/// A read position of a [`DelayLine`]: the whole delay `k` (1 ≤ k ≤ the line's maximum) and
/// the Lagrange weights of the samples at delays k−1 … k+2.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Taps {
    whole: usize,
    weights: [f64; 4],
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fractional_delay_of_a_slow_sine_is_accurate() {
        let mut line = DelayLine::new(64);
        let w = 2.0 * std::f64::consts::PI * 0.01;
        for n in 0..200 {
            line.push((w * n as f64).sin());
        }
        for d in [1.0, 2.3, 7.75, 30.5] {
            let want = (w * (199.0 - d)).sin();
            assert!((line.read(d) - want).abs() < 1e-6, "delay {d}");
        }
    }
}
