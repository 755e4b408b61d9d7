//! Which parameter of the compensator's model matters: Driver A at 15 V, 35 / 100 / 200 Hz,
//! Doppler off, the compensator's model with one parameter 5 % off (a level ×1.05, or a
//! curve's shape bent by 5 %, `synthetic::bent_by`), the speaker's displacement HD2, HD3 and
//! DC with the compensated drive. The table of docs/compensation.md.
//! Run: `cargo run --release --example compensate_sensitivity`.

use voicecoil::analysis::iec::{harmonic_distortion, ratio_to_db as db};
use voicecoil::analysis::spectrum::Spectrum;
use voicecoil::engine::compensate::{CompensateSettings, Compensator};
use voicecoil::engine::{render_offline, ProcessorConfig};
use voicecoil::model::{Effect, Speaker, Strengths};
use voicecoil::stimulus::Stimulus;
use voicecoil::synthetic::{bent_by, mismatched};

const FS: f64 = 48_000.0;

/// The model with `which` 5 % off.
fn off(s: &Speaker, which: &str) -> Speaker {
    let k = 1.05;
    let mut m = s.clone();
    match which {
        "Re" => m.re_ohm *= k,
        "Mms" => m.mms_kg *= k,
        "Rms" => m.rms_kg_per_s *= k,
        "Bl(x) level" => m.bl = m.bl.scaled(k),
        "Kms(x) level" => m.kms = m.kms.scaled(k),
        "Le(x) level" => m.le = m.le.scaled(k),
        "bf(x) level" => m.bf = m.bf.scaled(k),
        "Bl(x) shape" => m.bl = bent_by(&m.bl, 3, 0.05),
        "Kms(x) shape" => m.kms = bent_by(&m.kms, 4, 0.05),
        "Le(x) shape" => m.le = bent_by(&m.le, 5, 0.05),
        "everything" => m = mismatched(s, 0.05, 7),
        _ => {}
    }
    m
}

fn main() {
    let spk = Speaker::from_preset_file(std::path::Path::new("presets/driver-a.toml")).unwrap();
    let played = Strengths::all().with(Effect::Doppler, 0.0);
    let cfg = ProcessorConfig::new(FS);
    let freqs = [35usize, 100, 200];
    print!("| 5 % off |");
    for f0 in freqs {
        print!(" {f0} Hz HD2 | HD3 | DC (mm) |");
    }
    println!();
    println!("|---|{}", "---|---|---|".repeat(freqs.len()));
    for which in [
        "plain drive",
        "nothing",
        "Re",
        "Mms",
        "Rms",
        "Bl(x) level",
        "Kms(x) level",
        "Le(x) level",
        "bf(x) level",
        "Bl(x) shape",
        "Kms(x) shape",
        "Le(x) shape",
        "everything",
    ] {
        let mut line = format!("| {which} |");
        for f0 in freqs {
            let volts = Stimulus::parse(&format!("sine {f0}Hz 15V"))
                .unwrap()
                .render(FS, 3 * FS as usize);
            let drive = if which == "plain drive" {
                volts
            } else {
                let s = CompensateSettings::default();
                let mut c = Compensator::new(&off(&spk, which), played, &cfg, &s).unwrap();
                let mut out = vec![0.0f32; volts.len()];
                c.process(&volts, &mut out);
                out
            };
            let f = render_offline(&spk, &cfg, played, &drive).unwrap();
            let x: Vec<f64> = f[f.len() - FS as usize..]
                .iter()
                .map(|f| f.displacement)
                .collect();
            let sx = Spectrum::from_block(&x);
            line += &format!(
                " {:.1} | {:.1} | {:+.2} |",
                db(harmonic_distortion(&sx, f0, 2).unwrap()),
                db(harmonic_distortion(&sx, f0, 3).unwrap()),
                sx.dc() * 1e3
            );
        }
        println!("{line}");
    }
}
