//! Shared synthetic systems for the integration tests (independent of the code under test).
#![allow(dead_code)]

/// Zero-order-hold discretisation of `G(s) = g ω² / (s² + 2ζω s + ω²)` (state: position,
/// velocity), from the closed-form matrix exponential of the underdamped 2×2 system.
#[derive(Debug, Clone)]
pub struct Sdof {
    pub phi: [[f64; 2]; 2],
    pub gamma: [f64; 2],
    pub gain: f64,
    pub wn: f64,
    pub zeta: f64,
    pub dt: f64,
}

impl Sdof {
    pub fn new(fn_hz: f64, zeta: f64, gain: f64, dt: f64) -> Self {
        assert!(zeta < 1.0);
        let wn = std::f64::consts::TAU * fn_hz;
        let sigma = zeta * wn;
        let wd = wn * (1.0 - zeta * zeta).sqrt();
        let e = (-sigma * dt).exp();
        let (c, s) = ((wd * dt).cos(), (wd * dt).sin() / wd);
        // A = [[0, 1], [-wn², -2σ]]; e^{AT} = e^{-σT} [cos I + sin/ωd (A + σ I)].
        let phi = [
            [e * (c + s * sigma), e * s],
            [e * s * (-wn * wn), e * (c + s * (-2.0 * sigma + sigma))],
        ];
        // Γ = A⁻¹ (Φ − I) B with B = [0, ω²]; A⁻¹ = [[-2σ/ω², -1/ω²], [1, 0]].
        let m = [[phi[0][0] - 1.0, phi[0][1]], [phi[1][0], phi[1][1] - 1.0]];
        let mb = [m[0][1] * wn * wn, m[1][1] * wn * wn];
        let gamma = [
            (-2.0 * sigma / (wn * wn)) * mb[0] + (-1.0 / (wn * wn)) * mb[1],
            mb[0],
        ];
        Self {
            phi,
            gamma,
            gain,
            wn,
            zeta,
            dt,
        }
    }

    /// Open-loop response to `u`, output the position (one-sample input-to-output delay).
    pub fn simulate(&self, u: &[f64]) -> Vec<f64> {
        let mut x = [0.0, 0.0];
        u.iter()
            .map(|&uk| {
                let y = self.gain * x[0];
                x = self.step(x, uk);
                y
            })
            .collect()
    }

    pub fn step(&self, x: [f64; 2], u: f64) -> [f64; 2] {
        [
            self.phi[0][0] * x[0] + self.phi[0][1] * x[1] + self.gamma[0] * u,
            self.phi[1][0] * x[0] + self.phi[1][1] * x[1] + self.gamma[1] * u,
        ]
    }

    /// Exact frequency response of the discrete system at `f_hz`:
    /// `g c (zI − Φ)⁻¹ Γ` with `c = [1, 0]`.
    pub fn response(&self, f_hz: f64) -> (f64, f64) {
        let w = std::f64::consts::TAU * f_hz * self.dt;
        let z = (w.cos(), w.sin());
        // (zI − Φ)⁻¹ Γ, first component = ((z − φ11) γ0 + φ01 γ1) / det.
        let a = (z.0 - self.phi[0][0], z.1);
        let d = (z.0 - self.phi[1][1], z.1);
        let det = cmul(a, d);
        let det = (det.0 - self.phi[0][1] * self.phi[1][0], det.1);
        let num = (
            d.0 * self.gamma[0] + self.phi[0][1] * self.gamma[1],
            d.1 * self.gamma[0],
        );
        let q = cdiv(num, det);
        (self.gain * q.0, self.gain * q.1)
    }
}

pub fn cmul(a: (f64, f64), b: (f64, f64)) -> (f64, f64) {
    (a.0 * b.0 - a.1 * b.1, a.0 * b.1 + a.1 * b.0)
}

pub fn cdiv(a: (f64, f64), b: (f64, f64)) -> (f64, f64) {
    let n = b.0 * b.0 + b.1 * b.1;
    ((a.0 * b.0 + a.1 * b.1) / n, (a.1 * b.0 - a.0 * b.1) / n)
}

pub fn variance(x: &[f64]) -> f64 {
    let m = x.iter().sum::<f64>() / x.len() as f64;
    x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / x.len() as f64
}

pub fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Truth of a rigid joint: `J θ̈ = τ − τ₀ − b θ̇ − F_c sign(θ̇)` with sticking at rest while
/// `|τ − τ₀| ≤ F_s` (static friction `F_s ≥ F_c`).
#[derive(Debug, Clone, Copy)]
pub struct RigidTruth {
    pub inertia: f64,
    pub viscous: f64,
    pub coulomb: f64,
    pub offset: f64,
    pub stiction: f64,
}

/// Advances the joint over one sample with `substeps` semi-implicit Euler steps under a
/// constant torque.
pub fn rigid_sample(
    truth: &RigidTruth,
    th: &mut f64,
    v: &mut f64,
    tau: f64,
    dt: f64,
    substeps: usize,
) {
    let h = dt / substeps as f64;
    let drive = tau - truth.offset;
    for _ in 0..substeps {
        if *v == 0.0 && drive.abs() <= truth.stiction {
            continue; // stuck
        }
        let sgn = if *v != 0.0 {
            v.signum()
        } else {
            drive.signum()
        };
        let a = (drive - truth.viscous * *v - truth.coulomb * sgn) / truth.inertia;
        let v_new = *v + a * h;
        // Friction cannot reverse the motion within a step: stop at zero.
        *v = if *v != 0.0 && v_new.signum() != v.signum() {
            0.0
        } else {
            v_new
        };
        *th += *v * h;
    }
}

/// Open-loop response to a sampled torque (zero-order hold).
pub fn simulate_rigid_open(truth: RigidTruth, tau: &[f64], dt: f64, substeps: usize) -> Vec<f64> {
    let (mut th, mut v) = (0.0, 0.0);
    tau.iter()
        .map(|&t| {
            let out = th;
            rigid_sample(&truth, &mut th, &mut v, t, dt, substeps);
            out
        })
        .collect()
}

/// A sampled closed-loop log: PD position loop at `1/dt` Hz with zero-order hold, the plant
/// integrated with `substeps` semi-implicit Euler steps per sample, the encoder quantized to
/// `quantum_rad` and the loop fed that quantized angle.
pub struct RigidLog {
    pub theta: Vec<f64>,
    pub tau: Vec<f64>,
    pub reference: Vec<f64>,
}

#[allow(clippy::too_many_arguments)]
pub fn simulate_rigid_pd(
    truth: RigidTruth,
    reference: &dyn Fn(f64) -> f64,
    kp: f64,
    kd: f64,
    dt: f64,
    n: usize,
    substeps: usize,
    quantum_rad: f64,
) -> RigidLog {
    let (mut th, mut v) = (0.0f64, 0.0f64);
    let mut prev_meas = 0.0;
    let mut log = RigidLog {
        theta: Vec::with_capacity(n),
        tau: Vec::with_capacity(n),
        reference: Vec::with_capacity(n),
    };
    for k in 0..n {
        let t = k as f64 * dt;
        let meas = if quantum_rad > 0.0 {
            (th / quantum_rad).round() * quantum_rad
        } else {
            th
        };
        let r = reference(t);
        let r_dot = (reference(t + 1e-6) - reference(t - 1e-6)) / 2e-6;
        let meas_dot = if k == 0 { 0.0 } else { (meas - prev_meas) / dt };
        prev_meas = meas;
        let tau = kp * (r - meas) + kd * (r_dot - meas_dot);
        log.theta.push(meas);
        log.tau.push(tau);
        log.reference.push(r);
        rigid_sample(&truth, &mut th, &mut v, tau, dt, substeps);
    }
    log
}
