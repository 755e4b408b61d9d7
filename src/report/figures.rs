//! The standard figures of a sweep, in the paper's style (Figs. 12–33): which component of
//! which signal over frequency, one curve per level, or per effect set (separated
//! nonlinearities dashed, all effects bold).

use crate::analysis::sweep::SweepTable;
use crate::model::Effect;

use super::plot::{PlotSpec, Scale, Series};

/// A named figure ready to draw.
#[derive(Clone, Debug)]
pub struct Figure {
    /// File-name suffix ("thd-p", "d2-p", …).
    pub name: String,
    /// Axes and title.
    pub spec: PlotSpec,
    /// Curves.
    pub series: Vec<Series>,
}

/// Plot label of an effect set key.
pub(crate) fn effect_label(key: &str) -> String {
    match key {
        "all" => "all effects".into(),
        "none" => "linear".into(),
        k => Effect::from_key(k)
            .map(|e| e.label().to_string())
            .unwrap_or_else(|| k.to_string()),
    }
}

fn signal_name(signal: &str) -> &'static str {
    match signal {
        "p" => "sound pressure",
        "x" => "displacement",
        "i" => "current",
        _ => "velocity",
    }
}

/// What one figure shows: a component of a signal, how to scale it for display.
struct Quantity {
    signal: &'static str,
    component: &'static str,
    /// Display: ratio → % (or dB), or SI value × factor.
    ratio: bool,
    factor: f64,
    y_label: &'static str,
    title: &'static str,
}

impl Quantity {
    /// A value of the table as displayed: a ratio in % (or dB), else SI × `factor`.
    fn shown(&self, v: f64, db: bool) -> f64 {
        if self.ratio {
            super::plot::ratio_in(v, db)
        } else {
            v * self.factor
        }
    }

    /// The axis label; a ratio shown in dB says "dB" instead of "%".
    fn y_label(&self, db: bool) -> String {
        if self.ratio && db {
            self.y_label.replace("/ %", "/ dB")
        } else {
            self.y_label.to_string()
        }
    }
}

/// The quantities of the standard figures (paper Figs. 12–33).
const D2: Quantity = Quantity {
    signal: "p",
    component: "d2",
    ratio: true,
    factor: 1.0,
    y_label: "d2 / %",
    title: "2nd-order modulation distortion",
};
const D3: Quantity = Quantity {
    signal: "p",
    component: "d3",
    ratio: true,
    factor: 1.0,
    y_label: "d3 / %",
    title: "3rd-order modulation distortion",
};
const DC: Quantity = Quantity {
    signal: "x",
    component: "dc",
    ratio: false,
    factor: 1e3,
    y_label: "DC displacement / mm",
    title: "DC component",
};
const FUNDAMENTAL: Quantity = Quantity {
    signal: "x",
    component: "fundamental",
    ratio: false,
    factor: 1e3,
    y_label: "fundamental displacement (peak) / mm",
    title: "fundamental",
};
const THD: Quantity = Quantity {
    signal: "p",
    component: "thd",
    ratio: true,
    factor: 1.0,
    y_label: "THD / %",
    title: "total harmonic distortion",
};
const H2: Quantity = Quantity {
    signal: "p",
    component: "h2",
    ratio: true,
    factor: 1.0,
    y_label: "d2 (2nd harmonic) / %",
    title: "2nd-order harmonic distortion",
};
const H3: Quantity = Quantity {
    signal: "p",
    component: "h3",
    ratio: true,
    factor: 1.0,
    y_label: "d3 (3rd harmonic) / %",
    title: "3rd-order harmonic distortion",
};
/// Compression of the fundamental against the linear model.
const COMPRESSION: Quantity = Quantity {
    signal: "p",
    component: "compression_db",
    ratio: false,
    factor: 1.0,
    y_label: "fundamental re linear / dB",
    title: "compression",
};
/// Compression of the high tone of a two-tone sweep.
const COMPRESSION_OF_F_HIGH: Quantity = Quantity {
    title: "compression of f_high",
    ..COMPRESSION
};

fn figure_for(table: &SweepTable, q: &Quantity, db: bool, prefix: &str) -> Option<Figure> {
    let keys = table.effect_keys();
    let levels = table.levels();
    let shown = |v: f64| q.shown(v, db);
    let mut series = Vec::new();
    let separated = keys.len() > 1;
    if separated {
        // One curve per effect set at the highest level; "all" bold, others dashed.
        let level = *levels.last()?;
        for key in &keys {
            if key == "none" && q.ratio {
                continue; // the linear model has no distortion to show
            }
            let pts: Vec<(f64, f64)> = table
                .curve(key, q.signal, q.component, level)
                .into_iter()
                .map(|(f, v)| (f, shown(v)))
                .collect();
            if !pts.is_empty() {
                series.push(Series {
                    label: effect_label(key),
                    points: pts,
                    dashed: key != "all",
                });
            }
        }
    } else {
        for &level in &levels {
            let pts: Vec<(f64, f64)> = table
                .curve(&keys[0], q.signal, q.component, level)
                .into_iter()
                .map(|(f, v)| (f, shown(v)))
                .collect();
            if !pts.is_empty() {
                series.push(Series {
                    label: format!("U = {level} V"),
                    points: pts,
                    dashed: false,
                });
            }
        }
    }
    if series.is_empty() {
        return None;
    }
    let y_label = q.y_label(db);
    let y_scale = if q.ratio && !db {
        Scale::Log
    } else {
        Scale::Linear
    };
    Some(Figure {
        name: format!("{}-{}", q.component, q.signal),
        spec: PlotSpec {
            title: format!("{prefix}{} ({})", q.title, signal_name(q.signal)),
            x_label: if table.rows.first().is_some_and(|r| r.low_hz.is_some()) {
                "frequency f_high / Hz".into()
            } else {
                "frequency f / Hz".into()
            },
            y_label,
            x_scale: Scale::Log,
            y_scale,
            markers: vec![],
        },
        series,
    })
}

/// The standard figures of a frequency sweep (single tone or two-tone); `db` shows
/// distortion in dB instead of %.
pub fn sweep_figures(table: &SweepTable, db: bool, prefix: &str) -> Vec<Figure> {
    let two_tone = table.rows.first().is_some_and(|r| r.low_hz.is_some());
    let list = if two_tone {
        vec![D2, D3, DC, COMPRESSION_OF_F_HIGH]
    } else {
        vec![FUNDAMENTAL, DC, THD, H2, H3, COMPRESSION]
    };
    list.iter()
        .filter_map(|qq| figure_for(table, qq, db, prefix))
        .collect()
}

/// Figures of an amplitude sweep at one frequency: the measures over the voltage.
pub fn amplitude_figures(table: &SweepTable, db: bool, prefix: &str) -> Vec<Figure> {
    let two_tone = table.rows.first().is_some_and(|r| r.low_hz.is_some());
    let Some(freq) = table.rows.first().map(|r| r.freq_hz) else {
        return vec![];
    };
    let comps = if two_tone {
        vec![D2, D3, DC]
    } else {
        vec![FUNDAMENTAL, DC, THD]
    };
    let mut out = Vec::new();
    for q in &comps {
        let (signal, component) = (q.signal, q.component);
        let mut series = Vec::new();
        for key in table.effect_keys() {
            if key == "none" && q.ratio {
                continue;
            }
            let pts: Vec<(f64, f64)> = table
                .over_level(&key, signal, component, freq)
                .into_iter()
                .map(|(u, v)| (u, q.shown(v, db)))
                .collect();
            series.push(Series {
                label: effect_label(&key),
                points: pts,
                dashed: key != "all",
            });
        }
        let y_label = q.y_label(db);
        out.push(Figure {
            name: format!("{component}-{signal}-vs-level"),
            spec: PlotSpec {
                title: format!(
                    "{prefix}{component} ({}) vs voltage at {freq:.1} Hz",
                    signal_name(signal)
                ),
                x_label: "peak voltage U / V".into(),
                y_label,
                x_scale: Scale::Linear,
                y_scale: Scale::Linear,
                markers: vec![],
            },
            series,
        });
    }
    out
}
