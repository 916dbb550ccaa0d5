//! zenoh's own floor between the two hosts of `tests/bench/two_hosts.sh`, in Rust: a ping-pong of
//! one frame's size at the rig's rate with the gateway's settings (`zenoh_config` and
//! `publish::publisher` in the gateway: peer, no scouting, the low-latency transport without QoS
//! unless `batched`, express puts at the real-time priority). The pong answers from zenoh's
//! callback, as the gateways' imports do; the ping waits for each answer in the subscriber's
//! channel, blocking or spinning on it (polling). Prints one JSON line of round-trip percentiles
//! in µs, as `tests/bench/udp_floor.py` does, so the rig's link can be set beside zenoh's own.
//!
//!   pong:  zenoh-floor pong LISTEN_ENDPOINT TRANSPORT                           (host B)
//!   ping:  zenoh-floor ping CONNECT_ENDPOINT MODE TRANSPORT RATE_HZ COUNT BYTES   (host A)
//!   MODE: blocking | polling;  TRANSPORT: lowlatency | batched

use std::process::ExitCode;
use std::time::{Duration, Instant};
use zenoh::pubsub::Publisher;
use zenoh::qos::{CongestionControl, Priority};
use zenoh::{Session, Wait};

/// The rounds before the timed ones (the session's routes settle, caches warm).
const WARM_UP: usize = 50;
/// A blocking ping sleeps until this long before each send, as the Python floor does.
const WAKE_EARLY: Duration = Duration::from_micros(200);

fn session(endpoint: &str, listen: bool, transport: &str) -> Result<Session, String> {
    let mut c = zenoh::Config::default();
    let mut set = |k: &str, v: String| c.insert_json5(k, &v).map_err(|e| format!("{k}: {e}"));
    set("mode", "\"peer\"".into())?;
    set("scouting/multicast/enabled", "false".into())?;
    set("scouting/gossip/enabled", "false".into())?;
    match transport {
        "lowlatency" => {
            set("transport/unicast/lowlatency", "true".into())?;
            set("transport/unicast/qos/enabled", "false".into())?;
        }
        "batched" => {}
        other => return Err(format!("unknown transport {other:?} (lowlatency | batched)")),
    }
    let endpoints = format!("[\"{endpoint}\"]");
    if listen {
        set("listen/endpoints", endpoints)?;
    } else {
        set("connect/endpoints", endpoints)?;
        set("listen/endpoints", "[]".into())?;
    }
    zenoh::open(c).wait().map_err(|e| format!("zenoh session: {e}"))
}

fn publisher(s: &Session, key: &str) -> Result<Publisher<'static>, String> {
    s.declare_publisher(key.to_owned())
        .congestion_control(CongestionControl::Drop)
        .priority(Priority::RealTime)
        .express(true)
        .wait()
        .map_err(|e| format!("publisher {key}: {e}"))
}

/// Answers every ping from zenoh's callback until an empty one comes.
fn pong(endpoint: &str, transport: &str) -> Result<(), String> {
    let s = session(endpoint, true, transport)?;
    let answer = publisher(&s, "floor/pong")?;
    let (done, ended) = std::sync::mpsc::channel();
    let _sub = s
        .declare_subscriber("floor/ping")
        .callback(move |sample| {
            let bytes = sample.payload().to_bytes();
            if bytes.is_empty() {
                let _ = done.send(());
            } else if let Err(e) = answer.put(bytes.into_owned()).wait() {
                eprintln!("zenoh-floor pong: {e}");
            }
        })
        .wait()
        .map_err(|e| format!("subscriber: {e}"))?;
    ended.recv().map_err(|e| e.to_string())?;
    s.close().wait().map_err(|e| e.to_string())
}

fn ping(
    endpoint: &str,
    mode: &str,
    transport: &str,
    rate: f64,
    count: usize,
    size: usize,
) -> Result<(), String> {
    let polling = match mode {
        "blocking" => false,
        "polling" => true,
        other => return Err(format!("unknown mode {other:?} (blocking | polling)")),
    };
    let s = session(endpoint, false, transport)?;
    let out = publisher(&s, "floor/ping")?;
    let sub = s.declare_subscriber("floor/pong").wait().map_err(|e| format!("subscriber: {e}"))?;
    let payload = vec![0u8; size.max(1)];
    let until = Instant::now() + Duration::from_secs(10);
    loop {
        out.put(payload.clone()).wait().map_err(|e| e.to_string())?;
        std::thread::sleep(Duration::from_millis(50));
        if sub.try_recv().map_err(|e| e.to_string())?.is_some() {
            break;
        }
        if Instant::now() > until {
            return Err("no pong within 10 s".into());
        }
    }
    while sub.try_recv().map_err(|e| e.to_string())?.is_some() {}
    let period = Duration::from_secs_f64(1.0 / rate);
    let mut rtt_us = Vec::with_capacity(count);
    let mut due = Instant::now() + Duration::from_millis(200);
    for i in 0..count + WARM_UP {
        pace(due, polling);
        let t = Instant::now();
        out.put(payload.clone()).wait().map_err(|e| e.to_string())?;
        if polling {
            while sub.try_recv().map_err(|e| e.to_string())?.is_none() {}
        } else {
            sub.recv().map_err(|e| e.to_string())?;
        }
        if i >= WARM_UP {
            rtt_us.push(t.elapsed().as_secs_f64() * 1e6);
        }
        due += period;
    }
    out.put(Vec::<u8>::new()).wait().map_err(|e| e.to_string())?;
    std::thread::sleep(Duration::from_millis(100));
    rtt_us.sort_by(f64::total_cmp);
    let p = |q: f64| rtt_us[((rtt_us.len() as f64 * q) as usize).min(rtt_us.len() - 1)];
    println!(
        "{{\"mode\": \"{mode}\", \"transport\": \"{transport}\", \"implementation\": \"rust\", \
         \"p50_us\": {:.1}, \"p90_us\": {:.1}, \"p99_us\": {:.1}, \"n\": {}}}",
        p(0.5),
        p(0.9),
        p(0.99),
        rtt_us.len()
    );
    s.close().wait().map_err(|e| e.to_string())
}

/// Until `due`: a blocking ping sleeps to shortly before it, then both spin.
fn pace(due: Instant, polling: bool) {
    if !polling {
        if let Some(left) = due.checked_duration_since(Instant::now() + WAKE_EARLY) {
            std::thread::sleep(left);
        }
    }
    while Instant::now() < due {
        std::hint::spin_loop();
    }
}

fn main() -> ExitCode {
    let a: Vec<String> = std::env::args().skip(1).collect();
    let a: Vec<&str> = a.iter().map(String::as_str).collect();
    let result = match a.as_slice() {
        ["pong", endpoint, transport] => pong(endpoint, transport),
        ["ping", endpoint, mode, transport, rate, count, bytes] => {
            match (rate.parse(), count.parse(), bytes.parse()) {
                (Ok(rate), Ok(count), Ok(bytes)) if rate > 0.0 && count > 0 => {
                    ping(endpoint, mode, transport, rate, count, bytes)
                }
                _ => Err(format!(
                    "RATE_HZ > 0, COUNT > 0 and BYTES are numbers, not {rate:?} {count:?} {bytes:?}"
                )),
            }
        }
        _ => Err("usage: zenoh-floor pong LISTEN_ENDPOINT TRANSPORT\n       \
                  zenoh-floor ping CONNECT_ENDPOINT blocking|polling lowlatency|batched RATE_HZ COUNT BYTES"
            .into()),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(why) => {
            eprintln!("zenoh-floor: {why}");
            ExitCode::FAILURE
        }
    }
}
