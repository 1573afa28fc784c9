//! Fitting a campaign: initial estimates from the data (spectral peaks of the `free_random`
//! runs, breakaway torque of the `torque_ramp` runs), Nelder–Mead from there, then
//! Levenberg–Marquardt on the output-error problem ([`crate::problem`]); covariance and 95 %
//! intervals at the optimum (log-parameter intervals transformed back), fit %, NRMSE,
//! AIC/BIC/FPE, residual whiteness and input–residual cross-correlation per run and signal.

use crate::campaign::FitData;
use crate::error::{IdentifyError, Result};
use crate::lm::{self, FitStatus, LmSettings, NelderMeadSettings};
use crate::problem::{Method, OeProblem};
use crate::spectral::{find_resonances_frf, frf_h1, PeakConfig, WelchConfig};
use crate::{dist, initial, stats};
use flexarm_simulate::{ArmModel, ParamSet};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Settings of [`fit_campaign`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FitSettings {
    /// Names of the parameters to move; `None`: [`default_free`].
    pub free: Option<Vec<String>>,
    /// How closed-loop runs are driven.
    pub method: Method,
    /// Nelder–Mead iterations (0: skip the derivative-free start).
    pub nelder_mead_iters: u64,
    /// Levenberg–Marquardt iterations.
    pub lm_iters: u64,
    /// Use the data-driven initial estimates (spectral, breakaway); otherwise start from
    /// the values of the model given.
    pub initial_estimates: bool,
    /// Noise re-estimation passes: after a fit, each block's noise level is set to the RMS
    /// of its residual (the maximum-likelihood weight of a Gaussian output error with one
    /// unknown variance per signal and run) and LM refines again. 0: keep the
    /// third-difference estimates of [`crate::problem::noise_sigma`].
    #[serde(default = "default_reweight")]
    pub reweight_passes: u64,
    /// With `initial_estimates`: place the modal frequencies and the sensor stiffness from
    /// the resonances measured in the runs ([`crate::start`]) before anything else.
    #[serde(default = "default_data_start")]
    pub data_start: bool,
    /// With `initial_estimates`: the staged grid searches before LM (delay, friction,
    /// modes ×0.5–1.6, damping on the free runs; sensor stiffness, filter × delay on the
    /// contact runs). Off: LM starts from the spectral/breakaway estimates directly (much
    /// cheaper; what diagnose's screening baseline uses).
    #[serde(default = "default_staged")]
    pub staged_start: bool,
    /// Secant Jacobian updates allowed in a row in every LM of the fit
    /// ([`LmSettings::secant_updates`]; 0: a finite-difference Jacobian after every
    /// accepted step).
    #[serde(default = "default_secant")]
    pub secant_updates: u64,
    /// After the final LM, scan the breakaway level alone and refine again from a lower
    /// cost ([`static_friction_scan`]).
    #[serde(default = "default_static_scan")]
    pub static_scan: bool,
    /// Starts of the whole procedure (1: the model given only). Each further start scales
    /// every free parameter of the model by a factor drawn in [0.5, 1.5] (on the rigid rig,
    /// whose data-driven start sets every free parameter, that start instead); the optimum
    /// of lowest cost on one common weighting is kept ([`fit_campaign`]).
    #[serde(default = "default_starts")]
    pub starts: u64,
    /// Seed of the further starts' factors.
    #[serde(default = "default_start_seed")]
    pub start_seed: u64,
    /// With the closed-loop replay: fit the campaign with the direct replay as well, refine
    /// that optimum with the closed-loop replay (LM from there, no grids), and keep it when
    /// its cost on the data's noise levels is below the closed-loop fit's. The direct
    /// replay's cost is smooth where a replayed loop limit-cycles or goes unstable in the
    /// model while the staged start is still far off, so its staged start reaches the
    /// basin the closed-loop one misses (`docs/diagnose.md`, section 18).
    #[serde(default)]
    pub direct_start: bool,
    /// With `initial_estimates` and `staged_start`, one start: further starts (drawn as
    /// [`FitSettings::starts`] draws them) when the fit's LM ends `Stalled` within
    /// [`EARLY_STALL_ITERS`] iterations, every pass together. Such an LM never left the
    /// staged start: no step it tried lowered the cost (on the identify sweep, seed 1's
    /// start with ζ₁ at the damping grid's edge, +67 %, and seed 14's). The optimum of lowest
    /// cost on the data's noise levels is kept, as [`multi_start`] keeps it. 0: none.
    #[serde(default = "default_stall_restarts")]
    pub stall_restarts: u64,
    /// With the closed-loop replay (not on the rigid rig): refine the optimum by LM with the
    /// direct replay (the plant driven by the logged torque) and widen each 95 % interval to
    /// hold that refinement's interval too; the estimates stay the closed-loop fit's.
    /// Under white measurement noise the closed-loop replay carries an error of its own
    /// realisation that no residual-based covariance sees (its noise-free replay cannot
    /// follow the real run's stick-slip timing, `docs/intervals.md`) and the direct replay
    /// does not; under a coloured torque disturbance it is the other way round
    /// (`tests/feedback_bias.rs`). The hull of the two intervals holds the truth when either
    /// one does. It adds about a fifth to a fit (the bench: 1.95 s against 1.64 s).
    #[serde(default = "default_direct_intervals")]
    pub direct_intervals: bool,
    /// After the final LM (and the static scan), step the breakaway level by whole D/A
    /// counts of the rig's torque quantiser, refitting Coulomb and viscous friction at each
    /// level, while that lowers the cost ([`breakaway_level_search`]). The quantised torque
    /// crosses a breakaway level only at whole counts, so the cost is flat in the static
    /// level within a count and jumps between counts: LM cannot move it from one count to
    /// the next, and the fit can settle a count or two off with the Coulomb level traded
    /// against it (identify sweep seed 4: static +2.3 %, Coulomb −0.8 %, two counts up).
    /// No effect without a D/A quantiser or with the static level fixed.
    #[serde(default = "default_breakaway_search")]
    pub breakaway_search: bool,
    /// How stage 1 of the staged start places Coulomb and viscous friction before its LM
    /// ([`FrictionGrid`]).
    #[serde(default)]
    pub friction_grid: FrictionGrid,
    /// With `initial_estimates` and `staged_start`, one start: when the fit's cost over the
    /// runs replayed open loop ([`open_loop_noise_ratio`]) is above this many times half
    /// their residual count (the cost of a model that replays them to their sensor noise),
    /// the whole fit is run again with the other [`FrictionGrid`], and the fit of lower
    /// cost on every run ([`common_cost`]) kept. 0 (the default): never. On the identify
    /// sweep's 20 seeds, at 2 it reran 4 fits and kept the other grid's on seeds 4 and 19
    /// (open-loop ratio 3.75 and 3.14 against 1.37 and 1.18 at the truth); but the ratio
    /// at the truth itself reaches 2.35 there and a correct fit of the whole-fit bench
    /// sits at 4.6, so no threshold separates the two, and on the bench it doubles the fit
    /// (3.4 s against 1.9 s): an option for accuracy over speed (`identify/README.md`).
    #[serde(default = "default_regrid_above")]
    pub regrid_above: f64,
    /// After the final LM, the static scan and the breakaway search: probe the cost with the
    /// Coulomb level moved by up to ±0.5 % along the Coulomb–viscous ridge and along its
    /// profile, and go on with LM from a probe of lower cost ([`friction_ridge_search`]).
    /// LM can stop on a ledge of the stick-slip runs' cost along that ridge (identify sweep
    /// seeds 4 and 19: 1.89 and 1.99 × n/2 on the data's noise levels against 1.24 and 1.24
    /// after the search). No effect unless both levels are free.
    #[serde(default = "default_ridge_search")]
    pub ridge_search: bool,
    /// Last, LM with the static friction level held where the scan and the searches left
    /// it; its end point, with the Jacobian there, is the fit's when it costs less
    /// ([`static_held_lm`]); the direct-replay refinement of the intervals holds it too. The
    /// cost is a staircase in the static level (a torque ramp breaks away on the same sample
    /// for every level within one D/A count) and the optimum can sit on a step's edge: every
    /// LM step that lowers the level by a hair falls off it (the cost of seed 9 of the
    /// identify sweep rose by 1.3·10⁵ there), so LM stops with the other parameters short of
    /// their optimum (seeds 9 and 20: the sensor filter −15.8 and −21.0 % off; held, +4.7 and
    /// −5.3 %, at lower costs). Not with per-direction levels (`friction_static_neg_nm`
    /// free): on the stiction sweep the held LM lowered the cost of starts whose negative
    /// level was further off (seed 3: −7.7 → −13.0 %) and fewer breakaway intervals held the
    /// truth (17 and 13 of 20 against 20 and 16). No effect unless the static level is free.
    #[serde(default = "default_static_hold")]
    pub static_hold: bool,
    /// After the start (and the reweighting on it), before the final LM: minimise the
    /// multiple-shooting cost over windows that grow from the parameters reached, and start
    /// the final free-run LM from its optimum ([`crate::shooting`]). `None` (the default):
    /// no shooting stage.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shooting: Option<crate::shooting::ShootingSettings>,
}

/// How stage 1 of the staged start grids Coulomb and viscous friction on the free-motion
/// runs (the torque ramp's slide carries them; they trade against each other, r ≈ −0.99).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FrictionGrid {
    /// On the first pass, the grid of Coulomb (0.50–0.95 of the breakaway in 0.05 steps)
    /// × viscous (10 levels, 10⁻⁴–10⁻² N·m·s) jointly, then coordinate-wise on every pass.
    /// Coordinate-wise alone, a coarse Coulomb level picks the viscous level that makes up
    /// for it and stays there (identify sweep seed 14: Coulomb +11 %, viscous −38 %, the
    /// torque ramp's cost ×116 of the truth's after stage 1's LM).
    #[default]
    Joint,
    /// Coordinate-wise only: Coulomb (8 levels), then viscous (9 levels), on every pass.
    Coordinate,
}

impl FrictionGrid {
    /// The other grid ([`FitSettings::regrid_above`]).
    pub fn other(self) -> Self {
        match self {
            FrictionGrid::Joint => FrictionGrid::Coordinate,
            FrictionGrid::Coordinate => FrictionGrid::Joint,
        }
    }

    /// `joint` or `coordinate`.
    pub fn as_str(self) -> &'static str {
        match self {
            FrictionGrid::Joint => "joint",
            FrictionGrid::Coordinate => "coordinate",
        }
    }
}

fn default_ridge_search() -> bool {
    true
}

fn default_static_hold() -> bool {
    true
}

fn default_regrid_above() -> f64 {
    0.0
}

fn default_breakaway_search() -> bool {
    true
}

fn default_direct_intervals() -> bool {
    true
}

fn default_stall_restarts() -> u64 {
    3
}

/// LM iterations (every pass together) within which a `Stalled` end counts as early
/// ([`FitSettings::stall_restarts`]).
pub const EARLY_STALL_ITERS: u64 = 2;

fn default_starts() -> u64 {
    1
}

fn default_start_seed() -> u64 {
    0x5747
}

fn default_static_scan() -> bool {
    true
}

fn default_secant() -> u64 {
    4
}

fn default_staged() -> bool {
    true
}

fn default_data_start() -> bool {
    true
}

fn default_reweight() -> u64 {
    1
}

impl Default for FitSettings {
    fn default() -> Self {
        FitSettings {
            free: None,
            method: Method::ClosedLoop,
            nelder_mead_iters: 40,
            lm_iters: 40,
            initial_estimates: true,
            reweight_passes: default_reweight(),
            data_start: default_data_start(),
            staged_start: default_staged(),
            secant_updates: default_secant(),
            static_scan: default_static_scan(),
            starts: default_starts(),
            start_seed: default_start_seed(),
            direct_start: false,
            stall_restarts: default_stall_restarts(),
            direct_intervals: default_direct_intervals(),
            breakaway_search: default_breakaway_search(),
            friction_grid: FrictionGrid::default(),
            regrid_above: default_regrid_above(),
            ridge_search: default_ridge_search(),
            static_hold: default_static_hold(),
            shooting: None,
        }
    }
}

impl FitSettings {
    /// These settings without the searches that follow the final LM: the breakaway-level
    /// search and range ([`FitSettings::breakaway_search`]), the friction ridge search
    /// ([`FitSettings::ridge_search`]) and the static-level hold
    /// ([`FitSettings::static_hold`]). For refits from an optimum and for diagnose, whose
    /// sweeps did not measure them.
    pub fn without_final_searches(self) -> Self {
        FitSettings {
            breakaway_search: false,
            ridge_search: false,
            static_hold: false,
            ..self
        }
    }
}

/// The parameters moved by default: everything the effects and the locked model bring that
/// the standard experiments excite (modal frequencies and damping, friction, sensor
/// stiffness, delay, filter cut-off). Inertia, sensor mass, contact gap/restitution/sensor
/// damping and the torque limit stay fixed unless named. A rig that states a `command_gain`
/// (logs in device counts) moves it and the hub inertia too: they are the two scales the
/// counts hide (the link's response to the command, and the hub's share of its inertia).
pub fn default_free(p: &ParamSet) -> Vec<String> {
    let counts = p.get("command_gain").is_some();
    p.params
        .iter()
        .filter(|q| {
            let n = q.name.as_str();
            (n.starts_with("mode") && (n.ends_with("_hz") || n.ends_with("_zeta")))
                || n.starts_with("friction_")
                || n == "sensor_stiffness_n_per_m"
                || n == "actuation_delay_s"
                || n == "sensor_filter_hz"
                || n == "joint_inertia_kg_m2"
                || n == "torque_offset_nm"
                || n.starts_with("contact_")
                || n == "sensor_zeta"
                || n == "torque_limit_nm"
                || n == "command_gain"
                || (counts && n == "hub_inertia_kg_m2")
        })
        .map(|q| q.name.clone())
        .collect()
}

/// One fitted parameter.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Estimate {
    /// Name.
    pub name: String,
    /// Value (SI).
    pub value: f64,
    /// Unit.
    pub unit: String,
    /// Initial value (after the data-driven estimates).
    pub initial: f64,
    /// 95 % interval (`None`: not identifiable).
    pub interval_95: Option<(f64, f64)>,
    /// Whether the data determine it.
    pub identifiable: bool,
}

/// Quality of the fit of one signal of one run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BlockFit {
    /// Run id.
    pub run_id: String,
    /// Signal.
    pub signal: String,
    /// Noise level used as weight.
    pub sigma: f64,
    /// MATLAB `compare` fit %.
    pub fit_percent: f64,
    /// NRMSE.
    pub nrmse: f64,
    /// Residual whiteness (Ljung–Box, 99 %) passed.
    pub white: bool,
    /// Input (`tau_cmd`)–residual independence (lags ≥ 0, 99 %) passed.
    pub independent_of_input: bool,
}

/// |r| from which [`FitResult::correlated`] lists a pair.
pub const STRONG_CORRELATION: f64 = 0.95;

/// The correlation of two parameter estimates.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Correlation {
    /// First parameter.
    pub a: String,
    /// Second parameter.
    pub b: String,
    /// Correlation coefficient of the estimates (in the fit's scaling: log for log-scaled
    /// parameters).
    pub r: f64,
}

/// Result of [`fit_campaign`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FitResult {
    /// `converged`, `max_iterations`, `stalled`, ... (from LM).
    pub status: FitStatus,
    /// Mean fit % over the run signals.
    pub fit_percent: f64,
    /// Mean NRMSE over the run signals.
    pub nrmse: f64,
    /// AIC/BIC/FPE of the weighted residuals with the free-parameter count.
    pub criteria: stats::InformationCriteria,
    /// The fitted parameter set (all parameters, free and fixed).
    pub params: ParamSet,
    /// Free parameters with intervals.
    pub estimates: Vec<Estimate>,
    /// Free parameters the data do not determine.
    pub non_identifiable: Vec<String>,
    /// Pairs of identifiable free parameters whose estimates are correlated by
    /// |r| ≥ [`STRONG_CORRELATION`] (from the same covariance as the intervals): the data
    /// determine a combination of the two better than either (a delay and a filter cut-off
    /// far above Nyquist both read as lag). Largest |r| first.
    #[serde(default)]
    pub correlated: Vec<Correlation>,
    /// Per run and signal.
    pub blocks: Vec<BlockFit>,
    /// Method used.
    pub method: Method,
    /// Cost `½‖r‖²` at the start, after Nelder–Mead, at the end.
    pub cost: [f64; 3],
    /// LM iterations.
    pub lm_iterations: u64,
    /// The LM (every pass, the static scan's too) ended `Stalled` within
    /// [`EARLY_STALL_ITERS`] iterations, before the breakaway-level search
    /// ([`FitSettings::breakaway_search`]) moved on from it: what
    /// [`FitSettings::stall_restarts`] answers.
    #[serde(default)]
    pub stalled_early: bool,
    /// Simulations of one run each, over the whole fit (staged grids and every LM stage).
    pub simulations: u64,
    /// Seconds spent in those simulations (model set-up and replay included).
    pub simulate_s: f64,
    /// Wall time of the whole fit in s.
    pub elapsed_s: f64,
    /// Notes on the initial estimates.
    pub notes: Vec<String>,
    /// How the start of the frequency-setting parameters was found from the measured
    /// resonances ([`crate::start`]); `None` when none was tried.
    #[serde(default)]
    pub start: Option<crate::start::DataStart>,
    /// What the shooting stage did ([`FitSettings::shooting`]); `None` when it was off or
    /// could not run (a note says why).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shooting: Option<crate::shooting::ShootingReport>,
}

/// [`block_fits`] of `problem` at `p`, with their mean fit % and mean NRMSE.
fn block_quality(problem: &OeProblem<'_>, p: &ParamSet) -> (Vec<BlockFit>, f64, f64) {
    let blocks = block_fits(problem, p);
    let nb = blocks.len().max(1) as f64;
    let fit_percent = blocks.iter().map(|b| b.fit_percent).sum::<f64>() / nb;
    let nrmse = blocks.iter().map(|b| b.nrmse).sum::<f64>() / nb;
    (blocks, fit_percent, nrmse)
}

/// Fit quality of every residual block of `problem` at parameters `p`: fit %, NRMSE, and the
/// residual whiteness and input (`tau_cmd`)–residual independence tests (lags ≥ 0, 99 %).
/// A block whose simulation failed gets fit % −∞ and fails both tests.
pub fn block_fits(problem: &OeProblem<'_>, p: &ParamSet) -> Vec<BlockFit> {
    let sims = problem.simulate_blocks(p);
    problem
        .blocks()
        .iter()
        .zip(&sims)
        .map(|(b, s)| {
            let run = &problem.runs()[b.run];
            let y = problem.measured(b);
            let mut fit = BlockFit {
                run_id: run.run_id.clone(),
                signal: b.signal.as_str().into(),
                sigma: b.sigma,
                fit_percent: f64::NEG_INFINITY,
                nrmse: f64::INFINITY,
                white: false,
                independent_of_input: false,
            };
            if let Some(s) = s {
                let e: Vec<f64> = s.iter().zip(y).map(|(s, y)| (y - s) / b.sigma).collect();
                let lag = 25.min(e.len() / 4).max(1);
                fit.fit_percent = stats::fit_percent(y, s).unwrap_or(f64::NEG_INFINITY);
                fit.nrmse = stats::nrmse(y, s).unwrap_or(f64::INFINITY);
                fit.white = stats::autocorrelation_test(&e, lag)
                    .map(|t| t.passes)
                    .unwrap_or(false);
                fit.independent_of_input = stats::cross_correlation_test(&run.tau_cmd, &e, lag)
                    .map(|t| t.positive.passes)
                    .unwrap_or(false);
            }
            fit
        })
        .collect()
}

/// Data-driven starting values, written into `p` (only for names in `free`).
pub fn initial_estimates(
    model: &ArmModel,
    data: &FitData,
    p: &mut ParamSet,
    free: &[String],
) -> Vec<String> {
    initial_estimates_placed(model, data, p, free, false)
}

/// [`initial_estimates`]; with `modes_placed` the modal frequencies were placed by
/// [`crate::start::data_start`] and the free-motion peak's move of mode 1 is not applied.
fn initial_estimates_placed(
    model: &ArmModel,
    data: &FitData,
    p: &mut ParamSet,
    free: &[String],
    modes_placed: bool,
) -> Vec<String> {
    let mut notes = Vec::new();
    let is_free = |n: &str| free.iter().any(|f| f == n);
    // Modal frequencies: free-motion resonances of tau_cmd → theta_dot (Fig. 6), mapped onto
    // the modal ω_i by the ratio to the nominal model's free-motion frequencies.
    if model.n_modes() > 0 {
        let nominal = {
            let (mm, kk) = model.free_matrices();
            ArmModel::natural_hz(&mm, &kk).unwrap_or_default()
        };
        let nominal: Vec<f64> = nominal.into_iter().filter(|h| *h > 1e-6).collect();
        let mut found: Vec<Vec<(f64, Option<f64>)>> = vec![Vec::new(); nominal.len()];
        // The strong peaks (≥ 10 dB, coherence ≥ 0.8) of each free run, lowest first: the
        // first one common to every run places mode 1 when the start's is far off.
        let mut strong_runs: Vec<Vec<f64>> = Vec::new();
        // The joint's rigid inertia, for the position loop's own resonance √(k_p/J).
        let j_rigid = {
            let (mm, _) = model.free_matrices();
            (mm.nrows() > 0).then(|| mm[(0, 0)])
        };
        for r in data.runs.iter().filter(|r| r.experiment == "free_random") {
            let Some(thd) = &r.theta_dot else { continue };
            let fs = 1.0 / r.sample_period_s;
            let Ok(cfg) = WelchConfig::for_record(r.len(), 8) else {
                continue;
            };
            let Ok(frf) = frf_h1(&r.tau_cmd, thd, fs, &cfg) else {
                continue;
            };
            let peaks = find_resonances_frf(
                &frf,
                &PeakConfig {
                    min_coherence: 0.5,
                    ..PeakConfig::default()
                },
            );
            // Above twice the position loop's resonance (free_random runs are logged under a
            // position loop, whose closed-loop pole shows as a peak of a few Hz).
            let kp = r.meta("position_kp").and_then(|v| v.parse::<f64>().ok());
            let f_loop = match (kp, j_rigid) {
                (Some(kp), Some(j)) if kp > 0.0 && j > 0.0 => {
                    (kp / j).sqrt() / (2.0 * std::f64::consts::PI)
                }
                _ => 0.0,
            };
            let mut strong: Vec<f64> = peaks
                .iter()
                .filter(|pk| {
                    pk.prominence_db >= 10.0
                        && pk.coherence.is_some_and(|c| c >= 0.8)
                        && pk.hz > 2.0 * f_loop
                })
                .map(|pk| pk.hz)
                .collect();
            strong.sort_by(f64::total_cmp);
            strong_runs.push(strong);
            for (i, f0) in nominal.iter().enumerate() {
                if let Some(pk) = peaks
                    .iter()
                    .filter(|pk| (pk.hz / f0 - 1.0).abs() < 0.15)
                    .min_by(|a, b| (a.hz - f0).abs().total_cmp(&(b.hz - f0).abs()))
                {
                    found[i].push((pk.hz / f0, pk.zeta));
                }
            }
        }
        let common: Vec<f64> = match strong_runs.split_first() {
            Some((first, rest)) => first
                .iter()
                .filter_map(|&hz| {
                    let mut all = vec![hz];
                    for other in rest {
                        all.push(*other.iter().find(|o| (*o / hz - 1.0).abs() < 0.05)?);
                    }
                    Some(all.iter().sum::<f64>() / all.len() as f64)
                })
                .collect(),
            None => Vec::new(),
        };
        // The staged start's grids search ×0.5–1.6 around the start: a start whose mode 1 is
        // off by more (a rig file far from the arm) cannot reach the data's mode. When the
        // start's first free-motion frequency is more than 15 % from the first strong peak
        // common to every run, mode 1 is moved onto it (the grids then refine it; friction
        // shifts that peak by a few percent). Only within ×0.55–2 of the start (a missing peak
        // shifts the order: the next one is ×2.5 or more away), and mode 1 only: the higher
        // peaks move by up to 30 % under stick-slip, and moving mode 2 onto them made the
        // 20-seed sweep worse.
        let target = common
            .first()
            .zip(nominal.first())
            .map(|(&hz, &f0)| (hz, hz / f0))
            .filter(|&(_, ratio)| {
                !modes_placed
                    && is_free("mode1_hz")
                    && (ratio - 1.0).abs() > 0.15
                    && (0.55..=2.0).contains(&ratio)
            })
            .map(|(hz, _)| hz);
        if let Some(target) = target {
            // The free-motion frequency depends on every modal frequency (and the hub): scale
            // mode 1 by its free-frequency ratio until it sits on the peak (fixed-point steps).
            for _ in 0..20 {
                let Ok(m) = model.with_params(p) else { break };
                let (mm, kk) = m.free_matrices();
                let now = ArmModel::natural_hz(&mm, &kk)
                    .unwrap_or_default()
                    .into_iter()
                    .find(|h| *h > 1e-6);
                let (Some(f), Some(v)) = (now, p.get("mode1_hz")) else {
                    break;
                };
                if p.set("mode1_hz", v * target / f).is_err() || (target / f - 1.0).abs() < 1e-4 {
                    break;
                }
            }
            notes.push(format!(
                "mode1_hz: start moved to {:.3} Hz, onto the free-motion FRF's strong peak 1 at \
                 {target:.2} Hz (the start's free-motion frequency {:.2} Hz was off by more than \
                 15 %)",
                p.get("mode1_hz").unwrap_or(f64::NAN),
                nominal[0]
            ));
            found[0].clear();
        }
        for (i, f) in found.iter().enumerate() {
            if f.is_empty() {
                continue;
            }
            let ratio = f.iter().map(|v| v.0).sum::<f64>() / f.len() as f64;
            let name = format!("mode{}_hz", i + 1);
            // Within 15 % of the start: reported, not used (under stick-slip the free-motion
            // FRF is distorted by friction: peaks shifted by several percent, bandwidths
            // several times the modal damping); the staged start's output-error grids search
            // ×0.5–1.6 around the start instead. Starts further off were moved above.
            if is_free(&name) {
                notes.push(format!(
                    "{name}: free-motion FRF peak at {:.2} Hz (×{ratio:.4} of nominal; not used)",
                    nominal[i] * ratio
                ));
            }
            let zs: Vec<f64> = f.iter().filter_map(|v| v.1).collect();
            let zname = format!("mode{}_zeta", i + 1);
            if is_free(&zname) && !zs.is_empty() {
                let z = zs.iter().sum::<f64>() / zs.len() as f64;
                notes.push(format!(
                    "{zname}: FRF half-power bandwidth {z:.4} (not used)"
                ));
            }
        }
    }
    // Rigid joint: the inverse-dynamics least squares of [`crate::rigid`] (filtered
    // differentiation of θ, regressor of θ̈, θ̇, sign θ̇ and 1) on the rows of every run with
    // an angle, stacked; the output-error fit refines it. When the stacked rows cannot
    // separate Coulomb friction from the offset (every run moves one way), the runs' own
    // estimates are pooled by rows instead, from the runs that move both ways if any.
    // The regression has no scale of its own: its estimates may lie decades from the rig's
    // values (a 100 kg axis on the built-in rig), and the bounds are placed around them
    // ([`ParamSet::set_start`]); the offset's around the rms command.
    let mut viscous_ref: Option<f64> = None;
    if is_rigid(model) {
        let runs: Vec<_> = data
            .runs
            .iter()
            .filter_map(|r| {
                let th = r.theta.as_ref().filter(|t| t.len() >= 50)?;
                let cfg = crate::rigid::RigidConfig::new(r.sample_period_s).ok()?;
                Some((th.as_slice(), r.tau_cmd.as_slice(), cfg))
            })
            .collect();
        let joint = crate::rigid::fit_rigid_joint_runs(&runs)
            .ok()
            .filter(|f| f.uncertainty.identifiable.iter().all(|&b| b));
        let est = match joint {
            Some(f) => RigidEstimates {
                values: f.params().map(|(_, v)| v),
                rows: f.rows,
                speed_rms: f.speed_rms,
                torque_rms: f.torque_rms,
            },
            None => pooled_rigid_estimates(data),
        };
        if est.rows > 0 {
            if is_free("torque_offset_nm") && est.torque_rms > 0.0 {
                let _ = p.set_scale("torque_offset_nm", est.torque_rms);
            }
            let what = format!("from inverse-dynamics least squares ({} rows)", est.rows);
            for (name, v) in crate::rigid::PARAM_NAMES.iter().zip(est.values) {
                // The regression's τ₀ is what the command supplies against the bias; the
                // model's torque_offset_nm is the bias added at the joint: its negative.
                let v = if *name == "torque_offset_nm" { -v } else { v };
                if is_free(name) {
                    notes.extend(place_start(p, name, v, &what).map(|(_, n)| n));
                }
            }
            viscous_ref = p
                .get("friction_coulomb_nm")
                .map(|c| c / est.speed_rms)
                .filter(|b| b.is_finite() && *b > 0.0);
        }
    }
    // Static friction: breakaway torque of the torque ramps; Coulomb at 80 % of it.
    if is_free("friction_static_nm") || is_free("friction_coulomb_nm") {
        let thr = model
            .chain
            .as_ref()
            .map(|c| 5.0 * c.angle_per_count_rad())
            .unwrap_or(1e-4)
            .max(1e-5);
        let mut bs = Vec::new();
        let mut ramp_rms = Vec::new();
        for r in data.runs.iter().filter(|r| r.experiment == "torque_ramp") {
            let Some(th) = &r.theta else { continue };
            if let Ok(Some(b)) = initial::breakaway_torque(th, &r.tau_cmd, thr) {
                bs.push(b.torque_nm.abs());
                let n = r.tau_cmd.len().max(1) as f64;
                ramp_rms.push((r.tau_cmd.iter().map(|t| t * t).sum::<f64>() / n).sqrt());
            }
        }
        if !bs.is_empty() {
            let s = bs.iter().sum::<f64>() / bs.len() as f64;
            // A breakaway below 10⁻³ of the ramp's rms torque is a count of noise, not
            // stiction (1e-4 N·m on the paper's ramps).
            let floor = 1e-3 * ramp_rms.iter().sum::<f64>() / ramp_rms.len() as f64;
            if s > floor {
                let what = "breakaway of the torque ramps";
                if model.n_modes() > 0 || model.sensor.is_some() {
                    let _ = p.set_start("friction_coulomb_nm", 0.8 * s);
                }
                match place_start(p, "friction_static_nm", s, what) {
                    Some((true, _)) => notes.push(format!(
                        "friction_static_nm: breakaway at {s:.4} N·m (torque ramp)"
                    )),
                    Some((false, n)) => notes.push(n),
                    None => {}
                }
            }
        }
    }
    // Keep static above Coulomb for the transform.
    if let (Some(s), Some(c)) = (p.get("friction_static_nm"), p.get("friction_coulomb_nm")) {
        if s <= c * 1.001 {
            let _ = p.set_start("friction_static_nm", c * 1.05);
        }
    }
    if let (Some(s), Some(c)) = (
        p.get("friction_static_neg_nm"),
        p.get("friction_coulomb_neg_nm"),
    ) {
        if s <= c * 1.001 {
            let _ = p.set_start("friction_static_neg_nm", c * 1.05);
        }
    }
    // A zero viscous level cannot start a log parameter: 10⁻³ of the data's viscous scale
    // (`F_c / θ̇_rms`, the level whose torque at the rms speed equals Coulomb's), or 10⁻³
    // N·m·s/rad without one.
    if let Some(v) = p.get("friction_viscous_nms") {
        let b = viscous_ref.unwrap_or(1.0);
        if v <= 1e-6 * b {
            let _ = p.set_start("friction_viscous_nms", 1e-3 * b);
        }
    }
    notes
}

/// Moves the start of `name` to the data-driven estimate `v` (`what`: where it came from)
/// and places its bounds around it; whether the start is `v`, and the note to keep. An
/// estimate beyond a bound the rig file states starts on that bound, and the note says so
/// (the fit's end on it is reported again); one the rule cannot take (a negative level, not
/// finite) leaves the start where it was. `None`: no such parameter.
fn place_start(p: &mut ParamSet, name: &str, v: f64, what: &str) -> Option<(bool, String)> {
    let q = p.param(name)?.clone();
    if p.set_start(name, v).is_ok() {
        return Some((true, format!("{name}: {v:.5e} {what}")));
    }
    let stated = q.stated.as_ref();
    let beyond = match (
        stated.and_then(|s| s.upper).filter(|hi| v > *hi),
        stated
            .and_then(|s| s.lower)
            .filter(|lo| v < *lo && *lo > 0.0),
    ) {
        (Some(hi), _) => Some((hi, "above its upper")),
        (None, Some(lo)) => Some((lo, "below its lower")),
        (None, None) => None,
    };
    let note = match beyond {
        Some((b, side)) if v.is_finite() && p.set_start(name, b).is_ok() => format!(
            "{name}: the estimate {v:.5e} {what} lies {side} bound {b:.5e} {} ({}); the fit \
             starts on the bound",
            q.unit,
            q.bound_origin(side.ends_with("lower"))
        ),
        _ => format!(
            "{name}: the estimate {v:.5e} {what} is not a usable start (bounds [{:.4e}, {:.4e}], \
             {}); the start stays {:.5e} {}",
            q.lower,
            q.upper,
            q.rule.describe(),
            q.value,
            q.unit
        ),
    };
    Some((false, note))
}

/// Fits `model` (its effects are those fitted; its values the fallback start) to `data`.
pub fn fit_campaign(model: &ArmModel, data: &FitData, settings: &FitSettings) -> Result<FitResult> {
    if settings.direct_intervals && settings.method == Method::ClosedLoop && !is_rigid(model) {
        let closed = FitSettings {
            direct_intervals: false,
            ..settings.clone()
        };
        let fit = fit_campaign(model, data, &closed)?;
        return Ok(with_direct_intervals(model, data, &closed, fit));
    }
    if settings.direct_start && settings.method == Method::ClosedLoop && !is_rigid(model) {
        return direct_started(model, data, settings);
    }
    if settings.starts <= 1 {
        let first = regridded(
            model,
            data,
            settings,
            fit_once(model, data, settings, None)?,
        );
        if settings.stall_restarts == 0
            || !(settings.initial_estimates && settings.staged_start)
            || !first.stalled_early
        {
            return Ok(first);
        }
        let (status, iters) = (first.status, first.lm_iterations);
        let mut f = multi_start(
            model,
            data,
            &FitSettings {
                starts: 1 + settings.stall_restarts,
                ..settings.clone()
            },
            Some(first),
        )?;
        f.notes.push(format!(
            "LM ended {status:?} after {iters} iteration(s): {} further start(s) tried",
            settings.stall_restarts
        ));
        return Ok(f);
    }
    multi_start(model, data, settings, None)
}

/// `2 ½‖r‖² / n` at `p` over the runs replayed open loop (torque ramps, steps: no
/// feedback loop whose noise path a replay cannot follow), on the data's third-difference
/// noise levels ([`common_cost`]): about 1 for a model that replays them to their sensor
/// noise (0.27–2.35 at the truth on the identify sweep's 20 seeds: stick-slip timing and
/// the noise estimates spread it). `None` without such a run; ∞ when the model cannot be
/// simulated there.
pub fn open_loop_noise_ratio(
    model: &ArmModel,
    data: &FitData,
    free: &[String],
    method: Method,
    p: &ParamSet,
) -> Option<f64> {
    let Ok(m) = model.with_params(p) else {
        return Some(f64::INFINITY);
    };
    let Ok(all) = OeProblem::new(&m, p, free, &data.runs, method) else {
        return Some(f64::INFINITY);
    };
    let open = open_loop_runs(&m, &all);
    if open.is_empty() {
        return None;
    }
    let Ok(pr) = OeProblem::new(&m, p, free, &open, method) else {
        return Some(f64::INFINITY);
    };
    let r = pr.residuals_at(p);
    let c = half_sq(&r);
    Some(if c.is_finite() && !r.is_empty() {
        2.0 * c / r.len() as f64
    } else {
        f64::INFINITY
    })
}

/// [`FitSettings::regrid_above`] after the fit `first`: when its open-loop runs' cost on the
/// data's noise levels is above the threshold, the fit again with the other
/// [`FrictionGrid`]; the lower cost over every run is kept, with a note on both (`first` as
/// it was when the second fit fails).
fn regridded(
    model: &ArmModel,
    data: &FitData,
    settings: &FitSettings,
    mut first: FitResult,
) -> FitResult {
    if !(settings.regrid_above > 0.0 && settings.initial_estimates && settings.staged_start)
        || is_rigid(model)
    {
        return first;
    }
    let free = settings
        .free
        .clone()
        .unwrap_or_else(|| default_free(&model.params()));
    let Some(ratio) = open_loop_noise_ratio(model, data, &free, settings.method, &first.params)
    else {
        return first;
    };
    if ratio <= settings.regrid_above {
        return first;
    }
    let other = FitSettings {
        friction_grid: settings.friction_grid.other(),
        ..settings.clone()
    };
    let (a, b) = (
        settings.friction_grid.as_str(),
        other.friction_grid.as_str(),
    );
    match fit_once(model, data, &other, None) {
        Ok(second) => {
            let c1 = common_cost(model, data, &free, settings.method, &first.params);
            let c2 = common_cost(model, data, &free, settings.method, &second.params);
            let keep_second = c2 < c1;
            let note = format!(
                "regrid: with the {a} friction grid the open-loop runs cost {ratio:.2} × n/2 \
                 on the data's noise levels (above {}); the fit again with the {b} grid: cost \
                 {c2:.1} against {c1:.1} on every run, kept the {} grid's",
                settings.regrid_above,
                if keep_second { b } else { a }
            );
            let (sims, sim_s, el) = (first.simulations, first.simulate_s, first.elapsed_s);
            let (sims2, sim_s2, el2) = (second.simulations, second.simulate_s, second.elapsed_s);
            let mut kept = if keep_second { second } else { first };
            kept.notes.push(note);
            kept.simulations = sims + sims2;
            kept.simulate_s = sim_s + sim_s2;
            kept.elapsed_s = el + el2;
            kept
        }
        Err(e) => {
            first.notes.push(format!(
                "regrid: with the {a} friction grid the open-loop runs cost {ratio:.2} × n/2 \
                 on the data's noise levels (above {}); the fit with the {b} grid failed ({e})",
                settings.regrid_above
            ));
            first
        }
    }
}

/// [`FitSettings::direct_intervals`] once the closed-loop fit `fit` has run (`settings`:
/// its settings): LM with the direct replay from its optimum, on the data's third-difference
/// noise levels (no grids, no noise re-estimation, no static-friction scan: the direct
/// replay's residuals are the sensor noise, and the refinement costs a third of the fit's
/// LM stages or less), then each interval widened to the hull of the
/// two, and the loose-estimate notes redone on the widened intervals. When the refinement
/// fails, `fit` is returned as it was, with a note.
fn with_direct_intervals(
    model: &ArmModel,
    data: &FitData,
    settings: &FitSettings,
    mut fit: FitResult,
) -> FitResult {
    let t0 = std::time::Instant::now();
    let direct = model
        .with_params(&fit.params)
        .map_err(IdentifyError::from)
        .and_then(|m| {
            fit_campaign(
                &m,
                data,
                &FitSettings {
                    method: Method::Direct,
                    initial_estimates: false,
                    staged_start: false,
                    nelder_mead_iters: 0,
                    starts: 1,
                    direct_start: false,
                    direct_intervals: false,
                    reweight_passes: 0,
                    static_scan: false,
                    // With the static level held for the fit's last LM, the direct
                    // replay's LM holds it too: it would otherwise stop on the same
                    // step's edge.
                    static_hold: settings.static_hold,
                    ..settings.clone().without_final_searches()
                },
            )
        });
    let d = match direct {
        Ok(d) => d,
        Err(e) => {
            fit.notes.push(format!(
                "direct intervals: the direct-replay refinement failed ({e}); the intervals \
                 are the closed-loop fit's alone"
            ));
            return fit;
        }
    };
    let before = loose_estimate_notes(&fit.estimates, &fit.params);
    let mut widened = Vec::new();
    for e in fit.estimates.iter_mut() {
        let Some(de) = d.estimates.iter().find(|x| x.name == e.name) else {
            continue;
        };
        if let (Some((a, b)), Some((p, q))) = (e.interval_95, de.interval_95) {
            let hull = (a.min(p), b.max(q));
            if hull != (a, b) {
                widened.push(format!(
                    "{} ({:+.3} %)",
                    e.name,
                    100.0 * (de.value / e.value - 1.0)
                ));
            }
            e.interval_95 = Some(hull);
        }
    }
    fit.notes.retain(|n| !before.contains(n));
    fit.notes
        .extend(loose_estimate_notes(&fit.estimates, &fit.params));
    let moves = if widened.is_empty() {
        String::new()
    } else {
        format!(" (its estimate against this one: {})", widened.join(", "))
    };
    fit.notes.push(format!(
        "direct intervals: LM with the direct replay from this optimum ended {:?} after {} \
         iteration(s); {} of {} intervals widened to hold its intervals too{moves}",
        d.status,
        d.lm_iterations,
        widened.len(),
        fit.estimates.len(),
    ));
    fit.simulations += d.simulations;
    fit.simulate_s += d.simulate_s;
    fit.elapsed_s += t0.elapsed().as_secs_f64();
    fit
}

/// [`fit_campaign`] with `settings.direct_start` (closed-loop replay): the closed-loop fit,
/// and the direct-replay fit refined by closed-loop LM from its optimum; the lower cost on
/// the data's third-difference noise levels is kept, with a note on both. When one of the
/// two fails the other is returned; when both fail, the closed-loop fit's error.
fn direct_started(model: &ArmModel, data: &FitData, settings: &FitSettings) -> Result<FitResult> {
    let closed = FitSettings {
        direct_start: false,
        ..settings.clone()
    };
    let stock = fit_campaign(model, data, &closed);
    direct_start_after(model, data, settings, stock)
}

/// The rest of [`fit_campaign`] with `settings.direct_start` once its closed-loop fit
/// (`stock`: `settings` with `direct_start` off) has run: the direct-replay fit refined
/// closed-loop, and the cheaper of the two on the data's noise levels, as
/// [`FitSettings::direct_start`] describes. For a caller that looks at the closed-loop fit
/// first (diagnose skips the direct start where every force loop settles and that fit
/// already predicts the held-out runs well).
pub fn direct_start_after(
    model: &ArmModel,
    data: &FitData,
    settings: &FitSettings,
    stock: Result<FitResult>,
) -> Result<FitResult> {
    if settings.method != Method::ClosedLoop || is_rigid(model) {
        return stock;
    }
    let t0 = std::time::Instant::now();
    let closed = FitSettings {
        direct_start: false,
        ..settings.clone()
    };
    let free = settings
        .free
        .clone()
        .unwrap_or_else(|| default_free(&model.params()));
    let stock_s = stock.as_ref().map_or(0.0, |s| s.elapsed_s);
    let direct = fit_campaign(
        model,
        data,
        &FitSettings {
            method: Method::Direct,
            ..closed.clone()
        },
    );
    let refined = direct.and_then(|d| {
        let m = model.with_params(&d.params)?;
        let mut f = fit_campaign(
            &m,
            data,
            &FitSettings {
                initial_estimates: false,
                staged_start: false,
                nelder_mead_iters: 0,
                starts: 1,
                ..closed.clone()
            },
        )?;
        f.simulations += d.simulations;
        f.simulate_s += d.simulate_s;
        Ok(f)
    });
    let cost_of = |f: &FitResult| common_cost(model, data, &free, Method::ClosedLoop, &f.params);
    let (mut best, note) = match (stock, refined) {
        (Ok(s), Ok(r)) => {
            let (cs, cr) = (cost_of(&s), cost_of(&r));
            let (sims, sim_s) = (s.simulations + r.simulations, s.simulate_s + r.simulate_s);
            let (mut keep, what) = if cr < cs {
                (r, "the direct-replay start")
            } else {
                (s, "the closed-loop fit")
            };
            keep.simulations = sims;
            keep.simulate_s = sim_s;
            let note = format!(
                "direct start: closed-loop fit cost {cs:.6e}, direct-replay fit refined \
                 closed-loop {cr:.6e} (data noise levels); kept {what}"
            );
            (keep, note)
        }
        (Ok(s), Err(e)) => (
            s,
            format!("direct start: the direct-replay fit failed ({e})"),
        ),
        (Err(e), Ok(r)) => (
            r,
            format!("direct start: the closed-loop fit failed ({e}); kept the direct-replay start"),
        ),
        (Err(e), Err(_)) => return Err(e),
    };
    best.notes.push(note);
    best.elapsed_s = stock_s + t0.elapsed().as_secs_f64();
    Ok(best)
}

/// [`fit_campaign`] with `settings.starts > 1`: the whole procedure from the model given
/// and from `starts − 1` models with every free parameter scaled by a factor drawn in
/// [0.5, 1.5] (static friction kept above Coulomb), as robot-identification benchmarks
/// perturb their starts. On the rigid rig, whose data-driven start sets every free
/// parameter, the factors scale that start instead. Each fit re-estimates its own noise
/// weights, so the optima are compared on one weighting, the data's third-difference noise
/// levels ([`crate::problem::noise_sigma`]); the lowest is returned, with notes on how many
/// starts reached it (within 1 %) and the others' costs. A start that fails is noted; the
/// first start's error is returned when every start fails.
fn multi_start(
    model: &ArmModel,
    data: &FitData,
    settings: &FitSettings,
    mut first: Option<FitResult>,
) -> Result<FitResult> {
    let t0 = std::time::Instant::now();
    let free = settings
        .free
        .clone()
        .unwrap_or_else(|| default_free(&model.params()));
    let once = FitSettings {
        starts: 1,
        stall_restarts: 0,
        ..settings.clone()
    };
    let first_s = first.as_ref().map_or(0.0, |f| f.elapsed_s);
    let mut rng = crate::rng::SplitMix64::new(settings.start_seed);
    let mut fits: Vec<(u64, FitResult, f64)> = Vec::new();
    let mut first_err = None;
    let mut notes = Vec::new();
    for i in 0..settings.starts {
        // On the rigid rig the data-driven start (inverse dynamics, breakaway) sets every
        // free parameter, so a start perturbed before it would be the same start again:
        // there the factors scale the data-driven start itself.
        let after_estimates = i > 0 && settings.initial_estimates && is_rigid(model);
        if i == 0 {
            if let Some(f) = first.take() {
                let cost = common_cost(model, data, &free, settings.method, &f.params);
                fits.push((i, f, cost));
                continue;
            }
        }
        let start = if i == 0 || after_estimates {
            model.clone()
        } else {
            match perturbed_start(model, &free, &mut || rng.range(0.5, 1.5)) {
                Ok(m) => m,
                Err(e) => {
                    notes.push(format!("start {i}: not a valid model ({e})"));
                    continue;
                }
            }
        };
        let mut factor = || rng.range(0.5, 1.5);
        let perturb: Option<&mut dyn FnMut() -> f64> = if after_estimates {
            Some(&mut factor)
        } else {
            None
        };
        match fit_once(&start, data, &once, perturb) {
            Ok(f) => {
                let cost = common_cost(model, data, &free, settings.method, &f.params);
                fits.push((i, f, cost));
            }
            Err(e) => {
                notes.push(format!("start {i}: {e}"));
                first_err.get_or_insert(e);
            }
        }
    }
    let Some(best_i) = (0..fits.len()).min_by(|&a, &b| fits[a].2.total_cmp(&fits[b].2)) else {
        return Err(first_err.unwrap_or_else(|| IdentifyError::Param {
            name: "starts".into(),
            reason: "no start gave a valid model".into(),
        }));
    };
    let best_cost = fits[best_i].2;
    let same = fits.iter().filter(|f| f.2 <= best_cost * 1.01).count();
    let (sims, sim_s) = fits.iter().fold((0, 0.0), |a, f| {
        (a.0 + f.1.simulations, a.1 + f.1.simulate_s)
    });
    let costs: Vec<String> = fits
        .iter()
        .map(|f| format!("{}: ×{:.3}", f.0, f.2 / best_cost))
        .collect();
    let (best_start, mut best, _) = fits.swap_remove(best_i);
    best.notes.push(format!(
        "multi-start: {same} of {} starts within 1 % of the best cost on common weights \
         (kept: start {best_start}; cost over the best per start: {})",
        settings.starts,
        costs.join(", ")
    ));
    best.notes.extend(notes);
    best.simulations = sims;
    best.simulate_s = sim_s;
    best.elapsed_s = first_s + t0.elapsed().as_secs_f64();
    Ok(best)
}

/// `model` with every parameter named in `free` multiplied by `factor()` (drawn once per
/// parameter, in order), and each breakaway level raised to 1.1 × its Coulomb level where
/// it fell below (the static-over-Coulomb coordinate needs it): a perturbed start of
/// [`multi_start`] and of the sweep's robustness report.
pub fn perturbed_start(
    model: &ArmModel,
    free: &[String],
    factor: &mut dyn FnMut() -> f64,
) -> Result<ArmModel> {
    let mut p = model.params();
    perturb_params(&mut p, free, factor);
    Ok(model.with_params(&p)?)
}

/// The parameter step of [`perturbed_start`], on a parameter set.
fn perturb_params(p: &mut ParamSet, free: &[String], factor: &mut dyn FnMut() -> f64) {
    for name in free {
        if let Some(v) = p.get(name) {
            let _ = p.set(name, v * factor());
        }
    }
    for (st, co) in [
        ("friction_static_nm", "friction_coulomb_nm"),
        ("friction_static_neg_nm", "friction_coulomb_neg_nm"),
    ] {
        if let (Some(s), Some(c)) = (p.get(st), p.get(co)) {
            if s <= c {
                let _ = p.set(st, c * 1.1);
            }
        }
    }
}

/// `½‖r‖²` at `p` with the data's third-difference noise weights: one weighting for every
/// start of [`multi_start`] (∞ when the model cannot be built or simulated). Each fit's own
/// cost carries its re-estimated weights (½‖r‖² ≈ n/2 for every one).
pub fn common_cost(
    model: &ArmModel,
    data: &FitData,
    free: &[String],
    method: Method,
    p: &ParamSet,
) -> f64 {
    let Ok(m) = model.with_params(p) else {
        return f64::INFINITY;
    };
    match OeProblem::new(&m, p, free, &data.runs, method) {
        Ok(pr) => {
            let c = half_sq(&pr.residuals_at(p));
            if c.is_finite() {
                c
            } else {
                f64::INFINITY
            }
        }
        Err(_) => f64::INFINITY,
    }
}

/// The built-in `rigid` kind of model: no link modes, no sensor.
fn is_rigid(model: &ArmModel) -> bool {
    model.n_modes() == 0 && model.sensor.is_none()
}

/// One start of [`fit_campaign`]. `perturb`: factors applied to every free parameter after the data-driven initial
/// estimates (a further start of [`multi_start`] on the rigid rig).
fn fit_once(
    model: &ArmModel,
    data: &FitData,
    settings: &FitSettings,
    perturb: Option<&mut dyn FnMut() -> f64>,
) -> Result<FitResult> {
    let t0 = std::time::Instant::now();
    let sims0 = crate::problem::thread_sim_stats();
    let mut p = model.params();
    let free = settings.free.clone().unwrap_or_else(|| default_free(&p));
    for f in &free {
        if p.get(f).is_none() {
            return Err(IdentifyError::Param {
                name: f.clone(),
                reason: format!(
                    "not a parameter of this model (known: {})",
                    p.params
                        .iter()
                        .map(|q| q.name.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            });
        }
    }
    for q in p.params.iter_mut() {
        q.free = free.contains(&q.name);
    }
    let start_p = p.clone();
    let data_start = if settings.initial_estimates
        && settings.data_start
        && crate::start::resonances_are_linear(model)
    {
        crate::start::data_start(model, data, &mut p, &free)
    } else {
        None
    };
    let placed = data_start.as_ref().is_some_and(|s| s.source == "data");
    let mut notes = if settings.initial_estimates {
        initial_estimates_placed(model, data, &mut p, &free, placed)
    } else {
        Vec::new()
    };
    if let Some(s) = &data_start {
        notes.insert(
            0,
            format!(
                "start from the {}: {}{}",
                if placed { "data" } else { "rig file" },
                s.reason,
                if placed {
                    format!(
                        " ({})",
                        summary(
                            &p,
                            &s.moved.iter().map(|m| m.name.clone()).collect::<Vec<_>>()
                        )
                    )
                } else {
                    String::new()
                }
            ),
        );
    }
    if let Some(factor) = perturb {
        perturb_params(&mut p, &free, factor);
        notes.push(format!(
            "start perturbed after the data-driven estimates: {}",
            summary(&p, &free)
        ));
    }
    let lm_settings = LmSettings {
        max_iters: settings.lm_iters,
        // The cost sits at n/2 ± √(n/2): relative changes of 1e-6 and steps of 1e-6 of a
        // parameter are far below anything the data resolve.
        ftol: 1e-7,
        xtol: 1e-7,
        secant_updates: settings.secant_updates,
        ..LmSettings::default()
    };
    if settings.initial_estimates && settings.staged_start {
        let placed: Vec<String> = match &data_start {
            Some(s) if placed => s.moved.iter().map(|m| m.name.clone()).collect(),
            _ => Vec::new(),
        };
        p = staged_start(
            model,
            data,
            p,
            &free,
            &placed,
            settings,
            &lm_settings,
            &mut notes,
        )?;
    }
    let mut prof = Profile::start();
    let mut problem = OeProblem::new(model, &p, &free, &data.runs, settings.method)?;
    let x_start = problem.to_x(&start_p)?;
    let initial_p = problem.params_at(&x_start)?;
    let cost0 = half_sq(&lm::LeastSquaresProblem::residuals(&problem, &x_start));
    let x0 = problem.to_x(&p)?;
    if settings.initial_estimates && settings.staged_start && settings.reweight_passes > 0 {
        // The staged start already fits every block: weight each by its residual RMS there
        // (the re-estimation below would do it after a first LM; done first, that LM does
        // not spend its iterations under the third-difference weights, which undervalue
        // every block whose model error exceeds its sensor noise).
        weight_by_residuals_at(&mut problem, &x0)?;
    }
    let (x0, shooting) = match &settings.shooting {
        Some(sh) => {
            match crate::shooting::shooting_homotopy(model, &problem, &x0, sh, &lm_settings) {
                Ok((x, rep)) => {
                    notes.push(format!(
                        "shooting: windows of {} s ({} stage(s)), free-run cost {:.1} -> {:.1}{}",
                        rep.stages
                            .iter()
                            .map(|st| format!("{:.3}", st.window_s))
                            .collect::<Vec<_>>()
                            .join(", "),
                        rep.stages.len(),
                        rep.free_run_cost_before,
                        rep.free_run_cost_after,
                        if rep.accepted {
                            ""
                        } else {
                            " (higher: the final LM starts from the start instead)"
                        }
                    ));
                    prof.lap("shooting stages", &mut notes);
                    (x, Some(rep))
                }
                Err(e) => {
                    notes.push(format!("shooting: not run ({e})"));
                    (x0, None)
                }
            }
        }
        None => (x0, None),
    };
    let (cost_nm, mut rep) = if settings.nelder_mead_iters > 0 && !settings.initial_estimates {
        let mut nm = NelderMeadSettings::relative(&x0, 0.0);
        nm.simplex_step = problem
            .transforms()
            .iter()
            .zip(&x0)
            .map(|(t, x)| match t {
                crate::problem::Transform::Linear => 0.1 * x.abs().max(1e-4),
                _ => 0.05,
            })
            .collect();
        nm.max_iters = settings.nelder_mead_iters;
        let r = lm::nelder_mead_then_lm(&problem, x0.clone(), &nm, &lm_settings)?;
        (r.start.cost, r.refined)
    } else {
        let c = half_sq(&lm::LeastSquaresProblem::residuals(&problem, &x0));
        (
            c,
            lm::levenberg_marquardt(&problem, x0.clone(), &lm_settings)?,
        )
    };
    let mut lm_iterations = rep.iterations;
    prof.lap(&format!("final LM ({} it)", rep.iterations), &mut notes);
    for _ in 0..settings.reweight_passes {
        let sig = reestimated_sigmas(&problem, &rep.residuals);
        problem.set_sigmas(&sig)?;
        let again = lm::levenberg_marquardt(&problem, rep.params.clone(), &lm_settings)?;
        lm_iterations += again.iterations;
        rep = again;
        prof.lap(
            &format!("reweighted LM ({} it)", rep.iterations),
            &mut notes,
        );
    }
    let scanned = if settings.static_scan {
        let r = static_friction_scan(&problem, &rep.params, rep.cost)?;
        if r.is_none() {
            prof.lap("static-friction scan (no lower cost)", &mut notes);
        }
        r
    } else {
        None
    };
    if let Some(r) = scanned {
        notes.push(format!(
            "friction_static_nm: a scan around the LM optimum found a lower cost at ×{:.2} \
             (cost {:.1} -> {:.1}); LM refined from there",
            r.1, rep.cost, r.2
        ));
        let again = lm::levenberg_marquardt(&problem, r.0, &lm_settings)?;
        lm_iterations += again.iterations;
        rep = again;
        prof.lap(
            &format!("static-friction scan + LM ({} it)", rep.iterations),
            &mut notes,
        );
    }
    let stalled_early = rep.status == FitStatus::Stalled && lm_iterations <= EARLY_STALL_ITERS;
    let stepped = if settings.breakaway_search {
        let r = breakaway_level_search(model, &problem, &rep.params, rep.cost, &lm_settings)?;
        if r.is_none() {
            prof.lap("breakaway-level search (no level moved)", &mut notes);
        }
        r
    } else {
        None
    };
    if let Some(r) = stepped {
        notes.push(format!(
            "friction_static_nm: the breakaway level {:+} D/A count(s) away, with Coulomb and \
             viscous friction refitted there, costs less (cost {:.1} -> {:.1}); LM refined \
             from there",
            r.1, rep.cost, r.2
        ));
        let again = lm::levenberg_marquardt(&problem, r.0, &lm_settings)?;
        lm_iterations += again.iterations;
        rep = again;
        prof.lap(
            &format!("breakaway-level search + LM ({} it)", rep.iterations),
            &mut notes,
        );
    }
    let ridged = if settings.ridge_search {
        let r = friction_ridge_search(&problem, &rep)?;
        if r.is_none() {
            prof.lap("friction ridge search (no lower cost)", &mut notes);
        }
        r
    } else {
        None
    };
    if let Some(r) = ridged {
        notes.push(format!(
            "friction ridge search: Coulomb friction {:+} % along {} costs less (cost {:.1} \
             -> {:.1}); LM refined from there",
            r.step_percent,
            r.direction.describe(),
            rep.cost,
            r.cost
        ));
        let again = lm::levenberg_marquardt(&problem, r.x, &lm_settings)?;
        lm_iterations += again.iterations;
        rep = again;
        prof.lap(
            &format!("friction ridge search + LM ({} it)", rep.iterations),
            &mut notes,
        );
    }
    let held = if settings.static_hold {
        static_held_lm(model, &problem, &rep.params, rep.cost, &lm_settings)?
    } else {
        None
    };
    match held {
        Some(h) => {
            notes.push(format!(
                "friction_static_nm: LM with the static level held went on to a lower cost ({} \
                 iterations, cost {:.1} -> {:.1}); the fit ends there (its Jacobian with every \
                 free parameter)",
                h.iterations, rep.cost, h.cost
            ));
            lm_iterations += h.iterations;
            let jacobian = lm::LeastSquaresProblem::jacobian(&problem, &h.x, &h.residuals);
            rep = lm::LmReport {
                params: h.x,
                residuals: h.residuals,
                jacobian,
                cost: h.cost,
                status: h.status,
                test: h.test,
                iterations: h.iterations,
                residual_evals: rep.residual_evals,
                jacobian_evals: rep.jacobian_evals + 1,
                damping: rep.damping,
            };
            prof.lap(
                &format!("static level held ({} it)", h.iterations),
                &mut notes,
            );
        }
        None if settings.static_hold => {
            prof.lap(
                "static level held (no lower cost, or per-direction levels)",
                &mut notes,
            );
        }
        None => {}
    }
    let x = rep.params.clone();
    let fitted = problem.params_at(&x)?;
    let unc =
        stats::parameter_uncertainty(&x, &rep.jacobian, &rep.residuals, &hac_config(&problem))?;
    let tq = dist::student_t_quantile(0.975, unc.dof.max(1) as f64);
    let names = problem.free_names();
    let rows = problem.delta_rows(&x);
    let mut estimates = Vec::new();
    let mut non_ident = Vec::new();
    // gₐᵀ C g_b over the non-zero entries of two parameters' gradient rows (in the
    // covariance's coordinates): a variance when a = b.
    let cov = |(ua, ga): (&[usize], &[f64]), (ub, gb): (&[usize], &[f64])| {
        let mut c = 0.0;
        for &i in ua {
            for &k in ub {
                c += ga[i] * unc.covariance[i][k] * gb[k];
            }
        }
        c
    };
    // Per identifiable parameter: its name, non-zero entries, gradient row and variance.
    let mut grads: Vec<(String, Vec<usize>, &[f64], f64)> = Vec::new();
    for (j, name) in names.iter().enumerate() {
        let v = fitted.get(name).unwrap_or(f64::NAN);
        let (is_log, g) = &rows[j];
        let used: Vec<usize> = (0..g.len()).filter(|&i| g[i] != 0.0).collect();
        let ident = used.iter().all(|&i| unc.identifiable[i]);
        let interval = if ident {
            let var = cov((&used, g), (&used, g));
            grads.push((name.clone(), used, g, var));
            let sd = var.max(0.0).sqrt();
            Some(if *is_log {
                (v * (-tq * sd).exp(), v * (tq * sd).exp())
            } else {
                (v - tq * sd, v + tq * sd)
            })
        } else {
            non_ident.push(name.clone());
            None
        };
        let unit = fitted
            .params
            .iter()
            .find(|q| &q.name == name)
            .map(|q| q.unit.clone())
            .unwrap_or_default();
        estimates.push(Estimate {
            name: name.clone(),
            value: v,
            unit,
            initial: initial_p.get(name).unwrap_or(f64::NAN),
            interval_95: interval,
            identifiable: ident,
        });
    }
    if settings.breakaway_search {
        // Each direction's level on its own (the other held at the estimate).
        for (level, lo, hi) in breakaway_range(model, &problem, &x)? {
            let Some(e) = estimates.iter_mut().find(|e| e.name == level) else {
                continue;
            };
            if let Some((a, b)) = e.interval_95 {
                if lo < a || hi > b {
                    notes.push(format!(
                        "{level}: its 95 % interval [{a:.4e}, {b:.4e}] widened to the \
                         breakaway levels the data do not tell apart from the estimate, \
                         [{lo:.4e}, {hi:.4e}] N·m (the open-loop runs' cost within \
                         χ²₁(0.95)/2 with the rest held; the torque quantiser's count is \
                         {:.3} % of the level)",
                        100.0 * torque_count(model).unwrap_or(f64::NAN) / e.value
                    ));
                }
                e.interval_95 = Some((a.min(lo), b.max(hi)));
            }
        }
        prof.lap("breakaway range", &mut notes);
    }
    notes.extend(loose_estimate_notes(&estimates, &fitted));
    let row = |i: usize| (grads[i].1.as_slice(), grads[i].2);
    let mut correlated = Vec::new();
    for i in 0..grads.len() {
        for k in i + 1..grads.len() {
            let (vi, vk) = (grads[i].3, grads[k].3);
            if !(vi > 0.0 && vk > 0.0) {
                continue;
            }
            let r = cov(row(i), row(k)) / (vi * vk).sqrt();
            if r.is_finite() && r.abs() >= STRONG_CORRELATION {
                correlated.push(Correlation {
                    a: grads[i].0.clone(),
                    b: grads[k].0.clone(),
                    r,
                });
            }
        }
    }
    correlated.sort_by(|x, y| y.r.abs().total_cmp(&x.r.abs()));
    for c in &correlated {
        notes.push(format!(
            "{} and {} are correlated (r = {:+.3}): the data determine a combination of the \
             two better than either; their intervals are wide together, not apart",
            c.a, c.b, c.r
        ));
    }
    // Quality per block.
    let (blocks, fit_percent, nrmse) = block_quality(&problem, &fitted);
    let criteria = stats::information_criteria(&rep.residuals, x.len())?;
    let sims1 = crate::problem::thread_sim_stats();
    let (simulations, simulate_s) = (sims1.0 - sims0.0, sims1.1 - sims0.1);
    Ok(FitResult {
        status: rep.status,
        fit_percent,
        nrmse,
        criteria,
        params: fitted,
        estimates,
        non_identifiable: non_ident,
        correlated,
        blocks,
        method: settings.method,
        cost: [cost0, cost_nm, rep.cost],
        lm_iterations,
        stalled_early,
        simulations,
        simulate_s,
        elapsed_s: t0.elapsed().as_secs_f64(),
        notes,
        start: data_start,
        shooting,
    })
}

/// What the data bound only loosely: an estimate on its bound (the optimiser could go no
/// further: the data do not tell it from the limit), or an interval that spans a decade
/// or more (log-scaled parameters) or holds zero (linear ones). Such a parameter is
/// identifiable in the rank sense but not in practice (sweep seed 14: a 1.76 kHz filter
/// at 1 kHz sampling ran to the 100 kHz bound, interval ×10¹⁶ wide).
fn loose_estimate_notes(estimates: &[Estimate], fitted: &ParamSet) -> Vec<String> {
    let mut notes = Vec::new();
    for e in estimates {
        let Some(q) = fitted.params.iter().find(|q| q.name == e.name) else {
            continue;
        };
        // LM never steps past a bound (the set refuses it): it stalls just short of it.
        let near = |b: f64| (e.value - b).abs() <= 1e-4 * b.abs().max(f64::MIN_POSITIVE);
        if near(q.upper) || near(q.lower) {
            let upper = near(q.upper);
            notes.push(format!(
                "{} ended on its {} bound {:.4e} {} ({}), from the start {:.4e}: the data do \
                 not tell it from the limit; not identified in practice",
                e.name,
                if upper { "upper" } else { "lower" },
                if upper { q.upper } else { q.lower },
                e.unit,
                q.bound_origin(!upper),
                e.initial
            ));
            continue;
        }
        let Some((lo, hi)) = e.interval_95 else {
            continue;
        };
        if q.log_scale && lo > 0.0 && hi / lo >= 10.0 {
            notes.push(format!(
                "{}: its 95 % interval [{lo:.4e}, {hi:.4e}] {} spans a factor of {:.3e}: the \
                 data bound it only loosely",
                e.name,
                e.unit,
                hi / lo
            ));
        } else if !q.log_scale && lo < 0.0 && hi > 0.0 {
            notes.push(format!(
                "{}: its 95 % interval [{lo:.4e}, {hi:.4e}] {} holds zero: the data do not \
                 fix its sign",
                e.name, e.unit
            ));
        }
    }
    notes
}

/// Factors of the static-friction scan after LM ([`static_friction_scan`]).
const STATIC_SCAN: [f64; 12] = [
    0.6, 0.7, 0.8, 0.85, 0.9, 0.95, 1.05, 1.1, 1.15, 1.2, 1.3, 1.45,
];

/// The output-error cost is discontinuous in the breakaway level (a breakaway flips when a
/// torque peak grazes it; `examples/roughness.rs` measured jumps of up to 10⁵ cost units
/// within two standard deviations), so LM cannot move it across a jump. After LM, the
/// static level alone (Coulomb and the rest at the optimum) is tried at [`STATIC_SCAN`]
/// times its value, above Coulomb. Returns the best point when it lowers the cost `c0` at
/// `x`: (point, factor, cost). The negative direction's level, when free, follows the same
/// factor.
fn static_friction_scan(
    problem: &OeProblem<'_>,
    x: &[f64],
    c0: f64,
) -> Result<Option<(Vec<f64>, f64, f64)>> {
    let p = problem.params_at(x)?;
    let names = problem.free_names();
    if !names.iter().any(|n| n == "friction_static_nm") {
        return Ok(None);
    }
    let (Some(st), Some(c)) = (p.get("friction_static_nm"), p.get("friction_coulomb_nm")) else {
        return Ok(None);
    };
    let neg = names
        .iter()
        .any(|n| n == "friction_static_neg_nm")
        .then(|| {
            p.get("friction_static_neg_nm")
                .zip(p.get("friction_coulomb_neg_nm"))
        })
        .flatten();
    let mut best: Option<(Vec<f64>, f64, f64)> = None;
    for f in STATIC_SCAN {
        if st * f <= c * 1.001 {
            continue;
        }
        let mut q = p.clone();
        if q.set("friction_static_nm", st * f).is_err() {
            continue;
        }
        if let Some((sn, cn)) = neg {
            if sn * f > cn * 1.001 {
                let _ = q.set("friction_static_neg_nm", sn * f);
            }
        }
        let Ok(xq) = problem.to_x(&q) else {
            continue;
        };
        let cq = half_sq(&lm::LeastSquaresProblem::residuals(problem, &xq));
        if cq.is_finite() && cq < best.as_ref().map_or(c0, |b| b.2) {
            best = Some((xq, f, cq));
        }
    }
    Ok(best)
}

/// The covariance of `problem`'s intervals: the HAC sandwich per run (`docs/intervals.md`),
/// robust to residuals correlated in time; every signal of a run in one group.
fn hac_config(problem: &OeProblem<'_>) -> stats::CovarianceConfig {
    stats::CovarianceConfig::hac(
        problem
            .blocks()
            .iter()
            .map(|b| stats::ResidualBlock {
                len: problem.block_len(b),
                group: b.run,
            })
            .collect(),
    )
}

/// Steps of [`friction_ridge_search`], in per cent of the Coulomb level.
const RIDGE_STEPS_PERCENT: [f64; 10] = [-0.5, -0.3, -0.2, -0.1, -0.05, 0.05, 0.1, 0.2, 0.3, 0.5];

/// A direction of [`friction_ridge_search`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum RidgeDirection {
    /// Coulomb and viscous friction along the regression of one on the other in their HAC
    /// covariance (log coordinates), every other parameter held (the static level in N·m).
    Pair,
    /// Every free parameter along the Gauss–Newton covariance's column of Coulomb friction:
    /// where the quadratic model's minimum moves as the Coulomb level is pushed.
    Profile,
}

impl RidgeDirection {
    fn describe(self) -> &'static str {
        match self {
            RidgeDirection::Pair => "the Coulomb–viscous ridge (the rest held)",
            RidgeDirection::Profile => "its profile (every free parameter following)",
        }
    }
}

/// What [`friction_ridge_search`] found: a point of lower cost.
struct RidgeStep {
    x: Vec<f64>,
    direction: RidgeDirection,
    step_percent: f64,
    cost: f64,
}

/// [`FitSettings::ridge_search`]: from the LM optimum `rep`, the cost (on `problem`'s
/// weights) at the Coulomb level moved by each of [`RIDGE_STEPS_PERCENT`] along the two
/// [`RidgeDirection`]s; the lowest point when it is below the optimum's cost.
///
/// Why: Coulomb and viscous friction trade against each other on a slide (r ≈ −0.95 to
/// −0.99), and along that ridge the cost of a stick-slip run is not smooth at the scale of
/// LM's steps — each stick or slip that starts a sample earlier or later moves it by a step
/// — so LM can stop on a ledge a few tenths of a per cent from a lower one (identify sweep,
/// joint friction grid: seed 4 at Coulomb −0.14 %, viscous +0.33 %, the campaign's cost on the
/// data's noise levels 1.89 × n/2; seed 19 at −0.32 %, +0.54 %, 1.99 × n/2; after the search
/// −0.04 %, +0.10 % and −0.03 %, +0.05 %, both at 1.24 × n/2). A probe that lands past the
/// ledge is a start LM can go on from.
fn friction_ridge_search(problem: &OeProblem<'_>, rep: &lm::LmReport) -> Result<Option<RidgeStep>> {
    let x = &rep.params;
    let names = problem.free_names();
    let (Some(ic), Some(iv)) = (
        names.iter().position(|n| n == "friction_coulomb_nm"),
        names.iter().position(|n| n == "friction_viscous_nms"),
    ) else {
        return Ok(None);
    };
    let transforms = problem.transforms();
    if transforms[ic] != crate::problem::Transform::Log
        || transforms[iv] != crate::problem::Transform::Log
        || rep.jacobian.len() != rep.residuals.len()
    {
        return Ok(None);
    }
    // No covariance (too few residuals): no direction, and the fit goes on without.
    let Ok(hac) =
        stats::parameter_uncertainty(x, &rep.jacobian, &rep.residuals, &hac_config(problem))
    else {
        return Ok(None);
    };
    let Ok(gn) = stats::parameter_uncertainty(
        x,
        &rep.jacobian,
        &rep.residuals,
        &stats::CovarianceConfig::default(),
    ) else {
        return Ok(None);
    };
    let p = problem.params_at(x)?;
    let (Some(c0), Some(v0)) = (p.get("friction_coulomb_nm"), p.get("friction_viscous_nms")) else {
        return Ok(None);
    };
    let slope = hac.covariance[ic][iv] / hac.covariance[ic][ic];
    let profile: Vec<f64> = (0..x.len())
        .map(|i| gn.covariance[i][ic] / gn.covariance[ic][ic])
        .collect();
    // With per-direction levels free, the pair direction would hold the negative
    // direction's levels, which trade against the positive ones and the viscous level on
    // every slide: there the profile alone (the per-direction stiction sweep: positive
    // Coulomb intervals hold the truth on 13 of 20 seeds with it alone, 12 with both and 11
    // without the search). A direction whose covariance entries are not finite is skipped.
    let per_direction = names.iter().any(|n| n == "friction_coulomb_neg_nm");
    let dirs: Vec<RidgeDirection> = [RidgeDirection::Pair, RidgeDirection::Profile]
        .into_iter()
        .filter(|d| match d {
            RidgeDirection::Pair => !per_direction && slope.is_finite(),
            RidgeDirection::Profile => profile.iter().all(|v| v.is_finite()),
        })
        .collect();
    let mut best: Option<RidgeStep> = None;
    for direction in dirs {
        for step in RIDGE_STEPS_PERCENT {
            let d = step / 100.0;
            let q = match direction {
                RidgeDirection::Pair => {
                    let mut q = p.clone();
                    if q.set("friction_coulomb_nm", c0 * d.exp()).is_err()
                        || q.set("friction_viscous_nms", v0 * (slope * d).exp())
                            .is_err()
                    {
                        continue;
                    }
                    q
                }
                RidgeDirection::Profile => {
                    let xq: Vec<f64> = x.iter().zip(&profile).map(|(xi, g)| xi + d * g).collect();
                    match problem.params_at(&xq) {
                        Ok(q) => q,
                        Err(_) => continue,
                    }
                }
            };
            let Ok(xq) = problem.to_x(&q) else {
                continue;
            };
            let bound = best.as_ref().map_or(rep.cost, |b| b.cost);
            let cost = problem.cost_below(&q, bound);
            if cost.is_finite() && cost < bound {
                best = Some(RidgeStep {
                    x: xq,
                    direction,
                    step_percent: step,
                    cost,
                });
            }
        }
    }
    Ok(best)
}

/// The torque quantiser's count of `model` (N·m), when it has one.
fn torque_count(model: &ArmModel) -> Option<f64> {
    model
        .chain
        .as_ref()
        .map(|c| c.torque_per_count_nm())
        .filter(|q| *q > 0.0 && q.is_finite())
}

/// The runs of `problem` replayed open loop under its method (under the direct replay, all
/// of them) by the model `m`: no feedback loop whose noise-free replay could fall out of
/// step with the run's own stick-slip timing.
fn open_loop_runs(m: &ArmModel, problem: &OeProblem<'_>) -> Vec<crate::campaign::FitRun> {
    let all = problem.runs();
    (0..all.len())
        .filter(|&k| {
            matches!(
                problem.law_for(m, k),
                Ok((flexarm_simulate::law::Law::OpenLoop { .. }, _))
            )
        })
        .map(|k| all[k].clone())
        .collect()
}

/// Steps per D/A count of [`breakaway_range`]'s scan, and the counts it goes each way.
const BREAKAWAY_RANGE_STEPS: i32 = 4;
const BREAKAWAY_RANGE_COUNTS: i32 = 2;
/// Bisections of the range's edge between the last level within and the first beyond
/// (to 1/32 count).
const BREAKAWAY_RANGE_BISECTIONS: u32 = 3;

/// The Coulomb level that bounds the static level `level` from below (the same direction).
fn coulomb_of(level: &str) -> &'static str {
    if level == "friction_static_neg_nm" {
        "friction_coulomb_neg_nm"
    } else {
        "friction_coulomb_nm"
    }
}

/// Viscous friction levels (N·m·s) of stage 1's coordinate-wise friction grid
/// ([`FrictionGrid`]); the joint grid takes these and 1.5·10⁻³.
const VISCOUS_GRID_NMS: [f64; 9] = [1e-4, 3e-4, 6e-4, 1e-3, 2e-3, 3e-3, 4.5e-3, 7e-3, 1e-2];

/// The static levels [`breakaway_level_search`] and [`breakaway_range`] handle.
const STATIC_LEVELS: [&str; 2] = ["friction_static_nm", "friction_static_neg_nm"];

/// With a torque quantiser, for each free static level (either direction's, the other
/// held): the levels around the optimum `x` whose cost over the runs replayed open loop (the
/// torque ramp, the step; on `problem`'s weights), every other parameter held, is within
/// `χ²₁(0.95)/2` of the optimum's, stepping out a quarter count at a time (up to two counts
/// each way) until one is not, that last step bisected: `(level, low, high)` in N·m, a
/// likelihood-ratio range. Every level within one count breaks away on the same sample of
/// a torque ramp ([`breakaway_level_search`]), so the cost is flat there, and the Jacobian's interval (a
/// linearisation at one point of a staircase) cannot represent the uncertainty (identify
/// sweep: static friction missed by 0.7–1.4 % against a count of 1.2–2.0 % on seeds 1, 5, 7
/// and 10). Open loop only: a replayed feedback loop's noise-free replay cannot follow the
/// run's own stick-slip timing (`docs/intervals.md`), so its cost moves with the level by
/// more than the likelihood ratio allows, at the truth too.
fn breakaway_range(
    model: &ArmModel,
    problem: &OeProblem<'_>,
    x: &[f64],
) -> Result<Vec<(&'static str, f64, f64)>> {
    let Some(count) = torque_count(model) else {
        return Ok(Vec::new());
    };
    let names = problem.free_names();
    let levels: Vec<&'static str> = STATIC_LEVELS
        .into_iter()
        .filter(|l| names.iter().any(|n| n == l))
        .collect();
    if levels.is_empty() {
        return Ok(Vec::new());
    }
    let p = problem.params_at(x)?;
    // The runs replayed open loop, on `problem`'s noise levels: one sub-problem and one
    // cost at the estimate for every level.
    let m = model.with_params(&p)?;
    let all = problem.runs();
    let open = open_loop_runs(&m, problem);
    if open.is_empty() {
        return Ok(Vec::new());
    }
    let mut sub = OeProblem::new(&m, &p, &names, &open, problem.method())?;
    let sigmas: Option<Vec<f64>> = sub
        .blocks()
        .iter()
        .map(|b| {
            problem
                .blocks()
                .iter()
                .find(|a| all[a.run].run_id == open[b.run].run_id && a.signal == b.signal)
                .map(|a| a.sigma)
        })
        .collect();
    if let Some(sigmas) = sigmas {
        sub.set_sigmas(&sigmas)?;
    }
    let cost = |q: &ParamSet| -> f64 {
        match sub.to_x(q) {
            Ok(xq) => half_sq(&lm::LeastSquaresProblem::residuals(&sub, &xq)),
            Err(_) => f64::INFINITY,
        }
    };
    let c_open = cost(&p);
    if !c_open.is_finite() {
        return Ok(Vec::new());
    }
    let bound = c_open + 0.5 * dist::chi2_quantile(0.95, 1.0);
    let step = count / BREAKAWAY_RANGE_STEPS as f64;
    let mut ranges = Vec::new();
    for level in levels {
        let (Some(s0), Some(c)) = (p.get(level), p.get(coulomb_of(level))) else {
            continue;
        };
        let within = |v: f64| -> bool {
            let mut q = p.clone();
            if v <= c * 1.001 || q.set(level, v).is_err() {
                return false;
            }
            let cq = cost(&q);
            cq.is_finite() && cq <= bound
        };
        let reach = |dir: f64| {
            let mut edge = s0;
            for k in 1..=BREAKAWAY_RANGE_STEPS * BREAKAWAY_RANGE_COUNTS {
                let v = s0 + dir * step * k as f64;
                if !within(v) {
                    // The edge lies between the last level within and this one: bisected.
                    let mut out = v;
                    for _ in 0..BREAKAWAY_RANGE_BISECTIONS {
                        let mid = 0.5 * (edge + out);
                        if within(mid) {
                            edge = mid;
                        } else {
                            out = mid;
                        }
                    }
                    break;
                }
                edge = v;
            }
            edge
        };
        ranges.push((level, reach(-1.0), reach(1.0)));
    }
    Ok(ranges)
}

/// Most D/A counts [`breakaway_level_search`] steps the breakaway level in one direction.
const BREAKAWAY_MAX_COUNTS: i32 = 4;

/// LM iterations of each level's Coulomb-and-viscous refit in [`breakaway_level_search`].
const BREAKAWAY_REFIT_ITERS: u64 = 4;

/// [`FitSettings::breakaway_search`]: from the optimum `x` (cost `c0` on `problem`'s
/// weights), the static level is moved by ±1 D/A count of `model`'s torque quantiser, and at
/// each level Coulomb and viscous friction (those of them free) are refitted by LM with
/// everything else held; the direction that lowers the cost is followed a count at a time
/// while the cost keeps falling, up to [`BREAKAWAY_MAX_COUNTS`]. Returns the best point when
/// it lowers the cost: (point, counts moved, cost). The negative direction's level, when
/// free, moves with the positive one. (Each direction's alone as well, after that, was tried
/// on the per-direction stiction sweep of `identify/README.md`: seed 12's negative level
/// moved a count the wrong way, −11.1 → −12.6 %; not kept. On seed 3 a refit there took a
/// Coulomb level above its breakaway, which the simulator now refuses.)
///
/// Why counts: a breakaway happens when the applied torque exceeds the static level, and the
/// applied torque is the quantiser's output, so every level within one count breaks away on
/// the same sample (seed 4 of the identify sweep: the torque ramp's cost is flat over 1.3 %
/// of the static level, one count, and jumps by about 3·10⁵ between counts). A slower or faster
/// acceleration after breakaway (the Coulomb level) can make up for a breakaway one count
/// late, so the fit may settle there; only a refit of the sliding friction at the other
/// level shows which count the data break away at.
fn breakaway_level_search(
    model: &ArmModel,
    problem: &OeProblem<'_>,
    x: &[f64],
    c0: f64,
    lm_settings: &LmSettings,
) -> Result<Option<(Vec<f64>, i32, f64)>> {
    let names = problem.free_names();
    let Some(count) = torque_count(model) else {
        return Ok(None);
    };
    if !names.iter().any(|n| n == "friction_static_nm") {
        return Ok(None);
    }
    let sliding: Vec<String> = [
        "friction_coulomb_nm",
        "friction_coulomb_neg_nm",
        "friction_viscous_nms",
    ]
    .iter()
    .filter(|n| names.iter().any(|f| f == *n))
    .map(|n| n.to_string())
    .collect();
    let p = problem.params_at(x)?;
    let sigmas: Vec<f64> = problem.blocks().iter().map(|b| b.sigma).collect();
    let settings = LmSettings {
        max_iters: BREAKAWAY_REFIT_ITERS,
        ..lm_settings.clone()
    };
    // The level `j` counts away, its sliding friction refitted: (point in `problem`'s
    // coordinates, cost there), or `None` where the level is not admissible.
    let at_level = |j: i32| -> Result<Option<(Vec<f64>, f64)>> {
        let mut q = p.clone();
        for st in STATIC_LEVELS {
            if !names.iter().any(|n| n == st) {
                continue;
            }
            let (Some(s0), Some(c)) = (q.get(st), q.get(coulomb_of(st))) else {
                continue;
            };
            let s1 = s0 + j as f64 * count;
            if s1 <= c * 1.001 || q.set(st, s1).is_err() {
                return Ok(None);
            }
        }
        if !sliding.is_empty() {
            let Ok(m) = model.with_params(&q) else {
                return Ok(None);
            };
            let mut sub = OeProblem::new(&m, &q, &sliding, problem.runs(), problem.method())?;
            sub.set_sigmas(&sigmas)?;
            let x0 = sub.to_x(&q)?;
            let rep = lm::levenberg_marquardt(&sub, x0, &settings)?;
            if rep.cost.is_finite() {
                q = sub.params_at(&rep.params)?;
            }
        }
        let Ok(xq) = problem.to_x(&q) else {
            return Ok(None);
        };
        let cq = half_sq(&lm::LeastSquaresProblem::residuals(problem, &xq));
        Ok(cq.is_finite().then_some((xq, cq)))
    };
    let mut best: Option<(Vec<f64>, i32, f64)> = None;
    for dir in [-1i32, 1] {
        let mut j = dir;
        while j.abs() <= BREAKAWAY_MAX_COUNTS {
            let Some((xq, cq)) = at_level(j)? else {
                break;
            };
            if cq >= best.as_ref().map_or(c0, |b| b.2) {
                break;
            }
            best = Some((xq, j, cq));
            j += dir;
        }
        if best.is_some() {
            break;
        }
    }
    Ok(best)
}

/// What [`static_held_lm`] found: a point of lower cost in `problem`'s coordinates.
struct HeldStatic {
    x: Vec<f64>,
    /// `problem`'s residuals at `x`.
    residuals: Vec<f64>,
    cost: f64,
    iterations: u64,
    status: FitStatus,
    test: Option<lm::ConvergenceTest>,
}

/// [`FitSettings::static_hold`]: LM from `x0` (cost `c0`) with the free static friction level
/// held (on `problem`'s weights); its end point when it costs less than `c0`. `None` with
/// per-direction levels free.
fn static_held_lm(
    model: &ArmModel,
    problem: &OeProblem<'_>,
    x0: &[f64],
    c0: f64,
    lm_settings: &LmSettings,
) -> Result<Option<HeldStatic>> {
    let names = problem.free_names();
    let rest: Vec<String> = names
        .iter()
        .filter(|n| !STATIC_LEVELS.contains(&n.as_str()))
        .cloned()
        .collect();
    // Per-direction levels: not held ([`FitSettings::static_hold`]).
    let per_direction = names.iter().any(|n| n == "friction_static_neg_nm");
    if per_direction || rest.len() == names.len() || rest.is_empty() || !c0.is_finite() {
        return Ok(None);
    }
    let p = problem.params_at(x0)?;
    let Ok(m) = model.with_params(&p) else {
        return Ok(None);
    };
    let mut sub = OeProblem::new(&m, &p, &rest, problem.runs(), problem.method())?;
    let sigmas: Vec<f64> = problem.blocks().iter().map(|b| b.sigma).collect();
    sub.set_sigmas(&sigmas)?;
    let held = lm::levenberg_marquardt(&sub, sub.to_x(&p)?, lm_settings)?;
    let Ok(q) = sub.params_at(&held.params) else {
        return Ok(None);
    };
    let Ok(x) = problem.to_x(&q) else {
        return Ok(None);
    };
    // The residuals on `problem` itself (the same weights and runs, in its layout): the
    // fit's report and intervals go on from them.
    let residuals = lm::LeastSquaresProblem::residuals(problem, &x);
    let cost = half_sq(&residuals);
    Ok((cost.is_finite() && cost < c0).then_some(HeldStatic {
        x,
        residuals,
        cost,
        iterations: held.iterations,
        status: held.status,
        test: held.test,
    }))
}

/// Whether a note of [`fit_campaign`] is a warning about a bound: an estimate that ended on
/// its bound, or a data-driven start beyond a bound the rig file states (placed on it).
pub fn is_bound_warning(note: &str) -> bool {
    note.contains(" ended on its ") || note.contains("the fit starts on the bound")
}

/// Checks that every parameter of `p` starts within its bounds, before a fit: a start beyond
/// a bound is input that cannot be fitted (the fit could only fail on it). `start_from`
/// says where a parameter's start came from (a rig file's key, `--effects`), for the error.
pub fn check_start_bounds(p: &ParamSet, start_from: &dyn Fn(&str) -> String) -> Result<()> {
    let Some(q) = p.first_out_of_bounds() else {
        return Ok(());
    };
    let below = q.value < q.lower;
    Err(IdentifyError::StartOutOfBounds {
        name: q.name.clone(),
        start: q.value,
        start_from: start_from(&q.name),
        bound: if below { q.lower } else { q.upper },
        side: if below {
            crate::error::BoundSide::Lower
        } else {
            crate::error::BoundSide::Upper
        },
        bound_from: q.bound_origin(below),
    })
}

/// Inverse-dynamics estimates of a rigid joint, in [`crate::rigid::PARAM_NAMES`] order, with
/// the regression rows behind them and the data's scales.
#[derive(Debug, Clone, Copy)]
struct RigidEstimates {
    values: [f64; 4],
    rows: usize,
    /// RMS speed of the rows (rad/s or m/s).
    speed_rms: f64,
    /// RMS torque of the rows (N·m or N).
    torque_rms: f64,
}

/// The rigid-joint estimates of each run that moves both ways (every run if none does),
/// averaged with the runs' regression rows as weights (the scales too).
fn pooled_rigid_estimates(data: &FitData) -> RigidEstimates {
    let both_ways = |r: &&crate::campaign::FitRun| {
        r.theta_dot.as_ref().is_some_and(|v| {
            let rms = (v.iter().map(|x| x * x).sum::<f64>() / v.len().max(1) as f64).sqrt();
            v.iter().any(|x| *x > 0.2 * rms) && v.iter().any(|x| *x < -0.2 * rms)
        })
    };
    let use_runs: Vec<&crate::campaign::FitRun> = if data.runs.iter().any(|r| both_ways(&r)) {
        data.runs.iter().filter(|r| both_ways(r)).collect()
    } else {
        data.runs.iter().collect()
    };
    let mut acc = [0.0f64; 6];
    let mut rows = 0usize;
    for r in use_runs {
        let Some(th) = &r.theta else { continue };
        let Ok(cfg) = crate::rigid::RigidConfig::new(r.sample_period_s) else {
            continue;
        };
        if let Ok(f) = crate::rigid::fit_rigid_joint(th, &r.tau_cmd, &cfg) {
            let [j, b, c, o] = f.params().map(|(_, v)| v);
            for (a, v) in acc.iter_mut().zip([j, b, c, o, f.speed_rms, f.torque_rms]) {
                *a += v * f.rows as f64;
            }
            rows += f.rows;
        }
    }
    if rows > 0 {
        for a in acc.iter_mut() {
            *a /= rows as f64;
        }
    }
    RigidEstimates {
        values: [acc[0], acc[1], acc[2], acc[3]],
        rows,
        speed_rms: acc[4],
        torque_rms: acc[5],
    }
}

/// RMS speed of the campaign's runs (rad/s or m/s), from their angles as the inverse-dynamics
/// regression differentiates them, pooled by samples; `None` without an angle.
fn data_speed_rms(data: &FitData) -> Option<f64> {
    let (mut sum, mut n) = (0.0, 0usize);
    for r in &data.runs {
        let Some(th) = &r.theta else { continue };
        let Ok(cfg) = crate::rigid::RigidConfig::new(r.sample_period_s) else {
            continue;
        };
        if let Ok(v) = crate::rigid::speed_rms(th, &cfg) {
            sum += v * v * th.len() as f64;
            n += th.len();
        }
    }
    (n > 0 && sum > 0.0).then(|| (sum / n as f64).sqrt())
}

/// Rigid joint: from the inverse-dynamics start, coordinate grids on the inertia (×0.5–2),
/// the Coulomb share of the breakaway and the viscous level (×10⁻²–10 of the data's viscous
/// scale `F_c / θ̇_rms`) (the output-error cost of a stick-slip joint is rough: a one-sided
/// regression start can sit in the wrong basin), then LM on every run. Every grid is
/// relative to the start or the data, so a joint of any size is searched alike.
fn rigid_start(
    model: &ArmModel,
    data: &FitData,
    mut p: ParamSet,
    free: &[String],
    method: Method,
    lm_settings: &LmSettings,
    notes: &mut Vec<String>,
) -> Result<ParamSet> {
    let runs = &data.runs;
    // The data's viscous scale `F_c / θ̇_rms` (the level whose torque at the rms speed
    // equals Coulomb's): the viscous grid spans it, whatever the joint's size.
    let viscous_ref = p
        .get("friction_coulomb_nm")
        .zip(data_speed_rms(data))
        .map(|(c, v)| c / v)
        .filter(|b| b.is_finite() && *b > 0.0);
    let best = std::cell::Cell::new(cost_on(model, &p, free, runs, method, f64::INFINITY));
    let try_value = |p: &mut ParamSet, name: &str, v: f64| {
        if !free.iter().any(|f| f == name) {
            return;
        }
        let mut q = p.clone();
        if q.set(name, v).is_ok() {
            if let (Some(s), Some(c)) = (q.get("friction_static_nm"), q.get("friction_coulomb_nm"))
            {
                if c >= s {
                    return;
                }
            }
            let c = cost_on(model, &q, free, runs, method, best.get());
            if c < best.get() {
                best.set(c);
                *p = q;
            }
        }
    };
    for _pass in 0..2 {
        if let Some(j0) = p.get("joint_inertia_kg_m2") {
            for k in -35..=35 {
                try_value(&mut p, "joint_inertia_kg_m2", j0 * (0.02 * k as f64).exp());
            }
        }
        if let Some(st) = p.get("friction_static_nm") {
            for ratio in [0.5, 0.6, 0.7, 0.75, 0.8, 0.85, 0.9, 0.95] {
                try_value(&mut p, "friction_coulomb_nm", st * ratio);
            }
        }
        // Half decades from ×10⁻² to ×10 of the viscous scale (without one, the grid of
        // before, 10⁻⁴–0.1 N·m·s/rad, which the paper's rig's scale, ~10⁻² N·m·s/rad, spans
        // the same way).
        for f in [1e-2, 3e-2, 0.1, 0.3, 1.0, 3.0, 10.0] {
            try_value(
                &mut p,
                "friction_viscous_nms",
                f * viscous_ref.unwrap_or(1e-2),
            );
        }
        try_value(&mut p, "torque_offset_nm", 0.0);
    }
    notes.push(format!("rigid grid: {}", summary(&p, free)));
    stage_fit(model, &p, free, runs, method, lm_settings, false)
}

/// The contact gaps of the staged start's gap grid (m).
pub const GAP_GRID_M: [f64; 5] = [0.0, 1e-5, 2e-5, 4e-5, 8e-5];
/// The restitution coefficients of the same grid.
pub const RESTITUTION_GRID: [f64; 3] = [0.1, 0.3, 0.6];

/// The best of `p` and the points of the grid `a × b` (`b`'s parameter left as it is when
/// `b` is `None`) by `prob`'s cost, candidates dropped once they pass `best`, which is
/// lowered to the best point's cost ([`grid`] on one or two axes).
pub(crate) fn grid2(
    prob: &OeProblem<'_>,
    p: &ParamSet,
    a: (&str, &[f64]),
    b: Option<(&str, &[f64])>,
    best: &mut f64,
) -> ParamSet {
    let axes: Vec<(&str, &[f64])> = std::iter::once(a).chain(b).collect();
    grid(prob, p, &axes, best)
}

/// The best of `p` and the points of the grid over `axes` (the first axis outermost; a
/// point some value of which `p` refuses is skipped) by `prob`'s cost, candidates dropped
/// once they pass `best`, which is lowered to the best point's cost.
pub(crate) fn grid(
    prob: &OeProblem<'_>,
    p: &ParamSet,
    axes: &[(&str, &[f64])],
    best: &mut f64,
) -> ParamSet {
    let points: usize = axes.iter().map(|(_, v)| v.len()).product();
    let mut idx = vec![0usize; axes.len()];
    let mut best_p = p.clone();
    for k in 0..points {
        // The point's index on each axis, the last axis fastest.
        let mut rem = k;
        for (i, (_, v)) in axes.iter().enumerate().rev() {
            idx[i] = rem % v.len();
            rem /= v.len();
        }
        let mut r = p.clone();
        if axes
            .iter()
            .zip(&idx)
            .any(|((name, v), &i)| r.set(name, v[i]).is_err())
        {
            continue;
        }
        let c = prob.cost_below(&r, *best);
        if c < *best {
            *best = c;
            best_p = r;
        }
    }
    best_p
}

/// The torque limit on a grid over every run (its cost is flat above the largest command:
/// LM from the rig's limit would never see it): 22 levels from 0.05 to 1.0 of the largest
/// `|tau_cmd|` of the campaign, log-spaced, and the start's own value; the cheapest kept.
/// (From 0.2, as before, the grid could not reach a 0.34 N·m limit under force loops that
/// command 1.9 N·m: diagnose sweep seed 38.) Stage 1's grids refine it on the broadband runs.
fn torque_limit_grid(
    model: &ArmModel,
    data: &FitData,
    p: ParamSet,
    method: Method,
) -> Result<ParamSet> {
    let peak = data
        .runs
        .iter()
        .flat_map(|r| r.tau_cmd.iter())
        .fold(
            0.0f64,
            |a, t| if t.is_finite() { a.max(t.abs()) } else { a },
        );
    if peak <= 0.0 {
        return Ok(p);
    }
    let all = OeProblem::new(
        model,
        &p,
        &["torque_limit_nm".to_string()],
        &data.runs,
        method,
    )?;
    let mut best = half_sq(&all.residuals_at(&p));
    let levels: Vec<f64> = (0..22)
        .map(|i| peak * (0.05f64.ln() * (1.0 - i as f64 / 21.0)).exp())
        .collect();
    Ok(grid2(
        &all,
        &p,
        ("torque_limit_nm", &levels),
        None,
        &mut best,
    ))
}

/// Length of the prefix of the runs the coarse passes of the stage-1 grids (broadband
/// runs) and the coarse sensor-stiffness grid (contact runs) compare (s).
const COARSE_WINDOW_S: f64 = 4.0;

/// Names only the free-motion runs inform (no sensor in front of the tip).
fn free_motion_param(name: &str) -> bool {
    !crate::problem::contact_only_param(name)
}

/// One stage: LM on a subset of runs and parameters (with `start_weights`, each block
/// weighted by its residual RMS at the start), then again after one noise re-estimation.
fn stage_fit(
    model: &ArmModel,
    p: &ParamSet,
    free: &[String],
    runs: &[crate::campaign::FitRun],
    method: Method,
    lm_settings: &LmSettings,
    start_weights: bool,
) -> Result<ParamSet> {
    if free.is_empty() || runs.is_empty() {
        return Ok(p.clone());
    }
    let prob = OeProblem::new(model, p, free, runs, method)?;
    lm_stage(prob, p, lm_settings, start_weights, true)
}

/// LM on `prob` from `p` (with `start_weights`, each block weighted by its residual RMS at
/// `p` first; with `reestimate`, LM again after one noise re-estimation); `p` unchanged
/// when the cost is not finite.
fn lm_stage(
    mut prob: OeProblem<'_>,
    p: &ParamSet,
    lm_settings: &LmSettings,
    start_weights: bool,
    reestimate: bool,
) -> Result<ParamSet> {
    let x0 = prob.to_x(p)?;
    // Weights from the residual RMS at the start (the grids' optimum fits every block
    // already): the third-difference σ undervalues the blocks whose model error exceeds
    // their sensor noise; the re-estimation below refines them after this LM. (Not on the
    // rigid rig: there it moved the inertia of tests/rigid_oe.rs seed 1 from −8 % to +19 %.)
    if start_weights {
        weight_by_residuals_at(&mut prob, &x0)?;
    }
    let mut rep = lm::levenberg_marquardt(&prob, x0, lm_settings)?;
    if reestimate {
        let sig = reestimated_sigmas(&prob, &rep.residuals);
        prob.set_sigmas(&sig)?;
        rep = lm::levenberg_marquardt(&prob, rep.params.clone(), lm_settings)?;
    }
    if rep.cost.is_finite() {
        prob.params_at(&rep.params)
    } else {
        Ok(p.clone())
    }
}

/// Record lengths (s) of stage 2's contact continuation under separation: its grids run on
/// the first, LM on each in turn.
const CONTACT_WINDOWS_S: [f64; 3] = [0.3, 1.0, 3.0];

/// Record length (s) of the continuation's sensor-damping grid. Over 0.3 s the cost in
/// `sensor_zeta` is already rough (sweep seed 24, direct replay, every other value true:
/// 7·10³ at ζ 0.025, 1.2·10⁴ at 0.03, 6·10⁴ at 0.045 and again 2·10⁴ at 0.02 with another
/// restitution); over the first 60 ms of each contact run (the first impacts' ring-down)
/// it is smooth and unimodal with its minimum at the truth (0.027).
const CONTACT_ZETA_WINDOW_S: f64 = 0.06;

/// Record length (s) on which the continuation's values are also judged against the
/// grids' when a measured force loop does not settle. Where the replayed force loop cycles
/// through impacts, the whole records' cost favours a model whose cycle is quiet or out of
/// phase over one with the true contact (sweep seed 22, closed-loop: the grids' 80 µm gap
/// and restitution 0.1 cost 1.0·10⁵ on the whole records against the continuation's
/// 2.6·10⁵, but 1.2·10⁴ against 3.2·10³ on the first second).
const CONTACT_JUDGE_WINDOW_S: f64 = 1.0;

/// What stage 2's contact continuation moves: the sensor and contact parameters in `free`.
fn stage2_contact_names(free: &[String]) -> Vec<String> {
    free.iter()
        .filter(|n| {
            n.starts_with("contact_")
                || n.starts_with("sensor_")
                || n.as_str() == "actuation_delay_s"
        })
        .cloned()
        .collect()
}

/// The contact parameters under separation by continuation in the record length. Over
/// whole records the impacts' timing makes the output-error cost in the gap and the
/// restitution a field of needles (diagnose sweep seed 44, direct replay with every other
/// value true: 4·10³ at the truth, 3·10⁴–5·10⁵ one grid step of 1 µm or 0.1 away); over the
/// first [`CONTACT_WINDOWS_S`]`[0]` of each contact run it is smooth with its minimum at the
/// truth. Coordinate grids, twice over: sensor damping × gap × restitution on the first
/// [`CONTACT_ZETA_WINDOW_S`] (where the damping's cost is smooth), sensor stiffness, filter
/// cut-off and gap × restitution on the first 0.3 s, the damping again on the shortest
/// window; then LM on windows of growing length, each from the last. `free`:
/// the names LM moves (each grid runs when its parameter is among them); `runs`: the
/// contact runs.
pub(crate) fn contact_continuation(
    model: &ArmModel,
    p: &ParamSet,
    free: &[String],
    runs: &[crate::campaign::FitRun],
    method: Method,
    lm_settings: &LmSettings,
) -> Result<ParamSet> {
    let mut q = p.clone();
    if free.is_empty() || runs.is_empty() {
        return Ok(q);
    }
    let w0 = (CONTACT_WINDOWS_S[0] / model.sample_period_s).round() as usize;
    let short = OeProblem::new(model, &q, free, runs, method)?.with_window(w0);
    let wz = (CONTACT_ZETA_WINDOW_S / model.sample_period_s).round() as usize;
    let shortest = OeProblem::new(model, &q, free, runs, method)?.with_window(wz);
    let is_free = |n: &str| free.iter().any(|f| f == n);
    // ζ from 0.003 to 0.15 in steps of 5 % (in steps of 10 % the seed-44 fit of
    // `tests/contact_continuation.rs` took ζ 0.041 against 0.045, which a restitution of
    // 0.71 against 0.28 made up for).
    let zetas: Vec<f64> = (0..81).map(|i| 0.003 * 1.05f64.powi(i)).collect();
    let gaps = [
        0.0, 1e-6, 2e-6, 3e-6, 4.5e-6, 6.5e-6, 1e-5, 1.5e-5, 2e-5, 3e-5, 4e-5, 5e-5, 6.5e-5,
    ];
    let rests_z = [0.1, 0.3, 0.5, 0.75, 0.9];
    for _ in 0..2 {
        // The gap, the restitution and the sensor damping together on the first impacts:
        // apart, each stands in for another (seed 24, gap 0: a ζ grid at the rig's gap then
        // a gap grid left the gap at 15 µm; seed 49, gap 28.5 µm: the other order left it
        // at 0.4 µm; a damping a few percent low takes a high restitution).
        if is_free("sensor_zeta") {
            let mut best_z = shortest.cost_below(&q, f64::INFINITY);
            let axes: Vec<(&str, &[f64])> = [
                ("contact_restitution", &rests_z[..]),
                ("sensor_zeta", &zetas[..]),
                ("contact_gap_m", &gaps[..]),
            ]
            .into_iter()
            .filter(|(n, _)| is_free(n))
            .collect();
            q = grid(&shortest, &q, &axes, &mut best_z);
        }
        let mut best = short.cost_below(&q, f64::INFINITY);
        let mut scans: Vec<(&str, Vec<f64>)> = Vec::new();
        if let Some(k0) = q.get("sensor_stiffness_n_per_m") {
            let ks = (-10..=10).map(|i| k0 * (1.0 + 0.005 * i as f64)).collect();
            scans.push(("sensor_stiffness_n_per_m", ks));
        }
        if let Some(f0) = q.get("sensor_filter_hz") {
            let fs = (-8..=8).map(|i| f0 * (0.06 * i as f64).exp()).collect();
            scans.push(("sensor_filter_hz", fs));
        }
        for (name, values) in scans.iter().filter(|(n, _)| is_free(n)) {
            q = grid2(&short, &q, (name, values), None, &mut best);
        }
        if is_free("contact_gap_m") {
            let rests = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.75, 0.9];
            q = grid2(
                &short,
                &q,
                ("contact_gap_m", &gaps),
                is_free("contact_restitution").then_some(("contact_restitution", &rests[..])),
                &mut best,
            );
        }
        // Again once the gap has moved: the first impacts then come at another time, and
        // the damping that fits them best is another.
        if is_free("sensor_zeta") {
            let mut best_z = shortest.cost_below(&q, f64::INFINITY);
            q = grid2(&shortest, &q, ("sensor_zeta", &zetas), None, &mut best_z);
        }
    }
    // LM on each window in turn (weights from the residual RMS at its start, as
    // [`stage_fit`], without the re-estimation).
    for w in CONTACT_WINDOWS_S {
        let n = (w / model.sample_period_s).round() as usize;
        let prob = OeProblem::new(model, &q, free, runs, method)?.with_window(n);
        q = lm_stage(prob, &q, lm_settings, true, false)?;
    }
    Ok(q)
}

/// The contact parameters under separation that [`polish_contact`] re-estimates.
pub const POLISHED_CONTACT: [&str; 3] = ["sensor_zeta", "contact_gap_m", "contact_restitution"];

/// `fit` with its contact parameters ([`POLISHED_CONTACT`], where free) re-estimated on the
/// first impacts, every other value kept: [`contact_continuation`] on the contact runs of
/// `data` from `fit`'s values, then LM on the first [`CONTACT_WINDOWS_S`]`[0]` of each
/// contact run, whose Jacobian gives those parameters' intervals. Where a force loop cycles
/// through impacts, the whole records' output-error cost in these parameters is a field of
/// needles whose lowest point is where the replayed cycle happens to stay in phase (diagnose
/// sweep seed 50: the greedy search's gap, restitution and sensor damping, unmoved from its
/// screening start, predict the whole held-out records better than the truth's within 0.2
/// points of mode 1); over the first impacts the cost is smooth with its minimum at the
/// truth. The quality per block and the criteria are recomputed on the whole records of
/// `data` (third-difference weights). `None` when no such parameter is free or `data` has no
/// contact run.
pub fn polish_contact(
    model: &ArmModel,
    fit: &FitResult,
    data: &FitData,
    method: Method,
) -> Result<Option<FitResult>> {
    let names: Vec<String> = POLISHED_CONTACT
        .iter()
        .filter(|n| fit.estimates.iter().any(|e| e.name == **n))
        .map(|n| n.to_string())
        .collect();
    let contact_runs: Vec<crate::campaign::FitRun> =
        data.runs.iter().filter(|r| r.contact).cloned().collect();
    if names.is_empty() || contact_runs.is_empty() {
        return Ok(None);
    }
    let t0 = std::time::Instant::now();
    let sims0 = crate::problem::thread_sim_stats();
    let m0 = model.with_params(&fit.params)?;
    let lm_settings = LmSettings {
        ftol: 1e-7,
        xtol: 1e-7,
        ..LmSettings::default()
    };
    let q = contact_continuation(
        &m0,
        &fit.params,
        &names,
        &contact_runs,
        method,
        &lm_settings,
    )?;
    let w = CONTACT_WINDOWS_S[0];
    let window = FitData {
        runs: contact_runs
            .iter()
            .map(|r| r.head(((w / r.sample_period_s).round() as usize).max(8)))
            .collect(),
        notes: Vec::new(),
    };
    let fs = FitSettings {
        free: Some(names.clone()),
        method,
        nelder_mead_iters: 0,
        initial_estimates: false,
        staged_start: false,
        static_scan: false,
        direct_start: false,
        starts: 1,
        direct_intervals: false,
        ..FitSettings::default().without_final_searches()
    };
    let on_window = fit_campaign(&m0.with_params(&q)?, &window, &fs)?;
    let mut out = fit.clone();
    for e in out.estimates.iter_mut() {
        if let Some(pe) = on_window.estimates.iter().find(|p| p.name == e.name) {
            out.params.set(&e.name, pe.value)?;
            *e = Estimate {
                initial: e.value,
                ..pe.clone()
            };
        }
    }
    let all_free: Vec<String> = out.estimates.iter().map(|e| e.name.clone()).collect();
    let problem = OeProblem::new(model, &out.params, &all_free, &data.runs, method)?;
    (out.blocks, out.fit_percent, out.nrmse) = block_quality(&problem, &out.params);
    out.criteria = stats::information_criteria(&problem.residuals_at(&out.params), all_free.len())?;
    let sims1 = crate::problem::thread_sim_stats();
    out.simulations += sims1.0 - sims0.0;
    out.simulate_s += sims1.1 - sims0.1;
    out.elapsed_s += t0.elapsed().as_secs_f64();
    out.notes.push(format!(
        "{}: re-estimated on the first impacts (continuation, then LM on the first {w} s of \
         each of {} contact runs, {:?}); their intervals are that fit's, the quality per \
         block and the criteria are the whole records' at the new values",
        names.join(", "),
        contact_runs.len(),
        on_window.status
    ));
    Ok(Some(out))
}

fn summary(p: &ParamSet, names: &[String]) -> String {
    names
        .iter()
        .map(|n| format!("{n}={:.5e}", p.get(n).unwrap_or(f64::NAN)))
        .collect::<Vec<_>>()
        .join(" ")
}

/// Cost of `p` on `runs` (third-difference weights), `+∞` once it is sure to exceed `bound`
/// ([`OeProblem::cost_below`]).
fn cost_on(
    model: &ArmModel,
    p: &ParamSet,
    free: &[String],
    runs: &[crate::campaign::FitRun],
    method: Method,
    bound: f64,
) -> f64 {
    match OeProblem::new(model, p, free, runs, method) {
        Ok(prob) => prob.cost_below(p, bound),
        Err(_) => f64::INFINITY,
    }
}

/// The experimentalist's order, from the data-driven estimates on: (1) the free-motion runs
/// alone for the link and joint (modes, damping, friction, delay); (2) a derivative-free grid
/// over the actuation delay and the sensor filter cut-off on the contact runs (their cost is
/// multimodal in both: a delay off by a sample aliases a modal phase), then LM on the
/// contact runs for the sensor parameters and the delay; the joint fit over all runs follows
/// in [`fit_campaign`].
/// `placed`: the parameters the data start placed from the measured resonances
/// ([`crate::start`]). The stages leave them where the start put them, for the final LM
/// on every run to refine: each stage sees a part of the data (the first seconds, the
/// free runs, the contact runs), whose optimum is not the whole campaign's. On the foreign
/// `clean-1` the wide mode grid moved mode 2 from 0.5 % to 4.3 % off, and with the narrow
/// grids alone the free runs' LM still moved it to 0.7 % off and the sensor stiffness
/// followed to −4 %.
#[allow(clippy::too_many_arguments)]
fn staged_start(
    model: &ArmModel,
    data: &FitData,
    mut p: ParamSet,
    free: &[String],
    placed: &[String],
    settings: &FitSettings,
    lm_settings: &LmSettings,
    notes: &mut Vec<String>,
) -> Result<ParamSet> {
    if is_rigid(model) {
        return rigid_start(model, data, p, free, settings.method, lm_settings, notes);
    }
    let staged: Vec<String> = free
        .iter()
        .filter(|n| !placed.contains(n))
        .cloned()
        .collect();
    let free: &[String] = &staged;
    let (free_runs, contact_runs): (Vec<_>, Vec<_>) = data
        .runs
        .iter()
        .cloned()
        .partition(|r| !r.contact || model.sensor.is_none());
    if free_runs.is_empty() || contact_runs.is_empty() {
        return Ok(p);
    }
    let method = settings.method;
    let mut prof = Profile::start();
    if free.iter().any(|n| n == "torque_limit_nm") {
        p = torque_limit_grid(model, data, p, method)?;
        prof.lap("torque-limit grid", notes);
        notes.push(format!(
            "torque-limit grid: torque_limit_nm={:.5e}",
            p.get("torque_limit_nm").unwrap_or(f64::NAN)
        ));
    }
    let stage1: Vec<String> = free
        .iter()
        .filter(|n| free_motion_param(n))
        .cloned()
        .collect();
    // Modal frequencies: coordinate grids of ±10 % in 0.5 % steps on the free-motion runs
    // (the output-error cost of a lightly damped mode has basins about ζ wide: LM alone
    // from a start a few percent off locks onto a neighbouring lobe).
    let modes: Vec<String> = stage1
        .iter()
        .filter(|n| n.starts_with("mode") && n.ends_with("_hz"))
        .cloned()
        .collect();
    if !modes.is_empty() {
        // The broadband runs carry the modes; the torque ramps (long slides, friction
        // dominated) would only blur the grid.
        let (grid_runs, broadband): (Vec<_>, bool) = {
            let fr: Vec<_> = free_runs
                .iter()
                .filter(|r| r.experiment == "free_random")
                .cloned()
                .collect();
            if fr.is_empty() {
                (free_runs.clone(), false)
            } else {
                (fr, true)
            }
        };
        let ts = model.sample_period_s;
        // Coarse to fine: the first two passes compare only the first COARSE_WINDOW_S of
        // the broadband runs (0.4 of the cost of a 10 s record). The basins in a modal
        // frequency are about max(ζ, 1/(f T)) wide, ≥ 0.5 % for both modes of the rig
        // with T = 4 s, so the 0.5 % steps still land in the right one; the last pass
        // refines on the whole records. (A 2 s window was cheaper but, on the seeds 1–5 and
        // 11–15 of the recovery sweep, left mode 2's damping in a wrong basin on 2 of them.)
        let grid_full = OeProblem::new(model, &p, &stage1, &grid_runs, method)?;
        let grid_win = OeProblem::new(model, &p, &stage1, &grid_runs, method)?
            .with_window((COARSE_WINDOW_S / ts).round() as usize);
        let free_prob = OeProblem::new(model, &p, &stage1, &free_runs, method)?;
        let cost = |prob: &OeProblem<'_>, q: &ParamSet| half_sq(&prob.residuals_at(q));
        let try_value =
            |prob: &OeProblem<'_>, p: &mut ParamSet, best: &mut f64, name: &str, v: f64| {
                let mut q = p.clone();
                if q.set(name, v).is_ok() {
                    let c = prob.cost_below(&q, *best);
                    if c < *best {
                        *best = c;
                        *p = q;
                    }
                }
            };
        // A wide grid whose best point is its edge has not bracketed the minimum (a start
        // with mode 2 at half its value reaches only ×1.6 of it, and mode 1 then moves off
        // to make up for it: 6 of 25 starts of the robustness report stopped there). The
        // wide pass is then run again from where it ended, at most twice more
        // — on broadband runs only: on torque ramps alone (no `free_random` run) the modes
        // are barely excited, the grid's edge is noise, and repeating walked mode 1 from 39
        // to 118 Hz (`tests/cli_identify.rs`, the step-and-ramp campaign of seed 5).
        let wide_repeats_max: usize = if broadband { 2 } else { 0 };
        let (k_lo, k_hi) = (-139i32, 94i32);
        let mut wide_repeats = 0;
        let mut pass = 0;
        while pass < 3 {
            let prob = if pass < 2 { &grid_win } else { &grid_full };
            let mut at_edge: Vec<String> = Vec::new();
            let mut best = cost(prob, &p);
            if stage1.iter().any(|n| n == "actuation_delay_s") {
                for i in 0..=16 {
                    try_value(
                        prob,
                        &mut p,
                        &mut best,
                        "actuation_delay_s",
                        0.25 * ts * i as f64,
                    );
                }
            }
            // The torque limit: it clips the broadband runs' excitation, which the modal
            // grids below would otherwise make up for (×0.5–2 of its value in 5 % steps,
            // then ±10 % in 1 % steps).
            if stage1.iter().any(|n| n == "torque_limit_nm") {
                let l0 = p.get("torque_limit_nm").unwrap_or(f64::NAN);
                let ks: Vec<f64> = if pass == 0 {
                    (-14..=14).map(|k| l0 * (0.05 * k as f64).exp()).collect()
                } else {
                    (-10..=10).map(|k| l0 * (1.0 + 0.01 * k as f64)).collect()
                };
                for v in ks {
                    try_value(prob, &mut p, &mut best, "torque_limit_nm", v);
                }
            }
            // Coulomb level (as a share of the breakaway) and viscous level, on every
            // free-motion run (the slides of the torque ramps carry them).
            if let Some(st) = p.get("friction_static_nm") {
                if settings.friction_grid == FrictionGrid::Joint
                    && pass == 0
                    && stage1.iter().any(|n| n == "friction_coulomb_nm")
                    && stage1.iter().any(|n| n == "friction_viscous_nms")
                {
                    let mut best_c = cost(&free_prob, &p);
                    let cs: Vec<f64> = (0..10).map(|i| st * (0.5 + 0.05 * i as f64)).collect();
                    // The coordinate grid's viscous levels and 1.5·10⁻³ N·m·s, in order.
                    let mut bs = VISCOUS_GRID_NMS.to_vec();
                    bs.push(1.5e-3);
                    bs.sort_by(f64::total_cmp);
                    p = grid2(
                        &free_prob,
                        &p,
                        ("friction_coulomb_nm", &cs),
                        Some(("friction_viscous_nms", &bs)),
                        &mut best_c,
                    );
                }
                if stage1.iter().any(|n| n == "friction_coulomb_nm") {
                    let mut best_c = cost(&free_prob, &p);
                    for ratio in [0.5, 0.6, 0.7, 0.75, 0.8, 0.85, 0.9, 0.95] {
                        try_value(
                            &free_prob,
                            &mut p,
                            &mut best_c,
                            "friction_coulomb_nm",
                            st * ratio,
                        );
                    }
                    if stage1.iter().any(|n| n == "friction_viscous_nms") {
                        for b in VISCOUS_GRID_NMS {
                            try_value(&free_prob, &mut p, &mut best_c, "friction_viscous_nms", b);
                        }
                    }
                    best = cost(prob, &p);
                }
            }
            for name in &modes {
                let v0 = p.get(name).unwrap_or(f64::NAN);
                match pass {
                    // ×0.5 … ×1.6 of the rig's value in 0.5 % (log) steps.
                    0 => {
                        for k in (k_lo..=k_hi).filter(|k| *k != 0) {
                            try_value(prob, &mut p, &mut best, name, v0 * (0.005 * k as f64).exp());
                        }
                        let v = p.get(name).unwrap_or(v0);
                        let edge =
                            |k: i32| (v / (v0 * (0.005 * k as f64).exp()) - 1.0).abs() < 1e-9;
                        if edge(k_lo) || edge(k_hi) {
                            at_edge.push(format!("{name}={v:.4e}"));
                        }
                    }
                    // ±2 % in 0.1 % steps (the last pass on the whole records).
                    _ => {
                        for k in (-20..=20).filter(|k| *k != 0) {
                            try_value(prob, &mut p, &mut best, name, v0 * (1.0 + 0.001 * k as f64));
                        }
                    }
                }
                let zname = format!("{}_zeta", name.trim_end_matches("_hz"));
                if stage1.contains(&zname) {
                    for z in [0.003, 0.005, 0.007, 0.01, 0.014, 0.02, 0.028, 0.04] {
                        try_value(prob, &mut p, &mut best, &zname, z);
                    }
                }
            }
            if pass == 0 && !at_edge.is_empty() && wide_repeats < wide_repeats_max {
                wide_repeats += 1;
                notes.push(format!(
                    "stage 1 grids: {} at the edge of the ×0.5–1.6 grid; the wide pass runs \
                     again from there",
                    at_edge.join(", ")
                ));
                continue;
            }
            pass += 1;
        }
    }
    prof.lap("stage 1 grids", notes);
    notes.push(format!("stage 1 start: {}", summary(&p, &stage1)));
    p = stage_fit(model, &p, &stage1, &free_runs, method, lm_settings, true)?;
    prof.lap("stage 1 LM", notes);
    notes.push(format!(
        "stage 1 ({} free-motion runs): {}",
        free_runs.len(),
        summary(&p, &stage1)
    ));
    // Contact runs, with the link, joint and delay from stage 1: grids over the sensor
    // stiffness (it sets the locked frequency: the same narrow basins as a mode) and the
    // filter cut-off, then LM on the sensor parameters.
    let grid_free: Vec<String> = free
        .iter()
        .filter(|n| !free_motion_param(n))
        .cloned()
        .collect();
    if grid_free.is_empty() {
        return Ok(p);
    }
    let contact_full = OeProblem::new(model, &p, &grid_free, &contact_runs, method)?;
    let contact_win = OeProblem::new(model, &p, &grid_free, &contact_runs, method)?
        .with_window((COARSE_WINDOW_S / model.sample_period_s).round() as usize);
    let cost = |prob: &OeProblem<'_>, q: &ParamSet| half_sq(&prob.residuals_at(q));
    let scan =
        |prob: &OeProblem<'_>, p: &mut ParamSet, name: &str, values: &[f64], best: &mut f64| {
            if !free.iter().any(|f| f == name) {
                return;
            }
            for &v in values {
                let mut q = p.clone();
                if q.set(name, v).is_err() {
                    continue;
                }
                let c = prob.cost_below(&q, *best);
                if c < *best {
                    *best = c;
                    *p = q;
                }
            }
        };
    if let Some(k0) = p.get("sensor_stiffness_n_per_m") {
        // ×0.5 … ×1.6 in 1 % (log) steps, on the first COARSE_WINDOW_S of each contact run
        // (the locked mode is damped by the sensor: its basin is wider than the step).
        let ks: Vec<f64> = (-70..=47).map(|i| k0 * (0.01 * i as f64).exp()).collect();
        let mut best_w = cost(&contact_win, &p);
        scan(
            &contact_win,
            &mut p,
            "sensor_stiffness_n_per_m",
            &ks,
            &mut best_w,
        );
    }
    // Contact gap and restitution: at the rig's gap 0 the cost's derivative in the gap is
    // blind to a gap of tens of µm (the predicted force rises at once either way until the
    // tip has to travel), so the gap starts on a grid; the restitution with it.
    if free.iter().any(|n| n == "contact_gap_m") {
        let mut best_g = cost(&contact_full, &p);
        let restitution = free
            .iter()
            .any(|n| n == "contact_restitution")
            .then_some(("contact_restitution", &RESTITUTION_GRID[..]));
        p = grid2(
            &contact_full,
            &p,
            ("contact_gap_m", &GAP_GRID_M),
            restitution,
            &mut best_g,
        );
    }
    let mut best = cost(&contact_full, &p);
    if let Some(k0) = p.get("sensor_stiffness_n_per_m") {
        // ±2 % in 0.5 % steps on the whole records.
        let ks: Vec<f64> = (-4..=4).map(|i| k0 * (1.0 + 0.005 * i as f64)).collect();
        scan(
            &contact_full,
            &mut p,
            "sensor_stiffness_n_per_m",
            &ks,
            &mut best,
        );
    }
    // Filter cut-off jointly with the delay around its stage-1 value: a second-order
    // filter at f_c lags the force by about √2 / (2π f_c) (0.1–0.3 ms here), the size of a
    // tenth of a sample of delay error.
    let delays: Option<Vec<f64>> = match p.get("actuation_delay_s") {
        Some(d) if free.iter().any(|f| f == "actuation_delay_s") => Some(
            (-4..=4)
                .map(|i| d + 0.05 * model.sample_period_s * i as f64)
                .filter(|v| *v >= 0.0)
                .collect(),
        ),
        _ => None,
    };
    if free.iter().any(|f| f == "sensor_filter_hz") {
        let hz = [
            300.0, 400.0, 500.0, 600.0, 800.0, 1000.0, 1250.0, 1600.0, 2000.0, 2500.0, 3200.0,
            4000.0,
        ];
        p = grid2(
            &contact_full,
            &p,
            ("sensor_filter_hz", &hz),
            delays.as_ref().map(|d| ("actuation_delay_s", &d[..])),
            &mut best,
        );
    }
    // Separation: the contact parameters by continuation in the record length
    // ([`contact_continuation`]), kept when its cost is lower than that of the grids above
    // on the whole records, or, when a measured force loop does not settle, on the first
    // [`CONTACT_JUDGE_WINDOW_S`] of each contact run.
    if free.iter().any(|n| n == "contact_gap_m") {
        let names = stage2_contact_names(free);
        let before = cost(&contact_full, &p);
        let q = contact_continuation(model, &p, &names, &contact_runs, method, lm_settings)?;
        let after = cost(&contact_full, &q);
        let windows = CONTACT_WINDOWS_S
            .iter()
            .map(|w| format!("{w}"))
            .collect::<Vec<_>>()
            .join(", ");
        let unsettled = crate::campaign::unsettled_force_loops(&contact_runs, model.length_m);
        let keep = if unsettled.is_empty() {
            notes.push(format!(
                "stage 2 contact continuation ({windows} s windows): whole-record cost \
                 {after:.4e} against {before:.4e} from the grids: {}",
                if after < before { "kept" } else { "not kept" }
            ));
            after < before
        } else {
            let judge = OeProblem::new(model, &p, &grid_free, &contact_runs, method)?
                .with_window((CONTACT_JUDGE_WINDOW_S / model.sample_period_s).round() as usize);
            let (before_w, after_w) = (cost(&judge, &p), cost(&judge, &q));
            let keep = after < before || after_w < before_w;
            notes.push(format!(
                "stage 2 contact continuation ({windows} s windows): the measured force loop \
                 does not settle on {}; cost {after:.4e} on the whole records and \
                 {after_w:.4e} on their first {CONTACT_JUDGE_WINDOW_S} s, against \
                 {before:.4e} and {before_w:.4e} from the grids: {}",
                unsettled.join(", "),
                if keep { "kept" } else { "not kept" }
            ));
            keep
        };
        if keep {
            p = q;
            best = after;
        }
    }
    if let Some(k0) = p.get("sensor_stiffness_n_per_m") {
        let ks: Vec<f64> = (-12..=12).map(|i| k0 * (1.0 + 0.0025 * i as f64)).collect();
        scan(
            &contact_full,
            &mut p,
            "sensor_stiffness_n_per_m",
            &ks,
            &mut best,
        );
    }
    prof.lap("stage 2 grids", notes);
    notes.push(format!("stage 2 grid: {}", summary(&p, &grid_free)));
    let mut stage2: Vec<String> = grid_free;
    if free.iter().any(|f| f == "actuation_delay_s") {
        stage2.push("actuation_delay_s".into());
    }
    p = stage_fit(model, &p, &stage2, &contact_runs, method, lm_settings, true)?;
    prof.lap("stage 2 LM", notes);
    notes.push(format!(
        "stage 2 ({} contact runs): {}",
        contact_runs.len(),
        summary(&p, &stage2)
    ));
    Ok(p)
}

/// Per block, the RMS of its residual in the signal's unit (weighted residuals times the
/// block's current σ), floored at a twentieth of the quantisation level.
fn reestimated_sigmas(problem: &OeProblem<'_>, r: &[f64]) -> Vec<f64> {
    let mut at = 0;
    problem
        .blocks()
        .iter()
        .map(|b| {
            let n = problem.block_len(b);
            let seg = &r[at..(at + n).min(r.len())];
            at += n;
            let ms = seg.iter().map(|v| v * v).sum::<f64>() / seg.len().max(1) as f64;
            (b.sigma * ms.sqrt()).max(0.05 * problem.sigma_floor(b))
        })
        .collect()
}

/// Wall time and run simulations of the stages of a fit, written to the notes as
/// `profile <stage>: ...` lines.
struct Profile {
    t: std::time::Instant,
    s: (u64, f64, u64, f64),
}

impl Profile {
    fn start() -> Self {
        Profile {
            t: std::time::Instant::now(),
            s: crate::problem::thread_sim_stats(),
        }
    }

    fn lap(&mut self, stage: &str, notes: &mut Vec<String>) {
        let now = crate::problem::thread_sim_stats();
        let wall = self.t.elapsed().as_secs_f64();
        notes.push(format!(
            "profile {stage}: {wall:.2} s, {} run simulations ({:.2} s), {} of them in Jacobians ({:.2} s)",
            now.0 - self.s.0,
            now.1 - self.s.1,
            now.2 - self.s.2,
            now.3 - self.s.3
        ));
        *self = Profile::start();
    }
}

/// Weights every block of `problem` by its residual RMS at `x` ([`reestimated_sigmas`]);
/// left as they are when a simulation there failed.
fn weight_by_residuals_at(problem: &mut OeProblem<'_>, x: &[f64]) -> Result<()> {
    let r = lm::LeastSquaresProblem::residuals(problem, x);
    if r.iter().all(|v| v.is_finite()) {
        let sig = reestimated_sigmas(problem, &r);
        problem.set_sigmas(&sig)?;
    }
    Ok(())
}

/// Whether a note of [`fit_campaign`] says that the data bound an estimate only loosely (on
/// its bound, an interval spanning a decade or more, or one holding zero).
pub fn is_loose_estimate_note(note: &str) -> bool {
    note.contains("not identified in practice")
        || note.contains("bound it only loosely")
        || note.contains("do not fix its sign")
}

fn half_sq(r: &[f64]) -> f64 {
    0.5 * r.iter().map(|v| v * v).sum::<f64>()
}

impl FitResult {
    /// `params` as a name → value map (cli.md `params`).
    pub fn params_map(&self) -> BTreeMap<String, f64> {
        self.params.to_map()
    }

    /// `intervals_95` of cli.md: free, identifiable parameters only.
    pub fn intervals_map(&self) -> BTreeMap<String, [f64; 2]> {
        self.estimates
            .iter()
            .filter_map(|e| e.interval_95.map(|(a, b)| (e.name.clone(), [a, b])))
            .collect()
    }
}
