//! Idle CPUs that poll instead of halting (`[realtime] idle_poll`), for a kernel that cannot be
//! asked for it. The PM QoS request `cpu_wake_latency_us = 0` puts on `/dev/cpu_dma_latency` is
//! honoured by the cpuidle driver; with none (`/sys/devices/system/cpu/cpuidle/current_driver`
//! reads `none`, as on the VM booted 2026-12-23 that stops 48–51 ran on) it changes nothing, an
//! idle vCPU halts, and each frame pays a halted vCPU's wake-up (docs/real-time.md). So a thread
//! per CPU at SCHED_IDLE spins there: it runs only when nothing else wants the CPU, and whatever
//! wakes takes the CPU from it at once, on a vCPU that is running — the kernel's own poll state
//! (`idle=poll`) from user space. The price is that state's too: every CPU busy all the time
//! (power; on a VM the hypervisor sees it, and here it stalled the VM more).
//!
//! One poller a CPU a host: each takes a lock file of its CPU in `/dev/shm` (each host's own
//! tmpfs) first, and one that finds it taken looks again every 100 ms, so another process's
//! poller takes over when the holder's process ends.

use crate::platform::affinity::{machine_cpus, set_affinity};
use std::os::fd::AsRawFd;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, OnceLock};
use std::thread::JoinHandle;
use std::time::Duration;

/// How often a poller whose CPU another process polls looks whether it still does.
const LOOK_AGAIN: Duration = Duration::from_millis(100);
/// A poller's stack: it calls nothing deep, and `mlockall` locks every stack.
const STACK: usize = 64 * 1024;

/// Whether the kernel has a cpuidle driver, which honours `/dev/cpu_dma_latency` (0: idle CPUs
/// poll). Without one an idle CPU halts whatever is asked.
pub fn kernel_honours_wake_latency() -> bool {
    std::fs::read_to_string("/sys/devices/system/cpu/cpuidle/current_driver")
        .is_ok_and(|driver| !matches!(driver.trim(), "" | "none"))
}

/// Where this host's pollers take their CPUs' locks.
pub fn lock_dir() -> PathBuf {
    let shm = Path::new("/dev/shm");
    if shm.is_dir() {
        shm.to_owned()
    } else {
        std::env::temp_dir()
    }
}

/// Pollers on some CPUs; dropped, they stop.
#[derive(Debug)]
pub struct IdlePollers {
    cpus: Vec<usize>,
    stop: Arc<AtomicBool>,
    polling: Arc<AtomicUsize>,
    threads: Vec<JoinHandle<()>>,
}

impl IdlePollers {
    /// A poller for each of `cpus` (threads `<name>-<cpu>`), each taking `ftc-idle-poll-cpu<N>.lock`
    /// in `dir` before it spins. A CPU it cannot be pinned to (offline, outside the process's
    /// cpuset) gets none.
    pub fn start(dir: &Path, cpus: &[usize], name: &str) -> std::io::Result<Self> {
        // Built as it goes: a spawn that fails drops it, which stops the pollers spawned before.
        let mut pollers = IdlePollers {
            cpus: cpus.to_vec(),
            stop: Arc::new(AtomicBool::new(false)),
            polling: Arc::new(AtomicUsize::new(0)),
            threads: Vec::with_capacity(cpus.len()),
        };
        for &cpu in cpus {
            let lock = dir.join(format!("ftc-idle-poll-cpu{cpu}.lock"));
            let (stop, polling) = (Arc::clone(&pollers.stop), Arc::clone(&pollers.polling));
            let thread = std::thread::Builder::new()
                .name(format!("{name}-{cpu}"))
                .stack_size(STACK)
                .spawn(move || poll_cpu(cpu, &lock, &stop, &polling))?;
            pollers.threads.push(thread);
        }
        Ok(pollers)
    }

    pub fn cpus(&self) -> &[usize] {
        &self.cpus
    }

    /// How many of them spin now (the others wait for another process's poller of their CPU).
    pub fn polling(&self) -> usize {
        self.polling.load(Ordering::Relaxed)
    }

    /// The CPU time they spent (s): the idle time they took, not the process's work.
    pub fn cpu_s(&self) -> f64 {
        use std::os::unix::thread::JoinHandleExt;
        let mut sum = 0.0;
        for thread in &self.threads {
            let mut clock: libc::clockid_t = 0;
            let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
            // SAFETY: a thread's pthread_t stays valid until it is joined (in drop, which needs
            // `&mut self`), ended or not; the clock id and timespec are filled by the calls.
            let ok = unsafe {
                libc::pthread_getcpuclockid(thread.as_pthread_t(), &mut clock) == 0
                    && libc::clock_gettime(clock, &mut ts) == 0
            };
            if ok {
                sum += ts.tv_sec as f64 + ts.tv_nsec as f64 / 1e9;
            }
        }
        sum
    }
}

impl Drop for IdlePollers {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        for thread in self.threads.drain(..) {
            let _ = thread.join();
        }
    }
}

/// SCHED_IDLE for the calling thread: it runs only when its CPU has nothing else to run.
fn make_idle() -> bool {
    let param = libc::sched_param { sched_priority: 0 };
    // SAFETY: pid 0 is the calling thread on Linux; a valid sched_param for SCHED_IDLE.
    unsafe { libc::sched_setscheduler(0, libc::SCHED_IDLE, &param) == 0 }
}

/// One poller: SCHED_IDLE and pinned first (spawned by a real-time thread, it inherits SCHED_FIFO
/// and must never spin at it), then its CPU's lock, then it spins until `stop`.
fn poll_cpu(cpu: usize, lock: &Path, stop: &AtomicBool, polling: &AtomicUsize) {
    if !make_idle() || !set_affinity(std::iter::once(cpu)) {
        return;
    }
    // Another user's lock is opened to read (flock needs no more); a lock that can be neither
    // made nor opened (a read-only folder): the poller spins all the same.
    let file = std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(lock)
        .or_else(|_| std::fs::File::open(lock))
        .ok();
    if let Some(file) = &file {
        // SAFETY: flock on a file descriptor this thread's `file` keeps open.
        while unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } != 0 {
            if stop.load(Ordering::Relaxed) {
                return;
            }
            std::thread::sleep(LOOK_AGAIN);
        }
    }
    polling.fetch_add(1, Ordering::Relaxed);
    while !stop.load(Ordering::Relaxed) {
        std::hint::spin_loop();
    }
    polling.fetch_sub(1, Ordering::Relaxed);
}

static POLLERS: OnceLock<IdlePollers> = OnceLock::new();

/// The CPU time the process's pollers spent (s), which its CPU share leaves out (`cpu::used`).
pub fn process_pollers_cpu_s() -> f64 {
    POLLERS.get().map_or(0.0, IdlePollers::cpu_s)
}

/// The process's pollers, once, on every CPU of the machine (the request they stand in for is
/// machine-wide), said when they start; the CPUs they run on. They stay for the process's life,
/// as the request does.
pub fn poll_for_process() -> Result<&'static [usize], String> {
    if let Some(p) = POLLERS.get() {
        return Ok(p.cpus());
    }
    let cpus: Vec<usize> = (0..machine_cpus()).collect();
    let pollers =
        IdlePollers::start(&lock_dir(), &cpus, "ftc-idle").map_err(|e| format!("idle pollers: {e}"))?;
    if POLLERS.set(pollers).is_ok() {
        tracing::info!(
            "idle_poll: a thread at SCHED_IDLE polls each of CPUs {cpus:?} (one a CPU on this host), \
             taking only their idle time"
        );
    } // else another thread's came first, and this call's are dropped (stopped)
    Ok(POLLERS.get().map_or(&[], IdlePollers::cpus))
}

#[cfg(test)]
pub(crate) mod test_support {
    /// The calling process's threads named `name`: (policy, state, CPU time in ticks).
    pub(crate) fn threads_named(name: &str) -> Vec<(i32, char, u64)> {
        let mut found = Vec::new();
        for task in std::fs::read_dir("/proc/self/task").unwrap().flatten() {
            let dir = task.path();
            let comm = std::fs::read_to_string(dir.join("comm")).unwrap_or_default();
            if comm.trim() != name {
                continue;
            }
            let tid: i32 = task.file_name().to_string_lossy().parse().unwrap();
            // SAFETY: sched_getscheduler on a thread id of this process.
            let policy = unsafe { libc::sched_getscheduler(tid) };
            let stat = std::fs::read_to_string(dir.join("stat")).unwrap();
            let after = &stat[stat.rfind(')').unwrap() + 2..];
            let fields: Vec<&str> = after.split_whitespace().collect();
            let state = fields[0].chars().next().unwrap();
            let ticks = fields[11].parse::<u64>().unwrap() + fields[12].parse::<u64>().unwrap();
            found.push((policy, state, ticks));
        }
        found
    }
}

#[cfg(test)]
mod tests {
    use super::test_support::threads_named;
    use super::*;

    fn wait_for(what: &str, mut done: impl FnMut() -> bool) {
        let until = std::time::Instant::now() + Duration::from_secs(5);
        while !done() {
            assert!(std::time::Instant::now() < until, "{what}");
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    #[test]
    fn a_poller_spins_at_sched_idle_and_a_second_for_its_cpu_waits_until_the_first_ends() {
        let dir = std::env::temp_dir().join(format!("ftc-idle-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        // Spawned by a real-time thread (where the right is there), a poller is SCHED_IDLE all the same.
        let param = libc::sched_param { sched_priority: 10 };
        // SAFETY: the spawning thread asks SCHED_FIFO for itself; refused without the right.
        let fifo = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) == 0 };
        let first = IdlePollers::start(&dir, &[0], "idle-test").unwrap();
        if fifo {
            let other = libc::sched_param { sched_priority: 0 };
            // SAFETY: back to SCHED_OTHER for the test's thread.
            unsafe { libc::sched_setscheduler(0, libc::SCHED_OTHER, &other) };
        }
        wait_for("the first poller spins", || first.polling() == 1);
        let second = IdlePollers::start(&dir, &[0], "idle-test").unwrap();
        std::thread::sleep(LOOK_AGAIN * 3);
        assert_eq!(second.polling(), 0, "one poller a CPU: the lock is the first's");
        let threads = threads_named("idle-test-0");
        assert_eq!(threads.len(), 2, "{threads:?}");
        assert!(threads.iter().all(|t| t.0 == libc::SCHED_IDLE), "both at SCHED_IDLE: {threads:?}");
        let spinning = threads.iter().filter(|t| t.1 == 'R').count();
        assert_eq!(spinning, 1, "the waiting one sleeps: {threads:?}");
        drop(first);
        wait_for("the second takes over when the first ends", || second.polling() == 1);
        let before = threads_named("idle-test-0")[0].2;
        wait_for("it spends the CPU's idle time", || threads_named("idle-test-0")[0].2 > before);
        assert!(second.cpu_s() > 0.0, "its CPU time, which the process's share leaves out");
        drop(second);
        assert!(threads_named("idle-test-0").is_empty(), "dropped, they end");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
