//! The measurement chain at the controller samples, shared by the modal hybrid simulator
//! ([`crate::hybrid`]) and the finite-element one ([`crate::fe`]): Gaussian noise on the
//! force, the hub angle and rate and the strain, quantisation to the Fig. 4 chain's counts
//! (A/D for force and tachometer, encoder for the angle, D/A for the command) and the
//! torque limit. The noise is drawn in a fixed order per sample (force, angle, rate, then
//! strain), each only when its standard deviation is positive, so a run's noise depends on
//! its seed alone.

use crate::model::{ArmModel, Measurement};
use crate::rng::Rng;

/// One run's measurement chain.
pub(crate) struct Sampler {
    meas: Measurement,
    q_force: Option<f64>,
    q_theta: Option<f64>,
    q_vel: Option<f64>,
    q_tau: Option<f64>,
    gain: f64,
    limit_nm: Option<f64>,
    rng: Rng,
}

impl Sampler {
    /// The chain of `model` (its measurement settings, signal chain and torque limit), the
    /// noise seeded by `seed`.
    pub(crate) fn new(model: &ArmModel, seed: u64) -> Sampler {
        let chain = model.chain.as_ref();
        Sampler {
            meas: model.measurement.clone(),
            q_force: chain.map(|c| c.force_per_count_n()),
            q_theta: chain.map(|c| c.angle_per_count_rad()),
            q_vel: chain.map(|c| c.velocity_per_count_rad_s()),
            q_tau: chain.map(|c| c.torque_per_count_nm()),
            gain: model.input_gain(),
            limit_nm: model.effects.torque_saturation_nm,
            rng: Rng::new(seed),
        }
    }

    fn quant(&self, v: f64, step: Option<f64>) -> f64 {
        match step {
            Some(s) if self.meas.quantize && s > 0.0 => (v / s).round() * s,
            _ => v,
        }
    }

    fn noise(&mut self, sd: f64) -> f64 {
        if sd > 0.0 {
            sd * self.rng.normal()
        } else {
            0.0
        }
    }

    /// The measured force, hub angle and hub rate of one sample from their true values.
    pub(crate) fn signals(&mut self, force: f64, theta: f64, theta_dot: f64) -> (f64, f64, f64) {
        let f = force + self.noise(self.meas.force_noise_n);
        let f = self.quant(f, self.q_force);
        let th = theta + self.noise(self.meas.theta_noise_rad);
        let th = self.quant(th, self.q_theta);
        let thd = theta_dot + self.noise(self.meas.theta_dot_noise_rad_s);
        let thd = self.quant(thd, self.q_vel);
        (f, th, thd)
    }

    /// The measured strain of one sample (noise, no quantisation: the gauge's amplifier is
    /// not in the Fig. 4 chain).
    pub(crate) fn strain(&mut self, strain: f64) -> f64 {
        strain + self.noise(self.meas.strain_noise)
    }

    /// The torque applied for a command: quantised to D/A counts, times the command gain
    /// (1 unless the rig states one), then limited.
    pub(crate) fn applied(&self, u: f64) -> f64 {
        let ua = self.gain * self.quant(u, self.q_tau);
        match self.limit_nm {
            Some(l) => ua.clamp(-l, l),
            None => ua,
        }
    }
}
