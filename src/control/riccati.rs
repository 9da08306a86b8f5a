//! The discrete algebraic Riccati equation (DARE), control form,
//!
//! ```text
//! X = AᵀXA − AᵀXB (R + BᵀXB)⁻¹ BᵀXA + Q,
//! ```
//!
//! solved for its stabilising solution by the structured doubling algorithm
//! (SDA; Chu, Fan, Lin 2005), which converges quadratically and needs no
//! eigenvector or Schur basis. The Kalman filter solves the dual (filter)
//! form through it with `(Aᵀ, Cᵀ, W, V)`; LQR outer loops use it directly.

use nalgebra::DMatrix;

/// Errors of [`solve_dare`].
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum RiccatiError {
    /// Matrix shapes do not fit together.
    #[error("DARE dimensions disagree: {0}")]
    Dimension(String),
    /// A matrix holds NaN or infinity.
    #[error("DARE data holds a non-finite entry")]
    NonFinite,
    /// R (or R + BᵀXB) is not positive definite.
    #[error("DARE: R + BᵀXB is not positive definite")]
    NotPositiveDefinite,
    /// A singular I + GH in the doubling: no stabilising solution (e.g. an
    /// unstabilisable or undetectable mode on the unit circle).
    #[error("DARE: the doubling iteration broke down (no stabilising solution?)")]
    Breakdown,
    /// No convergence within the iteration limit.
    #[error("DARE: no convergence in {0} doubling steps (residual {1:e})")]
    NoConvergence(usize, f64),
}

/// A solution of the DARE and its gain.
#[derive(Clone, Debug)]
pub struct DareSolution {
    /// The stabilising solution X (symmetric positive semidefinite).
    pub x: DMatrix<f64>,
    /// The gain `K = (R + BᵀXB)⁻¹BᵀXA`; `A − BK` is stable.
    pub gain: DMatrix<f64>,
    /// Doubling steps taken.
    pub iterations: usize,
    /// `‖residual(X)‖_F / ‖X‖_F`, see [`dare_residual`].
    pub relative_residual: f64,
}

/// The residual `AᵀXA − AᵀXB(R + BᵀXB)⁻¹BᵀXA + Q − X` of a candidate X.
pub fn dare_residual(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    x: &DMatrix<f64>,
) -> DMatrix<f64> {
    let xa = x * a;
    let btxa = b.transpose() * &xa;
    let s = r + b.transpose() * x * b;
    let k = s
        .clone()
        .cholesky()
        .map(|c| c.solve(&btxa))
        .unwrap_or_else(|| s.lu().solve(&btxa).unwrap_or(btxa.clone() * f64::NAN));
    a.transpose() * &xa - btxa.transpose() * k + q - x
}

/// Solves the DARE for (A n×n, B n×m, Q n×n symmetric ⪰ 0, R m×m ≻ 0).
///
/// Converged when the doubling step changes X by less than 1e-15 relative;
/// the returned `relative_residual` is checked by the caller's tolerance
/// (it is ~1e-15 for well-posed problems).
pub fn solve_dare(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<DareSolution, RiccatiError> {
    let n = a.nrows();
    let m = b.ncols();
    if a.ncols() != n || b.nrows() != n || q.shape() != (n, n) || r.shape() != (m, m) {
        return Err(RiccatiError::Dimension(format!(
            "A {:?}, B {:?}, Q {:?}, R {:?}",
            a.shape(),
            b.shape(),
            q.shape(),
            r.shape()
        )));
    }
    if [a, b, q, r]
        .iter()
        .any(|mat| mat.iter().any(|v| !v.is_finite()))
    {
        return Err(RiccatiError::NonFinite);
    }
    let r_chol = r
        .clone()
        .cholesky()
        .ok_or(RiccatiError::NotPositiveDefinite)?;
    // SDA: A₀ = A, G₀ = B R⁻¹ Bᵀ, H₀ = Q;
    // W = I + G H;  A' = A W⁻¹ A,  G' = G + A W⁻¹ G Aᵀ,  H' = H + Aᵀ H W⁻¹ A.
    // H → X quadratically when A − BK is stable.
    let id = DMatrix::<f64>::identity(n, n);
    let mut ak = a.clone();
    let mut gk = b * r_chol.solve(&b.transpose());
    gk = (&gk + gk.transpose()) * 0.5;
    let mut hk = (q + q.transpose()) * 0.5;
    const MAX_STEPS: usize = 100;
    let mut steps = 0;
    loop {
        steps += 1;
        let w = &id + &gk * &hk;
        let lu = w.lu();
        let w_inv_a = lu.solve(&ak).ok_or(RiccatiError::Breakdown)?;
        let w_inv_g = lu.solve(&gk).ok_or(RiccatiError::Breakdown)?;
        let a_next = &ak * &w_inv_a;
        let g_next = &gk + &ak * w_inv_g * ak.transpose();
        let h_next = &hk + ak.transpose() * &hk * &w_inv_a;
        let change = (&h_next - &hk).norm() / h_next.norm().max(f64::MIN_POSITIVE);
        ak = a_next;
        gk = (&g_next + g_next.transpose()) * 0.5;
        hk = (&h_next + h_next.transpose()) * 0.5;
        if !hk.iter().all(|v| v.is_finite()) {
            return Err(RiccatiError::Breakdown);
        }
        if change < 1e-15 || ak.norm() < 1e-300 {
            break;
        }
        if steps == MAX_STEPS {
            let res = dare_residual(a, b, q, r, &hk).norm() / hk.norm().max(f64::MIN_POSITIVE);
            return Err(RiccatiError::NoConvergence(steps, res));
        }
    }
    let x = hk;
    let s = r + b.transpose() * &x * b;
    let gain = s
        .cholesky()
        .ok_or(RiccatiError::NotPositiveDefinite)?
        .solve(&(b.transpose() * &x * a));
    let relative_residual = dare_residual(a, b, q, r, &x).norm() / x.norm().max(f64::MIN_POSITIVE);
    Ok(DareSolution {
        x,
        gain,
        iterations: steps,
        relative_residual,
    })
}

/// Spectral radius of a square matrix (largest |eigenvalue|); NaN if the
/// eigenvalue iteration fails.
///
/// By faer's Hessenberg–QR (nalgebra's Schur iteration has no iteration
/// limit and can spin forever on the defective, unit-circle matrices of
/// these models).
pub fn spectral_radius(a: &DMatrix<f64>) -> f64 {
    let m = faer::Mat::<f64>::from_fn(a.nrows(), a.ncols(), |r, c| a[(r, c)]);
    match m.eigenvalues() {
        Ok(ev) => ev.iter().map(|z| z.re.hypot(z.im)).fold(0.0, f64::max),
        Err(_) => f64::NAN,
    }
}
