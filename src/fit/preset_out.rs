//! Writing a (fitted) model as a preset TOML that `Speaker::from_preset_file`
//! reads back. SI units throughout (`*_kg`, `*_h`, `x_unit = "m"`).
//! A curve is written as a polynomial when its coefficients are known (the
//! fitted curves) and otherwise as a table sampled over its range.

use crate::model::{Curve, Enclosure, Speaker};
use std::fmt::Write;

/// Polynomial coefficients (SI, ascending powers of x in m) of curves, by key
/// (`bl`, `kms`, `le`, `l2`, `r2`, `bf`), with their range.
pub type KnownPolys = Vec<(&'static str, Vec<f64>, (f64, f64))>;

fn list(v: &[f64]) -> String {
    let items: Vec<String> = v.iter().map(|x| format!("{x:e}")).collect();
    format!("[{}]", items.join(", "))
}

fn curve_section(out: &mut String, key: &str, unit: &str, c: &Curve, polys: &KnownPolys) {
    if let Some((_, coeffs, range)) = polys.iter().find(|(k, _, _)| *k == key) {
        let _ = writeln!(
            out,
            "\n[{key}]\nunit = \"{unit}\"\nx_unit = \"m\"\npoly = {}\nrange = [{:e}, {:e}]",
            list(coeffs),
            range.0,
            range.1
        );
        return;
    }
    if c.is_constant() {
        return;
    }
    let (lo, hi) = c.range_m();
    let n = 61;
    let xs: Vec<f64> = (0..n)
        .map(|k| lo + (hi - lo) * k as f64 / (n - 1) as f64)
        .collect();
    let ys: Vec<f64> = xs.iter().map(|x| c.value(*x)).collect();
    let _ = writeln!(
        out,
        "\n[{key}]\nunit = \"{unit}\"\nx_unit = \"m\"\nx = {}\nvalues = {}",
        list(&xs),
        list(&ys)
    );
}

/// The preset text of `s`; `note` goes into the preset's `note` field.
pub fn preset_toml(s: &Speaker, polys: &KnownPolys, note: &str) -> String {
    let mut out = String::new();
    let _ = writeln!(out, "# Written by voicecoil fit. SI units.");
    let _ = writeln!(out, "name = {:?}\nnote = {:?}\n", s.name, note);
    let _ = writeln!(out, "[driver]");
    let _ = writeln!(out, "re_ohm = {:e}", s.re_ohm);
    let _ = writeln!(out, "mms_kg = {:e}", s.mms_kg);
    let _ = writeln!(out, "rms_kg_per_s = {:e}", s.rms_kg_per_s);
    let _ = writeln!(out, "sd_m2 = {:e}", s.sd_m2);
    let _ = writeln!(out, "bl_n_per_a = {:e}", s.bl.rest());
    let _ = writeln!(out, "kms_n_per_m = {:e}", s.kms.rest());
    let _ = writeln!(out, "le_h = {:e}", s.le.rest());
    if s.has_l2r2() {
        let _ = writeln!(out, "l2_h = {:e}", s.l2.rest());
        let _ = writeln!(out, "r2_ohm = {:e}", s.r2.rest());
    }
    if let Some(x) = s.xmax_m {
        let _ = writeln!(out, "xmax_mm = {:e}", x * 1e3);
    }
    let _ = writeln!(out, "ambient_c = {:e}", s.ambient_c);
    curve_section(&mut out, "bl", "N/A", &s.bl, polys);
    curve_section(&mut out, "kms", "N/m", &s.kms, polys);
    curve_section(&mut out, "le", "H", &s.le, polys);
    if s.has_l2r2() {
        curve_section(&mut out, "l2", "H", &s.l2, polys);
        curve_section(&mut out, "r2", "Ohm", &s.r2, polys);
    }
    let (bf_lo, bf_hi) = s.bf.min_max_in_range();
    if bf_lo != 0.0 || bf_hi != 0.0 {
        if s.bf.is_constant() {
            let _ = writeln!(
                out,
                "\n[bf]\nunit = \"N/A^2\"\nx_unit = \"m\"\npoly = [{:e}]\nrange = [-0.05, 0.05]",
                s.bf.rest()
            );
        } else {
            curve_section(&mut out, "bf", "N/A^2", &s.bf, polys);
        }
    }
    if !s.le_i.is_constant() {
        let (lo, hi) = s.le_i.range_m();
        let n = 61;
        let is: Vec<f64> = (0..n)
            .map(|k| lo + (hi - lo) * k as f64 / (n - 1) as f64)
            .collect();
        let gs: Vec<f64> = is.iter().map(|i| s.le_i.value(*i)).collect();
        let _ = writeln!(
            out,
            "\n[le_current]\ni_a = {}\nvalues = {}",
            list(&is),
            list(&gs)
        );
    }
    let t = &s.thermal;
    let _ = writeln!(
        out,
        "\n[thermal]\nr_tv_k_per_w = {:e}\nc_tv_j_per_k = {:e}\nr_tm_k_per_w = {:e}\nc_tm_j_per_k = {:e}\nalpha_per_k = {:e}",
        t.r_tv_k_per_w, t.c_tv_j_per_k, t.r_tm_k_per_w, t.c_tm_j_per_k, t.alpha_per_k
    );
    if let Some(c) = &s.creep {
        if !c.elements.is_empty() {
            let _ = writeln!(out, "\n[creep]\nform = \"{}\"\nelements = [", c.form.key());
            for e in &c.elements {
                let tau = e.r_kg_per_s / e.k_n_per_m;
                let _ = match c.form {
                    crate::model::CreepForm::SeriesKelvinVoigt => writeln!(
                        out,
                        "  {{ compliance_ratio = {:e}, time_constant_s = {tau:e} }},",
                        s.kms.rest() / e.k_n_per_m
                    ),
                    crate::model::CreepForm::ParallelMaxwell => writeln!(
                        out,
                        "  {{ k_n_per_m = {:e}, time_constant_s = {tau:e} }},",
                        e.k_n_per_m
                    ),
                };
            }
            let _ = writeln!(out, "]");
        }
    }
    let chamber = |out: &mut String, prefix: &str, c: &crate::model::Chamber| {
        let _ = writeln!(out, "{prefix}volume_l = {:e}", c.volume_m3 * 1e3);
        if let Some(r) = c.leak_r_al {
            let _ = writeln!(out, "leak_r_al_pa_s_per_m3 = {r:e}");
        }
        if c.absorption_r_ab > 0.0 {
            let _ = writeln!(out, "absorption_r_ab_pa_s_per_m3 = {:e}", c.absorption_r_ab);
        }
    };
    let _ = writeln!(out, "\n[enclosure]\ntype = \"{}\"", s.enclosure.key());
    match &s.enclosure {
        Enclosure::InfiniteBaffle => {}
        Enclosure::Sealed(c) => chamber(&mut out, "", c),
        Enclosure::Vented(c, p) => {
            chamber(&mut out, "", c);
            let _ = writeln!(
                out,
                "port_mass_kg_per_m4 = {:e}\nport_resistance_pa_s_per_m3 = {:e}",
                p.mass_kg_per_m4, p.resistance_r_ap
            );
        }
        Enclosure::Bandpass { rear, front, port } => {
            let _ = writeln!(out, "rear_volume_l = {:e}", rear.volume_m3 * 1e3);
            chamber(&mut out, "front_", front);
            let _ = writeln!(
                out,
                "port_mass_kg_per_m4 = {:e}\nport_resistance_pa_s_per_m3 = {:e}",
                port.mass_kg_per_m4, port.resistance_r_ap
            );
        }
    }
    let _ = writeln!(
        out,
        "\n[radiation]\nmic_distance_m = {:e}",
        s.mic_distance_m
    );
    if s.coil_shift_m != 0.0 {
        let _ = writeln!(
            out,
            "\n[design]\ncoil_shift_mm = {:e}",
            s.coil_shift_m * 1e3
        );
    }
    out
}
