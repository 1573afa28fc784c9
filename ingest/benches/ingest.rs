//! Ingest speed: a 60 s, 1 kHz, 4-topic ROS 2 MCAP (zstd, chunked, CDR) and the same run as
//! CSV. Reports MB/s and rows/s (criterion), then, in the same run, times the Python
//! `mcap-ros2-support` reader and `pyarrow.csv` on the same files (`benches/python_reference.py`)
//! and prints the ratios.
//!
//! `cargo bench -p flexarm-ingest --bench ingest`

use criterion::{criterion_group, Criterion, Throughput};
use flexarm_ingest::mcap_write::McapRun;
use flexarm_ingest::{
    read_csv, read_mcap, CsvWriteOptions, McapReadOptions, McapWriteOptions, Metadata, RunTable,
    SignalChain, TopicMap,
};
use std::path::{Path, PathBuf};
use std::time::Instant;

const N: usize = 60_000;

fn files() -> (PathBuf, PathBuf) {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("flexarm-ingest-bench");
    std::fs::create_dir_all(&dir).unwrap();
    let (mcap, csv) = (dir.join("run60s.mcap"), dir.join("run60s.csv"));
    if !mcap.exists() || !csv.exists() {
        let t: Vec<f64> = (0..N).map(|i| i as f64 * 1e-3).collect();
        let wave = |f: f64, a: f64| -> Vec<f64> {
            t.iter()
                .map(|t| a * (f * t).sin() + 0.01 * (7.3 * f * t).cos())
                .collect()
        };
        let mut meta = Metadata::new();
        meta.insert("run_id".into(), "bench-60s".into());
        meta.insert("experiment".into(), "free_random".into());
        let run = RunTable::new(
            t.clone(),
            vec![
                ("tau_cmd".into(), wave(13.0, 0.8)),
                ("theta".into(), wave(3.0, 0.2)),
                ("theta_dot".into(), wave(3.0, 0.6)),
                ("force".into(), wave(23.0, 1.5)),
                ("strain".into(), wave(31.0, 1e-4)),
            ],
            meta,
            Path::new("<bench>"),
        )
        .unwrap();
        let m = McapRun::from_table(&run, 1_765_000_000_000_000_000, &TopicMap::default()).unwrap();
        flexarm_ingest::write_mcap(&m, &mcap, &McapWriteOptions::default()).unwrap();
        flexarm_ingest::write_csv(&run, &csv, &CsvWriteOptions::default()).unwrap();
    }
    (mcap, csv)
}

fn bench(c: &mut Criterion) {
    let (mcap, csv) = files();
    let opts = McapReadOptions::default();
    let chain = SignalChain::paper();
    for (name, path) in [("mcap_zstd_cdr", &mcap), ("csv", &csv)] {
        let bytes = std::fs::metadata(path).unwrap().len();
        for (unit, tp) in [
            ("bytes", Throughput::Bytes(bytes)),
            ("rows", Throughput::Elements(N as u64)),
        ] {
            let mut g = c.benchmark_group(format!("ingest_{name}_{unit}"));
            g.sample_size(20).throughput(tp);
            g.bench_function("read", |b| {
                b.iter(|| {
                    if name == "csv" {
                        read_csv(path, &chain).unwrap().len()
                    } else {
                        read_mcap(path, &opts).unwrap()[0].len()
                    }
                })
            });
            g.finish();
        }
    }
}

fn median_s(mut f: impl FnMut()) -> f64 {
    let mut v: Vec<f64> = (0..15)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64()
        })
        .collect();
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn compare_with_python() {
    let (mcap, csv) = files();
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("benches/python_reference.py");
    let rust_mcap = median_s(|| {
        read_mcap(&mcap, &McapReadOptions::default()).unwrap();
    });
    let rust_csv = median_s(|| {
        read_csv(&csv, &SignalChain::paper()).unwrap();
    });
    let mb = |p: &Path| std::fs::metadata(p).unwrap().len() as f64 / 1e6;
    println!("\n== flexarm-ingest vs Python (same files, same run)");
    println!(
        "rust  mcap: {:.2} ms  ({:.1} MB/s, {:.2} M rows/s; {} messages)",
        rust_mcap * 1e3,
        mb(&mcap) / rust_mcap,
        N as f64 / rust_mcap / 1e6,
        4 * N
    );
    println!(
        "rust  csv : {:.2} ms  ({:.1} MB/s, {:.2} M rows/s)",
        rust_csv * 1e3,
        mb(&csv) / rust_csv,
        N as f64 / rust_csv / 1e6
    );
    let out = std::process::Command::new("python3")
        .arg(&script)
        .arg(&mcap)
        .arg(&csv)
        .output();
    match out {
        Ok(o) if o.status.success() => {
            let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
            let (py_mcap, py_csv) = (v["mcap_s"].as_f64().unwrap(), v["csv_s"].as_f64().unwrap());
            println!(
                "python mcap-ros2-support: {:.1} ms  -> rust is {:.1}x faster (target >= 20x)",
                py_mcap * 1e3,
                py_mcap / rust_mcap
            );
            println!(
                "python pyarrow.csv      : {:.2} ms  -> rust is {:.2}x (target >= 1x)",
                py_csv * 1e3,
                py_csv / rust_csv
            );
        }
        Ok(o) => println!(
            "python reference failed: {}",
            String::from_utf8_lossy(&o.stderr)
        ),
        Err(e) => println!("python3 not runnable ({e}); see benches/python_reference.py"),
    }
}

criterion_group!(benches, bench);

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
    compare_with_python();
}
