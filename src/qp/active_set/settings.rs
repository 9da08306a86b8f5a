//! The solver's settings and their check, below both the solver (`mod.rs`)
//! and the per-part iteration (`component`), which read them: kept apart so
//! that `component` need not import its parent.

use crate::qp::QpError;

/// Settings of [`ActiveSetSolver`](super::ActiveSetSolver).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ActiveSetSettings {
    /// Iterations (rows added or dropped) allowed per part and solve before
    /// [`QpStatus::IterationLimit`](crate::qp::QpStatus::IterationLimit).
    pub max_iterations: usize,
    /// A row counts as violated when `Ω_r θ − ω_r` exceeds this (absolute,
    /// in the row's units: radians for the MPC's output rows).
    pub primal_tol: f64,
    /// A row whose normal keeps less than this fraction of its length (in the
    /// P⁻¹ metric) outside the span of the active normals is treated as
    /// linearly dependent on them.
    pub dependency_tol: f64,
    /// Split the QP into independent parts when its structure allows (false:
    /// always solve it coupled, for comparison).
    pub split: bool,
    /// Givens updates of a part's factor after which a warm start rebuilds
    /// it from J₀ (re-adding the active rows), bounding accumulated rounding
    /// over an unbounded run.
    pub refresh_interval: usize,
}

impl Default for ActiveSetSettings {
    fn default() -> Self {
        ActiveSetSettings {
            max_iterations: 1000,
            primal_tol: 1e-9,
            dependency_tol: 1e-10,
            split: true,
            refresh_interval: 100_000,
        }
    }
}

/// An error naming the first setting out of range.
pub(super) fn validate_settings(s: &ActiveSetSettings) -> Result<(), QpError> {
    if s.max_iterations == 0 {
        return Err(QpError::Settings(
            "max_iterations must be at least 1".into(),
        ));
    }
    if s.refresh_interval == 0 {
        return Err(QpError::Settings(
            "refresh_interval must be at least 1".into(),
        ));
    }
    if !(s.primal_tol >= 0.0 && s.primal_tol.is_finite()) {
        return Err(QpError::Settings(format!(
            "primal_tol must be finite and ≥ 0, got {}",
            s.primal_tol
        )));
    }
    if !(s.dependency_tol > 0.0 && s.dependency_tol < 1.0) {
        return Err(QpError::Settings(format!(
            "dependency_tol must lie in (0, 1), got {}",
            s.dependency_tol
        )));
    }
    Ok(())
}
