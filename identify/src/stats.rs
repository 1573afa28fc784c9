//! Fit quality and uncertainty: fit %, NRMSE, AIC/BIC/FPE, parameter covariance and
//! intervals with identifiability, residual whiteness and input–residual independence tests,
//! and the model-error model.
//!
//! Sources: Ljung, *System Identification: Theory for the User*, 2nd ed. (1999) — fit and
//! FPE (§16.4), residual analysis (§16.6), the model-error model (Ljung 2000, "Model error
//! modeling and control design", SYSID); Box & Pierce (1970) / Ljung & Box (1978) for the
//! portmanteau statistic; Seber & Wild, *Nonlinear Regression* (1989), §2.3 and §5.1, for the
//! asymptotic covariance `σ² (JᵀJ)⁻¹` at a least-squares optimum; Newey & West (1987,
//! *Econometrica* 55, 703–708) and Andrews (1991, *Econometrica* 59, 817–858) for the
//! heteroskedasticity- and autocorrelation-consistent (HAC) sandwich covariance with the
//! Bartlett kernel and the AR(1) plug-in bandwidth.

use rustfft::num_complex::Complex64;
use serde::{Deserialize, Serialize};

use crate::dist::{chi2_cdf, chi2_quantile, normal_quantile, student_t_quantile};
use crate::error::{check_finite, check_same_len, IdentifyError, Result};
use crate::linalg::{at_b, cholesky_solve, svd, svd_sv, Matrix};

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
    /// The covariance estimator. Default [`CovarianceKind::Iid`] (the classical
    /// `σ² (JᵀJ)⁻¹`); [`crate::fit::fit_campaign`] uses [`CovarianceKind::Hac`].
    #[serde(default)]
    pub kind: CovarianceKind,
    /// How the residual vector splits into time series, in order (their lengths must add up
    /// to the residual count). Empty: one series. Only [`CovarianceKind::Hac`] uses it: no
    /// autocovariance is taken across a series boundary.
    #[serde(default)]
    pub blocks: Vec<ResidualBlock>,
}

impl Default for CovarianceConfig {
    fn default() -> Self {
        Self {
            level: 0.95,
            rcond: 1e-8,
            null_share: 0.01,
            kind: CovarianceKind::Iid,
            blocks: Vec::new(),
        }
    }
}

impl CovarianceConfig {
    /// The HAC estimator with the Andrews AR(1) plug-in bandwidth on the residual series
    /// `blocks`, other settings at their defaults.
    pub fn hac(blocks: Vec<ResidualBlock>) -> Self {
        Self {
            kind: CovarianceKind::Hac {
                bandwidth: Bandwidth::Andrews,
            },
            blocks,
            ..Self::default()
        }
    }
}

/// One time series of consecutive residuals (one signal of one run).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct ResidualBlock {
    /// Number of residuals.
    pub len: usize,
    /// Series observed at the same instants (several signals of one run) share a group:
    /// their scores are added sample by sample, so the HAC estimate keeps their
    /// cross-covariances at every lag. Blocks of one group are aligned at their last sample
    /// (a signal that skips more samples at the start of the run is shorter).
    pub group: usize,
}

/// Which covariance [`parameter_uncertainty`] reports.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub enum CovarianceKind {
    /// `σ² (JᵀJ)⁻¹`, `σ² = RSS/(n − rank)`: exact for independent, equal-variance
    /// residuals (Seber & Wild §2.3). Far too narrow when the residuals are correlated in
    /// time.
    #[default]
    Iid,
    /// Heteroskedasticity- and autocorrelation-consistent sandwich
    /// `(JᵀJ)⁻¹ Ω (JᵀJ)⁻¹`, `Ω = Σ_series Σ_{|l|<S} k(l/S) Γ_l`, `Γ_l = Σ_t g_t g_{t−l}ᵀ`,
    /// scores `g_t = J_tᵀ r_t`, Bartlett kernel `k(x) = 1 − |x|` (Newey & West 1987,
    /// Andrews 1991).
    Hac {
        /// Bartlett bandwidth per series.
        bandwidth: Bandwidth,
    },
}

/// Bandwidth `S` of the Bartlett kernel (lags `l < S` get the weight `1 − l/S`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Bandwidth {
    /// Andrews' (1991, §6) AR(1) plug-in, per series: each score component is fitted an
    /// AR(1) `ρ_a, σ_a²`, `α = Σ 4ρ_a²σ_a⁴/((1−ρ_a)⁶(1+ρ_a)²) / Σ σ_a⁴/(1−ρ_a)⁴` and
    /// `S = 1.1447 (α T)^{1/3}`, capped at a third of the series (`|ρ_a| ≤ 0.995`).
    Andrews,
    /// The same `S` for every series (`S ≤ 1`: no lags, the heteroskedasticity-consistent
    /// White estimator).
    Fixed(f64),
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
    /// Covariance over the identifiable subspace: `σ² (JᵀJ)⁺` ([`CovarianceKind::Iid`]) or
    /// `(JᵀJ)⁺ Ω (JᵀJ)⁺` ([`CovarianceKind::Hac`]).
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
    /// The estimator used.
    #[serde(default)]
    pub kind: CovarianceKind,
    /// HAC: the Bartlett bandwidth used per residual group (in group order of first
    /// appearance); empty for [`CovarianceKind::Iid`].
    #[serde(default)]
    pub bandwidths: Vec<f64>,
}

/// Andrews' AR(1) plug-in bandwidth of the Bartlett kernel for the score series `g`
/// (`T × k`), capped at `T/3`.
fn andrews_bandwidth(g: &[Vec<f64>]) -> f64 {
    let t = g.len();
    if t < 3 {
        return 1.0;
    }
    let k = g[0].len();
    let (mut num, mut den) = (0.0, 0.0);
    for a in 0..k {
        let (mut sxy, mut sxx) = (0.0, 0.0);
        for w in g.windows(2) {
            sxy += w[1][a] * w[0][a];
            sxx += w[0][a] * w[0][a];
        }
        if sxx <= 0.0 {
            continue;
        }
        let rho = (sxy / sxx).clamp(-0.995, 0.995);
        let s2 = g
            .windows(2)
            .map(|w| (w[1][a] - rho * w[0][a]).powi(2))
            .sum::<f64>()
            / (t - 1) as f64;
        num += 4.0 * rho * rho * s2 * s2 / ((1.0 - rho).powi(6) * (1.0 + rho).powi(2));
        den += s2 * s2 / (1.0 - rho).powi(4);
    }
    if den <= 0.0 {
        return 1.0;
    }
    let s = 1.1447 * (num / den * t as f64).cbrt();
    s.clamp(1.0, (t as f64 / 3.0).max(1.0))
}

/// The scores `g_t = (J D⁻¹)_tᵀ r_t` grouped into time series: blocks of one group are
/// added sample by sample, aligned at their last sample. Returns the series in group order
/// of first appearance.
/// The block lengths must add up to `r.len()` (checked by [`parameter_uncertainty`]).
fn score_series(scaled: &Matrix, r: &[f64], blocks: &[ResidualBlock]) -> Vec<Vec<Vec<f64>>> {
    let n = r.len();
    let k = scaled.first().map_or(0, |row| row.len());
    let one = [ResidualBlock { len: n, group: 0 }];
    let blocks = if blocks.is_empty() { &one[..] } else { blocks };
    let mut groups: Vec<(usize, usize)> = Vec::new();
    for b in blocks {
        match groups.iter_mut().find(|g| g.0 == b.group) {
            Some(g) => g.1 = g.1.max(b.len),
            None => groups.push((b.group, b.len)),
        }
    }
    let mut series: Vec<Vec<Vec<f64>>> = groups.iter().map(|g| vec![vec![0.0; k]; g.1]).collect();
    let mut at = 0;
    for b in blocks {
        let gi = groups.iter().position(|g| g.0 == b.group).unwrap_or(0);
        let offset = series[gi].len() - b.len;
        for (t, acc) in series[gi][offset..].iter_mut().enumerate() {
            let (row, rt) = (&scaled[at + t], r[at + t]);
            for (x, j) in acc.iter_mut().zip(row) {
                *x += j * rt;
            }
        }
        at += b.len;
    }
    series
}

/// The bandwidth `S` of a score series and the largest lag with a positive Bartlett weight.
fn bandwidth_and_lags(g: &[Vec<f64>], bandwidth: Bandwidth) -> (f64, usize) {
    let s = match bandwidth {
        Bandwidth::Andrews => andrews_bandwidth(g),
        Bandwidth::Fixed(s) => s.max(1.0),
    };
    let max_lag = (s.ceil() as usize)
        .saturating_sub(1)
        .min(g.len().saturating_sub(1));
    (s, max_lag)
}

/// The length of the score vectors of `series` (0 when every series is empty).
fn score_dim(series: &[Vec<Vec<f64>>]) -> usize {
    series
        .iter()
        .find_map(|s| s.first().map(|r| r.len()))
        .unwrap_or(0)
}

/// `Ω = Σ_series Σ_{|l|<S} (1 − |l|/S) Γ_l` of the score series, with the bandwidths used.
///
/// Computed as `Σ_i g_i h_iᵀ` with `h_i = Σ_{|d|≤L} (1 − |d|/S) g_{i+d}` (the same double
/// sum, ordered by sample): `h` comes from prefix sums of `g_j` and `j g_j`, so the cost is
/// `O(t k²)` whatever the bandwidth, not `O(S t k²)` as lag by lag.
fn long_run_scores(series: &[Vec<Vec<f64>>], bandwidth: Bandwidth) -> (Matrix, Vec<f64>) {
    let k = score_dim(series);
    let mut omega = vec![vec![0.0; k]; k];
    let mut used = Vec::with_capacity(series.len());
    for g in series {
        let (s, max_lag) = bandwidth_and_lags(g, bandwidth);
        used.push(s);
        let t = g.len();
        if t == 0 {
            continue;
        }
        // p0[i] = Σ_{j<i} g_j, p1[i] = Σ_{j<i} j g_j (flat, k per entry).
        let mut p0 = vec![0.0; (t + 1) * k];
        let mut p1 = vec![0.0; (t + 1) * k];
        for (j, row) in g.iter().enumerate() {
            for q in 0..k {
                p0[(j + 1) * k + q] = p0[j * k + q] + row[q];
                p1[(j + 1) * k + q] = p1[j * k + q] + j as f64 * row[q];
            }
        }
        let mut h = vec![0.0; k];
        for (i, gi) in g.iter().enumerate() {
            let (lo, hi) = (i - i.min(max_lag), (i + max_lag).min(t - 1));
            let fi = i as f64;
            for (q, hq) in h.iter_mut().enumerate() {
                let sum = p0[(hi + 1) * k + q] - p0[lo * k + q];
                // Σ_{j=i..hi} (j − i) g_j and Σ_{j=lo..i} (i − j) g_j.
                let right = (p1[(hi + 1) * k + q] - p1[i * k + q])
                    - fi * (p0[(hi + 1) * k + q] - p0[i * k + q]);
                let left = fi * (p0[(i + 1) * k + q] - p0[lo * k + q])
                    - (p1[(i + 1) * k + q] - p1[lo * k + q]);
                *hq = sum - (right + left) / s;
            }
            for (p, row) in omega.iter_mut().enumerate() {
                let ap = gi[p];
                if ap == 0.0 {
                    continue;
                }
                for (v, hq) in row.iter_mut().zip(&h) {
                    *v += ap * hq;
                }
            }
        }
    }
    // Symmetric in exact arithmetic; make it so in floating point.
    for p in 0..k {
        for q in p + 1..k {
            let m = 0.5 * (omega[p][q] + omega[q][p]);
            omega[p][q] = m;
            omega[q][p] = m;
        }
    }
    (omega, used)
}

/// Covariance and Student-t intervals of the parameters `params` at a least-squares
/// optimum with residuals `r` and Jacobian `jac` (`∂r/∂p`): `σ² (JᵀJ)⁻¹` or the HAC
/// sandwich, as `cfg.kind` says.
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
    if let CovarianceKind::Hac {
        bandwidth: Bandwidth::Fixed(s),
    } = cfg.kind
    {
        if !(s.is_finite() && s >= 0.0) {
            return Err(IdentifyError::InvalidSetting {
                name: "bandwidth",
                value: s,
                reason: "a fixed HAC bandwidth must be finite and non-negative",
            });
        }
    }
    if !cfg.blocks.is_empty() {
        let total: usize = cfg.blocks.iter().map(|b| b.len).sum();
        if total != n {
            return Err(IdentifyError::Shape {
                what: "residual block lengths (sum)",
                expected: n,
                got: total,
            });
        }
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
    // Rank, null-space shares and (JᵀJ)⁺ take the singular values and V only.
    let (sv, vr) = svd_sv(&scaled);
    let smax = sv.first().copied().unwrap_or(0.0);
    let rank = sv.iter().filter(|&&v| v > cfg.rcond * smax).count();
    let mut identifiable: Vec<bool> = (0..k)
        .map(|j| {
            let share: f64 = (rank..k).map(|i| vr[j][i] * vr[j][i]).sum();
            d[j] > 0.0 && share <= cfg.null_share
        })
        .collect();
    if smax == 0.0 {
        identifiable.iter_mut().for_each(|v| *v = false);
    }
    let rss: f64 = r.iter().map(|v| v * v).sum();
    let dof = n - rank;
    let sigma2 = rss / dof as f64;
    // (JᵀJ)⁺ in scaled coordinates: V_r S_r⁻² V_rᵀ.
    let ainv: Matrix = (0..k)
        .map(|a| {
            (0..k)
                .map(|b| {
                    (0..rank)
                        .map(|i| vr[a][i] * vr[b][i] / (sv[i] * sv[i]))
                        .sum()
                })
                .collect()
        })
        .collect();
    // The middle of the sandwich (scaled coordinates) and the bandwidths used.
    let (scaled_cov, bandwidths): (Matrix, Vec<f64>) = match cfg.kind {
        CovarianceKind::Iid => (
            ainv.iter()
                .map(|row| row.iter().map(|v| sigma2 * v).collect())
                .collect(),
            Vec::new(),
        ),
        CovarianceKind::Hac { bandwidth } => {
            let series = score_series(&scaled, r, &cfg.blocks);
            let (omega, used) = long_run_scores(&series, bandwidth);
            // Small-sample correction n/(n − rank), as the iid σ² has.
            let c = n as f64 / dof as f64;
            let mut m = vec![vec![0.0; k]; k];
            for a in 0..k {
                for b in 0..k {
                    let mut v = 0.0;
                    for p in 0..k {
                        if ainv[a][p] == 0.0 {
                            continue;
                        }
                        for q in 0..k {
                            v += ainv[a][p] * omega[p][q] * ainv[q][b];
                        }
                    }
                    m[a][b] = c * v;
                }
            }
            (m, used)
        }
    };
    // Back to the parameters' units: Cov = D⁻¹ C D⁻¹.
    let mut covariance = vec![vec![0.0; k]; k];
    for a in 0..k {
        for b in 0..k {
            if d[a] == 0.0 || d[b] == 0.0 {
                continue;
            }
            covariance[a][b] = scaled_cov[a][b] / (d[a] * d[b]);
        }
    }
    let tq = student_t_quantile(0.5 + 0.5 * cfg.level, dof as f64);
    let std_err: Vec<Option<f64>> = (0..k)
        .map(|j| identifiable[j].then(|| covariance[j][j].max(0.0).sqrt()))
        .collect();
    let relative_std_err = (0..k)
        .map(|j| std_err[j].map(|se| se / params[j].abs()))
        .collect();
    let intervals = (0..k)
        .map(|j| std_err[j].map(|se| (params[j] - tq * se, params[j] + tq * se)))
        .collect();
    let smin = sv.last().copied().unwrap_or(0.0);
    Ok(ParameterUncertainty {
        sigma2,
        dof,
        rank,
        condition_number: if rank == k && smin > 0.0 {
            smax / smin
        } else {
            f64::INFINITY
        },
        scaled_singular_values: sv,
        covariance,
        std_err,
        relative_std_err,
        intervals,
        identifiable,
        level: cfg.level,
        kind: cfg.kind,
        bandwidths,
    })
}

/// The minimum-norm least-squares solution of `X β ≈ y` by the SVD of the column-scaled `X`
/// (rank-revealing, no normal equations): singular values at or below `rcond` times the
/// largest are dropped, so unobserved directions of `β` stay 0. `X` row-major, finite.
pub(crate) fn scaled_svd_solve(x: &[Vec<f64>], y: &[f64], rcond: f64) -> Vec<f64> {
    let k = x.first().map_or(0, |r| r.len());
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
        if s.s[i] <= rcond * smax || s.s[i] == 0.0 {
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
    beta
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
    let beta = scaled_svd_solve(x, y, cfg.rcond);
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

#[cfg(test)]
mod long_run_tests {
    use super::*;

    /// [`long_run_scores`] lag by lag, as its definition reads (the reference of its test).
    fn long_run_scores_by_lag(
        series: &[Vec<Vec<f64>>],
        bandwidth: Bandwidth,
    ) -> (Matrix, Vec<f64>) {
        let k = score_dim(series);
        let mut omega = vec![vec![0.0; k]; k];
        let mut used = Vec::with_capacity(series.len());
        for g in series {
            let (s, max_lag) = bandwidth_and_lags(g, bandwidth);
            used.push(s);
            let t = g.len();
            for l in 0..=max_lag {
                let w = 1.0 - l as f64 / s;
                if w <= 0.0 {
                    break;
                }
                let mut gam = vec![vec![0.0; k]; k];
                for i in l..t {
                    let (a, b) = (&g[i], &g[i - l]);
                    for (p, row) in gam.iter_mut().enumerate() {
                        let ap = a[p];
                        if ap == 0.0 {
                            continue;
                        }
                        for (q, v) in row.iter_mut().enumerate() {
                            *v += ap * b[q];
                        }
                    }
                }
                for p in 0..k {
                    for q in 0..k {
                        omega[p][q] += if l == 0 {
                            gam[p][q]
                        } else {
                            w * (gam[p][q] + gam[q][p])
                        };
                    }
                }
            }
        }
        (omega, used)
    }

    #[test]
    fn prefix_sum_long_run_variance_equals_the_lag_sum() {
        let mut rng = crate::rng::SplitMix64::new(11);
        for (t, k, s) in [
            (500, 3, 1.0),
            (700, 4, 7.3),
            (300, 2, 40.0),
            (50, 3, 120.0),
            (1, 2, 5.0),
        ] {
            // AR(1) scores with a zero column, as a parameter a run cannot move gives.
            let mut prev = vec![0.0; k];
            let g: Vec<Vec<f64>> = (0..t)
                .map(|_| {
                    let row: Vec<f64> = (0..k)
                        .map(|q| {
                            if q == 1 {
                                0.0
                            } else {
                                0.8 * prev[q] + rng.normal()
                            }
                        })
                        .collect();
                    prev = row.clone();
                    row
                })
                .collect();
            let series = vec![g.clone(), g[..t / 2].to_vec()];
            let (fast, s_fast) = long_run_scores(&series, Bandwidth::Fixed(s));
            let (slow, s_slow) = long_run_scores_by_lag(&series, Bandwidth::Fixed(s));
            assert_eq!(s_fast, s_slow);
            let scale = slow
                .iter()
                .flatten()
                .fold(0.0f64, |m, v| m.max(v.abs()))
                .max(1e-300);
            for (a, b) in fast.iter().flatten().zip(slow.iter().flatten()) {
                assert!((a - b).abs() <= 1e-10 * scale, "t {t} S {s}: {a} vs {b}");
            }
        }
    }
}
