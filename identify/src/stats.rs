//! Fit quality and uncertainty: fit %, NRMSE, AIC/BIC/FPE, parameter covariance and
//! intervals with identifiability, residual whiteness and input–residual independence tests,
//! and the model-error model.
//!
//! Sources: Ljung, *System Identification: Theory for the User*, 2nd ed. (1999) — fit and
//! FPE (§16.4), residual analysis (§16.6), the model-error model (Ljung 2000, "Model error
//! modeling and control design", SYSID); Box & Pierce (1970) / Ljung & Box (1978) for the
//! portmanteau statistic; Seber & Wild, *Nonlinear Regression* (1989), §2.3 and §5.1, for the
//! asymptotic covariance `σ² (JᵀJ)⁻¹` at a least-squares optimum.

use rustfft::num_complex::Complex64;
use serde::{Deserialize, Serialize};

use crate::dist::{chi2_cdf, chi2_quantile, normal_quantile, student_t_quantile};
use crate::error::{check_finite, check_same_len, IdentifyError, Result};
use crate::linalg::{at_b, cholesky_solve, svd, Matrix};

fn mean(x: &[f64]) -> f64 {
    x.iter().sum::<f64>() / x.len() as f64
}

/// Normalized root-mean-square error `‖y − ŷ‖ / ‖y − mean(y)‖` (MATLAB `goodnessOfFit`,
/// "NRMSE"); 0 is perfect, 1 is no better than the mean.
pub fn nrmse(y: &[f64], y_hat: &[f64]) -> Result<f64> {
    check_same_len("y", y, "y_hat", y_hat)?;
    if y.len() < 2 {
        return Err(IdentifyError::TooShort {
            name: "y",
            len: y.len(),
            min: 2,
        });
    }
    check_finite("y", y)?;
    check_finite("y_hat", y_hat)?;
    let m = mean(y);
    let num: f64 = y
        .iter()
        .zip(y_hat)
        .map(|(a, b)| (a - b).powi(2))
        .sum::<f64>()
        .sqrt();
    let den: f64 = y.iter().map(|a| (a - m).powi(2)).sum::<f64>().sqrt();
    Ok(if den > 0.0 {
        num / den
    } else if num == 0.0 {
        0.0
    } else {
        f64::INFINITY
    })
}

/// Fit in percent, MATLAB `compare`: `100 (1 − ‖y − ŷ‖ / ‖y − mean(y)‖)`. 100 is perfect,
/// 0 is the mean, negative is worse than the mean.
pub fn fit_percent(y: &[f64], y_hat: &[f64]) -> Result<f64> {
    Ok(100.0 * (1.0 - nrmse(y, y_hat)?))
}

/// Information criteria of a Gaussian least-squares fit with `n` residuals and `k` free
/// parameters, `V = RSS / n`:
/// `AIC = n ln V + 2k`, `BIC = n ln V + k ln n`, `FPE = V (n + k) / (n − k)` (Ljung §16.4).
/// AIC and BIC drop the constant `n (ln 2π + 1)` common to all models of the same data, so
/// only differences between models fitted to the same residual count mean anything.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct InformationCriteria {
    /// Residual count.
    pub n: usize,
    /// Free parameters counted.
    pub k: usize,
    /// Residual sum of squares.
    pub rss: f64,
    /// Akaike's information criterion.
    pub aic: f64,
    /// Bayesian (Schwarz) information criterion.
    pub bic: f64,
    /// Akaike's final prediction error (in residual units²; infinite for `k ≥ n`).
    pub fpe: f64,
}

/// [`InformationCriteria`] of residuals `e` with `k` free parameters.
pub fn information_criteria(e: &[f64], k: usize) -> Result<InformationCriteria> {
    if e.is_empty() {
        return Err(IdentifyError::TooShort {
            name: "residuals",
            len: 0,
            min: 1,
        });
    }
    check_finite("residuals", e)?;
    let n = e.len();
    let rss: f64 = e.iter().map(|v| v * v).sum();
    let v = rss / n as f64;
    let (nf, kf) = (n as f64, k as f64);
    Ok(InformationCriteria {
        n,
        k,
        rss,
        aic: nf * v.ln() + 2.0 * kf,
        bic: nf * v.ln() + kf * nf.ln(),
        fpe: if k < n {
            v * (nf + kf) / (nf - kf)
        } else {
            f64::INFINITY
        },
    })
}

/// Settings of [`parameter_uncertainty`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CovarianceConfig {
    /// Confidence level of the intervals. Default 0.95.
    pub level: f64,
    /// Singular values of the column-scaled Jacobian below `rcond · s_max` count as zero.
    /// Default 1e-8 (about √ε: below it a finite-difference Jacobian's own error dominates).
    pub rcond: f64,
    /// A parameter is non-identifiable when the squared norm of its row in the null-space
    /// basis exceeds this (0 = fully determined, 1 = fully free). Default 0.01.
    pub null_share: f64,
}

impl Default for CovarianceConfig {
    fn default() -> Self {
        Self {
            level: 0.95,
            rcond: 1e-8,
            null_share: 0.01,
        }
    }
}

/// Parameter covariance and intervals at a least-squares optimum.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ParameterUncertainty {
    /// Residual variance estimate `σ² = RSS / (n − rank)`.
    pub sigma2: f64,
    /// Degrees of freedom `n − rank` of the t intervals.
    pub dof: usize,
    /// Numerical rank of the Jacobian.
    pub rank: usize,
    /// Singular values of the column-scaled Jacobian `J D⁻¹` (descending).
    pub scaled_singular_values: Vec<f64>,
    /// `s_max / s_min` of the scaled Jacobian (infinite when rank-deficient).
    pub condition_number: f64,
    /// Covariance `σ² (JᵀJ)⁺` (pseudo-inverse over the identifiable subspace).
    pub covariance: Matrix,
    /// Standard errors; `None` for non-identifiable parameters.
    pub std_err: Vec<Option<f64>>,
    /// `std_err / |p|`; `None` for non-identifiable parameters. Above about 0.5 the
    /// interval includes zero: the data determine the parameter's size only poorly (a
    /// parameter whose true value is zero also shows this).
    pub relative_std_err: Vec<Option<f64>>,
    /// Two-sided Student-t intervals at `level`; `None` for non-identifiable parameters.
    pub intervals: Vec<Option<(f64, f64)>>,
    /// Whether the data determine each parameter.
    pub identifiable: Vec<bool>,
    /// The interval level used.
    pub level: f64,
}

/// Covariance `σ² (JᵀJ)⁻¹` and Student-t intervals of the parameters `params` at a
/// least-squares optimum with residuals `r` and Jacobian `jac` (`∂r/∂p`).
///
/// Rank deficiency is decided on the SVD of the column-scaled Jacobian (unit-free), not by
/// inverting blindly: parameters with a share of the null space are reported as
/// non-identifiable (no interval), and the rest get the pseudo-inverse covariance. A column
/// of zeros (a parameter the residuals do not depend on) is non-identifiable.
pub fn parameter_uncertainty(
    params: &[f64],
    jac: &Matrix,
    r: &[f64],
    cfg: &CovarianceConfig,
) -> Result<ParameterUncertainty> {
    let k = params.len();
    let n = r.len();
    if jac.len() != n {
        return Err(IdentifyError::Shape {
            what: "Jacobian rows",
            expected: n,
            got: jac.len(),
        });
    }
    if let Some(row) = jac.iter().find(|row| row.len() != k) {
        return Err(IdentifyError::Shape {
            what: "Jacobian columns",
            expected: k,
            got: row.len(),
        });
    }
    if n <= k {
        return Err(IdentifyError::Underdetermined {
            what: "parameter covariance",
            rows: n,
            cols: k,
        });
    }
    if !(cfg.level > 0.0 && cfg.level < 1.0) {
        return Err(IdentifyError::InvalidSetting {
            name: "level",
            value: cfg.level,
            reason: "must be in (0, 1)",
        });
    }
    check_finite("residuals", r)?;
    for (i, row) in jac.iter().enumerate() {
        if let Some(j) = row.iter().position(|v| !v.is_finite()) {
            return Err(IdentifyError::NonFinite {
                name: "jacobian",
                index: i * k + j,
                value: row[j],
            });
        }
    }
    let d: Vec<f64> = (0..k)
        .map(|j| jac.iter().map(|row| row[j] * row[j]).sum::<f64>().sqrt())
        .collect();
    let scaled: Matrix = jac
        .iter()
        .map(|row| {
            row.iter()
                .zip(&d)
                .map(|(v, dj)| if *dj > 0.0 { v / dj } else { 0.0 })
                .collect()
        })
        .collect();
    let s = svd(&scaled);
    let smax = s.s.first().copied().unwrap_or(0.0);
    let rank = s.s.iter().filter(|&&v| v > cfg.rcond * smax).count();
    let mut identifiable: Vec<bool> = (0..k)
        .map(|j| {
            let share: f64 = (rank..k).map(|i| s.v[j][i] * s.v[j][i]).sum();
            d[j] > 0.0 && share <= cfg.null_share
        })
        .collect();
    if smax == 0.0 {
        identifiable.iter_mut().for_each(|v| *v = false);
    }
    let rss: f64 = r.iter().map(|v| v * v).sum();
    let dof = n - rank;
    let sigma2 = rss / dof as f64;
    // Cov = σ² D⁻¹ V_r S_r⁻² V_rᵀ D⁻¹.
    let mut covariance = vec![vec![0.0; k]; k];
    for a in 0..k {
        for b in 0..k {
            if d[a] == 0.0 || d[b] == 0.0 {
                continue;
            }
            let c: f64 = (0..rank)
                .map(|i| s.v[a][i] * s.v[b][i] / (s.s[i] * s.s[i]))
                .sum();
            covariance[a][b] = sigma2 * c / (d[a] * d[b]);
        }
    }
    let tq = student_t_quantile(0.5 + 0.5 * cfg.level, dof as f64);
    let std_err: Vec<Option<f64>> = (0..k)
        .map(|j| identifiable[j].then(|| covariance[j][j].sqrt()))
        .collect();
    let relative_std_err = (0..k)
        .map(|j| std_err[j].map(|se| se / params[j].abs()))
        .collect();
    let intervals = (0..k)
        .map(|j| std_err[j].map(|se| (params[j] - tq * se, params[j] + tq * se)))
        .collect();
    let smin = s.s.last().copied().unwrap_or(0.0);
    Ok(ParameterUncertainty {
        sigma2,
        dof,
        rank,
        condition_number: if rank == k && smin > 0.0 {
            smax / smin
        } else {
            f64::INFINITY
        },
        scaled_singular_values: s.s,
        covariance,
        std_err,
        relative_std_err,
        intervals,
        identifiable,
        level: cfg.level,
    })
}

/// Ordinary least squares `min ‖X β − y‖` with the full uncertainty report; `X` row-major.
pub fn linear_least_squares(
    x: &Matrix,
    y: &[f64],
    cfg: &CovarianceConfig,
) -> Result<(Vec<f64>, ParameterUncertainty)> {
    if x.len() != y.len() {
        return Err(IdentifyError::Shape {
            what: "regressor rows",
            expected: y.len(),
            got: x.len(),
        });
    }
    let k = x.first().map_or(0, |r| r.len());
    if y.len() <= k {
        return Err(IdentifyError::Underdetermined {
            what: "linear least squares",
            rows: y.len(),
            cols: k,
        });
    }
    check_finite("y", y)?;
    // Solve by SVD of the column-scaled regressor (rank-revealing, no normal equations).
    let d: Vec<f64> = (0..k)
        .map(|j| x.iter().map(|row| row[j] * row[j]).sum::<f64>().sqrt())
        .collect();
    let scaled: Matrix = x
        .iter()
        .map(|row| {
            row.iter()
                .zip(&d)
                .map(|(v, dj)| if *dj > 0.0 { v / dj } else { 0.0 })
                .collect()
        })
        .collect();
    let s = svd(&scaled);
    let smax = s.s.first().copied().unwrap_or(0.0);
    let mut beta = vec![0.0; k];
    for i in 0..k {
        if s.s[i] <= cfg.rcond * smax || s.s[i] == 0.0 {
            continue;
        }
        let uty: f64 = (0..y.len()).map(|row| s.u[row][i] * y[row]).sum();
        for j in 0..k {
            beta[j] += s.v[j][i] * uty / s.s[i];
        }
    }
    for j in 0..k {
        if d[j] > 0.0 {
            beta[j] /= d[j];
        }
    }
    let r: Vec<f64> = x
        .iter()
        .zip(y)
        .map(|(row, yi)| row.iter().zip(&beta).map(|(a, b)| a * b).sum::<f64>() - yi)
        .collect();
    let unc = parameter_uncertainty(&beta, x, &r, cfg)?;
    Ok((beta, unc))
}

/// A correlation test over a range of lags.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CorrelationTest {
    /// Lags in samples.
    pub lags: Vec<i64>,
    /// Normalized correlation at each lag.
    pub values: Vec<f64>,
    /// Half-width of the 99 % band at each lag.
    pub bound_99: Vec<f64>,
    /// Lags whose value lies outside the band.
    pub outside: Vec<i64>,
    /// Portmanteau statistic over the lags (χ² under the null hypothesis).
    pub statistic: f64,
    /// Its degrees of freedom.
    pub dof: usize,
    /// `P(χ²_dof ≥ statistic)`.
    pub p_value: f64,
    /// `p_value ≥ 0.01`: consistent with the null hypothesis at the 99 % level.
    pub passes: bool,
}

fn check_lag(name: &'static str, n: usize, max_lag: usize) -> Result<()> {
    if max_lag == 0 || max_lag * 4 > n {
        return Err(IdentifyError::InvalidSetting {
            name,
            value: max_lag as f64,
            reason: "max_lag must be between 1 and a quarter of the record",
        });
    }
    Ok(())
}

/// Sample autocorrelation `r(τ) = Σ x_t x_{t+τ} / Σ x_t²` of the mean-removed signal.
fn autocorr(x: &[f64], max_lag: usize) -> Vec<f64> {
    let m = mean(x);
    let c: Vec<f64> = x.iter().map(|v| v - m).collect();
    let c0: f64 = c.iter().map(|v| v * v).sum();
    (0..=max_lag)
        .map(|tau| {
            let s: f64 = c[..c.len() - tau]
                .iter()
                .zip(&c[tau..])
                .map(|(a, b)| a * b)
                .sum();
            if c0 > 0.0 {
                s / c0
            } else {
                0.0
            }
        })
        .collect()
}

/// Whiteness test of residuals `e` (Ljung §16.6): autocorrelation at lags `1..=max_lag`,
/// 99 % band `±z₀.₉₉₅/√N` per lag, and the Ljung–Box statistic
/// `Q = N(N+2) Σ r(τ)²/(N−τ) ~ χ²(max_lag)`.
pub fn autocorrelation_test(e: &[f64], max_lag: usize) -> Result<CorrelationTest> {
    check_finite("residuals", e)?;
    check_lag("max_lag", e.len(), max_lag)?;
    let n = e.len() as f64;
    let r = autocorr(e, max_lag);
    let z = normal_quantile(0.995);
    let bound = z / n.sqrt();
    let lags: Vec<i64> = (1..=max_lag as i64).collect();
    let values: Vec<f64> = r[1..].to_vec();
    let outside = lags
        .iter()
        .zip(&values)
        .filter(|(_, v)| v.abs() > bound)
        .map(|(l, _)| *l)
        .collect();
    let q: f64 = n
        * (n + 2.0)
        * values
            .iter()
            .enumerate()
            .map(|(i, v)| v * v / (n - (i + 1) as f64))
            .sum::<f64>();
    let p_value = 1.0 - chi2_cdf(q, max_lag as f64);
    Ok(CorrelationTest {
        lags,
        bound_99: vec![bound; max_lag],
        values,
        outside,
        statistic: q,
        dof: max_lag,
        p_value,
        passes: p_value >= 0.01,
    })
}

/// Input–residual cross-correlation `r_ue(τ) = Σ u_t e_{t+τ} / √(Σu² Σe²)` (mean-removed).
///
/// Positive lags (`e` after `u`) that stand out mean the model misses a response to the
/// input; negative lags mean feedback from the output to the input, not model error.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CrossCorrelationTest {
    /// Lags `0..=max_lag`: model error.
    pub positive: CorrelationTest,
    /// Lags `−max_lag..=−1`: feedback.
    pub negative: CorrelationTest,
}

/// Input–residual independence test (Ljung §16.6): the 99 % band per lag is
/// `z₀.₉₉₅ √P / √N` with `P = Σ_k r_u(k) r_e(k)` (which accounts for coloured residuals),
/// and the statistic over a lag window is `N r̂ᵀ R_u⁻¹ r̂ ~ χ²(lags)` with `R_u` the
/// input's autocorrelation Toeplitz matrix (exact for white residuals).
pub fn cross_correlation_test(
    u: &[f64],
    e: &[f64],
    max_lag: usize,
) -> Result<CrossCorrelationTest> {
    check_same_len("u", u, "residuals", e)?;
    check_finite("u", u)?;
    check_finite("residuals", e)?;
    check_lag("max_lag", e.len(), max_lag)?;
    let n = e.len();
    let nf = n as f64;
    let mu = mean(u);
    let me = mean(e);
    let uc: Vec<f64> = u.iter().map(|v| v - mu).collect();
    let ec: Vec<f64> = e.iter().map(|v| v - me).collect();
    let norm =
        (uc.iter().map(|v| v * v).sum::<f64>() * ec.iter().map(|v| v * v).sum::<f64>()).sqrt();
    let cc = |tau: i64| -> f64 {
        if norm == 0.0 {
            return 0.0;
        }
        let s: f64 = if tau >= 0 {
            let t = tau as usize;
            uc[..n - t].iter().zip(&ec[t..]).map(|(a, b)| a * b).sum()
        } else {
            let t = (-tau) as usize;
            uc[t..].iter().zip(&ec[..n - t]).map(|(a, b)| a * b).sum()
        };
        s / norm
    };
    let ru = autocorr(u, max_lag);
    let re = autocorr(e, max_lag);
    let p: f64 = ru[0] * re[0] + 2.0 * (1..=max_lag).map(|k| ru[k] * re[k]).sum::<f64>();
    let bound = normal_quantile(0.995) * p.max(0.0).sqrt() / nf.sqrt();
    // Toeplitz of the input autocorrelation for the χ² statistic.
    let toeplitz = |m: usize| -> Matrix {
        (0..m)
            .map(|i| (0..m).map(|j| ru[i.abs_diff(j).min(max_lag)]).collect())
            .collect()
    };
    let make = |lags: Vec<i64>| -> CorrelationTest {
        let values: Vec<f64> = lags.iter().map(|&l| cc(l)).collect();
        let outside = lags
            .iter()
            .zip(&values)
            .filter(|(_, v)| v.abs() > bound)
            .map(|(l, _)| *l)
            .collect();
        let m = lags.len();
        let stat = cholesky_solve(&toeplitz(m), &values)
            .map(|x| nf * x.iter().zip(&values).map(|(a, b)| a * b).sum::<f64>())
            .unwrap_or(f64::INFINITY);
        let p_value = 1.0 - chi2_cdf(stat, m as f64);
        CorrelationTest {
            bound_99: vec![bound; m],
            lags,
            values,
            outside,
            statistic: stat,
            dof: m,
            p_value,
            passes: p_value >= 0.01,
        }
    };
    Ok(CrossCorrelationTest {
        positive: make((0..=max_lag as i64).collect()),
        negative: make((1..=max_lag as i64).rev().map(|l| -l).collect()),
    })
}

/// The model-error model (Ljung 2000): an FIR model from the input to the residuals, whose
/// frequency response shows where and by how much the nominal model is wrong.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelErrorModel {
    /// FIR coefficients `b_0..b_{order-1}` (residual units per input unit).
    pub coefficients: Vec<f64>,
    /// Frequencies of the response in Hz.
    pub freq_hz: Vec<f64>,
    /// `|B(e^{jω})|` per frequency.
    pub magnitude: Vec<f64>,
    /// Radius of the 99 % confidence region of `B(e^{jω})` (the larger axis of its
    /// ellipse, `√(χ²₂(0.99) λ_max)`).
    pub bound_99: Vec<f64>,
    /// Whether 0 lies outside the 99 % confidence ellipse: the model is wrong there.
    pub significant: Vec<bool>,
}

/// Fits the model-error model of `order` taps from input `u` to residuals `e` and evaluates
/// it at `n_freq` frequencies from 0 to Nyquist.
pub fn model_error_model(
    u: &[f64],
    e: &[f64],
    order: usize,
    fs_hz: f64,
    n_freq: usize,
) -> Result<ModelErrorModel> {
    check_same_len("u", u, "residuals", e)?;
    check_finite("u", u)?;
    check_finite("residuals", e)?;
    if order == 0 || order * 10 > u.len() {
        return Err(IdentifyError::InvalidSetting {
            name: "order",
            value: order as f64,
            reason: "must be between 1 and a tenth of the record",
        });
    }
    if !(fs_hz > 0.0 && fs_hz.is_finite()) || n_freq < 2 {
        return Err(IdentifyError::InvalidSetting {
            name: "fs_hz",
            value: fs_hz,
            reason: "sampling rate must be positive and at least 2 frequencies asked",
        });
    }
    let rows: Matrix = (order - 1..u.len())
        .map(|t| (0..order).map(|k| u[t - k]).collect())
        .collect();
    let y: Vec<f64> = e[order - 1..].to_vec();
    let (b, unc) = linear_least_squares(&rows, &y, &CovarianceConfig::default())?;
    let chi = chi2_quantile(0.99, 2.0);
    let chi1 = chi2_quantile(0.99, 1.0);
    let mut freq_hz = Vec::with_capacity(n_freq);
    let mut magnitude = Vec::with_capacity(n_freq);
    let mut bound_99 = Vec::with_capacity(n_freq);
    let mut significant = Vec::with_capacity(n_freq);
    for i in 0..n_freq {
        let f = 0.5 * fs_hz * i as f64 / (n_freq - 1) as f64;
        let w = std::f64::consts::TAU * f / fs_hz;
        // B = Σ b_k e^{−jωk}: real part c·b, imaginary part −s·b.
        let c: Vec<f64> = (0..order).map(|k| (w * k as f64).cos()).collect();
        let s: Vec<f64> = (0..order).map(|k| -(w * k as f64).sin()).collect();
        let h = Complex64::new(
            c.iter().zip(&b).map(|(a, x)| a * x).sum(),
            s.iter().zip(&b).map(|(a, x)| a * x).sum(),
        );
        let quad = |a: &[f64], bb: &[f64]| -> f64 {
            let ca = at_b(&unc.covariance, a);
            ca.iter().zip(bb).map(|(x, y)| x * y).sum()
        };
        let (vrr, vii, vri) = (quad(&c, &c), quad(&s, &s), quad(&c, &s));
        let cov2 = vec![vec![vrr, vri], vec![vri, vii]];
        // λ_max of the 2×2 covariance.
        let tr = vrr + vii;
        let det = vrr * vii - vri * vri;
        let lmax = 0.5 * tr + (0.25 * tr * tr - det).max(0.0).sqrt();
        // At DC and Nyquist B is real: the ellipse degenerates to an interval (χ²₁).
        let sig = if vii <= 1e-12 * vrr {
            h.re * h.re / vrr > chi1
        } else {
            cholesky_solve(&cov2, &[h.re, h.im])
                .map(|x| x[0] * h.re + x[1] * h.im > chi)
                .unwrap_or(false)
        };
        freq_hz.push(f);
        magnitude.push(h.norm());
        bound_99.push((chi * lmax).sqrt());
        significant.push(sig);
    }
    Ok(ModelErrorModel {
        coefficients: b,
        freq_hz,
        magnitude,
        bound_99,
        significant,
    })
}
