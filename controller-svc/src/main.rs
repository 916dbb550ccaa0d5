//! `controller-svc`: the controller as an iceoryx2 service. The service itself comes with the
//! three-process issue; until then the controller runs in process through `ftcctl sim`.

use std::process::ExitCode;

fn main() -> ExitCode {
    eprintln!(
        "controller-svc: the service is not built yet; run the controller in process with `ftcctl sim`"
    );
    ExitCode::FAILURE
}
