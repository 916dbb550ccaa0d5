//! `ftcctl replay FILE.mcap`: a recording's encoder frames into a controller — in process, or
//! with `--through-service` the real controller-svc over iceoryx2 in lockstep, this process
//! standing in for the bridge — and the difference from the recorded torques. Everything is
//! checked before anything is written: a bad file exits 2 and leaves no output.

use crate::supervise::Supervised;
use crate::{runtime, usage, Failure, LawChoice};
use clap::Args;
use controller_svc::control::hot_swap::Transfer;
use controller_svc::recording::trace;
use controller_svc::recording::{self, McapLog, Recording, RunInfo};
use controller_svc::run::replay::{self, Difference, RecordedRun, RecordedSwitch, ReplayReport, Replayed};
use controller_svc::run::run_folder;
use ftc_shared::config::control::{ControlChoice, Guard};
use ftc_shared::config::{Mode, RigConfig, Role};
use ftc_shared::ipc::frames::{status, EncoderFrame, TelemetryFrame, TorqueFrame};
use ftc_shared::ipc::stream::{RigNode, Stream};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

#[derive(Args, Debug)]
pub struct ReplayArgs {
    /// The recording (a run folder's run.mcap, or one from `ftcctl record`).
    pub file: PathBuf,
    /// The law to replay with, from the first cycle on (the recorded switches are then left
    /// out). Default: the recorded law, with its switches at their cycles.
    #[arg(long, value_enum)]
    pub controller: Option<LawChoice>,
    /// The rig config. Default: the one attached to the recording.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Singular-term guard (overrides the config's).
    #[arg(long, value_enum)]
    pub guard: Option<Guard>,
    /// Replace the config's [eso] thresholds with this file's (`ftcctl calibrate`), e.g. to see
    /// what `--controller supervisor` would have done on the recorded run.
    #[arg(long, value_name = "FILE")]
    pub thresholds: Option<PathBuf>,
    /// Replay through the real controller-svc over iceoryx2, in lockstep.
    #[arg(long)]
    pub through_service: bool,
    /// Where trace.csv, run.mcap, replay.md and replay.json go.
    #[arg(long)]
    pub out: PathBuf,
    /// Leave run.mcap out.
    #[arg(long)]
    pub no_mcap: bool,
}

/// A scratch folder, removed when dropped.
struct Scratch(PathBuf);

impl Scratch {
    fn new(what: &str) -> Result<Self, Failure> {
        let dir = std::env::temp_dir().join(format!("ftc-replay-{what}-{}", std::process::id()));
        std::fs::create_dir_all(&dir)
            .map_err(|e| runtime(format!("cannot create {}: {e}", dir.display())))?;
        Ok(Scratch(dir))
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// The config the replay runs: `--config`, or the recording's own (config.toml and the URDF it
/// names, written into `scratch`), with `--guard`.
fn config(args: &ReplayArgs, rec: &Recording, scratch: &Scratch) -> Result<(RigConfig, String), Failure> {
    let (cfg, source) = match &args.config {
        Some(path) => (RigConfig::load(path).map_err(usage)?, path.display().to_string()),
        None => {
            let files = rec.attachments().map_err(usage)?;
            if !files.iter().any(|(n, _)| n == "config.toml") {
                return Err(usage(format!(
                    "{}: the recording carries no config.toml; give the rig's config with --config",
                    rec.path().display()
                )));
            }
            for (name, data) in &files {
                let safe = Path::new(name).file_name().is_some_and(|f| f == name.as_str());
                if safe {
                    std::fs::write(scratch.0.join(name), data).map_err(runtime)?;
                }
            }
            let cfg = RigConfig::load(&scratch.0.join("config.toml"))
                .map_err(|e| usage(format!("{}: its attached config: {e}", rec.path().display())))?;
            (cfg, "recording".to_owned())
        }
    };
    let thresholds = args.thresholds.as_deref().map(crate::read_thresholds).transpose()?;
    let cfg = cfg
        .edit(|f| {
            if let Some(c) = f.controller.as_mut() {
                c.guard = args.guard.unwrap_or(c.guard);
            }
            crate::put_thresholds(thresholds.as_ref(), f);
        })
        .map_err(usage)?;
    Ok((cfg, source))
}

pub fn run(args: &ReplayArgs) -> Result<(), Failure> {
    let rec = Recording::open(&args.file).map_err(usage)?;
    let run = RecordedRun::read(&rec).map_err(usage)?;
    if rec.is_truncated() {
        eprintln!(
            "ftcctl replay: {} is truncated (its recorder never finished it): replaying what it holds, up to cycle {}",
            args.file.display(),
            run.encoder.last().map_or(0, |f| f.k)
        );
    }
    let scratch = Scratch::new("config")?;
    let (cfg, source) = config(args, &rec, &scratch)?;
    let recorded_rate = run.metadata.get("rate_hz").and_then(|r| r.parse::<f64>().ok());
    if recorded_rate.is_some_and(|r| r != cfg.file().rig.rate_hz) {
        return Err(usage(format!(
            "the config runs at {} Hz, the recording at {} Hz",
            cfg.file().rig.rate_hz,
            recorded_rate.unwrap_or(0.0)
        )));
    }
    let chosen = match args.controller {
        Some(c) => Some(c.choice().ok_or_else(|| usage("replay runs one controller; replay once per law"))?),
        None => None,
    };
    let law = match chosen.or(run.first_choice()) {
        Some(c) => c,
        None => cfg.control_params().map_err(usage)?.active.into(),
    };
    let switches = if chosen.is_some() { Vec::new() } else { run.switches() };
    let cfg = crate::with_law(&cfg, law)?;
    eprintln!(
        "ftcctl replay: {} encoder frames of {} into {} {law} ({} recorded switches)",
        run.encoder.len(),
        args.file.display(),
        if args.through_service { "controller-svc running" } else { "the in-process" },
        switches.len()
    );
    let replayed = if args.through_service {
        through_service(&cfg, law, &switches, &run)?
    } else {
        replay::in_process(&cfg, law, &switches, &run).map_err(runtime)?
    };
    write(args, &cfg, (law, &source), &run, &replayed, switches.len())
}

/// The outputs, once the replay is done.
fn write(
    args: &ReplayArgs,
    cfg: &RigConfig,
    (law, source): (ControlChoice, &str),
    run: &RecordedRun,
    replayed: &Replayed,
    switches: usize,
) -> Result<(), Failure> {
    let out = &args.out;
    run_folder::write_config(out, cfg, law).map_err(runtime)?;
    let rows = replay::rows(run, replayed);
    let trace_path = out.join("trace.csv");
    trace::write_csv(&trace_path, &rows).map_err(|e| runtime(format!("{}: {e}", trace_path.display())))?;
    let report = ReplayReport {
        schema: 1,
        recording: args.file.display().to_string(),
        through: if args.through_service { "controller-svc" } else { "in-process" },
        law,
        recorded_law: run.first_law(),
        config: source.to_owned(),
        switches_replayed: switches,
        difference: Difference::of(&run.torque, &replayed.torque),
    };
    let json = serde_json::to_string_pretty(&report).map_err(runtime)?;
    std::fs::write(out.join("replay.json"), json).map_err(runtime)?;
    std::fs::write(out.join("replay.md"), replay::markdown(&report)).map_err(runtime)?;
    if !args.no_mcap {
        let mut info = RunInfo::of(cfg, law.as_str(), "replay");
        info.cycles = run.encoder.len() as u64;
        let mut log = McapLog::create(&out.join(recording::FILE), &info).map_err(runtime)?;
        if let Err(e) = replay::record(&mut log, run, replayed) {
            log.abandon();
            return Err(runtime(e));
        }
        log.finish(&recording::folder_attachments(out, cfg)).map_err(runtime)?;
    }
    let d = &report.difference;
    if d.identical() {
        println!("replayed torques equal the recorded ones bit for bit over {} cycles", d.cycles_compared);
    } else {
        let per: Vec<String> = d.max_abs_nm.iter().map(|x| format!("{x:.4e}")).collect();
        println!(
            "replayed torques differ on {} of {} cycles (first at cycle {}); largest |Δτ| {} N·m",
            d.differing_cycles,
            d.cycles_compared,
            d.first_differing_cycle.map(|c| c.to_string()).unwrap_or_default(),
            per.join(" / ")
        );
    }
    println!("report: {}", out.join("replay.md").display());
    Ok(())
}

/// How long the replay waits for controller-svc's answer to one frame.
const ANSWER_TIMEOUT: Duration = Duration::from_secs(10);

/// The recording through controller-svc: this process publishes the encoder frames as the
/// bridge would in lockstep and waits for each torque; the service takes the recorded switches
/// as its scripted switches.
fn through_service(
    cfg: &RigConfig,
    law: ControlChoice,
    switches: &[RecordedSwitch],
    run: &RecordedRun,
) -> Result<Replayed, Failure> {
    let blend = cfg.control_params().map_err(usage)?.blend_cycles;
    let mut script = Vec::new();
    for s in switches {
        if s.transfer == Transfer::Bumpless && s.blend_cycles != blend {
            return Err(usage(format!(
                "the recorded switch at cycle {} blended over {} cycles; controller-svc's scripted switches blend over the config's {blend}: replay it in process",
                s.cycle, s.blend_cycles
            )));
        }
        let hard = if s.transfer == Transfer::Hard { ":hard" } else { "" };
        script.extend(["--switch-at".to_owned(), format!("{}:{}{hard}", s.cycle, s.to)]);
    }
    let rig = format!("replay-{}", std::process::id());
    let svc_cfg = cfg
        .edit(|f| {
            f.rig.name = rig.clone();
            f.rig.mode = Mode::Lockstep;
        })
        .map_err(usage)?;
    let scratch = Scratch::new("svc")?;
    let cfg_path = run_folder::write_config(&scratch.0, &svc_cfg, law).map_err(runtime)?;
    let mut argv = vec!["--config".to_owned(), cfg_path.display().to_string()];
    argv.extend(script);
    let argv: Vec<&str> = argv.iter().map(String::as_str).collect();
    let mut child = Supervised::spawn(Role::Controller, &argv, false)?;
    child.wait_ready(Duration::from_secs(20))?;
    let result = feed(&rig, svc_cfg.file().realtime.poll(Role::Bridge), run, &mut child);
    child.terminate(Duration::from_secs(3));
    result
}

/// Publishes each recorded encoder frame and takes the service's torque and telemetry for it.
fn feed(rig: &str, poll: Duration, run: &RecordedRun, child: &mut Supervised) -> Result<Replayed, Failure> {
    let node = RigNode::new(rig, "replay", Mode::Lockstep).map_err(runtime)?;
    let encoder_out = node.outlet::<EncoderFrame>(Stream::Encoder).map_err(runtime)?;
    let torque_in = node.inlet::<TorqueFrame>(Stream::Torque).map_err(runtime)?;
    let telemetry_in = node.tap::<TelemetryFrame>(Stream::Telemetry).map_err(runtime)?;
    let mut out = Replayed::default();
    let take_telemetry = |out: &mut Replayed| -> Result<(), Failure> {
        while let Some(t) = telemetry_in.try_recv().map_err(runtime)? {
            out.telemetry.push(t);
        }
        Ok(())
    };
    for f in &run.encoder {
        encoder_out.send(*f).map_err(runtime)?;
        let start = Instant::now();
        loop {
            match torque_in.recv_timeout(Duration::from_millis(100), poll).map_err(runtime)? {
                Some(t) if t.k == f.k => {
                    out.torque.push(t);
                    break;
                }
                Some(_) => continue,
                None => {}
            }
            if let Some(st) = child.poll() {
                return Err(runtime(
                    child.failure(&format!("ended during the replay ({})", crate::supervise::describe(&st))),
                ));
            }
            if start.elapsed() > ANSWER_TIMEOUT {
                return Err(runtime(format!(
                    "controller-svc gave no torque for cycle {} within {ANSWER_TIMEOUT:?}",
                    f.k
                )));
            }
        }
        take_telemetry(&mut out)?;
    }
    let start = Instant::now();
    while out.telemetry.len() < out.torque.len() && start.elapsed() < Duration::from_secs(5) {
        take_telemetry(&mut out)?;
        std::thread::sleep(Duration::from_millis(1));
    }
    if let Some(last) = run.encoder.last() {
        let end = EncoderFrame { k: last.k + 1, status: last.status | status::END, ..*last };
        encoder_out.send(end).map_err(runtime)?;
    }
    Ok(out)
}
