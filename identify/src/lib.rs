//! flexarm-identify: the identification machinery of flexarm.
//!
//! ```
//! use flexarm_identify::spectral::{find_resonances_frf, frf_h1, PeakConfig, WelchConfig};
//! use flexarm_identify::rng::SplitMix64;
//!
//! // A lightly damped resonance at fs/8 driven by white noise: y[n] = 2ρcos(θ) y[n-1] - ρ² y[n-2] + u[n-1].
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
//! # Limitations
//!
//! - Spectral estimates are Welch averages with a Hann window: damping from a resonance whose
//!   half-power bandwidth spans fewer than about 5 bins is biased upward by leakage
//!   (reported as `bandwidth_bins`); lengthen the segments or fit in the time domain.
//! - Resonance finding treats each peak as a single mode; closely spaced modes (within about
//!   one half-power bandwidth) are not separated.
//! - The instrumental-variable FRF needs a reference that excites the loop over the band of
//!   interest; where `γ²_ru` is small it is noisy, not biased.
#![warn(missing_docs)]
// Index loops mirror the textbook formulas of the small matrix algorithms here.
#![allow(clippy::needless_range_loop)]

pub mod dist;
pub mod error;
pub mod filter;
pub mod linalg;
pub mod lm;
pub mod rigid;
pub mod rng;
pub mod spectral;
pub mod stats;

pub use error::{IdentifyError, Result};
