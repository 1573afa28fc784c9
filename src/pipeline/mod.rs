//! The batch pipeline (`flexarm pipeline CONFIG.toml`, docs/pipeline.md): campaigns in
//! parallel, each through the stages of its config (ingest → identify → stability, then the
//! replay MCAP and the report), with a manifest per campaign so that unchanged work is skipped
//! and a killed run resumes, and one summary row per campaign (polars → Parquet, CSV).
//!
//! A campaign that fails (a bad file, a fit that cannot start) records its error in its
//! manifest and in the summary; the others go on.

pub mod config;
pub mod manifest;
pub mod mcap_export;
pub mod regress;
pub mod report;
pub mod stages;
pub mod summary;

use anyhow::{bail, Context, Result};
use config::Loaded;
use flexarm_identify::paramfile::fnv1a64;
use manifest::{Action, Manifest, StageRecord};
use rayon::prelude::*;
use serde_json::{json, Value};
use stages::{Ctx, Stage};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// One campaign to process.
#[derive(Debug, Clone, PartialEq)]
pub struct CampaignInput {
    /// Name (output folder, summary row).
    pub name: String,
    /// Run files, sorted.
    pub files: Vec<PathBuf>,
    /// Files skipped (not run files), and why.
    pub notes: Vec<String>,
    /// A problem found while listing (no files, unreadable folder): the campaign fails with it.
    pub error: Option<String>,
}

/// `--shard I/N`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// This shard, `0 ≤ index < count`.
    pub index: u64,
    /// Number of shards.
    pub count: u64,
}

impl Shard {
    /// Parses `I/N`.
    pub fn parse(s: &str) -> std::result::Result<Shard, String> {
        let (i, n) = s
            .split_once('/')
            .ok_or_else(|| format!("`{s}`: want I/N, e.g. 0/4"))?;
        let index: u64 = i
            .trim()
            .parse()
            .map_err(|_| format!("`{s}`: I is not a whole number"))?;
        let count: u64 = n
            .trim()
            .parse()
            .map_err(|_| format!("`{s}`: N is not a whole number"))?;
        if count == 0 || index >= count {
            return Err(format!("`{s}`: want 0 ≤ I < N"));
        }
        Ok(Shard { index, count })
    }

    /// Whether the campaign named `name` belongs to this shard: FNV-1a 64 of the name mod N
    /// (deterministic, independent of order, machine and the other campaigns).
    pub fn owns(&self, name: &str) -> bool {
        fnv1a64(name.as_bytes()) % self.count == self.index
    }
}

fn is_run_file(p: &Path) -> std::result::Result<(), String> {
    match flexarm_ingest::detect_format(p) {
        Ok(_) => Ok(()),
        Err(flexarm_ingest::IngestError::UnknownFormat { reason, .. }) => Err(reason),
        Err(e) => Err(e.to_string()),
    }
}

fn folder_campaign(name: String, dir: &Path) -> CampaignInput {
    let mut c = CampaignInput {
        name,
        files: Vec::new(),
        notes: Vec::new(),
        error: None,
    };
    let entries = match std::fs::read_dir(dir) {
        Ok(e) => e,
        Err(e) => {
            c.error = Some(format!("{}: {e}", dir.display()));
            return c;
        }
    };
    let mut files: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_file())
        .filter(|p| {
            !p.file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with('.'))
        })
        .collect();
    files.sort();
    for f in files {
        match is_run_file(&f) {
            Ok(()) => c.files.push(f),
            Err(why) => c.notes.push(format!("{}: skipped ({why})", f.display())),
        }
    }
    if c.files.is_empty() {
        c.error = Some(format!("{}: no run files", dir.display()));
    }
    c
}

/// Whether two paths name the same existing folder (the output folder is never a campaign).
fn same_dir(a: &Path, b: &Path) -> bool {
    match (a.canonicalize(), b.canonicalize()) {
        (Ok(a), Ok(b)) => a == b,
        _ => false,
    }
}

fn name_of(p: &Path) -> String {
    p.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| p.display().to_string())
}

/// The campaigns a config names, sorted by name (names must be unique).
pub fn resolve_campaigns(l: &Loaded) -> Result<Vec<CampaignInput>> {
    let cfg = &l.config;
    let mut out: Vec<CampaignInput> = Vec::new();
    for (i, pat) in cfg.campaigns.iter().enumerate() {
        let full = l.resolve(pat);
        let matches = glob::glob(&full.to_string_lossy()).map_err(|e| {
            anyhow::anyhow!(
                "{}: key `campaigns[{i}]`: bad glob `{pat}`: {e}",
                l.path.display()
            )
        })?;
        let mut n = 0;
        for m in matches {
            let m = m.with_context(|| format!("{}: campaigns[{i}]", l.path.display()))?;
            if m.is_dir() && !same_dir(&m, &l.out_dir()) {
                out.push(folder_campaign(name_of(&m), &m));
                n += 1;
            }
        }
        if n == 0 {
            bail!(
                "{}: key `campaigns[{i}]`: `{pat}` matches no folder (resolved to {})",
                l.path.display(),
                full.display()
            );
        }
    }
    for (i, e) in cfg.campaign.iter().enumerate() {
        let full = l.resolve(&e.path);
        if full.is_dir() {
            out.push(folder_campaign(
                e.name.clone().unwrap_or_else(|| name_of(&full)),
                &full,
            ));
            continue;
        }
        let name = match &e.name {
            Some(n) => n.clone(),
            None => bail!(
                "{}: key `campaign[{i}].name`: required when `path` is a glob of files",
                l.path.display()
            ),
        };
        let matches = glob::glob(&full.to_string_lossy()).map_err(|err| {
            anyhow::anyhow!(
                "{}: key `campaign[{i}].path`: bad glob `{}`: {err}",
                l.path.display(),
                e.path
            )
        })?;
        let mut c = CampaignInput {
            name,
            files: Vec::new(),
            notes: Vec::new(),
            error: None,
        };
        for m in matches.flatten().filter(|p| p.is_file()) {
            match is_run_file(&m) {
                Ok(()) => c.files.push(m),
                Err(why) => c.notes.push(format!("{}: skipped ({why})", m.display())),
            }
        }
        c.files.sort();
        if c.files.is_empty() {
            c.error = Some(format!("`{}` matches no run file", full.display()));
        }
        out.push(c);
    }
    out.sort_by(|a, b| a.name.cmp(&b.name));
    for w in out.windows(2) {
        if w[0].name == w[1].name {
            bail!(
                "{}: two campaigns are named `{}` (give `[[campaign]]` entries distinct `name`s)",
                l.path.display(),
                w[0].name
            );
        }
    }
    for c in &out {
        config::check_name(&c.name)
            .map_err(|why| anyhow::anyhow!("{}: campaign name {why}", l.path.display()))?;
    }
    Ok(out)
}

/// What happened to one campaign.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// Campaign name.
    pub name: String,
    /// `ok` or `failed`.
    pub status: String,
    /// The stage that failed.
    pub failed_stage: Option<String>,
    /// Its error chain.
    pub error: Option<String>,
    /// Per stage: action and the wall time of this run (0 when skipped).
    pub stages: Vec<(String, Action, f64)>,
    /// Stage results (this run's or the manifest's).
    pub results: BTreeMap<String, Value>,
    /// Run files.
    pub files: usize,
    /// Wall time of this campaign in this run, s.
    pub elapsed_s: f64,
}

/// Everything shared by the campaigns of one run.
pub struct Shared<'a> {
    /// The config.
    pub loaded: &'a Loaded,
    /// The rig.
    pub rig: flexarm_simulate::Rig,
    /// Its model.
    pub model: flexarm_simulate::ArmModel,
    /// `table` / `solve`.
    pub modes: String,
    /// The stages.
    pub stages: Vec<Box<dyn Stage>>,
}

impl<'a> Shared<'a> {
    /// Loads the rig and picks the stages.
    pub fn new(loaded: &'a Loaded) -> Result<Shared<'a>> {
        let c = &loaded.config;
        let rig_arg = if c.rig.ends_with(".toml") {
            loaded.resolve(&c.rig).display().to_string()
        } else {
            c.rig.clone()
        };
        let modes = c.modes.as_deref().map(|m| {
            if m == "solve" {
                crate::commands::Modes::Solve
            } else {
                crate::commands::Modes::Table
            }
        });
        let (rig, model) = crate::commands::load_model(&rig_arg, modes, None)
            .with_context(|| format!("{}: key `rig`", loaded.path.display()))?;
        let modes = match (c.modes.as_deref(), rig.modal_table.is_some()) {
            (Some("solve"), _) | (None, false) => "solve",
            _ => "table",
        }
        .to_string();
        Ok(Shared {
            loaded,
            rig,
            model,
            modes,
            stages: stages::stages_for(c),
        })
    }
}

/// Runs one campaign through the stages; never fails as a whole (errors go in the outcome).
pub fn run_campaign(
    sh: &Shared,
    c: &CampaignInput,
    out_root: &Path,
    on_stage: &(dyn Fn(&str) + Sync),
) -> Outcome {
    let started = Instant::now();
    let dir = out_root.join(&c.name);
    let mut o = Outcome {
        name: c.name.clone(),
        status: "ok".into(),
        failed_stage: None,
        error: None,
        stages: Vec::new(),
        results: BTreeMap::new(),
        files: c.files.len(),
        elapsed_s: 0.0,
    };
    let r = run_campaign_inner(sh, c, &dir, &mut o, on_stage);
    if let Err(e) = r {
        o.status = "failed".into();
        if o.failed_stage.is_none() {
            o.failed_stage = Some("setup".into());
        }
        o.error = Some(format!("{e:#}"));
    }
    o.elapsed_s = started.elapsed().as_secs_f64();
    o
}

fn run_campaign_inner(
    sh: &Shared,
    c: &CampaignInput,
    dir: &Path,
    o: &mut Outcome,
    on_stage: &(dyn Fn(&str) + Sync),
) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    manifest::clean_leftovers(dir)?;
    let mpath = dir.join("manifest.json");
    let mut m = Manifest::read(&mpath).unwrap_or_else(|| Manifest::new(&c.name));
    m.last_run.clear();
    m.flexarm_version = env!("CARGO_PKG_VERSION").into();
    on_stage("hash");
    let inputs = match &c.error {
        Some(e) => Err(anyhow::anyhow!("{e}")),
        None => c
            .files
            .iter()
            .map(|f| manifest::hash_input(f))
            .collect::<Result<Vec<_>>>(),
    };
    let inputs = match inputs {
        Ok(i) => i,
        Err(e) => {
            o.failed_stage = Some("ingest".into());
            m.last_run.push(("ingest".into(), Action::Failed));
            m.stages.insert(
                "ingest".into(),
                StageRecord {
                    key: String::new(),
                    status: "failed".into(),
                    outputs: Vec::new(),
                    result: Value::Null,
                    error: Some(format!("{e:#}")),
                    elapsed_s: 0.0,
                },
            );
            m.write(&mpath)?;
            return Err(e);
        }
    };
    m.inputs = inputs;
    let mut key = manifest::key_of(&json!({"inputs": m.inputs}));
    for stage in &sh.stages {
        let name = stage.name();
        key = manifest::key_of(&json!({
            "upstream": key, "stage": name, "settings": stage.settings(&sh.loaded.config),
            "flexarm": env!("CARGO_PKG_VERSION"),
        }));
        let sdir = dir.join(name);
        if let Some(rec) = m.stages.get(name) {
            if rec.key == key
                && rec.status == "done"
                && manifest::outputs_intact(&sdir, &rec.outputs)
            {
                o.results.insert(name.into(), rec.result.clone());
                o.stages.push((name.into(), Action::Skipped, 0.0));
                m.last_run.push((name.into(), Action::Skipped));
                continue;
            }
        }
        on_stage(name);
        let t0 = Instant::now();
        let staging = dir.join(format!(".staging-{name}"));
        if staging.exists() {
            std::fs::remove_dir_all(&staging)?;
        }
        std::fs::create_dir_all(&staging)
            .with_context(|| format!("creating {}", staging.display()))?;
        let ctx = Ctx {
            config: &sh.loaded.config,
            rig: &sh.rig,
            base_model: &sh.model,
            modes: &sh.modes,
            campaign: &c.name,
            files: &c.files,
            dir,
            results: &o.results,
        };
        let res = stage.run(&ctx, &staging).and_then(|result| {
            let outputs = manifest::list_outputs(&staging)?;
            manifest::commit_dir(&staging, &sdir)?;
            Ok((result, outputs))
        });
        let dt = t0.elapsed().as_secs_f64();
        match res {
            Ok((result, outputs)) => {
                m.stages.insert(
                    name.into(),
                    StageRecord {
                        key: key.clone(),
                        status: "done".into(),
                        outputs,
                        result: result.clone(),
                        error: None,
                        elapsed_s: dt,
                    },
                );
                m.last_run.push((name.into(), Action::Ran));
                o.results.insert(name.into(), result);
                o.stages.push((name.into(), Action::Ran, dt));
                m.write(&mpath)?;
            }
            Err(e) => {
                let _ = std::fs::remove_dir_all(&staging);
                let msg = format!("{e:#}");
                m.stages.insert(
                    name.into(),
                    StageRecord {
                        key: key.clone(),
                        status: "failed".into(),
                        outputs: Vec::new(),
                        result: Value::Null,
                        error: Some(msg.clone()),
                        elapsed_s: dt,
                    },
                );
                m.last_run.push((name.into(), Action::Failed));
                o.stages.push((name.into(), Action::Failed, dt));
                o.failed_stage = Some(name.into());
                m.write(&mpath)?;
                return Err(e);
            }
        }
    }
    // Record what this run did (also when every stage was skipped).
    m.write(&mpath)
}

/// Options of one pipeline run.
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    /// Only this share of the campaigns.
    pub shard: Option<Shard>,
    /// No progress bars.
    pub quiet: bool,
    /// Worker threads (overrides the config's `jobs`).
    pub jobs: Option<usize>,
}

/// The result of a pipeline run.
#[derive(Debug, Clone)]
pub struct PipelineRun {
    /// Per campaign, sorted by name.
    pub outcomes: Vec<Outcome>,
    /// The summary files written.
    pub summary_files: Vec<PathBuf>,
    /// The summary as text.
    pub table_text: String,
    /// The summary rows as JSON.
    pub rows: Vec<Value>,
    /// Wall time, s.
    pub elapsed_s: f64,
    /// Campaigns the config names (before sharding).
    pub total_campaigns: usize,
}

impl PipelineRun {
    /// Number of failed campaigns.
    pub fn failed(&self) -> usize {
        self.outcomes.iter().filter(|o| o.status != "ok").count()
    }
}

/// Runs the pipeline of a loaded config.
pub fn run(loaded: &Loaded, opts: &RunOptions) -> Result<PipelineRun> {
    let started = Instant::now();
    let sh = Shared::new(loaded)?;
    let all = resolve_campaigns(loaded)?;
    let total = all.len();
    let mine: Vec<CampaignInput> = match opts.shard {
        Some(s) => all.into_iter().filter(|c| s.owns(&c.name)).collect(),
        None => all,
    };
    let out_root = loaded.out_dir();
    std::fs::create_dir_all(&out_root)
        .with_context(|| format!("creating {}", out_root.display()))?;
    let jobs = opts.jobs.or(loaded.config.jobs).unwrap_or_else(|| {
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
    });
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs)
        .build()
        .context("starting the worker threads")?;
    let progress = Progress::new(mine.len() as u64, opts.quiet);
    let outcomes: Vec<Outcome> = pool.install(|| {
        mine.par_iter()
            .map(|c| {
                let bar = progress.campaign(&c.name);
                let o = run_campaign(&sh, c, &out_root, &|stage| bar.set_stage(stage));
                progress.done(bar, &o);
                o
            })
            .collect()
    });
    progress.finish();
    let (rows, table_text, files) = summary::write_summary(&out_root, &outcomes, opts.shard)?;
    Ok(PipelineRun {
        outcomes,
        summary_files: files,
        table_text,
        rows,
        elapsed_s: started.elapsed().as_secs_f64(),
        total_campaigns: total,
    })
}

/// Progress bars on stderr (indicatif): one for the batch, one per running campaign.
struct Progress {
    multi: indicatif::MultiProgress,
    total: indicatif::ProgressBar,
    quiet: bool,
}

struct CampaignBar {
    bar: indicatif::ProgressBar,
    name: String,
}

impl CampaignBar {
    fn set_stage(&self, stage: &str) {
        self.bar.set_message(format!("{}: {stage}", self.name));
    }
}

impl Progress {
    fn new(n: u64, quiet: bool) -> Progress {
        let target = if quiet {
            indicatif::ProgressDrawTarget::hidden()
        } else {
            indicatif::ProgressDrawTarget::stderr()
        };
        let multi = indicatif::MultiProgress::with_draw_target(target);
        let total = multi.add(indicatif::ProgressBar::new(n));
        if let Ok(s) = indicatif::ProgressStyle::with_template(
            "{elapsed_precise} [{bar:30}] {pos}/{len} campaigns ({msg})",
        ) {
            total.set_style(s.progress_chars("=> "));
        }
        total.set_message("0 failed");
        Progress {
            multi,
            total,
            quiet,
        }
    }

    fn campaign(&self, name: &str) -> CampaignBar {
        let bar = self.multi.add(indicatif::ProgressBar::new_spinner());
        if let Ok(s) = indicatif::ProgressStyle::with_template("  {spinner} {msg} {elapsed}") {
            bar.set_style(s);
        }
        bar.enable_steady_tick(std::time::Duration::from_millis(200));
        bar.set_message(name.to_string());
        CampaignBar {
            bar,
            name: name.to_string(),
        }
    }

    fn done(&self, b: CampaignBar, o: &Outcome) {
        b.bar.finish_and_clear();
        self.multi.remove(&b.bar);
        if o.status != "ok" {
            let failed = self
                .total
                .message()
                .split(' ')
                .next()
                .and_then(|n| n.parse::<u64>().ok())
                .unwrap_or(0)
                + 1;
            self.total.set_message(format!("{failed} failed"));
            if !self.quiet {
                let _ = self.multi.println(format!(
                    "{}: failed in {}: {}",
                    o.name,
                    o.failed_stage.as_deref().unwrap_or("?"),
                    o.error.as_deref().unwrap_or("")
                ));
            }
        }
        self.total.inc(1);
    }

    fn finish(&self) {
        self.total.finish_and_clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_partition_names() {
        assert!(Shard::parse("2/2").is_err());
        assert!(Shard::parse("0/0").is_err());
        assert!(Shard::parse("a/2").is_err());
        assert!(Shard::parse("3").is_err());
        let shards: Vec<Shard> = (0..3)
            .map(|i| Shard::parse(&format!("{i}/3")).unwrap())
            .collect();
        for k in 0..200 {
            let name = format!("campaign-{k}");
            assert_eq!(shards.iter().filter(|s| s.owns(&name)).count(), 1, "{name}");
        }
        // FNV-1a 64 of "a" is 0xaf63dc4c8601ec8c (the published test vector), even: shard 0/2.
        assert_eq!(fnv1a64(b"a"), 0xaf63_dc4c_8601_ec8c);
        assert!(Shard::parse("0/2").unwrap().owns("a"));
    }
}
