//! The fault supervisor: active fault-tolerant control from the two halves ftc already has — the
//! ESO's detection flags on φ̂ (Section 6.2's thresholds, `[eso] fault_lower / fault_upper`) and
//! hot swap. Each cycle it reads what the cycle saw and says which law should run:
//! - `nominal` while nothing is wrong;
//! - `on_fault` once a joint has been flagged `debounce_cycles` cycles in a row, until every φ̂
//!   has stayed inside its band for `hold_s` (the hold outlasts a fault's zero crossings);
//! - `delay_robust` while the timing is poor (the share of late, held, stale or skipped cycles
//!   over a window, or the filtered apply delay, above its limit), until good for `healthy_s`.
//!   The timing rule comes first, and φ̂ is not trusted meanwhile: the fault's books stand still
//!   on a poor cycle and while the rule holds, so a stall's disturbance of φ̂ confirms no fault;
//!   a fault confirmed before stays, and its law takes over once the timing is healthy again.
//!
//! An operator's switch pins the law (`manual`); `supervise auto` hands it back. The state is a
//! few words of `Copy` data: a step allocates nothing, and the same frames give the same
//! decisions in `sim`, `up` and `replay`.

use ftc_shared::config::control::{LawName, Transfer};
use ftc_shared::config::supervisor::{SupervisorParams, MAX_TIMING_WINDOW};

/// Why the supervisor switched law.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Reason {
    /// A joint's φ̂ left its band for `debounce_cycles` cycles.
    Fault,
    /// Every φ̂ stayed inside its band for `hold_s`.
    FaultCleared,
    /// The loop's timing passed its limit.
    Timing,
    /// The timing has been good for `healthy_s`.
    TimingHealthy,
    /// `supervise auto`: the operator handed the law back.
    HandedBack,
}

impl Reason {
    pub const ALL: [Reason; 5] =
        [Reason::Fault, Reason::FaultCleared, Reason::Timing, Reason::TimingHealthy, Reason::HandedBack];

    pub fn as_str(self) -> &'static str {
        match self {
            Reason::Fault => "fault",
            Reason::FaultCleared => "fault_cleared",
            Reason::Timing => "timing",
            Reason::TimingHealthy => "timing_healthy",
            Reason::HandedBack => "handed_back",
        }
    }

    /// The wire code (telemetry, the control channel); 0 is "no automatic switch".
    pub fn code(self) -> u32 {
        self as u32 + 1
    }

    pub fn from_code(code: u32) -> Option<Reason> {
        Reason::ALL.into_iter().find(|r| r.code() == code)
    }
}

impl std::fmt::Display for Reason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// The supervisor's state, as telemetry, status and the report show it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    Nominal,
    /// A fault confirmed on the joints of the mask; `on_fault` runs.
    Fault {
        joints: u8,
    },
    /// φ̂ back inside its band; `on_fault` runs until the hold has passed.
    Holding {
        joints: u8,
    },
    /// Poor timing; `delay_robust` runs.
    Timing,
    /// An operator pinned the law.
    Manual,
}

impl Mode {
    /// The wire code: state in the low byte, the fault's joints (bit i = joint i+1) above it.
    pub fn code(self) -> u32 {
        match self {
            Mode::Nominal => 1,
            Mode::Fault { joints } => 2 | u32::from(joints) << 8,
            Mode::Holding { joints } => 3 | u32::from(joints) << 8,
            Mode::Timing => 4,
            Mode::Manual => 5,
        }
    }

    /// The state of a wire code; `None` for 0 (no supervisor) or an unknown code.
    pub fn from_code(code: u32) -> Option<Mode> {
        let joints = (code >> 8) as u8;
        Some(match code & 0xff {
            1 => Mode::Nominal,
            2 => Mode::Fault { joints },
            3 => Mode::Holding { joints },
            4 => Mode::Timing,
            5 => Mode::Manual,
            _ => return None,
        })
    }

    pub fn name(self) -> &'static str {
        match self {
            Mode::Nominal => "nominal",
            Mode::Fault { .. } => "fault",
            Mode::Holding { .. } => "holding",
            Mode::Timing => "timing",
            Mode::Manual => "manual",
        }
    }
}

impl std::fmt::Display for Mode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())?;
        if let Mode::Fault { joints } | Mode::Holding { joints } = self {
            let mut sep = " on joint ";
            for j in (0..8).filter(|j| joints & (1 << j) != 0) {
                write!(f, "{sep}{}", j + 1)?;
                sep = "+";
            }
        }
        Ok(())
    }
}

/// One cycle as the supervisor sees it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Observation<const N: usize> {
    pub k: u64,
    /// The ESO's flags this cycle (φ̂ outside its band).
    pub flags: [bool; N],
    /// The cycle came late, held, stale or after skipped ticks.
    pub timing_bad: bool,
    /// The apply delay measured for the cycle before (tick → torque sent), if known.
    pub apply_delay_ns: Option<u64>,
}

/// The law the supervisor wants now, and why the last change of it happened.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Wanted {
    pub law: LawName,
    pub reason: Reason,
    pub transfer: Transfer,
    /// For a bumpless switch.
    pub blend_cycles: u32,
}

/// The fault's books: since when it was confirmed and since when its φ̂ has been inside the band.
#[derive(Clone, Copy, Debug, PartialEq)]
struct FaultBook {
    joints: u8,
    clear_since: Option<u64>,
}

const WORDS: usize = (MAX_TIMING_WINDOW as usize).div_ceil(64);

/// The timing window as a bit ring, and the filtered apply delay.
#[derive(Clone, Copy, Debug, PartialEq)]
struct TimingBook {
    bits: [u64; WORDS],
    pos: u32,
    bad: u32,
    delay_ns: Option<f64>,
    unhealthy: bool,
    good_since: Option<u64>,
}

/// The supervisor of one controller.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Supervisor {
    policy: SupervisorParams,
    manual: bool,
    /// Consecutive flagged cycles, and the joints flagged in them.
    run: u32,
    run_joints: u8,
    fault: Option<FaultBook>,
    timing: TimingBook,
    /// Why the wanted law last changed.
    reason: Reason,
}

impl Supervisor {
    pub fn new(policy: SupervisorParams) -> Self {
        Supervisor {
            policy,
            manual: false,
            run: 0,
            run_joints: 0,
            fault: None,
            timing: TimingBook {
                bits: [0; WORDS],
                pos: 0,
                bad: 0,
                delay_ns: None,
                unhealthy: false,
                good_since: None,
            },
            reason: Reason::FaultCleared,
        }
    }

    pub fn policy(&self) -> &SupervisorParams {
        &self.policy
    }

    /// A reloaded policy: the books stay (a fault seen stays seen).
    pub fn set_policy(&mut self, policy: SupervisorParams) {
        self.policy = policy;
    }

    /// Pins the law (an operator's switch) or hands it back: the next switch it asks for says so.
    pub fn set_manual(&mut self, manual: bool) {
        if self.manual && !manual {
            self.reason = Reason::HandedBack;
        }
        self.manual = manual;
    }

    pub fn mode(&self) -> Mode {
        match (self.manual, self.timing.unhealthy, self.fault) {
            (true, _, _) => Mode::Manual,
            (_, true, _) => Mode::Timing,
            (_, _, Some(FaultBook { joints, clear_since: None })) => Mode::Fault { joints },
            (_, _, Some(FaultBook { joints, .. })) => Mode::Holding { joints },
            _ => Mode::Nominal,
        }
    }

    /// Books one cycle; the law wanted now (`None` while manual).
    pub fn observe<const N: usize>(&mut self, obs: &Observation<N>) -> Option<Wanted> {
        let before = self.cause();
        self.book_timing(obs);
        // φ̂ is not to be trusted across stale, late or skipped frames: while the timing is poor
        // the fault's books stand still (a real fault is still flagged once it is good again).
        if !obs.timing_bad && !self.timing.unhealthy {
            self.book_fault(obs);
        }
        let now = self.cause();
        if now != before {
            self.reason = match (before, now) {
                (Cause::Timing, Cause::Fault) => Reason::TimingHealthy,
                (_, Cause::Fault) => Reason::Fault,
                (_, Cause::Timing) => Reason::Timing,
                (Cause::Timing, Cause::Nominal) => Reason::TimingHealthy,
                (_, Cause::Nominal) => Reason::FaultCleared,
            };
        }
        if self.manual {
            return None;
        }
        let p = &self.policy;
        let (law, blend_cycles) = match now {
            Cause::Nominal => (p.nominal, p.return_blend_cycles),
            Cause::Fault => (p.on_fault, p.blend_cycles),
            Cause::Timing => (p.delay_robust, p.blend_cycles),
        };
        // No blend: the incoming law still starts from the present state (S-TSMC1's integral at
        // zero), its torque whole from the first cycle — a one-cycle bumpless switch.
        let blend_cycles = blend_cycles.max(1);
        Some(Wanted { law, reason: self.reason, transfer: p.transfer, blend_cycles })
    }

    fn cause(&self) -> Cause {
        match (self.timing.unhealthy, self.fault) {
            (true, _) => Cause::Timing,
            (_, Some(_)) => Cause::Fault,
            _ => Cause::Nominal,
        }
    }

    /// Debounce, then hold: a flag during the hold returns to the fault at once.
    fn book_fault<const N: usize>(&mut self, obs: &Observation<N>) {
        let flagged = obs.flags.iter().enumerate().filter(|(_, f)| **f).fold(0u8, |m, (j, _)| m | 1 << j);
        if flagged == 0 {
            (self.run, self.run_joints) = (0, 0);
        } else {
            self.run = self.run.saturating_add(1);
            self.run_joints |= flagged;
        }
        let hold = self.policy.hold_cycles;
        self.fault = match self.fault {
            None if self.run >= self.policy.debounce_cycles => {
                Some(FaultBook { joints: self.run_joints, clear_since: None })
            }
            None => None,
            Some(mut book) if flagged != 0 => {
                book.joints |= flagged;
                book.clear_since = None;
                Some(book)
            }
            Some(FaultBook { clear_since: Some(since), .. }) if obs.k.saturating_sub(since) >= hold => None,
            Some(mut book) => {
                book.clear_since.get_or_insert(obs.k);
                Some(book)
            }
        };
    }

    /// The share of poor cycles over the window, the filtered delay, and the way back.
    fn book_timing<const N: usize>(&mut self, obs: &Observation<N>) {
        let p = &self.policy;
        let t = &mut self.timing;
        let window = p.timing_window_cycles.max(1);
        let (word, bit) = ((t.pos / 64) as usize, t.pos % 64);
        let was = t.bits[word] >> bit & 1 == 1;
        t.bad = t.bad + u32::from(obs.timing_bad) - u32::from(was);
        t.bits[word] = t.bits[word] & !(1 << bit) | u64::from(obs.timing_bad) << bit;
        t.pos = (t.pos + 1) % window;
        if let Some(d) = obs.apply_delay_ns {
            let w = 1.0 / f64::from(window);
            t.delay_ns = Some(t.delay_ns.map_or(d as f64, |f| f + w * (d as f64 - f)));
        }
        let slow = p.max_apply_delay_ns.zip(t.delay_ns).is_some_and(|(max, d)| d > max as f64);
        let poor = f64::from(t.bad) > p.max_late_share * f64::from(window) || slow;
        if poor {
            t.unhealthy = true;
            t.good_since = None;
        } else if t.unhealthy {
            let since = *t.good_since.get_or_insert(obs.k);
            t.unhealthy = obs.k.saturating_sub(since) < p.healthy_cycles;
        }
    }
}

/// Which rule chooses the law.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Cause {
    Nominal,
    Fault,
    Timing,
}

#[cfg(test)]
mod tests {
    use super::*;
    use ftc_shared::config::supervisor::SupervisorSection;

    fn policy() -> SupervisorParams {
        let c = ftc_shared::config::check::Checker { file: "test" };
        let mut s = SupervisorSection::default();
        (s.hold_s, s.healthy_s, s.timing_window_cycles, s.max_late_share) = (0.01, 0.02, 10, 0.3);
        s.resolve(&c, 1000.0).unwrap()
    }

    fn obs(k: u64, flag: bool) -> Observation<3> {
        Observation { k, flags: [false, flag, false], timing_bad: false, apply_delay_ns: None }
    }

    /// Runs `flags` from cycle `k0`; the wanted law after each.
    fn run(s: &mut Supervisor, k0: u64, flags: &[bool]) -> Vec<LawName> {
        flags.iter().enumerate().map(|(i, f)| s.observe(&obs(k0 + i as u64, *f)).unwrap().law).collect()
    }

    #[test]
    fn debounce_confirms_a_fault_only_after_consecutive_flags() {
        let mut s = Supervisor::new(policy());
        assert_eq!(s.mode(), Mode::Nominal);
        // One flag, a gap, one flag: never two in a row.
        let laws = run(&mut s, 0, &[true, false, true, false]);
        assert!(laws.iter().all(|l| *l == LawName::Baseline), "{laws:?}");
        let laws = run(&mut s, 4, &[true, true]);
        assert_eq!(laws, [LawName::Baseline, LawName::STsmc2]);
        assert_eq!(s.mode(), Mode::Fault { joints: 0b010 });
        assert_eq!(s.mode().to_string(), "fault on joint 2");
        assert_eq!(s.observe(&obs(6, true)).unwrap().reason, Reason::Fault);
    }

    #[test]
    fn the_hold_outlasts_a_crossing_and_then_returns() {
        let mut s = Supervisor::new(policy());
        run(&mut s, 0, &[true, true]);
        // 10 cycles of hold at 1 kHz: 9 clear cycles stay on the fault law, a flag restarts it.
        let laws = run(&mut s, 2, &[false; 9]);
        assert!(laws.iter().all(|l| *l == LawName::STsmc2));
        assert!(matches!(s.mode(), Mode::Holding { joints: 0b010 }));
        run(&mut s, 11, &[true]);
        assert!(matches!(s.mode(), Mode::Fault { .. }));
        let laws = run(&mut s, 12, &[false; 11]);
        assert_eq!(laws[9], LawName::STsmc2);
        assert_eq!(laws[10], LawName::Baseline);
        assert_eq!(s.mode(), Mode::Nominal);
        let w = s.observe(&obs(23, false)).unwrap();
        assert_eq!((w.reason, w.blend_cycles), (Reason::FaultCleared, 50));
    }

    #[test]
    fn manual_pins_and_auto_takes_the_books_as_they_are() {
        let mut s = Supervisor::new(policy());
        s.set_manual(true);
        assert_eq!(s.observe(&obs(0, true)), None);
        assert_eq!(s.observe(&obs(1, true)), None);
        assert_eq!(s.mode(), Mode::Manual);
        // Back to auto: the fault seen while pinned is there, and its law is wanted.
        s.set_manual(false);
        assert_eq!(s.mode(), Mode::Fault { joints: 0b010 });
        let w = s.observe(&obs(2, true)).unwrap();
        assert_eq!((w.law, w.reason), (LawName::STsmc2, Reason::HandedBack));
    }

    #[test]
    fn poor_timing_prefers_the_delay_robust_law_until_healthy() {
        let mut p = policy();
        p.delay_robust = LawName::STsmc1;
        let mut s = Supervisor::new(p);
        let timed = |k: u64, bad: bool| Observation { timing_bad: bad, ..obs(k, false) };
        // 3 of 10 is the limit, not past it; the fourth poor cycle is.
        for k in 0..3 {
            assert_eq!(s.observe(&timed(k, true)).unwrap().law, LawName::Baseline);
        }
        let w = s.observe(&timed(3, true)).unwrap();
        assert_eq!((w.law, w.reason, s.mode()), (LawName::STsmc1, Reason::Timing, Mode::Timing));
        // From cycle 10 the window holds 3 poor cycles (the limit); then 20 good cycles (healthy_s).
        let laws: Vec<_> = (4..40).map(|k| s.observe(&timed(k, false)).unwrap().law).collect();
        let back = laws.iter().position(|l| *l == LawName::Baseline).unwrap() + 4;
        assert_eq!(back, 10 + 20, "at the limit again from cycle 10, healthy 20 cycles later");
        assert_eq!(s.observe(&timed(40, false)).unwrap().reason, Reason::TimingHealthy);
        // A delay limit: the filtered delay above it is poor timing too.
        p.max_apply_delay_ns = Some(300_000);
        let mut s = Supervisor::new(p);
        let slow = |k| Observation { apply_delay_ns: Some(400_000), ..obs(k, false) };
        assert_eq!(s.observe(&slow(0)).unwrap().law, LawName::STsmc1);
    }

    #[test]
    fn timing_comes_first_and_phi_is_not_trusted_meanwhile() {
        let mut p = policy();
        p.delay_robust = LawName::STsmc1;
        let mut s = Supervisor::new(p);
        // Flags on poor cycles and while the rule holds confirm nothing.
        for k in 0..4 {
            s.observe(&Observation { timing_bad: true, ..obs(k, true) });
        }
        assert_eq!(s.mode(), Mode::Timing);
        let laws: Vec<_> = (4..40).map(|k| s.observe(&obs(k, k < 20)).unwrap().law).collect();
        assert_eq!(laws[0], LawName::STsmc1);
        assert_eq!(*laws.last().unwrap(), LawName::Baseline, "no fault was booked: {laws:?}");
        // A fault confirmed before the timing turned poor stays, and its law follows.
        let mut s = Supervisor::new(p);
        run(&mut s, 0, &[true, true]);
        for k in 2..6 {
            s.observe(&Observation { timing_bad: true, ..obs(k, false) });
        }
        assert_eq!(s.mode(), Mode::Timing);
        let laws: Vec<_> = (6..40).map(|k| s.observe(&obs(k, true)).unwrap().law).collect();
        assert_eq!((laws[0], *laws.last().unwrap()), (LawName::STsmc1, LawName::STsmc2));
        assert_eq!(s.observe(&obs(40, true)).unwrap().reason, Reason::TimingHealthy);
    }

    #[test]
    fn wire_codes_read_back() {
        for m in [
            Mode::Nominal,
            Mode::Fault { joints: 5 },
            Mode::Holding { joints: 2 },
            Mode::Timing,
            Mode::Manual,
        ] {
            assert_eq!(Mode::from_code(m.code()), Some(m));
        }
        assert_eq!(Mode::from_code(0), None);
        for r in Reason::ALL {
            assert_eq!(Reason::from_code(r.code()), Some(r));
        }
    }
}
