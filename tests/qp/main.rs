//! The QP solvers against the reference QPs, random QPs and a closed-loop sequence.
//!
//! One test binary per area, so that CI links a few binaries rather than
//! one per file; each module is the file that used to be its own binary.

#[path = "../common/closed_loop.rs"]
mod closed_loop;
#[path = "../common/mod.rs"]
mod common;

mod qp_active_set;
mod qp_clarabel_cost_scale;
mod qp_closed_loop;
// The OSQP back end (cargo feature `osqp`, on by default).
#[cfg(feature = "osqp")]
mod qp_osqp;
mod qp_update_rows;
