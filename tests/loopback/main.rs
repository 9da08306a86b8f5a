//! `run-hw` against `serve-sim` over UDP loopback, through the binaries:
//! the PUMA over protocol v1, a Panda over v2, and the served robot's own
//! books.
//!
//! Apart from the other CLI tests: these run real-time loops at 1 kHz, so
//! they share the machine only with each other, not with the studies and
//! tunes that keep both cores busy.

#[path = "../served/mod.rs"]
mod served;

mod cli_run_hw;
mod cli_serve_sim;
mod n_joints;
