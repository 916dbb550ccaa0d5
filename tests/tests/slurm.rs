//! `ftcctl sweep` on a real Slurm: a one-node cluster (Debian's slurm-wlm and munge, installed
//! when missing; slurmctld and slurmd on this machine with a config written here) runs the shipped
//! `config/slurm/sweep.sbatch` as a 4-task array over the paper map and `merge.sbatch` after it.
//! One task is killed and requeued mid-shard; the merge must still equal `ftcctl sweep` run
//! directly, byte for byte.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use ftc_tests::{bin, config, root, scratch};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

/// A one-node Slurm cluster in a folder of its own; dropped, its daemons stop.
struct Cluster {
    dir: PathBuf,
}

impl Cluster {
    fn start(dir: &Path) -> Cluster {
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

    fn conf(&self) -> PathBuf {
        self.dir.join("slurm.conf")
    }

    fn command(&self, program: &str) -> Command {
        let mut c = Command::new(program);
        c.env("SLURM_CONF", self.conf());
        c
    }

    /// A Slurm command's stdout; fails the test on a non-zero exit.
    fn run(&self, args: &[&str]) -> String {
        let o = self.command(args[0]).args(&args[1..]).output().unwrap();
        assert!(o.status.success(), "{args:?}: {}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8_lossy(&o.stdout).into_owned()
    }

    fn wait(&self, what: &str, limit: Duration, mut done: impl FnMut() -> bool) {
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

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_default()
}

fn tail(path: &Path) -> String {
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

fn have_slurm() -> bool {
    ftc_tests::have_or_install(&["slurmctld", "-V"], &["slurm-wlm", "munge"])
        && Command::new("munged").arg("-V").output().is_ok_and(|o| o.status.success())
}

/// The paper map (config/sweeps/paper-joint2.toml: 10 × 10 points and the paper's point), one
/// law, each run cut to 5.5 s (the fault at 5 s).
fn spec_flags() -> Vec<String> {
    let (cfg, spec) = (config("paper-sim.toml"), config("sweeps/paper-joint2.toml"));
    ["--config", cfg.to_str().unwrap(), "--spec", spec.to_str().unwrap()]
        .into_iter()
        .chain(["--controller", "s-tsmc2", "--duration", "5.5"])
        .map(str::to_owned)
        .collect()
}

fn lines(path: &Path) -> usize {
    read(path).lines().count()
}

#[test]
fn a_four_shard_slurm_array_requeued_mid_shard_merges_to_the_one_machine_sweep() {
    if !ftc_tests::requires(
        "slurm-wlm and munge (Debian's; installed by this test when run as root)",
        have_slurm(),
    ) {
        return;
    }
    let _slot = ftc_tests::busy_slot();
    let dir = scratch("slurm");
    let ftcctl = bin("ftcctl");
    let flags = spec_flags();
    let direct = dir.join("direct");
    let o = Command::new(&ftcctl)
        .args(["sweep", "--jobs", "2", "--quiet", "--out"])
        .arg(&direct)
        .args(&flags)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    let cluster = Cluster::start(&dir.join("cluster"));
    let study = dir.join("study");
    let sbatch = |args: &[&str]| {
        let mut c = cluster.command("sbatch");
        c.args(["--parsable", "--chdir"]).arg(&dir).env("FTCCTL", &ftcctl).args(args);
        c
    };
    let slurm = root().join("config/slurm");
    let out =
        sbatch(&["--array=1-4", "--output", "log-%A_%a.out", slurm.join("sweep.sbatch").to_str().unwrap()])
            .arg(&study)
            .args(&flags)
            .output()
            .unwrap();
    assert!(out.status.success(), "sbatch: {}", String::from_utf8_lossy(&out.stderr));
    let array = String::from_utf8(out.stdout).unwrap().trim().to_owned();
    let dependency = format!("--dependency=afterok:{array}");
    let merge =
        sbatch(&[&dependency, "--output", "log-merge.out", slurm.join("merge.sbatch").to_str().unwrap()])
            .arg(&study)
            .output()
            .unwrap();
    assert!(merge.status.success(), "sbatch merge: {}", String::from_utf8_lossy(&merge.stderr));
    let merge = String::from_utf8(merge.stdout).unwrap().trim().to_owned();

    // Task 2 killed (a requeue: SIGTERM, then back to pending) once its journal holds a run, and
    // made eligible at once (a requeued job waits two minutes by default).
    let journal = study.join("shard-2/runs.jsonl");
    cluster.wait("task 2's first runs", Duration::from_secs(300), || lines(&journal) >= 2);
    let task = format!("{array}_2");
    cluster.run(&["scontrol", "requeue", &task]);
    cluster.wait("task 2 back in the queue", Duration::from_secs(60), || {
        cluster.run(&["squeue", "-h", "-j", &task, "-o", "%T"]).trim() == "PENDING"
    });
    let done_before = lines(&journal);
    cluster.run(&["scontrol", "update", &format!("JobId={task}"), "StartTime=now"]);
    cluster.wait("the array and the merge", Duration::from_secs(900), || {
        cluster.run(&["squeue", "-h", "-j", &format!("{array},{merge}")]).trim().is_empty()
    });

    let log2 = read(&dir.join(format!("log-{array}_2.out")));
    assert!(
        log2.contains("DUE TO JOB REQUEUE") && log2.contains("attempt 2"),
        "task 2 was not requeued:\n{log2}"
    );
    let manifest: serde_json::Value = serde_json::from_str(&read(&study.join("shard-2/shard.json"))).unwrap();
    let runs2 = manifest["runs"].as_u64().unwrap() as usize; // points 1, 5, 9, … of 101, one law
    assert_eq!(runs2, 25);
    assert!(
        log2.contains(&format!("shard 2/4: {runs2} runs, {} to do", runs2 - done_before)),
        "the requeued task did not resume from its journal ({done_before} runs were in it):\n{log2}"
    );
    assert_eq!(lines(&journal), runs2, "task 2's journal holds each of its runs once");
    let merged = study.join("merged");
    let merge_log = read(&dir.join("log-merge.out"));
    assert!(merged.join("sweep.csv").exists(), "the merge job wrote nothing:\n{merge_log}");
    for f in std::fs::read_dir(&direct).unwrap() {
        let name = f.unwrap().file_name();
        let (a, b) = (
            std::fs::read(direct.join(&name)).unwrap(),
            std::fs::read(merged.join(&name)).unwrap_or_default(),
        );
        assert!(a == b, "{name:?} differs between the one-machine sweep and the Slurm merge");
    }
}
