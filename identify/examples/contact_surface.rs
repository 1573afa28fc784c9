//! The output-error cost of a diagnose sweep campaign over a grid of contact gap ×
//! restitution, every other value at the generator's truth: on the contact runs of the
//! estimation split, over the first `--window` samples of each (whole records when not
//! given), with the data's third-difference noise weights. It shows why stage 2 of the
//! staged start fits the contact by continuation in the record length
//! (`fit::contact_continuation`): over whole records the surface is a field of needles, over
//! a few hundred samples it is smooth with its minimum at the truth.
//!
//! `cargo run --release -p flexarm-identify --example contact_surface -- --seed 44
//! [--window 300] [--method direct]`

#[path = "cli_args/mod.rs"]
mod cli_args;
#[path = "../tests/diagnose_common/mod.rs"]
mod common;

use flexarm_identify::diagnose::{candidates, split_runs};
use flexarm_identify::problem::{Method, OeProblem};
use flexarm_simulate::{ArmModel, Effects, ModeSource, Rig};

const GAPS_M: [f64; 9] = [0.0, 1e-6, 2e-6, 3e-6, 4e-6, 5e-6, 7e-6, 1e-5, 2e-5];
const RESTITUTIONS: [f64; 8] = [0.1, 0.2, 0.28, 0.4, 0.5, 0.6, 0.75, 0.9];
const SENSOR_ZETAS: [f64; 9] = [0.005, 0.01, 0.015, 0.02, 0.025, 0.03, 0.045, 0.065, 0.09];

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let get = |k: &str| cli_args::flag(&args, k).and_then(|s| s.parse::<usize>().ok());
    let seed = get("--seed").unwrap_or(44) as u64;
    let window = get("--window");
    let method = match cli_args::flag(&args, "--method").as_deref() {
        Some("direct") => Method::Direct,
        _ => Method::ClosedLoop,
    };
    let rig = Rig::paper();
    let base = ArmModel::from_rig(&rig, ModeSource::Table, None).unwrap();
    let (names, spec) = common::draw(seed);
    if !names.contains(&"contact_separation") {
        eprintln!("seed {seed} hides no separation ({names:?})");
        std::process::exit(2);
    }
    let (data, truth) = common::campaign_with_truth(seed, spec);
    let effects = names.iter().fold(Effects::default(), |e, n| {
        candidates::with_effect(&base, &e, n)
    });
    let true_model = candidates::build(&base, &rig, &effects, &truth.params).unwrap();
    let (est_i, _) = split_runs(&data);
    let runs: Vec<_> = est_i
        .iter()
        .map(|&i| data.runs[i].clone())
        .filter(|r| r.contact)
        .collect();
    println!(
        "seed {seed} {names:?}, {} contact runs, {}, window {}; truth: gap {:.2e} m, \
         restitution {:.3}",
        runs.len(),
        method.as_str(),
        window.map_or("whole records".to_string(), |w| format!("{w} samples")),
        truth.params["contact_gap_m"],
        truth.params["contact_restitution"]
    );
    // `--columns sensor_zeta`: the sensor's damping ratio across instead of the gap (the
    // gap at the truth): the two ways a contact loses energy at an impact.
    let (col, cols, scale): (&str, &[f64], f64) =
        match cli_args::flag(&args, "--columns").as_deref() {
            Some("sensor_zeta") => ("sensor_zeta", &SENSOR_ZETAS, 1.0),
            _ => ("contact_gap_m", &GAPS_M, 1e6),
        };
    println!("truth: sensor_zeta {:.4}", truth.params["sensor_zeta"]);
    let free = vec!["contact_gap_m".to_string()];
    print!("rows \\ {col}");
    for g in cols {
        print!(" {:>8.4}", g * scale);
    }
    println!();
    // `--rows sensor_zeta`: the sensor's damping ratio down instead of the restitution.
    let (row, rows): (&str, &[f64]) = match cli_args::flag(&args, "--rows").as_deref() {
        Some("sensor_zeta") => ("sensor_zeta", &SENSOR_ZETAS),
        _ => ("contact_restitution", &RESTITUTIONS),
    };
    for &e in rows {
        print!("{e:<20.3}");
        for &g in cols {
            let mut p = true_model.params();
            p.set(row, e).unwrap();
            p.set(col, g).unwrap();
            let m = true_model.with_params(&p).unwrap();
            let mut pr = OeProblem::new(&m, &p, &free, &runs, method).unwrap();
            if let Some(w) = window {
                pr = pr.with_window(w);
            }
            let c = 0.5 * pr.residuals_at(&p).iter().map(|v| v * v).sum::<f64>();
            print!(" {c:8.0}");
        }
        println!();
    }
}
