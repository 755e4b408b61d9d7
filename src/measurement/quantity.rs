//! The physical quantities a bundle may carry and the units they may be stored in.

use std::fmt;

/// A recorded signal's physical quantity. Inside the engine every quantity is in SI
/// ([`Quantity::si_unit`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Quantity {
    /// Terminal voltage that drove the speaker, V. Required in every bundle.
    Voltage,
    /// Current into the positive terminal, A.
    Current,
    /// Voice-coil displacement, m; positive = out of the gap (towards the listener).
    Displacement,
    /// Voice-coil velocity, m/s.
    Velocity,
    /// Sound pressure at the microphone, Pa.
    Pressure,
    /// Voice-coil temperature rise above ambient, K.
    TemperatureRise,
}

impl Quantity {
    /// Every quantity, in the canonical channel order used by [`crate::measurement::Bundle::write`].
    pub const ALL: [Quantity; 6] = [
        Quantity::Voltage,
        Quantity::Current,
        Quantity::Displacement,
        Quantity::Velocity,
        Quantity::Pressure,
        Quantity::TemperatureRise,
    ];

    /// The manifest key (`quantity = "..."`).
    pub(crate) fn key(self) -> &'static str {
        match self {
            Quantity::Voltage => "voltage",
            Quantity::Current => "current",
            Quantity::Displacement => "displacement",
            Quantity::Velocity => "velocity",
            Quantity::Pressure => "pressure",
            Quantity::TemperatureRise => "temperature_rise",
        }
    }

    /// Parses a manifest key; `None` for anything not in the spec (exact, case-sensitive).
    pub(crate) fn from_key(key: &str) -> Option<Quantity> {
        Quantity::ALL.into_iter().find(|q| q.key() == key)
    }

    /// The SI unit this quantity is held in after loading.
    pub(crate) fn si_unit(self) -> Unit {
        match self {
            Quantity::Voltage => Unit::Volt,
            Quantity::Current => Unit::Ampere,
            Quantity::Displacement => Unit::Metre,
            Quantity::Velocity => Unit::MetrePerSecond,
            Quantity::Pressure => Unit::Pascal,
            Quantity::TemperatureRise => Unit::Kelvin,
        }
    }
}

impl fmt::Display for Quantity {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.key())
    }
}

/// A unit a signal may be stored in (`unit = "..."`): exactly the spec's list
/// `V | A | m | mm | m/s | Pa | K`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Unit {
    /// V
    Volt,
    /// A
    Ampere,
    /// m
    Metre,
    /// mm (converted to m at load)
    Millimetre,
    /// m/s
    MetrePerSecond,
    /// Pa
    Pascal,
    /// K (a temperature difference)
    Kelvin,
}

impl Unit {
    /// Every accepted unit.
    pub(crate) const ALL: [Unit; 7] = [
        Unit::Volt,
        Unit::Ampere,
        Unit::Metre,
        Unit::Millimetre,
        Unit::MetrePerSecond,
        Unit::Pascal,
        Unit::Kelvin,
    ];

    /// The manifest symbol.
    pub(crate) fn key(self) -> &'static str {
        match self {
            Unit::Volt => "V",
            Unit::Ampere => "A",
            Unit::Metre => "m",
            Unit::Millimetre => "mm",
            Unit::MetrePerSecond => "m/s",
            Unit::Pascal => "Pa",
            Unit::Kelvin => "K",
        }
    }

    /// Parses a manifest symbol (exact, case-sensitive: `MM` or `v` are refused).
    pub(crate) fn from_key(key: &str) -> Option<Unit> {
        Unit::ALL.into_iter().find(|u| u.key() == key)
    }

    /// The quantity this unit measures.
    pub(crate) fn quantity(self) -> Quantity {
        match self {
            Unit::Volt => Quantity::Voltage,
            Unit::Ampere => Quantity::Current,
            Unit::Metre | Unit::Millimetre => Quantity::Displacement,
            Unit::MetrePerSecond => Quantity::Velocity,
            Unit::Pascal => Quantity::Pressure,
            Unit::Kelvin => Quantity::TemperatureRise,
        }
    }

    /// Factor from this unit to the SI unit of its quantity (value_si = value * factor).
    pub(crate) fn to_si_factor(self) -> f64 {
        match self {
            Unit::Millimetre => 1e-3,
            _ => 1.0,
        }
    }
}

impl fmt::Display for Unit {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.key())
    }
}

/// The accepted units as a list for messages: `V, A, m, mm, m/s, Pa, K`.
pub(crate) fn unit_list() -> String {
    Unit::ALL.map(Unit::key).join(", ")
}

/// The accepted quantities as a list for messages.
pub(crate) fn quantity_list() -> String {
    Quantity::ALL.map(Quantity::key).join(", ")
}
