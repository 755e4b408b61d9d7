//! The variable delay of the radiated pressure (paper eq. 4; model.md "Far-field sound
//! pressure"): `p(t) = ρ/(2π·r) · q̇(t − D0 + s·x(t)/c)`, with `D0` a constant delay (the path
//! `r/c` when the propagation delay is kept, else a small guard) and `x` taken at the reception
//! instant. A ring buffer of `q̇` at the internal rate is read at a fractional position by
//! 4-point Lagrange interpolation.
//!
//! Real-time contract: `push`/`read` never allocate or panic (positions are clamped).

/// Delay line for `q̇` (m³/s²) at the internal rate.
#[derive(Clone, Debug)]
pub struct DelayLine {
    buf: Vec<f64>,
    mask: usize,
    newest: usize,
}

impl DelayLine {
    /// A line able to delay by at least `max_delay_samples`. Allocates.
    pub fn new(max_delay_samples: usize) -> DelayLine {
        let size = (max_delay_samples + 8).next_power_of_two();
        DelayLine {
            buf: vec![0.0; size],
            mask: size - 1,
            newest: 0,
        }
    }

    /// Largest delay (samples) that [`DelayLine::read`] honours.
    pub fn max_delay(&self) -> f64 {
        (self.buf.len() - 4) as f64
    }

    /// Clears the line.
    pub fn reset(&mut self) {
        self.buf.iter_mut().for_each(|v| *v = 0.0);
        self.newest = 0;
    }

    /// Appends the newest sample.
    #[inline(always)]
    pub fn push(&mut self, v: f64) {
        self.newest = (self.newest + 1) & self.mask;
        self.buf[self.newest] = v;
    }

    /// The signal `delay` samples before the newest one (clamped to `[1, max_delay]`).
    #[inline(always)]
    pub fn read(&self, delay: f64) -> f64 {
        let d = if delay.is_finite() {
            delay.clamp(1.0, self.max_delay())
        } else {
            1.0
        };
        // SAFETY: 1 ≤ d ≤ max_delay (finite, far inside i32), so truncation is the floor.
        let k = unsafe { d.to_int_unchecked::<i32>() } as usize;
        let f = d - k as f64;
        let at = |n: usize| self.buf[(self.newest + self.buf.len() - n) & self.mask];
        // Samples at delays k−1, k, k+1, k+2 ↔ positions −1, 0, 1, 2; evaluate at f.
        let (ym1, y0, y1, y2) = (at(k - 1), at(k), at(k + 1), at(k + 2));
        let c_m1 = -f * (f - 1.0) * (f - 2.0) * (1.0 / 6.0);
        let c_0 = (f + 1.0) * (f - 1.0) * (f - 2.0) * 0.5;
        let c_1 = -(f + 1.0) * f * (f - 2.0) * 0.5;
        let c_2 = (f + 1.0) * f * (f - 1.0) * (1.0 / 6.0);
        c_m1 * ym1 + c_0 * y0 + c_1 * y1 + c_2 * y2
    }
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
