//! `ftcctl metrics` against a real rig (the three services started on their own, in real time):
//! scraped twice and parsed by the Prometheus client's own Python text parser, the counters exist,
//! carry their labels and grow; an operator's switch shows in the switch counter and the active
//! law; a killed bridge turns `ftc_up` to 0 with no stale figure served. The example Grafana
//! dashboard (`config/monitoring/`) names only series the endpoint has.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use ftc_tests::service::start_rig;
use serde_json::Value;
use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};

/// One scrape, parsed by `tests/python/read_metrics.py`.
fn scrape(url: &str) -> Value {
    let script = ftc_tests::root().join("tests/python/read_metrics.py");
    let o = Command::new(ftc_tests::python()).arg(script).arg(url).output().unwrap();
    assert!(o.status.success(), "read_metrics.py: {}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).unwrap()
}

/// The value of the sample `name` whose labels include `labels`.
fn value(s: &Value, family: &str, name: &str, labels: &[(&str, &str)]) -> Option<f64> {
    s["families"][family]["samples"].as_array()?.iter().find_map(|x| {
        let matches = x["name"] == name && labels.iter().all(|(k, v)| x["labels"][*k].as_str() == Some(*v));
        matches.then(|| x["value"].as_f64()).flatten()
    })
}

#[test]
fn metrics_of_a_running_rig_parse_grow_and_go_down_with_it() {
    let _slot = ftc_tests::realtime_slot();
    let rig = "test-metrics";
    let dir = ftc_tests::scratch("metrics");
    let cfg =
        ftc_tests::realtime_config(&dir, &[("duration_s = 20.0", "duration_s = 600.0\nmode = \"realtime\"")]);
    let mut services = start_rig(&cfg, rig, &dir);
    let running = ftc_tests::wait_for_cycle(rig, 100).expect("the rig runs");

    let mut metrics = Command::new(ftc_tests::bin("ftcctl"))
        .args(["metrics", "--rig", rig, "--listen", "127.0.0.1:0"])
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let line = BufReader::new(metrics.stdout.take().unwrap()).lines().next().unwrap().unwrap();
    let url = line.split_whitespace().last().unwrap().to_owned();
    assert!(url.starts_with("http://127.0.0.1:") && url.ends_with("/metrics"), "{line}");

    let first = scrape(&url);
    assert!(first["content_type"].as_str().unwrap().starts_with("text/plain; version=0.0.4"), "{first}");
    let lab = [("rig", rig)];
    assert_eq!(value(&first, "ftc_up", "ftc_up", &lab), Some(1.0));
    for family in ["ftc_cycles", "ftc_on_time_cycles", "ftc_missed_cycles", "ftc_safe_stops", "ftc_switches"]
    {
        assert_eq!(first["families"][family]["type"], "counter", "{family}: {first}");
    }
    for cause in ftc_shared::monitor::deadline::StopCause::CODES {
        assert!(
            value(&first, "ftc_safe_stops", "ftc_safe_stops_total", &[("rig", rig), ("cause", cause)])
                .is_some(),
            "ftc_safe_stops_total{{cause={cause:?}}}"
        );
    }
    let h = "ftc_encoder_to_torque_latency_seconds";
    assert_eq!(first["families"][h]["type"], "histogram");
    assert!(
        value(&first, h, &format!("{h}_bucket"), &[("le", "0.001")]).is_some(),
        "{}",
        first["families"][h]
    );
    for joint in ["1", "2", "3"] {
        let e = value(
            &first,
            "ftc_tracking_error_abs_radians",
            "ftc_tracking_error_abs_radians",
            &[("joint", joint)],
        );
        assert!(e.is_some_and(|e| e.is_finite() && e >= 0.0), "joint {joint}: {e:?}");
    }
    assert_eq!(value(&first, "ftc_active_law", "ftc_active_law", &[("law", "s-tsmc2")]), Some(1.0));
    // The example Grafana dashboard asks only for series the endpoint has.
    let dashboard = std::fs::read_to_string(ftc_tests::config("monitoring/grafana-dashboard.json"))
        .expect("the dashboard");
    let names: Vec<&str> = first["families"]
        .as_object()
        .unwrap()
        .values()
        .flat_map(|f| f["samples"].as_array().unwrap().iter().map(|x| x["name"].as_str().unwrap()))
        .collect();
    let mut asked = 0;
    for token in dashboard.split(|c: char| !(c.is_ascii_alphanumeric() || c == '_')) {
        if token.starts_with("ftc_") {
            asked += 1;
            assert!(names.contains(&token), "the dashboard asks for {token}, which the endpoint lacks");
        }
    }
    assert!(asked >= 15, "{asked} series named in the dashboard");

    // Two hundred cycles on: the counters grew.
    let at = first["families"]["ftc_cycle"]["samples"][0]["value"].as_f64().unwrap() as u64;
    assert!(at >= running["cycle"].as_u64().unwrap());
    ftc_tests::wait_for_cycle(rig, at + 200).unwrap();
    let second = scrape(&url);
    let grew = |family: &str, name: &str| {
        let (a, b) =
            (value(&first, family, name, &lab).unwrap(), value(&second, family, name, &lab).unwrap());
        assert!(b > a, "{name}: {a} then {b}");
    };
    grew("ftc_cycles", "ftc_cycles_total");
    grew("ftc_on_time_cycles", "ftc_on_time_cycles_total");
    grew(h, &format!("{h}_count"));

    // An operator's switch: counted by law and transfer, and the active law follows.
    let o =
        Command::new(ftc_tests::bin("ftcctl")).args(["switch", "s-tsmc1", "--rig", rig]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let third = scrape(&url);
    let sw = [("law", "s-tsmc1"), ("transfer", "bumpless")];
    assert_eq!(value(&third, "ftc_switches", "ftc_switches_total", &sw), Some(1.0));
    assert_eq!(value(&third, "ftc_active_law", "ftc_active_law", &[("law", "s-tsmc1")]), Some(1.0));

    // The bridge killed: down, and nothing of it served as if it were fresh.
    services.bridge.kill9();
    let down = scrape(&url);
    assert_eq!(value(&down, "ftc_up", "ftc_up", &lab), Some(0.0), "{down}");
    assert!(down["families"].get("ftc_cycles").is_none(), "{down}");

    let _ = Command::new("kill").args(["-TERM", &metrics.id().to_string()]).status();
    assert!(metrics.wait().unwrap().success(), "ftcctl metrics exits 0 on SIGTERM");
}
