//! The crate's one error type.

use thiserror::Error;

/// Everything that can go wrong building or running a model.
#[derive(Debug, Error)]
pub enum SimError {
    /// A rig file could not be read.
    #[error("cannot read rig file {path}: {source}")]
    RigRead {
        /// The file.
        path: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// A rig file is not valid TOML for a rig (unknown key, wrong type, ...).
    #[error("rig file {path}: {message}")]
    RigParse {
        /// The file (or `<built-in>`).
        path: String,
        /// The parser's message, which names the line and key.
        message: String,
    },
    /// A rig value is out of range.
    #[error("rig {rig}: key `{key}` = {value}: {reason}")]
    InvalidRigValue {
        /// Rig name or file.
        rig: String,
        /// Dotted key, e.g. `beam.length_m`.
        key: String,
        /// The offending value.
        value: f64,
        /// What is required.
        reason: &'static str,
    },
    /// A rig name that is neither built in nor a file.
    #[error("unknown rig `{name}`: not a built-in (paper, rigid) and no such file")]
    UnknownRig {
        /// The name given.
        name: String,
    },
    /// The rig lacks something a request needs.
    #[error("rig {rig} has no {what}")]
    MissingRigData {
        /// Rig name.
        rig: String,
        /// What is missing (e.g. `modal table`, `beam`).
        what: &'static str,
    },
    /// The mode solver did not find the requested number of roots.
    #[error("mode solver found {found} of {wanted} roots below beta*l = {beta_l_max}")]
    ModeSolver {
        /// Roots wanted.
        wanted: usize,
        /// Roots found.
        found: usize,
        /// Search limit.
        beta_l_max: f64,
    },
    /// A matrix that must be invertible is singular.
    #[error("singular matrix in {context}")]
    Singular {
        /// Where.
        context: &'static str,
    },
    /// A parameter name is not in the set.
    #[error("unknown parameter `{name}`")]
    UnknownParam {
        /// The name.
        name: String,
    },
    /// A parameter value is outside its bounds or not finite.
    #[error("parameter `{name}` = {value} outside [{lower}, {upper}]")]
    ParamOutOfBounds {
        /// Name.
        name: String,
        /// Value.
        value: f64,
        /// Lower bound.
        lower: f64,
        /// Upper bound.
        upper: f64,
    },
    /// An effect specification could not be parsed.
    #[error("effect spec `{spec}`: {reason}")]
    BadEffect {
        /// The text given.
        spec: String,
        /// What is wrong.
        reason: String,
    },
    /// A discrete controller's metadata (`controller_*` keys) cannot describe a controller.
    #[error("controller metadata `{key}` = \"{value}\": {reason}")]
    BadController {
        /// The key, e.g. `controller_den`.
        key: String,
        /// Its value as given (empty when missing).
        value: String,
        /// What is wrong.
        reason: String,
    },
    /// An invalid simulation request (duration, gains, ...).
    #[error("invalid {what} = {value}: {reason}")]
    InvalidInput {
        /// The quantity.
        what: &'static str,
        /// The value.
        value: f64,
        /// What is required.
        reason: &'static str,
    },
}

/// Result alias.
pub type Result<T> = std::result::Result<T, SimError>;
