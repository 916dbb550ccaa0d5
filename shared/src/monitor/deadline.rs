//! The deadline monitor (DESIGN.md, "One cycle", step 4): a pure state machine fed with what
//! happened at each cycle's deadline, so it is unit-tested on synthetic timelines without a clock.
//!
//! - *on time*: the torque came before the deadline and is applied;
//! - *late*: it came after the deadline but before the next tick, and was not applied;
//! - *missed*: it had not come by the next tick.
//!
//! Fallback: hold the last torque for up to `max_hold_cycles` consecutive unanswered cycles, then
//! safe stop (zero torque and brake), latched. Recovery: `manual` (an explicit resume) or `auto`
//! after N consecutive on-time answers. A frame for an older cycle is discarded and counted; a
//! NaN or infinite torque is a fault and never applied. Until the controller's first answer the
//! drive is not armed (`Startup`): brake on, and the cycles count as start-up, not as misses.
//!
//! Every call returns what it decided — the torque to apply, a hold, the stop it opened, whether an
//! old frame was late or stale — so the cycle never reads decisions back from the counters.

/// A torque command, one per joint.
pub type Torque = [f64; crate::JOINTS];

/// How the monitor reacts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Policy {
    pub max_hold_cycles: u32,
    pub recovery: Recovery,
}

/// Leaving safe stop.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Recovery {
    /// Only an explicit resume request.
    Manual,
    /// By itself after this many consecutive on-time answers.
    Auto { good_cycles: u32 },
}

/// What arrived for cycle k by its deadline.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Arrival {
    /// The controller's torque for cycle k, before the deadline (NaN or ±∞ is a fault).
    OnTime(Torque),
    /// Nothing yet.
    NotYet,
}

/// What the drive does in cycle k.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Action {
    /// This torque, the controller's answer.
    Apply(Torque),
    /// The previous cycle's torque again.
    Hold,
    /// Zero torque and brake; `opened` is the cause when this cycle opened the stop.
    SafeStop { opened: Option<StopCause> },
}

impl Action {
    pub fn is_safe_stop(&self) -> bool {
        matches!(self, Action::SafeStop { .. })
    }
}

/// A torque frame for a cycle before the present one.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OldFrame {
    /// The previous cycle's answer, after its deadline but before this tick: counted late.
    Late,
    /// Anything older: discarded.
    Stale,
}

/// Why the drive went to safe stop.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StopCause {
    /// The controller's answers stopped coming; `first` is the first unanswered cycle.
    Missed {
        first: u64,
    },
    NonFiniteTorque,
    /// The plant reported a physics fault.
    PlantFault,
    /// |q_ref − q| beyond the configured limit on a joint (1-based).
    FollowingError {
        joint: usize,
    },
    /// A joint left its URDF position limits.
    JointLimit {
        joint: usize,
    },
    /// A joint moved faster than its URDF velocity limit.
    VelocityLimit {
        joint: usize,
    },
    /// The operator's stop (e-stop); only an explicit resume leaves it.
    Operator,
    /// The plant's frames stopped coming (plant-sim died or hangs): the bridge cannot measure.
    PlantLost,
    /// The controller told the bridge it is stopping (planned, not a fault): its missing answers
    /// are not counted as misses.
    Planned,
}

impl StopCause {
    /// The codes of the causes, in [`StopCause::index`] order: what a report counts stops by.
    pub const CODES: [&'static str; 9] = [
        "controller_missing",
        "non_finite_torque",
        "plant_fault",
        "following_error",
        "joint_limit",
        "velocity_limit",
        "operator",
        "plant_lost",
        "planned",
    ];

    /// The cause's place in [`StopCause::CODES`].
    pub fn index(&self) -> usize {
        match self {
            StopCause::Missed { .. } => 0,
            StopCause::NonFiniteTorque => 1,
            StopCause::PlantFault => 2,
            StopCause::FollowingError { .. } => 3,
            StopCause::JointLimit { .. } => 4,
            StopCause::VelocityLimit { .. } => 5,
            StopCause::Operator => 6,
            StopCause::PlantLost => 7,
            StopCause::Planned => 8,
        }
    }

    /// A code without the cycle or joint numbers the sentence carries, for counting.
    pub fn code(&self) -> &'static str {
        Self::CODES[self.index()]
    }

    /// The cause as `DriveFrame::stop_cause` carries it: its index + 1 in the low byte, the joint
    /// (1-based) in the high byte; 0 is no cause.
    pub fn wire(&self) -> u16 {
        let joint = match self {
            StopCause::FollowingError { joint }
            | StopCause::JointLimit { joint }
            | StopCause::VelocityLimit { joint } => (*joint).min(255) as u16,
            _ => 0,
        };
        (self.index() as u16 + 1) | (joint << 8)
    }

    /// The sentence of a [`StopCause::wire`] code (without the cycle a missed stop began at, which
    /// the code does not carry); `None` for 0 or a code no cause has.
    pub fn wire_text(code: u16) -> Option<String> {
        let joint = usize::from(code >> 8);
        let cause = match code & 0xff {
            1 => return Some("controller answers missing".to_owned()),
            2 => StopCause::NonFiniteTorque,
            3 => StopCause::PlantFault,
            4 => StopCause::FollowingError { joint },
            5 => StopCause::JointLimit { joint },
            6 => StopCause::VelocityLimit { joint },
            7 => StopCause::Operator,
            8 => StopCause::PlantLost,
            9 => StopCause::Planned,
            _ => return None,
        };
        Some(cause.to_string())
    }
}

impl std::fmt::Display for StopCause {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StopCause::Missed { first } => write!(f, "controller answers missing since cycle {first}"),
            StopCause::NonFiniteTorque => f.write_str("non-finite torque"),
            StopCause::PlantFault => f.write_str("plant fault"),
            StopCause::FollowingError { joint } => {
                write!(f, "following error beyond the limit on joint {joint}")
            }
            StopCause::JointLimit { joint } => write!(f, "joint {joint} outside its position limits"),
            StopCause::VelocityLimit { joint } => write!(f, "joint {joint} faster than its velocity limit"),
            StopCause::Operator => f.write_str("operator stop"),
            StopCause::PlantLost => f.write_str("plant lost: no fresh plant frame"),
            StopCause::Planned => f.write_str("planned: the controller stopped in order"),
        }
    }
}

/// The monitor's state.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MonitorState {
    /// No answer from the controller yet: the drive is not armed (brake on).
    Startup,
    Running,
    Holding {
        first: u64,
        held: u32,
    },
    SafeStop {
        since: u64,
        cause: StopCause,
        good: u32,
    },
}

/// Counts over the run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Counts {
    pub cycles: u64,
    pub on_time: u64,
    pub late: u64,
    pub missed: u64,
    pub non_finite: u64,
    pub stale_discarded: u64,
    pub hold_cycles: u64,
    pub safe_stops: u64,
    pub recoveries: u64,
    pub longest_miss_streak: u64,
    /// Periods the bridge itself skipped by waking more than a period late.
    pub overruns: u64,
    /// Cycles without a controller after its planned stop (not counted in `cycles`).
    pub planned_idle: u64,
    /// Cycles before the controller's first answer (not counted in `cycles`).
    pub startup: u64,
    /// The safe stops opened, by [`StopCause::index`].
    pub stops_by_cause: [u64; StopCause::CODES.len()],
}

impl Counts {
    /// (late + missed) / cycles.
    pub fn miss_ratio(&self) -> f64 {
        if self.cycles == 0 {
            0.0
        } else {
            (self.late + self.missed) as f64 / self.cycles as f64
        }
    }
}

/// The state machine.
#[derive(Clone, Debug)]
pub struct DeadlineMonitor {
    policy: Policy,
    state: MonitorState,
    counts: Counts,
    streak: u64,
    /// The last cycle that had no answer at its deadline (to reclassify it as late).
    unanswered: Option<u64>,
    /// The controller announced its planned stop and has not answered since.
    planned: bool,
    /// The latest trip (cycle, cause): its cycle's answer does not count as a good cycle.
    last_trip: Option<(u64, StopCause)>,
}

/// A resume was asked for when there is nothing to resume.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[error("the drive is not in safe stop")]
pub struct NotInSafeStop;

impl DeadlineMonitor {
    pub fn new(policy: Policy) -> Self {
        DeadlineMonitor {
            policy,
            state: MonitorState::Startup,
            counts: Counts::default(),
            streak: 0,
            unanswered: None,
            planned: false,
            last_trip: None,
        }
    }

    pub fn state(&self) -> MonitorState {
        self.state
    }

    /// Why the drive is in safe stop (`None` when it is not, or before the controller's first
    /// answer).
    pub fn stop_cause(&self) -> Option<StopCause> {
        match self.state {
            MonitorState::SafeStop { cause, .. } => Some(cause),
            _ => None,
        }
    }

    fn tripped_at(&self, k: u64) -> bool {
        self.last_trip.is_some_and(|(at, _)| at == k)
    }

    /// What holds a safe stop back from recovery at cycle `k`: a trip of this cycle whose cause
    /// is not the one that opened the stop (a plant lost while stopped for missing answers). The
    /// operator sees it beside the stop's first cause.
    pub fn held_by(&self, k: u64) -> Option<StopCause> {
        match (self.state, self.last_trip) {
            (MonitorState::SafeStop { cause, .. }, Some((at, trip))) if at == k && trip != cause => {
                Some(trip)
            }
            _ => None,
        }
    }

    pub fn counts(&self) -> &Counts {
        &self.counts
    }

    /// The drive has had the controller's first answer.
    pub fn is_armed(&self) -> bool {
        self.state != MonitorState::Startup
    }

    /// Enters safe stop for `cause`; returns the cause when this opened it (not already stopped).
    fn safe_stop(&mut self, k: u64, cause: StopCause) -> Option<StopCause> {
        let opened = !matches!(self.state, MonitorState::SafeStop { .. });
        if opened {
            self.counts.safe_stops += 1;
            self.counts.stops_by_cause[cause.index()] += 1;
        }
        self.state = MonitorState::SafeStop { since: k, cause, good: 0 };
        opened.then_some(cause)
    }

    /// Cycle k's deadline has come: classify it and decide.
    pub fn on_deadline(&mut self, k: u64, arrival: Arrival) -> Action {
        if self.state == MonitorState::Startup {
            if arrival == Arrival::NotYet {
                // Not armed yet: the brake stays on, and this is no miss.
                self.counts.startup += 1;
                return Action::SafeStop { opened: None };
            }
            self.state = MonitorState::Running;
        }
        if arrival == Arrival::NotYet && self.planned {
            // No controller after its planned stop: nothing is missed.
            self.counts.planned_idle += 1;
            return Action::SafeStop { opened: None };
        }
        // A controller answers again: the planned stop is over (its safe stop stays latched).
        self.planned = false;
        self.counts.cycles += 1;
        match arrival {
            Arrival::OnTime(tau) if !tau.iter().all(|t| t.is_finite()) => {
                self.counts.non_finite += 1;
                self.streak = 0;
                Action::SafeStop { opened: self.safe_stop(k, StopCause::NonFiniteTorque) }
            }
            Arrival::OnTime(tau) => {
                self.counts.on_time += 1;
                self.streak = 0;
                match self.state {
                    MonitorState::Startup | MonitorState::Running | MonitorState::Holding { .. } => {
                        self.state = MonitorState::Running;
                        Action::Apply(tau)
                    }
                    MonitorState::SafeStop { since, cause, good } => {
                        // A cycle in which a trip's cause was present is not a good one.
                        let good = if self.tripped_at(k) { 0 } else { good + 1 };
                        match self.policy.recovery {
                            Recovery::Auto { good_cycles }
                                if good >= good_cycles && cause != StopCause::Operator =>
                            {
                                self.state = MonitorState::Running;
                                self.counts.recoveries += 1;
                                Action::Apply(tau)
                            }
                            _ => {
                                self.state = MonitorState::SafeStop { since, cause, good };
                                Action::SafeStop { opened: None }
                            }
                        }
                    }
                }
            }
            Arrival::NotYet => {
                self.counts.missed += 1;
                self.unanswered = Some(k);
                self.streak += 1;
                self.counts.longest_miss_streak = self.counts.longest_miss_streak.max(self.streak);
                match self.state {
                    MonitorState::Startup | MonitorState::Running if self.policy.max_hold_cycles > 0 => {
                        self.state = MonitorState::Holding { first: k, held: 1 };
                        self.counts.hold_cycles += 1;
                        Action::Hold
                    }
                    MonitorState::Startup | MonitorState::Running => {
                        Action::SafeStop { opened: self.safe_stop(k, StopCause::Missed { first: k }) }
                    }
                    MonitorState::Holding { first, held } if held < self.policy.max_hold_cycles => {
                        self.state = MonitorState::Holding { first, held: held + 1 };
                        self.counts.hold_cycles += 1;
                        Action::Hold
                    }
                    MonitorState::Holding { first, .. } => {
                        Action::SafeStop { opened: self.safe_stop(k, StopCause::Missed { first }) }
                    }
                    MonitorState::SafeStop { since, cause, .. } => {
                        self.state = MonitorState::SafeStop { since, cause, good: 0 };
                        Action::SafeStop { opened: None }
                    }
                }
            }
        }
    }

    /// A torque frame for cycle `frame_k` came while the bridge is at cycle `current_k`
    /// (> frame_k): the previous cycle's answer after its deadline is *late*; anything else is
    /// stale and discarded.
    pub fn on_old_frame(&mut self, frame_k: u64, current_k: u64) -> OldFrame {
        if self.unanswered == Some(frame_k) && frame_k + 1 == current_k {
            self.counts.missed -= 1;
            self.counts.late += 1;
            self.unanswered = None;
            OldFrame::Late
        } else {
            self.counts.stale_discarded += 1;
            OldFrame::Stale
        }
    }

    /// A frame for an older cycle came during cycle `current_k`'s wait: after its next tick, so
    /// it is discarded.
    pub fn on_stale_frame(&mut self) {
        self.counts.stale_discarded += 1;
    }

    /// Safe stop for a cause outside the controller's answers (latched like the others); returns
    /// the cause when this opened the stop. A cause that persists (a lost plant) trips every cycle:
    /// in safe stop already, it restarts the count of good cycles, so auto recovery waits until the
    /// cause is gone.
    pub fn trip(&mut self, k: u64, cause: StopCause) -> Option<StopCause> {
        self.planned |= cause == StopCause::Planned;
        self.last_trip = Some((k, cause));
        match self.state {
            MonitorState::SafeStop { since, cause: first, .. } => {
                self.state = MonitorState::SafeStop { since, cause: first, good: 0 };
                None
            }
            _ => self.safe_stop(k, cause),
        }
    }

    /// The bridge woke `skipped` periods late and skipped them, keeping phase.
    pub fn on_overrun(&mut self, skipped: u64) {
        self.counts.overruns += skipped;
    }

    /// An explicit resume (manual recovery).
    pub fn resume(&mut self) -> Result<(), NotInSafeStop> {
        match self.state {
            MonitorState::SafeStop { .. } => {
                self.state = MonitorState::Running;
                self.streak = 0;
                self.counts.recoveries += 1;
                Ok(())
            }
            _ => Err(NotInSafeStop),
        }
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn each_cause_has_its_own_code() {
        let causes = [
            StopCause::Missed { first: 7 },
            StopCause::NonFiniteTorque,
            StopCause::PlantFault,
            StopCause::FollowingError { joint: 2 },
            StopCause::JointLimit { joint: 1 },
            StopCause::VelocityLimit { joint: 3 },
            StopCause::Operator,
            StopCause::PlantLost,
            StopCause::Planned,
        ];
        let idx: Vec<usize> = causes.iter().map(StopCause::index).collect();
        assert_eq!(idx, (0..StopCause::CODES.len()).collect::<Vec<_>>());
        assert_eq!(StopCause::Missed { first: 99 }.code(), "controller_missing");
        assert_eq!(StopCause::JointLimit { joint: 3 }.code(), StopCause::JointLimit { joint: 1 }.code());
    }

    use super::*;

    const ON: Arrival = Arrival::OnTime([0.0; crate::JOINTS]);
    const NO: Arrival = Arrival::NotYet;

    /// An action's kind, for timelines.
    #[derive(Clone, Copy, Debug, PartialEq, Eq)]
    enum Kind {
        Apply,
        Hold,
        SafeStop,
    }

    fn kind(a: Action) -> Kind {
        match a {
            Action::Apply(_) => Kind::Apply,
            Action::Hold => Kind::Hold,
            Action::SafeStop { .. } => Kind::SafeStop,
        }
    }

    #[test]
    fn decisions_carry_the_torque_the_stop_opened_and_the_fate_of_an_old_frame() {
        let mut m = manual();
        assert!(!m.is_armed());
        assert_eq!(m.on_deadline(0, NO), Action::SafeStop { opened: None }, "not armed: brake, no miss");
        assert_eq!((m.counts().startup, m.counts().cycles, m.counts().missed), (1, 0, 0));
        let tau = [1.0, -2.0, 3.0];
        assert_eq!(m.on_deadline(1, Arrival::OnTime(tau)), Action::Apply(tau));
        assert!(m.is_armed());
        assert_eq!(m.on_deadline(2, NO), Action::Hold);
        assert_eq!(m.on_old_frame(2, 3), OldFrame::Late);
        assert_eq!(m.on_old_frame(0, 3), OldFrame::Stale);
        assert_eq!(m.on_deadline(3, NO), Action::Hold);
        // The hold began at 2 (its late answer did not end it): the stop names 2.
        assert_eq!(m.on_deadline(4, NO), Action::SafeStop { opened: Some(StopCause::Missed { first: 2 }) });
        assert_eq!(m.on_deadline(5, NO), Action::SafeStop { opened: None }, "opened once");
        assert_eq!(m.trip(5, StopCause::Operator), None, "already stopped");
        m.resume().unwrap();
        assert_eq!(m.trip(6, StopCause::Operator), Some(StopCause::Operator));
    }

    fn manual() -> DeadlineMonitor {
        DeadlineMonitor::new(Policy { max_hold_cycles: 2, recovery: Recovery::Manual })
    }

    /// Feeds a timeline from cycle 0; returns the actions.
    fn run(m: &mut DeadlineMonitor, timeline: &[Arrival]) -> Vec<Kind> {
        timeline.iter().enumerate().map(|(k, a)| kind(m.on_deadline(k as u64, *a))).collect()
    }

    #[test]
    fn all_on_time_applies_every_cycle() {
        let mut m = manual();
        let acts = run(&mut m, &[ON; 100]);
        assert!(acts.iter().all(|a| *a == Kind::Apply));
        assert_eq!((m.counts().cycles, m.counts().on_time, m.counts().miss_ratio()), (100, 100, 0.0));
    }

    #[test]
    fn a_short_gap_is_held_and_bridged() {
        let mut m = manual();
        let acts = run(&mut m, &[ON, NO, NO, ON, ON]);
        assert_eq!(acts, [Kind::Apply, Kind::Hold, Kind::Hold, Kind::Apply, Kind::Apply]);
        let c = m.counts();
        assert_eq!((c.missed, c.hold_cycles, c.safe_stops, c.longest_miss_streak), (2, 2, 0, 2));
        assert_eq!(m.state(), MonitorState::Running);
    }

    #[test]
    fn hold_then_safe_stop_at_the_predicted_cycle_and_latched() {
        let mut m = manual();
        // First miss at cycle 10: hold 10 and 11, safe stop at 10 + max_hold = 12.
        let mut timeline = vec![ON; 10];
        timeline.extend([NO; 6]);
        timeline.extend([ON; 20]);
        let acts = run(&mut m, &timeline);
        assert_eq!(&acts[10..12], &[Kind::Hold, Kind::Hold]);
        assert!(acts[12..].iter().all(|a| *a == Kind::SafeStop), "latched even when answers come back");
        assert_eq!(
            m.state(),
            MonitorState::SafeStop { since: 12, cause: StopCause::Missed { first: 10 }, good: 20 }
        );
        let c = m.counts();
        assert_eq!((c.missed, c.safe_stops, c.longest_miss_streak, c.cycles), (6, 1, 6, 36));
        assert!((c.miss_ratio() - 6.0 / 36.0).abs() < 1e-15);
        // Manual recovery.
        m.resume().unwrap();
        assert_eq!(kind(m.on_deadline(36, ON)), Kind::Apply);
        assert_eq!(m.counts().recoveries, 1);
        assert_eq!(m.resume(), Err(NotInSafeStop));
    }

    #[test]
    fn auto_recovery_after_n_good_cycles() {
        let mut m =
            DeadlineMonitor::new(Policy { max_hold_cycles: 1, recovery: Recovery::Auto { good_cycles: 3 } });
        let acts = run(&mut m, &[ON, NO, NO, ON, ON, NO, ON, ON, ON, ON]);
        assert_eq!(
            acts,
            [
                Kind::Apply,
                Kind::Hold,
                Kind::SafeStop,
                Kind::SafeStop,
                Kind::SafeStop,
                Kind::SafeStop, // a miss resets the good count
                Kind::SafeStop,
                Kind::SafeStop,
                Kind::Apply, // third good answer in a row
                Kind::Apply,
            ]
        );
        assert_eq!((m.counts().safe_stops, m.counts().recoveries), (1, 1));
    }

    #[test]
    fn late_versus_missed_and_stale_frames() {
        let mut m = manual();
        kind(m.on_deadline(0, ON));
        kind(m.on_deadline(1, NO));
        // Cycle 1's answer shows up before tick 2: late, not missed.
        m.on_old_frame(1, 2);
        kind(m.on_deadline(2, NO));
        // Cycle 2's answer shows up only at tick 4: it stays missed, the frame is stale.
        kind(m.on_deadline(3, ON));
        m.on_old_frame(2, 4);
        m.on_old_frame(0, 4);
        let c = m.counts();
        assert_eq!((c.on_time, c.late, c.missed, c.stale_discarded), (2, 1, 1, 2));
        assert!((c.miss_ratio() - 0.5).abs() < 1e-15);
    }

    #[test]
    fn nan_torque_is_a_fault_never_applied() {
        let mut m = manual();
        assert_eq!(kind(m.on_deadline(0, ON)), Kind::Apply);
        assert_eq!(kind(m.on_deadline(1, Arrival::OnTime([f64::NAN; crate::JOINTS]))), Kind::SafeStop);
        assert_eq!(
            m.state(),
            MonitorState::SafeStop { since: 1, cause: StopCause::NonFiniteTorque, good: 0 }
        );
        assert_eq!(m.counts().non_finite, 1);
        assert_eq!(kind(m.on_deadline(2, ON)), Kind::SafeStop);
    }

    #[test]
    fn trips_latch_and_an_operator_stop_never_recovers_by_itself() {
        let mut m =
            DeadlineMonitor::new(Policy { max_hold_cycles: 2, recovery: Recovery::Auto { good_cycles: 2 } });
        kind(m.on_deadline(0, ON));
        m.trip(1, StopCause::FollowingError { joint: 2 });
        assert_eq!(kind(m.on_deadline(1, ON)), Kind::SafeStop, "the trip's own cycle is not good");
        assert_eq!(kind(m.on_deadline(2, ON)), Kind::SafeStop);
        assert_eq!(kind(m.on_deadline(3, ON)), Kind::Apply, "auto recovery after 2 good answers");
        m.trip(4, StopCause::Operator);
        m.trip(4, StopCause::JointLimit { joint: 1 });
        assert!(
            matches!(m.state(), MonitorState::SafeStop { cause: StopCause::Operator, .. }),
            "the first cause is kept"
        );
        for k in 4..20 {
            assert_eq!(kind(m.on_deadline(k, ON)), Kind::SafeStop);
        }
        m.resume().unwrap();
        assert_eq!(kind(m.on_deadline(20, ON)), Kind::Apply);
        assert_eq!(m.counts().safe_stops, 2);
        let by_cause = m.counts().stops_by_cause;
        assert_eq!(
            (by_cause[StopCause::FollowingError { joint: 1 }.index()], by_cause[StopCause::Operator.index()]),
            (1, 1),
            "each stop under its first cause; the joint limit came during a stop"
        );
        assert_eq!(by_cause.iter().sum::<u64>(), 2);
    }

    #[test]
    fn no_hold_allowed_means_safe_stop_at_the_first_miss() {
        let mut m = DeadlineMonitor::new(Policy { max_hold_cycles: 0, recovery: Recovery::Manual });
        assert_eq!(run(&mut m, &[ON, NO]), [Kind::Apply, Kind::SafeStop]);
    }

    #[test]
    fn a_persisting_cause_holds_off_auto_recovery() {
        let mut m =
            DeadlineMonitor::new(Policy { max_hold_cycles: 2, recovery: Recovery::Auto { good_cycles: 3 } });
        kind(m.on_deadline(0, ON));
        for k in 1..10 {
            m.trip(k, StopCause::PlantLost);
            assert_eq!(kind(m.on_deadline(k, ON)), Kind::SafeStop, "cycle {k}: the plant is still lost");
        }
        let after: Vec<Kind> = (10..13).map(|k| kind(m.on_deadline(k, ON))).collect();
        assert_eq!(after, [Kind::SafeStop, Kind::SafeStop, Kind::Apply], "3 good cycles once it is back");
        assert_eq!(m.counts().safe_stops, 1);
    }

    #[test]
    fn a_cause_that_comes_during_a_stop_is_shown_as_what_holds_it() {
        let mut m =
            DeadlineMonitor::new(Policy { max_hold_cycles: 0, recovery: Recovery::Auto { good_cycles: 3 } });
        kind(m.on_deadline(0, ON));
        kind(m.on_deadline(1, NO));
        assert_eq!(m.held_by(1), None, "the stop's own cause is not shown twice");
        m.trip(2, StopCause::PlantLost);
        kind(m.on_deadline(2, ON));
        assert!(matches!(m.state(), MonitorState::SafeStop { cause: StopCause::Missed { first: 1 }, .. }));
        assert_eq!(m.held_by(2), Some(StopCause::PlantLost), "the lost plant holds the stop now");
        kind(m.on_deadline(3, ON));
        assert_eq!(m.held_by(3), None, "a cycle without the trip");
    }

    #[test]
    fn a_planned_stop_counts_no_misses() {
        let mut m = DeadlineMonitor::new(Policy { max_hold_cycles: 2, recovery: Recovery::Manual });
        kind(m.on_deadline(0, ON));
        m.trip(1, StopCause::Planned);
        for k in 1..50 {
            assert_eq!(kind(m.on_deadline(k, NO)), Kind::SafeStop);
        }
        let c = *m.counts();
        assert_eq!((c.cycles, c.missed, c.hold_cycles, c.planned_idle, c.safe_stops), (1, 0, 0, 49, 1));
    }
}
