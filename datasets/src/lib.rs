//! flexarm-datasets: synthetic "measured" campaigns whose hidden effects are known.
//!
//! A campaign is a set of runs of the experiments of run-format.md simulated on the hybrid
//! model of a rig with some effects switched on, plus a *truth* record (every parameter and
//! effect magnitude, the measurement chain, the seed and each run's settings) that is written
//! to a separate file no other command reads. Magnitudes not given in the effect spec are
//! drawn per seed; everything is deterministic per seed. Files are written through a
//! [`RunWriter`], so the run format (CSV here; Parquet/MCAP from the ingest crate) can be
//! swapped without touching the generator.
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
//!   signals are computed at `k T`, the logged `t` deviates from it.
//! - No topic at a different rate (that is a property of MCAP recordings, written by ingest).

#![warn(missing_docs)]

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
    /// A run file could not be written.
    #[error("writing run `{run_id}`: {message}")]
    Write {
        /// The run.
        run_id: String,
        /// The writer's message (names the file).
        message: String,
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

/// Where the runs go. Implemented by the binary's CSV writer and by ingest's writers.
pub trait RunWriter {
    /// Writes one run (metadata in order, columns by canonical name) and returns the path.
    fn write_run(
        &mut self,
        run_id: &str,
        metadata: &[(String, String)],
        columns: &[(&str, &[f64])],
    ) -> std::result::Result<PathBuf, String>;
}

/// One run held in memory: id, metadata, named columns.
pub type MemoryRun = (String, Vec<(String, String)>, Vec<(String, Vec<f64>)>);

/// A writer that keeps runs in memory (tests, pipelines).
#[derive(Debug, Default)]
pub struct MemoryWriter {
    /// Runs written.
    pub runs: Vec<MemoryRun>,
}

impl RunWriter for MemoryWriter {
    fn write_run(
        &mut self,
        run_id: &str,
        metadata: &[(String, String)],
        columns: &[(&str, &[f64])],
    ) -> std::result::Result<PathBuf, String> {
        self.runs.push((
            run_id.to_string(),
            metadata.to_vec(),
            columns
                .iter()
                .map(|(n, v)| (n.to_string(), v.to_vec()))
                .collect(),
        ));
        Ok(PathBuf::from(format!("memory:{run_id}")))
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
    /// Standard deviation of logged timestamp jitter in s (default 20 µs; clipped at ±T/3).
    pub jitter_s: f64,
    /// Add the measurement chain (A/D quantisation, sensor noise); default true.
    pub measurement: bool,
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
            jitter_s: 20e-6,
            measurement: true,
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
}

/// Everything that made the campaign (never read by the other commands).
#[derive(Debug, Clone, Serialize)]
pub struct Truth {
    /// Campaign seed.
    pub seed: u64,
    /// Rig name.
    pub rig: String,
    /// Effects that are on (cli.md names).
    pub effects_on: Vec<String>,
    /// Every parameter of the true model (cli.md names), SI units.
    pub params: BTreeMap<String, f64>,
    /// The full effect magnitudes.
    pub effects: Effects,
    /// The measurement chain.
    pub measurement: Measurement,
    /// Logged timestamp jitter, s.
    pub jitter_s: f64,
    /// Per run.
    pub runs: Vec<RunTruth>,
}

/// A generated campaign.
#[derive(Debug, Clone)]
pub struct Campaign {
    /// The truth record.
    pub truth: Truth,
}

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
    if !(spec.jitter_s.is_finite() && spec.jitter_s >= 0.0) {
        return Err(DatasetsError::BadSpec {
            what: "jitter_s".into(),
            reason: "must be finite and >= 0".into(),
        });
    }
    if spec.runs.iter().all(|(_, n)| *n == 0) {
        return Err(DatasetsError::BadSpec {
            what: "runs".into(),
            reason: "no runs requested".into(),
        });
    }
    let mut rng = Rng::new(spec.seed);
    let base = ArmModel::from_rig(
        &spec.rig,
        if spec.rig.modal_table.is_some() {
            ModeSource::Table
        } else {
            ModeSource::Solve
        },
        None,
    )?;
    let effects = match &spec.effects {
        Some(s) => effects_for(s, &base, &mut rng)?,
        None => Effects::default(),
    };
    let mut model = base.with_effects(&spec.rig, effects)?;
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
    let mut runs = Vec::new();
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
            let r: SimulatedRun = run_experiment(&model, &exp, &run_id, HybridOptions::default())?;
            let tr = &r.trace;
            // Logged timestamps: k T plus clock jitter, clipped so that t stays increasing.
            let clip = ts / 3.0;
            let t: Vec<f64> =
                tr.t.iter()
                    .map(|&t| {
                        if spec.jitter_s > 0.0 {
                            t + (spec.jitter_s * rng.normal()).clamp(-clip, clip)
                        } else {
                            t
                        }
                    })
                    .collect();
            let mut cols: Vec<(&str, &[f64])> = vec![
                ("t", &t),
                ("tau_cmd", &tr.tau_cmd),
                ("theta", &tr.theta),
                ("theta_dot", &tr.theta_dot),
            ];
            if !tr.force.is_empty() {
                cols.push(("force", &tr.force));
            }
            if let Some(s) = &tr.strain {
                cols.push(("strain", s));
            }
            let mut md = r.metadata.clone();
            md.push(("generator".into(), "flexarm datasets generate".into()));
            let file =
                writer
                    .write_run(&run_id, &md, &cols)
                    .map_err(|message| DatasetsError::Write {
                        run_id: run_id.clone(),
                        message,
                    })?;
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
            });
        }
    }
    let truth = Truth {
        seed: spec.seed,
        rig: spec.rig.name.clone(),
        effects_on: model
            .effects
            .names()
            .iter()
            .map(|s| s.to_string())
            .collect(),
        params: model.params().to_map(),
        effects: model.effects.clone(),
        measurement: model.measurement.clone(),
        jitter_s: spec.jitter_s,
        runs,
    };
    Ok(Campaign { truth })
}

/// Writes the truth as JSON, whole or not at all (temporary file + rename).
pub fn write_truth(truth: &Truth, path: &Path) -> std::result::Result<(), String> {
    let text =
        serde_json::to_string_pretty(truth).map_err(|e| format!("{}: {e}", path.display()))?;
    let tmp = path.with_extension(format!("tmp{}", std::process::id()));
    std::fs::write(&tmp, text).map_err(|e| format!("{}: {e}", tmp.display()))?;
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        format!("{}: {e}", path.display())
    })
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
        // Jittered timestamps stay strictly increasing; metadata present.
        let (_, md, cols) = &w.runs[0];
        let t = &cols[0].1;
        assert!(t.windows(2).all(|p| p[1] > p[0]));
        assert!(md.iter().any(|(k, v)| k == "experiment" && v == "step"));
        assert!(cols.iter().any(|(n, _)| n == "force"));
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
