//! Presets: TOML in datasheet units ⇄ [`Speaker`] in SI, converted once at load.
//!
//! Keys carry their unit (`mms_g`, `sd_cm2`, `le_mh`, `kms_n_per_mm`); curves carry a `unit`
//! and an `x_unit`. Unknown keys are refused (a typo must not silently become a default), and
//! every error names the file, the field and the reason. A complete example is in the README
//! and in `presets/driver-a.toml`.

use super::curve::Curve;
use super::effects::{Effect, Strengths};
use super::speaker::{
    Chamber, Creep, CreepElement, CreepForm, Enclosure, Port, Speaker, Thermal, ALPHA_COPPER_PER_K,
};
use serde::Deserialize;
use std::fmt;
use std::path::Path;

/// A preset that could not be loaded: the file, the field and why.
#[derive(Clone, Debug, PartialEq)]
pub struct PresetError {
    /// The preset file (or the origin given for a string).
    pub file: String,
    /// The field, e.g. `driver.mms_g` or `kms.poly`.
    pub field: String,
    /// What is wrong.
    pub reason: String,
}

impl fmt::Display for PresetError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.field.is_empty() {
            write!(f, "{}: {}", self.file, self.reason)
        } else {
            write!(f, "{}: field `{}`: {}", self.file, self.field, self.reason)
        }
    }
}

impl std::error::Error for PresetError {}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PresetFile {
    name: String,
    #[serde(default)]
    #[allow(dead_code)]
    source: Option<String>,
    #[serde(default)]
    #[allow(dead_code)]
    note: Option<String>,
    /// Effects switched off in this model (keys as `--effects`); every other effect is on.
    #[serde(default)]
    effects_off: Vec<String>,
    driver: DriverSection,
    bl: Option<CurveSpec>,
    kms: Option<CurveSpec>,
    cms: Option<CurveSpec>,
    le: Option<CurveSpec>,
    l2: Option<CurveSpec>,
    r2: Option<CurveSpec>,
    bf: Option<CurveSpec>,
    le_current: Option<CurrentCurveSpec>,
    thermal: ThermalSection,
    creep: Option<CreepSection>,
    enclosure: Option<EnclosureSection>,
    radiation: Option<RadiationSection>,
    design: Option<DesignSection>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct DriverSection {
    re_ohm: Option<f64>,
    mms_g: Option<f64>,
    mms_kg: Option<f64>,
    rms_kg_per_s: Option<f64>,
    qms: Option<f64>,
    sd_cm2: Option<f64>,
    sd_m2: Option<f64>,
    bl_n_per_a: Option<f64>,
    cms_mm_per_n: Option<f64>,
    cms_m_per_n: Option<f64>,
    kms_n_per_mm: Option<f64>,
    kms_n_per_m: Option<f64>,
    le_mh: Option<f64>,
    le_h: Option<f64>,
    l2_mh: Option<f64>,
    l2_h: Option<f64>,
    r2_ohm: Option<f64>,
    xmax_mm: Option<f64>,
    ambient_c: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CurveSpec {
    /// Unit of the values (`N/A`, `N/mm`, `mm/N`, `mH`, `Ohm`, …); `1` for a relative curve.
    unit: Option<String>,
    /// Unit of x for `poly`, `range` and `x` (`mm` or `m`); default `mm`.
    x_unit: Option<String>,
    /// Polynomial coefficients, ascending powers of x in `x_unit`.
    poly: Option<Vec<f64>>,
    /// Range [lo, hi] (in `x_unit`) over which the polynomial holds.
    range: Option<Vec<f64>>,
    /// Table: x points (in `x_unit`).
    x: Option<Vec<f64>>,
    /// Table: values at the x points.
    values: Option<Vec<f64>>,
    /// Values are `P(x)/P(0)`; the rest value comes from the `[driver]` section.
    relative: Option<bool>,
    #[allow(dead_code)]
    source: Option<String>,
}

/// Inductance versus current at rest, L(x = 0, i): a table over the current.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CurrentCurveSpec {
    /// Currents (A), strictly increasing, spanning 0.
    i_a: Vec<f64>,
    /// L(i)/L(0) (`relative = true`, the default) or L(i) in `unit`.
    values: Vec<f64>,
    relative: Option<bool>,
    unit: Option<String>,
    #[allow(dead_code)]
    source: Option<String>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ThermalSection {
    r_tv_k_per_w: f64,
    c_tv_j_per_k: f64,
    r_tm_k_per_w: f64,
    c_tm_j_per_k: f64,
    alpha_per_k: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CreepSection {
    /// Knudsen–Jensen `C(f) = C0·(1 − λ·log10(f/fs))`, approximated by three elements.
    lambda: Option<f64>,
    elements: Option<Vec<CreepElementSpec>>,
    /// `series_kelvin_voigt` (default, `compliance_ratio` + `time_constant_s` per element) or
    /// `parallel_maxwell` (`k_n_per_m` + `time_constant_s` per branch).
    form: Option<String>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CreepElementSpec {
    /// Series Kelvin–Voigt: added DC compliance relative to Cms(0).
    compliance_ratio: Option<f64>,
    /// Parallel Maxwell: the branch's spring (N/m), the stiffness it adds well above its corner.
    k_n_per_m: Option<f64>,
    /// Time constant R/K (s).
    time_constant_s: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct EnclosureSection {
    #[serde(rename = "type")]
    kind: String,
    volume_l: Option<f64>,
    rear_volume_l: Option<f64>,
    front_volume_l: Option<f64>,
    tuning_hz: Option<f64>,
    port_q: Option<f64>,
    port_mass_kg_per_m4: Option<f64>,
    port_resistance_pa_s_per_m3: Option<f64>,
    leak_r_al_pa_s_per_m3: Option<f64>,
    absorption_r_ab_pa_s_per_m3: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RadiationSection {
    mic_distance_m: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct DesignSection {
    coil_shift_mm: Option<f64>,
    symmetrize_kms: Option<bool>,
    scale_bl: Option<f64>,
    scale_kms: Option<f64>,
    scale_le: Option<f64>,
}

/// Where a model is being read from, for errors that name the file and the field (shared
/// by the preset and the model JSON readers).
pub(crate) struct Ctx<'a> {
    /// The file (or origin) being read.
    pub(crate) file: &'a str,
}

impl Ctx<'_> {
    /// An error naming this file, `field` and `reason`.
    pub(crate) fn err(&self, field: &str, reason: impl Into<String>) -> PresetError {
        PresetError {
            file: self.file.to_string(),
            field: field.to_string(),
            reason: reason.into(),
        }
    }

    fn pos(&self, field: &str, v: f64) -> Result<f64, PresetError> {
        if v.is_finite() && v > 0.0 {
            Ok(v)
        } else {
            Err(self.err(field, format!("must be a positive finite number, is {v}")))
        }
    }

    /// Exactly one of several alternative keys, converted to SI by its factor.
    fn one_of(
        &self,
        section: &str,
        options: &[(&str, Option<f64>, f64)],
        required: bool,
    ) -> Result<Option<f64>, PresetError> {
        let given: Vec<_> = options.iter().filter(|o| o.1.is_some()).collect();
        let names: Vec<String> = options
            .iter()
            .map(|o| format!("{section}.{}", o.0))
            .collect();
        match given.as_slice() {
            [] if required => Err(self.err(&names.join(" | "), "missing: give one of these")),
            [] => Ok(None),
            [(name, Some(v), factor)] => {
                Ok(Some(self.pos(&format!("{section}.{name}"), *v)? * factor))
            }
            _ => Err(self.err(&names.join(" | "), "given more than once: keep one")),
        }
    }
}

/// The text of a model file (`what`: "preset", "model") and its name for errors.
pub(crate) fn read_model_file(path: &Path, what: &str) -> Result<(String, String), PresetError> {
    let origin = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| PresetError {
        file: origin.clone(),
        field: String::new(),
        reason: format!("cannot read the {what}: {e}"),
    })?;
    Ok((text, origin))
}

impl Speaker {
    /// Loads a preset file. Errors name the file, the field and the reason.
    pub fn from_preset_file(path: &Path) -> Result<Speaker, PresetError> {
        Ok(Speaker::from_preset_file_with_strengths(path)?.0)
    }

    /// Parses preset text; `origin` names it in errors.
    pub fn from_preset_str(text: &str, origin: &str) -> Result<Speaker, PresetError> {
        Ok(Speaker::from_preset_str_with_strengths(text, origin)?.0)
    }

    /// Loads a preset file with the strengths it states: every effect on except those in
    /// its `effects_off` list.
    pub fn from_preset_file_with_strengths(
        path: &Path,
    ) -> Result<(Speaker, Strengths), PresetError> {
        let (text, origin) = read_model_file(path, "preset")?;
        Speaker::from_preset_str_with_strengths(&text, &origin)
    }

    /// Parses preset text and its strengths (see [`Speaker::from_preset_file_with_strengths`]).
    pub fn from_preset_str_with_strengths(
        text: &str,
        origin: &str,
    ) -> Result<(Speaker, Strengths), PresetError> {
        let ctx = Ctx { file: origin };
        let file: PresetFile = toml::from_str(text).map_err(|e| {
            let msg = e.message().to_string();
            let field = msg
                .split('`')
                .nth(1)
                .filter(|_| msg.contains("field"))
                .unwrap_or("")
                .to_string();
            let at = e
                .span()
                .map(|s| {
                    let line = text[..s.start.min(text.len())].lines().count().max(1);
                    format!(" (line {line})")
                })
                .unwrap_or_default();
            ctx.err(&field, format!("{msg}{at}"))
        })?;
        let mut st = Strengths::all();
        for (k, key) in file.effects_off.iter().enumerate() {
            let e = Effect::from_key(key).ok_or_else(|| {
                ctx.err(
                    &format!("effects_off[{k}]"),
                    format!("`{key}` is not an effect key"),
                )
            })?;
            st.set(e, 0.0);
        }
        Ok((build(&ctx, file)?, st))
    }
}

fn build(ctx: &Ctx, f: PresetFile) -> Result<Speaker, PresetError> {
    let d = &f.driver;
    let re_ohm = ctx.pos(
        "driver.re_ohm",
        d.re_ohm
            .ok_or_else(|| ctx.err("driver.re_ohm", "missing"))?,
    )?;
    let mms_kg = ctx
        .one_of(
            "driver",
            &[("mms_g", d.mms_g, 1e-3), ("mms_kg", d.mms_kg, 1.0)],
            true,
        )?
        .unwrap();
    let sd_m2 = ctx
        .one_of(
            "driver",
            &[("sd_cm2", d.sd_cm2, 1e-4), ("sd_m2", d.sd_m2, 1.0)],
            true,
        )?
        .unwrap();
    let bl0 = ctx.one_of("driver", &[("bl_n_per_a", d.bl_n_per_a, 1.0)], false)?;
    let cms0 = ctx.one_of(
        "driver",
        &[
            ("cms_mm_per_n", d.cms_mm_per_n, 1e-3),
            ("cms_m_per_n", d.cms_m_per_n, 1.0),
        ],
        false,
    )?;
    let kms_direct = ctx.one_of(
        "driver",
        &[
            ("kms_n_per_mm", d.kms_n_per_mm, 1e3),
            ("kms_n_per_m", d.kms_n_per_m, 1.0),
        ],
        false,
    )?;
    let kms0 = match (cms0, kms_direct) {
        (Some(_), Some(_)) => {
            return Err(ctx.err(
                "driver.cms_* | driver.kms_*",
                "give compliance or stiffness, not both",
            ))
        }
        (Some(c), None) => Some(1.0 / c),
        (None, k) => k,
    };
    let le0 = ctx.one_of(
        "driver",
        &[("le_mh", d.le_mh, 1e-3), ("le_h", d.le_h, 1.0)],
        false,
    )?;
    let l20 = match (d.l2_mh, d.l2_h) {
        (None, None) => None,
        (Some(0.0), None) | (None, Some(0.0)) => Some(0.0),
        _ => ctx.one_of(
            "driver",
            &[("l2_mh", d.l2_mh, 1e-3), ("l2_h", d.l2_h, 1.0)],
            false,
        )?,
    };
    let r20 = ctx.one_of("driver", &[("r2_ohm", d.r2_ohm, 1.0)], false)?;

    let bl =
        curve(ctx, "bl", f.bl.as_ref(), bl0, &[("N/A", 1.0), ("Tm", 1.0)])?.ok_or_else(|| {
            ctx.err(
                "driver.bl_n_per_a",
                "missing: give a rest value or a [bl] curve",
            )
        })?;
    let kms = match (&f.kms, &f.cms) {
        (Some(_), Some(_)) => {
            return Err(ctx.err("kms | cms", "give one suspension curve, not both"))
        }
        (_, Some(cspec)) => {
            let c = curve(
                ctx,
                "cms",
                Some(cspec),
                kms0.map(|k| 1.0 / k),
                &[("m/N", 1.0), ("mm/N", 1e-3), ("um/N", 1e-6)],
            )?
            .unwrap();
            compliance_to_stiffness(ctx, &c)?
        }
        (k, None) => curve(ctx, "kms", k.as_ref(), kms0, &[("N/m", 1.0), ("N/mm", 1e3)])?
            .ok_or_else(|| {
                ctx.err(
                    "driver.cms_mm_per_n",
                    "missing: give Cms/Kms or a [kms] curve",
                )
            })?,
    };
    let henry = [("H", 1.0), ("mH", 1e-3), ("uH", 1e-6)];
    let le = curve(ctx, "le", f.le.as_ref(), le0, &henry)?.ok_or_else(|| {
        ctx.err(
            "driver.le_mh",
            "missing: give a rest value or an [le] curve",
        )
    })?;
    let l2 = curve(ctx, "l2", f.l2.as_ref(), l20, &henry)?.unwrap_or_else(|| Curve::constant(0.0));
    let r2 = curve(ctx, "r2", f.r2.as_ref(), r20, &[("Ohm", 1.0), ("ohm", 1.0)])?
        .unwrap_or_else(|| Curve::constant(0.0));
    if l2.rest() > 0.0 && r2.rest() <= 0.0 {
        return Err(ctx.err("driver.r2_ohm", "L2 is given, so R2 must be given too"));
    }
    let bf = curve(
        ctx,
        "bf",
        f.bf.as_ref(),
        None,
        &[("N/A^2", 1.0), ("N/A2", 1.0)],
    )?
    .unwrap_or_else(|| Curve::constant(0.0));
    let le_i = match &f.le_current {
        None => Curve::constant(1.0),
        Some(spec) => current_curve(ctx, spec, le.rest(), &henry)?,
    };

    let rms_kg_per_s = match (d.rms_kg_per_s, d.qms) {
        (Some(_), Some(_)) => return Err(ctx.err("driver.rms_kg_per_s | driver.qms", "give one")),
        (Some(r), None) => {
            if r.is_finite() && r >= 0.0 {
                r
            } else {
                return Err(ctx.err("driver.rms_kg_per_s", format!("must be ≥ 0, is {r}")));
            }
        }
        (None, Some(q)) => {
            let q = ctx.pos("driver.qms", q)?;
            (kms.rest() * mms_kg).sqrt() / q
        }
        (None, None) => return Err(ctx.err("driver.rms_kg_per_s | driver.qms", "missing")),
    };

    let t = &f.thermal;
    let thermal = Thermal {
        r_tv_k_per_w: ctx.pos("thermal.r_tv_k_per_w", t.r_tv_k_per_w)?,
        c_tv_j_per_k: ctx.pos("thermal.c_tv_j_per_k", t.c_tv_j_per_k)?,
        r_tm_k_per_w: ctx.pos("thermal.r_tm_k_per_w", t.r_tm_k_per_w)?,
        c_tm_j_per_k: ctx.pos("thermal.c_tm_j_per_k", t.c_tm_j_per_k)?,
        alpha_per_k: t.alpha_per_k.unwrap_or(ALPHA_COPPER_PER_K),
    };

    let fs_hz = (kms.rest() / mms_kg).sqrt() / (2.0 * std::f64::consts::PI);
    let creep = f
        .creep
        .as_ref()
        .map(|c| creep_from(ctx, c, kms.rest(), fs_hz))
        .transpose()?;
    let enclosure = match &f.enclosure {
        None => Enclosure::InfiniteBaffle,
        Some(e) => enclosure_from(ctx, e)?,
    };
    let mic_distance_m = f
        .radiation
        .as_ref()
        .and_then(|r| r.mic_distance_m)
        .map(|v| ctx.pos("radiation.mic_distance_m", v))
        .transpose()?
        .unwrap_or(1.0);

    let mut spk = Speaker {
        name: f.name.clone(),
        re_ohm,
        mms_kg,
        rms_kg_per_s,
        sd_m2,
        bl: bl.positive(),
        kms: kms.positive(),
        le: le.positive(),
        l2: l2.positive(),
        r2: r2.positive(),
        bf,
        le_i,
        thermal,
        creep,
        enclosure,
        mic_distance_m,
        ambient_c: d.ambient_c.unwrap_or(20.0),
        coil_shift_m: 0.0,
        xmax_m: d.xmax_mm.map(|v| v * 1e-3),
    };
    if let Some(design) = &f.design {
        apply_design(ctx, &mut spk, design)?;
    }
    spk.validate()
        .map_err(|inv| ctx.err(&preset_key(&f, &inv.field), inv.reason))?;
    Ok(spk)
}

/// The preset key behind a [`Speaker::validate`] field (`mms` → `driver.mms_g` when the
/// preset gave `mms_g`), so that an error names what the user wrote.
fn preset_key(f: &PresetFile, field: &str) -> String {
    let d = &f.driver;
    let first = |options: &[(&str, bool)]| {
        options
            .iter()
            .find(|o| o.1)
            .or(options.first())
            .map_or(field.to_string(), |o| o.0.to_string())
    };
    // A curve: its section(s) and its [driver] rest-value keys. A curve's shape (`kms`) is
    // named by the section first, its rest value (`kms(0)`) by the [driver] key first (a
    // relative curve takes it from there).
    let (sections, rest_keys) = match field.trim_end_matches("(0)") {
        "bl" => (
            vec![("bl", f.bl.is_some())],
            vec![("driver.bl_n_per_a", d.bl_n_per_a.is_some())],
        ),
        "kms" => (
            vec![("kms", f.kms.is_some()), ("cms", f.cms.is_some())],
            vec![
                ("driver.cms_mm_per_n", d.cms_mm_per_n.is_some()),
                ("driver.cms_m_per_n", d.cms_m_per_n.is_some()),
                ("driver.kms_n_per_mm", d.kms_n_per_mm.is_some()),
                ("driver.kms_n_per_m", d.kms_n_per_m.is_some()),
            ],
        ),
        "le" => (
            vec![("le", f.le.is_some())],
            vec![
                ("driver.le_mh", d.le_mh.is_some()),
                ("driver.le_h", d.le_h.is_some()),
            ],
        ),
        _ => (vec![], vec![]),
    };
    if !sections.is_empty() {
        return if field.ends_with("(0)") {
            first(&[rest_keys, sections].concat())
        } else {
            first(&[sections, rest_keys].concat())
        };
    }
    match field {
        "re" => "driver.re_ohm".into(),
        "mms" => first(&[
            ("driver.mms_g", d.mms_g.is_some()),
            ("driver.mms_kg", d.mms_kg.is_some()),
        ]),
        "rms" => first(&[
            ("driver.rms_kg_per_s", d.rms_kg_per_s.is_some()),
            ("driver.qms", d.qms.is_some()),
        ]),
        "sd" => first(&[
            ("driver.sd_cm2", d.sd_cm2.is_some()),
            ("driver.sd_m2", d.sd_m2.is_some()),
        ]),
        "thermal.r_tv" => "thermal.r_tv_k_per_w".into(),
        "thermal.c_tv" => "thermal.c_tv_j_per_k".into(),
        "thermal.r_tm" => "thermal.r_tm_k_per_w".into(),
        "thermal.c_tm" => "thermal.c_tm_j_per_k".into(),
        "thermal.alpha" => "thermal.alpha_per_k".into(),
        "mic_distance_m" => "radiation.mic_distance_m".into(),
        "ambient_c" => "driver.ambient_c".into(),
        "xmax" => "driver.xmax_mm".into(),
        other => other.to_string(),
    }
}

fn apply_design(ctx: &Ctx, spk: &mut Speaker, d: &DesignSection) -> Result<(), PresetError> {
    if let Some(mm) = d.coil_shift_mm {
        if !mm.is_finite() {
            return Err(ctx.err("design.coil_shift_mm", "must be finite"));
        }
        spk.coil_shift_m = mm * 1e-3;
    }
    if d.symmetrize_kms == Some(true) {
        spk.kms = spk.kms.even_part();
    }
    for (field, k, target) in [
        ("design.scale_bl", d.scale_bl, &mut spk.bl),
        ("design.scale_kms", d.scale_kms, &mut spk.kms),
        ("design.scale_le", d.scale_le, &mut spk.le),
    ] {
        if let Some(k) = k {
            *target = target.scaled(ctx.pos(field, k)?);
        }
    }
    Ok(())
}

/// Builds a curve from its spec (or a constant from the rest value when the spec is absent).
fn curve(
    ctx: &Ctx,
    name: &str,
    spec: Option<&CurveSpec>,
    rest_si: Option<f64>,
    units: &[(&str, f64)],
) -> Result<Option<Curve>, PresetError> {
    let Some(spec) = spec else {
        return Ok(rest_si.map(Curve::constant));
    };
    let field = |k: &str| format!("{name}.{k}");
    let relative = spec.relative.unwrap_or(false);
    let value_factor = if relative {
        match spec.unit.as_deref() {
            None | Some("1") => {}
            Some(u) => {
                return Err(ctx.err(
                    &field("unit"),
                    format!("a relative curve has unit 1, not `{u}`"),
                ))
            }
        }
        rest_si.ok_or_else(|| {
            ctx.err(
                &field("relative"),
                "a relative curve needs the rest value in [driver]",
            )
        })?
    } else {
        let unit = spec
            .unit
            .as_deref()
            .ok_or_else(|| ctx.err(&field("unit"), "missing: say the unit of the values"))?;
        units
            .iter()
            .find(|(u, _)| u.eq_ignore_ascii_case(unit))
            .map(|(_, k)| *k)
            .ok_or_else(|| {
                let known: Vec<&str> = units.iter().map(|u| u.0).collect();
                ctx.err(
                    &field("unit"),
                    format!("unknown unit `{unit}` (use {})", known.join(", ")),
                )
            })?
    };
    let x_factor: f64 = match spec.x_unit.as_deref().unwrap_or("mm") {
        "mm" => 1e-3,
        "m" => 1.0,
        other => {
            return Err(ctx.err(
                &field("x_unit"),
                format!("unknown unit `{other}` (use mm or m)"),
            ))
        }
    };
    let c = match (&spec.poly, &spec.x, &spec.values) {
        (Some(poly), None, None) => {
            if poly.is_empty() || poly.iter().any(|v| !v.is_finite()) {
                return Err(ctx.err(&field("poly"), "needs at least one finite coefficient"));
            }
            let range = spec.range.as_ref().ok_or_else(|| {
                ctx.err(
                    &field("range"),
                    "a polynomial needs the range [lo, hi] where it holds",
                )
            })?;
            if range.len() != 2 || range[0] >= range[1] || range.iter().any(|v| !v.is_finite()) {
                return Err(ctx.err(&field("range"), "must be [lo, hi] with lo < hi"));
            }
            // value = Σ c_k (x/x_factor)^k · value_factor, x in m.
            let coeffs: Vec<f64> = poly
                .iter()
                .enumerate()
                .map(|(k, c)| c * value_factor / x_factor.powi(k as i32))
                .collect();
            if let Some(k) = coeffs.iter().position(|c| !c.is_finite()) {
                return Err(ctx.err(
                    &field("poly"),
                    format!(
                        "coefficient {k} ({:e}) overflows when converted to SI units",
                        poly[k]
                    ),
                ));
            }
            Curve::polynomial(coeffs, (range[0] * x_factor, range[1] * x_factor))
        }
        (None, Some(xs), Some(vs)) => {
            if spec.range.is_some() {
                return Err(ctx.err(
                    &field("range"),
                    "a table's range is its x values: remove `range`",
                ));
            }
            Curve::check_table(xs, vs).map_err(|r| ctx.err(&field("x"), r.to_string()))?;
            if let Some(k) = vs.iter().position(|v| !(v * value_factor).is_finite()) {
                return Err(ctx.err(
                    &field("values"),
                    format!(
                        "value {k} ({:e}) overflows when converted to SI units",
                        vs[k]
                    ),
                ));
            }
            Curve::table(
                xs.iter().map(|x| x * x_factor).collect(),
                vs.iter().map(|v| v * value_factor).collect(),
            )
        }
        _ => {
            return Err(ctx.err(
                name,
                "give either `poly` (+ `range`) or a table `x` + `values`",
            ))
        }
    };
    if relative {
        let at_zero = c.rest() / value_factor;
        let is_one = (at_zero - 1.0).abs() <= 0.02;
        if !is_one {
            return Err(ctx.err(
                name,
                format!(
                    "a relative curve is P(x)/P(0), so it must be 1 at x = 0 (within 2 %); \
                     this one is {at_zero:.5} there, which would make the rest value \
                     {:.5e} instead of the [driver] value {value_factor:.5e} (SI)",
                    at_zero * value_factor
                ),
            ));
        }
    } else if let Some(rest) = rest_si {
        let r = c.rest();
        if (r - rest).abs() > 0.02 * rest.abs() {
            return Err(ctx.err(
                name,
                format!(
                    "curve gives {r:.5e} at x = 0 but [driver] says {rest:.5e} (SI): they must agree within 2 %"
                ),
            ));
        }
    }
    Ok(Some(c))
}

/// g(i) = L(i)/L(0) from a `[le_current]` table; absolute values are divided by the table's
/// own value at 0 A (so g(0) = 1 exactly).
fn current_curve(
    ctx: &Ctx,
    spec: &CurrentCurveSpec,
    _le0: f64,
    units: &[(&str, f64)],
) -> Result<Curve, PresetError> {
    Curve::check_table(&spec.i_a, &spec.values)
        .map_err(|r| ctx.err("le_current.i_a", r.to_string()))?;
    if spec.i_a[0] > 0.0 || *spec.i_a.last().unwrap() <= 0.0 {
        return Err(ctx.err("le_current.i_a", "the currents must span 0 A"));
    }
    if spec.relative.unwrap_or(spec.unit.is_none()) {
        if spec.unit.is_some() {
            return Err(ctx.err("le_current.unit", "a relative curve has no unit"));
        }
    } else {
        let unit = spec.unit.as_deref().unwrap_or("");
        if !units.iter().any(|(u, _)| u.eq_ignore_ascii_case(unit)) {
            return Err(ctx.err(
                "le_current.unit",
                format!("unknown unit `{unit}` (use H, mH, uH)"),
            ));
        }
    }
    let raw = Curve::table(spec.i_a.clone(), spec.values.clone());
    let at0 = raw.value(0.0);
    if !(at0.is_finite() && at0 > 0.0) {
        return Err(ctx.err("le_current.values", "L(0 A) must be above zero"));
    }
    let is_one = (at0 - 1.0).abs() <= 0.02;
    if spec.unit.is_none() && !is_one {
        return Err(ctx.err(
            "le_current.values",
            format!(
                "a relative curve is L(i)/L(0), so it must be 1 at 0 A (within 2 %); this one \
                 is {at0:.5} there"
            ),
        ));
    }
    Ok(Curve::table(
        spec.i_a.clone(),
        spec.values.iter().map(|v| v / at0).collect(),
    ))
}

/// Kms(x) = 1/Cms(x), sampled on a fine table over the compliance curve's range.
fn compliance_to_stiffness(ctx: &Ctx, c: &Curve) -> Result<Curve, PresetError> {
    let (lo, hi) = c.range_m();
    if !lo.is_finite() {
        return Ok(Curve::constant(1.0 / c.rest()));
    }
    let n = 401;
    let xs: Vec<f64> = (0..n)
        .map(|k| lo + (hi - lo) * k as f64 / (n - 1) as f64)
        .collect();
    let mut ks = Vec::with_capacity(n);
    for &x in &xs {
        let cv = c.value(x);
        if cv.is_nan() || cv <= 0.0 {
            return Err(ctx.err(
                "cms",
                format!(
                    "compliance must stay above zero, is {cv} at {:.2} mm",
                    x * 1e3
                ),
            ));
        }
        ks.push(1.0 / cv);
    }
    Ok(Curve::table(xs, ks))
}

fn creep_from(ctx: &Ctx, c: &CreepSection, kms0: f64, fs_hz: f64) -> Result<Creep, PresetError> {
    let form = match c.form.as_deref() {
        None | Some("series_kelvin_voigt") => CreepForm::SeriesKelvinVoigt,
        Some("parallel_maxwell") => CreepForm::ParallelMaxwell,
        Some(other) => {
            return Err(ctx.err(
                "creep.form",
                format!("`{other}` is not `series_kelvin_voigt` or `parallel_maxwell`"),
            ))
        }
    };
    let element = |e: &CreepElementSpec, field: &str| -> Result<CreepElement, PresetError> {
        let tau = ctx.pos(&format!("{field}.time_constant_s"), e.time_constant_s)?;
        let k =
            match (form, e.compliance_ratio, e.k_n_per_m) {
                (CreepForm::SeriesKelvinVoigt, Some(ratio), None) => {
                    kms0 / ctx.pos(&format!("{field}.compliance_ratio"), ratio)?
                }
                (CreepForm::ParallelMaxwell, None, Some(k)) => {
                    ctx.pos(&format!("{field}.k_n_per_m"), k)?
                }
                (CreepForm::SeriesKelvinVoigt, ..) => return Err(ctx.err(
                    field,
                    "a series Kelvin–Voigt element needs `compliance_ratio` (and no `k_n_per_m`)",
                )),
                (CreepForm::ParallelMaxwell, ..) => {
                    return Err(ctx.err(
                        field,
                        "a parallel Maxwell branch needs `k_n_per_m` (and no `compliance_ratio`)",
                    ))
                }
            };
        Ok(CreepElement {
            k_n_per_m: k,
            r_kg_per_s: k * tau,
        })
    };
    let elements = match (c.lambda, &c.elements) {
        (Some(lambda), None) => {
            if form != CreepForm::SeriesKelvinVoigt {
                return Err(ctx.err(
                    "creep.lambda",
                    "`lambda` builds series Kelvin–Voigt elements; give `elements` for `parallel_maxwell`",
                ));
            }
            // One element per decade below fs, corner frequencies fs/√10, fs/10^1.5, fs/10^2.5,
            // each adding λ·Cms(0): the compliance then rises by about λ·Cms(0) per decade
            // towards low frequencies, Knudsen & Jensen's law (JAES 1993), over three decades.
            let lambda = ctx.pos("creep.lambda", lambda)?;
            (0..3)
                .map(|k| {
                    let f_corner = fs_hz / 10f64.powf(k as f64 + 0.5);
                    element(
                        &CreepElementSpec {
                            compliance_ratio: Some(lambda),
                            k_n_per_m: None,
                            time_constant_s: 1.0 / (2.0 * std::f64::consts::PI * f_corner),
                        },
                        "creep",
                    )
                })
                .collect::<Result<Vec<_>, _>>()?
        }
        (None, Some(list)) => list
            .iter()
            .enumerate()
            .map(|(k, e)| element(e, &format!("creep.elements[{k}]")))
            .collect::<Result<Vec<_>, _>>()?,
        _ => return Err(ctx.err("creep", "give either `lambda` or `elements`")),
    };
    Ok(Creep { form, elements })
}

fn enclosure_from(ctx: &Ctx, e: &EnclosureSection) -> Result<Enclosure, PresetError> {
    let litres = |field: &str, v: Option<f64>| -> Result<f64, PresetError> {
        let v = v.ok_or_else(|| ctx.err(&format!("enclosure.{field}"), "missing"))?;
        Ok(ctx.pos(&format!("enclosure.{field}"), v)? * 1e-3)
    };
    let chamber = |volume_m3: f64| -> Result<Chamber, PresetError> {
        Ok(Chamber {
            volume_m3,
            leak_r_al: e
                .leak_r_al_pa_s_per_m3
                .map(|r| ctx.pos("enclosure.leak_r_al_pa_s_per_m3", r))
                .transpose()?,
            absorption_r_ab: e.absorption_r_ab_pa_s_per_m3.unwrap_or(0.0),
        })
    };
    let port = |c: &Chamber| -> Result<Port, PresetError> {
        match (e.tuning_hz, e.port_mass_kg_per_m4) {
            (Some(f), None) => Ok(Port::tuned(
                c,
                ctx.pos("enclosure.tuning_hz", f)?,
                ctx.pos("enclosure.port_q", e.port_q.unwrap_or(50.0))?,
            )),
            (None, Some(m)) => Ok(Port {
                mass_kg_per_m4: ctx.pos("enclosure.port_mass_kg_per_m4", m)?,
                resistance_r_ap: e.port_resistance_pa_s_per_m3.unwrap_or(0.0),
            }),
            _ => Err(ctx.err(
                "enclosure.tuning_hz | enclosure.port_mass_kg_per_m4",
                "a port needs exactly one of these",
            )),
        }
    };
    match e.kind.as_str() {
        "infinite_baffle" => Ok(Enclosure::InfiniteBaffle),
        "sealed" => Ok(Enclosure::Sealed(chamber(litres("volume_l", e.volume_l)?)?)),
        "vented" => {
            let c = chamber(litres("volume_l", e.volume_l)?)?;
            let p = port(&c)?;
            Ok(Enclosure::Vented(c, p))
        }
        "bandpass" => {
            let front = chamber(litres("front_volume_l", e.front_volume_l)?)?;
            let rear = chamber(litres("rear_volume_l", e.rear_volume_l)?)?;
            let p = port(&front)?;
            Ok(Enclosure::Bandpass {
                rear,
                front,
                port: p,
            })
        }
        other => Err(ctx.err(
            "enclosure.type",
            format!("unknown `{other}` (use infinite_baffle, sealed, vented, bandpass)"),
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MINIMAL: &str = r#"
name = "t"
[driver]
re_ohm = 6.0
mms_g = 10.0
qms = 5.0
sd_cm2 = 100
bl_n_per_a = 5.0
cms_mm_per_n = 1.0
le_mh = 0.5
[thermal]
r_tv_k_per_w = 3.0
c_tv_j_per_k = 5.0
r_tm_k_per_w = 1.0
c_tm_j_per_k = 200.0
"#;

    #[test]
    fn minimal_preset_converts_units_once() {
        let s = Speaker::from_preset_str(MINIMAL, "mem").unwrap();
        assert!((s.mms_kg - 0.010).abs() < 1e-15);
        assert!((s.sd_m2 - 0.01).abs() < 1e-15);
        assert!((s.kms.rest() - 1000.0).abs() < 1e-9);
        assert!((s.le.rest() - 0.5e-3).abs() < 1e-15);
        // Qms = sqrt(K M)/Rms
        assert!(((1000.0f64 * 0.01).sqrt() / s.rms_kg_per_s - 5.0).abs() < 1e-12);
        assert!(!s.has_l2r2());
    }

    #[test]
    fn errors_name_file_and_field() {
        let typo = MINIMAL.replace("mms_g", "mss_g");
        let e = Speaker::from_preset_str(&typo, "typo.toml").unwrap_err();
        assert_eq!(e.file, "typo.toml");
        assert!(e.to_string().contains("mss_g"), "{e}");

        let neg = MINIMAL.replace("mms_g = 10.0", "mms_g = -10.0");
        let e = Speaker::from_preset_str(&neg, "neg.toml").unwrap_err();
        assert_eq!(e.field, "driver.mms_g");

        let kms_neg = format!(
            "{MINIMAL}\n[kms]\nunit = \"N/mm\"\npoly = [1.0, 0.0, -0.1]\nrange = [-5, 5]\n"
        );
        let e = Speaker::from_preset_str(&kms_neg, "k.toml").unwrap_err();
        assert_eq!(e.field, "kms", "{e}");
        assert!(e.reason.contains("above zero"), "{e}");
    }

    #[test]
    fn polynomial_in_mm_becomes_si() {
        let text = format!(
            "{MINIMAL}\n[bl]\nunit = \"N/A\"\nx_unit = \"mm\"\npoly = [5.0, 0.1, -0.02]\nrange = [-10, 10]\n"
        );
        let s = Speaker::from_preset_str(&text, "bl.toml").unwrap();
        // Bl(2 mm) = 5 + 0.2 - 0.08
        assert!((s.bl.value(0.002) - 5.12).abs() < 1e-12);
        assert_eq!(s.bl.range_m(), (-0.01, 0.01));
    }

    #[test]
    fn compliance_curve_becomes_secant_stiffness() {
        let text = format!(
            "{MINIMAL}\n[cms]\nrelative = true\nx = [-10, 0, 10]\nvalues = [0.5, 1.0, 0.8]\n"
        );
        let s = Speaker::from_preset_str(&text, "c.toml").unwrap();
        assert!((s.kms.value(-0.01) - 2000.0).abs() < 1e-6);
        assert!((s.kms.value(0.01) - 1250.0).abs() < 1e-6);
    }
}
