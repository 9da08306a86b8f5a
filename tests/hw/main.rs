//! The robot link: wire protocol, deadlines, the real-time session and the UDP robot.
//!
//! One test binary per area, so that CI links a few binaries rather than
//! one per file; each module is the file that used to be its own binary.

#[path = "../common/run_from_root.rs"]
mod run_from_root;

// Its sessions and silences wait on the clock: 8 at a time (10.6 s with 2).
#[path = "../common/waiting_tests.rs"]
mod waiting_tests;
const WAITING_TEST_THREADS: &str = "8";

#[path = "../common/fake_fci.rs"]
mod fake_fci;
mod hw_arm_plant;
mod hw_deadline;
mod hw_franka_link;
mod hw_franka_wire;
mod hw_protocol;
mod hw_realtime;
mod hw_reference_start;
mod hw_session;
mod hw_session_safety;
mod hw_udp;

// The unit tests of the library, one module per source file (moved out of
// src/ so that `cargo test` compiles the crate once).
mod unit_hw_deadline;
mod unit_hw_franka_link;
mod unit_hw_safety;
