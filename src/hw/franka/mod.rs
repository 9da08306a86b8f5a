//! The Franka (FR3, Panda) as a robot of `run-hw`: a pure-Rust client of
//! the Franka Control Interface, protocol version 10 (libfranka ≥ 0.18),
//! behind the same [`crate::hw::Robot`] trait as the UDP link, selected by
//! `run-hw --robot franka://HOST` (docs/franka.md).
//!
//! | file | owns |
//! |---|---|
//! | `wire.rs` | the FCI's messages byte for byte: the command channel's requests and responses, `RobotState`, `RobotCommand`, the robot's error names; no I/O |
//! | `link.rs` | `FrankaRobot`: the handshake, the motion, gravity, the torque-rate limit and effort clamp, lost cycles, the robot's errors as one-line reasons |

pub mod link;
pub mod wire;

pub use link::{FrankaReport, FrankaRobot, FrankaSettings};
