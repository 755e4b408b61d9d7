//! Changing the driver, enclosure, oversampling quality, compensator model error or
//! protection look-ahead while playing: a new set of
//! processors is built off the audio thread (they allocate), handed to the audio thread through
//! a lock-free queue, crossfaded in over [`SWAP_FADE_MS`], and the old set is handed back
//! through a second queue to be dropped off the audio thread.
//!
//! Determinism: the crossfade starts at a sample fixed by the automation alone, not by when
//! the builder thread finishes ([`SwapTiming`]): offline at the change's sample (the set is
//! built on the audio thread), in real time [`SWAP_DELAY_MS`] after the change, provided the
//! builder delivered by then. A change during a running crossfade starts at its end. The
//! block is split at that sample, so the result does not depend on the host's block sizes.
//!
//! Threads: [`build_engine_set`] and [`Mailbox::collect`] run on the plugin's own [`Builder`]
//! thread; [`EngineSlot`] lives on the audio thread. The queues are crossbeam's `ArrayQueue`
//! (bounded, lock-free, no allocation on push/pop). The builder polls them every
//! [`BUILDER_POLL_MS`], so the audio thread makes no system call to wake it.
//!
//! Why not nice-plug's background task executor: its worker thread is shared by every
//! instance in the process and *exits* when it receives a task whose instance is gone (a
//! task still queued when a plugin is removed); dropping the next instance then panics in a
//! function that cannot unwind (seen in the host tests: nice-plug 0.4.2,
//! `event_loop/background_thread.rs`).

use crate::channel::{raised_cosine, ChannelEngine, Controls, OutputMode, START_RAMP_MS};
use crate::params::{EnclosureChoice, Quality};
use crate::presets::PresetChoice;
use crate::processor_config;
use crossbeam_queue::ArrayQueue;
use std::sync::Arc;
use voicecoil::engine::EngineError;
use voicecoil::model::PresetError;

/// Crossfade time from the old engine set to the new one (ms), raised-cosine.
pub const SWAP_FADE_MS: f64 = 20.0;
/// A build request not delivered within this time (s of audio) is sent again.
pub const REQUEST_RETRY_S: f64 = 1.0;
/// How often the builder thread looks for work (ms).
pub const BUILDER_POLL_MS: u64 = 2;
/// Capacity of each hand-over queue.
const QUEUE_CAPACITY: usize = 8;

/// What an engine set is built for.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EngineKey {
    pub preset: PresetChoice,
    pub enclosure: EnclosureChoice,
    pub quality: Quality,
    pub sample_rate_hz: f32,
    pub channels: usize,
    pub max_block: usize,
    /// The compensator's model error (%, `comp_mismatch`).
    pub mismatch_pct: f32,
    /// The protection's look-ahead (ms, `prot_lookahead_ms`): part of the latency.
    pub lookahead_ms: f32,
}

/// One processor pair per channel, for one key.
pub struct EngineSet {
    pub key: EngineKey,
    /// Which request built it (the slot ignores sets of older requests).
    pub generation: u64,
    pub channels: Vec<ChannelEngine>,
    /// The preset's stated Xmax (mm), NaN if none.
    pub xmax_mm: f32,
    /// Host samples of latency.
    pub latency_samples: u32,
}

/// Why [`build_engine_set`] could not build a set: the bundled preset did not load, or the
/// engine refused its model. Both name the preset file.
#[derive(Debug, thiserror::Error)]
pub enum BuildError {
    /// The bundled preset did not load (the error names its file and field).
    #[error(transparent)]
    Preset(#[from] PresetError),
    /// The engine refused the preset's model.
    #[error("{preset}: {source}")]
    Engine {
        /// The preset file.
        preset: &'static str,
        /// The engine's reason.
        #[source]
        source: EngineError,
    },
}

/// Builds an engine set. Allocates: never on the audio thread.
pub fn build_engine_set(
    key: EngineKey,
    generation: u64,
    controls: Controls,
    mode: OutputMode,
) -> Result<EngineSet, BuildError> {
    let mut speaker = key.preset.speaker()?;
    speaker.enclosure = key.enclosure.enclosure(&speaker);
    let cfg = processor_config(f64::from(key.sample_rate_hz), key.quality);
    let model = voicecoil::synthetic::mismatched(
        &speaker,
        (f64::from(key.mismatch_pct) * 1e-2).clamp(0.0, 0.1),
        7,
    );
    let mut channels = Vec::with_capacity(key.channels);
    for _ in 0..key.channels {
        channels.push(
            ChannelEngine::new(
                &speaker,
                &model,
                &cfg,
                controls,
                mode,
                key.max_block,
                f64::from(key.lookahead_ms),
            )
            .map_err(|source| BuildError::Engine {
                preset: key.preset.source().1,
                source,
            })?,
        );
    }
    let latency_samples = channels.first().map_or(0, |c| c.latency_samples() as u32);
    Ok(EngineSet {
        key,
        generation,
        channels,
        xmax_mm: speaker.xmax_m.map_or(f32::NAN, |x| (x * 1e3) as f32),
        latency_samples,
    })
}

/// A request to build an engine set.
#[derive(Clone, Copy, Debug)]
pub struct BuildRequest {
    pub key: EngineKey,
    pub generation: u64,
    pub controls: Controls,
    pub mode: OutputMode,
}

/// The hand-over queues, shared by the audio thread and the builder thread.
pub struct Mailbox {
    requests: ArrayQueue<BuildRequest>,
    ready: ArrayQueue<Box<EngineSet>>,
    retired: ArrayQueue<Box<EngineSet>>,
}

impl Default for Mailbox {
    fn default() -> Self {
        Mailbox {
            requests: ArrayQueue::new(QUEUE_CAPACITY),
            ready: ArrayQueue::new(QUEUE_CAPACITY),
            retired: ArrayQueue::new(QUEUE_CAPACITY),
        }
    }
}

impl Mailbox {
    /// Audio thread: asks for a build (a full queue drops the request; the slot repeats it
    /// after [`REQUEST_RETRY_S`]). Never allocates or blocks.
    pub fn request(&self, r: BuildRequest) {
        let _ = self.requests.force_push(r);
    }

    /// Builder thread: serves every pending request, then drops what was handed back.
    /// Only the newest request is built: the audio thread accepts nothing older.
    pub fn serve(&self) {
        let mut newest: Option<BuildRequest> = None;
        while let Some(r) = self.requests.pop() {
            if newest.is_none_or(|n| r.generation > n.generation) {
                newest = Some(r);
            }
        }
        if let Some(r) = newest {
            match build_engine_set(r.key, r.generation, r.controls, r.mode) {
                Ok(set) => self.deliver(Box::new(set)),
                Err(e) => nice_plug::nice_error!("voicecoil: cannot build the engine: {e}"),
            }
        }
        self.collect();
    }

    /// Background thread: offers a built set to the audio thread (dropped here if the queue is
    /// full, which only happens when requests outrun the audio thread).
    pub fn deliver(&self, set: Box<EngineSet>) {
        drop(self.ready.push(set));
    }

    /// Background thread: drops every set the audio thread handed back.
    pub fn collect(&self) {
        while let Some(set) = self.retired.pop() {
            drop(set);
        }
    }

    /// Any thread but the audio thread: drops undelivered sets and requests too (e.g. on
    /// re-activation).
    pub fn clear(&self) {
        while self.requests.pop().is_some() {}
        self.collect();
        while let Some(set) = self.ready.pop() {
            drop(set);
        }
    }
}

/// Real time: the delay from a change of driver, enclosure or quality to the start of its
/// crossfade (ms). The builder thread has this long, less the host's buffering, to build the
/// new set; when it makes it, the swap lands exactly this long after the change, so two
/// renders of the same automation are bit-identical (see [`SwapTiming`]).
pub const SWAP_DELAY_MS: f64 = 50.0;

/// When the engine set a change asks for is swapped in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SwapTiming {
    /// The host renders offline (CLAP `render` extension set to offline, VST3 `kOffline`):
    /// the set is built on the audio thread (allocating, which offline rendering allows) and
    /// its crossfade starts at the sample of the change, or at the end of a crossfade still
    /// running then. Always deterministic.
    Offline,
    /// Real time: the set is built on the builder thread and its crossfade starts exactly
    /// `delay_samples` after the change (or at the end of a crossfade still running then)
    /// when it was delivered by then: deterministic. A set delivered later starts at the
    /// first block after its delivery (counted by [`EngineSlot::late_swaps`]).
    Realtime { delay_samples: usize },
}

impl SwapTiming {
    /// The timing for a host that renders offline (`offline`) or in real time at
    /// `sample_rate_hz` (delay [`SWAP_DELAY_MS`]).
    pub fn new(offline: bool, sample_rate_hz: f64) -> SwapTiming {
        if offline {
            SwapTiming::Offline
        } else {
            SwapTiming::Realtime {
                delay_samples: (SWAP_DELAY_MS * 1e-3 * sample_rate_hz).round() as usize,
            }
        }
    }
}

/// What the audio thread must tell the host or the background thread after a block.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SlotEvents {
    /// The latency changed to this (host samples).
    pub latency_changed: Option<u32>,
    /// Sets were handed back: run [`Mailbox::collect`] in the background.
    pub collect: bool,
    /// A new set must be built for this key and generation (real time only).
    pub build: Option<(EngineKey, u64)>,
}

/// The audio thread's engines: the current set and, during a swap, the one fading out.
pub struct EngineSlot {
    mailbox: Arc<Mailbox>,
    timing: SwapTiming,
    current: Option<Box<EngineSet>>,
    fading_out: Option<Box<EngineSet>>,
    /// A delivered set, waiting for its swap to be due.
    waiting: Option<Box<EngineSet>>,
    /// A set the retired queue had no room for; retried every block.
    unretired: Option<Box<EngineSet>>,
    /// Samples into the swap, and its whole length: the new set's latency (it plays the old
    /// set alone meanwhile: the new one starts from rest and its first `latency` outputs are
    /// silence, so crossfading at once would dip the level for as long as the look-ahead)
    /// plus the crossfade proper (`fade_base`).
    fade_pos: usize,
    fade_len: usize,
    fade_delay: usize,
    fade_base: usize,
    /// Input fade-in length of the new set (samples).
    start_len: usize,
    /// The key and generation last requested.
    requested: Option<(EngineKey, u64)>,
    /// [`EngineSlot::clock`] when the pending request was made.
    requested_at: u64,
    /// Host samples processed since [`EngineSlot::install`].
    clock: u64,
    /// Samples processed since the request that has not arrived yet (a lost request, e.g. a
    /// full task queue, is repeated after [`REQUEST_RETRY_S`]).
    waiting_samples: usize,
    /// The largest generation ever issued (generations are never reused).
    last_generation: u64,
    /// Real-time sets delivered after their swap was due (since the activation).
    late_swaps: u32,
    /// Input copy and old-set output per channel during a fade.
    scratch: Vec<Vec<f32>>,
}

impl EngineSlot {
    /// An empty slot sharing `mailbox` with the background thread.
    pub fn new(mailbox: Arc<Mailbox>) -> EngineSlot {
        EngineSlot {
            mailbox,
            timing: SwapTiming::Offline,
            current: None,
            fading_out: None,
            waiting: None,
            unretired: None,
            fade_pos: 0,
            fade_len: 1,
            fade_delay: 0,
            fade_base: 1,
            start_len: 1,
            requested: None,
            requested_at: 0,
            clock: 0,
            waiting_samples: 0,
            last_generation: 0,
            late_swaps: 0,
            scratch: Vec::new(),
        }
    }

    /// Main thread (activation): installs `set` at once with the swap `timing` of this
    /// activation, dropping everything else here. Allocates the crossfade buffers.
    pub fn install(&mut self, set: EngineSet, timing: SwapTiming) {
        self.fading_out = None;
        self.waiting = None;
        self.unretired = None;
        self.mailbox.clear();
        let key = set.key;
        self.timing = timing;
        self.requested = Some((key, set.generation));
        self.requested_at = 0;
        self.clock = 0;
        self.waiting_samples = 0;
        self.late_swaps = 0;
        self.last_generation = self.last_generation.max(set.generation);
        self.fade_base =
            ((SWAP_FADE_MS * 1e-3 * f64::from(key.sample_rate_hz)).round() as usize).max(1);
        self.fade_len = self.fade_base;
        self.start_len =
            ((START_RAMP_MS * 1e-3 * f64::from(key.sample_rate_hz)).round() as usize).max(1);
        self.scratch = vec![vec![0.0; key.max_block.max(1)]; key.channels];
        self.current = Some(Box::new(set));
    }

    /// Main thread (re-activation keeping the current set): the swap timing of this
    /// activation.
    pub fn set_timing(&mut self, timing: SwapTiming) {
        self.timing = timing;
        self.late_swaps = 0;
    }

    /// The swap timing.
    pub fn timing(&self) -> SwapTiming {
        self.timing
    }

    /// The current set.
    pub fn current(&self) -> Option<&EngineSet> {
        self.current.as_deref()
    }

    /// The current set, mutable.
    pub fn current_mut(&mut self) -> Option<&mut EngineSet> {
        self.current.as_deref_mut()
    }

    /// Whether a swap crossfade is running.
    pub fn is_fading(&self) -> bool {
        self.fading_out.is_some()
    }

    /// The generation last requested (or installed).
    pub fn requested_generation(&self) -> u64 {
        self.requested.map_or(0, |r| r.1)
    }

    /// A generation never issued before (for a set built outside [`EngineSlot::process`]).
    pub fn next_generation(&self) -> u64 {
        self.last_generation + 1
    }

    /// Real-time swaps whose set was delivered after the swap was due (those landed later
    /// than [`SWAP_DELAY_MS`] after their change, at a sample that depends on scheduling).
    pub fn late_swaps(&self) -> u32 {
        self.late_swaps
    }

    /// Hands `set` back to be dropped off the audio thread (offline: dropped here); returns
    /// it if the queue is full.
    fn retire(&mut self, set: Box<EngineSet>, events: &mut SlotEvents) -> Option<Box<EngineSet>> {
        if self.timing == SwapTiming::Offline {
            drop(set);
            return None;
        }
        match self.mailbox.retired.push(set) {
            Ok(()) => {
                events.collect = true;
                None
            }
            Err(set) => Some(set),
        }
    }

    /// The clock sample at which the pending swap is due, if a swap is pending and (real
    /// time) its set has been delivered.
    fn swap_due(&self) -> Option<u64> {
        let (_, generation) = self.requested?;
        if self.current.as_ref().map(|c| c.generation) == Some(generation) {
            return None;
        }
        match self.timing {
            SwapTiming::Offline => Some(self.requested_at),
            SwapTiming::Realtime { delay_samples } => self
                .waiting
                .as_ref()
                .filter(|w| w.generation == generation)
                .map(|_| self.requested_at + delay_samples as u64),
        }
    }

    /// Starts the pending swap if it is due now and no crossfade runs. Offline, builds the
    /// set here (allocating).
    fn start_due_swap(&mut self, controls: &Controls, mode: OutputMode, events: &mut SlotEvents) {
        if self.fading_out.is_some() || self.unretired.is_some() {
            return;
        }
        if self.swap_due().is_none_or(|due| due > self.clock) {
            return;
        }
        let mut new = match (self.timing, self.requested) {
            (SwapTiming::Offline, Some((key, generation))) => {
                match build_engine_set(key, generation, *controls, mode) {
                    Ok(set) => Box::new(set),
                    Err(e) => {
                        nice_plug::nice_error!("voicecoil: cannot build the engine: {e}");
                        // Keep the current set until the parameters ask for another.
                        let current = self.current.as_ref().map(|c| c.generation);
                        if let Some(generation) = current {
                            self.requested = Some((key, generation));
                        }
                        return;
                    }
                }
            }
            _ => match self.waiting.take() {
                Some(set) => set,
                None => return,
            },
        };
        for ch in &mut new.channels {
            ch.reset(controls);
            ch.snap_mode(mode);
        }
        let old_latency = self.current.as_ref().map(|c| c.latency_samples);
        if old_latency != Some(new.latency_samples) {
            events.latency_changed = Some(new.latency_samples);
        }
        self.fade_delay = new.latency_samples as usize;
        self.fade_len = self.fade_delay + self.fade_base;
        self.fading_out = self.current.replace(new);
        self.fade_pos = 0;
    }

    /// Processes one block in place (`io[ch]`, all of length ≤ the announced maximum) with
    /// the engine set for `want` (requesting a build when `want` changed), crossfading to a
    /// new set at the sample [`SwapTiming`] gives (the block is split there). Never
    /// allocates, locks or drops a set in real time.
    pub fn process(
        &mut self,
        io: &mut [&mut [f32]],
        gain: &[f32],
        controls: &Controls,
        mode: OutputMode,
        want: EngineKey,
    ) -> SlotEvents {
        let mut events = SlotEvents::default();
        // 1. Hand back what could not be handed back before.
        if let Some(set) = self.unretired.take() {
            self.unretired = self.retire(set, &mut events);
        }
        // 2. Ask for the set `want` needs.
        let n = io.first().map_or(0, |c| c.len());
        let satisfied = self.current.as_ref().map(|c| c.generation) == self.requested.map(|r| r.1);
        let realtime = self.timing != SwapTiming::Offline;
        if satisfied || self.waiting.is_some() || !realtime {
            self.waiting_samples = 0;
        } else {
            self.waiting_samples += n;
        }
        let retry = self.waiting_samples as f64
            > REQUEST_RETRY_S
                * self
                    .requested
                    .map_or(48_000.0, |r| f64::from(r.0.sample_rate_hz));
        if self.requested.map(|r| r.0) != Some(want) || retry {
            let back_to_current = self
                .current
                .as_ref()
                .filter(|c| c.key == want && !retry)
                .map(|c| c.generation);
            if let Some(generation) = back_to_current {
                // Switched back before the other set arrived: keep playing the current one.
                self.requested = Some((want, generation));
            } else {
                self.last_generation += 1;
                self.requested = Some((want, self.last_generation));
                self.requested_at = self.clock;
                if realtime {
                    events.build = Some((want, self.last_generation));
                }
            }
            self.waiting_samples = 0;
        }
        // 3. Take delivered sets: the one of the pending request waits for its swap.
        while self.unretired.is_none() {
            let Some(set) = self.mailbox.ready.pop() else {
                break;
            };
            let fresh = Some(set.generation) == self.requested.map(|r| r.1)
                && set.key.channels == io.len()
                && set.key.max_block <= self.scratch.first().map_or(0, |s| s.len());
            if fresh {
                if let SwapTiming::Realtime { delay_samples } = self.timing {
                    if self.clock > self.requested_at + delay_samples as u64 {
                        self.late_swaps = self.late_swaps.saturating_add(1);
                    }
                }
                if let Some(old) = self.waiting.replace(set) {
                    self.unretired = self.retire(old, &mut events);
                }
            } else {
                self.unretired = self.retire(set, &mut events);
            }
        }
        let requested_generation = self.requested.map(|r| r.1);
        if self.unretired.is_none()
            && self
                .waiting
                .as_ref()
                .is_some_and(|w| Some(w.generation) != requested_generation)
        {
            // Superseded while it waited.
            if let Some(set) = self.waiting.take() {
                self.unretired = self.retire(set, &mut events);
            }
        }
        // 4. Run, in segments that end where a swap is due or a crossfade ends.
        let mut pos = 0;
        while pos < n {
            self.start_due_swap(controls, mode, &mut events);
            let mut end = n;
            if let Some(due) = self.swap_due() {
                if due > self.clock {
                    end = end.min(pos + usize::try_from(due - self.clock).unwrap_or(n));
                }
            }
            let fade_left = self.fade_len.saturating_sub(self.fade_pos);
            if self.fading_out.is_some() && fade_left > 0 {
                end = end.min(pos + fade_left);
            }
            self.run(io, &gain[pos..end], pos..end, controls, mode);
            self.clock += (end - pos) as u64;
            pos = end;
            if self.fading_out.is_some()
                && self.fade_pos >= self.fade_len
                && self.unretired.is_none()
            {
                if let Some(old) = self.fading_out.take() {
                    self.unretired = self.retire(old, &mut events);
                }
            }
        }
        events
    }

    /// Runs the samples `r` of every channel of `io` through the current set (crossfading
    /// from the old one during a swap).
    fn run(
        &mut self,
        io: &mut [&mut [f32]],
        gain: &[f32],
        r: std::ops::Range<usize>,
        controls: &Controls,
        mode: OutputMode,
    ) {
        let Some(cur) = self.current.as_deref_mut() else {
            return;
        };
        match self.fading_out.as_deref_mut() {
            None => {
                for ch in cur.channels.iter_mut() {
                    ch.apply(controls);
                }
                if let ([a, b], [io_a, io_b]) = (&mut cur.channels[..], &mut io[..]) {
                    // Stereo: both speakers step as one pair (the same result, less CPU).
                    let (io_a, io_b) = (&mut io_a[r.clone()], &mut io_b[r]);
                    ChannelEngine::process_pair(a, b, io_a, io_b, gain, mode);
                } else {
                    for (ch, buf) in cur.channels.iter_mut().zip(io.iter_mut()) {
                        ch.process(&mut buf[r.clone()], gain, mode);
                    }
                }
            }
            Some(old) => {
                let n = r.len();
                for ((k, buf), old_buf) in io.iter_mut().enumerate().zip(self.scratch.iter_mut()) {
                    let buf = &mut buf[r.clone()];
                    let old_buf = &mut old_buf[..n];
                    old_buf.copy_from_slice(buf);
                    old.channels[k].apply(controls);
                    old.channels[k].process(old_buf, gain, mode);
                    // The new set starts from rest: raise its input, no voltage step.
                    for (j, x) in buf.iter_mut().enumerate() {
                        let t = (self.fade_pos + j) as f64 / self.start_len as f64;
                        if t >= 1.0 {
                            break;
                        }
                        *x = (f64::from(*x) * raised_cosine(t)) as f32;
                    }
                    cur.channels[k].apply(controls);
                    cur.channels[k].process(buf, gain, mode);
                    for (j, (y, y_old)) in buf.iter_mut().zip(old_buf.iter()).enumerate() {
                        let into = (self.fade_pos + j + 1).saturating_sub(self.fade_delay);
                        let w = raised_cosine(into as f64 / self.fade_base as f64);
                        *y = (w * f64::from(*y) + (1.0 - w) * f64::from(*y_old)) as f32;
                    }
                }
                self.fade_pos += n;
            }
        }
    }
}

/// The plugin's builder thread: serves its [`Mailbox`] every [`BUILDER_POLL_MS`] until
/// dropped (which stops and joins it, then drops whatever is left in the mailbox).
pub struct Builder {
    stop: Arc<std::sync::atomic::AtomicBool>,
    handle: Option<std::thread::JoinHandle<()>>,
}

impl Builder {
    /// Starts the thread. Allocates: main thread only.
    pub fn start(mailbox: Arc<Mailbox>) -> std::io::Result<Builder> {
        use std::sync::atomic::{AtomicBool, Ordering};
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        let handle = std::thread::Builder::new()
            .name("voicecoil-builder".into())
            .spawn(move || {
                while !flag.load(Ordering::Acquire) {
                    mailbox.serve();
                    std::thread::sleep(std::time::Duration::from_millis(BUILDER_POLL_MS));
                }
                mailbox.clear();
            })?;
        Ok(Builder {
            stop,
            handle: Some(handle),
        })
    }
}

impl Drop for Builder {
    fn drop(&mut self) {
        self.stop.store(true, std::sync::atomic::Ordering::Release);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}
