//! Synthetic measurements with a hidden effect: the engine renders a "true"
//! driver, then realistic imperfections are added (sensor noise, a laser
//! low-pass, a current-shunt gain error). Used by the tests and `demo`.

use crate::compare::fft;
use crate::engine::Output;
use crate::engine::{render_offline, EngineError, Oversampling, ProcessorConfig};
use crate::measurement::recording::Recording;
use crate::model::{Speaker, Strengths};
use realfft::num_complex::Complex64;

/// A small test woofer with every curve effect, SI in the preset's units.
/// Numbers are invented (plausible 5-inch woofer), not from a datasheet.
pub const TEST_DRIVER_TOML: &str = r#"
name = "synthetic test woofer"
source = "invented for the hidden-effect tests"
[driver]
re_ohm = 6.0
mms_g = 10.0
rms_kg_per_s = 1.0
sd_cm2 = 130
bl_n_per_a = 6.0
kms_n_per_mm = 1.5
le_mh = 0.5
[bl]
relative = true
x_unit = "mm"
poly = [1.0, 0.0, -0.01]
range = [-6, 6]
[kms]
relative = true
x_unit = "mm"
poly = [1.0, 0.0, 0.02]
range = [-6, 6]
[thermal]
r_tv_k_per_w = 3.0
c_tv_j_per_k = 2.0
r_tm_k_per_w = 1.0
c_tm_j_per_k = 200.0
alpha_per_k = 0.0
"#;

/// The test woofer.
pub fn test_driver() -> Speaker {
    Speaker::from_preset_str(TEST_DRIVER_TOML, "TEST_DRIVER_TOML")
        .expect("the built-in test driver is valid")
}

/// Deterministic Gaussian noise (xorshift + Box–Muller), unit variance.
pub struct Gauss(u64);

impl Gauss {
    /// A generator from a seed.
    pub fn new(seed: u64) -> Gauss {
        Gauss(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
    }
    fn uniform(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        ((self.0 >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }
    /// One sample.
    pub fn sample(&mut self) -> f64 {
        let (u1, u2) = (self.uniform(), self.uniform());
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    }
}

/// Pink noise (−3 dB/octave) band-limited to `[f_lo, f_hi]` Hz, RMS 1.
pub(crate) fn pink_noise(
    n: usize,
    sample_rate_hz: f64,
    f_lo_hz: f64,
    f_hi_hz: f64,
    seed: u64,
) -> Vec<f64> {
    let mut g = Gauss::new(seed);
    let n_fft = n.max(2);
    let white: Vec<f64> = (0..n_fft).map(|_| g.sample()).collect();
    let mut spec = fft::spectrum(&white, n_fft);
    for (k, c) in spec.iter_mut().enumerate() {
        let f = k as f64 * sample_rate_hz / n_fft as f64;
        *c = if f >= f_lo_hz && f <= f_hi_hz {
            *c / f.sqrt()
        } else {
            Complex64::new(0.0, 0.0)
        };
    }
    let mut x = fft::inverse(&spec, n_fft);
    x.truncate(n);
    let r = crate::compare::rms(&x);
    if r > 0.0 {
        x.iter_mut().for_each(|v| *v /= r);
    }
    x
}

/// One part of a test stimulus.
#[derive(Clone, Copy, Debug)]
pub enum Part {
    /// Band-limited pink noise: RMS volts, duration s.
    Pink {
        /// RMS voltage, V.
        v_rms: f64,
        /// Duration, s.
        seconds: f64,
    },
    /// Two tones: (f1 Hz, peak V), (f2 Hz, peak V), duration s.
    TwoTone {
        /// Low tone, Hz.
        f1_hz: f64,
        /// Its peak voltage, V.
        v1: f64,
        /// High tone, Hz.
        f2_hz: f64,
        /// Its peak voltage, V.
        v2: f64,
        /// Duration, s.
        seconds: f64,
    },
    /// Silence, s.
    Silence(f64),
}

/// A stimulus from parts; pink noise band 20 Hz…`pink_hi_hz`; 5 ms raised-cosine fades.
pub fn stimulus(parts: &[Part], sample_rate_hz: f64, pink_hi_hz: f64, seed: u64) -> Vec<f64> {
    let mut out = Vec::new();
    let fade = (0.005 * sample_rate_hz) as usize;
    for (k, p) in parts.iter().enumerate() {
        let mut seg = match *p {
            Part::Pink { v_rms, seconds } => {
                let n = (seconds * sample_rate_hz) as usize;
                pink_noise(n, sample_rate_hz, 20.0, pink_hi_hz, seed + k as u64)
                    .into_iter()
                    .map(|v| v * v_rms)
                    .collect::<Vec<f64>>()
            }
            Part::TwoTone {
                f1_hz,
                v1,
                f2_hz,
                v2,
                seconds,
            } => {
                let n = (seconds * sample_rate_hz) as usize;
                (0..n)
                    .map(|i| {
                        let t = i as f64 / sample_rate_hz;
                        let w = 2.0 * std::f64::consts::PI;
                        v1 * (w * f1_hz * t).sin() + v2 * (w * f2_hz * t).sin()
                    })
                    .collect()
            }
            Part::Silence(s) => vec![0.0; (s * sample_rate_hz) as usize],
        };
        if !matches!(p, Part::Silence(_)) && seg.len() > 2 * fade {
            let len = seg.len();
            for i in 0..fade {
                let g = 0.5 - 0.5 * (std::f64::consts::PI * i as f64 / fade as f64).cos();
                seg[i] *= g;
                seg[len - 1 - i] *= g;
            }
        }
        out.extend(seg);
    }
    out
}

/// Imperfections of a measurement.
#[derive(Clone, Copy, Debug)]
pub struct Imperfections {
    /// Noise on current re its RMS, dB (e.g. −70).
    pub(crate) current_noise_db: f64,
    /// Noise on displacement and velocity re their RMS, dB.
    pub(crate) displacement_noise_db: f64,
    /// Noise on pressure re its RMS, dB.
    pub(crate) pressure_noise_db: f64,
    /// Band limit of the displacement sensor, Hz (0: none): a second-order Butterworth run
    /// forward and backward (zero phase, like a linear-phase laser filter).
    pub(crate) displacement_lowpass_hz: f64,
    /// Gain of the current sensor (1.005 = +0.5 %).
    pub(crate) current_gain: f64,
}

impl Default for Imperfections {
    /// The issue's numbers: −70 dB noise on current and displacement, −60 dB
    /// on pressure, a 5 kHz low-pass on displacement, a 0.5 % current gain error.
    fn default() -> Self {
        Self {
            current_noise_db: -70.0,
            displacement_noise_db: -70.0,
            pressure_noise_db: -60.0,
            displacement_lowpass_hz: 5000.0,
            current_gain: 1.005,
        }
    }
}

impl Imperfections {
    /// No imperfections at all (noise-free round trips).
    pub fn none() -> Self {
        Self {
            current_noise_db: f64::NEG_INFINITY,
            displacement_noise_db: f64::NEG_INFINITY,
            pressure_noise_db: f64::NEG_INFINITY,
            displacement_lowpass_hz: 0.0,
            current_gain: 1.0,
        }
    }
}

/// Second-order Butterworth low-pass (bilinear transform), applied forward.
pub(crate) fn lowpass2(x: &[f64], fc_hz: f64, sample_rate_hz: f64) -> Vec<f64> {
    let k = (std::f64::consts::PI * fc_hz / sample_rate_hz).tan();
    let q = std::f64::consts::FRAC_1_SQRT_2;
    let norm = 1.0 / (1.0 + k / q + k * k);
    let (b0, b1, b2) = (k * k * norm, 2.0 * k * k * norm, k * k * norm);
    let (a1, a2) = (2.0 * (k * k - 1.0) * norm, (1.0 - k / q + k * k) * norm);
    let (mut x1, mut x2, mut y1, mut y2) = (0.0, 0.0, 0.0, 0.0);
    x.iter()
        .map(|&x0| {
            let y0 = b0 * x0 + b1 * x1 + b2 * x2 - a1 * y1 - a2 * y2;
            x2 = x1;
            x1 = x0;
            y2 = y1;
            y1 = y0;
            y0
        })
        .collect()
}

/// [`lowpass2`] forward, then backward: zero phase (a laser's linear-phase band limit, as
/// the independent solver's recordings have it, without its constant latency).
pub(crate) fn lowpass2_zero_phase(x: &[f64], fc_hz: f64, sample_rate_hz: f64) -> Vec<f64> {
    let mut y = lowpass2(x, fc_hz, sample_rate_hz);
    y.reverse();
    let mut y = lowpass2(&y, fc_hz, sample_rate_hz);
    y.reverse();
    y
}

/// The engine configuration of the synthetic measurements: 4× oversampling
/// at least (more accurate than the fitter's automatic choice is not needed:
/// both use the same engine, so the test is about identification).
pub(crate) fn truth_config(sample_rate_hz: f64) -> ProcessorConfig {
    crate::engine::ProcessorConfig::for_measurement(sample_rate_hz, Oversampling::Auto)
}

/// Alters a clean channel before the imperfections (an effect outside the catalogue).
pub type PostFn<'a> = &'a dyn Fn(Output, &mut Vec<f64>);

/// Render `truth` with `volts` and add `imp`; `channels` selects what the
/// "lab" recorded. `post` may alter the clean signals before the
/// imperfections (an effect outside the engine's catalogue).
#[allow(clippy::too_many_arguments)]
pub fn measure(
    truth: &Speaker,
    strengths: Strengths,
    volts: &[f64],
    sample_rate_hz: f64,
    channels: &[Output],
    imp: &Imperfections,
    seed: u64,
    post: Option<PostFn<'_>>,
) -> Result<Recording, EngineError> {
    let v32: Vec<f32> = volts.iter().map(|v| *v as f32).collect();
    let frames = render_offline(truth, &truth_config(sample_rate_hz), strengths, &v32)?;
    let mut g = Gauss::new(seed ^ 0xABCD);
    let mut out = Vec::new();
    for &c in channels {
        let mut d: Vec<f64> = frames.iter().map(|f| c.of(f)).collect();
        if let Some(p) = post {
            p(c, &mut d);
        }
        let noise_db = match c {
            Output::Current => imp.current_noise_db,
            Output::Displacement | Output::Velocity => imp.displacement_noise_db,
            Output::Pressure => imp.pressure_noise_db,
        };
        if c == Output::Displacement && imp.displacement_lowpass_hz > 0.0 {
            d = lowpass2_zero_phase(&d, imp.displacement_lowpass_hz, sample_rate_hz);
        }
        if c == Output::Current {
            d.iter_mut().for_each(|v| *v *= imp.current_gain);
        }
        if noise_db.is_finite() {
            let a = crate::compare::rms(&d) * 10f64.powf(noise_db / 20.0);
            d.iter_mut().for_each(|v| *v += a * g.sample());
        }
        out.push((c, d));
    }
    Ok(Recording {
        sample_rate_hz,
        voltage: volts.to_vec(),
        channels: out,
        origin: "synthetic".into(),
        mic_distance: Some(crate::measurement::recording::MicDistance {
            distance_m: truth.mic_distance_m,
            source: crate::measurement::recording::MicDistanceSource::Measurement,
        }),
    })
}

/// The default hidden-effect stimulus: pink noise 20 Hz…4 kHz at two
/// levels with short silences, then a two-tone (f1 near fs, f2 = 1.5 kHz).
/// `scale` multiplies every voltage; `seconds_per_part` sets the lengths.
pub fn default_parts(scale: f64, seconds_per_part: f64) -> Vec<Part> {
    vec![
        Part::Silence(0.05),
        Part::Pink {
            v_rms: 1.0 * scale,
            seconds: seconds_per_part,
        },
        Part::Silence(0.1),
        Part::Pink {
            v_rms: 4.0 * scale,
            seconds: seconds_per_part,
        },
        Part::Silence(0.1),
        Part::TwoTone {
            f1_hz: 50.0,
            v1: 6.0 * scale,
            f2_hz: 1500.0,
            v2: 2.0 * scale,
            seconds: seconds_per_part,
        },
        Part::Silence(0.1),
    ]
}

/// The hidden Le(x) of the demo, the bench and the tests: Le(0) = 0.5 mH,
/// falling 20 % at +5 mm (`Le(x) = Le0·(1 − 40 x + 2000 x²)`, x in m, over ±6 mm).
pub fn hidden_le_curve() -> crate::model::Curve {
    crate::model::Curve::polynomial(vec![0.5e-3, -0.5e-3 * 40.0, 0.5e-3 * 2000.0], (-6e-3, 6e-3))
        .positive()
}

/// A "datasheet" start model: `s` with its linear parameters a few percent
/// off (Re +3 %, Bl −3 %, Kms +4 %, Mms +2 %, Rms −5 %, Le +5 %) and the shapes of its
/// Bl(x), Kms(x), Le(x) bent ([`bent`], seeded).
pub fn perturbed(s: &Speaker) -> Speaker {
    let mut p = s.clone();
    p.re_ohm *= 1.03;
    p.bl = bent(&p.bl.scaled(0.97), 11);
    p.kms = bent(&p.kms.scaled(1.04), 12);
    p.mms_kg *= 1.02;
    p.rms_kg_per_s *= 0.95;
    p.le = bent(&p.le.scaled(1.05), 13);
    p
}

/// A model of `s` that is wrong the way a fitted model is (issue 16's mismatch): every
/// parameter — Re, Mms, Rms, Sd, each curve's level (Bl, Kms, Le, L2, R2, bf, Le(i)), the
/// thermal resistances and capacitances — off by `fraction` with a seeded sign, and each
/// curve's shape bent by the same fraction ([`bent`] scaled). Where that bend would make the
/// model unphysical (Driver B's Bl(x), 16 % of its rest value at −12 mm, bent by 7.5 % goes
/// below zero at ±16 mm), the bend (not the levels) is halved until the model is valid.
/// `fraction = 0` returns `s`.
pub fn mismatched(s: &Speaker, fraction: f64, seed: u64) -> Speaker {
    let mut bend = fraction;
    loop {
        let m = mismatched_bent(s, fraction, bend, seed);
        if m.validate().is_ok() || bend < 1e-6 {
            return m;
        }
        bend *= 0.5;
    }
}

/// [`mismatched`] with the curves' shapes bent by `bend`.
fn mismatched_bent(s: &Speaker, fraction: f64, bend: f64, seed: u64) -> Speaker {
    let mut g = Gauss::new(seed);
    let mut sign = || if g.sample() >= 0.0 { 1.0 } else { -1.0 };
    let mut k = || 1.0 + fraction * sign();
    let mut m = s.clone();
    m.re_ohm *= k();
    m.mms_kg *= k();
    m.rms_kg_per_s *= k();
    m.sd_m2 *= k();
    m.thermal.r_tv_k_per_w *= k();
    m.thermal.c_tv_j_per_k *= k();
    m.thermal.r_tm_k_per_w *= k();
    m.thermal.c_tm_j_per_k *= k();
    let curves = [
        &mut m.bl, &mut m.kms, &mut m.le, &mut m.l2, &mut m.r2, &mut m.bf,
    ];
    for (n, c) in curves.into_iter().enumerate() {
        let level = 1.0
            + fraction
                * if (seed + n as u64) % 2 == 0 {
                    1.0
                } else {
                    -1.0
                };
        *c = bent_by(&c.scaled(level), seed + 100 + n as u64, bend);
    }
    m.le_i = bent_by(&m.le_i, seed + 200, bend);
    m
}

/// `c` with its shape bent the way a real prior is wrong (issue 11): each polynomial
/// coefficient above the constant (each table value but the one at rest) multiplied by
/// `1 + 0.04·g`, `g` an independent seeded Gaussian draw clipped to ±1.5. Zero coefficients
/// stay zero (the prior keeps its family); a constant stays constant.
pub(crate) fn bent(c: &crate::model::Curve, seed: u64) -> crate::model::Curve {
    bent_by(c, seed, 0.04)
}

/// [`bent`] with the draws scaled by `fraction` instead of 0.04.
pub fn bent_by(c: &crate::model::Curve, seed: u64, fraction: f64) -> crate::model::Curve {
    let mut g = Gauss::new(seed);
    let mut factor = || 1.0 + fraction * g.sample().clamp(-1.5, 1.5);
    let out = if let Some(p) = c.polynomial_coeffs() {
        if c.is_constant() {
            return c.clone();
        }
        let coeffs = p
            .iter()
            .enumerate()
            .map(|(k, a)| if k == 0 { *a } else { a * factor() })
            .collect();
        crate::model::Curve::polynomial(coeffs, c.range_m())
    } else if let Some((xs, ys)) = c.table_points() {
        let rest = c.rest();
        let ys = ys.iter().map(|y| rest + (y - rest) * factor()).collect();
        crate::model::Curve::table(xs.to_vec(), ys)
    } else {
        return c.clone();
    };
    if c.is_positive() {
        out.positive()
    } else {
        out
    }
}

/// The standard lab recording of the demo, the bench and the round trip:
/// [`default_parts`] (`seconds_per_part` each) `repeats` times, pink noise
/// 20 Hz…4 kHz, current and displacement at 48 kHz, with `imp`.
/// `seed` sets the stimulus, `seed + 1` the sensor noise.
pub fn standard_recording(
    truth: &Speaker,
    strengths: Strengths,
    seconds_per_part: f64,
    repeats: usize,
    imp: &Imperfections,
    seed: u64,
) -> Result<Recording, EngineError> {
    let fs = 48_000.0;
    let mut parts = Vec::new();
    for _ in 0..repeats.max(1) {
        parts.extend(default_parts(1.0, seconds_per_part));
    }
    let volts = stimulus(&parts, fs, 4000.0, seed);
    measure(
        truth,
        strengths,
        &volts,
        fs,
        &[Output::Current, Output::Displacement],
        imp,
        seed + 1,
        None,
    )
}
