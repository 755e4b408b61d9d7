//! How well a protection stage did (issue 15): the speaker model driven with the protected
//! drive, measured where the limits are — its own peak excursion and coil temperature rise,
//! not the stage's prediction — and what the stage gave away: the RMS of the drive it took,
//! the depth of its deepest dip, and how much of its gain moves faster than 20 Hz (a gain
//! that pumps or chops adds distortion of its own).

use crate::engine::protect::oracle::oracle_gains;
use crate::engine::protect::{ModelPredictor, Predictor, Protector};
use crate::engine::{render_offline, EngineError, ProcessorConfig};
use crate::model::{Speaker, Strengths};
use realfft::RealFftPlanner;

/// What a protected (or unprotected) drive did to the speaker, and what it cost.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Outcome {
    /// Peak |x| of the speaker model (m).
    pub peak_m: f64,
    /// Largest coil temperature rise ΔT_v of the speaker model (K).
    pub rise_k: f64,
    /// RMS of the drive given away (dB, ≥ 0 when the stage only lowers).
    pub rms_loss_db: f64,
}

/// Renders `speaker` (every effect, the engine at its default configuration) with `drive`
/// (V) and measures it; `reference` is the unprotected drive the RMS loss is taken against.
pub fn outcome(
    speaker: &Speaker,
    reference: &[f32],
    drive: &[f32],
    sample_rate_hz: f64,
) -> Result<Outcome, EngineError> {
    let frames = render_offline(
        speaker,
        &ProcessorConfig::new(sample_rate_hz),
        Strengths::all(),
        drive,
    )?;
    let (peak_m, rise_k) = frames.iter().fold((0.0f64, 0.0f64), |(x, t), f| {
        (x.max(f.displacement.abs()), t.max(f.temperature_rise))
    });
    Ok(Outcome {
        peak_m,
        rise_k,
        rms_loss_db: 20.0 * (rms(reference) / rms(drive)).log10(),
    })
}

/// The knot spacing of the oracle a stage is judged against (ms): 100 ms ramps, whose
/// content is nearly all below 20 Hz (docs/protection.md).
pub(crate) const ORACLE_RAMP_MS: f64 = 100.0;

/// The offline oracle for `drive` (V) on `speaker` ([`crate::engine::protect::oracle`]:
/// every effect, excursion target `x_limit_m`, ramps of [`ORACLE_RAMP_MS`], one spacing
/// held), measured like a stage's drive; and its gains.
pub fn oracle_outcome(
    speaker: &Speaker,
    drive: &[f32],
    sample_rate_hz: f64,
    x_limit_m: f64,
) -> Result<(Outcome, Vec<f64>), EngineError> {
    let predictor = ModelPredictor::new(speaker, Strengths::all(), sample_rate_hz);
    let hop = (ORACLE_RAMP_MS * 1e-3 * sample_rate_hz).round() as usize;
    let gains = oracle_gains(&predictor, drive, hop, 1, x_limit_m, f64::INFINITY);
    let gained: Vec<f32> = drive
        .iter()
        .zip(&gains)
        .map(|(u, g)| (f64::from(*u) * g) as f32)
        .collect();
    Ok((outcome(speaker, drive, &gained, sample_rate_hz)?, gains))
}

/// RMS of a block (V).
pub(crate) fn rms(x: &[f32]) -> f64 {
    (x.iter().map(|v| f64::from(*v).powi(2)).sum::<f64>() / x.len().max(1) as f64).sqrt()
}

/// Runs `stage` over `drive` (V) one sample at a time and returns the protected drive and the
/// stage's gain on each sample, both with the stage's latency removed (aligned with `drive`;
/// the last `latency` samples are flushed with silence).
pub fn protect_with_gains<P: Predictor>(
    stage: &mut Protector<P>,
    drive: &[f32],
) -> (Vec<f32>, Vec<f64>) {
    let lat = stage.latency_samples();
    let mut out = Vec::with_capacity(drive.len());
    let mut gains = Vec::with_capacity(drive.len());
    let mut o = [0.0f32];
    for k in 0..drive.len() + lat {
        let u = drive.get(k).copied().unwrap_or(0.0);
        stage.process(&[u], &mut o);
        if k >= lat {
            out.push(o[0]);
            gains.push(stage.gain());
        }
    }
    (out, gains)
}

/// The power of `gains` above `corner_hz` relative to the power of its mean (dB): 10·log10
/// of P(f > corner) / mean², from the DFT of the whole trace under a Hann window (so that the
/// trace's ends, which do not meet, add no step of their own; the window's spread, a few
/// bins of 1/duration, is far below the corner). A constant gain gives −∞ (rounding: below
/// −200 dB); a gain that pumps at the beat or dips within a cycle of the signal gives tens
/// of dB more.
pub fn gain_energy_above_db(gains: &[f64], sample_rate_hz: f64, corner_hz: f64) -> f64 {
    let n = gains.len();
    if n < 2 {
        return f64::NEG_INFINITY;
    }
    let len = n + n % 2;
    let mut planner = RealFftPlanner::<f64>::new();
    let fft = planner.plan_fft_forward(len);
    let mut input = fft.make_input_vec();
    let window = |k: usize| 0.5 - 0.5 * (2.0 * std::f64::consts::PI * k as f64 / n as f64).cos();
    let (mut sum_w, mut sum_w2) = (0.0, 0.0);
    for (k, g) in gains.iter().enumerate() {
        let w = window(k);
        input[k] = w * g;
        sum_w += w;
        sum_w2 += w * w;
    }
    let mut spectrum = fft.make_output_vec();
    if fft.process(&mut input, &mut spectrum).is_err() {
        return f64::NAN;
    }
    // The mean's power from the DC bin (|G0| = mean·Σw); the high band's power by Parseval
    // (Σ|G|² over both sides = len·Σ(w·g)², and a stationary part of power P gives P·Σw²·len).
    let mean_sq = spectrum[0].norm_sqr() / (sum_w * sum_w);
    let high: f64 = spectrum
        .iter()
        .enumerate()
        .skip(1)
        .filter(|(k, _)| *k as f64 * sample_rate_hz / len as f64 > corner_hz)
        .map(|(k, c)| if 2 * k == len { 1.0 } else { 2.0 } * c.norm_sqr())
        .sum::<f64>()
        / (len as f64 * sum_w2);
    10.0 * (high / mean_sq).log10()
}

/// The lowest RMS level (V) of `drive(level)` at which the speaker model's peak |x| passes
/// `x_limit_m` (bisection between 0.1 and 100 V, 12 steps on a log scale).
pub fn first_exceeding_level(
    speaker: &Speaker,
    sample_rate_hz: f64,
    x_limit_m: f64,
    drive: impl Fn(f64) -> Vec<f32>,
) -> Result<f64, EngineError> {
    let (mut lo, mut hi) = (0.1f64, 100.0f64);
    for _ in 0..12 {
        let mid = (lo * hi).sqrt();
        let d = drive(mid);
        if outcome(speaker, &d, &d, sample_rate_hz)?.peak_m > x_limit_m {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    Ok(hi)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_gain_energy_of_a_constant_is_nothing_and_of_a_40_hz_wobble_is_its_power() {
        let fs = 48_000.0;
        assert!(gain_energy_above_db(&[0.5; 4800], fs, 20.0) < -200.0);
        // g = 0.5 + 0.05·sin(2π·40 t): the wobble's power 0.05²/2 over the mean's 0.25 is
        // 0.005 = −23 dB; below the corner (a 10 Hz wobble) it does not count.
        let g: Vec<f64> = (0..48_000)
            .map(|k| 0.5 + 0.05 * (2.0 * std::f64::consts::PI * 40.0 * k as f64 / fs).sin())
            .collect();
        assert!((gain_energy_above_db(&g, fs, 20.0) - 10.0 * 0.005f64.log10()).abs() < 0.01);
        // A gain that only falls once, slowly (over 2 s, from 1 to 0.4), has nothing above
        // 20 Hz: the trace's ends not meeting must not count as a step.
        let fall: Vec<f64> = (0..480_000)
            .map(|k| 0.4 + 0.6 * (-(k as f64) / (0.5 * fs)).exp())
            .collect();
        assert!(gain_energy_above_db(&fall, fs, 20.0) < -60.0);
        let slow: Vec<f64> = (0..48_000)
            .map(|k| 0.5 + 0.05 * (2.0 * std::f64::consts::PI * 10.0 * k as f64 / fs).sin())
            .collect();
        assert!(gain_energy_above_db(&slow, fs, 20.0) < -100.0);
    }
}
