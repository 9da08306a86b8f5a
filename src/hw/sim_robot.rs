//! An in-process virtual robot stepped in lock-step with the controller: the
//! same session rules as `serve-sim` (it runs the same [`RobotSession`]), no
//! network and no clock. Each `send` closes the period (decides its
//! torque), each `next_state` integrates the plant over it and opens the
//! next one. For tests and dry runs of the loop without a socket.

use std::time::Duration;

use super::link::{LinkCounters, LinkError, Robot, Wait};
use super::plant::VirtualPlant;
use super::protocol::{Command, State};
use super::session::{CommandOutcome, RobotCounters, RobotSession, SessionSettings};

/// A virtual robot called directly, in lock-step.
pub struct SimRobot<P> {
    session: RobotSession<P>,
    last_state: Option<State>,
    stop_state: Option<State>,
    counters: LinkCounters,
}

impl<P: VirtualPlant> SimRobot<P> {
    /// A robot over `plant` with the given session settings.
    pub fn new(plant: P, settings: SessionSettings) -> Self {
        SimRobot {
            session: RobotSession::new(plant, settings),
            last_state: None,
            stop_state: None,
            counters: LinkCounters::default(),
        }
    }

    /// The robot side's counters.
    pub fn robot_counters(&self) -> &RobotCounters {
        self.session.counters()
    }

    /// The session (plant state, status) for inspection.
    pub fn session(&self) -> &RobotSession<P> {
        &self.session
    }

    fn issue(&mut self) -> State {
        let s = self.session.begin_period();
        self.session.count_state_sent();
        self.counters.states_accepted += 1;
        self.last_state = Some(s);
        s
    }
}

impl<P: VirtualPlant> Robot for SimRobot<P> {
    fn lock_step(&self) -> bool {
        true
    }

    fn connect(&mut self, _timeout: Duration) -> Result<State, LinkError> {
        if self.last_state.is_some() {
            return Err(LinkError::SessionEnded);
        }
        self.counters.hellos_sent += 1;
        Ok(self.issue())
    }

    fn next_state(&mut self, _timeout: Duration) -> Result<Wait, LinkError> {
        if let Some(s) = self.stop_state.take() {
            self.counters.states_accepted += 1;
            return Ok(Wait::State(s));
        }
        if self.session.is_stopped() {
            return Ok(Wait::Timeout);
        }
        Ok(Wait::State(self.issue()))
    }

    fn send(&mut self, cmd: &Command) -> Result<(), LinkError> {
        if cmd.stop_requested() {
            self.counters.stops_sent += 1;
        } else {
            self.counters.commands_sent += 1;
        }
        if self.session.is_stopped() {
            return Ok(());
        }
        let version = self.session.version();
        if self.session.on_controller_datagram(&cmd.encode(version)) == CommandOutcome::Stop {
            let s = self.session.stop_state();
            self.session.count_state_sent();
            self.stop_state = Some(s);
        }
        Ok(())
    }

    fn stop(&mut self, _timeout: Duration) -> Result<Option<State>, LinkError> {
        let seq = self.last_state.map_or(0, |s| s.seq);
        self.send(&Command::stop(seq, self.session.joints()))?;
        let s = self.stop_state.take();
        if s.is_some() {
            self.counters.states_accepted += 1;
        }
        Ok(s)
    }

    fn counters(&self) -> &LinkCounters {
        &self.counters
    }
}
