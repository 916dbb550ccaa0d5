//! `ftc-gateway` (run as `ftcctl gateway`): carries a rig between hosts over zenoh, in a process
//! of its own so the network never reaches a real-time service.
//!
//! On the rig's host (`--listen`, loopback by default) it puts the rig's streams on the link and
//! answers its request channels; on another host (`--connect`) it makes the rig appear as if it
//! were local: the same iceoryx2 streams and channels, so every `ftcctl` verb, a recorder and
//! `iox2` work there unchanged. With `--remote-controller` the controller runs on the other host:
//! its torque, telemetry and control channel come across the link instead.

mod answer;
mod carry;
mod channels;
mod cycle_key;
mod cycle_udp;
mod datagrams;
mod error;
mod hops;
mod import_end;
mod keys;
mod publish;
mod status;
mod streams;

use carry::Carry;
use channels::{Bridge, Channel, Control, Plant};
use clap::Parser;
use cycle_udp::CycleUdp;
use error::{CarryError, GatewayError, ThreadEnd};
use ftc_shared::config::Mode;
use ftc_shared::ipc::frames::{DriveFrame, EncoderFrame, PlantFrame, TelemetryFrame, TorqueFrame};
use ftc_shared::ipc::stream::{rig_mode, Stream};
use ftc_shared::platform::realtime::{self, RealtimeSettings};
use ftc_shared::platform::stop::StopFlag;
use serde::{Deserialize, Serialize};
use status::Counts;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::time::{Duration, Instant};
use zenoh::{Session, Wait};

/// The rig side's default endpoint: loopback, so nothing is reachable from the network unless
/// asked for.
const DEFAULT_LISTEN: &str = "tcp/127.0.0.1:7447";

#[derive(Parser, Debug)]
#[command(
    name = "ftcctl gateway",
    about = "Carry a rig between hosts over zenoh: its streams, its request channels and its telemetry as JSON",
    after_help = "On the rig's host:   ftcctl gateway --rig NAME [--listen tcp/ADDR:PORT] [--allow-control]\n\
                  On another host:     ftcctl gateway --rig NAME --connect tcp/ADDR:PORT\n\
                  Key expressions: ftc/<rig>/stream/<name>, ftc/<rig>/json/telemetry, \
                  ftc/<rig>/channel/<name>, ftc/<rig>/gateway/{rig,remote} (docs/two-hosts.md)."
)]
struct Args {
    /// The rig to carry.
    #[arg(long)]
    rig: String,
    /// The rig's host: the zenoh endpoint to listen on (default tcp/127.0.0.1:7447).
    #[arg(long, value_name = "ENDPOINT", conflicts_with = "connect")]
    listen: Option<String>,
    /// Another host: the rig host's gateway endpoint to connect to.
    #[arg(long, value_name = "ENDPOINT")]
    connect: Option<String>,
    /// The rig's host: let remote hosts change the rig (switch, reload, resume, stop, fault).
    #[arg(long, conflicts_with = "connect")]
    allow_control: bool,
    /// The rig's host: the controller runs on the other host (`ftcctl up --remote-controller`);
    /// its torque and telemetry come across the link. That host learns it from this gateway.
    #[arg(long, conflicts_with = "connect")]
    remote_controller: bool,
    /// A zenoh config file (JSON5), for zenoh's own TLS / mutual TLS and access control; the
    /// endpoint flags and the scouting settings are applied over it.
    #[arg(long, value_name = "FILE")]
    zenoh_config: Option<PathBuf>,
    /// SCHED_FIFO priority for the whole gateway (zenoh's threads too), 0: SCHED_OTHER. With a
    /// remote controller on hosts whose services run SCHED_FIFO, an ordinary gateway waits
    /// behind their polling for tens of milliseconds: give it one above the plant's (e.g. 75).
    #[arg(long, default_value_t = 0, value_parser = clap::value_parser!(u8).range(0..=99))]
    fifo_priority: u8,
    /// CPUs for the whole gateway (zenoh's threads too), e.g. `1` or `0,1`; default: any.
    #[arg(long, value_delimiter = ',', value_name = "CPU,...")]
    cpus: Vec<usize>,
    /// zenoh's batched transport with its QoS priorities instead of the default low-latency one
    /// (no batching, a frame written by the thread that puts it, no priorities), which halved the
    /// link's one-way trip and missed fewer deadlines in ten of eleven interleaved pairs
    /// (docs/two-hosts.md). Both gateways of a rig must use the same transport.
    #[arg(long)]
    batched: bool,
    /// The controller's host in real time: carry the torque in a thread of its own, woken by the
    /// stream's event, instead of polling for each answer in the encoder's import (the default,
    /// which saves each cycle that wake-up; docs/two-hosts.md). For comparison.
    #[arg(long)]
    torque_thread: bool,
    /// The thread that reads a cycle-path stream for the link (the rig's host: the encoder), and
    /// with the cycle over UDP the threads that read its datagrams, run at this SCHED_FIFO priority,
    /// on `--cycle-cpus`: e.g. the seat a local controller has (config/: 80 on CPU 1, beside the
    /// bridge, which yields to it while it polls for the torque). Default: 3 above
    /// `--fifo-priority` when that is set, so the cycle does not queue behind the gateway's other
    /// threads (zenoh's, the other streams'), which at 2 kHz cost it 150-300 µs a late cycle
    /// (docs/two-hosts.md); 0: the gateway's own priority and CPUs.
    #[arg(long, value_name = "PRIORITY", value_parser = clap::value_parser!(u8).range(0..=99))]
    cycle_fifo_priority: Option<u8>,
    /// The CPUs of that thread, e.g. `1`; default: the gateway's.
    #[arg(long, value_delimiter = ',', value_name = "CPU,...")]
    cycle_cpus: Vec<usize>,
    /// The rig's host, a remote controller in real time: where to take the cycle's datagrams.
    /// By default the cycle (the encoder out, the torque back) goes over a UDP socket bound beside
    /// the zenoh endpoint, at its next port (`--listen tcp/10.0.0.1:7447` → 10.0.0.1:7448), instead
    /// of zenoh's transport, whose round trip was 2-7x a bare UDP ping-pong's (docs/two-hosts.md).
    /// Each datagram is sealed (HMAC-SHA256, a counter against replays) with a key this gateway
    /// draws and tells the other host over zenoh (TLS where zenoh is configured for it), neither
    /// encrypted nor retransmitted. Every other stream and channel stays on zenoh; the other
    /// host follows without a flag.
    #[arg(long, value_name = "ADDR:PORT", requires = "remote_controller", conflicts_with = "cycle_on_zenoh")]
    cycle_udp: Option<SocketAddr>,
    /// The rig's host with a remote controller: keep the cycle on zenoh's transport, as every
    /// frame of a lockstep rig is (for a network that lets no UDP through, or for comparison).
    #[arg(long, requires = "remote_controller")]
    cycle_on_zenoh: bool,
    /// The rig's host, the cycle over UDP: the encoder's reader wakes 20 µs before each latch and
    /// polls up to this long for the frame (yielding each turn), which took the hop from the latch
    /// to gateway A's read from 35-50 µs p50 to 3-13 µs (docs/two-hosts.md); 0: it waits on the
    /// stream's event, a wake-up each frame.
    #[arg(long, default_value_t = 100, value_name = "US")]
    cycle_poll_us: u64,
    /// The rig's host, the cycle over UDP: one thread carries the whole cycle. The encoder's reader
    /// polls the socket for each frame's torque after sending it (yielding each turn, up to half
    /// a period), instead of a thread blocked in `recv`, which pays a wake-up each cycle.
    #[arg(long, requires = "remote_controller", conflicts_with = "cycle_on_zenoh")]
    cycle_one_thread: bool,
    /// How long to wait for the rig (or for the rig host's gateway), seconds.
    #[arg(long, default_value_t = 60.0)]
    wait_s: f64,
}

/// Which end of the link this gateway is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
enum Side {
    Rig,
    Remote,
}

impl Side {
    fn as_str(self) -> &'static str {
        match self {
            Side::Rig => "rig",
            Side::Remote => "remote",
        }
    }
}

/// What the rig host's gateway tells the other host, and every gateway's status.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct Info {
    rig: String,
    side: Side,
    mode: Mode,
    remote_controller: bool,
    allow_control: bool,
    /// Bytes of each stream's frame: both ends must be builds of one ftc.
    frame_bytes: [usize; 5],
    #[serde(default)]
    counts: Option<status::Snapshot>,
    /// The rig's host carries the cycle over UDP (`cycle_udp`).
    #[serde(default)]
    cycle_udp: Option<CycleUdpInfo>,
}

/// Where the rig's gateway takes the cycle's datagrams, and the run's key that seals them: in the
/// reply to a status query that asks for it (`?cycle_key`, as the other host's gateway does), so
/// a status shown or logged never carries it.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
struct CycleUdpInfo {
    bound: SocketAddr,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    key: Option<cycle_udp::CycleKey>,
}

/// The query parameter that asks a rig gateway's status for the cycle's key.
const CYCLE_KEY_PARAMETER: &str = "cycle_key";

const FRAME_BYTES: [usize; 5] = [
    std::mem::size_of::<EncoderFrame>(),
    std::mem::size_of::<TorqueFrame>(),
    std::mem::size_of::<DriveFrame>(),
    std::mem::size_of::<PlantFrame>(),
    std::mem::size_of::<TelemetryFrame>(),
];

/// Where each stream and channel lives: the rig's host has the plant and the bridge, the
/// controller's host the controller (the rig's host too, unless `remote_controller`).
#[derive(Debug, Clone, Copy)]
struct Plan {
    side: Side,
    mode: Mode,
    remote_controller: bool,
}

impl Plan {
    fn controller_here(&self) -> bool {
        (self.side == Side::Rig) != self.remote_controller
    }

    /// `stream` is produced on this host.
    fn produced_here(&self, stream: Stream) -> bool {
        match stream {
            Stream::Torque | Stream::Telemetry => self.controller_here(),
            _ => self.side == Side::Rig,
        }
    }

    /// The process of `channel` runs on this host.
    fn served_here(&self, channel: &str) -> bool {
        match channel {
            "control" => self.controller_here(),
            _ => self.side == Side::Rig,
        }
    }

    /// `stream` carries the cycle across the link: the controller is on the other side of it.
    fn cycle_path(&self, stream: Stream) -> bool {
        self.remote_controller && matches!(stream, Stream::Encoder | Stream::Torque)
    }
}

fn main() -> ExitCode {
    let args = Args::parse();
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| {
            tracing_subscriber::EnvFilter::new("info,zenoh=warn,zenoh::net::routing::hat=error")
        }))
        .with_writer(std::io::stderr)
        .init();
    match run(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(why) => {
            eprintln!("ftcctl gateway: {why}");
            ExitCode::from(why.exit_code())
        }
    }
}

/// The zenoh config: the file's, with this gateway's endpoint and no multicast scouting (a
/// gateway talks to the peer it is told of, not to whatever answers on the LAN).
fn zenoh_config(args: &Args) -> Result<zenoh::Config, GatewayError> {
    let mut config = match &args.zenoh_config {
        Some(path) => zenoh::Config::from_file(path)
            .map_err(|e| GatewayError::ConfigFile { path: path.clone(), why: e.to_string() })?,
        None => zenoh::Config::default(),
    };
    let mut set = |key: &'static str, value: String| match config.insert_json5(key, &value) {
        Ok(()) => Ok(()),
        Err(e) => Err(GatewayError::ConfigKey { key, value, why: e.to_string() }),
    };
    set("mode", "\"peer\"".into())?;
    set("scouting/multicast/enabled", "false".into())?;
    set("scouting/gossip/enabled", "false".into())?;
    if !args.batched {
        set("transport/unicast/lowlatency", "true".into())?;
        set("transport/unicast/qos/enabled", "false".into())?;
    }
    match &args.connect {
        Some(endpoint) => {
            set("connect/endpoints", serde_json::json!([endpoint]).to_string())?;
            set("listen/endpoints", "[]".into())?;
        }
        None => {
            let endpoint = args.listen.clone().unwrap_or_else(|| DEFAULT_LISTEN.to_owned());
            set("listen/endpoints", serde_json::json!([endpoint]).to_string())?;
        }
    }
    Ok(config)
}

/// Before zenoh starts its threads: they inherit the policy and the CPUs of the thread that
/// makes them.
fn apply_plan(priority: u8, cpus: &[usize]) {
    if priority > 0 || !cpus.is_empty() {
        let settings =
            RealtimeSettings { fifo_priority: priority, cpus: cpus.to_vec(), ..RealtimeSettings::default() };
        // Not `require`d: refusals are warned and the gateway carries on.
        let _ = realtime::apply_logged(&settings);
    }
}

/// How far above the gateway's own SCHED_FIFO priority the cycle path's threads sit by default.
const CYCLE_ABOVE: u8 = 3;

/// The cycle-path reader's own real-time settings: `--cycle-fifo-priority` (by default
/// [`CYCLE_ABOVE`] the gateway's own, when it has one) and `--cycle-cpus`.
fn cycle_seat(args: &Args) -> Option<RealtimeSettings> {
    let above = (args.fifo_priority > 0).then(|| args.fifo_priority.saturating_add(CYCLE_ABOVE).min(99));
    let priority = args.cycle_fifo_priority.or(above).unwrap_or(0);
    (priority > 0 || !args.cycle_cpus.is_empty()).then(|| RealtimeSettings {
        fifo_priority: priority.max(args.fifo_priority),
        cpus: args.cycle_cpus.clone(),
        ..RealtimeSettings::default()
    })
}

/// Which stream and channel lives on which host: from the rig itself, or from its gateway (and
/// then that gateway's UDP cycle path, if it has one).
fn plan(
    args: &Args,
    side: Side,
    session: &Session,
    stop: &StopFlag,
) -> Result<(Plan, Option<CycleUdpInfo>), GatewayError> {
    Ok(match side {
        Side::Rig => {
            let mode = wait_for_rig(args, stop)?;
            (Plan { side, mode, remote_controller: args.remote_controller }, None)
        }
        Side::Remote => {
            let info = wait_for_rig_gateway(session, args, stop)?;
            (Plan { side, mode: info.mode, remote_controller: info.remote_controller }, info.cycle_udp)
        }
    })
}

/// The UDP cycle path's socket: bound on the rig's host with a remote controller in real time
/// (lockstep needs every frame in order, zenoh's reliable channel), connected on the other host
/// when the rig's gateway has one (`theirs`).
fn cycle_udp(
    args: &Args,
    plan: &Plan,
    theirs: Option<CycleUdpInfo>,
) -> Result<Option<(CycleUdpInfo, CycleUdp)>, GatewayError> {
    match (plan.side, theirs) {
        (Side::Rig, _) if !plan.remote_controller || args.cycle_on_zenoh => Ok(None),
        (Side::Rig, _) if plan.mode == Mode::Lockstep => {
            if let Some(addr) = args.cycle_udp {
                tracing::warn!(
                    "--cycle-udp {addr}: a lockstep rig carries every frame; its cycle stays on zenoh"
                );
            }
            Ok(None)
        }
        (Side::Rig, _) => {
            let listen = args.listen.clone().unwrap_or_else(|| DEFAULT_LISTEN.to_owned());
            let addr = match args.cycle_udp {
                Some(addr) => addr,
                None => cycle_udp::default_bind(&listen).ok_or(GatewayError::CycleUdpBind { listen })?,
            };
            let link = CycleUdp::listen(addr, cycle_udp::CycleKey::random(), streams::TURN)
                .map_err(|source| GatewayError::CycleUdp { addr, source })?;
            let bound = link.local_addr().map_err(|source| GatewayError::CycleUdp { addr, source })?;
            tracing::info!("the cycle goes over UDP, sealed: datagrams taken at {bound}");
            Ok(Some((CycleUdpInfo { bound, key: Some(link.key()) }, link)))
        }
        (Side::Remote, Some(info)) => {
            let connect = args.connect.clone().unwrap_or_default();
            let key = info.key.ok_or(GatewayError::CycleUdpKey { bound: info.bound })?;
            let addr = cycle_udp::target(info.bound, &connect)
                .ok_or(GatewayError::CycleUdpTarget { bound: info.bound, connect })?;
            let link = CycleUdp::connect(addr, key, streams::TURN)
                .map_err(|source| GatewayError::CycleUdp { addr, source })?;
            tracing::info!("the cycle goes over UDP, sealed: datagrams sent to {addr}");
            Ok(Some((info, link)))
        }
        (Side::Remote, None) => Ok(None),
    }
}

fn run(args: Args) -> Result<(), GatewayError> {
    let stop = StopFlag::install().map_err(GatewayError::Signals)?;
    let side = if args.connect.is_some() { Side::Remote } else { Side::Rig };
    apply_plan(args.fifo_priority, &args.cpus);
    let session =
        zenoh::open(zenoh_config(&args)?).wait().map_err(|e| GatewayError::Session(e.to_string()))?;
    let (plan, theirs) = plan(&args, side, &session, &stop)?;
    let udp = cycle_udp(&args, &plan, theirs)?;
    let counts = Arc::new(Counts::default());
    let allow_control = args.allow_control || side == Side::Remote;
    let info = Info {
        rig: args.rig.clone(),
        side,
        mode: plan.mode,
        remote_controller: plan.remote_controller,
        allow_control: args.allow_control,
        frame_bytes: FRAME_BYTES,
        counts: None,
        // The key is the rig's gateway's to tell; the other host's status never carries it.
        cycle_udp: udp
            .as_ref()
            .map(|(info, _)| CycleUdpInfo { key: info.key.filter(|_| side == Side::Rig), ..*info }),
    };
    tracing::info!(
        "gateway for rig {} on the {} side, {:?}, remote controller {}, control from the network {}",
        args.rig,
        side.as_str(),
        plan.mode,
        plan.remote_controller,
        if args.allow_control { "allowed" } else { "refused" },
    );
    let mut threads = stream_threads(&plan, &session, (&args, udp.map(|(_, link)| link)), &counts, &stop)?;
    threads.push(channel_thread::<Control>(&plan, &session, &args.rig, allow_control, &counts, &stop)?);
    threads.push(channel_thread::<Bridge>(&plan, &session, &args.rig, allow_control, &counts, &stop)?);
    threads.push(channel_thread::<Plant>(&plan, &session, &args.rig, allow_control, &counts, &stop)?);
    let failure = serve_status(&session, &info, &counts, &mut threads, &stop)?;
    for (_, handle) in threads {
        let _ = handle.join();
    }
    tracing::info!("stopped; {}", counts.snapshot().line());
    match failure {
        Some(why) => Err(why),
        None => Ok(()),
    }
}

/// One thread per stream, carrying it out to zenoh or in from it.
fn stream_threads(
    plan: &Plan,
    session: &Session,
    (args, udp): (&Args, Option<CycleUdp>),
    counts: &Arc<Counts>,
    stop: &StopFlag,
) -> Result<Vec<Named>, GatewayError> {
    let rig = args.rig.as_str();
    let mut threads = Vec::new();
    let streams = [Stream::Encoder, Stream::Torque, Stream::Drive, Stream::Plant, Stream::Telemetry];
    let ring = Arc::new(hops::HandoverRing::default());
    let seat = cycle_seat(args);
    let answer = plan.side == Side::Remote
        && plan.remote_controller
        && plan.mode == Mode::Realtime
        && !args.torque_thread;
    let one_thread = plan.side == Side::Rig && udp.is_some() && args.cycle_one_thread;
    for (index, stream) in streams.into_iter().enumerate() {
        if (answer || one_thread) && stream == Stream::Torque {
            continue;
        }
        let cycle_udp = udp.clone().filter(|_| plan.cycle_path(stream));
        let carry = Carry {
            session: session.clone(),
            rig: rig.to_owned(),
            mode: plan.mode,
            counts: Arc::clone(counts),
            stop: stop.clone(),
            index,
            cycle_path: plan.cycle_path(stream),
            ring: (plan.cycle_path(stream) && plan.side == Side::Remote).then(|| Arc::clone(&ring)),
            answer: answer && stream == Stream::Encoder,
            take_torque: one_thread && stream == Stream::Encoder,
            seat: seat.clone().filter(|_| plan.cycle_path(stream)),
            poll: if stream == Stream::Encoder && cycle_udp.is_some() {
                Duration::from_micros(args.cycle_poll_us)
            } else {
                Duration::ZERO
            },
            udp: cycle_udp,
        };
        let out = plan.produced_here(stream);
        let name = format!("{} {}", if out { "out" } else { "in" }, stream.as_str());
        let thread = std::thread::Builder::new().name(name.clone());
        let handle = match stream {
            Stream::Encoder => thread.spawn(move || streams::carry::<EncoderFrame>(carry, stream, out)),
            Stream::Torque => thread.spawn(move || streams::carry::<TorqueFrame>(carry, stream, out)),
            Stream::Drive => thread.spawn(move || streams::carry::<DriveFrame>(carry, stream, out)),
            Stream::Plant => thread.spawn(move || streams::carry::<PlantFrame>(carry, stream, out)),
            _ => thread.spawn(move || streams::carry::<TelemetryFrame>(carry, stream, out)),
        }
        .map_err(GatewayError::Thread)?;
        threads.push((name, handle));
    }
    Ok(threads)
}

/// Says `ready`, answers the gateway's status queries and logs its counts every 10 s until a stop
/// or until a carrying thread ends on its own (a failure: it stops the rest and says why).
fn serve_status(
    session: &Session,
    info: &Info,
    counts: &Counts,
    threads: &mut Vec<Named>,
    stop: &StopFlag,
) -> Result<Option<GatewayError>, GatewayError> {
    let status_key = keys::gateway(&info.rig, info.side.as_str());
    let queryable = session
        .declare_queryable(&status_key)
        .wait()
        .map_err(|e| GatewayError::Zenoh { key: status_key.clone(), why: e.to_string() })?;
    // Like the services: `ready` on stdout once everything carries.
    {
        use std::io::Write;
        let mut out = std::io::stdout();
        let _ = writeln!(out, "ready").and_then(|()| out.flush());
    }
    let mut last_line = Instant::now();
    while !stop.is_set() {
        if let Ok(Some(query)) = queryable.recv_timeout(Duration::from_millis(100)) {
            let now = status_now(info, counts, query.parameters().contains_key(CYCLE_KEY_PARAMETER));
            let text = serde_json::to_string(&now).unwrap_or_default();
            if let Err(e) = query.reply(&status_key, text).wait() {
                tracing::warn!("{status_key}: {e}");
            }
        }
        if last_line.elapsed() >= Duration::from_secs(10) {
            last_line = Instant::now();
            tracing::info!("{}", counts.snapshot().line());
        }
        if let Some(i) = threads.iter().position(|(_, h)| h.is_finished() && !stop.is_set()) {
            let (thread, handle) = threads.swap_remove(i);
            let end = match handle.join() {
                Ok(Ok(())) => ThreadEnd::Returned,
                Ok(Err(why)) => ThreadEnd::Failed(why),
                Err(_) => ThreadEnd::Panicked,
            };
            stop.set();
            return Ok(Some(GatewayError::ThreadEnded { thread, end }));
        }
    }
    Ok(None)
}

/// The gateway's status now; the cycle's key only `with_key`.
fn status_now(info: &Info, counts: &Counts, with_key: bool) -> Info {
    let mut now = Info { counts: Some(counts.snapshot()), ..info.clone() };
    if let Some(udp) = now.cycle_udp.as_mut().filter(|_| !with_key) {
        udp.key = None;
    }
    now
}

type Named = (String, std::thread::JoinHandle<Result<(), CarryError>>);

/// The thread of one channel: its queryable where its process runs, else its local server.
fn channel_thread<C: Channel>(
    plan: &Plan,
    session: &Session,
    rig: &str,
    allow_control: bool,
    counts: &Arc<Counts>,
    stop: &StopFlag,
) -> Result<Named, GatewayError> {
    let (session, rig, counts, stop) = (session.clone(), rig.to_owned(), Arc::clone(counts), stop.clone());
    let here = plan.served_here(C::NAME);
    let name = format!("{} {}", if here { "queries" } else { "requests" }, C::NAME);
    let handle = std::thread::Builder::new()
        .name(name.clone())
        .spawn(move || {
            if here {
                channels::serve_queries::<C>(session, rig, allow_control, counts, stop)
            } else {
                channels::forward_requests::<C>(session, rig, counts, stop)
            }
        })
        .map_err(GatewayError::Thread)?;
    Ok((name, handle))
}

/// The rig's host: the rig's mode, once its bridge has made its streams.
fn wait_for_rig(args: &Args, stop: &StopFlag) -> Result<Mode, GatewayError> {
    let start = Instant::now();
    let mut said = false;
    loop {
        if let Some(mode) =
            rig_mode(&args.rig).map_err(|source| GatewayError::LookUp { rig: args.rig.clone(), source })?
        {
            return Ok(mode);
        }
        if !said {
            tracing::info!("waiting for rig {} on this host", args.rig);
            said = true;
        }
        if stop.is_set() || start.elapsed().as_secs_f64() > args.wait_s {
            return Err(GatewayError::NoRig { rig: args.rig.clone(), wait_s: args.wait_s });
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// The other host: the rig host's gateway's info, once it answers.
fn wait_for_rig_gateway(session: &Session, args: &Args, stop: &StopFlag) -> Result<Info, GatewayError> {
    let key = keys::gateway(&args.rig, Side::Rig.as_str());
    let selector = format!("{key}?{CYCLE_KEY_PARAMETER}");
    let start = Instant::now();
    let mut said = false;
    loop {
        let replies = session
            .get(&selector)
            .timeout(Duration::from_millis(500))
            .wait()
            .map_err(|e| GatewayError::Zenoh { key: key.clone(), why: e.to_string() })?;
        if let Ok(reply) = replies.recv() {
            if let Ok(sample) = reply.result() {
                let bytes = sample.payload().to_bytes();
                let info: Info = serde_json::from_slice(&bytes)
                    .map_err(|why| GatewayError::BadStatus { key: key.clone(), why })?;
                if info.frame_bytes != FRAME_BYTES {
                    return Err(GatewayError::OtherBuild { theirs: info.frame_bytes, ours: FRAME_BYTES });
                }
                return Ok(info);
            }
        }
        if !said {
            tracing::info!(
                "waiting for rig {}'s gateway at {}",
                args.rig,
                args.connect.as_deref().unwrap_or("")
            );
            said = true;
        }
        if stop.is_set() || start.elapsed().as_secs_f64() > args.wait_s {
            return Err(GatewayError::NoRigGateway {
                rig: args.rig.clone(),
                at: args.connect.clone().unwrap_or_default(),
                wait_s: args.wait_s,
            });
        }
        std::thread::sleep(Duration::from_millis(200));
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn the_status_carries_the_cycles_key_only_to_a_query_that_asks_for_it() {
        let key = cycle_udp::CycleKey::random();
        let info = Info {
            rig: "r".into(),
            side: Side::Rig,
            mode: Mode::Realtime,
            remote_controller: true,
            allow_control: false,
            frame_bytes: FRAME_BYTES,
            counts: None,
            cycle_udp: Some(CycleUdpInfo { bound: "10.0.0.1:7448".parse().unwrap(), key: Some(key) }),
        };
        let counts = Counts::default();
        let shown = serde_json::to_string(&status_now(&info, &counts, false)).unwrap();
        assert!(shown.contains("10.0.0.1:7448") && !shown.contains("\"key\""), "{shown}");
        let told = serde_json::to_string(&status_now(&info, &counts, true)).unwrap();
        let back: Info = serde_json::from_str(&told).unwrap();
        assert_eq!(back.cycle_udp.and_then(|u| u.key), Some(key));
        let without: Info = serde_json::from_str(&shown).unwrap();
        assert!(without.cycle_udp.is_some_and(|u| u.key.is_none()), "read back without a key");
    }

    #[test]
    fn the_cycle_sits_above_the_gateways_own_priority_unless_told_otherwise() {
        let seat = |argv: &[&str]| {
            let args = Args::try_parse_from([&["ftc-gateway", "--rig", "r"], argv].concat()).unwrap();
            cycle_seat(&args).map(|s| (s.fifo_priority, s.cpus))
        };
        assert_eq!(seat(&["--fifo-priority", "75"]), Some((78, vec![])));
        assert_eq!(seat(&["--fifo-priority", "98"]), Some((99, vec![])));
        assert_eq!(
            seat(&["--fifo-priority", "75", "--cycle-fifo-priority", "0"]),
            None,
            "0: the gateway's own"
        );
        assert_eq!(seat(&["--fifo-priority", "75", "--cycle-fifo-priority", "70"]), Some((75, vec![])));
        assert_eq!(seat(&["--cycle-fifo-priority", "80", "--cycle-cpus", "1"]), Some((80, vec![1])));
        assert_eq!(seat(&[]), None, "an ordinary gateway keeps ordinary cycle threads");
    }
}
