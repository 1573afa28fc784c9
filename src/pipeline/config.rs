//! The pipeline's TOML configuration (docs/pipeline.md): which campaigns, which rig, which
//! stages, where the results go. Checked when loaded: a bad file fails with its path and the
//! key (and, for syntax, the line) that is wrong.

use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Stage names `run` may list, in the order they run.
pub const STAGES: [&str; 4] = ["ingest", "identify", "diagnose", "stability"];

/// When the command exits non-zero.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum FailOn {
    /// Any campaign failed (default).
    #[default]
    Any,
    /// Every campaign failed.
    All,
    /// Never: failures are only reported in the summary.
    Never,
}

/// One `[[campaign]]` entry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CampaignEntry {
    /// Name in the summary and output folder (default: the folder's name).
    pub name: Option<String>,
    /// A folder of runs, or a glob of run files (`lab/2024-03-*.mcap`), relative to the
    /// config file's folder.
    pub path: String,
}

/// `[identify]`: the model fitted by the `identify` stage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IdentifyConfig {
    /// Effects of the fitted model, `E1[:k=v],..` (empty: the locked-contact baseline).
    pub effects: String,
    /// Parameters to move (default: those of `flexarm identify`).
    pub free: Option<Vec<String>>,
    /// `closed_loop` (default) or `direct`.
    pub method: String,
    /// Nelder–Mead iterations before Levenberg–Marquardt (default 40).
    pub nelder_mead_iters: u64,
    /// Levenberg–Marquardt iterations (default 40).
    pub lm_iters: u64,
}

impl Default for IdentifyConfig {
    fn default() -> Self {
        IdentifyConfig {
            effects: String::new(),
            free: None,
            method: "closed_loop".into(),
            nelder_mead_iters: 40,
            lm_iters: 40,
        }
    }
}

/// `[diagnose]`: settings of the `diagnose` stage (flexarm diagnose; defaults are its own).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DiagnoseConfig {
    /// Levenberg–Marquardt iterations of the baseline fit (default 10).
    pub baseline_lm_iters: u64,
    /// Levenberg–Marquardt iterations of a candidate's screening fit (default 4).
    pub screen_lm_iters: u64,
    /// Levenberg–Marquardt iterations of the refit after an acceptance (default 10).
    pub refit_lm_iters: u64,
    /// Minimum held-out fit % gain, percentage points, to accept an effect (default 0.5).
    pub min_gain_percent: f64,
    /// Screen every remaining effect each round, not only those a signature points to.
    pub screen_all: bool,
    /// Effects that may be named (default: all eight of cli.md).
    pub candidates: Option<Vec<String>>,
}

impl Default for DiagnoseConfig {
    fn default() -> Self {
        let d = flexarm_identify::diagnose::DiagnoseSettings::default();
        DiagnoseConfig {
            baseline_lm_iters: d.baseline_lm_iters,
            screen_lm_iters: d.screen_lm_iters,
            refit_lm_iters: d.refit_lm_iters,
            min_gain_percent: d.min_gain_percent,
            screen_all: d.screen_all,
            candidates: None,
        }
    }
}

impl DiagnoseConfig {
    /// The library settings (the stability comparison is the `stability` stage's job).
    pub fn settings(&self, method: &str) -> flexarm_identify::diagnose::DiagnoseSettings {
        let mut s = flexarm_identify::diagnose::DiagnoseSettings {
            method: crate::pipeline::stages::method_of(method),
            baseline_lm_iters: self.baseline_lm_iters,
            screen_lm_iters: self.screen_lm_iters,
            refit_lm_iters: self.refit_lm_iters,
            min_gain_percent: self.min_gain_percent,
            screen_all: self.screen_all,
            stability: None,
            ..Default::default()
        };
        if let Some(c) = &self.candidates {
            s.candidates = c.clone();
        }
        s
    }
}

/// `[stability]`: the force loop (Eq. 9) the `stability` stage analyses.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StabilityConfig {
    /// `K_v` of Eq. 9, N·m·s/rad (default 0.05).
    pub kv: f64,
    /// Desired force of the replay, N (default 1).
    pub f_d: f64,
    /// Largest `K_f` searched (default 1).
    pub kf_max: f64,
    /// Also replay the fitted model with every effect (cli.md `fitted`; default true).
    pub replay: bool,
}

impl Default for StabilityConfig {
    fn default() -> Self {
        StabilityConfig {
            kv: 0.05,
            f_d: 1.0,
            kf_max: 1.0,
            replay: true,
        }
    }
}

/// `[outputs]`: the per-campaign exports.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OutputsConfig {
    /// MCAP with the measured and the simulated signals (default true).
    pub mcap: bool,
    /// HTML report with SVG figures (default true).
    pub report: bool,
}

impl Default for OutputsConfig {
    fn default() -> Self {
        OutputsConfig {
            mcap: true,
            report: true,
        }
    }
}

/// The whole file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// Output folder (relative to the config file's folder).
    pub out: String,
    /// Built-in rig (`paper`, `rigid`) or a TOML rig file (default `paper`).
    #[serde(default = "default_rig")]
    pub rig: String,
    /// `table` or `solve` (default: table when the rig has one).
    #[serde(default)]
    pub modes: Option<String>,
    /// Stages, in order (default `["ingest", "identify", "stability"]`).
    #[serde(default = "default_run")]
    pub run: Vec<String>,
    /// Globs of campaign folders: every folder matched is one campaign named after it.
    #[serde(default)]
    pub campaigns: Vec<String>,
    /// Campaigns named one by one.
    #[serde(default)]
    pub campaign: Vec<CampaignEntry>,
    /// When to exit non-zero (`any`, `all`, `never`; default `any`).
    #[serde(default)]
    pub fail_on: FailOn,
    /// Worker threads (default: the machine's cores).
    #[serde(default)]
    pub jobs: Option<usize>,
    /// See [`IdentifyConfig`].
    #[serde(default)]
    pub identify: IdentifyConfig,
    /// See [`DiagnoseConfig`].
    #[serde(default)]
    pub diagnose: DiagnoseConfig,
    /// See [`StabilityConfig`].
    #[serde(default)]
    pub stability: StabilityConfig,
    /// See [`OutputsConfig`].
    #[serde(default)]
    pub outputs: OutputsConfig,
}

fn default_rig() -> String {
    "paper".into()
}

fn default_run() -> Vec<String> {
    vec!["ingest".into(), "identify".into(), "stability".into()]
}

/// A loaded config and where it came from.
#[derive(Debug, Clone)]
pub struct Loaded {
    /// The settings.
    pub config: Config,
    /// The config file.
    pub path: PathBuf,
    /// Folder relative paths are resolved against.
    pub base: PathBuf,
}

impl Loaded {
    /// A path of the config, resolved against its folder.
    pub fn resolve(&self, p: &str) -> PathBuf {
        let p = Path::new(p);
        if p.is_absolute() {
            p.to_path_buf()
        } else {
            self.base.join(p)
        }
    }

    /// The output folder.
    pub fn out_dir(&self) -> PathBuf {
        self.resolve(&self.config.out)
    }
}

/// Parses and checks a config text; `path` names it in errors.
pub fn parse(text: &str, path: &Path) -> Result<Config> {
    let c: Config = toml::from_str(text).map_err(|e| {
        let place = e
            .span()
            .filter(|s| s.start > 0 || s.end < text.len())
            .map(|s| {
                let start = s.start.min(text.len());
                let line = text[..start].matches('\n').count() + 1;
                format!(" (line {line}{})", key_at(text, start))
            })
            .unwrap_or_default();
        anyhow::anyhow!("{}{place}: {}", path.display(), e.message().trim())
    })?;
    let bad = |key: &str, why: String| -> anyhow::Error {
        anyhow::anyhow!("{}: key `{key}`: {why}", path.display())
    };
    if c.out.trim().is_empty() {
        return Err(bad("out", "must name a folder".into()));
    }
    if c.run.is_empty() {
        return Err(bad("run", "names no stage".into()));
    }
    for (i, s) in c.run.iter().enumerate() {
        if !STAGES.contains(&s.as_str()) {
            return Err(bad(
                &format!("run[{i}]"),
                format!("unknown stage `{s}` (known: {})", STAGES.join(", ")),
            ));
        }
        if c.run[..i].contains(s) {
            return Err(bad(
                &format!("run[{i}]"),
                format!("stage `{s}` listed twice"),
            ));
        }
    }
    if c.run.iter().any(|s| s != "ingest") && !c.run.iter().any(|s| s == "ingest") {
        return Err(bad(
            "run",
            "every later stage reads the ingested tables: list `ingest` first".into(),
        ));
    }
    if c.run.iter().any(|s| s == "identify") && c.run.iter().any(|s| s == "diagnose") {
        return Err(bad(
            "run",
            "`identify` and `diagnose` both fit the model: choose one".into(),
        ));
    }
    if let Some(m) = &c.modes {
        if m != "table" && m != "solve" {
            return Err(bad("modes", format!("`{m}` (want table or solve)")));
        }
    }
    if c.campaigns.is_empty() && c.campaign.is_empty() {
        return Err(bad(
            "campaigns",
            "no campaign: give `campaigns = [\"folder-glob\", ..]` or `[[campaign]]` entries"
                .into(),
        ));
    }
    for (i, e) in c.campaign.iter().enumerate() {
        if e.path.trim().is_empty() {
            return Err(bad(&format!("campaign[{i}].path"), "is empty".into()));
        }
        if let Some(n) = &e.name {
            check_name(n).map_err(|why| bad(&format!("campaign[{i}].name"), why))?;
        }
    }
    if c.identify.method != "closed_loop" && c.identify.method != "direct" {
        return Err(bad(
            "identify.method",
            format!("`{}` (want closed_loop or direct)", c.identify.method),
        ));
    }
    if c.identify.lm_iters == 0 {
        return Err(bad("identify.lm_iters", "must be > 0".into()));
    }
    c.diagnose
        .settings(&c.identify.method)
        .validate()
        .map_err(|e| bad("diagnose", e.to_string()))?;
    for (k, v) in [
        ("stability.kv", c.stability.kv),
        ("stability.f_d", c.stability.f_d),
        ("stability.kf_max", c.stability.kf_max),
    ] {
        if !v.is_finite() || v < 0.0 {
            return Err(bad(k, format!("{v}: must be finite and ≥ 0")));
        }
    }
    if c.stability.kf_max <= 0.0 {
        return Err(bad("stability.kf_max", "must be > 0".into()));
    }
    if c.jobs == Some(0) {
        return Err(bad("jobs", "must be ≥ 1".into()));
    }
    Ok(c)
}

/// `, key `table.key`` of the `key = value` line at byte `at` (empty when it is no such line).
fn key_at(text: &str, at: usize) -> String {
    let line_start = text[..at].rfind('\n').map_or(0, |i| i + 1);
    let line = text[line_start..].lines().next().unwrap_or("");
    let Some((key, _)) = line.split_once('=') else {
        return String::new();
    };
    let key = key.trim();
    let table = text[..line_start]
        .lines()
        .rev()
        .map(str::trim)
        .find(|l| l.starts_with('['))
        .map(|l| l.trim_matches(['[', ']']).trim().to_string());
    match table {
        Some(t) if !t.is_empty() => format!(", key `{t}.{key}`"),
        _ => format!(", key `{key}`"),
    }
}

/// A campaign name is a folder name: no separators, not `.`/`..`, not hidden.
pub fn check_name(n: &str) -> std::result::Result<(), String> {
    if n.is_empty()
        || n.starts_with('.')
        || n.contains(['/', '\\'])
        || n.chars().any(char::is_control)
    {
        return Err(format!(
            "`{n}` cannot name an output folder (no `/`, `\\`, leading `.`)"
        ));
    }
    Ok(())
}

/// Reads and checks a config file.
pub fn load(path: &Path) -> Result<Loaded> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let config = parse(&text, path)?;
    let base = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from("."));
    if config.out.contains('\0') {
        bail!("{}: key `out`: contains NUL", path.display());
    }
    Ok(Loaded {
        config,
        path: path.to_path_buf(),
        base,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn err(text: &str) -> String {
        format!("{:#}", parse(text, Path::new("cfg.toml")).unwrap_err())
    }

    #[test]
    fn defaults_and_errors_name_the_key() {
        let c = parse(
            "out = \"r\"\ncampaigns = [\"data/*\"]\n",
            Path::new("c.toml"),
        )
        .unwrap();
        assert_eq!(c.run, ["ingest", "identify", "stability"]);
        assert_eq!(c.rig, "paper");
        assert_eq!(c.fail_on, FailOn::Any);
        let e = err("out = \"r\"\ncampaigns = [\"d\"]\nrun = [\"ingest\", \"fitt\"]\n");
        assert!(
            e.contains("cfg.toml") && e.contains("run[1]") && e.contains("fitt"),
            "{e}"
        );
        let e = err("out = \"r\"\ncampaigns = [\"d\"]\n[stability]\nkv = -1.0\n");
        assert!(e.contains("stability.kv"), "{e}");
        let e = err("out = \"r\"\ncampaigns = [\"d\"]\n[identify]\nlm_iter = 3\n");
        assert!(
            e.contains("cfg.toml") && e.contains("lm_iter") && e.contains("line 4"),
            "{e}"
        );
        let e = err("campaigns = [\"d\"]\n");
        assert!(e.contains("out"), "{e}");
        let e = err("out = \"r\"\n");
        assert!(e.contains("campaigns"), "{e}");
        let e = err("out = \"r\"\n[[campaign]]\npath = \"x\"\nname = \"../up\"\n");
        assert!(e.contains("campaign[0].name"), "{e}");
        let e = err(
            "out = \"r\"\ncampaigns = [\"d\"]\nrun = [\"ingest\", \"identify\", \"diagnose\"]\n",
        );
        assert!(e.contains("choose one"), "{e}");
        let e = err("out = \"r\"\ncampaigns = [\"d\"]\n[diagnose]\ncandidates = [\"gremlins\"]\n");
        assert!(
            e.contains("key `diagnose`") && e.contains("gremlins"),
            "{e}"
        );
    }
}
