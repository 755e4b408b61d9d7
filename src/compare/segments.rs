//! Split a recording into level segments (parts driven at one amplitude) and
//! silences, from the terminal voltage.
//!
//! The short-term RMS of the voltage over `window_s` windows is compared with
//! `silence_rel` × its maximum; runs of active windows form segments, short
//! gaps inside a segment are bridged, and active runs whose RMS differs by
//! more than `level_step_db` are split.

use serde::Serialize;

/// A span of samples `[start, end)`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub(crate) struct Span {
    /// First sample.
    pub(crate) start: usize,
    /// One past the last sample.
    pub(crate) end: usize,
}

impl Span {
    /// Number of samples.
    pub(crate) fn len(&self) -> usize {
        self.end - self.start
    }
}

/// A driven part of the recording.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub(crate) struct Segment {
    /// Samples of the segment.
    pub(crate) span: Span,
    /// RMS terminal voltage in the segment, V.
    pub(crate) voltage_rms_v: f64,
}

/// Options of the segmentation.
#[derive(Clone, Copy, Debug)]
pub(crate) struct SegmentOptions {
    /// Analysis window, s (default 10 ms).
    pub(crate) window_s: f64,
    /// A window is silent below this fraction of the largest window RMS (default 1e-3, −60 dB).
    pub(crate) silence_rel: f64,
    /// Gaps shorter than this inside a driven run are bridged, s (default 30 ms).
    pub(crate) min_gap_s: f64,
    /// A level change larger than this starts a new segment, dB (default 3 dB).
    pub(crate) level_step_db: f64,
    /// Segments shorter than this are dropped, s (default 50 ms).
    pub(crate) min_segment_s: f64,
}

impl Default for SegmentOptions {
    fn default() -> Self {
        Self {
            window_s: 0.01,
            silence_rel: 1e-3,
            min_gap_s: 0.03,
            level_step_db: 3.0,
            min_segment_s: 0.05,
        }
    }
}

/// Segments and silences of a recording.
#[derive(Clone, Debug, Default, Serialize)]
pub(crate) struct Segmentation {
    /// Driven segments in time order.
    pub(crate) segments: Vec<Segment>,
    /// Silent spans in time order.
    pub(crate) silences: Vec<Span>,
}

fn rms(x: &[f64]) -> f64 {
    if x.is_empty() {
        return 0.0;
    }
    (x.iter().map(|v| v * v).sum::<f64>() / x.len() as f64).sqrt()
}

/// Segment `voltage` (V) sampled at `sample_rate_hz`.
pub(crate) fn segment(voltage: &[f64], sample_rate_hz: f64, opts: &SegmentOptions) -> Segmentation {
    let win = ((opts.window_s * sample_rate_hz).round() as usize).max(1);
    let n_win = voltage.len() / win;
    if n_win == 0 {
        return Segmentation::default();
    }
    let levels: Vec<f64> = (0..n_win)
        .map(|w| rms(&voltage[w * win..(w + 1) * win]))
        .collect();
    let max = levels.iter().cloned().fold(0.0, f64::max);
    let thresh = max * opts.silence_rel;
    let mut active: Vec<bool> = levels.iter().map(|&l| l > thresh && max > 0.0).collect();
    // Bridge short gaps between active windows.
    let min_gap = ((opts.min_gap_s / opts.window_s).round() as usize).max(1);
    let mut w = 0;
    while w < n_win {
        if !active[w] {
            let start = w;
            while w < n_win && !active[w] {
                w += 1;
            }
            if start > 0 && w < n_win && w - start < min_gap {
                active[start..w].iter_mut().for_each(|a| *a = true);
            }
        } else {
            w += 1;
        }
    }
    // Runs; split active runs at level steps (compare with the run's running median-ish level).
    let mut out = Segmentation::default();
    let min_seg = ((opts.min_segment_s / opts.window_s).round() as usize).max(1);
    let step = 10f64.powf(opts.level_step_db / 20.0);
    let mut w = 0;
    while w < n_win {
        let start = w;
        let a = active[w];
        while w < n_win && active[w] == a {
            w += 1;
        }
        let end = if w == n_win { voltage.len() } else { w * win };
        if !a {
            out.silences.push(Span {
                start: start * win,
                end,
            });
            continue;
        }
        // Split [start, w) at level steps: boundaries j where the mean level
        // of the 3 windows before and after differ by more than the step, at
        // the local maximum of that difference.
        let k = 3usize;
        let mean =
            |lo: usize, hi: usize| levels[lo..hi].iter().sum::<f64>() / (hi - lo).max(1) as f64;
        let jump = |j: usize| {
            let (lo, hi) = (j.saturating_sub(k).max(start), (j + k).min(w));
            let (a, b) = (mean(lo, j).max(1e-300), mean(j, hi).max(1e-300));
            (a / b).ln().abs()
        };
        let mut seg_start = start;
        for j in start + 1..w {
            let r = jump(j);
            if r > step.ln()
                && (j.saturating_sub(k).max(start + 1)..(j + k + 1).min(w)).all(|i| jump(i) <= r)
                && j - seg_start >= min_seg
            {
                push_segment(&mut out, voltage, seg_start * win, j * win, min_seg * win);
                seg_start = j;
            }
        }
        push_segment(&mut out, voltage, seg_start * win, end, min_seg * win);
    }
    out
}

fn push_segment(out: &mut Segmentation, voltage: &[f64], start: usize, end: usize, min_len: usize) {
    if end > start && end - start >= min_len {
        out.segments.push(Segment {
            span: Span { start, end },
            voltage_rms_v: rms(&voltage[start..end]),
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_levels_and_silences() {
        let fs = 1000.0;
        let mut v = vec![0.0; 200];
        v.extend((0..500).map(|i| (i as f64 * 0.3).sin()));
        v.extend(vec![0.0; 200]);
        v.extend((0..500).map(|i| 4.0 * (i as f64 * 0.3).sin()));
        v.extend((0..500).map(|i| 0.5 * (i as f64 * 0.3).sin()));
        let s = segment(&v, fs, &SegmentOptions::default());
        assert_eq!(s.segments.len(), 3, "{s:?}");
        assert_eq!(s.silences.len(), 2, "{s:?}");
        assert!((s.segments[1].voltage_rms_v / s.segments[0].voltage_rms_v - 4.0).abs() < 0.3);
    }
}
