//! Writing simulated runs as run files through the ingest crate's writers (run-format.md):
//! flexarm CSV, Parquet, Arrow IPC, and MCAP with ROS 2 CDR or JSON messages.
//!
//! The simulator computes every signal at the controller instants `k T`. What a logger writes
//! is not that: [`LoggerTiming`] turns the instants into logged times.
//!
//! - **Table formats** (CSV, Parquet, Arrow) have one clock: `t_k = k T + j_k − j_0` with
//!   `j_k` Gaussian clock jitter (σ = `jitter_s`, clipped at ±T/5), so `t_0 = 0`.
//! - **MCAP** has one clock per topic, as `ros2 bag record` sees it. `/torque_command`
//!   (`Float64`, no header) and `/link_strain` (`Float64`) carry their time in the log
//!   (receive) time, `k T + j`; `/joint_states` and `/tip_wrench` carry a `header.stamp` of
//!   `k T + j` and are logged `latency` later (latency uniform in `[0.5, 1.5] latency_s`).
//!   Every topic draws its own jitter. One signal (default `strain`, else `theta`) is
//!   published at `1/divisor` of the command rate (default 2: 500 Hz beside the 1 kHz
//!   command clock).
//!
//! Because every jitter is clipped at ±T/5, two topics' samples of the same instant are at
//! most 0.4 T apart, so the reader's nearest-sample alignment onto the `tau_cmd` clock picks
//! the sample of the same instant for every full-rate topic (values read back exactly). For
//! the slow topic at divisor 2, command instants with a sample of their own get it; the
//! others get the sample of the instant before or after (whichever jitter puts nearer), at a
//! reach of `T ± 0.4 T`, within the reader's default gap tolerance of 1.5 T.

use crate::{DatasetsError, RunRecord, RunWriter};
use flexarm_ingest::{
    write_csv, write_mcap, write_table, CsvWriteOptions, Encoding, McapRun, McapWriteOptions,
    Metadata, Role, RunTable, TopicData, TopicMap, TopicSeries,
};
use flexarm_simulate::rng::Rng;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// Run file format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Format {
    /// Flexarm CSV (`.csv`).
    Csv,
    /// Apache Parquet run table (`.parquet`).
    Parquet,
    /// Arrow IPC run table (`.arrow`).
    Arrow,
    /// MCAP with ROS 2 CDR messages (`.mcap`).
    McapRos2,
    /// MCAP with JSON messages (`.mcap`).
    McapJson,
}

impl Format {
    /// File extension, without the dot.
    pub fn extension(self) -> &'static str {
        match self {
            Format::Csv => "csv",
            Format::Parquet => "parquet",
            Format::Arrow => "arrow",
            Format::McapRos2 | Format::McapJson => "mcap",
        }
    }

    /// Format from a path's extension (`.mcap` is ROS 2 CDR).
    pub fn from_path(path: &Path) -> Option<Format> {
        match path.extension()?.to_str()?.to_ascii_lowercase().as_str() {
            "csv" => Some(Format::Csv),
            "parquet" => Some(Format::Parquet),
            "arrow" => Some(Format::Arrow),
            "mcap" => Some(Format::McapRos2),
            _ => None,
        }
    }

    /// Whether this is an MCAP format.
    pub fn is_mcap(self) -> bool {
        matches!(self, Format::McapRos2 | Format::McapJson)
    }
}

/// A signal published at a fraction of the command rate (MCAP only).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SlowSignal {
    /// Canonical column (`strain`, `theta`, `force`); `theta` also slows `theta_dot`
    /// (same `JointState` message).
    pub column: String,
    /// Published every `divisor`-th command instant (1 to 3).
    pub divisor: usize,
}

/// How the logger times the samples (see the module docs).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LoggerTiming {
    /// Standard deviation of the time jitter of each logged sample, s (clipped at ±T/5).
    pub jitter_s: f64,
    /// Mean recorder latency of the stamped MCAP topics (log time − header stamp), s
    /// (at most T/2).
    pub latency_s: f64,
    /// The slower signal; `None`: every topic at the command rate.
    pub slow: Option<SlowSignal>,
}

impl LoggerTiming {
    /// Exact times (`k T`), every topic at the command rate (`simulate --out`).
    pub fn exact() -> LoggerTiming {
        LoggerTiming {
            jitter_s: 0.0,
            latency_s: 0.0,
            slow: None,
        }
    }

    /// Campaign default: 20 µs jitter, 150 µs latency, strain at half the command rate.
    pub fn campaign() -> LoggerTiming {
        LoggerTiming {
            jitter_s: 20e-6,
            latency_s: 150e-6,
            slow: Some(SlowSignal {
                column: "strain".into(),
                divisor: 2,
            }),
        }
    }

    /// Checks the settings against a sample period.
    pub fn validate(&self, sample_period_s: f64) -> Result<(), DatasetsError> {
        let bad = |what: &str, reason: String| DatasetsError::BadSpec {
            what: what.into(),
            reason,
        };
        if !(self.jitter_s.is_finite() && self.jitter_s >= 0.0) {
            return Err(bad("jitter_s", "must be finite and >= 0".into()));
        }
        if !(self.latency_s.is_finite()
            && self.latency_s >= 0.0
            && self.latency_s <= 0.5 * sample_period_s)
        {
            return Err(bad(
                "latency_s",
                format!(
                    "{} must be in [0, T/2 = {}] s so that logged times stay in order",
                    self.latency_s,
                    0.5 * sample_period_s
                ),
            ));
        }
        if let Some(s) = &self.slow {
            if !["strain", "theta", "force"].contains(&s.column.as_str()) {
                return Err(bad(
                    "slow signal",
                    format!("`{}` is none of strain, theta, force", s.column),
                ));
            }
            if !(1..=3).contains(&s.divisor) {
                return Err(bad(
                    "slow divisor",
                    format!(
                        "{}: must be 1 to 3; a slower topic leaves command instants more than the \
                         reader's default gap tolerance (1.5 T) from any sample",
                        s.divisor
                    ),
                ));
            }
        }
        Ok(())
    }

    /// One clipped jitter draw, ns (0 when jitter is off, without consuming the generator).
    fn jitter_ns(&self, t_s: f64, rng: &mut Rng) -> f64 {
        if self.jitter_s == 0.0 {
            return 0.0;
        }
        let clip = t_s / 5.0;
        (self.jitter_s * rng.normal()).clamp(-clip, clip) * 1e9
    }

    /// Logged sample times of a table format: `k T + j_k − j_0`, s.
    pub fn table_times(&self, n: usize, sample_period_s: f64, rng: &mut Rng) -> Vec<f64> {
        let j: Vec<f64> = (0..n)
            .map(|_| self.jitter_ns(sample_period_s, rng) * 1e-9)
            .collect();
        (0..n)
            .map(|k| k as f64 * sample_period_s + j[k] - j.first().copied().unwrap_or(0.0))
            .collect()
    }
}

fn signal<'a>(run: &RunRecord<'a>, name: &str) -> Option<&'a [f64]> {
    run.signals
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(_, v)| *v)
}

fn metadata(run: &RunRecord<'_>) -> Metadata {
    run.metadata.iter().cloned().collect()
}

/// The run as a run table on the table clock of `run.timing`.
pub fn run_table(run: &RunRecord<'_>, path: &Path) -> Result<RunTable, DatasetsError> {
    let timing = run.timing;
    timing.validate(run.sample_period_s)?;
    let n = signal(run, "tau_cmd").map(<[f64]>::len).unwrap_or(0);
    let mut rng = Rng::new(run.timing_seed);
    let t = timing.table_times(n, run.sample_period_s, &mut rng);
    let mut meta = metadata(run);
    if let Some(s) = run.start_time_unix_ns {
        meta.insert("start_time_unix_ns".into(), s.to_string());
    }
    let signals = run
        .signals
        .iter()
        .map(|(n, v)| (n.to_string(), v.to_vec()))
        .collect();
    Ok(RunTable::new(t, signals, meta, path)?)
}

/// The run as MCAP topics with the per-topic timing of `run.timing`.
pub fn mcap_run(run: &RunRecord<'_>, path: &Path) -> Result<McapRun, DatasetsError> {
    let timing = run.timing;
    timing.validate(run.sample_period_s)?;
    let tau = signal(run, "tau_cmd").ok_or_else(|| DatasetsError::Write {
        run_id: run.run_id.into(),
        message: format!("{}: no tau_cmd signal", path.display()),
    })?;
    let n = tau.len();
    if let Some((name, v)) = run.signals.iter().find(|(_, v)| v.len() != n) {
        return Err(DatasetsError::Write {
            run_id: run.run_id.into(),
            message: format!(
                "{}: signal `{name}` has {} samples, tau_cmd {n}",
                path.display(),
                v.len()
            ),
        });
    }
    let ts = run.sample_period_s;
    // Offsets in f64 (exact to well below 1 ns over days), the epoch base in integers: an f64
    // of ~1.8e18 ns would round stamps to 256 ns.
    let start = run.start_time_unix_ns.unwrap_or(0);
    let offset_ns = |k: usize, rng: &mut Rng| -> i64 {
        (k as f64 * ts * 1e9 + timing.jitter_ns(ts, rng)).round() as i64
    };
    let mut rng = Rng::new(run.timing_seed);
    let topics = TopicMap::default();
    let divisor = |col: &str| match &timing.slow {
        Some(s) if s.column == col => s.divisor,
        _ => 1,
    };
    // Instants kept at a divisor, their stamps (k T + jitter) and log times (+ latency).
    let clock = |div: usize, stamped: bool, rng: &mut Rng| {
        let keep: Vec<usize> = (0..n).step_by(div).collect();
        let stamps: Vec<u64> = keep
            .iter()
            .map(|&k| start.saturating_add_signed(offset_ns(k, rng)))
            .collect();
        let logs = (stamped && timing.latency_s > 0.0).then(|| {
            stamps
                .iter()
                .map(|&s| s + (timing.latency_s * (0.5 + rng.uniform()) * 1e9).round() as u64)
                .collect::<Vec<u64>>()
        });
        (keep, stamps, logs)
    };
    let pick = |v: &[f64], keep: &[usize]| keep.iter().map(|&k| v[k]).collect::<Vec<f64>>();
    let mut series = Vec::new();
    let (_, stamps, _) = clock(1, false, &mut rng);
    series.push(TopicSeries {
        topic: topics.topic(Role::TauCmd).into(),
        stamps_ns: stamps,
        log_times_ns: None,
        data: TopicData::Float64(tau.to_vec()),
    });
    let theta = signal(run, "theta");
    let theta_dot = signal(run, "theta_dot");
    if theta.is_some() || theta_dot.is_some() {
        let (keep, stamps, logs) = clock(divisor("theta"), true, &mut rng);
        series.push(TopicSeries {
            topic: topics.topic(Role::Theta).into(),
            stamps_ns: stamps,
            log_times_ns: logs,
            data: TopicData::JointState {
                position: theta.map(|v| pick(v, &keep)),
                velocity: theta_dot.map(|v| pick(v, &keep)),
            },
        });
    }
    if let Some(f) = signal(run, "force") {
        let (keep, stamps, logs) = clock(divisor("force"), true, &mut rng);
        series.push(TopicSeries {
            topic: topics.topic(Role::Force).into(),
            stamps_ns: stamps,
            log_times_ns: logs,
            data: TopicData::WrenchStamped(pick(f, &keep)),
        });
    }
    if let Some(s) = signal(run, "strain") {
        let (keep, stamps, _) = clock(divisor("strain"), false, &mut rng);
        series.push(TopicSeries {
            topic: topics.topic(Role::Strain).into(),
            stamps_ns: stamps,
            log_times_ns: None,
            data: TopicData::Float64(pick(s, &keep)),
        });
    }
    if let Some(s) = signal(run, "f_d") {
        let (keep, stamps, _) = clock(1, false, &mut rng);
        series.push(TopicSeries {
            topic: topics.topic(Role::FD).into(),
            stamps_ns: stamps,
            log_times_ns: None,
            data: TopicData::Float64(pick(s, &keep)),
        });
    }
    let known = ["tau_cmd", "theta", "theta_dot", "force", "strain", "f_d"];
    if let Some((name, _)) = run.signals.iter().find(|(n, _)| !known.contains(n)) {
        return Err(DatasetsError::Write {
            run_id: run.run_id.into(),
            message: format!(
                "{}: signal `{name}` has no MCAP topic in run-format.md",
                path.display()
            ),
        });
    }
    // The reader derives start_time_unix_ns from the first tau_cmd sample.
    let mut meta = metadata(run);
    meta.remove("start_time_unix_ns");
    Ok(McapRun {
        metadata: meta,
        series,
    })
}

/// Writes one run file in `format` (whole or not at all, with the mode the umask asks for:
/// ingest's writers go through [`flexarm_ingest::write_atomic`]).
pub fn write_run_file(
    path: &Path,
    format: Format,
    run: &RunRecord<'_>,
) -> Result<(), DatasetsError> {
    match format {
        Format::Csv => write_csv(&run_table(run, path)?, path, &CsvWriteOptions::default())?,
        Format::Parquet | Format::Arrow => {
            // ingest's write_table picks the form by extension: make sure it agrees.
            if Format::from_path(path) != Some(format) {
                return Err(DatasetsError::BadSpec {
                    what: path.display().to_string(),
                    reason: format!("a {format:?} file must end in .{}", format.extension()),
                });
            }
            write_table(&run_table(run, path)?, path)?
        }
        Format::McapRos2 | Format::McapJson => {
            let opts = McapWriteOptions {
                encoding: if format == Format::McapJson {
                    Encoding::Json
                } else {
                    Encoding::Cdr
                },
                ..McapWriteOptions::default()
            };
            write_mcap(&mcap_run(run, path)?, path, &opts)?
        }
    }
    Ok(())
}

/// Writes each run as `<dir>/<run_id>.<ext>`.
#[derive(Debug, Clone)]
pub struct DirWriter {
    /// The folder (must exist).
    pub dir: PathBuf,
    /// The format.
    pub format: Format,
}

impl RunWriter for DirWriter {
    fn write_run(&mut self, run: &RunRecord<'_>) -> Result<PathBuf, DatasetsError> {
        let path = self
            .dir
            .join(format!("{}.{}", run.run_id, self.format.extension()));
        write_run_file(&path, self.format, run)?;
        Ok(path)
    }
}
