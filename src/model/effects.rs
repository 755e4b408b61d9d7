//! The catalogue of switchable effects (model.md, "Catalogue of switchable effects") and their
//! strengths.
//!
//! A nonlinear parameter switched off is replaced by its rest value `P(0)` (the paper's way of
//! separating nonlinearities); a strength `s ∈ [0, 1]` blends `P_s(x) = P(0) + s·(P(x) − P(0))`,
//! so a real-time host can crossfade an effect without a click.

use std::fmt;

/// What an effect acts on: the data a model must have for it to change the simulation
/// ([`crate::model::Speaker::has_effect_data`] answers per model).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Owns {
    /// A curve over displacement (its preset section and model.json key).
    Curve(&'static str),
    /// A curve over current (its preset section).
    CurrentCurve(&'static str),
    /// The slopes of other curves (no data of its own).
    SlopesOf(&'static [&'static str]),
    /// The enclosure's air (a box, not an infinite baffle).
    Enclosure,
    /// The radiation path (every model has it).
    Radiation,
    /// The thermal circuit's temperature coefficient of Re.
    Thermal,
    /// Extra state variables: the creep elements.
    CreepElements,
}

/// Everything the layers read about one effect, from the one table in this file
/// ([`Effect::info`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct EffectInfo {
    /// Short key used on the command line, in files and in the plugin's parameter id
    /// (`s_` + key, frozen).
    pub key: &'static str,
    /// Label for plots and reports.
    pub label: &'static str,
    /// Other spellings [`Effect::from_key`] accepts.
    pub aliases: &'static [&'static str],
    /// The key that toggles it in `voicecoil play`.
    pub live_key: char,
    /// What it acts on.
    pub owns: Owns,
}

/// The catalogue: one line per effect generates the enum, [`Effect::ALL`],
/// [`EFFECT_COUNT`] and the table [`Effect::info`] reads. Adding an effect starts here
/// (docs/adding-an-effect.md lists the rest; `tests/effect_registry.rs` fails while a
/// layer does not know it).
macro_rules! catalogue {
    ($( $(#[$doc:meta])* $name:ident => $key:literal, $label:literal, [$($alias:literal),*],
        $live:literal, $owns:expr; )*) => {
        /// One switchable physical effect.
        #[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
        pub enum Effect {
            $( $(#[$doc])* $name, )*
        }

        /// Number of effects in the catalogue.
        pub const EFFECT_COUNT: usize = [$($key),*].len();

        impl Effect {
            /// Every effect, in catalogue order.
            pub const ALL: [Effect; EFFECT_COUNT] = [$(Effect::$name),*];

            const INFO: [EffectInfo; EFFECT_COUNT] = [$(EffectInfo {
                key: $key,
                label: $label,
                aliases: &[$($alias),*],
                live_key: $live,
                owns: $owns,
            }),*];
        }
    };
}

catalogue! {
    /// Force factor `Bl(x)`.
    Bl => "bl", "Bl(x)", [], '1', Owns::Curve("bl");
    /// Suspension stiffness `Kms(x)`.
    Kms => "kms", "Kms(x)", ["cms"], '2', Owns::Curve("kms");
    /// Voice-coil inductance `Le(x)`.
    Le => "le", "Le(x)", [], '3', Owns::Curve("le");
    /// Para-inductance `L2(x)`.
    L2 => "l2", "L2(x)", [], '4', Owns::Curve("l2");
    /// Eddy-current resistance `R2(x)`.
    R2 => "r2", "R2(x)", [], '5', Owns::Curve("r2");
    /// Flux modulation `bf(x)`: force factor `Bl(x) + bf(x)·i` in the force (paper eq. 1).
    FluxModulation => "bf", "flux modulation bf(x)", ["flux", "flux_modulation"], '6',
        Owns::Curve("bf");
    /// Reluctance force `½·i²·Le'(x) + ½·i2²·L2'(x)` (paper eq. 2, sign per model.md), from
    /// the slopes of the Le(x), L2(x) curves whatever the strengths of Le and L2.
    Reluctance => "reluctance", "reluctance force", ["reluctance_force"], '7',
        Owns::SlopesOf(&["le", "l2"]);
    /// Adiabatic air compression in the enclosure (and the rear chamber of a band-pass).
    BoxCompression => "box", "box air compression", ["adiabatic", "air"], '8', Owns::Enclosure;
    /// Doppler: the radiated pressure delayed by `−x(t)/c`.
    Doppler => "doppler", "Doppler", [], '9', Owns::Radiation;
    /// Voice-coil heating: `Re(T) = Re·(1 + α·ΔTv)` from the two-node thermal circuit.
    Heating => "thermal", "voice-coil heating", ["heating", "temperature"], '0', Owns::Thermal;
    /// Suspension creep: visco-elastic elements in series with the suspension.
    Creep => "creep", "suspension creep", [], 'c', Owns::CreepElements;
    /// Inductance versus current `Le(x, i) = Le(x)·g(i)` (what Klippel's LSI reports as
    /// L(i)), energy-consistent: flux linkage `ψ = Le(x)·g(i)·i` (secant reading), force from
    /// the co-energy.
    LeCurrent => "le_i", "Le(i)", ["lei", "le(i)", "le_current"], 'i',
        Owns::CurrentCurve("le_current");
}

impl Effect {
    /// The catalogue's entry for this effect.
    #[inline]
    pub fn info(self) -> &'static EffectInfo {
        &Self::INFO[self as usize]
    }

    /// Short key used on the command line and in files.
    pub fn key(self) -> &'static str {
        self.info().key
    }

    /// Label for plots and reports.
    pub fn label(self) -> &'static str {
        self.info().label
    }

    /// Parses a key or one of its aliases (case and surrounding space ignored).
    pub fn from_key(key: &str) -> Option<Effect> {
        let k = key.trim().to_ascii_lowercase();
        Effect::ALL
            .into_iter()
            .find(|e| e.key() == k || e.info().aliases.contains(&k.as_str()))
    }

    /// Index of the effect in [`Effect::ALL`].
    #[inline]
    pub fn index(self) -> usize {
        self as usize
    }
}

impl fmt::Display for Effect {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.key())
    }
}

/// A strength in `[0, 1]` for every effect.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Strengths([f64; EFFECT_COUNT]);

impl Default for Strengths {
    fn default() -> Self {
        Strengths::all()
    }
}

impl Strengths {
    /// Every effect fully on.
    pub fn all() -> Strengths {
        Strengths([1.0; EFFECT_COUNT])
    }

    /// Every effect off: the linear (Thiele–Small + L2R2) model.
    pub fn none() -> Strengths {
        Strengths([0.0; EFFECT_COUNT])
    }

    /// One effect alone, all others at their rest values.
    pub fn only(effect: Effect) -> Strengths {
        Strengths::none().with(effect, 1.0)
    }

    /// All effects but one.
    pub fn without(effect: Effect) -> Strengths {
        Strengths::all().with(effect, 0.0)
    }

    /// Strength of `effect`.
    #[inline]
    pub fn get(&self, effect: Effect) -> f64 {
        self.0[effect.index()]
    }

    /// Sets the strength of `effect`, clamped to `[0, 1]`; NaN is ignored.
    pub fn set(&mut self, effect: Effect, strength: f64) {
        if !strength.is_nan() {
            self.0[effect.index()] = strength.clamp(0.0, 1.0);
        }
    }

    /// Builder form of [`Strengths::set`].
    pub fn with(mut self, effect: Effect, strength: f64) -> Strengths {
        self.set(effect, strength);
        self
    }

    /// The effects whose strength is above zero.
    pub fn enabled(&self) -> impl Iterator<Item = Effect> + '_ {
        Effect::ALL.into_iter().filter(|e| self.get(*e) > 0.0)
    }

    /// Parses `"all"`, `"none"` or a comma-separated list of effect keys (`"bl,kms,le"`).
    pub fn parse_list(list: &str) -> Result<Strengths, UnknownEffect> {
        let list = list.trim();
        match list.to_ascii_lowercase().as_str() {
            "all" => return Ok(Strengths::all()),
            "none" | "" | "linear" => return Ok(Strengths::none()),
            _ => {}
        }
        let mut s = Strengths::none();
        for key in list.split(',') {
            let e = Effect::from_key(key).ok_or_else(|| unknown_effect(key))?;
            s.set(e, 1.0);
        }
        Ok(s)
    }

    /// Switches off every effect named in a comma-separated list.
    pub fn without_list(mut self, list: &str) -> Result<Strengths, UnknownEffect> {
        for key in list.split(',').filter(|k| !k.trim().is_empty()) {
            let e = Effect::from_key(key).ok_or_else(|| unknown_effect(key))?;
            self.set(e, 0.0);
        }
        Ok(self)
    }
}

/// A name in an effect list that is no effect's key or alias; the message lists the keys.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("unknown effect `{key}` (known: {}, or all / none)", known_keys())]
pub struct UnknownEffect {
    /// The name as written (trimmed).
    pub(crate) key: String,
}

fn known_keys() -> String {
    let known: Vec<&str> = Effect::ALL.iter().map(|e| e.key()).collect();
    known.join(", ")
}

fn unknown_effect(key: &str) -> UnknownEffect {
    UnknownEffect {
        key: key.trim().to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_round_trip_and_index_matches_order() {
        for (k, e) in Effect::ALL.iter().enumerate() {
            assert_eq!(Effect::from_key(e.key()), Some(*e));
            assert_eq!(e.index(), k);
        }
    }

    #[test]
    fn parse_list_and_without() {
        let s = Strengths::parse_list("bl, kms,le").unwrap();
        assert_eq!(
            s.enabled().collect::<Vec<_>>(),
            vec![Effect::Bl, Effect::Kms, Effect::Le]
        );
        let w = Strengths::all().without_list("doppler").unwrap();
        assert_eq!(w.get(Effect::Doppler), 0.0);
        assert_eq!(w.get(Effect::Bl), 1.0);
        let e = Strengths::parse_list("bl,nonsense").unwrap_err();
        assert_eq!(e.key, "nonsense");
        assert!(
            e.to_string().contains("le_i"),
            "the message lists the keys: {e}"
        );
    }

    #[test]
    fn strengths_clamp_and_ignore_nan() {
        let mut s = Strengths::none();
        s.set(Effect::Bl, 3.0);
        assert_eq!(s.get(Effect::Bl), 1.0);
        s.set(Effect::Bl, f64::NAN);
        assert_eq!(s.get(Effect::Bl), 1.0);
        s.set(Effect::Bl, -2.0);
        assert_eq!(s.get(Effect::Bl), 0.0);
    }
}
