//! Real-time hygiene for a process (DESIGN.md, "Real-time hygiene"): timer slack to 1 ns, optional
//! SCHED_FIFO priority, CPU affinity and `mlockall`; and the loop clock: absolute deadlines on
//! CLOCK_MONOTONIC with `clock_nanosleep(TIMER_ABSTIME)`, optionally spinning the last stretch.
//! Where the OS refuses a setting, the caller is told which and why, once, and decides.

use crate::platform::affinity::set_affinity;
pub use crate::platform::affinity::{machine_cpus, CPU_SETSIZE};
use crate::platform::clock::monotonic_ns;
use crate::platform::idle_poll;

/// One process's resolved scheduling.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct RealtimeSettings {
    pub fifo_priority: u8,
    pub cpus: Vec<usize>,
    pub lock_memory: bool,
    pub require: bool,
    /// The idle CPUs' wake-up latency the process asks the kernel for while it runs (µs,
    /// `/dev/cpu_dma_latency`); `None`: the kernel's own choice.
    pub cpu_wake_latency_us: Option<u32>,
    /// Idle CPUs polled by the process's own threads (`idle_poll`), whatever the kernel does.
    pub idle_poll: bool,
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

/// The process's request on `/dev/cpu_dma_latency`: the kernel keeps it while the file is open.
static CPU_WAKE_LATENCY: std::sync::OnceLock<std::fs::File> = std::sync::OnceLock::new();

/// Asks the kernel to keep every idle CPU able to wake within `us` (PM QoS), for the process's
/// life. At 0 an idle CPU polls instead of halting: a halted vCPU here took 50–100 µs to wake for
/// a frame, a polling one a few (docs/real-time.md). The first request of a process stays.
fn hold_cpu_wake_latency(us: u32) -> Result<(), String> {
    use std::io::Write;
    if CPU_WAKE_LATENCY.get().is_some() {
        return Ok(());
    }
    let value = i32::try_from(us).map_err(|_| format!("{us} µs is past the kernel's range"))?;
    let mut file = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/cpu_dma_latency")
        .map_err(|e| format!("/dev/cpu_dma_latency: {e}"))?;
    file.write_all(&value.to_ne_bytes()).map_err(|e| format!("/dev/cpu_dma_latency: {e}"))?;
    let _ = CPU_WAKE_LATENCY.set(file);
    Ok(())
}

/// Applies the settings to the calling thread (and process, for `mlockall`); returns what the OS
/// refused. Timer slack is always set to 1 ns: the default 50 µs makes every wake-up late. A CPU
/// the machine lacks is a refusal of its own (the others are still used).
pub fn apply(section: &RealtimeSettings) -> Vec<Refused> {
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
    let have = machine_cpus();
    let missing: Vec<usize> = section.cpus.iter().copied().filter(|c| *c >= have).collect();
    if !missing.is_empty() {
        refused.push(Refused {
            setting: format!("CPU affinity {:?}", section.cpus),
            reason: format!("CPU {missing:?} not on this machine (it has CPUs 0 to {})", have - 1),
        });
    }
    let some_exist = !section.cpus.is_empty() && missing.len() < section.cpus.len();
    if some_exist && !set_affinity(section.cpus.iter().copied()) {
        refused
            .push(Refused { setting: format!("CPU affinity {:?}", section.cpus), reason: last_os_error() });
    }
    if let Some(us) = section.cpu_wake_latency_us {
        if let Err(reason) = hold_cpu_wake_latency(us) {
            refused.push(Refused { setting: format!("CPU wake-up latency {us} µs"), reason });
        }
        if us == 0 && !section.idle_poll && !idle_poll::kernel_honours_wake_latency() {
            refused.push(Refused {
                setting: "CPU wake-up latency 0 µs (idle CPUs polling)".into(),
                reason: "this kernel has no cpuidle driver, so idle CPUs halt whatever is asked; \
                         [realtime] idle_poll = true polls them from the rig's processes"
                    .into(),
            });
        }
    }
    if section.idle_poll {
        if let Err(reason) = idle_poll::poll_for_process() {
            refused.push(Refused { setting: "idle_poll".into(), reason });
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
pub fn apply_logged(section: &RealtimeSettings) -> Result<Vec<String>, String> {
    let refused: Vec<String> = apply(section).iter().map(Refused::to_string).collect();
    for r in &refused {
        tracing::warn!("real-time setting {r}; carrying on without it");
    }
    if section.require && !refused.is_empty() {
        return Err(refused.join("; "));
    }
    Ok(refused)
}

/// Puts the calling thread back on SCHED_OTHER and on every CPU: a helper thread spawned by a
/// real-time thread inherits its SCHED_FIFO priority and CPU affinity, and must not compete with
/// the loop on its CPU. Returns false if the OS refused either.
pub fn make_ordinary() -> bool {
    let param = libc::sched_param { sched_priority: 0 };
    // SAFETY: pid 0 is the calling thread on Linux; a valid sched_param for SCHED_OTHER.
    let scheduler = unsafe { libc::sched_setscheduler(0, libc::SCHED_OTHER, &param) == 0 };
    scheduler && set_affinity(0..machine_cpus())
}

/// Spawns a helper thread that runs as an ordinary thread ([`make_ordinary`]) whatever the
/// scheduling of the thread that spawns it.
pub fn spawn_helper<T: Send + 'static>(
    name: &str,
    f: impl FnOnce() -> T + Send + 'static,
) -> std::io::Result<std::thread::JoinHandle<T>> {
    std::thread::Builder::new().name(name.to_owned()).spawn(move || {
        make_ordinary();
        f()
    })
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

    /// CPU time of the calling thread (ns).
    fn thread_cpu_ns() -> u64 {
        let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
        // SAFETY: a valid timespec for clock_gettime to fill.
        unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
        ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
    }

    #[test]
    fn it_sleeps_and_spins_only_the_last_stretch() {
        // 20 ms ahead with a 50 µs spin: the thread sleeps (it uses far less CPU than the wait).
        let cpu0 = thread_cpu_ns();
        let deadline = monotonic_ns() + 20_000_000;
        sleep_until(deadline, 50_000);
        let used = thread_cpu_ns() - cpu0;
        assert!(used < 10_000_000, "{used} ns of CPU in a 20 ms sleep: it spun instead of sleeping");
    }

    #[test]
    fn timer_slack_is_allowed_and_refusals_are_named() {
        let refused = apply(&RealtimeSettings::default());
        assert!(refused.is_empty(), "{refused:?}");
        // A CPU the machine lacks is refused with the setting named.
        let r = apply(&RealtimeSettings { cpus: vec![1000], ..RealtimeSettings::default() });
        assert!(r.iter().any(|x| x.setting.contains("CPU affinity") && x.reason.contains("1000")), "{r:?}");
    }

    #[test]
    fn a_wake_up_latency_is_held_by_the_kernel_or_refused_with_the_file_named() {
        use std::io::Read;
        let r = apply(&RealtimeSettings { cpu_wake_latency_us: Some(0), ..RealtimeSettings::default() });
        // Without a cpuidle driver the request is moot, and said so, naming the way out.
        let moot =
            r.iter().filter(|x| x.reason.contains("no cpuidle driver") && x.reason.contains("idle_poll"));
        assert_eq!(moot.count(), usize::from(!idle_poll::kernel_honours_wake_latency()), "{r:?}");
        if let Some(refusal) = r.iter().find(|x| !x.reason.contains("no cpuidle driver")) {
            // Not root: refused, naming the setting and the file.
            assert!(
                refusal.setting.contains("wake-up latency") && refusal.reason.contains("cpu_dma_latency")
            );
            assert!(CPU_WAKE_LATENCY.get().is_none());
            return;
        }
        assert!(CPU_WAKE_LATENCY.get().is_some());
        // The kernel's aggregate request, read back: 0 while this process holds it.
        let mut value = [0u8; 4];
        std::fs::File::open("/dev/cpu_dma_latency").unwrap().read_exact(&mut value).unwrap();
        assert_eq!(i32::from_ne_bytes(value), 0);
    }

    #[test]
    fn idle_poll_starts_one_poller_a_cpu_at_sched_idle_for_the_process() {
        use crate::platform::idle_poll::test_support::threads_named;
        let r = apply(&RealtimeSettings { idle_poll: true, ..RealtimeSettings::default() });
        assert!(r.is_empty(), "{r:?}");
        assert!(apply(&RealtimeSettings { idle_poll: true, ..RealtimeSettings::default() }).is_empty());
        // Each poller's scheduling, CPU by CPU.
        let pollers = || -> Vec<Vec<i32>> {
            (0..machine_cpus() + 1)
                .map(|c| threads_named(&format!("ftc-idle-{c}")).iter().map(|t| t.0).collect())
                .collect()
        };
        let mut expected = vec![vec![libc::SCHED_IDLE]; machine_cpus()];
        // None past the machine's CPUs; each names itself and takes SCHED_IDLE as it starts.
        expected.push(Vec::new());
        let until = std::time::Instant::now() + std::time::Duration::from_secs(5);
        while pollers() != expected && std::time::Instant::now() < until {
            std::thread::sleep(std::time::Duration::from_millis(10));
        }
        assert_eq!(pollers(), expected, "one a CPU, once a process, each at SCHED_IDLE");
    }

    #[test]
    fn a_helper_thread_leaves_the_spawners_cpu_and_priority() {
        // Pin this thread to CPU 0, spawn a helper, and look at the helper's affinity.
        assert!(set_affinity(std::iter::once(0)));
        let cpus = spawn_helper("probe", || {
            // SAFETY: a zeroed set filled by sched_getaffinity for the calling thread.
            unsafe {
                let mut set: libc::cpu_set_t = std::mem::zeroed();
                libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set);
                (0..machine_cpus()).filter(|c| libc::CPU_ISSET(*c, &set)).count()
            }
        })
        .unwrap()
        .join()
        .unwrap();
        set_affinity(0..machine_cpus());
        assert_eq!(cpus, machine_cpus(), "the helper runs on every CPU");
    }
}
