//! Noise-floor estimate of a measured channel from silent spans (the
//! recording's pauses).

use super::segments::Span;

/// RMS of the measured channel in the silences, using only the second half of
/// each silence (the first half still holds the decay of the last segment).
/// `None` when there is no usable silence (fewer than 32 samples).
pub(crate) fn noise_rms_from_silences(measured: &[f64], silences: &[Span]) -> Option<f64> {
    let (mut sum, mut count) = (0.0, 0usize);
    for s in silences {
        let end = s.end.min(measured.len());
        let start = (s.start + s.len() / 2).min(end);
        // Remove a straight line from the piece: slow drift (creep) is not noise.
        let piece = &measured[start..end];
        if piece.len() < 16 {
            continue;
        }
        let n = piece.len() as f64;
        let tm = (n - 1.0) / 2.0;
        let mean = piece.iter().sum::<f64>() / n;
        let (mut stt, mut sty) = (0.0, 0.0);
        for (k, v) in piece.iter().enumerate() {
            stt += (k as f64 - tm).powi(2);
            sty += (k as f64 - tm) * (v - mean);
        }
        let slope = if stt > 0.0 { sty / stt } else { 0.0 };
        sum += piece
            .iter()
            .enumerate()
            .map(|(k, v)| (v - mean - slope * (k as f64 - tm)).powi(2))
            .sum::<f64>();
        count += piece.len();
    }
    (count >= 32).then(|| (sum / count as f64).sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lcg_noise(n: usize, amp: f64) -> Vec<f64> {
        let mut s = 12345u64;
        (0..n)
            .map(|_| {
                s = s
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                // uniform in [-1,1): rms 1/sqrt(3)
                amp * ((s >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0) * 3f64.sqrt()
            })
            .collect()
    }

    #[test]
    fn silences_give_the_known_noise() {
        let n = 8000;
        let noise = lcg_noise(n, 0.01);
        let s = noise_rms_from_silences(&noise, &[Span { start: 0, end: n }]).unwrap();
        assert!((s / 0.01 - 1.0).abs() < 0.05, "{s}");
    }
}
