//! The robot link: the UDP wire protocol, the `Robot` trait and its
//! implementations (the UDP link, the Franka Control Interface), the
//! virtual robot behind the protocol, and the real-time control loop with
//! its safety monitor.
//!
//! | file | owns |
//! |---|---|
//! | `protocol.rs` | the wire format: encode/decode, validation, no I/O |
//! | `link.rs` | the `Robot` trait, link errors, the controller's counters |
//! | `udp.rs` | `UdpRobot`: the protocol over a UDP socket |
//! | `franka/` | `FrankaRobot`: a Franka over the Franka Control Interface (docs/franka.md) |
//! | `session.rs` | the robot's side of a session, clock- and socket-free |
//! | `arm_plant.rs` | the PUMA 560 (any `Arm`) as the virtual robot's plant |
//! | `plant.rs` | what the virtual robot needs of a plant |
//! | `period.rs` | `TimingRow`: what one answered period leaves, below the loop and its judge |
//! | `realtime.rs` | the `run-hw` loop over the `Robot` trait |
//! | `deadline.rs` | which answers were late: the clock-offset estimate and the robot's STATUS bits |
//! | `run_log.rs` | `run-hw`'s records streamed to their files by a writer thread |
//! | `run_hw.rs` | the `run-hw` driver: config, reference, ControlLoop, outputs |
//! | `safety.rs` | the controller's limits and trip reasons |
//! | `serve_sim.rs` | `serve-sim`: the session on the wall clock and a socket, fault injection |
//! | `sim_robot.rs` | `SimRobot`: the virtual robot in-process, lock-step |
//! | `timing.rs` | `timing.csv` and the deadline statistics |
//! | `sys.rs` | clock, waits, signals, `--rt` (libc) |

pub mod arm_plant;
pub mod deadline;
pub mod franka;
pub mod link;
pub mod period;
pub mod plant;
pub mod protocol;
pub mod realtime;
pub mod run_hw;
pub mod run_log;
pub mod safety;
pub mod serve_sim;
pub mod session;
pub mod sim_robot;
pub mod sys;
pub mod timing;
pub mod udp;

pub use arm_plant::ArmPlant;
pub use link::{LinkCounters, LinkError, Robot, Wait};
pub use plant::{DoubleIntegratorPlant, VirtualPlant};
pub use protocol::{Command, DecodeError, State};
pub use session::{CommandOutcome, RobotCounters, RobotSession, SessionSettings};
pub use sim_robot::SimRobot;
pub use udp::UdpRobot;
