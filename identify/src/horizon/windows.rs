//! Prediction windows of a run: where each k-step-ahead prediction starts, which samples
//! estimate its initial state and which are scored.

/// Fewest samples that estimate a window's initial state, whatever the horizon: the
/// simulator's delay line and filter start empty at the window's start (see
/// [`crate::horizon::state`]), and a few delay lengths of estimation data absorb that.
pub const MIN_ESTIMATION_SAMPLES: usize = 20;

/// One prediction window `[start, end)`: the state at `start` is estimated from the
/// measured outputs over `[start, scored)`, and only `[scored, end)` is scored.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Window {
    /// First sample of the estimation segment (`s − m`).
    pub start: usize,
    /// First scored sample (`s`).
    pub scored: usize,
    /// One past the last scored sample (`s + h`).
    pub end: usize,
}

impl Window {
    /// Samples of the estimation segment (`m`).
    pub fn estimation_len(&self) -> usize {
        self.scored - self.start
    }

    /// Samples simulated for the window (`m + h`).
    pub fn len(&self) -> usize {
        self.end - self.start
    }

    /// Whether the window has no samples.
    pub fn is_empty(&self) -> bool {
        self.end == self.start
    }
}

/// Samples of the estimation segment for a horizon of `h` samples: `max(h, 20)`.
pub fn estimation_len(h: usize) -> usize {
    h.max(MIN_ESTIMATION_SAMPLES)
}

/// The windows of a run of `n` samples for a horizon of `h` samples and an estimation
/// segment of `m` samples: scored starts `s = m, m + h, m + 2h, …`, each window
/// `[s − m, s + h)`, every one whole inside the run (a tail shorter than `h` is not scored).
/// The scored parts tile `[m, m + k h)` without overlap. Empty when `h` is 0 or the run is
/// shorter than `m + h`.
pub fn windows(n: usize, h: usize, m: usize) -> Vec<Window> {
    if h == 0 {
        return Vec::new();
    }
    let mut out = Vec::new();
    let mut s = m;
    while s + h <= n {
        out.push(Window {
            start: s - m,
            scored: s,
            end: s + h,
        });
        s += h;
    }
    out
}

/// Horizon of `horizon_s` seconds in samples of period `sample_period_s` (rounded, at least
/// 1); `None` for a non-finite or non-positive horizon or period.
pub fn horizon_samples(horizon_s: f64, sample_period_s: f64) -> Option<usize> {
    if !(horizon_s.is_finite() && horizon_s > 0.0 && sample_period_s.is_finite())
        || sample_period_s <= 0.0
    {
        return None;
    }
    let h = (horizon_s / sample_period_s).round();
    (h.is_finite() && h < usize::MAX as f64).then(|| (h as usize).max(1))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The scored parts tile the run after the estimation segment, each preceded by its `m`
    /// estimation samples, and the tail shorter than `h` is dropped.
    #[test]
    fn windows_tile_the_scored_part() {
        let w = windows(105, 20, 30);
        // s = 30, 50, 70 (70 + 20 = 90 ≤ 105), 90 + 20 = 110 > 105.
        assert_eq!(w.len(), 3);
        for (j, x) in w.iter().enumerate() {
            assert_eq!(x.scored, 30 + 20 * j);
            assert_eq!(x.estimation_len(), 30);
            assert_eq!(x.end - x.scored, 20);
            assert_eq!(x.len(), 50);
        }
        for p in w.windows(2) {
            assert_eq!(p[0].end, p[1].scored);
        }
        assert_eq!(w[0].start, 0);
    }

    #[test]
    fn short_runs_and_zero_horizons_have_no_windows() {
        assert!(windows(49, 20, 30).is_empty());
        assert_eq!(windows(50, 20, 30).len(), 1);
        assert!(windows(1000, 0, 30).is_empty());
    }

    #[test]
    fn horizon_in_samples() {
        assert_eq!(horizon_samples(0.020, 1e-3), Some(20));
        assert_eq!(horizon_samples(0.100, 1e-3), Some(100));
        assert_eq!(horizon_samples(1e-6, 1e-3), Some(1));
        assert_eq!(horizon_samples(0.0, 1e-3), None);
        assert_eq!(horizon_samples(f64::NAN, 1e-3), None);
        assert_eq!(horizon_samples(0.1, 0.0), None);
        assert_eq!(estimation_len(5), 20);
        assert_eq!(estimation_len(100), 100);
    }
}
