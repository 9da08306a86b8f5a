//! Building a solver by the name users type, and the checks every solver's
//! constructor shares.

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

/// An error unless P is square n × n and finite, Ω is n_rows × n and finite,
/// and the row groups (if any) partition `0..n_rows`.
pub fn check_qp_data(data: &QpData) -> Result<(), QpError> {
    let n = data.hessian.nrows();
    if data.hessian.ncols() != n {
        return Err(QpError::Dimension(format!(
            "P is {}×{}",
            n,
            data.hessian.ncols()
        )));
    }
    if data.constraints.ncols() != n {
        return Err(QpError::Dimension(format!(
            "Ω has {} columns, P is {n}×{n}",
            data.constraints.ncols()
        )));
    }
    let finite = |m: &faer::Mat<f64>| {
        (0..m.ncols()).all(|c| m.col_as_slice(c).iter().all(|v| v.is_finite()))
    };
    if !finite(&data.hessian) || !finite(&data.constraints) {
        return Err(QpError::Dimension("P or Ω holds a non-finite entry".into()));
    }
    if !data.row_groups.is_empty() {
        let mut seen = vec![false; data.n_rows()];
        for (g, group) in data.row_groups.iter().enumerate() {
            for &r in &group.rows {
                if r >= seen.len() || seen[r] {
                    return Err(QpError::Dimension(format!(
                        "row group {g} holds row {r} twice or out of range"
                    )));
                }
                seen[r] = true;
            }
        }
        if let Some(r) = seen.iter().position(|s| !s) {
            return Err(QpError::Dimension(format!("row {r} is in no row group")));
        }
    }
    Ok(())
}
