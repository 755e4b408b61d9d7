//! Engine output ⇄ bundle: every signal the model predicts, ready to write or compare; and the
//! drive WAV of `render --input`, whole or block by block.

use super::error::FileError;
use super::pcm::DataBlocks;
use std::fs::File;
use std::io::BufReader;

use super::{Bundle, Quantity, Setup};
use crate::engine::Frame;
use crate::model::Speaker;

/// The signals of a rendered [`Frame`], in the order of [`frame_values`] (and of the
/// channels of a rendered bundle).
pub const FRAME_QUANTITIES: [Quantity; 6] = [
    Quantity::Voltage,
    Quantity::Current,
    Quantity::Displacement,
    Quantity::Velocity,
    Quantity::Pressure,
    Quantity::TemperatureRise,
];

/// The values of `f` in the order of [`FRAME_QUANTITIES`] (SI).
pub fn frame_values(f: &Frame) -> [f64; 6] {
    [
        f.voltage,
        f.current,
        f.displacement,
        f.velocity,
        f.pressure,
        f.temperature_rise,
    ]
}

/// The `[setup]` of a bundle rendered from `speaker`: enclosure, ambient temperature and the
/// microphone distance of the pressure.
pub fn rendered_setup(speaker: &Speaker) -> Setup {
    Setup {
        enclosure: Some(speaker.enclosure.key().to_string()),
        ambient_temperature_c: Some(speaker.ambient_c),
        mic_distance_m: Some(speaker.mic_distance_m),
    }
}

/// A bundle holding voltage, current, displacement, velocity, pressure (at the speaker's
/// `mic_distance_m`) and temperature rise from rendered frames.
pub fn bundle_from_frames(
    name: &str,
    sample_rate_hz: u32,
    speaker: &Speaker,
    frames: &[Frame],
) -> Bundle {
    let mut b = Bundle::new(name, sample_rate_hz);
    b.setup = rendered_setup(speaker);
    for (k, q) in FRAME_QUANTITIES.into_iter().enumerate() {
        b.push(q, frames.iter().map(|f| frame_values(f)[k]).collect());
    }
    b
}

/// A drive WAV read block by block: samples normalised to full scale (integer formats to
/// [-1, 1)), several channels mixed to mono by averaging, non-finite samples refused with
/// their position.
pub struct DriveWavReader {
    reader: hound::WavReader<BufReader<File>>,
    /// The data a block at a time where its layout allows ([`super::pcm`]); else `reader`.
    blocks: Option<DataBlocks>,
    path: std::path::PathBuf,
    /// `None`: float samples; `Some(s)`: integers times `s`.
    int_scale: Option<f32>,
    channels: usize,
    /// Samples (all channels) read so far.
    read: usize,
    /// The samples of the block being read (all channels, normalised).
    block: Vec<f32>,
}

impl DriveWavReader {
    /// Opens `path` (reads the header only).
    pub fn open(path: &std::path::Path) -> Result<DriveWavReader, FileError> {
        let reader = hound::WavReader::open(path)
            .map_err(|e| FileError::new(path, format!("cannot read WAV: {e}")))?;
        let blocks = DataBlocks::open(path)
            .map_err(|e| FileError::new(path, format!("cannot read WAV: {e}")))?;
        let spec = reader.spec();
        let int_scale = match spec.sample_format {
            hound::SampleFormat::Float => None,
            hound::SampleFormat::Int => {
                Some(1.0 / (1u64 << (spec.bits_per_sample.clamp(1, 32) - 1)) as f32)
            }
        };
        Ok(DriveWavReader {
            reader,
            blocks,
            path: path.to_path_buf(),
            int_scale,
            channels: spec.channels.max(1) as usize,
            read: 0,
            block: Vec::new(),
        })
    }

    /// Sample rate (Hz).
    pub fn sample_rate_hz(&self) -> u32 {
        self.reader.spec().sample_rate
    }

    /// Frames in the file (samples per channel), from its header.
    pub fn frames(&self) -> u64 {
        u64::from(self.reader.duration())
    }

    /// Channels in the file (mixed to mono).
    pub fn channels(&self) -> u16 {
        self.reader.spec().channels
    }

    /// Fills `out` with the next mono frames; returns how many (fewer than `out.len()` only
    /// at the end of the file). Allocates when a block is longer than any before it.
    pub fn fill(&mut self, out: &mut [f32]) -> Result<usize, FileError> {
        let ch = self.channels;
        let want = out.len() * ch;
        // The block's samples through one iterator (normalised), then checked and mixed; a
        // read error after a non-finite sample of the same block comes second, as it would
        // sample by sample.
        self.block.clear();
        let failed = match (&mut self.blocks, self.int_scale) {
            (Some(b), k) => b
                .read(want, k.unwrap_or(1.0), &mut self.block)
                .map(|e| e.to_string()),
            (None, None) => collect(
                self.reader.samples::<f32>().take(want),
                &mut self.block,
                |v| v,
            ),
            (None, Some(k)) => collect(
                self.reader.samples::<i32>().take(want),
                &mut self.block,
                |v| v as f32 * k,
            ),
        };
        if let Some(j) = self.block.iter().position(|v| !v.is_finite()) {
            let k = self.read + j;
            return Err(FileError::new(
                &self.path,
                format!("sample {k} (frame {}) is not finite", k / ch),
            ));
        }
        if let Some(e) = failed {
            return Err(FileError::new(&self.path, e));
        }
        self.read += self.block.len();
        if ch == 1 {
            out[..self.block.len()].copy_from_slice(&self.block);
        } else {
            // A truncated last frame is averaged over every channel.
            for (o, frame) in out.iter_mut().zip(self.block.chunks(ch)) {
                *o = frame.iter().fold(0.0f32, |sum, v| sum + v) / ch as f32;
            }
        }
        Ok(self.block.len().div_ceil(ch))
    }
}

/// Pushes `to_f32` of each sample onto `block` up to the first read error, which it returns.
fn collect<S>(
    samples: impl Iterator<Item = Result<S, hound::Error>>,
    block: &mut Vec<f32>,
    to_f32: impl Fn(S) -> f32,
) -> Option<String> {
    for s in samples {
        match s {
            Ok(v) => block.push(to_f32(v)),
            Err(e) => return Some(e.to_string()),
        }
    }
    None
}

/// A WAV for use as drive signal, whole ([`DriveWavReader`] read to the end; the memory
/// follows the samples actually read, not the length the header claims). Returns the samples,
/// the sample rate and the number of channels that were mixed.
pub fn read_drive_wav(path: &std::path::Path) -> Result<(Vec<f32>, u32, u16), FileError> {
    let mut r = DriveWavReader::open(path)?;
    let mut mono = Vec::new();
    let mut block = [0.0f32; 4096];
    loop {
        let k = r.fill(&mut block)?;
        mono.extend_from_slice(&block[..k]);
        if k < block.len() {
            return Ok((mono, r.sample_rate_hz(), r.channels()));
        }
    }
}
