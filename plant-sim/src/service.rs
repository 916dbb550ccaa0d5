//! The plant as a service. Lockstep: it answers each `DriveFrame{k}` by integrating one period
//! — the previous torque for `[drive] apply_delay_us`, then this one — and publishing
//! `PlantFrame{k+1}`; `START` asks for the initial state.
//! Realtime: the plant runs on the rig's clock (`realtime_clock`): its time at tick k is k·T, it
//! applies each drive frame's torque at the instant the frame arrives, and it publishes the state
//! at t_(k+1) before that tick, so the bridge latches the arm's state at its tick exactly. It also
//! publishes the true lumped disturbance, for telemetry only.

use ftc_shared::clock::monotonic_ns;
use ftc_shared::config::{ConfigError, RigConfig};
use ftc_shared::dynamics::VecN;
use ftc_shared::frames::{drive_kind, DriveFrame, PlantFrame};
use ftc_shared::ipc::{IpcError, Stream};
use ftc_shared::plant::{DriveInput, Plant, PlantError};
use ftc_shared::plant_channel::{self, code, request, PlantRequest, PlantResponse};
use ftc_shared::process::{announce_ready, start, Role, StartError, Started};
use ftc_shared::JOINTS;
use std::time::Duration;

/// Why the plant service stopped.
#[derive(Debug, thiserror::Error)]
pub enum PlantServiceError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error(transparent)]
    Ipc(#[from] IpcError),
    #[error(transparent)]
    Start(#[from] StartError),
    #[error("cannot start the thread serving ftc/<rig>/plant: {0}")]
    Relay(std::io::Error),
    #[error("drive frame {k}: {source}")]
    Physics { k: u64, source: PlantError },
}

/// The plant's state as `PlantFrame{k}`; `apply_delay_ns` and `flags` describe how it got there.
pub(crate) fn frame(
    k: u64,
    plant: &Plant<JOINTS>,
    phi_prev: &VecN<JOINTS>,
    fault: bool,
    apply_delay_ns: u64,
    flags: u32,
) -> PlantFrame {
    let s = plant.state();
    PlantFrame {
        k,
        t_sent_ns: monotonic_ns(),
        apply_delay_ns,
        t_s: s.t,
        q: s.q.into(),
        qd: s.qd.into(),
        phi_prev: (*phi_prev).into(),
        locked: u32::from(plant.is_locked()),
        fault: u32::from(fault),
        flags,
        _reserved: 0,
    }
}

/// One fault request (test rigs): inject from now on, clear, or list.
pub(crate) fn answer(
    cfg: &RigConfig,
    plant: &mut Plant<JOINTS>,
    req: &PlantRequest,
    tally: &mut Tally,
) -> PlantResponse {
    let t = plant.state().t;
    let respond = |plant: &Plant<JOINTS>, code: u32, message: &str| {
        PlantResponse::new(code, t, plant.params().faults.faults.len(), message)
    };
    match req.kind {
        request::INJECT => match plant_channel::inject(cfg, &plant.params().faults, req, t) {
            Ok(schedule) => {
                *plant.faults_mut() = schedule;
                tally.faults_injected += 1;
                tracing::warn!(joint = req.joint, t_s = t, "test rig: fault injected");
                respond(plant, code::OK, &format!("fault on joint {} from t = {t:.3} s", req.joint))
            }
            Err(e) => respond(plant, code::REFUSED, &format!("fault refused: {e}")),
        },
        request::CLEAR => {
            let joint = req.joint as usize;
            if joint > JOINTS {
                let m = format!("joint {joint}: 1 to {JOINTS}, or 0 for every joint");
                return respond(plant, code::REFUSED, &m);
            }
            let faults = &mut plant.faults_mut().faults;
            let before = faults.len();
            faults.retain(|f| joint != 0 && f.joint + 1 != joint);
            let cleared = before - faults.len();
            tally.faults_cleared += cleared as u64;
            tracing::warn!(joint, cleared, t_s = t, "test rig: faults cleared");
            let on = if joint == 0 { "every joint".to_owned() } else { format!("joint {joint}") };
            respond(plant, code::OK, &format!("cleared {cleared} faults on {on}"))
        }
        request::LIST => {
            let list: Vec<String> = plant
                .params()
                .faults
                .faults
                .iter()
                .map(|f| {
                    format!(
                        "joint {} from {} s: ρ {:?}, f {:?}",
                        f.joint + 1,
                        f.onset_s,
                        f.rho.0,
                        f.bias_nm.0
                    )
                })
                .collect();
            let text = if list.is_empty() { "no faults".to_owned() } else { list.join("; ") };
            respond(plant, code::OK, &text)
        }
        other => respond(
            plant,
            code::UNKNOWN_REQUEST,
            &format!("unknown request kind {other}; known: 1 inject, 2 clear, 3 list"),
        ),
    }
}

/// What the plant did, for its part of the report.
#[derive(Debug, Default)]
pub(crate) struct Tally {
    pub frames: u64,
    pub faults_injected: u64,
    pub faults_cleared: u64,
    pub watchdog_trips: u64,
    /// Realtime: drive frames that came after the plant had integrated past their cycle.
    pub late_drive_frames: u64,
    /// Realtime: ticks published without the previous cycle's drive frame.
    pub ticks_without_drive: u64,
    /// Realtime: times the plant woke late and caught up (stalls of the machine).
    pub stalls: u64,
    /// Realtime: new rig clocks taken (a bridge started).
    pub clocks: u64,
}

/// Runs until SIGTERM / SIGINT; writes its part of the report (`plant.json`) to `report` on exit.
pub fn serve(cfg: &RigConfig, report: Option<&std::path::Path>) -> Result<(), PlantServiceError> {
    let mut tally = Tally::default();
    let result = run(cfg, &mut tally);
    if let Some(path) = report {
        let part = serde_json::json!({
            "rig": cfg.file.rig.name,
            "frames": tally.frames,
            "faults_injected": tally.faults_injected,
            "faults_cleared": tally.faults_cleared,
            "drive_watchdog_trips": tally.watchdog_trips,
            "late_drive_frames": tally.late_drive_frames,
            "ticks_without_drive": tally.ticks_without_drive,
            "stalls": tally.stalls,
            "clocks": tally.clocks,
            "error": result.as_ref().err().map(|e| e.to_string()),
        });
        ftc_shared::process::write_part(path, &part);
    }
    result
}

fn run(cfg: &RigConfig, tally: &mut Tally) -> Result<(), PlantServiceError> {
    let chain = cfg.chain::<JOINTS>()?;
    let mut plant = Plant::new(cfg.plant_params(&chain)?, cfg.initial_state()?);
    let rig = &cfg.file.rig.name;
    let Started { stop, node, heartbeat, .. } = start(cfg, Role::Plant)?;
    let drive_in = node.inlet::<DriveFrame>(Stream::Drive)?;
    let plant_out = node.outlet::<PlantFrame>(Stream::Plant)?;
    let mut requests = plant_channel::relay(rig, stop.clone()).map_err(PlantServiceError::Relay)?;
    tracing::info!(rig = %rig, mode = ?cfg.file.rig.mode, "plant-sim up: reading {}, publishing {}", drive_in.service(), plant_out.service());
    if cfg.file.rig.mode == ftc_shared::config::Mode::Realtime {
        announce_ready();
        let io = crate::realtime_clock::Io {
            drive_in: &drive_in,
            plant_out: &plant_out,
            requests: &mut requests,
            stop: &stop,
            heartbeat: &heartbeat,
        };
        return crate::realtime_clock::run(cfg, &mut plant, io, tally);
    }
    announce_ready();
    let delay_s = cfg.apply_delay_s();
    let delay_ns = u64::from(cfg.file.drive.apply_delay_us) * 1000;
    // The torque acting before each cycle's own arrives: at first none (as `ftcctl sim`).
    let mut held = DriveInput { tau_nm: VecN::zeros(), brake: false };
    let mut frames = 0u64;
    while !stop.is_set() {
        heartbeat.beat(frames);
        // Requests are taken between drive frames; in lockstep they land at a cycle boundary.
        requests.poll(|r| answer(cfg, &mut plant, r, tally));
        let Some(d) = drive_in.recv_timeout(Duration::from_millis(100), Duration::ZERO)? else { continue };
        match d.kind {
            drive_kind::START => plant_out.send(frame(0, &plant, &VecN::zeros(), false, 0, 0))?,
            drive_kind::APPLY => {
                let drive = DriveInput { tau_nm: VecN::from(d.applied_nm), brake: d.brake != 0 };
                let step = plant
                    .true_disturbance(&drive)
                    .and_then(|phi| plant.step_period(&held, &drive, delay_s, d.period_s).map(|()| phi));
                held = drive;
                match step {
                    Ok(phi) => plant_out.send(frame(d.k + 1, &plant, &phi, false, delay_ns, 0))?,
                    Err(source) => {
                        plant_out.send(frame(d.k + 1, &plant, &VecN::zeros(), true, delay_ns, 0))?;
                        return Err(PlantServiceError::Physics { k: d.k, source });
                    }
                }
            }
            other => tracing::warn!(kind = other, k = d.k, "ignoring a drive frame of unknown kind"),
        }
        frames += 1;
        tally.frames = frames;
    }
    tracing::info!(frames, t_s = plant.state().t, "plant-sim stopping on signal");
    Ok(())
}
