//! Process-boundary tests of `flexarm datasets generate`.

mod common;
use common::run;

#[test]
fn campaign_is_deterministic_with_a_separate_truth_file() {
    let base = std::env::temp_dir().join(format!("flexarm-ds-{}", std::process::id()));
    std::fs::create_dir_all(&base).unwrap();
    let gen = |name: &str, seed: &str| {
        let out = base.join(name);
        let o = run(&[
            "datasets",
            "generate",
            "--rig",
            "paper",
            "--effects",
            "contact_separation,joint_friction:static=0.09",
            "--seed",
            seed,
            "--out",
            out.to_str().unwrap(),
            "--runs",
            "step:1,closed_loop:1,free_random:1",
            "--json",
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        (out, v)
    };
    let (a, va) = gen("a", "7");
    let (b, _) = gen("b", "7");
    let (c, _) = gen("c", "8");
    assert_eq!(va["runs"], 3);
    let truth = std::path::PathBuf::from(va["truth"].as_str().unwrap());
    assert!(
        truth.exists() && !truth.starts_with(&a),
        "truth must be outside the campaign folder"
    );
    let t: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&truth).unwrap()).unwrap();
    assert_eq!(t["params"]["friction_static_nm"], 0.09);
    let mut names: Vec<String> = std::fs::read_dir(&a)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    names.sort();
    assert_eq!(
        names,
        ["closed_loop-01.csv", "free_random-01.csv", "step-01.csv"]
    );
    for n in &names {
        let x = std::fs::read(a.join(n)).unwrap();
        assert_eq!(
            x,
            std::fs::read(b.join(n)).unwrap(),
            "{n} differs for the same seed"
        );
        assert_ne!(
            x,
            std::fs::read(c.join(n)).unwrap(),
            "{n} equal for another seed"
        );
    }
    let free = std::fs::read_to_string(a.join("free_random-01.csv")).unwrap();
    assert!(
        free.contains("# contact: false")
            && !free
                .lines()
                .any(|l| l.starts_with("t,") && l.contains("force"))
    );
    // An existing non-empty folder is refused.
    let o = run(&["datasets", "generate", "--out", a.to_str().unwrap()]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("not empty"));
    // MCAP campaigns: ROS 2 and JSON, deterministic, every run readable by ingest alone.
    for fmt in ["mcap-ros2", "mcap-json"] {
        let runs: Vec<Vec<u8>> = ["m1", "m2"]
            .iter()
            .map(|d| {
                let out = base.join(format!("{d}-{fmt}"));
                let o = run(&[
                    "datasets",
                    "generate",
                    "--seed",
                    "3",
                    "--runs",
                    "closed_loop:1",
                    "--format",
                    fmt,
                    "--out",
                    out.to_str().unwrap(),
                    "--truth-out",
                    base.join(format!("{d}-{fmt}.json")).to_str().unwrap(),
                ]);
                assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
                let f = out.join("closed_loop-01.mcap");
                let run = flexarm_ingest::read_run(&f, &Default::default()).unwrap();
                assert_eq!(run.metadata()["experiment"], "closed_loop");
                assert!(run.column("force").is_some() && run.column("strain").is_some());
                std::fs::read(f).unwrap()
            })
            .collect();
        assert!(runs[0] == runs[1], "{fmt}: same seed, different bytes");
    }
    let o = run(&[
        "datasets",
        "generate",
        "--out",
        base.join("bad").to_str().unwrap(),
        "--slow-divisor",
        "5",
    ]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("divisor"));
    assert!(!base.join("bad").exists());
    std::fs::remove_dir_all(&base).ok();
}

#[test]
fn simulate_out_writes_every_form_through_ingest() {
    let base = std::env::temp_dir().join(format!("flexarm-sim-out-{}", std::process::id()));
    std::fs::create_dir_all(&base).unwrap();
    let mut forms = Vec::new();
    for ext in ["csv", "parquet", "arrow", "mcap"] {
        let out = base.join(format!("step.{ext}"));
        let o = run(&[
            "simulate",
            "--law",
            "step",
            "--torque-nm",
            "1.0",
            "--duration-s",
            "0.2",
            "--out",
            out.to_str().unwrap(),
            "--json",
        ]);
        assert!(
            o.status.success(),
            "{ext}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let run = flexarm_ingest::read_run(&out, &Default::default()).unwrap();
        assert_eq!(run.len(), 201, "{ext}");
        assert_eq!(run.metadata()["experiment"], "step");
        forms.push(run);
    }
    // Exact values in every form; times exact in the tables, to the nanosecond in MCAP
    // (integer ns stamps).
    for r in &forms[1..] {
        for (a, b) in r.t().iter().zip(forms[0].t()) {
            assert!((a - b).abs() <= 1e-9, "t {a} vs {b}");
        }
        for c in ["tau_cmd", "theta", "theta_dot", "force", "strain"] {
            assert_eq!(r.column(c), forms[0].column(c), "{c}");
        }
    }
    let o = run(&[
        "simulate",
        "--law",
        "step",
        "--out",
        base.join("x.txt").to_str().unwrap(),
    ]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("x.txt"));
    std::fs::remove_dir_all(&base).ok();
}
