//! The sd_notify protocol against a real datagram socket, as systemd would listen: readiness,
//! status, and a watchdog that is fed only while the loop beats.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use ftc_shared::platform::stop::StopFlag;
use ftc_shared::service::notify::{supervise, Heartbeat, Notifier};
use std::os::unix::net::UnixDatagram;
use std::sync::Arc;
use std::time::Duration;

fn socket(name: &str) -> (UnixDatagram, String) {
    let path = std::env::temp_dir().join(format!("ftc-notify-{name}-{}", std::process::id()));
    let _ = std::fs::remove_file(&path);
    let s = UnixDatagram::bind(&path).unwrap();
    s.set_read_timeout(Some(HANG)).unwrap();
    (s, path.to_str().unwrap().to_owned())
}

/// Guards against a hang only: no assertion is about time.
const HANG: Duration = Duration::from_secs(20);

/// The next `n` datagrams, in order (each waited for up to [`HANG`]).
fn next(s: &UnixDatagram, n: usize) -> Vec<String> {
    let mut buf = [0u8; 512];
    (0..n)
        .map(|i| {
            let len = s.recv(&mut buf).unwrap_or_else(|e| panic!("datagram {i} of {n} never came: {e}"));
            String::from_utf8_lossy(&buf[..len]).into_owned()
        })
        .collect()
}

#[test]
fn notifications_reach_a_path_socket_and_an_abstract_one() {
    let (s, path) = socket("path");
    Notifier::to(&path).unwrap().send("READY=1\nSTATUS=up").unwrap();
    assert_eq!(next(&s, 1), ["READY=1\nSTATUS=up"]);

    let name = format!("ftc-notify-abstract-{}", std::process::id());
    let addr = {
        use std::os::linux::net::SocketAddrExt;
        std::os::unix::net::SocketAddr::from_abstract_name(name.as_bytes()).unwrap()
    };
    let a = UnixDatagram::bind_addr(&addr).unwrap();
    a.set_read_timeout(Some(HANG)).unwrap();
    Notifier::to(&format!("@{name}")).unwrap().send("STOPPING=1").unwrap();
    assert_eq!(next(&a, 1), ["STOPPING=1"]);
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
    // While the loop beats, every look pings (with the cycle in the status).
    let alive = next(&s, 5);
    assert!(
        alive.iter().all(|m| m.starts_with("WATCHDOG=1") && m.contains("STATUS=test: cycle")),
        "{alive:?}"
    );
    // The loop hangs (the thread is alive, the loop is not): the first look after it may still see
    // the last beats; from the first "stalled" report on, no ping comes again.
    beating.store(false, std::sync::atomic::Ordering::Relaxed);
    looper.join().unwrap();
    let mut seen = 0;
    while !next(&s, 1)[0].contains("loop stalled") {
        seen += 1;
        assert!(seen < 100, "the supervisor never reported the stall");
    }
    let hung = next(&s, 5);
    assert!(hung.iter().all(|m| !m.contains("WATCHDOG=1")), "a dead loop is never pinged: {hung:?}");
    assert!(hung.iter().all(|m| m.contains("loop stalled")), "{hung:?}");
    stop.set();
    sup.join().unwrap();
    let _ = std::fs::remove_file(path);
}
