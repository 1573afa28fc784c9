//! The FE link's locked linear model under Eq. 9 (issue 30).
//!
//! Independent checks: the discrete model's open-loop poles are `e^{±iωT}` of the FE locked
//! frequencies (which `fe_modes.rs` ties to the exact roots); its static gain (contact force
//! per unit torque) is the locked statics `k_s J K_locked⁻¹ g`, solved on the full FE, and the
//! moment balance about the free hub, `f = τ / l`; and the
//! critical K_f of the paper's own model through the same `critical_kf` is the 0.0703 that
//! NOTES.md item 3 recomputes from the paper, so the FE's 0.22–0.23 differs by the model alone.

use flexarm_simulate::fe::stability::{locked_discrete, locked_state_space};
use flexarm_simulate::fe::FeLink;
use flexarm_simulate::{stability, ArmModel, Configuration, ModeSource, Rig};
use nalgebra::DVector;

fn paper_fe(n: usize) -> (Rig, FeLink, f64, f64) {
    let rig = Rig::paper();
    let fe = FeLink::new(&rig, n).unwrap();
    let s = rig.sensor.clone().unwrap();
    (rig, fe, s.mass_kg, s.stiffness_n_per_m)
}

#[test]
fn open_loop_poles_and_static_gain() {
    let (rig, fe, ms, ks) = paper_fe(40);
    let hz = fe.structure.locked_hz(ms, ks).unwrap();
    let t = rig.sample_period_s;
    let d = locked_discrete(&fe.structure, ms, ks, 3, t).unwrap();
    let poles = stability::closed_loop_poles(&d, 0.0, 0.0);
    let mut angles: Vec<f64> = poles.iter().map(|p| p.arg()).filter(|a| *a > 0.0).collect();
    angles.sort_by(f64::total_cmp);
    for (a, f) in angles.iter().zip(&hz) {
        assert!(
            (a / (std::f64::consts::TAU * t) - f).abs() < 1e-8 * f,
            "{a} vs {f}"
        );
    }
    assert!(poles.iter().all(|p| (p.norm() - 1.0).abs() < 1e-9));
    // Static gain with all locked modes = full FE statics.
    let s = &fe.structure;
    let n = s.n_q();
    let ss = locked_state_space(s, ms, ks, n).unwrap();
    let mut gain = 0.0;
    for i in 0..ss.n_q {
        let w2 = -ss.a[(ss.n_q + i) * 2 * ss.n_q + i];
        gain += ss.h_force[i] * ss.b[ss.n_q + i] / w2;
    }
    let (_, kl) = s.locked_matrices(ms, ks);
    let z = kl
        .lu()
        .solve(&DVector::from_column_slice(&s.hub_row))
        .unwrap();
    let closed: f64 = ks
        * s.tip_row
            .iter()
            .zip(z.iter())
            .map(|(a, b)| a * b)
            .sum::<f64>();
    assert!((gain - closed).abs() < 1e-8 * closed, "{gain} vs {closed}");
    // Moment balance about the free hub at rest: τ = f l, whatever the beam's compliance.
    assert!((closed * s.length_m - 1.0).abs() < 1e-9, "{closed}");
    assert!((gain * s.length_m - 1.0).abs() < 1e-8, "{gain}");
}

#[test]
fn critical_kf_of_the_fe_and_the_paper_model() {
    let (rig, fe, ms, ks) = paper_fe(40);
    let kv = 0.05;
    let mut kfs = Vec::new();
    for k in [2, 3] {
        let d = locked_discrete(&fe.structure, ms, ks, k, rig.sample_period_s).unwrap();
        let kf = stability::critical_kf(&d, kv, 10.0, 1e-6).unwrap();
        println!("FE, {k} lowest locked modes: critical K_f = {kf:.4}");
        assert!((0.215..0.235).contains(&kf), "{k} modes: {kf}");
        kfs.push(kf);
    }
    let paper = ArmModel::from_rig(&rig, ModeSource::Table, None).unwrap();
    let d = paper
        .discretize(Configuration::Locked, rig.sample_period_s)
        .unwrap();
    let kf_paper = stability::critical_kf(&d, kv, 10.0, 1e-6).unwrap();
    println!("paper's formulation: critical K_f = {kf_paper:.4}");
    assert!((kf_paper - 0.0703).abs() < 1e-3);
    assert!(kfs.iter().all(|k| *k > 3.0 * kf_paper));
    // Without the tachometer the undamped loop is unstable at once, as NOTES.md item 3 says of
    // the paper's model.
    let d = locked_discrete(&fe.structure, ms, ks, 2, rig.sample_period_s).unwrap();
    assert!(stability::critical_kf(&d, 0.0, 10.0, 1e-6).unwrap() < 2e-3);
}

#[test]
fn bad_input_is_named() {
    let (_, fe, ms, ks) = paper_fe(4);
    let e = locked_discrete(&fe.structure, ms, ks, 0, 1e-3)
        .unwrap_err()
        .to_string();
    assert!(e.contains("fe locked modes"), "{e}");
    let e = locked_discrete(&fe.structure, ms, ks, 10, 1e-3)
        .unwrap_err()
        .to_string();
    assert!(e.contains("fe locked modes"), "{e}");
    let e = locked_discrete(&fe.structure, ms, 0.0, 2, 1e-3)
        .unwrap_err()
        .to_string();
    assert!(e.contains("stiffness"), "{e}");
    let e = locked_discrete(&fe.structure, ms, ks, 2, 0.0)
        .unwrap_err()
        .to_string();
    assert!(e.contains("sample_period_s"), "{e}");
}

#[test]
fn step_response_matches_the_discrete_model_and_the_statics() {
    use flexarm_simulate::fe::response::step_response;
    // The paper's model: modal superposition against its own ZOH discretisation (Eq. 8,
    // exact for a step held over each sample), at the samples.
    let rig = Rig::paper();
    let paper = ArmModel::from_rig(&rig, ModeSource::Table, None).unwrap();
    let (m, k) = paper.locked_matrices().unwrap();
    let ks = rig.sensor.as_ref().unwrap().stiffness_n_per_m;
    let out: Vec<f64> = paper.tip_row().iter().map(|v| v * ks).collect();
    let t = 1e-4;
    let d = paper.discretize(Configuration::Locked, t).unwrap();
    let nx = d.n_x();
    let times: Vec<f64> = (0..200).map(|i| i as f64 * t).collect();
    let y = step_response(&m, &k, &paper.hub_row(), &out, &times, None).unwrap();
    let mut x = vec![0.0; nx];
    for (i, yi) in y.iter().enumerate() {
        let f: f64 = d
            .continuous
            .h_force
            .iter()
            .zip(&x)
            .map(|(a, b)| a * b)
            .sum();
        // The ZOH matrix exponential is good to ~1e-8 per step.
        assert!(
            (f - yi).abs() < 1e-7 * (1.0 + f.abs()),
            "sample {i}: {f} vs {yi}"
        );
        let phi = d.phi_matrix();
        let nxt: Vec<f64> = (0..nx)
            .map(|r| d.gamma[r] + (0..nx).map(|c| phi[(r, c)] * x[c]).sum::<f64>())
            .collect();
        x = nxt;
    }
    // The FE with the static correction: the time average over many periods of the slowest
    // mode is the static force τ / l.
    let (_, fe, ms, ks) = paper_fe(20);
    let s = &fe.structure;
    let (ml, kl) = s.locked_matrices(ms, ks);
    let out: Vec<f64> = s.tip_row.iter().map(|v| v * ks).collect();
    let times: Vec<f64> = (0..200_000).map(|i| i as f64 * 1e-5).collect();
    let y = step_response(&ml, &kl, &s.hub_row, &out, &times, Some(2000.0)).unwrap();
    let mean = y.iter().sum::<f64>() / y.len() as f64;
    assert!((mean * s.length_m - 1.0).abs() < 2e-3, "{mean}");
    assert_eq!(y[0], 0.0);
    // Static correction vs all modes dynamic: the same response but for tiny fast wiggles.
    let yall = step_response(&ml, &kl, &s.hub_row, &out, &times[..2000], None).unwrap();
    let dmax = y
        .iter()
        .zip(&yall)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(dmax < 0.02 * mean.abs(), "{dmax}");
}
