//! The Franka Control Interface's messages, byte for byte: the TCP command
//! channel (a 12-byte header, then the request or response), and the two
//! UDP datagrams of a motion, the robot's `RobotState` and the controller's
//! `RobotCommand`. Protocol version 10, as libfranka ≥ 0.18 speaks it.
//!
//! Written from libfranka's own definitions (the research-interface headers
//! of `frankarobotics/libfranka-common`: `service_types.h`, `rbk_types.h`,
//! `error.h`; every struct is `#pragma pack(push, 1)`, little-endian), and
//! checked against messages the official client sent and received
//! (`tests/fixtures/franka/messages.txt`, decoded and encoded again byte
//! for byte by `tests/hw/hw_franka_wire.rs`). No I/O here; the per-cycle
//! messages ([`RobotState`], [`RobotCommand`]) decode from and encode into
//! fixed-size buffers, so that the control loop does not allocate.

use std::fmt;

/// The protocol version this client speaks (libfranka ≥ 0.18, the FR3's
/// system image of that generation).
pub const VERSION: u16 = 10;
/// The robot's TCP command port (and libfranka's only one).
pub const COMMAND_PORT: u16 = 1337;
/// Size of a command-channel header: command, command id, size (u32 each).
pub const HEADER_LEN: usize = 12;
/// Size of a version 10 `RobotState` datagram: float-based, 1377 bytes.
pub const STATE_LEN: usize = 1377;
/// Size of a `RobotCommand` datagram.
pub const COMMAND_LEN: usize = 8 + MOTION_LEN + 7 * 8 + 1;
/// The motion-generator part of a `RobotCommand`.
const MOTION_LEN: usize = (7 + 7 + 16 + 6 + 2) * 8 + 2;
/// Entries of the robot's `errors` and `reflex_reason` arrays.
pub const ERROR_COUNT: usize = 41;
/// Floats of a `RobotState` between its `message_id` and its modes.
const STATE_FLOATS: usize = 320;
/// The largest command-channel message accepted (a URDF of a few hundred
/// kB; the FR3's is 15 kB): a header claiming more is not believed.
pub const MAX_MESSAGE_LEN: usize = 4 << 20;

/// A command of the TCP channel (`research_interface::robot::Command`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u32)]
pub enum CommandKind {
    /// Version check; names the controller's UDP port.
    Connect = 0,
    /// Starts a motion (here: external torque control).
    Move = 1,
    /// Ends the running motion.
    StopMove = 2,
    /// Collision and contact thresholds.
    SetCollisionBehavior = 3,
    /// The internal joint impedance.
    SetJointImpedance = 4,
    /// The internal Cartesian impedance.
    SetCartesianImpedance = 5,
    /// Hand-guiding axes.
    SetGuidingMode = 6,
    /// Stiffness frame.
    SetEeToK = 7,
    /// End-effector frame.
    SetNeToEe = 8,
    /// Payload.
    SetLoad = 9,
    /// Clears a reflex.
    AutomaticErrorRecovery = 10,
    /// The robot's URDF.
    GetRobotModel = 11,
}

impl CommandKind {
    /// The command of a header's value, if it is one.
    pub fn from_u32(v: u32) -> Option<CommandKind> {
        use CommandKind::*;
        Some(match v {
            0 => Connect,
            1 => Move,
            2 => StopMove,
            3 => SetCollisionBehavior,
            4 => SetJointImpedance,
            5 => SetCartesianImpedance,
            6 => SetGuidingMode,
            7 => SetEeToK,
            8 => SetNeToEe,
            9 => SetLoad,
            10 => AutomaticErrorRecovery,
            11 => GetRobotModel,
            _ => return None,
        })
    }

    /// libfranka's name of the command.
    pub fn name(self) -> &'static str {
        use CommandKind::*;
        match self {
            Connect => "Connect",
            Move => "Move",
            StopMove => "StopMove",
            SetCollisionBehavior => "SetCollisionBehavior",
            SetJointImpedance => "SetJointImpedance",
            SetCartesianImpedance => "SetCartesianImpedance",
            SetGuidingMode => "SetGuidingMode",
            SetEeToK => "SetEEToK",
            SetNeToEe => "SetNEToEE",
            SetLoad => "SetLoad",
            AutomaticErrorRecovery => "AutomaticErrorRecovery",
            GetRobotModel => "GetRobotModel",
        }
    }
}

impl fmt::Display for CommandKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// What is wrong with a message.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum WireError {
    /// Fewer bytes than the message needs.
    #[error("{what}: {got} bytes, at least {need} expected")]
    Short {
        /// The message.
        what: &'static str,
        /// Bytes needed.
        need: usize,
        /// Bytes there.
        got: usize,
    },
    /// Not the message's size.
    #[error("{what}: {got} bytes, {expected} expected")]
    WrongSize {
        /// The message.
        what: &'static str,
        /// Its size.
        expected: usize,
        /// Bytes there.
        got: usize,
    },
    /// A header whose command is none of the protocol's.
    #[error("unknown command {0} in a message header")]
    UnknownCommand(u32),
    /// A header whose size is below its own or beyond [`MAX_MESSAGE_LEN`].
    #[error("a message header claiming {0} bytes")]
    BadSize(u32),
    /// The served robot model is not UTF-8 text.
    #[error("the robot model (URDF) is not UTF-8 text")]
    NotUtf8,
    /// A request the controller does not send.
    #[error("request {0} is not one this client sends")]
    Unsupported(CommandKind),
}

fn u16_at(b: &[u8], at: usize) -> u16 {
    u16::from_le_bytes([b[at], b[at + 1]])
}

fn u32_at(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes(b[at..at + 4].try_into().expect("4 bytes"))
}

fn u64_at(b: &[u8], at: usize) -> u64 {
    u64::from_le_bytes(b[at..at + 8].try_into().expect("8 bytes"))
}

fn f64_at(b: &[u8], at: usize) -> f64 {
    f64::from_le_bytes(b[at..at + 8].try_into().expect("8 bytes"))
}

fn f64s<const N: usize>(b: &[u8], at: usize) -> [f64; N] {
    std::array::from_fn(|i| f64_at(b, at + 8 * i))
}

fn put_f64s(out: &mut Vec<u8>, v: &[f64]) {
    for x in v {
        out.extend_from_slice(&x.to_le_bytes());
    }
}

/// A command-channel header: which command, the id that pairs a response
/// with its request, and the whole message's size (header included).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Header {
    /// The command.
    pub command: CommandKind,
    /// The request's id, echoed by its response.
    pub command_id: u32,
    /// The message's size in bytes, these 12 included.
    pub size: u32,
}

impl Header {
    /// The 12 bytes of the header.
    pub fn encode(&self) -> [u8; HEADER_LEN] {
        let mut b = [0u8; HEADER_LEN];
        b[0..4].copy_from_slice(&(self.command as u32).to_le_bytes());
        b[4..8].copy_from_slice(&self.command_id.to_le_bytes());
        b[8..12].copy_from_slice(&self.size.to_le_bytes());
        b
    }

    /// Reads a header from the first 12 bytes of `b`, checking the command
    /// and that the size is plausible.
    pub fn decode(b: &[u8]) -> Result<Header, WireError> {
        if b.len() < HEADER_LEN {
            return Err(WireError::Short {
                what: "message header",
                need: HEADER_LEN,
                got: b.len(),
            });
        }
        let raw = u32_at(b, 0);
        let command = CommandKind::from_u32(raw).ok_or(WireError::UnknownCommand(raw))?;
        let size = u32_at(b, 8);
        if (size as usize) < HEADER_LEN || size as usize > MAX_MESSAGE_LEN {
            return Err(WireError::BadSize(size));
        }
        Ok(Header {
            command,
            command_id: u32_at(b, 4),
            size,
        })
    }

    /// Bytes after the header.
    pub fn payload_len(&self) -> usize {
        self.size as usize - HEADER_LEN
    }
}

/// `Move::ControllerMode`: external torque control.
pub const CONTROLLER_EXTERNAL: u32 = 2;
/// `Move::MotionGeneratorMode`: no motion generator (pure torque control).
pub const MOTION_GENERATOR_NONE: u32 = 4;
/// The path and goal deviations libfranka's `startTorqueControl` sends
/// (translation m, rotation rad, elbow rad): unused without a motion
/// generator, but part of the request.
pub const DEFAULT_DEVIATION: [f64; 3] = [10.0, 3.12, 2.0 * std::f64::consts::PI];

/// A request of the command channel, of those this client sends.
// Built a few times per session, outside the control loop: the size of its
// largest variant (SetCollisionBehavior, 416 bytes) costs nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug, PartialEq)]
pub enum Request {
    /// `Connect::Request`: the version and the controller's UDP port.
    Connect {
        /// The controller's protocol version.
        version: u16,
        /// Where the robot is to send its States.
        udp_port: u16,
    },
    /// `Move::Request`.
    Move {
        /// `Move::ControllerMode` ([`CONTROLLER_EXTERNAL`]).
        controller_mode: u32,
        /// `Move::MotionGeneratorMode` ([`MOTION_GENERATOR_NONE`]).
        motion_generator_mode: u32,
        /// Maximum path deviation: translation, rotation, elbow.
        maximum_path_deviation: [f64; 3],
        /// Maximum goal pose deviation: translation, rotation, elbow.
        maximum_goal_pose_deviation: [f64; 3],
        /// Whether an asynchronous motion generator runs (no).
        use_async_motion_generator: bool,
        /// Its velocity limits (zeros when it does not run).
        maximum_velocity: [f64; 7],
    },
    /// `StopMove`: no payload.
    StopMove,
    /// `GetRobotModel`: no payload.
    GetRobotModel,
    /// `AutomaticErrorRecovery`: no payload.
    AutomaticErrorRecovery,
    /// `SetCollisionBehavior::Request`: torque thresholds per joint (N·m)
    /// and force thresholds per Cartesian axis (N, N·m), each a lower
    /// (contact) and an upper (collision) one, during acceleration and at
    /// nominal motion.
    SetCollisionBehavior {
        /// Lower torque thresholds during acceleration.
        lower_torque_acceleration: [f64; 7],
        /// Upper torque thresholds during acceleration.
        upper_torque_acceleration: [f64; 7],
        /// Lower torque thresholds, nominal.
        lower_torque_nominal: [f64; 7],
        /// Upper torque thresholds, nominal.
        upper_torque_nominal: [f64; 7],
        /// Lower force thresholds during acceleration.
        lower_force_acceleration: [f64; 6],
        /// Upper force thresholds during acceleration.
        upper_force_acceleration: [f64; 6],
        /// Lower force thresholds, nominal.
        lower_force_nominal: [f64; 6],
        /// Upper force thresholds, nominal.
        upper_force_nominal: [f64; 6],
    },
    /// `SetJointImpedance::Request`: the internal controller's stiffness
    /// (N·m/rad), which holds the arm outside external torque control.
    SetJointImpedance {
        /// Stiffness per joint.
        k_theta: [f64; 7],
    },
}

impl Request {
    /// The command of this request.
    pub fn kind(&self) -> CommandKind {
        match self {
            Request::Connect { .. } => CommandKind::Connect,
            Request::Move { .. } => CommandKind::Move,
            Request::StopMove => CommandKind::StopMove,
            Request::GetRobotModel => CommandKind::GetRobotModel,
            Request::AutomaticErrorRecovery => CommandKind::AutomaticErrorRecovery,
            Request::SetCollisionBehavior { .. } => CommandKind::SetCollisionBehavior,
            Request::SetJointImpedance { .. } => CommandKind::SetJointImpedance,
        }
    }

    /// The whole message (header with `command_id`, then the payload).
    pub fn encode(&self, command_id: u32) -> Vec<u8> {
        let mut p = Vec::new();
        match self {
            Request::Connect { version, udp_port } => {
                p.extend_from_slice(&version.to_le_bytes());
                p.extend_from_slice(&udp_port.to_le_bytes());
            }
            Request::Move {
                controller_mode,
                motion_generator_mode,
                maximum_path_deviation,
                maximum_goal_pose_deviation,
                use_async_motion_generator,
                maximum_velocity,
            } => {
                p.extend_from_slice(&controller_mode.to_le_bytes());
                p.extend_from_slice(&motion_generator_mode.to_le_bytes());
                put_f64s(&mut p, maximum_path_deviation);
                put_f64s(&mut p, maximum_goal_pose_deviation);
                p.push(u8::from(*use_async_motion_generator));
                put_f64s(&mut p, maximum_velocity);
            }
            Request::StopMove | Request::GetRobotModel | Request::AutomaticErrorRecovery => {}
            Request::SetCollisionBehavior {
                lower_torque_acceleration,
                upper_torque_acceleration,
                lower_torque_nominal,
                upper_torque_nominal,
                lower_force_acceleration,
                upper_force_acceleration,
                lower_force_nominal,
                upper_force_nominal,
            } => {
                for v in [
                    lower_torque_acceleration,
                    upper_torque_acceleration,
                    lower_torque_nominal,
                    upper_torque_nominal,
                ] {
                    put_f64s(&mut p, v);
                }
                for v in [
                    lower_force_acceleration,
                    upper_force_acceleration,
                    lower_force_nominal,
                    upper_force_nominal,
                ] {
                    put_f64s(&mut p, v);
                }
            }
            Request::SetJointImpedance { k_theta } => put_f64s(&mut p, k_theta),
        }
        let header = Header {
            command: self.kind(),
            command_id,
            size: (HEADER_LEN + p.len()) as u32,
        };
        let mut out = header.encode().to_vec();
        out.extend_from_slice(&p);
        out
    }

    /// Reads a whole request message: its header and the request.
    pub fn decode(b: &[u8]) -> Result<(Header, Request), WireError> {
        let header = Header::decode(b)?;
        if b.len() != header.size as usize {
            return Err(WireError::WrongSize {
                what: header.command.name(),
                expected: header.size as usize,
                got: b.len(),
            });
        }
        let p = &b[HEADER_LEN..];
        let need = |n: usize| -> Result<(), WireError> {
            if p.len() == n {
                Ok(())
            } else {
                Err(WireError::WrongSize {
                    what: header.command.name(),
                    expected: HEADER_LEN + n,
                    got: b.len(),
                })
            }
        };
        let request = match header.command {
            CommandKind::Connect => {
                need(4)?;
                Request::Connect {
                    version: u16_at(p, 0),
                    udp_port: u16_at(p, 2),
                }
            }
            CommandKind::Move => {
                need(8 + 48 + 1 + 56)?;
                Request::Move {
                    controller_mode: u32_at(p, 0),
                    motion_generator_mode: u32_at(p, 4),
                    maximum_path_deviation: f64s(p, 8),
                    maximum_goal_pose_deviation: f64s(p, 32),
                    use_async_motion_generator: p[56] != 0,
                    maximum_velocity: f64s(p, 57),
                }
            }
            CommandKind::StopMove => {
                need(0)?;
                Request::StopMove
            }
            CommandKind::GetRobotModel => {
                need(0)?;
                Request::GetRobotModel
            }
            CommandKind::AutomaticErrorRecovery => {
                need(0)?;
                Request::AutomaticErrorRecovery
            }
            CommandKind::SetCollisionBehavior => {
                need(4 * 56 + 4 * 48)?;
                Request::SetCollisionBehavior {
                    lower_torque_acceleration: f64s(p, 0),
                    upper_torque_acceleration: f64s(p, 56),
                    lower_torque_nominal: f64s(p, 112),
                    upper_torque_nominal: f64s(p, 168),
                    lower_force_acceleration: f64s(p, 224),
                    upper_force_acceleration: f64s(p, 272),
                    lower_force_nominal: f64s(p, 320),
                    upper_force_nominal: f64s(p, 368),
                }
            }
            CommandKind::SetJointImpedance => {
                need(56)?;
                Request::SetJointImpedance {
                    k_theta: f64s(p, 0),
                }
            }
            other => return Err(WireError::Unsupported(other)),
        };
        Ok((header, request))
    }
}

/// A response of the command channel.
#[derive(Clone, Debug, PartialEq)]
pub enum Response {
    /// `Connect::Response`: the status (0 success, 1 incompatible library
    /// version) and the robot's version.
    Connect {
        /// The status.
        status: u8,
        /// The robot's protocol version.
        version: u16,
    },
    /// `GetRobotModel::Response`: the status and the URDF.
    RobotModel {
        /// The status.
        status: u8,
        /// The URDF text.
        urdf: String,
    },
    /// Any other command's response: its status byte (the command's own
    /// `Status` enum), and the padding bytes some servers append to it
    /// (franka-sim sends the status as 4 bytes), kept so that the message
    /// encodes back the same.
    Status {
        /// The command answered.
        command: CommandKind,
        /// The status.
        status: u8,
        /// Zero bytes after the status.
        padding: usize,
    },
}

impl Response {
    /// The command answered.
    pub fn command(&self) -> CommandKind {
        match self {
            Response::Connect { .. } => CommandKind::Connect,
            Response::RobotModel { .. } => CommandKind::GetRobotModel,
            Response::Status { command, .. } => *command,
        }
    }

    /// The status byte (0 is success for every command).
    pub fn status(&self) -> u8 {
        match self {
            Response::Connect { status, .. }
            | Response::RobotModel { status, .. }
            | Response::Status { status, .. } => *status,
        }
    }

    /// The whole message, answering `command_id`.
    pub fn encode(&self, command_id: u32) -> Vec<u8> {
        let mut p = vec![self.status()];
        match self {
            Response::Connect { version, .. } => p.extend_from_slice(&version.to_le_bytes()),
            Response::RobotModel { urdf, .. } => p.extend_from_slice(urdf.as_bytes()),
            Response::Status { padding, .. } => p.resize(1 + padding, 0),
        }
        let header = Header {
            command: self.command(),
            command_id,
            size: (HEADER_LEN + p.len()) as u32,
        };
        let mut out = header.encode().to_vec();
        out.extend_from_slice(&p);
        out
    }

    /// Reads the payload of a response whose header is `header`.
    pub fn decode(header: &Header, payload: &[u8]) -> Result<Response, WireError> {
        let what = header.command.name();
        if payload.len() != header.payload_len() {
            return Err(WireError::WrongSize {
                what,
                expected: header.size as usize,
                got: HEADER_LEN + payload.len(),
            });
        }
        let short = |need: usize| WireError::Short {
            what,
            need: HEADER_LEN + need,
            got: HEADER_LEN + payload.len(),
        };
        let status = *payload.first().ok_or_else(|| short(1))?;
        Ok(match header.command {
            CommandKind::Connect => {
                if payload.len() < 3 {
                    return Err(short(3));
                }
                Response::Connect {
                    status,
                    version: u16_at(payload, 1),
                }
            }
            CommandKind::GetRobotModel => Response::RobotModel {
                status,
                urdf: String::from_utf8(payload[1..].to_vec()).map_err(|_| WireError::NotUtf8)?,
            },
            command => Response::Status {
                command,
                status,
                padding: payload.len() - 1,
            },
        })
    }
}

/// `Move::Status`'s name of a Move response's status.
pub fn move_status_name(status: u8) -> &'static str {
    match status {
        0 => "success",
        1 => "motion started",
        2 => "preempted",
        3 => "preempted due to activated safety functions",
        4 => "rejected due to activated safety functions",
        5 => "not possible (rejected)",
        6 => "start at singular pose (rejected)",
        7 => "invalid argument (rejected)",
        8 => "aborted by a reflex",
        9 => "aborted by an emergency stop",
        10 => "aborted by an input error",
        11 => "aborted",
        _ => "unknown status",
    }
}

/// The status name of any other command's response (the
/// `GetterSetterCommandBase` statuses, which the setters use; StopMove's
/// and AutomaticErrorRecovery's are named by [`stop_status_name`]).
pub fn setter_status_name(status: u8) -> &'static str {
    match status {
        0 => "success",
        1 => "not possible (rejected)",
        2 => "invalid argument (rejected)",
        3 => "rejected due to activated safety functions",
        _ => "unknown status",
    }
}

/// The status name of a StopMove or AutomaticErrorRecovery response.
pub fn stop_status_name(command: CommandKind, status: u8) -> &'static str {
    match (command, status) {
        (_, 0) => "success",
        (_, 1) => "not possible (rejected)",
        (_, 2) => "rejected due to activated safety functions",
        (CommandKind::StopMove, 3) => "aborted by an emergency stop",
        (CommandKind::StopMove, 4) => "aborted by a reflex",
        (CommandKind::StopMove, 5) => "aborted",
        (_, 3) => "manual error recovery required (rejected)",
        (_, 4) => "aborted by a reflex",
        (_, 5) => "aborted by an emergency stop",
        (_, 6) => "aborted",
        _ => "unknown status",
    }
}

/// The robot's `errors` (and `reflex_reason`) entries, in their order
/// (`research_interface::robot::Error`), by libfranka's names.
pub const ERROR_NAMES: [&str; ERROR_COUNT] = [
    "joint_position_limits_violation",
    "cartesian_position_limits_violation",
    "self_collision_avoidance_violation",
    "joint_velocity_violation",
    "cartesian_velocity_violation",
    "force_control_safety_violation",
    "joint_reflex",
    "cartesian_reflex",
    "max_goal_pose_deviation_violation",
    "max_path_pose_deviation_violation",
    "cartesian_velocity_profile_safety_violation",
    "joint_position_motion_generator_start_pose_invalid",
    "joint_motion_generator_position_limits_violation",
    "joint_motion_generator_velocity_limits_violation",
    "joint_motion_generator_velocity_discontinuity",
    "joint_motion_generator_acceleration_discontinuity",
    "cartesian_position_motion_generator_start_pose_invalid",
    "cartesian_motion_generator_elbow_limit_violation",
    "cartesian_motion_generator_velocity_limits_violation",
    "cartesian_motion_generator_velocity_discontinuity",
    "cartesian_motion_generator_acceleration_discontinuity",
    "cartesian_motion_generator_elbow_sign_inconsistent",
    "cartesian_motion_generator_start_elbow_invalid",
    "force_controller_desired_force_tolerance_violation",
    "start_elbow_sign_inconsistent",
    "communication_constraints_violation",
    "power_limit_violation",
    "cartesian_motion_generator_joint_position_limits_violation",
    "cartesian_motion_generator_joint_velocity_limits_violation",
    "cartesian_motion_generator_joint_velocity_discontinuity",
    "cartesian_motion_generator_joint_acceleration_discontinuity",
    "cartesian_position_motion_generator_invalid_frame_flag",
    "controller_torque_discontinuity",
    "joint_p2p_insufficient_torque_for_planning",
    "tau_J_range_violation",
    "instability_detected",
    "joint_move_in_wrong_direction",
    "cartesian_spline_motion_generator_violation",
    "joint_via_motion_generator_planning_joint_limit_violation",
    "base_acceleration_initialization_timeout",
    "base_acceleration_invalid_reading",
];

/// `RobotMode` of a `RobotState`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RobotMode {
    /// kOther.
    Other,
    /// kIdle: no motion running, the arm held.
    Idle,
    /// kMove: a motion runs.
    Move,
    /// kGuiding: hand guiding.
    Guiding,
    /// kReflex: a reflex stopped the arm.
    Reflex,
    /// kUserStopped: the user stop (the external activation device) is
    /// pressed.
    UserStopped,
    /// kAutomaticErrorRecovery: recovering.
    AutomaticErrorRecovery,
}

impl RobotMode {
    /// The mode of the wire value (unknown values are `Other`).
    pub fn from_u8(v: u8) -> RobotMode {
        match v {
            1 => RobotMode::Idle,
            2 => RobotMode::Move,
            3 => RobotMode::Guiding,
            4 => RobotMode::Reflex,
            5 => RobotMode::UserStopped,
            6 => RobotMode::AutomaticErrorRecovery,
            _ => RobotMode::Other,
        }
    }

    /// libfranka's name.
    pub fn name(self) -> &'static str {
        match self {
            RobotMode::Other => "Other",
            RobotMode::Idle => "Idle",
            RobotMode::Move => "Move",
            RobotMode::Guiding => "Guiding",
            RobotMode::Reflex => "Reflex",
            RobotMode::UserStopped => "UserStopped",
            RobotMode::AutomaticErrorRecovery => "AutomaticErrorRecovery",
        }
    }
}

/// `RobotState::controller_mode`: external torque control.
pub const STATE_CONTROLLER_EXTERNAL: u8 = 2;

/// Float offsets (in floats after `message_id`) of the `RobotState`
/// fields the controller reads; the others are carried as they came.
mod at {
    pub const TAU_J: usize = 126;
    pub const TAU_J_D: usize = 133;
    pub const DTAU_J: usize = 140;
    pub const Q: usize = 147;
    pub const DQ: usize = 161;
}

/// The robot's `RobotState` (version 10: every array a 4-byte float).
/// Every field is kept, so that a state encodes back to its bytes; the
/// ones the controller needs have accessors.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RobotState {
    /// The robot's cycle counter (one per millisecond).
    pub message_id: u64,
    /// The 320 floats from `O_T_EE` to the accelerometers, in wire order.
    floats: [f32; STATE_FLOATS],
    /// `motion_generator_mode` (rbk_types' `MotionGeneratorMode`).
    pub motion_generator_mode: u8,
    /// `controller_mode` (rbk_types' `ControllerMode`).
    pub controller_mode: u8,
    /// `errors`: bit i set for [`ERROR_NAMES`]`[i]`.
    pub errors: u64,
    /// `reflex_reason`: bit i set for [`ERROR_NAMES`]`[i]`.
    pub reflex_reason: u64,
    /// `robot_mode`, as on the wire ([`RobotMode::from_u8`]).
    pub robot_mode: u8,
    /// `control_command_success_rate`: the share of the last cycles whose
    /// command came in time (0 when no motion runs).
    pub control_command_success_rate: f32,
}

fn bools(b: &[u8]) -> u64 {
    b.iter()
        .enumerate()
        .fold(0u64, |m, (i, &v)| if v != 0 { m | (1 << i) } else { m })
}

impl RobotState {
    /// Decodes one datagram (exactly [`STATE_LEN`] bytes).
    pub fn decode(b: &[u8]) -> Result<RobotState, WireError> {
        if b.len() != STATE_LEN {
            return Err(WireError::WrongSize {
                what: "RobotState",
                expected: STATE_LEN,
                got: b.len(),
            });
        }
        let floats = std::array::from_fn(|i| {
            f32::from_le_bytes(b[8 + 4 * i..12 + 4 * i].try_into().expect("4 bytes"))
        });
        let m = 8 + 4 * STATE_FLOATS;
        Ok(RobotState {
            message_id: u64_at(b, 0),
            floats,
            motion_generator_mode: b[m],
            controller_mode: b[m + 1],
            errors: bools(&b[m + 2..m + 2 + ERROR_COUNT]),
            reflex_reason: bools(&b[m + 2 + ERROR_COUNT..m + 2 + 2 * ERROR_COUNT]),
            robot_mode: b[m + 2 + 2 * ERROR_COUNT],
            control_command_success_rate: f32::from_le_bytes(
                b[STATE_LEN - 4..].try_into().expect("4 bytes"),
            ),
        })
    }

    /// Encodes the state into `out` (a server's side; the tests).
    pub fn encode(&self, out: &mut [u8; STATE_LEN]) {
        out[0..8].copy_from_slice(&self.message_id.to_le_bytes());
        for (i, f) in self.floats.iter().enumerate() {
            out[8 + 4 * i..12 + 4 * i].copy_from_slice(&f.to_le_bytes());
        }
        let m = 8 + 4 * STATE_FLOATS;
        out[m] = self.motion_generator_mode;
        out[m + 1] = self.controller_mode;
        for i in 0..ERROR_COUNT {
            out[m + 2 + i] = u8::from(self.errors & (1 << i) != 0);
            out[m + 2 + ERROR_COUNT + i] = u8::from(self.reflex_reason & (1 << i) != 0);
        }
        out[m + 2 + 2 * ERROR_COUNT] = self.robot_mode;
        out[STATE_LEN - 4..].copy_from_slice(&self.control_command_success_rate.to_le_bytes());
    }

    /// A state of zeros at `message_id` (a server's side; the tests).
    pub fn zeroed(message_id: u64) -> RobotState {
        RobotState {
            message_id,
            floats: [0.0; STATE_FLOATS],
            motion_generator_mode: 0,
            controller_mode: 0,
            errors: 0,
            reflex_reason: 0,
            robot_mode: 1,
            control_command_success_rate: 0.0,
        }
    }

    fn joints(&self, at: usize) -> [f64; 7] {
        std::array::from_fn(|j| f64::from(self.floats[at + j]))
    }

    fn set_joints(&mut self, at: usize, v: &[f64; 7]) {
        for (j, x) in v.iter().enumerate() {
            self.floats[at + j] = *x as f32;
        }
    }

    /// Measured joint angles q, rad.
    pub fn q(&self) -> [f64; 7] {
        self.joints(at::Q)
    }

    /// Sets q (a server's side; the tests).
    pub fn set_q(&mut self, q: &[f64; 7]) {
        self.set_joints(at::Q, q)
    }

    /// Measured joint velocities q̇, rad/s.
    pub fn dq(&self) -> [f64; 7] {
        self.joints(at::DQ)
    }

    /// Measured link-side joint torques τ_J, N·m.
    pub fn tau_j(&self) -> [f64; 7] {
        self.joints(at::TAU_J)
    }

    /// The commanded torques the robot reports (gravity excluded), N·m.
    pub fn tau_j_d(&self) -> [f64; 7] {
        self.joints(at::TAU_J_D)
    }

    /// The measured torques' derivative, N·m/s.
    pub fn dtau_j(&self) -> [f64; 7] {
        self.joints(at::DTAU_J)
    }

    /// The robot mode.
    pub fn mode(&self) -> RobotMode {
        RobotMode::from_u8(self.robot_mode)
    }

    /// The first error set, by name.
    pub fn first_error(&self) -> Option<&'static str> {
        first_set(self.errors)
    }

    /// The first reflex reason set, by name.
    pub fn first_reflex_reason(&self) -> Option<&'static str> {
        first_set(self.reflex_reason)
    }

    /// Whether external torque control runs (a motion in `Move` mode with
    /// the external controller).
    pub fn torque_controlled(&self) -> bool {
        self.mode() == RobotMode::Move && self.controller_mode == STATE_CONTROLLER_EXTERNAL
    }
}

fn first_set(mask: u64) -> Option<&'static str> {
    (0..ERROR_COUNT)
        .find(|&i| mask & (1 << i) != 0)
        .map(|i| ERROR_NAMES[i])
}

/// The controller's `RobotCommand` of one cycle: the motion generator's
/// part (unused in pure torque control: zeros) and the torque.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RobotCommand {
    /// The `message_id` of the State this command answers.
    pub message_id: u64,
    /// Commanded joint angles (motion generator).
    pub q_c: [f64; 7],
    /// Commanded joint velocities (motion generator).
    pub dq_c: [f64; 7],
    /// Commanded pose (motion generator).
    pub o_t_ee_c: [f64; 16],
    /// Commanded Cartesian velocity (motion generator).
    pub o_dp_ee_c: [f64; 6],
    /// Commanded elbow (motion generator).
    pub elbow_c: [f64; 2],
    /// Whether `elbow_c` is to be used.
    pub valid_elbow: bool,
    /// The motion generator's last command.
    pub motion_generation_finished: bool,
    /// The desired joint torques, gravity excluded (the robot adds it), N·m.
    pub tau_j_d: [f64; 7],
    /// The torque controller's last command (ends the motion).
    pub torque_command_finished: bool,
}

impl RobotCommand {
    /// A torque command answering `message_id`.
    pub fn torque(message_id: u64, tau_j_d: [f64; 7], finished: bool) -> RobotCommand {
        RobotCommand {
            message_id,
            q_c: [0.0; 7],
            dq_c: [0.0; 7],
            o_t_ee_c: [0.0; 16],
            o_dp_ee_c: [0.0; 6],
            elbow_c: [0.0; 2],
            valid_elbow: false,
            motion_generation_finished: false,
            tau_j_d,
            torque_command_finished: finished,
        }
    }

    /// Encodes the command into `out`.
    pub fn encode(&self, out: &mut [u8; COMMAND_LEN]) {
        out[0..8].copy_from_slice(&self.message_id.to_le_bytes());
        let mut at = 8;
        let blocks: [&[f64]; 5] = [
            &self.q_c,
            &self.dq_c,
            &self.o_t_ee_c,
            &self.o_dp_ee_c,
            &self.elbow_c,
        ];
        for block in blocks {
            for x in block {
                out[at..at + 8].copy_from_slice(&x.to_le_bytes());
                at += 8;
            }
        }
        out[at] = u8::from(self.valid_elbow);
        out[at + 1] = u8::from(self.motion_generation_finished);
        at += 2;
        for x in &self.tau_j_d {
            out[at..at + 8].copy_from_slice(&x.to_le_bytes());
            at += 8;
        }
        out[at] = u8::from(self.torque_command_finished);
    }

    /// Decodes one datagram (exactly [`COMMAND_LEN`] bytes).
    pub fn decode(b: &[u8]) -> Result<RobotCommand, WireError> {
        if b.len() != COMMAND_LEN {
            return Err(WireError::WrongSize {
                what: "RobotCommand",
                expected: COMMAND_LEN,
                got: b.len(),
            });
        }
        let m = 8 + MOTION_LEN;
        Ok(RobotCommand {
            message_id: u64_at(b, 0),
            q_c: f64s(b, 8),
            dq_c: f64s(b, 64),
            o_t_ee_c: f64s(b, 120),
            o_dp_ee_c: f64s(b, 248),
            elbow_c: f64s(b, 296),
            valid_elbow: b[312] != 0,
            motion_generation_finished: b[313] != 0,
            tau_j_d: f64s(b, m),
            torque_command_finished: b[m + 56] != 0,
        })
    }
}
