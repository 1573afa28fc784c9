//! Diagnosis (issue 6): start from the seed paper's locked-contact model (Eq. 6–9: no
//! separation, no damping, no friction, no delay), find from the data what it gets wrong,
//! name the causes, extend the model and measure the gain on runs not used for fitting.
//!
//! ```no_run
//! use flexarm_identify::diagnose::{diagnose, load_campaign, DiagnoseSettings};
//! use flexarm_simulate::{ArmModel, ModeSource, Rig};
//! let rig = Rig::paper();
//! let base = ArmModel::from_rig(&rig, ModeSource::Table, None)?;
//! let (data, _files) = load_campaign(&["campaign/".into()])?;
//! let d = diagnose(&base, &rig, &data, &DiagnoseSettings::default())?;
//! println!("baseline {:.1} % → final {:.1} %", d.baseline.fit_percent, d.final_fit.fit_percent);
//! for e in &d.effects { println!("{}: {}", e.name, e.evidence); }
//! # Ok::<(), flexarm_identify::IdentifyError>(())
//! ```
//!
//! # Method
//! 1. **Split**: per experiment, every second run (in file order) is held out; experiments
//!    with a single run are used for estimation only (their fit % is reported as such).
//! 2. **Baseline**: output-error fit ([`crate::fit`]) of the model without effects to the
//!    estimation runs; fit % per run, signal and experiment on the held-out runs. When its
//!    held-out free-run fit % is within ±[`HORIZON_BELOW_FIT_PERCENT`] of 0 while a held-out
//!    force loop does not settle, every held-out comparison below is made on the fit % of
//!    predictions [`DECISION_HORIZON_S`] ahead instead ([`Score`], [`crate::horizon`]).
//! 3. **Signatures** ([`signatures`]) of the current model against every run, each a number
//!    with a noise-derived threshold, and the generic residual tests (whiteness, input
//!    cross-correlation at lags ≥ 0, model-error model) of the estimation residuals.
//! 4. **Greedy search**: every effect a fired signature points to is switched on and screened
//!    by a short fit on the estimation runs (cut to `screen_duration_s`); it passes when the
//!    held-out fit % rises by at least `min_gain_percent` **and** the BIC of the estimation
//!    residuals falls. The passing one with the largest held-out gain is accepted and the
//!    model refitted fully; the signatures are recomputed against the new model; repeat
//!    until none passes. While the held-out fit is poor and no single candidate gains much,
//!    pairs with a member that fails alone are screened too, and a pair far ahead of every
//!    single candidate is accepted as two effects (`screen_pairs`, [`PAIR_TRIGGER_POINTS`]:
//!    a delay and a missing mode mask each other). The final model is then refitted from
//!    its values twice: with the data's own estimates of the accepted effects put back (the
//!    re-seeded refit), and as `flexarm identify` fits it (staged start, noise re-estimation, static-friction scan;
//!    `identify_final`); each is kept when it lowers the estimation BIC without losing
//!    held-out fit (the identify-grade one also when it predicts the held-out runs at least
//!    as well).
//!    While the final model still fits the held-out runs below [`SWAP_BELOW_FIT_PERCENT`],
//!    each accepted effect is replaced in turn by the candidate that came second in its
//!    round, refitted identify-grade, and the best replacement kept at
//!    [`SWAP_MARGIN_POINTS`] held-out points and a lower BIC (`swap_runner_up`: two effects
//!    can stand in for each other in a short screening fit); then the completion
//!    (`complete_poor_fit`): the final set refitted identify-grade from the rig's values
//!    (below [`REFIT_FROM_RIG_BELOW_FIT_PERCENT`]), and, while still below
//!    [`SWAP_BELOW_FIT_PERCENT`], every candidate the evidence pointed to added at once, the
//!    union kept at the same margin (effects that misfit alone); after the ranking and backward
//!    step of 5, a kept identify-grade fit is repeated from its own optimum while it gains
//!    (`repeat_identify`, at most [`IDENTIFY_REPEATS`] times; its staged start re-runs its
//!    grids, so the fit is not idempotent), and the ranking is redone against it.
//! 5. **Strongest first**: with one or more accepted, each is removed from the final model in
//!    turn (the others kept, a screening refit) and the effects are ordered by the held-out
//!    contact-force fit % that removal costs (all signals when no removal costs the force
//!    anything): see `rank_strongest_first` for why the force. An effect whose removal
//!    costs less than `min_gain_percent` is taken out (the backward step, `prune`). Then,
//!    where a measured force loop does not settle and the final fit left the separation's
//!    parameters where it started them, those are re-estimated on the first impacts and
//!    judged on the first [`POLISH_JUDGE_WINDOW_S`] of the held-out runs (`polish_contact`).
//! 6. **Gain**: held-out fit % and BIC before and after each accepted effect, the final
//!    model's held-out fit % per experiment, and the critical `K_f` of the baseline (locked
//!    linear, Eq. 8) and of the final model (closed-loop replay, cli.md `stability`).
//!
//! Diagnosis takes a [`FitData`] — runs only. The truth record of a synthetic campaign is
//! never an input; [`load_campaign`] opens only files with run-file names.
//!
//! # Limitations
//! - Greedy forward selection: two effects that only help together are not found.
//! - Screening fits are short (few Levenberg–Marquardt iterations, truncated runs): an effect
//!   whose parameters start far from their values can be rejected although a full fit would
//!   keep it. Starting values come from the signatures where they measure them.
//! - Detectability (measured by `examples/diagnose_sweep.rs`, see `docs/diagnose.md`): the
//!   sweep draws magnitudes above stated floors (breakaway 0.05–0.15 N·m, ζ 0.005–0.03,
//!   delay 1–3 ms, filter 150–400 Hz, torque limit 0.3–0.45 N·m, gap 0–50 µm). An actuation
//!   delay below about half a sample, a sensor filter whose cut-off is above about the
//!   sample rate and a torque limit above the largest commanded torque leave no trace in
//!   the data and are not named. Most misses of delay, extra mode and filter are campaigns
//!   whose closed-loop runs diverged (the hidden effect destabilises the explicit force loop
//!   of the generator, which has no force or torque limit: logged forces of 10⁴–10¹⁹ N):
//!   no model that does not diverge the same way gains held-out fit % on them, so the
//!   candidate fails the held-out test although its signature fired and it improves the
//!   other runs.
//! - `missing_mode` fires on clean campaigns too (a 20–40 dB resonance at 140–430 Hz of the
//!   free-motion response that the two-mode model lacks); screening rejects the candidate
//!   there, so it costs time, not false acceptances.
//! - The strongest-first order of the paper campaign is decided by a small margin (see
//!   `docs/diagnose.md`): the drop-one refits are short screening fits.

pub mod candidates;
pub mod load;
pub mod signatures;

pub use load::{
    is_run_file_name, list_campaign_dir, load_campaign, load_campaign_with, CampaignFiles,
};
pub use signatures::Signature;

use crate::campaign::{FitData, FitRun};
use crate::error::{IdentifyError, Result};
use crate::fit::{
    direct_start_after, fit_campaign, BlockFit, Estimate, FitResult, FitSettings, FrictionGrid,
    GAP_GRID_M, RESTITUTION_GRID,
};
use crate::problem::{Method, OeProblem};
use crate::stats;
use flexarm_simulate::effects::{defaults, EFFECT_NAMES};
use flexarm_simulate::{stability, ArmModel, Configuration, Effects, ParamSet, Rig, Trace};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::time::Instant;

/// Settings of [`diagnose`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DiagnoseSettings {
    /// How closed-loop runs are simulated (default: the controller replayed).
    pub method: Method,
    /// Levenberg–Marquardt iterations of the baseline fit (default 10).
    pub baseline_lm_iters: u64,
    /// Levenberg–Marquardt iterations of a candidate's screening fit (default 5).
    pub screen_lm_iters: u64,
    /// Levenberg–Marquardt iterations of the full refit after an acceptance (default 10).
    pub refit_lm_iters: u64,
    /// Screening fits use the estimation runs cut to this length in s (torque ramps are kept
    /// whole: their breakaway comes late). Default 3 s.
    pub screen_duration_s: f64,
    /// Minimum held-out fit % gain (percentage points) to accept an effect (default 0.5).
    pub min_gain_percent: f64,
    /// At most this many effects are accepted (default 7).
    pub max_effects: usize,
    /// The effects that may be named (default: all eight of cli.md).
    pub candidates: Vec<String>,
    /// Screen every remaining candidate each round, not only those a signature points to.
    pub screen_all: bool,
    /// Screening fits move every parameter of the candidate model (default), not only the
    /// candidate's own plus the modal frequencies and sensor stiffness.
    pub screen_full: bool,
    /// `(K_v, f_d)` of the critical-gain comparison; `None` skips it (default (0.05, 1.0)).
    pub stability: Option<(f64, f64)>,
    /// Leave out of fitting and scoring the force-controlled runs whose measured force loop
    /// does not settle (classified `limit_cycle` or `divergent`; see [`unsettled_runs`]).
    /// Default false: on single-effect campaigns (`docs/diagnose.md`, section 7) it names a
    /// hidden sensor filter more often (13/16 against 11/16) but a 2–3 ms delay less often
    /// (4/8 against 8/8): the diverging force loops are what tells a delay from a filter.
    pub leave_out_unsettled: bool,
    /// Refit the final model as `flexarm identify` would (staged start, noise
    /// re-estimation, static-friction scan) and keep it when it predicts the held-out runs at
    /// least as well, or when it lowers the estimation BIC without losing more than
    /// `min_gain_percent` held-out points (default true).
    #[serde(default = "default_identify_final")]
    pub identify_final: bool,
    /// Start the baseline fit from the staged grids of `flexarm identify` (modes ×0.5–1.6,
    /// sensor stiffness) instead of LM from the spectral estimates alone.
    #[serde(default)]
    pub staged_baseline: bool,
    /// Screen pairs of candidates when no single one gains [`PAIR_TRIGGER_POINTS`]
    /// (default true).
    #[serde(default = "default_true")]
    pub screen_pairs: bool,
    /// Keep screening, in later rounds, every candidate that passed a screening in an
    /// earlier one, also when its signature no longer fires (default true).
    #[serde(default = "default_true")]
    pub rescreen_passed: bool,
    /// Candidates screened in every round whether or not a signature points to them
    /// (default: `sensor_filter`, whose lag signature cannot see a cut-off near the Nyquist
    /// frequency: a 370 Hz filter at 1 kHz lags the force by half a sample, and any other
    /// missing effect's residual hides that; `docs/diagnose.md`, section 15).
    #[serde(default = "default_always_screen")]
    pub always_screen: Vec<String>,
    /// Backward step after the drop-one ranking: take out again, one at a time, an accepted
    /// effect whose removal costs less than `min_gain_percent` held-out points (default
    /// true).
    #[serde(default = "default_true")]
    pub prune: bool,
    /// Score the blocks of a force-controlled run whose measured loop diverged (cut at the
    /// onset, see [`FitData::cut_divergent`]) no lower than 0 % in the held-out means: a
    /// model that predicts the divergence with another phase is no worse there than one
    /// that predicts none, and output error cannot follow the phase of a growing
    /// oscillation (`docs/diagnose.md`, section 16). Default true.
    #[serde(default = "default_true")]
    pub floor_diverged: bool,
    /// Runner-up swap: when the final model still predicts the held-out runs below
    /// [`SWAP_BELOW_FIT_PERCENT`], each accepted effect is replaced in turn by the
    /// candidate that came second in the round it was accepted, the model refitted as
    /// `flexarm identify` fits it; the best replacement is kept when it gains
    /// [`SWAP_MARGIN_POINTS`] held-out points and lowers the estimation BIC (default true;
    /// `docs/diagnose.md`, section 17).
    #[serde(default = "default_true")]
    pub swap_runner_up: bool,
    /// Below [`SWAP_BELOW_FIT_PERCENT`], repeat a kept identify-grade fit from its own
    /// optimum, at most [`IDENTIFY_REPEATS`] times, while it gains held-out fit and lowers
    /// the estimation BIC (default true; `docs/diagnose.md`, section 17).
    #[serde(default = "default_true")]
    pub repeat_identify: bool,
    /// The identify-grade fits (final model, swap, repeats) with
    /// [`FitSettings::direct_start`]: the direct-replay fit refined closed-loop kept when it
    /// is cheaper (`docs/diagnose.md`, section 18).
    #[serde(default = "default_true")]
    pub direct_start: bool,
    /// Completion: when the final model still predicts the held-out runs below
    /// [`REFIT_FROM_RIG_BELOW_FIT_PERCENT`], its effects are refitted as `flexarm identify`
    /// fits from the rig's values (kept when the estimation BIC is lower and no more than
    /// `min_gain_percent` held-out points are lost); then, while still below
    /// [`SWAP_BELOW_FIT_PERCENT`], every candidate a
    /// signature pointed to (against the baseline or the current model) or that passed a
    /// screening, and that is not in the model, is added at once and the union refitted the
    /// same way, from the final values and from the rig's; it is kept when it gains
    /// [`SWAP_MARGIN_POINTS`] held-out points and lowers the estimation BIC, and the
    /// backward step then takes out what the union does not need (default true;
    /// `docs/diagnose.md`, section 19).
    #[serde(default = "default_true")]
    pub complete_poor_fit: bool,
    /// Contact polish: where a measured force loop does not settle and the final fit left
    /// the separation's parameters where it started them, those re-estimated on the first
    /// impacts and judged on the first [`POLISH_JUDGE_WINDOW_S`] of every held-out run
    /// (default true; `docs/diagnose.md`, section 23).
    #[serde(default = "default_true")]
    pub polish_contact: bool,
}

/// Record length (s) of every held-out run on which [`DiagnoseSettings::polish_contact`]
/// judges the polished contact parameters (torque ramps whole).
pub const POLISH_JUDGE_WINDOW_S: f64 = 0.3;

/// Relative change below which the final fit counts as having left a contact parameter
/// where it started it ([`DiagnoseSettings::polish_contact`]).
pub const POLISH_UNMOVED: f64 = 0.01;

/// At most this many repetitions of a kept identify-grade fit
/// ([`DiagnoseSettings::repeat_identify`]).
pub const IDENTIFY_REPEATS: usize = 2;

/// The runner-up swap runs while the final model's held-out fit is below this (%).
pub const SWAP_BELOW_FIT_PERCENT: f64 = 80.0;
/// The completion's first step (the final set refitted identify-grade from the rig's
/// values) runs while the final model's held-out fit is below this (%); its second (the
/// union of every candidate the evidence pointed to) only below [`SWAP_BELOW_FIT_PERCENT`].
/// Noise-limited fits of the sweep's campaigns are 96–99 %; at 86 % a final fit from the
/// greedy search's values can hold a basin a fresh fit leaves (sweep seed 8: the sensor
/// stiffness at +3.1 % against a 373 Hz filter and a 1.2 ms delay; 99.4 % from the rig's).
/// Between 90 and 95 % (8 of the 50 seeds) the step moved no held-out fit by more than
/// 0.1 point and cost up to 11 s each (friction campaigns).
pub const REFIT_FROM_RIG_BELOW_FIT_PERCENT: f64 = 90.0;
/// Where every measured force loop settles, diagnose's identify-grade fits keep the
/// closed-loop fit without the direct-replay start ([`DiagnoseSettings::direct_start`]) when
/// it predicts the held-out runs at least this well (%). Noise-limited fits of the sweep's
/// campaigns are 96–99 %; on sweep seed 24 (separation alone, every loop settles) the
/// closed-loop fit alone reaches 84.9 % against 96.4 % with the direct start.
pub const DIRECT_START_SKIP_FIT_PERCENT: f64 = 95.0;
/// A runner-up replaces an accepted effect when the identify-grade refit gains this many
/// held-out points.
pub const SWAP_MARGIN_POINTS: f64 = 5.0;

/// Below this best single-candidate held-out gain (points), pairs are screened.
pub const PAIR_TRIGGER_POINTS: f64 = 20.0;
/// A pair is accepted when it gains this many points more than the best single candidate.
pub const PAIR_MARGIN_POINTS: f64 = 10.0;
/// Pairs are screened only while the model's held-out fit is below this (%): effects that
/// mask each other leave most of the held-out variance unexplained.
pub const PAIR_BELOW_FIT_PERCENT: f64 = 50.0;

fn default_identify_final() -> bool {
    true
}

fn default_true() -> bool {
    true
}

fn default_always_screen() -> Vec<String> {
    vec!["sensor_filter".into()]
}

impl Default for DiagnoseSettings {
    fn default() -> Self {
        DiagnoseSettings {
            method: Method::ClosedLoop,
            baseline_lm_iters: 10,
            screen_lm_iters: 5,
            refit_lm_iters: 10,
            screen_duration_s: 3.0,
            min_gain_percent: 0.5,
            max_effects: 7,
            candidates: EFFECT_NAMES.iter().map(|s| s.to_string()).collect(),
            screen_all: false,
            screen_full: true,
            stability: Some((0.05, 1.0)),
            leave_out_unsettled: false,
            identify_final: default_identify_final(),
            staged_baseline: false,
            screen_pairs: default_true(),
            rescreen_passed: default_true(),
            always_screen: default_always_screen(),
            prune: default_true(),
            floor_diverged: default_true(),
            swap_runner_up: default_true(),
            repeat_identify: default_true(),
            direct_start: default_true(),
            complete_poor_fit: default_true(),
            polish_contact: default_true(),
        }
    }
}

impl DiagnoseSettings {
    /// Checks the settings.
    pub fn validate(&self) -> Result<()> {
        let bad = |name: &'static str, value: f64, reason: &'static str| {
            Err(IdentifyError::InvalidSetting {
                name,
                value,
                reason,
            })
        };
        if self.baseline_lm_iters == 0 || self.screen_lm_iters == 0 || self.refit_lm_iters == 0 {
            return bad("lm_iters", 0.0, "every fit needs at least one iteration");
        }
        if self.screen_duration_s.is_nan() || self.screen_duration_s <= 0.0 {
            return bad(
                "screen_duration_s",
                self.screen_duration_s,
                "must be positive",
            );
        }
        if self.min_gain_percent.is_nan() || self.min_gain_percent < 0.0 {
            return bad("min_gain_percent", self.min_gain_percent, "must be >= 0");
        }
        for c in &self.candidates {
            if !EFFECT_NAMES.contains(&c.as_str()) {
                return Err(IdentifyError::Param {
                    name: c.clone(),
                    reason: format!("not an effect (known: {})", EFFECT_NAMES.join(", ")),
                });
            }
        }
        Ok(())
    }
}

/// Fit % of one experiment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExperimentFit {
    /// Experiment name (run-format.md).
    pub experiment: String,
    /// Mean fit % over its blocks.
    pub fit_percent: f64,
    /// Whether these are held-out runs (false: estimation runs, no run of it was held out).
    pub held_out: bool,
    /// Runs counted.
    pub runs: Vec<String>,
}

/// The quality of one model on the held-out data.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StageFit {
    /// Mean fit % over the held-out blocks (run × signal).
    pub fit_percent: f64,
    /// Mean NRMSE over the held-out blocks.
    pub nrmse: f64,
    /// BIC of the estimation residuals.
    pub bic: f64,
    /// Per experiment (held-out runs where there are any, else estimation runs).
    pub per_experiment: Vec<ExperimentFit>,
    /// Per run and signal, held-out and estimation runs.
    pub blocks: Vec<BlockFit>,
    /// The free-run held-out fit % (equal to `fit_percent` except while diagnose decides on
    /// a horizon score, [`Score`], when `fit_percent` holds that score).
    #[serde(default)]
    pub free_run_fit_percent: f64,
    /// Held-out k-step-ahead fit % per horizon ([`crate::horizon`]; means over the
    /// held-out blocks floored as the free-run means are). Empty where not computed: on the
    /// baseline and the final model always, on the other stages only while diagnose
    /// decides on a horizon score.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub horizons: Vec<HorizonScore>,
}

/// The held-out k-step-ahead fit % of a model at one horizon.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HorizonScore {
    /// Horizon in s.
    pub horizon_s: f64,
    /// Mean fit % over the held-out blocks (NaN when none has a whole window).
    pub fit_percent: f64,
}

/// Which held-out score diagnose compares candidates on.
///
/// The free-run fit % of a force loop that cycles or diverges measures how long a replay
/// stays in phase, about 0 % for every model, right or wrong (`docs/horizon-scores.md`):
/// when the baseline's held-out free-run fit % is within [`HORIZON_BELOW_FIT_PERCENT`] of
/// 0 while a held-out force loop does not settle, every comparison of the search is made
/// on the fit % of predictions [`DECISION_HORIZON_S`] ahead from the measured state
/// instead.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Score {
    /// The free-run (simulated) held-out fit % (cli.md `fit_percent`).
    FreeRun,
    /// The free-run fit % decides; the horizon scores are computed for the report.
    FreeRunReported,
    /// The held-out fit % of predictions this many seconds ahead decides.
    Horizon(f64),
}

impl Score {
    /// The JSON name (`free_run`, `horizon_0.100_s`).
    pub fn name(&self) -> String {
        match self {
            Score::FreeRun | Score::FreeRunReported => "free_run".into(),
            Score::Horizon(h) => crate::horizon::horizon_key(*h),
        }
    }
}

/// Within this of 0 (±, %), the baseline's held-out free-run fit % says the replay carries
/// no information on the held-out variance (`‖y − ŷ‖ ≈ ‖y − ȳ‖`: a replay that settled
/// against a measured loop that does not, whatever the model), and diagnose decides on the
/// horizon score ([`Score`]). A free-run fit far below 0 is informative (the replay
/// predicts a large, wrong response, which a better model removes) and keeps deciding.
pub const HORIZON_BELOW_FIT_PERCENT: f64 = 5.0;
/// The horizon (s) whose score decides when the free-run one cannot.
pub const DECISION_HORIZON_S: f64 = 0.100;

/// An effect accepted into the model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AcceptedEffect {
    /// cli.md name.
    pub name: String,
    /// The signatures that proposed it, in words with numbers.
    pub evidence: String,
    /// Held-out fit % and BIC before and after.
    pub gain: Gain,
    /// Its parameters as fitted.
    pub params: BTreeMap<String, f64>,
    /// What removing it from the final model costs (when two or more were accepted).
    pub drop_one: Option<DropOne>,
    /// The effect it was accepted together with, as a pair (at least one of the two did not
    /// pass alone).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub accepted_with: Option<String>,
}

/// The held-out cost of removing one accepted effect from the final model (the others kept,
/// the model refitted by a screening fit): how "strong" the effect is given the others.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DropOne {
    /// Held-out contact-force fit % lost (NaN: no force block held out).
    pub force_fit_loss: f64,
    /// Held-out fit % lost (all blocks).
    pub fit_loss: f64,
}

/// Before/after numbers of one effect.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Gain {
    /// Held-out fit % without the effect.
    pub fit_percent_before: f64,
    /// Held-out fit % with it (after the full refit).
    pub fit_percent_after: f64,
    /// BIC change on the estimation runs (negative: better).
    pub bic_delta: f64,
}

/// An effect not accepted.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RejectedEffect {
    /// cli.md name.
    pub name: String,
    /// Why.
    pub why: String,
    /// Screening numbers when it was screened (held-out fit % gain, BIC change).
    pub screened: Option<Gain>,
}

/// Generic residual tests of one estimation block of the baseline.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ResidualTest {
    /// Run id.
    pub run_id: String,
    /// Signal.
    pub signal: String,
    /// Ljung–Box whiteness at 99 %.
    pub white: bool,
    /// Input–residual independence at lags ≥ 0 (99 %).
    pub independent_of_input: bool,
    /// Share of frequencies where the model-error model is outside its 99 % band.
    pub model_error_significant_fraction: f64,
    /// Frequency of the largest significant model-error response, Hz.
    pub model_error_peak_hz: Option<f64>,
}

/// Critical force gains of the baseline and the final model.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CriticalKf {
    /// K_v used.
    pub kv: f64,
    /// f_d used (replay).
    pub fd: f64,
    /// Baseline: locked linear model, pole modulus test (Eq. 8).
    pub baseline: Option<f64>,
    /// Final model: closed-loop replay with all its effects.
    pub final_model: Option<f64>,
}

/// Wall time of one stage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StageTime {
    /// Stage.
    pub stage: String,
    /// Seconds.
    pub seconds: f64,
}

/// Which runs were used for what.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Split {
    /// Estimation runs.
    pub estimation: Vec<String>,
    /// Held-out runs.
    pub held_out: Vec<String>,
}

/// Everything [`diagnose`] found.
#[derive(Debug, Clone, Serialize)]
pub struct Diagnosis {
    /// The split.
    pub split: Split,
    /// Baseline (locked contact, no effects).
    pub baseline: StageFit,
    /// The baseline fit on the estimation runs.
    pub baseline_fit: FitResult,
    /// Signatures against the baseline.
    pub signatures: Vec<Signature>,
    /// Generic residual tests of the baseline's estimation residuals.
    pub residual_tests: Vec<ResidualTest>,
    /// Accepted effects, strongest first (by their drop-one loss, see `rank_strongest_first`;
    /// `gain` holds the numbers of the round in which each was accepted).
    pub effects: Vec<AcceptedEffect>,
    /// Effects not accepted, with why.
    pub rejected: Vec<RejectedEffect>,
    /// The final model on the held-out data.
    pub final_fit: StageFit,
    /// The held-out score every comparison was made on ([`Score::name`]: `free_run`, or
    /// `horizon_0.100_s` when the free-run one could not rank models).
    pub score: String,
    /// The final fit on the estimation runs (parameters, intervals).
    pub fit: FitResult,
    /// The final model (effects and fitted values).
    pub final_model: ArmModel,
    /// The baseline model with its fitted values.
    pub baseline_model: ArmModel,
    /// Critical K_f of baseline and final model.
    pub critical_kf: Option<CriticalKf>,
    /// Seconds per stage.
    pub stages: Vec<StageTime>,
    /// The finding in one paragraph, from measured numbers.
    pub finding: String,
    /// Notes (split fallbacks, loader notes).
    pub notes: Vec<String>,
}

impl Diagnosis {
    /// Final parameters (cli.md `final.params`).
    pub fn final_params(&self) -> BTreeMap<String, f64> {
        self.fit.params_map()
    }

    /// Estimates of the final fit (values and 95 % intervals).
    pub fn estimates(&self) -> &[Estimate] {
        &self.fit.estimates
    }
}

/// Splits the runs: per experiment, every second run is held out.
pub fn split_runs(data: &FitData) -> (Vec<usize>, Vec<usize>) {
    let mut groups: BTreeMap<&str, Vec<usize>> = BTreeMap::new();
    for (i, r) in data.runs.iter().enumerate() {
        groups.entry(r.experiment.as_str()).or_default().push(i);
    }
    let (mut est, mut val) = (Vec::new(), Vec::new());
    for idx in groups.values() {
        for (j, &i) in idx.iter().enumerate() {
            if idx.len() >= 2 && j % 2 == 1 {
                val.push(i);
            } else {
                est.push(i);
            }
        }
    }
    est.sort();
    val.sort();
    (est, val)
}

fn subset(data: &FitData, idx: &[usize]) -> FitData {
    FitData {
        runs: idx.iter().map(|&i| data.runs[i].clone()).collect(),
        notes: Vec::new(),
    }
}

fn truncate(r: &FitRun, max_s: f64) -> FitRun {
    if r.experiment == "torque_ramp" {
        return r.clone();
    }
    r.head(((max_s / r.sample_period_s).round() as usize).max(64))
}

/// The force-controlled runs (with a logged force) whose measured force loop is in a limit
/// cycle or diverges by the cli.md classifier ([`FitRun::force_loop_class`]), with their
/// classification, in run order.
pub fn unsettled_runs(
    model: &ArmModel,
    data: &FitData,
) -> Vec<(usize, flexarm_simulate::Classification)> {
    data.runs
        .iter()
        .enumerate()
        .filter_map(|(i, r)| Some((i, r.force_loop_class(model.length_m)?)))
        .filter(|(_, c)| {
            matches!(
                c.class,
                flexarm_simulate::RunClass::LimitCycle | flexarm_simulate::RunClass::Divergent
            )
        })
        .collect()
}

/// Any one parameter name (the problem needs a free parameter to exist; only simulated).
fn any_param(model: &ArmModel) -> Result<String> {
    model
        .params()
        .params
        .first()
        .map(|p| p.name.clone())
        .ok_or_else(|| IdentifyError::Param {
            name: "params".into(),
            reason: "the model has no parameters".into(),
        })
}

/// Settings of every fit diagnose runs: LM only (no Nelder–Mead, no staged grids), and fixed
/// noise weights — BIC is compared between models, so every model's residuals must carry the
/// same weights (re-estimated weights would make RSS/n ≈ 1 for all). The classic LM (a
/// differenced Jacobian after every step, no secant updates): the screening fits run on a
/// fixed iteration budget, and with secant updates a 0.15 N·m breakaway alone went unnamed on
/// one of four seeds and a 45 µm gap alone on two (`docs/diagnose.md`, section 9).
fn fixed_weight_settings(
    free: Option<Vec<String>>,
    method: Method,
    lm_iters: u64,
    initial_estimates: bool,
) -> FitSettings {
    FitSettings {
        free,
        method,
        nelder_mead_iters: 0,
        lm_iters,
        initial_estimates,
        reweight_passes: 0,
        staged_start: false,
        secant_updates: 0,
        // Not measured on diagnose's sweeps yet: its fits keep the LM optimum.
        static_scan: false,
        // Nor these: diagnose's screening compares fits, and its own further starts stand
        // in for the early-stall restarts.
        stall_restarts: 0,
        direct_intervals: false,
        // Nor the joint friction grid: diagnose keeps the staged start its sweeps measured.
        friction_grid: FrictionGrid::Coordinate,
        // Nor the start from the data: diagnose's screening compares effects from one start.
        data_start: false,
        // Nor the searches after the final LM.
        ..FitSettings::default().without_final_searches()
    }
}

/// The model `base` with `effects` on, started at `values`, fitted on `runs` with every
/// parameter a full refit moves free ([`candidates::full_free`]), fixed weights, `lm_iters`
/// LM iterations: the fitted model and the fit.
fn fit_all_free(
    base: &ArmModel,
    rig: &Rig,
    effects: &Effects,
    values: &BTreeMap<String, f64>,
    runs: &FitData,
    method: Method,
    lm_iters: u64,
) -> Result<(ArmModel, FitResult)> {
    let m0 = candidates::build(base, rig, effects, values)?;
    let fs = fixed_weight_settings(Some(candidates::full_free(&m0)), method, lm_iters, false);
    let f = fit_campaign(&m0, runs, &fs)?;
    Ok((m0.with_params(&f.params)?, f))
}

/// Fit quality of `model` (its values as they are) on `runs`, per block.
pub fn evaluate(model: &ArmModel, runs: &[FitRun], method: Method) -> Result<Vec<BlockFit>> {
    let p = model.params();
    let pr = OeProblem::new(model, &p, &[any_param(model)?], runs, method)?;
    Ok(crate::fit::block_fits(&pr, &p))
}

/// Weighted residuals of `model` on `runs` and their BIC with `k` free parameters.
fn bic_of(model: &ArmModel, runs: &[FitRun], method: Method, k: usize) -> Result<f64> {
    Ok(criteria_of(model, runs, method, k)?.bic)
}

/// Information criteria of `model`'s weighted residuals on `runs` (the third-difference
/// weights every fixed-weight fit of diagnose uses) with `k` free parameters.
fn criteria_of(
    model: &ArmModel,
    runs: &[FitRun],
    method: Method,
    k: usize,
) -> Result<stats::InformationCriteria> {
    let p = model.params();
    let pr = OeProblem::new(model, &p, &[any_param(model)?], runs, method)?;
    let r = pr.residuals_at(&p);
    stats::information_criteria(&r, k)
}

/// Separation's screening fit starts from the best point of the staged start's grid over
/// the gap and the restitution ([`GAP_GRID_M`] × [`RESTITUTION_GRID`]): a gap the tip must
/// travel before the force rises delays every contact, and LM started at gap 0 does not
/// reach a gap of tens of µm in a screening budget once damping or saturation have absorbed
/// part of the late force (`docs/diagnose.md`, section 9).
///
/// `values` with the grid's gap and restitution whose model (the other values as they
/// are) has the least weighted residual sum on `runs` ([`crate::fit::grid2`]); `values`
/// unchanged when the default point is best.
fn gap_start(
    base: &ArmModel,
    rig: &Rig,
    effects: &Effects,
    values: BTreeMap<String, f64>,
    runs: &[FitRun],
    method: Method,
) -> Result<BTreeMap<String, f64>> {
    let m0 = candidates::build(base, rig, effects, &values)?;
    let p0 = m0.params();
    let names = [
        "contact_gap_m".to_string(),
        "contact_restitution".to_string(),
    ];
    let prob = OeProblem::new(&m0, &p0, &names, runs, method)?;
    let mut best = f64::INFINITY;
    let p = crate::fit::grid2(
        &prob,
        &p0,
        ("contact_gap_m", &GAP_GRID_M),
        Some(("contact_restitution", &RESTITUTION_GRID)),
        &mut best,
    );
    let mut v = values;
    if let (Some(g), Some(e)) = (p.get("contact_gap_m"), p.get("contact_restitution")) {
        // The default start (gap 0, restitution 0.3) is what `values` already means.
        if g != defaults::GAP_M || e != defaults::RESTITUTION {
            v.insert("contact_gap_m".into(), g);
            v.insert("contact_restitution".into(), e);
        }
    }
    Ok(v)
}

/// Cut-offs (Hz) of the sensor filter's screening start grid: log-spaced from well below the
/// modes a force loop excites to past the rig's default, so the start lands in the basin of
/// a filter near the Nyquist frequency as well as of one at a few hundred Hz.
pub const FILTER_GRID_HZ: [f64; 13] = [
    120.0, 150.0, 190.0, 240.0, 300.0, 380.0, 480.0, 600.0, 800.0, 1000.0, 1600.0, 2500.0, 4000.0,
];

/// The sensor filter's screening start: `values` with the cut-off of [`FILTER_GRID_HZ`] (or
/// the value `values` already holds, from the filter signature or the default) whose model
/// has the least weighted residual sum on `runs`. The output-error cost of a cut-off has a
/// basin per phase lobe of the force loop: LM from the rig's 1600 Hz reaches a filter at
/// 370 Hz only when the grid places it there (sweep seed 20: from 1600 Hz the screening
/// ended at 8.7 kHz, a 26 µs lag that only nudges the sensor mode).
fn filter_start(
    base: &ArmModel,
    rig: &Rig,
    effects: &Effects,
    values: BTreeMap<String, f64>,
    runs: &[FitRun],
    method: Method,
) -> Result<BTreeMap<String, f64>> {
    let m0 = candidates::build(base, rig, effects, &values)?;
    let p0 = m0.params();
    let name = "sensor_filter_hz".to_string();
    let Some(v0) = p0.get(&name) else {
        return Ok(values);
    };
    let prob = OeProblem::new(&m0, &p0, std::slice::from_ref(&name), runs, method)?;
    let mut best = prob.cost_below(&p0, f64::INFINITY);
    let p = crate::fit::grid2(&prob, &p0, (&name, &FILTER_GRID_HZ), None, &mut best);
    let mut v = values;
    if let Some(hz) = p.get(&name) {
        if hz != v0 {
            v.insert(name, hz);
        }
    }
    Ok(v)
}

/// Mean fit % (a failed simulation counts as −1000 %; a block of a run in `floor`, whose
/// measured force loop diverged, as no lower than 0 %).
fn mean_fit(blocks: &[&BlockFit], floor: &[String]) -> (f64, f64) {
    if blocks.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let n = blocks.len() as f64;
    let f = blocks
        .iter()
        .map(|b| {
            if floor.contains(&b.run_id) {
                b.fit_percent.max(0.0)
            } else {
                b.fit_percent.max(-1000.0)
            }
        })
        .sum::<f64>()
        / n;
    let e = blocks.iter().map(|b| b.nrmse.min(11.0)).sum::<f64>() / n;
    (f, e)
}

/// What every refit of diagnose is scored on: the estimation runs (BIC) and the held-out
/// runs of `data` (fit %), with the diverged runs' floor.
struct Scoring<'a> {
    est: &'a FitData,
    data: &'a FitData,
    val: &'a [usize],
    method: Method,
    floor: &'a [String],
    direct_start: bool,
    /// Every measured force loop of the campaign settles
    /// ([`crate::campaign::unsettled_force_loops`] is empty).
    settled: bool,
    /// The held-out score compared.
    by: Score,
}

impl Scoring<'_> {
    /// `start` with the fit's values, the fit, and the model's held-out stage (with its
    /// estimation BIC).
    fn score(&self, start: &ArmModel, f: FitResult) -> Result<(ArmModel, FitResult, StageFit)> {
        let m = start.with_params(&f.params)?;
        let b = bic_of(&m, &self.est.runs, self.method, f.criteria.k)?;
        let st = stage(&m, self.data, self.val, self.method, b, self.floor, self.by)?;
        Ok((m, f, st))
    }

    /// `model` refitted on the estimation runs as `flexarm identify` fits (staged start, LM
    /// with noise re-estimation, static-friction scan), scored.
    ///
    /// With the direct start where every measured force loop settles, the closed-loop fit is
    /// scored first and kept alone when it predicts the held-out runs at
    /// [`DIRECT_START_SKIP_FIT_PERCENT`] or more: the direct start is there for replayed
    /// loops that cycle or diverge, and for poor fits (`docs/diagnose.md`, section 22).
    fn identify_grade(&self, model: &ArmModel) -> Result<(ArmModel, FitResult, StageFit)> {
        let fs = FitSettings {
            method: self.method,
            direct_start: self.direct_start,
            // Not measured on diagnose's sweeps: its own further starts (the re-seeded
            // refit, the direct start, the runner-up swap) stand in for them.
            stall_restarts: 0,
            // Diagnose reports its accepted parameters' intervals as this fit gives them;
            // the hull is not measured on its sweeps.
            direct_intervals: false,
            // Nor the joint friction grid (the staged start its sweeps measured).
            friction_grid: FrictionGrid::Coordinate,
            // Nor the start from the data (`docs/start.md`): not yet measured on them.
            data_start: false,
            // Nor the searches after the final LM (the breakaway-level search and range, the
            // ridge search, the static-level hold): diagnose's sweeps did not measure them.
            ..FitSettings::default().without_final_searches()
        };
        if !(self.direct_start && self.settled) {
            return self.score(model, fit_campaign(model, self.est, &fs)?);
        }
        let closed = FitSettings {
            direct_start: false,
            ..fs.clone()
        };
        let stock = match fit_campaign(model, self.est, &closed) {
            Ok(f) => {
                let (m, mut f, st) = self.score(model, f)?;
                if st.fit_percent >= DIRECT_START_SKIP_FIT_PERCENT {
                    f.notes.push(format!(
                        "direct start skipped: every measured force loop settles and the \
                         closed-loop fit predicts the held-out runs at {:.2} % (at least \
                         {DIRECT_START_SKIP_FIT_PERCENT} %)",
                        st.fit_percent
                    ));
                    return Ok((m, f, st));
                }
                Ok(f)
            }
            Err(e) => Err(e),
        };
        self.score(model, direct_start_after(model, self.est, &fs, stock)?)
    }
}

/// Held-out quality of a model: every run evaluated, the held-out ones averaged.
fn stage(
    model: &ArmModel,
    data: &FitData,
    val: &[usize],
    method: Method,
    bic: f64,
    floor: &[String],
    by: Score,
) -> Result<StageFit> {
    let blocks = evaluate(model, &data.runs, method)?;
    let held: Vec<&str> = val.iter().map(|&i| data.runs[i].run_id.as_str()).collect();
    let is_val = |b: &BlockFit| held.contains(&b.run_id.as_str());
    let vb: Vec<&BlockFit> = blocks.iter().filter(|b| is_val(b)).collect();
    let (fit_percent, nrmse) = if vb.is_empty() {
        mean_fit(&blocks.iter().collect::<Vec<_>>(), floor)
    } else {
        mean_fit(&vb, floor)
    };
    let mut exps: Vec<String> = data.runs.iter().map(|r| r.experiment.clone()).collect();
    exps.sort();
    exps.dedup();
    let mut per_experiment = Vec::new();
    for x in exps {
        let of_x: Vec<&BlockFit> = blocks
            .iter()
            .filter(|b| {
                data.runs
                    .iter()
                    .any(|r| r.run_id == b.run_id && r.experiment == x)
            })
            .collect();
        let v: Vec<&BlockFit> = of_x.iter().copied().filter(|b| is_val(b)).collect();
        let (use_, held_out) = if v.is_empty() {
            (of_x, false)
        } else {
            (v, true)
        };
        let mut runs: Vec<String> = use_.iter().map(|b| b.run_id.clone()).collect();
        runs.dedup();
        per_experiment.push(ExperimentFit {
            experiment: x,
            fit_percent: mean_fit(&use_, floor).0,
            held_out,
            runs,
        });
    }
    // While a horizon decides, only that one is computed (the others are reported for
    // the baseline and the final model).
    let horizons = match by {
        Score::FreeRun => Vec::new(),
        Score::FreeRunReported => held_out_horizons(
            model,
            data,
            val,
            method,
            floor,
            &crate::horizon::DEFAULT_HORIZONS_S,
        )?,
        Score::Horizon(h) => held_out_horizons(model, data, val, method, floor, &[h])?,
    };
    let decided = match by {
        Score::Horizon(h) => horizons
            .iter()
            .find(|x| x.horizon_s == h)
            .map(|x| x.fit_percent)
            .filter(|f| f.is_finite())
            .unwrap_or(fit_percent),
        _ => fit_percent,
    };
    Ok(StageFit {
        fit_percent: decided,
        nrmse,
        bic,
        per_experiment,
        blocks,
        free_run_fit_percent: fit_percent,
        horizons,
    })
}

/// Held-out k-step-ahead fit % of `model` at `horizons_s`: on the held-out runs `val`,
/// each block floored as [`mean_fit`] floors it (no lower than 0 % for a run in `floor`,
/// −1000 % otherwise).
fn held_out_horizons(
    model: &ArmModel,
    data: &FitData,
    val: &[usize],
    method: Method,
    floor: &[String],
    horizons_s: &[f64],
) -> Result<Vec<HorizonScore>> {
    let fits = crate::horizon::horizon_fits(model, &data.runs, method, horizons_s, Some(val))?;
    Ok(fits
        .iter()
        .map(|f| {
            let v: Vec<f64> = f
                .blocks
                .iter()
                .filter(|b| !b.fit_percent.is_nan())
                .map(|b| {
                    if floor.contains(&b.run_id) {
                        b.fit_percent.max(0.0)
                    } else {
                        b.fit_percent.max(-1000.0)
                    }
                })
                .collect();
            HorizonScore {
                horizon_s: f.horizon_s,
                fit_percent: if v.is_empty() {
                    f64::NAN
                } else {
                    v.iter().sum::<f64>() / v.len() as f64
                },
            }
        })
        .collect())
}

/// Noise-free simulations of every run on `model` (`None` where one failed).
pub fn simulate_runs(
    model: &ArmModel,
    data: &FitData,
    method: Method,
) -> Result<Vec<Option<Trace>>> {
    let p = model.params();
    let pr = OeProblem::new(model, &p, &[any_param(model)?], &data.runs, method)?;
    Ok((0..data.runs.len())
        .map(|k| pr.simulate(&p, k).ok())
        .collect())
}

fn residual_tests(model: &ArmModel, est: &FitData, method: Method) -> Result<Vec<ResidualTest>> {
    let p = model.params();
    let pr = OeProblem::new(model, &p, &[any_param(model)?], &est.runs, method)?;
    let sims = pr.simulate_blocks(&p);
    let mut out = Vec::new();
    for (b, s) in pr.blocks().iter().zip(&sims) {
        let run = &est.runs[b.run];
        let Some(s) = s else { continue };
        let y = pr.measured(b);
        let e: Vec<f64> = s.iter().zip(y).map(|(s, y)| (y - s) / b.sigma).collect();
        let lag = 25.min(e.len() / 4).max(1);
        let white = stats::autocorrelation_test(&e, lag)
            .map(|t| t.passes)
            .unwrap_or(false);
        let indep = stats::cross_correlation_test(&run.tau_cmd, &e, lag)
            .map(|t| t.positive.passes)
            .unwrap_or(false);
        let fs = 1.0 / run.sample_period_s;
        let (frac, peak) =
            match stats::model_error_model(&run.tau_cmd, &e, 20.min(e.len() / 10).max(1), fs, 64) {
                Ok(m) => {
                    let n = m.significant.iter().filter(|s| **s).count();
                    let peak = m
                        .significant
                        .iter()
                        .zip(m.magnitude.iter().zip(&m.freq_hz))
                        .filter(|(s, _)| **s)
                        .max_by(|a, b| a.1 .0.total_cmp(b.1 .0))
                        .map(|(_, (_, f))| *f);
                    (n as f64 / m.significant.len().max(1) as f64, peak)
                }
                Err(_) => (f64::NAN, None),
            };
        out.push(ResidualTest {
            run_id: run.run_id.clone(),
            signal: b.signal.as_str().into(),
            white,
            independent_of_input: indep,
            model_error_significant_fraction: frac,
            model_error_peak_hz: peak,
        });
    }
    Ok(out)
}

fn signatures_of(model: &ArmModel, data: &FitData, method: Method) -> Result<Vec<Signature>> {
    let sims = simulate_runs(model, data, method)?;
    let views: Vec<signatures::RunView<'_>> = data
        .runs
        .iter()
        .zip(&sims)
        .map(|(run, sim)| signatures::RunView {
            run,
            sim: sim.as_ref(),
        })
        .collect();
    Ok(signatures::compute(model, &views))
}

struct Screen {
    name: String,
    /// The second effect of a pair accepted together ([`PAIR_TRIGGER_POINTS`]).
    partner: Option<String>,
    model: ArmModel,
    gain: f64,
    bic_delta: f64,
    held_out: f64,
}

/// Orders accepted effects strongest first: by the held-out contact-force fit lost when
/// each is dropped from the final model, when any loses at least `min_gain` points of it
/// else by the held-out fit lost overall.
///
/// Why the force: the model under test is the paper's force-control model (Eq. 6–9), whose
/// purpose is to predict the contact force that Eq. 9 feeds back; the question a researcher
/// asks of a force-control campaign is "why is the predicted force wrong", and cli.md's
/// "strongest first" should answer it. The mean over all blocks is dominated by whichever
/// block the model gets worst without the effect (without friction a free-motion or
/// torque-ramp run reaches −100 … −1000 %), so it ranks by the size of the worst miss, not
/// by what the force loop sees. Applied the same way to every campaign; it only orders the
/// effects named, it does not change which are named. Effects whose drop-one refit failed keep their place after
/// those ranked. Stable: ties keep the acceptance order.
fn rank_strongest_first(accepted: &mut [AcceptedEffect], min_gain: f64) {
    let by_force = accepted.iter().any(|a| {
        a.drop_one
            .map(|d| d.force_fit_loss.is_finite() && d.force_fit_loss >= min_gain)
            .unwrap_or(false)
    });
    let key = |a: &AcceptedEffect| -> f64 {
        match a.drop_one {
            Some(d) if by_force && d.force_fit_loss.is_finite() => d.force_fit_loss,
            Some(d) if !by_force && d.fit_loss.is_finite() => d.fit_loss,
            _ => f64::NEG_INFINITY,
        }
    };
    accepted.sort_by(|a, b| key(b).total_cmp(&key(a)));
}

/// Mean fit % of the contact-force blocks of the held-out runs (NaN when there are none).
fn force_fit(st: &StageFit, held: &[String], floor: &[String]) -> f64 {
    let b: Vec<&BlockFit> = st
        .blocks
        .iter()
        .filter(|b| b.signal == "force" && held.contains(&b.run_id))
        .collect();
    mean_fit(&b, floor).0
}

/// The candidate accepted among those that pass (held-out gain and BIC): the one with the
/// largest held-out gain over all blocks (the issue's greedy rule).
///
/// Ranking the passing candidates by their gain on the contact force instead was tried
/// (the force is what the paper's model is for) and made the hidden-truth sweep worse: on
/// seeds 15 and 17 it took `modal_damping` first, after which friction or separation no
/// longer passed and went unnamed. The greedy *path* therefore stays on the overall gain;
/// which cause is the strongest is decided afterwards, on the final model, by
/// [`rank_strongest_first`].
/// The accepted effects' reported values set to the fit's (`p`).
fn take_fitted_values(accepted: &mut [AcceptedEffect], p: &ParamSet) {
    for a in accepted.iter_mut() {
        for (n, v) in a.params.iter_mut() {
            if let Some(x) = p.get(n) {
                *v = x;
            }
        }
    }
}

/// Appends to `list` each of `names` that is one of `settings`' candidates, not excluded,
/// not already on and not yet listed (in the order given).
fn push_candidates<'a>(
    list: &mut Vec<String>,
    names: impl IntoIterator<Item = &'a String>,
    settings: &DiagnoseSettings,
    excluded: &[String],
    on: &[&str],
) {
    for e in names {
        if settings.candidates.contains(e)
            && !excluded.contains(e)
            && !on.contains(&e.as_str())
            && !list.contains(e)
        {
            list.push(e.clone());
        }
    }
}

/// The candidates that cannot change a signal of `data` on `base`'s rig, with why:
/// contact separation and the sensor filter act on the force alone, so they are not
/// applicable where the rig has no force sensor or no run logs a force.
fn inapplicable_candidates(
    base: &ArmModel,
    data: &FitData,
    settings: &DiagnoseSettings,
) -> Vec<(String, String)> {
    let why = if base.sensor.is_none() {
        Some(format!(
            "not applicable: rig `{}` has no force sensor",
            base.rig
        ))
    } else if !data.runs.iter().any(|r| r.force.is_some()) {
        Some("not applicable: no run logs a force".to_string())
    } else {
        None
    };
    let Some(why) = why else {
        return Vec::new();
    };
    ["contact_separation", "sensor_filter"]
        .iter()
        .filter(|n| settings.candidates.iter().any(|c| c == *n))
        .map(|n| (n.to_string(), why.clone()))
        .collect()
}

/// The candidates (not `excluded`) every signature pointing to which was measured on no run
/// of the campaign ([`Signature::runs`]).
fn unwatched_candidates(
    signatures: &[Signature],
    settings: &DiagnoseSettings,
    excluded: &[String],
) -> Vec<String> {
    settings
        .candidates
        .iter()
        .filter(|c| !excluded.contains(c))
        .filter(|c| {
            let mut pointing = signatures.iter().filter(|s| s.points_to.contains(c));
            let mut any = false;
            let blind = pointing.all(|s| {
                any = true;
                s.runs == 0
            });
            any && blind
        })
        .cloned()
        .collect()
}

/// The effects `names` switched on at their default magnitudes on `base`.
fn effects_of<'a>(base: &ArmModel, names: impl IntoIterator<Item = &'a str>) -> Effects {
    names.into_iter().fold(Effects::default(), |e, n| {
        candidates::with_effect(base, &e, n)
    })
}

/// The accepted effects but the `i`-th, switched on.
fn effects_without(base: &ArmModel, accepted: &[AcceptedEffect], i: usize) -> Effects {
    effects_of(
        base,
        accepted
            .iter()
            .enumerate()
            .filter(|(j, _)| *j != i)
            .map(|(_, a)| a.name.as_str()),
    )
}

/// When [`keep_refit_if_better`] keeps a refit.
#[derive(Clone, Copy, PartialEq)]
enum KeepWhen {
    /// It lowers the estimation BIC without losing more than `min_gain` held-out points.
    LowerBic,
    /// That, or it predicts the held-out runs at least as well: for the identify-grade
    /// final fit, whose re-estimated noise weights the fixed-weight estimation BIC does not
    /// share (sweep seed 21: ζ₂ +107 % kept against the identify fit's +1 %, held-out
    /// 96.98 against 96.99 %, BIC +28).
    LowerBicOrNoHeldOutLoss,
}

/// A refit of the final model, kept as `when` says: the current model, fit and stage and
/// the accepted effects' values then become the refit's. `what` names it in the notes.
/// Returns whether the refit was kept.
fn keep_refit_if_better(
    what: &str,
    refit: Result<(ArmModel, FitResult, StageFit)>,
    min_gain: f64,
    when: KeepWhen,
    cur: (&mut ArmModel, &mut FitResult, &mut StageFit),
    accepted: &mut [AcceptedEffect],
    notes: &mut Vec<String>,
) -> bool {
    let (cur_model, cur_fit, cur_stage) = cur;
    let no_loss = |st: &StageFit| {
        when == KeepWhen::LowerBicOrNoHeldOutLoss && st.fit_percent >= cur_stage.fit_percent
    };
    match refit {
        Ok((m, f, st))
            if no_loss(&st)
                || (st.bic < cur_stage.bic
                    && st.fit_percent >= cur_stage.fit_percent - min_gain) =>
        {
            notes.push(format!(
                "{what}: kept: held-out {:.2} → {:.2} %, estimation BIC {:+.1}{}",
                cur_stage.fit_percent,
                st.fit_percent,
                st.bic - cur_stage.bic,
                if no_loss(&st) {
                    " (no held-out loss)"
                } else {
                    ""
                }
            ));
            take_fitted_values(accepted, &f.params);
            *cur_model = m;
            *cur_fit = f;
            *cur_stage = st;
            true
        }
        Ok((_, _, st)) => {
            notes.push(format!(
                "{what}: not kept: held-out {:.2} → {:.2} %, estimation BIC {:+.1}",
                cur_stage.fit_percent,
                st.fit_percent,
                st.bic - cur_stage.bic
            ));
            false
        }
        Err(e) => {
            notes.push(format!("{what}: failed ({e})"));
            false
        }
    }
}

/// What a screening fit of `model` (the current effects plus `names`) moves: every
/// parameter a full refit moves (`full`, [`DiagnoseSettings::screen_full`]), or the modal
/// frequencies, the sensor stiffness and the new effects' own parameters.
fn screening_free(
    model: &ArmModel,
    names: &[&String],
    n_base_modes: usize,
    full: bool,
) -> Vec<String> {
    if full {
        return candidates::full_free(model);
    }
    let mut f = candidates::core_free(model, n_base_modes);
    for n in names {
        f.extend(candidates::effect_params(model, n, n_base_modes));
    }
    f
}

fn pick_best(passing: &[Screen]) -> Option<usize> {
    passing
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.gain.total_cmp(&b.1.gain))
        .map(|(i, _)| i)
}

/// Diagnoses a campaign: see the module docs. `base` is the rig's model without effects
/// (the paper's locked-contact model); `rig` supplies the beam for `unmodeled_mode`.
pub fn diagnose(
    base: &ArmModel,
    rig: &Rig,
    data: &FitData,
    settings: &DiagnoseSettings,
) -> Result<Diagnosis> {
    settings.validate()?;
    if data.runs.is_empty() {
        return Err(IdentifyError::Input {
            path: "campaign".into(),
            message: "no runs".into(),
        });
    }
    let method = settings.method;
    let mut stages = Vec::new();
    let mut notes = data.notes.clone();
    // Force loops that diverged are used up to the onset only (see `FitData::cut_divergent`).
    let (mut cut, cut_notes) = data.cut_divergent();
    notes.extend(cut_notes);
    let floor_ids: Vec<String> = if settings.floor_diverged {
        data.runs
            .iter()
            .filter(|r| r.divergence_onset().is_some())
            .map(|r| r.run_id.clone())
            .collect()
    } else {
        Vec::new()
    };
    if !floor_ids.is_empty() {
        notes.push(format!(
            "run{} {}: the measured force loop diverged; in the held-out fit % each of {} \
             blocks counts as no lower than 0 % (a model that predicts the divergence with \
             another phase is no worse there than one that predicts none)",
            if floor_ids.len() > 1 { "s" } else { "" },
            floor_ids.join(", "),
            if floor_ids.len() > 1 { "their" } else { "its" }
        ));
    }
    if settings.leave_out_unsettled {
        let out = unsettled_runs(base, &cut);
        if out.len() < cut.runs.len() {
            for (i, c) in out.iter().rev() {
                let r = cut.runs.remove(*i);
                notes.push(format!(
                    "run {}: the measured force loop does not settle ({}: {:.3} N peak to \
                     peak over the last {:.1} s{}): output error cannot follow the phase of a \
                     free oscillation; left out of fitting and scoring",
                    r.run_id,
                    c.class.as_str(),
                    c.p2p_n,
                    c.window_s,
                    c.oscillation
                        .as_ref()
                        .and_then(|o| o.frequency_hz)
                        .map(|hz| format!(" at {hz:.1} Hz"))
                        .unwrap_or_default()
                ));
            }
        }
    }
    // On the whole records (before the cut above): the identify-grade fits' direct start.
    let settled = crate::campaign::unsettled_force_loops(&data.runs, base.length_m).is_empty();
    // The runs whose measured force loop does not settle by the cli.md classifier (limit
    // cycle, divergence, contact loss), on the whole records: where one is held out, a
    // free-run score near 0 means lost phase, not a wrong model (`Score`).
    let not_settling: Vec<String> = data
        .runs
        .iter()
        .filter(|r| {
            r.force_loop_class(base.length_m)
                .is_some_and(|c| c.class != flexarm_simulate::RunClass::Stable)
        })
        .map(|r| r.run_id.clone())
        .collect();
    let data = &cut;
    if data.runs.is_empty() {
        return Err(IdentifyError::Input {
            path: "campaign".into(),
            message: "every run's force loop diverged at once: nothing to fit".into(),
        });
    }
    let mut clock = Instant::now();
    let mut lap = |stages: &mut Vec<StageTime>, name: &str| {
        stages.push(StageTime {
            stage: name.into(),
            seconds: clock.elapsed().as_secs_f64(),
        });
        clock = Instant::now();
    };
    let base = base.with_effects(rig, Effects::default())?;
    let n_base_modes = base.n_modes();
    let (est_i, mut val_i) = split_runs(data);
    if val_i.is_empty() {
        notes.push(
            "no experiment has two runs: nothing held out, fit % is on the estimation runs".into(),
        );
        val_i = est_i.clone();
    }
    let est = subset(data, &est_i);
    let screen = FitData {
        runs: est
            .runs
            .iter()
            .map(|r| truncate(r, settings.screen_duration_s))
            .collect(),
        notes: Vec::new(),
    };
    let split = Split {
        estimation: est_i.iter().map(|&i| data.runs[i].run_id.clone()).collect(),
        held_out: val_i.iter().map(|&i| data.runs[i].run_id.clone()).collect(),
    };

    let mut scoring = Scoring {
        est: &est,
        data,
        val: &val_i,
        method,
        floor: &floor_ids,
        direct_start: settings.direct_start,
        settled,
        by: Score::FreeRun,
    };
    // Baseline.
    let fs0 = FitSettings {
        staged_start: settings.staged_baseline,
        ..fixed_weight_settings(None, method, settings.baseline_lm_iters, true)
    };
    let baseline_fit = fit_campaign(&base, &est, &fs0)?;
    let baseline_model = base.with_params(&baseline_fit.params)?;
    let baseline_bic = bic_of(&baseline_model, &est.runs, method, baseline_fit.criteria.k)?;
    let baseline = stage(
        &baseline_model,
        data,
        &val_i,
        method,
        baseline_bic,
        &floor_ids,
        Score::FreeRunReported,
    )?;
    // Which held-out score decides: the free-run one, unless the baseline's is within
    // HORIZON_BELOW_FIT_PERCENT of 0 while a held-out force loop does not settle, and the
    // baseline has a horizon score (`Score`). Decided once, on the baseline: every later
    // comparison is on one scale.
    let unsettled_held_out: Vec<&str> = split
        .held_out
        .iter()
        .filter(|r| not_settling.contains(r))
        .map(|r| r.as_str())
        .collect();
    let by = match baseline
        .horizons
        .iter()
        .find(|h| h.horizon_s == DECISION_HORIZON_S)
    {
        Some(h)
            if baseline.fit_percent.abs() < HORIZON_BELOW_FIT_PERCENT
                && !unsettled_held_out.is_empty()
                && h.fit_percent.is_finite() =>
        {
            notes.push(format!(
                "score: the baseline predicts the held-out runs at {:.2} % free-run (within \
                 ±{HORIZON_BELOW_FIT_PERCENT} % of 0) and the measured force loop of {} does \
                 not settle: a replay that has lost the phase of the measured loop ranks no \
                 model. It predicts them at {:.2} % {:.0} ms ahead from the measured state; \
                 candidates are compared on that score (each held-out \"fit %\" in these \
                 notes and in the gains is that score)",
                baseline.fit_percent,
                unsettled_held_out.join(", "),
                h.fit_percent,
                1e3 * DECISION_HORIZON_S,
            ));
            Score::Horizon(DECISION_HORIZON_S)
        }
        _ => Score::FreeRun,
    };
    scoring.by = by;
    lap(&mut stages, "baseline fit");
    let residual_tests = residual_tests(&baseline_model, &est, method)?;
    let baseline_signatures = signatures_of(&baseline_model, data, method)?;
    lap(&mut stages, "signatures");

    // Greedy search.
    let mut cur_model = baseline_model.clone();
    let mut cur_fit = baseline_fit.clone();
    let mut cur_stage = baseline.clone();
    if let Score::Horizon(h) = by {
        if let Some(x) = baseline.horizons.iter().find(|x| x.horizon_s == h) {
            cur_stage.fit_percent = x.fit_percent;
        }
    }
    let mut cur_k = baseline_fit.criteria.k;
    let mut sigs = baseline_signatures.clone();
    let mut accepted: Vec<AcceptedEffect> = Vec::new();
    let mut last_why: BTreeMap<String, RejectedEffect> = BTreeMap::new();
    let mut screened_any = 0usize;
    let mut excluded: Vec<String> = Vec::new();
    // Candidates that cannot change any signal the campaign logs are not screened.
    let inapplicable = inapplicable_candidates(&base, data, settings);
    for (name, why) in &inapplicable {
        excluded.push(name.clone());
        last_why.insert(
            name.clone(),
            RejectedEffect {
                name: name.clone(),
                why: why.clone(),
                screened: None,
            },
        );
    }
    // Candidates that no signature could look at on this campaign (every signature pointing
    // to them was measured on no run): their signatures' silence is no evidence, so the fit
    // decides, every round.
    let unwatched = unwatched_candidates(&baseline_signatures, settings, &excluded);
    if !unwatched.is_empty() {
        notes.push(format!(
            "no signature of {} could be measured on this campaign (each reads a kind of run \
             or a signal it does not have: force, joint rate, steps of the run format, free \
             random runs); they are screened by their fit every round",
            unwatched.join(", ")
        ));
    }
    // Every candidate that has passed a screening (held-out gain and BIC) in some round.
    let mut ever_passed: Vec<String> = Vec::new();
    // Per accepted single effect: the candidate that came second in its round, with the
    // values of its screening fit (for the runner-up swap after the final fit).
    let mut runner_ups: Vec<(String, String, BTreeMap<String, f64>)> = Vec::new();
    while accepted.len() < settings.max_effects {
        let on = cur_model.effects.names();
        let mut cands: Vec<String> = Vec::new();
        let fired = sigs.iter().filter(|s| s.fired).flat_map(|s| &s.points_to);
        push_candidates(&mut cands, fired, settings, &excluded, &on);
        // A candidate that passed an earlier round stays one after its signature stops
        // firing: the signature gates the screening, but once the data has shown the effect
        // helps, the effect accepted instead may only have hidden its signature (a delay
        // absorbs a filter's lag in the lag signature, not in the fit).
        if settings.rescreen_passed {
            push_candidates(&mut cands, &ever_passed, settings, &excluded, &on);
        }
        push_candidates(
            &mut cands,
            &settings.always_screen,
            settings,
            &excluded,
            &on,
        );
        push_candidates(&mut cands, &unwatched, settings, &excluded, &on);
        if settings.screen_all {
            push_candidates(&mut cands, &settings.candidates, settings, &excluded, &on);
        }
        if cands.is_empty() {
            break;
        }
        let cur_values = cur_model.params().to_map();
        let before = criteria_of(&cur_model, &screen.runs, method, cur_k)?;
        let bic_before = before.bic;
        let mut passing: Vec<Screen> = Vec::new();
        for name in &cands {
            screened_any += 1;
            let effects = candidates::with_effect(&base, &cur_model.effects, name);
            let mut values = cur_values.clone();
            for s in sigs.iter().filter(|s| s.points_to.contains(name)) {
                for (k, v) in &s.initial {
                    values.insert(k.clone(), *v);
                }
            }
            // A rig that states no torque limit gets none of its own scale: the screening
            // starts at the largest torque the logs command (a limit that clips nothing),
            // not at the effect's default (the paper's motor), unless a signature measured
            // a level.
            if name == "torque_saturation"
                && base.rig_torque_limit_nm.is_none()
                && !values.contains_key("torque_limit_nm")
            {
                let peak = screen
                    .runs
                    .iter()
                    .flat_map(|r| r.tau_cmd.iter())
                    .fold(0.0f64, |m, v| m.max(v.abs()));
                if peak > 0.0 {
                    let gain = values.get("command_gain").copied().unwrap_or(1.0);
                    values.insert("torque_limit_nm".into(), peak * gain);
                }
            }
            if name == "contact_separation" {
                values = gap_start(&base, rig, &effects, values, &screen.runs, method)?;
                notes.push(format!(
                    "round {}: {name}: screening starts at gap {:.0} µm, restitution {:.1} \
                     (the best of a grid of 0–80 µm, 0.1–0.6)",
                    accepted.len() + 1,
                    values.get("contact_gap_m").copied().unwrap_or(0.0) * 1e6,
                    values
                        .get("contact_restitution")
                        .copied()
                        .unwrap_or(f64::NAN)
                ));
            }
            if name == "sensor_filter" {
                let before_hz = values.get("sensor_filter_hz").copied();
                values = filter_start(&base, rig, &effects, values, &screen.runs, method)?;
                let after_hz = values.get("sensor_filter_hz").copied();
                if after_hz != before_hz {
                    notes.push(format!(
                        "round {}: {name}: screening starts at {:.0} Hz (the best of a grid of \
                         {:.0}–{:.0} Hz)",
                        accepted.len() + 1,
                        after_hz.unwrap_or(f64::NAN),
                        FILTER_GRID_HZ[0],
                        FILTER_GRID_HZ[FILTER_GRID_HZ.len() - 1]
                    ));
                }
            }
            let from_signature = values != cur_values;
            let screen_from = |values: &BTreeMap<String, f64>| -> Result<(ArmModel, FitResult)> {
                let m0 = candidates::build(&base, rig, &effects, values)?;
                let free = screening_free(&m0, &[name], n_base_modes, settings.screen_full);
                let fs = fixed_weight_settings(Some(free), method, settings.screen_lm_iters, false);
                let fit = fit_campaign(&m0, &screen, &fs)?;
                Ok((m0, fit))
            };
            // A screening fit that ends above the cost of the current model (which the
            // candidate contains at the effect's neutral value) has stalled in the few LM
            // iterations it gets: when it started from a signature's estimate, it is run again
            // from the effect's default magnitude and the better of the two is kept. (The
            // screening fit's residuals carry the same fixed weights as `before`'s.)
            let mut screened = screen_from(&values);
            if from_signature {
                let stalled = match &screened {
                    Ok((_, f)) => f.criteria.rss > before.rss,
                    Err(_) => true,
                };
                // Separation's grid start is judged against the default start always: the
                // grid ranks starts by their cost before any fitting, and a start that is
                // best there can still end in a worse optimum.
                let grid = name == "contact_separation";
                if stalled || grid {
                    if let Ok((m0b, fb)) = screen_from(&cur_values) {
                        let better = match &screened {
                            Ok((_, f)) => fb.criteria.rss < f.criteria.rss,
                            Err(_) => true,
                        };
                        if better {
                            notes.push(format!(
                                "round {}: {name}: the screening fit from the {} {}; kept the \
                                 one from the default magnitude",
                                accepted.len() + 1,
                                if grid {
                                    "grid's start"
                                } else {
                                    "signature's estimate"
                                },
                                if stalled {
                                    "stalled"
                                } else {
                                    "ended at a higher cost"
                                }
                            ));
                            screened = Ok((m0b, fb));
                        }
                    }
                }
            }
            let (m0, fit) = match screened {
                Ok(x) => x,
                Err(e) => {
                    last_why.insert(
                        name.clone(),
                        RejectedEffect {
                            name: name.clone(),
                            why: format!("screening fit failed: {e}"),
                            screened: None,
                        },
                    );
                    continue;
                }
            };
            let m1 = m0.with_params(&fit.params)?;
            let extra = candidates::effect_params(&m0, name, n_base_modes);
            let k_after = cur_k + extra.len();
            let bic_after = bic_of(&m1, &screen.runs, method, k_after)?;
            let st = stage(&m1, data, &val_i, method, f64::NAN, &floor_ids, by)?;
            let gain = st.fit_percent - cur_stage.fit_percent;
            let cur_force = force_fit(&cur_stage, &split.held_out, &floor_ids);
            let new_force = force_fit(&st, &split.held_out, &floor_ids);
            let bic_delta = bic_after - bic_before;
            let per_exp = st
                .per_experiment
                .iter()
                .map(|x| format!("{} {:.1}", x.experiment, x.fit_percent))
                .collect::<Vec<_>>()
                .join(", ");
            let force_part = if cur_force.is_finite() || new_force.is_finite() {
                format!("; contact force {cur_force:.1} → {new_force:.1} %")
            } else {
                String::new()
            };
            notes.push(format!(
                "round {}: {name}: held-out {:.2} → {:.2} % ({per_exp}{force_part}), BIC {:+.1}",
                accepted.len() + 1,
                cur_stage.fit_percent,
                st.fit_percent,
                bic_delta
            ));
            let g = Gain {
                fit_percent_before: cur_stage.fit_percent,
                fit_percent_after: st.fit_percent,
                bic_delta,
            };
            if gain >= settings.min_gain_percent && bic_delta < 0.0 {
                if !ever_passed.contains(name) {
                    ever_passed.push(name.clone());
                }
                passing.push(Screen {
                    name: name.clone(),
                    partner: None,
                    model: m1,
                    gain,
                    bic_delta,
                    held_out: st.fit_percent,
                });
                last_why.remove(name);
            } else {
                let why = match (gain >= settings.min_gain_percent, bic_delta < 0.0) {
                    (false, false) => format!(
                        "held-out fit {:+.2} points (needs ≥ {:.2}) and BIC {:+.1} on the \
                         estimation runs",
                        gain, settings.min_gain_percent, bic_delta
                    ),
                    (false, true) => format!(
                        "BIC improves by {:.1} but the held-out fit changes by only {:+.2} \
                         points (needs ≥ {:.2})",
                        -bic_delta, gain, settings.min_gain_percent
                    ),
                    _ => format!(
                        "held-out fit {:+.2} points but BIC rises by {:.1}: the extra \
                         parameters are not worth it",
                        gain, bic_delta
                    ),
                };
                last_why.insert(
                    name.clone(),
                    RejectedEffect {
                        name: name.clone(),
                        why,
                        screened: Some(g),
                    },
                );
            }
        }
        // Pairs: an effect that misfits the data alone can fit it together with another (a
        // delay and a missing mode both change the closed loops' phase; either alone moves
        // the other modes to the wrong place). When no single candidate gains
        // PAIR_TRIGGER_POINTS and the held-out fit is still below PAIR_BELOW_FIT_PERCENT,
        // the pairs of the candidates the signatures point to with at least one member that
        // does not pass alone are screened as well, and a pair whose gain beats the best
        // single one by PAIR_MARGIN_POINTS is accepted as two effects.
        let best_alone = passing.iter().max_by(|a, b| a.gain.total_cmp(&b.gain));
        let best_single = best_alone.map_or(f64::NEG_INFINITY, |p| p.gain);
        let best_name = best_alone.map(|p| p.name.clone());
        if settings.screen_pairs
            && best_single < PAIR_TRIGGER_POINTS
            && cur_stage.fit_percent < PAIR_BELOW_FIT_PERCENT
            && cands.len() >= 2
            && accepted.len() + 2 <= settings.max_effects
        {
            let mut best_pair: Option<Screen> = None;
            for (i, a) in cands.iter().enumerate() {
                for b in &cands[i + 1..] {
                    // Only pairs with a member that does not pass alone: two effects that
                    // each pass are the single-effect search's to take in turn.
                    let passed_alone = |n: &String| passing.iter().any(|p| &p.name == n);
                    if passed_alone(a) && passed_alone(b) {
                        continue;
                    }
                    let mut effects = candidates::with_effect(&base, &cur_model.effects, a);
                    effects = candidates::with_effect(&base, &effects, b);
                    let mut values = cur_values.clone();
                    for s in sigs
                        .iter()
                        .filter(|s| s.points_to.contains(a) || s.points_to.contains(b))
                    {
                        for (k, v) in &s.initial {
                            values.insert(k.clone(), *v);
                        }
                    }
                    let screened = (|| -> Result<(ArmModel, f64, f64)> {
                        let m0 = candidates::build(&base, rig, &effects, &values)?;
                        let free = screening_free(&m0, &[a, b], n_base_modes, settings.screen_full);
                        let fs = fixed_weight_settings(
                            Some(free),
                            method,
                            settings.screen_lm_iters,
                            false,
                        );
                        let fit = fit_campaign(&m0, &screen, &fs)?;
                        let m1 = m0.with_params(&fit.params)?;
                        let k = cur_k
                            + candidates::effect_params(&m0, a, n_base_modes).len()
                            + candidates::effect_params(&m0, b, n_base_modes).len();
                        let bic = bic_of(&m1, &screen.runs, method, k)?;
                        let st = stage(&m1, data, &val_i, method, f64::NAN, &floor_ids, by)?;
                        Ok((m1, st.fit_percent, bic - bic_before))
                    })();
                    let Ok((m1, held_out, bic_delta)) = screened else {
                        continue;
                    };
                    let gain = held_out - cur_stage.fit_percent;
                    notes.push(format!(
                        "round {}: pair {a} + {b}: held-out {:.2} → {:.2} %, BIC {:+.1}",
                        accepted.len() + 1,
                        cur_stage.fit_percent,
                        held_out,
                        bic_delta
                    ));
                    let passes = gain >= settings.min_gain_percent
                        && bic_delta < 0.0
                        && gain >= best_single.max(0.0) + PAIR_MARGIN_POINTS;
                    if passes && best_pair.as_ref().is_none_or(|p| gain > p.gain) {
                        best_pair = Some(Screen {
                            name: a.clone(),
                            partner: Some(b.clone()),
                            model: m1,
                            gain,
                            bic_delta,
                            held_out,
                        });
                    }
                }
            }
            // A best pair that holds the best single candidate agrees with the greedy step:
            // that one is accepted alone and its partner judged in the next round, against
            // the model that then has it.
            if let Some(p) = best_pair {
                let agrees = best_name
                    .as_ref()
                    .is_some_and(|b| *b == p.name || p.partner.as_ref() == Some(b));
                if agrees {
                    notes.push(format!(
                        "round {}: the best pair ({} + {}) holds the best single candidate: \
                         that one alone is accepted",
                        accepted.len() + 1,
                        p.name,
                        p.partner.as_deref().unwrap_or("")
                    ));
                } else {
                    passing = vec![p];
                }
            }
        }
        let Some(best_i) = pick_best(&passing) else {
            break;
        };
        let best = passing.remove(best_i);
        let runner_up = if best.partner.is_none() {
            passing
                .iter()
                .filter(|p| p.partner.is_none())
                .max_by(|a, b| a.gain.total_cmp(&b.gain))
                .map(|p| (p.name.clone(), p.model.params().to_map()))
        } else {
            None
        };
        // Full refit of the model with the accepted effect.
        let free = candidates::full_free(&best.model);
        let fs = fixed_weight_settings(Some(free.clone()), method, settings.refit_lm_iters, false);
        let refit = || -> Result<(ArmModel, FitResult, StageFit)> {
            let (m, f, st) = scoring.score(&best.model, fit_campaign(&best.model, &est, &fs)?)?;
            if st.fit_percent + 1e-9 >= best.held_out {
                return Ok((m, f, st));
            }
            // The screening values predict the held-out runs better: keep them.
            let f = fit_campaign(
                &best.model,
                &est,
                &FitSettings {
                    lm_iters: 1,
                    ..fs.clone()
                },
            )?;
            scoring.score(&best.model, f)
        };
        let (new_model, new_fit, new_stage) = match refit() {
            Ok(x) => x,
            Err(e) => {
                let what = match &best.partner {
                    Some(p) => format!("passed screening together with `{p}`"),
                    None => "passed screening".to_string(),
                };
                last_why.insert(
                    best.name.clone(),
                    RejectedEffect {
                        name: best.name.clone(),
                        why: format!("{what} but the full refit failed: {e}"),
                        screened: Some(Gain {
                            fit_percent_before: cur_stage.fit_percent,
                            fit_percent_after: best.held_out,
                            bic_delta: best.bic_delta,
                        }),
                    },
                );
                excluded.push(best.name.clone());
                continue;
            }
        };
        let names: Vec<String> = std::iter::once(best.name.clone())
            .chain(best.partner.clone())
            .collect();
        for (i, name) in names.iter().enumerate() {
            let evidence = sigs
                .iter()
                .filter(|s| s.fired && s.points_to.contains(name))
                .map(|s| {
                    format!(
                        "{} ({}: {:.4} > {:.4} {})",
                        s.detail, s.name, s.value, s.threshold, s.unit
                    )
                })
                .collect::<Vec<_>>()
                .join("; ");
            let mut evidence = if evidence.is_empty() {
                format!(
                    "no signature; screened: held-out fit {:+.2} points, BIC {:+.1}",
                    best.gain, best.bic_delta
                )
            } else {
                evidence
            };
            if names.len() > 1 {
                evidence.push_str(&format!(
                    "; accepted together with `{}` (the pair gains {:+.2} held-out points \
                     in screening; no single candidate gained {PAIR_TRIGGER_POINTS:.0})",
                    names[1 - i],
                    best.gain
                ));
            }
            let pnames = candidates::effect_params(&new_model, name, n_base_modes);
            let params = pnames
                .iter()
                .filter_map(|n| new_fit.params.get(n).map(|v| (n.clone(), v)))
                .collect();
            last_why.remove(name);
            accepted.push(AcceptedEffect {
                name: name.clone(),
                evidence,
                gain: Gain {
                    fit_percent_before: cur_stage.fit_percent,
                    fit_percent_after: new_stage.fit_percent,
                    bic_delta: new_stage.bic - cur_stage.bic,
                },
                params,
                drop_one: None,
                accepted_with: (names.len() > 1).then(|| names[1 - i].clone()),
            });
        }
        if let Some((r, values)) = runner_up {
            runner_ups.push((best.name.clone(), r, values));
        }
        lap(
            &mut stages,
            &format!("screen + accept {}", names.join(" + ")),
        );
        cur_k = new_fit.criteria.k;
        cur_model = new_model;
        cur_fit = new_fit;
        cur_stage = new_stage;
        sigs = signatures_of(&cur_model, data, method)?;
    }
    if screened_any > 0 {
        lap(&mut stages, "last screening round");
    }
    // Re-seeded refit: each accepted effect was refitted from where the model stood when it
    // was accepted, so a parameter an earlier, incomplete model pushed to the edge of its
    // range stays there (a breakaway pushed onto the Coulomb level has no gradient back: the
    // stiction gap is log-parameterised). The data's own estimates of the accepted effects'
    // parameters (the baseline signatures' starting values: the torque-ramp breakaway, the
    // free-motion damping ratios, the measured delay) are put back and the whole model is
    // refitted; the result is kept when it lowers the estimation BIC without losing held-out
    // fit.
    if !accepted.is_empty() {
        let mut values = cur_model.params().to_map();
        let mut reseeded: Vec<String> = Vec::new();
        for a in &accepted {
            let owned = candidates::effect_params(&cur_model, &a.name, n_base_modes);
            for s in baseline_signatures
                .iter()
                .filter(|s| s.points_to.contains(&a.name))
            {
                for (k, v) in &s.initial {
                    if owned.contains(k) && values.contains_key(k) && !reseeded.contains(k) {
                        values.insert(k.clone(), *v);
                        reseeded.push(k.clone());
                    }
                }
            }
        }
        if !reseeded.is_empty() {
            let polish = || -> Result<(ArmModel, FitResult, StageFit)> {
                let (m, f) = fit_all_free(
                    &base,
                    rig,
                    &cur_model.effects,
                    &values,
                    &est,
                    method,
                    settings.refit_lm_iters,
                )?;
                let b = bic_of(&m, &est.runs, method, f.criteria.k)?;
                let st = stage(&m, data, &val_i, method, b, &floor_ids, by)?;
                Ok((m, f, st))
            };
            let _ = keep_refit_if_better(
                &format!("re-seeded refit ({})", reseeded.join(", ")),
                polish(),
                settings.min_gain_percent,
                KeepWhen::LowerBic,
                (&mut cur_model, &mut cur_fit, &mut cur_stage),
                &mut accepted,
                &mut notes,
            );
            lap(&mut stages, "re-seeded refit");
        }
    }
    // Final fit as `flexarm identify --effects <the accepted ones>` makes it: the greedy
    // search's fits run on short, fixed budgets (a few LM iterations, fixed weights, no
    // staged start), which is enough to rank effects but leaves their parameters rough. The
    // identify fit (staged start, LM with noise re-estimation, static-friction scan) starts
    // from the final values on the estimation runs; it is kept when it lowers the
    // estimation BIC without losing held-out fit, or when it predicts the held-out runs at
    // least as well ([`KeepWhen::LowerBicOrNoHeldOutLoss`]: the identify fit is the
    // estimator whose tolerances the issue sets).
    // Whether the current fit is an identify-grade fit's (for its repetition below).
    let mut identify_kept = false;
    if settings.identify_final && !accepted.is_empty() {
        identify_kept = keep_refit_if_better(
            "identify-grade final fit",
            scoring.identify_grade(&cur_model),
            settings.min_gain_percent,
            KeepWhen::LowerBicOrNoHeldOutLoss,
            (&mut cur_model, &mut cur_fit, &mut cur_stage),
            &mut accepted,
            &mut notes,
        );
        lap(&mut stages, "identify-grade final fit");
    }
    // Runner-up swap. Two effects can stand in for each other in a short screening fit
    // (the sensor damping of a separating contact for the modes' damping: sweep seed 48,
    // where separation beat the hidden damping by 11 points in its round, but the model
    // with damping in its place, fitted as `flexarm identify` fits it, predicts the
    // held-out runs 21 points better). While the final model still fits poorly, each
    // accepted effect is replaced by its round's runner-up and refitted identify-grade.
    if settings.swap_runner_up
        && cur_stage.fit_percent < SWAP_BELOW_FIT_PERCENT
        && !runner_ups.is_empty()
    {
        let mut best_swap: Option<(usize, String, ArmModel, FitResult, StageFit)> = None;
        for (x, y, y_values) in &runner_ups {
            let Some(i) = accepted.iter().position(|a| &a.name == x) else {
                continue;
            };
            if accepted.iter().any(|a| &a.name == y) {
                continue;
            }
            let effects = effects_of(
                &base,
                accepted
                    .iter()
                    .map(|a| a.name.as_str())
                    .filter(|n| n != x)
                    .chain([y.as_str()]),
            );
            let swapped = || -> Result<(ArmModel, FitResult, StageFit)> {
                let mut values = cur_model.params().to_map();
                let m0 = candidates::build(&base, rig, &effects, &values)?;
                for n in candidates::effect_params(&m0, y, n_base_modes) {
                    if let Some(v) = y_values.get(&n) {
                        values.insert(n, *v);
                    }
                }
                let m0 = candidates::build(&base, rig, &effects, &values)?;
                scoring.identify_grade(&m0)
            };
            match swapped() {
                Ok((m, f, st)) => {
                    notes.push(format!(
                        "runner-up swap: {y} in place of {x}: held-out {:.2} → {:.2} %, \
                         estimation BIC {:+.1}",
                        cur_stage.fit_percent,
                        st.fit_percent,
                        st.bic - cur_stage.bic
                    ));
                    let passes = st.fit_percent >= cur_stage.fit_percent + SWAP_MARGIN_POINTS
                        && st.bic < cur_stage.bic;
                    if passes
                        && best_swap
                            .as_ref()
                            .is_none_or(|b| st.fit_percent > b.4.fit_percent)
                    {
                        best_swap = Some((i, y.clone(), m, f, st));
                    }
                }
                Err(e) => notes.push(format!(
                    "runner-up swap: {y} in place of {x}: the refit failed ({e})"
                )),
            }
        }
        if let Some((i, y, m, f, st)) = best_swap {
            let gone = accepted.remove(i);
            let pnames = candidates::effect_params(&m, &y, n_base_modes);
            let params = pnames
                .iter()
                .filter_map(|n| f.params.get(n).map(|v| (n.clone(), v)))
                .collect();
            let evidence = format!(
                "came second to `{}` in the round it was accepted; the final model with it in \
                 place of `{}`, refitted as `flexarm identify` fits it, predicts the held-out \
                 runs better ({:.2} → {:.2} %) and lowers the estimation BIC by {:.1}",
                gone.name,
                gone.name,
                cur_stage.fit_percent,
                st.fit_percent,
                cur_stage.bic - st.bic
            );
            last_why.remove(&y);
            last_why.insert(
                gone.name.clone(),
                RejectedEffect {
                    name: gone.name.clone(),
                    why: format!(
                        "accepted as cause {} (held-out {:.2} → {:.2} %), but `{y}`, second \
                         in that round, fits better in its place: the final model with `{y}` \
                         instead predicts the held-out runs at {:.2} % against {:.2} % \
                         (estimation BIC {:+.1})",
                        i + 1,
                        gone.gain.fit_percent_before,
                        gone.gain.fit_percent_after,
                        st.fit_percent,
                        cur_stage.fit_percent,
                        st.bic - cur_stage.bic
                    ),
                    screened: Some(gone.gain),
                },
            );
            take_fitted_values(&mut accepted, &f.params);
            accepted.insert(
                i,
                AcceptedEffect {
                    name: y.clone(),
                    evidence,
                    gain: Gain {
                        fit_percent_before: gone.gain.fit_percent_before,
                        fit_percent_after: st.fit_percent,
                        bic_delta: st.bic - cur_stage.bic,
                    },
                    params,
                    drop_one: None,
                    accepted_with: None,
                },
            );
            notes.push(format!(
                "runner-up swap: kept {y} in place of {}",
                gone.name
            ));
            cur_model = m;
            cur_fit = f;
            cur_stage = st;
            identify_kept = true;
        }
        lap(&mut stages, "runner-up swap");
    }
    // Completion. An effect that misfits alone can be what the final model lacks together
    // with another one (sweep seed 44: a separating contact, a 371 Hz filter and the third
    // mode; the mode drives the locked-contact force loops unstable without the other two,
    // so no round's screening reached it, while the three refitted together predict the
    // held-out runs 30 points better). While the final model still fits poorly, its own
    // effects are first refitted from the rig's values, then the candidates the evidence
    // pointed to are added at once and the union refitted identify-grade; the backward step
    // below prunes what the union does not need.
    if settings.complete_poor_fit
        && settings.identify_final
        && cur_stage.fit_percent < REFIT_FROM_RIG_BELOW_FIT_PERCENT
        && !accepted.is_empty()
    {
        // The final set refitted from the rig's values first: the greedy search's values
        // can sit in a basin a fresh identify-grade fit of the same effects leaves (sweep
        // seed 38: 47.7 → 98.4 %), and a union is judged against the better of the two (a
        // separation floor, seed 3: the final values at a 66 µm gap and restitution 0.86
        // against 0 and 0.4; the union's damping and mode stood in for the contact).
        let fresh = candidates::build(
            &base,
            rig,
            &effects_of(&base, accepted.iter().map(|a| a.name.as_str())),
            &BTreeMap::new(),
        )
        .and_then(|m0| scoring.identify_grade(&m0));
        if keep_refit_if_better(
            "completion: the final set refitted from the rig's values",
            fresh,
            settings.min_gain_percent,
            KeepWhen::LowerBic,
            (&mut cur_model, &mut cur_fit, &mut cur_stage),
            &mut accepted,
            &mut notes,
        ) {
            identify_kept = true;
        }
        // The union only while still below SWAP_BELOW_FIT_PERCENT (on the 50 seeds, every
        // union tried after a refit that reached it was refused).
        let mut extra: Vec<String> = Vec::new();
        if cur_stage.fit_percent < SWAP_BELOW_FIT_PERCENT {
            let on = cur_model.effects.names();
            // The formulation switch never joins the union (it is screened in the rounds and
            // offered by the runner-up swap): it changes what every modal frequency means,
            // and a union refit that carried it spoiled separation-friction of the foreign
            // set (held-out 95.5 → 20.7 %; it had passed one round's screening by 1.5 points).
            let fired = baseline_signatures
                .iter()
                .chain(sigs.iter())
                .filter(|s| s.fired)
                .flat_map(|s| &s.points_to);
            push_candidates(
                &mut extra,
                fired
                    .chain(&ever_passed)
                    .filter(|e| e.as_str() != "hub_root_coupling"),
                settings,
                &excluded,
                &on,
            );
            extra.truncate(settings.max_effects.saturating_sub(accepted.len()));
        }
        if !extra.is_empty() {
            let effects = effects_of(
                &base,
                accepted
                    .iter()
                    .map(|a| a.name.as_str())
                    .chain(extra.iter().map(|e| e.as_str())),
            );
            // From the final model's values, and from the rig's (the final values can sit in
            // a basin the union's effects do not share: seed 44's gap of −146 µm, a preload
            // that stood in for the filter and the mode); the better held-out fit kept.
            let from_final = candidates::build(&base, rig, &effects, &cur_model.params().to_map())
                .and_then(|m0| scoring.identify_grade(&m0));
            let from_rig = candidates::build(&base, rig, &effects, &BTreeMap::new())
                .and_then(|m0| scoring.identify_grade(&m0));
            if let (Ok(a), Ok(b)) = (&from_final, &from_rig) {
                notes.push(format!(
                    "completion: held-out {:.2} % from the final model's values, {:.2} % from \
                     the rig's",
                    a.2.fit_percent, b.2.fit_percent
                ));
            }
            let union = match (from_final, from_rig) {
                (Ok(a), Ok(b)) => Ok(if b.2.fit_percent > a.2.fit_percent {
                    b
                } else {
                    a
                }),
                (Ok(a), Err(_)) | (Err(_), Ok(a)) => Ok(a),
                (Err(e), Err(_)) => Err(e),
            };
            match union {
                Ok((m, f, st)) => {
                    let passes = st.fit_percent >= cur_stage.fit_percent + SWAP_MARGIN_POINTS
                        && st.bic < cur_stage.bic;
                    notes.push(format!(
                        "completion: {} added to the final model together, refitted as \
                         `flexarm identify` fits: held-out {:.2} → {:.2} %, estimation BIC \
                         {:+.1}: {}",
                        extra.join(", "),
                        cur_stage.fit_percent,
                        st.fit_percent,
                        st.bic - cur_stage.bic,
                        if passes { "kept" } else { "not kept" }
                    ));
                    if passes {
                        let gain = Gain {
                            fit_percent_before: cur_stage.fit_percent,
                            fit_percent_after: st.fit_percent,
                            bic_delta: st.bic - cur_stage.bic,
                        };
                        take_fitted_values(&mut accepted, &f.params);
                        for e in &extra {
                            last_why.remove(e);
                            let params = candidates::effect_params(&m, e, n_base_modes)
                                .iter()
                                .filter_map(|n| f.params.get(n).map(|v| (n.clone(), v)))
                                .collect();
                            accepted.push(AcceptedEffect {
                                name: e.clone(),
                                evidence: format!(
                                    "added with {} to a final model that predicted the \
                                     held-out runs at {:.2} %: together, refitted as `flexarm \
                                     identify` fits, {:.2} % (estimation BIC {:+.1})",
                                    extra.join(", "),
                                    cur_stage.fit_percent,
                                    st.fit_percent,
                                    st.bic - cur_stage.bic
                                ),
                                gain,
                                params,
                                drop_one: None,
                                accepted_with: None,
                            });
                        }
                        cur_model = m;
                        cur_fit = f;
                        cur_stage = st;
                        identify_kept = true;
                    }
                }
                Err(e) => notes.push(format!(
                    "completion: {} added to the final model: the refit failed ({e})",
                    extra.join(", ")
                )),
            }
        }
        lap(&mut stages, "completion");
    }
    // Strongest first (cli.md): the greedy order depends on what was in the model when each
    // effect was screened (separation cannot help an undamped, frictionless model whose
    // force rings and drifts), so the accepted effects are ranked by what removing each one
    // from the final model costs on the held-out runs, the others kept and refitted.
    //
    // Backward step: an accepted effect whose removal (the rest refitted) costs less than
    // `min_gain_percent` held-out points fails the acceptance test against the final model,
    // and is removed (the weakest first, then the ranking is redone). An effect the greedy
    // search took while the model still lacked others can lose its use once they are in;
    // and a screening fit moves every parameter, so part of a candidate's gain is only
    // those parameters' extra iterations (sweep seed 27: a 22 kHz "filter" gained 6 points
    // in screening, 0.2 of them its own).
    //
    // Pass 0 ranks and prunes; pass 1 (after a kept repetition of the identify-grade fit,
    // below) only ranks again, against the repeated fit.
    let mut rank_pass = 0;
    loop {
        while !accepted.is_empty() {
            let tag = if rank_pass == 0 {
                ""
            } else {
                " (after the repeated fit)"
            };
            let values = cur_model.params().to_map();
            let force_now = force_fit(&cur_stage, &split.held_out, &floor_ids);
            let mut withouts: Vec<Option<(ArmModel, FitResult, StageFit)>> = Vec::new();
            for i in 0..accepted.len() {
                let effects = effects_without(&base, &accepted, i);
                let without = || -> Result<(ArmModel, FitResult, StageFit)> {
                    let (m1, f1) = fit_all_free(
                        &base,
                        rig,
                        &effects,
                        &values,
                        &screen,
                        method,
                        settings.screen_lm_iters,
                    )?;
                    let st = stage(&m1, data, &val_i, method, f64::NAN, &floor_ids, by)?;
                    Ok((m1, f1, st))
                };
                match without() {
                    Ok((m1, f1, st)) => {
                        let d = DropOne {
                            force_fit_loss: force_now - force_fit(&st, &split.held_out, &floor_ids),
                            fit_loss: cur_stage.fit_percent - st.fit_percent,
                        };
                        notes.push(format!(
                            "drop-one{tag}: without {}: held-out {:.2} % (−{:.2}), contact force \
                         {:.1} % (−{:.2})",
                            accepted[i].name,
                            st.fit_percent,
                            d.fit_loss,
                            force_now - d.force_fit_loss,
                            d.force_fit_loss
                        ));
                        accepted[i].drop_one = Some(d);
                        withouts.push(Some((m1, f1, st)));
                    }
                    Err(e) => {
                        notes.push(format!(
                        "drop-one: without {}: the refit failed ({e}); ranked by its acceptance \
                         gain",
                        accepted[i].name
                    ));
                        withouts.push(None);
                    }
                }
            }
            // What taking each effect out costs with every other value kept (no refit): an
            // effect whose fitted magnitude does nothing in the final model costs nothing
            // then, while the short drop-one refit can cost more than the effect itself
            // (sweep seed 27 with the direct start: a 38 kHz "filter" cost 1.06 points
            // through the refit, 0.15 outright). The backward step prunes on the smaller.
            let outright: Vec<Option<f64>> = if settings.prune && rank_pass == 0 {
                (0..accepted.len())
                    .map(|i| {
                        let effects = effects_without(&base, &accepted, i);
                        let m = candidates::build(&base, rig, &effects, &values).ok()?;
                        let st = stage(&m, data, &val_i, method, f64::NAN, &floor_ids, by).ok()?;
                        let loss = cur_stage.fit_percent - st.fit_percent;
                        notes.push(format!(
                            "drop-one: without {}, nothing refitted: held-out {:.2} % (−{loss:.2})",
                            accepted[i].name, st.fit_percent
                        ));
                        Some(loss).filter(|l| l.is_finite())
                    })
                    .collect()
            } else {
                vec![None; accepted.len()]
            };
            let weakest = accepted
                .iter()
                .enumerate()
                .filter_map(|(i, a)| {
                    let refit = a.drop_one?.fit_loss;
                    Some((i, refit.min(outright[i].unwrap_or(refit))))
                })
                .filter(|(i, loss)| {
                    loss.is_finite() && *loss < settings.min_gain_percent && withouts[*i].is_some()
                })
                .min_by(|a, b| a.1.total_cmp(&b.1));
            // The state before a removal, to undo it when the identify-grade refit without
            // the effect fits worse than the model with it (below); kept only when a removal
            // follows and that refit runs.
            let before_prune =
                (settings.prune && rank_pass == 0 && weakest.is_some() && settings.identify_final)
                    .then(|| {
                        (
                            accepted.clone(),
                            cur_model.clone(),
                            cur_fit.clone(),
                            cur_stage.clone(),
                            identify_kept,
                        )
                    });
            let pruned = match (settings.prune && rank_pass == 0, weakest) {
                (true, Some((i, loss))) => {
                    let (m1, f1, mut st) = withouts[i].take().expect("filtered on is_some");
                    match bic_of(&m1, &est.runs, method, f1.criteria.k) {
                        Ok(b) => {
                            st.bic = b;
                            let gone = accepted.remove(i);
                            notes.push(format!(
                                "backward step: {} removed: without it the model loses \
                                 {loss:+.2} held-out points, refitted or not (needs ≥ {:.2}); \
                                 held-out {:.2} → {:.2} % (refitted)",
                                gone.name,
                                settings.min_gain_percent,
                                cur_stage.fit_percent,
                                st.fit_percent
                            ));
                            last_why.insert(
                                gone.name.clone(),
                                RejectedEffect {
                                    name: gone.name.clone(),
                                    why: format!(
                                        "accepted as cause {} (held-out {:.2} → {:.2} %), but \
                                     removing it from the final model loses only {loss:+.2} \
                                     held-out points, the rest refitted or not \
                                     (needs ≥ {:.2}): taken out again",
                                        i + 1,
                                        gone.gain.fit_percent_before,
                                        gone.gain.fit_percent_after,
                                        settings.min_gain_percent
                                    ),
                                    screened: Some(gone.gain),
                                },
                            );
                            take_fitted_values(&mut accepted, &f1.params);
                            for a in accepted.iter_mut() {
                                a.drop_one = None;
                                if a.accepted_with.as_deref() == Some(gone.name.as_str()) {
                                    a.accepted_with = None;
                                    a.evidence.push_str(&format!(
                                        " (`{}`, accepted with it, was taken out again by the \
                                     backward step)",
                                        gone.name
                                    ));
                                }
                            }
                            cur_model = m1;
                            cur_fit = f1;
                            cur_stage = st;
                            true
                        }
                        Err(e) => {
                            notes.push(format!(
                                "backward step: {} not removed: the model without it has no BIC \
                             ({e})",
                                accepted[i].name
                            ));
                            false
                        }
                    }
                }
                _ => false,
            };
            if !pruned {
                rank_strongest_first(&mut accepted, settings.min_gain_percent);
                lap(&mut stages, "drop-one ranking");
                break;
            }
            lap(&mut stages, "drop-one ranking and backward step");
            identify_kept = false;
            if settings.identify_final {
                identify_kept = keep_refit_if_better(
                    "identify-grade fit after the backward step",
                    scoring.identify_grade(&cur_model),
                    settings.min_gain_percent,
                    KeepWhen::LowerBic,
                    (&mut cur_model, &mut cur_fit, &mut cur_stage),
                    &mut accepted,
                    &mut notes,
                );
                lap(&mut stages, "identify-grade fit after the backward step");
                // The removal was decided on screening-grade refits (or on none); checked
                // with the fitter the final model was fitted with. When the model without
                // the effect, refitted as `flexarm identify` fits, still loses
                // `min_gain_percent` held-out points against the model with it, the effect
                // goes back in (sweep seed 17: a separation whose removal cost 0.37 points
                // outright lost 0.91 after the identify-grade refit).
                if let Some((acc0, m0, f0, st0, kept0)) = before_prune
                    .filter(|b| cur_stage.fit_percent < b.3.fit_percent - settings.min_gain_percent)
                {
                    let gone: Vec<String> = acc0
                        .iter()
                        .filter(|a| !accepted.iter().any(|b| b.name == a.name))
                        .map(|a| a.name.clone())
                        .collect();
                    for g in &gone {
                        last_why.remove(g);
                    }
                    notes.push(format!(
                        "backward step undone: without {} the model refitted as `flexarm \
                         identify` fits predicts the held-out runs at {:.2} % against {:.2} % \
                         with it (a loss above {:.2} points); it stays",
                        gone.join(", "),
                        cur_stage.fit_percent,
                        st0.fit_percent,
                        settings.min_gain_percent
                    ));
                    accepted = acc0;
                    cur_model = m0;
                    cur_fit = f0;
                    cur_stage = st0;
                    identify_kept = kept0;
                    rank_strongest_first(&mut accepted, settings.min_gain_percent);
                    break;
                }
            }
        }
        if rank_pass == 1 {
            break;
        }
        rank_pass = 1;
        // The identify-grade fit is not idempotent: its staged start re-runs the grids from
        // the values it is given, so started again from its own optimum it can go further
        // (sweep seed 48 after the swap: held-out 62.9 → 77.0 → 88.4 %, ζ₁ from −99 % to
        // within 20 % of the truth). While the final model still fits poorly and the last
        // identify-grade fit was kept, it is repeated from there, at most twice, for as long as
        // it gains `min_gain_percent` held-out points and lowers the estimation BIC. It runs
        // after the backward step: the drop-one refits are short, and against a repeated
        // identify-grade fit they would keep effects the final model does not need (two
        // single-separation floors kept a false damping that way).
        let mut repeated = false;
        if settings.repeat_identify {
            for k in 0..IDENTIFY_REPEATS {
                if !identify_kept || cur_stage.fit_percent >= SWAP_BELOW_FIT_PERCENT {
                    break;
                }
                let before = cur_stage.fit_percent;
                let kept = keep_refit_if_better(
                    &format!("identify-grade fit repeated ({})", k + 1),
                    scoring.identify_grade(&cur_model),
                    settings.min_gain_percent,
                    KeepWhen::LowerBic,
                    (&mut cur_model, &mut cur_fit, &mut cur_stage),
                    &mut accepted,
                    &mut notes,
                );
                repeated |= kept;
                identify_kept = kept && cur_stage.fit_percent >= before + settings.min_gain_percent;
                lap(&mut stages, "identify-grade fit repeated");
            }
        }
        if !repeated {
            break;
        }
    }
    // Contact polish. Over whole records whose force loops cycle through impacts, the cost
    // in the contact parameters is a field of needles, and the search's values can stay where
    // its screening put them (sweep seed 50: gap 40 µm, restitution 0.3 and the rig's sensor
    // damping 0.02 against the truth's 35.6 µm, 0.145 and 0.0159, each moved by less than
    // 0.2 % by the final fit). Where a measured force loop does not settle, the separation is
    // in the final model and its fit left every contact parameter within [`POLISH_UNMOVED`]
    // of its start (values the data never estimated), they are re-estimated on the first
    // impacts ([`crate::fit::polish_contact`]). The whole records' held-out fit cannot judge
    // them there (it measures how long a replayed cycle stays in phase: seed 50's truth
    // predicts them at 76.8 %, the greedy values at 58.3 %), so the polished values are judged
    // on the first [`POLISH_JUDGE_WINDOW_S`] of every held-out run and kept unless they
    // predict those `min_gain_percent` points worse. (Polished wherever a loop does not settle,
    // seed 44's contact, which the identify-grade fit had estimated, went from 91.7 to 67.1 %
    // held-out for a restitution from −18 to +24 %: `docs/diagnose.md`, section 23.)
    let may_polish = settings.polish_contact
        && !settled
        && accepted.iter().any(|a| a.name == "contact_separation");
    // Every free contact parameter as the final fit left it, when each is within
    // `POLISH_UNMOVED` of its start (empty otherwise).
    let contact_at_start: Vec<String> = if may_polish {
        cur_fit
            .estimates
            .iter()
            .filter(|e| crate::fit::POLISHED_CONTACT.contains(&e.name.as_str()))
            .map(|e| {
                let unmoved =
                    (e.value - e.initial).abs() <= POLISH_UNMOVED * e.initial.abs().max(1e-6);
                unmoved.then(|| format!("{} {:.4e} (from {:.4e})", e.name, e.value, e.initial))
            })
            .collect::<Option<Vec<_>>>()
            .unwrap_or_default()
    } else {
        Vec::new()
    };
    if !contact_at_start.is_empty() {
        notes.push(format!(
            "contact polish: a measured force loop does not settle and the final fit left the \
             contact where it started it: {}",
            contact_at_start.join(", ")
        ));
        let judged = |m: &ArmModel| -> Result<f64> {
            let head = FitData {
                runs: data
                    .runs
                    .iter()
                    .map(|r| truncate(r, POLISH_JUDGE_WINDOW_S))
                    .collect(),
                notes: Vec::new(),
            };
            Ok(stage(m, &head, &val_i, method, f64::NAN, &floor_ids, by)?.fit_percent)
        };
        let polished =
            crate::fit::polish_contact(&cur_model, &cur_fit, &est, method).and_then(|f| {
                let Some(f) = f else { return Ok(None) };
                let m = cur_model.with_params(&f.params)?;
                // The polished fit's criteria are already those of the estimation runs'
                // third-difference weighted residuals (`bic_of`'s).
                let st = stage(&m, data, &val_i, method, f.criteria.bic, &floor_ids, by)?;
                Ok(Some((judged(&cur_model)?, judged(&m)?, m, f, st)))
            });
        match polished {
            Ok(Some((before, after, m, f, st))) => {
                let keep = after >= before - settings.min_gain_percent;
                let values = crate::fit::POLISHED_CONTACT
                    .iter()
                    .filter_map(|n| {
                        Some(format!(
                            "{n} {:.4e} → {:.4e}",
                            cur_fit.params.get(n)?,
                            f.params.get(n)?
                        ))
                    })
                    .collect::<Vec<_>>()
                    .join(", ");
                notes.push(format!(
                    "contact polish: {values}; held-out \
                     fit on the first {POLISH_JUDGE_WINDOW_S} s of each run {before:.2} → \
                     {after:.2} %, on the whole records {:.2} → {:.2} %: {}",
                    cur_stage.fit_percent,
                    st.fit_percent,
                    if keep { "kept" } else { "not kept" }
                ));
                if keep {
                    take_fitted_values(&mut accepted, &f.params);
                    cur_model = m;
                    cur_fit = f;
                    cur_stage = st;
                }
            }
            Ok(None) => {}
            Err(e) => notes.push(format!("contact polish: failed ({e})")),
        }
        lap(&mut stages, "contact polish");
    }
    // Rejected: screened and never accepted, or never proposed.
    let on = cur_model.effects.names();
    let mut rejected = Vec::new();
    for name in &settings.candidates {
        if on.contains(&name.as_str()) {
            continue;
        }
        if let Some(r) = last_why.remove(name) {
            rejected.push(r);
            continue;
        }
        // Against the final model: what its signatures say now.
        let s: Vec<&Signature> = sigs
            .iter()
            .filter(|s| s.points_to.contains(name) && !s.fired)
            .collect();
        let why = if s.is_empty() {
            "no signature points to it".to_string()
        } else {
            format!(
                "no signature against the final model: {}",
                s.iter()
                    .map(|s| format!("{} {:.4} ≤ {:.4} {}", s.name, s.value, s.threshold, s.unit))
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        };
        rejected.push(RejectedEffect {
            name: name.clone(),
            why,
            screened: None,
        });
    }

    // What the data bound only loosely in the final model (its fit's notes).
    for n in cur_fit
        .notes
        .iter()
        .filter(|n| crate::fit::is_loose_estimate_note(n))
    {
        notes.push(format!("final model: {n}"));
    }
    // Stability.
    let critical_kf = match settings.stability {
        Some((kv, fd)) if base.sensor.is_some() => {
            let d =
                baseline_model.discretize(Configuration::Locked, baseline_model.sample_period_s)?;
            let b = stability::critical_kf(&d, kv, 10.0, 1e-4);
            let f = stability::replay_critical_kf(&cur_model, kv, fd, 0.5, 1e-3)?;
            Some(CriticalKf {
                kv,
                fd,
                baseline: b,
                final_model: f,
            })
        }
        _ => None,
    };
    lap(&mut stages, "stability");
    // The final model's reported fit % is the free-run one whatever decided, with its
    // horizon scores beside it.
    cur_stage.fit_percent = cur_stage.free_run_fit_percent;
    if cur_stage.horizons.len() < crate::horizon::DEFAULT_HORIZONS_S.len() {
        cur_stage.horizons = held_out_horizons(
            &cur_model,
            data,
            &val_i,
            method,
            &floor_ids,
            &crate::horizon::DEFAULT_HORIZONS_S,
        )?;
        lap(&mut stages, "horizon scores");
    }
    let mut finding = finding_text(
        &baseline_signatures,
        &accepted,
        &baseline,
        &cur_stage,
        critical_kf.as_ref(),
        baseline_name(&base),
    );
    if let Score::Horizon(h) = by {
        let at = |st: &StageFit| {
            st.horizons
                .iter()
                .find(|x| x.horizon_s == h)
                .map_or(f64::NAN, |x| x.fit_percent)
        };
        finding.push_str(&format!(
            " The free-run held-out fit % could not rank models (baseline {:.2} %, within \
             ±{HORIZON_BELOW_FIT_PERCENT} % of 0, with a held-out force loop that does not \
             settle): \
             candidates were compared on the held-out fit % of predictions {:.0} ms ahead \
             from the measured state (baseline {:.2} %, final {:.2} %), and the gains above \
             are in that score.",
            baseline.fit_percent,
            1e3 * h,
            at(&baseline),
            at(&cur_stage)
        ));
    }
    Ok(Diagnosis {
        split,
        baseline,
        baseline_fit,
        signatures: baseline_signatures,
        residual_tests,
        effects: accepted,
        rejected,
        final_fit: cur_stage,
        score: by.name(),
        fit: cur_fit,
        final_model: cur_model,
        baseline_model,
        critical_kf,
        stages,
        finding,
        notes,
    })
}

fn fmt_opt(x: Option<f64>) -> String {
    x.map(|v| format!("{v:.3}"))
        .unwrap_or_else(|| "none below the scan limit".into())
}

/// What the baseline model is, in words: the paper's locked-contact model where the rig has
/// a force sensor, the free link (Appendix A) where it has none.
pub fn baseline_name(base: &ArmModel) -> &'static str {
    if base.sensor.is_some() {
        "locked-contact"
    } else {
        "free-link"
    }
}

/// The finding in one paragraph, from the measured numbers.
fn finding_text(
    sigs: &[Signature],
    accepted: &[AcceptedEffect],
    baseline: &StageFit,
    fin: &StageFit,
    kf: Option<&CriticalKf>,
    baseline_name: &str,
) -> String {
    let get = |n: &str| sigs.iter().find(|s| s.name == n);
    let mut s = String::new();
    if accepted.is_empty() {
        s.push_str(&format!(
            "The {baseline_name} baseline explains the held-out runs to {:.1} % and no \
             signature of a missing effect passes its noise threshold: nothing is added.",
            baseline.fit_percent
        ));
        return s;
    }
    s.push_str(&format!(
        "The {baseline_name} baseline fits the held-out runs to {:.1} %. ",
        baseline.fit_percent
    ));
    if let Some(sep) = get("separation").filter(|x| x.fired) {
        s.push_str(&format!("{}. ", capitalise(&sep.detail)));
    }
    if let Some(d) = get("delay").filter(|x| x.runs > 0) {
        s.push_str(&format!("{}. ", capitalise(&d.detail)));
    }
    if let Some(i) = get("impacts").filter(|x| x.fired) {
        s.push_str(&format!("{}. ", capitalise(&i.detail)));
    }
    let first = &accepted[0];
    s.push_str(&format!("The first cause named is `{}`", first.name));
    if first.name == "contact_separation" {
        s.push_str(
            " (the tip separates from the sensor, which the locked-contact assumption forbids)",
        );
    }
    if accepted.iter().any(|a| a.drop_one.is_some()) {
        s.push_str(&format!(
            ". Causes, strongest first (held-out fit lost when each is removed from the final \
             model and the rest refitted: contact force / all signals): {}",
            accepted
                .iter()
                .map(|a| match a.drop_one {
                    Some(d) => format!(
                        "`{}` ({:.1} / {:.1} points)",
                        a.name, d.force_fit_loss, d.fit_loss
                    ),
                    None => format!("`{}` (refit without it failed)", a.name),
                })
                .collect::<Vec<_>>()
                .join(", ")
        ));
        let mut order: Vec<&AcceptedEffect> = accepted.iter().collect();
        order.sort_by(|a, b| {
            a.gain
                .fit_percent_before
                .total_cmp(&b.gain.fit_percent_before)
        });
        // A pair accepted together is one step: "`a` and `b` together (…)".
        let mut steps: Vec<String> = Vec::new();
        let mut done: Vec<&str> = Vec::new();
        for a in &order {
            if done.contains(&a.name.as_str()) {
                continue;
            }
            done.push(&a.name);
            let names = match &a.accepted_with {
                Some(b) => {
                    done.push(b);
                    format!("`{}` and `{b}` together", a.name)
                }
                None => format!("`{}`", a.name),
            };
            steps.push(format!(
                "{names} ({:.1} → {:.1} %, BIC {:+.0})",
                a.gain.fit_percent_before, a.gain.fit_percent_after, a.gain.bic_delta
            ));
        }
        s.push_str(&format!(
            ". Accepted one at a time as {}",
            steps.join(", then ")
        ));
    } else {
        s.push_str(&format!(
            " (held-out fit {:.1} → {:.1} %, BIC {:+.0})",
            first.gain.fit_percent_before, first.gain.fit_percent_after, first.gain.bic_delta
        ));
    }
    s.push('.');
    s.push_str(&format!(
        " The extended model fits the held-out runs to {:.1} %.",
        fin.fit_percent
    ));
    if let Some(k) = kf {
        s.push_str(&format!(
            " Critical K_f (K_v = {}): {} for the locked baseline, {} for the extended model.",
            k.kv,
            fmt_opt(k.baseline),
            fmt_opt(k.final_model)
        ));
    }
    s
}

fn capitalise(t: &str) -> String {
    let mut c = t.chars();
    match c.next() {
        Some(f) => f.to_uppercase().collect::<String>() + c.as_str(),
        None => String::new(),
    }
}

/// The final model's parameter set (helper for writers).
pub fn final_param_set(d: &Diagnosis) -> ParamSet {
    d.fit.params.clone()
}
