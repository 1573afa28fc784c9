//! Which simulator writes a campaign's runs: the modal hybrid simulator (the model the fitter
//! fits: the default) or the finite-element link (`--generator fe`, issue 30 item 5), a
//! physically richer rig whose runs the fitter does not fit by construction.
//!
//! The FE generator writes the same experiments (same seed: same gains, excitations, noise
//! seeds, effect magnitudes), formats, logger timing and metadata as the modal one, plus the
//! keys `generator_model = fe`, `fe_dofs`, `fe_substep_s` (the simulator's) and
//! `fe_elements`, `fe_modes` (`full` or K). Its runs come from
//! `flexarm_simulate::fe`: the beam in N Hermite elements clamped to the hub (every mode of
//! the mesh, or the hub's rigid rotation and the K lowest flexible free modes with
//! `--fe-modes K`), contact with the sensor in physical coordinates. Its truth speaks the
//! contract's names in the sense the fitter's models have them:
//!
//! - `mode_i_hz` is ω_i/2π of Eq. 2 solved exactly for the (drawn) rig, what the FE's free
//!   frequencies converge to as N grows (the paper's Table 2 is not used);
//! - `effects_on` always lists `hub_root_coupling` (the FE turns the hub with the beam's root
//!   slope; the paper's baseline does not), and lists `unmodeled_mode`, with `mode3_hz` and
//!   its damping, where the third mode shows in the logged signals above their noise
//!   ([`crate::third_mode`]).

use crate::third_mode::{self, ChannelShare};
use crate::DatasetsError;
use flexarm_simulate::experiments::{Experiment, SimulatedRun};
use flexarm_simulate::fe::experiment::run_experiment_fe;
use flexarm_simulate::fe::sim::FeOptions;
use flexarm_simulate::fe::{FeLink, LinkStructure};
use flexarm_simulate::{ArmModel, Effects, Measurement, Rig};
use serde::{Deserialize, Serialize};

/// Default number of finite elements (`--fe-elements`).
pub const DEFAULT_FE_ELEMENTS: usize = 12;

/// The simulator that writes the runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Generator {
    /// The modal hybrid simulator (`flexarm_simulate::hybrid`) on the rig's modal model.
    #[default]
    Modal,
    /// The finite-element link.
    Fe {
        /// Number of beam elements N (≥ 2).
        elements: usize,
        /// Flexible free modes kept with the hub's rigid rotation (≥ 1); `None`: every mode
        /// of the mesh (the full FE).
        modes: Option<usize>,
    },
}

impl Generator {
    /// `modal` or `fe` (the `--generator` value).
    pub fn name(&self) -> &'static str {
        match self {
            Generator::Modal => "modal",
            Generator::Fe { .. } => "fe",
        }
    }

    /// Checks the settings against the rig and the effect spec before anything is simulated:
    /// N ≥ 2, K ≥ 1 and at most the mesh's 2N flexible modes, a rig with a beam, and no
    /// `unmodeled_mode` in the spec (the FE has every mode; whether the third shows is the
    /// generator's finding, [`crate::third_mode`]; fewer with `--fe-modes`). `rig_origin`
    /// names the rig as the user gave it (a built-in name or a file's path).
    pub fn validate(
        &self,
        rig: &Rig,
        rig_origin: &str,
        effects: Option<&str>,
    ) -> Result<(), DatasetsError> {
        let Generator::Fe { elements, modes } = *self else {
            return Ok(());
        };
        let bad = |what: &str, reason: String| DatasetsError::BadSpec {
            what: what.into(),
            reason,
        };
        if elements < 2 {
            return Err(bad(
                "--fe-elements",
                format!("{elements}: the finite-element link needs at least 2 elements"),
            ));
        }
        if let Some(k) = modes {
            if k < 1 {
                return Err(bad(
                    "--fe-modes",
                    "0: keep at least one flexible mode (leave the option out for the full FE)"
                        .into(),
                ));
            }
            if k > 2 * elements {
                return Err(bad(
                    "--fe-modes",
                    format!(
                        "{k}: the link of {elements} elements has only {} flexible modes",
                        2 * elements
                    ),
                ));
            }
        }
        if rig.beam.is_none() {
            return Err(bad(
                &format!("--rig {rig_origin}"),
                format!(
                    "rig `{}` has no [beam] (length_m, width_m, thickness_m, mass_kg, \
                     youngs_modulus_pa): the finite-element generator needs the beam's data",
                    rig.name
                ),
            ));
        }
        if let Some(spec) = effects {
            if Effects::parse_items(spec)?
                .iter()
                .any(|(n, _)| *n == "unmodeled_mode")
            {
                return Err(bad(
                    "--effects",
                    "`unmodeled_mode` with --generator fe: the finite-element link has every \
                     mode of its mesh and the truth names the third where the data show it \
                     (use --fe-modes K to keep K flexible modes)"
                        .into(),
                ));
            }
        }
        Ok(())
    }
}

/// What the truth records of the FE generator.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FeTruth {
    /// Number of elements N.
    pub elements: usize,
    /// Flexible modes kept (`null`: the full FE, all 2N).
    pub fe_modes: Option<usize>,
    /// Free-motion frequencies of the simulated structure in Hz, rigid rotation left out
    /// (the first four, or all it has).
    pub free_hz: Vec<f64>,
    /// Its locked-contact frequencies in Hz (sensor mass and spring on the tip; empty
    /// without a sensor), the first four.
    pub locked_hz: Vec<f64>,
    /// The third-mode test.
    pub third_mode: ThirdModeTest,
}

/// The figures of the third-mode test ([`crate::third_mode`]).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ThirdModeTest {
    /// Whether the simulated structure has a third flexible mode (full FE, or K ≥ 3).
    pub simulated: bool,
    /// Peak-to-floor factor from which the mode shows.
    pub factor: f64,
    /// Centres of the bands searched in Hz: the third free and locked frequencies of the
    /// three-mode reduction.
    pub band_centres_hz: Vec<f64>,
    /// Per run and logged channel.
    pub channels: Vec<ChannelShare>,
    /// The largest peak over floor (0 when not simulated).
    pub peak_over_floor: f64,
    /// True when the third mode shows (the truth then lists `unmodeled_mode`).
    pub shows: bool,
}

/// The finite-element rig of a campaign.
#[derive(Debug, Clone)]
pub(crate) struct FeRig {
    /// Elements and kept modes.
    pub elements: usize,
    /// Kept flexible modes (`None`: full).
    pub modes: Option<usize>,
    /// The structure that writes the runs (full or reduced).
    pub structure: LinkStructure,
    /// The reductions to two and three flexible modes (the third-mode test), when the
    /// simulated structure has a third mode.
    pub reductions: Option<(LinkStructure, LinkStructure)>,
}

impl FeRig {
    /// Builds the FE of `rig` (already validated by [`Generator::validate`]).
    pub fn new(rig: &Rig, elements: usize, modes: Option<usize>) -> Result<FeRig, DatasetsError> {
        let link = FeLink::new(rig, elements)?;
        let full = link.structure;
        let structure = match modes {
            Some(k) => full.reduced(k)?,
            None => full.clone(),
        };
        let reductions = if modes.is_none_or(|k| k >= 3) {
            Some((full.reduced(2)?, full.reduced(3)?))
        } else {
            None
        };
        Ok(FeRig {
            elements,
            modes,
            structure,
            reductions,
        })
    }

    /// One run on the simulated structure.
    pub fn run(
        &self,
        model: &ArmModel,
        exp: &Experiment,
        run_id: &str,
    ) -> Result<SimulatedRun, DatasetsError> {
        Ok(run_experiment_fe(
            &self.structure,
            model,
            exp,
            run_id,
            FeOptions::default(),
        )?)
    }

    /// The simulated structure's free and locked frequencies (the first four of each).
    pub fn frequencies(&self, model: &ArmModel) -> Result<(Vec<f64>, Vec<f64>), DatasetsError> {
        let mut free = self.structure.free_hz()?;
        free.truncate(4);
        let mut locked = match &model.sensor {
            Some(s) => self.structure.locked_hz(s.mass_kg, s.stiffness_n_per_m)?,
            None => Vec::new(),
        };
        locked.truncate(4);
        Ok((free, locked))
    }

    /// The third-mode test over the campaign's experiments (`model` as simulated, with its
    /// measurement chain; the share is simulated without it).
    pub fn third_mode_test(
        &self,
        model: &ArmModel,
        runs: &[(String, Experiment, Vec<&'static str>)],
    ) -> Result<ThirdModeTest, DatasetsError> {
        let Some((two, three)) = &self.reductions else {
            return Ok(ThirdModeTest {
                simulated: false,
                factor: third_mode::FACTOR,
                band_centres_hz: Vec::new(),
                channels: Vec::new(),
                peak_over_floor: 0.0,
                shows: false,
            });
        };
        let mut centres = vec![three.free_hz()?[2]];
        if let Some(s) = &model.sensor {
            centres.push(three.locked_hz(s.mass_kg, s.stiffness_n_per_m)?[2]);
        }
        let mut ideal = model.clone();
        ideal.measurement = Measurement::default();
        let noise = channel_noise(model);
        let ts = model.sample_period_s;
        let mut channels = Vec::new();
        for (run_id, exp, logged) in runs {
            let opts = FeOptions::default;
            let a = run_experiment_fe(two, &ideal, exp, run_id, opts())?;
            let b = run_experiment_fe(three, &ideal, exp, run_id, opts())?;
            for &c in logged {
                let (Some(x2), Some(x3)) = (column(&a, c), column(&b, c)) else {
                    continue;
                };
                let share: Vec<f64> = x3.iter().zip(x2).map(|(p, q)| p - q).collect();
                let sd = noise(c);
                let (ratio, at) = third_mode::peak_over_floor(&share, ts, &centres, sd);
                channels.push(ChannelShare {
                    run_id: run_id.clone(),
                    channel: c.to_string(),
                    noise_sd: sd,
                    peak_over_floor: ratio,
                    peak_hz: at,
                });
            }
        }
        let peak = channels
            .iter()
            .map(|c| c.peak_over_floor)
            .fold(0.0, f64::max);
        Ok(ThirdModeTest {
            simulated: true,
            factor: third_mode::FACTOR,
            band_centres_hz: centres,
            channels,
            peak_over_floor: peak,
            shows: peak >= third_mode::FACTOR,
        })
    }
}

/// A logged channel of a simulated run.
fn column<'a>(r: &'a SimulatedRun, name: &str) -> Option<&'a [f64]> {
    let t = &r.trace;
    match name {
        "theta" => Some(&t.theta),
        "theta_dot" => Some(&t.theta_dot),
        "force" => (!t.force.is_empty()).then_some(t.force.as_slice()),
        "strain" => t.strain.as_deref(),
        _ => None,
    }
}

/// Standard deviation of the noise the measurement chain adds to a channel: Gaussian noise
/// and, where the channel is quantised, the quantisation's `q²/12` (the chain of Fig. 4:
/// A/D counts for force and rate, encoder counts for the angle; the strain is not quantised).
fn channel_noise(model: &ArmModel) -> impl Fn(&str) -> f64 {
    let m = model.measurement.clone();
    let chain = model.chain.clone();
    move |c: &str| {
        let step = |f: fn(&flexarm_simulate::rig::SignalChain) -> f64| match &chain {
            Some(ch) if m.quantize => f(ch),
            _ => 0.0,
        };
        let (sd, q) = match c {
            "force" => (m.force_noise_n, step(|c| c.force_per_count_n())),
            "theta" => (m.theta_noise_rad, step(|c| c.angle_per_count_rad())),
            "theta_dot" => (
                m.theta_dot_noise_rad_s,
                step(|c| c.velocity_per_count_rad_s()),
            ),
            "strain" => (m.strain_noise, 0.0),
            _ => (0.0, 0.0),
        };
        (sd * sd + q * q / 12.0).sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use flexarm_simulate::experiments::ExperimentKind;
    use flexarm_simulate::ModeSource;

    /// The decision follows the noise: the step's third mode shows above the campaign's usual
    /// noise and not above noise a thousand times stronger on every channel.
    #[test]
    fn the_third_mode_shows_above_small_noise_and_not_above_large() {
        let rig = Rig::paper();
        let fe = FeRig::new(&rig, 8, None).unwrap();
        let mut model = ArmModel::from_rig(&rig, ModeSource::Solve, None).unwrap();
        let e = Effects::parse("modal_damping", 2, None, None).unwrap();
        model = model.with_effects(&rig, e).unwrap();
        let runs = vec![(
            "step-01".to_string(),
            Experiment::new(ExperimentKind::Step),
            vec!["theta", "theta_dot", "force", "strain"],
        )];
        let noisy = |k: f64| Measurement {
            quantize: false,
            force_noise_n: 0.005 * k,
            theta_noise_rad: 1e-4 * k,
            theta_dot_noise_rad_s: 0.01 * k,
            strain_noise: 1e-7 * k,
        };
        model.measurement = noisy(1.0);
        let quiet = fe.third_mode_test(&model, &runs).unwrap();
        assert!(quiet.simulated && quiet.shows, "{quiet:?}");
        assert_eq!(quiet.channels.len(), 4);
        model.measurement = noisy(1e3);
        let loud = fe.third_mode_test(&model, &runs).unwrap();
        assert!(!loud.shows, "{loud:?}");
        // The same share: the ratio falls as the noise variance rises, 1e6.
        for (q, l) in quiet.channels.iter().zip(&loud.channels) {
            assert!((q.peak_over_floor / l.peak_over_floor / 1e6 - 1.0).abs() < 1e-9);
        }
        // Bands at the three-mode reduction's third free and locked frequencies.
        let c = &quiet.band_centres_hz;
        assert!(
            c[0] > 200.0 && c[0] < 250.0 && c[1] > 130.0 && c[1] < 170.0,
            "{c:?}"
        );
        // Two flexible modes kept: nothing to show, nothing simulated.
        let two = FeRig::new(&rig, 8, Some(2)).unwrap();
        let t = two.third_mode_test(&model, &runs).unwrap();
        assert!(!t.simulated && !t.shows && t.channels.is_empty());
    }
}
