//! MCAP writer: ROS 2 CDR messages as rosbag2 encodes them (or JSON), chunked or not, with a
//! selectable compression, the `flexarm.run` metadata record, and per-topic time stamps given by
//! the caller (so jitter, drops and different rates can be produced).

use crate::atomic::write_atomic;
use crate::error::{io_err, IngestError, Place, Result};
use crate::mcap_read::{TopicMap, RUN_METADATA_NAME};
use crate::ros::{self, Encoding, MsgType};
use crate::signal::Role;
use crate::table::{Metadata, RunTable};
use std::collections::BTreeMap;
use std::path::Path;

/// Chunk compression.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum McapCompression {
    /// No compression.
    None,
    /// Zstandard.
    #[default]
    Zstd,
    /// LZ4 frames.
    Lz4,
}

/// How to write the file.
#[derive(Debug, Clone, PartialEq)]
pub struct McapWriteOptions {
    /// Message encoding of every channel.
    pub encoding: Encoding,
    /// Chunk compression (only with `chunked`).
    pub compression: McapCompression,
    /// Put messages in chunks (needed for compression and indexes).
    pub chunked: bool,
    /// Write the summary section (statistics, chunk and metadata indexes, summary offsets).
    pub summary: bool,
    /// Target uncompressed chunk size, bytes (`None`: the mcap crate's default, 1 MiB).
    pub chunk_size_bytes: Option<u64>,
}

impl Default for McapWriteOptions {
    fn default() -> Self {
        McapWriteOptions {
            encoding: Encoding::Cdr,
            compression: McapCompression::Zstd,
            chunked: true,
            summary: true,
            chunk_size_bytes: None,
        }
    }
}

/// The payload of one topic.
#[derive(Debug, Clone, PartialEq)]
pub enum TopicData {
    /// `std_msgs/msg/Float64` values.
    Float64(Vec<f64>),
    /// `std_msgs/msg/Float64MultiArray` with one element per message.
    Float64MultiArray(Vec<f64>),
    /// `sensor_msgs/msg/JointState` with one joint (an absent vector is written empty).
    JointState {
        /// `position[0]` per message.
        position: Option<Vec<f64>>,
        /// `velocity[0]` per message.
        velocity: Option<Vec<f64>>,
    },
    /// `geometry_msgs/msg/WrenchStamped` with `wrench.force.x` per message (other components 0).
    WrenchStamped(Vec<f64>),
}

impl TopicData {
    fn msg_type(&self) -> MsgType {
        match self {
            TopicData::Float64(_) => MsgType::Float64,
            TopicData::Float64MultiArray(_) => MsgType::Float64MultiArray,
            TopicData::JointState { .. } => MsgType::JointState,
            TopicData::WrenchStamped(_) => MsgType::WrenchStamped,
        }
    }

    fn len(&self) -> std::result::Result<usize, String> {
        match self {
            TopicData::Float64(v)
            | TopicData::Float64MultiArray(v)
            | TopicData::WrenchStamped(v) => Ok(v.len()),
            TopicData::JointState { position, velocity } => match (position, velocity) {
                (Some(p), Some(v)) if p.len() != v.len() => Err(format!(
                    "position has {} values, velocity {}",
                    p.len(),
                    v.len()
                )),
                (Some(p), _) => Ok(p.len()),
                (None, Some(v)) => Ok(v.len()),
                (None, None) => Err("JointState with neither position nor velocity".into()),
            },
        }
    }
}

/// One topic of the file.
#[derive(Debug, Clone, PartialEq)]
pub struct TopicSeries {
    /// Topic name.
    pub topic: String,
    /// Message time stamps, ns since the epoch: `header.stamp` for stamped types, and the
    /// log time of the others.
    pub stamps_ns: Vec<u64>,
    /// Log (receive) times, ns; `None` means equal to the stamps.
    pub log_times_ns: Option<Vec<u64>>,
    /// Payload.
    pub data: TopicData,
}

/// A run as MCAP topics plus metadata.
#[derive(Debug, Clone, PartialEq)]
pub struct McapRun {
    /// Written as the `flexarm.run` metadata record.
    pub metadata: Metadata,
    /// The topics.
    pub series: Vec<TopicSeries>,
}

/// Metadata keys the reader derives itself, so they are not copied into a written file.
const DERIVED_KEYS: [&str; 5] = [
    "start_time_unix_ns",
    "truncated",
    "segment",
    "segment_count",
    "align_",
];

impl McapRun {
    /// All signals of `table` on the table clock (`t` + `start_time_unix_ns`), on the default
    /// topics of `topics`. `tau_cmd` as `Float64`. Edit the stamps afterwards for jitter.
    pub fn from_table(
        table: &RunTable,
        start_time_unix_ns: u64,
        topics: &TopicMap,
    ) -> Result<McapRun> {
        let stamps: Vec<u64> = table
            .t()
            .iter()
            .map(|t| {
                let ns = (t - table.t()[0]) * 1e9;
                start_time_unix_ns + ns.round() as u64
            })
            .collect();
        let mut series = Vec::new();
        let col = |r: Role| table.signal(r).map(<[f64]>::to_vec);
        let mut push = |role: Role, data: TopicData| {
            series.push(TopicSeries {
                topic: topics.topic(role).to_string(),
                stamps_ns: stamps.clone(),
                log_times_ns: None,
                data,
            })
        };
        // the reader aligns every topic onto the command clock: no MCAP run without it
        let tau = col(Role::TauCmd).ok_or_else(|| IngestError::MissingSignal {
            path: "<memory>".into(),
            signal: Role::TauCmd.column().into(),
            detail: format!(
                "an MCAP run is written on the tau_cmd clock; columns present: {}",
                table.column_names().join(", ")
            ),
        })?;
        push(Role::TauCmd, TopicData::Float64(tau));
        if col(Role::Theta).is_some() || col(Role::ThetaDot).is_some() {
            push(
                Role::Theta,
                TopicData::JointState {
                    position: col(Role::Theta),
                    velocity: col(Role::ThetaDot),
                },
            );
        }
        if let Some(f) = col(Role::Force) {
            push(Role::Force, TopicData::WrenchStamped(f));
        }
        if let Some(s) = col(Role::Strain) {
            push(Role::Strain, TopicData::Float64(s));
        }
        if let Some(s) = col(Role::FD) {
            push(Role::FD, TopicData::Float64(s));
        }
        let metadata = table
            .metadata()
            .iter()
            .filter(|(k, _)| !DERIVED_KEYS.iter().any(|d| k.starts_with(d)))
            .map(|(k, v)| (k.clone(), v.clone()))
            .collect();
        Ok(McapRun { metadata, series })
    }
}

fn encode(
    ty: MsgType,
    data: &TopicData,
    i: usize,
    stamp_ns: u64,
    enc: Encoding,
) -> std::result::Result<Vec<u8>, String> {
    let stamp = ros::Time::from_ns(stamp_ns)
        .ok_or_else(|| format!("stamp {stamp_ns} ns does not fit ROS 2 Time"))?;
    let header = ros::Header {
        stamp,
        frame_id: "",
    };
    macro_rules! enc {
        ($m:expr) => {
            match enc {
                Encoding::Cdr => ros::encode_cdr(&$m),
                Encoding::Json => ros::encode_json(&$m),
            }
        };
    }
    let _ = ty;
    Ok(match data {
        TopicData::Float64(v) => enc!(ros::Float64 { data: v[i] }),
        TopicData::Float64MultiArray(v) => enc!(ros::Float64MultiArray {
            layout: ros::MultiArrayLayout {
                dim: vec![ros::MultiArrayDimension {
                    label: "",
                    size: 1,
                    stride: 1
                }],
                data_offset: 0
            },
            data: vec![v[i]],
        }),
        TopicData::JointState { position, velocity } => enc!(ros::JointState {
            header,
            name: vec!["joint"],
            position: position.as_ref().map(|p| vec![p[i]]).unwrap_or_default(),
            velocity: velocity.as_ref().map(|p| vec![p[i]]).unwrap_or_default(),
            effort: vec![],
        }),
        TopicData::WrenchStamped(v) => enc!(ros::WrenchStamped {
            header,
            wrench: ros::Wrench {
                force: ros::Vector3 {
                    x: v[i],
                    y: 0.0,
                    z: 0.0
                },
                torque: ros::Vector3::default(),
            },
        }),
    })
}

fn bad(path: &Path, place: Place, reason: impl Into<String>) -> IngestError {
    IngestError::BadConfig {
        path: path.to_path_buf(),
        place,
        reason: reason.into(),
    }
}

/// Encode a run as MCAP bytes.
pub fn mcap_bytes(run: &McapRun, opts: &McapWriteOptions, path: &Path) -> Result<Vec<u8>> {
    if !opts.chunked && opts.compression != McapCompression::None {
        return Err(bad(
            path,
            Place::Key("compression".into()),
            "compression needs chunked output",
        ));
    }
    let mut wopts = mcap::WriteOptions::new()
        .use_chunks(opts.chunked)
        .compression(match opts.compression {
            McapCompression::None => None,
            McapCompression::Zstd => Some(mcap::Compression::Zstd),
            McapCompression::Lz4 => Some(mcap::Compression::Lz4),
        })
        .profile(match opts.encoding {
            Encoding::Cdr => "ros2",
            Encoding::Json => "",
        })
        .library(concat!("flexarm-ingest/", env!("CARGO_PKG_VERSION")));
    if let Some(c) = opts.chunk_size_bytes {
        wopts = wopts.chunk_size(Some(c));
    }
    if !opts.summary {
        wopts = wopts
            .emit_summary_records(false)
            .emit_summary_offsets(false);
    }
    let mcap_err = |e: mcap::McapError| IngestError::Mcap {
        path: path.to_path_buf(),
        place: Place::File,
        cause: e,
    };
    let mut cursor = std::io::Cursor::new(Vec::new());
    {
        let mut w = wopts.create(&mut cursor).map_err(mcap_err)?;
        let (msg_enc, schema_enc) = match opts.encoding {
            Encoding::Cdr => ("cdr", "ros2msg"),
            Encoding::Json => ("json", "jsonschema"),
        };
        let mut schema_ids: BTreeMap<&'static str, u16> = BTreeMap::new();
        let mut channel_ids = Vec::with_capacity(run.series.len());
        let mut order: Vec<(u64, usize, usize)> = Vec::new();
        for (s_idx, s) in run.series.iter().enumerate() {
            let place = Place::Key(s.topic.clone());
            let n = s.data.len().map_err(|r| bad(path, place.clone(), r))?;
            if s.stamps_ns.len() != n {
                return Err(bad(
                    path,
                    place,
                    format!("{} stamps for {n} messages", s.stamps_ns.len()),
                ));
            }
            let logs = s.log_times_ns.as_ref().unwrap_or(&s.stamps_ns);
            if logs.len() != n {
                return Err(bad(
                    path,
                    place,
                    format!("{} log times for {n} messages", logs.len()),
                ));
            }
            let ty = s.data.msg_type();
            let schema_id = match schema_ids.get(ty.ros_name()) {
                Some(id) => *id,
                None => {
                    let text = match opts.encoding {
                        Encoding::Cdr => ty.ros2msg(),
                        Encoding::Json => ty.jsonschema(),
                    };
                    let id = w
                        .add_schema(ty.ros_name(), schema_enc, text.as_bytes())
                        .map_err(mcap_err)?;
                    schema_ids.insert(ty.ros_name(), id);
                    id
                }
            };
            channel_ids.push(
                w.add_channel(schema_id, &s.topic, msg_enc, &BTreeMap::new())
                    .map_err(mcap_err)?,
            );
            order.extend(logs.iter().enumerate().map(|(i, &lt)| (lt, s_idx, i)));
        }
        // a recorder writes in receive order
        order.sort_unstable();
        if !run.metadata.is_empty() {
            w.write_metadata(&mcap::records::Metadata {
                name: RUN_METADATA_NAME.into(),
                metadata: run.metadata.clone(),
            })
            .map_err(mcap_err)?;
        }
        let mut seq = vec![0u32; run.series.len()];
        for (log_time, s_idx, i) in order {
            let s = &run.series[s_idx];
            let data = encode(s.data.msg_type(), &s.data, i, s.stamps_ns[i], opts.encoding)
                .map_err(|r| bad(path, Place::Key(s.topic.clone()), r))?;
            w.write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: channel_ids[s_idx],
                    sequence: seq[s_idx],
                    log_time,
                    publish_time: log_time,
                },
                &data,
            )
            .map_err(mcap_err)?;
            seq[s_idx] = seq[s_idx].wrapping_add(1);
        }
        w.finish().map_err(mcap_err)?;
    }
    Ok(cursor.into_inner())
}

/// Write a run as an MCAP file (temp file, then rename).
pub fn write_mcap(run: &McapRun, path: &Path, opts: &McapWriteOptions) -> Result<()> {
    let bytes = mcap_bytes(run, opts, path)?;
    write_atomic(path, |w| {
        std::io::Write::write_all(w, &bytes).map_err(io_err(path, "write"))
    })
}

/// Write a run table as MCAP on the default topics, all on the table clock starting at
/// `start_time_unix_ns`.
pub fn write_table_mcap(
    table: &RunTable,
    path: &Path,
    start_time_unix_ns: u64,
    opts: &McapWriteOptions,
) -> Result<()> {
    let run = McapRun::from_table(table, start_time_unix_ns, &TopicMap::default()).map_err(
        |e| match e {
            IngestError::MissingSignal { signal, detail, .. } => IngestError::MissingSignal {
                path: path.to_path_buf(),
                signal,
                detail,
            },
            e => e,
        },
    )?;
    write_mcap(&run, path, opts)
}
