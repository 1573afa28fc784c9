//! Controllers as data: a discrete linear control law `u[k] = C(z) (r[k] − y[k])` stated by a
//! run's metadata (issue 32, item 4), so a closed-loop run is replayed with its own loop.
//!
//! `C(z)` is a transfer function in `z⁻¹` (`num = b₀ b₁ …`, `den = 1 a₁ …`) or a SISO state
//! space `x[k+1] = A x[k] + B e[k]`, `u[k] = C x[k] + D e[k]`. The error is the reference
//! (a logged column, or a constant) minus one measured signal (`theta`, `theta_dot` or
//! `force`), and the command may be saturated.
//!
//! # Run metadata (docs/controllers.md)
//!
//! | key | value |
//! |---|---|
//! | `controller` | `discrete` |
//! | `controller_num`, `controller_den` | coefficients in powers of `z⁻¹`, space or comma separated |
//! | `controller_a`, `controller_b`, `controller_c`, `controller_d` | state space, row-major (instead of `num`/`den`) |
//! | `controller_reference` | a column name, or a number (a constant reference) |
//! | `controller_feedback` | `theta`, `theta_dot` or `force` |
//! | `controller_output_min`, `controller_output_max` | optional saturation of the command |
//!
//! # Memory
//!
//! The filter's past errors and commands live in a [`ControllerMemory`] that the simulators
//! make afresh at the start of every run ([`crate::Law::memory`]) and hand to
//! [`crate::Law::step`] each sample. The law itself stays an immutable value: it is shared by
//! reference between threads (`Law: Sync`), cached by the identification problem across
//! thousands of simulations, and compared and serialised, none of which interior mutability
//! (a `RefCell` of history inside the law) would allow without locks or surprises. The
//! stateless laws ignore the memory, so their loops cost what they did (the linear
//! simulator's loop is monomorphised over the law's call and runs a stateless law exactly as
//! before; the criterion benches `closed_loop` and `hybrid` measure the same within noise).
//!
//! # Saturation
//!
//! The transfer-function form feeds back the *saturated* command (`u[k−i]` in the recursion is
//! what was applied): that is the recursion a least-squares fit from the logged, saturated
//! command identifies, and it keeps the filter from winding up. The state-space form clips
//! the output only (its state does not see `u`).
//!
//! # Limitations
//!
//! - One input (the error), one output; no feed-forward path from the reference alone.
//! - A reference column shorter than the run holds its last value.

use crate::error::{Result, SimError};
use serde::{Deserialize, Serialize};

/// The `controller` metadata value of a discrete controller.
pub const DISCRETE: &str = "discrete";

/// The measured signal a controller feeds back.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Feedback {
    /// The joint (hub) angle, rad.
    Theta,
    /// The joint velocity, rad/s.
    ThetaDot,
    /// The contact force, N.
    Force,
}

impl Feedback {
    /// The metadata spelling (`theta`, `theta_dot`, `force`).
    pub fn as_str(&self) -> &'static str {
        match self {
            Feedback::Theta => "theta",
            Feedback::ThetaDot => "theta_dot",
            Feedback::Force => "force",
        }
    }

    /// Parses the metadata spelling.
    pub fn parse(s: &str) -> Option<Feedback> {
        match s.trim() {
            "theta" => Some(Feedback::Theta),
            "theta_dot" => Some(Feedback::ThetaDot),
            "force" => Some(Feedback::Force),
            _ => None,
        }
    }
}

/// The reference the feedback signal is subtracted from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum Reference {
    /// A constant, in the feedback signal's unit.
    Constant {
        /// The value.
        value: f64,
    },
    /// A logged column, one value per controller sample.
    Column {
        /// The column's name (what `controller_reference` says).
        name: String,
        /// Its samples.
        samples: Vec<f64>,
    },
}

impl Reference {
    /// The reference at sample `k` (a column's last value after its end).
    #[inline(always)]
    pub fn at(&self, k: usize) -> f64 {
        match self {
            Reference::Constant { value } => *value,
            Reference::Column { samples, .. } => match samples.get(k) {
                Some(v) => *v,
                None => samples.last().copied().unwrap_or(0.0),
            },
        }
    }
}

/// The linear filter `C(z)` from the error to the command.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "form")]
pub enum ControllerForm {
    /// `C(z) = (b₀ + b₁ z⁻¹ + …) / (1 + a₁ z⁻¹ + …)`, normalised to `den[0] = 1`.
    TransferFunction {
        /// `b₀, b₁, …`.
        num: Vec<f64>,
        /// `1, a₁, a₂, …`.
        den: Vec<f64>,
    },
    /// `x[k+1] = A x[k] + B e[k]`, `u[k] = C x[k] + D e[k]`.
    StateSpace {
        /// `A`, `n × n`, row-major.
        a: Vec<f64>,
        /// `B`, `n`.
        b: Vec<f64>,
        /// `C`, `n`.
        c: Vec<f64>,
        /// `D`.
        d: f64,
    },
}

/// A discrete controller `u[k] = sat(C(z) (r[k] − y[k]))` at the run's sample rate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DiscreteController {
    /// The filter.
    pub form: ControllerForm,
    /// The reference `r`.
    pub reference: Reference,
    /// The measured signal `y`.
    pub feedback: Feedback,
    /// Lowest command (saturation), in the command's unit; `None`: unbounded.
    pub output_min: Option<f64>,
    /// Highest command; `None`: unbounded.
    pub output_max: Option<f64>,
}

/// The past errors and commands (or the state) of a [`DiscreteController`] in one run.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ControllerMemory {
    /// Transfer function: `e[k−1], e[k−2], …` (newest first). State space: unused.
    e_past: Vec<f64>,
    /// Transfer function: `u[k−1], u[k−2], …` (newest first). State space: the state `x[k]`.
    u_past: Vec<f64>,
    /// State space: scratch for `x[k+1]`.
    scratch: Vec<f64>,
}

fn bad(key: &str, value: &str, reason: impl Into<String>) -> SimError {
    SimError::BadController {
        key: key.to_string(),
        value: value.to_string(),
        reason: reason.into(),
    }
}

/// Coefficients from a metadata value: numbers separated by spaces or commas, optionally in
/// brackets.
pub fn parse_coefficients(key: &str, value: &str) -> Result<Vec<f64>> {
    let inner = value.trim().trim_start_matches('[').trim_end_matches(']');
    let mut out = Vec::new();
    for tok in inner
        .split(|c: char| c.is_whitespace() || c == ',')
        .filter(|t| !t.is_empty())
    {
        let v: f64 = tok
            .parse()
            .map_err(|_| bad(key, value, format!("`{tok}` is not a number")))?;
        if !v.is_finite() {
            return Err(bad(key, value, format!("`{tok}` is not finite")));
        }
        out.push(v);
    }
    if out.is_empty() {
        return Err(bad(key, value, "no coefficients"));
    }
    Ok(out)
}

/// Coefficients written back as a metadata value (shortest round-trip decimal, spaces).
pub fn format_coefficients(v: &[f64]) -> String {
    v.iter()
        .map(|x| format!("{x}"))
        .collect::<Vec<_>>()
        .join(" ")
}

impl DiscreteController {
    /// A transfer-function controller; `den[0]` must be non-zero (the coefficients are
    /// divided by it). Errors name the `controller_num` / `controller_den` keys.
    pub fn transfer_function(
        num: Vec<f64>,
        den: Vec<f64>,
        reference: Reference,
        feedback: Feedback,
    ) -> Result<DiscreteController> {
        let show = |v: &[f64]| format_coefficients(v);
        if num.is_empty() || num.iter().any(|v| !v.is_finite()) {
            return Err(bad(
                "controller_num",
                &show(&num),
                "needs at least one finite coefficient",
            ));
        }
        if den.is_empty() || den.iter().any(|v| !v.is_finite()) {
            return Err(bad(
                "controller_den",
                &show(&den),
                "needs at least one finite coefficient",
            ));
        }
        let a0 = den[0];
        if a0 == 0.0 {
            return Err(bad(
                "controller_den",
                &show(&den),
                "the first coefficient (of z^0) must not be 0 (the command would depend on \
                 itself)",
            ));
        }
        Ok(DiscreteController {
            form: ControllerForm::TransferFunction {
                num: num.iter().map(|b| b / a0).collect(),
                den: den.iter().map(|a| a / a0).collect(),
            },
            reference,
            feedback,
            output_min: None,
            output_max: None,
        })
    }

    /// A state-space controller (`a` is `n × n` row-major, `b` and `c` have `n` entries).
    pub fn state_space(
        a: Vec<f64>,
        b: Vec<f64>,
        c: Vec<f64>,
        d: f64,
        reference: Reference,
        feedback: Feedback,
    ) -> Result<DiscreteController> {
        let n = b.len();
        let show = format_coefficients;
        if a.len() != n * n {
            return Err(bad(
                "controller_a",
                &show(&a),
                format!(
                    "has {} entries; a state of {n} (the length of controller_b) needs {}",
                    a.len(),
                    n * n
                ),
            ));
        }
        if c.len() != n {
            return Err(bad(
                "controller_c",
                &show(&c),
                format!("has {} entries; controller_b has {n}", c.len()),
            ));
        }
        for (key, v) in [
            ("controller_a", &a),
            ("controller_b", &b),
            ("controller_c", &c),
        ] {
            if v.iter().any(|x| !x.is_finite()) {
                return Err(bad(key, &show(v), "not finite"));
            }
        }
        if !d.is_finite() {
            return Err(bad("controller_d", &format!("{d}"), "not finite"));
        }
        Ok(DiscreteController {
            form: ControllerForm::StateSpace { a, b, c, d },
            reference,
            feedback,
            output_min: None,
            output_max: None,
        })
    }

    /// With the command saturated to `[min, max]` (either may be absent); `min < max`.
    pub fn with_limits(mut self, min: Option<f64>, max: Option<f64>) -> Result<Self> {
        for (key, v) in [
            ("controller_output_min", min),
            ("controller_output_max", max),
        ] {
            if let Some(v) = v.filter(|v| !v.is_finite()) {
                return Err(bad(key, &format!("{v}"), "not finite"));
            }
        }
        if let (Some(lo), Some(hi)) = (min, max) {
            if lo >= hi {
                return Err(bad(
                    "controller_output_min",
                    &format!("{lo}"),
                    format!("must be below controller_output_max = {hi}"),
                ));
            }
        }
        self.output_min = min;
        self.output_max = max;
        Ok(self)
    }

    /// From a run's metadata (the keys of the module docs); `column` looks up a logged column
    /// by name (for `controller_reference`). Every error names the key and says what is
    /// wrong. The `controller` key itself is not checked here.
    pub fn from_metadata(
        metadata: &[(String, String)],
        column: &dyn Fn(&str) -> Option<Vec<f64>>,
    ) -> Result<DiscreteController> {
        let get = |k: &str| {
            metadata
                .iter()
                .find(|(key, _)| key == k)
                .map(|(_, v)| v.trim())
        };
        let coeffs = |k: &str| get(k).map(|v| parse_coefficients(k, v)).transpose();
        let scalar = |k: &str| -> Result<Option<f64>> {
            match get(k) {
                None => Ok(None),
                Some(v) => v
                    .parse::<f64>()
                    .ok()
                    .filter(|x| x.is_finite())
                    .map(Some)
                    .ok_or_else(|| bad(k, v, "not a finite number")),
            }
        };
        let feedback = match get("controller_feedback") {
            None => {
                return Err(bad(
                    "controller_feedback",
                    "",
                    "missing: state the fed-back signal (theta, theta_dot or force)",
                ))
            }
            Some(v) => Feedback::parse(v)
                .ok_or_else(|| bad("controller_feedback", v, "want theta, theta_dot or force"))?,
        };
        let reference = match get("controller_reference") {
            None | Some("") => {
                return Err(bad(
                    "controller_reference",
                    "",
                    "missing: state a column name, or a number for a constant reference \
                     (0 for a regulator)",
                ))
            }
            Some(v) => match v.parse::<f64>() {
                Ok(x) if x.is_finite() => Reference::Constant { value: x },
                Ok(_) => return Err(bad("controller_reference", v, "not finite")),
                Err(_) => match column(v) {
                    Some(samples) => {
                        if let Some(i) = samples.iter().position(|x| !x.is_finite()) {
                            return Err(bad(
                                "controller_reference",
                                v,
                                format!("the column has a non-finite value at sample {i}"),
                            ));
                        }
                        Reference::Column {
                            name: v.to_string(),
                            samples,
                        }
                    }
                    None => {
                        return Err(bad(
                            "controller_reference",
                            v,
                            "no such column in the run (and not a number)",
                        ))
                    }
                },
            },
        };
        let tf = (coeffs("controller_num")?, coeffs("controller_den")?);
        let ss = [
            "controller_a",
            "controller_b",
            "controller_c",
            "controller_d",
        ]
        .iter()
        .find(|k| get(k).is_some());
        let c = match (tf, ss) {
            ((Some(_), _) | (_, Some(_)), Some(k)) => {
                return Err(bad(
                    k,
                    get(k).unwrap_or(""),
                    "give either controller_num/controller_den or the state space \
                     controller_a..controller_d, not both",
                ))
            }
            ((Some(num), Some(den)), None) => {
                DiscreteController::transfer_function(num, den, reference, feedback)?
            }
            ((Some(_), None), None) => {
                return Err(bad(
                    "controller_den",
                    "",
                    "missing (controller_num is given)",
                ))
            }
            ((None, Some(_)), None) => {
                return Err(bad(
                    "controller_num",
                    "",
                    "missing (controller_den is given)",
                ))
            }
            ((None, None), Some(_)) => {
                let need = |k: &str| -> Result<Vec<f64>> {
                    coeffs(k)?.ok_or_else(|| bad(k, "", "missing (state space needs a, b, c, d)"))
                };
                let d = scalar("controller_d")?.ok_or_else(|| {
                    bad("controller_d", "", "missing (state space needs a, b, c, d)")
                })?;
                DiscreteController::state_space(
                    need("controller_a")?,
                    need("controller_b")?,
                    need("controller_c")?,
                    d,
                    reference,
                    feedback,
                )?
            }
            ((None, None), None) => {
                return Err(bad(
                    "controller_num",
                    "",
                    "missing: a discrete controller needs controller_num and controller_den \
                     (or controller_a..controller_d)",
                ))
            }
        };
        c.with_limits(
            scalar("controller_output_min")?,
            scalar("controller_output_max")?,
        )
    }

    /// The metadata keys that state this controller (with `controller = discrete`): what
    /// [`DiscreteController::from_metadata`] reads back.
    pub fn metadata(&self) -> Vec<(String, String)> {
        let mut md = vec![("controller".to_string(), DISCRETE.to_string())];
        match &self.form {
            ControllerForm::TransferFunction { num, den } => {
                md.push(("controller_num".into(), format_coefficients(num)));
                md.push(("controller_den".into(), format_coefficients(den)));
            }
            ControllerForm::StateSpace { a, b, c, d } => {
                md.push(("controller_a".into(), format_coefficients(a)));
                md.push(("controller_b".into(), format_coefficients(b)));
                md.push(("controller_c".into(), format_coefficients(c)));
                md.push(("controller_d".into(), format!("{d}")));
            }
        }
        md.push((
            "controller_reference".into(),
            match &self.reference {
                Reference::Constant { value } => format!("{value}"),
                Reference::Column { name, .. } => name.clone(),
            },
        ));
        md.push(("controller_feedback".into(), self.feedback.as_str().into()));
        if let Some(v) = self.output_min {
            md.push(("controller_output_min".into(), format!("{v}")));
        }
        if let Some(v) = self.output_max {
            md.push(("controller_output_max".into(), format!("{v}")));
        }
        md
    }

    /// Fresh memory (at rest: past errors, commands and state zero) for one run.
    pub fn memory(&self) -> ControllerMemory {
        match &self.form {
            ControllerForm::TransferFunction { num, den } => ControllerMemory {
                e_past: vec![0.0; num.len().saturating_sub(1)],
                u_past: vec![0.0; den.len().saturating_sub(1)],
                scratch: Vec::new(),
            },
            ControllerForm::StateSpace { b, .. } => ControllerMemory {
                e_past: Vec::new(),
                u_past: vec![0.0; b.len()],
                scratch: vec![0.0; b.len()],
            },
        }
    }

    /// The command at sample `k` from the measured signals; advances `mem` by one sample.
    #[inline]
    pub fn step(
        &self,
        mem: &mut ControllerMemory,
        k: usize,
        force_n: f64,
        theta: f64,
        theta_dot: f64,
    ) -> f64 {
        let y = match self.feedback {
            Feedback::Theta => theta,
            Feedback::ThetaDot => theta_dot,
            Feedback::Force => force_n,
        };
        let e = self.reference.at(k) - y;
        match &self.form {
            ControllerForm::TransferFunction { num, den } => {
                let mut u = num[0] * e;
                for (b, ep) in num[1..].iter().zip(&mem.e_past) {
                    u += b * ep;
                }
                for (a, up) in den[1..].iter().zip(&mem.u_past) {
                    u -= a * up;
                }
                let u = self.saturate(u);
                shift_in(&mut mem.e_past, e);
                shift_in(&mut mem.u_past, u);
                u
            }
            ControllerForm::StateSpace { a, b, c, d } => {
                let n = b.len();
                let x = &mem.u_past;
                let u = d * e + c.iter().zip(x).map(|(c, x)| c * x).sum::<f64>();
                for i in 0..n {
                    mem.scratch[i] = b[i] * e
                        + a[i * n..i * n + n]
                            .iter()
                            .zip(x)
                            .map(|(a, x)| a * x)
                            .sum::<f64>();
                }
                std::mem::swap(&mut mem.u_past, &mut mem.scratch);
                self.saturate(u)
            }
        }
    }

    #[inline(always)]
    fn saturate(&self, u: f64) -> f64 {
        let u = match self.output_max {
            Some(hi) if u > hi => hi,
            _ => u,
        };
        match self.output_min {
            Some(lo) if u < lo => lo,
            _ => u,
        }
    }

    /// `C(e^{jωT})` at `f_hz` for sample period `sample_period_s`, as `(re, im)`.
    pub fn frequency_response(&self, f_hz: f64, sample_period_s: f64) -> (f64, f64) {
        use nalgebra::{Complex, DMatrix, DVector};
        let w = std::f64::consts::TAU * f_hz * sample_period_s;
        match &self.form {
            ControllerForm::TransferFunction { num, den } => {
                let (n, d) = (poly_at(num, w), poly_at(den, w));
                let h = n / d;
                (h.re, h.im)
            }
            ControllerForm::StateSpace { a, b, c, d } => {
                let n = b.len();
                let z = Complex::from_polar(1.0, w);
                let m = DMatrix::from_fn(n, n, |i, j| {
                    let diag = if i == j { z } else { Complex::new(0.0, 0.0) };
                    diag - Complex::new(a[i * n + j], 0.0)
                });
                let rhs = DVector::from_fn(n, |i, _| Complex::new(b[i], 0.0));
                let x = m.lu().solve(&rhs).unwrap_or(DVector::zeros(n));
                let h = (0..n).fold(Complex::new(*d, 0.0), |s, i| s + x[i] * c[i]);
                (h.re, h.im)
            }
        }
    }
}

/// `Σ p_i e^{−jωi}`.
fn poly_at(p: &[f64], w: f64) -> nalgebra::Complex<f64> {
    p.iter()
        .enumerate()
        .fold(nalgebra::Complex::new(0.0, 0.0), |s, (i, c)| {
            s + nalgebra::Complex::from_polar(*c, -w * i as f64)
        })
}

/// Pushes `v` in front of a newest-first history of fixed length.
#[inline(always)]
fn shift_in(hist: &mut [f64], v: f64) {
    let n = hist.len();
    if n > 0 {
        hist.copy_within(0..n - 1, 1);
        hist[0] = v;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    fn md(pairs: &[(&str, &str)]) -> Vec<(String, String)> {
        pairs
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect()
    }

    /// A random stable denominator `1 + a₁ z⁻¹ + …` from poles drawn inside the unit disc.
    fn stable_den(rng: &mut Rng, order: usize) -> Vec<f64> {
        let mut den = vec![1.0];
        let mut left = order;
        while left > 0 {
            if left >= 2 && rng.uniform() < 0.5 {
                let (r, th) = (rng.range(0.2, 0.95), rng.range(0.1, 3.0));
                // (1 − p z⁻¹)(1 − p̄ z⁻¹) = 1 − 2 r cos θ z⁻¹ + r² z⁻²
                den = convolve(&den, &[1.0, -2.0 * r * th.cos(), r * r]);
                left -= 2;
            } else {
                den = convolve(&den, &[1.0, -rng.range(-0.9, 0.95)]);
                left -= 1;
            }
        }
        den
    }

    fn convolve(a: &[f64], b: &[f64]) -> Vec<f64> {
        let mut out = vec![0.0; a.len() + b.len() - 1];
        for (i, x) in a.iter().enumerate() {
            for (j, y) in b.iter().enumerate() {
                out[i + j] += x * y;
            }
        }
        out
    }

    /// Direct form II transposed (a different realisation from the direct form I of
    /// [`DiscreteController::step`]), unsaturated.
    fn df2t(num: &[f64], den: &[f64], e: &[f64]) -> Vec<f64> {
        let n = num.len().max(den.len());
        let b: Vec<f64> = (0..n)
            .map(|i| num.get(i).copied().unwrap_or(0.0) / den[0])
            .collect();
        let a: Vec<f64> = (0..n)
            .map(|i| den.get(i).copied().unwrap_or(0.0) / den[0])
            .collect();
        let mut s = vec![0.0; n];
        e.iter()
            .map(|&x| {
                let y = b[0] * x + s[0];
                for i in 1..n {
                    let next = if i < n - 1 { s[i] } else { 0.0 };
                    s[i - 1] = b[i] * x - a[i] * y + next;
                }
                y
            })
            .collect()
    }

    /// The controllable canonical state space of `num/den` (normalised, `den[0] = 1`).
    fn canonical(num: &[f64], den: &[f64]) -> (Vec<f64>, Vec<f64>, Vec<f64>, f64) {
        let n = num.len().max(den.len()) - 1;
        let b: Vec<f64> = (0..=n)
            .map(|i| num.get(i).copied().unwrap_or(0.0) / den[0])
            .collect();
        let a: Vec<f64> = (0..=n)
            .map(|i| den.get(i).copied().unwrap_or(0.0) / den[0])
            .collect();
        let mut am = vec![0.0; n * n];
        for j in 0..n {
            am[j] = -a[j + 1];
        }
        for i in 1..n {
            am[i * n + i - 1] = 1.0;
        }
        let mut bm = vec![0.0; n];
        bm[0] = 1.0;
        let cm: Vec<f64> = (0..n).map(|j| b[j + 1] - b[0] * a[j + 1]).collect();
        (am, bm, cm, b[0])
    }

    #[test]
    fn transfer_function_and_state_space_agree_with_direct_form_ii() {
        for seed in 1..=12u64 {
            let mut rng = Rng::new(seed * 7919);
            let na = 1 + (rng.uniform() * 4.0) as usize;
            let nb = (rng.uniform() * 5.0) as usize;
            let mut den = stable_den(&mut rng, na);
            let scale = rng.range(0.5, 3.0);
            for a in den.iter_mut() {
                *a *= scale; // not normalised: the constructor divides by den[0]
            }
            let num: Vec<f64> = (0..=nb).map(|_| rng.normal()).collect();
            let n = 500;
            let r: Vec<f64> = (0..n).map(|_| rng.normal()).collect();
            let y: Vec<f64> = (0..n).map(|_| 0.3 * rng.normal()).collect();
            let e: Vec<f64> = r.iter().zip(&y).map(|(r, y)| r - y).collect();
            let want = df2t(&num, &den, &e);
            let reference = Reference::Column {
                name: "r".into(),
                samples: r.clone(),
            };
            let tf = DiscreteController::transfer_function(
                num.clone(),
                den.clone(),
                reference.clone(),
                Feedback::Theta,
            )
            .unwrap();
            let (a, b, c, d) = canonical(&num, &den);
            let ss =
                DiscreteController::state_space(a, b, c, d, reference, Feedback::Theta).unwrap();
            let (mut m1, mut m2) = (tf.memory(), ss.memory());
            for k in 0..n {
                let u1 = tf.step(&mut m1, k, 0.0, y[k], 0.0);
                let u2 = ss.step(&mut m2, k, 0.0, y[k], 0.0);
                let tol = 1e-9 * (1.0 + want[k].abs());
                assert!(
                    (u1 - want[k]).abs() < tol,
                    "seed {seed} k {k}: tf {u1} vs {}",
                    want[k]
                );
                assert!(
                    (u2 - want[k]).abs() < tol,
                    "seed {seed} k {k}: ss {u2} vs {}",
                    want[k]
                );
            }
            // frequency responses of the two forms agree, and match the TF evaluated here
            for f in [0.5, 5.0, 50.0, 200.0] {
                let (r1, i1) = tf.frequency_response(f, 1e-3);
                let (r2, i2) = ss.frequency_response(f, 1e-3);
                assert!(
                    (r1 - r2).hypot(i1 - i2) < 1e-9 * (1.0 + r1.hypot(i1)),
                    "seed {seed}"
                );
            }
        }
    }

    #[test]
    fn saturation_clips_and_is_fed_back() {
        // A pure integrator u[k] = u[k−1] + e[k], limits ±1: the command stays at the limit
        // and leaves it as soon as the error changes sign (no wind-up).
        let c = DiscreteController::transfer_function(
            vec![1.0],
            vec![1.0, -1.0],
            Reference::Constant { value: 1.0 },
            Feedback::Theta,
        )
        .unwrap()
        .with_limits(Some(-1.0), Some(1.0))
        .unwrap();
        let mut m = c.memory();
        let u: Vec<f64> = (0..10)
            .map(|k| c.step(&mut m, k, 0.0, if k < 5 { 0.0 } else { 1.5 }, 0.0))
            .collect();
        assert_eq!(&u[..5], &[1.0; 5]);
        assert_eq!(u[5], 0.5);
    }

    #[test]
    fn metadata_round_trips() {
        let cols = |name: &str| (name == "u").then(|| vec![1.0, 2.0, 3.0]);
        let m = md(&[
            ("controller", "discrete"),
            ("controller_num", "0.5, -0.25 0.125"),
            ("controller_den", "[2 -1]"),
            ("controller_reference", "u"),
            ("controller_feedback", "theta_dot"),
            ("controller_output_max", "200"),
            ("controller_output_min", "-200"),
        ]);
        let c = DiscreteController::from_metadata(&m, &cols).unwrap();
        assert_eq!(
            c.form,
            ControllerForm::TransferFunction {
                num: vec![0.25, -0.125, 0.0625],
                den: vec![1.0, -0.5]
            }
        );
        assert_eq!(c.feedback, Feedback::ThetaDot);
        assert_eq!((c.output_min, c.output_max), (Some(-200.0), Some(200.0)));
        let again = DiscreteController::from_metadata(&c.metadata(), &cols).unwrap();
        assert_eq!(again, c);
        let ss = md(&[
            ("controller_a", "0.5 0.1 0 0.2"),
            ("controller_b", "1 0"),
            ("controller_c", "0.3 0.4"),
            ("controller_d", "0.1"),
            ("controller_reference", "0"),
            ("controller_feedback", "force"),
        ]);
        let c = DiscreteController::from_metadata(&ss, &cols).unwrap();
        assert_eq!(c.reference, Reference::Constant { value: 0.0 });
        assert_eq!(
            DiscreteController::from_metadata(&c.metadata(), &cols).unwrap(),
            c
        );
    }

    #[test]
    fn bad_metadata_names_the_key() {
        let cols = |name: &str| (name == "u").then(|| vec![1.0, 2.0]);
        let base = [
            ("controller_num", "1 0.5"),
            ("controller_den", "1 -0.5"),
            ("controller_reference", "u"),
            ("controller_feedback", "theta"),
        ];
        let with = |key: &str, value: Option<&str>| {
            let mut m: Vec<(String, String)> = base
                .iter()
                .filter(|(k, _)| *k != key)
                .map(|(k, v)| (k.to_string(), v.to_string()))
                .collect();
            if let Some(v) = value {
                m.push((key.to_string(), v.to_string()));
            }
            DiscreteController::from_metadata(&m, &cols)
                .unwrap_err()
                .to_string()
        };
        for (key, value, says) in [
            ("controller_num", Some("1 x"), "`x` is not a number"),
            ("controller_num", Some(""), "no coefficients"),
            ("controller_den", Some("0 1"), "must not be 0"),
            ("controller_den", None, "missing"),
            ("controller_num", None, "missing"),
            (
                "controller_feedback",
                Some("tip"),
                "want theta, theta_dot or force",
            ),
            ("controller_feedback", None, "missing"),
            ("controller_reference", Some("w"), "no such column"),
            ("controller_reference", None, "missing"),
            ("controller_output_max", Some("abc"), "not a finite number"),
            ("controller_a", Some("1"), "not both"),
        ] {
            let msg = with(key, value);
            assert!(msg.contains(key), "{key}: {msg}");
            assert!(msg.contains(says), "{key}: {msg}");
        }
        let m = md(&[
            ("controller_num", "1"),
            ("controller_den", "1"),
            ("controller_reference", "0"),
            ("controller_feedback", "theta"),
            ("controller_output_min", "5"),
            ("controller_output_max", "1"),
        ]);
        let msg = DiscreteController::from_metadata(&m, &cols)
            .unwrap_err()
            .to_string();
        assert!(msg.contains("controller_output_min"), "{msg}");
        let m = md(&[
            ("controller_a", "1 0 0"),
            ("controller_b", "1 0"),
            ("controller_c", "1 0"),
            ("controller_d", "0"),
            ("controller_reference", "0"),
            ("controller_feedback", "theta"),
        ]);
        let msg = DiscreteController::from_metadata(&m, &cols)
            .unwrap_err()
            .to_string();
        assert!(
            msg.contains("controller_a") && msg.contains("needs 4"),
            "{msg}"
        );
    }
}
