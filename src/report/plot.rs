//! Plots in the style of the paper: log frequency axis, distortion in % or dB, one curve per
//! level or per separated nonlinearity, units on every axis; written as SVG and PNG.
//!
//! Text needs a TrueType font (plotters measures labels even for SVG): `$VOICECOIL_FONT` if
//! set, else DejaVu Sans embedded from the `dejavu` crate; it
//! is registered once per process. Not real-time code.

use std::path::Path;
use std::sync::OnceLock;

use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

/// Width and height of every plot in pixels.
pub const PLOT_SIZE_PX: (u32, u32) = (900, 560);

/// One curve.
#[derive(Clone, Debug)]
pub struct Series {
    /// Legend text (a level "8 V", an effect "Bl(x)", "all", …).
    pub label: String,
    /// (x, y) in display units; non-finite or (on a log axis) non-positive points are skipped.
    pub points: Vec<(f64, f64)>,
    /// Dashed line (the paper's separated nonlinearities); solid otherwise.
    pub dashed: bool,
}

/// Scale of an axis.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Scale {
    /// Linear.
    Linear,
    /// Logarithmic (frequency; distortion in %).
    Log,
}

/// What a plot shows: title, axis labels with units, scales.
#[derive(Clone, Debug)]
pub struct PlotSpec {
    /// Title above the plot.
    pub title: String,
    /// X-axis label, with unit ("frequency f / Hz").
    pub x_label: String,
    /// Y-axis label, with unit ("THD / %").
    pub y_label: String,
    /// X scale.
    pub x_scale: Scale,
    /// Y scale.
    pub y_scale: Scale,
    /// Vertical marker lines (x, label), e.g. displacement limits.
    pub markers: Vec<(f64, String)>,
}

/// Where the legend goes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum LegendPlace {
    /// In the plot's upper right corner (over the data when the data reach there).
    #[default]
    UpperRight,
    /// In a strip below the plot, off the data.
    Below,
}

/// How a plot looks beyond what it shows: colours and the legend's place.
#[derive(Clone, Debug, Default)]
pub struct Look {
    /// One colour per series, in order; empty: the paper's palette.
    pub colors: Vec<RGBColor>,
    /// The legend's place. Series with an empty label get no legend entry.
    pub legend: LegendPlace,
}

/// Errors of plotting.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// No usable font on this machine.
    #[error("no usable TrueType font (VOICECOIL_FONT unreadable and the embedded font refused)")]
    NoFont,
    /// Nothing to draw.
    #[error("plot '{0}' has no finite data")]
    NoData(String),
    /// The drawing backend failed.
    #[error("plot '{title}': {message}")]
    Draw { title: String, message: String },
    /// Writing the file failed.
    #[error("{path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
}

/// Registers a font for plotters once: `$VOICECOIL_FONT` if set and readable, else DejaVu
/// Sans embedded by the `dejavu` crate (so no system font package is needed).
pub(crate) fn ensure_font() -> bool {
    static FONT: OnceLock<bool> = OnceLock::new();
    *FONT.get_or_init(|| {
        if let Some(bytes) = std::env::var("VOICECOIL_FONT")
            .ok()
            .and_then(|p| std::fs::read(p).ok())
        {
            let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
            if plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok() {
                return true;
            }
        }
        plotters::style::register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular())
            .is_ok()
    })
}

/// The paper's palette: distinguishable on white, in order of the series.
const COLORS: [RGBColor; 12] = [
    RGBColor(0, 0, 0),
    RGBColor(200, 30, 30),
    RGBColor(30, 90, 200),
    RGBColor(20, 150, 60),
    RGBColor(200, 120, 0),
    RGBColor(140, 40, 170),
    RGBColor(0, 150, 160),
    RGBColor(120, 120, 120),
    RGBColor(230, 90, 170),
    RGBColor(120, 80, 30),
    RGBColor(150, 170, 0),
    RGBColor(60, 60, 140),
];

/// A log y axis spans at most this many decades below the largest value (a negligible
/// separated contribution must not squash the others).
pub(crate) const MAX_LOG_DECADES: f64 = 5.0;

fn usable(series: &[Series], spec: &PlotSpec) -> Vec<Vec<(f64, f64)>> {
    let ok = |v: f64, s: Scale| v.is_finite() && (s == Scale::Linear || v > 0.0);
    series
        .iter()
        .map(|s| {
            s.points
                .iter()
                .copied()
                .filter(|&(x, y)| ok(x, spec.x_scale) && ok(y, spec.y_scale))
                .collect()
        })
        .collect()
}

fn bounds(points: &[Vec<(f64, f64)>], spec: &PlotSpec) -> Option<((f64, f64), (f64, f64))> {
    let all = points.iter().flatten();
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for &(x, y) in all {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    if !x0.is_finite() {
        return None;
    }
    let pad = |lo: f64, hi: f64, s: Scale| -> (f64, f64) {
        match s {
            Scale::Log => {
                let (lo, hi) = if hi / lo < 10.0 {
                    (lo / 2.0, hi * 2.0)
                } else {
                    (lo / 1.3, hi * 1.3)
                };
                (lo, hi)
            }
            Scale::Linear => {
                let span = if hi > lo {
                    hi - lo
                } else {
                    lo.abs().max(1e-12)
                };
                (lo - 0.05 * span, hi + 0.05 * span)
            }
        }
    };
    let (xa, xb) = match spec.x_scale {
        Scale::Log => (x0, x1 * 1.0001),
        Scale::Linear => pad(x0, x1, Scale::Linear),
    };
    let y0 = if spec.y_scale == Scale::Log {
        y0.max(y1 * 10f64.powf(-MAX_LOG_DECADES))
    } else {
        y0
    };
    Some(((xa, xb.max(xa * 1.001 + 1e-12)), pad(y0, y1, spec.y_scale)))
}

fn draw_err<E: std::fmt::Debug>(spec: &PlotSpec) -> impl FnOnce(E) -> PlotError + '_ {
    move |e| PlotError::Draw {
        title: spec.title.clone(),
        message: format!("{e:?}"),
    }
}

fn draw_on<DB, XR, YR>(
    root: DrawingArea<DB, plotters::coord::Shift>,
    spec: &PlotSpec,
    look: &Look,
    series: &[Series],
    points: &[Vec<(f64, f64)>],
    x_range: XR,
    y_range: YR,
) -> Result<(), PlotError>
where
    DB: DrawingBackend,
    DB::ErrorType: 'static,
    XR: AsRangedCoord<Value = f64>,
    YR: AsRangedCoord<Value = f64>,
    XR::CoordDescType: ValueFormatter<f64>,
    YR::CoordDescType: ValueFormatter<f64>,
{
    root.fill(&WHITE).map_err(draw_err(spec))?;
    let labelled: Vec<usize> = (0..series.len())
        .filter(|&j| !series[j].label.is_empty())
        .collect();
    let (plot_area, legend_area) = match look.legend {
        LegendPlace::Below if !labelled.is_empty() => {
            let (_, h) = root.dim_in_pixel();
            let (upper, lower) = root.split_vertically(h.saturating_sub(LEGEND_STRIP_PX));
            (upper, Some(lower))
        }
        _ => (root.clone(), None),
    };
    let mut chart = ChartBuilder::on(&plot_area)
        .caption(&spec.title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(48)
        .y_label_area_size(72)
        .build_cartesian_2d(x_range, y_range)
        .map_err(draw_err(spec))?;
    let x_span = {
        let r = chart.x_range();
        r.end - r.start
    };
    let y_span = {
        let r = chart.y_range();
        r.end - r.start
    };
    chart
        .configure_mesh()
        .x_desc(&spec.x_label)
        .y_desc(&spec.y_label)
        .label_style(("sans-serif", 14))
        .axis_desc_style(("sans-serif", 16))
        .light_line_style(RGBColor(235, 235, 235))
        .x_label_formatter(&|v| axis_tick_label(*v, spec.x_scale, x_span))
        .y_label_formatter(&|v| axis_tick_label(*v, spec.y_scale, y_span))
        .draw()
        .map_err(draw_err(spec))?;
    let (y_lo, y_hi) = {
        let r = chart.y_range();
        (r.start, r.end)
    };
    let (x_lo, x_hi) = {
        let r = chart.x_range();
        (r.start, r.end)
    };
    for (k, (x, label)) in spec.markers.iter().enumerate() {
        // Stack the labels of markers that share a position.
        let near = |x2: f64| match spec.x_scale {
            Scale::Linear => (x2 - x).abs() < 0.05 * (x_hi - x_lo),
            Scale::Log => (x2 / x).ln().abs() < 0.05 * (x_hi / x_lo).ln(),
        };
        let rank = spec.markers[..k].iter().filter(|(x2, _)| near(*x2)).count();
        let y_text = match spec.y_scale {
            Scale::Linear => y_hi - (0.02 + 0.05 * rank as f64) * (y_hi - y_lo),
            Scale::Log => y_hi / (y_hi / y_lo).powf(0.02 + 0.05 * rank as f64),
        };
        let style = ShapeStyle::from(&RGBColor(120, 120, 120)).stroke_width(1);
        chart
            .draw_series(DashedLineSeries::new(
                vec![(*x, y_lo), (*x, y_hi)],
                6,
                4,
                style,
            ))
            .map_err(draw_err(spec))?;
        chart
            .draw_series(std::iter::once(Text::new(
                format!(" {label}"),
                (*x, y_text),
                ("sans-serif", 13),
            )))
            .map_err(draw_err(spec))?;
    }
    let color_of = |j: usize| match look.colors.get(j) {
        Some(c) => *c,
        None => COLORS[j % COLORS.len()],
    };
    for (j, (s, pts)) in series.iter().zip(points).enumerate() {
        let color = color_of(j);
        let style = ShapeStyle::from(&color).stroke_width(if s.dashed { 2 } else { 3 });
        let legend_style = style;
        let drawn = if s.dashed {
            chart
                .draw_series(DashedLineSeries::new(pts.clone(), 8, 5, style))
                .map_err(draw_err(spec))?
        } else {
            chart
                .draw_series(LineSeries::new(pts.clone(), style))
                .map_err(draw_err(spec))?
        };
        if legend_area.is_none() && !s.label.is_empty() {
            drawn
                .label(s.label.clone())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], legend_style));
        }
    }
    match &legend_area {
        Some(area) => {
            let entries: Vec<(&str, RGBColor, bool)> = labelled
                .iter()
                .map(|&j| (series[j].label.as_str(), color_of(j), series[j].dashed))
                .collect();
            draw_legend_strip(area, &entries).map_err(draw_err(spec))?;
        }
        None if !labelled.is_empty() => {
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .label_font(("sans-serif", 14))
                .position(SeriesLabelPosition::UpperRight)
                .draw()
                .map_err(draw_err(spec))?;
        }
        None => {}
    }
    root.present().map_err(draw_err(spec))?;
    Ok(())
}

/// Height of the legend strip below a plot ([`LegendPlace::Below`]), pixels.
pub(crate) const LEGEND_STRIP_PX: u32 = 40;

/// The legend as one row of entries (a line sample, then the label) left to right, centred
/// vertically in `area`.
fn draw_legend_strip<DB>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    entries: &[(&str, RGBColor, bool)],
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>>
where
    DB: DrawingBackend,
{
    let (_, h) = area.dim_in_pixel();
    let y = h as i32 / 2;
    let font = TextStyle::from(("sans-serif", 14).into_font());
    let mut x = 84;
    for (label, color, dashed) in entries {
        let style = ShapeStyle::from(color).stroke_width(if *dashed { 2 } else { 3 });
        if *dashed {
            area.draw(&PathElement::new(vec![(x, y), (x + 8, y)], style))?;
            area.draw(&PathElement::new(vec![(x + 14, y), (x + 24, y)], style))?;
        } else {
            area.draw(&PathElement::new(vec![(x, y), (x + 24, y)], style))?;
        }
        let (w, _) = area.estimate_text_size(label, &font)?;
        area.draw(&Text::new(label.to_string(), (x + 30, y - 8), font.clone()))?;
        x += 30 + w as i32 + 24;
    }
    Ok(())
}

fn draw_any<DB>(
    root: DrawingArea<DB, plotters::coord::Shift>,
    spec: &PlotSpec,
    look: &Look,
    series: &[Series],
) -> Result<(), PlotError>
where
    DB: DrawingBackend,
    DB::ErrorType: 'static,
{
    if !ensure_font() {
        return Err(PlotError::NoFont);
    }
    let points = usable(series, spec);
    let ((x0, x1), (y0, y1)) =
        bounds(&points, spec).ok_or_else(|| PlotError::NoData(spec.title.clone()))?;
    let lin = |a: f64, b: f64| -> RangedCoordf64 { (a..b).into() };
    match (spec.x_scale, spec.y_scale) {
        (Scale::Log, Scale::Log) => draw_on(
            root,
            spec,
            look,
            series,
            &points,
            (x0..x1).log_scale(),
            (y0..y1).log_scale(),
        ),
        (Scale::Log, Scale::Linear) => draw_on(
            root,
            spec,
            look,
            series,
            &points,
            (x0..x1).log_scale(),
            lin(y0, y1),
        ),
        (Scale::Linear, Scale::Log) => draw_on(
            root,
            spec,
            look,
            series,
            &points,
            lin(x0, x1),
            (y0..y1).log_scale(),
        ),
        (Scale::Linear, Scale::Linear) => {
            draw_on(root, spec, look, series, &points, lin(x0, x1), lin(y0, y1))
        }
    }
}

/// The plot as an SVG document (for inline HTML).
pub fn render_svg(spec: &PlotSpec, series: &[Series]) -> Result<String, PlotError> {
    render_svg_with(spec, &Look::default(), series)
}

/// [`render_svg`] with colours and legend place of its own, `size_px` wide and high.
pub fn render_svg_sized(
    spec: &PlotSpec,
    look: &Look,
    series: &[Series],
    size_px: (u32, u32),
) -> Result<String, PlotError> {
    let mut buf = String::new();
    {
        let root = SVGBackend::with_string(&mut buf, size_px).into_drawing_area();
        draw_any(root, spec, look, series)?;
    }
    Ok(buf)
}

/// [`render_svg`] with colours and legend place of its own.
pub(crate) fn render_svg_with(
    spec: &PlotSpec,
    look: &Look,
    series: &[Series],
) -> Result<String, PlotError> {
    render_svg_sized(spec, look, series, PLOT_SIZE_PX)
}

/// The plot as a PNG file at `path`, `size_px` wide and high.
pub fn write_png(
    path: &Path,
    spec: &PlotSpec,
    look: &Look,
    series: &[Series],
    size_px: (u32, u32),
) -> Result<(), PlotError> {
    let root = BitMapBackend::new(path, size_px).into_drawing_area();
    draw_any(root, spec, look, series)
}

/// Writes `<stem>.svg` and `<stem>.png`; returns the SVG text.
pub fn write_plot(stem: &Path, spec: &PlotSpec, series: &[Series]) -> Result<String, PlotError> {
    let svg = render_svg(spec, series)?;
    let svg_path = stem.with_extension("svg");
    crate::measurement::atomic::write(&svg_path, &svg).map_err(|e| PlotError::Io {
        path: svg_path.display().to_string(),
        source: std::io::Error::other(e.reason),
    })?;
    write_png(
        &stem.with_extension("png"),
        spec,
        &Look::default(),
        series,
        PLOT_SIZE_PX,
    )?;
    Ok(svg)
}

/// A tick label: compact numbers ("20", "1k", "0.5"); on a log axis only the 1-2-5 steps
/// of each decade are labelled (the others stay as grid lines).
pub fn tick_label(v: f64, scale: Scale) -> String {
    if scale == Scale::Log {
        let decade = 10f64.powf(v.abs().log10().floor());
        let mantissa = v / decade;
        if ![1.0, 2.0, 5.0].iter().any(|m| (mantissa - m).abs() < 1e-6) {
            return String::new();
        }
    }
    if v != 0.0 && (v.abs() >= 1e5 || v.abs() < 1e-3) {
        return format!("{v:.0e}");
    }
    if v.abs() >= 1000.0 && scale == Scale::Log {
        return format!("{}k", trim(v / 1000.0));
    }
    trim(v)
}

/// A tick label on an axis spanning `span` (in axis units): on a log axis [`tick_label`]; on
/// a linear axis enough decimals that neighbouring ticks (about a twentieth of the span
/// apart, or more) never print alike, trailing zeros dropped.
pub(crate) fn axis_tick_label(v: f64, scale: Scale, span: f64) -> String {
    if scale == Scale::Log || !span.is_finite() || span <= 0.0 {
        return tick_label(v, scale);
    }
    if v != 0.0 && v.abs() >= 1e5 {
        return format!("{v:.0e}");
    }
    let decimals = (-(span / 20.0).log10()).ceil().clamp(0.0, 12.0) as usize;
    let s = format!("{v:.decimals$}");
    let s = if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.')
    } else {
        &s
    };
    if s == "-0" {
        "0".into()
    } else {
        s.to_string()
    }
}

fn trim(v: f64) -> String {
    let s = format!("{v:.3}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".into()
    } else {
        s.to_string()
    }
}

/// Converts a distortion ratio to the unit of a plot: percent or dB (20·log10).
pub(crate) fn ratio_in(ratio: f64, db: bool) -> f64 {
    if db {
        20.0 * ratio.log10()
    } else {
        100.0 * ratio
    }
}
