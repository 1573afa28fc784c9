//! The multiple-shooting cost: every run cut into windows of `L` samples, each window
//! simulated from its own initial state, that state eliminated by variable projection.
//!
//! For parameters `θ` and a window `w` the state `x₀(θ)` at the window's start is the one
//! that minimises that window's weighted residual `‖(y(θ, x₀) − y_meas)/σ‖²` over the whole
//! window ([`crate::horizon::state::StateEstimator`]: one exact Gauss–Newton step on a model
//! affine in its state, a few damped ones otherwise). The cost's residuals are that
//! window's `(ŷ − y)/σ` at `x₀(θ)`, window after window, in the blocks (signals, noise
//! levels) of the output-error problem ([`OeProblem`]); the free parameters and their
//! transformed coordinates are the problem's. Golub & Pereyra (2003), *Separable nonlinear
//! least squares: the variable projection method and its applications*, Inverse Problems
//! 19: the reduced cost in `θ` alone has the same minima as the joint one in `(θ, x₀)`.
//!
//! Windows are independent given `θ`: they are evaluated in parallel (rayon), in groups of
//! up to [`GROUP_WINDOWS`] consecutive windows of one run, each group on its own
//! simulator. Within a group the state Jacobian of an affine model is computed once per
//! feedback structure ([`crate::horizon::state::structure_key`]) and reused.
//!
//! # What the windows do not see
//! - The actuation delay line starts empty at every window ([`crate::horizon::state`]):
//!   the torque of the last delay before a window's start is missing from its simulation;
//!   the state fitted over the window absorbs most of it. The cost of the true parameters
//!   is therefore not quite that of white noise on a model with a delay.
//! - Continuity between windows is not imposed: each window's state is free. The continuity
//!   is restored by the homotopy ([`crate::shooting::homotopy`]): the windows grow, and the
//!   last stage is the free-run cost itself.

use crate::error::{IdentifyError, Result};
use crate::horizon::state::{
    is_affine, shift_law, signal_of, structure_key, Observed, StateEstimator,
};
use crate::horizon::windows::{windows, Window};
use crate::linalg::Matrix;
use crate::lm::LeastSquaresProblem;
use crate::problem::{law_key, LawKey, OeProblem, Signal, Transform};
use flexarm_simulate::hybrid::{HybridOptions, HybridSim};
use flexarm_simulate::law::Law;
use flexarm_simulate::{ArmModel, Measurement};
use rayon::prelude::*;

/// Weighted residual of a sample whose simulation failed or is not finite (as
/// [`OeProblem`]'s).
const FAILED: f64 = 1e4;

/// Windows of one run evaluated together on one simulator (one state Jacobian).
pub const GROUP_WINDOWS: usize = 8;

/// One measured signal of a run.
#[derive(Debug, Clone, Copy)]
struct BlockData<'p> {
    signal: Signal,
    sigma: f64,
    y: &'p [f64],
}

/// The windows of one run.
#[derive(Debug)]
struct RunWindows<'p> {
    contact: bool,
    sample_period_s: f64,
    blocks: Vec<BlockData<'p>>,
    windows: Vec<Window>,
    /// The run's law shifted to each window's start.
    shifted: Vec<Law>,
}

/// The multiple-shooting least-squares problem over the free parameters of an
/// [`OeProblem`].
#[derive(Debug)]
pub struct ShootingCost<'p, 'a> {
    problem: &'p OeProblem<'a>,
    model: ArmModel,
    window: usize,
    key: LawKey,
    runs: Vec<(usize, RunWindows<'p>)>,
    /// `(index into runs, first window, one past the last)`.
    groups: Vec<(usize, usize, usize)>,
    n_res: usize,
}

impl<'p, 'a> ShootingCost<'p, 'a> {
    /// The cost of `problem`'s blocks (signals, noise levels) on windows of `window`
    /// samples, for `model` (the model `problem` was built on). Runs shorter than one
    /// window, and runs whose law cannot be shifted to a window's start, are left out; an
    /// error when none is left.
    pub fn new(model: &ArmModel, problem: &'p OeProblem<'a>, window: usize) -> Result<Self> {
        let mut ideal = model.clone();
        ideal.measurement = Measurement::default();
        let mut runs = Vec::new();
        for (k, run) in problem.runs().iter().enumerate() {
            let blocks: Vec<BlockData<'p>> = problem
                .blocks()
                .iter()
                .filter(|b| b.run == k)
                .map(|b| BlockData {
                    signal: b.signal,
                    sigma: b.sigma,
                    y: problem.measured(b),
                })
                .collect();
            let n = problem.run_len(k);
            let ws = windows(n, window, 0);
            if blocks.is_empty() || ws.is_empty() || blocks.iter().any(|b| b.y.len() < n) {
                continue;
            }
            let Ok((law, contact)) = problem.law_for(&ideal, k) else {
                continue;
            };
            let ts = run.sample_period_s;
            let Some(shifted) = ws
                .iter()
                .map(|w| shift_law(&law, w.start, w.len(), ts))
                .collect::<Option<Vec<Law>>>()
            else {
                continue;
            };
            runs.push((
                k,
                RunWindows {
                    contact,
                    sample_period_s: ts,
                    blocks,
                    windows: ws,
                    shifted,
                },
            ));
        }
        let mut groups = Vec::new();
        let mut n_res = 0;
        for (i, (_, rw)) in runs.iter().enumerate() {
            let nw = rw.windows.len();
            for a in (0..nw).step_by(GROUP_WINDOWS) {
                groups.push((i, a, (a + GROUP_WINDOWS).min(nw)));
            }
            n_res += rw.blocks.len() * rw.windows.iter().map(Window::len).sum::<usize>();
        }
        if n_res == 0 {
            return Err(IdentifyError::Param {
                name: "shooting".into(),
                reason: format!(
                    "no run has a whole window of {window} samples whose law can be shifted"
                ),
            });
        }
        Ok(ShootingCost {
            problem,
            key: law_key(&ideal),
            model: ideal,
            window,
            runs,
            groups,
            n_res,
        })
    }

    /// Samples per window.
    pub fn window_samples(&self) -> usize {
        self.window
    }

    /// Windows over every run.
    pub fn n_windows(&self) -> usize {
        self.runs.iter().map(|(_, r)| r.windows.len()).sum()
    }

    /// Number of residuals.
    pub fn n_residuals(&self) -> usize {
        self.n_res
    }

    /// Residuals of the windows `a..b` of one run on `model`, laws `shifted` (one per
    /// window).
    fn group_residuals(
        model: &ArmModel,
        rw: &RunWindows<'_>,
        (a, b): (usize, usize),
        shifted: &[Law],
    ) -> Vec<f64> {
        let ws = &rw.windows[a..b];
        let n: usize = rw.blocks.len() * ws.iter().map(Window::len).sum::<usize>();
        let Ok(mut sim) = HybridSim::new(model, rw.contact, HybridOptions::default()) else {
            return vec![FAILED; n];
        };
        let affine = is_affine(model);
        let mut guess = vec![0.0; sim.n_x()];
        let mut est = StateEstimator::new(&mut sim, affine);
        let mut out = Vec::with_capacity(n);
        for (w, law) in ws.iter().zip(shifted) {
            let obs: Vec<Observed<'_>> = rw
                .blocks
                .iter()
                .map(|bl| Observed {
                    signal: bl.signal,
                    y: &bl.y[w.start..w.end],
                    sigma: bl.sigma,
                })
                .collect();
            let key = structure_key(law, w.len(), rw.sample_period_s);
            let x0 = est.estimate(law, &obs, &guess, key).x0;
            let run = est.sim().run_with_state(law, w.len(), Some(&x0)).ok();
            for o in &obs {
                let s = run
                    .as_ref()
                    .map(|(tr, _)| signal_of(tr, o.signal))
                    .filter(|s| s.len() == w.len());
                match s {
                    Some(s) => out.extend(s.iter().zip(o.y).map(|(s, y)| {
                        let r = (s - y) / o.sigma;
                        if r.is_finite() {
                            r
                        } else {
                            FAILED
                        }
                    })),
                    None => out.extend(std::iter::repeat_n(FAILED, w.len())),
                }
            }
            // Not affine: the next window's Gauss–Newton starts from this one's end.
            if let Some((_, x)) = run.filter(|_| !affine) {
                if x.len() == guess.len() && x.iter().all(|v| v.is_finite()) {
                    guess = x;
                }
            }
        }
        out
    }
}

impl LeastSquaresProblem for ShootingCost<'_, '_> {
    fn residuals(&self, x: &[f64]) -> Vec<f64> {
        let Ok(m) = self
            .problem
            .params_at(x)
            .and_then(|p| Ok(self.model.with_params(&p)?))
        else {
            return vec![FAILED; self.n_res];
        };
        // A law built from other model constants (a free rod length): rebuilt for this
        // point, on this thread.
        let rebuilt: Option<Vec<Option<Vec<Law>>>> = (law_key(&m) != self.key).then(|| {
            self.runs
                .iter()
                .map(|(k, rw)| {
                    let (law, _) = self.problem.law_for(&m, *k).ok()?;
                    rw.windows
                        .iter()
                        .map(|w| shift_law(&law, w.start, w.len(), rw.sample_period_s))
                        .collect()
                })
                .collect()
        });
        // The closure sees the windows only (the problem's caches are not `Sync`).
        let runs = &self.runs;
        let parts: Vec<Vec<f64>> = self
            .groups
            .par_iter()
            .map(|&(i, a, b)| {
                let rw = &runs[i].1;
                let laws = match &rebuilt {
                    None => Some(&rw.shifted[a..b]),
                    Some(v) => v[i].as_ref().map(|l| &l[a..b]),
                };
                match laws {
                    Some(l) => Self::group_residuals(&m, rw, (a, b), l),
                    None => {
                        let n = rw.blocks.len()
                            * rw.windows[a..b].iter().map(Window::len).sum::<usize>();
                        vec![FAILED; n]
                    }
                }
            })
            .collect();
        parts.concat()
    }

    /// Forward differences with the output-error problem's steps (1e-5 in log coordinates,
    /// `1e-5 · max(|x|, 1e-3)` in linear ones); each column's residuals are evaluated in
    /// parallel over the windows.
    fn jacobian(&self, x: &[f64], r: &[f64]) -> Matrix {
        let tr = self.problem.transforms();
        let mut jac = vec![vec![0.0; x.len()]; r.len()];
        let mut xp = x.to_vec();
        for j in 0..x.len() {
            let h = match tr.get(j) {
                Some(Transform::Linear) => 1e-5 * x[j].abs().max(1e-3),
                _ => 1e-5,
            };
            xp[j] = x[j] + h;
            let rp = self.residuals(&xp);
            xp[j] = x[j];
            for (row, (a, b)) in jac.iter_mut().zip(rp.iter().zip(r)) {
                row[j] = (a - b) / h;
            }
        }
        jac
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::campaign::FitRun;
    use crate::problem::Method;
    use flexarm_simulate::law::TorqueProfile;
    use flexarm_simulate::{ModeSource, Rig};

    fn paper() -> ArmModel {
        ArmModel::from_rig(&Rig::paper(), ModeSource::Table, None).expect("paper model")
    }

    /// Two noise-free runs of the paper's model, replayed from their D/A-quantised command:
    /// one in free motion (rate measured), one in contact (angle and force measured).
    fn runs(model: &ArmModel) -> Vec<FitRun> {
        let ts = model.sample_period_s;
        let n = 1500;
        let q = model
            .chain
            .as_ref()
            .map(|c| c.torque_per_count_nm())
            .unwrap_or(0.0);
        let mut ideal = model.clone();
        ideal.measurement = Measurement::default();
        [(false, 11u64), (true, 12)]
            .iter()
            .map(|&(contact, seed)| {
                let p = TorqueProfile::band_limited_noise(0.05, 60.0, 1.0, ts, seed);
                let tau: Vec<f64> = (0..n)
                    .map(|k| {
                        let t = p.at(k, k as f64 * ts) + if contact { 0.2 } else { 0.0 };
                        if q > 0.0 {
                            (t / q).round() * q
                        } else {
                            t
                        }
                    })
                    .collect();
                let law = Law::OpenLoop {
                    profile: TorqueProfile::Samples {
                        torque_nm: tau.clone(),
                    },
                };
                let mut sim = HybridSim::new(&ideal, contact, HybridOptions::default()).unwrap();
                let tr = sim.run(&law, n, None).unwrap();
                FitRun {
                    run_id: format!("r{seed}"),
                    path: "mem".into(),
                    experiment: "test".into(),
                    metadata: Vec::new(),
                    sample_period_s: ts,
                    tau_cmd: tau,
                    theta: Some(tr.theta.clone()),
                    theta_dot: (!contact).then(|| tr.theta_dot.clone()),
                    force: contact.then(|| tr.force.clone()),
                    contact,
                    columns: Vec::new(),
                }
            })
            .collect()
    }

    /// At the true parameters the windows' states reproduce noise-free data exactly (each
    /// window's state is the simulation's own, and the model is affine in it); a mode 3 %
    /// off costs many orders of magnitude more. The layout is whole windows only.
    #[test]
    fn zero_at_the_truth_on_noise_free_data() {
        let model = paper();
        let runs = runs(&model);
        let p = model.params();
        let free = vec![
            "mode1_hz".to_string(),
            "sensor_stiffness_n_per_m".to_string(),
        ];
        let problem = OeProblem::new(&model, &p, &free, &runs, Method::Direct).unwrap();
        let cost = ShootingCost::new(&model, &problem, 200).unwrap();
        // 1500 samples: 7 whole windows of 200 per run.
        assert_eq!(cost.n_windows(), 14);
        let x = problem.to_x(&p).unwrap();
        let r = cost.residuals(&x);
        assert_eq!(r.len(), cost.n_residuals());
        let worst = r.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        assert!(
            worst < 1e-5,
            "largest weighted residual at the truth {worst:e}"
        );
        let mut off = x.clone();
        off[0] += 0.03f64.ln_1p();
        let c_off: f64 = cost.residuals(&off).iter().map(|v| v * v).sum();
        assert!(
            c_off > 1e6 * r.iter().map(|v| v * v).sum::<f64>().max(1e-12),
            "{c_off}"
        );
        // The finite-difference Jacobian has the residuals' length and a live mode column.
        let j = cost.jacobian(&x, &r);
        assert_eq!(j.len(), r.len());
        assert!(j.iter().any(|row| row[0].abs() > 1.0));
    }

    #[test]
    fn no_whole_window_is_an_error() {
        let model = paper();
        let runs = runs(&model);
        let p = model.params();
        let free = vec!["mode1_hz".to_string()];
        let problem = OeProblem::new(&model, &p, &free, &runs, Method::Direct).unwrap();
        assert!(ShootingCost::new(&model, &problem, 5000).is_err());
    }
}
