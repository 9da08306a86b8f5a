//! `ActiveSetSolver`: a dense dual active-set QP solver of the Goldfarb–Idnani
//! family (the family of Schittkowski's QL, quadprog and DAQP), built for a
//! QP whose P and Ω are constant and whose q and ω change every sample.
//!
//! # What it does once, at construction
//! - Splits the QP into independent parts from its data alone
//!   (module `structure`): variables coupled by P or by a row of Ω, or by a row
//!   group, stay together. With the MPC's diagonal weights the QP falls into
//!   six per-joint QPs of m (+ slack) variables; a QP that does not split is
//!   one part and takes the same code path.
//! - Per part: Cholesky `P = L Lᵀ` and `J₀ = L⁻ᵀ` (small dense kernels,
//!   faster than faer at these sizes: `benches/qp.rs`), and row-major and
//!   column-major copies of its rows of Ω restricted to its variables.
//!
//! # What a solve does
//! Per part, GI's dual iteration (see `component`): start from the
//! unconstrained minimiser (or the warm start), add the most violated row,
//! with partial steps dropping rows whose multiplier would turn negative,
//! until no row is violated by more than [`ActiveSetSettings::primal_tol`].
//! Adding and dropping are Givens updates of `J = L⁻ᵀQ` and R; nothing is
//! refactored and nothing is allocated.
//!
//! - **Warm start.** J and R depend only on the active set, so the part keeps
//!   them from the previous solve. The new (x, λ) on that set is the
//!   equality-constrained minimiser (two triangular solves with R); rows whose
//!   multiplier comes out negative are dropped (one update each) until all are
//!   ≥ 0, which is a valid starting pair for the dual iteration; then GI
//!   continues. An unchanged active set costs O(n·|A|) on top of the
//!   unconstrained move.
//!   Every [`ActiveSetSettings::refresh_interval`] Givens updates the factor
//!   is rebuilt from J₀ by re-adding the active rows, so rounding cannot
//!   accumulate over a long run.
//! - **Row search.** The right-hand side is first asked, once per search and
//!   for all of a part's row groups together
//!   ([`ConstraintRhs::most_violated_in`], so groups can share work), for
//!   each group's most violated row: a group whose maximum is within the
//!   tolerance is done; otherwise the named row
//!   is re-evaluated on the stored row (so all candidates are compared on the
//!   same arithmetic), and scanned instead only if it names an active row.
//!   Groups without that search are scanned, over the stored rows and ω read
//!   once per solve ([`ConstraintRhs::values`]): small groups row by row,
//!   large ones column by column. The entering row is the one with the
//!   largest violation `Ω_r θ − ω_r` over all groups.
//! - **Degeneracy and cycling.** The entering row is the most violated one
//!   above the tolerance, ties to the lowest row (groups in order, rows in
//!   order); the leaving row of a partial step is the first in factor order
//!   attaining the minimum ratio. A violated row whose normal is linearly
//!   dependent on the active ones (‖d₂‖ ≤ [`ActiveSetSettings::dependency_tol`]·‖d‖)
//!   gets GI's dual-only partial steps, which drop active rows until it is
//!   independent, so R never holds dependent columns. Every full step strictly
//!   increases the dual objective, so an active set never repeats across full
//!   steps; only chains of zero-length partial steps could cycle in exact
//!   degeneracy, and [`ActiveSetSettings::max_iterations`] bounds those with
//!   [`QpStatus::IterationLimit`].
//! - **Infeasibility** is detected exactly as GI does: a violated row with
//!   neither a primal direction (z = 0) nor an active row to drop (no r_j > 0)
//!   means the dual is unbounded, [`QpStatus::Infeasible`].

// `pub` (hidden) only for its tests in tests/qp/, outside the crate (so
// that `cargo test` compiles the library once); not part of the API.
#[doc(hidden)]
pub mod component;
// `pub` (hidden) only for its tests in tests/qp/, outside the crate (so
// that `cargo test` compiles the library once); not part of the API.
#[doc(hidden)]
pub mod dense;
mod settings;
// `pub` (hidden) only for its tests in tests/qp/, outside the crate (so
// that `cargo test` compiles the library once); not part of the API.
#[doc(hidden)]
pub mod structure;

use std::time::Instant;

use faer::MatRef;

use crate::qp::{
    check_row_shape, check_row_update, ConstraintRhs, QpData, QpError, QpInfo, QpSolver, QpStatus,
};

use component::Part;
use settings::validate_settings;
pub use settings::ActiveSetSettings;

/// The dual active-set solver (see the module documentation).
#[derive(Clone, Debug)]
pub struct ActiveSetSolver {
    settings: ActiveSetSettings,
    n_var: usize,
    parts: Vec<Part>,
    /// The index of each global row among its part's rows.
    local_row: Vec<u32>,
    active_rows: Vec<usize>,
    active_multipliers: Vec<f64>,
    /// (row, multiplier) of all parts, sorted by row into the two lists above.
    active_pairs: Vec<(usize, f64)>,
    /// Part and local index of every row of Ω, and the part of every
    /// variable (for [`QpSolver::update_rows`]).
    row_place: Vec<(usize, usize)>,
    var_part: Vec<usize>,
    /// The rows of the last [`QpSolver::update_rows`], row-major: read from
    /// the caller's layout once, then checked and copied from here. Sized
    /// by the first update (the controller's, at its set-up), so that later
    /// ones of the same size allocate nothing.
    update_buf: Vec<f64>,
}

impl ActiveSetSolver {
    /// Sets the solver up for `data`: splits it, factors every part's Hessian
    /// block, copies the rows. All workspaces are allocated here.
    pub fn new(data: &QpData, settings: ActiveSetSettings) -> Result<Self, QpError> {
        validate_settings(&settings)?;
        let n = data.n_var();
        let n_rows = data.n_rows();
        validate_data(data)?;
        let groups = data.groups();
        let mut seen = vec![false; n_rows];
        for (g, group) in groups.iter().enumerate() {
            for &r in &group.rows {
                if r >= n_rows || seen[r] {
                    return Err(QpError::Dimension(format!(
                        "row group {g} names row {r}, which is out of range or in another group"
                    )));
                }
                seen[r] = true;
            }
        }
        if let Some(r) = seen.iter().position(|s| !s) {
            return Err(QpError::Dimension(format!("row {r} is in no row group")));
        }

        let specs = structure::partition(&data.hessian, &data.constraints, &groups, settings.split);
        let mut parts = Vec::with_capacity(specs.len());
        let mut row_place = vec![(0, 0); n_rows];
        let mut var_part = vec![0; n];
        for (p, spec) in specs.iter().enumerate() {
            for &v in &spec.vars {
                var_part[v] = p;
            }
            let mut local = 0;
            for &g in &spec.groups {
                for &r in &groups[g].rows {
                    row_place[r] = (p, local);
                    local += 1;
                }
            }
        }
        let mut local_row = vec![u32::MAX; n_rows];
        for spec in specs {
            let nc = spec.vars.len();
            let mut hessian = vec![0.0; nc * nc];
            for (c, &vc) in spec.vars.iter().enumerate() {
                for (r, &vr) in spec.vars.iter().enumerate() {
                    hessian[c * nc + r] = data.hessian[(vr, vc)];
                }
            }
            let mut rows = Vec::new();
            let mut row_global = Vec::new();
            let mut local_groups = Vec::with_capacity(spec.groups.len());
            for &g in &spec.groups {
                let start = row_global.len();
                for &r in &groups[g].rows {
                    rows.extend(spec.vars.iter().map(|&v| data.constraints[(r, v)]));
                    local_row[r] = u32::try_from(row_global.len())
                        .map_err(|_| QpError::Dimension("more than 2³² rows in a part".into()))?;
                    row_global.push(r);
                }
                local_groups.push((g, start..row_global.len()));
            }
            let part = Part::new(spec.vars, hessian, rows, row_global, local_groups)
                .ok_or(QpError::NotPositiveDefinite)?;
            parts.push(part);
        }
        Ok(ActiveSetSolver {
            settings,
            n_var: n,
            parts,
            local_row,
            active_rows: Vec::with_capacity(n),
            active_multipliers: Vec::with_capacity(n),
            active_pairs: Vec::with_capacity(n),
            row_place,
            var_part,
            update_buf: Vec::new(),
        })
    }

    /// The settings in use.
    pub fn settings(&self) -> &ActiveSetSettings {
        &self.settings
    }

    /// Number of independent parts the QP was split into.
    pub fn n_parts(&self) -> usize {
        self.parts.len()
    }

    /// The variables (global indices, ascending) of part `i`.
    pub fn part_vars(&self, i: usize) -> &[usize] {
        self.parts[i].vars()
    }

    /// The number of rows of part `i`.
    pub fn part_rows(&self, i: usize) -> usize {
        self.parts[i].n_rows()
    }

    /// How many row groups have a quadratic tail: rows that, from some
    /// position on, are a quadratic polynomial of their position (a
    /// predictive controller's output rows once its moves stop). Without a
    /// structured search from the right-hand side, such a group is scanned
    /// by evaluating the polynomial, its decisions checked on the rows.
    pub fn n_quadratic_tails(&self) -> usize {
        self.parts.iter().map(|p| p.n_quadratic_tails()).sum()
    }
}

fn validate_data(data: &QpData) -> Result<(), QpError> {
    let n = data.n_var();
    if n == 0 {
        return Err(QpError::Dimension("the QP has no variables".into()));
    }
    if data.hessian.ncols() != n {
        return Err(QpError::Dimension(format!(
            "P is {} × {}, not square",
            n,
            data.hessian.ncols()
        )));
    }
    if data.constraints.ncols() != n && data.n_rows() > 0 {
        return Err(QpError::Dimension(format!(
            "Ω has {} columns for {} variables",
            data.constraints.ncols(),
            n
        )));
    }
    let mut scale: f64 = 0.0;
    for j in 0..n {
        for i in 0..n {
            let v = data.hessian[(i, j)];
            if !v.is_finite() {
                return Err(QpError::Dimension(format!("P[{i}, {j}] is not finite")));
            }
            scale = scale.max(v.abs());
        }
    }
    for j in 0..n {
        for i in 0..j {
            // P may come from a product that is symmetric only to rounding.
            if (data.hessian[(i, j)] - data.hessian[(j, i)]).abs() > 1e-9 * scale {
                return Err(QpError::Dimension(format!(
                    "P is not symmetric at ({i}, {j})"
                )));
            }
        }
    }
    for j in 0..data.constraints.ncols() {
        for i in 0..data.n_rows() {
            if !data.constraints[(i, j)].is_finite() {
                return Err(QpError::Dimension(format!("Ω[{i}, {j}] is not finite")));
            }
        }
    }
    Ok(())
}

/// Orders statuses by how bad they are, for combining parts.
fn severity(s: QpStatus) -> u8 {
    match s {
        QpStatus::Optimal => 0,
        QpStatus::IterationLimit => 1,
        QpStatus::Infeasible => 2,
        QpStatus::Numerical => 3,
    }
}

impl QpSolver for ActiveSetSolver {
    fn name(&self) -> &'static str {
        "active-set"
    }

    /// # Panics
    /// When `q` or `theta` does not have length n (a programming error).
    fn solve(
        &mut self,
        q: &[f64],
        rhs: &dyn ConstraintRhs,
        warm_start: bool,
        theta: &mut [f64],
    ) -> QpInfo {
        let start = Instant::now();
        assert_eq!(q.len(), self.n_var, "q has the wrong length");
        assert_eq!(theta.len(), self.n_var, "theta has the wrong length");
        let mut status = QpStatus::Optimal;
        let mut iterations = 0;
        for part in &mut self.parts {
            let outcome = part.solve(q, rhs, warm_start, theta, &self.local_row, &self.settings);
            iterations += outcome.iterations;
            if severity(outcome.status) > severity(status) {
                status = outcome.status;
            }
        }
        self.active_pairs.clear();
        for part in &self.parts {
            // Insertion into row order: a few dozen rows at most, most of
            // them already in order (parts own ascending row groups), where
            // a general sort's set-up costs more than the sort.
            for pair in part.active() {
                let at = self.active_pairs.partition_point(|&(r, _)| r < pair.0);
                self.active_pairs.insert(at, pair);
            }
        }
        self.active_rows.clear();
        self.active_multipliers.clear();
        for &(r, u) in &self.active_pairs {
            self.active_rows.push(r);
            self.active_multipliers.push(u);
        }
        QpInfo {
            status,
            iterations,
            n_active: self.active_rows.len(),
            solve_time: start.elapsed(),
        }
    }

    fn active_rows(&self) -> &[usize] {
        &self.active_rows
    }

    fn active_multipliers(&self) -> &[f64] {
        &self.active_multipliers
    }

    /// Rewrites the rows in each part's row store. A changed row that is in
    /// the warm-start active set is dropped from the kept factor and added
    /// back with its new normal (one Givens downdate and one update per such
    /// row, no refactoring), so the next warm start begins from the same
    /// active set. The structure split of set-up stays: a new non-zero that
    /// would couple a row to another part's variables is an error.
    /// Allocation-free.
    fn update_rows(&mut self, first_row: usize, rows: MatRef<'_, f64>) -> Result<(), QpError> {
        check_row_shape(self.row_place.len(), self.n_var, first_row, rows)?;
        let (k, n) = (rows.nrows(), self.n_var);
        if self.update_buf.len() < k * n {
            self.update_buf.resize(k * n, 0.0);
        }
        let buf = &mut self.update_buf[..k * n];
        // Read the caller's layout once, by contiguous columns or rows when
        // it has them (the controller's block is column-major).
        if let Some(cm) = rows.try_as_col_major() {
            for c in 0..n {
                let dst = buf[c..].iter_mut().step_by(n);
                for (d, &v) in dst.zip(cm.col(c).as_slice()) {
                    *d = v;
                }
            }
        } else if let Some(rm) = rows.try_as_row_major() {
            for i in 0..k {
                buf[i * n..(i + 1) * n].copy_from_slice(rm.row(i).as_slice());
            }
        } else {
            for i in 0..k {
                for c in 0..n {
                    buf[i * n + c] = rows[(i, c)];
                }
            }
        }
        // Non-finite: all exponent bits set. Without short-circuiting, on
        // the bits, so that the pass vectorises.
        const EXPONENT: u64 = 0x7ff0_0000_0000_0000;
        if buf
            .iter()
            .fold(false, |bad, v| bad | (v.to_bits() & EXPONENT == EXPONENT))
        {
            // Names the first non-finite entry.
            check_row_update(self.row_place.len(), self.n_var, first_row, rows)?;
        }
        if self.parts.len() > 1 {
            for i in 0..k {
                let (p, _) = self.row_place[first_row + i];
                let row = &buf[i * n..(i + 1) * n];
                if let Some(c) = (0..n).find(|&c| row[c] != 0.0 && self.var_part[c] != p) {
                    return Err(QpError::Dimension(format!(
                        "updated row {} has a non-zero in column {c}, outside its independent part",
                        first_row + i
                    )));
                }
            }
        }
        for i in 0..k {
            let (p, local) = self.row_place[first_row + i];
            self.parts[p].overwrite_row_from(local, &buf[i * n..(i + 1) * n]);
        }
        for part in &mut self.parts {
            part.refresh_changed_rows(self.settings.dependency_tol);
        }
        Ok(())
    }
}
