//! Writing a bundle (or a listening WAV) as it is produced, in bounded memory, and atomically:
//! the WAV and the manifest go to temporary files in the destination folder and are renamed
//! into place only when both are complete, so a run that fails (disk full, a bad sample, an
//! interrupted render) leaves the previous result intact and no partial file behind.
//!
//! [`BundleWriter`] writes the format of [`super::Bundle::write`] (one multi-channel 32-bit
//! float WAV `<stem>.wav` beside the manifest, SI units, scale 1) one frame at a time;
//! [`ListeningWavWriter`] writes a mono float WAV and peak-normalises it in place at the end.
//! Neither holds more than its file buffers.

use std::fs::OpenOptions;
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use super::atomic::{check_target, commit_all, AtomicWriteError, Staged};
use super::bundle::{check_rate, check_setup};
use super::error::{BundleError, Problem, WavWriteError};
use super::float_wav::{FloatWavWriter, Refused};
use super::manifest::{ManifestDoc, SetupDoc, SignalDoc};
use super::wav::LISTENING_PEAK;
use super::{Quantity, Setup, FORMAT};

/// A refused or failed file write as a bundle's problem.
fn write(e: AtomicWriteError) -> Problem {
    Problem::Write(e.reason)
}

/// The manifest of a bundle whose signals are the channels of one WAV, in order, SI units,
/// scale 1.
pub(super) fn manifest_doc(
    name: &str,
    sample_rate_hz: u32,
    note: Option<String>,
    setup: &Setup,
    quantities: &[Quantity],
    wav_name: &str,
) -> ManifestDoc {
    ManifestDoc {
        format: FORMAT.to_string(),
        name: name.to_string(),
        sample_rate: sample_rate_hz,
        note,
        setup: SetupDoc {
            enclosure: setup.enclosure.clone(),
            ambient_temperature_c: setup.ambient_temperature_c,
            mic_distance_m: setup.mic_distance_m,
        },
        signals: quantities
            .iter()
            .enumerate()
            .map(|(i, q)| SignalDoc {
                quantity: q.key().to_string(),
                file: wav_name.to_string(),
                channel: Some(i as u32),
                unit: q.si_unit().key().to_string(),
                scale: Some(1.0),
            })
            .collect(),
    }
}

/// The WAV beside a manifest: `<stem>.wav`, refused if it is the manifest itself.
pub(super) fn wav_beside(manifest: &Path) -> Result<(String, PathBuf), Problem> {
    let stem = manifest
        .file_stem()
        .and_then(|s| s.to_str())
        .ok_or_else(|| Problem::Write("the path has no UTF-8 file name".into()))?;
    let wav_name = format!("{stem}.wav");
    let wav_path = manifest.with_file_name(&wav_name);
    if wav_path == manifest {
        return Err(Problem::Write(
            "the manifest path must not end in .wav".into(),
        ));
    }
    Ok((wav_name, wav_path))
}

/// A bundle written frame by frame (see the module docs).
pub struct BundleWriter {
    manifest: PathBuf,
    name: String,
    sample_rate_hz: u32,
    setup: Setup,
    quantities: Vec<Quantity>,
    wav_name: String,
    wav_path: PathBuf,
    /// `None` once [`BundleWriter::finish`] took it.
    writer: Option<FloatWavWriter<Staged>>,
    frames: usize,
}

impl BundleWriter {
    /// Starts a bundle at `manifest_path` with one signal per entry of `quantities` (voltage
    /// among them, none twice), checking the rate and the setup as [`super::Bundle::write`]
    /// does. Creates the folder; writes nothing under the final names yet.
    pub fn create(
        manifest_path: impl AsRef<Path>,
        name: &str,
        sample_rate_hz: u32,
        setup: Setup,
        quantities: &[Quantity],
    ) -> Result<BundleWriter, BundleError> {
        let manifest = manifest_path.as_ref();
        let fail = |field: String, file: &Path, p: Problem| BundleError {
            manifest: manifest.to_path_buf(),
            field,
            file: file.to_path_buf(),
            problem: p,
        };
        check_rate(sample_rate_hz).map_err(|p| fail("sample_rate".into(), manifest, p))?;
        check_setup(&setup).map_err(|(f, p)| fail(f, manifest, p))?;
        for (i, q) in quantities.iter().enumerate() {
            if let Some(first) = quantities[..i].iter().position(|o| o == q) {
                let p = Problem::DuplicateQuantity {
                    quantity: *q,
                    first,
                };
                return Err(fail(format!("signal[{i}].quantity"), manifest, p));
            }
        }
        if !quantities.contains(&Quantity::Voltage) {
            return Err(fail("signal".into(), manifest, Problem::MissingVoltage));
        }
        let (wav_name, wav_path) =
            wav_beside(manifest).map_err(|p| fail("manifest".into(), manifest, p))?;
        check_target(manifest).map_err(|e| fail("manifest".into(), manifest, write(e)))?;
        let channels = u16::try_from(quantities.len()).unwrap_or(u16::MAX);
        let writer = Staged::create(&wav_path)
            .map_err(write)
            .and_then(|w| {
                FloatWavWriter::new(w, channels, sample_rate_hz)
                    .map_err(|e| Problem::Write(e.to_string()))
            })
            .map_err(|p| fail("signal".into(), &wav_path, p))?;
        Ok(BundleWriter {
            manifest: manifest.to_path_buf(),
            name: name.to_string(),
            sample_rate_hz,
            setup,
            quantities: quantities.to_vec(),
            wav_name,
            wav_path,
            writer: Some(writer),
            frames: 0,
        })
    }

    fn fail(&self, field: String, p: Problem) -> BundleError {
        BundleError {
            manifest: self.manifest.clone(),
            field,
            file: self.wav_path.clone(),
            problem: p,
        }
    }

    /// Appends one frame: one SI value per signal, in the order given to
    /// [`BundleWriter::create`] (values beyond the signals are ignored). Refuses a non-finite
    /// value or one beyond the float range of the WAV (naming the signal and the sample).
    pub fn push(&mut self, values: &[f64]) -> Result<(), BundleError> {
        self.push_frames(&values[..values.len().min(self.quantities.len())])
    }

    /// Appends whole frames, interleaved (frame after frame, each as for
    /// [`BundleWriter::push`]): the way to write a block, one check and one conversion
    /// for all of it. Refuses what `push` refuses, and a length that is not whole frames.
    pub fn push_frames(&mut self, interleaved: &[f64]) -> Result<(), BundleError> {
        let channels = self.quantities.len();
        if interleaved.len() % channels != 0 {
            let why = format!(
                "{} values are not whole frames of {channels}",
                interleaved.len()
            );
            return Err(self.fail("signal".into(), Problem::Write(why)));
        }
        match self.writer.as_mut().map(|w| w.push_f64(interleaved)) {
            Some(Err(Refused::NotFinite { .. })) => return Err(self.refused(interleaved)),
            Some(Err(Refused::Io(e))) => {
                return Err(self.fail("signal".into(), Problem::Write(e.to_string())))
            }
            Some(Ok(())) | None => {}
        }
        self.frames += interleaved.len() / channels;
        Ok(())
    }

    /// The error for frames with a value the WAV cannot hold (the first such value).
    #[cold]
    fn refused(&self, interleaved: &[f64]) -> BundleError {
        let channels = self.quantities.len();
        let bad = interleaved.iter().position(|v| !(*v as f32).is_finite());
        let (k, v) = bad.map_or((0, f64::NAN), |k| (k, interleaved[k]));
        let p = if v.is_finite() {
            Problem::OutOfRange {
                value: v.to_string(),
                why: "beyond the 32-bit float range of the WAV",
            }
        } else {
            Problem::NonFinite {
                index: self.frames + k / channels,
                value: v,
            }
        };
        self.fail(format!("signal[{}]", k % channels), p)
    }

    /// Completes the WAV, writes the manifest (with `note`), and renames both into place (WAV
    /// first). Refuses an empty bundle. Returns the number of frames.
    pub fn finish(mut self, note: Option<String>) -> Result<usize, BundleError> {
        if self.frames == 0 {
            return Err(self.fail("signal[0]".into(), Problem::Empty));
        }
        let wav = match self.writer.take().map(FloatWavWriter::finish) {
            Some(Ok(w)) => w,
            Some(Err(e)) => return Err(self.fail("signal".into(), Problem::Write(e.to_string()))),
            None => return Err(self.fail("signal".into(), Problem::Write("finished".into()))),
        };
        let doc = manifest_doc(
            &self.name,
            self.sample_rate_hz,
            note,
            &self.setup,
            &self.quantities,
            &self.wav_name,
        );
        let at_manifest = |p: Problem| BundleError {
            manifest: self.manifest.clone(),
            field: "manifest".into(),
            file: self.manifest.clone(),
            problem: p,
        };
        let text = doc
            .to_toml()
            .map_err(|e| at_manifest(Problem::Write(e.to_string())))?;
        let mut manifest = Staged::create(&self.manifest).map_err(|e| at_manifest(write(e)))?;
        manifest
            .write_all(text.as_bytes())
            .map_err(|e| at_manifest(Problem::Write(e.to_string())))?;
        // Both synced, then renamed: the WAV first, so a manifest never names a missing WAV.
        commit_all([wav, manifest]).map_err(|e| {
            if e.path == self.manifest {
                at_manifest(write(e))
            } else {
                self.fail("signal".into(), write(e))
            }
        })?;
        Ok(self.frames)
    }
}

/// A mono 32-bit float WAV written sample by sample, optionally peak-normalised to -1 dBFS
/// when finished (by rescaling the written samples in place, a block at a time).
pub struct ListeningWavWriter {
    path: PathBuf,
    /// `None` once [`ListeningWavWriter::finish`] took it.
    writer: Option<FloatWavWriter<Staged>>,
    peak_normalise: bool,
    peak: f32,
    samples: u64,
}

impl ListeningWavWriter {
    /// Starts the file `path` (refused if it is a directory; its folder is created).
    pub fn create(
        path: impl AsRef<Path>,
        sample_rate_hz: u32,
        peak_normalise: bool,
    ) -> Result<ListeningWavWriter, WavWriteError> {
        let path = path.as_ref();
        let fail = |reason: String| WavWriteError {
            path: path.to_path_buf(),
            reason,
        };
        if sample_rate_hz == 0 {
            return Err(fail("sample rate is 0 Hz".into()));
        }
        let staged = Staged::create(path).map_err(|e| fail(e.reason))?;
        let writer =
            FloatWavWriter::new(staged, 1, sample_rate_hz).map_err(|e| fail(e.to_string()))?;
        Ok(ListeningWavWriter {
            path: path.to_path_buf(),
            writer: Some(writer),
            peak_normalise,
            peak: 0.0,
            samples: 0,
        })
    }

    fn fail(&self, reason: String) -> WavWriteError {
        WavWriteError {
            path: self.path.clone(),
            reason,
        }
    }

    /// Appends samples (any unit); refuses a non-finite one.
    pub fn push(&mut self, samples: &[f32]) -> Result<(), WavWriteError> {
        if let Some(k) = samples.iter().position(|s| !s.is_finite()) {
            let (i, s) = (self.samples + k as u64, samples[k]);
            return Err(self.fail(format!("sample {i} is {s} (NaN or infinite)")));
        }
        self.peak = samples.iter().fold(self.peak, |m, s| m.max(s.abs()));
        if let Some(Err(e)) = self.writer.as_mut().map(|w| w.push(samples)) {
            return Err(self.fail(e.to_string()));
        }
        self.samples += samples.len() as u64;
        Ok(())
    }

    /// Completes the file, normalises it if asked (silence stays silence), and renames it
    /// into place. Returns the gain applied (1.0 when not normalising).
    pub fn finish(mut self) -> Result<f32, WavWriteError> {
        let wav = match self.writer.take().map(FloatWavWriter::finish) {
            Some(Ok(w)) => w,
            Some(Err(e)) => return Err(self.fail(e.to_string())),
            None => return Err(self.fail("finished".into())),
        };
        let gain = if self.peak_normalise && self.peak > 0.0 {
            LISTENING_PEAK / self.peak
        } else {
            1.0
        };
        if gain != 1.0 {
            scale_float_samples(wav.temp_path(), self.samples, gain)
                .map_err(|e| self.fail(format!("normalising: {e}")))?;
        }
        wav.commit().map_err(|e| self.fail(e.reason))?;
        Ok(gain)
    }
}

/// Multiplies the last `samples` little-endian f32 of `path` (the data chunk of a WAV that
/// [`FloatWavWriter`] wrote: it comes last, 4-byte samples need no pad byte) by `gain`, in place.
fn scale_float_samples(path: &Path, samples: u64, gain: f32) -> std::io::Result<()> {
    let mut f = OpenOptions::new().read(true).write(true).open(path)?;
    let len = f.metadata()?.len();
    let start = len
        .checked_sub(4 * samples)
        .ok_or_else(|| std::io::Error::other("the file is shorter than its samples"))?;
    let mut buf = vec![0u8; 1 << 16];
    let mut at = start;
    while at < len {
        let n = ((len - at) as usize).min(buf.len());
        f.seek(SeekFrom::Start(at))?;
        f.read_exact(&mut buf[..n])?;
        for b in buf[..n].chunks_exact_mut(4) {
            let v = f32::from_le_bytes([b[0], b[1], b[2], b[3]]) * gain;
            b.copy_from_slice(&v.to_le_bytes());
        }
        f.seek(SeekFrom::Start(at))?;
        f.write_all(&buf[..n])?;
        at += n as u64;
    }
    f.sync_data()
}
