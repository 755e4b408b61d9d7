//! A WAV's data chunk decoded a block at a time, for the layouts a drive comes in (32-bit
//! float, 16-, 24- and 32-bit integers each in its own width). hound reads and checks the
//! header (`WavReader::new`, then `into_inner` at the first data byte); its reader of one sample at a time
//! cost `render --input` more than the engine's 10 % (docs/speed.md, "`render`"). The values
//! are hound's (`WavReader::samples`), held to it in a test; other layouts stay with hound.
//!
//! Not for the audio thread (I/O, allocates its byte buffer).

use std::fs::File;
use std::io::{self, BufReader, Read, Seek, SeekFrom};
use std::path::Path;

use hound::SampleFormat;

/// How the samples are stored.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Layout {
    F32,
    I16,
    I24,
    I32,
}

impl Layout {
    fn bytes(self) -> usize {
        match self {
            Layout::I16 => 2,
            Layout::I24 => 3,
            Layout::F32 | Layout::I32 => 4,
        }
    }
}

/// The data chunk of one WAV, read from its first sample on.
pub(crate) struct DataBlocks {
    data: BufReader<File>,
    layout: Layout,
    /// Samples (all channels) the header says are still to come.
    left: u64,
    bytes: Vec<u8>,
}

impl DataBlocks {
    /// The data of `path`, or `None` when its layout is not one of these (hound reads it).
    pub(crate) fn open(path: &Path) -> hound::Result<Option<DataBlocks>> {
        // hound checks the header and stops at the first byte of the data chunk; the four
        // bytes before it are the chunk's length, which gives the width of a sample.
        let reader = hound::WavReader::new(BufReader::new(File::open(path)?))?;
        let (spec, samples) = (reader.spec(), u64::from(reader.len()));
        let mut data = reader.into_inner();
        let start = data.stream_position()?;
        let Some(len_at) = start.checked_sub(4) else {
            return Ok(None);
        };
        data.seek(SeekFrom::Start(len_at))?;
        let mut len = [0u8; 4];
        data.read_exact(&mut len)?;
        let data_bytes = u64::from(u32::from_le_bytes(len));
        let layout = match (spec.sample_format, spec.bits_per_sample) {
            (SampleFormat::Float, 32) => Layout::F32,
            (SampleFormat::Int, 16) => Layout::I16,
            (SampleFormat::Int, 24) => Layout::I24,
            (SampleFormat::Int, 32) => Layout::I32,
            _ => return Ok(None),
        };
        // A sample in a wider container (24 bits in 4 bytes) stays with hound.
        if data_bytes != samples * layout.bytes() as u64 {
            return Ok(None);
        }
        Ok(Some(DataBlocks {
            data,
            layout,
            left: samples,
            bytes: Vec::new(),
        }))
    }

    /// Appends up to `n` more samples to `out`: floats as stored, integers times `int_scale`.
    /// Returns the read error that cut the block short (a file shorter than its header
    /// says), after the samples before it.
    pub(crate) fn read(
        &mut self,
        n: usize,
        int_scale: f32,
        out: &mut Vec<f32>,
    ) -> Option<io::Error> {
        let width = self.layout.bytes();
        let want = (n as u64).min(self.left);
        self.bytes.clear();
        let got = (&mut self.data)
            .take(want * width as u64)
            .read_to_end(&mut self.bytes);
        let chunks = self.bytes.chunks_exact(width);
        match self.layout {
            Layout::F32 => out.extend(chunks.map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))),
            Layout::I16 => {
                out.extend(chunks.map(|b| f32::from(i16::from_le_bytes([b[0], b[1]])) * int_scale))
            }
            // Sign-extended from bit 23, as hound's `read_le_i24`.
            Layout::I24 => out.extend(
                chunks.map(|b| (i32::from_le_bytes([0, b[0], b[1], b[2]]) >> 8) as f32 * int_scale),
            ),
            Layout::I32 => out.extend(
                chunks.map(|b| i32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f32 * int_scale),
            ),
        }
        let whole = (self.bytes.len() / width) as u64;
        self.left -= whole;
        match got {
            Err(e) => Some(e),
            Ok(_) if whole < want => {
                self.left = 0;
                // hound's words for a file shorter than its header says.
                Some(io::Error::other("Failed to read enough bytes."))
            }
            Ok(_) => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(path: &Path, format: SampleFormat, bits: u16, channels: u16, n: usize) {
        let spec = hound::WavSpec {
            channels,
            sample_rate: 48_000,
            bits_per_sample: bits,
            sample_format: format,
        };
        let mut w = hound::WavWriter::create(path, spec).unwrap();
        let full = (1i64 << (bits - 1)) as f64;
        for k in 0..n * usize::from(channels) {
            // Both signs, zero, and the extremes of the integer range.
            let u = ((k as f64 * 0.731).sin() * 1.01).clamp(-1.0, 1.0);
            match format {
                SampleFormat::Float => w.write_sample((u * 3.0) as f32).unwrap(),
                SampleFormat::Int => {
                    let v = (u * full).round().clamp(-full, full - 1.0) as i32;
                    w.write_sample(v).unwrap()
                }
            }
        }
        w.finalize().unwrap();
    }

    /// hound's own reader is the oracle: the same values, integers scaled the same way.
    fn by_hound(path: &Path, int_scale: f32) -> (Vec<f32>, Option<String>) {
        let mut r = hound::WavReader::open(path).unwrap();
        let float = r.spec().sample_format == SampleFormat::Float;
        let mut out = Vec::new();
        let mut failed = None;
        if float {
            for s in r.samples::<f32>() {
                match s {
                    Ok(v) => out.push(v),
                    Err(e) => {
                        failed = Some(e.to_string());
                        break;
                    }
                }
            }
        } else {
            for s in r.samples::<i32>() {
                match s {
                    Ok(v) => out.push(v as f32 * int_scale),
                    Err(e) => {
                        failed = Some(e.to_string());
                        break;
                    }
                }
            }
        }
        (out, failed)
    }

    fn by_blocks(path: &Path, int_scale: f32) -> (Vec<f32>, Option<String>) {
        let mut b = DataBlocks::open(path).unwrap().expect("a block layout");
        let mut out = Vec::new();
        for size in [1usize, 5, 4_096, 3].iter().cycle() {
            let before = out.len();
            if let Some(e) = b.read(*size, int_scale, &mut out) {
                return (out, Some(e.to_string()));
            }
            if out.len() == before {
                return (out, None);
            }
        }
        unreachable!()
    }

    #[test]
    fn decodes_what_hound_decodes_and_leaves_other_layouts_to_it() {
        let dir = std::env::temp_dir().join(format!("voicecoil-pcm-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        for (format, bits, channels) in [
            (SampleFormat::Float, 32, 1),
            (SampleFormat::Int, 16, 2),
            (SampleFormat::Int, 24, 3),
            (SampleFormat::Int, 32, 1),
        ] {
            let path = dir.join(format!("{bits}-{channels}.wav"));
            write(&path, format, bits, channels, 9_001);
            let scale = 1.0 / (1u64 << (bits - 1)) as f32;
            let (want, none) = by_hound(&path, scale);
            assert!(none.is_none());
            assert_eq!(want.len(), 9_001 * usize::from(channels));
            assert_eq!(by_blocks(&path, scale), (want.clone(), None), "{bits} bits");
            // Cut mid-sample: the samples before the cut, then the same error.
            let mut bytes = std::fs::read(&path).unwrap();
            bytes.truncate(bytes.len() - 4_000 - 1);
            let cut = dir.join(format!("{bits}-{channels}-cut.wav"));
            std::fs::write(&cut, bytes).unwrap();
            let (want, failed) = by_hound(&cut, scale);
            assert!(failed.is_some());
            assert_eq!(by_blocks(&cut, scale), (want, failed), "{bits} bits, cut");
        }
        let eight = dir.join("8.wav");
        write(&eight, SampleFormat::Int, 8, 1, 100);
        assert!(DataBlocks::open(&eight).unwrap().is_none());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
