//! What every ftc process does around its work: announce readiness (a `ready` line on stdout,
//! which `ftcctl up` waits for), and stop in order on SIGTERM / SIGINT (signal-hook sets a flag;
//! the loops poll it between waits). iceoryx2's own handler is disabled so ours decides.

use std::io::Write;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

pub use crate::config::Role;
pub use crate::platform::stop::StopFlag;

/// The line a supervisor waits for.
pub const READY_LINE: &str = "ready";

/// Tells the supervisor (`ftcctl up`: a `ready` line; systemd: `READY=1`) that this process's
/// services are up.
pub fn announce_ready() {
    let mut out = std::io::stdout().lock();
    let _ = writeln!(out, "{READY_LINE}");
    let _ = out.flush();
    match crate::service::notify::Notifier::from_env() {
        Ok(n) => {
            if let Err(e) = n.send("READY=1\nSTATUS=services up") {
                tracing::warn!("sd_notify READY: {e}");
            }
        }
        Err(e) => tracing::warn!("NOTIFY_SOCKET is unusable: {e}"),
    }
}

/// `$STATE_DIRECTORY/<name>`: where a service under systemd leaves its part of the report.
pub fn state_file(name: &str) -> Option<std::path::PathBuf> {
    let dir = std::env::var_os("STATE_DIRECTORY")?;
    // systemd may list several, separated by ':'; the first is this unit's own.
    let first = dir.to_str()?.split(':').next()?.to_owned();
    (!first.is_empty()).then(|| std::path::Path::new(&first).join(name))
}

/// Writes a service's part of the report (JSON) to `path`, logging what happened.
/// The process's CPU use (`cpu`) is added to it.
pub fn write_part(path: &std::path::Path, mut part: serde_json::Value) {
    if let Some(map) = part.as_object_mut() {
        map.insert("cpu".to_owned(), serde_json::json!(crate::platform::cpu::used()));
    }
    let text = serde_json::to_string_pretty(&part).unwrap_or_default();
    match std::fs::write(path, text) {
        Ok(()) => tracing::info!("wrote {}", path.display()),
        Err(e) => tracing::error!("cannot write {}: {e}", path.display()),
    }
}

/// Logs to stderr through tracing; `RUST_LOG` overrides the default `info`.
pub fn init_logging() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    let ansi = std::io::IsTerminal::is_terminal(&std::io::stderr());
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(false)
        .with_ansi(ansi)
        .try_init();
}

/// Loads a config file and applies a `--rig` override, for a service's command line.
pub fn load_config(
    path: &std::path::Path,
    rig: Option<&str>,
) -> Result<crate::config::RigConfig, crate::config::ConfigError> {
    let cfg = crate::config::RigConfig::load(path)?;
    match rig {
        Some(rig) => cfg.edit(|f| f.rig.name = rig.to_owned()),
        None => Ok(cfg),
    }
}

/// Why a service could not start.
#[derive(Debug, thiserror::Error)]
pub enum StartError {
    #[error("cannot install the signal handlers: {0}")]
    Signals(std::io::Error),
    #[error("the config requires real time and the OS refused: {refused}")]
    RealtimeRefused { refused: String },
    #[error(transparent)]
    Ipc(#[from] crate::ipc::IpcError),
    #[error("systemd notification socket: {0}")]
    Notify(std::io::Error),
}

/// What every ftc service has once it has started.
#[derive(Debug)]
pub struct Started {
    pub stop: StopFlag,
    pub node: crate::ipc::stream::RigNode,
    /// Real-time settings the OS refused (realtime mode), for the report.
    pub refused: Vec<String>,
    /// The service's loop beats it every iteration; the systemd watchdog is fed from it.
    pub heartbeat: crate::service::notify::Heartbeat,
    /// Set by SIGHUP (which would otherwise end the process): controller-svc reloads its laws.
    pub hangup: Arc<AtomicBool>,
}

/// The start-up every service shares: the stop flag, the real-time settings of the calling
/// (cycle) thread in realtime mode, and the iceoryx2 node `ftc-<rig>-<role>`.
pub fn start(cfg: &crate::config::RigConfig, role: Role) -> Result<Started, StartError> {
    crate::platform::cpu::mark_start();
    let stop = StopFlag::install().map_err(StartError::Signals)?;
    let hangup = Arc::new(AtomicBool::new(false));
    signal_hook::flag::register(signal_hook::consts::SIGHUP, Arc::clone(&hangup))
        .map_err(StartError::Signals)?;
    let refused = match cfg.file().rig.mode {
        crate::config::Mode::Realtime => {
            crate::platform::realtime::apply_logged(&cfg.file().realtime.for_role(role))
                .map_err(|refused| StartError::RealtimeRefused { refused })?
        }
        crate::config::Mode::Lockstep => Vec::new(),
    };
    let node = crate::ipc::stream::RigNode::new(&cfg.file().rig.name, role.as_str(), cfg.file().rig.mode)?;
    let heartbeat = crate::service::notify::Heartbeat::default();
    if let Some(interval) = crate::service::notify::watchdog_interval() {
        let notifier =
            std::sync::Arc::new(crate::service::notify::Notifier::from_env().map_err(StartError::Notify)?);
        crate::service::notify::supervise(
            notifier,
            heartbeat.clone(),
            role.process(),
            interval,
            stop.clone(),
        )
        .map_err(StartError::Notify)?;
        tracing::info!("feeding the systemd watchdog every {:?} while the loop runs", interval / 2);
    }
    Ok(Started { stop, node, refused, heartbeat, hangup })
}
