//! The discrete linear simulator (Eq. 8 under a control law) at the controller rate.
//!
//! Each sample `k`: measure `y_k = H x_k` (force), `θ_k`, `θ̇_k`; compute `u_k` from the law;
//! step `x_{k+1} = Φ x_k + Γ u_k`. The loop is monomorphised for the usual state sizes so that
//! Φ lives in registers/stack arrays (≈ 10 ns per sample for 6 states).

use crate::law::{ExplicitForce, Law};
use crate::model::Discrete;
use crate::trace::Trace;

/// Simulates `n_samples` controller samples from state `x0` (zeros when `None`).
pub fn simulate_discrete(d: &Discrete, law: &Law, n_samples: usize, x0: Option<&[f64]>) -> Trace {
    let mut tr = Trace::default();
    simulate_discrete_into(d, law, n_samples, x0, &mut tr);
    tr
}

/// As [`simulate_discrete`], writing into `tr` and reusing its allocations (for loops that
/// simulate many runs, e.g. identification; a fresh 100k-sample trace costs more in page
/// faults than the simulation itself).
pub fn simulate_discrete_into(
    d: &Discrete,
    law: &Law,
    n_samples: usize,
    x0: Option<&[f64]>,
    tr: &mut Trace,
) {
    let nx = d.n_x();
    let mut x = vec![0.0; nx];
    if let Some(x0) = x0 {
        x.copy_from_slice(&x0[..nx]);
    }
    let has_force = d.continuous.h_force.iter().any(|&v| v != 0.0);
    tr.sample_period_s = d.sample_period_s;
    tr.in_contact = None;
    tr.impacts = 0;
    for v in [
        &mut tr.t,
        &mut tr.tau_cmd,
        &mut tr.theta,
        &mut tr.theta_dot,
        &mut tr.tip_m,
        &mut tr.force,
    ] {
        v.resize(n_samples, 0.0);
    }
    match (&mut tr.strain, d.continuous.h_strain.is_some()) {
        (Some(s), true) => s.resize(n_samples, 0.0),
        (s @ None, true) => *s = Some(vec![0.0; n_samples]),
        (s, false) => *s = None,
    }
    let mut force = std::mem::take(&mut tr.force);
    // The loops are monomorphised over the law's call: a stateless law is called as before
    // (no memory in the ~10 ns loop), a discrete controller with its memory for this run.
    macro_rules! go {
        ($u:expr) => {
            match nx {
                2 => run_fixed::<2, _>(d, $u, &x, tr, &mut force),
                4 => run_fixed::<4, _>(d, $u, &x, tr, &mut force),
                6 => run_fixed::<6, _>(d, $u, &x, tr, &mut force),
                8 => run_fixed::<8, _>(d, $u, &x, tr, &mut force),
                10 => run_fixed::<10, _>(d, $u, &x, tr, &mut force),
                12 => run_fixed::<12, _>(d, $u, &x, tr, &mut force),
                _ => run_dyn(d, $u, &x, tr, &mut force),
            }
        };
    }
    match law {
        Law::Discrete { controller } => {
            let mut memory = controller.memory();
            go!(|k, _t, f, th, thd| controller.step(&mut memory, k, f, th, thd))
        }
        _ => go!(|k, t, f, th, thd| law.torque(k, t, f, th, thd)),
    }
    if has_force {
        tr.force = force;
    }
}

fn run_fixed<const N: usize, U: FnMut(usize, f64, f64, f64, f64) -> f64>(
    d: &Discrete,
    mut law: U,
    x0: &[f64],
    tr: &mut Trace,
    force: &mut [f64],
) {
    let mut phi = [[0.0; N]; N];
    for (i, row) in phi.iter_mut().enumerate() {
        row.copy_from_slice(&d.phi[i * N..i * N + N]);
    }
    let mut gam = [0.0; N];
    gam.copy_from_slice(&d.gamma);
    let mut h = [0.0; N];
    h.copy_from_slice(&d.continuous.h_force);
    let mut ht = [0.0; N];
    ht.copy_from_slice(&d.continuous.h_tip);
    let hs: Option<[f64; N]> = d.continuous.h_strain.as_ref().map(|v| {
        let mut a = [0.0; N];
        a.copy_from_slice(v);
        a
    });
    let mut x = [0.0; N];
    x.copy_from_slice(x0);
    let nq = N / 2;
    let plain = plain_hub(d);
    let mut hth = [0.0; N];
    hth.copy_from_slice(&d.continuous.h_theta);
    let mut hthd = [0.0; N];
    hthd.copy_from_slice(&d.continuous.h_theta_dot);
    let ts = d.sample_period_s;
    let n = tr.t.len();
    let mut strain = tr.strain.take();
    if let Some(s) = strain.as_mut() {
        s.resize(n, 0.0);
    }
    for k in 0..n {
        let t = k as f64 * ts;
        // Two-accumulator dots: f is on the recursion's critical path (f → u → x).
        let f = dot_fixed(&h, &x);
        let tip = dot_fixed(&ht, &x);
        let (th, thd) = if plain {
            (x[0], x[nq])
        } else {
            (dot_fixed(&hth, &x), dot_fixed(&hthd, &x))
        };
        let u = law(k, t, f, th, thd);
        tr.t[k] = t;
        tr.tau_cmd[k] = u;
        tr.theta[k] = th;
        tr.theta_dot[k] = thd;
        tr.tip_m[k] = tip;
        force[k] = f;
        if let (Some(s), Some(hs)) = (strain.as_mut(), hs.as_ref()) {
            s[k] = dot_fixed(hs, &x);
        }
        // Φ x first (independent of u), then + Γ u: keeps u off the critical path.
        let mut xn = [0.0; N];
        for i in 0..N {
            xn[i] = dot_fixed(&phi[i], &x) + gam[i] * u;
        }
        x = xn;
    }
    tr.strain = strain;
}

fn run_dyn<U: FnMut(usize, f64, f64, f64, f64) -> f64>(
    d: &Discrete,
    mut law: U,
    x0: &[f64],
    tr: &mut Trace,
    force: &mut [f64],
) {
    let nx = d.n_x();
    let nq = nx / 2;
    let mut x = x0.to_vec();
    let mut xn = vec![0.0; nx];
    let n = tr.t.len();
    let mut strain = tr.strain.take();
    if let Some(s) = strain.as_mut() {
        s.resize(n, 0.0);
    }
    let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(a, b)| a * b).sum::<f64>();
    let plain = plain_hub(d);
    for k in 0..n {
        let t = k as f64 * d.sample_period_s;
        let f = dot(&d.continuous.h_force, &x);
        let (th, thd) = if plain {
            (x[0], x[nq])
        } else {
            (
                dot(&d.continuous.h_theta, &x),
                dot(&d.continuous.h_theta_dot, &x),
            )
        };
        let u = law(k, t, f, th, thd);
        tr.t[k] = t;
        tr.tau_cmd[k] = u;
        tr.theta[k] = th;
        tr.theta_dot[k] = thd;
        tr.tip_m[k] = dot(&d.continuous.h_tip, &x);
        force[k] = f;
        if let (Some(s), Some(hs)) = (strain.as_mut(), d.continuous.h_strain.as_ref()) {
            s[k] = dot(hs, &x);
        }
        for i in 0..nx {
            xn[i] = d.gamma[i] * u + dot(&d.phi[i * nx..i * nx + nx], &x);
        }
        std::mem::swap(&mut x, &mut xn);
    }
    tr.strain = strain;
}

/// Whether the encoder and tachometer read the first coordinate and its rate (the paper's
/// formulation), so the loops read them without a dot product.
fn plain_hub(d: &Discrete) -> bool {
    let nq = d.continuous.n_q;
    let unit = |row: &[f64], at: usize| {
        row.iter()
            .enumerate()
            .all(|(i, &v)| v == (i == at) as u8 as f64)
    };
    unit(&d.continuous.h_theta, 0) && unit(&d.continuous.h_theta_dot, nq)
}

/// Dot product with a two-way split accumulation (shorter dependency chain than a plain fold).
#[inline(always)]
fn dot_fixed<const N: usize>(a: &[f64; N], b: &[f64; N]) -> f64 {
    let (mut s0, mut s1) = (0.0, 0.0);
    let mut j = 0;
    while j + 1 < N {
        s0 += a[j] * b[j];
        s1 += a[j + 1] * b[j + 1];
        j += 2;
    }
    if j < N {
        s0 += a[j] * b[j];
    }
    s0 + s1
}

/// The bare closed loop of Eq. 8 + Eq. 9 for an N-state system, writing only the contact force
/// (what the benchmark compares with numpy and `scipy.signal.dlsim`). Eq. 9 is linear in the
/// state, so the loop runs as `x_{k+1} = (Φ + Γ K) x_k + Γ (l − K_f) f_d` with
/// `K = K_f H − K_v e_θ̇ᵀ`; `f_k = H x_k` is then off the recursion's critical path. Returns the
/// final state.
pub fn explicit_force_response<const N: usize>(
    phi: &[[f64; N]; N],
    gamma: &[f64; N],
    h: &[f64; N],
    law: &ExplicitForce,
    x0: [f64; N],
    force_out: &mut [f64],
) -> [f64; N] {
    let nq = N / 2;
    let mut acl = *phi;
    for i in 0..N {
        for j in 0..N {
            let kj = law.kf * h[j] - if j == nq { law.kv } else { 0.0 };
            acl[i][j] += gamma[i] * kj;
        }
    }
    let c = law.length_m * law.fd - law.kf * law.fd;
    let mut bcl = [0.0; N];
    for i in 0..N {
        bcl[i] = gamma[i] * c;
    }
    let mut x = x0;
    for out in force_out.iter_mut() {
        *out = dot_fixed(h, &x);
        let mut xn = [0.0; N];
        for i in 0..N {
            xn[i] = dot_fixed(&acl[i], &x) + bcl[i];
        }
        x = xn;
    }
    x
}
