//! Scores that rank models of loops that do not settle (issue 31, item 3): held-out fit %
//! of k-step-ahead predictions, beside the free-run (simulated) fit %.
//!
//! ```no_run
//! use flexarm_identify::horizon::{horizon_fits, DEFAULT_HORIZONS_S};
//! use flexarm_identify::{campaign::FitData, problem::Method};
//! use flexarm_simulate::{ArmModel, ModeSource, Rig};
//! let model = ArmModel::from_rig(&Rig::paper(), ModeSource::Table, None)?;
//! let data = FitData::load(&["campaign/".into()])?;
//! for h in horizon_fits(&model, &data.runs, Method::ClosedLoop, &DEFAULT_HORIZONS_S, None)? {
//!     println!("{:.0} ms ahead: {:.1} %", 1e3 * h.horizon_s, h.fit_percent);
//! }
//! # Ok::<(), flexarm_identify::IdentifyError>(())
//! ```
//!
//! - [`windows`]: where the predictions start, which samples estimate the state, which are
//!   scored.
//! - [`state`]: the state at a window's start from the measured outputs (Gauss–Newton on the
//!   initial state, exact in one step for a model without friction, separation or a torque
//!   limit), and the run's law shifted to start there.
//! - [`predict`]: the fit % of the predictions per block and their mean, at given horizons.
//!
//! # Limitations
//! - The simulator's actuation delay line starts empty at every window (see [`state`]):
//!   the estimation segment absorbs the missing torque, not exactly.
//! - A law this module cannot shift (a discrete controller with memory) gets no horizon
//!   score for its runs (NaN blocks, left out of the means).
//! - On a model with friction or separation the state estimate is a few damped
//!   Gauss–Newton steps from the previous window's state, not a global optimum.
//! - Plain loops: windows and runs are evaluated one after the other.

pub mod predict;
pub mod state;
pub mod windows;

pub use predict::{horizon_fits, horizon_key, HorizonBlock, HorizonFit, DEFAULT_HORIZONS_S};
