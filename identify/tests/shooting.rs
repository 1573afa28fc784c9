//! Multiple shooting as the estimation cost (`flexarm_identify::shooting`), against the
//! free-run fit from the same start. Each seed draws an undamped rig (modal frequencies
//! ×0.7–1.4 each, sensor stiffness ×0.5–2, as `tests/data_start.rs` draws them); both fits
//! start from the paper's rig file with the start from the data off, so the modes start up
//! to 40 % off, many basins of the free-run cost away.

mod oe_common;

use flexarm_identify::fit::{fit_campaign, FitResult, FitSettings};
use flexarm_identify::shooting::ShootingSettings;
use flexarm_simulate::rng::Rng;
use flexarm_simulate::{ArmModel, ModeSource, Rig};

const NAMES: [&str; 3] = ["mode1_hz", "mode2_hz", "sensor_stiffness_n_per_m"];
const TOL: [f64; 3] = [0.01, 0.01, 0.03];
const SEEDS: [u64; 6] = [1, 2, 3, 4, 5, 6];

fn paper() -> ArmModel {
    ArmModel::from_rig(&Rig::paper(), ModeSource::Table, None).unwrap()
}

/// The paper's rig with its two modal frequencies and its sensor stiffness drawn per seed
/// (the draw of `tests/data_start.rs`).
fn drawn_rig(seed: u64) -> Rig {
    let mut rig = Rig::paper();
    let mut rng = Rng::new(seed.wrapping_mul(0x2545_f491_4f6c_dd1d) ^ 0xda7a);
    if let Some(t) = rig.modal_table.as_mut() {
        for w in t.omega_sq.iter_mut() {
            *w *= rng.range(0.7f64.ln(), 1.4f64.ln()).exp().powi(2);
        }
    }
    if let Some(s) = rig.sensor.as_mut() {
        s.stiffness_n_per_m *= rng.range(0.5f64.ln(), 2f64.ln()).exp();
    }
    rig
}

/// Relative errors of the three frequency-setting parameters.
fn errors(fit: &FitResult, truth: &flexarm_datasets::Truth) -> [f64; 3] {
    NAMES.map(|n| fit.params.get(n).unwrap() / truth.params[n] - 1.0)
}

fn within(e: &[f64; 3]) -> bool {
    e.iter().zip(TOL).all(|(e, t)| e.abs() < t)
}

#[test]
fn shooting_reaches_the_truth_where_the_free_run_fit_does_not() {
    let plain = FitSettings {
        data_start: false,
        ..FitSettings::default()
    };
    let shoot = FitSettings {
        shooting: Some(ShootingSettings::default()),
        ..plain.clone()
    };
    let (mut n_plain, mut n_shoot) = (0, 0);
    let mut table = Vec::new();
    for seed in SEEDS {
        let rig = drawn_rig(seed);
        let (data, truth) = oe_common::campaign_with(&rig, "", seed, oe_common::recovery_runs());
        let a = fit_campaign(&paper(), &data, &plain).unwrap();
        let b = fit_campaign(&paper(), &data, &shoot).unwrap();
        let (ea, eb) = (errors(&a, &truth), errors(&b, &truth));
        n_plain += usize::from(within(&ea));
        n_shoot += usize::from(within(&eb));
        let rep = b.shooting.as_ref().expect("the shooting stage ran");
        assert!(!rep.stages.is_empty(), "seed {seed}: no stage ran");
        table.push(format!(
            "seed {seed}: plain {:+.2?} % ({:.1} s), shooting {:+.2?} % ({:.1} s, windows {:?} s)",
            ea.map(|e| 100.0 * e),
            a.elapsed_s,
            eb.map(|e| 100.0 * e),
            b.elapsed_s,
            rep.stages.iter().map(|s| s.window_s).collect::<Vec<_>>()
        ));
    }
    let table = table.join("\n");
    println!("{table}\nwithin tolerance: plain {n_plain}, shooting {n_shoot} of 6");
    assert!(n_shoot > n_plain, "{table}");
    assert!(n_shoot >= 4, "{table}");
}
