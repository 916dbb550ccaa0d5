//! The CPU time this process has used since it started (`getrusage`), for the reports' CPU share:
//! polling waits trade CPU for latency, and the report says how much (idle pollers left out).

use serde::{Deserialize, Serialize};
use std::sync::OnceLock;
use std::time::Instant;

static STARTED: OnceLock<Instant> = OnceLock::new();

/// Marks the process's start (the first call wins); `service::process::start` calls it.
pub fn mark_start() {
    let _ = STARTED.set(Instant::now());
}

/// CPU used by the whole process (all threads) over its wall time since [`mark_start`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct CpuUse {
    pub user_s: f64,
    pub system_s: f64,
    pub wall_s: f64,
    /// (user + system) / wall: 1.0 is one CPU busy all the time.
    pub share: f64,
}

impl CpuUse {
    /// What was used between `earlier` and `self` (two readings of [`used`]).
    pub fn since(self, earlier: CpuUse) -> CpuUse {
        let (user_s, system_s) = (self.user_s - earlier.user_s, self.system_s - earlier.system_s);
        let wall_s = self.wall_s - earlier.wall_s;
        let share = if wall_s > 0.0 { (user_s + system_s) / wall_s } else { 0.0 };
        CpuUse { user_s, system_s, wall_s, share }
    }
}

/// What the process used so far, less the idle time its idle pollers took (`idle_poll`).
pub fn used() -> CpuUse {
    // SAFETY: getrusage fills the zeroed struct it is given.
    let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
    let ok = unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut ru) } == 0;
    let secs = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 / 1e6;
    let (user_s, system_s) = if ok { (secs(ru.ru_utime), secs(ru.ru_stime)) } else { (0.0, 0.0) };
    let user_s = (user_s - crate::platform::idle_poll::process_pollers_cpu_s()).max(0.0);
    let wall_s = STARTED.get().map_or(0.0, |t| t.elapsed().as_secs_f64());
    let share = if wall_s > 0.0 { (user_s + system_s) / wall_s } else { 0.0 };
    CpuUse { user_s, system_s, wall_s, share }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_busy_process_shows_its_cpu_time() {
        mark_start();
        let t = Instant::now();
        let mut x = 0u64;
        while t.elapsed().as_millis() < 50 {
            x = std::hint::black_box(x.wrapping_add(1));
        }
        let u = used();
        assert!(u.user_s + u.system_s > 0.0 && u.wall_s > 0.0 && u.share > 0.0, "{u:?}");
    }

    #[test]
    fn an_interval_is_the_difference_of_two_readings() {
        let a = CpuUse { user_s: 1.0, system_s: 0.5, wall_s: 10.0, share: 0.15 };
        let b = CpuUse { user_s: 1.5, system_s: 1.0, wall_s: 12.0, share: 0.2 };
        let d = b.since(a);
        assert_eq!((d.user_s, d.system_s, d.wall_s), (0.5, 0.5, 2.0));
        assert!((d.share - 0.5).abs() < 1e-12, "{d:?}");
        assert_eq!(a.since(a).share, 0.0);
    }
}
