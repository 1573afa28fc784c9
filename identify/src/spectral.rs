//! Spectral estimation: Welch PSD/CSD, frequency-response estimates, coherence, resonances.
//!
//! Conventions (the same as `scipy.signal.welch`/`csd` with `window="hann"`,
//! `scaling="density"`, `return_onesided=True`):
//!
//! - Segments of `segment_len` samples, overlapping by `overlap`, each detrended and multiplied
//!   by a periodic Hann window `w`.
//! - One-sided density `S_xy(f_k) = c_k / (f_s Σ w²) · mean_segments(conj(X_k) Y_k)` with
//!   `c_k = 2` except at DC and Nyquist (`c_k = 1`), in units²/Hz; `∫ S_xx df = var(x)`.
//! - Frequency response from `u` to `y`: `H1 = S_uy / S_uu` (Bendat & Piersol, *Random Data*,
//!   §9.2); with a reference `r` that drives a closed loop, the instrumental-variable estimate
//!   `H = S_ry / S_ru` (Ljung, *System Identification*, 2nd ed., §6.4 and §13.5), which is
//!   consistent where `H1` is biased toward `−1/C` by feedback of output noise.
//! - Coherence `γ²_xy = |S_xy|² / (S_xx S_yy)`.
//!
//! Resonances (the first look at a structure, e.g. the link modes of Fig. 6 of the seed paper)
//! are local maxima of `|H|²` (or of a PSD) that stand out by a prominence and, for an FRF, a
//! coherence threshold. Their frequency is refined by parabolic interpolation of the log power
//! and, for complex FRFs, by a local single-degree-of-freedom least-squares fit
//! (Levy 1959, with Sanathanan–Koerner reweighting); damping comes from that fit or from the
//! half-power bandwidth `ζ = (f₂ − f₁) / (2 f_n)`.

use rustfft::num_complex::Complex64;
use rustfft::FftPlanner;
use serde::{Deserialize, Serialize};

use crate::error::{check_finite, check_same_len, IdentifyError, Result};

/// How each segment is detrended before windowing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Detrend {
    /// No detrending.
    None,
    /// Remove the segment mean (the default, as in scipy).
    #[default]
    Constant,
    /// Remove the least-squares straight line.
    Linear,
}

/// Welch settings. Build with [`WelchConfig::new`] and the `with_*` setters, which validate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WelchConfig {
    /// Samples per segment (≥ 8). Frequency resolution is `fs / segment_len`.
    segment_len: usize,
    /// Samples shared by consecutive segments (< `segment_len`); default half a segment.
    overlap: usize,
    /// Detrending of each segment; default [`Detrend::Constant`].
    detrend: Detrend,
}

impl WelchConfig {
    /// Segments of `segment_len` samples, 50 % overlap, constant detrend.
    pub fn new(segment_len: usize) -> Result<Self> {
        if segment_len < 8 {
            return Err(IdentifyError::InvalidSetting {
                name: "segment_len",
                value: segment_len as f64,
                reason: "must be at least 8 samples",
            });
        }
        Ok(Self {
            segment_len,
            overlap: segment_len / 2,
            detrend: Detrend::Constant,
        })
    }

    /// A default for a record of `n_samples`: the largest power of two giving at least
    /// `min_segments` half-overlapping segments (at least 8 samples per segment).
    pub fn for_record(n_samples: usize, min_segments: usize) -> Result<Self> {
        let min_segments = min_segments.max(1);
        let mut len = 8usize;
        // With 50 % overlap, K segments of length L need (K + 1) L / 2 samples.
        while (min_segments + 1) * (2 * len) / 2 <= n_samples {
            len *= 2;
        }
        if len > n_samples {
            return Err(IdentifyError::TooShort {
                name: "signal",
                len: n_samples,
                min: 8,
            });
        }
        Self::new(len)
    }

    /// Sets the overlap in samples (must be below the segment length).
    pub fn with_overlap(mut self, overlap: usize) -> Result<Self> {
        if overlap >= self.segment_len {
            return Err(IdentifyError::InvalidSetting {
                name: "overlap",
                value: overlap as f64,
                reason: "must be smaller than segment_len",
            });
        }
        self.overlap = overlap;
        Ok(self)
    }

    /// Sets the detrending.
    pub fn with_detrend(mut self, detrend: Detrend) -> Self {
        self.detrend = detrend;
        self
    }

    /// Samples per segment.
    pub fn segment_len(&self) -> usize {
        self.segment_len
    }

    /// Overlap in samples.
    pub fn overlap(&self) -> usize {
        self.overlap
    }

    /// Detrending mode.
    pub fn detrend(&self) -> Detrend {
        self.detrend
    }

    /// Number of segments a record of `n` samples yields.
    pub fn segments_for(&self, n: usize) -> usize {
        if n < self.segment_len {
            0
        } else {
            (n - self.segment_len) / (self.segment_len - self.overlap) + 1
        }
    }
}

/// One-sided power spectral density.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Psd {
    /// Bin frequencies, `k fs / segment_len`, from 0 to Nyquist.
    pub freq_hz: Vec<f64>,
    /// Density in (signal unit)²/Hz.
    pub density: Vec<f64>,
    /// Number of averaged segments.
    pub segments: usize,
}

/// One-sided cross-spectral density `S_xy = E[conj(X) Y]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Csd {
    /// Bin frequencies.
    pub freq_hz: Vec<f64>,
    /// Complex density in (unit x)(unit y)/Hz.
    pub density: Vec<Complex64>,
    /// Number of averaged segments.
    pub segments: usize,
}

/// Which estimator produced a frequency response.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FrfEstimator {
    /// `S_uy / S_uu`: unbiased for output noise in open loop, biased in closed loop.
    H1,
    /// `S_ry / S_ru` with a reference `r` uncorrelated with the noise (closed loop).
    InstrumentalVariable,
}

/// A frequency-response estimate.
#[derive(Debug, Clone, PartialEq)]
pub struct Frf {
    /// Bin frequencies.
    pub freq_hz: Vec<f64>,
    /// Complex response `Y/U` per bin (output unit per input unit).
    pub response: Vec<Complex64>,
    /// Coherence per bin: `γ²_uy` for [`FrfEstimator::H1`], `γ²_ry` (reference to output)
    /// for [`FrfEstimator::InstrumentalVariable`].
    pub coherence: Vec<f64>,
    /// For the instrumental-variable estimate, `γ²_ru` (reference to input); `None` for H1.
    pub input_coherence: Option<Vec<f64>>,
    /// The estimator used.
    pub estimator: FrfEstimator,
    /// Number of averaged segments.
    pub segments: usize,
}

impl Frf {
    /// `|H|` per bin.
    pub fn magnitude(&self) -> Vec<f64> {
        self.response.iter().map(|h| h.norm()).collect()
    }

    /// Phase of `H` in radians per bin, in `(−π, π]`.
    pub fn phase_rad(&self) -> Vec<f64> {
        self.response.iter().map(|h| h.arg()).collect()
    }
}

/// Windowed one-sided FFTs of every segment of one signal.
struct SegmentSpectra {
    bins: Vec<Vec<Complex64>>,
}

fn hann_periodic(n: usize) -> Vec<f64> {
    (0..n)
        .map(|i| 0.5 - 0.5 * (std::f64::consts::TAU * i as f64 / n as f64).cos())
        .collect()
}

fn detrend_in_place(seg: &mut [f64], mode: Detrend) {
    let n = seg.len() as f64;
    match mode {
        Detrend::None => {}
        Detrend::Constant => {
            let mean = seg.iter().sum::<f64>() / n;
            seg.iter_mut().for_each(|v| *v -= mean);
        }
        Detrend::Linear => {
            // Least-squares line on t = 0..n-1, centred for conditioning.
            let tc = (n - 1.0) / 2.0;
            let mean = seg.iter().sum::<f64>() / n;
            let stt: f64 = (0..seg.len()).map(|i| (i as f64 - tc).powi(2)).sum();
            let sty: f64 = seg
                .iter()
                .enumerate()
                .map(|(i, v)| (i as f64 - tc) * v)
                .sum();
            let slope = sty / stt;
            for (i, v) in seg.iter_mut().enumerate() {
                *v -= mean + slope * (i as f64 - tc);
            }
        }
    }
}

fn check_signal(name: &'static str, x: &[f64], cfg: &WelchConfig) -> Result<()> {
    if x.len() < cfg.segment_len {
        return Err(IdentifyError::TooShort {
            name,
            len: x.len(),
            min: cfg.segment_len,
        });
    }
    check_finite(name, x)
}

fn check_fs(fs_hz: f64) -> Result<()> {
    if !(fs_hz.is_finite() && fs_hz > 0.0) {
        return Err(IdentifyError::InvalidSetting {
            name: "fs_hz",
            value: fs_hz,
            reason: "sampling rate must be positive and finite",
        });
    }
    Ok(())
}

/// The shared Welch machinery: per-segment spectra, then averaged products.
struct Welch {
    window: Vec<f64>,
    fft: std::sync::Arc<dyn rustfft::Fft<f64>>,
    cfg: WelchConfig,
    fs_hz: f64,
}

impl Welch {
    fn new(fs_hz: f64, cfg: &WelchConfig) -> Result<Self> {
        check_fs(fs_hz)?;
        let mut planner = FftPlanner::<f64>::new();
        Ok(Self {
            window: hann_periodic(cfg.segment_len),
            fft: planner.plan_fft_forward(cfg.segment_len),
            cfg: cfg.clone(),
            fs_hz,
        })
    }

    fn n_bins(&self) -> usize {
        self.cfg.segment_len / 2 + 1
    }

    fn freqs(&self) -> Vec<f64> {
        let df = self.fs_hz / self.cfg.segment_len as f64;
        (0..self.n_bins()).map(|k| k as f64 * df).collect()
    }

    fn spectra(&self, x: &[f64]) -> SegmentSpectra {
        let l = self.cfg.segment_len;
        let step = l - self.cfg.overlap;
        let k = self.cfg.segments_for(x.len());
        let mut seg = vec![0.0; l];
        let mut buf = vec![Complex64::new(0.0, 0.0); l];
        let mut bins = Vec::with_capacity(k);
        for s in 0..k {
            seg.copy_from_slice(&x[s * step..s * step + l]);
            detrend_in_place(&mut seg, self.cfg.detrend);
            for ((b, v), w) in buf.iter_mut().zip(&seg).zip(&self.window) {
                *b = Complex64::new(v * w, 0.0);
            }
            self.fft.process(&mut buf);
            bins.push(buf[..self.n_bins()].to_vec());
        }
        SegmentSpectra { bins }
    }

    /// Averaged `conj(X) Y` with density scaling.
    fn cross(&self, x: &SegmentSpectra, y: &SegmentSpectra) -> Vec<Complex64> {
        let nb = self.n_bins();
        let mut acc = vec![Complex64::new(0.0, 0.0); nb];
        for (xs, ys) in x.bins.iter().zip(&y.bins) {
            for ((a, xv), yv) in acc.iter_mut().zip(xs).zip(ys) {
                *a += xv.conj() * yv;
            }
        }
        let s2: f64 = self.window.iter().map(|w| w * w).sum();
        let base = 1.0 / (self.fs_hz * s2 * x.bins.len() as f64);
        let nyquist = if self.cfg.segment_len % 2 == 0 {
            Some(nb - 1)
        } else {
            None
        };
        for (k, a) in acc.iter_mut().enumerate() {
            let c = if k == 0 || Some(k) == nyquist {
                1.0
            } else {
                2.0
            };
            *a *= c * base;
        }
        acc
    }

    fn auto(&self, x: &SegmentSpectra) -> Vec<f64> {
        self.cross(x, x).into_iter().map(|c| c.re).collect()
    }
}

/// Welch power spectral density of `x` sampled at `fs_hz`, in units²/Hz.
///
/// ```
/// use flexarm_identify::spectral::{welch_psd, WelchConfig};
/// let x: Vec<f64> = (0..4096).map(|i| (0.1 * i as f64).sin()).collect();
/// let psd = welch_psd(&x, 1000.0, &WelchConfig::new(512)?)?;
/// assert_eq!(psd.freq_hz.len(), 257);
/// # Ok::<(), flexarm_identify::IdentifyError>(())
/// ```
pub fn welch_psd(x: &[f64], fs_hz: f64, cfg: &WelchConfig) -> Result<Psd> {
    check_signal("x", x, cfg)?;
    let w = Welch::new(fs_hz, cfg)?;
    let sx = w.spectra(x);
    Ok(Psd {
        freq_hz: w.freqs(),
        density: w.auto(&sx),
        segments: sx.bins.len(),
    })
}

/// Welch cross-spectral density `S_xy = E[conj(X) Y]` (scipy's `csd(x, y)`).
pub fn welch_csd(x: &[f64], y: &[f64], fs_hz: f64, cfg: &WelchConfig) -> Result<Csd> {
    check_same_len("x", x, "y", y)?;
    check_signal("x", x, cfg)?;
    check_signal("y", y, cfg)?;
    let w = Welch::new(fs_hz, cfg)?;
    let (sx, sy) = (w.spectra(x), w.spectra(y));
    Ok(Csd {
        freq_hz: w.freqs(),
        density: w.cross(&sx, &sy),
        segments: sx.bins.len(),
    })
}

fn coherence_of(sxy: &[Complex64], sxx: &[f64], syy: &[f64]) -> Vec<f64> {
    sxy.iter()
        .zip(sxx.iter().zip(syy))
        .map(|(c, (a, b))| {
            let d = a * b;
            if d > 0.0 {
                (c.norm_sqr() / d).min(1.0)
            } else {
                0.0
            }
        })
        .collect()
}

/// Magnitude-squared coherence `γ²_xy` per bin (frequencies as in [`welch_psd`]).
pub fn coherence(x: &[f64], y: &[f64], fs_hz: f64, cfg: &WelchConfig) -> Result<Psd> {
    check_same_len("x", x, "y", y)?;
    check_signal("x", x, cfg)?;
    check_signal("y", y, cfg)?;
    let w = Welch::new(fs_hz, cfg)?;
    let (sx, sy) = (w.spectra(x), w.spectra(y));
    let c = coherence_of(&w.cross(&sx, &sy), &w.auto(&sx), &w.auto(&sy));
    Ok(Psd {
        freq_hz: w.freqs(),
        density: c,
        segments: sx.bins.len(),
    })
}

fn safe_div(a: Complex64, b: Complex64) -> Complex64 {
    if b.norm_sqr() > 0.0 {
        a / b
    } else {
        Complex64::new(f64::NAN, f64::NAN)
    }
}

/// H1 frequency-response estimate from input `u` to output `y`: `S_uy / S_uu`.
///
/// Unbiased for noise on `y` that is uncorrelated with `u` (open loop). In a closed loop the
/// input is correlated with the output noise and H1 tends to `−1/C` where noise dominates;
/// use [`frf_iv`] with the loop's reference there.
pub fn frf_h1(u: &[f64], y: &[f64], fs_hz: f64, cfg: &WelchConfig) -> Result<Frf> {
    check_same_len("u", u, "y", y)?;
    check_signal("u", u, cfg)?;
    check_signal("y", y, cfg)?;
    let w = Welch::new(fs_hz, cfg)?;
    Ok(h1_of(&w, &w.spectra(u), &w.spectra(y)))
}

/// H1 from the segment spectra of `u` and `y` (shared by [`frf_h1`] and [`spectrum_pooled`]).
fn h1_of(w: &Welch, su: &SegmentSpectra, sy: &SegmentSpectra) -> Frf {
    let suy = w.cross(su, sy);
    let suu = w.auto(su);
    let syy = w.auto(sy);
    Frf {
        freq_hz: w.freqs(),
        response: suy
            .iter()
            .zip(&suu)
            .map(|(c, a)| safe_div(*c, Complex64::new(*a, 0.0)))
            .collect(),
        coherence: coherence_of(&suy, &suu, &syy),
        input_coherence: None,
        estimator: FrfEstimator::H1,
        segments: su.bins.len(),
    }
}

/// Instrumental-variable frequency response for closed-loop data: `S_ry / S_ru`, where `r`
/// is an external reference (or dither) that drives the loop and is uncorrelated with the
/// disturbances. Consistent for the plant from `u` to `y` whatever the feedback.
pub fn frf_iv(r: &[f64], u: &[f64], y: &[f64], fs_hz: f64, cfg: &WelchConfig) -> Result<Frf> {
    check_same_len("r", r, "u", u)?;
    check_same_len("r", r, "y", y)?;
    check_signal("r", r, cfg)?;
    check_signal("u", u, cfg)?;
    check_signal("y", y, cfg)?;
    let w = Welch::new(fs_hz, cfg)?;
    Ok(iv_of(&w, &w.spectra(r), &w.spectra(u), &w.spectra(y)))
}

/// `S_ry / S_ru` from the segment spectra (shared by [`frf_iv`] and [`spectrum_pooled`]).
fn iv_of(w: &Welch, sr: &SegmentSpectra, su: &SegmentSpectra, sy: &SegmentSpectra) -> Frf {
    let sry = w.cross(sr, sy);
    let sru = w.cross(sr, su);
    let srr = w.auto(sr);
    let suu = w.auto(su);
    let syy = w.auto(sy);
    Frf {
        freq_hz: w.freqs(),
        response: sry
            .iter()
            .zip(&sru)
            .map(|(a, b)| safe_div(*a, *b))
            .collect(),
        coherence: coherence_of(&sry, &srr, &syy),
        input_coherence: Some(coherence_of(&sru, &srr, &suu)),
        estimator: FrfEstimator::InstrumentalVariable,
        segments: sr.bins.len(),
    }
}

/// The report of [`spectrum`] / [`spectrum_pooled`] for an estimated response.
fn report_of(frf: &Frf, fs_hz: f64, welch: &WelchConfig, peaks: &PeakConfig) -> SpectrumReport {
    SpectrumReport {
        resonances: find_resonances_frf(frf, peaks),
        fs_hz,
        estimator: frf.estimator,
        segment_len: welch.segment_len(),
        segments: frf.segments,
        resolution_hz: fs_hz / welch.segment_len() as f64,
    }
}

/// What `flexarm spectrum` reports: the resonances of the frequency response from one column
/// to another, and how they were estimated. Serializes with the keys of the CLI contract
/// (`resonances`, `fs_hz`) plus the estimator and its resolution.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SpectrumReport {
    /// Resonances, by frequency.
    pub resonances: Vec<Resonance>,
    /// Sampling rate in Hz.
    pub fs_hz: f64,
    /// `h1` (open loop) or `instrumental_variable` (closed loop, with a reference).
    pub estimator: FrfEstimator,
    /// Welch segment length in samples.
    pub segment_len: usize,
    /// Number of averaged segments.
    pub segments: usize,
    /// Frequency resolution `fs / segment_len` in Hz.
    pub resolution_hz: f64,
}

/// The frequency response from `input` to `output` and its resonances. With a `reference`
/// (the external signal that drives a closed loop) the instrumental-variable estimate is
/// used, otherwise H1; H1 on closed-loop data is biased toward `−1/C` (see [`frf_h1`]).
pub fn spectrum(
    input: &[f64],
    output: &[f64],
    reference: Option<&[f64]>,
    fs_hz: f64,
    welch: &WelchConfig,
    peaks: &PeakConfig,
) -> Result<(Frf, SpectrumReport)> {
    let frf = match reference {
        Some(r) => frf_iv(r, input, output, fs_hz, welch)?,
        None => frf_h1(input, output, fs_hz, welch)?,
    };
    let report = report_of(&frf, fs_hz, welch, peaks);
    Ok((frf, report))
}

/// Settings of the resonance finder.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PeakConfig {
    /// Minimum prominence of a peak of `|H|²` (or PSD) over the higher of its two bases,
    /// in dB. Default 6 dB.
    pub min_prominence_db: f64,
    /// Minimum coherence at the peak bin (FRFs only). Default 0.8: below it the random
    /// error of `|H|` makes noise ripples look like peaks.
    pub min_coherence: f64,
    /// Search band in Hz, `[lo, hi]`. Default: everything above DC.
    pub band_hz: (f64, f64),
    /// At most this many resonances, the most prominent kept, reported by frequency.
    /// Default 8.
    pub max_peaks: usize,
}

impl Default for PeakConfig {
    fn default() -> Self {
        Self {
            min_prominence_db: 6.0,
            min_coherence: 0.8,
            band_hz: (0.0, f64::INFINITY),
            max_peaks: 8,
        }
    }
}

/// How a resonance's damping was obtained.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DampingMethod {
    /// Local single-degree-of-freedom least-squares fit of the complex FRF.
    SdofFit,
    /// Least-squares fit of an SDOF power spectrum `A / ((f_n² − f²)² + (2ζ f_n f)²)` to a
    /// PSD around the peak.
    PowerFit,
    /// Half-power bandwidth with both crossings found.
    HalfPower,
    /// Half-power bandwidth from one crossing, mirrored (the other side was masked by a
    /// neighbouring peak or the band edge).
    HalfPowerOneSided,
    /// No half-power crossing: damping not resolved.
    Unresolved,
}

/// A resonance found in an FRF or PSD (the `spectrum` command's `resonances[]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Resonance {
    /// Refined resonance frequency in Hz.
    pub hz: f64,
    /// Damping ratio (`None` where not resolved).
    pub zeta: Option<f64>,
    /// Coherence at the peak bin (`None` for a PSD).
    pub coherence: Option<f64>,
    /// Peak `|H|` (FRF) or peak density (PSD) at the peak bin.
    pub peak_value: f64,
    /// Prominence in dB.
    pub prominence_db: f64,
    /// Half-power bandwidth in bins of the estimate: damping is biased upward by the
    /// window's leakage when this is below about 5.
    pub bandwidth_bins: Option<f64>,
    /// How `zeta` was found.
    pub damping_method: DampingMethod,
}

/// Resonances of a frequency response: peaks of `|H|²` passing prominence and coherence
/// thresholds, frequency and damping refined by a local SDOF fit where it succeeds, else by
/// parabolic interpolation and half-power bandwidth.
pub fn find_resonances_frf(frf: &Frf, cfg: &PeakConfig) -> Vec<Resonance> {
    let power: Vec<f64> = frf.response.iter().map(|h| h.norm_sqr()).collect();
    find_peaks(
        &frf.freq_hz,
        &power,
        Some(&frf.coherence),
        Some(&frf.response),
        cfg,
    )
}

/// Resonances of a power spectral density (e.g. of a response to broadband excitation):
/// half-power bandwidth (`S = S_peak / 2`) refined by a local SDOF power-spectrum fit.
pub fn find_resonances_psd(psd: &Psd, cfg: &PeakConfig) -> Vec<Resonance> {
    find_peaks(&psd.freq_hz, &psd.density, None, None, cfg)
}

fn db_ratio(a: f64, b: f64) -> f64 {
    10.0 * (a / b).log10()
}

/// Prominence in the sense of `scipy.signal.peak_prominences`, as a dB ratio.
fn prominence_db(p: &[f64], i: usize) -> f64 {
    let peak = p[i];
    let mut left_min = peak;
    for j in (0..i).rev() {
        if p[j] > peak {
            break;
        }
        left_min = left_min.min(p[j]);
    }
    let mut right_min = peak;
    for &v in &p[i + 1..] {
        if v > peak {
            break;
        }
        right_min = right_min.min(v);
    }
    let base = left_min.max(right_min);
    if base > 0.0 {
        db_ratio(peak, base)
    } else {
        f64::INFINITY
    }
}

/// Linear interpolation of the frequency where `p` crosses `level` between bins `a`, `b`.
fn crossing(f: &[f64], p: &[f64], a: usize, b: usize, level: f64) -> f64 {
    let (pa, pb) = (p[a], p[b]);
    if (pb - pa).abs() < f64::MIN_POSITIVE {
        return f[a];
    }
    f[a] + (level - pa) / (pb - pa) * (f[b] - f[a])
}

fn find_peaks(
    f: &[f64],
    p: &[f64],
    coh: Option<&[f64]>,
    h: Option<&[Complex64]>,
    cfg: &PeakConfig,
) -> Vec<Resonance> {
    let n = p.len();
    if n < 3 {
        return Vec::new();
    }
    let df = f[1] - f[0];
    let smooth: Vec<f64> = (0..n)
        .map(|k| {
            let (lo, hi) = (k.saturating_sub(2), (k + 2).min(n - 1));
            p[lo..=hi].iter().sum::<f64>() / (hi - lo + 1) as f64
        })
        .collect();
    let raw = p;
    let mut found = Vec::new();
    for i in 1..n - 1 {
        let (a, b, c) = (p[i - 1], p[i], p[i + 1]);
        if !(b.is_finite() && b > 0.0 && b > a && b >= c) {
            continue;
        }
        if f[i] < cfg.band_hz.0 || f[i] > cfg.band_hz.1 {
            continue;
        }
        let prom = prominence_db(p, i);
        if prom < cfg.min_prominence_db {
            continue;
        }
        let coherence = coh.map(|c| c[i]);
        if coherence.is_some_and(|c| c < cfg.min_coherence) {
            continue;
        }
        // Parabolic interpolation of log power around the peak bin.
        let (la, lb, lc) = (a.max(1e-300).ln(), b.ln(), c.max(1e-300).ln());
        let denom = la - 2.0 * lb + lc;
        let delta = if denom < 0.0 {
            (0.5 * (la - lc) / denom).clamp(-0.5, 0.5)
        } else {
            0.0
        };
        let f_peak = f[i] + delta * df;
        // The peak bin's own value carries the estimate's random error (a PSD of a response
        // to noise scatters by 1/sqrt(K) per bin), so the half-power level and crossings are
        // taken on a 5-bin moving average; the fits below then use the raw bins.
        let peak_raw = raw[i];
        let p = &smooth;
        let mut i = i;
        while i > 0 && p[i - 1] > p[i] {
            i -= 1;
        }
        while i + 1 < n && p[i + 1] > p[i] {
            i += 1;
        }
        let b = p[i];
        // Half-power crossings, searching outward; a value above the peak on the way means a
        // stronger neighbour masks that side. Small noise ripples on the flank are crossed.
        let half = 0.5 * b;
        let mut left = None;
        let mut j = i;
        while j > 0 {
            if p[j - 1] <= half {
                left = Some(crossing(f, p, j - 1, j, half));
                break;
            }
            if p[j - 1] > b {
                break;
            }
            j -= 1;
        }
        let mut right = None;
        let mut j = i;
        while j + 1 < n {
            if p[j + 1] <= half {
                right = Some(crossing(f, p, j, j + 1, half));
                break;
            }
            if p[j + 1] > b {
                break;
            }
            j += 1;
        }
        let (bandwidth, method) = match (left, right) {
            (Some(l), Some(r)) => (Some(r - l), DampingMethod::HalfPower),
            (Some(l), None) => (Some(2.0 * (f_peak - l)), DampingMethod::HalfPowerOneSided),
            (None, Some(r)) => (Some(2.0 * (r - f_peak)), DampingMethod::HalfPowerOneSided),
            (None, None) => (None, DampingMethod::Unresolved),
        };
        let mut res = Resonance {
            hz: f_peak,
            zeta: bandwidth.map(|bw| bw / (2.0 * f_peak)),
            coherence,
            peak_value: if h.is_some() {
                peak_raw.sqrt()
            } else {
                peak_raw
            },
            prominence_db: prom,
            bandwidth_bins: bandwidth.map(|bw| bw / df),
            damping_method: method,
        };
        if let Some(bw) = bandwidth {
            let fit = match h {
                Some(h) => sdof_fit(f, h, coh, f_peak, bw).map(|r| (r, DampingMethod::SdofFit)),
                None => power_fit(f, raw, f_peak, bw).map(|r| (r, DampingMethod::PowerFit)),
            };
            if let Some(((fn_hz, zeta), method)) = fit {
                res.hz = fn_hz;
                res.zeta = Some(zeta);
                res.damping_method = method;
            }
        }
        found.push(res);
    }
    found.sort_by(|x, y| y.prominence_db.total_cmp(&x.prominence_db));
    found.truncate(cfg.max_peaks);
    found.sort_by(|x, y| x.hz.total_cmp(&y.hz));
    found
}

/// Local SDOF fit `H(ω) ≈ (b₀ + b₁ jω) / (a₀ − ω² + a₁ jω)` over the band
/// `f_peak ± 1.5 bw` by Levy's linearised least squares with Sanathanan–Koerner reweighting
/// and coherence weights. Returns `(f_n, ζ)` with `a₀ = ω_n²`, `a₁ = 2ζω_n`, or `None` when
/// the band is too narrow or the fit is not a lightly damped pole inside the band.
fn sdof_fit(
    f: &[f64],
    h: &[Complex64],
    coh: Option<&[f64]>,
    f_peak: f64,
    bw: f64,
) -> Option<(f64, f64)> {
    let lo = f_peak - 1.5 * bw;
    let hi = f_peak + 1.5 * bw;
    let idx: Vec<usize> = (0..f.len())
        .filter(|&k| f[k] >= lo && f[k] <= hi && f[k] > 0.0 && h[k].re.is_finite())
        .collect();
    if idx.len() < 6 {
        return None;
    }
    // Scale frequencies by the peak to keep the normal equations well conditioned.
    let w0 = std::f64::consts::TAU * f_peak;
    let mut a0 = 1.0;
    let mut a1 = bw / f_peak;
    let mut result = None;
    for _ in 0..4 {
        let mut rows: Vec<Vec<f64>> = Vec::with_capacity(2 * idx.len());
        let mut rhs = Vec::with_capacity(2 * idx.len());
        for &k in &idx {
            let w = std::f64::consts::TAU * f[k] / w0;
            let hk = h[k];
            // SK weight: 1 / |previous denominator|; coherence weight γ²/(1-γ²) capped.
            let den_prev = Complex64::new(a0 - w * w, a1 * w).norm();
            let g = coh.map_or(1.0, |c| (c[k] / (1.0 - c[k]).max(1e-3)).min(1e3));
            let wt = g.sqrt() / den_prev.max(1e-12);
            // H (a0 + j w a1) - b0 - j w b1 = w² H, unknowns [a0, a1, b0, b1].
            let c_a0 = hk;
            let c_a1 = Complex64::new(0.0, w) * hk;
            let c_b0 = Complex64::new(-1.0, 0.0);
            let c_b1 = Complex64::new(0.0, -w);
            let r = w * w * hk;
            rows.push(vec![c_a0.re * wt, c_a1.re * wt, c_b0.re * wt, c_b1.re * wt]);
            rhs.push(r.re * wt);
            rows.push(vec![c_a0.im * wt, c_a1.im * wt, c_b0.im * wt, c_b1.im * wt]);
            rhs.push(r.im * wt);
        }
        let x = crate::linalg::cholesky_solve(
            &crate::linalg::gram(&rows),
            &crate::linalg::at_b(&rows, &rhs),
        )?;
        if !(x[0] > 0.0 && x[1] > 0.0 && x.iter().all(|v| v.is_finite())) {
            return None;
        }
        a0 = x[0];
        a1 = x[1];
        let wn = a0.sqrt();
        result = Some((wn * f_peak, a1 / (2.0 * wn)));
    }
    let (fn_hz, zeta) = result?;
    if fn_hz < lo || fn_hz > hi || !(0.0..0.5).contains(&zeta) {
        return None;
    }
    Some((fn_hz, zeta))
}

/// SDOF power fit: `1/P(f) = c₀ + c₁ x + c₂ x²` with `x = (f/f_peak)²` is linear in `c`;
/// each bin's equation is multiplied by its `P_k` so that all bins count by relative error
/// (the Welch estimate's error is relative). Then `(f_n/f_peak)⁴ = c₀/c₂` and
/// `4ζ² − 2 = c₁ / (c₂ (f_n/f_peak)²)`.
fn power_fit(f: &[f64], p: &[f64], f_peak: f64, bw: f64) -> Option<(f64, f64)> {
    let lo = f_peak - 1.5 * bw;
    let hi = f_peak + 1.5 * bw;
    let mut rows = Vec::new();
    for k in 0..f.len() {
        if f[k] >= lo && f[k] <= hi && f[k] > 0.0 && p[k] > 0.0 && p[k].is_finite() {
            let x = (f[k] / f_peak).powi(2);
            rows.push(vec![p[k], p[k] * x, p[k] * x * x]);
        }
    }
    if rows.len() < 6 {
        return None;
    }
    let scale = rows.iter().map(|r| r[0]).fold(0.0, f64::max);
    for r in rows.iter_mut() {
        r.iter_mut().for_each(|v| *v /= scale);
    }
    let ones = vec![1.0; rows.len()];
    let c = crate::linalg::cholesky_solve(
        &crate::linalg::gram(&rows),
        &crate::linalg::at_b(&rows, &ones),
    )?;
    if !(c[0] > 0.0 && c[2] > 0.0) {
        return None;
    }
    let wn2 = (c[0] / c[2]).sqrt();
    let zeta2 = (c[1] / (c[2] * wn2) + 2.0) / 4.0;
    if !(zeta2 > 0.0 && zeta2 < 0.25) {
        return None;
    }
    let fn_hz = wn2.sqrt() * f_peak;
    if fn_hz < lo || fn_hz > hi {
        return None;
    }
    Some((fn_hz, zeta2.sqrt()))
}

/// One record (a run, or a segment of one) for [`spectrum_pooled`]: input, output and the
/// optional closed-loop reference, sampled together.
#[derive(Debug, Clone, Copy)]
pub struct SpectrumRecord<'a> {
    /// The input `u` (e.g. `tau_cmd`).
    pub input: &'a [f64],
    /// The output `y`.
    pub output: &'a [f64],
    /// The external reference `r` driving the loop, for the instrumental-variable estimate.
    pub reference: Option<&'a [f64]>,
}

/// [`spectrum`] over several records of the same system at the same sampling rate: the Welch
/// segments of every record are averaged together (ensemble averaging, Bendat & Piersol,
/// *Random Data*, §11.5), so `K` records of one segment each give a `K`-average estimate with
/// a meaningful coherence, where one short record alone would give a coherence of 1 by
/// construction. Records need not have the same length; each must hold at least one segment.
/// Either every record has a reference (instrumental variable) or none has (H1).
///
/// With one record this is exactly [`spectrum`].
pub fn spectrum_pooled(
    records: &[SpectrumRecord<'_>],
    fs_hz: f64,
    welch: &WelchConfig,
    peaks: &PeakConfig,
) -> Result<(Frf, SpectrumReport)> {
    let Some(first) = records.first() else {
        return Err(IdentifyError::TooShort {
            name: "records",
            len: 0,
            min: 1,
        });
    };
    let with_reference = first.reference.is_some();
    let w = Welch::new(fs_hz, welch)?;
    let pool = |acc: &mut SegmentSpectra, x: &[f64]| acc.bins.extend(w.spectra(x).bins);
    let (mut su, mut sy, mut sr) = (
        SegmentSpectra { bins: Vec::new() },
        SegmentSpectra { bins: Vec::new() },
        SegmentSpectra { bins: Vec::new() },
    );
    for (i, rec) in records.iter().enumerate() {
        check_same_len("u", rec.input, "y", rec.output)?;
        check_signal("u", rec.input, welch)?;
        check_signal("y", rec.output, welch)?;
        match (rec.reference, with_reference) {
            (Some(r), true) => {
                check_same_len("r", r, "u", rec.input)?;
                check_signal("r", r, welch)?;
                pool(&mut sr, r);
            }
            (None, false) => {}
            _ => {
                return Err(IdentifyError::InvalidSetting {
                    name: "reference",
                    value: i as f64,
                    reason: "this record disagrees with the first on having a reference",
                })
            }
        }
        pool(&mut su, rec.input);
        pool(&mut sy, rec.output);
    }
    let frf = if with_reference {
        iv_of(&w, &sr, &su, &sy)
    } else {
        h1_of(&w, &su, &sy)
    };
    let report = report_of(&frf, fs_hz, welch, peaks);
    Ok((frf, report))
}
