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
/// MPC's output rows touch m + 1 columns of θ and 3 of x. The buffers are
/// zeroed on every call, so they are kept to what a control horizon of up
/// to 31 moves and a state touched in up to 8 entries need.
const MAX_GATHER: usize = 32;
const MAX_GATHER_X: usize = 8;
/// The gather buffer: both, rounded up to whole chunks of four.
const MAX_WIDTH: usize = MAX_GATHER + MAX_GATHER_X;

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
    x_cols: Vec<usize>,
    /// Row-major len × `width`: per row, Ω on `theta_cols`, then the sign of
    /// x in `Ω_rθ − ω_r` (+Ψ for an upper bound, −Ψ for a lower one) on
    /// `x_cols`, then zeros up to a multiple of 4, so that a row's violation
    /// is one dot product in whole chunks of four.
    coef: Vec<f64>,
    width: usize,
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
        if theta_cols.len() > MAX_GATHER || x_cols.len() > MAX_GATHER_X {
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
        let (nt, nx) = (theta_cols.len(), x_cols.len());
        let width = (nt + nx).div_ceil(4) * 4;
        let mut coef = vec![0.0; len * width];
        for (t, row) in coef.chunks_exact_mut(width).enumerate() {
            for (k, &c) in theta_cols.iter().enumerate() {
                row[k] = omega(t, c);
            }
            for (k, &c) in x_cols.iter().enumerate() {
                row[nt + k] = x_sign * psi(t, c);
            }
        }
        Some(Self {
            first_row,
            stride,
            len,
            tail_start,
            theta_cols,
            x_cols,
            coef,
            width,
            offset,
        })
    }

    /// `Ω_rθ − ω_r` of the group's row t, for θ and x gathered (in that
    /// order, zero padded) onto the group's columns.
    #[inline]
    fn violation(&self, t: usize, gathered: &[f64]) -> f64 {
        let row = &self.coef[t * self.width..(t + 1) * self.width];
        // Four partial sums: one running sum is bound by the add latency.
        let mut acc = [0.0; 4];
        for (a, b) in row.chunks_exact(4).zip(gathered.chunks_exact(4)) {
            acc[0] += a[0] * b[0];
            acc[1] += a[1] * b[1];
            acc[2] += a[2] * b[2];
            acc[3] += a[3] * b[3];
        }
        self.offset + ((acc[0] + acc[2]) + (acc[1] + acc[3]))
    }

    /// The group's most violated row and its violation, for θ and the state x.
    pub fn most_violated(&self, theta: &[f64], x: &[f64]) -> Option<(usize, f64)> {
        // Gather once, so that each row is one contiguous dot product.
        let mut gathered = [0.0; MAX_WIDTH];
        let nt = self.theta_cols.len();
        for (g, &c) in gathered.iter_mut().zip(&self.theta_cols) {
            *g = theta[c];
        }
        for (g, &c) in gathered[nt..].iter_mut().zip(&self.x_cols) {
            *g = x[c];
        }
        let gathered = &gathered[..self.width];
        argmax_quadratic_tail(self.len, self.tail_start, |t| self.violation(t, gathered))
            .map(|(t, v)| (self.first_row + self.stride * t, v))
    }
}
