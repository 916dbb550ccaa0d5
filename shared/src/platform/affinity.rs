//! Which CPUs the machine has, and pinning the calling thread to some of them.

/// CPUs a `cpu_set_t` can name (glibc's `CPU_SETSIZE`); `CPU_SET` past it writes out of bounds.
pub const CPU_SETSIZE: usize = 1024;

/// CPUs this machine has (configured, online or not).
pub fn machine_cpus() -> usize {
    // SAFETY: sysconf with a valid name has no preconditions.
    let n = unsafe { libc::sysconf(libc::_SC_NPROCESSORS_CONF) };
    usize::try_from(n).unwrap_or(1).clamp(1, CPU_SETSIZE)
}

/// Pins the calling thread to `cpus` (each < [`CPU_SETSIZE`]; the config checks it).
pub fn set_affinity(cpus: impl Iterator<Item = usize>) -> bool {
    // SAFETY: a zeroed cpu_set_t is a valid empty set; CPU_SET writes inside it for cpu <
    // CPU_SETSIZE, which the filter guarantees.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        for cpu in cpus.filter(|c| *c < CPU_SETSIZE) {
            libc::CPU_SET(cpu, &mut set);
        }
        libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) == 0
    }
}
