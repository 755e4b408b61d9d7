//! "Where the model fails", in words: one paragraph at the top of the compare report, built
//! from the channel reports (error against the noise floor, the band that holds most of the
//! residual, how the error moves with level, the worst-predicted spectral component, a peak
//! of the residual in time). Plain text; the HTML page escapes it.

use super::ChannelReport;
use std::fmt::Write;

/// Within this many dB of the noise floor a channel counts as matched.
pub(crate) const MATCHED_ABOVE_FLOOR_DB: f64 = 3.0;
/// A change of the error with level beyond this many dB is called out.
pub(crate) const LEVEL_TREND_DB: f64 = 3.0;
/// A component predicted wrong by more than this many dB is called out.
pub(crate) const COMPONENT_MISS_DB: f64 = 3.0;
/// A time window whose residual exceeds the median driven window by this many dB is called out.
pub(crate) const TIME_PEAK_DB: f64 = 10.0;
/// A window counts as driven when its signal is within this many dB of the overall RMS.
pub(crate) const DRIVEN_WITHIN_DB: f64 = 20.0;

/// The paragraph: the worst channel first, one or a few sentences per channel.
pub(crate) fn where_the_model_fails(channels: &[ChannelReport]) -> String {
    let mut order: Vec<&ChannelReport> = channels.iter().collect();
    order.sort_by(|a, b| excess_db(b).total_cmp(&excess_db(a)));
    if order.is_empty() {
        return "No measured response channel to compare.".into();
    }
    if order.iter().all(|c| matched(c)) {
        let mut s = String::from("The model matches every channel to the noise floor. ");
        let parts: Vec<String> = order.iter().map(|c| error_phrase(c)).collect();
        let _ = write!(s, "{}.", parts.join(". "));
        return s;
    }
    let parts: Vec<String> = order.iter().map(|c| channel_sentences(c)).collect();
    format!(
        "Where the model fails, worst channel first. {}",
        parts.join(" ")
    )
}

/// Error above the noise floor (the error itself when there is no floor estimate).
fn excess_db(c: &ChannelReport) -> f64 {
    match c.noise_floor_db {
        Some(n) if n.is_finite() => c.error_db - n,
        _ => c.error_db + 200.0,
    }
}

fn matched(c: &ChannelReport) -> bool {
    c.noise_floor_db
        .is_some_and(|n| c.error_db <= n + MATCHED_ABOVE_FLOOR_DB)
}

/// "Current error −31.6 dB (noise floor −112.1 dB)": starts a sentence.
fn error_phrase(c: &ChannelReport) -> String {
    let mut name = c.quantity.clone();
    if let Some(first) = name.get(..1) {
        name = first.to_uppercase() + &name[1..];
    }
    match c.noise_floor_db {
        Some(n) if n.is_finite() => format!(
            "{name} error {:.1} dB (noise floor {:.1} dB)",
            c.error_db, n
        ),
        _ => format!(
            "{name} error {:.1} dB (no silence to estimate noise)",
            c.error_db
        ),
    }
}

fn channel_sentences(c: &ChannelReport) -> String {
    if matched(c) {
        return format!("{} is right to the noise floor.", error_phrase(c));
    }
    let mut s = error_phrase(c);
    if let Some(n) = c.noise_floor_db.filter(|n| n.is_finite()) {
        let _ = write!(s, ", {:.0} dB above the noise", c.error_db - n);
    }
    s.push('.');
    if let Some(band) = band_sentence(c) {
        let _ = write!(s, " {band}");
    }
    if let Some(level) = level_sentence(c) {
        let _ = write!(s, " {level}");
    }
    if let Some(comp) = component_sentence(c) {
        let _ = write!(s, " {comp}");
    }
    if let Some(t) = time_sentence(c) {
        let _ = write!(s, " {t}");
    }
    s
}

/// The band with the largest share of the residual energy.
fn band_sentence(c: &ChannelReport) -> Option<String> {
    let bands: Vec<_> = c
        .bands
        .iter()
        .filter(|b| b.residual_share_db.is_finite())
        .collect();
    let total: f64 = bands
        .iter()
        .map(|b| 10f64.powf(b.residual_share_db / 10.0))
        .sum();
    let worst = bands
        .iter()
        .max_by(|a, b| a.residual_share_db.total_cmp(&b.residual_share_db))?;
    if total <= 0.0 {
        return None;
    }
    let share = 10f64.powf(worst.residual_share_db / 10.0) / total;
    Some(format!(
        "{:.0} % of the residual lies in the 1/3-octave band at {} ({}–{}), where the error \
         is {:.1} dB re the signal in that band.",
        100.0 * share,
        hz(worst.centre_hz),
        hz(worst.lo_hz),
        hz(worst.hi_hz),
        worst.error_db
    ))
}

/// How the error moves from the quietest to the loudest level segment.
fn level_sentence(c: &ChannelReport) -> Option<String> {
    let segs: Vec<_> = c
        .segments
        .iter()
        .filter(|s| s.error_db.is_finite() && s.voltage_rms_v > 0.0)
        .collect();
    let lo = segs
        .iter()
        .min_by(|a, b| a.voltage_rms_v.total_cmp(&b.voltage_rms_v))?;
    let hi = segs
        .iter()
        .max_by(|a, b| a.voltage_rms_v.total_cmp(&b.voltage_rms_v))?;
    if hi.voltage_rms_v < 1.5 * lo.voltage_rms_v {
        return None;
    }
    let levels = format!(
        "{:.1} dB at {:.2} V rms, {:.1} dB at {:.2} V rms",
        lo.error_db, lo.voltage_rms_v, hi.error_db, hi.voltage_rms_v
    );
    let rise = hi.error_db - lo.error_db;
    Some(if rise > LEVEL_TREND_DB {
        format!("The error grows with level ({levels}): a nonlinearity is missing or mis-sized.")
    } else if rise < -LEVEL_TREND_DB {
        format!(
            "The error is larger at low level ({levels}): what limits this channel is not a \
             large-signal effect but the small-signal part (linear parameters, gain, creep, \
             hysteresis) or noise."
        )
    } else {
        format!(
            "The error hardly changes with level ({levels}): a linear mismatch (parameters, \
             a resonance the model lacks) rather than a nonlinearity."
        )
    })
}

/// Of the components missed by more than [`COMPONENT_MISS_DB`], the one with the largest
/// amplitude error (components at the noise level miss by many dB but by little amplitude).
fn component_sentence(c: &ChannelReport) -> Option<String> {
    let (seg, worst) = c
        .components
        .iter()
        .flat_map(|sc| sc.components.iter().map(move |x| (sc.segment, x)))
        .filter(|(_, x)| x.diff_db.is_finite() && x.diff_db.abs() > COMPONENT_MISS_DB)
        .max_by(|a, b| {
            let miss = |x: &super::components::Component| (x.measured - x.predicted).abs();
            miss(a.1).total_cmp(&miss(b.1))
        })?;
    let at = format!("{} at {} in segment {seg}", worst.name, hz(worst.freq_hz));
    Some(if worst.diff_db < -40.0 {
        format!(
            "Worst component: {at}, measured {:.3e} {}, predicted almost none.",
            worst.measured, c.unit
        )
    } else if worst.diff_db > 40.0 {
        format!(
            "Worst component: {at}, predicted {:.3e} {}, measured almost none.",
            worst.predicted, c.unit
        )
    } else {
        format!(
            "Worst component: {at}, predicted {:.1} dB too {}.",
            worst.diff_db.abs(),
            if worst.diff_db > 0.0 { "high" } else { "low" }
        )
    })
}

/// A driven window (signal within [`DRIVEN_WITHIN_DB`] of the overall level) whose residual
/// stands out from the median driven window by [`TIME_PEAK_DB`].
fn time_sentence(c: &ChannelReport) -> Option<String> {
    let driven: Vec<_> = c
        .time
        .iter()
        .filter(|t| t.error_re_overall_db.is_finite())
        .filter(|t| t.level_re_overall_db > -DRIVEN_WITHIN_DB)
        .collect();
    let mut errs: Vec<f64> = driven.iter().map(|t| t.error_re_overall_db).collect();
    if errs.len() < 3 {
        return None;
    }
    errs.sort_by(f64::total_cmp);
    let median = errs[errs.len() / 2];
    let peak = driven
        .iter()
        .max_by(|a, b| a.error_re_overall_db.total_cmp(&b.error_re_overall_db))?;
    (peak.error_re_overall_db - median > TIME_PEAK_DB).then(|| {
        format!(
            "The residual peaks at {:.2}–{:.2} s ({:.0} dB above the median driven window).",
            peak.start_s,
            peak.start_s + peak.length_s,
            peak.error_re_overall_db - median
        )
    })
}

/// "80 Hz", "1.25 kHz".
fn hz(f: f64) -> String {
    if f >= 1000.0 {
        format!("{} kHz", trim(f / 1000.0, 2))
    } else {
        format!("{} Hz", trim(f, if f < 10.0 { 1 } else { 0 }))
    }
}

fn trim(v: f64, decimals: usize) -> String {
    let s = format!("{v:.decimals$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::compare::{compare_channel, segment, ChannelInput, CompareOptions, SegmentOptions};
    use std::f64::consts::PI;

    const FS: f64 = 48_000.0;

    /// Silence, a 100 Hz sine of 1 V, silence, the same at 4 V, silence; 0.5 s each. Also
    /// `A²/2·sin(2ωt)` of each sine (= u·u̇/ω: a second harmonic without DC or fundamental).
    fn voltage_and_h2() -> (Vec<f64>, Vec<f64>) {
        let n = (0.5 * FS) as usize;
        let (mut v, mut h2) = (vec![0.0; n], vec![0.0; n]);
        for a in [1.0, 4.0] {
            let w = |i: usize| 2.0 * PI * 100.0 * i as f64 / FS;
            v.extend((0..n).map(|i| a * w(i).sin()));
            h2.extend((0..n).map(|i| 0.5 * a * a * (2.0 * w(i)).sin()));
            v.extend(vec![0.0; n]);
            h2.extend(vec![0.0; n]);
        }
        (v, h2)
    }

    /// Deterministic noise in ±`a`.
    fn noise(n: usize, a: f64) -> Vec<f64> {
        let mut s: u64 = 0x2545_f491_4f6c_dd1d;
        (0..n)
            .map(|_| {
                s = s.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
                a * (((s >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0)
            })
            .collect()
    }

    /// The "measurement" is the linear prediction plus `k`·the second-harmonic term plus
    /// noise: an error that grows with level (∝ A² against a signal ∝ A).
    fn report(k: f64) -> ChannelReport {
        let (v, h2) = voltage_and_h2();
        let predicted: Vec<f64> = v.iter().map(|u| u / 6.0).collect();
        let measured: Vec<f64> = predicted
            .iter()
            .zip(&h2)
            .zip(noise(v.len(), 1e-6))
            .map(|((p, h), e)| p + k * h + e)
            .collect();
        let seg = segment(&v, FS, &SegmentOptions::default());
        compare_channel(
            ChannelInput {
                quantity: "current",
                unit: "A",
                measured: &measured,
                predicted: &predicted,
            },
            &v,
            FS,
            &seg,
            &CompareOptions::default(),
        )
    }

    #[test]
    fn a_missing_second_harmonic_is_named_by_band_level_and_component() {
        let c = report(1e-3);
        let text = where_the_model_fails(std::slice::from_ref(&c));
        assert!(
            text.starts_with("Where the model fails, worst channel first. Current error"),
            "{text}"
        );
        // All of the residual is at 200 Hz: the 1/3-octave band centred 1 kHz·2^(−7/3).
        assert!(
            text.contains("% of the residual lies in the 1/3-octave band at 198 Hz"),
            "{text}"
        );
        // The residual grows as A² against a signal ∝ A: +12 dB relative from 1 V to 4 V.
        assert!(text.contains("The error grows with level"), "{text}");
        assert!(text.contains("Worst component: H2 at 200 Hz"), "{text}");
        assert!(text.contains("predicted almost none"), "{text}");
        // Steady tones: no window stands out.
        assert!(!text.contains("peaks at"), "{text}");
    }

    #[test]
    fn a_right_model_is_right_to_the_noise_floor() {
        let c = report(0.0);
        let text = where_the_model_fails(std::slice::from_ref(&c));
        assert!(
            text.starts_with("The model matches every channel to the noise floor"),
            "{text}"
        );
        assert!(!text.contains("Worst component"), "{text}");
    }

    #[test]
    fn frequencies_read_as_people_write_them() {
        assert_eq!(hz(80.0), "80 Hz");
        assert_eq!(hz(1250.0), "1.25 kHz");
        assert_eq!(hz(2.5), "2.5 Hz");
        assert_eq!(hz(16_000.0), "16 kHz");
    }
}
