//! The exact most-violated-row search of the output (z) row groups, behind
//! [`MpcRhs`](super::MpcRhs)'s
//! [`ConstraintRhs::most_violated`](crate::qp::ConstraintRhs::most_violated).
//!
//! After the m-th move Δu = 0, so each joint's predicted error
//! `z_j(k+i) = (Ψx)_i + (Θθ)_i` is a quadratic polynomial in the step index
//! i for i ≥ m (a double integrator with held input), and so is the
//! violation `Ω_rθ − ω_r` of its rows. Its maximum over i ∈ [m, p] is at an
//! end or next to the vertex; rows i < m are evaluated one by one
//! ([`argmax_quadratic_tail`]). A group costs O(m) row evaluations of O(m)
//! each, independent of p: at p = 1500 the 2·6·1500 output rows are never
//! all evaluated.
//!
//! Nothing here assumes the model: the quadratic tail is checked on the built
//! rows at construction ([`is_quadratic_tail`]); a group that fails the check
//! gets no search and is scanned by the solver.

use crate::qp::row_search::{argmax_quadratic_tail, is_quadratic_tail};

/// Relative size of the third differences of the row coefficients below
/// which the tail counts as quadratic. Θ and Ψ come out of recursions whose
/// rounding is ~1e-16 relative per step; 1e-9 leaves room for p in the
/// thousands while any genuinely non-quadratic model (damping, say) is far
/// above it.
const QUADRATIC_TAIL_TOL: f64 = 1e-9;

/// The most columns of θ or x a searched group may touch (the gather buffers
/// live on the stack); a group touching more is scanned by the solver. The
/// MPC's output rows touch m + 1 columns of θ and 3 of x.
const MAX_GATHER: usize = 64;

/// The compact rows of one output row group: the columns of θ and x its
/// rows touch, and their coefficients, so that a row's violation costs
/// (columns of θ) + (columns of x) multiply-adds.
#[derive(Clone, Debug)]
pub(super) struct OutputRowSearch {
    /// First row of the group and the distance between its rows.
    first_row: usize,
    stride: usize,
    len: usize,
    /// Position t (row first_row + stride·t, step i = t + 1) where the
    /// quadratic tail starts: i = m.
    tail_start: usize,
    theta_cols: Vec<usize>,
    /// Row-major len × theta_cols.len(): Ω of the group's rows.
    theta_coef: Vec<f64>,
    x_cols: Vec<usize>,
    /// Row-major len × x_cols.len(): the sign of x in `Ω_rθ − ω_r` (+Ψ for
    /// an upper bound, −Ψ for a lower one).
    x_coef: Vec<f64>,
    /// The constant of `Ω_rθ − ω_r`: −z_max, or +z_min.
    offset: f64,
}

impl OutputRowSearch {
    /// The search for the rows `first_row + stride·t`, t = 0..len, whose
    /// violation is `Σ_c omega(t, c) θ_c + x_sign Σ_c psi(t, c) x_c + offset`;
    /// `None` when the tail from step m on is not quadratic.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        first_row: usize,
        stride: usize,
        len: usize,
        m: usize,
        n_theta: usize,
        omega: impl Fn(usize, usize) -> f64,
        n_x: usize,
        psi: impl Fn(usize, usize) -> f64,
        x_sign: f64,
        offset: f64,
    ) -> Option<Self> {
        let used = |n: usize, f: &dyn Fn(usize, usize) -> f64| -> Vec<usize> {
            (0..n)
                .filter(|&c| (0..len).any(|t| f(t, c) != 0.0))
                .collect()
        };
        let theta_cols = used(n_theta, &omega);
        let x_cols = used(n_x, &psi);
        if theta_cols.len() > MAX_GATHER || x_cols.len() > MAX_GATHER {
            return None;
        }
        let tail_start = m.saturating_sub(1).min(len);
        let quadratic =
            is_quadratic_tail(
                len,
                tail_start,
                theta_cols.len(),
                QUADRATIC_TAIL_TOL,
                |t, k| omega(t, theta_cols[k]),
            ) && is_quadratic_tail(len, tail_start, x_cols.len(), QUADRATIC_TAIL_TOL, |t, k| {
                psi(t, x_cols[k])
            });
        if !quadratic {
            return None;
        }
        let theta_coef = (0..len)
            .flat_map(|t| theta_cols.iter().map(move |&c| (t, c)))
            .map(|(t, c)| omega(t, c))
            .collect();
        let x_coef = (0..len)
            .flat_map(|t| x_cols.iter().map(move |&c| (t, c)))
            .map(|(t, c)| x_sign * psi(t, c))
            .collect();
        Some(Self {
            first_row,
            stride,
            len,
            tail_start,
            theta_cols,
            theta_coef,
            x_cols,
            x_coef,
            offset,
        })
    }

    /// `Ω_rθ − ω_r` of the group's row t, for θ and x gathered onto the
    /// group's columns.
    #[inline]
    fn violation(&self, t: usize, theta: &[f64], x: &[f64]) -> f64 {
        let nt = self.theta_cols.len();
        let nx = self.x_cols.len();
        let mut v = self.offset;
        for (a, b) in self.theta_coef[t * nt..(t + 1) * nt].iter().zip(theta) {
            v += a * b;
        }
        for (a, b) in self.x_coef[t * nx..(t + 1) * nx].iter().zip(x) {
            v += a * b;
        }
        v
    }

    /// The group's most violated row and its violation, for θ and the state x.
    pub fn most_violated(&self, theta: &[f64], x: &[f64]) -> Option<(usize, f64)> {
        // Gather once, so that each row is two contiguous dot products.
        let mut theta_g = [0.0; MAX_GATHER];
        let mut x_g = [0.0; MAX_GATHER];
        let (nt, nx) = (self.theta_cols.len(), self.x_cols.len());
        for (g, &c) in theta_g.iter_mut().zip(&self.theta_cols) {
            *g = theta[c];
        }
        for (g, &c) in x_g.iter_mut().zip(&self.x_cols) {
            *g = x[c];
        }
        argmax_quadratic_tail(self.len, self.tail_start, |t| {
            self.violation(t, &theta_g[..nt], &x_g[..nx])
        })
        .map(|(t, v)| (self.first_row + self.stride * t, v))
    }
}
