//! The client verbs: requests to a running rig, each routed to the process that owns it —
//! `status | report | resume | stop` to the bridge (`ftc/<rig>/bridge`), `list | switch` to the
//! controller (`ftc/<rig>/control`), `fault` to the plant (`ftc/<rig>/plant`); `status` merges the
//! bridge's answer with the controller's. Without `--rig` they talk to the one rig running on
//! this host. A refusal or a missing answer exits non-zero with the reason.

use crate::{runtime, Failure};
use clap::{Args, Subcommand};
use ftc_shared::config::control::LawName;
use ftc_shared::ipc::bridge::{self as bridge_channel, drive_state, request, BridgeResponse};
use ftc_shared::ipc::channel::choose_rig;
use ftc_shared::ipc::control::{self as control_channel, ControlRequest, ControlResponse};
use ftc_shared::ipc::plant::{self as plant_channel, PlantRequest};
use ftc_shared::monitor::deadline::StopCause;
use std::time::Duration;

#[derive(Args, Debug)]
pub struct ClientArgs {
    /// The rig (default: the one running on this host).
    #[arg(long)]
    pub rig: Option<String>,
    /// Print the answer as JSON.
    #[arg(long)]
    pub json: bool,
    /// How long to wait for the answer (ms).
    #[arg(long, default_value_t = 2000)]
    pub timeout_ms: u64,
}

impl ClientArgs {
    fn timeout(&self) -> Duration {
        Duration::from_millis(self.timeout_ms)
    }
}

#[derive(Args, Debug)]
pub struct SwitchArgs {
    /// The law to switch to: baseline, s-tsmc1 or s-tsmc2.
    pub law: String,
    /// No blend: the new law's torque from its first cycle.
    #[arg(long)]
    pub hard: bool,
    /// Blend over N cycles (default: the config's [controller] blend_cycles).
    #[arg(long, value_name = "N")]
    pub blend: Option<u32>,
    #[command(flatten)]
    pub client: ClientArgs,
}

#[derive(Args, Debug)]
pub struct SuperviseArgs {
    /// `auto`: the supervisor chooses the law; `manual`: the law stays as it is (an operator's
    /// `ftcctl switch` also pins it).
    #[arg(value_enum)]
    pub how: SuperviseHow,
    #[command(flatten)]
    pub client: ClientArgs,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum SuperviseHow {
    Auto,
    Manual,
}

#[derive(Subcommand, Debug)]
pub enum FaultCommand {
    /// Add an actuator fault on a joint, from now on: the joint receives (1 − ρ)τ + f.
    Inject {
        /// Joint, 1-based.
        #[arg(long)]
        joint: u32,
        /// Loss of effectiveness ρ(t): a number, or signal terms as in [[plant.fault]],
        /// e.g. '{kind = "sin", amplitude = 0.4, omega = "pi"}'.
        #[arg(long, allow_hyphen_values = true)]
        rho: Option<String>,
        /// Additive fault f(t) in N·m: a number or signal terms, e.g. -40.
        #[arg(long = "f-nm", allow_hyphen_values = true)]
        f_nm: Option<String>,
        #[command(flatten)]
        client: ClientArgs,
    },
    /// Remove the faults on a joint (every joint without --joint), scheduled ones too.
    Clear {
        #[arg(long)]
        joint: Option<u32>,
        #[command(flatten)]
        client: ClientArgs,
    },
    /// The faults in force.
    List {
        #[command(flatten)]
        client: ClientArgs,
    },
}

pub fn state_name(s: u32) -> &'static str {
    match s {
        drive_state::RUNNING => "running",
        drive_state::HOLDING => "holding",
        drive_state::SAFE_STOP => "safe stop",
        drive_state::STARTING => "starting",
        _ => "unknown",
    }
}

fn control_state_name(s: u32) -> &'static str {
    use ftc_shared::ipc::control::state;
    match s {
        state::IDLE => "idle",
        state::RUNNING => "running",
        state::BLENDING => "blending",
        state::STANDBY => "standby",
        _ => "unknown",
    }
}

pub fn law_name(id: u32) -> &'static str {
    u8::try_from(id).ok().and_then(LawName::from_id).map_or("unknown", LawName::as_str)
}

fn bridge_json(r: &BridgeResponse) -> serde_json::Value {
    serde_json::json!({
        "ok": r.code == bridge_channel::code::OK,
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
            "recent_latency_us": {
                "window_s": bridge_channel::RECENT_S,
                "p50": r.recent_latency_p50_us, "p99": r.recent_latency_p99_us, "max": r.recent_latency_max_us,
            },
            "latency_histogram_us": {
                "le": bridge_channel::LATENCY_BOUNDS_US, "counts": r.latency_le,
                "count": r.latency_count, "sum": r.latency_sum_us,
            },
            "wake_jitter_us": { "p99": r.wake_jitter_p99_us },
            "floor_wake_jitter_p99_us": finite(r.floor_wake_jitter_p99_us),
            "floor_miss_ratio": finite(r.floor_miss_ratio),
            "clamped_cycles": r.clamped_cycles,
            "safe_stops_by_cause": stops_by_cause(r),
            "recent_safe_stops": recent_stops(r),
        },
    })
}

/// A figure that is not measured (NaN) is `null`.
fn finite(v: f64) -> serde_json::Value {
    if v.is_finite() {
        serde_json::json!(v)
    } else {
        serde_json::Value::Null
    }
}

/// `{code: count}` of the causes with stops.
pub fn stops_by_cause(r: &BridgeResponse) -> serde_json::Map<String, serde_json::Value> {
    StopCause::CODES
        .iter()
        .zip(r.stops_by_cause)
        .filter(|(_, n)| *n > 0)
        .map(|(code, n)| ((*code).to_owned(), serde_json::json!(n)))
        .collect()
}

/// The latest safe stops, newest first: `[{cycle, code}]`.
pub fn recent_stops(r: &BridgeResponse) -> Vec<serde_json::Value> {
    r.recent_stop_cycle
        .iter()
        .zip(r.recent_stop_cause)
        .filter_map(|(k, c)| {
            let code = StopCause::CODES.get(usize::try_from(c).ok()?.checked_sub(1)?)?;
            Some(serde_json::json!({ "cycle": k, "code": code }))
        })
        .collect()
}

fn control_json(r: &ControlResponse) -> serde_json::Value {
    let ok = matches!(r.code, control_channel::code::OK | control_channel::code::NO_CHANGE);
    serde_json::json!({
        "ok": ok,
        "code": r.code,
        "message": r.message(),
        "state": control_state_name(r.state),
        "active": law_name(r.active),
        "mode": if r.mode == 1 { "realtime" } else { "lockstep" },
        "cycle": r.cycle,
        "t_s": r.t_s,
        "phi_hat": r.phi_hat,
        "q": r.q,
        "q_des": r.q_des,
        "e": r.e,
        "gap_cycles": r.gap_cycles,
        "switches": LawName::ALL.iter().map(|l| {
            let n = |t| r.switches[control_channel::switch_index(l.id(), t)];
            (l.as_str().to_owned(), serde_json::json!({
                "bumpless": n(control_channel::transfer::BUMPLESS), "hard": n(control_channel::transfer::HARD),
            }))
        }).collect::<serde_json::Map<_, _>>(),
        "blend": r.blend,
        "from": law_name(r.from),
        "blend_cycles": r.blend_cycles,
        "latency_us": r.latency_ns as f64 / 1e3,
        "received_cycle": r.received_cycle,
        "supervisor": supervisor_json(r),
    })
}

/// The supervisor's state and automatic switches by reason; null when it does not run the rig.
pub fn supervisor_json(r: &ControlResponse) -> serde_json::Value {
    use controller_svc::control::supervisor::{Mode, Reason};
    let Some(state) = Mode::from_code(r.supervisor) else { return serde_json::Value::Null };
    let by_reason: serde_json::Map<_, _> = Reason::ALL
        .iter()
        .map(|w| (w.as_str().to_owned(), r.auto_switches[w.code() as usize - 1].into()))
        .collect();
    serde_json::json!({
        "state": state.name(),
        "text": state.to_string(),
        "switches": by_reason,
        "last_reason": Reason::from_code(r.last_reason).map(|w| w.as_str()),
    })
}

fn bridge_human(rig: &str, r: &BridgeResponse, detail: bool) -> String {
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
        s.push_str(&format!(
            "\n  the last {:.0} s: p50 {:.1} µs · p99 {:.1} µs · max {:.1} µs",
            bridge_channel::RECENT_S,
            r.recent_latency_p50_us,
            r.recent_latency_p99_us,
            r.recent_latency_max_us
        ));
        if r.floor_miss_ratio.is_finite() {
            s.push_str(&format!(
                "\n  the machine's floor: wake-up jitter p99 {:.1} µs · miss ratio {:.2e}",
                r.floor_wake_jitter_p99_us, r.floor_miss_ratio
            ));
        }
        let recent: Vec<String> = recent_stops(r)
            .iter()
            .map(|v| format!("{} at cycle {}", v["code"].as_str().unwrap_or("?"), v["cycle"]))
            .collect();
        if !recent.is_empty() {
            s.push_str(&format!("\n  latest safe stops: {}", recent.join(", ")));
        }
    }
    s
}

fn control_human(r: &ControlResponse) -> String {
    let phi: Vec<String> = r.phi_hat.iter().map(|p| format!("{p:.3}")).collect();
    format!(
        "  controller: {} {} at cycle {} (t = {:.3} s) · ESO φ̂ = [{}] rad/s²\n  {}",
        law_name(r.active),
        control_state_name(r.state),
        r.cycle,
        r.t_s,
        phi.join(", "),
        r.message()
    )
}

fn print_json(rig: &str, key: &str, v: serde_json::Value) {
    let out = serde_json::json!({ "rig": rig, key: v });
    println!("{}", serde_json::to_string_pretty(&out).unwrap_or_default());
}

/// One bridge verb: status (merged with the controller's), report, resume, stop.
pub fn bridge(kind: u32, args: &ClientArgs) -> Result<(), Failure> {
    let rig = choose_rig(args.rig.as_deref()).map_err(runtime)?;
    let r = bridge_channel::call(&rig, kind, args.timeout()).map_err(runtime)?;
    // The controller's view, for `status`; a rig whose controller is down still reports.
    let ctl = (kind == request::STATUS).then(|| {
        control_channel::call(&rig, ControlRequest::new(control_channel::request::STATUS), args.timeout())
    });
    if args.json {
        // The bridge's keys at the top, as `status --json` has always had them; the controller's
        // view under "controller".
        let mut v = bridge_json(&r);
        v["rig"] = serde_json::json!(rig);
        match &ctl {
            Some(Ok(c)) => v["controller"] = control_json(c),
            Some(Err(e)) => v["controller"] = serde_json::json!({ "ok": false, "message": e.to_string() }),
            None => {}
        }
        println!("{}", serde_json::to_string_pretty(&v).unwrap_or_default());
    } else {
        println!("{}", bridge_human(&rig, &r, kind == request::REPORT));
        match &ctl {
            Some(Ok(c)) => println!("{}", control_human(c)),
            Some(Err(e)) => println!("  controller: no answer ({e})"),
            None => {}
        }
    }
    match r.code {
        bridge_channel::code::OK => Ok(()),
        _ => Err(runtime(r.message())),
    }
}

fn control(
    args: &ClientArgs,
    req: ControlRequest,
    print: impl Fn(&str, &ControlResponse),
) -> Result<(), Failure> {
    let rig = choose_rig(args.rig.as_deref()).map_err(runtime)?;
    let r = control_channel::call(&rig, req, args.timeout()).map_err(runtime)?;
    if args.json {
        print_json(&rig, "controller", control_json(&r));
    } else {
        print(&rig, &r);
    }
    match r.code {
        control_channel::code::OK | control_channel::code::NO_CHANGE => Ok(()),
        _ => Err(runtime(r.message())),
    }
}

/// `ftcctl list`.
pub fn list(args: &ClientArgs) -> Result<(), Failure> {
    control(args, ControlRequest::new(control_channel::request::LIST), |rig, r| {
        println!("rig {rig}: the laws ({} active)\n{}", law_name(r.active), r.message());
    })
}

/// `ftcctl supervise auto|manual`.
pub fn supervise(args: &SuperviseArgs) -> Result<(), Failure> {
    let req = ControlRequest::supervise(args.how == SuperviseHow::Auto);
    control(&args.client, req, |rig, r| println!("rig {rig}: {}", r.message()))
}

/// `ftcctl reload`.
pub fn reload(args: &ClientArgs) -> Result<(), Failure> {
    control(args, ControlRequest::new(control_channel::request::RELOAD), |rig, r| {
        println!("rig {rig}: {}", r.message())
    })
}

/// `ftcctl switch LAW`.
pub fn switch(args: &SwitchArgs) -> Result<(), Failure> {
    // The name goes as typed: the controller refuses an unknown one and names the valid laws.
    let req = ControlRequest::switch(&args.law, args.hard, args.blend.unwrap_or(0));
    if args.law.len() > control_channel::LAW_BYTES {
        return Err(runtime(format!("unknown law `{}`; the laws are baseline, s-tsmc1, s-tsmc2", args.law)));
    }
    control(&args.client, req, |rig, r| println!("rig {rig}: {}", r.message()))
}

/// `ftcctl fault …`.
pub fn fault(cmd: &FaultCommand) -> Result<(), Failure> {
    let (req, args) = match cmd {
        FaultCommand::Inject { joint, rho, f_nm, client } => {
            if rho.is_none() && f_nm.is_none() {
                return Err(crate::usage("fault inject: give --rho, --f-nm or both"));
            }
            let text = plant_channel::fault_text(rho.as_deref(), f_nm.as_deref())
                .map_err(|e| crate::usage(format!("fault inject: {e}")))?;
            (PlantRequest::new(plant_channel::request::INJECT, *joint, &text), client)
        }
        FaultCommand::Clear { joint, client } => {
            (PlantRequest::new(plant_channel::request::CLEAR, joint.unwrap_or(0), ""), client)
        }
        FaultCommand::List { client } => (PlantRequest::new(plant_channel::request::LIST, 0, ""), client),
    };
    let rig = choose_rig(args.rig.as_deref()).map_err(runtime)?;
    let r = plant_channel::call(&rig, req, args.timeout()).map_err(runtime)?;
    let ok = r.code == plant_channel::code::OK;
    if args.json {
        let v = serde_json::json!({ "ok": ok, "code": r.code, "t_s": r.t_s, "faults": r.faults, "message": r.message() });
        print_json(&rig, "plant", v);
    } else {
        println!("rig {rig} (plant t = {:.3} s, {} faults in force): {}", r.t_s, r.faults, r.message());
    }
    if ok {
        Ok(())
    } else {
        Err(runtime(r.message()))
    }
}
