//! Process-boundary tests of `flexarm spectrum` (cli.md): the JSON contract, resonances of
//! synthetic second-order systems whose poles are drawn at random per seed (open loop with
//! H1, closed loop with the instrumental-variable estimate), the real Krauss swept-sine logs,
//! the figure and CSV outputs, and bad input.

mod common;
use common::{json, ok, run, tmpdir};

use flexarm_identify::rng::SplitMix64;
use std::f64::consts::TAU;
use std::path::{Path, PathBuf};

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// A second-order discrete system with poles `z = exp(s T)`, `s = −ζω ± jω√(1−ζ²)`:
/// `y[k] = 2ρ cos(ω_d T) y[k−1] − ρ² y[k−2] + b u[k−1]`, `ρ = exp(−ζωT)`, `b` making the DC
/// gain 1. Its continuous-time equivalent has natural frequency `ω` and damping `ζ` exactly:
/// that is the truth the estimate is held to.
struct Resonator {
    a1: f64,
    a2: f64,
    b: f64,
}

impl Resonator {
    fn new(fn_hz: f64, zeta: f64, dt: f64) -> Self {
        let w = TAU * fn_hz;
        let rho = (-zeta * w * dt).exp();
        let a1 = 2.0 * rho * (w * (1.0 - zeta * zeta).sqrt() * dt).cos();
        let a2 = -rho * rho;
        Self {
            a1,
            a2,
            b: 1.0 - a1 - a2,
        }
    }

    fn step(&self, y1: f64, y2: f64, u1: f64) -> f64 {
        self.a1 * y1 + self.a2 * y2 + self.b * u1
    }

    /// `|H(e^{jωT})| = |b z⁻¹ / (1 − a₁ z⁻¹ − a₂ z⁻²)|`.
    fn gain_at(&self, f_hz: f64, dt: f64) -> f64 {
        let w = TAU * f_hz * dt;
        let re = 1.0 - self.a1 * w.cos() - self.a2 * (2.0 * w).cos();
        let im = self.a1 * w.sin() + self.a2 * (2.0 * w).sin();
        self.b / re.hypot(im)
    }
}

/// Writes a run in the CSV form of run-format.md.
fn write_run(path: &Path, meta: &[(&str, &str)], cols: &[(&str, &[f64])]) {
    let mut text = String::new();
    for (k, v) in meta {
        text.push_str(&format!("# {k}: {v}\n"));
    }
    let names: Vec<&str> = cols.iter().map(|c| c.0).collect();
    text.push_str(&names.join(","));
    text.push('\n');
    for i in 0..cols[0].1.len() {
        let row: Vec<String> = cols.iter().map(|c| format!("{:e}", c.1[i])).collect();
        text.push_str(&row.join(","));
        text.push('\n');
    }
    std::fs::write(path, text).unwrap();
}

const FS_HZ: f64 = 1000.0;

/// An open-loop run: white torque through the resonator, measured with white noise.
fn open_loop_run(path: &Path, seed: u64, n: usize) -> (f64, f64) {
    let mut rng = SplitMix64::new(seed);
    // Half-power bandwidth 2ζf ≥ 1.2 Hz spans ≥ 5 bins of 0.244 Hz at the segment length used
    // below, where Hann leakage no longer biases ζ (identify's Limitations).
    let fn_hz = rng.range(20.0, 80.0);
    let zeta = rng.range(0.03, 0.1);
    let sys = Resonator::new(fn_hz, zeta, 1.0 / FS_HZ);
    let u = rng.normal_vec(n, 1.0);
    let mut y = vec![0.0; n];
    for k in 2..n {
        y[k] = sys.step(y[k - 1], y[k - 2], u[k - 1]);
    }
    let noise = 0.05 * (y.iter().map(|v| v * v).sum::<f64>() / n as f64).sqrt();
    let theta: Vec<f64> = y.iter().map(|v| v + noise * rng.normal()).collect();
    let t: Vec<f64> = (0..n).map(|k| k as f64 / FS_HZ).collect();
    let twice: Vec<f64> = theta.iter().map(|v| 2.0 * v).collect();
    write_run(
        path,
        &[
            ("run_id", "synthetic"),
            ("rig", "synthetic"),
            ("experiment", "free_random"),
            ("controller", "open_loop"),
        ],
        &[
            ("t", &t),
            ("tau_cmd", &u),
            ("theta", &theta),
            ("tip_sensor_v", &twice),
        ],
    );
    (fn_hz, zeta)
}

#[test]
fn contract_json_shape() {
    let dir = tmpdir("shape");
    let run = dir.join("run.csv");
    open_loop_run(&run, 1, 20_000);
    let v = json(&[
        "spectrum",
        s(&run),
        "--input",
        "tau_cmd",
        "--output",
        "theta",
        "--json",
    ]);
    let res = v["resonances"].as_array().expect("resonances is a list");
    assert!(!res.is_empty());
    for r in res {
        assert!(r["hz"].is_f64(), "{r}");
        assert!(r["coherence"].is_f64(), "{r}");
        // a number where resolved, null (with damping_method "unresolved") where not
        assert!(
            r["zeta"].is_f64() || (r["zeta"].is_null() && r["damping_method"] == "unresolved"),
            "{r}"
        );
    }
    assert!((v["fs_hz"].as_f64().unwrap() - FS_HZ).abs() < 1e-6);
    assert_eq!(v["estimator"], "h1");
    assert_eq!(v["input"], "tau_cmd");
    assert_eq!(v["runs"].as_array().unwrap().len(), 1);
    // default segment length: the largest power of two giving >= 8 segments of 20 000 samples
    assert_eq!(v["segment_len"], 4096);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn finds_the_resonance_of_random_second_order_systems() {
    let dir = tmpdir("sdof");
    for seed in 0..5u64 {
        let run = dir.join(format!("run{seed}.csv"));
        let (fn_hz, zeta) = open_loop_run(&run, 1000 + seed, 60_000);
        let v = json(&[
            "spectrum",
            s(&run),
            "--input",
            "tau_cmd",
            "--output",
            "theta",
            "--segment-len",
            "4096",
            "--json",
        ]);
        let res = v["resonances"].as_array().unwrap();
        assert_eq!(res.len(), 1, "seed {seed}: f {fn_hz} ζ {zeta}: {res:?}");
        let (hz, z, coh) = (
            res[0]["hz"].as_f64().unwrap(),
            res[0]["zeta"].as_f64().unwrap(),
            res[0]["coherence"].as_f64().unwrap(),
        );
        eprintln!(
            "seed {seed}: f {hz:.4} vs {fn_hz:.4} Hz ({:+.4} %), zeta {z:.4} vs {zeta:.4} ({:+.1} %), coherence {coh:.4}",
            100.0 * (hz / fn_hz - 1.0),
            100.0 * (z / zeta - 1.0)
        );
        // 28 segments of 0.244 Hz bins: the local SDOF fit puts the frequency well inside a
        // bin (0.2 % is under a fifth of a bin at the lowest drawn mode) and the damping
        // within its random error (about 1/sqrt(28 × bandwidth bins) ≈ 4 % at the narrowest)
        // plus the window's leakage bias (small at ≥ 5 bins per half-power bandwidth).
        assert!(
            (hz / fn_hz - 1.0).abs() < 0.002,
            "seed {seed}: {hz} Hz vs {fn_hz} Hz"
        );
        assert!(
            (z / zeta - 1.0).abs() < 0.1,
            "seed {seed}: zeta {z} vs {zeta}"
        );
        // 5 % output noise: the coherence at the peak is close to 1
        assert!(coh > 0.95, "seed {seed}: coherence {coh}");
        // an extra (non-canonical) column works the same, scaled output, same mode
        let v2 = json(&[
            "spectrum",
            s(&run),
            "--input",
            "tau_cmd",
            "--output",
            "tip_sensor_v",
            "--segment-len",
            "4096",
            "--json",
        ]);
        let hz2 = v2["resonances"][0]["hz"].as_f64().unwrap();
        assert!((hz2 - hz).abs() < 1e-9 * hz, "{hz2} vs {hz}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// A closed loop `u = r − C·y_meas` around the resonator, with strong measurement noise on
/// `y_meas`: the noise feeds back into `u`, so H1 = S_uy/S_uu is pulled toward `−1/C` where
/// the noise dominates, while the reference `r` is uncorrelated with the noise and
/// `S_ry/S_ru` stays consistent (Ljung §13.5). `C = −0.5` keeps the loop stable for every
/// drawn mode (characteristic polynomial `s² + 2ζωs + ω²(1 + C)`, and a loop gain below 1
/// wherever the sample delay adds phase), where a negative-feedback gain of that size would
/// lose its thin phase margin to the delay.
#[test]
fn closed_loop_reference_gives_the_instrumental_variable_estimate() {
    let dir = tmpdir("iv");
    for seed in 0..3u64 {
        let mut rng = SplitMix64::new(2000 + seed);
        let fn_hz = rng.range(20.0, 80.0);
        let zeta = rng.range(0.03, 0.1);
        let sys = Resonator::new(fn_hz, zeta, 1.0 / FS_HZ);
        let n = 120_000;
        let c_fb = -0.5;
        let r = rng.normal_vec(n, 1.0);
        let noise = rng.normal_vec(n, 2.0);
        let (mut y, mut u, mut ym) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        for k in 0..n {
            if k >= 2 {
                y[k] = sys.step(y[k - 1], y[k - 2], u[k - 1]);
            }
            ym[k] = y[k] + noise[k];
            u[k] = r[k] - c_fb * ym[k];
        }
        let t: Vec<f64> = (0..n).map(|k| k as f64 / FS_HZ).collect();
        let run = dir.join(format!("loop{seed}.csv"));
        write_run(
            &run,
            &[("experiment", "closed_loop")],
            &[("t", &t), ("tau_cmd", &u), ("theta", &ym), ("tau_ref", &r)],
        );
        let args = [
            "spectrum",
            s(&run),
            "--input",
            "tau_cmd",
            "--output",
            "theta",
            "--segment-len",
            "4096",
            "--min-coherence",
            "0.3",
            "--json",
        ];
        let mut with_ref = args.to_vec();
        with_ref.extend(["--reference", "tau_ref"]);
        let iv = json(&with_ref);
        assert_eq!(iv["estimator"], "instrumental_variable");
        assert_eq!(iv["reference"], "tau_ref");
        let res = iv["resonances"].as_array().unwrap();
        let best = res
            .iter()
            .map(|m| m["hz"].as_f64().unwrap())
            .min_by(|a, b| (a - fn_hz).abs().total_cmp(&(b - fn_hz).abs()))
            .unwrap_or(f64::NAN);
        assert!(
            (best / fn_hz - 1.0).abs() < 0.01,
            "seed {seed}: IV {best} Hz vs {fn_hz} Hz ({res:?})"
        );
        // H1 on the same data: the peak gain is biased low (toward |−1/C| = 2 where noise
        // dominates, from a true resonant gain near 1/(2ζ) ≥ 5 here) — the reason for
        // --reference. (No resonance found by H1 at all counts as a peak of 0.)
        let h1 = json(&args);
        assert_eq!(h1["estimator"], "h1");
        let peak = |v: &serde_json::Value| {
            v["resonances"]
                .as_array()
                .unwrap()
                .iter()
                .filter(|m| (m["hz"].as_f64().unwrap() / fn_hz - 1.0).abs() < 0.05)
                .map(|m| m["peak_value"].as_f64().unwrap())
                .fold(0.0, f64::max)
        };
        let (p_iv, p_h1) = (peak(&iv), peak(&h1));
        eprintln!("seed {seed}: IV {best:.3} Hz vs {fn_hz:.3} (zeta {zeta:.3}), peak |H| IV {p_iv:.3}, H1 {p_h1:.3}");
        // truth: the exact discrete response, largest over the estimate's bins
        let truth = (1..2048)
            .map(|k| sys.gain_at(k as f64 * FS_HZ / 4096.0, 1.0 / FS_HZ))
            .fold(0.0, f64::max);
        assert!(
            (p_iv / truth - 1.0).abs() < 0.25,
            "seed {seed}: IV peak {p_iv} vs {truth}"
        );
        assert!(p_h1 < 0.8 * p_iv, "seed {seed}: H1 peak {p_h1}, IV {p_iv}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

fn realdata() -> Option<(PathBuf, PathBuf)> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let data = root.join("../shared/realdata/krauss-slfr");
    let profile = root.join("ingest/profiles/krauss-slfr.toml");
    if data.is_dir() {
        Some((data, profile))
    } else {
        eprintln!(
            "SKIPPED: {} is absent (the real-data test needs the shared data folder)",
            data.display()
        );
        None
    }
}

/// The ten Krauss swept sines (0–10 Hz, 4 s at 500 Hz each), averaged as one ensemble:
/// the accelerometer shows the arm's first flexible mode between 1 and 10 Hz.
///
/// Coherence threshold 0.9: each run is one 2000-sample segment, so the ensemble has 10
/// independent averages; with no linear relation the coherence estimate exceeds
/// `1 − 0.05^(1/9) = 0.28` with probability 5 % only (Carter, Knapp & Nuttall 1973), and at
/// γ² = 0.9 the random error of |H| is `sqrt(1 − γ²) / (γ sqrt(2·10)) ≈ 7 %` (Bendat &
/// Piersol, Table 9.6): a peak above it is a measured resonance, not a noise ripple.
#[test]
fn krauss_swept_sines_show_the_first_flexible_mode() {
    let Some((data, profile)) = realdata() else {
        return;
    };
    let mut files: Vec<String> = (1..=10)
        .map(|i| s(&data.join(format!("swept{i}-0-10hz.txt"))).to_string())
        .collect();
    files.sort();
    let mut args: Vec<&str> = vec!["spectrum"];
    args.extend(files.iter().map(String::as_str));
    args.extend([
        "--profile",
        s(&profile),
        "--input",
        "tau_cmd",
        "--output",
        "tip_accel_counts",
        "--reference",
        "command_requested_counts",
        "--segment-len",
        "2000",
        "--min-hz",
        "1.5",
        "--max-hz",
        "25",
        "--json",
    ]);
    let v = json(&args);
    assert!((v["fs_hz"].as_f64().unwrap() - 500.0).abs() < 1e-6);
    assert_eq!(v["segments"], 10);
    assert_eq!(v["estimator"], "instrumental_variable");
    let modes: Vec<&serde_json::Value> = v["resonances"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|m| (1.0..=10.0).contains(&m["hz"].as_f64().unwrap()))
        .collect();
    assert!(!modes.is_empty(), "no mode in 1–10 Hz: {v}");
    let first = modes[0];
    assert!(first["coherence"].as_f64().unwrap() > 0.9, "{first}");
    let zeta = first["zeta"].as_f64().expect("damping resolved");
    assert!(zeta > 0.0 && zeta < 0.5, "{first}");
}

#[test]
fn writes_the_figure_and_the_frf_csv_whole() {
    let dir = tmpdir("outputs");
    let log = dir.join("run.csv");
    open_loop_run(&log, 3, 20_000);
    let (fig, csv) = (dir.join("frf.svg"), dir.join("frf.csv"));
    for axis in ["log", "linear"] {
        let out = run(&[
            "spectrum",
            s(&log),
            "--input",
            "tau_cmd",
            "--output",
            "theta",
            "--svg",
            s(&fig),
            "--csv",
            s(&csv),
            "--freq-axis",
            axis,
        ]);
        ok(&out);
        let table = String::from_utf8(out.stdout).unwrap();
        assert!(table.contains("f [Hz]") && table.contains("H1"), "{table}");
        let svg = std::fs::read_to_string(&fig).unwrap();
        assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
        assert_eq!(svg.matches("<clipPath").count(), 3, "three panels");
        assert!(svg.contains("<polyline") && svg.contains(" Hz, ζ "));
    }
    let text = std::fs::read_to_string(&csv).unwrap();
    let rows: Vec<&str> = text.lines().filter(|l| !l.starts_with('#')).collect();
    assert_eq!(
        rows[0],
        "freq_hz,re,im,magnitude,magnitude_db,phase_deg,coherence"
    );
    assert_eq!(rows.len(), 1 + 4096 / 2 + 1);
    let last: Vec<f64> = rows[rows.len() - 1]
        .split(',')
        .map(|x| x.parse().unwrap())
        .collect();
    assert!((last[0] - FS_HZ / 2.0).abs() < 1e-9);
    assert!((last[3] - last[1].hypot(last[2])).abs() <= 1e-12 * last[3].max(1e-300));
    let leftovers: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().starts_with('.'))
        .collect();
    assert!(leftovers.is_empty(), "temporary files left: {leftovers:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The same run as flexarm CSV, Parquet and Arrow IPC (written by `flexarm ingest`) gives the
/// same estimate: the command reads whatever the ingest crate reads.
#[test]
fn reads_every_run_table_form_alike() {
    let dir = tmpdir("forms");
    let csv = dir.join("run.csv");
    open_loop_run(&csv, 9, 20_000);
    let mut results = Vec::new();
    for ext in ["csv", "parquet", "arrow"] {
        let path = dir.join(format!("run.{ext}"));
        if ext != "csv" {
            let out = run(&["ingest", s(&csv), "--out", s(&path)]);
            ok(&out);
        }
        let v = json(&[
            "spectrum",
            s(&path),
            "--input",
            "tau_cmd",
            "--output",
            "theta",
            "--json",
        ]);
        results.push(v["resonances"].clone());
    }
    assert!(!results[0].as_array().unwrap().is_empty());
    assert_eq!(results[0], results[1], "CSV vs Parquet");
    assert_eq!(results[0], results[2], "CSV vs Arrow IPC");
    let _ = std::fs::remove_dir_all(&dir);
}

fn assert_refused(args: &[&str], needles: &[&str]) {
    let out = run(args);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{args:?} succeeded");
    assert_ne!(out.status.code(), Some(101), "panicked: {err}");
    assert!(!err.contains("panicked"), "{err}");
    for n in needles {
        assert!(err.contains(n), "{args:?}: `{n}` not in: {err}");
    }
    assert!(out.stdout.is_empty(), "nothing on stdout on error");
}

/// `spectrum FILES --input tau_cmd --output theta EXTRA` is refused, naming every needle.
fn refused_tau_to_theta(files: &[&str], extra: &[&str], needles: &[&str]) {
    let mut args = vec!["spectrum"];
    args.extend_from_slice(files);
    args.extend_from_slice(&["--input", "tau_cmd", "--output", "theta"]);
    args.extend_from_slice(extra);
    assert_refused(&args, needles);
}

/// A run CSV of `n` samples at `dt` seconds with `tau_cmd` and `theta` columns.
fn write_tau_theta(path: &Path, n: usize, dt: impl Fn(usize) -> f64, tau: &[f64], theta: &[f64]) {
    let t: Vec<f64> = (0..n).map(dt).collect();
    write_run(path, &[], &[("t", &t), ("tau_cmd", tau), ("theta", theta)]);
}

#[test]
fn bad_input_is_refused_with_file_and_column_named() {
    let dir = tmpdir("bad");
    let good = dir.join("good.csv");
    open_loop_run(&good, 5, 4000);
    let g = s(&good);
    // unknown column, for each flag
    assert_refused(
        &[
            "spectrum", g, "--input", "tau_cmd", "--output", "forse", "--json",
        ],
        &["good.csv", "`forse`", "--output", "theta"],
    );
    assert_refused(
        &["spectrum", g, "--input", "torque", "--output", "theta"],
        &["good.csv", "`torque`", "--input"],
    );
    refused_tau_to_theta(
        &[g],
        &["--reference", "r"],
        &["good.csv", "`r`", "--reference"],
    );
    // too few samples
    let short = dir.join("short.csv");
    let x: Vec<f64> = (0..20).map(|k| (k as f64).sin()).collect();
    write_tau_theta(&short, 20, |k| k as f64 * 1e-3, &x, &x);
    refused_tau_to_theta(
        &[s(&short)],
        &[],
        &["short.csv", "too few samples", "`tau_cmd`", "20"],
    );
    refused_tau_to_theta(
        &[g],
        &["--segment-len", "8192"],
        &["good.csv", "too few samples", "4000"],
    );
    // non-uniform sampling: a dropped sample at row 500
    let gap = dir.join("gap.csv");
    let x: Vec<f64> = (0..2000).map(|k| (0.3 * k as f64).sin()).collect();
    let skip_500 = |k: usize| (if k >= 500 { k + 1 } else { k }) as f64 * 1e-3;
    write_tau_theta(&gap, 2000, skip_500, &x, &x);
    refused_tau_to_theta(
        &[s(&gap)],
        &[],
        &["gap.csv", "non-uniform sampling", "t[500]"],
    );
    // runs at different rates cannot be averaged
    let slow = dir.join("slow.csv");
    let x: Vec<f64> = (0..4000).map(|k| (0.3 * k as f64).sin()).collect();
    write_tau_theta(&slow, 4000, |k| k as f64 * 2e-3, &x, &x);
    refused_tau_to_theta(&[g, s(&slow)], &[], &["slow.csv", "500 Hz", "1000 Hz"]);
    // a constant input carries no information
    let flat = dir.join("flat.csv");
    write_tau_theta(&flat, 2000, |k| k as f64 * 1e-3, &[0.5; 2000], &x[..2000]);
    refused_tau_to_theta(&[s(&flat)], &[], &["flat.csv", "`tau_cmd`", "constant"]);
    // missing file, and a figure that cannot be written leaves nothing behind
    refused_tau_to_theta(&[s(&dir.join("nope.csv"))], &[], &["nope.csv"]);
    let fig = dir.join("no-such-dir").join("f.svg");
    refused_tau_to_theta(&[g], &["--svg", s(&fig)], &["f.svg"]);
    assert!(!fig.exists());
    let _ = std::fs::remove_dir_all(&dir);
}
