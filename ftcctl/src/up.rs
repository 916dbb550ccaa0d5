//! `ftcctl up`: the three processes through iceoryx2. Starts plant-sim, then controller-svc, each
//! ready before the next; opens the recorder; starts hw-bridge, the clock master. It supervises
//! them: a child that fails stops the run, the others are stopped, the failure is named with its
//! exit status and last stderr lines, and what was recorded is written as a partial run. At the
//! end it stops the services and writes the run folder from the telemetry — the same files as
//! `ftcctl sim`.

use crate::supervise::{describe, Supervised};
use crate::{default_out, law, load, runtime, summary_line, usage, with_law, Failure, RunArgs};
use clap::Args;
use controller_svc::control::hot_swap::ScriptedSwitch;
use controller_svc::recording::{self, Live, McapLog, RunInfo};
use controller_svc::run::report::Measured;
use controller_svc::run::run_folder::{self, LawFigures};
use controller_svc::service::telemetry::Recorder;
use ftc_shared::config::control::ControlChoice;
use ftc_shared::config::{Mode, RigConfig, Role};
use ftc_shared::platform::cpu::{self, CpuUse};
use ftc_shared::platform::stop::StopFlag;
use std::path::PathBuf;
use std::time::{Duration, Instant};

#[derive(Args, Debug)]
pub struct UpArgs {
    #[command(flatten)]
    pub run: RunArgs,
    /// `lockstep` (deterministic, as fast as the processes answer) or `realtime` (wall clock).
    #[arg(long, value_enum)]
    pub mode: Option<Mode>,
    /// Rig name (overrides [rig] name): services are ftc/<rig>/….
    #[arg(long)]
    pub rig: Option<String>,
    /// Copy the children's log lines to stderr.
    #[arg(long)]
    pub verbose: bool,
    /// Test rigs only: make the controller answer cycle CYCLE MS milliseconds late (repeatable).
    #[arg(long = "inject-delay", value_name = "CYCLE:MS")]
    pub inject_delay: Vec<String>,
    /// `on-failure` (real time): restart plant-sim or controller-svc when it dies, as systemd's
    /// `Restart=on-failure` would (at most `--max-restarts`); the bridge holds and safe-stops
    /// meanwhile. `no` (default): a dead child ends the run, as it always does in lockstep.
    #[arg(long, value_enum, default_value_t = Restart::No)]
    pub restart: Restart,
    /// The most restarts `--restart on-failure` makes in one run (systemd's `StartLimitBurst`);
    /// one more death ends the run.
    #[arg(long, value_name = "N", default_value_t = 5)]
    pub max_restarts: u32,
    /// Realtime: afterwards run the lockstep twin — the same config and law, each torque applied
    /// the measured median delay after its tick — into RUN/twin, and compare the two
    /// (compare.md, compare.json, report.json `twin`).
    #[arg(long)]
    pub twin: bool,
    /// The controller runs on another host: start plant-sim and hw-bridge here, wait for a
    /// controller to answer through the gateways (`ftcctl gateway --rig NAME --remote-controller`
    /// here, `ftcctl gateway --rig NAME --connect …` and controller-svc there), and record the
    /// run here as usual.
    #[arg(long)]
    pub remote_controller: bool,
    /// With `--remote-controller`: give up when no controller has answered after this many
    /// seconds (exit status 1, the plant stopped), for scripts that must not hang on a host that
    /// never comes; default: wait until one answers or a signal comes, saying so every 10 s.
    #[arg(long, value_name = "S", requires = "remote_controller")]
    pub wait_controller_s: Option<u32>,
}

/// What `up` does when a child dies.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Restart {
    /// A dead child ends the run.
    No,
    /// Restart plant-sim or controller-svc (at most `--max-restarts` times).
    OnFailure,
}

const READY_TIMEOUT: Duration = Duration::from_secs(20);
const DRAIN_TIMEOUT: Duration = Duration::from_secs(3);
const STOP_GRACE: Duration = Duration::from_secs(3);

/// A run being set up: its resolved config and where everything goes.
struct Rig<'a> {
    args: &'a UpArgs,
    cfg: RigConfig,
    law: ControlChoice,
    script: Vec<ScriptedSwitch>,
    out: PathBuf,
    /// The resolved config in the run folder, which the children read.
    child_cfg: String,
    deadline_path: PathBuf,
    realtime: bool,
}

/// How the supervised run ended.
struct Supervision {
    end: End,
    restarts: u32,
    wall_s: f64,
    /// ftcctl's own CPU over the run: supervisor, relays and the recorder.
    cpu: CpuUse,
}

/// Why the supervision stopped.
enum End {
    /// The bridge ran its cycles and the frames are in.
    Complete,
    /// A signal (Ctrl-C, SIGTERM).
    Interrupted,
    /// A child died and was not restarted.
    Failed(Failure),
}

pub fn run(args: &UpArgs) -> Result<(), Failure> {
    let rig = Rig::prepare(args)?;
    let stop =
        StopFlag::install().map_err(|e| runtime(format!("cannot install the signal handlers: {e}")))?;
    let mut children = vec![rig.start(Role::Plant)?];
    if args.remote_controller {
        rig.wait_for_remote_controller(&stop)?;
    } else {
        children.push(rig.start(Role::Controller)?);
    }
    let name = rig.cfg.file().rig.name.clone();
    let mcap = rig.mcap_log()?;
    let (_node, mut recorder) =
        Recorder::new(&name, rig.cfg.file().rig.mode, rig.cfg.cycles(), mcap).map_err(runtime)?;
    children.push(rig.start(Role::Bridge)?);
    let ended = rig.supervise(&mut children, &mut recorder, &stop);
    stop_all(&mut children);
    rig.finish(recorder, ended?)
}

impl<'a> Rig<'a> {
    /// The config with the command line's overrides, the law, the scripted switches, and the run
    /// folder with the resolved config written into it (all three children read the same values).
    fn prepare(args: &'a UpArgs) -> Result<Self, Failure> {
        let a = &args.run;
        let cfg = load(a, args.rig.as_deref(), args.mode)?;
        let law =
            law(&cfg, a.controller, "`up` runs one law; `ftcctl sim --controller all` compares the three")?;
        let realtime = cfg.file().rig.mode == Mode::Realtime;
        if args.twin && !realtime {
            return Err(usage("--twin compares a real-time run with its lockstep twin: add --mode realtime"));
        }
        if args.restart == Restart::OnFailure && !realtime {
            return Err(usage(
                "--restart on-failure needs --mode realtime: in lockstep the bridge waits for the dead child's \
                 answer to the cycle it died in, which a new process never saw, so a dead child ends a lockstep run",
            ));
        }
        let cfg = with_law(&cfg, law)?;
        let script = crate::switch_script(a, &cfg)?;
        let out = a.out.clone().unwrap_or_else(|| default_out(a, law.as_str()));
        let child_cfg = run_folder::write_config(&out, &cfg, law).map_err(runtime)?;
        let child_cfg = utf8(&child_cfg)?.to_owned();
        if !a.quiet {
            eprintln!(
                "ftcctl up: rig {}, {law}, {:?}, {} Hz for {} s → {}",
                cfg.file().rig.name,
                cfg.file().rig.mode,
                cfg.file().rig.rate_hz,
                cfg.file().rig.duration_s,
                out.display()
            );
        }
        let deadline_path = out.join("deadline.json");
        Ok(Rig { args, cfg, law, script, out, child_cfg, deadline_path, realtime })
    }

    /// `run.mcap`, unless `--no-mcap`.
    fn mcap_log(&self) -> Result<Option<McapLog>, Failure> {
        if self.args.run.no_mcap {
            return Ok(None);
        }
        let mode = if self.realtime { "realtime" } else { "lockstep" };
        let info = RunInfo::of(&self.cfg, self.law.as_str(), mode);
        // Written as the run goes, in lockstep too: a killed `up` leaves a readable run.mcap.part.
        // A lockstep rig keeps both CPUs busy: its chunks are compressed once the run is over.
        let live = if self.realtime { Live::Lz4 } else { Live::Plain };
        let mut log = McapLog::create_with(&self.out.join(recording::FILE), &info, live).map_err(runtime)?;
        log.attach_now(&recording::config_attachments(&self.out, &self.cfg)).map_err(runtime)?;
        Ok(Some(log))
    }

    /// Starts one child on the run folder's config and waits for its `ready` line.
    fn start(&self, role: Role) -> Result<Supervised, Failure> {
        let mut argv = vec!["--config".to_owned(), self.child_cfg.clone()];
        match role {
            Role::Bridge if self.realtime => {
                argv.extend(["--report".to_owned(), utf8(&self.deadline_path)?.to_owned()]);
            }
            Role::Bridge => {}
            Role::Plant => argv.extend(["--report-dir".to_owned(), utf8(&self.out)?.to_owned()]),
            Role::Controller => {
                argv.extend(["--report-dir".to_owned(), utf8(&self.out)?.to_owned()]);
                for d in &self.args.inject_delay {
                    argv.extend(["--inject-delay".to_owned(), d.clone()]);
                }
                for s in &self.script {
                    argv.extend(["--switch-at".to_owned(), s.to_string()]);
                }
            }
        }
        let name = role.process();
        let argv: Vec<&str> = argv.iter().map(String::as_str).collect();
        let mut child = Supervised::spawn(role, &argv, self.args.verbose)?;
        child.wait_ready(READY_TIMEOUT)?;
        if !self.args.run.quiet {
            eprintln!("ftcctl up: {name} ready (pid {})", child.pid());
        }
        Ok(child)
    }

    /// `--remote-controller`: waits until a controller answers on the rig's control channel
    /// (through the gateways), in this rig's mode, or `--wait-controller-s` has passed.
    fn wait_for_remote_controller(&self, stop: &StopFlag) -> Result<(), Failure> {
        use ftc_shared::ipc::control::{self as control_channel, request, ControlRequest};
        let name = &self.cfg.file().rig.name;
        let (start, mut said) = (Instant::now(), None::<Instant>);
        while !stop.is_set() {
            let asked =
                control_channel::call(name, ControlRequest::new(request::STATUS), Duration::from_millis(500));
            // A refusal is the far gateway saying no controller answers there yet: keep waiting.
            if let Some(status) = asked.ok().filter(|s| s.code == control_channel::code::OK) {
                let realtime = status.mode == 1;
                if realtime != self.realtime {
                    return Err(runtime(format!(
                        "the remote controller runs in {} mode, this rig in {}: start it on the same config",
                        if realtime { "realtime" } else { "lockstep" },
                        if self.realtime { "realtime" } else { "lockstep" }
                    )));
                }
                if !self.args.run.quiet {
                    eprintln!(
                        "ftcctl up: a remote controller answers (after {:.1} s)",
                        start.elapsed().as_secs_f64()
                    );
                }
                return Ok(());
            }
            if said.is_none_or(|t| t.elapsed() > Duration::from_secs(10)) {
                eprintln!(
                    "ftcctl up: waiting for a controller of rig {name} on another host (here: ftcctl gateway --rig {name} \
                     --remote-controller --listen tcp/ADDR:7447; there: ftcctl gateway --rig {name} --connect tcp/ADDR:7447 \
                     and controller-svc --config …)"
                );
                said = Some(Instant::now());
            }
            if let Some(s) =
                self.args.wait_controller_s.filter(|s| start.elapsed() >= Duration::from_secs(u64::from(*s)))
            {
                return Err(runtime(format!(
                    "no controller of rig {name} answered within {s} s (--wait-controller-s): is the other host's \
                     gateway connected (ftcctl gateway --rig {name} --connect …) and its controller-svc up?"
                )));
            }
            std::thread::sleep(Duration::from_millis(200));
        }
        Err(runtime("interrupted while waiting for the remote controller"))
    }

    /// Records the run while watching the children, until the bridge is done and the frames are
    /// in, a signal comes, or a child fails (restarted with `--restart on-failure`).
    fn supervise(
        &self,
        children: &mut [Supervised],
        recorder: &mut Recorder,
        stop: &StopFlag,
    ) -> Result<Supervision, Failure> {
        let (t0, cycles, cpu0) = (Instant::now(), self.cfg.cycles(), cpu::used());
        let (mut restarts, mut last_progress, mut bridge_done) = (0u32, Instant::now(), None::<Instant>);
        let end = 'watch: loop {
            let got = recorder.poll().map_err(runtime)?;
            if stop.is_set() {
                break End::Interrupted;
            }
            for child in children.iter_mut() {
                let Some(status) = child.poll() else { continue };
                if child.role == Role::Bridge && status.success() {
                    bridge_done.get_or_insert_with(Instant::now);
                    continue;
                }
                if let Err(mut failed) = self.restart_or_fail(child, &status, &mut restarts) {
                    if child.role == Role::Bridge {
                        if let Err(e) = self.record_watchdog(recorder) {
                            failed.message +=
                                &format!("\n  and the recorder failed while the plant braked: {}", e.message);
                        }
                    }
                    break 'watch End::Failed(failed);
                }
            }
            let complete = recorder.complete_cycles();
            if bridge_done.is_some_and(|t| complete == cycles || t.elapsed() > DRAIN_TIMEOUT) {
                break End::Complete;
            }
            if !self.args.run.quiet && last_progress.elapsed() > Duration::from_secs(2) {
                let share = complete as f64 * 100.0 / cycles as f64;
                eprintln!("ftcctl up: {complete} of {cycles} cycles recorded ({share:.1} %)");
                last_progress = Instant::now();
            }
            // The taps hold 4096 frames: seconds of frames on the wall clock, a third of a second
            // at lockstep's fastest. A lockstep run keeps both CPUs busy, so the recorder takes
            // its frames in batches and wakes seldom (each wake-up takes a CPU from the chain).
            if got == 0 || !self.realtime {
                std::thread::sleep(Duration::from_millis(5));
            }
        };
        let cpu = cpu::used().since(cpu0);
        Ok(Supervision { end, restarts, wall_s: t0.elapsed().as_secs_f64(), cpu })
    }

    /// The bridge died in real time: the plant runs on without drive frames until its drive
    /// watchdog brakes (`[drive] watchdog_cycles`). Those frames are recorded before the plant is
    /// stopped, so the recording ends in the drives' safe state.
    fn record_watchdog(&self, recorder: &mut Recorder) -> Result<(), Failure> {
        if !self.realtime {
            return Ok(());
        }
        // A quarter second beyond the watchdog: a stall of this VM (5–60 ms seen) or a recorder
        // behind by a batch must not end the recording before the brake (25 cycles, 50 ms, were
        // too few once in CI).
        let cycles = u64::from(self.cfg.file().drive.watchdog_cycles) + 125;
        let until = Instant::now() + Duration::from_secs_f64(cycles as f64 * self.cfg.period_s());
        while Instant::now() < until {
            if recorder.poll().map_err(runtime)? == 0 {
                std::thread::sleep(Duration::from_millis(2));
            }
        }
        // What came in the last moments, too (bounded: the plant goes on publishing).
        for _ in 0..16 {
            if recorder.poll().map_err(runtime)? == 0 {
                break;
            }
        }
        Ok(())
    }

    /// A child failed: restarted in its place (`--restart on-failure`, at most `--max-restarts`;
    /// never hw-bridge, the run's clock: a new one would start a new run), else the run fails.
    fn restart_or_fail(
        &self,
        child: &mut Supervised,
        status: &std::process::ExitStatus,
        restarts: &mut u32,
    ) -> Result<(), Failure> {
        let what = format!("failed: {}", describe(status));
        let most = self.args.max_restarts;
        if self.args.restart == Restart::OnFailure && child.role != Role::Bridge && *restarts < most {
            *restarts += 1;
            eprintln!("ftcctl up: {} {what}; restarting it ({restarts} of at most {most})", child.name);
            return match self.start(child.role) {
                Ok(new) => {
                    *child = new;
                    Ok(())
                }
                Err(f) => Err(runtime(format!("restarting {} failed: {}", child.name, f.message))),
            };
        }
        Err(runtime(child.failure(&what)))
    }

    /// Writes the run folder from the recorded frames and says what happened.
    fn finish(&self, recorder: Recorder, mut ended: Supervision) -> Result<(), Failure> {
        let (cfg, law, out, cycles) = (&self.cfg, self.law, &self.out, self.cfg.cycles());
        let link = recorder.link();
        let (rows, gaps, mcap) = recorder.finish();
        let mode_name = if self.realtime { "realtime" } else { "lockstep" };
        let deadline = if self.realtime { read_deadline(&self.deadline_path) } else { None };
        // A failure keeps its own message first; a signal has none.
        let failed = match std::mem::replace(&mut ended.end, End::Complete) {
            End::Complete => None,
            End::Interrupted => Some((130, None)),
            End::Failed(f) => Some((f.code, Some(f.message))),
        };
        if let Some((code, message)) = failed {
            let done = rows.len() as u64;
            let measured = Measured { deadline, link };
            let written = run_folder::write_run(out, cfg, law, mode_name, &rows, done, measured)
                .map_err(|e| e.to_string())
                .and_then(|_| finish_mcap(out, cfg, mcap).map_err(|f| f.message));
            let written = match written {
                Ok(()) => format!("the rig was stopped and the partial run written to {}", out.display()),
                Err(e) => format!("the rig was stopped; the partial run could not be written: {e}"),
            };
            let message = match message {
                None => format!("interrupted after {done} of {cycles} cycles; {written}"),
                Some(m) => format!("{m}\n  after {done} of {cycles} cycles {written}"),
            };
            return Err(Failure { code, message });
        }
        if self.realtime && deadline.is_none() {
            return Err(runtime(format!(
                "hw-bridge wrote no deadline report ({})",
                self.deadline_path.display()
            )));
        }
        let rep = run_folder::write_run(out, cfg, law, mode_name, &rows, cycles, Measured { deadline, link })
            .map_err(runtime)?;
        let services = merge_parts(out, rep.deadline.as_ref(), ended.cpu);
        finish_mcap(out, cfg, mcap)?;
        print_summary(&rep, rows.len(), gaps, &ended);
        print!("{services}");
        if self.args.twin && self.realtime {
            if let Some(d) = &rep.deadline {
                crate::twin::run(cfg, law, &self.script, out, d, self.args.run.quiet)?;
            }
        }
        println!("report: {}", out.join("report.md").display());
        // In lockstep a gap is lost telemetry; on the wall clock a cycle the controller never
        // answered has no telemetry row, which the deadline report already counts.
        if gaps > 0 && !self.realtime {
            return Err(runtime(format!("{gaps} cycles are missing from the telemetry (see the report)")));
        }
        Ok(())
    }
}

/// Finishes `run.mcap` with the run folder's files attached; says what it holds.
fn finish_mcap(
    out: &std::path::Path,
    cfg: &RigConfig,
    mcap: Option<Result<McapLog, controller_svc::recording::RecordError>>,
) -> Result<(), Failure> {
    let Some(log) = mcap else { return Ok(()) };
    let log = log.map_err(|e| runtime(format!("run.mcap was not kept: {e}")))?;
    let counts = log.counts();
    let path = log.finish(&recording::folder_attachments(out, cfg)).map_err(runtime)?;
    println!(
        "recorded {}: encoder {}, torque {}, drive {}, plant {}, telemetry {} frames",
        path.display(),
        counts[0],
        counts[1],
        counts[2],
        counts[3],
        counts[4]
    );
    Ok(())
}

/// The run's figures on stdout: tracking, what it left out, deadlines, speed, restarts.
fn print_summary(rep: &controller_svc::run::report::Report, rows: usize, gaps: u64, ended: &Supervision) {
    println!("{}", summary_line(&LawFigures::of(rep)));
    let x = &rep.tracking.excluded_cycles;
    if x.count > 0 {
        let flags: Vec<String> = x.by_flag.iter().map(|(f, n)| format!("{f} {n}")).collect();
        println!(
            "tracking over {} of {} cycles; left out {} ({:.1} %: {})",
            rep.cycles - x.count,
            rep.cycles,
            x.count,
            x.share * 100.0,
            flags.join(", ")
        );
    }
    if let Some(d) = &rep.deadline {
        print!("{}", controller_svc::run::report::deadline_markdown(d));
    }
    if let Some(l) = &rep.link {
        print!("{}", controller_svc::run::report::link_markdown(l, rep.deadline.as_ref()));
    }
    println!(
        "{rows} cycles through three processes in {:.2} s ({:.0} cycles/s); telemetry gaps: {gaps}",
        ended.wall_s,
        rows as f64 / ended.wall_s
    );
    if ended.restarts > 0 {
        println!("restarted {} crashed children (--restart on-failure)", ended.restarts);
    }
}

/// A path as UTF-8 (the children's command lines), or a usage error.
fn utf8(p: &std::path::Path) -> Result<&str, Failure> {
    p.to_str().ok_or_else(|| usage("the run folder's path is not UTF-8"))
}

/// Adds the services' own parts (controller.json, plant.json, written on their exit) to
/// report.json under `services`, and what they say of CPU use and the controller's lateness to
/// report.md; returns that markdown.
fn merge_parts(
    out: &std::path::Path,
    deadline: Option<&ftc_shared::monitor::stats::DeadlineReport>,
    own: CpuUse,
) -> String {
    let path = out.join("report.json");
    let Ok(Ok(mut rep)) =
        std::fs::read_to_string(&path).map(|t| serde_json::from_str::<serde_json::Value>(&t))
    else {
        return String::new();
    };
    let mut services = serde_json::Map::new();
    for (key, file) in [("controller", "controller.json"), ("plant", "plant.json")] {
        if let Ok(Ok(v)) = std::fs::read_to_string(out.join(file)).map(|t| serde_json::from_str(&t)) {
            services.insert(key.to_owned(), v);
        }
    }
    services.insert("ftcctl".to_owned(), serde_json::json!({ "cpu": own }));
    let markdown = services_markdown(&services, deadline);
    rep["services"] = serde_json::Value::Object(services);
    if let Ok(text) = serde_json::to_string_pretty(&rep) {
        let _ = std::fs::write(&path, text);
    }
    let md = out.join("report.md");
    if let Ok(mut text) = std::fs::read_to_string(&md) {
        text.push_str(&markdown);
        let _ = std::fs::write(&md, text);
    }
    markdown
}

/// CPU share per process and, in real time, the controller's own account of the frames it saw late.
fn services_markdown(
    services: &serde_json::Map<String, serde_json::Value>,
    deadline: Option<&ftc_shared::monitor::stats::DeadlineReport>,
) -> String {
    use std::fmt::Write;
    // A service's part, typed (`None` when it is missing or from another version).
    fn part<T: serde::de::DeserializeOwned>(
        services: &serde_json::Map<String, serde_json::Value>,
        service: &str,
        key: &str,
    ) -> Option<T> {
        serde_json::from_value(services.get(service)?.get(key)?.clone()).ok()
    }
    let cpu = |service: &str| part::<CpuUse>(services, service, "cpu");
    let shares = [
        ("hw-bridge", deadline.map(|d| d.cpu).filter(|c| c.share > 0.0)),
        ("controller-svc", cpu("controller")),
        ("plant-sim", cpu("plant")),
        ("ftcctl (supervisor, recorder)", cpu("ftcctl")),
    ];
    let mut s = String::new();
    let listed: Vec<String> =
        shares.iter().filter_map(|(p, c)| c.map(|c| format!("{p} {:.1} %", c.share * 100.0))).collect();
    if !listed.is_empty() {
        let _ = writeln!(s, "\nCPU share over the run (100 % = one CPU): {}.", listed.join(", "));
    }
    let lateness =
        part::<controller_svc::service::lateness::LatenessReport>(services, "controller", "lateness");
    if let Some(l) = lateness {
        let _ = writeln!(s, "\n{}", l.summary());
    }
    s
}

/// The bridge's deadline report, if it wrote one.
fn read_deadline(path: &std::path::Path) -> Option<ftc_shared::monitor::stats::DeadlineReport> {
    let text = std::fs::read_to_string(path).ok()?;
    serde_json::from_str(&text).ok()
}

/// Stops the children in reverse start order (bridge first, plant last), reaping each.
fn stop_all(children: &mut [Supervised]) {
    for child in children.iter_mut().rev() {
        child.terminate(STOP_GRACE);
    }
}
