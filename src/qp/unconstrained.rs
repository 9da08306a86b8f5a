//! The unconstrained minimiser `θ* = −P⁻¹q` from a Cholesky factor of P
//! computed once: the fast path when no row is active, and the test oracle
//! every solver must reproduce then.

use std::time::Instant;

use faer::Side;

use super::{check_qp_data, ConstraintRhs, QpData, QpError, QpInfo, QpSolver, QpStatus};

/// Minimises `½θᵀPθ + qᵀθ` ignoring Ω (it reports `Optimal` for the
/// unconstrained problem; use [`max_violation`] to see whether that point is
/// feasible, in which case it is also the constrained minimiser). With soft
/// output constraints the slack entries of that point are negative (their
/// rows `−s ≤ 0` violated); the moves are unaffected, P being block
/// diagonal.
#[derive(Clone, Debug)]
pub struct UnconstrainedSolver {
    n: usize,
    /// L of P = LLᵀ, row-major lower triangle (n × n).
    l: Vec<f64>,
}

impl UnconstrainedSolver {
    /// Factors P once.
    pub fn new(data: &QpData) -> Result<Self, QpError> {
        check_qp_data(data)?;
        let n = data.n_var();
        let llt = data
            .hessian
            .llt(Side::Lower)
            .map_err(|_| QpError::NotPositiveDefinite)?;
        let lf = llt.L();
        let mut l = vec![0.0; n * n];
        for r in 0..n {
            for c in 0..=r {
                l[n * r + c] = lf[(r, c)];
            }
        }
        Ok(Self { n, l })
    }

    /// Writes `−P⁻¹q` into `theta`: two triangular solves, n² multiply-adds,
    /// no allocation.
    pub fn minimiser(&self, q: &[f64], theta: &mut [f64]) {
        let n = self.n;
        assert_eq!(q.len(), n);
        assert_eq!(theta.len(), n);
        // L y = −q.
        for r in 0..n {
            let row = &self.l[n * r..n * r + r];
            let s: f64 = row.iter().zip(&theta[..r]).map(|(a, b)| a * b).sum();
            theta[r] = (-q[r] - s) / self.l[n * r + r];
        }
        // Lᵀ θ = y.
        for r in (0..n).rev() {
            let s: f64 = (r + 1..n)
                .zip(&theta[r + 1..])
                .map(|(c, t)| self.l[n * c + r] * t)
                .sum();
            theta[r] = (theta[r] - s) / self.l[n * r + r];
        }
    }
}

impl QpSolver for UnconstrainedSolver {
    fn name(&self) -> &'static str {
        "unconstrained"
    }

    fn solve(
        &mut self,
        q: &[f64],
        _rhs: &dyn ConstraintRhs,
        _warm_start: bool,
        theta: &mut [f64],
    ) -> QpInfo {
        let t0 = Instant::now();
        self.minimiser(q, theta);
        let status = if theta.iter().all(|v| v.is_finite()) {
            QpStatus::Optimal
        } else {
            QpStatus::Numerical
        };
        QpInfo {
            status,
            iterations: 0,
            n_active: 0,
            solve_time: t0.elapsed(),
        }
    }

    fn active_rows(&self) -> &[usize] {
        &[]
    }

    fn active_multipliers(&self) -> &[f64] {
        &[]
    }
}

/// The most violated row of `Ωθ ≤ ω` and its violation `Ω_rθ − ω_r` (≤ 0 when
/// θ is feasible), by a full scan. `None` for a problem without rows.
pub fn max_violation(
    data: &QpData,
    rhs: &dyn ConstraintRhs,
    theta: &[f64],
) -> Option<(usize, f64)> {
    let omega = &data.constraints;
    let mut ax = vec![0.0; omega.nrows()];
    for (c, &t) in theta.iter().enumerate() {
        for (a, o) in ax.iter_mut().zip(omega.col_as_slice(c)) {
            *a += o * t;
        }
    }
    ax.iter()
        .enumerate()
        .map(|(r, a)| (r, a - rhs.value(r)))
        .max_by(|a, b| a.1.total_cmp(&b.1))
}
