//! Writes `run.mcap` as a run goes: two channels per stream (`/encoder/raw` and `/encoder`, …),
//! lz4-compressed chunks closed and flushed at about 1 MiB or 1 s of log time, whichever comes
//! first (memory stays bounded on a day-long run; a killed recorder's `.part` holds every closed
//! chunk), and at the end the attachments (config, URDF, report), the metadata and the summary and
//! index sections, so a reader can seek. The file is written as `run.mcap.part` and renamed when
//! it is complete: a file named `.mcap` is always whole.
//!
//! A lockstep rig keeps both CPUs busy, and every microsecond the recorder spends there is taken
//! from the chain; so it can [spool](McapLog::spool_until_finish) instead: while the run goes each
//! frame's bytes are appended to `run.mcap.spool` (a copy, no encoding or compression), and
//! [`McapLog::finish`] writes the MCAP file from it, the same messages in the same order.

use super::codec::{self, JsonWriter, Recorded, LAYOUT_ENCODING, RAW_ENCODING};
use ftc_shared::ipc::frames::{DriveFrame, EncoderFrame, PlantFrame, TelemetryFrame, TorqueFrame};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufReader, BufWriter, Read, Write};
use std::path::{Path, PathBuf};

/// Target uncompressed chunk size.
const CHUNK_BYTES: u64 = 1 << 20;

/// A chunk is closed once it spans this much log time, full or not: a recorder killed mid-run
/// loses at most about a second (log time, not the wall's, so a lockstep file stays reproducible).
/// Both closes are the recorder's own (the MCAP writer's size limit is off), so one clock decides.
const CHUNK_SPAN_NS: u64 = 1_000_000_000;

/// The spool's write buffer: the recorder touches the disk once per this many bytes.
const SPOOL_BUFFER: usize = 1 << 20;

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
    /// Frames kept for [`McapLog::finish`] ([`McapLog::spool_until_finish`]).
    spool: Option<Spool>,
    /// Log time of the open chunk's first message, and its message bytes so far.
    chunk_since_ns: Option<u64>,
    chunk_bytes: u64,
}

/// Frames appended as they come, each as its stream's slot (1 byte), its publish time (8 bytes,
/// little-endian) and its raw bytes (the slot says how many).
struct Spool {
    path: PathBuf,
    file: BufWriter<File>,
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
            .chunk_size(None)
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
            spool: None,
            chunk_since_ns: None,
            chunk_bytes: 0,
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
        let slot = slot(F::STREAM);
        self.channels[slot].messages += 1;
        let Some(spool) = &mut self.spool else { return self.write(frame, published_ns) };
        let file = &mut spool.file;
        let written = file
            .write_all(&[slot as u8])
            .and_then(|()| file.write_all(&published_ns.to_le_bytes()))
            .and_then(|()| file.write_all(codec::raw(frame)));
        written.map_err(|e| RecordError::Io { path: spool.path.display().to_string(), reason: e.to_string() })
    }

    /// Writes `frame`'s two messages.
    fn write<F: Recorded>(&mut self, frame: &F, published_ns: u64) -> Result<(), RecordError> {
        let k = frame.cycle();
        let log_time = self.log_time_ns(k);
        let publish_time = if published_ns == 0 { log_time } else { published_ns };
        let ch = &mut self.channels[slot(F::STREAM)];
        let sequence = ch.sequence;
        ch.sequence = ch.sequence.wrapping_add(1);
        let (raw, json) = (ch.raw, ch.json);
        let tick_s = k as f64 * self.period_ns as f64 / 1e9;
        let header =
            |channel_id| mcap::records::MessageHeader { channel_id, sequence, log_time, publish_time };
        let p = &self.path;
        let err =
            |e: mcap::McapError| RecordError::Mcap { path: p.display().to_string(), reason: e.to_string() };
        let since = *self.chunk_since_ns.get_or_insert(log_time);
        if log_time.saturating_sub(since) >= CHUNK_SPAN_NS || self.chunk_bytes >= CHUNK_BYTES {
            self.writer.flush().map_err(err)?;
            (self.chunk_since_ns, self.chunk_bytes) = (Some(log_time), 0);
        }
        let bytes = codec::raw(frame);
        self.writer.write_to_known_channel(&header(raw), bytes).map_err(err)?;
        let body = self.json.message(frame, tick_s);
        // A message record: its opcode and length (9 bytes), its header (22) and its data.
        self.chunk_bytes += (2 * 31 + bytes.len() + body.len()) as u64;
        self.writer.write_to_known_channel(&header(json), body).map_err(err)
    }

    /// From now on, keep the frames in `run.mcap.spool` and write the MCAP file in
    /// [`McapLog::finish`]: for a lockstep rig, whose processes poll and keep both CPUs busy, the
    /// recorder only copies bytes while it runs. Memory stays bounded (a 1 MiB buffer); the spool
    /// is removed when the file is done.
    pub fn spool_until_finish(&mut self) -> Result<(), RecordError> {
        let path = self.path.with_extension("mcap.spool");
        let io =
            |e: std::io::Error| RecordError::Io { path: path.display().to_string(), reason: e.to_string() };
        let file = BufWriter::with_capacity(SPOOL_BUFFER, File::create(&path).map_err(io)?);
        self.spool = Some(Spool { path, file });
        Ok(())
    }

    /// Writes the spooled frames, in the order they came.
    fn write_spool(&mut self, spool: Spool) -> Result<(), RecordError> {
        let p = spool.path.display().to_string();
        let io = |e: std::io::Error| RecordError::Io { path: p.clone(), reason: e.to_string() };
        // Flushed and closed before it is read back.
        spool.file.into_inner().map_err(|e| io(e.into_error()))?;
        let mut from = BufReader::with_capacity(SPOOL_BUFFER, File::open(&spool.path).map_err(io)?);
        let mut bytes = [0u8; 1 + 8 + MAX_FRAME];
        loop {
            match from.read_exact(&mut bytes[..1]) {
                Ok(()) => {}
                Err(e) if e.kind() == std::io::ErrorKind::UnexpectedEof => break,
                Err(e) => return Err(io(e)),
            }
            let slot = usize::from(bytes[0]);
            let size =
                FRAME_SIZES.get(slot).copied().ok_or_else(|| io(std::io::ErrorKind::InvalidData.into()))?;
            from.read_exact(&mut bytes[1..9 + size]).map_err(io)?;
            let published_ns = u64::from_le_bytes(bytes[1..9].try_into().unwrap_or_default());
            let raw = &bytes[9..9 + size];
            match slot {
                0 => self.write_raw::<EncoderFrame>(raw, published_ns)?,
                1 => self.write_raw::<TorqueFrame>(raw, published_ns)?,
                2 => self.write_raw::<DriveFrame>(raw, published_ns)?,
                3 => self.write_raw::<PlantFrame>(raw, published_ns)?,
                _ => self.write_raw::<TelemetryFrame>(raw, published_ns)?,
            }
        }
        std::fs::remove_file(&spool.path).map_err(io)
    }

    fn write_raw<F: Recorded>(&mut self, raw: &[u8], published_ns: u64) -> Result<(), RecordError> {
        let frame: F = codec::from_raw(raw).ok_or_else(|| RecordError::Io {
            path: self.path.display().to_string(),
            reason: "a spooled frame has the wrong size".to_owned(),
        })?;
        self.write(&frame, published_ns)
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
        if let Some(spool) = self.spool.take() {
            self.write_spool(spool)?;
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
        let spool = self.spool.as_ref().map(|s| s.path.clone());
        drop(self);
        let _ = std::fs::remove_file(part);
        if let Some(spool) = spool {
            let _ = std::fs::remove_file(spool);
        }
    }
}

/// Bytes of each stream's frame, by slot.
const FRAME_SIZES: [usize; 5] = [
    size_of::<EncoderFrame>(),
    size_of::<TorqueFrame>(),
    size_of::<DriveFrame>(),
    size_of::<PlantFrame>(),
    size_of::<TelemetryFrame>(),
];

/// The largest frame.
const MAX_FRAME: usize = {
    let (mut max, mut i) = (0, 0);
    while i < FRAME_SIZES.len() {
        if FRAME_SIZES[i] > max {
            max = FRAME_SIZES[i];
        }
        i += 1;
    }
    max
};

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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::recording::reader::Recording;
    use bytemuck::Zeroable;

    fn info() -> RunInfo {
        RunInfo {
            rig: "writer-test".into(),
            mode: "lockstep".into(),
            law: "s-tsmc2".into(),
            rate_hz: 500.0,
            cycles: 3,
            start_wall_ns: 0,
        }
    }

    /// Three cycles of every stream, some with a publish time of their own.
    fn fill(log: &mut McapLog) {
        for k in 0..3u64 {
            let mut e = EncoderFrame::zeroed();
            (e.k, e.counts[1]) = (k, 100 + k as i32);
            log.record(&e, 0).unwrap();
            let mut t = TorqueFrame::zeroed();
            (t.k, t.tau_nm[0]) = (k, -1.5 * k as f64);
            log.record(&t, 1_000 + k).unwrap();
            let mut d = DriveFrame::zeroed();
            d.k = k;
            log.record(&d, 0).unwrap();
            let mut p = PlantFrame::zeroed();
            (p.k, p.q[2]) = (k, f64::NAN);
            log.record(&p, 0).unwrap();
            let mut m = TelemetryFrame::zeroed();
            m.k = k;
            log.record(&m, 0).unwrap();
        }
    }

    fn dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("ftc-writer-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn a_spooled_recording_has_the_same_messages_as_one_written_as_it_goes() {
        let d = dir("spool");
        let mut direct = McapLog::create(&d.join("direct.mcap"), &info()).unwrap();
        fill(&mut direct);
        let mut spooled = McapLog::create(&d.join("spooled.mcap"), &info()).unwrap();
        spooled.spool_until_finish().unwrap();
        fill(&mut spooled);
        assert!(d.join("spooled.mcap.spool").exists());
        assert_eq!(spooled.counts(), direct.counts());
        let (a, b) = (direct.finish(&[]).unwrap(), spooled.finish(&[]).unwrap());
        assert!(!d.join("spooled.mcap.spool").exists(), "the spool is removed once the file is done");
        let messages = |p: &Path| Recording::open(p).unwrap().messages().unwrap();
        let (a, b) = (messages(&a), messages(&b));
        assert_eq!(a.len(), 30);
        assert_eq!(a, b);
    }

    #[test]
    fn a_chunk_closes_after_a_second_of_log_time_and_is_on_disk_before_the_file_is_finished() {
        let d = dir("span");
        let mut log = McapLog::create(&d.join("run.mcap"), &info()).unwrap();
        // 2.5 s at 500 Hz of small frames: far below 1 MiB, so only the span closes chunks.
        for k in 0..1250u64 {
            let mut e = EncoderFrame::zeroed();
            e.k = k;
            log.record(&e, 0).unwrap();
        }
        // Unfinished, the part already holds the closed chunks: what a SIGKILL would leave.
        let part = std::fs::read(d.join("run.mcap.part")).unwrap();
        let chunks = part.windows(7).filter(|w| *w == b"\x03\0\0\0lz4").count();
        assert!(chunks >= 2, "{chunks} chunks on disk before finish");
        let done = log.finish(&[]).unwrap();
        let bytes = std::fs::read(done).unwrap();
        let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
        let spans: Vec<(u64, u64)> =
            summary.chunk_indexes.iter().map(|c| (c.message_start_time, c.message_end_time)).collect();
        assert_eq!(spans.len(), 3, "{spans:?}");
        assert!(spans.iter().all(|(a, b)| b - a < CHUNK_SPAN_NS), "{spans:?}");
    }

    #[test]
    fn an_abandoned_spooled_recording_leaves_no_file() {
        let d = dir("abandon");
        let mut log = McapLog::create(&d.join("run.mcap"), &info()).unwrap();
        log.spool_until_finish().unwrap();
        fill(&mut log);
        log.abandon();
        assert_eq!(std::fs::read_dir(&d).unwrap().count(), 0);
    }
}
