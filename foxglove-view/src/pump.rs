//! The rig's frames onto the Foxglove channels: the topics of `run.mcap`, written by the same code
//! (`controller_svc::recording::foxglove`), every cycle as it comes. The streams are read as a
//! guest: the rig never waits for the view; what the view did not see is counted as gaps.

use crate::counts::Counts;
use crate::error::ViewError;
use controller_svc::recording::foxglove::{self as topics, Arm, Event, Events, Topics};
use foxglove::{ChannelBuilder, Context, PartialMetadata, RawChannel, Schema};
use ftc_shared::config::Mode;
use ftc_shared::ipc::frames::{DriveFrame, PlantFrame, TelemetryFrame};
use ftc_shared::ipc::stream::{rig_mode, Inlet, RigNode, Stream};
use ftc_shared::platform::stop::StopFlag;
use std::sync::Arc;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

/// The view's own figures (JSON, each second).
pub const VIEW: &str = "/ftc/view";

/// How often the URDF and the view's figures are published (a client that subscribes late
/// gets them within this).
const EVERY: Duration = Duration::from_secs(1);

/// The Foxglove channels the view publishes.
pub struct Channels {
    joint_states: Arc<RawChannel>,
    desired: Arc<RawChannel>,
    signals: Arc<RawChannel>,
    applied: Arc<RawChannel>,
    log: Arc<RawChannel>,
    robot_description: Arc<RawChannel>,
    view: Arc<RawChannel>,
}

impl Channels {
    pub fn new(ctx: &Arc<Context>) -> Result<Self, ViewError> {
        let states =
            || Schema::new(topics::JOINT_STATES_SCHEMA, topics::PROTOBUF, topics::JOINT_STATES_DESCRIPTOR);
        let json = |name: &str, schema: String| Schema::new(name, "jsonschema", schema.into_bytes());
        let view_schema = r#"{"type":"object","title":"ftc.View"}"#.to_owned();
        Ok(Channels {
            joint_states: raw(ctx, topics::JOINT_STATES, topics::PROTOBUF, states())?,
            desired: raw(ctx, topics::JOINT_STATES_DESIRED, topics::PROTOBUF, states())?,
            signals: raw(ctx, topics::SIGNALS, "json", json(topics::SIGNALS_SCHEMA, Arm::signals_schema()))?,
            applied: raw(ctx, topics::APPLIED, "json", json(topics::APPLIED_SCHEMA, Arm::applied_schema()))?,
            log: raw(
                ctx,
                topics::LOG,
                topics::PROTOBUF,
                Schema::new(topics::LOG_SCHEMA, topics::PROTOBUF, topics::LOG_DESCRIPTOR),
            )?,
            robot_description: raw(
                ctx,
                topics::ROBOT_DESCRIPTION,
                "json",
                json(topics::ROBOT_DESCRIPTION_SCHEMA, Arm::robot_description_schema().to_owned()),
            )?,
            view: raw(ctx, VIEW, "json", json("ftc.View", view_schema))?,
        })
    }
}

fn raw(
    ctx: &Arc<Context>,
    topic: &str,
    encoding: &str,
    schema: Schema,
) -> Result<Arc<RawChannel>, ViewError> {
    ChannelBuilder::new(topic)
        .message_encoding(encoding)
        .schema(schema)
        .context(ctx)
        .build_raw()
        .map_err(|e| ViewError::Channel { topic: topic.to_owned(), why: e.to_string() })
}

/// Waits until rig `rig` runs on this host (its streams exist); its mode, or `None` on Ctrl-C.
pub fn wait_for_rig(rig: &str, wait: Duration, stop: &StopFlag) -> Result<Option<Mode>, ViewError> {
    let start = Instant::now();
    let mut said = false;
    loop {
        if let Some(mode) = rig_mode(rig)? {
            return Ok(Some(mode));
        }
        if stop.is_set() {
            return Ok(None);
        }
        if start.elapsed() >= wait {
            return Err(ViewError::NoRig { rig: rig.to_owned(), waited_s: wait.as_secs_f64() });
        }
        if !said {
            eprintln!("ftcctl foxglove: waiting for rig {rig}…");
            said = true;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// The rig's streams, read as a guest, onto the channels.
pub struct Pump {
    _node: RigNode,
    drive: Inlet<DriveFrame>,
    plant: Inlet<PlantFrame>,
    telemetry: Inlet<TelemetryFrame>,
    channels: Channels,
    topics: Topics,
    events: Events,
    found: Vec<Event>,
    counts: Arc<Counts>,
    last_k: Option<u64>,
}

impl Pump {
    pub fn open(
        rig: &str,
        mode: Mode,
        arm: Arm,
        channels: Channels,
        counts: Arc<Counts>,
    ) -> Result<Self, ViewError> {
        let node = RigNode::new(rig, &format!("foxglove-{}", std::process::id()), mode)?;
        Ok(Pump {
            drive: node.guest(Stream::Drive)?,
            plant: node.guest(Stream::Plant)?,
            telemetry: node.guest(Stream::Telemetry)?,
            _node: node,
            channels,
            topics: Topics::new(arm),
            events: Events::default(),
            found: Vec::new(),
            counts,
            last_k: None,
        })
    }

    /// Until Ctrl-C: what came, published; the URDF and the view's figures each second.
    pub fn run(&mut self, stop: &StopFlag) -> Result<(), ViewError> {
        let mut next = Instant::now();
        while !stop.is_set() {
            let got = self.pump()?;
            if Instant::now() >= next {
                next += EVERY;
                let now = wall_ns();
                if let Some(urdf) = self.topics.arm().robot_description() {
                    self.channels.robot_description.log_with_meta(&urdf, at(now));
                }
                self.channels.view.log_with_meta(self.counts.json().to_string().as_bytes(), at(now));
            }
            if got == 0 {
                std::thread::sleep(Duration::from_millis(1));
            }
        }
        Ok(())
    }

    /// Everything that came, published; how many frames.
    fn pump(&mut self) -> Result<usize, ViewError> {
        let mut got = 0;
        while let Some(p) = self.plant.try_recv()? {
            self.events.plant(&p, &mut self.found);
            got += 1;
        }
        while let Some(d) = self.drive.try_recv()? {
            if let Some(applied) = self.topics.applied(&d) {
                self.channels.applied.log_with_meta(applied, at(wall_ns()));
            }
            self.events.drive(&d, &mut self.found);
            got += 1;
        }
        while let Some(t) = self.telemetry.try_recv()? {
            self.telemetry_frame(&t);
            got += 1;
        }
        let now = wall_ns();
        for e in self.found.drain(..) {
            self.channels.log.log_with_meta(&e.encode(now, "ftc"), at(now));
            Counts::add(&self.counts.events, 1);
        }
        Ok(got)
    }

    fn telemetry_frame(&mut self, t: &TelemetryFrame) {
        if let Some(last) = self.last_k {
            if t.k > last + 1 {
                Counts::add(&self.counts.gaps, t.k - last - 1);
            }
        }
        self.last_k = Some(t.k);
        let now = wall_ns();
        let c = &self.channels;
        c.joint_states.log_with_meta(self.topics.joint_states(t, now), at(now));
        c.desired.log_with_meta(self.topics.desired(t, now), at(now));
        c.signals.log_with_meta(self.topics.signals(t), at(now));
        self.events.telemetry(t, self.topics.arm(), &mut self.found);
        Counts::add(&self.counts.cycles, 1);
    }
}

fn at(ns: u64) -> PartialMetadata {
    PartialMetadata { log_time: Some(ns) }
}

fn wall_ns() -> u64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| d.as_nanos() as u64)
}
