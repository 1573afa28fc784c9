//! Process-boundary tests of `flexarm datasets generate`.

use std::process::Command;

fn flexarm(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_flexarm"))
        .args(args)
        .output()
        .expect("run flexarm")
}

#[test]
fn campaign_is_deterministic_with_a_separate_truth_file() {
    let base = std::env::temp_dir().join(format!("flexarm-ds-{}", std::process::id()));
    std::fs::create_dir_all(&base).unwrap();
    let gen = |name: &str, seed: &str| {
        let out = base.join(name);
        let o = flexarm(&[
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
    // An existing non-empty folder is refused; MCAP needs ingest.
    let o = flexarm(&["datasets", "generate", "--out", a.to_str().unwrap()]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("not empty"));
    let o = flexarm(&[
        "datasets",
        "generate",
        "--out",
        base.join("m").to_str().unwrap(),
        "--format",
        "mcap-ros2",
    ]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("MCAP"));
    assert!(!base.join("m").exists());
    std::fs::remove_dir_all(&base).ok();
}
