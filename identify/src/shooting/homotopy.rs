//! The shooting stage of a fit: LM on the multiple-shooting cost over windows that grow,
//! each stage started from the previous one's optimum, handed to the free-run refinement.
//!
//! Continuity between windows is a homotopy, not a penalty or a constraint: windows of `L`
//! samples ([`crate::shooting::length`]) first, then `g L`, `g² L`, … ([`ShootingSettings`]:
//! `stages`, `growth`), stopping before a window would exceed half the longest run; the
//! fit's final free-run LM is the last stage (the whole record: one window per run, its
//! state the run's own). A window `g` times longer has basins `g` times narrower in
//! frequency, and the previous stage's optimum is within them once the stage before it
//! has resolved the frequencies to about `1/(f L)`. Why not a continuity penalty: the
//! states are eliminated by variable projection (they are not optimiser unknowns), so
//! there is nothing to tie between windows; growing the windows is the same continuation
//! and costs no extra unknowns.

use crate::error::{IdentifyError, Result};
use crate::horizon::state::is_affine;
use crate::lm::{levenberg_marquardt, FitStatus, LeastSquaresProblem, LmSettings};
use crate::problem::OeProblem;
use crate::shooting::cost::ShootingCost;
use crate::shooting::length::{window_length, WindowLength};
use flexarm_simulate::ArmModel;
use serde::{Deserialize, Serialize};

/// Settings of the shooting stage ([`crate::fit::FitSettings::shooting`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ShootingSettings {
    /// First window length in s; `None` (the default): from the data
    /// ([`crate::shooting::length::window_length`]).
    #[serde(default)]
    pub window_s: Option<f64>,
    /// Window lengths tried at most (each `growth` times the last). Default 3.
    #[serde(default = "default_stages")]
    pub stages: u64,
    /// Ratio of one stage's window to the previous one's. Default 4.
    #[serde(default = "default_growth")]
    pub growth: f64,
    /// LM iterations per stage. Default 20.
    #[serde(default = "default_lm_iters")]
    pub lm_iters: u64,
}

fn default_stages() -> u64 {
    3
}

fn default_growth() -> f64 {
    4.0
}

fn default_lm_iters() -> u64 {
    20
}

impl Default for ShootingSettings {
    fn default() -> Self {
        ShootingSettings {
            window_s: None,
            stages: default_stages(),
            growth: default_growth(),
            lm_iters: default_lm_iters(),
        }
    }
}

impl ShootingSettings {
    /// Checks the window is positive and finite, `stages` and `lm_iters` at least 1 and
    /// `growth` above 1.
    pub fn validate(&self) -> Result<()> {
        if let Some(w) = self.window_s {
            if !(w.is_finite() && w > 0.0) {
                return Err(IdentifyError::InvalidSetting {
                    name: "window_s",
                    value: w,
                    reason: "must be positive and finite",
                });
            }
        }
        if self.stages == 0 {
            return Err(IdentifyError::InvalidSetting {
                name: "stages",
                value: 0.0,
                reason: "must be at least 1",
            });
        }
        if !(self.growth.is_finite() && self.growth > 1.0) {
            return Err(IdentifyError::InvalidSetting {
                name: "growth",
                value: self.growth,
                reason: "must be finite and above 1",
            });
        }
        if self.lm_iters == 0 {
            return Err(IdentifyError::InvalidSetting {
                name: "lm_iters",
                value: 0.0,
                reason: "must be at least 1",
            });
        }
        Ok(())
    }
}

/// One window length of the homotopy.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ShootingStage {
    /// Window length in s.
    pub window_s: f64,
    /// Windows over every run.
    pub windows: usize,
    /// Shooting cost `½‖r‖²` at the stage's start and end.
    pub cost_before: f64,
    /// See `cost_before`.
    pub cost_after: f64,
    /// LM iterations.
    pub iterations: u64,
    /// How the stage's LM ended.
    pub status: FitStatus,
}

/// What the shooting stage did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ShootingReport {
    /// The first window's length and where it came from.
    pub window: WindowLength,
    /// The stages run.
    pub stages: Vec<ShootingStage>,
    /// Free-run cost `½‖r‖²` of the output-error problem before the stage and at its end
    /// (before the final free-run LM).
    pub free_run_cost_before: f64,
    /// See `free_run_cost_before` (at the stages' end point, handed on or not).
    pub free_run_cost_after: f64,
    /// Whether the stages' end point was handed to the final LM: only when its free-run
    /// cost is below the start's (otherwise the fit goes on from the start).
    pub accepted: bool,
    /// Wall time in s.
    pub elapsed_s: f64,
}

fn half_sq(r: &[f64]) -> f64 {
    0.5 * r.iter().map(|v| v * v).sum::<f64>()
}

/// Runs the homotopy from `x0` (coordinates of `problem`, built on `model`) and returns its
/// end point (`x0` itself when the end point's free-run cost is not lower than `x0`'s,
/// [`ShootingReport::accepted`]) with a report. Each stage's LM has `lm`'s tolerances and `settings.lm_iters`
/// iterations. An error for invalid settings, for a model that is not affine in its state
/// ([`is_affine`]: friction, separation, a torque limit) and for an LM set-up error; a
/// campaign without a whole window gets no stage (the end point is `x0`).
pub fn shooting_homotopy(
    model: &ArmModel,
    problem: &OeProblem<'_>,
    x0: &[f64],
    settings: &ShootingSettings,
    lm: &LmSettings,
) -> Result<(Vec<f64>, ShootingReport)> {
    settings.validate()?;
    if !is_affine(model) {
        // Measured on the foreign separation-friction campaign: the damped Gauss–Newton
        // of every window's state, in every residual evaluation, took the stage past 300 s.
        return Err(IdentifyError::Param {
            name: "shooting".into(),
            reason: "the model has friction, separation or a torque limit: its windows' \
                     states need damped Gauss–Newton in every evaluation (minutes); only \
                     models affine in their state are shot"
                .into(),
        });
    }
    let t0 = std::time::Instant::now();
    let window = window_length(problem.runs(), settings.window_s);
    let ts = problem
        .runs()
        .iter()
        .map(|r| r.sample_period_s)
        .filter(|t| t.is_finite() && *t > 0.0)
        .fold(f64::INFINITY, f64::min);
    let longest = (0..problem.runs().len())
        .map(|k| problem.run_len(k))
        .max()
        .unwrap_or(0);
    let free_run_cost_before = half_sq(&problem.residuals(x0));
    let lm = LmSettings {
        max_iters: settings.lm_iters,
        ..lm.clone()
    };
    let mut x = x0.to_vec();
    let mut stages = Vec::new();
    let mut len_s = window.window_s;
    for _ in 0..settings.stages {
        let samples = (len_s / ts).round();
        if !(samples.is_finite() && samples >= 1.0) || samples > longest as f64 / 2.0 {
            break;
        }
        let Ok(cost) = ShootingCost::new(model, problem, samples as usize) else {
            break;
        };
        let before = half_sq(&cost.residuals(&x));
        let rep = levenberg_marquardt(&cost, x.clone(), &lm)?;
        if rep.cost.is_finite() && rep.cost <= before {
            x = rep.params.clone();
        }
        stages.push(ShootingStage {
            window_s: samples * ts,
            windows: cost.n_windows(),
            cost_before: before,
            cost_after: rep.cost.min(before),
            iterations: rep.iterations,
            status: rep.status,
        });
        len_s *= settings.growth;
    }
    let free_run_cost_after = half_sq(&problem.residuals(&x));
    // The free-run cost judges: the windows' freedom can also fit what the model gets
    // wrong (foreign `mode` campaign, an unmodelled third mode: free-run cost ×3.8 at the
    // shooting optimum, sensor stiffness +28 %), and such a point is not handed on.
    let accepted = free_run_cost_after.is_finite() && free_run_cost_after < free_run_cost_before;
    if !accepted {
        x = x0.to_vec();
    }
    Ok((
        x,
        ShootingReport {
            window,
            stages,
            free_run_cost_before,
            free_run_cost_after,
            accepted,
            elapsed_s: t0.elapsed().as_secs_f64(),
        },
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::problem::Method;
    use flexarm_simulate::{Effects, ModeSource, Rig};

    /// A model with joint friction is refused before any simulation (no runs needed).
    #[test]
    fn models_with_friction_are_not_shot() {
        let rig = Rig::paper();
        let base = ArmModel::from_rig(&rig, ModeSource::Table, None).unwrap();
        let e = Effects::parse(
            "joint_friction",
            base.n_modes(),
            base.rig_filter_hz,
            base.rig_torque_limit_nm,
        )
        .unwrap();
        let model = base.with_effects(&rig, e).unwrap();
        let p = model.params();
        let runs = [];
        let free = vec!["mode1_hz".to_string()];
        let problem = OeProblem::new(&model, &p, &free, &runs, Method::Direct).unwrap();
        let x = problem.to_x(&p).unwrap();
        let err = shooting_homotopy(
            &model,
            &problem,
            &x,
            &ShootingSettings::default(),
            &LmSettings::default(),
        );
        assert!(err.is_err());
    }

    #[test]
    fn settings_are_checked() {
        assert!(ShootingSettings::default().validate().is_ok());
        for bad in [
            ShootingSettings {
                window_s: Some(0.0),
                ..Default::default()
            },
            ShootingSettings {
                window_s: Some(f64::NAN),
                ..Default::default()
            },
            ShootingSettings {
                stages: 0,
                ..Default::default()
            },
            ShootingSettings {
                growth: 1.0,
                ..Default::default()
            },
            ShootingSettings {
                lm_iters: 0,
                ..Default::default()
            },
        ] {
            assert!(bad.validate().is_err(), "{bad:?}");
        }
    }
}
