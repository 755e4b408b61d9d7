//! A probe of how fast this machine runs right now, printed by the benchmarks beside their
//! timings. On a shared VM the clock, the neighbours and a busy hyperthread sibling change the
//! speed from minute to minute (1.5–2× here), so two bench tables can only be compared when
//! their probes agree.

use std::hint::black_box;
use std::time::Instant;

/// Independent addition chains: enough to keep every floating-point adder busy, so that the
/// probe, like the engine's loop, measures throughput (which a busy sibling thread takes away)
/// rather than latency alone.
const CHAINS: usize = 32;
/// Additions per chain per run.
const ROUNDS: u64 = 5_000_000;

/// Nanoseconds per f64 addition over [`CHAINS`] independent chains, best of three runs.
/// Takes about 0.2–0.5 s; not for the audio thread.
pub fn add_throughput_ns() -> f64 {
    let mut best = f64::INFINITY;
    for _ in 0..3 {
        let step = black_box(1e-9);
        let mut x = black_box([1.0f64; CHAINS]);
        let start = Instant::now();
        for _ in 0..ROUNDS {
            for v in &mut x {
                *v += step;
            }
        }
        let elapsed = start.elapsed().as_secs_f64();
        black_box(x);
        best = best.min(elapsed / (ROUNDS * CHAINS as u64) as f64 * 1e9);
    }
    best
}

/// CPU time of this process (user + system), s, from /proc (Linux); NaN elsewhere.
pub fn cpu_time_s() -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/self/stat") else {
        return f64::NAN;
    };
    // Fields after the parenthesised command name; utime and stime are 14 and 15.
    let rest = stat.rsplit(')').next().unwrap_or("");
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks = |i: usize| {
        f.get(i)
            .and_then(|v| v.parse::<f64>().ok())
            .unwrap_or(f64::NAN)
    };
    (ticks(11) + ticks(12)) / 100.0
}
