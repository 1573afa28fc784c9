//! Criterion bench of the hybrid simulator: a 10 s closed-loop run (Eq. 9 from light contact)
//! of the paper rig with every effect on (target ≤ 10 ms on one core), internal step
//! h = 250 µs (4 per controller sample), events located to h / 2^18 ≈ 0.95 ns.
//!
//! Two variants: 2 link modes with the six effects that keep the mode count
//! (contact_separation, joint_friction, modal_damping, actuation_delay, sensor_filter,
//! torque_saturation) plus quantisation and noise; and all seven effects (unmodeled_mode
//! makes it 3 modes).

use criterion::{criterion_group, criterion_main, Criterion};
use flexarm_simulate::hybrid::{HybridOptions, HybridSim};
use flexarm_simulate::{ArmModel, Effects, ExplicitForce, Law, Measurement, ModeSource, Rig};
use std::hint::black_box;

fn model(spec: &str) -> ArmModel {
    let rig = Rig::paper();
    let base = ArmModel::from_rig(&rig, ModeSource::Table, None).unwrap();
    let e = Effects::parse(
        spec,
        base.n_modes(),
        base.rig_filter_hz,
        base.rig_torque_limit_nm,
    )
    .unwrap();
    let mut m = base.with_effects(&rig, e).unwrap();
    m.measurement = Measurement {
        quantize: true,
        force_noise_n: 0.005,
        ..Measurement::default()
    };
    m
}

fn bench(c: &mut Criterion) {
    let six = "contact_separation,joint_friction,modal_damping,actuation_delay,sensor_filter,torque_saturation";
    let seven = "contact_separation,joint_friction,modal_damping,actuation_delay,sensor_filter,torque_saturation,unmodeled_mode";
    let mut g = c.benchmark_group("hybrid_10s_closed_loop");
    g.sample_size(20);
    for (name, spec) in [
        ("2_modes_six_effects", six),
        ("3_modes_all_seven_effects", seven),
    ] {
        let m = model(spec);
        let law = Law::Explicit {
            law: ExplicitForce {
                kf: 0.04,
                kv: 0.05,
                fd: 1.0,
                length_m: m.length_m,
            },
        };
        // Report what one run does (events, impacts) once, outside the timing.
        let mut s = HybridSim::new(&m, true, HybridOptions::default()).unwrap();
        let tr = s.run(&law, 10_001, None).unwrap();
        eprintln!(
            "{name}: n_x = {}, h = {:.0} us, tick = {:.2e} s, {} impacts, {} events",
            s.n_x(),
            s.internal_step_s() * 1e6,
            s.tick_s(),
            tr.impacts,
            s.events
        );
        g.bench_function(name, |b| {
            b.iter(|| {
                let mut s = HybridSim::new(black_box(&m), true, HybridOptions::default()).unwrap();
                s.run(&law, 10_001, None).unwrap()
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
