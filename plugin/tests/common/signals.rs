//! Test signals and the "click" measure shared by the switch and toggle tests.

use realfft::RealFftPlanner;

/// Host rate of the tests (Hz).
pub const FS: f64 = 48_000.0;
/// "Click" band: above 5 kHz. A low tone's distortion harmonics there are tiny, while a step
/// in the model's force or inductance spreads energy over the whole band.
pub const HF_CUTOFF_HZ: f64 = 5_000.0;

/// `n` samples of a sine at `f_hz`, amplitude `amp`.
pub fn sine(f_hz: f64, amp: f64, n: usize) -> Vec<f32> {
    (0..n)
        .map(|i| (amp * (2.0 * std::f64::consts::PI * f_hz * i as f64 / FS).sin()) as f32)
        .collect()
}

/// Energy above [`HF_CUTOFF_HZ`] of `x` (Hann-windowed).
pub fn hf_energy(x: &[f32]) -> f64 {
    let n = x.len();
    let mut planner = RealFftPlanner::<f64>::new();
    let fft = planner.plan_fft_forward(n);
    let mut buf: Vec<f64> = x
        .iter()
        .enumerate()
        .map(|(i, v)| {
            f64::from(*v) * (0.5 - 0.5 * (2.0 * std::f64::consts::PI * i as f64 / n as f64).cos())
        })
        .collect();
    let mut spec = fft.make_output_vec();
    fft.process(&mut buf, &mut spec).unwrap();
    spec.iter()
        .enumerate()
        .filter(|(k, _)| *k as f64 * FS / n as f64 > HF_CUTOFF_HZ)
        .map(|(_, c)| c.norm_sqr())
        .sum()
}
