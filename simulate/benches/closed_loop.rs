//! Criterion benches of the model core.
//!
//! - `closed_loop_locked_2mode`: Eq. 8 + Eq. 9 on the paper's locked 2-mode model (6 states),
//!   per controller sample (target ≤ 20 ns), both the bare force loop and the full simulator
//!   that records every run-format signal.
//! - `discretize_6state`: matrix exponential of the augmented 7×7 matrix + Γ (target < 20 µs).
//!
//! After the criterion groups, if `python3` with numpy/scipy is available, the same system is
//! run by `reference_loop.py` (plain numpy loop and `scipy.signal.dlsim`) and the ratios printed.

use criterion::{criterion_group, Criterion, Throughput};
use flexarm_simulate::linear::{
    explicit_force_response, simulate_discrete, simulate_discrete_into,
};
use flexarm_simulate::{ArmModel, Configuration, ExplicitForce, Law, ModeSource, Rig};
use std::hint::black_box;
use std::time::Instant;

const N: usize = 100_000;

fn setup() -> (ArmModel, flexarm_simulate::Discrete, ExplicitForce) {
    let model = ArmModel::from_rig(&Rig::paper(), ModeSource::Table, None).unwrap();
    let d = model.discretize(Configuration::Locked, 1e-3).unwrap();
    let law = ExplicitForce {
        kf: 0.04,
        kv: 0.05,
        fd: 1.0,
        length_m: model.length_m,
    };
    (model, d, law)
}

fn arrays(d: &flexarm_simulate::Discrete) -> ([[f64; 6]; 6], [f64; 6], [f64; 6]) {
    let mut phi = [[0.0; 6]; 6];
    for (i, r) in phi.iter_mut().enumerate() {
        r.copy_from_slice(&d.phi[i * 6..i * 6 + 6]);
    }
    let mut g = [0.0; 6];
    g.copy_from_slice(&d.gamma);
    let mut h = [0.0; 6];
    h.copy_from_slice(&d.continuous.h_force);
    (phi, g, h)
}

fn benches(c: &mut Criterion) {
    let (model, d, law) = setup();
    let (phi, g, h) = arrays(&d);
    let mut grp = c.benchmark_group("closed_loop_locked_2mode");
    grp.throughput(Throughput::Elements(N as u64));
    let mut buf = vec![0.0; N];
    grp.bench_function("force_loop_100k_samples", |b| {
        b.iter(|| explicit_force_response::<6>(&phi, &g, &h, black_box(&law), [0.0; 6], &mut buf))
    });
    let full_law = Law::Explicit { law };
    grp.bench_function("full_trace_100k_samples", |b| {
        b.iter(|| simulate_discrete(&d, black_box(&full_law), N, None))
    });
    let mut reuse = simulate_discrete(&d, &full_law, N, None);
    grp.bench_function("full_trace_reused_buffers_100k_samples", |b| {
        b.iter(|| simulate_discrete_into(&d, black_box(&full_law), N, None, &mut reuse))
    });
    grp.finish();
    c.bench_function("discretize_6state", |b| {
        b.iter(|| {
            black_box(&model)
                .discretize(Configuration::Locked, black_box(1e-3))
                .unwrap()
        })
    });
}

fn python_reference() {
    let (_, d, law) = setup();
    let (phi, g, h) = arrays(&d);
    let mut buf = vec![0.0; N];
    let mut best = f64::MAX;
    for _ in 0..20 {
        let t0 = Instant::now();
        explicit_force_response::<6>(&phi, &g, &h, black_box(&law), [0.0; 6], &mut buf);
        best = best.min(t0.elapsed().as_secs_f64());
    }
    let rust_ns = best / N as f64 * 1e9;
    let cfg = serde_like_json(&d, &law);
    let path = std::env::temp_dir().join(format!("flexarm-bench-{}.json", std::process::id()));
    std::fs::write(&path, cfg).unwrap();
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/benches/reference_loop.py");
    let out = std::process::Command::new("python3")
        .arg(script)
        .arg(&path)
        .arg(N.to_string())
        .output();
    let _ = std::fs::remove_file(&path);
    match out {
        Ok(o) if o.status.success() => {
            let text = String::from_utf8_lossy(&o.stdout);
            let get = |key: &str| -> Option<f64> {
                let i = text.find(&format!("\"{key}\": "))? + key.len() + 4;
                text[i..].split([',', '}']).next()?.trim().parse().ok()
            };
            println!("reference (same system, {N} samples): rust {rust_ns:.2} ns/sample, final force {:.9}", buf[N - 1]);
            for name in ["numpy_loop", "scipy_dlsim"] {
                if let (Some(ns), Some(f)) = (
                    get(&format!("{name}_ns_per_sample")),
                    get(&format!("{name}_final_force_n")),
                ) {
                    println!(
                        "  {name}: {ns:.1} ns/sample (rust is {:.0}x faster), final force {f:.9}",
                        ns / rust_ns
                    );
                }
            }
        }
        Ok(o) => println!(
            "python reference failed (pip install numpy scipy): {}",
            String::from_utf8_lossy(&o.stderr)
        ),
        Err(e) => println!("python3 not available for the reference: {e}"),
    }
}

fn serde_like_json(d: &flexarm_simulate::Discrete, law: &ExplicitForce) -> String {
    let list = |v: &[f64]| {
        v.iter()
            .map(|x| format!("{x:e}"))
            .collect::<Vec<_>>()
            .join(",")
    };
    format!(
        "{{\"phi\":[{}],\"gamma\":[{}],\"h\":[{}],\"kf\":{:e},\"kv\":{:e},\"fd\":{:e},\"length_m\":{:e},\"sample_period_s\":{:e}}}",
        list(&d.phi),
        list(&d.gamma),
        list(&d.continuous.h_force),
        law.kf,
        law.kv,
        law.fd,
        law.length_m,
        d.sample_period_s
    )
}

criterion_group!(group, benches);

fn main() {
    group();
    Criterion::default().configure_from_args().final_summary();
    python_reference();
}
