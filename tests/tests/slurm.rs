//! `ftcctl sweep` on a real Slurm: a one-node cluster (Debian's slurm-wlm and munge, installed
//! when missing; slurmctld and slurmd on this machine with a config written here) runs the shipped
//! `config/slurm/sweep.sbatch` as a 4-task array over the paper map and `merge.sbatch` after it.
//! One task is killed and requeued mid-shard; the merge must still equal `ftcctl sweep` run
//! directly, byte for byte.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use ftc_tests::slurm::{have_slurm, read, Cluster};
use ftc_tests::{bin, config, scratch};
use std::path::Path;
use std::process::Command;
use std::time::Duration;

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
    let (array, merge) = cluster.submit_sweep(&dir, &ftcctl, (4, &study, &flags));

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
    cluster.wait_done(&format!("{array},{merge}"), Duration::from_secs(900));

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
