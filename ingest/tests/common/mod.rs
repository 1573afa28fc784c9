//! Shared helpers for the ingest tests: seeded random runs.
#![allow(dead_code)]

use flexarm_ingest::{Metadata, RunTable};
use std::path::Path;

/// xorshift64*: a tiny seeded generator so tests need no extra crate.
pub struct Rng(pub u64);

impl Rng {
    pub fn next_u64(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    /// Uniform in [-1, 1).
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }
}

/// A random run with every canonical signal plus one extra, `n` samples at 1 kHz.
pub fn random_run(seed: u64, n: usize) -> RunTable {
    let mut rng = Rng(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1);
    let t: Vec<f64> = (0..n).map(|i| i as f64 * 1e-3).collect();
    let mut col = |scale: f64| -> Vec<f64> { (0..n).map(|_| scale * rng.unit()).collect() };
    let signals = vec![
        ("tau_cmd".to_string(), col(2.0)),
        ("theta".to_string(), col(0.3)),
        ("theta_dot".to_string(), col(5.0)),
        ("force".to_string(), col(3.0)),
        ("strain".to_string(), col(1e-4)),
        ("f_d".to_string(), col(1.0)),
        ("motor_current_a".to_string(), col(4.0)),
    ];
    let mut meta = Metadata::new();
    meta.insert("run_id".into(), format!("rand-{seed}"));
    meta.insert("rig".into(), "paper".into());
    meta.insert("experiment".into(), "closed_loop".into());
    meta.insert("controller".into(), "explicit_force".into());
    meta.insert("contact".into(), "true".into());
    meta.insert("kf".into(), "0.03".into());
    meta.insert("kv".into(), "0.05".into());
    meta.insert("f_d".into(), "1".into());
    meta.insert("lab_note".into(), "unknown keys pass through".into());
    RunTable::new(t, signals, meta, Path::new("<test>")).unwrap()
}
pub mod mat5;
