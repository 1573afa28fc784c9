//! Coverage of the 95 % intervals of `fit_campaign`, with the optimiser's basin taken out:
//! on the sweep's campaigns (datasets crate, CSV read back, truth drawn per seed by the
//! generator and `rig_of_seed`), LM is started AT THE TRUTH (no data-driven start, no
//! Nelder–Mead; with the noise re-estimation pass). At the optimum found, both covariances
//! are computed from the same Jacobian and residuals: the iid `σ² (JᵀJ)⁻¹` and the HAC
//! sandwich (what `fit_campaign` reports; its intervals are checked to agree).
//!
//! `cargo run -p flexarm-identify --example coverage -- --seeds 20 [--first 1]
//!  [--method direct] [--jsonl FILE]` fits and prints per seed; `--summary FILE` prints the table of the
//! per-seed records appended to FILE (several chunks of seeds may be run one after another).
//!
//! Per parameter: coverage of the iid and HAC intervals, their median width (relative to
//! the truth; the delay in samples), and the HAC z-scores `(ĝ − g)/sd` in the coordinate
//! the interval is built in (log for positive parameters): their median (bias), 90th
//! percentile of |z| (1.64 when the standard error is right) and maximum.

#[path = "cli_args/mod.rs"]
mod cli_args;
#[path = "../tests/oe_common/mod.rs"]
mod common;

use flexarm_identify::fit::{default_free, fit_campaign, FitSettings};
use flexarm_identify::lm::LeastSquaresProblem;
use flexarm_identify::problem::{Method, OeProblem};
use flexarm_identify::stats::{parameter_uncertainty, CovarianceConfig, ResidualBlock};
use flexarm_simulate::Rig;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::Write;

/// One parameter of one seed.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct Row {
    name: String,
    truth: f64,
    value: f64,
    /// Interval in the transformed coordinate: log or linear.
    is_log: bool,
    sd_iid: f64,
    sd_hac: f64,
    /// `fit_campaign`'s own interval.
    fit_interval: Option<(f64, f64)>,
    /// HAC standard deviation from central-difference Jacobians with larger steps
    /// ([`STEPS`]; the fit's own Jacobian is forward, 1e-5).
    #[serde(default)]
    sd_hac_steps: Vec<f64>,
    /// HAC standard deviation with the fit's Jacobian and the fixed Bartlett bandwidths
    /// [`FIXED_BW`] (samples) instead of the plug-in.
    #[serde(default)]
    sd_hac_fixed: Vec<f64>,
}

/// Fixed Bartlett bandwidths of the bandwidth-sensitivity check.
const FIXED_BW: [f64; 4] = [10.0, 30.0, 100.0, 300.0];

/// Central-difference steps in the optimiser coordinates (relative for log parameters,
/// times `max(|x|, 1e-3)` for linear ones) of the step-sensitivity check.
const STEPS: [f64; 2] = [1e-3, 1e-2];

/// One seed.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct Record {
    seed: u64,
    status: String,
    cost_truth: f64,
    cost_fit: f64,
    n: usize,
    tq: f64,
    bandwidths: Vec<f64>,
    /// Lag-1 autocorrelation of each block's residual.
    rho1: Vec<(String, f64)>,
    /// Per block: `½Σr²` at the truth minus at the fit (same weights), and the excess
    /// kurtosis of the fit's residual.
    #[serde(default)]
    block_dcost: Vec<f64>,
    #[serde(default)]
    block_kurtosis: Vec<f64>,
    elapsed_s: f64,
    rows: Vec<Row>,
}

fn lag1(e: &[f64]) -> f64 {
    let m = e.iter().sum::<f64>() / e.len() as f64;
    let c0: f64 = e.iter().map(|v| (v - m).powi(2)).sum();
    let c1: f64 = e.windows(2).map(|w| (w[0] - m) * (w[1] - m)).sum();
    if c0 > 0.0 {
        c1 / c0
    } else {
        0.0
    }
}

fn kurtosis(e: &[f64]) -> f64 {
    let n = e.len() as f64;
    let m = e.iter().sum::<f64>() / n;
    let v = e.iter().map(|x| (x - m).powi(2)).sum::<f64>() / n;
    let m4 = e.iter().map(|x| (x - m).powi(4)).sum::<f64>() / n;
    if v > 0.0 {
        m4 / (v * v) - 3.0
    } else {
        0.0
    }
}

/// Central-difference Jacobian of the problem at `x` with step `h` (see [`STEPS`]).
fn central_jacobian(prob: &OeProblem<'_>, x: &[f64], h: f64) -> Vec<Vec<f64>> {
    let tr = prob.transforms();
    let mut cols = Vec::new();
    let mut xp = x.to_vec();
    for j in 0..x.len() {
        let hj = match tr[j] {
            flexarm_identify::problem::Transform::Linear => h * x[j].abs().max(1e-3),
            _ => h,
        };
        xp[j] = x[j] + hj;
        let rp = prob.residuals(&xp);
        xp[j] = x[j] - hj;
        let rm = prob.residuals(&xp);
        xp[j] = x[j];
        cols.push(
            rp.iter()
                .zip(&rm)
                .map(|(a, b)| (a - b) / (2.0 * hj))
                .collect::<Vec<f64>>(),
        );
    }
    (0..cols[0].len())
        .map(|i| cols.iter().map(|c| c[i]).collect())
        .collect()
}

fn run_seed(seed: u64, effects: &str, method: Method) -> Result<Record, String> {
    let rig = Rig::paper();
    let (data, truth) = common::campaign(&common::rig_of_seed(seed), effects, seed);
    let nominal = common::nominal(&rig, effects);
    let p = common::truth_params(&nominal, &truth);
    let start = nominal.with_params(&p).map_err(|e| e.to_string())?;
    let settings = FitSettings {
        method,
        initial_estimates: false,
        nelder_mead_iters: 0,
        // This example measures the fit's own HAC covariance, not the hull with the direct
        // replay's (`FitSettings::direct_intervals`), nor the breakaway levels' range
        // (`FitSettings::breakaway_search`).
        direct_intervals: false,
        breakaway_search: false,
        ..Default::default()
    };
    let fit = fit_campaign(&start, &data, &settings).map_err(|e| e.to_string())?;
    // The optimum again, with the final noise weights: residuals, Jacobian, both covariances.
    let free = default_free(&p);
    let mut prob = OeProblem::new(&start, &fit.params, &free, &data.runs, method)
        .map_err(|e| e.to_string())?;
    let sig: Vec<f64> = fit.blocks.iter().map(|b| b.sigma).collect();
    prob.set_sigmas(&sig).map_err(|e| e.to_string())?;
    let x = prob.to_x(&fit.params).map_err(|e| e.to_string())?;
    let r = prob.residuals(&x);
    let jac = prob.jacobian(&x, &r);
    let cost_fit = 0.5 * r.iter().map(|v| v * v).sum::<f64>();
    let xt = prob.to_x(&p).map_err(|e| e.to_string())?;
    let rt = prob.residuals(&xt);
    let cost_truth = 0.5 * rt.iter().map(|v| v * v).sum::<f64>();
    let blocks: Vec<ResidualBlock> = prob
        .blocks()
        .iter()
        .map(|b| ResidualBlock {
            len: prob.runs()[b.run].len() - b.skip,
            group: b.run,
        })
        .collect();
    let mut rho1 = Vec::new();
    let (mut block_dcost, mut block_kurtosis) = (Vec::new(), Vec::new());
    let mut at = 0;
    for (b, rb) in prob.blocks().iter().zip(&blocks) {
        let seg = &r[at..at + rb.len];
        rho1.push((
            format!("{}:{}", prob.runs()[b.run].run_id, b.signal.as_str()),
            lag1(seg),
        ));
        let half = |v: &[f64]| 0.5 * v.iter().map(|x| x * x).sum::<f64>();
        block_dcost.push(half(&rt[at..at + rb.len]) - half(seg));
        block_kurtosis.push(kurtosis(seg));
        at += rb.len;
    }
    let hac_steps: Vec<_> = STEPS
        .iter()
        .map(|&h| {
            let jh = central_jacobian(&prob, &x, h);
            parameter_uncertainty(&x, &jh, &r, &CovarianceConfig::hac(blocks.clone()))
        })
        .collect::<Result<_, _>>()
        .map_err(|e| e.to_string())?;
    let ui = parameter_uncertainty(&x, &jac, &r, &CovarianceConfig::default())
        .map_err(|e| e.to_string())?;
    let hac_fixed: Vec<_> = FIXED_BW
        .iter()
        .map(|&s| {
            let cfg = CovarianceConfig {
                kind: flexarm_identify::stats::CovarianceKind::Hac {
                    bandwidth: flexarm_identify::stats::Bandwidth::Fixed(s),
                },
                ..CovarianceConfig::hac(blocks.clone())
            };
            parameter_uncertainty(&x, &jac, &r, &cfg)
        })
        .collect::<Result<_, _>>()
        .map_err(|e| e.to_string())?;
    let uh = parameter_uncertainty(&x, &jac, &r, &CovarianceConfig::hac(blocks))
        .map_err(|e| e.to_string())?;
    let tq = flexarm_identify::dist::student_t_quantile(0.975, uh.dof.max(1) as f64);
    let names = prob.free_names();
    let drows = prob.delta_rows(&x);
    let mut rows = Vec::new();
    for (j, name) in names.iter().enumerate() {
        let (is_log, g) = &drows[j];
        let sd = |cov: &Vec<Vec<f64>>| {
            let mut v = 0.0;
            for a in 0..g.len() {
                for b in 0..g.len() {
                    v += g[a] * cov[a][b] * g[b];
                }
            }
            v.max(0.0).sqrt()
        };
        let used: Vec<usize> = (0..g.len()).filter(|&i| g[i] != 0.0).collect();
        let ident = used.iter().all(|&i| uh.identifiable[i]);
        rows.push(Row {
            name: name.clone(),
            truth: truth.params[name],
            value: fit.params.get(name).unwrap_or(f64::NAN),
            is_log: *is_log,
            sd_iid: if ident { sd(&ui.covariance) } else { f64::NAN },
            sd_hac: if ident { sd(&uh.covariance) } else { f64::NAN },
            sd_hac_steps: hac_steps.iter().map(|u| sd(&u.covariance)).collect(),
            sd_hac_fixed: hac_fixed.iter().map(|u| sd(&u.covariance)).collect(),
            fit_interval: fit
                .estimates
                .iter()
                .find(|e| &e.name == name)
                .and_then(|e| e.interval_95),
        });
    }
    Ok(Record {
        seed,
        status: format!("{:?}", fit.status),
        cost_truth,
        cost_fit,
        n: r.len(),
        tq,
        bandwidths: uh.bandwidths.clone(),
        rho1,
        block_dcost,
        block_kurtosis,
        elapsed_s: fit.elapsed_s,
        rows,
    })
}

/// `(lo, hi)` of a row's interval with standard deviation `sd` in its coordinate.
fn interval(row: &Row, sd: f64, tq: f64) -> (f64, f64) {
    if row.is_log {
        (row.value * (-tq * sd).exp(), row.value * (tq * sd).exp())
    } else {
        (row.value - tq * sd, row.value + tq * sd)
    }
}

fn coord(row: &Row, v: f64) -> f64 {
    if row.is_log {
        v.ln()
    } else {
        v
    }
}

fn width(row: &Row, lo: f64, hi: f64, ts: f64) -> f64 {
    if row.name == "actuation_delay_s" {
        (hi - lo) / ts
    } else {
        (hi - lo) / row.truth.abs()
    }
}

fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let m = v.len() / 2;
    if v.len() % 2 == 1 {
        v[m]
    } else {
        0.5 * (v[m - 1] + v[m])
    }
}

#[derive(Default)]
struct Acc {
    n: usize,
    cov_iid: usize,
    cov_hac: usize,
    w_iid: Vec<f64>,
    w_hac: Vec<f64>,
    z: Vec<f64>,
    cov_steps: [usize; 2],
    w_steps: [Vec<f64>; 2],
    cov_fixed: [usize; 4],
    w_fixed: [Vec<f64>; 4],
}

fn summary(records: &[Record], ts: f64) {
    let mut per: BTreeMap<String, Acc> = BTreeMap::new();
    let mut bw: Vec<f64> = Vec::new();
    for rec in records {
        bw.extend(&rec.bandwidths);
        for row in &rec.rows {
            let a = per.entry(row.name.clone()).or_default();
            if !(row.sd_hac.is_finite() && row.sd_iid.is_finite()) {
                a.n += 1;
                continue;
            }
            a.n += 1;
            let (li, hi) = interval(row, row.sd_iid, rec.tq);
            let (lh, hh) = interval(row, row.sd_hac, rec.tq);
            a.cov_iid += (li <= row.truth && row.truth <= hi) as usize;
            a.cov_hac += (lh <= row.truth && row.truth <= hh) as usize;
            a.w_iid.push(width(row, li, hi, ts));
            a.w_hac.push(width(row, lh, hh, ts));
            a.z.push((coord(row, row.value) - coord(row, row.truth)) / row.sd_hac);
            for (i, sd) in row.sd_hac_steps.iter().enumerate().take(2) {
                let (lo, hi) = interval(row, *sd, rec.tq);
                a.cov_steps[i] += (lo <= row.truth && row.truth <= hi) as usize;
                a.w_steps[i].push(width(row, lo, hi, ts));
            }
            for (i, sd) in row.sd_hac_fixed.iter().enumerate().take(4) {
                let (lo, hi) = interval(row, *sd, rec.tq);
                a.cov_fixed[i] += (lo <= row.truth && row.truth <= hi) as usize;
                a.w_fixed[i].push(width(row, lo, hi, ts));
            }
        }
    }
    let conv = records.iter().filter(|r| r.status == "Converged").count();
    let worse = records
        .iter()
        .filter(|r| r.cost_fit > r.cost_truth + 1e-6 * r.cost_truth)
        .count();
    println!(
        "\n{} seeds ({conv} Converged; {worse} ended above the cost at the truth); HAC bandwidths: median {:.1}, range {:.1}–{:.1} samples",
        records.len(),
        median(&mut bw.clone()),
        bw.iter().cloned().fold(f64::INFINITY, f64::min),
        bw.iter().cloned().fold(0.0, f64::max)
    );
    println!(
        "{:<26} {:>9} {:>9} {:>12} {:>12} {:>8} {:>8} {:>9} | HAC, central Jacobian, step 1e-3 / 1e-2",
        "parameter", "cov_iid", "cov_hac", "width_iid", "width_hac", "median_z", "q90|z|", "max|z|"
    );
    // The likelihood-ratio check of the replay at the truth: 2(C_truth − C_fit) ~ χ²_k when
    // the model with the true parameters describes the data up to white noise.
    let k = records.first().map_or(0, |r| r.rows.len());
    let crit = flexarm_identify::dist::chi2_quantile(0.95, k.max(1) as f64);
    for (label, keep) in [
        ("2(C_truth − C_fit) ≤ χ²_k(0.95)", true),
        ("2(C_truth − C_fit) > χ²_k(0.95)", false),
    ] {
        let sel: Vec<&Record> = records
            .iter()
            .filter(|r| (2.0 * (r.cost_truth - r.cost_fit) <= crit) == keep)
            .collect();
        let (mut inside, mut tot) = (0, 0);
        for rec in &sel {
            for row in &rec.rows {
                if row.sd_hac.is_finite() {
                    let (lo, hi) = interval(row, row.sd_hac, rec.tq);
                    inside += (lo <= row.truth && row.truth <= hi) as usize;
                    tot += 1;
                }
            }
        }
        println!(
            "{label} (= {crit:.1}): {} seeds, HAC coverage over all parameters {inside}/{tot}",
            sel.len()
        );
    }
    let mut fixed_lines = Vec::new();
    for (name, mut a) in per {
        let delay = name == "actuation_delay_s";
        let scale = if delay { 1.0 } else { 100.0 };
        fixed_lines.push(format!(
            "{name:<26} {}",
            (0..4)
                .map(|i| format!(
                    "{:>3}/{:<3} {:>9.4}",
                    a.cov_fixed[i],
                    a.n,
                    scale * median(&mut a.w_fixed[i])
                ))
                .collect::<Vec<_>>()
                .join("   ")
        ));
        let delay = name == "actuation_delay_s";
        let (unit, scale) = if delay { ("smp", 1.0) } else { ("%", 100.0) };
        // Robust figures: the median z (bias) and the 90th percentile of |z| (the factor
        // 90 % coverage would need is q90/1.96); the maximum shows collapsed standard errors.
        let m = median(&mut a.z.clone());
        let mut absz: Vec<f64> = a.z.iter().map(|v| v.abs()).collect();
        absz.sort_by(f64::total_cmp);
        let q90 = absz
            .get(((0.9 * absz.len() as f64).ceil() as usize).saturating_sub(1))
            .copied()
            .unwrap_or(f64::NAN);
        let mx = absz.last().copied().unwrap_or(f64::NAN);
        println!(
            "{name:<26} {:>4}/{:<4} {:>4}/{:<4} {:>9.4}{unit:<3} {:>9.4}{unit:<3} {m:>+8.2} {q90:>8.2} {mx:>9.2} | {:>3} {:>9.4}{unit:<3} {:>3} {:>9.4}{unit}",
            a.cov_iid,
            a.n,
            a.cov_hac,
            a.n,
            scale * median(&mut a.w_iid),
            scale * median(&mut a.w_hac),
            a.cov_steps[0],
            scale * median(&mut a.w_steps[0]),
            a.cov_steps[1],
            scale * median(&mut a.w_steps[1]),
        );
    }
    println!("\nHAC with fixed Bartlett bandwidths {FIXED_BW:?} samples (coverage, median width):");
    for l in fixed_lines {
        println!("{l}");
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let get = |k: &str| cli_args::flag(&args, k);
    let effects = get("--effects").unwrap_or_else(|| common::EFFECTS.to_string());
    let ts = common::nominal(&Rig::paper(), &effects).sample_period_s;
    if let Some(path) = get("--summary") {
        let text = match std::fs::read_to_string(&path) {
            Ok(t) => t,
            Err(e) => {
                eprintln!("cannot read {path}: {e}");
                std::process::exit(2);
            }
        };
        let mut recs: Vec<Record> = text
            .lines()
            .filter(|l| !l.trim().is_empty())
            .filter_map(|l| serde_json::from_str(l).ok())
            .collect();
        recs.sort_by_key(|r| r.seed);
        recs.dedup_by_key(|r| r.seed);
        summary(&recs, ts);
        return;
    }
    let method = match get("--method").as_deref() {
        Some("direct") => Method::Direct,
        _ => Method::ClosedLoop,
    };
    let seeds: u64 = get("--seeds").and_then(|s| s.parse().ok()).unwrap_or(20);
    let first: u64 = get("--first").and_then(|s| s.parse().ok()).unwrap_or(1);
    let mut out = get("--jsonl").map(|p| {
        std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&p)
            .unwrap_or_else(|e| {
                eprintln!("cannot open {p}: {e}");
                std::process::exit(2);
            })
    });
    let mut records = Vec::new();
    for seed in first..first + seeds {
        let rec = match run_seed(seed, &effects, method) {
            Ok(r) => r,
            Err(e) => {
                println!("seed {seed}: error {e}");
                continue;
            }
        };
        print!(
            "seed {seed}: {} {:.0}s cost truth {:.1} fit {:.1} (n/2 {}) |",
            rec.status,
            rec.elapsed_s,
            rec.cost_truth,
            rec.cost_fit,
            rec.n / 2
        );
        let mut max_fit_diff = 0.0f64;
        for row in &rec.rows {
            let z = (coord(row, row.value) - coord(row, row.truth)) / row.sd_hac;
            let zi = (coord(row, row.value) - coord(row, row.truth)) / row.sd_iid;
            print!(" {}: z_hac {z:+.2} z_iid {zi:+.1};", row.name);
            if let Some((a, b)) = row.fit_interval {
                let (lo, hi) = interval(row, row.sd_hac, rec.tq);
                max_fit_diff = max_fit_diff.max(((b - a) / (hi - lo) - 1.0).abs());
            }
        }
        println!(
            "\n    block cost at truth − at fit {:?}; excess kurtosis {:?}",
            rec.block_dcost
                .iter()
                .map(|v| (v * 10.0).round() / 10.0)
                .collect::<Vec<_>>(),
            rec.block_kurtosis
                .iter()
                .map(|v| (v * 100.0).round() / 100.0)
                .collect::<Vec<_>>()
        );
        println!(
            "    bandwidths {:?}; lag-1 autocorrelation {:?}; fit_campaign vs recomputed HAC width: max rel diff {max_fit_diff:.2e}",
            rec.bandwidths
                .iter()
                .map(|b| (b * 10.0).round() / 10.0)
                .collect::<Vec<_>>(),
            rec.rho1
                .iter()
                .map(|(n, v)| format!("{n}={v:.2}"))
                .collect::<Vec<_>>()
        );
        if let Some(f) = out.as_mut() {
            if let Ok(line) = serde_json::to_string(&rec) {
                let _ = writeln!(f, "{line}");
            }
        }
        records.push(rec);
    }
    summary(&records, ts);
}
