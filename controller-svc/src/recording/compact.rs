//! A lockstep `up` writes only its frames' raw bytes, uncompressed, while the run goes
//! ([`Live::RawFirst`]: the rig keeps both CPUs busy, and the JSON text and lz4 were most of the
//! recorder's work there). Once the run is over the file is copied here: each raw message is
//! followed by its JSON twin, and the chunks are lz4 — the records a live `Lz4` recorder writes,
//! in the same order. A recorder killed mid-run leaves the raw part, which reads like any other.
//!
//! [`Live::RawFirst`]: super::writer::Live::RawFirst

use super::codec::{self, JsonWriter, RAW_ENCODING};
use ftc_shared::ipc::stream::Stream;
use mcap::records::Record;
use std::collections::HashMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

/// Copies the finished MCAP file `from` into `to` with lz4 chunks, adding the JSON message of
/// every raw frame (at period `period_ns`); the error says what failed.
pub fn lz4_with_json(from: &Path, to: &Path, library: &str, period_ns: u64) -> Result<(), String> {
    let file = File::open(from).map_err(|e| format!("cannot read {}: {e}", from.display()))?;
    // SAFETY: read-only, and the file is this process's own, finished and no longer written.
    let map =
        unsafe { memmap2::Mmap::map(&file) }.map_err(|e| format!("cannot map {}: {e}", from.display()))?;
    let out = File::create(to).map_err(|e| format!("cannot write {}: {e}", to.display()))?;
    let mut w = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Lz4))
        .profile("")
        .library(library)
        .create(BufWriter::new(out))
        .map_err(|e| e.to_string())?;
    let mut twins = Twins { period_ns, ..Twins::default() };
    for record in mcap::read::ChunkFlattener::new(&map).map_err(|e| e.to_string())? {
        if !copy(&mut w, record.map_err(|e| e.to_string())?, &mut twins)? {
            break;
        }
    }
    w.finish().map_err(|e| e.to_string())?;
    Ok(())
}

/// Which JSON channel each raw channel's frames get their twins on.
#[derive(Default)]
struct Twins {
    /// Stream name → raw channel id, JSON channel id, as the channels are met.
    raw: HashMap<String, u16>,
    json: HashMap<String, u16>,
    /// Raw channel id → its stream and JSON channel.
    pairs: HashMap<u16, (Stream, u16)>,
    json_text: JsonWriter,
    period_ns: u64,
}

impl Twins {
    fn channel(&mut self, c: &mcap::records::Channel) {
        let Some(stream) = c.metadata.get("ftc_stream").and_then(|s| stream_named(s)) else { return };
        let name = stream.as_str().to_owned();
        if c.message_encoding == RAW_ENCODING {
            self.raw.insert(name.clone(), c.id);
        } else if c.message_encoding == "json" {
            self.json.insert(name.clone(), c.id);
        }
        if let (Some(&raw), Some(&json)) = (self.raw.get(&name), self.json.get(&name)) {
            self.pairs.insert(raw, (stream, json));
        }
    }

    /// The JSON twin of a message on `channel`, with its channel id, when it is a raw frame.
    fn of(&mut self, channel: u16, data: &[u8]) -> Option<(u16, &[u8])> {
        let &(stream, json) = self.pairs.get(&channel)?;
        codec::json_of_raw(&mut self.json_text, stream, data, self.period_ns).map(|body| (json, body))
    }
}

fn stream_named(name: &str) -> Option<Stream> {
    [Stream::Encoder, Stream::Torque, Stream::Drive, Stream::Plant, Stream::Telemetry]
        .into_iter()
        .find(|s| s.as_str() == name)
}

/// Writes one record of the data section again (a raw frame with its JSON twin); false at its
/// end (the summary is the writer's).
fn copy<W: std::io::Write + std::io::Seek>(
    w: &mut mcap::Writer<W>,
    record: Record<'_>,
    twins: &mut Twins,
) -> Result<bool, String> {
    let same = |want: u16, got: u16, what: &str| {
        if want == got {
            Ok(())
        } else {
            Err(format!("{what} {want} came out as {got}"))
        }
    };
    match record {
        Record::Schema { header, data } => same(
            header.id,
            w.add_schema(&header.name, &header.encoding, &data).map_err(|e| e.to_string())?,
            "schema",
        )?,
        Record::Channel(c) => {
            twins.channel(&c);
            same(
                c.id,
                w.add_channel(c.schema_id, &c.topic, &c.message_encoding, &c.metadata)
                    .map_err(|e| e.to_string())?,
                "channel",
            )?
        }
        Record::Message { header, data } => {
            w.write_to_known_channel(&header, &data).map_err(|e| e.to_string())?;
            if let Some((json, body)) = twins.of(header.channel_id, &data) {
                let twin = mcap::records::MessageHeader { channel_id: json, ..header };
                w.write_to_known_channel(&twin, body).map_err(|e| e.to_string())?
            }
        }
        Record::Metadata(m) => w.write_metadata(&m).map_err(|e| e.to_string())?,
        Record::Attachment { header, data, .. } => {
            let a = mcap::Attachment {
                log_time: header.log_time,
                create_time: header.create_time,
                name: header.name,
                media_type: header.media_type,
                data,
            };
            w.attach(&a).map_err(|e| e.to_string())?
        }
        Record::DataEnd(_) => return Ok(false),
        _ => {}
    }
    Ok(true)
}
