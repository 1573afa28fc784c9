//! Process-boundary tests of spectra and inspection of any columns (issue 32, item 3): a run
//! logged as torque → acceleration only (no angle, force or strain) gives its resonance through
//! `flexarm spectrum` in CSV, Parquet and MCAP form, `flexarm inspect` lists its columns, and
//! `identify`, `diagnose` and `pipeline`, which fit the arm model, still refuse it with the run
//! format's required-signal error naming the file.

mod common;
use common::{json, run, tmpdir};

use flexarm_identify::rng::SplitMix64;
use flexarm_ingest::{write_parquet, write_table_mcap, McapWriteOptions, Metadata, RunTable};
use std::f64::consts::TAU;
use std::path::Path;

const FS_HZ: f64 = 1000.0;
const FN_HZ: f64 = 17.5;
const ZETA: f64 = 0.02;

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// `ẍ + 2ζω ẋ + ω² x = u` (unit mass) under a zero-order hold, discretized exactly: with
/// `A = [[0, 1], [−ω², −2ζω]]`, `A_d = e^{AT} = e^{−σT} [cos(ω_d T) I + sin(ω_d T)/ω_d (A + σI)]`
/// (`σ = ζω`, `ω_d = ω√(1−ζ²)`) and `B_d = A⁻¹ (A_d − I) B`. The sampled velocity and
/// acceleration `ẍ = u − ω² x − 2ζω ẋ` are then exact for a held input: the continuous
/// oscillator's `ω` and `ζ` are the truth the estimate is held to.
struct Oscillator {
    ad: [[f64; 2]; 2],
    bd: [f64; 2],
    w2: f64,
    two_zw: f64,
}

impl Oscillator {
    fn new(fn_hz: f64, zeta: f64, dt: f64) -> Self {
        let w = TAU * fn_hz;
        let sigma = zeta * w;
        let wd = w * (1.0 - zeta * zeta).sqrt();
        let (e, c, sn) = ((-sigma * dt).exp(), (wd * dt).cos(), (wd * dt).sin() / wd);
        let (w2, two_zw) = (w * w, 2.0 * sigma);
        // A + σI = [[σ, 1], [−ω², −σ]]
        let ad = [
            [e * (c + sn * sigma), e * sn],
            [-e * sn * w2, e * (c - sn * sigma)],
        ];
        // A⁻¹ = [[−2ζω, −1], [ω², 0]] / ω², (A_d − I) B = (ad01, ad11 − 1)
        let bd = [(-two_zw * ad[0][1] - (ad[1][1] - 1.0)) / w2, ad[0][1]];
        Self { ad, bd, w2, two_zw }
    }

    /// Sampled velocity and acceleration for the held input `u`.
    fn simulate(&self, u: &[f64]) -> (Vec<f64>, Vec<f64>) {
        let mut x = [0.0f64; 2];
        let mut vel = Vec::with_capacity(u.len());
        let mut acc = Vec::with_capacity(u.len());
        for &uk in u {
            vel.push(x[1]);
            acc.push(uk - self.w2 * x[0] - self.two_zw * x[1]);
            x = [
                self.ad[0][0] * x[0] + self.ad[0][1] * x[1] + self.bd[0] * uk,
                self.ad[1][0] * x[0] + self.ad[1][1] * x[1] + self.bd[1] * uk,
            ];
        }
        (vel, acc)
    }
}

/// 120 s at 1 kHz of white torque, the oscillator's velocity and its acceleration, each
/// measured with 2 % white noise.
fn simulated() -> (Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>) {
    let n = 120_000;
    let mut rng = SplitMix64::new(32);
    let u = rng.normal_vec(n, 1.0);
    let (vel, acc) = Oscillator::new(FN_HZ, ZETA, 1.0 / FS_HZ).simulate(&u);
    let rms = |x: &[f64]| (x.iter().map(|v| v * v).sum::<f64>() / x.len() as f64).sqrt();
    let (nv, na) = (0.02 * rms(&vel), 0.02 * rms(&acc));
    let vel = vel.iter().map(|v| v + nv * rng.normal()).collect();
    let acc = acc.iter().map(|a| a + na * rng.normal()).collect();
    let t = (0..n).map(|k| k as f64 / FS_HZ).collect();
    (t, u, vel, acc)
}

/// `t, tau_cmd, accel` as flexarm CSV: the two-column torque → acceleration log.
fn write_accel_csv(path: &Path, t: &[f64], u: &[f64], acc: &[f64]) {
    let mut text = String::from("# run_id: accel\n# experiment: free_random\nt,tau_cmd,accel\n");
    for k in 0..t.len() {
        text.push_str(&format!("{:e},{:e},{:e}\n", t[k], u[k], acc[k]));
    }
    std::fs::write(path, text).unwrap();
}

/// The most prominent resonance of `flexarm spectrum FILE --input IN --output OUT`.
fn main_resonance(file: &Path, input: &str, output: &str) -> (f64, f64) {
    let v = json(&[
        "spectrum",
        s(file),
        "--input",
        input,
        "--output",
        output,
        "--segment-len",
        "8192",
        "--min-hz",
        "2",
        "--max-hz",
        "200",
        "--json",
    ]);
    let res = v["resonances"].as_array().expect("resonances");
    let top = res
        .iter()
        .max_by(|a, b| {
            let p = |r: &serde_json::Value| r["prominence_db"].as_f64().unwrap();
            p(a).total_cmp(&p(b))
        })
        .unwrap_or_else(|| panic!("{}: no resonance in {v}", file.display()));
    let (hz, zeta) = (top["hz"].as_f64().unwrap(), top["zeta"].as_f64().unwrap());
    eprintln!(
        "{} {input} -> {output}: {hz:.4} Hz ({:+.3} %), zeta {zeta:.4} ({:+.1} %), {} found",
        file.display(),
        100.0 * (hz / FN_HZ - 1.0),
        100.0 * (zeta / ZETA - 1.0),
        res.len()
    );
    (hz, zeta)
}

/// Resolution 0.122 Hz with 28 half-overlapped segments: the frequency well inside 1 %
/// (0.175 Hz), the damping within its random error (≈ 1/√(28 × 5.7 bandwidth bins) ≈ 8 %)
/// plus the window's leakage bias at 5.7 bins per half-power band.
fn assert_mode(hz: f64, zeta: f64, what: &str) {
    assert!(
        (hz / FN_HZ - 1.0).abs() < 0.01,
        "{what}: {hz} Hz vs {FN_HZ} Hz"
    );
    assert!(
        (zeta / ZETA - 1.0).abs() < 0.3,
        "{what}: zeta {zeta} vs {ZETA}"
    );
}

#[test]
fn torque_to_acceleration_runs_give_their_resonance_in_every_form() {
    let dir = tmpdir("anycols");
    let (t, u, vel, acc) = simulated();
    let csv = dir.join("accel.csv");
    write_accel_csv(&csv, &t, &u, &acc);
    let (hz, zeta) = main_resonance(&csv, "tau_cmd", "accel");
    assert_mode(hz, zeta, "CSV");

    // the same columns as a Parquet run table: the same estimate
    let table = RunTable::new(
        t.clone(),
        vec![("tau_cmd".into(), u.clone()), ("accel".into(), acc.clone())],
        Metadata::new(),
        Path::new("accel"),
    )
    .unwrap();
    let parquet = dir.join("accel.parquet");
    write_parquet(&table, &parquet).unwrap();
    assert_eq!(main_resonance(&parquet, "tau_cmd", "accel"), (hz, zeta));

    // MCAP carries canonical roles only: torque → joint velocity, no angle, force or strain
    let table = RunTable::new(
        t,
        vec![("tau_cmd".into(), u), ("theta_dot".into(), vel)],
        Metadata::new(),
        Path::new("rate"),
    )
    .unwrap();
    let mcap = dir.join("rate.mcap");
    write_table_mcap(
        &table,
        &mcap,
        1_700_000_000_000_000_000,
        &McapWriteOptions::default(),
    )
    .unwrap();
    let (hz, zeta) = main_resonance(&mcap, "tau_cmd", "theta_dot");
    assert_mode(hz, zeta, "MCAP velocity");
    let _ = std::fs::remove_dir_all(&dir);
}

fn two_column_csv(dir: &Path) -> std::path::PathBuf {
    let csv = dir.join("two.csv");
    let t: Vec<f64> = (0..200).map(|k| k as f64 / FS_HZ).collect();
    let u: Vec<f64> = (0..200).map(|k| (0.3 * k as f64).sin()).collect();
    let (_, acc) = Oscillator::new(FN_HZ, ZETA, 1.0 / FS_HZ).simulate(&u);
    write_accel_csv(&csv, &t, &u, &acc);
    csv
}

#[test]
fn inspect_lists_the_columns_of_a_two_column_run() {
    let dir = tmpdir("anycols-inspect");
    let csv = two_column_csv(&dir);
    let v = json(&["inspect", s(&csv), "--json"]);
    let items = v["items"].as_array().unwrap();
    let names: Vec<&str> = items.iter().map(|i| i["name"].as_str().unwrap()).collect();
    assert_eq!(names, ["t", "tau_cmd", "accel"]);
    assert_eq!(items[1]["role"], "tau_cmd");
    assert!(items[2]["role"].is_null(), "{}", items[2]);
    assert!(items.iter().all(|i| i["count"] == 200), "{items:?}");
    assert_eq!(v["metadata"]["run_id"], "accel");
    let text = run(&["inspect", s(&csv)]);
    common::ok(&text);
    let text = String::from_utf8_lossy(&text.stdout);
    assert!(text.contains("accel"), "{text}");
    // a Parquet run table of the same columns (not one `flexarm ingest` would write)
    let t: Vec<f64> = (0..200).map(|k| k as f64 / FS_HZ).collect();
    let cols = vec![
        ("tau_cmd".to_string(), t.iter().map(|x| x.sin()).collect()),
        ("accel".to_string(), t.iter().map(|x| x.cos()).collect()),
    ];
    let table = RunTable::new(t, cols, Metadata::new(), Path::new("two")).unwrap();
    let parquet = dir.join("two.parquet");
    write_parquet(&table, &parquet).unwrap();
    let v = json(&["inspect", s(&parquet), "--json"]);
    assert_eq!(v["format"], "parquet");
    let names: Vec<&str> = v["items"]
        .as_array()
        .unwrap()
        .iter()
        .map(|i| i["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["t", "tau_cmd", "accel"]);
    let _ = std::fs::remove_dir_all(&dir);
}

/// What fits the arm model refuses the run with ingest's required-signal error, naming the
/// file and what is missing, and writes nothing.
#[test]
fn model_fitting_commands_refuse_a_run_without_the_model_signals() {
    let dir = tmpdir("anycols-fit");
    let csv = two_column_csv(&dir);
    let params = dir.join("params.json");
    for cmd in ["identify", "diagnose"] {
        let out = run(&[
            cmd,
            s(&csv),
            "--rig",
            "paper",
            "--params-out",
            s(&params),
            "--json",
        ]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{cmd} accepted the file");
        assert_ne!(out.status.code(), Some(101), "{cmd} panicked: {err}");
        for needle in [
            s(&csv),
            "missing required signal",
            "theta, force or strain",
            "t, tau_cmd, accel",
        ] {
            assert!(err.contains(needle), "{cmd}: `{needle}` not in: {err}");
        }
        assert!(out.stdout.is_empty(), "{cmd}: nothing on stdout on error");
        assert!(!params.exists(), "{cmd} wrote {}", params.display());
    }
    // the pipeline fails the campaign at its ingest stage with the same error
    let camp = dir.join("data").join("c1");
    std::fs::create_dir_all(&camp).unwrap();
    std::fs::rename(&csv, camp.join("two.csv")).unwrap();
    let cfg = dir.join("pipe.toml");
    std::fs::write(&cfg, "out = \"results\"\ncampaigns = [\"data/c*\"]\n").unwrap();
    let out = run(&["pipeline", s(&cfg), "--quiet"]);
    assert!(!out.status.success(), "the pipeline accepted the campaign");
    assert_ne!(out.status.code(), Some(101), "pipeline panicked");
    let summary = common::json_file(&dir.join("results").join("summary.json"));
    let row = &summary.as_array().unwrap()[0];
    assert_eq!(row["status"], "failed", "{row}");
    assert_eq!(row["failed_stage"], "ingest", "{row}");
    let e = row["error"].as_str().unwrap();
    for needle in [
        "two.csv",
        "missing required signal",
        "theta, force or strain",
    ] {
        assert!(e.contains(needle), "pipeline: `{needle}` not in: {e}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
