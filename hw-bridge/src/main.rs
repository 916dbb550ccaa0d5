//! `hw-bridge`: the emulated NI PXI FPGA drive interface of an ftc rig — the cycle clock, the
//! encoder and DAC registers, and the safe state.

mod books;
mod desk;
mod error;
mod fpga;
mod latch;
mod lockstep;
mod ports;
mod realtime;

use clap::Parser;
use ftc_shared::config::Mode;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser, Debug)]
#[command(name = "hw-bridge", version, about = "Emulated FPGA drive interface and cycle clock of an ftc rig")]
struct Cli {
    /// The rig config (TOML).
    #[arg(long)]
    config: PathBuf,
    /// Rig name (overrides [rig] name).
    #[arg(long)]
    rig: Option<String>,
    /// Write the deadline report (JSON) here at the end of a realtime run. Default under
    /// systemd: `$STATE_DIRECTORY/deadline.json`.
    #[arg(long)]
    report: Option<PathBuf>,
}

fn write_report(
    path: &std::path::Path,
    rep: &ftc_shared::monitor::stats::DeadlineReport,
) -> Result<(), String> {
    let text =
        serde_json::to_string_pretty(rep).map_err(|e| format!("cannot encode the deadline report: {e}"))?;
    std::fs::write(path, text)
        .map_err(|e| format!("cannot write the deadline report {}: {e}", path.display()))
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    ftc_shared::service::process::init_logging();
    let cfg = match ftc_shared::service::process::load_config(&cli.config, cli.rig.as_deref()) {
        Ok(cfg) => cfg,
        Err(e) => {
            tracing::error!("{e}");
            return ExitCode::from(2);
        }
    };
    if cfg.file().rig.mode == Mode::Realtime {
        return match realtime::run(&cfg) {
            Ok(rep) => {
                tracing::info!(
                    cycles = rep.cycles,
                    on_time = rep.on_time,
                    late = rep.late,
                    missed = rep.missed,
                    miss_ratio = rep.miss_ratio,
                    safe_stops = rep.safe_stops,
                    latency_p99_us = rep.latency_us.p99,
                    "hw-bridge: realtime run complete"
                );
                let path =
                    cli.report.clone().or_else(|| ftc_shared::service::process::state_file("deadline.json"));
                match path.as_deref().map(|path| write_report(path, &rep)) {
                    Some(Err(e)) => {
                        tracing::error!("{e}");
                        ExitCode::FAILURE
                    }
                    _ => ExitCode::SUCCESS,
                }
            }
            Err(e) => {
                tracing::error!("hw-bridge: {e}");
                ExitCode::FAILURE
            }
        };
    }
    match lockstep::run(&cfg) {
        Ok(s) => {
            tracing::info!(
                cycles = s.cycles,
                stale_frames = s.stale_frames,
                clamped_cycles = s.clamped_cycles,
                safe_stop = ?s.safe_stop,
                "hw-bridge: run complete"
            );
            ExitCode::SUCCESS
        }
        Err(e) => {
            tracing::error!("hw-bridge: {e}");
            ExitCode::FAILURE
        }
    }
}
