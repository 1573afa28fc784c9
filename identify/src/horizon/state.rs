//! The model state at a prediction window's start, estimated from the measured outputs.
//!
//! For a window `[s − m, s + h)` ([`crate::horizon::windows`]) the state `x₀` at `s − m` is
//! the one whose simulation (the run's law shifted to start there, [`shift_law`]) best
//! explains the measured signals over `[s − m, s)`, each weighted by its noise level: the
//! weighted least squares `min ‖(y(x₀) − y_meas)/σ‖²` solved by Gauss–Newton on `x₀` with a
//! forward-difference Jacobian and a truncated pseudo-inverse (state directions the
//! segment does not see stay at the guess). The hybrid model is linear between events, so
//! for a model without friction, separation or a torque limit ([`is_affine`]) the response
//! is affine in `x₀` and one step is the exact least-squares solution; otherwise a few
//! damped steps are taken.
//!
//! # What is not estimated
//! The simulator's actuation delay line starts empty (zero torque) and every filter state is
//! a state of `x₀` (estimated); the torque commanded in the last delay before `s − m` is
//! therefore missing from the window's simulation. The estimation segment, several delay
//! lengths long ([`crate::horizon::windows::MIN_ESTIMATION_SAMPLES`]), absorbs that: the
//! state fitted over it explains the outputs the missing pulse would have changed.

use crate::linalg::Matrix;
use crate::problem::Signal;
use flexarm_simulate::hybrid::HybridSim;
use flexarm_simulate::law::{Law, TorqueProfile};
use flexarm_simulate::{ArmModel, Trace};

/// Weighted residual used for a sample whose simulation failed or is not finite.
const FAILED: f64 = 1e4;

/// Gauss–Newton steps at most for a model that is not affine in its state.
pub const MAX_GAUSS_NEWTON_STEPS: usize = 3;

/// Whether `model`'s simulated outputs are affine in the initial state for any law that is
/// affine in the measurements (the laws of [`Law`]): no joint friction, no contact that
/// separates, no torque limit.
pub fn is_affine(model: &ArmModel) -> bool {
    let e = &model.effects;
    e.joint_friction.is_none() && e.contact_separation.is_none() && e.torque_saturation_nm.is_none()
}

/// `law` as seen from sample `start` on, for `n` samples: an open-loop or position-loop
/// profile is sampled at the run's samples `start..start + n` (`profile.at(k, k T)`, so
/// steps and ramps shift exactly), Eq. 9 is unchanged, a hold-then-close switch comes
/// `start · T` earlier. `None` for a law this module does not know how to shift (that run
/// gets no horizon score).
pub fn shift_law(law: &Law, start: usize, n: usize, sample_period_s: f64) -> Option<Law> {
    let slice = |p: &TorqueProfile| TorqueProfile::Samples {
        torque_nm: (start..start + n)
            .map(|k| p.at(k, k as f64 * sample_period_s))
            .collect(),
    };
    match law {
        Law::OpenLoop { profile } => Some(Law::OpenLoop {
            profile: slice(profile),
        }),
        Law::PositionLoop { profile, kp, kd } => Some(Law::PositionLoop {
            profile: slice(profile),
            kp: *kp,
            kd: *kd,
        }),
        Law::Explicit { law } => Some(Law::Explicit { law: *law }),
        Law::HoldThenClose {
            preload_nm,
            switch_time_s,
            law,
        } => Some(Law::HoldThenClose {
            preload_nm: *preload_nm,
            switch_time_s: switch_time_s - start as f64 * sample_period_s,
            law: *law,
        }),
        #[allow(unreachable_patterns)]
        _ => None,
    }
}

/// What part of a shifted law's feedback structure a window sees: windows with the same key
/// have the same response to the initial state on an affine model (the samples before a
/// hold-then-close switch, capped at `m`; 0 for the time-invariant laws).
pub fn structure_key(law: &Law, m: usize, sample_period_s: f64) -> usize {
    match law {
        Law::HoldThenClose { switch_time_s, .. } => {
            let k = ((switch_time_s - 1e-12) / sample_period_s).ceil();
            if k.is_nan() || k <= 0.0 {
                0
            } else {
                (k as usize).min(m)
            }
        }
        _ => 0,
    }
}

/// One measured signal over a window's estimation segment.
#[derive(Debug, Clone, Copy)]
pub struct Observed<'a> {
    /// Which signal.
    pub signal: Signal,
    /// Its measured samples over `[s − m, s)`.
    pub y: &'a [f64],
    /// Its noise standard deviation (weight `1/σ`).
    pub sigma: f64,
}

/// The simulated signal of a trace.
pub fn signal_of(tr: &Trace, signal: Signal) -> &[f64] {
    match signal {
        Signal::Theta => &tr.theta,
        Signal::ThetaDot => &tr.theta_dot,
        Signal::Force => &tr.force,
    }
}

/// An estimated initial state.
#[derive(Debug, Clone, PartialEq)]
pub struct StateEstimate {
    /// The state at the window's start (`n_x` values).
    pub x0: Vec<f64>,
    /// Gauss–Newton steps taken.
    pub steps: usize,
}

/// Estimates initial states of windows of one run on one model (one simulator, reused: its
/// propagators are built once). On an affine model the Jacobian of the windows' outputs
/// with respect to the state is the same for every window with the same
/// [`structure_key`] and is computed once.
pub struct StateEstimator<'s> {
    sim: &'s mut HybridSim,
    affine: bool,
    cache: Vec<(usize, Matrix)>,
}

impl<'s> StateEstimator<'s> {
    /// An estimator on `sim`; `affine`: the model is affine in its state ([`is_affine`]).
    pub fn new(sim: &'s mut HybridSim, affine: bool) -> Self {
        StateEstimator {
            sim,
            affine,
            cache: Vec::new(),
        }
    }

    /// The simulator.
    pub fn sim(&mut self) -> &mut HybridSim {
        self.sim
    }

    /// Weighted residuals `(ŷ − y)/σ` of the simulation of `law` from `x` over the
    /// observed samples, signal after signal.
    fn residuals(&mut self, law: &Law, obs: &[Observed<'_>], x: &[f64]) -> Vec<f64> {
        let m = obs.iter().map(|o| o.y.len()).max().unwrap_or(0);
        let n_res: usize = obs.iter().map(|o| o.y.len()).sum();
        let tr = match self.sim.run(law, m, Some(x)) {
            Ok(t) => t,
            Err(_) => return vec![FAILED; n_res],
        };
        let mut r = Vec::with_capacity(n_res);
        for o in obs {
            let s = signal_of(&tr, o.signal);
            for (i, y) in o.y.iter().enumerate() {
                let v = s.get(i).map_or(f64::NAN, |s| (s - y) / o.sigma);
                r.push(if v.is_finite() { v } else { FAILED });
            }
        }
        r
    }

    /// Forward-difference Jacobian of [`Self::residuals`] at `x` (rows: residuals).
    fn jacobian(&mut self, law: &Law, obs: &[Observed<'_>], x: &[f64], r: &[f64]) -> Matrix {
        let nx = x.len();
        let mut jac = vec![vec![0.0; nx]; r.len()];
        let mut xp = x.to_vec();
        for j in 0..nx {
            // Affine: any step is exact up to rounding, and a large one rounds least.
            let h = if self.affine {
                1e-3 * x[j].abs().max(1.0)
            } else {
                1e-6 + 1e-4 * x[j].abs()
            };
            xp[j] = x[j] + h;
            let rp = self.residuals(law, obs, &xp);
            xp[j] = x[j];
            for (row, (a, b)) in jac.iter_mut().zip(rp.iter().zip(r)) {
                row[j] = (a - b) / h;
            }
        }
        jac
    }

    /// The state at the start of a window that best explains `obs` under `law` (already
    /// shifted to the window's start, [`shift_law`]), from `guess`. `key`: the window's
    /// [`structure_key`] (the cached Jacobian of an affine model is reused for it).
    pub fn estimate(
        &mut self,
        law: &Law,
        obs: &[Observed<'_>],
        guess: &[f64],
        key: usize,
    ) -> StateEstimate {
        let mut x = guess.to_vec();
        let mut r = self.residuals(law, obs, &x);
        let mut cost = half_sq(&r);
        let max_steps = if self.affine {
            1
        } else {
            MAX_GAUSS_NEWTON_STEPS
        };
        let mut steps = 0;
        // A model that is not affine is linear between events: the Jacobian of an earlier
        // window with the same structure is reused (chord steps, one simulation each) until
        // a step from it no longer lowers the cost; then one is differenced here.
        let mut need_fresh = false;
        let mut attempts = 0;
        while steps < max_steps && attempts < max_steps + 1 {
            attempts += 1;
            let cached = self
                .cache
                .iter()
                .position(|(k, j)| *k == key && j.len() == r.len());
            let reused = cached.is_some() && !need_fresh;
            let jac = match cached {
                Some(i) if reused => self.cache[i].1.clone(),
                _ => {
                    need_fresh = false;
                    let j = self.jacobian(law, obs, &x, &r);
                    self.cache.retain(|(k, _)| *k != key);
                    self.cache.push((key, j.clone()));
                    j
                }
            };
            let Some(dx) = gauss_newton_step(&jac, &r) else {
                break;
            };
            if self.affine {
                steps += 1;
                for (xi, d) in x.iter_mut().zip(&dx) {
                    *xi += d;
                }
                break;
            }
            // Damped: halve the step until the cost falls (at most 4 halvings).
            let mut t = 1.0;
            let mut moved = false;
            for _ in 0..5 {
                let xt: Vec<f64> = x.iter().zip(&dx).map(|(a, d)| a + t * d).collect();
                let rt = self.residuals(law, obs, &xt);
                let ct = half_sq(&rt);
                if ct < cost {
                    let rel = (cost - ct) / cost.max(f64::MIN_POSITIVE);
                    x = xt;
                    r = rt;
                    cost = ct;
                    moved = rel > 1e-6;
                    break;
                }
                t *= 0.5;
            }
            if moved {
                steps += 1;
            } else if reused {
                // The borrowed Jacobian is stale here: difference one at this state.
                need_fresh = true;
            } else {
                break;
            }
        }
        StateEstimate { x0: x, steps }
    }
}

fn half_sq(r: &[f64]) -> f64 {
    0.5 * r.iter().map(|v| v * v).sum::<f64>()
}

/// The Gauss–Newton step `−J⁺ r` by the SVD of the column-scaled Jacobian, singular values
/// below `1e-10` of the largest dropped (unobserved state directions keep their value).
/// `None` when `J` is empty or not finite.
pub fn gauss_newton_step(jac: &[Vec<f64>], r: &[f64]) -> Option<Vec<f64>> {
    let nx = jac.first()?.len();
    if nx == 0 || jac.iter().flatten().any(|v| !v.is_finite()) || r.iter().any(|v| !v.is_finite()) {
        return None;
    }
    // −J⁺ r: an all-zero or singular Jacobian leaves the state where it is.
    let step = crate::stats::scaled_svd_solve(jac, r, 1e-10);
    Some(step.iter().map(|v| -v).collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SplitMix64;
    use flexarm_simulate::hybrid::HybridOptions;
    use flexarm_simulate::law::ExplicitForce;
    use flexarm_simulate::{ModeSource, Rig};

    fn paper_model() -> ArmModel {
        ArmModel::from_rig(&Rig::paper(), ModeSource::Table, None).expect("paper model")
    }

    /// On the locked linear model in closed loop (Eq. 9) and in free motion under a
    /// position loop, a random initial state (drawn per seed, on the scale of a run's
    /// states) is recovered to 1e-6 relative from 40 noise-free samples of the measured
    /// signals, with the law shifted into the middle of its profile.
    #[test]
    fn recovers_a_random_state_of_a_linear_model() {
        let model = paper_model();
        let ts = model.sample_period_s;
        let profile = TorqueProfile::band_limited_noise(0.05, 100.0, 1.0, ts, 3);
        let cases = [
            (
                true,
                Law::Explicit {
                    law: ExplicitForce {
                        kf: 0.02,
                        kv: 0.05,
                        fd: 1.0,
                        length_m: model.length_m,
                    },
                },
                vec![Signal::Theta, Signal::Force],
            ),
            (
                false,
                Law::PositionLoop {
                    profile: profile.clone(),
                    kp: 0.5,
                    kd: 0.02,
                },
                vec![Signal::Theta, Signal::ThetaDot],
            ),
            (
                false,
                Law::OpenLoop {
                    profile: profile.clone(),
                },
                vec![Signal::Theta, Signal::ThetaDot],
            ),
        ];
        for (ci, (contact, law, signals)) in cases.iter().enumerate() {
            let mut sim = HybridSim::new(&model, *contact, HybridOptions::default()).unwrap();
            let nx = sim.n_x();
            for seed in 0..4u64 {
                let mut rng = SplitMix64::new(100 + seed);
                // Angles and modal coordinates of mrad size, rates of rad/s size.
                let x_true: Vec<f64> = (0..nx)
                    .map(|i| {
                        let s = if i < nx / 2 { 1e-3 } else { 3e-2 };
                        s * rng.normal()
                    })
                    .collect();
                let start = 137 + 50 * seed as usize;
                let m = 40;
                let shifted = shift_law(law, start, m, ts).unwrap();
                let tr = sim.run(&shifted, m, Some(&x_true)).unwrap();
                let obs: Vec<Observed<'_>> = signals
                    .iter()
                    .map(|s| Observed {
                        signal: *s,
                        y: signal_of(&tr, *s),
                        sigma: match s {
                            Signal::Force => 1e-2,
                            Signal::Theta => 1e-5,
                            Signal::ThetaDot => 1e-3,
                        },
                    })
                    .collect();
                let mut est = StateEstimator::new(&mut sim, true);
                let got = est.estimate(&shifted, &obs, &vec![0.0; nx], 0);
                assert_eq!(got.steps, 1);
                let err: f64 = got
                    .x0
                    .iter()
                    .zip(&x_true)
                    .map(|(a, b)| (a - b).powi(2))
                    .sum::<f64>()
                    .sqrt();
                let norm: f64 = x_true.iter().map(|v| v * v).sum::<f64>().sqrt();
                // Free motion with the rate and angle measured: every state is seen; the
                // relative error is of the whole vector.
                assert!(
                    err <= 1e-6 * norm,
                    "case {ci}, seed {seed}: error {err:e} of {norm:e}"
                );
            }
        }
    }

    /// The shifted law's torques are the original's from the shift on, for every profile
    /// and law kind (the law's own sample index and time restart at 0).
    #[test]
    fn shifted_laws_give_the_same_torques() {
        let ts = 1e-3;
        let ef = ExplicitForce {
            kf: 0.03,
            kv: 0.05,
            fd: 1.0,
            length_m: 0.5,
        };
        let laws = [
            Law::OpenLoop {
                profile: TorqueProfile::Step {
                    torque_nm: 0.2,
                    start_s: 0.15,
                },
            },
            Law::OpenLoop {
                profile: TorqueProfile::Ramp {
                    peak_nm: 0.4,
                    rise_s: 0.2,
                },
            },
            Law::PositionLoop {
                profile: TorqueProfile::Samples {
                    torque_nm: (0..400).map(|k| (k as f64 * 0.1).sin()).collect(),
                },
                kp: 0.5,
                kd: 0.01,
            },
            Law::Explicit { law: ef },
            Law::HoldThenClose {
                preload_nm: 0.3,
                switch_time_s: 0.2,
                law: ef,
            },
        ];
        for law in &laws {
            for start in [0usize, 100, 150, 199, 200, 201, 250] {
                let n = 120;
                let sh = shift_law(law, start, n, ts).unwrap();
                for k in 0..n {
                    let (f, th, thd) = (0.7, 0.01, -0.2);
                    let a = law.torque(start + k, (start + k) as f64 * ts, f, th, thd);
                    let b = sh.torque(k, k as f64 * ts, f, th, thd);
                    assert!(
                        (a - b).abs() <= 1e-12,
                        "{law:?} start {start} k {k}: {a} vs {b}"
                    );
                }
            }
        }
    }

    #[test]
    fn structure_keys_count_the_samples_before_the_switch() {
        let ef = ExplicitForce {
            kf: 0.03,
            kv: 0.05,
            fd: 1.0,
            length_m: 0.5,
        };
        let law = |sw: f64| Law::HoldThenClose {
            preload_nm: 0.3,
            switch_time_s: sw,
            law: ef,
        };
        assert_eq!(structure_key(&law(0.05), 100, 1e-3), 50);
        assert_eq!(structure_key(&law(0.5), 100, 1e-3), 100);
        assert_eq!(structure_key(&law(-0.1), 100, 1e-3), 0);
        assert_eq!(structure_key(&Law::Explicit { law: ef }, 100, 1e-3), 0);
    }

    /// The step of an exactly linear residual reaches its least-squares minimum; a column
    /// of zeros (a state the data do not see) is left where it is.
    #[test]
    fn gauss_newton_step_is_least_squares() {
        let jac = vec![
            vec![1.0, 0.0, 2.0],
            vec![0.0, 0.0, 1.0],
            vec![1.0, 0.0, 0.0],
            vec![3.0, 0.0, 1.0],
        ];
        let x_true = [0.5, 0.0, -2.0];
        // r(x) = J x − b with b = J x_true; from x = 0: r = −b.
        let r: Vec<f64> = jac
            .iter()
            .map(|row| -row.iter().zip(&x_true).map(|(a, b)| a * b).sum::<f64>())
            .collect();
        let dx = gauss_newton_step(&jac, &r).unwrap();
        for (a, b) in dx.iter().zip(&x_true) {
            assert!((a - b).abs() < 1e-12, "{dx:?}");
        }
        assert!(gauss_newton_step(&[], &[]).is_none());
    }
}
