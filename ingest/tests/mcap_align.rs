//! MCAP runs with jitter, different rates, dropped messages, truncation and remapped topics.

mod common;

use common::{random_run, Rng};
use flexarm_ingest::mcap_read::{read_mcap_bytes, McapReadOptions};
use flexarm_ingest::mcap_write::{mcap_bytes, McapRun, TopicData};
use flexarm_ingest::{IngestError, McapWriteOptions, Role, TopicMap};
use std::path::Path;

const START: u64 = 1_750_000_000_000_000_000;

fn mem() -> &'static Path {
    Path::new("<mem>")
}

/// Force at 500 Hz, joint states with ±200 µs jitter: every aligned value must be the value of
/// the sample nearest in time (computed here by brute force), and the reported reach the
/// largest such distance.
#[test]
fn jitter_and_half_rate_align_to_nearest_measured_sample() {
    for seed in 1..6u64 {
        let run = random_run(seed, 600);
        let mut m = McapRun::from_table(&run, START, &TopicMap::default()).unwrap();
        let mut rng = Rng(seed * 7 + 1);
        for s in &mut m.series {
            match &mut s.data {
                TopicData::JointState { .. } => {
                    for st in &mut s.stamps_ns {
                        *st = (*st as i64 + (rng.unit() * 200_000.0) as i64) as u64;
                    }
                }
                TopicData::WrenchStamped(v) => {
                    let keep: Vec<usize> = (0..v.len()).step_by(2).collect();
                    *v = keep.iter().map(|&i| v[i]).collect();
                    s.stamps_ns = keep.iter().map(|&i| s.stamps_ns[i] + 50_000).collect();
                }
                _ => {}
            }
        }
        let bytes = mcap_bytes(&m, &McapWriteOptions::default(), mem()).unwrap();
        let back = read_mcap_bytes(&bytes, mem(), &McapReadOptions::default()).unwrap();
        let back = &back[0];
        assert_eq!(back.len(), run.len());
        let clock: Vec<u64> = m.series[0].stamps_ns.clone();
        let mut max_reach = 0u64;
        for s in &m.series[1..] {
            let (role, values): (Role, &Vec<f64>) = match &s.data {
                TopicData::JointState {
                    position: Some(p), ..
                } => (Role::Theta, p),
                TopicData::WrenchStamped(v) => (Role::Force, v),
                TopicData::Float64(v) if s.topic == "/link_strain" => (Role::Strain, v),
                TopicData::Float64(v) => (Role::FD, v),
                _ => unreachable!(),
            };
            let got = back.signal(role).unwrap();
            for (i, &c) in clock.iter().enumerate() {
                let (k, d) = s
                    .stamps_ns
                    .iter()
                    .enumerate()
                    .map(|(k, &st)| (k, st.abs_diff(c)))
                    .min_by_key(|&(k, d)| (d, k))
                    .unwrap();
                max_reach = max_reach.max(d);
                assert_eq!(got[i], values[k], "seed {seed} {role} at {i}");
            }
        }
        let reported = back.meta_f64("align_max_reach_s").unwrap();
        assert!(
            (reported - max_reach as f64 * 1e-9).abs() < 1e-12,
            "{reported} vs {max_reach}"
        );
        assert!(
            reported > 0.5e-3,
            "half-rate force must reach about a period: {reported}"
        );
    }
}

fn with_force_drop(seed: u64, from: usize, count: usize) -> Vec<u8> {
    let run = random_run(seed, 300);
    let mut m = McapRun::from_table(&run, START, &TopicMap::default()).unwrap();
    for s in &mut m.series {
        if let TopicData::WrenchStamped(v) = &mut s.data {
            v.drain(from..from + count);
            s.stamps_ns.drain(from..from + count);
        }
    }
    mcap_bytes(&m, &McapWriteOptions::default(), mem()).unwrap()
}

#[test]
fn a_gap_is_refused_or_split_never_filled() {
    // one lost message is within the default tolerance (1.5 periods)
    let ok = read_mcap_bytes(
        &with_force_drop(3, 100, 1),
        mem(),
        &McapReadOptions::default(),
    )
    .unwrap();
    assert_eq!(ok.len(), 1);
    assert!((ok[0].meta_f64("align_max_reach_s").unwrap() - 1e-3).abs() < 1e-9);
    // five lost in a row is a gap
    let bytes = with_force_drop(3, 100, 5);
    match read_mcap_bytes(&bytes, mem(), &McapReadOptions::default()) {
        Err(IngestError::AlignmentGap {
            signal,
            t_s,
            reach_s,
            ..
        }) => {
            assert!(signal.starts_with("force"), "{signal}");
            assert!((t_s - 0.101).abs() < 1e-9, "first bad instant: {t_s}");
            assert!(reach_s > 1.5e-3);
        }
        other => panic!("expected a gap error, got {other:?}"),
    }
    let split = read_mcap_bytes(
        &bytes,
        mem(),
        &McapReadOptions {
            split_gaps: true,
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(split.len(), 2);
    // instants 101..=103 have no force within 1.5 ms: they are dropped, not filled
    assert_eq!(split[0].len() + split[1].len(), 300 - 3);
    assert_eq!(split[1].t()[0], 0.0);
    assert_eq!(split[1].run_id(), Some("rand-3-seg2"));
}

#[test]
fn truncation_is_refused_with_intact_size_or_read_up_to_it() {
    let run = random_run(5, 2000);
    let m = McapRun::from_table(&run, START, &TopicMap::default()).unwrap();
    let opts = McapWriteOptions {
        chunk_size_bytes: Some(8192),
        ..Default::default()
    };
    let bytes = mcap_bytes(&m, &opts, mem()).unwrap();
    let cut = &bytes[..bytes.len() * 2 / 3];
    match read_mcap_bytes(cut, mem(), &McapReadOptions::default()) {
        Err(e @ IngestError::Truncated { .. }) => {
            let msg = e.to_string();
            assert!(
                msg.contains("truncated")
                    && msg.contains("intact")
                    && msg.contains("--allow-truncated"),
                "{msg}"
            );
            if let IngestError::Truncated {
                intact_bytes,
                file_bytes,
                ..
            } = e
            {
                assert!(intact_bytes > 0 && intact_bytes < file_bytes);
            }
        }
        other => panic!("{other:?}"),
    }
    let back = read_mcap_bytes(
        cut,
        mem(),
        &McapReadOptions {
            allow_truncated: true,
            ..Default::default()
        },
    )
    .unwrap();
    let b = &back[0];
    assert_eq!(
        b.metadata().get("truncated").map(String::as_str),
        Some("true")
    );
    assert!(b.len() > 100 && b.len() < run.len(), "{}", b.len());
    // the intact part is exactly the beginning of the run (minus a possibly ragged tail
    // where the last chunk held tau_cmd but not yet the other topics)
    assert_eq!(
        &run.signal(Role::TauCmd).unwrap()[..b.len()],
        b.signal(Role::TauCmd).unwrap()
    );
    assert_eq!(
        &run.signal(Role::Force).unwrap()[..b.len()],
        b.signal(Role::Force).unwrap()
    );
    // every cut point: an error or a clean prefix, never a panic
    for n in (0..bytes.len()).step_by(97) {
        let r = read_mcap_bytes(&bytes[..n], mem(), &McapReadOptions::default());
        assert!(r.is_err(), "cut at {n} must be refused");
    }
}

#[test]
fn remapped_topics_and_unknown_schema() {
    let run = random_run(8, 100);
    let mut topics = TopicMap::default();
    topics.set(Role::Force, "/ft_sensor/wrench");
    let m = McapRun::from_table(&run, START, &topics).unwrap();
    let bytes = mcap_bytes(&m, &McapWriteOptions::default(), mem()).unwrap();
    // with default topics the force is simply absent
    let plain = read_mcap_bytes(&bytes, mem(), &McapReadOptions::default()).unwrap();
    assert!(plain[0].signal(Role::Force).is_none());
    let remapped = read_mcap_bytes(
        &bytes,
        mem(),
        &McapReadOptions {
            topics: topics.clone(),
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(remapped[0].signal(Role::Force), run.signal(Role::Force));
    // mapping force onto a Float64 topic is an unknown schema for that role
    let mut wrong = TopicMap::default();
    wrong.set(Role::Force, "/link_strain");
    match read_mcap_bytes(
        &bytes,
        mem(),
        &McapReadOptions {
            topics: wrong,
            ..Default::default()
        },
    ) {
        Err(IngestError::UnknownSchema { topic, found, .. }) => {
            assert_eq!(topic, "/link_strain");
            assert_eq!(found.schema_name, "std_msgs/msg/Float64");
        }
        other => panic!("{other:?}"),
    }
    // a named topic that is not there
    let mut missing = TopicMap::default();
    missing.set(Role::Force, "/nope");
    let e = read_mcap_bytes(
        &bytes,
        mem(),
        &McapReadOptions {
            topics: missing,
            ..Default::default()
        },
    )
    .unwrap_err();
    assert!(matches!(e, IngestError::NoMessages { .. }), "{e}");
    assert!(
        e.to_string().contains("/ft_sensor/wrench"),
        "lists the topics present: {e}"
    );
}
