//! The start's search: the parameters that set the model's frequencies, moved until every
//! measured frequency sits on the model's nearest one of its configuration.
//!
//! The cost is, in log frequency, `Σ min(d², c²) / N + λ Σ ln²(x / x₀)`, `d` the distance of
//! a measured frequency to the model's nearest frequency of the same configuration, `c` a cap
//! (a feature the model has no frequency near is an outlier: a spurious peak, or a resonance
//! the model does not have) and a weak pull to the rig file's values `x₀` (a parameter the
//! features do not inform stays where the rig file put it). It is searched on a grid in log
//! parameters over the whole start range, then refined by a compass search from the grid's
//! best point; nearest-frequency association makes the cost piecewise smooth, so no gradient
//! is used.

use flexarm_simulate::{ArmModel, ParamSet};

use super::features::Feature;
use super::model_hz::model_hz;

/// Outlier cap `c` in log frequency (a feature further than 10 % from every model frequency
/// of its configuration counts as 10 %).
pub const CAP: f64 = 0.095;
/// Weight `λ` of the pull to the rig file's values.
pub const PRIOR: f64 = 1e-4;

/// One parameter the search moves, on a log scale between `lo` and `hi` (as factors of the
/// rig file's value).
#[derive(Debug, Clone)]
pub struct Axis {
    /// Parameter name.
    pub name: String,
    /// The rig file's (or the caller's) value.
    pub x0: f64,
    /// Lowest factor searched.
    pub lo: f64,
    /// Highest factor searched.
    pub hi: f64,
}

/// The search's outcome.
#[derive(Debug, Clone)]
pub struct Matched {
    /// Values per axis.
    pub values: Vec<f64>,
    /// Per feature, the model's nearest frequency at `values` (`None`: none of its kind).
    pub model_hz: Vec<Option<f64>>,
    /// The cost at `values`.
    pub cost: f64,
    /// Cost evaluations spent.
    pub evaluations: usize,
}

/// The cost's data part at a model: per feature, the model's nearest frequency, and
/// `Σ min(d², c²) / N`.
pub fn association(m: &ArmModel, features: &[Feature]) -> (Vec<Option<f64>>, f64) {
    let mut cache: Vec<(super::features::FeatureKind, Option<Vec<f64>>)> = Vec::new();
    let mut near = Vec::with_capacity(features.len());
    let mut sum = 0.0;
    for f in features {
        let hz = match cache.iter().find(|(k, _)| *k == f.kind) {
            Some((_, v)) => v.clone(),
            None => {
                let v = model_hz(m, &f.kind);
                cache.push((f.kind, v.clone()));
                v
            }
        };
        let best = hz.as_ref().and_then(|v| {
            v.iter()
                .copied()
                .filter(|h| *h > 0.0)
                .min_by(|a, b| (a / f.hz).ln().abs().total_cmp(&(b / f.hz).ln().abs()))
        });
        let d = best.map(|b| (b / f.hz).ln()).unwrap_or(CAP);
        sum += d.powi(2).min(CAP * CAP);
        near.push(best);
    }
    (near, sum / features.len().max(1) as f64)
}

/// Grid points refined by the compass search (nearest-frequency association makes the
/// cost piecewise: a grid's lowest point can sit in a piece next to the right one).
const POLISHED: usize = 8;

/// Grid points per axis, by the number of axes (about 2000 evaluations in all).
fn grid_points(axes: usize) -> usize {
    match axes {
        0 => 0,
        1 => 61,
        2 => 41,
        3 => 13,
        4 => 7,
        _ => 5,
    }
}

/// Searches `axes` of `p` (values written into a copy) so that `base` with them matches
/// `features`.
pub fn search(base: &ArmModel, p: &ParamSet, axes: &[Axis], features: &[Feature]) -> Matched {
    let mut evaluations = 0usize;
    let mut cost_at = |u: &[f64]| -> f64 {
        evaluations += 1;
        let mut q = p.clone();
        for (a, &ui) in axes.iter().zip(u) {
            if q.set(&a.name, a.x0 * ui.exp()).is_err() {
                return f64::INFINITY;
            }
        }
        let Ok(m) = base.with_params(&q) else {
            return f64::INFINITY;
        };
        let (_, data) = association(&m, features);
        data + PRIOR * u.iter().map(|v| v * v).sum::<f64>()
    };
    let n = axes.len();
    let k = grid_points(n);
    let lo: Vec<f64> = axes.iter().map(|a| a.lo.ln()).collect();
    let hi: Vec<f64> = axes.iter().map(|a| a.hi.ln()).collect();
    // The rig file's values, then the grid; the lowest POLISHED points are each refined.
    let mut ranked: Vec<(f64, Vec<f64>)> = vec![(cost_at(&vec![0.0; n]), vec![0.0; n])];
    let total = k.pow(n as u32);
    let mut u = vec![0.0; n];
    for idx in 0..total {
        let mut r = idx;
        for d in 0..n {
            let i = r % k;
            r /= k;
            u[d] = lo[d] + (hi[d] - lo[d]) * i as f64 / (k - 1).max(1) as f64;
        }
        let c = cost_at(&u);
        if c.is_finite() {
            ranked.push((c, u.clone()));
        }
    }
    ranked.sort_by(|a, b| a.0.total_cmp(&b.0));
    ranked.truncate(POLISHED);
    let step0: f64 = if k > 1 {
        (0..n)
            .map(|d| (hi[d] - lo[d]) / (k - 1) as f64)
            .fold(0.0, f64::max)
    } else {
        0.0
    };
    let (mut best, mut best_u) = (f64::INFINITY, vec![0.0; n]);
    for (c0, u0) in ranked {
        // Compass search: each axis ± step, the step halved when no move improves.
        let (mut c, mut at) = (c0, u0);
        let mut step = step0;
        while step > 1e-6 {
            let mut moved = false;
            for d in 0..n {
                for s in [step, -step] {
                    let mut t = at.clone();
                    t[d] += s;
                    let ct = cost_at(&t);
                    if ct < c {
                        c = ct;
                        at = t;
                        moved = true;
                    }
                }
            }
            if !moved {
                step *= 0.5;
            }
        }
        if c < best {
            best = c;
            best_u = at;
        }
    }
    let values: Vec<f64> = axes
        .iter()
        .zip(&best_u)
        .map(|(a, u)| a.x0 * u.exp())
        .collect();
    let mut q = p.clone();
    for (a, v) in axes.iter().zip(&values) {
        let _ = q.set(&a.name, *v);
    }
    let model_hz = base
        .with_params(&q)
        .map(|m| association(&m, features).0)
        .unwrap_or_else(|_| vec![None; features.len()]);
    Matched {
        values,
        model_hz,
        cost: best,
        evaluations,
    }
}
