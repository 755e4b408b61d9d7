//! Driver, enclosure, thermal and radiation parameters in SI units, validated.
//!
//! Symbols follow the paper (Fig. 1, Fig. 2, Table 1) and model.md.

use super::curve::Curve;
use std::fmt;

/// Density of air (kg/m³), as in the reference renders (`../shared/data/reference/README.md`).
pub const AIR_DENSITY_KG_M3: f64 = 1.204;
/// Speed of sound (m/s), as in the reference renders.
pub const SPEED_OF_SOUND_M_S: f64 = 343.2;
/// Static air pressure (Pa) for the adiabatic law `p·V^γ = const`.
pub(crate) const STATIC_PRESSURE_PA: f64 = 101_325.0;
/// Adiabatic exponent of air.
pub(crate) const GAMMA_AIR: f64 = 1.4;
/// Temperature coefficient of copper resistance (1/K), model.md.
pub(crate) const ALPHA_COPPER_PER_K: f64 = 0.00393;

/// Largest microphone distance accepted (m): it sizes the engine's propagation-delay line
/// (`r/c` times the internal rate: at most 15 M samples, 120 MB, at 256 × 1 MHz).
pub const MAX_MIC_DISTANCE_M: f64 = 20.0;

/// The plausible range of each rest parameter that [`Speaker::validate`] enforces, SI:
/// `(field, lowest, highest, unit)`. Wide enough for everything from a micro speaker to a
/// 21-inch subwoofer; values outside (e.g. `mms_g = 1e-300`, `le_h = 1e-300`,
/// `alpha_per_k = 1e300`) are typing or unit errors that also make the model unintegrable.
pub(crate) const PLAUSIBLE_RANGES: [(&str, f64, f64, &str); 13] = [
    ("re", 1e-3, 1e4, "Ω"),
    ("mms", 1e-6, 100.0, "kg"),
    ("rms", 0.0, 1e5, "kg/s"),
    ("sd", 1e-6, 10.0, "m²"),
    ("bl(0)", 1e-3, 1e3, "N/A"),
    ("kms(0)", 1e-2, 1e9, "N/m"),
    ("le(0)", 1e-8, 10.0, "H"),
    ("thermal.r_tv", 1e-4, 1e4, "K/W"),
    ("thermal.c_tv", 1e-6, 1e7, "J/K"),
    ("thermal.r_tm", 1e-4, 1e4, "K/W"),
    ("thermal.c_tm", 1e-6, 1e7, "J/K"),
    ("thermal.alpha", 0.0, 0.1, "1/K"),
    ("mic_distance_m", 1e-3, MAX_MIC_DISTANCE_M, "m"),
];

/// Two-node thermal circuit of the paper's Fig. 2.
#[derive(Clone, Debug, PartialEq)]
pub struct Thermal {
    /// Coil → magnet thermal resistance R_TV (K/W).
    pub r_tv_k_per_w: f64,
    /// Coil thermal capacitance C_TV (J/K).
    pub c_tv_j_per_k: f64,
    /// Magnet → ambient thermal resistance R_TM (K/W).
    pub r_tm_k_per_w: f64,
    /// Magnet thermal capacitance C_TM (J/K).
    pub c_tm_j_per_k: f64,
    /// Temperature coefficient of the coil resistance α (1/K).
    pub alpha_per_k: f64,
}

/// One visco-elastic creep element: a spring `k_n_per_m` and a dashpot `r_kg_per_s`, joined
/// as [`CreepForm`] says (Kelvin–Voigt in series with the suspension, or Maxwell in parallel
/// with it).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CreepElement {
    /// Spring stiffness (N/m).
    pub k_n_per_m: f64,
    /// Dashpot resistance (N·s/m).
    pub r_kg_per_s: f64,
}

/// Maximum number of creep elements the engine integrates.
pub(crate) const MAX_CREEP_ELEMENTS: usize = 3;

/// How the creep elements connect to the suspension stiffness Kms(x). Both are linear
/// visco-elastic chains that can represent the same small-signal creep (a Prony series);
/// they differ in how the nonlinear Kms(x) acts on the creeping part.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum CreepForm {
    /// Kelvin–Voigt elements (spring ∥ dashpot) in series with the suspension:
    /// `F = Kms(x)·(x − Σx_c)`, `K_k·x_ck + R_k·dx_ck/dt = F`. At DC each adds the compliance
    /// `1/K_k`; above `K_k/(2πR_k)` it is locked.
    #[default]
    SeriesKelvinVoigt,
    /// Maxwell elements (spring in series with a dashpot) in parallel with Kms(x):
    /// `F = Kms(x)·x + Σ K_k·(x − x_ck)`, `R_k·dx_ck/dt = K_k·(x − x_ck)`. At DC they relax
    /// (stiffness Kms(x)); above `K_k/(2πR_k)` each adds the stiffness `K_k`. This is the
    /// generalised Maxwell form that the Knudsen–Jensen LOG law is usually fitted with (three
    /// branches a decade apart), and the form of the independent solver's hidden-creep case.
    ParallelMaxwell,
}

impl CreepForm {
    /// Key in presets: `series_kelvin_voigt` or `parallel_maxwell`.
    pub(crate) fn key(self) -> &'static str {
        match self {
            CreepForm::SeriesKelvinVoigt => "series_kelvin_voigt",
            CreepForm::ParallelMaxwell => "parallel_maxwell",
        }
    }
}

/// Suspension creep: up to [`MAX_CREEP_ELEMENTS`] visco-elastic elements.
#[derive(Clone, Debug, PartialEq)]
pub struct Creep {
    /// How the elements connect to Kms(x).
    pub form: CreepForm,
    /// The elements, each with its own time constant `R/K`.
    pub elements: Vec<CreepElement>,
}

/// An air chamber (box) with its losses.
#[derive(Clone, Debug, PartialEq)]
pub struct Chamber {
    /// Air volume V (m³).
    pub volume_m3: f64,
    /// Leakage resistance R_AL (Pa·s/m³), parallel to the compliance; `None` = airtight.
    pub leak_r_al: Option<f64>,
    /// Absorption resistance R_AB (Pa·s/m³), in series with the compliance; 0 = none.
    pub absorption_r_ab: f64,
}

impl Chamber {
    /// Acoustic compliance C_A = V/(ρc²) (m³/Pa).
    pub(crate) fn compliance_m3_per_pa(&self) -> f64 {
        self.volume_m3 / (AIR_DENSITY_KG_M3 * SPEED_OF_SOUND_M_S * SPEED_OF_SOUND_M_S)
    }
}

/// A port (vent): acoustic mass and resistance.
#[derive(Clone, Debug, PartialEq)]
pub struct Port {
    /// Acoustic mass M_AP including air load (kg/m⁴).
    pub mass_kg_per_m4: f64,
    /// Acoustic resistance R_AP (Pa·s/m³).
    pub resistance_r_ap: f64,
}

/// The acoustic load of the driver's rear (and, for band-pass, front).
#[derive(Clone, Debug, PartialEq)]
pub enum Enclosure {
    /// Infinite baffle: no box.
    InfiniteBaffle,
    /// Closed box behind the cone.
    Sealed(Chamber),
    /// Box behind the cone with a port; the port radiates with the cone.
    Vented(Chamber, Port),
    /// Fourth-order band-pass: sealed rear chamber behind the cone, vented front chamber in
    /// front of it; only the port radiates (paper eq. 5).
    Bandpass {
        /// Sealed chamber behind the cone (state p_rear).
        rear: Chamber,
        /// Vented chamber in front of the cone (state p_box).
        front: Chamber,
        /// Port of the front chamber.
        port: Port,
    },
}

impl Enclosure {
    /// Short key: `infinite_baffle`, `sealed`, `vented`, `bandpass`.
    pub(crate) fn key(&self) -> &'static str {
        match self {
            Enclosure::InfiniteBaffle => "infinite_baffle",
            Enclosure::Sealed(_) => "sealed",
            Enclosure::Vented(..) => "vented",
            Enclosure::Bandpass { .. } => "bandpass",
        }
    }

    /// Parses a compact description: `infinite_baffle`, `sealed 20L`, `vented 50L 35Hz`,
    /// `bandpass 10L 20L 60Hz` (rear volume, front volume, port tuning of the front chamber).
    /// Volumes in L (or `m3`), tuning in Hz; the port mass follows from the tuning:
    /// `M_AP = 1/((2π f_b)² C_AB)`; port losses from `Q_P = 50` unless given as `Qp=…`.
    pub fn parse(spec: &str) -> Result<Enclosure, EnclosureParseError> {
        let words: Vec<&str> = spec.split_whitespace().collect();
        let kind = words
            .first()
            .map(|w| w.to_ascii_lowercase())
            .unwrap_or_default();
        let mut volumes = Vec::new();
        let mut tuning = None;
        let mut qp = 50.0;
        for w in words.iter().skip(1) {
            let lw = w.to_ascii_lowercase();
            if let Some(v) = lw.strip_suffix('l') {
                volumes.push(parse_num(v, w)? * 1e-3);
            } else if let Some(v) = lw.strip_suffix("m3") {
                volumes.push(parse_num(v, w)?);
            } else if let Some(v) = lw.strip_suffix("hz") {
                tuning = Some(parse_num(v, w)?);
            } else if let Some(v) = lw.strip_prefix("qp=") {
                qp = parse_num(v, w)?;
            } else {
                return Err(EnclosureParseError::UnknownWord {
                    word: w.to_string(),
                    spec: spec.to_string(),
                });
            }
        }
        let chamber = |v: f64| Chamber {
            volume_m3: v,
            leak_r_al: None,
            absorption_r_ab: 0.0,
        };
        let need_tuning = || {
            tuning.ok_or_else(|| EnclosureParseError::NeedsTuning {
                spec: spec.to_string(),
            })
        };
        match (kind.as_str(), volumes.as_slice()) {
            ("infinite_baffle" | "baffle" | "ib", []) => Ok(Enclosure::InfiniteBaffle),
            ("sealed" | "closed", [v]) => Ok(Enclosure::Sealed(chamber(*v))),
            ("vented" | "ported" | "bassreflex", [v]) => {
                let c = chamber(*v);
                let port = Port::tuned(&c, need_tuning()?, qp);
                Ok(Enclosure::Vented(c, port))
            }
            ("bandpass", [vr, vf]) => {
                let front = chamber(*vf);
                let port = Port::tuned(&front, need_tuning()?, qp);
                Ok(Enclosure::Bandpass {
                    rear: chamber(*vr),
                    front,
                    port,
                })
            }
            _ => Err(EnclosureParseError::Unknown {
                spec: spec.to_string(),
            }),
        }
    }
}

/// Why [`Enclosure::parse`] refused a description; each variant quotes what it could not read.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum EnclosureParseError {
    /// A word that is neither a volume (`20L`, `0.02m3`), a tuning (`35Hz`) nor `Qp=…`.
    #[error("cannot read `{word}` in enclosure `{spec}`")]
    UnknownWord {
        /// The word as written.
        word: String,
        /// The whole description.
        spec: String,
    },
    /// A volume, tuning or `Qp` whose number is not positive and finite.
    #[error("`{word}` is not a positive number")]
    NotPositive {
        /// The word as written.
        word: String,
    },
    /// A vented or band-pass enclosure without its port tuning.
    #[error("enclosure `{spec}` needs a tuning in Hz")]
    NeedsTuning {
        /// The whole description.
        spec: String,
    },
    /// An unknown kind, or a kind with the wrong number of volumes.
    #[error(
        "cannot read enclosure `{spec}`: use `infinite_baffle`, `sealed 20L`, \
         `vented 50L 35Hz` or `bandpass 10L 20L 60Hz`"
    )]
    Unknown {
        /// The whole description.
        spec: String,
    },
}

fn parse_num(text: &str, word: &str) -> Result<f64, EnclosureParseError> {
    text.parse::<f64>()
        .ok()
        .filter(|v| v.is_finite() && *v > 0.0)
        .ok_or_else(|| EnclosureParseError::NotPositive {
            word: word.to_string(),
        })
}

impl Port {
    /// A port tuned with chamber `c` to `tuning_hz`, with quality factor `q_p` at the tuning:
    /// `M_AP = 1/(ω_b² C_AB)`, `R_AP = ω_b·M_AP/Q_P`.
    pub fn tuned(c: &Chamber, tuning_hz: f64, q_p: f64) -> Port {
        let w = 2.0 * std::f64::consts::PI * tuning_hz;
        let m = 1.0 / (w * w * c.compliance_m3_per_pa());
        Port {
            mass_kg_per_m4: m,
            resistance_r_ap: w * m / q_p,
        }
    }
}

/// A loudspeaker: the large-signal lumped model of the paper, SI units.
#[derive(Clone, Debug, PartialEq)]
pub struct Speaker {
    /// Display name.
    pub name: String,
    /// DC resistance of the voice coil at ambient temperature, Re(T_A) (Ω).
    pub re_ohm: f64,
    /// Moving mass including air load, Mms (kg).
    pub mms_kg: f64,
    /// Mechanical resistance of the suspension, Rms (N·s/m).
    pub rms_kg_per_s: f64,
    /// Effective radiating area, Sd (m²).
    pub sd_m2: f64,
    /// Force factor Bl(x) (N/A).
    pub bl: Curve,
    /// Suspension stiffness Kms(x) (N/m), secant: restoring force `Kms(x)·x`.
    pub kms: Curve,
    /// Voice-coil inductance Le(x) (H).
    pub le: Curve,
    /// Para-inductance L2(x) (H); a rest value of 0 means no L2R2 branch.
    pub l2: Curve,
    /// Eddy-current resistance R2(x) (Ω), parallel to L2.
    pub r2: Curve,
    /// Flux modulation bf(x) (N/A²): the force is `(Bl(x) + bf(x)·i)·i`.
    pub bf: Curve,
    /// Inductance versus current as a factor `g(i) = L(x=0, i)/L(x=0, 0)` over the current in
    /// A (the curve's "x" is the current), read as a secant inductance: flux linkage
    /// `ψ = Le(x)·g(i)·i`. Constant 1 = no current dependence. Outside its range g is held at
    /// the edge value (so the co-energy stays exact).
    pub le_i: Curve,
    /// Thermal circuit.
    pub thermal: Thermal,
    /// Suspension creep, if modelled.
    pub creep: Option<Creep>,
    /// Acoustic load.
    pub enclosure: Enclosure,
    /// Distance of the pressure observation point, on axis, half space (m).
    pub mic_distance_m: f64,
    /// Ambient temperature (°C); informational (Re is given at ambient).
    pub ambient_c: f64,
    /// Design change: coil rest position shift (m); `Bl(x)` is evaluated at `x + shift`
    /// (the paper's remedy for Driver A shifts the Bl(x) curve only, Fig. 20).
    pub coil_shift_m: f64,
    /// Xmax stated by the preset's source (m), if any.
    pub xmax_m: Option<f64>,
}

/// A validation failure: which field, and why.
#[derive(Clone, Debug, PartialEq)]
pub struct Invalid {
    /// The field, e.g. `kms` or `driver.mms_g`.
    pub field: String,
    /// Why it is unphysical.
    pub reason: String,
}

impl fmt::Display for Invalid {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.field, self.reason)
    }
}

impl Speaker {
    /// Display name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Whether the para-inductance branch L2 ∥ R2 exists.
    pub fn has_l2r2(&self) -> bool {
        self.l2.rest() > 0.0
    }

    /// Whether the model has what `effect` acts on, so that switching it on changes the
    /// simulation: a curve that varies (Bl, Kms, Le; L2 and R2 with the branch present; Le(i)),
    /// a flux-modulation curve not zero over its range, an inductance that varies with x
    /// (reluctance force), an enclosure (box compression), a creep branch, a temperature
    /// coefficient of Re (heating); Doppler always. The one answer for the fitter, the
    /// analysis's separation and the diagnosis's candidates.
    pub fn has_effect_data(&self, effect: super::Effect) -> bool {
        use super::Effect;
        match effect {
            Effect::Bl => !self.bl.is_constant(),
            Effect::Kms => !self.kms.is_constant(),
            Effect::Le => !self.le.is_constant(),
            Effect::L2 => self.has_l2r2() && !self.l2.is_constant(),
            Effect::R2 => self.has_l2r2() && !self.r2.is_constant(),
            Effect::FluxModulation => {
                let (lo, hi) = self.bf.min_max_in_range();
                lo != 0.0 || hi != 0.0
            }
            Effect::Reluctance => {
                !self.le.is_constant() || (self.has_l2r2() && !self.l2.is_constant())
            }
            Effect::BoxCompression => !matches!(self.enclosure, Enclosure::InfiniteBaffle),
            Effect::Doppler => true,
            Effect::Heating => self.thermal.alpha_per_k > 0.0,
            Effect::Creep => self.creep.as_ref().is_some_and(|c| !c.elements.is_empty()),
            Effect::LeCurrent => !self.le_i.is_constant(),
        }
    }

    /// Resonance frequency of the driver at rest in free air, `1/(2π√(Mms/Kms(0)))` (Hz).
    pub fn fs_hz(&self) -> f64 {
        (self.kms.rest() / self.mms_kg).sqrt() / (2.0 * std::f64::consts::PI)
    }

    /// Checks that the model is physical: finite, positive masses, compliances, resistances,
    /// and positive Bl(x), Kms(x), Le(x), L2(x), R2(x) over each curve's stated range; rest
    /// values within [`PLAUSIBLE_RANGES`]; ambient temperature finite and above absolute zero;
    /// a stated Xmax finite and positive.
    pub fn validate(&self) -> Result<(), Invalid> {
        self.validate_signs()?;
        self.validate_ranges()
    }

    /// The rest values within [`PLAUSIBLE_RANGES`], ambient temperature and Xmax.
    fn validate_ranges(&self) -> Result<(), Invalid> {
        let t = &self.thermal;
        let values = [
            self.re_ohm,
            self.mms_kg,
            self.rms_kg_per_s,
            self.sd_m2,
            self.bl.rest(),
            self.kms.rest(),
            self.le.rest(),
            t.r_tv_k_per_w,
            t.c_tv_j_per_k,
            t.r_tm_k_per_w,
            t.c_tm_j_per_k,
            t.alpha_per_k,
            self.mic_distance_m,
        ];
        for ((field, lo, hi, unit), v) in PLAUSIBLE_RANGES.iter().zip(values) {
            if !(v >= *lo && v <= *hi) {
                return Err(Invalid {
                    field: field.to_string(),
                    reason: format!(
                        "{v:e} {unit} is outside the plausible range {lo} … {hi} {unit} \
                         (a unit or typing error?)"
                    ),
                });
            }
        }
        if !(self.ambient_c.is_finite() && self.ambient_c > -273.15 && self.ambient_c < 1000.0) {
            return Err(Invalid {
                field: "ambient_c".into(),
                reason: format!(
                    "must be finite, above absolute zero (-273.15 °C) and below 1000 °C, is {}",
                    self.ambient_c
                ),
            });
        }
        if let Some(x) = self.xmax_m {
            if !(x.is_finite() && x > 0.0 && x <= 1.0) {
                return Err(Invalid {
                    field: "xmax".into(),
                    reason: format!("must be above 0 and at most 1000 mm, is {} mm", x * 1e3),
                });
            }
        }
        Ok(())
    }

    /// Signs and finiteness of every parameter and curve.
    fn validate_signs(&self) -> Result<(), Invalid> {
        let bad = |field: &str, reason: String| Invalid {
            field: field.to_string(),
            reason,
        };
        let positive = |field: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(bad(
                    field,
                    format!("must be a positive finite number, is {v}"),
                ))
            }
        };
        let non_negative = |field: &str, v: f64| {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(bad(
                    field,
                    format!("must be zero or positive and finite, is {v}"),
                ))
            }
        };
        positive("re", self.re_ohm)?;
        positive("mms", self.mms_kg)?;
        non_negative("rms", self.rms_kg_per_s)?;
        positive("sd", self.sd_m2)?;
        positive("mic_distance_m", self.mic_distance_m)?;
        if !self.coil_shift_m.is_finite() || self.coil_shift_m.abs() > 0.05 {
            return Err(bad(
                "coil_shift",
                format!(
                    "must be finite and within ±50 mm, is {} m",
                    self.coil_shift_m
                ),
            ));
        }
        for (field, curve, must_be_positive) in [
            ("bl", &self.bl, true),
            ("kms", &self.kms, true),
            ("le", &self.le, true),
            ("l2", &self.l2, false),
            ("r2", &self.r2, false),
        ] {
            let (lo, hi) = curve.min_max_in_range();
            if !lo.is_finite() || !hi.is_finite() {
                return Err(bad(
                    field,
                    "curve has non-finite values in its range".into(),
                ));
            }
            let ok = if must_be_positive {
                lo > 0.0
            } else {
                lo >= 0.0
            };
            if !ok {
                let (a, b) = curve.range_m();
                return Err(bad(
                    field,
                    format!(
                        "curve must stay {} over its range {:.2}…{:.2} mm, reaches {lo:.4e}",
                        if must_be_positive {
                            "above zero"
                        } else {
                            "non-negative"
                        },
                        a * 1e3,
                        b * 1e3
                    ),
                ));
            }
        }
        if self.has_l2r2() {
            let (lo, _) = self.l2.min_max_in_range();
            let (r_lo, _) = self.r2.min_max_in_range();
            if lo <= 0.0 || r_lo <= 0.0 {
                return Err(bad(
                    "l2/r2",
                    "with an L2 branch, L2(x) and R2(x) must stay above zero".into(),
                ));
            }
        }
        if !self.le_i.is_constant() || self.le_i.rest() != 1.0 {
            let (lo, hi) = self.le_i.range_m();
            if (self.le_i.rest() - 1.0).abs() > 1e-6 {
                return Err(bad(
                    "le_current",
                    format!("g(0) must be 1, is {}", self.le_i.rest()),
                ));
            }
            let n = 400;
            for k in 0..=n {
                let i = lo + (hi - lo) * k as f64 / n as f64;
                let (g, dg) = self.le_i.eval(i);
                if !(g.is_finite() && g > 0.0 && g + dg * i > 0.0) {
                    return Err(bad(
                        "le_current",
                        format!("L(i) and its incremental value dψ/di must stay above zero; fail at {i:.2} A"),
                    ));
                }
            }
        }
        let (bf_lo, bf_hi) = self.bf.min_max_in_range();
        if !bf_lo.is_finite() || !bf_hi.is_finite() {
            return Err(bad("bf", "curve has non-finite values".into()));
        }
        let t = &self.thermal;
        positive("thermal.r_tv", t.r_tv_k_per_w)?;
        positive("thermal.c_tv", t.c_tv_j_per_k)?;
        positive("thermal.r_tm", t.r_tm_k_per_w)?;
        positive("thermal.c_tm", t.c_tm_j_per_k)?;
        non_negative("thermal.alpha", t.alpha_per_k)?;
        if let Some(c) = &self.creep {
            if c.elements.len() > MAX_CREEP_ELEMENTS {
                return Err(bad(
                    "creep",
                    format!(
                        "at most {MAX_CREEP_ELEMENTS} elements, found {}",
                        c.elements.len()
                    ),
                ));
            }
            for e in &c.elements {
                positive("creep.k", e.k_n_per_m)?;
                positive("creep.r", e.r_kg_per_s)?;
            }
        }
        let chamber = |name: &str, c: &Chamber| -> Result<(), Invalid> {
            positive(&format!("enclosure.{name}.volume"), c.volume_m3)?;
            if let Some(r) = c.leak_r_al {
                positive(&format!("enclosure.{name}.leak_r_al"), r)?;
            }
            non_negative(
                &format!("enclosure.{name}.absorption_r_ab"),
                c.absorption_r_ab,
            )
        };
        let port = |p: &Port| -> Result<(), Invalid> {
            positive("enclosure.port.mass", p.mass_kg_per_m4)?;
            non_negative("enclosure.port.resistance", p.resistance_r_ap)
        };
        match &self.enclosure {
            Enclosure::InfiniteBaffle => {}
            Enclosure::Sealed(c) => chamber("box", c)?,
            Enclosure::Vented(c, p) => {
                chamber("box", c)?;
                port(p)?;
            }
            Enclosure::Bandpass {
                rear,
                front,
                port: p,
            } => {
                chamber("rear", rear)?;
                chamber("front", front)?;
                port(p)?;
            }
        }
        Ok(())
    }

    /// The widest displacement range (m) over which every x-dependent curve has data.
    pub fn curve_range_m(&self) -> (f64, f64) {
        let mut lo = f64::NEG_INFINITY;
        let mut hi = f64::INFINITY;
        for c in [&self.bl, &self.kms, &self.le, &self.l2, &self.r2, &self.bf] {
            if !c.is_constant() {
                let (a, b) = c.range_m();
                let shift = if std::ptr::eq(c, &self.bl) {
                    self.coil_shift_m
                } else {
                    0.0
                };
                lo = lo.max(a - shift);
                hi = hi.min(b - shift);
            }
        }
        (lo, hi)
    }
}
