//! A run's controller identified from its logs (issue 32, item 4): the discrete transfer
//! function `C(z)` of `u[k] = C(z) (r[k] − y[k])` from the logged command `u`, the
//! reference `r` and the fed-back measurement `y`, so that a closed-loop run whose loop is
//! not stated in its metadata can be replayed with its own loop
//! ([`flexarm_simulate::controller`], docs/controllers.md).
//!
//! # Method
//!
//! Equation-error least squares (Ljung 1999, §4.2 and §7.3, the ARX model with the error
//! `e = r − y` as input): with `e` and `u` both logged, the controller is a known-input,
//! known-output linear filter, and
//!
//! `u[k] = Σ_{i=0..nb} b_i e[k−i] − Σ_{i=1..na} a_i u[k−i]`
//!
//! is linear in the coefficients. Samples where the command sits at a saturation limit are
//! left out as equations (the filter's output there is not the logged value), but kept as
//! regressors: the recursion feeds back the applied (saturated) command, as the replay does.
//! The orders `(nb, na)` are chosen by the Bayesian information criterion
//! `N ln(RSS/N) + k ln N` (Schwarz 1978) over a grid, every candidate on the same equations;
//! or fixed by the caller.
//!
//! The residual of a controller fit is not measurement noise: the controller's inputs and
//! output are what the controller itself saw and sent, so an exact linear law leaves only the
//! rounding of the logged values (e.g. integer counts). A residual well above that says the
//! law is not linear time-invariant in `r − y` (another input, gain scheduling, a nonlinearity
//! other than the saturation).
//!
//! # Limitations
//!
//! - One error signal in, one command out; a law with separate reference and feedback
//!   filters (2-DOF) is not of this form.
//! - Equation error: with noise *added after* the controller (not the case for logs of the
//!   controller's own signals) the estimate would be biased.

use crate::error::{IdentifyError, Result};
use crate::stats::{information_criteria, linear_least_squares, CovarianceConfig};
use flexarm_simulate::controller::{DiscreteController, Feedback, Reference};
use serde::{Deserialize, Serialize};

/// The logged signals of one run, sampled together.
#[derive(Debug, Clone, Copy)]
pub struct ControllerRun<'a> {
    /// The command the controller sent (`tau_cmd`), after saturation.
    pub command: &'a [f64],
    /// The reference `r`.
    pub reference: &'a [f64],
    /// The fed-back measurement `y` (as the controller saw it).
    pub feedback: &'a [f64],
}

/// Settings of [`fit_controller`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ControllerFitSettings {
    /// Highest numerator order searched (taps `b₀ … b_nb`). Default 6.
    pub max_nb: usize,
    /// Highest denominator order searched (`a₁ … a_na`). Default 6.
    pub max_na: usize,
    /// Fixed orders `(nb, na)` instead of the search. Default `None`.
    pub orders: Option<(usize, usize)>,
    /// How the search chooses. Default [`OrderCriterion::HeldOutRuns`] (BIC with one run).
    pub criterion: OrderCriterion,
    /// Lowest command (saturation limit), in the command's unit: samples at or below it are
    /// not used as equations. `None`: [`detect_saturation`].
    pub output_min: Option<f64>,
    /// Highest command; as `output_min`.
    pub output_max: Option<f64>,
}

impl Default for ControllerFitSettings {
    fn default() -> Self {
        ControllerFitSettings {
            max_nb: 6,
            max_na: 6,
            orders: None,
            criterion: OrderCriterion::HeldOutRuns,
            output_min: None,
            output_max: None,
        }
    }
}

impl ControllerFitSettings {
    /// Checks the settings.
    pub fn validate(&self) -> Result<()> {
        if let (Some(lo), Some(hi)) = (self.output_min, self.output_max) {
            if lo >= hi {
                return Err(IdentifyError::InvalidSetting {
                    name: "output_min",
                    value: lo,
                    reason: "must be below output_max",
                });
            }
        }
        for (name, v) in [
            ("output_min", self.output_min),
            ("output_max", self.output_max),
        ] {
            if let Some(v) = v.filter(|v| !v.is_finite()) {
                return Err(IdentifyError::InvalidSetting {
                    name,
                    value: v,
                    reason: "must be finite",
                });
            }
        }
        Ok(())
    }
}

/// How [`fit_controller`] chooses the orders.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OrderCriterion {
    /// Lowest Bayesian information criterion of the equation error on all runs.
    Bic,
    /// Leave one run out: each run's command simulated by the filter fitted to the others
    /// (from its error signal alone, saturation fed back); the fewest coefficients whose
    /// mean held-out error is within one standard error of the lowest (the one-standard-error
    /// rule, Hastie, Tibshirani & Friedman, *Elements of Statistical Learning*, §7.10).
    /// Needs two runs or more; with one, [`OrderCriterion::Bic`].
    HeldOutRuns,
}

impl OrderCriterion {
    /// Short name for reports (`bic`, `held_out_runs`).
    pub fn as_str(&self) -> &'static str {
        match self {
            OrderCriterion::Bic => "bic",
            OrderCriterion::HeldOutRuns => "held_out_runs",
        }
    }
}

/// One order tried by the search.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OrderCandidate {
    /// Numerator order.
    pub nb: usize,
    /// Denominator order.
    pub na: usize,
    /// Bayesian information criterion on the common equations.
    pub bic: f64,
    /// Residual RMS, command unit.
    pub residual_rms: f64,
    /// Held-out runs: RMS of the simulated command's error over the runs (mean of the
    /// per-run mean squares, then the root); `None` when not computed.
    pub held_out_rms: Option<f64>,
    /// Held-out runs: standard error of the mean of the per-run mean squares.
    pub held_out_se: Option<f64>,
}

/// A complex number as `(re, im)` for reports.
pub type ComplexPair = (f64, f64);

/// An identified controller.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ControllerFit {
    /// `b₀ … b_nb` (powers of `z⁻¹`).
    pub num: Vec<f64>,
    /// `1, a₁ … a_na`.
    pub den: Vec<f64>,
    /// Numerator order.
    pub nb: usize,
    /// Denominator order.
    pub na: usize,
    /// RMS of the equation error over the equations used, command unit.
    pub residual_rms: f64,
    /// RMS of the command over the same samples.
    pub command_rms: f64,
    /// Equations (samples) used.
    pub samples_used: usize,
    /// Samples left out because the command sat at a saturation limit.
    pub samples_saturated: usize,
    /// Roots of `z^na + a₁ z^{na−1} + …` (the controller's poles).
    pub poles: Vec<ComplexPair>,
    /// Finite roots of `b₀ z^nb + b₁ z^{nb−1} + …` (its zeros).
    pub zeros: Vec<ComplexPair>,
    /// Every pole strictly inside the unit circle.
    pub stable: bool,
    /// Saturation limits used (given or detected).
    pub output_min: Option<f64>,
    /// Upper limit.
    pub output_max: Option<f64>,
    /// Every order tried, in search order (one entry for fixed orders).
    pub candidates: Vec<OrderCandidate>,
    /// The criterion that chose the orders (`None`: fixed by the caller).
    pub criterion: Option<OrderCriterion>,
}

impl ControllerFit {
    /// The controller as a simulator law's controller, with `reference` and `feedback`, and
    /// the saturation limits of the fit.
    pub fn controller(
        &self,
        reference: Reference,
        feedback: Feedback,
    ) -> flexarm_simulate::Result<DiscreteController> {
        DiscreteController::transfer_function(
            self.num.clone(),
            self.den.clone(),
            reference,
            feedback,
        )?
        .with_limits(self.output_min, self.output_max)
    }

    /// `C(e^{jωT})` at `f_hz`, sample period `sample_period_s`, as `(re, im)`.
    pub fn frequency_response(&self, f_hz: f64, sample_period_s: f64) -> ComplexPair {
        let w = std::f64::consts::TAU * f_hz * sample_period_s;
        let at = |p: &[f64]| {
            p.iter().enumerate().fold((0.0, 0.0), |(re, im), (i, c)| {
                let (s, co) = (w * i as f64).sin_cos();
                (re + c * co, im - c * s)
            })
        };
        let (nr, ni) = at(&self.num);
        let (dr, di) = at(&self.den);
        let d2 = dr * dr + di * di;
        ((nr * dr + ni * di) / d2, (ni * dr - nr * di) / d2)
    }
}

/// Saturation limits read off the command: an extreme value held on at least
/// `max(5, N/1000)` samples of `N` is taken as a limit (a linear filter's output reaches its
/// exact extreme once or twice; a clipped one sits there). `(min, max)`, each `None` when not
/// held. A heuristic: state the limits when they are known.
pub fn detect_saturation(commands: &[&[f64]]) -> (Option<f64>, Option<f64>) {
    let n: usize = commands.iter().map(|c| c.len()).sum();
    let all = commands.iter().flat_map(|c| c.iter().copied());
    let (lo, hi) = all
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    if lo >= hi {
        return (None, None);
    }
    let need = 5usize.max(n / 1000);
    let held = |x: f64| {
        commands
            .iter()
            .flat_map(|c| c.iter())
            .filter(|v| **v == x)
            .count()
            >= need
    };
    (held(lo).then_some(lo), held(hi).then_some(hi))
}

/// Fits `C(z)` to `runs` (see the module docs). Errors: runs whose signals differ in length
/// or hold non-finite values, too few unsaturated samples for the orders.
pub fn fit_controller(
    runs: &[ControllerRun<'_>],
    settings: &ControllerFitSettings,
) -> Result<ControllerFit> {
    settings.validate()?;
    for r in runs {
        for (name, v) in [("reference", r.reference), ("feedback", r.feedback)] {
            if v.len() != r.command.len() {
                return Err(IdentifyError::LengthMismatch {
                    a: "command",
                    len_a: r.command.len(),
                    b: name,
                    len_b: v.len(),
                });
            }
        }
        for (name, v) in [
            ("command", r.command),
            ("reference", r.reference),
            ("feedback", r.feedback),
        ] {
            if let Some(i) = v.iter().position(|x| !x.is_finite()) {
                return Err(IdentifyError::NonFinite {
                    name,
                    index: i,
                    value: v[i],
                });
            }
        }
    }
    let (output_min, output_max) = match (settings.output_min, settings.output_max) {
        (None, None) => detect_saturation(&runs.iter().map(|r| r.command).collect::<Vec<_>>()),
        given => given,
    };
    let saturated = |u: f64| {
        output_max.is_some_and(|hi| u >= hi - 1e-12 * hi.abs())
            || output_min.is_some_and(|lo| u <= lo + 1e-12 * lo.abs())
    };
    let grid: Vec<(usize, usize)> = match settings.orders {
        Some(o) => vec![o],
        None => (0..=settings.max_nb)
            .flat_map(|nb| (0..=settings.max_na).map(move |na| (nb, na)))
            .collect(),
    };
    // Every candidate on the same equations: from the largest lag of the grid on.
    let start = grid.iter().map(|(nb, na)| *nb.max(na)).max().unwrap_or(0);
    let errors: Vec<Vec<f64>> = runs
        .iter()
        .map(|r| {
            r.reference
                .iter()
                .zip(r.feedback)
                .map(|(a, b)| a - b)
                .collect()
        })
        .collect();
    let mut rows_at: Vec<(usize, usize)> = Vec::new();
    let mut samples_saturated = 0;
    for (j, r) in runs.iter().enumerate() {
        for k in start..r.command.len() {
            if saturated(r.command[k]) {
                samples_saturated += 1;
            } else {
                rows_at.push((j, k));
            }
        }
    }
    let y: Vec<f64> = rows_at.iter().map(|&(j, k)| runs[j].command[k]).collect();
    let criterion = match (settings.orders, settings.criterion) {
        (Some(_), _) => None,
        (None, OrderCriterion::HeldOutRuns) if runs.len() < 2 => Some(OrderCriterion::Bic),
        (None, c) => Some(c),
    };
    let held_out = if criterion == Some(OrderCriterion::HeldOutRuns) {
        Some(HeldOut::new(
            runs,
            &errors,
            &rows_at,
            start,
            settings.max_nb,
            settings.max_na,
        ))
    } else {
        None
    };
    let mut candidates = Vec::with_capacity(grid.len());
    let mut fits: Vec<Option<Vec<f64>>> = Vec::with_capacity(grid.len());
    let mut last_err = None;
    for &(nb, na) in &grid {
        let x = regressor(runs, &errors, &rows_at, nb, na);
        let beta = match linear_least_squares(&x, &y, &CovarianceConfig::default()) {
            Ok((b, _)) => b,
            Err(e) => {
                last_err = Some(e);
                fits.push(None);
                continue;
            }
        };
        let res: Vec<f64> = x
            .iter()
            .zip(&y)
            .map(|(row, yi)| yi - row.iter().zip(&beta).map(|(a, b)| a * b).sum::<f64>())
            .collect();
        // Residuals below the resolution of an exact fit (round-off of the command) are
        // not information: floored there, exact fits of every order tie and the fewest
        // coefficients win (and an exact fit's rss 0 does not make ln(0)).
        let floor = EXACT_FIT_RELATIVE * rms(&y).max(f64::MIN_POSITIVE);
        let res_c: Vec<f64> = res.iter().map(|v| v.abs().max(floor)).collect();
        let ic = information_criteria(&res_c, nb + 1 + na)?;
        let (held_out_rms, held_out_se) = match &held_out {
            Some(h) => {
                let (m, se) = h.score(runs, &errors, &saturated, (output_min, output_max), nb, na);
                (Some(m.sqrt()), Some(se))
            }
            None => (None, None),
        };
        candidates.push(OrderCandidate {
            nb,
            na,
            bic: ic.bic,
            residual_rms: rms(&res),
            held_out_rms,
            held_out_se,
        });
        fits.push(Some(beta));
    }
    let chosen = match criterion {
        None | Some(OrderCriterion::Bic) => candidates
            .iter()
            .enumerate()
            .filter(|(_, c)| c.bic.is_finite())
            .min_by(|a, b| a.1.bic.total_cmp(&b.1.bic))
            .map(|(i, _)| i),
        Some(OrderCriterion::HeldOutRuns) => {
            one_standard_error(&candidates, (EXACT_FIT_RELATIVE * rms(&y)).powi(2))
        }
    };
    let Some(i) = chosen else {
        return Err(last_err.unwrap_or(IdentifyError::Underdetermined {
            what: "controller fit",
            rows: y.len(),
            cols: 1,
        }));
    };
    let (nb, na, residual_rms) = (
        candidates[i].nb,
        candidates[i].na,
        candidates[i].residual_rms,
    );
    let Some(beta) = grid
        .iter()
        .zip(&fits)
        .find(|(o, _)| **o == (nb, na))
        .and_then(|(_, b)| b.clone())
    else {
        return Err(IdentifyError::Underdetermined {
            what: "controller fit",
            rows: y.len(),
            cols: nb + 1 + na,
        });
    };
    let num = beta[..=nb].to_vec();
    let den: Vec<f64> = std::iter::once(1.0)
        .chain(beta[nb + 1..].iter().copied())
        .collect();
    let poles = roots(&den);
    let zeros = roots(&num);
    let stable = poles.iter().all(|(re, im)| re.hypot(*im) < 1.0);
    Ok(ControllerFit {
        num,
        den,
        nb,
        na,
        residual_rms,
        command_rms: rms(&y),
        samples_used: y.len(),
        samples_saturated,
        poles,
        zeros,
        stable,
        output_min,
        output_max,
        candidates,
        criterion,
    })
}

/// The regressor `[e[k] … e[k−nb], −u[k−1] … −u[k−na]]` of the equations `rows_at`.
fn regressor(
    runs: &[ControllerRun<'_>],
    errors: &[Vec<f64>],
    rows_at: &[(usize, usize)],
    nb: usize,
    na: usize,
) -> Vec<Vec<f64>> {
    rows_at
        .iter()
        .map(|&(j, k)| {
            let (e, u) = (&errors[j], runs[j].command);
            (0..=nb)
                .map(|i| e[k - i])
                .chain((1..=na).map(|i| -u[k - i]))
                .collect()
        })
        .collect()
}

/// Relative size (to the command's RMS) below which an error counts as an exact fit: the
/// round-off of a least-squares solve and of a simulated recursion in double precision
/// (about √ε).
const EXACT_FIT_RELATIVE: f64 = 1e-8;

/// The candidate of fewest coefficients (then lowest held-out error) whose mean held-out
/// error is within one standard error of the lowest (mean squares below `floor_ms` are
/// equal: exact fits).
fn one_standard_error(c: &[OrderCandidate], floor_ms: f64) -> Option<usize> {
    let ms = |c: &OrderCandidate| {
        c.held_out_rms
            .map_or(f64::INFINITY, |r| (r * r).max(floor_ms))
    };
    let best = (0..c.len())
        .filter(|&i| ms(&c[i]).is_finite())
        .min_by(|&a, &b| ms(&c[a]).total_cmp(&ms(&c[b])))?;
    let bound = ms(&c[best]) + c[best].held_out_se.unwrap_or(0.0);
    (0..c.len())
        .filter(|&i| ms(&c[i]) <= bound)
        .min_by(|&a, &b| {
            (c[a].nb + c[a].na)
                .cmp(&(c[b].nb + c[b].na))
                .then(ms(&c[a]).total_cmp(&ms(&c[b])))
        })
}

/// Per-run normal equations of the largest regressor, for leave-one-run-out fits of every
/// order: an order's columns are a subset, a fold's sums all runs but one. (The normal
/// equations square the regressor's condition number; that is acceptable for ranking
/// orders, and the chosen order is refitted by the SVD.)
struct HeldOut {
    /// Per run: `XᵀX` (row-major, `c × c`) and `Xᵀy`.
    gram: Vec<(Vec<f64>, Vec<f64>)>,
    max_nb: usize,
    start: usize,
}

impl HeldOut {
    fn new(
        runs: &[ControllerRun<'_>],
        errors: &[Vec<f64>],
        rows_at: &[(usize, usize)],
        start: usize,
        max_nb: usize,
        max_na: usize,
    ) -> HeldOut {
        let c = max_nb + 1 + max_na;
        let mut gram = vec![(vec![0.0; c * c], vec![0.0; c]); runs.len()];
        let mut row = vec![0.0; c];
        for &(j, k) in rows_at {
            let (e, u) = (&errors[j], runs[j].command);
            for i in 0..=max_nb {
                row[i] = e[k - i];
            }
            for i in 1..=max_na {
                row[max_nb + i] = -u[k - i];
            }
            let (g, h) = &mut gram[j];
            for a in 0..c {
                h[a] += row[a] * u[k];
                for b in 0..c {
                    g[a * c + b] += row[a] * row[b];
                }
            }
        }
        HeldOut {
            gram,
            max_nb,
            start,
        }
    }

    /// Mean over the runs of the held-out mean square error, and its standard error.
    fn score(
        &self,
        runs: &[ControllerRun<'_>],
        errors: &[Vec<f64>],
        saturated: &dyn Fn(f64) -> bool,
        limits: (Option<f64>, Option<f64>),
        nb: usize,
        na: usize,
    ) -> (f64, f64) {
        let c = self.gram.first().map_or(0, |g| g.1.len());
        let cols: Vec<usize> = (0..=nb).chain((1..=na).map(|i| self.max_nb + i)).collect();
        let p = cols.len();
        let mut per_run = Vec::with_capacity(runs.len());
        for (j, r) in runs.iter().enumerate() {
            let mut g = nalgebra::DMatrix::<f64>::zeros(p, p);
            let mut h = nalgebra::DVector::<f64>::zeros(p);
            for (i, (gi, hi)) in self.gram.iter().enumerate() {
                if i == j {
                    continue;
                }
                for (a, &ca) in cols.iter().enumerate() {
                    h[a] += hi[ca];
                    for (b, &cb) in cols.iter().enumerate() {
                        g[(a, b)] += gi[ca * c + cb];
                    }
                }
            }
            // Jacobi scaling, then Cholesky (LU when not positive definite).
            let d: Vec<f64> = (0..p)
                .map(|a| {
                    let v = g[(a, a)];
                    if v > 0.0 {
                        1.0 / v.sqrt()
                    } else {
                        1.0
                    }
                })
                .collect();
            let gs = nalgebra::DMatrix::from_fn(p, p, |a, b| g[(a, b)] * d[a] * d[b]);
            let hs = nalgebra::DVector::from_fn(p, |a, _| h[a] * d[a]);
            let sol = match gs.clone().cholesky() {
                Some(ch) => Some(ch.solve(&hs)),
                None => gs.lu().solve(&hs),
            };
            let Some(sol) = sol else {
                per_run.push(f64::INFINITY);
                continue;
            };
            let beta: Vec<f64> = (0..p).map(|a| sol[a] * d[a]).collect();
            per_run.push(self.simulation_mse(r, &errors[j], saturated, limits, &beta, (nb, na)));
        }
        let n = per_run.len() as f64;
        let mean = per_run.iter().sum::<f64>() / n;
        let var = per_run.iter().map(|m| (m - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
        (mean, (var / n).sqrt())
    }

    /// Mean square of `u_sim − u` over the unsaturated samples from `start` on, the command
    /// simulated from the error alone (logged commands before `start` as initial values,
    /// saturated to `limits` and fed back).
    fn simulation_mse(
        &self,
        r: &ControllerRun<'_>,
        e: &[f64],
        saturated: &dyn Fn(f64) -> bool,
        limits: (Option<f64>, Option<f64>),
        beta: &[f64],
        (nb, na): (usize, usize),
    ) -> f64 {
        let u = r.command;
        let (lo, hi) = limits;
        let mut sim = u[..self.start.min(u.len())].to_vec();
        let (mut sum, mut n) = (0.0, 0usize);
        for k in self.start..u.len() {
            let mut v = 0.0;
            for i in 0..=nb {
                v += beta[i] * e[k - i];
            }
            for i in 1..=na {
                v -= beta[nb + i] * sim[k - i];
            }
            let v = match hi {
                Some(hi) if v > hi => hi,
                _ => v,
            };
            let v = match lo {
                Some(lo) if v < lo => lo,
                _ => v,
            };
            if !v.is_finite() {
                return f64::INFINITY;
            }
            sim.push(v);
            if !saturated(u[k]) {
                sum += (v - u[k]).powi(2);
                n += 1;
            }
        }
        if n == 0 {
            f64::INFINITY
        } else {
            sum / n as f64
        }
    }
}

fn rms(v: &[f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt()
}

/// Finite roots in `z` of `p₀ z^n + p₁ z^{n−1} + … + p_n` (coefficients of a polynomial in
/// `z⁻¹`), from the eigenvalues of the companion matrix. Leading coefficients that vanish
/// (relative to the largest) are zeros at infinity and are not reported.
fn roots(p: &[f64]) -> Vec<ComplexPair> {
    let scale = p.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let first = p.iter().position(|v| v.abs() > 1e-12 * scale);
    let Some(first) = first else {
        return Vec::new();
    };
    let p = &p[first..];
    let n = p.len() - 1;
    if n == 0 {
        return Vec::new();
    }
    let m = nalgebra::DMatrix::from_fn(n, n, |i, j| {
        if i == 0 {
            -p[j + 1] / p[0]
        } else if i == j + 1 {
            1.0
        } else {
            0.0
        }
    });
    let mut out: Vec<ComplexPair> = m
        .complex_eigenvalues()
        .iter()
        .map(|c| (c.re, c.im))
        .collect();
    out.sort_by(|a, b| b.0.hypot(b.1).total_cmp(&a.0.hypot(a.1)));
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn roots_of_known_polynomials() {
        // (1 − 0.5 z⁻¹)(1 − 0.8 z⁻¹ + 0.25 z⁻²): z = 0.5 and 0.4 ± 0.3 j
        let r = roots(&[1.0, -1.3, 0.65, -0.125]);
        let mut got: Vec<(f64, f64)> = r.clone();
        got.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
        let want = [(0.4, -0.3), (0.4, 0.3), (0.5, 0.0)];
        for (g, w) in got.iter().zip(want) {
            assert!(
                (g.0 - w.0).abs() < 1e-9 && (g.1 - w.1).abs() < 1e-9,
                "{r:?}"
            );
        }
        // a leading zero coefficient is a delay, not a root
        assert_eq!(roots(&[0.0, 2.0, -1.0]), vec![(0.5, 0.0)]);
    }

    #[test]
    fn saturation_is_detected_when_held() {
        let mut u: Vec<f64> = (0..2000).map(|k| 300.0 * (k as f64 * 0.01).sin()).collect();
        assert_eq!(detect_saturation(&[&u]), (None, None));
        for v in u.iter_mut() {
            *v = v.clamp(-200.0, 250.0);
        }
        assert_eq!(detect_saturation(&[&u]), (Some(-200.0), Some(250.0)));
    }

    /// On exact data (no rounding) both criteria choose the true orders, not a round-off
    /// winner among the exact fits of higher order; bad input is an error.
    #[test]
    fn exact_data_gives_the_true_orders_under_both_criteria() {
        let mut rng = crate::rng::SplitMix64::new(5);
        let (num, den) = ([1.5, -1.2, 0.3], [1.0, -0.7]);
        let runs: Vec<(Vec<f64>, Vec<f64>, Vec<f64>)> = (0..3)
            .map(|_| {
                let n = 800;
                let r: Vec<f64> = (0..n).map(|_| rng.normal()).collect();
                let y: Vec<f64> = (0..n).map(|_| 0.2 * rng.normal()).collect();
                let mut u = vec![0.0; n];
                for k in 0..n {
                    let e = |i: usize| if k >= i { r[k - i] - y[k - i] } else { 0.0 };
                    u[k] = num[0] * e(0) + num[1] * e(1) + num[2] * e(2)
                        - if k >= 1 { den[1] * u[k - 1] } else { 0.0 };
                }
                (u, r, y)
            })
            .collect();
        let data: Vec<ControllerRun<'_>> = runs
            .iter()
            .map(|(u, r, y)| ControllerRun {
                command: u,
                reference: r,
                feedback: y,
            })
            .collect();
        for criterion in [OrderCriterion::Bic, OrderCriterion::HeldOutRuns] {
            let fit = fit_controller(
                &data,
                &ControllerFitSettings {
                    criterion,
                    ..Default::default()
                },
            )
            .unwrap();
            assert_eq!((fit.nb, fit.na), (2, 1), "{criterion:?}");
            for (a, b) in fit.num.iter().zip(num) {
                assert!((a - b).abs() < 1e-9);
            }
            assert!((fit.den[1] - den[1]).abs() < 1e-9);
            assert!(fit.stable && (fit.poles[0].0 - 0.7).abs() < 1e-9);
            assert_eq!(fit.criterion, Some(criterion));
        }
        let short = ControllerRun {
            command: &runs[0].0[..10],
            ..data[0]
        };
        assert!(matches!(
            fit_controller(&[short], &ControllerFitSettings::default()),
            Err(IdentifyError::LengthMismatch { .. })
        ));
    }
}
