//! Closed-loop poles of the discrete locked model under Eq. 9, the critical gain, and sweeps.
//!
//! With `u_k = K_f (H x_k − f_d) − K_v θ̇_k + l f_d`, the homogeneous part of the loop is
//! `x_{k+1} = (Φ + Γ (K_f H − K_v h_θ̇)) x_k` (`h_θ̇` the tachometer's row: `e_θ̇ᵀ` in the
//! paper's formulation); its eigenvalues are the closed-loop poles.

use crate::classify::{classify_run, Classification, ClassifySettings};
use crate::error::{Result, SimError};
use crate::hybrid::{HybridOptions, HybridSim};
use crate::law::{ExplicitForce, Law};
use crate::linalg;
use crate::model::{ArmModel, Discrete};
use crate::trace::{RunClass, Trace};
use nalgebra::Complex;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Closed-loop matrix `Φ + Γ (K_f H − K_v h_θ̇)` (row-major).
pub fn closed_loop_matrix(d: &Discrete, kf: f64, kv: f64) -> Vec<f64> {
    let nx = d.n_x();
    let mut a = d.phi.clone();
    for i in 0..nx {
        for j in 0..nx {
            let mut kj = kf * d.continuous.h_force[j];
            let rate = d.continuous.h_theta_dot[j];
            if rate != 0.0 {
                kj -= kv * rate;
            }
            a[i * nx + j] += d.gamma[i] * kj;
        }
    }
    a
}

/// Closed-loop poles (eigenvalues of the closed-loop matrix), by modulus, largest first.
pub fn closed_loop_poles(d: &Discrete, kf: f64, kv: f64) -> Vec<Complex<f64>> {
    let nx = d.n_x();
    let m = linalg::from_flat(&closed_loop_matrix(d, kf, kv), nx, nx);
    let mut p: Vec<Complex<f64>> = m.complex_eigenvalues().iter().copied().collect();
    p.sort_by(|a, b| b.norm().total_cmp(&a.norm()));
    p
}

/// Largest pole modulus.
pub fn spectral_radius(d: &Discrete, kf: f64, kv: f64) -> f64 {
    closed_loop_poles(d, kf, kv)
        .first()
        .map(|p| p.norm())
        .unwrap_or(0.0)
}

/// Pole moduli within this of 1 count as on the unit circle (the undamped model at `K_f = 0`
/// has its poles exactly there).
pub const UNIT_CIRCLE_TOL: f64 = 1e-9;

/// Smallest `K_f ≥ 0` at which the closed loop has a pole of modulus ≥ 1 (cli.md), to `tol`.
/// Scans `K_f` on a grid of step 1e-3 up to `kf_max`, then bisects the first unstable cell.
/// `None` when the loop is stable on the whole range.
pub fn critical_kf(d: &Discrete, kv: f64, kf_max: f64, tol: f64) -> Option<f64> {
    let unstable = |kf: f64| spectral_radius(d, kf, kv) >= 1.0 - UNIT_CIRCLE_TOL;
    if unstable(0.0) {
        return Some(0.0);
    }
    let step = 1e-3;
    let mut lo = 0.0;
    let mut k = 1;
    loop {
        let hi = (k as f64 * step).min(kf_max);
        if unstable(hi) {
            let (mut a, mut b) = (lo, hi);
            while b - a > tol {
                let m = 0.5 * (a + b);
                if unstable(m) {
                    b = m;
                } else {
                    a = m;
                }
            }
            return Some(0.5 * (a + b));
        }
        if hi >= kf_max {
            return None;
        }
        lo = hi;
        k += 1;
    }
}

/// One cell of a `K_f × K_v` sweep.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepCell {
    /// K_f.
    pub kf: f64,
    /// K_v.
    pub kv: f64,
    /// Largest closed-loop pole modulus.
    pub spectral_radius: f64,
    /// True when every pole is strictly inside the unit circle.
    pub stable: bool,
}

/// Spectral radius over the grid `kfs × kvs` (row-major: kv outer, kf inner).
pub fn sweep(d: &Discrete, kfs: &[f64], kvs: &[f64]) -> Vec<SweepCell> {
    let mut out = Vec::with_capacity(kfs.len() * kvs.len());
    for &kv in kvs {
        for &kf in kfs {
            let r = spectral_radius(d, kf, kv);
            out.push(SweepCell {
                kf,
                kv,
                spectral_radius: r,
                stable: r < 1.0 - UNIT_CIRCLE_TOL,
            });
        }
    }
    out
}

/// The open-then-closed preload scheme of Fig. 11: `preload_nm` held until `switch_time_s`,
/// then Eq. 9.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Preload {
    /// Held torque, N·m.
    pub preload_nm: f64,
    /// Switch time, s.
    pub switch_time_s: f64,
}

/// One replay of cli.md's `fitted` test: Eq. 9 from rest in light contact for `closed_loop_s`
/// (5 s), or after a preload phase; judged over the last second by [`classify_run`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ReplaySpec {
    /// K_v, N·m·s/rad.
    pub kv: f64,
    /// f_d, N.
    pub fd: f64,
    /// Preload before closing the loop (`None`: Eq. 9 from the first sample).
    pub preload: Option<Preload>,
    /// Closed-loop time, s (cli.md: 5).
    pub closed_loop_s: f64,
    /// Classification settings (cli.md: last second, 10 % of f_d, no noise allowance).
    pub classify: ClassifySettings,
}

impl ReplaySpec {
    /// cli.md's test at these gains.
    pub fn new(kv: f64, fd: f64) -> ReplaySpec {
        ReplaySpec {
            kv,
            fd,
            preload: None,
            closed_loop_s: 5.0,
            classify: ClassifySettings::default(),
        }
    }

    /// The control law at `kf`.
    pub fn law(&self, kf: f64, length_m: f64) -> Law {
        let law = ExplicitForce {
            kf,
            kv: self.kv,
            fd: self.fd,
            length_m,
        };
        match self.preload {
            None => Law::Explicit { law },
            Some(p) => Law::HoldThenClose {
                preload_nm: p.preload_nm,
                switch_time_s: p.switch_time_s,
                law,
            },
        }
    }

    /// Run length in s.
    pub fn duration_s(&self) -> f64 {
        self.closed_loop_s + self.preload.map(|p| p.switch_time_s).unwrap_or(0.0)
    }
}

/// A model prepared for replays: every effect kept, measurement noise off (quantisation kept,
/// it is deterministic). Replays are deterministic and independent of each other.
///
/// cli.md's test starts *in light contact*: for [`Replayer::run`] a contact gap of the model
/// is closed (gap 0). Nothing restores θ (the joint has no stiffness and friction acts on θ̇),
/// so this is the same as starting the model with its gap at `θ₀ = gap / l`, tip on the
/// sensor. [`Replayer::run_law`] (replaying logged runs) keeps the gap: logged runs start
/// from the rig's rest position.
#[derive(Debug, Clone)]
pub struct Replayer {
    model: ArmModel,
    light_contact: ArmModel,
}

impl Replayer {
    /// Prepares `model` (noise switched off).
    pub fn new(model: &ArmModel) -> Replayer {
        let mut m = model.clone();
        m.measurement.force_noise_n = 0.0;
        m.measurement.theta_noise_rad = 0.0;
        m.measurement.theta_dot_noise_rad_s = 0.0;
        m.measurement.strain_noise = 0.0;
        let mut light_contact = m.clone();
        if let Some(c) = light_contact.effects.contact_separation.as_mut() {
            c.gap_m = 0.0;
        }
        Replayer {
            model: m,
            light_contact,
        }
    }

    /// The noise-free model replayed.
    pub fn model(&self) -> &ArmModel {
        &self.model
    }

    /// One replay at `kf`: the trace and its classification.
    pub fn run(&self, kf: f64, spec: &ReplaySpec) -> Result<(Trace, Classification)> {
        let m = &self.light_contact;
        if m.sensor.is_none() {
            return Err(SimError::MissingRigData {
                rig: m.rig.clone(),
                what: "force sensor",
            });
        }
        for (what, v) in [("kf", kf), ("kv", spec.kv), ("f_d", spec.fd)] {
            if !v.is_finite() {
                return Err(SimError::InvalidInput {
                    what,
                    value: v,
                    reason: "must be finite",
                });
            }
        }
        let law = spec.law(kf, m.length_m);
        let n = (spec.duration_s() / m.sample_period_s).round() as usize + 1;
        let mut sim = HybridSim::new(m, true, HybridOptions::default())?;
        let tr = sim.run(&law, n, None)?;
        let c = classify_run(&tr, spec.fd, Some(n), &spec.classify);
        Ok((tr, c))
    }

    /// Replays any law for `n_samples` samples from rest in light contact (e.g. the law of a
    /// logged run, from [`crate::experiments::replay_law`]).
    pub fn run_law(&self, law: &Law, n_samples: usize) -> Result<Trace> {
        let mut sim = HybridSim::new(&self.model, true, HybridOptions::default())?;
        sim.run(law, n_samples, None)
    }

    /// One replay at `kf`: its classification.
    pub fn classify(&self, kf: f64, spec: &ReplaySpec) -> Result<Classification> {
        self.run(kf, spec).map(|(_, c)| c)
    }
}

/// A logged closed-loop run against the model: the class observed in the measured force
/// ([`ClassifySettings::measured`]: noise estimated and allowed for, contact from the force)
/// and the class of the model's noise-free replay of the same law (gains, f_d, preload from
/// the run's metadata, [`crate::experiments::replay_law`]) over the same number of samples
/// (contact from the simulator's flags). `None` when the metadata do not describe an Eq. 9
/// run (controller `explicit_force` with `kf`, `kv`, `f_d`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObservedPredicted {
    /// The law replayed.
    pub law: Law,
    /// Class of the measured force.
    pub observed: Classification,
    /// Class of the model's replay.
    pub predicted: Classification,
}

impl ObservedPredicted {
    /// Same label.
    pub fn agree(&self) -> bool {
        self.observed.class == self.predicted.class
    }
}

/// The class of a logged force-control run (`controller = explicit_force` in `metadata`):
/// its measured force classified against the run's f_d with the measurement noise allowed
/// for ([`ClassifySettings::measured`]), with the Eq. 9 law its metadata describe. `None` for
/// a run without force control. `length_m`: the link length the law needs; `dt`: the
/// sample period of `force`.
pub fn classify_logged(
    metadata: &[(String, String)],
    length_m: f64,
    tau_cmd: &[f64],
    force: &[f64],
    dt: f64,
) -> Option<(Law, Classification)> {
    let (law, _) = crate::experiments::replay_law(metadata, length_m, tau_cmd).ok()?;
    let fd = law.explicit()?.fd;
    let c =
        crate::classify::classify_force(force, None, dt, fd, None, &ClassifySettings::measured());
    Some((law, c))
}

impl Replayer {
    /// See [`ObservedPredicted`]. `force` and `tau_cmd` are the logged signals at the model's
    /// sample period.
    pub fn observed_vs_predicted(
        &self,
        metadata: &[(String, String)],
        tau_cmd: &[f64],
        force: &[f64],
    ) -> Result<Option<ObservedPredicted>> {
        let dt = self.model.sample_period_s;
        let Some((law, observed)) =
            classify_logged(metadata, self.model.length_m, tau_cmd, force, dt)
        else {
            return Ok(None);
        };
        let Some(fd) = law.explicit().map(|e| e.fd) else {
            return Ok(None);
        };
        let n = force.len();
        let tr = self.run_law(&law, n)?;
        let predicted = classify_run(&tr, fd, Some(n), &ClassifySettings::default());
        Ok(Some(ObservedPredicted {
            law,
            observed,
            predicted,
        }))
    }
}

/// Outcome of one replay run of the cli.md `fitted` test.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReplayCheck {
    /// K_f of the run.
    pub kf: f64,
    /// Peak-to-peak contact force over the last second, N.
    pub last_second_p2p_n: f64,
    /// Whether the tip stayed on the sensor over the last second.
    pub in_contact: bool,
    /// The cli.md verdict: p2p < 10 % of f_d and in contact.
    pub stable: bool,
    /// The full classification.
    pub classification: Classification,
}

/// One replay of cli.md's test: 5 s of Eq. 9 from rest in light contact, every effect of the
/// model on, measurement noise off (quantisation kept, it is deterministic).
pub fn replay_check(model: &ArmModel, kf: f64, kv: f64, fd: f64) -> Result<ReplayCheck> {
    let c = Replayer::new(model).classify(kf, &ReplaySpec::new(kv, fd))?;
    Ok(ReplayCheck {
        kf,
        last_second_p2p_n: c.p2p_n,
        in_contact: c.contact.losses_in_window == 0,
        stable: c.stable(),
        classification: c,
    })
}

/// The `K_f` grid of a critical-gain search: `0, step, 2 step, .., kf_max`, transitions
/// bisected to `tol`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct KfGrid {
    /// Largest K_f scanned.
    pub kf_max: f64,
    /// Scan step.
    pub step: f64,
    /// Bisection tolerance (cli.md: 1e-3).
    pub tol: f64,
}

impl Default for KfGrid {
    fn default() -> Self {
        KfGrid {
            kf_max: 1.0,
            step: 0.005,
            tol: 1e-3,
        }
    }
}

impl KfGrid {
    /// The scanned values.
    pub fn points(&self) -> Vec<f64> {
        let n = (self.kf_max / self.step + 1e-9).floor() as usize;
        let mut v: Vec<f64> = (0..=n).map(|i| i as f64 * self.step).collect();
        if v.last().is_some_and(|&l| l < self.kf_max - 1e-12) {
            v.push(self.kf_max);
        }
        v
    }
}

/// Result of [`search_critical`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CriticalSearch {
    /// Smallest `K_f ≥ 0` found not stable: 0 when the first grid point fails, else the first
    /// stable → unstable transition bisected to `tol`; `None` when the whole grid is stable.
    pub critical_kf: Option<f64>,
    /// True when the grid shows at most one transition, from stable to not stable.
    pub monotone: bool,
    /// Every interval of not-stable `K_f` found, `[onset, recovery]`, both ends bisected to
    /// `tol` (recovery = `kf_max` when the grid ends unstable).
    pub unstable_intervals: Vec<[f64; 2]>,
    /// The grid and the class at each point.
    pub scan: Vec<(f64, RunClass)>,
    /// Evaluations (replays) used.
    pub evaluations: usize,
    /// The grid.
    pub grid: KfGrid,
}

fn bisect<E, F: Fn(f64) -> std::result::Result<RunClass, E>>(
    f: &F,
    mut stable_at: f64,
    mut unstable_at: f64,
    tol: f64,
    evals: &mut usize,
) -> std::result::Result<f64, E> {
    // Invariant: class(stable_at) stable, class(unstable_at) not; returns the unstable end.
    while (unstable_at - stable_at).abs() > tol {
        let m = 0.5 * (stable_at + unstable_at);
        *evals += 1;
        if f(m)? == RunClass::Stable {
            stable_at = m;
        } else {
            unstable_at = m;
        }
    }
    Ok(unstable_at)
}

/// Critical-gain search that copes with non-monotone stability: evaluates `class_at` on the
/// whole grid (in parallel), then bisects every transition between neighbouring grid points
/// to `tol`. Stability changes inside one grid cell that leave both ends alike are not seen
/// (the grid step bounds the narrowest interval found).
pub fn search_critical<E, F>(class_at: F, grid: &KfGrid) -> std::result::Result<CriticalSearch, E>
where
    E: Send,
    F: Fn(f64) -> std::result::Result<RunClass, E> + Sync,
{
    let pts = grid.points();
    let classes: Vec<RunClass> = pts
        .par_iter()
        .map(|&k| class_at(k))
        .collect::<std::result::Result<_, E>>()?;
    let mut evals = pts.len();
    let stable: Vec<bool> = classes.iter().map(|c| *c == RunClass::Stable).collect();
    // Refined transitions in parallel: (index of the left grid point, refined K_f).
    let edges: Vec<usize> = (1..pts.len())
        .filter(|&i| stable[i] != stable[i - 1])
        .collect();
    let refined: Vec<(f64, usize)> = edges
        .par_iter()
        .map(|&i| {
            let mut e = 0;
            let k = if stable[i - 1] {
                bisect(&class_at, pts[i - 1], pts[i], grid.tol, &mut e)?
            } else {
                bisect(&class_at, pts[i], pts[i - 1], grid.tol, &mut e)?
            };
            Ok((k, e))
        })
        .collect::<std::result::Result<_, E>>()?;
    evals += refined.iter().map(|r| r.1).sum::<usize>();
    let mut intervals = Vec::new();
    let mut onset = if stable.first() == Some(&false) {
        Some(0.0)
    } else {
        None
    };
    for (&i, &(k, _)) in edges.iter().zip(&refined) {
        if stable[i - 1] {
            onset = Some(k);
        } else if let Some(a) = onset.take() {
            intervals.push([a, k]);
        }
    }
    if let Some(a) = onset {
        intervals.push([a, grid.kf_max]);
    }
    let monotone = edges.len() <= 1 && edges.iter().all(|&i| stable[i - 1]);
    Ok(CriticalSearch {
        critical_kf: intervals.first().map(|iv| iv[0]),
        monotone,
        unstable_intervals: intervals,
        scan: pts.into_iter().zip(classes).collect(),
        evaluations: evals,
        grid: *grid,
    })
}

/// cli.md's `fitted` critical gain of a model by [`search_critical`] over the replays of
/// [`Replayer`].
pub fn replay_search(model: &ArmModel, spec: &ReplaySpec, grid: &KfGrid) -> Result<CriticalSearch> {
    let r = Replayer::new(model);
    search_critical(|kf| r.classify(kf, spec).map(|c| c.class), grid)
}

/// cli.md's `fitted` critical gain: the smallest `K_f ≥ 0` at which [`replay_check`] is not
/// stable, to `tol` (grid step 0.005 up to `kf_max`, see [`search_critical`]). `None` when
/// every run up to `kf_max` is stable.
pub fn replay_critical_kf(
    model: &ArmModel,
    kv: f64,
    fd: f64,
    kf_max: f64,
    tol: f64,
) -> Result<Option<f64>> {
    let grid = KfGrid {
        kf_max,
        step: 0.005,
        tol,
    };
    Ok(replay_search(model, &ReplaySpec::new(kv, fd), &grid)?.critical_kf)
}

/// An axis of a stability map.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MapAxis {
    /// K_f, N·m/N.
    Kf,
    /// K_v, N·m·s/rad.
    Kv,
    /// f_d, N.
    Fd,
}

impl MapAxis {
    /// The name used in `--map` and in the table (`kf`, `kv`, `fd`).
    pub fn as_str(&self) -> &'static str {
        match self {
            MapAxis::Kf => "kf",
            MapAxis::Kv => "kv",
            MapAxis::Fd => "fd",
        }
    }
}

/// A stability map: the replay of [`ReplaySpec`] on the grid `x × y` of two of K_f, K_v,
/// f_d (the third from `kf` / `base`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MapSpec {
    /// Horizontal axis and its values.
    pub x: (MapAxis, Vec<f64>),
    /// Vertical axis and its values.
    pub y: (MapAxis, Vec<f64>),
    /// K_f when it is not an axis.
    pub kf: f64,
    /// K_v, f_d (when not axes), preload, duration, classification.
    pub base: ReplaySpec,
}

/// One cell of a stability map.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MapCell {
    /// K_f.
    pub kf: f64,
    /// K_v.
    pub kv: f64,
    /// f_d.
    pub fd: f64,
    /// Preload torque (`None`: Eq. 9 from light contact).
    pub preload_nm: Option<f64>,
    /// Impacts during the run.
    pub impacts: usize,
    /// The class and its numbers.
    pub classification: Classification,
}

/// Evaluates a stability map, in parallel over cells (rayon), in row-major order (`y` outer,
/// `x` inner). `progress` is called once per finished cell (from worker threads).
/// Deterministic: every cell is an independent, noise-free replay.
pub fn stability_map(
    model: &ArmModel,
    spec: &MapSpec,
    progress: &(dyn Fn() + Sync),
) -> Result<Vec<MapCell>> {
    if spec.x.0 == spec.y.0 {
        return Err(SimError::InvalidInput {
            what: "map axes",
            value: 0.0,
            reason: "the two axes must differ",
        });
    }
    let r = Replayer::new(model);
    let (nx, ny) = (spec.x.1.len(), spec.y.1.len());
    (0..nx * ny)
        .into_par_iter()
        .map(|i| {
            let (xi, yi) = (i % nx, i / nx);
            let (mut kf, mut s) = (spec.kf, spec.base);
            for (axis, v) in [(spec.x.0, spec.x.1[xi]), (spec.y.0, spec.y.1[yi])] {
                match axis {
                    MapAxis::Kf => kf = v,
                    MapAxis::Kv => s.kv = v,
                    MapAxis::Fd => s.fd = v,
                }
            }
            let (tr, c) = r.run(kf, &s)?;
            progress();
            Ok(MapCell {
                kf,
                kv: s.kv,
                fd: s.fd,
                preload_nm: s.preload.map(|p| p.preload_nm),
                impacts: tr.impacts,
                classification: c,
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    fn class(stable: bool) -> RunClass {
        if stable {
            RunClass::Stable
        } else {
            RunClass::LimitCycle
        }
    }

    #[test]
    fn a_monotone_threshold_is_found_to_tol() {
        let mut rng = Rng::new(4);
        for _ in 0..20 {
            let kc = rng.range(0.003, 0.9);
            let grid = KfGrid::default();
            let r = search_critical(|k| Ok::<_, ()>(class(k < kc)), &grid).unwrap();
            let k = r.critical_kf.unwrap();
            // The reported value is not stable and within tol above the threshold.
            assert!(k >= kc && k - kc <= grid.tol, "{k} vs {kc}");
            assert!(r.monotone);
            assert_eq!(r.unstable_intervals.len(), 1);
            assert_eq!(r.unstable_intervals[0][1], grid.kf_max);
        }
        let r = search_critical(|_| Ok::<_, ()>(RunClass::Stable), &KfGrid::default()).unwrap();
        assert_eq!(r.critical_kf, None);
        assert!(r.monotone && r.unstable_intervals.is_empty());
        let r = search_critical(|_| Ok::<_, ()>(RunClass::Divergent), &KfGrid::default()).unwrap();
        assert_eq!(r.critical_kf, Some(0.0));
        assert!(r.monotone);
    }

    #[test]
    fn non_monotone_stability_is_reported_with_every_interval() {
        // Unstable on [0.0213, 0.0487) and from 0.3121 on: a first failure a scan that
        // stops early would call the critical gain, then recovery.
        let f = |k: f64| Ok::<_, ()>(class(!((0.0213..0.0487).contains(&k) || k >= 0.3121)));
        let grid = KfGrid::default();
        let r = search_critical(f, &grid).unwrap();
        assert!(!r.monotone);
        assert_eq!(r.unstable_intervals.len(), 2, "{:?}", r.unstable_intervals);
        let [a, b] = r.unstable_intervals[0];
        assert!(a >= 0.0213 && a - 0.0213 <= grid.tol, "{a}");
        // The recovery end is the unstable side of the transition.
        assert!(b < 0.0487 && 0.0487 - b <= grid.tol, "{b}");
        let c = r.unstable_intervals[1][0];
        assert!(c >= 0.3121 && c - 0.3121 <= grid.tol, "{c}");
        assert_eq!(r.critical_kf, Some(a));
        // Unstable at 0, stable above: not monotone either.
        let r = search_critical(|k| Ok::<_, ()>(class(k > 0.1)), &grid).unwrap();
        assert!(!r.monotone);
        assert_eq!(r.critical_kf, Some(0.0));
        // Errors propagate.
        let e = search_critical(
            |k| {
                if k > 0.5 {
                    Err("boom")
                } else {
                    Ok(RunClass::Stable)
                }
            },
            &grid,
        );
        assert_eq!(e.unwrap_err(), "boom");
    }

    #[test]
    fn maps_are_deterministic_and_equal_to_independent_replays() {
        use crate::{ModeSource, Rig};
        let rig = Rig::paper();
        let m = ArmModel::from_rig(&rig, ModeSource::Table, None)
            .unwrap()
            .as_measured(&rig)
            .unwrap();
        let spec = MapSpec {
            x: (MapAxis::Kf, vec![0.02, 0.3, 0.7]),
            y: (MapAxis::Kv, vec![0.03, 0.08]),
            kf: 0.04,
            base: ReplaySpec::new(0.05, 0.8),
        };
        let count = std::sync::atomic::AtomicUsize::new(0);
        let a = stability_map(&m, &spec, &|| {
            count.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        })
        .unwrap();
        assert_eq!(count.into_inner(), 6);
        let b = stability_map(&m, &spec, &|| {}).unwrap();
        assert_eq!(a, b);
        // Row-major (K_v outer), each cell the replay of its own gains, noise off.
        let r = Replayer::new(&m);
        for (i, c) in a.iter().enumerate() {
            assert_eq!(c.kf, spec.x.1[i % 3]);
            assert_eq!(c.kv, spec.y.1[i / 3]);
            assert_eq!(c.fd, 0.8);
            let s = ReplaySpec {
                kv: c.kv,
                ..spec.base
            };
            assert_eq!(c.classification, r.classify(c.kf, &s).unwrap());
        }
        // The noisy model gives the same map: the replay switches noise off.
        assert!(m.measurement.force_noise_n > 0.0);
        let mut quiet = m.clone();
        quiet.measurement.force_noise_n = 0.0;
        assert_eq!(stability_map(&quiet, &spec, &|| {}).unwrap(), a);
    }

    #[test]
    fn grid_points_end_at_kf_max() {
        let g = KfGrid {
            kf_max: 0.0123,
            step: 0.005,
            tol: 1e-3,
        };
        assert_eq!(g.points(), vec![0.0, 0.005, 0.01, 0.0123]);
        assert_eq!(KfGrid::default().points().len(), 201);
    }
}
