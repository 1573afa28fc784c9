//! Hidden-truth sweep of the built-in `rigid` rig (issue 5, rigid joints): per seed the
//! joint inertia drawn ×0.5–2 and the friction drawn by the datasets generator, a campaign
//! of one position-loop `free_random` run and one `torque_ramp` (CSV, read back through
//! ingest), and `fit_campaign` with its defaults (inverse-dynamics least squares on the
//! stacked rows of both runs, the rigid grid, output-error LM). Prints per seed the
//! errors of the inertia, Coulomb and static friction, and how many are within 2 % / 10 %
//! (the tolerances of `tests/rigid_oe.rs`, which runs seeds 1–8).
//!
//! `cargo run -p flexarm-identify --example rigid_sweep -- [--seeds 20] [--first 1] [--starts 1]`
//!
//! `--starts N`: `FitSettings::starts` (on this rig the further starts scale the
//! inverse-dynamics start by ×0.5–1.5).

#[path = "cli_args/mod.rs"]
mod cli_args;
#[path = "../tests/oe_common/mod.rs"]
mod oe_common;

use flexarm_identify::fit::{fit_campaign, FitSettings};
use flexarm_simulate::Rig;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let get = |k: &str, d: u64| {
        cli_args::flag(&args, k)
            .and_then(|s| s.parse().ok())
            .unwrap_or(d)
    };
    let (seeds, first) = (get("--seeds", 20), get("--first", 1));
    let settings = FitSettings {
        starts: get("--starts", 1),
        ..FitSettings::default()
    };
    let nominal = oe_common::nominal(&Rig::rigid(), oe_common::RIGID_EFFECTS);
    let mut pass = 0;
    for seed in first..first + seeds {
        let (data, truth) = oe_common::rigid_campaign(seed);
        let t0 = std::time::Instant::now();
        let fit = match fit_campaign(&nominal, &data, &settings) {
            Ok(f) => f,
            Err(e) => {
                println!("seed {seed:2}: fit failed: {e}");
                continue;
            }
        };
        let rel = |n: &str| fit.params.get(n).unwrap_or(f64::NAN) / truth.params[n] - 1.0;
        let (j, c, s) = (
            rel("joint_inertia_kg_m2"),
            rel("friction_coulomb_nm"),
            rel("friction_static_nm"),
        );
        let ok = j.abs() < 0.02 && c.abs() < 0.1 && s.abs() < 0.1;
        pass += ok as usize;
        println!(
            "seed {seed:2}: J {:+6.1} %  Coulomb {:+6.1} %  static {:+6.1} %  {:.1} s  {}",
            100.0 * j,
            100.0 * c,
            100.0 * s,
            t0.elapsed().as_secs_f64(),
            if ok { "ok" } else { "MISS" }
        );
    }
    println!("{pass}/{seeds} within J 2 %, Coulomb and static 10 %");
}
