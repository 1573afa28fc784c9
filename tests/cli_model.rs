//! Process-boundary tests of `flexarm model`, `stability` and `simulate` (cli.md), against the
//! paper's numbers.

mod common;
use common::{json, ok, run, tmpdir};

#[test]
fn model_solve_reproduces_table2() {
    let v = json(&["model", "--rig", "paper", "--modes", "solve", "--json"]);
    let m = &v["modal"];
    let want_w = [2.213e4, 2.684e5];
    let want_y = [-11.011, 9.168];
    let want_e = [-2.367e-2, -4.798e-3];
    for i in 0..2 {
        let w = m["omega_sq"][i].as_f64().unwrap();
        let y = m["y_tip"][i].as_f64().unwrap();
        let e = m["e"][i].as_f64().unwrap();
        assert!((w / want_w[i] - 1.0).abs() < 5e-3, "omega_sq {w}");
        assert!((y / want_y[i] - 1.0).abs() < 5e-3, "y_tip {y}");
        assert!((e / want_e[i] - 1.0).abs() < 5e-3, "e {e}");
    }
    let c12 = m["c"][0][1].as_f64().unwrap();
    assert!((c12 / -0.188 - 1.0).abs() < 5e-3, "c12 {c12}");
    assert!((m["a"].as_f64().unwrap() / 0.1663e-2 - 1.0).abs() < 5e-3);
}

#[test]
fn model_table_gives_appendix_b_shape_and_h() {
    let v = json(&["model", "--rig", "paper", "--modes", "table", "--json"]);
    let phi = v["discrete"]["phi"].as_array().unwrap();
    assert_eq!(phi.len(), 6);
    let h = v["discrete"]["h"].as_array().unwrap();
    assert!((h[0].as_f64().unwrap() - 7120.0 * 0.454).abs() < 1e-9);
    assert!((v["discrete"]["gamma"][3].as_f64().unwrap() - 0.674).abs() < 1e-3);
    let hz: Vec<f64> = v["locked"]["natural_hz"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    assert!(
        (hz[0] - 18.5).abs() < 0.1 && (hz[2] - 169.6).abs() < 0.1,
        "{hz:?}"
    );
}

#[test]
fn stability_critical_kf_at_kv_005() {
    let v = json(&[
        "stability",
        "--rig",
        "paper",
        "--modes",
        "table",
        "--kv",
        "0.05",
        "--json",
    ]);
    let kf = v["critical_kf"]["locked_linear"].as_f64().unwrap();
    assert!((kf - 0.0704).abs() <= 5e-4, "{kf}");
    assert_eq!(v["kv"].as_f64(), Some(0.05));
}

#[test]
fn stability_sweep_table_agrees_with_critical_gain() {
    let v = json(&[
        "stability",
        "--kv",
        "0.05",
        "--sweep-kf",
        "0.06:0.08:3",
        "--sweep-kv",
        "0.05:0.05:1",
        "--json",
    ]);
    let s = v["sweep"].as_array().unwrap();
    assert_eq!(s.len(), 3);
    assert_eq!(s[0]["stable"], true);
    assert_eq!(s[2]["stable"], false);
}

#[test]
fn simulate_writes_run_csv() {
    let d = tmpdir("sim");
    let out = d.join("loop.csv");
    let v = json(&[
        "simulate",
        "--rig",
        "paper",
        "--law",
        "explicit",
        "--kf",
        "0.04",
        "--kv",
        "0.05",
        "--fd",
        "1.0",
        "--duration-s",
        "3",
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]);
    assert_eq!(v["samples"], 3001);
    assert_eq!(v["class"], "stable");
    assert!((v["final_force_n"].as_f64().unwrap() - 1.0).abs() < 1e-3);
    let text = std::fs::read_to_string(&out).unwrap();
    let meta: Vec<&str> = text.lines().filter(|l| l.starts_with('#')).collect();
    for key in [
        "# run_id:",
        "# rig: paper",
        "# experiment: closed_loop",
        "# controller: explicit_force",
        "# kf: 0.04",
    ] {
        assert!(
            meta.iter().any(|l| l.starts_with(key)),
            "missing {key} in {meta:?}"
        );
    }
    let rows: Vec<&str> = text.lines().filter(|l| !l.starts_with('#')).collect();
    assert_eq!(rows[0], "t,tau_cmd,theta,theta_dot,force,strain");
    assert_eq!(rows.len(), 3002);
    // Eq. 9 holds row by row: τ = K_f (f − f_d) − K_v θ̇ + l f_d.
    for r in &rows[1..50] {
        let c: Vec<f64> = r.split(',').map(|x| x.parse().unwrap()).collect();
        let tau = 0.04 * (c[4] - 1.0) - 0.05 * c[3] + 0.454 * 1.0;
        assert!((tau - c[1]).abs() < 1e-12, "{r}");
    }
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn simulate_growth_at_kf_008_is_divergent() {
    let v = json(&[
        "simulate",
        "--law",
        "explicit",
        "--kf",
        "0.08",
        "--duration-s",
        "3",
        "--json",
    ]);
    assert_eq!(v["class"], "divergent");
}

#[test]
fn bad_rig_file_names_file_and_key() {
    let d = tmpdir("badrig");
    let p = d.join("bad.toml");
    let text = flexarm_simulate::rig::PAPER_TOML.replace("mass_kg = 0.0484", "mass_kg = -1.0");
    std::fs::write(&p, text).unwrap();
    let out = run(&["model", "--rig", p.to_str().unwrap(), "--json"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("bad.toml") && err.contains("beam.mass_kg"),
        "{err}"
    );
    assert!(!err.contains("panicked"));
    std::fs::write(&p, "name = \"x\"\nhub_inertia_kg_m2 = [1\n").unwrap();
    let out = run(&["model", "--rig", p.to_str().unwrap()]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("bad.toml") && err.contains("line"), "{err}");
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn unsupported_out_extension_is_a_clear_error_and_writes_nothing() {
    let d = tmpdir("ext");
    // .parquet/.arrow/.mcap are written now (tests/cli_datasets.rs); .h5 is not a run form.
    let p = d.join("run.h5");
    let out = run(&[
        "simulate",
        "--law",
        "step",
        "--duration-s",
        "0.1",
        "--out",
        p.to_str().unwrap(),
    ]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("run.h5"));
    assert!(!p.exists());
    assert!(
        std::fs::read_dir(&d).unwrap().next().is_none(),
        "no temporary left behind"
    );
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn free_step_has_no_force_column() {
    let d = tmpdir("free");
    let p = d.join("free.csv");
    let out = run(&[
        "simulate",
        "--law",
        "step",
        "--free",
        "--duration-s",
        "0.02",
        "--out",
        p.to_str().unwrap(),
    ]);
    ok(&out);
    let text = std::fs::read_to_string(&p).unwrap();
    assert!(text.contains("# contact: false"));
    assert!(text
        .lines()
        .any(|l| l == "t,tau_cmd,theta,theta_dot,strain"));
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn simulate_with_effects_uses_the_hybrid_model() {
    let v = json(&[
        "simulate",
        "--as-measured",
        "--law",
        "step",
        "--duration-s",
        "0.5",
        "--json",
    ]);
    assert_eq!(v["model"], "hybrid");
    assert!(v["impacts"].as_u64().unwrap() > 0);
    assert!(v["effects"]
        .as_array()
        .unwrap()
        .iter()
        .any(|e| e == "contact_separation"));
    let v = json(&[
        "simulate",
        "--effects",
        "joint_friction:static=5,coulomb=4",
        "--law",
        "step",
        "--torque-nm",
        "1",
        "--free",
        "--duration-s",
        "0.2",
        "--json",
    ]);
    assert_eq!(v["model"], "hybrid");
    let out = run(&[
        "simulate",
        "--effects",
        "joint_friction:stiction=1",
        "--json",
    ]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("stiction") && !err.contains("panicked"),
        "{err}"
    );
}
