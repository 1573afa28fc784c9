//! Sampled signals of one simulated run, in the roles of run-format.md, and their class.

use serde::{Deserialize, Serialize};

/// Signals at the controller samples `t_k = k T` (what was measured at `t_k` and the command
/// computed from it).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Trace {
    /// T in s.
    pub sample_period_s: f64,
    /// Sample times in s.
    pub t: Vec<f64>,
    /// Commanded torque in N·m (after the law, before D/A).
    pub tau_cmd: Vec<f64>,
    /// Joint angle in rad (as measured).
    pub theta: Vec<f64>,
    /// Joint velocity in rad/s (as measured).
    pub theta_dot: Vec<f64>,
    /// Measured contact force in N (empty when no sensor is in place).
    pub force: Vec<f64>,
    /// Tip displacement `l θ + Σ y_i(l) ν_i` in m (truth, not a run-format column).
    pub tip_m: Vec<f64>,
    /// Surface strain at the gauge, if known.
    pub strain: Option<Vec<f64>>,
    /// Whether tip and sensor were in contact at each sample (hybrid model only).
    pub in_contact: Option<Vec<bool>>,
    /// Number of impacts (contact events) during the run (hybrid model only).
    pub impacts: usize,
}

impl Trace {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.t.len()
    }
    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }
    /// Pre-allocated trace.
    pub fn with_capacity(n: usize, sample_period_s: f64, force: bool, strain: bool) -> Trace {
        Trace {
            sample_period_s,
            t: Vec::with_capacity(n),
            tau_cmd: Vec::with_capacity(n),
            theta: Vec::with_capacity(n),
            theta_dot: Vec::with_capacity(n),
            force: if force {
                Vec::with_capacity(n)
            } else {
                Vec::new()
            },
            tip_m: Vec::with_capacity(n),
            strain: if strain {
                Some(Vec::with_capacity(n))
            } else {
                None
            },
            in_contact: None,
            impacts: 0,
        }
    }
}

/// The run classes of cli.md.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RunClass {
    /// Settles: peak-to-peak force over the last window below 10 % of the reference, in contact.
    Stable,
    /// Persistent oscillation of steady amplitude.
    LimitCycle,
    /// The tip left the sensor (hybrid) or the locked model needs tension (f_c < 0) in the
    /// last window.
    ContactLoss,
    /// Growing oscillation or non-finite values.
    Divergent,
}

impl RunClass {
    /// The cli.md name.
    pub fn as_str(&self) -> &'static str {
        match self {
            RunClass::Stable => "stable",
            RunClass::LimitCycle => "limit_cycle",
            RunClass::ContactLoss => "contact_loss",
            RunClass::Divergent => "divergent",
        }
    }
}

/// The class of a run by [`crate::classify::classify_run`] with cli.md's settings over a
/// window of `window_s` (1 s in cli.md, at most half the run). `reference_n` is `|f_d|` for
/// closed loop or the final force level for open loop (at least 1e-3 N). A run without a
/// force is `stable` when its angle stays finite.
pub fn classify(trace: &Trace, reference_n: f64, window_s: f64) -> RunClass {
    if trace.force.is_empty() {
        return if trace.theta.iter().all(|v| v.is_finite()) {
            RunClass::Stable
        } else {
            RunClass::Divergent
        };
    }
    let s = crate::classify::ClassifySettings {
        window_s,
        ..Default::default()
    };
    crate::classify::classify_run(trace, reference_n, None, &s).class
}
