//! A lockstep `up` writes its recording's chunks uncompressed, without CRCs or message indexes,
//! while the run goes ([`Live::Plain`]: the rig keeps both CPUs busy, and lz4 and the CRCs were a
//! third of the recorder's work there) and has them rewritten here once the run is over: the same
//! records in the same order, in lz4 chunks with their CRCs and indexes. A recorder killed mid-run
//! leaves the uncompressed part, which reads like any other.
//!
//! [`Live::Plain`]: super::writer::Live::Plain

use mcap::records::Record;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

/// Copies the finished MCAP file `from` into `to` with lz4 chunks; the error says what failed.
pub fn lz4(from: &Path, to: &Path, library: &str) -> Result<(), String> {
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
    for record in mcap::read::ChunkFlattener::new(&map).map_err(|e| e.to_string())? {
        if !copy(&mut w, record.map_err(|e| e.to_string())?)? {
            break;
        }
    }
    w.finish().map_err(|e| e.to_string())?;
    Ok(())
}

/// Writes one record of the data section again; false at its end (the summary is the writer's).
fn copy<W: std::io::Write + std::io::Seek>(
    w: &mut mcap::Writer<W>,
    record: Record<'_>,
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
        Record::Channel(c) => same(
            c.id,
            w.add_channel(c.schema_id, &c.topic, &c.message_encoding, &c.metadata)
                .map_err(|e| e.to_string())?,
            "channel",
        )?,
        Record::Message { header, data } => {
            w.write_to_known_channel(&header, &data).map_err(|e| e.to_string())?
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
