//! voicecoil as a CLAP/VST3 plugin: the large-signal loudspeaker model on a track, with every
//! effect switchable while the music plays, and meters of what the coil does.
//!
//! Parameters and their frozen ids: see [`params`]. Real-time contract of `process`: no
//! allocation, no lock, finite output whatever the automation. The `Processor`s (they
//! allocate) are built in `activate` for the current driver, enclosure and quality, and when
//! one of those changes while playing: on the plugin's builder thread in real time, on the
//! audio thread when the host renders offline; [`swap`] hands them to the audio thread and
//! crossfades at a sample that depends only on the automation (see [`swap::SwapTiming`]).

pub mod channel;
pub mod editor;
pub mod meters;
pub mod params;
pub mod presets;
pub mod ramp;
pub mod swap;

pub use nice_plug;

use channel::{Controls, OutputMode, ProtectionControls, ProtectionReading};
use meters::UiMeters;
use nice_plug::prelude::*;
use params::{Quality, VoicecoilParams};
use std::sync::Arc;
use swap::{build_engine_set, BuildRequest, Builder, EngineKey, EngineSlot, Mailbox, SwapTiming};
use voicecoil::engine::ProcessorConfig;
use voicecoil::model::{Effect, Strengths};

/// Parameter smoothing time inside the engine (ms); see `ProcessorConfig::smoothing_ms`.
pub const SMOOTHING_MS: f64 = 20.0;

/// The engine configuration the plugin uses at `sample_rate_hz` and `quality`.
pub fn processor_config(sample_rate_hz: f64, quality: Quality) -> ProcessorConfig {
    ProcessorConfig {
        sample_rate_hz,
        oversampling: quality.oversampling(),
        propagation_delay: false,
        smoothing_ms: SMOOTHING_MS,
    }
}

/// The engine controls the parameters currently ask for.
pub fn controls_from(params: &VoicecoilParams) -> Controls {
    let mut strengths = Strengths::none();
    for e in Effect::ALL {
        strengths.set(e, f64::from(params.strength(e).value()));
    }
    let mut compensation = Strengths::none();
    for e in Effect::ALL {
        compensation.set(e, f64::from(params.compensation(e).value()));
    }
    Controls {
        drive_v: f64::from(params.drive_v.value()),
        strengths,
        coil_shift_m: f64::from(params.shift_mm.value()) * 1e-3,
        compensate: params.comp_on.value(),
        compensation,
        protection: ProtectionControls {
            on: params.prot_on.value(),
            x_limit_m: f64::from(params.prot_x_mm.value()) * 1e-3,
            dt_limit_k: params::dt_limit_k(params.prot_dt_k.value()),
            release_ms: f64::from(params.prot_release_ms.value()),
        },
    }
}

/// The output mode the parameters currently ask for.
pub fn mode_from(params: &VoicecoilParams) -> OutputMode {
    OutputMode {
        signal: params.signal.value(),
        distortion_only: params.dist_only.value(),
        level_match: params.level_match.value(),
    }
}

/// The plugin instance.
pub struct Voicecoil {
    params: Arc<VoicecoilParams>,
    meters: Arc<UiMeters>,
    mailbox: Arc<Mailbox>,
    slot: EngineSlot,
    /// Started at the first activation, stopped when the instance is dropped.
    builder: Option<Builder>,
    /// Sample rate, channels and block size of the activation.
    activation: Option<(f32, usize, usize)>,
    gain_buf: Vec<f32>,
    /// The protection meters' hold (audio thread).
    protection_hold: meters::ProtectionHold,
}

impl Default for Voicecoil {
    fn default() -> Self {
        let mailbox = Arc::new(Mailbox::default());
        Voicecoil {
            params: Arc::new(VoicecoilParams::default()),
            meters: meters::new_registered(),
            slot: EngineSlot::new(mailbox.clone()),
            mailbox,
            builder: None,
            activation: None,
            gain_buf: Vec::new(),
            protection_hold: meters::ProtectionHold::default(),
        }
    }
}

impl Voicecoil {
    /// The key the parameters ask for, in the present activation.
    fn wanted_key(&self) -> Option<EngineKey> {
        let (sample_rate_hz, channels, max_block) = self.activation?;
        Some(EngineKey {
            preset: self.params.preset.value(),
            enclosure: self.params.enclosure.value(),
            quality: self.params.quality.value(),
            sample_rate_hz,
            channels,
            max_block,
            mismatch_pct: self.params.comp_mismatch_pct.value(),
            lookahead_ms: self.params.prot_lookahead_ms.value(),
        })
    }
}

impl Plugin for Voicecoil {
    const NAME: &'static str = "voicecoil";
    const VENDOR: &'static str = "voicecoil";
    const URL: &'static str = "https://example.invalid/voicecoil";
    const EMAIL: &'static str = "voicecoil@example.invalid";
    const VERSION: &'static str = env!("CARGO_PKG_VERSION");
    const AUDIO_IO_LAYOUTS: &'static [AudioIOLayout] = &[
        AudioIOLayout {
            main_input_channels: NonZeroU32::new(2),
            main_output_channels: NonZeroU32::new(2),
            ..AudioIOLayout::const_default()
        },
        AudioIOLayout {
            main_input_channels: NonZeroU32::new(1),
            main_output_channels: NonZeroU32::new(1),
            ..AudioIOLayout::const_default()
        },
    ];
    const SAMPLE_ACCURATE_AUTOMATION: bool = true;
    type Editor = nice_plug_egui::EguiEditor<editor::VoicecoilEditor>;
    type SysExMessage = ();
    type BackgroundTask = ();

    fn params(&self) -> Arc<dyn Params> {
        self.params.clone()
    }

    fn editor(&mut self, _async_executor: AsyncExecutor<Self>) -> Option<Self::Editor> {
        editor::create(self.params.clone(), self.meters.clone())
    }

    fn activate(
        &mut self,
        layout: &AudioIOLayout,
        buffer_config: &BufferConfig,
        context: &mut impl ActivateContext<Self>,
    ) -> bool {
        self.activation = Some((
            buffer_config.sample_rate,
            layout.main_output_channels.map_or(0, |c| c.get() as usize),
            buffer_config.max_buffer_size as usize,
        ));
        let Some(key) = self.wanted_key() else {
            return false;
        };
        if self.builder.is_none() {
            match Builder::start(self.mailbox.clone()) {
                Ok(b) => self.builder = Some(b),
                Err(e) => {
                    nice_error!("voicecoil: cannot start the builder thread: {e}");
                    return false;
                }
            }
        }
        let timing = SwapTiming::new(
            buffer_config.process_mode == ProcessMode::Offline,
            f64::from(buffer_config.sample_rate),
        );
        let keep = self
            .slot
            .current()
            .is_some_and(|c| c.key == key && !self.slot.is_fading());
        if !keep {
            let generation = self.slot.next_generation();
            let set = match build_engine_set(
                key,
                generation,
                controls_from(&self.params),
                mode_from(&self.params),
            ) {
                Ok(set) => set,
                Err(e) => {
                    nice_error!("voicecoil: cannot build the engine: {e}");
                    self.activation = None;
                    return false;
                }
            };
            self.slot.install(set, timing);
            self.gain_buf = vec![1.0; key.max_block.max(1)];
        } else {
            self.slot.set_timing(timing);
        }
        let latency = self.slot.current().map_or(0, |c| c.latency_samples);
        context.set_latency_samples(latency);
        true
    }

    fn reset(&mut self) {
        let c = controls_from(&self.params);
        let m = mode_from(&self.params);
        if let Some(set) = self.slot.current_mut() {
            for ch in &mut set.channels {
                ch.reset(&c);
                ch.snap_mode(m);
            }
        }
    }

    fn process(
        &mut self,
        buffer: &mut Buffer,
        _aux: &mut AuxiliaryBuffers,
        context: &mut impl ProcessContext<Self>,
    ) -> ProcessStatus {
        let Some(want) = self.wanted_key() else {
            return ProcessStatus::Error("voicecoil: not activated");
        };
        if self.slot.current().is_none() {
            return ProcessStatus::Error("voicecoil: not activated");
        }
        let n = buffer.samples();
        if n > self.gain_buf.len() {
            return ProcessStatus::Error("voicecoil: block larger than announced");
        }
        let controls = controls_from(&self.params);
        let mode = mode_from(&self.params);
        for g in &mut self.gain_buf[..n] {
            *g = util::db_to_gain(self.params.out_gain_db.smoothed.next());
        }
        let events = self.slot.process(
            buffer.as_slice(),
            &self.gain_buf[..n],
            &controls,
            mode,
            want,
        );
        if let Some((key, generation)) = events.build {
            self.mailbox.request(BuildRequest {
                key,
                generation,
                controls,
                mode,
            });
        }
        if let Some(latency) = events.latency_changed {
            context.set_latency_samples(latency);
        }
        let late_swaps = self.slot.late_swaps();
        if let Some(set) = self.slot.current_mut() {
            self.meters.publish(
                set.channels.iter().map(|c| c.meters()),
                set.xmax_mm,
                late_swaps,
            );
            let limited = set.channels.iter().map(|c| c.compensation_limited()).max();
            self.meters.publish_compensation(limited.unwrap_or(0));
            let reading = set
                .channels
                .iter_mut()
                .fold(ProtectionReading::default(), |r, c| {
                    r.worst(c.take_protection())
                });
            let rate = f64::from(set.key.sample_rate_hz);
            self.protection_hold.publish(&self.meters, reading, n, rate);
        }
        ProcessStatus::Normal
    }
}

impl ClapPlugin for Voicecoil {
    const CLAP_ID: &'static str = "org.voicecoil.voicecoil";
    const CLAP_DESCRIPTION: Option<&'static str> = Some(
        "Large-signal loudspeaker model (Klippel): hear Bl(x), Kms(x), Le(x), heating, Doppler",
    );
    const CLAP_MANUAL_URL: Option<&'static str> = None;
    const CLAP_SUPPORT_URL: Option<&'static str> = None;
    const CLAP_FEATURES: &'static [ClapFeature] = &[
        ClapFeature::AudioEffect,
        ClapFeature::Distortion,
        ClapFeature::Stereo,
        ClapFeature::Mono,
    ];
}

impl Vst3Plugin for Voicecoil {
    const VST3_CLASS_ID: [u8; 16] = *b"VoicecoilKlippel";
    const VST3_SUBCATEGORIES: &'static [Vst3SubCategory] =
        &[Vst3SubCategory::Fx, Vst3SubCategory::Distortion];
}

nice_export_clap!(Voicecoil);
nice_export_vst3!(Voicecoil);

/// The CLAP/VST3 numeric id the nice-plug wrappers give a parameter with string id
/// `string_id`: the polynomial string hash h = 31 h + byte with the top bit cleared (VST3
/// reserves it). Hosts store automation under these numbers, which is why the string ids are
/// frozen. `tests/clap_host.rs` checks this against the ids the built plugin reports.
pub fn clap_param_id(string_id: &str) -> u32 {
    let h = string_id
        .bytes()
        .fold(0u32, |h, b| h.wrapping_mul(31).wrapping_add(u32::from(b)));
    h & !(1 << 31)
}
