//! The command-line front end: one module per subcommand, each thin over the library.

pub mod common;
pub mod compare;
pub mod curves;
pub mod demo;
pub mod diagnose;
pub mod fit;
pub mod render;

pub mod amplitude;
pub mod limits;
#[cfg(feature = "live")]
pub mod play;
pub mod report;
pub mod sizes;
pub mod small_signal;
pub mod sweep;
