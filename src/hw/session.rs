//! The robot's side of a UDP session (docs/protocol.md, "Session rules")
//! as a state machine with neither clock nor socket: `serve-sim` drives it
//! from the wall clock and a UDP socket, `SimRobot` in lock-step from the
//! caller. Keeping the rules in one place means the in-process robot of the
//! tests and the virtual robot on the network cannot disagree.
//!
//! A period k runs: [`RobotSession::begin_period`] issues State k; each
//! datagram from the controller goes to [`RobotSession::on_controller_datagram`];
//! the period is closed (its torque over `[t_k, t_k + h)` decided) either by
//! the on-time command or by [`RobotSession::close_period`] at the deadline
//! (a miss: the last applied torque is held). The plant is integrated over
//! the period by [`RobotSession::integrate`], which `serve-sim` calls at the
//! deadline and `begin_period` calls before the next State in any case: not
//! when the command arrives, because a robot woken by the command on the
//! controller's own core would otherwise integrate its plant inside the
//! controller's send (the wake-up preempts the sender).

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::Serialize;

use super::plant::VirtualPlant;
use super::protocol::{
    Command, DecodeError, State, Version, STATUS_ENABLED, STATUS_LIMIT_TRIPPED, STATUS_STOPPED,
    STATUS_WATCHDOG_TRIPPED,
};
use crate::robot::JointVector;

/// The robot's settings for one session.
#[derive(Clone, Debug)]
pub struct SessionSettings {
    /// Period h, s.
    pub period: f64,
    /// Consecutive periods without a valid command that trip the watchdog.
    pub watchdog_periods: u32,
    /// Report NaN velocities (a robot with encoders only).
    pub encoder_only: bool,
    /// Standard deviation of the Gaussian noise added to each reported q, rad.
    pub noise_std: f64,
    /// Seed of the measurement-noise generator.
    pub seed: u64,
}

/// The counters the protocol names, kept by the robot.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize)]
pub struct RobotCounters {
    /// Periods whose torque was decided (closed).
    pub periods: u64,
    /// State datagrams that left the robot (including duplicates and the last STOPPED one).
    pub states_sent: u64,
    /// Commands that answered their State before the deadline.
    pub commands_on_time: u64,
    /// Periods closed without an on-time command (not the one a STOP
    /// answered: that one ends the session rather than missing it).
    pub deadline_misses: u64,
    /// Datagrams from any sender other than the controller.
    pub foreign: u64,
    /// Datagrams from the controller with the wrong size, magic or non-finite torques.
    pub malformed: u64,
    /// Valid commands whose seq was not the open period's (late or duplicate).
    pub stale: u64,
    /// Watchdog trips (0 or 1).
    pub watchdog_trips: u64,
    /// Joint-limit trips (0 or 1).
    pub limit_trips: u64,
}

/// What the robot did with one datagram from the controller.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum CommandOutcome {
    /// It answered the open period in time; the period is now closed.
    OnTime,
    /// Valid, but for another seq (or the period was already closed).
    Stale,
    /// Wrong size or magic, or non-finite torques.
    Malformed(DecodeError),
    /// A STOP: the session is over; send [`RobotSession::stop_state`].
    Stop,
}

/// One session of the virtual robot.
pub struct RobotSession<P> {
    plant: P,
    settings: SessionSettings,
    /// Joints of the plant.
    joints: usize,
    /// The wire version of the session (the controller's hello's).
    version: Version,
    seq: u64,
    closed: bool,
    integrated: bool,
    answer: Option<Command>,
    mode_enabled: bool,
    applied: JointVector,
    applying_controller: bool,
    ever_enabled: bool,
    missed_in_row: u32,
    watchdog: bool,
    limit: bool,
    stopped: bool,
    q_hold: JointVector,
    last_tau: JointVector,
    last_on_time: bool,
    counters: RobotCounters,
    rng: ChaCha8Rng,
}

impl<P: VirtualPlant> RobotSession<P> {
    /// A session about to issue State 1, the plant at rest where it is.
    pub fn new(plant: P, settings: SessionSettings) -> Self {
        let q_hold = plant.q();
        let n = q_hold.len();
        let rng = ChaCha8Rng::seed_from_u64(settings.seed);
        RobotSession {
            plant,
            settings,
            joints: n,
            version: Version::for_joints(n),
            seq: 0,
            closed: true,
            integrated: true,
            answer: None,
            mode_enabled: false,
            applied: JointVector::zeros(n),
            applying_controller: false,
            ever_enabled: false,
            missed_in_row: 0,
            watchdog: false,
            limit: false,
            stopped: false,
            q_hold,
            last_tau: JointVector::zeros(n),
            last_on_time: false,
            counters: RobotCounters::default(),
            rng,
        }
    }

    /// Number of joints n of the plant.
    pub fn joints(&self) -> usize {
        self.joints
    }

    /// The wire version the session speaks (version 1 for six joints until
    /// a version 2 controller registers, [`Self::register`]).
    pub fn version(&self) -> Version {
        self.version
    }

    /// Checks a would-be controller's first datagram: a well-formed command
    /// frame of either version that carries this plant's n joints. On
    /// success the session speaks that datagram's version from now on.
    pub fn register(&mut self, bytes: &[u8]) -> Result<(), DecodeError> {
        let frame = Command::decode_frame(bytes)?;
        if frame.tau.len() != self.joints {
            return Err(DecodeError::JointMismatch {
                expected: self.joints,
                got: frame.tau.len(),
            });
        }
        if let Some(v) = Version::of_command(bytes) {
            self.version = v;
        }
        Ok(())
    }

    /// The plant (for logs and tests).
    pub fn plant(&self) -> &P {
        &self.plant
    }

    /// The counters so far.
    pub fn counters(&self) -> &RobotCounters {
        &self.counters
    }

    /// Counts a State datagram that left the robot (the caller sends; faults
    /// may drop or duplicate).
    pub fn count_state_sent(&mut self) {
        self.counters.states_sent += 1;
    }

    /// The seq of the last State issued (0 before the first).
    pub fn seq(&self) -> u64 {
        self.seq
    }

    /// Whether the session has ended.
    pub fn is_stopped(&self) -> bool {
        self.stopped
    }

    /// Whether the open period has been closed (its torque decided).
    pub fn period_closed(&self) -> bool {
        self.closed
    }

    /// Whether the last closed period has yet to be integrated
    /// ([`Self::integrate`]).
    pub fn integration_pending(&self) -> bool {
        !self.integrated
    }

    /// The torque applied over the last closed period, and whether it was
    /// decided by an on-time command.
    pub fn last_period(&self) -> (JointVector, bool) {
        (self.last_tau, self.last_on_time)
    }

    /// The period h, s.
    pub fn period(&self) -> f64 {
        self.settings.period
    }

    /// The `STATUS_*` bits as of now.
    pub fn status(&self) -> u32 {
        let mut s = 0;
        if self.applying_controller {
            s |= STATUS_ENABLED;
        }
        if self.watchdog {
            s |= STATUS_WATCHDOG_TRIPPED;
        }
        if self.limit {
            s |= STATUS_LIMIT_TRIPPED;
        }
        if self.stopped {
            s |= STATUS_STOPPED;
        }
        s
    }

    fn measure(&mut self, seq: u64, zero_velocity: bool) -> State {
        let mut q = self.plant.q();
        if self.settings.noise_std > 0.0 {
            for v in q.iter_mut() {
                let n: f64 = StandardNormal.sample(&mut self.rng);
                *v += self.settings.noise_std * n;
            }
        }
        let n = self.joints;
        let qd = if self.settings.encoder_only {
            JointVector::repeat(n, f64::NAN)
        } else if zero_velocity {
            JointVector::zeros(n)
        } else {
            self.plant.qd()
        };
        State {
            status: self.status(),
            seq,
            t: (seq - 1) as f64 * self.settings.period,
            q,
            qd,
        }
    }

    /// Opens the next period and returns its State (seq 1 first). An open
    /// period that was never closed is closed first, as a miss, and the
    /// last period is integrated.
    pub fn begin_period(&mut self) -> State {
        if !self.closed {
            self.close_period();
        }
        self.integrate();
        self.seq += 1;
        self.closed = false;
        self.answer = None;
        self.measure(self.seq, false)
    }

    /// Handles one datagram from the registered controller.
    pub fn on_controller_datagram(&mut self, bytes: &[u8]) -> CommandOutcome {
        if self.stopped {
            self.counters.stale += 1;
            return CommandOutcome::Stale;
        }
        let frame = match Command::decode_frame(bytes) {
            Ok(f) if f.tau.len() == self.joints => f,
            Ok(f) => {
                self.counters.malformed += 1;
                return CommandOutcome::Malformed(DecodeError::JointMismatch {
                    expected: self.joints,
                    got: f.tau.len(),
                });
            }
            Err(e) => {
                self.counters.malformed += 1;
                return CommandOutcome::Malformed(e);
            }
        };
        if frame.stop_requested() {
            // The STOP ends the open period as well as the session: it is
            // the controller's answer to that State, so the period is not a
            // miss (else every clean run would report one), and closing it
            // here keeps a deadline that passes before stop_state from
            // counting it as one.
            self.closed = true;
            return CommandOutcome::Stop;
        }
        let cmd = match Command::decode(bytes) {
            Ok(c) => c,
            Err(e) => {
                self.counters.malformed += 1;
                return CommandOutcome::Malformed(e);
            }
        };
        if self.closed || cmd.seq != self.seq {
            self.counters.stale += 1;
            return CommandOutcome::Stale;
        }
        self.counters.commands_on_time += 1;
        self.answer = Some(cmd);
        self.close_period();
        CommandOutcome::OnTime
    }

    /// Counts a datagram from a sender other than the controller.
    pub fn on_foreign_datagram(&mut self) {
        self.counters.foreign += 1;
    }

    /// Closes the open period: decides the torque over `[t_k, t_k + h)`
    /// (a miss if no on-time command came); [`Self::integrate`] then
    /// integrates the plant over it. Does nothing if the period is already
    /// closed.
    pub fn close_period(&mut self) {
        if self.closed || self.stopped {
            return;
        }
        self.closed = true;
        self.integrated = false;
        self.counters.periods += 1;
        self.last_on_time = self.answer.is_some();
        match self.answer.take() {
            Some(cmd) => {
                self.missed_in_row = 0;
                self.mode_enabled = cmd.enable();
                if self.mode_enabled {
                    self.applied = cmd.tau;
                    self.ever_enabled = true;
                }
            }
            None => {
                self.counters.deadline_misses += 1;
                if self.ever_enabled && !self.watchdog {
                    self.missed_in_row += 1;
                    if self.missed_in_row >= self.settings.watchdog_periods {
                        self.watchdog = true;
                        self.counters.watchdog_trips += 1;
                    }
                }
            }
        }
        let controller = self.mode_enabled && self.ever_enabled && !self.watchdog && !self.limit;
        if self.applying_controller && !controller {
            self.q_hold = self.plant.q();
        }
        self.applying_controller = controller;
        let tau = if controller {
            self.applied
        } else {
            self.plant.hold_torque(&self.q_hold)
        };
        self.last_tau = tau;
    }

    /// Integrates the plant over the last closed period under its decided
    /// torque, and checks the joint limits. Returns whether there was a
    /// period to integrate (once per period; then nothing until the next
    /// one closes).
    pub fn integrate(&mut self) -> bool {
        if self.integrated || self.stopped {
            return false;
        }
        self.integrated = true;
        self.plant.step(&self.last_tau, self.settings.period);
        self.check_limits();
        true
    }

    fn check_limits(&mut self) {
        let q = self.plant.q();
        let limits = self.plant.joint_limits();
        let mut clamped = q;
        let mut out = false;
        for j in 0..q.len() {
            let (lo, hi) = limits[j];
            if q[j] < lo || q[j] > hi {
                out = true;
                clamped[j] = q[j].clamp(lo, hi);
            }
        }
        if out {
            self.plant.halt_at(&clamped);
            self.q_hold = clamped;
            self.applying_controller = false;
            if !self.limit {
                self.limit = true;
                self.counters.limit_trips += 1;
            }
        }
    }

    /// Ends the session and returns its last State: `STOPPED` set, the next
    /// seq, q as it is, qd zero (NaN if encoder-only). Idempotent in effect:
    /// a second call returns another last State with the same q.
    pub fn stop_state(&mut self) -> State {
        self.integrate();
        self.closed = true;
        self.stopped = true;
        self.applying_controller = false;
        self.plant.halt_at(&self.plant.q());
        self.seq += 1;
        self.measure(self.seq, true)
    }
}
