//! One ftc service started on its own, as systemd would start it (`--config`, `--rig`), for the
//! tests that kill, restart or watch services one by one. Its stderr goes to a log file.

use crate::bin;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

/// A running service; killed (SIGKILL) and reaped when dropped, so a failing test leaves no
/// process behind.
#[derive(Debug)]
pub struct Service {
    pub name: &'static str,
    pub child: Child,
    log: PathBuf,
}

/// Starts one service and waits for its `ready` line.
pub fn start(
    name: &'static str,
    cfg: &Path,
    rig: &str,
    dir: &Path,
    extra: &[&str],
    env: &[(&str, &str)],
) -> Service {
    start_cmd(Command::new(bin(name)), name, cfg, rig, dir, extra, env)
}

/// [`start`], on one of the test's hosts.
pub fn start_on(
    host: &crate::hosts::Host,
    name: &'static str,
    cfg: &Path,
    rig: &str,
    dir: &Path,
    extra: &[&str],
) -> Service {
    start_cmd(host.command(bin(name)), name, cfg, rig, dir, extra, &[])
}

/// A program started by `cmd` (a service, or a gateway), with its `ready` line waited for.
pub fn start_program(mut cmd: Command, name: &'static str, dir: &Path) -> Service {
    let log = log_path(name, dir);
    let mut child = cmd.stdout(Stdio::piped()).stderr(std::fs::File::create(&log).unwrap()).spawn().unwrap();
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    let first = lines.next().map(|l| l.unwrap());
    assert_eq!(
        first.as_deref(),
        Some("ready"),
        "{name} did not start: {}",
        std::fs::read_to_string(&log).unwrap_or_default()
    );
    Service { name, child, log }
}

fn log_path(name: &str, dir: &Path) -> PathBuf {
    static STARTED: AtomicU32 = AtomicU32::new(0);
    dir.join(format!("{name}-{}.log", STARTED.fetch_add(1, Ordering::Relaxed)))
}

fn start_cmd(
    mut cmd: Command,
    name: &'static str,
    cfg: &Path,
    rig: &str,
    dir: &Path,
    extra: &[&str],
    env: &[(&str, &str)],
) -> Service {
    cmd.args(["--config", cfg.to_str().unwrap(), "--rig", rig]).args(extra).envs(env.iter().copied());
    start_program(cmd, name, dir)
}

impl Drop for Service {
    fn drop(&mut self) {
        self.kill9();
    }
}

impl Service {
    pub fn kill9(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }

    /// SIGTERM, then SIGKILL after 5 s.
    pub fn terminate(&mut self) {
        let _ = Command::new("kill").args(["-TERM", &self.child.id().to_string()]).status();
        let start = Instant::now();
        while self.child.try_wait().unwrap().is_none() {
            if start.elapsed() > Duration::from_secs(5) {
                self.kill9();
                return;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// What it wrote to stderr so far.
    pub fn log(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }
}

/// A rig's three services, started in the order systemd starts them (plant, controller, bridge).
#[derive(Debug)]
pub struct Rig {
    pub plant: Service,
    pub controller: Service,
    pub bridge: Service,
}

/// Starts `rig`'s three services on `cfg`, each with its `ready` line waited for.
pub fn start_rig(cfg: &Path, rig: &str, dir: &Path) -> Rig {
    let plant = start("plant-sim", cfg, rig, dir, &[], &[]);
    let controller = start("controller-svc", cfg, rig, dir, &[], &[]);
    let bridge = start("hw-bridge", cfg, rig, dir, &[], &[]);
    Rig { plant, controller, bridge }
}
