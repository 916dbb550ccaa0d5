//! systemd's notify protocol (`Type=notify`, sd_notify(3)), spoken directly: datagrams such as
//! `READY=1`, `STATUS=…`, `WATCHDOG=1`, `STOPPING=1` to the socket in `$NOTIFY_SOCKET` (a path, or
//! `@name` in the abstract namespace). Without the variable every call is a no-op, so the services
//! behave the same outside systemd.
//!
//! The watchdog is fed by a supervising thread that pings only while the service's loop is alive:
//! the loop beats a [`Heartbeat`] every iteration, and a ping goes out only if it beat since the
//! last look — a hung loop stops the pings, and systemd restarts the service.

use std::io;
use std::os::unix::net::{SocketAddr, UnixDatagram};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// Where notifications go (or nowhere).
#[derive(Debug)]
pub struct Notifier {
    target: Option<(UnixDatagram, SocketAddr)>,
}

fn address(spec: &str) -> io::Result<SocketAddr> {
    match spec.strip_prefix('@') {
        Some(name) => {
            use std::os::linux::net::SocketAddrExt;
            SocketAddr::from_abstract_name(name.as_bytes())
        }
        None => SocketAddr::from_pathname(spec),
    }
}

impl Notifier {
    /// From `$NOTIFY_SOCKET`; a notifier that does nothing when it is unset or empty.
    pub fn from_env() -> io::Result<Self> {
        match std::env::var("NOTIFY_SOCKET") {
            Ok(spec) if !spec.is_empty() => Notifier::to(&spec),
            _ => Ok(Notifier { target: None }),
        }
    }

    /// To the socket `spec` (a path, or `@name`).
    pub fn to(spec: &str) -> io::Result<Self> {
        let addr = address(spec)?;
        Ok(Notifier { target: Some((UnixDatagram::unbound()?, addr)) })
    }

    pub fn is_active(&self) -> bool {
        self.target.is_some()
    }

    /// Sends one notification (newline-separated `KEY=value` lines).
    pub fn send(&self, state: &str) -> io::Result<()> {
        match &self.target {
            Some((socket, addr)) => socket.send_to_addr(state.as_bytes(), addr).map(|_| ()),
            None => Ok(()),
        }
    }
}

/// The watchdog interval systemd asked for (`$WATCHDOG_USEC`, for this pid if `$WATCHDOG_PID`
/// is set); pings go out at half of it.
pub fn watchdog_interval() -> Option<Duration> {
    if let Ok(pid) = std::env::var("WATCHDOG_PID") {
        if pid.trim() != std::process::id().to_string() {
            return None;
        }
    }
    let usec: u64 = std::env::var("WATCHDOG_USEC").ok()?.trim().parse().ok()?;
    (usec > 0).then(|| Duration::from_micros(usec))
}

/// Beaten by a service's loop each iteration, with the cycle it is at (no allocation, no lock).
#[derive(Clone, Debug, Default)]
pub struct Heartbeat(Arc<(AtomicU64, AtomicU64)>);

impl Heartbeat {
    pub fn beat(&self, cycle: u64) {
        self.0 .0.fetch_add(1, Ordering::Relaxed);
        self.0 .1.store(cycle, Ordering::Relaxed);
    }

    /// (beats so far, latest cycle).
    pub fn read(&self) -> (u64, u64) {
        (self.0 .0.load(Ordering::Relaxed), self.0 .1.load(Ordering::Relaxed))
    }
}

/// Starts the supervising thread: every `interval / 2` it sends `WATCHDOG=1` and a `STATUS=` line
/// if the heartbeat moved since the last look, and only `STATUS=` saying it stalled if not.
/// Returns `None` when there is no watchdog to feed.
pub fn supervise(
    notifier: Arc<Notifier>,
    heartbeat: Heartbeat,
    role: &'static str,
    interval: Duration,
    stop: crate::platform::stop::StopFlag,
) -> io::Result<std::thread::JoinHandle<()>> {
    crate::platform::realtime::spawn_helper("watchdog", move || {
        let mut seen = heartbeat.read().0;
        let tick = interval / 2;
        while !stop.is_set() {
            std::thread::sleep(tick);
            let (beats, cycle) = heartbeat.read();
            let message = if beats != seen {
                format!("WATCHDOG=1\nSTATUS={role}: cycle {cycle}")
            } else {
                format!("STATUS={role}: loop stalled at cycle {cycle}")
            };
            seen = beats;
            if let Err(e) = notifier.send(&message) {
                tracing::warn!("sd_notify: {e}");
            }
        }
    })
}
