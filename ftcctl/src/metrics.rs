//! `ftcctl metrics`: a rig's live snapshot as Prometheus metrics, served by a process of its own.
//!
//! Each scrape of `GET /metrics` asks the bridge for its status (answered by its desk, off the
//! cycle thread) and the controller for its own (answered by its control thread, likewise), and
//! encodes both with `prometheus-client` (the official Rust client) in the Prometheus text format
//! 0.0.4. The process reads no stream, so it is never a reader on a cycle path: a scrape costs the
//! rig two requests, in lockstep and in real time alike. A rig that does not answer is `ftc_up 0`
//! with none of its figures: nothing stale is served as fresh. Names follow the Prometheus
//! conventions (base units, `_total` counters); every series has the `rig` label.

use crate::{runtime, usage, Failure};
use clap::Args;
use ftc_shared::config::control::LawName;
use ftc_shared::ipc::bridge::{drive_state, request, BridgeRequest, BridgeResponse, LATENCY_BOUNDS_US};
use ftc_shared::ipc::channel::{choose_rig, Caller};
use ftc_shared::ipc::control::{self as control_channel, transfer, ControlRequest, ControlResponse};
use ftc_shared::monitor::deadline::StopCause;
use prometheus_client::collector::Collector;
use prometheus_client::encoding::{DescriptorEncoder, EncodeMetric, MetricEncoder, NoLabelSet};
use prometheus_client::metrics::counter::ConstCounter;
use prometheus_client::metrics::gauge::ConstGauge;
use prometheus_client::metrics::MetricType;
use prometheus_client::registry::{Registry, Unit};
use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

#[derive(Args, Debug)]
pub struct MetricsArgs {
    /// The rig (default: the one running on this host when the server starts).
    #[arg(long)]
    pub rig: Option<String>,
    /// Address and port to serve on (port 0: any free one, printed at start).
    #[arg(long, default_value = "127.0.0.1:9464")]
    pub listen: SocketAddr,
    /// How long a scrape waits for each of the rig's answers (ms).
    #[arg(long, default_value_t = 500)]
    pub timeout_ms: u64,
}

/// The Prometheus text format's content type.
const CONTENT_TYPE: &str = "text/plain; version=0.0.4; charset=utf-8";

/// One scrape's answers: the bridge's (none when the rig is gone) and the controller's.
#[derive(Debug)]
pub struct Scrape {
    pub bridge: Option<BridgeResponse>,
    pub controller: Option<ControlResponse>,
}

/// The two clients a scrape asks through, kept connected between scrapes (`channel::Caller`):
/// a scrape costs the rig no new connection.
#[derive(Debug)]
pub struct RigClients {
    bridge: Caller<BridgeRequest, BridgeResponse>,
    control: Caller<ControlRequest, ControlResponse>,
}

impl RigClients {
    pub fn new(rig: &str) -> Self {
        RigClients { bridge: Caller::new(rig, "bridge"), control: Caller::new(rig, "control") }
    }

    /// Asks the rig now; the controller only when the bridge answers.
    pub fn scrape(&mut self, timeout: Duration) -> Scrape {
        let bridge = self.bridge.call(BridgeRequest { kind: request::STATUS, _reserved: 0 }, timeout).ok();
        let controller = bridge
            .is_some()
            .then(|| self.control.call(ControlRequest::new(control_channel::request::STATUS), timeout).ok())
            .flatten();
        Scrape { bridge, controller }
    }
}

/// The text of `GET /metrics` for `scrape` of `rig`.
pub fn render(rig: &str, scrape: Scrape) -> Result<String, std::fmt::Error> {
    let mut registry =
        Registry::with_prefix_and_labels("ftc", [("rig".into(), rig.to_owned().into())].into_iter());
    registry.register_collector(Box::new(RigCollector(scrape)));
    let mut text = String::new();
    prometheus_client::encoding::prometheus_text::encode(&mut text, &registry)?;
    Ok(text)
}

#[derive(Debug)]
struct RigCollector(Scrape);

/// A histogram whose buckets were counted elsewhere (the bridge's desk).
#[derive(Debug)]
struct CountedHistogram {
    sum: f64,
    count: u64,
    /// (upper bound, count in this bucket alone).
    buckets: Vec<(f64, u64)>,
}

impl EncodeMetric for CountedHistogram {
    fn encode(&self, mut encoder: MetricEncoder) -> Result<(), std::fmt::Error> {
        encoder.encode_histogram::<NoLabelSet>(self.sum, self.count, &self.buckets, None)
    }

    fn metric_type(&self) -> MetricType {
        MetricType::Histogram
    }
}

/// A series' labels (besides `rig`).
type Labels = Vec<(&'static str, String)>;

/// Writes one family: `(labels, value)` per series.
fn family<M: EncodeMetric>(
    encoder: &mut DescriptorEncoder,
    (name, help, unit): (&str, &str, Option<Unit>),
    series: impl IntoIterator<Item = (Labels, M)>,
) -> Result<(), std::fmt::Error> {
    let mut series = series.into_iter().peekable();
    let Some((_, first)) = series.peek() else { return Ok(()) };
    let mut family = encoder.encode_descriptor(name, help, unit.as_ref(), first.metric_type())?;
    for (labels, metric) in series {
        metric.encode(family.encode_family(&labels)?)?;
    }
    Ok(())
}

fn one<M: EncodeMetric>(
    encoder: &mut DescriptorEncoder,
    what: (&str, &str, Option<Unit>),
    metric: M,
) -> Result<(), std::fmt::Error> {
    family(encoder, what, [(Vec::new(), metric)])
}

fn counter(v: u64) -> ConstCounter<u64> {
    ConstCounter::new(v)
}

fn gauge(v: f64) -> ConstGauge<f64> {
    ConstGauge::new(v)
}

/// A 0/1 gauge.
fn flag(on: bool) -> ConstGauge<i64> {
    ConstGauge::new(i64::from(on))
}

fn joint_series(values: &[f64]) -> Vec<(Labels, ConstGauge<f64>)> {
    values.iter().enumerate().map(|(i, v)| (vec![("joint", (i + 1).to_string())], gauge(*v))).collect()
}

const DRIVE_STATES: [(u32, &str); 4] = [
    (drive_state::RUNNING, "running"),
    (drive_state::HOLDING, "holding"),
    (drive_state::SAFE_STOP, "safe_stop"),
    (drive_state::STARTING, "starting"),
];

impl Collector for RigCollector {
    fn encode(&self, mut e: DescriptorEncoder) -> Result<(), std::fmt::Error> {
        let Scrape { bridge, controller } = &self.0;
        one(
            &mut e,
            ("up", "1 while the rig's bridge answers, else 0 (and no other figure)", None),
            flag(bridge.is_some()),
        )?;
        let Some(b) = bridge else { return Ok(()) };
        bridge_figures(&mut e, b)?;
        one(
            &mut e,
            ("controller_up", "1 while the rig's controller answers", None),
            flag(controller.is_some()),
        )?;
        if let Some(c) = controller {
            controller_figures(&mut e, c)?;
        }
        Ok(())
    }
}

fn bridge_figures(e: &mut DescriptorEncoder, b: &BridgeResponse) -> Result<(), std::fmt::Error> {
    let judged = b.on_time + b.late + b.missed;
    one(e, ("cycles", "Cycles whose deadline the bridge judged", None), counter(judged))?;
    one(e, ("on_time_cycles", "Cycles answered before their deadline", None), counter(b.on_time))?;
    one(
        e,
        ("late_cycles", "Cycles answered after their deadline (before the next tick)", None),
        counter(b.late),
    )?;
    one(e, ("missed_cycles", "Cycles without an answer", None), counter(b.missed))?;
    one(
        e,
        ("overrun_periods", "Periods the bridge skipped by waking a period or more late", None),
        counter(b.overruns),
    )?;
    one(
        e,
        ("hold_cycles", "Cycles the drive held the last torque for a missing answer", None),
        counter(b.hold_cycles),
    )?;
    one(
        e,
        ("clamped_cycles", "Cycles in which the DAC clamped a joint's torque", None),
        counter(b.clamped_cycles),
    )?;
    family(
        e,
        ("safe_stops", "Safe stops opened, by cause", None),
        StopCause::CODES
            .iter()
            .zip(b.stops_by_cause)
            .map(|(c, n)| (vec![("cause", (*c).to_owned())], counter(n))),
    )?;
    family(
        e,
        ("drive_state", "The drive's state (1 for the current one)", None),
        DRIVE_STATES.iter().map(|(s, name)| (vec![("state", (*name).to_owned())], flag(b.state == *s))),
    )?;
    one(e, ("cycle", "The bridge's latest cycle", None), gauge(b.cycle as f64))?;
    one(e, ("control_rate", "The control rate", Some(Unit::Other("hertz".into()))), gauge(b.rate_hz))?;
    one(
        e,
        ("miss", "(late + missed) / cycles since the start", Some(Unit::Other("ratio".into()))),
        gauge(b.miss_ratio),
    )?;
    floor_and_latency(e, b)
}

/// The machine's floor (when one was timed) and the latency histogram.
fn floor_and_latency(e: &mut DescriptorEncoder, b: &BridgeResponse) -> Result<(), std::fmt::Error> {
    if b.floor_miss_ratio.is_finite() {
        one(
            e,
            (
                "floor_miss",
                "The machine's floor: a bare loop's miss ratio before the run",
                Some(Unit::Other("ratio".into())),
            ),
            gauge(b.floor_miss_ratio),
        )?;
        one(
            e,
            (
                "floor_wake_jitter_p99",
                "The machine's floor: a bare loop's wake-up jitter p99",
                Some(Unit::Seconds),
            ),
            gauge(b.floor_wake_jitter_p99_us / 1e6),
        )?;
    }
    let mut below = 0;
    let buckets = LATENCY_BOUNDS_US
        .iter()
        .zip(b.latency_le)
        .map(|(le, n)| {
            let bucket = (le / 1e6, n.saturating_sub(below));
            below = n;
            bucket
        })
        .collect();
    one(
        e,
        (
            "encoder_to_torque_latency",
            "Encoder frame latched to torque frame taken, on-time answers",
            Some(Unit::Seconds),
        ),
        CountedHistogram { sum: b.latency_sum_us / 1e6, count: b.latency_count, buckets },
    )
}

fn controller_figures(e: &mut DescriptorEncoder, c: &ControlResponse) -> Result<(), std::fmt::Error> {
    family(
        e,
        ("active_law", "The controller's active law (1 for it)", None),
        LawName::ALL
            .iter()
            .map(|l| (vec![("law", l.as_str().to_owned())], flag(c.active == u32::from(l.id())))),
    )?;
    one(
        e,
        ("blend", "Weight of the active law's torque (1 outside a blend)", Some(Unit::Other("ratio".into()))),
        gauge(c.blend),
    )?;
    family(
        e,
        ("switches", "Law switches that took effect, by incoming law and transfer", None),
        LawName::ALL.iter().flat_map(|l| {
            [(transfer::BUMPLESS, "bumpless"), (transfer::HARD, "hard")].map(|(t, name)| {
                (
                    vec![("law", l.as_str().to_owned()), ("transfer", name.to_owned())],
                    counter(c.switches[control_channel::switch_index(l.id(), t)]),
                )
            })
        }),
    )?;
    one(
        e,
        ("telemetry_gap_cycles", "Periods the controller saw no frame for (skipped or dropped)", None),
        counter(c.gap_cycles),
    )?;
    let abs_e: Vec<f64> = c.e.iter().map(|x| x.abs()).collect();
    family(
        e,
        (
            "tracking_error_abs",
            "|q_d − q| of the controller's latest cycle",
            Some(Unit::Other("radians".into())),
        ),
        joint_series(&abs_e),
    )?;
    family(
        e,
        ("eso_disturbance_estimate", "φ̂, the ESO's estimate of the lumped disturbance (rad/s², Eq. 7)", None),
        joint_series(&c.phi_hat),
    )?;
    supervisor_figures(e, c)
}

/// The supervisor's state (1 for it) and its automatic switches by reason; nothing when no
/// supervisor runs the rig.
fn supervisor_figures(e: &mut DescriptorEncoder, c: &ControlResponse) -> Result<(), std::fmt::Error> {
    use controller_svc::control::supervisor::{Mode, Reason};
    let Some(now) = Mode::from_code(c.supervisor) else { return Ok(()) };
    family(
        e,
        ("supervisor_state", "The fault supervisor's state (1 for it)", None),
        ["nominal", "fault", "holding", "timing", "manual"]
            .map(|s| (vec![("state", s.to_owned())], flag(now.name() == s))),
    )?;
    family(
        e,
        ("supervisor_switches", "The fault supervisor's automatic switches, by reason", None),
        Reason::ALL.map(|r| {
            (vec![("reason", r.as_str().to_owned())], counter(c.auto_switches[r.code() as usize - 1]))
        }),
    )
}

/// `ftcctl metrics`: serves until SIGINT or SIGTERM.
pub fn run(args: &MetricsArgs) -> Result<(), Failure> {
    let rig = choose_rig(args.rig.as_deref()).map_err(usage)?;
    let server = tiny_http::Server::http(args.listen)
        .map_err(|e| runtime(format!("cannot serve on {}: {e}", args.listen)))?;
    let stop = Arc::new(AtomicBool::new(false));
    for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(signal, Arc::clone(&stop)).map_err(runtime)?;
    }
    let timeout = Duration::from_millis(args.timeout_ms);
    let mut clients = RigClients::new(&rig);
    // The address bound (a port of 0 is the system's choice), for the operator and for scripts.
    let bound = server.server_addr().to_ip().unwrap_or(args.listen);
    println!("ftcctl metrics: rig {rig} on http://{bound}/metrics");
    while !stop.load(Ordering::Relaxed) {
        let req = match server.recv_timeout(Duration::from_millis(200)) {
            Ok(Some(req)) => req,
            Ok(None) => continue,
            Err(e) => return Err(runtime(format!("serving on {}: {e}", args.listen))),
        };
        let (status, body, content_type) = match (req.method(), req.url()) {
            (tiny_http::Method::Get, "/metrics") => match render(&rig, clients.scrape(timeout)) {
                Ok(text) => (200, text, CONTENT_TYPE),
                Err(e) => (500, format!("encoding the metrics failed: {e}\n"), "text/plain"),
            },
            (tiny_http::Method::Get, "/") => {
                (200, format!("ftcctl metrics for rig {rig}: GET /metrics\n"), "text/plain")
            }
            (tiny_http::Method::Get, _) => {
                (404, "not found; the metrics are at /metrics\n".to_owned(), "text/plain")
            }
            _ => (405, "only GET\n".to_owned(), "text/plain"),
        };
        let header = tiny_http::Header::from_bytes("Content-Type", content_type)
            .map_err(|()| runtime("content type"))?;
        // A client that hung up is its own business.
        let _ =
            req.respond(tiny_http::Response::from_string(body).with_status_code(status).with_header(header));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_rig_that_does_not_answer_is_down_with_no_figures() {
        let text = render("lab", Scrape { bridge: None, controller: None }).unwrap();
        assert!(text.contains("ftc_up{rig=\"lab\"} 0"), "{text}");
        assert!(!text.contains("ftc_cycles_total"), "{text}");
    }

    #[test]
    fn the_figures_carry_their_labels_and_units() {
        let mut b = BridgeResponse::new(ftc_shared::ipc::bridge::code::OK, "");
        (b.on_time, b.late, b.missed, b.state) = (90, 4, 6, drive_state::SAFE_STOP);
        b.stops_by_cause[StopCause::PlantLost.index()] = 2;
        b.latency_le = [0, 50, 80, 90, 90, 90, 90, 90, 90, 90];
        (b.latency_count, b.latency_sum_us) = (90, 5400.0);
        let mut c = ControlResponse::new(control_channel::code::OK, "");
        c.active = u32::from(LawName::STsmc1.id());
        c.e = [0.001, -0.002, 0.0];
        c.switches[control_channel::switch_index(LawName::STsmc1.id(), transfer::HARD)] = 3;
        let text = render("lab", Scrape { bridge: Some(b), controller: Some(c) }).unwrap();
        assert!(!text.contains("supervisor"), "no supervisor, no supervisor series\n{text}");
        (c.supervisor, c.auto_switches) =
            (controller_svc::control::supervisor::Mode::Fault { joints: 2 }.code(), [1, 0, 2, 0, 0]);
        let text = render("lab", Scrape { bridge: Some(b), controller: Some(c) }).unwrap();
        for line in [
            "ftc_up{rig=\"lab\"} 1",
            "ftc_cycles_total{rig=\"lab\"} 100",
            "ftc_safe_stops_total{rig=\"lab\",cause=\"plant_lost\"} 2",
            "ftc_drive_state{rig=\"lab\",state=\"safe_stop\"} 1",
            "ftc_encoder_to_torque_latency_seconds_bucket{rig=\"lab\",le=\"0.0001\"} 80",
            "ftc_encoder_to_torque_latency_seconds_bucket{rig=\"lab\",le=\"+Inf\"} 90",
            "ftc_active_law{rig=\"lab\",law=\"s-tsmc1\"} 1",
            "ftc_switches_total{rig=\"lab\",law=\"s-tsmc1\",transfer=\"hard\"} 3",
            "ftc_tracking_error_abs_radians{rig=\"lab\",joint=\"2\"} 0.002",
            "ftc_supervisor_state{rig=\"lab\",state=\"fault\"} 1",
            "ftc_supervisor_state{rig=\"lab\",state=\"nominal\"} 0",
            "ftc_supervisor_switches_total{rig=\"lab\",reason=\"timing\"} 2",
        ] {
            assert!(text.lines().any(|l| l == line), "{line} missing from\n{text}");
        }
        assert!(!text.contains("floor"), "no floor timed (lockstep): no floor series\n{text}");
    }
}
