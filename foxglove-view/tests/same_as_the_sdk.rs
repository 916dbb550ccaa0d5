//! The Foxglove messages `run.mcap` and the view write (`controller_svc::recording::foxglove`, on
//! `prost` without the SDK) are the SDK's own: the same schemas byte for byte, and the same bytes
//! for the same message as the SDK's encoder writes.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use bytemuck::Zeroable;
use controller_svc::recording::foxglove::{self as ours, Arm, Event, Level, Topics};
use foxglove::messages::{log, JointState, JointStates, Log, Timestamp};
use foxglove::Encode;
use ftc_shared::ipc::frames::TelemetryFrame;

#[test]
fn the_schemas_are_the_sdks_byte_for_byte() {
    let js = JointStates::get_schema().unwrap();
    assert_eq!((js.name.as_str(), js.encoding.as_str()), (ours::JOINT_STATES_SCHEMA, ours::PROTOBUF));
    assert_eq!(&*js.data, ours::JOINT_STATES_DESCRIPTOR);
    let l = Log::get_schema().unwrap();
    assert_eq!((l.name.as_str(), l.encoding.as_str()), (ours::LOG_SCHEMA, ours::PROTOBUF));
    assert_eq!(&*l.data, ours::LOG_DESCRIPTOR);
}

fn sdk_bytes(m: &impl Encode) -> Vec<u8> {
    let mut buf = Vec::new();
    m.encode(&mut buf).unwrap();
    buf
}

#[test]
fn joint_states_and_logs_encode_as_the_sdks() {
    let mut t = TelemetryFrame::zeroed();
    (t.q, t.qd, t.tau_nm, t.q_des) =
        ([0.1, -2.5, 1e-9], [0.0, 3.25, -1.0], [150.0, -0.5, 7.0], [1.0, 2.0, 3.0]);
    let mut topics = Topics::new(Arm::default());
    let time_ns = 1_766_000_000_123_456_789;
    let stamp = Some(Timestamp::new(1_766_000_000, 123_456_789));
    let joint = |i: usize, q: f64, more: bool| JointState {
        name: format!("joint{}", i + 1),
        position: Some(q),
        velocity: more.then_some(t.qd[i]),
        acceleration: None,
        effort: more.then_some(t.tau_nm[i]),
    };
    let sdk = JointStates { timestamp: stamp, joints: (0..3).map(|i| joint(i, t.q[i], true)).collect() };
    assert_eq!(topics.joint_states(&t, time_ns), sdk_bytes(&sdk).as_slice());
    let sdk = JointStates { timestamp: stamp, joints: (0..3).map(|i| joint(i, t.q_des[i], false)).collect() };
    assert_eq!(topics.desired(&t, time_ns), sdk_bytes(&sdk).as_slice());

    let event = Event { k: 7, level: Level::Warning, text: "deadline missed at cycle 7".into() };
    let sdk = Log {
        timestamp: stamp,
        level: log::Level::Warning as i32,
        message: event.text.clone(),
        name: "ftc".into(),
        file: String::new(),
        line: 0,
    };
    assert_eq!(event.encode(time_ns, "ftc"), sdk_bytes(&sdk));
}
