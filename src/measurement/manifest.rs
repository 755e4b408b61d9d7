//! The manifest's on-disk schema (`<name>.toml`): parsed into typed, still unvalidated
//! documents with every problem tied to its field path; written back with serde.

use serde::de::DeserializeOwned;
use serde::Serialize;
use toml::Table;

use super::error::Problem;

/// One `[[signal]]` entry as written in the manifest (units and quantity not yet checked).
#[derive(Debug, Clone, Serialize)]
pub(crate) struct SignalDoc {
    pub(crate) quantity: String,
    pub(crate) file: String,
    /// `None`: omitted, allowed only for a mono file.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(crate) channel: Option<u32>,
    pub(crate) unit: String,
    /// `None`: omitted, meaning 1.0.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(crate) scale: Option<f64>,
}

/// The `[setup]` table; every field optional.
#[derive(Debug, Clone, Default, Serialize)]
pub(crate) struct SetupDoc {
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(crate) enclosure: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(crate) ambient_temperature_c: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(crate) mic_distance_m: Option<f64>,
}

impl SetupDoc {
    fn is_empty(&self) -> bool {
        self.enclosure.is_none()
            && self.ambient_temperature_c.is_none()
            && self.mic_distance_m.is_none()
    }
}

/// The whole manifest.
#[derive(Debug, Clone, Serialize)]
pub(crate) struct ManifestDoc {
    pub(crate) format: String,
    pub(crate) name: String,
    pub(crate) sample_rate: u32,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(crate) note: Option<String>,
    #[serde(skip_serializing_if = "SetupDoc::is_empty")]
    pub(crate) setup: SetupDoc,
    #[serde(rename = "signal")]
    pub(crate) signals: Vec<SignalDoc>,
}

/// A problem at a field path such as `signal[2].unit`.
pub(crate) type FieldError = (String, Problem);

const TOP_KEYS: &str = "format, name, sample_rate, note, setup, signal";
const SETUP_KEYS: &str = "enclosure, ambient_temperature_c, mic_distance_m";
const SIGNAL_KEYS: &str = "quantity, file, channel, unit, scale";

impl ManifestDoc {
    /// Parses manifest text. Unknown keys are refused (a typo such as `scael` must not be
    /// ignored silently); missing `channel`/`scale` stay `None`.
    pub(crate) fn parse(text: &str) -> Result<ManifestDoc, FieldError> {
        let table: Table = text.parse().map_err(|e: toml::de::Error| {
            ("manifest".to_string(), Problem::Syntax(e.to_string()))
        })?;
        let mut top = Fields::new(table, "");
        let format = top.required("format")?;
        let name = top.required("name")?;
        let sample_rate = top.required("sample_rate")?;
        let note = top.optional("note")?;
        let setup = match top.optional::<Table>("setup")? {
            None => SetupDoc::default(),
            Some(t) => {
                let mut f = Fields::new(t, "setup.");
                let doc = SetupDoc {
                    enclosure: f.optional("enclosure")?,
                    ambient_temperature_c: f.optional("ambient_temperature_c")?,
                    mic_distance_m: f.optional("mic_distance_m")?,
                };
                f.finish(SETUP_KEYS)?;
                doc
            }
        };
        let entries: Vec<Table> = top.optional("signal")?.unwrap_or_default();
        top.finish(TOP_KEYS)?;
        let mut signals = Vec::with_capacity(entries.len());
        for (i, t) in entries.into_iter().enumerate() {
            let mut f = Fields::new(t, &format!("signal[{i}]."));
            signals.push(SignalDoc {
                quantity: f.required("quantity")?,
                file: f.required("file")?,
                channel: f.optional("channel")?,
                unit: f.required("unit")?,
                scale: f.optional("scale")?,
            });
            f.finish(SIGNAL_KEYS)?;
        }
        Ok(ManifestDoc {
            format,
            name,
            sample_rate,
            note,
            setup,
            signals,
        })
    }

    /// The manifest as TOML text.
    pub(crate) fn to_toml(&self) -> Result<String, toml::ser::Error> {
        toml::to_string(self)
    }
}

/// Takes typed fields out of a TOML table, naming each by its path.
struct Fields {
    table: Table,
    prefix: String,
}

impl Fields {
    fn new(table: Table, prefix: &str) -> Fields {
        Fields {
            table,
            prefix: prefix.to_string(),
        }
    }

    fn path(&self, key: &str) -> String {
        format!("{}{key}", self.prefix)
    }

    fn optional<T: DeserializeOwned>(&mut self, key: &str) -> Result<Option<T>, FieldError> {
        match self.table.remove(key) {
            None => Ok(None),
            Some(v) => T::deserialize(v)
                .map(Some)
                .map_err(|e| (self.path(key), Problem::WrongType(e.message().to_string()))),
        }
    }

    fn required<T: DeserializeOwned>(&mut self, key: &str) -> Result<T, FieldError> {
        self.optional(key)?
            .ok_or_else(|| (self.path(key), Problem::Missing))
    }

    /// Refuses any key not taken.
    fn finish(self, expected: &'static str) -> Result<(), FieldError> {
        match self.table.keys().next() {
            None => Ok(()),
            Some(k) => Err((self.path(k), Problem::UnknownKey { expected })),
        }
    }
}
