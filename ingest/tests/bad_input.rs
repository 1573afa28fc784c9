//! Every case of the spec's "Bad input" list, each with its committed broken file: a clear
//! error that names the file and the place, never a panic, never a partial table.

use flexarm_ingest::{read_run, IngestError, ReadOptions};
use std::path::PathBuf;

fn bad(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/bad")
        .join(name)
}

/// Read `name`, expect an error matching `pat` whose message names the file and contains
/// every one of `places`.
macro_rules! case {
    ($test:ident, $name:expr, $pat:pat, [$($place:expr),*]) => {
        #[test]
        fn $test() {
            let path = bad($name);
            let err = read_run(&path, &ReadOptions::default()).expect_err("must be refused");
            assert!(matches!(err, $pat), "{}: wrong error {err:?}", $name);
            let msg = err.to_string();
            assert!(msg.contains(&path.display().to_string()), "names the file: {msg}");
            $(assert!(msg.contains($place), "names `{}`: {msg}", $place);)*
        }
    };
}

case!(
    empty_csv,
    "empty.csv",
    IngestError::Empty { .. },
    ["empty file"]
);
case!(
    empty_mcap,
    "empty.mcap",
    IngestError::Empty { .. },
    ["empty file"]
);
case!(
    missing_t,
    "missing_t.csv",
    IngestError::MissingSignal { .. },
    ["`t`", "line 3"]
);
case!(
    missing_tau_cmd_csv,
    "missing_tau_cmd.csv",
    IngestError::MissingSignal { .. },
    ["`tau_cmd`", "line 3"]
);
case!(
    missing_tau_cmd_mcap,
    "missing_tau_cmd.mcap",
    IngestError::NoMessages { .. },
    ["/torque_command", "tau_cmd", "/tip_wrench"]
);
case!(
    non_numeric,
    "non_numeric.csv",
    IngestError::NonNumeric { .. },
    ["line 5", "column `force`", "`abc`"]
);
case!(
    nan_csv,
    "nan.csv",
    IngestError::NonFinite { .. },
    ["line 6", "column `theta`", "NaN"]
);
case!(
    nan_mcap,
    "nan_force.mcap",
    IngestError::NonFinite { .. },
    ["topic `/tip_wrench`", "message 7", "NaN"]
);
case!(
    infinite,
    "infinite.csv",
    IngestError::NonFinite { .. },
    ["line 6", "column `tau_cmd`", "inf"]
);
case!(
    time_backwards_csv,
    "time_not_increasing.csv",
    IngestError::NonMonotonicTime { .. },
    ["line 7", "backwards"]
);
case!(
    time_backwards_mcap,
    "time_not_increasing.mcap",
    IngestError::NonMonotonicTime { .. },
    ["topic `/tip_wrench`", "message 9"]
);
case!(
    duplicate_csv,
    "duplicate_timestamp.csv",
    IngestError::DuplicateTimestamp { .. },
    ["line 7", "duplicated"]
);
case!(
    duplicate_mcap,
    "duplicate_stamp.mcap",
    IngestError::DuplicateTimestamp { .. },
    ["topic `/tip_wrench`", "message 5"]
);
case!(
    truncated,
    "truncated.mcap",
    IngestError::Truncated { .. },
    [
        "truncated",
        "record 12",
        "1601 of 1629 bytes",
        "--allow-truncated"
    ]
);
case!(
    unknown_schema,
    "unknown_schema.mcap",
    IngestError::UnknownSchema { .. },
    ["`/tip_wrench`", "PoseStamped", "WrenchStamped"]
);
case!(
    no_messages,
    "no_messages.mcap",
    IngestError::NoMessages { .. },
    ["`/tip_wrench`", "no messages"]
);
case!(
    ragged_row,
    "ragged_row.csv",
    IngestError::RaggedRow { .. },
    ["line 5", "3 cells"]
);
case!(
    bad_metadata,
    "bad_metadata.csv",
    IngestError::BadMetadata { .. },
    ["line 3", "`maybe`", "bool"]
);
case!(
    counts_without_encoder,
    "counts_without_encoder.csv",
    IngestError::MissingConstant { .. },
    ["theta_counts", "encoder_counts_per_rev"]
);
case!(
    huge_chunk_claim,
    "huge_chunk_claim.mcap",
    IngestError::TooLarge { .. },
    ["4294967296", "chunk"]
);
case!(
    huge_record_claim,
    "huge_record_claim.mcap",
    IngestError::Truncated { .. },
    ["needs 1099511627785 bytes"]
);

#[test]
fn truncated_mcap_reads_its_intact_part_when_asked() {
    let mut opts = ReadOptions::default();
    opts.mcap.allow_truncated = true;
    let run = read_run(&bad("truncated.mcap"), &opts).unwrap();
    assert_eq!(run.metadata()["truncated"], "true");
    assert!(!run.is_empty() && run.len() < 20, "{}", run.len());
}

/// Found by `examples/fuzz.rs`: a record inside an uncompressed chunk claiming more bytes
/// than the chunk has left made the mcap crate's linear reader overflow a subtraction (a panic
/// in debug builds). Now refused before the crate sees it.
#[test]
fn fuzz_finding_uncompressed_chunk_overrun() {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/fuzz/uncompressed_chunk_overrun.mcap");
    for allow_truncated in [false, true] {
        let mut opts = ReadOptions::default();
        opts.mcap.allow_truncated = allow_truncated;
        match read_run(&path, &opts) {
            Err(IngestError::Mcap {
                cause: mcap::McapError::UnexpectedEoc,
                place,
                ..
            }) => assert!(matches!(place, flexarm_ingest::Place::Record { .. })),
            other => panic!("{other:?}"),
        }
    }
}
