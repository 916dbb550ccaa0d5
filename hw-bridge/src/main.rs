//! `hw-bridge`: the emulated NI PXI FPGA drive interface of an ftc rig — the cycle clock, the
//! encoder and DAC registers, and the safe state.

mod drive_state;
mod lockstep;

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
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    ftc_shared::process::init_logging();
    let cfg = match ftc_shared::process::load_config(&cli.config, cli.rig.as_deref()) {
        Ok(cfg) => cfg,
        Err(e) => {
            tracing::error!("{e}");
            return ExitCode::from(2);
        }
    };
    if cfg.file.rig.mode == Mode::Realtime {
        tracing::error!("realtime mode is not implemented yet; run with mode = \"lockstep\"");
        return ExitCode::from(2);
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
