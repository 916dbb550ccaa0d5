//! Two "hosts" on one machine for the network tests: each a network namespace with one end of a
//! veth pair (10.X.Y.1 and .2/24) and its own mount namespace, where `/dev/shm` and
//! `/tmp/iceoryx2` are tmpfs of its own, so the two share nothing but the link: a rig's
//! iceoryx2 services on host A are invisible on host B. Needs root (CI runs as root); every
//! namespace, link and mount is removed when the `TwoHosts` is dropped.

use std::path::PathBuf;
use std::process::{Command, Output, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};

/// Where the mount namespaces are pinned (a private bind mount, as `unshare --mount=FILE` needs).
const PIN_DIR: &str = "/run/ftc-test-ns";

/// One host: its network namespace, its pinned mount namespace and its address on the link.
#[derive(Debug)]
pub struct Host {
    pub netns: String,
    mount_ns: PathBuf,
    pub addr: String,
    /// Its end of the veth pair.
    pub link: String,
}

/// Hosts A and B, joined by one veth pair.
#[derive(Debug)]
pub struct TwoHosts {
    pub a: Host,
    pub b: Host,
}

fn run(program: &str, args: &[&str]) -> Result<(), String> {
    let out = Command::new(program)
        .args(args)
        .stdin(Stdio::null())
        .output()
        .map_err(|e| format!("{program}: {e}"))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(format!("{program} {}: {}", args.join(" "), String::from_utf8_lossy(&out.stderr).trim()))
    }
}

impl TwoHosts {
    /// Makes the two hosts, or says why it cannot (not root, no namespaces).
    pub fn new() -> Result<TwoHosts, String> {
        static MADE: AtomicU32 = AtomicU32::new(0);
        // SAFETY: geteuid has no preconditions.
        if unsafe { libc::geteuid() } != 0 {
            return Err(
                "the two-host tests make network and mount namespaces: run them as root (CI does)".into()
            );
        }
        let n = (std::process::id() % 200) * 50 + MADE.fetch_add(1, Ordering::Relaxed) % 50;
        let (x, y) = (100 + n / 250, n % 250 + 1);
        let tag = format!("ftc{}", std::process::id() % 100000 * 100 + n % 100);
        std::fs::create_dir_all(PIN_DIR).map_err(|e| format!("{PIN_DIR}: {e}"))?;
        if run("mountpoint", &["-q", PIN_DIR]).is_err() {
            run("mount", &["--bind", PIN_DIR, PIN_DIR])?;
            run("mount", &["--make-private", PIN_DIR])?;
        }
        let host = |side: &str, last: u32| Host {
            netns: format!("{tag}{side}"),
            mount_ns: PathBuf::from(PIN_DIR).join(format!("{tag}{side}.mnt")),
            addr: format!("10.{x}.{y}.{last}"),
            link: format!("v{}{side}", n),
        };
        let hosts = TwoHosts { a: host("a", 1), b: host("b", 2) };
        for h in [&hosts.a, &hosts.b] {
            run("ip", &["netns", "add", &h.netns])?;
            run("ip", &["-n", &h.netns, "link", "set", "lo", "up"])?;
            std::fs::write(&h.mount_ns, b"").map_err(|e| format!("{}: {e}", h.mount_ns.display()))?;
            let pin = format!("--mount={}", h.mount_ns.display());
            run(
                "unshare",
                &[
                    &pin,
                    "--propagation",
                    "private",
                    "sh",
                    "-c",
                    "mount -t tmpfs tmpfs /dev/shm && mkdir -p /tmp/iceoryx2 && mount -t tmpfs tmpfs /tmp/iceoryx2",
                ],
            )?;
        }
        let (a, b) = (&hosts.a, &hosts.b);
        run("ip", &["link", "add", &a.link, "type", "veth", "peer", "name", &b.link])?;
        for h in [a, b] {
            run("ip", &["link", "set", &h.link, "netns", &h.netns])?;
            run("ip", &["-n", &h.netns, "addr", "add", &format!("{}/24", h.addr), "dev", &h.link])?;
            run("ip", &["-n", &h.netns, "link", "set", &h.link, "up"])?;
        }
        Ok(hosts)
    }
}

impl Host {
    /// `program` to run on this host.
    pub fn command(&self, program: impl AsRef<std::ffi::OsStr>) -> Command {
        let mut cmd = Command::new("nsenter");
        cmd.arg(format!("--net=/run/netns/{}", self.netns))
            .arg(format!("--mount={}", self.mount_ns.display()))
            .arg("--")
            .arg(program);
        cmd
    }

    /// `program args` run to its end on this host.
    pub fn output(&self, program: impl AsRef<std::ffi::OsStr>, args: &[&str]) -> Output {
        self.command(program).args(args).stdin(Stdio::null()).output().expect("nsenter")
    }

    /// Cuts this host's end of the link (`up == false`) or mends it.
    pub fn set_link(&self, up: bool) {
        let state = if up { "up" } else { "down" };
        run("ip", &["-n", &self.netns, "link", "set", &self.link, state]).expect("ip link set");
    }

    /// A zenoh endpoint on this host's address.
    pub fn endpoint(&self, port: u16) -> String {
        format!("tcp/{}:{port}", self.addr)
    }
}

impl Drop for TwoHosts {
    fn drop(&mut self) {
        for h in [&self.a, &self.b] {
            // Whatever still runs in the namespace goes with it.
            if let Ok(out) = Command::new("ip").args(["netns", "pids", &h.netns]).output() {
                for pid in String::from_utf8_lossy(&out.stdout).split_whitespace() {
                    let _ = Command::new("kill").args(["-KILL", pid]).status();
                }
            }
            let _ = run("umount", &[h.mount_ns.to_str().unwrap_or_default()]);
            let _ = std::fs::remove_file(&h.mount_ns);
            let _ = run("ip", &["netns", "del", &h.netns]);
        }
    }
}
