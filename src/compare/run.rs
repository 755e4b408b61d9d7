//! Compare a model with a recording: simulate the model with the measured
//! voltage (engine, offline), then report every measured channel (see
//! [`super::compare_channel`]). Also the report's HTML page.

use super::report::{db, html_page, html_table, svg_plot, thin, Axes, Series};
use super::{
    compare_channel, segment, ChannelInput, ChannelReport, CompareOptions, SegmentOptions,
    Segmentation,
};
use crate::engine::Output;
use crate::engine::{render_offline, EngineError, Oversampling};
use crate::measurement::recording::{MicDistance, Recording};
use crate::model::{Speaker, Strengths};
use crate::report::html::escape;
use serde::Serialize;
use std::fmt::Write;

/// A comparison of one model with one recording.
#[derive(Clone, Debug, Serialize)]
pub struct CompareReport {
    /// Model name.
    pub(crate) model: String,
    /// Measurement origin.
    pub(crate) measurement: String,
    /// Sample rate, Hz.
    pub(crate) sample_rate_hz: f64,
    /// Duration, s.
    pub(crate) duration_s: f64,
    /// The microphone distance the pressure was simulated at, and where it came from.
    pub mic_distance: MicDistance,
    /// Segmentation of the voltage.
    pub(crate) segmentation: Segmentation,
    /// Per channel.
    pub channels: Vec<ChannelReport>,
    #[serde(skip)]
    /// Measured and (aligned) predicted samples per channel, for plots.
    pub(crate) traces: Vec<(Vec<f64>, Vec<f64>)>,
}

/// [`compare_channel`] for one channel of `rec`: its quantity and unit, the recording's
/// voltage and sample rate; `measured` and `predicted` are that channel's samples (SI).
pub(crate) fn compare_recorded_channel(
    rec: &Recording,
    channel: Output,
    measured: &[f64],
    predicted: &[f64],
    segmentation: &Segmentation,
    opts: &CompareOptions,
) -> ChannelReport {
    compare_channel(
        ChannelInput {
            quantity: channel.key(),
            unit: channel.unit(),
            measured,
            predicted,
        },
        &rec.voltage,
        rec.sample_rate_hz,
        segmentation,
        opts,
    )
}

/// Simulate `spk` with the recording's voltage and compare every channel. The microphone is
/// at the recording's set-up distance when it states one, else at the model's
/// ([`Recording::speaker_at_setup`]); the report names the distance and its source.
pub fn compare_recording(
    spk: &Speaker,
    st: Strengths,
    rec: &Recording,
    opts: &CompareOptions,
    oversampling: Oversampling,
) -> Result<CompareReport, EngineError> {
    let cfg = crate::engine::ProcessorConfig::for_measurement(rec.sample_rate_hz, oversampling);
    let frames = render_offline(&rec.speaker_at_setup(spk), &cfg, st, &rec.voltage_f32())?;
    let seg = segment(&rec.voltage, rec.sample_rate_hz, &SegmentOptions::default());
    let mut channels = Vec::new();
    let mut traces = Vec::new();
    for (c, m) in &rec.channels {
        let p: Vec<f64> = frames.iter().map(|f| c.of(f)).collect();
        let r = compare_recorded_channel(rec, *c, m, &p, &seg, opts);
        traces.push((m.clone(), r.nuisance.apply(&p, rec.sample_rate_hz)));
        channels.push(r);
    }
    Ok(CompareReport {
        model: spk.name().to_string(),
        measurement: rec.origin.clone(),
        sample_rate_hz: rec.sample_rate_hz,
        duration_s: rec.len() as f64 / rec.sample_rate_hz,
        mic_distance: rec.mic_distance_for(spk),
        segmentation: seg,
        channels,
        traces,
    })
}

/// Plain-text summary, one line per channel.
pub fn summary_text(r: &CompareReport) -> String {
    let mut s = format!(
        "{} vs {} ({:.2} s at {} Hz)\n",
        r.model, r.measurement, r.duration_s, r.sample_rate_hz
    );
    let _ = writeln!(s, "  {}", mic_distance_text(&r.mic_distance));
    for c in &r.channels {
        let _ = writeln!(
            s,
            "  {:13} error {:7.1} dB (raw {:6.1} dB)  noise floor {:>7}  delay {:+.1} µs  gain {:.4}",
            c.quantity,
            c.error_db,
            c.error_raw_db,
            c.noise_floor_db.map(|n| format!("{n:.1} dB")).unwrap_or_else(|| "–".into()),
            c.nuisance.delay_s * 1e6,
            c.nuisance.gain
        );
    }
    s
}

/// "pressure simulated at 2 m (from …)": the distance used and its source, one line.
pub fn mic_distance_text(d: &MicDistance) -> String {
    format!(
        "pressure simulated at mic distance {} m (from {})",
        d.distance_m,
        d.source.describe()
    )
}

/// The HTML body for one comparison (used by `compare` and `demo`).
pub fn html_body(r: &CompareReport) -> String {
    let mut b = String::new();
    let _ = write!(
        b,
        "<p>Model <b>{}</b> vs measurement <b>{}</b>, {:.2} s at {} Hz; {}.</p>",
        escape(&r.model),
        escape(&r.measurement),
        r.duration_s,
        r.sample_rate_hz,
        escape(&mic_distance_text(&r.mic_distance))
    );
    let _ = write!(
        b,
        "<p class=\"verdict\">{}</p>",
        escape(&super::summary::where_the_model_fails(&r.channels))
    );
    let rows: Vec<Vec<String>> = r
        .channels
        .iter()
        .map(|c| {
            vec![
                c.quantity.clone(),
                db(c.error_db),
                db(c.error_raw_db),
                c.noise_floor_db.map(db).unwrap_or_else(|| "–".into()),
                format!("{:+.1}", c.nuisance.delay_s * 1e6),
                format!("{:.4}", c.nuisance.gain),
            ]
        })
        .collect();
    b.push_str(&html_table(
        &[
            "signal",
            "error dB",
            "error before delay/gain dB",
            "noise floor dB",
            "delay µs",
            "gain",
        ],
        &rows,
    ));
    let fs = r.sample_rate_hz;
    for (c, (m, p)) in r.channels.iter().zip(&r.traces) {
        let _ = write!(b, "<h2>{} ({})</h2>", c.quantity, c.unit);
        // Overlay: 50 ms of the loudest segment.
        if let Some(seg) = r
            .segmentation
            .segments
            .iter()
            .max_by(|a, b| a.voltage_rms_v.total_cmp(&b.voltage_rms_v))
        {
            let start = seg.span.start + seg.span.len() / 2;
            let end = (start + (0.05 * fs) as usize).min(m.len());
            let t = |i: usize| i as f64 / fs;
            b.push_str(&svg_plot(
                &Axes {
                    title: "measured vs predicted (50 ms of the loudest segment)",
                    x_label: "time s",
                    y_label: &c.unit,
                    log_x: false,
                },
                &[
                    Series {
                        label: "measured",
                        color: "#222",
                        points: (start..end).map(|i| (t(i), m[i])).collect(),
                    },
                    Series {
                        label: "predicted",
                        color: "#d33",
                        points: (start..end).map(|i| (t(i), p[i])).collect(),
                    },
                    Series {
                        label: "residual",
                        color: "#36c",
                        points: (start..end).map(|i| (t(i), m[i] - p[i])).collect(),
                    },
                ],
            ));
        }
        // Residual over the whole recording.
        let all: Vec<(f64, f64)> = (0..m.len()).map(|i| (i as f64 / fs, m[i] - p[i])).collect();
        let meas: Vec<(f64, f64)> = (0..m.len()).map(|i| (i as f64 / fs, m[i])).collect();
        b.push_str(&svg_plot(
            &Axes {
                title: "whole recording: measured and residual",
                x_label: "time s",
                y_label: &c.unit,
                log_x: false,
            },
            &[
                Series {
                    label: "measured",
                    color: "#999",
                    points: thin(&meas, 1500),
                },
                Series {
                    label: "residual",
                    color: "#36c",
                    points: thin(&all, 1500),
                },
            ],
        ));
        b.push_str(&svg_plot(
            &Axes {
                title: "by 1/3 octave: signal and residual re total measured",
                x_label: "Hz",
                y_label: "dB",
                log_x: true,
            },
            &[
                Series {
                    label: "measured",
                    color: "#222",
                    points: c
                        .bands
                        .iter()
                        .map(|x| (x.centre_hz, x.measured_share_db))
                        .collect(),
                },
                Series {
                    label: "residual",
                    color: "#36c",
                    points: c
                        .bands
                        .iter()
                        .map(|x| (x.centre_hz, x.residual_share_db))
                        .collect(),
                },
            ],
        ));
        b.push_str(&svg_plot(
            &Axes {
                title: "error over time (re overall RMS)",
                x_label: "time s",
                y_label: "dB",
                log_x: false,
            },
            &[
                Series {
                    label: "residual",
                    color: "#36c",
                    points: c
                        .time
                        .iter()
                        .map(|x| (x.start_s, x.error_re_overall_db.max(-160.0)))
                        .collect(),
                },
                Series {
                    label: "signal",
                    color: "#999",
                    points: c
                        .time
                        .iter()
                        .map(|x| (x.start_s, x.level_re_overall_db.max(-160.0)))
                        .collect(),
                },
            ],
        ));
        let rows: Vec<Vec<String>> = c
            .segments
            .iter()
            .map(|s| {
                vec![
                    format!("{:.2}", s.start_s),
                    format!("{:.3}", s.voltage_rms_v),
                    db(s.error_db),
                ]
            })
            .collect();
        b.push_str("<h3>by level segment</h3>");
        b.push_str(&html_table(&["start s", "V rms", "error dB"], &rows));
        for sc in &c.components {
            let _ = write!(
                b,
                "<h3>components of segment {} ({:?})</h3>",
                sc.segment, sc.kind
            );
            let rows: Vec<Vec<String>> = sc
                .components
                .iter()
                .map(|x| {
                    vec![
                        x.name.clone(),
                        format!("{:.1}", x.freq_hz),
                        format!("{:.4e}", x.measured),
                        format!("{:.4e}", x.predicted),
                        db(x.diff_db),
                    ]
                })
                .collect();
            b.push_str(&html_table(
                &["component", "Hz", "measured", "predicted", "pred − meas dB"],
                &rows,
            ));
        }
    }
    b
}

/// A whole HTML page for one comparison.
pub fn html_report(r: &CompareReport) -> String {
    html_page("voicecoil compare", &html_body(r))
}
