//! WAV input/output: reading any channel of a 16/24/32-bit integer or 32-bit float file,
//! writing the bundle's multi-channel float file and mono listening files ([`super::float_wav`]).

use std::path::Path;

use hound::{SampleFormat, WavReader};

use super::atomic::Staged;
use super::error::{Problem, WavWriteError};
use super::float_wav::FloatWavWriter;

/// A whole WAV file, samples normalised (integers to [-1, 1), floats as stored), interleaved.
pub(crate) struct WavData {
    pub(crate) sample_rate_hz: u32,
    pub(crate) channels: u16,
    samples: Vec<f64>,
}

impl WavData {
    /// Number of frames (samples per channel).
    pub(crate) fn frames(&self) -> usize {
        self.samples.len() / usize::from(self.channels.max(1))
    }

    /// The samples of one 0-based channel (caller checked `channel < channels`).
    pub(crate) fn channel(&self, channel: u32) -> impl Iterator<Item = f64> + '_ {
        let stride = usize::from(self.channels);
        self.samples
            .iter()
            .skip(channel as usize)
            .step_by(stride)
            .copied()
    }
}

/// Reads a whole WAV file. Integer samples of `b` bits are divided by 2^(b-1), so they lie in
/// [-1, 1); 32-bit float samples are kept as stored (they may exceed ±1 or be non-finite:
/// the caller checks). 8-bit and other depths are refused (the spec lists 16/24/32).
pub(crate) fn read_wav(path: &Path) -> Result<WavData, Problem> {
    let reader = match WavReader::open(path) {
        Ok(r) => r,
        Err(hound::Error::IoError(e)) if e.kind() == std::io::ErrorKind::NotFound => {
            return Err(Problem::FileNotFound)
        }
        Err(hound::Error::IoError(e)) => return Err(Problem::Read(e)),
        Err(e) => return Err(Problem::Wav(e.to_string())),
    };
    let spec = reader.spec();
    let wav_err = |e: hound::Error| Problem::Wav(e.to_string());
    let samples: Vec<f64> = match (spec.sample_format, spec.bits_per_sample) {
        (SampleFormat::Int, bits @ (16 | 24 | 32)) => {
            let full_scale = f64::from(1u32 << (bits - 1));
            reader
                .into_samples::<i32>()
                .map(|s| s.map(|v| f64::from(v) / full_scale))
                .collect::<Result<_, _>>()
                .map_err(wav_err)?
        }
        (SampleFormat::Float, 32) => reader
            .into_samples::<f32>()
            .map(|s| s.map(f64::from))
            .collect::<Result<_, _>>()
            .map_err(wav_err)?,
        (format, bits) => {
            let kind = if format == SampleFormat::Float {
                "float"
            } else {
                "integer"
            };
            return Err(Problem::UnsupportedSampleFormat(format!(
                "{bits}-bit {kind}"
            )));
        }
    };
    Ok(WavData {
        sample_rate_hz: spec.sample_rate,
        channels: spec.channels,
        samples,
    })
}

/// Writes `channels` (all the same length) as one interleaved 32-bit float WAV into a staged
/// file (the caller commits it). Errors are [`Problem::Write`].
pub(crate) fn write_float_wav(
    out: &mut Staged,
    sample_rate_hz: u32,
    channels: &[&[f64]],
) -> Result<(), Problem> {
    let write_err = |e: std::io::Error| Problem::Write(e.to_string());
    let count =
        u16::try_from(channels.len()).map_err(|_| Problem::Write("too many channels".into()))?;
    let frames = channels.first().map_or(0, |c| c.len());
    let mut writer = FloatWavWriter::new(out, count, sample_rate_hz).map_err(write_err)?;
    let mut frame = vec![0.0; channels.len()];
    for n in 0..frames {
        for (v, c) in frame.iter_mut().zip(channels) {
            *v = c[n];
        }
        writer
            .push_f64(&frame)
            .map_err(|e| Problem::Write(e.to_string()))?;
    }
    writer.finish().map(drop).map_err(write_err)
}

/// Peak level of a normalised listening file: -1 dBFS.
pub(super) const LISTENING_PEAK: f32 = 0.891_250_9; // 10^(-1/20)

/// Writes a mono 32-bit float WAV for listening (`render --wav-only`).
///
/// `samples` are in any unit (volts, pascals); with `peak_normalise` they are scaled so that
/// the largest magnitude is -1 dBFS (silence stays silence), otherwise written as given (float
/// WAV keeps values beyond ±1). Returns the gain applied (1.0 when not normalising).
/// Refuses non-finite samples and a zero sample rate. Written atomically (a failed write
/// leaves an older file intact, [`super::atomic`]). Allocates; not for the audio thread.
pub fn write_wav_mono(
    path: impl AsRef<Path>,
    samples: &[f32],
    sample_rate_hz: u32,
    peak_normalise: bool,
) -> Result<f32, WavWriteError> {
    let path = path.as_ref();
    let fail = |reason: String| WavWriteError {
        path: path.to_path_buf(),
        reason,
    };
    if sample_rate_hz == 0 {
        return Err(fail("sample rate is 0 Hz".into()));
    }
    if let Some(i) = samples.iter().position(|s| !s.is_finite()) {
        return Err(fail(format!(
            "sample {i} is {} (NaN or infinite)",
            samples[i]
        )));
    }
    let peak = samples.iter().fold(0.0f32, |m, s| m.max(s.abs()));
    let gain = if peak_normalise && peak > 0.0 {
        LISTENING_PEAK / peak
    } else {
        1.0
    };
    let mut staged = Staged::create(path).map_err(|e| fail(e.reason))?;
    let mut writer =
        FloatWavWriter::new(&mut staged, 1, sample_rate_hz).map_err(|e| fail(e.to_string()))?;
    for block in samples.chunks(4_096) {
        let scaled: Vec<f32> = block.iter().map(|s| s * gain).collect();
        writer.push(&scaled).map_err(|e| fail(e.to_string()))?;
    }
    writer.finish().map_err(|e| fail(e.to_string()))?;
    staged.commit().map_err(|e| fail(e.reason))?;
    Ok(gain)
}
