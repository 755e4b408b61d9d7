//! Parameter smoothing: one linear-ramp smoother for every continuously controllable value.
//!
//! A new target starts a ramp of `steps` samples from the current value. `n` calls of
//! [`Smoother::next_value`] equal one call of [`Smoother::next_step`]`(n)`.
//! Real-time contract: never allocates; NaN targets are ignored.

/// A linear ramp towards a target.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Smoother {
    value: f64,
    target: f64,
    step: f64,
    remaining: u32,
    ramp_samples: u32,
}

impl Smoother {
    /// A smoother at `value`, ramping over `ramp_samples` samples (0 = jump).
    pub(crate) fn new(value: f64, ramp_samples: u32) -> Smoother {
        Smoother {
            value,
            target: value,
            step: 0.0,
            remaining: 0,
            ramp_samples,
        }
    }

    /// Sets a new target; ignored if NaN.
    pub(crate) fn set_target(&mut self, target: f64) {
        if target.is_nan() || target == self.target {
            return;
        }
        self.target = target;
        if self.ramp_samples == 0 {
            self.value = target;
            self.remaining = 0;
        } else {
            self.remaining = self.ramp_samples;
            self.step = (target - self.value) / self.ramp_samples as f64;
        }
    }

    /// Jumps to the target.
    pub(crate) fn snap(&mut self) {
        self.value = self.target;
        self.remaining = 0;
    }

    /// Whether a ramp is under way.
    #[inline]
    pub(crate) fn is_smoothing(&self) -> bool {
        self.remaining > 0
    }

    /// Current value.
    #[inline]
    pub(crate) fn value(&self) -> f64 {
        self.value
    }

    /// The target.
    pub(crate) fn target(&self) -> f64 {
        self.target
    }

    /// Advances one sample and returns the new value.
    #[inline]
    pub(crate) fn next_value(&mut self) -> f64 {
        self.next_step(1)
    }

    /// Advances `n` samples at once and returns the new value.
    #[inline]
    pub(crate) fn next_step(&mut self, n: u32) -> f64 {
        if self.remaining == 0 {
            return self.value;
        }
        if n >= self.remaining {
            self.value = self.target;
            self.remaining = 0;
        } else {
            self.remaining -= n;
            self.value = self.target - self.step * self.remaining as f64;
        }
        self.value
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn n_single_steps_equal_one_multi_step() {
        let mut a = Smoother::new(0.0, 100);
        let mut b = a;
        a.set_target(1.0);
        b.set_target(1.0);
        for _ in 0..37 {
            a.next_value();
        }
        b.next_step(37);
        assert!((a.value() - b.value()).abs() < 1e-12);
        assert!((a.value() - 0.37).abs() < 1e-12);
        a.next_step(1000);
        assert_eq!(a.value(), 1.0);
        assert!(!a.is_smoothing());
    }

    #[test]
    fn nan_target_is_ignored() {
        let mut s = Smoother::new(0.5, 10);
        s.set_target(f64::NAN);
        assert_eq!(s.target(), 0.5);
    }
}
