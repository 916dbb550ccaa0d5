//! Writes `run.mcap` as a run goes: two channels per stream (`/encoder/raw` and `/encoder`, …),
//! lz4-compressed chunks of about 1 MiB flushed as they fill (memory stays bounded on a day-long
//! run), and at the end the attachments (config, URDF, report), the metadata and the summary and
//! index sections, so a reader can seek. The file is written as `run.mcap.part` and renamed when
//! it is complete: a file named `.mcap` is always whole.

use super::codec::{self, JsonWriter, Recorded, LAYOUT_ENCODING, RAW_ENCODING};
use ftc_shared::ipc::frames::{DriveFrame, EncoderFrame, PlantFrame, TelemetryFrame, TorqueFrame};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

/// Target uncompressed chunk size.
const CHUNK_BYTES: u64 = 1 << 20;

/// Writing the recording failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RecordError {
    #[error("cannot write {path}: {reason}")]
    Io { path: String, reason: String },
    #[error("{path}: MCAP writer: {reason}")]
    Mcap { path: String, reason: String },
}

/// A file attached to a recording: name, media type, bytes.
pub type AttachedFile = (String, &'static str, Vec<u8>);

/// What the file says about its run (its `ftc` metadata record).
#[derive(Clone, Debug, PartialEq)]
pub struct RunInfo {
    pub rig: String,
    /// `lockstep`, `realtime`, `lockstep-in-process`, `replay`.
    pub mode: String,
    pub law: String,
    pub rate_hz: f64,
    /// The run's cycles (0: unknown, an attached recorder).
    pub cycles: u64,
    /// Wall-clock time of tick 0 (ns since the Unix epoch; 0 in lockstep, whose log times are
    /// k·T from 0).
    pub start_wall_ns: u64,
}

/// One stream's two channels and their sequence numbers.
#[derive(Clone, Copy, Debug, Default)]
struct Channels {
    raw: u16,
    json: u16,
    sequence: u32,
    messages: u64,
}

/// The recording of one run.
pub struct McapLog {
    writer: mcap::Writer<BufWriter<File>>,
    path: PathBuf,
    part: PathBuf,
    period_ns: u64,
    start_wall_ns: u64,
    info: RunInfo,
    /// Per stream, in `Stream` order: encoder, torque, drive, plant, telemetry.
    channels: [Channels; 5],
    json: JsonWriter,
    /// The JSON channels are derived from the raw ones when the run is done
    /// ([`McapLog::json_after_run`]).
    json_after: bool,
}

impl std::fmt::Debug for McapLog {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("McapLog").field("path", &self.path).finish_non_exhaustive()
    }
}

/// A stream's place in the recording order (encoder, torque, drive, plant, telemetry).
pub(super) fn slot(stream: ftc_shared::ipc::stream::Stream) -> usize {
    use ftc_shared::ipc::stream::Stream::*;
    match stream {
        Encoder => 0,
        Torque => 1,
        Drive => 2,
        Plant => 3,
        _ => 4,
    }
}

impl McapLog {
    /// Starts `path` (written as `path.part` until [`McapLog::finish`]).
    pub fn create(path: &Path, info: &RunInfo) -> Result<Self, RecordError> {
        let part = path.with_extension("mcap.part");
        let p = path.display().to_string();
        let file =
            File::create(&part).map_err(|e| RecordError::Io { path: p.clone(), reason: e.to_string() })?;
        let mcap_err = |e: mcap::McapError| RecordError::Mcap { path: p.clone(), reason: e.to_string() };
        let mut writer = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Lz4))
            .chunk_size(Some(CHUNK_BYTES))
            .profile("")
            .library(concat!("ftc ", env!("CARGO_PKG_VERSION")))
            .create(BufWriter::new(file))
            .map_err(mcap_err)?;
        let mut channels = [Channels::default(); 5];
        add::<EncoderFrame>(&mut writer, &mut channels).map_err(mcap_err)?;
        add::<TorqueFrame>(&mut writer, &mut channels).map_err(mcap_err)?;
        add::<DriveFrame>(&mut writer, &mut channels).map_err(mcap_err)?;
        add::<PlantFrame>(&mut writer, &mut channels).map_err(mcap_err)?;
        add::<TelemetryFrame>(&mut writer, &mut channels).map_err(mcap_err)?;
        let period_ns = (1e9 / info.rate_hz).round() as u64;
        Ok(McapLog {
            writer,
            path: path.to_owned(),
            part,
            period_ns,
            start_wall_ns: info.start_wall_ns,
            info: info.clone(),
            channels,
            json: JsonWriter::default(),
            json_after: false,
        })
    }

    /// The `ftc` metadata record, written at the end (real time learns tick 0's wall time late).
    fn metadata(&self) -> mcap::records::Metadata {
        let (info, period_ns) = (&self.info, self.period_ns);
        let metadata = BTreeMap::from([
            ("rig".to_owned(), info.rig.clone()),
            ("mode".to_owned(), info.mode.clone()),
            ("law".to_owned(), info.law.clone()),
            ("rate_hz".to_owned(), format!("{:?}", info.rate_hz)),
            ("period_ns".to_owned(), period_ns.to_string()),
            ("cycles".to_owned(), info.cycles.to_string()),
            ("joints".to_owned(), ftc_shared::JOINTS.to_string()),
            ("start_wall_ns".to_owned(), self.start_wall_ns.to_string()),
            ("ftc_version".to_owned(), env!("CARGO_PKG_VERSION").to_owned()),
        ]);
        mcap::records::Metadata { name: "ftc".into(), metadata }
    }

    /// The file this becomes.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Wall-clock time of tick 0 (real time: set once the first frame tells the rig's phase).
    pub fn set_start_wall_ns(&mut self, ns: u64) {
        self.start_wall_ns = ns;
    }

    /// Log time of cycle k: k·T from the run's start, plus its wall-clock time in real time.
    pub fn log_time_ns(&self, k: u64) -> u64 {
        self.start_wall_ns.saturating_add(k.saturating_mul(self.period_ns))
    }

    /// Records `frame` on its stream's two channels; `published_ns` is when it was sent (wall
    /// clock, ns) or 0 to use the log time.
    pub fn record<F: Recorded>(&mut self, frame: &F, published_ns: u64) -> Result<(), RecordError> {
        let k = frame.cycle();
        let log_time = self.log_time_ns(k);
        let publish_time = if published_ns == 0 { log_time } else { published_ns };
        let ch = &mut self.channels[slot(F::STREAM)];
        let sequence = ch.sequence;
        ch.sequence = ch.sequence.wrapping_add(1);
        ch.messages += 1;
        let (raw, json) = (ch.raw, ch.json);
        let tick_s = k as f64 * self.period_ns as f64 / 1e9;
        let header =
            |channel_id| mcap::records::MessageHeader { channel_id, sequence, log_time, publish_time };
        let p = &self.path;
        let err =
            |e: mcap::McapError| RecordError::Mcap { path: p.display().to_string(), reason: e.to_string() };
        self.writer.write_to_known_channel(&header(raw), codec::raw(frame)).map_err(err)?;
        if self.json_after {
            return Ok(());
        }
        let body = self.json.message(frame, tick_s);
        self.writer.write_to_known_channel(&header(json), body).map_err(err)
    }

    /// While the run goes, write the raw channels only; [`McapLog::finish`] then derives every
    /// JSON message from its raw one (same cycle, log time, publish time and sequence) by reading
    /// the file back, chunk by chunk. For a lockstep rig, whose processes poll and keep both CPUs
    /// busy: the recorder's JSON and most of its compression stay off them while they run.
    pub fn json_after_run(&mut self) {
        self.json_after = true;
    }

    /// The JSON channels from the raw ones written so far.
    fn derive_json(&mut self) -> Result<(), RecordError> {
        let p = self.path.display().to_string();
        let err = |e: mcap::McapError| RecordError::Mcap { path: p.clone(), reason: e.to_string() };
        let io = |e: std::io::Error| RecordError::Io { path: p.clone(), reason: e.to_string() };
        self.writer.flush().map_err(err)?;
        let file = File::open(&self.part).map_err(io)?;
        // SAFETY: read-only map of this writer's own file, which only grows past the mapped
        // length while the map lives.
        let map = unsafe { memmap2::Mmap::map(&file) }.map_err(io)?;
        let raw_ids: Vec<u16> = self.channels.iter().map(|c| c.raw).collect();
        for m in mcap::MessageStream::new(&map).map_err(err)? {
            // The file has no footer yet: the stream ends in an error after the last chunk.
            let Ok(m) = m else { break };
            let Some(slot) = raw_ids.iter().position(|id| *id == m.channel.id) else { continue };
            let header = mcap::records::MessageHeader {
                channel_id: self.channels[slot].json,
                sequence: m.sequence,
                log_time: m.log_time,
                publish_time: m.publish_time,
            };
            let data = &m.data;
            let body = match slot {
                0 => self.json_of::<EncoderFrame>(data),
                1 => self.json_of::<TorqueFrame>(data),
                2 => self.json_of::<DriveFrame>(data),
                3 => self.json_of::<PlantFrame>(data),
                _ => self.json_of::<TelemetryFrame>(data),
            };
            let Some(body) = body else { continue };
            let body = body.to_vec();
            self.writer.write_to_known_channel(&header, &body).map_err(err)?;
        }
        Ok(())
    }

    fn json_of<F: Recorded>(&mut self, raw: &[u8]) -> Option<&[u8]> {
        let frame: F = codec::from_raw(raw)?;
        let tick_s = frame.cycle() as f64 * self.period_ns as f64 / 1e9;
        Some(self.json.message(&frame, tick_s))
    }

    /// Messages recorded per stream (encoder, torque, drive, plant, telemetry).
    pub fn counts(&self) -> [u64; 5] {
        self.channels.map(|c| c.messages)
    }

    /// Attaches `files` (name, media type, bytes), writes the summary and index sections and
    /// renames the file into place.
    pub fn finish(mut self, files: &[AttachedFile]) -> Result<PathBuf, RecordError> {
        let p = self.path.display().to_string();
        let err = |e: mcap::McapError| RecordError::Mcap { path: p.clone(), reason: e.to_string() };
        let now = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos() as u64)
            .unwrap_or(0);
        if self.json_after {
            self.derive_json()?;
        }
        let metadata = self.metadata();
        self.writer.write_metadata(&metadata).map_err(err)?;
        for (name, media_type, data) in files {
            let attachment = mcap::Attachment {
                log_time: self.start_wall_ns,
                create_time: now,
                name: name.clone(),
                media_type: (*media_type).to_owned(),
                data: std::borrow::Cow::Borrowed(data),
            };
            self.writer.attach(&attachment).map_err(err)?;
        }
        self.writer.finish().map_err(err)?;
        drop(self.writer);
        std::fs::rename(&self.part, &self.path)
            .map_err(|e| RecordError::Io { path: p.clone(), reason: e.to_string() })?;
        Ok(self.path)
    }

    /// Leaves no half-written file behind (an interrupted run keeps what `finish` was given).
    pub fn abandon(self) {
        let part = self.part.clone();
        drop(self);
        let _ = std::fs::remove_file(part);
    }
}

/// Adds `F`'s two channels.
fn add<F: Recorded>(
    writer: &mut mcap::Writer<BufWriter<File>>,
    channels: &mut [Channels; 5],
) -> Result<(), mcap::McapError> {
    let stream = F::STREAM.as_str();
    let type_name = codec::type_name::<F>();
    let raw_schema = writer.add_schema(type_name, LAYOUT_ENCODING, codec::layout_json::<F>().as_bytes())?;
    let json_schema = writer.add_schema(type_name, "jsonschema", codec::json_schema::<F>().as_bytes())?;
    let meta = BTreeMap::from([("ftc_stream".to_owned(), stream.to_owned())]);
    let raw = writer.add_channel(raw_schema, &format!("/{stream}/raw"), RAW_ENCODING, &meta)?;
    let json = writer.add_channel(json_schema, &format!("/{stream}"), "json", &meta)?;
    channels[slot(F::STREAM)] = Channels { raw, json, sequence: 0, messages: 0 };
    Ok(())
}
