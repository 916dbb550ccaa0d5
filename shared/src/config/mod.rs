//! The rig's configuration: one TOML file (`config/paper-sim.toml` and friends), parsed with serde,
//! unknown keys rejected, every value range-checked with an error that names the file, the key and
//! what is allowed. The robot itself is a URDF named by `rig.urdf`, relative to the config file.

use crate::emulation::drive::{Dac, Encoder};
use crate::emulation::plant::{Brake, Friction, PlantParams, PlantState};
use crate::model::dynamics::VecN;
use crate::model::expression::Signal;
use crate::model::fault::{Fault, FaultSchedule};
use crate::model::robot::Chain;
use crate::model::trajectory::Trajectory;
use serde::{Deserialize, Serialize};

pub mod check;
pub mod control;
pub mod realtime;

pub use check::{Checker, ConfigError, PerJoint};
use std::path::{Path, PathBuf};

/// `[rig]`: what the rig is and how fast it runs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigSection {
    /// Names the iceoryx2 services `ftc/<name>/…`: two rigs on one host never meet.
    pub name: String,
    /// The robot's URDF, relative to this config file.
    pub urdf: PathBuf,
    pub rate_hz: f64,
    pub duration_s: f64,
    /// `lockstep` (deterministic, no sleeping) or `realtime` (wall clock).
    #[serde(default)]
    pub mode: Mode,
}

/// How the cycle is clocked (DESIGN.md, "Modes").
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// The bridge publishes EncoderFrame{k}, waits for the torque, drives the plant exactly one
    /// period and waits for its answer: deterministic and faster than real time.
    #[default]
    Lockstep,
    /// The bridge wakes on the wall clock; the plant integrates continuously.
    Realtime,
}

/// `[[trajectory.joint]]`: one signal per joint.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrajectorySection {
    pub joint: Vec<JointTrajectory>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointTrajectory {
    /// q_d(t) in rad as a sum of terms.
    pub terms: Signal,
}

/// `[plant]`: the true robot's physics beyond the URDF.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantSection {
    #[serde(default = "default_substep")]
    pub substep_s: f64,
    #[serde(default = "zero_per_joint")]
    pub initial_q_rad: PerJoint,
    #[serde(default = "zero_per_joint")]
    pub initial_qd_rad_s: PerJoint,
    /// Eq. 33 Coulomb coefficient.
    #[serde(default = "zero_per_joint")]
    pub friction_coulomb_nm: PerJoint,
    /// Eq. 33 viscous coefficient.
    #[serde(default = "zero_per_joint")]
    pub friction_viscous_nm_s: PerJoint,
    #[serde(default = "default_brake_damping")]
    pub brake_damping_nm_s: f64,
    #[serde(default = "default_brake_lock")]
    pub brake_lock_speed_rad_s: f64,
    #[serde(default)]
    pub fault: Vec<FaultSection>,
}

/// `[[plant.fault]]`: from `onset_s` on, joint `joint` (1-based, as in the paper) receives
/// (1 − ρ(t))τ + f(t).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultSection {
    pub joint: usize,
    pub onset_s: f64,
    #[serde(default)]
    pub rho: Signal,
    #[serde(default)]
    pub f_nm: Signal,
}

/// `[deadline]`: the bridge's deadline monitor (realtime mode).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DeadlineSection {
    /// The torque must arrive within this fraction of the period after the tick.
    #[serde(default = "default_deadline_fraction")]
    pub fraction: f64,
    /// Unanswered cycles the drive holds the last torque before it safe-stops.
    #[serde(default = "default_max_hold")]
    pub max_hold_cycles: u32,
    /// `manual` (explicit resume) or `auto` (after `auto_good_cycles` on-time answers).
    #[serde(default)]
    pub recovery: RecoveryMode,
    #[serde(default = "default_auto_good")]
    pub auto_good_cycles: u32,
    /// Cycles of the bare floor loop timed before the run (0: none).
    #[serde(default = "default_floor_cycles")]
    pub floor_cycles: u32,
    /// Ticks without a fresh plant frame after which the plant counts as lost (safe stop).
    /// Ticks the bridge ran, not wall time: a stall of the machine does not count.
    #[serde(default = "default_lost_cycles")]
    pub plant_lost_cycles: u32,
    /// After a stall of the machine, the cycles within 20× its length, at most this long, are
    /// flagged `stall` and left out of the tracking figures (the arm coasted on a held torque
    /// and the loop settles).
    #[serde(default = "default_stall_settle")]
    pub stall_settle_s: f64,
}

fn default_stall_settle() -> f64 {
    0.25
}

/// 50 periods, 100 ms at 500 Hz: above this VM's common stalls, well below a human's reaction.
fn default_lost_cycles() -> u32 {
    50
}

/// `[safety]`: the bridge's trips (realtime mode); joint and velocity limits come from the URDF.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SafetySection {
    /// Safe stop when |q_ref − q| exceeds this on any joint (rad).
    #[serde(default = "default_following_error")]
    pub following_error_rad: f64,
    /// Trip on the URDF position limits.
    #[serde(default = "yes")]
    pub joint_limits: bool,
    /// Trip on the URDF velocity limits.
    #[serde(default = "yes")]
    pub velocity_limits: bool,
}

impl Default for SafetySection {
    fn default() -> Self {
        SafetySection {
            following_error_rad: default_following_error(),
            joint_limits: true,
            velocity_limits: true,
        }
    }
}

fn default_following_error() -> f64 {
    0.1
}
fn yes() -> bool {
    true
}

/// Leaving safe stop.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RecoveryMode {
    #[default]
    Manual,
    Auto,
}

impl Default for DeadlineSection {
    fn default() -> Self {
        DeadlineSection {
            fraction: default_deadline_fraction(),
            max_hold_cycles: default_max_hold(),
            recovery: RecoveryMode::Manual,
            auto_good_cycles: default_auto_good(),
            floor_cycles: default_floor_cycles(),
            plant_lost_cycles: default_lost_cycles(),
            stall_settle_s: default_stall_settle(),
        }
    }
}

fn default_deadline_fraction() -> f64 {
    0.5
}
fn default_max_hold() -> u32 {
    2
}
fn default_auto_good() -> u32 {
    50
}
fn default_floor_cycles() -> u32 {
    1000
}

/// `[drive]`: the emulated FPGA's encoders and DAC.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DriveSection {
    /// Encoder lines per motor revolution (decoded ×4).
    #[serde(default = "default_lines")]
    pub encoder_lines: u32,
    /// Gear ratio motor:joint per joint.
    #[serde(default = "default_gears")]
    pub gear_ratio: PerJoint,
    /// DAC full scale (V) at code ±32767.
    #[serde(default = "default_volts")]
    pub volts_full_scale: f64,
    /// Drive gain per joint (N·m per V); when omitted, the URDF effort limit is the full scale.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub nm_per_volt: Option<PerJoint>,
    /// The drives' own watchdog (realtime): periods without a drive frame after which they brake.
    #[serde(default = "default_lost_cycles")]
    pub watchdog_cycles: u32,
    /// Lockstep only: each cycle's torque reaches the arm this long after its tick (µs), as a
    /// real controller's latency delays it; the previous torque acts until then. 0 (default):
    /// applied at the tick. Refused in real time, where the delay is what the machine makes it.
    #[serde(default)]
    pub apply_delay_us: u32,
}

impl Default for DriveSection {
    fn default() -> Self {
        DriveSection {
            encoder_lines: default_lines(),
            gear_ratio: default_gears(),
            volts_full_scale: default_volts(),
            nm_per_volt: None,
            watchdog_cycles: default_lost_cycles(),
            apply_delay_us: 0,
        }
    }
}

fn default_lines() -> u32 {
    2048
}
fn default_gears() -> PerJoint {
    PerJoint::Each(vec![120.0, 120.0, 100.0])
}
fn default_volts() -> f64 {
    10.0
}

fn default_substep() -> f64 {
    1e-4
}
fn zero_per_joint() -> PerJoint {
    PerJoint::All(0.0)
}
fn default_brake_damping() -> f64 {
    8000.0
}
fn default_brake_lock() -> f64 {
    0.05
}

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

/// The whole file. Sections other processes own are kept as parsed TOML checked by their owners.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigFile {
    pub rig: RigSection,
    pub trajectory: TrajectorySection,
    pub plant: PlantSection,
    #[serde(default)]
    pub drive: DriveSection,
    #[serde(default)]
    pub deadline: DeadlineSection,
    #[serde(default)]
    pub safety: SafetySection,
    /// Scheduling of the real-time threads (every process reads it).
    #[serde(default)]
    pub realtime: realtime::RealtimeSection,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub controller: Option<control::ControllerSection>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub eso: Option<control::EsoSection>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub law: Option<control::LawSections>,
}

/// A loaded, checked config and where it came from.
#[derive(Clone, Debug, PartialEq)]
pub struct RigConfig {
    pub file: RigFile,
    /// The config file as given (for error messages).
    pub path: PathBuf,
}

/// Rates the loop supports (Hz).
pub const RATE_RANGE_HZ: (f64, f64) = (10.0, 10_000.0);

impl RigConfig {
    /// Reads, parses and checks a config file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let file_name = path.display().to_string();
        let text = std::fs::read_to_string(path)
            .map_err(|e| ConfigError::Read { file: file_name.clone(), reason: e.to_string() })?;
        Self::parse(&text, path)
    }

    /// Parses and checks config text that claims to come from `path`.
    pub fn parse(text: &str, path: &Path) -> Result<Self, ConfigError> {
        let file: RigFile = toml::from_str(text).map_err(|e| ConfigError::Parse {
            file: path.display().to_string(),
            message: e.to_string().trim_end().replace('\n', "\n  "),
        })?;
        let cfg = RigConfig { file, path: path.to_owned() };
        cfg.validate()?;
        Ok(cfg)
    }

    pub fn checker(&self) -> Checker<'_> {
        Checker { file: self.path.to_str().unwrap_or("<config>") }
    }

    /// Every range check that needs no robot model, and those that do.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let c = self.checker();
        let rig = &self.file.rig;
        if rig.name.is_empty()
            || rig.name.len() > 32
            || !rig.name.chars().all(|ch| ch.is_ascii_alphanumeric() || ch == '-' || ch == '_')
        {
            return Err(c.invalid("rig.name", format!("{:?}", rig.name), "1 to 32 of A-Z a-z 0-9 - _"));
        }
        let (lo, hi) = RATE_RANGE_HZ;
        c.require(
            "rig.rate_hz",
            rig.rate_hz,
            rig.rate_hz >= lo && rig.rate_hz <= hi,
            &format!("{lo} ≤ rate ≤ {hi} Hz"),
        )?;
        c.require(
            "rig.duration_s",
            rig.duration_s,
            rig.duration_s > 0.0 && rig.duration_s <= 86_400.0,
            "0 < duration ≤ 86400 s",
        )?;
        self.validate_plant()?;
        let chain = self.chain::<{ crate::JOINTS }>()?;
        self.plant_params(&chain)?;
        self.trajectory::<{ crate::JOINTS }>()?;
        self.initial_state::<{ crate::JOINTS }>()?;
        self.drive(&chain)?;
        self.validate_deadline()?;
        c.positive("safety.following_error_rad", self.file.safety.following_error_rad)?;
        self.validate_realtime()?;
        self.validate_apply_delay()?;
        let f = &self.file;
        // A plant-only file has no controller sections.
        if f.controller.is_some() || f.eso.is_some() || f.law.is_some() {
            self.control_params::<{ crate::JOINTS }>()?;
        }
        Ok(())
    }

    /// `[plant]`'s numbers (the physics are built and checked with the model).
    fn validate_plant(&self) -> Result<(), ConfigError> {
        let c = self.checker();
        let p = &self.file.plant;
        c.require(
            "plant.substep_s",
            p.substep_s,
            p.substep_s > 0.0 && p.substep_s <= 0.01,
            "0 < substep ≤ 0.01 s",
        )?;
        c.positive("plant.brake_damping_nm_s", p.brake_damping_nm_s)?;
        c.require(
            "plant.brake_damping_nm_s",
            p.brake_damping_nm_s,
            p.brake_damping_nm_s * p.substep_s <= 1.0,
            "damping × substep ≤ 1 (else RK4 is unstable under the brake)",
        )?;
        c.positive("plant.brake_lock_speed_rad_s", p.brake_lock_speed_rad_s)?;
        Ok(())
    }

    /// `[deadline]` and the drive's watchdog.
    fn validate_deadline(&self) -> Result<(), ConfigError> {
        let c = self.checker();
        let d = &self.file.deadline;
        c.require(
            "deadline.fraction",
            d.fraction,
            d.fraction > 0.0 && d.fraction < 1.0,
            "0 < fraction < 1 of the period",
        )?;
        if d.max_hold_cycles > 1000 {
            return Err(c.invalid("deadline.max_hold_cycles", d.max_hold_cycles, "0 to 1000"));
        }
        if d.auto_good_cycles == 0 {
            return Err(c.invalid("deadline.auto_good_cycles", 0, "at least 1"));
        }
        for (key, v) in [
            ("deadline.plant_lost_cycles", d.plant_lost_cycles),
            ("drive.watchdog_cycles", self.file.drive.watchdog_cycles),
        ] {
            if !(2..=100_000).contains(&v) {
                return Err(c.invalid(key, v, "2 to 100000 periods"));
            }
        }
        c.require(
            "deadline.stall_settle_s",
            d.stall_settle_s,
            (0.0..=10.0).contains(&d.stall_settle_s),
            "0 to 10 s",
        )?;
        Ok(())
    }

    /// `[drive] apply_delay_us`: lockstep only, below one period.
    fn validate_apply_delay(&self) -> Result<(), ConfigError> {
        let (c, rig) = (self.checker(), &self.file.rig);
        let delay = self.file.drive.apply_delay_us;
        if rig.mode == Mode::Realtime && delay != 0 {
            return Err(c.invalid(
                "drive.apply_delay_us",
                delay,
                "0 in realtime mode (there the delay is what the machine makes it; it is measured as deadline.apply_delay_us)",
            ));
        }
        if f64::from(delay) >= 1e6 / rig.rate_hz {
            return Err(c.invalid(
                "drive.apply_delay_us",
                delay,
                format!("0 ≤ delay < one period ({:.0} µs)", 1e6 / rig.rate_hz),
            ));
        }
        Ok(())
    }

    /// `[realtime]` and its per-process sections.
    fn validate_realtime(&self) -> Result<(), ConfigError> {
        let c = self.checker();
        let rt = &self.file.realtime;
        let priority = |key: &str, p: u8| {
            if p > 99 {
                Err(c.invalid(key, p, "0 (SCHED_OTHER) or 1 to 99"))
            } else {
                Ok(())
            }
        };
        let cpus = |key: &str, cpus: &[usize]| match cpus
            .iter()
            .find(|cpu| **cpu >= crate::platform::realtime::CPU_SETSIZE)
        {
            Some(cpu) => Err(c.invalid(
                key,
                format!("{cpus:?} (CPU {cpu})"),
                format!("CPU numbers 0 to {}", crate::platform::realtime::CPU_SETSIZE - 1),
            )),
            None => Ok(()),
        };
        priority("realtime.fifo_priority", rt.fifo_priority)?;
        cpus("realtime.cpus", &rt.cpus)?;
        for (section, o) in rt.overrides() {
            let Some(o) = o else { continue };
            if let Some(p) = o.fifo_priority {
                priority(&format!("{section}.fifo_priority"), p)?;
            }
            if let Some(list) = &o.cpus {
                cpus(&format!("{section}.cpus"), list)?;
            }
        }
        if f64::from(rt.spin_us) > 1e6 / self.file.rig.rate_hz {
            return Err(c.invalid("realtime.spin_us", rt.spin_us, "at most one period"));
        }
        Ok(())
    }

    /// The controller's parameters, checked; an error names the missing section.
    pub fn control_params<const N: usize>(&self) -> Result<control::ControlParams<N>, ConfigError> {
        let f = &self.file;
        control::resolve(&self.checker(), f.controller.as_ref(), f.eso.as_ref(), f.law.as_ref())
    }

    /// Lockstep's apply delay (s): how long after its tick each cycle's torque reaches the arm.
    pub fn apply_delay_s(&self) -> f64 {
        f64::from(self.file.drive.apply_delay_us) * 1e-6
    }

    /// The URDF path, resolved against the config file's folder.
    pub fn urdf_path(&self) -> PathBuf {
        let u = &self.file.rig.urdf;
        if u.is_absolute() {
            u.clone()
        } else {
            self.path.parent().unwrap_or(Path::new(".")).join(u)
        }
    }

    /// Control period (s).
    pub fn period_s(&self) -> f64 {
        1.0 / self.file.rig.rate_hz
    }

    /// Number of control cycles in the run.
    pub fn cycles(&self) -> u64 {
        (self.file.rig.duration_s * self.file.rig.rate_hz).round() as u64
    }

    /// The robot from the URDF.
    pub fn chain<const N: usize>(&self) -> Result<Chain<N>, ConfigError> {
        Chain::from_urdf_file(&self.urdf_path())
            .map_err(|source| ConfigError::Robot { file: self.path.display().to_string(), source })
    }

    /// q_d(t) per joint.
    pub fn trajectory<const N: usize>(&self) -> Result<Trajectory<N>, ConfigError> {
        let c = self.checker();
        let joints = &self.file.trajectory.joint;
        if joints.len() != N {
            return Err(c.invalid(
                "trajectory.joint",
                format!("{} entries", joints.len()),
                format!("{N} (one per joint)"),
            ));
        }
        for (i, j) in joints.iter().enumerate() {
            if !j.terms.is_finite() {
                return Err(c.invalid(
                    &format!("trajectory.joint[{i}].terms"),
                    "a non-finite number",
                    "finite numbers",
                ));
            }
        }
        Ok(Trajectory { joints: std::array::from_fn(|i| joints[i].terms.clone()) })
    }

    /// Initial plant state.
    pub fn initial_state<const N: usize>(&self) -> Result<PlantState<N>, ConfigError> {
        let c = self.checker();
        let p = &self.file.plant;
        let q = c.per_joint::<N>("plant.initial_q_rad", &p.initial_q_rad, |_| true, "finite")?;
        let qd = c.per_joint::<N>("plant.initial_qd_rad_s", &p.initial_qd_rad_s, |_| true, "finite")?;
        Ok(PlantState { t: 0.0, q, qd })
    }

    /// The fault schedule; refuses a ρ that could reach 1 (MODEL.md, Eq. 4).
    pub fn faults<const N: usize>(&self) -> Result<FaultSchedule, ConfigError> {
        let c = self.checker();
        let mut faults = Vec::new();
        for (i, f) in self.file.plant.fault.iter().enumerate() {
            let key = |k: &str| format!("plant.fault[{i}].{k}");
            if f.joint == 0 || f.joint > N {
                return Err(c.invalid(
                    &key("joint"),
                    f.joint,
                    format!("1 to {N} (joints count from 1, as in the paper)"),
                ));
            }
            c.require(&key("onset_s"), f.onset_s, f.onset_s >= 0.0, "onset ≥ 0 s")?;
            for (name, s) in [("rho", &f.rho), ("f_nm", &f.f_nm)] {
                if !s.is_finite() {
                    return Err(c.invalid(&key(name), "a non-finite number", "finite numbers"));
                }
            }
            faults.push(Fault {
                joint: f.joint - 1,
                onset_s: f.onset_s,
                rho: f.rho.clone(),
                bias_nm: f.f_nm.clone(),
            });
        }
        // ρ summed per joint must stay below 1 at all times.
        for j in 0..N {
            let bound: f64 = faults.iter().filter(|f| f.joint == j).map(|f| f.rho.upper_bound()).sum();
            if bound >= 1.0 {
                return Err(c.invalid(
                    &format!("plant.fault (joint {})", j + 1),
                    format!("ρ reaching up to {bound}"),
                    "ρ(t) < 1 at all times (ρ = 1 is total loss of the actuator, a different fault)",
                ));
            }
        }
        Ok(FaultSchedule { faults })
    }

    /// The plant's physics.
    pub fn plant_params<const N: usize>(&self, chain: &Chain<N>) -> Result<PlantParams<N>, ConfigError> {
        let c = self.checker();
        let p = &self.file.plant;
        let coulomb =
            c.per_joint::<N>("plant.friction_coulomb_nm", &p.friction_coulomb_nm, |v| v >= 0.0, "≥ 0")?;
        let viscous =
            c.per_joint::<N>("plant.friction_viscous_nm_s", &p.friction_viscous_nm_s, |v| v >= 0.0, "≥ 0")?;
        Ok(PlantParams {
            chain: chain.clone(),
            friction: Friction { coulomb_nm: coulomb, viscous_nm_s: viscous },
            faults: self.faults::<N>()?,
            brake: Brake { damping_nm_s: p.brake_damping_nm_s, lock_speed_rad_s: p.brake_lock_speed_rad_s },
            substep_s: p.substep_s,
        })
    }

    /// The encoders and the DAC.
    pub fn drive<const N: usize>(&self, chain: &Chain<N>) -> Result<(Encoder<N>, Dac<N>), ConfigError> {
        let c = self.checker();
        let d = &self.file.drive;
        let lines = d.encoder_lines;
        if lines == 0 || lines > 1 << 20 {
            return Err(c.invalid("drive.encoder_lines", lines, "1 to 1048576"));
        }
        let gears = c.per_joint::<N>("drive.gear_ratio", &d.gear_ratio, |v| v > 0.0, "> 0")?;
        c.positive("drive.volts_full_scale", d.volts_full_scale)?;
        let effort = chain.effort_limits();
        let gain = match &d.nm_per_volt {
            Some(v) => c.per_joint::<N>("drive.nm_per_volt", v, |v| v > 0.0, "> 0")?,
            None => VecN::from_fn(|i, _| effort[i] / d.volts_full_scale),
        };
        Ok((Encoder::new(lines, &gears), Dac::new(&gain, d.volts_full_scale, &effort)))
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
