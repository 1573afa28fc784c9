//! flexarm-identify: the identification machinery of flexarm — spectra, least squares,
//! statistics and the rigid-joint baseline that the `spectrum` and `identify` commands build
//! on.
//!
//! ```
//! use flexarm_identify::spectral::{find_resonances_frf, frf_h1, PeakConfig, WelchConfig};
//! use flexarm_identify::rng::SplitMix64;
//!
//! // A lightly damped resonance at fs/8 driven by white noise:
//! // y[n] = 2ρ cos(θ) y[n-1] − ρ² y[n-2] + u[n-1].
//! let (fs_hz, rho, theta) = (1000.0, 0.995_f64, std::f64::consts::PI / 4.0);
//! let mut rng = SplitMix64::new(1);
//! let u = rng.normal_vec(1 << 15, 1.0);
//! let mut y = vec![0.0; u.len()];
//! for n in 2..u.len() {
//!     y[n] = 2.0 * rho * theta.cos() * y[n - 1] - rho * rho * y[n - 2] + u[n - 1];
//! }
//! let frf = frf_h1(&u, &y, fs_hz, &WelchConfig::new(4096)?)?;
//! let modes = find_resonances_frf(&frf, &PeakConfig::default());
//! assert_eq!(modes.len(), 1);
//! assert!((modes[0].hz - 125.0).abs() < 0.5);
//! # Ok::<(), flexarm_identify::IdentifyError>(())
//! ```
//!
//! # Modules
//!
//! - [`spectral`]: Welch PSD/CSD, H1 and instrumental-variable (closed-loop) frequency
//!   responses, coherence, resonance finding — the PSD of a response to white-noise torque
//!   is how the seed paper shows its link's natural frequencies (Fig. 6, against Eq. 2).
//! - [`lm`]: Levenberg–Marquardt as an argmin `Solver` over a [`lm::LeastSquaresProblem`],
//!   argmin's Nelder–Mead as a derivative-free start, finite-difference Jacobians.
//! - [`stats`]: fit %, NRMSE, AIC/BIC/FPE, covariance and intervals with identifiability,
//!   residual whiteness and input–residual correlation tests, the model-error model.
//! - [`rigid`]: inverse-dynamics least squares of a rigid joint (inertia, viscous and Coulomb
//!   friction, torque offset) from position and torque logs, open or closed loop.
//! - [`initial`]: starting values from the data: logarithmic decrement of a free decay,
//!   breakaway torque of a torque ramp.
//! - [`filter`]: Savitzky–Golay and zero-phase Butterworth filters, finite differences.
//! - [`campaign`]: a campaign (folder or files, any form ingest reads) as fit data: per run
//!   the signals by role, the experiment and the controller metadata.
//! - [`controller_fit`]: a run's discrete controller `C(z)` identified from its logged
//!   command, reference and feedback (equation-error least squares, orders by held-out runs
//!   or BIC), as the `controller = discrete` law the closed-loop replay runs.
//! - [`problem`]: the output-error problem over all runs at once on the hybrid model of the
//!   simulate crate — log / static-over-Coulomb parameterisation, noise-level weights,
//!   direct or closed-loop (controller replayed from the metadata) simulation.
//! - [`fit`]: data-driven initial estimates, Nelder–Mead then Levenberg–Marquardt, intervals
//!   (log intervals transformed back), fit %, NRMSE, AIC/BIC/FPE, residual tests.
//! - [`paramfile`]: the fitted-parameter file read by `simulate --params` and
//!   `stability --params`.
//! - [`dist`], [`linalg`], [`rng`]: the small numerical pieces these need (distribution
//!   quantiles, dense SVD/Cholesky, a seeded generator).
//!
//! # Limitations
//!
//! - Spectral estimates are Welch averages with a Hann window: damping from a resonance whose
//!   half-power bandwidth spans fewer than about 5 bins is biased upward by leakage
//!   (reported as `bandwidth_bins`); lengthen the segments or fit in the time domain.
//!   Damping from a PSD alone is about twice as uncertain as from an FRF (the input's own
//!   randomness does not cancel).
//! - Resonance finding treats each peak as a single mode; closely spaced modes (within about
//!   one half-power bandwidth) are not separated. Peaks below the coherence threshold
//!   (default 0.8) are not reported at all.
//! - The instrumental-variable FRF needs a reference that excites the loop over the band of
//!   interest; where `γ²_ru` is small it is noisy, not biased.
//! - Levenberg–Marquardt is a local method and Nelder–Mead is not a global one either: a
//!   start far from the optimum can end on a plateau (reported as converged with a
//!   rank-deficient Jacobian — check [`stats::parameter_uncertainty`]). Bounds are not
//!   supported; keep parameters physical by the parameterization (logs).
//! - The output-error fit ([`fit`]) does not yet reach the recovery tolerances of issue 5 on
//!   campaigns with stick-slip friction (see `tests/recovery.rs`, ignored); free-motion runs
//!   are replayed open loop from `tau_cmd` (their position-loop excitation is not logged).
//! - Covariances are the asymptotic `σ² (JᵀJ)⁻¹` of a correctly specified model with white
//!   residuals; with coloured residuals or model bias the intervals are too narrow (check
//!   the residual tests). Weighted problems must pass already weighted residuals.
//! - The rigid-joint regression has no stiction term (slow and reversal samples are dropped
//!   instead) and is ordinary least squares: encoder noise in `θ̈` biases the inertia toward
//!   zero (errors in variables), by about 0.5 % with an 18-bit encoder at 1 kHz and the
//!   default 20 ms smoothing, more with less smoothing.
#![warn(missing_docs)]
// Index loops mirror the textbook formulas of the small matrix algorithms here.
#![allow(clippy::needless_range_loop)]

pub mod campaign;
pub mod controller_fit;
pub mod diagnose;
pub mod dist;
pub mod error;
pub mod filter;
pub mod fit;
pub mod horizon;
pub mod initial;
pub mod linalg;
pub mod lm;
pub mod paramfile;
pub mod problem;
pub mod rigid;
pub mod rng;
pub mod shooting;
pub mod spectral;
pub mod start;
pub mod stats;

pub use error::{IdentifyError, Result};
