//! The committed example profile reads every real log in `../shared/realdata/krauss-slfr/`.
//! Checked against the facts its README states: 2000 samples at 500 Hz, the command saturated
//! at ±200 counts, steps of amplitude 100, sines and sweeps of amplitude 50.

use flexarm_ingest::{read_run, ReadOptions, Role, SourceProfile};
use std::path::PathBuf;

fn realdata() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/realdata/krauss-slfr")
}

#[test]
fn example_profile_ingests_every_krauss_log() {
    let profile = SourceProfile::load(
        &PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("profiles/krauss-slfr.toml"),
    )
    .unwrap();
    let opts = ReadOptions {
        profile: Some(profile),
        ..Default::default()
    };
    let mut files: Vec<PathBuf> = std::fs::read_dir(realdata())
        .expect("../shared/realdata/krauss-slfr must be beside the repository")
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "txt"))
        .collect();
    files.sort();
    assert_eq!(files.len(), 16, "{files:?}");
    for f in &files {
        let run = read_run(f, &opts).unwrap_or_else(|e| panic!("{e}"));
        let name = f.file_stem().unwrap().to_str().unwrap();
        assert_eq!(run.len(), 2000, "{name}");
        assert_eq!(run.t()[0], 0.0);
        assert!((run.duration_s() - 3.998).abs() < 1e-12, "{name}");
        assert!(
            (run.sample_period_s().unwrap() - 0.002).abs() < 1e-12,
            "{name}"
        );
        assert_eq!(run.run_id(), Some(name));
        assert_eq!(run.metadata()["rig"], "krauss-slfr");
        let tau = run.signal(Role::TauCmd).unwrap();
        let peak = tau.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        assert!(
            peak <= 200.0,
            "{name}: saturation at 200 counts, got {peak}"
        );
        let requested = run.column("command_requested_counts").unwrap();
        let req_peak = requested.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        let amplitude = if name.starts_with("step") {
            100.0
        } else {
            50.0
        };
        assert_eq!(req_peak, amplitude, "{name}: README amplitude");
        assert!(
            run.signal(Role::Theta).unwrap().iter().any(|x| *x != 0.0),
            "{name}: encoder moves"
        );
        assert!(run.column("tip_accel_counts").is_some());
        // the sample counter n and t agree: t = 2 ms × n
        let n = run.column("sample_counter").unwrap();
        for (t, n) in run.t().iter().zip(n) {
            assert!((t - 0.002 * n).abs() < 1e-9, "{name}");
        }
    }
}
