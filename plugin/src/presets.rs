//! The drivers bundled into the plugin binary: the preset TOML text is compiled in
//! (`include_str!`), so the plugin reads no files at run time.

use nice_plug::prelude::Enum;
use voicecoil::model::{PresetError, Speaker};

/// A bundled driver. The `#[id]`s are frozen (saved in host projects).
#[derive(Enum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum PresetChoice {
    /// `presets/driver-a.toml`: the paper's Driver A (8-inch woofer).
    #[id = "driver-a"]
    #[name = "Driver A (8\" woofer)"]
    DriverA,
    /// `presets/driver-b.toml`: the paper's Driver B (5-inch woofer).
    #[id = "driver-b"]
    #[name = "Driver B (5\" woofer)"]
    DriverB,
    /// `presets/tweeter.toml`: a generic 25 mm dome tweeter.
    #[id = "tweeter"]
    #[name = "Tweeter (25 mm dome)"]
    Tweeter,
}

impl PresetChoice {
    /// Every bundled preset, in parameter order.
    pub const ALL: [PresetChoice; 3] = [
        PresetChoice::DriverA,
        PresetChoice::DriverB,
        PresetChoice::Tweeter,
    ];

    /// Position in [`PresetChoice::ALL`].
    pub fn index(self) -> usize {
        self as usize
    }

    /// The preset's TOML text and its origin (for error messages).
    pub fn source(self) -> (&'static str, &'static str) {
        match self {
            PresetChoice::DriverA => (
                include_str!("../../presets/driver-a.toml"),
                "presets/driver-a.toml",
            ),
            PresetChoice::DriverB => (
                include_str!("../../presets/driver-b.toml"),
                "presets/driver-b.toml",
            ),
            PresetChoice::Tweeter => (
                include_str!("../../presets/tweeter.toml"),
                "presets/tweeter.toml",
            ),
        }
    }

    /// Parses the bundled preset (errors name the preset file and the field). Allocates;
    /// never call on the audio thread.
    pub fn speaker(self) -> Result<Speaker, PresetError> {
        let (text, origin) = self.source();
        Speaker::from_preset_str(text, origin)
    }
}
