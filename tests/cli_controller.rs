//! Process-boundary tests of `flexarm controller` (docs/controllers.md): the Krauss swept-sine
//! logs (a position loop `v = C(z)(u − θ)` around the motor, saturated at ±200 counts), the
//! JSON contract, a synthetic run whose controller is drawn and then replayed from the
//! printed metadata, and bad input.

mod common;
use common::{json, run, tmpdir};

use flexarm_identify::rng::SplitMix64;
use std::path::{Path, PathBuf};

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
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

fn krauss_args(data: &Path, profile: &Path, extra: &[&str]) -> Vec<String> {
    let mut args: Vec<String> = vec!["controller".into()];
    let mut files: Vec<String> = (1..=10)
        .map(|i| s(&data.join(format!("swept{i}-0-10hz.txt"))).to_string())
        .collect();
    files.sort();
    args.extend(files);
    for a in [
        "--profile",
        s(profile),
        "--reference",
        "command_requested_counts",
        "--feedback",
        "theta",
        "--json",
    ] {
        args.push(a.to_string());
    }
    args.extend(extra.iter().map(|a| a.to_string()));
    args
}

/// The 7-tap fit of `scripts/krauss_crosscheck.py` (`b₀..b₃`, `a₁..a₃`, saturated samples
/// left out): its residual is 0.36 counts rms of a 106-count command, i.e. the loop is a
/// linear filter of `u − θ` up to the integer rounding of the logged counts (uniform
/// rounding alone is 0.29 counts rms). The default search (held-out runs) chooses a
/// first-order lag-lead law, with a residual hardly above.
#[test]
fn krauss_position_loop_is_identified() {
    let Some((data, profile)) = realdata() else {
        return;
    };
    let args = krauss_args(&data, &profile, &["--nb", "3", "--na", "3"]);
    let v = json(&args.iter().map(String::as_str).collect::<Vec<_>>());
    let res = v["residual_rms"].as_f64().unwrap();
    let cmd = v["command_rms"].as_f64().unwrap();
    assert!((0.33..0.39).contains(&res), "residual {res}");
    assert!((104.0..108.0).contains(&cmd), "command rms {cmd}");
    assert_eq!(v["orders"]["nb"], 3);
    assert_eq!(v["orders"]["na"], 3);
    assert_eq!(v["num"].as_array().unwrap().len(), 4);
    assert_eq!(v["den"].as_array().unwrap().len(), 4);
    assert_eq!(v["den"][0].as_f64(), Some(1.0));
    assert_eq!(v["stable"], true);
    // ±200 counts detected and the held samples left out (175 of the 20 000 logged).
    assert_eq!(v["output_min"].as_f64(), Some(-200.0));
    assert_eq!(v["output_max"].as_f64(), Some(200.0));
    let sat = v["samples_saturated"].as_u64().unwrap();
    let used = v["samples_used"].as_u64().unwrap();
    assert!((150..=175).contains(&sat), "saturated {sat}");
    assert!(used + sat > 19_900 && used + sat <= 20_000, "used {used}");
    assert_eq!(v["poles"].as_array().unwrap().len(), 3);
    let md = &v["metadata"];
    assert_eq!(md["controller"], "discrete");
    assert_eq!(md["controller_reference"], "command_requested_counts");
    assert_eq!(md["controller_feedback"], "theta");
    assert_eq!(md["controller_output_max"], "200");
    for key in ["controller_num", "controller_den"] {
        let n = md[key].as_str().unwrap().split_whitespace().count();
        assert_eq!(n, 4, "{key}");
    }

    // The default search: a first-order law (the pole and the zero of a lag near z = 1),
    // residual within 10 % of the 7-tap one.
    let args = krauss_args(&data, &profile, &[]);
    let v = json(&args.iter().map(String::as_str).collect::<Vec<_>>());
    assert_eq!(v["criterion"], "held_out_runs");
    let nb = v["orders"]["nb"].as_u64().unwrap();
    let na = v["orders"]["na"].as_u64().unwrap();
    assert!(nb <= 3 && (1..=3).contains(&na), "orders {nb} {na}");
    let r = v["residual_rms"].as_f64().unwrap();
    assert!(r < 1.1 * res, "default residual {r} vs 7-tap {res}");
    assert_eq!(v["stable"], true);
    assert!(!v["candidates"].as_array().unwrap().is_empty());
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

/// A drawn first-order controller around a drawn second-order plant, logged as CSV: the
/// command prints its coefficients back (per seed), and the metadata it prints is what
/// `controller = discrete` runs carry.
#[test]
fn drawn_controllers_come_back_from_csv_runs() {
    let dir = tmpdir("controller-drawn");
    for seed in 1..=4u64 {
        let mut rng = SplitMix64::new(seed * 31 + 7);
        let b0 = 0.5 + 2.0 * rng.uniform();
        let zero = 0.3 + 0.6 * rng.uniform();
        let pole = 0.1 + 0.8 * rng.uniform();
        let (num, den) = ([b0, -b0 * zero], [1.0, -pole]);
        let n = 3000;
        let mut files = Vec::new();
        for run_i in 0..2 {
            // plant: y[k] = 1.6 y[k−1] − 0.7 y[k−2] + 0.05 u[k−1]
            let r: Vec<f64> = (0..n).map(|_| rng.normal()).collect();
            let (mut y, mut u) = (vec![0.0; n], vec![0.0; n]);
            for k in 0..n {
                if k >= 2 {
                    y[k] = 1.6 * y[k - 1] - 0.7 * y[k - 2] + 0.05 * u[k - 1];
                }
                let e = |i: usize| if k >= i { r[k - i] - y[k - i] } else { 0.0 };
                let up = if k >= 1 { u[k - 1] } else { 0.0 };
                u[k] = num[0] * e(0) + num[1] * e(1) - den[1] * up;
            }
            let t: Vec<f64> = (0..n).map(|k| k as f64 * 1e-3).collect();
            let p = dir.join(format!("s{seed}-{run_i}.csv"));
            write_run(
                &p,
                &[("sample_period_s", "0.001")],
                &[("t", &t), ("tau_cmd", &u), ("theta", &y), ("setpoint", &r)],
            );
            files.push(p);
        }
        let mut args: Vec<&str> = vec!["controller"];
        args.extend(files.iter().map(|p| s(p)));
        args.extend(["--reference", "setpoint", "--feedback", "theta", "--json"]);
        let v = json(&args);
        assert_eq!(v["orders"]["nb"], 1, "seed {seed}: {v}");
        assert_eq!(v["orders"]["na"], 1, "seed {seed}: {v}");
        for (key, want) in [("num", num), ("den", den)] {
            for (i, w) in want.iter().enumerate() {
                let got = v[key][i].as_f64().unwrap();
                assert!(
                    (got - w).abs() < 1e-6,
                    "seed {seed} {key}[{i}]: {got} vs {w}"
                );
            }
        }
        assert!(v["output_min"].is_null() && v["output_max"].is_null());
        assert_eq!(v["samples_saturated"], 0);
        let poles = v["poles"].as_array().unwrap();
        assert!((poles[0][0].as_f64().unwrap() - pole).abs() < 1e-6);
        assert_eq!(v["metadata"]["controller_reference"], "setpoint");
        assert!(v["metadata"].get("controller_output_min").is_none());
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_input_is_an_error_naming_the_file_and_column() {
    let dir = tmpdir("controller-bad");
    let p = dir.join("r.csv");
    let t: Vec<f64> = (0..100).map(|k| k as f64 * 1e-3).collect();
    let x: Vec<f64> = (0..100).map(|k| (k as f64).sin()).collect();
    write_run(&p, &[], &[("t", &t), ("tau_cmd", &x), ("theta", &x)]);
    let o = run(&[
        "controller",
        s(&p),
        "--reference",
        "setpoint",
        "--feedback",
        "theta",
    ]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("r.csv") && err.contains("setpoint") && err.contains("--reference"),
        "{err}"
    );
    let o = run(&[
        "controller",
        s(&p),
        "--reference",
        "0",
        "--feedback",
        "force",
    ]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("r.csv") && err.contains("`force`"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The printed keys, pasted into a copy of the Krauss source profile's `[metadata]`, make
/// the logs `controller = discrete` runs: read for fitting, each carries its reference
/// column, and its replay law run over the logged angle gives back the logged command (to
/// the held-out error of the fit, a few counts of 106; the recursion is simulated from
/// `u − θ` alone over the whole run).
#[test]
fn krauss_logs_replay_their_loop_from_a_profile_with_the_printed_keys() {
    use flexarm_identify::campaign::FitRun;
    use flexarm_ingest::{read_run, ReadOptions, SourceProfile};
    use flexarm_simulate::Law;
    let Some((data, profile)) = realdata() else {
        return;
    };
    let args = krauss_args(&data, &profile, &[]);
    let v = json(&args.iter().map(String::as_str).collect::<Vec<_>>());
    let mut keys = String::new();
    for (k, val) in v["metadata"].as_object().unwrap() {
        keys.push_str(&format!("{k} = \"{}\"\n", val.as_str().unwrap()));
    }
    let text = std::fs::read_to_string(&profile).unwrap();
    let text = text.replacen("[metadata]\n", &format!("[metadata]\n{keys}"), 1);
    let dir = tmpdir("controller-profile");
    let p = dir.join("krauss-with-loop.toml");
    std::fs::write(&p, text).unwrap();
    let opts = ReadOptions {
        profile: Some(SourceProfile::load(&p).unwrap()),
        ..ReadOptions::default()
    };
    for i in [1, 6] {
        let path = data.join(format!("swept{i}-0-10hz.txt"));
        let table = read_run(&path, &opts).unwrap();
        let run = FitRun::from_table(&path, &table).unwrap();
        assert_eq!(run.columns.len(), 1);
        assert_eq!(run.columns[0].0, "command_requested_counts");
        let (law, contact) = run.replay_law(1.0).unwrap();
        assert!(!contact);
        let Law::Discrete { controller } = law else {
            panic!("swept{i}: {law:?}")
        };
        let theta = run.theta.as_ref().unwrap();
        let mut mem = controller.memory();
        let err: f64 = (0..run.len())
            .map(|k| controller.step(&mut mem, k, 0.0, theta[k], 0.0) - run.tau_cmd[k])
            .map(|d| d * d)
            .sum::<f64>()
            / run.len() as f64;
        eprintln!(
            "swept{i}: replayed command {:.3} counts rms off",
            err.sqrt()
        );
        assert!(
            err.sqrt() < 5.0,
            "swept{i}: replayed command off by {} counts rms",
            err.sqrt()
        );
    }
    // A bad key in the profile is an error naming the file and the key.
    let text = std::fs::read_to_string(&p).unwrap();
    let bad = dir.join("bad.toml");
    std::fs::write(
        &bad,
        text.replace(
            "controller_feedback = \"theta\"",
            "controller_feedback = \"tip\"",
        ),
    )
    .unwrap();
    let opts = ReadOptions {
        profile: Some(SourceProfile::load(&bad).unwrap()),
        ..ReadOptions::default()
    };
    let path = data.join("swept1-0-10hz.txt");
    let table = read_run(&path, &opts).unwrap();
    let err = FitRun::from_table(&path, &table).unwrap_err().to_string();
    assert!(
        err.contains("swept1-0-10hz.txt") && err.contains("controller_feedback"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
