//! flexarm-simulate: the physics of a force-controlled elastic arm.
//!
//! One flexible link on a direct-drive hub pressing on a tip force sensor, after the seed paper
//! (*Dynamic Stability of a Force-Controlled Elastic Robot Manipulator*). This crate holds the
//! rig description ([`rig`]), the assumed-mode solver (Eq. 1–2, [`modes`]), the one model type
//! [`ArmModel`] with switchable [`Effects`] ([`model`], [`effects`]): with no effects it is the
//! locked-contact model (Eq. 6) or the free-motion model (Appendix A), its state space and
//! zero-order hold (Eq. 7–8, [`linalg`]) and the discrete simulator ([`linear`]); with effects
//! it runs in the event-driven hybrid simulator ([`hybrid`]). Also: the explicit force law
//! (Eq. 9, [`law`]) and discrete controllers stated as data ([`controller`]), closed-loop poles, critical gains and sweeps, the noise-free
//! replays of cli.md's `fitted` test with a non-monotone-aware critical-gain search and
//! parallel stability maps ([`stability`]), one run classifier with its numbers
//! ([`classify`]), the named parameter set that identification moves ([`params`]) and the
//! experiment generators of run-format.md ([`experiments`]).
//!
//! ```
//! use flexarm_simulate::{ArmModel, Configuration, ModeSource, Rig, stability};
//! let rig = Rig::paper();
//! let model = ArmModel::from_rig(&rig, ModeSource::Table, None).unwrap();
//! let d = model.discretize(Configuration::Locked, rig.sample_period_s).unwrap();
//! let kf = stability::critical_kf(&d, 0.05, 10.0, 1e-6).unwrap();
//! assert!((kf - 0.0704).abs() < 5e-4);
//!
//! // The same model with the effects the paper reports, in closed loop from light contact.
//! use flexarm_simulate::experiments::{run_experiment, Experiment, ExperimentKind};
//! let measured = model.as_measured(&rig).unwrap();
//! let run = run_experiment(&measured, &Experiment::new(ExperimentKind::ClosedLoop), "cl-01",
//!                          Default::default()).unwrap();
//! assert!(run.trace.impacts > 0);
//! ```
//!
//! # Limitations
//! - Small-deflection Bernoulli–Euler link, higher-order (centrifugal) terms of Eq. 3 ignored,
//!   as in the paper; one joint.
//! - The mode solver is accurate for the first ~20 modes (β l up to ~60).
//! - The contact is rigid with Newton restitution (no penalty stiffness); see [`hybrid`].
//! - No file formats here: run files are written by the binary and the ingest crate.
//! - `NOTES.md` beside this crate records the modelling choices and where the model and the
//!   paper's experiments disagree.

#![warn(missing_docs)]
// Index loops mirror the matrix formulas of the paper (M_ij, Φ_ij) and are kept on purpose.
#![allow(clippy::needless_range_loop)]

pub mod classify;
pub mod controller;
pub mod effects;
pub mod error;
pub mod experiments;
pub mod fe;
pub mod hub_shapes;
pub mod hybrid;
pub mod law;
pub mod linalg;
pub mod linear;
pub mod model;
pub mod modes;
pub mod params;
pub mod rig;
pub mod rng;
mod sampling;
pub mod sim;
pub mod stability;
pub mod trace;

pub use classify::{classify_run, Classification, ClassifySettings};
pub use controller::{DiscreteController, Feedback, Reference};
pub use error::{Result, SimError};
pub use law::{ExplicitForce, Law, LawMemory, TorqueProfile};
pub use model::{
    ArmModel, Configuration, ContactSeparation, Discrete, Effects, JointFriction, Measurement,
    ModeSource, SensorFilter, StateSpace,
};
pub use modes::{solve_modes, ModalData, ModeShape};
pub use params::{Param, ParamSet};
pub use rig::Rig;
pub use trace::{classify, RunClass, Trace};
