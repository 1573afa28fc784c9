//! Small dense kernels on row-major flat arrays: the matrix exponential (scaling and squaring
//! with Padé approximants, Higham 2005, "The scaling and squaring method for the matrix
//! exponential revisited", SIAM J. Matrix Anal. Appl. 26(4)) and zero-order-hold
//! discretisation through the exponential of the augmented matrix `[[A, B], [0, 0]]`
//! (Eq. 8 of the seed paper: `Φ = e^{AT}`, `Γ = ∫₀ᵀ e^{Aη} dη B`).

use nalgebra::DMatrix;

/// Row-major product `c = a b` of n×n matrices.
#[inline]
pub fn matmul(a: &[f64], b: &[f64], c: &mut [f64], n: usize) {
    c[..n * n].iter_mut().for_each(|v| *v = 0.0);
    for i in 0..n {
        for k in 0..n {
            let aik = a[i * n + k];
            if aik == 0.0 {
                continue;
            }
            let brow = &b[k * n..k * n + n];
            let crow = &mut c[i * n..i * n + n];
            for (cv, bv) in crow.iter_mut().zip(brow) {
                *cv += aik * bv;
            }
        }
    }
}

fn norm1(a: &[f64], n: usize) -> f64 {
    (0..n)
        .map(|j| (0..n).map(|i| a[i * n + j].abs()).sum::<f64>())
        .fold(0.0, f64::max)
}

/// Solves `a x = b` in place for an n×n `a` and n×m `b` (row-major), partial pivoting.
/// Returns false when `a` is singular.
pub fn solve_in_place(a: &mut [f64], b: &mut [f64], n: usize, m: usize) -> bool {
    for c in 0..n {
        let mut p = c;
        for r in c + 1..n {
            if a[r * n + c].abs() > a[p * n + c].abs() {
                p = r;
            }
        }
        if a[p * n + c] == 0.0 || !a[p * n + c].is_finite() {
            return false;
        }
        if p != c {
            for k in 0..n {
                a.swap(p * n + k, c * n + k);
            }
            for k in 0..m {
                b.swap(p * m + k, c * m + k);
            }
        }
        let piv = a[c * n + c];
        for r in c + 1..n {
            let f = a[r * n + c] / piv;
            if f == 0.0 {
                continue;
            }
            for k in c..n {
                a[r * n + k] -= f * a[c * n + k];
            }
            for k in 0..m {
                b[r * m + k] -= f * b[c * m + k];
            }
        }
    }
    for c in (0..n).rev() {
        let piv = a[c * n + c];
        for k in 0..m {
            let mut s = b[c * m + k];
            for j in c + 1..n {
                s -= a[c * n + j] * b[j * m + k];
            }
            b[c * m + k] = s / piv;
        }
    }
    true
}

const B3: [f64; 4] = [120.0, 60.0, 12.0, 1.0];
const B5: [f64; 6] = [30240.0, 15120.0, 3360.0, 420.0, 30.0, 1.0];
const B7: [f64; 8] = [
    17297280.0, 8648640.0, 1995840.0, 277200.0, 25200.0, 1512.0, 56.0, 1.0,
];
const B9: [f64; 10] = [
    17643225600.0,
    8821612800.0,
    2075673600.0,
    302702400.0,
    30270240.0,
    2162160.0,
    110880.0,
    3960.0,
    90.0,
    1.0,
];
const B13: [f64; 14] = [
    64764752532480000.0,
    32382376266240000.0,
    7771770303897600.0,
    1187353796428800.0,
    129060195264000.0,
    10559470521600.0,
    670442572800.0,
    33522128640.0,
    1323241920.0,
    40840800.0,
    960960.0,
    16380.0,
    182.0,
    1.0,
];
#[allow(clippy::excessive_precision)] // Higham's published values, verbatim.
const THETA: [f64; 5] = [
    1.495585217958292e-2,
    2.539398330063230e-1,
    9.504178996162932e-1,
    2.097847961257068,
    5.371920351148152,
];

/// `e^A` of an n×n row-major matrix (scaling and squaring, Padé degree 3–13 chosen by ‖A‖₁).
pub fn expm(a: &[f64], n: usize) -> Vec<f64> {
    let nn = n * n;
    let nrm = norm1(a, n);
    let mut s = 0i32;
    let mut a_s = a.to_vec();
    let deg = if nrm <= THETA[0] {
        3
    } else if nrm <= THETA[1] {
        5
    } else if nrm <= THETA[2] {
        7
    } else if nrm <= THETA[3] {
        9
    } else {
        if nrm > THETA[4] {
            s = (nrm / THETA[4]).log2().ceil() as i32;
            let f = 0.5f64.powi(s);
            a_s.iter_mut().for_each(|v| *v *= f);
        }
        13
    };
    let a = &a_s[..];
    let mut a2 = vec![0.0; nn];
    matmul(a, a, &mut a2, n);
    let mut u_inner = vec![0.0; nn];
    let mut v = vec![0.0; nn];
    let eye = |m: &mut [f64], c: f64| {
        for i in 0..n {
            m[i * n + i] += c;
        }
    };
    if deg < 13 {
        let b: &[f64] = match deg {
            3 => &B3,
            5 => &B5,
            7 => &B7,
            _ => &B9,
        };
        // Powers A², A⁴, ... up to A^(deg−1).
        let mut pw = vec![a2.clone()];
        while pw.len() < (deg - 1) / 2 {
            let mut next = vec![0.0; nn];
            matmul(pw.last().unwrap(), &a2, &mut next, n);
            pw.push(next);
        }
        eye(&mut u_inner, b[1]);
        eye(&mut v, b[0]);
        for (k, p) in pw.iter().enumerate() {
            let (bo, be) = (b[2 * k + 3], b[2 * k + 2]);
            for i in 0..nn {
                u_inner[i] += bo * p[i];
                v[i] += be * p[i];
            }
        }
    } else {
        let b = &B13;
        let mut a4 = vec![0.0; nn];
        matmul(&a2, &a2, &mut a4, n);
        let mut a6 = vec![0.0; nn];
        matmul(&a4, &a2, &mut a6, n);
        let mut t = vec![0.0; nn];
        for i in 0..nn {
            t[i] = b[13] * a6[i] + b[11] * a4[i] + b[9] * a2[i];
        }
        matmul(&a6, &t, &mut u_inner, n);
        for i in 0..nn {
            u_inner[i] += b[7] * a6[i] + b[5] * a4[i] + b[3] * a2[i];
            t[i] = b[12] * a6[i] + b[10] * a4[i] + b[8] * a2[i];
        }
        eye(&mut u_inner, b[1]);
        matmul(&a6, &t, &mut v, n);
        for i in 0..nn {
            v[i] += b[6] * a6[i] + b[4] * a4[i] + b[2] * a2[i];
        }
        eye(&mut v, b[0]);
    }
    let mut u = vec![0.0; nn];
    matmul(a, &u_inner, &mut u, n);
    // (V − U) R = (V + U)
    let mut lhs: Vec<f64> = v.iter().zip(&u).map(|(v, u)| v - u).collect();
    let mut r: Vec<f64> = v.iter().zip(&u).map(|(v, u)| v + u).collect();
    let ok = solve_in_place(&mut lhs, &mut r, n, n);
    debug_assert!(ok, "Padé denominator singular");
    let mut tmp = vec![0.0; nn];
    for _ in 0..s {
        matmul(&r, &r, &mut tmp, n);
        std::mem::swap(&mut r, &mut tmp);
    }
    r
}

/// Zero-order-hold discretisation of `ẋ = A x + B u` over `t_s` seconds: `(Φ, Γ)` with
/// `Φ = e^{A t_s}` (n×n) and `Γ = ∫₀^{t_s} e^{Aη} dη B` (n×m), from the exponential of
/// `[[A, B], [0, 0]] t_s`. Inputs and outputs are row-major flat arrays.
pub fn zoh(a: &[f64], b: &[f64], n: usize, m: usize, t_s: f64) -> (Vec<f64>, Vec<f64>) {
    let na = n + m;
    let mut aug = vec![0.0; na * na];
    for i in 0..n {
        for j in 0..n {
            aug[i * na + j] = a[i * n + j] * t_s;
        }
        for j in 0..m {
            aug[i * na + n + j] = b[i * m + j] * t_s;
        }
    }
    let e = expm(&aug, na);
    let mut phi = vec![0.0; n * n];
    let mut gam = vec![0.0; n * m];
    for i in 0..n {
        phi[i * n..i * n + n].copy_from_slice(&e[i * na..i * na + n]);
        gam[i * m..i * m + m].copy_from_slice(&e[i * na + n..i * na + n + m]);
    }
    (phi, gam)
}

/// Row-major flat copy of a nalgebra matrix.
pub fn to_flat(m: &DMatrix<f64>) -> Vec<f64> {
    let mut v = Vec::with_capacity(m.len());
    for i in 0..m.nrows() {
        for j in 0..m.ncols() {
            v.push(m[(i, j)]);
        }
    }
    v
}

/// nalgebra matrix from a row-major flat array.
pub fn from_flat(v: &[f64], rows: usize, cols: usize) -> DMatrix<f64> {
    DMatrix::from_row_slice(rows, cols, v)
}

/// Rows of a nalgebra matrix as nested vectors (for JSON).
pub fn to_rows(m: &DMatrix<f64>) -> Vec<Vec<f64>> {
    (0..m.nrows())
        .map(|i| (0..m.ncols()).map(|j| m[(i, j)]).collect())
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn expm_of_rotation_generator_is_rotation() {
        for &w in &[1e-3, 0.3, 2.0, 40.0, 1e4] {
            let e = expm(&[0.0, w, -w, 0.0], 2);
            let (s, c) = w.sin_cos();
            let err = (e[0] - c).abs() + (e[1] - s).abs() + (e[2] + s).abs() + (e[3] - c).abs();
            assert!(err < 1e-12 * (1.0 + w), "w={w} err={err}");
        }
    }

    #[test]
    fn expm_of_nilpotent_and_diagonal() {
        let e = expm(&[0.0, 3.0, 0.0, 0.0], 2);
        assert_eq!(e, vec![1.0, 3.0, 0.0, 1.0]);
        let e = expm(&[-20.0, 0.0, 0.0, 7.5], 2);
        assert!((e[0] - (-20f64).exp()).abs() < 1e-20);
        assert!((e[3] / 7.5f64.exp() - 1.0).abs() < 1e-14);
    }

    #[test]
    fn zoh_of_integrator_chain() {
        // ẍ = u: Φ = [[1, T], [0, 1]], Γ = [T²/2, T].
        let t = 0.01;
        let (phi, gam) = zoh(&[0.0, 1.0, 0.0, 0.0], &[0.0, 1.0], 2, 1, t);
        assert!((phi[1] - t).abs() < 1e-16 && (phi[0] - 1.0).abs() < 1e-16);
        assert!((gam[0] - t * t / 2.0).abs() < 1e-18 && (gam[1] - t).abs() < 1e-16);
    }
}
