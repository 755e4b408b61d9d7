//! Report output: a self-contained HTML page with inline SVG plots (overlays
//! of measured and predicted signals and spectra, residuals, error tables).
//! The plots are drawn by the `report::plot` stack; text is escaped by
//! `report::html::escape`. JSON output is the serde form of the report structs.

use crate::report::html::escape;
use crate::report::plot::{self, LegendPlace, Look, PlotSpec, Scale};
use plotters::style::RGBColor;
use std::fmt::Write;

/// One line of a plot.
pub(crate) struct Series<'a> {
    /// Legend text; empty: no legend entry.
    pub label: &'a str,
    /// CSS colour, `#rgb` or `#rrggbb`.
    pub(crate) color: &'a str,
    /// Points (x, y).
    pub points: Vec<(f64, f64)>,
}

/// Axes of a plot.
pub(crate) struct Axes<'a> {
    /// Title above the plot.
    pub(crate) title: &'a str,
    /// x-axis label.
    pub(crate) x_label: &'a str,
    /// y-axis label.
    pub(crate) y_label: &'a str,
    /// Logarithmic x axis.
    pub(crate) log_x: bool,
}

/// Thin a series to at most `max_points` (min/max per bucket keeps peaks).
pub(crate) fn thin(points: &[(f64, f64)], max_points: usize) -> Vec<(f64, f64)> {
    if points.len() <= max_points || max_points < 4 {
        return points.to_vec();
    }
    let bucket = points.len().div_ceil(max_points / 2);
    let mut out = Vec::with_capacity(max_points + 2);
    for chunk in points.chunks(bucket) {
        let (mut lo, mut hi) = (chunk[0], chunk[0]);
        for p in chunk {
            if p.1 < lo.1 {
                lo = *p;
            }
            if p.1 > hi.1 {
                hi = *p;
            }
        }
        if lo.0 <= hi.0 {
            out.push(lo);
            out.push(hi);
        } else {
            out.push(hi);
            out.push(lo);
        }
    }
    out
}

/// Size of the compare report's plots, pixels (wide and low: several per channel).
pub(crate) const COMPARE_PLOT_PX: (u32, u32) = (900, 400);

/// A line plot as inline SVG, drawn by the `report::plot` stack (plotters): ticks on round
/// values, labels precise enough to differ, the legend in a strip below the data. A plot
/// without finite data becomes a one-line note naming it.
pub(crate) fn svg_plot(axes: &Axes<'_>, series: &[Series<'_>]) -> String {
    let spec = PlotSpec {
        title: axes.title.to_string(),
        x_label: axes.x_label.to_string(),
        y_label: axes.y_label.to_string(),
        x_scale: if axes.log_x {
            Scale::Log
        } else {
            Scale::Linear
        },
        y_scale: Scale::Linear,
        markers: Vec::new(),
    };
    let look = Look {
        colors: series.iter().map(|s| css_color(s.color)).collect(),
        legend: LegendPlace::Below,
    };
    let lines: Vec<plot::Series> = series
        .iter()
        .map(|s| plot::Series {
            label: s.label.to_string(),
            points: s.points.clone(),
            dashed: false,
        })
        .collect();
    match plot::render_svg_sized(&spec, &look, &lines, COMPARE_PLOT_PX) {
        Ok(svg) => {
            let start = svg.find("<svg").unwrap_or(0);
            svg[start..].to_string()
        }
        Err(e) => format!("<p class=\"nodata\">{}</p>", escape(&e.to_string())),
    }
}

/// A CSS colour `#rgb` or `#rrggbb` as RGB; anything else is mid grey.
pub(crate) fn css_color(css: &str) -> RGBColor {
    let hex = css.trim().trim_start_matches('#');
    let digit = |i: usize| u8::from_str_radix(hex.get(i..i + 1)?, 16).ok();
    let byte = |i: usize| u8::from_str_radix(hex.get(i..i + 2)?, 16).ok();
    let rgb = match hex.len() {
        3 => digit(0)
            .zip(digit(1))
            .zip(digit(2))
            .map(|((r, g), b)| (r * 17, g * 17, b * 17)),
        6 => byte(0)
            .zip(byte(2))
            .zip(byte(4))
            .map(|((r, g), b)| (r, g, b)),
        _ => None,
    };
    let (r, g, b) = rgb.unwrap_or((128, 128, 128));
    RGBColor(r, g, b)
}

/// An HTML table from a header and rows of cells (escaped).
pub fn html_table(header: &[&str], rows: &[Vec<String>]) -> String {
    let mut s = String::from("<table><tr>");
    for h in header {
        let _ = write!(s, "<th>{}</th>", escape(h));
    }
    s.push_str("</tr>");
    for r in rows {
        s.push_str("<tr>");
        for c in r {
            let _ = write!(s, "<td>{}</td>", escape(c));
        }
        s.push_str("</tr>");
    }
    s.push_str("</table>");
    s
}

/// A whole HTML page around `body` (already HTML).
pub fn html_page(title: &str, body: &str) -> String {
    format!(
        "<!doctype html><html><head><meta charset=\"utf-8\"><title>{t}</title><style>body{{font-family:sans-serif;max-width:980px;margin:2em auto}}table{{border-collapse:collapse;margin:0.5em 0}}td,th{{border:1px solid #ccc;padding:2px 8px;text-align:right}}th{{background:#f4f4f4}}.verdict{{font-size:1.2em;padding:0.6em;background:#f6f6e8;border-left:4px solid #aa4}}</style></head><body><h1>{t}</h1>{body}</body></html>",
        t = escape(title)
    )
}

/// Format a dB value for tables.
pub fn db(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.1}")
    } else {
        "–".into()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thinning_keeps_extremes() {
        let pts: Vec<(f64, f64)> = (0..10_000)
            .map(|i| (i as f64, if i == 5_123 { 9.0 } else { 0.0 }))
            .collect();
        let t = thin(&pts, 200);
        assert!(t.len() <= 202);
        assert!(t.iter().any(|p| p.1 == 9.0));
    }

    /// (text, x, y) of every `<text>` element of an SVG made by plotters.
    fn texts(svg: &str) -> Vec<(String, f64, f64)> {
        let attr = |tag: &str, name: &str| -> f64 {
            let key = format!(" {name}=\"");
            tag.find(&key)
                .and_then(|i| tag[i + key.len()..].split('"').next())
                .and_then(|v| v.parse().ok())
                .unwrap_or(f64::NAN)
        };
        svg.split("<text")
            .skip(1)
            .filter_map(|chunk| {
                let (tag, rest) = chunk.split_once('>')?;
                let (text, _) = rest.split_once("</text>")?;
                Some((text.trim().to_string(), attr(tag, "x"), attr(tag, "y")))
            })
            .collect()
    }

    #[test]
    fn a_short_window_late_in_a_recording_has_distinct_round_ticks_and_the_legend_below() {
        // 50 ms at 3.5 s, displacement in metres: the hand-written plot printed "3.5" five
        // times and ticks at odd values.
        let pts: Vec<(f64, f64)> = (0..2400)
            .map(|i| {
                let t = 3.5 + i as f64 / 48_000.0;
                (
                    t,
                    0.0021 + 0.0013 * (2.0 * std::f64::consts::PI * 70.0 * t).sin(),
                )
            })
            .collect();
        let svg = svg_plot(
            &Axes {
                title: "measured vs predicted",
                x_label: "time s",
                y_label: "m",
                log_x: false,
            },
            &[
                Series {
                    label: "measured",
                    color: "#222",
                    points: pts.clone(),
                },
                Series {
                    label: "predicted",
                    color: "#d33",
                    points: pts.iter().map(|&(t, x)| (t, 0.9 * x)).collect(),
                },
            ],
        );
        let all = texts(&svg);
        let ticks: Vec<(f64, f64)> = all
            .iter()
            .filter_map(|(s, _, y)| s.parse::<f64>().ok().map(|v| (v, *y)))
            .collect();
        let x_ticks: Vec<f64> = ticks.iter().map(|t| t.0).filter(|v| *v > 3.0).collect();
        let y_ticks: Vec<f64> = ticks.iter().map(|t| t.0).filter(|v| *v < 1.0).collect();
        assert!(x_ticks.len() >= 4 && y_ticks.len() >= 4, "{all:?}");
        for axis in [&x_ticks, &y_ticks] {
            let mut sorted = axis.to_vec();
            sorted.sort_by(f64::total_cmp);
            sorted.dedup();
            assert_eq!(sorted.len(), axis.len(), "repeated tick labels: {axis:?}");
            // Round values: equal steps of 1, 2 or 5 times a power of ten.
            let step = sorted[1] - sorted[0];
            let mantissa = step / 10f64.powf(step.log10().floor());
            assert!(
                [1.0, 2.0, 5.0, 10.0]
                    .iter()
                    .any(|m| (mantissa - m).abs() < 1e-6),
                "step {step} in {sorted:?}"
            );
            for v in &sorted {
                let k = v / step;
                assert!(
                    (k - k.round()).abs() < 1e-6,
                    "{v} is not on a multiple of {step}"
                );
            }
        }
        let lowest_tick = ticks.iter().map(|t| t.1).fold(f64::MIN, f64::max);
        for name in ["measured", "predicted"] {
            let (_, _, y) = all
                .iter()
                .find(|(s, _, _)| s == name)
                .expect("legend entry");
            assert!(
                *y > lowest_tick,
                "legend {name} at y {y} is not below the axes"
            );
        }
    }

    #[test]
    fn css_colours_parse() {
        assert_eq!(css_color("#d33"), RGBColor(0xdd, 0x33, 0x33));
        assert_eq!(css_color("#3366cc"), RGBColor(0x33, 0x66, 0xcc));
        assert_eq!(css_color("red"), RGBColor(128, 128, 128));
    }

    #[test]
    fn text_is_escaped_in_tables_and_pages() {
        let t = html_table(&["a\"b"], &[vec!["<x> & \"y\"".into()]]);
        assert!(t.contains("a&quot;b"));
        assert!(t.contains("&lt;x&gt; &amp; &quot;y&quot;"));
        let p = html_page("t\"<", "<p>body</p>");
        assert!(p.contains("<title>t&quot;&lt;</title>"));
    }
}
