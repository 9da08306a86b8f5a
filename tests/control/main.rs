//! The controller and the closed loop through the library: MPC, estimators, torque limits, robustness and the studies.
//!
//! One test binary per area, so that CI links a few binaries rather than
//! one per file; each module is the file that used to be its own binary.

#[path = "../common/run_from_root.rs"]
mod run_from_root;

mod closed_loop;
mod input_delay;
mod mpc_closed_loop;
mod mpc_controller;
mod mpc_output_search;
mod mpc_reference_qp;
mod raw_estimator;
mod robustness;
mod soft_exactness;
mod studies;
mod torque_limits;

// The unit tests of the library, one module per source file (moved out of
// src/ so that `cargo test` compiles the crate once).
mod unit_control_computed_torque;
mod unit_control_constraints;
mod unit_control_discretise;
mod unit_control_joint_search;
mod unit_control_kalman;
mod unit_control_model;
mod unit_control_outer_loops;
mod unit_control_prediction;
mod unit_control_riccati;
mod unit_control_torque;
mod unit_experiments_grid;
mod unit_experiments_in_memory;
mod unit_experiments_machine;
mod unit_experiments_scenarios;
mod unit_experiments_study;
mod unit_experiments_study_table;
mod unit_experiments_tune;
mod unit_reference;
mod unit_reference_filter;
mod unit_reference_trajectory;
mod unit_sim_closed_loop;
mod unit_sim_friction;
mod unit_sim_plant;
mod unit_sim_record;
