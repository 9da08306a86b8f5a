//! Building a solver by the name users type. (The checks every solver's
//! constructor shares, [`check_qp_data`](super::check_qp_data), live in the
//! parent module beside [`QpData`], so that the solvers this file builds do
//! not import it back.)

use super::active_set::{ActiveSetSettings, ActiveSetSolver};
use super::clarabel::{ClarabelSettings, ClarabelSolver};
use super::{QpData, QpError, QpSolver, SolverKind};

/// Settings common to every solver of [`build_solver`]; each solver maps
/// them onto its own (see the solver's settings type for the mapping).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct QpSettings {
    /// Iteration limit (the solver's own notion of an iteration; active set:
    /// rows added or dropped, per independent part).
    pub max_iterations: usize,
    /// Optimality/feasibility tolerance (Clarabel: its gap and feasibility
    /// tolerances; active set: the primal tolerance on `Ω_rθ − ω_r`; OSQP:
    /// its absolute and relative tolerances).
    pub tolerance: f64,
}

impl Default for QpSettings {
    fn default() -> Self {
        Self {
            max_iterations: 1000,
            tolerance: 1e-9,
        }
    }
}

/// Sets up the solver `kind` for `data`.
///
/// `osqp` gives [`QpError::NotBuilt`] unless the crate is built with the
/// cargo feature `osqp`.
pub fn build_solver(
    kind: SolverKind,
    data: &QpData,
    settings: &QpSettings,
) -> Result<Box<dyn QpSolver>, QpError> {
    match kind {
        SolverKind::ActiveSet => {
            let s = ActiveSetSettings {
                max_iterations: settings.max_iterations,
                primal_tol: settings.tolerance,
                ..ActiveSetSettings::default()
            };
            Ok(Box::new(ActiveSetSolver::new(data, s)?))
        }
        SolverKind::Clarabel => {
            let s = ClarabelSettings {
                tolerance: settings.tolerance,
                max_iterations: u32::try_from(settings.max_iterations).unwrap_or(u32::MAX),
                ..ClarabelSettings::default()
            };
            Ok(Box::new(ClarabelSolver::new(data, &s)?))
        }
        #[cfg(feature = "osqp")]
        SolverKind::Osqp => {
            let s = super::osqp::OsqpSettings {
                eps_abs: settings.tolerance,
                eps_rel: settings.tolerance,
                ..super::osqp::OsqpSettings::default()
            };
            Ok(Box::new(super::osqp::OsqpSolver::new(data, s)?))
        }
        #[cfg(not(feature = "osqp"))]
        SolverKind::Osqp => Err(QpError::NotBuilt("osqp")),
    }
}
