//! `render` in bounded memory (issue 12): the streaming pipeline that `voicecoil render` runs
//! (a stimulus sample by sample → [`render_stream`] → [`BundleWriter`]) holds the same heap
//! whether it renders one second or ten, and writes exactly what the in-memory render gives.
//! Peak heap is measured by a counting allocator, not by wall clock or RSS. And `render`
//! writes atomically (issue 13, class 5): a run that fails half-way leaves the older bundle
//! as it was, and no temporary file.

use std::alloc::{GlobalAlloc, Layout, System};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use voicecoil::engine::{render_offline, render_stream, Processor, ProcessorConfig, STREAM_BLOCK};
use voicecoil::measurement::{
    frame_values, rendered_setup, Bundle, BundleWriter, Quantity, FRAME_QUANTITIES,
};
use voicecoil::model::{Speaker, Strengths};
use voicecoil::stimulus::{Stimulus, PINK_PERIOD};

/// Live heap bytes and their peak since the last [`measure`] began (all threads).
struct Counting;
static LIVE: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);
static ARMED: AtomicBool = AtomicBool::new(false);

fn grew(bytes: usize) {
    let live = LIVE.fetch_add(bytes, Ordering::Relaxed) + bytes;
    if ARMED.load(Ordering::Relaxed) {
        PEAK.fetch_max(live, Ordering::Relaxed);
    }
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        grew(l.size());
        System.alloc(l)
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        LIVE.fetch_sub(l.size(), Ordering::Relaxed);
        System.dealloc(p, l)
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        LIVE.fetch_sub(l.size(), Ordering::Relaxed);
        grew(n);
        System.realloc(p, l, n)
    }
}
#[global_allocator]
static ALLOC: Counting = Counting;

/// Runs `f`; returns its result and the peak heap above what was live when it began.
fn measure<T>(f: impl FnOnce() -> T) -> (T, usize) {
    let base = LIVE.load(Ordering::Relaxed);
    PEAK.store(base, Ordering::Relaxed);
    ARMED.store(true, Ordering::Relaxed);
    let out = f();
    ARMED.store(false, Ordering::Relaxed);
    (out, PEAK.load(Ordering::Relaxed).saturating_sub(base))
}

const FS: u32 = 48_000;

fn speaker() -> Speaker {
    Speaker::from_preset_file(std::path::Path::new("presets/driver-a.toml")).unwrap()
}

/// The render of `voicecoil render --stimulus "sine 70Hz 15V" --oversampling 1` into a bundle
/// at `out`; returns the frames written.
fn stream_to_bundle(speaker: &Speaker, seconds: f64, out: &std::path::Path) -> usize {
    stream_stimulus(
        speaker,
        "sine 70Hz 15V",
        (seconds * FS as f64) as usize,
        out,
    )
}

/// [`stream_to_bundle`] of `total` samples of `stimulus`, taken as `render` takes it
/// ([`Stimulus::samples`]).
fn stream_stimulus(
    speaker: &Speaker,
    stimulus: &str,
    total: usize,
    out: &std::path::Path,
) -> usize {
    let stim = Stimulus::parse(stimulus).unwrap();
    let mut cfg = ProcessorConfig::new(FS as f64);
    cfg.oversampling = voicecoil::engine::Oversampling::Factor(1);
    cfg.propagation_delay = true;
    let mut p = Processor::new(speaker, &cfg).unwrap();
    p.set_strengths(Strengths::all());
    p.snap_controls();
    let mut w = BundleWriter::create(
        out,
        "memory",
        FS,
        rendered_setup(speaker),
        &FRAME_QUANTITIES,
    )
    .unwrap();
    let mut samples = stim.samples(FS as f64, total);
    let source = |buf: &mut [f32]| Ok::<usize, String>(samples.fill(buf));
    render_stream(&mut p, source, |_, frames| {
        frames
            .iter()
            .try_for_each(|f| w.push(&frame_values(f)))
            .map_err(|e| e.to_string())
    })
    .unwrap();
    w.finish(None).unwrap()
}

/// The heap counters are global: the tests of this file run one at a time.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn out_dir(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Pink noise exists only as a whole period (one inverse FFT): one and a half periods take
/// the heap of one (the period is held, not the signal; collecting the output would take
/// 6 × 4 B per sample more), and the repeated half is the first half again.
#[test]
fn long_pink_noise_repeats_its_period_in_the_memory_of_one() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let spk = speaker();
    let d = out_dir("render_memory_pink");
    let pink = "pink 3Vrms 20Hz..2kHz fade 0ms";
    let p = PINK_PERIOD;
    let (_, one) = measure(|| stream_stimulus(&spk, pink, p, &d.join("one.toml")));
    let (n, more) = measure(|| stream_stimulus(&spk, pink, p + p / 2, &d.join("more.toml")));
    assert_eq!(n, p + p / 2);
    assert!(
        more <= one + 16 * 1024,
        "peak heap {more} B for 1.5 periods vs {one} B for one"
    );
    let volts = Stimulus::parse(pink).unwrap().render(FS as f64, p + 1000);
    assert_eq!(volts[p..], volts[..1000]);
}

/// Ten times the duration, the same peak heap (within a few kilobytes of bookkeeping): a
/// render that collected its output (or its input) would need 10 × 48,000 × 6 values more.
#[test]
fn streaming_render_memory_does_not_grow_with_duration() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let spk = speaker();
    let d = out_dir("render_memory");
    let (n1, short) = measure(|| stream_to_bundle(&spk, 1.0, &d.join("short.toml")));
    let (n10, long) = measure(|| stream_to_bundle(&spk, 10.0, &d.join("long.toml")));
    assert_eq!((n1, n10), (48_000, 480_000));
    let per_second_if_collected = 48_000 * 6 * std::mem::size_of::<f32>();
    assert!(
        long <= short + 16 * 1024,
        "peak heap {long} B for 10 s vs {short} B for 1 s"
    );
    assert!(
        short < per_second_if_collected,
        "1 s already holds {short} B: the output is being collected"
    );
    // No temporary file is left beside the bundle.
    let left: Vec<_> = std::fs::read_dir(&d)
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".tmp"))
        .collect();
    assert!(left.is_empty(), "{left:?}");
}

/// What streams to disk is the in-memory render (latency removed, every frame, every
/// signal), sample for sample at the WAV's float precision, across several stream blocks.
#[test]
fn streamed_bundle_equals_the_in_memory_render() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let spk = speaker();
    let d = out_dir("render_memory_equal");
    let seconds = 2.5 * STREAM_BLOCK as f64 / FS as f64;
    let n = stream_to_bundle(&spk, seconds, &d.join("b.toml"));
    let b = Bundle::read(d.join("b.toml")).unwrap();
    assert_eq!(b.len(), n);
    let stim = Stimulus::parse("sine 70Hz 15V").unwrap();
    let volts = stim.render(FS as f64, n);
    let mut cfg = ProcessorConfig::new(FS as f64);
    cfg.oversampling = voicecoil::engine::Oversampling::Factor(1);
    cfg.propagation_delay = true;
    let frames = render_offline(&spk, &cfg, Strengths::all(), &volts).unwrap();
    for (k, q) in FRAME_QUANTITIES.iter().enumerate() {
        let got = b.signal(*q).unwrap();
        let differ = frames
            .iter()
            .zip(got)
            .filter(|(f, g)| frame_values(f)[k] as f32 as f64 != **g)
            .count();
        assert_eq!(differ, 0, "{q:?}: {differ} samples differ");
    }
    let i = b.signal(Quantity::Current).unwrap();
    assert!(
        i.iter().any(|v| v.abs() > 1.0),
        "a real current was rendered"
    );
}

/// A render that fails after it has started writing (a NaN in the middle of the input WAV)
/// must leave the previous bundle byte for byte, and nothing else, in the folder.
#[test]
fn a_failed_render_leaves_the_previous_bundle_intact() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let d = out_dir("render_atomic");
    let voicecoil = |args: &[&str]| {
        std::process::Command::new(env!("CARGO_BIN_EXE_voicecoil"))
            .args(args)
            .output()
            .unwrap()
    };
    let out = d.join("run.toml");
    let out_s = out.to_str().unwrap();
    let good = voicecoil(&[
        "render",
        "--preset",
        "presets/driver-b.toml",
        "--stimulus",
        "sine 50Hz 2V",
        "--seconds",
        "0.5",
        "--out",
        out_s,
    ]);
    assert!(
        good.status.success(),
        "{}",
        String::from_utf8_lossy(&good.stderr)
    );
    let before = (
        std::fs::read(&out).unwrap(),
        std::fs::read(d.join("run.wav")).unwrap(),
    );
    // 3 stream blocks of a float WAV, a NaN in the second.
    let bad_wav = d.join("bad.wav");
    let spec = hound::WavSpec {
        channels: 1,
        sample_rate: 48_000,
        bits_per_sample: 32,
        sample_format: hound::SampleFormat::Float,
    };
    let mut w = hound::WavWriter::create(&bad_wav, spec).unwrap();
    for k in 0..3 * STREAM_BLOCK {
        let v = if k == STREAM_BLOCK + 7 { f32::NAN } else { 0.1 };
        w.write_sample(v).unwrap();
    }
    w.finalize().unwrap();
    let bad = voicecoil(&[
        "render",
        "--preset",
        "presets/driver-b.toml",
        "--input",
        bad_wav.to_str().unwrap(),
        "--out",
        out_s,
    ]);
    assert!(!bad.status.success());
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(
        err.contains("bad.wav") && err.contains("not finite"),
        "{err}"
    );
    let after = (
        std::fs::read(&out).unwrap(),
        std::fs::read(d.join("run.wav")).unwrap(),
    );
    assert!(before == after, "the previous bundle was changed");
    let mut names: Vec<String> = std::fs::read_dir(&d)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(names, ["bad.wav", "run.toml", "run.wav"]);
    // A folder as --out is refused, not written beside.
    let dir = voicecoil(&[
        "render",
        "--preset",
        "presets/driver-b.toml",
        "--stimulus",
        "sine 50Hz 2V",
        "--out",
        &format!("{}/", d.display()),
    ]);
    assert!(!dir.status.success());
    assert!(String::from_utf8_lossy(&dir.stderr).contains("directory"));
}
