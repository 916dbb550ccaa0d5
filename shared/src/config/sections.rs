//! The config file's sections as serde reads them, each with its one set of defaults and the
//! checks that turn it into what the rig runs on (`resolve`) or refuse it with an error naming the
//! key. `RigConfig` (in `mod.rs`) calls them once, at load.

use super::check::{Checker, ConfigError, PerJoint};
use super::{control, realtime, supervisor};
use crate::emulation::drive::{Dac, Encoder};
use crate::emulation::plant::{Brake, Friction, PlantParams, PlantState};
use crate::model::dynamics::VecN;
use crate::model::expression::Signal;
use crate::model::fault::{Fault, FaultSchedule};
use crate::model::robot::Chain;
use crate::model::trajectory::Trajectory;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// Rates the loop supports (Hz).
pub const RATE_RANGE_HZ: (f64, f64) = (10.0, 10_000.0);

/// The whole file.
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
    /// The controller's sections; a plant-only file has none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub controller: Option<control::ControllerSection>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub eso: Option<control::EsoSection>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub law: Option<control::LawSections>,
    /// The fault supervisor's policy (used when `[controller] active = "supervisor"`).
    #[serde(default)]
    pub supervisor: supervisor::SupervisorSection,
}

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
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// The bridge publishes EncoderFrame{k}, waits for the torque, drives the plant exactly one
    /// period and waits for its answer: deterministic and faster than real time.
    #[default]
    Lockstep,
    /// The bridge wakes on the wall clock; the plant integrates continuously.
    Realtime,
}

impl RigSection {
    pub fn check(&self, c: &Checker<'_>) -> Result<(), ConfigError> {
        if self.name.is_empty()
            || self.name.len() > 32
            || !self.name.chars().all(|ch| ch.is_ascii_alphanumeric() || ch == '-' || ch == '_')
        {
            return Err(c.invalid("rig.name", format!("{:?}", self.name), "1 to 32 of A-Z a-z 0-9 - _"));
        }
        let (lo, hi) = RATE_RANGE_HZ;
        c.require(
            "rig.rate_hz",
            self.rate_hz,
            self.rate_hz >= lo && self.rate_hz <= hi,
            &format!("{lo} ≤ rate ≤ {hi} Hz"),
        )?;
        c.require(
            "rig.duration_s",
            self.duration_s,
            self.duration_s > 0.0 && self.duration_s <= 86_400.0,
            "0 < duration ≤ 86400 s",
        )
    }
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

impl TrajectorySection {
    /// q_d(t) per joint.
    pub fn resolve<const N: usize>(&self, c: &Checker<'_>) -> Result<Trajectory<N>, ConfigError> {
        if self.joint.len() != N {
            return Err(c.invalid(
                "trajectory.joint",
                format!("{} entries", self.joint.len()),
                format!("{N} (one per joint)"),
            ));
        }
        for (i, j) in self.joint.iter().enumerate() {
            if !j.terms.is_finite() {
                return Err(c.invalid(
                    &format!("trajectory.joint[{i}].terms"),
                    "a non-finite number",
                    "finite numbers",
                ));
            }
        }
        Ok(Trajectory { joints: std::array::from_fn(|i| self.joint[i].terms.clone()) })
    }
}

/// `[plant]`: the true robot's physics beyond the URDF.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PlantSection {
    pub substep_s: f64,
    pub initial_q_rad: PerJoint,
    pub initial_qd_rad_s: PerJoint,
    /// Eq. 33 Coulomb coefficient.
    pub friction_coulomb_nm: PerJoint,
    /// Eq. 33 viscous coefficient.
    pub friction_viscous_nm_s: PerJoint,
    pub brake_damping_nm_s: f64,
    pub brake_lock_speed_rad_s: f64,
    pub fault: Vec<FaultSection>,
}

impl Default for PlantSection {
    fn default() -> Self {
        PlantSection {
            substep_s: 1e-4,
            initial_q_rad: PerJoint::All(0.0),
            initial_qd_rad_s: PerJoint::All(0.0),
            friction_coulomb_nm: PerJoint::All(0.0),
            friction_viscous_nm_s: PerJoint::All(0.0),
            brake_damping_nm_s: 8000.0,
            brake_lock_speed_rad_s: 0.05,
            fault: Vec::new(),
        }
    }
}

/// `[[plant.fault]]`: from `onset_s` on, joint `joint` (1-based, as in the paper) receives
/// (1 − ρ(t))τ + f(t).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultSection {
    pub joint: usize,
    pub onset_s: f64,
    /// The fault ends at this time (s); absent, it lasts to the end of the run.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub until_s: Option<f64>,
    #[serde(default)]
    pub rho: Signal,
    #[serde(default)]
    pub f_nm: Signal,
}

impl PlantSection {
    /// The plant's physics on `chain` and its initial state.
    pub fn resolve<const N: usize>(
        &self,
        c: &Checker<'_>,
        chain: &Chain<N>,
    ) -> Result<(PlantParams<N>, PlantState<N>), ConfigError> {
        c.require(
            "plant.substep_s",
            self.substep_s,
            self.substep_s > 0.0 && self.substep_s <= 0.01,
            "0 < substep ≤ 0.01 s",
        )?;
        c.positive("plant.brake_damping_nm_s", self.brake_damping_nm_s)?;
        c.require(
            "plant.brake_damping_nm_s",
            self.brake_damping_nm_s,
            self.brake_damping_nm_s * self.substep_s <= 1.0,
            "damping × substep ≤ 1 (else RK4 is unstable under the brake)",
        )?;
        c.positive("plant.brake_lock_speed_rad_s", self.brake_lock_speed_rad_s)?;
        let coulomb =
            c.per_joint::<N>("plant.friction_coulomb_nm", &self.friction_coulomb_nm, |v| v >= 0.0, "≥ 0")?;
        let viscous = c.per_joint::<N>(
            "plant.friction_viscous_nm_s",
            &self.friction_viscous_nm_s,
            |v| v >= 0.0,
            "≥ 0",
        )?;
        let params = PlantParams {
            chain: chain.clone(),
            friction: Friction { coulomb_nm: coulomb, viscous_nm_s: viscous },
            faults: faults::<N>(c, &self.fault)?,
            brake: Brake {
                damping_nm_s: self.brake_damping_nm_s,
                lock_speed_rad_s: self.brake_lock_speed_rad_s,
            },
            substep_s: self.substep_s,
        };
        let q = c.per_joint::<N>("plant.initial_q_rad", &self.initial_q_rad, |_| true, "finite")?;
        let qd = c.per_joint::<N>("plant.initial_qd_rad_s", &self.initial_qd_rad_s, |_| true, "finite")?;
        Ok((params, PlantState { t: 0.0, q, qd }))
    }
}

/// The fault schedule of `[[plant.fault]]`; refuses a ρ that could reach 1 (MODEL.md, Eq. 4).
pub fn faults<const N: usize>(
    c: &Checker<'_>,
    sections: &[FaultSection],
) -> Result<FaultSchedule, ConfigError> {
    let mut faults = Vec::new();
    for (i, f) in sections.iter().enumerate() {
        let key = |k: &str| format!("plant.fault[{i}].{k}");
        if f.joint == 0 || f.joint > N {
            return Err(c.invalid(
                &key("joint"),
                f.joint,
                format!("1 to {N} (joints count from 1, as in the paper)"),
            ));
        }
        c.require(&key("onset_s"), f.onset_s, f.onset_s >= 0.0, "onset ≥ 0 s")?;
        if let Some(u) = f.until_s {
            c.require(&key("until_s"), u, u > f.onset_s, "the end after the onset")?;
        }
        for (name, s) in [("rho", &f.rho), ("f_nm", &f.f_nm)] {
            if !s.is_finite() {
                return Err(c.invalid(&key(name), "a non-finite number", "finite numbers"));
            }
        }
        faults.push(Fault {
            joint: f.joint - 1,
            onset_s: f.onset_s,
            until_s: f.until_s,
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

/// `[deadline]`: the bridge's deadline monitor (realtime mode).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DeadlineSection {
    /// The torque must arrive within this fraction of the period after the tick.
    pub fraction: f64,
    /// Unanswered cycles the drive holds the last torque before it safe-stops.
    pub max_hold_cycles: u32,
    /// `manual` (explicit resume) or `auto` (after `auto_good_cycles` on-time answers).
    pub recovery: RecoveryMode,
    pub auto_good_cycles: u32,
    /// Cycles of the bare floor loop timed before the run (0: none).
    pub floor_cycles: u32,
    /// Ticks without a fresh plant frame after which the plant counts as lost (safe stop).
    /// Ticks the bridge ran, not wall time: a stall of the machine does not count.
    pub plant_lost_cycles: u32,
    /// After a stall of the machine, the cycles within 20× its length, at most this long, are
    /// flagged `stall` and left out of the tracking figures (the arm coasted on a held torque
    /// and the loop settles).
    pub stall_settle_s: f64,
}

/// 50 periods, 100 ms at 500 Hz: above this VM's common stalls, well below a human's reaction.
const LOST_CYCLES: u32 = 50;

impl Default for DeadlineSection {
    fn default() -> Self {
        DeadlineSection {
            fraction: 0.5,
            max_hold_cycles: 2,
            recovery: RecoveryMode::Manual,
            auto_good_cycles: 50,
            floor_cycles: 1000,
            plant_lost_cycles: LOST_CYCLES,
            stall_settle_s: 0.25,
        }
    }
}

/// Leaving safe stop.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RecoveryMode {
    #[default]
    Manual,
    Auto,
}

impl DeadlineSection {
    pub fn check(&self, c: &Checker<'_>) -> Result<(), ConfigError> {
        c.require(
            "deadline.fraction",
            self.fraction,
            self.fraction > 0.0 && self.fraction < 1.0,
            "0 < fraction < 1 of the period",
        )?;
        if self.max_hold_cycles > 1000 {
            return Err(c.invalid("deadline.max_hold_cycles", self.max_hold_cycles, "0 to 1000"));
        }
        if self.auto_good_cycles == 0 {
            return Err(c.invalid("deadline.auto_good_cycles", 0, "at least 1"));
        }
        check_periods(c, "deadline.plant_lost_cycles", self.plant_lost_cycles)?;
        c.require(
            "deadline.stall_settle_s",
            self.stall_settle_s,
            (0.0..=10.0).contains(&self.stall_settle_s),
            "0 to 10 s",
        )
    }
}

/// A count of periods for a watchdog.
fn check_periods(c: &Checker<'_>, key: &str, v: u32) -> Result<(), ConfigError> {
    if (2..=100_000).contains(&v) {
        Ok(())
    } else {
        Err(c.invalid(key, v, "2 to 100000 periods"))
    }
}

/// `[safety]`: the bridge's trips (realtime mode); joint and velocity limits come from the URDF.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SafetySection {
    /// Safe stop when |q_ref − q| exceeds this on any joint (rad).
    pub following_error_rad: f64,
    /// Trip on the URDF position limits.
    pub joint_limits: bool,
    /// Trip on the URDF velocity limits.
    pub velocity_limits: bool,
}

impl Default for SafetySection {
    fn default() -> Self {
        SafetySection { following_error_rad: 0.1, joint_limits: true, velocity_limits: true }
    }
}

impl SafetySection {
    pub fn check(&self, c: &Checker<'_>) -> Result<(), ConfigError> {
        c.positive("safety.following_error_rad", self.following_error_rad)
    }
}

/// `[drive]`: the emulated FPGA's encoders and DAC.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DriveSection {
    /// Encoder lines per motor revolution (decoded ×4).
    pub encoder_lines: u32,
    /// Gear ratio motor:joint per joint.
    pub gear_ratio: PerJoint,
    /// DAC full scale (V) at code ±32767.
    pub volts_full_scale: f64,
    /// Drive gain per joint (N·m per V); when omitted, the URDF effort limit is the full scale.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub nm_per_volt: Option<PerJoint>,
    /// The drives' own watchdog (realtime): periods without a drive frame after which they brake.
    pub watchdog_cycles: u32,
    /// Lockstep only: each cycle's torque reaches the arm this long after its tick (µs), as a
    /// real controller's latency delays it; the previous torque acts until then. 0 (default):
    /// applied at the tick. Refused in real time, where the delay is what the machine makes it.
    pub apply_delay_us: u32,
}

impl Default for DriveSection {
    fn default() -> Self {
        DriveSection {
            encoder_lines: 2048,
            gear_ratio: PerJoint::Each(vec![120.0, 120.0, 100.0]),
            volts_full_scale: 10.0,
            nm_per_volt: None,
            watchdog_cycles: LOST_CYCLES,
            apply_delay_us: 0,
        }
    }
}

impl DriveSection {
    /// The encoders and the DAC of `chain`'s joints, at `rig`'s mode and rate.
    pub fn resolve<const N: usize>(
        &self,
        c: &Checker<'_>,
        rig: &RigSection,
        chain: &Chain<N>,
    ) -> Result<(Encoder<N>, Dac<N>), ConfigError> {
        let lines = self.encoder_lines;
        if lines == 0 || lines > 1 << 20 {
            return Err(c.invalid("drive.encoder_lines", lines, "1 to 1048576"));
        }
        let gears = c.per_joint::<N>("drive.gear_ratio", &self.gear_ratio, |v| v > 0.0, "> 0")?;
        c.positive("drive.volts_full_scale", self.volts_full_scale)?;
        check_periods(c, "drive.watchdog_cycles", self.watchdog_cycles)?;
        self.check_apply_delay(c, rig)?;
        let effort = chain.effort_limits();
        let gain = match &self.nm_per_volt {
            Some(v) => c.per_joint::<N>("drive.nm_per_volt", v, |v| v > 0.0, "> 0")?,
            None => VecN::from_fn(|i, _| effort[i] / self.volts_full_scale),
        };
        Ok((Encoder::new(lines, &gears), Dac::new(&gain, self.volts_full_scale, &effort)))
    }

    /// `apply_delay_us`: lockstep only, below one period.
    fn check_apply_delay(&self, c: &Checker<'_>, rig: &RigSection) -> Result<(), ConfigError> {
        let delay = self.apply_delay_us;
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
}
