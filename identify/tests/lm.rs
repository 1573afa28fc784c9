//! Levenberg–Marquardt and the Nelder–Mead start against problems with known optima.

use flexarm_identify::linalg::Matrix;
use flexarm_identify::lm::{
    jacobian_central, jacobian_forward, levenberg_marquardt, nelder_mead_then_lm, FitStatus,
    LeastSquaresProblem, LmSettings, NelderMeadSettings,
};
use flexarm_identify::rng::SplitMix64;

/// Rosenbrock as least squares: r = (10 (x₁ − x₀²), 1 − x₀), minimum 0 at (1, 1).
struct Rosenbrock {
    analytic: bool,
}

impl LeastSquaresProblem for Rosenbrock {
    fn residuals(&self, p: &[f64]) -> Vec<f64> {
        vec![10.0 * (p[1] - p[0] * p[0]), 1.0 - p[0]]
    }
    fn jacobian(&self, p: &[f64], r: &[f64]) -> Matrix {
        if self.analytic {
            vec![vec![-20.0 * p[0], 10.0], vec![-1.0, 0.0]]
        } else {
            jacobian_forward(|q| self.residuals(q), p, r)
        }
    }
}

#[test]
fn rosenbrock_from_classic_and_random_starts() {
    for analytic in [true, false] {
        let fit = levenberg_marquardt(
            &Rosenbrock { analytic },
            vec![-1.2, 1.0],
            &LmSettings::default(),
        )
        .unwrap();
        assert_eq!(fit.status, FitStatus::Converged, "{fit:?}");
        assert!(
            (fit.params[0] - 1.0).abs() < 1e-7 && (fit.params[1] - 1.0).abs() < 1e-7,
            "{fit:?}"
        );
        assert!(fit.cost < 1e-14);
        assert!(fit.iterations < 100);
    }
    let mut rng = SplitMix64::new(5);
    for _ in 0..20 {
        let x0 = vec![rng.range(-3.0, 3.0), rng.range(-3.0, 5.0)];
        let fit = levenberg_marquardt(
            &Rosenbrock { analytic: true },
            x0.clone(),
            &LmSettings::default(),
        )
        .unwrap();
        assert_eq!(fit.status, FitStatus::Converged, "from {x0:?}: {fit:?}");
        assert!((fit.params[0] - 1.0).abs() < 1e-6, "from {x0:?}: {fit:?}");
    }
}

/// y = A exp(−t/τ) + c, parameters (A, ln τ, c): the log keeps τ positive by construction.
struct Decay {
    t: Vec<f64>,
    y: Vec<f64>,
    analytic: bool,
}

impl Decay {
    fn model(p: &[f64], t: f64) -> f64 {
        p[0] * (-t / p[1].exp()).exp() + p[2]
    }
}

impl LeastSquaresProblem for Decay {
    fn residuals(&self, p: &[f64]) -> Vec<f64> {
        self.t
            .iter()
            .zip(&self.y)
            .map(|(&t, y)| Self::model(p, t) - y)
            .collect()
    }
    fn jacobian(&self, p: &[f64], r: &[f64]) -> Matrix {
        if !self.analytic {
            return jacobian_central(|q| self.residuals(q), p);
        }
        let _ = r;
        let tau = p[1].exp();
        self.t
            .iter()
            .map(|&t| {
                let e = (-t / tau).exp();
                // ∂/∂ln τ of A e^{−t/τ} = A e^{−t/τ} t/τ.
                vec![e, p[0] * e * t / tau, 1.0]
            })
            .collect()
    }
}

fn decay_problem(rng: &mut SplitMix64, noise_rel: f64, analytic: bool) -> (Decay, [f64; 3]) {
    let a = rng.range(0.5, 5.0) * if rng.uniform() < 0.5 { -1.0 } else { 1.0 };
    let tau = rng.log_range(0.05, 2.0);
    let c = rng.range(-1.0, 1.0);
    let t: Vec<f64> = (0..200).map(|i| i as f64 * 5.0 * tau / 199.0).collect();
    let y = t
        .iter()
        .map(|&t| a * (-t / tau).exp() + c + noise_rel * a.abs() * rng.normal())
        .collect();
    (Decay { t, y, analytic }, [a, tau, c])
}

#[test]
fn exponential_decay_random_truth_per_seed() {
    for seed in 0..30 {
        let mut rng = SplitMix64::new(200 + seed);
        let analytic = seed % 2 == 0;
        // Noise-free: the optimum is the truth.
        let (prob, truth) = decay_problem(&mut rng, 0.0, analytic);
        let x0 = vec![
            truth[0] * rng.range(0.5, 1.5),
            (truth[1] * rng.range(0.5, 1.5)).ln(),
            truth[2] + rng.range(-0.5, 0.5),
        ];
        let fit = levenberg_marquardt(&prob, x0.clone(), &LmSettings::default()).unwrap();
        assert_eq!(
            fit.status,
            FitStatus::Converged,
            "seed {seed} from {x0:?}: {fit:?}"
        );
        assert!(
            (fit.params[0] / truth[0] - 1.0).abs() < 1e-7,
            "seed {seed}: {:?} vs {truth:?}",
            fit.params
        );
        assert!(
            (fit.params[1].exp() / truth[1] - 1.0).abs() < 1e-7,
            "seed {seed}"
        );
        assert!((fit.params[2] - truth[2]).abs() < 1e-7, "seed {seed}");
        // 0.1 % noise: within 1 % of the truth (the standard errors are ~0.03 %).
        let (prob, truth) = decay_problem(&mut rng, 1e-3, analytic);
        let fit = levenberg_marquardt(
            &prob,
            vec![truth[0] * 1.4, (truth[1] * 0.6).ln(), truth[2] - 0.3],
            &LmSettings::default(),
        )
        .unwrap();
        assert_eq!(fit.status, FitStatus::Converged, "seed {seed}: {fit:?}");
        assert!((fit.params[0] / truth[0] - 1.0).abs() < 0.01);
        assert!((fit.params[1].exp() / truth[1] - 1.0).abs() < 0.01);
        assert!((fit.params[2] - truth[2]).abs() < 0.01 * truth[0].abs());
        // First-order optimality at the reported optimum, checked independently: Jᵀr ≈ 0.
        let jac = jacobian_central(|q| prob.residuals(q), &fit.params);
        let r = prob.residuals(&fit.params);
        let rn = r.iter().map(|v| v * v).sum::<f64>().sqrt();
        for j in 0..3 {
            let g: f64 = jac.iter().zip(&r).map(|(row, ri)| row[j] * ri).sum();
            let cn = jac.iter().map(|row| row[j] * row[j]).sum::<f64>().sqrt();
            assert!(
                g.abs() / (cn * rn) < 1e-5,
                "seed {seed}: cosine {}",
                g.abs() / (cn * rn)
            );
        }
    }
}

/// Secant (Broyden) updates between evaluated Jacobians: over random truths, the same
/// optimum as the classic method (to 1e-6 of the parameters), converged, with fewer
/// Jacobian evaluations in all, and the report's Jacobian an evaluated one (equal to the
/// analytic Jacobian at the optimum, not a secant approximation of it).
#[test]
fn secant_updates_reach_the_classic_optimum_with_fewer_jacobians() {
    let (mut classic_jac, mut secant_jac) = (0, 0);
    for seed in 0..30 {
        let mut rng = SplitMix64::new(900 + seed);
        let (prob, truth) = decay_problem(&mut rng, 1e-3, true);
        let x0 = vec![
            truth[0] * rng.range(0.6, 1.4),
            (truth[1] * rng.range(0.6, 1.4)).ln(),
            truth[2] + rng.range(-0.3, 0.3),
        ];
        let classic = levenberg_marquardt(&prob, x0.clone(), &LmSettings::default()).unwrap();
        let settings = LmSettings {
            secant_updates: 4,
            ..LmSettings::default()
        };
        let secant = levenberg_marquardt(&prob, x0.clone(), &settings).unwrap();
        assert_eq!(
            secant.status,
            FitStatus::Converged,
            "seed {seed}: {secant:?}"
        );
        for j in 0..3 {
            let scale = classic.params[j].abs().max(1.0);
            assert!(
                (secant.params[j] - classic.params[j]).abs() < 1e-6 * scale,
                "seed {seed}: {:?} vs {:?}",
                secant.params,
                classic.params
            );
        }
        let exact = prob.jacobian(&secant.params, &secant.residuals);
        for (a, b) in secant.jacobian.iter().zip(&exact) {
            for (x, y) in a.iter().zip(b) {
                assert!((x - y).abs() <= 1e-12 * y.abs().max(1.0), "seed {seed}");
            }
        }
        classic_jac += classic.jacobian_evals;
        secant_jac += secant.jacobian_evals;
    }
    eprintln!("Jacobians over 30 seeds: secant {secant_jac}, classic {classic_jac}");
    assert!(
        secant_jac < classic_jac,
        "Jacobians: secant {secant_jac}, classic {classic_jac}"
    );
}

#[test]
fn finite_difference_jacobians_match_analytic() {
    for seed in 0..20 {
        let mut rng = SplitMix64::new(300 + seed);
        let (prob, _) = decay_problem(&mut rng, 0.01, true);
        let p = vec![
            rng.range(-3.0, 3.0),
            rng.range(-2.0, 1.0),
            rng.range(-1.0, 1.0),
        ];
        let r = prob.residuals(&p);
        let exact = prob.jacobian(&p, &r);
        let central = jacobian_central(|q| prob.residuals(q), &p);
        let forward = jacobian_forward(|q| prob.residuals(q), &p, &r);
        let scale = exact.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
        for i in 0..exact.len() {
            for j in 0..3 {
                assert!(
                    (central[i][j] - exact[i][j]).abs() < 1e-8 * scale,
                    "seed {seed} [{i}][{j}]"
                );
                assert!(
                    (forward[i][j] - exact[i][j]).abs() < 1e-5 * scale,
                    "seed {seed} [{i}][{j}]"
                );
            }
        }
    }
    // A function of several variables with cross terms.
    let f = |x: &[f64]| {
        vec![
            x[0].sin() * x[1],
            x[0] * x[0] * x[2].exp(),
            (x[1] * x[2]).cos(),
        ]
    };
    let x = [0.7, -1.3, 0.4];
    let j = jacobian_central(f, &x);
    let exact = [
        [x[0].cos() * x[1], x[0].sin(), 0.0],
        [2.0 * x[0] * x[2].exp(), 0.0, x[0] * x[0] * x[2].exp()],
        [
            0.0,
            -(x[1] * x[2]).sin() * x[2],
            -(x[1] * x[2]).sin() * x[1],
        ],
    ];
    for a in 0..3 {
        for b in 0..3 {
            assert!(
                (j[a][b] - exact[a][b]).abs() < 1e-9,
                "[{a}][{b}] {} vs {}",
                j[a][b],
                exact[a][b]
            );
        }
    }
}

struct Reciprocal;
impl LeastSquaresProblem for Reciprocal {
    // r = 1/x: the cost decreases forever as |x| grows; Gauss–Newton doubles x each step.
    fn residuals(&self, p: &[f64]) -> Vec<f64> {
        vec![1.0 / p[0]]
    }
}

/// A problem whose Jacobian has the wrong sign: no step along it ever reduces the cost.
struct WrongJacobian;
impl LeastSquaresProblem for WrongJacobian {
    fn residuals(&self, p: &[f64]) -> Vec<f64> {
        vec![p[0] - 3.0, 2.0 * (p[1] + 1.0)]
    }
    fn jacobian(&self, _p: &[f64], _r: &[f64]) -> Matrix {
        vec![vec![-1.0, 0.0], vec![0.0, -2.0]]
    }
}

struct NanAtStart;
impl LeastSquaresProblem for NanAtStart {
    fn residuals(&self, p: &[f64]) -> Vec<f64> {
        vec![(p[0] - 2.0).sqrt()] // NaN for p < 2
    }
}

#[test]
fn non_convergence_is_a_status() {
    let fit = levenberg_marquardt(&Reciprocal, vec![1.0], &LmSettings::default()).unwrap();
    assert_eq!(fit.status, FitStatus::Diverged, "{fit:?}");
    assert!(fit.params[0].abs() > 1e12);

    let fit = levenberg_marquardt(&WrongJacobian, vec![0.0, 0.0], &LmSettings::default()).unwrap();
    assert_eq!(fit.status, FitStatus::Stalled, "{fit:?}");
    assert_eq!(
        fit.params,
        vec![0.0, 0.0],
        "a stalled fit reports the best point seen"
    );

    let fit = levenberg_marquardt(&NanAtStart, vec![0.0], &LmSettings::default()).unwrap();
    assert_eq!(fit.status, FitStatus::Diverged, "{fit:?}");

    let few = LmSettings {
        max_iters: 3,
        ..LmSettings::default()
    };
    let fit = levenberg_marquardt(&Rosenbrock { analytic: true }, vec![-1.2, 1.0], &few).unwrap();
    assert_eq!(fit.status, FitStatus::MaxIterations, "{fit:?}");
    assert_eq!(fit.iterations, 3);
    assert_eq!(serde_json::to_value(fit.status).unwrap(), "max_iterations");

    // Invalid settings and an empty start are errors, not statuses.
    let bad = LmSettings {
        gtol: -1.0,
        ..LmSettings::default()
    };
    assert!(levenberg_marquardt(&Reciprocal, vec![1.0], &bad).is_err());
    assert!(levenberg_marquardt(&Reciprocal, vec![], &LmSettings::default()).is_err());
    // Fewer residuals than parameters: never identifiable.
    assert!(levenberg_marquardt(&Reciprocal, vec![1.0, 2.0], &LmSettings::default()).is_err());
}

#[test]
fn linear_problem_converges_in_one_step_with_zero_residual_test() {
    struct Lin;
    impl LeastSquaresProblem for Lin {
        fn residuals(&self, p: &[f64]) -> Vec<f64> {
            vec![p[0] + p[1] - 3.0, p[0] - p[1] - 1.0]
        }
    }
    let fit = levenberg_marquardt(&Lin, vec![10.0, -7.0], &LmSettings::default()).unwrap();
    assert_eq!(fit.status, FitStatus::Converged);
    assert!((fit.params[0] - 2.0).abs() < 1e-9 && (fit.params[1] - 1.0).abs() < 1e-9);
    assert!(fit.test.is_some());
}

#[test]
fn nelder_mead_start_then_lm_refinement() {
    for seed in 0..10 {
        let mut rng = SplitMix64::new(400 + seed);
        let (prob, truth) = decay_problem(&mut rng, 1e-3, false);
        // A poor start: τ off by a factor 3, amplitude by 50 %, offset unknown.
        let x0 = vec![truth[0] * 0.5, (truth[1] * 3.0).ln(), 0.0];
        let nm = NelderMeadSettings::relative(&x0, 0.3);
        let fit = nelder_mead_then_lm(&prob, x0, &nm, &LmSettings::default()).unwrap();
        assert_eq!(
            fit.refined.status,
            FitStatus::Converged,
            "seed {seed}: {fit:?}"
        );
        assert!(
            fit.refined.cost <= fit.start.cost * (1.0 + 1e-12),
            "LM must not lose ground"
        );
        assert!(
            (fit.refined.params[1].exp() / truth[1] - 1.0).abs() < 0.01,
            "seed {seed}: truth {truth:?}: {fit:?}"
        );
        assert!(fit.start.iterations > 0);
    }
    // Rosenbrock through both stages.
    let x0 = vec![-1.2, 1.0];
    let fit = nelder_mead_then_lm(
        &Rosenbrock { analytic: true },
        x0.clone(),
        &NelderMeadSettings::relative(&x0, 0.5),
        &LmSettings::default(),
    )
    .unwrap();
    assert_eq!(fit.refined.status, FitStatus::Converged);
    assert!((fit.refined.params[0] - 1.0).abs() < 1e-7, "{fit:?}");
}

/// The solver is an argmin plug-in: it runs under argmin's own `Executor` like any other.
#[test]
fn levenberg_marquardt_runs_under_argmins_executor() {
    use argmin::core::{Executor, State, TerminationReason};
    use flexarm_identify::lm::{ArgminLsq, LevenbergMarquardt};
    let problem = Rosenbrock { analytic: true };
    let solver = LevenbergMarquardt::new(LmSettings::default()).unwrap();
    let res = Executor::new(ArgminLsq::new(&problem), solver)
        .configure(|s| s.param(vec![-1.2, 1.0]).max_iters(100))
        .run()
        .unwrap();
    assert_eq!(
        res.state().get_termination_reason(),
        Some(&TerminationReason::SolverConverged)
    );
    let p = res.state().get_best_param().unwrap();
    assert!((p[0] - 1.0).abs() < 1e-7 && (p[1] - 1.0).abs() < 1e-7);
}
