//! One control cycle (MODEL.md, "One control cycle"). The EncoderFrame of cycle k carries q_k as
//! counts and, like a DAC read-back, the torque applied during cycle k−1. The controller then
//! 1. steps the ESO k−1 → k with the stored q_(k−1) and that applied torque,
//! 2. takes q̇_k by backward difference (or from the ESO), the errors and surfaces,
//! 3. computes τ_k with φ̂_k from the active law.
//!
//! The ESO and the laws' states belong here, so a later switch keeps the observer running.
//! `cycle` allocates nothing, locks nothing and logs nothing.
//!
//! Time across skipped periods: on the wall clock the previous frame may be Δk > 1 ticks old (the
//! bridge skipped periods in a stall, or this controller took only the newest of several frames).
//! The backward difference then divides by Δk·T, S-TSMC1's integral advances by Δk·T, and the ESO
//! takes Δk Euler steps of T with the torque the drive held (the frame's read-back) and the
//! measurement interpolated linearly between the two frames — each step the stable one of Eq. 8
//! at the control rate. A gap over [`MAX_CATCH_UP`] ticks restarts the ESO from the measurement.

use crate::control::eso::Eso;
use crate::control::hot_swap::{Blend, SwitchAccepted, SwitchMark, SwitchRefusal, SwitchRequest, Transfer};
use crate::control::law::{Baseline, ControlLaw, LawInput, ModelTerms, STsmc1, STsmc2, Shaping};
use crate::control::supervisor::{Mode, Observation, Reason, Supervisor};
use crate::control::sync_error::SyncMatrix;
use ftc_shared::config::control::{ControlParams, LawName, PerLaw, VelocitySource, MAX_BLEND_CYCLES};
use ftc_shared::config::{ConfigError, RigConfig};
use ftc_shared::emulation::drive::{Encoder, EncoderDecoder};
use ftc_shared::ipc::frames::{status, EncoderFrame};
use ftc_shared::model::dynamics::VecN;
use ftc_shared::model::robot::Chain;
use ftc_shared::model::trajectory::{Desired, Rejoin, Trajectory};
use ftc_shared::JOINTS;

/// `supervise auto|manual` on a controller that runs a fixed law.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[error("this controller runs a fixed law; start it with --controller supervisor to have one")]
pub struct NotSupervised;

/// The most ESO steps one cycle takes to bridge a gap (1 s at 500 Hz); a longer gap resets it.
pub const MAX_CATCH_UP: u64 = 500;

/// What the controller receives each cycle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CycleInput<const N: usize> {
    pub k: u64,
    /// Encoder counter registers latched at t_k.
    pub encoder_counts: [i32; N],
    /// The torque the drives applied during cycle k−1 (DAC read-back).
    pub applied_prev_nm: VecN<N>,
    /// False when the drive held, clamped or safe-stopped cycle k−1 (anti-windup).
    pub integrate: bool,
}

impl CycleInput<JOINTS> {
    /// The input an encoder frame carries; the integrators hold when the drive held, clamped
    /// or safe-stopped the cycle before (anti-windup).
    pub fn of_frame(f: &EncoderFrame) -> Self {
        CycleInput {
            k: f.k,
            encoder_counts: f.counts,
            applied_prev_nm: VecN::from(f.applied_nm),
            integrate: f.status & (status::HOLD | status::CLAMPED | status::SAFE_STOP) == 0,
        }
    }
}

/// What the controller computed in one cycle (telemetry and the torque command).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CycleOutput<const N: usize> {
    pub k: u64,
    pub t_s: f64,
    pub law: LawName,
    /// Measured joint angles (from the encoder counts).
    pub q: VecN<N>,
    /// Velocity used for ė.
    pub qd: VecN<N>,
    pub desired: Desired<N>,
    pub e: VecN<N>,
    pub ed: VecN<N>,
    /// ε = T e (with S-TSMC2's ψ).
    pub sync: VecN<N>,
    pub surface: VecN<N>,
    pub phi_hat: VecN<N>,
    pub tau_nm: VecN<N>,
    /// ESO fault-detection flags.
    pub fault: [bool; N],
    /// Weight of the active law's torque: 1, or i / n in cycle i of an n-cycle blend.
    pub blend: f64,
    /// Set on the first cycle under a new law.
    pub switch: Option<SwitchMark>,
    /// Reloaded law parameters took over at this cycle.
    pub reloaded: bool,
    /// Ticks since the previous frame (1 unless periods were skipped or dropped).
    pub elapsed_cycles: u64,
    /// The reference is rejoining the trajectory after a safe stop.
    pub rejoining: bool,
    /// The drive was in safe stop: the controller stood by.
    pub standby: bool,
    /// The supervisor's state after this cycle, when it runs the rig.
    pub supervisor: Option<Mode>,
}

/// The controller's whole state.
#[derive(Debug)]
pub struct Controller<const N: usize> {
    model: Chain<N>,
    trajectory: Trajectory<N>,
    encoder: Encoder<N>,
    decoder: EncoderDecoder<N>,
    eso: Eso<N>,
    set: Box<LawSet<N>>,
    /// A reloaded set, to take over at the next cycle boundary; the set it replaced, to be
    /// dropped off the cycle thread.
    staged: Option<Box<LawSet<N>>>,
    retired: Option<Box<LawSet<N>>>,
    active: LawName,
    /// The fault supervisor, when it runs the rig; the reason of the switch it asked for.
    supervisor: Option<Supervisor>,
    pending_reason: Option<Reason>,
    /// The apply delay the supervisor's timing rule sees: the lockstep rig's own, or measured.
    apply_delay_ns: Option<u64>,
    velocity: VelocitySource,
    dt_s: f64,
    /// The previous frame's cycle and measurement.
    q_prev: Option<(u64, VecN<N>)>,
    rejoin: Option<Rejoin<N>>,
    rejoin_s: f64,
    /// The rejoin started from a standby (not at the run's start).
    rejoin_after_stop: bool,
    /// A switch asked for, to take effect at the start of the next cycle.
    pending: Option<SwitchRequest>,
    blend: Option<Blend>,
    standing_by: bool,
    last_k: Option<u64>,
    /// The last cycle's output, for a frame that measured nothing new ([`Controller::coast`]).
    last_out: Option<CycleOutput<N>>,
}

/// The controller's nominal model: the URDF with every link's mass (and so its inertia) scaled.
fn nominal_model<const N: usize>(chain: &Chain<N>, mass_scale: f64) -> Chain<N> {
    let mut model = chain.clone();
    for b in model.bodies.iter_mut() {
        b.mass_kg *= mass_scale;
        b.inertia_com *= mass_scale;
    }
    model
}

/// The three laws and the parameters they were built from: what a reload (SIGHUP) replaces.
#[derive(Debug)]
pub struct LawSet<const N: usize> {
    laws: PerLaw<Box<dyn ControlLaw<N>>>,
    params: ControlParams<N>,
    /// S-TSMC2's T, for the telemetry's ε.
    telemetry_sync: SyncMatrix<N>,
}

impl LawSet<JOINTS> {
    /// The laws of a config, checked (a singular T is refused).
    pub fn from_config(cfg: &RigConfig) -> Result<Box<Self>, ConfigError> {
        let params: ControlParams<JOINTS> = cfg.control_params()?.clone();
        let c = cfg.checker();
        let sync = |key: &str, psi: &VecN<JOINTS>| {
            SyncMatrix::new(psi).map_err(|e| c.invalid(key, format!("{:?}", psi.as_slice()), e))
        };
        let shaping = Shaping { guard: params.guard, boundary_layer: params.boundary_layer };
        let s1 = sync("law.s-tsmc1.psi", &params.s_tsmc1.psi)?;
        let s2 = sync("law.s-tsmc2.psi", &params.s_tsmc2.psi)?;
        let laws: PerLaw<Box<dyn ControlLaw<JOINTS>>> = PerLaw {
            baseline: Box::new(Baseline { p: params.baseline, shaping }),
            s_tsmc1: Box::new(STsmc1 { p: params.s_tsmc1, shaping, sync: s1, integral: VecN::zeros() }),
            s_tsmc2: Box::new(STsmc2 { p: params.s_tsmc2, shaping, sync: s2 }),
        };
        Ok(Box::new(LawSet { laws, params, telemetry_sync: s2 }))
    }
}

impl<const N: usize> LawSet<N> {
    pub fn params(&self) -> &ControlParams<N> {
        &self.params
    }

    /// Keeps `running`'s parameters that a reload does not change: the observer, the velocity
    /// source, the nominal model, the rejoin time and the active law.
    pub fn keep_unreloaded(&mut self, running: &ControlParams<N>) {
        let p = &mut self.params;
        (p.eso, p.velocity, p.model_mass_scale, p.rejoin_s, p.active) =
            (running.eso, running.velocity, running.model_mass_scale, running.rejoin_s, running.active);
        // A reload changes the supervisor's policy, never whether it runs.
        p.supervisor = running.supervisor.map(|r| p.supervisor.unwrap_or(r));
    }
}

impl Controller<JOINTS> {
    /// Builds the controller from a checked config, at the config's rate.
    pub fn from_config(cfg: &RigConfig) -> Result<Self, ConfigError> {
        let set = LawSet::<JOINTS>::from_config(cfg)?;
        let params = set.params.clone();
        let (encoder, _) = cfg.drive();
        let c = cfg.checker();
        let rate = cfg.file().rig.rate_hz;
        let eso = Eso::new(&params.eso, rate).map_err(|e| {
            c.invalid("eso", format!("α = {:?}, ε = {}", params.eso.alpha, params.eso.epsilon), e)
        })?;
        Ok(Controller {
            model: nominal_model(cfg.chain(), params.model_mass_scale),
            trajectory: cfg.trajectory().clone(),
            encoder,
            decoder: EncoderDecoder::default(),
            eso,
            set,
            staged: None,
            retired: None,
            active: params.active,
            supervisor: params.supervisor.map(Supervisor::new),
            pending_reason: None,
            apply_delay_ns: (cfg.file().rig.mode == ftc_shared::config::Mode::Lockstep)
                .then(|| u64::from(cfg.file().drive.apply_delay_us) * 1000),
            velocity: params.velocity,
            dt_s: cfg.period_s(),
            q_prev: None,
            rejoin: None,
            rejoin_s: params.rejoin_s,
            rejoin_after_stop: false,
            pending: None,
            blend: None,
            standing_by: false,
            last_k: None,
            last_out: None,
        })
    }
}

impl Controller<JOINTS> {
    /// The answer to an encoder frame as its status asks: in safe stop the controller stands
    /// by, on a stale latch it coasts, else the law runs. The service, `ftcctl sim` and
    /// `ftcctl replay` all answer through here, so they agree frame for frame.
    pub fn answer(&mut self, f: &EncoderFrame) -> CycleOutput<JOINTS> {
        let input = CycleInput::of_frame(f);
        let mut out = if f.status & status::SAFE_STOP != 0 {
            self.standby(&input)
        } else if f.status & status::STALE_STATE != 0 {
            self.coast(&input)
        } else {
            self.cycle(&input)
        };
        let fresh = f.status & status::STALE_STATE == 0;
        let timing_bad = f.status & (status::HOLD | status::STALE_STATE) != 0 || out.elapsed_cycles > 1;
        self.supervise(&mut out, fresh, timing_bad);
        out
    }
}

impl<const N: usize> Controller<N> {
    pub fn active(&self) -> LawName {
        self.active
    }

    /// Chooses the law before the run starts (a running switch is [`Controller::request_switch`]).
    pub fn set_active(&mut self, law: LawName) {
        self.active = law;
    }

    /// The parameters the laws run with.
    pub fn params(&self) -> &ControlParams<N> {
        &self.set.params
    }

    /// Stages reloaded laws: they take over at the next cycle boundary, each starting from the
    /// present state like a bumpless switch. Returns a set staged before and not yet taken.
    pub fn stage_reload(&mut self, set: Box<LawSet<N>>) -> Option<Box<LawSet<N>>> {
        self.staged.replace(set)
    }

    /// The set a reload replaced, for the caller to drop off the cycle thread.
    pub fn take_retired(&mut self) -> Option<Box<LawSet<N>>> {
        self.retired.take()
    }

    /// At a cycle boundary: a staged set takes over from the present state (no allocation; the
    /// old set is kept for [`Controller::take_retired`]).
    fn apply_staged(&mut self, input: &LawInput<N>) -> bool {
        let Some(mut set) = self.staged.take() else { return false };
        for law in set.laws.values_mut() {
            law.init_from(input);
        }
        if let (Some(s), Some(p)) = (self.supervisor.as_mut(), set.params.supervisor) {
            s.set_policy(p);
        }
        self.retired = Some(std::mem::replace(&mut self.set, set));
        true
    }

    /// The blend in progress, if any.
    pub fn blend(&self) -> Option<Blend> {
        self.blend
    }

    /// The switch waiting for the next cycle, if any.
    pub fn pending(&self) -> Option<SwitchRequest> {
        self.pending
    }

    /// True while the drive is in safe stop (the last cycle was a standby).
    pub fn is_standing_by(&self) -> bool {
        self.standing_by
    }

    /// The last cycle computed.
    pub fn last_cycle(&self) -> Option<u64> {
        self.last_k
    }

    /// φ̂ now.
    pub fn disturbance_estimate(&self) -> VecN<N> {
        *self.eso.disturbance()
    }

    /// Asks for a switch at the next cycle boundary. Refused — and nothing changes — during safe
    /// stop, while another switch waits or blends, or for a blend length out of range; a switch
    /// to the active law is a no-op. `blend_cycles` 0 means the config's `blend_cycles`.
    pub fn request_switch(&mut self, mut req: SwitchRequest) -> Result<SwitchAccepted, SwitchRefusal> {
        if self.standing_by {
            return Err(SwitchRefusal::SafeStop);
        }
        if let Some(p) = self.pending {
            return Err(SwitchRefusal::Pending { to: p.to });
        }
        if let Some(b) = self.blend {
            return Err(SwitchRefusal::Blending {
                from: b.from,
                to: self.active,
                done: b.done,
                cycles: b.cycles,
            });
        }
        if req.blend_cycles == 0 {
            req.blend_cycles = self.set.params.blend_cycles;
        }
        if req.blend_cycles > MAX_BLEND_CYCLES {
            return Err(SwitchRefusal::BlendLength { cycles: req.blend_cycles });
        }
        if req.to == self.active {
            return Ok(SwitchAccepted::AlreadyActive);
        }
        self.pending = Some(req);
        Ok(SwitchAccepted::Scheduled)
    }

    /// Withdraws a switch still waiting for its cycle.
    pub fn cancel_pending(&mut self) {
        self.pending = None;
    }

    /// Starts the pending switch at this cycle. Bumpless: the incoming law starts from the present
    /// state. Hard: it takes over as it is (S-TSMC1 with whatever integral it last had).
    fn begin_switch(&mut self, req: SwitchRequest, input: &LawInput<N>) -> SwitchMark {
        if req.transfer == Transfer::Bumpless {
            self.set.laws[req.to].init_from(input);
        }
        let from = self.active;
        self.active = req.to;
        let blend_cycles = match req.transfer {
            Transfer::Bumpless => req.blend_cycles,
            Transfer::Hard => 0,
        };
        self.blend = (blend_cycles > 0).then_some(Blend { from, cycles: blend_cycles, done: 0 });
        let reason = self.pending_reason.take();
        SwitchMark { from, transfer: req.transfer, blend_cycles, requested_ns: req.requested_ns, reason }
    }

    /// The reference at `t`: the trajectory, joined smoothly after a start or a resume.
    fn reference(&self, t: f64) -> Desired<N> {
        let d = self.trajectory.at(t);
        match &self.rejoin {
            Some(r) => r.apply(&d, t),
            None => d,
        }
    }

    /// A frame whose latched state is older than its tick (the emulated plant had not caught up
    /// after a stall of the machine): nothing new is measured, so the controller keeps its state
    /// and answers its last torque, as a drive's hold would. The next fresh frame bridges the gap
    /// in elapsed ticks (no allocation).
    pub fn coast(&mut self, input: &CycleInput<N>) -> CycleOutput<N> {
        let Some(mut out) = self.last_out else { return self.standby(input) };
        out.k = input.k;
        out.t_s = input.k as f64 * self.dt_s;
        out.desired = self.reference(out.t_s);
        out.switch = None;
        out.reloaded = false;
        // At least 2: a coasted cycle measured nothing new, and telemetry flags it as a gap.
        out.elapsed_cycles = input.k.saturating_sub(self.last_k.unwrap_or(input.k)).max(2);
        self.last_k = Some(input.k);
        out
    }

    /// While the drive is in safe stop: follow the measurement — the ESO and the laws start afresh
    /// from it every cycle, and the rejoin to the trajectory starts here — and answer the gravity
    /// torque, so a resume begins without a torque step (no allocation).
    pub fn standby(&mut self, input: &CycleInput<N>) -> CycleOutput<N> {
        let counts = self.decoder.update(&input.encoder_counts);
        let q = self.encoder.angle(&counts);
        let t_s = input.k as f64 * self.dt_s;
        // A safe stop ends a blend at the incoming law and drops a switch still waiting.
        self.standing_by = true;
        self.pending = None;
        self.blend = None;
        self.last_k = Some(input.k);
        self.eso.reset(&q);
        self.q_prev = Some((input.k, q));
        self.rejoin = Some(Rejoin::start(&self.trajectory, t_s, &q, &VecN::zeros(), self.rejoin_s));
        self.rejoin_after_stop = true;
        // Telemetry shows the error against the trajectory itself: the arm is not tracking.
        let desired = self.trajectory.at(t_s);
        let e = desired.q - q;
        let rest = LawInput {
            e,
            ed: desired.qd,
            qdd_des: desired.qdd,
            phi_hat: VecN::zeros(),
            dt_s: self.dt_s,
            integrate: false,
        };
        let reloaded = self.apply_staged(&rest);
        for law in self.set.laws.values_mut() {
            law.init_from(&rest);
        }
        let out = CycleOutput {
            k: input.k,
            t_s,
            law: self.active,
            q,
            qd: VecN::zeros(),
            desired,
            e,
            ed: desired.qd,
            sync: self.set.telemetry_sync.apply(&e),
            surface: VecN::zeros(),
            phi_hat: VecN::zeros(),
            tau_nm: self.model.gravity_torque(&q),
            fault: [false; N],
            blend: 1.0,
            switch: None,
            reloaded,
            elapsed_cycles: 1,
            rejoining: false,
            standby: true,
            supervisor: None,
        };
        self.last_out = Some(out);
        out
    }

    /// The supervisor books the cycle and, when it wants another law and no switch is in
    /// progress, asks for it at the next cycle boundary (no allocation). A standby books nothing.
    fn supervise(&mut self, out: &mut CycleOutput<N>, fresh: bool, timing_bad: bool) {
        let Some(sup) = self.supervisor.as_mut() else { return };
        if out.standby {
            out.supervisor = Some(sup.mode());
            return;
        }
        let flags = if fresh { out.fault } else { [false; N] };
        let obs = Observation { k: out.k, flags, timing_bad, apply_delay_ns: self.apply_delay_ns };
        let wanted = sup.observe(&obs);
        out.supervisor = Some(sup.mode());
        let Some(w) = wanted.filter(|w| w.law != self.active) else { return };
        // Refused while another switch waits or blends: asked again at the next cycle.
        let req = SwitchRequest {
            to: w.law,
            transfer: w.transfer,
            blend_cycles: w.blend_cycles,
            requested_ns: None,
        };
        if self.request_switch(req) == Ok(SwitchAccepted::Scheduled) {
            self.pending_reason = Some(w.reason);
        }
    }

    /// The supervisor, when it runs the rig.
    pub fn supervisor(&self) -> Option<&Supervisor> {
        self.supervisor.as_ref()
    }

    /// The real-time service's measured apply delay of the cycle it just answered.
    pub fn note_apply_delay(&mut self, ns: u64) {
        self.apply_delay_ns = Some(ns);
    }

    /// An operator's (or a script's) switch: as [`Controller::request_switch`], and an accepted
    /// one pins the law — the supervisor goes to manual.
    pub fn request_operator_switch(&mut self, req: SwitchRequest) -> Result<SwitchAccepted, SwitchRefusal> {
        let accepted = self.request_switch(req)?;
        if let Some(s) = self.supervisor.as_mut() {
            s.set_manual(true);
        }
        self.pending_reason = None;
        Ok(accepted)
    }

    /// `ftcctl supervise auto|manual`: hands the law back to the supervisor or takes it.
    pub fn supervise_auto(&mut self, auto: bool) -> Result<(), NotSupervised> {
        let s = self.supervisor.as_mut().ok_or(NotSupervised)?;
        s.set_manual(!auto);
        Ok(())
    }

    /// Steps the ESO from the previous frame (cycle `k_prev`, measurement `q_prev`) to this one
    /// over `dk` ticks (see the module's doc).
    fn observe(&mut self, q_prev: &VecN<N>, q: &VecN<N>, dk: u64, applied: &VecN<N>) {
        // q is this frame's measurement: it corrects the next cycle's first step.
        if dk == 1 {
            self.eso.step(&self.model, q_prev, applied);
        } else if dk <= MAX_CATCH_UP {
            // The last measurement corrects the first step; the ticks without one are predicted.
            self.eso.step(&self.model, q_prev, applied);
            for _ in 1..dk {
                self.eso.predict(&self.model, applied);
            }
        } else {
            self.eso.reset(q);
        }
    }

    /// One control cycle (no allocation).
    pub fn cycle(&mut self, input: &CycleInput<N>) -> CycleOutput<N> {
        let counts = self.decoder.update(&input.encoder_counts);
        let q = self.encoder.angle(&counts);
        let t_s = input.k as f64 * self.dt_s;
        let (qd, dk) = match self.q_prev {
            None => {
                self.eso.reset(&q);
                self.rejoin = Some(Rejoin::start(&self.trajectory, t_s, &q, &VecN::zeros(), self.rejoin_s));
                self.rejoin_after_stop = false;
                (VecN::zeros(), 1)
            }
            Some((k_prev, q_prev)) => {
                // A frame from another run (a restarted bridge) counts as one tick.
                let dk = input.k.checked_sub(k_prev).filter(|d| *d > 0).unwrap_or(1);
                self.observe(&q_prev, &q, dk, &input.applied_prev_nm);
                let qd = match self.velocity {
                    VelocitySource::Encoder => (q - q_prev) / (dk as f64 * self.dt_s),
                    VelocitySource::Eso => *self.eso.velocity(),
                };
                (qd, dk)
            }
        };
        self.q_prev = Some((input.k, q));
        let desired = self.reference(t_s);
        let e = desired.q - q;
        let ed = desired.qd - qd;
        let phi_hat = *self.eso.disturbance();
        let (m, h) = self.model.mass_and_bias(&q, &qd);
        let dt_s = if dk == 1 { self.dt_s } else { dk as f64 * self.dt_s };
        let law_input = LawInput { e, ed, qdd_des: desired.qdd, phi_hat, dt_s, integrate: input.integrate };
        self.standing_by = false;
        self.last_k = Some(input.k);
        let reloaded = self.apply_staged(&law_input);
        let switch = self.pending.take().map(|req| self.begin_switch(req, &law_input));
        let terms = ModelTerms { m, h };
        let out = self.set.laws[self.active].step(&law_input, &terms);
        // During a blend both laws compute; the torque moves from the outgoing to the incoming one.
        let (tau_nm, blend) = match self.blend {
            None => (out.tau_nm, 1.0),
            Some(mut b) => {
                b.done += 1;
                let w = f64::from(b.done) / f64::from(b.cycles);
                let outgoing = self.set.laws[b.from].step(&law_input, &terms);
                self.blend = (b.done < b.cycles).then_some(b);
                (outgoing.tau_nm * (1.0 - w) + out.tau_nm * w, w)
            }
        };
        let out = CycleOutput {
            k: input.k,
            t_s,
            law: self.active,
            q,
            qd,
            desired,
            e,
            ed,
            sync: self.set.telemetry_sync.apply(&e),
            surface: out.surface,
            phi_hat,
            tau_nm,
            fault: self.eso.fault_flags(),
            blend,
            switch,
            reloaded,
            elapsed_cycles: dk,
            rejoining: self.rejoin_after_stop && self.rejoin.is_some_and(|r| t_s < r.t_start + r.duration_s),
            standby: false,
            supervisor: None,
        };
        self.last_out = Some(out);
        out
    }
}
