//! Reads a `run.mcap` back: its summary (a file without one was not finished: truncated), the
//! `ftc` metadata, the attachments, and each stream's raw frames, checked against this build's
//! frame types (type name and layout) and joint count.

use super::codec::{self, Recorded, LAYOUT_ENCODING, RAW_ENCODING};
use ftc_shared::ipc::stream::Stream;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Reading a recording failed; every variant is the file's fault (exit 2).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ReadError {
    #[error("{path}: cannot read: {reason}")]
    Io { path: String, reason: String },
    #[error("{path}: not a complete MCAP file (truncated, or not MCAP): {reason}")]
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
}

impl std::fmt::Debug for Recording {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Recording").field("path", &self.path).finish_non_exhaustive()
    }
}

/// The topics ftc writes: `/<stream>` (JSON) and `/<stream>/raw`.
pub fn known_topics() -> Vec<String> {
    [Stream::Encoder, Stream::Torque, Stream::Drive, Stream::Plant, Stream::Telemetry]
        .iter()
        .flat_map(|s| [format!("/{}", s.as_str()), format!("/{}/raw", s.as_str())])
        .collect()
}

impl Recording {
    /// Opens `path` and checks that it is a finished MCAP file.
    pub fn open(path: &Path) -> Result<Self, ReadError> {
        let p = path.display().to_string();
        let file = std::fs::File::open(path)
            .map_err(|e| ReadError::Io { path: p.clone(), reason: e.to_string() })?;
        // SAFETY: the map is read-only and lives as long as `Recording`; a file changed under
        // it by another process would give wrong bytes, which the MCAP checks (CRCs, lengths)
        // report as corruption rather than undefined behaviour in safe code reading a `&[u8]`.
        let map = unsafe { memmap2::Mmap::map(&file) }
            .map_err(|e| ReadError::Io { path: p.clone(), reason: e.to_string() })?;
        let rec = Recording { path: path.to_owned(), map };
        if !rec.map.ends_with(MAGIC) || !rec.map.starts_with(MAGIC) {
            let reason = "it does not begin and end with MCAP's magic bytes".to_owned();
            return Err(ReadError::Truncated { path: p, reason });
        }
        scan(&rec.map).map_err(|reason| ReadError::Corrupt { path: p.clone(), reason })?;
        rec.summary()?;
        Ok(rec)
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    fn p(&self) -> String {
        self.path.display().to_string()
    }

    fn summary(&self) -> Result<mcap::Summary, ReadError> {
        match mcap::Summary::read(&self.map) {
            Ok(Some(s)) => Ok(s),
            Ok(None) => {
                Err(ReadError::Truncated { path: self.p(), reason: "it has no summary section".into() })
            }
            Err(e) => Err(ReadError::Truncated { path: self.p(), reason: e.to_string() }),
        }
    }

    /// The channels, by id, with their message counts.
    pub fn channels(&self) -> Result<Vec<ChannelInfo>, ReadError> {
        let s = self.summary()?;
        let counts = s.stats.as_ref().map(|st| st.channel_message_counts.clone()).unwrap_or_default();
        let mut out: Vec<ChannelInfo> = s
            .channels
            .values()
            .map(|c| ChannelInfo {
                id: c.id,
                topic: c.topic.clone(),
                message_encoding: c.message_encoding.clone(),
                schema_name: c.schema.as_ref().map(|s| s.name.clone()).unwrap_or_default(),
                schema_encoding: c.schema.as_ref().map(|s| s.encoding.clone()).unwrap_or_default(),
                messages: counts.get(&c.id).copied().unwrap_or(0),
            })
            .collect();
        out.sort_by_key(|c| c.id);
        Ok(out)
    }

    /// The first and last log time (ns) and the number of messages, from the statistics.
    pub fn time_range(&self) -> Result<(u64, u64, u64), ReadError> {
        let s = self.summary()?;
        Ok(s.stats
            .map(|st| (st.message_start_time, st.message_end_time, st.message_count))
            .unwrap_or((0, 0, 0)))
    }

    /// The `ftc` metadata record.
    pub fn metadata(&self) -> Result<BTreeMap<String, String>, ReadError> {
        let s = self.summary()?;
        for index in &s.metadata_indexes {
            if index.name == "ftc" {
                let m = mcap::read::metadata(&self.map, index)
                    .map_err(|e| ReadError::Corrupt { path: self.p(), reason: e.to_string() })?;
                return Ok(m.metadata);
            }
        }
        Err(ReadError::NoMetadata { path: self.p() })
    }

    /// The attachments: name → bytes.
    pub fn attachments(&self) -> Result<Vec<(String, Vec<u8>)>, ReadError> {
        let s = self.summary()?;
        s.attachment_indexes
            .iter()
            .map(|index| {
                mcap::read::attachment(&self.map, index)
                    .map(|a| (a.name, a.data.into_owned()))
                    .map_err(|e| ReadError::Corrupt { path: self.p(), reason: e.to_string() })
            })
            .collect()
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
        let layout_ok = {
            let s = self.summary()?;
            let ch = &s.channels[&channel.id];
            ch.schema.as_ref().is_some_and(|sc| sc.data.as_ref() == codec::layout_json::<F>().as_bytes())
        };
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
        for m in mcap::MessageStream::new(&self.map).map_err(|e| self.corrupt(e))? {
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
        for m in mcap::MessageStream::new(&self.map).map_err(|e| self.corrupt(e))? {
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
        for m in mcap::MessageStream::new(&self.map).map_err(|e| self.corrupt(e))? {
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
/// allocation there; here it is an error.
fn scan(bytes: &[u8]) -> Result<(), String> {
    let le64 = |at: usize| bytes.get(at..at + 8).map(|b| u64::from_le_bytes(b.try_into().unwrap_or([0; 8])));
    let mut at = MAGIC.len();
    while at + 9 <= bytes.len().saturating_sub(MAGIC.len()) {
        let op = bytes[at];
        let len = le64(at + 1).unwrap_or(u64::MAX);
        let body = at + 9;
        let room = (bytes.len() - body) as u64;
        if len > room {
            return Err(format!("record 0x{op:02x} at byte {at} claims {len} bytes; {room} remain"));
        }
        if op == CHUNK {
            check_chunk(&bytes[body..body + len as usize])
                .map_err(|e| format!("the chunk at byte {at}: {e}"))?;
        }
        at = body + len as usize;
    }
    Ok(())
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
