//! The arm models: dynamics against the toolbox and Pinocchio fixtures, their properties, and URDF arms.
//!
//! One test binary per area, so that CI links a few binaries rather than
//! one per file; each module is the file that used to be its own binary.

#[path = "../common/run_from_root.rs"]
mod run_from_root;

mod dynamics_properties;
mod dynamics_reference;
mod urdf;

// The unit tests of the library, one module per source file (moved out of
// src/ so that `cargo test` compiles the crate once).
mod unit_robot_chain_kernels;
mod unit_robot_joint_vector;
