//! Real time with the real processes: the controller is made to answer late on chosen cycles
//! (100 ms against a 1 ms deadline, far above this machine's noise, which reaches 50 ms stalls).
//! The bridge must count those
//! cycles, hold, safe-stop at the cycle the policy predicts from the first miss, and apply zero
//! torque with the brake from then on until it recovers. This machine misses deadlines of its own
//! now and then (hypervisor stalls): the test tolerates and reports them, and asserts counts and
//! states, never times.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use ftc_tests::{bin, config, scratch};
use std::process::Command;

#[test]
fn injected_late_answers_hold_then_safe_stop_as_the_policy_predicts() {
    let _slot = ftc_tests::realtime_slot();
    let out = scratch("realtime-deadlines");
    // Auto recovery, so a stall of the machine before an injection cannot latch the rig.
    let cfg = ftc_tests::realtime_config(&out, &[]);
    let injected = [800u64, 1300, 1800];
    let mut cmd = Command::new(bin("ftcctl"));
    cmd.args(["up", "--config", cfg.to_str().unwrap(), "--mode", "realtime", "--duration", "4", "--quiet"])
        .args(["--rig", "test-deadlines", "--out", out.join("run").to_str().unwrap()]);
    for k in injected {
        cmd.args(["--inject-delay", &format!("{k}:100")]);
    }
    ftc_tests::run_ok(&mut cmd);
    let rep = ftc_tests::report(&out.join("run"));
    let d = &rep["deadline"];
    let n = |key: &str| d[key].as_u64().unwrap();
    let events = d["safe_stop_events"].as_array().unwrap();
    println!(
        "machine and injected: late {} missed {} overruns {} safe stops {}",
        n("late"),
        n("missed"),
        n("overruns"),
        events.len()
    );

    // Counts add up.
    assert_eq!(n("on_time") + n("late") + n("missed") + n("non_finite"), n("cycles"));
    // Every stop is counted by its cause's code; the injected delays stop on missing answers, and
    // each event carries its code.
    let by_code = d["safe_stops_by_code"].as_object().unwrap();
    assert_eq!(by_code.values().map(|v| v.as_u64().unwrap()).sum::<u64>(), n("safe_stops"), "{by_code:?}");
    assert!(
        by_code.get("controller_missing").and_then(|v| v.as_u64()).is_some_and(|c| c >= 1),
        "{by_code:?}"
    );
    for e in events {
        let code = e["code"].as_str().unwrap();
        assert!(by_code.contains_key(code), "{e}");
        assert_eq!(code == "controller_missing", e["first_missed"].is_u64(), "{e}");
    }
    // Each 100 ms delay leaves the ~50 cycles during it unanswered: three of them at least 120
    // together (periods the bridge itself skipped in a stall of the machine are not counted).
    assert!(n("late") + n("missed") >= 120, "three 100 ms delays at 500 Hz: {d}");
    // No stop on missing answers came before max_hold_cycles (2) held cycles. (Periods the
    // bridge itself skipped — overruns, the machine's stalls — push a stop later, never earlier.)
    for e in events {
        if let Some(first) = e["first_missed"].as_u64() {
            assert!(e["cycle"].as_u64().unwrap() >= first + 2, "held 2 cycles before the safe stop: {e}");
        }
    }
    let overruns = n("overruns");
    // Each injected cycle started (or joined) a streak that ended in a safe stop.
    let trace = std::fs::read_to_string(out.join("run/trace.csv")).unwrap();
    let header: Vec<&str> = trace.lines().next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (ci, t1, t2, t3) = (col("cycle"), col("tau_applied_1"), col("tau_applied_2"), col("tau_applied_3"));
    let mut checked = 0;
    for k in injected {
        // The machine's own missing answers may have the rig in safe stop when the delay fires.
        // Then the delay cannot open a stop, but it is checked all the same: its ~50 unanswered
        // cycles keep the rig from recovering until the delay is over.
        let already = events
            .iter()
            .find(|e| e["cycle"].as_u64().unwrap() < k && e["recovered_at"].as_u64().is_none_or(|r| r > k));
        if let Some(e) = already {
            let recovered = e["recovered_at"].as_u64().unwrap_or(u64::MAX);
            println!("injection at {k}: the rig was already in safe stop ({e}); checking it held");
            assert!(recovered >= k + 45, "the delay at {k} must keep the rig stopped until it ends: {e}");
            checked += 1;
            continue;
        }
        // The delay fires at the first cycle ≥ k the controller handles; its safe stop is the
        // first one after k whose streak began at most a few cycles later.
        let e = events
            .iter()
            .find(|e| {
                e["cycle"].as_u64().unwrap() >= k && e["first_missed"].as_u64().is_some_and(|f| f <= k + 20)
            })
            .unwrap_or_else(|| panic!("no safe stop for the delay injected at cycle {k}: {events:?}"));
        let k = e["first_missed"].as_u64().unwrap().max(k);
        let stop = e["cycle"].as_u64().unwrap();
        let recovered = e["recovered_at"].as_u64().unwrap_or(u64::MAX);
        // The policy's prediction from the injected miss: safe stop at k + max_hold_cycles; only
        // the bridge's own skipped periods may delay it.
        if stop != k + 2 {
            println!(
                "injection at {k}: safe stop at {stop} (the machine added misses or overruns: {overruns})"
            );
        }
        assert!(stop >= k.min(e["first_missed"].as_u64().unwrap()) + 2 && stop <= k + 2 + overruns, "{e}");
        // The torque reaching the plant is zero from the stop until the recovery.
        let mut seen = 0;
        for line in trace.lines().skip(1) {
            let f: Vec<&str> = line.split(',').collect();
            let c: u64 = f[ci].parse().unwrap();
            if c >= stop && c < recovered {
                for i in [t1, t2, t3] {
                    assert_eq!(
                        f[i].parse::<f64>().unwrap(),
                        0.0,
                        "cycle {c}: torque applied during safe stop"
                    );
                }
                seen += 1;
            }
        }
        assert!(seen > 0, "the trace shows cycles of the safe stop after cycle {stop}");
        checked += 1;
    }
    assert_eq!(checked, injected.len(), "every injection is checked");
}

#[test]
fn resume_rejoins_the_trajectory_without_a_torque_step() {
    let _slot = ftc_tests::realtime_slot();
    let out = scratch("realtime-resume");
    let text = std::fs::read_to_string(config("paper-sim.toml"))
        .unwrap()
        .replace("recovery = \"auto\"", "recovery = \"manual\"")
        .replace("floor_cycles = 1000", "floor_cycles = 200")
        .replace("urdf = \"fara_at2_3dof.urdf\"", &format!("urdf = {:?}", config("fara_at2_3dof.urdf")));
    assert!(text.contains("recovery = \"manual\""), "manual recovery: only resume leaves safe stop");
    let cfg = out.join("rt.toml");
    std::fs::write(&cfg, text).unwrap();
    let rig = "test-resume";
    let mut up = Command::new(bin("ftcctl"))
        .args(["up", "--config", cfg.to_str().unwrap(), "--mode", "realtime", "--duration", "9", "--quiet"])
        .args(["--rig", rig, "--out", out.join("run").to_str().unwrap(), "--inject-delay", "800:100"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // The operator: whenever the rig is in safe stop, wait a moment and resume it.
    let mut resumes = 0;
    while up.try_wait().unwrap().is_none() {
        if let Some(stopped) = ftc_tests::rig_status(rig).filter(|s| s["state"] == "safe stop") {
            // The operator takes a moment (150 cycles, 0.3 s) before resuming.
            if let Some(k) = stopped["cycle"].as_u64() {
                ftc_tests::wait_for_cycle(rig, k + 150);
            }
            let o = Command::new(bin("ftcctl")).args(["resume", "--rig", rig]).output().unwrap();
            if o.status.success() {
                resumes += 1;
            }
        }
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    let o = up.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(resumes >= 1, "the injected delay must have stopped the rig");
    let rep: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("run/report.json")).unwrap()).unwrap();
    let events = rep["deadline"]["safe_stop_events"].as_array().unwrap().clone();
    println!("{} safe stops, {resumes} resumes: {events:?}", events.len());

    let trace = std::fs::read_to_string(out.join("run/trace.csv")).unwrap();
    let header: Vec<&str> = trace.lines().next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    // Every column but the law's name and the flags is a number.
    let text_columns = [col("controller"), col("flags")];
    let rows: Vec<Vec<f64>> = trace
        .lines()
        .skip(1)
        .map(|l| {
            l.split(',')
                .enumerate()
                .map(|(i, f)| if text_columns.contains(&i) { 0.0 } else { f.parse().unwrap() })
                .collect()
        })
        .collect();
    let at = |k: u64| rows.iter().find(|r| r[0] as u64 == k);
    let (tau, e) = ([col("tau_1"), col("tau_2"), col("tau_3")], [col("e_1"), col("e_2"), col("e_3")]);
    let mut checked = 0;
    for ev in events.iter().filter(|ev| ev["recovered_at"].is_u64()) {
        let r = ev["recovered_at"].as_u64().unwrap();
        // At cycle r the controller still answered from standby (gravity torque: the frame carried
        // cycle r−1's safe stop); r+1 is the law's first cycle, which must continue from it: the
        // step there is no larger than twice the law's own largest step over the next second,
        // plus 5 N·m (the bumpless criterion of hot swap). An absolute bound would not do:
        // S-TSMC2's own cycle-to-cycle steps reach ~140 N·m near e = 0.
        let step_between =
            |a: &Vec<f64>, b: &Vec<f64>| tau.iter().map(|&i| (b[i] - a[i]).abs()).fold(0.0, f64::max);
        if let (Some(before), Some(after)) = (at(r), at(r + 1)) {
            let step = step_between(before, after);
            let next_stop =
                events.iter().filter_map(|x| x["cycle"].as_u64()).find(|&c| c > r).unwrap_or(u64::MAX);
            let own: Vec<f64> = (r + 2..(r + 502).min(next_stop))
                .filter_map(|c| Some(step_between(at(c - 1)?, at(c)?)))
                .collect();
            if own.len() < 50 {
                println!(
                    "resume at cycle {r}: step {step:.2} N·m, too few running cycles after it to compare"
                );
                continue;
            }
            let largest = own.iter().copied().fold(0.0, f64::max);
            println!("resume at cycle {r}: commanded torque step {step:.2} N·m, the law's own largest {largest:.2} N·m");
            assert!(
                step <= 2.0 * largest + 5.0,
                "torque step at resume {step} N·m against the law's own {largest} N·m"
            );
            checked += 1;
        }
        // After the 2 s rejoin (1000 cycles) the arm tracks again, unless the machine stopped it.
        let next_stop =
            events.iter().filter_map(|x| x["cycle"].as_u64()).find(|&c| c > r).unwrap_or(u64::MAX);
        let window: Vec<&Vec<f64>> = rows
            .iter()
            .filter(|x| (x[0] as u64) >= r + 1000 && (x[0] as u64) < (r + 1250).min(next_stop).min(2500))
            .collect();
        if !window.is_empty() {
            let worst = window.iter().flat_map(|x| e.iter().map(move |&i| x[i].abs())).fold(0.0, f64::max);
            println!("resume at cycle {r}: max |e| {worst:.5} rad once rejoined");
            // Converged, well inside the 0.1 rad following-error trip (this machine's stalls of up to
            // 50 ms under held torque make a few mrad of their own).
            assert!(worst < 0.05, "back on the trajectory: {worst} rad");
        }
    }
    assert!(checked >= 1, "a resume with both neighbouring cycles in the trace");
}

/// The paper config's own waits and CPU plan (every process polls while its frame is due; the
/// bridge and the controller share CPU 1 at one priority and hand it over by yielding, the plant
/// has CPU 0) must not livelock: a poller at SCHED_FIFO could keep a peer off a shared CPU for good. The run completes its cycles with the
/// controller answering, and the report says what each process used and what the controller saw.
#[test]
fn a_real_time_run_with_the_default_waits_completes_its_cycles() {
    let _slot = ftc_tests::realtime_slot();
    let out = scratch("realtime-default-waits");
    let cfg = ftc_tests::realtime_config(&out, &[]);
    let text = std::fs::read_to_string(&cfg).unwrap();
    assert!(text.contains("poll_us = 200") && text.contains("cpus = [1]"), "the paper config polls and pins");
    ftc_tests::run_ok(
        Command::new(bin("ftcctl"))
            .args([
                "up",
                "--config",
                cfg.to_str().unwrap(),
                "--mode",
                "realtime",
                "--duration",
                "3",
                "--quiet",
            ])
            .args(["--rig", "test-default-waits", "--out", out.join("run").to_str().unwrap()]),
    );
    let rep = ftc_tests::report(&out.join("run"));
    let d = &rep["deadline"];
    let n = |key: &str| d[key].as_u64().unwrap();
    // 1500 ticks: each one monitored, before the first answer, or skipped in a stall of the machine.
    assert!(n("cycles") + n("startup_cycles") + n("overruns") >= 1500, "{d}");
    // The controller answered on time nearly always (a livelock answers never).
    assert!(n("on_time") * 10 >= n("cycles") * 9, "on time {} of {}", n("on_time"), n("cycles"));
    let ctl = &rep["services"]["controller"];
    assert!(ctl["cycles"].as_u64().unwrap() * 10 >= n("cycles") * 9, "{ctl}");
    // The report's accounts: CPU per process, and the controller's view of its own lateness.
    for share in [&d["cpu"]["share"], &ctl["cpu"]["share"], &rep["services"]["plant"]["cpu"]["share"]] {
        assert!(share.as_f64().is_some_and(|s| s > 0.0), "{share}");
    }
    let l = &ctl["lateness"];
    let causes: u64 = ["machine", "starved", "not_waiting"].iter().map(|c| l[c].as_u64().unwrap()).sum();
    assert_eq!(causes, l["late_cycles"].as_u64().unwrap(), "{l}");
    assert!(std::fs::read_to_string(out.join("run/report.md")).unwrap().contains("CPU share over the run"));
}
