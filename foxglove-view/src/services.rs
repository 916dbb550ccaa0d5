//! The rig's requests as Foxglove services, answered as `ftcctl` answers them: the same request
//! to the same process (switch to the controller; resume and stop to the bridge; fault to the
//! plant), its answer's message back, and a refusal (the rig's, or of the arguments) as the call's
//! failure. Requests and answers are JSON. `/ftc/status` is always offered; the services that
//! change the rig only with `--allow-control`.

use crate::counts::Counts;
use controller_svc::recording::codec::law_name;
use foxglove::websocket::service::{Request, Service, ServiceSchema};
use foxglove::Schema;
use ftc_shared::ipc::bridge::{self, request};
use ftc_shared::ipc::control::{self, ControlRequest, ControlResponse};
use ftc_shared::ipc::plant::{self, PlantRequest};
use serde::de::DeserializeOwned;
use serde::Deserialize;
use std::sync::Arc;
use std::time::Duration;

/// What a read-only view says of the services it does not offer.
pub const READ_ONLY: &str =
    "read-only: ftcctl foxglove runs without --allow-control (switch, resume, stop and fault are not offered)";

/// What a view lets its clients do.
pub fn control_text(allow_control: bool) -> &'static str {
    if allow_control {
        "allowed (--allow-control)"
    } else {
        READ_ONLY
    }
}

/// How long a request waits for the rig's answer (ftcctl's default).
const TIMEOUT: Duration = Duration::from_secs(2);

/// The services `rig`'s view offers.
pub fn all(rig: &str, allow_control: bool, counts: Arc<Counts>) -> Vec<Service> {
    let control = control_text(allow_control);
    let mut out =
        vec![service::<NoArgs>(rig, "/ftc/status", "{}", &counts, move |rig, _| status(rig, control))];
    if !allow_control {
        return out;
    }
    out.push(service::<SwitchArgs>(
        rig,
        "/ftc/switch",
        r#"{"law":{"type":"string","enum":["baseline","s-tsmc1","s-tsmc2"]},"hard":{"type":"boolean"},"blend":{"type":"integer","minimum":0}}"#,
        &counts,
        |rig, a| switch(rig, &a),
    ));
    out.push(service::<NoArgs>(rig, "/ftc/resume", "{}", &counts, |rig, _| {
        bridge_call(rig, request::RESUME)
    }));
    out.push(service::<NoArgs>(rig, "/ftc/stop", "{}", &counts, |rig, _| bridge_call(rig, request::STOP)));
    out.push(service::<InjectArgs>(
        rig,
        "/ftc/fault/inject",
        r#"{"joint":{"type":"integer","minimum":1},"rho":{"type":["number","string"]},"f_nm":{"type":["number","string"]}}"#,
        &counts,
        |rig, a| inject(rig, &a),
    ));
    out.push(service::<ClearArgs>(
        rig,
        "/ftc/fault/clear",
        r#"{"joint":{"type":"integer","minimum":1}}"#,
        &counts,
        |rig, a| fault_call(rig, PlantRequest::new(plant::request::CLEAR, a.joint.unwrap_or(0), "")),
    ));
    out
}

/// A service whose JSON request is `A` (`properties`: its JSON schema's), answered by `answer`.
fn service<A: DeserializeOwned + 'static>(
    rig: &str,
    name: &str,
    properties: &str,
    counts: &Arc<Counts>,
    answer: impl Fn(&str, A) -> Result<String, Refused> + Send + Sync + 'static,
) -> Service {
    let schema = format!(r#"{{"type":"object","additionalProperties":false,"properties":{properties}}}"#);
    let schema = ServiceSchema::new(format!("ftc{}", name.replace('/', ".")))
        .with_request("json", Schema::new(format!("{name}.request"), "jsonschema", schema.into_bytes()))
        .with_response(
            "json",
            Schema::new(format!("{name}.response"), "jsonschema", b"{\"type\":\"object\"}".to_vec()),
        );
    let (rig, name_owned, counts) = (rig.to_owned(), name.to_owned(), counts.clone());
    Service::builder(name, schema).blocking_handler_fn(move |req: Request| {
        Counts::add(&counts.calls, 1);
        let args = parse::<A>(req.payload()).map_err(|why| {
            let why = format!("{name_owned}: bad arguments: {why}");
            counts.refuse_service(&why);
            why
        })?;
        answer(&rig, args).map_err(|r| match r {
            Refused::Args(why) => {
                counts.refuse_service(&why);
                why
            }
            Refused::Rig(why) => why,
        })
    })
}

/// Why a call is refused: its arguments (counted), or the rig (its own answer, as ftcctl says it).
#[derive(Debug)]
enum Refused {
    Args(String),
    Rig(String),
}

impl From<String> for Refused {
    fn from(why: String) -> Self {
        Refused::Rig(why)
    }
}

/// The request's JSON; an empty payload is `{}`.
fn parse<A: DeserializeOwned>(payload: &[u8]) -> Result<A, String> {
    let text = std::str::from_utf8(payload).map_err(|_| "the request is not UTF-8 text".to_owned())?;
    let text = if text.trim().is_empty() { "{}" } else { text };
    serde_json::from_str(text).map_err(|e| e.to_string())
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct NoArgs {}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SwitchArgs {
    law: String,
    #[serde(default)]
    hard: bool,
    blend: Option<u32>,
}

/// A signal: a number (a constant) or terms in the config's vocabulary, as `ftcctl fault inject`.
#[derive(Deserialize)]
#[serde(untagged)]
enum Signal {
    Number(f64),
    Text(String),
}

impl Signal {
    fn text(&self) -> String {
        match self {
            Signal::Number(v) => format!("{v:?}"),
            Signal::Text(t) => t.clone(),
        }
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct InjectArgs {
    joint: u32,
    rho: Option<Signal>,
    f_nm: Option<Signal>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ClearArgs {
    joint: Option<u32>,
}

fn answer_json(ok: bool, code: u32, message: &str, more: serde_json::Value) -> String {
    let mut v = serde_json::json!({ "ok": ok, "code": code, "message": message });
    if let (Some(o), serde_json::Value::Object(m)) = (v.as_object_mut(), more) {
        o.extend(m);
    }
    v.to_string()
}

fn control_answer(r: &ControlResponse) -> Result<String, Refused> {
    match r.code {
        control::code::OK | control::code::NO_CHANGE => Ok(answer_json(
            true,
            r.code,
            r.message(),
            serde_json::json!({ "active": law_name(r.active), "cycle": r.cycle }),
        )),
        _ => Err(Refused::Rig(r.message().to_owned())),
    }
}

/// The rig's law, cycle, q and drive state, and what this view lets a client do.
fn status(rig: &str, control: &str) -> Result<String, Refused> {
    let r = control::call(rig, ControlRequest::new(control::request::STATUS), TIMEOUT)
        .map_err(|e| Refused::Rig(e.to_string()))?;
    let b = bridge::call(rig, request::STATUS, TIMEOUT).map_err(|e| Refused::Rig(e.to_string()))?;
    Ok(answer_json(
        true,
        r.code,
        r.message(),
        serde_json::json!({
            "active": law_name(r.active), "cycle": r.cycle, "t_s": r.t_s, "q": r.q,
            "drive": drive_state(b.state), "miss_ratio": b.miss_ratio, "control": control,
        }),
    ))
}

fn drive_state(s: u32) -> &'static str {
    match s {
        bridge::drive_state::RUNNING => "running",
        bridge::drive_state::HOLDING => "holding",
        bridge::drive_state::SAFE_STOP => "safe stop",
        bridge::drive_state::STARTING => "starting",
        _ => "unknown",
    }
}

fn switch(rig: &str, a: &SwitchArgs) -> Result<String, Refused> {
    // As ftcctl: a name too long for the request is refused here; any other goes to the controller.
    if a.law.len() > control::LAW_BYTES {
        return Err(Refused::Args(format!(
            "unknown law `{}`; the laws are baseline, s-tsmc1, s-tsmc2",
            a.law
        )));
    }
    let req = ControlRequest::switch(&a.law, a.hard, a.blend.unwrap_or(0));
    control_answer(&control::call(rig, req, TIMEOUT).map_err(|e| Refused::Rig(e.to_string()))?)
}

fn bridge_call(rig: &str, kind: u32) -> Result<String, Refused> {
    let r = bridge::call(rig, kind, TIMEOUT).map_err(|e| Refused::Rig(e.to_string()))?;
    match r.code {
        bridge::code::OK => {
            Ok(answer_json(true, r.code, r.message(), serde_json::json!({ "drive": drive_state(r.state) })))
        }
        _ => Err(Refused::Rig(r.message().to_owned())),
    }
}

fn inject(rig: &str, a: &InjectArgs) -> Result<String, Refused> {
    if a.rho.is_none() && a.f_nm.is_none() {
        return Err(Refused::Args("fault inject: give rho, f_nm or both".to_owned()));
    }
    let (rho, f) = (a.rho.as_ref().map(Signal::text), a.f_nm.as_ref().map(Signal::text));
    let text = plant::fault_text(rho.as_deref(), f.as_deref())
        .map_err(|e| Refused::Args(format!("fault inject: {e}")))?;
    fault_call(rig, PlantRequest::new(plant::request::INJECT, a.joint, &text))
}

fn fault_call(rig: &str, req: PlantRequest) -> Result<String, Refused> {
    let r = plant::call(rig, req, TIMEOUT).map_err(|e| Refused::Rig(e.to_string()))?;
    match r.code {
        plant::code::OK => {
            Ok(answer_json(true, r.code, r.message(), serde_json::json!({ "faults": r.faults })))
        }
        _ => Err(Refused::Rig(r.message().to_owned())),
    }
}
