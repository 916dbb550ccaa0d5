//! `ftcctl hold-wake-latency US`: the machine setting the rig's processes ask for with `[realtime]
//! cpu_wake_latency_us`, held by a process of its own until SIGINT / SIGTERM, so that a floor
//! measured beside the rig (tests/bench/two_hosts.sh's UDP and zenoh ping-pongs) runs under it.

use crate::{runtime, Failure};
use clap::Args;
use ftc_shared::platform::idle_poll;
use ftc_shared::platform::realtime::{self, RealtimeSettings};
use ftc_shared::platform::stop::StopFlag;
use std::time::Duration;

#[derive(Args, Debug)]
pub struct HoldArgs {
    /// The idle CPUs' wake-up latency to hold (µs, `/dev/cpu_dma_latency`; needs root). 0: idle
    /// CPUs poll, where the kernel has a cpuidle driver.
    pub us: u32,
    /// Poll the idle CPUs from this process too, as the rig's do with `[realtime] idle_poll`.
    #[arg(long)]
    pub idle_poll: bool,
}

/// Holds the setting until a signal. What the OS refuses is said and the rest held, as the rig's
/// processes do, so the floor runs under what the rig gets.
pub fn run(args: &HoldArgs) -> Result<(), Failure> {
    let stop = StopFlag::install().map_err(runtime)?;
    let settings = RealtimeSettings {
        cpu_wake_latency_us: Some(args.us),
        idle_poll: args.idle_poll,
        ..RealtimeSettings::default()
    };
    for refused in realtime::apply(&settings) {
        eprintln!("ftcctl: real-time setting {refused}; carrying on without it");
    }
    let how = if args.idle_poll {
        format!("idle pollers on CPUs {:?}", idle_poll::poll_for_process().map_err(runtime)?)
    } else if idle_poll::kernel_honours_wake_latency() {
        "the kernel's cpuidle driver keeps it".to_owned()
    } else {
        "no cpuidle driver: idle CPUs halt".to_owned()
    };
    println!("holding the idle CPUs' wake-up latency at {} µs ({how}) until SIGINT / SIGTERM", args.us);
    while !stop.is_set() {
        std::thread::sleep(Duration::from_millis(50));
    }
    Ok(())
}
