//! Writes `run.mcap` as a run goes, in every mode: first the channels, an `ftc.start` metadata
//! record (what the run is, as known at its start) and the files known then ([`McapLog::attach_now`]:
//! config, URDF); then two channels per stream (`/encoder/raw` and `/encoder`, …) in lz4 chunks
//! closed and flushed at about 1 MiB or half a second of log time, whichever comes first (memory
//! stays bounded on a day-long run, and a recorder killed mid-run leaves a `.part` whose every
//! closed chunk is readable: [`super::reader`] salvages it); at the end the `ftc` metadata, the
//! other attachments (reports) and the summary and index sections, so a reader can seek. The file
//! is written as `run.mcap.part` and renamed when it is complete: a file named `.mcap` is whole.

use super::codec::{self, FrameRef, JsonWriter, Recorded, LAYOUT_ENCODING, RAW_ENCODING};
use super::foxglove::{self, Arm, Event, Events, Topics};
use ftc_shared::ipc::frames::{DriveFrame, EncoderFrame, PlantFrame, TelemetryFrame, TorqueFrame};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

/// Target uncompressed chunk size.
const CHUNK_BYTES: u64 = 1 << 20;

/// A chunk is closed once it spans this much log time, full or not: a recorder killed mid-run
/// loses at most this and its last batch, well within a second (log time, not the wall's, so a
/// lockstep file stays reproducible).
/// Both closes are the recorder's own (the MCAP writer's size limit is off), so one clock decides.
const CHUNK_SPAN_NS: u64 = 500_000_000;

/// The file's write buffer: a chunk's worth, so the kernel sees few writes (it is flushed at
/// every chunk close all the same).
const WRITE_BUFFER_BYTES: usize = 1 << 18;

/// The metadata record written at the start: what the run is, as known then.
pub const START_METADATA: &str = "ftc.start";

/// The metadata record written at the end: the final word (tick 0's wall time, the cycles).
pub const FINAL_METADATA: &str = "ftc";

/// How the chunks are compressed while the run goes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Live {
    /// lz4 as they are written (real time, `sim`, `record`: the recorder has CPU to spare).
    Lz4,
    /// Uncompressed while the run goes, without CRCs or message indexes; [`McapLog::finish`]
    /// compresses and adds them ([`super::compact`]): a lockstep rig keeps both CPUs busy, and
    /// lz4 and the CRCs were a third of the recorder's work there (`benches/recorder.rs`). A
    /// killed recorder leaves a readable part (a torn chunk is found by its lengths).
    Plain,
}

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
    /// The arm, for the Foxglove topics ([`foxglove`]).
    pub arm: Arm,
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
    /// Names of the files attached so far ([`McapLog::attach_now`]).
    attached: Vec<String>,
    /// Log time of the open chunk's first message, and its message bytes so far.
    chunk_since_ns: Option<u64>,
    chunk_bytes: u64,
    live: Live,
    foxglove: Foxglove,
}

/// The Foxglove topics' channels ([`foxglove`]) and what writes them.
struct Foxglove {
    joint_states: u16,
    desired: u16,
    signals: u16,
    log: u16,
    robot_description: u16,
    applied: u16,
    /// Sequence numbers of the six channels, in that order.
    sequence: [u32; 6],
    topics: Topics,
    events: Events,
    /// This cycle's events (reused).
    found: Vec<Event>,
    described: bool,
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
    /// Starts `path` (written as `path.part` until [`McapLog::finish`]), lz4 as it goes.
    pub fn create(path: &Path, info: &RunInfo) -> Result<Self, RecordError> {
        Self::create_with(path, info, Live::Lz4)
    }

    /// Starts `path`, its chunks compressed as `live` says.
    pub fn create_with(path: &Path, info: &RunInfo, live: Live) -> Result<Self, RecordError> {
        let part = path.with_extension("mcap.part");
        let p = path.display().to_string();
        let file =
            File::create(&part).map_err(|e| RecordError::Io { path: p.clone(), reason: e.to_string() })?;
        let mcap_err = |e: mcap::McapError| RecordError::Mcap { path: p.clone(), reason: e.to_string() };
        let lz4 = live == Live::Lz4;
        let mut writer = mcap::WriteOptions::new()
            .compression(lz4.then_some(mcap::Compression::Lz4))
            .calculate_chunk_crcs(lz4)
            .calculate_data_section_crc(lz4)
            .emit_message_indexes(lz4)
            .chunk_size(None)
            .profile("")
            .library(concat!("ftc ", env!("CARGO_PKG_VERSION")))
            .create(BufWriter::with_capacity(WRITE_BUFFER_BYTES, file))
            .map_err(mcap_err)?;
        let mut channels = [Channels::default(); 5];
        add::<EncoderFrame>(&mut writer, &mut channels).map_err(mcap_err)?;
        add::<TorqueFrame>(&mut writer, &mut channels).map_err(mcap_err)?;
        add::<DriveFrame>(&mut writer, &mut channels).map_err(mcap_err)?;
        add::<PlantFrame>(&mut writer, &mut channels).map_err(mcap_err)?;
        add::<TelemetryFrame>(&mut writer, &mut channels).map_err(mcap_err)?;
        let foxglove = Foxglove::add(&mut writer, info.arm.clone()).map_err(mcap_err)?;
        let period_ns = (1e9 / info.rate_hz).round() as u64;
        let mut log = McapLog {
            writer,
            path: path.to_owned(),
            part,
            period_ns,
            start_wall_ns: info.start_wall_ns,
            info: info.clone(),
            channels,
            json: JsonWriter::default(),
            attached: Vec::new(),
            chunk_since_ns: None,
            chunk_bytes: 0,
            live,
            foxglove,
        };
        // On disk before the first frame, so a file cut short still says what it holds.
        let start = log.metadata(START_METADATA);
        log.writer.write_metadata(&start).map_err(mcap_err)?;
        log.writer.flush().map_err(mcap_err)?;
        Ok(log)
    }

    /// The `name` metadata record: `ftc.start` at the start, `ftc` at the end (real time learns
    /// tick 0's wall time late, and an attached recorder its cycles).
    fn metadata(&self, name: &str) -> mcap::records::Metadata {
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
        mcap::records::Metadata { name: name.into(), metadata }
    }

    /// Attaches `files` (name, media type, bytes) now, before the frames, so a file cut short
    /// carries them (the config a replay needs); [`McapLog::finish`] leaves out those it is given
    /// again.
    pub fn attach_now(&mut self, files: &[AttachedFile]) -> Result<(), RecordError> {
        for file in files {
            self.attach(file)?;
        }
        let p = &self.path;
        self.writer
            .flush()
            .map_err(|e| RecordError::Mcap { path: p.display().to_string(), reason: e.to_string() })
    }

    fn attach(&mut self, (name, media_type, data): &AttachedFile) -> Result<(), RecordError> {
        if self.attached.contains(name) {
            return Ok(());
        }
        let now = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos() as u64)
            .unwrap_or(0);
        let attachment = mcap::Attachment {
            log_time: self.start_wall_ns,
            create_time: now,
            name: name.clone(),
            media_type: (*media_type).to_owned(),
            data: std::borrow::Cow::Borrowed(data),
        };
        self.writer.attach(&attachment).map_err(|e| RecordError::Mcap {
            path: self.path.display().to_string(),
            reason: e.to_string(),
        })?;
        self.attached.push(name.clone());
        Ok(())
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
        self.channels[slot(F::STREAM)].messages += 1;
        let k = frame.cycle();
        let log_time = self.log_time_ns(k);
        let publish_time = if published_ns == 0 { log_time } else { published_ns };
        let ch = &mut self.channels[slot(F::STREAM)];
        let sequence = ch.sequence;
        ch.sequence = ch.sequence.wrapping_add(1);
        let (raw, json) = (ch.raw, ch.json);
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
        let body = self.json.message(frame, codec::tick_s(k, self.period_ns));
        // A message record: its opcode and length (9 bytes), its header (22) and its data.
        self.chunk_bytes += (2 * 31 + bytes.len() + body.len()) as u64;
        self.writer.write_to_known_channel(&header(json), body).map_err(err)?;
        let written = self.foxglove.record(&mut self.writer, frame.frame(), log_time).map_err(err)?;
        self.chunk_bytes += written;
        Ok(())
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
        let metadata = self.metadata(FINAL_METADATA);
        self.writer.write_metadata(&metadata).map_err(err)?;
        for file in files {
            self.attach(file)?;
        }
        self.writer.finish().map_err(err)?;
        drop(self.writer);
        let io = |e: std::io::Error| RecordError::Io { path: p.clone(), reason: e.to_string() };
        if self.live == Live::Plain {
            let packed = self.path.with_extension("mcap.lz4.part");
            let library = concat!("ftc ", env!("CARGO_PKG_VERSION"));
            super::compact::lz4(&self.part, &packed, library)
                .map_err(|reason| RecordError::Mcap { path: p.clone(), reason })?;
            std::fs::rename(&packed, &self.path).map_err(io)?;
            std::fs::remove_file(&self.part).map_err(io)?;
        } else {
            std::fs::rename(&self.part, &self.path).map_err(io)?;
        }
        Ok(self.path)
    }

    /// Leaves no half-written file behind (an interrupted run keeps what `finish` was given).
    pub fn abandon(self) {
        let part = self.part.clone();
        drop(self);
        let _ = std::fs::remove_file(part);
    }
}

impl Foxglove {
    /// Adds the Foxglove topics' channels.
    fn add(writer: &mut mcap::Writer<BufWriter<File>>, arm: Arm) -> Result<Self, mcap::McapError> {
        let meta = BTreeMap::new();
        let states = writer.add_schema(
            foxglove::JOINT_STATES_SCHEMA,
            foxglove::PROTOBUF,
            foxglove::JOINT_STATES_DESCRIPTOR,
        )?;
        let log = writer.add_schema(foxglove::LOG_SCHEMA, foxglove::PROTOBUF, foxglove::LOG_DESCRIPTOR)?;
        let signals =
            writer.add_schema(foxglove::SIGNALS_SCHEMA, "jsonschema", Arm::signals_schema().as_bytes())?;
        let urdf = writer.add_schema(
            foxglove::ROBOT_DESCRIPTION_SCHEMA,
            "jsonschema",
            Arm::robot_description_schema().as_bytes(),
        )?;
        let applied =
            writer.add_schema(foxglove::APPLIED_SCHEMA, "jsonschema", Arm::applied_schema().as_bytes())?;
        Ok(Foxglove {
            joint_states: writer.add_channel(states, foxglove::JOINT_STATES, foxglove::PROTOBUF, &meta)?,
            desired: writer.add_channel(states, foxglove::JOINT_STATES_DESIRED, foxglove::PROTOBUF, &meta)?,
            signals: writer.add_channel(signals, foxglove::SIGNALS, "json", &meta)?,
            log: writer.add_channel(log, foxglove::LOG, foxglove::PROTOBUF, &meta)?,
            robot_description: writer.add_channel(urdf, foxglove::ROBOT_DESCRIPTION, "json", &meta)?,
            applied: writer.add_channel(applied, foxglove::APPLIED, "json", &meta)?,
            sequence: [0; 6],
            topics: Topics::new(arm),
            events: Events::default(),
            found: Vec::new(),
            described: false,
        })
    }

    /// Writes what `frame` shows on the Foxglove topics at `log_time`; the bytes written.
    fn record(
        &mut self,
        writer: &mut mcap::Writer<BufWriter<File>>,
        frame: FrameRef<'_>,
        log_time: u64,
    ) -> Result<u64, mcap::McapError> {
        let mut put = |channel_id: u16, slot: usize, data: &[u8]| {
            let sequence = self.sequence[slot];
            self.sequence[slot] = sequence.wrapping_add(1);
            let header =
                mcap::records::MessageHeader { channel_id, sequence, log_time, publish_time: log_time };
            writer.write_to_known_channel(&header, data).map(|()| 31 + data.len() as u64)
        };
        let mut written = 0;
        match frame {
            FrameRef::Telemetry(t) => {
                if !self.described {
                    self.described = true;
                    if let Some(urdf) = self.topics.arm().robot_description() {
                        written += put(self.robot_description, 4, &urdf)?;
                    }
                }
                written += put(self.joint_states, 0, self.topics.joint_states(t, log_time))?;
                written += put(self.desired, 1, self.topics.desired(t, log_time))?;
                written += put(self.signals, 2, self.topics.signals(t))?;
                self.events.telemetry(t, self.topics.arm(), &mut self.found);
            }
            FrameRef::Drive(d) => {
                if let Some(applied) = self.topics.applied(d) {
                    written += put(self.applied, 5, applied)?;
                }
                self.events.drive(d, &mut self.found);
            }
            FrameRef::Plant(p) => self.events.plant(p, &mut self.found),
            FrameRef::Encoder(_) | FrameRef::Torque(_) => {}
        }
        for event in self.found.drain(..) {
            written += put(self.log, 3, &event.encode(log_time, "ftc"))?;
        }
        Ok(written)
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::recording::reader::{ReadError, Recording};
    use bytemuck::Zeroable;
    use ftc_shared::ipc::stream::Stream;

    fn info() -> RunInfo {
        RunInfo {
            rig: "writer-test".into(),
            mode: "lockstep".into(),
            law: "s-tsmc2".into(),
            rate_hz: 500.0,
            cycles: 3,
            start_wall_ns: 0,
            arm: Arm::default(),
        }
    }

    /// Three cycles of every stream, some with a publish time of their own.
    fn fill(log: &mut McapLog) {
        fill_cycles(log, 3);
    }

    fn fill_cycles(log: &mut McapLog, cycles: u64) {
        for k in 0..cycles {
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
    fn a_chunk_closes_after_half_a_second_of_log_time_and_is_on_disk_before_the_file_is_finished() {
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
        assert!(chunks >= 4, "{chunks} chunks on disk before finish");
        let done = log.finish(&[]).unwrap();
        let bytes = std::fs::read(done).unwrap();
        let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
        let spans: Vec<(u64, u64)> =
            summary.chunk_indexes.iter().map(|c| (c.message_start_time, c.message_end_time)).collect();
        // The channels' own chunk (closed by the start metadata), then one per half second.
        assert_eq!(spans.len(), 6, "{spans:?}");
        assert!(spans.iter().all(|(a, b)| b - a < CHUNK_SPAN_NS), "{spans:?}");
    }

    #[test]
    fn a_part_cut_anywhere_reads_back_as_truncated_with_a_prefix_of_the_frames() {
        let d = dir("cut");
        let mut log = McapLog::create(&d.join("run.mcap"), &info()).unwrap();
        log.attach_now(&[("config.toml".to_owned(), "application/toml", b"[rig]".to_vec())]).unwrap();
        for k in 0..1250u64 {
            let mut e = EncoderFrame::zeroed();
            e.k = k;
            log.record(&e, 0).unwrap();
            let mut t = TorqueFrame::zeroed();
            (t.k, t.tau_nm[1]) = (k, k as f64);
            log.record(&t, 0).unwrap();
        }
        // What a SIGKILL leaves: the closed chunks, and whatever the buffer had written of the next.
        let part = std::fs::read(d.join("run.mcap.part")).unwrap();
        let whole: Vec<EncoderFrame> = Recording::open(&log.finish(&[]).unwrap()).unwrap().frames().unwrap();
        let (mut read, mut refused) = (0, 0);
        for cut in (0..part.len()).step_by(997).chain([part.len()]) {
            let p = d.join(format!("cut-{cut}.mcap"));
            std::fs::write(&p, &part[..cut]).unwrap();
            match Recording::open(&p) {
                Ok(rec) => {
                    assert!(rec.is_truncated());
                    assert_eq!(rec.metadata().unwrap()["rig"], "writer-test", "the start's metadata");
                    assert_eq!(rec.attachments().unwrap()[0].0, "config.toml");
                    let enc: Vec<EncoderFrame> = rec.frames().unwrap();
                    let tau: Vec<TorqueFrame> = rec.frames().unwrap();
                    assert_eq!(enc[..], whole[..enc.len()], "a prefix, cut at {cut}");
                    assert!(tau.iter().zip(&enc).all(|(t, e)| t.k == e.k && t.tau_nm[1] == t.k as f64));
                    let counts = rec.channels().unwrap();
                    assert_eq!(
                        counts.iter().find(|c| c.topic == "/encoder").unwrap().messages,
                        enc.len() as u64
                    );
                    read += 1;
                }
                Err(e) => {
                    assert!(matches!(e, ReadError::Truncated { .. }), "cut at {cut}: {e}");
                    refused += 1;
                }
            }
        }
        assert!(read > 10 && refused > 0, "{read} read, {refused} refused");
    }

    #[test]
    fn a_plain_recording_is_compressed_at_finish_with_the_same_records_as_lz4() {
        let d = dir("plain");
        let files = [("config.toml".to_owned(), "application/toml", b"[rig]".to_vec())];
        let start = |live: Live| {
            let mut log = McapLog::create_with(&d.join(format!("{live:?}.mcap")), &info(), live).unwrap();
            log.attach_now(&files).unwrap();
            // Past a chunk's half second at 500 Hz: closed chunks are on disk before the finish.
            fill_cycles(&mut log, 600);
            log
        };
        let (a, b) = (start(Live::Lz4), start(Live::Plain));
        let part = std::fs::read(d.join("Plain.mcap.part")).unwrap();
        assert!(!part.windows(7).any(|w| w == b"\x03\0\0\0lz4"), "uncompressed while it goes");
        let partial = Recording::open(&d.join("Plain.mcap.part")).unwrap();
        assert!(partial.frames::<PlantFrame>().unwrap().len() >= 250, "closed chunks hold raw frames");
        assert!(partial.json(Stream::Plant).unwrap().len() >= 250, "and their JSON twins");
        let (a, b) = (a.finish(&[]).unwrap(), b.finish(&[]).unwrap());
        assert!(!d.join("Plain.mcap.part").exists() && !d.join("Plain.mcap.lz4.part").exists());
        let (ra, rb) = (Recording::open(&a).unwrap(), Recording::open(&b).unwrap());
        assert_eq!(ra.messages().unwrap(), rb.messages().unwrap());
        assert_eq!(ra.attachments().unwrap(), rb.attachments().unwrap());
        assert_eq!(ra.metadata().unwrap(), rb.metadata().unwrap());
        assert_eq!(ra.channels().unwrap(), rb.channels().unwrap());
        let bytes = std::fs::read(&b).unwrap();
        assert!(bytes.windows(7).any(|w| w == b"\x03\0\0\0lz4"), "lz4 once finished");
    }

    #[test]
    fn an_abandoned_recording_leaves_no_file() {
        let d = dir("abandon");
        let mut log = McapLog::create(&d.join("run.mcap"), &info()).unwrap();
        fill(&mut log);
        log.abandon();
        assert_eq!(std::fs::read_dir(&d).unwrap().count(), 0);
    }

    #[test]
    fn files_attached_at_the_start_are_on_disk_at_once_and_not_attached_twice() {
        let d = dir("attach");
        let mut log = McapLog::create(&d.join("run.mcap"), &info()).unwrap();
        let config = ("config.toml".to_owned(), "application/toml", b"[rig]".to_vec());
        log.attach_now(std::slice::from_ref(&config)).unwrap();
        let part = std::fs::read(d.join("run.mcap.part")).unwrap();
        assert!(part.windows(11).any(|w| w == b"config.toml"), "attached before any frame");
        assert!(part.windows(9).any(|w| w == START_METADATA.as_bytes()), "with the start metadata");
        fill(&mut log);
        let report = ("report.md".to_owned(), "text/markdown", b"# run".to_vec());
        let done = log.finish(&[config, report]).unwrap();
        let rec = Recording::open(&done).unwrap();
        let names: Vec<String> = rec.attachments().unwrap().into_iter().map(|(n, _)| n).collect();
        assert_eq!(names, ["config.toml", "report.md"]);
        assert_eq!(rec.metadata().unwrap()["cycles"], "3");
    }
}
