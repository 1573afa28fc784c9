//! `flexarm spectrum RUN_FILE... --input COLUMN --output COLUMN [--reference COLUMN]
//! [--profile P] [--segment-len N] [--json] [--svg FIG.svg] [--csv FRF.csv]`.
//!
//! The frequency response from one column of a run to another (Welch, H1; with `--reference`
//! the instrumental-variable estimate `S_ry / S_ru` for closed-loop runs, where H1 is biased),
//! and the resonances in it: frequency, damping ratio and coherence. Any column works, canonical
//! (`tau_cmd`, `theta`, `force`, ...) or extra (`tip_accel_counts`), from any run the ingest
//! crate reads: flexarm CSV, MCAP, Parquet or Arrow IPC run tables, or a foreign text log
//! through `--profile`. The run format's required signals (`tau_cmd`, and one of `theta`,
//! `force`, `strain`) are for fitting the arm model and are not asked for here: a `t, u, y`
//! CSV is enough (an MCAP run still needs its `tau_cmd` topic, the clock it is aligned on).
//!
//! Several run files are one ensemble: the Welch segments of every run are averaged together
//! (the runs must share the sampling rate). This is how repeated short tests, e.g. ten 4 s
//! swept sines, give a frequency response with a meaningful coherence.
//!
//! JSON (`--json`) is the contract of `cli.md`, `{"resonances": [{"hz", "zeta",
//! "coherence"}], "fs_hz"}`, plus more keys. `hz` and `coherence` are always numbers; `zeta`
//! is a number where the damping was resolved and `null` where it was not (no half-power
//! crossing on either side of the peak, or an impossible band, see below; `damping_method`
//! and `bandwidth_bins` are then `"unresolved"` and `null`), because JSON has no NaN and a
//! made-up number would be worse than none. The key is always present.
//!
//! Outputs (`--svg`, `--csv`) are written whole or not at all (temporary file, then rename),
//! and only after every input has been read and checked.
//!
//! Resonances are those of `flexarm_identify::spectral::find_resonances_frf`, except that two
//! closer than one frequency bin (neighbouring maxima of one noisy peak, refined onto the same
//! mode) are reported once, the more prominent kept, and that a damping whose half-power band
//! is not positive or is narrower than the Hann window's own line width (1.44 bins), or whose
//! ratio is not in `(0, 0.5)` (a broad hump, not a resonance), is reported as unresolved
//! (`zeta: null`), not as a number.
//!
//! # Limitations
//!
//! - Runs must be uniformly sampled (every spacing within 1 % of the mean) and share one rate;
//!   gaps are refused, not interpolated.
//! - With repeated *deterministic* excitation (the same sweep in every run) the coherence
//!   across runs measures repeatability: distortion that repeats (saturation harmonics) is
//!   coherent too. Restrict `--min-hz/--max-hz` to the excited band.
//! - Damping comes from a local single-mode fit: for outputs that are not single-mode shaped
//!   near the peak (a hub angle with its rigid-body roll-off and antiresonance) read the
//!   frequency, not `zeta`.

use anyhow::{bail, Context, Result};
use flexarm_identify::spectral::{
    spectrum_pooled, DampingMethod, Detrend, Frf, FrfEstimator, PeakConfig, Resonance,
    SpectrumRecord, SpectrumReport, WelchConfig,
};
use flexarm_ingest::{read_run, ReadOptions, RunTable, SignalRule, SourceProfile};
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};

use crate::svg;

/// Segments averaged by default (at least): the random error of `|H|` goes as `1/sqrt(K)`.
const DEFAULT_MIN_SEGMENTS: usize = 8;
/// Shortest segment accepted, in samples.
const MIN_SEGMENT_LEN: usize = 16;
/// Largest deviation of a time stamp from the uniform grid, in samples (stamp jitter).
const GRID_TOLERANCE: f64 = 0.25;
/// Largest relative disagreement of the metadata's sample period with the mean spacing.
const UNIFORM_TOLERANCE: f64 = 0.01;

/// Frequency axis of the figure.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum FreqAxis {
    /// Logarithmic (the default: resonances across decades).
    Log,
    /// Linear.
    Linear,
}

/// Segment detrending.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum DetrendArg {
    /// None.
    None,
    /// Remove each segment's mean (the default).
    Constant,
    /// Remove each segment's least-squares line (drifting signals, e.g. a joint angle).
    Linear,
}

/// Arguments of `flexarm spectrum`.
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// Run file(s): CSV, MCAP, Parquet/Arrow run tables, or text logs with --profile. Several
    /// files are averaged together as one ensemble.
    #[arg(required = true, value_name = "RUN_FILE")]
    pub runs: Vec<PathBuf>,
    /// Input column (canonical role like `tau_cmd`, or an extra column's name).
    #[arg(long, value_name = "COLUMN")]
    pub input: String,
    /// Output column.
    #[arg(long, value_name = "COLUMN")]
    pub output: String,
    /// The external reference of a closed loop (e.g. the position or force setpoint): uses
    /// the instrumental-variable estimate S_ry/S_ru instead of H1.
    #[arg(long, value_name = "COLUMN")]
    pub reference: Option<String>,
    /// Source profile (TOML) for text logs not in flexarm's CSV form.
    #[arg(long, value_name = "P")]
    pub profile: Option<PathBuf>,
    /// Welch segment length in samples (default: the largest power of two giving at least 8
    /// averaged segments over all runs). Resolution is fs / N.
    #[arg(long, value_name = "N")]
    pub segment_len: Option<usize>,
    /// Overlap of consecutive segments in samples (default: half a segment).
    #[arg(long, value_name = "N")]
    pub overlap: Option<usize>,
    /// Detrending of each segment.
    #[arg(long, value_enum, default_value = "constant")]
    pub detrend: DetrendArg,
    /// Lowest frequency searched for resonances and shown in the figure, Hz (default: the
    /// first bin above DC).
    #[arg(long, value_name = "HZ")]
    pub min_hz: Option<f64>,
    /// Highest frequency searched and shown, Hz (default: Nyquist).
    #[arg(long, value_name = "HZ")]
    pub max_hz: Option<f64>,
    /// Minimum coherence at a resonance's peak bin.
    #[arg(long, default_value_t = 0.8, value_name = "G2")]
    pub min_coherence: f64,
    /// Minimum prominence of a peak of |H|², dB.
    #[arg(long, default_value_t = 6.0, value_name = "DB")]
    pub min_prominence_db: f64,
    /// At most this many resonances (the most prominent).
    #[arg(long, default_value_t = 8, value_name = "N")]
    pub max_peaks: usize,
    /// Print one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
    /// Write the FRF figure (magnitude, phase, coherence; resonances marked) as SVG.
    #[arg(long, value_name = "FIG.svg")]
    pub svg: Option<PathBuf>,
    /// Frequency axis of the figure.
    #[arg(long, value_enum, default_value = "log")]
    pub freq_axis: FreqAxis,
    /// Figure title (default: input → output and the files).
    #[arg(long)]
    pub title: Option<String>,
    /// Write the FRF per bin as CSV (freq_hz, re, im, magnitude, magnitude_db, phase_deg,
    /// coherence[, input_coherence]).
    #[arg(long, value_name = "FRF.csv")]
    pub csv: Option<PathBuf>,
}

/// What was read from one run file.
#[derive(Debug, Clone, serde::Serialize)]
pub struct RunInfo {
    /// The file.
    pub file: String,
    /// Samples used.
    pub samples: usize,
    /// Sampling rate from its time column, Hz.
    pub fs_hz: f64,
    /// Welch segments it contributed.
    pub segments: usize,
}

/// The whole result: what `--json`, the table, the figure and the CSV are views of.
#[derive(Debug, Clone)]
pub struct Analysis {
    /// The estimate and its resonances (the contract's keys).
    pub report: SpectrumReport,
    /// The frequency response per bin.
    pub frf: Frf,
    /// With a reference: the (closed-loop biased) H1 estimate of the same data, for comparison.
    pub h1: Option<Frf>,
    /// The runs.
    pub runs: Vec<RunInfo>,
    /// Frequency band searched `(lo, hi)`, Hz.
    pub band_hz: (f64, f64),
}

struct Loaded {
    path: PathBuf,
    input: Vec<f64>,
    output: Vec<f64>,
    reference: Option<Vec<f64>>,
    fs_hz: f64,
}

/// A numeric column of `run` by name (not the time), or an error naming the file, the
/// column, where the name came from (`why`, e.g. "given by --input") and the columns there are.
pub(crate) fn lookup<'a>(
    run: &'a RunTable,
    path: &Path,
    name: &str,
    why: &str,
) -> Result<&'a [f64]> {
    match run.column(name) {
        Some(c) if name != "t" => Ok(c),
        _ => bail!(
            "{}: no column `{name}` ({why}); the run has: {}",
            path.display(),
            run.column_names()
                .into_iter()
                .filter(|c| c != "t")
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

/// The sampling rate of a run from its time column, refusing a non-uniform clock.
fn uniform_rate(run: &RunTable, path: &Path) -> Result<f64> {
    let t = run.t();
    let n = t.len();
    if n < 2 {
        bail!(
            "{}: {n} sample(s): too few samples for a spectrum",
            path.display()
        );
    }
    let mean_dt = (t[n - 1] - t[0]) / (n - 1) as f64;
    // A controller samples on its own uniform clock; recorders stamp the samples with jitter
    // (run-format.md). Stamps scattered around the uniform grid `t0 + k T` by less than a
    // quarter of a sample are that jitter (they shift phase by at most 2π f δ, small below
    // Nyquist/2), while a gap, a dropped sample or a rate change moves the grid by a whole
    // sample and is refused.
    for k in 1..n {
        let off_grid = t[k] - t[0] - k as f64 * mean_dt;
        if off_grid.abs() > GRID_TOLERANCE * mean_dt {
            let dt = t[k] - t[k - 1];
            bail!(
                "{}: non-uniform sampling: t[{k}] = {} s is {off_grid:.3e} s off the uniform \
                 grid of the mean spacing {mean_dt} s (t[{k}] - t[{}] = {dt} s; more than {} \
                 of a sample: a gap, a dropped sample or a rate change, not stamp jitter); \
                 spectra need a uniform clock (split the run at the gap or resample it)",
                path.display(),
                t[k],
                k - 1,
                GRID_TOLERANCE
            );
        }
    }
    if let Some(meta) = run.meta_f64("sample_period_s") {
        if (meta - mean_dt).abs() > UNIFORM_TOLERANCE * mean_dt {
            bail!(
                "{}: metadata sample_period_s = {meta} s disagrees with the time column's \
                 spacing {mean_dt} s",
                path.display()
            );
        }
    }
    Ok(1.0 / mean_dt)
}

fn check_excited(path: &Path, name: &str, x: &[f64]) -> Result<()> {
    let first = x[0];
    if x.iter().all(|v| *v == first) {
        bail!(
            "{}: column `{name}` is constant ({first}) over all {} samples: nothing to estimate \
             a frequency response from",
            path.display(),
            x.len()
        );
    }
    Ok(())
}

fn load(args: &Args) -> Result<Vec<Loaded>> {
    // a frequency response needs only its columns, not the arm model's required signals
    let mut opts = ReadOptions {
        signals: SignalRule::AnyColumns,
        ..ReadOptions::default()
    };
    if let Some(p) = &args.profile {
        opts.profile = Some(SourceProfile::load(p)?);
    }
    let mut loaded = Vec::with_capacity(args.runs.len());
    for path in &args.runs {
        // the library's errors already name the file and the place
        let run = read_run(path, &opts)?;
        let input = lookup(&run, path, &args.input, "given by --input")?;
        let output = lookup(&run, path, &args.output, "given by --output")?;
        let reference = args
            .reference
            .as_deref()
            .map(|r| lookup(&run, path, r, "given by --reference"))
            .transpose()?;
        let fs_hz = uniform_rate(&run, path)?;
        check_excited(path, &args.input, input)?;
        if let (Some(r), Some(name)) = (reference, args.reference.as_deref()) {
            check_excited(path, name, r)?;
        }
        loaded.push(Loaded {
            path: path.clone(),
            input: input.to_vec(),
            output: output.to_vec(),
            reference: reference.map(<[f64]>::to_vec),
            fs_hz,
        });
    }
    let fs0 = loaded[0].fs_hz;
    if let Some(l) = loaded.iter().find(|l| (l.fs_hz - fs0).abs() > 1e-3 * fs0) {
        bail!(
            "{}: sampled at {} Hz, but {} at {} Hz: runs averaged together must share the rate",
            l.path.display(),
            svg::fmt_num(l.fs_hz),
            loaded[0].path.display(),
            svg::fmt_num(fs0)
        );
    }
    Ok(loaded)
}

fn welch_config(args: &Args, loaded: &[Loaded]) -> Result<WelchConfig> {
    let shortest = loaded
        .iter()
        .min_by_key(|l| l.input.len())
        .expect("at least one run");
    let n_min = shortest.input.len();
    let len = match args.segment_len {
        Some(len) => {
            if len < MIN_SEGMENT_LEN {
                bail!("--segment-len {len}: at least {MIN_SEGMENT_LEN} samples");
            }
            if len > n_min {
                bail!(
                    "{}: too few samples: column `{}` has {n_min} samples, fewer than \
                     --segment-len {len}",
                    shortest.path.display(),
                    args.input
                );
            }
            len
        }
        None => {
            let total = |len: usize| -> usize {
                loaded
                    .iter()
                    .map(|l| WelchConfig::new(len).map_or(0, |c| c.segments_for(l.input.len())))
                    .sum()
            };
            let mut best = None;
            let mut len = MIN_SEGMENT_LEN;
            while len <= n_min {
                if total(len) >= DEFAULT_MIN_SEGMENTS {
                    best = Some(len);
                }
                len *= 2;
            }
            match best {
                Some(len) => len,
                None => bail!(
                    "{}: too few samples: column `{}` has {n_min} samples; {} averaged segments \
                     of at least {MIN_SEGMENT_LEN} samples need about {} (or give --segment-len)",
                    shortest.path.display(),
                    args.input,
                    DEFAULT_MIN_SEGMENTS,
                    (DEFAULT_MIN_SEGMENTS + 1) * MIN_SEGMENT_LEN / 2
                ),
            }
        }
    };
    let mut cfg = WelchConfig::new(len)?.with_detrend(match args.detrend {
        DetrendArg::None => Detrend::None,
        DetrendArg::Constant => Detrend::Constant,
        DetrendArg::Linear => Detrend::Linear,
    });
    if let Some(ov) = args.overlap {
        cfg = cfg
            .with_overlap(ov)
            .with_context(|| format!("--overlap {ov} with --segment-len {len}"))?;
    }
    Ok(cfg)
}

/// Two neighbouring local maxima of one noisy peak can both be refined onto the same mode:
/// resonances closer than one frequency bin are one, the more prominent kept.
fn merge_duplicates(res: &mut Vec<Resonance>, resolution_hz: f64) {
    let mut kept: Vec<Resonance> = Vec::with_capacity(res.len());
    for r in res.drain(..) {
        match kept.last_mut() {
            Some(last) if (r.hz - last.hz).abs() < resolution_hz => {
                if r.prominence_db > last.prominence_db {
                    *last = r;
                }
            }
            _ => kept.push(r),
        }
    }
    *res = kept;
}

/// The −3 dB width of a Hann window's main lobe, in bins (Harris 1978, Table 1): a peak whose
/// half-power band is narrower than a pure spectral line's shows no resolved damping.
const HANN_HALF_POWER_BINS: f64 = 1.44;

/// Largest damping ratio reported: `ζ = Δf / 2f` holds for light damping only, and an SDOF
/// response with `ζ ≥ 1/√2` has no peak at all; the local SDOF fit of identify accepts the
/// same range.
const MAX_RESONANT_ZETA: f64 = 0.5;

/// A half-power bandwidth that is not positive (the one-sided crossing fell on the wrong side
/// of the refined peak) or narrower than the window's own line width, or a damping ratio
/// outside `(0, 0.5)`, does not measure the damping of a resonance: report it as unresolved
/// rather than as a number.
fn unresolve_impossible(r: &mut Resonance) {
    let bad_bw = r
        .bandwidth_bins
        .is_some_and(|b| !(b.is_finite() && b >= HANN_HALF_POWER_BINS));
    let bad_zeta = r
        .zeta
        .is_some_and(|z| !(z.is_finite() && z > 0.0 && z < MAX_RESONANT_ZETA));
    if bad_bw || bad_zeta {
        r.zeta = None;
        r.bandwidth_bins = None;
        r.damping_method = DampingMethod::Unresolved;
    }
}

/// Reads every run, checks it, and estimates the frequency response and its resonances.
pub fn analyse(args: &Args) -> Result<Analysis> {
    if !(0.0..=1.0).contains(&args.min_coherence) {
        bail!("--min-coherence {}: must be in [0, 1]", args.min_coherence);
    }
    let loaded = load(args)?;
    let cfg = welch_config(args, &loaded)?;
    let fs_hz = loaded[0].fs_hz;
    let nyquist = fs_hz / 2.0;
    let df = fs_hz / cfg.segment_len() as f64;
    let band_hz = (
        args.min_hz.unwrap_or(df).max(0.0),
        args.max_hz.unwrap_or(nyquist).min(nyquist),
    );
    if !(band_hz.0.is_finite() && band_hz.1.is_finite()) || band_hz.0 >= band_hz.1 {
        bail!(
            "--min-hz/--max-hz: empty band [{}, {}] Hz (Nyquist is {nyquist} Hz)",
            band_hz.0,
            band_hz.1
        );
    }
    let peaks = PeakConfig {
        min_prominence_db: args.min_prominence_db,
        min_coherence: args.min_coherence,
        band_hz,
        max_peaks: args.max_peaks,
    };
    let records: Vec<SpectrumRecord<'_>> = loaded
        .iter()
        .map(|l| SpectrumRecord {
            input: &l.input,
            output: &l.output,
            reference: l.reference.as_deref(),
        })
        .collect();
    let (frf, mut report) = spectrum_pooled(&records, fs_hz, &cfg, &peaks).with_context(|| {
        format!(
            "estimating {} -> {} of {}",
            args.input,
            args.output,
            loaded[0].path.display()
        )
    })?;
    merge_duplicates(&mut report.resonances, report.resolution_hz);
    report.resonances.iter_mut().for_each(unresolve_impossible);
    let h1 = if args.reference.is_some() {
        let plain: Vec<SpectrumRecord<'_>> = records
            .iter()
            .map(|r| SpectrumRecord {
                reference: None,
                ..*r
            })
            .collect();
        Some(spectrum_pooled(&plain, fs_hz, &cfg, &peaks)?.0)
    } else {
        None
    };
    let runs = loaded
        .iter()
        .map(|l| RunInfo {
            file: l.path.display().to_string(),
            samples: l.input.len(),
            fs_hz: l.fs_hz,
            segments: cfg.segments_for(l.input.len()),
        })
        .collect();
    Ok(Analysis {
        report,
        frf,
        h1,
        runs,
        band_hz,
    })
}

/// The JSON object: the report's keys (`resonances`, `fs_hz`, `estimator`, `segment_len`,
/// `segments`, `resolution_hz`) plus `input`, `output`, `reference`, `band_hz` and `runs`.
pub fn to_json(args: &Args, a: &Analysis) -> Result<serde_json::Value> {
    let mut v = serde_json::to_value(&a.report)?;
    let obj = v.as_object_mut().expect("a struct serializes to an object");
    obj.insert("input".into(), args.input.clone().into());
    obj.insert("output".into(), args.output.clone().into());
    obj.insert(
        "reference".into(),
        args.reference
            .clone()
            .map_or(serde_json::Value::Null, Into::into),
    );
    obj.insert(
        "band_hz".into(),
        serde_json::json!([a.band_hz.0, a.band_hz.1]),
    );
    obj.insert("runs".into(), serde_json::to_value(&a.runs)?);
    Ok(v)
}

fn estimator_text(args: &Args, e: FrfEstimator) -> String {
    match (e, args.reference.as_deref()) {
        (FrfEstimator::InstrumentalVariable, Some(r)) => {
            format!("instrumental variable S_ry/S_ru (reference `{r}`)")
        }
        _ => "H1 = S_uy/S_uu".into(),
    }
}

fn files_text(runs: &[RunInfo]) -> String {
    let name = |r: &RunInfo| {
        Path::new(&r.file)
            .file_name()
            .map_or(r.file.clone(), |n| n.to_string_lossy().into_owned())
    };
    match runs {
        [one] => name(one),
        [first, .., last] => format!("{} runs ({} … {})", runs.len(), name(first), name(last)),
        [] => String::new(),
    }
}

/// The human-readable table.
pub fn to_text(args: &Args, a: &Analysis) -> String {
    let r = &a.report;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{}: {} -> {}, {}",
        files_text(&a.runs),
        args.input,
        args.output,
        estimator_text(args, r.estimator)
    );
    let _ = writeln!(
        s,
        "fs {} Hz; Welch {}-sample Hann segments, {} averaged, resolution {:.4} Hz; band {}–{} Hz",
        svg::fmt_num(r.fs_hz),
        r.segment_len,
        r.segments,
        r.resolution_hz,
        svg::fmt_num(a.band_hz.0),
        svg::fmt_num(a.band_hz.1)
    );
    if r.resonances.is_empty() {
        let _ = writeln!(
            s,
            "no resonance with coherence >= {} and prominence >= {} dB",
            args.min_coherence, args.min_prominence_db
        );
        return s;
    }
    let _ = writeln!(
        s,
        "{:>3} {:>10} {:>8} {:>9} {:>11} {:>9} {:>8}  damping from",
        "#", "f [Hz]", "zeta", "coherence", "|H| peak", "prom [dB]", "bw [bins]"
    );
    for (i, m) in r.resonances.iter().enumerate() {
        let _ = writeln!(
            s,
            "{:>3} {:>10.4} {:>8} {:>9.4} {:>11.4e} {:>9.1} {:>8}  {}",
            i + 1,
            m.hz,
            m.zeta.map_or("-".into(), |z| format!("{z:.4}")),
            m.coherence.unwrap_or(f64::NAN),
            m.peak_value,
            m.prominence_db,
            m.bandwidth_bins.map_or("-".into(), |b| format!("{b:.1}")),
            serde_json::to_value(m.damping_method)
                .ok()
                .and_then(|v| v.as_str().map(str::to_string))
                .unwrap_or_default()
        );
    }
    if r.segments < 2 {
        let _ = writeln!(
            s,
            "note: one segment only: coherence is 1 by construction (average more runs or \
             shorten --segment-len)"
        );
    }
    if r.resonances
        .iter()
        .any(|m| m.bandwidth_bins.is_some_and(|b| b < 5.0))
    {
        let _ = writeln!(
            s,
            "note: a half-power bandwidth under 5 bins biases zeta upward (Hann leakage); \
             lengthen --segment-len if the runs allow"
        );
    }
    s
}

/// Phase in degrees, unwrapped along the bins given (a jump over 180° is taken as a wrap).
fn unwrapped_deg(frf: &Frf, bins: &[usize]) -> Vec<f64> {
    let mut out = Vec::with_capacity(bins.len());
    let mut offset = 0.0;
    let mut prev: Option<f64> = None;
    for &k in bins {
        let p = frf.response[k].arg().to_degrees();
        if !p.is_finite() {
            out.push(f64::NAN);
            continue;
        }
        if let Some(q) = prev {
            let mut d = p + offset - q;
            while d > 180.0 {
                offset -= 360.0;
                d -= 360.0;
            }
            while d < -180.0 {
                offset += 360.0;
                d += 360.0;
            }
        }
        let v = p + offset;
        prev = Some(v);
        out.push(v);
    }
    out
}

fn db(frf: &Frf, k: usize) -> f64 {
    20.0 * frf.response[k].norm().log10()
}

fn padded(lo: f64, hi: f64, frac: f64) -> (f64, f64) {
    if !(lo.is_finite() && hi.is_finite()) {
        return (-1.0, 1.0);
    }
    if hi - lo < 1e-9 {
        return (lo - 1.0, hi + 1.0);
    }
    let pad = (hi - lo) * frac;
    (lo - pad, hi + pad)
}

fn phase_ticks(lo: f64, hi: f64) -> Vec<f64> {
    let span = hi - lo;
    let step = [45.0, 90.0, 180.0, 360.0, 720.0]
        .into_iter()
        .find(|s| span / s <= 6.0)
        .unwrap_or(1440.0);
    ((lo / step).ceil() as i64..=(hi / step).floor() as i64)
        .map(|k| k as f64 * step)
        .collect()
}

/// The FRF figure: magnitude in dB, unwrapped phase in degrees and coherence over frequency,
/// resonances marked; with a reference, the H1 estimate of the same data dashed for
/// comparison.
pub fn figure(args: &Args, a: &Analysis) -> svg::Figure {
    let frf = &a.frf;
    let (lo, hi) = a.band_hz;
    let lo_plot = match args.freq_axis {
        FreqAxis::Log => lo.max(frf.freq_hz.get(1).copied().unwrap_or(1.0)),
        FreqAxis::Linear => lo,
    };
    let bins: Vec<usize> = (0..frf.freq_hz.len())
        .filter(|&k| frf.freq_hz[k] >= lo_plot && frf.freq_hz[k] <= hi)
        .collect();
    let f: Vec<f64> = bins.iter().map(|&k| frf.freq_hz[k]).collect();
    let mag: Vec<f64> = bins.iter().map(|&k| db(frf, k)).collect();
    let ph = unwrapped_deg(frf, &bins);
    let range = |v: &[f64]| {
        v.iter()
            .filter(|x| x.is_finite())
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
                (a.min(*x), b.max(*x))
            })
    };
    let (mlo, mhi) = range(&mag);
    let (plo, phi) = range(&ph);
    let main_label = match frf.estimator {
        FrfEstimator::InstrumentalVariable => "instrumental variable S_ry/S_ru",
        FrfEstimator::H1 => "H1 = S_uy/S_uu",
    };
    let zip = |y: &[f64]| f.iter().copied().zip(y.iter().copied()).collect::<Vec<_>>();
    let mut mag_series = Vec::new();
    let mut ph_series = Vec::new();
    if let Some(h1) = &a.h1 {
        let m1: Vec<f64> = bins.iter().map(|&k| db(h1, k)).collect();
        let p1 = unwrapped_deg(h1, &bins);
        mag_series.push(
            svg::Series::line(zip(&m1), "#999", 1.2)
                .dashed("4 3")
                .labelled("H1 (biased under feedback)"),
        );
        ph_series.push(svg::Series::line(zip(&p1), "#999", 1.2).dashed("4 3"));
    }
    mag_series.push(svg::Series::line(zip(&mag), "#1f4e9c", 1.6).labelled(main_label));
    ph_series.push(svg::Series::line(zip(&ph), "#1f4e9c", 1.6));
    let coh: Vec<f64> = bins.iter().map(|&k| frf.coherence[k]).collect();
    let mut coh_series =
        vec![
            svg::Series::line(zip(&coh), "#2a7f3a", 1.4).labelled(match frf.estimator {
                FrfEstimator::InstrumentalVariable => "γ² reference→output",
                FrfEstimator::H1 => "γ² input→output",
            }),
        ];
    if let Some(ic) = &frf.input_coherence {
        let v: Vec<f64> = bins.iter().map(|&k| ic[k]).collect();
        coh_series.push(
            svg::Series::line(zip(&v), "#c77c11", 1.2)
                .dashed("5 2")
                .labelled("γ² reference→input"),
        );
    }
    let (plo, phi) = padded(plo, phi, 0.05);
    let scale = match args.freq_axis {
        FreqAxis::Log => svg::Scale::Log,
        FreqAxis::Linear => svg::Scale::Linear,
    };
    let mut coh_panel = svg::Panel::new(
        svg::Axis::linear("coherence γ²", (0.0, 1.02)).with_ticks(vec![0.0, 0.25, 0.5, 0.75, 1.0]),
        coh_series,
    );
    coh_panel.hlines.push((args.min_coherence, "#c33".into()));
    coh_panel.weight = 0.6;
    let markers = a
        .report
        .resonances
        .iter()
        .map(|m| svg::Marker {
            x: m.hz,
            label: Some(format!(
                "{} Hz, ζ {}, γ² {}",
                svg::fmt_num(m.hz),
                m.zeta.map_or("unresolved".into(), |z| format!("{z:.3}")),
                m.coherence.map_or("-".into(), |c| format!("{c:.3}"))
            )),
            color: "#c33".into(),
        })
        .collect();
    let title = args
        .title
        .clone()
        .unwrap_or_else(|| format!("{} → {}: {}", args.input, args.output, files_text(&a.runs)));
    let r = &a.report;
    svg::Figure {
        title,
        subtitle: Some(format!(
            "fs {} Hz, {}-sample Hann segments × {}, resolution {} Hz, {}",
            svg::fmt_num(r.fs_hz),
            r.segment_len,
            r.segments,
            svg::fmt_num(r.resolution_hz),
            estimator_text(args, r.estimator)
        )),
        x: svg::Axis::new("frequency [Hz]", scale, (lo_plot, hi)),
        panels: vec![
            svg::Panel::new(
                svg::Axis::linear("|H| [dB]", padded(mlo, mhi, 0.08)),
                mag_series,
            ),
            svg::Panel::new(
                svg::Axis::linear("phase [deg]", (plo, phi)).with_ticks(phase_ticks(plo, phi)),
                ph_series,
            ),
            coh_panel,
        ],
        markers,
        width: 860.0,
        height: 680.0,
    }
}

/// The FRF per bin as CSV text, with `#` comment lines saying what it is.
pub fn frf_csv(args: &Args, a: &Analysis) -> String {
    let frf = &a.frf;
    let r = &a.report;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "# flexarm spectrum: {} -> {}, {}",
        args.input,
        args.output,
        estimator_text(args, r.estimator)
    );
    let _ = writeln!(
        s,
        "# fs_hz: {}\n# segment_len: {}\n# segments: {}",
        r.fs_hz, r.segment_len, r.segments
    );
    for run in &a.runs {
        let _ = writeln!(s, "# run: {}", run.file);
    }
    let iv = frf.input_coherence.is_some();
    s.push_str("freq_hz,re,im,magnitude,magnitude_db,phase_deg,coherence");
    s.push_str(if iv { ",input_coherence\n" } else { "\n" });
    for k in 0..frf.freq_hz.len() {
        let h = frf.response[k];
        let _ = write!(
            s,
            "{},{},{},{},{},{},{}",
            frf.freq_hz[k],
            h.re,
            h.im,
            h.norm(),
            db(frf, k),
            h.arg().to_degrees(),
            frf.coherence[k]
        );
        if let Some(ic) = &frf.input_coherence {
            let _ = write!(s, ",{}", ic[k]);
        }
        s.push('\n');
    }
    s
}

fn write_whole(path: &Path, text: &str) -> Result<()> {
    flexarm_ingest::write_atomic(path, |w| {
        w.write_all(text.as_bytes())
            .map_err(|cause| flexarm_ingest::IngestError::Io {
                path: path.to_path_buf(),
                action: "write",
                cause,
            })
    })?;
    Ok(())
}

/// Run the command.
pub fn run(args: Args) -> Result<()> {
    let a = analyse(&args)?;
    if a.report.segments < 2 {
        eprintln!(
            "flexarm spectrum: warning: one Welch segment only, coherence is 1 by construction"
        );
    }
    // everything is computed before anything is written
    let svg_text = args.svg.as_ref().map(|_| figure(&args, &a).to_svg());
    let csv_text = args.csv.as_ref().map(|_| frf_csv(&args, &a));
    if let (Some(p), Some(t)) = (&args.svg, &svg_text) {
        write_whole(p, t)?;
    }
    if let (Some(p), Some(t)) = (&args.csv, &csv_text) {
        write_whole(p, t)?;
    }
    // write, not print!: a closed pipe (`| head`) is an error to report, not a panic
    let mut out = std::io::stdout().lock();
    if args.json {
        writeln!(out, "{}", serde_json::to_string(&to_json(&args, &a)?)?)?;
    } else {
        write!(out, "{}", to_text(&args, &a))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        args: Args,
    }

    #[test]
    fn parses_the_contract_flags_and_more() {
        let c = Cli::try_parse_from([
            "x",
            "a.csv",
            "--input",
            "tau_cmd",
            "--output",
            "theta",
            "--profile",
            "p.toml",
            "--json",
        ])
        .unwrap();
        assert_eq!(c.args.runs, vec![PathBuf::from("a.csv")]);
        assert!(c.args.json && c.args.reference.is_none());
        assert_eq!(c.args.profile, Some(PathBuf::from("p.toml")));
        let c = Cli::try_parse_from([
            "x",
            "a.txt",
            "b.txt",
            "--input",
            "tau_cmd",
            "--output",
            "tip_accel_counts",
            "--reference",
            "u",
            "--segment-len",
            "2000",
            "--svg",
            "f.svg",
            "--csv",
            "f.csv",
            "--freq-axis",
            "linear",
            "--max-hz",
            "25",
        ])
        .unwrap();
        assert_eq!(c.args.runs.len(), 2);
        assert_eq!(c.args.segment_len, Some(2000));
        assert_eq!(c.args.freq_axis, FreqAxis::Linear);
        assert_eq!(c.args.max_hz, Some(25.0));
        assert!(Cli::try_parse_from(["x", "a.csv", "--input", "tau_cmd"]).is_err());
        assert!(Cli::try_parse_from(["x", "--input", "a", "--output", "b"]).is_err());
    }

    fn res(hz: f64, prominence_db: f64, zeta: Option<f64>, bw: Option<f64>) -> Resonance {
        Resonance {
            hz,
            zeta,
            coherence: Some(0.99),
            peak_value: 1.0,
            prominence_db,
            bandwidth_bins: bw,
            damping_method: DampingMethod::HalfPowerOneSided,
        }
    }

    #[test]
    fn duplicates_merge_and_impossible_damping_is_unresolved() {
        let mut v = vec![
            res(3.0, 10.0, Some(0.1), Some(8.0)),
            res(17.75, 18.0, Some(0.02), Some(5.5)),
            res(17.77, 6.0, Some(0.02), Some(8.0)),
            res(20.0, 9.0, Some(0.04), Some(6.0)),
        ];
        merge_duplicates(&mut v, 0.25);
        let hz: Vec<f64> = v.iter().map(|r| r.hz).collect();
        assert_eq!(hz, vec![3.0, 17.75, 20.0]);
        for (zeta, bw, resolved) in [
            (Some(0.1), Some(8.0), true),
            (Some(-0.48), Some(-4.5), false),
            (Some(0.003), Some(0.4), false),
            (Some(1.25), Some(366.0), false),
            (Some(0.49), Some(20.0), true),
            (None, None, false),
        ] {
            let mut r = res(5.0, 10.0, zeta, bw);
            unresolve_impossible(&mut r);
            assert_eq!(r.zeta.is_some(), resolved, "{zeta:?} {bw:?}");
            if !resolved && zeta.is_some() {
                assert_eq!(r.damping_method, DampingMethod::Unresolved);
                assert!(r.bandwidth_bins.is_none());
            }
        }
    }

    #[test]
    fn phase_ticks_are_multiples_of_a_right_angle_or_half() {
        assert_eq!(
            phase_ticks(-200.0, 10.0),
            vec![-180.0, -135.0, -90.0, -45.0, 0.0]
        );
        assert_eq!(
            phase_ticks(-400.0, 100.0),
            vec![-360.0, -270.0, -180.0, -90.0, 0.0, 90.0]
        );
    }
}
