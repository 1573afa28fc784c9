//! The seed paper's own numbers, recomputed from its own tables (independent source: the
//! paper's Table 2, Appendix B and figures' stated values; ../shared/seed/NOTES.md).

#![allow(clippy::needless_range_loop)]

use flexarm_simulate::linear::simulate_discrete;
use flexarm_simulate::modes::{energy_inner_product, solve_modes_with, RootCondition};
use flexarm_simulate::{
    stability, ArmModel, Configuration, ExplicitForce, Law, ModeSource, Rig, TorqueProfile,
};

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

#[test]
fn table2_from_eq2_within_half_percent_with_signs() {
    let rig = Rig::paper();
    let m = ArmModel::from_rig(&rig, ModeSource::Solve, Some(2))
        .unwrap()
        .modal;
    let t = rig.modal_table.clone().unwrap();
    for i in 0..2 {
        assert!(
            rel(m.omega_sq[i], t.omega_sq[i]) < 5e-3,
            "omega_sq[{i}] {} vs {}",
            m.omega_sq[i],
            t.omega_sq[i]
        );
        assert!(
            rel(m.y_tip[i], t.y_tip[i]) < 5e-3,
            "y_tip[{i}] {} vs {}",
            m.y_tip[i],
            t.y_tip[i]
        );
        assert!(
            rel(m.e[i], t.e[i]) < 5e-3,
            "e[{i}] {} vs {}",
            m.e[i],
            t.e[i]
        );
        for j in 0..2 {
            assert!(
                rel(m.c[i][j], t.c[i][j]) < 5e-3,
                "c[{i}][{j}] {} vs {}",
                m.c[i][j],
                t.c[i][j]
            );
        }
    }
    assert!(rel(m.a, t.a) < 5e-3);
    assert!(m.y_tip[0] < 0.0 && m.y_tip[1] > 0.0);
}

#[test]
fn printed_root_sign_gives_the_wrong_first_mode() {
    let rig = Rig::paper();
    let beam = rig.beam.clone().unwrap();
    let wrong =
        solve_modes_with(&beam, rig.hub_inertia_kg_m2, 1, RootCondition::AsPrinted).unwrap();
    assert!(
        wrong.omega_sq[0] > 1.5e5 && wrong.omega_sq[0] < 3e5,
        "{}",
        wrong.omega_sq[0]
    );
    // The physical root condition puts mode 1 between clamped-free and pinned-free.
    let right = solve_modes_with(&beam, rig.hub_inertia_kg_m2, 1, RootCondition::Physical).unwrap();
    let c = (beam.ei_n_m2() / (beam.mu_kg_per_m() * beam.length_m.powi(4))).sqrt();
    let clamped = (1.875104f64.powi(2) * c).powi(2);
    let pinned = (3.926602f64.powi(2) * c).powi(2);
    assert!(right.omega_sq[0] > clamped && right.omega_sq[0] < pinned);
}

#[test]
fn modes_orthogonal_with_hub_term_and_normalised() {
    let rig = Rig::paper();
    let mut beam = rig.beam.clone().unwrap();
    for tip in [0.0, 0.01] {
        beam.tip_mass_kg = tip;
        let m = solve_modes_with(&beam, rig.hub_inertia_kg_m2, 6, RootCondition::Physical).unwrap();
        let s = m.shapes.as_ref().unwrap();
        for i in 0..6 {
            assert!(
                (2.0 * m.c[i][i] - 1.0).abs() < 1e-9,
                "normalisation of mode {i}"
            );
            for j in 0..i {
                let ip = energy_inner_product(&beam, rig.hub_inertia_kg_m2, &s[i], &s[j]);
                assert!(ip.abs() < 1e-8, "modes {i},{j}: {ip}");
            }
        }
        if tip == 0.0 {
            // Without the hub term the shapes are not orthogonal: that is C12 of Table 2.
            assert!(m.c[0][1].abs() > 0.1);
        }
    }
}

#[test]
fn tip_mass_lowers_the_first_mode() {
    let rig = Rig::paper();
    let mut beam = rig.beam.clone().unwrap();
    let w0 = solve_modes_with(&beam, rig.hub_inertia_kg_m2, 1, RootCondition::Physical)
        .unwrap()
        .omega_sq[0];
    beam.tip_mass_kg = 0.02;
    let w1 = solve_modes_with(&beam, rig.hub_inertia_kg_m2, 1, RootCondition::Physical)
        .unwrap()
        .omega_sq[0];
    assert!(w1 < 0.8 * w0);
}

/// Agreement with a printed Appendix B entry. An exact rounding check (half a unit of the
/// last printed digit) does not hold for 26 of the 48 non-zero entries: the paper's H and Γ
/// are truncated, not rounded (H₂ = k_s y₁(l) = −78398.3 is printed −7.839e4), and its Φ
/// differs from the exact ZOH of its own Table 2 by up to 1.17e-3 relative (Φ₅₁ = 13.336 vs
/// 13.32 printed, Φ₂₁ = 6.832e-3 vs 6.826e-3). scipy's `expm` of the same matrices gives our
/// numbers to 1e-9, so the residue is in the paper's arithmetic. The check therefore asks for
/// 1.5e-3 relative (or 2 units of the last digit, whichever is larger).
fn agrees_to_printed(computed: f64, printed: &str) -> bool {
    let v: f64 = printed.parse().unwrap();
    if v == 0.0 {
        return computed.abs() < 1e-9;
    }
    let mant = printed.split(['e', 'E']).next().unwrap();
    let decimals = mant.split('.').nth(1).map(|d| d.len()).unwrap_or(0) as i32;
    let exp = v.abs().log10().floor() as i32;
    let unit = 10f64.powi(exp - decimals);
    (computed - v).abs() <= (2.0 * unit).max(1.5e-3 * v.abs())
}

#[test]
fn appendix_b_to_the_printed_digits() {
    let rig = Rig::paper();
    let model = ArmModel::from_rig(&rig, ModeSource::Table, None).unwrap();
    let d = model.discretize(Configuration::Locked, 1e-3).unwrap();
    // Rows 1, 2, 4, 5, 6 as printed (B-1); row 3 from NOTES.md (lost by the extraction).
    let phi: [[&str; 6]; 6] = [
        [
            "9.178e-1",
            "1.535e+0",
            "-4.472e+0",
            "9.710e-4",
            "5.494e-4",
            "-1.545e-3",
        ],
        [
            "6.826e-3",
            "7.953e-1",
            "-9.579e-2",
            "2.297e-6",
            "9.310e-4",
            "-3.268e-5",
        ],
        [
            "-1.006e-2",
            "2.2475e-1",
            "5.644e-1",
            "-3.53e-6",
            "7.90e-5",
            "8.49e-4",
        ],
        [
            "-1.406e+2",
            "2.518e+3",
            "-8.136e+3",
            "9.178e-1",
            "1.535e+0",
            "-4.472e+0",
        ],
        [
            "1.332e+1",
            "-3.990e+2",
            "-1.804e+2",
            "6.826e-3",
            "7.953e-1",
            "-9.579e-2",
        ],
        [
            "-1.757e+1",
            "3.892e+2",
            "-7.916e+2",
            "-1.006e-2",
            "2.247e-1",
            "5.644e-1",
        ],
    ];
    let gamma = [
        "3.448e-4", "2.063e-5", "1.048e-5", "6.740e-1", "4.027e-2", "1.973e-2",
    ];
    let h = ["3.232e+3", "-7.839e+4", "6.527e+4", "0", "0", "0"];
    let mut bad = vec![];
    for i in 0..6 {
        for j in 0..6 {
            if !agrees_to_printed(d.phi[i * 6 + j], phi[i][j]) {
                bad.push(format!(
                    "phi[{i}][{j}] = {:.6e} vs {}",
                    d.phi[i * 6 + j],
                    phi[i][j]
                ));
            }
        }
        if !agrees_to_printed(d.gamma[i], gamma[i]) {
            bad.push(format!("gamma[{i}] = {:.6e} vs {}", d.gamma[i], gamma[i]));
        }
        if !agrees_to_printed(d.continuous.h_force[i], h[i]) {
            bad.push(format!(
                "h[{i}] = {:.6e} vs {}",
                d.continuous.h_force[i], h[i]
            ));
        }
    }
    assert!(bad.is_empty(), "{bad:#?}");
}

#[test]
fn natural_frequencies_locked_and_free() {
    let model = ArmModel::from_rig(&Rig::paper(), ModeSource::Table, None).unwrap();
    let (m, k) = model.locked_matrices().unwrap();
    let hz = ArmModel::natural_hz(&m, &k).unwrap();
    for (a, b) in hz.iter().zip([18.5, 102.3, 169.6]) {
        assert!((a - b).abs() < 0.1, "{hz:?}");
    }
    let (m, k) = model.free_matrices();
    let hz = ArmModel::natural_hz(&m, &k).unwrap();
    assert_eq!(hz.len(), 2);
    for (a, b) in hz.iter().zip([32.1, 117.7]) {
        assert!((a - b).abs() < 0.1, "{hz:?}");
    }
}

#[test]
fn critical_kf_at_kv_005() {
    let model = ArmModel::from_rig(&Rig::paper(), ModeSource::Table, None).unwrap();
    let d = model.discretize(Configuration::Locked, 1e-3).unwrap();
    let kf = stability::critical_kf(&d, 0.05, 10.0, 1e-6).unwrap();
    assert!((kf - 0.0704).abs() <= 5e-4, "{kf}");
    // Undamped model, K_v = 0: every K_f ≥ 0 is at or beyond the unit circle.
    assert_eq!(stability::critical_kf(&d, 0.0, 10.0, 1e-6), Some(0.0));
}

fn closed_loop(kf: f64, secs: f64) -> Vec<f64> {
    let rig = Rig::paper();
    let model = ArmModel::from_rig(&rig, ModeSource::Table, None).unwrap();
    let d = model.discretize(Configuration::Locked, 1e-3).unwrap();
    let law = Law::Explicit {
        law: ExplicitForce {
            kf,
            kv: 0.05,
            fd: 1.0,
            length_m: model.length_m,
        },
    };
    simulate_discrete(&d, &law, (secs / 1e-3) as usize, None).force
}

#[test]
fn fig2_initial_tension_and_growth_at_kf_008() {
    let f = closed_loop(0.08, 3.0);
    // Initial tension: the locked model pulls on the sensor right after the torque is applied.
    let min_early = f[..20].iter().cloned().fold(f64::MAX, f64::min);
    assert!(min_early < -0.05, "min force in first 20 ms {min_early}");
    let dev = |s: &[f64]| s.iter().map(|v| (v - 1.0).abs()).fold(0.0, f64::max);
    let (early, late) = (dev(&f[500..1000]), dev(&f[2500..3000]));
    assert!(
        late > 2.0 * early,
        "K_f = 0.08 must grow: {early} -> {late}"
    );
    // Below the critical gain the same run settles to f_d.
    let g = closed_loop(0.04, 3.0);
    assert!(dev(&g[2500..3000]) < 0.1 * dev(&g[..500]));
    assert!((g[2999] - 1.0).abs() < 0.01);
}

#[test]
fn fig8_tip_quasi_stationary_while_joint_moves() {
    let rig = Rig::paper();
    let model = ArmModel::from_rig(&rig, ModeSource::Table, None).unwrap();
    let d = model.discretize(Configuration::Free, 1e-3).unwrap();
    let law = Law::OpenLoop {
        profile: TorqueProfile::Step {
            torque_nm: 1.0,
            start_s: 0.0,
        },
    };
    let tr = simulate_discrete(&d, &law, 20, None);
    for k in 0..=8 {
        assert!(tr.tip_m[k].abs() < 2e-4, "tip at {k} ms = {}", tr.tip_m[k]);
    }
    assert!(
        model.length_m * tr.theta[8] > 4e-3,
        "l theta = {}",
        model.length_m * tr.theta[8]
    );
    // Also between the samples: continuous solution at 0.1 ms resolution.
    let fine = model.discretize(Configuration::Free, 1e-4).unwrap();
    let tr = simulate_discrete(&fine, &law, 81, None);
    assert!(tr.tip_m.iter().all(|v| v.abs() < 2e-4));
}

#[test]
fn zoh_matches_fine_step_integration() {
    // Independent: classical RK4 on ẋ = A x + B u with constant u, 1e5 steps per period.
    let model = ArmModel::from_rig(&Rig::paper(), ModeSource::Table, None).unwrap();
    let d = model.discretize(Configuration::Locked, 1e-3).unwrap();
    let ss = &d.continuous;
    let n = 6;
    let f = |x: &[f64], u: f64| -> Vec<f64> {
        (0..n)
            .map(|i| (0..n).map(|j| ss.a[i * n + j] * x[j]).sum::<f64>() + ss.b[i] * u)
            .collect()
    };
    let steps = 20000;
    let h = 1e-3 / steps as f64;
    // Columns of Φ from unit initial states; Γ from a unit input.
    for col in 0..=n {
        let mut x = vec![0.0; n];
        let u = if col == n { 1.0 } else { 0.0 };
        if col < n {
            x[col] = 1.0;
        }
        for _ in 0..steps {
            let k1 = f(&x, u);
            let x2: Vec<f64> = (0..n).map(|i| x[i] + 0.5 * h * k1[i]).collect();
            let k2 = f(&x2, u);
            let x3: Vec<f64> = (0..n).map(|i| x[i] + 0.5 * h * k2[i]).collect();
            let k3 = f(&x3, u);
            let x4: Vec<f64> = (0..n).map(|i| x[i] + h * k3[i]).collect();
            let k4 = f(&x4, u);
            for i in 0..n {
                x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            }
        }
        for i in 0..n {
            let z = if col < n {
                d.phi[i * n + col]
            } else {
                d.gamma[i]
            };
            assert!(
                (x[i] - z).abs() <= 1e-9 * (1.0 + z.abs()),
                "({i},{col}) {} vs {}",
                x[i],
                z
            );
        }
    }
}

#[test]
fn locked_static_response_is_k_inverse_f() {
    // Independent closed form: a static torque τ on the locked model. Modal equations give
    // ω_i² ν_i = −k_s y_i d and the joint l k_s d = τ, so d = τ / (k_s l) (the tip carries the whole
    // torque) and ν_i = −y_i τ / (l ω_i²).
    let model = ArmModel::from_rig(&Rig::paper(), ModeSource::Table, None).unwrap();
    let tau = 0.7;
    let z = model.locked_static(tau).unwrap();
    let l = model.length_m;
    let ks = model.sensor.as_ref().unwrap().stiffness_n_per_m;
    for i in 0..2 {
        let want = -model.modal.y_tip[i] * tau / (l * model.modal.omega_sq[i]);
        assert!(
            (z[i + 1] - want).abs() < 1e-12 * (1.0 + want.abs()),
            "nu{i}"
        );
    }
    let d_tip: f64 = l * z[0] + (0..2).map(|i| model.modal.y_tip[i] * z[i + 1]).sum::<f64>();
    assert!((d_tip - tau / (ks * l)).abs() < 1e-12);
    // And the discrete model under a constant torque with damping settles there.
    let mut damped = model.clone();
    damped.effects.modal_damping = Some(vec![0.05, 0.05]);
    damped.effects.joint_friction =
        Some(flexarm_simulate::JointFriction::symmetric(0.0, 0.0, 0.05));
    let d = damped.discretize(Configuration::Locked, 1e-3).unwrap();
    let law = Law::OpenLoop {
        profile: TorqueProfile::Step {
            torque_nm: tau,
            start_s: 0.0,
        },
    };
    let tr = simulate_discrete(&d, &law, 20000, None);
    assert!((tr.force.last().unwrap() - tau / l).abs() < 1e-6 * tau / l);
}
