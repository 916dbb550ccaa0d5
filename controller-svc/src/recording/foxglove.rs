//! The Foxglove topics of a run, shared by `run.mcap` ([`super::writer`]) and the live view
//! (`ftcctl foxglove`), so one Foxglove layout shows a recording and a running rig alike:
//!
//! - [`JOINT_STATES`]: the measured `q` (with `q̇` and the commanded τ) as `foxglove.JointStates`,
//!   which the 3D panel's URDF layer reads in radians; [`JOINT_STATES_DESIRED`]: `q_d`, a ghost of
//!   where the arm should be;
//! - [`SIGNALS`]: per joint e, τ commanded, φ̂ and the ESO's thresholds, the active
//!   law and blend (JSON, for plots), from the controller's telemetry;
//! - [`APPLIED`]: per joint the τ the drive applied (after DAC, clamp, hold or safe stop), which
//!   joints were clamped, the brake (JSON), from the drive's frames: a topic of its own, so each
//!   topic is in cycle order whatever order a reader takes the two streams in;
//! - [`LOG`]: the run's events as `foxglove.Log` ([`Events`]): switches, ESO fault flags,
//!   actuator faults, late and missed deadlines, stalls, safe stops and resumes;
//! - [`ROBOT_DESCRIPTION`]: the URDF, once (`{"data": …}`, the shape of ROS's `std_msgs/String`).
//!
//! The protobuf messages are written with `prost` from structs that mirror the Foxglove SDK's
//! (same tags and types), and their schemas are the SDK's own FileDescriptorSets (`schemas/`,
//! from the `foxglove` crate 0.30.3, MIT): the real-time binaries need neither the SDK nor
//! tokio. `ftc-foxglove`'s tests check both against the SDK, bit for bit.

use super::codec::law_name;
use ftc_shared::ipc::frames::{drive_kind, status, DriveFrame, PlantFrame, TelemetryFrame, NO_SWITCH};
use ftc_shared::monitor::deadline::StopCause;
use ftc_shared::JOINTS;
use prost::Message;
use std::fmt::Write;

pub const JOINT_STATES: &str = "/joint_states";
pub const JOINT_STATES_DESIRED: &str = "/joint_states/desired";
pub const SIGNALS: &str = "/signals";
pub const APPLIED: &str = "/applied";
pub const LOG: &str = "/log";
pub const ROBOT_DESCRIPTION: &str = "/robot_description";
/// Every topic above, as `run.mcap` has them.
pub const TOPICS: [&str; 6] = [JOINT_STATES, JOINT_STATES_DESIRED, SIGNALS, APPLIED, LOG, ROBOT_DESCRIPTION];

/// Schema names and encodings, as Foxglove knows them.
pub const JOINT_STATES_SCHEMA: &str = "foxglove.JointStates";
pub const LOG_SCHEMA: &str = "foxglove.Log";
pub const SIGNALS_SCHEMA: &str = "ftc.Signals";
pub const APPLIED_SCHEMA: &str = "ftc.Applied";
pub const ROBOT_DESCRIPTION_SCHEMA: &str = "std_msgs/String";
pub const PROTOBUF: &str = "protobuf";

/// The SDK's FileDescriptorSets of `foxglove.JointStates` and `foxglove.Log`.
pub const JOINT_STATES_DESCRIPTOR: &[u8] = include_bytes!("schemas/foxglove.JointStates.bin");
pub const LOG_DESCRIPTOR: &[u8] = include_bytes!("schemas/foxglove.Log.bin");

/// `foxglove.Log.level`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(i32)]
pub enum Level {
    Info = 2,
    Warning = 3,
    Error = 4,
}

/// `foxglove.Timestamp` (a `google.protobuf.Timestamp` on the wire).
#[derive(Clone, Copy, PartialEq, Message)]
pub struct Timestamp {
    #[prost(uint32, tag = "1")]
    pub sec: u32,
    #[prost(uint32, tag = "2")]
    pub nsec: u32,
}

impl Timestamp {
    pub fn from_ns(ns: u64) -> Self {
        Timestamp { sec: (ns / 1_000_000_000) as u32, nsec: (ns % 1_000_000_000) as u32 }
    }
}

/// `foxglove.JointState`.
#[derive(Clone, PartialEq, Message)]
pub struct JointState {
    #[prost(string, tag = "1")]
    pub name: String,
    #[prost(double, optional, tag = "2")]
    pub position: Option<f64>,
    #[prost(double, optional, tag = "3")]
    pub velocity: Option<f64>,
    #[prost(double, optional, tag = "4")]
    pub acceleration: Option<f64>,
    #[prost(double, optional, tag = "5")]
    pub effort: Option<f64>,
}

/// `foxglove.JointStates`.
#[derive(Clone, PartialEq, Message)]
pub struct JointStates {
    #[prost(message, optional, tag = "1")]
    pub timestamp: Option<Timestamp>,
    #[prost(message, repeated, tag = "2")]
    pub joints: Vec<JointState>,
}

/// `foxglove.Log`.
#[derive(Clone, PartialEq, Message)]
pub struct Log {
    #[prost(message, optional, tag = "1")]
    pub timestamp: Option<Timestamp>,
    #[prost(int32, tag = "2")]
    pub level: i32,
    #[prost(string, tag = "3")]
    pub message: String,
    #[prost(string, tag = "4")]
    pub name: String,
    #[prost(string, tag = "5")]
    pub file: String,
    #[prost(fixed32, tag = "6")]
    pub line: u32,
}

/// What the topics need to know of the arm: its joints' names (the URDF's non-fixed joints, in
/// order), the ESO's fault thresholds on φ̂ (NaN: unset) and the URDF's text.
#[derive(Clone, Debug, PartialEq)]
pub struct Arm {
    pub joints: [String; JOINTS],
    pub phi_upper: [f64; JOINTS],
    pub phi_lower: [f64; JOINTS],
    pub urdf: Option<String>,
}

impl Default for Arm {
    /// `joint1…jointN`, no thresholds, no URDF (an attached recorder without the rig's config).
    fn default() -> Self {
        Arm {
            joints: std::array::from_fn(|i| format!("joint{}", i + 1)),
            phi_upper: [f64::NAN; JOINTS],
            phi_lower: [f64::NAN; JOINTS],
            urdf: None,
        }
    }
}

impl Arm {
    /// The arm `cfg` describes.
    pub fn of(cfg: &ftc_shared::config::RigConfig) -> Self {
        let joints = std::array::from_fn(|i| cfg.chain().bodies[i].joint.clone());
        let eso = cfg.control_params().ok().map(|p| p.eso);
        let upper = eso.as_ref().and_then(|e| e.fault_upper).map_or([f64::NAN; JOINTS], |v| v.into());
        let lower = eso.as_ref().and_then(|e| e.fault_lower).map_or([f64::NAN; JOINTS], |v| v.into());
        let urdf = std::fs::read_to_string(cfg.urdf_path()).ok();
        Arm { joints, phi_upper: upper, phi_lower: lower, urdf }
    }

    /// The JSON schema of the [`SIGNALS`] messages.
    pub fn signals_schema() -> String {
        let (joints, flags) = (joint_numbers(), joint_flags());
        serde_json::json!({
            "type": "object",
            "title": SIGNALS_SCHEMA,
            "properties": {
                "cycle": {"type": "integer"}, "t": {"type": "number"},
                "law": {"type": "string"}, "blend": {"type": "number"},
                "e": joints, "tau": joints, "phi_hat": joints,
                "phi_upper": joints, "phi_lower": joints,
                "eso_fault": flags,
                "supervisor": {"type": "integer"},
            },
        })
        .to_string()
    }

    /// The JSON schema of the [`APPLIED`] messages.
    pub fn applied_schema() -> String {
        serde_json::json!({
            "type": "object",
            "title": APPLIED_SCHEMA,
            "properties": {
                "cycle": {"type": "integer"},
                "tau": joint_numbers(),
                "clamped": joint_flags(),
                "brake": {"type": "boolean"},
            },
        })
        .to_string()
    }

    /// The [`ROBOT_DESCRIPTION`] message: `{"data": URDF}`.
    pub fn robot_description(&self) -> Option<Vec<u8>> {
        self.urdf.as_ref().map(|u| serde_json::json!({ "data": u }).to_string().into_bytes())
    }

    /// The JSON schema of the [`ROBOT_DESCRIPTION`] messages.
    pub fn robot_description_schema() -> &'static str {
        r#"{"type":"object","title":"std_msgs/String","properties":{"data":{"type":"string"}}}"#
    }
}

/// A JSON schema's per-joint numbers (NaN is written as null).
fn joint_numbers() -> serde_json::Value {
    serde_json::json!({"type": "array", "items": {"type": ["number", "null"]}})
}

/// A JSON schema's per-joint flags.
fn joint_flags() -> serde_json::Value {
    serde_json::json!({"type": "array", "items": {"type": "boolean"}})
}

/// Writes the per-cycle messages into reused buffers: no allocation once warm.
#[derive(Debug)]
pub struct Topics {
    arm: Arm,
    states: JointStates,
    buf: Vec<u8>,
}

impl Topics {
    pub fn new(arm: Arm) -> Self {
        let joints = arm
            .joints
            .iter()
            .map(|name| JointState { name: name.clone(), ..JointState::default() })
            .collect();
        Topics { arm, states: JointStates { timestamp: None, joints }, buf: Vec::new() }
    }

    pub fn arm(&self) -> &Arm {
        &self.arm
    }

    /// The measured joint states of cycle `t.k` at `time_ns`: `q`, `q̇`, the commanded τ.
    pub fn joint_states(&mut self, t: &TelemetryFrame, time_ns: u64) -> &[u8] {
        self.encode_states(time_ns, &t.q, Some((&t.qd, &t.tau_nm)))
    }

    /// The reference's joint states: `q_d` alone.
    pub fn desired(&mut self, t: &TelemetryFrame, time_ns: u64) -> &[u8] {
        self.encode_states(time_ns, &t.q_des, None)
    }

    fn encode_states(
        &mut self,
        time_ns: u64,
        q: &[f64; JOINTS],
        more: Option<(&[f64; JOINTS], &[f64; JOINTS])>,
    ) -> &[u8] {
        self.states.timestamp = Some(Timestamp::from_ns(time_ns));
        for (i, j) in self.states.joints.iter_mut().enumerate() {
            j.position = Some(q[i]);
            j.velocity = more.map(|m| m.0[i]);
            j.effort = more.map(|m| m.1[i]);
        }
        self.buf.clear();
        // A Vec grows as needed: encoding into it cannot fail.
        let _ = self.states.encode(&mut self.buf);
        &self.buf
    }

    /// The [`SIGNALS`] message of cycle `t.k`, from its telemetry frame alone (so it is the same
    /// whichever frame a reader takes first; τ applied is on [`APPLIED`]).
    pub fn signals(&mut self, t: &TelemetryFrame) -> &[u8] {
        let law = law_name(t.controller_id);
        let s = Signals {
            cycle: t.k,
            t: t.t_s,
            law,
            blend: t.blend,
            e: t.e,
            tau: t.tau_nm,
            phi_hat: t.phi_hat,
            phi_upper: self.arm.phi_upper,
            phi_lower: self.arm.phi_lower,
            eso_fault: std::array::from_fn(|i| t.fault_bits & (1 << i) != 0),
            supervisor: t.supervisor,
        };
        self.buf.clear();
        // Writing into a Vec cannot fail; NaN is written as null.
        let _ = serde_json::to_writer(&mut self.buf, &s);
        &self.buf
    }

    /// The [`APPLIED`] message of drive frame `d` (cycle `d.k`); `None` for the frame that
    /// starts the plant's clock, which applies nothing.
    pub fn applied(&mut self, d: &DriveFrame) -> Option<&[u8]> {
        if d.kind != drive_kind::APPLY {
            return None;
        }
        let a = Applied {
            cycle: d.k,
            tau: d.applied_nm,
            clamped: std::array::from_fn(|i| d.clamped & (1 << i) != 0),
            brake: d.brake != 0,
        };
        self.buf.clear();
        let _ = serde_json::to_writer(&mut self.buf, &a);
        Some(&self.buf)
    }
}

#[derive(serde::Serialize)]
struct Applied {
    cycle: u64,
    tau: [f64; JOINTS],
    clamped: [bool; JOINTS],
    brake: bool,
}

#[derive(serde::Serialize)]
struct Signals {
    cycle: u64,
    t: f64,
    law: &'static str,
    blend: f64,
    e: [f64; JOINTS],
    tau: [f64; JOINTS],
    phi_hat: [f64; JOINTS],
    phi_upper: [f64; JOINTS],
    phi_lower: [f64; JOINTS],
    eso_fault: [bool; JOINTS],
    supervisor: u32,
}

/// One event of the run, for [`LOG`].
#[derive(Clone, Debug, PartialEq)]
pub struct Event {
    pub k: u64,
    pub level: Level,
    pub text: String,
}

impl Event {
    /// The `foxglove.Log` message of the event at `time_ns`, from `name` (the process).
    pub fn encode(&self, time_ns: u64, name: &str) -> Vec<u8> {
        Log {
            timestamp: Some(Timestamp::from_ns(time_ns)),
            level: self.level as i32,
            message: self.text.clone(),
            name: name.to_owned(),
            file: String::new(),
            line: 0,
        }
        .encode_to_vec()
    }
}

/// Finds the run's events in its frames, each once: what changed since the frame before.
#[derive(Debug, Default)]
pub struct Events {
    fault_bits: u32,
    safe_stop: bool,
    actuator_faults: [u8; JOINTS],
}

impl Events {
    /// A switch, and the ESO's fault flags rising or falling.
    pub fn telemetry(&mut self, t: &TelemetryFrame, arm: &Arm, out: &mut Vec<Event>) {
        let name = law_name;
        if t.switch_from != NO_SWITCH {
            let mut text =
                format!("switch {} → {} at cycle {}", name(t.switch_from), name(t.controller_id), t.k);
            let _ = match t.switch_transfer {
                1 => write!(text, " (hard)"),
                _ => write!(text, " (bumpless over {} cycles)", t.blend_cycles),
            };
            if let Some(why) = supervisor_reason(t.switch_reason) {
                let _ = write!(text, ", by the supervisor: {why}");
            }
            out.push(Event { k: t.k, level: Level::Info, text });
        }
        for j in 0..JOINTS {
            let (was, is) = (self.fault_bits & (1 << j) != 0, t.fault_bits & (1 << j) != 0);
            if is && !was {
                let text = format!(
                    "ESO fault flag on joint {} at cycle {}: φ̂ = {:.3} outside [{}, {}] rad/s²",
                    j + 1,
                    t.k,
                    t.phi_hat[j],
                    arm.phi_lower[j],
                    arm.phi_upper[j]
                );
                out.push(Event { k: t.k, level: Level::Warning, text });
            } else if was && !is {
                let text = format!("ESO fault flag on joint {} cleared at cycle {}", j + 1, t.k);
                out.push(Event { k: t.k, level: Level::Info, text });
            }
        }
        self.fault_bits = t.fault_bits;
    }

    /// The drive's deadline events: missed, late, stall, safe stop and resume.
    pub fn drive(&mut self, d: &DriveFrame, out: &mut Vec<Event>) {
        let k = d.k;
        if d.status & status::UNANSWERED != 0 {
            out.push(Event { k, level: Level::Warning, text: format!("deadline missed at cycle {k}") });
        }
        if d.status & status::PREV_LATE != 0 {
            let text = format!("cycle {} answered late (after its deadline)", k.saturating_sub(1));
            out.push(Event { k, level: Level::Info, text });
        }
        if d.status & status::STALL != 0 {
            out.push(Event { k, level: Level::Warning, text: format!("machine stall before cycle {k}") });
        }
        let stopped = d.status & status::SAFE_STOP != 0;
        if stopped && !self.safe_stop {
            let text = match StopCause::wire_text(d.stop_cause) {
                Some(cause) => format!("safe stop at cycle {k}: {cause}"),
                None => format!("safe stop at cycle {k}"),
            };
            out.push(Event { k, level: Level::Error, text });
        } else if !stopped && self.safe_stop {
            out.push(Event { k, level: Level::Info, text: format!("resumed from safe stop at cycle {k}") });
        }
        self.safe_stop = stopped;
    }

    /// Actuator faults (Eq. 4–5) coming into force or leaving, as the plant reports them.
    pub fn plant(&mut self, p: &PlantFrame, out: &mut Vec<Event>) {
        for j in 0..JOINTS {
            let (was, is) = (self.actuator_faults[j], p.actuator_faults[j]);
            if is > was {
                let text =
                    format!("actuator fault on joint {} from t = {:.3} s ({is} in force)", j + 1, p.t_s);
                out.push(Event { k: p.k, level: Level::Warning, text });
            } else if is < was {
                let text = format!(
                    "actuator fault on joint {} cleared at t = {:.3} s ({is} in force)",
                    j + 1,
                    p.t_s
                );
                out.push(Event { k: p.k, level: Level::Info, text });
            }
        }
        self.actuator_faults = p.actuator_faults;
    }
}

/// `TelemetryFrame::switch_reason`'s words.
fn supervisor_reason(code: u32) -> Option<&'static str> {
    Some(match code {
        1 => "fault",
        2 => "fault cleared",
        3 => "timing",
        4 => "timing healthy",
        5 => "handed back",
        _ => return None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use bytemuck::Zeroable;
    use ftc_shared::config::control::LawName;

    #[test]
    fn joint_states_decode_to_the_telemetry_bit_for_bit() {
        let mut topics = Topics::new(Arm::default());
        let mut t = TelemetryFrame::zeroed();
        t.q = [0.1, -0.2, 1.0 / 3.0];
        t.q_des = [0.5, 0.25, -0.125];
        let bytes = topics.joint_states(&t, 1_500_000_001).to_vec();
        let m = JointStates::decode(bytes.as_slice()).unwrap();
        assert_eq!(m.timestamp, Some(Timestamp { sec: 1, nsec: 500_000_001 }));
        let names: Vec<&str> = m.joints.iter().map(|j| j.name.as_str()).collect();
        assert_eq!(names, ["joint1", "joint2", "joint3"]);
        for (j, q) in m.joints.iter().zip(t.q) {
            assert_eq!(j.position.map(f64::to_bits), Some(q.to_bits()));
        }
        let d = JointStates::decode(topics.desired(&t, 0)).unwrap();
        assert_eq!(d.joints[2].position, Some(-0.125));
        assert_eq!(d.joints[2].effort, None);
    }

    #[test]
    fn events_are_said_once_when_they_change() {
        let (mut ev, arm, mut out) = (Events::default(), Arm::default(), Vec::new());
        let mut d = DriveFrame::zeroed();
        d.status = status::SAFE_STOP | status::UNANSWERED;
        ev.drive(&d, &mut out);
        ev.drive(&d, &mut out);
        d.status = 0;
        ev.drive(&d, &mut out);
        let levels: Vec<Level> = out.iter().map(|e| e.level).collect();
        assert_eq!(levels, [Level::Warning, Level::Error, Level::Warning, Level::Info]);
        out.clear();
        let mut t = TelemetryFrame::zeroed();
        (t.switch_from, t.controller_id, t.switch_transfer) = (LawName::Baseline.id().into(), 2, 1);
        t.fault_bits = 0b10;
        ev.telemetry(&t, &arm, &mut out);
        assert!(out[0].text.starts_with("switch baseline → "), "{}", out[0].text);
        assert!(out[1].text.starts_with("ESO fault flag on joint 2"), "{}", out[1].text);
    }

    #[test]
    fn a_safe_stop_says_its_cause() {
        let (mut ev, mut out) = (Events::default(), Vec::new());
        let mut d = DriveFrame::zeroed();
        (d.k, d.status) = (42, status::SAFE_STOP);
        d.stop_cause = StopCause::FollowingError { joint: 2 }.wire();
        ev.drive(&d, &mut out);
        assert_eq!(out[0].text, "safe stop at cycle 42: following error beyond the limit on joint 2");
        assert_eq!(
            StopCause::wire_text(StopCause::Missed { first: 7 }.wire()).unwrap(),
            "controller answers missing"
        );
        assert_eq!(StopCause::wire_text(0), None);
    }

    #[test]
    fn applied_is_the_drives_torque_and_not_the_start_frame() {
        let mut topics = Topics::new(Arm::default());
        let mut d = DriveFrame::zeroed();
        d.kind = drive_kind::START;
        assert!(topics.applied(&d).is_none());
        (d.kind, d.k, d.applied_nm, d.clamped, d.brake) = (drive_kind::APPLY, 9, [1.5, -0.25, 0.0], 0b100, 0);
        let v: serde_json::Value = serde_json::from_slice(topics.applied(&d).unwrap()).unwrap();
        assert_eq!(
            v,
            serde_json::json!({"cycle": 9, "tau": [1.5, -0.25, 0.0], "clamped": [false, false, true], "brake": false})
        );
    }
}
