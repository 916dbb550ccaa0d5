//! `ftcctl mcap-info FILE`: what a recording holds — its run, channels, message counts, time
//! range, each stream's cycles and the gaps between them, its attachments; and whether it is
//! truncated (its recorder never finished it), with the last cycle it holds.

use crate::{usage, Failure};
use clap::Args;
use controller_svc::recording::codec::Recorded;
use controller_svc::recording::{ReadError, Recording};
use ftc_shared::ipc::frames::{DriveFrame, EncoderFrame, PlantFrame, TelemetryFrame, TorqueFrame};
use serde::Serialize;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct McapInfoArgs {
    /// The recording (e.g. RUN/run.mcap).
    pub file: PathBuf,
    /// Print the figures as JSON.
    #[arg(long)]
    pub json: bool,
}

/// One stream's cycles.
#[derive(Debug, Serialize)]
struct StreamCycles {
    stream: &'static str,
    frames: usize,
    first_cycle: Option<u64>,
    last_cycle: Option<u64>,
    /// Cycles between the first and the last with no frame.
    missing_cycles: u64,
    /// Runs of missing cycles, as (first missing, count); the first 10.
    gaps: Vec<(u64, u64)>,
}

fn cycles_of<F: Recorded>(rec: &Recording) -> Result<StreamCycles, ReadError> {
    let frames: Vec<F> = rec.frames()?;
    let mut gaps = Vec::new();
    let mut missing = 0;
    for w in frames.windows(2) {
        let (a, b) = (w[0].cycle(), w[1].cycle());
        if b > a + 1 {
            missing += b - a - 1;
            if gaps.len() < 10 {
                gaps.push((a + 1, b - a - 1));
            }
        }
    }
    Ok(StreamCycles {
        stream: F::STREAM.as_str(),
        frames: frames.len(),
        first_cycle: frames.first().map(Recorded::cycle),
        last_cycle: frames.last().map(Recorded::cycle),
        missing_cycles: missing,
        gaps,
    })
}

#[derive(Debug, Serialize)]
struct Info {
    file: String,
    /// The recorder never finished the file: it holds the frames up to `last_cycle`.
    truncated: bool,
    /// The last cycle every stream with frames holds (each stream's own is in `streams`).
    last_cycle: Option<u64>,
    metadata: std::collections::BTreeMap<String, String>,
    messages: u64,
    start_ns: u64,
    end_ns: u64,
    channels: Vec<Channel>,
    streams: Vec<StreamCycles>,
    attachments: Vec<(String, usize)>,
}

#[derive(Debug, Serialize)]
struct Channel {
    id: u16,
    topic: String,
    message_encoding: String,
    schema: String,
    schema_encoding: String,
    messages: u64,
}

fn info(args: &McapInfoArgs) -> Result<Info, ReadError> {
    let rec = Recording::open(&args.file)?;
    rec.check_ftc()?;
    let (start_ns, end_ns, messages) = rec.time_range()?;
    let channels = rec
        .channels()?
        .into_iter()
        .map(|c| Channel {
            id: c.id,
            topic: c.topic,
            message_encoding: c.message_encoding,
            schema: c.schema_name,
            schema_encoding: c.schema_encoding,
            messages: c.messages,
        })
        .collect();
    let streams = vec![
        cycles_of::<EncoderFrame>(&rec)?,
        cycles_of::<TorqueFrame>(&rec)?,
        cycles_of::<DriveFrame>(&rec)?,
        cycles_of::<PlantFrame>(&rec)?,
        cycles_of::<TelemetryFrame>(&rec)?,
    ];
    let attachments = rec.attachments()?.into_iter().map(|(n, d)| (n, d.len())).collect();
    Ok(Info {
        file: args.file.display().to_string(),
        truncated: rec.is_truncated(),
        last_cycle: streams.iter().filter_map(|s| s.last_cycle).min(),
        metadata: rec.metadata()?,
        messages,
        start_ns,
        end_ns,
        channels,
        streams,
        attachments,
    })
}

pub fn run(args: &McapInfoArgs) -> Result<(), Failure> {
    let i = info(args).map_err(usage)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&i).map_err(crate::runtime)?);
        return Ok(());
    }
    let m = |k: &str| i.metadata.get(k).cloned().unwrap_or_default();
    println!(
        "{}: rig {}, {} run of {} at {} Hz, {} cycles",
        i.file,
        m("rig"),
        m("mode"),
        m("law"),
        m("rate_hz"),
        m("cycles")
    );
    let span = i.end_ns.saturating_sub(i.start_ns) as f64 / 1e9;
    let start = if m("start_wall_ns").parse::<u64>().unwrap_or(0) > 0 {
        humantime::format_rfc3339_micros(std::time::UNIX_EPOCH + std::time::Duration::from_nanos(i.start_ns))
            .to_string()
    } else {
        format!("{:.6} s", i.start_ns as f64 / 1e9)
    };
    println!("{} messages, log time from {start} over {span:.3} s", i.messages);
    if i.truncated {
        let last = i.last_cycle.map_or("none".to_owned(), |k| k.to_string());
        println!(
            "truncated: its recorder never finished it (killed, or out of disk); its complete chunks hold \
             every stream up to cycle {last}"
        );
    }
    println!("\n{:<4} {:<18} {:<12} {:<24} {:>10}", "id", "topic", "encoding", "schema", "messages");
    for c in &i.channels {
        println!(
            "{:<4} {:<18} {:<12} {:<24} {:>10}",
            c.id, c.topic, c.message_encoding, c.schema, c.messages
        );
    }
    println!(
        "\n{:<10} {:>9} {:>12} {:>12} {:>8}  gaps (first missing cycle × count)",
        "stream", "frames", "first cycle", "last cycle", "missing"
    );
    for s in &i.streams {
        let opt = |v: Option<u64>| v.map(|c| c.to_string()).unwrap_or_else(|| "—".into());
        let gaps: Vec<String> = s.gaps.iter().map(|(c, n)| format!("{c}×{n}")).collect();
        println!(
            "{:<10} {:>9} {:>12} {:>12} {:>8}  {}",
            s.stream,
            s.frames,
            opt(s.first_cycle),
            opt(s.last_cycle),
            s.missing_cycles,
            if gaps.is_empty() { "none".to_owned() } else { gaps.join(", ") }
        );
    }
    let att: Vec<String> = i.attachments.iter().map(|(n, b)| format!("{n} ({b} B)")).collect();
    println!("\nattachments: {}", if att.is_empty() { "none".to_owned() } else { att.join(", ") });
    Ok(())
}
