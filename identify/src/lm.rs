//! Nonlinear least squares: Levenberg–Marquardt written as an argmin [`Solver`], a
//! Nelder–Mead start, finite-difference Jacobians.
//!
//! The problem is `min ½‖r(p)‖²` over `p ∈ ℝⁿ` ([`LeastSquaresProblem`]). The solver is the
//! classic (geodesic-free) Levenberg–Marquardt method with
//!
//! - Moré's scaling (Moré 1978, "The Levenberg–Marquardt algorithm: implementation and
//!   theory"): the damping term is `μ D²` with `D = diag` of the running maximum of the
//!   Jacobian's column norms, so the method is invariant to the parameters' units;
//! - Nielsen's damping update (Nielsen 1999, IMM-REP-1999-05; Madsen, Nielsen & Tingleff,
//!   *Methods for non-linear least squares problems*, 2004, Alg. 3.16): after an accepted step
//!   with gain ratio `ρ`, `μ ← μ · max(1/3, 1 − (2ρ − 1)³)`, `ν ← 2`; after a rejected one,
//!   `μ ← μ ν`, `ν ← 2ν`;
//! - MINPACK-style tests: gradient (cosine of the angle between `r` and each column of `J`),
//!   relative step and relative cost reduction.
//!
//! Not converging is a [`FitStatus`], never a panic or `Err`: `Err` is reserved for input that
//! could never be fitted (wrong start length) and for argmin's internal errors.

use std::collections::HashMap;

use argmin::core::{
    CostFunction, Executor, IterState, Jacobian, Operator, Problem, Solver, State,
    TerminationReason, TerminationStatus, KV,
};
use argmin::solver::neldermead::NelderMead;
use serde::{Deserialize, Serialize};

use crate::error::{IdentifyError, Result};
use crate::linalg::{at_b, cholesky_solve, gram, norm2, Matrix};

/// A nonlinear least-squares problem `min ½‖r(p)‖²`.
///
/// Residuals may contain non-finite values where the model cannot be evaluated (a simulation
/// that blows up): the solver treats such a point as a rejected step.
pub trait LeastSquaresProblem {
    /// Residual vector at `p` (fixed length for a given problem).
    fn residuals(&self, p: &[f64]) -> Vec<f64>;

    /// Jacobian `∂r_i/∂p_j` at `p` (row-major, one row per residual), given the residuals
    /// `r` at `p`. The default is central differences ([`jacobian_central`]).
    fn jacobian(&self, p: &[f64], r: &[f64]) -> Matrix {
        let _ = r;
        jacobian_central(|q| self.residuals(q), p)
    }
}

/// Central-difference Jacobian of `f` at `x`, step `h_j = ε^{1/3} max(|x_j|, 1)`
/// (truncation and rounding errors balanced: relative accuracy about `ε^{2/3} ≈ 4e-11`).
/// Costs `2n` evaluations.
pub fn jacobian_central<F: Fn(&[f64]) -> Vec<f64>>(f: F, x: &[f64]) -> Matrix {
    let h0 = f64::EPSILON.cbrt();
    let mut cols = Vec::with_capacity(x.len());
    let mut xp = x.to_vec();
    for j in 0..x.len() {
        let h = h0 * x[j].abs().max(1.0);
        xp[j] = x[j] + h;
        let fp = f(&xp);
        xp[j] = x[j] - h;
        let fm = f(&xp);
        xp[j] = x[j];
        // Use the actually representable step.
        let hh = (x[j] + h) - (x[j] - h);
        cols.push(
            fp.iter()
                .zip(&fm)
                .map(|(a, b)| (a - b) / hh)
                .collect::<Vec<f64>>(),
        );
    }
    transpose_cols(cols)
}

/// Forward-difference Jacobian of `f` at `x` given `fx = f(x)`, step
/// `h_j = √ε max(|x_j|, 1)` (relative accuracy about `√ε ≈ 1.5e-8`). Costs `n` evaluations.
pub fn jacobian_forward<F: Fn(&[f64]) -> Vec<f64>>(f: F, x: &[f64], fx: &[f64]) -> Matrix {
    let h0 = f64::EPSILON.sqrt();
    let mut cols = Vec::with_capacity(x.len());
    let mut xp = x.to_vec();
    for j in 0..x.len() {
        let h = h0 * x[j].abs().max(1.0);
        xp[j] = x[j] + h;
        let fp = f(&xp);
        let hh = xp[j] - x[j];
        xp[j] = x[j];
        cols.push(
            fp.iter()
                .zip(fx)
                .map(|(a, b)| (a - b) / hh)
                .collect::<Vec<f64>>(),
        );
    }
    transpose_cols(cols)
}

fn transpose_cols(cols: Vec<Vec<f64>>) -> Matrix {
    let m = cols.first().map_or(0, |c| c.len());
    (0..m)
        .map(|i| cols.iter().map(|c| c[i]).collect())
        .collect()
}

/// Adapts a [`LeastSquaresProblem`] to argmin's `Operator` (residuals), `Jacobian` and
/// `CostFunction` (`½‖r‖²`, for derivative-free solvers).
///
/// argmin asks for the Jacobian by parameters alone; the residuals of the last evaluated
/// point are cached so the (usual) `apply(p)` then `jacobian(p)` sequence costs one
/// residual evaluation, not two.
#[derive(Debug)]
pub struct ArgminLsq<'a, P> {
    problem: &'a P,
    last: std::cell::RefCell<Option<(Vec<f64>, Vec<f64>)>>,
}

impl<'a, P: LeastSquaresProblem> ArgminLsq<'a, P> {
    /// Wraps a problem.
    pub fn new(problem: &'a P) -> Self {
        Self {
            problem,
            last: std::cell::RefCell::new(None),
        }
    }

    fn residuals(&self, p: &[f64]) -> Vec<f64> {
        if let Some((lp, lr)) = self.last.borrow().as_ref() {
            if lp.as_slice() == p {
                return lr.clone();
            }
        }
        let r = self.problem.residuals(p);
        *self.last.borrow_mut() = Some((p.to_vec(), r.clone()));
        r
    }
}

impl<P: LeastSquaresProblem> Operator for ArgminLsq<'_, P> {
    type Param = Vec<f64>;
    type Output = Vec<f64>;
    fn apply(&self, p: &Self::Param) -> std::result::Result<Self::Output, argmin::core::Error> {
        Ok(self.residuals(p))
    }
}

impl<P: LeastSquaresProblem> Jacobian for ArgminLsq<'_, P> {
    type Param = Vec<f64>;
    type Jacobian = Matrix;
    fn jacobian(
        &self,
        p: &Self::Param,
    ) -> std::result::Result<Self::Jacobian, argmin::core::Error> {
        let r = self.residuals(p);
        Ok(self.problem.jacobian(p, &r))
    }
}

impl<P: LeastSquaresProblem> CostFunction for ArgminLsq<'_, P> {
    type Param = Vec<f64>;
    type Output = f64;
    fn cost(&self, p: &Self::Param) -> std::result::Result<f64, argmin::core::Error> {
        let r = self.problem.residuals(p);
        let c = 0.5 * r.iter().map(|v| v * v).sum::<f64>();
        // Nelder–Mead orders vertices by cost: a failed evaluation must rank last.
        Ok(if c.is_finite() { c } else { f64::INFINITY })
    }
}

/// How an optimization ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FitStatus {
    /// A convergence test passed (see [`ConvergenceTest`]).
    Converged,
    /// The iteration limit was reached first.
    MaxIterations,
    /// Parameters or cost became non-finite or grew past the configured bound.
    Diverged,
    /// No step could reduce the cost even with maximal damping (a wrong Jacobian, a
    /// non-smooth cost, or a point where the model cannot be evaluated around).
    Stalled,
    /// The target cost was reached.
    TargetCost,
    /// Interrupted or timed out by the executor.
    Interrupted,
}

/// Which test declared convergence.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ConvergenceTest {
    /// Residuals are exactly zero.
    ZeroResidual,
    /// Largest cosine between `r` and a column of `J` below `gtol` (first-order optimality).
    Gradient,
    /// Scaled step below `xtol` relative to the scaled parameters.
    StepSize,
    /// Actual and predicted relative cost reductions below `ftol`.
    CostReduction,
}

/// Settings of [`LevenbergMarquardt`]; every field is validated by [`LmSettings::validate`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LmSettings {
    /// Maximum accepted-or-failed outer iterations. Default 200.
    pub max_iters: u64,
    /// Initial damping relative to the scaled curvature, `μ₀ D² = τ diag(JᵀJ)` (Nielsen's τ).
    /// Default 1e-3.
    pub initial_damping_tau: f64,
    /// Gradient (cosine) tolerance. Default 1e-8 (as `scipy.optimize.least_squares`).
    pub gtol: f64,
    /// Relative step tolerance. Default 1e-8.
    pub xtol: f64,
    /// Relative cost-reduction tolerance. Default 1e-8.
    pub ftol: f64,
    /// Largest damping tried before declaring [`FitStatus::Stalled`]. Default 1e16.
    pub max_damping: f64,
    /// Largest parameter norm before declaring [`FitStatus::Diverged`]. Default 1e12.
    pub max_param_norm: f64,
    /// Secant (Broyden) Jacobian updates allowed in a row between two evaluated Jacobians
    /// (Madsen, Nielsen & Tingleff 2004, §3.4). 0 (the default): the classic method, a new
    /// Jacobian from [`LeastSquaresProblem::jacobian`] after every accepted step. With
    /// `k > 0`, an accepted step with gain ratio `ρ ≥ ¼` updates the Jacobian by the rank-one
    /// secant formula `J ← J + (r₊ − r − J δ) δᵀ / δᵀδ` (no residual evaluations) at most `k`
    /// times in a row; the Jacobian is evaluated anew after a poor step (`ρ < ¼`), before a
    /// step is rejected for good, and before any convergence test is believed. The report's
    /// Jacobian is always an evaluated one (the intervals rest on it).
    #[serde(default)]
    pub secant_updates: u64,
}

impl Default for LmSettings {
    fn default() -> Self {
        Self {
            max_iters: 200,
            initial_damping_tau: 1e-3,
            gtol: 1e-8,
            xtol: 1e-8,
            ftol: 1e-8,
            max_damping: 1e16,
            max_param_norm: 1e12,
            secant_updates: 0,
        }
    }
}

impl LmSettings {
    /// Checks every tolerance is positive and finite.
    pub fn validate(&self) -> Result<()> {
        let checks: [(&'static str, f64); 6] = [
            ("initial_damping_tau", self.initial_damping_tau),
            ("gtol", self.gtol),
            ("xtol", self.xtol),
            ("ftol", self.ftol),
            ("max_damping", self.max_damping),
            ("max_param_norm", self.max_param_norm),
        ];
        for (name, value) in checks {
            if !(value.is_finite() && value > 0.0) {
                return Err(IdentifyError::InvalidSetting {
                    name,
                    value,
                    reason: "must be positive and finite",
                });
            }
        }
        Ok(())
    }
}

/// Levenberg–Marquardt as an argmin [`Solver`] on `IterState<Vec<f64>, (), Matrix, (), Vec<f64>, f64>`.
///
/// The state's cost is `½‖r‖²`; its residuals and Jacobian are those at the current
/// (always best) parameters.
#[derive(Debug, Clone)]
pub struct LevenbergMarquardt {
    settings: LmSettings,
    mu: f64,
    nu: f64,
    scale: Vec<f64>,
    stop: Option<(FitStatus, Option<ConvergenceTest>)>,
    rejected_steps: u64,
    /// Secant updates since the Jacobian was last evaluated (0: the state's is evaluated).
    secant_in_row: u64,
}

impl LevenbergMarquardt {
    /// A solver with validated settings.
    pub fn new(settings: LmSettings) -> Result<Self> {
        settings.validate()?;
        Ok(Self {
            settings,
            mu: 0.0,
            nu: 2.0,
            scale: Vec::new(),
            stop: None,
            rejected_steps: 0,
            secant_in_row: 0,
        })
    }

    /// Why the solver stopped on its own (`None` if the executor stopped it).
    pub fn stop_reason(&self) -> Option<(FitStatus, Option<ConvergenceTest>)> {
        self.stop
    }

    /// Final damping `μ`.
    pub fn damping(&self) -> f64 {
        self.mu
    }

    /// Steps tried and rejected.
    pub fn rejected_steps(&self) -> u64 {
        self.rejected_steps
    }

    /// Whether the final state's Jacobian comes from secant updates (not evaluated).
    pub fn jacobian_is_secant(&self) -> bool {
        self.secant_in_row > 0
    }

    fn update_scale(&mut self, jac: &Matrix, n: usize) {
        if self.scale.len() != n {
            self.scale = vec![0.0; n];
        }
        for j in 0..n {
            let c = jac.iter().map(|row| row[j] * row[j]).sum::<f64>().sqrt();
            // Moré: D_j = max(D_j, ‖J_j‖); a zero column keeps D_j = 1 so the step stays bounded.
            self.scale[j] = self.scale[j].max(if c > 0.0 { c } else { 1.0 });
        }
    }
}

/// MINPACK's gradient test: every column of `J` is nearly orthogonal to `r`.
fn gradient_converged(jac: &Matrix, r: &[f64], g: &[f64], gtol: f64) -> bool {
    let rn = norm2(r);
    if rn == 0.0 {
        return true;
    }
    g.iter().enumerate().all(|(j, gj)| {
        let cn = jac.iter().map(|row| row[j] * row[j]).sum::<f64>().sqrt();
        cn == 0.0 || gj.abs() / (cn * rn) <= gtol
    })
}

/// `L(0) − L(δ)` of the damped Gauss–Newton step `(JᵀJ + μ D²) δ = −g` (∞ when it cannot
/// be solved: no evidence of convergence).
fn predicted_reduction(jac: &Matrix, g: &[f64], mu: f64, scale: &[f64]) -> f64 {
    let mut a = gram(jac);
    for (j, row) in a.iter_mut().enumerate() {
        row[j] += mu * scale[j] * scale[j];
    }
    let neg_g: Vec<f64> = g.iter().map(|v| -v).collect();
    match cholesky_solve(&a, &neg_g) {
        Some(step) => {
            0.5 * (0..g.len())
                .map(|j| step[j] * (mu * scale[j] * scale[j] * step[j] - g[j]))
                .sum::<f64>()
        }
        None => f64::INFINITY,
    }
}

/// Secant updates only in the tail of a fit: after a step that reduced the cost by less than
/// this share. Far from the optimum (large reductions, a rough cost) a secant direction can
/// lead into another basin than the evaluated one would.
const SECANT_BELOW_REDUCTION: f64 = 0.02;

/// Broyden's rank-one secant update in Moré's scaled coordinates: the `J` closest to the old
/// one (in the `D`-weighted norm) with `J δ = r₊ − r`. A non-finite correction leaves a row
/// as it was.
fn secant_update(mut jac: Matrix, r: &[f64], r_new: &[f64], step: &[f64], scale: &[f64]) -> Matrix {
    let u: Vec<f64> = step.iter().zip(scale).map(|(s, d)| s * d * d).collect();
    let us: f64 = u.iter().zip(step).map(|(u, s)| u * s).sum();
    if !(us > 0.0 && us.is_finite()) {
        return jac;
    }
    for (i, row) in jac.iter_mut().enumerate() {
        let js: f64 = row.iter().zip(step).map(|(a, s)| a * s).sum();
        let c = (r_new[i] - r[i] - js) / us;
        if c.is_finite() {
            for (a, u) in row.iter_mut().zip(&u) {
                *a += c * u;
            }
        }
    }
    jac
}

type LmState = IterState<Vec<f64>, (), Matrix, (), Vec<f64>, f64>;

fn half_sq(r: &[f64]) -> f64 {
    0.5 * r.iter().map(|v| v * v).sum::<f64>()
}

fn check_residuals(r: &[f64], n: usize) -> std::result::Result<(), argmin::core::Error> {
    if r.len() < n {
        return Err(argmin::core::Error::msg(format!(
            "{} residuals for {} parameters: the problem is underdetermined",
            r.len(),
            n
        )));
    }
    Ok(())
}

impl<O> Solver<O, LmState> for LevenbergMarquardt
where
    O: Operator<Param = Vec<f64>, Output = Vec<f64>>
        + Jacobian<Param = Vec<f64>, Jacobian = Matrix>,
{
    fn name(&self) -> &str {
        "Levenberg-Marquardt (More scaling, Nielsen damping)"
    }

    fn init(
        &mut self,
        problem: &mut Problem<O>,
        mut state: LmState,
    ) -> std::result::Result<(LmState, Option<KV>), argmin::core::Error> {
        let p = state.take_param().ok_or_else(|| {
            argmin::core::Error::msg("Levenberg-Marquardt needs an initial parameter vector")
        })?;
        let n = p.len();
        self.stop = None;
        self.nu = 2.0;
        self.scale.clear();
        self.secant_in_row = 0;
        let r = problem.apply(&p)?;
        check_residuals(&r, n)?;
        let cost = half_sq(&r);
        if !cost.is_finite() || p.iter().any(|v| !v.is_finite()) {
            self.stop = Some((FitStatus::Diverged, None));
            return Ok((state.param(p).residuals(r).cost(f64::INFINITY), None));
        }
        let jac = problem.jacobian(&p)?;
        if jac.len() != r.len() || jac.iter().any(|row| row.len() != n) {
            return Err(argmin::core::Error::msg(format!(
                "Jacobian has {} rows of lengths {:?}, expected {} x {}",
                jac.len(),
                jac.iter().map(Vec::len).take(3).collect::<Vec<_>>(),
                r.len(),
                n
            )));
        }
        self.update_scale(&jac, n);
        // With D = the column norms, (JᵀJ)_jj = D_j², so Nielsen's μ₀ = τ max (JᵀJ)_jj of the
        // unscaled method becomes τ itself in the scaled one.
        self.mu = self.settings.initial_damping_tau;
        let g = at_b(&jac, &r);
        if gradient_converged(&jac, &r, &g, self.settings.gtol) {
            let test = if cost == 0.0 {
                ConvergenceTest::ZeroResidual
            } else {
                ConvergenceTest::Gradient
            };
            self.stop = Some((FitStatus::Converged, Some(test)));
        }
        Ok((state.param(p).residuals(r).jacobian(jac).cost(cost), None))
    }

    fn next_iter(
        &mut self,
        problem: &mut Problem<O>,
        mut state: LmState,
    ) -> std::result::Result<(LmState, Option<KV>), argmin::core::Error> {
        let p = state
            .take_param()
            .ok_or_else(|| argmin::core::Error::msg("Levenberg-Marquardt: parameters missing"))?;
        let r = state
            .take_residuals()
            .ok_or_else(|| argmin::core::Error::msg("Levenberg-Marquardt: residuals missing"))?;
        let mut jac = state
            .take_jacobian()
            .ok_or_else(|| argmin::core::Error::msg("Levenberg-Marquardt: Jacobian missing"))?;
        let n = p.len();
        let cost = half_sq(&r);
        let mut a = gram(&jac);
        let mut g = at_b(&jac, &r);
        loop {
            let neg_g: Vec<f64> = g.iter().map(|v| -v).collect();
            let mut damped = a.clone();
            for (j, row) in damped.iter_mut().enumerate() {
                row[j] += self.mu * self.scale[j] * self.scale[j];
            }
            let Some(step) = cholesky_solve(&damped, &neg_g) else {
                self.mu *= self.nu;
                self.nu *= 2.0;
                if self.mu > self.settings.max_damping || !self.mu.is_finite() {
                    self.stop = Some((FitStatus::Stalled, None));
                    return Ok((state.param(p).residuals(r).jacobian(jac).cost(cost), None));
                }
                continue;
            };
            let dstep = norm2(
                &step
                    .iter()
                    .zip(&self.scale)
                    .map(|(s, d)| s * d)
                    .collect::<Vec<_>>(),
            );
            let dx = norm2(
                &p.iter()
                    .zip(&self.scale)
                    .map(|(x, d)| x * d)
                    .collect::<Vec<_>>(),
            );
            let tiny_step = dstep <= self.settings.xtol * (dx + self.settings.xtol);
            let p_new: Vec<f64> = p.iter().zip(&step).map(|(x, s)| x + s).collect();
            let r_new = problem.apply(&p_new)?;
            let cost_new = if r_new.len() == r.len() {
                half_sq(&r_new)
            } else {
                f64::NAN
            };
            // Predicted reduction L(0) − L(δ) = ½ δᵀ(μ D² δ − g).
            let predicted: f64 = 0.5
                * (0..n)
                    .map(|j| step[j] * (self.mu * self.scale[j] * self.scale[j] * step[j] - g[j]))
                    .sum::<f64>();
            let actual = cost - cost_new;
            let rho = if cost_new.is_finite() && predicted > 0.0 {
                actual / predicted
            } else {
                -1.0
            };
            // The step came from a secant (not evaluated) Jacobian.
            let secant_step = self.secant_in_row > 0;
            if rho > 0.0 {
                self.mu *= (1.0 / 3.0f64).max(1.0 - (2.0 * rho - 1.0).powi(3));
                self.nu = 2.0;
                if norm2(&p_new) > self.settings.max_param_norm {
                    self.stop = Some((FitStatus::Diverged, None));
                    return Ok((state.param(p_new).residuals(r_new).cost(cost_new), None));
                }
                let mut jac_new = if rho >= 0.25
                    && actual < SECANT_BELOW_REDUCTION * cost
                    && self.secant_in_row < self.settings.secant_updates
                {
                    self.secant_in_row += 1;
                    secant_update(jac, &r, &r_new, &step, &self.scale)
                } else {
                    self.secant_in_row = 0;
                    problem.jacobian(&p_new)?
                };
                // Moré's scale follows evaluated Jacobians only (a running maximum would keep
                // a secant update's overshoot for good).
                if self.secant_in_row == 0 {
                    self.update_scale(&jac_new, n);
                }
                let mut g_new = at_b(&jac_new, &r_new);
                let mut stop = if cost_new == 0.0 {
                    Some(ConvergenceTest::ZeroResidual)
                } else if gradient_converged(&jac_new, &r_new, &g_new, self.settings.gtol) {
                    Some(ConvergenceTest::Gradient)
                } else if actual <= self.settings.ftol * cost
                    && predicted <= self.settings.ftol * cost
                {
                    Some(ConvergenceTest::CostReduction)
                } else if tiny_step {
                    Some(ConvergenceTest::StepSize)
                } else {
                    None
                };
                // Believe a test only on evaluated derivatives: the gradient test on an
                // evaluated Jacobian at the new point; for a step computed from a secant
                // Jacobian, the cost-reduction test on the step the evaluated one predicts
                // from there.
                if matches!(stop, Some(t) if t != ConvergenceTest::ZeroResidual)
                    && (secant_step || self.secant_in_row > 0)
                {
                    if self.secant_in_row > 0 {
                        jac_new = problem.jacobian(&p_new)?;
                        self.secant_in_row = 0;
                        self.update_scale(&jac_new, n);
                        g_new = at_b(&jac_new, &r_new);
                    }
                    if gradient_converged(&jac_new, &r_new, &g_new, self.settings.gtol) {
                        stop = Some(ConvergenceTest::Gradient);
                    } else if secant_step {
                        let next = predicted_reduction(&jac_new, &g_new, self.mu, &self.scale);
                        stop = (next <= self.settings.ftol * cost_new)
                            .then_some(ConvergenceTest::CostReduction);
                    }
                }
                if let Some(test) = stop {
                    self.stop = Some((FitStatus::Converged, Some(test)));
                }
                return Ok((
                    state
                        .param(p_new)
                        .residuals(r_new)
                        .jacobian(jac_new)
                        .cost(cost_new),
                    None,
                ));
            }
            self.rejected_steps += 1;
            if secant_step {
                // A secant Jacobian that predicts no decrease: evaluate it here and retry
                // at the same damping before judging the point.
                jac = problem.jacobian(&p)?;
                self.secant_in_row = 0;
                self.update_scale(&jac, n);
                a = gram(&jac);
                g = at_b(&jac, &r);
                continue;
            }
            if tiny_step {
                // Steps below the parameters' resolution and still no decrease: converged if
                // first-order optimality holds loosely (rounding in the cost at the optimum),
                // otherwise the Jacobian does not describe the cost (wrong or non-smooth).
                let status = if gradient_converged(&jac, &r, &g, self.settings.gtol.sqrt()) {
                    (FitStatus::Converged, Some(ConvergenceTest::StepSize))
                } else if predicted <= self.settings.ftol * cost {
                    // The evaluated Jacobian promises less than the cost tolerance: the
                    // failed decrease is rounding (or roughness) below it.
                    (FitStatus::Converged, Some(ConvergenceTest::CostReduction))
                } else {
                    (FitStatus::Stalled, None)
                };
                self.stop = Some(status);
                return Ok((state.param(p).residuals(r).jacobian(jac).cost(cost), None));
            }
            self.mu *= self.nu;
            self.nu *= 2.0;
            if self.mu > self.settings.max_damping || !self.mu.is_finite() {
                self.stop = Some((FitStatus::Stalled, None));
                return Ok((state.param(p).residuals(r).jacobian(jac).cost(cost), None));
            }
        }
    }

    fn terminate(&mut self, _state: &LmState) -> TerminationStatus {
        match self.stop {
            Some((FitStatus::Converged, _)) => {
                TerminationStatus::Terminated(TerminationReason::SolverConverged)
            }
            Some((status, _)) => {
                TerminationStatus::Terminated(TerminationReason::SolverExit(format!("{status:?}")))
            }
            None => TerminationStatus::NotTerminated,
        }
    }
}

/// Outcome of a least-squares fit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LmReport {
    /// Parameters reached (the best seen).
    pub params: Vec<f64>,
    /// Residuals at `params`.
    pub residuals: Vec<f64>,
    /// Jacobian at `params` (empty if the fit diverged before one was computed).
    pub jacobian: Matrix,
    /// `½‖r‖²` at `params`.
    pub cost: f64,
    /// How it ended.
    pub status: FitStatus,
    /// Which test declared convergence.
    pub test: Option<ConvergenceTest>,
    /// Outer iterations.
    pub iterations: u64,
    /// Residual evaluations (argmin's operator count; excludes those inside a default
    /// finite-difference Jacobian).
    pub residual_evals: u64,
    /// Jacobian evaluations.
    pub jacobian_evals: u64,
    /// Final damping `μ`.
    pub damping: f64,
}

fn map_reason(reason: Option<&TerminationReason>) -> FitStatus {
    match reason {
        Some(TerminationReason::MaxItersReached) => FitStatus::MaxIterations,
        Some(TerminationReason::TargetCostReached) => FitStatus::TargetCost,
        Some(TerminationReason::SolverConverged) => FitStatus::Converged,
        Some(TerminationReason::Interrupt) | Some(TerminationReason::Timeout) => {
            FitStatus::Interrupted
        }
        _ => FitStatus::Stalled,
    }
}

fn count(counts: &HashMap<String, u64>, key: &str) -> u64 {
    counts.get(key).copied().unwrap_or(0)
}

/// Runs [`LevenbergMarquardt`] through argmin's `Executor` from `x0`.
///
/// ```
/// use flexarm_identify::lm::{levenberg_marquardt, FitStatus, LeastSquaresProblem, LmSettings};
/// struct Line { t: Vec<f64>, y: Vec<f64> }
/// impl LeastSquaresProblem for Line {
///     fn residuals(&self, p: &[f64]) -> Vec<f64> {
///         self.t.iter().zip(&self.y).map(|(t, y)| p[0] + p[1] * t - y).collect()
///     }
/// }
/// let t: Vec<f64> = (0..10).map(f64::from).collect();
/// let y = t.iter().map(|t| 1.0 + 2.0 * t).collect();
/// let fit = levenberg_marquardt(&Line { t, y }, vec![0.0, 0.0], &LmSettings::default())?;
/// assert_eq!(fit.status, FitStatus::Converged);
/// assert!((fit.params[1] - 2.0).abs() < 1e-9);
/// # Ok::<(), flexarm_identify::IdentifyError>(())
/// ```
pub fn levenberg_marquardt<P: LeastSquaresProblem>(
    problem: &P,
    x0: Vec<f64>,
    settings: &LmSettings,
) -> Result<LmReport> {
    if x0.is_empty() {
        return Err(IdentifyError::Shape {
            what: "initial parameters",
            expected: 1,
            got: 0,
        });
    }
    let solver = LevenbergMarquardt::new(settings.clone())?;
    let max_iters = settings.max_iters;
    let res = Executor::new(ArgminLsq::new(problem), solver)
        .configure(|s| s.param(x0).max_iters(max_iters).counting(true))
        .timer(false)
        .run()
        .map_err(|e| IdentifyError::Optimizer {
            solver: "levenberg_marquardt",
            message: format!("{e:#}"),
        })?;
    let solver = res.solver();
    let state = res.state();
    let (status, test) = match solver.stop_reason() {
        Some((s, t)) => (s, t),
        None => (map_reason(state.get_termination_reason()), None),
    };
    let params = state.get_param().cloned().unwrap_or_default();
    let residuals = state.get_residuals().cloned().unwrap_or_default();
    let counts = state.get_func_counts();
    let mut jacobian_evals = count(counts, "jacobian_count");
    // The report's Jacobian is an evaluated one (the covariance rests on it).
    let jacobian = if solver.jacobian_is_secant() && !params.is_empty() {
        jacobian_evals += 1;
        problem.jacobian(&params, &residuals)
    } else {
        state.get_jacobian().cloned().unwrap_or_default()
    };
    Ok(LmReport {
        cost: half_sq(&residuals),
        jacobian,
        params,
        residuals,
        status,
        test,
        iterations: state.get_iter(),
        residual_evals: count(counts, "operator_count"),
        jacobian_evals,
        damping: solver.damping(),
    })
}

/// Settings of the derivative-free start of [`nelder_mead_then_lm`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NelderMeadSettings {
    /// Initial simplex: `x0` and `x0 + step_j e_j` for each parameter; a step of 0 is
    /// replaced by `0.1 max(|x0_j|, 1e-3)`. See [`NelderMeadSettings::relative`].
    pub simplex_step: Vec<f64>,
    /// Maximum Nelder–Mead iterations (500 from [`NelderMeadSettings::relative`]).
    pub max_iters: u64,
    /// Stop when the standard deviation of the vertex costs falls below this. Default 1e-12.
    pub sd_tolerance: f64,
}

impl NelderMeadSettings {
    /// Simplex steps `fraction · |x0_j|`, or `fraction` itself where `x0_j = 0` (parameters
    /// are assumed scaled to order one there, e.g. logs or offsets); 500 iterations.
    pub fn relative(x0: &[f64], fraction: f64) -> Self {
        Self {
            simplex_step: x0
                .iter()
                .map(|x| {
                    if *x != 0.0 {
                        fraction * x.abs()
                    } else {
                        fraction
                    }
                })
                .collect(),
            max_iters: 500,
            sd_tolerance: 1e-12,
        }
    }
}

/// Outcome of the Nelder–Mead stage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NelderMeadReport {
    /// Best vertex.
    pub params: Vec<f64>,
    /// `½‖r‖²` there.
    pub cost: f64,
    /// How it ended.
    pub status: FitStatus,
    /// Iterations.
    pub iterations: u64,
}

/// A derivative-free start followed by a least-squares refinement.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GlobalFitReport {
    /// The Nelder–Mead stage.
    pub start: NelderMeadReport,
    /// The Levenberg–Marquardt refinement from the best vertex.
    pub refined: LmReport,
}

/// argmin's Nelder–Mead on `½‖r‖²` from `x0`, then [`levenberg_marquardt`] from its best
/// vertex. Nelder–Mead's larger, derivative-free moves escape the poorly scaled plateaus a
/// far start puts LM on; LM then converges quadratically near the optimum and yields the
/// Jacobian the statistics need.
pub fn nelder_mead_then_lm<P: LeastSquaresProblem>(
    problem: &P,
    x0: Vec<f64>,
    nm: &NelderMeadSettings,
    lm: &LmSettings,
) -> Result<GlobalFitReport> {
    if nm.simplex_step.len() != x0.len() {
        return Err(IdentifyError::Shape {
            what: "simplex_step",
            expected: x0.len(),
            got: nm.simplex_step.len(),
        });
    }
    if !(nm.sd_tolerance.is_finite() && nm.sd_tolerance > 0.0) {
        return Err(IdentifyError::InvalidSetting {
            name: "sd_tolerance",
            value: nm.sd_tolerance,
            reason: "must be positive and finite",
        });
    }
    let mut simplex = vec![x0.clone()];
    for (j, &s) in nm.simplex_step.iter().enumerate() {
        let mut v = x0.clone();
        v[j] += if s != 0.0 {
            s
        } else {
            0.1 * x0[j].abs().max(1e-3)
        };
        simplex.push(v);
    }
    let solver = NelderMead::new(simplex)
        .with_sd_tolerance(nm.sd_tolerance)
        .map_err(|e| IdentifyError::Optimizer {
            solver: "nelder_mead",
            message: format!("{e:#}"),
        })?;
    let res = Executor::new(ArgminLsq::new(problem), solver)
        .configure(|s| s.max_iters(nm.max_iters).counting(true))
        .timer(false)
        .run()
        .map_err(|e| IdentifyError::Optimizer {
            solver: "nelder_mead",
            message: format!("{e:#}"),
        })?;
    let state = res.state();
    let best = state.get_best_param().cloned().unwrap_or(x0);
    let status = match state.get_termination_reason() {
        Some(TerminationReason::SolverConverged) => FitStatus::Converged,
        other => map_reason(other),
    };
    let start = NelderMeadReport {
        cost: state.get_best_cost(),
        params: best.clone(),
        status,
        iterations: state.get_iter(),
    };
    let refined = levenberg_marquardt(problem, best, lm)?;
    Ok(GlobalFitReport { start, refined })
}
