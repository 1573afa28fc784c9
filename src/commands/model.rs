//! `flexarm model`: the assumed-mode model of a rig (cli.md), and with `--fe N` the
//! finite-element reference link beside the paper's formulation and the consistent one
//! (issue 30 item 4; `docs/fe.md`).

use super::{print_json, RigArgs};
use crate::svg;
use anyhow::{bail, Context, Result};
use flexarm_simulate::fe::{response::step_response, stability::locked_discrete, FeLink};
use flexarm_simulate::linalg::to_rows;
use flexarm_simulate::{stability, ArmModel, Configuration, Rig};
use serde_json::json;
use std::path::{Path, PathBuf};

/// Largest `--fe`: the FE is solved densely (n = 2N + 1); N = 40 is already converged to
/// 1e-6 in the first three modes.
pub const MAX_FE_ELEMENTS: usize = 400;
/// How many FE frequencies are listed (cli.md asks for at least four).
const LISTED_HZ: usize = 6;
/// Largest K_f searched for the critical gain.
const KF_MAX: f64 = 10.0;
/// Bisection tolerance of the critical gain.
const KF_TOL: f64 = 1e-5;
/// Points of the step-response figure.
const FIGURE_POINTS: usize = 2001;

/// Arguments of `flexarm model`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Rig and modal data.
    #[command(flatten)]
    pub rig: RigArgs,
    /// Sample period of the discrete model in s (default: the rig's).
    #[arg(long)]
    pub sample_period_s: Option<f64>,
    /// Also build the finite-element link of N Hermite elements (N ≥ 2) and compare the
    /// paper's formulation and the consistent one (hub on the root slope) against it.
    #[arg(long, value_name = "N")]
    pub fe: Option<usize>,
    /// Tachometer gain K_v of Eq. 9 for the critical K_f of each model (with `--fe`).
    #[arg(long, default_value_t = 0.05, requires = "fe")]
    pub kv: f64,
    /// Numbers of lowest locked FE modes whose discrete model gives the FE's critical K_f.
    #[arg(long, value_delimiter = ',', default_value = "2,3", requires = "fe")]
    pub fe_locked_modes: Vec<usize>,
    /// Writes an SVG of the locked tip-force response to a 1 N·m torque step of the FE, the
    /// paper's and the consistent model (with `--fe`).
    #[arg(long, value_name = "PATH", requires = "fe")]
    pub figure: Option<PathBuf>,
    /// Length of the figure's step response in s.
    #[arg(long, default_value_t = 0.1, requires = "figure")]
    pub step_duration_s: f64,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// Runs the command.
pub fn run(args: Args) -> Result<()> {
    if let Some(n) = args.fe {
        check_fe_args(&args, n)?;
    }
    let (rig, model) = args.rig.load()?;
    let fe_report = match args.fe {
        Some(n) => Some(FeReport::build(&rig, &model, n, &args)?),
        None => None,
    };
    let ts = args.sample_period_s.unwrap_or(rig.sample_period_s);
    let md = &model.modal;
    let (fm, fk) = model.free_matrices();
    let free_hz = ArmModel::natural_hz(&fm, &fk)?;
    let locked = match model.sensor {
        Some(_) => {
            let (m, k) = model.locked_matrices()?;
            let hz = ArmModel::natural_hz(&m, &k)?;
            Some((m, k, hz))
        }
        None => None,
    };
    let config = if locked.is_some() {
        Configuration::Locked
    } else {
        Configuration::Free
    };
    let d = model
        .discretize(config, ts)
        .context("discretising the model")?;
    let nx = d.n_x();
    let phi: Vec<Vec<f64>> = (0..nx)
        .map(|i| d.phi[i * nx..(i + 1) * nx].to_vec())
        .collect();
    if let (Some(fr), Some(path)) = (&fe_report, &args.figure) {
        let fig = fr.figure(&rig, args.step_duration_s)?;
        write_text_atomic(path, &fig.to_svg())?;
    }
    if args.json {
        let locked_json = match &locked {
            Some((m, k, hz)) => json!({"m": to_rows(m), "k": to_rows(k), "natural_hz": hz}),
            None => serde_json::Value::Null,
        };
        let mut v = json!({
            "rig": rig.name,
            "n_modes": model.n_modes(),
            "modal": {"omega_sq": md.omega_sq, "y_tip": md.y_tip, "a": md.a, "e": md.e, "c": md.c,
                      "modal_hz": md.modal_hz()},
            "locked": locked_json,
            "free": {"m": to_rows(&fm), "k": to_rows(&fk), "natural_hz": free_hz},
            "discrete": {"sample_period_s": ts, "model": if locked.is_some() {"locked"} else {"free"},
                         "phi": phi, "gamma": d.gamma, "h": d.continuous.h_force},
        });
        if let Some(fr) = &fe_report {
            fr.add_json(&mut v, args.figure.as_deref());
        }
        return print_json(&v);
    }
    println!("rig {} — {} mode(s)", rig.name, model.n_modes());
    for i in 0..model.n_modes() {
        println!(
            "  mode {}: omega^2 = {:.5e} rad^2/s^2 ({:.3} Hz), y(l) = {:.5}, E = {:.5e}",
            i + 1,
            md.omega_sq[i],
            md.modal_hz()[i],
            md.y_tip[i],
            md.e[i]
        );
    }
    println!("  a = {:.5e} kg m^2", md.a);
    if let Some((_, _, hz)) = &locked {
        println!("locked-contact natural frequencies (Hz): {hz:.2?}");
    }
    println!("free-motion natural frequencies (Hz): {free_hz:.2?}");
    println!(
        "Eq. 8 at T = {ts} s ({} model):",
        if locked.is_some() { "locked" } else { "free" }
    );
    for (i, row) in phi.iter().enumerate() {
        let r: Vec<String> = row.iter().map(|v| format!("{v:11.4e}")).collect();
        println!(
            "  Phi[{i}] = {}   Gamma[{i}] = {:10.4e}",
            r.join(" "),
            d.gamma[i]
        );
    }
    if let Some(fr) = &fe_report {
        print!("{}", fr.text(args.figure.as_deref()));
    }
    Ok(())
}

fn check_fe_args(args: &Args, n: usize) -> Result<()> {
    if n < 2 {
        bail!("--fe {n}: the finite-element link needs at least 2 elements (40 converges the first three modes to 1e-6)");
    }
    if n > MAX_FE_ELEMENTS {
        bail!("--fe {n}: at most {MAX_FE_ELEMENTS} elements (the FE is solved densely; 40 already converges the first three modes to 1e-6)");
    }
    if !(args.kv.is_finite() && args.kv >= 0.0) {
        bail!("--kv {}: must be finite and >= 0", args.kv);
    }
    if let Some(&k) = args
        .fe_locked_modes
        .iter()
        .find(|&&k| k == 0 || k > 2 * n + 1)
    {
        bail!(
            "--fe-locked-modes {k}: must be between 1 and the FE's 2N + 1 = {} coordinates",
            2 * n + 1
        );
    }
    if !(args.step_duration_s.is_finite() && args.step_duration_s > 0.0) {
        bail!("--step-duration-s {}: must be > 0", args.step_duration_s);
    }
    Ok(())
}

/// One model's frequencies and critical gain.
struct Formulation {
    name: &'static str,
    label: &'static str,
    model: Option<ArmModel>,
    free_hz: Vec<f64>,
    locked_hz: Option<Vec<f64>>,
    critical_kf: Option<Option<f64>>,
}

/// The FE link and the two modal formulations compared against it.
struct FeReport {
    fe: FeLink,
    sensor: Option<(f64, f64)>,
    free_hz: Vec<f64>,
    locked_hz: Option<Vec<f64>>,
    kv: f64,
    sample_period_s: f64,
    /// (number of lowest locked modes, critical K_f).
    fe_critical_kf: Vec<(usize, Option<f64>)>,
    formulations: Vec<Formulation>,
}

fn listed(hz: &[f64]) -> Vec<f64> {
    hz[..hz.len().min(LISTED_HZ)].to_vec()
}

fn error_pct(model: &[f64], fe: &[f64]) -> Vec<f64> {
    model
        .iter()
        .zip(fe)
        .map(|(m, f)| 100.0 * (m - f) / f)
        .collect()
}

impl FeReport {
    fn build(rig: &Rig, model: &ArmModel, n: usize, args: &Args) -> Result<FeReport> {
        if rig.beam.is_none() {
            bail!(
                "--fe {n}: rig `{}` has no [beam] (length, width, thickness, mass, Young's modulus), so there is no link to mesh",
                rig.name
            );
        }
        let fe = FeLink::new(rig, n).with_context(|| format!("--fe {n}"))?;
        let s = &fe.structure;
        let free_hz = s.free_hz().context("FE free-motion modes")?;
        let sensor = rig
            .sensor
            .as_ref()
            .map(|x| (x.mass_kg, x.stiffness_n_per_m));
        let ts = args.sample_period_s.unwrap_or(rig.sample_period_s);
        let (locked_hz, fe_critical_kf) = match sensor {
            Some((ms, ks)) => {
                let hz = s.locked_hz(ms, ks).context("FE locked modes")?;
                let mut kfs = Vec::new();
                for &k in &args.fe_locked_modes {
                    let d = locked_discrete(s, ms, ks, k, ts)
                        .with_context(|| format!("FE locked model with {k} modes"))?;
                    kfs.push((k, stability::critical_kf(&d, args.kv, KF_MAX, KF_TOL)));
                }
                (Some(hz), kfs)
            }
            None => (None, Vec::new()),
        };
        let mut formulations = Vec::new();
        for (name, label, coupled) in [
            ("paper", "paper (Appendix A)", false),
            ("consistent", "consistent (hub on root slope)", true),
        ] {
            let mut m = model.clone();
            m.effects.hub_root_coupling = coupled;
            let (fm, fk) = m.free_matrices();
            let free = ArmModel::natural_hz(&fm, &fk)?;
            let (locked, kf) = if m.sensor.is_some() {
                let (lm, lk) = m.locked_matrices()?;
                let d = m
                    .discretize(Configuration::Locked, ts)
                    .with_context(|| format!("discretising the {name} formulation"))?;
                (
                    Some(ArmModel::natural_hz(&lm, &lk)?),
                    Some(stability::critical_kf(&d, args.kv, KF_MAX, KF_TOL)),
                )
            } else {
                (None, None)
            };
            formulations.push(Formulation {
                name,
                label,
                model: Some(m),
                free_hz: free,
                locked_hz: locked,
                critical_kf: kf,
            });
        }
        Ok(FeReport {
            fe,
            sensor,
            free_hz,
            locked_hz,
            kv: args.kv,
            sample_period_s: ts,
            fe_critical_kf,
            formulations,
        })
    }

    fn add_json(&self, v: &mut serde_json::Value, figure: Option<&Path>) {
        let kf_json = |k: Option<f64>| match k {
            Some(x) => json!(x),
            None => serde_json::Value::Null,
        };
        v["fe"] = json!({
            "elements": self.fe.elements,
            "free_hz": listed(&self.free_hz),
            "locked_hz": self.locked_hz.as_deref().map(listed),
        });
        let mut forms = serde_json::Map::new();
        for f in &self.formulations {
            forms.insert(
                f.name.into(),
                json!({
                    "free_hz": f.free_hz,
                    "free_error_pct": error_pct(&f.free_hz, &self.free_hz),
                    "locked_hz": f.locked_hz,
                    "locked_error_pct": match (&f.locked_hz, &self.locked_hz) {
                        (Some(m), Some(fe)) => json!(error_pct(m, fe)),
                        _ => serde_json::Value::Null,
                    },
                }),
            );
        }
        v["formulations"] = serde_json::Value::Object(forms);
        if self.sensor.is_some() {
            let mut kf = serde_json::Map::new();
            kf.insert("kv".into(), json!(self.kv));
            kf.insert("sample_period_s".into(), json!(self.sample_period_s));
            for (k, x) in &self.fe_critical_kf {
                kf.insert(format!("fe_{k}_modes"), kf_json(*x));
            }
            for f in &self.formulations {
                kf.insert(f.name.into(), kf_json(f.critical_kf.flatten()));
            }
            v["critical_kf"] = serde_json::Value::Object(kf);
        }
        if let Some(p) = figure {
            v["figure"] = json!(p.display().to_string());
        }
    }

    fn text(&self, figure: Option<&Path>) -> String {
        use std::fmt::Write as _;
        let mut s = String::new();
        let hz = |v: &[f64]| {
            v.iter()
                .map(|x| format!("{x:.2}"))
                .collect::<Vec<_>>()
                .join(", ")
        };
        let with_err = |m: &[f64], fe: &[f64]| {
            m.iter()
                .zip(error_pct(m, fe))
                .map(|(x, e)| format!("{x:.2} ({e:+.2} %)"))
                .collect::<Vec<_>>()
                .join(", ")
        };
        let _ = writeln!(
            s,
            "\nfinite-element link: {} Hermite-cubic Euler-Bernoulli elements, beam clamped to the hub",
            self.fe.elements
        );
        let _ = writeln!(
            s,
            "  FE free-motion (Hz): {} ...",
            hz(&listed(&self.free_hz))
        );
        if let Some(l) = &self.locked_hz {
            let _ = writeln!(s, "  FE locked contact (Hz): {} ...", hz(&listed(l)));
        }
        let _ = writeln!(s, "modal formulations, error against the FE:");
        for f in &self.formulations {
            let _ = writeln!(
                s,
                "  {:<31} free (Hz): {}",
                f.label,
                with_err(&f.free_hz, &self.free_hz)
            );
            if let (Some(m), Some(fe)) = (&f.locked_hz, &self.locked_hz) {
                let _ = writeln!(s, "  {:<31} locked (Hz): {}", "", with_err(m, fe));
            }
        }
        if self.sensor.is_some() {
            let kf = |x: Option<f64>| match x {
                Some(v) => format!("{v:.4}"),
                None => format!("stable up to {KF_MAX}"),
            };
            let _ = writeln!(
                s,
                "critical K_f under Eq. 9 (K_v = {}, T = {} s, no damping, locked contact):",
                self.kv, self.sample_period_s
            );
            for (k, x) in &self.fe_critical_kf {
                let _ = writeln!(
                    s,
                    "  {:<31} {}",
                    format!("FE, {k} lowest locked modes"),
                    kf(*x)
                );
            }
            for f in &self.formulations {
                let _ = writeln!(s, "  {:<31} {}", f.label, kf(f.critical_kf.flatten()));
            }
        }
        if let Some(p) = figure {
            let _ = writeln!(s, "figure: {}", p.display());
        }
        s
    }

    /// The locked tip-force response to a 1 N·m torque step of the FE and both formulations.
    fn figure(&self, rig: &Rig, duration_s: f64) -> Result<svg::Figure> {
        let Some((ms, ks)) = self.sensor else {
            bail!(
                "--figure: rig `{}` has no [sensor], so there is no locked contact force to plot",
                rig.name
            );
        };
        let times: Vec<f64> = (0..FIGURE_POINTS)
            .map(|i| duration_s * i as f64 / (FIGURE_POINTS - 1) as f64)
            .collect();
        // Modes too fast for the plotted samples contribute their static part only.
        let cut_hz = (FIGURE_POINTS - 1) as f64 / duration_s / 4.0;
        let s = &self.fe.structure;
        let (m, k) = s.locked_matrices(ms, ks);
        let out: Vec<f64> = s.tip_row.iter().map(|v| v * ks).collect();
        let fe = step_response(&m, &k, &s.hub_row, &out, &times, Some(cut_hz))?;
        let mut series = vec![(
            format!("FE, {} elements", self.fe.elements),
            fe,
            "#000000",
            None,
        )];
        for (f, color, dash) in self
            .formulations
            .iter()
            .zip([("#c33", Some("6 3")), ("#1f4e9c", None)])
            .map(|(f, (c, d))| (f, c, d))
        {
            let am = f.model.as_ref().expect("formulation has a model");
            let (m, k) = am.locked_matrices()?;
            let out: Vec<f64> = am.tip_row().iter().map(|v| v * ks).collect();
            let y = step_response(&m, &k, &am.hub_row(), &out, &times, None)?;
            series.push((f.label.to_string(), y, color, dash));
        }
        let range = crate::figures::padded_range(series.iter().map(|s| s.1.as_slice()), 0.05);
        let series: Vec<svg::Series> = series
            .into_iter()
            .map(|(label, y, color, dash)| {
                let line = svg::Series::line(
                    times.iter().copied().zip(y).collect(),
                    color,
                    if dash.is_some() { 1.6 } else { 1.3 },
                )
                .labelled(label);
                match dash {
                    Some(d) => line.dashed(d),
                    None => line,
                }
            })
            .collect();
        let mut panel = svg::Panel::new(svg::Axis::linear("contact force (N)", range), series);
        // The static force of the step, τ / l (moment balance about the free hub).
        panel.hlines.push((1.0 / s.length_m, "#888888".to_string()));
        Ok(svg::Figure {
            title: format!(
                "rig {}: locked tip force after a 1 N·m torque step (no damping)",
                rig.name
            ),
            subtitle: Some(format!(
                "sensor m_s = {ms} kg, k_s = {ks} N/m; grey dashed: static τ / l; modal superposition, exact in time (FE modes above {} Hz static)",
                svg::fmt_num(cut_hz)
            )),
            x: svg::Axis::linear("time (s)", (0.0, duration_s)),
            panels: vec![panel],
            markers: Vec::new(),
            width: 820.0,
            height: 420.0,
        })
    }
}

/// Writes `text` to `path` through a temporary file beside it and a rename, so that a reader
/// never sees a partial figure.
fn write_text_atomic(path: &Path, text: &str) -> Result<()> {
    if path.file_name().is_none() {
        anyhow::bail!("--figure {}: not a file path", path.display());
    }
    Ok(flexarm_ingest::write_bytes_atomic(path, text.as_bytes())?)
}
