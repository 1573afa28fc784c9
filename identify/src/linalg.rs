//! Small dense linear algebra on row-major `Vec<Vec<f64>>` (the layout argmin-math's `vec`
//! backend uses for Jacobians). Problems here have a few dozen parameters at most, so plain
//! loops are fast enough and keep the crate free of a second matrix library.

/// Row-major dense matrix: `m[row][col]`.
pub type Matrix = Vec<Vec<f64>>;

/// Singular value decomposition `A = U diag(s) Vᵀ` of an `m × n` matrix with `m ≥ n`
/// (thin: `U` is `m × n`, `V` is `n × n`), singular values sorted descending.
#[derive(Debug, Clone)]
pub struct Svd {
    /// Left singular vectors, `m × n` (columns).
    pub u: Matrix,
    /// Singular values, descending.
    pub s: Vec<f64>,
    /// Right singular vectors, `n × n`; column `j` pairs with `s[j]`.
    pub v: Matrix,
}

/// One-sided Jacobi SVD (Hestenes 1958; Demmel & Veselić 1992): accurate to working
/// precision for small singular values, which is what identifiability decisions need.
/// For `m < n` the matrix is padded with zero rows.
pub fn svd(a: &[Vec<f64>]) -> Svd {
    let n = a.first().map_or(0, |r| r.len());
    let m = a.len().max(n);
    // Work on columns: w[j] is column j of A (padded).
    let mut w: Vec<Vec<f64>> = (0..n)
        .map(|j| {
            (0..m)
                .map(|i| if i < a.len() { a[i][j] } else { 0.0 })
                .collect()
        })
        .collect();
    let mut v: Matrix = (0..n)
        .map(|i| (0..n).map(|j| if i == j { 1.0 } else { 0.0 }).collect())
        .collect();
    for _sweep in 0..80 {
        let mut rotated = false;
        for p in 0..n {
            for q in (p + 1)..n {
                let alpha: f64 = w[p].iter().map(|x| x * x).sum();
                let beta: f64 = w[q].iter().map(|x| x * x).sum();
                let gamma: f64 = w[p].iter().zip(&w[q]).map(|(x, y)| x * y).sum();
                if gamma == 0.0 || gamma.abs() <= 1e-15 * (alpha * beta).sqrt() {
                    continue;
                }
                rotated = true;
                let zeta = (beta - alpha) / (2.0 * gamma);
                let t = zeta.signum() / (zeta.abs() + (1.0 + zeta * zeta).sqrt());
                let t = if zeta == 0.0 { 1.0 } else { t };
                let c = 1.0 / (1.0 + t * t).sqrt();
                let s = c * t;
                for i in 0..m {
                    let (xp, xq) = (w[p][i], w[q][i]);
                    w[p][i] = c * xp - s * xq;
                    w[q][i] = s * xp + c * xq;
                }
                for row in v.iter_mut() {
                    let (xp, xq) = (row[p], row[q]);
                    row[p] = c * xp - s * xq;
                    row[q] = s * xp + c * xq;
                }
            }
        }
        if !rotated {
            break;
        }
    }
    let norms: Vec<f64> = w
        .iter()
        .map(|c| c.iter().map(|x| x * x).sum::<f64>().sqrt())
        .collect();
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&i, &j| norms[j].total_cmp(&norms[i]));
    let s: Vec<f64> = order.iter().map(|&j| norms[j]).collect();
    let rows = a.len().max(n);
    let u: Matrix = (0..rows)
        .map(|i| {
            order
                .iter()
                .map(|&j| {
                    if norms[j] > 0.0 {
                        w[j][i] / norms[j]
                    } else {
                        0.0
                    }
                })
                .collect()
        })
        .collect();
    let v: Matrix = (0..n)
        .map(|i| order.iter().map(|&j| v[i][j]).collect())
        .collect();
    Svd { u, s, v }
}

/// Singular values (descending) and right singular vectors of a tall `m × n` matrix, for
/// the uses that need no `U` (rank, null-space shares, `(AᵀA)⁺`). For `m > 2n` the matrix is
/// first reduced to its `n × n` triangular factor `R` by Householder QR (`A = QR`, the same
/// singular values and `V`), and [`svd`] runs on `R`: O(m n²) once instead of Jacobi
/// sweeps over `m`-long columns (QR-preconditioned Jacobi, Drmač & Veselić 2008, which
/// keeps the small singular values accurate).
pub fn svd_sv(a: &[Vec<f64>]) -> (Vec<f64>, Matrix) {
    let n = a.first().map_or(0, |r| r.len());
    let m = a.len();
    if m <= 2 * n {
        let d = svd(a);
        return (d.s, d.v);
    }
    // Columns of A.
    let mut w: Vec<Vec<f64>> = (0..n).map(|j| a.iter().map(|r| r[j]).collect()).collect();
    for j in 0..n {
        let norm = w[j][j..].iter().map(|x| x * x).sum::<f64>().sqrt();
        if norm == 0.0 {
            continue;
        }
        let alpha = if w[j][j] > 0.0 { -norm } else { norm };
        // Householder vector v = x − α e₁ (stored in place of column j below the diagonal).
        let mut v: Vec<f64> = w[j][j..].to_vec();
        v[0] -= alpha;
        let vv: f64 = v.iter().map(|x| x * x).sum();
        if vv == 0.0 {
            continue;
        }
        w[j][j] = alpha;
        for x in w[j][j + 1..].iter_mut() {
            *x = 0.0;
        }
        for col in w.iter_mut().skip(j + 1) {
            let dot: f64 = col[j..].iter().zip(&v).map(|(x, y)| x * y).sum();
            let f = 2.0 * dot / vv;
            for (x, y) in col[j..].iter_mut().zip(&v) {
                *x -= f * y;
            }
        }
    }
    let r: Matrix = (0..n)
        .map(|i| (0..n).map(|j| if i <= j { w[j][i] } else { 0.0 }).collect())
        .collect();
    let d = svd(&r);
    (d.s, d.v)
}

/// Solves the symmetric positive definite system `A x = b` by Cholesky; `None` if `A` is
/// not numerically positive definite.
pub fn cholesky_solve(a: &[Vec<f64>], b: &[f64]) -> Option<Vec<f64>> {
    let n = b.len();
    let mut l = vec![vec![0.0; n]; n];
    for i in 0..n {
        for j in 0..=i {
            let mut sum = a[i][j];
            for k in 0..j {
                sum -= l[i][k] * l[j][k];
            }
            if i == j {
                if sum <= 0.0 || !sum.is_finite() {
                    return None;
                }
                l[i][i] = sum.sqrt();
            } else {
                l[i][j] = sum / l[j][j];
            }
        }
    }
    let mut y = vec![0.0; n];
    for i in 0..n {
        let s: f64 = (0..i).map(|k| l[i][k] * y[k]).sum();
        y[i] = (b[i] - s) / l[i][i];
    }
    let mut x = vec![0.0; n];
    for i in (0..n).rev() {
        let s: f64 = ((i + 1)..n).map(|k| l[k][i] * x[k]).sum();
        x[i] = (y[i] - s) / l[i][i];
    }
    Some(x)
}

/// `Aᵀ A` of a row-major matrix.
pub fn gram(a: &[Vec<f64>]) -> Matrix {
    let n = a.first().map_or(0, |r| r.len());
    let mut g = vec![vec![0.0; n]; n];
    for row in a {
        for i in 0..n {
            let ri = row[i];
            if ri == 0.0 {
                continue;
            }
            for j in i..n {
                g[i][j] += ri * row[j];
            }
        }
    }
    for i in 0..n {
        for j in 0..i {
            g[i][j] = g[j][i];
        }
    }
    g
}

/// `Aᵀ b`.
pub fn at_b(a: &[Vec<f64>], b: &[f64]) -> Vec<f64> {
    let n = a.first().map_or(0, |r| r.len());
    let mut out = vec![0.0; n];
    for (row, &bi) in a.iter().zip(b) {
        for (o, &x) in out.iter_mut().zip(row) {
            *o += x * bi;
        }
    }
    out
}

/// Euclidean norm.
pub fn norm2(x: &[f64]) -> f64 {
    x.iter().map(|v| v * v).sum::<f64>().sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SplitMix64;

    #[test]
    fn svd_reconstructs_and_is_orthogonal() {
        let mut rng = SplitMix64::new(3);
        for (m, n) in [(7, 4), (5, 5), (3, 5), (30, 6)] {
            let a: Matrix = (0..m).map(|_| rng.normal_vec(n, 1.0)).collect();
            let d = svd(&a);
            for i in 0..m {
                for j in 0..n {
                    let r: f64 = (0..n).map(|k| d.u[i][k] * d.s[k] * d.v[j][k]).sum();
                    assert!((r - a[i][j]).abs() < 1e-12, "{m}x{n} [{i}][{j}]");
                }
            }
            for p in 0..n {
                for q in 0..n {
                    let vv: f64 = (0..n).map(|i| d.v[i][p] * d.v[i][q]).sum();
                    assert!((vv - f64::from(p == q)).abs() < 1e-12);
                }
            }
            assert!(d.s.windows(2).all(|w| w[0] >= w[1]));
        }
    }

    /// The QR-reduced path gives the singular values and the right subspaces of the
    /// direct Jacobi SVD, for well-conditioned, badly scaled and rank-deficient columns.
    #[test]
    fn svd_sv_matches_svd_on_tall_matrices() {
        let mut rng = SplitMix64::new(11);
        for (m, n, case) in [(200, 6, 0), (500, 12, 1), (300, 5, 2), (40, 6, 0)] {
            let mut a: Matrix = (0..m).map(|_| rng.normal_vec(n, 1.0)).collect();
            for row in a.iter_mut() {
                match case {
                    1 => row[3] *= 1e-7,
                    2 => row[2] = row[0] + row[1],
                    _ => {}
                }
            }
            let d = svd(&a);
            let (s, v) = svd_sv(&a);
            let smax = d.s[0];
            for k in 0..n {
                assert!((s[k] - d.s[k]).abs() <= 1e-10 * smax, "{m}x{n} s[{k}]");
            }
            // The projector onto each well-separated singular vector agrees (signs aside).
            for k in 0..n {
                if d.s[k] < 1e-8 * smax {
                    continue;
                }
                for i in 0..n {
                    for j in 0..n {
                        let p1 = d.v[i][k] * d.v[j][k];
                        let p2 = v[i][k] * v[j][k];
                        assert!((p1 - p2).abs() < 1e-8, "{m}x{n} v[{k}]");
                    }
                }
            }
        }
    }

    #[test]
    fn svd_finds_exact_rank_deficiency() {
        // Column 2 = column 0 + column 1.
        let a: Matrix = (0..10)
            .map(|i| {
                let x = i as f64;
                vec![x, x * x, x + x * x]
            })
            .collect();
        let d = svd(&a);
        assert!(d.s[2] < 1e-12 * d.s[0], "{:?}", d.s);
        // Null vector is ∝ (1, 1, -1).
        let nv: Vec<f64> = (0..3).map(|i| d.v[i][2]).collect();
        let k = nv[0];
        assert!(
            (nv[1] - k).abs() < 1e-9 && (nv[2] + k).abs() < 1e-9,
            "{nv:?}"
        );
    }

    #[test]
    fn cholesky_matches_known_solution() {
        let a = vec![
            vec![4.0, 2.0, 0.4],
            vec![2.0, 5.0, 1.0],
            vec![0.4, 1.0, 3.0],
        ];
        let x_true = [1.0, -2.0, 0.5];
        let b: Vec<f64> = a
            .iter()
            .map(|r| r.iter().zip(&x_true).map(|(p, q)| p * q).sum())
            .collect();
        let x = cholesky_solve(&a, &b).unwrap();
        for (p, q) in x.iter().zip(&x_true) {
            assert!((p - q).abs() < 1e-12);
        }
        assert!(cholesky_solve(&[vec![1.0, 2.0], vec![2.0, 1.0]], &[1.0, 1.0]).is_none());
    }
}
