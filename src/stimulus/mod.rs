//! Test signals in volts: sine, two-tone (paper eq. 6), band-limited pink noise, music-like
//! bursts, silence.
//!
//! Text form (command line): `sine 70Hz 15V`, `two-tone 20Hz@8V 1kHz@4V`,
//! `pink 3Vrms 20Hz..2kHz`, `bursts 3Vrms 20Hz..2kHz`, `silence`; amplitudes are peak volts
//! unless written `Vrms`.
//! A raised-cosine fade-in (default 50 ms, `fade 0ms` to disable) avoids a start transient.
//!
//! Pink noise longer than [`PINK_PERIOD`] samples is periodic: its first period repeats (as
//! the periodic noise of measurement systems), so that a long render holds one period
//! (8 MB), not the whole signal. [`Stimulus::samples`] hands any stimulus out block by block.

mod phasor;

pub(crate) use phasor::Rotation;

use realfft::RealFftPlanner;
use std::f64::consts::PI;

/// A drive-voltage signal.
#[derive(Clone, Debug, PartialEq)]
pub(crate) enum Signal {
    /// `peak_v · sin(2π f t)`.
    Sine {
        /// Frequency (Hz).
        freq_hz: f64,
        /// Peak voltage (V).
        peak_v: f64,
    },
    /// `U1 sin(2π f1 t) + U2 sin(2π f2 t)` (paper eq. 6).
    TwoTone {
        /// First tone (Hz, V peak).
        f1_hz: f64,
        /// Peak voltage of the first tone (V).
        u1_v: f64,
        /// Second tone (Hz).
        f2_hz: f64,
        /// Peak voltage of the second tone (V).
        u2_v: f64,
    },
    /// Pink noise (−3 dB/octave) band-limited to `[lo_hz, hi_hz]`, scaled to `rms_v`.
    Pink {
        /// RMS voltage (V).
        rms_v: f64,
        /// Lower band edge (Hz).
        lo_hz: f64,
        /// Upper band edge (Hz).
        hi_hz: f64,
        /// Random seed.
        seed: u64,
    },
    /// A music-like signal for limiters: at 120 beats per minute, a kick drum on most beats (a
    /// tone falling from twice to once `max(45 Hz, lo_hz)` in 40 ms, decaying with 150 ms,
    /// random level) and bursts of the band's pink noise on the off-beats (decaying with
    /// 60–200 ms, random level) over a pink bed 20 dB down; scaled to `rms_v`. Its crest
    /// factor is over 12 dB (pink noise: about 11 dB). Periodic like pink noise.
    Bursts {
        /// RMS voltage (V).
        rms_v: f64,
        /// Lower band edge (Hz).
        lo_hz: f64,
        /// Upper band edge (Hz).
        hi_hz: f64,
        /// Random seed.
        seed: u64,
    },
    /// Zero volts.
    Silence,
}

/// A signal with its fade-in.
#[derive(Clone, Debug, PartialEq)]
pub struct Stimulus {
    /// The signal.
    pub(crate) signal: Signal,
    /// Raised-cosine fade-in duration (s).
    pub(crate) fade_in_s: f64,
}

fn parse_freq(w: &str) -> Result<f64, StimulusError> {
    let l = w.to_ascii_lowercase();
    let (num, k) = if let Some(n) = l.strip_suffix("khz") {
        (n, 1e3)
    } else if let Some(n) = l.strip_suffix("hz") {
        (n, 1.0)
    } else {
        return Err(syntax(format!(
            "`{w}` is not a frequency (write e.g. 70Hz or 1kHz)"
        )));
    };
    num.parse::<f64>()
        .ok()
        .filter(|v| v.is_finite() && *v > 0.0)
        .map(|v| v * k)
        .ok_or_else(|| syntax(format!("`{w}` is not a positive frequency")))
}

/// Peak volts from `15V`, or (rms, true) from `3Vrms`.
fn parse_volts(w: &str) -> Result<(f64, bool), StimulusError> {
    let l = w.to_ascii_lowercase();
    let (num, rms) = if let Some(n) = l.strip_suffix("vrms") {
        (n, true)
    } else if let Some(n) = l.strip_suffix("vpeak") {
        (n, false)
    } else if let Some(n) = l.strip_suffix('v') {
        (n, false)
    } else {
        return Err(syntax(format!(
            "`{w}` is not a voltage (write e.g. 15V or 3Vrms)"
        )));
    };
    num.parse::<f64>()
        .ok()
        .filter(|v| v.is_finite() && *v >= 0.0)
        .map(|v| (v, rms))
        .ok_or_else(|| syntax(format!("`{w}` is not a voltage ≥ 0")))
}

fn tone(w: &str) -> Result<(f64, f64), StimulusError> {
    let (f, v) = w
        .split_once('@')
        .ok_or_else(|| syntax(format!("`{w}`: write a tone as FREQ@VOLTS, e.g. 20Hz@8V")))?;
    let (v, rms) = parse_volts(v)?;
    Ok((parse_freq(f)?, if rms { v * 2f64.sqrt() } else { v }))
}

/// Why a stimulus was refused.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum StimulusError {
    /// The text form cannot be read: what is wrong and how to write it.
    #[error("{0}")]
    Syntax(String),
    /// A frequency at or above the Nyquist frequency of the sample rate (it would alias, or a
    /// pink band would be cut).
    #[error(
        "{what} {freq_hz} Hz is at or above the Nyquist frequency {nyquist_hz} Hz of the \
         {sample_rate_hz} Hz sample rate (it would alias): raise --sample-rate"
    )]
    AboveNyquist {
        /// Which frequency (e.g. "the first tone").
        what: &'static str,
        /// The frequency (Hz).
        freq_hz: f64,
        /// Half the sample rate (Hz).
        nyquist_hz: f64,
        /// The sample rate (Hz).
        sample_rate_hz: f64,
    },
    /// A peak beyond the voltage at which the engine clips its input.
    #[error(
        "the drive peaks at {peak_v:e} V, beyond the {MAX_DRIVE_VOLTS:e} V at which the engine \
         clips its input"
    )]
    Clips {
        /// The stimulus's peak (V).
        peak_v: f64,
    },
}

/// A [`StimulusError::Syntax`] saying what cannot be read and how to write it.
fn syntax(why: impl Into<String>) -> StimulusError {
    StimulusError::Syntax(why.into())
}

impl Stimulus {
    /// Parses the text form (see the module docs).
    pub fn parse(text: &str) -> Result<Stimulus, StimulusError> {
        let mut words: Vec<&str> = text.split_whitespace().collect();
        let mut fade_in_s = 0.05;
        if let Some(pos) = words.iter().position(|w| w.eq_ignore_ascii_case("fade")) {
            let d = words
                .get(pos + 1)
                .ok_or_else(|| syntax("`fade` needs a duration, e.g. fade 50ms"))?
                .to_ascii_lowercase();
            let ms = d
                .strip_suffix("ms")
                .and_then(|n| n.parse::<f64>().ok())
                .filter(|v| v.is_finite() && *v >= 0.0)
                .ok_or_else(|| syntax(format!("`{d}` is not a duration in ms")))?;
            fade_in_s = ms * 1e-3;
            words.drain(pos..pos + 2);
        }
        let kind = words
            .first()
            .map(|w| w.to_ascii_lowercase())
            .unwrap_or_default();
        let signal = match (kind.as_str(), &words[1.min(words.len())..]) {
            ("sine", [f, v]) => {
                let (v, rms) = parse_volts(v)?;
                Signal::Sine {
                    freq_hz: parse_freq(f)?,
                    peak_v: if rms { v * 2f64.sqrt() } else { v },
                }
            }
            ("two-tone" | "twotone", [a, b]) => {
                let (f1_hz, u1_v) = tone(a)?;
                let (f2_hz, u2_v) = tone(b)?;
                Signal::TwoTone {
                    f1_hz,
                    u1_v,
                    f2_hz,
                    u2_v,
                }
            }
            (kind @ ("pink" | "bursts"), [v, band]) => {
                let (v, rms) = parse_volts(v)?;
                if !rms {
                    return Err(syntax(format!("{kind} takes an RMS voltage, e.g. 3Vrms")));
                }
                let (lo, hi) = band
                    .split_once("..")
                    .ok_or_else(|| syntax(format!("`{band}`: write the band as 20Hz..2kHz")))?;
                let (lo_hz, hi_hz) = (parse_freq(lo)?, parse_freq(hi)?);
                if lo_hz >= hi_hz {
                    return Err(syntax(format!("band `{band}` is empty")));
                }
                if kind == "pink" {
                    Signal::Pink {
                        rms_v: v,
                        lo_hz,
                        hi_hz,
                        seed: 1,
                    }
                } else {
                    Signal::Bursts {
                        rms_v: v,
                        lo_hz,
                        hi_hz,
                        seed: 1,
                    }
                }
            }
            ("silence", []) => Signal::Silence,
            _ => {
                return Err(syntax(format!(
                    "cannot read stimulus `{text}`: use `sine 70Hz 15V`, \
                     `two-tone 20Hz@8V 1kHz@4V`, `pink 3Vrms 20Hz..2kHz`, `bursts 3Vrms 20Hz..2kHz` \
                     or `silence`"
                )))
            }
        };
        Ok(Stimulus { signal, fade_in_s })
    }

    /// Refuses what would not be the asked-for signal at `sample_rate_hz`: a tone at or above
    /// the Nyquist frequency (it would alias), a pink band reaching Nyquist (it would be cut,
    /// or silence), a peak beyond the engine's clipping level [`MAX_DRIVE_VOLTS`].
    pub fn check(&self, sample_rate_hz: f64) -> Result<(), StimulusError> {
        let nyquist = sample_rate_hz / 2.0;
        let below = |what: &'static str, f: f64| {
            if f < nyquist {
                Ok(())
            } else {
                Err(StimulusError::AboveNyquist {
                    what,
                    freq_hz: f,
                    nyquist_hz: nyquist,
                    sample_rate_hz,
                })
            }
        };
        let peak_v = match &self.signal {
            Signal::Sine { freq_hz, peak_v } => {
                below("the tone", *freq_hz)?;
                *peak_v
            }
            Signal::TwoTone {
                f1_hz,
                u1_v,
                f2_hz,
                u2_v,
            } => {
                below("the first tone", *f1_hz)?;
                below("the second tone", *f2_hz)?;
                u1_v + u2_v
            }
            Signal::Pink { hi_hz, .. } | Signal::Bursts { hi_hz, .. } => {
                below("the pink band's upper edge", *hi_hz)?;
                0.0
            }
            Signal::Silence => 0.0,
        };
        check_peak(peak_v)
    }

    /// `n` samples at `sample_rate_hz` (V): what [`Stimulus::samples`] hands out, collected.
    /// Allocates.
    pub fn render(&self, sample_rate_hz: f64, n: usize) -> Vec<f32> {
        let mut out = vec![0.0; n];
        self.samples(sample_rate_hz, n).fill(&mut out);
        out
    }

    /// The first `n` samples at `sample_rate_hz`, to be taken block by block
    /// ([`Samples::fill`]) in bounded memory: a tone's sine comes from a rotating phasor
    /// ([`Rotation`]: one complex product per sample, exact every 1,024); pink noise holds one
    /// period of at most [`PINK_PERIOD`] samples. Allocates (pink noise: its period and one
    /// inverse FFT of it).
    pub fn samples(&self, sample_rate_hz: f64, n: usize) -> Samples {
        let source = match &self.signal {
            Signal::Pink {
                rms_v,
                lo_hz,
                hi_hz,
                seed,
            } => Source::Period(pink(
                n.min(PINK_PERIOD),
                sample_rate_hz,
                *lo_hz,
                *hi_hz,
                *rms_v,
                *seed,
            )),
            Signal::Bursts {
                rms_v,
                lo_hz,
                hi_hz,
                seed,
            } => Source::Period(bursts(
                n.min(PINK_PERIOD),
                sample_rate_hz,
                (*lo_hz, *hi_hz),
                *rms_v,
                *seed,
            )),
            Signal::Sine { freq_hz, peak_v } => {
                Source::Tones(vec![(*peak_v, rotation(*freq_hz, sample_rate_hz))])
            }
            Signal::TwoTone {
                f1_hz,
                u1_v,
                f2_hz,
                u2_v,
            } => Source::Tones(vec![
                (*u1_v, rotation(*f1_hz, sample_rate_hz)),
                (*u2_v, rotation(*f2_hz, sample_rate_hz)),
            ]),
            Signal::Silence => Source::Tones(Vec::new()),
        };
        Samples {
            source,
            sum: Vec::new(),
            fade: self.fade_samples(sample_rate_hz),
            next: 0,
            total: n,
        }
    }

    /// Length of the fade-in (samples).
    fn fade_samples(&self, sample_rate_hz: f64) -> usize {
        (self.fade_in_s * sample_rate_hz).round() as usize
    }
}

/// Samples of pink noise after which it repeats (2^20: 21.8 s at 48 kHz, 0.05 Hz between its
/// spectral lines).
pub const PINK_PERIOD: usize = 1 << 20;

/// A stimulus handed out block by block ([`Stimulus::samples`]).
pub struct Samples {
    source: Source,
    /// The tones of the block being filled, summed (V); as long as the longest block.
    sum: Vec<f64>,
    fade: usize,
    next: usize,
    total: usize,
}

enum Source {
    /// Tones `peak · sin ωk` (V, with ω of its [`Rotation`]), summed; none: silence.
    Tones(Vec<(f64, Rotation)>),
    /// One period of a signal that exists only whole (pink noise), before the fade-in.
    Period(Vec<f64>),
}

impl Samples {
    /// Fills `out` with the next samples (V); returns how many (fewer only at the end).
    /// Allocates when a block is longer than any before it (the tones' sum).
    pub fn fill(&mut self, out: &mut [f32]) -> usize {
        let n = out.len().min(self.total - self.next);
        let (out, start, fade) = (&mut out[..n], self.next, self.fade);
        match &mut self.source {
            Source::Tones(tones) => {
                // Tone by tone over the block, each phasor's state in registers.
                self.sum.clear();
                self.sum.resize(n, 0.0);
                for (a, r) in tones {
                    r.add_sines(*a, &mut self.sum);
                }
                let sum = &self.sum[..n];
                fill_faded(out, start, fade, |k| sum[k - start]);
            }
            Source::Period(p) => fill_faded(out, start, fade, |k| p[k % p.len()]),
        }
        self.next += n;
        n
    }
}

/// `out[j] = value(start + j)` (V) with the fade-in of `fade` samples, rounded to f32.
#[inline]
fn fill_faded(out: &mut [f32], start: usize, fade: usize, mut value: impl FnMut(usize) -> f64) {
    let fading = fade.saturating_sub(start).min(out.len());
    let (head, tail) = out.split_at_mut(fading);
    for (k, o) in (start..).zip(head) {
        *o = (value(k) * fade_gain(k, fade)) as f32;
    }
    for (k, o) in (start + fading..).zip(tail) {
        *o = value(k) as f32;
    }
}

/// The phasor of a tone of `freq_hz` sampled at `sample_rate_hz`.
fn rotation(freq_hz: f64, sample_rate_hz: f64) -> Rotation {
    Rotation::new(2.0 * PI * freq_hz / sample_rate_hz)
}

/// Raised-cosine fade-in gain of sample `k` of a `fade`-sample fade.
fn fade_gain(k: usize, fade: usize) -> f64 {
    0.5 - 0.5 * (PI * k as f64 / fade as f64).cos()
}

/// Largest drive voltage the engine passes to the model (V); it clips beyond
/// ([`crate::engine::processor::MAX_VOLTS`]).
pub(crate) const MAX_DRIVE_VOLTS: f64 = crate::engine::processor::MAX_VOLTS;

fn check_peak(peak_v: f64) -> Result<(), StimulusError> {
    if peak_v.is_finite() && peak_v <= MAX_DRIVE_VOLTS {
        Ok(())
    } else {
        Err(StimulusError::Clips { peak_v })
    }
}

/// SplitMix64: a small, well-known deterministic generator (uniform in [0, 1)).
fn splitmix(state: &mut u64) -> f64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z >> 11) as f64 / (1u64 << 53) as f64
}

/// Pink noise by spectral shaping: amplitude ∝ 1/√f inside the band, random phase, zero outside.
fn pink(n: usize, fs: f64, lo: f64, hi: f64, rms_v: f64, seed: u64) -> Vec<f64> {
    if n < 2 {
        return vec![0.0; n];
    }
    let len = n + (n % 2);
    let mut planner = RealFftPlanner::<f64>::new();
    let ifft = planner.plan_fft_inverse(len);
    let mut spectrum = ifft.make_input_vec();
    let mut state = seed;
    for (k, bin) in spectrum.iter_mut().enumerate() {
        let f = k as f64 * fs / len as f64;
        if f >= lo && f <= hi && k > 0 && k < len / 2 {
            let phase = 2.0 * PI * splitmix(&mut state);
            let a = 1.0 / f.sqrt();
            *bin = realfft::num_complex::Complex::new(a * phase.cos(), a * phase.sin());
        }
    }
    let mut out = ifft.make_output_vec();
    if ifft.process(&mut spectrum, &mut out).is_err() {
        return vec![0.0; n];
    }
    out.truncate(n);
    let r = (out.iter().map(|v| v * v).sum::<f64>() / n as f64).sqrt();
    if r > 0.0 {
        out.iter_mut().for_each(|v| *v *= rms_v / r);
    }
    out
}

/// The music-like bursts of [`Signal::Bursts`] (`n` samples).
fn bursts(n: usize, fs: f64, (lo, hi): (f64, f64), rms_v: f64, seed: u64) -> Vec<f64> {
    let noise = pink(n, fs, lo, hi, 1.0, seed);
    let mut state = seed ^ 0x5EED_B0B5;
    let beat = (0.5 * fs).round().max(1.0) as usize;
    let kick_hz = lo.max(45.0);
    let mut out = vec![0.0; n];
    let mut start = 0;
    while start < n {
        let kick = if splitmix(&mut state) < 0.75 && 2.0 * kick_hz < hi {
            0.6 + 0.4 * splitmix(&mut state)
        } else {
            0.0
        };
        let burst = 0.2 + 0.8 * splitmix(&mut state);
        let decay_s = 0.06 + 0.14 * splitmix(&mut state);
        let mut phase = 0.0;
        for k in start..(start + beat).min(n) {
            let t = (k - start) as f64 / fs;
            // The kick: the tone falls from 2·f to f over 40 ms (its phase is integrated).
            let f = kick_hz * (1.0 + (-t / 0.04).exp());
            phase += 2.0 * PI * f / fs;
            let attack = (t / 0.002).min(1.0);
            let k_v = kick * attack * (-t / 0.15).exp() * phase.sin();
            // The off-beat burst, a quarter of a beat after the beat.
            let tb = t - 0.25 * beat as f64 / fs;
            let b_env = if tb >= 0.0 {
                burst * (tb / 0.002).min(1.0) * (-tb / decay_s).exp()
            } else {
                0.0
            };
            out[k] = 1.2 * k_v + (0.1 + 0.5 * b_env) * noise[k];
        }
        start += beat;
    }
    let r = (out.iter().map(|v| v * v).sum::<f64>() / n.max(1) as f64).sqrt();
    if r > 0.0 {
        out.iter_mut().for_each(|v| *v *= rms_v / r);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The tones streamed by the phasor are the formulas of the paper (eq. 6) to the f32 they
    /// are handed out in, ten minutes in as at the start, and blocks of any size give the
    /// same bits as the whole signal.
    #[test]
    fn tones_are_the_formula_in_blocks_of_any_size() {
        let fs = 48_000.0;
        let sine = Stimulus::parse("sine 70Hz 15V").unwrap();
        let two = Stimulus::parse("two-tone 20Hz@8V 1kHz@4V").unwrap();
        let ten_min = 600 * 48_000;
        /// A stimulus, its formula of time, the sum of its peaks (V), its highest frequency (Hz).
        type Case<'a> = (&'a Stimulus, fn(f64) -> f64, f64, f64);
        let cases: [Case; 2] = [
            (&sine, |t| 15.0 * (2.0 * PI * 70.0 * t).sin(), 15.0, 70.0),
            (
                &two,
                |t| 8.0 * (2.0 * PI * 20.0 * t).sin() + 4.0 * (2.0 * PI * 1_000.0 * t).sin(),
                12.0,
                1_000.0,
            ),
        ];
        for (s, f, peak, f_max) in cases {
            let whole = s.render(fs, 20_000);
            let fade = s.fade_samples(fs);
            let mut blocks = s.samples(fs, 20_000);
            let mut pieces = Vec::new();
            for size in [1usize, 7, 1_023, 1_025, 4_096].iter().cycle() {
                let mut buf = vec![0.0f32; *size];
                let got = blocks.fill(&mut buf);
                pieces.extend_from_slice(&buf[..got]);
                if got < *size {
                    break;
                }
            }
            assert_eq!(pieces, whole);
            let mut long = s.samples(fs, ten_min + 2_000);
            let mut skip = vec![0.0f32; 1 << 16];
            let mut at = 0;
            while at + skip.len() <= ten_min {
                at += long.fill(&mut skip);
            }
            at += long.fill(&mut skip[..ten_min - at]);
            let mut tail = vec![0.0f32; 2_000];
            long.fill(&mut tail);
            let starts = (fade..fade + 2_000).map(|k| (k, whole[k]));
            let ends = (0..2_000).map(|k| (at + k, tail[k]));
            for (k, v) in starts.chain(ends) {
                // One f32 rounding, and the phase rounding either side has at time t (a few
                // ulps of 2πft: 1e-10 rad ten minutes in). A wrong frequency, phase or
                // amplitude, or a sample lost between blocks, is off by orders more.
                let t = k as f64 / fs;
                let exact = f(t);
                let phase = 8.0 * (2.0 * PI * f_max * t) * f64::EPSILON;
                let tol = exact.abs() * f64::from(f32::EPSILON) + peak * phase.max(1e-15);
                assert!(
                    (f64::from(v) - exact).abs() <= tol,
                    "sample {k}: {v} against {exact}"
                );
            }
        }
    }

    #[test]
    fn parses_the_documented_forms() {
        assert_eq!(
            Stimulus::parse("sine 70Hz 15V").unwrap().signal,
            Signal::Sine {
                freq_hz: 70.0,
                peak_v: 15.0
            }
        );
        let t = Stimulus::parse("two-tone 20Hz@8V 1kHz@4V fade 0ms").unwrap();
        assert_eq!(t.fade_in_s, 0.0);
        assert!(matches!(t.signal, Signal::TwoTone { f2_hz, .. } if f2_hz == 1000.0));
        assert!(Stimulus::parse("sine 70 15").is_err());
        assert!(Stimulus::parse("pink 3V 20Hz..2kHz").is_err());
    }

    #[test]
    fn pink_noise_has_the_rms_and_falls_3_db_per_octave() {
        let s = Stimulus::parse("pink 3Vrms 20Hz..2kHz fade 0ms").unwrap();
        let x = s.render(48_000.0, 48_000);
        let rms = (x.iter().map(|v| (*v as f64).powi(2)).sum::<f64>() / x.len() as f64).sqrt();
        assert!((rms - 3.0).abs() < 1e-3, "rms {rms}");
        // Power in the octave 100-200 Hz vs 1000-2000 Hz: pink noise has equal power per
        // octave (one-sided spectrum from the naive DFT).
        let band = |lo: f64, hi: f64| -> f64 {
            let n = x.len();
            (lo as usize..hi as usize)
                .map(|k| {
                    let (mut re, mut im) = (0.0, 0.0);
                    for (j, v) in x.iter().enumerate().step_by(1) {
                        let w = 2.0 * PI * k as f64 * j as f64 / n as f64;
                        re += *v as f64 * w.cos();
                        im -= *v as f64 * w.sin();
                    }
                    re * re + im * im
                })
                .sum()
        };
        let r = band(100.0, 200.0) / band(1000.0, 2000.0);
        assert!((r - 1.0).abs() < 0.1, "octave power ratio {r}");
    }

    #[test]
    fn bursts_have_the_rms_a_crest_factor_over_12_db_and_a_beat() {
        let x = Stimulus::parse("bursts 3Vrms 20Hz..2kHz fade 0ms")
            .unwrap()
            .render(48_000.0, 480_000);
        let rms = (x.iter().map(|v| (*v as f64).powi(2)).sum::<f64>() / x.len() as f64).sqrt();
        assert!((rms - 3.0).abs() < 1e-3, "rms {rms}");
        let peak = x.iter().fold(0.0f64, |m, v| m.max(v.abs() as f64));
        let crest_db = 20.0 * (peak / rms).log10();
        assert!(crest_db >= 12.0, "crest factor {crest_db:.1} dB");
        // The level comes in beats: the RMS of the first 50 ms of each beat is well above
        // that of its last 100 ms (a stationary noise would give them equal).
        let beat = 24_000;
        let seg = |a: usize, b: usize| {
            let v: Vec<f64> = (0..20)
                .flat_map(|k| (k * beat + a..k * beat + b).map(|j| (x[j] as f64).powi(2)))
                .collect();
            (v.iter().sum::<f64>() / v.len() as f64).sqrt()
        };
        assert!(seg(0, 2400) > 3.0 * seg(19_200, 24_000));
    }
}
