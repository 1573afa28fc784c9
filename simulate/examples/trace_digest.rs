//! Prints a digest (FNV-1a of every f64's bits) of the traces of a fixed set of hybrid runs:
//! every experiment kind of the paper rig under a range of effect sets, delays of whole and
//! split internal steps, and noise and quantisation on. For speed work on the simulator: a
//! change that is meant to leave the arithmetic unchanged must leave every line unchanged.
//!
//! `cargo run --release -p flexarm-simulate --example trace_digest > before.txt`

use flexarm_simulate::experiments::{run_experiment, Experiment, ExperimentKind};
use flexarm_simulate::hybrid::HybridOptions;
use flexarm_simulate::{ArmModel, Effects, Measurement, ModeSource, Rig};

fn fnv(h: &mut u64, xs: &[f64]) {
    for x in xs {
        for b in x.to_bits().to_le_bytes() {
            *h ^= b as u64;
            *h = h.wrapping_mul(0x100_0000_01b3);
        }
    }
}

fn main() {
    let rig = Rig::paper();
    let base = ArmModel::from_rig(&rig, ModeSource::Table, None).expect("paper rig");
    let specs = [
        "",
        "joint_friction",
        "joint_friction,modal_damping,actuation_delay",
        "joint_friction,modal_damping,actuation_delay:delay=0.0013",
        "joint_friction,modal_damping,actuation_delay:delay=0.0021",
        "contact_separation,modal_damping",
        "contact_separation,joint_friction,modal_damping,actuation_delay:delay=0.0017",
        "contact_separation,joint_friction,modal_damping,actuation_delay,sensor_filter,torque_saturation",
        "contact_separation,joint_friction,modal_damping,actuation_delay,sensor_filter,torque_saturation,unmodeled_mode",
        "modal_damping,sensor_filter",
    ];
    let mut all = 0xcbf2_9ce4_8422_2325u64;
    for spec in specs {
        let e = Effects::parse(
            spec,
            base.n_modes(),
            base.rig_filter_hz,
            base.rig_torque_limit_nm,
        )
        .expect("effects");
        let mut m = base.with_effects(&rig, e).expect("model");
        m.measurement = Measurement {
            quantize: true,
            force_noise_n: 0.005,
            ..Measurement::default()
        };
        for kind in ExperimentKind::all() {
            let mut exp = Experiment::new(kind);
            exp.seed = 7;
            let run = run_experiment(&m, &exp, "d", HybridOptions::default()).expect("run");
            let tr = &run.trace;
            let mut h = 0xcbf2_9ce4_8422_2325u64;
            for s in [
                &tr.t,
                &tr.tau_cmd,
                &tr.theta,
                &tr.theta_dot,
                &tr.force,
                &tr.tip_m,
            ] {
                fnv(&mut h, s);
            }
            if let Some(s) = &tr.strain {
                fnv(&mut h, s);
            }
            fnv(&mut all, &[f64::from_bits(h)]);
            println!(
                "{:<16} {:<100} {:016x} {} impacts",
                kind.as_str(),
                if spec.is_empty() { "-" } else { spec },
                h,
                tr.impacts
            );
        }
    }
    println!("all {all:016x}");
}
