//! `ftcctl foxglove` against real rigs, with a real Foxglove WebSocket client
//! (`tests/foxglove/check_view.mjs`: `@foxglove/ws-protocol` from npm, offered only the SDK's
//! subprotocol `foxglove.sdk.v1`, decoding by the advertised schemas): a real-time rig is
//! watched, switched and sent bad input; a read-only view refuses to change it; a lockstep rig
//! runs to its end, bit-identical to `ftcctl sim`, with a frozen view attached; and `run.mcap`
//! carries the same Foxglove topics, read by MCAP's and Google's Python libraries.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use ftc_shared::config::RigConfig;
use ftc_tests::service::{start_program, Service};
use ftc_tests::{bin, config, scratch};
use serde_json::Value;
use std::path::Path;
use std::process::{Child, Command, Stdio};

/// The services a view with `--allow-control` offers, sorted.
const SERVICES: [&str; 6] =
    ["/ftc/fault/clear", "/ftc/fault/inject", "/ftc/resume", "/ftc/status", "/ftc/stop", "/ftc/switch"];

/// A free TCP port on loopback (bound, then let go).
fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

/// `ftcctl foxglove` for `rig` on `port`, its `ready` line waited for.
fn view(rig: &str, port: u16, extra: &[&str], dir: &Path) -> Service {
    let mut cmd = Command::new(bin("ftcctl"));
    cmd.args(["foxglove", "--rig", rig, "--listen", &format!("127.0.0.1:{port}")]).args(extra);
    start_program(cmd, "ftc-foxglove", dir)
}

/// The Node client's JSON report of a `mode` session against `port`.
fn client(port: u16, rig: &str, mode: &str) -> Value {
    let dir = ftc_tests::foxglove_client();
    let o = Command::new("node")
        .arg(dir.join("check_view.mjs"))
        .args([&format!("ws://127.0.0.1:{port}"), bin("ftcctl").to_str().unwrap(), rig, mode])
        .current_dir(&dir)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "node client: {}\n{text}", String::from_utf8_lossy(&o.stderr));
    let v: Value = serde_json::from_str(text.trim()).unwrap_or_else(|e| panic!("{e}: {text}"));
    assert_eq!(v["errors"], serde_json::json!([]), "{v:#}");
    v
}

/// SIGINT, and the exit status and stderr of the process.
fn interrupt(mut s: Service) -> (bool, String) {
    Command::new("kill").args(["-INT", &s.child.id().to_string()]).status().unwrap();
    let ok = s.child.wait().unwrap().success();
    (ok, s.log())
}

fn joint_names(cfg: &Path) -> Vec<String> {
    RigConfig::load(cfg).unwrap().chain().bodies.iter().map(|b| b.joint.clone()).collect()
}

#[test]
fn a_foxglove_client_watches_and_drives_a_real_time_rig_and_a_read_only_view_refuses() {
    let _slot = ftc_tests::realtime_slot();
    let dir = scratch("foxglove-realtime");
    let cfg = ftc_tests::realtime_config(&dir, &[]);
    let rig = &format!("test-foxglove-{}", std::process::id());
    let mut up = Command::new(bin("ftcctl"))
        .args(["up", "--config", cfg.to_str().unwrap(), "--mode", "realtime", "--duration", "60", "--quiet"])
        .args(["--rig", rig, "--out", dir.join("run").to_str().unwrap()])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    ftc_tests::wait_for_cycle(rig, 200).expect("the rig runs");
    let (p1, p2) = (free_port(), free_port());
    let control = view(rig, p1, &["--allow-control", "--config", cfg.to_str().unwrap()], &dir);
    let read_only = view(rig, p2, &[], &dir);

    let v = client(p1, rig, "control");
    let mut offered: Vec<&str> =
        v["services"].as_array().unwrap().iter().map(|s| s.as_str().unwrap()).collect();
    offered.sort_unstable();
    assert_eq!(offered, SERVICES);
    let ch = &v["channels"];
    for (topic, schema, encoding) in [
        ("/joint_states", "foxglove.JointStates", "protobuf"),
        ("/joint_states/desired", "foxglove.JointStates", "protobuf"),
        ("/log", "foxglove.Log", "protobuf"),
        ("/signals", "ftc.Signals", "json"),
        ("/applied", "ftc.Applied", "json"),
        ("/robot_description", "std_msgs/String", "json"),
    ] {
        assert_eq!(ch[topic]["schemaName"], schema, "{topic}: {ch:#}");
        assert_eq!(ch[topic]["encoding"], encoding, "{topic}");
    }
    assert_eq!(ch["/joint_states"]["schemaEncoding"], "protobuf");
    // ≥ 2 s of joint states, named as the URDF's joints, finite, at ≥ 100 a second.
    let (n, span) = (v["joint_states"].as_f64().unwrap(), v["joint_states_span_s"].as_f64().unwrap());
    assert!(span >= 2.0 && n / span >= 100.0, "{n} messages over {span} s");
    assert_eq!(v["joint_names"], serde_json::json!(joint_names(&cfg)));
    assert_eq!(v["positions_finite"], true);
    // τ applied, from the drive's frames, as many as the joint states give or take a refresh.
    let applied = v["applied"].as_f64().unwrap();
    assert!(applied >= 0.9 * n && v["applied_finite"] == true, "{applied} /applied against {n} joint states");
    // Each `ftcctl status` q lies within the view's messages of the same moment.
    let agree = v["agree"].as_array().unwrap();
    assert!(agree.len() >= 2 && agree.iter().all(|a| a["inside"] == true), "{agree:#?}");
    // A switch made with ftcctl is a Log event.
    let target = v["switched_by_ftcctl_to"].as_str().unwrap();
    let logs = v["switch_logs"].as_array().unwrap();
    assert!(logs.iter().any(|l| l["message"].as_str().unwrap().contains(&format!("→ {target}"))), "{logs:?}");
    // The switch service switches the rig.
    assert_eq!(v["service_switch"]["ok"], true, "{}", v["service_switch"]);
    assert_eq!(v["law_after_service"], "baseline");
    // Bad input: each refused with its reason, counted, the rig unchanged.
    let bad = v["bad_args"].as_array().unwrap();
    assert_eq!(bad.len(), 4);
    assert!(bad.iter().all(|b| b["ok"] == false && !b["text"].as_str().unwrap().is_empty()), "{bad:?}");
    assert_eq!(v["law_after_bad_input"], v["law_before_bad_input"]);
    let statuses = v["statuses"].to_string();
    assert!(statuses.contains("Invalid message") && statuses.contains("Unknown channel"), "{statuses}");
    assert!(v["view"]["refused"]["protocol"].as_u64().unwrap() >= 2, "{}", v["view"]);
    assert_eq!(v["view"]["refused"]["service"], 4, "{}", v["view"]);

    // Read-only: nothing that changes the rig is offered, and a call to it is refused.
    let r = client(p2, rig, "readonly");
    assert_eq!(r["services"], serde_json::json!(["/ftc/status"]));
    assert_eq!(r["unoffered_call"]["ok"], false);
    assert_eq!(r["law_after"], r["law_before"]);
    assert!(r["status_call"]["text"].as_str().unwrap().contains("read-only"), "{}", r["status_call"]);
    assert!(r["joint_states"].as_u64().unwrap() > 0);

    for s in [control, read_only] {
        let (ok, log) = interrupt(s);
        assert!(ok && log.contains("cycles published"), "{log}");
    }
    Command::new("kill").args(["-INT", &up.id().to_string()]).status().unwrap();
    let _ = up.wait();
}

/// Waits until `rig`'s bridge answers.
fn wait_for_rig(rig: &str) {
    let start = std::time::Instant::now();
    while ftc_tests::rig_status(rig).is_none() {
        assert!(start.elapsed().as_secs() < 60, "rig {rig} never answered");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
}

fn foxglove_mcap(run: &Path) -> Value {
    let o = Command::new(ftc_tests::python())
        .arg(ftc_tests::root().join("tests/python/foxglove_mcap.py"))
        .arg(run)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).unwrap()
}

#[test]
fn a_frozen_view_never_holds_a_lockstep_rig_and_run_mcap_plays_in_foxglove() {
    let _slot = ftc_tests::busy_slot();
    let dir = scratch("foxglove-lockstep");
    let cfg = config("paper-sim.toml");
    let rig = &format!("test-foxglove-ls-{}", std::process::id());
    let common =
        ["--config", cfg.to_str().unwrap(), "--controller", "s-tsmc2", "--duration", "60", "--quiet"];
    let (up_dir, sim_dir) = (dir.join("up"), dir.join("sim"));
    let up: Child = Command::new(bin("ftcctl"))
        .arg("up")
        .args(common)
        .args(["--rig", rig, "--out", up_dir.to_str().unwrap()])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    wait_for_rig(rig);
    let frozen = view(rig, free_port(), &["--config", cfg.to_str().unwrap()], &dir);
    Command::new("kill").args(["-STOP", &frozen.child.id().to_string()]).status().unwrap();
    let at = ftc_tests::rig_status(rig).and_then(|s| s["cycle"].as_u64());
    let o = up.wait_with_output().unwrap();
    assert!(o.status.success(), "up with a frozen view: {}", String::from_utf8_lossy(&o.stderr));
    let at = at.expect("the view froze while the rig ran");
    assert!(at + 4096 < 30_000, "frozen at cycle {at}: its buffers must have filled before the end");
    Command::new("kill").args(["-CONT", &frozen.child.id().to_string()]).status().unwrap();
    let (ok, log) = interrupt(frozen);
    assert!(ok, "{log}");
    let published: u64 =
        log.split(" cycles published").next().and_then(|s| s.rsplit(' ').next()).unwrap().parse().unwrap();
    assert!(published < 30_000, "a frozen view loses frames, the rig none: {log}");

    let sim = Command::new(bin("ftcctl"))
        .arg("sim")
        .args(common)
        .args(["--out", sim_dir.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(sim.status.success(), "{}", String::from_utf8_lossy(&sim.stderr));
    let trace = |d: &Path| std::fs::read_to_string(d.join("trace.csv")).unwrap();
    assert!(trace(&up_dir) == trace(&sim_dir), "up's trace (frozen view attached) differs from sim's");

    for run in [&sim_dir, &up_dir] {
        let m = foxglove_mcap(run);
        let ch = &m["channels"];
        assert_eq!(ch["/joint_states"]["schema"], "foxglove.JointStates", "{ch:#}");
        assert_eq!(ch["/joint_states"]["schema_encoding"], "protobuf");
        assert_eq!(ch["/joint_states"]["message_encoding"], "protobuf");
        assert_eq!(ch["/joint_states/desired"]["schema"], "foxglove.JointStates");
        assert_eq!(ch["/log"]["schema"], "foxglove.Log");
        assert_eq!(ch["/signals"]["schema"], "ftc.Signals");
        assert_eq!(ch["/applied"]["schema"], "ftc.Applied");
        assert_eq!(m["applied_equal"], true, "/applied τ ≠ trace.csv τ applied: {}", m["applied_mismatch"]);
        assert_eq!(ch["/robot_description"]["schema"], "std_msgs/String");
        assert_eq!(m["names"], serde_json::json!(joint_names(&cfg)));
        assert_eq!(m["joint_states"], 30_000, "one message a cycle");
        assert_eq!(m["in_order"], true);
        assert_eq!(m["equal"], true, "JointStates q ≠ trace.csv q: {}", m["first_mismatch"]);
        let log = m["log"].to_string();
        assert!(log.contains("actuator fault on joint 2"), "the paper's fault is an event: {log}");
    }
}

/// The shipped layout names only topics ftc serves, `/signals` and `/applied` fields their schemas
/// have, and
/// services a view offers: it cannot drift from the code.
#[test]
fn the_layout_names_only_what_ftc_serves() {
    use controller_svc::recording::foxglove::{self as fx, Arm};
    let text = std::fs::read_to_string(config("monitoring/foxglove-layout.json")).unwrap();
    let layout: Value = serde_json::from_str(&text).unwrap();
    let schemas: std::collections::BTreeMap<&str, Value> = [
        (fx::SIGNALS, serde_json::from_str(&Arm::signals_schema()).unwrap()),
        (fx::APPLIED, serde_json::from_str(&Arm::applied_schema()).unwrap()),
    ]
    .into();
    let topics = fx::TOPICS;
    let (mut paths, mut names, mut services) = (0, 0, 0);
    let mut walk = vec![&layout["configById"]];
    while let Some(v) = walk.pop() {
        match v {
            Value::Object(m) => {
                for (key, x) in m {
                    match (key.as_str(), x.as_str()) {
                        ("value", Some(path)) => {
                            let (topic, field) = path.split_once('.').unwrap();
                            let schema =
                                schemas.get(topic).unwrap_or_else(|| panic!("{path}: no plot topic"));
                            let field = field.split('[').next().unwrap();
                            assert!(schema["properties"][field].is_object(), "{topic} has no {field}");
                            paths += 1;
                        }
                        ("topic" | "jointStateTopic" | "topicToRender", Some(t)) => {
                            assert!(topics.contains(&t), "{t} is not a topic ftc serves");
                            names += 1;
                        }
                        ("serviceName", Some(s)) => {
                            assert!(SERVICES.contains(&s), "{s} is not a service the view offers");
                            services += 1;
                        }
                        _ => walk.push(x),
                    }
                }
            }
            Value::Array(a) => walk.extend(a),
            _ => {}
        }
    }
    assert!(
        paths >= 10 && names >= 5 && services >= 2,
        "{paths} plot paths, {names} topics, {services} services"
    );
    let panels: Vec<&String> = layout["configById"].as_object().unwrap().keys().collect();
    for kind in ["3D!", "Plot!", "RosOut!", "CallService!"] {
        assert!(panels.iter().any(|p| p.starts_with(kind)), "no {kind} panel in {panels:?}");
    }
}
