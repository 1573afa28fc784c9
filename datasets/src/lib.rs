//! flexarm-datasets: synthetic "measured" campaigns whose hidden effects are known.
//!
//! A campaign is a set of runs of the experiments of run-format.md simulated on the hybrid
//! model of a rig with some effects switched on, plus a *truth* record (every parameter and
//! effect magnitude, the measurement chain, the logger timing, the seed and each run's
//! settings) that is written to a separate file no other command reads. Magnitudes not given
//! in the effect spec are drawn per seed; everything is deterministic per seed (same seed,
//! same bytes). Runs are handed to a [`RunWriter`]; [`DirWriter`] writes them through the
//! ingest crate's writers as CSV, Parquet, Arrow IPC or MCAP (ROS 2 CDR or JSON messages,
//! chunked, zstd, the `flexarm.run` metadata record), with the logger timing of
//! [`LoggerTiming`]: jittered time stamps and one topic at a different rate.
//!
//! Two simulators can write the runs ([`generator`]): the modal hybrid simulator (default:
//! the model the fitter fits) or the finite-element link of `flexarm_simulate::fe`
//! (`--generator fe`: every mode of the mesh, the hub on the beam's root slope), with the
//! same experiments, files and timing per seed; the truth then records what the FE is in
//! the fitter's terms (Eq. 2's frequencies, `hub_root_coupling`, the third mode where
//! [`third_mode`] finds it above the noise). [`spread`] draws the rig itself per seed
//! (`--rig-spread`). `docs/datasets.md` has the measured figures.
//!
//! ```
//! use flexarm_datasets::{generate, CampaignSpec, MemoryWriter};
//! use flexarm_simulate::Rig;
//! let mut spec = CampaignSpec::new(Rig::paper(), Some("joint_friction:static=0.1".into()), 7);
//! spec.runs = vec![(flexarm_simulate::experiments::ExperimentKind::Step, 1)];
//! let mut w = MemoryWriter::default();
//! let c = generate(&spec, &mut w).unwrap();
//! assert_eq!(c.truth.params["friction_static_nm"], 0.1);
//! assert_eq!(w.runs.len(), 1);
//! ```
//!
//! # Limitations
//! - Runs share one rig and one set of effect magnitudes (a campaign is one physical set-up).
//! - Timestamp jitter models a logger's clock, not sampling-instant jitter of the controller:
//!   signals are computed at `k T`, the logged times deviate from it.
//! - No dropped or reordered messages: every instant of every topic is written.
//! - The slower topic exists only in MCAP (a table has one clock).
//! - The FE generator's truth names only what the contract can name: the third mode
//!   (`mode3_hz`), not the fourth and higher ones the FE also has.

#![warn(missing_docs)]

pub mod generator;
pub mod output;
pub mod spread;
pub mod third_mode;

pub use generator::{FeTruth, Generator, ThirdModeTest, DEFAULT_FE_ELEMENTS};
pub use output::{write_run_file, DirWriter, Format, LoggerTiming, SlowSignal};
pub use spread::{draw_rig, RigDrawn};

use flexarm_simulate::experiments::{run_experiment, Experiment, ExperimentKind, SimulatedRun};
use flexarm_simulate::hybrid::HybridOptions;
use flexarm_simulate::rng::Rng;
use flexarm_simulate::{ArmModel, Effects, Measurement, ModeSource, Rig, SimError};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Errors of campaign generation.
#[derive(Debug, thiserror::Error)]
pub enum DatasetsError {
    /// The model could not be built or simulated.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// A run file could not be written (the ingest error names the file).
    #[error(transparent)]
    Ingest(#[from] flexarm_ingest::IngestError),
    /// A run could not be written.
    #[error("writing run `{run_id}`: {message}")]
    Write {
        /// The run.
        run_id: String,
        /// What went wrong (names the file).
        message: String,
    },
    /// The campaign folder could not be created or moved into place.
    #[error("{path}: {action}: {source}")]
    Io {
        /// The folder or file.
        path: PathBuf,
        /// What was being done.
        action: &'static str,
        /// The OS error.
        source: std::io::Error,
    },
    /// A campaign setting is invalid.
    #[error("invalid campaign setting `{what}`: {reason}")]
    BadSpec {
        /// Which setting.
        what: String,
        /// Why.
        reason: String,
    },
}

/// One simulated run as handed to a writer: every signal at the controller instants `k T`.
#[derive(Debug, Clone, Copy)]
pub struct RunRecord<'a> {
    /// Run id (unique in the campaign; the file stem).
    pub run_id: &'a str,
    /// Metadata of run-format.md, in order.
    pub metadata: &'a [(String, String)],
    /// Controller sample period T, s.
    pub sample_period_s: f64,
    /// Signals by canonical column (`tau_cmd`, `theta`, ...), no `t`: value `k` is at `k T`.
    pub signals: &'a [(&'a str, &'a [f64])],
    /// Absolute time of `k = 0`, ns since the epoch (`None`: 0, and no metadata key).
    pub start_time_unix_ns: Option<u64>,
    /// How the logger times the samples.
    pub timing: &'a LoggerTiming,
    /// Seed of the timing draws.
    pub timing_seed: u64,
}

/// Where the runs go ([`DirWriter`] for files, [`MemoryWriter`] for tests and pipelines).
pub trait RunWriter {
    /// Writes one run and returns where it went.
    fn write_run(&mut self, run: &RunRecord<'_>) -> Result<PathBuf, DatasetsError>;
}

/// One run held in memory (an owned [`RunRecord`]).
#[derive(Debug, Clone, PartialEq)]
pub struct MemoryRun {
    /// Run id.
    pub run_id: String,
    /// Metadata in order.
    pub metadata: Vec<(String, String)>,
    /// T, s.
    pub sample_period_s: f64,
    /// Signals at `k T`, by column.
    pub signals: Vec<(String, Vec<f64>)>,
    /// Absolute time of `k = 0`, ns.
    pub start_time_unix_ns: Option<u64>,
    /// Logger timing.
    pub timing: LoggerTiming,
    /// Seed of the timing draws.
    pub timing_seed: u64,
}

impl MemoryRun {
    /// A signal by column.
    pub fn signal(&self, name: &str) -> Option<&[f64]> {
        self.signals
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, v)| v.as_slice())
    }

    /// A metadata value by key.
    pub fn meta(&self, key: &str) -> Option<&str> {
        self.metadata
            .iter()
            .find(|(k, _)| k == key)
            .map(|(_, v)| v.as_str())
    }
}

impl From<&RunRecord<'_>> for MemoryRun {
    fn from(r: &RunRecord<'_>) -> MemoryRun {
        MemoryRun {
            run_id: r.run_id.to_string(),
            metadata: r.metadata.to_vec(),
            sample_period_s: r.sample_period_s,
            signals: r
                .signals
                .iter()
                .map(|(n, v)| (n.to_string(), v.to_vec()))
                .collect(),
            start_time_unix_ns: r.start_time_unix_ns,
            timing: r.timing.clone(),
            timing_seed: r.timing_seed,
        }
    }
}

/// A writer that keeps runs in memory (tests, pipelines).
#[derive(Debug, Default)]
pub struct MemoryWriter {
    /// Runs written.
    pub runs: Vec<MemoryRun>,
}

impl RunWriter for MemoryWriter {
    fn write_run(&mut self, run: &RunRecord<'_>) -> Result<PathBuf, DatasetsError> {
        self.runs.push(MemoryRun::from(run));
        Ok(PathBuf::from(format!("memory:{}", run.run_id)))
    }
}

/// What to generate.
#[derive(Debug, Clone)]
pub struct CampaignSpec {
    /// The rig.
    pub rig: Rig,
    /// Effects spec (`--effects`); magnitudes not given are drawn per seed.
    pub effects: Option<String>,
    /// Seed: magnitudes, excitations, gains, noise and jitter follow from it.
    pub seed: u64,
    /// Experiments and how many runs of each.
    pub runs: Vec<(ExperimentKind, usize)>,
    /// Logger timing (default [`LoggerTiming::campaign`]: 20 µs jitter, strain at half rate;
    /// a slow `strain` on a rig without a strain gauge becomes a slow `theta`).
    pub timing: LoggerTiming,
    /// Add the measurement chain (A/D quantisation, sensor noise); default true.
    pub measurement: bool,
    /// Draw the rig itself from the seed ([`spread`]; `--rig-spread`); default false.
    pub rig_spread: bool,
    /// The simulator that writes the runs ([`generator`]; default the modal one).
    pub generator: Generator,
}

impl CampaignSpec {
    /// Defaults: 2 free_random, 1 torque_ramp, 2 step, 3 closed_loop, 1 open_then_closed.
    pub fn new(rig: Rig, effects: Option<String>, seed: u64) -> CampaignSpec {
        CampaignSpec {
            rig,
            effects,
            seed,
            runs: vec![
                (ExperimentKind::FreeRandom, 2),
                (ExperimentKind::TorqueRamp, 1),
                (ExperimentKind::Step, 2),
                (ExperimentKind::ClosedLoop, 3),
                (ExperimentKind::OpenThenClosed, 1),
            ],
            timing: LoggerTiming::campaign(),
            measurement: true,
            rig_spread: false,
            generator: Generator::Modal,
        }
    }

    /// Parses `step:2,closed_loop:3` (kind or kind:count).
    pub fn parse_runs(
        text: &str,
    ) -> std::result::Result<Vec<(ExperimentKind, usize)>, DatasetsError> {
        let mut out = Vec::new();
        for item in text.split(',').map(str::trim).filter(|s| !s.is_empty()) {
            let (name, count) = match item.split_once(':') {
                Some((n, c)) => (
                    n,
                    c.parse::<usize>().map_err(|_| DatasetsError::BadSpec {
                        what: format!("runs `{item}`"),
                        reason: "count is not a whole number".into(),
                    })?,
                ),
                None => (item, 1),
            };
            let kind = ExperimentKind::all().into_iter().find(|k| k.as_str() == name).ok_or_else(|| {
                DatasetsError::BadSpec {
                    what: format!("runs `{item}`"),
                    reason: "unknown experiment (free_random, torque_ramp, step, closed_loop, open_then_closed)".into(),
                }
            })?;
            out.push((kind, count));
        }
        Ok(out)
    }
}

/// One run's settings in the truth record.
#[derive(Debug, Clone, Serialize)]
pub struct RunTruth {
    /// Run id.
    pub run_id: String,
    /// Where it was written.
    pub file: String,
    /// The experiment's full settings (gains, excitation, seed).
    pub experiment: Experiment,
    /// Impacts during the run.
    pub impacts: usize,
    /// Samples with the tip off the sensor.
    pub samples_out_of_contact: usize,
    /// Absolute time of the first command instant, ns since the epoch.
    pub start_time_unix_ns: u64,
    /// Seed of the logger-timing draws.
    pub timing_seed: u64,
}

/// Everything that made the campaign (never read by the other commands).
#[derive(Debug, Clone, Serialize)]
pub struct Truth {
    /// Campaign seed.
    pub seed: u64,
    /// Rig name.
    pub rig: String,
    /// The simulator that wrote the runs: `modal` or `fe`.
    pub generator: &'static str,
    /// The finite-element rig (`generator = fe` only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fe: Option<FeTruth>,
    /// Effects that are on (cli.md names).
    pub effects_on: Vec<String>,
    /// Every parameter of the true model (cli.md names), SI units.
    pub params: BTreeMap<String, f64>,
    /// The full effect magnitudes.
    pub effects: Effects,
    /// The measurement chain.
    pub measurement: Measurement,
    /// Logger timing (jitter, latency, the slower signal) as applied.
    pub timing: LoggerTiming,
    /// The rig drawn by `--rig-spread` (absent without it: the rig is the named one).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rig_drawn: Option<RigDrawn>,
    /// Per run.
    pub runs: Vec<RunTruth>,
}

/// A generated campaign.
#[derive(Debug, Clone)]
pub struct Campaign {
    /// The truth record.
    pub truth: Truth,
}

/// 2026-01-01T00:00:00Z in ns since the epoch (before 2038: ROS 2 `Time.sec` is an `i32`).
const START_2026_UNIX_NS: u64 = 1_767_225_600_000_000_000;

/// Draws the magnitudes the spec leaves open, then applies the given ones.
fn effects_for(spec: &str, model: &ArmModel, rng: &mut Rng) -> Result<Effects, DatasetsError> {
    let mut e = Effects::default();
    let bad = |reason: String| {
        DatasetsError::Sim(SimError::BadEffect {
            spec: spec.to_string(),
            reason,
        })
    };
    for (name, pairs) in Effects::parse_items(spec)? {
        e.switch_on(
            name,
            model.n_modes(),
            model.rig_filter_hz,
            model.rig_torque_limit_nm,
        );
        // Random magnitudes per seed, in ranges around the paper's reports.
        match name {
            "contact_separation" => {
                let c = e.contact_separation.as_mut().unwrap();
                c.gap_m = if rng.uniform() < 0.5 {
                    0.0
                } else {
                    rng.range(0.0, 50e-6)
                };
                c.restitution = rng.range(0.1, 0.6);
                c.sensor_zeta = rng.range(0.01, 0.05);
            }
            "joint_friction" => {
                let f = e.joint_friction.as_mut().unwrap();
                f.static_nm = rng.range(0.05, 0.15);
                f.coulomb_nm = f.static_nm * rng.range(0.6, 0.95);
                f.viscous_nms = rng.range(0.0, 0.005);
            }
            "modal_damping" => {
                for z in e.modal_damping.as_mut().unwrap().iter_mut() {
                    *z = rng.range(0.005, 0.03);
                }
            }
            "actuation_delay" => e.actuation_delay_s = Some(rng.range(0.5e-3, 3e-3)),
            "sensor_filter" => {
                e.sensor_filter.as_mut().unwrap().cutoff_hz = rng.range(800.0, 2000.0)
            }
            "torque_saturation" => e.torque_saturation_nm = Some(rng.range(1.5, 7.5)),
            _ => {}
        }
        for (k, x) in pairs {
            e.set(name, &k, x)
                .map_err(|r| bad(format!("{name}: {r}")))?;
        }
        if name == "joint_friction" {
            // A given breakaway below the drawn Coulomb level: keep the draw's ratio.
            let f = e.joint_friction.as_mut().unwrap();
            if f.coulomb_nm > f.static_nm {
                f.coulomb_nm = 0.8 * f.static_nm;
            }
        }
    }
    e.validate().map_err(bad)?;
    Ok(e)
}

/// Generates a campaign: the true model, every run through `writer`, and the truth.
pub fn generate(
    spec: &CampaignSpec,
    writer: &mut dyn RunWriter,
) -> Result<Campaign, DatasetsError> {
    if spec.runs.iter().all(|(_, n)| *n == 0) {
        return Err(DatasetsError::BadSpec {
            what: "runs".into(),
            reason: "no runs requested".into(),
        });
    }
    spec.generator
        .validate(&spec.rig, &spec.rig.name, spec.effects.as_deref())?;
    let (rig, rig_drawn) = if spec.rig_spread {
        let (r, d) = spread::draw_rig(&spec.rig, spec.seed)?;
        (r, Some(d))
    } else {
        (spec.rig.clone(), None)
    };
    let fe = match spec.generator {
        Generator::Modal => None,
        Generator::Fe { elements, modes } => Some(generator::FeRig::new(&rig, elements, modes)?),
    };
    let mut rng = Rng::new(spec.seed);
    // The FE's truth is Eq. 2 solved exactly for its rig (what its free frequencies
    // converge to), never a table.
    let base = ArmModel::from_rig(
        &rig,
        if rig.modal_table.is_some() && fe.is_none() {
            ModeSource::Table
        } else {
            ModeSource::Solve
        },
        None,
    )?;
    let mut effects = match &spec.effects {
        Some(s) => effects_for(s, &base, &mut rng)?,
        None => Effects::default(),
    };
    if rig_drawn.as_ref().is_some_and(|d| d.undamped) {
        // Drawn after the magnitudes, so that the campaign stream is the same either way.
        effects.modal_damping = None;
    }
    let mut model = base.with_effects(&rig, effects)?;
    if spec.measurement {
        model.measurement = Measurement {
            quantize: model.chain.is_some(),
            force_noise_n: rng.range(0.002, 0.01),
            theta_noise_rad: 0.0,
            theta_dot_noise_rad_s: rng.range(0.0, 0.02),
            strain_noise: rng.range(0.0, 2e-7),
        };
    }
    let ts = model.sample_period_s;
    let mut timing = spec.timing.clone();
    if let Some(slow) = timing.slow.as_mut() {
        if slow.column == "strain" && model.strain_gain.is_none() {
            slow.column = "theta".into();
        }
    }
    timing.validate(ts)?;
    // Runs ten minutes apart from a whole second within the first day of 2026 (UTC).
    let campaign_start_ns =
        START_2026_UNIX_NS + (rng.uniform() * 86_400.0).floor() as u64 * 1_000_000_000;
    let mut runs = Vec::new();
    // What the third-mode test replays: each run's experiment and logged channels.
    let mut logged: Vec<(String, Experiment, Vec<&'static str>)> = Vec::new();
    for (kind, count) in &spec.runs {
        for i in 0..*count {
            let mut exp = Experiment::new(*kind);
            exp.seed = rng.next_u64();
            match kind {
                ExperimentKind::FreeRandom => exp.noise_std_nm = rng.range(0.1, 0.3),
                ExperimentKind::Step => exp.torque_nm = rng.range(0.5, 1.2),
                ExperimentKind::ClosedLoop => {
                    exp.kf = rng.range(0.01, 0.06);
                    exp.kv = rng.range(0.03, 0.08);
                    exp.fd = rng.range(0.3, 2.0);
                }
                ExperimentKind::OpenThenClosed => {
                    exp.kf = rng.range(0.01, 0.05);
                    exp.fd = rng.range(0.5, 1.5);
                }
                ExperimentKind::TorqueRamp => exp.torque_nm = rng.range(0.12, 0.25),
            }
            let run_id = format!("{}-{:02}", kind.as_str(), i + 1);
            let r: SimulatedRun = match &fe {
                None => run_experiment(&model, &exp, &run_id, HybridOptions::default())?,
                Some(fe) => fe.run(&model, &exp, &run_id)?,
            };
            let tr = &r.trace;
            let mut signals: Vec<(&str, &[f64])> = vec![
                ("tau_cmd", &tr.tau_cmd),
                ("theta", &tr.theta),
                ("theta_dot", &tr.theta_dot),
            ];
            if !tr.force.is_empty() {
                signals.push(("force", &tr.force));
            }
            if let Some(s) = &tr.strain {
                signals.push(("strain", s));
            }
            let mut md = r.metadata.clone();
            md.push(("generator".into(), "flexarm datasets generate".into()));
            if let Some(fe) = &fe {
                // Beside the simulator's own `generator_model = fe`, `fe_dofs`, `fe_substep_s`.
                md.push(("fe_elements".into(), fe.elements.to_string()));
                md.push((
                    "fe_modes".into(),
                    fe.modes.map_or("full".into(), |k| k.to_string()),
                ));
                logged.push((
                    run_id.clone(),
                    exp.clone(),
                    signals
                        .iter()
                        .map(|(n, _)| *n)
                        .filter(|n| *n != "tau_cmd")
                        .collect(),
                ));
            }
            let start_time_unix_ns = campaign_start_ns + runs.len() as u64 * 600_000_000_000;
            let timing_seed = rng.next_u64();
            let record = RunRecord {
                run_id: &run_id,
                metadata: &md,
                sample_period_s: ts,
                signals: &signals,
                start_time_unix_ns: Some(start_time_unix_ns),
                timing: &timing,
                timing_seed,
            };
            let file = writer.write_run(&record)?;
            runs.push(RunTruth {
                run_id,
                file: file.display().to_string(),
                experiment: exp,
                impacts: tr.impacts,
                samples_out_of_contact: tr
                    .in_contact
                    .as_ref()
                    .map(|c| c.iter().filter(|&&c| !c).count())
                    .unwrap_or(0),
                start_time_unix_ns,
                timing_seed,
            });
        }
    }
    let (model, fe_truth) = match &fe {
        None => (model, None),
        Some(fe) => {
            let (free_hz, locked_hz) = fe.frequencies(&model)?;
            let third_mode = fe.third_mode_test(&model, &logged)?;
            // The truth in the fitter's terms: the consistent formulation always (the FE
            // turns the hub with the root slope), Eq. 2's third mode where the data show it.
            let mut e = model.effects.clone();
            e.hub_root_coupling = true;
            e.unmodeled_modes = usize::from(third_mode.shows);
            let mut truth_model = base.with_effects(&rig, e)?;
            truth_model.measurement = model.measurement.clone();
            let t = FeTruth {
                elements: fe.elements,
                fe_modes: fe.modes,
                free_hz,
                locked_hz,
                third_mode,
            };
            (truth_model, Some(t))
        }
    };
    let truth = Truth {
        seed: spec.seed,
        rig: spec.rig.name.clone(),
        generator: spec.generator.name(),
        fe: fe_truth,
        effects_on: model
            .effects
            .names()
            .iter()
            .map(|s| s.to_string())
            .collect(),
        params: model.params().to_map(),
        effects: model.effects.clone(),
        measurement: model.measurement.clone(),
        timing,
        rig_drawn,
        runs,
    };
    Ok(Campaign { truth })
}

/// Generates a campaign into the folder `out` in `format`, whole or not at all: the runs go
/// to a temporary sibling folder that is renamed to `out` at the end (`out` must not exist or
/// be empty). The truth's file names are those under `out`. The truth itself is not written
/// (see [`write_truth`]; it belongs outside the folder).
pub fn write_campaign_dir(
    spec: &CampaignSpec,
    out: &Path,
    format: Format,
) -> Result<Campaign, DatasetsError> {
    let io = |path: &Path, action: &'static str| {
        let path = path.to_path_buf();
        move |source| DatasetsError::Io {
            path,
            action,
            source,
        }
    };
    if out.exists() {
        let mut entries = std::fs::read_dir(out).map_err(io(out, "read folder"))?;
        if entries.next().is_some() {
            return Err(DatasetsError::BadSpec {
                what: out.display().to_string(),
                reason: "exists and is not empty; choose a new folder".into(),
            });
        }
    }
    // The runs go to a temporary sibling folder (mode 0o777 masked by the umask), which is
    // removed on any error and renamed onto `out` when complete.
    let staged = flexarm_ingest::StagedDir::new(out)?;
    let mut w = DirWriter {
        dir: staged.path().to_path_buf(),
        format,
    };
    let mut campaign = generate(spec, &mut w)?;
    staged.commit()?;
    for r in campaign.truth.runs.iter_mut() {
        if let Some(f) = Path::new(&r.file).file_name() {
            r.file = out.join(f).display().to_string();
        }
    }
    Ok(campaign)
}

/// Writes the truth as JSON, whole or not at all (temporary file + rename).
pub fn write_truth(truth: &Truth, path: &Path) -> Result<(), DatasetsError> {
    let text = serde_json::to_string_pretty(truth).map_err(|e| DatasetsError::Write {
        run_id: "truth".into(),
        message: format!("{}: {e}", path.display()),
    })?;
    flexarm_ingest::write_bytes_atomic(path, text.as_bytes())?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn small(seed: u64, effects: Option<&str>) -> (Campaign, MemoryWriter) {
        let mut spec = CampaignSpec::new(Rig::paper(), effects.map(String::from), seed);
        spec.runs = vec![(ExperimentKind::Step, 1), (ExperimentKind::ClosedLoop, 1)];
        let mut w = MemoryWriter::default();
        (generate(&spec, &mut w).unwrap(), w)
    }

    #[test]
    fn deterministic_per_seed_and_different_across_seeds() {
        let (a, wa) = small(7, Some("contact_separation,joint_friction"));
        let (b, wb) = small(7, Some("contact_separation,joint_friction"));
        let (c, _) = small(8, Some("contact_separation,joint_friction"));
        assert_eq!(wa.runs, wb.runs);
        assert_eq!(a.truth.params, b.truth.params);
        assert_ne!(
            a.truth.params["friction_static_nm"],
            c.truth.params["friction_static_nm"]
        );
    }

    #[test]
    fn given_magnitudes_are_kept_and_drawn_ones_in_range() {
        let (c, w) = small(3, Some("joint_friction:static=0.09,contact_separation"));
        assert_eq!(c.truth.params["friction_static_nm"], 0.09);
        let e = c.truth.params["contact_restitution"];
        assert!((0.1..0.6).contains(&e));
        assert_eq!(
            c.truth.effects_on,
            vec!["contact_separation", "joint_friction"]
        );
        // Metadata and signals present, all of one length.
        let r = &w.runs[0];
        assert_eq!(r.meta("experiment"), Some("step"));
        let n = r.signal("tau_cmd").unwrap().len();
        assert!(n > 100);
        assert!(r.signals.iter().all(|(_, v)| v.len() == n));
        assert!(r.signal("force").is_some() && r.signal("strain").is_some());
        // Runs ten minutes apart, stamps within 2026 (and before 2038 for ROS 2 Time).
        let d = w.runs[1].start_time_unix_ns.unwrap() - r.start_time_unix_ns.unwrap();
        assert_eq!(d, 600_000_000_000);
        assert!(r.start_time_unix_ns.unwrap() >= START_2026_UNIX_NS);
    }

    #[test]
    fn logger_timing_is_checked() {
        let mut spec = CampaignSpec::new(Rig::paper(), None, 1);
        spec.runs = vec![(ExperimentKind::Step, 1)];
        spec.timing.slow.as_mut().unwrap().divisor = 4;
        let e = generate(&spec, &mut MemoryWriter::default()).unwrap_err();
        assert!(e.to_string().contains("divisor"), "{e}");
        spec.timing = LoggerTiming::campaign();
        spec.timing.latency_s = 0.6e-3;
        assert!(generate(&spec, &mut MemoryWriter::default()).is_err());
        spec.timing = LoggerTiming::campaign();
        spec.timing.jitter_s = f64::NAN;
        assert!(generate(&spec, &mut MemoryWriter::default()).is_err());
    }

    #[test]
    fn table_times_start_at_zero_increase_and_stay_within_the_clip() {
        let timing = LoggerTiming {
            jitter_s: 1.0, // absurd: every draw is clipped at T/5
            ..LoggerTiming::campaign()
        };
        let t = timing.table_times(1000, 1e-3, &mut Rng::new(3));
        assert_eq!(t[0], 0.0);
        assert!(t.windows(2).all(|w| w[1] > w[0]));
        for (k, x) in t.iter().enumerate() {
            assert!((x - k as f64 * 1e-3).abs() <= 0.4e-3 + 1e-12);
        }
        assert!(t
            .iter()
            .enumerate()
            .any(|(k, x)| (x - k as f64 * 1e-3).abs() > 0.1e-3));
    }

    #[test]
    fn bad_runs_spec_is_refused() {
        assert!(CampaignSpec::parse_runs("step:2,closed_loop:x").is_err());
        assert!(CampaignSpec::parse_runs("jump").is_err());
        assert_eq!(
            CampaignSpec::parse_runs("step:2,closed_loop")
                .unwrap()
                .len(),
            2
        );
    }
}
