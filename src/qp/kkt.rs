//! Karush–Kuhn–Tucker residuals of a QP solution: the exact optimality check
//! used by tests and debugging, for any solver.

use crate::qp::{ConstraintRhs, QpData};

/// How far a point and multipliers are from satisfying the KKT conditions of
/// `min ½θᵀPθ + qᵀθ s.t. Ωθ ≤ ω`. All are absolute, in ∞-norm.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct KktResiduals {
    /// `‖Pθ + q + Σ_r λ_r Ω_rᵀ‖∞` over the given active rows.
    pub stationarity: f64,
    /// `max_r (Ω_r θ − ω_r)⁺` over all rows.
    pub primal: f64,
    /// `max_r (−λ_r)⁺`.
    pub dual: f64,
    /// `max_r |λ_r (Ω_r θ − ω_r)|` over the given active rows.
    pub complementarity: f64,
}

impl KktResiduals {
    /// The largest of the four.
    pub fn max(&self) -> f64 {
        self.stationarity
            .max(self.primal)
            .max(self.dual)
            .max(self.complementarity)
    }
}

/// The KKT residuals of `theta` with multipliers `multipliers` on
/// `active_rows` (all other multipliers zero). Allocates; not for hot paths.
///
/// # Panics
/// When the lengths do not match the QP.
pub fn kkt_residuals(
    data: &QpData,
    q: &[f64],
    rhs: &dyn ConstraintRhs,
    theta: &[f64],
    active_rows: &[usize],
    multipliers: &[f64],
) -> KktResiduals {
    let n = data.n_var();
    assert_eq!(q.len(), n);
    assert_eq!(theta.len(), n);
    assert_eq!(active_rows.len(), multipliers.len());
    let p = &data.hessian;
    let omega = &data.constraints;
    let mut grad: Vec<f64> = (0..n)
        .map(|i| q[i] + (0..n).map(|j| p[(i, j)] * theta[j]).sum::<f64>())
        .collect();
    let violation = |r: usize| (0..n).map(|j| omega[(r, j)] * theta[j]).sum::<f64>() - rhs.value(r);
    let mut complementarity: f64 = 0.0;
    let mut dual: f64 = 0.0;
    for (&r, &l) in active_rows.iter().zip(multipliers) {
        for (j, g) in grad.iter_mut().enumerate() {
            *g += l * omega[(r, j)];
        }
        complementarity = complementarity.max((l * violation(r)).abs());
        dual = dual.max(-l);
    }
    let primal = (0..data.n_rows()).map(violation).fold(0.0, f64::max);
    KktResiduals {
        stationarity: grad.iter().fold(0.0, |m, g| m.max(g.abs())),
        primal,
        dual,
        complementarity,
    }
}
