//! The table of docs/protection.md: both paper drivers on 20 s of pink noise 12 dB above the
//! level at which they first pass their limit, protected with a given look-ahead, the peak
//! excursion of the engine fed with the protected drive, the RMS given away, the deepest dip
//! and the cost of the stage. Run: `cargo run --release --example protect_look -- 10` (ms).

use std::time::Instant;
use voicecoil::engine::protect::{ProtectSettings, Protector};
use voicecoil::engine::{render_offline, ProcessorConfig};
use voicecoil::model::{Speaker, Strengths};
use voicecoil::stimulus::Stimulus;

const FS: f64 = 48_000.0;

fn rms(x: &[f32]) -> f64 {
    (x.iter().map(|v| f64::from(*v).powi(2)).sum::<f64>() / x.len() as f64).sqrt()
}

fn main() {
    let look_ms: f64 = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(10.0);
    // (preset, V rms = 4 × the level first passing the limit, limit mm)
    for (preset, v_rms, x_mm) in [("driver-a", 12.0, 4.0), ("driver-b", 13.0, 8.0)] {
        let path = format!("presets/{preset}.toml");
        let spk = Speaker::from_preset_file(std::path::Path::new(&path)).unwrap();
        let drive = Stimulus::parse(&format!("pink {v_rms}Vrms 20Hz..2kHz"))
            .unwrap()
            .render(FS, (20.0 * FS) as usize);
        let settings =
            ProtectSettings::parse(&format!("x={x_mm}mm,lookahead={look_ms}ms")).unwrap();
        let mut stage = Protector::new(&spk, Strengths::all(), FS, &settings).unwrap();
        let mut out = vec![0.0f32; drive.len()];
        let t = Instant::now();
        stage.process(&drive, &mut out);
        let stage_s = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let frames =
            render_offline(&spk, &ProcessorConfig::new(FS), Strengths::all(), &out).unwrap();
        let engine_s = t.elapsed().as_secs_f64();
        let peak = frames
            .iter()
            .fold(0.0f64, |m, f| m.max(f.displacement.abs()));
        println!(
            "{preset}, look-ahead {look_ms} ms: peak {:.3} x limit, RMS given away {:.1} dB, deepest dip {:.1} dB, (stage + engine) / engine {:.2}",
            peak / (x_mm * 1e-3),
            -20.0 * (rms(&out) / rms(&drive)).log10(),
            20.0 * stage.min_gain().log10(),
            (stage_s + engine_s) / engine_s
        );
    }
}
