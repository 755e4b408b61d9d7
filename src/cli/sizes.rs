//! Limits of the command-line values that set how much memory or time a run takes, checked
//! before anything is allocated. Each error names the option and the limit
//! (`docs/bad-input.md` lists them).

/// Host sample rates the engine accepts (Hz), `--sample-rate` / `--rate`.
pub const SAMPLE_RATE_HZ: (f64, f64) = (1_000.0, 1_000_000.0);
/// Most points of one sweep (`--points` times the number of levels).
pub const MAX_SWEEP_POINTS: usize = 10_000;
/// Longest analysis block (`--block-ms`), ms.
pub const MAX_BLOCK_MS: f64 = 10_000.0;
/// Highest harmonic order analysed (`--harmonics`).
pub const MAX_HARMONICS: usize = 100;
/// Most analysis blocks per run (`--max-blocks`).
pub const MAX_BLOCKS: usize = 100_000;

/// `value` as a sample rate within [`SAMPLE_RATE_HZ`]; `option` names it in the error.
pub fn sample_rate(option: &str, value: f64) -> Result<f64, String> {
    let (lo, hi) = SAMPLE_RATE_HZ;
    if value.is_finite() && (lo..=hi).contains(&value) {
        Ok(value)
    } else {
        Err(format!(
            "{option}: {value} Hz is outside the engine's range {lo} … {hi} Hz"
        ))
    }
}

/// A count within `1..=max`; `option` names it in the error.
pub fn count(option: &str, value: usize, max: usize) -> Result<usize, String> {
    if (1..=max).contains(&value) {
        Ok(value)
    } else {
        Err(format!("{option}: {value} is outside 1 … {max}"))
    }
}

/// The options of every analysis run (`sweep`, `amplitude`, `report`).
pub fn check_analysis(common: &super::sweep::CommonArgs) -> Result<(), String> {
    sample_rate("--rate", common.rate)?;
    if !(common.block_ms.is_finite() && common.block_ms > 0.0 && common.block_ms <= MAX_BLOCK_MS) {
        return Err(format!(
            "--block-ms: {} is outside (0, {MAX_BLOCK_MS}] ms",
            common.block_ms
        ));
    }
    count("--harmonics", common.harmonics, MAX_HARMONICS)?;
    count("--max-blocks", common.max_blocks, MAX_BLOCKS)?;
    if !(common.tolerance.is_finite() && common.tolerance > 0.0) {
        return Err(format!(
            "--tolerance: {} must be a positive number",
            common.tolerance
        ));
    }
    Ok(())
}

/// The number of sweep points: `per_level` frequencies at each of `levels` levels.
pub fn sweep_points(per_level: usize, levels: usize) -> Result<(), String> {
    count("--points", per_level, MAX_SWEEP_POINTS)?;
    if per_level.saturating_mul(levels) > MAX_SWEEP_POINTS {
        return Err(format!(
            "--points {per_level} at {levels} levels is {} points, more than {MAX_SWEEP_POINTS}",
            per_level.saturating_mul(levels)
        ));
    }
    Ok(())
}
