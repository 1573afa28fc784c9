//! The experiments of run-format.md written by the finite-element rig: the same laws,
//! durations, seeds and metadata as [`crate::experiments::run_experiment`], simulated by
//! [`FeSim`] on a [`LinkStructure`] instead of the modal hybrid simulator.

use super::sim::{FeOptions, FeSim};
use super::LinkStructure;
use crate::error::Result;
use crate::experiments::{run_metadata, Experiment, SimulatedRun};
use crate::model::ArmModel;

/// Simulates one experiment on `structure` with the sensor, effects, measurement chain and
/// sample period of `model` (the law's feed-forward uses `model.length_m`). The metadata
/// are [`crate::experiments::run_experiment`]'s, plus `generator_model = fe`,
/// `fe_dofs` (coordinates of the structure) and `fe_substep_s` (the Newmark sub-step).
/// The measurement noise is seeded from the experiment's seed as the modal generator does.
pub fn run_experiment_fe(
    structure: &LinkStructure,
    model: &ArmModel,
    exp: &Experiment,
    run_id: &str,
    opts: FeOptions,
) -> Result<SimulatedRun> {
    let contact = exp.kind.contact() && model.sensor.is_some();
    let law = exp.law(model);
    let n = (exp.duration_s / model.sample_period_s).round() as usize + 1;
    let mut sim = FeSim::new(
        structure,
        model,
        contact,
        FeOptions {
            seed: exp.seed ^ 0x5eed,
            ..opts
        },
    )?;
    let trace = sim.run(&law, n)?;
    let mut metadata = run_metadata(model, exp, &law, run_id, contact);
    metadata.push(("generator_model".into(), "fe".into()));
    metadata.push(("fe_dofs".into(), format!("{}", structure.n_q())));
    metadata.push(("fe_substep_s".into(), format!("{:e}", sim.substep_s())));
    Ok(SimulatedRun { metadata, trace })
}
