//! `(sin ωn, cos ωn)` for n = 0, 1, 2, …: a rotating phasor, one complex product per sample
//! instead of a sine and a cosine, re-anchored on the exact value every [`PHASOR_ANCHOR`]
//! samples (so its rounding, ~1e-16 per rotation, stays ≤ 1e-12: far below the f32 of a drive
//! and the dB of a distortion component). The tones of [`super::Samples`] and the one-bin DFTs
//! of `compare` take their sines from it.

/// Samples between exact re-anchorings of [`Rotation`].
const PHASOR_ANCHOR: usize = 1024;

/// The phasor `e^{iωn}` (see the module docs).
#[derive(Clone, Debug)]
pub(crate) struct Rotation {
    w: f64,
    step: (f64, f64),
    now: (f64, f64),
    n: usize,
}

impl Rotation {
    /// Starts at n = 0 with `w` radians per sample.
    pub(crate) fn new(w: f64) -> Self {
        Self {
            w,
            step: w.sin_cos(),
            now: (0.0, 1.0),
            n: 0,
        }
    }

    /// `(sin ωn, cos ωn)` of this sample; moves on to the next.
    #[inline]
    pub(crate) fn advance(&mut self) -> (f64, f64) {
        if self.n % PHASOR_ANCHOR == 0 {
            self.now = (self.w * self.n as f64).sin_cos();
        }
        let out = self.now;
        let ((sin, cos), (ds, dc)) = (self.now, self.step);
        self.now = (sin * dc + cos * ds, cos * dc - sin * ds);
        self.n += 1;
        out
    }
}

impl Rotation {
    /// Adds `amplitude · sin ωn` of the next `out.len()` samples to `out`.
    #[inline]
    pub(crate) fn add_sines(&mut self, amplitude: f64, out: &mut [f64]) {
        for o in out {
            *o += amplitude * self.advance().0;
        }
    }
}

impl Iterator for Rotation {
    type Item = (f64, f64);
    #[inline]
    fn next(&mut self) -> Option<(f64, f64)> {
        Some(self.advance())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn the_rotation_is_the_sine_and_cosine_to_1e12() {
        // 20 re-anchorings; a frequency with no short period. The direct sin(ω·n) has its own
        // rounding of ω·n (~n·ω·1e-16, 3e-13 at the end): 1e-12 holds both.
        let w = 2.0 * PI * 1234.567 / 48_000.0;
        for (n, (sin, cos)) in Rotation::new(w).take(20_480).enumerate() {
            let (s, c) = (w * n as f64).sin_cos();
            assert!(
                (sin - s).abs() < 1e-12 && (cos - c).abs() < 1e-12,
                "sample {n}"
            );
        }
    }
}
