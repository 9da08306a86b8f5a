//! The QP solvers against the reference QPs, random QPs and a closed-loop sequence.
//!
//! One test binary per area, so that CI links a few binaries rather than
//! one per file; each module is the file that used to be its own binary.

#[path = "../common/run_from_root.rs"]
mod run_from_root;

#[path = "../common/closed_loop.rs"]
mod closed_loop;
#[path = "../common/mod.rs"]
mod common;
#[path = "../common/parallel.rs"]
mod parallel;

mod qp_active_set;
mod qp_clarabel_cost_scale;
mod qp_closed_loop;
// The OSQP back end (cargo feature `osqp`, on by default).
#[cfg(feature = "osqp")]
mod qp_osqp;
mod qp_update_rows;

// The unit tests of the library, one module per source file (moved out of
// src/ so that `cargo test` compiles the crate once).
mod unit_experiments_bench_qp_judge;
mod unit_experiments_bench_qp_plan;
mod unit_experiments_bench_qp_replay;
mod unit_experiments_bench_qp_report;
mod unit_qp;
mod unit_qp_active_set_component;
mod unit_qp_active_set_dense;
mod unit_qp_active_set_structure;
mod unit_qp_row_search;
