//! The plant as a service. Lockstep: it answers each `DriveFrame{k}` by integrating one period
//! — the previous torque for `[drive] apply_delay_us`, then this one — and publishing
//! `PlantFrame{k+1}`; `START` asks for the initial state.
//! Realtime: the plant runs on the rig's clock (`realtime_clock`): its time at tick k is k·T, it
//! applies each drive frame's torque at the instant the frame arrives, and it publishes the state
//! at t_(k+1) before that tick, so the bridge latches the arm's state at its tick exactly. It also
//! publishes the true lumped disturbance, for telemetry only.

use crate::plant_io::{answer, PlantServiceError, Tally};
use ftc_shared::config::RigConfig;
use ftc_shared::emulation::plant::{DriveInput, Plant};
use ftc_shared::ipc::frames::{drive_kind, DriveFrame, PlantFrame};
use ftc_shared::ipc::plant as plant_channel;
use ftc_shared::ipc::stream::Stream;
use ftc_shared::model::dynamics::VecN;
use ftc_shared::service::process::{announce_ready, start, Role, Started};
use std::time::Duration;

/// Runs until SIGTERM / SIGINT; writes its part of the report (`plant.json`) to `report` on exit.
pub fn serve(cfg: &RigConfig, report: Option<&std::path::Path>) -> Result<(), PlantServiceError> {
    let mut tally = Tally::default();
    let result = run(cfg, &mut tally);
    if let Some(path) = report {
        let part = serde_json::json!({
            "rig": cfg.file().rig.name,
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
        ftc_shared::service::process::write_part(path, part);
    }
    result
}

fn run(cfg: &RigConfig, tally: &mut Tally) -> Result<(), PlantServiceError> {
    let mut plant = Plant::new(cfg.plant_params().clone(), cfg.initial_state());
    let rig = &cfg.file().rig.name;
    let Started { stop, node, heartbeat, .. } = start(cfg, Role::Plant)?;
    let drive_in = node.inlet::<DriveFrame>(Stream::Drive)?;
    let plant_out = node.outlet::<PlantFrame>(Stream::Plant)?;
    let mut requests = plant_channel::relay(rig, stop.clone()).map_err(PlantServiceError::Relay)?;
    tracing::info!(rig = %rig, mode = ?cfg.file().rig.mode, "plant-sim up: reading {}, publishing {}", drive_in.service(), plant_out.service());
    if cfg.file().rig.mode == ftc_shared::config::Mode::Realtime {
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
    let poll = cfg.file().realtime.poll(ftc_shared::config::Role::Plant);
    let delay_ns = u64::from(cfg.file().drive.apply_delay_us) * 1000;
    // The torque acting before each cycle's own arrives: at first none (as `ftcctl sim`).
    let mut held = DriveInput { tau_nm: VecN::zeros(), brake: false };
    let mut frames = 0u64;
    while !stop.is_set() {
        heartbeat.beat(frames);
        // Requests are taken between drive frames; in lockstep they land at a cycle boundary.
        requests.poll(|r| answer(cfg, &mut plant, r, tally));
        let Some(d) = drive_in.recv_timeout(Duration::from_millis(100), poll)? else { continue };
        match d.kind {
            drive_kind::START => {
                plant_out.send(PlantFrame::of_plant(0, &plant, &VecN::zeros(), false, 0, 0))?
            }
            drive_kind::APPLY => {
                let drive = DriveInput { tau_nm: VecN::from(d.applied_nm), brake: d.brake != 0 };
                let step = plant
                    .true_disturbance(&drive)
                    .and_then(|phi| plant.step_period(&held, &drive, delay_s, d.period_s).map(|()| phi));
                held = drive;
                match step {
                    Ok(phi) => {
                        plant_out.send(PlantFrame::of_plant(d.k + 1, &plant, &phi, false, delay_ns, 0))?
                    }
                    Err(source) => {
                        plant_out.send(PlantFrame::of_plant(
                            d.k + 1,
                            &plant,
                            &VecN::zeros(),
                            true,
                            delay_ns,
                            0,
                        ))?;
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
