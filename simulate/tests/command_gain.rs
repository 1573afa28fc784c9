//! The command gain of a rig logged in device counts (`command_gain` in a rig file): the
//! model driven by `τ` with gain `g` is the gain-1 model driven by `g τ`, on every simulator
//! path (Eq. 8, the hybrid simulator with friction, saturation, delay and contact), for gains
//! drawn over four decades; and the rig file's checks name the key.

use flexarm_simulate::rng::Rng;
use flexarm_simulate::sim::simulate;
use flexarm_simulate::{ArmModel, Effects, Law, ModeSource, Rig, TorqueProfile};

fn drawn_torque(rng: &mut Rng, n: usize, rms: f64) -> Vec<f64> {
    // Band-limited: a first-order low-pass of white noise, so that the joint moves.
    let mut y = 0.0;
    (0..n)
        .map(|_| {
            y = 0.98 * y + 0.2 * rms * rng.normal();
            y
        })
        .collect()
}

fn model(rig: &Rig, gain: Option<f64>, effects: &str) -> ArmModel {
    let mut rig = rig.clone();
    rig.command_gain = gain;
    let base = ArmModel::from_rig(&rig, ModeSource::Solve, None).unwrap();
    let e = Effects::parse(
        effects,
        base.n_modes(),
        rig.sensor.as_ref().and_then(|s| s.filter_hz),
        rig.torque_limit_nm,
    )
    .unwrap();
    base.with_effects(&rig, e).unwrap()
}

fn max_rel_diff(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    let scale = b.iter().fold(1e-300f64, |m, v| m.max(v.abs()));
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
        / scale
}

#[test]
fn a_gain_on_the_command_is_the_command_scaled() {
    let rig = Rig::paper();
    let mut rng = Rng::new(20_261_225);
    let cases = [
        ("", false),
        ("modal_damping", false),
        ("joint_friction,torque_saturation", false),
        ("actuation_delay,modal_damping", true),
        ("contact_separation,joint_friction", true),
    ];
    for (i, (effects, contact)) in cases.iter().enumerate() {
        // log-uniform over 10^-2 .. 10^2
        let g = 10f64.powf(4.0 * rng.uniform() - 2.0);
        let n = 1500;
        let tau = drawn_torque(&mut rng, n, 0.3 / g);
        let scaled: Vec<f64> = tau.iter().map(|v| g * v).collect();
        let with_gain = model(&rig, Some(g), effects);
        let plain = model(&rig, None, effects);
        let law = |t: Vec<f64>| Law::OpenLoop {
            profile: TorqueProfile::Samples { torque_nm: t },
        };
        let dur = (n - 1) as f64 * rig.sample_period_s;
        let a = simulate(&with_gain, *contact, &law(tau.clone()), dur, 1).unwrap();
        let b = simulate(&plain, *contact, &law(scaled), dur, 1).unwrap();
        // The logged command is the command given, not the torque.
        assert_eq!(a.tau_cmd, tau, "case {i}");
        let d = max_rel_diff(&a.theta, &b.theta);
        assert!(d < 1e-9, "case {i} `{effects}` g = {g}: θ differs by {d:e}");
        if *contact {
            let d = max_rel_diff(&a.force, &b.force);
            assert!(
                d < 1e-9,
                "case {i} `{effects}` g = {g}: force differs by {d:e}"
            );
        }
        // And the gain is not a no-op: the unscaled command gives another response.
        let c = simulate(&plain, *contact, &law(tau), dur, 1).unwrap();
        assert!(max_rel_diff(&c.theta, &b.theta) > 1e-3 || (g - 1.0).abs() < 1e-3);
    }
}

#[test]
fn the_gain_is_a_parameter_only_where_the_rig_states_it() {
    let rig = Rig::paper();
    assert!(model(&rig, None, "").params().get("command_gain").is_none());
    let m = model(&rig, Some(0.5), "");
    let mut p = m.params();
    let q = p.param("command_gain").unwrap().clone();
    assert_eq!(q.value, 0.5);
    assert!(q.free && q.lower > 0.0 && (q.lower - 0.5e-3).abs() < 1e-12);
    assert!((q.upper - 500.0).abs() < 1e-9);
    p.set("command_gain", 2.0).unwrap();
    let m2 = m.with_params(&p).unwrap();
    assert_eq!(m2.command_gain, Some(2.0));
    assert_eq!(m2.input_gain(), 2.0);
    // The state space's input column scales with it.
    let b1 = m
        .state_space(flexarm_simulate::Configuration::Free)
        .unwrap()
        .b;
    let b2 = m2
        .state_space(flexarm_simulate::Configuration::Free)
        .unwrap()
        .b;
    for (x, y) in b1.iter().zip(&b2) {
        assert!((4.0 * x - y).abs() <= 1e-12 * y.abs().max(1e-300));
    }
}

#[test]
fn rig_file_checks_name_the_key() {
    let base = flexarm_simulate::rig::PAPER_TOML;
    let with = |line: &str| {
        base.replace(
            "torque_limit_nm = 7.5",
            &format!("torque_limit_nm = 7.5\n{line}"),
        )
    };
    let ok = Rig::from_toml_str(&with("command_gain = 0.002"), "k.toml").unwrap();
    assert_eq!(ok.command_gain, Some(0.002));
    // Round trip through TOML keeps it.
    let back = Rig::from_toml_str(&ok.to_toml_string(), "back.toml").unwrap();
    assert_eq!(back.command_gain, Some(0.002));
    for bad in ["command_gain = 0.0", "command_gain = -1.0"] {
        let e = Rig::from_toml_str(&with(bad), "k.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("command_gain") && e.contains("k.toml"), "{e}");
    }
    // A rigid joint cannot tell the gain from its inertia.
    let rigid = flexarm_simulate::rig::RIGID_TOML;
    let first = rigid
        .lines()
        .position(|l| l.starts_with("hub_inertia"))
        .unwrap();
    let mut lines: Vec<&str> = rigid.lines().collect();
    lines.insert(first + 1, "command_gain = 2.0");
    let e = Rig::from_toml_str(&lines.join("\n"), "r.toml")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("command_gain") && e.contains("[beam]") && e.contains("r.toml"),
        "{e}"
    );
    // A [params.command_gain] table needs the rig's gain.
    let table = format!("{base}\n[params.command_gain]\nupper = 10.0\n");
    let e = Rig::from_toml_str(&table, "t.toml")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("params.command_gain") && e.contains("t.toml"),
        "{e}"
    );
}
