//! Child processes of `ftcctl up`: started next to ftcctl's own executable, ready when they print
//! `ready`, their last stderr lines kept for the error message, stopped with SIGTERM (then SIGKILL)
//! and always reaped. Each child gets PR_SET_PDEATHSIG, so none outlives a killed ftcctl.

use ftc_shared::config::Role;
use std::collections::VecDeque;
use std::io::{BufRead, BufReader};
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::mpsc::{self, Receiver};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

const TAIL_LINES: usize = 12;

/// Why a child of ftcctl could not be started or did not come up. A child that refused its own
/// arguments or config (its exit code 2) makes the verb's failure a usage error too.
#[derive(Debug, thiserror::Error)]
pub enum ChildError {
    #[error("cannot find ftcctl's own path: {0}")]
    OwnPath(#[source] std::io::Error),
    #[error("cannot find {name} next to ftcctl ({}); build the workspace: cargo build --release", path.display())]
    NotBuilt { name: String, path: PathBuf },
    #[error("cannot start {}: {source}", path.display())]
    Start { path: PathBuf, source: std::io::Error },
    /// `report`: the child, how it ended and its last stderr lines.
    #[error("{report}")]
    EndedBeforeReady { status: ExitStatus, report: String },
    #[error("{report}")]
    NotReady { report: String },
}

impl ChildError {
    /// ftcctl's exit code for it: 2 when the child refused what it was given, else 1.
    pub fn exit_code(&self) -> u8 {
        match self {
            ChildError::EndedBeforeReady { status, .. } if status.code() == Some(2) => 2,
            _ => 1,
        }
    }
}

/// A supervised child.
#[derive(Debug)]
pub struct Supervised {
    pub role: Role,
    /// The executable (`role.process()`).
    pub name: &'static str,
    child: Child,
    ready: Receiver<()>,
    tail: Arc<Mutex<VecDeque<String>>>,
    exited: Option<ExitStatus>,
}

/// The executable `name` next to this one.
pub fn sibling(name: &str) -> Result<PathBuf, ChildError> {
    let exe = std::env::current_exe().map_err(ChildError::OwnPath)?;
    let path = exe.parent().unwrap_or(Path::new(".")).join(name);
    if path.is_file() {
        Ok(path)
    } else {
        Err(ChildError::NotBuilt { name: name.to_owned(), path })
    }
}

/// "exit code 1", "killed by SIGKILL".
pub fn describe(status: &ExitStatus) -> String {
    match (status.code(), status.signal()) {
        (Some(c), _) => format!("exit code {c}"),
        (None, Some(9)) => "killed by SIGKILL".into(),
        (None, Some(15)) => "killed by SIGTERM".into(),
        (None, Some(s)) => format!("killed by signal {s}"),
        (None, None) => "ended".into(),
    }
}

impl Supervised {
    /// Starts `role`'s process with `args`; with `echo`, its stderr is copied to ours, prefixed.
    pub fn spawn(role: Role, args: &[&str], echo: bool) -> Result<Self, ChildError> {
        let name = role.process();
        let path = sibling(name)?;
        let mut cmd = Command::new(&path);
        cmd.args(args).stdin(Stdio::null()).stdout(Stdio::piped()).stderr(Stdio::piped());
        // SAFETY: prctl is async-signal-safe; it only asks the kernel to send SIGTERM to this
        // child when its parent (ftcctl) dies.
        unsafe {
            cmd.pre_exec(|| {
                libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
                Ok(())
            });
        }
        let mut child = cmd.spawn().map_err(|source| ChildError::Start { path: path.clone(), source })?;
        let (tx, ready) = mpsc::channel();
        if let Some(out) = child.stdout.take() {
            std::thread::spawn(move || {
                for line in BufReader::new(out).lines().map_while(Result::ok) {
                    if line.trim() == ftc_shared::service::process::READY_LINE {
                        let _ = tx.send(());
                    }
                }
            });
        }
        let tail = Arc::new(Mutex::new(VecDeque::with_capacity(TAIL_LINES)));
        if let Some(err) = child.stderr.take() {
            let tail = Arc::clone(&tail);
            std::thread::spawn(move || {
                for line in BufReader::new(err).lines().map_while(Result::ok) {
                    if echo {
                        eprintln!("[{name}] {line}");
                    }
                    if let Ok(mut t) = tail.lock() {
                        if t.len() == TAIL_LINES {
                            t.pop_front();
                        }
                        t.push_back(line);
                    }
                }
            });
        }
        Ok(Supervised { role, name, child, ready, tail, exited: None })
    }

    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// The exit status once it has ended (reaps it).
    pub fn poll(&mut self) -> Option<ExitStatus> {
        if self.exited.is_none() {
            self.exited = self.child.try_wait().ok().flatten();
        }
        self.exited
    }

    /// Waits for the `ready` line; an error names the child and how it ended.
    pub fn wait_ready(&mut self, timeout: Duration) -> Result<(), ChildError> {
        let start = Instant::now();
        loop {
            if self.ready.recv_timeout(Duration::from_millis(10)).is_ok() {
                return Ok(());
            }
            if let Some(status) = self.poll() {
                let report = self.failure(&format!("ended before it was ready ({})", describe(&status)));
                return Err(ChildError::EndedBeforeReady { status, report });
            }
            if start.elapsed() > timeout {
                let report = self.failure(&format!("was not ready within {} s", timeout.as_secs()));
                return Err(ChildError::NotReady { report });
            }
        }
    }

    /// "NAME STATE; its last stderr lines: …".
    pub fn failure(&self, what: &str) -> String {
        // Give the stderr reader a moment to take the dying process's last words.
        std::thread::sleep(Duration::from_millis(50));
        let tail: Vec<String> = self.tail.lock().map(|t| t.iter().cloned().collect()).unwrap_or_default();
        if tail.is_empty() {
            format!("{} (pid {}) {what}; it wrote nothing on stderr", self.name, self.pid())
        } else {
            format!(
                "{} (pid {}) {what}; its last stderr lines:\n    {}",
                self.name,
                self.pid(),
                tail.join("\n    ")
            )
        }
    }

    /// SIGTERM, then SIGKILL after `grace`; always reaps.
    pub fn terminate(&mut self, grace: Duration) -> Option<ExitStatus> {
        if self.poll().is_none() {
            // SAFETY: kill(2) on our own child's pid, which we have not reaped yet.
            unsafe { libc::kill(self.pid() as libc::pid_t, libc::SIGTERM) };
            let start = Instant::now();
            while self.poll().is_none() && start.elapsed() < grace {
                std::thread::sleep(Duration::from_millis(5));
            }
            if self.poll().is_none() {
                let _ = self.child.kill();
                self.exited = self.child.wait().ok();
            }
        }
        self.exited
    }
}

impl Drop for Supervised {
    fn drop(&mut self) {
        self.terminate(Duration::from_secs(2));
    }
}
