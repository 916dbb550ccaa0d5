//! A one-node Slurm cluster for tests and benchmarks: Debian's slurm-wlm and munge (installed
//! when missing, as root), slurmctld and slurmd on this machine with a config written into a
//! folder of the caller's, on ports of their own; dropped, its daemons stop.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

/// Whether Slurm and munge are here, installing them (as root) when missing.
pub fn have_slurm() -> bool {
    crate::have_or_install(&["slurmctld", "-V"], &["slurm-wlm", "munge"])
        && Command::new("munged").arg("-V").output().is_ok_and(|o| o.status.success())
}

/// A one-node Slurm cluster in a folder of its own; dropped, its daemons stop.
#[derive(Debug)]
pub struct Cluster {
    dir: PathBuf,
}

impl Cluster {
    /// Starts munged, slurmctld and slurmd under `dir` and waits for the node to be idle.
    pub fn start(dir: &Path) -> Cluster {
        for sub in ["munge", "state", "spool", "log"] {
            std::fs::create_dir_all(dir.join(sub)).unwrap();
        }
        let mut key = [0u8; 128];
        std::io::Read::read_exact(&mut std::fs::File::open("/dev/urandom").unwrap(), &mut key).unwrap();
        let munge = dir.join("munge");
        write_private(&munge.join("munge.key"), &key);
        let cluster = Cluster { dir: dir.to_owned() };
        let path = |f: &str| munge.join(f).display().to_string();
        let started = Command::new("munged")
            .args(["--force", &format!("--socket={}", path("munge.socket"))])
            .args([format!("--key-file={}", path("munge.key")), format!("--log-file={}", path("munged.log"))])
            .args([
                format!("--pid-file={}", path("munged.pid")),
                format!("--seed-file={}", path("munged.seed")),
            ])
            .status()
            .unwrap();
        assert!(started.success(), "munged did not start: {}", read(&munge.join("munged.log")));
        std::fs::write(cluster.conf(), slurm_conf(dir)).unwrap();
        for daemon in [&["slurmctld", "-c", "-i"][..], &["slurmd"]] {
            let s = cluster.command(daemon[0]).args(&daemon[1..]).status().unwrap();
            assert!(
                s.success(),
                "{} did not start: {}",
                daemon[0],
                read(&dir.join("log").join(format!("{}.log", daemon[0])))
            );
        }
        cluster.wait("the node idle", Duration::from_secs(60), || {
            cluster.run(&["sinfo", "-h", "-o", "%t"]).trim() == "idle"
        });
        cluster
    }

    pub fn conf(&self) -> PathBuf {
        self.dir.join("slurm.conf")
    }

    pub fn command(&self, program: &str) -> Command {
        let mut c = Command::new(program);
        c.env("SLURM_CONF", self.conf());
        c
    }

    /// Submits the shipped `config/slurm/sweep.sbatch` as a `tasks`-task array over `flags` into
    /// `study`, and `merge.sbatch` after it, from `chdir` (logs `log-<job>_<task>.out` and
    /// `log-merge.out`) with `FTCCTL` = `ftcctl`; returns the two job ids.
    pub fn submit_sweep(
        &self,
        chdir: &Path,
        ftcctl: &Path,
        (tasks, study, flags): (usize, &Path, &[String]),
    ) -> (String, String) {
        let scripts = crate::root().join("config/slurm");
        let submit = |args: &[&str], script: &str, rest: &[&std::ffi::OsStr]| {
            let mut c = self.command("sbatch");
            c.args(["--parsable", "--chdir"]).arg(chdir).env("FTCCTL", ftcctl).args(args);
            let out = c.arg(scripts.join(script)).args(rest).output().unwrap();
            assert!(out.status.success(), "sbatch {script}: {}", String::from_utf8_lossy(&out.stderr));
            String::from_utf8(out.stdout).unwrap().trim().to_owned()
        };
        let mut rest = vec![study.as_os_str()];
        rest.extend(flags.iter().map(std::ffi::OsStr::new));
        let array =
            submit(&[&format!("--array=1-{tasks}"), "--output", "log-%A_%a.out"], "sweep.sbatch", &rest);
        let after = format!("--dependency=afterok:{array}");
        let merge = submit(&[&after, "--output", "log-merge.out"], "merge.sbatch", &[study.as_os_str()]);
        (array, merge)
    }

    /// Waits until none of `jobs` (comma-separated ids) is queued or running.
    pub fn wait_done(&self, jobs: &str, limit: Duration) {
        self.wait(&format!("jobs {jobs}"), limit, || {
            self.run(&["squeue", "-h", "-j", jobs]).trim().is_empty()
        });
    }

    /// A Slurm command's stdout; fails the test on a non-zero exit.
    pub fn run(&self, args: &[&str]) -> String {
        let o = self.command(args[0]).args(&args[1..]).output().unwrap();
        assert!(o.status.success(), "{args:?}: {}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8_lossy(&o.stdout).into_owned()
    }

    pub fn wait(&self, what: &str, limit: Duration, mut done: impl FnMut() -> bool) {
        let start = Instant::now();
        while !done() {
            assert!(
                start.elapsed() < limit,
                "waited {limit:?} for {what}; squeue:\n{}\nslurmctld.log:\n{}",
                self.run(&["squeue"]),
                tail(&self.dir.join("log/slurmctld.log"))
            );
            std::thread::sleep(Duration::from_millis(50));
        }
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        let _ = self.command("scontrol").arg("shutdown").status();
        let socket = format!("--socket={}", self.dir.join("munge/munge.socket").display());
        let _ = Command::new("munged").args(["--stop", &socket]).status();
        for pid_file in ["slurmctld.pid", "slurmd.pid"] {
            if let Some(pid) =
                std::fs::read_to_string(self.dir.join(pid_file)).ok().and_then(|p| p.trim().parse().ok())
            {
                // SAFETY: kill with a pid this cluster's daemon wrote; a gone process only errs.
                unsafe { libc::kill(pid, libc::SIGKILL) };
            }
        }
    }
}

fn write_private(path: &Path, bytes: &[u8]) {
    use std::os::unix::fs::PermissionsExt;
    std::fs::write(path, bytes).unwrap();
    std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o600)).unwrap();
}

pub fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_default()
}

pub fn tail(path: &Path) -> String {
    let text = read(path);
    text.lines().rev().take(20).collect::<Vec<_>>().into_iter().rev().collect::<Vec<_>>().join("\n")
}

/// One node with this machine's two CPUs, cores as consumable resources, no accounting, no
/// cgroups; ports of its own.
fn slurm_conf(dir: &Path) -> String {
    let host = String::from_utf8(Command::new("hostname").arg("-s").output().unwrap().stdout).unwrap();
    let host = host.trim();
    let d = dir.display();
    format!(
        "ClusterName=ftctest\nSlurmctldHost={host}(127.0.0.1)\nSlurmUser=root\nSlurmdUser=root\n\
         SlurmctldPort=16817\nSlurmdPort=16818\nAuthType=auth/munge\nCredType=cred/munge\n\
         AuthInfo=socket={d}/munge/munge.socket\nStateSaveLocation={d}/state\nSlurmdSpoolDir={d}/spool\n\
         SlurmctldPidFile={d}/slurmctld.pid\nSlurmdPidFile={d}/slurmd.pid\n\
         SlurmctldLogFile={d}/log/slurmctld.log\nSlurmdLogFile={d}/log/slurmd.log\n\
         ProctrackType=proctrack/linuxproc\nTaskPlugin=task/none\nSelectType=select/cons_tres\n\
         SelectTypeParameters=CR_Core\nSchedulerType=sched/builtin\nJobCompType=jobcomp/none\n\
         JobAcctGatherType=jobacct_gather/none\nAccountingStorageType=accounting_storage/none\n\
         MpiDefault=none\nReturnToService=2\nJobRequeue=1\n\
         NodeName={host} NodeAddr=127.0.0.1 CPUs=2 RealMemory=2000 State=UNKNOWN\n\
         PartitionName=ftc Nodes=ALL Default=YES MaxTime=INFINITE State=UP\n"
    )
}
