//! Steady state of a periodic stimulus: run the engine's [`Processor`] block by block on one
//! period block of the stimulus until two consecutive output blocks agree, then hand back
//! the last block for analysis.
//!
//! Settling is detected, not guessed: after each block of N host samples, the displacement and
//! the current are compared sample by sample with the previous block; the run is settled when
//! `max|x_k − x_{k−1}| ≤ tol·max|x_k|` and the same for the current,
//! and the remaining error extrapolated from the decay of these changes (`Δ·r/(1−r)`, r the
//! ratio of consecutive changes) is below the tolerance too. A cap on the number of
//! blocks stops runs that never become periodic (subharmonics, chaos, slow creep); such a run
//! is flagged `settled = false` and its last block is analysed anyway.
//!
//! Thermal state: [`ThermalMode::Held`] switches `Effect::Heating` to strength 0, so `Re` stays
//! at its ambient value (the voice coil is held cold); [`ThermalMode::Simulated`] leaves the
//! strength as given, and the thermal circuit runs (its time constants of seconds to minutes
//! usually exceed the block cap: the run then reports `settled = false`).
//! Allocates; not for the audio thread.

use crate::engine::{EngineError, Frame, Processor, ProcessorConfig};
use crate::model::{Effect, Speaker, Strengths};

/// How the voice-coil temperature is treated during a steady-state run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum ThermalMode {
    /// Heating off: `Re` held at its ambient value.
    Held,
    /// Heating as in the strengths: the thermal circuit is integrated.
    Simulated,
}

/// Settings of a steady-state run.
#[derive(Clone, Copy, Debug)]
pub struct SteadyConfig {
    /// Engine configuration (host rate, oversampling, propagation delay).
    pub processor: ProcessorConfig,
    /// Relative tolerance of the periodicity test (dimensionless), e.g. 1e-5.
    pub tolerance: f64,
    /// Blocks run before the first comparison (the start transient), ≥ 1.
    pub(crate) min_blocks: usize,
    /// Cap on the number of blocks.
    pub max_blocks: usize,
    /// Thermal treatment.
    pub thermal: ThermalMode,
    /// Coil shift in m (design change, Bl(x) → Bl(x + shift)); `None` keeps the preset's.
    pub coil_shift_m: Option<f64>,
}

impl SteadyConfig {
    /// Defaults at `sample_rate_hz`: automatic oversampling, no propagation delay, zero
    /// smoothing, tolerance 1e-5, 2 … 200 blocks, thermal state held.
    pub fn new(sample_rate_hz: f64) -> SteadyConfig {
        let mut processor = ProcessorConfig::new(sample_rate_hz);
        processor.smoothing_ms = 0.0;
        SteadyConfig {
            processor,
            tolerance: 1e-5,
            min_blocks: 2,
            max_blocks: 200,
            thermal: ThermalMode::Held,
            coil_shift_m: None,
        }
    }
}

/// The analysed block of a steady-state run.
#[derive(Clone, Debug)]
pub struct SteadyBlock {
    /// The last block of N frames (SI units).
    pub frames: Vec<Frame>,
    /// Blocks run in all.
    pub(crate) blocks_run: usize,
    /// Whether the periodicity test passed before the cap.
    pub settled: bool,
    /// The last relative block-to-block difference (max of displacement and current).
    pub residual: f64,
    /// Whether the engine reported the coil outside the curves' range or a divergence.
    pub(crate) out_of_range: bool,
}

fn relative_change(prev: &[Frame], cur: &[Frame], get: impl Fn(&Frame) -> f64) -> f64 {
    let scale = cur.iter().map(|f| get(f).abs()).fold(0.0, f64::max);
    let diff = prev
        .iter()
        .zip(cur)
        .map(|(a, b)| (get(a) - get(b)).abs())
        .fold(0.0, f64::max);
    if scale > 0.0 {
        diff / scale
    } else if diff > 0.0 {
        f64::INFINITY
    } else {
        0.0
    }
}

/// A processor kept between steady-state runs: a sweep continues from the state the previous
/// point left (as a measured stepped sweep does), so slow states (DC displacement, creep)
/// start near their new values. The periodic steady state reached is the same as from rest;
/// only the number of blocks needed changes.
pub(crate) struct SteadyRunner {
    processor: Processor,
    config: SteadyConfig,
}

impl SteadyRunner {
    /// A processor for `speaker` with `strengths` (Heating off when the thermal state is held),
    /// drive gain 1 (input in volts), controls snapped. Allocates.
    pub(crate) fn new(
        speaker: &Speaker,
        config: &SteadyConfig,
        strengths: Strengths,
    ) -> Result<SteadyRunner, EngineError> {
        let mut spk = speaker.clone();
        if let Some(shift) = config.coil_shift_m {
            spk.coil_shift_m = shift;
        }
        let mut s = strengths;
        if config.thermal == ThermalMode::Held {
            s.set(Effect::Heating, 0.0);
        }
        let mut processor = Processor::new(&spk, &config.processor)?;
        processor.set_drive_gain(1.0);
        processor.set_strengths(s);
        processor.snap_controls();
        Ok(SteadyRunner {
            processor,
            config: *config,
        })
    }

    /// Runs `period_volts` (one block holding an integer number of periods, V) repeatedly,
    /// from the current state, until steady state (see the module docs). Allocates the output.
    pub(crate) fn run(&mut self, period_volts: &[f32]) -> SteadyBlock {
        let config = &self.config;
        let p = &mut self.processor;
        let meters = p.meters();
        let n = period_volts.len();
        let mut prev = vec![Frame::default(); n];
        let mut cur = vec![Frame::default(); n];
        let mut residual = f64::INFINITY;
        let mut out_of_range = false;
        let divergences_before = meters.divergence_count();
        for block in 1..=config.max_blocks.max(1) {
            std::mem::swap(&mut prev, &mut cur);
            p.process(period_volts, &mut cur);
            out_of_range |= meters.out_of_range();
            if meters.divergence_count() > divergences_before {
                // Diverged: the state was reset to rest; running on would only repeat it
                // (and cost a reset per internal step). Not settled, flagged out of range.
                return SteadyBlock {
                    frames: cur,
                    blocks_run: block,
                    settled: false,
                    residual: f64::INFINITY,
                    out_of_range: true,
                };
            }
            if block > config.min_blocks.max(1) {
                let last = residual;
                residual = relative_change(&prev, &cur, |f| f.displacement).max(relative_change(
                    &prev,
                    &cur,
                    |f| f.current,
                ));
                // A slowly decaying transient changes little per block: extrapolate the
                // remaining error geometrically (ratio r of consecutive changes), Δ·r/(1−r).
                let r = residual / last;
                let remaining_ok = residual <= 0.01 * config.tolerance
                    || (r < 1.0 && residual * r / (1.0 - r) <= config.tolerance);
                if residual <= config.tolerance && remaining_ok {
                    return SteadyBlock {
                        frames: cur,
                        blocks_run: block,
                        settled: true,
                        residual,
                        out_of_range: out_of_range
                            || meters.divergence_count() > divergences_before,
                    };
                }
            }
        }
        SteadyBlock {
            frames: cur,
            blocks_run: config.max_blocks.max(1),
            settled: false,
            residual,
            out_of_range: out_of_range || meters.divergence_count() > divergences_before,
        }
    }
}

/// Runs `period_volts` (one block holding an integer number of periods, V) repeatedly through
/// a fresh processor for `speaker`, from rest, until steady state (see the module docs).
pub fn run_to_steady_state(
    speaker: &Speaker,
    config: &SteadyConfig,
    strengths: Strengths,
    period_volts: &[f32],
) -> Result<SteadyBlock, EngineError> {
    Ok(SteadyRunner::new(speaker, config, strengths)?.run(period_volts))
}

/// One block of `Σ U_j·sin(2π·k_j·n/N)` in volts, phases computed from `(k·n) mod N` so
/// the block is exactly periodic.
pub fn tone_block(block_len: usize, tones: &[(usize, f64)]) -> Vec<f32> {
    (0..block_len)
        .map(|n| {
            tones
                .iter()
                .map(|&(k, volts)| {
                    let phase = ((k * n) % block_len) as f64 / block_len as f64;
                    volts * (2.0 * std::f64::consts::PI * phase).sin()
                })
                .sum::<f64>() as f32
        })
        .collect()
}
