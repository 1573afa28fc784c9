//! Write → read → compare for every format the crate writes.

mod common;

use common::random_run;
use flexarm_ingest::mcap_read::{read_mcap_bytes, McapReadOptions};
use flexarm_ingest::mcap_write::{mcap_bytes, McapRun};
use flexarm_ingest::{
    read_csv, read_ipc, read_parquet, write_csv, write_ipc, write_parquet, CsvWriteOptions,
    Encoding, McapCompression, McapWriteOptions, Role, RunTable, SignalChain, TopicMap,
};
use std::path::Path;

#[test]
fn parquet_and_ipc_read_back_identically() {
    let dir = tempfile::tempdir().unwrap();
    for seed in 1..4 {
        let run = random_run(seed, 500 + seed as usize * 37);
        let p = dir.path().join("r.parquet");
        write_parquet(&run, &p).unwrap();
        assert_eq!(read_parquet(&p).unwrap(), run, "parquet seed {seed}");
        let a = dir.path().join("r.arrow");
        write_ipc(&run, &a).unwrap();
        assert_eq!(read_ipc(&a).unwrap(), run, "ipc seed {seed}");
    }
    // no temporary files are left behind
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names.len(), 2, "{names:?}");
}

#[test]
fn csv_reads_back_bit_for_bit() {
    let dir = tempfile::tempdir().unwrap();
    for seed in 10..14 {
        let run = random_run(seed, 300);
        let p = dir.path().join("r.csv");
        write_csv(&run, &p, &CsvWriteOptions::default()).unwrap();
        let back = read_csv(&p, &SignalChain::paper()).unwrap();
        assert_eq!(back, run, "seed {seed}");
    }
}

#[test]
fn csv_raw_counts_convert_through_the_chain() {
    let dir = tempfile::tempdir().unwrap();
    let run = random_run(21, 200);
    let mut chain = SignalChain::paper();
    chain.encoder_counts_per_rev = Some(4096.0);
    let p = dir.path().join("c.csv");
    write_csv(
        &run,
        &p,
        &CsvWriteOptions {
            counts: Some(chain),
        },
    )
    .unwrap();
    let text = std::fs::read_to_string(&p).unwrap();
    assert!(
        text.contains("tau_cmd_counts")
            && text.contains("theta_counts")
            && text.contains("force_counts")
    );
    // read with the default chain: the constants in the file's metadata (incl. the encoder
    // resolution the paper does not give) are what makes it convert
    let back = read_csv(&p, &SignalChain::paper()).unwrap();
    for role in [Role::TauCmd, Role::Theta, Role::ThetaDot, Role::Force] {
        let (a, b) = (run.signal(role).unwrap(), back.signal(role).unwrap());
        for (x, y) in a.iter().zip(b) {
            assert!(
                (x - y).abs() <= 1e-12 * x.abs().max(1e-300) + 1e-15,
                "{role}: {x} vs {y}"
            );
        }
    }
    // by hand: 1000 counts of torque are 1000 * 2.44e-3 * 2.807 * 0.23 N·m
    let hand = "t,tau_cmd_counts,force_counts\n0,1000,114.15552\n0.001,0,0\n";
    let p2 = dir.path().join("h.csv");
    std::fs::write(&p2, hand).unwrap();
    let r = read_csv(&p2, &SignalChain::paper()).unwrap();
    assert!((r.signal(Role::TauCmd).unwrap()[0] - 2.44 * 2.807 * 0.23).abs() < 1e-12);
    assert!((r.signal(Role::Force).unwrap()[0] - 1.0).abs() < 1e-6);
}

fn compare_mcap(run: &RunTable, back: &RunTable, what: &str) {
    assert_eq!(back.len(), run.len(), "{what}");
    for (a, b) in run.t().iter().zip(back.t()) {
        assert!((a - b).abs() < 1e-9, "{what}: t {a} vs {b}");
    }
    for role in Role::ALL {
        assert_eq!(run.signal(role), back.signal(role), "{what}: {role}");
    }
    for k in ["run_id", "experiment", "kf", "kv", "lab_note"] {
        assert_eq!(run.metadata().get(k), back.metadata().get(k), "{what}: {k}");
    }
    assert_eq!(back.meta_f64("align_max_reach_s"), Some(0.0), "{what}");
}

#[test]
fn mcap_every_encoding_compression_chunking_and_summary() {
    let run = random_run(31, 400);
    let start = 1_700_000_000_123_456_789u64;
    for encoding in [Encoding::Cdr, Encoding::Json] {
        for (chunked, compression) in [
            (true, McapCompression::Zstd),
            (true, McapCompression::Lz4),
            (true, McapCompression::None),
            (false, McapCompression::None),
        ] {
            for summary in [true, false] {
                let opts = McapWriteOptions {
                    encoding,
                    compression,
                    chunked,
                    summary,
                    chunk_size_bytes: Some(4096),
                };
                let what = format!("{opts:?}");
                let m = McapRun::from_table(&run, start, &TopicMap::default()).unwrap();
                let bytes = mcap_bytes(&m, &opts, Path::new("<mem>")).unwrap();
                let back = read_mcap_bytes(&bytes, Path::new("<mem>"), &McapReadOptions::default())
                    .unwrap();
                assert_eq!(back.len(), 1);
                compare_mcap(&run, &back[0], &what);
                assert_eq!(
                    back[0]
                        .meta_f64("start_time_unix_ns")
                        .map(|x| x as u64 / 1000),
                    Some(start / 1000)
                );
                let info = flexarm_ingest::mcap_read::scan(
                    &bytes,
                    Path::new("<mem>"),
                    false,
                    |_, _, _| Ok(()),
                )
                .unwrap();
                assert_eq!(
                    info.indexed,
                    summary && chunked,
                    "{what}: indexed read iff summary with chunks"
                );
                assert_eq!(info.has_summary, summary, "{what}");
            }
        }
    }
}

/// Files over 1 MiB are parsed in pieces on several threads: the table and the line numbers in
/// errors must be those of a one-piece parse.
#[test]
fn large_csv_parsed_in_pieces_keeps_order_and_line_numbers() {
    let dir = tempfile::tempdir().unwrap();
    let run = random_run(41, 30_000);
    let p = dir.path().join("big.csv");
    write_csv(&run, &p, &CsvWriteOptions::default()).unwrap();
    assert!(std::fs::metadata(&p).unwrap().len() > 2 << 20);
    assert_eq!(read_csv(&p, &SignalChain::paper()).unwrap(), run);
    let text = std::fs::read_to_string(&p).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    for target in [lines.len() / 3, lines.len() / 2 + 7, lines.len() - 1] {
        let mut l = lines.clone();
        let bad = l[target].replacen(',', ",x", 1);
        l[target] = &bad;
        let q = dir.path().join("bad.csv");
        std::fs::write(&q, l.join("\n")).unwrap();
        let e = read_csv(&q, &SignalChain::paper()).unwrap_err();
        assert!(
            e.to_string().contains(&format!("line {},", target + 1)),
            "{target}: {e}"
        );
    }
}
