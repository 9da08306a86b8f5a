//! Clarabel (interior point) behind [`QpSolver`]: the reference solver.
//!
//! Set up once per [`QpData`] (P's upper triangle and Ω as CSC, equilibrated
//! and symbolically factored once); per sample only q and ω are overwritten
//! with Clarabel's data-update calls, which needs presolve off. Clarabel
//! takes all of ω, so the right-hand side is [`ConstraintRhs::fill`]ed into a
//! buffer allocated at set-up. An interior-point method has no useful warm
//! start; `warm_start` is ignored. Clarabel itself allocates inside its solve:
//! this back end is a reference, not the real-time path.
//!
//! Per-sample rows ([`QpSolver::update_rows`]) are written into Clarabel's
//! copy of Ω through its partial data update, allocation-free, as long as
//! every non-zero of the new rows is in the sparsity pattern of set-up (an
//! interior-point method refactors its KKT system every iteration anyway, so
//! only the pattern matters). A new row with a non-zero outside that pattern
//! makes the solver rebuild itself with the merged pattern (allocating, once
//! per such change; the merged pattern is kept). Clarabel's equilibration
//! stays the one of set-up: valid for any rows, merely less tuned to new ones.
//!
//! Clarabel scales the cost by the data it is set up with, q included, and
//! keeps that scale through data updates. Set up with q = 0, the soft output
//! constraints' exact penalty (ρ₁ ≈ 5e9 at h = 1 ms, where a move reaches
//! the first predicted error only through h²/2) left the cost scaled for a
//! q six orders of magnitude smaller, and every solve ended at its first
//! iteration (dual infeasible). So the solver is set up again, with the
//! sample's q and ω, whenever q's scale moves away from the one it was set
//! up for by more than [`COST_SCALE_RANGE`] (at the first solve, and then
//! only if the penalty or the tracking term changes by that much).

use std::time::Instant;

use ::clarabel::algebra::CscMatrix;
use ::clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use faer::MatRef;

use super::{
    check_qp_data, check_row_update, ConstraintRhs, QpData, QpError, QpInfo, QpSolver, QpStatus,
};

/// How far (a factor either way) the scale of the cost, max(‖q‖∞, ‖P‖∞),
/// may move from the one Clarabel was set up for before it is set up again.
/// Clarabel solved the exported h = 1 ms QPs with the cost scale of set-up
/// anywhere within 1e4 either way of the sample's (1e-4 … 1e4, tried on the
/// soft-constrained p = 10 export); 1e3 keeps a decade of margin.
pub const COST_SCALE_RANGE: f64 = 1e3;

/// Settings of [`ClarabelSolver`].
#[derive(Clone, Debug, PartialEq)]
pub struct ClarabelSettings {
    /// Clarabel's `tol_gap_abs`, `tol_gap_rel` and `tol_feas` (the reference
    /// QPs were solved at 1e-10).
    pub tolerance: f64,
    /// Clarabel's `max_iter`.
    pub max_iterations: u32,
    /// A row counts as active when its primal slack `ω_r − Ω_rθ` is at most
    /// `active_tolerance · (1 + |ω_r|)` and below its multiplier. An interior
    /// point never reaches exact complementarity, so rows that are nearly
    /// active (degenerate: the predicted error touching its bound
    /// tangentially) are ambiguous to within this tolerance.
    pub active_tolerance: f64,
}

impl Default for ClarabelSettings {
    fn default() -> Self {
        Self {
            tolerance: 1e-10,
            max_iterations: 200,
            active_tolerance: 1e-7,
        }
    }
}

/// Clarabel set up for one [`QpData`].
pub struct ClarabelSolver {
    solver: DefaultSolver<f64>,
    /// P's upper triangle and Ω as handed to Clarabel (unscaled), kept for
    /// row updates and for a rebuild when Ω's pattern must grow.
    p: CscMatrix<f64>,
    a: CscMatrix<f64>,
    settings: DefaultSettings<f64>,
    /// Indices into Ω's non-zeros changed by a row update, and their new
    /// values (capacity: all non-zeros).
    changed: Vec<usize>,
    changed_values: Vec<f64>,
    q: Vec<f64>,
    omega: Vec<f64>,
    active: Vec<usize>,
    multipliers: Vec<f64>,
    active_tolerance: f64,
    /// ‖P‖∞ (constant), and the cost scale Clarabel was last set up for
    /// (module doc).
    p_scale: f64,
    cost_scale: f64,
}

impl ClarabelSolver {
    /// Sets Clarabel up for `data` (q = 0, ω = 0 until the first solve).
    pub fn new(data: &QpData, settings: &ClarabelSettings) -> Result<Self, QpError> {
        check_qp_data(data)?;
        let (n, n_rows) = (data.n_var(), data.n_rows());
        // Upper triangle of P, column by column.
        let (mut colptr, mut rowval, mut nzval) = (vec![0], Vec::new(), Vec::new());
        for c in 0..n {
            for r in 0..=c {
                let v = data.hessian[(r, c)];
                if v != 0.0 {
                    rowval.push(r);
                    nzval.push(v);
                }
            }
            colptr.push(rowval.len());
        }
        let p = CscMatrix::new(n, n, colptr, rowval, nzval);
        let (mut colptr, mut rowval, mut nzval) = (vec![0], Vec::new(), Vec::new());
        for c in 0..n {
            for (r, &v) in data.constraints.col_as_slice(c).iter().enumerate() {
                if v != 0.0 {
                    rowval.push(r);
                    nzval.push(v);
                }
            }
            colptr.push(rowval.len());
        }
        let a = CscMatrix::new(n_rows, n, colptr, rowval, nzval);
        let tol = settings.tolerance;
        let s: DefaultSettings<f64> = DefaultSettingsBuilder::default()
            .verbose(false)
            .presolve_enable(false)
            .tol_gap_abs(tol)
            .tol_gap_rel(tol)
            .tol_feas(tol)
            .max_iter(settings.max_iterations)
            .build()
            .map_err(|e| QpError::Backend(e.to_string()))?;
        let solver = Self::clarabel(&p, &a, &vec![0.0; n], &vec![0.0; n_rows], &s)?;
        let p_scale = p.nzval.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let nnz = a.nzval.len();
        Ok(Self {
            solver,
            p,
            a,
            settings: s,
            changed: Vec::with_capacity(nnz),
            changed_values: Vec::with_capacity(nnz),
            q: vec![0.0; n],
            omega: vec![0.0; n_rows],
            active: Vec::with_capacity(n_rows),
            multipliers: Vec::with_capacity(n_rows),
            active_tolerance: settings.active_tolerance,
            p_scale,
            cost_scale: p_scale,
        })
    }

    fn clarabel(
        p: &CscMatrix<f64>,
        a: &CscMatrix<f64>,
        q: &[f64],
        b: &[f64],
        s: &DefaultSettings<f64>,
    ) -> Result<DefaultSolver<f64>, QpError> {
        let cones = [SupportedConeT::NonnegativeConeT(a.m)];
        DefaultSolver::new(p, q, a, b, &cones, s.clone())
            .map_err(|e| QpError::Backend(e.to_string()))
    }

    /// Sets Clarabel up again for the current q and ω when the cost's scale
    /// has left [`COST_SCALE_RANGE`] of the one it was set up for.
    fn rescale_if_needed(&mut self) -> Result<(), QpError> {
        let scale = self
            .q
            .iter()
            .fold(self.p_scale, |m, v| m.max(v.abs()))
            .max(f64::MIN_POSITIVE);
        let ratio = scale / self.cost_scale;
        if (1.0 / COST_SCALE_RANGE..=COST_SCALE_RANGE).contains(&ratio) {
            return Ok(());
        }
        self.solver = Self::clarabel(&self.p, &self.a, &self.q, &self.omega, &self.settings)?;
        self.cost_scale = scale;
        Ok(())
    }

    /// Ω with rows `first..first + rows.nrows()` replaced by the non-zeros
    /// of `rows`: a new pattern.
    fn merged_pattern(&self, first: usize, rows: MatRef<'_, f64>) -> CscMatrix<f64> {
        let end = first + rows.nrows();
        let a = &self.a;
        let (mut colptr, mut rowval, mut nzval) = (vec![0], Vec::new(), Vec::new());
        for c in 0..a.n {
            let col = a.colptr[c]..a.colptr[c + 1];
            for k in col.clone().filter(|&k| a.rowval[k] < first) {
                rowval.push(a.rowval[k]);
                nzval.push(a.nzval[k]);
            }
            for r in 0..rows.nrows() {
                if rows[(r, c)] != 0.0 {
                    rowval.push(first + r);
                    nzval.push(rows[(r, c)]);
                }
            }
            for k in col.filter(|&k| a.rowval[k] >= end) {
                rowval.push(a.rowval[k]);
                nzval.push(a.nzval[k]);
            }
            colptr.push(rowval.len());
        }
        CscMatrix::new(a.m, a.n, colptr, rowval, nzval)
    }

    /// Entries in Clarabel's sparsity pattern of Ω: the non-zeros of set-up,
    /// grown when a row update needed more (and the solver was rebuilt).
    pub fn pattern_nnz(&self) -> usize {
        self.a.nzval.len()
    }
}

fn status_of(s: SolverStatus) -> QpStatus {
    match s {
        SolverStatus::Solved => QpStatus::Optimal,
        SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
            QpStatus::Infeasible
        }
        SolverStatus::MaxIterations | SolverStatus::MaxTime => QpStatus::IterationLimit,
        // Reduced accuracy is not the tolerance asked for; P is positive
        // definite, so dual infeasibility is a numerical failure too.
        _ => QpStatus::Numerical,
    }
}

impl QpSolver for ClarabelSolver {
    fn name(&self) -> &'static str {
        "clarabel"
    }

    fn solve(
        &mut self,
        q: &[f64],
        rhs: &dyn ConstraintRhs,
        _warm_start: bool,
        theta: &mut [f64],
    ) -> QpInfo {
        let t0 = Instant::now();
        rhs.fill(&mut self.omega);
        self.q.copy_from_slice(q);
        self.active.clear();
        self.multipliers.clear();
        let finite = q.iter().chain(&self.omega).all(|v| v.is_finite());
        let updated = if finite {
            self.rescale_if_needed()
                .and_then(|()| {
                    self.solver
                        .update_q(&self.q)
                        .and_then(|()| self.solver.update_b(&self.omega))
                        .map_err(|e| QpError::Backend(e.to_string()))
                })
                .is_ok()
        } else {
            false
        };
        if !updated {
            theta.fill(f64::NAN);
            return QpInfo {
                status: QpStatus::Numerical,
                iterations: 0,
                n_active: 0,
                solve_time: t0.elapsed(),
            };
        }
        self.solver.solve();
        let sol = &self.solver.solution;
        theta.copy_from_slice(&sol.x);
        let status = status_of(sol.status);
        if status == QpStatus::Optimal {
            for (r, (&z, &s)) in sol.z.iter().zip(&sol.s).enumerate() {
                if z > s && s <= self.active_tolerance * (1.0 + self.omega[r].abs()) {
                    self.active.push(r);
                    self.multipliers.push(z);
                }
            }
        }
        QpInfo {
            status,
            iterations: sol.iterations as usize,
            n_active: self.active.len(),
            solve_time: t0.elapsed(),
        }
    }

    fn active_rows(&self) -> &[usize] {
        &self.active
    }

    fn active_multipliers(&self) -> &[f64] {
        &self.multipliers
    }

    fn update_rows(&mut self, first_row: usize, rows: MatRef<'_, f64>) -> Result<(), QpError> {
        check_row_update(self.a.m, self.a.n, first_row, rows)?;
        self.changed.clear();
        self.changed_values.clear();
        let a = &mut self.a;
        let mut fits = true;
        'cols: for c in 0..a.n {
            let (lo, hi) = (a.colptr[c], a.colptr[c + 1]);
            // The stored entries of this column inside the block, ascending.
            let mut k = lo + a.rowval[lo..hi].partition_point(|&r| r < first_row);
            for r in 0..rows.nrows() {
                let v = rows[(r, c)];
                if k < hi && a.rowval[k] == first_row + r {
                    self.changed.push(k);
                    self.changed_values.push(v);
                    k += 1;
                } else if v != 0.0 {
                    fits = false;
                    break 'cols;
                }
            }
        }
        if fits {
            for (&k, &v) in self.changed.iter().zip(&self.changed_values) {
                self.a.nzval[k] = v;
            }
            self.solver
                .update_A(&std::iter::zip(
                    self.changed.iter(),
                    self.changed_values.iter(),
                ))
                .map_err(|e| QpError::Backend(e.to_string()))
        } else {
            let merged = self.merged_pattern(first_row, rows);
            self.solver = Self::clarabel(&self.p, &merged, &self.q, &self.omega, &self.settings)?;
            let nnz = merged.nzval.len();
            self.changed = Vec::with_capacity(nnz);
            self.changed_values = Vec::with_capacity(nnz);
            self.a = merged;
            Ok(())
        }
    }
}
