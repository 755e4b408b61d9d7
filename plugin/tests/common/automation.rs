//! Random automation for the host tests: a small deterministic generator (xorshift64*, so
//! failures reproduce) and random CLAP values, hostile ones included.

/// xorshift64* (Vigna): not cryptographic, fast, reproducible.
pub struct Rng(u64);

impl Rng {
    /// A generator from a non-zero seed.
    pub fn new(seed: u64) -> Rng {
        Rng(seed.max(1))
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }

    /// Uniform in `0..n` (`n` ≥ 1).
    pub fn below(&mut self, n: u64) -> u64 {
        self.next_u64() % n
    }

    /// Uniform in [0, 1].
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / ((1u64 << 53) - 1) as f64
    }
}

/// The parameters whose change rebuilds the engine set.
pub const REBUILD_IDS: [&str; 5] = [
    "preset",
    "enclosure",
    "quality",
    "comp_mismatch",
    "prot_lookahead_ms",
];

/// A random CLAP value for a parameter whose CLAP range is `0..=max` (continuous ones
/// report 0..1, stepped ones their index range): the ends a quarter of the time, else uniform
/// (an index for a stepped parameter).
pub fn random_value(rng: &mut Rng, max: f64, stepped: bool) -> f64 {
    match rng.below(8) {
        0 => 0.0,
        1 => max,
        _ if stepped => rng.below(max as u64 + 1) as f64,
        _ => rng.unit() * max,
    }
}

/// What a misbehaving host may send: NaN, infinities, far out of range, negative zero,
/// denormal, just outside the ends.
pub fn hostile_value(rng: &mut Rng, max: f64) -> f64 {
    const VALUES: [f64; 10] = [
        f64::NAN,
        f64::INFINITY,
        f64::NEG_INFINITY,
        -1e300,
        1e300,
        -0.0,
        4.9e-324,
        -1e-9,
        f64::MAX,
        -1.0,
    ];
    match rng.below(VALUES.len() as u64 + 1) {
        k if (k as usize) < VALUES.len() => VALUES[k as usize],
        _ => max + 1e-6,
    }
}
