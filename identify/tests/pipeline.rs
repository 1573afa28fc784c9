//! LM fit → covariance → residual tests, the chain `identify` will run, on a nonlinear
//! problem with random truth per seed.

use flexarm_identify::lm::{levenberg_marquardt, FitStatus, LeastSquaresProblem, LmSettings};
use flexarm_identify::rng::SplitMix64;
use flexarm_identify::stats::{
    autocorrelation_test, fit_percent, parameter_uncertainty, CovarianceConfig,
};

/// y = A exp(−t/τ) + c with parameters (A, ln τ, c).
struct Decay {
    t: Vec<f64>,
    y: Vec<f64>,
}

impl LeastSquaresProblem for Decay {
    fn residuals(&self, p: &[f64]) -> Vec<f64> {
        self.t
            .iter()
            .zip(&self.y)
            .map(|(&t, y)| p[0] * (-t / p[1].exp()).exp() + p[2] - y)
            .collect()
    }
}

#[test]
fn nonlinear_intervals_are_honest_and_residuals_white() {
    let seeds = 400;
    let (mut inside, mut total, mut white) = (0, 0, 0);
    let mut rel_widths = Vec::new();
    for seed in 0..seeds {
        let mut rng = SplitMix64::new(70_000 + seed);
        let a = rng.range(0.5, 5.0);
        let tau = rng.log_range(0.05, 2.0);
        let c = rng.range(-1.0, 1.0);
        let sigma = 0.02 * a;
        let t: Vec<f64> = (0..150).map(|i| i as f64 * 4.0 * tau / 149.0).collect();
        let y: Vec<f64> = t
            .iter()
            .map(|&t| a * (-t / tau).exp() + c + sigma * rng.normal())
            .collect();
        let prob = Decay { t, y: y.clone() };
        let fit = levenberg_marquardt(
            &prob,
            vec![
                a * rng.range(0.5, 1.5),
                (tau * rng.range(0.5, 1.5)).ln(),
                0.0,
            ],
            &LmSettings::default(),
        )
        .unwrap();
        assert_eq!(fit.status, FitStatus::Converged, "seed {seed}");
        let unc = parameter_uncertainty(
            &fit.params,
            &fit.jacobian,
            &fit.residuals,
            &CovarianceConfig::default(),
        )
        .unwrap();
        let truth = [a, tau.ln(), c];
        for (interval, truth_j) in unc.intervals.iter().zip(truth) {
            let (lo, hi) = interval.unwrap();
            total += 1;
            if lo <= truth_j && truth_j <= hi {
                inside += 1;
            }
        }
        rel_widths.push((unc.intervals[1].unwrap().1 - unc.intervals[1].unwrap().0) / 2.0);
        // σ² estimate close to the truth.
        assert!(
            (unc.sigma2.sqrt() / sigma - 1.0).abs() < 0.25,
            "seed {seed}"
        );
        if autocorrelation_test(&fit.residuals, 10).unwrap().passes {
            white += 1;
        }
        let y_hat: Vec<f64> = y.iter().zip(&fit.residuals).map(|(y, r)| y + r).collect();
        assert!(fit_percent(&y, &y_hat).unwrap() > 90.0);
    }
    let cov = inside as f64 / total as f64;
    rel_widths.sort_by(f64::total_cmp);
    eprintln!(
        "LM + covariance, exponential decay, {seeds} seeds: 95 % interval coverage {cov:.3}, \
         median half-width of ln τ {:.4}, residuals passing whiteness {:.3}",
        rel_widths[rel_widths.len() / 2],
        white as f64 / seeds as f64
    );
    // Binomial std over 1200 trials: 0.63 %; the linearization adds a little.
    assert!((cov - 0.95).abs() < 0.025, "coverage {cov}");
    assert!(white as f64 / seeds as f64 > 0.96);
}
