//! Issue 5's tolerances, shared by the identify and diagnose sweeps.

/// Issue-5 tolerance: relative, or (delay) absolute in samples; `∞` for the parameters the
/// issue gives none (viscous friction, torque limit, contact gap and restitution).
pub fn tolerance(name: &str) -> f64 {
    if name == "actuation_delay_s" {
        0.5
    } else if name == "sensor_filter_hz" {
        0.15
    } else if name.ends_with("_hz") {
        0.01
    } else if name.ends_with("_zeta") {
        0.2
    } else if name.starts_with("friction_static") || name.starts_with("friction_coulomb") {
        0.1
    } else if name == "sensor_stiffness_n_per_m" {
        0.03
    } else {
        f64::INFINITY
    }
}

/// Error of an estimate: relative, the delay in samples of `ts` seconds.
pub fn error(name: &str, v: f64, t: f64, ts: f64) -> f64 {
    if name == "actuation_delay_s" {
        (v - t) / ts
    } else {
        v / t - 1.0
    }
}
