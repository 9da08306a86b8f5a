//! The real-time loop of `run-hw`, written once over the [`Robot`] trait:
//! handshake, period check, the hold phase while what depends on the start
//! pose is prepared, then one controller step and one Command per State, the
//! safety monitor,
//! and STOP on every way out. The controller is anything implementing
//! [`PeriodController`] (the same `ControlLoop` as `simulate` in the
//! binary; simple laws in tests).
//!
//! Inside the loop nothing allocates and the only I/O is the robot link:
//! per-period timing goes as a [`TimingRow`] into a [`TimingSink`] (a
//! buffer reserved for the whole run in [`run_session`]; the bounded queue
//! to `run-hw`'s log writer in [`run_session_into`]). Which answers were
//! late is judged from the rows by [`super::deadline`], after STOP or, as
//! `run-hw` streams them, a few rows behind.

use std::panic::{self, AssertUnwindSafe};
use std::time::Duration;

use serde::Serialize;

use super::deadline::{self, LateCounts};
use super::link::{LinkCounters, LinkError, Robot, Wait};
use super::period::{TimingRow, TimingSink};
use super::protocol::{Command, State, FLAG_ENABLE};
use super::safety::{SafetyLimits, SafetyMonitor, TripReason};
use super::sys;
use crate::robot::JointVector;
use crate::signals;

/// What a controller sees of one State.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Measurement {
    /// The State's seq.
    pub seq: u64,
    /// Robot time, s.
    pub t: f64,
    /// Joint angles, rad.
    pub q: JointVector,
    /// Joint velocities, rad/s, if the robot measures them.
    pub qd: Option<JointVector>,
    /// Joint torques the robot measured, N·m, if it does
    /// ([`Robot::measured_torque`]).
    pub tau_measured: Option<JointVector>,
}

/// What a controller returns for one sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepOutput {
    /// The torque to apply over the period, N·m.
    pub tau: JointVector,
    /// The reference q_d at this sample, rad (for the tracking-error check).
    pub q_ref: JointVector,
    /// The controller's velocity estimate, rad/s (NaN if it has none); the
    /// velocity check uses it for each joint whose q̇ the robot does not
    /// report (NaN).
    pub qd_estimate: JointVector,
}

/// A controller driven one sample at a time by the loop.
pub trait PeriodController {
    /// Sample `k`: 0 for the first enabled State, then one more for each
    /// State answered. A period whose State was lost (or skipped for a
    /// newer one) is not a sample: the reference does not move with the
    /// robot's seq, and a run of `samples` samples answers that many
    /// States. Must not allocate. An error (a static description: nothing
    /// is allocated) stops the run.
    fn step(&mut self, k: u64, meas: &Measurement) -> Result<StepOutput, &'static str>;

    /// The Command of sample `k` (the output of the last [`Self::step`])
    /// has left: what it carried was applied, and may be recorded as such.
    /// Not called for an output the loop refused (a torque over its limit,
    /// a velocity or tracking trip) or could not send. Must not allocate;
    /// an error (the record could not be kept) stops the run.
    fn sent(&mut self, _k: u64) -> Result<(), &'static str> {
        Ok(())
    }
}

/// The loop's settings.
#[derive(Clone, Debug)]
pub struct LoopSettings {
    /// The configuration's period h, s; the robot's must match it.
    pub period: f64,
    /// Number of samples to run (the run's duration / h).
    pub samples: u64,
    /// How long the hello is resent before giving up.
    pub handshake_timeout: Duration,
    /// The safety limits.
    pub limits: SafetyLimits,
    /// `--rt`: lock memory, pin to a core, SCHED_FIFO, once the hold phase
    /// is over (so the preparation does not compete with the loop's core).
    pub realtime: bool,
}

/// How the loop ended.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(tag = "end", rename_all = "kebab-case")]
pub enum LoopEnd {
    /// All samples ran.
    Completed,
    /// A safety trip.
    Tripped {
        /// Why.
        reason: TripReason,
    },
    /// A stop signal (`crate::signals::STOP_SIGNALS`).
    Signal {
        /// The signal number.
        signal: i32,
    },
}

impl LoopEnd {
    /// The process exit code: 0, 1 for a trip, 128 + signal.
    pub fn exit_code(&self) -> i32 {
        match self {
            LoopEnd::Completed => 0,
            LoopEnd::Tripped { .. } => 1,
            LoopEnd::Signal { signal } => signals::signal_exit_code(*signal),
        }
    }

    /// One line saying how the run ended.
    pub fn describe(&self) -> String {
        match self {
            LoopEnd::Completed => "completed".into(),
            LoopEnd::Tripped { reason } => format!("stopped: {reason}"),
            LoopEnd::Signal { signal } => format!("stopped by {}", signals::signal_name(*signal)),
        }
    }
}

/// Errors before the loop could run.
#[derive(Debug, thiserror::Error)]
pub enum LoopError {
    /// The link failed.
    #[error(transparent)]
    Link(#[from] LinkError),
    /// The robot's period is not the configuration's.
    #[error("the robot's period is {robot} s (from its States' t) but the configuration's h is {config} s; STOP sent, nothing was enabled")]
    PeriodMismatch {
        /// The robot's period, s.
        robot: f64,
        /// The configured h, s.
        config: f64,
    },
    /// The robot's first States say it is not ready.
    #[error("before anything was enabled: {0}; STOP sent")]
    NotReady(TripReason),
    /// The controller could not be prepared for the robot's start pose.
    #[error("{0}; STOP sent, nothing was enabled")]
    Controller(String),
    /// A stop signal came during the handshake or the hold phase (exit
    /// code 128 + the signal, as for one during the run).
    #[error("interrupted by {} before anything was enabled; STOP sent", signals::signal_name(*.0))]
    Interrupted(i32),
}

/// Everything the loop produced.
#[derive(Clone, Debug)]
pub struct LoopOutcome {
    /// How it ended.
    pub end: LoopEnd,
    /// The robot's first State (the start pose).
    pub first_state: State,
    /// The robot's period read from its States, s.
    pub robot_period: f64,
    /// One row per answered State ([`run_session`]; empty from
    /// [`run_session_into`], whose sink got them).
    pub timing: Vec<TimingRow>,
    /// Whether the robot waited for every answer (lock-step): then no
    /// answer is judged late.
    pub lock_step: bool,
    /// The robot's last State after STOP, if it came.
    pub last_state: Option<State>,
    /// Whether the loop sent STOP (false when the robot ended the session
    /// itself, with a STOPPED State).
    pub stop_sent: bool,
    /// When the enabled loop ended, on the wall clock (UNIX time, s): taken
    /// as it broke out, right before STOP went out (or, when the robot ended
    /// the session itself, when the loop saw it). What comes after — the
    /// wait for the robot's last State, the logs, the figures — is not the
    /// loop stopping.
    pub stopped_unix_s: f64,
    /// Samples run: States answered with ENABLE set (the run's `samples`
    /// when it completed).
    pub answered: u64,
    /// Periods of the enabled loop that went unanswered: their States lost,
    /// or skipped for a newer one (the seqs between two answered States).
    pub unanswered: u64,
    /// The last State the loop received before it ended (the one that ended
    /// it, unless that one was answered).
    pub last_received: State,
    /// How many answers were late, and on what evidence (filled in by
    /// [`Self::finish_timing`]).
    pub late: LateCounts,
    /// The link's counters at the end.
    pub link: LinkCounters,
    /// Controller steps over the deadline budget.
    pub budget_overruns: u64,
    /// States answered during the hold phase (before enabling).
    pub hold_periods: u64,
    /// What `--rt` obtained (None without `--rt`).
    pub realtime: Option<sys::RtSetup>,
    /// What the link said of the session ([`Robot::report`]).
    pub link_report: Option<serde_json::Value>,
}

/// The SCHED_FIFO priority `--rt` asks for: 80, as real-time control loops
/// commonly use; above the kernel's threaded interrupts (50), which is safe
/// because the loop thread blocks in `ppoll` for most of each period.
pub const RT_PRIORITY: i32 = 80;

fn measurement(s: &State, tau_measured: Option<JointVector>) -> Measurement {
    Measurement {
        seq: s.seq,
        t: s.t,
        q: s.q,
        qd: (!s.encoder_only()).then_some(s.qd),
        tau_measured,
    }
}

fn hold(seq: u64, n: usize) -> Command {
    Command {
        flags: 0,
        seq,
        tau: JointVector::zeros(n),
    }
}

/// The trip reason of a link error in the enabled loop (`during` says what
/// the loop was doing); nothing is allocated.
fn link_trip(e: &LinkError, during: &'static str) -> TripReason {
    match *e {
        LinkError::SeqJumps {
            last_seq,
            seq,
            in_a_row,
        } => TripReason::SeqJumps {
            last_seq,
            seq,
            in_a_row,
        },
        LinkError::BadTimes {
            seq, t, in_a_row, ..
        } => TripReason::BadTimes { seq, t, in_a_row },
        LinkError::RobotError(f) => TripReason::RobotError {
            what: f.what,
            mode: f.mode,
            seq: f.seq,
        },
        LinkError::LostCycles { in_a_row } => TripReason::LostCycles { in_a_row },
        LinkError::Io(ref io) => TripReason::LinkFailed {
            during,
            errno: io.raw_os_error().unwrap_or(0),
        },
        _ => TripReason::LinkFailed { during, errno: 0 },
    }
}

/// The robot of a session, which is sent STOP when this is dropped unless
/// [`Self::stop`] has sent it already (or the robot ended the session): on
/// every way out of [`run_session`], an early return, an error, a panic
/// unwinding through it.
struct StopOnExit<'r, R: Robot> {
    robot: &'r mut R,
    wait: Duration,
    done: bool,
    /// Whether STOP was sent (the link's count of them grew).
    sent: bool,
}

impl<'r, R: Robot> StopOnExit<'r, R> {
    fn new(robot: &'r mut R, wait: Duration) -> Self {
        StopOnExit {
            robot,
            wait,
            done: false,
            sent: false,
        }
    }

    /// Sends STOP (once) and waits for the robot's last State.
    fn stop(&mut self) -> Option<State> {
        if std::mem::replace(&mut self.done, true) {
            return None;
        }
        // Sent only if the link says it sent something: a Franka with no
        // motion accepted has nothing to stop, and "STOP sent" would be
        // said of nothing.
        let before = self.robot.counters().stops_sent;
        let last = self.robot.stop(self.wait).ok().flatten();
        self.sent = self.robot.counters().stops_sent > before;
        last
    }

    /// No STOP needed (the robot has ended the session).
    fn disarm(&mut self) {
        self.done = true;
    }
}

impl<R: Robot> std::ops::Deref for StopOnExit<'_, R> {
    type Target = R;
    fn deref(&self) -> &R {
        self.robot
    }
}

impl<R: Robot> std::ops::DerefMut for StopOnExit<'_, R> {
    fn deref_mut(&mut self) -> &mut R {
        self.robot
    }
}

impl<R: Robot> Drop for StopOnExit<'_, R> {
    fn drop(&mut self) {
        self.stop();
    }
}

fn stop_wait(h: f64) -> Duration {
    Duration::from_secs_f64((20.0 * h).max(0.1))
}

/// Runs a session with `controller` (built beforehand: nothing of it
/// depends on the robot): connect; hold the robot still (ENABLE clear) while
/// `prepare` computes, in a separate thread, what depends on the robot's
/// first State (the reference moved to its pose), and the robot's period is checked
/// against `settings.period`; `install` hands the prepared data to the
/// controller; then `settings.samples` enabled samples, and STOP.
/// Every timing row is kept in [`LoopOutcome::timing`] (reserved for the
/// whole run beforehand), and judged after STOP
/// ([`LoopOutcome::finish_timing`]); `run-hw` streams them instead
/// ([`run_session_into`]).
pub fn run_session<R, C, D>(
    robot: &mut R,
    settings: &LoopSettings,
    controller: &mut C,
    prepare: impl FnOnce(&State) -> Result<D, String> + Send,
    install: impl FnOnce(&mut C, D),
) -> Result<LoopOutcome, LoopError>
where
    R: Robot,
    C: PeriodController,
    D: Send,
{
    let mut rows: Vec<TimingRow> = Vec::with_capacity(settings.samples as usize + 1);
    let mut outcome = run_session_into(robot, settings, controller, prepare, install, &mut rows)?;
    outcome.timing = rows;
    // A lock-step robot waits for each answer and its time is not the wall
    // clock's: no answer can be late, and an offset estimate would only
    // measure how much faster than real time it ran.
    if !outcome.lock_step {
        outcome.finish_timing(settings.period);
    }
    Ok(outcome)
}

/// [`run_session`] with each timing row handed to `timing` as it is made,
/// unjudged, and nothing kept of it: memory does not grow with the
/// session. A row the sink refuses stops the session
/// ([`TripReason::LogWriter`]).
pub fn run_session_into<R, C, D>(
    robot: &mut R,
    settings: &LoopSettings,
    controller: &mut C,
    prepare: impl FnOnce(&State) -> Result<D, String> + Send,
    install: impl FnOnce(&mut C, D),
    timing: &mut impl TimingSink,
) -> Result<LoopOutcome, LoopError>
where
    R: Robot,
    C: PeriodController,
    D: Send,
{
    let h = settings.period;
    let timeout = Duration::from_secs_f64(h * settings.limits.state_timeout_periods as f64);
    let mut realtime = settings.realtime.then(|| {
        let mut rt = sys::RtSetup::default();
        sys::lock_memory(&mut rt);
        rt
    });
    let first = match robot.connect(settings.handshake_timeout) {
        Ok(first) => first,
        Err(LinkError::Interrupted(sig)) => {
            // Nothing was enabled; STOP anyway, should the robot have heard
            // a hello.
            let _ = robot.stop(stop_wait(h));
            return Err(LoopError::Interrupted(sig));
        }
        Err(e) => return Err(e.into()),
    };
    // From here on STOP goes out on every way out, a panic included.
    let robot = &mut StopOnExit::new(robot, stop_wait(h));
    let t_origin = robot.now_ns();
    let mut monitor = SafetyMonitor::new(settings.limits.clone());
    let fail = |robot: &mut StopOnExit<'_, R>, e: LoopError| -> LoopError {
        robot.stop();
        e
    };

    // Hold phase: answer with ENABLE clear until the period is known and the
    // preparation is done.
    let (prepared, mut state, hold_periods, robot_period) = std::thread::scope(|scope| {
        let worker = scope.spawn(move || prepare(&first));
        let mut state = first;
        let mut period = None;
        let mut holds = 0u64;
        loop {
            if let Err(r) = monitor.check_status(state.seq, state.status, false) {
                return Err(fail(robot, LoopError::NotReady(r)));
            }
            if let Err(r) = monitor.check_position(&state.q) {
                return Err(fail(robot, LoopError::NotReady(r)));
            }
            if period.is_none() && state.seq > 1 {
                let p = state.t / (state.seq - 1) as f64;
                if (p - h).abs() > 1e-6 * h {
                    return Err(fail(
                        robot,
                        LoopError::PeriodMismatch {
                            robot: p,
                            config: h,
                        },
                    ));
                }
                period = Some(p);
                // From now on the link can tell a State whose t disagrees
                // with its seq.
                robot.set_period(p);
            }
            if period.is_some() && worker.is_finished() {
                break;
            }
            robot
                .send(&hold(state.seq, state.q.len()))
                .map_err(|e| fail(robot, e.into()))?;
            holds += 1;
            loop {
                if let Some(sig) = signals::pending_signal() {
                    return Err(fail(robot, LoopError::Interrupted(sig)));
                }
                match robot
                    .next_state(timeout)
                    .map_err(|e| fail(robot, e.into()))?
                {
                    Wait::State(s) => {
                        state = s;
                        break;
                    }
                    Wait::Interrupted => continue,
                    Wait::Timeout => {
                        let r = TripReason::NoState {
                            periods: settings.limits.state_timeout_periods,
                            last_seq: state.seq,
                        };
                        return Err(fail(robot, LoopError::NotReady(r)));
                    }
                }
            }
        }
        let prepared = match worker.join() {
            Ok(Ok(d)) => d,
            Ok(Err(msg)) => return Err(fail(robot, LoopError::Controller(msg))),
            Err(_) => {
                return Err(fail(
                    robot,
                    LoopError::Controller("preparing for the start pose panicked".into()),
                ))
            }
        };
        Ok((prepared, state, holds, period.unwrap_or(h)))
    })?;
    install(controller, prepared);
    // The robot's own start of the motion (a Franka's Move), after the
    // preparation and before the first enabled Command.
    match robot.begin(settings.handshake_timeout) {
        Ok(Some(s)) => state = s,
        Ok(None) => {}
        Err(LinkError::Interrupted(sig)) => return Err(fail(robot, LoopError::Interrupted(sig))),
        Err(e) => return Err(fail(robot, e.into())),
    }
    if let Some(rt) = &mut realtime {
        sys::pin_and_prioritise(rt, RT_PRIORITY);
    }

    // The enabled loop. k counts the States answered, never the robot's
    // seq: a lost period is not a sample run, and a bogus seq can move
    // neither the reference nor the end of the run.
    let mut k = 0u64;
    let mut answered_seq: Option<u64> = None;
    let mut enable_sent = false;
    let end = 'run: loop {
        let recv_ns = robot.now_ns();
        if let Some(signal) = signals::pending_signal() {
            break LoopEnd::Signal { signal };
        }
        if let Err(reason) = monitor.check_status(state.seq, state.status, enable_sent) {
            break LoopEnd::Tripped { reason };
        }
        if k >= settings.samples {
            break LoopEnd::Completed;
        }
        if let Some(last) = answered_seq {
            // The seqs between the last answered State and this one are
            // periods the robot had no answer for.
            let skipped = state.seq.saturating_sub(last + 1);
            if let Err(reason) = monitor.check_unanswered(skipped) {
                break LoopEnd::Tripped { reason };
            }
        }
        if let Err(reason) = monitor.check_position(&state.q) {
            break LoopEnd::Tripped { reason };
        }
        let meas = measurement(&state, robot.measured_torque());
        let step_ns = robot.now_ns();
        // A panic in the step is a trip like any other (STOP, logs kept);
        // the controller is not stepped again.
        let stepped = panic::catch_unwind(AssertUnwindSafe(|| controller.step(k, &meas)));
        let out = match stepped {
            Ok(Ok(out)) => out,
            Ok(Err(what)) => {
                break LoopEnd::Tripped {
                    reason: TripReason::Controller { what },
                }
            }
            Err(_) => {
                break LoopEnd::Tripped {
                    reason: TripReason::Controller {
                        what: "its step panicked",
                    },
                }
            }
        };
        // Measured q̇ where the robot reports it, the estimate per joint
        // where it does not (NaN), before the Command can leave.
        let checks = monitor
            .check_velocity_or_estimate(meas.qd.as_deref(), &out.qd_estimate)
            .and_then(|_| monitor.check_tracking(&out.q_ref, &state.q))
            .and_then(|_| monitor.check_torque(&out.tau));
        if let Err(reason) = checks {
            break LoopEnd::Tripped { reason };
        }
        let stepped_ns = robot.now_ns();
        let cmd = Command {
            flags: FLAG_ENABLE,
            seq: state.seq,
            tau: out.tau,
        };
        let sending_ns = robot.now_ns();
        if let Err(e) = robot.send(&cmd) {
            break LoopEnd::Tripped {
                reason: link_trip(&e, "sending a Command"),
            };
        }
        enable_sent = true;
        answered_seq = Some(state.seq);
        let send_ns = robot.now_ns();
        let compute_us = (send_ns - recv_ns) as f64 / 1e3;
        let row = TimingRow {
            seq: state.seq,
            t_robot: state.t,
            recv_s: (recv_ns - t_origin) as f64 / 1e9,
            send_s: (send_ns - t_origin) as f64 / 1e9,
            compute_us,
            slack_us: 0.0,
            status: state.status,
            late: false,
            control_us: (stepped_ns - step_ns) as f64 / 1e3,
            send_us: (send_ns - sending_ns) as f64 / 1e3,
        };
        // What was applied is recorded (the sample, then its timing), and
        // only that: a refused output never reaches the records.
        let recorded = controller.sent(k);
        let timed = timing.record(&row);
        k += 1;
        if let Err(what) = recorded.and(timed) {
            break LoopEnd::Tripped {
                reason: TripReason::LogWriter { what },
            };
        }
        if let Err(reason) = monitor.check_budget(compute_us, h) {
            break LoopEnd::Tripped { reason };
        }
        loop {
            match robot.next_state(timeout) {
                Ok(Wait::State(s)) => {
                    state = s;
                    break;
                }
                Ok(Wait::Interrupted) => {
                    if let Some(signal) = signals::pending_signal() {
                        break 'run LoopEnd::Signal { signal };
                    }
                }
                Err(e) => {
                    break 'run LoopEnd::Tripped {
                        reason: link_trip(&e, "waiting for a State"),
                    }
                }
                Ok(Wait::Timeout) => {
                    break 'run LoopEnd::Tripped {
                        reason: TripReason::NoState {
                            periods: settings.limits.state_timeout_periods,
                            last_seq: state.seq,
                        },
                    }
                }
            }
        }
    };
    let stopped_unix_s = sys::unix_now_s();
    let last_state = if state.stopped() {
        // The robot ended the session itself: nothing to STOP.
        robot.disarm();
        Some(state)
    } else {
        robot.stop()
    };
    let stop_sent = robot.sent;
    if let Some(rt) = &mut realtime {
        sys::release_realtime(rt);
    }
    Ok(LoopOutcome {
        end,
        first_state: first,
        robot_period,
        timing: Vec::new(),
        lock_step: robot.lock_step(),
        last_state,
        stop_sent,
        stopped_unix_s,
        answered: k,
        unanswered: monitor.unanswered(),
        last_received: state,
        late: LateCounts::default(),
        link: robot.counters().clone(),
        budget_overruns: monitor.overruns(),
        hold_periods,
        realtime,
        link_report: robot.report(),
    })
}

impl LoopOutcome {
    /// Judges every answer (see [`super::deadline`]): fills in each row's
    /// `slack_us` and `late`, and [`Self::late`]. The robot's verdict on the
    /// last answer comes from [`Self::last_received`] when that is a later
    /// State.
    pub fn finish_timing(&mut self, h: f64) {
        let next = self
            .timing
            .last()
            .filter(|r| self.last_received.seq > r.seq)
            .map(|_| (self.last_received.seq, self.last_received.status));
        self.late = deadline::judge(&mut self.timing, next, h);
    }

    /// Answers judged late by [`Self::finish_timing`].
    pub fn late_answers(&self) -> u64 {
        self.late.late
    }
}
