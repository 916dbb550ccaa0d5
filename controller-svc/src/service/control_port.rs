//! `ftc/<rig>/control` served from its own thread, so a request never costs the cycle anything
//! but two wait-free ring-buffer operations (`rtrb`): iceoryx2 sets up a client's connection
//! inside `receive` — mapping its memory, 0.1–1.3 ms measured here — and that must not happen on
//! the cycle thread. The control thread owns the server and answers list and status from the
//! newest snapshot the cycle thread left; a switch goes to the cycle thread as a command, and its
//! answer comes back once the first cycle under the new law has run (or the switch is refused).

use crate::control::controller::{Controller, CycleOutput, LawSet};
use crate::control::hot_swap::{
    ScriptedSwitch, SwitchAccepted, SwitchMark, SwitchRefusal, SwitchRequest, Transfer,
};
use crate::control::supervisor::Mode as SupervisorMode;
use ftc_shared::config::control::{ControlParams, LawName, UnknownLawName};
use ftc_shared::config::{Mode, RigConfig};
use ftc_shared::ipc::channel::ChannelServer;
use ftc_shared::ipc::control::{
    self as control_channel, code, request, state, transfer, ControlRequest, ControlResponse,
};
use ftc_shared::ipc::stream::RigNode;
use ftc_shared::ipc::IpcError;
use ftc_shared::model::dynamics::VecN;
use ftc_shared::platform::clock::monotonic_ns;
use ftc_shared::platform::stop::StopFlag;
use ftc_shared::JOINTS;
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// A switch with no cycle to take effect in for this long is withdrawn.
const SWITCH_WAIT_NS: u64 = 500_000_000;
/// How often the control thread looks for requests.
const POLL: Duration = Duration::from_millis(1);
const RING: usize = 64;
/// Slots statuses leave free for switch outcomes.
const RESERVED: usize = 8;

/// Control thread → cycle thread.
#[derive(Debug)]
enum Command {
    Switch {
        id: u64,
        request: SwitchRequest,
    },
    /// Reloaded laws, built and checked on the control thread.
    Reload(Box<LawSet<JOINTS>>),
    /// `supervise auto` (true) or `manual`.
    Supervise(bool),
}

/// Why a scheduled switch never ran.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Withdrawn {
    SafeStop,
    NoCycle,
    RunEnded,
}

/// What became of a switch.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Outcome {
    Refused(SwitchRefusal),
    AlreadyActive(LawName),
    Applied { from: LawName, to: LawName, transfer: Transfer, blend_cycles: u32, latency_ns: u64 },
    Withdrawn(Withdrawn),
}

/// The controller's state, as the cycle thread last left it.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Snapshot {
    cycle: Option<u64>,
    t_s: f64,
    active: LawName,
    state: u32,
    blend: f64,
    blend_from: LawName,
    blend_cycles: u32,
    phi_hat: [f64; JOINTS],
    /// The supervisor's state code (0: none).
    supervisor: u32,
    seen: Seen,
}

/// Cycle thread → control thread.
#[derive(Debug)]
enum Event {
    Status(Snapshot),
    Switch {
        id: u64,
        cycle: u64,
        outcome: Outcome,
    },
    /// Reloaded laws took over at this cycle.
    Reloaded {
        cycle: u64,
    },
    /// The laws a reload replaced: dropped here, off the cycle thread.
    Retired(Box<LawSet<JOINTS>>),
    /// A law took over at this cycle (logged here, off the cycle thread).
    Switched {
        cycle: u64,
        mark: SwitchMark,
        to: LawName,
        latency_ns: Option<u64>,
    },
    /// A scripted switch was refused.
    ScriptRefused {
        cycle: u64,
        switch: ScriptedSwitch,
        reason: SwitchRefusal,
    },
}

/// The cycle thread's end: wait-free, allocation-free.
#[derive(Debug)]
pub struct CycleSide {
    commands: rtrb::Consumer<Command>,
    events: rtrb::Producer<Event>,
    /// The operator's switch scheduled in the controller: its id and when it was taken.
    scheduled: Option<(u64, u64)>,
    ended: bool,
    seen: Seen,
}

fn snapshot(controller: &Controller<JOINTS>, ended: bool, dt_s: f64, seen: &Seen) -> Snapshot {
    let blend = controller.blend();
    let state = match (controller.last_cycle(), controller.is_standing_by(), blend) {
        (None, _, _) => state::IDLE,
        _ if ended => state::IDLE,
        (_, true, _) => state::STANDBY,
        (_, _, Some(_)) => state::BLENDING,
        _ => state::RUNNING,
    };
    Snapshot {
        cycle: controller.last_cycle(),
        t_s: controller.last_cycle().map_or(0.0, |k| k as f64 * dt_s),
        active: controller.active(),
        state,
        blend: blend.map_or(1.0, |b| f64::from(b.done) / f64::from(b.cycles)),
        blend_from: blend.map_or(controller.active(), |b| b.from),
        blend_cycles: blend.map_or(0, |b| b.cycles),
        phi_hat: controller.disturbance_estimate().into(),
        supervisor: controller.supervisor().map_or(0, |s| s.mode().code()),
        seen: *seen,
    }
}

/// What the cycle side keeps of the cycles for the status: the latest cycle's joints, the gaps
/// so far.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Seen {
    q_des: [f64; JOINTS],
    q: [f64; JOINTS],
    e: [f64; JOINTS],
    tau_nm: [f64; JOINTS],
    tau_applied_nm: [f64; JOINTS],
    gap_cycles: u64,
}

impl CycleSide {
    fn send(&mut self, event: Event) {
        // A switch's outcome always has room: statuses leave the last slots free for it (one
        // switch is in flight at a time), so a control thread that falls behind loses statuses only.
        let room = match event {
            Event::Status(_) => self.events.slots() > RESERVED,
            _ => true,
        };
        if room {
            let _ = self.events.push(event);
        }
    }

    fn finish(&mut self, cycle: u64, outcome: Outcome) {
        if let Some((id, _)) = self.scheduled.take() {
            self.send(Event::Switch { id, cycle, outcome });
        }
    }

    /// Between cycles: takes the operator's commands to the controller.
    pub fn take_commands(&mut self, controller: &mut Controller<JOINTS>) {
        while let Ok(command) = self.commands.pop() {
            let (id, request) = match command {
                Command::Switch { id, request } => (id, request),
                Command::Reload(set) => {
                    if let Some(unused) = controller.stage_reload(set) {
                        self.send(Event::Retired(unused));
                    }
                    continue;
                }
                Command::Supervise(auto) => {
                    // The control end checked that a supervisor runs; nothing else can fail.
                    let _ = controller.supervise_auto(auto);
                    continue;
                }
            };
            let cycle = controller.last_cycle().unwrap_or(0);
            match controller.request_operator_switch(request) {
                Ok(SwitchAccepted::Scheduled) => self.scheduled = Some((id, monotonic_ns())),
                Ok(SwitchAccepted::AlreadyActive) => {
                    self.send(Event::Switch { id, cycle, outcome: Outcome::AlreadyActive(request.to) })
                }
                Err(reason) => self.send(Event::Switch { id, cycle, outcome: Outcome::Refused(reason) }),
            }
        }
    }

    /// The drive's read-back in this cycle's frame: the torque applied in the cycle before.
    pub fn read_back(&mut self, applied_nm: [f64; JOINTS]) {
        self.seen.tau_applied_nm = applied_nm;
    }

    /// After a cycle: what became of the scheduled switch, and the status.
    pub fn after_cycle(
        &mut self,
        controller: &mut Controller<JOINTS>,
        out: &CycleOutput<JOINTS>,
        latency_ns: Option<u64>,
        dt_s: f64,
    ) {
        self.ended = false;
        if out.reloaded {
            self.send(Event::Reloaded { cycle: out.k });
        }
        if let Some(old) = controller.take_retired() {
            self.send(Event::Retired(old));
        }
        if let Some(mark) = out.switch {
            self.send(Event::Switched { cycle: out.k, mark, to: out.law, latency_ns });
        }
        if self.scheduled.is_some() {
            match (out.switch, latency_ns) {
                (Some(m), Some(latency_ns)) => self.finish(
                    out.k,
                    Outcome::Applied {
                        from: m.from,
                        to: out.law,
                        transfer: m.transfer,
                        blend_cycles: m.blend_cycles,
                        latency_ns,
                    },
                ),
                _ if controller.pending().is_none() => {
                    self.finish(out.k, Outcome::Withdrawn(Withdrawn::SafeStop))
                }
                _ => {}
            }
        }
        let seen = &mut self.seen;
        (seen.q_des, seen.q, seen.e, seen.tau_nm) =
            (out.desired.q.into(), out.q.into(), out.e.into(), out.tau_nm.into());
        seen.gap_cycles += out.elapsed_cycles.saturating_sub(1);
        let s = snapshot(controller, false, dt_s, &self.seen);
        self.send(Event::Status(s));
    }

    /// A scripted switch was refused at `cycle` (logged by the control thread).
    pub fn script_refused(&mut self, cycle: u64, switch: ScriptedSwitch, reason: SwitchRefusal) {
        self.send(Event::ScriptRefused { cycle, switch, reason });
    }

    /// When no cycle came: a scheduled switch waits at most `SWITCH_WAIT_NS`.
    pub fn idle(&mut self, controller: &mut Controller<JOINTS>, ended: bool, dt_s: f64) {
        self.ended |= ended;
        if let Some((_, since)) = self.scheduled {
            if monotonic_ns().saturating_sub(since) > SWITCH_WAIT_NS || self.ended {
                controller.cancel_pending();
                let why = if self.ended { Withdrawn::RunEnded } else { Withdrawn::NoCycle };
                self.finish(controller.last_cycle().unwrap_or(0), Outcome::Withdrawn(why));
            }
        }
        let s = snapshot(controller, self.ended, dt_s, &self.seen);
        self.send(Event::Status(s));
    }
}

/// The two ends of the hand-over, not yet on their threads.
pub fn ring(cfg: &RigConfig, controller: &Controller<JOINTS>) -> (ControlEnd, CycleSide) {
    let (command_tx, command_rx) = rtrb::RingBuffer::new(RING);
    let (event_tx, event_rx) = rtrb::RingBuffer::new(RING);
    let end = ControlEnd {
        cfg: cfg.clone(),
        mode: cfg.file().rig.mode,
        params: controller.params().clone(),
        commands: command_tx,
        events: event_rx,
        status: snapshot(controller, false, cfg.period_s(), &Seen::default()),
        switches: [0; control_channel::SWITCH_KINDS],
        auto_switches: [0; control_channel::REASONS],
        last_reason: 0,
        next_id: 1,
        in_flight: BTreeMap::new(),
    };
    (
        end,
        CycleSide {
            commands: command_rx,
            events: event_tx,
            scheduled: None,
            ended: false,
            seen: Seen::default(),
        },
    )
}

/// Spawns the control thread serving `ftc/<rig>/control` until `stop` is set; the cycle thread
/// keeps the returned end.
pub fn spawn(
    cfg: &RigConfig,
    controller: &Controller<JOINTS>,
    stop: StopFlag,
    hangup: Arc<AtomicBool>,
) -> std::io::Result<(std::thread::JoinHandle<()>, CycleSide)> {
    let (mut end, side) = ring(cfg, controller);
    let rig = cfg.file().rig.name.clone();
    let (up_tx, up_rx) = std::sync::mpsc::channel();
    let handle = ftc_shared::platform::realtime::spawn_helper("control", move || {
        if let Err(e) = serve(&mut end, &rig, &stop, &hangup, up_tx) {
            tracing::error!(
                "the control channel failed: {e}; the cycle goes on, but switches are unavailable"
            );
        }
    })?;
    // The service is ready only once its channel serves (or failed, and said so).
    let _ = up_rx.recv_timeout(std::time::Duration::from_secs(5));
    Ok((handle, side))
}

/// The control thread's loop: requests in, answers out, every `POLL`.
fn serve(
    end: &mut ControlEnd,
    rig: &str,
    stop: &StopFlag,
    hangup: &AtomicBool,
    up: std::sync::mpsc::Sender<()>,
) -> Result<(), IpcError> {
    let node = RigNode::new(rig, "controller-control", end.mode)?;
    let server: ChannelServer<ControlRequest, ControlResponse> = control_channel::serve(node.node(), rig)?;
    let _ = up.send(());
    tracing::info!("serving ftc/{rig}/control (list, status, switch)");
    let mut waiting: BTreeMap<u64, control_channel::Pending> = BTreeMap::new();
    while !stop.is_set() {
        if hangup.swap(false, Ordering::Relaxed) {
            match end.reload() {
                Ok(m) => tracing::info!("SIGHUP: {m}"),
                Err(e) => tracing::error!("SIGHUP: {e}"),
            }
        }
        for (id, response) in end.outcomes() {
            if let Some(req) = waiting.remove(&id) {
                server.answer(req, response)?;
            }
        }
        while let Some(req) = server.receive()? {
            match end.submit(req.payload()) {
                Submitted::Answer(response) => server.answer(req, response)?,
                Submitted::InFlight(id) => {
                    waiting.insert(id, req);
                }
            }
        }
        std::thread::sleep(POLL);
    }
    for (_, req) in waiting {
        server.answer(req, end.response(code::REFUSED, "switch withdrawn: controller-svc is stopping"))?;
    }
    Ok(())
}

/// What became of a request handed to the control end. (Answers stay on the stack: the response
/// is copied into shared memory right away.)
#[derive(Debug)]
#[allow(clippy::large_enum_variant)]
pub enum Submitted {
    /// Answer it now.
    Answer(ControlResponse),
    /// A switch on its way to the cycle; its answer comes from [`ControlEnd::outcomes`].
    InFlight(u64),
}

/// The control thread's end: answers from the newest snapshot, switches to the cycle.
#[derive(Debug)]
pub struct ControlEnd {
    /// The running config: a reload reads its file again.
    cfg: RigConfig,
    mode: Mode,
    params: ControlParams<JOINTS>,
    commands: rtrb::Producer<Command>,
    events: rtrb::Consumer<Event>,
    status: Snapshot,
    next_id: u64,
    /// Switches on their way to the cycle, and the controller's cycle when each arrived.
    in_flight: BTreeMap<u64, u64>,
    /// Switches that took effect, at `control_channel::switch_index`.
    switches: [u64; control_channel::SWITCH_KINDS],
    /// The supervisor's automatic switches by reason, and the last one's reason code.
    auto_switches: [u64; control_channel::REASONS],
    last_reason: u32,
}

impl ControlEnd {
    /// Takes what the cycle thread reported; returns the answers of switches that are done.
    pub fn outcomes(&mut self) -> Vec<(u64, ControlResponse)> {
        let mut done = Vec::new();
        while let Ok(event) = self.events.pop() {
            match event {
                Event::Status(s) => self.status = s,
                Event::Reloaded { cycle } => tracing::info!(cycle, "reloaded law parameters in force"),
                Event::Retired(old) => drop(old),
                Event::Switched { cycle, mark, to, latency_ns } => {
                    let hard =
                        if mark.transfer == Transfer::Hard { transfer::HARD } else { transfer::BUMPLESS };
                    self.switches[control_channel::switch_index(to.id(), hard)] += 1;
                    if let Some(r) = mark.reason {
                        self.auto_switches[r.code() as usize - 1] += 1;
                        self.last_reason = r.code();
                    }
                    tracing::info!(
                    cycle,
                    from = %mark.from,
                    to = %to,
                    transfer = %mark.transfer,
                    blend_cycles = mark.blend_cycles,
                    latency_us = latency_ns.map(|l| l as f64 / 1e3),
                    supervisor = mark.reason.map(|r| r.as_str()),
                    "switched law"
                    )
                }
                Event::ScriptRefused { cycle, switch, reason } => {
                    tracing::warn!(cycle, "scripted switch {switch} refused: {reason}")
                }
                Event::Switch { id, cycle, outcome } => {
                    let Some(received) = self.in_flight.remove(&id) else { continue };
                    let mut r = self.answer_switch(outcome);
                    r.cycle = cycle;
                    r.received_cycle = received;
                    done.push((id, r));
                }
            }
        }
        done
    }

    /// Reads the config file again and hands its laws to the cycle (SIGHUP, `ftcctl reload`).
    /// An invalid file is refused and the running parameters stay.
    pub fn reload(&mut self) -> Result<String, String> {
        let path = self.cfg.path().to_owned();
        let refused = |e: &dyn std::fmt::Display| format!("reload refused, the running parameters stay: {e}");
        let running = self.cfg.rig().clone();
        // The rig itself (name, rate, mode) is the running one's; only the laws change.
        let cfg =
            RigConfig::load(&path).and_then(|c| c.edit(|f| f.rig = running)).map_err(|e| refused(&e))?;
        let mut set = LawSet::<JOINTS>::from_config(&cfg).map_err(|e| refused(&e))?;
        set.keep_unreloaded(&self.params);
        let params = set.params().clone();
        self.commands
            .push(Command::Reload(set))
            .map_err(|_| refused(&"the cycle thread is not taking commands"))?;
        self.params = params;
        self.cfg = cfg;
        Ok(format!("reloaded law parameters from {} (in force from the next cycle)", path.display()))
    }

    /// Handles one request.
    pub fn submit(&mut self, r: &ControlRequest) -> Submitted {
        match self.handle(r) {
            Some(response) => Submitted::Answer(response),
            None => {
                let id = self.next_id - 1;
                self.in_flight.insert(id, self.status.cycle.unwrap_or(0));
                Submitted::InFlight(id)
            }
        }
    }

    fn response(&self, code: u32, message: &str) -> ControlResponse {
        let s = &self.status;
        let mut r = ControlResponse::new(code, message);
        r.cycle = s.cycle.unwrap_or(0);
        r.t_s = s.t_s;
        r.phi_hat = s.phi_hat;
        let seen = &s.seen;
        (r.q_des, r.q, r.e, r.tau_nm, r.tau_applied_nm) =
            (seen.q_des, seen.q, seen.e, seen.tau_nm, seen.tau_applied_nm);
        r.gap_cycles = seen.gap_cycles;
        let eso = &self.params.eso;
        r.phi_upper = eso.fault_upper.map_or([f64::NAN; JOINTS], Into::into);
        r.phi_lower = eso.fault_lower.map_or([f64::NAN; JOINTS], Into::into);
        r.switches = self.switches;
        r.blend = s.blend;
        r.active = u32::from(s.active.id());
        r.from = u32::from(s.blend_from.id());
        r.blend_cycles = s.blend_cycles;
        r.state = s.state;
        r.mode = u32::from(self.mode == Mode::Realtime);
        r.supervisor = s.supervisor;
        r.auto_switches = self.auto_switches;
        r.last_reason = self.last_reason;
        r
    }

    fn answer_switch(&mut self, outcome: Outcome) -> ControlResponse {
        match outcome {
            Outcome::Applied { from, to, transfer, blend_cycles, latency_ns } => {
                self.status.active = to;
                let mut r = self.response(code::OK, "");
                r.active = u32::from(to.id());
                r.from = u32::from(from.id());
                r.blend_cycles = blend_cycles;
                r.latency_ns = latency_ns;
                let blend =
                    if blend_cycles > 0 { format!(", blend {blend_cycles} cycles") } else { String::new() };
                let pinned = if self.params.supervisor.is_some() {
                    "; the supervisor is now manual (`ftcctl supervise auto` hands the law back)"
                } else {
                    ""
                };
                r.set_message(&format!(
                    "switched {from} → {to} ({transfer}{blend}), {:.0} µs after the request{pinned}",
                    latency_ns as f64 / 1e3
                ));
                r
            }
            Outcome::AlreadyActive(law) => {
                self.response(code::NO_CHANGE, &format!("{law} is already active: nothing changed"))
            }
            Outcome::Refused(reason) => self.response(code::REFUSED, &format!("switch refused: {reason}")),
            Outcome::Withdrawn(why) => {
                let why = match why {
                    Withdrawn::SafeStop => "the drive went to safe stop before the switch took effect",
                    Withdrawn::NoCycle => "no cycle ran within 500 ms (is hw-bridge running?)",
                    Withdrawn::RunEnded => "the run has ended",
                };
                self.response(code::REFUSED, &format!("switch withdrawn: {why}"))
            }
        }
    }

    /// The answer, or `None` when a switch went to the cycle thread and waits for its outcome.
    fn handle(&mut self, r: &ControlRequest) -> Option<ControlResponse> {
        match r.kind {
            request::LIST => Some(self.response(code::OK, &law_list(&self.params, self.status.active))),
            request::RELOAD => Some(match self.reload() {
                Ok(m) => {
                    tracing::info!("reload asked on the control channel: {m}");
                    self.response(code::OK, &m)
                }
                Err(e) => {
                    tracing::error!("reload asked on the control channel: {e}");
                    self.response(code::REFUSED, &e)
                }
            }),
            request::STATUS => {
                let what = match self.status.state {
                    state::IDLE => "idle: no cycle is running",
                    state::STANDBY => "standing by: the drive is in safe stop",
                    state::BLENDING => "blending after a switch",
                    _ => "running",
                };
                let sup = SupervisorMode::from_code(self.status.supervisor)
                    .map_or_else(String::new, |m| format!(" · supervisor {m}"));
                Some(self.response(code::OK, &format!("{} {what}{sup}", self.status.active)))
            }
            request::SUPERVISE => Some(self.supervise(r)),
            request::SWITCH => {
                let sw = match switch_request(r) {
                    Ok(sw) => sw,
                    // A well-formed request naming no law is refused, naming the laws.
                    Err(e @ SwitchDecodeError::UnknownLaw(_)) => {
                        return Some(self.response(code::REFUSED, &e.to_string()))
                    }
                    Err(e) => return Some(self.response(code::MALFORMED, &e.to_string())),
                };
                if !self.in_flight.is_empty() {
                    let to = sw.to;
                    return Some(self.response(
                        code::REFUSED,
                        &format!("switch to {to} refused: another switch is on its way to the cycle"),
                    ));
                }
                let id = self.next_id;
                match self.commands.push(Command::Switch { id, request: sw }) {
                    Ok(()) => {
                        self.next_id += 1;
                        None
                    }
                    Err(_) => Some(self.response(code::REFUSED, "the cycle thread is not taking commands")),
                }
            }
            other => Some(self.response(
                code::UNKNOWN_REQUEST,
                &format!(
                    "unknown request kind {other}; known: 1 list, 2 status, 3 switch, 4 reload, 5 supervise"
                ),
            )),
        }
    }

    /// `supervise auto|manual`: to the cycle, answered at once (it cannot be refused there).
    fn supervise(&mut self, r: &ControlRequest) -> ControlResponse {
        let auto = match r.law() {
            Some("auto") => true,
            Some("manual") => false,
            other => {
                let m = format!("malformed supervise: `{}`; auto or manual", other.unwrap_or("<not text>"));
                return self.response(code::MALFORMED, &m);
            }
        };
        if self.params.supervisor.is_none() {
            let m = "refused: this controller runs a fixed law; start it with --controller supervisor";
            return self.response(code::REFUSED, m);
        }
        if self.commands.push(Command::Supervise(auto)).is_err() {
            return self.response(code::REFUSED, "the cycle thread is not taking commands");
        }
        self.response(
            code::OK,
            if auto {
                "the supervisor chooses the law from the next cycle"
            } else {
                "manual: the law stays as it is until `ftcctl supervise auto`"
            },
        )
    }
}

/// Why a switch request on the wire is not a switch.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SwitchDecodeError {
    #[error("malformed switch: the law's name is not UTF-8 text")]
    NameNotText,
    #[error("malformed switch: transfer {0}; 0 bumpless or 1 hard")]
    Transfer(u32),
    #[error(transparent)]
    UnknownLaw(#[from] UnknownLawName),
}

/// A switch request read off the wire.
fn switch_request(r: &ControlRequest) -> Result<SwitchRequest, SwitchDecodeError> {
    let name = r.law().ok_or(SwitchDecodeError::NameNotText)?;
    let transfer = match r.transfer {
        transfer::BUMPLESS => Transfer::Bumpless,
        transfer::HARD => Transfer::Hard,
        other => return Err(SwitchDecodeError::Transfer(other)),
    };
    let to = name.parse::<LawName>()?;
    Ok(SwitchRequest { to, transfer, blend_cycles: r.blend_cycles, requested_ns: Some(r.t_sent_ns) })
}

/// `[v, v, v]` as `v` when the joints agree.
fn per_joint(v: &VecN<JOINTS>) -> String {
    if v.iter().all(|x| *x == v[0]) {
        format!("{}", v[0])
    } else {
        format!("[{}]", v.iter().map(|x| x.to_string()).collect::<Vec<_>>().join(", "))
    }
}

/// The laws and their parameters, one line each (the `list` answer).
pub fn law_list(p: &ControlParams<JOINTS>, active: LawName) -> String {
    let b = &p.baseline;
    let s1 = &p.s_tsmc1;
    let s2 = &p.s_tsmc2;
    let mark = |l: LawName| if l == active { " (active)" } else { "" };
    format!(
        "baseline{}: c {} k1 {} u_s {} Λ {}\ns-tsmc1{}: ψ {} α {} β {} Λ {} u_s {} Γ {} k1 {}\ns-tsmc2{}: ψ {} Λ {} c {} u_s {} k1 {}\nall: guard {:?}, boundary layer {}, velocity {:?}, blend {} cycles",
        mark(LawName::Baseline), per_joint(&b.c), per_joint(&b.k1), b.u_s, per_joint(&b.lambda),
        mark(LawName::STsmc1), per_joint(&s1.psi), per_joint(&s1.alpha), per_joint(&s1.beta), per_joint(&s1.lambda), s1.u_s, per_joint(&s1.gamma), per_joint(&s1.k1),
        mark(LawName::STsmc2), per_joint(&s2.psi), per_joint(&s2.lambda), per_joint(&s2.c), s2.u_s, per_joint(&s2.k1),
        p.guard, p.boundary_layer, p.velocity, p.blend_cycles,
    )
}
