//! MCAP runs: chunked or not, zstd/lz4/none, with or without summary (indexed read through the
//! summary when it has chunk indexes, linear read otherwise), truncation detection.
//!
//! Memory: the file is read once into memory (bounded by its size). Every length the file
//! claims is checked against the file size before anything is allocated for it, and
//! decompressed records and chunks are capped ([`MAX_RECORD_BYTES`], [`MAX_CHUNK_BYTES`]): the
//! mcap crate's indexed reader allocates a chunk's claimed `uncompressed_size` up front, and its
//! linear reader reserves a record's claimed length, so both claims are checked here first.

use crate::align::{self, Series};
use crate::error::{io_err, IngestError, Place, Result};
use crate::ros::{self, Encoding, MsgType};
use crate::signal::Role;
use crate::table::{Metadata, RunTable, SignalRule};
use mcap::records::{op, Record};
use mcap::sans_io::indexed_reader::{
    IndexedReadEvent, IndexedReader, IndexedReaderOptions, ReadOrder,
};
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};
use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::path::Path;

/// Largest single record (inside or outside a chunk) this reader accepts, bytes.
pub const MAX_RECORD_BYTES: u64 = 64 << 20;
/// Largest decompressed chunk this reader accepts, bytes.
pub const MAX_CHUNK_BYTES: u64 = 256 << 20;
/// Name of the metadata record holding the run metadata.
pub const RUN_METADATA_NAME: &str = "flexarm.run";
const FOOTER_LEN: u64 = 8 + 8 + 4;

/// Which topic carries each role.
#[derive(Debug, Clone, PartialEq)]
pub struct TopicMap {
    topics: BTreeMap<Role, String>,
    explicit: BTreeSet<Role>,
}

impl Default for TopicMap {
    fn default() -> Self {
        TopicMap {
            topics: Role::ALL
                .into_iter()
                .map(|r| (r, r.default_topic().to_string()))
                .collect(),
            explicit: BTreeSet::new(),
        }
    }
}

impl TopicMap {
    /// Remap a role to a topic. Remapping `theta` also moves `theta_dot` unless that was
    /// remapped too (both come from the same JointState).
    pub fn set(&mut self, role: Role, topic: impl Into<String>) {
        let topic = topic.into();
        if role == Role::Theta && !self.explicit.contains(&Role::ThetaDot) {
            self.topics.insert(Role::ThetaDot, topic.clone());
        }
        self.topics.insert(role, topic);
        self.explicit.insert(role);
    }

    /// Parse `role=/topic` (as given to `--topic`).
    pub fn parse_assignment(s: &str) -> std::result::Result<(Role, String), String> {
        let (r, t) = s
            .split_once('=')
            .ok_or_else(|| format!("`{s}`: expected ROLE=/topic, e.g. force=/ft/wrench"))?;
        let role = Role::from_column(r.trim()).ok_or_else(|| {
            format!(
                "`{r}` is not a role (one of {})",
                Role::ALL.map(|r| r.column()).join(", ")
            )
        })?;
        let t = t.trim();
        if t.is_empty() {
            return Err(format!("`{s}`: empty topic"));
        }
        Ok((role, t.to_string()))
    }

    /// Topic of a role.
    pub fn topic(&self, role: Role) -> &str {
        &self.topics[&role]
    }

    /// Whether the user named this role's topic.
    pub fn is_explicit(&self, role: Role) -> bool {
        self.explicit.contains(&role)
    }

    /// Roles carried by a topic.
    pub fn roles_for(&self, topic: &str) -> Vec<Role> {
        self.topics
            .iter()
            .filter(|(_, t)| *t == topic)
            .map(|(r, _)| *r)
            .collect()
    }
}

/// Options for reading an MCAP run.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct McapReadOptions {
    /// Role → topic.
    pub topics: TopicMap,
    /// Read a truncated file up to its last whole record (metadata `truncated: true`).
    pub allow_truncated: bool,
    /// Largest reach allowed when aligning onto the command clock, seconds
    /// (default: 1.5 command periods, so a signal at half the command rate, or one lost
    /// message, or two in a row, still align; three lost in a row do not).
    pub gap_tolerance_s: Option<f64>,
    /// Split the run at gaps instead of refusing it.
    pub split_gaps: bool,
}

/// What the top-level walk found about the file's integrity.
#[derive(Debug, Clone, PartialEq)]
pub struct Integrity {
    /// File size, bytes.
    pub file_bytes: u64,
    /// Bytes of whole records from the start.
    pub intact_bytes: u64,
    /// Whole top-level records.
    pub intact_records: usize,
    /// The first incomplete record: place, bytes needed, bytes left. `None` for a whole file.
    pub cut: Option<(Place, u64, u64)>,
    /// Whole chunk records.
    pub chunks: usize,
    /// Compression names of those chunks (`""` for none).
    pub compressions: BTreeSet<String>,
}

impl Integrity {
    fn error(&self, path: &Path) -> Option<IngestError> {
        let (place, needed, available) = self.cut.clone()?;
        Some(IngestError::Truncated {
            path: path.to_path_buf(),
            place,
            needed_bytes: needed,
            available_bytes: available,
            intact_bytes: self.intact_bytes,
            file_bytes: self.file_bytes,
            intact_records: self.intact_records,
        })
    }
}

fn mcap_err(path: &Path, place: Place) -> impl FnOnce(mcap::McapError) -> IngestError + '_ {
    move |source| IngestError::Mcap {
        path: path.to_path_buf(),
        place,
        cause: source,
    }
}

/// Walk the top-level records by their length fields (no decoding) to find where the file
/// stops being whole.
pub fn check_integrity(bytes: &[u8], path: &Path) -> Result<Integrity> {
    let file_bytes = bytes.len() as u64;
    if bytes.is_empty() {
        return Err(IngestError::Empty {
            path: path.to_path_buf(),
            what: "no bytes".into(),
        });
    }
    let magic = mcap::MAGIC;
    if bytes.len() < magic.len() {
        if magic.starts_with(bytes) {
            return Ok(Integrity {
                file_bytes,
                intact_bytes: 0,
                intact_records: 0,
                chunks: 0,
                compressions: BTreeSet::new(),
                cut: Some((
                    Place::Record {
                        index: 0,
                        offset: 0,
                    },
                    magic.len() as u64,
                    file_bytes,
                )),
            });
        }
        return Err(not_mcap(path));
    }
    if &bytes[..magic.len()] != magic {
        return Err(not_mcap(path));
    }
    let mut off = magic.len() as u64;
    let mut index = 0usize;
    let mut chunks = 0usize;
    let mut compressions = BTreeSet::new();
    loop {
        let place = Place::Record { index, offset: off };
        let left = file_bytes - off;
        if left == 0 {
            // ran out between records without a footer
            return Ok(Integrity {
                file_bytes,
                intact_bytes: off,
                intact_records: index,
                chunks,
                compressions: compressions.clone(),
                cut: Some((place, 1 + 8 + FOOTER_LEN + magic.len() as u64, 0)),
            });
        }
        if left < 9 {
            return Ok(Integrity {
                file_bytes,
                intact_bytes: off,
                intact_records: index,
                chunks,
                compressions: compressions.clone(),
                cut: Some((place, 9, left)),
            });
        }
        let o = off as usize;
        let opcode = bytes[o];
        let len = u64::from_le_bytes(bytes[o + 1..o + 9].try_into().expect("8 bytes"));
        let need = 9u64.saturating_add(len);
        if need > left {
            return Ok(Integrity {
                file_bytes,
                intact_bytes: off,
                intact_records: index,
                chunks,
                compressions: compressions.clone(),
                cut: Some((place, need, left)),
            });
        }
        if opcode == op::CHUNK && len >= 32 {
            // start(8) end(8) uncompressed_size(8) crc(4) compression(u32 length + text)
            let c = o + 9 + 28;
            let clen = u32::from_le_bytes(bytes[c..c + 4].try_into().expect("4 bytes")) as u64;
            if 32 + clen <= len {
                let name = &bytes[c + 4..c + 4 + clen as usize];
                compressions.insert(String::from_utf8_lossy(name).into_owned());
                if name.is_empty() {
                    check_uncompressed_chunk(&bytes[o + 9..o + 9 + len as usize], path, &place)?;
                }
            }
            chunks += 1;
        }
        off += need;
        index += 1;
        if opcode == op::FOOTER {
            let left = file_bytes - off;
            if left < magic.len() as u64 {
                return Ok(Integrity {
                    file_bytes,
                    intact_bytes: off,
                    intact_records: index,
                    chunks,
                    compressions,
                    cut: Some((
                        Place::Record { index, offset: off },
                        magic.len() as u64,
                        left,
                    )),
                });
            }
            return Ok(Integrity {
                file_bytes,
                intact_bytes: file_bytes,
                intact_records: index,
                chunks,
                compressions,
                cut: None,
            });
        }
    }
}

/// The records inside an uncompressed chunk must end where the chunk's records end. The mcap
/// crate (0.26) subtracts each record's length from the bytes left in such a chunk without a
/// check: a record claiming more than is left overflows (a panic in debug builds, a wrapped
/// count and a misread in release). Found by `examples/fuzz.rs`; checked here first.
fn check_uncompressed_chunk(body: &[u8], path: &Path, place: &Place) -> Result<()> {
    let eoc = || IngestError::Mcap {
        path: path.to_path_buf(),
        place: place.clone(),
        cause: mcap::McapError::UnexpectedEoc,
    };
    // start(8) end(8) uncompressed_size(8) crc(4) compression(u32 + 0 bytes) compressed_size(8)
    let Some(size) = body.get(32..40) else {
        return Ok(()); // malformed header: the mcap crate reports it
    };
    let records_len = u64::from_le_bytes(size.try_into().expect("8 bytes"));
    let records = &body[40..];
    if records_len > records.len() as u64 {
        return Ok(()); // reported by the mcap crate as a bad chunk length
    }
    let records = &records[..records_len as usize];
    let mut o = 0usize;
    while o < records.len() {
        if records.len() - o < 9 {
            return Err(eoc());
        }
        let len = u64::from_le_bytes(records[o + 1..o + 9].try_into().expect("8 bytes"));
        if len > (records.len() - o - 9) as u64 {
            return Err(eoc());
        }
        o += 9 + len as usize;
    }
    Ok(())
}

fn not_mcap(path: &Path) -> IngestError {
    IngestError::UnknownFormat {
        path: path.to_path_buf(),
        reason: "does not start with the MCAP magic bytes".into(),
    }
}

/// A channel as the reader sees it.
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelInfo {
    /// Channel id.
    pub id: u16,
    /// Topic.
    pub topic: String,
    /// Message encoding (`cdr`, `json`, ...).
    pub message_encoding: String,
    /// Schema name (empty when none).
    pub schema_name: String,
    /// Schema encoding (empty when none).
    pub schema_encoding: String,
}

/// How the file was read.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ScanInfo {
    /// The summary section was present and used for an indexed read.
    pub indexed: bool,
    /// The file has a summary section.
    pub has_summary: bool,
    /// Number of whole chunk records.
    pub chunks: usize,
    /// Compression names of the chunks (`""` for none).
    pub compressions: BTreeSet<String>,
    /// Metadata records by name (later ones win).
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
    /// Channels by id.
    pub channels: BTreeMap<u16, ChannelInfo>,
    /// Integrity of the file.
    pub integrity: Option<Integrity>,
    /// Notes (e.g. a summary that did not match the data and was ignored).
    pub notes: Vec<String>,
}

/// Read every message of an MCAP file, calling `on_msg(channel, log_time_ns, data)` in file
/// order. Returns how the file was read. Truncation is refused unless `allow_truncated`.
pub fn scan(
    bytes: &[u8],
    path: &Path,
    allow_truncated: bool,
    mut on_msg: impl FnMut(&ChannelInfo, u64, &[u8]) -> Result<()>,
) -> Result<ScanInfo> {
    let integrity = check_integrity(bytes, path)?;
    if integrity.cut.is_some() && !allow_truncated {
        return Err(integrity.error(path).expect("cut"));
    }
    let mut info = ScanInfo {
        chunks: integrity.chunks,
        compressions: integrity.compressions.clone(),
        integrity: Some(integrity.clone()),
        ..Default::default()
    };
    if integrity.cut.is_none() {
        match mcap::Summary::read(bytes) {
            Ok(Some(summary)) => {
                info.has_summary = true;
                if !summary.chunk_indexes.is_empty() {
                    let mut indexed = info.clone();
                    match indexed_scan(bytes, path, &summary, &mut indexed, &mut on_msg) {
                        Ok(true) => return Ok(indexed),
                        Ok(false) => info.notes.push(
                            "summary statistics disagree with the chunk indexes; read linearly"
                                .into(),
                        ),
                        Err(e) => return Err(e),
                    }
                }
            }
            Ok(None) => {}
            Err(e) => info
                .notes
                .push(format!("summary section unreadable ({e}); read linearly")),
        }
    }
    linear_scan(
        &bytes[..integrity.intact_bytes as usize],
        path,
        integrity.cut.is_some(),
        &mut info,
        &mut on_msg,
    )?;
    Ok(info)
}

fn channel_info(c: &mcap::Channel) -> ChannelInfo {
    ChannelInfo {
        id: c.id,
        topic: c.topic.clone(),
        message_encoding: c.message_encoding.clone(),
        schema_name: c
            .schema
            .as_ref()
            .map(|s| s.name.clone())
            .unwrap_or_default(),
        schema_encoding: c
            .schema
            .as_ref()
            .map(|s| s.encoding.clone())
            .unwrap_or_default(),
    }
}

/// Returns `Ok(false)` when the summary's statistics do not match what the index yielded
/// (messages outside chunks, stale index): the caller then reads linearly. Nothing is passed
/// to `on_msg` in that case, because the count is checked against the indexes first.
fn indexed_scan(
    bytes: &[u8],
    path: &Path,
    summary: &mcap::Summary,
    info: &mut ScanInfo,
    on_msg: &mut impl FnMut(&ChannelInfo, u64, &[u8]) -> Result<()>,
) -> Result<bool> {
    let file_bytes = bytes.len() as u64;
    for (i, ci) in summary.chunk_indexes.iter().enumerate() {
        let place = Place::Record {
            index: i,
            offset: ci.chunk_start_offset,
        };
        let end = ci.chunk_start_offset.checked_add(ci.chunk_length);
        if end.is_none_or(|e| e > file_bytes) || ci.compressed_size > ci.chunk_length {
            return Err(IngestError::TooLarge {
                path: path.to_path_buf(),
                place,
                what: "chunk index (chunk extends past the end of the file)".into(),
                claimed_bytes: ci.chunk_length,
                limit_bytes: file_bytes,
            });
        }
        if ci.uncompressed_size > MAX_CHUNK_BYTES {
            return Err(IngestError::TooLarge {
                path: path.to_path_buf(),
                place,
                what: "chunk (uncompressed size)".into(),
                claimed_bytes: ci.uncompressed_size,
                limit_bytes: MAX_CHUNK_BYTES,
            });
        }
    }
    // count the messages the message indexes promise; a file whose statistics count more has
    // messages outside chunks, which only a linear read sees
    if let Some(stats) = &summary.stats {
        let mut indexed_count = 0u64;
        for ci in &summary.chunk_indexes {
            let off = ci.chunk_start_offset.saturating_add(ci.chunk_length);
            let len = ci.message_index_length;
            if off.checked_add(len).is_none_or(|e| e > file_bytes) {
                return Ok(false);
            }
            let mut o = off as usize;
            let end = (off + len) as usize;
            while o + 9 <= end {
                let opcode = bytes[o];
                let l = u64::from_le_bytes(bytes[o + 1..o + 9].try_into().expect("8")) as usize;
                if opcode != op::MESSAGE_INDEX || o + 9 + l > end {
                    return Ok(false);
                }
                match mcap::parse_record(opcode, &bytes[o + 9..o + 9 + l]) {
                    Ok(Record::MessageIndex(mi)) => indexed_count += mi.records.len() as u64,
                    _ => return Ok(false),
                }
                o += 9 + l;
            }
        }
        if indexed_count != stats.message_count {
            return Ok(false);
        }
    }
    let channels: HashMap<u16, ChannelInfo> = summary
        .channels
        .iter()
        .map(|(id, c)| (*id, channel_info(c)))
        .collect();
    info.channels = channels.iter().map(|(k, v)| (*k, v.clone())).collect();
    for mi in &summary.metadata_indexes {
        let place = Place::Record {
            index: 0,
            offset: mi.offset,
        };
        let end = mi.offset.checked_add(mi.length);
        if end.is_none_or(|e| e > file_bytes) || mi.length < 9 {
            return Err(IngestError::TooLarge {
                path: path.to_path_buf(),
                place,
                what: "metadata index".into(),
                claimed_bytes: mi.length,
                limit_bytes: file_bytes,
            });
        }
        let rec = &bytes[mi.offset as usize..(mi.offset + mi.length) as usize];
        match mcap::parse_record(rec[0], &rec[9..]).map_err(mcap_err(path, place.clone()))? {
            Record::Metadata(m) => {
                info.metadata.insert(m.name, m.metadata);
            }
            _ => {
                return Err(IngestError::Mcap {
                    path: path.to_path_buf(),
                    place,
                    cause: mcap::McapError::BadIndex,
                })
            }
        }
    }
    let opts = IndexedReaderOptions::new()
        .with_order(ReadOrder::File)
        .with_record_length_limit(MAX_RECORD_BYTES as usize);
    let mut reader =
        IndexedReader::new_with_options(summary, opts).map_err(mcap_err(path, Place::File))?;
    let mut count = 0usize;
    while let Some(ev) = reader.next_event() {
        let ev = ev.map_err(mcap_err(path, Place::File))?;
        match ev {
            IndexedReadEvent::ReadChunkRequest { offset, length } => {
                let end = offset
                    .checked_add(length as u64)
                    .filter(|e| *e <= file_bytes)
                    .ok_or_else(|| IngestError::TooLarge {
                        path: path.to_path_buf(),
                        place: Place::Record { index: 0, offset },
                        what: "chunk data".into(),
                        claimed_bytes: length as u64,
                        limit_bytes: file_bytes,
                    })?;
                reader
                    .insert_chunk_record_data(offset, &bytes[offset as usize..end as usize])
                    .map_err(mcap_err(path, Place::Record { index: 0, offset }))?;
            }
            IndexedReadEvent::Message { header, data } => {
                let ch = channels
                    .get(&header.channel_id)
                    .ok_or_else(|| IngestError::Mcap {
                        path: path.to_path_buf(),
                        place: Place::File,
                        cause: mcap::McapError::UnknownChannel(header.sequence, header.channel_id),
                    })?;
                on_msg(ch, header.log_time, data)?;
                count += 1;
            }
        }
    }
    info.indexed = true;
    let _ = count;
    Ok(true)
}

fn linear_scan(
    bytes: &[u8],
    path: &Path,
    truncated: bool,
    info: &mut ScanInfo,
    on_msg: &mut impl FnMut(&ChannelInfo, u64, &[u8]) -> Result<()>,
) -> Result<()> {
    let opts = LinearReaderOptions::default()
        .with_skip_end_magic(truncated)
        .with_validate_chunk_crcs(true)
        .with_record_length_limit(MAX_RECORD_BYTES as usize);
    let mut reader = LinearReader::new_with_options(opts);
    let mut schemas: HashMap<u16, (String, String)> = HashMap::new();
    let mut pos = 0usize;
    let mut records = 0usize;
    while let Some(ev) = reader.next_event() {
        let place = Place::Record {
            index: records,
            offset: pos as u64,
        };
        match ev.map_err(mcap_err(path, place.clone()))? {
            LinearReadEvent::ReadRequest(need) => {
                // feed at most 1 MiB at a time: a claimed length never turns into an allocation
                // larger than the data actually present
                let n = need.min(1 << 20).min(bytes.len() - pos);
                reader.insert(n).copy_from_slice(&bytes[pos..pos + n]);
                reader.notify_read(n);
                pos += n;
            }
            LinearReadEvent::Record { opcode, data } => {
                records += 1;
                match mcap::parse_record(opcode, data).map_err(mcap_err(path, place.clone()))? {
                    Record::Schema { header, .. } => {
                        schemas.insert(header.id, (header.name, header.encoding));
                    }
                    Record::Channel(c) => {
                        let (schema_name, schema_encoding) = if c.schema_id == 0 {
                            (String::new(), String::new())
                        } else {
                            schemas
                                .get(&c.schema_id)
                                .cloned()
                                .ok_or_else(|| IngestError::Mcap {
                                    path: path.to_path_buf(),
                                    place: place.clone(),
                                    cause: mcap::McapError::UnknownSchema(
                                        c.topic.clone(),
                                        c.schema_id,
                                    ),
                                })?
                        };
                        info.channels.insert(
                            c.id,
                            ChannelInfo {
                                id: c.id,
                                topic: c.topic,
                                message_encoding: c.message_encoding,
                                schema_name,
                                schema_encoding,
                            },
                        );
                    }
                    Record::Message { header, data } => {
                        let ch = info.channels.get(&header.channel_id).ok_or_else(|| {
                            IngestError::Mcap {
                                path: path.to_path_buf(),
                                place: place.clone(),
                                cause: mcap::McapError::UnknownChannel(
                                    header.sequence,
                                    header.channel_id,
                                ),
                            }
                        })?;
                        on_msg(ch, header.log_time, &data)?;
                    }
                    Record::Metadata(m) => {
                        info.metadata.insert(m.name, m.metadata);
                    }
                    _ => {}
                }
            }
        }
    }
    Ok(())
}

/// Types accepted for each role.
pub fn accepted_types(role: Role) -> &'static [MsgType] {
    match role {
        Role::TauCmd => &[MsgType::Float64, MsgType::Float64MultiArray],
        Role::Theta | Role::ThetaDot => &[MsgType::JointState],
        Role::Force => &[MsgType::WrenchStamped],
        Role::Strain | Role::FD => &[MsgType::Float64],
    }
}

/// Check a mapped channel's encodings and schema against the roles it carries.
pub fn channel_decoder(
    ch: &ChannelInfo,
    roles: &[Role],
    path: &Path,
) -> Result<(MsgType, Encoding)> {
    let role = roles[0];
    let accepted = accepted_types(role);
    let expected = || {
        accepted
            .iter()
            .map(|t| format!("cdr/ros2msg or json/jsonschema `{}`", t.ros_name()))
            .collect::<Vec<_>>()
            .join(" or ")
    };
    let refuse = || IngestError::UnknownSchema {
        path: path.to_path_buf(),
        topic: ch.topic.clone(),
        role: roles
            .iter()
            .map(|r| r.column())
            .collect::<Vec<_>>()
            .join("+"),
        found: Box::new(crate::error::ChannelFound {
            message_encoding: ch.message_encoding.clone(),
            schema_name: ch.schema_name.clone(),
            schema_encoding: ch.schema_encoding.clone(),
        }),
        expected: expected(),
    };
    let enc = match (ch.message_encoding.as_str(), ch.schema_encoding.as_str()) {
        ("cdr", "ros2msg") | ("cdr", "ros2idl") => Encoding::Cdr,
        ("json", "jsonschema") => Encoding::Json,
        // schemaless JSON channels are allowed by the MCAP spec; their type is unknown
        _ => return Err(refuse()),
    };
    let ty = MsgType::from_schema_name(&ch.schema_name).ok_or_else(refuse)?;
    if !accepted.contains(&ty) {
        return Err(refuse());
    }
    Ok((ty, enc))
}

struct RoleAcc {
    topic: String,
    series: Series,
}

/// Read an MCAP run into one or more run tables (more than one only with `split_gaps`). The
/// run must hold the arm model's signals ([`SignalRule::ArmModel`]).
pub fn read_mcap(path: &Path, opts: &McapReadOptions) -> Result<Vec<RunTable>> {
    read_mcap_with(path, opts, SignalRule::ArmModel)
}

/// [`read_mcap`] under `rule`. With [`SignalRule::AnyColumns`] the `tau_cmd` topic is still
/// needed: it is the clock every other topic is aligned onto.
pub fn read_mcap_with(
    path: &Path,
    opts: &McapReadOptions,
    rule: SignalRule,
) -> Result<Vec<RunTable>> {
    let bytes = std::fs::read(path).map_err(io_err(path, "read"))?;
    read_mcap_bytes_with(&bytes, path, opts, rule)
}

/// [`read_mcap`] on bytes in memory.
pub fn read_mcap_bytes(bytes: &[u8], path: &Path, opts: &McapReadOptions) -> Result<Vec<RunTable>> {
    read_mcap_bytes_with(bytes, path, opts, SignalRule::ArmModel)
}

/// [`read_mcap_with`] on bytes in memory.
pub fn read_mcap_bytes_with(
    bytes: &[u8],
    path: &Path,
    opts: &McapReadOptions,
    rule: SignalRule,
) -> Result<Vec<RunTable>> {
    let mut acc: BTreeMap<Role, RoleAcc> = BTreeMap::new();
    let mut decoders: HashMap<u16, Option<(MsgType, Encoding, Vec<Role>)>> = HashMap::new();
    // messages seen per channel (the index named in errors)
    let mut counts: HashMap<u16, usize> = HashMap::new();
    let info = scan(bytes, path, opts.allow_truncated, |ch, log_time, data| {
        let index = {
            let c = counts.entry(ch.id).or_insert(0);
            *c += 1;
            *c - 1
        };
        let dec = match decoders.entry(ch.id) {
            std::collections::hash_map::Entry::Occupied(e) => e.into_mut(),
            std::collections::hash_map::Entry::Vacant(e) => {
                let roles = opts.topics.roles_for(&ch.topic);
                e.insert(if roles.is_empty() {
                    None
                } else {
                    let (ty, enc) = channel_decoder(ch, &roles, path)?;
                    Some((ty, enc, roles))
                })
            }
        };
        let Some((ty, enc, roles)) = &*dec else {
            return Ok(());
        };
        let place = || Place::Message {
            topic: ch.topic.clone(),
            index,
            log_time_ns: log_time,
        };
        let d = ros::decode(*ty, *enc, data).map_err(|reason| IngestError::BadMessage {
            path: path.to_path_buf(),
            place: place(),
            type_name: ty.ros_name().to_string(),
            reason,
        })?;
        let t = d.stamp_ns.unwrap_or(log_time);
        for role in roles.iter() {
            let v = match (ty, role) {
                (MsgType::JointState, Role::ThetaDot) => d.value2,
                _ => d.value,
            };
            let Some(v) = v else { continue };
            if !v.is_finite() {
                return Err(IngestError::NonFinite {
                    path: path.to_path_buf(),
                    place: place(),
                    value: v,
                });
            }
            let a = acc.entry(*role).or_insert_with(|| RoleAcc {
                topic: ch.topic.clone(),
                series: Series::default(),
            });
            if let Some(&prev) = a.series.times_ns.last() {
                if t <= prev {
                    let (t_prev_s, t_s) = (prev as f64 * 1e-9, t as f64 * 1e-9);
                    return Err(if t == prev {
                        IngestError::DuplicateTimestamp {
                            path: path.to_path_buf(),
                            place: place(),
                            t_s,
                        }
                    } else {
                        IngestError::NonMonotonicTime {
                            path: path.to_path_buf(),
                            place: place(),
                            t_prev_s,
                            t_s,
                        }
                    });
                }
            }
            a.series.times_ns.push(t);
            a.series.values.push(v);
        }
        Ok(())
    })?;
    let all_topics = || {
        let mut t: Vec<&str> = info.channels.values().map(|c| c.topic.as_str()).collect();
        t.sort();
        t.dedup();
        format!(
            "; topics in the file: {}",
            if t.is_empty() {
                "none".into()
            } else {
                t.join(", ")
            }
        )
    };
    // a mapped topic that exists (or that the user named) must deliver samples
    for role in Role::ALL {
        let topic = opts.topics.topic(role);
        let present = info.channels.values().any(|c| c.topic == topic);
        let needed = role == Role::TauCmd || opts.topics.is_explicit(role) || present;
        if needed && !acc.contains_key(&role) {
            // JointState with empty velocity arrays: theta_dot is simply absent
            if role == Role::ThetaDot && !opts.topics.is_explicit(role) && present {
                continue;
            }
            if role == Role::Theta
                && acc.contains_key(&Role::ThetaDot)
                && !opts.topics.is_explicit(role)
            {
                continue;
            }
            return Err(IngestError::NoMessages {
                path: path.to_path_buf(),
                topic: topic.to_string(),
                role: role.column().to_string(),
                detail: if present { String::new() } else { all_topics() },
            });
        }
    }
    let mut meta: Metadata = info
        .metadata
        .get(RUN_METADATA_NAME)
        .cloned()
        .unwrap_or_default();
    if info.integrity.as_ref().is_some_and(|i| i.cut.is_some()) {
        meta.insert("truncated".into(), "true".into());
    }
    // checked here rather than by `RunTable::require` to list the file's topics
    if rule == SignalRule::ArmModel
        && !acc
            .keys()
            .any(|r| matches!(r, Role::Theta | Role::Force | Role::Strain))
    {
        return Err(IngestError::MissingSignal {
            path: path.to_path_buf(),
            signal: "theta, force or strain".into(),
            detail: format!("none of their topics has samples{}", all_topics()),
        });
    }
    let tau = acc.remove(&Role::TauCmd).expect("checked");
    build_runs(path, tau, acc, meta, opts)
}

fn build_runs(
    path: &Path,
    tau: RoleAcc,
    others: BTreeMap<Role, RoleAcc>,
    meta: Metadata,
    opts: &McapReadOptions,
) -> Result<Vec<RunTable>> {
    let clock = &tau.series.times_ns;
    let n = clock.len();
    let period_ns = median_u64_spacing(clock).unwrap_or(1_000_000);
    let tolerance_ns = match opts.gap_tolerance_s {
        Some(s) if s.is_finite() && s >= 0.0 => (s * 1e9).round() as u64,
        Some(s) => {
            return Err(IngestError::BadConfig {
                path: path.to_path_buf(),
                place: Place::Key("gap_tolerance_s".into()),
                reason: format!("{s} is not a non-negative number of seconds"),
            })
        }
        None => period_ns + period_ns / 2,
    };
    let aligned: Vec<(Role, align::Aligned)> = others
        .iter()
        .map(|(r, a)| (*r, align::nearest(clock, &a.series)))
        .collect();
    let (segs, gap) = align::segments(n, &aligned, tolerance_ns);
    if let Some(g) = gap {
        if !opts.split_gaps {
            return Err(IngestError::AlignmentGap {
                path: path.to_path_buf(),
                signal: format!("{} (topic {})", g.role, others[&g.role].topic),
                t_s: (clock[g.index] - clock[0]) as f64 * 1e-9,
                reach_s: g.reach_ns as f64 * 1e-9,
                tolerance_s: tolerance_ns as f64 * 1e-9,
            });
        }
    }
    let segs: Vec<_> = segs.into_iter().filter(|s| s.end - s.start >= 2).collect();
    if segs.is_empty() {
        return Err(IngestError::AlignmentGap {
            path: path.to_path_buf(),
            signal: gap.map(|g| g.role.to_string()).unwrap_or_default(),
            t_s: 0.0,
            reach_s: gap.map(|g| g.reach_ns as f64 * 1e-9).unwrap_or(0.0),
            tolerance_s: tolerance_ns as f64 * 1e-9,
        });
    }
    let nseg = segs.len();
    let mut out = Vec::with_capacity(nseg);
    for (k, seg) in segs.iter().enumerate() {
        let t0 = clock[seg.start];
        let t: Vec<f64> = clock[seg.start..seg.end]
            .iter()
            .map(|c| (c - t0) as f64 * 1e-9)
            .collect();
        let mut signals = vec![(
            Role::TauCmd.column().to_string(),
            tau.series.values[seg.start..seg.end].to_vec(),
        )];
        let mut m = meta.clone();
        let mut max_reach = 0u64;
        for (role, a) in &aligned {
            let reach = a.reach_ns[seg.start..seg.end]
                .iter()
                .copied()
                .max()
                .unwrap_or(0);
            max_reach = max_reach.max(reach);
            m.insert(format!("align_reach_{}_s", role.column()), fmt_s(reach));
            signals.push((
                role.column().to_string(),
                a.values[seg.start..seg.end].to_vec(),
            ));
        }
        m.insert("align_max_reach_s".into(), fmt_s(max_reach));
        m.insert("align_tolerance_s".into(), fmt_s(tolerance_ns));
        m.insert("start_time_unix_ns".into(), t0.to_string());
        if nseg > 1 || gap.is_some() {
            m.insert("segment".into(), (k + 1).to_string());
            m.insert("segment_count".into(), nseg.to_string());
            if let Some(id) = meta.get("run_id") {
                m.insert("run_id".into(), format!("{id}-seg{}", k + 1));
            }
        }
        out.push(RunTable::new(t, signals, m, path)?);
    }
    Ok(out)
}

fn fmt_s(ns: u64) -> String {
    format!("{}", ns as f64 * 1e-9)
}

fn median_u64_spacing(t: &[u64]) -> Option<u64> {
    if t.len() < 2 {
        return None;
    }
    let mut d: Vec<u64> = t.windows(2).map(|w| w[1] - w[0]).collect();
    let mid = d.len() / 2;
    Some(*d.select_nth_unstable(mid).1)
}
