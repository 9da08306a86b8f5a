//! The controller's view of a robot: the [`Robot`] trait the real-time loop
//! is written against, the errors of a link, and the counters a controller
//! keeps of what it received and ignored (docs/protocol.md, "What a
//! controller must do").

use std::time::Duration;

use serde::Serialize;

use super::protocol::{Command, State};
use super::sys;
use crate::robot::JointVector;

/// The counters a controller keeps of its link.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize)]
pub struct LinkCounters {
    /// States accepted (handed to the loop).
    pub states_accepted: u64,
    /// Commands sent answering a State (hellos and STOPs not included).
    pub commands_sent: u64,
    /// Hellos sent before the first State.
    pub hellos_sent: u64,
    /// STOP commands sent.
    pub stops_sent: u64,
    /// Datagrams from the robot's address of the wrong size.
    pub wrong_size: u64,
    /// Datagrams from the robot's address with the wrong magic.
    pub bad_magic: u64,
    /// States from the robot's address with a non-finite t or q (or infinite qd).
    pub non_finite: u64,
    /// Well-formed States for another number of joints than the
    /// controller's arm, or in another protocol version than the session's.
    pub wrong_joints: u64,
    /// Datagrams from any other address, valid or not.
    pub foreign: u64,
    /// Well-formed States whose seq was not above the last one answered (late or repeated).
    pub stale: u64,
    /// Well-formed new States skipped because a newer one was already waiting.
    pub superseded: u64,
    /// Seqs never received before a newer State was answered (lost States).
    pub missing: u64,
    /// Well-formed States whose seq jumped more than [`MAX_SEQ_JUMP`] past
    /// the last one answered: malformed, not taken as States lost between.
    pub seq_jumps: u64,
    /// Well-formed States whose robot time t disagrees with their seq by
    /// more than half a period (t should be `(seq − 1)·h`, see
    /// [`time_plausible`]): malformed, ignored, so that one wrong clock
    /// reading cannot move the deadline estimate. Checked once the robot's
    /// period is known ([`Robot::set_period`]).
    pub bad_time: u64,
}

impl LinkCounters {
    /// Datagrams received and ignored, of every kind.
    pub fn ignored(&self) -> u64 {
        self.wrong_size
            + self.bad_magic
            + self.non_finite
            + self.wrong_joints
            + self.foreign
            + self.stale
            + self.superseded
            + self.seq_jumps
            + self.bad_time
    }
}

/// How far past the last answered State a new State's seq may be and still
/// count as the next one, the seqs between as lost: 10 periods, twice the
/// protocol's default watchdog (a robot that really lost more of its States
/// in a row than that has tripped its watchdog and says so in its STATUS).
/// Beyond, the seq is not believed: k (and with it the reference) moves
/// with the seq, and one bogus seq of 10¹² would end the run at once as
/// "completed".
pub const MAX_SEQ_JUMP: u64 = 10;

/// How many States in a row with a seq past [`MAX_SEQ_JUMP`] end the
/// session ([`LinkError::SeqJumps`]): as many as the protocol's default
/// watchdog allows missed answers, since none of them is answered.
pub const SEQ_JUMPS_TO_STOP: u32 = 5;

/// How many States in a row whose t disagrees with their seq
/// ([`time_plausible`]) end the session ([`LinkError::BadTimes`]): as many
/// as for seq jumps, for the same reason.
pub const BAD_TIMES_TO_STOP: u32 = SEQ_JUMPS_TO_STOP;

/// Whether a State's robot time `t` fits its `seq` on a robot of period `h`:
/// the protocol has `t = (seq − 1)·h`, and a reading more than half a
/// period off names another period than its seq does (a clock fault, a
/// corrupted datagram, t = 10⁹ s). Within half a period a jittery servo
/// clock still passes.
pub fn time_plausible(seq: u64, t: f64, h: f64) -> bool {
    (t - seq.saturating_sub(1) as f64 * h).abs() <= 0.5 * h
}

/// The robots `run-hw --robot URL` drives, by the URL's scheme.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RobotScheme {
    /// `udp://HOST:PORT`: the protocol of docs/protocol.md.
    Udp,
    /// `franka://HOST[:PORT]`: a Franka over the FCI.
    Franka,
    /// `sim://`: the in-process robot in lock-step.
    Sim,
}

/// Which robot `url` names, by its scheme alone (the link's own parser
/// checks the rest). One place for the choice, so that a URL of no kind
/// is told the kinds there are, not the first parser's ("the scheme must
/// be udp://" for a mistyped franka://).
pub fn robot_scheme(url: &str) -> Result<RobotScheme, LinkError> {
    let bad = |reason: String| LinkError::BadRobotUrl {
        url: url.to_string(),
        reason,
    };
    if url == "sim://" || url == "sim" {
        return Ok(RobotScheme::Sim);
    }
    if url.starts_with("sim://") {
        return Err(bad(
            "sim:// takes nothing after it (the in-process robot has no address)".into(),
        ));
    }
    if url.starts_with("udp://") {
        return Ok(RobotScheme::Udp);
    }
    if url.starts_with("franka://") {
        return Ok(RobotScheme::Franka);
    }
    let known = ["udp", "franka", "sim"];
    let scheme = url.split_once(':').map(|(s, _)| s);
    let reason = match scheme {
        Some(s) if known.contains(&s.to_ascii_lowercase().as_str()) => {
            let lower = s.to_ascii_lowercase();
            if url[s.len()..].starts_with("://") {
                format!("the scheme is written in lower case, {lower}://")
            } else {
                format!("`{s}:` needs `//` after it: {lower}://")
            }
        }
        Some(s) if !s.is_empty() && url[s.len()..].starts_with("://") => {
            format!("`{s}://` is not a robot's scheme")
        }
        _ => "no scheme".into(),
    };
    Err(bad(reason))
}

/// Whether a State with `seq` may follow the last answered one, `last`
/// (0 before the first State: the first may have any seq). A seq not above
/// `last` is stale, which the caller tells apart first.
pub fn seq_within_jump(last: u64, seq: u64) -> bool {
    last == 0 || seq.saturating_sub(last) <= MAX_SEQ_JUMP
}

/// The outcome of waiting for the next State.
#[derive(Clone, Copy, Debug, PartialEq)]
// Returned once per period; boxing the State would allocate in the loop.
#[allow(clippy::large_enum_variant)]
pub enum Wait {
    /// A State to answer: the newest acceptable one.
    State(State),
    /// None came within the timeout.
    Timeout,
    /// The wait was interrupted by a signal (look at the signal flag).
    Interrupted,
}

/// A robot's own reason for ending a session (a Franka's error, reflex or
/// user stop), named as the robot names it; `Copy` and allocation-free, so
/// that the real-time loop can carry it into its trip reason.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct RobotFault {
    /// The robot's name for it (libfranka's error name, or a phrase).
    pub what: &'static str,
    /// The robot mode it reported then.
    pub mode: &'static str,
    /// The seq of the State that said so.
    pub seq: u64,
}

/// Errors of a robot link a user can hit.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    /// The robot address is not `udp://HOST:PORT`.
    #[error("robot address `{url}`: {reason} (expected udp://HOST:PORT)")]
    BadAddress {
        /// What was given.
        url: String,
        /// What is wrong with it.
        reason: String,
    },
    /// The robot address names none of the robots `run-hw` drives.
    #[error("robot address `{url}`: {reason} (expected udp://HOST:PORT, franka://HOST[:PORT] or sim://)")]
    BadRobotUrl {
        /// What was given.
        url: String,
        /// What is wrong with it.
        reason: String,
    },
    /// The robot address is not `franka://HOST[:PORT]`.
    #[error("robot address `{url}`: {reason} (expected franka://HOST or franka://HOST:PORT)")]
    BadFrankaAddress {
        /// What was given.
        url: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A Franka outside the loopback range without `--stop-button-held`.
    #[error("refusing to drive the Franka at {robot}: it is not on this machine, and nobody said a person holds its stop button (pass --stop-button-held once someone does, within reach, for the whole run)")]
    RemoteRobot {
        /// The robot's address.
        robot: String,
    },
    /// The robot could not be reached.
    #[error("cannot connect to the robot at {robot}: {reason}")]
    Connect {
        /// The robot's address as given.
        robot: String,
        /// Why.
        reason: String,
    },
    /// The robot speaks another protocol version.
    #[error("the robot at {robot} speaks FCI protocol version {theirs}, this client version {ours} (libfranka >= 0.18): the robot's system image and the client must match")]
    Version {
        /// The robot's address.
        robot: String,
        /// This client's version.
        ours: u16,
        /// The robot's.
        theirs: u16,
    },
    /// The robot refused a command, or its command channel failed.
    #[error("the robot at {robot}: {what}")]
    Franka {
        /// The robot's address.
        robot: String,
        /// What happened.
        what: String,
    },
    /// The robot reported an error, a reflex or its user stop.
    #[error("the robot reported {} (robot mode {}, State {})", .0.what, .0.mode, .0.seq)]
    RobotError(RobotFault),
    /// Too many cycles in a row went unanswered (a Franka's communication
    /// constraint).
    #[error("{in_a_row} cycles in a row without a command (the robot's communication constraint allows fewer than 20)")]
    LostCycles {
        /// How many in a row.
        in_a_row: u64,
    },
    /// The robot never sent a State.
    #[error("no State from the robot at {robot} within {waited:?} ({hellos} hellos sent, protocol {version}, {joints} joints{hint})")]
    NoAnswer {
        /// The robot's address.
        robot: String,
        /// How long the handshake waited.
        waited: Duration,
        /// Hellos sent meanwhile.
        hellos: u64,
        /// The protocol version of the hellos.
        version: super::protocol::Version,
        /// The controller's joint count.
        joints: usize,
        /// Why the robot may not have answered, if the counters tell.
        hint: String,
    },
    /// The chosen protocol version cannot carry the arm's joints.
    #[error("--protocol {version} carries six joints; the arm has {joints}: use v2")]
    Protocol {
        /// The version asked for.
        version: super::protocol::Version,
        /// The arm's n.
        joints: usize,
    },
    /// States kept coming with a seq too far past the last one.
    #[error("{in_a_row} States in a row with a seq more than {MAX_SEQ_JUMP} past the last answered one ({last_seq}; the last had {seq}): not believed, none answered")]
    SeqJumps {
        /// The last seq answered.
        last_seq: u64,
        /// The last seq that jumped.
        seq: u64,
        /// How many in a row.
        in_a_row: u32,
    },
    /// States kept coming with a time t that disagrees with their seq.
    #[error("{in_a_row} States in a row with a time t that disagrees with their seq (the last: seq {seq}, t = {t} s, expected {expected} s): the robot's clock is not believed, none answered")]
    BadTimes {
        /// The last such State's seq.
        seq: u64,
        /// Its t, s.
        t: f64,
        /// `(seq − 1)·h`, s.
        expected: f64,
        /// How many in a row.
        in_a_row: u32,
    },
    /// A stop signal came before the robot answered.
    #[error("interrupted by {} before the robot answered", crate::signals::signal_name(*.0))]
    Interrupted(i32),
    /// The session has already ended.
    #[error("the robot session has ended")]
    SessionEnded,
    /// A socket error.
    #[error("robot link: {0}")]
    Io(#[from] std::io::Error),
}

/// A robot as the controller sees it. One State per period comes from the
/// robot; the controller answers each with one Command.
pub trait Robot {
    /// Registers with the robot and returns its first State (resending the
    /// hello until it comes, at most `timeout`).
    fn connect(&mut self, timeout: Duration) -> Result<State, LinkError>;
    /// Waits at most `timeout` for the next acceptable State; if several are
    /// waiting, returns the newest (the others are counted as superseded).
    fn next_state(&mut self, timeout: Duration) -> Result<Wait, LinkError>;
    /// Sends one Command.
    fn send(&mut self, cmd: &Command) -> Result<(), LinkError>;
    /// Sends STOP (answering the last State) and waits at most `timeout` for
    /// the robot's last State, which is returned if it came.
    fn stop(&mut self, timeout: Duration) -> Result<Option<State>, LinkError>;
    /// The link's counters so far.
    fn counters(&self) -> &LinkCounters;
    /// The controller's clock, ns, which the loop stamps each State's
    /// arrival and each Command's departure with: CLOCK_MONOTONIC
    /// ([`sys::now_ns`]). A virtual robot may keep a virtual clock instead,
    /// so that a session's timing is reproducible.
    fn now_ns(&self) -> u64 {
        sys::now_ns()
    }
    /// The robot's period h (s), read from its States and checked against
    /// the configuration's by the loop: from now on a State whose t
    /// disagrees with its seq ([`time_plausible`]) is ignored and counted
    /// ([`LinkCounters::bad_time`]), and [`BAD_TIMES_TO_STOP`] in a row are
    /// [`LinkError::BadTimes`]. A link whose robot cannot err (the
    /// in-process one) may ignore it.
    fn set_period(&mut self, _h: f64) {}
    /// Whether the robot waits for every answer (a lock-step virtual
    /// robot): then there is no wall-clock deadline to judge answers by.
    fn lock_step(&self) -> bool {
        false
    }
    /// Starts the robot's motion once the hold phase is over, before the
    /// first enabled Command, and returns the State to answer first if it
    /// is another than the last one (a Franka: Move into external torque
    /// control, then the first State that says it runs). Most robots need
    /// nothing: ENABLE in the Command is their start.
    fn begin(&mut self, _timeout: Duration) -> Result<Option<State>, LinkError> {
        Ok(None)
    }
    /// The joint torques the robot measured at the last State, N·m, if it
    /// measures them (a Franka's τ_J): `trajectory.csv` gets them beside
    /// the commanded ones. Must not allocate.
    fn measured_torque(&self) -> Option<JointVector> {
        None
    }
    /// What the link has to say of the session for `summary.json`
    /// (`hw.link`), after it.
    fn report(&self) -> Option<serde_json::Value> {
        None
    }
}
