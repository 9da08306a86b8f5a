//! puma-mpc: predictive computed-torque control of a six-joint PUMA 560.
//!
//! The library holds everything; the `puma-mpc` binary only parses arguments
//! and reports errors. One sample of the control loop flows
//! `reference` → `control` (Kalman filter, MPC outer loop solving a QP through
//! `qp`, computed-torque inner loop using a `robot` model) → the plant
//! (`sim`) or a real robot (`hw`).

#![warn(missing_docs)]

pub mod config;
pub mod control;
pub mod experiments;
pub mod hw;
pub mod identify;
pub mod io;
pub mod plot;
pub mod qp;
pub mod reference;
pub mod robot;
pub mod sim;
