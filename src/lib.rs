//! puma-mpc: predictive computed-torque control of the PUMA 560 and of any
//! serial arm.
//!
//! The library holds everything; the `puma-mpc` binary only parses arguments
//! and reports errors. One sample of the control loop flows
//! `reference` → `control` (Kalman filter, MPC outer loop solving a QP through
//! `qp`, computed-torque inner loop using a `robot` model) → the plant
//! (`sim`) or a real robot (`hw`). `assembly` turns a configuration into
//! those parts; `experiments` and `hw` drive them.

#![warn(missing_docs)]

pub mod assembly;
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
pub mod signals;
pub mod sim;
