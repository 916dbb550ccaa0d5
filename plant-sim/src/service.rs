//! The plant as a service. Lockstep: it answers each `DriveFrame{k}` by integrating one period
//! with that torque held and publishing `PlantFrame{k+1}`; `START` asks for the initial state.
//! Realtime: it integrates against the wall clock in sub-steps with the newest drive torque held
//! (zero-order hold) and publishes its state twice per period. It also publishes the true lumped
//! disturbance, for telemetry only.

use ftc_shared::channel::Relay;
use ftc_shared::clock::monotonic_ns;
use ftc_shared::config::{ConfigError, RigConfig};
use ftc_shared::dynamics::VecN;
use ftc_shared::frames::{drive_kind, DriveFrame, PlantFrame};
use ftc_shared::ipc::{IpcError, Stream};
use ftc_shared::plant::{DriveInput, Plant, PlantError};
use ftc_shared::plant_channel::{self, code, request, PlantRequest, PlantResponse};
use ftc_shared::process::{announce_ready, start, StartError, Started, StopFlag};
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

fn frame(k: u64, plant: &Plant<JOINTS>, phi_prev: &VecN<JOINTS>, fault: bool) -> PlantFrame {
    let s = plant.state();
    PlantFrame {
        k,
        t_sent_ns: monotonic_ns(),
        t_s: s.t,
        q: s.q.into(),
        qd: s.qd.into(),
        phi_prev: (*phi_prev).into(),
        locked: u32::from(plant.is_locked()),
        fault: u32::from(fault),
    }
}

/// One fault request (test rigs): inject from now on, clear, or list.
fn answer(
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
struct Tally {
    frames: u64,
    faults_injected: u64,
    faults_cleared: u64,
    watchdog_trips: u64,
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
    let Started { stop, node, heartbeat, .. } = start(cfg, "plant")?;
    let drive_in = node.inlet::<DriveFrame>(Stream::Drive)?;
    let plant_out = node.outlet::<PlantFrame>(Stream::Plant)?;
    let mut requests = plant_channel::relay(rig, stop.clone()).map_err(PlantServiceError::Relay)?;
    tracing::info!(rig = %rig, mode = ?cfg.file.rig.mode, "plant-sim up: reading {}, publishing {}", drive_in.service(), plant_out.service());
    if cfg.file.rig.mode == ftc_shared::config::Mode::Realtime {
        announce_ready();
        let io = Io {
            drive_in: &drive_in,
            plant_out: &plant_out,
            requests: &mut requests,
            stop: &stop,
            heartbeat: &heartbeat,
        };
        return realtime(cfg, &mut plant, io, tally);
    }
    announce_ready();
    let mut frames = 0u64;
    while !stop.is_set() {
        heartbeat.beat(frames);
        // Requests are taken between drive frames; in lockstep they land at a cycle boundary.
        requests.poll(|r| answer(cfg, &mut plant, r, tally));
        let Some(d) = drive_in.recv_timeout(Duration::from_millis(100), Duration::ZERO)? else { continue };
        match d.kind {
            drive_kind::START => plant_out.send(frame(0, &plant, &VecN::zeros(), false))?,
            drive_kind::APPLY => {
                let drive = DriveInput { tau_nm: VecN::from(d.applied_nm), brake: d.brake != 0 };
                let step = plant
                    .true_disturbance(&drive)
                    .and_then(|phi| plant.step(&drive, d.period_s).map(|()| phi));
                match step {
                    Ok(phi) => plant_out.send(frame(d.k + 1, &plant, &phi, false))?,
                    Err(source) => {
                        plant_out.send(frame(d.k + 1, &plant, &VecN::zeros(), true))?;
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

/// The plant's ports, its stop flag and its heartbeat.
struct Io<'a> {
    drive_in: &'a ftc_shared::ipc::Inlet<DriveFrame>,
    plant_out: &'a ftc_shared::ipc::Outlet<PlantFrame>,
    requests: &'a mut Relay<PlantRequest, PlantResponse>,
    stop: &'a StopFlag,
    heartbeat: &'a ftc_shared::notify::Heartbeat,
}

/// The wall-clock plant: integrate from the last update to now with the held drive, switch to a
/// new drive frame when one comes, publish every half period.
fn realtime(
    cfg: &RigConfig,
    plant: &mut Plant<JOINTS>,
    io: Io<'_>,
    tally: &mut Tally,
) -> Result<(), PlantServiceError> {
    let Io { drive_in, plant_out, requests, stop, heartbeat } = io;
    let publish_ns = (0.5e9 / cfg.file.rig.rate_hz) as u64;
    // Powered up with the brakes applied, like a real arm, until the bridge drives it.
    let mut held = DriveInput { tau_nm: VecN::zeros(), brake: true };
    let (mut k, mut phi) = (0u64, VecN::zeros());
    let mut last = monotonic_ns();
    let mut next_publish = last;
    // The drive's own watchdog: when drive frames stop (the bridge died), brake.
    let watchdog_ns = u64::from(cfg.file.drive.watchdog_cycles) * (1e9 / cfg.file.rig.rate_hz) as u64;
    let (mut last_drive, mut watchdog_tripped) = (None::<u64>, false);
    while !stop.is_set() {
        heartbeat.beat(k);
        let incoming = drive_in.recv_until(next_publish, Duration::from_micros(100))?;
        let now = monotonic_ns();
        let dt = (now - last) as f64 / 1e9;
        if dt > 0.0 {
            let step = plant.true_disturbance(&held).and_then(|p| plant.step(&held, dt).map(|()| p));
            match step {
                Ok(p) => phi = p,
                Err(source) => {
                    plant_out.send(frame(k, plant, &phi, true))?;
                    return Err(PlantServiceError::Physics { k, source });
                }
            }
            last = now;
        }
        if let Some(d) = incoming.filter(|d| d.kind == drive_kind::APPLY) {
            held = DriveInput { tau_nm: VecN::from(d.applied_nm), brake: d.brake != 0 };
            k = d.k + 1;
            last_drive = Some(now);
            if watchdog_tripped {
                watchdog_tripped = false;
                tracing::info!(k = d.k, "drive frames again: the bridge drives the arm");
            }
        } else if last_drive.is_some_and(|t| now.saturating_sub(t) > watchdog_ns) && !watchdog_tripped {
            watchdog_tripped = true;
            tally.watchdog_trips += 1;
            held = DriveInput { tau_nm: VecN::zeros(), brake: true };
            tracing::warn!(
                last_k = k,
                "no drive frame for {} ms: brake applied, torque zero (drive watchdog; is hw-bridge alive?)",
                watchdog_ns / 1_000_000
            );
        }
        if now >= next_publish {
            plant_out.send(frame(k, plant, &phi, false))?;
            next_publish = (next_publish + publish_ns).max(now);
            requests.poll(|r| answer(cfg, plant, r, tally));
            tally.frames += 1;
        }
    }
    tracing::info!(t_s = plant.state().t, "plant-sim stopping on signal");
    Ok(())
}
