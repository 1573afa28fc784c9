//! Residual signatures: numbers computed from the measured runs and the current model's
//! simulation of them together, each with a threshold set by the measurement noise, each
//! pointing to the effects that would produce it.
//!
//! Noise levels come from the data ([`crate::problem::noise_sigma`]: third differences,
//! floored at the quantisation step / √12); a sample is "at zero" when it is within
//! `3σ + q` of zero (`q` one A/D count).

use crate::campaign::FitRun;
use crate::problem::noise_sigma;
use crate::spectral::{find_resonances_frf, frf_h1, PeakConfig, Resonance, WelchConfig};
use flexarm_simulate::{ArmModel, Trace};
use serde::{Deserialize, Serialize};

/// One residual signature.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Signature {
    /// `separation`, `impacts`, `delay`, `stick`, `damping`, `missing_mode`, `filter`,
    /// `saturation`, `resonances`.
    pub name: String,
    /// The measured number.
    pub value: f64,
    /// The threshold it is compared with (from the noise level).
    pub threshold: f64,
    /// Unit of `value` and `threshold`.
    pub unit: String,
    /// `value > threshold`.
    pub fired: bool,
    /// Effects that produce this signature (cli.md names).
    pub points_to: Vec<String>,
    /// What was measured, in words with numbers.
    pub detail: String,
    /// Starting values suggested by the measurement (parameter name, value).
    pub initial: Vec<(String, f64)>,
    /// How many runs it was measured on: 0 when the campaign has no run of the kind it
    /// reads (a force signature on runs without force, a step signature without steps),
    /// so that its silence is no evidence against the effects it points to.
    #[serde(default)]
    pub runs: usize,
}

impl Signature {
    fn new(
        name: &str,
        value: f64,
        threshold: f64,
        unit: &str,
        points_to: &[&str],
        detail: String,
    ) -> Signature {
        Signature {
            name: name.into(),
            value,
            threshold,
            unit: unit.into(),
            fired: value.is_finite() && value > threshold,
            points_to: points_to.iter().map(|s| s.to_string()).collect(),
            detail,
            initial: Vec::new(),
            runs: 0,
        }
    }

    fn on_runs(mut self, runs: usize) -> Signature {
        self.runs = runs;
        self
    }
}

/// Quantisation steps of the rig's chain (force N, angle rad, velocity rad/s, torque N·m).
fn quanta(model: &ArmModel) -> (f64, f64, f64, f64) {
    match &model.chain {
        Some(c) => (
            c.force_per_count_n(),
            c.angle_per_count_rad(),
            c.velocity_per_count_rad_s(),
            c.torque_per_count_nm(),
        ),
        None => (0.0, 0.0, 0.0, 0.0),
    }
}

/// Maximal runs `[start, end)` of consecutive `true`.
fn intervals(mask: &[bool]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut start = None;
    for (i, &m) in mask.iter().enumerate() {
        match (m, start) {
            (true, None) => start = Some(i),
            (false, Some(s)) => {
                out.push((s, i));
                start = None;
            }
            _ => {}
        }
    }
    if let Some(s) = start {
        out.push((s, mask.len()));
    }
    out
}

fn mean_sd(x: &[f64]) -> (f64, f64) {
    if x.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let m = x.iter().sum::<f64>() / x.len() as f64;
    let v =
        x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / x.len().max(2).saturating_sub(1) as f64;
    (m, v.sqrt())
}

/// First sample where the command exceeds 5 % of its largest magnitude (runs start at
/// rest with zero torque before the first sample, so a step at `t = 0` has onset 0).
fn command_onset(tau: &[f64]) -> Option<usize> {
    let range = tau.iter().map(|v| v.abs()).fold(0.0, f64::max);
    if range <= 0.0 {
        return None;
    }
    tau.iter().position(|v| v.abs() > 0.05 * range)
}

/// Centred 5-sample mean: the free sensor's own ringing (hundreds of Hz) averages out, a
/// force that is really at zero stays there.
fn smooth5(x: &[f64]) -> Vec<f64> {
    let n = x.len();
    (0..n)
        .map(|k| {
            let a = k.saturating_sub(2);
            let b = (k + 3).min(n);
            x[a..b].iter().sum::<f64>() / (b - a) as f64
        })
        .collect()
}

/// Whether a run is an open-loop step from rest (the delay and separation story).
fn is_step(r: &FitRun) -> bool {
    r.experiment == "step" || (r.meta("controller") == Some("open_loop") && r.contact)
}

/// Everything the signatures need about one run: measured and simulated signals.
pub struct RunView<'a> {
    /// The measured run.
    pub run: &'a FitRun,
    /// The current model's noise-free simulation of it (`None`: it failed).
    pub sim: Option<&'a Trace>,
}

/// All signatures of a campaign against the current model's simulations.
pub fn compute(model: &ArmModel, views: &[RunView<'_>]) -> Vec<Signature> {
    let (qf, qa, qv, _qt) = quanta(model);
    let has = |n: &str| model.effects.names().contains(&n);
    let mut out = vec![
        separation(views, qf),
        impacts(views, qf),
        delay(views, qa, qf),
        stick(views, qv),
        damping(model, views, qf),
        missing_mode(model, views),
        filter(views, qf),
        saturation(views, qa, qf),
        resonances(model, views),
    ];
    // An effect that is already in the model cannot be proposed again.
    for s in out.iter_mut() {
        s.points_to.retain(|e| !has(e));
    }
    out
}

/// Force pinned at zero while the model predicts tension (negative contact force).
fn separation(views: &[RunView<'_>], qf: f64) -> Signature {
    let mut n_sep = 0usize;
    let mut n_tension = 0usize;
    let mut best: Option<(f64, f64, f64, f64, f64, String)> = None; // (len_ms, start_ms, pred, mean, sd, run)
    let (mut thr_n, mut thr_sigma) = (0.0, 0.0);
    let mut used = 0usize;
    for v in views {
        let (Some(f), Some(sim)) = (&v.run.force, v.sim) else {
            continue;
        };
        if !v.run.contact || sim.force.len() != f.len() {
            continue;
        }
        used += 1;
        let sf = noise_sigma(f, qf / 12f64.sqrt());
        let zero = 3.0 * sf + qf;
        let tension = zero + 3.0 * sf;
        if tension > thr_n {
            thr_n = tension;
            thr_sigma = 3.0 * sf;
        }
        let fs5 = smooth5(f);
        let mask: Vec<bool> = fs5
            .iter()
            .zip(&sim.force)
            .map(|(m, p)| m.abs() <= zero && *p < -tension)
            .collect();
        n_tension += sim.force.iter().filter(|p| **p < -tension).count();
        let ts = v.run.sample_period_s;
        let onset = command_onset(&v.run.tau_cmd).unwrap_or(0);
        for (a, b) in intervals(&mask) {
            n_sep += b - a;
            let len_ms = (b - a) as f64 * ts * 1e3;
            if best.as_ref().map(|x| len_ms > x.0).unwrap_or(true) {
                let pred = sim.force[a..b]
                    .iter()
                    .cloned()
                    .fold(f64::INFINITY, f64::min);
                let (m, s) = mean_sd(&f[a..b]);
                let start_ms = (a as f64 - onset as f64) * ts * 1e3;
                best = Some((len_ms, start_ms, pred, m, s, v.run.run_id.clone()));
            }
        }
    }
    // A locked contact reads the predicted tension within noise: a pinned sample needs a
    // > 3σ excursion, so more than 1 % of the tension samples (and at least 5) is a finding.
    let threshold = (0.01 * n_tension as f64).max(5.0);
    let detail = match &best {
        Some((len_ms, start_ms, pred, m, s, run)) => format!(
            "{n_sep} samples of force pinned at zero (|f| ≤ {:.3} N) while the model predicts \
             tension; longest in `{run}`: the model predicts {:.3} N tension {:.0} ms after the \
             command, the measured force stays at {:.3} ± {:.3} N for {:.0} ms",
            thr_n - thr_sigma,
            -pred,
            start_ms.max(0.0),
            m,
            s,
            len_ms
        ),
        None => format!(
            "no force pinned at zero while the model predicts tension ({n_tension} tension samples)"
        ),
    };
    Signature::new(
        "separation",
        n_sep as f64,
        threshold,
        "samples",
        &["contact_separation"],
        detail,
    )
    .on_runs(used)
}

/// Force spikes after intervals at zero: count in the data beyond the model's own count.
fn impacts(views: &[RunView<'_>], qf: f64) -> Signature {
    let count = |f: &[f64], zero: f64, rise: f64| -> (usize, Vec<f64>, Vec<usize>) {
        let at_zero: Vec<bool> = smooth5(f).iter().map(|v| v.abs() <= zero).collect();
        let mut n = 0;
        let mut peaks = Vec::new();
        let mut zlens = Vec::new();
        for (a, b) in intervals(&at_zero) {
            if b - a < 2 || b >= f.len() || a == 0 {
                continue;
            }
            let end = (b + 20).min(f.len());
            let pk = f[b..end].iter().cloned().fold(f64::MIN, f64::max);
            if pk > rise {
                n += 1;
                peaks.push(pk);
                zlens.push(b - a);
            }
        }
        (n, peaks, zlens)
    };
    let (mut n_meas, mut n_model) = (0usize, 0usize);
    let mut peaks = Vec::new();
    let mut zlens = Vec::new();
    let mut ts = 1e-3;
    let mut used = 0usize;
    for v in views {
        let (Some(f), Some(sim)) = (&v.run.force, v.sim) else {
            continue;
        };
        if !v.run.contact || sim.force.len() != f.len() {
            continue;
        }
        used += 1;
        ts = v.run.sample_period_s;
        let sf = noise_sigma(f, qf / 12f64.sqrt());
        let zero = 3.0 * sf + qf;
        let rise = zero + 10.0 * sf;
        let (n, p, z) = count(f, zero, rise);
        n_meas += n;
        peaks.extend(p);
        zlens.extend(z);
        n_model += count(&sim.force, zero, rise).0;
    }
    let excess = n_meas as f64 - n_model as f64;
    peaks.sort_by(f64::total_cmp);
    zlens.sort();
    let detail = if n_meas > 0 {
        format!(
            "{n_meas} force spikes after intervals at zero (model: {n_model}); peak median \
             {:.3} N, max {:.3} N; zero intervals median {:.0} ms",
            peaks[peaks.len() / 2],
            peaks[peaks.len() - 1],
            zlens[zlens.len() / 2] as f64 * ts * 1e3
        )
    } else {
        format!("no force spikes after intervals at zero (model: {n_model})")
    };
    Signature::new(
        "impacts",
        excess,
        2.0,
        "impacts",
        &["contact_separation"],
        detail,
    )
    .on_runs(used)
}

/// Sum of squares of `y[k0..k0+w]` against `yhat` shifted later by `d` samples.
fn shifted_sse(y: &[f64], yhat: &[f64], k0: usize, w: usize, d: f64) -> f64 {
    let mut s = 0.0;
    for k in k0..(k0 + w).min(y.len()) {
        let t = k as f64 - d;
        let i = t.floor();
        let fr = t - i;
        let i = i as i64;
        let at = |j: i64| {
            if j < 0 {
                yhat[0]
            } else {
                yhat[(j as usize).min(yhat.len() - 1)]
            }
        };
        let v = at(i) * (1.0 - fr) + at(i + 1) * fr;
        s += (y[k] - v).powi(2);
    }
    s
}

/// Lag between command and response beyond the model's own: the time shift of the
/// simulated joint angle that best matches the measured one over the first 30 ms after a
/// step, and the force's first departure from zero, measured vs model.
fn delay(views: &[RunView<'_>], qa: f64, qf: f64) -> Signature {
    let mut shifts = Vec::new();
    let mut force_lags = Vec::new();
    // (measured, model) time to half the first 100 ms peak of the force rise, and the level.
    let mut rises: Vec<(f64, f64, f64)> = Vec::new();
    let mut ts = 1e-3;
    for v in views {
        let (Some(th), Some(sim)) = (&v.run.theta, v.sim) else {
            continue;
        };
        if !is_step(v.run) || sim.theta.len() != th.len() {
            continue;
        }
        let Some(k0) = command_onset(&v.run.tau_cmd) else {
            continue;
        };
        ts = v.run.sample_period_s;
        let w = ((0.03 / ts).round() as usize).max(10);
        let base = th[k0.saturating_sub(1)];
        let y: Vec<f64> = th.iter().map(|v| v - base).collect();
        let sb = sim.theta[k0.saturating_sub(1)];
        let yh: Vec<f64> = sim.theta.iter().map(|v| v - sb).collect();
        let sse0 = shifted_sse(&y, &yh, k0, w, 0.0);
        let (mut best_d, mut best) = (0.0, sse0);
        let mut d = -2.0;
        while d <= 8.0 + 1e-9 {
            let s = shifted_sse(&y, &yh, k0, w, d);
            if s < best {
                best = s;
                best_d = d;
            }
            d += 0.05;
        }
        // Only a shift that explains most of the early misfit counts as a lag.
        let sa = noise_sigma(th, qa / 12f64.sqrt());
        let noise_sse = w as f64 * sa * sa;
        if sse0 > 4.0 * noise_sse && best < 0.5 * sse0 {
            shifts.push(best_d * ts);
        } else {
            shifts.push(0.0);
        }
        if let Some(f) = &v.run.force {
            if sim.force.len() == f.len() {
                let sf = noise_sigma(f, qf / 12f64.sqrt());
                let lvl = 3.0 * sf + qf + 3.0 * sf;
                let f0 = f[k0.saturating_sub(1)];
                let p0 = sim.force[k0.saturating_sub(1)];
                let lm = f[k0..].iter().position(|x| (x - f0) > lvl);
                let lp = sim.force[k0..].iter().position(|x| (x - p0).abs() > lvl);
                if let (Some(a), Some(b)) = (lm, lp) {
                    force_lags.push((a as f64 * ts, b as f64 * ts));
                }
                // The paper's delay: how long the force takes to build up after the step.
                let end = (k0 + (0.1 / ts).round() as usize).min(f.len());
                let half_rise = |x: &[f64], x0: f64| -> Option<(usize, f64)> {
                    let pk = x[k0..end].iter().map(|v| v - x0).fold(f64::MIN, f64::max);
                    (pk > lvl).then_some(())?;
                    let i = x[k0..end].iter().position(|v| v - x0 >= 0.5 * pk)?;
                    Some((i, 0.5 * pk))
                };
                if let (Some((a, level)), Some((b, _))) =
                    (half_rise(f, f0), half_rise(&sim.force, p0))
                {
                    rises.push((a as f64 * ts, b as f64 * ts, level));
                }
            }
        }
    }
    let mut s = shifts.clone();
    s.sort_by(f64::total_cmp);
    let median = if s.is_empty() { 0.0 } else { s[s.len() / 2] };
    let mut detail = if s.is_empty() {
        "no open-loop step to measure a lag on".to_string()
    } else {
        format!(
            "joint angle lags the model by {:.2} ms (median of {} steps)",
            median * 1e3,
            s.len()
        )
    };
    if !force_lags.is_empty() {
        let n = force_lags.len() as f64;
        let meas = force_lags.iter().map(|x| x.0).sum::<f64>() / n;
        let model = force_lags.iter().map(|x| x.1).sum::<f64>() / n;
        detail.push_str(&format!(
            "; the measured force first rises {:.0} ms after the step (model: first departs \
             after {:.0} ms)",
            meas * 1e3,
            model * 1e3
        ));
    }
    if !rises.is_empty() {
        let n = rises.len() as f64;
        let meas = rises.iter().map(|x| x.0).sum::<f64>() / n;
        let model = rises.iter().map(|x| x.1).sum::<f64>() / n;
        let level = rises.iter().map(|x| x.2).sum::<f64>() / n;
        detail.push_str(&format!(
            "; the measured force takes {:.1} ms to reach half its first peak ({:.2} N above \
             its level before the step; model: {:.1} ms, mean of {} steps)",
            meas * 1e3,
            level,
            model * 1e3,
            rises.len()
        ));
    }
    // Half a sample: the shift grid resolves 0.05 samples, the noise test above decides
    // whether the early misfit is real.
    let mut sig = Signature::new("delay", median, 0.5 * ts, "s", &["actuation_delay"], detail)
        .on_runs(shifts.len());
    if median > 0.0 {
        sig.initial.push(("actuation_delay_s".into(), median));
    }
    sig
}

/// Joint dwelling at zero velocity while the model moves.
fn stick(views: &[RunView<'_>], qv: f64) -> Signature {
    let mut dwell = 0usize;
    let mut total = 0usize;
    let mut longest = (0usize, String::new());
    let mut ts = 1e-3;
    let mut breakaways = Vec::new();
    let mut used = 0usize;
    for v in views {
        let (Some(thd), Some(sim)) = (&v.run.theta_dot, v.sim) else {
            continue;
        };
        if sim.theta_dot.len() != thd.len() {
            continue;
        }
        used += 1;
        ts = v.run.sample_period_s;
        let sv = noise_sigma(thd, qv / 12f64.sqrt());
        let zero = 3.0 * sv + qv;
        let moving = zero + 3.0 * sv;
        let mask: Vec<bool> = thd
            .iter()
            .zip(&sim.theta_dot)
            .map(|(m, p)| m.abs() <= zero && p.abs() > moving)
            .collect();
        total += thd.len();
        let min_len = ((0.01 / ts).round() as usize).max(5);
        for (a, b) in intervals(&mask) {
            if b - a >= min_len {
                dwell += b - a;
                if b - a > longest.0 {
                    longest = (b - a, v.run.run_id.clone());
                }
            }
        }
        if v.run.experiment == "torque_ramp" {
            if let Some(th) = &v.run.theta {
                let thr = (5.0 * sv * ts).max(1e-5);
                if let Ok(Some(b)) = crate::initial::breakaway_torque(th, &v.run.tau_cmd, thr) {
                    breakaways.push(b.torque_nm.abs());
                }
            }
        }
    }
    let frac = if total > 0 {
        dwell as f64 / total as f64
    } else {
        0.0
    };
    let mut detail = format!(
        "joint at rest (|θ̇| at noise level) while the model moves for {:.2} % of the samples",
        100.0 * frac
    );
    if longest.0 > 0 {
        detail.push_str(&format!(
            "; longest dwell {:.0} ms in `{}`",
            longest.0 as f64 * ts * 1e3,
            longest.1
        ));
    }
    let mut sig = Signature::new(
        "stick",
        frac,
        0.002,
        "fraction of samples",
        &["joint_friction"],
        detail,
    )
    .on_runs(used);
    if !breakaways.is_empty() {
        let b = breakaways.iter().sum::<f64>() / breakaways.len() as f64;
        sig.detail
            .push_str(&format!("; torque-ramp breakaway at {b:.3} N·m"));
        sig.initial.push(("friction_static_nm".into(), b));
        sig.initial.push(("friction_coulomb_nm".into(), 0.8 * b));
    }
    sig
}

/// Decay the model lacks: the ratio of late to early oscillation amplitude of the force
/// after a step, measured vs model (the undamped model keeps ringing), and the resonance
/// damping of the free-motion FRF.
fn damping(model: &ArmModel, views: &[RunView<'_>], qf: f64) -> Signature {
    let mut ratios = Vec::new();
    let osc = |x: &[f64]| -> f64 {
        // RMS about a 50 ms moving mean.
        let w = 25usize;
        if x.len() < 2 * w + 2 {
            return 0.0;
        }
        let mut s = 0.0;
        let mut n = 0.0;
        for k in w..x.len() - w {
            let m = x[k - w..k + w].iter().sum::<f64>() / (2 * w) as f64;
            s += (x[k] - m).powi(2);
            n += 1.0;
        }
        (s / n).sqrt()
    };
    for v in views {
        let (Some(f), Some(sim)) = (&v.run.force, v.sim) else {
            continue;
        };
        if !is_step(v.run) || sim.force.len() != f.len() {
            continue;
        }
        let Some(k0) = command_onset(&v.run.tau_cmd) else {
            continue;
        };
        let n = f.len() - k0;
        if n < 200 {
            continue;
        }
        let early = k0..k0 + n / 3;
        let late = k0 + 2 * n / 3..f.len();
        let sf = noise_sigma(f, qf / 12f64.sqrt());
        let rm = (osc(&f[late.clone()]).powi(2) - sf * sf).max(0.0).sqrt()
            / osc(&f[early.clone()]).max(1e-12);
        let rp = osc(&sim.force[late]) / osc(&sim.force[early]).max(1e-12);
        if rp > 0.0 {
            ratios.push(1.0 - rm / rp);
        }
    }
    let mut zetas = Vec::new();
    let mut free_used = 0usize;
    if model.n_modes() > 0 {
        for v in views {
            let (Some(thd), Some(sim)) = (&v.run.theta_dot, v.sim) else {
                continue;
            };
            if v.run.experiment != "free_random" || sim.theta_dot.len() != thd.len() {
                continue;
            }
            let fs = 1.0 / v.run.sample_period_s;
            let Ok(cfg) = WelchConfig::for_record(thd.len(), 8) else {
                continue;
            };
            let cfgp = PeakConfig {
                min_coherence: 0.5,
                ..PeakConfig::default()
            };
            let (Ok(a), Ok(b)) = (
                frf_h1(&v.run.tau_cmd, thd, fs, &cfg),
                frf_h1(&v.run.tau_cmd, &sim.theta_dot, fs, &cfg),
            ) else {
                continue;
            };
            free_used += 1;
            let pm = find_resonances_frf(&a, &cfgp);
            let pp = find_resonances_frf(&b, &cfgp);
            for q in &pp {
                if let Some(m) = pm
                    .iter()
                    .filter(|m| (m.hz / q.hz - 1.0).abs() < 0.1)
                    .min_by(|x, y| (x.hz - q.hz).abs().total_cmp(&(y.hz - q.hz).abs()))
                {
                    if let (Some(zm), Some(zp)) = (m.zeta, q.zeta) {
                        zetas.push((q.hz, zm, zp));
                    }
                }
            }
        }
    }
    let decay = if ratios.is_empty() {
        0.0
    } else {
        ratios.iter().sum::<f64>() / ratios.len() as f64
    };
    let mut detail = if ratios.is_empty() {
        "no step run to measure a decay on".to_string()
    } else {
        format!(
            "after the steps the measured oscillation decays {:.0} % more than the model's \
             (late/early amplitude, {} runs)",
            100.0 * decay,
            ratios.len()
        )
    };
    let mut zeta_excess: f64 = 0.0;
    for (hz, zm, zp) in &zetas {
        detail.push_str(&format!(
            "; free-motion resonance at {hz:.1} Hz: damping ratio {zm:.4} measured, {zp:.4} model"
        ));
        zeta_excess = zeta_excess.max(zm - zp);
    }
    // Starting damping per mode: the median excess of the resonances within 10 % of that
    // mode's frequency (the list holds every matched peak of every free run, in no mode
    // order; peaks of no mode only raise the signature's value).
    let mut initial = Vec::new();
    let params = model.params();
    for i in 1..=model.n_modes() {
        let Some(f) = params.get(&format!("mode{i}_hz")) else {
            continue;
        };
        let mut ex: Vec<f64> = zetas
            .iter()
            .filter(|(hz, _, _)| (hz / f - 1.0).abs() < 0.1)
            .map(|(_, zm, zp)| zm - zp)
            .collect();
        if ex.is_empty() {
            continue;
        }
        ex.sort_by(f64::total_cmp);
        let med = ex[ex.len() / 2];
        if med > 0.0 {
            initial.push((format!("mode{i}_zeta"), med.max(1e-3)));
        }
    }
    // Value: the larger of the decay excess and (scaled) damping-ratio excess; the decay
    // threshold 0.2 is the scatter of the late/early ratio of a 1 s noisy record.
    let value = decay.max(zeta_excess * 50.0);
    let mut sig = Signature::new("damping", value, 0.2, "1", &["modal_damping"], detail)
        .on_runs(ratios.len() + free_used);
    sig.initial = initial;
    sig
}

/// The measured joint-rate response (τ → θ̇, Welch H1 of at least 8 segments) of a free
/// run (`free_random`) and its resonances (coherence ≥ 0.6, 10 dB prominence, 5 Hz to
/// 0.45 fs); `None` for any other run or one too short.
fn free_run_peaks(v: &RunView<'_>) -> Option<(crate::spectral::Frf, Vec<Resonance>)> {
    let thd = v.run.theta_dot.as_ref()?;
    if v.run.experiment != "free_random" {
        return None;
    }
    let fs = 1.0 / v.run.sample_period_s;
    let cfg = WelchConfig::for_record(thd.len(), 8).ok()?;
    let a = frf_h1(&v.run.tau_cmd, thd, fs, &cfg).ok()?;
    let peaks = find_resonances_frf(
        &a,
        &PeakConfig {
            min_coherence: 0.6,
            min_prominence_db: 10.0,
            band_hz: (5.0, 0.45 * fs),
            ..PeakConfig::default()
        },
    );
    Some((a, peaks))
}

/// A resonance of the measured free-motion response where the model has none.
fn missing_mode(model: &ArmModel, views: &[RunView<'_>]) -> Signature {
    let nominal: Vec<f64> = {
        let (mm, kk) = model.free_matrices();
        ArmModel::natural_hz(&mm, &kk)
            .unwrap_or_default()
            .into_iter()
            .filter(|h| *h > 1.0)
            .collect()
    };
    let mut extra: Vec<(f64, f64)> = Vec::new();
    let mut used = 0usize;
    for v in views {
        let Some((_, peaks)) = free_run_peaks(v) else {
            continue;
        };
        used += 1;
        for p in peaks {
            if nominal.iter().all(|h| (p.hz / h - 1.0).abs() > 0.15) {
                extra.push((p.hz, p.prominence_db));
            }
        }
    }
    let best = extra.iter().cloned().max_by(|a, b| a.1.total_cmp(&b.1));
    let detail = match best {
        Some((hz, db)) => format!(
            "free-motion response has a resonance at {hz:.1} Hz ({db:.0} dB prominent) where \
             the model has no mode (model: {})",
            nominal
                .iter()
                .map(|h| format!("{h:.1}"))
                .collect::<Vec<_>>()
                .join(", ")
                + " Hz"
        ),
        None => "every free-motion resonance matches a model mode".into(),
    };
    Signature::new(
        "missing_mode",
        best.map(|b| b.1).unwrap_or(0.0),
        10.0,
        "dB",
        &["unmodeled_mode"],
        detail,
    )
    .on_runs(used)
}

/// The fundamental resonance of the free-motion runs' measured joint-rate response
/// (`free_random`, τ → θ̇, Welch H1) away from the model's lowest free frequency: the
/// measured peak nearest to it within 40 %, the largest relative offset over the runs is
/// the value. The paper's formulation puts a consistent rig's free fundamental 36 % high
/// (32.1 against 23.7 Hz from the same ω₁; NOTES.md item 5), and a model fitted to the
/// contact runs as well cannot move it there, so the signature points to
/// `hub_root_coupling`. Only the free runs and only the fundamental: with separation the
/// force-loop runs' response mixes the free and the locked dynamics (a 23.4 Hz peak on the
/// demo campaign against the locked model's 18.5 Hz), and with joint friction a free run
/// also shows the stuck hub's modes (151.9 Hz against the model's 117.7 Hz). Threshold: 3 %,
/// or two frequency bins of the estimate relative to the peak where that is more.
fn resonances(model: &ArmModel, views: &[RunView<'_>]) -> Signature {
    let above_1hz = |hz: Vec<f64>| -> Vec<f64> { hz.into_iter().filter(|h| *h > 1.0).collect() };
    let (fm, fk) = model.free_matrices();
    let free = above_1hz(ArmModel::natural_hz(&fm, &fk).unwrap_or_default());
    let mut worst: Option<(f64, f64, f64, String, f64)> = None;
    // The free-motion peaks, ascending: with the hub on the root slope the free natural
    // frequencies are the ω_i themselves, so they start the candidate's modal frequencies.
    let mut free_peaks: Option<Vec<f64>> = None;
    let mut used = 0usize;
    for v in views {
        let nominal = &free;
        if nominal.is_empty() {
            continue;
        }
        let Some((a, measured)) = free_run_peaks(v) else {
            continue;
        };
        used += 1;
        if free_peaks.is_none() && !measured.is_empty() {
            let mut hz: Vec<f64> = measured.iter().map(|r| r.hz).collect();
            hz.sort_by(f64::total_cmp);
            free_peaks = Some(hz);
        }
        let bin =
            a.freq_hz.get(1).copied().unwrap_or(0.0) - a.freq_hz.first().copied().unwrap_or(0.0);
        // The fundamental: the model's lowest natural frequency against the measured peak
        // nearest to it.
        let f1 = nominal[0];
        let Some(m) = measured
            .iter()
            .map(|r| r.hz)
            .min_by(|x, y| (f1 / x - 1.0).abs().total_cmp(&(f1 / y - 1.0).abs()))
        else {
            continue;
        };
        let rel = 100.0 * (f1 / m - 1.0).abs();
        if rel > 40.0 {
            continue;
        }
        let threshold = (3.0f64).max(100.0 * 2.0 * bin / m);
        if worst.as_ref().is_none_or(|w| rel / threshold > w.0 / w.1) {
            worst = Some((rel, threshold, m, v.run.experiment.clone(), f1));
        }
    }
    let initial: Vec<(String, f64)> = free_peaks
        .unwrap_or_default()
        .into_iter()
        .take(model.n_modes())
        .enumerate()
        .map(|(i, hz)| (format!("mode{}_hz", i + 1), hz))
        .collect();
    match worst {
        Some((rel, threshold, hz, exp, near)) => {
            let mut sig = Signature::new(
                "resonances",
                rel,
                threshold,
                "%",
                &["hub_root_coupling"],
                format!(
                    "the {exp} run's joint-rate response peaks at {hz:.1} Hz where the model's \
                     nearest natural frequency is {near:.1} Hz ({rel:.1} % off)"
                ),
            );
            sig.initial = initial;
            sig.on_runs(used)
        }
        None => Signature::new(
            "resonances",
            0.0,
            3.0,
            "%",
            &["hub_root_coupling"],
            "no resonance of the measured joint-rate response to compare".into(),
        )
        .on_runs(used),
    }
}

/// High-frequency attenuation and phase lag of the force against the model: the time
/// shift that best aligns the model's force with the measured one in closed-loop runs,
/// beyond the shift of the joint angle (a filter delays the force only).
fn filter(views: &[RunView<'_>], qf: f64) -> Signature {
    let mut lags = Vec::new();
    let mut ts = 1e-3;
    for v in views {
        let (Some(f), Some(sim)) = (&v.run.force, v.sim) else {
            continue;
        };
        if !v.run.contact || sim.force.len() != f.len() || f.len() < 400 {
            continue;
        }
        ts = v.run.sample_period_s;
        // High-pass both (difference): the filter acts on the fast part.
        let d = |x: &[f64]| -> Vec<f64> { x.windows(2).map(|w| w[1] - w[0]).collect() };
        let y = d(f);
        let yh = d(&sim.force);
        let k0 = command_onset(&v.run.tau_cmd).unwrap_or(0).min(y.len() / 2);
        let w = (y.len() - k0).min((1.0 / ts) as usize);
        let sse0 = shifted_sse(&y, &yh, k0, w, 0.0);
        let sf = noise_sigma(f, qf / 12f64.sqrt());
        let noise = w as f64 * 2.0 * sf * sf;
        let (mut bd, mut best) = (0.0, sse0);
        let mut dd = 0.0;
        while dd <= 1.0 + 1e-9 {
            let s = shifted_sse(&y, &yh, k0, w, dd);
            if s < best {
                best = s;
                bd = dd;
            }
            dd += 0.02;
        }
        if sse0 > 2.0 * noise && sse0 - best > 0.1 * (sse0 - noise).max(0.0) {
            lags.push(bd * ts);
        } else {
            lags.push(0.0);
        }
    }
    lags.sort_by(f64::total_cmp);
    let med = if lags.is_empty() {
        0.0
    } else {
        lags[lags.len() / 2]
    };
    let detail = format!(
        "force changes lag the model's by {:.2} ms (median over {} contact runs)",
        med * 1e3,
        lags.len()
    );
    let mut sig = Signature::new("filter", med, 0.1 * ts, "s", &["sensor_filter"], detail)
        .on_runs(lags.len());
    if med > 0.0 {
        // A second-order Butterworth delays by about √2 / (2π f_c) at low frequency.
        let hz = (2f64.sqrt() / (std::f64::consts::TAU * med)).clamp(100.0, 5000.0);
        sig.initial.push(("sensor_filter_hz".into(), hz));
    }
    sig
}

/// A flat top: the response stops growing with the command above a torque level, so the
/// gain that scales the model's joint angle onto the measured one (`Σ y ŷ / Σ ŷ²` per run)
/// falls from the runs with small commands to those with the largest.
fn saturation(views: &[RunView<'_>], _qa: f64, _qf: f64) -> Signature {
    let mut pts: Vec<(f64, f64)> = Vec::new();
    for v in views {
        let (Some(th), Some(sim)) = (&v.run.theta, v.sim) else {
            continue;
        };
        if sim.theta.len() != th.len() || !v.run.contact {
            continue;
        }
        let t0 = th[0];
        let s0 = sim.theta[0];
        let num: f64 = th
            .iter()
            .zip(&sim.theta)
            .map(|(a, b)| (a - t0) * (b - s0))
            .sum();
        let den: f64 = sim.theta.iter().map(|b| (b - s0).powi(2)).sum();
        let peak = v.run.tau_cmd.iter().map(|t| t.abs()).fold(0.0, f64::max);
        if den > 0.0 && num.is_finite() {
            pts.push((peak, num / den));
        }
    }
    pts.sort_by(|a, b| a.0.total_cmp(&b.0));
    if pts.len() < 3 {
        return Signature::new(
            "saturation",
            0.0,
            1.25,
            "ratio",
            &["torque_saturation"],
            "fewer than three contact runs to compare gains".into(),
        );
    }
    let half = pts.len() / 2;
    let low: Vec<f64> = pts[..half].iter().map(|p| p.1).collect();
    let high = pts[pts.len() - 1];
    let g_low = low.iter().sum::<f64>() / low.len() as f64;
    let ratio = if high.1 > 0.0 { g_low / high.1 } else { 0.0 };
    let level = pts[half - 1].0;
    let detail = format!(
        "measured/model joint-angle gain {g_low:.3} in the runs with peak commands up to \
         {level:.3} N·m, {:.3} in the run with {:.3} N·m",
        high.1, high.0
    );
    // 1.25: the gain scatter between runs of a correct model is a few %, a clipped step
    // loses a quarter of its torque at least before this fires.
    let mut sig = Signature::new(
        "saturation",
        ratio,
        1.25,
        "ratio",
        &["torque_saturation"],
        detail,
    )
    .on_runs(pts.len());
    sig.initial
        .push(("torque_limit_nm".into(), level.max(1e-2)));
    sig
}
