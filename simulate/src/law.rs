//! The explicit force law (Eq. 9), open-loop torque profiles, and the [`Law`] a simulator
//! runs each controller sample (a discrete controller from a run's metadata included,
//! [`crate::controller`]).

use crate::controller::{ControllerMemory, DiscreteController};
use crate::rng::Rng;
use serde::{Deserialize, Serialize};

/// Eq. 9 exactly as printed: `τ = K_f (f_c − f_d) − K_v θ̇ + l f_d`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ExplicitForce {
    /// Proportional gain K_f in N·m/N.
    pub kf: f64,
    /// Derivative (servo damping) gain K_v in N·m·s/rad.
    pub kv: f64,
    /// Desired contact force f_d in N.
    pub fd: f64,
    /// Link length l in m (feed-forward `l f_d`).
    pub length_m: f64,
}

impl ExplicitForce {
    /// The torque for a measured force and joint velocity.
    #[inline(always)]
    pub fn torque(&self, force_n: f64, theta_dot: f64) -> f64 {
        self.kf * (force_n - self.fd) - self.kv * theta_dot + self.length_m * self.fd
    }
}

/// An open-loop torque profile in N·m as a function of time.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum TorqueProfile {
    /// `torque_nm` from `start_s` on (0 before).
    Step {
        /// Step height in N·m.
        torque_nm: f64,
        /// Step time in s.
        start_s: f64,
    },
    /// Triangle: 0 → `peak_nm` linearly over `rise_s`, back to 0 over the next `rise_s`.
    Ramp {
        /// Peak torque in N·m.
        peak_nm: f64,
        /// Rise (and fall) time in s.
        rise_s: f64,
    },
    /// Samples at the controller rate (e.g. band-limited noise); 0 after the end.
    Samples {
        /// One value per controller sample, N·m.
        torque_nm: Vec<f64>,
    },
}

impl TorqueProfile {
    /// Torque at sample `k`, time `t_s`.
    #[inline]
    pub fn at(&self, k: usize, t_s: f64) -> f64 {
        match self {
            TorqueProfile::Step { torque_nm, start_s } => {
                if t_s + 1e-12 >= *start_s {
                    *torque_nm
                } else {
                    0.0
                }
            }
            TorqueProfile::Ramp { peak_nm, rise_s } => {
                if t_s <= *rise_s {
                    peak_nm * t_s / rise_s
                } else if t_s <= 2.0 * rise_s {
                    peak_nm * (2.0 * rise_s - t_s) / rise_s
                } else {
                    0.0
                }
            }
            TorqueProfile::Samples { torque_nm } => torque_nm.get(k).copied().unwrap_or(0.0),
        }
    }

    /// Band-limited white noise: a sum of equal-amplitude sinusoids on the frequency grid
    /// `1/duration` from `1/duration` to `bandwidth_hz` with random phases (flat spectrum up
    /// to the band edge, as the paper's "white noise with 100 Hz flat range"), scaled to
    /// standard deviation `std_nm`. Deterministic per seed.
    ///
    /// The samples cost O(n · n_f) (10⁷ operations for a 20 s run); a fit rebuilds the
    /// replay law of every free-motion run for each problem it sets up, so the last few
    /// profiles made are kept and handed out again (same arguments, same bits).
    pub fn band_limited_noise(
        std_nm: f64,
        bandwidth_hz: f64,
        duration_s: f64,
        sample_period_s: f64,
        seed: u64,
    ) -> Self {
        use std::sync::{Mutex, OnceLock};
        type Key = [u64; 5];
        type Memo = Mutex<Vec<(Key, Vec<f64>)>>;
        const KEEP: usize = 16;
        static MEMO: OnceLock<Memo> = OnceLock::new();
        let key: Key = [
            std_nm.to_bits(),
            bandwidth_hz.to_bits(),
            duration_s.to_bits(),
            sample_period_s.to_bits(),
            seed,
        ];
        let memo = MEMO.get_or_init(|| Mutex::new(Vec::new()));
        if let Ok(m) = memo.lock() {
            if let Some((_, v)) = m.iter().find(|(k, _)| *k == key) {
                return TorqueProfile::Samples {
                    torque_nm: v.clone(),
                };
            }
        }
        let out = Self::band_limited_noise_samples(
            std_nm,
            bandwidth_hz,
            duration_s,
            sample_period_s,
            seed,
        );
        if let Ok(mut m) = memo.lock() {
            if m.len() >= KEEP {
                m.remove(0);
            }
            m.push((key, out.clone()));
        }
        TorqueProfile::Samples { torque_nm: out }
    }

    fn band_limited_noise_samples(
        std_nm: f64,
        bandwidth_hz: f64,
        duration_s: f64,
        sample_period_s: f64,
        seed: u64,
    ) -> Vec<f64> {
        let n = (duration_s / sample_period_s).round() as usize;
        let df = 1.0 / duration_s.max(sample_period_s);
        let n_f = ((bandwidth_hz / df).floor() as usize).max(1);
        let mut rng = Rng::new(seed);
        let phases: Vec<f64> = (0..n_f)
            .map(|_| rng.uniform() * std::f64::consts::TAU)
            .collect();
        let amp = std_nm * (2.0 / n_f as f64).sqrt();
        let mut out = vec![0.0; n];
        for (i, ph) in phases.iter().enumerate() {
            let w = std::f64::consts::TAU * df * (i + 1) as f64 * sample_period_s;
            // Recurrence for sin(w k + ph) keeps this O(n n_f) without per-sample sin calls.
            let (s1, c1) = w.sin_cos();
            let (mut s, mut c) = ph.sin_cos();
            for (k, o) in out.iter_mut().enumerate() {
                *o += amp * s;
                let s_next = s * c1 + c * s1;
                c = c * c1 - s * s1;
                s = s_next;
                if k % 4096 == 4095 {
                    // Re-anchor to stop round-off drift of the recurrence.
                    let (sa, ca) = (w * (k + 1) as f64 + ph).sin_cos();
                    s = sa;
                    c = ca;
                }
            }
        }
        out
    }
}

/// What the controller does at each sample.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum Law {
    /// Open loop: a torque profile.
    OpenLoop {
        /// The profile.
        profile: TorqueProfile,
    },
    /// Eq. 9 from the first sample.
    Explicit {
        /// Gains.
        law: ExplicitForce,
    },
    /// Constant `preload_nm` until `switch_time_s`, then Eq. 9 (Fig. 11).
    HoldThenClose {
        /// Open-loop torque before the switch, N·m.
        preload_nm: f64,
        /// Switch time in s.
        switch_time_s: f64,
        /// Gains after the switch.
        law: ExplicitForce,
    },
    /// A torque profile plus a weak PD position loop `−k_p θ − k_d θ̇` that keeps the arm in
    /// range (free-motion excitation).
    PositionLoop {
        /// Excitation.
        profile: TorqueProfile,
        /// Position gain in N·m/rad.
        kp: f64,
        /// Velocity gain in N·m·s/rad.
        kd: f64,
    },
    /// A discrete linear controller `u = sat(C(z) (r − y))` (run metadata
    /// `controller = discrete`, [`crate::controller`]). It has memory: run it through
    /// [`Law::step`] with a [`Law::memory`] made at the start of the run.
    Discrete {
        /// The controller.
        controller: DiscreteController,
    },
}

/// What a [`Law`] remembers between samples of one run: nothing for the stateless laws, the
/// past errors and commands of a [`Law::Discrete`]. Made by [`Law::memory`] at the start of
/// every run, so replays of one law are independent and the law itself stays immutable (and
/// `Sync`: the identification problem caches and shares laws across threads).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LawMemory(Option<ControllerMemory>);

impl Law {
    /// Memory at rest for one run of this law (see [`LawMemory`]).
    pub fn memory(&self) -> LawMemory {
        match self {
            Law::Discrete { controller } => LawMemory(Some(controller.memory())),
            _ => LawMemory(None),
        }
    }

    /// Commanded torque at sample `k` (time `t_s`) from the measured force, angle and
    /// velocity, advancing the law's memory by one sample: what the simulators call once per
    /// controller sample, with `mem` from [`Law::memory`] at the start of the run.
    #[inline(always)]
    pub fn step(
        &self,
        mem: &mut LawMemory,
        k: usize,
        t_s: f64,
        force_n: f64,
        theta: f64,
        theta_dot: f64,
    ) -> f64 {
        match (self, &mut mem.0) {
            (Law::Discrete { controller }, Some(m)) => {
                controller.step(m, k, force_n, theta, theta_dot)
            }
            _ => self.torque(k, t_s, force_n, theta, theta_dot),
        }
    }

    /// Commanded torque at sample `k` (time `t_s`) from the measured force, angle and velocity,
    /// for the stateless laws. A [`Law::Discrete`] answers as a controller at rest (no past
    /// samples), i.e. only right at `k = 0`: in a loop use [`Law::step`].
    #[inline(always)]
    pub fn torque(&self, k: usize, t_s: f64, force_n: f64, theta: f64, theta_dot: f64) -> f64 {
        match self {
            Law::OpenLoop { profile } => profile.at(k, t_s),
            Law::Explicit { law } => law.torque(force_n, theta_dot),
            Law::HoldThenClose {
                preload_nm,
                switch_time_s,
                law,
            } => {
                if t_s + 1e-12 < *switch_time_s {
                    *preload_nm
                } else {
                    law.torque(force_n, theta_dot)
                }
            }
            Law::PositionLoop { profile, kp, kd } => {
                profile.at(k, t_s) - kp * theta - kd * theta_dot
            }
            Law::Discrete { controller } => {
                controller.step(&mut controller.memory(), k, force_n, theta, theta_dot)
            }
        }
    }
    /// The `controller` metadata value of run-format.md.
    pub fn controller(&self) -> &'static str {
        match self {
            Law::Explicit { .. } | Law::HoldThenClose { .. } => "explicit_force",
            Law::Discrete { .. } => crate::controller::DISCRETE,
            _ => "open_loop",
        }
    }
    /// The Eq. 9 gains, if the law uses them.
    pub fn explicit(&self) -> Option<&ExplicitForce> {
        match self {
            Law::Explicit { law } | Law::HoldThenClose { law, .. } => Some(law),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::TorqueProfile;

    /// The kept profiles are the same bits as a fresh computation, for repeated and
    /// interleaved arguments (more than the memo keeps).
    #[test]
    fn band_limited_noise_memo_returns_the_same_bits() {
        for round in 0..2 {
            for seed in 0..20u64 {
                let TorqueProfile::Samples { torque_nm: got } =
                    TorqueProfile::band_limited_noise(0.05, 100.0, 2.0, 1e-3, seed)
                else {
                    panic!("not samples");
                };
                let fresh = TorqueProfile::band_limited_noise_samples(0.05, 100.0, 2.0, 1e-3, seed);
                assert_eq!(got.len(), 2000);
                assert!(
                    got.iter()
                        .zip(&fresh)
                        .all(|(a, b)| a.to_bits() == b.to_bits()),
                    "round {round}, seed {seed}"
                );
            }
        }
    }
}
