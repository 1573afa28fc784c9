//! Process-boundary tests of `flexarm stability` replays: maps (CSV / Parquet + SVG heat map),
//! bad `--map` specs, the campaign comparison, and `simulate`'s class details.

mod common;
use common::{json, ok, run, tmpdir};

const CLASSES: [&str; 4] = ["stable", "limit_cycle", "contact_loss", "divergent"];

#[test]
fn map_writes_csv_parquet_and_svg_deterministically() {
    let d = tmpdir("map");
    let csv = d.join("map.csv");
    let spec = "kf=0:0.6:0.2,fd=0.5:1.5:0.5";
    let v = json(&[
        "stability",
        "--rig",
        "paper",
        "--as-measured",
        "--map",
        spec,
        "--scan-step",
        "0.05",
        "--out",
        csv.to_str().unwrap(),
        "--json",
    ]);
    let m = &v["map"];
    assert_eq!(m["nx"], 4);
    assert_eq!(m["ny"], 3);
    assert_eq!(m["cells"], 12);
    let text = std::fs::read_to_string(&csv).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 13);
    assert!(lines[0].starts_with("kf,kv,fd,preload_nm,class,stable,"));
    // Row-major, f_d outer, K_f inner, values exactly as the grid (no 0.30000000000000004).
    let first: Vec<&str> = lines[1].split(',').collect();
    assert_eq!(&first[..3], &["0", "0.05", "0.5"]);
    let last: Vec<&str> = lines[12].split(',').collect();
    assert_eq!(&last[..3], &["0.6", "0.05", "1.5"]);
    for l in &lines[1..] {
        let class = l.split(',').nth(4).unwrap();
        assert!(CLASSES.contains(&class), "{l}");
    }
    // K_f = 0.6 is above the as-measured replay critical gain (0.364 at f_d = 1 N): not stable.
    let row_fd1_kf06 = lines[8].split(',').collect::<Vec<_>>();
    assert_eq!(&row_fd1_kf06[..3], &["0.6", "0.05", "1"]);
    assert_ne!(row_fd1_kf06[4], "stable", "{}", lines[8]);
    let svg = std::fs::read_to_string(d.join("map.svg")).unwrap();
    assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
    assert!(svg.contains("K_f (N·m/N)") && svg.contains("f_d (N)"));
    // Parquet: the same table, and bit-identical on a second run (determinism).
    let mut pq = Vec::new();
    for i in 0..2 {
        let p = d.join(format!("map{i}.parquet"));
        json(&[
            "stability",
            "--rig",
            "paper",
            "--as-measured",
            "--map",
            spec,
            "--scan-step",
            "0.05",
            "--out",
            p.to_str().unwrap(),
            "--svg",
            d.join(format!("map{i}.svg")).to_str().unwrap(),
            "--json",
        ]);
        let b = std::fs::read(&p).unwrap();
        assert_eq!(&b[..4], b"PAR1");
        assert_eq!(&b[b.len() - 4..], b"PAR1");
        pq.push(b);
    }
    assert_eq!(pq[0], pq[1], "maps are deterministic");
    assert_eq!(
        std::fs::read(d.join("map0.svg")).unwrap(),
        std::fs::read(d.join("map1.svg")).unwrap()
    );
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn bad_map_specs_are_clear_errors_and_write_nothing() {
    let d = tmpdir("badmap");
    let out_csv = d.join("m.csv");
    for (spec, needle) in [
        ("kf=0:0.1", "START:STOP:STEP"),
        ("kf=0:0.1:0.01", "two axes"),
        ("kf=0:0.1:0.01,zz=1:2:1", "unknown axis `zz`"),
        ("kf=0:0.1:0.01,kf=0:1:0.5", "must differ"),
        ("kf=0:0.1:x,fd=1:2:1", "STEP `x` is not a number"),
        ("kf=0:0.1:-0.01,fd=1:2:1", "STEP > 0"),
        ("kf0:0.1:0.01,fd=1:2:1", "no `=`"),
    ] {
        let out = run(&[
            "stability",
            "--as-measured",
            "--map",
            spec,
            "--out",
            out_csv.to_str().unwrap(),
        ]);
        assert!(!out.status.success(), "{spec}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains("--map") && err.contains(needle) && !err.contains("panicked"),
            "{spec}: {err}"
        );
    }
    let out = run(&[
        "stability",
        "--as-measured",
        "--map",
        "kf=0:0.1:0.05,fd=1:2:1",
        "--out",
        d.join("m.xlsx").to_str().unwrap(),
    ]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("m.xlsx"));
    assert!(
        std::fs::read_dir(&d).unwrap().next().is_none(),
        "nothing written"
    );
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn campaign_runs_observed_against_predicted() {
    let d = tmpdir("camp");
    let camp = d.join("camp");
    let effects = "contact_separation:gap=0,restitution=0.3,zeta=0.02,\
                   joint_friction:static=0.09,coulomb=0.07,viscous=0.002";
    let out = run(&[
        "datasets",
        "generate",
        "--effects",
        effects,
        "--seed",
        "5",
        "--runs",
        "closed_loop:2,open_then_closed:1,step:1",
        "--out",
        camp.to_str().unwrap(),
    ]);
    ok(&out);
    let v = json(&[
        "stability",
        "--effects",
        effects,
        "--campaign",
        camp.to_str().unwrap(),
        "--scan-step",
        "0.05",
        "--json",
    ]);
    let c = &v["campaign"];
    // The step run is open loop: only the three closed-loop runs are compared.
    assert_eq!(c["total"], 3, "{c}");
    let runs = c["runs"].as_array().unwrap();
    for r in runs {
        assert!(CLASSES.contains(&r["observed"].as_str().unwrap()));
        assert!(CLASSES.contains(&r["predicted"].as_str().unwrap()));
        assert_eq!(
            r["agree"].as_bool().unwrap(),
            r["observed"] == r["predicted"]
        );
        assert!(r["observed_detail"]["noise_n"].as_f64().unwrap() > 0.0);
    }
    assert!(runs.iter().any(|r| r["preload_nm"].as_f64() == Some(0.5)));
    // The same physics as the campaign (gains of 0.01–0.06, far below 0.364): all stable.
    assert_eq!(c["agree"], 3, "{c}");
    let out = run(&[
        "stability",
        "--as-measured",
        "--campaign",
        d.join("nope").to_str().unwrap(),
    ]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("nope"));
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn simulate_class_carries_its_numbers() {
    let v = json(&[
        "simulate",
        "--as-measured",
        "--law",
        "explicit",
        "--kf",
        "0.7",
        "--duration-s",
        "3",
        "--json",
    ]);
    assert_eq!(v["class"], "contact_loss", "{v}");
    let c = &v["class_detail"];
    assert_eq!(c["class"], "contact_loss");
    assert!(c["contact"]["losses"].as_u64().unwrap() > 0);
    assert!(c["contact"]["out_of_contact_s"].as_f64().unwrap() > 0.0);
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
    assert!(
        v["class_detail"]["oscillation"]["growth_ratio"]
            .as_f64()
            .unwrap()
            > 1.2
    );
}
