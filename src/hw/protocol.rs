//! The UDP v1 wire format (docs/protocol.md): encoding and decoding of the two
//! messages, `Command` (64 bytes, controller → robot) and `State` (120 bytes,
//! robot → controller). Little-endian, fixed layout, no I/O.
//!
//! Decoding validates everything a receiver must check before it may look at
//! a message's meaning (size, magic, finiteness) and says which check failed,
//! so that both ends can count discarded datagrams by kind. Session-level
//! checks (sender address, seq ordering) belong to the ends, not to the codec.

use std::fmt;

/// Size of a `Command` datagram in bytes.
pub const COMMAND_LEN: usize = 64;
/// Size of a `State` datagram in bytes.
pub const STATE_LEN: usize = 120;
/// Magic of a `Command`: ASCII `PMC1`.
pub const COMMAND_MAGIC: [u8; 4] = *b"PMC1";
/// Magic of a `State`: ASCII `PMS1`.
pub const STATE_MAGIC: [u8; 4] = *b"PMS1";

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
    /// Joint-side torques, N·m.
    pub tau: [f64; 6],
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
    /// Joint angles, rad.
    pub q: [f64; 6],
    /// Joint velocities, rad/s; all NaN when the robot has encoders only.
    pub qd: [f64; 6],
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
}

impl fmt::Display for Field {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Field::Tau => "tau",
            Field::Time => "t",
            Field::Q => "q",
            Field::Qd => "qd",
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
    /// The first four bytes are not the message's magic.
    #[error("bad magic {found:02x?}, expected {expected:02x?}")]
    BadMagic {
        /// The message's magic.
        expected: [u8; 4],
        /// The datagram's first four bytes.
        found: [u8; 4],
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

fn read_vec6(b: &[u8], at: usize) -> [f64; 6] {
    std::array::from_fn(|j| read_f64(b, at + 8 * j))
}

fn write_vec6(b: &mut [u8], at: usize, v: &[f64; 6]) {
    for (j, x) in v.iter().enumerate() {
        b[at + 8 * j..at + 8 * j + 8].copy_from_slice(&x.to_le_bytes());
    }
}

fn check_frame(buf: &[u8], len: usize, magic: [u8; 4]) -> Result<(), DecodeError> {
    if buf.len() != len {
        return Err(DecodeError::WrongSize {
            expected: len,
            got: buf.len(),
        });
    }
    let found = [buf[0], buf[1], buf[2], buf[3]];
    if found != magic {
        return Err(DecodeError::BadMagic {
            expected: magic,
            found,
        });
    }
    Ok(())
}

fn first_non_finite(v: &[f64; 6], field: Field) -> Result<(), DecodeError> {
    match v.iter().position(|x| !x.is_finite()) {
        Some(index) => Err(DecodeError::NonFinite { field, index }),
        None => Ok(()),
    }
}

impl Command {
    /// The first datagram of a session: seq 0, no flags, zero torques.
    pub const HELLO: Command = Command {
        flags: 0,
        seq: 0,
        tau: [0.0; 6],
    };

    /// A STOP answering `seq`, with zero torques.
    pub fn stop(seq: u64) -> Command {
        Command {
            flags: FLAG_STOP,
            seq,
            tau: [0.0; 6],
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

    /// Writes the 64-byte wire form into `out`.
    pub fn encode_into(&self, out: &mut [u8; COMMAND_LEN]) {
        out[0..4].copy_from_slice(&COMMAND_MAGIC);
        out[4..8].copy_from_slice(&self.flags.to_le_bytes());
        out[8..16].copy_from_slice(&self.seq.to_le_bytes());
        write_vec6(out, 16, &self.tau);
    }

    /// The 64-byte wire form.
    pub fn encode(&self) -> [u8; COMMAND_LEN] {
        let mut out = [0u8; COMMAND_LEN];
        self.encode_into(&mut out);
        out
    }

    /// Decodes a datagram, checking size, magic and finite torques (in that
    /// order, so a datagram is reported by the first check it fails).
    pub fn decode(buf: &[u8]) -> Result<Command, DecodeError> {
        let cmd = Command::decode_frame(buf)?;
        first_non_finite(&cmd.tau, Field::Tau)?;
        Ok(cmd)
    }

    /// Decodes a datagram checking only size and magic: what the robot needs
    /// to honour STOP, which ends the session "whatever its seq" and whatever
    /// its torques (they are never applied).
    pub fn decode_frame(buf: &[u8]) -> Result<Command, DecodeError> {
        check_frame(buf, COMMAND_LEN, COMMAND_MAGIC)?;
        Ok(Command {
            flags: read_u32(buf, 4),
            seq: read_u64(buf, 8),
            tau: read_vec6(buf, 16),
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

    /// Writes the 120-byte wire form into `out`.
    pub fn encode_into(&self, out: &mut [u8; STATE_LEN]) {
        out[0..4].copy_from_slice(&STATE_MAGIC);
        out[4..8].copy_from_slice(&self.status.to_le_bytes());
        out[8..16].copy_from_slice(&self.seq.to_le_bytes());
        out[16..24].copy_from_slice(&self.t.to_le_bytes());
        write_vec6(out, 24, &self.q);
        write_vec6(out, 72, &self.qd);
    }

    /// The 120-byte wire form.
    pub fn encode(&self) -> [u8; STATE_LEN] {
        let mut out = [0u8; STATE_LEN];
        self.encode_into(&mut out);
        out
    }

    /// Decodes a datagram, checking size, magic, then that t and q are
    /// finite and that each qd is finite or NaN (NaN is how an encoder-only
    /// robot says "no velocity"; an infinity is never a valid reading).
    pub fn decode(buf: &[u8]) -> Result<State, DecodeError> {
        check_frame(buf, STATE_LEN, STATE_MAGIC)?;
        let state = State {
            status: read_u32(buf, 4),
            seq: read_u64(buf, 8),
            t: read_f64(buf, 16),
            q: read_vec6(buf, 24),
            qd: read_vec6(buf, 72),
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
