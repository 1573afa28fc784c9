//! The data start on campaign folders: the measured frequencies, the start's parameters and,
//! where the folder has a `truth.json`, their distance to the truth.
//!
//! `[EFFECTS=...] cargo run --release -p flexarm-identify --example data_start -- DIR...`

use std::path::PathBuf;

use flexarm_identify::campaign::FitData;
use flexarm_identify::fit::default_free;
use flexarm_identify::start::data_start;
use flexarm_simulate::{ArmModel, ModeSource, Rig};

fn main() {
    let rig = Rig::paper();
    let mut base = ArmModel::from_rig(&rig, ModeSource::Table, None).expect("paper rig");
    // `EFFECTS=third_mode,...`: the model with these effects on.
    if let Ok(spec) = std::env::var("EFFECTS") {
        let e = flexarm_simulate::Effects::parse(
            &spec,
            base.n_modes(),
            base.rig_filter_hz,
            base.rig_torque_limit_nm,
        )
        .expect("effects");
        base = base.with_effects(&rig, e).expect("model with effects");
    }
    for dir in std::env::args().skip(1) {
        let dir = PathBuf::from(dir);
        let data = match FitData::load(std::slice::from_ref(&dir)) {
            Ok(d) => d,
            Err(e) => {
                eprintln!("{}: {e}", dir.display());
                continue;
            }
        };
        let truth: Option<serde_json::Value> = std::fs::read_to_string(dir.join("truth.json"))
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok());
        let mut p = base.params();
        let free = default_free(&p);
        for q in p.params.iter_mut() {
            q.free = free.contains(&q.name);
        }
        let t0 = std::time::Instant::now();
        let Some(s) = data_start(&base, &data, &mut p, &free) else {
            println!("{}: no start", dir.display());
            continue;
        };
        println!(
            "{}: {} ({}), {} evaluations, {:.3} s",
            dir.display(),
            s.source,
            s.reason,
            s.evaluations,
            t0.elapsed().as_secs_f64()
        );
        for f in &s.features {
            println!(
                "  {:<16} {:<20} {:9.3} Hz  model {:>9}  {:5.1} dB",
                f.feature.run_id,
                f.feature.kind.label(),
                f.feature.hz,
                f.model_hz.map(|h| format!("{h:.3}")).unwrap_or("-".into()),
                f.feature.prominence_db
            );
        }
        for m in &s.moved {
            let t = truth
                .as_ref()
                .and_then(|t| {
                    t["truth"][&m.name]
                        .as_f64()
                        .or(t["params"][&m.name].as_f64())
                })
                .map(|t| format!("truth {t:.4} ({:+.2} %)", 100.0 * (m.to / t - 1.0)))
                .unwrap_or_default();
            println!("  {:<26} {:10.4} -> {:10.4}  {t}", m.name, m.from, m.to);
        }
    }
}
