//! A minimal CLAP host (clack-host) that loads the BUILT bundle
//! `target/bundled/voicecoil-plugin.clap` (build it first with
//! `cargo xtask bundle voicecoil-plugin --release`; `.ci/run` does).
//! Override the location with `VOICECOIL_CLAP=/path/to/voicecoil-plugin.clap`.

#![allow(dead_code)]

pub mod alloc;
pub mod automation;
pub mod bundle;
pub mod reference;
pub mod signals;

pub use bundle::bundle_path;

/// The frozen parameter ids (see plugin/src/params.rs).
pub const FROZEN_IDS: [&str; 40] = [
    "preset",
    "drive_v",
    "s_bl",
    "s_kms",
    "s_le",
    "s_l2",
    "s_r2",
    "s_bf",
    "s_reluctance",
    "s_box",
    "s_doppler",
    "s_thermal",
    "s_creep",
    "s_le_i",
    "shift_mm",
    "signal",
    "dist_only",
    "out_gain",
    "level_match",
    "quality",
    "enclosure",
    "comp_on",
    "c_bl",
    "c_kms",
    "c_le",
    "c_l2",
    "c_r2",
    "c_bf",
    "c_reluctance",
    "c_box",
    "c_doppler",
    "c_thermal",
    "c_creep",
    "c_le_i",
    "comp_mismatch",
    "prot_on",
    "prot_x_mm",
    "prot_dt_k",
    "prot_lookahead_ms",
    "prot_release_ms",
];

use clack_extensions::latency::PluginLatency;
use clack_extensions::params::{ParamInfoBuffer, PluginParams};
use clack_extensions::state::PluginState;
use clack_host::events::event_types::ParamValueEvent;
use clack_host::prelude::*;
use std::ffi::CString;
use std::path::PathBuf;

/// Whether the host tests can run: the bundle exists and is newer than the plugin's sources.
/// Missing or stale: under CI (`CI` set) that is a failure; elsewhere the test prints why and
/// is skipped, so a plain `cargo test --workspace` works before the first bundling.
pub fn bundle_ready() -> bool {
    let path = bundle_path();
    let problem = match std::fs::metadata(&path).and_then(|m| m.modified()) {
        Err(_) => Some(format!("{} is missing", path.display())),
        Ok(built) => {
            let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
            let newest = ["src", "../src", "../presets"]
                .iter()
                .filter_map(|d| newest_mtime(&root.join(d)))
                .max();
            match newest {
                Some(t) if t > built => {
                    Some(format!("{} is older than the sources", path.display()))
                }
                _ => None,
            }
        }
    };
    match problem {
        None => true,
        Some(p) if std::env::var_os("CI").is_some() => {
            panic!("{p}: run `cargo xtask bundle voicecoil-plugin --release` first")
        }
        Some(p) => {
            eprintln!("SKIPPED: {p}; run `cargo xtask bundle voicecoil-plugin --release` first");
            false
        }
    }
}

fn newest_mtime(dir: &std::path::Path) -> Option<std::time::SystemTime> {
    let mut newest = None;
    for e in std::fs::read_dir(dir).ok()?.flatten() {
        let t = if e.path().is_dir() {
            newest_mtime(&e.path())
        } else {
            e.metadata().and_then(|m| m.modified()).ok()
        };
        newest = newest.max(t);
    }
    newest
}

/// Returns from the test when the bundle is not ready (see [`bundle_ready`]).
#[macro_export]
macro_rules! require_bundle {
    () => {
        if !common::bundle_ready() {
            return;
        }
    };
}

/// One parameter as the host sees it (CLAP values: nice-plug reports normalised 0..1 for
/// continuous parameters and the step index 0..=max for stepped ones).
#[derive(Clone, Debug)]
pub struct ParamDesc {
    pub id: u32,
    pub name: String,
    pub min: f64,
    pub max: f64,
    pub default: f64,
    /// Stepped (enum, bool): CLAP values are indices.
    pub stepped: bool,
}

/// A loaded plugin instance, not yet activated.
pub struct Host {
    pub instance: PluginInstance<()>,
    pub params: Vec<ParamDesc>,
}

impl Host {
    /// Load the bundle and instantiate its (only) plugin.
    pub fn load() -> Host {
        let path = bundle_path();
        assert!(
            path.exists(),
            "{} does not exist: run `cargo xtask bundle voicecoil-plugin --release` first",
            path.display()
        );
        // SAFETY: loading a dynamic library runs its initialisers; this is our own plugin.
        let entry = unsafe { PluginEntry::load(&path) }
            .unwrap_or_else(|e| panic!("{}: cannot load CLAP entry: {e:?}", path.display()));
        Host::from_entry(entry)
    }

    /// The plugin compiled into the test binary itself, through its CLAP entry
    /// (`voicecoil_plugin::clap_entry`, the same nice-plug wrapper as the bundle's): needs no
    /// bundle, and the test's global allocator sees every allocation the wrapper and the
    /// plugin make.
    pub fn load_in_process() -> Host {
        // SAFETY: the entry is this crate's own nice-plug entry, a `'static` of the same
        // clap-sys type; the path is only reported to the plugin.
        let entry = unsafe {
            PluginEntry::load_from_raw(&voicecoil_plugin::clap_entry, c"in-process.clap")
        }
        .expect("in-process CLAP entry");
        Host::from_entry(entry)
    }

    fn from_entry(entry: PluginEntry) -> Host {
        let factory = entry.get_plugin_factory().expect("plugin factory");
        let ids: Vec<CString> = factory
            .plugin_descriptors()
            .filter_map(|d| d.id().map(|c| c.to_owned()))
            .collect();
        assert_eq!(ids.len(), 1, "one plugin in the bundle");
        let host_info = HostInfo::new(
            "voicecoil-test-host",
            "voicecoil",
            "https://example.invalid",
            "0.1",
        )
        .unwrap();
        let instance = PluginInstance::<()>::new(|_| (), |_| (), &entry, &ids[0], &host_info)
            .expect("instantiate plugin");
        let mut host = Host {
            instance,
            params: Vec::new(),
        };
        host.params = host.enumerate_params();
        host
    }

    fn enumerate_params(&mut self) -> Vec<ParamDesc> {
        let handle = self.instance.plugin_handle();
        let ext: PluginParams = handle.get_extension().expect("params extension");
        let n = ext.count(&handle);
        let mut out = Vec::new();
        for i in 0..n {
            let mut buf = ParamInfoBuffer::new();
            let info = ext.get_info(&handle, i, &mut buf).expect("param info");
            out.push(ParamDesc {
                id: info.id.get(),
                name: String::from_utf8_lossy(info.name)
                    .trim_end_matches('\0')
                    .to_string(),
                min: info.min_value,
                max: info.max_value,
                default: info.default_value,
                stepped: info
                    .flags
                    .contains(clack_extensions::params::ParamInfoFlags::IS_STEPPED),
            });
        }
        out
    }

    /// The parameter with CLAP id `id`.
    pub fn param(&self, id: u32) -> &ParamDesc {
        self.params
            .iter()
            .find(|p| p.id == id)
            .unwrap_or_else(|| panic!("no param {id}"))
    }

    /// Current CLAP value of a parameter (main thread).
    pub fn param_value(&mut self, id: u32) -> f64 {
        let handle = self.instance.plugin_handle();
        let ext: PluginParams = handle.get_extension().expect("params extension");
        ext.get_value(&handle, ClapId::new(id))
            .expect("param value")
    }

    /// Save the plugin state.
    pub fn save_state(&mut self) -> Vec<u8> {
        let handle = self.instance.plugin_handle();
        let ext: PluginState = handle.get_extension().expect("state extension");
        let mut out = Vec::new();
        ext.save(&handle, &mut out).expect("state save");
        out
    }

    /// Load a plugin state; `Err` if the plugin refused it.
    pub fn load_state(&mut self, bytes: &[u8]) -> Result<(), String> {
        let handle = self.instance.plugin_handle();
        let ext: PluginState = handle.get_extension().expect("state extension");
        let mut reader = bytes;
        ext.load(&handle, &mut reader).map_err(|e| format!("{e:?}"))
    }

    /// Sets parameters through `params.flush` while inactive (CLAP values).
    pub fn flush_inactive(&mut self, changes: &[(u32, f64)]) {
        let mut events = EventBuffer::with_capacity(changes.len());
        for &(id, value) in changes {
            events.push(&ParamValueEvent::new(
                0,
                ClapId::new(id),
                Pckn::match_all(),
                value,
            ));
        }
        let mut out = EventBuffer::new();
        let mut handle = self
            .instance
            .inactive_plugin_handle()
            .expect("flush_inactive: the plugin is active");
        let ext: PluginParams = handle.get_extension().expect("params extension");
        ext.flush(
            &mut handle,
            &InputEvents::from_buffer(&events),
            &mut OutputEvents::from_buffer(&mut out),
        );
    }

    /// Asks for offline (`true`) or real-time rendering (CLAP `render` extension); before
    /// activation.
    pub fn set_offline(&mut self, offline: bool) {
        use clack_extensions::render::{PluginRender, RenderMode};
        let handle = self.instance.plugin_handle();
        let ext: PluginRender = handle.get_extension().expect("render extension");
        let mode = if offline {
            RenderMode::Offline
        } else {
            RenderMode::Realtime
        };
        ext.set(&handle, mode).expect("render mode accepted");
    }

    /// Selects audio-port configuration `index` (nice-plug: the index into
    /// `AUDIO_IO_LAYOUTS`: 0 stereo, 1 mono). Only while inactive.
    pub fn select_layout(&mut self, index: u32) {
        let handle = self.instance.plugin_handle();
        let ext: clack_extensions::audio_ports_config::PluginAudioPortsConfig = handle
            .get_extension()
            .expect("audio-ports-config extension");
        ext.select(&handle, ClapId::new(index))
            .expect("select layout");
    }

    /// Latency the plugin reports, samples.
    pub fn latency_samples(&mut self) -> u32 {
        let handle = self.instance.plugin_handle();
        match handle.get_extension::<PluginLatency>() {
            Some(ext) => ext.get(&handle),
            None => 0,
        }
    }

    /// Activate at `sample_rate_hz` with blocks up to `max_block` frames, `channels` per port.
    pub fn activate(mut self, sample_rate_hz: f64, max_block: u32, channels: usize) -> Active {
        let cfg = PluginAudioConfiguration {
            sample_rate: sample_rate_hz,
            min_frames_count: 1,
            max_frames_count: max_block,
        };
        let stopped = self.instance.activate(|_, _| (), cfg).expect("activate");
        let processor = stopped.start_processing().expect("start processing");
        Active {
            host: self,
            processor: Some(processor),
            channels,
            in_ports: AudioPorts::with_capacity(channels, 1),
            out_ports: AudioPorts::with_capacity(channels, 1),
            events: EventBuffer::with_capacity(4096),
            out_events: EventBuffer::new(),
            steady_time: 0,
            count_allocs: false,
        }
    }
}

/// An activated, processing plugin.
pub struct Active {
    pub host: Host,
    processor: Option<StartedPluginAudioProcessor<()>>,
    channels: usize,
    in_ports: AudioPorts,
    out_ports: AudioPorts,
    events: EventBuffer,
    out_events: EventBuffer,
    steady_time: u64,
    /// Count the allocations made inside the plugin's `process` ([`alloc::Counting`] must
    /// be the test binary's global allocator).
    pub count_allocs: bool,
}

/// A parameter change at `time` (frame offset inside the block), CLAP value.
#[derive(Clone, Copy, Debug)]
pub struct ParamChange {
    pub time: u32,
    pub id: u32,
    pub value: f64,
}

impl Active {
    /// Process one block: `input[ch]` all the same length; returns the output per channel.
    pub fn process(&mut self, input: &[Vec<f32>], changes: &[ParamChange]) -> Vec<Vec<f32>> {
        assert_eq!(input.len(), self.channels);
        let n = input[0].len();
        self.events.clear();
        for c in changes {
            let ev = ParamValueEvent::new(c.time, ClapId::new(c.id), Pckn::match_all(), c.value);
            self.events.push(&ev);
        }
        self.events.sort();
        self.out_events.clear();
        let mut ins: Vec<Vec<f32>> = input.to_vec();
        let mut outs: Vec<Vec<f32>> = vec![vec![0.0; n]; self.channels];
        let inputs = self.in_ports.with_input_buffers([AudioPortBuffer {
            latency: 0,
            channels: AudioPortBufferType::f32_input_only(
                ins.iter_mut()
                    .map(|b| InputChannel::variable(b.as_mut_slice())),
            ),
        }]);
        let mut outputs = self.out_ports.with_output_buffers([AudioPortBuffer {
            latency: 0,
            channels: AudioPortBufferType::f32_output_only(
                outs.iter_mut().map(|b| b.as_mut_slice()),
            ),
        }]);
        let in_events = InputEvents::from_buffer(&self.events);
        let mut out_events = OutputEvents::from_buffer(&mut self.out_events);
        let processor = self.processor.as_mut().unwrap();
        if self.count_allocs {
            self::alloc::set_counting(true);
        }
        let result = processor.process(
            &inputs,
            &mut outputs,
            &in_events,
            &mut out_events,
            Some(self.steady_time),
            None,
        );
        if self.count_allocs {
            self::alloc::set_counting(false);
        }
        result.expect("process");
        self.steady_time += n as u64;
        outs
    }

    /// Process a whole signal in blocks of `block` frames; `changes` carry absolute frame times.
    pub fn process_signal(
        &mut self,
        input: &[Vec<f32>],
        block: usize,
        changes: &[ParamChange],
    ) -> Vec<Vec<f32>> {
        let n = input[0].len();
        let mut out: Vec<Vec<f32>> = vec![Vec::with_capacity(n); self.channels];
        let mut start = 0;
        while start < n {
            let end = (start + block).min(n);
            let o = self.process_range(input, start..end, changes);
            for (dst, src) in out.iter_mut().zip(o) {
                dst.extend_from_slice(&src);
            }
            start = end;
        }
        out
    }

    /// Process frames `range` of a signal as one block, with those of `changes` (absolute
    /// frame times) that fall in it.
    pub fn process_range(
        &mut self,
        input: &[Vec<f32>],
        range: std::ops::Range<usize>,
        changes: &[ParamChange],
    ) -> Vec<Vec<f32>> {
        let chunk: Vec<Vec<f32>> = input.iter().map(|c| c[range.clone()].to_vec()).collect();
        let local: Vec<ParamChange> = changes
            .iter()
            .filter(|c| range.contains(&(c.time as usize)))
            .map(|c| ParamChange {
                time: c.time - range.start as u32,
                ..*c
            })
            .collect();
        self.process(&chunk, &local)
    }

    /// Stop and deactivate; returns the host for reuse (state save, re-activation).
    pub fn deactivate(mut self) -> Host {
        let stopped = self.processor.take().unwrap().stop_processing();
        self.host.instance.deactivate(stopped);
        self.host
    }
}
