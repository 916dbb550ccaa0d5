//! `ftcctl record --rig NAME --out FILE.mcap`: a recorder process of its own, attached to a
//! running rig. It asks the rig for its mode and rate, reads the five streams from taps of their
//! own (never a cycle thread), and writes them as they come until `--duration`, the run's end, the
//! rig's going, or Ctrl-C. In real time its taps hold seconds of frames and overflow safely, so it
//! never slows the rig: what it could not keep is counted by cycle (gaps) and said at the end. In
//! lockstep a tap loses nothing, and the rig waits for a recorder that falls 4096 frames behind.

use crate::{runtime, usage, Failure};
use clap::Args;
use controller_svc::recording::foxglove::Arm;
use controller_svc::recording::tap::{Tap, STREAMS};
use controller_svc::recording::{AttachedFile, McapLog, RunInfo};
use ftc_shared::config::control::LawName;
use ftc_shared::config::{Mode, RigConfig};
use ftc_shared::ipc::frames::{status, DriveFrame, EncoderFrame, PlantFrame, TelemetryFrame, TorqueFrame};
use ftc_shared::ipc::stream::{Inlet, RigNode, Stream};
use ftc_shared::ipc::{bridge, control, IpcError};
use ftc_shared::platform::stop::StopFlag;
use std::path::{Path, PathBuf};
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

/// The rig's five streams, each read as a guest.
struct Inlets {
    encoder: Inlet<EncoderFrame>,
    torque: Inlet<TorqueFrame>,
    drive: Inlet<DriveFrame>,
    plant: Inlet<PlantFrame>,
    telemetry: Inlet<TelemetryFrame>,
}

impl Inlets {
    fn open(node: &RigNode) -> Result<Self, Failure> {
        Ok(Inlets {
            encoder: node.guest(Stream::Encoder).map_err(runtime)?,
            torque: node.guest(Stream::Torque).map_err(runtime)?,
            drive: node.guest(Stream::Drive).map_err(runtime)?,
            plant: node.guest(Stream::Plant).map_err(runtime)?,
            telemetry: node.guest(Stream::Telemetry).map_err(runtime)?,
        })
    }

    /// The taps opened one after another while the rig ran: what they hold already starts at
    /// different cycles. Sets it aside and returns the newest cycle seen.
    fn set_aside(&self) -> Result<Option<u64>, IpcError> {
        let mut newest = None::<u64>;
        let mut seen = |k: u64| newest = Some(newest.map_or(k, |n: u64| n.max(k)));
        while let Some(f) = self.encoder.try_recv()? {
            seen(f.k);
        }
        while let Some(f) = self.torque.try_recv()? {
            seen(f.k);
        }
        while let Some(f) = self.telemetry.try_recv()? {
            seen(f.k);
        }
        while let Some(f) = self.plant.try_recv()? {
            seen(f.k.saturating_sub(1));
        }
        while let Some(f) = self.drive.try_recv()? {
            seen(f.k);
        }
        Ok(newest)
    }

    /// Everything that came, into the tap: how many frames, and whether the run's end came.
    fn pump(&self, tap: &mut Tap) -> Result<(usize, bool), IpcError> {
        let (mut got, mut end) = (0, false);
        while let Some(f) = self.encoder.try_recv()? {
            got += 1;
            end |= f.status & status::END != 0;
            tap.encoder(&f);
        }
        while let Some(f) = self.torque.try_recv()? {
            got += 1;
            tap.torque(&f);
        }
        while let Some(f) = self.telemetry.try_recv()? {
            got += 1;
            tap.telemetry(&f);
        }
        while let Some(f) = self.plant.try_recv()? {
            got += 1;
            tap.plant(&f);
        }
        while let Some(f) = self.drive.try_recv()? {
            got += 1;
            tap.drive(&f);
        }
        Ok((got, end))
    }
}

/// The rig's mode and what the recording says of it, from its controller's and bridge's status.
fn ask_rig(rig: &str) -> Result<(Mode, RunInfo), Failure> {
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
    let law = match u8::try_from(ctl.active).ok().and_then(LawName::from_id) {
        _ if ctl.supervisor != 0 => "supervisor",
        Some(l) => l.as_str(),
        None => "unknown",
    };
    let info = RunInfo {
        rig: rig.to_owned(),
        mode: if mode == Mode::Realtime { "realtime" } else { "lockstep" }.to_owned(),
        law: law.to_owned(),
        rate_hz: br.rate_hz,
        cycles: 0,
        start_wall_ns: 0,
        // The controller's thresholds; the joints' names and the URDF come with --config.
        arm: Arm { phi_upper: ctl.phi_upper, phi_lower: ctl.phi_lower, ..Arm::default() },
    };
    Ok((mode, info))
}

pub fn run(args: &RecordArgs) -> Result<(), Failure> {
    if let Some(d) = args.duration {
        if !(d > 0.0 && d.is_finite()) {
            return Err(usage(format!("--duration {d}: a positive number of seconds")));
        }
    }
    let cfg = args.config.as_ref().map(|p| RigConfig::load(p).map_err(usage)).transpose()?;
    let rig = &args.rig;
    let (mode, mut info) = ask_rig(rig)?;
    if let Some(c) = &cfg {
        info.arm = Arm { phi_upper: info.arm.phi_upper, phi_lower: info.arm.phi_lower, ..Arm::of(c) };
    }
    if let Some(c) = cfg.as_ref().filter(|c| c.file().rig.rate_hz != info.rate_hz) {
        return Err(usage(format!(
            "--config runs at {} Hz; rig {rig} runs at {} Hz",
            c.file().rig.rate_hz,
            info.rate_hz
        )));
    }
    let stop =
        StopFlag::install().map_err(|e| runtime(format!("cannot install the signal handlers: {e}")))?;
    let node = RigNode::new(rig, &format!("record-{}", std::process::id()), mode).map_err(runtime)?;
    let inlets = Inlets::open(&node)?;
    let files = match &cfg {
        Some(c) => config_files(c)?,
        None => Vec::new(),
    };
    let mut log = McapLog::create(&args.out, &info).map_err(runtime)?;
    log.attach_now(&files).map_err(runtime)?;
    let mut tap = Tap::new(log, mode, None);
    // Every stream is recorded from the cycle after the newest one its tap already held.
    tap.start_after(inlets.set_aside().map_err(runtime)?);
    eprintln!(
        "ftcctl record: rig {rig} ({}, {}, {} Hz) → {}; Ctrl-C ends it",
        info.mode,
        info.law,
        info.rate_hz,
        args.out.display()
    );
    let why = record(args, mode, &inlets, &mut tap, &stop)?;
    let (counts, gaps) = (tap.counts(), tap.gaps());
    let log = tap.finish().map_err(runtime)?;
    let path = log.finish(&[]).map_err(runtime)?;
    say_what_was_recorded(&path, why, counts, gaps, cfg.is_some());
    Ok(())
}

/// Records until the duration, the run's end, the rig's going or Ctrl-C; says which.
fn record(
    args: &RecordArgs,
    mode: Mode,
    inlets: &Inlets,
    tap: &mut Tap,
    stop: &StopFlag,
) -> Result<&'static str, Failure> {
    let (t0, mut last_frame, mut ended) = (Instant::now(), Instant::now(), None::<Instant>);
    let mut progress = Instant::now();
    loop {
        let (got, end) = inlets.pump(tap).map_err(runtime)?;
        if end {
            ended.get_or_insert_with(Instant::now);
        }
        if got > 0 {
            last_frame = Instant::now();
        }
        if stop.is_set() {
            return Ok("interrupted");
        }
        if args.duration.is_some_and(|d| t0.elapsed().as_secs_f64() >= d) {
            return Ok("--duration reached");
        }
        // The run's last frames follow its end frame closely.
        if ended.is_some_and(|t| t.elapsed() > Duration::from_millis(300)) {
            return Ok("the run ended");
        }
        if last_frame.elapsed() > GONE_AFTER && !inlets.encoder.has_publisher() {
            return Ok("the rig is gone");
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
    }
}

/// The closing lines: the frames per stream, the gaps by cycle, and how to replay it.
fn say_what_was_recorded(path: &Path, why: &str, counts: [u64; 5], gaps: [u64; 5], attached: bool) {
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
    if !attached {
        println!("no config attached: replay it with `ftcctl replay {} --config FILE`", path.display());
    }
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
