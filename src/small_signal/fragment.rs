//! A fitted small-signal model as a preset fragment: the `[driver]` keys (datasheet units with
//! unit suffixes, as `presets/` use them) and `[creep] lambda`, to paste into a preset (which
//! adds its name, curves, thermal and enclosure sections).

use super::fit::Fitted;
use std::fmt::Write;

/// The fragment text; `source` names the measurement in a comment.
pub fn preset_fragment(f: &Fitted, source: &str) -> String {
    let m = &f.set.model;
    let mut out = String::new();
    let _ = writeln!(
        out,
        "# Small-signal fit by `voicecoil small-signal` of {source}\n# variant {}, fs = {:.2} Hz, Qms = {:.3}, Qes = {:.3}",
        f.variant.label(),
        m.fs_hz(),
        m.qms(),
        m.qes()
    );
    let _ = writeln!(out, "[driver]");
    let _ = writeln!(out, "re_ohm = {:.6}", m.re_ohm);
    let _ = writeln!(out, "le_mh = {:.6}", m.le_h * 1e3);
    if m.l2_h > 0.0 {
        let _ = writeln!(out, "l2_mh = {:.6}", m.l2_h * 1e3);
        let _ = writeln!(out, "r2_ohm = {:.6}", m.r2_ohm);
    }
    let _ = writeln!(out, "bl_n_per_a = {:.6}", m.bl_n_per_a);
    let _ = writeln!(out, "mms_g = {:.6}", m.mms_kg * 1e3);
    let _ = writeln!(out, "kms_n_per_mm = {:.6}", m.kms_n_per_m * 1e-3);
    let _ = writeln!(out, "rms_kg_per_s = {:.6}", m.rms_kg_per_s);
    if m.sd_m2 > 0.0 {
        let _ = writeln!(out, "sd_cm2 = {:.4}", m.sd_m2 * 1e4);
    }
    if f.set.lambda > 0.0 {
        let _ = writeln!(
            out,
            "\n# Knudsen-Jensen creep, three Kelvin-Voigt elements below fs (model.md)\n[creep]\nlambda = {:.6}",
            f.set.lambda
        );
    }
    out
}
