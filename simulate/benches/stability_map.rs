//! Criterion bench of a stability map (issue 7 target: a 40 × 30 map of 5 s replays in under
//! 20 s on 2 cores): the as-measured paper rig (contact separation, joint friction, modal
//! damping, 1600 Hz filter, saturation, A/D quantisation; noise off), Eq. 9 from light
//! contact, K_f = 0..0.0975 step 0.0025 (40) × f_d = 0.1..3 step 0.1 (30), over rayon's
//! global pool (all cores). Also single 5 s replays on one core: a settled as-measured cell
//! and a bouncing cell (contact loss with thousands of impacts), the two extremes of cost.

use criterion::{criterion_group, criterion_main, Criterion};
use flexarm_simulate::stability::{stability_map, MapAxis, MapSpec, ReplaySpec, Replayer};
use flexarm_simulate::{ArmModel, ModeSource, Rig};
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let rig = Rig::paper();
    let m = ArmModel::from_rig(&rig, ModeSource::Table, None)
        .unwrap()
        .as_measured(&rig)
        .unwrap();
    let kf: Vec<f64> = (0..40).map(|i| i as f64 * 0.0025).collect();
    let fd: Vec<f64> = (1..=30).map(|i| i as f64 * 0.1).collect();
    let spec = MapSpec {
        x: (MapAxis::Kf, kf),
        y: (MapAxis::Fd, fd),
        kf: 0.04,
        base: ReplaySpec::new(0.05, 1.0),
    };
    eprintln!("rayon threads: {}", rayon::current_num_threads());
    let mut g = c.benchmark_group("stability_map");
    g.sample_size(10);
    g.bench_function("as_measured_40x30_5s", |b| {
        b.iter(|| black_box(stability_map(&m, &spec, &|| {}).unwrap()))
    });
    let r = Replayer::new(&m);
    let one = ReplaySpec::new(0.05, 1.0);
    g.bench_function("one_5s_replay_kf_0.04", |b| {
        b.iter(|| black_box(r.classify(0.04, &one).unwrap()))
    });
    // A cell in the bouncing region (2 ms actuation delay, no friction, K_f = 0.08 above its
    // critical 0.038): thousands of impacts in 5 s, the expensive kind of cell.
    let e = flexarm_simulate::Effects::parse(
        "contact_separation,modal_damping,sensor_filter,torque_saturation,actuation_delay:s=0.002",
        m.n_modes(),
        m.rig_filter_hz,
        m.rig_torque_limit_nm,
    )
    .unwrap();
    let base = ArmModel::from_rig(&rig, ModeSource::Table, None).unwrap();
    let bouncing = Replayer::new(&base.with_effects(&rig, e).unwrap());
    let (tr, c) = bouncing.run(0.08, &one).unwrap();
    eprintln!(
        "bouncing cell: class {}, {} impacts in 5 s",
        c.class.as_str(),
        tr.impacts
    );
    g.bench_function("one_5s_replay_bouncing_kf_0.08_delay_2ms", |b| {
        b.iter(|| black_box(bouncing.classify(0.08, &one).unwrap()))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
