//! Quadratic programs and the solvers that take them.
//!
//! Every solver here takes the same problem form,
//!
//! ```text
//! minimise ½ θᵀPθ + qᵀθ   subject to   Ωθ ≤ ω,
//! ```
//!
//! with P symmetric positive definite. P and Ω are constant for a tuning and are
//! handed over once ([`QpData`], [`QpSolver`] constructors); q and ω change every
//! sample and are handed to [`QpSolver::solve`]. This module knows nothing of the
//! predictive controller: the controller builds a [`QpData`] and, per sample, a
//! linear term and a [`ConstraintRhs`].
//!
//! ω is given through a trait rather than a slice so that a problem with many
//! rows can tell the solver which row is most violated without forming all of ω
//! (see [`ConstraintRhs::most_violated`]); [`DenseRhs`] is the plain case.

use std::fmt;
use std::str::FromStr;
use std::time::Duration;

use faer::{Mat, MatRef};

pub mod active_set;
mod clarabel;
mod factory;
pub mod kkt;
#[cfg(feature = "osqp")]
pub mod osqp;
pub mod row_search;
mod unconstrained;

pub use self::clarabel::{ClarabelSettings, ClarabelSolver};
pub use active_set::{ActiveSetSettings, ActiveSetSolver};
pub use factory::{build_solver, QpSettings};
pub use kkt::{kkt_residuals, KktResiduals};
pub use unconstrained::{max_violation, UnconstrainedSolver};

/// The constant part of a QP: the Hessian P, the constraint matrix Ω, and a
/// partition of Ω's rows into groups.
#[derive(Clone, Debug)]
pub struct QpData {
    /// P (n × n), symmetric positive definite.
    pub hessian: Mat<f64>,
    /// Ω (n_rows × n).
    pub constraints: Mat<f64>,
    /// A partition of `0..n_rows`. A [`ConstraintRhs`] may answer "which row of
    /// group g is most violated" without scanning the group; solvers that
    /// split the problem keep every group whole. `vec![]` means one group of
    /// all rows.
    pub row_groups: Vec<RowGroup>,
}

/// A set of rows of Ω (indices into `0..n_rows`).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RowGroup {
    /// Row indices, ascending.
    pub rows: Vec<usize>,
}

impl QpData {
    /// Number of decision variables n.
    pub fn n_var(&self) -> usize {
        self.hessian.nrows()
    }

    /// Number of constraint rows.
    pub fn n_rows(&self) -> usize {
        self.constraints.nrows()
    }

    /// The row groups, with the "one group of all rows" default made explicit.
    pub fn groups(&self) -> Vec<RowGroup> {
        if self.row_groups.is_empty() {
            vec![RowGroup {
                rows: (0..self.n_rows()).collect(),
            }]
        } else {
            self.row_groups.clone()
        }
    }
}

/// The per-sample right-hand side ω of `Ωθ ≤ ω`.
pub trait ConstraintRhs {
    /// ω_r.
    fn value(&self, row: usize) -> f64;

    /// Writes all of ω into `omega` (length n_rows).
    fn fill(&self, omega: &mut [f64]) {
        for (r, w) in omega.iter_mut().enumerate() {
            *w = self.value(r);
        }
    }

    /// Writes ω of `rows` into `out` (same length): one dynamic call for a
    /// whole row group instead of one per row.
    fn values(&self, rows: &[usize], out: &mut [f64]) {
        for (w, &r) in out.iter_mut().zip(rows) {
            *w = self.value(r);
        }
    }

    /// Writes ω of rows `first + stride·k` into `out[k]`: what the solver
    /// calls for a group of evenly spaced rows (a block's rows of one
    /// joint).
    fn values_strided(&self, first: usize, stride: usize, out: &mut [f64]) {
        for (k, w) in out.iter_mut().enumerate() {
            *w = self.value(first + stride * k);
        }
    }

    /// The row r of group `group` with the largest violation `Ω_r θ − ω_r`, and
    /// that value, found exactly (the same row a full scan would find, up to
    /// rounding and ties). `None` means this right-hand side has no faster
    /// search than a scan, and the solver scans the group itself.
    fn most_violated(&self, group: usize, theta: &[f64]) -> Option<(usize, f64)> {
        let _ = (group, theta);
        None
    }

    /// [`ConstraintRhs::most_violated`] of each of `groups`, written to
    /// `out` (same length): what the solver calls once per search with all
    /// groups of a part. Override it when groups share work for one θ (the
    /// upper and lower bounds of one sequence are found in one pass).
    fn most_violated_in(&self, groups: &[usize], theta: &[f64], out: &mut [Option<(usize, f64)>]) {
        for (o, &g) in out.iter_mut().zip(groups) {
            *o = self.most_violated(g, theta);
        }
    }
}

/// ω given as a plain vector.
#[derive(Clone, Copy, Debug)]
pub struct DenseRhs<'a>(pub &'a [f64]);

impl ConstraintRhs for DenseRhs<'_> {
    fn value(&self, row: usize) -> f64 {
        self.0[row]
    }

    fn fill(&self, omega: &mut [f64]) {
        omega.copy_from_slice(self.0);
    }

    fn values(&self, rows: &[usize], out: &mut [f64]) {
        for (w, &r) in out.iter_mut().zip(rows) {
            *w = self.0[r];
        }
    }

    fn values_strided(&self, first: usize, stride: usize, out: &mut [f64]) {
        if stride == 1 {
            out.copy_from_slice(&self.0[first..first + out.len()]);
        } else if let Some(last) = out.len().checked_sub(1) {
            let rows = &self.0[first..=first + stride * last];
            for (w, &v) in out.iter_mut().zip(rows.iter().step_by(stride)) {
                *w = v;
            }
        }
    }
}

/// How a solve ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum QpStatus {
    /// Solved to the solver's tolerances.
    Optimal,
    /// The constraints admit no point (or the solver proved so).
    Infeasible,
    /// The iteration limit was reached first.
    IterationLimit,
    /// A numerical failure (breakdown of a factorisation, NaN, ...).
    Numerical,
}

impl QpStatus {
    /// A short lower-case name, as written to CSV files.
    pub fn as_str(self) -> &'static str {
        match self {
            QpStatus::Optimal => "optimal",
            QpStatus::Infeasible => "infeasible",
            QpStatus::IterationLimit => "iteration_limit",
            QpStatus::Numerical => "numerical",
        }
    }
}

impl fmt::Display for QpStatus {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// What one solve reports besides the solution.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct QpInfo {
    /// How the solve ended.
    pub status: QpStatus,
    /// Iterations of the solver (its own notion: active-set changes, interior
    /// point iterations, ...).
    pub iterations: usize,
    /// Rows active at the solution.
    pub n_active: usize,
    /// Wall time of the solve alone, measured by the solver.
    pub solve_time: Duration,
}

/// Errors of solver set-up (bad problem data).
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum QpError {
    /// P is not positive definite (Cholesky failed).
    #[error("the QP Hessian is not positive definite")]
    NotPositiveDefinite,
    /// Dimensions of P, Ω or the groups do not agree.
    #[error("QP data dimensions disagree: {0}")]
    Dimension(String),
    /// The solver is not part of this build.
    #[error("QP solver `{0}` is not built in (enable its cargo feature)")]
    NotBuilt(&'static str),
    /// The back end refused the problem.
    #[error("QP solver set-up failed: {0}")]
    Backend(String),
    /// A solver setting is out of its range.
    #[error("invalid QP solver setting: {0}")]
    Settings(String),
}

/// A QP solver set up for one [`QpData`], solving one sample at a time.
///
/// Implementations allocate at construction and never in [`QpSolver::solve`].
pub trait QpSolver: Send {
    /// The name users type (`active-set`, `clarabel`, `osqp`).
    fn name(&self) -> &'static str;

    /// Solves for the linear term `q` (length n) and right-hand side `rhs`,
    /// writing the minimiser into `theta` (length n). With `warm_start`, the
    /// solver starts from what the previous call left (active set, iterate);
    /// without, from scratch.
    fn solve(
        &mut self,
        q: &[f64],
        rhs: &dyn ConstraintRhs,
        warm_start: bool,
        theta: &mut [f64],
    ) -> QpInfo;

    /// Rows of Ω active at the last solution, ascending.
    fn active_rows(&self) -> &[usize];

    /// The multipliers λ ≥ 0 of [`QpSolver::active_rows`], in the same order:
    /// `Pθ + q + Σ λ_r Ω_rᵀ = 0` at the solution.
    fn active_multipliers(&self) -> &[f64];

    /// Overwrites rows `first_row .. first_row + rows.nrows()` of Ω with
    /// `rows` (n columns), for constraints whose matrix changes every sample
    /// (the torque rows of the predictive controller). P, the row groups and
    /// every other row stay as set up. The next [`QpSolver::solve`] sees the
    /// new rows; a warm start stays valid (a solver that keeps a factor of
    /// its active rows refreshes the changed ones).
    ///
    /// A row group's variables must not grow: an entry that was structurally
    /// zero at set-up may become non-zero only if the solver can take it
    /// (Clarabel: it is rebuilt then; see its docs). Solvers that keep Ω
    /// constant return [`QpError::Backend`] (the default).
    fn update_rows(&mut self, first_row: usize, rows: MatRef<'_, f64>) -> Result<(), QpError> {
        let _ = (first_row, rows);
        Err(QpError::Backend(format!(
            "QP solver `{}` does not support per-sample rows",
            self.name()
        )))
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
    let finite =
        |m: &Mat<f64>| (0..m.ncols()).all(|c| m.col_as_slice(c).iter().all(|v| v.is_finite()));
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

/// The shape check of [`check_row_update`] alone: the rows fit Ω
/// (`n_rows × n_var`). For a solver that checks finiteness on its own copy.
pub fn check_row_shape(
    n_rows: usize,
    n_var: usize,
    first_row: usize,
    rows: MatRef<'_, f64>,
) -> Result<(), QpError> {
    if rows.ncols() != n_var {
        return Err(QpError::Dimension(format!(
            "updated rows have {} columns, the QP has {n_var} variables",
            rows.ncols()
        )));
    }
    if first_row
        .checked_add(rows.nrows())
        .is_none_or(|end| end > n_rows)
    {
        return Err(QpError::Dimension(format!(
            "rows {first_row}..{} do not fit in Ω's {n_rows} rows",
            first_row.saturating_add(rows.nrows())
        )));
    }
    Ok(())
}

/// The checks every [`QpSolver::update_rows`] shares: the rows fit Ω
/// (`n_rows × n_var`) and are finite.
pub fn check_row_update(
    n_rows: usize,
    n_var: usize,
    first_row: usize,
    rows: MatRef<'_, f64>,
) -> Result<(), QpError> {
    check_row_shape(n_rows, n_var, first_row, rows)?;
    for c in 0..rows.ncols() {
        for r in 0..rows.nrows() {
            if !rows[(r, c)].is_finite() {
                return Err(QpError::Dimension(format!(
                    "updated row {} holds a non-finite entry in column {c}",
                    first_row + r
                )));
            }
        }
    }
    Ok(())
}

/// The solvers this crate has, by the names users type.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "kebab-case")]
pub enum SolverKind {
    /// The dual active-set solver of this crate (the default).
    #[default]
    ActiveSet,
    /// Clarabel, the interior-point reference solver.
    Clarabel,
    /// OSQP (cargo feature `osqp`).
    Osqp,
}

impl SolverKind {
    /// Every solver name, built in or not.
    pub const ALL: [SolverKind; 3] = [
        SolverKind::ActiveSet,
        SolverKind::Clarabel,
        SolverKind::Osqp,
    ];

    /// The name users type.
    pub fn as_str(self) -> &'static str {
        match self {
            SolverKind::ActiveSet => "active-set",
            SolverKind::Clarabel => "clarabel",
            SolverKind::Osqp => "osqp",
        }
    }

    /// Whether this build has the solver.
    pub fn is_built(self) -> bool {
        self != SolverKind::Osqp || cfg!(feature = "osqp")
    }

    /// The solvers of this build.
    pub fn built_in() -> Vec<SolverKind> {
        Self::ALL.into_iter().filter(|k| k.is_built()).collect()
    }

    /// The solvers `bench-qp` times unless `--solver` names others:
    /// active-set and Clarabel. OSQP, a first-order method asked for 1e-9,
    /// needs thousands of iterations a step (its p = 1500 warm-up alone
    /// takes minutes) and takes no per-sample rows (the torque-aware
    /// step), so it is timed only when named.
    pub fn bench_defaults() -> Vec<SolverKind> {
        vec![SolverKind::ActiveSet, SolverKind::Clarabel]
    }
}

impl fmt::Display for SolverKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// An unknown solver name.
#[derive(Debug, thiserror::Error, PartialEq)]
#[error("unknown QP solver `{0}` (valid: active-set, clarabel, osqp)")]
pub struct UnknownSolver(pub String);

impl FromStr for SolverKind {
    type Err = UnknownSolver;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::ALL
            .into_iter()
            .find(|k| k.as_str() == s)
            .ok_or_else(|| UnknownSolver(s.to_string()))
    }
}
