//! The finite-element link against closed forms (issue 30, item 2).
//!
//! Independent sources: the exact roots of Eq. 2's characteristic equation, once from
//! `modes::solve_modes` and once from a test-local bisection of the 4×4 boundary-condition
//! determinant in the {sin, cos, sinh, cosh} basis (a different basis and code than the
//! solver's); the same determinant with the sensor's mass and spring in the tip condition for
//! the locked modes; cantilever statics `w(l) = F l³/(3EI)`, `ε = (h/2) F (l − x)/EI`; the
//! rigid rotation's inertia `I_h + μ l³/3`; h⁴ eigenvalue convergence of Hermite cubics.

use flexarm_simulate::fe::FeLink;
use flexarm_simulate::{solve_modes, Rig};
use nalgebra::{DMatrix, DVector};

const TAU: f64 = std::f64::consts::TAU;

/// Determinant of the boundary conditions of `EI y'''' = μ ω² y` with
/// `y = A sin βx + B cos βx + C sinh βx + D cosh βx`: `y(0) = 0`,
/// `EI y''(0) = −I_h ω² y'(0)`, `y''(l) = 0`, `EI y'''(l) = (k_tip − m_tip ω²) y(l)`;
/// each row divided by the power of β it carries.
fn bc_det(beta: f64, l: f64, mu: f64, ei: f64, hub: f64, m_tip: f64, k_tip: f64) -> f64 {
    let bl = beta * l;
    let (s, c) = bl.sin_cos();
    let (sh, ch) = (bl.sinh(), bl.cosh());
    let w2 = ei * beta.powi(4) / mu;
    let g = hub * w2 / (ei * beta); // root: (−B + D) + g (A + C) = 0
    let t = (k_tip - m_tip * w2) / (ei * beta.powi(3)); // tip: y'''/β³ − t y = 0
    let rows = [
        [0.0, 1.0, 0.0, 1.0],
        [g, -1.0, g, 1.0],
        [-s, -c, sh, ch],
        [-c - t * s, s - t * c, ch - t * sh, sh - t * ch],
    ];
    DMatrix::from_fn(4, 4, |i, j| rows[i][j] / ch.max(1.0)).determinant()
}

/// The first `n` roots in Hz, by a scan in β l and bisection.
fn exact_hz(rig: &Rig, n: usize, m_tip_extra: f64, k_tip: f64) -> Vec<f64> {
    let b = rig.beam.as_ref().unwrap();
    let (l, mu, ei) = (b.length_m, b.mu_kg_per_m(), b.ei_n_m2());
    let m_tip = b.tip_mass_kg + m_tip_extra;
    let f = |bl: f64| bc_det(bl / l, l, mu, ei, rig.hub_inertia_kg_m2, m_tip, k_tip);
    let mut roots = Vec::new();
    let step = 1e-3;
    let mut x0 = 1e-2;
    let mut f0 = f(x0);
    while roots.len() < n {
        let x1 = x0 + step;
        let f1 = f(x1);
        if f0.signum() != f1.signum() {
            let (mut a, mut c, mut fa) = (x0, x1, f0);
            for _ in 0..100 {
                let mid = 0.5 * (a + c);
                let fm = f(mid);
                if fm.signum() == fa.signum() {
                    a = mid;
                    fa = fm;
                } else {
                    c = mid;
                }
            }
            roots.push(0.5 * (a + c));
        }
        x0 = x1;
        f0 = f1;
        assert!(x0 < 50.0, "bisection scan found only {} roots", roots.len());
    }
    roots
        .iter()
        .map(|bl| ((bl / l).powi(4) * ei / mu).sqrt() / TAU)
        .collect()
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

fn sensor(rig: &Rig) -> (f64, f64) {
    let s = rig.sensor.as_ref().unwrap();
    (s.mass_kg, s.stiffness_n_per_m)
}

#[test]
fn bisection_reference_reproduces_the_solver_and_the_issue() {
    // Guards the test-local reference itself against the solver and the issue's digits.
    let rig = Rig::paper();
    let ex = exact_hz(&rig, 3, 0.0, 0.0);
    let md = solve_modes(rig.beam.as_ref().unwrap(), rig.hub_inertia_kg_m2, 3).unwrap();
    for (a, b) in ex.iter().zip(md.modal_hz()) {
        assert!(rel(*a, b) < 1e-9, "{a} vs {b}");
    }
    for (a, b) in ex.iter().zip([23.68, 82.45, 223.94]) {
        assert!((a - b).abs() < 0.006, "{a} vs {b}");
    }
    let (ms, ks) = sensor(&rig);
    let lk = exact_hz(&rig, 3, ms, ks);
    for (a, b) in lk.iter().zip([16.52, 56.76, 144.79]) {
        assert!((a - b).abs() < 0.006, "{a} vs {b}");
    }
}

#[test]
fn free_frequencies_at_40_elements_match_eq2_roots() {
    let rig = Rig::paper();
    let fe = FeLink::new(&rig, 40).unwrap();
    let hz = fe.structure.free_hz().unwrap();
    let ex = exact_hz(&rig, 3, 0.0, 0.0);
    let md = solve_modes(rig.beam.as_ref().unwrap(), rig.hub_inertia_kg_m2, 3).unwrap();
    for i in 0..3 {
        let e = rel(hz[i], ex[i]);
        println!(
            "mode {}: FE {:.5} Hz, exact {:.5} Hz, error {e:.2e}",
            i + 1,
            hz[i],
            ex[i]
        );
        assert!(e < 5e-4, "mode {}: {} vs {}", i + 1, hz[i], ex[i]);
        assert!(rel(hz[i], md.modal_hz()[i]) < 5e-4);
    }
    assert_eq!(hz.len(), 2 * 40, "2N + 1 coordinates, one rigid mode");
}

#[test]
fn locked_frequencies_match_the_exact_roots_and_a_converged_reference() {
    let rig = Rig::paper();
    let (ms, ks) = sensor(&rig);
    let locked = |n: usize| {
        FeLink::new(&rig, n)
            .unwrap()
            .structure
            .locked_hz(ms, ks)
            .unwrap()
    };
    let (f40, f80, f160) = (locked(40), locked(80), locked(160));
    let ex = exact_hz(&rig, 3, ms, ks);
    for i in 0..3 {
        // Richardson with the h⁴ order.
        let reference = f160[i] + (f160[i] - f80[i]) / 15.0;
        println!(
            "locked mode {}: N=40 {:.5}, Richardson {:.5}, exact {:.5} Hz",
            i + 1,
            f40[i],
            reference,
            ex[i]
        );
        assert!(rel(f40[i], reference) < 1e-3);
        assert!(rel(f40[i], ex[i]) < 1e-3);
        assert!(rel(reference, ex[i]) < 1e-6, "{reference} vs {}", ex[i]);
    }
}

#[test]
fn eigenvalue_error_falls_as_h4() {
    let rig = Rig::paper();
    let ex = exact_hz(&rig, 2, 0.0, 0.0);
    let err = |n: usize| -> Vec<f64> {
        let hz = FeLink::new(&rig, n).unwrap().structure.free_hz().unwrap();
        (0..2)
            .map(|i| hz[i].powi(2) / ex[i].powi(2) - 1.0)
            .collect()
    };
    let (e4, e8, e16) = (err(4), err(8), err(16));
    for i in 0..2 {
        // Consistent mass: an upper bound, so the error is positive.
        assert!(e4[i] > 0.0 && e8[i] > 0.0 && e16[i] > 0.0);
        let (r1, r2) = (e4[i] / e8[i], e8[i] / e16[i]);
        println!(
            "mode {}: errors {:.2e} {:.2e} {:.2e}, ratios {r1:.2} {r2:.2}",
            i + 1,
            e4[i],
            e8[i],
            e16[i]
        );
        assert!((14.0..18.0).contains(&r2), "mode {}: ratio {r2}", i + 1);
    }
}

#[test]
fn matrices_symmetric_one_rigid_mode_and_hub_inertia() {
    let rig = Rig::paper();
    let b = rig.beam.clone().unwrap();
    for n in [2, 7, 40] {
        let fe = FeLink::new(&rig, n).unwrap();
        let s = &fe.structure;
        assert_eq!(s.n_q(), 2 * n + 1);
        let asym = |a: &DMatrix<f64>| (a - a.transpose()).abs().max() / a.abs().max();
        assert!(asym(&s.m) < 1e-15 && asym(&s.k) < 1e-15);
        // The rigid rotation about the hub: φ = 1, w_j = x_j, w'_j = 1.
        let mut r = DVector::zeros(s.n_q());
        r[0] = 1.0;
        for (j, x) in fe.node_x_m().iter().enumerate().skip(1) {
            r[FeLink::w_index(j).unwrap()] = *x;
            r[FeLink::slope_index(j)] = 1.0;
        }
        let kr = (&s.k * &r).abs().max();
        assert!(kr < 1e-9 * s.k.abs().max(), "K r = {kr}");
        let inertia = (r.transpose() * &s.m * &r)[(0, 0)];
        let closed = rig.hub_inertia_kg_m2
            + b.mu_kg_per_m() * b.length_m.powi(3) / 3.0
            + b.tip_mass_kg * b.length_m.powi(2);
        assert!(rel(inertia, closed) < 1e-13, "{inertia} vs {closed}");
        // K positive semi-definite with exactly one zero eigenvalue.
        let ev = s.k.clone().symmetric_eigenvalues();
        let kmax = ev.max();
        let zeros = ev.iter().filter(|v| v.abs() < 1e-12 * kmax).count();
        assert_eq!(zeros, 1);
        assert!(ev.iter().all(|v| *v > -1e-12 * kmax));
        let e = s.free_eigen().unwrap();
        assert_eq!(e.rigid_modes, 1);
        // Mass-normalised and K-diagonal.
        let phi = &e.shapes;
        let mm = phi.transpose() * &s.m * phi;
        assert!((mm - DMatrix::identity(s.n_q(), s.n_q())).abs().max() < 1e-9);
        let kk = phi.transpose() * &s.k * phi;
        for i in 0..s.n_q() {
            for j in 0..s.n_q() {
                let want = if i == j { e.omega_sq[i] } else { 0.0 };
                assert!((kk[(i, j)] - want).abs() < 1e-8 * e.omega_sq[s.n_q() - 1]);
            }
        }
    }
}

/// Static solution with the hub held (φ = 0) under a tip force F.
fn held_tip_load(fe: &FeLink, force_n: f64) -> DVector<f64> {
    let s = &fe.structure;
    let n = s.n_q();
    let kr = s.k.view((1, 1), (n - 1, n - 1)).into_owned();
    let f = DVector::from_fn(n - 1, |i, _| force_n * s.tip_row[i + 1]);
    let u = kr.lu().solve(&f).unwrap();
    let mut q = DVector::zeros(n);
    q.rows_mut(1, n - 1).copy_from(&u);
    q
}

#[test]
fn cantilever_tip_deflection_and_gauge_strain_under_tip_load() {
    let rig = Rig::paper();
    let b = rig.beam.clone().unwrap();
    let (l, ei) = (b.length_m, b.ei_n_m2());
    let xg = rig.strain_x_m.unwrap();
    let force_n = 0.7;
    for n in [2, 5, 40] {
        let fe = FeLink::new(&rig, n).unwrap();
        let q = held_tip_load(&fe, force_n);
        let dot = |r: &[f64]| r.iter().zip(q.iter()).map(|(a, b)| a * b).sum::<f64>();
        let tip = dot(&fe.structure.tip_row);
        let closed = force_n * l.powi(3) / (3.0 * ei);
        assert!(rel(tip, closed) < 1e-10, "N={n}: {tip} vs {closed}");
        let strain = dot(fe.structure.strain_row.as_ref().unwrap());
        let closed = 0.5 * b.thickness_m * force_n * (l - xg) / ei;
        assert!(rel(strain, closed) < 1e-9, "N={n}: {strain} vs {closed}");
        // A push toward +w bends the root toward +w: positive curvature and strain.
        assert!(strain > 0.0);
        // Mid-span deflection F x²(3l − x)/(6EI), through the Hermite interpolation row.
        let x = 0.37 * l;
        let w = dot(&fe.displacement_row(x).unwrap());
        let closed = force_n * x * x * (3.0 * l - x) / (6.0 * ei);
        assert!(rel(w, closed) < 1e-9, "N={n}: {w} vs {closed}");
    }
}

fn scaled(ei_factor: f64, hub_factor: f64, tip_mass_kg: f64) -> Rig {
    let mut rig = Rig::paper();
    rig.name = format!("paper EI x{ei_factor} hub x{hub_factor} tip {tip_mass_kg}");
    let b = rig.beam.as_mut().unwrap();
    b.youngs_modulus_pa *= ei_factor;
    b.tip_mass_kg = tip_mass_kg;
    rig.hub_inertia_kg_m2 *= hub_factor;
    rig
}

#[test]
fn other_rigs_match_eq2_roots() {
    for rig in [
        scaled(0.5, 1.0, 0.0),
        scaled(2.0, 1.0, 0.0),
        scaled(1.0, 0.8, 0.0),
        scaled(1.0, 1.25, 0.0),
        scaled(1.0, 1.0, 5e-3),
    ] {
        let fe = FeLink::new(&rig, 40).unwrap();
        let hz = fe.structure.free_hz().unwrap();
        let md = solve_modes(rig.beam.as_ref().unwrap(), rig.hub_inertia_kg_m2, 3).unwrap();
        let ex = exact_hz(&rig, 3, 0.0, 0.0);
        let (ms, ks) = sensor(&rig);
        let lk = fe.structure.locked_hz(ms, ks).unwrap();
        let lex = exact_hz(&rig, 3, ms, ks);
        for i in 0..3 {
            assert!(
                rel(hz[i], md.modal_hz()[i]) < 5e-4,
                "{}: mode {}",
                rig.name,
                i + 1
            );
            assert!(rel(hz[i], ex[i]) < 5e-4, "{}: mode {}", rig.name, i + 1);
            assert!(
                rel(lk[i], lex[i]) < 1e-3,
                "{}: locked mode {}",
                rig.name,
                i + 1
            );
        }
    }
    // EI scales every frequency by its square root.
    let f1 = |r: &Rig| FeLink::new(r, 20).unwrap().structure.free_hz().unwrap()[0];
    let base = f1(&Rig::paper());
    let r = rel(f1(&scaled(2.0, 1.0, 0.0)), base * 2f64.sqrt());
    assert!(r < 1e-10, "{r}");
}

#[test]
fn bad_input_is_named() {
    let err = FeLink::new(&Rig::paper(), 1).unwrap_err().to_string();
    assert!(err.contains("fe elements") && err.contains('1'), "{err}");
    let err = FeLink::new(&Rig::rigid(), 10).unwrap_err().to_string();
    assert!(err.contains("beam"), "{err}");
}

#[test]
fn reduction_with_all_modes_is_exact_and_truncations_converge() {
    let rig = Rig::paper();
    let (ms, ks) = sensor(&rig);
    let fe = FeLink::new(&rig, 12).unwrap();
    let full_free = fe.structure.free_hz().unwrap();
    let full_locked = fe.structure.locked_hz(ms, ks).unwrap();
    let all = fe.structure.modal_reduction(2 * 12).unwrap();
    let s = &all.structure;
    assert_eq!(s.n_q(), 2 * 12 + 1);
    assert_eq!(all.omega_rad_s[0], 0.0);
    // Rows are the projections: the basis reproduces the physical rows' readings.
    let q_modal = DVector::from_fn(s.n_q(), |i, _| (i as f64 * 0.37).sin());
    let q = &all.basis * &q_modal;
    let dot = |a: &[f64], v: &DVector<f64>| a.iter().zip(v.iter()).map(|(x, y)| x * y).sum::<f64>();
    assert!((dot(&s.tip_row, &q_modal) - dot(&fe.structure.tip_row, &q)).abs() < 1e-12);
    assert!((dot(&s.hub_row, &q_modal) - q[0]).abs() < 1e-12);
    for (a, b) in s.free_hz().unwrap().iter().zip(&full_free) {
        assert!(rel(*a, *b) < 1e-9, "free {a} vs {b}");
    }
    let red_locked = s.locked_hz(ms, ks).unwrap();
    assert_eq!(red_locked.len(), full_locked.len());
    for (a, b) in red_locked.iter().zip(&full_locked) {
        assert!(rel(*a, *b) < 1e-9, "locked {a} vs {b}");
    }
    // Truncations: the first three free frequencies exact, the locked ones approach the full
    // model's from above (Rayleigh–Ritz on a subspace) and get closer with each mode.
    let mut prev_err = [f64::INFINITY; 2];
    for k in [2, 3, 4, 6] {
        let r = fe.structure.reduced(k).unwrap();
        let fr = r.free_hz().unwrap();
        assert_eq!(fr.len(), k);
        for i in 0..2 {
            assert!(rel(fr[i], full_free[i]) < 1e-9);
        }
        let lk = r.locked_hz(ms, ks).unwrap();
        for i in 0..2 {
            let e = lk[i] / full_locked[i] - 1.0;
            println!(
                "K = {k}: locked mode {} {:.4} Hz (full {:.4}), error {e:.2e}",
                i + 1,
                lk[i],
                full_locked[i]
            );
            assert!(
                e > -1e-12 && e < prev_err[i],
                "K = {k}: mode {}: {e}",
                i + 1
            );
            prev_err[i] = e;
        }
    }
    assert!(prev_err[0] < 1e-3 && prev_err[1] < 1e-2, "{prev_err:?}");
    let err = fe.structure.reduced(25).unwrap_err().to_string();
    assert!(err.contains("fe modes"), "{err}");
}

#[test]
fn fe_reduced_to_two_free_modes_is_the_consistent_modal_model() {
    // NOTES.md item 5: the Eq. 2 shapes are the hub–beam system's own modes, so the modal
    // model with the hub on the root slope (`hub_root_coupling`) is the FE reduced to its
    // rigid rotation and two lowest free modes; the paper's formulation is not.
    use flexarm_simulate::{ArmModel, ModeSource};
    let rig = Rig::paper();
    let (ms, ks) = sensor(&rig);
    let fe = FeLink::new(&rig, 40).unwrap();
    let red = fe.structure.reduced(2).unwrap();
    let mut consistent = ArmModel::from_rig(&rig, ModeSource::Solve, Some(2)).unwrap();
    consistent.effects.hub_root_coupling = true;
    let (m, k) = consistent.locked_matrices().unwrap();
    let modal = ArmModel::natural_hz(&m, &k).unwrap();
    let fe2 = red.locked_hz(ms, ks).unwrap();
    println!("locked, FE reduced to 2 free modes {fe2:.4?}, consistent modal {modal:.4?}");
    for (a, b) in fe2.iter().zip(&modal) {
        assert!(rel(*a, *b) < 1e-5, "{a} vs {b}");
    }
    for (a, b) in fe2.iter().zip([16.58, 58.11]) {
        assert!((a - b).abs() < 0.006, "{a} vs {b}");
    }
    let paper = ArmModel::from_rig(&rig, ModeSource::Solve, Some(2)).unwrap();
    let (m, k) = paper.locked_matrices().unwrap();
    let p = ArmModel::natural_hz(&m, &k).unwrap();
    assert!(rel(p[0], fe2[0]) > 0.05, "paper formulation {p:?}");
}
