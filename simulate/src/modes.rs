//! Assumed modes of the pinned link with hub inertia (Eq. 1–2) and the modal integrals of Eq. 3.
//!
//! The mode shapes solve `EI y'''' = μ ω² y` with
//! `y(0) = 0`, `EI y''(0) = −I_h ω² y'(0)`, `y''(l) = 0`, `EI y'''(l) = −m_tip ω² y(l)`.
//! The root condition is the *physical* one (the hub's angular momentum balance derived from
//! the energy of Eq. 3); Eq. 2 as printed, `EI w''(0) = −I_h ẅ'(0)`, has the opposite sign, which
//! puts ω₁² near 2.2e5 instead of between the clamped-free and pinned-free values
//! (see [`RootCondition`]). The shapes are written in the well-conditioned basis
//! `{sin βx, cos βx, e^{−βx}, e^{−β(l−x)}}` so that high modes do not lose digits to
//! `cosh − sinh` cancellation, normalised so that `∫ μ y_i² dx = 1`, and signed so that
//! `y_i(l)` alternates starting negative (`y₁(l) < 0`, `y₂(l) > 0`, as in Table 2).
//!
//! Orthogonality then holds for the inner product with the hub term,
//! `∫ μ y_i y_j dx + I_h y_i'(0) y_j'(0) + m_tip y_i(l) y_j(l) = 0` (i ≠ j), which is why
//! `C_12 = ½ ∫ μ y_1 y_2 dx` is not zero.

use crate::error::{Result, SimError};
use crate::rig::{Beam, ModalTable};
use serde::{Deserialize, Serialize};

/// The sign used in the root (hub) boundary condition.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RootCondition {
    /// `EI y''(0) = −I_h ω² y'(0)` (time domain `EI w''(0) = I_h ẅ'(0)`): the physical one.
    Physical,
    /// Eq. 2 exactly as printed, `EI w''(0) = −I_h ẅ'(0)`; kept to show why it is wrong.
    AsPrinted,
}

/// One mode shape `y(x) = A₁ sin βx + A₂ cos βx + A₃ e^{−βx} + A₄ e^{−β(l−x)}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModeShape {
    /// Wavenumber β in 1/m.
    pub beta_per_m: f64,
    /// Beam length l in m.
    pub length_m: f64,
    /// Coefficients A₁..A₄ (already normalised and signed).
    pub coef: [f64; 4],
}

impl ModeShape {
    /// The k-th derivative `d^k y / dx^k` at `x` (k = 0..3).
    pub fn derivative(&self, k: u32, x: f64) -> f64 {
        let b = self.beta_per_m;
        let ph = k as f64 * std::f64::consts::FRAC_PI_2;
        let e1 = (-b * x).exp();
        let e2 = (-b * (self.length_m - x)).exp();
        let s = if k % 2 == 0 { 1.0 } else { -1.0 };
        let v = self.coef[0] * (b * x + ph).sin()
            + self.coef[1] * (b * x + ph).cos()
            + self.coef[2] * s * e1
            + self.coef[3] * e2;
        v * b.powi(k as i32)
    }
    /// y(x).
    pub fn value(&self, x: f64) -> f64 {
        self.derivative(0, x)
    }
    /// Curvature y''(x) in 1/m² per unit modal coordinate (strain at a gauge is `(h/2) Σ y_i'' ν_i`).
    pub fn curvature(&self, x: f64) -> f64 {
        self.derivative(2, x)
    }
}

/// Modal data of the link in the sense of Table 2, for n modes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModalData {
    /// ω_i² in rad²/s².
    pub omega_sq: Vec<f64>,
    /// y_i(l).
    pub y_tip: Vec<f64>,
    /// a = ½∫x² dm in kg·m².
    pub a: f64,
    /// E_i = ½∫x y_i dm.
    pub e: Vec<f64>,
    /// C_ij = ½∫y_i y_j dm.
    pub c: Vec<Vec<f64>>,
    /// The solved shapes, when the data came from the solver (none for a bare table).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shapes: Option<Vec<ModeShape>>,
}

impl ModalData {
    /// Number of modes n.
    pub fn n_modes(&self) -> usize {
        self.omega_sq.len()
    }
    /// No modes (a rigid link).
    pub fn rigid(a: f64) -> ModalData {
        ModalData {
            omega_sq: vec![],
            y_tip: vec![],
            a,
            e: vec![],
            c: vec![],
            shapes: None,
        }
    }
    /// The tabulated data as given (Table 2 for `paper`).
    pub fn from_table(t: &ModalTable) -> ModalData {
        ModalData {
            omega_sq: t.omega_sq.clone(),
            y_tip: t.y_tip.clone(),
            a: t.a,
            e: t.e.clone(),
            c: t.c.clone(),
            shapes: None,
        }
    }
    /// Modal frequencies ω_i / 2π in Hz (the `mode<i>_hz` parameters).
    pub fn modal_hz(&self) -> Vec<f64> {
        self.omega_sq
            .iter()
            .map(|w| w.sqrt() / std::f64::consts::TAU)
            .collect()
    }
    /// Curvatures y_i''(x) at `x`, if shapes are known.
    pub fn curvatures(&self, x: f64) -> Option<Vec<f64>> {
        self.shapes
            .as_ref()
            .map(|s| s.iter().map(|m| m.curvature(x)).collect())
    }
    /// Keeps the first `n` modes.
    pub fn truncated(&self, n: usize) -> ModalData {
        let n = n.min(self.n_modes());
        ModalData {
            omega_sq: self.omega_sq[..n].to_vec(),
            y_tip: self.y_tip[..n].to_vec(),
            a: self.a,
            e: self.e[..n].to_vec(),
            c: self.c[..n].iter().map(|r| r[..n].to_vec()).collect(),
            shapes: self.shapes.as_ref().map(|s| s[..n].to_vec()),
        }
    }
}

/// Gauss–Legendre nodes and weights on [-1, 1] (Newton on P_n).
fn gauss_legendre(n: usize) -> (Vec<f64>, Vec<f64>) {
    let mut x = vec![0.0; n];
    let mut w = vec![0.0; n];
    for i in 0..n {
        let mut z = (std::f64::consts::PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
        let mut dp = 0.0;
        for _ in 0..100 {
            let (mut p0, mut p1) = (1.0, z);
            for k in 2..=n {
                let p2 = ((2 * k - 1) as f64 * z * p1 - (k - 1) as f64 * p0) / k as f64;
                p0 = p1;
                p1 = p2;
            }
            dp = n as f64 * (z * p1 - p0) / (z * z - 1.0);
            let dz = p1 / dp;
            z -= dz;
            if dz.abs() < 1e-16 {
                break;
            }
        }
        x[i] = z;
        w[i] = 2.0 / ((1.0 - z * z) * dp * dp);
    }
    (x, w)
}

/// ∫₀ˡ f(x) dx by composite 10-point Gauss–Legendre on `panels` panels.
/// The nodes of [`integrate`] on `[0, l]` and their Gauss weights (before the panels'
/// `h / 2`), in its order.
fn quadrature_nodes(l: f64, panels: usize) -> (Vec<f64>, Vec<f64>) {
    let (xg, wg) = gauss_legendre(10);
    let h = l / panels as f64;
    let (mut x, mut w) = (Vec::new(), Vec::new());
    for p in 0..panels {
        let a = p as f64 * h;
        for (xi, wi) in xg.iter().zip(&wg) {
            x.push(a + 0.5 * h * (xi + 1.0));
            w.push(*wi);
        }
    }
    (x, w)
}

fn integrate(l: f64, panels: usize, f: impl Fn(f64) -> f64) -> f64 {
    let (xg, wg) = gauss_legendre(10);
    let h = l / panels as f64;
    let mut s = 0.0;
    for p in 0..panels {
        let a = p as f64 * h;
        for (xi, wi) in xg.iter().zip(&wg) {
            s += wi * f(a + 0.5 * h * (xi + 1.0));
        }
    }
    0.5 * h * s
}

fn det4(m: &[[f64; 4]; 4]) -> f64 {
    let mut a = *m;
    let mut det = 1.0;
    for c in 0..4 {
        let p = (c..4)
            .max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs()))
            .unwrap();
        if a[p][c] == 0.0 {
            return 0.0;
        }
        if p != c {
            a.swap(p, c);
            det = -det;
        }
        det *= a[c][c];
        for r in c + 1..4 {
            let f = a[r][c] / a[c][c];
            for k in c..4 {
                a[r][k] -= f * a[c][k];
            }
        }
    }
    det
}

fn det3(m: [[f64; 3]; 3]) -> f64 {
    m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
        - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
        + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
}

/// The boundary-condition matrix at β (rows: y(0), root, y''(l), tip shear), entries bounded.
fn bc_matrix(beta: f64, l: f64, mu: f64, hub: f64, tip: f64, cond: RootCondition) -> [[f64; 4]; 4] {
    let bl = beta * l;
    let (s, c) = bl.sin_cos();
    let e = (-bl).exp();
    let ch = match cond {
        RootCondition::Physical => hub * beta.powi(3) / mu,
        RootCondition::AsPrinted => -hub * beta.powi(3) / mu,
    };
    let cm = tip * beta / mu;
    let r2s = 1.0 / (1.0 + ch.abs());
    let r4s = 1.0 / (1.0 + cm);
    [
        [0.0, 1.0, 1.0, e],
        [ch * r2s, -r2s, (1.0 - ch) * r2s, e * (1.0 + ch) * r2s],
        [-s, -c, e, 1.0],
        [
            (-c + cm * s) * r4s,
            (s + cm * c) * r4s,
            e * (cm - 1.0) * r4s,
            (1.0 + cm) * r4s,
        ],
    ]
}

/// Solves the first `n` flexible modes of `beam` with hub inertia `hub_inertia_kg_m2`
/// (Eq. 2, physical root sign) and returns them with the Table 2 integrals.
pub fn solve_modes(beam: &Beam, hub_inertia_kg_m2: f64, n: usize) -> Result<ModalData> {
    solve_modes_with(beam, hub_inertia_kg_m2, n, RootCondition::Physical)
}

/// As [`solve_modes`], with a choice of root-condition sign.
pub fn solve_modes_with(
    beam: &Beam,
    hub_inertia_kg_m2: f64,
    n: usize,
    cond: RootCondition,
) -> Result<ModalData> {
    solve_modes_from(beam, hub_inertia_kg_m2, n, cond, None)
}

/// As [`solve_modes`], each root looked for first near `guesses` (β l of the same modes at a
/// nearby hub, e.g. [`ModeShape::beta_per_m`] × l), by a bracket widened from the guess;
/// where any is not found within ±0.5 the whole range is scanned as in [`solve_modes`].
pub fn solve_modes_near(
    beam: &Beam,
    hub_inertia_kg_m2: f64,
    n: usize,
    guesses: &[f64],
) -> Result<ModalData> {
    solve_modes_from(
        beam,
        hub_inertia_kg_m2,
        n,
        RootCondition::Physical,
        Some(guesses),
    )
}

/// Bisection of `det` on `[a, b]` (a sign change) to a relative width of 1e-15.
fn bisect(det: &dyn Fn(f64) -> f64, mut a: f64, mut b: f64) -> f64 {
    let mut da = det(a);
    for _ in 0..200 {
        let m = 0.5 * (a + b);
        let dm = det(m);
        if dm == 0.0 || (b - a) < 1e-15 * m {
            return m;
        }
        if dm.signum() == da.signum() {
            a = m;
            da = dm;
        } else {
            b = m;
        }
    }
    0.5 * (a + b)
}

/// The root of `det` nearest `guess` within ±0.5 (a bracket of 0.01 widened both ways).
fn root_near(det: &dyn Fn(f64) -> f64, guess: f64) -> Option<f64> {
    let step = 1e-2;
    let d0 = det(guess);
    if d0 == 0.0 {
        return Some(guess);
    }
    let (mut lo, mut hi) = (guess, guess);
    let (mut dlo, mut dhi) = (d0, d0);
    while hi - guess < 0.5 {
        let (nlo, nhi) = ((lo - step).max(0.05), hi + step);
        let (elo, ehi) = (det(nlo), det(nhi));
        if ehi.signum() != dhi.signum() {
            return Some(bisect(det, hi, nhi));
        }
        if elo.signum() != dlo.signum() {
            return Some(bisect(det, nlo, lo));
        }
        (lo, hi, dlo, dhi) = (nlo, nhi, elo, ehi);
    }
    None
}

fn solve_modes_from(
    beam: &Beam,
    hub_inertia_kg_m2: f64,
    n: usize,
    cond: RootCondition,
    guesses: Option<&[f64]>,
) -> Result<ModalData> {
    let l = beam.length_m;
    let mu = beam.mu_kg_per_m();
    let ei = beam.ei_n_m2();
    let hub = hub_inertia_kg_m2;
    let tip = beam.tip_mass_kg;
    let det = |bl: f64| det4(&bc_matrix(bl / l, l, mu, hub, tip, cond));
    // Roots of the characteristic determinant in β l, skipping the rigid mode at 0.
    let bl_max = (n as f64 + 3.0) * std::f64::consts::PI + 5.0;
    let near: Option<Vec<f64>> = guesses
        .filter(|g| g.len() >= n)
        .and_then(|g| g[..n].iter().map(|&x| root_near(&det, x)).collect())
        .filter(|r: &Vec<f64>| r.windows(2).all(|w| w[1] > w[0] + 1.0));
    let roots = match near {
        Some(r) => r,
        None => {
            let step = 1e-3;
            let mut roots = Vec::with_capacity(n);
            let mut x0 = 0.05;
            let mut d0 = det(x0);
            while roots.len() < n && x0 < bl_max {
                let x1 = x0 + step;
                let d1 = det(x1);
                if d0 == 0.0 || d0.signum() != d1.signum() {
                    roots.push(bisect(&det, x0, x1));
                }
                x0 = x1;
                d0 = d1;
            }
            roots
        }
    };
    if roots.len() < n {
        return Err(SimError::ModeSolver {
            wanted: n,
            found: roots.len(),
            beta_l_max: bl_max,
        });
    }
    let (nodes, weights) = quadrature_nodes(l, 64);
    let mut values: Vec<Vec<f64>> = Vec::with_capacity(n);
    let mut shapes = Vec::with_capacity(n);
    for (i, &bl) in roots.iter().enumerate() {
        let beta = bl / l;
        let m = bc_matrix(beta, l, mu, hub, tip, cond);
        // Null vector from the cofactors of the row whose cofactor vector is largest.
        let mut best = [0.0; 4];
        let mut best_norm = -1.0;
        for r in 0..4 {
            let mut cof = [0.0; 4];
            for (col, cv) in cof.iter_mut().enumerate() {
                let mut minor = [[0.0; 3]; 3];
                let mut mi = 0;
                for rr in 0..4 {
                    if rr == r {
                        continue;
                    }
                    let mut mj = 0;
                    for cc in 0..4 {
                        if cc == col {
                            continue;
                        }
                        minor[mi][mj] = m[rr][cc];
                        mj += 1;
                    }
                    mi += 1;
                }
                let sign = if (r + col) % 2 == 0 { 1.0 } else { -1.0 };
                *cv = sign * det3(minor);
            }
            let nrm = cof.iter().map(|v| v * v).sum::<f64>();
            if nrm > best_norm {
                best_norm = nrm;
                best = cof;
            }
        }
        let mut shape = ModeShape {
            beta_per_m: beta,
            length_m: l,
            coef: best,
        };
        let norm = integrate(l, 64, |x| mu * shape.value(x).powi(2));
        let mut scale = 1.0 / norm.sqrt();
        let want_negative = i % 2 == 0;
        if (shape.value(l) < 0.0) != want_negative {
            scale = -scale;
        }
        for c in shape.coef.iter_mut() {
            *c *= scale;
        }
        // The shape at the quadrature nodes, once, for every integral below.
        values.push(nodes.iter().map(|&x| shape.value(x)).collect());
        shapes.push(shape);
    }
    let omega_sq: Vec<f64> = roots.iter().map(|bl| (bl / l).powi(4) * ei / mu).collect();
    let y_tip = shapes.iter().map(|s| s.value(l)).collect();
    let a = 0.5 * mu * l.powi(3) / 3.0;
    // The sums of `integrate`, in its order, on the values kept.
    let sum = |f: &dyn Fn(usize) -> f64| -> f64 {
        let mut s = 0.0;
        for (k, w) in weights.iter().enumerate() {
            s += w * f(k);
        }
        0.5 * (l / 64.0) * s
    };
    let e = values
        .iter()
        .map(|v| 0.5 * sum(&|k| mu * nodes[k] * v[k]))
        .collect();
    let c = (0..n)
        .map(|i| {
            (0..n)
                .map(|j| 0.5 * sum(&|k| mu * values[i][k] * values[j][k]))
                .collect()
        })
        .collect();
    Ok(ModalData {
        omega_sq,
        y_tip,
        a,
        e,
        c,
        shapes: Some(shapes),
    })
}

/// `∫ μ y_i y_j dx + I_h y_i'(0) y_j'(0) + m_tip y_i(l) y_j(l)`: the inner product in which the
/// solved shapes are orthogonal (used by the tests; 1 on the diagonal minus the hub terms).
pub fn energy_inner_product(
    beam: &Beam,
    hub_inertia_kg_m2: f64,
    a: &ModeShape,
    b: &ModeShape,
) -> f64 {
    let l = beam.length_m;
    let mu = beam.mu_kg_per_m();
    integrate(l, 64, |x| mu * a.value(x) * b.value(x))
        + hub_inertia_kg_m2 * a.derivative(1, 0.0) * b.derivative(1, 0.0)
        + beam.tip_mass_kg * a.value(l) * b.value(l)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rig::Rig;

    #[test]
    fn gauss_legendre_exact_for_polynomials() {
        let v = integrate(2.0, 1, |x| x.powi(19));
        assert!((v - 2f64.powi(20) / 20.0).abs() < 1e-9 * v);
    }

    #[test]
    fn shapes_satisfy_boundary_conditions() {
        let rig = Rig::paper();
        let beam = rig.beam.clone().unwrap();
        let md = solve_modes(&beam, rig.hub_inertia_kg_m2, 5).unwrap();
        let ei = beam.ei_n_m2();
        for (s, w2) in md.shapes.as_ref().unwrap().iter().zip(&md.omega_sq) {
            let scale = s.derivative(3, 0.0).abs() * ei;
            assert!(s.value(0.0).abs() < 1e-9 * s.value(beam.length_m).abs());
            let root =
                ei * s.derivative(2, 0.0) + rig.hub_inertia_kg_m2 * w2 * s.derivative(1, 0.0);
            assert!(root.abs() < 1e-8 * scale, "root residual {root}");
            assert!(s.derivative(2, beam.length_m).abs() * ei < 1e-8 * scale);
            assert!(s.derivative(3, beam.length_m).abs() * ei < 1e-8 * scale);
            // The ODE: EI y'''' = μ ω² y, checked by central differences of y''.
            let x = 0.3 * beam.length_m;
            let h = 1e-4;
            let y4 = (s.derivative(2, x + h) - 2.0 * s.derivative(2, x) + s.derivative(2, x - h))
                / (h * h);
            let rhs = beam.mu_kg_per_m() * w2 * s.value(x) / ei;
            assert!(
                (y4 - rhs).abs() < 1e-4 * rhs.abs().max(1.0),
                "{y4} vs {rhs}"
            );
        }
    }
}
