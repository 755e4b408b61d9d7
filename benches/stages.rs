//! What the drive stages cost against the engine they feed (issues 15 and 16): ns per host
//! sample at 48 kHz on one core of the engine alone (default configuration: auto
//! oversampling, every output), of the protection stage (nonlinear predictor, and the linear
//! baseline), and of the compensator; and the ratio of the staged engine (stage + engine) to
//! the engine alone, which is what the issues' targets bound (protection ≤ 2.2×,
//! compensation ≤ 2×). The drive is 5 s of pink noise (20 Hz – 2 kHz) 12 dB above the level
//! at which each driver first passes its excursion limit (docs/protection.md), so the
//! protection works as hard as in its acceptance runs.
//! Run: `cargo bench --bench stages`. Not a test: nothing is asserted. Each figure is the
//! fastest of [`RUNS`] runs with the median beside it; the stages' runs alternate with the
//! engine's, so all see the same machine.

use std::time::Instant;
use voicecoil::engine::compensate::{CompensateSettings, Compensator};
use voicecoil::engine::protect::{ProtectSettings, Protector};
use voicecoil::engine::{render_offline, ProcessorConfig};
use voicecoil::model::{Speaker, Strengths};
use voicecoil::stimulus::Stimulus;

const FS: f64 = 48_000.0;
const RUNS: usize = 5;
const SECONDS: f64 = 5.0;

fn best_median(mut t: Vec<f64>) -> (f64, f64) {
    t.sort_by(f64::total_cmp);
    (t[0], t[t.len() / 2])
}

fn ns(t: f64, n: usize) -> f64 {
    t / n as f64 * 1e9
}

fn main() {
    println!("| driver | engine ns/sample | protection (nonlinear) ns/sample | protected / engine | protection (linear) ns/sample | compensator ns/sample | compensated / engine |");
    println!("|---|---|---|---|---|---|---|");
    // (preset, pink noise V rms 12 dB over the limit, limit): the levels of docs/protection.md.
    for (preset, v_rms, x_mm) in [("driver-a", 11.0, 4.0), ("driver-b", 14.7, 8.0)] {
        let spk =
            Speaker::from_preset_file(std::path::Path::new(&format!("presets/{preset}.toml")))
                .unwrap();
        let drive = Stimulus::parse(&format!("pink {v_rms}Vrms 20Hz..2kHz"))
            .unwrap()
            .render(FS, (SECONDS * FS) as usize);
        let n = drive.len();
        let cfg = ProcessorConfig::new(FS);
        let settings = ProtectSettings::parse(&format!("x={x_mm}mm")).unwrap();
        let mut out = vec![0.0f32; n];
        let (mut engine, mut prot, mut lin, mut comp) = (vec![], vec![], vec![], vec![]);
        for _ in 0..RUNS {
            let t = Instant::now();
            std::hint::black_box(render_offline(&spk, &cfg, Strengths::all(), &drive).unwrap());
            engine.push(t.elapsed().as_secs_f64());

            let mut p = Protector::new(&spk, Strengths::all(), FS, &settings).unwrap();
            let t = Instant::now();
            for (i, o) in drive.chunks(64).zip(out.chunks_mut(64)) {
                p.process(i, o);
            }
            prot.push(t.elapsed().as_secs_f64());

            let mut p = Protector::linear(&spk, FS, &settings).unwrap();
            let t = Instant::now();
            for (i, o) in drive.chunks(64).zip(out.chunks_mut(64)) {
                p.process(i, o);
            }
            lin.push(t.elapsed().as_secs_f64());

            let c_settings = CompensateSettings::default();
            let mut c = Compensator::new(&spk, Strengths::all(), &cfg, &c_settings).unwrap();
            let t = Instant::now();
            for (i, o) in drive.chunks(64).zip(out.chunks_mut(64)) {
                c.process(i, o);
            }
            comp.push(t.elapsed().as_secs_f64());
        }
        let (e, em) = best_median(engine);
        let (p, pm) = best_median(prot);
        let (l, lm) = best_median(lin);
        let (c, cm) = best_median(comp);
        println!(
            "| {preset} | {:.0} ({:.0}) | {:.0} ({:.0}) | {:.2} | {:.0} ({:.0}) | {:.0} ({:.0}) | {:.2} |",
            ns(e, n),
            ns(em, n),
            ns(p, n),
            ns(pm, n),
            (e + p) / e,
            ns(l, n),
            ns(lm, n),
            ns(c, n),
            ns(cm, n),
            (e + c) / e
        );
    }
}
