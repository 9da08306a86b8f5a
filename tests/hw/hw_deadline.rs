//! Which answers the `run-hw` loop calls late, against in-process virtual
//! robots on a virtual clock (deterministic: no wall-clock time is measured
//! or asserted). Each robot judges every Command against its own deadline,
//! so the controller's verdicts can be checked answer by answer: a robot
//! whose clock runs 0.1 % slow, one that stalls for 15.8 ms and then
//! re-bases its schedule, and one whose clock runs fast; in each, one State leaves
//! the robot late and one controller step overruns, and exactly those two
//! answers must be called late.

use std::cell::Cell;
use std::collections::BTreeMap;
use std::rc::Rc;
use std::time::Duration;

use puma_mpc::hw::protocol::*;
use puma_mpc::hw::realtime::*;
use puma_mpc::hw::safety::*;
use puma_mpc::hw::timing::DeadlineStats;
use puma_mpc::hw::*;
use puma_mpc::robot::JointVector;

const H: f64 = 1e-3;
const H_NS: f64 = 1e6;

/// The shared virtual clock, ns.
type Clock = Rc<Cell<u64>>;

/// How a virtual robot keeps time (on the controller's clock).
#[derive(Clone, Copy)]
struct Schedule {
    /// Controller ns per robot ns (1.001: the robot's clock runs 0.1 % slow).
    rate: f64,
    /// After the answer to this State (counted from the first enabled
    /// one), the robot stalls this long and re-bases: it sends no State for
    /// the ticks of the stall (its seq skips them), and its later ticks,
    /// and deadlines, come the rest of a period later.
    stall: Option<(u64, u64)>,
    /// This State (counted from the first enabled one) leaves the robot
    /// 0.8·h after its tick.
    late_state: u64,
}

/// A robot on the virtual clock. It issues State k at its tick (plus a
/// one-way latency of 20–32 µs), judges each Command on arrival (20 µs
/// after it was sent) against its deadline 0.9·h (robot time) after the
/// tick, and reports `ENABLED` once an enabled Command was on time.
struct VirtualRobot {
    clock: Clock,
    schedule: Schedule,
    /// The seq of the first enabled Command, once seen.
    enabled_from: Option<u64>,
    /// The tick of each issued State, ns.
    ticks: BTreeMap<u64, u64>,
    /// The robot's verdict on each enabled Command: on time or not.
    verdicts: BTreeMap<u64, bool>,
    seq: u64,
    answered: bool,
    applying: bool,
    stopped: bool,
    shift_ns: u64,
    counters: LinkCounters,
}

impl VirtualRobot {
    fn new(clock: Clock, schedule: Schedule) -> Self {
        clock.set(1_000_000_000);
        VirtualRobot {
            clock,
            schedule,
            enabled_from: None,
            ticks: BTreeMap::new(),
            verdicts: BTreeMap::new(),
            seq: 0,
            answered: false,
            applying: false,
            stopped: false,
            shift_ns: 0,
            counters: LinkCounters::default(),
        }
    }

    fn tick(&self, seq: u64) -> u64 {
        1_000_000_000 + ((seq - 1) as f64 * H_NS * self.schedule.rate) as u64 + self.shift_ns
    }

    fn arrival(&self, seq: u64) -> u64 {
        let mut latency = 20_000 + (seq * 7919 % 13) * 1000;
        if self
            .enabled_from
            .is_some_and(|e| seq == e + self.schedule.late_state)
        {
            latency += (0.8 * H_NS) as u64;
        }
        self.tick(seq) + latency
    }

    fn state(&self, seq: u64, status: u32) -> State {
        State {
            status,
            seq,
            t: (seq - 1) as f64 * H,
            q: JointVector::repeat(6, 0.1),
            qd: JointVector::zeros(6),
        }
    }

    /// Closes the open period: a miss if it was not answered in time.
    fn close(&mut self) {
        if !self.answered && self.enabled_from.is_some_and(|e| self.seq >= e) {
            self.verdicts.insert(self.seq, false);
        }
        if let (Some(e), Some((after, ns))) = (self.enabled_from, self.schedule.stall) {
            if self.seq == e + after {
                // The ticks of the stall pass without States (its seq, and
                // t with it, skip them); the schedule moves by the rest.
                self.seq += ns / H_NS as u64;
                self.shift_ns += ns % H_NS as u64;
            }
        }
    }

    /// Issues the next State (at its arrival on the clock, if not yet
    /// there); several due at once: the newest, the others superseded.
    fn issue(&mut self) -> State {
        self.close();
        let mut next = self.seq + 1;
        let now = self.clock.get();
        if self.arrival(next) > now {
            self.clock.set(self.arrival(next));
        } else {
            while self.arrival(next + 1) <= now {
                self.counters.superseded += 1;
                self.ticks.insert(next, self.tick(next));
                if self.enabled_from.is_some() {
                    self.verdicts.insert(next, false);
                }
                next += 1;
            }
        }
        self.seq = next;
        self.answered = false;
        self.ticks.insert(next, self.tick(next));
        self.counters.states_accepted += 1;
        self.state(next, if self.applying { STATUS_ENABLED } else { 0 })
    }
}

impl Robot for VirtualRobot {
    fn connect(&mut self, _timeout: Duration) -> Result<State, LinkError> {
        self.counters.hellos_sent += 1;
        Ok(self.issue())
    }

    fn next_state(&mut self, _timeout: Duration) -> Result<Wait, LinkError> {
        if self.stopped {
            return Ok(Wait::Timeout);
        }
        Ok(Wait::State(self.issue()))
    }

    fn send(&mut self, cmd: &Command) -> Result<(), LinkError> {
        self.counters.commands_sent += 1;
        if cmd.enable() && self.enabled_from.is_none() {
            self.enabled_from = Some(cmd.seq);
        }
        let arrival = self.clock.get() + 20_000;
        let deadline = self.ticks[&self.seq] + (0.9 * H_NS * self.schedule.rate) as u64;
        let on_time = cmd.seq == self.seq && !self.answered && arrival <= deadline;
        if on_time {
            self.answered = true;
            self.applying |= cmd.enable();
        }
        if cmd.enable() {
            self.verdicts.insert(cmd.seq, on_time);
        }
        Ok(())
    }

    fn stop(&mut self, _timeout: Duration) -> Result<Option<State>, LinkError> {
        self.counters.stops_sent += 1;
        self.stopped = true;
        Ok(Some(self.state(self.seq + 1, STATUS_STOPPED)))
    }

    fn counters(&self) -> &LinkCounters {
        &self.counters
    }

    fn now_ns(&self) -> u64 {
        self.clock.get()
    }
}

/// Answers 150 µs after each State (on the virtual clock), 0.95·h after
/// the State of sample `overrun`.
struct Steady {
    clock: Clock,
    overrun: u64,
}

impl PeriodController for Steady {
    fn step(&mut self, k: u64, m: &Measurement) -> Result<StepOutput, &'static str> {
        let took = if k == self.overrun {
            0.95 * H_NS
        } else {
            150e3
        };
        self.clock.set(self.clock.get() + took as u64);
        Ok(StepOutput {
            tau: JointVector::zeros(6),
            q_ref: m.q,
            qd_estimate: JointVector::zeros(6),
        })
    }
}

fn settings(samples: u64) -> LoopSettings {
    LoopSettings {
        period: H,
        samples,
        handshake_timeout: Duration::from_secs(2),
        realtime: false,
        limits: SafetyLimits {
            joint_limits: vec![(-1.0, 1.0); 6],
            joint_limit_margin: 0.05,
            velocity_limit: JointVector::repeat(6, 5.0),
            torque_limit: JointVector::repeat(6, 500.0),
            tracking_error_limit: JointVector::repeat(6, 1.0),
            state_timeout_periods: 50,
            not_enabled_periods: 10,
            deadline_budget: 0.99,
            budget_policy: BudgetPolicy::Count,
            lost_periods_limit: 20,
        },
    }
}

/// Runs 4000 samples against a robot keeping `schedule`, the controller
/// overrunning at sample 1500; returns the loop's outcome and the robot.
fn session(schedule: Schedule) -> (LoopOutcome, VirtualRobot) {
    let clock: Clock = Rc::new(Cell::new(0));
    let mut robot = VirtualRobot::new(clock.clone(), schedule);
    let mut c = Steady {
        clock,
        overrun: 1500,
    };
    let out = run_session(&mut robot, &settings(4000), &mut c, |_| Ok(()), |_, ()| {}).unwrap();
    assert_eq!(out.end, LoopEnd::Completed);
    (out, robot)
}

/// The answers the controller called late are exactly those the robot
/// missed: the overrun and the answer to the late State.
fn check_verdicts(out: &LoopOutcome, robot: &VirtualRobot, schedule: Schedule) {
    let e = robot.enabled_from.unwrap();
    let answered: Vec<u64> = out.timing.iter().map(|r| r.seq).collect();
    let missed: Vec<u64> = answered
        .iter()
        .copied()
        .filter(|s| robot.verdicts.get(s) == Some(&false))
        .collect();
    let called_late: Vec<u64> = out
        .timing
        .iter()
        .filter(|r| r.late)
        .map(|r| r.seq)
        .collect();
    // The overrun is the 1500th sample: later in seq by the ticks a stall
    // before it skipped.
    let skipped = match schedule.stall {
        Some((after, ns)) if after < 1500 => ns / H_NS as u64,
        _ => 0,
    };
    let mut expected = [e + 1500 + skipped, e + schedule.late_state];
    expected.sort();
    assert_eq!(missed, expected, "the robot's misses");
    assert_eq!(called_late, missed, "the controller's late answers");
    assert_eq!(out.late_answers(), 2);
    assert_eq!(out.late.certain, 1, "the overrun is certain");
    let d = DeadlineStats::of(out, H);
    assert_eq!((d.late_answers, d.late_answers_certain), (2, 1));
    assert_eq!(
        d.robot_verdict.on_time, 1,
        "the first answer enabled the robot"
    );
    assert_eq!(d.robot_verdict.not_enabled_states, 0);
    assert!(!d.robot_verdict.watchdog_tripped);
}

/// How many answers one offset for the whole run (the smallest
/// recv − t_robot, as `run-hw` used to estimate) would call late.
fn constant_offset_late(out: &LoopOutcome) -> usize {
    let min = out
        .timing
        .iter()
        .map(|r| r.recv_s - r.t_robot)
        .fold(f64::INFINITY, f64::min);
    out.timing
        .iter()
        .filter(|r| r.t_robot + min + 0.9 * H < r.send_s)
        .count()
}

#[test]
fn a_robot_clock_0_1_percent_slow_gives_no_false_late_answers() {
    let schedule = Schedule {
        rate: 1.001,
        stall: None,
        late_state: 3000,
    };
    let (out, robot) = session(schedule);
    check_verdicts(&out, &robot, schedule);
    // 4 ms of drift over the run; a single offset would call most answers late.
    assert!(
        (out.late.clock_offset_span_us - 4000.0).abs() < 50.0,
        "{:?}",
        out.late
    );
    assert!(
        constant_offset_late(&out) > 2500,
        "{}",
        constant_offset_late(&out)
    );
}

#[test]
fn a_robot_that_stalls_15_ms_and_re_bases_gives_no_false_late_answers() {
    let schedule = Schedule {
        rate: 1.0,
        stall: Some((1000, 15_800_000)),
        late_state: 2500,
    };
    let (out, robot) = session(schedule);
    check_verdicts(&out, &robot, schedule);
    let e = robot.enabled_from.unwrap();
    // The 15 ticks of the stall had no State; no other was lost.
    let gaps: Vec<u64> = out
        .timing
        .windows(2)
        .map(|w| w[1].seq - w[0].seq)
        .filter(|&g| g != 1)
        .collect();
    assert_eq!(gaps, [16]);
    assert_eq!(out.unanswered, 15);
    // The answer after the stall kept its slack (≈ 0.9·h − 150 µs).
    let after = out.timing.iter().find(|r| r.seq == e + 1016).unwrap();
    assert!(after.slack_us > 700.0, "{}", after.slack_us);
    assert!(
        constant_offset_late(&out) > 2500,
        "{}",
        constant_offset_late(&out)
    );
}

#[test]
fn a_robot_clock_0_1_percent_fast_gives_no_false_late_answers() {
    let schedule = Schedule {
        rate: 0.999,
        stall: None,
        late_state: 200,
    };
    let (out, robot) = session(schedule);
    check_verdicts(&out, &robot, schedule);
    // Early answers would look late against the offset of the run's end.
    assert!(
        constant_offset_late(&out) > 2500,
        "{}",
        constant_offset_late(&out)
    );
}

#[test]
fn a_first_answer_the_robot_never_applied_is_late_by_its_status() {
    // The overrun at sample 0: the robot never saw an enabled command in
    // time, so the next State still does not report ENABLED.
    let clock: Clock = Rc::new(Cell::new(0));
    let schedule = Schedule {
        rate: 1.0,
        stall: None,
        late_state: 100,
    };
    let mut robot = VirtualRobot::new(clock.clone(), schedule);
    let mut c = Steady { clock, overrun: 0 };
    let out = run_session(&mut robot, &settings(50), &mut c, |_| Ok(()), |_, ()| {}).unwrap();
    assert!(out.timing[0].late);
    assert_eq!(out.late.robot_missed, 1);
    assert_eq!(out.late.robot_on_time, 1, "the second answer enabled it");
    assert_eq!(out.late_answers(), 1);
}
