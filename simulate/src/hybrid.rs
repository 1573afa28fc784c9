//! The hybrid (piecewise-linear, event-driven) simulator of an [`ArmModel`] with its effects.
//!
//! # Method
//! Between events the model is linear: contact or not × joint stuck / slipping up / slipping
//! down / no friction. Each such *phase* is a linear system `ẋ = A_p x + B_p w` with
//! `w = (τ, 1)` (the constant column carries Coulomb friction, the contact gap and the torque
//! offset). Constraints (tip on sensor, joint stuck) enter through their Lagrange multipliers,
//! solved from the KKT system `[[M, −W], [Wᵀ, 0]] [q̈; λ] = [rhs; 0]`, so the contact force and
//! the sticking torque are linear functions of the state too.
//!
//! Time is counted in ticks `δ = h / 2^J` (`h` the internal step, `J` the bisection depth).
//! For each phase visited, the exact zero-order-hold propagators over `2^j` ticks,
//! `j = 0..=J`, are built once (matrix exponential of one tick, then squaring). A step is one
//! matrix–vector product. After each step every event function of the phase (gap ≥ 0,
//! contact force ≥ 0, |sticking torque| ≤ breakaway, slip velocity sign) is checked at the
//! end point and, through the cubic Hermite interpolant of its value and exact derivative,
//! inside the step (so a contact that opens and closes within one step is not missed). An
//! event is then located by bisection on the propagator table to **one tick** (0.95 ns for
//! the defaults h = 250 µs, J = 18) without any further exponential; the state is exact
//! (up to round-off) on both sides of the event.
//!
//! Events: impact (gap closes) applies Newton's restitution law through the impulse
//! `Δq̇ = M⁻¹ W Λ` (plastic below a small approach speed; and, because a tip *pushed* onto
//! the sensor by the beam or the controller bounces ever faster at a restitution near 1 —
//! the inelastic-collapse (Zeno) limit, measured: 29 million impacts in a 2 s closed-loop
//! run at e = 0.95, 50 s of CPU — every impact after [`MAX_BOUNCES_PER_SAMPLE`] within one
//! controller sample is plastic: the accumulation point of the bounce sequence, which is
//! persistent contact, is taken at once);
//! separation when the contact force would turn tensile; slip when the torque needed to hold
//! the joint exceeds breakaway; stick when the slip velocity reaches zero and the holding
//! torque is within breakaway.
//!
//! # Limitations
//! - The contact itself is rigid (infinitely stiff, plus restitution at impact); the sensor's
//!   compliance is its own spring `k_s`. A penalty contact stiffness is not modelled.
//! - Friction impulses during impacts are unlimited while stuck (the joint stays stuck
//!   through an impact) and zero while slipping.
//! - The actuation delay is rounded to a tick.

use crate::error::{Result, SimError};
use crate::law::Law;
use crate::linalg;
use crate::model::{ArmModel, Effects};
use crate::trace::Trace;
use nalgebra::{DMatrix, DVector};

/// Bounces allowed within one controller sample before further impacts in that sample are
/// made plastic (the Zeno limit, see the module docs). A free bounce sequence of
/// restitution `e` from approach speed `v₀` down to the plastic threshold has
/// `ln(v₀ / v_p) / ln(1/e)` bounces in all (≈ 15 for e = 0.6, 0.1 m/s, 10⁻⁴ m/s), spread
/// over several samples: campaigns of the sensible range are unaffected.
pub const MAX_BOUNCES_PER_SAMPLE: u32 = 64;

/// How often (in controller samples) [`HybridSim::run_until`] asks whether to stop.
pub const STOP_CHECK_SAMPLES: usize = 128;

/// Numerical settings of the hybrid simulator.
#[derive(Debug, Clone, PartialEq)]
pub struct HybridOptions {
    /// Internal steps per controller sample (default 4: h = 250 µs at 1 kHz).
    pub substeps_per_sample: u32,
    /// Bisection depth J: events are located to `h / 2^J` (default 18).
    pub bisection_levels: u32,
    /// Approach speeds below this (m/s) make an impact plastic (default 1e-4).
    pub plastic_below_m_s: f64,
    /// Seed of the measurement noise.
    pub seed: u64,
}

impl Default for HybridOptions {
    fn default() -> Self {
        HybridOptions {
            substeps_per_sample: 4,
            bisection_levels: 18,
            plastic_below_m_s: 1e-4,
            seed: 0,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Fric {
    Off,
    Stick,
    SlipPos,
    SlipNeg,
}

impl Fric {
    fn index(self) -> usize {
        match self {
            Fric::Off => 0,
            Fric::Stick => 1,
            Fric::SlipPos => 2,
            Fric::SlipNeg => 3,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum EventKind {
    Gap,
    ContactForce,
    StickUpper,
    StickLower,
    VelPos,
    VelNeg,
}

#[derive(Debug, Clone)]
struct EventFn {
    kind: EventKind,
    a: Vec<f64>,
    b: [f64; 2],
    da: Vec<f64>,
    db: [f64; 2],
    tol: f64,
}

impl EventFn {
    #[inline]
    fn value(&self, x: &[f64], w: [f64; 2]) -> f64 {
        dot(&self.a, x) + self.b[0] * w[0] + self.b[1] * w[1]
    }
}

/// `$call!(N)` with the state length as a literal for the sizes the rigs have (2–7
/// coordinates, with or without a first- or second-order filter), `$call!(0)` (any length) otherwise: the fixed sizes let the compiler unroll.
macro_rules! by_state_len {
    ($len:expr, $call:ident) => {
        match $len {
            4 => $call!(4),
            5 => $call!(5),
            6 => $call!(6),
            7 => $call!(7),
            8 => $call!(8),
            9 => $call!(9),
            10 => $call!(10),
            11 => $call!(11),
            12 => $call!(12),
            13 => $call!(13),
            14 => $call!(14),
            15 => $call!(15),
            16 => $call!(16),
            _ => $call!(0),
        }
    };
}

/// A propagator `(Φ, Γ)` packed for [`step_fixed`]: `Φ` column-major (`nx²`), then `Γ`'s
/// two columns (`nx` each).
fn pack(phi: &[f64], gam: &[f64], nx: usize) -> Vec<f64> {
    let mut out = Vec::with_capacity(nx * nx + 2 * nx);
    for j in 0..nx {
        out.extend((0..nx).map(|i| phi[i * nx + j]));
    }
    for c in 0..2 {
        out.extend((0..nx).map(|i| gam[i * 2 + c]));
    }
    out
}

/// `out = Φ x + Γ w` for `N` states (`N = 0`: any length), the propagator [`pack`]ed.
///
/// Row `i` sums `Γ_i0 w₀ + Γ_i1 w₁` and the even columns in one accumulator, the odd
/// columns in another, in column order, then adds the two: the same operations in the same
/// order for every `N`, so the fixed sizes (which the compiler vectorises across rows)
/// give bit-for-bit the results of the general loop.
#[inline(always)]
fn step_fixed<const N: usize>(packed: &[f64], x: &[f64], w: [f64; 2], out: &mut [f64]) {
    if N == 0 {
        let n = x.len();
        let (g0, g1) = (&packed[n * n..n * n + n], &packed[n * n + n..n * n + 2 * n]);
        for i in 0..n {
            let (mut s0, mut s1) = (g0[i] * w[0] + g1[i] * w[1], 0.0);
            let mut j = 0;
            while j + 1 < n {
                s0 += packed[j * n + i] * x[j];
                s1 += packed[(j + 1) * n + i] * x[j + 1];
                j += 2;
            }
            if j < n {
                s0 += packed[j * n + i] * x[j];
            }
            out[i] = s0 + s1;
        }
        return;
    }
    let x: &[f64; N] = x[..N].try_into().expect("state length");
    let out: &mut [f64; N] = (&mut out[..N]).try_into().expect("state length");
    let col = |j: usize| -> &[f64; N] { packed[j * N..j * N + N].try_into().expect("column") };
    let (g0, g1) = (col(N), col(N + 1));
    let mut s0 = [0.0; N];
    let mut s1 = [0.0; N];
    for i in 0..N {
        s0[i] = g0[i] * w[0] + g1[i] * w[1];
    }
    let mut j = 0;
    while j + 1 < N {
        let (ca, cb) = (col(j), col(j + 1));
        let (xa, xb) = (x[j], x[j + 1]);
        for i in 0..N {
            s0[i] += ca[i] * xa;
            s1[i] += cb[i] * xb;
        }
        j += 2;
    }
    if j < N {
        let ca = col(j);
        for i in 0..N {
            s0[i] += ca[i] * x[j];
        }
    }
    for i in 0..N {
        out[i] = s0[i] + s1[i];
    }
}

/// [`EventFn::value`] for `N` state entries (`N = 0`: any length), summed in the same order
/// (from −0.0, as `Iterator::sum` of `f64` starts), so it is the same value to the bit.
#[inline(always)]
fn value_n<const N: usize>(ev: &EventFn, x: &[f64], w: [f64; 2]) -> f64 {
    if N == 0 {
        return ev.value(x, w);
    }
    let a: &[f64; N] = ev.a[..N].try_into().expect("event length");
    let x: &[f64; N] = x[..N].try_into().expect("state length");
    let mut s = -0.0;
    for i in 0..N {
        s += a[i] * x[i];
    }
    s + ev.b[0] * w[0] + ev.b[1] * w[1]
}

/// Value and rate of an event function at `x` (`N` state entries; `N = 0`: any length).
#[inline(always)]
fn value_rate<const N: usize>(ev: &EventFn, x: &[f64], w: [f64; 2]) -> (f64, f64) {
    let mut h = ev.b[0] * w[0] + ev.b[1] * w[1];
    let mut r = ev.db[0] * w[0] + ev.db[1] * w[1];
    if N == 0 {
        for ((a, da), x) in ev.a.iter().zip(&ev.da).zip(x) {
            h += a * x;
            r += da * x;
        }
    } else {
        let a: &[f64; N] = ev.a[..N].try_into().expect("event length");
        let da: &[f64; N] = ev.da[..N].try_into().expect("event length");
        let x: &[f64; N] = x[..N].try_into().expect("state length");
        for i in 0..N {
            h += a[i] * x[i];
            r += da[i] * x[i];
        }
    }
    (h, r)
}

#[inline]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(a, b)| a * b).sum()
}

struct Phase {
    /// Propagators over 2^j ticks, [`pack`]ed.
    table: Vec<Vec<f64>>,
    /// Propagators over the run's other recurring step lengths (ticks, Φ, Γ): the two parts
    /// of an internal step that the actuation delay splits (one step each, instead of one
    /// per bit of their tick counts).
    custom: Vec<(u64, Vec<f64>)>,
    events: Vec<EventFn>,
}

/// How the tip meets the sensor in this run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Layout {
    /// No sensor in front of the tip (Appendix A).
    Free,
    /// Tip locked to the sensor (Eq. 6).
    Locked,
    /// Sensor as its own mass-spring, unilateral contact.
    Unilateral,
}

/// Simulator state between samples.
#[derive(Debug, Clone)]
struct State {
    x: Vec<f64>,
    contact: bool,
    fric: Fric,
}

/// The hybrid simulator of one model and one experiment configuration.
pub struct HybridSim {
    model: ArmModel,
    opts: HybridOptions,
    layout: Layout,
    nq: usize,
    nx: usize,
    m: DMatrix<f64>,
    k: DMatrix<f64>,
    minv: DMatrix<f64>,
    w_contact: Option<DVector<f64>>,
    gap_m: f64,
    restitution: f64,
    force_row: Vec<f64>,
    meas_force_row: Vec<f64>,
    tip_row: Vec<f64>,
    strain_row: Option<Vec<f64>>,
    /// The hub row over q ([`ArmModel::hub_row`], zero on the sensor's coordinate): torque
    /// and friction act through it, the encoder and the tachometer read it.
    hub: Vec<f64>,
    /// `hub` is `e₀` (the paper's formulation): θ and θ̇ are read without a dot product.
    hub_plain: bool,
    phases: Vec<Option<Phase>>,
    r_x: DMatrix<f64>,
    r_w: DMatrix<f64>,
    a_filter: Option<(usize, f64, f64)>,
    tick_s: f64,
    ticks_per_sample: u64,
    levels: u32,
    delay_ticks: u64,
    /// Step lengths (ticks) with their own propagator in every phase ([`Phase::custom`]).
    custom_lengths: Vec<u64>,
    /// Scratch states of [`HybridSim::advance`].
    scratch: (Vec<f64>, Vec<f64>),
    /// Number of impacts so far.
    pub impacts: usize,
    /// Number of phase changes so far.
    pub events: usize,
    /// Bounces in the current controller sample (see [`MAX_BOUNCES_PER_SAMPLE`]).
    bounces_this_sample: u32,
    /// Impacts made plastic by the Zeno limit so far.
    pub zeno_plastic: usize,
}

impl HybridSim {
    /// Builds the simulator. `contact`: the sensor is in front of the tip (light contact at
    /// rest when `contact_separation` has zero gap; locked when that effect is off).
    pub fn new(model: &ArmModel, contact: bool, opts: HybridOptions) -> Result<HybridSim> {
        if opts.substeps_per_sample == 0 || opts.bisection_levels > 40 {
            return Err(SimError::InvalidInput {
                what: "hybrid options",
                value: opts.substeps_per_sample as f64,
                reason: "need >= 1 substep and <= 40 bisection levels",
            });
        }
        let e: &Effects = &model.effects;
        // Sliding friction above the breakaway level has no consistent motion: the joint
        // breaks away, cannot keep sliding, sticks, breaks away again, at every tick (a
        // 2 s run took 458 s and 9·10⁸ events). Parameter sets come from fits and files too,
        // not only from validated effect specs.
        if let Some((what, value, _)) = e
            .joint_friction
            .as_ref()
            .and_then(|f| f.coulomb_above_breakaway())
        {
            return Err(SimError::InvalidInput {
                what,
                value,
                reason: "Coulomb friction above the breakaway (static) level of its direction: \
                         the joint would stick and slip at every tick",
            });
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
        let n_link = model.n_modes() + 1;
        let (mf, kf) = model.free_matrices();
        let d_link = model.damping_matrix();
        let (m, k, d, nq) = match layout {
            Layout::Free => (mf, kf, d_link, n_link),
            Layout::Locked => {
                let (m, k) = model.locked_matrices()?;
                (m, k, d_link, n_link)
            }
            Layout::Unilateral => {
                let s = model.sensor.as_ref().expect("sensor");
                let c = e.contact_separation.as_ref().expect("contact effect");
                let nq = n_link + 1;
                let mut m = DMatrix::zeros(nq, nq);
                let mut k = DMatrix::zeros(nq, nq);
                let mut d = DMatrix::zeros(nq, nq);
                m.view_mut((0, 0), (n_link, n_link)).copy_from(&mf);
                k.view_mut((0, 0), (n_link, n_link)).copy_from(&kf);
                d.view_mut((0, 0), (n_link, n_link)).copy_from(&d_link);
                m[(n_link, n_link)] = s.mass_kg;
                k[(n_link, n_link)] = s.stiffness_n_per_m;
                d[(n_link, n_link)] =
                    2.0 * c.sensor_zeta * (s.stiffness_n_per_m * s.mass_kg).sqrt();
                (m, k, d, nq)
            }
        };
        let n_filter = match &e.sensor_filter {
            Some(f) if layout != Layout::Free => f.order.clamp(1, 2) as usize,
            _ => 0,
        };
        let nx = 2 * nq + n_filter;
        let minv = m.clone().try_inverse().ok_or(SimError::Singular {
            context: "mass matrix",
        })?;
        let j = model.tip_row();
        let mut tip_row = vec![0.0; nx];
        tip_row[..n_link].copy_from_slice(&j);
        let mut force_row = vec![0.0; nx];
        let mut w_contact = None;
        let (mut gap_m, mut restitution) = (0.0, 0.0);
        match layout {
            Layout::Free => {}
            Layout::Locked => {
                let ks = model.sensor.as_ref().unwrap().stiffness_n_per_m;
                for i in 0..n_link {
                    force_row[i] = ks * j[i];
                }
            }
            Layout::Unilateral => {
                let ks = model.sensor.as_ref().unwrap().stiffness_n_per_m;
                force_row[n_link] = ks;
                let mut w = DVector::zeros(nq);
                for i in 0..n_link {
                    w[i] = -j[i];
                }
                w[n_link] = 1.0;
                w_contact = Some(w);
                let c = e.contact_separation.as_ref().unwrap();
                gap_m = c.gap_m;
                restitution = c.restitution;
            }
        }
        let strain_row = model.strain_gain.as_ref().map(|(_, g)| {
            let mut r = vec![0.0; nx];
            r[1..1 + g.len()].copy_from_slice(g);
            r
        });
        let mut hub = vec![0.0; nq];
        hub[..n_link].copy_from_slice(&model.hub_row());
        let hub_plain = !e.hub_root_coupling;
        // rhs = R_x x + R_w w with R_x = [−K, −D, 0], R_w = [g, g τ_offset].
        let mut r_x = DMatrix::zeros(nq, nx);
        r_x.view_mut((0, 0), (nq, nq)).copy_from(&(-&k));
        r_x.view_mut((0, nq), (nq, nq)).copy_from(&(-&d));
        let mut r_w = DMatrix::zeros(nq, 2);
        for i in 0..nq {
            r_w[(i, 0)] = hub[i];
            r_w[(i, 1)] = hub[i] * model.torque_offset_nm;
        }
        let mut meas_force_row = force_row.clone();
        let a_filter = if n_filter > 0 {
            let f = e.sensor_filter.as_ref().unwrap();
            // Filter states are kept in metres of sensor deflection (force / scale) and the
            // second one divided by ω, so that their entries in A are of the size of the
            // mechanical ones: the Padé solve pivots across blocks, and newton-sized filter
            // states (entries ~ k_s ω² ≈ 1e12) would leak round-off into the mechanics.
            let scale = force_row
                .iter()
                .fold(0.0f64, |m, v| m.max(v.abs()))
                .max(1.0);
            meas_force_row = vec![0.0; nx];
            meas_force_row[2 * nq] = scale;
            Some((n_filter, std::f64::consts::TAU * f.cutoff_hz, scale))
        } else {
            None
        };
        let sub = 1u64 << opts.bisection_levels;
        let ticks_per_sample = sub * opts.substeps_per_sample as u64;
        let tick_s = model.sample_period_s / ticks_per_sample as f64;
        let delay_ticks = match e.actuation_delay_s {
            Some(dl) if dl.is_finite() && dl >= 0.0 => (dl / tick_s).round() as u64,
            Some(dl) => {
                return Err(SimError::InvalidInput {
                    what: "actuation_delay_s",
                    value: dl,
                    reason: "must be >= 0",
                })
            }
            None => 0,
        };
        // The delay splits one internal step per sample at `r` ticks into r and sub − r.
        let r = (delay_ticks % ticks_per_sample) % sub;
        let custom_lengths = if r == 0 { Vec::new() } else { vec![r, sub - r] };
        Ok(HybridSim {
            model: model.clone(),
            levels: opts.bisection_levels,
            opts,
            layout,
            nq,
            nx,
            m,
            k,
            minv,
            w_contact,
            gap_m,
            restitution,
            force_row,
            meas_force_row,
            tip_row,
            strain_row,
            hub,
            hub_plain,
            phases: (0..8).map(|_| None).collect(),
            r_x,
            r_w,
            a_filter,
            tick_s,
            ticks_per_sample,
            delay_ticks,
            custom_lengths,
            scratch: (vec![0.0; nx], vec![0.0; nx]),
            impacts: 0,
            bounces_this_sample: 0,
            zeno_plastic: 0,
            events: 0,
        })
    }

    /// State dimension.
    pub fn n_x(&self) -> usize {
        self.nx
    }

    /// Internal step h in s.
    pub fn internal_step_s(&self) -> f64 {
        self.model.sample_period_s / self.opts.substeps_per_sample as f64
    }

    /// Event location resolution (one tick) in s.
    pub fn tick_s(&self) -> f64 {
        self.tick_s
    }

    /// Mechanical energy `½ q̇ᵀ M q̇ + ½ qᵀ K q` of a state.
    pub fn energy(&self, x: &[f64]) -> f64 {
        let nq = self.nq;
        let q = DVector::from_column_slice(&x[..nq]);
        let v = DVector::from_column_slice(&x[nq..2 * nq]);
        0.5 * v.dot(&(&self.m * &v)) + 0.5 * q.dot(&(&self.k * &q))
    }

    /// Hub angle `g · q` of a state.
    #[inline]
    fn hub_angle(&self, x: &[f64]) -> f64 {
        if self.hub_plain {
            x[0]
        } else {
            dot(&self.hub, &x[..self.nq])
        }
    }

    /// Hub rate `g · q̇` of a state.
    #[inline]
    fn hub_rate(&self, x: &[f64]) -> f64 {
        if self.hub_plain {
            x[self.nq]
        } else {
            dot(&self.hub, &x[self.nq..2 * self.nq])
        }
    }

    fn phase_index(contact: bool, fric: Fric) -> usize {
        (contact as usize) * 4 + fric.index()
    }

    fn friction(&self) -> Option<&crate::model::JointFriction> {
        self.model.effects.joint_friction.as_ref()
    }

    fn build_phase(&self, contact: bool, fric: Fric) -> Result<Phase> {
        let (nq, nx) = (self.nq, self.nx);
        let mut cols: Vec<DVector<f64>> = Vec::new();
        if contact {
            cols.push(
                self.w_contact
                    .clone()
                    .expect("contact needs the unilateral layout"),
            );
        }
        if fric == Fric::Stick {
            cols.push(DVector::from_column_slice(&self.hub));
        }
        let na = cols.len();
        let mut kkt = DMatrix::zeros(nq + na, nq + na);
        kkt.view_mut((0, 0), (nq, nq)).copy_from(&self.m);
        for (c, w) in cols.iter().enumerate() {
            for i in 0..nq {
                kkt[(i, nq + c)] = -w[i];
                kkt[(nq + c, i)] = w[i];
            }
        }
        let mut r_w = self.r_w.clone();
        if let Some(f) = self.friction() {
            let level = match fric {
                Fric::SlipPos => -f.coulomb_pos(),
                Fric::SlipNeg => f.coulomb_neg(),
                _ => 0.0,
            };
            if level != 0.0 {
                for i in 0..nq {
                    if self.hub[i] != 0.0 {
                        r_w[(i, 1)] += level * self.hub[i];
                    }
                }
            }
        }
        let mut rhs = DMatrix::zeros(nq + na, nx + 2);
        rhs.view_mut((0, 0), (nq, nx)).copy_from(&self.r_x);
        rhs.view_mut((0, nx), (nq, 2)).copy_from(&r_w);
        let sol = kkt.lu().solve(&rhs).ok_or(SimError::Singular {
            context: "constrained dynamics (KKT)",
        })?;
        let mut a = vec![0.0; nx * nx];
        let mut b = vec![0.0; nx * 2];
        for i in 0..nq {
            a[i * nx + nq + i] = 1.0;
            for jj in 0..nx {
                a[(nq + i) * nx + jj] = sol[(i, jj)];
            }
            b[(nq + i) * 2] = sol[(i, nx)];
            b[(nq + i) * 2 + 1] = sol[(i, nx + 1)];
        }
        if let Some((order, w, scale)) = self.a_filter {
            // Input u = force / scale. Order 1: ż = ω (u − z). Order 2 (Butterworth):
            // ż₁ = ω z₂, ż₂ = ω (u − z₁) − √2 ω z₂.
            let z = 2 * nq;
            if order == 1 {
                for jj in 0..nx {
                    a[z * nx + jj] += w * self.force_row[jj] / scale;
                }
                a[z * nx + z] -= w;
            } else {
                a[z * nx + z + 1] = w;
                for jj in 0..nx {
                    a[(z + 1) * nx + jj] += w * self.force_row[jj] / scale;
                }
                a[(z + 1) * nx + z] -= w;
                a[(z + 1) * nx + z + 1] -= std::f64::consts::SQRT_2 * w;
            }
        }
        let lam_row = |c: usize| -> (Vec<f64>, [f64; 2]) {
            let r = nq + c;
            (
                (0..nx).map(|jj| sol[(r, jj)]).collect(),
                [sol[(r, nx)], sol[(r, nx + 1)]],
            )
        };
        let mut events = Vec::new();
        let mk = |kind, av: Vec<f64>, bv: [f64; 2], tol| {
            let mut da = vec![0.0; nx];
            for jj in 0..nx {
                da[jj] = (0..nx).map(|i| av[i] * a[i * nx + jj]).sum();
            }
            let db = [
                (0..nx).map(|i| av[i] * b[i * 2]).sum::<f64>(),
                (0..nx).map(|i| av[i] * b[i * 2 + 1]).sum::<f64>(),
            ];
            EventFn {
                kind,
                a: av,
                b: bv,
                da,
                db,
                tol,
            }
        };
        if self.layout == Layout::Unilateral {
            if contact {
                let (lx, lw) = lam_row(0);
                events.push(mk(EventKind::ContactForce, lx, lw, 1e-9));
            } else {
                let w = self.w_contact.as_ref().unwrap();
                let mut av = vec![0.0; nx];
                av[..nq].copy_from_slice(w.as_slice());
                events.push(mk(EventKind::Gap, av, [0.0, self.gap_m], 1e-12));
            }
        }
        if let Some(f) = self.friction() {
            match fric {
                Fric::Stick => {
                    let (lx, lw) = lam_row(na - 1);
                    // λ is the holding torque: above the negative-direction breakaway the
                    // joint slips negative, below minus the positive one it slips positive.
                    let neg: Vec<f64> = lx.iter().map(|v| -v).collect();
                    events.push(mk(
                        EventKind::StickUpper,
                        neg,
                        [-lw[0], f.static_neg() - lw[1]],
                        1e-12,
                    ));
                    events.push(mk(
                        EventKind::StickLower,
                        lx,
                        [lw[0], f.static_pos() + lw[1]],
                        1e-12,
                    ));
                }
                Fric::SlipPos | Fric::SlipNeg => {
                    let sign = if fric == Fric::SlipPos { 1.0 } else { -1.0 };
                    let mut av = vec![0.0; nx];
                    for i in 0..nq {
                        av[nq + i] = sign * self.hub[i];
                    }
                    let kind = if fric == Fric::SlipPos {
                        EventKind::VelPos
                    } else {
                        EventKind::VelNeg
                    };
                    events.push(mk(kind, av, [0.0, 0.0], 1e-12));
                }
                Fric::Off => {}
            }
        }
        // Propagators: one tick by the matrix exponential, then squaring up to 2^J ticks.
        let (phi0, gam0) = linalg::zoh(&a, &b, nx, 2, self.tick_s);
        let mut table = Vec::with_capacity(self.levels as usize + 1);
        table.push((phi0, gam0));
        let mut tmp = vec![0.0; nx * nx];
        for _ in 0..self.levels {
            let (p, g) = table.last().unwrap();
            linalg::matmul(p, p, &mut tmp, nx);
            let g2 = gamma_then(p, g, g, nx);
            table.push((tmp.clone(), g2));
        }
        // Other step lengths: the product of the table's entries for their bits (the same
        // propagator as stepping bit by bit: (Φ, Γ) ← (Φ_j Φ, Φ_j Γ + Γ_j)).
        let custom = self
            .custom_lengths
            .iter()
            .map(|&len| {
                let mut phi = vec![0.0; nx * nx];
                for i in 0..nx {
                    phi[i * nx + i] = 1.0;
                }
                let mut gam = vec![0.0; nx * 2];
                for (j, (pj, gj)) in table.iter().enumerate() {
                    if len >> j & 1 == 0 {
                        continue;
                    }
                    linalg::matmul(pj, &phi, &mut tmp, nx);
                    gam = gamma_then(pj, gj, &gam, nx);
                    phi.copy_from_slice(&tmp);
                }
                (len, pack(&phi, &gam, nx))
            })
            .collect();
        Ok(Phase {
            table: table.iter().map(|(p, g)| pack(p, g, nx)).collect(),
            custom,
            events,
        })
    }

    fn ensure_phase(&mut self, contact: bool, fric: Fric) -> Result<usize> {
        let i = Self::phase_index(contact, fric);
        if self.phases[i].is_none() {
            self.phases[i] = Some(self.build_phase(contact, fric)?);
        }
        Ok(i)
    }

    /// True when some event function goes below its tolerance over the step x0 → x1 of
    /// `len_s` seconds (at the end, or inside by the cubic Hermite interpolant), for states
    /// of `N` entries (`N = 0`: any length).
    #[inline(always)]
    fn violated_n<const N: usize>(
        p: &Phase,
        x0: &[f64],
        x1: &[f64],
        w: [f64; 2],
        len_s: f64,
    ) -> bool {
        for ev in &p.events {
            let (h1, r1) = value_rate::<N>(ev, x1, w);
            if h1 < -ev.tol {
                return true;
            }
            let d1 = r1 * len_s;
            if d1 <= 0.0 {
                continue;
            }
            let (h0, r0) = value_rate::<N>(ev, x0, w);
            let d0 = r0 * len_s;
            if d0 < 0.0 {
                // p'(s) = a s² + b s + c on [0, 1].
                let qa = 6.0 * h0 + 3.0 * d0 - 6.0 * h1 + 3.0 * d1;
                let qb = -6.0 * h0 - 4.0 * d0 + 6.0 * h1 - 2.0 * d1;
                let qc = d0;
                let herm = |s: f64| {
                    let s2 = s * s;
                    let s3 = s2 * s;
                    h0 * (2.0 * s3 - 3.0 * s2 + 1.0)
                        + d0 * (s3 - 2.0 * s2 + s)
                        + h1 * (-2.0 * s3 + 3.0 * s2)
                        + d1 * (s3 - s2)
                };
                let mut roots = [f64::NAN; 2];
                if qa.abs() < 1e-300 {
                    if qb != 0.0 {
                        roots[0] = -qc / qb;
                    }
                } else {
                    let disc = qb * qb - 4.0 * qa * qc;
                    if disc >= 0.0 {
                        let sq = disc.sqrt();
                        roots = [(-qb - sq) / (2.0 * qa), (-qb + sq) / (2.0 * qa)];
                    }
                }
                for s in roots {
                    if s > 0.0 && s < 1.0 && herm(s) < -ev.tol {
                        return true;
                    }
                }
            }
        }
        false
    }

    /// Advances `ticks` ticks under constant input `w`, handling events.
    fn advance(&mut self, st: &mut State, ticks: u64, w: [f64; 2]) -> Result<()> {
        let (mut x1, mut xt) = std::mem::take(&mut self.scratch);
        macro_rules! fixed {
            ($n:literal) => {
                self.advance_with::<$n>(st, ticks, w, &mut x1, &mut xt)
            };
        }
        let out = by_state_len!(self.nx, fixed);
        self.scratch = (x1, xt);
        out
    }

    #[inline(always)]
    fn advance_with<const N: usize>(
        &mut self,
        st: &mut State,
        mut ticks: u64,
        w: [f64; 2],
        x1: &mut Vec<f64>,
        xt: &mut Vec<f64>,
    ) -> Result<()> {
        self.settle::<N>(st, w)?;
        let nx = self.nx;
        x1.resize(nx, 0.0);
        xt.resize(nx, 0.0);
        while ticks > 0 {
            let pi = Self::phase_index(st.contact, st.fric);
            let p = self.phases[pi].as_ref().expect("phase built by settle");
            // The longest table step that fits, or the whole remainder when it is one of
            // the recurring lengths with a propagator of its own.
            let level = (63 - ticks.leading_zeros()).min(self.levels) as usize;
            let len = match p.custom.iter().find(|c| c.0 == ticks) {
                Some((len, packed)) => {
                    step_fixed::<N>(packed, &st.x, w, x1);
                    *len
                }
                None => {
                    step_fixed::<N>(&p.table[level], &st.x, w, x1);
                    1u64 << level
                }
            };
            let len_s = len as f64 * self.tick_s;
            if !Self::violated_n::<N>(p, &st.x, x1, w, len_s) {
                std::mem::swap(&mut st.x, x1);
                ticks -= len;
                continue;
            }
            // Locate: descend the table, keeping every sub-step (short of the whole step's
            // last tick) after which nothing is violated.
            let mut consumed = 0u64;
            for j in (0..=level).rev() {
                if consumed + (1u64 << j) >= len {
                    continue;
                }
                step_fixed::<N>(&p.table[j], &st.x, w, xt);
                let len_s = (1u64 << j) as f64 * self.tick_s;
                if !Self::violated_n::<N>(p, &st.x, xt, w, len_s) {
                    std::mem::swap(&mut st.x, xt);
                    consumed += 1 << j;
                }
            }
            step_fixed::<N>(&p.table[0], &st.x, w, xt);
            // Within the last tick, place the state where the first crossing event function
            // is zero by linear interpolation (event functions are linear in x; the error is
            // O(δ² ẍ), far below the tick itself), then make that transition.
            let mut first: Option<(f64, EventKind)> = None;
            for ev in &p.events {
                let (hb, ha) = (ev.value(&st.x, w), ev.value(xt, w));
                if ha < -ev.tol && hb > ha {
                    let f = (hb / (hb - ha)).clamp(0.0, 1.0);
                    if first.is_none_or(|(g, _)| f < g) {
                        first = Some((f, ev.kind));
                    }
                }
            }
            consumed += 1;
            match first {
                Some((frac, kind)) => {
                    for i in 0..nx {
                        st.x[i] += frac * (xt[i] - st.x[i]);
                    }
                    self.apply_event(st, kind);
                }
                None => std::mem::swap(&mut st.x, xt),
            }
            ticks -= consumed;
            self.settle::<N>(st, w)?;
        }
        Ok(())
    }

    /// Resolves every violated condition at the current instant (impact, separation, slip,
    /// stick), possibly several in a row; builds the phases it enters. For states of `N`
    /// entries (`N = 0`: any length; unrolled for `N > 0` with the same arithmetic): it runs
    /// once per controller sample at least.
    #[inline(always)]
    fn settle<const N: usize>(&mut self, st: &mut State, w: [f64; 2]) -> Result<()> {
        for _ in 0..16 {
            let pi = self.ensure_phase(st.contact, st.fric)?;
            let p = self.phases[pi].as_ref().unwrap();
            let Some(kind) = p
                .events
                .iter()
                .find(|e| value_n::<N>(e, &st.x, w) < -e.tol)
                .map(|e| e.kind)
            else {
                return Ok(());
            };
            self.apply_event(st, kind);
        }
        // Sixteen transitions at one instant: accept the current phase (a grazing corner case).
        Ok(())
    }

    fn apply_event(&mut self, st: &mut State, kind: EventKind) {
        self.events += 1;
        match kind {
            EventKind::Gap => self.impact(st),
            EventKind::ContactForce => st.contact = false,
            EventKind::StickUpper => st.fric = Fric::SlipNeg,
            EventKind::StickLower => st.fric = Fric::SlipPos,
            EventKind::VelPos | EventKind::VelNeg => {
                // A continuous crossing (interpolated to θ̇ ≈ 0) starts sticking; a velocity
                // that jumped across zero (an impact impulse) just reverses the slip.
                let v = self.hub_rate(&st.x);
                if v.abs() <= 1e-9 {
                    self.zero_hub_rate(&mut st.x);
                    st.fric = Fric::Stick;
                } else {
                    st.fric = if v > 0.0 {
                        Fric::SlipPos
                    } else {
                        Fric::SlipNeg
                    };
                }
            }
        }
    }

    /// Sets the hub rate to zero: `θ̇ = 0` in the paper's formulation; with the hub on the
    /// root slope the mass-consistent projection `Δq̇ = −M⁻¹g (gᵀM⁻¹g)⁻¹ (g · q̇)` (the
    /// least kinetic-energy change that stops the hub).
    fn zero_hub_rate(&self, x: &mut [f64]) {
        let nq = self.nq;
        if self.hub_plain {
            x[nq] = 0.0;
            return;
        }
        let rate = self.hub_rate(x);
        let g = DVector::from_column_slice(&self.hub);
        let mg = &self.minv * &g;
        let gmg = g.dot(&mg);
        if gmg > 0.0 {
            for i in 0..nq {
                x[nq + i] -= mg[i] * rate / gmg;
            }
        }
    }

    /// Newton impact between tip and sensor: `W q̇⁺ = −e W q̇⁻` (plastic below the threshold);
    /// the joint stays stuck through the impact when it is stuck.
    fn impact(&mut self, st: &mut State) {
        let nq = self.nq;
        let w = self.w_contact.clone().expect("impact needs contact");
        // Project the position onto the contact surface (the gap closed within one tick).
        let g = self.gap_m + w.dot(&DVector::from_column_slice(&st.x[..nq]));
        st.x[nq - 1] -= g;
        let v = DVector::from_column_slice(&st.x[nq..2 * nq]);
        let vn = w.dot(&v);
        // A bounce needs a real approach speed: otherwise (grazing, or below the plastic
        // threshold) the tip stays on the sensor and the contact force decides what follows.
        let mut bounce = self.restitution > 0.0
            && self.restitution * (-vn) > self.opts.plastic_below_m_s.max(1e-9);
        if bounce {
            if self.bounces_this_sample >= MAX_BOUNCES_PER_SAMPLE {
                bounce = false;
                self.zeno_plastic += 1;
            } else {
                self.bounces_this_sample += 1;
            }
        }
        let target_n = if bounce { -self.restitution * vn } else { 0.0 };
        let mut cols = vec![w.clone()];
        if st.fric == Fric::Stick {
            cols.push(DVector::from_column_slice(&self.hub));
        }
        let wm = DMatrix::from_columns(&cols);
        let g_mat = wm.transpose() * &self.minv * &wm;
        let mut target = DVector::zeros(cols.len());
        target[0] = target_n;
        let rhs = target - wm.transpose() * &v;
        if let Some(lam) = g_mat.lu().solve(&rhs) {
            let dv = &self.minv * &wm * lam;
            for i in 0..nq {
                st.x[nq + i] += dv[i];
            }
        }
        self.impacts += 1;
        st.contact = !bounce;
        // The impulse may reverse a slipping joint: friction follows the new velocity.
        if matches!(st.fric, Fric::SlipPos | Fric::SlipNeg) {
            let v = self.hub_rate(&st.x);
            st.fric = if v > 0.0 {
                Fric::SlipPos
            } else if v < 0.0 {
                Fric::SlipNeg
            } else {
                Fric::Stick
            };
        }
    }

    /// Runs `n_samples` controller samples of `law` from state `x0` (rest when `None`).
    pub fn run(&mut self, law: &Law, n_samples: usize, x0: Option<&[f64]>) -> Result<Trace> {
        self.run_with_state(law, n_samples, x0).map(|(t, _)| t)
    }

    /// As [`Self::run`], also returning the state after the last sample's interval.
    /// Contact at the start is taken from the geometry (gap closed), stick from θ̇ = 0.
    pub fn run_with_state(
        &mut self,
        law: &Law,
        n_samples: usize,
        x0: Option<&[f64]>,
    ) -> Result<(Trace, Vec<f64>)> {
        self.run_until(law, n_samples, x0, &mut |_| false)
    }

    /// As [`Self::run_with_state`], asking `stop` with the trace so far every
    /// [`STOP_CHECK_SAMPLES`] samples: when it says so, the run ends there (a shorter trace).
    /// For searches that drop a candidate as soon as its cost is known to be too high.
    pub fn run_until(
        &mut self,
        law: &Law,
        n_samples: usize,
        x0: Option<&[f64]>,
        stop: &mut dyn FnMut(&Trace) -> bool,
    ) -> Result<(Trace, Vec<f64>)> {
        let nx = self.nx;
        let nq = self.nq;
        let mut x = vec![0.0; nx];
        if let Some(x0) = x0 {
            if x0.len() != nx {
                return Err(SimError::InvalidInput {
                    what: "initial state length",
                    value: x0.len() as f64,
                    reason: "must equal n_x",
                });
            }
            x.copy_from_slice(x0);
        }
        let fric = match self.friction() {
            None => Fric::Off,
            Some(_) if self.hub_rate(&x) > 0.0 => Fric::SlipPos,
            Some(_) if self.hub_rate(&x) < 0.0 => Fric::SlipNeg,
            Some(_) => Fric::Stick,
        };
        let contact = self.layout == Layout::Unilateral
            && self.gap_m + dot(self.w_contact.as_ref().unwrap().as_slice(), &x[..nq]) <= 1e-12;
        let mut st = State { x, contact, fric };
        let ts = self.model.sample_period_s;
        let mut sampler = crate::sampling::Sampler::new(&self.model, self.opts.seed);
        let has_force = self.layout != Layout::Free;
        let mut tr = Trace::with_capacity(n_samples, ts, has_force, self.strain_row.is_some());
        let mut contact_flags = Vec::with_capacity(n_samples);
        let mut applied: Vec<f64> = Vec::with_capacity(n_samples);
        let (d_periods, d_offset) = (
            self.delay_ticks / self.ticks_per_sample,
            self.delay_ticks % self.ticks_per_sample,
        );
        let mut memory = law.memory();
        for k in 0..n_samples {
            self.bounces_this_sample = 0;
            let t = k as f64 * ts;
            let (force, theta, theta_dot) = sampler.signals(
                dot(&self.meas_force_row, &st.x),
                self.hub_angle(&st.x),
                self.hub_rate(&st.x),
            );
            let u = law.step(&mut memory, k, t, force, theta, theta_dot);
            tr.t.push(t);
            tr.tau_cmd.push(u);
            tr.theta.push(theta);
            tr.theta_dot.push(theta_dot);
            if has_force {
                tr.force.push(force);
            }
            tr.tip_m.push(dot(&self.tip_row, &st.x));
            if let (Some(s), Some(r)) = (tr.strain.as_mut(), self.strain_row.as_ref()) {
                s.push(sampler.strain(dot(r, &st.x)));
            }
            contact_flags.push(self.layout != Layout::Unilateral || st.contact);
            applied.push(sampler.applied(u));
            let cmd = |i: i64| if i >= 0 { applied[i as usize] } else { 0.0 };
            let k_i = k as i64;
            if d_offset == 0 {
                self.advance(
                    &mut st,
                    self.ticks_per_sample,
                    [cmd(k_i - d_periods as i64), 1.0],
                )?;
            } else {
                self.advance(&mut st, d_offset, [cmd(k_i - d_periods as i64 - 1), 1.0])?;
                self.advance(
                    &mut st,
                    self.ticks_per_sample - d_offset,
                    [cmd(k_i - d_periods as i64), 1.0],
                )?;
            }
            if st.x.iter().any(|v| !v.is_finite()) {
                break;
            }
            if (k + 1) % STOP_CHECK_SAMPLES == 0 && k + 1 < n_samples && stop(&tr) {
                break;
            }
        }
        if self.layout == Layout::Unilateral {
            tr.in_contact = Some(contact_flags);
        }
        tr.impacts = self.impacts;
        Ok((tr, st.x))
    }
}

/// The input matrix of a step `(Φ_a, Γ_a)` taken after a step with input matrix `Γ_b`:
/// `Γ_a + Φ_a Γ_b` (`nx × 2`, row-major; `Φ_a` is `nx × nx`).
fn gamma_then(phi_a: &[f64], gam_a: &[f64], gam_b: &[f64], nx: usize) -> Vec<f64> {
    let mut g = gam_a.to_vec();
    for i in 0..nx {
        for c in 0..2 {
            g[i * 2 + c] += (0..nx)
                .map(|jj| phi_a[i * nx + jj] * gam_b[jj * 2 + c])
                .sum::<f64>();
        }
    }
    g
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The fixed-size steps give bit for bit the general loop's `Φ x + Γ w`, for every size
    /// [`by_state_len`] dispatches (odd sizes are the first-order filter's).
    #[test]
    fn fixed_size_steps_equal_the_general_loop_bitwise() {
        let mut rng = crate::rng::Rng::new(11);
        for n in 4..=16usize {
            for _ in 0..20 {
                let phi: Vec<f64> = (0..n * n).map(|_| rng.normal()).collect();
                let gam: Vec<f64> = (0..2 * n).map(|_| rng.normal()).collect();
                let x: Vec<f64> = (0..n).map(|_| rng.normal() * 1e-3).collect();
                let w = [rng.normal(), 1.0];
                let packed = pack(&phi, &gam, n);
                let mut general = vec![0.0; n];
                step_fixed::<0>(&packed, &x, w, &mut general);
                let mut fixed = vec![0.0; n];
                macro_rules! call {
                    ($k:literal) => {
                        step_fixed::<$k>(&packed, &x, w, &mut fixed)
                    };
                }
                by_state_len!(n, call);
                for i in 0..n {
                    assert_eq!(fixed[i].to_bits(), general[i].to_bits(), "n = {n}, row {i}");
                    // And the value itself: row i of Φ (row-major) times x, plus Γ w.
                    let want: f64 = (0..n).map(|j| phi[i * n + j] * x[j]).sum::<f64>()
                        + gam[2 * i] * w[0]
                        + gam[2 * i + 1] * w[1];
                    assert!(
                        (fixed[i] - want).abs() <= 1e-12 * (1.0 + want.abs()),
                        "n = {n}"
                    );
                }
            }
        }
    }
}
