//! Identification (issue 25): the regressor against the chain kernels and
//! Pinocchio, the base parameters, and the estimates from simulated data.
//!
//! One test binary for the area; each module is one concern.

#[path = "../common/run_from_root.rs"]
mod run_from_root;

mod arms;
mod base;
mod closed_loop;
mod consistent;
mod estimate;
mod fit;
mod regressor;

// The unit tests of the library, one module per source file (moved out of
// src/ so that `cargo test` compiles the crate once).
mod unit_identify_base;
mod unit_identify_consistent;
mod unit_identify_excite;
mod unit_identify_signal;
