//! Multiple shooting as an estimation cost (issue 31, item 2; opt-in through
//! [`crate::fit::FitSettings::shooting`]).
//!
//! The free-run (simulation-error) cost of a lightly damped oscillator over a long record
//! has local minima about `1/(f T)` apart in relative frequency (Ribeiro et al., Automatica
//! 2020): from a start a few per cent off, LM on it ends in the wrong basin. Short windows,
//! each simulated from its own initial state, smooth the cost; the fit then grows the
//! windows and ends on the free-run cost.
//!
//! ```no_run
//! use flexarm_identify::campaign::FitData;
//! use flexarm_identify::fit::{fit_campaign, FitSettings};
//! use flexarm_identify::shooting::ShootingSettings;
//! use flexarm_simulate::{ArmModel, ModeSource, Rig};
//! let model = ArmModel::from_rig(&Rig::paper(), ModeSource::Table, None)?;
//! let data = FitData::load(&["campaign/".into()])?;
//! let settings = FitSettings {
//!     shooting: Some(ShootingSettings::default()),
//!     ..FitSettings::default()
//! };
//! let fit = fit_campaign(&model, &data, &settings)?;
//! if let Some(s) = &fit.shooting {
//!     println!("first window {:.3} s, {} stages", s.window.window_s, s.stages.len());
//! }
//! # Ok::<(), flexarm_identify::IdentifyError>(())
//! ```
//!
//! - [`length`]: the first window's length from the measured resonances.
//! - [`cost`]: the cost, each window's state eliminated by variable projection; windows
//!   evaluated in parallel (rayon).
//! - [`homotopy`]: the stages of growing windows and their report.
//!
//! # Limitations
//! - Each stage costs about (free parameters + 1) × (2 + state size / 8) simulations of the
//!   campaign per LM iteration; it is an option for starts far from the data (a rig file
//!   whose modes are 30 % off), not the default.
//! - The actuation delay line starts empty at every window (see [`cost`]).
//! - [`shooting_homotopy`] refuses a model with friction, separation or a torque limit (the
//!   fit notes it and goes on without the stage): [`ShootingCost`] handles them, each
//!   window's state a few damped Gauss–Newton steps from the previous window's end, but a
//!   stage took minutes on such a campaign.

pub mod cost;
pub mod homotopy;
pub mod length;

pub use cost::ShootingCost;
pub use homotopy::{shooting_homotopy, ShootingReport, ShootingSettings, ShootingStage};
pub use length::{window_length, LengthSource, WindowLength};
