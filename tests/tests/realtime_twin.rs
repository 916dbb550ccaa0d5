//! The real-time rig against its lockstep twin (the plant on the rig's clock, the latch at the
//! tick, the apply delay): lockstep with no delay is bit for bit what it was; a delay is applied
//! the same in process and through the three processes; in real time the encoder frame of cycle
//! k holds the arm's state at t_k, the fault lands at its configured time, a 60 ms stop of all
//! three processes trips nothing, and the rig stays within a generous ratio of its twin.
//! Real-time tests hold the real-time slot: one at a time.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use ftc_tests::{bin, config, realtime_slot, report, scratch, trace};
use std::io::BufRead;
use std::process::{Command, Stdio};

fn ftcctl(args: &[&str]) -> std::process::Output {
    Command::new(bin("ftcctl")).args(args).output().unwrap()
}

fn ok(o: &std::process::Output) -> String {
    assert!(
        o.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// FNV-1a (64 bit) of the bytes.
fn fnv(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, b| (h ^ u64::from(*b)).wrapping_mul(0x0000_0100_0000_01b3))
}

/// A trace.csv as it was before the `flags` column: lockstep rows have no flags.
fn without_flags(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for (i, line) in text.lines().enumerate() {
        let line =
            if i == 0 { line.strip_suffix(",flags").unwrap() } else { line.strip_suffix(',').unwrap() };
        out.push_str(line);
        out.push('\n');
    }
    out
}

/// The paper scenario's 20 s traces, pinned from commit b1c1a50 (before the apply delay and the
/// real-time twin existed): FNV-1a of each `trace.csv`.
const BEFORE: [(&str, u64); 3] = [
    ("baseline", 0xcf44_4d0b_358e_06bd),
    ("s-tsmc1", 0x60ab_1f43_33ba_2807),
    ("s-tsmc2", 0xbf7e_e6da_1c43_0a4d),
];

#[test]
fn lockstep_without_a_delay_is_bit_identical_to_before() {
    let _slot = ftc_tests::busy_slot();
    let out = scratch("twin-golden");
    let cfg = config("paper-sim.toml");
    ok(&ftcctl(&[
        "sim",
        "--config",
        cfg.to_str().unwrap(),
        "--controller",
        "all",
        "--apply-delay-us",
        "0",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ]));
    for (law, want) in BEFORE {
        let text = std::fs::read_to_string(out.join(law).join("trace.csv")).unwrap();
        assert_eq!(fnv(without_flags(&text).as_bytes()), want, "{law}: the lockstep trace changed");
    }
}

/// One column of a trace as numbers.
fn column(header: &[String], rows: &[Vec<String>], name: &str) -> Vec<f64> {
    let i = header.iter().position(|h| h == name).unwrap_or_else(|| panic!("no column {name}"));
    rows.iter().map(|r| r[i].parse().unwrap()).collect()
}

#[test]
fn a_delay_is_applied_alike_in_process_and_through_the_three_processes_and_compare_shows_it() {
    let _slot = ftc_tests::busy_slot();
    let out = scratch("twin-delay");
    let cfg = config("paper-sim.toml");
    let c = cfg.to_str().unwrap();
    let run = |name: &str, verb: &str, delay: &str| {
        let dir = out.join(name);
        let mut args =
            vec![verb, "--config", c, "--duration", "6", "--quiet", "--out", dir.to_str().unwrap()];
        args.extend(["--apply-delay-us", delay]);
        if verb == "up" {
            args.extend(["--rig", "test-twin-delay"]);
        }
        ok(&ftcctl(&args));
        dir
    };
    let (prompt, delayed, delayed_up) =
        (run("d0", "sim", "0"), run("d500", "sim", "500"), run("d500-up", "up", "500"));
    let t = |d: &std::path::Path| std::fs::read_to_string(d.join("trace.csv")).unwrap();
    assert_eq!(t(&delayed), t(&delayed_up), "up in lockstep applies the delay as sim does, bit for bit");
    assert_ne!(t(&prompt), t(&delayed), "a 500 µs delay changes the run");
    assert_eq!(report(&delayed)["tracking"]["excluded_cycles"]["count"], 0);

    // compare: the delay makes S-TSMC2's torque steps larger; a run against itself is 1.
    let o = ftcctl(&["compare", prompt.to_str().unwrap(), delayed.to_str().unwrap(), "--json"]);
    let cmp: serde_json::Value = serde_json::from_str(&ok(&o)).unwrap();
    assert!(delayed.join("compare.md").is_file() && delayed.join("compare.json").is_file());
    let before = &cmp["phases"][0];
    assert_eq!(before["name"], "before_fault");
    let (h, rows) = trace(&delayed);
    let e2 = column(&h, &rows, "e_2");
    // The ratio is the runs' own figures: check one against the trace.
    let mut abs: Vec<f64> = rows
        .iter()
        .zip(&e2)
        .filter(|(r, _)| {
            let t: f64 = r[1].parse().unwrap();
            (1.0..5.0).contains(&t)
        })
        .map(|(_, e)| e.abs())
        .collect();
    abs.sort_by(f64::total_cmp);
    let n = abs.len();
    let median = if n % 2 == 1 { abs[n / 2] } else { 0.5 * (abs[n / 2 - 1] + abs[n / 2]) };
    assert_eq!(before["joints"][1]["median_abs_e_rad"]["b"].as_f64().unwrap(), median);
    let r = before["worst_joint"]["median_abs_dtau_nm"]["ratio"].as_f64().unwrap();
    assert!(r > 1.5, "500 µs of delay raises S-TSMC2's median torque step: ratio {r}");
    let same = ftcctl(&["compare", prompt.to_str().unwrap(), prompt.to_str().unwrap(), "--json"]);
    let same: serde_json::Value = serde_json::from_str(&ok(&same)).unwrap();
    assert_eq!(same["phases"][1]["worst_joint"]["max_abs_e_rad"]["ratio"], 1.0);

    // Runs of different rates do not compare.
    let other = out.join("1k");
    ok(&ftcctl(&[
        "sim",
        "--config",
        c,
        "--duration",
        "6",
        "--rate",
        "1000",
        "--quiet",
        "--out",
        other.to_str().unwrap(),
    ]));
    let o = ftcctl(&["compare", prompt.to_str().unwrap(), other.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("rate"), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn the_delay_is_refused_in_real_time_and_out_of_range() {
    let cfg = config("paper-sim.toml");
    let c = cfg.to_str().unwrap();
    for (args, key) in [
        (vec!["up", "--config", c, "--mode", "realtime", "--apply-delay-us", "100"], "drive.apply_delay_us"),
        (vec!["sim", "--config", c, "--apply-delay-us", "2000"], "drive.apply_delay_us"),
        (vec!["up", "--config", c, "--twin"], "--mode realtime"),
    ] {
        let o = ftcctl(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(key), "{args:?}: {err}");
    }
}

/// Runs `ftcctl up --mode realtime` on `cfg` with `extra` arguments; returns its output once done,
/// calling `during(pids)` with the three services' pids once they are up.
fn realtime_up(
    cfg: &std::path::Path,
    out: &std::path::Path,
    extra: &[&str],
    during: impl FnOnce(&[i32]),
) -> String {
    let mut child = Command::new(bin("ftcctl"))
        .args(["up", "--config", cfg.to_str().unwrap(), "--mode", "realtime", "--out", out.to_str().unwrap()])
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let stderr = child.stderr.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    let reader = std::thread::spawn(move || {
        let mut log = String::new();
        for line in std::io::BufReader::new(stderr).lines().map_while(Result::ok) {
            // "ftcctl up: plant-sim ready (pid 1234)"
            if let Some(pid) =
                line.split("(pid ").nth(1).and_then(|r| r.trim_end_matches(')').parse::<i32>().ok())
            {
                let _ = tx.send(pid);
            }
            log.push_str(&line);
            log.push('\n');
        }
        log
    });
    let pids: Vec<i32> =
        (0..3).map(|_| rx.recv_timeout(std::time::Duration::from_secs(60)).unwrap()).collect();
    during(&pids);
    let o = child.wait_with_output().unwrap();
    let log = reader.join().unwrap();
    assert!(o.status.success(), "up failed:\n{log}");
    String::from_utf8_lossy(&o.stdout).into_owned()
}

#[test]
fn the_encoder_holds_the_state_at_the_tick_and_the_fault_lands_on_time_in_real_time() {
    ftc_tests::twice_on_a_stall(
        "the_encoder_holds_the_state_at_the_tick_and_the_fault_lands_on_time_in_real_time",
        the_encoder_holds_the_state_at_the_tick_and_the_fault_lands_on_time_in_real_time_once,
    );
}

fn the_encoder_holds_the_state_at_the_tick_and_the_fault_lands_on_time_in_real_time_once() {
    let _slot = realtime_slot();
    let out = scratch("twin-latch");
    // The fault at 1 s (cycle 500), a 2.5 s run. As in the twin test, a hiccup of the machine holds
    // instead of stopping the rig and a stop's rejoin is short, so a stop at start-up (the
    // machine's first cycles late) does not flag the cycles this test judges.
    let cfg = ftc_tests::realtime_config(
        &out,
        &[
            ("onset_s = 5.0", "onset_s = 1.0"),
            ("duration_s = 20.0", "duration_s = 2.5"),
            ("max_hold_cycles = 2 ", "max_hold_cycles = 10 "),
            ("model_mass_scale = 1.0", "model_mass_scale = 1.0\nrejoin_s = 0.5"),
        ],
    );
    let stdout = realtime_up(&cfg, &out.join("run"), &["--rig", "test-latch"], |_| {});
    println!("{stdout}");
    let dir = out.join("run");
    let (h, rows) = trace(&dir);
    let flags = h.iter().position(|x| x == "flags").unwrap();
    let rig = ftc_shared::config::RigConfig::load(&dir.join("config.toml")).unwrap();
    let (encoder, _) = rig.drive();
    let (mut exact, mut checked) = (0, 0);
    let col = |name: &str| h.iter().position(|x| x == name).unwrap();
    let (q, q_true) =
        ([col("q_1"), col("q_2"), col("q_3")], [col("q_true_1"), col("q_true_2"), col("q_true_3")]);
    for r in rows.iter().filter(|r| !r[flags].contains("stall")) {
        // The encoder counts of cycle k are the latch of the plant's state at t_k (PlantFrame{k}).
        let truth =
            ftc_shared::model::dynamics::VecN::<3>::from_fn(|i, _| r[q_true[i]].parse::<f64>().unwrap());
        let counts = encoder.latch(&truth);
        let latched = encoder.angle(&counts.map(i64::from));
        let measured: Vec<f64> = q.iter().map(|&i| r[i].parse().unwrap()).collect();
        exact += usize::from((0..3).all(|i| latched[i] == measured[i]));
        checked += 1;
    }
    println!("{exact} of {checked} unflagged cycles latch the state at their tick exactly");
    // Every unflagged cycle, and at least a fifth of the 1250 (the machine flags the rest; in a
    // stall-heavy minute of this VM 535 came unflagged, once).
    assert!(checked >= 250 && exact == checked, "{exact} of {checked}");
    let d = &report(&dir)["deadline"];
    assert!(d["latch_age_us"]["p50"].as_f64().unwrap() < 0.01, "{}", d["latch_age_us"]);
    assert!(
        d["apply_delay_us"]["p50"].as_f64().unwrap() > 0.0,
        "the plant stamps the delay: {}",
        d["apply_delay_us"]
    );

    // The fault (f2 = −80 N·m at onset, |φ₂| ≈ 10 rad/s²) is in φ_true from exactly cycle 500 =
    // 1.0 s, as configured: absent from every unflagged cycle before it, present in every one of
    // the 50 after it. (A safe stop's brake makes φ_true large too: flagged cycles are left out.)
    let phi2 = col("phi_true_2");
    let clean: Vec<(u64, f64)> = rows
        .iter()
        .filter(|r| r[flags].is_empty())
        .map(|r| (r[0].parse().unwrap(), r[phi2].parse::<f64>().unwrap()))
        .collect();
    let before: Vec<&(u64, f64)> = clean.iter().filter(|(k, _)| *k < 500).collect();
    let after: Vec<&(u64, f64)> = clean.iter().filter(|(k, _)| (500..550).contains(k)).collect();
    assert!(
        // In a stall-heavy minute of this VM only 20 of the 50 came clean, once.
        before.len() > 100 && after.len() >= 10,
        "clean cycles: {} before, {} after",
        before.len(),
        after.len()
    );
    assert!(
        before.iter().all(|(_, p)| p.abs() < 3.0),
        "no fault before cycle 500: {:?}",
        before.iter().find(|(_, p)| p.abs() >= 3.0)
    );
    assert!(
        after.iter().all(|(_, p)| p.abs() > 3.0),
        "the fault from cycle 500: {:?}",
        after.iter().find(|(_, p)| p.abs() <= 3.0)
    );
}

#[test]
fn a_60_ms_stop_of_all_three_processes_trips_nothing_and_is_reported() {
    ftc_tests::twice_on_a_stall(
        "a_60_ms_stop_of_all_three_processes_trips_nothing_and_is_reported",
        a_60_ms_stop_of_all_three_processes_trips_nothing_and_is_reported_once,
    );
}

fn a_60_ms_stop_of_all_three_processes_trips_nothing_and_is_reported_once() {
    let _slot = realtime_slot();
    let out = scratch("twin-sigstop");
    // The arm runs open loop on its held torque through the freeze. On the light joint 3 that can
    // drift towards the default 0.1 rad following-error limit when the bridge comes back a few ms
    // after the plant (seen once: 0.087 rad, then a trip), a physical consequence rather than a
    // timing one. This test is about the timing trips (missing answers, plant lost, watchdog), so
    // its following-error limit has room.
    let cfg = ftc_tests::realtime_config(
        &out,
        &[
            ("duration_s = 20.0", "duration_s = 5.0"),
            ("[controller]", "[safety]\nfollowing_error_rad = 0.25\n\n[controller]"),
        ],
    );
    let rig = "test-sigstop";
    let stdout = realtime_up(&cfg, &out.join("run"), &["--rig", rig], |pids| {
        let start = std::time::Instant::now();
        while ftc_tests::rig_cycle(rig).is_none_or(|c| c < 1000) {
            assert!(start.elapsed().as_secs() < 60, "the rig never reached cycle 1000");
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
        // A freeze of the machine stops all three at once. This thread is an ordinary one beside
        // three SCHED_FIFO processes and may be preempted between two kills: so the clock (the
        // bridge, started last) stops first and goes on last, and no cycle runs while one of the
        // others is stopped.
        for &p in pids.iter().rev() {
            // SAFETY: kill with a pid of our own child's children and a valid signal.
            unsafe { libc::kill(p, libc::SIGSTOP) };
        }
        std::thread::sleep(std::time::Duration::from_millis(60));
        for &p in pids {
            // SAFETY: as above.
            unsafe { libc::kill(p, libc::SIGCONT) };
        }
    });
    println!("{stdout}");
    let dir = out.join("run");
    let rep = report(&dir);
    let d = &rep["deadline"];
    println!("stalls {}", d["stalls"]);
    assert!(d["stalls"]["longest_ms"].as_f64().unwrap() >= 50.0, "{}", d["stalls"]);
    assert!(d["stalls"]["skipped_periods"].as_u64().unwrap() >= 25);
    // The stop: the longest run of cycles missing from the trace (skipped periods have no rows).
    let (h, rows) = trace(&dir);
    let flags = h.iter().position(|x| x == "flags").unwrap();
    let cycles: Vec<u64> = rows.iter().map(|r| r[0].parse().unwrap()).collect();
    let (gap_at, gap) = cycles.windows(2).map(|w| (w[1], w[1] - w[0])).max_by_key(|(_, g)| *g).unwrap();
    assert!(gap >= 25, "60 ms at 500 Hz skips about 30 periods: the largest gap is {gap}");
    let after = rows.iter().find(|r| r[0].parse::<u64>().unwrap() == gap_at).unwrap();
    assert!(after[flags].contains("stall"), "the first cycle after the stop is flagged: {:?}", after[flags]);
    // No trip of any kind came of it: no safe stop from the stop to 100 cycles after it. Every
    // trip a freeze could cause fires within that: missing answers at +2, the following error
    // within a few cycles, plant lost and the drive watchdog at 50 ticks. (A stop later than that
    // is the machine's own missing answer, issue 13's matter: one came at +370 once in 5 runs.)
    let events = d["safe_stop_events"].as_array().unwrap();
    for e in events {
        let c = e["cycle"].as_u64().unwrap();
        assert!(
            c + 5 < gap_at - gap || c > gap_at + 100,
            "a safe stop at cycle {c} near the stop at {gap_at}: {e}"
        );
    }
    let plant: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("plant.json")).unwrap()).unwrap();
    assert_eq!(plant["drive_watchdog_trips"], 0, "{plant}");
    assert!(rep["tracking"]["excluded_cycles"]["by_flag"]["stall"].as_u64().unwrap() > 0);
}

#[test]
fn the_real_time_rig_stays_near_its_lockstep_twin() {
    ftc_tests::twice_on_a_stall(
        "the_real_time_rig_stays_near_its_lockstep_twin",
        the_real_time_rig_stays_near_its_lockstep_twin_once,
    );
}

fn the_real_time_rig_stays_near_its_lockstep_twin_once() {
    let _slot = realtime_slot();
    let out = scratch("twin-ratio");
    // A short hiccup of the machine holds (flagged, left out) instead of stopping the rig, and a
    // stop's rejoin is short: the comparison keeps most of the 1–5 s before the fault.
    let cfg = ftc_tests::realtime_config(
        &out,
        &[
            ("duration_s = 20.0", "duration_s = 6.0"),
            ("max_hold_cycles = 2 ", "max_hold_cycles = 10 "),
            ("model_mass_scale = 1.0", "model_mass_scale = 1.0\nrejoin_s = 0.5"),
        ],
    );
    let stdout = realtime_up(&cfg, &out.join("run"), &["--rig", "test-twin", "--twin"], |_| {});
    println!("{stdout}");
    let dir = out.join("run");
    assert!(dir.join("twin/trace.csv").is_file() && dir.join("compare.md").is_file());
    let rep = report(&dir);
    let twin = &rep["twin"];
    let delay = twin["apply_delay_us"].as_u64().unwrap();
    assert!(delay > 0 && delay < 2000, "{twin}");
    let before = &twin["comparison"]["phases"][0];
    assert_eq!(
        before["name"], "before_fault",
        "no clean cycle before the fault: {}",
        rep["tracking"]["excluded_cycles"]
    );
    for key in ["median_abs_e_rad", "median_abs_dtau_nm"] {
        let r = before["worst_joint"][key]["ratio"].as_f64().unwrap();
        println!("{key}: real time / lockstep with {delay} µs = {r:.3}");
        assert!(r <= 3.0, "{key} ratio {r} over the unflagged cycles");
    }
    // And against the zero-delay twin, the law as the paper simulated it.
    assert!(dir.join("twin-0/trace.csv").is_file() && dir.join("twin-0/compare.md").is_file());
    let zero = &twin["zero_delay"]["comparison"]["phases"][0];
    assert_eq!(zero["name"], "before_fault");
    for key in ["median_abs_e_rad", "median_abs_dtau_nm"] {
        let r = zero["worst_joint"][key]["ratio"].as_f64().unwrap();
        println!("{key}: real time / zero-delay lockstep = {r:.3}");
        assert!(r <= 3.0, "{key} ratio {r} against the zero-delay twin");
    }
}
