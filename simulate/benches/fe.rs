//! Criterion bench of the finite-element rig as a campaign generator (issue 30, item 7):
//! today's default campaign of nine runs (2 free_random 10 s, 1 torque_ramp 10 s, 2 step
//! 1 s, 3 closed_loop 5 s, 1 open_then_closed 5 s; 52 009 controller samples) on the paper
//! rig's FE link with N = 12 elements (25 coordinates, 26 with the sensor) and the effects
//! contact_separation, joint_friction, modal_damping, actuation_delay, sensor_filter,
//! torque_saturation, with quantisation and force noise; target ≤ 5 s on this 2-core
//! machine, one core. Beside it, the same nine runs by the modal hybrid generator
//! (`experiments::run_experiment`, 2 modes) with the same model.
//!
//! `cargo bench -p flexarm-simulate --bench fe`

use criterion::{criterion_group, criterion_main, Criterion};
use flexarm_simulate::experiments::{run_experiment, Experiment, ExperimentKind};
use flexarm_simulate::fe::experiment::run_experiment_fe;
use flexarm_simulate::fe::sim::FeOptions;
use flexarm_simulate::fe::FeLink;
use flexarm_simulate::{ArmModel, Effects, Measurement, ModeSource, Rig};
use std::hint::black_box;
use std::time::{Duration, Instant};

fn model() -> ArmModel {
    let rig = Rig::paper();
    let base = ArmModel::from_rig(&rig, ModeSource::Table, None).unwrap();
    let e = Effects::parse(
        "contact_separation,joint_friction,modal_damping,actuation_delay,sensor_filter,torque_saturation",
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

/// The nine runs, each experiment's defaults with its own seed.
fn campaign() -> Vec<Experiment> {
    let kinds = [
        (ExperimentKind::FreeRandom, 2),
        (ExperimentKind::TorqueRamp, 1),
        (ExperimentKind::Step, 2),
        (ExperimentKind::ClosedLoop, 3),
        (ExperimentKind::OpenThenClosed, 1),
    ];
    let mut out = Vec::new();
    for (kind, count) in kinds {
        for _ in 0..count {
            let mut e = Experiment::new(kind);
            e.seed = out.len() as u64 + 1;
            out.push(e);
        }
    }
    out
}

fn bench(c: &mut Criterion) {
    let m = model();
    let structure = FeLink::new(&Rig::paper(), 12).unwrap().structure;
    let runs = campaign();
    // What the campaign does, once, outside the timing.
    let t0 = Instant::now();
    for (i, e) in runs.iter().enumerate() {
        let t = Instant::now();
        let r = run_experiment_fe(&structure, &m, e, "bench", FeOptions::default()).unwrap();
        eprintln!(
            "fe run {i} {:>16}: {:>6} samples, {:>3} impacts, {:.3} s",
            e.kind.as_str(),
            r.trace.len(),
            r.trace.impacts,
            t.elapsed().as_secs_f64()
        );
    }
    eprintln!("fe campaign once: {:.3} s", t0.elapsed().as_secs_f64());

    let mut g = c.benchmark_group("campaign_nine_runs");
    g.sample_size(10);
    g.measurement_time(Duration::from_secs(30));
    g.bench_function("fe_n12", |b| {
        b.iter(|| {
            for e in &runs {
                black_box(
                    run_experiment_fe(black_box(&structure), &m, e, "bench", FeOptions::default())
                        .unwrap(),
                );
            }
        })
    });
    g.bench_function("modal_hybrid", |b| {
        b.iter(|| {
            for e in &runs {
                black_box(run_experiment(black_box(&m), e, "bench", Default::default()).unwrap());
            }
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
