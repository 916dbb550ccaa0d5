//! What both clocks of the plant share: its frames, its answers to fault requests (test rigs),
//! its tally for the report, and why it stops.

use ftc_shared::config::{ConfigError, RigConfig};
use ftc_shared::emulation::plant::{Plant, PlantError};
use ftc_shared::ipc::plant::{self as plant_channel, code, request, PlantRequest, PlantResponse};
use ftc_shared::ipc::IpcError;
use ftc_shared::service::process::StartError;
use ftc_shared::JOINTS;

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

/// One fault request (test rigs): inject from now on, clear, or list.
pub fn answer(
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
pub struct Tally {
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
