//! What the view has done and refused, counted: published each second on `/ftc/view` and said at
//! the end. A client's malformed message or unknown channel is refused by the Foxglove SDK,
//! which answers the client with the reason and logs it as an error: [`RefusalLayer`] counts
//! those log events; a service call with bad arguments is refused and counted by [`super::services`].

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use tracing_subscriber::layer::SubscriberExt;
use tracing_subscriber::util::SubscriberInitExt;

#[derive(Debug, Default)]
pub struct Counts {
    /// Cycles published (telemetry frames seen).
    pub cycles: AtomicU64,
    /// Cycles the view never saw (it fell behind, or was stopped): its guest buffer overflowed.
    pub gaps: AtomicU64,
    /// Events published on /log.
    pub events: AtomicU64,
    /// Client messages the SDK refused (malformed, unknown channel or service…).
    pub refused_protocol: AtomicU64,
    /// Service calls refused for their arguments or read-only mode.
    pub refused_service: AtomicU64,
    /// Service calls answered (the rig's own refusals included).
    pub calls: AtomicU64,
    last_refusal: Mutex<String>,
}

impl Counts {
    pub fn add(n: &AtomicU64, by: u64) {
        n.fetch_add(by, Ordering::Relaxed);
    }

    pub fn refuse_service(&self, why: &str) {
        Self::add(&self.refused_service, 1);
        self.set_last(why);
    }

    fn set_last(&self, why: &str) {
        if let Ok(mut last) = self.last_refusal.lock() {
            why.clone_into(&mut last);
        }
    }

    /// The `/ftc/view` message.
    pub fn json(&self) -> serde_json::Value {
        let get = |n: &AtomicU64| n.load(Ordering::Relaxed);
        let last = self.last_refusal.lock().map(|s| s.clone()).unwrap_or_default();
        serde_json::json!({
            "cycles": get(&self.cycles),
            "gaps": get(&self.gaps),
            "events": get(&self.events),
            "calls": get(&self.calls),
            "refused": { "protocol": get(&self.refused_protocol), "service": get(&self.refused_service) },
            "last_refusal": last,
        })
    }

    pub fn summary(&self) -> String {
        let get = |n: &AtomicU64| n.load(Ordering::Relaxed);
        format!(
            "{} cycles published, {} not seen (gaps), {} events, {} service calls; refused: {} client messages, {} service calls",
            get(&self.cycles),
            get(&self.gaps),
            get(&self.events),
            get(&self.calls),
            get(&self.refused_protocol),
            get(&self.refused_service)
        )
    }
}

/// Counts the SDK's refusals of client messages: its error events from the connected client.
struct RefusalLayer(Arc<Counts>);

/// Where the SDK handles a client's messages.
const CLIENT_TARGET: &str = "foxglove::websocket::connected_client";

impl<S: tracing::Subscriber> tracing_subscriber::Layer<S> for RefusalLayer {
    fn on_event(&self, event: &tracing::Event<'_>, _: tracing_subscriber::layer::Context<'_, S>) {
        let m = event.metadata();
        if *m.level() == tracing::Level::ERROR && m.target().starts_with(CLIENT_TARGET) {
            Counts::add(&self.0.refused_protocol, 1);
            let mut text = String::new();
            event.record(&mut Message(&mut text));
            self.0.set_last(&text);
        }
    }
}

/// An event's `message` field.
struct Message<'a>(&'a mut String);

impl tracing::field::Visit for Message<'_> {
    fn record_debug(&mut self, field: &tracing::field::Field, value: &dyn std::fmt::Debug) {
        if field.name() == "message" {
            *self.0 = format!("{value:?}");
        }
    }
}

/// Logs to stderr (RUST_LOG, default info) and counts the SDK's refusals whatever the filter.
pub fn init_tracing(counts: Arc<Counts>) {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    let fmt = tracing_subscriber::fmt::layer().with_writer(std::io::stderr);
    use tracing_subscriber::Layer;
    tracing_subscriber::registry().with(fmt.with_filter(filter)).with(RefusalLayer(counts)).init();
}
