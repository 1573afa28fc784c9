//! The sampled time-domain simulator of the finite-element rig: an independent campaign
//! generator whose physics and numerics differ from the modal hybrid simulator
//! ([`crate::hybrid`]: exact zero-order-hold propagators, rigid contact with Newton
//! restitution, events bisected on ticks).
//!
//! # Physics
//! The link is any [`LinkStructure`] (the full FE or a modal reduction of it: the same code).
//! Without the sensor in front of the tip it moves freely; with it and without the
//! `contact_separation` effect the sensor is locked to the tip (Eq. 6: `M + m_s J Jᵀ`,
//! `K + k_s J Jᵀ`); with that effect the sensor is its own mass–spring–damper and tip and
//! sensor meet through the unilateral penalty contact of [`super::contact`], in physical
//! coordinates. The joint has Karnopp stick–slip friction ([`super::friction`]). Damping:
//! modal damping on the link's free flexible modes, `C = M Φ diag(2 ζ_i ω_i) Φᵀ M` over the
//! mass-normalised free modes (modes beyond the list of ζ get its last value, as
//! [`crate::ArmModel::with_effects`] extends the list; exactly 0 when the effect is off),
//! plus optional Rayleigh damping `α M + β K` of the link ([`FeOptions`]), plus the viscous
//! joint friction on the hub. The measured force is `k_s ×` the sensor's deflection (as the
//! real sensor's strain), through the optional first- or second-order Butterworth filter.
//! The effects `unmodeled_mode` and `hub_root_coupling` are notions of the modal model and
//! are ignored: the FE has every mode and the hub on the root slope by construction.
//!
//! # Controller
//! As [`crate::hybrid`]: at each sample `t_k` the force, hub angle (`hub_row · q`) and hub
//! rate are measured (noise, then A/D and encoder quantisation when
//! `measurement.quantize` and the rig has a signal chain), the law's torque is quantised to
//! D/A counts, saturated, and held (zero order) from `t_k + d` to `t_{k+1} + d`, `d` the
//! actuation delay (any value: the sample is split at `d mod T`, not rounded).
//!
//! # Numerics
//! Newmark average acceleration ([`super::newmark`]) on a uniform sub-step grid: each
//! constant-input interval of a sample (one, or two when the delay splits it) has
//! `checks × 2^J` sub-steps. Between switches the system is linear, one *phase* per
//! (contact open/closed) × (joint off/stuck/sliding ±); for each phase visited the sub-step
//! map is built once and squared `J` times, so `2^j` sub-steps cost one matrix–vector
//! product, and the whole interval is one more. Every switching condition of the phase
//! (contact entry `δ > 0 ∧ k_c δ + c_c δ̇ > 0`, separation `k_c δ + c_c δ̇ < 0`, breakaway
//! `|λ|` above the static level, zero crossing of the sliding rate) is linear in the state,
//! so its value and rate at each check point are rows precomputed from the maps: a sample
//! without a switch is one product for the state and one for the check rows, with a cubic
//! Hermite test between check points (from value and exact rate) for a condition that
//! turns and returns between them. Check points are `2^J` sub-steps apart, and closer in a
//! closed-contact phase: at most an eighth of the penalty contact's period.
//!
//! Switches are handled inside the step: where a check fails, the interval is redone by
//! halving through the squared maps down to the one sub-step that holds the switch; there
//! the switching instant is found on the cubic Hermite interpolant of the condition (from
//! its values and exact rates at both ends, bisection), a Newmark step of that length takes
//! the state to it (the rule's own state, so an undamped contact keeps its energy through
//! an impact), the phase changes (for a stick, the residual hub rate, below the Karnopp
//! window, is removed by a friction impulse), and the rest of the sub-step is one Newmark
//! step of the remaining length in the new phase (further switches in it located the same
//! way), which puts the state back on the grid. So the sub-step grid never moves and the
//! switch times are resolved far below it: halving the default sub-step changes a
//! campaign's outputs by ~10⁻⁸ relative (`tests/fe_sim.rs`), falling about fourfold per
//! halving in a closed-loop run with impacts, as the rule's second order has it.
//!
//! # Limitations
//! - Newmark's average-acceleration rule adds no numerical damping: an undamped structure
//!   keeps its highest FE modes ringing, at frequencies the rule lowers by a relative
//!   `(ω h)² / 12`. The default sub-step (h ≈ 0.24 µs at 1 kHz) resolves the penalty contact
//!   (ω h ≈ 0.02) and every mode of the N = 12 link (highest 31 kHz, ω h ≈ 0.05); at N = 40
//!   the highest (346 kHz) has ω h ≈ 0.5.
//! - A condition that dips below its threshold and back between two check points by less
//!   than the cubic interpolant's error (a graze) is not seen, as in [`crate::hybrid`].
//! - The contact is a penalty: the tip penetrates the sensor by `f / k_c` (0.14 µm per N at
//!   the default k_c on the paper's rig).
//! - An impact lasts some 30 µs; the flexural wavelength at that frequency (~4 cm on the
//!   paper's beam) is about one element at N = 12, so the link's share of an impact (its
//!   first rebound, the bounces that follow) depends on the mesh, unlike the slow dynamics.
//!   The contact's restitution is the two-body value of [`super::contact`]; a flexible tip
//!   rebounds slower (0.35 with `e = 1` at N = 12).

use super::contact::{reduced_mass_kg, PenaltyContact, DEFAULT_STIFFNESS_PER_SENSOR};
use super::friction::{JointPhase, Karnopp};
use super::newmark::{AffineMap, FirstOrder, LinearPhase};
pub use super::options::FeOptions;
use super::LinkStructure;
use crate::error::{Result, SimError};
use crate::law::Law;
use crate::model::ArmModel;
use crate::trace::Trace;
use nalgebra::{DMatrix, DVector};

/// One contact event of a run (unilateral contact only).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactEvent {
    /// Time from the start of the run in s.
    pub time_s: f64,
    /// True when the contact closes (an impact), false when it opens.
    pub closing: bool,
    /// Penetration rate `δ̇ = d(tip − sensor)/dt` at the event in m/s (positive: approaching).
    pub penetration_rate_m_s: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Layout {
    Free,
    Locked,
    Unilateral,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum EventKind {
    /// Off-contact: δ > 0 and k_c δ + c_c δ̇ > 0.
    Entry,
    /// In contact: k_c δ + c_c δ̇ < 0.
    Separation,
    /// Stuck, holding torque below −static_pos: slips positive.
    BreakPos,
    /// Stuck, holding torque above static_neg: slips negative.
    BreakNeg,
    /// Sliding rate crossed zero.
    RateZero,
}

/// A linear condition `a·x + b·w ≥ 0` with its exact rate `da·x + db·w`.
#[derive(Debug, Clone)]
struct Atom {
    a: Vec<f64>,
    b: [f64; 2],
    da: Vec<f64>,
    db: [f64; 2],
    tol: f64,
}

impl Atom {
    #[inline]
    fn value(&self, x: &[f64], w: [f64; 2]) -> f64 {
        dot(&self.a, x) + self.b[0] * w[0] + self.b[1] * w[1]
    }
    #[inline]
    fn rate(&self, x: &[f64], w: [f64; 2]) -> f64 {
        dot(&self.da, x) + self.db[0] * w[0] + self.db[1] * w[1]
    }
}

/// A switching condition: violated when every one of its atoms is below its tolerance.
#[derive(Debug, Clone)]
struct Event {
    kind: EventKind,
    /// Range into the phase's atoms.
    first: usize,
    count: usize,
}

/// A phase's maps over one constant-input interval of the sample.
struct PhaseInterval {
    /// Maps over 2^j sub-steps, j = 0..=check level.
    table: Vec<AffineMap>,
    /// Map over the whole interval.
    whole: AffineMap,
    /// Number of check points (the last is the interval's end).
    checks: usize,
    /// Check rows: for check c = 1..=checks, atom i, (value, rate): row `2 (c−1) n_a + 2 i + {0, 1}`.
    rows_x: DMatrix<f64>,
    rows_w: DMatrix<f64>,
    /// Length of one check step in s.
    check_s: f64,
}

struct Phase {
    sys: LinearPhase,
    atoms: Vec<Atom>,
    events: Vec<Event>,
    /// log2 of sub-steps per check point.
    check_level: u32,
    ivs: Vec<PhaseInterval>,
}

/// One constant-input interval of the sample.
#[derive(Debug, Clone, Copy)]
struct Interval {
    substeps: u64,
    substep_s: f64,
}

#[derive(Debug, Clone)]
struct State {
    x: DVector<f64>,
    contact: bool,
    fric: JointPhase,
    t_s: f64,
}

#[inline]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(a, b)| a * b).sum()
}

/// Whether `p(s)`, the cubic Hermite interpolant of values `h0, h1` and scaled rates
/// `d0, d1` (rate × length) on [0, 1], goes below `−tol` at the end or inside.
#[inline]
fn dips(h0: f64, d0: f64, h1: f64, d1: f64, tol: f64) -> bool {
    if h1 < -tol {
        return true;
    }
    // |H10|, |H11| ≤ 4/27 and H00 + H01 = 1 on [0, 1]: a cheap lower bound first.
    if h0.min(h1) - (4.0 / 27.0) * (d0.abs() + d1.abs()) >= -tol {
        return false;
    }
    critical_points(h0, d0, h1, d1)
        .into_iter()
        .flatten()
        .any(|s| hermite(h0, d0, h1, d1, s) < -tol)
}

#[inline]
fn hermite(h0: f64, d0: f64, h1: f64, d1: f64, s: f64) -> f64 {
    let s2 = s * s;
    let s3 = s2 * s;
    h0 * (2.0 * s3 - 3.0 * s2 + 1.0)
        + d0 * (s3 - 2.0 * s2 + s)
        + h1 * (-2.0 * s3 + 3.0 * s2)
        + d1 * (s3 - s2)
}

/// Roots in (0, 1) of the derivative of the Hermite cubic.
fn critical_points(h0: f64, d0: f64, h1: f64, d1: f64) -> [Option<f64>; 2] {
    let qa = 6.0 * h0 + 3.0 * d0 - 6.0 * h1 + 3.0 * d1;
    let qb = -6.0 * h0 - 4.0 * d0 + 6.0 * h1 - 2.0 * d1;
    let qc = d0;
    let inside = |s: f64| (s > 0.0 && s < 1.0).then_some(s);
    if qa.abs() < 1e-300 {
        if qb != 0.0 {
            return [inside(-qc / qb), None];
        }
        return [None, None];
    }
    let disc = qb * qb - 4.0 * qa * qc;
    if disc < 0.0 {
        return [None, None];
    }
    let sq = disc.sqrt();
    [
        inside((-qb - sq) / (2.0 * qa)),
        inside((-qb + sq) / (2.0 * qa)),
    ]
}

/// The finite-element rig's sampled simulator (see the module docs).
pub struct FeSim {
    model: ArmModel,
    opts: FeOptions,
    layout: Layout,
    n_q: usize,
    n_x: usize,
    /// Mechanical matrices of the layout (no contact spring, no friction phase).
    m: DMatrix<f64>,
    k: DMatrix<f64>,
    c: DMatrix<f64>,
    hub: DVector<f64>,
    /// Contact row over q: `δ + gap = contact_row · q` (tip minus sensor).
    contact_row: Option<DVector<f64>>,
    penalty: Option<PenaltyContact>,
    friction: Option<Karnopp>,
    filter: Option<FirstOrder>,
    /// Over x: the measured force (after the filter when there is one), tip, strain.
    meas_force_row: Vec<f64>,
    tip_row: Vec<f64>,
    strain_row: Option<Vec<f64>>,
    /// `M⁻¹ r` and `rᵀ M⁻¹ r` for the stick impulse.
    minv_hub: DVector<f64>,
    hub_minv_hub: f64,
    intervals: Vec<Interval>,
    /// Whole sample periods of the actuation delay.
    delay_periods: usize,
    /// log2 of sub-steps per check point outside closed contact, and inside.
    levels: u32,
    contact_levels: u32,
    phases: Vec<Option<Phase>>,
    state: State,
    scratch: DVector<f64>,
    checks: DVector<f64>,
    impacts: usize,
    events: usize,
    contact_log: Vec<ContactEvent>,
}

impl FeSim {
    /// Builds the simulator of `structure` with the sensor, effects, measurement chain and
    /// sample period of `model`. `contact`: the sensor is in front of the tip (locked to it
    /// without `contact_separation`, behind the penalty contact with it). Errors: bad
    /// options, a sensor requested on a model without one, bad effect values, a singular
    /// mass matrix.
    pub fn new(
        structure: &LinkStructure,
        model: &ArmModel,
        contact: bool,
        opts: FeOptions,
    ) -> Result<FeSim> {
        let levels = opts.validate()?;
        let ts = model.sample_period_s;
        if !(ts.is_finite() && ts > 0.0) {
            return Err(SimError::InvalidInput {
                what: "sample_period_s",
                value: ts,
                reason: "must be finite and > 0",
            });
        }
        let nl = structure.n_q();
        for (what, len) in [
            ("structure hub_row length", structure.hub_row.len()),
            ("structure tip_row length", structure.tip_row.len()),
            (
                "structure strain_row length",
                structure.strain_row.as_ref().map_or(nl, |r| r.len()),
            ),
            ("structure stiffness size", structure.k.nrows()),
        ] {
            if len != nl || structure.m.ncols() != nl || structure.k.ncols() != nl {
                return Err(SimError::InvalidInput {
                    what,
                    value: len as f64,
                    reason: "must equal the mass matrix's size",
                });
            }
        }
        let e = &model.effects;
        if let Some(f) = &e.sensor_filter {
            if !(f.cutoff_hz.is_finite() && f.cutoff_hz > 0.0 && (1..=2).contains(&f.order)) {
                return Err(SimError::InvalidInput {
                    what: "sensor_filter",
                    value: f.cutoff_hz,
                    reason: "needs a finite cut-off > 0 Hz and order 1 or 2",
                });
            }
        }
        let layout = match (contact, &model.sensor, &e.contact_separation) {
            (false, _, _) => Layout::Free,
            (true, None, _) => {
                return Err(SimError::MissingRigData {
                    rig: model.rig.clone(),
                    what: "force sensor",
                })
            }
            (true, Some(_), None) => Layout::Locked,
            (true, Some(_), Some(_)) => Layout::Unilateral,
        };
        let friction = e
            .joint_friction
            .as_ref()
            .map(|f| Karnopp::new(f, opts.stick_window_rad_s))
            .transpose()?;

        // Link damping: modal on the free flexible modes, Rayleigh, viscous joint friction.
        let ml = &structure.m;
        let kl = &structure.k;
        let mut cl = DMatrix::zeros(nl, nl);
        if let Some(zetas) = &e.modal_damping {
            if let Some(&last) = zetas.last() {
                let eig = structure.free_eigen()?;
                let mut diag = DVector::zeros(nl);
                for i in eig.rigid_modes..nl {
                    let zeta = zetas.get(i - eig.rigid_modes).copied().unwrap_or(last);
                    diag[i] = 2.0 * zeta * eig.omega_sq[i].sqrt();
                }
                let mphi = ml * &eig.shapes;
                cl = &mphi * DMatrix::from_diagonal(&diag) * mphi.transpose();
            }
        }
        cl += ml * opts.rayleigh_mass_per_s + kl * opts.rayleigh_stiffness_s;
        let hub_l = DVector::from_column_slice(&structure.hub_row);
        if let Some(f) = &friction {
            cl += &hub_l * hub_l.transpose() * f.viscous_nms;
        }
        let tip_l = DVector::from_column_slice(&structure.tip_row);

        let sensor = model.sensor.as_ref();
        let n_q = if layout == Layout::Unilateral {
            nl + 1
        } else {
            nl
        };
        let mut m = DMatrix::zeros(n_q, n_q);
        let mut k = DMatrix::zeros(n_q, n_q);
        let mut c = DMatrix::zeros(n_q, n_q);
        m.view_mut((0, 0), (nl, nl)).copy_from(ml);
        k.view_mut((0, 0), (nl, nl)).copy_from(kl);
        c.view_mut((0, 0), (nl, nl)).copy_from(&cl);
        let mut hub = DVector::zeros(n_q);
        hub.rows_mut(0, nl).copy_from(&hub_l);
        let mut tip = DVector::zeros(n_q);
        tip.rows_mut(0, nl).copy_from(&tip_l);
        // Force before the filter, over q.
        let mut force_q = DVector::zeros(n_q);
        let mut contact_row = None;
        let mut penalty = None;
        match layout {
            Layout::Free => {}
            Layout::Locked => {
                let s = sensor.expect("locked layout has a sensor");
                let jj = &tip * tip.transpose();
                m += &jj * s.mass_kg;
                k += &jj * s.stiffness_n_per_m;
                force_q = &tip * s.stiffness_n_per_m;
            }
            Layout::Unilateral => {
                let s = sensor.expect("unilateral layout has a sensor");
                let cs = e.contact_separation.as_ref().expect("contact effect");
                m[(nl, nl)] = s.mass_kg;
                k[(nl, nl)] = s.stiffness_n_per_m;
                c[(nl, nl)] = 2.0 * cs.sensor_zeta * (s.stiffness_n_per_m * s.mass_kg).sqrt();
                force_q[nl] = s.stiffness_n_per_m;
                let mut cr = tip.clone();
                cr[nl] = -1.0;
                let m_tip = tip_mass_kg(structure)?;
                let k_c = opts
                    .contact_stiffness_n_per_m
                    .unwrap_or(DEFAULT_STIFFNESS_PER_SENSOR * s.stiffness_n_per_m);
                penalty = Some(PenaltyContact::new(
                    k_c,
                    cs.restitution,
                    reduced_mass_kg(m_tip, s.mass_kg),
                    cs.gap_m,
                )?);
                contact_row = Some(cr);
            }
        }
        let filter = match (&e.sensor_filter, layout) {
            (Some(f), Layout::Locked | Layout::Unilateral) => {
                let w = std::f64::consts::TAU * f.cutoff_hz;
                let (a, b) = if f.order == 1 {
                    let mut b = DMatrix::zeros(1, n_q);
                    b.row_mut(0).copy_from(&(force_q.transpose() * w));
                    (DMatrix::from_element(1, 1, -w), b)
                } else {
                    let mut b = DMatrix::zeros(2, n_q);
                    b.row_mut(1).copy_from(&(force_q.transpose() * w));
                    (
                        DMatrix::from_row_slice(2, 2, &[0.0, w, -w, -std::f64::consts::SQRT_2 * w]),
                        b,
                    )
                };
                Some(FirstOrder { a, b })
            }
            _ => None,
        };
        let n_f = filter.as_ref().map_or(0, |f| f.a.nrows());
        let n_x = 2 * n_q + n_f;
        let mut meas_force_row = vec![0.0; n_x];
        if n_f > 0 {
            meas_force_row[2 * n_q] = 1.0;
        } else {
            meas_force_row[..n_q].copy_from_slice(force_q.as_slice());
        }
        let mut tip_row = vec![0.0; n_x];
        tip_row[..n_q].copy_from_slice(tip.as_slice());
        let strain_row = structure.strain_row.as_ref().map(|r| {
            let mut v = vec![0.0; n_x];
            v[..nl].copy_from_slice(r);
            v
        });
        let minv_hub = m.clone().lu().solve(&hub).ok_or(SimError::Singular {
            context: "mass matrix of the finite-element rig",
        })?;
        let hub_minv_hub = hub.dot(&minv_hub);

        // The sample's constant-input intervals (split by the delay's fraction of a period).
        let delay = e.actuation_delay_s.unwrap_or(0.0);
        if !(delay.is_finite() && delay >= 0.0) {
            return Err(SimError::InvalidInput {
                what: "actuation_delay_s",
                value: delay,
                reason: "must be finite and >= 0",
            });
        }
        let mut delay_periods = (delay / ts).floor() as usize;
        let mut offset = delay - delay_periods as f64 * ts;
        if offset < 1e-9 * ts {
            offset = 0.0;
        } else if offset > ts * (1.0 - 1e-9) {
            delay_periods += 1;
            offset = 0.0;
        }
        let per_check = 1u64 << levels;
        let lens = if offset == 0.0 {
            vec![ts]
        } else {
            vec![offset, ts - offset]
        };
        let intervals = lens
            .iter()
            .map(|&len| {
                let checks = ((opts.checks_per_sample as f64 * len / ts).round() as u64).max(1);
                let substeps = checks * per_check;
                Interval {
                    substeps,
                    substep_s: len / substeps as f64,
                }
            })
            .collect();
        // Closed contact: check points at most an eighth of the contact period apart.
        let h_nominal = ts / opts.substeps_per_sample as f64;
        let contact_levels = match &penalty {
            Some(p) => {
                let max_check_s = std::f64::consts::TAU / p.omega_rad_s() / 8.0;
                (0..=levels)
                    .rev()
                    .find(|&j| (1u64 << j) as f64 * h_nominal <= max_check_s)
                    .unwrap_or(0)
            }
            None => levels,
        };
        let state = State {
            x: DVector::zeros(n_x),
            contact: false,
            fric: JointPhase::Off,
            t_s: 0.0,
        };
        let mut sim = FeSim {
            model: model.clone(),
            opts,
            layout,
            n_q,
            n_x,
            m,
            k,
            c,
            hub,
            contact_row,
            penalty,
            friction,
            filter,
            meas_force_row,
            tip_row,
            strain_row,
            minv_hub,
            hub_minv_hub,
            intervals,
            delay_periods,
            levels,
            contact_levels,
            phases: (0..8).map(|_| None).collect(),
            state,
            scratch: DVector::zeros(n_x),
            checks: DVector::zeros(0),
            impacts: 0,
            events: 0,
            contact_log: Vec::new(),
        };
        sim.reset_phases_from_state();
        Ok(sim)
    }

    /// Number of coordinates (link, plus the sensor with unilateral contact).
    pub fn n_q(&self) -> usize {
        self.n_q
    }

    /// State length `2 n_q + filter order`: `(q, q̇, z)`.
    pub fn n_x(&self) -> usize {
        self.n_x
    }

    /// The nominal Newmark sub-step in s.
    pub fn substep_s(&self) -> f64 {
        self.model.sample_period_s / self.opts.substeps_per_sample as f64
    }

    /// The penalty contact (unilateral contact only).
    pub fn penalty(&self) -> Option<&PenaltyContact> {
        self.penalty.as_ref()
    }

    /// The current state `(q, q̇, z)`.
    pub fn state(&self) -> &[f64] {
        self.state.x.as_slice()
    }

    /// Whether tip and sensor are in contact now (always true when locked, false when free).
    pub fn in_contact(&self) -> bool {
        match self.layout {
            Layout::Free => false,
            Layout::Locked => true,
            Layout::Unilateral => self.state.contact,
        }
    }

    /// The joint's friction phase now.
    pub fn joint_phase(&self) -> JointPhase {
        self.state.fric
    }

    /// Phase changes (events) so far.
    pub fn events(&self) -> usize {
        self.events
    }

    /// Contact closings and openings of the last run, in order.
    pub fn contact_log(&self) -> &[ContactEvent] {
        &self.contact_log
    }

    /// Mechanical energy now in J: `½ q̇ᵀ M q̇ + ½ qᵀ K q`, plus `½ k_c δ²` in contact.
    pub fn energy_j(&self) -> f64 {
        let n = self.n_q;
        let q = self.state.x.rows(0, n);
        let v = self.state.x.rows(n, n);
        let mut e = 0.5 * v.dot(&(&self.m * v)) + 0.5 * q.dot(&(&self.k * q));
        if let (true, Some(p), Some(cr)) = (
            self.layout == Layout::Unilateral && self.state.contact,
            &self.penalty,
            &self.contact_row,
        ) {
            let d = cr.dot(&q) - p.gap_m;
            e += 0.5 * p.stiffness_n_per_m * d * d;
        }
        e
    }

    /// Sets the mechanical state (`q`, `q̇` of length [`Self::n_q`]); the filter is set to
    /// its steady state for the force there, contact and joint phase from the geometry and
    /// the hub rate. Errors on wrong lengths or non-finite values.
    pub fn set_state(&mut self, q: &[f64], v: &[f64]) -> Result<()> {
        let n = self.n_q;
        if q.len() != n || v.len() != n {
            return Err(SimError::InvalidInput {
                what: "initial state length",
                value: q.len().max(v.len()) as f64,
                reason: "q and q_dot must have n_q entries",
            });
        }
        if q.iter().chain(v).any(|x| !x.is_finite()) {
            return Err(SimError::InvalidInput {
                what: "initial state",
                value: f64::NAN,
                reason: "must be finite",
            });
        }
        let mut x = DVector::zeros(self.n_x);
        x.rows_mut(0, n).copy_from_slice(q);
        x.rows_mut(n, n).copy_from_slice(v);
        if let Some(f) = &self.filter {
            // Steady state: A_f z + B_f q = 0.
            let bq = &f.b * DVector::from_column_slice(q);
            let z = f.a.clone().lu().solve(&(-bq)).ok_or(SimError::Singular {
                context: "sensor filter",
            })?;
            x.rows_mut(2 * n, z.len()).copy_from(&z);
        }
        self.state.x = x;
        self.reset_phases_from_state();
        Ok(())
    }

    /// Back to rest (all zero).
    pub fn reset(&mut self) {
        self.state.x.fill(0.0);
        self.reset_phases_from_state();
    }

    fn reset_phases_from_state(&mut self) {
        let n = self.n_q;
        let x = &self.state.x;
        self.state.fric = match &self.friction {
            None => JointPhase::Off,
            Some(f) => f.initial_phase(self.hub.dot(&x.rows(n, n))),
        };
        self.state.contact = match (&self.penalty, &self.contact_row) {
            (Some(p), Some(cr)) => {
                let d = cr.dot(&x.rows(0, n)) - p.gap_m;
                let dd = cr.dot(&x.rows(n, n));
                d >= -1e-12 && p.stiffness_n_per_m * d + p.damping_n_s_per_m * dd >= 0.0
            }
            _ => false,
        };
        if self.state.fric == JointPhase::Stick {
            self.project_hub_rate();
        }
    }

    /// Removes the hub rate by an impulse on the hub: `q̇ += M⁻¹ r μ`, `μ = −rᵀq̇ / rᵀM⁻¹r`.
    fn project_hub_rate(&mut self) {
        let n = self.n_q;
        let v = self.hub.dot(&self.state.x.rows(n, n));
        if v != 0.0 {
            let mu = -v / self.hub_minv_hub;
            let mut vel = self.state.x.rows_mut(n, n);
            vel.axpy(mu, &self.minv_hub, 1.0);
        }
    }

    fn phase_index(contact: bool, fric: JointPhase) -> usize {
        contact as usize * 4 + fric.index()
    }

    fn build_phase(&self, contact: bool, fric: JointPhase) -> Result<Phase> {
        let (n, nx) = (self.n_q, self.n_x);
        let mut k = self.k.clone();
        let mut c = self.c.clone();
        let mut f = DMatrix::zeros(n, 2);
        f.set_column(0, &self.hub);
        let mut constant = &self.hub * self.model.torque_offset_nm;
        if let Some(fr) = &self.friction {
            constant += &self.hub * fr.sliding_torque_nm(fric);
        }
        let in_contact = contact && self.layout == Layout::Unilateral;
        if in_contact {
            let p = self.penalty.as_ref().expect("penalty");
            let cr = self.contact_row.as_ref().expect("contact row");
            let cc = cr * cr.transpose();
            k += &cc * p.stiffness_n_per_m;
            c += &cc * p.damping_n_s_per_m;
            constant += cr * (p.stiffness_n_per_m * p.gap_m);
        }
        f.set_column(1, &constant);
        let constraint = (fric == JointPhase::Stick).then(|| self.hub.clone());
        let sys = LinearPhase::new(self.m.clone(), c, k, f, constraint, self.filter.clone())?;
        let deriv = sys.derivative_map();
        // Atoms: value rows and their rates through ẋ = D [x; w].
        let mut atoms = Vec::new();
        let mut events = Vec::new();
        let push = |atoms: &mut Vec<Atom>, a: Vec<f64>, b: [f64; 2], tol: f64| {
            let av = DVector::from_column_slice(&a);
            let r = deriv.transpose() * &av;
            atoms.push(Atom {
                a,
                b,
                da: r.rows(0, nx).iter().copied().collect(),
                db: [r[nx], r[nx + 1]],
                tol,
            });
        };
        if self.layout == Layout::Unilateral {
            let p = self.penalty.as_ref().expect("penalty");
            let cr = self.contact_row.as_ref().expect("contact row");
            // Contact force k_c δ + c_c δ̇ (N), δ = cr·q − gap.
            let mut fa = vec![0.0; nx];
            for i in 0..n {
                fa[i] = p.stiffness_n_per_m * cr[i];
                fa[n + i] = p.damping_n_s_per_m * cr[i];
            }
            let fb = [0.0, -p.stiffness_n_per_m * p.gap_m];
            const TOL_N: f64 = 1e-10;
            if in_contact {
                events.push(Event {
                    kind: EventKind::Separation,
                    first: atoms.len(),
                    count: 1,
                });
                push(&mut atoms, fa, fb, TOL_N);
            } else {
                events.push(Event {
                    kind: EventKind::Entry,
                    first: atoms.len(),
                    count: 2,
                });
                let mut da = vec![0.0; nx];
                for i in 0..n {
                    da[i] = -p.stiffness_n_per_m * cr[i];
                }
                push(&mut atoms, da, [0.0, p.stiffness_n_per_m * p.gap_m], TOL_N);
                push(
                    &mut atoms,
                    fa.iter().map(|v| -v).collect(),
                    [-fb[0], -fb[1]],
                    TOL_N,
                );
            }
        }
        if let Some(fr) = &self.friction {
            const TOL_NM: f64 = 1e-12;
            const TOL_RATE: f64 = 1e-12;
            match fric {
                JointPhase::Stick => {
                    let hold = sys.hold_map().expect("stuck phase has a multiplier");
                    let lx: Vec<f64> = (0..nx).map(|j| hold[(0, j)]).collect();
                    let lw = [hold[(0, nx)], hold[(0, nx + 1)]];
                    // λ + static_pos ≥ 0, else slips positive.
                    events.push(Event {
                        kind: EventKind::BreakPos,
                        first: atoms.len(),
                        count: 1,
                    });
                    push(
                        &mut atoms,
                        lx.clone(),
                        [lw[0], lw[1] + fr.static_pos_nm],
                        TOL_NM,
                    );
                    // static_neg − λ ≥ 0, else slips negative.
                    events.push(Event {
                        kind: EventKind::BreakNeg,
                        first: atoms.len(),
                        count: 1,
                    });
                    push(
                        &mut atoms,
                        lx.iter().map(|v| -v).collect(),
                        [-lw[0], fr.static_neg_nm - lw[1]],
                        TOL_NM,
                    );
                }
                JointPhase::SlipPos | JointPhase::SlipNeg => {
                    let sign = if fric == JointPhase::SlipPos {
                        1.0
                    } else {
                        -1.0
                    };
                    let mut a = vec![0.0; nx];
                    for i in 0..n {
                        a[n + i] = sign * self.hub[i];
                    }
                    events.push(Event {
                        kind: EventKind::RateZero,
                        first: atoms.len(),
                        count: 1,
                    });
                    push(&mut atoms, a, [0.0, 0.0], TOL_RATE);
                }
                JointPhase::Off => {}
            }
        }
        let check_level = if in_contact {
            self.contact_levels
        } else {
            self.levels
        };
        let mut ivs = Vec::with_capacity(self.intervals.len());
        let na = atoms.len();
        for iv in &self.intervals {
            let mut table = vec![sys.step_map(iv.substep_s)?];
            for _ in 0..check_level {
                let last = table.last().expect("table has its first entry");
                table.push(last.then(last));
            }
            let step = table.last().expect("table has its first entry").clone();
            let checks = (iv.substeps >> check_level) as usize;
            let whole = step.power(checks as u64);
            // Check rows: R_c = R_{c−1} Φ, S_c = S_{c−1} + R_{c−1} Γ (R_0 = atom rows, S_0 = 0).
            let mut r = DMatrix::zeros(2 * na, nx);
            let mut b0 = DMatrix::zeros(2 * na, 2);
            for (i, at) in atoms.iter().enumerate() {
                for j in 0..nx {
                    r[(2 * i, j)] = at.a[j];
                    r[(2 * i + 1, j)] = at.da[j];
                }
                b0[(2 * i, 0)] = at.b[0];
                b0[(2 * i, 1)] = at.b[1];
                b0[(2 * i + 1, 0)] = at.db[0];
                b0[(2 * i + 1, 1)] = at.db[1];
            }
            let mut s = DMatrix::zeros(2 * na, 2);
            let mut rows_x = DMatrix::zeros(2 * na * checks, nx);
            let mut rows_w = DMatrix::zeros(2 * na * checks, 2);
            for ci in 0..checks {
                s += &r * &step.gamma;
                r = &r * &step.phi;
                rows_x.rows_mut(2 * na * ci, 2 * na).copy_from(&r);
                rows_w.rows_mut(2 * na * ci, 2 * na).copy_from(&(&s + &b0));
            }
            ivs.push(PhaseInterval {
                table,
                whole,
                checks,
                rows_x,
                rows_w,
                check_s: (1u64 << check_level) as f64 * iv.substep_s,
            });
        }
        Ok(Phase {
            sys,
            atoms,
            events,
            check_level,
            ivs,
        })
    }

    fn ensure_phase(&mut self) -> Result<usize> {
        let i = Self::phase_index(self.state.contact, self.state.fric);
        if self.phases[i].is_none() {
            self.phases[i] = Some(self.build_phase(self.state.contact, self.state.fric)?);
        }
        Ok(i)
    }

    /// Whether an event of the phase is violated now.
    fn violated_now(p: &Phase, x: &[f64], w: [f64; 2]) -> Option<EventKind> {
        p.events
            .iter()
            .find(|ev| {
                p.atoms[ev.first..ev.first + ev.count]
                    .iter()
                    .all(|a| a.value(x, w) < -a.tol)
            })
            .map(|ev| ev.kind)
    }

    /// Whether some event may be violated over a piece from values/rates `s0` to `s1`
    /// (per atom: value, rate), `len_s` long.
    fn piece_violated(p: &Phase, s0: &[f64], s1: &[f64], len_s: f64) -> bool {
        p.events.iter().any(|ev| {
            (ev.first..ev.first + ev.count).all(|i| {
                dips(
                    s0[2 * i],
                    s0[2 * i + 1] * len_s,
                    s1[2 * i],
                    s1[2 * i + 1] * len_s,
                    p.atoms[i].tol,
                )
            })
        })
    }

    fn atom_values(p: &Phase, x: &[f64], w: [f64; 2], out: &mut Vec<f64>) {
        out.clear();
        for a in &p.atoms {
            out.push(a.value(x, w));
            out.push(a.rate(x, w));
        }
    }

    /// Resolves every condition violated at the current instant (possibly several in a row).
    fn settle(&mut self, w: [f64; 2]) -> Result<()> {
        for _ in 0..16 {
            let pi = self.ensure_phase()?;
            let p = self.phases[pi].as_ref().expect("built");
            let Some(kind) = Self::violated_now(p, self.state.x.as_slice(), w) else {
                return Ok(());
            };
            self.apply_event(kind);
        }
        // Sixteen transitions at one instant: keep the current phase (a grazing corner).
        self.ensure_phase().map(|_| ())
    }

    fn apply_event(&mut self, kind: EventKind) {
        self.events += 1;
        let n = self.n_q;
        match kind {
            EventKind::Entry | EventKind::Separation => {
                let closing = kind == EventKind::Entry;
                self.state.contact = closing;
                if closing {
                    self.impacts += 1;
                }
                if let Some(cr) = &self.contact_row {
                    self.contact_log.push(ContactEvent {
                        time_s: self.state.t_s,
                        closing,
                        penetration_rate_m_s: cr.dot(&self.state.x.rows(n, n)),
                    });
                }
            }
            EventKind::BreakPos => self.state.fric = JointPhase::SlipPos,
            EventKind::BreakNeg => self.state.fric = JointPhase::SlipNeg,
            EventKind::RateZero => {
                let v = self.hub.dot(&self.state.x.rows(n, n));
                let fr = self.friction.as_ref().expect("friction");
                let next = fr.at_rate_crossing(v);
                self.state.fric = next;
                if next == JointPhase::Stick {
                    self.project_hub_rate();
                }
            }
        }
    }

    /// Advances one constant-input interval of the sample (index `iv`) under inputs `w`.
    fn advance_interval(&mut self, iv: usize, w: [f64; 2]) -> Result<()> {
        self.settle(w)?;
        let pi = self.ensure_phase()?;
        let total = self.intervals[iv].substeps;
        let interval_s = total as f64 * self.intervals[iv].substep_s;
        let p = self.phases[pi].as_ref().expect("built");
        let pv = &p.ivs[iv];
        // Fast path: the whole interval in one product, its check rows in another.
        let na = p.atoms.len();
        let first_bad = if na == 0 {
            None
        } else {
            if self.checks.len() != pv.rows_x.nrows() {
                self.checks = DVector::zeros(pv.rows_x.nrows());
            }
            self.checks.gemv(1.0, &pv.rows_x, &self.state.x, 0.0);
            self.checks.axpy(w[0], &pv.rows_w.column(0), 1.0);
            self.checks.axpy(w[1], &pv.rows_w.column(1), 1.0);
            let mut s0 = Vec::with_capacity(2 * na);
            Self::atom_values(p, self.state.x.as_slice(), w, &mut s0);
            let ch = self.checks.as_slice();
            (0..pv.checks).find(|&ci| {
                let s1 = &ch[2 * na * ci..2 * na * (ci + 1)];
                let prev = if ci == 0 {
                    &s0[..]
                } else {
                    &ch[2 * na * (ci - 1)..2 * na * ci]
                };
                Self::piece_violated(p, prev, s1, pv.check_s)
            })
        };
        match first_bad {
            None => {
                pv.whole.apply_into(&self.state.x, &w, &mut self.scratch);
                std::mem::swap(&mut self.state.x, &mut self.scratch);
                self.state.t_s += interval_s;
                Ok(())
            }
            Some(ci) => {
                let step = pv.table.last().expect("table");
                for _ in 0..ci {
                    step.apply_into(&self.state.x, &w, &mut self.scratch);
                    std::mem::swap(&mut self.state.x, &mut self.scratch);
                }
                let done = (ci as u64) << p.check_level;
                self.state.t_s += done as f64 * self.intervals[iv].substep_s;
                self.advance_substeps(iv, total - done, w)
            }
        }
    }

    /// Advances `n` sub-steps of interval `iv` through the squared maps, locating every
    /// switch.
    fn advance_substeps(&mut self, iv: usize, n: u64, w: [f64; 2]) -> Result<()> {
        let h = self.intervals[iv].substep_s;
        let mut remaining = n;
        let mut s0 = Vec::new();
        let mut s1 = Vec::new();
        let mut xt = DVector::zeros(self.n_x);
        while remaining > 0 {
            self.settle(w)?;
            let pi = self.ensure_phase()?;
            let p = self.phases[pi].as_ref().expect("built");
            let pv = &p.ivs[iv];
            let level = (63 - remaining.leading_zeros()).min(p.check_level) as usize;
            let len = 1u64 << level;
            Self::atom_values(p, self.state.x.as_slice(), w, &mut s0);
            pv.table[level].apply_into(&self.state.x, &w, &mut self.scratch);
            Self::atom_values(p, self.scratch.as_slice(), w, &mut s1);
            if !Self::piece_violated(p, &s0, &s1, len as f64 * h) {
                std::mem::swap(&mut self.state.x, &mut self.scratch);
                self.state.t_s += len as f64 * h;
                remaining -= len;
                continue;
            }
            // Descend: keep every shorter piece (short of the whole) with nothing violated.
            let mut consumed = 0u64;
            for j in (0..level).rev() {
                if consumed + (1u64 << j) >= len {
                    continue;
                }
                Self::atom_values(p, self.state.x.as_slice(), w, &mut s0);
                pv.table[j].apply_into(&self.state.x, &w, &mut xt);
                Self::atom_values(p, xt.as_slice(), w, &mut s1);
                if !Self::piece_violated(p, &s0, &s1, (1u64 << j) as f64 * h) {
                    std::mem::swap(&mut self.state.x, &mut xt);
                    self.state.t_s += (1u64 << j) as f64 * h;
                    consumed += 1 << j;
                }
            }
            // The next sub-step holds the switch (or the longer piece's test was cautious).
            pv.table[0].apply_into(&self.state.x, &w, &mut xt);
            let x1 = xt.clone();
            self.finish_step(x1, h, w)?;
            consumed += 1;
            remaining -= consumed;
        }
        Ok(())
    }

    /// Completes a step of `len_s` from the current state whose unswitched end is `x1`:
    /// locates the first switch inside, steps to it, switches, and steps the rest in the new
    /// phase (repeatedly), ending `len_s` later.
    fn finish_step(&mut self, mut x1: DVector<f64>, len_s: f64, w: [f64; 2]) -> Result<()> {
        let mut rem = len_s;
        for attempt in 0..64 {
            let pi = self.ensure_phase()?;
            let p = self.phases[pi].as_ref().expect("built");
            let found = if attempt == 63 {
                None
            } else {
                Self::locate(p, self.state.x.as_slice(), x1.as_slice(), w, rem)
            };
            let Some(s) = found else {
                self.state.x = x1;
                self.state.t_s += rem;
                return Ok(());
            };
            // Step to the switch: a Newmark step of that length, so that the state there is
            // the rule's own (energy-consistent, unlike an interpolant).
            self.state.x = p.sys.step(&self.state.x, &w, s * rem)?;
            self.state.t_s += s * rem;
            rem *= 1.0 - s;
            self.settle(w)?;
            if rem <= 0.0 {
                return Ok(());
            }
            let pi = self.ensure_phase()?;
            let p = self.phases[pi].as_ref().expect("built");
            x1 = p.sys.step(&self.state.x, &w, rem)?;
        }
        Ok(())
    }

    /// The first `s ∈ (0, 1]` where an event of the phase is violated on the cubic Hermite
    /// interpolants of its atoms over the step `x0 → x1` of `len_s`, or `None`.
    fn locate(p: &Phase, x0: &[f64], x1: &[f64], w: [f64; 2], len_s: f64) -> Option<f64> {
        let na = p.atoms.len();
        if na == 0 {
            return None;
        }
        let cub: Vec<[f64; 4]> = p
            .atoms
            .iter()
            .map(|a| {
                [
                    a.value(x0, w),
                    a.rate(x0, w) * len_s,
                    a.value(x1, w),
                    a.rate(x1, w) * len_s,
                ]
            })
            .collect();
        let violated_at = |s: f64| {
            p.events.iter().any(|ev| {
                (ev.first..ev.first + ev.count).all(|i| {
                    let c = &cub[i];
                    hermite(c[0], c[1], c[2], c[3], s) < -p.atoms[i].tol
                })
            })
        };
        // Candidates: a uniform grid, the atoms' interior extrema, the end.
        const GRID: usize = 32;
        let mut cand: Vec<f64> = (1..=GRID).map(|i| i as f64 / GRID as f64).collect();
        for c in &cub {
            cand.extend(
                critical_points(c[0], c[1], c[2], c[3])
                    .into_iter()
                    .flatten(),
            );
        }
        cand.sort_by(f64::total_cmp);
        let hi = *cand.iter().find(|&&s| violated_at(s))?;
        let mut lo = cand.iter().rev().find(|&&s| s < hi).copied().unwrap_or(0.0);
        let mut hi = hi;
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if violated_at(mid) {
                hi = mid;
            } else {
                lo = mid;
            }
            if hi - lo < 1e-15 {
                break;
            }
        }
        Some(hi)
    }

    /// Runs `n_samples` controller samples of `law` from the current state (rest after
    /// [`Self::new`] or [`Self::reset`], or what [`Self::set_state`] set), the time axis
    /// from 0; the state after the last sample's interval stays in the simulator.
    pub fn run(&mut self, law: &Law, n_samples: usize) -> Result<Trace> {
        let ts = self.model.sample_period_s;
        let mut sampler = crate::sampling::Sampler::new(&self.model, self.opts.seed);
        let has_force = self.layout != Layout::Free;
        let mut tr = Trace::with_capacity(n_samples, ts, has_force, self.strain_row.is_some());
        let mut contact_flags = Vec::with_capacity(n_samples);
        let mut applied: Vec<f64> = Vec::with_capacity(n_samples);
        let n = self.n_q;
        self.impacts = 0;
        self.contact_log.clear();
        self.state.t_s = 0.0;
        let dp = self.delay_periods as i64;
        let mut memory = law.memory();
        for k in 0..n_samples {
            let t = k as f64 * ts;
            let x = self.state.x.as_slice();
            let (force, theta, theta_dot) = sampler.signals(
                dot(&self.meas_force_row, x),
                dot(self.hub.as_slice(), &x[..n]),
                dot(self.hub.as_slice(), &x[n..2 * n]),
            );
            let u = law.step(&mut memory, k, t, force, theta, theta_dot);
            tr.t.push(t);
            tr.tau_cmd.push(u);
            tr.theta.push(theta);
            tr.theta_dot.push(theta_dot);
            if has_force {
                tr.force.push(force);
            }
            tr.tip_m.push(dot(&self.tip_row, x));
            if let (Some(s), Some(r)) = (tr.strain.as_mut(), self.strain_row.as_ref()) {
                s.push(sampler.strain(dot(r, x)));
            }
            contact_flags.push(self.layout != Layout::Unilateral || self.state.contact);
            applied.push(sampler.applied(u));
            let cmd = |i: i64| if i >= 0 { applied[i as usize] } else { 0.0 };
            let ki = k as i64;
            if self.intervals.len() == 1 {
                self.advance_interval(0, [cmd(ki - dp), 1.0])?;
            } else {
                self.advance_interval(0, [cmd(ki - dp - 1), 1.0])?;
                self.advance_interval(1, [cmd(ki - dp), 1.0])?;
            }
            if self.state.x.iter().any(|v| !v.is_finite()) {
                break;
            }
        }
        if self.layout == Layout::Unilateral {
            tr.in_contact = Some(contact_flags);
        }
        tr.impacts = self.impacts;
        Ok(tr)
    }
}

/// The link's mass at the tip for the contact's reduced mass: of its rigid motion,
/// `1 / Σ_r (J φ_r)²` over the mass-normalised rigid modes (for a free hub `I / l²`, `I` the
/// link's inertia about the hub), so that it does not depend on the mesh; a structure
/// without a rigid mode (a test's clamped one) takes its impulse mass `1 / (Jᵀ M⁻¹ J)`.
fn tip_mass_kg(structure: &LinkStructure) -> Result<f64> {
    let tip = DVector::from_column_slice(&structure.tip_row);
    let eig = structure.free_eigen()?;
    let s: f64 = (0..eig.rigid_modes)
        .map(|r| tip.dot(&eig.shapes.column(r)).powi(2))
        .sum();
    if s > 0.0 {
        return Ok(1.0 / s);
    }
    let minv_tip = structure
        .m
        .clone()
        .lu()
        .solve(&tip)
        .ok_or(SimError::Singular {
            context: "link mass matrix",
        })?;
    Ok(1.0 / tip.dot(&minv_tip))
}
