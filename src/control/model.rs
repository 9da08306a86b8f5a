//! The discrete tracking-error model (24) and the augmented incremental model
//! (26)–(27) the predictive controller predicts with.
//!
//! For n joints, augmented state `x = [Δx_d; y] = [Δe(n); Δė(n); e(n)]`
//! (3n states; 18 for the PUMA 560), input Δu, output
//! `y = z = e`:
//!
//! ```text
//! x(k+1) = A x(k) + B Δu(k),   y(k) = C x(k),
//! A = [[A_d, 0], [C_d A_d, I]],  B = [[B_d], [C_d B_d]],  C = [0 I].
//! ```

use nalgebra::DMatrix;

use crate::robot::{BoundedVector, JointVector, MAX_JOINTS};

/// The most states of the augmented model (three per joint).
pub const MAX_AUG: usize = 3 * MAX_JOINTS;

/// The augmented state vector `[Δe(n); Δė(n); e(n)]` (3n entries).
pub type AugState = BoundedVector<MAX_AUG>;

/// The discrete tracking-error model (24) of n joints: `x_d = [e; ė]`,
/// `x_d(k+1) = A_d x_d(k) + B_d u(k)`, `y = C_d x_d`.
#[derive(Clone, Debug, PartialEq)]
pub struct TrackingErrorModel {
    /// Sampling period h (s).
    pub h: f64,
    /// A_d (2n × 2n).
    pub a: DMatrix<f64>,
    /// B_d (2n × n).
    pub b: DMatrix<f64>,
    /// C_d (n × 2n).
    pub c: DMatrix<f64>,
}

impl TrackingErrorModel {
    /// Number of joints n.
    pub fn joints(&self) -> usize {
        self.b.ncols()
    }
}

/// The augmented incremental model (26)–(27) of n joints.
#[derive(Clone, Debug, PartialEq)]
pub struct AugmentedModel {
    /// Sampling period h (s).
    pub h: f64,
    /// A (3n × 3n).
    pub a: DMatrix<f64>,
    /// B (3n × n).
    pub b: DMatrix<f64>,
    /// C (n × 3n) = [0 I].
    pub c: DMatrix<f64>,
}

impl AugmentedModel {
    /// Builds (27) from a discrete model (24).
    pub fn from_discrete(d: &TrackingErrorModel) -> Self {
        let n = d.joints();
        let mut a = DMatrix::<f64>::zeros(3 * n, 3 * n);
        a.view_mut((0, 0), (2 * n, 2 * n)).copy_from(&d.a);
        a.view_mut((2 * n, 0), (n, 2 * n)).copy_from(&(&d.c * &d.a));
        a.view_mut((2 * n, 2 * n), (n, n))
            .copy_from(&DMatrix::<f64>::identity(n, n));
        let mut b = DMatrix::<f64>::zeros(3 * n, n);
        b.view_mut((0, 0), (2 * n, n)).copy_from(&d.b);
        b.view_mut((2 * n, 0), (n, n)).copy_from(&(&d.c * &d.b));
        let mut c = DMatrix::<f64>::zeros(n, 3 * n);
        c.view_mut((0, 2 * n), (n, n))
            .copy_from(&DMatrix::<f64>::identity(n, n));
        Self { h: d.h, a, b, c }
    }

    /// Number of joints n.
    pub fn joints(&self) -> usize {
        self.b.ncols()
    }

    /// Number of states 3n.
    pub fn states(&self) -> usize {
        self.a.nrows()
    }

    /// The paper's initial state: at steady state Δx_d = 0, and y(0) is the
    /// measured error (Section 2.3).
    pub fn initial_state(y0: &JointVector) -> AugState {
        let n = y0.len();
        let mut x = AugState::zeros(3 * n);
        x[2 * n..].copy_from_slice(y0);
        x
    }

    /// The augmented state from a full measurement of x_d now and one sample
    /// ago: `[x_d(k) − x_d(k−1); e(k)]`.
    pub fn state_from_measurement(
        e: &JointVector,
        e_dot: &JointVector,
        e_prev: &JointVector,
        e_dot_prev: &JointVector,
    ) -> AugState {
        let n = e.len();
        let mut x = AugState::zeros(3 * n);
        for j in 0..n {
            x[j] = e[j] - e_prev[j];
            x[n + j] = e_dot[j] - e_dot_prev[j];
            x[2 * n + j] = e[j];
        }
        x
    }

    /// One step of (26): `A x + B Δu`. Allocation-free.
    pub fn step(&self, x: &AugState, du: &JointVector) -> AugState {
        let mut out = AugState::zeros(self.states());
        mul_add(&self.a, x, &mut out);
        mul_add(&self.b, du, &mut out);
        out
    }

    /// The output `C x` (= e).
    pub fn output(&self, x: &AugState) -> JointVector {
        let n = self.joints();
        JointVector::from_slice(&x[2 * n..3 * n])
    }
}

/// `out += M x` for a column-major `M` (allocation-free).
pub(crate) fn mul_add(m: &DMatrix<f64>, x: &[f64], out: &mut [f64]) {
    debug_assert_eq!(m.ncols(), x.len());
    debug_assert_eq!(m.nrows(), out.len());
    for (c, &xc) in x.iter().enumerate() {
        if xc != 0.0 {
            for (o, a) in out.iter_mut().zip(m.column(c).iter()) {
                *o += a * xc;
            }
        }
    }
}
