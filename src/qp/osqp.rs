//! `OsqpSolver`: the OSQP operator-splitting solver (C library, `osqp` crate)
//! behind [`QpSolver`], for comparison. Cargo feature `osqp`, on by default
//! (OSQP's C sources built with `cc` by the vendored `third_party/osqp-sys`).
//!
//! OSQP takes `l ≤ Aθ ≤ u`; here `A = Ω`, `u = ω` and `l = −∞` (OSQP's
//! `OSQP_INFTY`). It is a first-order method: with its defaults it is accurate
//! to ~1e-3. The defaults here ask for 1e-9 and polish the result (a
//! reduced KKT solve on the active set it guessed), which is what makes it
//! comparable to the exact solvers (~1e-6 in θ on the MPC QPs). Warm start
//! uses OSQP's own (previous primal and dual iterates); a cold solve resets
//! both to zero.
//!
//! The C library allocates nothing per solve; the right-hand side is formed
//! in a buffer allocated at set-up.

use std::time::Instant;

use crate::qp::{ConstraintRhs, QpData, QpError, QpInfo, QpSolver, QpStatus};

/// OSQP's representation of an infinite bound.
const OSQP_INFINITY: f64 = 1e30;

/// Settings of [`OsqpSolver`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OsqpSettings {
    /// Absolute convergence tolerance.
    pub eps_abs: f64,
    /// Relative convergence tolerance.
    pub eps_rel: f64,
    /// ADMM iteration limit.
    pub max_iter: u32,
    /// Polish the ADMM solution on its active set.
    pub polish: bool,
    /// A row counts as active when its multiplier exceeds this times (1 + the
    /// largest multiplier): polished solutions have exact zeros on inactive
    /// rows, unpolished ones small values.
    pub active_threshold: f64,
}

impl Default for OsqpSettings {
    fn default() -> Self {
        OsqpSettings {
            eps_abs: 1e-9,
            eps_rel: 1e-9,
            max_iter: 200_000,
            polish: true,
            active_threshold: 1e-7,
        }
    }
}

/// OSQP set up for one [`QpData`].
pub struct OsqpSolver {
    problem: ::osqp::Problem,
    settings: OsqpSettings,
    n_var: usize,
    n_rows: usize,
    upper: Vec<f64>,
    zeros_x: Vec<f64>,
    zeros_y: Vec<f64>,
    active_rows: Vec<usize>,
    active_multipliers: Vec<f64>,
}

impl OsqpSolver {
    /// Sets OSQP up for `data` (factorises its KKT matrix).
    pub fn new(data: &QpData, settings: OsqpSettings) -> Result<Self, QpError> {
        let n = data.n_var();
        let m = data.n_rows();
        if data.hessian.ncols() != n || (m > 0 && data.constraints.ncols() != n) {
            return Err(QpError::Dimension(format!(
                "P is {}×{}, Ω is {}×{}",
                n,
                data.hessian.ncols(),
                m,
                data.constraints.ncols()
            )));
        }
        if !(settings.eps_abs > 0.0 && settings.eps_rel >= 0.0 && settings.max_iter > 0) {
            return Err(QpError::Settings(
                "OSQP needs eps_abs > 0, eps_rel ≥ 0 and max_iter ≥ 1".into(),
            ));
        }
        let p = ::osqp::CscMatrix::from_column_iter(
            n,
            n,
            (0..n)
                .flat_map(|j| (0..n).map(move |i| (i, j)))
                .map(|(i, j)| if i <= j { data.hessian[(i, j)] } else { 0.0 }),
        );
        let a = ::osqp::CscMatrix::from_column_iter(
            m,
            n,
            (0..n)
                .flat_map(|j| (0..m).map(move |i| (i, j)))
                .map(|(i, j)| data.constraints[(i, j)]),
        );
        let osqp_settings = ::osqp::Settings::default()
            .verbose(false)
            .eps_abs(settings.eps_abs)
            .eps_rel(settings.eps_rel)
            .max_iter(settings.max_iter)
            .polishing(settings.polish)
            .polish_refine_iter(10)
            .warm_starting(true);
        let lower = vec![-OSQP_INFINITY; m];
        let upper = vec![OSQP_INFINITY; m];
        let q = vec![0.0; n];
        let problem = ::osqp::Problem::new(p, &q, a, &lower, &upper, &osqp_settings).map_err(
            |e| match e {
                ::osqp::SetupError::NonConvex => QpError::NotPositiveDefinite,
                e => QpError::Backend(e.to_string()),
            },
        )?;
        Ok(OsqpSolver {
            problem,
            settings,
            n_var: n,
            n_rows: m,
            upper,
            zeros_x: vec![0.0; n],
            zeros_y: vec![0.0; m],
            active_rows: Vec::with_capacity(m),
            active_multipliers: Vec::with_capacity(m),
        })
    }
}

impl QpSolver for OsqpSolver {
    fn name(&self) -> &'static str {
        "osqp"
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
        rhs.fill(&mut self.upper);
        // OSQP's infinity caps +∞; NaN data is a numerical failure, not a bound.
        let mut finite = q.iter().all(|v| v.is_finite());
        for w in &mut self.upper {
            finite &= !w.is_nan();
            *w = w.min(OSQP_INFINITY);
        }
        if !finite {
            self.active_rows.clear();
            self.active_multipliers.clear();
            return QpInfo {
                status: QpStatus::Numerical,
                iterations: 0,
                n_active: 0,
                solve_time: start.elapsed(),
            };
        }
        self.problem.update_lin_cost(q);
        self.problem.update_upper_bound(&self.upper);
        if !warm_start {
            self.problem.warm_start(&self.zeros_x, &self.zeros_y);
        }
        let result = self.problem.solve();
        let iterations = result.iter() as usize;
        let status = match &result {
            ::osqp::Status::Solved(_) => QpStatus::Optimal,
            ::osqp::Status::MaxIterationsReached(_) | ::osqp::Status::TimeLimitReached(_) => {
                QpStatus::IterationLimit
            }
            ::osqp::Status::PrimalInfeasible(_) | ::osqp::Status::PrimalInfeasibleInaccurate(_) => {
                QpStatus::Infeasible
            }
            _ => QpStatus::Numerical,
        };
        self.active_rows.clear();
        self.active_multipliers.clear();
        if let Some(x) = result.x() {
            theta.copy_from_slice(x);
        }
        if let Some(solution) = result.solution() {
            let y = solution.y();
            // Polishing leaves exact zeros on rows outside its active set;
            // without it ADMM leaves small values everywhere. (The crate's
            // `polish_status()` panics on OSQP 1.0's "no active set" status,
            // so it is not consulted.)
            let scale = y.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
            let threshold = self.settings.active_threshold * (1.0 + scale);
            for (r, &l) in y.iter().enumerate() {
                if l > threshold {
                    self.active_rows.push(r);
                    self.active_multipliers.push(l);
                }
            }
        }
        debug_assert!(self.active_rows.len() <= self.n_rows);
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
}
