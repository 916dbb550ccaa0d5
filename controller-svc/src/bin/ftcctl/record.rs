//! `ftcctl record --rig NAME --out FILE.mcap`: a recorder process of its own, attached to a
//! running rig. It asks the rig for its mode and rate, reads the five streams from taps of their
//! own (never a cycle thread), and writes them as they come until `--duration`, the run's end, the
//! rig's going, or Ctrl-C. In real time its taps hold seconds of frames and overflow safely, so it
//! never slows the rig: what it could not keep is counted by cycle (gaps) and said at the end. In
//! lockstep a tap loses nothing, and the rig waits for a recorder that falls 4096 frames behind.

use crate::{runtime, usage, Failure};
use clap::Args;
use controller_svc::recording::tap::{Tap, STREAMS};
use controller_svc::recording::{AttachedFile, McapLog, RunInfo};
use ftc_shared::config::control::LawName;
use ftc_shared::config::{Mode, RigConfig};
use ftc_shared::ipc::frames::{status, DriveFrame, EncoderFrame, PlantFrame, TelemetryFrame, TorqueFrame};
use ftc_shared::ipc::stream::{RigNode, Stream};
use ftc_shared::ipc::{bridge, control};
use ftc_shared::platform::stop::StopFlag;
use std::path::PathBuf;
use std::time::{Duration, Instant};

#[derive(Args, Debug)]
pub struct RecordArgs {
    /// The rig (its services are ftc/<rig>/…).
    #[arg(long)]
    pub rig: String,
    /// The MCAP file to write (written as FILE.part until it is complete).
    #[arg(long)]
    pub out: PathBuf,
    /// Stop after S seconds. Default: until the run ends, the rig goes, or Ctrl-C.
    #[arg(long, value_name = "S")]
    pub duration: Option<f64>,
    /// The rig's config, attached (with its URDF) so `ftcctl replay` needs no --config.
    #[arg(long)]
    pub config: Option<PathBuf>,
}

/// The rig goes: no encoder frame for this long after the first.
const GONE_AFTER: Duration = Duration::from_secs(3);

pub fn run(args: &RecordArgs) -> Result<(), Failure> {
    if let Some(d) = args.duration {
        if !(d > 0.0 && d.is_finite()) {
            return Err(usage(format!("--duration {d}: a positive number of seconds")));
        }
    }
    let cfg = args.config.as_ref().map(|p| RigConfig::load(p).map_err(usage)).transpose()?;
    let rig = &args.rig;
    let ask = Duration::from_secs(2);
    let not_running = |what: &str, e: &dyn std::fmt::Display| {
        runtime(format!(
            "rig {rig}: its {what} does not answer ({e}); is the rig running? (ftcctl up --rig {rig} …)"
        ))
    };
    let ctl = control::call(rig, control::ControlRequest::new(control::request::STATUS), ask)
        .map_err(|e| not_running("controller", &e))?;
    let br = bridge::call(rig, bridge::request::STATUS, ask).map_err(|e| not_running("bridge", &e))?;
    let mode = if ctl.mode == 1 { Mode::Realtime } else { Mode::Lockstep };
    let law =
        u8::try_from(ctl.active).ok().and_then(LawName::from_id).map(LawName::as_str).unwrap_or("unknown");
    let info = RunInfo {
        rig: rig.clone(),
        mode: if mode == Mode::Realtime { "realtime" } else { "lockstep" }.to_owned(),
        law: law.to_owned(),
        rate_hz: br.rate_hz,
        cycles: 0,
        start_wall_ns: 0,
    };
    if let Some(c) = &cfg {
        if c.file().rig.rate_hz != br.rate_hz {
            return Err(usage(format!(
                "--config runs at {} Hz; rig {rig} runs at {} Hz",
                c.file().rig.rate_hz,
                br.rate_hz
            )));
        }
    }
    let stop =
        StopFlag::install().map_err(|e| runtime(format!("cannot install the signal handlers: {e}")))?;
    let node = RigNode::new(rig, &format!("record-{}", std::process::id()), mode).map_err(runtime)?;
    let encoder_in = node.guest::<EncoderFrame>(Stream::Encoder).map_err(runtime)?;
    let torque_in = node.guest::<TorqueFrame>(Stream::Torque).map_err(runtime)?;
    let drive_in = node.guest::<DriveFrame>(Stream::Drive).map_err(runtime)?;
    let plant_in = node.guest::<PlantFrame>(Stream::Plant).map_err(runtime)?;
    let telemetry_in = node.guest::<TelemetryFrame>(Stream::Telemetry).map_err(runtime)?;
    let log = McapLog::create(&args.out, &info).map_err(runtime)?;
    let mut tap = Tap::new(log, mode, None);
    // The taps opened one after another while the rig ran: what they hold already starts at
    // different cycles. Set it aside; every stream is recorded from the cycle after its newest.
    let mut newest = None::<u64>;
    let mut seen = |k: u64| newest = Some(newest.map_or(k, |n: u64| n.max(k)));
    let setup = (|| -> Result<(), ftc_shared::ipc::IpcError> {
        while let Some(f) = encoder_in.try_recv()? {
            seen(f.k);
        }
        while let Some(f) = torque_in.try_recv()? {
            seen(f.k);
        }
        while let Some(f) = telemetry_in.try_recv()? {
            seen(f.k);
        }
        while let Some(f) = plant_in.try_recv()? {
            seen(f.k.saturating_sub(1));
        }
        while let Some(f) = drive_in.try_recv()? {
            seen(f.k);
        }
        Ok(())
    })();
    setup.map_err(runtime)?;
    tap.start_after(newest);
    eprintln!(
        "ftcctl record: rig {rig} ({}, {law}, {} Hz) → {}; Ctrl-C ends it",
        info.mode,
        br.rate_hz,
        args.out.display()
    );
    let (t0, mut last_frame, mut ended) = (Instant::now(), Instant::now(), None::<Instant>);
    let mut progress = Instant::now();
    let why = loop {
        let mut got = 0;
        let r = (|| -> Result<(), ftc_shared::ipc::IpcError> {
            while let Some(f) = encoder_in.try_recv()? {
                got += 1;
                if f.status & status::END != 0 {
                    ended.get_or_insert_with(Instant::now);
                }
                tap.encoder(&f);
            }
            while let Some(f) = torque_in.try_recv()? {
                got += 1;
                tap.torque(&f);
            }
            while let Some(f) = telemetry_in.try_recv()? {
                got += 1;
                tap.telemetry(&f);
            }
            while let Some(f) = plant_in.try_recv()? {
                got += 1;
                tap.plant(&f);
            }
            while let Some(f) = drive_in.try_recv()? {
                got += 1;
                tap.drive(&f);
            }
            Ok(())
        })();
        r.map_err(runtime)?;
        if got > 0 {
            last_frame = Instant::now();
        }
        if stop.is_set() {
            break "interrupted";
        }
        if args.duration.is_some_and(|d| t0.elapsed().as_secs_f64() >= d) {
            break "--duration reached";
        }
        // The run's last frames follow its end frame closely.
        if ended.is_some_and(|t| t.elapsed() > Duration::from_millis(300)) {
            break "the run ended";
        }
        if last_frame.elapsed() > GONE_AFTER && !encoder_in.has_publisher() {
            break "the rig is gone";
        }
        if progress.elapsed() > Duration::from_secs(5) {
            let c = tap.counts();
            eprintln!("ftcctl record: {} encoder frames, {} telemetry frames so far", c[0], c[4]);
            progress = Instant::now();
        }
        if got == 0 {
            let nap =
                if mode == Mode::Realtime { Duration::from_millis(2) } else { Duration::from_micros(200) };
            std::thread::sleep(nap);
        }
    };
    let (counts, gaps) = (tap.counts(), tap.gaps());
    let log = tap.finish().map_err(runtime)?;
    let files = match &cfg {
        Some(c) => config_files(c)?,
        None => Vec::new(),
    };
    let path = log.finish(&files).map_err(runtime)?;
    let listed: Vec<String> = STREAMS.iter().zip(counts).map(|(s, n)| format!("{s} {n}")).collect();
    println!("recorded {} ({why}): {} frames", path.display(), listed.join(", "));
    let lost: u64 = gaps.iter().sum();
    if lost > 0 {
        let per: Vec<String> =
            STREAMS.iter().zip(gaps).filter(|(_, g)| *g > 0).map(|(s, g)| format!("{s} {g}")).collect();
        println!(
            "{lost} cycles missing between recorded frames (gaps by cycle): {} — cycles the rig skipped (stalls) or never answered, or frames this recorder could not keep; the rig's own report tells which",
            per.join(", ")
        );
    } else {
        println!("no gaps: every cycle between the first and the last recorded on every stream");
    }
    if cfg.is_none() {
        println!("no config attached: replay it with `ftcctl replay {} --config FILE`", path.display());
    }
    Ok(())
}

/// The config (as a run folder holds it: the URDF named beside it) and the URDF.
fn config_files(cfg: &RigConfig) -> Result<Vec<AttachedFile>, Failure> {
    let urdf_name = cfg
        .urdf_path()
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "robot.urdf".into());
    let toml = cfg.to_toml(std::path::Path::new(&urdf_name)).map_err(usage)?;
    let urdf =
        std::fs::read(cfg.urdf_path()).map_err(|e| runtime(format!("{}: {e}", cfg.urdf_path().display())))?;
    Ok(vec![
        ("config.toml".to_owned(), "application/toml", toml.into_bytes()),
        (urdf_name, "application/xml", urdf),
    ])
}
