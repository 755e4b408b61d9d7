//! Writing a (fitted) model as a preset TOML that `Speaker::from_preset_file`
//! reads back. SI units throughout (`*_kg`, `*_h`, `x_unit = "m"`).
//! A curve is written as a polynomial when its coefficients are known (the
//! fitted curves) and otherwise as a table sampled over its range.

use crate::model::{Curve, Effect, Enclosure, Speaker, Strengths};
use std::fmt::Write;

fn list(v: &[f64]) -> String {
    let items: Vec<String> = v.iter().map(|x| format!("{x:e}")).collect();
    format!("[{}]", items.join(", "))
}

/// A curve exactly as the model holds it: a polynomial's coefficients and range, a table's
/// knots (nothing for a constant: the rest value is in `[driver]`).
fn curve_section(out: &mut String, key: &str, unit: &str, c: &Curve) {
    if c.is_constant() {
        return;
    }
    if let Some(coeffs) = c.polynomial_coeffs() {
        let (lo, hi) = c.range_m();
        let _ = writeln!(
            out,
            "\n[{key}]\nunit = \"{unit}\"\nx_unit = \"m\"\npoly = {}\nrange = [{lo:e}, {hi:e}]",
            list(coeffs)
        );
    } else if let Some((xs, ys)) = c.table_points() {
        let _ = writeln!(
            out,
            "\n[{key}]\nunit = \"{unit}\"\nx_unit = \"m\"\nx = {}\nvalues = {}",
            list(xs),
            list(ys)
        );
    }
}

/// A model [`preset_toml`] refused: one of its numbers is NaN or infinite, which the preset
/// could not hold (nor the loader read back).
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("the fitted model has a non-finite `{field}`: no preset written")]
pub struct NonFiniteField {
    /// The preset field (`driver.xmax_mm`) or curve section (`bl`) that holds it.
    pub(crate) field: &'static str,
}

/// The first non-finite number of the written text's fields, by name.
fn first_non_finite(s: &Speaker) -> Option<&'static str> {
    let curve_ok = |c: &Curve| {
        c.polynomial_coeffs()
            .is_none_or(|p| p.iter().all(|v| v.is_finite()))
            && c.table_points()
                .is_none_or(|(x, y)| x.iter().chain(y).all(|v| v.is_finite()))
    };
    let t = &s.thermal;
    let scalars = [
        ("driver.re_ohm", s.re_ohm),
        ("driver.mms_kg", s.mms_kg),
        ("driver.rms_kg_per_s", s.rms_kg_per_s),
        ("driver.sd_m2", s.sd_m2),
        ("driver.xmax_mm", s.xmax_m.unwrap_or(0.0)),
        ("driver.ambient_c", s.ambient_c),
        ("thermal.r_tv_k_per_w", t.r_tv_k_per_w),
        ("thermal.c_tv_j_per_k", t.c_tv_j_per_k),
        ("thermal.alpha_per_k", t.alpha_per_k),
        ("radiation.mic_distance_m", s.mic_distance_m),
    ];
    if let Some((k, _)) = scalars.iter().find(|(_, v)| !v.is_finite()) {
        return Some(k);
    }
    for (k, c) in [
        ("bl", &s.bl),
        ("kms", &s.kms),
        ("le", &s.le),
        ("l2", &s.l2),
        ("r2", &s.r2),
        ("bf", &s.bf),
        ("le_current", &s.le_i),
    ] {
        if !curve_ok(c) {
            return Some(k);
        }
    }
    if let Some(c) = &s.creep {
        if c.elements
            .iter()
            .any(|e| !e.k_n_per_m.is_finite() || !e.r_kg_per_s.is_finite())
        {
            return Some("creep.elements");
        }
    }
    None
}

/// The preset text of `s` with the effects `st` switches off listed in `effects_off`;
/// `note` goes into the preset's `note` field. Lossless: every curve is written in its own
/// family (polynomial coefficients and range, or table knots), so the preset loads back as
/// the same model. A non-finite number is refused, naming its field.
pub fn preset_toml(s: &Speaker, st: &Strengths, note: &str) -> Result<String, NonFiniteField> {
    if let Some(field) = first_non_finite(s) {
        return Err(NonFiniteField { field });
    }
    let mut out = String::new();
    let _ = writeln!(out, "# Written by voicecoil fit. SI units.");
    let _ = writeln!(out, "name = {:?}\nnote = {:?}", s.name, note);
    let off: Vec<String> = Effect::ALL
        .into_iter()
        .filter(|e| st.get(*e) == 0.0)
        .map(|e| format!("{:?}", e.key()))
        .collect();
    if !off.is_empty() {
        let _ = writeln!(out, "effects_off = [{}]", off.join(", "));
    }
    let _ = writeln!(out);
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
    curve_section(&mut out, "bl", "N/A", &s.bl);
    curve_section(&mut out, "kms", "N/m", &s.kms);
    curve_section(&mut out, "le", "H", &s.le);
    if s.has_l2r2() {
        curve_section(&mut out, "l2", "H", &s.l2);
        curve_section(&mut out, "r2", "Ohm", &s.r2);
    }
    if s.bf.is_constant() && s.bf.rest() != 0.0 {
        let _ = writeln!(
            out,
            "\n[bf]\nunit = \"N/A^2\"\nx_unit = \"m\"\npoly = [{:e}]\nrange = [-0.05, 0.05]",
            s.bf.rest()
        );
    } else {
        curve_section(&mut out, "bf", "N/A^2", &s.bf);
    }
    le_current_section(&mut out, &s.le_i);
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
    Ok(out)
}

/// `[le_current]`: g(i) = L(i)/L(0) as a table (the preset's only form of it): a table's
/// own knots, a polynomial sampled at 121 currents over its range (0 A among them).
fn le_current_section(out: &mut String, g: &Curve) {
    if g.is_constant() {
        return;
    }
    let (is, gs): (Vec<f64>, Vec<f64>) = match g.table_points() {
        Some((x, y)) => (x.to_vec(), y.to_vec()),
        None => {
            let (lo, hi) = g.range_m();
            let r = lo.abs().min(hi.abs());
            let n = 121;
            let is: Vec<f64> = (0..n)
                .map(|k| r * (2.0 * k as f64 / (n - 1) as f64 - 1.0))
                .collect();
            let gs = is.iter().map(|i| g.value(*i)).collect();
            (is, gs)
        }
    };
    let _ = writeln!(
        out,
        "\n[le_current]\ni_a = {}\nvalues = {}",
        list(&is),
        list(&gs)
    );
}
