//! The sd_notify protocol against a real datagram socket, as systemd would listen: readiness,
//! status, and a watchdog that is fed only while the loop beats.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use ftc_shared::platform::stop::StopFlag;
use ftc_shared::service::notify::{supervise, Heartbeat, Notifier};
use std::os::unix::net::UnixDatagram;
use std::sync::Arc;
use std::time::{Duration, Instant};

fn socket(name: &str) -> (UnixDatagram, String) {
    let path = std::env::temp_dir().join(format!("ftc-notify-{name}-{}", std::process::id()));
    let _ = std::fs::remove_file(&path);
    let s = UnixDatagram::bind(&path).unwrap();
    s.set_read_timeout(Some(Duration::from_millis(50))).unwrap();
    (s, path.to_str().unwrap().to_owned())
}

/// Every datagram that arrives within `d`.
fn gather(s: &UnixDatagram, d: Duration) -> Vec<String> {
    let (start, mut got, mut buf) = (Instant::now(), Vec::new(), [0u8; 512]);
    while start.elapsed() < d {
        if let Ok(n) = s.recv(&mut buf) {
            got.push(String::from_utf8_lossy(&buf[..n]).into_owned());
        }
    }
    got
}

#[test]
fn notifications_reach_a_path_socket_and_an_abstract_one() {
    let (s, path) = socket("path");
    Notifier::to(&path).unwrap().send("READY=1\nSTATUS=up").unwrap();
    assert_eq!(gather(&s, Duration::from_millis(100)), ["READY=1\nSTATUS=up"]);

    let name = format!("ftc-notify-abstract-{}", std::process::id());
    let addr = {
        use std::os::linux::net::SocketAddrExt;
        std::os::unix::net::SocketAddr::from_abstract_name(name.as_bytes()).unwrap()
    };
    let a = UnixDatagram::bind_addr(&addr).unwrap();
    a.set_read_timeout(Some(Duration::from_millis(50))).unwrap();
    Notifier::to(&format!("@{name}")).unwrap().send("STOPPING=1").unwrap();
    assert_eq!(gather(&a, Duration::from_millis(100)), ["STOPPING=1"]);
    let _ = std::fs::remove_file(path);
}

#[test]
fn the_watchdog_is_fed_only_while_the_loop_beats() {
    let (s, path) = socket("watchdog");
    let heartbeat = Heartbeat::default();
    let stop = StopFlag::install().unwrap();
    let notifier = Arc::new(Notifier::to(&path).unwrap());
    let sup =
        supervise(notifier, heartbeat.clone(), "test", Duration::from_millis(40), stop.clone()).unwrap();
    // A live loop.
    let (beating, beat) = (Arc::new(std::sync::atomic::AtomicBool::new(true)), heartbeat.clone());
    let flag = Arc::clone(&beating);
    let looper = std::thread::spawn(move || {
        let mut k = 0;
        while flag.load(std::sync::atomic::Ordering::Relaxed) {
            beat.beat(k);
            k += 1;
            std::thread::sleep(Duration::from_millis(2));
        }
    });
    let alive = gather(&s, Duration::from_millis(300));
    assert!(alive.iter().filter(|m| m.starts_with("WATCHDOG=1")).count() >= 5, "{alive:?}");
    assert!(alive.iter().any(|m| m.contains("STATUS=test: cycle")), "{alive:?}");
    // The loop hangs (the thread is alive, the loop is not): no more pings, a status says so.
    beating.store(false, std::sync::atomic::Ordering::Relaxed);
    looper.join().unwrap();
    let _ = gather(&s, Duration::from_millis(60)); // the look that still saw the last beats
    let hung = gather(&s, Duration::from_millis(300));
    assert!(!hung.is_empty(), "the supervisor still reports");
    assert!(hung.iter().all(|m| !m.contains("WATCHDOG=1")), "a dead loop is never pinged: {hung:?}");
    assert!(hung.iter().all(|m| m.contains("loop stalled")), "{hung:?}");
    stop.set();
    sup.join().unwrap();
    let _ = std::fs::remove_file(path);
}
