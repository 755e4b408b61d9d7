//! Writing a bundle (or a listening WAV) as it is produced, in bounded memory, and atomically:
//! the WAV and the manifest go to temporary files in the destination folder and are renamed
//! into place only when both are complete, so a run that fails (disk full, a bad sample, an
//! interrupted render) leaves the previous result intact and no partial file behind.
//!
//! [`BundleWriter`] writes the format of [`super::Bundle::write`] (one multi-channel 32-bit
//! float WAV `<stem>.wav` beside the manifest, SI units, scale 1) one frame at a time;
//! [`ListeningWavWriter`] writes a mono float WAV and peak-normalises it in place at the end.
//! Neither holds more than its file buffers.

use std::fs::{self, File, OpenOptions};
use std::io::{BufWriter, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use hound::{SampleFormat, WavSpec, WavWriter};

use super::bundle::{check_rate, check_setup};
use super::error::{BundleError, Problem, WavWriteError};
use super::manifest::{ManifestDoc, SetupDoc, SignalDoc};
use super::wav::LISTENING_PEAK;
use super::{Quantity, Setup, FORMAT};

/// A file being written under a temporary name beside its destination; removed on drop
/// unless [`Staged::commit`] renamed it into place.
struct Staged {
    temp: PathBuf,
    target: PathBuf,
    committed: bool,
}

impl Staged {
    /// `.<name>.<pid>.tmp` in the folder of `target`.
    fn beside(target: &Path) -> Staged {
        let name = target
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let temp = target.with_file_name(format!(".{name}.{}.tmp", std::process::id()));
        Staged {
            temp,
            target: target.to_path_buf(),
            committed: false,
        }
    }

    fn commit(&mut self) -> std::io::Result<()> {
        fs::rename(&self.temp, &self.target)?;
        self.committed = true;
        Ok(())
    }
}

impl Drop for Staged {
    fn drop(&mut self) {
        if !self.committed {
            let _ = fs::remove_file(&self.temp);
        }
    }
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

/// Why [`prepare_destination`] refused a destination; the caller names the destination.
#[derive(Debug, thiserror::Error)]
enum DestinationError {
    /// The destination is a folder (`DIR/`, or an existing directory).
    #[error("is a directory; give a file name")]
    IsDirectory,
    /// The folder it is in could not be created.
    #[error("{}: {source}", .folder.display())]
    CreateFolder {
        /// The folder.
        folder: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
}

/// Refuses a destination that is a folder (`DIR/`, or an existing directory), and creates the
/// folder it is in.
fn prepare_destination(path: &Path) -> Result<(), DestinationError> {
    let text = path.as_os_str().to_string_lossy();
    if path.is_dir() || text.ends_with('/') || text.ends_with(std::path::MAIN_SEPARATOR) {
        return Err(DestinationError::IsDirectory);
    }
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        fs::create_dir_all(parent).map_err(|source| DestinationError::CreateFolder {
            folder: parent.to_path_buf(),
            source,
        })?;
    }
    Ok(())
}

/// A bundle written frame by frame (see the module docs).
pub struct BundleWriter {
    manifest: PathBuf,
    name: String,
    sample_rate_hz: u32,
    setup: Setup,
    quantities: Vec<Quantity>,
    wav_name: String,
    wav: Staged,
    writer: Option<WavWriter<BufWriter<File>>>,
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
        prepare_destination(manifest)
            .map_err(|e| fail("manifest".into(), manifest, Problem::Write(e.to_string())))?;
        let spec = WavSpec {
            channels: u16::try_from(quantities.len()).unwrap_or(u16::MAX),
            sample_rate: sample_rate_hz,
            bits_per_sample: 32,
            sample_format: SampleFormat::Float,
        };
        let wav = Staged::beside(&wav_path);
        let writer = WavWriter::create(&wav.temp, spec)
            .map_err(|e| fail("signal".into(), &wav_path, Problem::Write(e.to_string())))?;
        Ok(BundleWriter {
            manifest: manifest.to_path_buf(),
            name: name.to_string(),
            sample_rate_hz,
            setup,
            quantities: quantities.to_vec(),
            wav_name,
            wav,
            writer: Some(writer),
            frames: 0,
        })
    }

    fn fail(&self, field: String, p: Problem) -> BundleError {
        BundleError {
            manifest: self.manifest.clone(),
            field,
            file: self.wav.target.clone(),
            problem: p,
        }
    }

    /// Appends one frame: one SI value per signal, in the order given to
    /// [`BundleWriter::create`]. Refuses a non-finite value or one beyond the float range of
    /// the WAV (naming the signal and the sample).
    pub fn push(&mut self, values: &[f64]) -> Result<(), BundleError> {
        let index = self.frames;
        for (i, v) in values.iter().take(self.quantities.len()).enumerate() {
            let s = *v as f32;
            if !s.is_finite() {
                let p = if v.is_finite() {
                    Problem::OutOfRange {
                        value: v.to_string(),
                        why: "beyond the 32-bit float range of the WAV",
                    }
                } else {
                    Problem::NonFinite { index, value: *v }
                };
                return Err(self.fail(format!("signal[{i}]"), p));
            }
            let written = self.writer.as_mut().map(|w| w.write_sample(s));
            if let Some(Err(e)) = written {
                return Err(self.fail("signal".into(), Problem::Write(e.to_string())));
            }
        }
        self.frames += 1;
        Ok(())
    }

    /// Completes the WAV, writes the manifest (with `note`), and renames both into place (WAV
    /// first). Refuses an empty bundle. Returns the number of frames.
    pub fn finish(mut self, note: Option<String>) -> Result<usize, BundleError> {
        if self.frames == 0 {
            return Err(self.fail("signal[0]".into(), Problem::Empty));
        }
        if let Some(w) = self.writer.take() {
            w.finalize()
                .map_err(|e| self.fail("signal".into(), Problem::Write(e.to_string())))?;
        }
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
        let mut manifest = Staged::beside(&self.manifest);
        fs::write(&manifest.temp, text).map_err(|e| at_manifest(Problem::Write(e.to_string())))?;
        self.wav
            .commit()
            .map_err(|e| self.fail("signal".into(), Problem::Write(e.to_string())))?;
        manifest
            .commit()
            .map_err(|e| at_manifest(Problem::Write(e.to_string())))?;
        Ok(self.frames)
    }
}

/// A mono 32-bit float WAV written sample by sample, optionally peak-normalised to -1 dBFS
/// when finished (by rescaling the written samples in place, a block at a time).
pub struct ListeningWavWriter {
    wav: Staged,
    writer: Option<WavWriter<BufWriter<File>>>,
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
        prepare_destination(path).map_err(|e| fail(e.to_string()))?;
        let spec = WavSpec {
            channels: 1,
            sample_rate: sample_rate_hz,
            bits_per_sample: 32,
            sample_format: SampleFormat::Float,
        };
        let wav = Staged::beside(path);
        let writer = WavWriter::create(&wav.temp, spec).map_err(|e| fail(e.to_string()))?;
        Ok(ListeningWavWriter {
            wav,
            writer: Some(writer),
            peak_normalise,
            peak: 0.0,
            samples: 0,
        })
    }

    fn fail(&self, reason: String) -> WavWriteError {
        WavWriteError {
            path: self.wav.target.clone(),
            reason,
        }
    }

    /// Appends samples (any unit); refuses a non-finite one.
    pub fn push(&mut self, samples: &[f32]) -> Result<(), WavWriteError> {
        for &s in samples {
            if !s.is_finite() {
                let i = self.samples;
                return Err(self.fail(format!("sample {i} is {s} (NaN or infinite)")));
            }
            self.peak = self.peak.max(s.abs());
            let written = self.writer.as_mut().map(|w| w.write_sample(s));
            if let Some(Err(e)) = written {
                return Err(self.fail(e.to_string()));
            }
            self.samples += 1;
        }
        Ok(())
    }

    /// Completes the file, normalises it if asked (silence stays silence), and renames it
    /// into place. Returns the gain applied (1.0 when not normalising).
    pub fn finish(mut self) -> Result<f32, WavWriteError> {
        if let Some(w) = self.writer.take() {
            w.finalize().map_err(|e| self.fail(e.to_string()))?;
        }
        let gain = if self.peak_normalise && self.peak > 0.0 {
            LISTENING_PEAK / self.peak
        } else {
            1.0
        };
        if gain != 1.0 {
            scale_float_samples(&self.wav.temp, self.samples, gain)
                .map_err(|e| self.fail(format!("normalising: {e}")))?;
        }
        self.wav.commit().map_err(|e| self.fail(e.to_string()))?;
        Ok(gain)
    }
}

/// Multiplies the last `samples` little-endian f32 of `path` (the data chunk of a WAV that
/// hound wrote: it comes last, 4-byte samples need no pad byte) by `gain`, in place.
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
