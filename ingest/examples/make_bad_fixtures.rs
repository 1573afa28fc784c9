//! Regenerates the broken MCAP fixtures in `ingest/tests/data/bad/` (the CSV ones are written
//! by hand; see `tests/data/bad/README.md`).
//!
//! `cargo run -p flexarm-ingest --example make_bad_fixtures`

use flexarm_ingest::mcap_write::{mcap_bytes, McapRun, TopicData, TopicSeries};
use flexarm_ingest::{McapWriteOptions, Metadata};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

const START: u64 = 1_760_000_000_000_000_000;
const N: usize = 20;

fn stamps() -> Vec<u64> {
    (0..N as u64).map(|i| START + i * 1_000_000).collect()
}

fn run(force: Vec<f64>, force_stamps: Vec<u64>) -> McapRun {
    let mut metadata = Metadata::new();
    metadata.insert("run_id".into(), "bad".into());
    metadata.insert("experiment".into(), "step".into());
    McapRun {
        metadata,
        series: vec![
            TopicSeries {
                topic: "/torque_command".into(),
                stamps_ns: stamps(),
                log_times_ns: None,
                data: TopicData::Float64(vec![1.0; N]),
            },
            TopicSeries {
                topic: "/tip_wrench".into(),
                stamps_ns: force_stamps,
                log_times_ns: None,
                data: TopicData::WrenchStamped(force),
            },
        ],
    }
}

fn write(dir: &Path, name: &str, bytes: &[u8]) {
    std::fs::write(dir.join(name), bytes).unwrap();
    println!("{name}: {} bytes", bytes.len());
}

fn main() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/bad");
    let opts = McapWriteOptions {
        chunk_size_bytes: Some(512),
        ..Default::default()
    };
    let p = Path::new("<fixture>");
    let good: Vec<f64> = (0..N).map(|i| i as f64 * 0.1).collect();

    let whole = mcap_bytes(&run(good.clone(), stamps()), &opts, p).unwrap();
    write(&dir, "truncated.mcap", &whole[..whole.len() * 2 / 5]);

    let mut nan = good.clone();
    nan[7] = f64::NAN;
    write(
        &dir,
        "nan_force.mcap",
        &mcap_bytes(&run(nan, stamps()), &opts, p).unwrap(),
    );

    let mut dup = stamps();
    dup[5] = dup[4];
    write(
        &dir,
        "duplicate_stamp.mcap",
        &mcap_bytes(&run(good.clone(), dup), &opts, p).unwrap(),
    );

    // received in order, but the header stamps of messages 8 and 9 are swapped
    let mut back = stamps();
    back.swap(8, 9);
    let mut r = run(good.clone(), back);
    r.series[1].log_times_ns = Some(stamps());
    write(
        &dir,
        "time_not_increasing.mcap",
        &mcap_bytes(&r, &opts, p).unwrap(),
    );

    let mut no_msgs = run(vec![], vec![]);
    no_msgs.series[0].data = TopicData::Float64(vec![1.0; N]);
    write(
        &dir,
        "no_messages.mcap",
        &mcap_bytes(&no_msgs, &opts, p).unwrap(),
    );

    let mut no_tau = run(good.clone(), stamps());
    no_tau.series.remove(0);
    write(
        &dir,
        "missing_tau_cmd.mcap",
        &mcap_bytes(&no_tau, &opts, p).unwrap(),
    );

    // /tip_wrench carrying a type the force role does not take
    let mut cursor = std::io::Cursor::new(Vec::new());
    {
        let mut w = mcap::WriteOptions::new()
            .profile("ros2")
            .create(&mut cursor)
            .unwrap();
        let f64_schema = w
            .add_schema("std_msgs/msg/Float64", "ros2msg", b"float64 data\n")
            .unwrap();
        let pose = w
            .add_schema(
                "geometry_msgs/msg/PoseStamped",
                "ros2msg",
                b"std_msgs/Header header\ngeometry_msgs/Pose pose\n",
            )
            .unwrap();
        let tau = w
            .add_channel(f64_schema, "/torque_command", "cdr", &BTreeMap::new())
            .unwrap();
        let wrench = w
            .add_channel(pose, "/tip_wrench", "cdr", &BTreeMap::new())
            .unwrap();
        for (i, t) in stamps().into_iter().enumerate() {
            let mut data = vec![0, 1, 0, 0];
            data.extend(1.0f64.to_le_bytes());
            let h = |channel_id| mcap::records::MessageHeader {
                channel_id,
                sequence: i as u32,
                log_time: t,
                publish_time: t,
            };
            w.write_to_known_channel(&h(tau), &data).unwrap();
            w.write_to_known_channel(&h(wrench), &[0, 1, 0, 0, 0, 0, 0, 0])
                .unwrap();
        }
        w.finish().unwrap();
    }
    write(&dir, "unknown_schema.mcap", &cursor.into_inner());

    // a chunk index that claims a 4 GiB chunk: must be refused, not allocated
    let mut huge = whole.clone();
    patch_chunk_index_uncompressed_size(&mut huge, 4 << 30);
    write(&dir, "huge_chunk_claim.mcap", &huge);

    // a top-level record claiming 2^40 bytes in the middle of the file
    let mut claim = whole;
    let off = first_record_offset(&claim, 0x04);
    claim[off + 1..off + 9].copy_from_slice(&(1u64 << 40).to_le_bytes());
    write(&dir, "huge_record_claim.mcap", &claim);
}

fn first_record_offset(bytes: &[u8], opcode: u8) -> usize {
    let mut off = 8;
    loop {
        let len = u64::from_le_bytes(bytes[off + 1..off + 9].try_into().unwrap()) as usize;
        if bytes[off] == opcode {
            return off;
        }
        off += 9 + len;
    }
}

/// Rewrite `uncompressed_size` of the first chunk index record in the summary.
fn patch_chunk_index_uncompressed_size(bytes: &mut [u8], size: u64) {
    let off = first_record_offset(bytes, 0x08);
    // chunk index: start(8) end(8) chunk_start_offset(8) chunk_length(8) message_index_offsets
    // (u32 byte length + entries) message_index_length(8) compression(u32 len + str)
    // compressed_size(8) uncompressed_size(8)
    let mut p = off + 9 + 32;
    let map_len = u32::from_le_bytes(bytes[p..p + 4].try_into().unwrap()) as usize;
    p += 4 + map_len + 8;
    let comp_len = u32::from_le_bytes(bytes[p..p + 4].try_into().unwrap()) as usize;
    p += 4 + comp_len + 8;
    bytes[p..p + 8].copy_from_slice(&size.to_le_bytes());
}
