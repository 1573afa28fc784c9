//! Fit statistics against closed forms and Monte-Carlo coverage / rejection rates.

use flexarm_identify::dist::{normal_quantile, student_t_quantile};
use flexarm_identify::linalg::Matrix;
use flexarm_identify::rng::SplitMix64;
use flexarm_identify::stats::{
    autocorrelation_test, cross_correlation_test, fit_percent, information_criteria,
    linear_least_squares, model_error_model, nrmse, parameter_uncertainty, CovarianceConfig,
};
use flexarm_identify::IdentifyError;

#[test]
fn fit_percent_and_nrmse_definitions() {
    let y = [1.0, 2.0, 3.0, 4.0];
    assert_eq!(fit_percent(&y, &y).unwrap(), 100.0);
    assert!(fit_percent(&y, &[2.5; 4]).unwrap().abs() < 1e-12);
    // ‖y − ŷ‖ = 1 (one sample off by 1), ‖y − ȳ‖ = √5.
    let y_hat = [1.0, 2.0, 4.0, 4.0];
    assert!((nrmse(&y, &y_hat).unwrap() - 1.0 / 5f64.sqrt()).abs() < 1e-15);
    assert!((fit_percent(&y, &y_hat).unwrap() - 100.0 * (1.0 - 1.0 / 5f64.sqrt())).abs() < 1e-12);
    assert!(fit_percent(&y, &[10.0; 4]).unwrap() < 0.0);
    assert!(matches!(
        nrmse(&y, &[1.0]),
        Err(IdentifyError::LengthMismatch { .. })
    ));
    assert!(matches!(
        nrmse(&y, &[1.0, f64::NAN, 1.0, 1.0]),
        Err(IdentifyError::NonFinite {
            name: "y_hat",
            index: 1,
            ..
        })
    ));
}

#[test]
fn information_criteria_closed_forms() {
    let e = [0.5, -0.5, 1.0, -1.0, 0.0, 0.0, 2.0, -2.0];
    let ic = information_criteria(&e, 2).unwrap();
    let (n, k) = (8.0f64, 2.0f64);
    let v: f64 = 10.5 / 8.0; // RSS = 0.25+0.25+1+1+4+4 = 10.5
    assert!((ic.rss - 10.5).abs() < 1e-12);
    assert!((ic.aic - (n * v.ln() + 2.0 * k)).abs() < 1e-12);
    assert!((ic.bic - (n * v.ln() + k * n.ln())).abs() < 1e-12);
    assert!((ic.fpe - v * 10.0 / 6.0).abs() < 1e-12);
    // Akaike: for large N, N ln FPE ≈ AIC (+ N ln V terms cancel): ln((1+k/N)/(1−k/N)) ≈ 2k/N.
    let mut rng = SplitMix64::new(1);
    let e = rng.normal_vec(100_000, 0.3);
    let ic = information_criteria(&e, 10).unwrap();
    let aic_from_fpe = e.len() as f64 * ic.fpe.ln();
    let aic_shifted = ic.aic;
    assert!(
        (aic_from_fpe - aic_shifted).abs() < 0.01,
        "{aic_from_fpe} vs {aic_shifted}"
    );
}

/// y = X β + σ ε with random β, X and σ per seed, few observations so that Student t
/// (not the normal quantile) is needed for honest 95 % intervals.
#[test]
fn interval_coverage_on_linear_regression() {
    let (mut inside, mut total) = (0usize, 0usize);
    let (mut inside_normal, mut widths) = (0usize, Vec::new());
    let n = 12;
    let k = 3;
    for seed in 0..1500 {
        let mut rng = SplitMix64::new(10_000 + seed);
        let beta: Vec<f64> = (0..k).map(|_| rng.range(-5.0, 5.0)).collect();
        let sigma = rng.log_range(0.01, 10.0);
        let x: Matrix = (0..n)
            .map(|i| vec![1.0, i as f64 * rng.range(0.5, 1.5), rng.normal() * 3.0])
            .collect();
        let y: Vec<f64> = x
            .iter()
            .map(|row| {
                row.iter().zip(&beta).map(|(a, b)| a * b).sum::<f64>() + sigma * rng.normal()
            })
            .collect();
        let (est, unc) = linear_least_squares(&x, &y, &CovarianceConfig::default()).unwrap();
        assert_eq!(unc.rank, k);
        assert_eq!(unc.dof, n - k);
        let zq = normal_quantile(0.975);
        for j in 0..k {
            let (lo, hi) = unc.intervals[j].unwrap();
            total += 1;
            if lo <= beta[j] && beta[j] <= hi {
                inside += 1;
            }
            let se = unc.std_err[j].unwrap();
            if (est[j] - beta[j]).abs() <= zq * se {
                inside_normal += 1;
            }
            widths.push((hi - lo) / se);
        }
    }
    let cov = inside as f64 / total as f64;
    let cov_normal = inside_normal as f64 / total as f64;
    eprintln!(
        "coverage of 95 % t intervals over 1500 seeds x 3 params (n = 12): {:.3}; with the \
         normal quantile instead: {:.3}",
        cov, cov_normal
    );
    // Binomial std of the coverage over 4500 trials: 0.33 %.
    assert!((cov - 0.95).abs() < 0.012, "coverage {cov}");
    // The normal quantile under-covers with 9 dof (theory 0.921): the test can tell them apart.
    assert!(cov_normal < 0.935, "normal coverage {cov_normal}");
    let t9 = student_t_quantile(0.975, 9.0);
    assert!(widths.iter().all(|w| (w - 2.0 * t9).abs() < 1e-9));
}

#[test]
fn rank_deficiency_reports_non_identifiable_parameters() {
    let mut rng = SplitMix64::new(3);
    // Columns: a, b, a + b (collinear), a zero column, and an independent one.
    let x: Matrix = (0..50)
        .map(|_| {
            let (a, b, c) = (rng.normal(), rng.normal(), rng.normal());
            vec![a, b, a + b, 0.0, c]
        })
        .collect();
    let y: Vec<f64> = x
        .iter()
        .map(|row| 2.0 * row[0] - row[1] + 3.0 * row[4] + 0.01 * rng.normal())
        .collect();
    let (beta, unc) = linear_least_squares(&x, &y, &CovarianceConfig::default()).unwrap();
    assert_eq!(unc.rank, 3, "{:?}", unc.scaled_singular_values);
    assert_eq!(unc.identifiable, vec![false, false, false, false, true]);
    assert!(unc.intervals[0].is_none() && unc.intervals[3].is_none());
    let (lo, hi) = unc.intervals[4].unwrap();
    assert!(lo < 3.0 && 3.0 < hi && hi - lo < 0.02, "{lo} {hi}");
    assert!((beta[4] - 3.0).abs() < 0.01);
    assert!(unc.condition_number.is_infinite());
    // The minimum-norm solution still predicts: a + b combination is determined.
    let pred_a = beta[0] + beta[2];
    let pred_b = beta[1] + beta[2];
    assert!((pred_a - 2.0).abs() < 0.01 && (pred_b + 1.0).abs() < 0.01);
    // Through the general entry point with a Jacobian: same verdict.
    let r: Vec<f64> = x
        .iter()
        .zip(&y)
        .map(|(row, yi)| row.iter().zip(&beta).map(|(a, b)| a * b).sum::<f64>() - yi)
        .collect();
    let unc2 = parameter_uncertainty(&beta, &x, &r, &CovarianceConfig::default()).unwrap();
    assert_eq!(unc2.identifiable, unc.identifiable);
    assert!(parameter_uncertainty(
        &beta,
        &x[..4].to_vec(),
        &r[..4],
        &CovarianceConfig::default()
    )
    .is_err());
}

#[test]
fn whiteness_test_nominal_rate_and_power() {
    let (n, m, seeds) = (1000, 20, 2000);
    let mut rejected_white = 0;
    let mut lags_outside = 0usize;
    let mut rejected_ar = 0;
    for seed in 0..seeds {
        let mut rng = SplitMix64::new(20_000 + seed);
        let scale = rng.log_range(1e-3, 1e3);
        let w = rng.normal_vec(n, scale);
        let t = autocorrelation_test(&w, m).unwrap();
        if !t.passes {
            rejected_white += 1;
        }
        lags_outside += t.outside.len();
        // Coloured residuals: AR(1) with a = 0.3.
        let mut c = vec![0.0; n];
        for i in 1..n {
            c[i] = 0.3 * c[i - 1] + w[i];
        }
        if !autocorrelation_test(&c, m).unwrap().passes {
            rejected_ar += 1;
        }
    }
    let rate = rejected_white as f64 / seeds as f64;
    let lag_rate = lags_outside as f64 / (seeds as f64 * m as f64);
    eprintln!(
        "whiteness (N = {n}, 20 lags, {seeds} seeds): white rejected {:.3} (nominal 0.01), lags \
         outside 99 % band {:.4} (nominal 0.01), AR(0.3) rejected {:.3}",
        rate,
        lag_rate,
        rejected_ar as f64 / seeds as f64
    );
    // Binomial std of a 1 % rate over 2000 seeds: 0.22 %.
    assert!((rate - 0.01).abs() < 0.008, "white rejection rate {rate}");
    assert!((lag_rate - 0.01).abs() < 0.004, "per-lag rate {lag_rate}");
    assert!(rejected_ar as f64 / seeds as f64 > 0.99);
}

#[test]
fn cross_correlation_separates_model_error_from_feedback() {
    let (n, m, seeds) = (2000, 15, 300);
    let (mut rej_indep, mut rej_model_pos, mut rej_model_neg, mut rej_fb_neg) = (0, 0, 0, 0);
    for seed in 0..seeds {
        let mut rng = SplitMix64::new(30_000 + seed);
        // Coloured input (the band must account for it).
        let w = rng.normal_vec(n, 1.0);
        let mut u = vec![0.0; n];
        for i in 1..n {
            u[i] = 0.8 * u[i - 1] + w[i];
        }
        let e = rng.normal_vec(n, 0.5);
        let t = cross_correlation_test(&u, &e, m).unwrap();
        if !t.positive.passes {
            rej_indep += 1;
        }
        // Missed dynamics: the residual contains a delayed, scaled input.
        let e_model: Vec<f64> = (0..n)
            .map(|i| e[i] + if i >= 3 { 0.05 * u[i - 3] } else { 0.0 })
            .collect();
        let t = cross_correlation_test(&u, &e_model, m).unwrap();
        if !t.positive.passes {
            rej_model_pos += 1;
        }
        if !t.negative.passes {
            rej_model_neg += 1;
        }
        // Feedback: the input reacts to past residuals.
        let mut uf = vec![0.0; n];
        for i in 1..n {
            uf[i] = 0.5 * uf[i - 1] + w[i] - 0.5 * e[i - 1];
        }
        let t = cross_correlation_test(&uf, &e, m).unwrap();
        if !t.negative.passes {
            rej_fb_neg += 1;
        }
    }
    let s = seeds as f64;
    eprintln!(
        "cross-correlation ({seeds} seeds): independent rejected {:.3}, missed dynamics \
         flagged at positive lags {:.3} / negative {:.3}, feedback flagged at negative lags {:.3}",
        rej_indep as f64 / s,
        rej_model_pos as f64 / s,
        rej_model_neg as f64 / s,
        rej_fb_neg as f64 / s
    );
    assert!((rej_indep as f64 / s) < 0.035);
    assert!((rej_model_pos as f64 / s) > 0.95);
    // 0.05 u(t−3) also correlates with u at negative lags because u is coloured, but far less.
    assert!(rej_fb_neg as f64 / s > 0.95);
}

#[test]
fn model_error_model_flags_missed_dynamics_only() {
    let fs = 100.0;
    let mut rng = SplitMix64::new(99);
    let n = 4000;
    let u = rng.normal_vec(n, 1.0);
    let w = rng.normal_vec(n, 0.2);
    let mem = model_error_model(&u, &w, 10, fs, 51).unwrap();
    let false_alarms = mem.significant.iter().filter(|s| **s).count();
    assert!(
        false_alarms <= 3,
        "{false_alarms} of 51 frequencies flagged for white residuals"
    );
    // Residual = 0.3 × (u delayed by one sample) + noise: |B| = 0.3 at every frequency.
    let e: Vec<f64> = (0..n)
        .map(|i| w[i] + if i >= 1 { 0.3 * u[i - 1] } else { 0.0 })
        .collect();
    let mem = model_error_model(&u, &e, 10, fs, 51).unwrap();
    assert!(mem.significant.iter().all(|s| *s));
    assert!(
        mem.magnitude.iter().all(|m| (m - 0.3).abs() < 0.05),
        "{:?}",
        mem.magnitude
    );
    assert!((mem.coefficients[1] - 0.3).abs() < 0.02);
    assert!(mem.bound_99.iter().all(|b| *b > 0.0 && *b < 0.1));
}
