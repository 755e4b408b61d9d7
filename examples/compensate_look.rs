//! The tables of docs/compensation.md: both paper drivers with and without the compensator,
//! its model exact or 5 % off (`synthetic::mismatched`, seed 7), measured on the engine fed
//! the compensated drive; and the compensator's cost. With `--plots`, also the figures
//! `docs/img/compensation-thd.{svg,png}` (Driver A, THD against frequency) and
//! `docs/img/compensation-imd.{svg,png}` (Driver B, d2 and d3 against the high tone).
//! Run: `cargo run --release --example compensate_look [-- --plots]`.

use std::time::Instant;
use voicecoil::analysis::iec::{
    harmonic_distortion, modulation_distortion, ratio_to_db as db, total_harmonic_distortion,
};
use voicecoil::analysis::spectrum::Spectrum;
use voicecoil::engine::compensate::{CompensateSettings, Compensator};
use voicecoil::engine::{render_offline, ProcessorConfig};
use voicecoil::model::{Effect, Speaker, Strengths};
use voicecoil::report::plot::{
    render_svg_sized, write_png, LegendPlace, Look, PlotSpec, Scale, Series, PLOT_SIZE_PX,
};
use voicecoil::stimulus::Stimulus;
use voicecoil::synthetic::mismatched;

const FS: f64 = 48_000.0;

fn drive_of(stimulus: &str, seconds: f64) -> Vec<f32> {
    let n = (seconds * FS) as usize;
    Stimulus::parse(stimulus).unwrap().render(FS, n)
}

/// The compensated drive (`None`: the plain drive), its limited samples and its cost (s).
fn drive(
    spk: &Speaker,
    played: Strengths,
    comp: Option<(Strengths, f64)>,
    volts: &[f32],
) -> (Vec<f32>, u64, f64) {
    let Some((strength, off)) = comp else {
        return (volts.to_vec(), 0, 0.0);
    };
    let model = mismatched(spk, off, 7);
    let s = CompensateSettings {
        strength,
        ..CompensateSettings::default()
    };
    let mut c = Compensator::new(&model, played, &ProcessorConfig::new(FS), &s).unwrap();
    let mut out = vec![0.0f32; volts.len()];
    let t = Instant::now();
    c.process(volts, &mut out);
    (out, c.limited_samples(), t.elapsed().as_secs_f64())
}

/// Spectra of the last second of displacement and pressure, and the engine's time (s).
fn speaker(spk: &Speaker, played: Strengths, volts: &[f32]) -> (Spectrum, Spectrum, f64) {
    let t = Instant::now();
    let f = render_offline(spk, &ProcessorConfig::new(FS), played, volts).unwrap();
    let engine_s = t.elapsed().as_secs_f64();
    let tail = &f[f.len() - FS as usize..];
    let x: Vec<f64> = tail.iter().map(|f| f.displacement).collect();
    let p: Vec<f64> = tail.iter().map(|f| f.pressure).collect();
    (Spectrum::from_block(&x), Spectrum::from_block(&p), engine_s)
}

/// A solid and a dashed curve.
fn push_pair(series: &mut Vec<Series>, labels: [String; 2], points: [Vec<(f64, f64)>; 2]) {
    for ((label, points), dashed) in labels.into_iter().zip(points).zip([false, true]) {
        series.push(Series {
            label,
            points,
            dashed,
        });
    }
}

/// `<stem>.svg` and `<stem>.png` of `series` (log frequency against dB) with `[title, x label,
/// y label]`, the legend below the plot (off the data).
fn write_figure(stem: &str, text: [&str; 3], series: &[Series]) {
    let spec = &PlotSpec {
        title: text[0].into(),
        x_label: text[1].into(),
        y_label: text[2].into(),
        x_scale: Scale::Log,
        y_scale: Scale::Linear,
        markers: Vec::new(),
    };
    let look = Look {
        legend: LegendPlace::Below,
        ..Look::default()
    };
    let size = (PLOT_SIZE_PX.0, PLOT_SIZE_PX.1 + 120);
    let svg = render_svg_sized(spec, &look, series, size).unwrap();
    std::fs::write(format!("{stem}.svg"), svg).unwrap();
    write_png(
        std::path::Path::new(&format!("{stem}.png")),
        spec,
        &look,
        series,
        size,
    )
    .unwrap();
}

/// The three drives of a figure: plain, exact model, 5 % off.
const MODELS: [(&str, Option<f64>); 3] = [
    ("plain", None),
    ("exact", Some(0.0)),
    ("5 % off", Some(0.05)),
];

/// Driver A, 15 V: THD of the pressure (everything compensated, solid) and of the displacement
/// (Doppler left, dashed) against frequency.
fn thd_figure(a: &Speaker) {
    let no_doppler = Strengths::all().with(Effect::Doppler, 0.0);
    let freqs = [20usize, 25, 30, 35, 40, 50, 60, 70, 85, 100, 120, 150, 200];
    let mut series = Vec::new();
    for (label, off) in MODELS {
        let (mut p, mut x) = (Vec::new(), Vec::new());
        for f0 in freqs {
            let volts = drive_of(&format!("sine {f0}Hz 15V"), 3.0);
            let (vp, _, _) = drive(
                a,
                Strengths::all(),
                off.map(|o| (Strengths::all(), o)),
                &volts,
            );
            let (vx, _, _) = drive(a, Strengths::all(), off.map(|o| (no_doppler, o)), &volts);
            let thd = |s: &Spectrum| db(total_harmonic_distortion(s, f0, 10).unwrap());
            p.push((f0 as f64, thd(&speaker(a, Strengths::all(), &vp).1)));
            x.push((f0 as f64, thd(&speaker(a, Strengths::all(), &vx).0)));
        }
        push_pair(
            &mut series,
            [
                format!("pressure, {label}"),
                format!("displacement, {label}"),
            ],
            [p, x],
        );
    }
    write_figure(
        "docs/img/compensation-thd",
        [
            "Driver A, 15 V: THD with and without compensation",
            "frequency f / Hz",
            "THD / dB",
        ],
        &series,
    );
}

/// Driver B, 20 Hz 8 V + f1 4 V (heating off): d2 and d3 of the pressure against f1.
fn imd_figure(b: &Speaker) {
    let played = Strengths::all().with(Effect::Heating, 0.0);
    let highs = [200usize, 300, 500, 700, 1000, 1500, 2000];
    let mut series = Vec::new();
    for (label, off) in MODELS {
        let (mut d2, mut d3) = (Vec::new(), Vec::new());
        for f1 in highs {
            let volts = drive_of(&format!("two-tone 20Hz@8V {f1}Hz@4V"), 3.0);
            let (vp, _, _) = drive(b, played, off.map(|o| (Strengths::all(), o)), &volts);
            let sp = speaker(b, played, &vp).1;
            let d = |n| db(modulation_distortion(&sp, 20, f1, n).unwrap());
            d2.push((f1 as f64, d(2)));
            d3.push((f1 as f64, d(3)));
        }
        push_pair(
            &mut series,
            [format!("d2, {label}"), format!("d3, {label}")],
            [d2, d3],
        );
    }
    write_figure(
        "docs/img/compensation-imd",
        [
            "Driver B, 20 Hz 8 V + f1 4 V: pressure IMD with and without compensation",
            "high tone f1 / Hz",
            "modulation distortion / dB",
        ],
        &series,
    );
}

fn main() {
    if std::env::args().any(|a| a == "--plots") {
        std::fs::create_dir_all("docs/img").unwrap();
        let a = Speaker::from_preset_file(std::path::Path::new("presets/driver-a.toml")).unwrap();
        let b = Speaker::from_preset_file(std::path::Path::new("presets/driver-b.toml")).unwrap();
        thd_figure(&a);
        imd_figure(&b);
        println!(
            "wrote docs/img/compensation-thd.{{svg,png}} and docs/img/compensation-imd.{{svg,png}}"
        );
        return;
    }
    let no_doppler = Strengths::all().with(Effect::Doppler, 0.0);
    let a = Speaker::from_preset_file(std::path::Path::new("presets/driver-a.toml")).unwrap();
    println!("Driver A, 15 V single tones; x: Doppler not compensated, p: everything compensated");
    println!(
        "| f | model | x HD2 | x HD3 | x THD | DC (mm) | p HD2 | p HD3 | p THD | limited | cost |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    for f0 in [20usize, 35, 50, 70, 100, 150, 200] {
        let volts = drive_of(&format!("sine {f0}Hz 15V"), 3.0);
        for (label, off) in [
            ("plain", None),
            ("exact", Some(0.0)),
            ("5 % off", Some(0.05)),
        ] {
            let (vx, _, _) = drive(&a, Strengths::all(), off.map(|o| (no_doppler, o)), &volts);
            let (vp, limited, comp_s) = drive(
                &a,
                Strengths::all(),
                off.map(|o| (Strengths::all(), o)),
                &volts,
            );
            let (sx, _, _) = speaker(&a, Strengths::all(), &vx);
            let (_, sp, engine_s) = speaker(&a, Strengths::all(), &vp);
            let h = |s: &Spectrum, n| db(harmonic_distortion(s, f0, n).unwrap());
            let thd = |s: &Spectrum| db(total_harmonic_distortion(s, f0, 10).unwrap());
            println!(
                "| {f0} Hz | {label} | {:.1} | {:.1} | {:.1} | {:+.3} | {:.1} | {:.1} | {:.1} | {limited} | {:.2} |",
                h(&sx, 2),
                h(&sx, 3),
                thd(&sx),
                sx.dc() * 1e3,
                h(&sp, 2),
                h(&sp, 3),
                thd(&sp),
                1.0 + comp_s / engine_s
            );
        }
    }
    let b = Speaker::from_preset_file(std::path::Path::new("presets/driver-b.toml")).unwrap();
    let played = Strengths::all().with(Effect::Heating, 0.0);
    let volts = drive_of("two-tone 20Hz@8V 1kHz@4V", 3.0);
    println!();
    println!("Driver B, two-tone 20 Hz 8 V + 1 kHz 4 V, heating off (see the docs)");
    println!("| model | x d2 | x d3 | DC (mm) | p d2 | p d3 | peak drive (V) | cost |");
    println!("|---|---|---|---|---|---|---|---|");
    for (label, off) in [
        ("plain", None),
        ("exact", Some(0.0)),
        ("5 % off", Some(0.05)),
    ] {
        let (vx, _, _) = drive(&b, played, off.map(|o| (no_doppler, o)), &volts);
        let (vp, _, comp_s) = drive(&b, played, off.map(|o| (Strengths::all(), o)), &volts);
        let (sx, _, _) = speaker(&b, played, &vx);
        let (_, sp, engine_s) = speaker(&b, played, &vp);
        let d = |s: &Spectrum, n| db(modulation_distortion(s, 20, 1000, n).unwrap());
        let peak = vp.iter().fold(0.0f32, |m, v| m.max(v.abs()));
        println!(
            "| {label} | {:.1} | {:.1} | {:+.3} | {:.1} | {:.1} | {peak:.0} | {:.2} |",
            d(&sx, 2),
            d(&sx, 3),
            sx.dc() * 1e3,
            d(&sp, 2),
            d(&sp, 3),
            1.0 + comp_s / engine_s
        );
    }
}
