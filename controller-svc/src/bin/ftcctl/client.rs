//! `ftcctl status | report | resume | stop`: requests to the running rig's bridge
//! (`ftc/<rig>/bridge`). Without `--rig` they talk to the one rig running on this host.

use crate::{runtime, Failure};
use clap::Args;
use ftc_shared::bridge_channel::{call, choose_rig, code, drive_state, request, BridgeResponse};
use std::time::Duration;

#[derive(Args, Debug)]
pub struct ClientArgs {
    /// The rig (default: the one running on this host).
    #[arg(long)]
    pub rig: Option<String>,
    /// Print the answer as JSON.
    #[arg(long)]
    pub json: bool,
    /// How long to wait for the bridge (ms).
    #[arg(long, default_value_t = 2000)]
    pub timeout_ms: u64,
}

fn state_name(s: u32) -> &'static str {
    match s {
        drive_state::RUNNING => "running",
        drive_state::HOLDING => "holding",
        drive_state::SAFE_STOP => "safe stop",
        _ => "unknown",
    }
}

fn json(rig: &str, r: &BridgeResponse) -> String {
    let v = serde_json::json!({
        "rig": rig,
        "ok": r.code == code::OK,
        "code": r.code,
        "message": r.message(),
        "state": state_name(r.state),
        "cycle": r.cycle,
        "cycles_total": r.cycles_total,
        "rate_hz": r.rate_hz,
        "deadline": {
            "on_time": r.on_time, "late": r.late, "missed": r.missed, "miss_ratio": r.miss_ratio,
            "hold_cycles": r.hold_cycles, "safe_stops": r.safe_stops, "overruns": r.overruns,
            "latency_us": { "p50": r.latency_p50_us, "p99": r.latency_p99_us, "max": r.latency_max_us },
            "wake_jitter_us": { "p99": r.wake_jitter_p99_us },
        },
    });
    serde_json::to_string_pretty(&v).unwrap_or_default()
}

fn human(rig: &str, r: &BridgeResponse, detail: bool) -> String {
    let mut s = format!(
        "rig {rig}: {} · cycle {} of {} at {} Hz",
        state_name(r.state),
        r.cycle,
        r.cycles_total,
        r.rate_hz
    );
    if !r.message().is_empty() {
        s.push_str(&format!("\n  {}", r.message()));
    }
    s.push_str(&format!(
        "\n  on time {} · late {} · missed {} · miss ratio {:.2e} · held {} · safe stops {} · overruns {}",
        r.on_time, r.late, r.missed, r.miss_ratio, r.hold_cycles, r.safe_stops, r.overruns
    ));
    if detail {
        s.push_str(&format!(
            "\n  encoder → torque latency p50 {:.1} µs · p99 {:.1} µs · max {:.1} µs · wake-up jitter p99 {:.1} µs",
            r.latency_p50_us, r.latency_p99_us, r.latency_max_us, r.wake_jitter_p99_us
        ));
    }
    s
}

/// Runs one client verb.
pub fn run(kind: u32, args: &ClientArgs) -> Result<(), Failure> {
    let rig = choose_rig(args.rig.as_deref()).map_err(runtime)?;
    let r = call(&rig, kind, Duration::from_millis(args.timeout_ms)).map_err(runtime)?;
    if args.json {
        println!("{}", json(&rig, &r));
    } else {
        println!("{}", human(&rig, &r, kind == request::REPORT));
    }
    match r.code {
        code::OK => Ok(()),
        _ => Err(runtime(r.message())),
    }
}
