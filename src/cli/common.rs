//! Options shared by several subcommands: which speaker, which effects, which design change.

use clap::Args;
use std::path::PathBuf;
use voicecoil::model::{Effect, Enclosure, Speaker, Strengths};

/// The help of every `--effects` option, with the keys of [`Effect::ALL`] (so a new effect
/// cannot be missing from it).
pub fn effects_help() -> String {
    let keys: Vec<&str> = Effect::ALL.iter().map(|e| e.key()).collect();
    format!(
        "Effects switched on: `all`, `none` or a list such as `bl,kms,le` (keys: {})",
        keys.join(" ")
    )
}

/// The speaker and the changes a user may apply to it on the command line.
#[derive(Args, Debug, Clone)]
pub struct SpeakerArgs {
    /// Preset file (TOML), e.g. presets/driver-a.toml.
    #[arg(long)]
    pub preset: PathBuf,
    /// Effects switched on: `all`, `none`, or a list such as `bl,kms,le` (the keys: see
    /// [`effects_help`]).
    #[arg(long, default_value = "all", help = effects_help())]
    pub effects: String,
    /// Effects switched off (applied after --effects), e.g. `doppler,thermal`.
    #[arg(long, default_value = "")]
    pub without: String,
    /// Replace the preset's enclosure: `infinite_baffle`, `sealed 20L`, `vented 50L 35Hz`,
    /// `bandpass 10L 20L 60Hz`.
    #[arg(long)]
    pub enclosure: Option<String>,
    /// Design change: shift the coil rest position (mm, + = out); Bl(x) -> Bl(x + shift).
    #[arg(long, allow_hyphen_values = true)]
    pub shift_coil_mm: Option<f64>,
    /// Design change: keep only the even part of Kms(x) (symmetrical suspension).
    #[arg(long)]
    pub symmetrize_kms: bool,
    /// Design change: scale curves, e.g. `bl=0.9,kms=1.2` (keys bl, kms, le, l2, r2, bf).
    #[arg(long)]
    pub scale: Option<String>,
    /// Pressure observation distance (m), on axis, half space.
    #[arg(long)]
    pub mic_distance_m: Option<f64>,
}

impl SpeakerArgs {
    /// Loads the preset and applies the command-line changes; errors name the file and field.
    pub fn load(&self) -> Result<(Speaker, Strengths), String> {
        let mut s = Speaker::from_preset_file(&self.preset).map_err(|e| e.to_string())?;
        if let Some(e) = &self.enclosure {
            s.enclosure = Enclosure::parse(e).map_err(|m| format!("--enclosure: {m}"))?;
        }
        if let Some(mm) = self.shift_coil_mm {
            s.coil_shift_m += mm * 1e-3;
        }
        if self.symmetrize_kms {
            s.kms = s.kms.even_part();
        }
        if let Some(list) = &self.scale {
            for item in list.split(',').filter(|i| !i.trim().is_empty()) {
                let (key, value) = item
                    .split_once('=')
                    .ok_or_else(|| format!("--scale: `{item}` is not KEY=FACTOR"))?;
                let k: f64 = value
                    .trim()
                    .parse()
                    .ok()
                    .filter(|v: &f64| v.is_finite() && *v > 0.0)
                    .ok_or_else(|| format!("--scale: `{value}` is not a positive factor"))?;
                let curve = match key.trim() {
                    "bl" => &mut s.bl,
                    "kms" => &mut s.kms,
                    "le" => &mut s.le,
                    "l2" => &mut s.l2,
                    "r2" => &mut s.r2,
                    "bf" => &mut s.bf,
                    other => {
                        return Err(format!(
                            "--scale: unknown curve `{other}` (bl, kms, le, l2, r2, bf)"
                        ))
                    }
                };
                *curve = curve.scaled(k);
            }
        }
        if let Some(r) = self.mic_distance_m {
            s.mic_distance_m = r;
        }
        s.validate()
            .map_err(|e| format!("{}: after command-line changes: {e}", self.preset.display()))?;
        let strengths = Strengths::parse_list(&self.effects)
            .and_then(|st| st.without_list(&self.without))
            .map_err(|m| format!("--effects/--without: {m}"))?;
        Ok((s, strengths))
    }
}

/// `auto` or a factor.
pub fn parse_oversampling(text: &str) -> Result<voicecoil::engine::Oversampling, String> {
    if text.eq_ignore_ascii_case("auto") {
        return Ok(voicecoil::engine::Oversampling::Auto);
    }
    text.parse::<u32>()
        .ok()
        .filter(|n| (1..=256).contains(n))
        .map(voicecoil::engine::Oversampling::Factor)
        .ok_or_else(|| format!("--oversampling: `{text}` is not `auto` or a factor 1…256"))
}
