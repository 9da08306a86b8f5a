//! [`FrankaRobot`]: a Franka (FR3, Panda) behind the [`Robot`] trait, over
//! the Franka Control Interface (see [`super::wire`]): the TCP command
//! channel for the handshake, the settings and the motion, the UDP stream
//! of one `RobotState` per millisecond answered by one `RobotCommand`.
//!
//! What is Franka-specific lives here, so that the controller and its logs
//! stay in full joint torques whatever the robot:
//! - the robot compensates gravity itself, so a command τ leaves as
//!   τ − g(q), with g of the controller's own model at the State's q;
//! - what leaves is rate-limited (libfranka's `limitRate`: at most
//!   `torque_rate_limit`·h change per cycle) and clamped to the joint's
//!   effort limit, both counted;
//! - States the robot sent but the controller never answered are lost
//!   cycles; [`LOST_CYCLES_TO_STOP`] in a row end the session (the robot's
//!   own communication constraint);
//! - the robot's errors, reflexes and user stop end the session with the
//!   robot's own name for them ([`LinkError::RobotError`]).
//!
//! The per-cycle path (receive, decode, g(q), encode, send) uses buffers
//! owned by the link and does not allocate. The handshake and the stop use
//! the TCP channel and may.

use std::io::{self, Read, Write};
use std::net::{IpAddr, Ipv4Addr, Ipv6Addr, SocketAddr, TcpStream, ToSocketAddrs, UdpSocket};
use std::time::{Duration, Instant};

use serde::Serialize;

use super::wire::{
    self, CommandKind, Header, Request, Response, RobotCommand, RobotMode, RobotState, COMMAND_LEN,
    CONTROLLER_EXTERNAL, DEFAULT_DEVIATION, HEADER_LEN, MOTION_GENERATOR_NONE, VERSION,
};
use crate::hw::link::{
    seq_within_jump, LinkCounters, LinkError, Robot, RobotFault, Wait, SEQ_JUMPS_TO_STOP,
};
use crate::hw::protocol::{Command, State, STATUS_ENABLED, STATUS_STOPPED};
use crate::hw::sys;
use crate::robot::{Arm, JointVector};

/// The FCI's period, s: one State per millisecond.
pub const FRANKA_PERIOD: f64 = 0.001;

/// The FCI's communication constraint: this many cycles in a row without a
/// command stop the motion (libfranka `docs/network_requirements.rst`:
/// "after 20 consecutively dropped packets, the robot will stop").
pub const LOST_CYCLES_TO_STOP: u64 = 20;

/// How long a TCP connection to the robot may take before it is given up:
/// well inside the 5 s the user is promised an answer in.
pub const CONNECT_TIMEOUT: Duration = Duration::from_secs(3);

/// How long a command-channel request waits for its response.
pub const RESPONSE_TIMEOUT: Duration = Duration::from_secs(3);

/// The collision thresholds set before a motion (N·m per joint, N and N·m
/// per Cartesian axis; lower = contact, upper = collision, the same during
/// acceleration and at nominal motion): libfranka's `setDefaultBehavior`
/// of its examples (`examples/examples_common.cpp`).
pub const COLLISION_TORQUE: [f64; 7] = [20.0, 20.0, 18.0, 18.0, 16.0, 14.0, 12.0];
/// See [`COLLISION_TORQUE`].
pub const COLLISION_FORCE: [f64; 6] = [20.0, 20.0, 20.0, 25.0, 25.0, 25.0];
/// The joint impedance set before a motion (N·m/rad): what holds the arm
/// outside external torque control, libfranka's `setDefaultBehavior`.
pub const JOINT_IMPEDANCE: [f64; 7] = [3000.0, 3000.0, 3000.0, 2500.0, 2500.0, 2000.0, 2000.0];

/// The Franka's joint count.
pub const JOINTS: usize = 7;

/// What the link does to each command before it leaves.
#[derive(Clone, Debug, PartialEq)]
pub struct FrankaSettings {
    /// Largest change of the commanded torque, N·m/s (libfranka's
    /// `kMaxTorqueRate`, 1000); 0 turns the limiter off (libfranka's
    /// `limit_rate = false`), which a test uses to provoke the robot's own
    /// reflex.
    pub torque_rate_limit: f64,
    /// The joints' effort limits, N·m: the command is clamped to them.
    pub effort_limit: [f64; JOINTS],
}

/// What the link saw of the robot, for `summary.json` (`hw.link`).
#[derive(Clone, Debug, Default, Serialize)]
pub struct FrankaReport {
    /// Always `franka`.
    pub kind: &'static str,
    /// The robot's address.
    pub robot: String,
    /// The protocol version both ends speak.
    pub protocol_version: u16,
    /// The robot's `control_command_success_rate` at the last State of the
    /// motion (franka-sim and the robot compute it over their last cycles).
    pub success_rate_last: Option<f32>,
    /// Its lowest value during the motion, after its first
    /// [`SUCCESS_RATE_WARMUP`] cycles (the robot's window fills from zero
    /// at the motion's start).
    pub success_rate_min: Option<f32>,
    /// Cycles of the motion the controller never answered (States lost or
    /// skipped for a newer one).
    pub lost_cycles: u64,
    /// The longest run of them.
    pub lost_in_a_row_max: u64,
    /// Commands whose torque change the rate limiter cut.
    pub rate_limited: u64,
    /// Commands clamped to the effort limit.
    pub effort_clamped: u64,
    /// The Move response that ended the motion (`preempted` after StopMove).
    pub move_status: Option<&'static str>,
    /// The error the robot still showed when the link connected, cleared
    /// by AutomaticErrorRecovery before anything was commanded.
    pub recovered_at_start: Option<&'static str>,
}

/// Cycles at the motion's start not taken into the lowest success rate.
pub const SUCCESS_RATE_WARMUP: u64 = 100;

/// A parsed `franka://HOST[:PORT]`.
#[derive(Clone, Debug, PartialEq)]
pub struct FrankaAddress {
    /// The host as given.
    pub host: String,
    /// The resolved command-channel address.
    pub addr: SocketAddr,
}

/// Parses `franka://HOST` (port 1337) or `franka://HOST:PORT`, HOST a
/// name, an IPv4 address or a bracketed IPv6 one (`franka://[::1]:1337`:
/// the brackets tell the address's colons from the port's), resolving a
/// name to an IPv4 address where it has one.
pub fn parse_franka_url(url: &str) -> Result<FrankaAddress, LinkError> {
    let bad = |reason: String| LinkError::BadFrankaAddress {
        url: url.to_string(),
        reason,
    };
    let rest = url
        .strip_prefix("franka://")
        .ok_or_else(|| bad("the scheme must be franka://".into()))?;
    let rest = rest.trim_end_matches('/');
    let brackets = "more than one `:` (an IPv6 address goes in brackets: franka://[ADDRESS]:PORT)";
    let (host, port) = if let Some(inner) = rest.strip_prefix('[') {
        let (h, tail) = inner
            .split_once(']')
            .ok_or_else(|| bad("`[` without its `]` around the IPv6 address".into()))?;
        if h.parse::<Ipv6Addr>().is_err() {
            return Err(bad(format!("`[{h}]` is not an IPv6 address")));
        }
        match tail {
            "" => (h, None),
            t => match t.strip_prefix(':') {
                Some(p) => (h, Some(p)),
                None => return Err(bad(format!("`{t}` after `[{h}]` (expected :PORT)"))),
            },
        }
    } else {
        match rest.split_once(':') {
            Some((_, p)) if p.contains(':') => return Err(bad(brackets.into())),
            Some((h, p)) => (h, Some(p)),
            None => (rest, None),
        }
    };
    let port = match port {
        Some(p) => p
            .parse::<u16>()
            .ok()
            .filter(|&p| p != 0)
            .ok_or_else(|| bad(format!("the port `{p}` is not a number in 1..65535")))?,
        None => wire::COMMAND_PORT,
    };
    if host.is_empty() {
        return Err(bad("no host".into()));
    }
    let addrs: Vec<SocketAddr> = (host, port)
        .to_socket_addrs()
        .map_err(|e| LinkError::Connect {
            robot: host.to_string(),
            reason: format!("cannot resolve the host: {e}"),
        })?
        .collect();
    // IPv4 first: the robot's own network is, and a name that resolves
    // to both is reached there.
    let addr = addrs
        .iter()
        .find(|a| a.is_ipv4())
        .or_else(|| addrs.first())
        .copied()
        .ok_or_else(|| LinkError::Connect {
            robot: host.to_string(),
            reason: "the host has no address".into(),
        })?;
    Ok(FrankaAddress {
        host: host.to_string(),
        addr,
    })
}

/// A wait as a message says it: milliseconds below a second.
fn describe_wait(d: Duration) -> String {
    if d < Duration::from_secs(1) {
        format!("{} ms", d.as_millis())
    } else {
        format!("{:.1} s", d.as_secs_f64())
    }
}

/// Whether the link may drive a robot at `ip`: one on this machine
/// (loopback, a simulator) always; any other only when a person holds the
/// stop button (`--stop-button-held`).
pub fn address_allowed(ip: IpAddr, stop_button_held: bool) -> bool {
    ip.is_loopback() || stop_button_held
}

/// The gravity model the link subtracts, with its buffers.
struct Gravity {
    arm: Arm,
    g: [f64; JOINTS],
}

/// The controller's end of the FCI.
pub struct FrankaRobot {
    /// `HOST:PORT` for messages.
    robot: String,
    tcp: TcpStream,
    udp: UdpSocket,
    robot_ip: IpAddr,
    /// Where commands go: the source of the robot's States.
    robot_udp: Option<SocketAddr>,
    next_command_id: u32,
    gravity: Option<Gravity>,
    settings: FrankaSettings,
    /// The first State's message_id: seq = message_id − base + 1.
    base_id: Option<u64>,
    last_id: u64,
    last: Option<RobotState>,
    /// The last torque sent (gravity excluded), for the rate limiter.
    last_sent: Option<[f64; JOINTS]>,
    /// Whether external torque control runs (Move accepted, modes seen).
    moving: bool,
    /// Whether the robot accepted Move: from then on a motion may run on
    /// its side (it starts before its States say so), and StopMove is
    /// owed on every way out, whether or not `moving` was ever reached.
    move_accepted: bool,
    /// The message_id of the last State answered during the motion.
    answered_id: u64,
    lost_in_a_row: u64,
    motion_cycles: u64,
    /// Whether StopMove has been sent.
    stopped: bool,
    /// The last State whose message_id jumped implausibly far (see
    /// [`Self::plausible`]): believed only if the next one goes on from it.
    jumped: Option<RobotState>,
    /// States in a row whose message_id jumped so.
    jumps_in_a_row: u32,
    /// A robot error seen once, answered with the same error afterwards.
    fault: Option<RobotFault>,
    counters: LinkCounters,
    report: FrankaReport,
    buf: [u8; 2048],
    cmd_buf: [u8; COMMAND_LEN],
}

impl FrankaRobot {
    /// Connects to the robot at `url` (`franka://HOST[:PORT]`): refuses a
    /// robot outside the loopback range unless `stop_button_held`; opens
    /// the command channel (within [`CONNECT_TIMEOUT`]) and the UDP socket
    /// the States will come to; checks the protocol version; and asks for
    /// the robot's URDF, which is returned with the link (the controller's
    /// arm is built from it: [`Self::set_model`]).
    pub fn open(
        url: &str,
        stop_button_held: bool,
        settings: FrankaSettings,
    ) -> Result<(FrankaRobot, String), LinkError> {
        let address = parse_franka_url(url)?;
        let robot = format!("{} ({})", address.host, address.addr);
        if !address_allowed(address.addr.ip(), stop_button_held) {
            return Err(LinkError::RemoteRobot { robot });
        }
        let connect_error = |e: io::Error| LinkError::Connect {
            robot: robot.clone(),
            reason: e.to_string(),
        };
        let tcp = TcpStream::connect_timeout(&address.addr, CONNECT_TIMEOUT).map_err(|e| {
            let reason = if e.kind() == io::ErrorKind::TimedOut {
                format!(
                    "no answer within {} s (is it on, on this network, with FCI enabled in Desk?)",
                    CONNECT_TIMEOUT.as_secs()
                )
            } else {
                e.to_string()
            };
            LinkError::Connect {
                robot: robot.clone(),
                reason,
            }
        })?;
        tcp.set_nodelay(true).map_err(connect_error)?;
        // The States come to this socket from the robot's address, so it
        // is of the robot's address family.
        let local: IpAddr = match (address.addr.ip(), address.addr.ip().is_loopback()) {
            (IpAddr::V4(_), true) => Ipv4Addr::LOCALHOST.into(),
            (IpAddr::V4(_), false) => Ipv4Addr::UNSPECIFIED.into(),
            (IpAddr::V6(_), true) => Ipv6Addr::LOCALHOST.into(),
            (IpAddr::V6(_), false) => Ipv6Addr::UNSPECIFIED.into(),
        };
        let udp = UdpSocket::bind(SocketAddr::new(local, 0)).map_err(connect_error)?;
        udp.set_nonblocking(true).map_err(connect_error)?;
        let udp_port = udp.local_addr().map_err(connect_error)?.port();
        let mut link = FrankaRobot {
            robot: robot.clone(),
            tcp,
            udp,
            robot_ip: address.addr.ip(),
            robot_udp: None,
            next_command_id: 0,
            gravity: None,
            settings,
            base_id: None,
            last_id: 0,
            last: None,
            last_sent: None,
            moving: false,
            move_accepted: false,
            answered_id: 0,
            lost_in_a_row: 0,
            motion_cycles: 0,
            stopped: false,
            jumped: None,
            jumps_in_a_row: 0,
            fault: None,
            counters: LinkCounters::default(),
            report: FrankaReport {
                kind: "franka",
                robot,
                protocol_version: VERSION,
                ..FrankaReport::default()
            },
            buf: [0u8; 2048],
            cmd_buf: [0u8; COMMAND_LEN],
        };
        match link.request(&Request::Connect {
            version: VERSION,
            udp_port,
        })? {
            Response::Connect { status, version } if status == 0 && version == VERSION => {}
            Response::Connect { version, .. } => {
                return Err(LinkError::Version {
                    robot: link.robot.clone(),
                    ours: VERSION,
                    theirs: version,
                })
            }
            other => return Err(link.unexpected(CommandKind::Connect, &other)),
        }
        let urdf = match link.request(&Request::GetRobotModel)? {
            Response::RobotModel { status: 0, urdf } => urdf,
            other => return Err(link.unexpected(CommandKind::GetRobotModel, &other)),
        };
        Ok((link, urdf))
    }

    /// The model whose gravity g(q) the link subtracts from every command
    /// (the controller's own, so that what the controller computes as τ is
    /// what the joints get, the robot adding its g back).
    pub fn set_model(&mut self, arm: Arm) {
        self.gravity = Some(Gravity {
            arm,
            g: [0.0; JOINTS],
        });
    }

    /// What the link does to each command (the effort limits and the
    /// torque-rate limit are known once the configuration is).
    pub fn set_settings(&mut self, settings: FrankaSettings) {
        self.settings = settings;
    }

    /// What the link saw so far.
    pub fn franka_report(&self) -> &FrankaReport {
        &self.report
    }

    fn failed(&self, what: String) -> LinkError {
        LinkError::Franka {
            robot: self.robot.clone(),
            what,
        }
    }

    fn unexpected(&self, asked: CommandKind, got: &Response) -> LinkError {
        let what = match got {
            Response::Status {
                command, status, ..
            } if *command == asked => format!(
                "{asked} refused: {} (status {status})",
                wire::setter_status_name(*status)
            ),
            Response::RobotModel { status, .. } if asked == CommandKind::GetRobotModel => {
                format!("GetRobotModel refused (status {status})")
            }
            other => format!("{asked} answered by a {} response", other.command()),
        };
        self.failed(what)
    }

    /// Sends a request and waits for its response (responses to earlier
    /// requests coming first, the Move's end, are taken in passing).
    fn request(&mut self, req: &Request) -> Result<Response, LinkError> {
        let id = self.next_command_id;
        self.next_command_id = self.next_command_id.wrapping_add(1);
        let bytes = req.encode(id);
        let kind = req.kind();
        self.tcp
            .write_all(&bytes)
            .map_err(|e| self.failed(format!("sending {kind}: {e}")))?;
        self.read_response(kind, id, RESPONSE_TIMEOUT)
    }

    fn read_response(
        &mut self,
        kind: CommandKind,
        id: u32,
        timeout: Duration,
    ) -> Result<Response, LinkError> {
        let deadline = Instant::now() + timeout;
        loop {
            let (header, response) = self.read_message(kind, deadline, timeout)?;
            if header.command == kind && header.command_id == id {
                return Ok(response);
            }
            // The Move's end comes whenever the motion ends, so it may come
            // in passing; any other response is not one this link waits
            // for (each request waits for its own), and waiting on would
            // only end in a timeout that names the wrong fault.
            if header.command == CommandKind::Move {
                self.report.move_status = Some(wire::move_status_name(response.status()));
                continue;
            }
            return Err(self.failed(format!(
                "{kind} (request {id}) answered by a {} response to request {}",
                header.command, header.command_id
            )));
        }
    }

    /// Reads one whole message of the command channel by `deadline`.
    /// `waited` is the whole wait `deadline` ends, for the message.
    fn read_message(
        &mut self,
        waiting_for: CommandKind,
        deadline: Instant,
        waited: Duration,
    ) -> Result<(Header, Response), LinkError> {
        let mut head = [0u8; HEADER_LEN];
        self.read_exact_by(&mut head, waiting_for, deadline, waited)?;
        let header = Header::decode(&head)
            .map_err(|e| self.failed(format!("waiting for the {waiting_for} response: {e}")))?;
        let mut payload = vec![0u8; header.payload_len()];
        self.read_exact_by(&mut payload, waiting_for, deadline, waited)?;
        let response = Response::decode(&header, &payload)
            .map_err(|e| self.failed(format!("the {waiting_for} response: {e}")))?;
        Ok((header, response))
    }

    fn read_exact_by(
        &mut self,
        buf: &mut [u8],
        waiting_for: CommandKind,
        deadline: Instant,
        waited: Duration,
    ) -> Result<(), LinkError> {
        let mut got = 0;
        while got < buf.len() {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                // The wait this read had (100 ms for the StopMove of a
                // link dropped, 3 s for a request), not always the longest.
                return Err(self.failed(format!(
                    "no {waiting_for} response within {}",
                    describe_wait(waited)
                )));
            }
            let _ = self.tcp.set_read_timeout(Some(left));
            match self.tcp.read(&mut buf[got..]) {
                Ok(0) => {
                    return Err(self.failed(format!(
                        "the robot closed the command connection (waiting for the {waiting_for} response)"
                    )))
                }
                Ok(n) => got += n,
                Err(e)
                    if e.kind() == io::ErrorKind::WouldBlock
                        || e.kind() == io::ErrorKind::TimedOut
                        || e.kind() == io::ErrorKind::Interrupted => {}
                Err(e) => {
                    return Err(self.failed(format!(
                        "the command connection failed (waiting for the {waiting_for} response): {e}"
                    )))
                }
            }
        }
        Ok(())
    }

    fn seq_of(&self, message_id: u64) -> u64 {
        message_id - self.base_id.unwrap_or(message_id) + 1
    }

    /// The State of a RobotState: seq and t from its message_id, q and q̇,
    /// ENABLED while external torque control runs.
    fn state_of(&self, s: &RobotState) -> State {
        let seq = self.seq_of(s.message_id);
        State {
            status: if s.torque_controlled() {
                STATUS_ENABLED
            } else {
                0
            },
            seq,
            t: (seq - 1) as f64 * FRANKA_PERIOD,
            q: JointVector::from(s.q()),
            qd: JointVector::from(s.dq()),
        }
    }

    /// Reads every datagram waiting; keeps the newest RobotState.
    fn drain(&mut self, best: &mut Option<RobotState>, superseded: &mut u64) -> io::Result<()> {
        loop {
            match self.udp.recv_from(&mut self.buf) {
                Ok((n, from)) => {
                    if from.ip() != self.robot_ip {
                        self.counters.foreign += 1;
                        continue;
                    }
                    let s = match RobotState::decode(&self.buf[..n]) {
                        Ok(s) => s,
                        Err(_) => {
                            self.counters.wrong_size += 1;
                            continue;
                        }
                    };
                    if s.message_id <= self.last_id {
                        self.counters.stale += 1;
                        continue;
                    }
                    if !self.plausible(&s, best.as_ref(), superseded) {
                        continue;
                    }
                    self.robot_udp = Some(from);
                    match best {
                        Some(b) if s.message_id <= b.message_id => self.counters.stale += 1,
                        Some(_) => {
                            *superseded += 1;
                            *best = Some(s);
                        }
                        None => *best = Some(s),
                    }
                }
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => return Ok(()),
                Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
                Err(e) if e.kind() == io::ErrorKind::ConnectionRefused => continue,
                Err(e) => return Err(e),
            }
        }
    }

    /// Whether a RobotState newer than the last accepted one is believed,
    /// by the rule of the UDP link ([`seq_within_jump`]: at most
    /// [`MAX_SEQ_JUMP`](crate::hw::link::MAX_SEQ_JUMP) past the newest
    /// believed State, `best` of this drain or else the last accepted): a
    /// bogus message_id moves seq and t, and mid-motion ends the run as
    /// lost cycles, the wrong reason. Unlike the UDP robot's, a Franka's
    /// States do not wait for answers: one the socket buffer could not
    /// hold, or the network lost, is a real jump. So a State that jumps is held, counted as a seq jump,
    /// and believed (recounted as superseded) only when the next one goes
    /// on from it; one that the old stream follows instead stays ignored.
    /// [`SEQ_JUMPS_TO_STOP`] jumps in a row end the session
    /// ([`Robot::next_state`]).
    fn plausible(
        &mut self,
        s: &RobotState,
        best: Option<&RobotState>,
        superseded: &mut u64,
    ) -> bool {
        let newest = best.map_or(self.last_id, |b| b.message_id);
        if seq_within_jump(newest, s.message_id) {
            // The stream goes on where it was: a State held is bogus.
            self.jumped = None;
            self.jumps_in_a_row = 0;
            return true;
        }
        match self.jumped {
            Some(j)
                if s.message_id > j.message_id && seq_within_jump(j.message_id, s.message_id) =>
            {
                // The stream goes on from the jump: it was real, and the
                // State held was a newer one than `best`, then superseded.
                self.counters.seq_jumps -= 1;
                *superseded += 1;
                self.jumped = None;
                self.jumps_in_a_row = 0;
                true
            }
            _ => {
                self.counters.seq_jumps += 1;
                self.jumps_in_a_row += 1;
                self.jumped = Some(*s);
                false
            }
        }
    }

    /// Why a RobotState ends the session, if it does: an error, a reflex,
    /// the user stop, or (during the motion) the motion no longer running.
    fn fault_of(&self, s: &RobotState) -> Option<RobotFault> {
        let mode = s.mode();
        let fault = |what: &'static str| RobotFault {
            what,
            mode: mode.name(),
            seq: self.seq_of(s.message_id),
        };
        if let Some(e) = s.first_error() {
            return Some(fault(e));
        }
        match mode {
            RobotMode::Reflex => Some(fault(s.first_reflex_reason().unwrap_or("reflex"))),
            RobotMode::UserStopped => Some(fault("the user stop is pressed")),
            _ if self.moving && !s.torque_controlled() => {
                Some(fault("the motion ended on the robot's side"))
            }
            _ => None,
        }
    }

    /// Takes the newest State: checks it, counts the cycles lost before it.
    fn accept(&mut self, s: RobotState, superseded: u64) -> Result<Wait, LinkError> {
        if self.base_id.is_none() {
            self.base_id = Some(s.message_id);
        }
        let seq = self.seq_of(s.message_id);
        let last_seq = if self.last_id == 0 {
            0
        } else {
            self.seq_of(self.last_id)
        };
        self.counters.superseded += superseded;
        self.counters.missing += (seq - last_seq - 1).saturating_sub(superseded);
        self.counters.states_accepted += 1;
        self.last_id = s.message_id;
        self.last = Some(s);
        if let Some(f) = self.fault_of(&s) {
            self.fault = Some(f);
            return Err(LinkError::RobotError(f));
        }
        if self.moving {
            self.motion_cycles += 1;
            if self.answered_id > 0 {
                let lost = s.message_id - self.answered_id - 1;
                self.report.lost_cycles += lost;
                self.lost_in_a_row = lost;
                self.report.lost_in_a_row_max = self.report.lost_in_a_row_max.max(lost);
                if lost >= LOST_CYCLES_TO_STOP {
                    return Err(LinkError::LostCycles { in_a_row: lost });
                }
            }
            let rate = s.control_command_success_rate;
            self.report.success_rate_last = Some(rate);
            if self.motion_cycles > SUCCESS_RATE_WARMUP {
                let min = self.report.success_rate_min.map_or(rate, |m| m.min(rate));
                self.report.success_rate_min = Some(min);
            }
        }
        Ok(Wait::State(self.state_of(&s)))
    }

    /// Waits for a State with `pred` true, answering none, at most
    /// `timeout`.
    fn wait_for(
        &mut self,
        timeout: Duration,
        what: &str,
        pred: impl Fn(&RobotState) -> bool,
    ) -> Result<RobotState, LinkError> {
        let start = Instant::now();
        loop {
            let left = timeout.saturating_sub(start.elapsed());
            match self.next_state(left)? {
                Wait::State(_) => {
                    let s = self.last.expect("a State was accepted");
                    if pred(&s) {
                        return Ok(s);
                    }
                }
                Wait::Interrupted => {
                    if let Some(sig) = crate::signals::pending_signal() {
                        return Err(LinkError::Interrupted(sig));
                    }
                }
                Wait::Timeout => {}
            }
            if start.elapsed() >= timeout {
                return Err(
                    self.failed(format!("{what}: not within {:.1} s", timeout.as_secs_f64()))
                );
            }
        }
    }

    fn send_stop_move(&mut self, timeout: Duration) -> Result<(), LinkError> {
        self.stopped = true;
        let id = self.next_command_id;
        self.next_command_id = self.next_command_id.wrapping_add(1);
        self.tcp
            .write_all(&Request::StopMove.encode(id))
            .map_err(|e| self.failed(format!("sending StopMove: {e}")))?;
        self.counters.stops_sent += 1;
        match self.read_response(CommandKind::StopMove, id, timeout)? {
            Response::Status { status: 0, .. } => {
                // The Move's own end (preempted) follows StopMove's answer.
                if self.report.move_status.is_none() {
                    let wait = Duration::from_millis(20);
                    if let Ok((h, r)) =
                        self.read_message(CommandKind::Move, Instant::now() + wait, wait)
                    {
                        if h.command == CommandKind::Move {
                            self.report.move_status = Some(wire::move_status_name(r.status()));
                        }
                    }
                }
                Ok(())
            }
            Response::Status { status, .. } => Err(self.failed(format!(
                "StopMove refused: {} (status {status})",
                wire::stop_status_name(CommandKind::StopMove, status)
            ))),
            other => Err(self.unexpected(CommandKind::StopMove, &other)),
        }
    }
}

impl Robot for FrankaRobot {
    /// Sets the collision behaviour and the joint impedance, clears a
    /// reflex the robot still shows (AutomaticErrorRecovery), and returns
    /// the first State. Nothing moves: the robot holds the arm itself until
    /// [`Robot::begin`].
    fn connect(&mut self, timeout: Duration) -> Result<State, LinkError> {
        let first = match self.wait_for(timeout, "the robot's first State", |_| true) {
            Err(LinkError::RobotError(f)) => {
                self.fault = None;
                match self.request(&Request::AutomaticErrorRecovery)? {
                    Response::Status { status: 0, .. } => {}
                    Response::Status { status, .. } => {
                        return Err(self.failed(format!(
                            "the robot shows {} and AutomaticErrorRecovery was refused: {} (clear it in Desk)",
                            f.what,
                            wire::stop_status_name(CommandKind::AutomaticErrorRecovery, status)
                        )))
                    }
                    other => return Err(self.unexpected(CommandKind::AutomaticErrorRecovery, &other)),
                }
                self.report.recovered_at_start = Some(f.what);
                self.wait_for(timeout, "the robot's State after error recovery", |s| {
                    s.errors == 0 && s.mode() == RobotMode::Idle
                })?
            }
            other => other?,
        };
        let _ = first;
        for req in [
            Request::SetCollisionBehavior {
                lower_torque_acceleration: COLLISION_TORQUE,
                upper_torque_acceleration: COLLISION_TORQUE,
                lower_torque_nominal: COLLISION_TORQUE,
                upper_torque_nominal: COLLISION_TORQUE,
                lower_force_acceleration: COLLISION_FORCE,
                upper_force_acceleration: COLLISION_FORCE,
                lower_force_nominal: COLLISION_FORCE,
                upper_force_nominal: COLLISION_FORCE,
            },
            Request::SetJointImpedance {
                k_theta: JOINT_IMPEDANCE,
            },
        ] {
            let kind = req.kind();
            match self.request(&req)? {
                Response::Status { status: 0, .. } => {}
                other => return Err(self.unexpected(kind, &other)),
            }
        }
        // The newest State after the settings.
        self.wait_for(timeout, "the robot's State", |_| true)?;
        Ok(self.state_of(&self.last.expect("a State was accepted")))
    }

    /// Starts external torque control (Move) and waits until the robot's
    /// States say it runs; returns the newest of them.
    fn begin(&mut self, timeout: Duration) -> Result<Option<State>, LinkError> {
        let req = Request::Move {
            controller_mode: CONTROLLER_EXTERNAL,
            motion_generator_mode: MOTION_GENERATOR_NONE,
            maximum_path_deviation: DEFAULT_DEVIATION,
            maximum_goal_pose_deviation: DEFAULT_DEVIATION,
            use_async_motion_generator: false,
            maximum_velocity: [0.0; 7],
        };
        match self.request(&req)? {
            // kMotionStarted.
            Response::Status { status: 1, .. } => {}
            Response::Status { status, .. } => {
                return Err(self.failed(format!(
                    "Move refused: {} (status {status})",
                    wire::move_status_name(status)
                )))
            }
            other => return Err(self.unexpected(CommandKind::Move, &other)),
        }
        // From here on StopMove ends the motion, whatever happens: the
        // robot may run it before its States say so, and a wait that times
        // out or a fault below still owes it (stop() and Drop send it).
        self.move_accepted = true;
        self.stopped = false;
        let s = self.wait_for(timeout, "external torque control to start", |s| {
            s.torque_controlled()
        })?;
        self.moving = true;
        Ok(Some(self.state_of(&s)))
    }

    fn next_state(&mut self, timeout: Duration) -> Result<Wait, LinkError> {
        if let Some(f) = self.fault {
            return Err(LinkError::RobotError(f));
        }
        let start = Instant::now();
        let mut best = None;
        let mut superseded = 0;
        loop {
            self.drain(&mut best, &mut superseded)?;
            if let Some(s) = best {
                return self.accept(s, superseded);
            }
            if self.jumps_in_a_row >= SEQ_JUMPS_TO_STOP {
                self.counters.superseded += superseded;
                let last_seq = if self.last_id == 0 {
                    0
                } else {
                    self.seq_of(self.last_id)
                };
                return Err(LinkError::SeqJumps {
                    last_seq,
                    seq: self.jumped.map_or(0, |j| self.seq_of(j.message_id)),
                    in_a_row: self.jumps_in_a_row,
                });
            }
            let left = timeout.saturating_sub(start.elapsed());
            if left.is_zero() {
                self.counters.superseded += superseded;
                return Ok(Wait::Timeout);
            }
            match sys::wait_readable(&self.udp, left) {
                Ok(_) => {}
                Err(e) if e.kind() == io::ErrorKind::Interrupted => return Ok(Wait::Interrupted),
                Err(e) => return Err(e.into()),
            }
        }
    }

    /// Sends the torque of an enabled Command (τ − g(q), rate-limited and
    /// clamped, answering its State's message_id). A Command without
    /// ENABLE (the hold phase, before the motion) sends nothing: the robot
    /// holds the arm itself.
    fn send(&mut self, cmd: &Command) -> Result<(), LinkError> {
        if !cmd.enable() || !self.moving {
            return Ok(());
        }
        let (Some(last), Some(to)) = (self.last, self.robot_udp) else {
            return Ok(());
        };
        let message_id = self.base_id.unwrap_or(1) + cmd.seq - 1;
        let q = last.q();
        let mut tau = [0.0; JOINTS];
        for (j, t) in tau.iter_mut().enumerate() {
            *t = cmd.tau.as_slice().get(j).copied().unwrap_or(0.0);
        }
        if let Some(g) = &mut self.gravity {
            g.arm.gravity_into(&q, &mut g.g);
            for (t, g) in tau.iter_mut().zip(&g.g) {
                *t -= g;
            }
        }
        // libfranka's limitRate: from the last torque sent (the robot's
        // own tau_J_d before the first).
        let prev = self.last_sent.unwrap_or_else(|| last.tau_j_d());
        let step = self.settings.torque_rate_limit * FRANKA_PERIOD;
        let mut limited = false;
        let mut clamped = false;
        for j in 0..JOINTS {
            if step > 0.0 {
                let t = tau[j].clamp(prev[j] - step, prev[j] + step);
                limited |= t != tau[j];
                tau[j] = t;
            }
            let e = self.settings.effort_limit[j];
            let t = tau[j].clamp(-e, e);
            clamped |= t != tau[j];
            tau[j] = t;
        }
        self.report.rate_limited += u64::from(limited);
        self.report.effort_clamped += u64::from(clamped);
        RobotCommand::torque(message_id, tau, false).encode(&mut self.cmd_buf);
        self.udp.send_to(&self.cmd_buf, to)?;
        self.last_sent = Some(tau);
        self.answered_id = message_id;
        self.counters.commands_sent += 1;
        Ok(())
    }

    /// Ends the motion with StopMove (if one runs) and returns the robot's
    /// last State, marked STOPPED, once StopMove is acknowledged.
    fn stop(&mut self, timeout: Duration) -> Result<Option<State>, LinkError> {
        if !self.move_accepted || self.stopped {
            // No motion to end: the robot holds the arm itself, and nothing
            // is sent, so nothing is counted as sent.
            self.stopped = true;
            return Ok(None);
        }
        self.moving = false;
        self.send_stop_move(timeout)?;
        // The States already sent, and the idle one after StopMove.
        let mut best = None;
        let mut superseded = 0;
        let _ = self.drain(&mut best, &mut superseded);
        let last = best.or(self.last).map(|s| {
            let mut st = self.state_of(&s);
            st.status |= STATUS_STOPPED;
            st
        });
        Ok(last)
    }

    fn counters(&self) -> &LinkCounters {
        &self.counters
    }

    fn measured_torque(&self) -> Option<JointVector> {
        self.last.map(|s| JointVector::from(s.tau_j()))
    }

    fn report(&self) -> Option<serde_json::Value> {
        serde_json::to_value(&self.report).ok()
    }
}

impl Drop for FrankaRobot {
    fn drop(&mut self) {
        if self.move_accepted && !self.stopped {
            let _ = self.send_stop_move(Duration::from_millis(100));
        }
    }
}
