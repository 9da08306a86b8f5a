//! The controller's own safety monitor for `run-hw`: the limits it enforces
//! on every period (joint-limit margin, velocity, torque, tracking error, no
//! State for N periods, the robot's status, the deadline budget), and the
//! one-line reason a session was stopped. Any trip makes the loop send STOP.
//!
//! The checks are plain comparisons on fixed-size arrays: no allocation, no
//! I/O, so they run inside the real-time loop.

use crate::robot::JointVector;
use std::fmt;

use serde::Serialize;

/// What to do when a controller step overruns its deadline budget.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum BudgetPolicy {
    /// Count overruns and go on.
    Count,
    /// Stop after this many overruns in a row.
    StopAfter(u32),
}

/// The limits, resolved per joint (see the `[safety]` table of the
/// configuration for their defaults and where they come from).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SafetyLimits {
    /// Joint limits `(min, max)` of the arm, rad.
    pub joint_limits: Vec<(f64, f64)>,
    /// Stop when a joint comes within this distance of a limit, rad.
    pub joint_limit_margin: f64,
    /// |q̇_j| above this stops, rad/s (measured q̇, or the estimate for an
    /// encoder-only robot).
    pub velocity_limit: JointVector,
    /// |τ_j| commanded above this stops (the command is not sent), N·m.
    pub torque_limit: JointVector,
    /// |q_ref − q| above this stops, rad.
    pub tracking_error_limit: JointVector,
    /// Stop when no State came for this many periods.
    pub state_timeout_periods: u32,
    /// Stop when ENABLE has been sent for this many periods and the robot
    /// still does not report ENABLED (it is not applying the torques).
    pub not_enabled_periods: u32,
    /// A controller step (State received → Command sent) longer than this
    /// fraction of h is an overrun.
    pub deadline_budget: f64,
    /// What an overrun does.
    pub budget_policy: BudgetPolicy,
    /// Stop when more than this many of the last [`LOST_PERIODS_WINDOW`]
    /// periods of the enabled loop went unanswered (their States lost, or
    /// skipped for a newer one).
    pub lost_periods_limit: u32,
}

/// The window over which unanswered periods are bounded
/// ([`SafetyLimits::lost_periods_limit`]): the last 100 periods.
pub const LOST_PERIODS_WINDOW: u32 = 100;

/// Why a session was stopped. `Display` is the one-line reason.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum TripReason {
    /// The robot set STOPPED (it ended the session).
    RobotStopped {
        /// The State's seq.
        seq: u64,
    },
    /// The robot's watchdog tripped.
    RobotWatchdog {
        /// The State's seq.
        seq: u64,
    },
    /// The robot's joint-limit trip.
    RobotLimit {
        /// The State's seq.
        seq: u64,
    },
    /// ENABLE sent but the robot does not apply the torques.
    RobotNotEnabled {
        /// Periods with ENABLE sent and ENABLED not reported.
        periods: u32,
    },
    /// No State within the timeout.
    NoState {
        /// Periods waited.
        periods: u32,
        /// The last seq received.
        last_seq: u64,
    },
    /// A joint came within the margin of a limit.
    JointLimit {
        /// Joint, 1-based.
        joint: usize,
        /// Its angle, rad.
        q: f64,
        /// The limit it approached, rad.
        limit: f64,
        /// The margin, rad.
        margin: f64,
    },
    /// A joint moved too fast.
    Velocity {
        /// Joint, 1-based.
        joint: usize,
        /// Its velocity, rad/s.
        qd: f64,
        /// The limit, rad/s.
        limit: f64,
    },
    /// The controller asked for too much torque.
    Torque {
        /// Joint, 1-based.
        joint: usize,
        /// The torque, N·m.
        tau: f64,
        /// The limit, N·m.
        limit: f64,
    },
    /// The tracking error grew too large.
    TrackingError {
        /// Joint, 1-based.
        joint: usize,
        /// q_ref − q, rad.
        error: f64,
        /// The limit, rad.
        limit: f64,
    },
    /// Too many controller steps in a row over the deadline budget.
    DeadlineBudget {
        /// Overruns in a row.
        in_a_row: u32,
        /// The last step's time, µs.
        step_us: f64,
        /// The budget, µs.
        budget_us: f64,
    },
    /// The controller produced a non-finite torque.
    NonFiniteTorque {
        /// Joint, 1-based.
        joint: usize,
    },
    /// States kept coming with a seq too far past the last answered one
    /// (see `hw::link::MAX_SEQ_JUMP`).
    SeqJumps {
        /// The last seq answered.
        last_seq: u64,
        /// The last seq that jumped.
        seq: u64,
        /// How many in a row.
        in_a_row: u32,
    },
    /// States kept coming with a robot time t that disagrees with their
    /// seq (see `hw::link::time_plausible`).
    BadTimes {
        /// The last such State's seq.
        seq: u64,
        /// Its t, s.
        t: f64,
        /// How many in a row.
        in_a_row: u32,
    },
    /// Too many periods went unanswered (States lost or skipped).
    LostPeriods {
        /// Unanswered periods among the last `window`.
        lost: u32,
        /// The window, periods.
        window: u32,
        /// The limit.
        limit: u32,
    },
    /// Sending to or receiving from the robot failed.
    LinkFailed {
        /// What the loop was doing: `"sending a Command"` or `"waiting for a State"`.
        during: &'static str,
        /// The OS error number (0 when the failure had none).
        errno: i32,
    },
    /// The session's records could not be kept (`run-hw`'s log writer
    /// fell behind or failed).
    LogWriter {
        /// What happened.
        what: &'static str,
    },
    /// The robot reported an error, a reflex or its user stop (a Franka),
    /// by its own name.
    RobotError {
        /// The robot's name for it.
        what: &'static str,
        /// Its robot mode then.
        mode: &'static str,
        /// The State's seq.
        seq: u64,
    },
    /// Cycles in a row without a command: a Franka's communication
    /// constraint.
    LostCycles {
        /// How many in a row.
        in_a_row: u64,
    },
    /// The controller refused the sample.
    Controller {
        /// What it said.
        what: &'static str,
    },
}

impl fmt::Display for TripReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            TripReason::RobotStopped { seq } => write!(f, "the robot ended the session (STOPPED in State {seq})"),
            TripReason::RobotWatchdog { seq } => write!(f, "the robot's watchdog tripped (State {seq})"),
            TripReason::RobotLimit { seq } => write!(f, "the robot's joint-limit trip (State {seq})"),
            TripReason::RobotNotEnabled { periods } => write!(
                f,
                "the robot is not applying the torques: ENABLE sent for {periods} periods, ENABLED never reported"
            ),
            TripReason::NoState { periods, last_seq } => write!(
                f,
                "no State from the robot for {periods} periods (last seq {last_seq})"
            ),
            TripReason::JointLimit { joint, q, limit, margin } => write!(
                f,
                "joint {joint} at {q:.4} rad came within {margin:.4} rad of its limit {limit:.4} rad"
            ),
            TripReason::Velocity { joint, qd, limit } => {
                write!(f, "joint {joint} velocity {qd:.3} rad/s exceeds the limit {limit:.3} rad/s")
            }
            TripReason::Torque { joint, tau, limit } => write!(
                f,
                "joint {joint} torque command {tau:.2} N·m exceeds the limit {limit:.2} N·m (not sent)"
            ),
            TripReason::TrackingError { joint, error, limit } => write!(
                f,
                "joint {joint} tracking error {error:.4} rad exceeds the limit {limit:.4} rad"
            ),
            TripReason::DeadlineBudget { in_a_row, step_us, budget_us } => write!(
                f,
                "{in_a_row} controller steps in a row over the deadline budget (last {step_us:.0} µs, budget {budget_us:.0} µs)"
            ),
            TripReason::SeqJumps { last_seq, seq, in_a_row } => write!(
                f,
                "{in_a_row} States in a row with a seq too far past the last answered one ({last_seq}; the last had {seq}): not this session's count"
            ),
            TripReason::BadTimes { seq, t, in_a_row } => write!(
                f,
                "{in_a_row} States in a row with a time t that disagrees with their seq (the last: seq {seq}, t = {t} s): the robot's clock is not believed"
            ),
            TripReason::LostPeriods { lost, window, limit } => write!(
                f,
                "{lost} of the last {window} periods went unanswered (their States lost or skipped), more than safety.lost_periods_limit = {limit}"
            ),
            TripReason::LinkFailed { during, errno: 0 } => write!(f, "the robot link failed while {during}"),
            TripReason::LinkFailed { during, errno } => write!(
                f,
                "the robot link failed while {during}: {}",
                std::io::Error::from_raw_os_error(errno)
            ),
            TripReason::LogWriter { what } => write!(
                f,
                "the session's records could not be kept: {what}; stopped rather than run on unrecorded"
            ),
            TripReason::Controller { what } => write!(f, "the controller failed: {what}"),
            TripReason::RobotError { what, mode, seq } => write!(f, "the robot reported {what} (robot mode {mode}, State {seq})"),
            TripReason::LostCycles { in_a_row } => write!(f, "{in_a_row} cycles in a row without a command (the robot's communication constraint allows fewer than 20)"),
            TripReason::NonFiniteTorque { joint } => write!(f, "the controller produced a non-finite torque for joint {joint}"),
        }
    }
}

/// The monitor's running state: counts that span periods.
#[derive(Clone, Debug)]
pub struct SafetyMonitor {
    limits: SafetyLimits,
    enable_sent_unconfirmed: u32,
    overruns_in_a_row: u32,
    overruns: u64,
    /// The last [`LOST_PERIODS_WINDOW`] periods, newest in bit 0: 1 for
    /// an unanswered one.
    unanswered_window: u128,
    unanswered: u64,
}

impl SafetyMonitor {
    /// A monitor enforcing `limits`.
    pub fn new(limits: SafetyLimits) -> Self {
        SafetyMonitor {
            limits,
            enable_sent_unconfirmed: 0,
            overruns_in_a_row: 0,
            overruns: 0,
            unanswered_window: 0,
            unanswered: 0,
        }
    }

    /// The limits.
    pub fn limits(&self) -> &SafetyLimits {
        &self.limits
    }

    /// Overruns of the deadline budget so far.
    pub fn overruns(&self) -> u64 {
        self.overruns
    }

    /// Periods of the enabled loop that went unanswered so far (see
    /// [`Self::check_unanswered`]).
    pub fn unanswered(&self) -> u64 {
        self.unanswered
    }

    /// Accounts a State about to be answered that came `skipped` periods
    /// after the last answered one (0: the next seq; each period skipped is
    /// one the robot had no answer for: its State lost, or passed over for
    /// a newer one). Trips when more than the limit of the last
    /// [`LOST_PERIODS_WINDOW`] periods went unanswered, however they were
    /// spread: a robot whose seq advances by two each period loses every
    /// other one, though no single jump looks large.
    pub fn check_unanswered(&mut self, skipped: u64) -> Result<(), TripReason> {
        self.unanswered += skipped;
        let w = LOST_PERIODS_WINDOW;
        let g = skipped.min(u64::from(w)) as u32;
        // g ones (the skipped periods), then a zero (this one, answered).
        let ones = (1u128 << g) - 1;
        let mask = (1u128 << w) - 1;
        self.unanswered_window = ((self.unanswered_window << (g + 1)) | (ones << 1)) & mask;
        let lost = self.unanswered_window.count_ones();
        if lost > self.limits.lost_periods_limit {
            return Err(TripReason::LostPeriods {
                lost,
                window: w,
                limit: self.limits.lost_periods_limit,
            });
        }
        Ok(())
    }

    /// Checks a State's status bits, given whether ENABLE was sent in answer
    /// to the previous State.
    pub fn check_status(
        &mut self,
        seq: u64,
        status: u32,
        enable_was_sent: bool,
    ) -> Result<(), TripReason> {
        use super::protocol::*;
        if status & STATUS_STOPPED != 0 {
            return Err(TripReason::RobotStopped { seq });
        }
        if status & STATUS_WATCHDOG_TRIPPED != 0 {
            return Err(TripReason::RobotWatchdog { seq });
        }
        if status & STATUS_LIMIT_TRIPPED != 0 {
            return Err(TripReason::RobotLimit { seq });
        }
        if enable_was_sent && status & STATUS_ENABLED == 0 {
            self.enable_sent_unconfirmed += 1;
            if self.enable_sent_unconfirmed >= self.limits.not_enabled_periods {
                return Err(TripReason::RobotNotEnabled {
                    periods: self.enable_sent_unconfirmed,
                });
            }
        } else if status & STATUS_ENABLED != 0 {
            self.enable_sent_unconfirmed = 0;
        }
        Ok(())
    }

    /// Checks the joint angles against the limits less the margin.
    pub fn check_position(&self, q: &[f64]) -> Result<(), TripReason> {
        let m = self.limits.joint_limit_margin;
        for (j, &(lo, hi)) in self.limits.joint_limits.iter().enumerate() {
            if q[j] < lo + m {
                return Err(TripReason::JointLimit {
                    joint: j + 1,
                    q: q[j],
                    limit: lo,
                    margin: m,
                });
            }
            if q[j] > hi - m {
                return Err(TripReason::JointLimit {
                    joint: j + 1,
                    q: q[j],
                    limit: hi,
                    margin: m,
                });
            }
        }
        Ok(())
    }

    /// Checks joint velocities against their limits. A NaN never passes: a
    /// velocity not known is not a velocity within the limit.
    pub fn check_velocity(&self, qd: &[f64]) -> Result<(), TripReason> {
        for (j, (&v, &limit)) in qd.iter().zip(self.limits.velocity_limit.iter()).enumerate() {
            if v.is_nan() || v.abs() > limit {
                return Err(TripReason::Velocity {
                    joint: j + 1,
                    qd: v,
                    limit,
                });
            }
        }
        Ok(())
    }

    /// Checks each joint's velocity: the robot's measured q̇ where it
    /// reports one (not NaN), the controller's `estimate` elsewhere, joint
    /// by joint, so one joint reported NaN still has its check. A NaN that
    /// remains trips ([`Self::check_velocity`]).
    pub fn check_velocity_or_estimate(
        &self,
        measured: Option<&[f64]>,
        estimate: &[f64],
    ) -> Result<(), TripReason> {
        for (j, &limit) in self.limits.velocity_limit.iter().enumerate() {
            let v = match measured {
                Some(qd) if !qd[j].is_nan() => qd[j],
                _ => estimate[j],
            };
            if v.is_nan() || v.abs() > limit {
                return Err(TripReason::Velocity {
                    joint: j + 1,
                    qd: v,
                    limit,
                });
            }
        }
        Ok(())
    }

    /// Checks the tracking error q_ref − q.
    pub fn check_tracking(&self, q_ref: &[f64], q: &[f64]) -> Result<(), TripReason> {
        for j in 0..q.len() {
            let e = q_ref[j] - q[j];
            let limit = self.limits.tracking_error_limit[j];
            // A NaN error trips too.
            if e.abs() > limit || e.is_nan() {
                return Err(TripReason::TrackingError {
                    joint: j + 1,
                    error: e,
                    limit,
                });
            }
        }
        Ok(())
    }

    /// Checks a torque command before it is sent.
    pub fn check_torque(&self, tau: &[f64]) -> Result<(), TripReason> {
        for (j, (&t, &limit)) in tau.iter().zip(self.limits.torque_limit.iter()).enumerate() {
            if !t.is_finite() {
                return Err(TripReason::NonFiniteTorque { joint: j + 1 });
            }
            if t.abs() > limit {
                return Err(TripReason::Torque {
                    joint: j + 1,
                    tau: t,
                    limit,
                });
            }
        }
        Ok(())
    }

    /// Accounts one controller step of `step_us` against the budget
    /// (`deadline_budget · h`).
    pub fn check_budget(&mut self, step_us: f64, h: f64) -> Result<(), TripReason> {
        let budget_us = self.limits.deadline_budget * h * 1e6;
        if step_us > budget_us {
            self.overruns += 1;
            self.overruns_in_a_row += 1;
            if let BudgetPolicy::StopAfter(k) = self.limits.budget_policy {
                if self.overruns_in_a_row >= k {
                    return Err(TripReason::DeadlineBudget {
                        in_a_row: self.overruns_in_a_row,
                        step_us,
                        budget_us,
                    });
                }
            }
        } else {
            self.overruns_in_a_row = 0;
        }
        Ok(())
    }
}
