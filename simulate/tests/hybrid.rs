//! Limits of the hybrid simulator against independent sources: Eq. 8, the rigid-contact
//! limit, energy conservation, the friction breakaway, and step-halving convergence.

use flexarm_simulate::hybrid::{HybridOptions, HybridSim};
use flexarm_simulate::linear::simulate_discrete;
use flexarm_simulate::{
    ArmModel, Configuration, ContactSeparation, ExplicitForce, JointFriction, Law, ModeSource, Rig,
    TorqueProfile,
};

fn paper() -> (Rig, ArmModel) {
    let rig = Rig::paper();
    let m = ArmModel::from_rig(&rig, ModeSource::Table, None).unwrap();
    (rig, m)
}

fn explicit(m: &ArmModel, kf: f64, kv: f64, fd: f64) -> Law {
    Law::Explicit {
        law: ExplicitForce {
            kf,
            kv,
            fd,
            length_m: m.length_m,
        },
    }
}

fn max_rel_diff(a: &[f64], b: &[f64]) -> f64 {
    let scale = b.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
        / scale
}

#[test]
fn no_effects_equals_eq8_sample_for_sample() {
    let (_, m) = paper();
    for (contact, law) in [
        (true, explicit(&m, 0.04, 0.05, 1.0)),
        (true, explicit(&m, 0.08, 0.05, 1.0)),
        (
            false,
            Law::OpenLoop {
                profile: TorqueProfile::Step {
                    torque_nm: 1.0,
                    start_s: 0.0,
                },
            },
        ),
    ] {
        let config = if contact {
            Configuration::Locked
        } else {
            Configuration::Free
        };
        let d = m.discretize(config, 1e-3).unwrap();
        let lin = simulate_discrete(&d, &law, 2000, None);
        let mut h = HybridSim::new(&m, contact, HybridOptions::default()).unwrap();
        let hy = h.run(&law, 2000, None).unwrap();
        assert_eq!(hy.len(), 2000);
        if contact {
            let e = max_rel_diff(&hy.force, &lin.force);
            assert!(e < 1e-6, "force rel diff {e}");
        }
        let e = max_rel_diff(&hy.theta, &lin.theta);
        assert!(e < 1e-6, "theta rel diff {e}");
        let e = max_rel_diff(&hy.tau_cmd, &lin.tau_cmd);
        assert!(e < 1e-6, "tau rel diff {e}");
    }
}

/// Static preload under the locked model: τ₀ held, contact force τ₀ / l.
fn preloaded_state(m: &ArmModel, tau0: f64, unilateral: bool) -> Vec<f64> {
    let z = m.locked_static(tau0).unwrap();
    let nq = z.len() + unilateral as usize;
    let mut x = vec![0.0; 2 * nq];
    x[..z.len()].copy_from_slice(&z);
    if unilateral {
        let j = m.tip_row();
        x[z.len()] = j.iter().zip(&z).map(|(a, b)| a * b).sum();
    }
    x
}

#[test]
fn never_separating_contact_equals_locked_model() {
    // Rigid unilateral contact that stays closed is the locked constraint of Eq. 6.
    let (_, m) = paper();
    let tau0 = 0.5;
    let f0 = tau0 / m.length_m;
    let law = explicit(&m, 0.04, 0.05, f0 + 0.15);
    let mut lin = HybridSim::new(&m, true, HybridOptions::default()).unwrap();
    let a = lin
        .run(&law, 3000, Some(&preloaded_state(&m, tau0, false)))
        .unwrap();
    let mut u = m.clone();
    u.effects.contact_separation = Some(ContactSeparation {
        gap_m: 0.0,
        restitution: 0.0,
        sensor_zeta: 0.0,
    });
    let mut hy = HybridSim::new(&u, true, HybridOptions::default()).unwrap();
    let b = hy
        .run(&law, 3000, Some(&preloaded_state(&m, tau0, true)))
        .unwrap();
    let min_f = a.force.iter().cloned().fold(f64::MAX, f64::min);
    assert!(
        min_f > 0.2,
        "the locked run must stay compressive for this test: {min_f}"
    );
    assert!(b.in_contact.as_ref().unwrap().iter().all(|&c| c));
    assert_eq!(b.impacts, 0);
    let e = max_rel_diff(&b.force, &a.force);
    assert!(e < 1e-6, "{e}");
}

#[test]
fn elastic_frictionless_undamped_contact_conserves_energy() {
    // Tip thrown at the sensor across a 0.5 mm gap, no torque: free flight and elastic
    // impacts (e = 1, no plastic threshold) must keep ½ q̇ᵀMq̇ + ½ qᵀKq. Bound: 5e-8 relative
    // over 2 s. (The contact phase itself is the locked model, checked above.)
    let (_, mut m) = paper();
    m.effects.contact_separation = Some(ContactSeparation {
        gap_m: 5e-4,
        restitution: 1.0,
        sensor_zeta: 0.0,
    });
    let opts = HybridOptions {
        plastic_below_m_s: 0.0,
        ..Default::default()
    };
    let mut sim = HybridSim::new(&m, true, opts.clone()).unwrap();
    let nx = sim.n_x();
    let mut x0 = vec![0.0; nx];
    x0[4] = 0.1; // θ̇ (state: θ, ν₁, ν₂, y_s, θ̇, ...)
    let e0 = sim.energy(&x0);
    let law = Law::OpenLoop {
        profile: TorqueProfile::Step {
            torque_nm: 0.0,
            start_s: 0.0,
        },
    };
    let tr = sim.run(&law, 2000, Some(&x0)).unwrap();
    assert!(tr.impacts >= 5, "impacts {}", tr.impacts);
    // The same run in 10 ms pieces, with the energy of the state after each piece.
    let mut sim2 = HybridSim::new(&m, true, opts).unwrap();
    let mut x = x0.clone();
    let mut worst: f64 = 0.0;
    for _ in 0..200 {
        let (_, xe) = sim2.run_with_state(&law, 10, Some(&x)).unwrap();
        worst = worst.max((sim2.energy(&xe) - e0).abs() / e0);
        x = xe;
    }
    println!("{} impacts, relative energy drift {worst:.2e}", tr.impacts);
    assert!(worst < 5e-8, "relative energy drift {worst}");
}

#[test]
fn torque_below_breakaway_never_moves_the_joint() {
    for rig in [Rig::rigid(), Rig::paper()] {
        let mut m = ArmModel::from_rig(&rig, ModeSource::Table, None).unwrap();
        m.effects.joint_friction = Some(JointFriction::symmetric(0.1, 0.08, 0.0));
        let below = Law::OpenLoop {
            profile: TorqueProfile::Ramp {
                peak_nm: 0.095,
                rise_s: 1.0,
            },
        };
        let mut sim = HybridSim::new(&m, false, HybridOptions::default()).unwrap();
        let tr = sim.run(&below, 2000, None).unwrap();
        assert!(
            tr.theta.iter().all(|&t| t == 0.0),
            "{}: joint moved below breakaway",
            rig.name
        );
        let above = Law::OpenLoop {
            profile: TorqueProfile::Ramp {
                peak_nm: 0.2,
                rise_s: 1.0,
            },
        };
        let mut sim = HybridSim::new(&m, false, HybridOptions::default()).unwrap();
        let tr = sim.run(&above, 2000, None).unwrap();
        // Breakaway at τ = 0.1: t = 0.5 s on this ramp; the joint is still at 0 before that.
        assert!(
            tr.theta[480] == 0.0 && tr.theta[700] > 1e-4,
            "{}: {} {}",
            rig.name,
            tr.theta[480],
            tr.theta[700]
        );
    }
}

#[test]
fn rigid_joint_slides_as_the_closed_form() {
    // Rigid joint, constant torque above breakaway: θ = (τ − τ_c) t² / (2 I).
    let rig = Rig::rigid();
    let mut m = ArmModel::from_rig(&rig, ModeSource::Table, None).unwrap();
    m.effects.joint_friction = Some(JointFriction::symmetric(0.1, 0.06, 0.0));
    let law = Law::OpenLoop {
        profile: TorqueProfile::Step {
            torque_nm: 0.3,
            start_s: 0.0,
        },
    };
    let mut sim = HybridSim::new(&m, false, HybridOptions::default()).unwrap();
    let tr = sim.run(&law, 101, None).unwrap();
    let t = 0.1;
    let want = (0.3 - 0.06) * t * t / (2.0 * rig.hub_inertia_kg_m2);
    assert!(
        (tr.theta[100] - want).abs() < 1e-9 * want,
        "{} vs {want}",
        tr.theta[100]
    );
}

#[test]
fn per_direction_friction_breaks_away_and_slides_at_its_own_levels() {
    // Rigid joint, static 0.1 / Coulomb 0.06 positive, 0.15 / 0.09 negative.
    // Below either breakaway the joint stays; a constant torque above it slides as
    // θ = (τ ∓ τ_c) t² / (2 I) with that direction's Coulomb level.
    let rig = Rig::rigid();
    let mut m = ArmModel::from_rig(&rig, ModeSource::Table, None).unwrap();
    let mut f = JointFriction::symmetric(0.1, 0.06, 0.0);
    f.static_neg_nm = Some(0.15);
    f.coulomb_neg_nm = Some(0.09);
    m.effects.joint_friction = Some(f);
    let step = |tau: f64| {
        let law = Law::OpenLoop {
            profile: TorqueProfile::Step {
                torque_nm: tau,
                start_s: 0.0,
            },
        };
        let mut sim = HybridSim::new(&m, false, HybridOptions::default()).unwrap();
        sim.run(&law, 101, None).unwrap().theta[100]
    };
    // −0.12 N·m: above the positive breakaway in size, below the negative one: stuck.
    assert_eq!(step(-0.12), 0.0);
    assert!(step(0.12) > 0.0);
    let t: f64 = 0.1;
    let i = rig.hub_inertia_kg_m2;
    let want_pos = (0.3 - 0.06) * t * t / (2.0 * i);
    let want_neg = -(0.3 - 0.09) * t * t / (2.0 * i);
    let (pos, neg) = (step(0.3), step(-0.3));
    assert!(
        (pos - want_pos).abs() < 1e-9 * want_pos,
        "{pos} vs {want_pos}"
    );
    assert!(
        (neg - want_neg).abs() < 1e-9 * want_neg.abs(),
        "{neg} vs {want_neg}"
    );
}

#[test]
fn halving_the_internal_step_converges() {
    // As-measured rig in closed loop from light contact (impacts, stick-slip): outputs with
    // h = 250 µs and h = 125 µs (same event resolution) differ by less than 1e-6 N.
    let (rig, m) = paper();
    let mut am = m.as_measured(&rig).unwrap();
    am.measurement = Default::default();
    let law = explicit(&m, 0.04, 0.05, 1.0);
    let run = |sub: u32, levels: u32| {
        let o = HybridOptions {
            substeps_per_sample: sub,
            bisection_levels: levels,
            ..Default::default()
        };
        HybridSim::new(&am, true, o)
            .unwrap()
            .run(&law, 3000, None)
            .unwrap()
    };
    let a = run(4, 18);
    let b = run(8, 17);
    assert!(a.impacts > 0);
    let d = a
        .force
        .iter()
        .zip(&b.force)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max);
    println!(
        "impacts {} / {}, max force difference {d:.3e} N",
        a.impacts, b.impacts
    );
    assert!(d < 1e-6, "{d}");
}

#[test]
fn the_force_filter_does_not_touch_the_mechanics() {
    // Open loop, so the filtered force feeds nothing back: the tip must move the same with
    // and without the 1600 Hz filter (guards the scaling of the filter states, whose
    // round-off once leaked into the mechanical block of the propagators).
    let (rig, m) = paper();
    let law = Law::OpenLoop {
        profile: TorqueProfile::Step {
            torque_nm: 1.0,
            start_s: 0.0,
        },
    };
    let with = |spec: &str| {
        let e = flexarm_simulate::Effects::parse(spec, 2, Some(1600.0), None).unwrap();
        let mm = m.with_effects(&rig, e).unwrap();
        HybridSim::new(&mm, true, HybridOptions::default())
            .unwrap()
            .run(&law, 300, None)
            .unwrap()
    };
    let a = with("contact_separation");
    let b = with("contact_separation,sensor_filter");
    let c = with("contact_separation,sensor_filter:order=1");
    assert_eq!(a.impacts, b.impacts);
    assert!(
        max_rel_diff(&b.tip_m, &a.tip_m) < 1e-9,
        "{}",
        max_rel_diff(&b.tip_m, &a.tip_m)
    );
    assert!(max_rel_diff(&c.tip_m, &a.tip_m) < 1e-9);
    // The filter itself: its output lags the unfiltered force but has the same final level.
    let n = a.force.len() - 1;
    assert!((b.force[n] - a.force[n]).abs() < 0.05 * a.force[n].abs().max(0.1));
}

#[test]
fn replay_critical_gain_of_the_linear_model_matches_its_poles() {
    // Independent check of the replay test: with no effects the replay is Eq. 8, so its
    // critical gain must agree with the pole-based one (0.0704) to the replay's resolution
    // (slow growth near the boundary takes more than 5 s to show: allow 0.01).
    let (_, m) = paper();
    let d = m.discretize(Configuration::Locked, 1e-3).unwrap();
    let poles = flexarm_simulate::stability::critical_kf(&d, 0.05, 10.0, 1e-6).unwrap();
    let replay = flexarm_simulate::stability::replay_critical_kf(&m, 0.05, 1.0, 1.0, 1e-3)
        .unwrap()
        .unwrap();
    println!("pole critical {poles:.4}, replay critical {replay:.4}");
    assert!(
        replay <= poles + 1e-3 && replay > poles - 0.01,
        "{replay} vs {poles}"
    );
}

#[test]
fn measurement_chain_noise_and_quantisation() {
    // Open loop, so measurements feed nothing back: noisy − clean is the noise itself.
    let (_, m) = paper();
    let law = Law::OpenLoop {
        profile: TorqueProfile::Step {
            torque_nm: 0.5,
            start_s: 0.0,
        },
    };
    let mut noisy = m.clone();
    noisy.measurement = flexarm_simulate::Measurement {
        force_noise_n: 0.05,
        theta_noise_rad: 1e-3,
        ..Default::default()
    };
    let clean = HybridSim::new(&m, true, HybridOptions::default())
        .unwrap()
        .run(&law, 20000, None)
        .unwrap();
    let n = HybridSim::new(
        &noisy,
        true,
        HybridOptions {
            seed: 11,
            ..Default::default()
        },
    )
    .unwrap()
    .run(&law, 20000, None)
    .unwrap();
    let sd = |a: &[f64], b: &[f64]| {
        let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| x - y).collect();
        let mean = d.iter().sum::<f64>() / d.len() as f64;
        (d.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / d.len() as f64).sqrt()
    };
    let (sf, st) = (sd(&n.force, &clean.force), sd(&n.theta, &clean.theta));
    assert!((sf / 0.05 - 1.0).abs() < 0.03, "force noise sd {sf}");
    assert!((st / 1e-3 - 1.0).abs() < 0.03, "theta noise sd {st}");
    // Quantisation: measured force on the A/D grid 1/(K_F K_C), θ on the encoder grid.
    let mut q = m.clone();
    q.measurement.quantize = true;
    let tr = HybridSim::new(&q, true, HybridOptions::default())
        .unwrap()
        .run(&law, 500, None)
        .unwrap();
    let chain = m.chain.clone().unwrap();
    for (f, th) in tr.force.iter().zip(&tr.theta) {
        let c = f / chain.force_per_count_n();
        assert!((c - c.round()).abs() < 1e-9, "force {f} off the A/D grid");
        let e = th / chain.angle_per_count_rad();
        assert!((e - e.round()).abs() < 1e-9);
    }
    assert!((chain.force_per_count_n() - 1.0 / (0.2787 * 409.6)).abs() < 1e-15);
}

/// A fractional actuation delay `d = qT + δ` against the modified-z closed form of the free
/// linear model, `x₊ = Φ(T) x + Φ(T−δ) Γ(δ) u_{k−q−1} + Γ(T−δ) u_{k−q}`, built here from the
/// continuous state space alone. (The simulator steps each sample's two input intervals with
/// propagators of their own lengths; this checks they are the right ones, placed in order.)
#[test]
fn fractional_actuation_delay_equals_the_modified_z_transform() {
    let (rig, base) = paper();
    let ts = base.sample_period_s;
    let mut rng = flexarm_simulate::rng::Rng::new(7);
    let u: Vec<f64> = (0..1500).map(|_| 0.3 * rng.normal()).collect();
    let law = Law::OpenLoop {
        profile: TorqueProfile::Samples {
            torque_nm: u.clone(),
        },
    };
    for d in [0.37e-3, 1.0e-3, 1.37e-3, 2.91e-3] {
        let mut e = base.effects.clone();
        e.modal_damping = Some(vec![0.01, 0.02]);
        e.actuation_delay_s = Some(d);
        let m = base.with_effects(&rig, e).unwrap();
        let ss = m.state_space(Configuration::Free).unwrap();
        let nx = 2 * ss.n_q;
        let zoh = |t: f64| flexarm_simulate::linalg::zoh(&ss.a, &ss.b, nx, 1, t);
        let q = (d / ts + 1e-9).floor() as i64;
        let delta = d - q as f64 * ts;
        let (phi, _) = zoh(ts);
        let (phi_rest, gam_rest) = zoh(ts - delta);
        let (_, gam_delta) = zoh(delta);
        // Φ(T−δ) Γ(δ): the part of the sample under the older command.
        let g_old: Vec<f64> = (0..nx)
            .map(|i| (0..nx).map(|j| phi_rest[i * nx + j] * gam_delta[j]).sum())
            .collect();
        let cmd = |k: i64| if k >= 0 { u[k as usize] } else { 0.0 };
        let mut x = vec![0.0; nx];
        let mut theta = Vec::with_capacity(u.len());
        for k in 0..u.len() as i64 {
            theta.push(x[0]);
            let mut next = vec![0.0; nx];
            for i in 0..nx {
                next[i] = (0..nx).map(|j| phi[i * nx + j] * x[j]).sum::<f64>()
                    + g_old[i] * cmd(k - q - 1)
                    + gam_rest[i] * cmd(k - q);
            }
            x = next;
        }
        let mut h = HybridSim::new(&m, false, HybridOptions::default()).unwrap();
        let hy = h.run(&law, u.len(), None).unwrap();
        let err = max_rel_diff(&hy.theta, &theta);
        assert!(err < 1e-9, "delay {d} s: theta rel diff {err}");
    }
}

#[test]
fn coulomb_above_breakaway_is_refused_not_chattered_through() {
    // Sliding friction above the breakaway level has no consistent motion (stick, break
    // away, stick again at every tick): the simulator refuses it, naming the level, in
    // each direction; Coulomb equal to the breakaway is a valid limit and runs.
    let (_, base) = paper();
    let run = |f: JointFriction| {
        let mut m = base.clone();
        m.effects.joint_friction = Some(f);
        HybridSim::new(&m, false, HybridOptions::default()).map(|_| ())
    };
    let err = run(JointFriction::symmetric(0.06, 0.0601, 0.002)).unwrap_err();
    assert!(err.to_string().contains("friction_coulomb_nm"), "{err}");
    let mut neg = JointFriction::symmetric(0.07, 0.056, 0.002);
    neg.static_neg_nm = Some(0.0613529);
    neg.coulomb_neg_nm = Some(0.0613872);
    let err = run(neg).unwrap_err();
    assert!(err.to_string().contains("friction_coulomb_neg_nm"), "{err}");
    run(JointFriction::symmetric(0.09, 0.09, 0.002)).unwrap();
}
