//! [`Bundle`]: the in-memory measurement (SI samples) and its read / validate / write.

use std::collections::HashMap;
use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

use super::atomic::{commit_all, Staged};
use super::error::{BundleError, Problem};
use super::manifest::{ManifestDoc, SignalDoc};
use super::quantity::{Quantity, Unit};
use super::stream::{manifest_doc, wav_beside};
use super::wav::{read_wav, write_float_wav, WavData};
use super::{ENCLOSURES, FORMAT};
use crate::model::MAX_MIC_DISTANCE_M;

/// The `[setup]` of a bundle; every field optional.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Setup {
    /// One of [`super::ENCLOSURES`]: `infinite_baffle | sealed | vented | bandpass`.
    pub enclosure: Option<String>,
    /// Ambient temperature, °C (finite, above absolute zero).
    pub ambient_temperature_c: Option<f64>,
    /// On-axis far-field microphone distance (half space), m (> 0).
    pub mic_distance_m: Option<f64>,
}

/// One recorded signal, in the SI unit of its quantity ([`Quantity::si_unit`]).
#[derive(Clone, Debug, PartialEq)]
pub struct SignalData {
    /// What was recorded.
    pub quantity: Quantity,
    /// Samples at the bundle's rate, SI (V, A, m, m/s, Pa, K).
    pub(crate) data: Vec<f64>,
}

/// A measurement (or a rendered prediction): sample-aligned signals starting at the same
/// instant, all at `sample_rate_hz`. A bundle read from disk is valid by construction; one
/// built in memory is checked by [`Bundle::validate`] (called by [`Bundle::write`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Bundle {
    /// Free text.
    pub name: String,
    /// Sample rate of every signal, Hz (> 0).
    pub sample_rate_hz: u32,
    /// Optional free text.
    pub note: Option<String>,
    /// Optional description of the set-up.
    pub setup: Setup,
    /// The signals, in manifest order; at most one per quantity; voltage required.
    pub signals: Vec<SignalData>,
}

/// Shorthand for an error at `field` of `file` in `manifest`.
fn error(manifest: &Path, field: impl Into<String>, file: &Path, problem: Problem) -> BundleError {
    BundleError {
        manifest: manifest.to_path_buf(),
        field: field.into(),
        file: file.to_path_buf(),
        problem,
    }
}

/// What pass 1 learnt about a `[[signal]]` entry before any WAV is opened.
struct Planned {
    quantity: Quantity,
    /// unit-to-SI factor times `scale`.
    factor: f64,
    file: PathBuf,
    channel: Option<u32>,
}

impl Bundle {
    /// An empty bundle (no signals yet; add them with [`Bundle::push`]).
    pub fn new(name: impl Into<String>, sample_rate_hz: u32) -> Bundle {
        Bundle {
            name: name.into(),
            sample_rate_hz,
            note: None,
            setup: Setup::default(),
            signals: Vec::new(),
        }
    }

    /// Adds a signal in SI units; replaces the data of an existing signal of the same quantity
    /// (keeping its position). Lengths are checked by [`Bundle::validate`] / [`Bundle::write`].
    pub fn push(&mut self, quantity: Quantity, data: Vec<f64>) -> &mut Bundle {
        match self.signals.iter_mut().find(|s| s.quantity == quantity) {
            Some(s) => s.data = data,
            None => self.signals.push(SignalData { quantity, data }),
        }
        self
    }

    /// The samples of `quantity` in SI units, if the bundle has it.
    pub fn signal(&self, quantity: Quantity) -> Option<&[f64]> {
        self.signals
            .iter()
            .find(|s| s.quantity == quantity)
            .map(|s| s.data.as_slice())
    }

    /// The quantities present, in manifest order.
    pub fn quantities(&self) -> impl Iterator<Item = Quantity> + '_ {
        self.signals.iter().map(|s| s.quantity)
    }

    /// Samples per signal (of the first signal; 0 without signals).
    pub fn len(&self) -> usize {
        self.signals.first().map_or(0, |s| s.data.len())
    }

    /// True when the bundle has no samples.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Duration, s.
    pub fn duration_s(&self) -> f64 {
        if self.sample_rate_hz == 0 {
            0.0
        } else {
            self.len() as f64 / f64::from(self.sample_rate_hz)
        }
    }

    /// Reads and validates a bundle from its manifest; every signal is converted to SI
    /// (`value = sample * scale * unit factor`). Each WAV file is read once however many
    /// signals share it. Refuses (never guesses) anything the spec forbids; see [`Problem`].
    pub fn read(manifest_path: impl AsRef<Path>) -> Result<Bundle, BundleError> {
        let manifest = manifest_path.as_ref();
        let text = fs::read_to_string(manifest).map_err(|e| {
            let problem = if e.kind() == std::io::ErrorKind::NotFound {
                Problem::FileNotFound
            } else {
                Problem::Read(e)
            };
            error(manifest, "manifest", manifest, problem)
        })?;
        let doc =
            ManifestDoc::parse(&text).map_err(|(field, p)| error(manifest, field, manifest, p))?;
        let at_manifest = |field: String, p: Problem| error(manifest, field, manifest, p);
        if doc.format != FORMAT {
            return Err(at_manifest(
                "format".into(),
                Problem::UnknownFormat { found: doc.format },
            ));
        }
        check_rate(doc.sample_rate).map_err(|p| at_manifest("sample_rate".into(), p))?;
        let setup = Setup {
            enclosure: doc.setup.enclosure,
            ambient_temperature_c: doc.setup.ambient_temperature_c,
            mic_distance_m: doc.setup.mic_distance_m,
        };
        check_setup(&setup).map_err(|(f, p)| at_manifest(f, p))?;

        let dir = manifest.parent().unwrap_or(Path::new(""));
        let planned = plan_signals(&doc.signals, dir).map_err(|(f, p)| at_manifest(f, p))?;

        let mut files: HashMap<PathBuf, WavData> = HashMap::new();
        let mut used_channels: HashMap<(PathBuf, u32), usize> = HashMap::new();
        let mut signals: Vec<SignalData> = Vec::with_capacity(planned.len());
        for (i, plan) in planned.iter().enumerate() {
            let file = plan.file.as_path();
            let fail =
                |field: &str, p: Problem| error(manifest, format!("signal[{i}]{field}"), file, p);
            if !files.contains_key(file) {
                let wav = read_wav(file).map_err(|p| fail(".file", p))?;
                files.insert(plan.file.clone(), wav);
            }
            let wav = &files[file];
            if wav.sample_rate_hz != doc.sample_rate {
                return Err(fail(
                    ".file",
                    Problem::RateMismatch {
                        file_hz: wav.sample_rate_hz,
                        manifest_hz: doc.sample_rate,
                    },
                ));
            }
            let channel = match plan.channel {
                Some(c) if c >= u32::from(wav.channels) => {
                    return Err(fail(
                        ".channel",
                        Problem::ChannelOutOfRange {
                            channel: c,
                            channels: wav.channels,
                        },
                    ))
                }
                Some(c) => c,
                None if wav.channels == 1 => 0,
                None => {
                    return Err(fail(
                        ".channel",
                        Problem::ChannelRequired {
                            channels: wav.channels,
                        },
                    ))
                }
            };
            if let Some(&first) = used_channels.get(&(plan.file.clone(), channel)) {
                return Err(fail(
                    ".channel",
                    Problem::DuplicateChannel { channel, first },
                ));
            }
            used_channels.insert((plan.file.clone(), channel), i);
            let data: Vec<f64> = wav.channel(channel).map(|v| v * plan.factor).collect();
            check_samples(&data, &signals).map_err(|p| fail("", p))?;
            debug_assert_eq!(data.len(), wav.frames());
            signals.push(SignalData {
                quantity: plan.quantity,
                data,
            });
        }
        Ok(Bundle {
            name: doc.name,
            sample_rate_hz: doc.sample_rate,
            note: doc.note,
            setup,
            signals,
        })
    }

    /// Checks the rules of the spec on an in-memory bundle: rate > 0, valid setup, voltage
    /// present, no duplicate quantity, every signal non-empty, finite and of equal length.
    /// `origin` names the bundle in the error (e.g. the manifest about to be written).
    pub fn validate(&self, origin: &Path) -> Result<(), BundleError> {
        let fail = |field: String, p: Problem| error(origin, field, origin, p);
        check_rate(self.sample_rate_hz).map_err(|p| fail("sample_rate".into(), p))?;
        check_setup(&self.setup).map_err(|(f, p)| fail(f, p))?;
        for (i, s) in self.signals.iter().enumerate() {
            if let Some(first) = self.signals[..i]
                .iter()
                .position(|o| o.quantity == s.quantity)
            {
                let quantity = s.quantity;
                return Err(fail(
                    format!("signal[{i}].quantity"),
                    Problem::DuplicateQuantity { quantity, first },
                ));
            }
        }
        if self.signal(Quantity::Voltage).is_none() {
            return Err(fail("signal".into(), Problem::MissingVoltage));
        }
        let checked = &self.signals;
        for (i, s) in self.signals.iter().enumerate() {
            check_samples(&s.data, &checked[..i]).map_err(|p| fail(format!("signal[{i}]"), p))?;
        }
        Ok(())
    }

    /// Writes the manifest to `manifest_path` and all signals as one multi-channel 32-bit float
    /// WAV beside it, named `<stem>.wav` (channel = signal order, unit SI, scale 1). Creates
    /// the parent directory if needed; validates first. Atomic ([`super::atomic`]): both
    /// files are written beside their targets and renamed into place only when both are
    /// complete, so a failed write leaves an older bundle intact. A manifest path that is a
    /// folder (or ends in `/`) is refused.
    pub fn write(&self, manifest_path: impl AsRef<Path>) -> Result<(), BundleError> {
        let manifest = manifest_path.as_ref();
        self.validate(manifest)?;
        let fail = |field: &str, file: &Path, p: Problem| error(manifest, field, file, p);
        let (wav_name, wav_path) =
            wav_beside(manifest).map_err(|p| fail("manifest", manifest, p))?;
        for (i, s) in self.signals.iter().enumerate() {
            if let Some(v) = s.data.iter().find(|v| !(**v as f32).is_finite()) {
                return Err(fail(
                    &format!("signal[{i}]"),
                    &wav_path,
                    Problem::OutOfRange {
                        value: v.to_string(),
                        why: "beyond the 32-bit float range of the WAV",
                    },
                ));
            }
        }
        let stage = |path: &Path| {
            Staged::create(path).map_err(|e| fail("manifest", path, Problem::Write(e.reason)))
        };
        let mut toml_file = stage(manifest)?;
        let mut wav = stage(&wav_path)?;
        let channels: Vec<&[f64]> = self.signals.iter().map(|s| s.data.as_slice()).collect();
        write_float_wav(&mut wav, self.sample_rate_hz, &channels)
            .map_err(|p| fail("signal", &wav_path, p))?;
        let quantities: Vec<Quantity> = self.quantities().collect();
        let doc = manifest_doc(
            &self.name,
            self.sample_rate_hz,
            self.note.clone(),
            &self.setup,
            &quantities,
            &wav_name,
        );
        let text = doc
            .to_toml()
            .map_err(|e| fail("manifest", manifest, Problem::Write(e.to_string())))?;
        toml_file
            .write_all(text.as_bytes())
            .map_err(|e| fail("manifest", manifest, Problem::Write(e.to_string())))?;
        // WAV first, manifest last: both are complete on disk before either is renamed.
        commit_all([wav, toml_file]).map_err(|e| {
            let file = e.path.clone();
            fail("manifest", &file, Problem::Write(e.reason))
        })
    }
}

pub(super) fn check_rate(sample_rate_hz: u32) -> Result<(), Problem> {
    if sample_rate_hz == 0 {
        return Err(Problem::OutOfRange {
            value: "0".into(),
            why: "the sample rate must be positive",
        });
    }
    Ok(())
}

pub(super) fn check_setup(setup: &Setup) -> Result<(), (String, Problem)> {
    if let Some(e) = &setup.enclosure {
        if !ENCLOSURES.contains(&e.as_str()) {
            return Err((
                "setup.enclosure".into(),
                Problem::UnknownEnclosure { found: e.clone() },
            ));
        }
    }
    if let Some(t) = setup.ambient_temperature_c {
        if !(t.is_finite() && t > -273.15) {
            let why = "must be finite and above absolute zero (-273.15 °C)";
            return Err((
                "setup.ambient_temperature_c".into(),
                Problem::OutOfRange {
                    value: t.to_string(),
                    why,
                },
            ));
        }
    }
    if let Some(r) = setup.mic_distance_m {
        if !(r.is_finite() && r > 0.0 && r <= MAX_MIC_DISTANCE_M) {
            let why =
                "must be above 0 and at most 20 m (MAX_MIC_DISTANCE_M: it sizes a delay line)";
            return Err((
                "setup.mic_distance_m".into(),
                Problem::OutOfRange {
                    value: r.to_string(),
                    why,
                },
            ));
        }
    }
    Ok(())
}

/// Pass 1 over the `[[signal]]` entries: quantity, unit, scale, duplicates, voltage present.
fn plan_signals(docs: &[SignalDoc], dir: &Path) -> Result<Vec<Planned>, (String, Problem)> {
    let mut planned: Vec<Planned> = Vec::with_capacity(docs.len());
    for (i, s) in docs.iter().enumerate() {
        let field = |name: &str| format!("signal[{i}].{name}");
        let quantity = Quantity::from_key(&s.quantity).ok_or_else(|| {
            let p = Problem::UnknownQuantity {
                found: s.quantity.clone(),
            };
            (field("quantity"), p)
        })?;
        let unit = Unit::from_key(&s.unit).ok_or_else(|| {
            let p = Problem::UnknownUnit {
                found: s.unit.clone(),
            };
            (field("unit"), p)
        })?;
        if unit.quantity() != quantity {
            let p = Problem::UnitMismatch { unit, quantity };
            return Err((field("unit"), p));
        }
        let scale = s.scale.unwrap_or(1.0);
        if !(scale.is_finite() && scale != 0.0) {
            let why = "scale must be finite and non-zero";
            return Err((
                field("scale"),
                Problem::OutOfRange {
                    value: scale.to_string(),
                    why,
                },
            ));
        }
        if let Some(first) = planned.iter().position(|p| p.quantity == quantity) {
            let p = Problem::DuplicateQuantity { quantity, first };
            return Err((field("quantity"), p));
        }
        planned.push(Planned {
            quantity,
            factor: scale * unit.to_si_factor(),
            file: dir.join(&s.file),
            channel: s.channel,
        });
    }
    if !planned.iter().any(|p| p.quantity == Quantity::Voltage) {
        return Err(("signal".into(), Problem::MissingVoltage));
    }
    Ok(planned)
}

/// A signal must be non-empty, finite and as long as the first of `earlier`.
fn check_samples(data: &[f64], earlier: &[SignalData]) -> Result<(), Problem> {
    if data.is_empty() {
        return Err(Problem::Empty);
    }
    if let Some(i) = data.iter().position(|v| !v.is_finite()) {
        return Err(Problem::NonFinite {
            index: i,
            value: data[i],
        });
    }
    if let Some(first) = earlier.first() {
        if first.data.len() != data.len() {
            return Err(Problem::LengthMismatch {
                len: data.len(),
                expected: first.data.len(),
                first_quantity: first.quantity,
            });
        }
    }
    Ok(())
}
