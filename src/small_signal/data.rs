//! Measured small-signal transfer functions: what the importers produce and the fit consumes.

use super::model::{Response, C64};

/// True when `f_hz` is finite, non-negative and strictly increasing (a frequency grid).
pub(crate) fn valid_grid(f_hz: &[f64]) -> bool {
    f_hz.iter().all(|f| f.is_finite() && *f >= 0.0) && f_hz.windows(2).all(|w| w[1] > w[0])
}

/// Which transfer function a measured curve is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum TransferKind {
    /// Electrical impedance U/I (Ω).
    Impedance,
    /// Cone velocity per volt V/U ((m/s)/V).
    VelocityPerVolt,
    /// Cone displacement per volt X/U (m/V).
    DisplacementPerVolt,
}

impl TransferKind {
    /// Short label for tables: `Z`, `V/U`, `X/U`.
    pub fn label(self) -> &'static str {
        match self {
            TransferKind::Impedance => "Z",
            TransferKind::VelocityPerVolt => "V/U",
            TransferKind::DisplacementPerVolt => "X/U",
        }
    }

    /// The model's value of this transfer function.
    pub fn of(self, r: &Response) -> C64 {
        match self {
            TransferKind::Impedance => r.impedance_ohm,
            TransferKind::VelocityPerVolt => r.velocity_per_volt,
            TransferKind::DisplacementPerVolt => r.displacement_per_volt,
        }
    }

    /// True for the mechanical (cone motion) transfer functions.
    pub(crate) fn is_motion(self) -> bool {
        self != TransferKind::Impedance
    }
}

/// One measured transfer function on a frequency grid (SI units).
#[derive(Clone, Debug, PartialEq)]
pub struct Transfer {
    /// Which transfer function.
    pub(crate) kind: TransferKind,
    /// Frequencies (Hz), strictly increasing, > 0.
    pub f_hz: Vec<f64>,
    /// Values (complex; for magnitude-only data the imaginary part is 0).
    pub value: Vec<C64>,
    /// Whether the phase is measured (false: only |value| carries information).
    pub(crate) has_phase: bool,
}

impl Transfer {
    /// The points with `lo_hz ≤ f ≤ hi_hz`, as (index range start, end).
    pub fn band(&self, lo_hz: f64, hi_hz: f64) -> std::ops::Range<usize> {
        let start = self.f_hz.partition_point(|f| *f < lo_hz);
        let end = self.f_hz.partition_point(|f| *f <= hi_hz);
        start..end.max(start)
    }

    /// Linear interpolation of |value| at `f_hz` (clamped to the ends of the grid).
    pub(crate) fn magnitude_at(&self, f_hz: f64) -> f64 {
        let k = self.f_hz.partition_point(|f| *f < f_hz);
        if k == 0 {
            return self.value[0].norm();
        }
        if k >= self.f_hz.len() {
            return self.value[self.f_hz.len() - 1].norm();
        }
        let (f0, f1) = (self.f_hz[k - 1], self.f_hz[k]);
        let t = (f_hz - f0) / (f1 - f0);
        self.value[k - 1].norm() * (1.0 - t) + self.value[k].norm() * t
    }
}

/// A small-signal measurement of one driver: impedance plus, usually, a motion transfer.
#[derive(Clone, Debug, PartialEq)]
pub struct SmallSignalData {
    /// Where it came from (file or folder), for messages.
    pub source: String,
    /// The measured transfer functions.
    pub transfers: Vec<Transfer>,
    /// Effective radiating area Sd (m²), if the source states it.
    pub sd_m2: Option<f64>,
}

impl SmallSignalData {
    /// The transfer of `kind`, if measured.
    pub fn get(&self, kind: TransferKind) -> Option<&Transfer> {
        self.transfers.iter().find(|t| t.kind == kind)
    }

    /// The measured motion transfer (velocity or displacement per volt), if any.
    pub(crate) fn motion(&self) -> Option<&Transfer> {
        self.transfers.iter().find(|t| t.kind.is_motion())
    }
}
