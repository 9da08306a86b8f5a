//! The UDP wire format (docs/protocol.md): encoding and decoding of the two
//! messages, `Command` (controller → robot) and `State` (robot →
//! controller), in version 1 (six joints: 64 and 120 bytes, byte for byte as
//! it always was) and version 2 (the joint count n ≤ 12 in the header:
//! 24 + 8n and 32 + 16n bytes). Little-endian, fixed layout, no I/O. The
//! magic tells the version.
//!
//! Decoding validates everything a receiver must check before it may look at
//! a message's meaning (magic, size, joint count, finiteness) and says which
//! check failed, so that both ends can count discarded datagrams by kind.
//! Session-level checks (sender address, seq ordering, the joint count the
//! end expects) belong to the ends, not to the codec.

use std::fmt;

use crate::robot::{JointVector, MAX_JOINTS};

/// Size of a version 1 `Command` datagram in bytes.
pub const COMMAND_LEN: usize = 64;
/// Size of a version 1 `State` datagram in bytes.
pub const STATE_LEN: usize = 120;
/// Magic of a version 1 `Command`: ASCII `PMC1`.
pub const COMMAND_MAGIC: [u8; 4] = *b"PMC1";
/// Magic of a version 1 `State`: ASCII `PMS1`.
pub const STATE_MAGIC: [u8; 4] = *b"PMS1";
/// Magic of a version 2 `Command`: ASCII `PMC2`.
pub const COMMAND_MAGIC_V2: [u8; 4] = *b"PMC2";
/// Magic of a version 2 `State`: ASCII `PMS2`.
pub const STATE_MAGIC_V2: [u8; 4] = *b"PMS2";
/// The largest `Command` (version 2, twelve joints).
pub const MAX_COMMAND_LEN: usize = 24 + 8 * MAX_JOINTS;
/// The largest `State` (version 2, twelve joints).
pub const MAX_STATE_LEN: usize = 32 + 16 * MAX_JOINTS;
/// The joint count of version 1.
pub const V1_JOINTS: usize = 6;

/// A version of the wire format.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Version {
    /// Six joints, no joint count on the wire.
    V1,
    /// 1 to 12 joints, the count in the header.
    V2,
}

impl Version {
    /// The version a session of `n` joints uses by default: 1 for six
    /// joints (so a robot that speaks only version 1 keeps working), 2
    /// otherwise.
    pub fn for_joints(n: usize) -> Version {
        if n == V1_JOINTS {
            Version::V1
        } else {
            Version::V2
        }
    }

    /// Whether this version can carry `n` joints.
    pub fn carries(self, n: usize) -> bool {
        match self {
            Version::V1 => n == V1_JOINTS,
            Version::V2 => (1..=MAX_JOINTS).contains(&n),
        }
    }

    /// Length of a `Command` of `n` joints.
    pub fn command_len(self, n: usize) -> usize {
        match self {
            Version::V1 => COMMAND_LEN,
            Version::V2 => 24 + 8 * n,
        }
    }

    /// Length of a `State` of `n` joints.
    pub fn state_len(self, n: usize) -> usize {
        match self {
            Version::V1 => STATE_LEN,
            Version::V2 => 32 + 16 * n,
        }
    }

    /// `v1` or `v2`.
    pub fn name(self) -> &'static str {
        match self {
            Version::V1 => "v1",
            Version::V2 => "v2",
        }
    }

    /// The version a command datagram claims by its magic.
    pub fn of_command(buf: &[u8]) -> Option<Version> {
        match buf.get(..4)? {
            m if m == COMMAND_MAGIC => Some(Version::V1),
            m if m == COMMAND_MAGIC_V2 => Some(Version::V2),
            _ => None,
        }
    }

    /// The version a state datagram claims by its magic.
    pub fn of_state(buf: &[u8]) -> Option<Version> {
        match buf.get(..4)? {
            m if m == STATE_MAGIC => Some(Version::V1),
            m if m == STATE_MAGIC_V2 => Some(Version::V2),
            _ => None,
        }
    }
}

impl fmt::Display for Version {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Version {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "v1" | "1" => Ok(Version::V1),
            "v2" | "2" => Ok(Version::V2),
            other => Err(format!("unknown protocol version `{other}` (v1 or v2)")),
        }
    }
}

/// An encoded datagram: the bytes of one message, stored inline.
#[derive(Clone, Copy)]
pub struct Frame<const CAP: usize> {
    bytes: [u8; CAP],
    len: usize,
}

impl<const CAP: usize> Frame<CAP> {
    /// The datagram.
    pub fn as_bytes(&self) -> &[u8] {
        &self.bytes[..self.len]
    }

    /// The datagram, mutably (for fault injection).
    pub fn as_mut_bytes(&mut self) -> &mut [u8] {
        &mut self.bytes[..self.len]
    }
}

impl<const CAP: usize> std::ops::Deref for Frame<CAP> {
    type Target = [u8];
    fn deref(&self) -> &[u8] {
        self.as_bytes()
    }
}

impl<const CAP: usize> fmt::Debug for Frame<CAP> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Frame({:02x?})", self.as_bytes())
    }
}

/// An encoded `Command`.
pub type CommandFrame = Frame<MAX_COMMAND_LEN>;
/// An encoded `State`.
pub type StateFrame = Frame<MAX_STATE_LEN>;

/// Command flag bit 0: apply the torques.
pub const FLAG_ENABLE: u32 = 1 << 0;
/// Command flag bit 1: end the session.
pub const FLAG_STOP: u32 = 1 << 1;

/// State status bit 0: the controller's torques are being applied.
pub const STATUS_ENABLED: u32 = 1 << 0;
/// State status bit 1: the watchdog tripped (torques ignored until the session ends).
pub const STATUS_WATCHDOG_TRIPPED: u32 = 1 << 1;
/// State status bit 2: a joint limit tripped (torques ignored until the session ends).
pub const STATUS_LIMIT_TRIPPED: u32 = 1 << 2;
/// State status bit 3: the session has ended; this is the last State.
pub const STATUS_STOPPED: u32 = 1 << 3;

/// A torque command, controller → robot.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Command {
    /// `FLAG_*` bits. Unknown bits are carried, not rejected (room for later
    /// versions); the receiver looks only at the bits it knows.
    pub flags: u32,
    /// The seq of the State this command answers; 0 for the hello.
    pub seq: u64,
    /// Joint-side torques, N·m, one per joint.
    pub tau: JointVector,
}

/// A state report, robot → controller.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct State {
    /// `STATUS_*` bits (unknown bits carried, not rejected).
    pub status: u32,
    /// 1, 2, 3, … one per period.
    pub seq: u64,
    /// Robot time in s since the session started, `(seq − 1)·h`.
    pub t: f64,
    /// Joint angles, rad, one per joint.
    pub q: JointVector,
    /// Joint velocities, rad/s; all NaN when the robot has encoders only.
    pub qd: JointVector,
}

/// Which field of a message failed the finiteness check.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Field {
    /// `Command::tau`.
    Tau,
    /// `State::t`.
    Time,
    /// `State::q`.
    Q,
    /// `State::qd`.
    Qd,
    /// The joint count of a version 2 header.
    Joints,
}

impl fmt::Display for Field {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Field::Tau => "tau",
            Field::Time => "t",
            Field::Q => "q",
            Field::Qd => "qd",
            Field::Joints => "joint count",
        })
    }
}

/// Why a datagram is not a well-formed message.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum DecodeError {
    /// The datagram has the wrong length.
    #[error("datagram of {got} bytes, expected {expected}")]
    WrongSize {
        /// The message's fixed length.
        expected: usize,
        /// The datagram's length.
        got: usize,
    },
    /// The first four bytes are not the message's magic (of either
    /// version; `expected` is version 1's).
    #[error("bad magic {found:02x?}, expected {expected:02x?}")]
    BadMagic {
        /// The message's magic.
        expected: [u8; 4],
        /// The datagram's first four bytes.
        found: [u8; 4],
    },
    /// A version 2 header's joint count is 0 or more than 12.
    #[error("joint count {got} in the header, expected 1 to {MAX_JOINTS}")]
    BadJointCount {
        /// The header's count.
        got: u32,
    },
    /// A well-formed message for another number of joints than this end's
    /// (a session-level check, named here so both ends report it alike).
    #[error("a message for {got} joints, this end has {expected}")]
    JointMismatch {
        /// This end's n.
        expected: usize,
        /// The message's.
        got: usize,
    },
    /// A number that must be finite is not (index 0 for scalars).
    #[error("non-finite {field}[{index}]")]
    NonFinite {
        /// The field.
        field: Field,
        /// Element index within the field.
        index: usize,
    },
}

fn read_u32(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
}

fn read_u64(b: &[u8], at: usize) -> u64 {
    let mut w = [0u8; 8];
    w.copy_from_slice(&b[at..at + 8]);
    u64::from_le_bytes(w)
}

fn read_f64(b: &[u8], at: usize) -> f64 {
    f64::from_bits(read_u64(b, at))
}

fn read_vec(b: &[u8], at: usize, n: usize) -> JointVector {
    JointVector::from_fn(n, |j| read_f64(b, at + 8 * j))
}

fn write_vec(b: &mut [u8], at: usize, v: &[f64]) {
    for (j, x) in v.iter().enumerate() {
        b[at + 8 * j..at + 8 * j + 8].copy_from_slice(&x.to_le_bytes());
    }
}

/// The version and joint count of a datagram, after checking its magic
/// (`magics` = version 1's, version 2's), the joint count of a version 2
/// header at `count_at`, and the size `len(version, n)`. A datagram too
/// short for its magic is a wrong size for version 1.
fn check_frame(
    buf: &[u8],
    magics: [[u8; 4]; 2],
    count_at: usize,
    len: impl Fn(Version, usize) -> usize,
) -> Result<(Version, usize), DecodeError> {
    let v1_len = len(Version::V1, V1_JOINTS);
    let found = buf.get(..4).map(|m| [m[0], m[1], m[2], m[3]]);
    // A datagram with neither magic is judged as a version 1 message, as
    // version 1 always did: first its size, then its magic.
    let Some(found) = found.filter(|m| *m == magics[0] || *m == magics[1]) else {
        if buf.len() != v1_len {
            return Err(DecodeError::WrongSize {
                expected: v1_len,
                got: buf.len(),
            });
        }
        return Err(DecodeError::BadMagic {
            expected: magics[0],
            found: [buf[0], buf[1], buf[2], buf[3]],
        });
    };
    let (version, n) = if found == magics[0] {
        (Version::V1, V1_JOINTS)
    } else {
        if buf.len() < count_at + 4 {
            return Err(DecodeError::WrongSize {
                expected: len(Version::V2, 1),
                got: buf.len(),
            });
        }
        let got = read_u32(buf, count_at);
        if got == 0 || got as usize > MAX_JOINTS {
            return Err(DecodeError::BadJointCount { got });
        }
        (Version::V2, got as usize)
    };
    let expected = len(version, n);
    if buf.len() != expected {
        return Err(DecodeError::WrongSize {
            expected,
            got: buf.len(),
        });
    }
    Ok((version, n))
}

fn first_non_finite(v: &[f64], field: Field) -> Result<(), DecodeError> {
    match v.iter().position(|x| !x.is_finite()) {
        Some(index) => Err(DecodeError::NonFinite { field, index }),
        None => Ok(()),
    }
}

impl Command {
    /// The first datagram of a session of `n` joints: seq 0, no flags,
    /// zero torques.
    pub fn hello(n: usize) -> Command {
        Command {
            flags: 0,
            seq: 0,
            tau: JointVector::zeros(n),
        }
    }

    /// A STOP of `n` joints answering `seq`, with zero torques.
    pub fn stop(seq: u64, n: usize) -> Command {
        Command {
            flags: FLAG_STOP,
            seq,
            tau: JointVector::zeros(n),
        }
    }

    /// Whether the ENABLE bit is set.
    pub fn enable(&self) -> bool {
        self.flags & FLAG_ENABLE != 0
    }

    /// Whether the STOP bit is set.
    pub fn stop_requested(&self) -> bool {
        self.flags & FLAG_STOP != 0
    }

    /// The wire form in `version` (64 bytes in version 1, 24 + 8n in
    /// version 2).
    ///
    /// # Panics
    /// If `version` cannot carry the command's joints (version 1 and n ≠ 6:
    /// the ends choose the version from n at set-up).
    pub fn encode(&self, version: Version) -> CommandFrame {
        let n = self.tau.len();
        assert!(
            version.carries(n),
            "protocol {version} cannot carry {n} joints"
        );
        let mut f = CommandFrame {
            bytes: [0u8; MAX_COMMAND_LEN],
            len: version.command_len(n),
        };
        let out = &mut f.bytes;
        out[4..8].copy_from_slice(&self.flags.to_le_bytes());
        out[8..16].copy_from_slice(&self.seq.to_le_bytes());
        match version {
            Version::V1 => {
                out[0..4].copy_from_slice(&COMMAND_MAGIC);
                write_vec(out, 16, &self.tau);
            }
            Version::V2 => {
                out[0..4].copy_from_slice(&COMMAND_MAGIC_V2);
                out[16..20].copy_from_slice(&(n as u32).to_le_bytes());
                write_vec(out, 24, &self.tau);
            }
        }
        f
    }

    /// Decodes a datagram of either version, checking magic, joint count,
    /// size and finite torques (in that order, so a datagram is reported by
    /// the first check it fails).
    pub fn decode(buf: &[u8]) -> Result<Command, DecodeError> {
        let cmd = Command::decode_frame(buf)?;
        first_non_finite(&cmd.tau, Field::Tau)?;
        Ok(cmd)
    }

    /// Decodes a datagram checking only magic, joint count and size: what
    /// the robot needs to honour STOP, which ends the session "whatever its
    /// seq" and whatever its torques (they are never applied).
    pub fn decode_frame(buf: &[u8]) -> Result<Command, DecodeError> {
        let (version, n) = check_frame(
            buf,
            [COMMAND_MAGIC, COMMAND_MAGIC_V2],
            16,
            Version::command_len,
        )?;
        let at = match version {
            Version::V1 => 16,
            Version::V2 => 24,
        };
        Ok(Command {
            flags: read_u32(buf, 4),
            seq: read_u64(buf, 8),
            tau: read_vec(buf, at, n),
        })
    }
}

impl State {
    /// Whether the robot is applying the controller's torques.
    pub fn enabled(&self) -> bool {
        self.status & STATUS_ENABLED != 0
    }

    /// Whether the watchdog or a joint limit tripped.
    pub fn tripped(&self) -> bool {
        self.status & (STATUS_WATCHDOG_TRIPPED | STATUS_LIMIT_TRIPPED) != 0
    }

    /// Whether this is the session's last State.
    pub fn stopped(&self) -> bool {
        self.status & STATUS_STOPPED != 0
    }

    /// Whether the robot reports no velocities (qd all NaN).
    pub fn encoder_only(&self) -> bool {
        self.qd.iter().all(|v| v.is_nan())
    }

    /// The wire form in `version` (120 bytes in version 1, 32 + 16n in
    /// version 2).
    ///
    /// # Panics
    /// If `version` cannot carry the state's joints, or q and qd differ in
    /// length.
    pub fn encode(&self, version: Version) -> StateFrame {
        let n = self.q.len();
        assert!(
            version.carries(n),
            "protocol {version} cannot carry {n} joints"
        );
        assert_eq!(self.qd.len(), n, "q and qd of different lengths");
        let mut f = StateFrame {
            bytes: [0u8; MAX_STATE_LEN],
            len: version.state_len(n),
        };
        let out = &mut f.bytes;
        out[4..8].copy_from_slice(&self.status.to_le_bytes());
        out[8..16].copy_from_slice(&self.seq.to_le_bytes());
        out[16..24].copy_from_slice(&self.t.to_le_bytes());
        match version {
            Version::V1 => {
                out[0..4].copy_from_slice(&STATE_MAGIC);
                write_vec(out, 24, &self.q);
                write_vec(out, 72, &self.qd);
            }
            Version::V2 => {
                out[0..4].copy_from_slice(&STATE_MAGIC_V2);
                out[24..28].copy_from_slice(&(n as u32).to_le_bytes());
                write_vec(out, 32, &self.q);
                write_vec(out, 32 + 8 * n, &self.qd);
            }
        }
        f
    }

    /// Decodes a datagram of either version, checking magic, joint count,
    /// size, then that t and q are finite and that each qd is finite or NaN
    /// (NaN is how an encoder-only robot says "no velocity"; an infinity is
    /// never a valid reading).
    pub fn decode(buf: &[u8]) -> Result<State, DecodeError> {
        let (version, n) = check_frame(buf, [STATE_MAGIC, STATE_MAGIC_V2], 24, Version::state_len)?;
        let at = match version {
            Version::V1 => 24,
            Version::V2 => 32,
        };
        let state = State {
            status: read_u32(buf, 4),
            seq: read_u64(buf, 8),
            t: read_f64(buf, 16),
            q: read_vec(buf, at, n),
            qd: read_vec(buf, at + 8 * n, n),
        };
        if !state.t.is_finite() {
            return Err(DecodeError::NonFinite {
                field: Field::Time,
                index: 0,
            });
        }
        first_non_finite(&state.q, Field::Q)?;
        if let Some(index) = state.qd.iter().position(|v| v.is_infinite()) {
            return Err(DecodeError::NonFinite {
                field: Field::Qd,
                index,
            });
        }
        Ok(state)
    }
}
