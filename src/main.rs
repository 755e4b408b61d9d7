//! `voicecoil`: render, analyse, compare and hear the large-signal loudspeaker model.

mod cli;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "voicecoil",
    version,
    about = "Large-signal loudspeaker model (Klippel): render, analyse, compare, hear"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Render a stimulus or a WAV through a preset into a measurement bundle.
    Render(cli::render::RenderArgs),
    /// Frequency sweep: single tone or two-tone, per level or per separated nonlinearity.
    Sweep(cli::sweep::SweepArgs),
    /// Amplitude sweep at fixed frequencies (Figs. 14, 31).
    Amplitude(cli::amplitude::AmplitudeArgs),
    /// Displacement limits X_Bl, X_C, X_L, X_d and Xmax of a preset.
    Limits(cli::limits::LimitsArgs),
    /// All of the analysis as one self-contained HTML report.
    Report(cli::report::ReportArgs),
    /// Compare a model with a measurement: error per signal, band, level, time; components.
    Compare(cli::compare::CompareArgs),
    /// Fit a model's parameters to a measurement and write the fitted preset.
    Fit(cli::fit::FitArgs),
    /// Which physical effect is the model missing? Ranked by held-out error.
    Diagnose(cli::diagnose::DiagnoseArgs),
    /// The whole story on synthetic data: compare, diagnose, add, fit, the error falling.
    Demo(cli::demo::DemoArgs),
    /// Fit the linear, L2R2 and creep parameters to a measured small-signal set (npz or LPM).
    SmallSignal(cli::small_signal::SmallSignalArgs),
    /// Play a stimulus or a WAV through a preset live on an audio device (feature `live`).
    #[cfg(feature = "live")]
    Play(cli::play::PlayArgs),
}

fn main() {
    let cli = Cli::parse();
    let result = match &cli.command {
        Command::Render(a) => cli::render::run(a),
        Command::Sweep(a) => cli::sweep::run(a),
        Command::Amplitude(a) => cli::amplitude::run(a),
        Command::Limits(a) => cli::limits::run(a),
        Command::Report(a) => cli::report::run(a),
        Command::Compare(a) => cli::compare::run(a),
        Command::Fit(a) => cli::fit::run(a),
        Command::Diagnose(a) => cli::diagnose::run(a),
        Command::Demo(a) => cli::demo::run(a),
        Command::SmallSignal(a) => cli::small_signal::run(a),
        #[cfg(feature = "live")]
        Command::Play(a) => cli::play::run(a),
    };
    if let Err(e) = result {
        eprintln!("error: {e}");
        std::process::exit(1);
    }
}
