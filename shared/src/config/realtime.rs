//! `[realtime]` and `[realtime.<process>]`: each process's scheduling as the config gives it,
//! resolved per process into the settings `platform::realtime` applies.

use super::check::{Checker, ConfigError};
use crate::platform::realtime::{RealtimeSettings, CPU_SETSIZE};
use serde::{Deserialize, Serialize};

/// `[realtime]`: scheduling of each process's real-time thread. The top-level keys are the
/// defaults of all three processes; `[realtime.bridge]`, `[realtime.controller]` and
/// `[realtime.plant]` override them key by key for one process.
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
    /// The bridge spins this long before each tick instead of sleeping (µs), for lower jitter.
    #[serde(default)]
    pub spin_us: u32,
    /// How long a process polls for a frame that is due before it blocks on the frame's event
    /// (µs; 0: block at once). Each polling turn yields the CPU. Where the stretch starts is the
    /// process's: in lockstep every wait is for an answer due at once; in real time the
    /// controller wakes half a stretch before its encoder frame is due, the bridge polls for the
    /// torque from its encoder frame on (up to the deadline), the plant for the drive frame after
    /// the tick (`ipc::stream::Inlet::recv_timeout`, `recv_until`). Applies in both modes.
    #[serde(default)]
    pub poll_us: u32,
    /// The wake-up latency (µs) each process asks the kernel to keep idle CPUs to while it runs
    /// (`/dev/cpu_dma_latency`, as cyclictest does): 0 makes an idle CPU poll rather than halt,
    /// so a frame's wake-up does not pay a halted vCPU's exit. Machine-wide; absent: the kernel's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cpu_wake_latency_us: Option<u32>,
    /// A thread at SCHED_IDLE polls each CPU while the rig runs (one a CPU a host), for a kernel
    /// without a cpuidle driver, where `cpu_wake_latency_us = 0` changes nothing and idle CPUs
    /// halt. On this project's VM it halved the local loop's latency and took 5–10 µs off the
    /// remote one's, and the VM stalled more, 3–12 ms at a time (docs/real-time.md): off by default.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub idle_poll: bool,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bridge: Option<RealtimeOverride>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub controller: Option<RealtimeOverride>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub plant: Option<RealtimeOverride>,
}

/// `[realtime.<process>]`: what one process does differently from `[realtime]`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RealtimeOverride {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fifo_priority: Option<u8>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cpus: Option<Vec<usize>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lock_memory: Option<bool>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub require: Option<bool>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub poll_us: Option<u32>,
}

impl RealtimeSection {
    /// Priorities 0–99, CPUs the kernel can name, a spin and polls within one period at `rate_hz`.
    pub fn check(&self, c: &Checker<'_>, rate_hz: f64) -> Result<(), ConfigError> {
        let priority = |key: &str, p: u8| {
            if p > 99 {
                Err(c.invalid(key, p, "0 (SCHED_OTHER) or 1 to 99"))
            } else {
                Ok(())
            }
        };
        let cpus = |key: &str, cpus: &[usize]| match cpus.iter().find(|cpu| **cpu >= CPU_SETSIZE) {
            Some(cpu) => Err(c.invalid(
                key,
                format!("{cpus:?} (CPU {cpu})"),
                format!("CPU numbers 0 to {}", CPU_SETSIZE - 1),
            )),
            None => Ok(()),
        };
        let period_us = 1e6 / rate_hz;
        let within_period = |key: &str, us: u32| {
            if f64::from(us) > period_us {
                Err(c.invalid(key, us, format!("at most one period ({period_us} us at {rate_hz} Hz)")))
            } else {
                Ok(())
            }
        };
        priority("realtime.fifo_priority", self.fifo_priority)?;
        cpus("realtime.cpus", &self.cpus)?;
        within_period("realtime.poll_us", self.poll_us)?;
        for (section, o) in self.overrides() {
            let Some(o) = o else { continue };
            if let Some(p) = o.fifo_priority {
                priority(&format!("{section}.fifo_priority"), p)?;
            }
            if let Some(list) = &o.cpus {
                cpus(&format!("{section}.cpus"), list)?;
            }
            if let Some(us) = o.poll_us {
                within_period(&format!("{section}.poll_us"), us)?;
            }
        }
        within_period("realtime.spin_us", self.spin_us)
    }

    /// The section key of `role`'s override and the override itself.
    pub fn overrides(&self) -> [(&'static str, Option<&RealtimeOverride>); 3] {
        [
            ("realtime.bridge", self.bridge.as_ref()),
            ("realtime.controller", self.controller.as_ref()),
            ("realtime.plant", self.plant.as_ref()),
        ]
    }

    /// How long `role` polls for a due frame before it blocks (`poll_us`, its override first).
    pub fn poll(&self, role: crate::config::Role) -> std::time::Duration {
        let us = self.role_override(role).and_then(|o| o.poll_us).unwrap_or(self.poll_us);
        std::time::Duration::from_micros(u64::from(us))
    }

    fn role_override(&self, role: crate::config::Role) -> Option<&RealtimeOverride> {
        match role {
            crate::config::Role::Bridge => self.bridge.as_ref(),
            crate::config::Role::Controller => self.controller.as_ref(),
            crate::config::Role::Plant => self.plant.as_ref(),
        }
    }

    /// The settings of `role`: its override's keys, the shared ones elsewhere.
    pub fn for_role(&self, role: crate::config::Role) -> RealtimeSettings {
        let o = self.role_override(role).cloned().unwrap_or_default();
        RealtimeSettings {
            fifo_priority: o.fifo_priority.unwrap_or(self.fifo_priority),
            cpus: o.cpus.unwrap_or_else(|| self.cpus.clone()),
            lock_memory: o.lock_memory.unwrap_or(self.lock_memory),
            require: o.require.unwrap_or(self.require),
            cpu_wake_latency_us: self.cpu_wake_latency_us,
            idle_poll: self.idle_poll,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_process_section_overrides_the_shared_one_key_by_key() {
        use crate::config::Role;
        let s = RealtimeSection {
            fifo_priority: 70,
            cpus: vec![1],
            lock_memory: true,
            plant: Some(RealtimeOverride {
                fifo_priority: Some(60),
                cpus: Some(vec![0]),
                ..Default::default()
            }),
            ..RealtimeSection::default()
        };
        let plant = s.for_role(Role::Plant);
        assert_eq!((plant.fifo_priority, plant.cpus.as_slice(), plant.lock_memory), (60, &[0][..], true));
        let bridge = s.for_role(Role::Bridge);
        assert_eq!((bridge.fifo_priority, bridge.cpus.as_slice()), (70, &[1][..]));
    }

    #[test]
    fn a_process_polls_as_its_section_says_or_as_the_shared_key() {
        use crate::config::Role;
        use std::time::Duration;
        let s = RealtimeSection {
            poll_us: 200,
            bridge: Some(RealtimeOverride { poll_us: Some(1000), ..Default::default() }),
            plant: Some(RealtimeOverride { fifo_priority: Some(60), ..Default::default() }),
            ..RealtimeSection::default()
        };
        assert_eq!(s.poll(Role::Bridge), Duration::from_micros(1000));
        assert_eq!(s.poll(Role::Plant), Duration::from_micros(200));
        assert_eq!(s.poll(Role::Controller), Duration::from_micros(200));
        assert_eq!(RealtimeSection::default().poll(Role::Bridge), Duration::ZERO);
    }

    #[test]
    fn the_cpus_wake_up_latency_is_every_processs_and_the_paper_configs_ask_for_polling_idle() {
        use crate::config::Role;
        let s = RealtimeSection {
            cpu_wake_latency_us: Some(0),
            idle_poll: true,
            plant: Some(RealtimeOverride { fifo_priority: Some(60), ..Default::default() }),
            ..RealtimeSection::default()
        };
        for role in [Role::Bridge, Role::Controller, Role::Plant] {
            assert_eq!(s.for_role(role).cpu_wake_latency_us, Some(0));
            assert!(s.for_role(role).idle_poll, "machine-wide, every process's");
        }
        assert!(!RealtimeSection::default().for_role(Role::Bridge).idle_poll, "off unless asked");
        assert_eq!(RealtimeSection::default().for_role(Role::Plant).cpu_wake_latency_us, None);
        for name in ["paper-sim.toml", "paper-experiment.toml"] {
            let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../config").join(name);
            let text = std::fs::read_to_string(&path).unwrap();
            let table: toml::Table = toml::from_str(&text).unwrap();
            let section: RealtimeSection = table["realtime"].clone().try_into().unwrap();
            assert_eq!(section.cpu_wake_latency_us, Some(0), "{name}");
            assert!(!section.idle_poll, "{name}: the VM stalled more with it (docs/real-time.md)");
        }
    }
}
