//! `ftcctl top`: a live front panel of a running rig in the terminal (ratatui on crossterm).
//!
//! Three threads, none of them the rig's: a poller asks the bridge and the controller for their
//! status several times a second (the same two requests as a `metrics` scrape, answered off the
//! rig's cycle threads; no stream is read, so `top` cannot slow the rig in real time or
//! lockstep); each key that changes the rig sends its request from a thread of its own and the
//! answer comes back to the screen; the screen thread reads keys and draws. The screen's logic is
//! in [`app`] and [`view`], tested with ratatui's `TestBackend`.

pub mod app;
pub mod view;

use crate::metrics::{RigClients, Scrape};
use crate::{runtime, Failure};
use app::{Action, Answer, App, Key, KeyOutcome};
use clap::Args;
use ftc_shared::ipc::bridge::{self as bridge_channel, request};
use ftc_shared::ipc::channel::running_rigs;
use ftc_shared::ipc::control::{self as control_channel, ControlRequest};
use ftc_shared::ipc::plant::fault_text;
use ftc_shared::ipc::plant::{self as plant_channel, PlantRequest};
use ratatui::crossterm::event::{self, Event, KeyCode, KeyEventKind, KeyModifiers};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::sync::Arc;
use std::time::Duration;

#[derive(Args, Debug)]
pub struct TopArgs {
    /// The rig (default: the one running on this host; with several, a picker).
    #[arg(long)]
    pub rig: Option<String>,
    /// Watch only: the keys that change the rig (switch, resume, stop, fault) are refused.
    #[arg(long)]
    pub read_only: bool,
    /// Refresh period (ms).
    #[arg(long, default_value_t = 200, value_parser = clap::value_parser!(u64).range(50..=5000))]
    pub refresh_ms: u64,
}

/// What the other threads tell the screen.
enum Message {
    Scrape(Box<Scrape>),
    Rigs(Vec<String>),
    Answer(Answer),
}

/// How long a request from `top` waits for its answer.
const TIMEOUT: Duration = Duration::from_millis(2000);

pub fn run(args: &TopArgs) -> Result<(), Failure> {
    let rig = match &args.rig {
        Some(r) => Some(r.clone()),
        None => match running_rigs().map_err(runtime)?.as_slice() {
            [one] => Some(one.clone()),
            _ => None,
        },
    };
    let mut app = App::new(rig, args.read_only);
    let (tx, rx) = mpsc::channel::<Message>();
    let stop = Arc::new(AtomicBool::new(false));
    let refresh = Duration::from_millis(args.refresh_ms);
    let mut terminal = ratatui::try_init().map_err(|e| runtime(format!("top needs a terminal: {e}")))?;
    let result = screen(&mut terminal, &mut app, (&tx, &rx), (&stop, refresh));
    stop.store(true, Ordering::Relaxed);
    ratatui::try_restore().map_err(|e| runtime(format!("restoring the terminal: {e}")))?;
    result
}

fn screen(
    terminal: &mut ratatui::DefaultTerminal,
    app: &mut App,
    (tx, rx): (&mpsc::Sender<Message>, &mpsc::Receiver<Message>),
    (stop, refresh): (&Arc<AtomicBool>, Duration),
) -> Result<(), Failure> {
    let mut polling = None;
    loop {
        if polling.is_none() {
            polling = match &app.rig {
                Some(rig) => Some(poll_rig(rig.clone(), tx.clone(), Arc::clone(stop), refresh)),
                None => {
                    let _ = tx.send(Message::Rigs(running_rigs().unwrap_or_default()));
                    None
                }
            };
        }
        while let Ok(m) = rx.try_recv() {
            match m {
                Message::Scrape(s) => app.on_scrape(*s),
                Message::Rigs(r) => app.on_rigs(r),
                Message::Answer(a) => app.on_answer(a),
            }
        }
        terminal.draw(|f| view::draw(f, app)).map_err(runtime)?;
        if !event::poll(refresh.min(Duration::from_millis(100))).map_err(runtime)? {
            continue;
        }
        let Event::Key(k) = event::read().map_err(runtime)? else { continue };
        if k.kind != KeyEventKind::Press {
            continue;
        }
        let key = match k.code {
            KeyCode::Char('c') if k.modifiers.contains(KeyModifiers::CONTROL) => return Ok(()),
            KeyCode::Char(c) => Key::Char(c),
            KeyCode::Enter => Key::Enter,
            KeyCode::Esc => Key::Esc,
            KeyCode::Backspace => Key::Backspace,
            KeyCode::Up => Key::Up,
            KeyCode::Down => Key::Down,
            _ => continue,
        };
        match app.on_key(key) {
            KeyOutcome::Quit => return Ok(()),
            KeyOutcome::Send(action) => {
                if let Some(rig) = app.rig.clone() {
                    send(rig, action, tx.clone());
                }
            }
            KeyOutcome::Nothing => {}
        }
    }
}

/// The poller: the rig's status every `refresh`, until `stop`.
fn poll_rig(
    rig: String,
    tx: mpsc::Sender<Message>,
    stop: Arc<AtomicBool>,
    refresh: Duration,
) -> std::thread::JoinHandle<()> {
    std::thread::spawn(move || {
        let mut clients = RigClients::new(&rig);
        while !stop.load(Ordering::Relaxed) {
            let started = std::time::Instant::now();
            let scrape = clients.scrape(refresh.max(Duration::from_millis(250)));
            if tx.send(Message::Scrape(Box::new(scrape))).is_err() {
                return;
            }
            std::thread::sleep(refresh.saturating_sub(started.elapsed()));
        }
    })
}

/// One request that changes the rig, from a thread of its own; its answer goes to the screen.
fn send(rig: String, action: Action, tx: mpsc::Sender<Message>) {
    std::thread::spawn(move || {
        let answer = match answer(&rig, &action) {
            Ok(text) => Answer { ok: true, text },
            Err(text) => Answer { ok: false, text },
        };
        let _ = tx.send(Message::Answer(answer));
    });
}

fn answer(rig: &str, action: &Action) -> Result<String, String> {
    let show = |e: &dyn std::fmt::Display| e.to_string();
    match action {
        Action::Switch { law, hard } => {
            let r = control_channel::call(rig, ControlRequest::switch(law.as_str(), *hard, 0), TIMEOUT)
                .map_err(|e| show(&e))?;
            let ok = matches!(r.code, control_channel::code::OK | control_channel::code::NO_CHANGE);
            if ok {
                Ok(r.message().to_owned())
            } else {
                Err(r.message().to_owned())
            }
        }
        Action::Resume | Action::Stop => {
            let kind = if *action == Action::Resume { request::RESUME } else { request::STOP };
            let r = bridge_channel::call(rig, kind, TIMEOUT).map_err(|e| show(&e))?;
            if r.code == bridge_channel::code::OK {
                Ok(r.message().to_owned())
            } else {
                Err(r.message().to_owned())
            }
        }
        Action::Inject { joint, rho, f_nm } => {
            let text = fault_text(rho.as_deref(), f_nm.as_deref())?;
            plant(rig, PlantRequest::new(plant_channel::request::INJECT, *joint, &text))
        }
        Action::Clear { joint } => {
            plant(rig, PlantRequest::new(plant_channel::request::CLEAR, joint.unwrap_or(0), ""))
        }
    }
}

fn plant(rig: &str, req: PlantRequest) -> Result<String, String> {
    let r = plant_channel::call(rig, req, TIMEOUT).map_err(|e| e.to_string())?;
    if r.code == plant_channel::code::OK {
        Ok(r.message().to_owned())
    } else {
        Err(r.message().to_owned())
    }
}

#[cfg(test)]
mod tests;
