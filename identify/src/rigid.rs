//! Rigid-joint inverse-dynamics least squares: the robotics baseline.
//!
//! Model (one rigid joint, no link modes, no sensor; `theta` may be any generalized
//! coordinate):
//!
//! `τ = J θ̈ + b θ̇ + F_c sign(θ̇) + τ₀`
//!
//! with `J = joint_inertia_kg_m2`, `b = friction_viscous_nms`, `F_c = friction_coulomb_nm`
//! and `τ₀ = torque_offset_nm` (the names of `flexarm identify --rig rigid`). `τ₀` is the
//! torque the command supplies against a constant bias; the simulator's `torque_offset_nm`
//! is the bias added at the joint (`J θ̈ = τ + τ_offset − …`), `−τ₀`, and the fit's start
//! takes it so. The regression
//! is linear in the parameters (Atkeson, An & Hollerbach 1986; Swevers, Verdonck & De
//! Schutter, "Dynamic model identification for industrial robots", IEEE CSM 2007):
//!
//! 1. one zero-phase low-pass `L` (Savitzky–Golay smoothing or a forward–backward
//!    Butterworth) applied to both `θ` and `τ`, then `θ̇`, `θ̈` by fourth-order central
//!    differences of `Lθ`: since `L` commutes with the linear terms, `Lτ = J (Lθ)¨ + b (Lθ)˙ +
//!    …` holds up to the differencing error. (Differentiating with the Savitzky–Golay
//!    derivative filters instead would put different low-passes on the two sides and bias
//!    `J` by percents once the motion has content near the filter's band edge.);
//! 2. a logged zero-order-hold command acts over the sample period after it: it is aligned to
//!    the sample instants as `½(τ_{k−1} + τ_k)` (optional);
//! 3. samples with `|θ̇|` below a threshold, or whose filter window straddles a velocity
//!    reversal, are dropped (the sign term is smeared there and stiction is not in the
//!    model), and the rest decimated so that regression rows are roughly independent;
//! 4. ordinary least squares with the covariance and identifiability of
//!    [`crate::stats::parameter_uncertainty`].
//!
//! Closed-loop logs (a position loop around the joint) work as they are: the regression uses
//! the torque actually commanded, whatever produced it.
//!
//! The regression is linear in the parameters, so it has no scale of its own: a 1 g·cm²
//! joint and a 100 kg linear axis are solved alike, and its estimates (with the data's speed
//! and torque scales, [`RigidFit::speed_rms`], [`RigidFit::torque_rms`]) are what the
//! output-error fit starts from and places its bounds around (`docs/rig-params.md`).

use serde::{Deserialize, Serialize};

use crate::error::{check_finite, check_same_len, IdentifyError, Result};
use crate::filter::{butterworth_filtfilt, derivatives_5pt, savitzky_golay};
use crate::stats::{fit_percent, linear_least_squares, CovarianceConfig, ParameterUncertainty};

/// Parameter names, in regression order.
pub const PARAM_NAMES: [&str; 4] = [
    "joint_inertia_kg_m2",
    "friction_viscous_nms",
    "friction_coulomb_nm",
    "torque_offset_nm",
];

/// How velocity and acceleration are obtained from sampled positions.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "method")]
pub enum Differentiation {
    /// Savitzky–Golay smoothing over `2 half_window + 1` samples, degree `poly_order` (≥ 2),
    /// then five-point differences.
    SavitzkyGolay {
        /// Half window in samples.
        half_window: usize,
        /// Polynomial degree.
        poly_order: usize,
    },
    /// Zero-phase Butterworth low-pass (even `order`) then five-point differences.
    Butterworth {
        /// Cutoff of the zero-phase filter in Hz (−6 dB point).
        cutoff_hz: f64,
        /// Filter order (2, 4, 6, 8).
        order: usize,
    },
}

/// Settings of [`fit_rigid_joint`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RigidConfig {
    /// Sample period of the log in seconds.
    pub sample_period_s: f64,
    /// Differentiation filter. Default: Savitzky–Golay, degree 3, half window 20 ms (the
    /// regression is exact for any common low-pass, so strong smoothing costs little bias
    /// while it suppresses the encoder noise that biases `J` toward zero).
    pub differentiation: Differentiation,
    /// Keep every `decimation`-th usable sample. Default: the SG half window (or
    /// `fs / (2 cutoff)`), about the filter's correlation length.
    pub decimation: usize,
    /// Samples with `|θ̇|` below this (rad/s or m/s) are dropped. `None`: 5 % of the RMS speed.
    pub min_speed: Option<f64>,
    /// Align a zero-order-hold torque command to the sample instants. Default true.
    pub zoh_torque: bool,
    /// Samples within this many samples of a slow one (`|θ̇| ≤ min_speed`: a reversal or a
    /// stick phase) are dropped: the filtered torque there mixes both signs of the Coulomb
    /// term, or static friction. Default: the filter's half length (SG half window + 1, or
    /// `fs / cutoff` for Butterworth).
    pub reversal_guard_samples: usize,
    /// Samples dropped at each end (filter edge effects). Default: two filter windows.
    pub edge_samples: usize,
    /// Covariance settings.
    pub covariance: CovarianceConfig,
}

impl RigidConfig {
    /// Defaults for a log sampled every `sample_period_s`.
    pub fn new(sample_period_s: f64) -> Result<Self> {
        if !(sample_period_s > 0.0 && sample_period_s.is_finite()) {
            return Err(IdentifyError::InvalidSetting {
                name: "sample_period_s",
                value: sample_period_s,
                reason: "must be positive and finite",
            });
        }
        let half_window = ((0.02 / sample_period_s).round() as usize).max(3);
        Ok(Self {
            sample_period_s,
            differentiation: Differentiation::SavitzkyGolay {
                half_window,
                poly_order: 3,
            },
            decimation: half_window,
            reversal_guard_samples: half_window + 1,
            min_speed: None,
            zoh_torque: true,
            edge_samples: 4 * half_window,
            covariance: CovarianceConfig::default(),
        })
    }

    /// Uses a zero-phase Butterworth differentiation; decimation and edges follow the cutoff.
    pub fn with_butterworth(mut self, cutoff_hz: f64, order: usize) -> Result<Self> {
        let fs = 1.0 / self.sample_period_s;
        if !(cutoff_hz > 0.0 && cutoff_hz < 0.5 * fs) {
            return Err(IdentifyError::InvalidSetting {
                name: "cutoff_hz",
                value: cutoff_hz,
                reason: "must lie between 0 and the Nyquist frequency",
            });
        }
        if !(2..=8).contains(&order) || order % 2 != 0 {
            return Err(IdentifyError::InvalidSetting {
                name: "order",
                value: order as f64,
                reason: "Butterworth order must be 2, 4, 6 or 8",
            });
        }
        self.differentiation = Differentiation::Butterworth { cutoff_hz, order };
        self.decimation = ((fs / (2.0 * cutoff_hz)).round() as usize).max(1);
        self.edge_samples = (3.0 * fs / cutoff_hz).ceil() as usize;
        self.reversal_guard_samples = (fs / cutoff_hz).ceil() as usize;
        Ok(self)
    }
}

/// Result of the inverse-dynamics regression.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RigidFit {
    /// `J` in kg m² (or kg for a linear axis).
    pub joint_inertia_kg_m2: f64,
    /// `b` in N m s/rad (N s/m).
    pub friction_viscous_nms: f64,
    /// `F_c` in N m (N).
    pub friction_coulomb_nm: f64,
    /// `τ₀` in N m (N): the command's share against a constant bias (the model's
    /// `torque_offset_nm`, a bias added at the joint, is `−τ₀`).
    pub torque_offset_nm: f64,
    /// Covariance, intervals and identifiability in [`PARAM_NAMES`] order.
    pub uncertainty: ParameterUncertainty,
    /// Fit % of the filtered torque on the regression rows.
    pub torque_fit_percent: f64,
    /// Regression rows used.
    pub rows: usize,
    /// Speed threshold applied.
    pub min_speed: f64,
    /// RMS of `θ̇` over the regression rows (rad/s or m/s): with the Coulomb level, the
    /// data's scale of the viscous coefficient (`F_c / θ̇_rms`).
    #[serde(default)]
    pub speed_rms: f64,
    /// RMS of the filtered torque over the regression rows (N m or N): the data's scale of
    /// the torque offset.
    #[serde(default)]
    pub torque_rms: f64,
}

impl RigidFit {
    /// `(name, 95 % interval)` pairs in [`PARAM_NAMES`] order (`None`: not identifiable), at
    /// the level of [`RigidConfig::covariance`].
    pub fn intervals(&self) -> [(&'static str, Option<(f64, f64)>); 4] {
        std::array::from_fn(|j| (PARAM_NAMES[j], self.uncertainty.intervals[j]))
    }

    /// `(name, value)` pairs in [`PARAM_NAMES`] order.
    pub fn params(&self) -> [(&'static str, f64); 4] {
        [
            (PARAM_NAMES[0], self.joint_inertia_kg_m2),
            (PARAM_NAMES[1], self.friction_viscous_nms),
            (PARAM_NAMES[2], self.friction_coulomb_nm),
            (PARAM_NAMES[3], self.torque_offset_nm),
        ]
    }
}

/// Filtered position derivatives and the equally filtered torque.
#[derive(Debug, Clone, PartialEq)]
pub struct FilteredSignals {
    /// `θ̇`.
    pub velocity: Vec<f64>,
    /// `θ̈`.
    pub acceleration: Vec<f64>,
    /// `τ` through the same low-pass (and ZOH alignment if enabled).
    pub torque: Vec<f64>,
}

/// Computes `θ̇`, `θ̈` and the filtered torque as [`fit_rigid_joint`] does.
pub fn filtered_signals(theta: &[f64], tau: &[f64], cfg: &RigidConfig) -> Result<FilteredSignals> {
    check_same_len("theta", theta, "tau", tau)?;
    check_finite("theta", theta)?;
    check_finite("tau", tau)?;
    let dt = cfg.sample_period_s;
    let tau_aligned: Vec<f64> = if cfg.zoh_torque {
        (0..tau.len())
            .map(|k| {
                if k == 0 {
                    tau[0]
                } else {
                    0.5 * (tau[k - 1] + tau[k])
                }
            })
            .collect()
    } else {
        tau.to_vec()
    };
    match cfg.differentiation {
        Differentiation::SavitzkyGolay {
            half_window,
            poly_order,
        } => {
            if poly_order < 2 {
                return Err(IdentifyError::InvalidSetting {
                    name: "poly_order",
                    value: poly_order as f64,
                    reason: "acceleration needs a polynomial of degree 2 or more",
                });
            }
            let th = savitzky_golay(theta, half_window, poly_order, 0, dt)?;
            let (velocity, acceleration) = derivatives_5pt(&th, dt);
            Ok(FilteredSignals {
                velocity,
                acceleration,
                torque: savitzky_golay(&tau_aligned, half_window, poly_order, 0, dt)?,
            })
        }
        Differentiation::Butterworth { cutoff_hz, order } => {
            let th = butterworth_filtfilt(theta, cutoff_hz, order, dt)?;
            let (velocity, acceleration) = derivatives_5pt(&th, dt);
            Ok(FilteredSignals {
                velocity,
                acceleration,
                torque: butterworth_filtfilt(&tau_aligned, cutoff_hz, order, dt)?,
            })
        }
    }
}

/// Inverse-dynamics least squares of a rigid joint from sampled `theta` (rad or m) and the
/// torque `tau` (N m or N) that drove it.
///
/// `Err` for input that can never be fitted (lengths, non-finite samples, too few moving
/// samples); a poorly excited but valid log returns a fit whose
/// [`ParameterUncertainty::identifiable`] says which parameters the data do not determine.
pub fn fit_rigid_joint(theta: &[f64], tau: &[f64], cfg: &RigidConfig) -> Result<RigidFit> {
    let (x, y, min_speed) = regression_rows(theta, tau, cfg)?;
    solve_rows(&x, &y, min_speed, &cfg.covariance)
}

/// [`fit_rigid_joint`] on several runs of one joint at once: every run's regression rows
/// (its own filter, speed threshold and reversal guard) stacked into one least squares.
/// A one-way slide (a torque ramp) cannot tell Coulomb friction from the offset on its own,
/// and a position loop that sticks at most reversals leaves few rows; together they can.
/// `min_speed` of the result is the largest threshold applied.
pub fn fit_rigid_joint_runs(runs: &[(&[f64], &[f64], RigidConfig)]) -> Result<RigidFit> {
    let (mut x, mut y, mut min_speed) = (Vec::new(), Vec::new(), 0.0f64);
    let mut covariance = None;
    for (theta, tau, cfg) in runs {
        let (xr, yr, ms) = regression_rows(theta, tau, cfg)?;
        x.extend(xr);
        y.extend(yr);
        min_speed = min_speed.max(ms);
        covariance.get_or_insert(&cfg.covariance);
    }
    let Some(covariance) = covariance else {
        return Err(IdentifyError::Underdetermined {
            what: "rigid-joint regression (no runs)",
            rows: 0,
            cols: 4,
        });
    };
    solve_rows(&x, &y, min_speed, covariance)
}

/// The regression rows `[θ̈, θ̇, sign θ̇, 1] → τ` of one run and the speed threshold used.
type Rows = (Vec<Vec<f64>>, Vec<f64>, f64);

fn regression_rows(theta: &[f64], tau: &[f64], cfg: &RigidConfig) -> Result<Rows> {
    if cfg.decimation == 0 {
        return Err(IdentifyError::InvalidSetting {
            name: "decimation",
            value: 0.0,
            reason: "must be at least 1",
        });
    }
    if theta.len() < 50 {
        return Err(IdentifyError::TooShort {
            name: "theta",
            len: theta.len(),
            min: 50,
        });
    }
    let sig = filtered_signals(theta, tau, cfg)?;
    let n = theta.len();
    let rms_speed = (sig.velocity.iter().map(|v| v * v).sum::<f64>() / n as f64).sqrt();
    let min_speed = cfg.min_speed.unwrap_or(0.05 * rms_speed);
    let edge = cfg.edge_samples.min(n / 4);
    // Mark the samples whose filter window reaches a slow sample (a reversal or a stick
    // phase): the filtered torque there mixes in friction the model does not describe.
    let g = cfg.reversal_guard_samples;
    let mut near_slow = vec![false; n];
    let mut last_slow: Option<usize> = None;
    // A fast reversal can jump across the slow band between two samples: count sign
    // changes as slow samples too.
    let slow = |k: usize| {
        sig.velocity[k].abs() <= min_speed
            || (k > 0 && sig.velocity[k].signum() != sig.velocity[k - 1].signum())
    };
    for k in 0..n {
        if slow(k) {
            last_slow = Some(k);
        }
        near_slow[k] = last_slow.is_some_and(|j| k - j <= g);
    }
    let mut next_slow: Option<usize> = None;
    for k in (0..n).rev() {
        if slow(k) || (k + 1 < n && slow(k + 1)) {
            next_slow = Some(k);
        }
        near_slow[k] |= next_slow.is_some_and(|j| j - k <= g);
    }
    let mut x = Vec::new();
    let mut y = Vec::new();
    let mut k = edge;
    while k < n - edge {
        let v = sig.velocity[k];
        if !near_slow[k] {
            x.push(vec![sig.acceleration[k], v, v.signum(), 1.0]);
            y.push(sig.torque[k]);
        }
        k += cfg.decimation;
    }
    Ok((x, y, min_speed))
}

fn solve_rows(
    x: &Vec<Vec<f64>>,
    y: &[f64],
    min_speed: f64,
    covariance: &CovarianceConfig,
) -> Result<RigidFit> {
    if y.len() < 10 {
        return Err(IdentifyError::Underdetermined {
            what: "rigid-joint regression (samples moving faster than min_speed)",
            rows: y.len(),
            cols: 4,
        });
    }
    let (beta, uncertainty) = linear_least_squares(x, y, covariance)?;
    let y_hat: Vec<f64> = x
        .iter()
        .map(|row| row.iter().zip(&beta).map(|(a, b)| a * b).sum())
        .collect();
    let rms = |v: &mut dyn Iterator<Item = f64>| {
        let (sum, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x * x, n + 1));
        (sum / n.max(1) as f64).sqrt()
    };
    Ok(RigidFit {
        joint_inertia_kg_m2: beta[0],
        friction_viscous_nms: beta[1],
        friction_coulomb_nm: beta[2],
        torque_offset_nm: beta[3],
        torque_fit_percent: fit_percent(y, &y_hat)?,
        rows: y.len(),
        min_speed,
        speed_rms: rms(&mut x.iter().map(|row| row[1])),
        torque_rms: rms(&mut y.iter().copied()),
        uncertainty,
    })
}

/// RMS of the velocity [`fit_rigid_joint`] differentiates from `theta` (the filter's edges
/// left out), in rad/s or m/s: the scale of a run's motion, whatever the joint's units.
pub fn speed_rms(theta: &[f64], cfg: &RigidConfig) -> Result<f64> {
    if theta.len() < 50 {
        return Err(IdentifyError::TooShort {
            name: "theta",
            len: theta.len(),
            min: 50,
        });
    }
    let zeros = vec![0.0; theta.len()];
    let sig = filtered_signals(theta, &zeros, cfg)?;
    let n = theta.len();
    let edge = cfg.edge_samples.min(n / 4);
    let v = &sig.velocity[edge..n - edge];
    Ok((v.iter().map(|x| x * x).sum::<f64>() / v.len().max(1) as f64).sqrt())
}
