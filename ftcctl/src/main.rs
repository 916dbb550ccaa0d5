//! `ftcctl`: the operator's tool of an ftc rig.
//! - `ftcctl sim` runs plant and controller in one process, lockstep, and writes a run folder.
//! - `ftcctl up` starts the three processes (plant-sim, controller-svc, hw-bridge), runs the
//!   scenario through iceoryx2 shared memory, and writes the same run folder from the telemetry.

mod calibrate;
mod client;
mod hold;
mod mcap_info;
mod metrics;
mod record;
mod replay;
mod sim;
mod supervise;
mod sweep;
mod top;
mod twin;
mod up;

use clap::{Args, Parser, Subcommand};
use controller_svc::control::controller::Controller;
use controller_svc::control::hot_swap::{ScriptedSwitch, SwitchScript, Transfer};
use controller_svc::run::run_folder::LawFigures;
use ftc_shared::config::control::{ControlChoice, Guard, LawName, ThresholdsFile, VelocitySource};
use ftc_shared::config::{ConfigError, Mode, RigConfig};
use ftc_shared::ipc::bridge::request;
use ftc_shared::JOINTS;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser, Debug)]
#[command(name = "ftcctl", version, about = "Operator tool of an ftc fault-tolerant joint-control rig")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Plant and controller in one process, lockstep, through the same drive emulation as the
    /// bridge; writes trace.csv, report.json, report.md, config.toml and plots.
    Sim(sim::SimArgs),
    /// Fault-detection thresholds from fault-free runs of the scenario: thresholds.toml (the [eso]
    /// band on φ̂ a margin beyond its envelope, for --thresholds FILE) and a plot of φ̂ with it.
    Calibrate(calibrate::CalibrateArgs),
    /// The supervisor: `auto` hands it the choice of law, `manual` pins the law as it is.
    Supervise(client::SuperviseArgs),
    /// Each law's fault tolerance over fault size, joint, onset, rate and guard, in process on every
    /// core: sweep.csv, sweep.json, sweep.md and ρ × f maps.
    Sweep(sweep::SweepArgs),
    /// Start plant-sim, controller-svc and hw-bridge, run the scenario through iceoryx2 shared
    /// memory, gather the telemetry into a run folder, and stop them.
    Up(up::UpArgs),
    /// The running rig's state and deadline counts (its bridge), with the controller's state.
    Status(client::ClientArgs),
    /// The running rig's live deadline report, with latency percentiles.
    Report(client::ClientArgs),
    /// Leave safe stop: the drive comes back and the controller rejoins the trajectory smoothly.
    Resume(client::ClientArgs),
    /// Operator stop (e-stop): zero torque and brake, latched until `resume`.
    Stop(client::ClientArgs),
    /// The laws and their parameters (asks the controller).
    List(client::ClientArgs),
    /// Switch law while the arm moves: at the next cycle boundary, bumpless unless --hard.
    Switch(client::SwitchArgs),
    /// Reload the law parameters from the controller's config file (as SIGHUP does); an invalid
    /// file is refused and the running parameters stay.
    Reload(client::ClientArgs),
    /// Test rigs: inject, clear or list actuator faults in the running plant.
    #[command(subcommand)]
    Fault(client::FaultCommand),
    /// Record a running rig's five streams into an MCAP file, from a process of its own.
    Record(record::RecordArgs),
    /// Feed a recording's encoder frames into a controller (in process, or controller-svc with
    /// --through-service) and compare its torques with the recorded ones. The plant does not react.
    Replay(replay::ReplayArgs),
    /// A recording's channels, message counts, time range and gaps.
    McapInfo(mcap_info::McapInfoArgs),
    /// Serve the rig's live figures as Prometheus metrics (GET /metrics), from a process of its
    /// own that reads no stream: each scrape asks the bridge and the controller.
    Metrics(metrics::MetricsArgs),
    /// A live front panel of a running rig in the terminal: state, law, deadline counts and miss
    /// ratio beside the machine's floor, latency, the joints; keys switch law, resume, stop and
    /// inject faults (unless --read-only).
    Top(top::TopArgs),
    /// Carry a rig between hosts over zenoh (the ftc-gateway binary; `ftcctl gateway --help`).
    #[command(disable_help_flag = true)]
    Gateway(GatewayArgs),
    /// A live Foxglove view of a running rig: the arm in 3D, its signals and events (the
    /// ftc-foxglove binary; `ftcctl foxglove --help`, docs/foxglove.md).
    #[command(disable_help_flag = true)]
    Foxglove(GatewayArgs),
    /// Hold the idle CPUs' wake-up latency as the rig's processes do (`[realtime]
    /// cpu_wake_latency_us`, with `--idle-poll` their `idle_poll` too) until SIGINT / SIGTERM:
    /// for a floor measured beside the rig under its setting.
    HoldWakeLatency(hold::HoldArgs),
    /// Compare two run folders of one scenario (typically a real-time run against its lockstep
    /// twin) over the cycles both have and no flag touched; writes compare.md and compare.json
    /// into RUN_B.
    Compare(CompareArgs),
}

/// Everything after `gateway` (`foxglove`) goes to ftc-gateway (ftc-foxglove) as it is.
#[derive(Args, Debug)]
pub struct GatewayArgs {
    #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
    args: Vec<String>,
}

/// Runs ftc-gateway (beside ftcctl) in this process's place: signals and the exit code are its.
fn gateway(args: &GatewayArgs) -> Result<(), Failure> {
    exec_sibling("ftc-gateway", args)
}

/// Runs `name` (beside ftcctl) with `args` in this process's place.
fn exec_sibling(name: &str, args: &GatewayArgs) -> Result<(), Failure> {
    use std::os::unix::process::CommandExt;
    let path = supervise::sibling(name)?;
    let err = std::process::Command::new(&path).args(&args.args).exec();
    Err(runtime(format!("cannot run {}: {err}", path.display())))
}

#[derive(Args, Debug)]
pub struct CompareArgs {
    /// The reference run folder (e.g. the lockstep twin).
    pub run_a: PathBuf,
    /// The run compared with it (e.g. the real-time run); compare.md / compare.json go here.
    pub run_b: PathBuf,
    /// Print compare.json instead of the table.
    #[arg(long)]
    pub json: bool,
}

fn compare(args: &CompareArgs) -> Result<(), Failure> {
    use controller_svc::run::compare::{self, CompareError};
    let c = compare::compare(&args.run_a, &args.run_b).map_err(|e| match e {
        CompareError::Write { .. } => runtime(e),
        other => usage(other),
    })?;
    compare::write(&args.run_b, &c).map_err(runtime)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&c).map_err(runtime)?);
    } else {
        print!("{}", compare::markdown(&c));
        println!("\nwritten: {}", args.run_b.join("compare.md").display());
    }
    Ok(())
}

/// Options shared by `sim` and `up`; each overrides the config's value.
#[derive(Args, Debug)]
pub struct RunArgs {
    /// The rig config (TOML), e.g. config/paper-sim.toml.
    #[arg(long)]
    pub config: PathBuf,
    /// The law (`sim` also takes `all`). Default: [controller] active.
    #[arg(long, value_enum)]
    pub controller: Option<LawChoice>,
    /// Control rate in Hz (overrides [rig] rate_hz).
    #[arg(long)]
    pub rate: Option<f64>,
    /// Run length in seconds (overrides [rig] duration_s).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Singular-term guard (overrides [controller] guard).
    #[arg(long, value_enum)]
    pub guard: Option<Guard>,
    /// Velocity for ė (overrides [controller] velocity).
    #[arg(long, value_enum)]
    pub velocity: Option<VelocitySource>,
    /// Run folder. Default: runs/<config>-<controller>-<UTC time>.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Switch law at cycle CYCLE (the first cycle under LAW), bumpless unless `:hard`
    /// (repeatable), e.g. `--switch-at 2500:s-tsmc1 --switch-at 6000:s-tsmc2:hard`.
    #[arg(long = "switch-at", value_name = "CYCLE:LAW[:hard]")]
    pub switch_at: Vec<ScriptedSwitch>,
    /// Lockstep: each cycle's torque reaches the arm D µs after its tick, the previous torque
    /// acting until then (overrides [drive] apply_delay_us; 0 ≤ D < one period; refused in
    /// realtime mode, where the delay is measured).
    #[arg(long = "apply-delay-us", value_name = "D")]
    pub apply_delay_us: Option<u32>,
    /// Replace the config's [eso] fault_lower / fault_upper with this file's (`ftcctl calibrate`'s
    /// thresholds.toml).
    #[arg(long, value_name = "FILE")]
    pub thresholds: Option<PathBuf>,
    /// No progress lines.
    #[arg(long)]
    pub quiet: bool,
    /// Leave run.mcap out of the run folder.
    #[arg(long)]
    pub no_mcap: bool,
}

/// `--controller`: one law, the supervisor, or (for `sim` and `sweep`) all of them.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum LawChoice {
    #[value(name = "baseline")]
    Baseline,
    #[value(name = "s-tsmc1")]
    STsmc1,
    #[value(name = "s-tsmc2")]
    STsmc2,
    /// The fault supervisor ([supervisor]: nominal law, on a confirmed fault the tolerant one).
    #[value(name = "supervisor")]
    Supervisor,
    /// The three laws side by side, and the supervisor when thresholds are set (`sim`, `sweep`).
    All,
}

impl LawChoice {
    /// The one controller chosen; `None` for `all`.
    pub fn choice(self) -> Option<ControlChoice> {
        match self {
            LawChoice::Baseline => Some(ControlChoice::Baseline),
            LawChoice::STsmc1 => Some(ControlChoice::STsmc1),
            LawChoice::STsmc2 => Some(ControlChoice::STsmc2),
            LawChoice::Supervisor => Some(ControlChoice::Supervisor),
            LawChoice::All => None,
        }
    }
}

/// A failure, and the exit code it deserves.
#[derive(Debug)]
pub struct Failure {
    pub code: u8,
    pub message: String,
}

pub fn usage(message: impl ToString) -> Failure {
    Failure { code: 2, message: message.to_string() }
}

pub fn runtime(message: impl ToString) -> Failure {
    Failure { code: 1, message: message.to_string() }
}

impl From<supervise::ChildError> for Failure {
    fn from(e: supervise::ChildError) -> Self {
        Failure { code: e.exit_code(), message: e.to_string() }
    }
}

/// Loads the config and applies the overrides; every check, including the controller's.
pub fn load(args: &RunArgs, rig_name: Option<&str>, mode: Option<Mode>) -> Result<RigConfig, Failure> {
    let thresholds = args.thresholds.as_deref().map(read_thresholds).transpose()?;
    // The thresholds go in before the first check: a supervised config may need them to be valid.
    let loaded = RigConfig::load_edited(&args.config, |f| {
        crate::put_thresholds(thresholds.as_ref(), f);
    })
    .map_err(usage)?;
    let overridden = |e: ConfigError| usage(format!("{e} (after the command-line overrides)"));
    let cfg = loaded
        .edit(|f| {
            let rig = &mut f.rig;
            rig.rate_hz = args.rate.unwrap_or(rig.rate_hz);
            rig.duration_s = args.duration.unwrap_or(rig.duration_s);
            rig.mode = mode.unwrap_or(rig.mode);
            if let Some(r) = rig_name {
                rig.name = r.to_owned();
            }
            f.drive.apply_delay_us = args.apply_delay_us.unwrap_or(f.drive.apply_delay_us);
            if let Some(ctl) = f.controller.as_mut() {
                ctl.guard = args.guard.unwrap_or(ctl.guard);
                ctl.velocity = args.velocity.unwrap_or(ctl.velocity);
            }
        })
        .map_err(overridden)?;
    // The checks that need the controller's math: the ESO's discretisation, a singular T.
    Controller::<JOINTS>::from_config(&cfg).map_err(overridden)?;
    Ok(cfg)
}

/// The controller chosen on the command line, or the config's; `all` is refused (`what` says why).
pub fn law(cfg: &RigConfig, choice: Option<LawChoice>, what: &str) -> Result<ControlChoice, Failure> {
    match choice.map(LawChoice::choice) {
        Some(Some(c)) => Ok(c),
        Some(None) => Err(usage(what)),
        None => {
            cfg.control_params().map_err(usage)?;
            Ok(cfg.file().controller.as_ref().map_or(ControlChoice::Baseline, |c| c.active))
        }
    }
}

/// `all`: the three laws, and the supervisor when the ESO has thresholds (else a note that it
/// was left out).
pub fn all_choices(cfg: &RigConfig) -> Result<(Vec<ControlChoice>, Option<&'static str>), Failure> {
    let eso = &cfg.control_params().map_err(usage)?.eso;
    let mut all: Vec<ControlChoice> = LawName::ALL.into_iter().map(ControlChoice::from).collect();
    if eso.fault_lower.is_some() && eso.fault_upper.is_some() {
        all.push(ControlChoice::Supervisor);
        Ok((all, None))
    } else {
        Ok((all, Some("the supervisor was left out: the config sets no [eso] thresholds (ftcctl calibrate writes them; pass them with --thresholds FILE)")))
    }
}

/// `cfg` run by `choice` (`[controller] active`); the supervisor without thresholds exits 2
/// naming the key.
pub fn with_law(cfg: &RigConfig, choice: ControlChoice) -> Result<RigConfig, Failure> {
    controller_svc::run::sim::with_choice(cfg, choice).map_err(usage)
}

/// `--thresholds`' bands in place of the file's `[eso]` ones (checked when the file is).
pub fn put_thresholds(thresholds: Option<&ThresholdsFile>, f: &mut ftc_shared::config::RigFile) {
    if let (Some(t), Some(eso)) = (thresholds, f.eso.as_mut()) {
        t.apply(eso);
    }
}

/// `--thresholds FILE`: the `[eso]` thresholds of a `thresholds.toml` (`ftcctl calibrate`).
pub fn read_thresholds(path: &std::path::Path) -> Result<ThresholdsFile, Failure> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| usage(format!("--thresholds {}: cannot read: {e}", path.display())))?;
    toml::from_str(&text).map_err(|e| usage(format!("--thresholds {}: {}", path.display(), e.message())))
}

/// The scripted switches, checked against the run: inside it, in order, and each bumpless one
/// done blending before the next (so none is refused while the rig runs).
/// `cfg` is the run's own (its controller chosen): the script starts from its first law.
pub fn switch_script(args: &RunArgs, cfg: &RigConfig) -> Result<Vec<ScriptedSwitch>, Failure> {
    let script = SwitchScript::new(args.switch_at.clone()).map_err(usage)?;
    let params = cfg.control_params().map_err(usage)?;
    let blend = u64::from(params.blend_cycles);
    let mut law = params.active;
    let mut free_from = 0u64;
    for s in script.entries() {
        if s.cycle == 0 || s.cycle >= cfg.cycles() {
            return Err(usage(format!("--switch-at {s}: the run has cycles 1 to {}", cfg.cycles() - 1)));
        }
        if s.cycle < free_from {
            return Err(usage(format!(
                "--switch-at {s}: the switch before it still blends until cycle {free_from} ([controller] blend_cycles = {blend})"
            )));
        }
        if s.to == law {
            return Err(usage(format!("--switch-at {s}: {law} is already active then")));
        }
        law = s.to;
        free_from = s.cycle + if s.transfer == Transfer::Bumpless { blend } else { 0 };
    }
    Ok(script.entries().to_vec())
}

/// runs/<config>-<label>-<UTC time>.
pub fn default_out(args: &RunArgs, label: &str) -> PathBuf {
    let stem = args.config.file_stem().and_then(|s| s.to_str()).unwrap_or("run");
    let t = humantime::format_rfc3339_seconds(std::time::SystemTime::now()).to_string();
    let stamp = t.replace(['-', ':'], "").trim_end_matches('Z').to_owned();
    PathBuf::from("runs").join(format!("{stem}-{label}-{stamp}"))
}

/// One line of figures per law.
pub fn summary_line(f: &LawFigures) -> String {
    let mrad = |v: &[f64]| v.iter().map(|x| format!("{:.3}", x * 1e3)).collect::<Vec<_>>().join("/");
    format!(
        "{:<9} max|e| before fault {} mrad · after {} mrad · RMS after {} mrad · max|τ| {} N·m · sync spread {:.3} mrad",
        f.controller.as_str(),
        mrad(&f.max_abs_error_before_fault_rad),
        mrad(&f.max_abs_error_after_fault_rad),
        mrad(&f.rms_error_after_fault_rad),
        f.max_abs_torque_nm.iter().map(|t| format!("{t:.0}")).collect::<Vec<_>>().join("/"),
        f.max_sync_spread_rad * 1e3
    )
}

fn main() -> ExitCode {
    ftc_shared::platform::cpu::mark_start();
    let cli = Cli::parse();
    let result = match &cli.command {
        Command::Sim(args) => sim::run(args),
        Command::Sweep(args) => sweep::run(args),
        Command::Calibrate(args) => calibrate::run(args),
        Command::Supervise(args) => client::supervise(args),
        Command::Up(args) => up::run(args),
        Command::Status(args) => client::bridge(request::STATUS, args),
        Command::Report(args) => client::bridge(request::REPORT, args),
        Command::Resume(args) => client::bridge(request::RESUME, args),
        Command::Stop(args) => client::bridge(request::STOP, args),
        Command::List(args) => client::list(args),
        Command::Switch(args) => client::switch(args),
        Command::Reload(args) => client::reload(args),
        Command::Fault(cmd) => client::fault(cmd),
        Command::Compare(args) => compare(args),
        Command::HoldWakeLatency(args) => hold::run(args),
        Command::Record(args) => record::run(args),
        Command::Replay(args) => replay::run(args),
        Command::McapInfo(args) => mcap_info::run(args),
        Command::Metrics(args) => metrics::run(args),
        Command::Top(args) => top::run(args),
        Command::Gateway(args) => gateway(args),
        Command::Foxglove(args) => exec_sibling("ftc-foxglove", args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(f) => {
            eprintln!("ftcctl: {}", f.message);
            ExitCode::from(f.code)
        }
    }
}
