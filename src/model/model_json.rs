//! The independent solver's model JSON (`reference-speaker-model/1`, schema in
//! `shared/data/reference/README.md` and `shared/data/hidden/README.md`) ⇄ [`Speaker`].
//!
//! SI throughout; every curve is a polynomial in x (m), ascending powers. A switched-off curve
//! is its value at rest (`poly[0]`, the schema's rule and model.md's "separated" effect), so it
//! is loaded as a constant; a switched-off law (Doppler, heating, box compression, reluctance,
//! creep) is a zero [`Strengths`] entry. `creep.branches` are Maxwell elements in parallel with
//! Kms(x) ([`CreepForm::ParallelMaxwell`]). Friction (`switches.friction`) is not part of the
//! model: a model that switches it on is refused.
//!
//! Range of the polynomials: the JSON states none (the solver evaluates them everywhere). The
//! field `x_range_m = [lo, hi]` is read when present; otherwise the widest symmetric range up
//! to ±20 mm over which Bl, Kms and Le stay above 5 % of their rest values (where the
//! polynomial is still physical); outside it the curves extrapolate as every curve does.

use super::curve::Curve;
use super::effects::{Effect, Strengths};
use super::preset::{Ctx, PresetError};
use super::speaker::{Chamber, Creep, CreepElement, CreepForm, Enclosure, Port, Speaker, Thermal};
use serde_json::Value;
use std::path::Path;

/// Largest default half range of the polynomials (m).
const MAX_HALF_RANGE_M: f64 = 0.020;

/// Lowest value of a positive curve relative to rest inside the default range.
const MIN_RELATIVE: f64 = 0.05;

/// The JSON readers of the preset loader's error context (its `err` names file and field).
impl Ctx<'_> {
    fn json_num(&self, v: &Value, field: &str) -> Result<f64, PresetError> {
        let x = v
            .as_f64()
            .ok_or_else(|| self.err(field, "missing or not a number"))?;
        if x.is_finite() {
            Ok(x)
        } else {
            Err(self.err(field, format!("must be finite, is {x}")))
        }
    }

    fn json_pos(&self, v: &Value, field: &str) -> Result<f64, PresetError> {
        let x = self.json_num(v, field)?;
        if x > 0.0 {
            Ok(x)
        } else {
            Err(self.err(field, format!("must be positive, is {x}")))
        }
    }

    fn json_poly(&self, m: &Value, key: &str) -> Result<Vec<f64>, PresetError> {
        let field = format!("{key}.poly");
        let list = m[key]["poly"]
            .as_array()
            .ok_or_else(|| self.err(&field, "missing or not a list"))?;
        if list.is_empty() {
            return Err(self.err(&field, "is empty"));
        }
        list.iter()
            .enumerate()
            .map(|(k, v)| self.json_num(v, &format!("{field}[{k}]")))
            .collect()
    }
}

fn horner(c: &[f64], x: f64) -> f64 {
    c.iter().rev().fold(0.0, |acc, v| acc * x + v)
}

/// The widest symmetric half range (m, ≤ [`MAX_HALF_RANGE_M`]) over which each polynomial
/// stays above [`MIN_RELATIVE`] of its rest value.
fn physical_half_range(polys: &[&[f64]]) -> f64 {
    let step = 1e-4;
    let mut h = step;
    while h <= MAX_HALF_RANGE_M + 1e-12 {
        let ok = polys.iter().all(|c| {
            let r = c[0];
            [h, -h].iter().all(|x| horner(c, *x) >= MIN_RELATIVE * r)
        });
        if !ok {
            return (h - step).max(step);
        }
        h += step;
    }
    MAX_HALF_RANGE_M
}

impl Speaker {
    /// Loads a model JSON file (`reference-speaker-model/1`) with its switches as strengths.
    /// Errors name the file, the field and the reason.
    pub fn from_model_json_file(path: &Path) -> Result<(Speaker, Strengths), PresetError> {
        let (text, origin) = super::preset::read_model_file(path, "model")?;
        Speaker::from_model_json_str(&text, &origin)
    }

    /// Parses model JSON text; `origin` names it in errors.
    pub(crate) fn from_model_json_str(
        text: &str,
        origin: &str,
    ) -> Result<(Speaker, Strengths), PresetError> {
        let ctx = Ctx { file: origin };
        let m: Value =
            serde_json::from_str(text).map_err(|e| ctx.err("", format!("not JSON: {e}")))?;
        // A model (the file may also be a `truth.json` holding one under `truth_model`).
        let m = if m.get("truth_model").is_some() {
            &m["truth_model"]
        } else {
            &m
        };
        let sw = &m["switches"];
        let on = |k: &str| sw[k].as_bool().unwrap_or(false);
        if on("friction") {
            return Err(ctx.err(
                "switches.friction",
                "suspension friction is not part of voicecoil's model (model.md's catalogue)",
            ));
        }
        if on("port_nonlinear") {
            return Err(ctx.err(
                "switches.port_nonlinear",
                "a nonlinear port is not part of voicecoil's model",
            ));
        }
        let mut polys = Vec::new();
        for (key, switch) in [
            ("Bl", "Bl_x"),
            ("Kms", "Kms_x"),
            ("Le", "Le_x"),
            ("L2", "L2_x"),
            ("R2", "R2_x"),
            ("bf", "bf"),
        ] {
            let mut c = ctx.json_poly(m, key)?;
            if !on(switch) {
                // Switched off: the rest value (bf: zero).
                c.truncate(1);
                if key == "bf" {
                    c[0] = 0.0;
                }
            }
            polys.push(c);
        }
        for (k, key) in ["Bl", "Kms", "Le"].iter().enumerate() {
            if polys[k][0] <= 0.0 {
                return Err(ctx.err(
                    &format!("{key}.poly[0]"),
                    format!("the rest value must be positive, is {}", polys[k][0]),
                ));
            }
        }
        let range = match m.get("x_range_m").and_then(Value::as_array) {
            Some(r) if r.len() == 2 => {
                let lo = ctx.json_num(&r[0], "x_range_m[0]")?;
                let hi = ctx.json_num(&r[1], "x_range_m[1]")?;
                if !(lo < 0.0 && hi > 0.0) {
                    return Err(ctx.err("x_range_m", "must be [lo < 0, hi > 0] in metres"));
                }
                (lo, hi)
            }
            Some(_) => return Err(ctx.err("x_range_m", "must be a list of two numbers")),
            None => {
                let h = physical_half_range(&[&polys[0], &polys[1], &polys[2]]);
                (-h, h)
            }
        };
        let curve = |c: &[f64], positive: bool| {
            let curve = if c.len() == 1 {
                Curve::constant(c[0])
            } else {
                Curve::polynomial(c.to_vec(), range)
            };
            if positive {
                curve.positive()
            } else {
                curve
            }
        };
        let thermal = match m.get("thermal").filter(|t| !t.is_null()) {
            Some(t) => Thermal {
                r_tv_k_per_w: ctx.json_pos(&t["R_TV"], "thermal.R_TV")?,
                c_tv_j_per_k: ctx.json_pos(&t["C_TV"], "thermal.C_TV")?,
                r_tm_k_per_w: ctx.json_pos(&t["R_TM"], "thermal.R_TM")?,
                c_tm_j_per_k: ctx.json_pos(&t["C_TM"], "thermal.C_TM")?,
                alpha_per_k: ctx.json_num(&t["alpha"], "thermal.alpha")?,
            },
            // No thermal model: a typical woofer's circuit (Driver A's of the reference set)
            // with heating off, so that `fit --add thermal` has a start.
            None => Thermal {
                r_tv_k_per_w: 2.153,
                c_tv_j_per_k: 11.53,
                r_tm_k_per_w: 0.62,
                c_tm_j_per_k: 150.0,
                alpha_per_k: 0.0,
            },
        };
        let creep = match m.get("creep").filter(|c| !c.is_null()) {
            Some(c) => {
                let list = c["branches"]
                    .as_array()
                    .ok_or_else(|| ctx.err("creep.branches", "missing or not a list"))?;
                let elements = list
                    .iter()
                    .enumerate()
                    .map(|(k, b)| {
                        Ok(CreepElement {
                            k_n_per_m: ctx.json_pos(&b["K"], &format!("creep.branches[{k}].K"))?,
                            r_kg_per_s: ctx.json_pos(&b["R"], &format!("creep.branches[{k}].R"))?,
                        })
                    })
                    .collect::<Result<Vec<_>, PresetError>>()?;
                if elements.len() > super::speaker::MAX_CREEP_ELEMENTS {
                    return Err(ctx.err(
                        "creep.branches",
                        format!(
                            "{} branches; the engine integrates at most {}",
                            elements.len(),
                            super::speaker::MAX_CREEP_ELEMENTS
                        ),
                    ));
                }
                Some(Creep {
                    form: CreepForm::ParallelMaxwell,
                    elements,
                })
            }
            None => None,
        };
        let e = &m["enclosure"];
        let enclosure = match e["type"].as_str() {
            Some("infinite_baffle") | None => Enclosure::InfiniteBaffle,
            Some(kind @ ("sealed" | "vented")) => {
                let chamber = Chamber {
                    volume_m3: ctx.json_pos(&e["V_AB"], "enclosure.V_AB")?,
                    leak_r_al: match e.get("R_AL").filter(|v| !v.is_null()) {
                        Some(v) => Some(ctx.json_pos(v, "enclosure.R_AL")?),
                        None => None,
                    },
                    absorption_r_ab: 0.0,
                };
                if kind == "sealed" {
                    Enclosure::Sealed(chamber)
                } else {
                    let port = Port {
                        mass_kg_per_m4: ctx.json_pos(&e["M_AP"], "enclosure.M_AP")?,
                        resistance_r_ap: ctx.json_num(&e["R_AP0"], "enclosure.R_AP0")?,
                    };
                    Enclosure::Vented(chamber, port)
                }
            }
            Some(other) => {
                return Err(ctx.err(
                    "enclosure.type",
                    format!("`{other}` is not one of infinite_baffle, sealed, vented"),
                ))
            }
        };
        let mic_distance_m = match m["radiation"].get("r") {
            Some(r) => ctx.json_pos(r, "radiation.r")?,
            None => 1.0,
        };
        let speaker = Speaker {
            name: m["driver"]
                .as_str()
                .map(|d| format!("driver {d} ({origin})"))
                .unwrap_or_else(|| origin.to_string()),
            re_ohm: ctx.json_pos(&m["Re0"], "Re0")?,
            mms_kg: ctx.json_pos(&m["Mms"], "Mms")?,
            rms_kg_per_s: ctx.json_pos(&m["Rms"], "Rms")?,
            sd_m2: ctx.json_pos(&m["Sd"], "Sd")?,
            bl: curve(&polys[0], true),
            kms: curve(&polys[1], true),
            le: curve(&polys[2], true),
            l2: curve(&polys[3], true),
            r2: curve(&polys[4], true),
            bf: curve(&polys[5], false),
            le_i: Curve::constant(1.0),
            thermal,
            creep,
            enclosure,
            mic_distance_m,
            ambient_c: 20.0,
            coil_shift_m: 0.0,
            xmax_m: None,
        };
        speaker
            .validate()
            .map_err(|e| ctx.err(&e.field, e.reason))?;
        let mut st = Strengths::all();
        for (key, effect) in [
            ("reluctance", Effect::Reluctance),
            ("creep", Effect::Creep),
            ("thermal", Effect::Heating),
            ("doppler", Effect::Doppler),
            ("box_adiabatic", Effect::BoxCompression),
        ] {
            if !on(key) {
                st.set(effect, 0.0);
            }
        }
        Ok((speaker, st))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn physical_range_stops_where_a_curve_falls_below_five_percent() {
        // 1 − (x/10 mm)²: 5 % of rest at |x| = 9.75 mm.
        let c = [1.0, 0.0, -1e4];
        let h = physical_half_range(&[&c]);
        assert!((h - 0.0097).abs() < 1.5e-4, "{h}");
    }

    #[test]
    fn switched_off_curves_are_their_rest_value_and_friction_is_refused() {
        let text = r#"{"Re0": 3.5, "Mms": 0.02, "Rms": 1.4, "Sd": 0.022,
            "Bl": {"poly": [7.0, 10.0, -1e5]}, "Kms": {"poly": [700.0, 0.0, 1e6]},
            "Le": {"poly": [5e-4, -0.02]}, "L2": {"poly": [3e-4]}, "R2": {"poly": [2.0]},
            "bf": {"poly": [-0.1, -30.0]}, "creep": null, "thermal": null,
            "enclosure": {"type": "infinite_baffle"}, "radiation": {"r": 1.0},
            "switches": {"Bl_x": true, "Kms_x": true, "Le_x": false, "bf": false,
                         "reluctance": true, "doppler": false}}"#;
        let (s, st) = Speaker::from_model_json_str(text, "m.json").unwrap();
        assert!(s.le.is_constant() && s.le.rest() == 5e-4);
        assert_eq!(s.bf.rest(), 0.0);
        assert!((s.bl.value(1e-3) - (7.0 + 0.01 - 0.1)).abs() < 1e-12);
        assert_eq!(st.get(Effect::Doppler), 0.0);
        assert_eq!(st.get(Effect::Heating), 0.0);
        assert_eq!(st.get(Effect::Reluctance), 1.0);
        let bad = text.replace(
            "\"doppler\": false",
            "\"doppler\": false, \"friction\": true",
        );
        let e = Speaker::from_model_json_str(&bad, "m.json").unwrap_err();
        assert_eq!(e.field, "switches.friction");
        let bad = text.replace("\"Mms\": 0.02", "\"Mms\": -0.02");
        assert_eq!(
            Speaker::from_model_json_str(&bad, "m.json")
                .unwrap_err()
                .field,
            "Mms"
        );
    }
}
