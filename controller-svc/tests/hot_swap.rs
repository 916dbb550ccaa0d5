//! Hot swap in the controller: switch semantics, the ESO running across switches, the blend, and
//! the control thread's end of the hand-over (without IPC).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use controller_svc::control::controller::{Controller, CycleInput, CycleOutput};
use controller_svc::control::hot_swap::{SwitchAccepted, SwitchRefusal, SwitchRequest, Transfer};
use controller_svc::recording::trace::TraceRow;
use controller_svc::run::sim::simulate;
use controller_svc::service::control_port::{self, Submitted};
use ftc_shared::config::control::LawName;
use ftc_shared::config::RigConfig;
use ftc_shared::ipc::control::{code, state, ControlRequest};
use ftc_shared::model::dynamics::VecN;
use std::path::Path;

fn cfg() -> RigConfig {
    RigConfig::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/paper-sim.toml")).unwrap()
}

fn req(to: LawName, transfer: Transfer) -> SwitchRequest {
    SwitchRequest { to, transfer, blend_cycles: 0, requested_ns: None }
}

/// The inputs of a closed-loop run with s-tsmc2, replayed open-loop into other controllers: they
/// all see the same measurements and applied torques, so their differences are theirs.
fn recorded(cfg: &RigConfig, cycles: usize) -> Vec<CycleInput<3>> {
    let rows: Vec<TraceRow<3>> = simulate(cfg, LawName::STsmc2, &[], &mut |_, _| {}, None).unwrap();
    let (encoder, _) = cfg.drive();
    let mut prev = VecN::<3>::zeros();
    rows.iter()
        .take(cycles)
        .map(|r| {
            let input = CycleInput {
                k: r.cycle,
                encoder_counts: encoder.latch(&r.q_true),
                applied_prev_nm: prev,
                integrate: true,
            };
            prev = r.tau_applied_nm;
            input
        })
        .collect()
}

#[test]
fn switch_requests_are_refused_or_scheduled_as_the_rules_say() {
    let cfg = cfg();
    let inputs = recorded(&cfg, 400);
    let mut c = Controller::<3>::from_config(&cfg).unwrap();
    assert_eq!(c.active(), LawName::STsmc2);
    for i in &inputs[..100] {
        c.cycle(i);
    }
    assert_eq!(c.request_switch(req(LawName::STsmc2, Transfer::Bumpless)), Ok(SwitchAccepted::AlreadyActive));
    assert_eq!(c.pending(), None, "a switch to the active law changes nothing");
    let long = SwitchRequest { blend_cycles: 20_000, ..req(LawName::Baseline, Transfer::Bumpless) };
    assert_eq!(c.request_switch(long), Err(SwitchRefusal::BlendLength { cycles: 20_000 }));
    assert_eq!(c.request_switch(req(LawName::STsmc1, Transfer::Bumpless)), Ok(SwitchAccepted::Scheduled));
    assert_eq!(c.active(), LawName::STsmc2, "nothing happens before the cycle boundary");
    assert_eq!(
        c.request_switch(req(LawName::Baseline, Transfer::Hard)),
        Err(SwitchRefusal::Pending { to: LawName::STsmc1 })
    );
    let first = c.cycle(&inputs[100]);
    assert_eq!(first.law, LawName::STsmc1);
    let m = first.switch.expect("the first cycle under the new law is marked");
    assert_eq!((m.from, m.transfer, m.blend_cycles), (LawName::STsmc2, Transfer::Bumpless, 25));
    assert_eq!(first.blend, 1.0 / 25.0);
    let during = c.request_switch(req(LawName::Baseline, Transfer::Hard));
    assert!(matches!(during, Err(SwitchRefusal::Blending { done: 1, cycles: 25, .. })), "{during:?}");
    let outs: Vec<CycleOutput<3>> = inputs[101..125].iter().map(|i| c.cycle(i)).collect();
    assert!(outs.iter().all(|o| o.switch.is_none() && o.law == LawName::STsmc1));
    assert_eq!(outs.last().unwrap().blend, 1.0, "cycle 25 of 25 is all the incoming law");
    assert_eq!(c.blend(), None);
    assert_eq!(c.cycle(&inputs[125]).blend, 1.0);
    // Safe stop: refused while standing by; a switch waiting when the stop comes is dropped.
    assert_eq!(c.request_switch(req(LawName::Baseline, Transfer::Hard)), Ok(SwitchAccepted::Scheduled));
    c.standby(&inputs[126]);
    assert_eq!(c.pending(), None);
    assert_eq!(c.request_switch(req(LawName::Baseline, Transfer::Hard)), Err(SwitchRefusal::SafeStop));
    let after = c.cycle(&inputs[127]);
    assert_eq!((after.law, after.switch), (LawName::STsmc1, None));
    assert_eq!(c.request_switch(req(LawName::Baseline, Transfer::Hard)), Ok(SwitchAccepted::Scheduled));
    let hard = c.cycle(&inputs[128]);
    assert_eq!((hard.law, hard.blend, hard.switch.unwrap().blend_cycles), (LawName::Baseline, 1.0, 0));
}

#[test]
fn the_eso_runs_across_a_switch_and_the_blend_mixes_the_two_laws() {
    let cfg = cfg();
    let inputs = recorded(&cfg, 1400);
    let mut stay = Controller::<3>::from_config(&cfg).unwrap();
    let mut bumpless = Controller::<3>::from_config(&cfg).unwrap();
    let mut hard = Controller::<3>::from_config(&cfg).unwrap();
    let at = 1000;
    for (k, i) in inputs.iter().enumerate() {
        if k == at {
            bumpless.request_switch(req(LawName::STsmc1, Transfer::Bumpless)).unwrap();
            hard.request_switch(req(LawName::STsmc1, Transfer::Hard)).unwrap();
        }
        let (a, b, h) = (stay.cycle(i), bumpless.cycle(i), hard.cycle(i));
        assert_eq!(a.phi_hat, b.phi_hat, "cycle {k}: the ESO is the service's, not the law's");
        if k < at {
            assert_eq!(a.tau_nm, b.tau_nm);
            continue;
        }
        // S-TSMC1 never ran before: its integral is zero in both, so the incoming torque is the
        // hard switch's, and the blend is exactly (1 − w)·outgoing + w·incoming.
        let w = ((k - at + 1) as f64 / 25.0).min(1.0);
        assert_eq!(b.blend, w);
        let mixed = a.tau_nm * (1.0 - w) + h.tau_nm * w;
        assert!((b.tau_nm - mixed).abs().max() <= 1e-9 * mixed.abs().max().max(1.0), "cycle {k}");
    }
}

#[test]
fn scripted_switches_show_in_the_trace_from_their_cycle() {
    let cfg = cfg();
    let script = ["400:s-tsmc1".parse().unwrap(), "900:baseline:hard".parse().unwrap()];
    let cfg4 = cfg.edit(|f| f.rig.duration_s = 2.4).unwrap();
    let rows = simulate(&cfg4, LawName::STsmc2, &script, &mut |_, _| {}, None).unwrap();
    let law = |k: usize| rows[k].law;
    assert_eq!(
        (law(399), law(400), law(899), law(900)),
        (LawName::STsmc2, LawName::STsmc1, LawName::STsmc1, LawName::Baseline)
    );
    assert_eq!((rows[400].blend, rows[424].blend, rows[425].blend, rows[900].blend), (0.04, 1.0, 1.0, 1.0));
    let marks: Vec<u64> = rows.iter().filter(|r| r.switch.is_some()).map(|r| r.cycle).collect();
    assert_eq!(marks, [400, 900]);
    let rep = controller_svc::run::run_folder::report(
        &cfg4,
        LawName::STsmc2.into(),
        "test",
        &rows,
        rows.len() as u64,
    )
    .unwrap();
    assert_eq!(rep.switches.len(), 2);
    assert_eq!(
        (rep.switches[0].from, rep.switches[0].to, rep.switches[0].transfer),
        (LawName::STsmc2, LawName::STsmc1, Transfer::Bumpless)
    );
    assert_eq!(
        (rep.switches[1].transfer, rep.switches[1].blend_cycles, rep.switches[1].latency_us),
        (Transfer::Hard, 0, None)
    );
}

#[test]
fn the_control_end_hands_switches_to_the_cycle_and_answers_once_they_ran() {
    let cfg = cfg();
    let inputs = recorded(&cfg, 300);
    let mut c = Controller::<3>::from_config(&cfg).unwrap();
    let (mut end, mut side) = control_port::ring(&cfg, &c);
    let dt = cfg.period_s();
    for i in &inputs[..50] {
        let out = c.cycle(i);
        side.after_cycle(&mut c, &out, None, dt);
    }
    end.outcomes();
    let Submitted::Answer(status) =
        end.submit(&ControlRequest::new(ftc_shared::ipc::control::request::STATUS))
    else {
        panic!("status is answered at once");
    };
    assert_eq!((status.code, status.cycle, status.state), (code::OK, 49, state::RUNNING));
    let Submitted::Answer(unknown) = end.submit(&ControlRequest::switch("no-such-law", false, 0)) else {
        panic!()
    };
    assert_eq!(unknown.code, code::REFUSED);
    assert!(unknown.message().contains("baseline, s-tsmc1, s-tsmc2"), "{}", unknown.message());
    let mut garbage = ControlRequest::switch("s-tsmc1", false, 0);
    garbage.law[0] = 0xff;
    let Submitted::Answer(bad) = end.submit(&garbage) else { panic!() };
    assert_eq!(bad.code, code::MALFORMED);
    let Submitted::Answer(odd) = end.submit(&ControlRequest::new(77)) else { panic!() };
    assert_eq!(odd.code, code::UNKNOWN_REQUEST);

    let mut sw = ControlRequest::switch("s-tsmc1", false, 10);
    sw.t_sent_ns = ftc_shared::platform::clock::monotonic_ns();
    let Submitted::InFlight(id) = end.submit(&sw) else { panic!("a switch waits for its cycle") };
    let Submitted::Answer(second) = end.submit(&ControlRequest::switch("baseline", true, 0)) else {
        panic!()
    };
    assert_eq!(second.code, code::REFUSED, "one switch at a time; the second client gets an answer");
    assert!(end.outcomes().is_empty());
    let mut answered = None;
    for (n, i) in inputs[50..70].iter().enumerate() {
        side.take_commands(&mut c);
        let out = c.cycle(i);
        let latency =
            out.switch.and_then(|m| m.requested_ns).map(|t| ftc_shared::platform::clock::monotonic_ns() - t);
        side.after_cycle(&mut c, &out, latency, dt);
        if let Some((got, r)) = end.outcomes().pop() {
            answered = Some((n, got, r));
            break;
        }
    }
    let (n, got, r) = answered.expect("the switch is answered");
    assert_eq!((n, got, r.code, r.cycle, r.received_cycle), (0, id, code::OK, 50, 49));
    assert_eq!((LawName::from_id(r.active as u8), r.blend_cycles), (Some(LawName::STsmc1), 10));
    assert!(r.latency_ns > 0 && r.message().contains("s-tsmc2 → s-tsmc1"), "{}", r.message());
    // Refused at the cycle: during the blend.
    let Submitted::InFlight(_) = end.submit(&ControlRequest::switch("baseline", false, 0)) else { panic!() };
    side.take_commands(&mut c);
    let (_, r) = end.outcomes().pop().expect("refused at once by the cycle");
    assert_eq!(r.code, code::REFUSED);
    assert!(r.message().contains("still blending"), "{}", r.message());
}

#[test]
fn a_reload_changes_the_supervisors_policy_not_whether_it_runs() {
    use controller_svc::control::controller::LawSet;
    use ftc_shared::config::check::PerJoint;
    use ftc_shared::config::control::ControlChoice;
    let thresholds = |f: &mut ftc_shared::config::sections::RigFile| {
        let eso = f.eso.as_mut().unwrap();
        (eso.fault_lower, eso.fault_upper) = (Some(PerJoint::All(-2.0)), Some(PerJoint::All(2.0)));
    };
    let supervised = cfg()
        .edit(|f| {
            thresholds(f);
            f.controller.as_mut().unwrap().active = ControlChoice::Supervisor;
        })
        .unwrap();
    let mut c = Controller::<3>::from_config(&supervised).unwrap();
    let hold = |c: &Controller<3>| c.supervisor().map(|s| s.policy().hold_cycles);
    assert_eq!(hold(&c), Some(1500), "3 s at 500 Hz");
    let mut k = 0;
    let mut reload = |c: &mut Controller<3>, from: &RigConfig| {
        let mut set = LawSet::from_config(from).unwrap();
        set.keep_unreloaded(c.params());
        c.stage_reload(set);
        c.cycle(&CycleInput { k, encoder_counts: [0; 3], applied_prev_nm: VecN::zeros(), integrate: true });
        k += 1;
    };
    reload(&mut c, &supervised.edit(|f| f.supervisor.hold_s = 1.0).unwrap());
    assert_eq!(hold(&c), Some(500), "the reloaded policy is in force");
    // A file that chooses a fixed law: the supervisor keeps running, on the policy it had.
    reload(&mut c, &cfg().edit(thresholds).unwrap());
    assert_eq!(hold(&c), Some(500));
    // A fixed-law controller does not become supervised by a reload.
    let mut fixed = Controller::<3>::from_config(&cfg().edit(thresholds).unwrap()).unwrap();
    reload(&mut fixed, &supervised);
    assert_eq!(hold(&fixed), None);
}
