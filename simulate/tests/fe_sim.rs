//! The finite-element rig's time-domain simulator against independent references (issue 30,
//! items 1 and 2): the rule's energy conservation, the contact damping's closed-form
//! restitution, moment balance and the static solution `K⁻¹ F`, the structure's own
//! eigenfrequencies (a generalized eigenproblem, not a time integration), Karnopp's stick
//! and breakaway levels, and convergence in the sub-step.

use flexarm_simulate::experiments::{run_experiment, Experiment, ExperimentKind};
use flexarm_simulate::fe::contact::restitution_of_damping_ratio;
use flexarm_simulate::fe::experiment::run_experiment_fe;
use flexarm_simulate::fe::friction::JointPhase;
use flexarm_simulate::fe::sim::{FeOptions, FeSim};
use flexarm_simulate::fe::{FeLink, LinkStructure};
use flexarm_simulate::{
    ArmModel, ContactSeparation, Effects, JointFriction, Law, Measurement, ModeSource, Rig,
    SimError, TorqueProfile,
};
use nalgebra::{DMatrix, DVector};

const TAU: f64 = std::f64::consts::TAU;

fn paper() -> (Rig, ArmModel) {
    let rig = Rig::paper();
    let m = ArmModel::from_rig(&rig, ModeSource::Table, None).unwrap();
    (rig, m)
}

fn fe12(rig: &Rig) -> LinkStructure {
    FeLink::new(rig, 12).unwrap().structure
}

/// The paper's model with the effects of `spec` (cli.md syntax), ideal measurements.
fn with_effects(spec: &str) -> ArmModel {
    let (rig, base) = paper();
    let e = Effects::parse(
        spec,
        base.n_modes(),
        base.rig_filter_hz,
        base.rig_torque_limit_nm,
    )
    .unwrap();
    base.with_effects(&rig, e).unwrap()
}

fn zero_torque() -> Law {
    Law::OpenLoop {
        profile: TorqueProfile::Step {
            torque_nm: 0.0,
            start_s: 0.0,
        },
    }
}

fn rel_diff(a: &[f64], b: &[f64]) -> f64 {
    let d = a
        .iter()
        .zip(b)
        .map(|(x, y)| (x - y).powi(2))
        .sum::<f64>()
        .sqrt();
    d / b.iter().map(|y| y * y).sum::<f64>().sqrt().max(1e-300)
}

/// Magnitude of the Hann-windowed DTFT of `x` (sampled at `dt_s`) at `f_hz` (the phasor by
/// recurrence, re-anchored every 1024 samples).
fn dtft(x: &[f64], dt_s: f64, f_hz: f64) -> f64 {
    let n = x.len();
    let mean = x.iter().sum::<f64>() / n as f64;
    let step = TAU * f_hz * dt_s;
    let (s1, c1) = step.sin_cos();
    let (mut s, mut c) = (0.0f64, 1.0f64);
    let (mut re, mut im) = (0.0, 0.0);
    for (i, v) in x.iter().enumerate() {
        if i % 1024 == 0 {
            (s, c) = (step * i as f64).sin_cos();
        }
        let w = 0.5 - 0.5 * (TAU * i as f64 / (n - 1) as f64).cos();
        re += w * (v - mean) * c;
        im -= w * (v - mean) * s;
        (s, c) = (s * c1 + c * s1, c * c1 - s * s1);
    }
    (re * re + im * im).sqrt()
}

/// The frequency of the largest spectral peak of `x` in `[lo, hi]` Hz: a grid at half the
/// record's resolution (the Hann main lobe is four bins wide), then golden-section
/// refinement.
fn dominant_hz(x: &[f64], dt_s: f64, lo: f64, hi: f64) -> f64 {
    let df = 0.5 / (x.len() as f64 * dt_s);
    let mut best = (lo, 0.0);
    let mut f = lo;
    while f <= hi {
        let a = dtft(x, dt_s, f);
        if a > best.1 {
            best = (f, a);
        }
        f += df;
    }
    let (mut a, mut b) = (best.0 - df, best.0 + df);
    let g = 0.5 * (5f64.sqrt() - 1.0);
    for _ in 0..60 {
        let c = b - g * (b - a);
        let d = a + g * (b - a);
        if dtft(x, dt_s, c) > dtft(x, dt_s, d) {
            b = d;
        } else {
            a = c;
        }
    }
    0.5 * (a + b)
}

#[test]
fn bad_options_and_inputs_are_errors_not_panics() {
    let (rig, m) = paper();
    let s = fe12(&rig);
    let bad = |o: FeOptions| FeSim::new(&s, &m, false, o).err();
    let e = bad(FeOptions {
        substeps_per_sample: 0,
        ..Default::default()
    });
    assert!(
        matches!(
            e,
            Some(SimError::InvalidInput {
                what: "substeps_per_sample",
                ..
            })
        ),
        "{e:?}"
    );
    assert!(bad(FeOptions {
        checks_per_sample: 0,
        ..Default::default()
    })
    .is_some());
    // 4096 = 3 × (not a power of two).
    assert!(bad(FeOptions {
        checks_per_sample: 3,
        ..Default::default()
    })
    .is_some());
    assert!(bad(FeOptions {
        rayleigh_stiffness_s: -1e-5,
        ..Default::default()
    })
    .is_some());
    assert!(bad(FeOptions {
        contact_stiffness_n_per_m: Some(f64::NAN),
        ..Default::default()
    })
    .is_some());
    // A sensor in front of the tip on a rig without one.
    let mut no_sensor = m.clone();
    no_sensor.sensor = None;
    let e = FeSim::new(&s, &no_sensor, true, FeOptions::default()).err();
    assert!(matches!(e, Some(SimError::MissingRigData { .. })), "{e:?}");
    // Coulomb above breakaway (parameter sets come from fits, not only from specs).
    let mut fr = m.clone();
    fr.effects.joint_friction = Some(JointFriction::symmetric(0.05, 0.07, 0.0));
    assert!(FeSim::new(&s, &fr, false, FeOptions::default()).is_err());
    // Restitution outside [0, 1], a negative delay.
    let mut cs = m.clone();
    cs.effects.contact_separation = Some(ContactSeparation {
        gap_m: 0.0,
        restitution: 1.5,
        sensor_zeta: 0.0,
    });
    assert!(FeSim::new(&s, &cs, true, FeOptions::default()).is_err());
    let mut dl = m.clone();
    dl.effects.actuation_delay_s = Some(-1e-3);
    assert!(FeSim::new(&s, &dl, false, FeOptions::default()).is_err());
    // A structure whose rows do not match its matrices; a wrong initial state length.
    let mut short = s.clone();
    short.tip_row.pop();
    assert!(FeSim::new(&short, &m, false, FeOptions::default()).is_err());
    let mut sim = FeSim::new(&s, &m, false, FeOptions::default()).unwrap();
    assert!(sim.set_state(&[0.0; 3], &[0.0; 3]).is_err());
}

/// Newmark's average-acceleration rule conserves `½ q̇ᵀ M q̇ + ½ qᵀ K q` of an undamped linear
/// system exactly: over 10 s (10⁴ samples, 4·10⁷ sub-steps) the drift is round-off. Free link,
/// and the link with the sensor behind an open gap (its own undamped mass–spring, never
/// touched).
#[test]
fn undamped_free_vibration_keeps_its_energy() {
    let (rig, base) = paper();
    let s = fe12(&rig);
    let (omega, shapes) = s.free_modes().unwrap();
    assert_eq!(omega[0], 0.0);
    let n = s.n_q();
    // A rigid spin plus three flexible modes, displaced and moving.
    let q: DVector<f64> =
        shapes.column(1) * 2e-3 + shapes.column(2) * 1e-3 + shapes.column(4) * 3e-4;
    // The spin is away from the sensor (negative), so the gapped case never touches it.
    let v: DVector<f64> = shapes.column(0) * -0.05 + shapes.column(3) * (0.4 * omega[3] * 1e-3);
    let mut gapped = base.clone();
    gapped.effects.contact_separation = Some(ContactSeparation {
        gap_m: 0.05,
        restitution: 0.5,
        sensor_zeta: 0.0,
    });
    for (model, contact) in [(&base, false), (&gapped, true)] {
        let mut sim = FeSim::new(&s, model, contact, FeOptions::default()).unwrap();
        let mut q0 = q.as_slice().to_vec();
        let mut v0 = v.as_slice().to_vec();
        if contact {
            // The sensor mass moves too: 0.1 mm, 0.2 m/s.
            q0.push(1e-4);
            v0.push(0.2);
        }
        assert_eq!(q0.len(), sim.n_q());
        sim.set_state(&q0, &v0).unwrap();
        let e0 = sim.energy_j();
        let mut worst = 0.0f64;
        for _ in 0..10 {
            let tr = sim.run(&zero_torque(), 1000).unwrap();
            assert_eq!(tr.impacts, 0);
            worst = worst.max((sim.energy_j() - e0).abs() / e0);
        }
        // The motion is real: the hub turned by ~7 rad.
        let theta: f64 = s.hub_row.iter().zip(sim.state()).map(|(a, b)| a * b).sum();
        assert!(theta < -5.0, "{theta}");
        eprintln!(
            "contact {contact}: energy {e0:.6e} J, worst relative drift {worst:.2e} over 10 s"
        );
        assert!(worst < 1e-6, "energy drift {worst}");
        assert_eq!(n + contact as usize, sim.n_q());
    }
}

/// Sets a rigid rotation of the link toward the sensor at `tip_m_s` at the tip, the sensor
/// at rest, and runs `samples` samples with no torque.
fn fly_onto_sensor(sim: &mut FeSim, s: &LinkStructure, tip_m_s: f64, samples: usize) {
    let (_, shapes) = s.free_modes().unwrap();
    let rigid = shapes.column(0);
    let v_tip: f64 = s.tip_row.iter().zip(rigid.iter()).map(|(a, b)| a * b).sum();
    let mut v: Vec<f64> = rigid.iter().map(|x| x * tip_m_s / v_tip).collect();
    v.push(0.0);
    sim.set_state(&vec![0.0; s.n_q() + 1], &v).unwrap();
    sim.run(&zero_torque(), samples).unwrap();
}

/// An impact on the sensor returns the restitution its damping was chosen for.
///
/// A rigid arm (one coordinate, the hub angle; tip `l θ`, tip mass `I/l²` ≈ 19 g against
/// the sensor's 0.83 g) flying onto the sensor at 5 cm/s is the two-body contact of the
/// closed form, up to the sensor spring acting during the ~30 µs contact: with the paper's
/// `k_s` (k_s / k_c = 10⁻³) the rebound is ~0.2 % slower, with `k_s` a thousand times softer
/// (k_c kept) within 10⁻⁴. On the FE link (N = 12) the tip is not a rigid body over a 30 µs
/// contact (a flexural wavelength at the contact frequency, ~4 cm, is about one element):
/// the link's vibration takes part of the energy and the first rebound is slower than the
/// contact's restitution, so there the test is energy: with `e = 1` (no contact damper) the
/// impact conserves the total energy, contact spring included.
#[test]
fn impact_returns_the_restitution_the_contact_damping_implies() {
    let (rig, base) = paper();
    let l = rig.beam.as_ref().unwrap().length_m;
    let rigid = LinkStructure {
        m: DMatrix::from_element(1, 1, 4e-3),
        k: DMatrix::zeros(1, 1),
        hub_row: vec![1.0],
        tip_row: vec![l],
        strain_row: None,
        length_m: l,
    };
    let k_s = base.sensor.as_ref().unwrap().stiffness_n_per_m;
    for e in [0.3, 0.6, 0.9] {
        for (k_sensor, tol) in [(k_s, 4e-3), (1e-3 * k_s, 2e-4)] {
            let mut model = base.clone();
            model.sensor.as_mut().unwrap().stiffness_n_per_m = k_sensor;
            model.effects.contact_separation = Some(ContactSeparation {
                gap_m: 1e-4,
                restitution: e,
                sensor_zeta: 0.0,
            });
            let opts = FeOptions {
                contact_stiffness_n_per_m: Some(1000.0 * k_s),
                ..Default::default()
            };
            let mut sim = FeSim::new(&rigid, &model, true, opts).unwrap();
            let p = sim.penalty().unwrap();
            assert!((restitution_of_damping_ratio(p.damping_ratio()) - e).abs() < 1e-12);
            fly_onto_sensor(&mut sim, &rigid, 0.05, 4);
            let log = sim.contact_log();
            assert!(
                log.len() >= 2 && log[0].closing && !log[1].closing,
                "{log:?}"
            );
            let seen = -log[1].penetration_rate_m_s / log[0].penetration_rate_m_s;
            let contact_us = (log[1].time_s - log[0].time_s) * 1e6;
            eprintln!(
                "rigid arm, k_s {k_sensor} N/m: e = {e}: seen {seen:.5} (contact {contact_us:.1} us)"
            );
            assert!(
                (seen - e).abs() < tol * e,
                "e = {e}, k_s {k_sensor}: seen {seen}"
            );
        }
    }
    let fe = fe12(&rig);
    let mut model = base.clone();
    model.effects.contact_separation = Some(ContactSeparation {
        gap_m: 1e-4,
        restitution: 1.0,
        sensor_zeta: 0.0,
    });
    let mut sim = FeSim::new(&fe, &model, true, FeOptions::default()).unwrap();
    fly_onto_sensor(&mut sim, &fe, 0.05, 0);
    let e0 = sim.energy_j();
    sim.run(&zero_torque(), 4).unwrap();
    let log = sim.contact_log().to_vec();
    let drift = (sim.energy_j() - e0).abs() / e0;
    let first = -log[1].penetration_rate_m_s / log[0].penetration_rate_m_s;
    eprintln!(
        "fe12, e = 1: {} contact events, first rebound {first:.4}, energy drift {drift:.2e}",
        log.len()
    );
    assert!(log.len() >= 2 && first < 1.0);
    assert!(drift < 1e-6, "{drift}");
}

/// Locked to the sensor, a held torque settles to the static solution `K⁻¹ F` of the locked
/// matrices (an LU solve, no time integration), and the measured force to moment balance
/// `τ / l` (the beam carries the tip force's moment to the hub: exact for the Hermite FE,
/// whose statics under end loads are exact, and for a modal reduction, whose rigid-rotation
/// equation is the hub's moment balance). The full FE (N = 12) and its reduction to the
/// rigid rotation and three flexible modes run through the same code.
#[test]
fn locked_step_settles_to_the_static_solution_and_moment_balance() {
    let (rig, base) = paper();
    let full = fe12(&rig);
    let reduced = full.reduced(3).unwrap();
    let mut model = base.clone();
    model.effects.modal_damping = Some(vec![0.3]);
    let tau = 0.8;
    let law = Law::OpenLoop {
        profile: TorqueProfile::Step {
            torque_nm: tau,
            start_s: 0.0,
        },
    };
    let sensor = base.sensor.as_ref().unwrap();
    for s in [&full, &reduced] {
        let mut sim = FeSim::new(s, &model, true, FeOptions::default()).unwrap();
        let tr = sim.run(&law, 2001).unwrap();
        let (_, k) = s.locked_matrices(sensor.mass_kg, sensor.stiffness_n_per_m);
        let f = DVector::from_column_slice(&s.hub_row) * tau;
        let z = k.lu().solve(&f).unwrap();
        let tip: f64 = s.tip_row.iter().zip(z.iter()).map(|(a, b)| a * b).sum();
        let hub: f64 = s.hub_row.iter().zip(z.iter()).map(|(a, b)| a * b).sum();
        let force_static = sensor.stiffness_n_per_m * tip;
        let force = *tr.force.last().unwrap();
        let theta = *tr.theta.last().unwrap();
        eprintln!(
            "n_q {}: force {force:.9} N (K⁻¹F {force_static:.9}, τ/l {:.9}), θ {theta:.9} ({hub:.9})",
            s.n_q(),
            tau / s.length_m
        );
        assert!((force - force_static).abs() < 1e-6 * force_static);
        assert!((force - tau / s.length_m).abs() < 1e-6 * force_static);
        assert!((theta - hub).abs() < 1e-6 * hub.abs());
    }
}

/// The dominant oscillation of a free run (no damping, after a 2 ms torque pulse) is the
/// structure's first free mode of the eigenproblem, and of a locked run its first locked
/// mode, within 0.1 % (the tip's deflection from the rigid line, a 10 s record); for the
/// full FE and its reduction to three flexible modes.
#[test]
fn dominant_frequencies_are_the_eigenfrequencies() {
    let (rig, base) = paper();
    let full = fe12(&rig);
    let reduced = full.reduced(3).unwrap();
    let sensor = base.sensor.as_ref().unwrap();
    let pulse = Law::OpenLoop {
        profile: TorqueProfile::Samples {
            torque_nm: vec![0.05, 0.05],
        },
    };
    for s in [&full, &reduced] {
        let free_hz = s.free_hz().unwrap()[0];
        let locked_hz = s
            .locked_hz(sensor.mass_kg, sensor.stiffness_n_per_m)
            .unwrap()[0];
        for (contact, want) in [(false, free_hz), (true, locked_hz)] {
            let mut sim = FeSim::new(s, &base, contact, FeOptions::default()).unwrap();
            let tr = sim.run(&pulse, 10_000).unwrap();
            let rel: Vec<f64> = tr
                .tip_m
                .iter()
                .zip(&tr.theta)
                .map(|(t, th)| t - s.length_m * th)
                .collect();
            let got = dominant_hz(&rel[100..], tr.sample_period_s, 5.0, 400.0);
            eprintln!(
                "n_q {}, contact {contact}: dominant {got:.6} Hz, eigen {want:.6} Hz ({:+.1e})",
                s.n_q(),
                got / want - 1.0
            );
            assert!((got - want).abs() < 1e-3 * want, "{got} vs {want}");
        }
    }
}

/// Karnopp stick: a torque ramp below the breakaway level leaves the joint stuck (hub rate
/// and angle 0); above it the joint breaks away at the static level, to within one D/A count
/// of the quantised command.
#[test]
fn karnopp_sticks_below_breakaway_and_breaks_away_at_the_static_level() {
    let (rig, base) = paper();
    let s = fe12(&rig);
    let mut model = base.clone();
    model.effects.joint_friction = Some(JointFriction::symmetric(0.09, 0.07, 0.002));
    let ramp = |peak_nm: f64| Law::OpenLoop {
        profile: TorqueProfile::Ramp {
            peak_nm,
            rise_s: 1.0,
        },
    };
    let mut sim = FeSim::new(&s, &model, false, FeOptions::default()).unwrap();
    let tr = sim.run(&ramp(0.085), 2001).unwrap();
    let worst_rate = tr.theta_dot.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let worst_angle = tr.theta.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(
        worst_rate < 1e-12 && worst_angle < 1e-12,
        "{worst_rate} {worst_angle}"
    );
    assert_eq!(sim.joint_phase(), JointPhase::Stick);

    model.measurement = Measurement {
        quantize: true,
        ..Measurement::default()
    };
    let count = model.chain.as_ref().unwrap().torque_per_count_nm();
    let mut sim = FeSim::new(&s, &model, false, FeOptions::default()).unwrap();
    let tr = sim.run(&ramp(0.15), 2001).unwrap();
    // The first sample with the hub moving; the command held over the interval before it.
    let k = tr
        .theta_dot
        .iter()
        .position(|v| v.abs() > 0.0)
        .expect("the joint breaks away");
    let applied = |i: usize| (tr.tau_cmd[i] / count).round() * count;
    eprintln!(
        "breakaway at sample {k}: applied {:.6} N·m (before {:.6}), static 0.09, count {count:.3e}",
        applied(k - 1),
        applied(k - 2)
    );
    assert!(applied(k - 1) > 0.09 && applied(k - 1) <= 0.09 + count);
    assert!(applied(k - 2) <= 0.09);
    assert!(tr.theta_dot[k..].iter().take(100).all(|v| *v > 0.0));
}

/// Halving the sub-step changes the campaign's outputs by less than 10⁻⁴ relative per
/// signal: a closed-loop run from light contact with separation, impacts and stick–slip
/// friction (and delay, filter, damping), and a free_random run with friction.
#[test]
fn halving_the_substep_changes_the_outputs_by_less_than_1e_4() {
    let (rig, _) = paper();
    let s = fe12(&rig);
    let model = with_effects(
        "contact_separation,joint_friction,modal_damping,actuation_delay:delay=0.0015,sensor_filter",
    );
    for (kind, duration_s) in [
        (ExperimentKind::ClosedLoop, 2.0),
        (ExperimentKind::FreeRandom, 3.0),
    ] {
        let mut exp = Experiment::new(kind);
        exp.duration_s = duration_s;
        let run = |sub: u32| {
            run_experiment_fe(
                &s,
                &model,
                &exp,
                "conv",
                FeOptions {
                    substeps_per_sample: sub,
                    ..Default::default()
                },
            )
            .unwrap()
            .trace
        };
        let (a, b) = (run(4096), run(8192));
        if kind == ExperimentKind::ClosedLoop {
            assert!(b.impacts > 0, "the run must exercise the contact");
        }
        let mut sigs = vec![
            ("theta", rel_diff(&a.theta, &b.theta)),
            ("theta_dot", rel_diff(&a.theta_dot, &b.theta_dot)),
            ("tau_cmd", rel_diff(&a.tau_cmd, &b.tau_cmd)),
            ("tip", rel_diff(&a.tip_m, &b.tip_m)),
        ];
        if !b.force.is_empty() {
            sigs.push(("force", rel_diff(&a.force, &b.force)));
        }
        if let (Some(x), Some(y)) = (&a.strain, &b.strain) {
            sigs.push(("strain", rel_diff(x, y)));
        }
        eprintln!("{kind:?} ({} impacts): {sigs:?}", b.impacts);
        for (name, d) in sigs {
            assert!(d < 1e-4, "{kind:?} {name}: {d}");
        }
    }
}

/// The FE generator writes the modal generator's metadata, plus its own keys.
#[test]
fn experiment_metadata_is_the_modal_generators_plus_fe_keys() {
    let (rig, base) = paper();
    let s = fe12(&rig);
    let model = base.as_measured(&rig).unwrap();
    let mut exp = Experiment::new(ExperimentKind::OpenThenClosed);
    exp.duration_s = 2.5;
    let fe = run_experiment_fe(&s, &model, &exp, "otc-1", FeOptions::default()).unwrap();
    let modal = run_experiment(&model, &exp, "otc-1", Default::default()).unwrap();
    assert_eq!(&fe.metadata[..modal.metadata.len()], &modal.metadata[..]);
    assert_eq!(fe.meta("generator_model"), Some("fe"));
    assert_eq!(fe.meta("fe_dofs"), Some("25"));
    assert_eq!(fe.trace.len(), modal.trace.len());
    // The preload holds the tip on the sensor: before the switch the force's moment `f l`
    // balances the held torque up to what the stuck joint holds (its breakaway level), plus
    // noise and A/D counts.
    let k = (1.9 / model.sample_period_s) as usize;
    let held = fe.trace.force[k] * s.length_m - exp.preload_nm;
    let f = model.effects.joint_friction.as_ref().unwrap();
    assert!(held.abs() <= f.static_nm + 0.01, "{held}");
}
