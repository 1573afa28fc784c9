//! Experiment generators: the runs of run-format.md (`free_random`, `torque_ramp`, `step`,
//! `closed_loop`, `open_then_closed`) simulated on a model, as in-memory sampled signals plus
//! run metadata. Writing them to files is the caller's business (binary / datasets crate).

use crate::controller::DiscreteController;
use crate::error::{Result, SimError};
use crate::hybrid::{HybridOptions, HybridSim};
use crate::law::{ExplicitForce, Law, TorqueProfile};
use crate::model::ArmModel;
use crate::trace::Trace;
use serde::{Deserialize, Serialize};

/// The experiment kinds of run-format.md.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ExperimentKind {
    /// No sensor; band-limited white-noise torque (100 Hz flat, Fig. 6) with a weak PD
    /// position loop that keeps the arm in range.
    FreeRandom,
    /// No sensor; slow triangle torque ramp up and down (reveals breakaway).
    TorqueRamp,
    /// 1 N·m open-loop step from light contact (Fig. 7).
    Step,
    /// Eq. 9 from light contact (Fig. 9–10).
    ClosedLoop,
    /// 0.5 N·m held for 2 s, then Eq. 9 (Fig. 11).
    OpenThenClosed,
}

impl ExperimentKind {
    /// The run-format name.
    pub fn as_str(&self) -> &'static str {
        match self {
            ExperimentKind::FreeRandom => "free_random",
            ExperimentKind::TorqueRamp => "torque_ramp",
            ExperimentKind::Step => "step",
            ExperimentKind::ClosedLoop => "closed_loop",
            ExperimentKind::OpenThenClosed => "open_then_closed",
        }
    }
    /// All kinds.
    pub fn all() -> [ExperimentKind; 5] {
        [
            ExperimentKind::FreeRandom,
            ExperimentKind::TorqueRamp,
            ExperimentKind::Step,
            ExperimentKind::ClosedLoop,
            ExperimentKind::OpenThenClosed,
        ]
    }
    /// Whether the sensor is in front of the tip.
    pub fn contact(&self) -> bool {
        !matches!(
            self,
            ExperimentKind::FreeRandom | ExperimentKind::TorqueRamp
        )
    }
}

/// One experiment's settings; [`Experiment::new`] gives the defaults described on each kind.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Experiment {
    /// Which experiment.
    pub kind: ExperimentKind,
    /// Run length in s.
    pub duration_s: f64,
    /// Eq. 9 gains (closed_loop, open_then_closed).
    pub kf: f64,
    /// Eq. 9 K_v.
    pub kv: f64,
    /// Eq. 9 f_d in N.
    pub fd: f64,
    /// Step height (step) or ramp peak (torque_ramp) in N·m.
    pub torque_nm: f64,
    /// Held torque before the switch (open_then_closed) in N·m.
    pub preload_nm: f64,
    /// Switch time (open_then_closed) in s.
    pub switch_time_s: f64,
    /// Noise torque standard deviation (free_random) in N·m.
    pub noise_std_nm: f64,
    /// Noise band edge (free_random) in Hz.
    pub noise_bandwidth_hz: f64,
    /// Position-loop gains (free_random): N·m/rad and N·m·s/rad.
    pub position_kp: f64,
    /// Position-loop velocity gain.
    pub position_kd: f64,
    /// Seed of the excitation and the measurement noise.
    pub seed: u64,
}

impl Experiment {
    /// Defaults of a kind.
    pub fn new(kind: ExperimentKind) -> Experiment {
        let duration_s = match kind {
            ExperimentKind::FreeRandom | ExperimentKind::TorqueRamp => 10.0,
            ExperimentKind::Step => 1.0,
            ExperimentKind::ClosedLoop => 5.0,
            ExperimentKind::OpenThenClosed => 5.0,
        };
        Experiment {
            kind,
            duration_s,
            kf: 0.04,
            kv: 0.05,
            fd: 1.0,
            torque_nm: if kind == ExperimentKind::TorqueRamp {
                0.15
            } else {
                1.0
            },
            preload_nm: 0.5,
            switch_time_s: 2.0,
            noise_std_nm: 0.2,
            noise_bandwidth_hz: 100.0,
            position_kp: 2.0,
            position_kd: 0.02,
            seed: 1,
        }
    }

    /// The control law of this experiment for a model (link length for the feed-forward).
    pub fn law(&self, model: &ArmModel) -> Law {
        let ef = ExplicitForce {
            kf: self.kf,
            kv: self.kv,
            fd: self.fd,
            length_m: model.length_m,
        };
        match self.kind {
            ExperimentKind::FreeRandom => Law::PositionLoop {
                profile: TorqueProfile::band_limited_noise(
                    self.noise_std_nm,
                    self.noise_bandwidth_hz,
                    self.duration_s + model.sample_period_s,
                    model.sample_period_s,
                    self.seed,
                ),
                kp: self.position_kp,
                kd: self.position_kd,
            },
            ExperimentKind::TorqueRamp => Law::OpenLoop {
                profile: TorqueProfile::Ramp {
                    peak_nm: self.torque_nm,
                    rise_s: 0.5 * self.duration_s,
                },
            },
            ExperimentKind::Step => Law::OpenLoop {
                profile: TorqueProfile::Step {
                    torque_nm: self.torque_nm,
                    start_s: 0.0,
                },
            },
            ExperimentKind::ClosedLoop => Law::Explicit { law: ef },
            ExperimentKind::OpenThenClosed => Law::HoldThenClose {
                preload_nm: self.preload_nm,
                switch_time_s: self.switch_time_s,
                law: ef,
            },
        }
    }
}

/// A simulated run: signals in the run-format roles plus metadata.
#[derive(Debug, Clone, PartialEq)]
pub struct SimulatedRun {
    /// `# key: value` metadata of run-format.md, in order.
    pub metadata: Vec<(String, String)>,
    /// The signals.
    pub trace: Trace,
}

impl SimulatedRun {
    /// Metadata value by key.
    pub fn meta(&self, key: &str) -> Option<&str> {
        self.metadata
            .iter()
            .find(|(k, _)| k == key)
            .map(|(_, v)| v.as_str())
    }
}

/// Simulates one experiment on `model` with the hybrid simulator (every effect of the model
/// on; with none it is the linear model sample for sample).
pub fn run_experiment(
    model: &ArmModel,
    exp: &Experiment,
    run_id: &str,
    opts: HybridOptions,
) -> Result<SimulatedRun> {
    let contact = exp.kind.contact() && model.sensor.is_some();
    let law = exp.law(model);
    let n = (exp.duration_s / model.sample_period_s).round() as usize + 1;
    let mut sim = HybridSim::new(
        model,
        contact,
        HybridOptions {
            seed: exp.seed ^ 0x5eed,
            ..opts
        },
    )?;
    let trace = sim.run(&law, n, None)?;
    Ok(SimulatedRun {
        metadata: run_metadata(model, exp, &law, run_id, contact),
        trace,
    })
}

/// The run-format.md metadata of one simulated experiment (shared by the modal and the
/// finite-element generators).
pub(crate) fn run_metadata(
    model: &ArmModel,
    exp: &Experiment,
    law: &Law,
    run_id: &str,
    contact: bool,
) -> Vec<(String, String)> {
    let mut md: Vec<(String, String)> = vec![
        ("run_id".into(), run_id.to_string()),
        ("rig".into(), model.rig.clone()),
        ("experiment".into(), exp.kind.as_str().into()),
        (
            "sample_period_s".into(),
            format!("{}", model.sample_period_s),
        ),
        ("contact".into(), format!("{contact}")),
        ("controller".into(), law.controller().into()),
    ];
    if let Some(e) = law.explicit() {
        md.push(("kf".into(), format!("{}", e.kf)));
        md.push(("kv".into(), format!("{}", e.kv)));
        md.push(("f_d".into(), format!("{}", e.fd)));
    }
    if let Law::PositionLoop { kp, kd, .. } = law {
        // The position loop of the free tests (`controller` stays `open_loop`, the
        // run-format.md value for "no force loop"): its gains, and how the excitation was
        // made, so the run can be replayed in closed loop ([`replay_law_with`]). Extra keys,
        // kept and passed through by every reader (run-format.md "unknown keys").
        md.push(("position_kp".into(), format!("{kp}")));
        md.push(("position_kd".into(), format!("{kd}")));
        md.push(("excitation".into(), "band_limited_noise".into()));
        md.push(("excitation_std_nm".into(), format!("{}", exp.noise_std_nm)));
        md.push((
            "excitation_bandwidth_hz".into(),
            format!("{}", exp.noise_bandwidth_hz),
        ));
        md.push((
            "excitation_duration_s".into(),
            format!("{}", exp.duration_s + model.sample_period_s),
        ));
        md.push(("excitation_seed".into(), format!("{}", exp.seed)));
    }
    if exp.kind == ExperimentKind::OpenThenClosed {
        md.push(("switch_time_s".into(), format!("{}", exp.switch_time_s)));
        md.push(("preload_nm".into(), format!("{}", exp.preload_nm)));
    }
    if let Law::Discrete { controller } = law {
        // `controller` itself is pushed above
        md.extend(controller.metadata().into_iter().skip(1));
    }
    if let Some((x, _)) = &model.strain_gain {
        md.push(("strain_x_m".into(), format!("{x}")));
    }
    md
}

/// What a run's metadata says about how to replay it: the law (Eq. 9 with the logged gains,
/// hold-then-close, or the logged torque as an open-loop profile) and whether the sensor was
/// in front of the tip. Keys of run-format.md: `controller`, `kf`, `kv`, `f_d`,
/// `switch_time_s`, `preload_nm`, `contact`. Unknown or missing Eq. 9 values fall back to the
/// open-loop replay of `tau_cmd`. A `controller = discrete` run is replayed with its own loop
/// when its reference is a constant; one whose reference is a logged column needs that
/// column ([`replay_law_for`]) and is an error here, as is any invalid `controller_*` key.
pub fn replay_law(
    metadata: &[(String, String)],
    length_m: f64,
    tau_cmd: &[f64],
) -> Result<(Law, bool)> {
    replay_law_with(metadata, length_m, tau_cmd, None, None)
}

/// A logged run's signals that its replay law may be built from ([`replay_law_for`]).
#[derive(Debug, Clone, Copy)]
pub struct RunSignals<'a> {
    /// Run metadata, `(key, value)`.
    pub metadata: &'a [(String, String)],
    /// Logged command, N·m (or the rig's unit).
    pub tau_cmd: &'a [f64],
    /// Logged joint angle, if any.
    pub theta: Option<&'a [f64]>,
    /// Logged joint velocity, if any.
    pub theta_dot: Option<&'a [f64]>,
    /// Logged force, if any.
    pub force: Option<&'a [f64]>,
    /// Further named columns (e.g. a discrete controller's reference column).
    pub columns: &'a [(String, Vec<f64>)],
}

impl<'a> RunSignals<'a> {
    /// Just metadata and command.
    pub fn new(metadata: &'a [(String, String)], tau_cmd: &'a [f64]) -> Self {
        RunSignals {
            metadata,
            tau_cmd,
            theta: None,
            theta_dot: None,
            force: None,
            columns: &[],
        }
    }

    /// A column by name: the further columns, then the canonical roles (`tau_cmd`, `theta`,
    /// `theta_dot`, `force`).
    pub fn column(&self, name: &str) -> Option<&'a [f64]> {
        if let Some((_, v)) = self.columns.iter().find(|(n, _)| n == name) {
            return Some(v.as_slice());
        }
        match name {
            "tau_cmd" => Some(self.tau_cmd),
            "theta" => self.theta,
            "theta_dot" => self.theta_dot,
            "force" => self.force,
            _ => None,
        }
    }
}

/// As [`replay_law_with`], from a run's signals including further named columns: a run with
/// `controller = discrete` ([`crate::controller`]: `controller_num`/`controller_den` or
/// `controller_a`..`controller_d`, `controller_reference`, `controller_feedback`,
/// `controller_output_min/max`) is replayed as [`Law::Discrete`] around the simulated plant,
/// its reference read from the named column. Invalid `controller_*` metadata is an error
/// naming the key (never a silent open-loop replay); so is a `controller_*` key on a run whose
/// `controller` is not `discrete` (a misspelt controller would otherwise replay open loop).
pub fn replay_law_for(length_m: f64, s: &RunSignals<'_>) -> Result<(Law, bool)> {
    let get = |k: &str| {
        s.metadata
            .iter()
            .find(|(key, _)| key == k)
            .map(|(_, v)| v.trim())
    };
    let controller = get("controller");
    if controller == Some(crate::controller::DISCRETE) {
        let c = DiscreteController::from_metadata(s.metadata, &|name: &str| {
            s.column(name).map(<[f64]>::to_vec)
        })?;
        let contact = get("contact")
            .map(|v| v.eq_ignore_ascii_case("true"))
            .unwrap_or(false);
        return Ok((Law::Discrete { controller: c }, contact));
    }
    if let Some((k, v)) = s
        .metadata
        .iter()
        .find(|(k, _)| k.starts_with("controller_"))
    {
        return Err(SimError::BadController {
            key: k.clone(),
            value: v.clone(),
            reason: format!(
                "given, but `controller` is `{}`, not `{}`",
                controller.unwrap_or(""),
                crate::controller::DISCRETE
            ),
        });
    }
    Ok(replay_law_with_inner(
        s.metadata,
        length_m,
        s.tau_cmd,
        s.theta,
        s.theta_dot,
    ))
}

/// As [`replay_law`], and also the position loop of the free tests: with metadata
/// `position_kp`, `position_kd` (N·m/rad, N·m·s/rad) the run is replayed as
/// [`Law::PositionLoop`] around the simulated plant. Its excitation is regenerated from
/// `excitation = band_limited_noise` with `excitation_std_nm`, `excitation_bandwidth_hz`,
/// `excitation_duration_s`, `excitation_seed` and `sample_period_s` when those are logged,
/// else reconstructed from the log itself as `r = τ_cmd + k_p θ + k_d θ̇` (the controller's
/// own measured inputs; needs `theta` and, when `k_d ≠ 0`, `theta_dot`). Without either the
/// run falls back to the open-loop replay of `tau_cmd`. Discrete controllers as in
/// [`replay_law_for`] (their reference may be `theta`, or a constant, here).
pub fn replay_law_with(
    metadata: &[(String, String)],
    length_m: f64,
    tau_cmd: &[f64],
    theta: Option<&[f64]>,
    theta_dot: Option<&[f64]>,
) -> Result<(Law, bool)> {
    replay_law_for(
        length_m,
        &RunSignals {
            theta,
            theta_dot,
            ..RunSignals::new(metadata, tau_cmd)
        },
    )
}

fn replay_law_with_inner(
    metadata: &[(String, String)],
    length_m: f64,
    tau_cmd: &[f64],
    theta: Option<&[f64]>,
    theta_dot: Option<&[f64]>,
) -> (Law, bool) {
    let get = |k: &str| {
        metadata
            .iter()
            .find(|(key, _)| key == k)
            .map(|(_, v)| v.trim())
    };
    let num = |k: &str| {
        get(k)
            .and_then(|v| v.parse::<f64>().ok())
            .filter(|v| v.is_finite())
    };
    let contact = get("contact")
        .map(|v| v.eq_ignore_ascii_case("true"))
        .unwrap_or(false);
    let open = Law::OpenLoop {
        profile: TorqueProfile::Samples {
            torque_nm: tau_cmd.to_vec(),
        },
    };
    if get("controller") != Some("explicit_force") {
        let (Some(kp), Some(kd)) = (num("position_kp"), num("position_kd")) else {
            return (open, contact);
        };
        let regenerated = match (
            get("excitation"),
            num("excitation_std_nm"),
            num("excitation_bandwidth_hz"),
            num("excitation_duration_s"),
            get("excitation_seed").and_then(|v| v.parse::<u64>().ok()),
            num("sample_period_s").filter(|t| *t > 0.0),
        ) {
            (Some("band_limited_noise"), Some(sd), Some(bw), Some(dur), Some(seed), Some(ts))
                if sd >= 0.0 && bw > 0.0 && dur > 0.0 =>
            {
                Some(TorqueProfile::band_limited_noise(sd, bw, dur, ts, seed))
            }
            _ => None,
        };
        let profile = match regenerated {
            Some(p) => Some(p),
            None => match (theta, theta_dot) {
                (Some(th), thd) if th.len() == tau_cmd.len() => {
                    let thd_ok = thd.filter(|v| v.len() == tau_cmd.len());
                    if kd != 0.0 && thd_ok.is_none() {
                        None
                    } else {
                        Some(TorqueProfile::Samples {
                            torque_nm: (0..tau_cmd.len())
                                .map(|k| {
                                    tau_cmd[k]
                                        + kp * th[k]
                                        + thd_ok.map(|v| kd * v[k]).unwrap_or(0.0)
                                })
                                .collect(),
                        })
                    }
                }
                _ => None,
            },
        };
        return match profile {
            Some(profile) => (Law::PositionLoop { profile, kp, kd }, contact),
            None => (open, contact),
        };
    }
    let (Some(kf), Some(kv), Some(fd)) = (num("kf"), num("kv"), num("f_d")) else {
        return (open, contact);
    };
    let law = ExplicitForce {
        kf,
        kv,
        fd,
        length_m,
    };
    match (num("switch_time_s"), num("preload_nm")) {
        (Some(switch_time_s), Some(preload_nm)) => (
            Law::HoldThenClose {
                preload_nm,
                switch_time_s,
                law,
            },
            contact,
        ),
        _ => (Law::Explicit { law }, contact),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{ModeSource, Rig};

    #[test]
    fn replay_law_from_generated_metadata_reproduces_the_run() {
        let rig = Rig::paper();
        let m = ArmModel::from_rig(&rig, ModeSource::Table, None)
            .unwrap()
            .as_measured(&rig)
            .unwrap();
        for kind in [
            ExperimentKind::ClosedLoop,
            ExperimentKind::OpenThenClosed,
            ExperimentKind::Step,
            ExperimentKind::FreeRandom,
        ] {
            let e = Experiment::new(kind);
            let r = run_experiment(&m, &e, "x", HybridOptions::default()).unwrap();
            let (law, contact) = replay_law(&r.metadata, m.length_m, &r.trace.tau_cmd).unwrap();
            assert_eq!(contact, kind.contact());
            let mut sim = HybridSim::new(
                &m,
                contact,
                HybridOptions {
                    seed: e.seed ^ 0x5eed,
                    ..Default::default()
                },
            )
            .unwrap();
            let again = sim.run(&law, r.trace.len(), None).unwrap();
            assert_eq!(again.tau_cmd, r.trace.tau_cmd, "{kind:?}");
            assert_eq!(again.force, r.trace.force, "{kind:?}");
        }
    }

    #[test]
    fn position_loop_replays_from_its_gains_and_the_log_alone() {
        let rig = Rig::paper();
        let m = ArmModel::from_rig(&rig, ModeSource::Table, None)
            .unwrap()
            .as_measured(&rig)
            .unwrap();
        let mut e = Experiment::new(ExperimentKind::FreeRandom);
        e.duration_s = 2.0;
        let r = run_experiment(&m, &e, "x", HybridOptions::default()).unwrap();
        // Without the excitation keys: r = τ + kp θ + kd θ̇ from the logged signals.
        let md: Vec<(String, String)> = r
            .metadata
            .iter()
            .filter(|(k, _)| !k.starts_with("excitation"))
            .cloned()
            .collect();
        let (law, contact) = replay_law_with(
            &md,
            m.length_m,
            &r.trace.tau_cmd,
            Some(&r.trace.theta),
            Some(&r.trace.theta_dot),
        )
        .unwrap();
        assert!(!contact);
        assert!(matches!(law, Law::PositionLoop { .. }), "{law:?}");
        let mut sim = HybridSim::new(
            &m,
            false,
            HybridOptions {
                seed: e.seed ^ 0x5eed,
                ..Default::default()
            },
        )
        .unwrap();
        let again = sim.run(&law, r.trace.len(), None).unwrap();
        let worst = again
            .tau_cmd
            .iter()
            .zip(&r.trace.tau_cmd)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(worst < 1e-9, "replayed torque differs by {worst}");
        // Without gains: open-loop replay.
        let md: Vec<(String, String)> = md
            .into_iter()
            .filter(|(k, _)| !k.starts_with("position_"))
            .collect();
        let (law, _) = replay_law_with(&md, m.length_m, &r.trace.tau_cmd, None, None).unwrap();
        assert!(matches!(law, Law::OpenLoop { .. }));
    }

    /// A PD-like discrete controller around the free arm (TF form), its reference a column.
    fn discrete_run(n: usize) -> (ArmModel, Law, Vec<(String, Vec<f64>)>, Trace) {
        let rig = Rig::paper();
        let m = ArmModel::from_rig(&rig, ModeSource::Table, None).unwrap();
        let TorqueProfile::Samples { torque_nm: r } =
            TorqueProfile::band_limited_noise(0.05, 20.0, n as f64 * 1e-3, 1e-3, 3)
        else {
            unreachable!()
        };
        let controller = DiscreteController::transfer_function(
            vec![2.5, -2.2],
            vec![1.0, -0.6],
            crate::controller::Reference::Column {
                name: "r".into(),
                samples: r.clone(),
            },
            crate::controller::Feedback::Theta,
        )
        .unwrap()
        .with_limits(Some(-0.1), Some(0.1))
        .unwrap();
        let law = Law::Discrete { controller };
        let mut sim = HybridSim::new(&m, false, HybridOptions::default()).unwrap();
        let tr = sim.run(&law, n, None).unwrap();
        (m, law, vec![("r".to_string(), r)], tr)
    }

    #[test]
    fn discrete_controller_replays_from_its_metadata_and_the_reference_column() {
        let (m, law, cols, tr) = discrete_run(3000);
        let Law::Discrete { controller } = &law else {
            unreachable!()
        };
        let peak = tr.tau_cmd.iter().fold(0.0f64, |m, u| m.max(u.abs()));
        let held = tr.tau_cmd.iter().filter(|u| u.abs() == 0.1).count();
        assert!(
            held > 10 && held < tr.len() / 5,
            "saturates: {held} held, peak {peak}"
        );
        let mut md = controller.metadata();
        md.push(("contact".into(), "false".into()));
        let (again, contact) = replay_law_for(
            m.length_m,
            &RunSignals {
                theta: Some(&tr.theta),
                columns: &cols,
                ..RunSignals::new(&md, &tr.tau_cmd)
            },
        )
        .unwrap();
        assert!(!contact);
        assert_eq!(again, law);
        // The linear simulator runs the same law sample for sample (its memory too).
        let d = m
            .discretize(crate::Configuration::Free, m.sample_period_s)
            .unwrap();
        let lin = crate::linear::simulate_discrete(&d, &again, tr.len(), None);
        let worst = lin
            .tau_cmd
            .iter()
            .zip(&tr.tau_cmd)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(worst < 1e-9, "linear vs hybrid command differs by {worst}");
        // Errors name the key: a missing reference column, a misspelt controller.
        let err = replay_law_for(m.length_m, &RunSignals::new(&md, &tr.tau_cmd))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("controller_reference") && err.contains("no such column"),
            "{err}"
        );
        let md2: Vec<(String, String)> = md
            .iter()
            .map(|(k, v)| {
                if k == "controller" {
                    (k.clone(), "discret".to_string())
                } else {
                    (k.clone(), v.clone())
                }
            })
            .collect();
        let err = replay_law_for(m.length_m, &RunSignals::new(&md2, &tr.tau_cmd))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("controller_") && err.contains("`discret`"),
            "{err}"
        );
    }
}
