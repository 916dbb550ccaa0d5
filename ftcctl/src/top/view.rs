//! `ftcctl top`'s screen, drawn from [`App`] alone: the rig's state and why, the law, cycle and
//! time, the deadline counts and miss ratio beside the machine's floor, latency since the start
//! and over the last seconds, per joint q_d, q, e with a sparkline, τ commanded and applied, φ̂
//! against the ESO's thresholds, the latest safe stops, the keys and the last answer.

use super::app::{App, FaultStep, Prompt, HISTORY};
use crate::client::{law_name, recent_stops, state_name};
use controller_svc::control::supervisor::Mode;
use ftc_shared::ipc::bridge::{drive_state, BridgeResponse, RECENT_S};
use ftc_shared::ipc::control::ControlResponse;
use ftc_shared::JOINTS;
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::{Color, Modifier, Style};
use ratatui::text::{Line, Span};
use ratatui::widgets::{Block, Borders, Cell, Paragraph, Row, Sparkline, Table};
use ratatui::Frame;

pub fn draw(frame: &mut Frame, app: &App) {
    let Some(rig) = &app.rig else { return picker(frame, app) };
    let [head, joints, lines, stops, foot] = Layout::vertical([
        Constraint::Length(6),
        Constraint::Length(JOINTS as u16 + 3),
        Constraint::Length(JOINTS as u16 + 2),
        Constraint::Length(6),
        Constraint::Length(5),
    ])
    .areas(frame.area());
    header(frame, head, rig, app);
    if let (Some(b), Some(c)) = (&app.bridge, &app.controller) {
        joint_table(frame, joints, c);
        sparklines(frame, lines, app);
        safe_stops(frame, stops, b);
    } else if app.bridge.is_some() {
        let p = Paragraph::new("the controller does not answer: no joint figures")
            .block(Block::default().borders(Borders::ALL).title(" joints "));
        frame.render_widget(p, joints);
    }
    footer(frame, foot, app);
}

fn picker(frame: &mut Frame, app: &App) {
    let mut lines = vec![Line::from("ftc top: pick a rig (↑ ↓, Enter; q quits)"), Line::from("")];
    if app.rigs.is_empty() {
        lines.push(Line::from("no rig is running on this host; waiting for one…"));
    }
    for (i, r) in app.rigs.iter().enumerate() {
        let style = if i == app.picked {
            Style::default().add_modifier(Modifier::REVERSED)
        } else {
            Style::default()
        };
        lines.push(Line::styled(format!("  {r}"), style));
    }
    frame.render_widget(
        Paragraph::new(lines).block(Block::default().borders(Borders::ALL).title(" ftc top ")),
        frame.area(),
    );
}

fn state_style(b: &BridgeResponse) -> Style {
    let color = match b.state {
        drive_state::RUNNING => Color::Green,
        drive_state::HOLDING => Color::Yellow,
        drive_state::SAFE_STOP => Color::Red,
        _ => Color::Cyan,
    };
    Style::default().fg(color).add_modifier(Modifier::BOLD)
}

fn header(frame: &mut Frame, area: Rect, rig: &str, app: &App) {
    let title = format!(" ftc top · rig {rig} ");
    let block = Block::default().borders(Borders::ALL).title(title);
    let Some(b) = &app.bridge else {
        let n = app.gone_for.unwrap_or(0);
        let lines = vec![
            Line::styled(
                format!("rig {rig} is gone: its bridge has not answered for {n} refreshes"),
                Style::default().fg(Color::Red).add_modifier(Modifier::BOLD),
            ),
            Line::from("nothing it said before is shown; top waits for it to come back"),
        ];
        return frame.render_widget(Paragraph::new(lines).block(block), area);
    };
    let mut state = vec![Span::styled(state_name(b.state).to_owned(), state_style(b))];
    if !b.message().is_empty() {
        state.push(Span::raw(format!(" · {}", b.message())));
    }
    if app.back {
        state.push(Span::styled("  (the rig is back)", Style::default().fg(Color::Green)));
    }
    let law = match &app.controller {
        Some(c) if c.blend < 1.0 => {
            format!(
                "law {} (blending from {}: {:.0} %)",
                law_name(c.active),
                law_name(c.from),
                c.blend * 100.0
            )
        }
        Some(c) => format!("law {}", law_name(c.active)),
        None => "law ? (the controller does not answer)".to_owned(),
    };
    // The supervisor's state beside the law, when it runs the rig.
    let law = match app.controller.as_ref().and_then(|c| Some((c, Mode::from_code(c.supervisor)?))) {
        Some((c, m)) => {
            let n: u64 = c.auto_switches.iter().sum();
            format!("{law} · supervisor {m} ({n} automatic switches)")
        }
        None => law,
    };
    let t_s = b.cycle as f64 / b.rate_hz.max(1e-9);
    let floor = if b.floor_miss_ratio.is_finite() {
        format!(" · floor miss ratio {:.2e}", b.floor_miss_ratio)
    } else {
        " · floor: none (lockstep)".to_owned()
    };
    let floor_jitter = if b.floor_wake_jitter_p99_us.is_finite() {
        format!(" · floor wake-up jitter p99 {:.1} µs", b.floor_wake_jitter_p99_us)
    } else {
        String::new()
    };
    let lines = vec![
        Line::from(state),
        Line::from(format!(
            "{law} · cycle {} of {} · t {t_s:.2} s · {} Hz",
            b.cycle, b.cycles_total, b.rate_hz
        )),
        Line::from(format!(
            "on time {} · late {} · missed {} · miss ratio {:.2e}{floor} · safe stops {} · overruns {}",
            b.on_time, b.late, b.missed, b.miss_ratio, b.safe_stops, b.overruns
        )),
        Line::from(format!(
            "latency p50/p99/max {:.0}/{:.0}/{:.0} µs since start · {:.0}/{:.0}/{:.0} µs last {RECENT_S:.0} s{floor_jitter}",
            b.latency_p50_us,
            b.latency_p99_us,
            b.latency_max_us,
            b.recent_latency_p50_us,
            b.recent_latency_p99_us,
            b.recent_latency_max_us
        )),
    ];
    frame.render_widget(Paragraph::new(lines).block(block), area);
}

fn threshold(lower: f64, upper: f64) -> String {
    if lower.is_finite() || upper.is_finite() {
        let f = |v: f64| if v.is_finite() { format!("{v:.1}") } else { "–".to_owned() };
        format!("[{}, {}]", f(lower), f(upper))
    } else {
        "unset".to_owned()
    }
}

fn joint_table(frame: &mut Frame, area: Rect, c: &ControlResponse) {
    let header = Row::new([
        "joint",
        "q_d rad",
        "q rad",
        "e mrad",
        "τ cmd N·m",
        "τ applied N·m",
        "φ̂ rad/s²",
        "detect φ̂ outside",
    ])
    .style(Style::default().add_modifier(Modifier::BOLD));
    let rows = (0..JOINTS).map(|i| {
        let outside = (c.phi_upper[i].is_finite() && c.phi_hat[i] > c.phi_upper[i])
            || (c.phi_lower[i].is_finite() && c.phi_hat[i] < c.phi_lower[i]);
        let phi_style = if outside { Style::default().fg(Color::Red) } else { Style::default() };
        Row::new([
            Cell::from(format!("{}", i + 1)),
            Cell::from(format!("{:+.4}", c.q_des[i])),
            Cell::from(format!("{:+.4}", c.q[i])),
            Cell::from(format!("{:+.3}", c.e[i] * 1e3)),
            Cell::from(format!("{:+.1}", c.tau_nm[i])),
            Cell::from(format!("{:+.1}", c.tau_applied_nm[i])),
            Cell::from(format!("{:+.2}", c.phi_hat[i])).style(phi_style),
            Cell::from(threshold(c.phi_lower[i], c.phi_upper[i])),
        ])
    });
    let widths = [6, 10, 10, 9, 11, 14, 11, 18].map(Constraint::Length);
    let table = Table::new(rows, widths)
        .header(header)
        .block(Block::default().borders(Borders::ALL).title(" joints "));
    frame.render_widget(table, area);
}

fn sparklines(frame: &mut Frame, area: Rect, app: &App) {
    let block = Block::default()
        .borders(Borders::ALL)
        .title(format!(" |e| per joint, the last {HISTORY} refreshes "));
    let inner = block.inner(area);
    frame.render_widget(block, area);
    let rows = Layout::vertical([Constraint::Length(1); JOINTS]).split(inner);
    for (i, row) in rows.iter().enumerate() {
        let [label, line] = Layout::horizontal([Constraint::Length(24), Constraint::Min(1)]).areas(*row);
        let h = &app.history[i];
        let max = h.iter().copied().max().unwrap_or(0);
        frame.render_widget(
            Paragraph::new(format!("joint {} max {:.3} mrad", i + 1, max as f64 / 1e3)),
            label,
        );
        let data: Vec<u64> = h.iter().copied().collect();
        frame.render_widget(Sparkline::default().data(&data).max(max.max(1)), line);
    }
}

fn safe_stops(frame: &mut Frame, area: Rect, b: &BridgeResponse) {
    let stops = recent_stops(b);
    let mut lines: Vec<Line> = stops
        .iter()
        .map(|s| Line::from(format!("cycle {}: {}", s["cycle"], s["code"].as_str().unwrap_or("?"))))
        .collect();
    if lines.is_empty() {
        lines.push(Line::from("none"));
    }
    let title = format!(" latest safe stops ({} in all) ", b.safe_stops);
    frame.render_widget(
        Paragraph::new(lines).block(Block::default().borders(Borders::ALL).title(title)),
        area,
    );
}

fn footer(frame: &mut Frame, area: Rect, app: &App) {
    let keys = if app.read_only {
        "read-only · q quit".to_owned()
    } else {
        format!(
            "1 baseline · 2 s-tsmc1 · 3 s-tsmc2 ({}; h toggles) · r resume · s stop · f fault · c clear faults · q quit",
            if app.hard { "hard" } else { "bumpless" }
        )
    };
    let answer = |a: &super::app::Answer| {
        Line::styled(a.text.clone(), Style::default().fg(if a.ok { Color::Reset } else { Color::Red }))
    };
    let mut lines = vec![Line::from(keys)];
    match &app.prompt {
        Some(prompt) => {
            lines.push(match prompt {
                Prompt::ConfirmStop => Line::styled(
                    "operator stop: zero torque and brake until resume. Stop? y / n",
                    Style::default().fg(Color::Yellow),
                ),
                Prompt::Clear { joint } => {
                    Line::from(format!("clear the faults of joint (Enter for every joint): {joint}_"))
                }
                Prompt::Fault { step, joint, rho, f_nm } => Line::from(match step {
                    FaultStep::Joint => format!("fault: joint (1–{JOINTS}), Esc cancels: {joint}_"),
                    FaultStep::Rho => {
                        format!("fault on joint {joint}: ρ, loss of effectiveness (empty: none): {rho}_")
                    }
                    FaultStep::FNm => {
                        format!("fault on joint {joint}, ρ {rho}: f in N·m (empty: none): {f_nm}_")
                    }
                }),
            });
            // A refused entry stays in view while the prompt asks again.
            lines.extend(app.answer.as_ref().filter(|a| !a.ok).map(answer));
        }
        None => lines.extend(app.answer.as_ref().map(answer)),
    }
    let p = Paragraph::new(lines).block(Block::default().borders(Borders::ALL).title(" keys "));
    frame.render_widget(p, area);
}
