//! The engine live on an audio device (cpal), with keys that toggle each effect and change
//! the drive, and a status line of the meters: the pieces `voicecoil play` (the binary's
//! `cli::play`) puts together.
//!
//! Real-time contract: the input is decoded (and, for a WAV at another rate, resampled) before
//! the stream starts; the callback ([`engine::LiveEngine::fill`]) only reads atomics
//! ([`controls::LiveControls`]), runs the `Processor` and writes the device buffer.

pub mod controls;
pub mod engine;
pub mod keys;

use std::sync::atomic::Ordering;

use controls::LiveControls;

/// One line: time, drive, excursion peak and DC against Xmax, temperature rise, effects on.
pub fn status_line(
    m: &crate::engine::Meters,
    c: &LiveControls,
    xmax_m: Option<f64>,
    rate_hz: f64,
) -> String {
    let on: String = crate::model::Effect::ALL
        .iter()
        .map(|e| {
            if c.enabled(*e) {
                e.info().live_key
            } else {
                '.'
            }
        })
        .collect();
    let xmax = xmax_m.map_or(String::new(), |x| format!("/Xmax {:.1}", x * 1e3));
    format!(
        "t {:6.2} s | drive {:6.2} | x peak {:6.2} mm{} | DC {:+6.2} mm | dT {:6.1} K | I rms {:5.2} A | {}{} [{}]   ",
        c.frames_done.load(Ordering::Relaxed) as f64 / rate_hz,
        c.drive(),
        m.peak_excursion_m() * 1e3,
        xmax,
        m.dc_excursion_m() * 1e3,
        m.temperature_rise_k(),
        m.rms_current_a(),
        if m.out_of_range() { "OUT OF RANGE " } else { "" },
        if m.divergence_count() > 0 { "DIVERGED" } else { "" },
        on
    )
}
