//! The output-error problem: the hybrid model of the simulate crate with its effects,
//! *simulated* (not one-step predicted) over every run of a campaign at once, minus the
//! measured signals, each weighted by its noise level.
//!
//! Parameters are the named [`ParamSet`] of the model (cli.md names). The optimiser moves
//! transformed coordinates that keep the model physical by construction (no clipping):
//! `ln v` for positive quantities (frequencies, damping ratios, stiffnesses, friction levels,
//! cut-offs), `friction_static_nm = friction_coulomb_nm · (1 + e^s)` so static ≥ Coulomb (likewise the
//! negative direction's `friction_static_neg_nm` over `friction_coulomb_neg_nm`), and
//! the value itself for signed or bounded-at-zero ones (delay, gap, restitution).
//!
//! Two ways to drive the model for closed-loop runs:
//! - [`Method::Direct`]: the plant alone, driven by the logged `tau_cmd`. Biased when the
//!   command was computed from noisy measurements (the noise enters the input).
//! - [`Method::ClosedLoop`]: the run's controller (from its metadata, through
//!   [`replay_law_for`]: Eq. 9, the position loop, or a discrete controller stated as data)
//!   replayed with the simulated plant, from the reference (`f_d`, a reference column), so
//!   measurement noise never enters the simulation.
//!
//! Runs without a known controller (open loop, or the position loop of `free_random` whose
//! excitation is not logged) are driven by `tau_cmd` in both methods.

use crate::campaign::FitRun;
use crate::error::{IdentifyError, Result};
use crate::linalg::Matrix;
use crate::lm::LeastSquaresProblem;
use flexarm_simulate::experiments::replay_law_for;
use flexarm_simulate::hybrid::{HybridOptions, HybridSim};
use flexarm_simulate::law::{Law, TorqueProfile};
use flexarm_simulate::{ArmModel, Measurement, ParamSet, Trace};
use serde::{Deserialize, Serialize};
use std::cell::{Cell, RefCell};

/// How closed-loop runs are simulated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// Plant driven by the logged torque command.
    Direct,
    /// Controller of the run's metadata replayed with the plant, from the reference.
    ClosedLoop,
}

impl Method {
    /// cli.md spelling (`direct`, `closed-loop`).
    pub fn as_str(&self) -> &'static str {
        match self {
            Method::Direct => "direct",
            Method::ClosedLoop => "closed-loop",
        }
    }
}

/// Optimiser coordinate of one parameter.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Transform {
    /// The value itself.
    Linear,
    /// `ln v` (positive by construction).
    Log,
    /// `static = coulomb · (1 + e^s)` (static ≥ Coulomb by construction).
    StaticOverCoulomb,
}

/// Which measured signal a residual block compares.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Signal {
    /// Joint angle.
    Theta,
    /// Contact force.
    Force,
    /// Joint velocity (used for free-motion runs, where the open-loop replay of the rigid
    /// mode lets the angle drift).
    ThetaDot,
}

impl Signal {
    /// Column name.
    pub fn as_str(&self) -> &'static str {
        match self {
            Signal::Theta => "theta",
            Signal::Force => "force",
            Signal::ThetaDot => "theta_dot",
        }
    }
}

/// One block of residuals: a signal of a run, with its noise level.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Block {
    /// Index of the run in the campaign.
    pub run: usize,
    /// The signal.
    pub signal: Signal,
    /// Noise standard deviation used as weight, in the signal's unit.
    pub sigma: f64,
    /// Samples skipped at the start (transient of the initial state).
    pub skip: usize,
}

/// The Coulomb level a breakaway level is built on (`static = coulomb · (1 + e^s)`):
/// `friction_coulomb_neg_nm` for the negative direction's `friction_static_neg_nm`.
fn coulomb_partner(static_name: &str) -> &'static str {
    if static_name == "friction_static_neg_nm" {
        "friction_coulomb_neg_nm"
    } else {
        "friction_coulomb_nm"
    }
}

/// Noise standard deviation of a sampled signal from its third differences:
/// for white noise `var(Δ³y) = 20 σ²`, while a smooth signal's own third difference is
/// `O(ω³T³)` (0.3 % of its amplitude at 25 Hz and 1 kHz). Robust (median absolute
/// deviation), floored at `floor` (e.g. a quantisation step / √12).
pub fn noise_sigma(y: &[f64], floor: f64) -> f64 {
    if y.len() < 8 {
        return floor.max(f64::MIN_POSITIVE);
    }
    let mut d3: Vec<f64> = y
        .windows(4)
        .map(|w| (w[3] - 3.0 * w[2] + 3.0 * w[1] - w[0]).abs())
        .collect();
    let mid = d3.len() / 2;
    d3.select_nth_unstable_by(mid, |a, b| a.total_cmp(b));
    let s = 1.4826 * d3[mid] / 20f64.sqrt();
    // A noise-free log (no quantiser, no noise) would get an arbitrarily small weight:
    // keep it at 1e-4 of the signal's spread (the re-estimation from residuals follows).
    let n = y.len() as f64;
    let mean = y.iter().sum::<f64>() / n;
    let spread = (y.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n).sqrt();
    s.max(floor).max(1e-4 * spread).max(f64::MIN_POSITIVE)
}

/// The output-error least-squares problem over a campaign.
#[derive(Debug)]
pub struct OeProblem<'a> {
    model: ArmModel,
    base: ParamSet,
    free: Vec<(usize, Transform)>,
    runs: &'a [FitRun],
    blocks: Vec<Block>,
    method: Method,
    opts: HybridOptions,
    /// Per run, the law built for it and the model constants it was built from (rod length,
    /// D/A step, whether there is a sensor): regenerating a position loop's band-limited
    /// excitation costs O(n · n_f), about as much as simulating the run.
    laws: RefCell<Vec<Option<(LawKey, Law, bool)>>>,
    /// The order [`OeProblem::cost_below`] simulates the runs in: the costliest run of the
    /// last candidate it simulated whole first, so that a worse candidate goes over the
    /// bound, and stops, as early as it can. The cost it returns does not depend on it.
    cost_order: RefCell<Vec<usize>>,
    /// Only the first `window` samples of each run are simulated and compared (`None`: all).
    window: Option<usize>,
}

/// What a run's replay law depends on besides the run itself.
pub(crate) type LawKey = (u64, u64, bool);

/// The [`LawKey`] of a model: rod length, D/A step, whether there is a sensor.
pub(crate) fn law_key(m: &ArmModel) -> LawKey {
    (
        m.length_m.to_bits(),
        m.chain
            .as_ref()
            .map(|c| c.torque_per_count_nm())
            .unwrap_or(0.0)
            .to_bits(),
        m.sensor.is_some(),
    )
}

thread_local! {
    /// Campaign-run simulations on this thread: (count, seconds, of which in Jacobians:
    /// count, seconds). For profiling the stages of a fit ([`thread_sim_stats`]).
    static THREAD_SIMS: Cell<(u64, f64, u64, f64)> = const { Cell::new((0, 0.0, 0, 0.0)) };
    static IN_JACOBIAN: Cell<bool> = const { Cell::new(false) };
}

/// Run simulations done on this thread so far by every [`OeProblem`]: `(count, seconds,
/// count inside finite-difference Jacobians, seconds inside them)`. Differences of two
/// calls profile a stage.
pub fn thread_sim_stats() -> (u64, f64, u64, f64) {
    THREAD_SIMS.with(|c| c.get())
}

/// Whether a parameter belongs to the sensor or the contact (`sensor_*`, `contact_*`): it
/// cannot change a free-motion run, where no sensor is in front of the tip.
pub(crate) fn contact_only_param(name: &str) -> bool {
    name.starts_with("sensor_") || name.starts_with("contact_")
}

/// Residual value used for a run whose simulation failed (keeps the residual length fixed
/// and ranks the point last).
const FAILED: f64 = 1e4;

/// The simulated signal a block compares.
fn signal_of(tr: &Trace, signal: Signal) -> &Vec<f64> {
    match signal {
        Signal::Theta => &tr.theta,
        Signal::Force => &tr.force,
        Signal::ThetaDot => &tr.theta_dot,
    }
}

fn half_sq(r: &[f64]) -> f64 {
    0.5 * r.iter().map(|v| v * v).sum::<f64>()
}

impl<'a> OeProblem<'a> {
    /// A problem on `runs` for `model` (its effects are the ones fitted), moving the
    /// parameters named in `free` (all others stay at the values of `params`).
    pub fn new(
        model: &ArmModel,
        params: &ParamSet,
        free: &[String],
        runs: &'a [FitRun],
        method: Method,
    ) -> Result<OeProblem<'a>> {
        if method == Method::ClosedLoop {
            for r in runs {
                r.check_controller()?;
            }
        }
        let mut model = model.clone();
        // The simulation is the noise-free, unquantised model output.
        model.measurement = Measurement::default();
        let mut idx = Vec::new();
        for name in free {
            let i = params
                .params
                .iter()
                .position(|p| &p.name == name)
                .ok_or_else(|| IdentifyError::Param {
                    name: name.clone(),
                    reason: format!(
                        "not a parameter of this model (known: {})",
                        params
                            .params
                            .iter()
                            .map(|p| p.name.as_str())
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                })?;
            let p = &params.params[i];
            let t = if p.name == "friction_static_nm" || p.name == "friction_static_neg_nm" {
                Transform::StaticOverCoulomb
            } else if p.log_scale || p.name.starts_with("friction_") {
                Transform::Log
            } else {
                Transform::Linear
            };
            idx.push((i, t));
        }
        if idx.is_empty() {
            return Err(IdentifyError::Param {
                name: "--free".into(),
                reason: "no free parameters".into(),
            });
        }
        // Coulomb before static, so static can be built on it.
        idx.sort_by_key(|(_, t)| matches!(t, Transform::StaticOverCoulomb));
        let (angle_q, force_q) = match &model.chain {
            Some(c) => (c.angle_per_count_rad(), c.force_per_count_n()),
            None => (0.0, 0.0),
        };
        let vel_q = model
            .chain
            .as_ref()
            .map(|c| c.velocity_per_count_rad_s())
            .unwrap_or(0.0);
        let mut blocks = Vec::new();
        for (k, r) in runs.iter().enumerate() {
            let skip = 0;
            let free_motion = !r.contact || model.sensor.is_none();
            let has_force = r.force.is_some() && !free_motion;
            // The angle is worth fitting when it is simulated faithfully (closed-loop replay
            // of a position loop, or any run with the sensor) and it spans many encoder
            // counts: an angle that moves by a few counts is quantisation, an error that is
            // neither white nor zero-mean (up to half a count of bias for a joint at rest).
            let theta_block = |th: &[f64]| {
                let (lo, hi) = th
                    .iter()
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                        (a.min(*v), b.max(*v))
                    });
                angle_q <= 0.0 || hi - lo > 200.0 * angle_q
            };
            let sig_theta = |th: &[f64]| noise_sigma(th, (angle_q / 12f64.sqrt()).max(1e-9));
            if free_motion {
                if let Some(thd) = &r.theta_dot {
                    blocks.push(Block {
                        run: k,
                        signal: Signal::ThetaDot,
                        sigma: noise_sigma(thd, (vel_q / 12f64.sqrt()).max(1e-6)),
                        skip,
                    });
                }
                if let Some(th) = &r.theta {
                    // With a velocity logged, the angle of a stick-slip joint adds little
                    // but its drift: each slip's end point depends on the feedback noise
                    // the noise-free replay does not have, and the errors accumulate.
                    if r.theta_dot.is_none() {
                        blocks.push(Block {
                            run: k,
                            signal: Signal::Theta,
                            sigma: sig_theta(th),
                            skip,
                        });
                    }
                }
            } else {
                if let Some(th) = &r.theta {
                    if !has_force || theta_block(th) {
                        blocks.push(Block {
                            run: k,
                            signal: Signal::Theta,
                            sigma: sig_theta(th),
                            skip,
                        });
                    }
                }
                if let (Some(f), true) = (&r.force, has_force) {
                    blocks.push(Block {
                        run: k,
                        signal: Signal::Force,
                        sigma: noise_sigma(f, (force_q / 12f64.sqrt()).max(1e-6)),
                        skip,
                    });
                }
            }
        }
        Ok(OeProblem {
            model,
            base: params.clone(),
            free: idx,
            runs,
            blocks,
            method,
            opts: HybridOptions::default(),
            laws: RefCell::new(vec![None; runs.len()]),
            cost_order: RefCell::new((0..runs.len()).collect()),
            window: None,
        })
    }

    /// The same problem on the first `samples` samples of every run only (at least 8): the
    /// simulations stop there and the residuals compare that prefix. The noise weights stay
    /// those of the whole records. A short window makes the output-error cost's basins in
    /// a frequency about `1/(f T)` wide, so coarse grids can run on it cheaply.
    pub fn with_window(mut self, samples: usize) -> Self {
        self.window = Some(samples.max(8));
        self
    }

    /// Samples of run `k` simulated and compared (its length, or the window).
    pub fn run_len(&self, k: usize) -> usize {
        let n = self.runs[k].len();
        self.window.map_or(n, |w| w.min(n))
    }

    /// Residuals of block `b` (its run's compared samples less the skipped start).
    pub fn block_len(&self, b: &Block) -> usize {
        self.run_len(b.run).saturating_sub(b.skip)
    }

    /// Names of the free parameters, in optimiser order.
    pub fn free_names(&self) -> Vec<String> {
        self.free
            .iter()
            .map(|(i, _)| self.base.params[*i].name.clone())
            .collect()
    }

    /// Transforms of the free parameters, in optimiser order.
    pub fn transforms(&self) -> Vec<Transform> {
        self.free.iter().map(|(_, t)| *t).collect()
    }

    /// The residual blocks (run, signal, noise level).
    pub fn blocks(&self) -> &[Block] {
        &self.blocks
    }

    /// Replaces the noise levels of the blocks (in block order; e.g. re-estimated from the
    /// residuals of a first fit). Non-finite or non-positive values are refused.
    pub fn set_sigmas(&mut self, sigmas: &[f64]) -> Result<()> {
        if sigmas.len() != self.blocks.len() {
            return Err(IdentifyError::Param {
                name: "sigmas".into(),
                reason: format!("{} values for {} blocks", sigmas.len(), self.blocks.len()),
            });
        }
        if let Some(bad) = sigmas.iter().find(|s| !(s.is_finite() && **s > 0.0)) {
            return Err(IdentifyError::Param {
                name: "sigmas".into(),
                reason: format!("noise level {bad} is not positive and finite"),
            });
        }
        for (b, s) in self.blocks.iter_mut().zip(sigmas) {
            b.sigma = *s;
        }
        Ok(())
    }

    /// Floor of a block's noise level: the quantisation step of its signal over √12.
    pub fn sigma_floor(&self, b: &Block) -> f64 {
        let c = self.model.chain.as_ref();
        let q = match b.signal {
            Signal::Theta => c.map(|c| c.angle_per_count_rad()),
            Signal::ThetaDot => c.map(|c| c.velocity_per_count_rad_s()),
            Signal::Force => c.map(|c| c.force_per_count_n()),
        }
        .unwrap_or(0.0);
        (q / 12f64.sqrt()).max(1e-12)
    }

    /// The runs.
    pub fn runs(&self) -> &[FitRun] {
        self.runs
    }

    /// The method.
    pub fn method(&self) -> Method {
        self.method
    }

    /// Optimiser coordinates of a parameter set.
    pub fn to_x(&self, p: &ParamSet) -> Result<Vec<f64>> {
        let val = |name: &str| {
            p.get(name).ok_or_else(|| IdentifyError::Param {
                name: name.to_string(),
                reason: "missing".into(),
            })
        };
        self.free
            .iter()
            .map(|(i, t)| {
                let name = &self.base.params[*i].name;
                let v = val(name)?;
                Ok(match t {
                    Transform::Linear => v,
                    Transform::Log => v.max(1e-300).ln(),
                    Transform::StaticOverCoulomb => {
                        let c = val(coulomb_partner(name))?;
                        let ratio = (v / c - 1.0).max(1e-6);
                        ratio.ln()
                    }
                })
            })
            .collect()
    }

    /// The parameter set at optimiser coordinates `x` (bounds of the set checked).
    pub fn params_at(&self, x: &[f64]) -> Result<ParamSet> {
        let mut p = self.base.clone();
        for ((i, t), &xi) in self.free.iter().zip(x) {
            let name = p.params[*i].name.clone();
            let v = match t {
                Transform::Linear => xi,
                Transform::Log => xi.exp(),
                Transform::StaticOverCoulomb => {
                    let c = p.get(coulomb_partner(&name)).unwrap_or(0.0);
                    c * (1.0 + xi.exp())
                }
            };
            p.set(&name, v).map_err(|e| IdentifyError::Param {
                name: name.clone(),
                reason: e.to_string(),
            })?;
        }
        Ok(p)
    }

    /// Gradient of `g(x)` for each parameter, where `g = ln v` for log-like transforms and
    /// `g = v` for linear ones: the delta-method rows that map the covariance of `x` to the
    /// parameters. Returns `(is_log, gradient)` per free parameter.
    pub fn delta_rows(&self, x: &[f64]) -> Vec<(bool, Vec<f64>)> {
        let k = x.len();
        self.free
            .iter()
            .enumerate()
            .map(|(j, (pi, t))| {
                let partner = coulomb_partner(&self.base.params[*pi].name);
                let ci = self
                    .free
                    .iter()
                    .position(|(i, _)| self.base.params[*i].name == partner);
                let mut g = vec![0.0; k];
                match t {
                    Transform::Linear => {
                        g[j] = 1.0;
                        (false, g)
                    }
                    Transform::Log => {
                        g[j] = 1.0;
                        (true, g)
                    }
                    Transform::StaticOverCoulomb => {
                        // ln static = ln coulomb + ln(1 + e^s)
                        let e = x[j].exp();
                        g[j] = e / (1.0 + e);
                        if let Some(c) = ci {
                            g[c] = 1.0;
                        }
                        (true, g)
                    }
                }
            })
            .collect()
    }

    /// The law that drives run `k` under this problem's method. A logged command replayed
    /// open loop goes through the rig's D/A quantiser (the hardware applied `Q(τ_cmd)`, not
    /// `τ_cmd`: over a slow ramp the difference integrates into a velocity error of several
    /// noise levels); the simulated *measurements* stay unquantised (smooth in the
    /// parameters, for the Jacobian).
    ///
    /// An error when the run's controller metadata cannot be used (never for a problem's own
    /// runs: [`OeProblem::new`] checks them, [`FitRun::check_controller`]).
    pub fn law_for(&self, model: &ArmModel, k: usize) -> Result<(Law, bool)> {
        let (law, contact) = self.law_unquantised(model, k)?;
        Ok(self.quantised(model, law, contact))
    }

    fn quantised(&self, model: &ArmModel, mut law: Law, contact: bool) -> (Law, bool) {
        let q = model
            .chain
            .as_ref()
            .map(|c| c.torque_per_count_nm())
            .filter(|q| *q > 0.0 && q.is_finite());
        if let (
            Law::OpenLoop {
                profile: TorqueProfile::Samples { torque_nm },
            },
            Some(q),
        ) = (&mut law, q)
        {
            for v in torque_nm.iter_mut() {
                *v = (*v / q).round() * q;
            }
        }
        (law, contact)
    }

    fn law_unquantised(&self, model: &ArmModel, k: usize) -> Result<(Law, bool)> {
        let r = &self.runs[k];
        let contact = r.contact && model.sensor.is_some();
        match self.method {
            Method::Direct => Ok((
                Law::OpenLoop {
                    profile: TorqueProfile::Samples {
                        torque_nm: r.tau_cmd.clone(),
                    },
                },
                contact,
            )),
            Method::ClosedLoop => {
                let (law, c) = replay_law_for(model.length_m, &r.signals()).map_err(|e| {
                    IdentifyError::Run {
                        run: format!("{} ({})", r.run_id, r.path.display()),
                        reason: e.to_string(),
                    }
                })?;
                Ok((law, c && model.sensor.is_some()))
            }
        }
    }

    /// Simulates run `k` on the model with parameters `p`.
    pub fn simulate(&self, p: &ParamSet, k: usize) -> Result<Trace> {
        let m = self.model.with_params(p)?;
        self.simulate_model(&m, k)
    }

    fn simulate_model(&self, m: &ArmModel, k: usize) -> Result<Trace> {
        self.simulate_model_until(m, k, &mut |_| false)
    }

    /// As [`Self::simulate_model`], ending the run early when `stop` says so
    /// ([`HybridSim::run_until`]).
    fn simulate_model_until(
        &self,
        m: &ArmModel,
        k: usize,
        stop: &mut dyn FnMut(&Trace) -> bool,
    ) -> Result<Trace> {
        let t0 = std::time::Instant::now();
        let key = law_key(m);
        let cached = self.laws.borrow_mut()[k].take();
        let (key, law, contact) = match cached {
            Some(e) if e.0 == key => e,
            _ => {
                let (law, c) = self.law_for(m, k)?;
                (key, law, c)
            }
        };
        let sim = HybridSim::new(m, contact, self.opts.clone());
        let tr = sim.map(|mut sim| {
            sim.run_until(&law, self.run_len(k), None, stop)
                .map(|(t, _)| t)
        });
        self.laws.borrow_mut()[k] = Some((key, law, contact));
        let dt = t0.elapsed().as_secs_f64();
        let jac = IN_JACOBIAN.with(|c| c.get());
        THREAD_SIMS.with(|c| {
            let (n, s, nj, sj) = c.get();
            c.set(if jac {
                (n + 1, s + dt, nj + 1, sj + dt)
            } else {
                (n + 1, s + dt, nj, sj)
            })
        });
        Ok(tr??)
    }

    /// Simulated signal of each block at parameters `p` (`None` where the simulation failed).
    pub fn simulate_blocks(&self, p: &ParamSet) -> Vec<Option<Vec<f64>>> {
        self.simulate_blocks_skipping(p, &vec![false; self.runs.len()])
    }

    /// As [`OeProblem::simulate_blocks`], without simulating the runs marked in `skip`
    /// (their blocks are `None`).
    fn simulate_blocks_skipping(&self, p: &ParamSet, skip: &[bool]) -> Vec<Option<Vec<f64>>> {
        let m = match self.model.with_params(p) {
            Ok(m) => m,
            Err(_) => return vec![None; self.blocks.len()],
        };
        let mut traces: Vec<Option<Trace>> = vec![None; self.runs.len()];
        self.blocks
            .iter()
            .map(|b| {
                if skip.get(b.run).copied().unwrap_or(false) {
                    return None;
                }
                if traces[b.run].is_none() {
                    traces[b.run] = self.simulate_model(&m, b.run).ok();
                }
                let tr = traces[b.run].as_ref()?;
                let s = signal_of(tr, b.signal);
                (s.len() == self.run_len(b.run)).then(|| s.clone())
            })
            .collect()
    }

    /// Whether run `k` is simulated without the sensor (free motion), so that the
    /// sensor's and the contact's parameters cannot change its output.
    fn free_motion_run(&self, k: usize) -> bool {
        !self.runs[k].contact || self.model.sensor.is_none()
    }

    /// Measured signal of a block.
    pub fn measured(&self, b: &Block) -> &[f64] {
        let r = &self.runs[b.run];
        let y = match b.signal {
            Signal::Theta => r.theta.as_deref().unwrap_or(&[]),
            Signal::Force => r.force.as_deref().unwrap_or(&[]),
            Signal::ThetaDot => r.theta_dot.as_deref().unwrap_or(&[]),
        };
        &y[..self.run_len(b.run).min(y.len())]
    }

    /// Number of residuals.
    pub fn n_residuals(&self) -> usize {
        self.blocks.iter().map(|b| self.block_len(b)).sum()
    }

    /// Weighted residuals `(simulated − measured)/σ` of every block at `p`.
    pub fn residuals_at(&self, p: &ParamSet) -> Vec<f64> {
        self.residuals_reusing(p, &vec![false; self.runs.len()], &[])
    }

    /// `½‖r‖²` at `p`, exactly `½ Σ rᵢ²` of [`OeProblem::residuals_at`] when it is at most
    /// `bound`; `+∞` as soon as the simulated part of the campaign already costs more (the
    /// rest of that run and the runs after it are not simulated). For grid searches, where
    /// most candidates lose early.
    pub fn cost_below(&self, p: &ParamSet, bound: f64) -> f64 {
        let m = match self.model.with_params(p) {
            Ok(m) => m,
            Err(_) => return half_sq(&vec![FAILED; self.n_residuals()]),
        };
        // Drop only when the partial sum is beyond doubt (rounding of a different order).
        let limit = 2.0 * bound * (1.0 + 1e-9);
        let mut done = 0.0;
        let mut traces: Vec<Option<Trace>> = vec![None; self.runs.len()];
        let order = self.cost_order.borrow().clone();
        let mut run_cost = vec![0.0; self.runs.len()];
        for &k in &order {
            let blocks: Vec<&Block> = self.blocks.iter().filter(|b| b.run == k).collect();
            if blocks.is_empty() {
                continue;
            }
            let (at, sum, dropped) = (Cell::new(0usize), Cell::new(0.0f64), Cell::new(false));
            let check = |tr: &Trace| {
                let n = tr.len();
                let mut acc = sum.get();
                for b in &blocks {
                    let s = signal_of(tr, b.signal);
                    let y = self.measured(b);
                    for i in at.get().max(b.skip)..n.min(y.len()).min(s.len()) {
                        let r = (s[i] - y[i]) / b.sigma;
                        acc += if r.is_finite() {
                            r * r
                        } else {
                            FAILED * FAILED
                        };
                    }
                }
                at.set(n);
                sum.set(acc);
                dropped.set(done + acc > limit);
                dropped.get()
            };
            let tr = self.simulate_model_until(&m, k, &mut |t| check(t)).ok();
            if let Some(tr) = &tr {
                // The samples after the last check.
                check(tr);
            }
            if dropped.get() {
                return f64::INFINITY;
            }
            run_cost[k] = sum.get();
            done += sum.get();
            traces[k] = tr;
        }
        let mut next = order;
        next.sort_by(|a, b| run_cost[*b].total_cmp(&run_cost[*a]));
        *self.cost_order.borrow_mut() = next;
        half_sq(&self.residuals_of(&traces))
    }

    /// Weighted residuals of every block from the runs' simulated traces (`None`: failed).
    fn residuals_of(&self, traces: &[Option<Trace>]) -> Vec<f64> {
        let mut out = Vec::with_capacity(self.n_residuals());
        for b in &self.blocks {
            let y = self.measured(b);
            let n = y.len().saturating_sub(b.skip);
            let s = traces[b.run].as_ref().and_then(|tr| {
                let s = signal_of(tr, b.signal);
                (s.len() == self.run_len(b.run)).then_some(s.as_slice())
            });
            push_block(&mut out, b, s, y, n);
        }
        out
    }

    /// As [`OeProblem::residuals_at`], with the blocks of the runs marked in `keep` copied
    /// from `base` (residuals at another point, same layout) instead of simulated.
    fn residuals_reusing(&self, p: &ParamSet, keep: &[bool], base: &[f64]) -> Vec<f64> {
        let sims = self.simulate_blocks_skipping(p, keep);
        let mut out = Vec::with_capacity(self.n_residuals());
        for (b, s) in self.blocks.iter().zip(sims) {
            let y = self.measured(b);
            let n = y.len().saturating_sub(b.skip);
            let at = out.len();
            match s {
                _ if keep.get(b.run).copied().unwrap_or(false) && base.len() >= at + n => {
                    out.extend_from_slice(&base[at..at + n])
                }
                s => push_block(&mut out, b, s.as_deref(), y, n),
            }
        }
        out
    }
}

/// Appends block `b`'s `n` weighted residuals `(s − y)/σ` (past its skipped start) to `out`;
/// [`FAILED`] for a failed simulation (`None`) or a non-finite residual.
fn push_block(out: &mut Vec<f64>, b: &Block, s: Option<&[f64]>, y: &[f64], n: usize) {
    match s {
        Some(s) => out.extend(s.iter().zip(y).skip(b.skip).map(|(s, y)| {
            let r = (s - y) / b.sigma;
            if r.is_finite() {
                r
            } else {
                FAILED
            }
        })),
        None => out.extend(std::iter::repeat_n(FAILED, n)),
    }
}

impl LeastSquaresProblem for OeProblem<'_> {
    fn residuals(&self, x: &[f64]) -> Vec<f64> {
        match self.params_at(x) {
            Ok(p) => self.residuals_at(&p),
            Err(_) => vec![FAILED; self.n_residuals()],
        }
    }

    /// Forward differences with a step of 1e-5 in the optimiser coordinates (1e-5 relative
    /// for log parameters, `1e-5 · max(|x|, 1e-3)` for linear ones): large against the
    /// simulator's event-location error (one 1 ns tick), small against the curvature of the
    /// residuals. One simulation of the campaign per free parameter, less the runs the
    /// parameter cannot affect: a sensor or contact parameter leaves the free-motion runs
    /// unchanged (their column entries are exactly zero, and they are not simulated).
    fn jacobian(&self, x: &[f64], r: &[f64]) -> Matrix {
        let m = r.len();
        let was = IN_JACOBIAN.with(|c| c.replace(true));
        let mut jac = vec![vec![0.0; x.len()]; m];
        let mut xp = x.to_vec();
        let free_motion: Vec<bool> = (0..self.runs.len())
            .map(|k| self.free_motion_run(k))
            .collect();
        for j in 0..x.len() {
            let h = match self.free[j].1 {
                Transform::Linear => 1e-5 * x[j].abs().max(1e-3),
                _ => 1e-5,
            };
            let contact_only = contact_only_param(&self.base.params[self.free[j].0].name);
            xp[j] = x[j] + h;
            let rp = match self.params_at(&xp) {
                Ok(p) if contact_only => self.residuals_reusing(&p, &free_motion, r),
                Ok(p) => self.residuals_at(&p),
                Err(_) => vec![FAILED; self.n_residuals()],
            };
            xp[j] = x[j];
            for i in 0..m.min(rp.len()) {
                jac[i][j] = (rp[i] - r[i]) / h;
            }
        }
        IN_JACOBIAN.with(|c| c.set(was));
        jac
    }
}
