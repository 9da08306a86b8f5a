//! The controller and the closed loop through the library: MPC, estimators, torque limits, robustness and the studies.
//!
//! One test binary per area, so that CI links a few binaries rather than
//! one per file; each module is the file that used to be its own binary.

mod closed_loop;
mod mpc_closed_loop;
mod mpc_controller;
mod mpc_output_search;
mod mpc_reference_qp;
mod raw_estimator;
mod robustness;
mod soft_exactness;
mod studies;
mod torque_limits;
