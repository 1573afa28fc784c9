//! The crate's one error type.

/// Input that can never be identified: wrong lengths, non-finite samples, invalid settings.
///
/// Not converging is *not* an error: optimizers return a [`crate::lm::FitStatus`] instead.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IdentifyError {
    /// A signal is shorter than the method needs.
    #[error("signal `{name}` has {len} samples; at least {min} are needed")]
    TooShort {
        /// Role of the signal (`"u"`, `"y"`, `"theta"`, ...).
        name: &'static str,
        /// Samples given.
        len: usize,
        /// Samples needed.
        min: usize,
    },
    /// Two signals that must be sampled together differ in length.
    #[error("signals `{a}` ({len_a} samples) and `{b}` ({len_b} samples) differ in length")]
    LengthMismatch {
        /// First signal's role.
        a: &'static str,
        /// First signal's length.
        len_a: usize,
        /// Second signal's role.
        b: &'static str,
        /// Second signal's length.
        len_b: usize,
    },
    /// A sample is NaN or infinite.
    #[error("signal `{name}` has a non-finite value ({value}) at sample {index}")]
    NonFinite {
        /// Signal role.
        name: &'static str,
        /// Sample index (0-based).
        index: usize,
        /// The offending value.
        value: f64,
    },
    /// A setting is out of its valid range.
    #[error("invalid setting `{name}` = {value}: {reason}")]
    InvalidSetting {
        /// Setting name as in the config struct.
        name: &'static str,
        /// Value given.
        value: f64,
        /// What the valid range is.
        reason: &'static str,
    },
    /// A least-squares problem has fewer usable rows than parameters.
    #[error("{what}: {rows} usable rows for {cols} parameters")]
    Underdetermined {
        /// Which regression.
        what: &'static str,
        /// Usable rows (observations).
        rows: usize,
        /// Parameters.
        cols: usize,
    },
    /// A residual or Jacobian has the wrong shape.
    #[error("{what}: expected {expected} entries, got {got}")]
    Shape {
        /// Which quantity.
        what: &'static str,
        /// Expected count.
        expected: usize,
        /// Actual count.
        got: usize,
    },
    /// The optimizer framework (argmin) reported an internal error (not a non-convergence).
    #[error("optimizer `{solver}` failed: {message}")]
    Optimizer {
        /// Solver name.
        solver: &'static str,
        /// argmin's message.
        message: String,
    },
    /// A run or campaign could not be read (ingest's message names the file and place).
    #[error("reading `{path}`: {message}")]
    Input {
        /// The file or folder.
        path: String,
        /// What went wrong there.
        message: String,
    },
    /// A run lacks what the fit needs, or its metadata is unusable.
    #[error("run `{run}`: {reason}")]
    Run {
        /// Run id or file.
        run: String,
        /// Why it cannot be used.
        reason: String,
    },
    /// The model could not be built or simulated (simulate's message).
    #[error("model: {message}")]
    Model {
        /// The simulator's message.
        message: String,
    },
    /// A parameter name or value is not usable.
    #[error("parameter `{name}`: {reason}")]
    Param {
        /// Parameter name.
        name: String,
        /// Why.
        reason: String,
    },
    /// A fit's start lies outside a parameter's bounds: input that cannot be fitted until the
    /// start or the bound moves.
    #[error(
        "parameter `{name}`: the start {start} ({start_from}) lies {} its {side} bound {bound} \
         ({bound_from}); state a start within the bounds or move the bound",
        side.beyond()
    )]
    StartOutOfBounds {
        /// Parameter name.
        name: String,
        /// The start.
        start: f64,
        /// Where the start came from (a rig file's key, `--effects`, a data-driven estimate).
        start_from: String,
        /// The bound the start is beyond.
        bound: f64,
        /// Which bound.
        side: BoundSide,
        /// Where that bound came from (a rig file's `[params.NAME]` table, or the rule).
        bound_from: String,
    },
    /// A parameter file is malformed.
    #[error("parameter file `{path}`: key `{key}`: {reason}")]
    ParamFile {
        /// The file.
        path: String,
        /// The offending key (JSON path).
        key: String,
        /// Why.
        reason: String,
    },
}

/// Which side of a parameter's range.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BoundSide {
    /// The lower bound.
    Lower,
    /// The upper bound.
    Upper,
}

impl BoundSide {
    /// `below` or `above`: where a value beyond this bound lies.
    pub fn beyond(&self) -> &'static str {
        match self {
            BoundSide::Lower => "below",
            BoundSide::Upper => "above",
        }
    }
}

impl std::fmt::Display for BoundSide {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            BoundSide::Lower => "lower",
            BoundSide::Upper => "upper",
        })
    }
}

impl From<flexarm_simulate::SimError> for IdentifyError {
    fn from(e: flexarm_simulate::SimError) -> Self {
        IdentifyError::Model {
            message: e.to_string(),
        }
    }
}

/// Result alias for this crate.
pub type Result<T> = std::result::Result<T, IdentifyError>;

/// Checks that every sample is finite.
pub(crate) fn check_finite(name: &'static str, x: &[f64]) -> Result<()> {
    match x.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(IdentifyError::NonFinite {
            name,
            index,
            value: x[index],
        }),
        None => Ok(()),
    }
}

/// Checks that two signals have the same length.
pub(crate) fn check_same_len(
    a: &'static str,
    xa: &[f64],
    b: &'static str,
    xb: &[f64],
) -> Result<()> {
    if xa.len() != xb.len() {
        return Err(IdentifyError::LengthMismatch {
            a,
            len_a: xa.len(),
            b,
            len_b: xb.len(),
        });
    }
    Ok(())
}
