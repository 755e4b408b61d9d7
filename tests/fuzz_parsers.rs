//! Property-based fuzzing of every parser that reads a user's file (issue 13): preset TOML,
//! bundle manifest, WAV headers and data, distortion CSV. Inputs are valid files mutated
//! (lines deleted, values replaced by extremes, bytes flipped, truncated, huge claimed sizes,
//! odd sample formats). The properties: no panic, no hang (every case returns), no single
//! allocation beyond [`MAX_ALLOCATION`], and what is accepted is usable (a loaded preset
//! validates and builds a processor or is refused by it with an error).
//!
//! `cargo test --test fuzz_parsers` runs a bounded number of cases per target (a few
//! seconds); a longer run: `VOICECOIL_FUZZ_CASES=50000 cargo test --test fuzz_parsers`
//! (documented in `docs/bad-input.md`).

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::path::{Path, PathBuf};

use proptest::prelude::*;
use proptest::test_runner::{Config, TestRunner};
use voicecoil::compare::distortion_csv::DistortionCurves;
use voicecoil::engine::{Processor, ProcessorConfig};
use voicecoil::measurement::{read_drive_wav, Bundle, Quantity};
use voicecoil::model::Speaker;

/// Largest single allocation any parse may make (bytes): the inputs are a few kB, so this
/// is generous; a header's claimed size must never be allocated up front.
const MAX_ALLOCATION: usize = 64 << 20;

struct Largest;
thread_local! {
    static ARMED: Cell<bool> = const { Cell::new(false) };
    static LARGEST: Cell<usize> = const { Cell::new(0) };
}
fn note(size: usize) {
    // `try_with`: the allocator may run while thread-locals are torn down.
    let _ = ARMED.try_with(|a| {
        if a.get() {
            let _ = LARGEST.try_with(|l| l.set(l.get().max(size)));
        }
    });
}
unsafe impl GlobalAlloc for Largest {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        note(l.size());
        System.alloc(l)
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        System.dealloc(p, l)
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        note(n);
        System.realloc(p, l, n)
    }
}
#[global_allocator]
static ALLOC: Largest = Largest;

/// Runs `f` and returns its result and the largest single allocation it made (bytes).
fn largest_allocation<T>(f: impl FnOnce() -> T) -> (T, usize) {
    LARGEST.with(|l| l.set(0));
    ARMED.with(|a| a.set(true));
    let r = f();
    ARMED.with(|a| a.set(false));
    (r, LARGEST.with(|l| l.get()))
}

/// Cases per target: `VOICECOIL_FUZZ_CASES` or `default`.
fn runner(default: u32) -> TestRunner {
    let cases = std::env::var("VOICECOIL_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default);
    TestRunner::new(Config {
        cases,
        failure_persistence: None,
        ..Config::default()
    })
}

fn scratch(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join("fuzz")
        .join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Values that break parsers and models: extremes, non-finite, zero, negative, odd text.
fn nasty_value() -> impl Strategy<Value = String> {
    prop_oneof![
        Just("0".to_string()),
        Just("-1".to_string()),
        Just("1e-300".to_string()),
        Just("1e300".to_string()),
        Just("1.7976931348623157e308".to_string()),
        Just("nan".to_string()),
        Just("inf".to_string()),
        Just("-inf".to_string()),
        Just("\"text\"".to_string()),
        Just("[]".to_string()),
        Just("[1, 2".to_string()),
        Just("{}".to_string()),
        Just("4294967296".to_string()),
        Just("-4294967296".to_string()),
        Just("18446744073709551616".to_string()),
        any::<f64>().prop_map(|v| format!("{v:e}")),
        any::<i64>().prop_map(|v| v.to_string()),
        "[ -~]{0,12}",
    ]
}

/// One edit of a text file.
#[derive(Clone, Debug)]
enum Edit {
    /// Replace the value of line `n` (after its `=`) by this text.
    Value(usize, String),
    /// Delete line `n`.
    Delete(usize),
    /// Duplicate line `n`.
    Duplicate(usize),
    /// Insert this text at byte fraction `f`.
    Insert(f64, String),
    /// Cut the text at byte fraction `f`.
    Truncate(f64),
}

fn edit() -> impl Strategy<Value = Edit> {
    prop_oneof![
        4 => (any::<usize>(), nasty_value()).prop_map(|(n, v)| Edit::Value(n, v)),
        2 => any::<usize>().prop_map(Edit::Delete),
        1 => any::<usize>().prop_map(Edit::Duplicate),
        1 => (0.0..1.0f64, "[ -~\n]{0,16}").prop_map(|(f, t)| Edit::Insert(f, t)),
        1 => (0.0..1.0f64).prop_map(Edit::Truncate),
    ]
}

fn boundary(text: &str, fraction: f64) -> usize {
    let mut k = (fraction * text.len() as f64) as usize;
    while !text.is_char_boundary(k) {
        k -= 1;
    }
    k
}

fn apply(text: &str, edits: &[Edit]) -> String {
    let mut t = text.to_string();
    for e in edits {
        let mut lines: Vec<String> = t.lines().map(str::to_string).collect();
        let n = lines.len().max(1);
        match e {
            Edit::Value(k, v) => {
                if let Some(line) = lines.get_mut(k % n) {
                    if let Some((key, _)) = line.split_once('=') {
                        *line = format!("{key}= {v}");
                    }
                }
                t = lines.join("\n");
            }
            Edit::Delete(k) => {
                if !lines.is_empty() {
                    lines.remove(k % n);
                }
                t = lines.join("\n");
            }
            Edit::Duplicate(k) => {
                if let Some(line) = lines.get(k % n).cloned() {
                    lines.insert(k % n, line);
                }
                t = lines.join("\n");
            }
            Edit::Insert(f, s) => {
                let at = boundary(&t, *f);
                t.insert_str(at, s);
            }
            Edit::Truncate(f) => {
                let at = boundary(&t, *f);
                t.truncate(at);
            }
        }
    }
    t
}

fn preset_text(name: &str) -> String {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("presets")
        .join(format!("{name}.toml"));
    std::fs::read_to_string(p).unwrap()
}

#[test]
fn preset_parser_never_panics_and_what_it_accepts_is_usable() {
    let texts = [
        preset_text("driver-a"),
        preset_text("driver-b"),
        preset_text("tweeter"),
    ];
    let built = Cell::new(0usize);
    runner(1500)
        .run(
            &(0..texts.len(), prop::collection::vec(edit(), 1..4)),
            |(which, edits)| {
                let text = apply(&texts[which], &edits);
                let (result, largest) =
                    largest_allocation(|| Speaker::from_preset_str(&text, "fuzz.toml"));
                prop_assert!(largest < MAX_ALLOCATION, "allocated {largest} bytes");
                if let Ok(s) = result {
                    prop_assert!(s.validate().is_ok(), "accepted but invalid: {edits:?}");
                    // Building a processor costs ~1 ms: every tenth accepted preset.
                    built.set(built.get() + 1);
                    if built.get() % 10 == 0 {
                        let _ = Processor::new(&s, &ProcessorConfig::new(48_000.0));
                    }
                }
                Ok(())
            },
        )
        .unwrap();
}

/// A valid manifest of two mono WAVs (voltage, current) in `dir`; returns its text.
fn manifest_fixture(dir: &Path) -> String {
    let mut b = Bundle::new("fixture", 48_000);
    b.push(Quantity::Voltage, vec![0.1; 64])
        .push(Quantity::Current, vec![0.01; 64]);
    b.write(dir.join("fixture.toml")).unwrap();
    std::fs::read_to_string(dir.join("fixture.toml")).unwrap()
}

#[test]
fn manifest_parser_never_panics() {
    let dir = scratch("manifest");
    let text = manifest_fixture(&dir);
    let path = dir.join("case.toml");
    runner(1500)
        .run(&prop::collection::vec(edit(), 1..4), |edits| {
            std::fs::write(&path, apply(&text, &edits)).unwrap();
            let (result, largest) = largest_allocation(|| Bundle::read(&path));
            prop_assert!(largest < MAX_ALLOCATION, "allocated {largest} bytes");
            if let Ok(b) = result {
                prop_assert!(b.validate(&path).is_ok());
            }
            Ok(())
        })
        .unwrap();
}

/// A RIFF/WAVE file from its header fields, data bytes and optional extra chunk.
#[derive(Clone, Debug)]
struct WavCase {
    format_tag: u16,
    channels: u16,
    sample_rate: u32,
    bits: u16,
    block_align: u16,
    /// The data chunk's claimed size; `None`: the true size.
    claimed_data: Option<u32>,
    data: Vec<u8>,
    /// An unknown chunk before `data`, with a claimed size.
    extra_chunk: Option<u32>,
    /// Keep only this fraction of the file.
    keep: f64,
}

impl WavCase {
    fn bytes(&self) -> Vec<u8> {
        let mut fmt = Vec::new();
        fmt.extend_from_slice(&self.format_tag.to_le_bytes());
        fmt.extend_from_slice(&self.channels.to_le_bytes());
        fmt.extend_from_slice(&self.sample_rate.to_le_bytes());
        let byte_rate = self.sample_rate.wrapping_mul(u32::from(self.block_align));
        fmt.extend_from_slice(&byte_rate.to_le_bytes());
        fmt.extend_from_slice(&self.block_align.to_le_bytes());
        fmt.extend_from_slice(&self.bits.to_le_bytes());
        let mut body = b"WAVE".to_vec();
        body.extend_from_slice(b"fmt ");
        body.extend_from_slice(&(fmt.len() as u32).to_le_bytes());
        body.extend_from_slice(&fmt);
        if let Some(size) = self.extra_chunk {
            body.extend_from_slice(b"LIST");
            body.extend_from_slice(&size.to_le_bytes());
            body.extend_from_slice(&[0u8; 8]);
        }
        body.extend_from_slice(b"data");
        let size = self.claimed_data.unwrap_or(self.data.len() as u32);
        body.extend_from_slice(&size.to_le_bytes());
        body.extend_from_slice(&self.data);
        let mut file = b"RIFF".to_vec();
        file.extend_from_slice(&(body.len() as u32).to_le_bytes());
        file.extend_from_slice(&body);
        let keep = (self.keep * file.len() as f64).ceil() as usize;
        file.truncate(keep.max(1));
        file
    }
}

fn wav_case() -> impl Strategy<Value = WavCase> {
    let format_tag = prop_oneof![Just(1u16), Just(3u16), Just(0xFFFEu16), any::<u16>()];
    let channels = prop_oneof![Just(1u16), Just(2u16), Just(0u16), any::<u16>()];
    let rate = prop_oneof![Just(48_000u32), Just(0u32), Just(u32::MAX), any::<u32>()];
    let bits = prop_oneof![
        Just(16u16),
        Just(24u16),
        Just(32u16),
        Just(8u16),
        Just(0u16),
        any::<u16>()
    ];
    let claimed = prop_oneof![
        2 => Just(None),
        1 => Just(Some(u32::MAX)),
        1 => any::<u32>().prop_map(Some),
    ];
    let extra = prop_oneof![
        3 => Just(None),
        1 => Just(Some(u32::MAX)),
        1 => any::<u32>().prop_map(Some),
    ];
    (
        format_tag,
        channels,
        rate,
        bits,
        any::<u16>(),
        claimed,
        prop::collection::vec(any::<u8>(), 0..256),
        extra,
        prop_oneof![3 => Just(1.0f64), 1 => 0.0..1.0f64],
    )
        .prop_map(
            |(format_tag, channels, sample_rate, bits, align, claimed_data, data, extra, keep)| {
                // Mostly a consistent block align, sometimes anything.
                let block_align = if align % 4 == 0 {
                    channels.wrapping_mul(bits / 8)
                } else {
                    align
                };
                WavCase {
                    format_tag,
                    channels,
                    sample_rate,
                    bits,
                    block_align,
                    claimed_data,
                    data,
                    extra_chunk: extra,
                    keep,
                }
            },
        )
}

#[test]
fn wav_readers_never_panic_nor_allocate_what_a_header_claims() {
    let dir = scratch("wav");
    let wav = dir.join("case.wav");
    let manifest = dir.join("case.toml");
    std::fs::write(
        &manifest,
        "format = \"speaker-measurement/1\"\nname = \"w\"\nsample_rate = 48000\n\
         [[signal]]\nquantity = \"voltage\"\nfile = \"case.wav\"\nunit = \"V\"\nchannel = 0\n",
    )
    .unwrap();
    runner(2000)
        .run(&wav_case(), |case| {
            std::fs::write(&wav, case.bytes()).unwrap();
            let ((bundle, drive), largest) =
                largest_allocation(|| (Bundle::read(&manifest), read_drive_wav(&wav)));
            prop_assert!(largest < MAX_ALLOCATION, "allocated {largest} bytes");
            if let Ok(b) = bundle {
                prop_assert!(b
                    .signal(Quantity::Voltage)
                    .unwrap()
                    .iter()
                    .all(|v| v.is_finite()));
            }
            if let Ok((samples, _, _)) = drive {
                prop_assert!(samples.iter().all(|v| v.is_finite()));
            }
            Ok(())
        })
        .unwrap();
}

fn csv_cell() -> impl Strategy<Value = String> {
    prop_oneof![
        Just(String::new()),
        Just("100".to_string()),
        Just("0".to_string()),
        Just("-50".to_string()),
        Just("nan".to_string()),
        Just("inf".to_string()),
        Just("1e308".to_string()),
        Just("1e-320".to_string()),
        Just("%".to_string()),
        Just("dB".to_string()),
        Just("HD2".to_string()),
        Just("88dB".to_string()),
        Just("\"a,b\"".to_string()),
        any::<f64>().prop_map(|v| v.to_string()),
        "[ -~]{0,8}",
    ]
}

#[test]
fn distortion_csv_parser_never_panics() {
    let headers = [
        "freq_hz,curve,value,unit,level,voltage",
        "freq_hz,HD2_dB,HD3_%,THD_pct",
        "freq_hz,component,value",
        "f_hz,x",
        "",
    ];
    runner(3000)
        .run(
            &(
                0..headers.len(),
                prop::collection::vec(prop::collection::vec(csv_cell(), 0..8), 0..12),
            ),
            |(h, rows)| {
                let mut text = headers[h].to_string();
                for r in &rows {
                    text.push('\n');
                    text.push_str(&r.join(","));
                }
                let (result, largest) =
                    largest_allocation(|| DistortionCurves::parse(&text, "fuzz.csv", "88dB"));
                prop_assert!(largest < MAX_ALLOCATION, "allocated {largest} bytes");
                if let Ok(c) = result {
                    for p in &c.points {
                        prop_assert!(p.freq_hz.is_finite() && p.freq_hz > 0.0, "{text}");
                        prop_assert!(p.value_db.is_finite(), "{text}");
                    }
                    prop_assert!(c
                        .level_voltage_v_rms
                        .values()
                        .all(|v| v.is_finite() && *v > 0.0));
                }
                Ok(())
            },
        )
        .unwrap();
}
