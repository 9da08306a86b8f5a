//! The controller's error type, below every module that returns it.
//!
//! [`MpcError`] is what set-up and per-sample checks of the prediction, the
//! constraints, the torque rows, the Kalman filter and the MPC step return.
//! It lives here, and not in `mpc.rs`, so that those modules and `mpc.rs`
//! (which uses all of them) do not import each other: this file depends only
//! on the leaf error types of the discretisation, the Riccati solver and the
//! QP layer. `control::MpcError` and `control::mpc::MpcError` re-export it.

use super::discretise::DiscretiseError;
use super::riccati::RiccatiError;
use crate::qp::QpError;

/// Errors of the predictive controller: bad tuning or constraints at set-up,
/// bad measurements or previews per sample.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum MpcError {
    /// A tuning value is out of range.
    #[error("MPC tuning: {0}")]
    Tuning(String),
    /// A bound is unusable.
    #[error("MPC constraints: {0}")]
    Constraint(String),
    /// The QP solver could not be set up.
    #[error(transparent)]
    Qp(#[from] QpError),
    /// The model could not be discretised.
    #[error(transparent)]
    Discretise(#[from] DiscretiseError),
    /// The Kalman filter's Riccati equation failed.
    #[error(transparent)]
    Riccati(#[from] RiccatiError),
    /// A reference preview of the wrong length.
    #[error("reference preview has {got} values, the horizon needs np = {expected}")]
    PreviewLength {
        /// np (n for a held target).
        expected: usize,
        /// What was given.
        got: usize,
    },
    /// A per-sample input with a number of joints other than the model's.
    #[error("the {what} has {got} joints; the controller's model has {expected}")]
    JointCount {
        /// The input.
        what: &'static str,
        /// The model's n.
        expected: usize,
        /// What was given.
        got: usize,
    },
    /// NaN or infinity in a per-sample input (named).
    #[error("non-finite value in the {0}")]
    NonFinite(&'static str),
    /// The measured-state mode needs ė: use [`MpcController::step_with_rate`](super::MpcController::step_with_rate).
    #[error("state estimation is `measured`: the step needs the error rate too")]
    RateRequired,
    /// Torque limits need the inner loop's model at construction.
    #[error("torque limits need the controller's arm model: build with MpcController::with_torque_model")]
    TorqueModelRequired,
    /// A controller with torque limits needs the measured angles and the
    /// reference ahead: use [`MpcController::step_with_torque`](super::MpcController::step_with_torque).
    #[error("the controller has torque limits: the step needs the measured angles and the reference ahead")]
    TorqueInputRequired,
    /// A torque-aware step was given no reference point.
    #[error("the reference ahead of a torque-aware step is empty")]
    EmptyReference,
}
