//! Offline rendering: the same [`Processor`] the audio thread runs, with its latency removed
//! so that output sample `n` is the state at the instant of input sample `n`.
//!
//! [`render_stream`] does it block by block in bounded memory (one block of input and one of
//! output, [`STREAM_BLOCK`] samples each), for renders of any length straight to disk;
//! [`render_offline`], [`render_with`] and [`render_until`] collect the output in memory.

use super::divergence::{Divergence, OFFLINE_RESET_LIMIT};
use super::processor::{EngineError, Frame, Processor, ProcessorConfig, MAX_VOLTS};
use crate::model::{Speaker, Strengths};

/// Samples per block of [`render_stream`] (host samples).
pub const STREAM_BLOCK: usize = 4096;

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
/// stops after the first block of [`STREAM_BLOCK`] samples with a reset, and the error says in which
/// interval of the drive the first reset lies. Allocates the output.
pub(crate) fn render_checked(p: &mut Processor, volts: &[f32]) -> Result<Vec<Frame>, EngineError> {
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
            from_s: at((blocks - 1) * STREAM_BLOCK),
            to_s: at(blocks * STREAM_BLOCK),
        })
    })
}

/// Renders `volts` through an existing processor (its controls as they are, drive gain
/// applied), latency compensated, asking `stop` after every block of [`STREAM_BLOCK`] samples; returns `None` as soon as it says yes (e.g. a fitter abandoning an unphysical trial on the
/// first divergence: `|p| p.meters().divergence_count() > 0`).
pub(crate) fn render_until(
    p: &mut Processor,
    volts: &[f32],
    mut stop: impl FnMut(&Processor) -> bool,
) -> Option<Vec<Frame>> {
    let mut out = Vec::with_capacity(volts.len());
    let mut rest = volts;
    let source = |buf: &mut [f32]| {
        let n = buf.len().min(rest.len());
        buf[..n].copy_from_slice(&rest[..n]);
        rest = &rest[n..];
        Ok::<usize, ()>(n)
    };
    let sink = |p: &Processor, frames: &[Frame]| {
        out.extend_from_slice(frames);
        if stop(p) {
            Err(())
        } else {
            Ok(())
        }
    };
    render_stream(p, source, sink).ok()?;
    Some(out)
}

/// Renders a signal of any length in bounded memory, latency compensated: `source` fills
/// its buffer with the next drive samples (V per input unit, the processor's drive gain
/// applied) and returns how many it wrote (fewer than the buffer's length: the signal ends
/// there); `sink` receives the output frames in order, one block at a time, with the
/// processor as it stands after the block (for its meters). As many frames come out as
/// samples went in. The first error of either stops the render and is returned; else the
/// number of frames. Allocates two blocks, not the signal.
pub fn render_stream<E>(
    p: &mut Processor,
    mut source: impl FnMut(&mut [f32]) -> Result<usize, E>,
    mut sink: impl FnMut(&Processor, &[Frame]) -> Result<(), E>,
) -> Result<usize, E> {
    let mut input = vec![0.0f32; STREAM_BLOCK];
    let mut out = vec![Frame::default(); STREAM_BLOCK];
    // Output frames still to drop (the latency), input samples read, frames emitted.
    let mut skip = p.latency_samples();
    let (mut read, mut emitted) = (0usize, 0usize);
    let mut ended = false;
    while !ended || emitted < read {
        let mut n = 0;
        if !ended {
            n = source(&mut input)?.min(STREAM_BLOCK);
            read += n;
            ended = n < STREAM_BLOCK;
        }
        if ended {
            // Flush the latency with silence, no further than the frames still owed.
            let owed = read - emitted + skip;
            let pad = (STREAM_BLOCK - n).min(owed.saturating_sub(n));
            input[n..n + pad].iter_mut().for_each(|v| *v = 0.0);
            n += pad;
        }
        p.process(&input[..n], &mut out[..n]);
        let dropped = skip.min(n);
        skip -= dropped;
        let keep = (n - dropped).min(read - emitted);
        sink(p, &out[dropped..dropped + keep])?;
        emitted += keep;
    }
    Ok(emitted)
}
