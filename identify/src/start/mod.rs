//! Starts from the data: the parameters that set the arm's frequencies (modal frequencies,
//! sensor stiffness) placed so that the model's free, held-hub, locked and closed-loop
//! frequencies sit on the resonances measured in the runs, before any simulation is fitted.
//!
//! A simulation-error cost over a whole record of a lightly damped arm has local minima
//! about `1 / (f T)` apart in frequency: a fit ends in the basin it starts in. The rig file's
//! values put the start inside that basin only when the rig is the rig file's; the measured
//! resonances put it there whatever the rig's frequencies within the search range
//! ([`SEARCH_LO`]–[`SEARCH_HI`] of the rig file's values), damping from exactly 0.
//!
//! - [`features`]: the measured frequencies, each tagged with the configuration it belongs to;
//! - [`model_hz`]: the model's frequencies of each configuration;
//! - [`matching`]: the search that places the parameters.

pub mod features;
pub mod matching;
pub mod model_hz;

use serde::{Deserialize, Serialize};

use flexarm_simulate::{ArmModel, ParamSet};

use crate::campaign::FitData;
use features::{measured_features, Feature};
use matching::{search, Axis};

/// Lowest factor of the rig file's value the start searches.
pub const SEARCH_LO: f64 = 0.6;
/// Highest factor of the rig file's value the start searches.
pub const SEARCH_HI: f64 = 1.7;
/// A start is used when more measured frequencies than it places match one of the model's
/// (within [`matching::CAP`]: the rest are peaks the model has no resonance for,
/// intermodulation of the quantised loop or a mode it lacks) and the matched ones sit, in
/// RMS, within this fraction of the model's: a Welch bin is 1–2 % of a mode's frequency,
/// and the periodogram places a ringing component to a fraction of that. A model that
/// cannot place them closer is missing something (contact that separates shifts the
/// locked peaks, a third mode, the hub's formulation), and its start is not trusted: the
/// demo campaign (separation, friction, damping, filter, saturation) matches at 2.4 %,
/// where the best match has mode 2 3 % and the sensor stiffness 10 % off.
pub const ACCEPT_RMS: f64 = 0.02;
/// The rig file's values are kept when they place the matched frequencies within this RMS
/// fraction (about a Welch bin, the size of the basins of mode 2 over a few seconds), or no
/// further off than twice the best match: the data do not say the rig file is wrong.
pub const RIG_AGREES: f64 = 0.01;

/// A measured frequency with the model's nearest one at the start.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MatchedFeature {
    /// The measured feature.
    #[serde(flatten)]
    pub feature: Feature,
    /// The start model's nearest frequency of the same configuration.
    pub model_hz: Option<f64>,
}

/// A parameter the start moved.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StartMove {
    /// Parameter name.
    pub name: String,
    /// The rig file's value.
    pub from: f64,
    /// The start's value.
    pub to: f64,
}

/// How the start was found (the fit report's `start`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DataStart {
    /// `data` when the measured frequencies placed the parameters, `rig` when the rig
    /// file's values were kept (see `reason`).
    pub source: String,
    /// Why.
    pub reason: String,
    /// The measured frequencies and the start model's nearest ones.
    pub features: Vec<MatchedFeature>,
    /// The parameters placed (from the rig file's value to the start's).
    pub moved: Vec<StartMove>,
    /// RMS relative distance of the matched frequencies (within [`matching::CAP`]) to the
    /// start model's.
    pub rms_relative: f64,
    /// How many measured frequencies matched one of the model's.
    pub matched: usize,
    /// RMS relative distance of the same matched frequencies to the rig file's model.
    pub rig_rms_relative: f64,
    /// Evaluations of the model's frequencies spent.
    pub evaluations: usize,
}

/// Whether the model's resonances are those of its linear configurations, so that the
/// measured ones can place it: not with contact that separates (the locked peaks are then
/// those of a tip that lets go), joint friction (stick-slip shifts the free peaks by
/// several percent) or saturation (a clipped command). On campaigns of flexarm's generator
/// with those effects the start matched within 1–2 % and still moved mode 2 by 4 % and the
/// sensor stiffness by 20 % (`identify/tests/contact_continuation.rs`, seed 44); their fits
/// keep the rig file's start and the staged grids. Delay and filter are linear: the start
/// leaves out the closed-loop poles they move.
pub fn resonances_are_linear(model: &ArmModel) -> bool {
    let e = &model.effects;
    e.contact_separation.is_none() && e.joint_friction.is_none() && e.torque_saturation_nm.is_none()
}

/// Whether `name` is a parameter the start places.
fn placed(name: &str) -> bool {
    name == "sensor_stiffness_n_per_m"
        || name == "hub_inertia_kg_m2"
        || name
            .strip_prefix("mode")
            .and_then(|r| r.strip_suffix("_hz"))
            .is_some_and(|i| i.parse::<usize>().is_ok())
}

/// Places the free frequency-setting parameters of `p` (names in `free`) from the measured
/// resonances of `data`; `p` is changed only when the match is accepted. `None` when no
/// such parameter is free or no run yields a feature.
pub fn data_start(
    model: &ArmModel,
    data: &FitData,
    p: &mut ParamSet,
    free: &[String],
) -> Option<DataStart> {
    let mut features: Vec<Feature> = measured_features(&data.runs);
    // A model with a delay or a sensor filter has closed-loop poles its locked state space
    // does not carry; its free and locked features still hold.
    if model.effects.actuation_delay_s.is_some() || model.effects.sensor_filter.is_some() {
        features.retain(|f| !matches!(f.kind, features::FeatureKind::ClosedLoopPole { .. }));
    }
    let axes: Vec<Axis> = free
        .iter()
        .filter(|n| placed(n))
        .filter_map(|n| {
            let q = p.params.iter().find(|q| &q.name == n)?;
            let x0 = q.value;
            if !(x0.is_finite() && x0 > 0.0) {
                return None;
            }
            Some(Axis {
                name: n.clone(),
                x0,
                lo: SEARCH_LO.max(q.lower / x0),
                hi: SEARCH_HI.min(q.upper / x0),
            })
        })
        .collect();
    if axes.is_empty() || features.is_empty() {
        return None;
    }
    let found = search(model, p, &axes, &features);
    let inliers: Vec<f64> = features
        .iter()
        .zip(&found.model_hz)
        .filter_map(|(f, m)| m.map(|m| (m / f.hz).ln()))
        .filter(|d| d.abs() < matching::CAP)
        .collect();
    let n_in = inliers.len();
    let rms = if n_in > 0 {
        (inliers.iter().map(|d| d * d).sum::<f64>() / n_in as f64).sqrt()
    } else {
        f64::INFINITY
    };
    let matched: Vec<MatchedFeature> = features
        .into_iter()
        .zip(found.model_hz.iter().copied())
        .map(|(feature, model_hz)| MatchedFeature { feature, model_hz })
        .collect();
    let moved: Vec<StartMove> = axes
        .iter()
        .zip(&found.values)
        .map(|(a, &v)| StartMove {
            name: a.name.clone(),
            from: a.x0,
            to: v,
        })
        .collect();
    // The rig file's values on the same matched features: where they already sit on the
    // data (within RIG_AGREES, or no further off than twice the best match), the rig file
    // is kept and the staged start searches around it as before.
    let rig_rms = {
        let (near, _) = matching::association(
            model,
            &matched
                .iter()
                .map(|m| m.feature.clone())
                .collect::<Vec<_>>(),
        );
        let d: Vec<f64> = matched
            .iter()
            .zip(&near)
            .zip(&found.model_hz)
            .filter_map(|((f, r), s)| {
                let s = s.map(|s| (s / f.feature.hz).ln())?;
                (s.abs() < matching::CAP)
                    .then_some(r.map(|r| (r / f.feature.hz).ln().abs().min(matching::CAP)))?
            })
            .collect();
        if d.is_empty() {
            f64::INFINITY
        } else {
            (d.iter().map(|v| v * v).sum::<f64>() / d.len() as f64).sqrt()
        }
    };
    let rig_agrees = rig_rms <= RIG_AGREES.max(2.0 * rms);
    let (source, reason) = if rms <= ACCEPT_RMS && n_in > axes.len() && !rig_agrees {
        for m in &moved {
            if p.set(&m.name, m.to).is_err() {
                return None;
            }
        }
        (
            "data".to_string(),
            format!(
                "{n_in} of {} measured frequencies matched within {:.2} % RMS",
                matched.len(),
                100.0 * rms
            ),
        )
    } else if rig_agrees && n_in > axes.len() {
        (
            "rig".to_string(),
            format!(
                "the rig file's values place the {n_in} matched measured frequencies within \
                 {:.2} % RMS (the best match: {:.2} %): the rig file's values kept",
                100.0 * rig_rms,
                100.0 * rms
            ),
        )
    } else {
        (
            "rig".to_string(),
            format!(
                "the best match places {n_in} of {} measured frequencies {:.2} % RMS off \
                 (a start needs more than {} within {:.0} %): the rig file's values kept",
                matched.len(),
                100.0 * rms,
                axes.len(),
                100.0 * ACCEPT_RMS
            ),
        )
    };
    Some(DataStart {
        source,
        reason,
        features: matched,
        moved,
        rms_relative: rms,
        matched: n_in,
        rig_rms_relative: rig_rms,
        evaluations: found.evaluations,
    })
}
