//! `flexarm stability`: critical K_f of Eq. 9 on the discrete locked model (cli.md), the
//! replay critical gain of a fitted or effect-laden model (non-monotone aware), stability
//! maps (table + SVG heat map) and the comparison of observed against predicted classes of
//! the closed-loop runs of a campaign.

use super::{print_json, RigArgs};
use crate::heatmap::{HeatMap, RasterPanel};
use anyhow::{bail, Context, Result};
use flexarm_simulate::classify::Classification;
use flexarm_simulate::stability::{
    self, CriticalSearch, KfGrid, MapAxis, MapCell, MapSpec, Preload, ReplaySpec, Replayer,
};
use flexarm_simulate::{ArmModel, Configuration, Effects, Law, RunClass};
use serde_json::{json, Value};
use std::path::{Path, PathBuf};

/// Arguments of `flexarm stability`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Rig and modal data.
    #[command(flatten)]
    pub rig: RigArgs,
    /// Derivative gain K_v of Eq. 9 in N·m·s/rad.
    #[arg(long, default_value_t = 0.05)]
    pub kv: f64,
    /// Desired force f_d in N (does not move the linear poles; used by the replays).
    #[arg(long, default_value_t = 1.0)]
    pub fd: f64,
    /// Largest K_f searched (locked-linear poles).
    #[arg(long, default_value_t = 10.0)]
    pub kf_max: f64,
    /// Largest K_f of the replay scan (grid 0, step, 2 step, ..).
    #[arg(long, default_value_t = 1.0)]
    pub scan_kf_max: f64,
    /// Step of the replay scan; transitions are bisected to 1e-3.
    #[arg(long, default_value_t = 0.005)]
    pub scan_step: f64,
    /// K_f grid for a pole sweep table, `START:STOP:COUNT`.
    #[arg(long)]
    pub sweep_kf: Option<String>,
    /// K_v grid for a pole sweep table, `START:STOP:COUNT` (default: the single --kv).
    #[arg(long)]
    pub sweep_kv: Option<String>,
    /// Also replay the rig with these effects (`E1[:k=v],..`) in closed loop and report
    /// `critical_kf.replay` (cli.md's `fitted` test on the rig model).
    #[arg(long)]
    pub effects: Option<String>,
    /// Replay the "as measured" rig (the effects the paper reports).
    #[arg(long)]
    pub as_measured: bool,
    /// A fitted parameter file (`identify --params-out`): analyse the fitted model and
    /// report `critical_kf.fitted` from its closed-loop replay.
    #[arg(long, conflicts_with_all = ["effects", "as_measured"])]
    pub params: Option<PathBuf>,
    /// Also replay under the open-then-closed scheme (Fig. 11): this torque in N·m held until
    /// --switch-time-s, then Eq. 9 for 5 s. With --map: a second map with preload.
    #[arg(long)]
    pub preload_nm: Option<f64>,
    /// Switch time of the preload scheme in s.
    #[arg(long, default_value_t = 2.0)]
    pub switch_time_s: f64,
    /// Stability map of the replay model: two axes of `kf`, `kv`, `fd`, each
    /// `NAME=START:STOP:STEP`, e.g. `kf=0:0.1:0.0025,fd=0.1:3:0.1`.
    #[arg(long)]
    pub map: Option<String>,
    /// K_f of the map when K_f is not one of its axes.
    #[arg(long, default_value_t = 0.04)]
    pub kf: f64,
    /// Map table (`.csv` or `.parquet`); the heat map goes beside it as `.svg` unless --svg.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Heat map SVG of the map.
    #[arg(long)]
    pub svg: Option<PathBuf>,
    /// A campaign folder (or run file): for each closed-loop run, the class observed in the
    /// measured force against the class the replay model predicts for the same law.
    #[arg(long)]
    pub campaign: Option<PathBuf>,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

fn grid(spec: &str, flag: &str) -> Result<Vec<f64>> {
    let parts: Vec<&str> = spec.split(':').collect();
    if parts.len() != 3 {
        bail!("{flag} `{spec}`: want START:STOP:COUNT");
    }
    let a: f64 = parts[0]
        .parse()
        .with_context(|| format!("{flag} `{spec}`: START"))?;
    let b: f64 = parts[1]
        .parse()
        .with_context(|| format!("{flag} `{spec}`: STOP"))?;
    let n: usize = parts[2]
        .parse()
        .with_context(|| format!("{flag} `{spec}`: COUNT"))?;
    if n == 0 || !a.is_finite() || !b.is_finite() {
        bail!("{flag} `{spec}`: COUNT must be > 0 and bounds finite");
    }
    Ok((0..n)
        .map(|i| {
            if n == 1 {
                a
            } else {
                a + (b - a) * i as f64 / (n - 1) as f64
            }
        })
        .collect())
}

/// One map axis and its values.
pub type MapAxisValues = (MapAxis, Vec<f64>);

/// Parses `--map`: two comma-separated axes `NAME=START:STOP:STEP` (STOP included when the
/// steps reach it to 1e-9 of a step), at most 1000 values per axis.
pub fn parse_map(spec: &str) -> Result<(MapAxisValues, MapAxisValues)> {
    let items: Vec<&str> = spec
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .collect();
    if items.len() != 2 {
        bail!(
            "--map `{spec}`: want two axes `NAME=START:STOP:STEP,NAME=START:STOP:STEP` \
             (NAME one of kf, kv, fd), got {}",
            items.len()
        );
    }
    let mut axes = Vec::new();
    for item in items {
        let Some((name, range)) = item.split_once('=') else {
            bail!("--map `{spec}`: axis `{item}` has no `=` (want NAME=START:STOP:STEP)");
        };
        let axis = match name.trim() {
            "kf" => MapAxis::Kf,
            "kv" => MapAxis::Kv,
            "fd" => MapAxis::Fd,
            other => bail!("--map `{spec}`: unknown axis `{other}` (want kf, kv or fd)"),
        };
        let p: Vec<&str> = range.split(':').collect();
        if p.len() != 3 {
            bail!("--map `{spec}`: axis `{item}`: want START:STOP:STEP");
        }
        let num = |s: &str, what: &str| -> Result<f64> {
            let v: f64 = s.trim().parse().map_err(|_| {
                anyhow::anyhow!("--map `{spec}`: axis `{item}`: {what} `{s}` is not a number")
            })?;
            if !v.is_finite() {
                bail!("--map `{spec}`: axis `{item}`: {what} must be finite");
            }
            Ok(v)
        };
        let (a, b, st) = (num(p[0], "START")?, num(p[1], "STOP")?, num(p[2], "STEP")?);
        if st <= 0.0 || b < a {
            bail!("--map `{spec}`: axis `{item}`: need STEP > 0 and STOP >= START");
        }
        if a < 0.0 && axis != MapAxis::Fd {
            bail!("--map `{spec}`: axis `{item}`: gains must be >= 0");
        }
        let n = ((b - a) / st + 1e-9).floor() as usize + 1;
        if n > 1000 {
            bail!("--map `{spec}`: axis `{item}` has {n} values (at most 1000)");
        }
        // Rounded to 12 significant digits: 0.3, not 0.30000000000000004.
        let v: Vec<f64> = (0..n)
            .map(|i| {
                let v = a + i as f64 * st;
                if v == 0.0 {
                    0.0
                } else {
                    let scale = 10f64.powi(11 - v.abs().log10().floor() as i32);
                    (v * scale).round() / scale
                }
            })
            .collect();
        axes.push((axis, v));
    }
    if axes[0].0 == axes[1].0 {
        bail!("--map `{spec}`: the two axes must differ");
    }
    let y = axes.pop().expect("two");
    let x = axes.pop().expect("two");
    Ok((x, y))
}

fn class_index(c: RunClass) -> usize {
    match c {
        RunClass::Stable => 0,
        RunClass::LimitCycle => 1,
        RunClass::ContactLoss => 2,
        RunClass::Divergent => 3,
    }
}

fn axis_label(a: MapAxis) -> &'static str {
    match a {
        MapAxis::Kf => "K_f (N·m/N)",
        MapAxis::Kv => "K_v (N·m·s/rad)",
        MapAxis::Fd => "f_d (N)",
    }
}

fn search_json(s: &CriticalSearch) -> Value {
    let mut counts = serde_json::Map::new();
    for (_, c) in &s.scan {
        let e = counts.entry(c.as_str()).or_insert(json!(0));
        *e = json!(e.as_u64().unwrap_or(0) + 1);
    }
    json!({
        "critical_kf": s.critical_kf,
        "monotone": s.monotone,
        "unstable_intervals": s.unstable_intervals,
        "grid": s.grid,
        "scan_classes": counts,
        "evaluations": s.evaluations,
    })
}

/// Writes the map table: CSV or Parquet by extension, whole or not at all.
fn write_table(path: &Path, cells: &[MapCell]) -> Result<()> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    let bytes: Vec<u8> = match ext.as_deref() {
        Some("csv") => {
            let mut s = String::from(
                "kf,kv,fd,preload_nm,class,stable,p2p_n,threshold_n,mean_force_n,offset_n,\
                 amplitude_n,frequency_hz,contact_losses,out_of_contact_s,impacts\n",
            );
            let opt = |v: Option<f64>| v.map(|v| format!("{v}")).unwrap_or_default();
            for c in cells {
                let k = &c.classification;
                let o = k.oscillation.as_ref();
                s.push_str(&format!(
                    "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}\n",
                    c.kf,
                    c.kv,
                    c.fd,
                    opt(c.preload_nm),
                    k.class.as_str(),
                    k.stable(),
                    k.p2p_n,
                    k.threshold_n,
                    k.mean_force_n,
                    k.offset_n,
                    opt(o.map(|o| o.amplitude_n)),
                    opt(o.and_then(|o| o.frequency_hz)),
                    k.contact.losses,
                    k.contact.out_of_contact_s,
                    c.impacts
                ));
            }
            s.into_bytes()
        }
        Some("parquet") => parquet_bytes(cells)?,
        _ => bail!(
            "{}: unknown table extension (want .csv or .parquet)",
            path.display()
        ),
    };
    write_atomic(path, &bytes)
}

/// One output file, whole or not at all, with the mode the umask asks for.
fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    Ok(flexarm_ingest::write_bytes_atomic(path, bytes)?)
}

fn parquet_bytes(cells: &[MapCell]) -> Result<Vec<u8>> {
    use arrow_array::{
        ArrayRef, BooleanArray, Float64Array, RecordBatch, StringArray, UInt64Array,
    };
    use arrow_schema::{DataType, Field, Schema};
    use std::sync::Arc;
    let f = |name: &str, v: Vec<Option<f64>>| -> (Field, ArrayRef) {
        (
            Field::new(name, DataType::Float64, true),
            Arc::new(Float64Array::from(v)) as ArrayRef,
        )
    };
    let all = |g: &dyn Fn(&MapCell) -> Option<f64>| cells.iter().map(g).collect::<Vec<_>>();
    let mut cols = vec![
        f("kf", all(&|c| Some(c.kf))),
        f("kv", all(&|c| Some(c.kv))),
        f("fd", all(&|c| Some(c.fd))),
        f("preload_nm", all(&|c| c.preload_nm)),
    ];
    cols.push((
        Field::new("class", DataType::Utf8, false),
        Arc::new(StringArray::from(
            cells
                .iter()
                .map(|c| c.classification.class.as_str())
                .collect::<Vec<_>>(),
        )),
    ));
    cols.push((
        Field::new("stable", DataType::Boolean, false),
        Arc::new(BooleanArray::from(
            cells
                .iter()
                .map(|c| c.classification.stable())
                .collect::<Vec<_>>(),
        )),
    ));
    cols.extend([
        f("p2p_n", all(&|c| Some(c.classification.p2p_n))),
        f("threshold_n", all(&|c| Some(c.classification.threshold_n))),
        f(
            "mean_force_n",
            all(&|c| Some(c.classification.mean_force_n)),
        ),
        f("offset_n", all(&|c| Some(c.classification.offset_n))),
        f(
            "amplitude_n",
            all(&|c| c.classification.oscillation.as_ref().map(|o| o.amplitude_n)),
        ),
        f(
            "frequency_hz",
            all(&|c| {
                c.classification
                    .oscillation
                    .as_ref()
                    .and_then(|o| o.frequency_hz)
            }),
        ),
    ]);
    let u = |name: &str, g: &dyn Fn(&MapCell) -> u64| -> (Field, ArrayRef) {
        (
            Field::new(name, DataType::UInt64, false),
            Arc::new(UInt64Array::from(cells.iter().map(g).collect::<Vec<_>>())) as ArrayRef,
        )
    };
    cols.push(u("contact_losses", &|c| {
        c.classification.contact.losses as u64
    }));
    cols.push(f(
        "out_of_contact_s",
        all(&|c| Some(c.classification.contact.out_of_contact_s)),
    ));
    cols.push(u("impacts", &|c| c.impacts as u64));
    let (fields, arrays): (Vec<Field>, Vec<ArrayRef>) = cols.into_iter().unzip();
    let batch = RecordBatch::try_new(Arc::new(Schema::new(fields)), arrays)?;
    let props = parquet::file::properties::WriterProperties::builder()
        .set_compression(parquet::basic::Compression::ZSTD(Default::default()))
        .build();
    let mut buf = Vec::new();
    let mut w = parquet::arrow::ArrowWriter::try_new(&mut buf, batch.schema(), Some(props))?;
    w.write(&batch)?;
    w.close()?;
    Ok(buf)
}

/// The replay model: the fitted file, the rig with --effects / --as-measured, or none.
fn replay_model(
    args: &Args,
    rig: &flexarm_simulate::Rig,
    model: &ArmModel,
) -> Result<Option<(ArmModel, &'static str)>> {
    if args.params.is_some() {
        return Ok(Some((model.clone(), "fitted")));
    }
    if args.effects.is_none() && !args.as_measured {
        return Ok(None);
    }
    let mut m = if args.as_measured {
        model.as_measured(rig)?
    } else {
        model.clone()
    };
    if let Some(spec) = &args.effects {
        let e = Effects::parse(spec, m.n_modes(), m.rig_filter_hz, m.rig_torque_limit_nm)
            .context("parsing --effects")?;
        let base = if args.as_measured {
            m.effects.clone()
        } else {
            Effects::default()
        };
        let merged = Effects {
            contact_separation: e.contact_separation.or(base.contact_separation),
            joint_friction: e.joint_friction.or(base.joint_friction),
            modal_damping: e.modal_damping.or(base.modal_damping),
            actuation_delay_s: e.actuation_delay_s.or(base.actuation_delay_s),
            sensor_filter: e.sensor_filter.or(base.sensor_filter),
            unmodeled_modes: e.unmodeled_modes.max(base.unmodeled_modes),
            torque_saturation_nm: e.torque_saturation_nm.or(base.torque_saturation_nm),
            hub_root_coupling: e.hub_root_coupling || base.hub_root_coupling,
        };
        m.effects = Effects::default();
        m = m.with_effects(rig, merged)?;
    }
    Ok(Some((
        m,
        if args.as_measured {
            "as_measured"
        } else {
            "effects"
        },
    )))
}

/// One closed-loop run of a campaign: observed against predicted.
#[derive(Debug, Clone, serde::Serialize)]
struct CompareRow {
    run_id: String,
    file: String,
    kf: f64,
    kv: f64,
    f_d: f64,
    preload_nm: Option<f64>,
    observed: RunClass,
    predicted: RunClass,
    agree: bool,
    observed_detail: Classification,
    predicted_detail: Classification,
}

fn compare_campaign(dir: &Path, model: &ArmModel) -> Result<(Vec<CompareRow>, Vec<String>)> {
    let data = flexarm_identify::campaign::FitData::load(&[dir.to_path_buf()])
        .with_context(|| format!("loading campaign {}", dir.display()))?;
    let r = Replayer::new(model);
    let mut rows = Vec::new();
    let mut notes = data.notes.clone();
    for run in &data.runs {
        if !run.closed_loop() {
            continue;
        }
        let Some(force) = &run.force else {
            notes.push(format!(
                "{}: closed loop without a force column, skipped",
                run.path.display()
            ));
            continue;
        };
        if (run.sample_period_s / model.sample_period_s - 1.0).abs() > 1e-6 {
            notes.push(format!(
                "{}: sample period {} s differs from the model's {} s, skipped",
                run.path.display(),
                run.sample_period_s,
                model.sample_period_s
            ));
            continue;
        }
        let Some(op) = r
            .observed_vs_predicted(&run.metadata, &run.tau_cmd, force)
            .with_context(|| format!("replaying run `{}`", run.run_id))?
        else {
            notes.push(format!(
                "{}: controller explicit_force but no usable kf/kv/f_d metadata, skipped",
                run.path.display()
            ));
            continue;
        };
        let e = *op.law.explicit().expect("explicit law");
        let preload_nm = match &op.law {
            Law::HoldThenClose { preload_nm, .. } => Some(*preload_nm),
            _ => None,
        };
        let (observed, predicted) = (op.observed, op.predicted);
        rows.push(CompareRow {
            run_id: run.run_id.clone(),
            file: run.path.display().to_string(),
            kf: e.kf,
            kv: e.kv,
            f_d: e.fd,
            preload_nm,
            observed: observed.class,
            predicted: predicted.class,
            agree: observed.class == predicted.class,
            observed_detail: observed,
            predicted_detail: predicted,
        });
    }
    if rows.is_empty() {
        bail!(
            "{}: no closed-loop runs (controller explicit_force with kf, kv, f_d and a force column)",
            dir.display()
        );
    }
    Ok((rows, notes))
}

/// Runs the command.
pub fn run(args: Args) -> Result<()> {
    for (name, v) in [
        ("--kv", args.kv),
        ("--fd", args.fd),
        ("--kf-max", args.kf_max),
        ("--kf", args.kf),
        ("--switch-time-s", args.switch_time_s),
    ] {
        if !v.is_finite() {
            bail!("{name} = {v}: must be finite");
        }
    }
    if !(args.scan_kf_max.is_finite() && args.scan_kf_max > 0.0) {
        bail!(
            "--scan-kf-max = {}: must be finite and > 0",
            args.scan_kf_max
        );
    }
    if !(args.scan_step.is_finite() && args.scan_step > 0.0 && args.scan_step <= args.scan_kf_max) {
        bail!(
            "--scan-step = {}: must be > 0 and at most --scan-kf-max",
            args.scan_step
        );
    }
    if let Some(p) = args.preload_nm {
        if !p.is_finite() || args.switch_time_s < 0.0 {
            bail!(
                "--preload-nm = {p}, --switch-time-s = {}: must be finite (switch >= 0)",
                args.switch_time_s
            );
        }
    }
    // Parse the map spec before any long computation.
    let map_axes = args.map.as_deref().map(parse_map).transpose()?;
    if map_axes.is_none() && (args.out.is_some() || args.svg.is_some()) {
        bail!("--out / --svg write a stability map: give --map too");
    }
    if let Some(out) = &args.out {
        match out
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase)
            .as_deref()
        {
            Some("csv") | Some("parquet") => {}
            _ => bail!(
                "--out {}: unknown table extension (want .csv or .parquet)",
                out.display()
            ),
        }
    }
    let (rig, model) = args.rig.load_or_fitted(args.params.as_deref())?;
    if model.sensor.is_none() {
        bail!(
            "rig `{}` has no force sensor: no force loop to analyse",
            rig.name
        );
    }
    let d = model.discretize(Configuration::Locked, rig.sample_period_s)?;
    let kf = stability::critical_kf(&d, args.kv, args.kf_max, 1e-7);
    let poles: Vec<[f64; 2]> = kf
        .map(|k| {
            stability::closed_loop_poles(&d, k, args.kv)
                .iter()
                .map(|p| [p.re, p.im])
                .collect()
        })
        .unwrap_or_default();
    let sweep = match &args.sweep_kf {
        Some(s) => {
            let kfs = grid(s, "--sweep-kf")?;
            let kvs = match &args.sweep_kv {
                Some(s) => grid(s, "--sweep-kv")?,
                None => vec![args.kv],
            };
            Some(stability::sweep(&d, &kfs, &kvs))
        }
        None => None,
    };
    let replay = replay_model(&args, &rig, &model)?;
    let preload = args.preload_nm.map(|p| Preload {
        preload_nm: p,
        switch_time_s: args.switch_time_s,
    });
    let kf_grid = KfGrid {
        kf_max: args.scan_kf_max,
        step: args.scan_step,
        tol: 1e-3,
    };
    let base = ReplaySpec::new(args.kv, args.fd);
    let mut searches: Vec<(&str, CriticalSearch)> = Vec::new();
    // The model that maps and comparisons use: the replay model, else the locked linear one.
    let (map_model, model_kind) = match &replay {
        Some((m, k)) => (m.clone(), *k),
        None => (model.clone(), "locked_linear"),
    };
    if let Some((m, _)) = &replay {
        searches.push((
            "light_contact",
            stability::replay_search(m, &base, &kf_grid)?,
        ));
        if let Some(p) = preload {
            let s = ReplaySpec {
                preload: Some(p),
                ..base
            };
            searches.push(("preload", stability::replay_search(m, &s, &kf_grid)?));
        }
    }
    // Maps.
    let mut map_json = Value::Null;
    if let Some((x, y)) = &map_axes {
        let mut schemes: Vec<Option<Preload>> = vec![None];
        if preload.is_some() {
            schemes.push(preload);
        }
        let n_cells = x.1.len() * y.1.len() * schemes.len();
        let bar = indicatif::ProgressBar::new(n_cells as u64);
        bar.set_style(
            indicatif::ProgressStyle::with_template(
                "{prefix} [{bar:40}] {pos}/{len} replays {elapsed_precise} (eta {eta})",
            )
            .expect("static template")
            .progress_chars("=> "),
        );
        bar.set_prefix("stability map");
        let t0 = std::time::Instant::now();
        let mut cells: Vec<MapCell> = Vec::with_capacity(n_cells);
        for s in &schemes {
            let spec = MapSpec {
                x: x.clone(),
                y: y.clone(),
                kf: args.kf,
                base: ReplaySpec {
                    preload: *s,
                    ..base
                },
            };
            cells.extend(stability::stability_map(&map_model, &spec, &|| bar.inc(1))?);
        }
        bar.finish_and_clear();
        let elapsed = t0.elapsed().as_secs_f64();
        let per = x.1.len() * y.1.len();
        let mut counts = serde_json::Map::new();
        for c in &cells {
            let e = counts
                .entry(c.classification.class.as_str())
                .or_insert(json!(0));
            *e = json!(e.as_u64().unwrap_or(0) + 1);
        }
        let svg_path = args
            .svg
            .clone()
            .or_else(|| args.out.as_ref().map(|o| o.with_extension("svg")));
        if let Some(out) = &args.out {
            write_table(out, &cells)?;
        }
        if let Some(p) = &svg_path {
            let panels = schemes
                .iter()
                .enumerate()
                .map(|(i, s)| RasterPanel {
                    label: match s {
                        None => "Eq. 9 from light contact".into(),
                        Some(p) => format!(
                            "{} N·m preload for {} s, then Eq. 9",
                            p.preload_nm, p.switch_time_s
                        ),
                    },
                    cells: cells[i * per..(i + 1) * per]
                        .iter()
                        .map(|c| class_index(c.classification.class))
                        .collect(),
                })
                .collect();
            let fixed: Vec<String> = [MapAxis::Kf, MapAxis::Kv, MapAxis::Fd]
                .into_iter()
                .filter(|a| *a != x.0 && *a != y.0)
                .map(|a| match a {
                    MapAxis::Kf => format!("K_f = {}", args.kf),
                    MapAxis::Kv => format!("K_v = {}", args.kv),
                    MapAxis::Fd => format!("f_d = {} N", args.fd),
                })
                .collect();
            let mut markers = Vec::new();
            if x.0 == MapAxis::Kf && y.0 == MapAxis::Fd {
                if let Some(k) = kf {
                    markers.push((k, format!("locked linear {k:.4}")));
                }
            }
            let hm = HeatMap {
                title: format!(
                    "Class of 5 s replays of Eq. 9 ({model_kind} model, rig {})",
                    rig.name
                ),
                subtitle: Some(format!(
                    "{}; stable: last-second peak-to-peak force < 10 % of f_d, tip in contact",
                    fixed.join(", ")
                )),
                x_label: axis_label(x.0).into(),
                y_label: axis_label(y.0).into(),
                xs: x.1.clone(),
                ys: y.1.clone(),
                categories: vec![
                    ("stable".into(), "#4daf4a".into()),
                    ("limit_cycle".into(), "#ff7f00".into()),
                    ("contact_loss".into(), "#377eb8".into()),
                    ("divergent".into(), "#e41a1c".into()),
                ],
                panels,
                markers,
            };
            write_atomic(p, hm.to_svg().as_bytes())?;
        }
        // Per scheme: the smallest unstable K_f per row when K_f is the x axis.
        let mut rows_json = Vec::new();
        if x.0 == MapAxis::Kf {
            for (i, s) in schemes.iter().enumerate() {
                for (yi, yv) in y.1.iter().enumerate() {
                    let row = &cells[i * per + yi * x.1.len()..i * per + (yi + 1) * x.1.len()];
                    let first = row
                        .iter()
                        .find(|c| !c.classification.stable())
                        .map(|c| c.kf);
                    let stable_n = row.iter().filter(|c| c.classification.stable()).count();
                    rows_json.push(json!({
                        "preload_nm": s.map(|p| p.preload_nm),
                        y.0.as_str(): yv,
                        "first_unstable_kf": first,
                        "stable_cells": stable_n,
                    }));
                }
            }
        }
        map_json = json!({
            "x": x.0.as_str(), "y": y.0.as_str(),
            "nx": x.1.len(), "ny": y.1.len(),
            "schemes": schemes.iter().map(|s| s.map(|p| p.preload_nm)).collect::<Vec<_>>(),
            "cells": cells.len(),
            "counts": counts,
            "stable_cells_per_scheme": schemes.iter().enumerate().map(|(i, _)| cells[i*per..(i+1)*per].iter().filter(|c| c.classification.stable()).count()).collect::<Vec<_>>(),
            "rows": rows_json,
            "elapsed_s": elapsed,
            "threads": rayon_threads(),
            "out": args.out.as_ref().map(|p| p.display().to_string()),
            "svg": svg_path.as_ref().map(|p| p.display().to_string()),
        });
        if !args.json {
            println!(
                "map {} × {} × {} scheme(s) of the {model_kind} model: {} replays in {elapsed:.2} s",
                x.1.len(),
                y.1.len(),
                schemes.len(),
                cells.len()
            );
            println!(
                "  classes: {}",
                Value::Object(map_json["counts"].as_object().cloned().unwrap_or_default())
            );
            if let Some(o) = &args.out {
                println!("  wrote {}", o.display());
            }
            if let Some(p) = &svg_path {
                println!("  wrote {}", p.display());
            }
        }
    }
    // Campaign comparison.
    let mut campaign_json = Value::Null;
    if let Some(dir) = &args.campaign {
        let (rows, notes) = compare_campaign(dir, &map_model)?;
        let agree = rows.iter().filter(|r| r.agree).count();
        campaign_json = json!({
            "model": model_kind,
            "runs": rows,
            "agree": agree,
            "total": rows.len(),
            "notes": notes,
        });
        if !args.json {
            println!(
                "closed-loop runs of {} against the {model_kind} model:",
                dir.display()
            );
            println!(
                "{:<24} {:>8} {:>8} {:>7} {:>9} {:>13} {:>13} {:>6}",
                "run", "kf", "kv", "f_d", "preload", "observed", "predicted", "agree"
            );
            for r in &rows {
                println!(
                    "{:<24} {:>8.4} {:>8.4} {:>7.3} {:>9} {:>13} {:>13} {:>6}",
                    r.run_id,
                    r.kf,
                    r.kv,
                    r.f_d,
                    r.preload_nm.map(|p| format!("{p}")).unwrap_or("-".into()),
                    r.observed.as_str(),
                    r.predicted.as_str(),
                    if r.agree { "yes" } else { "NO" }
                );
            }
            println!("agree: {agree}/{}", rows.len());
            for n in notes {
                println!("note: {n}");
            }
        }
    }
    let find = |name: &str| searches.iter().find(|(n, _)| *n == name).map(|(_, s)| s);
    if args.json {
        let mut v = json!({
            "rig": rig.name,
            "kv": args.kv,
            "f_d": args.fd,
            "critical_kf": {"locked_linear": kf},
            "poles_at_critical": poles,
        });
        if let Some(s) = &sweep {
            v["sweep"] = serde_json::to_value(s)?;
        }
        let key = if args.params.is_some() {
            "fitted"
        } else {
            "replay"
        };
        if let Some(s) = find("light_contact") {
            v["critical_kf"][key] = json!(s.critical_kf);
        }
        if let Some(s) = find("preload") {
            v["critical_kf"][format!("{key}_preload")] = json!(s.critical_kf);
        }
        if !searches.is_empty() {
            let mut rs = serde_json::Map::new();
            rs.insert("model".into(), json!(model_kind));
            for (n, s) in &searches {
                rs.insert((*n).into(), search_json(s));
            }
            if let Some(p) = preload {
                rs.insert("preload_scheme".into(), serde_json::to_value(p)?);
            }
            v["replay_search"] = Value::Object(rs);
        }
        if !map_json.is_null() {
            v["map"] = map_json;
        }
        if !campaign_json.is_null() {
            v["campaign"] = campaign_json;
        }
        return print_json(&v);
    }
    match kf {
        Some(k) => println!("critical K_f (locked linear, K_v = {}): {k:.5}", args.kv),
        None => println!(
            "stable for all K_f in [0, {}] at K_v = {}",
            args.kf_max, args.kv
        ),
    }
    for (name, s) in &searches {
        let what = if *name == "preload" {
            format!(
                "after {} N·m preload for {} s",
                args.preload_nm.unwrap_or(0.0),
                args.switch_time_s
            )
        } else {
            "from light contact".to_string()
        };
        match s.critical_kf {
            Some(k) => println!(
                "critical K_f ({model_kind} replay, 5 s {what}, f_d = {}): {k:.4}",
                args.fd
            ),
            None => println!(
                "{model_kind} replay {what} stable for all K_f in [0, {}]",
                args.scan_kf_max
            ),
        }
        if !s.monotone {
            println!(
                "  stability is NOT monotone in K_f: unstable on {}",
                s.unstable_intervals
                    .iter()
                    .map(|[a, b]| format!("[{a:.4}, {b:.4}]"))
                    .collect::<Vec<_>>()
                    .join(", ")
            );
        }
    }
    if let Some(s) = sweep {
        println!(
            "{:>10} {:>10} {:>16} {:>7}",
            "kf", "kv", "spectral_radius", "stable"
        );
        for c in s {
            println!(
                "{:>10.5} {:>10.5} {:>16.6} {:>7}",
                c.kf, c.kv, c.spectral_radius, c.stable
            );
        }
    }
    Ok(())
}

fn rayon_threads() -> usize {
    rayon::current_num_threads()
}
