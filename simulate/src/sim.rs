//! One entry point for simulating a run of an [`ArmModel`] under a [`Law`].

use crate::error::{Result, SimError};
use crate::hybrid::{HybridOptions, HybridSim};
use crate::law::Law;
use crate::linear::simulate_discrete;
use crate::model::{ArmModel, Configuration};
use crate::trace::Trace;

/// Simulates `duration_s` seconds at the controller rate from rest (θ = ν = 0, light contact:
/// zero force). `contact`: the sensor is in front of the tip; otherwise free motion
/// (Appendix A). With no effects and ideal measurements this is Eq. 8 exactly (the locked
/// linear model); otherwise the hybrid simulator with default options and noise seed `seed`.
pub fn simulate(
    model: &ArmModel,
    contact: bool,
    law: &Law,
    duration_s: f64,
    seed: u64,
) -> Result<Trace> {
    if !(duration_s.is_finite() && duration_s > 0.0) {
        return Err(SimError::InvalidInput {
            what: "duration_s",
            value: duration_s,
            reason: "must be > 0",
        });
    }
    let n = (duration_s / model.sample_period_s).round() as usize + 1;
    if contact && model.sensor.is_none() {
        return Err(SimError::MissingRigData {
            rig: model.rig.clone(),
            what: "force sensor",
        });
    }
    if model.effects.is_empty() && model.measurement.is_ideal() && model.torque_offset_nm == 0.0 {
        let config = if contact {
            Configuration::Locked
        } else {
            Configuration::Free
        };
        let d = model.discretize(config, model.sample_period_s)?;
        return Ok(simulate_discrete(&d, law, n, None));
    }
    let mut sim = HybridSim::new(
        model,
        contact,
        HybridOptions {
            seed,
            ..HybridOptions::default()
        },
    )?;
    sim.run(law, n, None)
}
