//! k-step-ahead fit % of a run and of a campaign: per window ([`crate::horizon::windows`]),
//! the state at the window's start estimated from the measured outputs
//! ([`crate::horizon::state`]), the model simulated from it through the scored samples, and
//! the fit % of the predictions over every scored sample of a block (run × signal), in the
//! blocks of the output-error problem ([`crate::problem::OeProblem`]: the same signals and
//! noise weights as the free-run fit %).
//!
//! A free-run simulation of a lightly damped or limit-cycling loop dephases from the
//! measured one over seconds, and its fit % is about 0 for any model, right or wrong; a
//! prediction over 20 or 100 ms from a state estimated from the data has not dephased and
//! still ranks models.
//!
//! Windows are evaluated in a plain loop (the identify crate has no thread pool), one
//! simulator per run reused across them.

use crate::campaign::FitRun;
use crate::error::{IdentifyError, Result};
use crate::horizon::state::{
    is_affine, shift_law, signal_of, structure_key, Observed, StateEstimator,
};
use crate::horizon::windows::{estimation_len, horizon_samples, windows};
use crate::problem::{Block, Method, OeProblem};
use crate::stats;
use flexarm_simulate::hybrid::{HybridOptions, HybridSim};
use flexarm_simulate::{ArmModel, Measurement};
use serde::{Deserialize, Serialize};

/// The default horizons, in s: 20 ms (a sixth of the first mode's period on the paper's rig)
/// and 100 ms (a few periods of it).
pub const DEFAULT_HORIZONS_S: [f64; 2] = [0.020, 0.100];

/// k-step-ahead fit % of one block (run × signal).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HorizonBlock {
    /// Run id.
    pub run_id: String,
    /// Signal (`theta`, `theta_dot`, `force`).
    pub signal: String,
    /// Fit % of the predictions over every scored sample of the run (−∞ when a window's
    /// simulation failed; NaN when the run has no whole window or its law cannot be
    /// shifted).
    pub fit_percent: f64,
    /// Windows scored.
    pub windows: usize,
}

/// k-step-ahead fit % of a set of runs at one horizon.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HorizonFit {
    /// Horizon in s.
    pub horizon_s: f64,
    /// Mean fit % over the blocks that have a score (NaN when none has).
    pub fit_percent: f64,
    /// Per block.
    pub blocks: Vec<HorizonBlock>,
}

impl HorizonFit {
    /// The mean over the scored blocks, each no lower than `floor_percent` (NaN when none
    /// is scored).
    pub fn mean_floored(&self, floor_percent: f64) -> f64 {
        let v: Vec<f64> = self
            .blocks
            .iter()
            .map(|b| b.fit_percent)
            .filter(|f| !f.is_nan())
            .map(|f| f.max(floor_percent))
            .collect();
        if v.is_empty() {
            f64::NAN
        } else {
            v.iter().sum::<f64>() / v.len() as f64
        }
    }
}

/// The predictions of one run at one horizon: per block of the run, the measured and the
/// predicted samples of every scored window, concatenated; `None` when the run's law
/// cannot be shifted; a block's predictions `None` when a simulation failed.
struct RunPrediction {
    measured: Vec<Vec<f64>>,
    predicted: Vec<Option<Vec<f64>>>,
    windows: usize,
}

/// Predicts one run (`k`) at a horizon of `h` samples on `model` (ideal measurements).
fn predict_run(
    problem: &OeProblem<'_>,
    model: &ArmModel,
    k: usize,
    blocks: &[&Block],
    h: usize,
    sim: &mut HybridSim,
) -> Option<RunPrediction> {
    let run = &problem.runs()[k];
    let ts = run.sample_period_s;
    let (law, _) = problem.law_for(model, k).ok()?;
    let n = problem.run_len(k);
    let m = estimation_len(h);
    let ws = windows(n, h, m);
    let mut out = RunPrediction {
        measured: vec![Vec::new(); blocks.len()],
        predicted: vec![Some(Vec::new()); blocks.len()],
        windows: 0,
    };
    if ws.is_empty() {
        return Some(out);
    }
    let ys: Vec<&[f64]> = blocks.iter().map(|b| problem.measured(b)).collect();
    if ys.iter().any(|y| y.len() < n) {
        return None;
    }
    let affine = is_affine(model);
    let nx = sim.n_x();
    let mut est = StateEstimator::new(sim, affine);
    let mut guess = vec![0.0; nx];
    for w in &ws {
        let shifted = shift_law(&law, w.start, w.len(), ts)?;
        let obs: Vec<Observed<'_>> = blocks
            .iter()
            .zip(&ys)
            .map(|(b, y)| Observed {
                signal: b.signal,
                y: &y[w.start..w.scored],
                sigma: b.sigma,
            })
            .collect();
        let key = structure_key(&shifted, m, ts);
        // An affine model's answer does not depend on the guess: rest is as good as any.
        let x0 = est.estimate(&shifted, &obs, &guess, key).x0;
        let tr = est.sim().run_with_state(&shifted, w.len(), Some(&x0));
        for (i, (b, y)) in blocks.iter().zip(&ys).enumerate() {
            out.measured[i].extend_from_slice(&y[w.scored..w.end]);
            let got = tr.as_ref().ok().and_then(|(tr, _)| {
                let s = signal_of(tr, b.signal);
                (s.len() == w.len()).then(|| &s[m..])
            });
            match (got, &mut out.predicted[i]) {
                (Some(s), Some(p)) if s.iter().all(|v| v.is_finite()) => p.extend_from_slice(s),
                _ => out.predicted[i] = None,
            }
        }
        out.windows += 1;
        if !affine {
            // Next window's guess: this window's state carried on by h samples (the next
            // window starts h samples later).
            if let Ok((_, x)) = est.sim().run_with_state(&shifted, h, Some(&x0)) {
                if x.iter().all(|v| v.is_finite()) {
                    guess = x;
                }
            }
        }
    }
    Some(out)
}

/// k-step-ahead fit % of `model` (its parameters as they are) on the runs `only` of `runs`
/// (every run when `None`), driven as `method` drives them, at each of `horizons_s`.
/// Blocks, signals and noise weights are those of the output-error problem on `runs`.
pub fn horizon_fits(
    model: &ArmModel,
    runs: &[FitRun],
    method: Method,
    horizons_s: &[f64],
    only: Option<&[usize]>,
) -> Result<Vec<HorizonFit>> {
    let p = model.params();
    let any = p
        .params
        .first()
        .map(|q| q.name.clone())
        .ok_or_else(|| IdentifyError::Param {
            name: "params".into(),
            reason: "the model has no parameters".into(),
        })?;
    let problem = OeProblem::new(model, &p, &[any], runs, method)?;
    let mut ideal = model.clone();
    ideal.measurement = Measurement::default();
    let picked: Vec<usize> = match only {
        Some(v) => v.iter().copied().filter(|&k| k < runs.len()).collect(),
        None => (0..runs.len()).collect(),
    };
    let mut fits: Vec<HorizonFit> = horizons_s
        .iter()
        .map(|&h| HorizonFit {
            horizon_s: h,
            fit_percent: f64::NAN,
            blocks: Vec::new(),
        })
        .collect();
    for &k in &picked {
        let blocks: Vec<&Block> = problem.blocks().iter().filter(|b| b.run == k).collect();
        if blocks.is_empty() {
            continue;
        }
        let run = &runs[k];
        let mut sim = problem.law_for(&ideal, k).ok().and_then(|(_, contact)| {
            HybridSim::new(&ideal, contact, HybridOptions::default()).ok()
        });
        for fit in fits.iter_mut() {
            let pred = match (
                sim.as_mut(),
                horizon_samples(fit.horizon_s, run.sample_period_s),
            ) {
                (Some(sim), Some(h)) => predict_run(&problem, &ideal, k, &blocks, h, sim),
                _ => None,
            };
            for (i, b) in blocks.iter().enumerate() {
                let (fit_percent, windows) = match &pred {
                    // No simulator (the model cannot be simulated): a failed prediction.
                    None if sim.is_none() => (f64::NEG_INFINITY, 0),
                    None => (f64::NAN, 0),
                    Some(pr) if pr.windows == 0 => (f64::NAN, 0),
                    Some(pr) => (
                        match &pr.predicted[i] {
                            Some(s) => {
                                stats::fit_percent(&pr.measured[i], s).unwrap_or(f64::NEG_INFINITY)
                            }
                            None => f64::NEG_INFINITY,
                        },
                        pr.windows,
                    ),
                };
                fit.blocks.push(HorizonBlock {
                    run_id: run.run_id.clone(),
                    signal: b.signal.as_str().into(),
                    fit_percent,
                    windows,
                });
            }
        }
    }
    for fit in fits.iter_mut() {
        fit.fit_percent = fit.mean_floored(f64::NEG_INFINITY);
    }
    Ok(fits)
}

/// Settings key of a horizon (`horizon_0.100_s`), as diagnose names the score it decided on.
pub fn horizon_key(horizon_s: f64) -> String {
    format!("horizon_{horizon_s:.3}_s")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_and_floored_means() {
        assert_eq!(horizon_key(0.1), "horizon_0.100_s");
        assert_eq!(horizon_key(0.02), "horizon_0.020_s");
        let f = HorizonFit {
            horizon_s: 0.1,
            fit_percent: f64::NAN,
            blocks: [90.0, f64::NAN, -5000.0]
                .iter()
                .map(|&v| HorizonBlock {
                    run_id: "r".into(),
                    signal: "force".into(),
                    fit_percent: v,
                    windows: 1,
                })
                .collect(),
        };
        assert_eq!(f.mean_floored(-1000.0), (90.0 - 1000.0) / 2.0);
        assert!(HorizonFit {
            blocks: Vec::new(),
            ..f
        }
        .mean_floored(0.0)
        .is_nan());
    }
}
