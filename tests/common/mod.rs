//! Shared test helpers: locating `../shared`, loading the independent solver's `model.json`,
//! small signal statistics.
#![allow(dead_code)]

pub mod counting;

use std::path::PathBuf;
use voicecoil::measurement::{Bundle, Quantity};
use voicecoil::model::{Curve, Effect, Enclosure, Port, Speaker, Strengths, Thermal};

/// `shared/` beside the crate (CI clone) or beside an ancestor (worktrees).
pub fn shared_dir() -> PathBuf {
    let crate_dir = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    crate_dir
        .ancestors()
        .skip(1)
        .map(|a| a.join("shared"))
        .find(|p| p.join("data").exists())
        .unwrap_or_else(|| panic!("shared/ not found beside {}", crate_dir.display()))
}

/// Root-mean-square of a slice.
pub fn rms(x: &[f64]) -> f64 {
    (x.iter().map(|v| v * v).sum::<f64>() / x.len().max(1) as f64).sqrt()
}

/// Relative RMS error `rms(a − b)/rms(b)` in dB.
pub fn rel_error_db(predicted: &[f64], reference: &[f64]) -> f64 {
    let n = predicted.len().min(reference.len());
    let diff: Vec<f64> = (0..n).map(|k| predicted[k] - reference[k]).collect();
    20.0 * (rms(&diff) / rms(&reference[..n])).log10()
}

/// A reference case: the bundle, the speaker built from its `model.json`, the switches.
pub struct ReferenceCase {
    pub bundle: Bundle,
    pub speaker: Speaker,
    pub strengths: Strengths,
}

fn poly(v: &serde_json::Value, key: &str, range: (f64, f64)) -> Curve {
    let c: Vec<f64> = v[key]["poly"]
        .as_array()
        .unwrap_or_else(|| panic!("model.json: {key}.poly"))
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    Curve::polynomial(c, range)
}

/// Loads `shared/data/reference/<case>/` and converts its `model.json` (SI polynomials in x,
/// schema in that folder's README) to a [`Speaker`]. The polynomials are used over the
/// displacement range the reference actually visits (± 0.5 mm margin), where the reference
/// solver evaluated them as they are.
pub fn reference_case(case: &str) -> ReferenceCase {
    let dir = shared_dir().join("data/reference").join(case);
    let bundle = Bundle::read(dir.join("measurement.toml")).unwrap_or_else(|e| panic!("{e}"));
    let text = std::fs::read_to_string(dir.join("model.json")).unwrap();
    let m: serde_json::Value = serde_json::from_str(&text).unwrap();
    let x = bundle.signal(Quantity::Displacement).unwrap();
    let lo = x.iter().cloned().fold(f64::INFINITY, f64::min) - 0.0005;
    let hi = x.iter().cloned().fold(f64::NEG_INFINITY, f64::max) + 0.0005;
    let range = (lo, hi);
    let f = |k: &str| m[k].as_f64().unwrap_or_else(|| panic!("model.json: {k}"));
    let t = &m["thermal"];
    let enclosure = match m["enclosure"]["type"].as_str().unwrap() {
        "infinite_baffle" => Enclosure::InfiniteBaffle,
        "vented" => {
            let e = &m["enclosure"];
            let chamber = voicecoil::model::Chamber {
                volume_m3: e["V_AB"].as_f64().unwrap(),
                leak_r_al: e["R_AL"].as_f64(),
                absorption_r_ab: 0.0,
            };
            Enclosure::Vented(
                chamber,
                Port {
                    mass_kg_per_m4: e["M_AP"].as_f64().unwrap(),
                    resistance_r_ap: e["R_AP0"].as_f64().unwrap(),
                },
            )
        }
        other => panic!("enclosure {other} not used by the reference set"),
    };
    let speaker = Speaker {
        name: format!("reference {case}"),
        re_ohm: f("Re0"),
        mms_kg: f("Mms"),
        rms_kg_per_s: f("Rms"),
        sd_m2: f("Sd"),
        bl: poly(&m, "Bl", range).positive(),
        kms: poly(&m, "Kms", range).positive(),
        le: poly(&m, "Le", range).positive(),
        l2: poly(&m, "L2", range).positive(),
        r2: poly(&m, "R2", range).positive(),
        bf: poly(&m, "bf", range),
        le_i: Curve::constant(1.0),
        thermal: Thermal {
            r_tv_k_per_w: t["R_TV"].as_f64().unwrap(),
            c_tv_j_per_k: t["C_TV"].as_f64().unwrap(),
            r_tm_k_per_w: t["R_TM"].as_f64().unwrap(),
            c_tm_j_per_k: t["C_TM"].as_f64().unwrap(),
            alpha_per_k: t["alpha"].as_f64().unwrap(),
        },
        creep: None,
        enclosure,
        mic_distance_m: m["radiation"]["r"].as_f64().unwrap(),
        ambient_c: 20.0,
        coil_shift_m: 0.0,
        xmax_m: None,
    };
    let sw = &m["switches"];
    let on = |k: &str| sw[k].as_bool().unwrap_or(false);
    let mut s = Strengths::none();
    for (key, e) in [
        ("Bl_x", Effect::Bl),
        ("Kms_x", Effect::Kms),
        ("Le_x", Effect::Le),
        ("L2_x", Effect::L2),
        ("R2_x", Effect::R2),
        ("bf", Effect::FluxModulation),
        ("reluctance", Effect::Reluctance),
        ("creep", Effect::Creep),
        ("thermal", Effect::Heating),
        ("doppler", Effect::Doppler),
        ("box_adiabatic", Effect::BoxCompression),
    ] {
        if on(key) {
            s.set(e, 1.0);
        }
    }
    assert!(!on("port_nonlinear"), "nonlinear port is not in the model");
    ReferenceCase {
        bundle,
        speaker,
        strengths: s,
    }
}

/// Amplitude and phase (as a complex number, peak units) of frequency `f_hz` in `x` sampled at
/// `fs_hz`; `x` should hold an integer number of periods.
pub fn tone(x: &[f64], f_hz: f64, fs_hz: f64) -> num_complex::Complex64 {
    let n = x.len() as f64;
    let mut acc = num_complex::Complex64::new(0.0, 0.0);
    for (k, v) in x.iter().enumerate() {
        let w = -2.0 * std::f64::consts::PI * f_hz * k as f64 / fs_hz;
        acc += num_complex::Complex64::new(w.cos(), w.sin()) * v;
    }
    acc * (2.0 / n)
}

/// Mean of a slice.
pub fn mean(x: &[f64]) -> f64 {
    x.iter().sum::<f64>() / x.len().max(1) as f64
}

/// Loads `presets/<name>.toml` of the repository.
pub fn preset(name: &str) -> Speaker {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("presets")
        .join(format!("{name}.toml"));
    Speaker::from_preset_file(&path).unwrap_or_else(|e| panic!("{e}"))
}

/// Reads columns `x_col`, `y_col` of a digitised CSV (header line first).
fn csv_columns(path: &std::path::Path, x_col: usize, y_col: usize) -> (Vec<f64>, Vec<f64>) {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut xs = Vec::new();
    let mut ys = Vec::new();
    for line in text.lines().skip(1) {
        let cols: Vec<&str> = line.split(',').collect();
        if let (Some(x), Some(y)) = (cols.get(x_col), cols.get(y_col)) {
            if let (Ok(x), Ok(y)) = (x.trim().parse::<f64>(), y.trim().parse::<f64>()) {
                xs.push(x);
                ys.push(y);
            }
        }
    }
    (xs, ys)
}

fn toml_list(v: &[f64]) -> String {
    v.iter()
        .map(|x| format!("{x}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// A preset (TOML text) for the Purifi PTT6.5W04-01A built from the digitised Klippel LSI
/// curves in `shared/data/real/erin-digitised/purifi_ptt6.5w04/` (internal-use licence: built
/// at test time, never committed as data). Rest values: the LSI "Large+Cold" column of its
/// `params.json` (Re 4.00 Ω, Mms 26.875 g, Rms 0.518 kg/s, L2 1.16 mH, R2 0.55 Ω, Sd 132.7 cm²).
/// L(x = 0, i) from `le_i.csv`, read as a secant inductance (ψ = L(i)·i, as the model's
/// `d(L·i)/dt`); normalised to its own value at 0 A.
/// The thermal circuit is not in the data: assumed values for a 6.5-inch woofer.
pub fn purifi_preset_toml() -> String {
    let dir = shared_dir().join("data/real/erin-digitised/purifi_ptt6.5w04");
    let (bx, bv) = csv_columns(&dir.join("bl_x.csv"), 0, 1);
    let (kx, kv) = csv_columns(&dir.join("kms_x.csv"), 0, 1);
    let (lx, lv) = csv_columns(&dir.join("le_x.csv"), 0, 1);
    let (ix, iv) = csv_columns(&dir.join("le_i.csv"), 0, 1);
    format!(
        r#"name = "Purifi PTT6.5W04-01A (digitised Klippel LSI)"
source = "erin-digitised/purifi_ptt6.5w04 (Klippel LSI, Large+Cold rest values)"
[driver]
re_ohm = 4.00
mms_g = 26.875
rms_kg_per_s = 0.518
sd_cm2 = 132.7
l2_mh = 1.16
r2_ohm = 0.55
[bl]
unit = "N/A"
x = [{}]
values = [{}]
[kms]
unit = "N/mm"
x = [{}]
values = [{}]
[le]
unit = "mH"
x = [{}]
values = [{}]
[le_current]
unit = "mH"
i_a = [{}]
values = [{}]
[thermal]
r_tv_k_per_w = 2.5
c_tv_j_per_k = 15.0
r_tm_k_per_w = 1.0
c_tm_j_per_k = 300.0
"#,
        toml_list(&bx),
        toml_list(&bv),
        toml_list(&kx),
        toml_list(&kv),
        toml_list(&lx),
        toml_list(&lv),
        toml_list(&ix),
        toml_list(&iv)
    )
}

/// Small-signal transfer functions measured on the engine: a multitone of `amplitude_v` per
/// tone (integer-Hz tones, phases 0.7·j²) at 48 kHz, 2 s to settle, then one 1 s block, one
/// DFT bin per tone. Returns per tone `[U/I (Ω), X/U (m/V), V/U ((m/s)/V)]`.
pub fn engine_transfers(
    s: &Speaker,
    strengths: Strengths,
    tones_hz: &[f64],
    amplitude_v: f64,
) -> Vec<[num_complex::Complex64; 3]> {
    use std::f64::consts::PI;
    const FS: f64 = 48_000.0;
    let (n_settle, n_block) = (2 * FS as usize, FS as usize);
    let volts: Vec<f32> = (0..n_settle + n_block)
        .map(|k| {
            let t = k as f64 / FS;
            tones_hz
                .iter()
                .enumerate()
                .map(|(j, f)| amplitude_v * (2.0 * PI * f * t + 0.7 * (j * j) as f64).sin())
                .sum::<f64>() as f32
        })
        .collect();
    let cfg = voicecoil::engine::ProcessorConfig::new(FS);
    let frames = voicecoil::engine::render_offline(s, &cfg, strengths, &volts).unwrap();
    let seg = n_settle..n_settle + n_block;
    let u: Vec<f64> = volts[seg.clone()].iter().map(|v| *v as f64).collect();
    let channel = |get: fn(&voicecoil::engine::Frame) -> f64| -> Vec<f64> {
        frames[seg.clone()].iter().map(get).collect()
    };
    let (i, x, v) = (
        channel(|f| f.current),
        channel(|f| f.displacement),
        channel(|f| f.velocity),
    );
    tones_hz
        .iter()
        .map(|&f| {
            let bu = tone(&u, f, FS);
            [
                bu / tone(&i, f, FS),
                tone(&x, f, FS) / bu,
                tone(&v, f, FS) / bu,
            ]
        })
        .collect()
}

/// The linear-plan fit (`fit::fit_staged`, every effect on) of `start` to all samples of
/// `rec`, with at most `max_evaluations` model evaluations.
pub fn fit_linear(
    start: &Speaker,
    rec: &voicecoil::measurement::recording::Recording,
    max_evaluations: usize,
) -> voicecoil::fit::FitResult {
    voicecoil::fit::fit_staged(
        start,
        Strengths::all(),
        rec,
        &voicecoil::measurement::recording::Mask::all(rec.len(), 0),
        &voicecoil::fit::FitPlan::Linear,
        &voicecoil::fit::FitOptions {
            max_evaluations,
            ..Default::default()
        },
        &|_, _| {},
    )
    .unwrap()
}

/// Asserts that every channel error of `stage`, before and after the fit, is below `limit_db`.
pub fn assert_stage_errors_below(stage: &voicecoil::fit::StageReport, limit_db: f64) {
    for e in stage.before.iter().chain(&stage.after) {
        assert!(
            e.error_db < limit_db,
            "{:?} error {:.1} dB (before {:?}, after {:?})",
            e.channel,
            e.error_db,
            stage.before,
            stage.after
        );
    }
}

/// The Purifi PTT6.5W04 distortion curves as curve sets for `diagnose --distortion`: HD at
/// six levels, two-tone IMD with a 30 Hz and an 80 Hz bass tone at three levels (voltages
/// from SPL, SOURCE.md), each IMD set with the "calculated Xmax (one-way)" of
/// `params.json` as its stated bass-tone excursion. The test signal is not stated by the
/// data: the default (4:1, total) applies unless `opts` says otherwise.
pub fn purifi_curve_sets(
    opts: &voicecoil::diagnose::curves::data::SetOptions,
) -> Vec<voicecoil::diagnose::curves::data::CurveSet> {
    use voicecoil::diagnose::curves::data::CurveSet;
    let dir = shared_dir().join("data/real/erin-digitised/purifi_ptt6.5w04");
    let params: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("params.json")).unwrap()).unwrap();
    let ctx = &params["measurement_context"];
    let levels: Vec<String> = ctx["IMD_levels_dB_SPL_1m_avg_300_1000Hz"]
        .as_array()
        .unwrap()
        .iter()
        .map(|l| format!("{}dB", l.as_f64().unwrap()))
        .collect();
    let mut sets = vec![CurveSet::read(&dir.join("hd_all_long.csv"), opts).unwrap()];
    for (bass, key) in [
        (30, "IMD_test1_calculated_Xmax_one_way_mm_per_level"),
        (80, "IMD_test2_calculated_Xmax_one_way_mm_per_level"),
    ] {
        let path = dir.join(format!("imd_bass{bass}Hz_all_long.csv"));
        let mut set = CurveSet::read(&path, opts).unwrap_or_else(|e| panic!("{e}"));
        for (l, x) in levels.iter().zip(ctx[key].as_array().unwrap()) {
            set.stated_bass_excursion_mm
                .insert(l.clone(), x.as_f64().unwrap());
        }
        sets.push(set);
    }
    sets
}
