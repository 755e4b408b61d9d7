//! Engine output ⇄ bundle: every signal the model predicts, ready to write or compare; and the
//! drive WAV of `render --input`, whole or block by block.

use super::error::FileError;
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
    path: std::path::PathBuf,
    /// `None`: float samples; `Some(s)`: integers times `s`.
    int_scale: Option<f32>,
    channels: usize,
    /// Samples (all channels) read so far.
    read: usize,
}

impl DriveWavReader {
    /// Opens `path` (reads the header only).
    pub fn open(path: &std::path::Path) -> Result<DriveWavReader, FileError> {
        let reader = hound::WavReader::open(path)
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
            path: path.to_path_buf(),
            int_scale,
            channels: spec.channels.max(1) as usize,
            read: 0,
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

    /// The next sample of the file, normalised; `None` at the end.
    fn next_sample(&mut self) -> Result<Option<f32>, FileError> {
        let path = &self.path;
        let v = match self.int_scale {
            None => self.reader.samples::<f32>().next().transpose(),
            Some(s) => self
                .reader
                .samples::<i32>()
                .next()
                .transpose()
                .map(|o| o.map(|v| v as f32 * s)),
        }
        .map_err(|e| FileError::new(path, e))?;
        if let Some(v) = v {
            if !v.is_finite() {
                let k = self.read;
                return Err(FileError::new(
                    path,
                    format!("sample {k} (frame {}) is not finite", k / self.channels),
                ));
            }
            self.read += 1;
        }
        Ok(v)
    }

    /// Fills `out` with the next mono frames; returns how many (fewer than `out.len()` only
    /// at the end of the file).
    pub fn fill(&mut self, out: &mut [f32]) -> Result<usize, FileError> {
        let ch = self.channels;
        for (n, o) in out.iter_mut().enumerate() {
            let mut sum = 0.0f32;
            for c in 0..ch {
                match self.next_sample()? {
                    Some(v) => sum += v,
                    None if c == 0 => return Ok(n),
                    None => break, // a truncated last frame: averaged over every channel
                }
            }
            *o = sum / ch as f32;
        }
        Ok(out.len())
    }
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
