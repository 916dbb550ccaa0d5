//! `controller-svc`: the controller of an ftc rig as an iceoryx2 service.

use clap::Parser;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser, Debug)]
#[command(name = "controller-svc", version, about = "ESO and sliding-mode controller service of an ftc rig")]
struct Cli {
    /// The rig config (TOML).
    #[arg(long)]
    config: PathBuf,
    /// Rig name (overrides [rig] name).
    #[arg(long)]
    rig: Option<String>,
    /// The law to start with: baseline, s-tsmc1 or s-tsmc2 (overrides [controller] active).
    #[arg(long, value_enum)]
    controller: Option<ftc_shared::config::control::ControlChoice>,
    /// Test rigs only: answer cycle CYCLE MS milliseconds late (repeatable), e.g. 2600:20.
    #[arg(long = "inject-delay", value_name = "CYCLE:MS")]
    inject_delay: Vec<controller_svc::service::process::InjectedDelay>,
    /// Switch law at cycle CYCLE (the first cycle under LAW), bumpless unless `:hard` (repeatable).
    #[arg(long = "switch-at", value_name = "CYCLE:LAW[:hard]")]
    switch_at: Vec<controller_svc::control::hot_swap::ScriptedSwitch>,
    /// Write this service's part of the report (controller.json) into DIR on exit.
    /// Default under systemd: `$STATE_DIRECTORY`.
    #[arg(long, value_name = "DIR")]
    report_dir: Option<PathBuf>,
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
    let cfg = match cli.controller {
        Some(law) => match cfg.edit(|f| f.controller.iter_mut().for_each(|ctl| ctl.active = law)) {
            Ok(cfg) => cfg,
            Err(e) => {
                tracing::error!("{e}");
                return ExitCode::from(2);
            }
        },
        None => cfg,
    };
    let report = match &cli.report_dir {
        Some(dir) => Some(dir.join("controller.json")),
        None => ftc_shared::service::process::state_file("controller.json"),
    };
    let options = controller_svc::service::process::ServiceOptions {
        delays: cli.inject_delay,
        script: cli.switch_at,
        report,
    };
    match controller_svc::service::process::serve(&cfg, &options) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            tracing::error!("controller-svc: {e}");
            ExitCode::FAILURE
        }
    }
}
