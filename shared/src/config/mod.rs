//! The rig's configuration: one TOML file (`config/paper-sim.toml` and friends), parsed with serde,
//! unknown keys rejected, every value range-checked with an error that names the file, the key and
//! what is allowed. The robot itself is a URDF named by `rig.urdf`, relative to the config file.
//!
//! A file is parsed and checked once, into a [`RigConfig`]: the file as read and what it resolves
//! to (the robot read from its URDF, the plant, the drive, the trajectory, the controller's
//! parameters). Its fields are private: a change — a command-line override — goes through
//! [`RigConfig::edit`], which checks the changed file again.

use crate::emulation::drive::{Dac, Encoder};
use crate::emulation::plant::{PlantParams, PlantState};
use crate::model::fault::FaultSchedule;
use crate::model::robot::Chain;
use crate::model::trajectory::Trajectory;
use crate::JOINTS;
use std::path::{Path, PathBuf};

pub mod check;
pub mod choice;
pub mod control;
pub mod realtime;
pub mod sections;
pub mod supervisor;

pub use check::{Checker, ConfigError, PerJoint};
pub use sections::{
    DeadlineSection, DriveSection, FaultSection, JointTrajectory, Mode, PlantSection, RecoveryMode, RigFile,
    RigSection, SafetySection, TrajectorySection, RATE_RANGE_HZ,
};

/// The three processes of a rig.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Role {
    Bridge,
    Controller,
    Plant,
}

impl Role {
    /// The short name in node and section names (`ftc-<rig>-bridge`, `[realtime.bridge]`).
    pub fn as_str(self) -> &'static str {
        match self {
            Role::Bridge => "bridge",
            Role::Controller => "controller",
            Role::Plant => "plant",
        }
    }

    /// The executable.
    pub fn process(self) -> &'static str {
        match self {
            Role::Bridge => "hw-bridge",
            Role::Controller => "controller-svc",
            Role::Plant => "plant-sim",
        }
    }
}

/// A loaded, checked config: the file, where it came from, and what it resolves to.
#[derive(Clone, Debug)]
pub struct RigConfig {
    file: RigFile,
    /// The config file as given (for error messages and the URDF's folder).
    path: PathBuf,
    resolved: Resolved,
}

/// What a checked file resolves to, built once at load.
#[derive(Clone, Debug)]
struct Resolved {
    chain: Chain<JOINTS>,
    plant: PlantParams<JOINTS>,
    initial: PlantState<JOINTS>,
    trajectory: Trajectory<JOINTS>,
    encoder: Encoder<JOINTS>,
    dac: Dac<JOINTS>,
    /// `None` for a plant-only file (no `[controller]`, `[eso]`, `[law]`).
    control: Option<control::ControlParams<JOINTS>>,
}

impl PartialEq for RigConfig {
    /// Two configs are equal when their files and paths are: the rest follows from them.
    fn eq(&self, other: &Self) -> bool {
        self.file == other.file && self.path == other.path
    }
}

impl RigConfig {
    /// Reads, parses and checks a config file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let file_name = path.display().to_string();
        let text = std::fs::read_to_string(path)
            .map_err(|e| ConfigError::Read { file: file_name.clone(), reason: e.to_string() })?;
        Self::parse(&text, path)
    }

    /// Reads and parses a config file, makes `change` to it, then checks it: an override (the
    /// command line's) that a file needs to be valid — `--thresholds` for a supervised rig.
    pub fn load_edited(path: &Path, change: impl FnOnce(&mut RigFile)) -> Result<Self, ConfigError> {
        let file_name = path.display().to_string();
        let text = std::fs::read_to_string(path)
            .map_err(|e| ConfigError::Read { file: file_name.clone(), reason: e.to_string() })?;
        let mut file = Self::parse_file(&text, path)?;
        change(&mut file);
        Self::resolve(file, path.to_owned(), None)
    }

    fn parse_file(text: &str, path: &Path) -> Result<RigFile, ConfigError> {
        toml::from_str(text).map_err(|e| ConfigError::Parse {
            file: path.display().to_string(),
            message: e.to_string().trim_end().replace('\n', "\n  "),
        })
    }

    /// Parses and checks config text that claims to come from `path`.
    pub fn parse(text: &str, path: &Path) -> Result<Self, ConfigError> {
        let file = Self::parse_file(text, path)?;
        Self::resolve(file, path.to_owned(), None)
    }

    /// This config with `change` made to its file, checked again; the URDF is read again only
    /// when `change` names another one.
    pub fn edit(&self, change: impl FnOnce(&mut RigFile)) -> Result<Self, ConfigError> {
        let mut file = self.file.clone();
        change(&mut file);
        let chain = (file.rig.urdf == self.file.rig.urdf).then(|| self.resolved.chain.clone());
        Self::resolve(file, self.path.clone(), chain)
    }

    /// Checks every section and resolves it, in the file's order.
    fn resolve(file: RigFile, path: PathBuf, chain: Option<Chain<JOINTS>>) -> Result<Self, ConfigError> {
        let file_name = path.display().to_string();
        let c = Checker { file: &file_name };
        file.rig.check(&c)?;
        let chain = match chain {
            Some(chain) => chain,
            None => Chain::from_urdf_file(&urdf_path(&path, &file.rig))
                .map_err(|source| ConfigError::Robot { file: file_name.clone(), source })?,
        };
        let (plant, initial) = file.plant.resolve(&c, &chain)?;
        let trajectory = file.trajectory.resolve(&c)?;
        let (encoder, dac) = file.drive.resolve(&c, &file.rig, &chain)?;
        file.deadline.check(&c)?;
        file.safety.check(&c)?;
        file.realtime.check(&c, file.rig.rate_hz)?;
        let control = match (&file.controller, &file.eso, &file.law) {
            (None, None, None) => None,
            (controller, eso, law) => Some(control::resolve(
                &c,
                control::Sections {
                    controller: controller.as_ref(),
                    eso: eso.as_ref(),
                    law: law.as_ref(),
                    supervisor: &file.supervisor,
                    rate_hz: file.rig.rate_hz,
                },
            )?),
        };
        let resolved = Resolved { chain, plant, initial, trajectory, encoder, dac, control };
        Ok(RigConfig { file, path, resolved })
    }

    /// The file as read (and edited).
    pub fn file(&self) -> &RigFile {
        &self.file
    }

    /// `[rig]`.
    pub fn rig(&self) -> &RigSection {
        &self.file.rig
    }

    /// The config file as given.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Range checks that name this config's file.
    pub fn checker(&self) -> Checker<'_> {
        Checker { file: self.path.to_str().unwrap_or("<config>") }
    }

    /// The controller's parameters; an error names the missing section (a plant-only file).
    pub fn control_params(&self) -> Result<&control::ControlParams<JOINTS>, ConfigError> {
        let missing = |s: &str| {
            self.checker().invalid(s, "missing", format!("a [{s}] section (see config/paper-sim.toml)"))
        };
        self.resolved.control.as_ref().ok_or_else(|| missing("controller"))
    }

    /// The robot from the URDF.
    pub fn chain(&self) -> &Chain<JOINTS> {
        &self.resolved.chain
    }

    /// The plant's physics.
    pub fn plant_params(&self) -> &PlantParams<JOINTS> {
        &self.resolved.plant
    }

    /// The initial plant state.
    pub fn initial_state(&self) -> PlantState<JOINTS> {
        self.resolved.initial
    }

    /// The fault schedule (MODEL.md, Eq. 4).
    pub fn faults(&self) -> &FaultSchedule {
        &self.resolved.plant.faults
    }

    /// q_d(t) per joint.
    pub fn trajectory(&self) -> &Trajectory<JOINTS> {
        &self.resolved.trajectory
    }

    /// The drive's encoders and DAC (both small `Copy` values).
    pub fn drive(&self) -> (Encoder<JOINTS>, Dac<JOINTS>) {
        (self.resolved.encoder, self.resolved.dac)
    }

    /// Lockstep's apply delay (s): how long after its tick each cycle's torque reaches the arm.
    pub fn apply_delay_s(&self) -> f64 {
        f64::from(self.file.drive.apply_delay_us) * 1e-6
    }

    /// The URDF path, resolved against the config file's folder.
    pub fn urdf_path(&self) -> PathBuf {
        urdf_path(&self.path, &self.file.rig)
    }

    /// Control period (s).
    pub fn period_s(&self) -> f64 {
        1.0 / self.file.rig.rate_hz
    }

    /// Control period (ns), as the real-time clocks count it.
    pub fn period_ns(&self) -> u64 {
        (1e9 / self.file.rig.rate_hz).round() as u64
    }

    /// Number of control cycles in the run.
    pub fn cycles(&self) -> u64 {
        (self.file.rig.duration_s * self.file.rig.rate_hz).round() as u64
    }

    /// The resolved config as TOML, with the URDF named as `urdf` (for a run folder that holds a
    /// copy of it): the run can be repeated from its folder.
    pub fn to_toml(&self, urdf: &Path) -> Result<String, ConfigError> {
        let mut file = self.file.clone();
        file.rig.urdf = urdf.to_owned();
        toml::to_string_pretty(&file).map_err(|e| ConfigError::Parse {
            file: self.path.display().to_string(),
            message: format!("cannot write back: {e}"),
        })
    }
}

/// `rig.urdf` against the folder of the config file at `config`.
fn urdf_path(config: &Path, rig: &RigSection) -> PathBuf {
    if rig.urdf.is_absolute() {
        rig.urdf.clone()
    } else {
        config.parent().unwrap_or(Path::new(".")).join(&rig.urdf)
    }
}
