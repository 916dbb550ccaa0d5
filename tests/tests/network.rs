//! A rig across two hosts through `ftcctl gateway` (zenoh): two network namespaces joined by a
//! veth pair, each with its own `/dev/shm` and `/tmp/iceoryx2` (`ftc_tests::hosts`), so nothing
//! but the link joins them. From host B the rig answers `status` and `list`; it changes only when
//! A's gateway allows control; its telemetry reaches a Python zenoh client without gaps; a dying
//! or stalled gateway leaves the rig running; a controller on B runs the rig in lockstep
//! bit-identical to `ftcctl sim`, and in real time (the cycle on the gateways' sealed UDP socket by
//! default, or on zenoh) rides out a cut link by a safe stop and its recovery, reports its cycle
//! hop by hop and runs its lockstep twin; with mutual TLS a client without the certificate is
//! refused.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use ftc_tests::hosts::{Host, TwoHosts};
use ftc_tests::service::{start_on, start_program, Service};
use ftc_tests::{bin, realtime_config, scratch};
use serde_json::Value;
use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn two_hosts() -> Option<TwoHosts> {
    if !ftc_tests::requires("root (network and mount namespaces)", ftc_tests::is_root()) {
        return None;
    }
    Some(TwoHosts::new().expect("two hosts"))
}

/// `ftcctl gateway ARGS` on `host`, once it says `ready`.
fn gateway(host: &Host, dir: &Path, args: &[&str]) -> Service {
    let mut cmd = host.command(bin("ftcctl"));
    cmd.arg("gateway").args(args);
    start_program(cmd, "gateway", dir)
}

/// `ftcctl ARGS` on `host`.
fn ftcctl(host: &Host, args: &[&str]) -> Output {
    host.output(bin("ftcctl"), args)
}

fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

/// The bridge's status on `host`, through whatever serves it there.
fn status(host: &Host, rig: &str) -> Option<Value> {
    let o = ftcctl(host, &["status", "--rig", rig, "--json", "--timeout-ms", "1000"]);
    serde_json::from_slice(&o.stdout).ok()
}

/// Waits (a minute at most) until the rig's bridge on `host` has run cycle `k`.
fn wait_for_cycle(host: &Host, rig: &str, k: u64) -> Value {
    let start = Instant::now();
    loop {
        if let Some(s) = status(host, rig).filter(|s| s["cycle"].as_u64().is_some_and(|c| c >= k)) {
            return s;
        }
        assert!(start.elapsed() < Duration::from_secs(60), "rig {rig} never reached cycle {k}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn signal(service: &Service, sig: &str) {
    let ok = Command::new("kill").args([sig, &service.child.id().to_string()]).status().unwrap().success();
    assert!(ok, "kill {sig}");
}

/// The three services of `rig` on `host`.
fn start_rig(host: &Host, cfg: &Path, rig: &str, dir: &Path) -> [Service; 3] {
    [
        start_on(host, "plant-sim", cfg, rig, dir, &[]),
        start_on(host, "controller-svc", cfg, rig, dir, &[]),
        start_on(host, "hw-bridge", cfg, rig, dir, &[]),
    ]
}

#[test]
fn host_b_watches_the_rig_and_changes_it_only_when_a_allows_control() {
    let Some(hosts) = two_hosts() else { return };
    let _slot = ftc_tests::realtime_slot();
    let (rig, dir) = ("test-net-watch", scratch("network-watch"));
    let cfg = realtime_config(&dir, &[("duration_s = 20.0", "duration_s = 600.0\nmode = \"realtime\"")]);
    let _rig = start_rig(&hosts.a, &cfg, rig, &dir);
    wait_for_cycle(&hosts.a, rig, 100);
    // Nothing of the rig on B before the gateways: the hosts share no memory.
    assert!(status(&hosts.b, rig).is_none(), "host B sees host A's rig without a gateway");

    let a_end = hosts.a.endpoint(7447);
    let mut gw_a = gateway(&hosts.a, &dir, &["--rig", rig, "--listen", &a_end]);
    let _gw_b = gateway(&hosts.b, &dir, &["--rig", rig, "--connect", &a_end]);

    let s = wait_for_cycle(&hosts.b, rig, 200);
    assert_eq!(s["controller"]["active"], "s-tsmc2", "{s}");
    let list = ftcctl(&hosts.b, &["list", "--rig", rig]);
    assert!(list.status.success() && text(&list).contains("s-tsmc1"), "{}", text(&list));

    let refused = ftcctl(&hosts.b, &["switch", "s-tsmc1", "--rig", rig]);
    assert!(!refused.status.success(), "a read-only gateway let a switch through: {}", text(&refused));
    assert!(text(&refused).contains("--allow-control"), "{}", text(&refused));
    let a_view = status(&hosts.a, rig).unwrap();
    assert_eq!(a_view["controller"]["active"], "s-tsmc2", "the refused switch changed the rig");

    // A Python zenoh client on B: 10 s of telemetry as JSON, counted by cycle; a malformed request.
    let script = ftc_tests::root().join("tests/python/zenoh_reader.py");
    let py = hosts.b.output(ftc_tests::python(), &[script.to_str().unwrap(), &a_end, rig, "10"]);
    assert!(py.status.success(), "zenoh_reader.py: {}", text(&py));
    let read: Value = serde_json::from_slice(&py.stdout).unwrap();
    let ks: Vec<u64> = read["k"].as_array().unwrap().iter().map(|k| k.as_u64().unwrap()).collect();
    let flags: Vec<u64> = read["flags"].as_array().unwrap().iter().map(|f| f.as_u64().unwrap()).collect();
    // The rig's own skipped periods (a VM that stalls) run fewer cycles than 5000 in 10 s; the
    // loop below checks that none of those it ran was lost on the way.
    assert!(ks.len() >= 2500, "{} telemetry frames in 10 s at 500 Hz", ks.len());
    const GAP: u64 = ftc_shared::ipc::frames::telemetry_flags::GAP as u64;
    for i in 1..ks.len() {
        // A cycle the controller itself skipped carries its GAP flag; any other hole is the link's.
        assert!(
            ks[i] == ks[i - 1] + 1 || (ks[i] > ks[i - 1] && flags[i] & GAP != 0),
            "telemetry lost on the way to host B: cycle {} after {}",
            ks[i],
            ks[i - 1]
        );
    }
    let malformed = read["malformed_reply"].as_str().unwrap_or_default();
    assert!(malformed.contains("3 bytes is no control request"), "{read}");
    let counts = &read["status"]["counts"];
    assert!(counts["malformed_requests"].as_u64() >= Some(1), "{read}");
    assert!(counts["refused_requests"].as_u64() >= Some(1), "{read}");
    assert!(gw_a.log().contains("malformed"), "the gateway's log: {}", gw_a.log());

    // The same rig, its gateway now allowing control: B's switch takes effect on A.
    gw_a.terminate();
    let _gw_a = gateway(&hosts.a, &dir, &["--rig", rig, "--listen", &a_end, "--allow-control"]);
    let start = Instant::now();
    let switched = loop {
        let o = ftcctl(&hosts.b, &["switch", "s-tsmc1", "--rig", rig]);
        if o.status.success() || start.elapsed() > Duration::from_secs(30) {
            break o;
        }
        std::thread::sleep(Duration::from_millis(200));
    };
    assert!(switched.status.success(), "{}", text(&switched));
    let a_view = status(&hosts.a, rig).unwrap();
    assert_eq!(a_view["controller"]["active"], "s-tsmc1", "{a_view}");
    assert_eq!(a_view["controller"]["switches"]["s-tsmc1"]["bumpless"], 1, "{a_view}");
}

#[test]
fn a_dead_or_stalled_gateway_leaves_the_rig_running() {
    let Some(hosts) = two_hosts() else { return };
    ftc_tests::twice_on_a_stall("realtime gateway kill", || {
        let _slot = ftc_tests::realtime_slot();
        let (rig, dir) = ("test-net-kill-rt", scratch("network-kill-rt"));
        let cfg = realtime_config(&dir, &[("duration_s = 20.0", "duration_s = 600.0\nmode = \"realtime\"")]);
        let _rig = start_rig(&hosts.a, &cfg, rig, &dir);
        let a_end = hosts.a.endpoint(7447);
        let mut gw_a = gateway(&hosts.a, &dir, &["--rig", rig, "--listen", &a_end]);
        let mut gw_b = gateway(&hosts.b, &dir, &["--rig", rig, "--connect", &a_end]);
        let before = wait_for_cycle(&hosts.b, rig, 500);
        let before = wait_for_cycle(&hosts.a, rig, before["cycle"].as_u64().unwrap());
        gw_b.kill9();
        gw_a.kill9();
        let k = before["cycle"].as_u64().unwrap();
        let after = wait_for_cycle(&hosts.a, rig, k + 1000);
        assert_eq!(after["missed"], before["missed"], "cycles missed while the gateways died: {after}");
        assert_eq!(after["safe_stops"], before["safe_stops"], "{after}");
    });

    // Lockstep: a stalled gateway (SIGSTOP) would hold the rig at its buffer (4096 frames) if the
    // rig waited for it; a guest's frames are dropped instead.
    let _slot = ftc_tests::busy_slot();
    let (rig, dir) = ("test-net-kill-ls", scratch("network-kill-ls"));
    let cfg = realtime_config(&dir, &[("duration_s = 20.0", "duration_s = 3600.0\nmode = \"lockstep\"")]);
    let _rig = start_rig(&hosts.a, &cfg, rig, &dir);
    let a_end = hosts.a.endpoint(7447);
    let gw_a = gateway(&hosts.a, &dir, &["--rig", rig, "--listen", &a_end]);
    let mut gw_b = gateway(&hosts.b, &dir, &["--rig", rig, "--connect", &a_end]);
    let k = wait_for_cycle(&hosts.b, rig, 1000)["cycle"].as_u64().unwrap();
    signal(&gw_a, "-STOP");
    wait_for_cycle(&hosts.a, rig, k + 3 * 4096);
    signal(&gw_a, "-CONT");
    let k = wait_for_cycle(&hosts.b, rig, k + 3 * 4096)["cycle"].as_u64().unwrap();
    signal(&gw_b, "-STOP");
    let k = wait_for_cycle(&hosts.a, rig, k + 3 * 4096)["cycle"].as_u64().unwrap();
    gw_b.kill9();
    drop(gw_a);
    wait_for_cycle(&hosts.a, rig, k + 4096);
}

/// A rig config for the remote-controller runs: `mode`, `duration_s`, then `edits`.
fn remote_config(dir: &Path, mode: &str, duration_s: f64, edits: &[(&str, &str)]) -> std::path::PathBuf {
    let run = format!("duration_s = {duration_s:.1}\nmode = \"{mode}\"");
    realtime_config(dir, &[&[("duration_s = 20.0", run.as_str())][..], edits].concat())
}

/// `ftcctl up --remote-controller UP_ARGS` on A with the gateways and controller-svc on B; the
/// run's output. The controller starts a second after the gateways, as an operator's would: `up` has
/// asked for it through them by then, and the far gateway's "nobody answers here" is no answer.
/// A failure in `during` ends the run and says what `up` printed.
fn remote_controller_run(
    hosts: &TwoHosts,
    rig: &str,
    cfg: &Path,
    (out, up_args): (&Path, &[&str]),
    during: impl FnOnce(),
) -> Output {
    remote_controller_run_with(hosts, rig, cfg, (out, up_args, &[]), during).0
}

/// As `remote_controller_run`, with more flags for the rig host's gateway; also both gateways'
/// logs, once they were stopped (their last line counts what they carried).
fn remote_controller_run_with(
    hosts: &TwoHosts,
    rig: &str,
    cfg: &Path,
    (out, up_args, gw_args): (&Path, &[&str], &[&str]),
    during: impl FnOnce(),
) -> (Output, [String; 2]) {
    let dir = out.parent().unwrap();
    let up = hosts
        .a
        .command(bin("ftcctl"))
        .args(["up", "--remote-controller", "--config", cfg.to_str().unwrap(), "--rig", rig])
        .args(["--out", out.to_str().unwrap(), "--quiet"])
        .args(up_args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let a_end = hosts.a.endpoint(7447);
    // Above the plant's SCHED_FIFO 70: an ordinary gateway waits behind the services' polling.
    let rt = ["--fifo-priority", "75"];
    let mut gw_a = gateway(
        &hosts.a,
        dir,
        &[&["--rig", rig, "--listen", &a_end, "--remote-controller"][..], &rt, gw_args].concat(),
    );
    let mut gw_b = gateway(&hosts.b, dir, &[&["--rig", rig, "--connect", &a_end][..], &rt].concat());
    std::thread::sleep(Duration::from_secs(1));
    let _controller = start_on(&hosts.b, "controller-svc", cfg, rig, dir, &[]);
    if let Err(why) = std::panic::catch_unwind(std::panic::AssertUnwindSafe(during)) {
        let _ = Command::new("kill").args(["-INT", &up.id().to_string()]).status();
        let up = up.wait_with_output().unwrap();
        let why = why.downcast_ref::<String>().cloned().unwrap_or_default();
        panic!("{why}; up --remote-controller said: {}", text(&up));
    }
    let up = up.wait_with_output().unwrap();
    gw_a.terminate();
    gw_b.terminate();
    (up, [gw_a.log(), gw_b.log()])
}

#[test]
fn a_controller_on_host_b_runs_the_rig_in_lockstep_bit_identical_to_sim() {
    let Some(hosts) = two_hosts() else { return };
    let _slot = ftc_tests::busy_slot();
    let (rig, dir) = ("test-net-remote-ls", scratch("network-remote-ls"));
    let cfg = remote_config(&dir, "lockstep", 4.0, &[]);
    let (up_dir, sim_dir) = (dir.join("up"), dir.join("sim"));
    let up = remote_controller_run(&hosts, rig, &cfg, (&up_dir, &[]), || {});
    assert!(up.status.success(), "up --remote-controller: {}", text(&up));
    assert!(text(&up).contains("telemetry gaps: 0"), "{}", text(&up));
    let sim = Command::new(bin("ftcctl"))
        .args(["sim", "--config", cfg.to_str().unwrap(), "--quiet", "--out", sim_dir.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(sim.status.success(), "{}", text(&sim));
    let a = std::fs::read_to_string(up_dir.join("trace.csv")).unwrap();
    let b = std::fs::read_to_string(sim_dir.join("trace.csv")).unwrap();
    assert_eq!(a.lines().count(), 2001, "4 s at 500 Hz plus the header");
    assert_eq!(a, b, "the remote-controller trace differs from ftcctl sim's");
}

/// A real-time remote-controller config at 400 Hz with 90 % of the period to answer, and 5 good
/// cycles to recover from a safe stop, in a scratch folder `name`; and the run's folder.
fn remote_400_hz(name: &str, duration_s: f64) -> (std::path::PathBuf, std::path::PathBuf) {
    let dir = scratch(name);
    let edits = [
        ("rate_hz = 500.0", "rate_hz = 400.0"),
        ("fraction = 0.5", "fraction = 0.9"),
        ("auto_good_cycles = 25", "auto_good_cycles = 5"),
    ];
    (remote_config(&dir, "realtime", duration_s, &edits), dir.join("up"))
}

/// Once the rig is past cycle 1200: the link down for 200 ms, then up again.
fn cut_the_link(hosts: &TwoHosts, rig: &str) {
    wait_for_cycle(&hosts.a, rig, 1200);
    hosts.a.set_link(false);
    std::thread::sleep(Duration::from_millis(200));
    hosts.a.set_link(true);
}

/// `deadline.json` has the cut's safe stop (no controller answers), and the rig recovered from it.
fn assert_the_cut_was_a_safe_stop_and_recovered(deadline: &Value) {
    let events = deadline["safe_stop_events"].as_array().unwrap();
    let cut = events
        .iter()
        .find(|e| e["code"] == "controller_missing" && e["cycle"].as_u64() > Some(1200))
        .unwrap_or_else(|| panic!("no safe stop for the cut link: {deadline}"));
    assert!(cut["recovered_at"].as_u64().is_some(), "the rig did not recover: {cut}");
    assert!(cut["cause"].as_str().unwrap().contains("controller answers missing"), "{cut}");
}

/// The cut is under test, not the link's timing (tests/bench/two_hosts.sh measures that): at
/// 400 Hz (the ESO's gains want at least ~335 Hz) a remote answer has 90 % of the period, 2.25 ms,
/// and the rig recovers after 5 good cycles. At 500 Hz, half a period and 25 good cycles, a
/// remote loop missing a third of its deadlines recovered only by luck (a CI run saw none in 7 s);
/// on a noisy CI VM the loop missed 40 % of even 2.25 ms deadlines, and 25 good cycles in a row
/// never came in 6 s. Here the cycle is on zenoh (`--cycle-on-zenoh`); the UDP test below cuts it
/// on the gateways' own socket.
#[test]
fn a_controller_on_host_b_rides_out_a_200_ms_cut_by_a_safe_stop_and_recovery() {
    let Some(hosts) = two_hosts() else { return };
    ftc_tests::twice_on_a_stall("remote controller link cut", || {
        let _slot = ftc_tests::realtime_slot();
        let (rig, (cfg, out)) = ("test-net-remote-rt", remote_400_hz("network-remote-rt", 10.0));
        let (up, [log_a, _]) =
            remote_controller_run_with(&hosts, rig, &cfg, (&out, &[], &["--cycle-on-zenoh"]), || {
                cut_the_link(&hosts, rig)
            });
        assert!(up.status.success(), "up --remote-controller: {}", text(&up));
        assert!(!log_a.contains("the cycle goes over UDP"), "--cycle-on-zenoh: {log_a}");
        let deadline: Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("deadline.json")).unwrap()).unwrap();
        assert_the_cut_was_a_safe_stop_and_recovered(&deadline);
    });
}

/// Where a remote cycle's time goes: `report.json` → `link` has each hop, and their means add up
/// to the bridge's own encoder → torque latency (measured apart, at the bridge) within 10 %: no
/// hop is missing or counted twice, and none mixes the two hosts' clocks. `--twin` runs the
/// lockstep twin at the remote loop's measured median delay. 400 Hz and 90 % of the period, as
/// for the cut: the link's timing is measured by tests/bench/two_hosts.sh, not asserted here. On
/// the gateways' defaults: the cycle on their sealed UDP socket, beside zenoh's endpoint.
#[test]
fn a_remote_cycle_is_reported_hop_by_hop_and_its_twin_runs_at_the_remote_delay() {
    let Some(hosts) = two_hosts() else { return };
    ftc_tests::twice_on_a_stall("remote controller hops", || {
        let _slot = ftc_tests::realtime_slot();
        let (rig, (cfg, out)) = ("test-net-remote-hops", remote_400_hz("network-remote-hops", 6.0));
        let (up, [log_a, log_b]) =
            remote_controller_run_with(&hosts, rig, &cfg, (&out, &["--twin"], &[]), || {});
        assert!(up.status.success(), "up --remote-controller --twin: {}", text(&up));
        let udp = format!("the cycle goes over UDP, sealed: datagrams taken at {}:7448", hosts.a.addr);
        assert!(log_a.contains(&udp), "gateway A, by default: {log_a}");
        assert!(log_b.contains("the cycle's UDP session with"), "gateway B: {log_b}");
        assert!(log_a.contains("in a session of its own"), "gateway A: {log_a}");
        let report = report_json(&out);
        let link = &report["link"];
        let hops = link["hops"].as_array().unwrap_or_else(|| panic!("no link part: {report}"));
        let keys: Vec<&str> = hops.iter().map(|h| h["key"].as_str().unwrap()).collect();
        assert_eq!(keys.len(), 10, "{keys:?}");
        assert!(keys.contains(&"link_round_trip") && keys.contains(&"controller_wake"), "{keys:?}");
        let on_time = report["deadline"]["on_time"].as_u64().unwrap();
        let booked = link["cycles"].as_u64().unwrap();
        assert!(booked * 10 >= on_time * 9, "{booked} cycles booked of {on_time} answered on time");
        assert_the_hops_add_up_to_the_latency(&report);
        let md = std::fs::read_to_string(out.join("report.md")).unwrap();
        assert!(md.contains("## The remote cycle hop by hop"), "{md}");
        let median = report["deadline"]["apply_delay_us"]["p50"].as_f64().unwrap();
        assert_eq!(report["twin"]["apply_delay_us"].as_f64(), Some(median.round()), "{}", report["twin"]);
        assert!(out.join("compare.json").exists() && out.join("twin/trace.csv").exists());
    });
}

/// `--cycle-udp ADDR:PORT`: the encoder goes out and the torque comes back as sealed datagrams on a
/// socket of the gateways' own, bound where asked, everything else over zenoh. The same checks as over zenoh, in one run: a 200 ms
/// cut is a safe stop the rig recovers from, and the hops of the booked cycles add up to the
/// bridge's latency within 10 %; the gateways' counts say the cycle crossed as datagrams. The
/// rig's gateway carries the cycle in one thread (`--cycle-one-thread`: the encoder's reader polls
/// for its torque); the other host's import blocks in `recv`, as both do by default.
#[test]
fn over_the_udp_cycle_path_a_remote_cycle_rides_out_a_cut_and_is_booked_hop_by_hop() {
    let Some(hosts) = two_hosts() else { return };
    ftc_tests::twice_on_a_stall("remote controller over UDP", || {
        let _slot = ftc_tests::realtime_slot();
        let (rig, (cfg, out)) = ("test-net-remote-udp", remote_400_hz("network-remote-udp", 10.0));
        let bind = format!("{}:7450", hosts.a.addr);
        let gateway_a = ["--cycle-udp", bind.as_str(), "--cycle-one-thread"];
        let (up, [log_a, log_b]) =
            remote_controller_run_with(&hosts, rig, &cfg, (&out, &[], &gateway_a), || {
                cut_the_link(&hosts, rig)
            });
        assert!(up.status.success(), "up --remote-controller: {}", text(&up));
        let report = report_json(&out);
        assert_the_cut_was_a_safe_stop_and_recovered(&report["deadline"]);
        assert_the_hops_add_up_to_the_latency(&report);
        let on_time = report["deadline"]["on_time"].as_u64().unwrap();
        for (host, log) in [("A", &log_a), ("B", &log_b)] {
            assert!(log.contains("the cycle goes over UDP"), "gateway {host}: {log}");
            let (sent, taken) =
                udp_counts(log).unwrap_or_else(|| panic!("gateway {host} counted no datagrams: {log}"));
            assert!(
                sent * 10 >= on_time * 9 && taken * 10 >= on_time * 9,
                "gateway {host}: {sent} sent, {taken} taken, {on_time} cycles on time"
            );
        }
        assert!(log_a.contains("the cycle's UDP peer is"), "{log_a}");
    });
}

/// A run's `report.json`.
fn report_json(out: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap()
}

/// The means of the `link` part's hops add up to the bridge's own encoder → torque latency within
/// 10 %: no hop is missing or counted twice, and none mixes the two hosts' clocks.
fn assert_the_hops_add_up_to_the_latency(report: &Value) {
    let link = &report["link"];
    let hops = link["hops"].as_array().unwrap_or_else(|| panic!("no link part: {report}"));
    let sum: f64 = hops.iter().map(|h| h["us"]["mean"].as_f64().unwrap()).sum();
    let latency = report["deadline"]["latency_us"]["mean"].as_f64().unwrap();
    assert!(latency > 0.0, "{}", report["deadline"]["latency_us"]);
    assert!(
        (sum - latency).abs() <= 0.1 * latency,
        "the hops add up to {sum:.1} µs, the bridge measured {latency:.1} µs: {link}"
    );
}

/// A gateway's last count of the cycle's datagrams sent and frames taken from them.
fn udp_counts(log: &str) -> Option<(u64, u64)> {
    let line = log.lines().rev().find(|l| l.contains("the cycle over UDP: datagrams out"))?;
    let after = |what: &str| -> Option<u64> {
        let rest = &line[line.find(what)? + what.len()..];
        rest.split(|c: char| !c.is_ascii_digit()).next()?.parse().ok()
    };
    Some((after("datagrams out ")?, after("frames in ")?))
}

/// A CA, and a certificate and key signed by it for `name`, in `dir` (openssl).
fn certificates(dir: &Path) {
    let sh = |script: &str| {
        let o = Command::new("sh").arg("-c").arg(script).current_dir(dir).output().unwrap();
        assert!(o.status.success(), "{script}: {}", text(&o));
    };
    sh("openssl req -x509 -newkey rsa:2048 -nodes -keyout ca.key -out ca.pem -days 2 -subj /CN=ftc-test-ca");
    for name in ["server", "client"] {
        sh(&format!(
            "openssl req -newkey rsa:2048 -nodes -keyout {name}.key -out {name}.csr -subj /CN={name} && \
             printf 'subjectAltName=DNS:localhost,IP:127.0.0.1\\n' > {name}.ext && \
             openssl x509 -req -in {name}.csr -CA ca.pem -CAkey ca.key -CAcreateserial -out {name}.pem -days 2 -extfile {name}.ext"
        ));
    }
}

#[test]
fn with_mutual_tls_a_client_without_the_certificate_is_refused() {
    let Some(hosts) = two_hosts() else { return };
    let _slot = ftc_tests::realtime_slot();
    let (rig, dir) = ("test-net-mtls", scratch("network-mtls"));
    certificates(&dir);
    let d = dir.display();
    let tls = |own: &str| {
        format!(
            "{{ transport: {{ link: {{ tls: {{ root_ca_certificate: \"{d}/ca.pem\", enable_mtls: true, \
             verify_name_on_connect: false{own} }} }} }} }}"
        )
    };
    let write = |name: &str, body: String| {
        let path = dir.join(name);
        std::fs::write(&path, body).unwrap();
        path.to_str().unwrap().to_owned()
    };
    let server = write(
        "server.json5",
        tls(&format!(", listen_private_key: \"{d}/server.key\", listen_certificate: \"{d}/server.pem\"")),
    );
    let client = write(
        "client.json5",
        tls(&format!(", connect_private_key: \"{d}/client.key\", connect_certificate: \"{d}/client.pem\"")),
    );
    let stranger = write("stranger.json5", tls(""));

    let cfg = realtime_config(&dir, &[("duration_s = 20.0", "duration_s = 600.0\nmode = \"realtime\"")]);
    let _rig = start_rig(&hosts.a, &cfg, rig, &dir);
    let a_end = format!("tls/{}:7447", hosts.a.addr);
    let _gw_a = gateway(&hosts.a, &dir, &["--rig", rig, "--listen", &a_end, "--zenoh-config", &server]);

    let refused = hosts.b.output(
        bin("ftcctl"),
        &["gateway", "--rig", rig, "--connect", &a_end, "--zenoh-config", &stranger, "--wait-s", "5"],
    );
    assert!(!refused.status.success(), "a client without a certificate got through: {}", text(&refused));
    assert!(text(&refused).contains("no gateway of rig"), "{}", text(&refused));

    let _gw_b = gateway(&hosts.b, &dir, &["--rig", rig, "--connect", &a_end, "--zenoh-config", &client]);
    let s = wait_for_cycle(&hosts.b, rig, 100);
    assert_eq!(s["rig"], rig, "{s}");
}
