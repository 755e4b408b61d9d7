//! Offline rendering: the same [`Processor`] the audio thread runs, with its latency removed
//! so that output sample `n` is the state at the instant of input sample `n`.

use super::divergence::{Divergence, OFFLINE_RESET_LIMIT};
use super::processor::{EngineError, Frame, Processor, ProcessorConfig, MAX_VOLTS};
use crate::model::{Speaker, Strengths};

/// Host samples per `process` call of an offline render (and per `stop` question).
const CHUNK: usize = 4096;

/// Renders `volts` (the terminal voltage, V, one value per host sample) through `speaker` with
/// fixed `strengths`, compensating the processor's latency. Allocates. A render that diverges
/// is an error ([`render_checked`]).
pub fn render_offline(
    speaker: &Speaker,
    config: &ProcessorConfig,
    strengths: Strengths,
    volts: &[f32],
) -> Result<Vec<Frame>, EngineError> {
    let mut p = Processor::new(speaker, config)?;
    p.set_strengths(strengths);
    p.snap_controls();
    render_checked(&mut p, volts)
}

/// Refuses a drive the engine would not take as it is: a non-finite sample (the engine would
/// read 0 V) or one beyond ±[`MAX_VOLTS`] (the engine would clip it):
/// [`EngineError::InvalidDrive`] with the first such sample.
pub fn check_drive(volts: &[f32]) -> Result<(), EngineError> {
    match volts
        .iter()
        .position(|v| v.is_nan() || f64::from(v.abs()) > MAX_VOLTS)
    {
        None => Ok(()),
        Some(sample) => Err(EngineError::InvalidDrive {
            sample,
            volts: volts[sample],
        }),
    }
}

/// Like [`render_with`], but the drive is checked first ([`check_drive`]) and a divergence
/// is an error: the processor gives up after
/// [`OFFLINE_RESET_LIMIT`] resets ([`Processor::set_divergence_limit`], set here), the render
/// stops after the first block of [`CHUNK`] samples with a reset, and the error says in which
/// interval of the drive the first reset lies. Allocates the output.
pub fn render_checked(p: &mut Processor, volts: &[f32]) -> Result<Vec<Frame>, EngineError> {
    check_drive(volts)?;
    p.set_divergence_limit(Some(OFFLINE_RESET_LIMIT));
    let before = p.meters().divergence_count();
    let mut blocks = 0usize;
    let frames = render_until(p, volts, |p| {
        blocks += 1;
        p.meters().divergence_count() > before
    });
    frames.ok_or_else(|| {
        let latency = p.latency_samples();
        let fs = p.sample_rate_hz();
        let at = |samples: usize| samples.saturating_sub(latency).min(volts.len()) as f64 / fs;
        EngineError::Diverged(Divergence {
            resets: p.meters().divergence_count() - before,
            from_s: at((blocks - 1) * CHUNK),
            to_s: at(blocks * CHUNK),
        })
    })
}

/// Renders `volts` through an existing processor (its controls as they are, drive gain
/// applied), latency compensated. Allocates the output.
pub fn render_with(p: &mut Processor, volts: &[f32]) -> Vec<Frame> {
    render_until(p, volts, |_| false).unwrap_or_default()
}

/// Like [`render_with`], but asks `stop` after every chunk of 4096 samples and returns `None`
/// as soon as it says yes (e.g. a fitter abandoning an unphysical trial on the first
/// divergence: `|p| p.meters().divergence_count() > 0`).
pub fn render_until(
    p: &mut Processor,
    volts: &[f32],
    mut stop: impl FnMut(&Processor) -> bool,
) -> Option<Vec<Frame>> {
    let latency = p.latency_samples();
    let total = volts.len() + latency;
    let mut out = vec![Frame::default(); total];
    let mut input = [0.0f32; CHUNK];
    let mut start = 0;
    while start < total {
        let n = CHUNK.min(total - start);
        for (k, v) in input[..n].iter_mut().enumerate() {
            *v = volts.get(start + k).copied().unwrap_or(0.0);
        }
        p.process(&input[..n], &mut out[start..start + n]);
        if stop(p) {
            return None;
        }
        start += n;
    }
    out.drain(..latency);
    Some(out)
}
