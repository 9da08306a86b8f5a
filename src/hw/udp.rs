//! [`UdpRobot`]: the controller's end of the UDP link (docs/protocol.md,
//! version 1 for six joints, version 2 for any number). One
//! unconnected IPv4 socket, non-blocking, so that datagrams from other
//! senders reach us and are counted rather than dropped unseen by the
//! kernel; waiting is a `ppoll` on it.

use std::io;
use std::net::{IpAddr, Ipv4Addr, SocketAddr, ToSocketAddrs, UdpSocket};
use std::time::{Duration, Instant};

use super::link::{
    seq_within_jump, time_plausible, LinkCounters, LinkError, Robot, Wait, BAD_TIMES_TO_STOP,
    SEQ_JUMPS_TO_STOP,
};
use super::protocol::{Command, DecodeError, State, Version};
use super::sys;
use crate::signals;

/// How often the hello is resent until the first State comes.
pub const HELLO_INTERVAL: Duration = Duration::from_millis(100);

/// How often STOP is resent while waiting for the last State.
const STOP_RESEND: Duration = Duration::from_millis(20);

/// Parses `udp://HOST:PORT` into an IPv4 socket address (resolving HOST).
pub fn parse_robot_url(url: &str) -> Result<SocketAddr, LinkError> {
    let bad = |reason: &str| LinkError::BadAddress {
        url: url.to_string(),
        reason: reason.to_string(),
    };
    let rest = url
        .strip_prefix("udp://")
        .ok_or_else(|| bad("the scheme must be udp://"))?;
    let (host, port) = rest.rsplit_once(':').ok_or_else(|| bad("no port"))?;
    if host.is_empty() {
        return Err(bad("no host"));
    }
    if host.starts_with('[') {
        return Err(bad("an IPv6 address (the protocol is IPv4)"));
    }
    let port: u16 = port
        .parse()
        .map_err(|_| bad("the port is not a number in 1..65535"))?;
    if port == 0 {
        return Err(bad("port 0"));
    }
    let addrs = (host, port)
        .to_socket_addrs()
        .map_err(|e| bad(&format!("cannot resolve host: {e}")))?;
    addrs
        .into_iter()
        .find(|a| a.is_ipv4())
        .ok_or_else(|| bad("host has no IPv4 address (the protocol is IPv4)"))
}

/// The protocol over UDP, controller side.
pub struct UdpRobot {
    socket: UdpSocket,
    robot: SocketAddr,
    joints: usize,
    version: Version,
    last_seq: u64,
    /// States in a row whose seq jumped too far (see [`seq_within_jump`]),
    /// and the last such seq.
    jumps_in_a_row: u32,
    last_jump: u64,
    /// The robot's period once the loop has checked it (see
    /// [`Robot::set_period`]); States in a row whose t disagrees with their
    /// seq, and the last such (seq, t).
    period: Option<f64>,
    bad_times_in_a_row: u32,
    last_bad_time: (u64, f64),
    counters: LinkCounters,
    buf: [u8; 2048],
}

impl UdpRobot {
    /// Opens a socket for talking to the robot at `url` (`udp://HOST:PORT`)
    /// about `joints` joints in protocol `version` (which must carry them:
    /// [`Version::for_joints`] is the default choice). The local socket is
    /// bound to 127.0.0.1 when the robot is on loopback, otherwise to all
    /// interfaces; the port is chosen by the system.
    pub fn open(url: &str, joints: usize, version: Version) -> Result<UdpRobot, LinkError> {
        if !version.carries(joints) {
            return Err(LinkError::Protocol { version, joints });
        }
        let robot = parse_robot_url(url)?;
        let local: IpAddr = if robot.ip().is_loopback() {
            Ipv4Addr::LOCALHOST.into()
        } else {
            Ipv4Addr::UNSPECIFIED.into()
        };
        let socket = UdpSocket::bind(SocketAddr::new(local, 0))?;
        socket.set_nonblocking(true)?;
        Ok(UdpRobot {
            socket,
            robot,
            joints,
            version,
            last_seq: 0,
            jumps_in_a_row: 0,
            last_jump: 0,
            period: None,
            bad_times_in_a_row: 0,
            last_bad_time: (0, 0.0),
            counters: LinkCounters::default(),
            buf: [0u8; 2048],
        })
    }

    /// The robot's address.
    pub fn robot_addr(&self) -> SocketAddr {
        self.robot
    }

    /// The local address (where the robot's States must be sent).
    pub fn local_addr(&self) -> io::Result<SocketAddr> {
        self.socket.local_addr()
    }

    /// The seq of the last State handed out (0 before the first).
    pub fn last_seq(&self) -> u64 {
        self.last_seq
    }

    /// The protocol version of the session.
    pub fn version(&self) -> Version {
        self.version
    }

    fn send_bytes(&self, bytes: &[u8]) -> Result<(), LinkError> {
        self.socket.send_to(bytes, self.robot)?;
        Ok(())
    }

    /// Classifies one datagram; `Some` if it is an acceptable State.
    fn classify(&mut self, n: usize, from: SocketAddr) -> Option<State> {
        if from != self.robot {
            self.counters.foreign += 1;
            return None;
        }
        let buf = &self.buf[..n];
        match State::decode(buf) {
            Ok(s) if s.q.len() != self.joints || Version::of_state(buf) != Some(self.version) => {
                self.counters.wrong_joints += 1;
                None
            }
            Ok(s) if s.seq > self.last_seq && !seq_within_jump(self.last_seq, s.seq) => {
                self.counters.seq_jumps += 1;
                self.jumps_in_a_row += 1;
                self.last_jump = s.seq;
                None
            }
            Ok(s) if s.seq > self.last_seq => match self.period {
                Some(h) if !time_plausible(s.seq, s.t, h) => {
                    self.counters.bad_time += 1;
                    self.bad_times_in_a_row += 1;
                    self.last_bad_time = (s.seq, s.t);
                    None
                }
                _ => Some(s),
            },
            Ok(_) => {
                self.counters.stale += 1;
                None
            }
            Err(DecodeError::WrongSize { .. }) => {
                self.counters.wrong_size += 1;
                None
            }
            Err(DecodeError::BadJointCount { .. } | DecodeError::JointMismatch { .. }) => {
                self.counters.wrong_joints += 1;
                None
            }
            Err(DecodeError::BadMagic { .. }) => {
                self.counters.bad_magic += 1;
                None
            }
            Err(DecodeError::NonFinite { .. }) => {
                self.counters.non_finite += 1;
                None
            }
        }
    }

    /// Reads everything waiting, keeping the newest acceptable State.
    fn drain(&mut self, best: &mut Option<State>, superseded: &mut u64) -> Result<(), LinkError> {
        loop {
            match self.socket.recv_from(&mut self.buf) {
                Ok((n, from)) => {
                    if let Some(s) = self.classify(n, from) {
                        match best {
                            Some(b) if s.seq == b.seq => self.counters.stale += 1,
                            Some(b) if s.seq < b.seq => *superseded += 1,
                            Some(_) => {
                                *superseded += 1;
                                *best = Some(s);
                            }
                            None => *best = Some(s),
                        }
                    }
                }
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => return Ok(()),
                Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
                // A previous send's ICMP error surfacing on Linux; not ours to act on.
                Err(e) if e.kind() == io::ErrorKind::ConnectionRefused => continue,
                Err(e) => return Err(e.into()),
            }
        }
    }

    fn accept(&mut self, s: State, superseded: u64) -> Wait {
        self.counters.superseded += superseded;
        self.counters.missing += (s.seq - self.last_seq - 1).saturating_sub(superseded);
        self.counters.states_accepted += 1;
        self.last_seq = s.seq;
        self.jumps_in_a_row = 0;
        self.bad_times_in_a_row = 0;
        Wait::State(s)
    }
}

impl Robot for UdpRobot {
    fn connect(&mut self, timeout: Duration) -> Result<State, LinkError> {
        let start = Instant::now();
        loop {
            self.send_bytes(&Command::hello(self.joints).encode(self.version))?;
            self.counters.hellos_sent += 1;
            let left = timeout.saturating_sub(start.elapsed());
            match self.next_state(left.min(HELLO_INTERVAL))? {
                Wait::State(s) => return Ok(s),
                Wait::Interrupted => {
                    if let Some(sig) = signals::pending_signal() {
                        return Err(LinkError::Interrupted(sig));
                    }
                }
                Wait::Timeout => {}
            }
            if start.elapsed() >= timeout {
                let hint = if self.counters.wrong_joints > 0 {
                    format!(
                        "; {} States came for another joint count or protocol version: check --arm and --protocol",
                        self.counters.wrong_joints
                    )
                } else if self.version == Version::V2 {
                    "; a robot that speaks only v1 carries six joints and ignores v2 hellos".into()
                } else {
                    String::new()
                };
                return Err(LinkError::NoAnswer {
                    robot: self.robot.to_string(),
                    waited: timeout,
                    hellos: self.counters.hellos_sent,
                    version: self.version,
                    joints: self.joints,
                    hint,
                });
            }
        }
    }

    fn next_state(&mut self, timeout: Duration) -> Result<Wait, LinkError> {
        let start = Instant::now();
        let mut best = None;
        let mut superseded = 0;
        loop {
            self.drain(&mut best, &mut superseded)?;
            if let Some(s) = best {
                return Ok(self.accept(s, superseded));
            }
            if self.jumps_in_a_row >= SEQ_JUMPS_TO_STOP {
                self.counters.superseded += superseded;
                return Err(LinkError::SeqJumps {
                    last_seq: self.last_seq,
                    seq: self.last_jump,
                    in_a_row: self.jumps_in_a_row,
                });
            }
            if self.bad_times_in_a_row >= BAD_TIMES_TO_STOP {
                self.counters.superseded += superseded;
                let (seq, t) = self.last_bad_time;
                return Err(LinkError::BadTimes {
                    seq,
                    t,
                    expected: seq.saturating_sub(1) as f64 * self.period.unwrap_or(0.0),
                    in_a_row: self.bad_times_in_a_row,
                });
            }
            let left = timeout.saturating_sub(start.elapsed());
            if left.is_zero() {
                self.counters.superseded += superseded;
                return Ok(Wait::Timeout);
            }
            match sys::wait_readable(&self.socket, left) {
                Ok(_) => {}
                Err(e) if e.kind() == io::ErrorKind::Interrupted => return Ok(Wait::Interrupted),
                Err(e) => return Err(e.into()),
            }
        }
    }

    fn send(&mut self, cmd: &Command) -> Result<(), LinkError> {
        self.send_bytes(&cmd.encode(self.version))?;
        if cmd.stop_requested() {
            self.counters.stops_sent += 1;
        } else {
            self.counters.commands_sent += 1;
        }
        Ok(())
    }

    fn stop(&mut self, timeout: Duration) -> Result<Option<State>, LinkError> {
        let start = Instant::now();
        loop {
            self.send(&Command::stop(self.last_seq, self.joints))?;
            let left = timeout.saturating_sub(start.elapsed());
            let until_resend = left.min(STOP_RESEND);
            let t = Instant::now();
            while t.elapsed() < until_resend {
                match self.next_state(until_resend.saturating_sub(t.elapsed()))? {
                    Wait::State(s) if s.stopped() => return Ok(Some(s)),
                    // A State already on its way when STOP left; keep waiting.
                    Wait::State(_) | Wait::Interrupted => {}
                    Wait::Timeout => break,
                }
            }
            if start.elapsed() >= timeout {
                return Ok(None);
            }
        }
    }

    fn counters(&self) -> &LinkCounters {
        &self.counters
    }

    fn set_period(&mut self, h: f64) {
        self.period = Some(h);
    }
}
