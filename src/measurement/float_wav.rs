//! A 32-bit float WAV written a block at a time: the same bytes `hound::WavWriter` writes for
//! the same channels, rate and samples (a WAVE_FORMAT_EXTENSIBLE header of 68 bytes, the
//! interleaved little-endian samples; the test below holds it to hound), without hound's
//! per-sample dispatch, which cost a long render more than the WAV is worth (docs/speed.md,
//! "`render`"). Reading stays with hound.
//!
//! Not for the audio thread (allocates its buffer, does I/O).

use std::io::{self, Seek, SeekFrom, Write};

/// Bytes of the header before the samples (RIFF, WAVE, a 40-byte `fmt ` chunk, `data`).
const HEADER_BYTES: u32 = 68;

/// Offset of the `data` chunk's length field.
const DATA_LEN_OFFSET: u64 = 64;

/// Samples collected before they go to the writer (64 KiB).
const BUFFER_SAMPLES: usize = 1 << 14;

/// KSDATAFORMAT_SUBTYPE_IEEE_FLOAT, the sub-format GUID of float samples (ksmedia.h).
const SUBTYPE_IEEE_FLOAT: [u8; 16] = [
    0x03, 0x00, 0x00, 0x00, 0x00, 0x00, 0x10, 0x00, 0x80, 0x00, 0x00, 0xaa, 0x00, 0x38, 0x9b, 0x71,
];

/// Why [`FloatWavWriter::push`] refused samples.
#[derive(Debug)]
pub(crate) enum Refused {
    /// Sample `index` of the pushed ones is NaN or infinite as f32 (a float WAV could hold
    /// it; nothing downstream can read it).
    NotFinite { index: usize },
    /// Writing failed.
    Io(io::Error),
}

impl std::fmt::Display for Refused {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Refused::NotFinite { index } => write!(f, "sample {index} is not finite"),
            Refused::Io(e) => e.fmt(f),
        }
    }
}

/// An interleaved 32-bit float WAV being written to `W` (see the module docs).
pub(crate) struct FloatWavWriter<W: Write + Seek> {
    out: W,
    /// Samples not yet handed to `out`: the first `filled` of it.
    buffer: Box<[f32]>,
    filled: usize,
    bytes: Vec<u8>,
    channels: u16,
    /// Sample bytes handed to `out` so far (not counting `buffer`).
    written_bytes: u64,
}

impl<W: Write + Seek> FloatWavWriter<W> {
    /// Writes the header for `channels` channels (1 or more) at `sample_rate_hz` to `out`,
    /// which must be at offset 0.
    pub(crate) fn new(mut out: W, channels: u16, sample_rate_hz: u32) -> io::Result<Self> {
        if channels == 0 {
            return Err(io::Error::other("a WAV needs at least one channel"));
        }
        let block_align = 4 * u32::from(channels);
        let bytes_per_s = sample_rate_hz
            .checked_mul(block_align)
            .ok_or_else(|| io::Error::other("the sample rate is too high for a WAV header"))?;
        let mut h = Vec::with_capacity(HEADER_BYTES as usize);
        h.extend_from_slice(b"RIFF");
        h.extend_from_slice(&0u32.to_le_bytes()); // file size − 8, set by `finish`
        h.extend_from_slice(b"WAVEfmt ");
        h.extend_from_slice(&40u32.to_le_bytes());
        h.extend_from_slice(&0xfffeu16.to_le_bytes()); // WAVE_FORMAT_EXTENSIBLE
        h.extend_from_slice(&channels.to_le_bytes());
        h.extend_from_slice(&sample_rate_hz.to_le_bytes());
        h.extend_from_slice(&bytes_per_s.to_le_bytes());
        h.extend_from_slice(&(block_align as u16).to_le_bytes());
        h.extend_from_slice(&32u16.to_le_bytes()); // container bits
        h.extend_from_slice(&22u16.to_le_bytes()); // cbSize
        h.extend_from_slice(&32u16.to_le_bytes()); // valid bits
        h.extend_from_slice(&channel_mask(channels).to_le_bytes());
        h.extend_from_slice(&SUBTYPE_IEEE_FLOAT);
        h.extend_from_slice(b"data");
        h.extend_from_slice(&0u32.to_le_bytes()); // data size, set by `finish`
        debug_assert_eq!(h.len(), HEADER_BYTES as usize);
        out.write_all(&h)?;
        Ok(FloatWavWriter {
            out,
            buffer: vec![0.0; BUFFER_SAMPLES].into_boxed_slice(),
            filled: 0,
            bytes: Vec::with_capacity(4 * BUFFER_SAMPLES),
            channels,
            written_bytes: 0,
        })
    }

    /// Appends samples (the channels interleave in the order they are pushed).
    #[inline]
    pub(crate) fn push(&mut self, samples: &[f32]) -> Result<(), Refused> {
        self.push_with(samples, |s| s)
    }

    /// Appends samples, each rounded to f32.
    #[inline]
    pub(crate) fn push_f64(&mut self, samples: &[f64]) -> Result<(), Refused> {
        self.push_with(samples, |s| s as f32)
    }

    /// Converts into the buffer and checks what it converted in one pass; a chunk with a
    /// non-finite sample is not kept (the ones before it may be: the file is to be dropped).
    #[inline]
    fn push_with<T: Copy>(
        &mut self,
        samples: &[T],
        to_f32: impl Fn(T) -> f32,
    ) -> Result<(), Refused> {
        for (c, chunk) in samples.chunks(BUFFER_SAMPLES).enumerate() {
            if self.filled + chunk.len() > BUFFER_SAMPLES {
                self.drain().map_err(Refused::Io)?;
            }
            let end = self.filled + chunk.len();
            let mut bad = false;
            for (d, s) in self.buffer[self.filled..end].iter_mut().zip(chunk) {
                *d = to_f32(*s);
                bad |= !d.is_finite();
            }
            if bad {
                let slot = &self.buffer[self.filled..end];
                let at = slot.iter().position(|d| !d.is_finite()).unwrap_or(0);
                return Err(Refused::NotFinite {
                    index: c * BUFFER_SAMPLES + at,
                });
            }
            self.filled = end;
        }
        Ok(())
    }

    /// Hands the buffer to the writer; refuses to pass the 4 GiB a RIFF length can count
    /// (hound would wrap its count and write a file that lies about its length).
    fn drain(&mut self) -> io::Result<()> {
        let total = self.written_bytes + 4 * self.filled as u64;
        if total > u64::from(u32::MAX - (HEADER_BYTES - 8)) {
            return Err(io::Error::other(
                "the WAV would pass 4 GiB, the most a RIFF file can hold: render less, \
                 or at a lower rate",
            ));
        }
        self.bytes.resize(4 * self.filled, 0);
        for (b, s) in self
            .bytes
            .chunks_exact_mut(4)
            .zip(&self.buffer[..self.filled])
        {
            b.copy_from_slice(&s.to_le_bytes());
        }
        self.out.write_all(&self.bytes)?;
        self.written_bytes = total;
        self.filled = 0;
        Ok(())
    }

    /// Writes what is buffered and the lengths into the header; returns the writer (flushed).
    /// Refuses an unfinished frame (samples not a multiple of the channels).
    pub(crate) fn finish(mut self) -> io::Result<W> {
        self.drain()?;
        let frame_bytes = 4 * u64::from(self.channels);
        if self.written_bytes % frame_bytes != 0 {
            return Err(io::Error::other(
                "the last frame is unfinished (samples not a multiple of the channels)",
            ));
        }
        let data = self.written_bytes as u32; // ≤ u32::MAX − 60 (`drain`)
        self.out.seek(SeekFrom::Start(4))?;
        self.out
            .write_all(&(data + HEADER_BYTES - 8).to_le_bytes())?;
        self.out.seek(SeekFrom::Start(DATA_LEN_OFFSET))?;
        self.out.write_all(&data.to_le_bytes())?;
        self.out.seek(SeekFrom::End(0))?;
        self.out.flush()?;
        Ok(self.out)
    }
}

/// The most frames a float WAV of `channels` channels can hold (the RIFF length is 32 bits).
pub fn max_float_wav_frames(channels: u16) -> u64 {
    u64::from(u32::MAX - (HEADER_BYTES - 8)) / (4 * u64::from(channels.max(1)))
}

/// The default speaker mask: one bit per channel, at most the 18 defined positions.
fn channel_mask(channels: u16) -> u32 {
    let assigned = u32::from(channels.min(18));
    ((1u64 << assigned) - 1) as u32
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Cursor;

    fn hound_bytes(channels: u16, rate: u32, samples: &[f32]) -> Vec<u8> {
        let spec = hound::WavSpec {
            channels,
            sample_rate: rate,
            bits_per_sample: 32,
            sample_format: hound::SampleFormat::Float,
        };
        let mut cur = Cursor::new(Vec::new());
        let mut w = hound::WavWriter::new(&mut cur, spec).unwrap();
        for &s in samples {
            w.write_sample(s).unwrap();
        }
        w.finalize().unwrap();
        cur.into_inner()
    }

    fn ours(channels: u16, rate: u32, samples: &[f32]) -> Vec<u8> {
        // In pieces of every size from 1 up, so that pieces straddle the buffer's end.
        let mut w = FloatWavWriter::new(Cursor::new(Vec::new()), channels, rate).unwrap();
        let (mut at, mut size) = (0, 1);
        while at < samples.len() {
            let end = (at + size).min(samples.len());
            w.push(&samples[at..end]).unwrap();
            (at, size) = (end, size * 3 + 1);
        }
        w.finish().unwrap().into_inner()
    }

    /// The independent writer is hound: for mono, the bundle's 6 channels and a 20-channel
    /// file (beyond the 18 speaker positions), over more samples than one buffer holds and
    /// with values beyond ±1, the files are the same bytes, and hound reads ours back.
    #[test]
    fn writes_the_bytes_hound_writes() {
        for (channels, rate) in [(1u16, 48_000u32), (6, 96_000), (20, 44_100)] {
            let n = 3 * BUFFER_SAMPLES + 7 * usize::from(channels);
            let n = n - n % usize::from(channels);
            let samples: Vec<f32> = (0..n)
                .map(|k| (k as f32 * 0.37).sin() * (1.0 + (k % 5) as f32))
                .collect();
            let mine = ours(channels, rate, &samples);
            assert_eq!(
                mine,
                hound_bytes(channels, rate, &samples),
                "{channels} channels"
            );
            let mut r = hound::WavReader::new(Cursor::new(mine)).unwrap();
            assert_eq!(r.spec().channels, channels);
            assert_eq!(r.spec().sample_rate, rate);
            let back: Vec<f32> = r.samples::<f32>().map(Result::unwrap).collect();
            assert_eq!(back, samples);
        }
        assert_eq!(ours(2, 8_000, &[]), hound_bytes(2, 8_000, &[]));
    }

    #[test]
    fn refuses_an_unfinished_frame_and_no_channels() {
        let mut w = FloatWavWriter::new(Cursor::new(Vec::new()), 3, 48_000).unwrap();
        w.push(&[1.0]).unwrap();
        assert!(w.finish().is_err());
        let mut w = FloatWavWriter::new(Cursor::new(Vec::new()), 1, 48_000).unwrap();
        let mut samples = vec![0.5f64; BUFFER_SAMPLES + 9];
        samples[BUFFER_SAMPLES + 4] = 1e39; // finite in f64, infinite in f32
        let refused = w.push_f64(&samples);
        assert!(
            matches!(refused, Err(Refused::NotFinite { index }) if index == BUFFER_SAMPLES + 4)
        );
        assert!(FloatWavWriter::new(Cursor::new(Vec::new()), 0, 48_000).is_err());
    }

    /// A file about to pass 4 GiB is refused before it lies about its length, and
    /// [`max_float_wav_frames`] is the last frame count it takes.
    #[test]
    fn refuses_to_pass_the_riff_limit() {
        let max = max_float_wav_frames(6);
        let mut w = FloatWavWriter::new(Cursor::new(Vec::new()), 6, 48_000).unwrap();
        w.written_bytes = 24 * (max - 1);
        assert!(w.push(&[0.0; 6]).is_ok() && w.drain().is_ok());
        assert!(w.push(&[0.0; 6]).is_ok() && w.drain().is_err());
        let mut w = FloatWavWriter::new(Cursor::new(Vec::new()), 1, 48_000).unwrap();
        w.written_bytes = u64::from(u32::MAX) - 1_000;
        let refused = w.push(&[0.5; BUFFER_SAMPLES]).is_err() || w.finish().is_err();
        assert!(refused);
        let mut w = FloatWavWriter::new(Cursor::new(Vec::new()), 1, 48_000).unwrap();
        w.written_bytes = u64::from(u32::MAX - 60) - 4 * BUFFER_SAMPLES as u64;
        assert!(w.push(&[0.5; BUFFER_SAMPLES]).is_ok());
    }
}
