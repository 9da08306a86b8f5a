//! The condensed prediction of the augmented model over the horizon,
//! `Z = Ψ x(k) + Θ ΔU`, and the constant parts of the QP cost built from it.
//!
//! With the augmented model (26)–(27) the input is already Δu, so (NOTES.md)
//! row block i = 1..p of Ψ is `C A^i` and block (i, j), j = 0..m−1, of Θ is
//! `C A^(i−1−j) B` for i−1 ≥ j, else 0 (Δu = 0 after the m-th move). Both are
//! built from the Markov parameters `G_l = C A^l B` by one recursion
//! `W_0 = C, W_{l+1} = W_l A` (6 × 18 each), never forming a power of A.
//!
//! The cost (10) in condensed form is `θᵀHθ − ϑᵀθ + const` with
//! `H = ΘᵀQΘ + R` and `ϑ = 2ΘᵀQε`, `ε = T − Ψx`. H is built once per tuning;
//! per sample only ϑ changes, and it is
//! `ϑ = F_T T − F_x x` with the precomputed `F_x = 2ΘᵀQΨ` (6m × 18) and
//! `F_T = 2ΘᵀQ` (6m × 6p), so a sample costs 6m·18 multiply-adds plus the
//! reference term (none for T = 0, 6m·6 for a held target, 6m·6p for a full
//! preview).

use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, Par};
use nalgebra::DMatrix;

use super::error::MpcError;
use super::model::{AugState, AugmentedModel};
use crate::robot::JointVector;

/// The future target T of the controlled output z over the horizon.
#[derive(Clone, Copy, Debug, Default)]
pub enum ReferencePreview<'a> {
    /// T = 0 (the paper: z = e and the error should vanish).
    #[default]
    Zero,
    /// Hold the current target over the whole horizon: `T(k+i) = r`.
    Hold(JointVector),
    /// A full preview, `T[n(i−1) + j] = r_j(k+i)`, i = 1..p (length np).
    Horizon(&'a [f64]),
}

/// Ψ, Θ, H and the per-sample linear-term factors for one (model, p, m,
/// weights).
#[derive(Clone, Debug)]
pub struct CondensedPrediction {
    n: usize,
    p: usize,
    m: usize,
    ywt: JointVector,
    uwt: JointVector,
    psi: Mat<f64>,
    theta: Mat<f64>,
    hessian: Mat<f64>,
    f_state: Mat<f64>,
    f_ref: Mat<f64>,
    f_hold: Mat<f64>,
}

impl CondensedPrediction {
    /// Builds Ψ, Θ, H = ΘᵀQΘ + R and the linear-term factors for horizons
    /// p ≥ m ≥ 1 and positive weights `ywt` (Q = diag(ywt) per step),
    /// `uwt` (R = diag(uwt) per move).
    pub fn new(
        model: &AugmentedModel,
        p: usize,
        m: usize,
        ywt: &[f64],
        uwt: &[f64],
    ) -> Result<Self, MpcError> {
        let n = model.joints();
        for (name, w) in [("ywt", ywt), ("uwt", uwt)] {
            if w.len() != n {
                return Err(MpcError::Tuning(format!(
                    "{name} has {} values; the arm has {n} joints",
                    w.len()
                )));
            }
        }
        let n_aug = model.states();
        if m < 1 || p < m {
            return Err(MpcError::Tuning(format!(
                "horizons must satisfy p ≥ m ≥ 1 (got p = {p}, m = {m})"
            )));
        }
        for (name, w) in [("ywt", ywt), ("uwt", uwt)] {
            if let Some(j) = w.iter().position(|v| !(v.is_finite() && *v > 0.0)) {
                return Err(MpcError::Tuning(format!(
                    "{name}[{j}] = {} must be positive and finite",
                    w[j]
                )));
            }
        }
        let (nz, nu) = (n * p, n * m);

        // Markov parameters G_l = C A^l B (l = 0..p−1) and Ψ rows by the
        // recursion W_{l+1} = W_l A: p·n·3n·(3n + n) multiply-adds.
        let mut psi = Mat::<f64>::zeros(nz, n_aug);
        let mut markov: Vec<DMatrix<f64>> = Vec::with_capacity(p);
        let mut w = model.c.clone();
        for i in 0..p {
            markov.push(&w * &model.b);
            w = &w * &model.a;
            for r in 0..n {
                for c in 0..n_aug {
                    psi[(n * i + r, c)] = w[(r, c)];
                }
            }
        }
        // Θ is block lower-triangular Toeplitz: block (i, j) = G_{i−1−j}.
        let mut theta = Mat::<f64>::zeros(nz, nu);
        for i in 1..=p {
            for j in 0..m.min(i) {
                let g = &markov[i - 1 - j];
                for r in 0..n {
                    for c in 0..n {
                        theta[(n * (i - 1) + r, n * j + c)] = g[(r, c)];
                    }
                }
            }
        }

        // Q is diagonal: QΘ is a row scaling (6p·6m), then one product
        // Θᵀ(QΘ): 2·6p·(6m)² flops (2.3 Mflop at p = 150, m = 6). The same
        // QΘ gives F_x = 2(QΘ)ᵀΨ (2·6m·6p·18 flops) and F_T = 2(QΘ)ᵀ.
        let q_theta = Mat::<f64>::from_fn(nz, nu, |r, c| ywt[r % n] * theta[(r, c)]);
        let mut hessian = Mat::<f64>::zeros(nu, nu);
        matmul(
            hessian.as_mut(),
            Accum::Replace,
            theta.transpose(),
            q_theta.as_ref(),
            1.0,
            Par::Seq,
        );
        for r in 0..nu {
            hessian[(r, r)] += uwt[r % n];
        }
        // The product is symmetric only up to rounding; make it exactly so.
        for r in 0..nu {
            for c in 0..r {
                let v = 0.5 * (hessian[(r, c)] + hessian[(c, r)]);
                hessian[(r, c)] = v;
                hessian[(c, r)] = v;
            }
        }
        let mut f_state = Mat::<f64>::zeros(nu, n_aug);
        matmul(
            f_state.as_mut(),
            Accum::Replace,
            q_theta.transpose(),
            psi.as_ref(),
            2.0,
            Par::Seq,
        );
        let f_ref = Mat::<f64>::from_fn(nu, nz, |r, c| 2.0 * q_theta[(c, r)]);
        let f_hold = Mat::<f64>::from_fn(nu, n, |r, j| (0..p).map(|i| f_ref[(r, n * i + j)]).sum());
        Ok(Self {
            n,
            p,
            m,
            ywt: JointVector::from_slice(ywt),
            uwt: JointVector::from_slice(uwt),
            psi,
            theta,
            hessian,
            f_state,
            f_ref,
            f_hold,
        })
    }

    /// Number of joints n.
    pub fn joints(&self) -> usize {
        self.n
    }

    /// Prediction horizon p.
    pub fn p(&self) -> usize {
        self.p
    }

    /// Control horizon m.
    pub fn m(&self) -> usize {
        self.m
    }

    /// Output weights (diagonal of Q(i)).
    pub fn ywt(&self) -> &[f64] {
        &self.ywt
    }

    /// Move weights (diagonal of R(i)).
    pub fn uwt(&self) -> &[f64] {
        &self.uwt
    }

    /// Ψ (np × 3n).
    pub fn psi(&self) -> &Mat<f64> {
        &self.psi
    }

    /// Θ (np × nm).
    pub fn theta(&self) -> &Mat<f64> {
        &self.theta
    }

    /// H = ΘᵀQΘ + R (nm × nm), exactly symmetric.
    pub fn hessian(&self) -> &Mat<f64> {
        &self.hessian
    }

    /// F_x = 2ΘᵀQΨ (nm × 3n).
    pub fn state_gain(&self) -> &Mat<f64> {
        &self.f_state
    }

    /// F_T = 2ΘᵀQ (nm × np).
    pub fn reference_gain(&self) -> &Mat<f64> {
        &self.f_ref
    }

    /// Writes ϑ = 2ΘᵀQ(T − Ψx) (length 6m) into `vartheta`. Allocation-free.
    ///
    /// # Panics
    /// If `vartheta` is not of length 6m or a [`ReferencePreview::Horizon`]
    /// is not of length 6p (callers check with [`Self::check_preview`]).
    pub fn vartheta_into(
        &self,
        x: &AugState,
        preview: &ReferencePreview<'_>,
        vartheta: &mut [f64],
    ) {
        let nu = self.n * self.m;
        assert_eq!(vartheta.len(), nu);
        vartheta.fill(0.0);
        for c in 0..3 * self.n {
            let xc = x[c];
            for (v, f) in vartheta.iter_mut().zip(self.f_state.col_as_slice(c)) {
                *v -= f * xc;
            }
        }
        match preview {
            ReferencePreview::Zero => {}
            ReferencePreview::Hold(r) => {
                for j in 0..self.n {
                    let rj = r[j];
                    for (v, f) in vartheta.iter_mut().zip(self.f_hold.col_as_slice(j)) {
                        *v += f * rj;
                    }
                }
            }
            ReferencePreview::Horizon(t) => {
                assert_eq!(t.len(), self.n * self.p);
                for (c, &tc) in t.iter().enumerate() {
                    if tc != 0.0 {
                        for (v, f) in vartheta.iter_mut().zip(self.f_ref.col_as_slice(c)) {
                            *v += f * tc;
                        }
                    }
                }
            }
        }
    }

    /// An error unless the preview fits this horizon.
    pub fn check_preview(&self, preview: &ReferencePreview<'_>) -> Result<(), MpcError> {
        let finite = match preview {
            ReferencePreview::Zero => true,
            ReferencePreview::Hold(r) => {
                if r.len() != self.n {
                    return Err(MpcError::PreviewLength {
                        expected: self.n,
                        got: r.len(),
                    });
                }
                r.iter().all(|v| v.is_finite())
            }
            ReferencePreview::Horizon(t) => {
                if t.len() != self.n * self.p {
                    return Err(MpcError::PreviewLength {
                        expected: self.n * self.p,
                        got: t.len(),
                    });
                }
                t.iter().all(|v| v.is_finite())
            }
        };
        if finite {
            Ok(())
        } else {
            Err(MpcError::NonFinite("reference preview"))
        }
    }

    /// The predicted outputs `Z = Ψx + ΘΔU` (length 6p) for moves `du`
    /// (length 6m, `du[6i + j] = Δu_j(k+i)`).
    pub fn predict(&self, x: &AugState, du: &[f64], z: &mut [f64]) {
        let (nz, nu) = (self.n * self.p, self.n * self.m);
        assert_eq!(du.len(), nu);
        assert_eq!(z.len(), nz);
        z.fill(0.0);
        for c in 0..3 * self.n {
            for (zr, a) in z.iter_mut().zip(self.psi.col_as_slice(c)) {
                *zr += a * x[c];
            }
        }
        for (c, &dc) in du.iter().enumerate() {
            for (zr, a) in z.iter_mut().zip(self.theta.col_as_slice(c)) {
                *zr += a * dc;
            }
        }
    }

    /// The paper's cost (10) `‖Z − T‖²_Q + ‖ΔU‖²_R` of moves `du`.
    pub fn cost(&self, x: &AugState, preview: &ReferencePreview<'_>, du: &[f64]) -> f64 {
        let mut z = vec![0.0; self.n * self.p];
        self.predict(x, du, &mut z);
        let mut j = 0.0;
        for (r, zr) in z.iter().enumerate() {
            let t = match preview {
                ReferencePreview::Zero => 0.0,
                ReferencePreview::Hold(v) => v[r % self.n],
                ReferencePreview::Horizon(t) => t[r],
            };
            j += self.ywt[r % self.n] * (zr - t).powi(2);
        }
        for (r, d) in du.iter().enumerate() {
            j += self.uwt[r % self.n] * d * d;
        }
        j
    }
}

/// The unconstrained first move `Δu₀* = [H⁻¹ϑ/2]₀..₆` as precomputed gains:
/// `Δu₀* = K_T T − K_x x`. The controller's fallback and a test oracle.
#[derive(Clone, Debug)]
pub struct UnconstrainedMove {
    k_state: DMatrix<f64>,
    k_hold: DMatrix<f64>,
    k_ref: Mat<f64>,
}

impl UnconstrainedMove {
    /// Factors H once (Cholesky) and keeps the first n rows of
    /// `(2H)⁻¹F_x`, `(2H)⁻¹F_T` and their held-target sum.
    pub fn new(pred: &CondensedPrediction) -> Result<Self, MpcError> {
        let (n, nu) = (pred.n, pred.n * pred.m);
        let two_h = Mat::<f64>::from_fn(nu, nu, |r, c| 2.0 * pred.hessian[(r, c)]);
        let llt = two_h
            .llt(faer::Side::Lower)
            .map_err(|_| MpcError::Tuning("H is not positive definite".into()))?;
        use faer::linalg::solvers::Solve;
        let gx = llt.solve(pred.f_state.as_ref());
        let gt = llt.solve(pred.f_ref.as_ref());
        let gh = llt.solve(pred.f_hold.as_ref());
        Ok(Self {
            k_state: DMatrix::from_fn(n, gx.ncols(), |r, c| gx[(r, c)]),
            k_hold: DMatrix::from_fn(n, n, |r, c| gh[(r, c)]),
            k_ref: Mat::from_fn(n, gt.ncols(), |r, c| gt[(r, c)]),
        })
    }

    /// K_x (n × 3n): `Δu₀* = −K_x x` for T = 0.
    pub fn state_gain(&self) -> &DMatrix<f64> {
        &self.k_state
    }

    /// The unconstrained first move for state `x` and target `preview`
    /// (allocation-free; a Horizon preview must have length 6p).
    pub fn first_move(&self, x: &AugState, preview: &ReferencePreview<'_>) -> JointVector {
        let n = self.k_state.nrows();
        let mut du = JointVector::zeros(n);
        super::model::mul_add(&self.k_state, x, &mut du);
        du = -du;
        match preview {
            ReferencePreview::Zero => {}
            ReferencePreview::Hold(r) => super::model::mul_add(&self.k_hold, r, &mut du),
            ReferencePreview::Horizon(t) => {
                for (c, &tc) in t.iter().enumerate() {
                    for j in 0..n {
                        du[j] += self.k_ref[(j, c)] * tc;
                    }
                }
            }
        }
        du
    }
}
