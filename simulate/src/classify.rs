//! One classifier for every force-controlled run: `stable`, `limit_cycle`, `contact_loss` or
//! `divergent` (cli.md), with the numbers behind the label.
//!
//! The same function labels a replay of a model (`simulate`, `stability`, the stability maps)
//! and a measured run (`stability --campaign`), so that "observed" and "predicted" mean the
//! same thing.
//!
//! # Rules, in order
//! Over the last window (1 s by default, at most half of the run) against the window before:
//! 1. a non-finite or truncated run, or a peak-to-peak force above `10⁶ × reference`:
//!    **divergent**;
//! 2. the tip off the sensor at some sample of the last window: **contact_loss**. Off the
//!    sensor means a force below `max(3 σ, 2 % of the reference)` (σ the noise level); when
//!    the trace has the simulator's contact flags, also every sample flagged out of contact
//!    (the released sensor beam rings through zero and above the threshold), else
//!    out-of-contact episodes closer than `merge_gap_s` are merged. A tip that touches the
//!    sensor without load (a joint held by friction at zero force) is off it, for a replay
//!    as for a measured run;
//! 3. the peak-to-peak force at or above the threshold and more than `growth_ratio` times
//!    that of the window before, which itself oscillated (at least half the threshold):
//!    **divergent** (still growing; a single event after a quiet window is not growth);
//! 4. at or above the threshold: **limit_cycle** (amplitude = half the peak-to-peak force,
//!    frequency from hysteresis crossings of the window mean);
//! 5. otherwise **stable**.
//!
//! The threshold is cli.md's `10 % of f_d`; for measured data [`NoiseAllowance::Estimate`]
//! adds `8 σ` (the range of 1000 Gaussian samples exceeds 8 σ with probability < 1 %), σ
//! estimated from the second differences of the last window (median absolute deviation,
//! insensitive to oscillations far below the sample rate). Replays are noise-free and use
//! [`NoiseAllowance::None`]: exactly cli.md's definition.

use crate::trace::{RunClass, Trace};
use serde::{Deserialize, Serialize};

/// How measurement noise enters the peak-to-peak test.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind", content = "sigma_n")]
pub enum NoiseAllowance {
    /// No allowance: cli.md's test as written (noise-free replays).
    None,
    /// Estimate σ from the last window and allow `8 σ` of peak-to-peak noise.
    Estimate,
    /// A known noise standard deviation in N.
    Given(f64),
}

/// Settings of [`classify_run`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ClassifySettings {
    /// Length of the judged window in s (cli.md: the last second).
    pub window_s: f64,
    /// Peak-to-peak threshold as a fraction of the reference (cli.md: 0.1).
    pub p2p_fraction: f64,
    /// Growth of the peak-to-peak force from one window to the next that counts as divergence.
    pub growth_ratio: f64,
    /// Noise handling.
    pub noise: NoiseAllowance,
    /// Out-of-contact episodes separated by less than this (s) are one episode (force-based
    /// detection only: the released sensor beam rings through zero).
    pub merge_gap_s: f64,
}

impl Default for ClassifySettings {
    fn default() -> Self {
        ClassifySettings {
            window_s: 1.0,
            p2p_fraction: 0.1,
            growth_ratio: 1.2,
            noise: NoiseAllowance::None,
            merge_gap_s: 0.005,
        }
    }
}

impl ClassifySettings {
    /// Defaults for measured runs (noise estimated from the data).
    pub fn measured() -> Self {
        ClassifySettings {
            noise: NoiseAllowance::Estimate,
            ..ClassifySettings::default()
        }
    }
}

/// A sustained oscillation of the force over the last window.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Oscillation {
    /// Half the peak-to-peak force, N (the amplitude of a sinusoid).
    pub amplitude_n: f64,
    /// RMS of the force about its window mean, N.
    pub rms_n: f64,
    /// Frequency from the hysteresis crossings of the window mean, Hz (`None`: fewer than
    /// two full cycles in the window).
    pub frequency_hz: Option<f64>,
    /// Full cycles counted in the window.
    pub cycles: usize,
    /// Peak-to-peak of the last window over that of the window before.
    pub growth_ratio: f64,
}

/// Where and how long the tip was off the sensor (or on it without load).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ContactStats {
    /// `flags` (the simulator's contact state, and the force at least the threshold) or
    /// `force` (force below the threshold).
    pub source: String,
    /// Force threshold below which the tip counts as off the sensor, N.
    pub threshold_n: f64,
    /// Number of separations over the whole run.
    pub losses: usize,
    /// Total time off the sensor over the whole run, s.
    pub out_of_contact_s: f64,
    /// Separations that overlap the last window.
    pub losses_in_window: usize,
    /// Time off the sensor within the last window, s.
    pub out_of_contact_in_window_s: f64,
    /// Start of the first separation, s from the run start.
    pub first_loss_s: Option<f64>,
}

/// The class of a run and the numbers behind it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Classification {
    /// The label.
    pub class: RunClass,
    /// Reference force (|f_d|, at least 1 mN), N.
    pub reference_n: f64,
    /// Window judged, s.
    pub window_s: f64,
    /// Every sample present and finite.
    pub complete: bool,
    /// Peak-to-peak force over the last window, N.
    pub p2p_n: f64,
    /// Peak-to-peak force over the window before, N.
    pub p2p_prev_n: f64,
    /// What `p2p_n` is compared with (10 % of the reference plus the noise allowance), N.
    pub threshold_n: f64,
    /// Noise σ used (given, estimated or 0), N.
    pub noise_n: f64,
    /// Mean force over the last window, N.
    pub mean_force_n: f64,
    /// Mean force minus the reference (a steady offset, e.g. from friction), N.
    pub offset_n: f64,
    /// The oscillation, when the peak-to-peak force reaches the threshold.
    pub oscillation: Option<Oscillation>,
    /// Contact statistics.
    pub contact: ContactStats,
}

impl Classification {
    /// cli.md's `stable`.
    pub fn stable(&self) -> bool {
        self.class == RunClass::Stable
    }
}

fn p2p(s: &[f64]) -> f64 {
    if s.is_empty() {
        return 0.0;
    }
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for &v in s {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    hi - lo
}

fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Noise standard deviation of a signal from its second differences: `1.4826 MAD / √6`
/// (for white noise `Var(Δ²x) = 6 σ²`; a sinusoid of frequency f contributes only
/// `(2π f T)²` of its amplitude, so slow oscillations barely bias it).
pub fn noise_sigma(s: &[f64]) -> f64 {
    if s.len() < 3 {
        return 0.0;
    }
    let mut d: Vec<f64> = s.windows(3).map(|w| w[2] - 2.0 * w[1] + w[0]).collect();
    let m = median(&mut d);
    let mut dev: Vec<f64> = d.iter().map(|v| (v - m).abs()).collect();
    1.4826 * median(&mut dev) / 6f64.sqrt()
}

/// Frequency of an oscillation by hysteresis crossings of the mean (band ± `band`): the
/// interpolated times of upward crossings of the mean, each after a visit below
/// `mean − band`. Returns (frequency, full cycles).
fn crossing_frequency(s: &[f64], mean: f64, band: f64, dt: f64) -> (Option<f64>, usize) {
    let mut armed = false;
    let mut times = Vec::new();
    for k in 1..s.len() {
        let (a, b) = (s[k - 1] - mean, s[k] - mean);
        if b < -band {
            armed = true;
        }
        if armed && a < 0.0 && b >= 0.0 {
            let frac = if b > a { -a / (b - a) } else { 0.0 };
            times.push((k as f64 - 1.0 + frac) * dt);
            armed = false;
        }
    }
    if times.len() < 3 {
        return (None, times.len().saturating_sub(1));
    }
    let cycles = times.len() - 1;
    let span = times[cycles] - times[0];
    if span <= 0.0 {
        return (None, cycles);
    }
    (Some(cycles as f64 / span), cycles)
}

/// Out-of-contact episodes `(start, end)` in samples (end exclusive), merging episodes whose
/// gap is below `merge` samples.
fn episodes(out: impl Iterator<Item = bool>, merge: usize) -> Vec<(usize, usize)> {
    let mut eps: Vec<(usize, usize)> = Vec::new();
    let mut start = None;
    let mut n = 0;
    for (k, o) in out.enumerate() {
        n = k + 1;
        match (o, start) {
            (true, None) => start = Some(k),
            (false, Some(s)) => {
                eps.push((s, k));
                start = None;
            }
            _ => {}
        }
    }
    if let Some(s) = start {
        eps.push((s, n));
    }
    let mut merged: Vec<(usize, usize)> = Vec::with_capacity(eps.len());
    for e in eps {
        match merged.last_mut() {
            Some(last) if e.0 - last.1 < merge => last.1 = e.1,
            _ => merged.push(e),
        }
    }
    merged
}

/// Classifies a force record sampled every `sample_period_s` (see the module rules).
/// `in_contact`: the simulator's contact flags, if known. `expected_len`: the samples the run
/// should have (a shorter record is a run stopped by non-finite values), or `None`.
pub fn classify_force(
    force: &[f64],
    in_contact: Option<&[bool]>,
    sample_period_s: f64,
    reference_n: f64,
    expected_len: Option<usize>,
    settings: &ClassifySettings,
) -> Classification {
    let n = force.len();
    let reference = reference_n.abs().max(1e-3);
    let complete = n > 0
        && force.iter().all(|v| v.is_finite())
        && expected_len.is_none_or(|e| n >= e)
        && in_contact.is_none_or(|c| c.len() == n);
    let w = ((settings.window_s / sample_period_s).round() as usize).clamp(1, n.div_ceil(2).max(1));
    let w = w.min(n);
    let last = &force[n - w..];
    let prev = &force[n.saturating_sub(2 * w)..n - w];
    let (pl, pp) = if complete {
        (p2p(last), p2p(prev))
    } else {
        (f64::INFINITY, f64::INFINITY)
    };
    let sigma = match settings.noise {
        NoiseAllowance::None => 0.0,
        NoiseAllowance::Given(s) => s.abs(),
        NoiseAllowance::Estimate if complete => noise_sigma(last),
        NoiseAllowance::Estimate => 0.0,
    };
    let allowance = match settings.noise {
        NoiseAllowance::None => 0.0,
        _ => 8.0 * sigma,
    };
    let threshold = settings.p2p_fraction * reference + allowance;
    let mean = if complete {
        last.iter().sum::<f64>() / w.max(1) as f64
    } else {
        f64::NAN
    };
    // Contact.
    let dt = sample_period_s;
    let merge = (settings.merge_gap_s / dt).round() as usize;
    let thr = (3.0 * sigma).max(0.02 * reference);
    let (source, eps) = match in_contact {
        // Touching is not enough: a tip flagged on the sensor but carrying less than the
        // force threshold is unloaded, as the force-based test (and so a measured run) sees
        // it. Without this a run whose joint never breaks away from light contact (force 0
        // for the whole run) was `stable` at gap 0 and `contact_loss` at a gap of 1 nm.
        Some(c) if c.len() == n => (
            "flags",
            episodes(
                c.iter()
                    .zip(force)
                    .map(|(&c, &f)| !c || f < thr || f.is_nan()),
                1,
            ),
        ),
        _ => (
            "force",
            episodes(force.iter().map(|&f| f < thr || f.is_nan()), merge.max(1)),
        ),
    };
    let win_start = n - w;
    let in_win: Vec<&(usize, usize)> = eps.iter().filter(|e| e.1 > win_start).collect();
    let contact = ContactStats {
        source: source.into(),
        threshold_n: thr,
        losses: eps.len(),
        out_of_contact_s: eps.iter().map(|e| (e.1 - e.0) as f64 * dt).sum(),
        losses_in_window: in_win.len(),
        out_of_contact_in_window_s: in_win
            .iter()
            .map(|e| (e.1 - e.0.max(win_start)) as f64 * dt)
            .sum(),
        first_loss_s: eps.first().map(|e| e.0 as f64 * dt),
    };
    let oscillating = complete && pl >= threshold;
    let growth = if pp > 0.0 { pl / pp } else { f64::INFINITY };
    let oscillation = if oscillating {
        let rms = (last.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / w as f64).sqrt();
        let band = (0.25 * 0.5 * pl).max(3.0 * sigma);
        let (frequency_hz, cycles) = crossing_frequency(last, mean, band, dt);
        Some(Oscillation {
            amplitude_n: 0.5 * pl,
            rms_n: rms,
            frequency_hz,
            cycles,
            growth_ratio: growth,
        })
    } else {
        None
    };
    let class = if !complete || pl > 1e6 * reference {
        RunClass::Divergent
    } else if source == "flags" && contact.losses_in_window > 0 {
        RunClass::ContactLoss
    } else if oscillating && pp >= 0.5 * threshold && growth > settings.growth_ratio {
        RunClass::Divergent
    } else if contact.losses_in_window > 0 {
        RunClass::ContactLoss
    } else if oscillating {
        RunClass::LimitCycle
    } else {
        RunClass::Stable
    };
    Classification {
        class,
        reference_n: reference,
        window_s: w as f64 * dt,
        complete,
        p2p_n: pl,
        p2p_prev_n: pp,
        threshold_n: threshold,
        noise_n: sigma,
        mean_force_n: mean,
        offset_n: mean - reference_n,
        oscillation,
        contact,
    }
}

/// Classifies a simulated (or measured) trace: its force, its contact flags if any.
/// `expected_len`: the samples asked for (a shorter trace stopped on non-finite values).
pub fn classify_run(
    trace: &Trace,
    reference_n: f64,
    expected_len: Option<usize>,
    settings: &ClassifySettings,
) -> Classification {
    classify_force(
        &trace.force,
        trace.in_contact.as_deref(),
        trace.sample_period_s,
        reference_n,
        expected_len,
        settings,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    const DT: f64 = 1e-3;

    fn sine(n: usize, fd: f64, amp: f64, hz: f64, noise: f64, seed: u64) -> Vec<f64> {
        let mut rng = Rng::new(seed);
        (0..n)
            .map(|k| {
                let t = k as f64 * DT;
                fd + amp * (std::f64::consts::TAU * hz * t + 0.3).sin() + noise * rng.normal()
            })
            .collect()
    }

    #[test]
    fn a_limit_cycle_of_known_amplitude_and_frequency() {
        let mut rng = Rng::new(11);
        for _ in 0..10 {
            let fd = rng.range(0.5, 2.0);
            let amp = rng.range(0.05, 0.9) * fd;
            let hz = rng.range(3.0, 60.0);
            let f = sine(5001, fd, amp, hz, 0.0, 1);
            let c = classify_force(&f, None, DT, fd, Some(5001), &ClassifySettings::default());
            assert_eq!(c.class, RunClass::LimitCycle, "{c:?}");
            let o = c.oscillation.unwrap();
            // Sampled peaks miss the true peak by at most 1 − cos(π f T).
            let sampling = 1.0 - (std::f64::consts::PI * hz * DT).cos();
            assert!(
                (o.amplitude_n / amp - 1.0).abs() <= sampling + 1e-9,
                "{o:?}"
            );
            assert!((o.rms_n / (amp / 2f64.sqrt()) - 1.0).abs() < 0.01, "{o:?}");
            let f_est = o.frequency_hz.unwrap();
            assert!((f_est / hz - 1.0).abs() < 1e-3, "{f_est} vs {hz}");
            // A window of non-whole cycles biases the mean by at most A / (π f W).
            assert!((c.mean_force_n - fd).abs() <= amp / (std::f64::consts::PI * hz) + 1e-9);
        }
    }

    #[test]
    fn noise_alone_is_stable_for_measured_data_and_the_noise_is_estimated() {
        let sigma = 0.005;
        let f = sine(5001, 0.3, 0.0, 1.0, sigma, 5);
        let strict = classify_force(&f, None, DT, 0.3, None, &ClassifySettings::default());
        // 1000 samples of 5 mN noise span ~33 mN > 10 % of 0.3 N: cli.md's raw test fails.
        assert_eq!(strict.class, RunClass::LimitCycle);
        let c = classify_force(&f, None, DT, 0.3, None, &ClassifySettings::measured());
        assert_eq!(c.class, RunClass::Stable, "{c:?}");
        assert!((c.noise_n / sigma - 1.0).abs() < 0.1, "{}", c.noise_n);
        // A real oscillation on top of the same noise is still seen.
        let f = sine(5001, 0.3, 0.1, 25.0, sigma, 5);
        let c = classify_force(&f, None, DT, 0.3, None, &ClassifySettings::measured());
        assert_eq!(c.class, RunClass::LimitCycle, "{c:?}");
        let hz = c.oscillation.unwrap().frequency_hz.unwrap();
        assert!((hz / 25.0 - 1.0).abs() < 0.01, "{hz}");
    }

    #[test]
    fn contact_loss_count_and_time_from_flags_and_from_force() {
        let n = 5001;
        let fd = 1.0;
        let mut force = vec![fd; n];
        let mut flags = vec![true; n];
        // Three separations: 120 ms at 0.5 s, 30 ms at 2 s, 250 ms at 4.5 s.
        let eps = [(500, 120), (2000, 30), (4500, 250)];
        for (s, l) in eps {
            for k in s..s + l {
                force[k] = 0.0;
                flags[k] = false;
            }
        }
        let c = classify_force(
            &force,
            Some(&flags),
            DT,
            fd,
            Some(n),
            &ClassifySettings::default(),
        );
        assert_eq!(c.class, RunClass::ContactLoss);
        assert_eq!(c.contact.losses, 3);
        assert!((c.contact.out_of_contact_s - 0.4).abs() < 1e-12);
        assert_eq!(c.contact.losses_in_window, 1);
        assert!((c.contact.out_of_contact_in_window_s - 0.25).abs() < 1e-12);
        assert_eq!(c.contact.first_loss_s, Some(0.5));
        // From the force alone, with the released sensor ringing through zero (466 Hz).
        let mut rng = Rng::new(3);
        let mut noisy = force.clone();
        for (k, v) in noisy.iter_mut().enumerate() {
            let ring = if *v == 0.0 {
                0.3 * (std::f64::consts::TAU * 466.0 * k as f64 * DT).sin()
            } else {
                0.0
            };
            *v += ring + 0.004 * rng.normal();
        }
        let c = classify_force(&noisy, None, DT, fd, None, &ClassifySettings::measured());
        assert_eq!(c.class, RunClass::ContactLoss, "{c:?}");
        assert_eq!(c.contact.losses, 3, "{:?}", c.contact);
        assert!(
            (c.contact.out_of_contact_s - 0.4).abs() < 0.004,
            "{}",
            c.contact.out_of_contact_s
        );
    }

    #[test]
    fn a_tip_flagged_on_the_sensor_without_load_is_off_it() {
        // A joint held by friction from light contact: the simulator flags the tip on the
        // sensor for the whole run, the force stays 0. The force-based test (a measured run)
        // calls this contact loss; the flags must not call it stable.
        let n = 5001;
        let zero = vec![0.0; n];
        let on = vec![true; n];
        let s = ClassifySettings::default();
        let flags = classify_force(&zero, Some(&on), DT, 1.0, Some(n), &s);
        let by_force = classify_force(&zero, None, DT, 1.0, Some(n), &s);
        assert_eq!(flags.class, RunClass::ContactLoss, "{flags:?}");
        assert_eq!(by_force.class, RunClass::ContactLoss);
        assert_eq!(flags.contact.losses_in_window, 1);
        assert!((flags.contact.out_of_contact_s - 5.001).abs() < 1e-9);
        assert!((flags.contact.threshold_n - 0.02).abs() < 1e-15);
        // The same with the force held just above the threshold is a steady offset: stable.
        let light = vec![0.021; n];
        let c = classify_force(&light, Some(&on), DT, 1.0, Some(n), &s);
        assert_eq!(c.class, RunClass::Stable, "{c:?}");
        // Unloaded samples at the start only (light contact, force rising) do not reach the
        // judged window.
        let mut rising = vec![1.0; n];
        for (k, v) in rising.iter_mut().take(30).enumerate() {
            *v = k as f64 / 30.0;
        }
        let c = classify_force(&rising, Some(&on), DT, 1.0, Some(n), &s);
        assert_eq!(c.class, RunClass::Stable, "{c:?}");
        assert_eq!(c.contact.losses, 1);
        assert_eq!(c.contact.first_loss_s, Some(0.0));
    }

    #[test]
    fn growth_non_finite_and_truncation_are_divergent_and_a_steady_offset_is_stable() {
        let n = 4001;
        let f: Vec<f64> = (0..n)
            .map(|k| {
                let t = k as f64 * DT;
                1.0 + 0.01 * (0.8 * t).exp() * (std::f64::consts::TAU * 20.0 * t).sin()
            })
            .collect();
        let c = classify_force(&f, None, DT, 1.0, Some(n), &ClassifySettings::default());
        assert_eq!(c.class, RunClass::Divergent, "{c:?}");
        let g = c.oscillation.unwrap().growth_ratio;
        assert!((g - 0.8f64.exp()).abs() < 0.05, "{g}");
        let mut bad = vec![1.0; n];
        bad[3000] = f64::NAN;
        let c = classify_force(&bad, None, DT, 1.0, Some(n), &ClassifySettings::default());
        assert_eq!(c.class, RunClass::Divergent);
        let c = classify_force(
            &vec![1.0; 3000],
            None,
            DT,
            1.0,
            Some(n),
            &ClassifySettings::default(),
        );
        assert_eq!(c.class, RunClass::Divergent);
        let c = classify_force(
            &vec![1.15; n],
            None,
            DT,
            1.0,
            Some(n),
            &ClassifySettings::default(),
        );
        assert_eq!(c.class, RunClass::Stable);
        assert!((c.offset_n - 0.15).abs() < 1e-12);
    }
}
