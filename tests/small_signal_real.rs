//! Small-signal validation on real measurements (issue 4, `voicecoil::small_signal`): the
//! linear, L2R2 and creep parts of the model against the Novak IMDEA spectra (complex U, I, V)
//! and the Klippel LPM export of a Peerless HDSP830860 (|Z|, |X/U|, measured and fitted).
//! Data: `../shared/data/real/*/SOURCE.md` (internal validation only, read in place).

mod common;
use std::f64::consts::PI;
use std::path::PathBuf;
use voicecoil::model::{Effect, Speaker, Strengths};
use voicecoil::small_signal::fit::{
    fit_all, BandError, FitBands, Fitted, Param, SmallSignalFitOptions,
};
use voicecoil::small_signal::fragment::preset_fragment;
use voicecoil::small_signal::lpm::{read_lpm_dir, KlippelTs, LpmExport};
use voicecoil::small_signal::npz::read_npz;
use voicecoil::small_signal::{LinearModel, SmallSignalData, TransferKind, C64};

fn novak_path() -> PathBuf {
    common::shared_dir().join("data/real/novak-imdea-lecture/meas_data.npz")
}

fn peerless_dir() -> PathBuf {
    common::shared_dir().join("data/real/xmax-protection-peerless-hdsp830860")
}

fn klippel_ts() -> KlippelTs {
    KlippelTs::read(&peerless_dir().join("Peerless_HDSP830860_Klippel_TS.txt")).unwrap()
}

/// The CLI's default bands for the npz set: Z 20 Hz–10 kHz, V/U 20 Hz–1 kHz (the cone is
/// non-pistonic above ~1 kHz, SOURCE.md).
fn novak_opts() -> SmallSignalFitOptions {
    SmallSignalFitOptions {
        bands: FitBands {
            impedance_hz: (20.0, 10_000.0),
            motion_hz: (20.0, 1000.0),
        },
        max_evaluations: 400,
    }
}

/// The CLI's default bands for the LPM set: |Z| 2 Hz–1.5 kHz, |X/U| 5–150 Hz (above, the
/// laser data falls to its noise floor: 0.0106 mm/V measured vs 0.0007 fitted at 1.36 kHz).
fn peerless_opts() -> SmallSignalFitOptions {
    SmallSignalFitOptions {
        bands: FitBands {
            impedance_hz: (2.0, 1500.0),
            motion_hz: (5.0, 150.0),
        },
        max_evaluations: 400,
    }
}

fn value(f: &Fitted, p: Param) -> f64 {
    f.params.iter().find(|(q, _, _)| *q == p).unwrap().1
}

fn error(f: &Fitted, kind: TransferKind, band_hz: (f64, f64)) -> &BandError {
    f.errors
        .iter()
        .find(|e| e.kind == kind && e.band_hz == band_hz)
        .unwrap_or_else(|| panic!("no {kind:?} error over {band_hz:?} in {:?}", f.errors))
}

fn rel(a: f64, b: f64) -> f64 {
    a / b - 1.0
}

/// Asserts each `(name, fitted, reference, relative tolerance)`; `what` names the reference.
fn assert_within(what: &str, checks: &[(&str, f64, f64, f64)]) {
    for &(name, got, want, tol) in checks {
        assert!(
            rel(got, want).abs() <= tol,
            "{name}: fitted {got:.5e}, {what} {want:.5e} (tolerance {:.1} %)",
            tol * 100.0
        );
    }
}

fn print_fits(fits: &[Fitted]) {
    for f in fits {
        let ps: Vec<String> = f
            .params
            .iter()
            .map(|(p, v, _)| format!("{} {:.4}", p.name_unit().0, p.display(*v)))
            .collect();
        println!("{}: {}", f.variant.label(), ps.join(", "));
        for e in &f.errors {
            println!(
                "   {} {:?}: {:.2} % (max {:.2} %), phase {:?}°",
                e.kind.label(),
                e.band_hz,
                e.rms_magnitude_pct,
                e.max_magnitude_pct,
                e.rms_phase_deg
            );
        }
    }
}

/// The plain-Le fit over SOURCE.md's own band and model (Re + jωLe, Bl, Mms, Rms, Kms over
/// 20 Hz–1 kHz) recovers its independent estimates. Tolerances: Mms 4 %, fs 3 %, Kms 5 %,
/// Re and Bl 6 %: SOURCE.md calls its values approximate and does not state its weighting; ours
/// is log-frequency with phase, which moves Re and Bl by a few % (they trade against the
/// inductance's real part). A V channel read in sensor volts (×40) or a model error such as a
/// missing Bl² term would miss by tens of %.
#[test]
fn novak_plain_le_fit_agrees_with_the_source_estimates() {
    let data = read_npz(&novak_path()).unwrap();
    let mut opts = novak_opts();
    opts.bands.impedance_hz = (20.0, 1000.0);
    let fits = fit_all(&data, &opts).unwrap();
    print_fits(&fits);
    let le = &fits[0];
    assert!(le.converged);
    let m = &le.set.model;
    assert_within(
        "SOURCE.md",
        &[
            ("Re", m.re_ohm, 5.5, 0.06),
            ("Bl", m.bl_n_per_a, 10.6, 0.06),
            ("Mms", m.mms_kg, 11.3e-3, 0.04),
            ("Kms", m.kms_n_per_m, 10.7e3, 0.05),
            ("fs", m.fs_hz(), 155.0, 0.03),
        ],
    );
}

/// Over the wide band (Z to 10 kHz) the para-inductance L2 ∥ R2 is needed: against plain Le
/// it lowers the |Z| error above 1 kHz by at least 1.8× and the phase error there by at least
/// 3×, and the 20 Hz–1 kHz |Z| error of the full model (with creep) stays below 2.5 %. Its Re
/// and Bl agree with the course's own lossy-inductance (Leach) fit quoted in SOURCE.md
/// (Re = 4.92 Ω, Bl = 10.8 N/A) within 3 % and 5 %, and Mms with SOURCE's 11.3 g within 3 %.
#[test]
fn novak_l2r2_captures_the_lossy_inductance() {
    let data = read_npz(&novak_path()).unwrap();
    let fits = fit_all(&data, &novak_opts()).unwrap();
    print_fits(&fits);
    let (le, l2r2, creep) = (&fits[0], &fits[1], &fits[2]);
    let hf = (1000.0, 10_000.0);
    let (e_le, e_l2) = (
        error(le, TransferKind::Impedance, hf),
        error(l2r2, TransferKind::Impedance, hf),
    );
    assert!(
        e_le.rms_magnitude_pct >= 1.8 * e_l2.rms_magnitude_pct,
        "|Z| 1–10 kHz: Le {:.2} %, L2R2 {:.2} %",
        e_le.rms_magnitude_pct,
        e_l2.rms_magnitude_pct
    );
    let (p_le, p_l2) = (e_le.rms_phase_deg.unwrap(), e_l2.rms_phase_deg.unwrap());
    assert!(
        p_le >= 3.0 * p_l2,
        "∠Z 1–10 kHz: Le {p_le:.2}°, L2R2 {p_l2:.2}°"
    );
    let lf = error(creep, TransferKind::Impedance, (20.0, 1000.0));
    assert!(lf.rms_magnitude_pct < 2.5, "|Z| 20 Hz–1 kHz {lf:?}");
    assert!(rel(value(l2r2, Param::Re), 4.92).abs() < 0.03);
    assert!(rel(value(l2r2, Param::Bl), 10.8).abs() < 0.05);
    assert!(rel(value(l2r2, Param::Mms), 11.3e-3).abs() < 0.03);
}

/// Novak: suspension creep is visible in the real data. Adding Knudsen–Jensen creep lowers
/// the 20 Hz–1 kHz |Z| error at least 2.5× and the V/U phase error below fs/2 at least 2.5×.
#[test]
fn novak_creep_lowers_the_low_frequency_error() {
    let data = read_npz(&novak_path()).unwrap();
    let fits = fit_all(&data, &novak_opts()).unwrap();
    let (l2r2, creep) = (&fits[1], &fits[2]);
    let z = (20.0, 1000.0);
    let (a, b) = (
        error(l2r2, TransferKind::Impedance, z).rms_magnitude_pct,
        error(creep, TransferKind::Impedance, z).rms_magnitude_pct,
    );
    assert!(
        a >= 2.5 * b,
        "|Z| 20 Hz–1 kHz: L2R2 {a:.2} %, creep {b:.2} %"
    );
    let lf = l2r2
        .errors
        .iter()
        .position(|e| e.kind == TransferKind::VelocityPerVolt && e.band_hz.0 == 20.0)
        .map(|k| k + 1)
        .unwrap();
    let (pa, pb) = (
        l2r2.errors[lf].rms_phase_deg.unwrap(),
        creep.errors[lf].rms_phase_deg.unwrap(),
    );
    assert!(
        pa >= 2.5 * pb,
        "∠V/U below fs/2: L2R2 {pa:.2}°, creep {pb:.2}°"
    );
}

/// Independent implementation check: our analytic model driven by Klippel's own TS list
/// reproduces Klippel's *fitted* curves where the list describes the model. Below 200 Hz:
/// |X/U| "fitted without creep" within 2 % (its low-frequency limit Bl·Cms/Re within 1 %), |Z|
/// within 3 % (Klippel's |Z| fit includes creep, which the TS list does not give). Above
/// ~250 Hz the list's Le alone falls 20 % short of Klippel's fitted |Z| at 1 kHz: the report's
/// inductance model has more than Le (we print the shortfall, and fit it in the next test).
#[test]
fn klippel_ts_reproduces_klippels_fitted_curves() {
    let ts = klippel_ts().to_model();
    let dir = peerless_dir();
    let z = LpmExport::read(&dir.join("klippel_LPM_Z_magnitude.txt")).unwrap();
    let x = LpmExport::read(&dir.join("klippel_LPM_Hx_X_over_U_magnitude.txt")).unwrap();
    let worst = |export: &LpmExport, curve: &str, kind: TransferKind, hi: f64| {
        let c = export.curve(curve).unwrap();
        let t = c.to_transfer(kind, curve).unwrap();
        t.band(0.3, hi)
            .map(|k| rel(kind.of(&ts.response(t.f_hz[k])).norm(), t.value[k].norm()).abs())
            .fold(0.0, f64::max)
    };
    let wz = worst(&z, "Fitted", TransferKind::Impedance, 200.0);
    let wx = worst(
        &x,
        "Fitted without creep",
        TransferKind::DisplacementPerVolt,
        200.0,
    );
    let wz_hf = worst(&z, "Fitted", TransferKind::Impedance, 1500.0);
    println!(
        "TS model vs Klippel fit: |Z| ≤ 200 Hz {wz:.4}, |X/U| {wx:.4}, |Z| to 1.5 kHz {wz_hf:.4}"
    );
    assert!(wz < 0.03, "|Z| worst {wz}");
    assert!(wx < 0.02, "|X/U| worst {wx}");
    let x_lf = x.curve("Fitted without creep").unwrap().values[0] * 1e-3;
    let limit = ts.bl_n_per_a / (ts.kms_n_per_m * ts.re_ohm);
    assert!(
        rel(limit, x_lf).abs() < 0.01,
        "Bl·Cms/Re {limit:e}, Klippel {x_lf:e}"
    );
}

/// Our model class contains Klippel's fitted curves: fitting Le + L2R2 to Klippel's fitted
/// |Z| and |X/U| (without creep) leaves under 0.6 % RMS, and recovers Klippel's Re, Bl, Mms
/// and Kms within 1.5 % (the list rounds: Cms is 595 µm/N here, 590 in an older commit).
#[test]
fn fitting_klippels_fitted_curves_recovers_klippels_parameters() {
    let dir = peerless_dir();
    let z = LpmExport::read(&dir.join("klippel_LPM_Z_magnitude.txt")).unwrap();
    let x = LpmExport::read(&dir.join("klippel_LPM_Hx_X_over_U_magnitude.txt")).unwrap();
    let data = SmallSignalData {
        source: "Klippel fitted curves".into(),
        transfers: vec![
            z.curve("Fitted")
                .unwrap()
                .to_transfer(TransferKind::Impedance, "Z")
                .unwrap(),
            x.curve("Fitted without creep")
                .unwrap()
                .to_transfer(TransferKind::DisplacementPerVolt, "X/U")
                .unwrap(),
        ],
        sd_m2: None,
    };
    let mut opts = peerless_opts();
    opts.bands.motion_hz = (5.0, 1500.0);
    let fits = fit_all(&data, &opts).unwrap();
    print_fits(&fits);
    let l2r2 = &fits[1];
    for e in &l2r2.errors {
        assert!(e.rms_magnitude_pct < 0.6, "{e:?}");
    }
    let ts = klippel_ts().to_model();
    let m = &l2r2.set.model;
    for (name, got, want) in [
        ("Re", m.re_ohm, ts.re_ohm),
        ("Bl", m.bl_n_per_a, ts.bl_n_per_a),
        ("Mms", m.mms_kg, ts.mms_kg),
        ("Kms", m.kms_n_per_m, ts.kms_n_per_m),
    ] {
        assert!(
            rel(got, want).abs() < 0.015,
            "{name}: {got:e} vs Klippel {want:e}"
        );
    }
}

/// Our fit of the *measured* Peerless curves (magnitudes only) recovers Klippel's TS: Bl
/// within 3 %, Re within 4 % (the measured |Z| sits 1–2 % below Klippel's Re at 2–6 Hz: the
/// report's Re is a separate DC measurement), Mms and fs within 3 % and the stiffness at fs
/// (Re K(jωs), creep included) within 5 %, for the full model (with creep, as Klippel's fit).
#[test]
fn peerless_measured_fit_recovers_klippels_ts() {
    let data = read_lpm_dir(&peerless_dir()).unwrap();
    let fits = fit_all(&data, &peerless_opts()).unwrap();
    print_fits(&fits);
    let creep = &fits[2];
    let ts = klippel_ts();
    let m = &creep.set.model;
    let k_fs = m.stiffness(C64::new(0.0, 2.0 * PI * m.fs_hz())).re;
    println!("Kms at fs {k_fs:.1} N/m (locked {:.1})", m.kms_n_per_m);
    assert_within(
        "Klippel",
        &[
            ("Re", m.re_ohm, ts.re_ohm, 0.04),
            ("Bl", m.bl_n_per_a, ts.bl_n_per_a, 0.03),
            ("Mms", m.mms_kg, ts.mms_kg, 0.03),
            ("fs", m.fs_hz(), ts.fs_hz, 0.03),
            ("Kms(fs)", k_fs, 1.0 / ts.cms_m_per_n, 0.05),
        ],
    );
}

/// Peerless: creep is visible (measured |X/U| at 5 Hz 0.548 mm/V vs Klippel's 0.471 without
/// creep). Adding creep halves our |X/U| error below fs/2 (factor ≥ 1.8) and lowers the |Z|
/// error below 1 kHz at least 3×; there our creep fit (three Kelvin–Voigt elements) follows the
/// measured |X/U| at least as closely as Klippel's own creep fit (within 1.2× of its error).
#[test]
fn peerless_creep_improves_the_low_frequency_displacement() {
    let data = read_lpm_dir(&peerless_dir()).unwrap();
    let fits = fit_all(&data, &peerless_opts()).unwrap();
    let (l2r2, creep) = (&fits[1], &fits[2]);
    let lf = l2r2
        .errors
        .iter()
        .position(|e| e.kind == TransferKind::DisplacementPerVolt && e.band_hz.1 < 150.0)
        .unwrap();
    let (a, b) = (
        l2r2.errors[lf].rms_magnitude_pct,
        creep.errors[lf].rms_magnitude_pct,
    );
    assert!(
        a >= 1.8 * b,
        "|X/U| below fs/2: L2R2 {a:.2} %, creep {b:.2} %"
    );
    let z = (2.0, 1000.0);
    let (za, zb) = (
        error(l2r2, TransferKind::Impedance, z).rms_magnitude_pct,
        error(creep, TransferKind::Impedance, z).rms_magnitude_pct,
    );
    assert!(
        za >= 3.0 * zb,
        "|Z| 2 Hz–1 kHz: L2R2 {za:.2} %, creep {zb:.2} %"
    );
    // Against Klippel's own creep fit of the same data ("Fitted" |X/U|): below fs/2 ours
    // follows the measured curve at least as closely (RMS of |fit|/|measured| − 1).
    let klippel = LpmExport::read(&peerless_dir().join("klippel_LPM_Hx_X_over_U_magnitude.txt"))
        .unwrap()
        .curve("Fitted")
        .unwrap()
        .to_transfer(TransferKind::DisplacementPerVolt, "X/U")
        .unwrap();
    let measured = data.get(TransferKind::DisplacementPerVolt).unwrap();
    let band = l2r2.errors[lf].band_hz;
    let rms_pct = |fit: &dyn Fn(usize) -> f64| {
        let e: Vec<f64> = measured
            .band(band.0, band.1)
            .map(|k| fit(k) / measured.value[k].norm() - 1.0)
            .collect();
        100.0 * (e.iter().map(|e| e * e).sum::<f64>() / e.len() as f64).sqrt()
    };
    let x_of = |f: f64| creep.set.model.response(f).displacement_per_volt.norm();
    let klippel_err = rms_pct(&|k| klippel.value[k].norm());
    let ours_err = rms_pct(&|k| x_of(measured.f_hz[k]));
    println!(
        "|X/U| {band:?} Hz vs measured (RMS): Klippel's creep fit {klippel_err:.2} %, ours {ours_err:.2} %; at 5 Hz measured {:.4}, Klippel {:.4}, ours {:.4} mm/V",
        measured.value[0].norm() * 1e3,
        klippel.value[0].norm() * 1e3,
        x_of(measured.f_hz[0]) * 1e3
    );
    assert!(
        ours_err <= 1.2 * klippel_err,
        "ours {ours_err:.2} %, Klippel {klippel_err:.2} %"
    );
}

/// The preset fragment is what the preset loader reads: a preset made of it loads into a
/// speaker whose small-signal response equals the fitted model's (units, and the loader's
/// λ → creep elements equal ours) within 1e-5.
#[test]
fn preset_fragment_round_trips_through_the_loader() {
    let data = read_npz(&novak_path()).unwrap();
    let fits = fit_all(&data, &novak_opts()).unwrap();
    let fit = &fits[2];
    let text = format!(
        "name = \"fitted\"\n{}\n[thermal]\nr_tv_k_per_w = 5\nc_tv_j_per_k = 4\nr_tm_k_per_w = 1\nc_tm_j_per_k = 300\n",
        preset_fragment(fit, "novak").replace("[driver]", "[driver]\nsd_cm2 = 50")
    );
    let spk = Speaker::from_preset_str(&text, "fragment").unwrap();
    let loaded = LinearModel::from_speaker(&spk);
    for f in [5.0, 30.0, 155.0, 1000.0, 8000.0] {
        let (a, b) = (loaded.response(f), fit.set.model.response(f));
        for (x, y) in [
            (a.impedance_ohm, b.impedance_ohm),
            (a.velocity_per_volt, b.velocity_per_volt),
        ] {
            assert!(
                (x / y - 1.0).norm() < 1e-5,
                "{f} Hz: loaded {x}, fitted {y}"
            );
        }
    }
}

/// Worst |dB| and |degrees| of `measured/analytic` over the tones, asserting the bounds.
fn assert_close(pairs: &[(f64, C64, C64, &str)], tol_db: f64, tol_deg: f64) -> (f64, f64) {
    let (mut worst_db, mut worst_deg) = (0.0f64, 0.0f64);
    for &(f, sim, ana, what) in pairs {
        let ratio = sim / ana;
        let (db, deg) = (20.0 * ratio.norm().log10(), ratio.arg().to_degrees());
        worst_db = worst_db.max(db.abs());
        worst_deg = worst_deg.max(deg.abs());
        assert!(
            db.abs() < tol_db && deg.abs() < tol_deg,
            "{what} at {f} Hz: {db:+.3} dB, {deg:+.2}°"
        );
    }
    (worst_db, worst_deg)
}

/// Time-domain cross-check: the engine (RK4 on the state equations) driven by a small
/// multitone with the fitted Novak parameters (creep on) reproduces the analytic Z and V/U
/// within 0.1 dB and 1° from 10 Hz to 5 kHz.
#[test]
fn engine_reproduces_the_fitted_analytic_response() {
    let data = read_npz(&novak_path()).unwrap();
    let fits = fit_all(&data, &novak_opts()).unwrap();
    let model = &fits[2].set.model;
    let mut spk = common::preset("driver-a");
    model.apply_to(&mut spk);
    spk.validate().unwrap();
    let tones = [
        10.0, 23.0, 50.0, 110.0, 160.0, 230.0, 500.0, 1100.0, 2300.0, 5000.0,
    ];
    let measured = common::engine_transfers(&spk, Strengths::only(Effect::Creep), &tones, 0.05);
    let mut pairs = Vec::new();
    for (&f, [z, _, v]) in tones.iter().zip(measured) {
        let r = model.response(f);
        pairs.push((f, z, r.impedance_ohm, "Z"));
        pairs.push((f, v, r.velocity_per_volt, "V/U"));
    }
    let (db, deg) = assert_close(&pairs, 0.1, 1.0);
    println!("engine vs analytic (fitted Novak, creep on): worst {db:.4} dB, {deg:.3}°");
}

/// The analytic band-pass load (rear sealed chamber + vented front chamber, as the engine
/// defines it) agrees with the engine's render within 0.05 dB and 0.5° from 10 Hz to 2 kHz.
#[test]
fn bandpass_load_matches_the_engine() {
    let mut spk = common::preset("driver-a");
    spk.enclosure = voicecoil::model::Enclosure::parse("bandpass 10L 20L 60Hz").unwrap();
    let model = LinearModel::from_speaker(&spk).without_creep();
    let tones = [10.0, 25.0, 40.0, 60.0, 90.0, 150.0, 400.0, 2000.0];
    // The load matters: against the infinite baffle |Z| changes by more than 20 % somewhere.
    let mut baffle = model.clone();
    baffle.enclosure = voicecoil::model::Enclosure::InfiniteBaffle;
    let change = tones
        .iter()
        .map(|&f| {
            rel(
                model.response(f).impedance_ohm.norm(),
                baffle.response(f).impedance_ohm.norm(),
            )
            .abs()
        })
        .fold(0.0, f64::max);
    assert!(change > 0.2, "band-pass barely loads the cone: {change}");
    let measured = common::engine_transfers(&spk, Strengths::none(), &tones, 0.05);
    let pairs: Vec<_> = tones
        .iter()
        .zip(measured)
        .map(|(&f, [z, _, _])| (f, z, model.response(f).impedance_ohm, "Z"))
        .collect();
    let (db, deg) = assert_close(&pairs, 0.05, 0.5);
    println!("band-pass: worst {db:.4} dB, {deg:.3}°");
}

/// Importer errors name the file and the key or line.
#[test]
fn importer_errors_name_file_and_field() {
    let dir = std::env::temp_dir().join(format!("vc_smallsig_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let not_npz = dir.join("not.npz");
    std::fs::write(&not_npz, "hello").unwrap();
    let e = read_npz(&not_npz).unwrap_err().to_string();
    assert!(e.contains("not.npz"), "{e}");
    let bad = dir.join("bad_lpm.txt");
    std::fs::write(
        &bad,
        "\"Magnitude of electric impedance Z(f)\"\t\t\t\n\"Measured\"\t\t\"Fitted\"\t\n\"Frequency [Hz]\"\t\"[Ohm]\"\t\"Frequency [Hz]\"\t\"[Ohm]\"\n1\t7\t1\t7\n2\tseven\t2\t7\n",
    )
    .unwrap();
    let e = LpmExport::read(&bad).unwrap_err().to_string();
    assert!(
        e.contains("bad_lpm.txt") && e.contains("line 5") && e.contains("Measured"),
        "{e}"
    );
    let ts = dir.join("ts.txt");
    std::fs::write(&ts, "fs = 60\nRec = 7\n").unwrap();
    let e = KlippelTs::read(&ts).unwrap_err().to_string();
    assert!(e.contains("ts.txt") && e.contains("lec"), "{e}");
    let e = read_lpm_dir(&dir.join("missing")).unwrap_err().to_string();
    assert!(e.contains("missing"), "{e}");
    std::fs::remove_dir_all(&dir).ok();
}

/// `voicecoil small-signal` prints every variant and writes a fragment the preset loader
/// accepts (with a name and a thermal section added), for both real sets.
#[test]
fn cli_prints_the_variants_and_writes_a_fragment() {
    let dir = std::env::temp_dir().join(format!("vc_smallsig_cli_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for (flag, path) in [("--npz", novak_path()), ("--lpm-dir", peerless_dir())] {
        let out = dir.join("fragment.toml");
        let run = std::process::Command::new(env!("CARGO_BIN_EXE_voicecoil"))
            .args(["small-signal", flag])
            .arg(&path)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        let stdout = String::from_utf8_lossy(&run.stdout);
        assert!(
            run.status.success(),
            "{stdout}{}",
            String::from_utf8_lossy(&run.stderr)
        );
        for v in ["Le+L2R2+creep", "Kms", "|Z|", "λ creep"] {
            assert!(stdout.contains(v), "missing `{v}` in\n{stdout}");
        }
        let text = format!(
            "name = \"x\"\n{}\n[thermal]\nr_tv_k_per_w = 5\nc_tv_j_per_k = 4\nr_tm_k_per_w = 1\nc_tm_j_per_k = 300\n",
            std::fs::read_to_string(&out).unwrap().replace("[driver]", "[driver]\nsd_cm2 = 50")
        );
        let spk = Speaker::from_preset_str(&text, "fragment").unwrap();
        assert!(spk.creep.is_some() && spk.has_l2r2());
    }
    std::fs::remove_dir_all(&dir).ok();
}
