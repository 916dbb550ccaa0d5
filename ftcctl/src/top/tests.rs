//! The screen's logic on ratatui's `TestBackend`: what a state, a stop, a key and an answer put on
//! the screen, and what each key sends.

use super::app::{Action, Answer, App, Key, KeyOutcome};
use super::view;
use crate::metrics::Scrape;
use ftc_shared::config::control::LawName;
use ftc_shared::ipc::bridge::{code, drive_state, BridgeResponse};
use ftc_shared::ipc::control::{self as control_channel, ControlResponse};
use ftc_shared::monitor::deadline::StopCause;
use ratatui::backend::TestBackend;
use ratatui::Terminal;

fn screen(app: &App) -> String {
    let mut t = Terminal::new(TestBackend::new(130, 32)).unwrap();
    t.draw(|f| view::draw(f, app)).unwrap();
    t.backend().to_string()
}

fn running() -> Scrape {
    let mut b = BridgeResponse::new(code::OK, "");
    (b.cycle, b.cycles_total, b.rate_hz, b.on_time, b.late, b.missed) = (1500, 10_000, 500.0, 1490, 4, 6);
    b.miss_ratio = 10.0 / 1500.0;
    (b.floor_miss_ratio, b.floor_wake_jitter_p99_us) = (0.002, 11.5);
    (b.latency_p50_us, b.latency_p99_us, b.latency_max_us) = (40.0, 70.0, 180.0);
    let mut c = ControlResponse::new(control_channel::code::OK, "");
    c.active = u32::from(LawName::STsmc2.id());
    c.q_des = [0.1, 0.2, 0.3];
    c.q = [0.1004, 0.1992, 0.3];
    c.e = [-0.0004, 0.0008, 0.0];
    c.tau_nm = [12.5, -40.0, 3.0];
    c.tau_applied_nm = [12.4, -39.0, 3.1];
    c.phi_hat = [0.1, -12.0, 0.2];
    (c.phi_lower, c.phi_upper) = ([-5.0; 3], [5.0; 3]);
    Scrape { bridge: Some(b), controller: Some(c) }
}

fn stopped() -> Scrape {
    let mut s = running();
    let b = s.bridge.as_mut().unwrap();
    b.state = drive_state::SAFE_STOP;
    b.safe_stops = 1;
    b.set_message("safe stop since cycle 1490: plant lost: no fresh plant frame");
    (b.recent_stop_cycle[0], b.recent_stop_cause[0]) = (1490, StopCause::PlantLost.index() as u32 + 1);
    s
}

#[test]
fn the_screen_shows_the_state_the_law_the_miss_ratio_and_the_joints() {
    let mut app = App::new(Some("lab".into()), false);
    app.on_scrape(running());
    let s = screen(&app);
    for want in [
        "rig lab",
        "running",
        "law s-tsmc2",
        "cycle 1500 of 10000",
        "miss ratio 6.67e-3",
        "floor miss ratio 2.00e-3",
        "floor wake-up jitter p99 11.5 µs",
        "latency p50/p99/max 40/70/180 µs",
        "+0.1004",
        "-40.0",
        "-39.0",
        "[-5.0, 5.0]",
        "joint 2 max 0.800 mrad",
    ] {
        assert!(s.contains(want), "{want:?} missing from\n{s}");
    }
}

#[test]
fn a_safe_stop_shows_with_its_cause_and_a_gone_rig_shows_nothing_stale() {
    let mut app = App::new(Some("lab".into()), false);
    app.on_scrape(running());
    app.on_scrape(stopped());
    let s = screen(&app);
    assert!(s.contains("safe stop · safe stop since cycle 1490: plant lost"), "{s}");
    assert!(s.contains("cycle 1490: plant_lost"), "the latest stops: {s}");
    app.on_scrape(Scrape { bridge: None, controller: None });
    let s = screen(&app);
    assert!(s.contains("rig lab is gone"), "{s}");
    assert!(!s.contains("law s-tsmc2") && !s.contains("cycle 1500"), "nothing stale: {s}");
    app.on_scrape(running());
    assert!(screen(&app).contains("(the rig is back)"));
}

#[test]
fn a_switch_key_sends_the_switch_and_the_answer_shows() {
    let mut app = App::new(Some("lab".into()), false);
    app.on_scrape(running());
    assert_eq!(
        app.on_key(Key::Char('2')),
        KeyOutcome::Send(Action::Switch { law: LawName::STsmc1, hard: false })
    );
    assert!(screen(&app).contains("switch to s-tsmc1 (bumpless) sent…"));
    app.on_answer(Answer { ok: true, text: "switched to s-tsmc1 at cycle 1502, blend 50 cycles".into() });
    assert!(screen(&app).contains("switched to s-tsmc1 at cycle 1502"));
    // `h`: the next switch is hard, then bumpless again.
    app.on_key(Key::Char('h'));
    assert_eq!(
        app.on_key(Key::Char('1')),
        KeyOutcome::Send(Action::Switch { law: LawName::Baseline, hard: true })
    );
    assert_eq!(
        app.on_key(Key::Char('3')),
        KeyOutcome::Send(Action::Switch { law: LawName::STsmc2, hard: false })
    );
    assert_eq!(app.on_key(Key::Char('q')), KeyOutcome::Quit);
}

#[test]
fn read_only_refuses_every_key_that_changes_the_rig() {
    let mut app = App::new(Some("lab".into()), true);
    app.on_scrape(running());
    for key in ['1', '2', '3', 'r', 's', 'f', 'c'] {
        assert_eq!(app.on_key(Key::Char(key)), KeyOutcome::Nothing, "{key}");
        let s = screen(&app);
        assert!(s.contains("refused: top runs with --read-only"), "{key}: {s}");
        assert!(app.prompt.is_none(), "{key}: no prompt opens");
    }
    assert!(screen(&app).contains("read-only · q quit"));
    assert_eq!(app.on_key(Key::Char('q')), KeyOutcome::Quit);
}

#[test]
fn stop_asks_to_confirm_and_a_fault_is_prompted_field_by_field() {
    let mut app = App::new(Some("lab".into()), false);
    app.on_scrape(running());
    assert_eq!(app.on_key(Key::Char('s')), KeyOutcome::Nothing);
    assert!(screen(&app).contains("Stop? y / n"));
    assert_eq!(app.on_key(Key::Char('n')), KeyOutcome::Nothing);
    assert!(screen(&app).contains("stop cancelled"));
    app.on_key(Key::Char('s'));
    assert_eq!(app.on_key(Key::Char('y')), KeyOutcome::Send(Action::Stop));

    app.on_key(Key::Char('f'));
    for k in "7".chars() {
        app.on_key(Key::Char(k));
    }
    app.on_key(Key::Enter);
    assert!(
        screen(&app).contains("joint `7`: a number from 1 to 3"),
        "a bad joint is refused and asked again"
    );
    app.on_key(Key::Char('2'));
    app.on_key(Key::Enter);
    assert!(screen(&app).contains("fault on joint 2: ρ"));
    for k in "0.3".chars() {
        app.on_key(Key::Char(k));
    }
    app.on_key(Key::Enter);
    for k in "-40".chars() {
        app.on_key(Key::Char(k));
    }
    let sent = app.on_key(Key::Enter);
    assert_eq!(
        sent,
        KeyOutcome::Send(Action::Inject { joint: 2, rho: Some("0.3".into()), f_nm: Some("-40".into()) })
    );

    app.on_key(Key::Char('c'));
    assert_eq!(app.on_key(Key::Enter), KeyOutcome::Send(Action::Clear { joint: None }), "empty: every joint");
    app.on_key(Key::Char('f'));
    assert_eq!(app.on_key(Key::Esc), KeyOutcome::Nothing);
    assert!(app.prompt.is_none() && screen(&app).contains("cancelled"));
}

#[test]
fn with_several_rigs_the_operator_picks_one() {
    let mut app = App::new(None, false);
    assert!(screen(&app).contains("no rig is running on this host"));
    app.on_rigs(vec!["arm-a".into(), "arm-b".into()]);
    assert!(screen(&app).contains("pick a rig"));
    app.on_key(Key::Down);
    app.on_key(Key::Enter);
    assert_eq!(app.rig.as_deref(), Some("arm-b"));
}
