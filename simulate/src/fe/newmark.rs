//! Newmark's average-acceleration rule (β = ¼, γ = ½, the trapezoidal rule) for one linear
//! phase of the finite-element rig, as an affine map over a step of any length.
//!
//! A phase is `M q̈ + C q̇ + K q = F w + r λ`, `w` the inputs (the held torque and a constant
//! column), with an optional holding constraint `rᵀ q̈ = 0` whose multiplier λ is the force
//! along `r` that holds it (the stuck joint's friction torque), and an optional first-order
//! subsystem `ż = A_f z + B_f q` driven by the coordinates (the force sensor's low-pass
//! filter), integrated by the trapezoidal rule on the same steps. One step of length L from a
//! state `(q₀, v₀, z₀)` whose acceleration `a₀` is the phase's own (equilibrium at t₀):
//!
//! ```text
//! [M + L/2 C + L²/4 K, −r; rᵀ, 0] [a₁; λ₁] = [F w − C (v₀ + L/2 a₀) − K (q₀ + L v₀ + L²/4 a₀); 0]
//! q₁ = q₀ + L v₀ + L²/4 (a₀ + a₁),   v₁ = v₀ + L/2 (a₀ + a₁)
//! (I − L/2 A_f) z₁ = (I + L/2 A_f) z₀ + L/2 B_f (q₀ + q₁)
//! ```
//!
//! (Newmark, "A method of computation for structural dynamics", J. Eng. Mech. Div. ASCE 85,
//! 1959; Hughes, *The Finite Element Method*, 2000, §9.1). The acceleration is not carried
//! in the state: the rule enforces the equations of motion at every step end, so `a` is a
//! function of `(q, v, w)`, and re-solving it at the start of a step after an input or phase
//! change is what keeps a step consistent across the discontinuity. The rule is
//! unconditionally stable, second-order accurate, and for `C = 0` conserves
//! `½ vᵀ M v + ½ qᵀ K q` exactly (Hughes §9.1.2): the energy test's reference.
//!
//! Everything is linear, so a step is an [`AffineMap`] `x₁ = Φ x₀ + Γ w` of the state
//! `x = (q, v, z)`, and `2^j` steps are its `j`-fold square: the Newmark solution on the
//! sub-step grid, not an approximation of it.

use crate::error::{Result, SimError};
use nalgebra::{DMatrix, DVector};

/// An affine map `x ↦ Φ x + Γ w` of the state under constant inputs `w`.
#[derive(Debug, Clone, PartialEq)]
pub struct AffineMap {
    /// Φ (n_x × n_x).
    pub phi: DMatrix<f64>,
    /// Γ (n_x × n_w).
    pub gamma: DMatrix<f64>,
}

impl AffineMap {
    /// The identity map over `n_x` states and `n_w` inputs.
    pub fn identity(n_x: usize, n_w: usize) -> AffineMap {
        AffineMap {
            phi: DMatrix::identity(n_x, n_x),
            gamma: DMatrix::zeros(n_x, n_w),
        }
    }

    /// This map followed by `next` (same inputs held through both).
    pub fn then(&self, next: &AffineMap) -> AffineMap {
        let mut gamma = next.gamma.clone();
        gamma.gemm(1.0, &next.phi, &self.gamma, 1.0);
        AffineMap {
            phi: &next.phi * &self.phi,
            gamma,
        }
    }

    /// This map applied `n` times (by squaring: `O(log n)` products).
    pub fn power(&self, n: u64) -> AffineMap {
        let mut result = AffineMap::identity(self.phi.nrows(), self.gamma.ncols());
        let mut base = self.clone();
        let mut n = n;
        while n > 0 {
            if n & 1 == 1 {
                result = result.then(&base);
            }
            n >>= 1;
            if n > 0 {
                base = base.then(&base);
            }
        }
        result
    }

    /// `out = Φ x + Γ w`.
    #[inline]
    pub fn apply_into(&self, x: &DVector<f64>, w: &[f64], out: &mut DVector<f64>) {
        out.gemv(1.0, &self.phi, x, 0.0);
        for (c, wc) in w.iter().enumerate() {
            if *wc != 0.0 {
                out.axpy(*wc, &self.gamma.column(c), 1.0);
            }
        }
    }

    /// `Φ x + Γ w`.
    pub fn apply(&self, x: &DVector<f64>, w: &[f64]) -> DVector<f64> {
        let mut out = DVector::zeros(x.len());
        self.apply_into(x, w, &mut out);
        out
    }
}

/// The first-order subsystem `ż = A_f z + B_f q` (the sensor filter).
#[derive(Debug, Clone, PartialEq)]
pub struct FirstOrder {
    /// A_f (n_f × n_f).
    pub a: DMatrix<f64>,
    /// B_f (n_f × n_q): the coordinates that drive it.
    pub b: DMatrix<f64>,
}

/// One linear phase `M q̈ + C q̇ + K q = F w + r λ` (see the module docs).
#[derive(Debug, Clone)]
pub struct LinearPhase {
    m: DMatrix<f64>,
    c: DMatrix<f64>,
    k: DMatrix<f64>,
    f: DMatrix<f64>,
    constraint: Option<DVector<f64>>,
    filter: Option<FirstOrder>,
    /// `[A_x | A_w]`: the acceleration as a function of `(x, w)` (n_q × (n_x + n_w)).
    accel: DMatrix<f64>,
    /// `[Λ_x | Λ_w]`: the holding multiplier, when constrained (1 × (n_x + n_w)).
    hold: Option<DMatrix<f64>>,
}

/// `[[A, −r], [rᵀ, 0]]` (or `A` alone without a constraint).
fn kkt(a: &DMatrix<f64>, r: Option<&DVector<f64>>) -> DMatrix<f64> {
    let n = a.nrows();
    match r {
        None => a.clone(),
        Some(r) => {
            let mut s = DMatrix::zeros(n + 1, n + 1);
            s.view_mut((0, 0), (n, n)).copy_from(a);
            for i in 0..n {
                s[(i, n)] = -r[i];
                s[(n, i)] = r[i];
            }
            s
        }
    }
}

impl LinearPhase {
    /// Builds a phase. `f` is n_q × n_w; `constraint` the row r of `rᵀ q̈ = 0`; `filter`
    /// the first-order subsystem. Errors when sizes disagree or the (constrained) mass matrix
    /// is singular.
    pub fn new(
        m: DMatrix<f64>,
        c: DMatrix<f64>,
        k: DMatrix<f64>,
        f: DMatrix<f64>,
        constraint: Option<DVector<f64>>,
        filter: Option<FirstOrder>,
    ) -> Result<LinearPhase> {
        let n = m.nrows();
        let bad_size = |what: &'static str, got: usize| SimError::InvalidInput {
            what,
            value: got as f64,
            reason: "size does not match the mass matrix",
        };
        for (what, mat) in [("damping matrix rows", &c), ("stiffness matrix rows", &k)] {
            if mat.nrows() != n || mat.ncols() != n {
                return Err(bad_size(what, mat.nrows()));
            }
        }
        if m.ncols() != n || n == 0 {
            return Err(bad_size("mass matrix columns", m.ncols()));
        }
        if f.nrows() != n {
            return Err(bad_size("input matrix rows", f.nrows()));
        }
        if let Some(r) = &constraint {
            if r.len() != n {
                return Err(bad_size("constraint row length", r.len()));
            }
        }
        if let Some(fl) = &filter {
            if fl.b.ncols() != n || fl.a.nrows() != fl.a.ncols() || fl.b.nrows() != fl.a.nrows() {
                return Err(bad_size("filter input columns", fl.b.ncols()));
            }
        }
        let nf = filter.as_ref().map_or(0, |fl| fl.a.nrows());
        let nx = 2 * n + nf;
        let nw = f.ncols();
        // [A_x | A_w] from M a − r λ = F w − C v − K q, rᵀ a = 0.
        let na = n + constraint.is_some() as usize;
        let mut rhs = DMatrix::zeros(na, nx + nw);
        rhs.view_mut((0, 0), (n, n)).copy_from(&(-&k));
        rhs.view_mut((0, n), (n, n)).copy_from(&(-&c));
        rhs.view_mut((0, nx), (n, nw)).copy_from(&f);
        let sol = kkt(&m, constraint.as_ref())
            .lu()
            .solve(&rhs)
            .ok_or(SimError::Singular {
                context: "mass matrix of a finite-element phase (with its holding constraint)",
            })?;
        let accel = sol.rows(0, n).into_owned();
        let hold = constraint.as_ref().map(|_| sol.rows(n, 1).into_owned());
        Ok(LinearPhase {
            m,
            c,
            k,
            f,
            constraint,
            filter,
            accel,
            hold,
        })
    }

    /// Number of coordinates n_q.
    pub fn n_q(&self) -> usize {
        self.m.nrows()
    }

    /// State length `2 n_q + n_f`.
    pub fn n_x(&self) -> usize {
        2 * self.n_q() + self.filter.as_ref().map_or(0, |f| f.a.nrows())
    }

    /// Number of inputs n_w.
    pub fn n_w(&self) -> usize {
        self.f.ncols()
    }

    /// `[A_x | A_w]`: the phase's acceleration `a = A_x x + A_w w`.
    pub fn acceleration_map(&self) -> &DMatrix<f64> {
        &self.accel
    }

    /// `[Λ_x | Λ_w]`: the holding multiplier `λ = Λ_x x + Λ_w w` (constrained phases).
    pub fn hold_map(&self) -> Option<&DMatrix<f64>> {
        self.hold.as_ref()
    }

    /// `[D_x | D_w]`: the state's rate `ẋ = D_x x + D_w w` (`q̇ = v`, `v̇ = a`, `ż = A_f z + B_f q`).
    pub fn derivative_map(&self) -> DMatrix<f64> {
        let n = self.n_q();
        let nx = self.n_x();
        let mut d = DMatrix::zeros(nx, nx + self.n_w());
        for i in 0..n {
            d[(i, n + i)] = 1.0;
        }
        d.view_mut((n, 0), (n, nx + self.n_w()))
            .copy_from(&self.accel);
        if let Some(fl) = &self.filter {
            let nf = fl.a.nrows();
            d.view_mut((2 * n, 0), (nf, n)).copy_from(&fl.b);
            d.view_mut((2 * n, 2 * n), (nf, nf)).copy_from(&fl.a);
        }
        d
    }

    /// One Newmark step of length `len_s` applied to the columns of `x` (n_x × m) with the
    /// inputs in the columns of `w` (n_w × m).
    pub fn step_columns(
        &self,
        x: &DMatrix<f64>,
        w: &DMatrix<f64>,
        len_s: f64,
    ) -> Result<DMatrix<f64>> {
        if !(len_s.is_finite() && len_s > 0.0) {
            return Err(SimError::InvalidInput {
                what: "Newmark step length_s",
                value: len_s,
                reason: "must be finite and > 0",
            });
        }
        let n = self.n_q();
        let nx = self.n_x();
        let cols = x.ncols();
        let q0 = x.rows(0, n);
        let v0 = x.rows(n, n);
        let mut xw = DMatrix::zeros(nx + self.n_w(), cols);
        xw.rows_mut(0, nx).copy_from(x);
        xw.rows_mut(nx, self.n_w()).copy_from(w);
        let a0 = &self.accel * &xw;
        let (h1, h2) = (0.5 * len_s, 0.25 * len_s * len_s);
        let vp = v0 + &a0 * h1;
        let qp = q0 + v0 * len_s + &a0 * h2;
        let eff = &self.m + &self.c * h1 + &self.k * h2;
        let na = n + self.constraint.is_some() as usize;
        let mut rhs = DMatrix::zeros(na, cols);
        let mut top = &self.f * w;
        top.gemm(-1.0, &self.c, &vp, 1.0);
        top.gemm(-1.0, &self.k, &qp, 1.0);
        rhs.rows_mut(0, n).copy_from(&top);
        let sol =
            kkt(&eff, self.constraint.as_ref())
                .lu()
                .solve(&rhs)
                .ok_or(SimError::Singular {
                    context: "Newmark effective matrix of a finite-element phase",
                })?;
        let a1 = sol.rows(0, n);
        let asum = &a0 + a1;
        let q1 = &qp + a1 * h2;
        let v1 = v0 + &asum * h1;
        let mut out = DMatrix::zeros(nx, cols);
        out.rows_mut(0, n).copy_from(&q1);
        out.rows_mut(n, n).copy_from(&v1);
        if let Some(fl) = &self.filter {
            let nf = fl.a.nrows();
            let z0 = x.rows(2 * n, nf);
            let eye = DMatrix::<f64>::identity(nf, nf);
            let lhs = &eye - &fl.a * h1;
            let mut r = z0 + &fl.a * z0 * h1;
            r.gemm(h1, &fl.b, &(q0 + &q1), 1.0);
            let z1 = lhs.lu().solve(&r).ok_or(SimError::Singular {
                context: "trapezoidal step of the sensor filter",
            })?;
            out.rows_mut(2 * n, nf).copy_from(&z1);
        }
        Ok(out)
    }

    /// The affine map of one Newmark step of length `len_s`.
    pub fn step_map(&self, len_s: f64) -> Result<AffineMap> {
        let nx = self.n_x();
        let nw = self.n_w();
        let mut x = DMatrix::zeros(nx, nx + nw);
        let mut w = DMatrix::zeros(nw, nx + nw);
        for i in 0..nx {
            x[(i, i)] = 1.0;
        }
        for i in 0..nw {
            w[(i, nx + i)] = 1.0;
        }
        let out = self.step_columns(&x, &w, len_s)?;
        Ok(AffineMap {
            phi: out.columns(0, nx).into_owned(),
            gamma: out.columns(nx, nw).into_owned(),
        })
    }

    /// One Newmark step of length `len_s` from state `x` under inputs `w`.
    pub fn step(&self, x: &DVector<f64>, w: &[f64], len_s: f64) -> Result<DVector<f64>> {
        let xm = DMatrix::from_column_slice(x.len(), 1, x.as_slice());
        let wm = DMatrix::from_column_slice(w.len(), 1, w);
        let out = self.step_columns(&xm, &wm, len_s)?;
        Ok(DVector::from_column_slice(out.as_slice()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn oscillator(m: f64, k: f64, c: f64) -> LinearPhase {
        LinearPhase::new(
            DMatrix::from_element(1, 1, m),
            DMatrix::from_element(1, 1, c),
            DMatrix::from_element(1, 1, k),
            DMatrix::from_row_slice(1, 2, &[1.0, 0.0]),
            None,
            None,
        )
        .unwrap()
    }

    /// The average-acceleration rule on `q̈ + ω² q = 0` is a rotation by
    /// `Ω = 2 atan(ω h / 2)` per step (Hughes 2000, §9.1.3): `q_n = cos(n Ω)` from (1, 0).
    #[test]
    fn one_dof_matches_the_rules_closed_form_phase() {
        let (m, k) = (0.3_f64, 120.0_f64);
        let w = (k / m).sqrt();
        let h = 0.05;
        let p = oscillator(m, k, 0.0);
        let map = p.step_map(h).unwrap().power(1000);
        let x = map.apply(&DVector::from_vec(vec![1.0, 0.0]), &[0.0, 0.0]);
        let big_omega = 2.0 * (w * h / 2.0).atan();
        let want_q = (1000.0 * big_omega).cos();
        let want_v = -w * (1000.0 * big_omega).sin();
        assert!((x[0] - want_q).abs() < 1e-10, "{} vs {want_q}", x[0]);
        assert!((x[1] - want_v).abs() < 1e-9 * w, "{} vs {want_v}", x[1]);
    }

    /// Squaring gives the same map as stepping, and a constant force's static solution
    /// `F/k` is the fixed point of a damped phase.
    #[test]
    fn power_equals_repeated_steps_and_statics_hold() {
        let p = oscillator(0.2, 50.0, 0.7);
        let one = p.step_map(1e-3).unwrap();
        let mut x = DVector::from_vec(vec![0.01, -0.3]);
        let x0 = x.clone();
        for _ in 0..37 {
            x = one.apply(&x, &[2.0, 1.0]);
        }
        let y = one.power(37).apply(&x0, &[2.0, 1.0]);
        assert!((x - y).norm() < 1e-14);
        let long = one.power(1 << 20);
        let s = long.apply(&x0, &[2.0, 1.0]);
        assert!((s[0] - 2.0 / 50.0).abs() < 1e-12, "{}", s[0]);
    }

    /// A constrained coordinate neither moves nor accelerates, and the multiplier is the
    /// force that holds it.
    #[test]
    fn constraint_holds_and_multiplier_is_the_holding_force() {
        // Two masses on springs, the first held: λ = −(F₀ − k₁ q₀ + k₁₂ (q₁ − q₀)).
        let m = DMatrix::from_diagonal(&DVector::from_vec(vec![1.0, 2.0]));
        let k = DMatrix::from_row_slice(2, 2, &[30.0, -10.0, -10.0, 10.0]);
        let f = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, 0.0]);
        let r = DVector::from_vec(vec![1.0, 0.0]);
        let p = LinearPhase::new(m, DMatrix::zeros(2, 2), k, f, Some(r), None).unwrap();
        let x0 = DVector::from_vec(vec![0.1, 0.3, 0.0, 0.0]);
        let x = p
            .step_map(1e-3)
            .unwrap()
            .power(5000)
            .apply(&x0, &[4.0, 1.0]);
        assert!((x[0] - 0.1).abs() < 1e-15 && x[2].abs() < 1e-15, "{x}");
        let hold = p.hold_map().unwrap();
        let lam: f64 = (0..4).map(|j| hold[(0, j)] * x[j]).sum::<f64>() + hold[(0, 4)] * 4.0;
        let want = -(4.0 - 30.0 * x[0] + 10.0 * x[1]);
        assert!((lam - want).abs() < 1e-12, "{lam} vs {want}");
    }
}
