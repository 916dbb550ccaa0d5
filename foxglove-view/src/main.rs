//! `ftc-foxglove` (run as `ftcctl foxglove`): a live Foxglove view of a running rig, in a process
//! of its own so tokio and the Foxglove SDK never reach a real-time service.
//!
//! It reads the rig's streams as a guest (it never holds the rig, in lockstep or real time: a
//! frozen view only loses frames, counted as gaps) and serves the Foxglove WebSocket protocol
//! with the topics of `run.mcap` (`controller_svc::recording::foxglove`), every cycle: one layout
//! (`config/monitoring/foxglove-layout.json`) shows a running rig and a recording alike. With
//! `--allow-control` the rig's requests are Foxglove services too ([`services`]).

mod counts;
mod error;
mod pump;
mod services;

use clap::Parser;
use controller_svc::recording::foxglove::Arm;
use counts::Counts;
use error::ViewError;
use ftc_shared::config::RigConfig;
use ftc_shared::ipc::control::{self, ControlRequest};
use ftc_shared::platform::stop::StopFlag;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::time::Duration;

/// Loopback by default: nothing is reachable from the network unless asked for.
const DEFAULT_LISTEN: &str = "127.0.0.1:8765";

#[derive(Parser, Debug)]
#[command(
    name = "ftcctl foxglove",
    about = "A live Foxglove view of a running rig: the arm (foxglove.JointStates on /joint_states, \
             the reference on /joint_states/desired, the URDF on /robot_description), its signals \
             (/signals) and events (/log, foxglove.Log), every cycle",
    after_help = "Open Foxglove, connect to ws://HOST:PORT (Foxglove WebSocket) and load \
                  config/monitoring/foxglove-layout.json (docs/foxglove.md)."
)]
struct Args {
    /// The rig to view.
    #[arg(long)]
    rig: String,
    /// Where to serve the Foxglove WebSocket protocol, HOST:PORT (port 0: any free one).
    #[arg(long, value_name = "HOST:PORT", default_value = DEFAULT_LISTEN)]
    listen: String,
    /// Offer the rig's requests as services: switch (bumpless or hard), resume, stop, fault
    /// inject and clear. Without it the view is read-only: only /ftc/status is offered.
    #[arg(long)]
    allow_control: bool,
    /// The rig's config: the URDF the 3D panel draws (and its joints' names) and the ESO's
    /// thresholds. Without it, the joints are joint1…joint3 and no URDF is served.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// How long to wait for the rig to appear, seconds.
    #[arg(long, default_value_t = 30.0)]
    wait_s: f64,
}

fn main() -> ExitCode {
    let args = Args::parse();
    let counts = Arc::new(Counts::default());
    counts::init_tracing(counts.clone());
    match run(&args, &counts) {
        Ok(()) => ExitCode::SUCCESS,
        Err(why) => {
            eprintln!("ftcctl foxglove: {why}");
            ExitCode::from(why.exit_code())
        }
    }
}

fn run(args: &Args, counts: &Arc<Counts>) -> Result<(), ViewError> {
    let (host, port) = listen_addr(&args.listen)?;
    let cfg = args
        .config
        .as_ref()
        .map(|p| RigConfig::load(p).map_err(|e| ViewError::Config(e.to_string())))
        .transpose()?;
    let stop = StopFlag::install().map_err(|e| ViewError::Signals(e.to_string()))?;
    let Some(mode) = pump::wait_for_rig(&args.rig, Duration::from_secs_f64(args.wait_s.max(0.0)), &stop)?
    else {
        return Ok(());
    };
    let arm = arm(&args.rig, cfg.as_ref());
    if arm.urdf.is_none() {
        eprintln!(
            "ftcctl foxglove: no --config: /robot_description is not served (the 3D panel needs a URDF)"
        );
    }
    let ctx = foxglove::Context::new();
    let channels = pump::Channels::new(&ctx)?;
    let services = services::all(&args.rig, args.allow_control, counts.clone());
    let control = services::control_text(args.allow_control);
    let server = foxglove::WebSocketServer::new()
        .name(format!("ftc rig {}", args.rig))
        .bind(host.clone(), port)
        .context(&ctx)
        .capabilities([foxglove::websocket::Capability::Services])
        .supported_encodings(["json"])
        .services(services)
        .server_info(
            [("ftc.rig".to_owned(), args.rig.clone()), ("ftc.control".to_owned(), control.to_owned())].into(),
        )
        .start_blocking()
        .map_err(|e| ViewError::Serve { addr: args.listen.clone(), why: e.to_string() })?;
    eprintln!(
        "ftcctl foxglove: rig {} ({}) on ws://{}:{} · control {control} · Ctrl-C ends it",
        args.rig,
        format!("{mode:?}").to_lowercase(),
        host,
        server.port()
    );
    let result = pump::Pump::open(&args.rig, mode, arm, channels, counts.clone()).and_then(|mut p| {
        ftc_shared::service::process::announce_ready();
        p.run(&stop)
    });
    server.stop().wait_blocking();
    eprintln!("ftcctl foxglove: {}", counts.summary());
    result
}

/// HOST:PORT, checked.
fn listen_addr(text: &str) -> Result<(String, u16), ViewError> {
    let bad = || ViewError::Listen(text.to_owned());
    let (host, port) = text.rsplit_once(':').ok_or_else(bad)?;
    let port: u16 = port.parse().map_err(|_| bad())?;
    let host = host.trim_start_matches('[').trim_end_matches(']');
    if host.is_empty() {
        return Err(bad());
    }
    Ok((host.to_owned(), port))
}

/// The arm: from the config when given; the thresholds from the controller otherwise.
fn arm(rig: &str, cfg: Option<&RigConfig>) -> Arm {
    if let Some(c) = cfg {
        return Arm::of(c);
    }
    match control::call(rig, ControlRequest::new(control::request::STATUS), Duration::from_secs(2)) {
        Ok(r) => Arm { phi_upper: r.phi_upper, phi_lower: r.phi_lower, ..Arm::default() },
        Err(e) => {
            eprintln!("ftcctl foxglove: the controller does not answer ({e}): no thresholds on /signals");
            Arm::default()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn listen_addresses_are_checked() {
        assert_eq!(listen_addr("127.0.0.1:8765").ok(), Some(("127.0.0.1".into(), 8765)));
        assert_eq!(listen_addr("[::1]:0").ok(), Some(("::1".into(), 0)));
        for bad in ["8765", "host:", ":80", "h:99999"] {
            assert!(listen_addr(bad).is_err(), "{bad}");
        }
    }
}
