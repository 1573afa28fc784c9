//! A bounded mutation fuzzer for the CSV and MCAP readers (stable Rust, no extra crates).
//!
//! `cargo run -p flexarm-ingest --release --example fuzz -- --seconds 60 [--seed N]`
//!
//! Seeds: every committed fixture (`tests/data/**`) plus freshly written runs (CSV in SI and
//! raw counts; MCAP in CDR and JSON, chunked or not, zstd/lz4/none, with and without summary).
//! Mutations: bit flips, random bytes, inserted/deleted/duplicated ranges, truncation, and
//! length fields overwritten with boundary values (0, 1, 2^31, 2^32-1, 2^40, u64::MAX).
//! Each input goes through `parse_csv`, a source profile, and `read_mcap_bytes` (with and
//! without `allow_truncated`) inside `catch_unwind`. A panic is a bug: the input is saved under
//! `target/fuzz-findings/` and counted. Peak memory (VmHWM) is checked against a bound of
//! 512 MiB, well above what any seed needs: an input that makes the reader allocate for what a
//! file *claims* rather than what it holds would cross it.

use flexarm_ingest::csv::parse_csv;
use flexarm_ingest::mcap_read::{read_mcap_bytes, McapReadOptions};
use flexarm_ingest::mcap_write::{mcap_bytes, McapRun};
use flexarm_ingest::{
    CsvWriteOptions, Encoding, McapCompression, McapWriteOptions, Metadata, RunTable, SignalChain,
    SourceProfile, TopicMap,
};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn below(&mut self, n: usize) -> usize {
        if n == 0 {
            0
        } else {
            (self.next() % n as u64) as usize
        }
    }
}

fn seeds(dir: &Path) -> Vec<(bool, Vec<u8>)> {
    let mut out = Vec::new();
    for sub in ["tests/data/bad", "tests/data/interop"] {
        for e in std::fs::read_dir(dir.join(sub)).unwrap() {
            let p = e.unwrap().path();
            let ext = p.extension().and_then(|e| e.to_str()).unwrap_or("");
            if ext == "csv" || ext == "mcap" {
                out.push((ext == "mcap", std::fs::read(&p).unwrap()));
            }
        }
    }
    let n = 200;
    let t: Vec<f64> = (0..n).map(|i| i as f64 * 1e-3).collect();
    let w = |k: f64| -> Vec<f64> { t.iter().map(|t| (k * t).sin()).collect() };
    let mut meta = Metadata::new();
    meta.insert("run_id".into(), "fuzz".into());
    meta.insert("contact".into(), "true".into());
    let run = RunTable::new(
        t.clone(),
        vec![
            ("tau_cmd".into(), w(3.0)),
            ("theta".into(), w(5.0)),
            ("theta_dot".into(), w(7.0)),
            ("force".into(), w(11.0)),
        ],
        meta,
        Path::new("<fuzz>"),
    )
    .unwrap();
    let tmp = std::env::temp_dir().join(format!("flexarm-fuzz-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).unwrap();
    let mut chain = SignalChain::paper();
    chain.encoder_counts_per_rev = Some(2000.0);
    for (i, counts) in [None, Some(chain)].into_iter().enumerate() {
        let p = tmp.join(format!("s{i}.csv"));
        flexarm_ingest::write_csv(&run, &p, &CsvWriteOptions { counts }).unwrap();
        out.push((false, std::fs::read(&p).unwrap()));
    }
    let _ = std::fs::remove_dir_all(&tmp);
    let m = McapRun::from_table(&run, 1_700_000_000_000_000_000, &TopicMap::default()).unwrap();
    for encoding in [Encoding::Cdr, Encoding::Json] {
        for (chunked, compression) in [
            (true, McapCompression::Zstd),
            (true, McapCompression::Lz4),
            (true, McapCompression::None),
            (false, McapCompression::None),
        ] {
            for summary in [true, false] {
                let o = McapWriteOptions {
                    encoding,
                    compression,
                    chunked,
                    summary,
                    chunk_size_bytes: Some(2048),
                };
                out.push((true, mcap_bytes(&m, &o, Path::new("<fuzz>")).unwrap()));
            }
        }
    }
    out
}

const BOUNDARY: [u64; 8] = [
    0,
    1,
    7,
    1 << 31,
    (1 << 32) - 1,
    1 << 40,
    u64::MAX - 8,
    u64::MAX,
];

fn mutate(rng: &mut Rng, input: &[u8], pool: &[(bool, Vec<u8>)]) -> Vec<u8> {
    let mut b = input.to_vec();
    for _ in 0..1 + rng.below(4) {
        let len = b.len();
        match rng.below(9) {
            0 if len > 0 => {
                let i = rng.below(len);
                b[i] ^= 1 << rng.below(8);
            }
            1 if len > 0 => {
                let i = rng.below(len);
                b[i] = rng.next() as u8;
            }
            2 => {
                let i = rng.below(len + 1);
                let k = 1 + rng.below(16);
                let ins: Vec<u8> = (0..k).map(|_| rng.next() as u8).collect();
                b.splice(i..i, ins);
            }
            3 if len > 0 => {
                let i = rng.below(len);
                let k = 1 + rng.below((len - i).min(64));
                b.drain(i..i + k);
            }
            4 if len > 0 => {
                let i = rng.below(len);
                let k = 1 + rng.below((len - i).min(256));
                let dup = b[i..i + k].to_vec();
                let j = rng.below(len + 1);
                b.splice(j..j, dup);
            }
            5 => b.truncate(rng.below(len + 1)),
            6 if len >= 8 => {
                let i = rng.below(len - 7);
                let v = BOUNDARY[rng.below(BOUNDARY.len())];
                b[i..i + 8].copy_from_slice(&v.to_le_bytes());
            }
            7 if len >= 4 => {
                let i = rng.below(len - 3);
                let v = BOUNDARY[rng.below(BOUNDARY.len())] as u32;
                b[i..i + 4].copy_from_slice(&v.to_le_bytes());
            }
            8 => {
                // splice in a piece of another seed
                let (_, other) = &pool[rng.below(pool.len())];
                if !other.is_empty() {
                    let i = rng.below(other.len());
                    let k = 1 + rng.below((other.len() - i).min(512));
                    let j = rng.below(len + 1);
                    b.splice(j..j, other[i..i + k].iter().copied());
                }
            }
            _ => {}
        }
    }
    b
}

fn peak_rss_bytes() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1)?.parse::<u64>().ok())
        })
        .map(|kb| kb * 1024)
        .unwrap_or(0)
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let arg = |k: &str, d: u64| {
        args.iter()
            .position(|a| a == k)
            .and_then(|i| args.get(i + 1)?.parse().ok())
            .unwrap_or(d)
    };
    let seconds = arg("--seconds", 60);
    let mut rng = Rng(arg("--seed", 0x5eed) | 1);
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let findings = dir.join("../target/fuzz-findings");
    let pool = seeds(&dir);
    let profile = SourceProfile::load(&dir.join("profiles/krauss-slfr.toml")).unwrap();
    let chain = SignalChain::paper();
    let strict = McapReadOptions::default();
    let lenient = McapReadOptions {
        allow_truncated: true,
        split_gaps: true,
        ..Default::default()
    };
    std::panic::set_hook(Box::new(|_| {}));
    let start = Instant::now();
    let (mut runs, mut ok, mut panics) = (0u64, 0u64, 0u64);
    let mem_limit = 512u64 << 20;
    let mut mem_flagged = false;
    while start.elapsed() < Duration::from_secs(seconds) {
        let (is_mcap, base) = &pool[rng.below(pool.len())];
        let input = mutate(&mut rng, base, &pool);
        let path = Path::new("<fuzz>");
        let r = catch_unwind(AssertUnwindSafe(|| {
            let mut good = 0;
            if *is_mcap {
                good += read_mcap_bytes(&input, path, &strict).is_ok() as u64;
                good += read_mcap_bytes(&input, path, &lenient).is_ok() as u64;
            } else {
                good += parse_csv(&input, path, &chain).is_ok() as u64;
                good += profile.read_bytes(&input, path, &chain).is_ok() as u64;
            }
            good
        }));
        runs += 1;
        match r {
            Ok(g) => ok += g,
            Err(_) => {
                panics += 1;
                std::fs::create_dir_all(&findings).unwrap();
                let f = findings.join(format!(
                    "panic-{runs}.{}",
                    if *is_mcap { "mcap" } else { "csv" }
                ));
                std::fs::write(&f, &input).unwrap();
                eprintln!("PANIC on input saved as {}", f.display());
            }
        }
        if runs % 32 == 0 && !mem_flagged && peak_rss_bytes() > mem_limit {
            mem_flagged = true;
            std::fs::create_dir_all(&findings).unwrap();
            let f = findings.join(format!(
                "memory-{runs}.{}",
                if *is_mcap { "mcap" } else { "csv" }
            ));
            std::fs::write(&f, &input).unwrap();
            eprintln!(
                "MEMORY: peak RSS above {mem_limit} bytes near input saved as {}",
                f.display()
            );
        }
    }
    println!(
        "fuzz: {runs} inputs in {:.1} s ({} seeds), {ok} reads accepted, {panics} panics, peak RSS {:.1} MiB (limit {} MiB){}",
        start.elapsed().as_secs_f64(),
        pool.len(),
        peak_rss_bytes() as f64 / (1 << 20) as f64,
        mem_limit >> 20,
        if mem_flagged { ", MEMORY LIMIT CROSSED" } else { "" }
    );
    if panics > 0 || mem_flagged {
        std::process::exit(1);
    }
}
