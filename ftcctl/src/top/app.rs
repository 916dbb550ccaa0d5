//! `ftcctl top`'s state: what the rig last said, the history for the sparklines, the operator's
//! keys and prompts, and the answers. No terminal and no IPC here: a key gives an [`Action`] for
//! the link to send, an answer comes back with [`App::on_answer`].

use crate::metrics::Scrape;
use ftc_shared::config::control::LawName;
use ftc_shared::ipc::bridge::BridgeResponse;
use ftc_shared::ipc::control::ControlResponse;
use ftc_shared::JOINTS;
use std::collections::VecDeque;

/// Samples of |e| the sparklines keep (at 5 refreshes a second: 12 s).
pub const HISTORY: usize = 60;

/// What a key asks the rig to do.
#[derive(Clone, Debug, PartialEq)]
pub enum Action {
    Switch { law: LawName, hard: bool },
    Resume,
    Stop,
    Inject { joint: u32, rho: Option<String>, f_nm: Option<String> },
    Clear { joint: Option<u32> },
}

impl Action {
    /// What the screen says while the request is on its way.
    fn sent(&self) -> String {
        match self {
            Action::Switch { law, hard } => {
                format!("switch to {law} ({}) sent…", if *hard { "hard" } else { "bumpless" })
            }
            Action::Resume => "resume sent…".into(),
            Action::Stop => "operator stop sent…".into(),
            Action::Inject { joint, .. } => format!("fault on joint {joint} sent…"),
            Action::Clear { joint: Some(j) } => format!("clear the faults of joint {j} sent…"),
            Action::Clear { joint: None } => "clear every fault sent…".into(),
        }
    }
}

/// What a key did.
#[derive(Clone, Debug, PartialEq)]
pub enum KeyOutcome {
    Nothing,
    Send(Action),
    Quit,
}

/// The keys `top` reads (the runner maps the terminal's to these).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Key {
    Char(char),
    Enter,
    Esc,
    Backspace,
    Up,
    Down,
}

/// A prompt that takes over the keys until it is answered or abandoned (Esc).
#[derive(Clone, Debug, PartialEq)]
pub enum Prompt {
    ConfirmStop,
    /// Inject a fault: joint, then ρ, then f (N·m); an empty ρ or f leaves it out.
    Fault {
        step: FaultStep,
        joint: String,
        rho: String,
        f_nm: String,
    },
    /// Clear faults: a joint, or empty for all.
    Clear {
        joint: String,
    },
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FaultStep {
    Joint,
    Rho,
    FNm,
}

/// The last answer to the operator, and whether it was a refusal.
#[derive(Clone, Debug, PartialEq)]
pub struct Answer {
    pub ok: bool,
    pub text: String,
}

/// The screen's whole state.
#[derive(Debug)]
pub struct App {
    /// The rig watched; `None` while the operator picks one.
    pub rig: Option<String>,
    /// Rigs running on this host, for the picker.
    pub rigs: Vec<String>,
    pub picked: usize,
    pub read_only: bool,
    /// The next switch is hard (`h` toggles).
    pub hard: bool,
    pub bridge: Option<BridgeResponse>,
    pub controller: Option<ControlResponse>,
    /// The rig has not answered since this many refreshes (`None`: it answers).
    pub gone_for: Option<u64>,
    /// It answers again after being gone (shown until the next key or answer).
    pub back: bool,
    /// |e| per joint in µrad, oldest first.
    pub history: [VecDeque<u64>; JOINTS],
    pub prompt: Option<Prompt>,
    pub answer: Option<Answer>,
}

impl App {
    pub fn new(rig: Option<String>, read_only: bool) -> Self {
        App {
            rig,
            rigs: Vec::new(),
            picked: 0,
            read_only,
            hard: false,
            bridge: None,
            controller: None,
            gone_for: None,
            back: false,
            history: Default::default(),
            prompt: None,
            answer: None,
        }
    }

    /// A refresh: what the rig said now.
    pub fn on_scrape(&mut self, scrape: Scrape) {
        match scrape.bridge {
            Some(b) => {
                self.back |= self.gone_for.is_some();
                self.gone_for = None;
                self.bridge = Some(b);
            }
            None => {
                // Gone: nothing it said before is shown as if it were current.
                self.gone_for = Some(self.gone_for.map_or(1, |n| n + 1));
                self.back = false;
                self.bridge = None;
            }
        }
        self.controller = scrape.controller;
        if let Some(c) = &self.controller {
            for (h, e) in self.history.iter_mut().zip(c.e) {
                if h.len() == HISTORY {
                    h.pop_front();
                }
                h.push_back((e.abs() * 1e6).round() as u64);
            }
        }
    }

    /// The rigs running on this host (for the picker).
    pub fn on_rigs(&mut self, rigs: Vec<String>) {
        self.rigs = rigs;
        self.picked = self.picked.min(self.rigs.len().saturating_sub(1));
    }

    pub fn on_answer(&mut self, answer: Answer) {
        self.answer = Some(answer);
    }

    /// One key.
    pub fn on_key(&mut self, key: Key) -> KeyOutcome {
        if self.rig.is_none() {
            return self.pick(key);
        }
        if let Some(prompt) = self.prompt.take() {
            return self.prompted(prompt, key);
        }
        self.answer = None;
        self.back = false;
        let changes = |app: &mut App, action: Action| {
            if app.read_only {
                app.answer = Some(Answer {
                    ok: false,
                    text: format!(
                        "refused: top runs with --read-only ({})",
                        action.sent().trim_end_matches(" sent…")
                    ),
                });
                KeyOutcome::Nothing
            } else {
                app.answer = Some(Answer { ok: true, text: action.sent() });
                KeyOutcome::Send(action)
            }
        };
        match key {
            Key::Char('q') | Key::Esc => KeyOutcome::Quit,
            Key::Char(c @ '1'..='3') => {
                let law = LawName::ALL[usize::from(c as u8 - b'1')];
                let hard = std::mem::take(&mut self.hard);
                changes(self, Action::Switch { law, hard })
            }
            Key::Char('h') => {
                self.hard = !self.hard;
                let text = if self.hard {
                    "the next switch is hard (no blend)"
                } else {
                    "the next switch is bumpless"
                };
                self.answer = Some(Answer { ok: true, text: text.into() });
                KeyOutcome::Nothing
            }
            Key::Char('r') => changes(self, Action::Resume),
            Key::Char(c @ ('s' | 'f' | 'c')) if self.read_only => {
                let what = match c {
                    's' => "operator stop",
                    'f' => "fault injection",
                    _ => "clearing faults",
                };
                self.answer =
                    Some(Answer { ok: false, text: format!("refused: top runs with --read-only ({what})") });
                KeyOutcome::Nothing
            }
            Key::Char('s') => {
                self.prompt = Some(Prompt::ConfirmStop);
                KeyOutcome::Nothing
            }
            Key::Char('f') => {
                self.prompt = Some(Prompt::Fault {
                    step: FaultStep::Joint,
                    joint: String::new(),
                    rho: String::new(),
                    f_nm: String::new(),
                });
                KeyOutcome::Nothing
            }
            Key::Char('c') => {
                self.prompt = Some(Prompt::Clear { joint: String::new() });
                KeyOutcome::Nothing
            }
            _ => KeyOutcome::Nothing,
        }
    }

    fn pick(&mut self, key: Key) -> KeyOutcome {
        match key {
            Key::Char('q') | Key::Esc => KeyOutcome::Quit,
            Key::Up => {
                self.picked = self.picked.saturating_sub(1);
                KeyOutcome::Nothing
            }
            Key::Down => {
                self.picked = (self.picked + 1).min(self.rigs.len().saturating_sub(1));
                KeyOutcome::Nothing
            }
            Key::Enter => {
                self.rig = self.rigs.get(self.picked).cloned();
                KeyOutcome::Nothing
            }
            _ => KeyOutcome::Nothing,
        }
    }

    fn prompted(&mut self, prompt: Prompt, key: Key) -> KeyOutcome {
        if key == Key::Esc {
            self.answer = Some(Answer { ok: true, text: "cancelled".into() });
            return KeyOutcome::Nothing;
        }
        match prompt {
            Prompt::ConfirmStop => {
                if key == Key::Char('y') {
                    self.answer = Some(Answer { ok: true, text: Action::Stop.sent() });
                    KeyOutcome::Send(Action::Stop)
                } else {
                    self.answer = Some(Answer { ok: true, text: "stop cancelled".into() });
                    KeyOutcome::Nothing
                }
            }
            Prompt::Clear { mut joint } => {
                if key != Key::Enter {
                    edit(&mut joint, key);
                    self.prompt = Some(Prompt::Clear { joint });
                    return KeyOutcome::Nothing;
                }
                match joint_number(&joint, true) {
                    Ok(joint) => {
                        let action = Action::Clear { joint };
                        self.answer = Some(Answer { ok: true, text: action.sent() });
                        KeyOutcome::Send(action)
                    }
                    Err(e) => self.refuse_input(e, Prompt::Clear { joint: String::new() }),
                }
            }
            Prompt::Fault { step, mut joint, mut rho, mut f_nm } => {
                let field = match step {
                    FaultStep::Joint => &mut joint,
                    FaultStep::Rho => &mut rho,
                    FaultStep::FNm => &mut f_nm,
                };
                if key != Key::Enter {
                    edit(field, key);
                    self.prompt = Some(Prompt::Fault { step, joint, rho, f_nm });
                    return KeyOutcome::Nothing;
                }
                let again = |step| Prompt::Fault {
                    step,
                    joint: String::new(),
                    rho: String::new(),
                    f_nm: String::new(),
                };
                match step {
                    FaultStep::Joint => match joint_number(&joint, false) {
                        Ok(_) => {
                            self.prompt = Some(Prompt::Fault { step: FaultStep::Rho, joint, rho, f_nm });
                            KeyOutcome::Nothing
                        }
                        Err(e) => self.refuse_input(e, again(FaultStep::Joint)),
                    },
                    FaultStep::Rho => {
                        self.prompt = Some(Prompt::Fault { step: FaultStep::FNm, joint, rho, f_nm });
                        KeyOutcome::Nothing
                    }
                    FaultStep::FNm => {
                        let (rho, f_nm) = (nonempty(rho), nonempty(f_nm));
                        if rho.is_none() && f_nm.is_none() {
                            return self.refuse_input("give ρ, f or both".into(), again(FaultStep::Joint));
                        }
                        let joint = joint_number(&joint, false).ok().flatten().unwrap_or(1);
                        let action = Action::Inject { joint, rho, f_nm };
                        self.answer = Some(Answer { ok: true, text: action.sent() });
                        KeyOutcome::Send(action)
                    }
                }
            }
        }
    }

    fn refuse_input(&mut self, why: String, again: Prompt) -> KeyOutcome {
        self.answer = Some(Answer { ok: false, text: why });
        self.prompt = Some(again);
        KeyOutcome::Nothing
    }
}

fn edit(field: &mut String, key: Key) {
    match key {
        Key::Char(c) if field.len() < 64 => field.push(c),
        Key::Backspace => {
            field.pop();
        }
        _ => {}
    }
}

fn nonempty(s: String) -> Option<String> {
    let t = s.trim();
    (!t.is_empty()).then(|| t.to_owned())
}

/// A 1-based joint; empty is "every joint" where `empty_is_all`.
fn joint_number(text: &str, empty_is_all: bool) -> Result<Option<u32>, String> {
    match text.trim() {
        "" if empty_is_all => Ok(None),
        t => match t.parse::<u32>() {
            Ok(j) if (1..=JOINTS as u32).contains(&j) => Ok(Some(j)),
            _ => Err(format!("joint `{t}`: a number from 1 to {JOINTS}")),
        },
    }
}
