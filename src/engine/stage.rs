//! A stage between the drive and the speaker (protection, compensation): drive in, drive out,
//! with a latency; and the adapter that runs one inside an offline render.

/// A real-time stage on the drive (V): `process` never allocates, locks or panics.
pub trait DriveStage {
    /// Host samples by which the stage's output lags its input.
    fn latency_samples(&self) -> usize;
    /// One block of drive (V) in, the same number out, `latency_samples()` later.
    fn process(&mut self, input: &[f32], out: &mut [f32]);
}

/// Wraps a block source of drive (V) for an offline render: the stage's drive, with its
/// latency removed (its first `latency_samples()` outputs dropped, the input's end
/// flushed with silence), so the output lines up with the input sample for sample.
/// Allocates one block.
pub fn staged_source<'a, S: DriveStage + ?Sized, E>(
    stage: &'a mut S,
    mut source: impl FnMut(&mut [f32]) -> Result<usize, E> + 'a,
) -> impl FnMut(&mut [f32]) -> Result<usize, E> + 'a {
    let mut skip = stage.latency_samples();
    let mut flush = stage.latency_samples();
    let mut ended = false;
    let mut block: Vec<f32> = Vec::new();
    move |buf: &mut [f32]| {
        if block.len() < buf.len() {
            block.resize(buf.len(), 0.0);
        }
        let mut filled = 0;
        while filled < buf.len() {
            let want = buf.len() - filled;
            let mut n = 0;
            if !ended {
                n = source(&mut block[..want])?;
                ended = n < want;
            }
            if ended {
                let pad = (want - n).min(flush);
                block[n..n + pad].iter_mut().for_each(|v| *v = 0.0);
                flush -= pad;
                n += pad;
            }
            if n == 0 {
                break;
            }
            let mut out = [0.0f32; 256];
            let mut k = 0;
            while k < n {
                let m = (n - k).min(out.len());
                stage.process(&block[k..k + m], &mut out[..m]);
                let drop = skip.min(m);
                skip -= drop;
                let keep = m - drop;
                buf[filled..filled + keep].copy_from_slice(&out[drop..m]);
                filled += keep;
                k += m;
            }
        }
        Ok(filled)
    }
}
