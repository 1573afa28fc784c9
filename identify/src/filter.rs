//! Zero-phase smoothing and differentiation of sampled signals.
//!
//! - Savitzky–Golay (Savitzky & Golay 1964; Schafer, "What is a Savitzky–Golay filter?",
//!   IEEE SP Magazine 2011): local least-squares polynomial of degree `p` over `2m + 1`
//!   samples, evaluated (or differentiated) at the centre; exact for polynomials of degree
//!   ≤ `p`; near the ends the polynomial of the first/last full window is evaluated off-centre
//!   (scipy's `mode="interp"`).
//! - Butterworth low-pass as cascaded biquads (bilinear transform with pre-warping), run
//!   forward and backward (`filtfilt`: zero phase, squared magnitude) with odd-reflection
//!   padding and steady-state initial conditions.

use crate::error::{check_finite, IdentifyError, Result};
use crate::linalg::cholesky_solve;

/// `(AᵀA)⁻¹Aᵀ` of the Vandermonde matrix on `x = i/m`, `i = −m..m`: row `j` maps the window
/// to the coefficient of `x^j`.
fn sg_projection(m: usize, p: usize) -> Option<Vec<Vec<f64>>> {
    let xs: Vec<f64> = (-(m as i64)..=m as i64)
        .map(|i| i as f64 / m as f64)
        .collect();
    let a: Vec<Vec<f64>> = xs
        .iter()
        .map(|x| (0..=p).map(|j| x.powi(j as i32)).collect())
        .collect();
    let ata: Vec<Vec<f64>> = (0..=p)
        .map(|r| {
            (0..=p)
                .map(|c| a.iter().map(|row| row[r] * row[c]).sum())
                .collect()
        })
        .collect();
    // Column i of (AᵀA)⁻¹Aᵀ solves (AᵀA) c = A_iᵀ.
    let cols: Vec<Vec<f64>> = a
        .iter()
        .map(|row| cholesky_solve(&ata, row))
        .collect::<Option<_>>()?;
    Some(
        (0..=p)
            .map(|j| cols.iter().map(|c| c[j]).collect())
            .collect(),
    )
}

/// Weights of the `d`-th derivative of the window polynomial at `x0` (in units of `x = i/m`).
fn sg_weights(proj: &[Vec<f64>], d: usize, x0: f64) -> Vec<f64> {
    let n = proj[0].len();
    let mut w = vec![0.0; n];
    for (j, row) in proj.iter().enumerate().skip(d) {
        // d/dx^d x^j = j!/(j−d)! x^{j−d}
        let falling: f64 = ((j - d + 1)..=j).map(|v| v as f64).product();
        let coef = falling * x0.powi((j - d) as i32);
        for (wi, pi) in w.iter_mut().zip(row) {
            *wi += coef * pi;
        }
    }
    w
}

/// Savitzky–Golay smoothing (`deriv = 0`) or derivative (`deriv ≥ 1`, in units per
/// second^deriv) of `x` sampled every `sample_period_s`, window `2 half_window + 1`,
/// polynomial degree `poly_order`.
pub fn savitzky_golay(
    x: &[f64],
    half_window: usize,
    poly_order: usize,
    deriv: usize,
    sample_period_s: f64,
) -> Result<Vec<f64>> {
    let len = 2 * half_window + 1;
    if half_window == 0 || poly_order >= len || deriv > poly_order {
        return Err(IdentifyError::InvalidSetting {
            name: "poly_order",
            value: poly_order as f64,
            reason: "need half_window >= 1, poly_order < 2 half_window + 1 and deriv <= poly_order",
        });
    }
    if !(sample_period_s > 0.0 && sample_period_s.is_finite()) {
        return Err(IdentifyError::InvalidSetting {
            name: "sample_period_s",
            value: sample_period_s,
            reason: "must be positive and finite",
        });
    }
    if x.len() < len {
        return Err(IdentifyError::TooShort {
            name: "x",
            len: x.len(),
            min: len,
        });
    }
    check_finite("x", x)?;
    let m = half_window;
    // Degrees above 8 make the normal matrix numerically singular; refuse them.
    let proj = sg_projection(m, poly_order)
        .filter(|_| poly_order <= 8)
        .ok_or(IdentifyError::InvalidSetting {
            name: "poly_order",
            value: poly_order as f64,
            reason: "Savitzky-Golay degree must be at most 8",
        })?;
    // x = i/m, so d/dt = (1 / (m Δt)) d/dx.
    let scale = (m as f64 * sample_period_s).powi(deriv as i32);
    let centre = sg_weights(&proj, deriv, 0.0);
    let n = x.len();
    let mut out = vec![0.0; n];
    for k in m..n - m {
        out[k] = centre
            .iter()
            .zip(&x[k - m..=k + m])
            .map(|(w, v)| w * v)
            .sum::<f64>()
            / scale;
    }
    for k in 0..m {
        let w = sg_weights(&proj, deriv, (k as f64 - m as f64) / m as f64);
        out[k] = w.iter().zip(&x[..len]).map(|(w, v)| w * v).sum::<f64>() / scale;
        let w = sg_weights(&proj, deriv, (m - k) as f64 / m as f64);
        out[n - 1 - k] = w.iter().zip(&x[n - len..]).map(|(w, v)| w * v).sum::<f64>() / scale;
    }
    Ok(out)
}

/// One second-order section, transposed direct form II.
#[derive(Debug, Clone, Copy)]
struct Biquad {
    b: [f64; 3],
    a: [f64; 2],
}

impl Biquad {
    fn run(&self, x: &mut [f64]) {
        // Steady-state start for the first sample (unity DC gain).
        let c = x.first().copied().unwrap_or(0.0);
        let mut z1 = (1.0 - self.b[0]) * c;
        let mut z2 = (self.b[2] - self.a[1]) * c;
        for v in x.iter_mut() {
            let y = self.b[0] * *v + z1;
            z1 = self.b[1] * *v - self.a[0] * y + z2;
            z2 = self.b[2] * *v - self.a[1] * y;
            *v = y;
        }
    }
}

/// Zero-phase Butterworth low-pass of even `order` (2, 4, 6, 8) at `cutoff_hz`.
///
/// The forward–backward pass squares the magnitude: the −3 dB point of the single pass
/// becomes −6 dB at `cutoff_hz`.
pub fn butterworth_filtfilt(
    x: &[f64],
    cutoff_hz: f64,
    order: usize,
    sample_period_s: f64,
) -> Result<Vec<f64>> {
    if !((2..=8).contains(&order) && order % 2 == 0) {
        return Err(IdentifyError::InvalidSetting {
            name: "order",
            value: order as f64,
            reason: "Butterworth order must be 2, 4, 6 or 8",
        });
    }
    let fs = 1.0 / sample_period_s;
    if !(sample_period_s > 0.0 && cutoff_hz > 0.0 && cutoff_hz < 0.5 * fs) {
        return Err(IdentifyError::InvalidSetting {
            name: "cutoff_hz",
            value: cutoff_hz,
            reason: "must lie between 0 and the Nyquist frequency",
        });
    }
    if x.len() < 4 {
        return Err(IdentifyError::TooShort {
            name: "x",
            len: x.len(),
            min: 4,
        });
    }
    check_finite("x", x)?;
    let k = (std::f64::consts::PI * cutoff_hz / fs).tan();
    let sections: Vec<Biquad> = (1..=order / 2)
        .map(|i| {
            let phi = std::f64::consts::PI * (2 * i + order - 1) as f64 / (2 * order) as f64;
            let q = -1.0 / (2.0 * phi.cos());
            let norm = 1.0 / (1.0 + k / q + k * k);
            let b0 = k * k * norm;
            Biquad {
                b: [b0, 2.0 * b0, b0],
                a: [2.0 * (k * k - 1.0) * norm, (1.0 - k / q + k * k) * norm],
            }
        })
        .collect();
    let n = x.len();
    // Six cutoff periods: the slowest pole's start-up transient decays below 1e-6.
    let pad = ((6.0 * fs / cutoff_hz).ceil() as usize).clamp(3 * (order + 1), n - 1);
    let mut y = Vec::with_capacity(n + 2 * pad);
    y.extend((1..=pad).rev().map(|i| 2.0 * x[0] - x[i]));
    y.extend_from_slice(x);
    y.extend((1..=pad).map(|i| 2.0 * x[n - 1] - x[n - 1 - i]));
    for s in &sections {
        s.run(&mut y);
    }
    y.reverse();
    for s in &sections {
        s.run(&mut y);
    }
    y.reverse();
    Ok(y[pad..pad + n].to_vec())
}

/// Central differences `(x_{k+1} − x_{k−1}) / 2Δt`, one-sided at the ends.
pub fn central_difference(x: &[f64], sample_period_s: f64) -> Vec<f64> {
    let n = x.len();
    if n < 2 {
        return vec![0.0; n];
    }
    (0..n)
        .map(|k| {
            if k == 0 {
                (x[1] - x[0]) / sample_period_s
            } else if k == n - 1 {
                (x[n - 1] - x[n - 2]) / sample_period_s
            } else {
                (x[k + 1] - x[k - 1]) / (2.0 * sample_period_s)
            }
        })
        .collect()
}

/// First and second derivatives by five-point central stencils (fourth-order accurate:
/// relative error `(ωΔt)⁴/30` and `(ωΔt)⁴/90`), three-point stencils next to the ends and
/// one-sided at the ends. Meant for signals already low-passed, so that `d/dt (L x)` is
/// (nearly) exact and the same `L` can be applied to the other side of an equation.
pub fn derivatives_5pt(x: &[f64], sample_period_s: f64) -> (Vec<f64>, Vec<f64>) {
    let n = x.len();
    let h = sample_period_s;
    let mut d1 = vec![0.0; n];
    let mut d2 = vec![0.0; n];
    if n < 3 {
        return (central_difference(x, h), d2);
    }
    for k in 0..n {
        if k >= 2 && k + 2 < n {
            d1[k] = (-x[k + 2] + 8.0 * x[k + 1] - 8.0 * x[k - 1] + x[k - 2]) / (12.0 * h);
            d2[k] = (-x[k + 2] + 16.0 * x[k + 1] - 30.0 * x[k] + 16.0 * x[k - 1] - x[k - 2])
                / (12.0 * h * h);
        } else {
            let c = k.clamp(1, n - 2);
            d1[k] = (x[c + 1] - x[c - 1]) / (2.0 * h);
            d2[k] = (x[c + 1] - 2.0 * x[c] + x[c - 1]) / (h * h);
        }
    }
    (d1, d2)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn savitzky_golay_is_exact_on_cubics_including_edges() {
        let dt = 0.01;
        let p = |t: f64| 1.0 - 2.0 * t + 0.5 * t * t + 3.0 * t * t * t;
        let dp = |t: f64| -2.0 + t + 9.0 * t * t;
        let ddp = |t: f64| 1.0 + 18.0 * t;
        let x: Vec<f64> = (0..50).map(|k| p(k as f64 * dt)).collect();
        let s = savitzky_golay(&x, 5, 3, 0, dt).unwrap();
        let v = savitzky_golay(&x, 5, 3, 1, dt).unwrap();
        let a = savitzky_golay(&x, 5, 3, 2, dt).unwrap();
        for k in 0..50 {
            let t = k as f64 * dt;
            assert!((s[k] - p(t)).abs() < 1e-10, "k {k}");
            assert!((v[k] - dp(t)).abs() < 1e-8, "k {k}: {} vs {}", v[k], dp(t));
            assert!(
                (a[k] - ddp(t)).abs() < 1e-5,
                "k {k}: {} vs {}",
                a[k],
                ddp(t)
            );
        }
        assert!(savitzky_golay(&x, 2, 5, 0, dt).is_err());
        assert!(savitzky_golay(&x[..5], 5, 3, 0, dt).is_err());
    }

    #[test]
    fn five_point_derivatives_of_a_sine() {
        let dt = 1e-3;
        let w = std::f64::consts::TAU * 20.0;
        let x: Vec<f64> = (0..1000).map(|k| (w * k as f64 * dt).sin()).collect();
        let (d1, d2) = derivatives_5pt(&x, dt);
        for k in 2..998 {
            let t = k as f64 * dt;
            // (ωΔt)⁴/30 = 8e-6 relative.
            assert!((d1[k] - w * (w * t).cos()).abs() < 2e-5 * w, "k {k}");
            assert!(
                (d2[k] + w * w * (w * t).sin()).abs() < 2e-5 * w * w,
                "k {k}"
            );
        }
    }

    #[test]
    fn butterworth_filtfilt_gain_and_zero_phase() {
        let dt = 1e-3;
        let n = 20_000;
        for order in [2, 4] {
            for (f, expect) in [(2.0, 1.0), (50.0, 0.5), (400.0, 0.0)] {
                let x: Vec<f64> = (0..n)
                    .map(|k| (std::f64::consts::TAU * f * k as f64 * dt).sin())
                    .collect();
                let y = butterworth_filtfilt(&x, 50.0, order, dt).unwrap();
                // Gain and phase from a least-squares fit of sin/cos on the interior.
                let (mut ss, mut sc) = (0.0, 0.0);
                let mid = &y[2000..n - 2000];
                for (i, v) in mid.iter().enumerate() {
                    let w = std::f64::consts::TAU * f * (i + 2000) as f64 * dt;
                    ss += v * w.sin();
                    sc += v * w.cos();
                }
                let gain = 2.0 * ss / mid.len() as f64;
                let quad = 2.0 * sc / mid.len() as f64;
                assert!(
                    (gain - expect).abs() < 0.01,
                    "order {order} f {f}: gain {gain}"
                );
                assert!(quad.abs() < 0.01, "order {order} f {f}: phase leak {quad}");
            }
        }
        // Ends: a ramp passes unchanged (odd reflection keeps the trend).
        let ramp: Vec<f64> = (0..500).map(|k| 0.3 * k as f64).collect();
        let y = butterworth_filtfilt(&ramp, 20.0, 4, dt).unwrap();
        let worst = y
            .iter()
            .zip(&ramp)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(worst < 1e-6 * 150.0, "ramp error {worst}");
        assert!(butterworth_filtfilt(&ramp, 600.0, 4, dt).is_err());
        assert!(butterworth_filtfilt(&ramp, 20.0, 3, dt).is_err());
    }
}
