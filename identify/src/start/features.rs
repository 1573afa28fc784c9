//! Resonances measured in the runs themselves, each tagged with the configuration that sets
//! it: the free link's poles and (collocated) zeros from the torque → hub-rate response of a
//! free run, the locked link's poles from the force of an open-loop run in contact, and the
//! force loop's closed-loop poles from the command of an Eq. 9 run.
//!
//! Welch estimates locate a resonance to about a bin (1–2 Hz on a few seconds of data);
//! ringing components are then placed on the whole record's periodogram, whose main lobe is
//! `4 / T` wide, so that a start lands within the basin of a whole-record fit.

use serde::{Deserialize, Serialize};

use crate::campaign::FitRun;
use crate::spectral::{
    find_resonances_frf, find_resonances_psd, frf_h1, welch_psd, Frf, PeakConfig, WelchConfig,
};

/// The configuration a measured frequency belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum FeatureKind {
    /// A pole of the free link (torque → hub rate resonance, nothing at the tip).
    FreePole,
    /// A zero of the collocated torque → hub-rate response (antiresonance): the link's
    /// frequencies with the hub held.
    FreeZero,
    /// A pole of the link locked to the sensor (ringing of the force, open loop).
    LockedPole,
    /// A pole of the Eq. 9 loop around the locked link, at the run's gains and period.
    ClosedLoopPole {
        /// Force gain K_f.
        kf: f64,
        /// Rate gain K_v.
        kv: f64,
        /// Controller period T in s.
        period_s: f64,
    },
}

impl FeatureKind {
    /// Short name for reports.
    pub fn label(&self) -> &'static str {
        match self {
            FeatureKind::FreePole => "free_pole",
            FeatureKind::FreeZero => "free_zero",
            FeatureKind::LockedPole => "locked_pole",
            FeatureKind::ClosedLoopPole { .. } => "closed_loop_pole",
        }
    }
}

/// One measured frequency.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Feature {
    /// The run it was measured in.
    pub run_id: String,
    /// What it is a frequency of.
    #[serde(flatten)]
    pub kind: FeatureKind,
    /// Frequency in Hz.
    pub hz: f64,
    /// Prominence in dB over the neighbouring spectrum (peaks) or under it (zeros).
    pub prominence_db: f64,
}

/// Minimum prominence of a feature, in dB: a noise ripple of a Welch estimate averaged over
/// K ≥ 8 segments stays within about ±3 dB.
const MIN_PROMINENCE_DB: f64 = 10.0;

/// Frequencies below this multiple of the frequency resolution are left out (the rigid
/// body's integrator and the detrending dominate there).
const MIN_BINS: f64 = 3.0;

/// Every feature of every run of `runs`.
pub fn measured_features(runs: &[FitRun]) -> Vec<Feature> {
    let mut out = Vec::new();
    for r in runs {
        let fs = 1.0 / r.sample_period_s;
        if !(fs.is_finite() && fs > 0.0) || r.len() < 256 {
            continue;
        }
        if !r.contact && r.experiment == "free_random" {
            out.extend(free_features(r, fs));
        } else if r.contact && r.meta("controller") == Some("open_loop") {
            if let Some(f) = &r.force {
                out.extend(ringing(r, f, fs, FeatureKind::LockedPole));
            }
        } else if r.contact
            && r.experiment == "closed_loop"
            && r.meta("controller") == Some("explicit_force")
        {
            let gain = |k: &str| r.meta(k).and_then(|v| v.trim().parse::<f64>().ok());
            if let (Some(kf), Some(kv)) = (gain("kf"), gain("kv")) {
                let kind = FeatureKind::ClosedLoopPole {
                    kf,
                    kv,
                    period_s: r.sample_period_s,
                };
                out.extend(ringing(r, &r.tau_cmd, fs, kind));
            }
        }
    }
    out
}

/// Poles (peaks) and zeros (dips) of a free run's torque → hub-rate response.
fn free_features(r: &FitRun, fs: f64) -> Vec<Feature> {
    let Some(y) = r.theta_dot.as_ref() else {
        return Vec::new();
    };
    let Ok(cfg) = WelchConfig::for_record(r.len(), 8) else {
        return Vec::new();
    };
    let Ok(frf) = frf_h1(&r.tau_cmd, y, fs, &cfg) else {
        return Vec::new();
    };
    let Ok(suu) = welch_psd(&r.tau_cmd, fs, &cfg) else {
        return Vec::new();
    };
    let df = fs / cfg.segment_len() as f64;
    let mut excited = excited_band(&suu.density);
    // Under a position loop (`position_kp`) the command carries the feedback of the sensor
    // noise too: outside the excitation's band H1 tends to the loop's −1/C, not to the arm,
    // and its peaks there are biased (a drawn rig's second free pole read 3.5 % low). There
    // only the excitation's band (`excitation_bandwidth_hz`, else the input's) is used; an
    // open-loop run rings at its resonances wherever they are and keeps every bin.
    let feedback = r
        .meta("position_kp")
        .and_then(|v| v.trim().parse::<f64>().ok())
        .is_some_and(|kp| kp != 0.0);
    let band_hz = r
        .meta("excitation_bandwidth_hz")
        .and_then(|v| v.trim().parse::<f64>().ok())
        .filter(|b| *b > 0.0);
    if let (true, Some(b)) = (feedback, band_hz) {
        for (e, f) in excited.iter_mut().zip(&suu.freq_hz) {
            *e = *e && *f <= b;
        }
    }
    let mut out = Vec::new();
    let peaks = find_resonances_frf(
        &frf,
        &PeakConfig {
            min_prominence_db: MIN_PROMINENCE_DB,
            min_coherence: 0.8,
            ..PeakConfig::default()
        },
    );
    for pk in peaks {
        let bin = ((pk.hz / df).round() as usize).min(excited.len().saturating_sub(1));
        if pk.hz < MIN_BINS * df || (feedback && !excited[bin]) {
            continue;
        }
        out.push(Feature {
            run_id: r.run_id.clone(),
            kind: FeatureKind::FreePole,
            hz: pk.hz,
            prominence_db: pk.prominence_db,
        });
    }
    for (hz, prom) in dips(&frf, &excited) {
        if hz < MIN_BINS * df {
            continue;
        }
        out.push(Feature {
            run_id: r.run_id.clone(),
            kind: FeatureKind::FreeZero,
            hz,
            prominence_db: prom,
        });
    }
    out
}

/// Bins where the input carries power: within 30 dB of the input PSD's median over the bins
/// above a thousandth of its peak. Outside them an FRF's dips are the input's own roll-off.
fn excited_band(suu: &[f64]) -> Vec<bool> {
    let peak = suu.iter().copied().fold(0.0, f64::max);
    let mut live: Vec<f64> = suu.iter().copied().filter(|&v| v > 1e-3 * peak).collect();
    if live.is_empty() {
        return vec![false; suu.len()];
    }
    live.sort_by(f64::total_cmp);
    let median = live[live.len() / 2];
    suu.iter().map(|&v| v >= 1e-3 * median).collect()
}

/// Antiresonances of `|H|²`: local minima, inside the excited band, at least
/// [`MIN_PROMINENCE_DB`] below the lower of the two maxima that enclose them; placed by
/// parabolic interpolation of the log power.
fn dips(frf: &Frf, excited: &[bool]) -> Vec<(f64, f64)> {
    let p: Vec<f64> = frf.response.iter().map(|h| h.norm_sqr()).collect();
    let n = p.len();
    let df = frf.freq_hz.get(1).copied().unwrap_or(1.0) - frf.freq_hz[0];
    let mut out = Vec::new();
    for i in 1..n.saturating_sub(1) {
        if !(p[i] > 0.0 && p[i] < p[i - 1] && p[i] <= p[i + 1] && excited[i]) {
            continue;
        }
        let mut left = p[i];
        let mut j = i;
        while j > 0 && p[j - 1] >= p[j] {
            j -= 1;
            left = left.max(p[j]);
        }
        let mut right = p[i];
        let mut j = i;
        while j + 1 < n && p[j + 1] >= p[j] {
            j += 1;
            right = right.max(p[j]);
        }
        let prom = 10.0 * (left.min(right) / p[i]).log10();
        if prom < MIN_PROMINENCE_DB {
            continue;
        }
        let (la, lb, lc) = (p[i - 1].ln(), p[i].ln(), p[i + 1].ln());
        let den = la - 2.0 * lb + lc;
        let delta = if den > 0.0 {
            (0.5 * (la - lc) / den).clamp(-0.5, 0.5)
        } else {
            0.0
        };
        out.push((frf.freq_hz[i] + delta * df, prom));
    }
    out
}

/// Ringing components of `x` (a force or a command): PSD peaks of its first difference
/// (which takes out the steps of the reference), each placed on the whole record's
/// periodogram.
fn ringing(r: &FitRun, x: &[f64], fs: f64, kind: FeatureKind) -> Vec<Feature> {
    let d: Vec<f64> = x.windows(2).map(|w| w[1] - w[0]).collect();
    let Ok(cfg) = WelchConfig::for_record(d.len(), 4) else {
        return Vec::new();
    };
    let Ok(psd) = welch_psd(&d, fs, &cfg) else {
        return Vec::new();
    };
    let df = fs / cfg.segment_len() as f64;
    let peaks = find_resonances_psd(
        &psd,
        &PeakConfig {
            min_prominence_db: MIN_PROMINENCE_DB,
            ..PeakConfig::default()
        },
    );
    peaks
        .into_iter()
        .filter(|pk| pk.hz >= MIN_BINS * df && pk.hz < 0.45 * fs)
        .map(|pk| Feature {
            run_id: r.run_id.clone(),
            kind,
            hz: refine_on_record(&d, fs, pk.hz, df),
            prominence_db: pk.prominence_db,
        })
        .collect()
}

/// The maximum of the whole record's Hann-windowed periodogram within `±df` of `f0`: a scan
/// at a quarter of the record's resolution, then golden-section steps.
pub fn refine_on_record(x: &[f64], fs: f64, f0: f64, df: f64) -> f64 {
    let n = x.len();
    if n < 16 {
        return f0;
    }
    let w: Vec<f64> = (0..n)
        .map(|k| 0.5 - 0.5 * (std::f64::consts::TAU * k as f64 / n as f64).cos())
        .collect();
    let mean = x.iter().sum::<f64>() / n as f64;
    let xs: Vec<f64> = x.iter().zip(&w).map(|(v, w)| (v - mean) * w).collect();
    let power = |f: f64| {
        let step = std::f64::consts::TAU * f / fs;
        let (c1, s1) = (step.cos(), step.sin());
        let (mut c, mut s) = (1.0_f64, 0.0_f64);
        let (mut re, mut im) = (0.0, 0.0);
        for &v in &xs {
            re += v * c;
            im -= v * s;
            let cn = c * c1 - s * s1;
            s = s * c1 + c * s1;
            c = cn;
        }
        re * re + im * im
    };
    let fine = fs / n as f64 / 4.0;
    let steps = ((2.0 * df / fine).ceil() as usize).max(2);
    let (mut best, mut best_p) = (f0, power(f0));
    for k in 0..=steps {
        let f = f0 - df + 2.0 * df * k as f64 / steps as f64;
        let p = power(f);
        if p > best_p {
            best = f;
            best_p = p;
        }
    }
    let (mut a, mut b) = (best - fine, best + fine);
    let g = 0.5 * (5f64.sqrt() - 1.0);
    let (mut c, mut d) = (b - g * (b - a), a + g * (b - a));
    let (mut pc, mut pd) = (power(c), power(d));
    for _ in 0..30 {
        if pc > pd {
            b = d;
            d = c;
            pd = pc;
            c = b - g * (b - a);
            pc = power(c);
        } else {
            a = c;
            c = d;
            pc = pd;
            d = a + g * (b - a);
            pd = power(d);
        }
    }
    0.5 * (a + b)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn refine_places_a_decaying_sinusoid_between_bins() {
        let fs = 1000.0;
        let f = 103.37;
        let x: Vec<f64> = (0..3000)
            .map(|k| {
                let t = k as f64 / fs;
                (-0.3 * t).exp() * (std::f64::consts::TAU * f * t + 0.4).sin()
            })
            .collect();
        let got = refine_on_record(&x, fs, 104.0, 2.0);
        assert!((got - f).abs() < 0.01, "{got}");
    }

    #[test]
    fn excited_band_drops_the_roll_off() {
        let mut s = vec![1.0; 50];
        s.extend(vec![1e-5; 50]);
        let b = excited_band(&s);
        assert!(b[..50].iter().all(|&v| v) && b[50..].iter().all(|&v| !v));
    }
}
