//! Small-signal (linear) validation on real measurements: the analytic frequency-domain model
//! of the lumped circuit, importers for measured spectra (numpy npz, Klippel LPM exports), a
//! least-squares fit of the linear, L2R2 and creep parameters, and a preset fragment writer.
//!
//! Flow: [`npz::read_npz`] or [`lpm::read_lpm_dir`] → [`SmallSignalData`] →
//! [`fit::fit_all`] → [`fit::Fitted`] per [`fit::Variant`] → [`fragment::preset_fragment`].

pub(crate) mod data;
mod error;
pub mod fit;
pub mod fragment;
pub mod lpm;
pub(crate) mod model;
pub mod npz;

pub use data::{SmallSignalData, Transfer, TransferKind};
pub use error::SmallSignalError;
pub use model::{LinearModel, Response, C64};
