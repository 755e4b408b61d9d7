//! The measured data a fit works on: terminal voltage plus the response
//! channels, SI, at one sample rate; and the masks that split it into a
//! training and a held-out part; and the microphone distance of the setup.

use crate::engine::Output;
use crate::measurement::{Bundle, FileError, Quantity};
use crate::model::Speaker;
use serde::Serialize;
use std::borrow::Cow;
use std::path::Path;

/// Where the microphone distance a simulation uses came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum MicDistanceSource {
    /// The user's `--mic-distance-m` (wins over the measurement).
    CommandLine,
    /// The measurement's `setup.mic_distance_m` (bundle manifest).
    Measurement,
    /// The model's `[radiation] mic_distance_m` (the measurement does not state one).
    Model,
}

impl MicDistanceSource {
    /// Plain words for reports.
    pub(crate) fn describe(self) -> &'static str {
        match self {
            MicDistanceSource::CommandLine => "--mic-distance-m",
            MicDistanceSource::Measurement => "the measurement's setup.mic_distance_m",
            MicDistanceSource::Model => "the model's [radiation] mic_distance_m",
        }
    }
}

/// A microphone distance (on axis, half space), m (finite, > 0), and where it came from.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct MicDistance {
    /// Distance, m.
    pub distance_m: f64,
    /// Its origin.
    pub source: MicDistanceSource,
}

/// What the measurement calls the engine's outputs: the bundle quantity and its key.
impl Output {
    /// The bundle quantity.
    pub fn quantity(self) -> Quantity {
        match self {
            Output::Current => Quantity::Current,
            Output::Displacement => Quantity::Displacement,
            Output::Velocity => Quantity::Velocity,
            Output::Pressure => Quantity::Pressure,
        }
    }

    /// Name (the quantity's key).
    pub fn key(self) -> &'static str {
        self.quantity().key()
    }
}

/// A measurement ready for fitting.
#[derive(Clone, Debug)]
pub struct Recording {
    /// Sample rate, Hz.
    pub sample_rate_hz: f64,
    /// Terminal voltage, V.
    pub voltage: Vec<f64>,
    /// Measured responses.
    pub channels: Vec<(Output, Vec<f64>)>,
    /// Where the measurement came from (for messages).
    pub origin: String,
    /// The microphone distance of the measurement set-up, when known (the bundle's
    /// `setup.mic_distance_m`, or a command-line override); `None`: the model's own is used.
    /// See [`Recording::speaker_at_setup`].
    pub mic_distance: Option<MicDistance>,
}

impl Recording {
    /// From a bundle: voltage plus every response channel present.
    /// (A bundle read from disk is already validated: voltage present, lengths equal.)
    /// `origin` (the manifest) is the file errors name.
    pub fn from_bundle(b: &Bundle, origin: &str) -> Result<Recording, FileError> {
        let fail = |reason: String| FileError::new(Path::new(origin), reason);
        let voltage = b
            .signal(Quantity::Voltage)
            .ok_or_else(|| fail("the bundle has no voltage signal".into()))?
            .to_vec();
        let channels: Vec<(Output, Vec<f64>)> = Output::ALL
            .into_iter()
            .filter_map(|c| b.signal(c.quantity()).map(|d| (c, d.to_vec())))
            .collect();
        if channels.is_empty() {
            return Err(fail(
                "the bundle has no response signal (current, displacement, velocity or pressure) \
                 to compare"
                    .into(),
            ));
        }
        for (c, d) in &channels {
            if d.len() != voltage.len() {
                return Err(fail(format!(
                    "signal {} has {} samples, voltage has {}",
                    c.key(),
                    d.len(),
                    voltage.len()
                )));
            }
        }
        Ok(Recording {
            sample_rate_hz: f64::from(b.sample_rate_hz),
            voltage,
            channels,
            origin: origin.to_string(),
            // The bundle reader refuses a distance that is not finite or not positive.
            mic_distance: b.setup.mic_distance_m.map(|r| MicDistance {
                distance_m: r,
                source: MicDistanceSource::Measurement,
            }),
        })
    }

    /// Replace the set-up's microphone distance by the user's (`--mic-distance-m`, m, finite
    /// and > 0). Returns the distance the measurement stated when it differs (for a warning).
    pub fn override_mic_distance(&mut self, distance_m: f64) -> Option<f64> {
        let stated = self
            .mic_distance
            .filter(|d| d.source == MicDistanceSource::Measurement)
            .map(|d| d.distance_m)
            .filter(|r| *r != distance_m);
        self.mic_distance = Some(MicDistance {
            distance_m,
            source: MicDistanceSource::CommandLine,
        });
        stated
    }

    /// The microphone distance a simulation of `s` against this recording uses: the
    /// set-up's when known, else the model's.
    pub fn mic_distance_for(&self, s: &Speaker) -> MicDistance {
        self.mic_distance.unwrap_or(MicDistance {
            distance_m: s.mic_distance_m,
            source: MicDistanceSource::Model,
        })
    }

    /// `s` as simulated against this recording: with the set-up's microphone distance
    /// (pressure ∝ 1/r, propagation delay r/c) when the recording states one.
    ///
    /// The microphone distance is a property of the measurement set-up, not of the speaker:
    /// the measurement is the truth about where the microphone was, so every simulation
    /// compared with it (compare, fit, diagnose, held-out checks) puts the microphone there,
    /// while a fitted model keeps its own `mic_distance_m` (its preset's, or the user's
    /// `--mic-distance-m`): fitting one measurement does not move the microphone of every
    /// later use of the model.
    pub fn speaker_at_setup<'s>(&self, s: &'s Speaker) -> Cow<'s, Speaker> {
        match self.mic_distance {
            Some(d) if d.distance_m != s.mic_distance_m => {
                let mut at = s.clone();
                at.mic_distance_m = d.distance_m;
                Cow::Owned(at)
            }
            _ => Cow::Borrowed(s),
        }
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.voltage.len()
    }

    /// True when there are no samples.
    pub fn is_empty(&self) -> bool {
        self.voltage.is_empty()
    }

    /// The measured samples of a channel.
    pub fn channel(&self, c: Output) -> Option<&[f64]> {
        self.channels
            .iter()
            .find(|(k, _)| *k == c)
            .map(|(_, d)| d.as_slice())
    }

    /// The first `end` samples (a causal excerpt: simulating it gives the same
    /// samples as simulating the whole recording).
    pub fn prefix(&self, end: usize) -> Recording {
        let end = end.min(self.len());
        Recording {
            sample_rate_hz: self.sample_rate_hz,
            voltage: self.voltage[..end].to_vec(),
            channels: self
                .channels
                .iter()
                .map(|(c, d)| (*c, d[..end].to_vec()))
                .collect(),
            origin: format!(
                "{} (first {:.2} s)",
                self.origin,
                end as f64 / self.sample_rate_hz
            ),
            mic_distance: self.mic_distance,
        }
    }

    /// Voltage as `f32` for the engine.
    pub(crate) fn voltage_f32(&self) -> Vec<f32> {
        self.voltage.iter().map(|v| *v as f32).collect()
    }
}

/// Which samples belong to a part of the data.
#[derive(Clone, Debug)]
pub struct Mask {
    /// Sample indices in increasing order.
    pub(crate) indices: Vec<usize>,
}

impl Mask {
    /// Every sample from `skip` on (the first samples hold the start transient).
    pub fn all(n: usize, skip: usize) -> Mask {
        Mask {
            indices: (skip.min(n)..n).collect(),
        }
    }

    /// Alternating blocks of `block` samples: `part` 0 takes the even blocks
    /// (training), `part` 1 the odd ones (held out).
    pub(crate) fn alternating(n: usize, block: usize, part: usize, skip: usize) -> Mask {
        let block = block.max(1);
        Mask {
            indices: (skip.min(n)..n)
                .filter(|i| (i / block) % 2 == part % 2)
                .collect(),
        }
    }

    /// The samples before `end`.
    pub(crate) fn before(&self, end: usize) -> Mask {
        Mask {
            indices: self
                .indices
                .iter()
                .copied()
                .take_while(|&i| i < end)
                .collect(),
        }
    }

    /// Number of samples.
    pub(crate) fn len(&self) -> usize {
        self.indices.len()
    }
}
