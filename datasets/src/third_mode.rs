//! Does the link's third mode show in the logged signals above their noise? The test behind
//! the FE truth's `unmodeled_mode` (issue 30, item 5).
//!
//! A real beam has every mode; a two-mode model misses the third only where the data carry
//! it. The FE generator decides that per campaign, from the campaign's own runs:
//!
//! 1. **The third mode's share.** Every run is simulated again without measurement noise or
//!    quantisation on the FE reduced to the hub's rotation and its three lowest flexible modes
//!    and on the one reduced to two (contact, friction, delay, controller as in the campaign).
//!    The difference of the two, per logged channel (`theta`, `theta_dot`, `force`, `strain`),
//!    is what the third mode adds to it.
//! 2. **Its spectrum against the noise floor.** The share's one-sided Welch spectrum (Hann
//!    window of [`SEGMENT`] samples, half overlap) is compared, in bands of ±20 % around the
//!    third mode's free and locked-contact frequencies (folded about the Nyquist frequency:
//!    a mode above it shows aliased), with the channel's noise floor `2 σ² T`, σ² the
//!    variance of the noise the campaign's measurement chain adds (Gaussian noise plus
//!    quantisation `q²/12` where the channel is quantised; both white).
//! 3. **The decision.** The mode shows when in some run and channel the share's spectral
//!    peak is at least [`FACTOR`] times the floor (10 dB): a steady sinusoid shows from an
//!    amplitude of `√(6 F / L) σ ≈ 0.34 σ` (peak `A² L / (6 σ²)` times the floor for a Hann
//!    window of length L). The share is noise-free and the floor exact, so the decision has
//!    no scatter of its own: it says whether the third mode's peak would stand 10 dB above
//!    the noise in the logged spectrum.
//!
//! A channel without any noise (an ideal measurement) has a zero floor: there any share
//! shows.

use serde::Serialize;

/// Welch segment length in samples (about 2 Hz resolution at 1 kHz).
pub const SEGMENT: usize = 512;
/// The peak-to-floor ratio from which the mode shows (10 dB).
pub const FACTOR: f64 = 10.0;
/// Half-width of the bands around the third mode's frequencies, as a factor (÷/× 1.2).
pub const BAND_FACTOR: f64 = 1.2;

/// The test's figures for one channel of one run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ChannelShare {
    /// Run id.
    pub run_id: String,
    /// Logged column.
    pub channel: String,
    /// Standard deviation of the channel's measurement noise (noise and quantisation).
    pub noise_sd: f64,
    /// Peak of the share's spectrum in the bands over the noise floor (∞ without noise).
    pub peak_over_floor: f64,
    /// Frequency of that peak in Hz (as logged, i.e. after folding).
    pub peak_hz: f64,
}

/// One-sided Welch power spectral density of `x` (sample period `ts`) at the bin frequencies
/// `k / (L ts)`, k = 0..=L/2, Hann window of `SEGMENT` samples (shorter records: one
/// segment of the record's length), half overlap, mean removed per segment. Density scaling:
/// white noise of variance σ² gives `2 σ² ts` at every bin but the two ends.
pub fn welch_psd(x: &[f64], ts: f64) -> (Vec<f64>, Vec<f64>) {
    let l = SEGMENT.min(x.len());
    if l < 8 {
        return (Vec::new(), Vec::new());
    }
    let w: Vec<f64> = (0..l)
        .map(|n| 0.5 - 0.5 * (std::f64::consts::TAU * n as f64 / l as f64).cos())
        .collect();
    let w2: f64 = w.iter().map(|v| v * v).sum();
    let bins = l / 2 + 1;
    // A plain DFT per bin: a few segments of a few hundred bins per run.
    let mut psd = vec![0.0; bins];
    let step = l / 2;
    let mut segments = 0usize;
    let mut start = 0;
    let mut seg = vec![0.0; l];
    while start + l <= x.len() {
        let mean = x[start..start + l].iter().sum::<f64>() / l as f64;
        for n in 0..l {
            seg[n] = (x[start + n] - mean) * w[n];
        }
        for (k, p) in psd.iter_mut().enumerate() {
            let (mut re, mut im) = (0.0, 0.0);
            let d = std::f64::consts::TAU * k as f64 / l as f64;
            // Rotating phasor, renormalised every 64 steps against drift.
            let (c, s) = (d.cos(), d.sin());
            let (mut pr, mut pi) = (1.0f64, 0.0f64);
            for (n, v) in seg.iter().enumerate() {
                re += v * pr;
                im -= v * pi;
                let nr = pr * c - pi * s;
                pi = pr * s + pi * c;
                pr = nr;
                if n % 64 == 63 {
                    let a = (d * (n + 1) as f64).sin_cos();
                    pr = a.1;
                    pi = a.0;
                }
            }
            *p += re * re + im * im;
        }
        segments += 1;
        start += step;
    }
    let scale = 2.0 * ts / (w2 * segments as f64);
    let freqs = (0..bins).map(|k| k as f64 / (l as f64 * ts)).collect();
    (freqs, psd.into_iter().map(|p| p * scale).collect())
}

/// Whether a logged frequency `f` (in [0, fs/2]) is an alias of a frequency in `[lo, hi]`.
pub fn aliases_into(f: f64, fs: f64, lo: f64, hi: f64) -> bool {
    let m_max = (hi / fs).ceil() as i64 + 1;
    (0..=m_max).any(|m| {
        let a = f + m as f64 * fs;
        let b = m as f64 * fs - f;
        (lo..=hi).contains(&a) || (lo..=hi).contains(&b)
    })
}

/// The share's spectral peak in the bands `±BAND_FACTOR` around `mode_hz` over the floor of
/// white noise of standard deviation `noise_sd`, and the peak's (logged) frequency.
pub fn peak_over_floor(share: &[f64], ts: f64, mode_hz: &[f64], noise_sd: f64) -> (f64, f64) {
    let (freqs, psd) = welch_psd(share, ts);
    let fs = 1.0 / ts;
    let mut best = (0.0f64, f64::NAN);
    for (f, p) in freqs.iter().zip(&psd) {
        let in_band = mode_hz
            .iter()
            .any(|m| aliases_into(*f, fs, m / BAND_FACTOR, m * BAND_FACTOR));
        if in_band && (best.1.is_nan() || *p > best.0) {
            best = (*p, *f);
        }
    }
    let floor = 2.0 * noise_sd * noise_sd * ts;
    let ratio = if floor > 0.0 {
        best.0 / floor
    } else if best.0 > 0.0 {
        f64::INFINITY
    } else {
        0.0
    };
    (ratio, best.1)
}

#[cfg(test)]
mod tests {
    use super::*;
    use flexarm_simulate::rng::Rng;

    #[test]
    fn white_noise_sits_on_its_floor() {
        let mut rng = Rng::new(4);
        let sd = 0.3;
        let x: Vec<f64> = (0..20_000).map(|_| sd * rng.normal()).collect();
        let ts = 1e-3;
        let (f, p) = welch_psd(&x, ts);
        assert_eq!(f.len(), SEGMENT / 2 + 1);
        assert!((f[1] - 1000.0 / SEGMENT as f64).abs() < 1e-12);
        let inner = &p[1..p.len() - 1];
        let mean = inner.iter().sum::<f64>() / inner.len() as f64;
        let floor = 2.0 * sd * sd * ts;
        assert!((mean / floor - 1.0).abs() < 0.03, "{mean} vs {floor}");
        // The noise alone stays far below the factor: no false detection.
        let (r, _) = peak_over_floor(&x, ts, &[224.0], sd);
        assert!(r < 2.5, "{r}");
    }

    #[test]
    fn a_sinusoid_peaks_at_a_l_over_6_sigma_sq_times_the_floor() {
        // Bin-centred: 60 bins of 1000/512 Hz.
        let ts = 1e-3;
        let f0 = 60.0 / (SEGMENT as f64 * ts);
        let a = 0.01;
        let x: Vec<f64> = (0..10_240)
            .map(|n| a * (std::f64::consts::TAU * f0 * n as f64 * ts).cos())
            .collect();
        let sd = 0.05;
        let (r, at) = peak_over_floor(&x, ts, &[f0], sd);
        let expect = a * a * SEGMENT as f64 / (6.0 * sd * sd);
        assert!((r / expect - 1.0).abs() < 1e-3, "{r} vs {expect}");
        assert!((at - f0).abs() < 1e-9);
        // Outside the bands it is not seen.
        let (r, _) = peak_over_floor(&x, ts, &[3.0 * f0], sd);
        assert!(r < 1e-3 * expect, "{r}");
        assert_eq!(peak_over_floor(&x, ts, &[f0], 0.0).0, f64::INFINITY);
    }

    #[test]
    fn a_mode_above_nyquist_shows_aliased() {
        let fs = 1000.0;
        // 700 Hz is logged at 300 Hz.
        assert!(aliases_into(300.0, fs, 650.0, 750.0));
        assert!(!aliases_into(200.0, fs, 650.0, 750.0));
        assert!(aliases_into(224.0, fs, 200.0, 260.0));
    }
}
