//! Initial estimates taken from the data itself, to start the fits from: damping and
//! frequency of a free decay (logarithmic decrement), and breakaway (static friction) torque
//! from a slow torque ramp.

use serde::{Deserialize, Serialize};

use crate::error::{check_finite, check_same_len, IdentifyError, Result};

/// Frequency and damping of a free decay.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DecayEstimate {
    /// Damped oscillation frequency `1 / mean peak spacing`, in Hz.
    pub damped_hz: f64,
    /// Undamped natural frequency `f_d / √(1 − ζ²)`, in Hz.
    pub natural_hz: f64,
    /// Damping ratio from the logarithmic decrement.
    pub zeta: f64,
    /// Number of cycles the estimate spans.
    pub cycles: usize,
}

/// Logarithmic decrement of a free decay `x` (one mode dominating) sampled at `fs_hz`:
/// `δ = ln(A₀ / A_n) / n` over the positive peaks whose amplitude stays above
/// `noise_floor` (absolute, in the signal's unit), `ζ = δ / √(4π² + δ²)`. Peak times and
/// amplitudes are refined by parabolic interpolation. The mean of `x` is removed first.
///
/// `Ok(None)` when fewer than two peaks stand above the floor (nothing decays measurably).
pub fn log_decrement(x: &[f64], fs_hz: f64, noise_floor: f64) -> Result<Option<DecayEstimate>> {
    check_finite("x", x)?;
    if !(fs_hz > 0.0 && fs_hz.is_finite()) {
        return Err(IdentifyError::InvalidSetting {
            name: "fs_hz",
            value: fs_hz,
            reason: "sampling rate must be positive and finite",
        });
    }
    if x.len() < 5 {
        return Err(IdentifyError::TooShort {
            name: "x",
            len: x.len(),
            min: 5,
        });
    }
    // Remove the final rest value (the decay's asymptote), estimated from the last 10 %.
    let tail = &x[x.len() - x.len() / 10 - 1..];
    let rest = tail.iter().sum::<f64>() / tail.len() as f64;
    let c: Vec<f64> = x.iter().map(|v| v - rest).collect();
    let mut peaks: Vec<(f64, f64)> = Vec::new();
    for k in 1..c.len() - 1 {
        if c[k] > c[k - 1] && c[k] >= c[k + 1] && c[k] > noise_floor {
            let (a, b, d) = (c[k - 1], c[k], c[k + 1]);
            let den = a - 2.0 * b + d;
            let delta = if den < 0.0 {
                (0.5 * (a - d) / den).clamp(-0.5, 0.5)
            } else {
                0.0
            };
            let amp = b - 0.25 * (a - d) * delta;
            // A genuine oscillation peak is separated from the previous one by a crossing
            // below zero; noise ripples on one lobe are merged into the highest.
            let crossed = peaks
                .last()
                .is_none_or(|&(t0, _)| c[(t0 as usize)..k].iter().any(|v| *v < 0.0));
            if crossed {
                peaks.push((k as f64 + delta, amp));
            } else if let Some(last) = peaks.last_mut() {
                if amp > last.1 {
                    *last = (k as f64 + delta, amp);
                }
            }
        }
    }
    if peaks.len() < 2 {
        return Ok(None);
    }
    let n = peaks.len() - 1;
    let (t0, a0) = peaks[0];
    let (tn, an) = peaks[n];
    let delta = (a0 / an).ln() / n as f64;
    let zeta = delta / (4.0 * std::f64::consts::PI.powi(2) + delta * delta).sqrt();
    let damped_hz = n as f64 * fs_hz / (tn - t0);
    Ok(Some(DecayEstimate {
        damped_hz,
        natural_hz: damped_hz / (1.0 - zeta * zeta).sqrt(),
        zeta,
        cycles: n,
    }))
}

/// Breakaway found on a torque ramp.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Breakaway {
    /// Sample at which the joint had moved by more than the threshold.
    pub index: usize,
    /// Torque at the last sample before motion was detected, in N m (N): the largest torque
    /// the joint withstood at rest.
    pub torque_nm: f64,
}

/// Breakaway torque of a joint driven by a slow torque ramp from rest: the torque at the
/// last sample before `theta` left its initial value by more than `motion_threshold`
/// (rad or m; a few encoder counts). `Ok(None)` if the joint never moved.
pub fn breakaway_torque(
    theta: &[f64],
    tau: &[f64],
    motion_threshold: f64,
) -> Result<Option<Breakaway>> {
    check_same_len("theta", theta, "tau", tau)?;
    check_finite("theta", theta)?;
    check_finite("tau", tau)?;
    if !(motion_threshold > 0.0 && motion_threshold.is_finite()) {
        return Err(IdentifyError::InvalidSetting {
            name: "motion_threshold",
            value: motion_threshold,
            reason: "must be positive and finite",
        });
    }
    let Some(&theta0) = theta.first() else {
        return Ok(None);
    };
    Ok(theta
        .iter()
        .position(|th| (th - theta0).abs() > motion_threshold)
        .map(|index| Breakaway {
            index,
            torque_nm: tau[index.saturating_sub(1)],
        }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SplitMix64;

    #[test]
    fn log_decrement_of_damped_sines_with_noise() {
        for seed in 0..20 {
            let mut rng = SplitMix64::new(seed);
            let f = rng.range(5.0, 60.0);
            let zeta = rng.log_range(0.005, 0.05);
            let fs = 1000.0;
            let wn = std::f64::consts::TAU * f;
            let wd = wn * (1.0 - zeta * zeta).sqrt();
            let offset = rng.range(-1.0, 1.0);
            // Long enough to decay to ~1 % (ln 100 / (ζ ωn) seconds), but at most 20 s.
            let dur = (4.6 / (zeta * wn)).min(20.0);
            let n = (dur * fs) as usize;
            let x: Vec<f64> = (0..n)
                .map(|k| {
                    let t = k as f64 / fs;
                    offset + (-zeta * wn * t).exp() * (wd * t).cos() + 1e-3 * rng.normal()
                })
                .collect();
            let est = log_decrement(&x, fs, 0.05).unwrap().unwrap();
            assert!(
                (est.natural_hz / f - 1.0).abs() < 0.005,
                "seed {seed}: {est:?} vs f {f}"
            );
            assert!(
                (est.zeta / zeta - 1.0).abs() < 0.05,
                "seed {seed}: {est:?} vs zeta {zeta}"
            );
        }
        let flat = vec![0.0; 100];
        assert_eq!(log_decrement(&flat, 1000.0, 0.01).unwrap(), None);
    }

    #[test]
    fn breakaway_on_a_ramp() {
        // Joint at rest until τ exceeds 0.37, then moving.
        let tau: Vec<f64> = (0..1000).map(|k| k as f64 * 1e-3).collect();
        let theta: Vec<f64> = tau
            .iter()
            .map(|&t| if t > 0.37 { (t - 0.37) * 10.0 } else { 0.0 })
            .collect();
        let b = breakaway_torque(&theta, &tau, 1e-3).unwrap().unwrap();
        assert!((b.torque_nm - 0.37).abs() < 2e-3, "{b:?}");
        assert_eq!(
            breakaway_torque(&[0.0; 10], &[1.0; 10], 1e-3).unwrap(),
            None
        );
        assert!(breakaway_torque(&[0.0; 10], &[1.0; 9], 1e-3).is_err());
    }
}
