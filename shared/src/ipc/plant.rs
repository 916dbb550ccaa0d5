//! The plant's request-response service on `ftc/<rig>/plant` (beside the PlantFrame stream of the
//! same name), for test rigs: inject or clear an actuator fault while the arm moves — a live demo
//! of fault tolerance. A fault is written in the config's `[[plant.fault]]` vocabulary (TOML, e.g.
//! `rho = [{ kind = "constant", value = 0.3 }]`, `f_nm = [...]`) and starts when it arrives; the
//! plant checks it with the config's own checks, so it is refused with the same messages.

use crate::config::{ConfigError, FaultSection, RigConfig};
use crate::ipc::channel::{self, read_text, write_text, CallError, Relay, MESSAGE_BYTES};
use crate::model::expression::Signal;
use crate::model::fault::FaultSchedule;
use iceoryx2::prelude::*;
use serde::Deserialize;
use std::time::Duration;

/// `PlantRequest::kind`.
pub mod request {
    /// Add the fault in `text` on `joint`, from now on.
    pub const INJECT: u32 = 1;
    /// Remove every fault on `joint` (0: on every joint), scheduled ones too.
    pub const CLEAR: u32 = 2;
    /// The faults in force.
    pub const LIST: u32 = 3;
}

/// `PlantResponse::code`.
pub mod code {
    pub const OK: u32 = 0;
    pub const REFUSED: u32 = 1;
    pub const UNKNOWN_REQUEST: u32 = 2;
    pub const MALFORMED: u32 = 4;
}

/// Room for a fault's TOML text.
pub const TEXT_BYTES: usize = 440;

#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
#[type_name("ftc::PlantRequest/v1")]
pub struct PlantRequest {
    pub kind: u32,
    /// 1-based, as in the paper and the config.
    pub joint: u32,
    pub text: [u8; TEXT_BYTES],
}

impl PlantRequest {
    pub fn new(kind: u32, joint: u32, text: &str) -> Self {
        let mut r = PlantRequest { kind, joint, text: [0; TEXT_BYTES] };
        write_text(&mut r.text, text);
        r
    }
}

#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
#[type_name("ftc::PlantResponse/v1")]
pub struct PlantResponse {
    /// The plant's time when it answered.
    pub t_s: f64,
    pub code: u32,
    /// Faults in force after the request.
    pub faults: u32,
    pub message: [u8; MESSAGE_BYTES],
}

impl PlantResponse {
    pub fn new(code: u32, t_s: f64, faults: usize, message: &str) -> Self {
        let mut r = PlantResponse { t_s, code, faults: faults as u32, message: [0; MESSAGE_BYTES] };
        write_text(&mut r.message, message);
        r
    }

    pub fn message(&self) -> &str {
        read_text(&self.message).unwrap_or("")
    }
}

/// The fault of an INJECT request: a `[[plant.fault]]` entry without joint and onset.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct LiveFault {
    #[serde(default)]
    rho: Signal,
    #[serde(default)]
    f_nm: Signal,
}

/// Why a fault request was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FaultRequestError {
    #[error("the fault text is not UTF-8")]
    NotText,
    #[error("the fault is not in the [[plant.fault]] vocabulary: {0}")]
    Parse(String),
    #[error(transparent)]
    Invalid(#[from] ConfigError),
    #[error("the fault sets neither rho nor f_nm")]
    Empty,
}

/// The schedule after injecting the request's fault at `now_s` into `current`, checked as the
/// config checks `[[plant.fault]]` (joint range, finite numbers, Σρ < 1 on the joint).
pub fn inject(
    cfg: &RigConfig,
    current: &FaultSchedule,
    req: &PlantRequest,
    now_s: f64,
) -> Result<FaultSchedule, FaultRequestError> {
    let text = read_text(&req.text).ok_or(FaultRequestError::NotText)?;
    let live: LiveFault =
        toml::from_str(text).map_err(|e| FaultRequestError::Parse(e.message().to_owned()))?;
    if live.rho.0.is_empty() && live.f_nm.0.is_empty() {
        return Err(FaultRequestError::Empty);
    }
    // The config's checks, over the faults in force plus the new one.
    let mut sections: Vec<FaultSection> = current
        .faults
        .iter()
        .map(|f| FaultSection {
            joint: f.joint + 1,
            onset_s: f.onset_s,
            until_s: f.until_s,
            rho: f.rho.clone(),
            f_nm: f.bias_nm.clone(),
        })
        .collect();
    sections.push(FaultSection {
        joint: req.joint as usize,
        onset_s: now_s.max(0.0),
        until_s: None,
        rho: live.rho,
        f_nm: live.f_nm,
    });
    Ok(crate::config::sections::faults::<{ crate::JOINTS }>(&cfg.checker(), &sections)?)
}

/// Serves `ftc/<rig>/plant` from its own thread; the plant's loop answers with `Relay::poll`.
pub fn relay(
    rig: &str,
    stop: crate::platform::stop::StopFlag,
) -> std::io::Result<Relay<PlantRequest, PlantResponse>> {
    Relay::spawn(rig, "plant", "plant", stop, || {
        PlantResponse::new(code::REFUSED, 0.0, 0, "the plant is busy; ask again")
    })
}

/// Sends one request to the rig's plant and waits up to `timeout` for its answer.
pub fn call(rig: &str, request: PlantRequest, timeout: Duration) -> Result<PlantResponse, CallError> {
    channel::call(rig, "plant", request, timeout)
}

/// A command-line signal: a number is a constant; otherwise terms in the config's vocabulary.
fn signal_toml(key: &str, value: &str) -> String {
    let v = value.trim();
    if v.parse::<f64>().is_ok() {
        format!("{key} = [{{ kind = \"constant\", value = {v} }}]\n")
    } else if v.starts_with('[') {
        format!("{key} = {v}\n")
    } else {
        format!("{key} = [{v}]\n")
    }
}

/// A fault's ρ and f as the plant's request text, refused when it does not fit the request.
pub fn fault_text(rho: Option<&str>, f_nm: Option<&str>) -> Result<String, String> {
    let mut text = String::new();
    if let Some(r) = rho {
        text.push_str(&signal_toml("rho", r));
    }
    if let Some(f) = f_nm {
        text.push_str(&signal_toml("f_nm", f));
    }
    if text.len() > TEXT_BYTES {
        return Err(format!("the fault is {} bytes as TOML; at most {}", text.len(), TEXT_BYTES));
    }
    Ok(text)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn cfg() -> RigConfig {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/paper-sim.toml");
        RigConfig::load(&path).expect("paper config")
    }

    #[test]
    fn a_live_fault_starts_now_on_its_joint() {
        let cfg = cfg();
        let req = PlantRequest::new(request::INJECT, 3, r#"f_nm = [{ kind = "constant", value = -40.0 }]"#);
        let s = inject(&cfg, &FaultSchedule::default(), &req, 7.5).expect("valid");
        assert_eq!(s.faults.len(), 1);
        assert_eq!((s.faults[0].joint, s.faults[0].onset_s), (2, 7.5));
        assert_eq!(s.bias_nm::<3>(7.4)[2], 0.0);
        assert_eq!(s.bias_nm::<3>(7.6)[2], -40.0);
    }

    #[test]
    fn bad_faults_are_refused_with_the_config_messages() {
        let cfg = cfg();
        let none = FaultSchedule::default();
        let bad =
            |joint, text: &str| inject(&cfg, &none, &PlantRequest::new(request::INJECT, joint, text), 0.0);
        let msg = |r: Result<FaultSchedule, FaultRequestError>| r.expect_err("refused").to_string();
        assert!(msg(bad(4, "f_nm = 1.0")).contains("not in the"), "a number is not a signal");
        assert!(msg(bad(4, r#"f_nm = [{ kind = "constant", value = 1.0 }]"#)).contains("1 to 3"));
        assert!(msg(bad(2, r#"rho = [{ kind = "constant", value = 1.0 }]"#)).contains("ρ(t) < 1"));
        assert!(msg(bad(2, r#"wobble = 3"#)).contains("wobble"));
        assert!(msg(bad(2, "")).contains("neither"));
    }

    #[test]
    fn the_rho_bound_counts_the_faults_in_force() {
        let cfg = cfg();
        let r = PlantRequest::new(request::INJECT, 2, r#"rho = [{ kind = "constant", value = 0.5 }]"#);
        let once = inject(&cfg, &FaultSchedule::default(), &r, 1.0).expect("0.5 alone is fine");
        assert!(inject(&cfg, &once, &r, 2.0).is_err(), "0.5 + 0.5 reaches total loss");
    }
}
