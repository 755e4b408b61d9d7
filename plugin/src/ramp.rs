//! A linear ramp between 0 and 1 (crossfade weights of the output stage and of an engine swap).
//! Real-time safe: no allocation, no lock.

/// A weight that moves linearly to its target over a fixed number of samples.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ramp {
    value: f64,
    target: f64,
    step: f64,
    remaining: u32,
    len: u32,
}

impl Ramp {
    /// A ramp resting at `value`, moving over `len_samples` (≥ 1) when retargeted.
    pub fn new(value: f64, len_samples: u32) -> Ramp {
        Ramp {
            value,
            target: value,
            step: 0.0,
            remaining: 0,
            len: len_samples.max(1),
        }
    }

    /// Starts moving to `target` from the present value (a full-length ramp for a full swing,
    /// proportionally shorter for a partial one). No effect if already heading there.
    pub fn set_target(&mut self, target: f64) {
        if target == self.target {
            return;
        }
        self.target = target;
        let dist = (target - self.value).abs();
        let n = (dist * f64::from(self.len)).ceil().max(1.0) as u32;
        self.remaining = n;
        self.step = (target - self.value) / f64::from(n);
    }

    /// Jumps to `target`.
    pub fn snap(&mut self, target: f64) {
        self.value = target;
        self.target = target;
        self.remaining = 0;
    }

    /// The next value (lands exactly on the target).
    #[inline]
    pub fn next_value(&mut self) -> f64 {
        if self.remaining > 0 {
            self.remaining -= 1;
            self.value = if self.remaining == 0 {
                self.target
            } else {
                self.value + self.step
            };
        }
        self.value
    }

    /// The present value.
    pub fn value(&self) -> f64 {
        self.value
    }

    /// The target.
    pub fn target(&self) -> f64 {
        self.target
    }

    /// Whether the ramp is still moving.
    pub fn is_moving(&self) -> bool {
        self.remaining > 0
    }

    /// Whether the ramp rests at exactly 0 (and is not moving away).
    pub fn is_zero(&self) -> bool {
        self.remaining == 0 && self.value == 0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ramps_linearly_and_lands_on_target() {
        let mut r = Ramp::new(0.0, 4);
        r.set_target(1.0);
        let v: Vec<f64> = (0..6).map(|_| r.next_value()).collect();
        assert_eq!(v, vec![0.25, 0.5, 0.75, 1.0, 1.0, 1.0]);
        r.set_target(0.5);
        assert_eq!(r.next_value(), 0.75);
        assert_eq!(r.next_value(), 0.5);
        assert!(!r.is_moving());
    }
}
