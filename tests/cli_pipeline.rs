//! `flexarm pipeline` end to end on small generated campaigns: the outputs, one summary row per
//! campaign, skipping unchanged work (from the manifest and file times, not the clock), a bad
//! file failing only its campaign, shards covering every campaign once, the replay MCAP as
//! the mcap crate reads it, bad configs named by file and key.

mod common;
use common::{flexarm, json_file, ok};

use std::path::{Path, PathBuf};

/// A small campaign: one step run, one closed-loop run (seeded, no hidden effects).
fn generate(dir: &Path, seed: u64) {
    let truth = dir.with_extension("truth.json");
    common::generate(dir, &truth, seed, "step:1,closed_loop:1", None);
}

const FAST: &str =
    "[identify]\nfree = [\"mode1_hz\", \"mode2_hz\"]\nnelder_mead_iters = 0\nlm_iters = 4\n\n\
                    [stability]\nkv = 0.05\nkf_max = 0.3\n";

fn csv_rows(p: &Path) -> Vec<Vec<String>> {
    let text = std::fs::read_to_string(p).unwrap();
    // The fields checked here hold no commas or quotes; the error column is quoted when it
    // does, which a naive split would break: split only the leading fields.
    text.lines()
        .map(|l| l.splitn(3, ',').map(str::to_string).collect())
        .collect()
}

fn mtime(p: &Path) -> std::time::SystemTime {
    std::fs::metadata(p).unwrap().modified().unwrap()
}

#[test]
fn end_to_end_skips_unchanged_work_and_isolates_a_bad_file() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    std::fs::create_dir_all(&data).unwrap();
    for (name, seed) in [("c1", 1), ("c2", 2), ("c3", 3)] {
        generate(&data.join(name), seed);
    }
    // c3 gets a broken run file: a non-numeric cell.
    std::fs::write(
        data.join("c3").join("broken.csv"),
        "# run_id: broken\nt,tau_cmd,theta\n0.000,0.0,0.0\n0.001,abc,0.0\n",
    )
    .unwrap();
    let cfg = tmp.path().join("pipe.toml");
    std::fs::write(
        &cfg,
        format!("out = \"results\"\ncampaigns = [\"data/c*\"]\n{FAST}"),
    )
    .unwrap();
    let o = flexarm()
        .arg("pipeline")
        .arg(&cfg)
        .arg("--quiet")
        .output()
        .unwrap();
    // One campaign failed: non-zero exit (fail_on = "any"), the others finished.
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("1 of 3 campaigns failed"), "{err}");
    let out = tmp.path().join("results");
    let rows = csv_rows(&out.join("summary.csv"));
    assert_eq!(rows[0][0], "campaign");
    assert_eq!(rows.len(), 4, "header + one row per campaign: {rows:?}");
    let summary = json_file(&out.join("summary.json"));
    let s = summary.as_array().unwrap();
    assert_eq!(s.len(), 3);
    for r in &s[..2] {
        assert_eq!(r["status"], "ok", "{r}");
        assert!(r["error"].is_null());
        // No hidden effects: the fitted first mode is the rig's (Table 2: 23.68 Hz), inside its
        // interval.
        let f = r["mode1_hz"].as_f64().unwrap();
        assert!((f - 23.676).abs() < 0.02 * 23.676, "{r}");
        assert!(r["mode1_hz_lo"].as_f64().unwrap() < f && f < r["mode1_hz_hi"].as_f64().unwrap());
        // The locked-contact limit of the paper's rig at K_v = 0.05 (NOTES.md: 0.0704).
        let kf = r["critical_kf_locked"].as_f64().unwrap();
        assert!((kf - 0.0704).abs() < 0.01, "{r}");
        assert!(r["fit_percent_after"].as_f64().unwrap() > 50.0, "{r}");
    }
    let bad = &s[2];
    assert_eq!(bad["campaign"], "c3");
    assert_eq!(bad["status"], "failed");
    assert_eq!(bad["failed_stage"], "ingest");
    let e = bad["error"].as_str().unwrap();
    assert!(e.contains("broken.csv"), "{e}");
    // Parquet summary: readable by the Arrow Parquet reader, one row per campaign.
    let f = std::fs::File::open(out.join("summary.parquet")).unwrap();
    let reader = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(f)
        .unwrap()
        .build()
        .unwrap();
    let n: usize = reader.map(|b| b.unwrap().num_rows()).sum();
    assert_eq!(n, 3);

    // Per campaign outputs.
    let c1 = out.join("c1");
    for f in [
        "ingest/step-01.parquet",
        "identify/params.json",
        "identify/params.toml",
        "identify/fit.json",
        "stability/stability.json",
        "replay/replay.mcap",
        "report/index.html",
        "manifest.json",
    ] {
        assert!(c1.join(f).is_file(), "missing {f}");
    }
    let html = std::fs::read_to_string(c1.join("report/index.html")).unwrap();
    let svgs: Vec<PathBuf> = std::fs::read_dir(c1.join("report"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "svg"))
        .collect();
    assert_eq!(svgs.len(), 2, "one figure per run");
    for s in &svgs {
        let name = s.file_name().unwrap().to_string_lossy();
        assert!(html.contains(&*name), "report links {name}");
        assert!(std::fs::read_to_string(s).unwrap().starts_with("<svg"));
    }
    // The TOML parameter file is the same model: `stability --params` reads both alike.
    let kf = |p: &Path| -> f64 {
        let o = flexarm()
            .args([
                "stability",
                "--kv",
                "0.05",
                "--fd",
                "1",
                "--kf-max",
                "0.3",
                "--json",
                "--params",
            ])
            .arg(p)
            .output()
            .unwrap();
        ok(&o);
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        v["critical_kf"]["locked_linear"].as_f64().unwrap()
    };
    assert_eq!(
        kf(&c1.join("identify/params.json")),
        kf(&c1.join("identify/params.toml"))
    );

    // The replay MCAP: both topics, JSON schemas, one message per sample on each.
    let bytes = std::fs::read(c1.join("replay/replay.mcap")).unwrap();
    let summary = mcap::Summary::read(&bytes)
        .unwrap()
        .expect("a summary section");
    let mut topics: Vec<(String, String, String)> = summary
        .channels
        .values()
        .map(|c| {
            let s = c.schema.as_ref().expect("schema");
            (
                c.topic.clone(),
                c.message_encoding.clone(),
                s.encoding.clone(),
            )
        })
        .collect();
    topics.sort();
    assert_eq!(
        topics,
        [
            ("/measured".into(), "json".into(), "jsonschema".into()),
            ("/simulated".into(), "json".into(), "jsonschema".into())
        ]
    );
    let ingest = json_file(&c1.join("manifest.json"))["stages"]["ingest"]["result"].clone();
    let samples = ingest["samples"].as_u64().unwrap();
    let (mut measured, mut simulated) = (0u64, 0u64);
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
        assert!(v["t_s"].is_number() && v["run_id"].is_string());
        match m.channel.topic.as_str() {
            "/measured" => measured += 1,
            "/simulated" => {
                simulated += 1;
                assert!(v["force_n"].is_number() || v["theta_rad"].is_number());
            }
            t => panic!("unexpected topic {t}"),
        }
    }
    assert_eq!((measured, simulated), (samples, samples));

    // Second run, nothing changed: every stage of c1 and c2 is skipped, files untouched.
    let before = mtime(&c1.join("identify/params.json"));
    let o = flexarm()
        .arg("pipeline")
        .arg(&cfg)
        .arg("--quiet")
        .output()
        .unwrap();
    assert!(!o.status.success());
    for c in ["c1", "c2"] {
        let m = json_file(&out.join(c).join("manifest.json"));
        let actions: Vec<&str> = m["last_run"]
            .as_array()
            .unwrap()
            .iter()
            .map(|a| a[1].as_str().unwrap())
            .collect();
        assert_eq!(actions, ["skipped"; 5], "{c}: {m}");
    }
    assert_eq!(mtime(&c1.join("identify/params.json")), before);
    let s = json_file(&out.join("summary.json"));
    assert_eq!(s[0]["stages_ran"].as_u64(), Some(0));
    assert_eq!(s[0]["stages_skipped"].as_u64(), Some(5));

    // A run killed in the middle of `identify` of c2: its staging folder is left half
    // written and the committed folder gone. The next run cleans up and redoes identify and
    // everything after it, and nothing before it.
    let c2 = out.join("c2");
    std::fs::remove_dir_all(c2.join("identify")).unwrap();
    std::fs::create_dir_all(c2.join(".staging-identify")).unwrap();
    std::fs::write(
        c2.join(".staging-identify/params.json"),
        "{\"format\": \"flexarm-par",
    )
    .unwrap();
    // And c3's bad file is fixed (removed): only its run files remain.
    std::fs::remove_file(data.join("c3").join("broken.csv")).unwrap();
    let o = flexarm()
        .arg("pipeline")
        .arg(&cfg)
        .arg("--quiet")
        .output()
        .unwrap();
    ok(&o);
    let m = json_file(&c2.join("manifest.json"));
    let actions: Vec<&str> = m["last_run"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| a[1].as_str().unwrap())
        .collect();
    assert_eq!(
        actions,
        ["skipped", "ran", "skipped", "skipped", "skipped"],
        "{m}"
    );
    assert!(!c2.join(".staging-identify").exists());
    assert!(c2.join("identify/params.json").is_file());
    let s = json_file(&out.join("summary.json"));
    assert!(
        s.as_array().unwrap().iter().all(|r| r["status"] == "ok"),
        "{s}"
    );
}

#[test]
fn shards_cover_every_campaign_exactly_once() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    std::fs::create_dir_all(&data).unwrap();
    let names = ["alpha", "bravo", "charlie", "delta", "echo"];
    // One campaign generated, copied under five names (the shard depends on the name only).
    generate(&data.join("alpha"), 5);
    for n in &names[1..] {
        std::fs::create_dir_all(data.join(n)).unwrap();
        for e in std::fs::read_dir(data.join("alpha")).unwrap() {
            let p = e.unwrap().path();
            std::fs::copy(&p, data.join(n).join(p.file_name().unwrap())).unwrap();
        }
    }
    let cfg = tmp.path().join("p.toml");
    std::fs::write(
        &cfg,
        "out = \"r\"\ncampaigns = [\"data/*\"]\nrun = [\"ingest\"]\n[outputs]\nmcap = false\nreport = false\n",
    )
    .unwrap();
    let mut seen = Vec::new();
    for shard in ["0/2", "1/2"] {
        let o = flexarm()
            .arg("pipeline")
            .arg(&cfg)
            .args(["--shard", shard, "--json"])
            .output()
            .unwrap();
        ok(&o);
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(v["total_campaigns"], 5);
        for r in v["summary"].as_array().unwrap() {
            seen.push(r["campaign"].as_str().unwrap().to_string());
        }
    }
    assert!(tmp.path().join("r/summary-shard-0-of-2.parquet").is_file());
    assert!(tmp.path().join("r/summary-shard-1-of-2.csv").is_file());
    seen.sort();
    assert_eq!(seen, names);
    // After the array, one unsharded run skips everything and writes the whole summary.
    let o = flexarm()
        .arg("pipeline")
        .arg(&cfg)
        .arg("--json")
        .output()
        .unwrap();
    ok(&o);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["summary"].as_array().unwrap().len(), 5);
    assert!(v["summary"]
        .as_array()
        .unwrap()
        .iter()
        .all(|r| r["stages_ran"].as_u64() == Some(0) && r["stages_skipped"].as_u64() == Some(1)));
    for bad in ["2/2", "1", "x/3"] {
        let o = flexarm()
            .arg("pipeline")
            .arg(&cfg)
            .args(["--shard", bad])
            .output()
            .unwrap();
        assert!(!o.status.success(), "--shard {bad}");
    }
}

#[test]
fn bad_configs_name_the_file_and_the_key() {
    let tmp = tempfile::tempdir().unwrap();
    std::fs::create_dir_all(tmp.path().join("data/c1")).unwrap();
    let cases = [
        (
            "out = \"r\"\ncampaigns = [\"data/*\"]\nrun = [\"ingest\", \"fitt\"]\n",
            "run[1]",
        ),
        (
            "out = \"r\"\ncampaigns = [\"data/*\"]\n[identify]\nlm_iter = 3\n",
            "lm_iter",
        ),
        (
            "out = \"r\"\ncampaigns = [\"data/*\"]\n[stability]\nkv = \"fast\"\n",
            "kv",
        ),
        ("out = \"r\"\ncampaigns = [\"nowhere/*\"]\n", "campaigns[0]"),
        ("campaigns = [\"data/*\"]\n", "out"),
        (
            "out = \"r\"\ncampaigns = [\"data/*\"]\nrig = \"no-such-rig\"\n",
            "rig",
        ),
    ];
    for (i, (text, key)) in cases.iter().enumerate() {
        let cfg = tmp.path().join(format!("bad{i}.toml"));
        std::fs::write(&cfg, text).unwrap();
        let o = flexarm()
            .arg("pipeline")
            .arg(&cfg)
            .arg("--quiet")
            .output()
            .unwrap();
        assert!(!o.status.success(), "{text}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            err.contains(&format!("bad{i}.toml")) && err.contains(key),
            "{text}\n{err}"
        );
        assert!(!err.contains("panicked"), "{err}");
    }
    let o = flexarm()
        .arg("pipeline")
        .arg(tmp.path().join("missing.toml"))
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("missing.toml"));
}

#[test]
fn regress_fails_when_recovery_falls_below_the_baseline() {
    let tmp = tempfile::tempdir().unwrap();
    let set = Path::new(env!("CARGO_MANIFEST_DIR")).join("datasets/regress/v1.toml");
    let base = Path::new(env!("CARGO_MANIFEST_DIR")).join("datasets/regress/v1-baseline.json");
    let run = |baseline: &Path| {
        flexarm()
            .args([
                "datasets", "regress", "--slice", "fast", "--max", "2", "--json", "--set",
            ])
            .arg(&set)
            .arg("--baseline")
            .arg(baseline)
            .arg("--work")
            .arg(tmp.path().join("work"))
            .output()
            .unwrap()
    };
    // The committed baseline passes.
    let o = run(&base);
    ok(&o);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["pass"], true);
    assert_eq!(v["cases"], 2, "the first two of the fast slice: {v}");
    // A baseline claiming better damping recovery than the fit reaches fails the run.
    let mut b = json_file(&base);
    b["cases"]["damping-s21"]["rel_err"]["mode1_zeta"] = serde_json::json!(0.0);
    let tampered = tmp.path().join("better-baseline.json");
    std::fs::write(&tampered, serde_json::to_string(&b).unwrap()).unwrap();
    let o = run(&tampered);
    assert!(!o.status.success());
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let failed: Vec<&serde_json::Value> = v["checks"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|c| c["pass"] == false)
        .collect();
    assert_eq!(failed.len(), 1, "{failed:?}");
    assert_eq!(failed[0]["what"], "rel_err.mode1_zeta");
}
