//! The replay MCAP of a campaign: every run's measured signals on `/measured` and the fitted
//! model's simulated signals on `/simulated` (JSON messages, `jsonschema` schemas, one message
//! per controller sample, log time = sample time), runs one after another on the time line
//! with a 1 s gap, and a `flexarm.replay.run` metadata record per run (its id and time span).
//! In Foxglove, a Plot panel of `/measured.force_n` and `/simulated.force_n` shows the two side
//! by side.

use anyhow::{Context, Result};
use flexarm_identify::campaign::FitRun;
use flexarm_simulate::Trace;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

/// Version of the layout (hashed into the stage key).
pub const FORMAT: &str = "flexarm-replay/1";

/// Topic of the measured signals.
pub const MEASURED: &str = "/measured";
/// Topic of the simulated signals.
pub const SIMULATED: &str = "/simulated";

/// 2026-01-01T00:00:00Z, ns since the epoch: where the time line starts.
const START_NS: u64 = 1_767_225_600_000_000_000;

const FIELDS: [(&str, &str); 4] = [
    ("tau_cmd_nm", "commanded joint torque, N·m"),
    ("theta_rad", "joint angle, rad"),
    ("theta_dot_rad_s", "joint velocity, rad/s"),
    ("force_n", "contact force, N"),
];

fn schema(title: &str) -> String {
    let mut props = serde_json::Map::new();
    props.insert(
        "run_id".into(),
        serde_json::json!({"type": "string", "description": "run of the campaign"}),
    );
    props.insert(
        "t_s".into(),
        serde_json::json!({"type": "number", "description": "time since the run's start, s"}),
    );
    for (k, d) in FIELDS {
        props.insert(
            k.into(),
            serde_json::json!({"type": "number", "description": d}),
        );
    }
    serde_json::json!({
        "title": title,
        "type": "object",
        "properties": props,
        "required": ["run_id", "t_s"],
    })
    .to_string()
}

/// What was written.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayStats {
    /// Messages over both topics.
    pub messages: u64,
    /// Topic names.
    pub topics: Vec<String>,
    /// Runs whose simulation failed (only measured messages).
    pub failed_runs: Vec<String>,
}

fn push_num(s: &mut String, key: &str, v: Option<f64>) {
    if let Some(v) = v.filter(|v| v.is_finite()) {
        let _ = write!(s, ",\"{key}\":{v}");
    }
}

/// Writes the replay MCAP (whole or not at all).
pub fn write_replay(
    path: &Path,
    campaign: &str,
    runs: &[FitRun],
    sims: &[Option<Trace>],
) -> Result<ReplayStats> {
    let mut cursor = std::io::Cursor::new(Vec::new());
    let mut messages = 0u64;
    let mut failed = Vec::new();
    {
        let mut w = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .profile("")
            .library(concat!("flexarm/", env!("CARGO_PKG_VERSION")))
            .create(&mut cursor)
            .context("starting the MCAP writer")?;
        let sm = w.add_schema(
            "flexarm.MeasuredSample",
            "jsonschema",
            schema("measured").as_bytes(),
        )?;
        let ss = w.add_schema(
            "flexarm.SimulatedSample",
            "jsonschema",
            schema("simulated").as_bytes(),
        )?;
        let cm = w.add_channel(sm, MEASURED, "json", &BTreeMap::new())?;
        let cs = w.add_channel(ss, SIMULATED, "json", &BTreeMap::new())?;
        let mut start = START_NS;
        let (mut seq_m, mut seq_s) = (0u32, 0u32);
        let mut line = String::with_capacity(160);
        for (k, run) in runs.iter().enumerate() {
            let dt = run.sample_period_s;
            let n = run.len();
            let sim = sims
                .get(k)
                .and_then(|s| s.as_ref())
                .filter(|s| s.len() == n);
            if sim.is_none() {
                failed.push(run.run_id.clone());
            }
            let id = serde_json::to_string(&run.run_id)?;
            for i in 0..n {
                let t = i as f64 * dt;
                let log_time = start + (t * 1e9).round() as u64;
                line.clear();
                let _ = write!(line, "{{\"run_id\":{id},\"t_s\":{t}");
                push_num(&mut line, "tau_cmd_nm", Some(run.tau_cmd[i]));
                push_num(&mut line, "theta_rad", run.theta.as_ref().map(|v| v[i]));
                push_num(
                    &mut line,
                    "theta_dot_rad_s",
                    run.theta_dot.as_ref().map(|v| v[i]),
                );
                push_num(&mut line, "force_n", run.force.as_ref().map(|v| v[i]));
                line.push('}');
                w.write_to_known_channel(
                    &mcap::records::MessageHeader {
                        channel_id: cm,
                        sequence: seq_m,
                        log_time,
                        publish_time: log_time,
                    },
                    line.as_bytes(),
                )?;
                seq_m = seq_m.wrapping_add(1);
                messages += 1;
                if let Some(s) = sim {
                    line.clear();
                    let _ = write!(line, "{{\"run_id\":{id},\"t_s\":{t}");
                    push_num(&mut line, "tau_cmd_nm", s.tau_cmd.get(i).copied());
                    push_num(&mut line, "theta_rad", s.theta.get(i).copied());
                    push_num(&mut line, "theta_dot_rad_s", s.theta_dot.get(i).copied());
                    push_num(&mut line, "force_n", s.force.get(i).copied());
                    line.push('}');
                    w.write_to_known_channel(
                        &mcap::records::MessageHeader {
                            channel_id: cs,
                            sequence: seq_s,
                            log_time,
                            publish_time: log_time,
                        },
                        line.as_bytes(),
                    )?;
                    seq_s = seq_s.wrapping_add(1);
                    messages += 1;
                }
            }
            let end = start + ((n.saturating_sub(1)) as f64 * dt * 1e9).round() as u64;
            let mut meta = BTreeMap::new();
            meta.insert("campaign".to_string(), campaign.to_string());
            meta.insert("run_id".to_string(), run.run_id.clone());
            meta.insert("experiment".to_string(), run.experiment.clone());
            meta.insert("start_ns".to_string(), start.to_string());
            meta.insert("end_ns".to_string(), end.to_string());
            meta.insert("simulated".to_string(), sim.is_some().to_string());
            w.write_metadata(&mcap::records::Metadata {
                name: "flexarm.replay.run".into(),
                metadata: meta,
            })?;
            start = end + 1_000_000_000;
        }
        w.finish().context("finishing the MCAP file")?;
    }
    super::manifest::write_file(path, &cursor.into_inner())?;
    Ok(ReplayStats {
        messages,
        topics: vec![MEASURED.into(), SIMULATED.into()],
        failed_runs: failed,
    })
}
