//! Frequency and amplitude sweeps on the engine: single tone and two-tone, per effect set,
//! in parallel over points (rayon), into a tidy table of components.
//!
//! Every point is snapped to FFT bins ([`super::snap`]), run to steady state
//! ([`super::steady`]) and analysed with a rectangular window ([`super::spectrum`],
//! [`super::iec`]). Rows (see [`Row`]): one per point × effect set × signal × component.
//!
//! Components, single tone at `f`: `fundamental` and `dc` (SI unit of the signal, peak and
//! signed mean), `h2 … hN` (IEC d_n, ratio), `thd` (ratio), `compression_db` (fundamental
//! relative to the linear model `Strengths::none()` at the same level, dB).
//! Two-tone (`f_low`, `f_high`): `low`, `high`, `dc` (SI), `d2`, `d3` (ratio), `diff1`, `sum1`,
//! `diff2`, `sum2` (SI peak amplitudes of `f_high ∓/± m·f_low`), `compression_db` (of `high`).
//! Signals: `p` (Pa), `x` (m), `i` (A), `v` (m/s).

use std::collections::HashMap;
use std::io::IsTerminal;

use rayon::prelude::*;
use serde::Serialize;

use super::iec;
use super::snap::{self, SnapError};
use super::spectrum::Spectrum;
use super::steady::{self, SteadyConfig, ThermalMode};
use crate::engine::{EngineError, Frame};
use crate::model::{Effect, Speaker, Strengths};

/// One stimulus point before snapping.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum Excitation {
    /// `U·sin(2π f t)`.
    Single {
        /// Frequency in Hz.
        freq_hz: f64,
        /// Peak voltage in V.
        volts: f64,
    },
    /// `U_low·sin(2π f_low t) + U_high·sin(2π f_high t)` (paper eq. 6; the paper's f2, f1).
    TwoTone {
        /// Low (bass) tone in Hz.
        low_hz: f64,
        /// Its peak voltage in V.
        low_volts: f64,
        /// High (voice) tone in Hz.
        high_hz: f64,
        /// Its peak voltage in V.
        high_volts: f64,
    },
}

/// A named set of effect strengths ("all", "none", or one effect alone).
#[derive(Clone, Debug, PartialEq)]
pub struct EffectSet {
    /// Key in tables: "all", "none", or the effect's key ("bl", "kms", …).
    pub key: String,
    /// Label in plots: "all", "linear", "Bl(x)", …
    pub label: String,
    /// The strengths.
    pub strengths: Strengths,
}

impl EffectSet {
    /// Every effect on.
    pub fn all() -> EffectSet {
        EffectSet {
            key: "all".into(),
            label: "all".into(),
            strengths: Strengths::all(),
        }
    }
    /// The linear model.
    pub fn none() -> EffectSet {
        EffectSet {
            key: "none".into(),
            label: "linear".into(),
            strengths: Strengths::none(),
        }
    }
    /// One effect alone, the others at their rest values.
    pub fn only(e: Effect) -> EffectSet {
        EffectSet {
            key: e.key().into(),
            label: e.label().into(),
            strengths: Strengths::only(e),
        }
    }
}

/// Whether `effect` changes anything for `speaker` ([`Speaker::has_effect_data`]; heating
/// only when the run simulates it).
pub fn effect_is_active(speaker: &Speaker, effect: Effect, thermal: ThermalMode) -> bool {
    speaker.has_effect_data(effect)
        && (effect != Effect::Heating || thermal == ThermalMode::Simulated)
}

/// The paper's separation: all effects, the linear model, and each active effect alone.
pub fn separated_sets(speaker: &Speaker, thermal: ThermalMode) -> Vec<EffectSet> {
    let mut v = vec![EffectSet::all(), EffectSet::none()];
    v.extend(
        Effect::ALL
            .into_iter()
            .filter(|&e| effect_is_active(speaker, e, thermal))
            .map(EffectSet::only),
    );
    v
}

/// Settings of a sweep.
#[derive(Clone, Copy, Debug)]
pub struct SweepSettings {
    /// Steady-state run settings (engine config, tolerance, cap, thermal mode, coil shift).
    pub steady: SteadyConfig,
    /// Minimum analysis block length in s (more periods → finer bins, slower).
    pub min_block_s: f64,
    /// Highest harmonic order analysed (≥ 2).
    pub max_harmonic: usize,
    /// Highest modulation order analysed (3: d2 and d3).
    pub(crate) imd_order: usize,
    /// Products up to this order are kept off the measured bins (two-tone).
    pub(crate) collision_order: usize,
    /// Add `compression_db` rows (runs the linear model once per frequency).
    pub compression: bool,
    /// Show a progress bar (only drawn when stderr is a terminal).
    pub progress: bool,
    /// Continue each point from the state the previous point of the same effect set left
    /// (stepped-sweep continuation: slow states such as creep start near their new values);
    /// `false` starts every point from rest.
    pub continuation: bool,
}

impl SweepSettings {
    /// Defaults at `sample_rate_hz`: 0.1 s blocks, harmonics to 5, d2/d3, collision order 8,
    /// compression on, progress bar on a terminal, continuation between points.
    pub fn new(sample_rate_hz: f64) -> SweepSettings {
        SweepSettings {
            steady: SteadyConfig::new(sample_rate_hz),
            min_block_s: 0.1,
            max_harmonic: 5,
            imd_order: 3,
            collision_order: 8,
            compression: true,
            progress: true,
            continuation: true,
        }
    }
}

/// One tidy row: point × effect set × signal × component.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Row {
    /// "single" or "two-tone".
    pub mode: String,
    /// Effect set key ("all", "none", "bl", …).
    pub effects: String,
    /// Swept tone frequency after snapping, Hz (single: f; two-tone: f_high).
    pub freq_hz: f64,
    /// Peak voltage of that tone, V.
    pub level_v: f64,
    /// Two-tone: the low tone after snapping, Hz.
    pub low_hz: Option<f64>,
    /// Two-tone: the low tone's peak voltage, V.
    pub low_v: Option<f64>,
    /// "p", "x", "i", "v".
    pub signal: String,
    /// Component name (see the module docs).
    pub component: String,
    /// Value in `unit`.
    pub value: f64,
    /// "Pa", "m", "A", "m/s", "ratio", "dB".
    pub unit: String,
}

/// How one point × effect set went.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PointOutcome {
    /// The requested excitation.
    pub(crate) requested: Excitation,
    /// Effect set key.
    pub(crate) effects: String,
    /// Analysis block length in samples.
    pub block_len: usize,
    /// Blocks run until steady state (or the cap).
    pub blocks_run: usize,
    /// Whether the periodicity test passed.
    pub(crate) settled: bool,
    /// Last relative block-to-block difference.
    pub(crate) residual: f64,
    /// Whether the coil left the curves' range (or the engine diverged).
    pub out_of_range: bool,
    /// Snapping notes (collisions that could not be avoided).
    pub(crate) warnings: Vec<String>,
}

/// The result of a sweep.
#[derive(Clone, Debug, Default, Serialize)]
pub struct SweepTable {
    /// Tidy rows.
    pub rows: Vec<Row>,
    /// One outcome per point × effect set.
    pub outcomes: Vec<PointOutcome>,
}

/// Why a sweep failed.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    /// A point could not be put on bins.
    #[error("stimulus: {0}")]
    Snap(#[from] SnapError),
    /// The engine refused the speaker or configuration.
    #[error("engine: {0}")]
    Engine(#[from] EngineError),
}

const SIGNALS: [(&str, &str); 4] = [("p", "Pa"), ("x", "m"), ("i", "A"), ("v", "m/s")];

fn signal_of(frames: &[Frame], signal: &str) -> Vec<f64> {
    frames
        .iter()
        .map(|f| match signal {
            "p" => f.pressure,
            "x" => f.displacement,
            "i" => f.current,
            _ => f.velocity,
        })
        .collect()
}

/// A point snapped to bins: block length and the (bin, volts) of each tone.
#[derive(Clone, Debug)]
struct Planned {
    block_len: usize,
    tones: Vec<(usize, f64)>,
    freq_hz: f64,
    level_v: f64,
    low: Option<(f64, f64)>,
    warnings: Vec<String>,
}

fn plan(ex: &Excitation, s: &SweepSettings) -> Result<Planned, SnapError> {
    let fs = s.steady.processor.sample_rate_hz;
    Ok(match *ex {
        Excitation::Single { freq_hz, volts } => {
            let p = snap::plan_single_tone(fs, freq_hz, s.min_block_s)?;
            Planned {
                block_len: p.block_len,
                tones: vec![(p.bin, volts)],
                freq_hz: p.freq_hz,
                level_v: volts,
                low: None,
                warnings: vec![],
            }
        }
        Excitation::TwoTone {
            low_hz,
            low_volts,
            high_hz,
            high_volts,
        } => {
            let p = snap::plan_two_tone(
                fs,
                low_hz,
                high_hz,
                s.min_block_s,
                s.imd_order,
                s.collision_order,
            )?;
            Planned {
                block_len: p.block_len,
                tones: vec![(p.low_bin, low_volts), (p.high_bin, high_volts)],
                freq_hz: p.high_hz,
                level_v: high_volts,
                low: Some((p.low_hz, low_volts)),
                warnings: p.warnings,
            }
        }
    })
}

/// Analyses one steady block into rows (without compression).
fn analyse(pl: &Planned, set: &EffectSet, frames: &[Frame], s: &SweepSettings) -> Vec<Row> {
    let mut rows = Vec::new();
    let mode = if pl.low.is_some() {
        "two-tone"
    } else {
        "single"
    };
    for (sig, unit) in SIGNALS {
        let spec = Spectrum::from_block(&signal_of(frames, sig));
        let mut push = |component: String, value: Option<f64>, unit: &str| {
            if let Some(value) = value {
                rows.push(Row {
                    mode: mode.into(),
                    effects: set.key.clone(),
                    freq_hz: pl.freq_hz,
                    level_v: pl.level_v,
                    low_hz: pl.low.map(|l| l.0),
                    low_v: pl.low.map(|l| l.1),
                    signal: sig.into(),
                    component,
                    value,
                    unit: unit.into(),
                });
            }
        };
        push("dc".into(), Some(spec.dc()), unit);
        match pl.tones.as_slice() {
            [(k, _)] => {
                push("fundamental".into(), spec.peak_amplitude(*k), unit);
                for n in 2..=s.max_harmonic {
                    push(
                        format!("h{n}"),
                        iec::harmonic_distortion(&spec, *k, n),
                        "ratio",
                    );
                }
                push(
                    "thd".into(),
                    iec::total_harmonic_distortion(&spec, *k, s.max_harmonic),
                    "ratio",
                );
            }
            [(kl, _), (kh, _)] => {
                push("low".into(), spec.peak_amplitude(*kl), unit);
                push("high".into(), spec.peak_amplitude(*kh), unit);
                for order in 2..=s.imd_order.max(2) {
                    push(
                        format!("d{order}"),
                        iec::modulation_distortion(&spec, *kl, *kh, order),
                        "ratio",
                    );
                    let m = order - 1;
                    push(
                        format!("diff{m}"),
                        iec::intermod_amplitude(&spec, *kl, *kh, m, false),
                        unit,
                    );
                    push(
                        format!("sum{m}"),
                        iec::intermod_amplitude(&spec, *kl, *kh, m, true),
                        unit,
                    );
                }
            }
            _ => unreachable!("one or two tones"),
        }
    }
    rows
}

struct Job<'a> {
    point: usize,
    set: &'a EffectSet,
    unit_reference: bool,
}

struct JobOut {
    point: usize,
    unit_reference: bool,
    outcome: PointOutcome,
    rows: Vec<Row>,
}

fn progress_bar(len: usize, enabled: bool) -> indicatif::ProgressBar {
    if enabled && std::io::stderr().is_terminal() {
        let pb = indicatif::ProgressBar::new(len as u64);
        if let Ok(style) = indicatif::ProgressStyle::with_template(
            "{bar:40} {pos}/{len} points  {elapsed} (eta {eta})",
        ) {
            pb.set_style(style);
        }
        pb
    } else {
        indicatif::ProgressBar::hidden()
    }
}

/// Runs every excitation with every effect set, in parallel; see the module docs.
pub fn run_sweep(
    speaker: &Speaker,
    points: &[Excitation],
    sets: &[EffectSet],
    settings: &SweepSettings,
) -> Result<SweepTable, SweepError> {
    let planned: Vec<Planned> = points
        .iter()
        .map(|p| plan(p, settings))
        .collect::<Result<_, _>>()?;
    let linear = EffectSet::none();
    // One list of jobs per effect set (and the linear reference), in point order; each list is
    // cut into chains that one processor runs in sequence (continuation), chains in parallel.
    let mut groups: Vec<Vec<Job>> = Vec::new();
    for set in sets {
        groups.push(
            (0..planned.len())
                .map(|point| Job {
                    point,
                    set,
                    unit_reference: false,
                })
                .collect(),
        );
    }
    if settings.compression {
        groups.push(
            (0..planned.len())
                .map(|point| Job {
                    point,
                    set: &linear,
                    unit_reference: true,
                })
                .collect(),
        );
    }
    let total: usize = groups.iter().map(Vec::len).sum();
    let chain_len = if settings.continuation {
        total.div_ceil(2 * rayon::current_num_threads()).max(1)
    } else {
        1
    };
    let chains: Vec<&[Job]> = groups.iter().flat_map(|g| g.chunks(chain_len)).collect();
    let pb = progress_bar(total, settings.progress);
    let outs: Vec<JobOut> = chains
        .par_iter()
        .map(|chain| -> Result<Vec<JobOut>, SweepError> {
            let mut runner =
                steady::SteadyRunner::new(speaker, &settings.steady, chain[0].set.strengths)?;
            let mut outs = Vec::with_capacity(chain.len());
            for job in chain.iter() {
                let pl = &planned[job.point];
                // The linear reference runs at 1 V per tone and is scaled: the model is linear.
                let tones: Vec<(usize, f64)> = pl
                    .tones
                    .iter()
                    .map(|&(k, u)| (k, if job.unit_reference { 1.0 } else { u }))
                    .collect();
                let block = steady::tone_block(pl.block_len, &tones);
                let st = runner.run(&block);
                let rows = analyse(pl, job.set, &st.frames, settings);
                pb.inc(1);
                outs.push(JobOut {
                    point: job.point,
                    unit_reference: job.unit_reference,
                    outcome: PointOutcome {
                        requested: points[job.point],
                        effects: job.set.key.clone(),
                        block_len: pl.block_len,
                        blocks_run: st.blocks_run,
                        settled: st.settled,
                        residual: st.residual,
                        out_of_range: st.out_of_range,
                        warnings: pl.warnings.clone(),
                    },
                    rows,
                });
            }
            Ok(outs)
        })
        .collect::<Result<Vec<Vec<JobOut>>, _>>()?
        .into_iter()
        .flatten()
        .collect();
    pb.finish_and_clear();
    let mut table = SweepTable::default();
    // Linear fundamental per volt, per point and signal.
    let mut reference: HashMap<(usize, String), f64> = HashMap::new();
    for o in outs.iter().filter(|o| o.unit_reference) {
        for r in &o.rows {
            if r.component == "fundamental" || r.component == "high" {
                reference.insert((o.point, r.signal.clone()), r.value);
            }
        }
    }
    for o in outs.into_iter().filter(|o| !o.unit_reference) {
        let mut extra = Vec::new();
        for r in &o.rows {
            if r.component == "fundamental" || r.component == "high" {
                if let Some(per_volt) = reference.get(&(o.point, r.signal.clone())) {
                    let linear = per_volt * r.level_v;
                    if linear > 0.0 && r.value > 0.0 {
                        let mut c = r.clone();
                        c.component = "compression_db".into();
                        c.value = 20.0 * (r.value / linear).log10();
                        c.unit = "dB".into();
                        extra.push(c);
                    }
                }
            }
        }
        table.rows.extend(o.rows);
        table.rows.extend(extra);
        table.outcomes.push(o.outcome);
    }
    Ok(table)
}

impl SweepTable {
    /// The `(x, value)` points of the rows of one effect set, signal and component that `keep`
    /// accepts, `point` giving each row's pair, sorted by x.
    fn select(
        &self,
        effects: &str,
        signal: &str,
        component: &str,
        keep: impl Fn(&Row) -> bool,
        point: impl Fn(&Row) -> (f64, f64),
    ) -> Vec<(f64, f64)> {
        let mut v: Vec<(f64, f64)> = self
            .rows
            .iter()
            .filter(|r| {
                r.effects == effects && r.signal == signal && r.component == component && keep(r)
            })
            .map(point)
            .collect();
        v.sort_by(|a, b| a.0.total_cmp(&b.0));
        v
    }

    /// `(freq_hz, value)` of one curve: effect set, signal, component, at the level `level_v`
    /// (peak V of the swept tone, matched to 1e-9 relative), sorted by frequency.
    pub fn curve(
        &self,
        effects: &str,
        signal: &str,
        component: &str,
        level_v: f64,
    ) -> Vec<(f64, f64)> {
        self.select(
            effects,
            signal,
            component,
            |r| (r.level_v - level_v).abs() <= 1e-9 * level_v.abs().max(1e-12),
            |r| (r.freq_hz, r.value),
        )
    }

    /// `(level_v, value)` of one curve over levels at one frequency (matched to 1e-6 relative).
    pub fn over_level(
        &self,
        effects: &str,
        signal: &str,
        component: &str,
        freq_hz: f64,
    ) -> Vec<(f64, f64)> {
        self.select(
            effects,
            signal,
            component,
            |r| (r.freq_hz - freq_hz).abs() <= 1e-6 * freq_hz,
            |r| (r.level_v, r.value),
        )
    }

    /// The distinct levels (V) in the table, ascending.
    pub(crate) fn levels(&self) -> Vec<f64> {
        let mut v: Vec<f64> = self.rows.iter().map(|r| r.level_v).collect();
        v.sort_by(f64::total_cmp);
        v.dedup_by(|a, b| (*a - *b).abs() <= 1e-9 * b.abs().max(1e-12));
        v
    }

    /// The distinct effect set keys, in first-seen order.
    pub(crate) fn effect_keys(&self) -> Vec<String> {
        let mut v: Vec<String> = Vec::new();
        for r in &self.rows {
            if !v.contains(&r.effects) {
                v.push(r.effects.clone());
            }
        }
        v
    }

    /// Number of point × effect-set runs that did not settle.
    pub fn unsettled(&self) -> usize {
        self.outcomes.iter().filter(|o| !o.settled).count()
    }
}

/// `n` log-spaced frequencies from `lo_hz` to `hi_hz` (inclusive; `n = 1` gives `lo_hz`).
pub fn log_space(lo_hz: f64, hi_hz: f64, n: usize) -> Vec<f64> {
    if n <= 1 {
        return vec![lo_hz];
    }
    (0..n)
        .map(|j| lo_hz * (hi_hz / lo_hz).powf(j as f64 / (n - 1) as f64))
        .collect()
}
