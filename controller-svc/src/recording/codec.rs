//! How each frame is stored in `run.mcap`: its exact `#[repr(C)]` bytes (the `raw` channel, for
//! replay) and a flat JSON object (the `json` channel, for Foxglove and any language). Both are
//! derived from one description per frame, so the layout text, the JSON schema and the messages
//! cannot drift apart.
//!
//! - Raw: message encoding [`RAW_ENCODING`]; the schema is named by the frame's iceoryx2 type
//!   name (`ftc::EncoderFrame/v1`…), encoding [`LAYOUT_ENCODING`], and holds the layout as JSON:
//!   size, byte order and each field's name, type, count and offset.
//! - JSON: message encoding `json`, schema encoding `jsonschema`. Fields are named like
//!   `trace.csv`'s columns (`e_1`, `tau_1`, …), numbers in their shortest round-trip form (ryu).
//!   JSON has no NaN or infinity: such a value is written as the string `"NaN"`, `"Infinity"` or
//!   `"-Infinity"` (what Python's `json` module reads back as floats).

use ftc_shared::config::control::LawName;
use ftc_shared::ipc::frames::{DriveFrame, EncoderFrame, PlantFrame, TelemetryFrame, TorqueFrame, NO_SWITCH};
use ftc_shared::ipc::stream::Stream;
use ftc_shared::JOINTS;
use iceoryx2::prelude::ZeroCopySend;
use std::fmt::Write;
use std::mem::offset_of;

/// Message encoding of the raw channels: the frame's `#[repr(C)]` bytes, little-endian.
pub const RAW_ENCODING: &str = "ftc.repr_c";
/// Schema encoding of the raw channels: the layout as JSON ([`layout_json`]).
pub const LAYOUT_ENCODING: &str = "ftc.repr_c.layout";

/// One field of a frame's `#[repr(C)]` layout.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Field {
    pub name: &'static str,
    /// `u64`, `u32`, `i32`, `i16`, `u16`, `u8` or `f64`.
    pub ty: &'static str,
    pub count: usize,
    pub offset: usize,
}

impl Field {
    /// Bytes the field takes.
    pub fn size(&self) -> usize {
        let one = match self.ty {
            "u64" | "f64" => 8,
            "u32" | "i32" => 4,
            "i16" | "u16" => 2,
            _ => 1,
        };
        one * self.count
    }
}

macro_rules! layout {
    ($t:ty { $($f:ident : $ty:literal * $n:expr),* $(,)? }) => {
        &[$(Field { name: stringify!($f), ty: $ty, count: $n, offset: offset_of!($t, $f) }),*]
    };
}

/// Where a JSON message's fields go: the message itself, or the schema that describes it. A
/// frame names the same fields in the same order every time (the writer relies on it).
pub trait JsonSink {
    fn int(&mut self, name: &str, v: u64);
    fn num(&mut self, name: &str, v: f64);
    fn text(&mut self, name: &str, v: &str);
    /// A string from its `Display` (written without a `String` of its own).
    fn display(&mut self, name: &str, v: &dyn std::fmt::Display);
    /// `group_1` … `group_N`.
    fn joints(&mut self, group: &str, v: &[f64; JOINTS]) {
        for (i, x) in v.iter().enumerate() {
            self.num(&format!("{group}_{}", i + 1), *x);
        }
    }
    fn joint_ints<T: Copy + Into<i64>>(&mut self, group: &str, v: &[T; JOINTS]) {
        for (i, x) in v.iter().enumerate() {
            self.signed(&format!("{group}_{}", i + 1), (*x).into());
        }
    }
    fn signed(&mut self, name: &str, v: i64);
}

/// A frame as recorded: its stream, its layout, its cycle and its JSON fields.
pub trait Recorded: Copy + std::fmt::Debug + ZeroCopySend + bytemuck::Pod + 'static {
    const STREAM: Stream;
    const LAYOUT: &'static [Field];
    fn cycle(&self) -> u64;
    /// The frame as what it is (the Foxglove topics read each kind its own way).
    fn frame(&self) -> FrameRef<'_>;
    /// The frame's JSON fields after `cycle` and `t`; `t_s` is the cycle's time from the start.
    fn json_fields(&self, out: &mut impl JsonSink);
    /// The frame's own time (s) where it has one, else the cycle's tick time `k·T`.
    fn time_s(&self, tick_s: f64) -> f64 {
        tick_s
    }
}

/// A recorded frame, by kind.
#[derive(Clone, Copy, Debug)]
pub enum FrameRef<'a> {
    Encoder(&'a EncoderFrame),
    Torque(&'a TorqueFrame),
    Drive(&'a DriveFrame),
    Plant(&'a PlantFrame),
    Telemetry(&'a TelemetryFrame),
}

/// The frame's iceoryx2 type name (`ftc::EncoderFrame/v1`).
pub fn type_name<F: Recorded>() -> &'static str {
    // SAFETY: `type_name` only returns the name given by `#[type_name]`; the unsafety of the
    // trait is about implementing it, not calling it.
    unsafe { <F as ZeroCopySend>::type_name() }
}

/// The raw channel's schema text: the layout as JSON.
pub fn layout_json<F: Recorded>() -> String {
    let fields: Vec<serde_json::Value> = F::LAYOUT
        .iter()
        .map(|f| serde_json::json!({"name": f.name, "type": f.ty, "count": f.count, "offset": f.offset}))
        .collect();
    serde_json::json!({
        "type_name": type_name::<F>(),
        "size": std::mem::size_of::<F>(),
        "byte_order": "little",
        "fields": fields,
    })
    .to_string()
}

/// The frame's bytes, as they travel through shared memory.
pub fn raw<F: Recorded>(frame: &F) -> &[u8] {
    bytemuck::bytes_of(frame)
}

/// A frame from its recorded bytes; `None` when the length is not the frame's.
pub fn from_raw<F: Recorded>(bytes: &[u8]) -> Option<F> {
    bytemuck::try_pod_read_unaligned(bytes).ok()
}

/// Writes one JSON message into a reused buffer, allocating nothing once each frame type's keys
/// (`"cycle":`, `,"e_1":`, …) are built at its first message (`tests/no_alloc.rs`). The recorder
/// writes every cycle's ~80 numbers: keys were pushed piece by piece (small copies were a fifth of
/// its time under perf at stop 35) and each text field allocated.
#[derive(Default)]
pub struct JsonWriter {
    buf: Vec<u8>,
    ints: itoa::Buffer,
    /// Per stream slot ([`super::writer::slot`]), the keys in the order the frame writes them.
    keys: [Vec<Option<Key>>; 5],
    /// The message being written: its slot and its next key.
    slot: usize,
    next: usize,
    /// A `Display` value's text before it is escaped (reused).
    scratch: String,
}

/// The longest key written in one fixed-size move.
const KEY_BYTES: usize = 32;

/// A key padded to [`KEY_BYTES`]: the hot path copies it whole, a move the compiler inlines, and
/// cuts the buffer back to its length. The `memcpy` calls for keys and floats were 3.0 % and 3.6 %
/// of ftcctl's time in a lockstep rig under perf; the recorder bench's JSON text did not see the
/// difference (docs/benchmarks.md).
#[derive(Clone, Copy)]
struct Key {
    text: [u8; KEY_BYTES],
    len: usize,
}

impl Key {
    /// `None` for a key too long to pad (written in full instead).
    fn new(text: &str) -> Option<Key> {
        let mut key = Key { text: [0; KEY_BYTES], len: text.len() };
        key.text.get_mut(..text.len())?.copy_from_slice(text.as_bytes());
        Some(key)
    }
}

impl std::fmt::Debug for JsonWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let text = String::from_utf8_lossy(&self.buf);
        f.debug_struct("JsonWriter").field("buf", &text).finish_non_exhaustive()
    }
}

/// Collects a frame's keys, in order, as the writer pushes them.
#[derive(Default)]
struct KeySink(Vec<Option<Key>>);

impl KeySink {
    fn key(&mut self, name: &str) {
        let comma = if self.0.is_empty() { "" } else { "," };
        self.0.push(Key::new(&format!("{comma}\"{name}\":")));
    }
}

impl JsonSink for KeySink {
    fn int(&mut self, name: &str, _v: u64) {
        self.key(name);
    }
    fn signed(&mut self, name: &str, _v: i64) {
        self.key(name);
    }
    fn num(&mut self, name: &str, _v: f64) {
        self.key(name);
    }
    fn text(&mut self, name: &str, _v: &str) {
        self.key(name);
    }
    fn display(&mut self, name: &str, _v: &dyn std::fmt::Display) {
        self.key(name);
    }
}

impl JsonWriter {
    fn key(&mut self, name: &str) {
        self.push_key(name, None);
    }

    fn joint_key(&mut self, group: &str, i: usize) {
        self.push_key(group, Some(i));
    }

    /// The message's next key, as built at the frame type's first message (a debug build checks
    /// it is `name`, or `name_N` for joint N).
    fn push_key(&mut self, name: &str, joint: Option<usize>) {
        if let Some(Some(key)) = self.keys[self.slot].get(self.next) {
            debug_assert!(names(&key.text[..key.len], name, joint), "{name} {joint:?} out of order");
            let len = self.buf.len() + key.len;
            self.buf.extend_from_slice(&key.text);
            self.buf.truncate(len);
        } else {
            // A key too long to pad; or never reached (a frame writes the same fields every time).
            let comma = if self.buf.len() > 1 { "," } else { "" };
            let index = joint.map(|i| format!("_{}", i + 1)).unwrap_or_default();
            self.buf.extend_from_slice(format!("{comma}\"{name}{index}\":").as_bytes());
        }
        self.next += 1;
    }

    fn value(&mut self, v: f64) {
        if v.is_finite() {
            // ryu's shortest round trip, written in place (at most 24 bytes).
            self.buf.reserve(24);
            let len = self.buf.len();
            // SAFETY: `format64` writes at most 24 bytes at the pointer, all ASCII, and returns
            // how many; the 24 bytes past `len` were reserved just above.
            unsafe {
                let written = ryu::raw::format64(v, self.buf.as_mut_ptr().add(len));
                self.buf.set_len(len + written);
            }
        } else if v.is_nan() {
            self.buf.extend_from_slice(b"\"NaN\"");
        } else if v > 0.0 {
            self.buf.extend_from_slice(b"\"Infinity\"");
        } else {
            self.buf.extend_from_slice(b"\"-Infinity\"");
        }
    }

    fn string(&mut self, v: &str) {
        // Escaped as JSON, straight into the buffer (writing into a Vec cannot fail).
        let _ = serde_json::to_writer(&mut self.buf, v);
    }

    /// `{"cycle":k,"t":t,…}` for `frame` at tick time `tick_s`.
    pub fn message<F: Recorded>(&mut self, frame: &F, tick_s: f64) -> &[u8] {
        self.slot = super::writer::slot(F::STREAM);
        if self.keys[self.slot].is_empty() {
            let mut keys = KeySink::default();
            keys.int("cycle", 0);
            keys.num("t", 0.0);
            frame.json_fields(&mut keys);
            self.keys[self.slot] = keys.0;
        }
        self.next = 0;
        self.buf.clear();
        self.buf.push(b'{');
        self.int("cycle", frame.cycle());
        self.num("t", frame.time_s(tick_s));
        frame.json_fields(self);
        self.buf.push(b'}');
        &self.buf
    }
}

impl JsonSink for JsonWriter {
    fn int(&mut self, name: &str, v: u64) {
        self.key(name);
        self.buf.extend_from_slice(self.ints.format(v).as_bytes());
    }
    fn signed(&mut self, name: &str, v: i64) {
        self.key(name);
        self.buf.extend_from_slice(self.ints.format(v).as_bytes());
    }
    fn num(&mut self, name: &str, v: f64) {
        self.key(name);
        self.value(v);
    }
    fn text(&mut self, name: &str, v: &str) {
        self.key(name);
        self.string(v);
    }
    fn display(&mut self, name: &str, v: &dyn std::fmt::Display) {
        self.key(name);
        let mut text = std::mem::take(&mut self.scratch);
        text.clear();
        let _ = write!(text, "{v}");
        self.string(&text);
        self.scratch = text;
    }
    fn joints(&mut self, group: &str, v: &[f64; JOINTS]) {
        for (i, x) in v.iter().enumerate() {
            self.joint_key(group, i);
            self.value(*x);
        }
    }
    fn joint_ints<T: Copy + Into<i64>>(&mut self, group: &str, v: &[T; JOINTS]) {
        for (i, x) in v.iter().enumerate() {
            self.joint_key(group, i);
            self.buf.extend_from_slice(self.ints.format((*x).into()).as_bytes());
        }
    }
}

/// Whether `key` (`,"name":` or `,"name_N":`) is `name`'s, and joint N's when given.
fn names(key: &[u8], name: &str, joint: Option<usize>) -> bool {
    let key = key.strip_prefix(b",").unwrap_or(key);
    let Some(inner) = key.strip_prefix(b"\"").and_then(|k| k.strip_suffix(b"\":")) else {
        return false;
    };
    match joint {
        None => inner == name.as_bytes(),
        Some(i) => inner
            .strip_prefix(name.as_bytes())
            .and_then(|rest| rest.strip_prefix(b"_"))
            .is_some_and(|n| n == itoa::Buffer::new().format(i + 1).as_bytes()),
    }
}

/// Cycle k's tick time (s) at period `period_ns`: the `t` of a frame without a time of its own.
pub fn tick_s(k: u64, period_ns: u64) -> f64 {
    k as f64 * period_ns as f64 / 1e9
}

/// Collects the JSON schema of a frame's messages.
#[derive(Debug, Default)]
struct SchemaSink {
    properties: serde_json::Map<String, serde_json::Value>,
}

impl JsonSink for SchemaSink {
    fn int(&mut self, name: &str, _v: u64) {
        self.properties.insert(name.into(), serde_json::json!({"type": "integer"}));
    }
    fn signed(&mut self, name: &str, _v: i64) {
        self.properties.insert(name.into(), serde_json::json!({"type": "integer"}));
    }
    fn num(&mut self, name: &str, _v: f64) {
        let non_finite = serde_json::json!({"type": "string", "enum": ["NaN", "Infinity", "-Infinity"]});
        self.properties.insert(name.into(), serde_json::json!({"anyOf": [{"type": "number"}, non_finite]}));
    }
    fn text(&mut self, name: &str, _v: &str) {
        self.properties.insert(name.into(), serde_json::json!({"type": "string"}));
    }
    fn display(&mut self, name: &str, _v: &dyn std::fmt::Display) {
        self.text(name, "");
    }
}

/// The JSON schema (draft 2020-12) of a frame's JSON messages.
pub fn json_schema<F: Recorded>() -> String {
    let mut sink = SchemaSink::default();
    sink.int("cycle", 0);
    sink.num("t", 0.0);
    let zero: F = bytemuck::Zeroable::zeroed();
    zero.json_fields(&mut sink);
    let required: Vec<&String> = sink.properties.keys().collect();
    serde_json::json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": type_name::<F>(),
        "type": "object",
        "properties": sink.properties,
        "required": required,
    })
    .to_string()
}

/// A law's name from its wire code; `unknown` for any other number.
pub fn law_name(id: u32) -> &'static str {
    u8::try_from(id).ok().and_then(LawName::from_id).map(LawName::as_str).unwrap_or("unknown")
}

impl Recorded for EncoderFrame {
    const STREAM: Stream = Stream::Encoder;
    const LAYOUT: &'static [Field] = layout!(EncoderFrame {
        k: "u64" * 1,
        t_latch_ns: "u64" * 1,
        applied_nm: "f64" * JOINTS,
        counts: "i32" * JOINTS,
        status: "u32" * 1,
    });
    fn cycle(&self) -> u64 {
        self.k
    }
    fn frame(&self) -> FrameRef<'_> {
        FrameRef::Encoder(self)
    }
    fn json_fields(&self, out: &mut impl JsonSink) {
        out.joint_ints("counts", &self.counts);
        out.joints("tau_applied_prev", &self.applied_nm);
        out.int("status", u64::from(self.status));
        out.int("t_latch_ns", self.t_latch_ns);
    }
}

impl Recorded for TorqueFrame {
    const STREAM: Stream = Stream::Torque;
    const LAYOUT: &'static [Field] = layout!(TorqueFrame {
        k: "u64" * 1,
        t_latch_ns: "u64" * 1,
        t_sent_ns: "u64" * 1,
        compute_ns: "u64" * 1,
        tau_nm: "f64" * JOINTS,
        controller_id: "u32" * 1,
        flags: "u32" * 1,
    });
    fn cycle(&self) -> u64 {
        self.k
    }
    fn frame(&self) -> FrameRef<'_> {
        FrameRef::Torque(self)
    }
    fn json_fields(&self, out: &mut impl JsonSink) {
        out.text("controller", law_name(self.controller_id));
        out.joints("tau", &self.tau_nm);
        out.num("compute_us", self.compute_ns as f64 / 1e3);
        out.int("flags", u64::from(self.flags));
        out.int("t_latch_ns", self.t_latch_ns);
        out.int("t_sent_ns", self.t_sent_ns);
    }
}

impl Recorded for DriveFrame {
    const STREAM: Stream = Stream::Drive;
    const LAYOUT: &'static [Field] = layout!(DriveFrame {
        k: "u64" * 1,
        t_sent_ns: "u64" * 1,
        t_tick_ns: "u64" * 1,
        t_answer_ns: "u64" * 1,
        period_s: "f64" * 1,
        applied_nm: "f64" * JOINTS,
        kind: "u32" * 1,
        brake: "u32" * 1,
        clamped: "u32" * 1,
        status: "u32" * 1,
        dac_codes: "i16" * JOINTS,
        stop_cause: "u16" * 1,
    });
    fn cycle(&self) -> u64 {
        self.k
    }
    fn frame(&self) -> FrameRef<'_> {
        FrameRef::Drive(self)
    }
    fn json_fields(&self, out: &mut impl JsonSink) {
        out.joints("tau_applied", &self.applied_nm);
        out.joint_ints("dac", &self.dac_codes);
        out.int("clamped", u64::from(self.clamped != 0));
        out.int("clamped_joints", u64::from(self.clamped));
        out.int("brake", u64::from(self.brake));
        out.int("status", u64::from(self.status));
        out.int("stop_cause", u64::from(self.stop_cause));
        out.int("t_tick_ns", self.t_tick_ns);
        out.int("t_sent_ns", self.t_sent_ns);
    }
}

impl Recorded for PlantFrame {
    const STREAM: Stream = Stream::Plant;
    const LAYOUT: &'static [Field] = layout!(PlantFrame {
        k: "u64" * 1,
        t_sent_ns: "u64" * 1,
        apply_delay_ns: "u64" * 1,
        t_s: "f64" * 1,
        q: "f64" * JOINTS,
        qd: "f64" * JOINTS,
        phi_prev: "f64" * JOINTS,
        locked: "u32" * 1,
        fault: "u32" * 1,
        flags: "u32" * 1,
        actuator_faults: "u8" * JOINTS,
        _reserved: "u8" * (4 - JOINTS),
    });
    fn cycle(&self) -> u64 {
        self.k
    }
    fn frame(&self) -> FrameRef<'_> {
        FrameRef::Plant(self)
    }
    fn time_s(&self, _tick_s: f64) -> f64 {
        self.t_s
    }
    fn json_fields(&self, out: &mut impl JsonSink) {
        out.joints("q_true", &self.q);
        out.joints("qd_true", &self.qd);
        out.joints("phi_true_prev", &self.phi_prev);
        out.int("locked", u64::from(self.locked));
        out.int("fault", u64::from(self.fault));
        out.int("flags", u64::from(self.flags));
        out.joint_ints("actuator_faults", &self.actuator_faults);
        out.num("apply_delay_us", self.apply_delay_ns as f64 / 1e3);
        out.int("t_sent_ns", self.t_sent_ns);
    }
}

impl Recorded for TelemetryFrame {
    const STREAM: Stream = Stream::Telemetry;
    const LAYOUT: &'static [Field] = layout!(TelemetryFrame {
        k: "u64" * 1,
        t_s: "f64" * 1,
        compute_ns: "u64" * 1,
        blend: "f64" * 1,
        switch_latency_ns: "u64" * 1,
        q_des: "f64" * JOINTS,
        q: "f64" * JOINTS,
        qd: "f64" * JOINTS,
        e: "f64" * JOINTS,
        ed: "f64" * JOINTS,
        sync: "f64" * JOINTS,
        surface: "f64" * JOINTS,
        phi_hat: "f64" * JOINTS,
        tau_nm: "f64" * JOINTS,
        controller_id: "u32" * 1,
        fault_bits: "u32" * 1,
        switch_from: "u32" * 1,
        switch_transfer: "u32" * 1,
        blend_cycles: "u32" * 1,
        flags: "u32" * 1,
        supervisor: "u32" * 1,
        switch_reason: "u32" * 1,
    });
    fn cycle(&self) -> u64 {
        self.k
    }
    fn frame(&self) -> FrameRef<'_> {
        FrameRef::Telemetry(self)
    }
    fn time_s(&self, _tick_s: f64) -> f64 {
        self.t_s
    }
    fn json_fields(&self, out: &mut impl JsonSink) {
        out.text("controller", law_name(self.controller_id));
        out.joints("q_des", &self.q_des);
        out.joints("q", &self.q);
        out.joints("qd", &self.qd);
        out.joints("e", &self.e);
        out.joints("ed", &self.ed);
        out.joints("sync", &self.sync);
        out.joints("s", &self.surface);
        out.joints("phi_hat", &self.phi_hat);
        out.joints("tau", &self.tau_nm);
        out.int("fault_detected", u64::from(self.fault_bits != 0));
        out.int("fault_bits", u64::from(self.fault_bits));
        out.num("blend", self.blend);
        out.text("switch_from", if self.switch_from == NO_SWITCH { "" } else { law_name(self.switch_from) });
        out.text("switch_transfer", if self.switch_transfer == 1 { "hard" } else { "bumpless" });
        out.int("blend_cycles", u64::from(self.blend_cycles));
        let latency = self.switch_latency_ns;
        out.num("switch_latency_us", if latency == u64::MAX { f64::NAN } else { latency as f64 / 1e3 });
        out.num("compute_us", self.compute_ns as f64 / 1e3);
        out.int("flags", u64::from(self.flags));
        match crate::control::supervisor::Mode::from_code(self.supervisor) {
            Some(state) => out.display("supervisor", &state),
            None => out.text("supervisor", ""),
        }
        let reason = crate::control::supervisor::Reason::from_code(self.switch_reason);
        out.text("switch_reason", reason.map_or("", |r| r.as_str()));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn covers<F: Recorded>() {
        let mut end = 0;
        for f in F::LAYOUT {
            assert_eq!(
                f.offset,
                end,
                "{}: field {} does not follow the one before",
                type_name::<F>(),
                f.name
            );
            end += f.size();
        }
        assert_eq!(end, std::mem::size_of::<F>(), "{}: the layout misses fields", type_name::<F>());
    }

    #[test]
    fn every_layout_covers_its_frame_without_gaps() {
        covers::<EncoderFrame>();
        covers::<TorqueFrame>();
        covers::<DriveFrame>();
        covers::<PlantFrame>();
        covers::<TelemetryFrame>();
    }

    #[test]
    fn json_messages_parse_and_match_their_schema_keys() {
        let mut f: TelemetryFrame = bytemuck::Zeroable::zeroed();
        f.k = 7;
        f.e = [0.1, -1e-7, f64::NAN];
        f.tau_nm = [f64::INFINITY, f64::NEG_INFINITY, 2.5];
        f.switch_from = NO_SWITCH;
        f.switch_latency_ns = u64::MAX;
        let mut w = JsonWriter::default();
        let msg: serde_json::Value = serde_json::from_slice(w.message(&f, 0.014)).unwrap();
        assert_eq!(msg["cycle"], 7);
        assert_eq!(msg["e_1"], 0.1);
        assert_eq!(msg["e_2"], -1e-7);
        assert_eq!(msg["e_3"], "NaN");
        assert_eq!(msg["tau_1"], "Infinity");
        assert_eq!(msg["tau_2"], "-Infinity");
        assert_eq!(msg["switch_latency_us"], "NaN");
        let schema: serde_json::Value = serde_json::from_str(&json_schema::<TelemetryFrame>()).unwrap();
        let keys: Vec<&String> = schema["properties"].as_object().unwrap().keys().collect();
        let mut got: Vec<&String> = msg.as_object().unwrap().keys().collect();
        let mut want = keys.clone();
        got.sort();
        want.sort();
        assert_eq!(got, want);
    }

    #[test]
    fn every_number_reads_back_exactly_and_keys_follow_the_schema_after_the_first_message() {
        let mut w = JsonWriter::default();
        let mut f: PlantFrame = bytemuck::Zeroable::zeroed();
        let xs = [0.1, -0.0, 5e-324, -1.7976931348623157e308, 1e21, 123456.789e-30, 1.0 / 3.0];
        for (k, x) in xs.iter().enumerate() {
            (f.k, f.q, f.actuator_faults) = (k as u64, [*x, -x, x * 0.5], [k as u8, 0, 255]);
            let msg: serde_json::Value = serde_json::from_slice(w.message(&f, 0.0)).unwrap();
            assert_eq!(msg["cycle"], k as u64);
            for (j, want) in f.q.iter().enumerate() {
                let got = msg[format!("q_true_{}", j + 1)].as_f64().unwrap();
                assert_eq!(got.to_bits(), want.to_bits(), "q_true_{} of {x:e}", j + 1);
            }
            assert_eq!(msg["actuator_faults_3"], 255);
            assert_eq!(msg.as_object().unwrap().len(), 19, "every key once: {msg}");
        }
    }

    #[test]
    fn raw_bytes_read_back_to_the_same_frame() {
        let mut f: EncoderFrame = bytemuck::Zeroable::zeroed();
        f.k = 42;
        f.counts = [-5, 7, i32::MAX];
        f.applied_nm = [1.5, f64::NAN, -0.0];
        let back: EncoderFrame = from_raw(raw(&f)).unwrap();
        assert_eq!(bytemuck::bytes_of(&back), bytemuck::bytes_of(&f));
        assert!(from_raw::<EncoderFrame>(&raw(&f)[1..]).is_none());
    }
}
