//! `plant-sim`: the simulated FARA-AT2 arm. `plant-sim --config FILE` runs it as the rig's plant
//! service; `plant-sim dynamics` prints M(q), h(q, q̇) and G(q) from a URDF so anyone can compare
//! ftc's dynamics with another rigid-body library.

mod plant_io;
mod realtime_clock;
mod service;

use clap::{Parser, Subcommand};
use ftc_shared::model::dynamics::VecN;
use ftc_shared::model::robot::Chain;
use ftc_shared::JOINTS;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Parser, Debug)]
#[command(name = "plant-sim", version, about = "The simulated FARA-AT2 arm of an ftc rig")]
#[command(args_conflicts_with_subcommands = true)]
struct Cli {
    /// The rig config (TOML): run as the rig's plant service.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Rig name (overrides [rig] name).
    #[arg(long)]
    rig: Option<String>,
    /// Write this service's part of the report (plant.json) into DIR on exit.
    /// Default under systemd: `$STATE_DIRECTORY`.
    #[arg(long, value_name = "DIR")]
    report_dir: Option<PathBuf>,
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Print the mass matrix, bias C(q,q̇)q̇ + G(q) and gravity G(q) as one JSON object; with
    /// --tau also q̈ by the plant's path (CRBA + Cholesky, `qdd`) and by the articulated-body
    /// algorithm (`qdd_aba`), every number in its shortest exact decimal.
    Dynamics {
        /// The robot's URDF.
        #[arg(long)]
        urdf: PathBuf,
        /// Joint angles (rad), comma-separated: --q -0.5,0.1,0 or --q=-0.5,0.1,0.
        #[arg(long, allow_hyphen_values = true, value_parser = parse_vector)]
        q: Values,
        /// Joint velocities (rad/s), comma-separated; zero when omitted.
        #[arg(long, allow_hyphen_values = true, value_parser = parse_vector)]
        qd: Option<Values>,
        /// Joint torques (N·m), comma-separated: adds the forward dynamics.
        #[arg(long, allow_hyphen_values = true, value_parser = parse_vector)]
        tau: Option<Values>,
    },
}

/// A comma-separated list of numbers on the command line.
#[derive(Clone, Debug)]
struct Values(Vec<f64>);

fn parse_vector(s: &str) -> Result<Values, String> {
    s.split(',')
        .map(|x| {
            let x = x.trim();
            match x.parse::<f64>() {
                Ok(v) if v.is_finite() => Ok(v),
                _ => Err(format!("`{x}` is not a finite number")),
            }
        })
        .collect::<Result<Vec<f64>, String>>()
        .map(Values)
}

fn joint_vector(name: &str, v: &[f64]) -> Result<VecN<JOINTS>, String> {
    if v.len() == JOINTS {
        Ok(VecN::from_column_slice(v))
    } else {
        Err(format!("--{name} has {} values; the robot has {JOINTS} joints", v.len()))
    }
}

fn dynamics(urdf: &Path, q: &[f64], qd: Option<&[f64]>, tau: Option<&[f64]>) -> Result<String, String> {
    let chain = Chain::<JOINTS>::from_urdf_file(urdf).map_err(|e| e.to_string())?;
    let q = joint_vector("q", q)?;
    let qd = match qd {
        Some(v) => joint_vector("qd", v)?,
        None => VecN::zeros(),
    };
    let (m, h) = chain.mass_and_bias(&q, &qd);
    let g = chain.gravity_torque(&q);
    let rows: Vec<Vec<f64>> = (0..JOINTS).map(|i| m.row(i).iter().copied().collect()).collect();
    let mut out = serde_json::json!({
        "urdf": urdf.display().to_string(),
        "q": q.as_slice(),
        "qd": qd.as_slice(),
        "mass_matrix": rows,
        "bias": h.as_slice(),
        "gravity": g.as_slice(),
    });
    if let Some(tau) = tau {
        let tau = joint_vector("tau", tau)?;
        let qdd = chain.forward_dynamics(&q, &qd, &tau).map_err(|e| e.to_string())?;
        let qdd_aba = chain.forward_dynamics_aba(&q, &qd, &tau).map_err(|e| e.to_string())?;
        out["tau"] = serde_json::json!(tau.as_slice());
        out["qdd"] = serde_json::json!(qdd.as_slice());
        out["qdd_aba"] = serde_json::json!(qdd_aba.as_slice());
    }
    serde_json::to_string_pretty(&out).map_err(|e| e.to_string())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match (&cli.command, &cli.config) {
        (Some(Command::Dynamics { urdf, q, qd, tau }), _) => {
            let values = |v: &Option<Values>| v.as_ref().map(|v| v.0.clone());
            dynamics(urdf, &q.0, values(qd).as_deref(), values(tau).as_deref())
        }
        (None, Some(config)) => {
            ftc_shared::service::process::init_logging();
            // A bad config exits 2, like the other services; a failure while running exits 1.
            let cfg = match ftc_shared::service::process::load_config(config, cli.rig.as_deref()) {
                Ok(cfg) => cfg,
                Err(e) => {
                    tracing::error!("plant-sim: {e}");
                    return ExitCode::from(2);
                }
            };
            let report = match &cli.report_dir {
                Some(dir) => Some(dir.join("plant.json")),
                None => ftc_shared::service::process::state_file("plant.json"),
            };
            return match service::serve(&cfg, report.as_deref()) {
                Ok(()) => ExitCode::SUCCESS,
                Err(e) => {
                    tracing::error!("plant-sim: {e}");
                    ExitCode::FAILURE
                }
            };
        }
        (None, None) => {
            Err("give --config FILE to run the plant service, or a subcommand (see --help)".into())
        }
    };
    match result {
        Ok(text) => {
            println!("{text}");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("plant-sim: {e}");
            ExitCode::FAILURE
        }
    }
}
