//! Campaigns written through ingest's writers read back with `flexarm_ingest::read_run`, in
//! every format, compared with the simulated signals held in memory.
//!
//! What the reader should give back, reasoned from the timing model (output module docs):
//! - every value is stored exactly (CSV shortest round-trip text, f64 columns, CDR doubles,
//!   JSON shortest round-trip numbers), and no writer is lossy, so full-rate signals compare
//!   with `==`;
//! - logged times are `k T` plus jitter clipped at ±T/5, so `|t_k − k T| ≤ 0.4 T` (both ends
//!   of the difference to the first sample jitter);
//! - MCAP: the nearest-sample alignment onto the `tau_cmd` clock picks the same instant for
//!   every full-rate topic (jitters differ by at most 0.4 T < T/2); the 500 Hz strain topic
//!   has samples at even instants only, so an even instant gets its own sample and an odd one
//!   the sample before or after, whichever jitter puts nearer, at a reach near T.

use flexarm_datasets::{
    generate, write_campaign_dir, CampaignSpec, DatasetsError, DirWriter, Format, MemoryRun,
    MemoryWriter, RunRecord, RunWriter,
};
use flexarm_ingest::{read_run, ReadOptions};
use flexarm_simulate::experiments::ExperimentKind;
use flexarm_simulate::Rig;
use std::path::{Path, PathBuf};

const FORMATS: [Format; 5] = [
    Format::Csv,
    Format::Parquet,
    Format::Arrow,
    Format::McapRos2,
    Format::McapJson,
];

struct Tee {
    files: DirWriter,
    memory: MemoryWriter,
}

impl RunWriter for Tee {
    fn write_run(&mut self, run: &RunRecord<'_>) -> Result<PathBuf, DatasetsError> {
        self.memory.write_run(run)?;
        self.files.write_run(run)
    }
}

fn spec(seed: u64) -> CampaignSpec {
    let mut s = CampaignSpec::new(
        Rig::paper(),
        Some("contact_separation,joint_friction".into()),
        seed,
    );
    s.runs = vec![(ExperimentKind::Step, 1), (ExperimentKind::TorqueRamp, 1)];
    s
}

fn tmpdir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("flexarm-ds-rt-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn check_run(path: &Path, format: Format, m: &MemoryRun) {
    let run = read_run(path, &ReadOptions::default())
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let ts = m.sample_period_s;
    let n = m.signal("tau_cmd").unwrap().len();
    assert_eq!(run.len(), n, "{}", path.display());
    // Metadata: every generated key comes back with its value.
    for (k, v) in &m.metadata {
        assert_eq!(
            run.metadata().get(k),
            Some(v),
            "{}: key {k}",
            path.display()
        );
    }
    // Time: starts at 0, increases, within the clip of k T.
    let t = run.t();
    assert_eq!(t[0], 0.0);
    let mut max_dev = 0.0f64;
    for (k, x) in t.iter().enumerate() {
        max_dev = max_dev.max((x - k as f64 * ts).abs());
    }
    assert!(
        max_dev <= 0.4 * ts + 1e-9,
        "{}: |t − kT| {max_dev}",
        path.display()
    );
    assert!(max_dev > 0.0, "{}: no jitter at all", path.display());
    let start = run.metadata()["start_time_unix_ns"].parse::<u64>().unwrap();
    let truth_start = m.start_time_unix_ns.unwrap();
    assert!(start.abs_diff(truth_start) as f64 <= 0.2 * ts * 1e9 + 1.0);
    let full_rate: &[&str] = if format.is_mcap() {
        &["tau_cmd", "theta", "theta_dot", "force"]
    } else {
        &["tau_cmd", "theta", "theta_dot", "force", "strain"]
    };
    for name in full_rate {
        match (m.signal(name), run.column(name)) {
            (Some(a), Some(b)) => assert!(a == b, "{}: {name} differs", path.display()),
            (None, None) => {}
            (a, b) => panic!(
                "{}: {name} in memory {} / read {}",
                path.display(),
                a.is_some(),
                b.is_some()
            ),
        }
    }
    if format.is_mcap() {
        // Stamps keep nanoseconds (an f64 of epoch ns would round them to 256 ns).
        assert!(t.iter().any(|x| (x * 1e9).round() as i64 % 256 != 0));
        let truth = m.signal("strain").unwrap();
        let read = run.column("strain").unwrap();
        let (mut before, mut after) = (0, 0);
        for k in 0..n {
            if k % 2 == 0 {
                assert_eq!(
                    read[k],
                    truth[k],
                    "{}: strain at even k={k}",
                    path.display()
                );
            } else if k + 1 < n && read[k] == truth[k + 1] && read[k] != truth[k - 1] {
                after += 1;
            } else if read[k] == truth[k - 1] && (k + 1 == n || read[k] != truth[k + 1]) {
                before += 1;
            } else {
                assert!(
                    read[k] == truth[k - 1] || (k + 1 < n && read[k] == truth[k + 1]),
                    "{}: strain at odd k={k} is neither neighbour",
                    path.display()
                );
            }
        }
        // Jitter decides which neighbour: both happen, in comparable numbers.
        assert!(
            before > n / 8 && after > n / 8,
            "before {before}, after {after}"
        );
        let reach = run.meta_f64("align_reach_strain_s").unwrap();
        assert!(
            (0.6 * ts..=1.4 * ts).contains(&reach),
            "strain reach {reach}"
        );
        for r in ["force", "theta", "theta_dot"] {
            let reach = run.meta_f64(&format!("align_reach_{r}_s"));
            assert_eq!(reach.is_some(), m.signal(r).is_some(), "{r}");
            if let Some(reach) = reach {
                assert!(reach <= 0.4 * ts + 1e-9, "{r} reach {reach}");
            }
        }
    } else {
        assert!(run.metadata().get("align_max_reach_s").is_none());
    }
}

#[test]
fn every_format_reads_back_as_simulated() {
    for format in FORMATS {
        let dir = tmpdir(format.extension());
        let dir = dir.join(format!("{format:?}"));
        std::fs::create_dir_all(&dir).unwrap();
        let mut w = Tee {
            files: DirWriter {
                dir: dir.clone(),
                format,
            },
            memory: MemoryWriter::default(),
        };
        let c = generate(&spec(5), &mut w).unwrap();
        assert_eq!(c.truth.runs.len(), 2);
        for (rt, m) in c.truth.runs.iter().zip(&w.memory.runs) {
            assert!(rt.file.ends_with(&format!(".{}", format.extension())));
            check_run(Path::new(&rt.file), format, m);
        }
        // The torque ramp has no sensor: no force column, however it is read.
        let ramp = read_run(Path::new(&c.truth.runs[1].file), &ReadOptions::default()).unwrap();
        assert!(ramp.column("force").is_none());
        std::fs::remove_dir_all(dir.parent().unwrap()).ok();
    }
}

#[test]
fn campaign_folder_is_deterministic_per_seed_and_holds_only_runs() {
    let base = tmpdir("det");
    for format in [
        Format::Csv,
        Format::McapRos2,
        Format::McapJson,
        Format::Parquet,
    ] {
        let ext = format.extension();
        let a = base.join(format!("a-{format:?}"));
        let b = base.join(format!("b-{format:?}"));
        let c = base.join(format!("c-{format:?}"));
        let ca = write_campaign_dir(&spec(11), &a, format).unwrap();
        write_campaign_dir(&spec(11), &b, format).unwrap();
        write_campaign_dir(&spec(12), &c, format).unwrap();
        let mut names: Vec<String> = std::fs::read_dir(&a)
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        names.sort();
        assert_eq!(
            names,
            [format!("step-01.{ext}"), format!("torque_ramp-01.{ext}")]
        );
        for (n, r) in names.iter().zip(&ca.truth.runs) {
            assert_eq!(Path::new(&r.file), a.join(n));
            #[cfg(unix)]
            {
                use std::os::unix::fs::PermissionsExt;
                // The mode the umask gives any new file (0o644 under umask 022).
                let probe = base.join("umask-probe");
                std::fs::write(&probe, b"").unwrap();
                let want = std::fs::metadata(&probe).unwrap().permissions().mode() & 0o777;
                std::fs::remove_file(&probe).unwrap();
                let mode = std::fs::metadata(a.join(n)).unwrap().permissions().mode();
                assert_eq!(mode & 0o777, want, "{n}");
            }
            let x = std::fs::read(a.join(n)).unwrap();
            assert!(
                x == std::fs::read(b.join(n)).unwrap(),
                "{n}: same seed differs"
            );
            assert!(
                x != std::fs::read(c.join(n)).unwrap(),
                "{n}: other seed equal"
            );
        }
        // The folder is a campaign for ingest as it stands: no truth needed or present.
        let camp =
            flexarm_ingest::campaign::load_campaign_dir(&a, &ReadOptions::default()).unwrap();
        assert_eq!(camp.tables.len(), 2);
    }
    // A non-empty folder is refused and left alone.
    let a = base.join("a-Csv");
    let e = write_campaign_dir(&spec(11), &a, Format::Csv).unwrap_err();
    assert!(e.to_string().contains("not empty"), "{e}");
    std::fs::remove_dir_all(&base).ok();
}
