//! One self-contained HTML page (inline SVG, no network): limits, curves with the limits
//! marked, sweep plots, and the dominant source of distortion per frequency band.

use crate::analysis::limits::{self, Limit};
use crate::analysis::sweep::SweepTable;
use crate::model::Speaker;

use super::figures::{effect_label, Figure};
use super::plot::{PlotSpec, Scale, Series};

/// Escapes text for HTML.
pub(crate) fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// The page being built.
#[derive(Clone, Debug)]
pub struct Page {
    body: String,
    title: String,
}

/// The dominant separated nonlinearity of one measure in one band.
#[derive(Clone, Debug, PartialEq)]
pub struct DominantRow {
    /// Component ("h2", "d2", …), of the sound pressure.
    pub(crate) component: String,
    /// Band edges in Hz.
    pub band_hz: (f64, f64),
    /// Mean value with every effect on (ratio).
    pub(crate) all: Option<f64>,
    /// The largest separated contribution: effect key and mean value (ratio).
    pub dominant: Option<(String, f64)>,
    /// The second largest.
    pub(crate) second: Option<(String, f64)>,
}

impl Page {
    /// A new page titled `title`.
    pub fn new(title: &str) -> Page {
        Page {
            body: format!("<h1>{}</h1>\n", escape(title)),
            title: title.to_string(),
        }
    }
    /// A section heading.
    pub fn heading(&mut self, text: &str) {
        self.body += &format!("<h2>{}</h2>\n", escape(text));
    }
    /// A paragraph.
    pub fn paragraph(&mut self, text: &str) {
        self.body += &format!("<p>{}</p>\n", escape(text));
    }
    /// An inline SVG figure (the XML declaration is dropped).
    pub fn figure(&mut self, svg: &str) {
        let start = svg.find("<svg").unwrap_or(0);
        self.body += &format!("<div class=\"fig\">{}</div>\n", &svg[start..]);
    }
    /// A table of text cells (escaped), the first row as header.
    pub(crate) fn table(&mut self, header: &[&str], rows: &[Vec<String>]) {
        self.body += "<table><tr>";
        for h in header {
            self.body += &format!("<th>{}</th>", escape(h));
        }
        self.body += "</tr>\n";
        for r in rows {
            self.body += "<tr>";
            for c in r {
                self.body += &format!("<td>{}</td>", escape(c));
            }
            self.body += "</tr>\n";
        }
        self.body += "</table>\n";
    }
    /// Notes on settling and range of a sweep.
    pub fn run_note(&mut self, t: &SweepTable) {
        let n = t.outcomes.len();
        let blocks: usize = t.outcomes.iter().map(|o| o.blocks_run).sum();
        let oor = t.outcomes.iter().filter(|o| o.out_of_range).count();
        let warned = t.outcomes.iter().filter(|o| !o.warnings.is_empty()).count();
        self.paragraph(&format!(
            "{n} runs, {} settled (mean {:.1} blocks); coil outside the curves' range in {oor}; bin collisions in {warned}.",
            n - t.unsettled(),
            blocks as f64 / n.max(1) as f64
        ));
    }
    /// The limits as a table.
    pub fn limits_table(&mut self, list: &[Limit]) {
        self.body +=
            "<table><tr><th>limit</th><th>|x| / mm</th><th>side</th><th>criterion</th></tr>\n";
        for l in list {
            let x = l
                .excursion_m
                .map(|x| format!("{:.2}", x * 1e3))
                .unwrap_or_else(|| format!("&gt; {:.1}", l.searched_m * 1e3));
            self.body += &format!(
                "<tr><td>{}</td><td>{x}</td><td>{:?}</td><td>{}</td></tr>\n",
                l.name,
                l.side,
                escape(&l.criterion)
            );
        }
        if let Some(l) = limits::xmax(list) {
            self.body += &format!(
                "<tr><th>Xmax</th><th>{:.2}</th><th>{:?}</th><th>limited by {}</th></tr>\n",
                l.excursion_m.unwrap_or(f64::NAN) * 1e3,
                l.side,
                l.name
            );
        }
        self.body += "</table>\n";
    }
    /// The dominant-source table.
    pub fn dominant_table(&mut self, rows: &[DominantRow]) {
        self.body += "<table><tr><th>measure</th><th>band / Hz</th><th>all effects</th><th>dominant alone</th><th>next</th></tr>\n";
        let pct = |v: f64| format!("{:.3} %", 100.0 * v);
        for r in rows {
            let cell = |d: &Option<(String, f64)>| {
                d.as_ref()
                    .map(|(k, v)| format!("{} ({})", escape(&effect_label(k)), pct(*v)))
                    .unwrap_or_else(|| "–".into())
            };
            self.body += &format!(
                "<tr><td>{}</td><td>{:.0} – {:.0}</td><td>{}</td><td>{}</td><td>{}</td></tr>\n",
                r.component,
                r.band_hz.0,
                r.band_hz.1,
                r.all.map(pct).unwrap_or_else(|| "–".into()),
                cell(&r.dominant),
                cell(&r.second)
            );
        }
        self.body += "</table>\n";
    }
    /// The finished HTML document.
    pub fn finish(&self) -> String {
        format!(
            "<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>{}</title><style>\
             body{{font-family:sans-serif;max-width:960px;margin:auto}} table{{border-collapse:collapse;margin:1em 0}}\
             td,th{{border:1px solid #aaa;padding:3px 8px;text-align:left}} .fig svg{{max-width:100%;height:auto}}\
             </style></head><body>\n{}</body></html>\n",
            escape(&self.title),
            self.body
        )
    }
}

/// Plots of Bl(x), Kms(x) and Le(x) over their data ranges, with ±Xmax and each limit marked.
pub fn curve_figures(spk: &Speaker, list: &[Limit]) -> Vec<Figure> {
    let (lo, hi) = spk.curve_range_m();
    let (lo, hi) = (
        if lo.is_finite() { lo } else { -0.01 },
        if hi.is_finite() { hi } else { 0.01 },
    );
    let xs: Vec<f64> = (0..=200)
        .map(|j| lo + (hi - lo) * j as f64 / 200.0)
        .collect();
    let mut markers = Vec::new();
    for l in list {
        if let Some(x) = l.excursion_m {
            if x < hi.max(-lo) {
                let signs: &[f64] = match l.side {
                    limits::Side::Positive => &[1.0],
                    limits::Side::Negative => &[-1.0],
                    limits::Side::Both => &[-1.0, 1.0],
                };
                for s in signs {
                    markers.push((s * x * 1e3, l.name.to_string()));
                }
            }
        }
    }
    let shift = spk.coil_shift_m;
    let curve = |name: &str, title: &str, y_label: &str, f: &dyn Fn(f64) -> f64| Figure {
        name: name.into(),
        spec: PlotSpec {
            title: format!("{}: {title}", spk.name()),
            x_label: "displacement x / mm (x > 0: coil out)".into(),
            y_label: y_label.into(),
            x_scale: Scale::Linear,
            y_scale: Scale::Linear,
            markers: markers.clone(),
        },
        series: vec![Series {
            label: title.into(),
            points: xs.iter().map(|&x| (x * 1e3, f(x))).collect(),
            dashed: false,
        }],
    };
    vec![
        curve("curve-bl", "force factor Bl(x)", "Bl / (N/A)", &|x| {
            spk.bl.value(x + shift)
        }),
        curve("curve-kms", "stiffness Kms(x)", "Kms / (N/mm)", &|x| {
            spk.kms.value(x) * 1e-3
        }),
        curve("curve-cms", "compliance Cms(x)", "Cms / (mm/N)", &|x| {
            1e3 / spk.kms.value(x)
        }),
        curve("curve-le", "inductance Le(x)", "Le / mH", &|x| {
            spk.le.value(x) * 1e3
        }),
    ]
}

/// Per octave band of the sweep and per component of the sound pressure: the mean with every
/// effect on and the largest separated contributions (effects alone), at the table's highest level.
pub fn dominant_sources(t: &SweepTable, components: &[&str]) -> Vec<DominantRow> {
    let Some(&level) = t.levels().last() else {
        return vec![];
    };
    let freqs: Vec<f64> = t
        .curve(
            "all",
            "p",
            components.first().copied().unwrap_or("h2"),
            level,
        )
        .iter()
        .map(|p| p.0)
        .collect();
    let (Some(&f0), Some(&f1)) = (freqs.first(), freqs.last()) else {
        return vec![];
    };
    let mut bands = Vec::new();
    let mut lo = f0;
    while lo <= f1 {
        bands.push((lo, lo * 2.0));
        lo *= 2.0;
    }
    let mean_in = |pts: &[(f64, f64)], band: (f64, f64)| {
        let v: Vec<f64> = pts
            .iter()
            .filter(|p| p.0 >= band.0 && p.0 < band.1)
            .map(|p| p.1)
            .collect();
        (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
    };
    let mut rows = Vec::new();
    for &c in components {
        let all = t.curve("all", "p", c, level);
        for &band in &bands {
            let mut ranked: Vec<(String, f64)> = t
                .effect_keys()
                .into_iter()
                .filter(|k| k != "all" && k != "none")
                .filter_map(|k| mean_in(&t.curve(&k, "p", c, level), band).map(|v| (k, v)))
                .collect();
            ranked.sort_by(|a, b| b.1.total_cmp(&a.1));
            let all_mean = mean_in(&all, band);
            if all_mean.is_none() {
                continue;
            }
            rows.push(DominantRow {
                component: c.to_string(),
                band_hz: band,
                all: all_mean,
                dominant: ranked.first().cloned(),
                second: ranked.get(1).cloned(),
            });
        }
    }
    rows
}
