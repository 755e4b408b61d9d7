//! Distortion analysis: spectral components on FFT bins, the IEC 60268-5 measures,
//! stimulus frequencies snapped to bins, steady-state runs of the engine, frequency and
//! amplitude sweeps with separated nonlinearities, displacement limits (Xmax).
//!
//! Amplitude conventions are stated once in [`spectrum`]; the IEC measures in [`iec`];
//! settling and the thermal treatment in [`steady`]; the table layout in [`sweep`].

pub mod iec;
pub mod limits;
pub mod protection;
pub mod snap;
pub mod spectrum;
pub mod steady;
pub mod sweep;

pub use spectrum::Spectrum;
