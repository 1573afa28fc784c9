//! The HAC (Newey–West / Andrews) sandwich covariance of `stats::parameter_uncertainty`
//! against the classical `σ² (JᵀJ)⁻¹`: Monte-Carlo coverage of OLS intervals with AR(1)
//! errors (where the iid intervals under-cover), the closed-form variance of a mean of an
//! AR(1) series, white errors (both agree), the White special case, residual blocks and
//! groups, and bad input.

use flexarm_identify::linalg::Matrix;
use flexarm_identify::rng::SplitMix64;
use flexarm_identify::stats::{
    linear_least_squares, parameter_uncertainty, Bandwidth, CovarianceConfig, CovarianceKind,
    ResidualBlock,
};
use flexarm_identify::IdentifyError;

/// Stationary AR(1) series `e_t = ρ e_{t−1} + σ_u u_t` with unit marginal variance.
fn ar1(rng: &mut SplitMix64, n: usize, rho: f64) -> Vec<f64> {
    let su = (1.0 - rho * rho).sqrt();
    let mut e = Vec::with_capacity(n);
    let mut x = rng.normal();
    for _ in 0..n {
        e.push(x);
        x = rho * x + su * rng.normal();
    }
    e
}

fn iid() -> CovarianceConfig {
    CovarianceConfig::default()
}

fn hac() -> CovarianceConfig {
    CovarianceConfig::hac(Vec::new())
}

/// `Var(ē)` of `n` samples of a unit-variance AR(1): `(1/n²) Σ_{|h|<n} (n − |h|) ρ^|h|`.
fn var_mean_ar1(n: usize, rho: f64) -> f64 {
    let mut s = n as f64;
    let mut p = 1.0;
    for h in 1..n {
        p *= rho;
        s += 2.0 * (n - h) as f64 * p;
    }
    s / (n as f64 * n as f64)
}

struct Coverage {
    iid: [usize; 2],
    hac: [usize; 2],
    var_hac: [f64; 2],
    var_iid: [f64; 2],
    est: [Vec<f64>; 2],
    reps: usize,
}

/// `y = β₀ + β₁ x_t + e_t` with `x` an AR(1) of `rho_x` and `e` an AR(1) of `rho_e`, `n`
/// samples, `reps` replications with deterministic seeds.
fn regression_coverage(n: usize, rho_x: f64, rho_e: f64, reps: usize, seed0: u64) -> Coverage {
    let beta = [1.5, -0.7];
    let mut c = Coverage {
        iid: [0; 2],
        hac: [0; 2],
        var_hac: [0.0; 2],
        var_iid: [0.0; 2],
        est: [Vec::new(), Vec::new()],
        reps,
    };
    for rep in 0..reps {
        let mut rng = SplitMix64::new(seed0 + rep as u64);
        let x = ar1(&mut rng, n, rho_x);
        let e = ar1(&mut rng, n, rho_e);
        let xm: Matrix = x.iter().map(|v| vec![1.0, *v]).collect();
        let y: Vec<f64> = x
            .iter()
            .zip(&e)
            .map(|(xv, ev)| beta[0] + beta[1] * xv + 0.3 * ev)
            .collect();
        let (b, ui) = linear_least_squares(&xm, &y, &iid()).unwrap();
        let (b2, uh) = linear_least_squares(&xm, &y, &hac()).unwrap();
        assert_eq!(b, b2);
        assert_eq!(uh.bandwidths.len(), 1);
        for j in 0..2 {
            let (lo, hi) = ui.intervals[j].unwrap();
            c.iid[j] += (lo <= beta[j] && beta[j] <= hi) as usize;
            let (lo, hi) = uh.intervals[j].unwrap();
            c.hac[j] += (lo <= beta[j] && beta[j] <= hi) as usize;
            c.var_iid[j] += ui.covariance[j][j] / reps as f64;
            c.var_hac[j] += uh.covariance[j][j] / reps as f64;
            c.est[j].push(b[j]);
        }
    }
    c
}

fn mc_var(v: &[f64]) -> f64 {
    let m = v.iter().sum::<f64>() / v.len() as f64;
    v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64
}

#[test]
fn ar1_errors_iid_under_covers_hac_covers() {
    let c = regression_coverage(2000, 0.7, 0.7, 400, 71_000);
    let r = c.reps as f64;
    for j in 0..2 {
        let (ci, ch) = (c.iid[j] as f64 / r, c.hac[j] as f64 / r);
        let v = mc_var(&c.est[j]);
        println!(
            "beta{j}: coverage iid {ci:.3} hac {ch:.3}; variance MC {v:.3e}, mean iid {:.3e}, mean hac {:.3e}",
            c.var_iid[j], c.var_hac[j]
        );
        assert!((0.92..=0.98).contains(&ch), "beta{j}: HAC coverage {ch}");
        assert!(ci < 0.85, "beta{j}: iid coverage {ci} should fall short");
        // The HAC variance is close to the Monte-Carlo one (Bartlett is biased low by
        // O(1/S), about 10 % here; the Monte-Carlo variance of 400 draws has a 7 % standard
        // error); the iid variance is far below.
        assert!(
            (0.7..=1.15).contains(&(c.var_hac[j] / v)),
            "beta{j}: HAC/MC variance {}",
            c.var_hac[j] / v
        );
        assert!(
            c.var_iid[j] / v < 0.6,
            "beta{j}: iid/MC {}",
            c.var_iid[j] / v
        );
    }
    // The intercept's true variance in closed form (the regressor is nearly orthogonal to
    // the constant): 0.3² Var(ē) of the AR(1) errors, against which the Monte-Carlo
    // variance of β̂₀ agrees.
    let truth0 = 0.09 * var_mean_ar1(2000, 0.7);
    let v0 = mc_var(&c.est[0]);
    assert!(
        (v0 / truth0 - 1.0).abs() < 0.2,
        "MC {v0} closed form {truth0}"
    );
    assert!(
        (c.var_hac[0] / truth0 - 1.0).abs() < 0.15,
        "HAC {} closed form {truth0}",
        c.var_hac[0]
    );
}

#[test]
fn hac_variance_of_a_mean_matches_the_closed_form() {
    // Intercept-only regression: β̂ = ē, Var(ē) known exactly. Averaged over replications,
    // the HAC variance approaches it; the iid variance is (1 − ρ)/(1 + ρ) of it.
    let (n, rho, reps) = (4000, 0.8, 200);
    let truth = var_mean_ar1(n, rho);
    let (mut vh, mut vi) = (0.0, 0.0);
    let mut inside = 0;
    for rep in 0..reps {
        let mut rng = SplitMix64::new(5_000 + rep);
        let e = ar1(&mut rng, n, rho);
        let xm: Matrix = vec![vec![1.0]; n];
        let (_, uh) = linear_least_squares(&xm, &e, &hac()).unwrap();
        let (_, ui) = linear_least_squares(&xm, &e, &iid()).unwrap();
        vh += uh.covariance[0][0] / reps as f64;
        vi += ui.covariance[0][0] / reps as f64;
        let (lo, hi) = uh.intervals[0].unwrap();
        inside += (lo <= 0.0 && 0.0 <= hi) as usize;
    }
    println!(
        "closed form {truth:.4e}; mean HAC {vh:.4e}; mean iid {vi:.4e}; HAC coverage {}",
        inside as f64 / reps as f64
    );
    assert!((vh / truth - 1.0).abs() < 0.15, "HAC {vh} vs {truth}");
    let iid_ratio = vi / truth;
    let expect = (1.0 - rho) / (1.0 + rho);
    assert!(
        (iid_ratio / expect - 1.0).abs() < 0.1,
        "iid ratio {iid_ratio}"
    );
    assert!(inside as f64 / reps as f64 >= 0.9);
}

#[test]
fn white_errors_hac_agrees_with_iid() {
    let c = regression_coverage(1000, 0.5, 0.0, 400, 91_000);
    let r = c.reps as f64;
    for j in 0..2 {
        let (ci, ch) = (c.iid[j] as f64 / r, c.hac[j] as f64 / r);
        println!("beta{j}: coverage iid {ci:.3} hac {ch:.3}");
        assert!((0.92..=0.98).contains(&ci), "iid {ci}");
        assert!((0.92..=0.98).contains(&ch), "hac {ch}");
        let ratio = c.var_hac[j] / c.var_iid[j];
        assert!((0.9..=1.05).contains(&ratio), "beta{j}: HAC/iid {ratio}");
    }
}

#[test]
fn fixed_bandwidth_one_is_the_white_estimator() {
    // S = 1: no lags, Ω = Σ g_t g_tᵀ; with J = [1, t] and heteroskedastic residuals the
    // sandwich (JᵀJ)⁻¹ Ω (JᵀJ)⁻¹ is computed here by hand.
    let n = 50;
    let jac: Matrix = (0..n).map(|t| vec![1.0, t as f64 / 10.0]).collect();
    let mut rng = SplitMix64::new(3);
    let r: Vec<f64> = (0..n)
        .map(|t| rng.normal() * (1.0 + t as f64 / 10.0))
        .collect();
    let cfg = CovarianceConfig {
        kind: CovarianceKind::Hac {
            bandwidth: Bandwidth::Fixed(1.0),
        },
        ..CovarianceConfig::default()
    };
    let u = parameter_uncertainty(&[0.0, 0.0], &jac, &r, &cfg).unwrap();
    let (mut a, mut om) = ([[0.0; 2]; 2], [[0.0; 2]; 2]);
    for (row, rt) in jac.iter().zip(&r) {
        for p in 0..2 {
            for q in 0..2 {
                a[p][q] += row[p] * row[q];
                om[p][q] += row[p] * row[q] * rt * rt;
            }
        }
    }
    let det = a[0][0] * a[1][1] - a[0][1] * a[1][0];
    let ai = [
        [a[1][1] / det, -a[0][1] / det],
        [-a[1][0] / det, a[0][0] / det],
    ];
    let c = n as f64 / (n - 2) as f64;
    for p in 0..2 {
        for q in 0..2 {
            let mut v = 0.0;
            for s in 0..2 {
                for t in 0..2 {
                    v += ai[p][s] * om[s][t] * ai[t][q];
                }
            }
            let got = u.covariance[p][q];
            assert!(
                (got - c * v).abs() <= 1e-9 * (c * v).abs().max(1e-12),
                "{p}{q}: {got} vs {}",
                c * v
            );
        }
    }
    assert_eq!(u.bandwidths, vec![1.0]);
}

#[test]
fn blocks_stop_lags_at_boundaries_and_groups_add_scores() {
    // Two series, each a constant level (+1 then −1) on a constant regressor: a lag across
    // the boundary would mix them. Within each block the scores are fully correlated, so
    // with S = 4 the long-run variance is Σ_b [T_b + 2 Σ_{l=1..3} (1 − l/4)(T_b − l)].
    let n = 40;
    let jac: Matrix = vec![vec![1.0]; 2 * n];
    let r: Vec<f64> = (0..2 * n).map(|t| if t < n { 1.0 } else { -1.0 }).collect();
    let fixed = |blocks: Vec<ResidualBlock>| CovarianceConfig {
        kind: CovarianceKind::Hac {
            bandwidth: Bandwidth::Fixed(4.0),
        },
        blocks,
        ..CovarianceConfig::default()
    };
    let two = vec![
        ResidualBlock { len: n, group: 0 },
        ResidualBlock { len: n, group: 1 },
    ];
    let u = parameter_uncertainty(&[0.0], &jac, &r, &fixed(two)).unwrap();
    let per_block: f64 = n as f64
        + 2.0
            * (1..4)
                .map(|l| (1.0 - l as f64 / 4.0) * (n - l) as f64)
                .sum::<f64>();
    let c = (2 * n) as f64 / (2 * n - 1) as f64;
    let expect = c * 2.0 * per_block / (2.0 * n as f64).powi(2);
    assert!(
        (u.covariance[0][0] - expect).abs() < 1e-12,
        "{} vs {expect}",
        u.covariance[0][0]
    );
    // One series: the lags across the boundary (−1 · +1) lower it.
    let one = parameter_uncertainty(&[0.0], &jac, &r, &fixed(Vec::new())).unwrap();
    assert!(one.covariance[0][0] < u.covariance[0][0]);
    // The two blocks in one group: scores +1 and −1 cancel sample by sample.
    let same = vec![
        ResidualBlock { len: n, group: 7 },
        ResidualBlock { len: n, group: 7 },
    ];
    let g = parameter_uncertainty(&[0.0], &jac, &r, &fixed(same)).unwrap();
    assert!(g.covariance[0][0].abs() < 1e-15);
    assert_eq!(g.bandwidths.len(), 1);
    // A shorter block of a group is aligned at the end: the first block is +1 for 10
    // samples then +2 for 30, the second −2 for 30; aligned at the end only the ten +1 stay
    // and S = 1 leaves Ω = 10 (aligned at the start it would be 10·1 + 10·4 = 50).
    let jac2: Matrix = vec![vec![1.0]; 70];
    let r2: Vec<f64> = (0..70)
        .map(|t| match t {
            0..10 => 1.0,
            10..40 => 2.0,
            _ => -2.0,
        })
        .collect();
    let mut cfg = fixed(vec![
        ResidualBlock { len: 40, group: 3 },
        ResidualBlock { len: 30, group: 3 },
    ]);
    cfg.kind = CovarianceKind::Hac {
        bandwidth: Bandwidth::Fixed(1.0),
    };
    let a = parameter_uncertainty(&[0.0], &jac2, &r2, &cfg).unwrap();
    let expect = 70.0 / 69.0 * 10.0 / (70.0f64 * 70.0);
    assert!(
        (a.covariance[0][0] - expect).abs() < 1e-15,
        "{}",
        a.covariance[0][0]
    );
}

#[test]
fn rank_deficiency_is_kept_under_hac() {
    let n = 200;
    let mut rng = SplitMix64::new(11);
    let e = ar1(&mut rng, n, 0.5);
    let jac: Matrix = (0..n)
        .map(|t| {
            let a = (t as f64 * 0.1).sin();
            vec![1.0, a, 2.0 * a]
        })
        .collect();
    let u = parameter_uncertainty(&[1.0, 1.0, 1.0], &jac, &e, &hac()).unwrap();
    assert_eq!(u.rank, 2);
    assert_eq!(u.identifiable, vec![true, false, false]);
    assert!(u.intervals[0].is_some() && u.intervals[1].is_none());
    assert!(u.std_err[0].unwrap() > 0.0);
}

#[test]
fn bad_blocks_and_bandwidths_are_clear_errors() {
    let jac: Matrix = vec![vec![1.0]; 10];
    let r = vec![0.1; 10];
    let mut cfg = CovarianceConfig::hac(vec![ResidualBlock { len: 9, group: 0 }]);
    assert!(matches!(
        parameter_uncertainty(&[0.0], &jac, &r, &cfg),
        Err(IdentifyError::Shape {
            expected: 10,
            got: 9,
            ..
        })
    ));
    cfg.blocks.clear();
    cfg.kind = CovarianceKind::Hac {
        bandwidth: Bandwidth::Fixed(f64::NAN),
    };
    assert!(matches!(
        parameter_uncertainty(&[0.0], &jac, &r, &cfg),
        Err(IdentifyError::InvalidSetting { .. })
    ));
    // Blocks that do not cover the residuals are refused by the iid estimator too.
    let bad = CovarianceConfig {
        blocks: vec![ResidualBlock { len: 3, group: 0 }],
        ..CovarianceConfig::default()
    };
    assert!(matches!(
        parameter_uncertainty(&[0.0], &jac, &r, &bad),
        Err(IdentifyError::Shape { .. })
    ));
}
