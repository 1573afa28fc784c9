//! The one model type: the modal link plus switchable effects.
//!
//! [`ArmModel`] holds the physics of one rig: link modal data (Table 2 or the solver), hub,
//! sensor, and a set of [`Effects`], each off by default. The locked-contact model of Eq. 6 is
//! this model with no effects and the sensor in place; the free-motion model of Appendix A is
//! this model with no sensor in front of the tip. Everything else (the linear state space
//! of Eq. 7, its zero-order hold Eq. 8, the hybrid simulator) is derived from it.

use crate::error::{Result, SimError};
use crate::linalg;
use crate::modes::{self, ModalData};
use crate::rig::{Rig, SignalChain};
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

/// Where the modal data comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ModeSource {
    /// The rig's tabulated data as given (Table 2 for `paper`).
    Table,
    /// Solved from beam and hub through Eq. 2.
    Solve,
}

/// The force sensor as a lumped mass-spring.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SensorModel {
    /// m_s in kg.
    pub mass_kg: f64,
    /// k_s in N/m.
    pub stiffness_n_per_m: f64,
}

/// Unilateral contact between tip and sensor (effect `contact_separation`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ContactSeparation {
    /// Gap between tip and unloaded sensor at θ = 0, ν = 0 in m (negative: preload by
    /// interference). 0 is light contact.
    pub gap_m: f64,
    /// Newton coefficient of restitution of an impact, in [0, 1].
    pub restitution: f64,
    /// Damping ratio of the free sensor's own oscillation.
    pub sensor_zeta: f64,
}

/// Joint friction (effect `joint_friction`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JointFriction {
    /// Breakaway (static) torque in N·m: the joint sticks while the torque needed to hold it
    /// stays at or below this.
    pub static_nm: f64,
    /// Coulomb (sliding) torque in N·m, ≤ `static_nm`.
    pub coulomb_nm: f64,
    /// Viscous coefficient in N·m·s/rad.
    pub viscous_nms: f64,
    /// Breakaway level in the negative direction when it differs (N·m, ≥ its Coulomb
    /// level); `None`: `static_nm` both ways (then `static_nm` and `coulomb_nm` are the
    /// positive-direction levels only when these are set).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub static_neg_nm: Option<f64>,
    /// Coulomb level in the negative direction when it differs (N·m); `None`: `coulomb_nm`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub coulomb_neg_nm: Option<f64>,
}

impl JointFriction {
    /// Symmetric friction.
    pub fn symmetric(static_nm: f64, coulomb_nm: f64, viscous_nms: f64) -> JointFriction {
        JointFriction {
            static_nm,
            coulomb_nm,
            viscous_nms,
            static_neg_nm: None,
            coulomb_neg_nm: None,
        }
    }
    /// Whether the levels differ per direction (the negative ones are set).
    pub fn asymmetric(&self) -> bool {
        self.static_neg_nm.is_some() || self.coulomb_neg_nm.is_some()
    }
    /// Breakaway level resisting motion in the positive direction, N·m.
    pub fn static_pos(&self) -> f64 {
        self.static_nm
    }
    /// Breakaway level resisting motion in the negative direction, N·m.
    pub fn static_neg(&self) -> f64 {
        self.static_neg_nm.unwrap_or(self.static_nm)
    }
    /// Coulomb level while slipping in the positive direction, N·m.
    pub fn coulomb_pos(&self) -> f64 {
        self.coulomb_nm
    }
    /// Coulomb level while slipping in the negative direction, N·m.
    pub fn coulomb_neg(&self) -> f64 {
        self.coulomb_neg_nm.unwrap_or(self.coulomb_nm)
    }
    /// The first direction whose Coulomb level is above its breakaway level, as (the Coulomb
    /// parameter's name, Coulomb, breakaway); `None` when static ≥ Coulomb both ways.
    pub fn coulomb_above_breakaway(&self) -> Option<(&'static str, f64, f64)> {
        [
            ("friction_coulomb_nm", self.coulomb_pos(), self.static_pos()),
            (
                "friction_coulomb_neg_nm",
                self.coulomb_neg(),
                self.static_neg(),
            ),
        ]
        .into_iter()
        .find(|(_, c, s)| c > s)
    }
}

/// Low-pass dynamics of the force measurement (effect `sensor_filter`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SensorFilter {
    /// Cut-off in Hz (1600 on the paper's rig).
    pub cutoff_hz: f64,
    /// Order 1 (first-order lag) or 2 (Butterworth).
    pub order: u8,
}

/// Measurement chain: quantisation (Fig. 4) and Gaussian noise, each switchable.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Measurement {
    /// Quantise the torque command to D/A counts and the measurements to A/D / encoder counts.
    pub quantize: bool,
    /// Standard deviation of force noise in N (0: none).
    pub force_noise_n: f64,
    /// Standard deviation of angle noise in rad.
    pub theta_noise_rad: f64,
    /// Standard deviation of velocity noise in rad/s.
    pub theta_dot_noise_rad_s: f64,
    /// Standard deviation of strain noise (dimensionless).
    pub strain_noise: f64,
}

impl Measurement {
    /// True when nothing is added to the measurements.
    pub fn is_ideal(&self) -> bool {
        !self.quantize
            && self.force_noise_n == 0.0
            && self.theta_noise_rad == 0.0
            && self.theta_dot_noise_rad_s == 0.0
            && self.strain_noise == 0.0
    }
}

/// The switchable effects; all off by default.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Effects {
    /// Sensor as its own mass-spring with unilateral contact and impacts.
    pub contact_separation: Option<ContactSeparation>,
    /// Static/Coulomb friction with true stick, plus viscous.
    pub joint_friction: Option<JointFriction>,
    /// Damping ratio per mode.
    pub modal_damping: Option<Vec<f64>>,
    /// Delay between command and torque in s.
    pub actuation_delay_s: Option<f64>,
    /// Low-pass dynamics of the force measurement.
    pub sensor_filter: Option<SensorFilter>,
    /// Number of extra modes (from the mode solver) beyond the base model.
    pub unmodeled_modes: usize,
    /// Actuator torque limit in N·m.
    pub torque_saturation_nm: Option<f64>,
    /// The consistent formulation (effect `hub_root_coupling`): the hub's inertia, the motor
    /// torque, the joint friction and the measured hub angle and rate act on the beam's root
    /// slope `θ + Σ y_i'(0) ν_i` instead of on θ alone. The hub-inertia mode shapes of Eq. 2
    /// already contain the hub's motion; the paper's Appendix A couples the hub to θ again
    /// (`../shared/seed/NOTES.md`, item 5; Barbieri and Özgüner, ASME J. Dyn. Sys. Meas.
    /// Control 110, 1988). Off: the paper's formulation.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub hub_root_coupling: bool,
}

impl Effects {
    /// Names of the effects that are on (names of `cli.md`).
    pub fn names(&self) -> Vec<&'static str> {
        let mut v = Vec::new();
        if self.contact_separation.is_some() {
            v.push("contact_separation");
        }
        if self.joint_friction.is_some() {
            v.push("joint_friction");
        }
        if self.modal_damping.is_some() {
            v.push("modal_damping");
        }
        if self.actuation_delay_s.is_some() {
            v.push("actuation_delay");
        }
        if self.sensor_filter.is_some() {
            v.push("sensor_filter");
        }
        if self.unmodeled_modes > 0 {
            v.push("unmodeled_mode");
        }
        if self.torque_saturation_nm.is_some() {
            v.push("torque_saturation");
        }
        if self.hub_root_coupling {
            v.push("hub_root_coupling");
        }
        v
    }
    /// True when no effect is on.
    pub fn is_empty(&self) -> bool {
        self.names().is_empty()
    }
}

/// The arm model: modal link, hub, sensor, effects and measurement chain.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ArmModel {
    /// Rig name (for run metadata).
    pub rig: String,
    /// Link length l in m (0 for a rigid joint without a tip).
    pub length_m: f64,
    /// Hub (joint) inertia I_h in kg·m².
    pub hub_inertia_kg_m2: f64,
    /// Modal data of the link (no modes for a rigid joint).
    pub modal: ModalData,
    /// Force sensor, if the rig has one.
    pub sensor: Option<SensorModel>,
    /// Controller sample period T in s.
    pub sample_period_s: f64,
    /// Strain gauge: position x in m and `(h/2) y_i''(x)` per mode, if known.
    pub strain_gain: Option<(f64, Vec<f64>)>,
    /// Constant torque bias added at the joint in N·m (the `rigid` rig's `torque_offset_nm`).
    pub torque_offset_nm: f64,
    /// Gain from the logged command to the joint torque (N·m per command unit) where the rig
    /// states one (`command_gain` in the rig file, a fitted parameter); `None`: 1, the
    /// command is the torque. It multiplies the command after its D/A quantisation and before
    /// the torque limit.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub command_gain: Option<f64>,
    /// Switchable effects.
    pub effects: Effects,
    /// Measurement chain.
    pub measurement: Measurement,
    /// Fig. 4 signal chain, if the rig has one.
    pub chain: Option<SignalChain>,
    /// Rig's sensor filter cut-off (used when `sensor_filter` is switched on without a value).
    pub rig_filter_hz: Option<f64>,
    /// Rig's torque limit (used when `torque_saturation` is switched on without a value).
    pub rig_torque_limit_nm: Option<f64>,
    /// The rig file's parameter starts and bounds (`[params.NAME]`), which
    /// [`crate::ParamSet::from_model`] puts in place of the relative bounds.
    #[serde(default, skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub param_specs: std::collections::BTreeMap<String, crate::rig::ParamSpec>,
    /// The rig's beam, whose Eq. 2 shapes the mode-shape constants follow when the hub
    /// inertia is changed ([`crate::hub_shapes`]); `None` (no beam, or a rig with a
    /// `command_gain`): they stay as built.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shape_beam: Option<crate::rig::Beam>,
}

/// Which mechanical configuration the linear matrices describe.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Configuration {
    /// Tip locked to the sensor (Eq. 6): coordinates (θ, ν₁..νₙ).
    Locked,
    /// Free motion, nothing at the tip (Appendix A): coordinates (θ, ν₁..νₙ).
    Free,
}

/// A continuous linear state space `ẋ = A x + B τ`, `x = (q, q̇)` (Eq. 7).
#[derive(Debug, Clone, PartialEq)]
pub struct StateSpace {
    /// Number of generalized coordinates (state is 2× this).
    pub n_q: usize,
    /// A (row-major, 2n_q × 2n_q).
    pub a: Vec<f64>,
    /// B (2n_q).
    pub b: Vec<f64>,
    /// Contact force row H (Eq. 7, zero in free motion).
    pub h_force: Vec<f64>,
    /// Tip displacement row `l θ + Σ y_i(l) ν_i`.
    pub h_tip: Vec<f64>,
    /// Strain row `(h/2) Σ y_i''(x_g) ν_i`, if the gauge is known.
    pub h_strain: Option<Vec<f64>>,
    /// Measured hub angle (encoder) row: `θ` in the paper's formulation, the root slope
    /// `θ + Σ y_i'(0) ν_i` with `hub_root_coupling`.
    pub h_theta: Vec<f64>,
    /// Measured hub rate (tachometer) row: the hub angle's row on the velocity half.
    pub h_theta_dot: Vec<f64>,
}

/// Eq. 8: `x_{k+1} = Φ x_k + Γ u_k`, `y_k = H x_k`.
#[derive(Debug, Clone, PartialEq)]
pub struct Discrete {
    /// T in s.
    pub sample_period_s: f64,
    /// The continuous system it came from.
    pub continuous: StateSpace,
    /// Φ (row-major).
    pub phi: Vec<f64>,
    /// Γ.
    pub gamma: Vec<f64>,
}

impl Discrete {
    /// Zero-order hold (Eq. 8) of a continuous state space at `sample_period_s` (> 0).
    pub fn of(continuous: StateSpace, sample_period_s: f64) -> Result<Discrete> {
        if !(sample_period_s.is_finite() && sample_period_s > 0.0) {
            return Err(SimError::InvalidInput {
                what: "sample_period_s",
                value: sample_period_s,
                reason: "must be > 0",
            });
        }
        let nx = 2 * continuous.n_q;
        let (phi, gamma) = linalg::zoh(&continuous.a, &continuous.b, nx, 1, sample_period_s);
        Ok(Discrete {
            sample_period_s,
            continuous,
            phi,
            gamma,
        })
    }

    /// State dimension.
    pub fn n_x(&self) -> usize {
        2 * self.continuous.n_q
    }
    /// Φ as a matrix.
    pub fn phi_matrix(&self) -> DMatrix<f64> {
        linalg::from_flat(&self.phi, self.n_x(), self.n_x())
    }
}

impl ArmModel {
    /// Builds the model of a rig with its modal data from `source` (n modes from the table, or
    /// `n_modes` solved), no effects, ideal measurements.
    pub fn from_rig(rig: &Rig, source: ModeSource, n_modes: Option<usize>) -> Result<ArmModel> {
        // The caller's count, else the rig file's.
        let n_modes = n_modes.or(rig.n_modes);
        let (length_m, modal) = match &rig.beam {
            None => (0.0, ModalData::rigid(0.0)),
            Some(beam) => {
                let modal = match source {
                    ModeSource::Table => {
                        let t = rig.modal_table.as_ref().ok_or(SimError::MissingRigData {
                            rig: rig.name.clone(),
                            what: "modal table",
                        })?;
                        let md = ModalData::from_table(t);
                        match n_modes {
                            Some(n) if n > md.n_modes() => {
                                return Err(SimError::InvalidInput {
                                    what: "n_modes",
                                    value: n as f64,
                                    reason: "more modes than the table has (use --modes solve)",
                                })
                            }
                            Some(n) => md.truncated(n),
                            None => md,
                        }
                    }
                    ModeSource::Solve => {
                        modes::solve_modes(beam, rig.hub_inertia_kg_m2, n_modes.unwrap_or(2))?
                    }
                };
                (beam.length_m, modal)
            }
        };
        let mut model = ArmModel {
            rig: rig.name.clone(),
            length_m,
            hub_inertia_kg_m2: rig.hub_inertia_kg_m2,
            modal,
            sensor: rig.sensor.as_ref().map(|s| SensorModel {
                mass_kg: s.mass_kg,
                stiffness_n_per_m: s.stiffness_n_per_m,
            }),
            sample_period_s: rig.sample_period_s,
            strain_gain: None,
            torque_offset_nm: 0.0,
            command_gain: rig.command_gain,
            effects: Effects {
                hub_root_coupling: rig.formulation == crate::rig::Formulation::Consistent,
                ..Effects::default()
            },
            measurement: Measurement::default(),
            chain: rig.signal_chain.clone(),
            rig_filter_hz: rig.sensor.as_ref().and_then(|s| s.filter_hz),
            rig_torque_limit_nm: rig.torque_limit_nm,
            param_specs: rig.params.clone(),
            // With a command gain the inertias are in the units the logs' counts set, and
            // the beam gives the shapes' proportions only: the hub/beam ratio that Eq. 2's
            // shapes depend on is not known, so they stay as built.
            shape_beam: rig.beam.clone().filter(|_| rig.command_gain.is_none()),
        };
        // Curvature at the gauge needs shapes; for tabulated data borrow the solver's shapes.
        if let (Some(x), Some(beam)) = (rig.strain_x_m, &rig.beam) {
            let n = model.modal.n_modes();
            let curv = match model.modal.curvatures(x) {
                Some(c) => Some(c),
                None => modes::solve_modes(beam, rig.hub_inertia_kg_m2, n)
                    .ok()
                    .and_then(|m| m.curvatures(x)),
            };
            if let Some(c) = curv {
                let half_h = 0.5 * beam.thickness_m;
                model.strain_gain = Some((x, c.iter().map(|v| half_h * v).collect()));
            }
        }
        Ok(model)
    }

    /// Number of link modes n.
    pub fn n_modes(&self) -> usize {
        self.modal.n_modes()
    }

    /// The joint torque per unit of command: [`ArmModel::command_gain`], 1 where unstated.
    pub fn input_gain(&self) -> f64 {
        self.command_gain.unwrap_or(1.0)
    }

    /// Root slopes `y_i'(0)` of the mode shapes: from the solved shapes when known, else
    /// from the orthogonality of the hub-inertia shapes to the rigid rotation,
    /// `2E_i + I_h y_i'(0) = 0` (NOTES.md item 5; exact for shapes solved without a tip mass,
    /// as Table 2's are).
    pub fn root_slopes(&self) -> Vec<f64> {
        match &self.modal.shapes {
            Some(sh) if sh.len() == self.n_modes() => {
                sh.iter().map(|s| s.derivative(1, 0.0)).collect()
            }
            _ => self
                .modal
                .e
                .iter()
                .map(|e| -2.0 * e / self.hub_inertia_kg_m2)
                .collect(),
        }
    }

    /// The hub row `g` over (θ, ν): hub angle `= g · q`. `(1, 0, .., 0)` in the paper's
    /// formulation, `(1, y₁'(0), .., yₙ'(0))` with `hub_root_coupling`. The motor torque and
    /// the joint friction act through it (generalized force `g τ`), the encoder and the
    /// tachometer read it.
    pub fn hub_row(&self) -> Vec<f64> {
        let mut g = vec![0.0; self.n_modes() + 1];
        g[0] = 1.0;
        if self.effects.hub_root_coupling {
            g[1..].copy_from_slice(&self.root_slopes());
        }
        g
    }

    /// Mass and stiffness of the free link, any n, coordinates (θ, ν). The paper's formulation
    /// (Appendix A): the hub inertia on θ alone, stiffness `ω_i²` on `2C_ii`. With
    /// `hub_root_coupling` (the consistent one): the hub inertia on the root slope,
    /// `M = M_beam + I_h g gᵀ`, and the modal stiffness `ω_i² M_ii`, so that each shape
    /// keeps its Eq. 2 frequency (for exact shapes M is diagonal: NOTES.md item 5).
    pub fn free_matrices(&self) -> (DMatrix<f64>, DMatrix<f64>) {
        let n = self.n_modes();
        let md = &self.modal;
        let mut m = DMatrix::zeros(n + 1, n + 1);
        let mut k = DMatrix::zeros(n + 1, n + 1);
        m[(0, 0)] = 2.0 * md.a;
        for i in 0..n {
            m[(0, i + 1)] = 2.0 * md.e[i];
            m[(i + 1, 0)] = 2.0 * md.e[i];
            for j in 0..n {
                m[(i + 1, j + 1)] = 2.0 * md.c[i][j];
            }
        }
        if self.effects.hub_root_coupling {
            let g = self.hub_row();
            for r in 0..=n {
                for c in 0..=n {
                    m[(r, c)] += self.hub_inertia_kg_m2 * g[r] * g[c];
                }
            }
            for i in 0..n {
                k[(i + 1, i + 1)] = md.omega_sq[i] * m[(i + 1, i + 1)];
            }
        } else {
            m[(0, 0)] += self.hub_inertia_kg_m2;
            for i in 0..n {
                k[(i + 1, i + 1)] = md.omega_sq[i];
            }
        }
        (m, k)
    }

    /// The tip-displacement row `J = (l, y₁(l), .., yₙ(l))` of Eq. 5.
    pub fn tip_row(&self) -> Vec<f64> {
        let mut j = vec![self.length_m];
        j.extend_from_slice(&self.modal.y_tip);
        j
    }

    /// Mass and stiffness of Eq. 6 (tip locked to the sensor), any n. Errors without sensor.
    pub fn locked_matrices(&self) -> Result<(DMatrix<f64>, DMatrix<f64>)> {
        let s = self.sensor.as_ref().ok_or(SimError::MissingRigData {
            rig: self.rig.clone(),
            what: "force sensor",
        })?;
        let (mut m, mut k) = self.free_matrices();
        let j = self.tip_row();
        for r in 0..j.len() {
            for c in 0..j.len() {
                m[(r, c)] += s.mass_kg * j[r] * j[c];
                k[(r, c)] += s.stiffness_n_per_m * j[r] * j[c];
            }
        }
        Ok((m, k))
    }

    /// Linear damping on (θ, ν): modal damping `2 ζ_i ω_i M_ii` (`M_ii = 2C_ii` in the paper's
    /// formulation, the modal mass with the hub's share under `hub_root_coupling`) and viscous
    /// joint friction on the hub rate (`c_v g gᵀ`).
    pub fn damping_matrix(&self) -> DMatrix<f64> {
        let n = self.n_modes();
        let mut d = DMatrix::zeros(n + 1, n + 1);
        let coupled = self.effects.hub_root_coupling;
        let g = self.hub_row();
        if let Some(z) = &self.effects.modal_damping {
            for i in 0..n {
                let zeta = z.get(i).copied().unwrap_or(0.0);
                let mii = if coupled {
                    2.0 * self.modal.c[i][i] + self.hub_inertia_kg_m2 * g[i + 1] * g[i + 1]
                } else {
                    2.0 * self.modal.c[i][i]
                };
                d[(i + 1, i + 1)] = 2.0 * zeta * self.modal.omega_sq[i].sqrt() * mii;
            }
        }
        if let Some(f) = &self.effects.joint_friction {
            if coupled {
                for r in 0..=n {
                    for c in 0..=n {
                        d[(r, c)] += f.viscous_nms * g[r] * g[c];
                    }
                }
            } else {
                d[(0, 0)] += f.viscous_nms;
            }
        }
        d
    }

    /// Natural frequencies in Hz of `M q̈ + K q = 0` (generalized symmetric eigenproblem);
    /// rigid-body modes (ω = 0) are left out.
    pub fn natural_hz(m: &DMatrix<f64>, k: &DMatrix<f64>) -> Result<Vec<f64>> {
        let chol = m.clone().cholesky().ok_or(SimError::Singular {
            context: "mass matrix (not positive definite)",
        })?;
        let l = chol.l();
        let linv = l.clone().try_inverse().ok_or(SimError::Singular {
            context: "Cholesky factor",
        })?;
        let s = &linv * k * linv.transpose();
        let s = (&s + s.transpose()) * 0.5;
        let eig = s.symmetric_eigen();
        let scale = k.abs().max().max(1.0);
        let mut hz: Vec<f64> = eig
            .eigenvalues
            .iter()
            .filter(|&&w2| w2 > 1e-9 * scale)
            .map(|w2| w2.sqrt() / std::f64::consts::TAU)
            .collect();
        hz.sort_by(f64::total_cmp);
        Ok(hz)
    }

    /// The continuous state space (Eq. 7) of a configuration, with the linear damping of the
    /// effects that are on (modal damping, viscous joint friction).
    pub fn state_space(&self, config: Configuration) -> Result<StateSpace> {
        let (m, k) = match config {
            Configuration::Locked => self.locked_matrices()?,
            Configuration::Free => self.free_matrices(),
        };
        let d = self.damping_matrix();
        let nq = m.nrows();
        let minv = m.clone().try_inverse().ok_or(SimError::Singular {
            context: "mass matrix",
        })?;
        let mk = &minv * &k;
        let md = &minv * &d;
        let nx = 2 * nq;
        let mut a = vec![0.0; nx * nx];
        for i in 0..nq {
            a[i * nx + nq + i] = 1.0;
            for j in 0..nq {
                a[(nq + i) * nx + j] = -mk[(i, j)];
                a[(nq + i) * nx + nq + j] = -md[(i, j)];
            }
        }
        let g = self.hub_row();
        let gain = self.input_gain();
        let mut b = vec![0.0; nx];
        for i in 0..nq {
            b[nq + i] = gain * (0..nq).map(|j| minv[(i, j)] * g[j]).sum::<f64>();
        }
        let mut h_theta = vec![0.0; nx];
        h_theta[..nq].copy_from_slice(&g);
        let mut h_theta_dot = vec![0.0; nx];
        h_theta_dot[nq..].copy_from_slice(&g);
        let j = self.tip_row();
        let mut h_tip = vec![0.0; nx];
        h_tip[..nq].copy_from_slice(&j);
        let h_force = match (config, &self.sensor) {
            (Configuration::Locked, Some(s)) => {
                h_tip.iter().map(|v| v * s.stiffness_n_per_m).collect()
            }
            _ => vec![0.0; nx],
        };
        let h_strain = self.strain_gain.as_ref().map(|(_, g)| {
            let mut r = vec![0.0; nx];
            r[1..1 + g.len()].copy_from_slice(g);
            r
        });
        Ok(StateSpace {
            n_q: nq,
            a,
            b,
            h_force,
            h_tip,
            h_strain,
            h_theta,
            h_theta_dot,
        })
    }

    /// Zero-order-hold discretisation (Eq. 8) at `sample_period_s`.
    pub fn discretize(&self, config: Configuration, sample_period_s: f64) -> Result<Discrete> {
        Discrete::of(self.state_space(config)?, sample_period_s)
    }

    /// Static response of the locked model to a joint torque: `z = K⁻¹ F`, `F = g τ`
    /// ([`ArmModel::hub_row`]: `(τ, 0, ..)` in the paper's formulation).
    pub fn locked_static(&self, torque_nm: f64) -> Result<Vec<f64>> {
        let (_, k) = self.locked_matrices()?;
        let f = nalgebra::DVector::from_iterator(
            k.nrows(),
            self.hub_row().into_iter().map(|g| g * torque_nm),
        );
        let z = k.lu().solve(&f).ok_or(SimError::Singular {
            context: "locked stiffness K",
        })?;
        Ok(z.iter().copied().collect())
    }
}
