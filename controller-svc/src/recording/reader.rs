//! Reads a `run.mcap` back: the `ftc` metadata, the attachments, and each stream's raw frames,
//! checked against this build's frame types (type name and layout) and joint count. A finished
//! file is read through its summary; one its recorder never finished (killed mid-run: no summary,
//! no end magic) is salvaged: every whole record up to the cut is read, the `ftc.start` metadata
//! stands in for the final `ftc` record, and [`Recording::is_truncated`] says so.

use super::codec::{self, Recorded, LAYOUT_ENCODING, RAW_ENCODING};
use super::writer::{FINAL_METADATA, START_METADATA};
use ftc_shared::ipc::frames::EncoderFrame;
use ftc_shared::ipc::stream::Stream;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Reading a recording failed; every variant is the file's fault (exit 2).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ReadError {
    #[error("{path}: cannot read: {reason}")]
    Io { path: String, reason: String },
    #[error("{path}: not a readable MCAP file (truncated, or not MCAP): {reason}")]
    Truncated { path: String, reason: String },
    #[error("{path}: corrupt: {reason}")]
    Corrupt { path: String, reason: String },
    #[error("{path}: no channel `{topic}` (was it written by ftc?)")]
    MissingChannel { path: String, topic: String },
    #[error("{path}: channel `{topic}` is not one of ftc's (known: {known})")]
    UnknownChannel { path: String, topic: String, known: String },
    #[error("{path}: channel `{topic}` holds `{found}`; this build's frame is `{expected}`")]
    FrameType { path: String, topic: String, found: String, expected: String },
    #[error("{path}: recorded with {found} joints; this build drives {expected}")]
    Joints { path: String, found: String, expected: usize },
    #[error("{path}: a `{topic}` message has {len} bytes; the frame has {size}")]
    MessageSize { path: String, topic: String, len: usize, size: usize },
    #[error("{path}: no `ftc` metadata record (was it written by ftc?)")]
    NoMetadata { path: String },
}

/// A channel as the summary lists it.
#[derive(Clone, Debug, PartialEq)]
pub struct ChannelInfo {
    pub id: u16,
    pub topic: String,
    pub message_encoding: String,
    pub schema_name: String,
    pub schema_encoding: String,
    pub messages: u64,
}

/// One message as read back.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RecordedMessage {
    pub topic: String,
    pub log_time: u64,
    pub sequence: u32,
    pub data: Vec<u8>,
}

/// An opened recording.
pub struct Recording {
    path: PathBuf,
    map: memmap2::Mmap,
    /// The bytes of whole records: the file, or up to the cut of a truncated one.
    end: usize,
    truncated: bool,
    contents: Contents,
}

/// What the summary lists, or what a scan of a truncated file found.
#[derive(Default)]
struct Contents {
    channels: Vec<ChannelInfo>,
    /// Each channel's schema data, by channel id.
    schemas: BTreeMap<u16, Vec<u8>>,
    /// First and last log time (ns), and the number of messages.
    time: (u64, u64, u64),
    metadata: Option<BTreeMap<String, String>>,
    attachments: Vec<(String, Vec<u8>)>,
}

impl Contents {
    /// A channel with its schema (name, encoding, data) and its message count.
    fn add_channel(
        &mut self,
        id: u16,
        topic: &str,
        encoding: &str,
        schema: (String, String, Vec<u8>),
        messages: u64,
    ) {
        let (schema_name, schema_encoding, data) = schema;
        self.channels.push(ChannelInfo {
            id,
            topic: topic.to_owned(),
            message_encoding: encoding.to_owned(),
            schema_name,
            schema_encoding,
            messages,
        });
        self.schemas.insert(id, data);
    }
}

impl std::fmt::Debug for Recording {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Recording").field("path", &self.path).finish_non_exhaustive()
    }
}

/// The topics ftc writes: `/<stream>` (JSON) and `/<stream>/raw`, and the Foxglove topics
/// ([`super::foxglove`]).
pub fn known_topics() -> Vec<String> {
    [Stream::Encoder, Stream::Torque, Stream::Drive, Stream::Plant, Stream::Telemetry]
        .iter()
        .flat_map(|s| [format!("/{}", s.as_str()), format!("/{}/raw", s.as_str())])
        .chain(super::foxglove::TOPICS.map(String::from))
        .collect()
}

impl Recording {
    /// Opens `path`: a finished MCAP file, or one cut short (its whole records are read).
    pub fn open(path: &Path) -> Result<Self, ReadError> {
        let p = path.display().to_string();
        let file = std::fs::File::open(path)
            .map_err(|e| ReadError::Io { path: p.clone(), reason: e.to_string() })?;
        // SAFETY: the map is read-only and lives as long as `Recording`; a file changed under
        // it by another process would give wrong bytes, which the MCAP checks (CRCs, lengths)
        // report as corruption rather than undefined behaviour in safe code reading a `&[u8]`.
        let map = unsafe { memmap2::Mmap::map(&file) }
            .map_err(|e| ReadError::Io { path: p.clone(), reason: e.to_string() })?;
        let cut = |reason: &str| ReadError::Truncated { path: p.clone(), reason: reason.to_owned() };
        if !map.starts_with(MAGIC) {
            return Err(cut("it does not begin with MCAP's magic bytes"));
        }
        let finished = map.ends_with(MAGIC) && matches!(mcap::Summary::read(&map), Ok(Some(_)));
        let end = scan(&map, !finished).map_err(|reason| ReadError::Corrupt { path: p.clone(), reason })?;
        let contents = Contents::default();
        let mut rec = Recording { path: path.to_owned(), map, end, truncated: !finished, contents };
        rec.contents = if finished { rec.summarized()? } else { rec.salvaged()? };
        if rec.truncated && rec.contents.time.2 == 0 {
            return Err(cut("it was cut before its first complete chunk of frames"));
        }
        Ok(rec)
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The recorder never finished the file (it was killed, or its disk filled): only the whole
    /// records before the cut are read, and the metadata is what the recorder knew at its start.
    pub fn is_truncated(&self) -> bool {
        self.truncated
    }

    fn p(&self) -> String {
        self.path.display().to_string()
    }

    /// A finished file's contents, from its summary.
    fn summarized(&self) -> Result<Contents, ReadError> {
        let no_summary = |reason: String| ReadError::Truncated { path: self.p(), reason };
        let s = mcap::Summary::read(&self.map)
            .map_err(|e| no_summary(e.to_string()))?
            .ok_or_else(|| no_summary("it has no summary section".into()))?;
        let counts = s.stats.as_ref().map(|st| st.channel_message_counts.clone()).unwrap_or_default();
        let mut c = Contents::default();
        for ch in s.channels.values() {
            let (name, encoding, data) = ch
                .schema
                .as_ref()
                .map_or(Default::default(), |sc| (sc.name.clone(), sc.encoding.clone(), sc.data.to_vec()));
            let messages = counts.get(&ch.id).copied().unwrap_or(0);
            c.add_channel(ch.id, &ch.topic, &ch.message_encoding, (name, encoding, data), messages);
        }
        c.channels.sort_by_key(|ch| ch.id);
        c.time = s
            .stats
            .as_ref()
            .map_or((0, 0, 0), |st| (st.message_start_time, st.message_end_time, st.message_count));
        if let Some(index) = s.metadata_indexes.iter().find(|i| i.name == FINAL_METADATA) {
            c.metadata = Some(mcap::read::metadata(&self.map, index).map_err(|e| self.corrupt(e))?.metadata);
        }
        for index in &s.attachment_indexes {
            let a = mcap::read::attachment(&self.map, index).map_err(|e| self.corrupt(e))?;
            c.attachments.push((a.name, a.data.into_owned()));
        }
        Ok(c)
    }

    /// A truncated file's contents, from its whole records (see [`Salvage`]).
    fn salvaged(&self) -> Result<Contents, ReadError> {
        let mut salvage = Salvage::default();
        let records = mcap::read::ChunkFlattener::new_with_options(&self.map[..self.end], options(true))
            .map_err(|e| self.corrupt(e))?;
        for record in records {
            salvage.take(record.map_err(|e| self.corrupt(e))?);
        }
        Ok(salvage.contents())
    }

    /// The messages of the whole records, in file order.
    fn stream(&self) -> Result<mcap::MessageStream<'_>, ReadError> {
        mcap::MessageStream::new_with_options(&self.map[..self.end], options(self.truncated))
            .map_err(|e| self.corrupt(e))
    }

    /// The channels, by id, with their message counts.
    pub fn channels(&self) -> Result<Vec<ChannelInfo>, ReadError> {
        Ok(self.contents.channels.clone())
    }

    /// The first and last log time (ns) and the number of messages.
    pub fn time_range(&self) -> Result<(u64, u64, u64), ReadError> {
        Ok(self.contents.time)
    }

    /// The `ftc` metadata record (of a truncated file: what its recorder knew at the start).
    pub fn metadata(&self) -> Result<BTreeMap<String, String>, ReadError> {
        self.contents.metadata.clone().ok_or_else(|| ReadError::NoMetadata { path: self.p() })
    }

    /// The attachments: name → bytes.
    pub fn attachments(&self) -> Result<Vec<(String, Vec<u8>)>, ReadError> {
        Ok(self.contents.attachments.clone())
    }

    /// Refuses channels ftc does not write, and a joint count other than this build's.
    pub fn check_ftc(&self) -> Result<(), ReadError> {
        let known = known_topics();
        for c in self.channels()? {
            if !known.contains(&c.topic) {
                return Err(ReadError::UnknownChannel {
                    path: self.p(),
                    topic: c.topic,
                    known: known.join(", "),
                });
            }
        }
        let meta = self.metadata()?;
        let joints = meta.get("joints").cloned().unwrap_or_default();
        if joints != ftc_shared::JOINTS.to_string() {
            return Err(ReadError::Joints { path: self.p(), found: joints, expected: ftc_shared::JOINTS });
        }
        Ok(())
    }

    /// Every recorded frame of `F`'s stream, in the order written, after checking that the
    /// channel holds this build's `F`.
    pub fn frames<F: Recorded>(&self) -> Result<Vec<F>, ReadError> {
        let topic = format!("/{}/raw", F::STREAM.as_str());
        let channel = self
            .channels()?
            .into_iter()
            .find(|c| c.topic == topic)
            .ok_or_else(|| ReadError::MissingChannel { path: self.p(), topic: topic.clone() })?;
        let expected = codec::type_name::<F>();
        let layout_ok = self
            .contents
            .schemas
            .get(&channel.id)
            .is_some_and(|data| data.as_slice() == codec::layout_json::<F>().as_bytes());
        if channel.schema_name != expected
            || channel.message_encoding != RAW_ENCODING
            || channel.schema_encoding != LAYOUT_ENCODING
            || !layout_ok
        {
            let found = format!(
                "{} ({}, layout {})",
                channel.schema_name,
                channel.message_encoding,
                if layout_ok { "equal" } else { "different" }
            );
            return Err(ReadError::FrameType { path: self.p(), topic, found, expected: expected.to_owned() });
        }
        let size = std::mem::size_of::<F>();
        // The count is the file's word: a hint bounded by the file's own size, never trusted.
        let hint = channel.messages.min(self.map.len() as u64 / size as u64);
        let mut out = Vec::with_capacity(hint as usize);
        for m in self.stream()? {
            let m = m.map_err(|e| self.corrupt(e))?;
            if m.channel.id != channel.id {
                continue;
            }
            let f = codec::from_raw::<F>(&m.data).ok_or_else(|| ReadError::MessageSize {
                path: self.p(),
                topic: topic.clone(),
                len: m.data.len(),
                size,
            })?;
            out.push(f);
        }
        Ok(out)
    }

    /// Every JSON message of `stream`, parsed, in the order written.
    pub fn json(&self, stream: Stream) -> Result<Vec<serde_json::Value>, ReadError> {
        let topic = format!("/{}", stream.as_str());
        let mut out = Vec::new();
        for m in self.stream()? {
            let m = m.map_err(|e| self.corrupt(e))?;
            if m.channel.topic != topic {
                continue;
            }
            out.push(serde_json::from_slice(&m.data).map_err(|e| ReadError::Corrupt {
                path: self.p(),
                reason: format!("a `{topic}` message is not JSON: {e}"),
            })?);
        }
        Ok(out)
    }

    /// Every message, in the order written.
    pub fn messages(&self) -> Result<Vec<RecordedMessage>, ReadError> {
        let mut out = Vec::new();
        for m in self.stream()? {
            let m = m.map_err(|e| self.corrupt(e))?;
            out.push(RecordedMessage {
                topic: m.channel.topic.clone(),
                log_time: m.log_time,
                sequence: m.sequence,
                data: m.data.into_owned(),
            });
        }
        Ok(out)
    }

    fn corrupt(&self, e: mcap::McapError) -> ReadError {
        ReadError::Corrupt { path: self.p(), reason: e.to_string() }
    }
}

/// MCAP's magic, at both ends of a complete file.
const MAGIC: &[u8] = b"\x89MCAP0\r\n";

/// MCAP's record opcode of a chunk.
const CHUNK: u8 = 0x06;

/// The largest uncompressed chunk a reader will inflate (ftc writes 1 MiB chunks).
const MAX_CHUNK_BYTES: u64 = 1 << 30;

/// Walks the file's top-level records before the MCAP library parses them: every length must
/// fit in the file, and every chunk must inflate to its stated size and CRC. The library trusts
/// the lengths inside a chunk before it checks the chunk's CRC, so a corrupt one would be a huge
/// allocation there; here it is an error. Returns where the whole records end: the file's end,
/// or (`cut`, a file its recorder never finished) before a last record the cut tore.
fn scan(bytes: &[u8], cut: bool) -> Result<usize, String> {
    let le64 = |at: usize| bytes.get(at..at + 8).map(|b| u64::from_le_bytes(b.try_into().unwrap_or([0; 8])));
    let stop = if cut { bytes.len() } else { bytes.len().saturating_sub(MAGIC.len()) };
    let mut at = MAGIC.len();
    while at + 9 <= stop {
        let op = bytes[at];
        let len = le64(at + 1).unwrap_or(u64::MAX);
        let body = at + 9;
        let room = (stop - body) as u64;
        if len > room && cut {
            return Ok(at);
        }
        if len > room {
            return Err(format!("record 0x{op:02x} at byte {at} claims {len} bytes; {room} remain"));
        }
        if op == CHUNK {
            check_chunk(&bytes[body..body + len as usize])
                .map_err(|e| format!("the chunk at byte {at}: {e}"))?;
        }
        at = body + len as usize;
    }
    Ok(if cut { at } else { bytes.len() })
}

/// A chunk record's body: message_start_time, message_end_time, uncompressed_size (u64 each),
/// uncompressed_crc (u32), compression (u32 length + text), records (u64 length + bytes).
fn check_chunk(body: &[u8]) -> Result<(), String> {
    let u64_at = |at: usize| body.get(at..at + 8).map(|b| u64::from_le_bytes(b.try_into().unwrap_or([0; 8])));
    let u32_at = |at: usize| body.get(at..at + 4).map(|b| u32::from_le_bytes(b.try_into().unwrap_or([0; 4])));
    let short = || "shorter than its header".to_owned();
    let size = u64_at(16).ok_or_else(short)?;
    let crc = u32_at(24).ok_or_else(short)?;
    let name_len = u32_at(28).ok_or_else(short)? as usize;
    let name = body.get(32..32 + name_len).ok_or_else(short)?;
    let records_len = u64_at(32 + name_len).ok_or_else(short)?;
    let records = usize::try_from(records_len)
        .ok()
        .and_then(|n| body.get(40 + name_len..40 + name_len + n))
        .ok_or_else(|| format!("its records claim {records_len} bytes"))?;
    if size > MAX_CHUNK_BYTES {
        return Err(format!("it claims {size} bytes uncompressed"));
    }
    let inflated = match name {
        b"" => records.to_vec(),
        b"lz4" => {
            use std::io::Read;
            let mut out = Vec::with_capacity(size as usize);
            let decoder = lz4::Decoder::new(records).map_err(|e| format!("lz4: {e}"))?;
            decoder.take(size + 1).read_to_end(&mut out).map_err(|e| format!("lz4: {e}"))?;
            out
        }
        other => {
            return Err(format!("compression `{}` (ftc reads lz4 and none)", String::from_utf8_lossy(other)))
        }
    };
    if inflated.len() as u64 != size {
        return Err(format!("it inflates to {} bytes, not the {size} it states", inflated.len()));
    }
    if crc != 0 && crc32fast::hash(&inflated) != crc {
        return Err("its CRC does not match its contents".to_owned());
    }
    Ok(())
}

/// The reader's options: a truncated file has no end magic.
fn options(truncated: bool) -> enumset::EnumSet<mcap::read::Options> {
    if truncated {
        enumset::EnumSet::only(mcap::read::Options::IgnoreEndMagic)
    } else {
        enumset::EnumSet::empty()
    }
}

/// What a truncated file's records say, gathered in one pass: schemas and channels as they come,
/// messages counted per channel, the start and final metadata, the attachments, and tick 0's wall
/// time from the first encoder frame (log time − k·T), for a start record that did not know it.
#[derive(Default)]
struct Salvage {
    schemas: BTreeMap<u16, (String, String, Vec<u8>)>,
    channels: BTreeMap<u16, mcap::records::Channel>,
    counts: BTreeMap<u16, u64>,
    time: Option<(u64, u64, u64)>,
    start: Option<BTreeMap<String, String>>,
    finals: Option<BTreeMap<String, String>>,
    attachments: Vec<(String, Vec<u8>)>,
    tick0: Option<u64>,
}

impl Salvage {
    fn take(&mut self, record: mcap::records::Record<'_>) {
        use mcap::records::Record;
        match record {
            Record::Schema { header, data } => {
                self.schemas.insert(header.id, (header.name, header.encoding, data.into_owned()));
            }
            Record::Channel(ch) => {
                self.channels.insert(ch.id, ch);
            }
            Record::Message { header, data } => {
                *self.counts.entry(header.channel_id).or_default() += 1;
                let t = header.log_time;
                self.time = Some(self.time.map_or((t, t, 1), |(a, b, n)| (a.min(t), b.max(t), n + 1)));
                if self.tick0.is_none() {
                    self.tick0 = self.encoder_tick0(header.channel_id, t, &data);
                }
            }
            Record::Metadata(m) if m.name == START_METADATA => self.start = Some(m.metadata),
            Record::Metadata(m) if m.name == FINAL_METADATA => self.finals = Some(m.metadata),
            Record::Attachment { header, data, .. } => {
                self.attachments.push((header.name, data.into_owned()))
            }
            _ => {}
        }
    }

    /// Tick 0's wall time from an encoder frame on `/encoder/raw` logged at `t`.
    fn encoder_tick0(&self, channel: u16, t: u64, data: &[u8]) -> Option<u64> {
        let raw = format!("/{}/raw", Stream::Encoder.as_str());
        self.channels.get(&channel).filter(|c| c.topic == raw)?;
        let f: EncoderFrame = codec::from_raw(data)?;
        let period: u64 = self.start.as_ref()?.get("period_ns")?.parse().ok()?;
        t.checked_sub(f.k.checked_mul(period)?)
    }

    fn contents(self) -> Contents {
        let mut c = Contents {
            time: self.time.unwrap_or_default(),
            attachments: self.attachments,
            ..Default::default()
        };
        for (id, ch) in &self.channels {
            let (name, encoding, data) = self.schemas.get(&ch.schema_id).cloned().unwrap_or_default();
            let messages = self.counts.get(id).copied().unwrap_or(0);
            c.add_channel(*id, &ch.topic, &ch.message_encoding, (name, encoding, data), messages);
        }
        let tick0 = self.tick0.unwrap_or(0);
        c.metadata = self.finals.or(self.start.map(|mut m| {
            if m.get("mode").is_some_and(|v| v == "realtime")
                && m.get("start_wall_ns").is_none_or(|v| v == "0")
            {
                m.insert("start_wall_ns".into(), tick0.to_string());
            }
            m
        }));
        c
    }
}
