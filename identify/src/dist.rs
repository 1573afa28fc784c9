//! Distribution functions the statistics need: normal, Student t and χ² CDFs and quantiles.
//!
//! Incomplete gamma and beta functions by series and continued fractions (Press et al.,
//! *Numerical Recipes*, 3rd ed., §6.2 and §6.4), `ln Γ` by Lanczos (g = 7, n = 9). Quantiles
//! invert the CDFs by bisection to full double precision of the argument, which is ample for
//! confidence levels.

/// `ln Γ(x)` for `x > 0` (Lanczos approximation, relative error below 1e-14).
pub fn ln_gamma(x: f64) -> f64 {
    const G: f64 = 7.0;
    const C: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        // Reflection: Γ(x) Γ(1 − x) = π / sin(πx).
        return (std::f64::consts::PI / (std::f64::consts::PI * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let mut a = C[0];
    let t = x + G + 0.5;
    for (i, c) in C.iter().enumerate().skip(1) {
        a += c / (x + i as f64);
    }
    0.5 * (std::f64::consts::TAU).ln() + (x + 0.5) * t.ln() - t + a.ln()
}

/// Regularized lower incomplete gamma `P(a, x)`.
pub fn gamma_p(a: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    let gln = ln_gamma(a);
    if x < a + 1.0 {
        // Series.
        let mut ap = a;
        let mut sum = 1.0 / a;
        let mut del = sum;
        for _ in 0..1000 {
            ap += 1.0;
            del *= x / ap;
            sum += del;
            if del.abs() < sum.abs() * 1e-16 {
                break;
            }
        }
        (sum.ln() - x + a * x.ln() - gln).exp()
    } else {
        1.0 - gamma_q_cf(a, x, gln)
    }
}

/// Upper incomplete gamma `Q(a, x)` by Lentz's continued fraction (x ≥ a + 1).
fn gamma_q_cf(a: f64, x: f64, gln: f64) -> f64 {
    let tiny = 1e-300;
    let mut b = x + 1.0 - a;
    let mut c = 1.0 / tiny;
    let mut d = 1.0 / b;
    let mut h = d;
    for i in 1..1000 {
        let an = -(i as f64) * (i as f64 - a);
        b += 2.0;
        d = an * d + b;
        if d.abs() < tiny {
            d = tiny;
        }
        c = b + an / c;
        if c.abs() < tiny {
            c = tiny;
        }
        d = 1.0 / d;
        let del = d * c;
        h *= del;
        if (del - 1.0).abs() < 1e-16 {
            break;
        }
    }
    (-x + a * x.ln() - gln).exp() * h
}

/// Regularized incomplete beta `I_x(a, b)`.
pub fn beta_i(a: f64, b: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    if x >= 1.0 {
        return 1.0;
    }
    let lbt = ln_gamma(a + b) - ln_gamma(a) - ln_gamma(b) + a * x.ln() + b * (1.0 - x).ln();
    if x < (a + 1.0) / (a + b + 2.0) {
        (lbt).exp() * beta_cf(a, b, x) / a
    } else {
        1.0 - (lbt).exp() * beta_cf(b, a, 1.0 - x) / b
    }
}

fn beta_cf(a: f64, b: f64, x: f64) -> f64 {
    let tiny = 1e-300;
    let (qab, qap, qam) = (a + b, a + 1.0, a - 1.0);
    let mut c = 1.0;
    let mut d = 1.0 - qab * x / qap;
    if d.abs() < tiny {
        d = tiny;
    }
    d = 1.0 / d;
    let mut h = d;
    for m in 1..1000 {
        let m = m as f64;
        let m2 = 2.0 * m;
        let aa = m * (b - m) * x / ((qam + m2) * (a + m2));
        d = 1.0 + aa * d;
        if d.abs() < tiny {
            d = tiny;
        }
        c = 1.0 + aa / c;
        if c.abs() < tiny {
            c = tiny;
        }
        d = 1.0 / d;
        h *= d * c;
        let aa = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2));
        d = 1.0 + aa * d;
        if d.abs() < tiny {
            d = tiny;
        }
        c = 1.0 + aa / c;
        if c.abs() < tiny {
            c = tiny;
        }
        d = 1.0 / d;
        let del = d * c;
        h *= del;
        if (del - 1.0).abs() < 1e-16 {
            break;
        }
    }
    h
}

/// Standard normal CDF `Φ(x)`, via `erf(x/√2) = P(½, x²/2)`.
pub fn normal_cdf(x: f64) -> f64 {
    let p = gamma_p(0.5, 0.5 * x * x);
    if x >= 0.0 {
        0.5 + 0.5 * p
    } else {
        0.5 - 0.5 * p
    }
}

/// Student t CDF with `dof` degrees of freedom.
pub fn student_t_cdf(t: f64, dof: f64) -> f64 {
    let tail = 0.5 * beta_i(0.5 * dof, 0.5, dof / (dof + t * t));
    if t >= 0.0 {
        1.0 - tail
    } else {
        tail
    }
}

/// χ² CDF with `dof` degrees of freedom.
pub fn chi2_cdf(x: f64, dof: f64) -> f64 {
    gamma_p(0.5 * dof, 0.5 * x)
}

/// Inverts a nondecreasing CDF on `[lo, hi]` by bisection.
fn invert(cdf: impl Fn(f64) -> f64, p: f64, mut lo: f64, mut hi: f64) -> f64 {
    while cdf(hi) < p {
        hi *= 2.0;
        if !hi.is_finite() {
            return f64::INFINITY;
        }
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if cdf(mid) < p {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo <= 1e-15 * hi.abs().max(1e-300) {
            break;
        }
    }
    0.5 * (lo + hi)
}

/// Standard normal quantile `Φ⁻¹(p)`, `0 < p < 1`.
pub fn normal_quantile(p: f64) -> f64 {
    if !(0.0 < p && p < 1.0) {
        return f64::NAN;
    }
    if p < 0.5 {
        return -normal_quantile(1.0 - p);
    }
    invert(normal_cdf, p, 0.0, 10.0)
}

/// Student t quantile, `0 < p < 1`, `dof > 0`.
pub fn student_t_quantile(p: f64, dof: f64) -> f64 {
    if !(0.0 < p && p < 1.0 && dof > 0.0) {
        return f64::NAN;
    }
    if p < 0.5 {
        return -student_t_quantile(1.0 - p, dof);
    }
    invert(|t| student_t_cdf(t, dof), p, 0.0, 10.0)
}

/// χ² quantile, `0 < p < 1`, `dof > 0`.
pub fn chi2_quantile(p: f64, dof: f64) -> f64 {
    if !(0.0 < p && p < 1.0 && dof > 0.0) {
        return f64::NAN;
    }
    invert(|x| chi2_cdf(x, dof), p, 0.0, dof.max(1.0) * 4.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    // Reference values: Abramowitz & Stegun Tables 26.1, 26.7, 26.8 / NIST handbook tables.
    #[test]
    fn quantiles_match_tables() {
        let close = |a: f64, b: f64, tol: f64| (a - b).abs() < tol * b.abs().max(1.0);
        assert!(close(normal_quantile(0.975), 1.959_963_985, 1e-9));
        assert!(close(normal_quantile(0.995), 2.575_829_304, 1e-9));
        assert!(close(normal_quantile(0.025), -1.959_963_985, 1e-9));
        assert!(close(student_t_quantile(0.975, 1.0), 12.706_204_74, 1e-8));
        assert!(close(student_t_quantile(0.975, 2.0), 4.302_652_73, 1e-8));
        assert!(close(student_t_quantile(0.975, 10.0), 2.228_138_85, 1e-8));
        assert!(close(student_t_quantile(0.975, 30.0), 2.042_272_46, 1e-8));
        assert!(close(student_t_quantile(0.995, 12.0), 3.054_539_59, 1e-8));
        assert!(close(student_t_quantile(0.975, 1e7), 1.959_964, 1e-6));
        assert!(close(chi2_quantile(0.99, 1.0), 6.634_896_60, 1e-8));
        assert!(close(chi2_quantile(0.99, 2.0), 9.210_340_37, 1e-8));
        assert!(close(chi2_quantile(0.99, 10.0), 23.209_251_16, 1e-8));
        assert!(close(chi2_quantile(0.95, 20.0), 31.410_432_84, 1e-8));
        assert!(close(chi2_quantile(0.99, 100.0), 135.806_723_3, 1e-8));
        assert!(close(ln_gamma(0.5), 0.5 * std::f64::consts::PI.ln(), 1e-13));
        assert!(close(ln_gamma(10.0), 362_880f64.ln(), 1e-13));
        // χ²(2) has CDF 1 − e^{−x/2}.
        for x in [0.1, 1.0, 5.0, 20.0] {
            assert!((chi2_cdf(x, 2.0) - (1.0 - (-x / 2.0f64).exp())).abs() < 1e-13);
        }
    }
}
