//! Real-time hygiene for a process (DESIGN.md, "Real-time hygiene"): timer slack to 1 ns, optional
//! SCHED_FIFO priority, CPU affinity and `mlockall`; and the loop clock: absolute deadlines on
//! CLOCK_MONOTONIC with `clock_nanosleep(TIMER_ABSTIME)`, optionally spinning the last stretch.
//! Where the OS refuses a setting, the caller is told which and why, once, and decides.

use crate::clock::monotonic_ns;
use serde::{Deserialize, Serialize};

/// `[realtime]`: scheduling for the process that reads the config.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RealtimeSection {
    /// SCHED_FIFO priority 1–99; 0 keeps SCHED_OTHER.
    #[serde(default)]
    pub fifo_priority: u8,
    /// CPUs the real-time thread may run on (empty: any).
    #[serde(default)]
    pub cpus: Vec<usize>,
    /// Lock all memory (`mlockall`), so no page fault stalls the loop.
    #[serde(default)]
    pub lock_memory: bool,
    /// Refuse to run when any of the above is refused (default: warn and go on).
    #[serde(default)]
    pub require: bool,
    /// Spin this long before each wake-up instead of sleeping (µs), for lower jitter.
    #[serde(default)]
    pub spin_us: u32,
}

/// One setting the OS refused.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{setting} refused: {reason}")]
pub struct Refused {
    pub setting: String,
    pub reason: String,
}

fn last_os_error() -> String {
    std::io::Error::last_os_error().to_string()
}

/// Applies the section to the calling thread (and process, for `mlockall`); returns what the OS
/// refused. Timer slack is always set to 1 ns: the default 50 µs makes every wake-up late.
pub fn apply(section: &RealtimeSection) -> Vec<Refused> {
    let mut refused = Vec::new();
    // SAFETY: prctl(PR_SET_TIMERSLACK) takes a plain integer argument.
    if unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, 1 as libc::c_ulong) } != 0 {
        refused.push(Refused { setting: "timer slack 1 ns".into(), reason: last_os_error() });
    }
    if section.lock_memory {
        // SAFETY: mlockall with valid flags; it affects only this process.
        if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } != 0 {
            refused.push(Refused { setting: "mlockall".into(), reason: last_os_error() });
        }
    }
    if !section.cpus.is_empty() {
        // SAFETY: a zeroed cpu_set_t is a valid empty set; CPU_SET writes inside it.
        let ok = unsafe {
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            for &cpu in &section.cpus {
                libc::CPU_SET(cpu, &mut set);
            }
            libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) == 0
        };
        if !ok {
            refused.push(Refused {
                setting: format!("CPU affinity {:?}", section.cpus),
                reason: last_os_error(),
            });
        }
    }
    if section.fifo_priority > 0 {
        let param = libc::sched_param { sched_priority: i32::from(section.fifo_priority) };
        // SAFETY: sched_setscheduler on the calling thread (pid 0) with a valid param.
        if unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } != 0 {
            refused.push(Refused {
                setting: format!("SCHED_FIFO priority {}", section.fifo_priority),
                reason: last_os_error(),
            });
        }
    }
    refused
}

/// Applies the section and warns once for each refusal; with `require`, a refusal is an error
/// (the joined reasons). Returns the refusals, for the report.
pub fn apply_logged(section: &RealtimeSection) -> Result<Vec<String>, String> {
    let refused: Vec<String> = apply(section).iter().map(Refused::to_string).collect();
    for r in &refused {
        tracing::warn!("real-time setting {r}; carrying on without it");
    }
    if section.require && !refused.is_empty() {
        return Err(refused.join("; "));
    }
    Ok(refused)
}

/// Puts the calling thread back on SCHED_OTHER: a helper thread spawned by a real-time thread
/// inherits SCHED_FIFO, and must not compete with the loop. Returns false if the OS refused.
pub fn make_ordinary() -> bool {
    let param = libc::sched_param { sched_priority: 0 };
    // SAFETY: pid 0 is the calling thread on Linux; a valid sched_param for SCHED_OTHER.
    unsafe { libc::sched_setscheduler(0, libc::SCHED_OTHER, &param) == 0 }
}

/// Sleeps until `deadline_ns` on CLOCK_MONOTONIC (absolute, so errors never accumulate), the
/// last `spin_ns` spinning. Returns the wake-up time.
pub fn sleep_until(deadline_ns: u64, spin_ns: u64) -> u64 {
    let sleep_to = deadline_ns.saturating_sub(spin_ns);
    let ts = libc::timespec {
        tv_sec: (sleep_to / 1_000_000_000) as libc::time_t,
        tv_nsec: (sleep_to % 1_000_000_000) as libc::c_long,
    };
    loop {
        // SAFETY: a valid timespec; a null remainder is allowed with TIMER_ABSTIME.
        let rc = unsafe {
            libc::clock_nanosleep(libc::CLOCK_MONOTONIC, libc::TIMER_ABSTIME, &ts, std::ptr::null_mut())
        };
        if rc != libc::EINTR {
            break;
        }
    }
    let mut now = monotonic_ns();
    while now < deadline_ns {
        std::hint::spin_loop();
        now = monotonic_ns();
    }
    now
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn never_wakes_before_the_deadline() {
        for spin in [0, 50_000] {
            let deadline = monotonic_ns() + 2_000_000;
            let woke = sleep_until(deadline, spin);
            assert!(woke >= deadline);
        }
        // A deadline in the past returns at once.
        let past = monotonic_ns().saturating_sub(1_000_000);
        assert!(sleep_until(past, 0) >= past);
    }

    #[test]
    fn timer_slack_is_allowed_and_refusals_are_named() {
        let refused = apply(&RealtimeSection::default());
        assert!(refused.is_empty(), "{refused:?}");
        // An impossible CPU set is refused with the setting named.
        let r = apply(&RealtimeSection { cpus: vec![1000], ..RealtimeSection::default() });
        assert!(r.iter().any(|x| x.setting.contains("CPU affinity")), "{r:?}");
    }
}
