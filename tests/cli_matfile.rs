//! MATLAB MAT-files through the binary: `inspect` lists the variables, `spectrum` finds the
//! resonance of a synthetic second-order system saved as a MAT-file (by canonical names, and
//! as a matrix mapped by a source profile), `ingest` writes its run table, and the refusals
//! (truncated file, v7.3/HDF5, a profile naming a missing variable) exit non-zero naming the
//! file. The files are made by the ingest tests' level-5 writer.

mod common;
#[path = "../ingest/tests/common/mat5.rs"]
mod mat5;

use common::{json, run, tmpdir};
use flexarm_identify::rng::SplitMix64;
use mat5::{zlib_stored, Mat5};
use std::f64::consts::TAU;
use std::path::Path;

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

const FS_HZ: f64 = 1000.0;

/// White torque through `y[k] = a1 y[k-1] + a2 y[k-2] + b u[k-1]`, the discrete resonator
/// with poles `exp(sT)` of natural frequency `fn_hz` and damping `zeta`: the truth.
fn resonator_run(seed: u64, n: usize) -> (f64, Vec<f64>, Vec<f64>) {
    let mut rng = SplitMix64::new(seed);
    let fn_hz = rng.range(25.0, 70.0);
    let zeta = 0.05;
    let w = TAU * fn_hz;
    let dt = 1.0 / FS_HZ;
    let rho = (-zeta * w * dt).exp();
    let a1 = 2.0 * rho * (w * (1.0 - zeta * zeta).sqrt() * dt).cos();
    let a2 = -rho * rho;
    let b = 1.0 - a1 - a2;
    let u = rng.normal_vec(n, 1.0);
    let mut y = vec![0.0; n];
    for k in 2..n {
        y[k] = a1 * y[k - 1] + a2 * y[k - 2] + b * u[k - 1];
    }
    (fn_hz, u, y)
}

fn assert_near_resonance(v: &serde_json::Value, fn_hz: f64) {
    let found: Vec<f64> = v["resonances"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|r| r["hz"].as_f64())
        .collect();
    assert!(
        found.iter().any(|f| (f / fn_hz - 1.0).abs() < 0.02),
        "{fn_hz} Hz not among {found:?}"
    );
}

#[test]
fn inspect_and_spectrum_read_a_mat_file_by_canonical_names() {
    let dir = tmpdir("mat-canonical");
    let (fn_hz, u, y) = resonator_run(7, 16_384);
    let t: Vec<f64> = (0..u.len()).map(|k| k as f64 / FS_HZ).collect();
    let file = dir.join("sweep.mat");
    Mat5::new()
        .compressed(zlib_stored)
        .column("t", &t)
        .column("tau_cmd", &u)
        .row("theta", &y)
        .text("run_id", "sweep-1")
        .scalar("kf", 0.0)
        .structure("setup")
        .write(&file);
    let v = json(&["inspect", s(&file), "--json"]);
    assert_eq!(v["format"], "mat");
    assert_eq!(v["metadata"]["run_id"], "sweep-1");
    let items = v["items"].as_array().unwrap();
    let item = |n: &str| {
        items
            .iter()
            .find(|i| i["name"] == n)
            .unwrap_or_else(|| panic!("{n} not listed: {v}"))
    };
    assert_eq!(item("theta")["class"], "double");
    assert_eq!(item("theta")["dims"], serde_json::json!([1, 16_384]));
    assert_eq!(item("theta")["role"], "theta");
    assert_eq!(item("t")["role"], "t");
    assert_eq!(item("setup")["class"], "struct");
    assert!((item("tau_cmd")["rate_hz"].as_f64().unwrap() - FS_HZ).abs() < 1e-6);
    // the text form lists them too
    let o = run(&["inspect", s(&file)]);
    common::ok(&o);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.contains("setup") && text.contains("struct 1x1"),
        "{text}"
    );
    let v = json(&[
        "spectrum",
        s(&file),
        "--input",
        "tau_cmd",
        "--output",
        "theta",
        "--json",
    ]);
    assert!((v["fs_hz"].as_f64().unwrap() - FS_HZ).abs() < 1e-6);
    assert_near_resonance(&v, fn_hz);
    // ingest writes its canonical run table
    let out = dir.join("tables");
    let o = run(&["ingest", s(&file), "--out", s(&out), "--json"]);
    common::ok(&o);
    let table = out.join("sweep.parquet");
    let v = json(&["inspect", s(&table), "--json"]);
    let names: Vec<&str> = v["items"]
        .as_array()
        .unwrap()
        .iter()
        .map(|i| i["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["t", "tau_cmd", "theta"]);
    assert_eq!(v["metadata"]["run_id"], "sweep-1");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_profile_maps_the_columns_of_a_matrix() {
    let dir = tmpdir("mat-profile");
    let (fn_hz, u, y) = resonator_run(11, 16_384);
    // log = [u_mV, y]: one signal per column, samples down the rows; the rate in `fs`
    let mut log: Vec<f64> = u.iter().map(|x| 1000.0 * x).collect();
    log.extend(&y);
    let file = dir.join("rig.mat");
    Mat5::new()
        .scalar("fs", FS_HZ)
        .double("log", u.len(), 2, &log)
        .write(&file);
    let profile = dir.join("rig.toml");
    std::fs::write(
        &profile,
        "name = 'rig-log'\nsample_rate_variable = 'fs'\n\
         [[map]]\ncolumn = 'log_1'\nrole = 'tau_cmd'\nscale = 0.001\n\
         [[map]]\ncolumn = 'log_2'\nrole = 'theta'\n",
    )
    .unwrap();
    let v = json(&["inspect", s(&file), "--profile", s(&profile), "--json"]);
    let items = v["items"].as_array().unwrap();
    let role = |n: &str| items.iter().find(|i| i["name"] == n).unwrap()["role"].clone();
    assert_eq!(role("log_1"), "tau_cmd");
    assert_eq!(role("log_2"), "theta");
    assert_eq!(role("fs"), "sample_rate_hz");
    let v = json(&[
        "spectrum",
        s(&file),
        "--input",
        "tau_cmd",
        "--output",
        "theta",
        "--profile",
        s(&profile),
        "--json",
    ]);
    assert_near_resonance(&v, fn_hz);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Non-zero exit, and stderr names the file and each of `words`.
fn refused(args: &[&str], file: &Path, words: &[&str]) {
    let o = run(args);
    assert!(!o.status.success(), "{args:?} succeeded");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains(s(file)), "file not named: {err}");
    for w in words {
        assert!(err.contains(w), "`{w}` not in: {err}");
    }
    assert!(!err.contains("panicked"), "{err}");
    assert!(
        o.stdout.is_empty(),
        "nothing on stdout: {}",
        String::from_utf8_lossy(&o.stdout)
    );
}

#[test]
fn bad_mat_files_are_refused_naming_the_file() {
    let dir = tmpdir("mat-bad");
    let t: Vec<f64> = (0..100).map(|k| k as f64 / FS_HZ).collect();
    let good = Mat5::new()
        .column("t", &t)
        .column("tau_cmd", &t)
        .column("theta", &t);
    // truncated in its last variable
    let cut = dir.join("cut.mat");
    let b = good.bytes();
    std::fs::write(&cut, &b[..b.len() - 100]).unwrap();
    for cmd in [
        vec!["inspect", s(&cut), "--json"],
        vec![
            "spectrum",
            s(&cut),
            "--input",
            "tau_cmd",
            "--output",
            "theta",
            "--json",
        ],
    ] {
        refused(&cmd, &cut, &["truncated", "data element 3"]);
    }
    // v7.3 (HDF5)
    let h5 = dir.join("v73.mat");
    let mut m = Mat5::new();
    m.header_text =
        "MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: Mon Jan  1 2024 HDF5 schema 1.00 ."
            .into();
    m.version = 0x0200;
    let mut b = m.bytes();
    b.resize(512, 0);
    b.extend(b"\x89HDF\r\n\x1a\n");
    b.resize(4096, 0);
    std::fs::write(&h5, &b).unwrap();
    refused(&["inspect", s(&h5)], &h5, &["v7.3", "HDF5", "save -v7"]);
    refused(
        &[
            "spectrum",
            s(&h5),
            "--input",
            "tau_cmd",
            "--output",
            "theta",
            "--json",
        ],
        &h5,
        &["v7.3"],
    );
    // a profile naming a variable the file lacks
    let ok = dir.join("ok.mat");
    good.write(&ok);
    let profile = dir.join("p.toml");
    std::fs::write(
        &profile,
        "name = 'p'\ntime_column = 't'\n[[map]]\ncolumn = 'torque'\nrole = 'tau_cmd'\n",
    )
    .unwrap();
    refused(
        &[
            "spectrum",
            s(&ok),
            "--input",
            "tau_cmd",
            "--output",
            "theta",
            "--profile",
            s(&profile),
            "--json",
        ],
        &ok,
        &["torque", "tau_cmd, theta"],
    );
    let o = run(&[
        "ingest",
        s(&ok),
        "--profile",
        s(&profile),
        "--out",
        s(&dir.join("o")),
    ]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("torque"));
    let _ = std::fs::remove_dir_all(&dir);
}
