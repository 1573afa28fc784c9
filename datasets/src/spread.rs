//! `--rig-spread`: the rig itself drawn per seed, so that a sweep of seeds is a sweep of
//! physical set-ups and not only of effect magnitudes (issue 30, item 5).
//!
//! Each factor is drawn log-uniformly on its range (so that halving and doubling are equally
//! likely), from a stream of its own seeded by the campaign seed: the experiments, effect
//! magnitudes, noise and logger timing of a seed are the same with and without the spread.
//!
//! | drawn | range (× the rig file's value) | through |
//! |---|---|---|
//! | bending stiffness EI | 0.5–2 (frequencies ×0.71–1.41) | `beam.youngs_modulus_pa` |
//! | sensor stiffness k_s | 0.5–2 | `sensor.stiffness_n_per_m` |
//! | hub inertia I_h | 0.8–1.25 | `hub_inertia_kg_m2` |
//! | undamped | on half the seeds (probability ½) | a named `modal_damping` is not applied |
//!
//! The drawn rig has no tabulated modal data (Table 2 is the paper's rig, not the drawn one):
//! its modes are solved from the drawn beam and hub through Eq. 2 ([`ModeSource::Solve`]).
//! On an undamped seed the `modal_damping` effect, when the effect spec names it, is switched
//! off: the structure has ζ = 0 exactly and the truth does not list the effect (a damping
//! ratio of 0 is the absence of the effect, not a magnitude of it). Without `modal_damping`
//! in the spec every seed is undamped, as without the spread.
//!
//! [`ModeSource::Solve`]: flexarm_simulate::ModeSource::Solve

use crate::DatasetsError;
use flexarm_simulate::rng::Rng;
use flexarm_simulate::Rig;
use serde::{Deserialize, Serialize};

/// Range of the factor on the beam's Young's modulus (so on EI).
pub const EI_FACTOR: (f64, f64) = (0.5, 2.0);
/// Range of the factor on the sensor stiffness.
pub const SENSOR_STIFFNESS_FACTOR: (f64, f64) = (0.5, 2.0);
/// Range of the factor on the hub inertia.
pub const HUB_INERTIA_FACTOR: (f64, f64) = (0.8, 1.25);
/// Probability that a seed's rig is undamped.
pub const UNDAMPED_PROBABILITY: f64 = 0.5;

/// Salt of the spread's own random stream ("rigsprd" in ASCII): keeps the campaign stream
/// (effects, experiments, noise, timing) untouched by the spread.
const STREAM_SALT: u64 = 0x0072_6967_7370_7264;

/// The drawn rig as the truth records it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RigDrawn {
    /// Young's modulus of the drawn beam in Pa (`None`: the rig has no beam).
    pub youngs_modulus_pa: Option<f64>,
    /// Its factor on the rig file's value (EI scales alike; the frequencies as its root).
    pub ei_factor: f64,
    /// Sensor stiffness k_s of the drawn rig in N/m (`None`: the rig has no sensor).
    pub sensor_stiffness_n_per_m: Option<f64>,
    /// Its factor on the rig file's value.
    pub sensor_stiffness_factor: f64,
    /// Hub inertia I_h of the drawn rig in kg·m².
    pub hub_inertia_kg_m2: f64,
    /// Its factor on the rig file's value.
    pub hub_inertia_factor: f64,
    /// True on an undamped seed: a named `modal_damping` was not applied (ζ = 0).
    pub undamped: bool,
}

/// `exp(U(ln lo, ln hi))`.
fn log_uniform(rng: &mut Rng, (lo, hi): (f64, f64)) -> f64 {
    rng.range(lo.ln(), hi.ln()).exp()
}

/// Draws the rig of campaign seed `seed` from `rig` (see the module docs). The result is
/// validated like a rig file; its name stays the rig's (runs name the rig they belong to).
pub fn draw_rig(rig: &Rig, seed: u64) -> Result<(Rig, RigDrawn), DatasetsError> {
    let mut rng = Rng::new(seed ^ STREAM_SALT);
    // Every factor is drawn whether or not the rig has the part, so that one rig file's
    // draws do not depend on another's parts.
    let ei_factor = log_uniform(&mut rng, EI_FACTOR);
    let sensor_stiffness_factor = log_uniform(&mut rng, SENSOR_STIFFNESS_FACTOR);
    let hub_inertia_factor = log_uniform(&mut rng, HUB_INERTIA_FACTOR);
    let undamped = rng.uniform() < UNDAMPED_PROBABILITY;
    let mut drawn = rig.clone();
    drawn.modal_table = None;
    drawn.hub_inertia_kg_m2 *= hub_inertia_factor;
    if let Some(b) = drawn.beam.as_mut() {
        b.youngs_modulus_pa *= ei_factor;
    }
    if let Some(s) = drawn.sensor.as_mut() {
        s.stiffness_n_per_m *= sensor_stiffness_factor;
    }
    drawn.validate(&format!(
        "{} (drawn by --rig-spread, seed {seed})",
        rig.name
    ))?;
    let record = RigDrawn {
        youngs_modulus_pa: drawn.beam.as_ref().map(|b| b.youngs_modulus_pa),
        ei_factor,
        sensor_stiffness_n_per_m: drawn.sensor.as_ref().map(|s| s.stiffness_n_per_m),
        sensor_stiffness_factor,
        hub_inertia_kg_m2: drawn.hub_inertia_kg_m2,
        hub_inertia_factor,
        undamped,
    };
    Ok((drawn, record))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_drawn_rig_carries_the_recorded_factors_and_no_table() {
        let paper = Rig::paper();
        let (r, d) = draw_rig(&paper, 5).unwrap();
        assert!(r.modal_table.is_none());
        let b0 = paper.beam.as_ref().unwrap();
        let b = r.beam.as_ref().unwrap();
        assert_eq!(b.youngs_modulus_pa, b0.youngs_modulus_pa * d.ei_factor);
        assert_eq!(d.youngs_modulus_pa, Some(b.youngs_modulus_pa));
        assert_eq!(
            r.sensor.as_ref().unwrap().stiffness_n_per_m,
            paper.sensor.as_ref().unwrap().stiffness_n_per_m * d.sensor_stiffness_factor
        );
        assert_eq!(
            r.hub_inertia_kg_m2,
            paper.hub_inertia_kg_m2 * d.hub_inertia_factor
        );
        // Everything else as in the file.
        assert_eq!(b.length_m, b0.length_m);
        assert_eq!(r.signal_chain, paper.signal_chain);
        assert_eq!(draw_rig(&paper, 5).unwrap().1, d);
        assert_ne!(draw_rig(&paper, 6).unwrap().1, d);
    }

    #[test]
    fn a_rig_without_beam_or_sensor_draws_its_hub() {
        let (r, d) = draw_rig(&Rig::rigid(), 3).unwrap();
        assert!(d.youngs_modulus_pa.is_none() && d.sensor_stiffness_n_per_m.is_none());
        assert_eq!(
            r.hub_inertia_kg_m2,
            Rig::rigid().hub_inertia_kg_m2 * d.hub_inertia_factor
        );
    }
}
