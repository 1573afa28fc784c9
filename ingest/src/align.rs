//! Alignment of asynchronously sampled signals onto the command (`tau_cmd`) clock.
//!
//! Each signal contributes, at each command instant, its *nearest measured sample* (no
//! interpolation, so no value is made up); the distance in time to that sample is the
//! *reach*. A reach beyond the tolerance is a gap: an error, or a split point.

use crate::signal::Role;

/// A time series of one signal: times (ns, strictly increasing) and values.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Series {
    /// Sample times, ns since the epoch.
    pub times_ns: Vec<u64>,
    /// Values, SI.
    pub values: Vec<f64>,
}

/// Result of aligning one signal.
#[derive(Debug, Clone, PartialEq)]
pub struct Aligned {
    /// The value picked for each command instant.
    pub values: Vec<f64>,
    /// The reach for each command instant, ns.
    pub reach_ns: Vec<u64>,
}

/// Nearest-sample alignment of `s` onto `clock` (both sorted). `s` must be non-empty.
pub fn nearest(clock: &[u64], s: &Series) -> Aligned {
    let n = clock.len();
    let mut values = Vec::with_capacity(n);
    let mut reach_ns = Vec::with_capacity(n);
    let times = &s.times_ns;
    let mut j = 0usize;
    for &tc in clock {
        while j + 1 < times.len() && times[j + 1] <= tc {
            j += 1;
        }
        // candidates: j (<= tc, unless tc precedes every sample) and j + 1 (> tc)
        let d0 = times[j].abs_diff(tc);
        let (k, d) = if j + 1 < times.len() {
            let d1 = times[j + 1].abs_diff(tc);
            if d1 < d0 {
                (j + 1, d1)
            } else {
                (j, d0)
            }
        } else {
            (j, d0)
        };
        values.push(s.values[k]);
        reach_ns.push(d);
    }
    Aligned { values, reach_ns }
}

/// One stretch of command instants without gaps: `start..end` indices into the clock.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Segment {
    /// First index.
    pub start: usize,
    /// One past the last index.
    pub end: usize,
}

/// The first gap found: the role, the clock index and the reach.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gap {
    /// Signal with the gap.
    pub role: Role,
    /// Index into the clock.
    pub index: usize,
    /// Reach at that instant, ns.
    pub reach_ns: u64,
}

/// Split the clock into gap-free segments. `aligned` are the aligned signals; an instant is
/// bad when any signal reaches farther than `tolerance_ns`. Returns the segments and the first
/// gap, if any.
pub fn segments(
    n: usize,
    aligned: &[(Role, Aligned)],
    tolerance_ns: u64,
) -> (Vec<Segment>, Option<Gap>) {
    let mut bad = vec![false; n];
    let mut first: Option<Gap> = None;
    for (role, a) in aligned {
        for (i, &r) in a.reach_ns.iter().enumerate() {
            if r > tolerance_ns {
                bad[i] = true;
                if first.is_none_or(|g| i < g.index) {
                    first = Some(Gap {
                        role: *role,
                        index: i,
                        reach_ns: r,
                    });
                }
            }
        }
    }
    let mut segs = Vec::new();
    let mut start = None;
    for (i, &b) in bad.iter().enumerate() {
        match (b, start) {
            (false, None) => start = Some(i),
            (true, Some(s)) => {
                segs.push(Segment { start: s, end: i });
                start = None;
            }
            _ => {}
        }
    }
    if let Some(s) = start {
        segs.push(Segment { start: s, end: n });
    }
    (segs, first)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_picks_measured_samples_only() {
        let clock = [0u64, 1000, 2000, 3000, 4000];
        let s = Series {
            times_ns: vec![100, 1900, 4000],
            values: vec![1.0, 2.0, 3.0],
        };
        let a = nearest(&clock, &s);
        assert_eq!(a.values, vec![1.0, 1.0, 2.0, 3.0, 3.0]);
        assert_eq!(a.reach_ns, vec![100, 900, 100, 1000, 0]);
        for v in &a.values {
            assert!(s.values.contains(v));
        }
    }

    #[test]
    fn segments_split_at_gaps() {
        let a = Aligned {
            values: vec![0.0; 6],
            reach_ns: vec![0, 0, 5000, 0, 0, 0],
        };
        let (segs, gap) = segments(6, &[(Role::Force, a)], 1000);
        assert_eq!(
            segs,
            vec![Segment { start: 0, end: 2 }, Segment { start: 3, end: 6 }]
        );
        assert_eq!(gap.unwrap().index, 2);
    }
}
