//! Displacement limits after Klippel's thresholds, and Xmax = the smallest of them.
//!
//! Definitions used here (x in m, x > 0 = coil out, as model.md):
//! - **X_Bl**: the smallest |x| (either side) where `Bl(x) = 0.82·Bl(0)`.
//! - **X_C**: the smallest |x| where `Cms(x) = 1/Kms(x)` has fallen to `0.75·Cms(0)`.
//! - **X_L**: the smallest peak displacement X of a low tone at which the inductance
//!   variation modulates the current of a high tone by 10 % (second- or third-order
//!   modulation distortion in the current, whichever is larger). Closed form used: in the
//!   high-frequency limit `ω·Le ≫ Re` (the worst case; at lower f the resistance dilutes the
//!   effect) a voltage-driven coil passes `i_h ∝ 1/Le(x)`; with `x = X·cos θ`,
//!   `Le(0)/Le(X·cos θ) = a0 + a1·cos θ + a2·cos 2θ + …`, so the sidebands at
//!   `f_high ± f_low` have amplitude `a1/2` each and `d2_i = |a1|/|a0|`, `d3_i = |a2|/|a0|`
//!   (IEC 60268-5 definitions). Symmetric in X: side "both".
//! - **X_d** (Doppler): the peak displacement X at which the Doppler phase modulation of a
//!   high tone `f_high` gives `d2 = 10 %`. Pressure `∝ cos(ω_h·(t + x(t)/c))` with
//!   `x = X·cos ω_l t` is phase modulated with index `β = 2π·f_high·X/c`; by Jacobi–Anger
//!   the carrier is `J0(β)` and each first sideband `J1(β)`, so `d2 = 2·J1(β)/J0(β) ≈ β`.
//!   Solving `2·J1(β)/J0(β) = 0.1` gives `β = 0.09975…`, `X_d = β·c/(2π·f_high)`. The small
//!   amplitude modulation of the radiation term is neglected.
//! - **Xmax** = min(X_Bl, X_C, X_L, X_d) over those that were reached.

/// Which side of the rest position limits.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Side {
    /// x > 0 (coil out).
    Positive,
    /// x < 0 (coil in).
    Negative,
    /// A peak-amplitude criterion (symmetric in X).
    Both,
}

/// One displacement limit.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Limit {
    /// "X_Bl", "X_C", "X_L", "X_d".
    pub name: &'static str,
    /// The limit |x| in m; `None` when the threshold is not reached within `searched_m`.
    pub excursion_m: Option<f64>,
    /// The limiting side.
    pub side: Side,
    /// The criterion in words, with its threshold.
    pub criterion: String,
    /// How far the search went, in m (the curve's data range on that side, or the stated span).
    pub searched_m: f64,
}

/// The first |x| in `(0, span_m]` along `direction` (+1 or −1) where `ratio(x)` reaches
/// `threshold` coming from `ratio(0)`, refined by bisection to 1e-12 m. `None` if not reached.
pub(crate) fn first_crossing(
    ratio: impl Fn(f64) -> f64,
    threshold: f64,
    direction: f64,
    span_m: f64,
) -> Option<f64> {
    const STEPS: usize = 4000;
    let start_above = ratio(0.0) > threshold;
    let reached = |x: f64| (ratio(direction * x) > threshold) != start_above;
    let step = span_m / STEPS as f64;
    let mut prev = 0.0;
    for s in 1..=STEPS {
        let x = s as f64 * step;
        if reached(x) {
            let (mut lo, mut hi) = (prev, x);
            while hi - lo > 1e-12 {
                let mid = 0.5 * (lo + hi);
                if reached(mid) {
                    hi = mid;
                } else {
                    lo = mid;
                }
            }
            return Some(0.5 * (lo + hi));
        }
        prev = x;
    }
    None
}

/// A two-sided limit: the smaller crossing of `ratio` through `threshold` on `(0, pos_span_m]`
/// and `[−neg_span_m, 0)`, with its side (`Both` when the two agree to 1e-6 relative).
pub fn two_sided_limit(
    name: &'static str,
    criterion: String,
    ratio: impl Fn(f64) -> f64,
    threshold: f64,
    neg_span_m: f64,
    pos_span_m: f64,
) -> Limit {
    let pos = first_crossing(&ratio, threshold, 1.0, pos_span_m);
    let neg = first_crossing(&ratio, threshold, -1.0, neg_span_m);
    let (excursion_m, side) = match (pos, neg) {
        (Some(p), Some(n)) if (p - n).abs() <= 1e-6 * p.max(n) => (Some(p.min(n)), Side::Both),
        (Some(p), Some(n)) if n < p => (Some(n), Side::Negative),
        (Some(p), _) => (Some(p), Side::Positive),
        (None, Some(n)) => (Some(n), Side::Negative),
        (None, None) => (None, Side::Both),
    };
    Limit {
        name,
        excursion_m,
        side,
        criterion,
        searched_m: neg_span_m.min(pos_span_m),
    }
}

/// X_Bl: `Bl(x)/Bl(0)` falls to 0.82.
pub fn x_bl(bl: impl Fn(f64) -> f64, neg_span_m: f64, pos_span_m: f64) -> Limit {
    let b0 = bl(0.0);
    two_sided_limit(
        "X_Bl",
        "Bl(x) = 82 % of Bl(0)".into(),
        |x| bl(x) / b0,
        0.82,
        neg_span_m,
        pos_span_m,
    )
}

/// X_C: `Cms(x)/Cms(0) = Kms(0)/Kms(x)` falls to 0.75.
pub fn x_c(kms: impl Fn(f64) -> f64, neg_span_m: f64, pos_span_m: f64) -> Limit {
    let k0 = kms(0.0);
    two_sided_limit(
        "X_C",
        "Cms(x) = 75 % of Cms(0)".into(),
        |x| k0 / kms(x),
        0.75,
        neg_span_m,
        pos_span_m,
    )
}

/// Current modulation distortion `(d2_i, d3_i)` of a high tone by the inductance variation at
/// low-tone peak displacement `x_peak_m` (high-frequency limit; see the module docs).
pub fn inductance_modulation(le: impl Fn(f64) -> f64, x_peak_m: f64) -> (f64, f64) {
    const POINTS: usize = 512; // trapezoid rule on a periodic integrand: spectrally accurate
    let le0 = le(0.0);
    let (mut a0, mut a1, mut a2) = (0.0, 0.0, 0.0);
    for j in 0..POINTS {
        let theta = 2.0 * std::f64::consts::PI * j as f64 / POINTS as f64;
        let m = le0 / le(x_peak_m * theta.cos());
        a0 += m;
        a1 += m * theta.cos();
        a2 += m * (2.0 * theta).cos();
    }
    let n = POINTS as f64;
    let (a0, a1, a2) = (a0 / n, 2.0 * a1 / n, 2.0 * a2 / n);
    (a1.abs() / a0.abs(), a2.abs() / a0.abs())
}

/// X_L: the smallest peak displacement in `(0, span_m]` where the larger of `d2_i`, `d3_i`
/// (see [`inductance_modulation`]) reaches 10 %.
pub fn x_l(le: impl Fn(f64) -> f64, span_m: f64) -> Limit {
    let crit = |x: f64| {
        let (d2, d3) = inductance_modulation(&le, x.abs());
        d2.max(d3)
    };
    let excursion_m = first_crossing(crit, 0.10, 1.0, span_m);
    Limit {
        name: "X_L",
        excursion_m,
        side: Side::Both,
        criterion:
            "10 % modulation distortion (d2 or d3) in the current of a high tone, ωLe ≫ Re limit"
                .into(),
        searched_m: span_m,
    }
}

/// Bessel function of the first kind `J_n(β)` by its power series (accurate for |β| < 5).
pub fn bessel_j(n: u32, beta: f64) -> f64 {
    let half = beta / 2.0;
    let mut term = half.powi(n as i32) / (1..=n).map(f64::from).product::<f64>();
    let mut sum = term;
    for k in 1..40 {
        term *= -(half * half) / (k as f64 * (k + n) as f64);
        sum += term;
    }
    sum
}

/// Doppler `d2 = 2·J1(β)/J0(β)` with `β = 2π·f_high·x_peak/c`.
pub fn doppler_d2(high_hz: f64, x_peak_m: f64, speed_of_sound_m_per_s: f64) -> f64 {
    let beta = 2.0 * std::f64::consts::PI * high_hz * x_peak_m / speed_of_sound_m_per_s;
    2.0 * bessel_j(1, beta) / bessel_j(0, beta)
}

/// X_d: the peak displacement giving Doppler `d2 = 10 %` for a high tone at `high_hz`.
pub fn x_d(high_hz: f64, speed_of_sound_m_per_s: f64) -> Limit {
    // β solving 2·J1(β)/J0(β) = 0.1, by bisection on [0, 0.2] (the ratio is monotone there).
    let (mut lo, mut hi) = (0.0_f64, 0.2_f64);
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if 2.0 * bessel_j(1, mid) / bessel_j(0, mid) < 0.1 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let beta = 0.5 * (lo + hi);
    let x = beta * speed_of_sound_m_per_s / (2.0 * std::f64::consts::PI * high_hz);
    Limit {
        name: "X_d",
        excursion_m: Some(x),
        side: Side::Both,
        criterion: format!(
            "10 % Doppler d2 at f_high = {high_hz} Hz (c = {speed_of_sound_m_per_s:.1} m/s)"
        ),
        searched_m: f64::INFINITY,
    }
}

/// Speed of sound in dry air at `ambient_c` °C: `331.3·sqrt(1 + T/273.15)` m/s.
pub fn speed_of_sound_m_per_s(ambient_c: f64) -> f64 {
    331.3 * (1.0 + ambient_c / 273.15).sqrt()
}

/// The smallest limit that was reached (Xmax), if any.
pub fn xmax(limits: &[Limit]) -> Option<&Limit> {
    limits
        .iter()
        .filter(|l| l.excursion_m.is_some())
        .min_by(|a, b| {
            a.excursion_m
                .partial_cmp(&b.excursion_m)
                .expect("finite limits")
        })
}

/// Default high-tone frequency of the Doppler limit X_d, Hz (the top of the paper's f1 sweeps
/// is 2 kHz; 1 kHz is a typical upper band edge of a woofer).
pub const DOPPLER_HIGH_HZ: f64 = 1000.0;

/// Search spans (negative side, positive side) in m of a curve's data range, shifted by
/// `shift_m` (Bl(x + shift)), capped at 50 mm.
fn spans(range_m: (f64, f64), shift_m: f64) -> (f64, f64) {
    let cap = |v: f64| {
        if v.is_finite() && v > 0.0 {
            v.min(0.05)
        } else {
            0.05
        }
    };
    (cap(shift_m - range_m.0), cap(range_m.1 - shift_m))
}

/// X_Bl, X_C, X_L, X_d of `speaker` (Bl evaluated at `x + coil_shift_m`), searched over each
/// curve's data range; X_d for a high tone at `doppler_high_hz` and the speed of sound at the
/// speaker's ambient temperature.
pub fn speaker_limits(speaker: &crate::model::Speaker, doppler_high_hz: f64) -> Vec<Limit> {
    let shift = speaker.coil_shift_m;
    let (bn, bp) = spans(speaker.bl.range_m(), shift);
    let (kn, kp) = spans(speaker.kms.range_m(), 0.0);
    let (ln, lp) = spans(speaker.le.range_m(), 0.0);
    vec![
        x_bl(|x| speaker.bl.value(x + shift), bn, bp),
        x_c(|x| speaker.kms.value(x), kn, kp),
        x_l(|x| speaker.le.value(x), ln.min(lp)),
        x_d(doppler_high_hz, speed_of_sound_m_per_s(speaker.ambient_c)),
    ]
}
