//! A physically consistent arm from an estimate of the base parameters:
//! every link's 4×4 pseudo-inertia `J = [Σ h; hᵀ m]` (Σ = ∫ r rᵀ dm, h =
//! m c) positive semidefinite (Wensing, Kim & Slotine 2017), and armature,
//! viscous and Coulomb friction of the right sign.
//!
//! It is the semidefinite program of that paper: the estimate's own χ²,
//! `‖R (B π − π̂_b)‖²` with `RᵀR` the information matrix of the weighted
//! least squares (so this is the consistent least-squares fit of the same
//! data), plus a small pull towards the nominal standard parameters that
//! settles what the data cannot see, over the PSD pseudo-inertias and the
//! bounds. It is solved by a primal log-det barrier method (Boyd &
//! Vandenberghe 2004, §11.3; the path an SDP interior-point solver
//! follows): Newton steps on `t·χ²(π) − Σ log det J_l(π) − Σ log(bound
//! slack)` for a rising t, each a dense solve of the p standard
//! parameters. The problem is convex, so the path leads to its global
//! minimum; the gap left is (4 · links + bounds) / t in χ² units. The issue
//! asked for Clarabel's PSD cone: Clarabel builds its PSD cones only with
//! its `sdp` feature, which links a system BLAS and LAPACK (its backends
//! are Accelerate, MKL, netlib, OpenBLAS or R's), and the crate builds
//! with the Rust toolchain alone.

use nalgebra::{DMatrix, DVector, Matrix4};

use super::base::BaseParameters;
use super::regressor::{Regressor, INERTIAL_PER_LINK};

/// Newton steps at most over the whole barrier path (each ~0.1 ms for 7
/// joints; the path takes ~100).
const MAX_NEWTON_STEPS: usize = 2000;

/// Factor on t from one centring to the next.
const T_FACTOR: f64 = 10.0;

/// The path ends when the gap (barrier terms / t) is below this fraction of
/// the χ² (or of 1, when the χ² is below 1): far below what separates two
/// estimates statistically (a χ² difference of 1).
const GAP_TOLERANCE: f64 = 1e-7;

/// A centring ends when half the Newton decrement λ² is below this (the
/// centring objective is self-concordant, so λ² is scale-free; Boyd &
/// Vandenberghe's usual 1e-5 … 1e-8), or when a step's predicted decrease
/// is below the rounding of the objective's value.
const CENTRING_TOLERANCE: f64 = 1e-8;

/// Newton steps at most in one centring.
const CENTRING_STEPS: usize = 50;

/// The consistent estimate.
#[derive(Clone, Debug, PartialEq)]
pub struct Consistent {
    /// Standard parameters (the regressor's columns), physical.
    pub standard: Vec<f64>,
    /// Their base parameters.
    pub base: Vec<f64>,
    /// The χ² of `base` against the estimate: Σ over the information
    /// matrix, 0 when the estimate itself is physical.
    pub chi2: f64,
    /// Smallest eigenvalue of each link's pseudo-inertia.
    pub min_eigenvalues: Vec<f64>,
    /// Newton steps taken along the barrier path.
    pub iterations: usize,
}

/// A link's ten parameters `[m, mx, my, mz, Ixx, Ixy, Iyy, Ixz, Iyz, Izz]`
/// (inertia about the joint-frame origin) as its pseudo-inertia.
pub fn pseudo_inertia(p: &[f64]) -> Matrix4<f64> {
    let i = nalgebra::Matrix3::new(p[4], p[5], p[7], p[5], p[6], p[8], p[7], p[8], p[9]);
    let sigma = nalgebra::Matrix3::identity() * (0.5 * i.trace()) - i;
    let mut j = Matrix4::zeros();
    j.fixed_view_mut::<3, 3>(0, 0).copy_from(&sigma);
    for k in 0..3 {
        j[(k, 3)] = p[1 + k];
        j[(3, k)] = p[1 + k];
    }
    j[(3, 3)] = p[0];
    j
}

/// The ten parameters of a pseudo-inertia.
fn link_parameters(j: &Matrix4<f64>) -> [f64; 10] {
    let sigma = j.fixed_view::<3, 3>(0, 0).into_owned();
    let i = nalgebra::Matrix3::identity() * sigma.trace() - sigma;
    [
        j[(3, 3)],
        j[(0, 3)],
        j[(1, 3)],
        j[(2, 3)],
        i[(0, 0)],
        i[(0, 1)],
        i[(1, 1)],
        i[(0, 2)],
        i[(1, 2)],
        i[(2, 2)],
    ]
}

/// The ten parameters of the nearest pseudo-inertia to `p`'s with every
/// eigenvalue at least `floor` of its largest: a strictly feasible start.
// `pub` only for its tests, outside the crate in tests/ (so that
// `cargo test` compiles the library once): not part of the API.
#[doc(hidden)]
pub fn projected(p: &[f64], floor: f64) -> [f64; 10] {
    let eig = pseudo_inertia(p).symmetric_eigen();
    let top = eig.eigenvalues.max().max(1e-9);
    let clamped = eig.eigenvalues.map(|v| v.max(floor * top));
    link_parameters(
        &(eig.eigenvectors * Matrix4::from_diagonal(&clamped) * eig.eigenvectors.transpose()),
    )
}

/// The bounds of a per-joint term: armature, viscous and `Fc+` ≥ 0, `Fc-`
/// ≤ 0, the offset free.
fn joint_bounds(reg: &Regressor) -> Vec<(f64, f64)> {
    let n = reg.dof();
    let mut b = vec![(f64::NEG_INFINITY, f64::INFINITY); reg.per_joint_columns() * n];
    for j in 0..n {
        for (term, lo, hi) in [
            ("Ia", 0.0, f64::INFINITY),
            ("Fv", 0.0, f64::INFINITY),
            ("Fc+", 0.0, f64::INFINITY),
            ("Fc-", f64::NEG_INFINITY, 0.0),
        ] {
            if let Some(c) = reg.joint_column(j, term) {
                b[c - reg.inertial_columns()] = (lo, hi);
            }
        }
    }
    b
}

/// The consistent estimate nearest `estimate` (base parameters) in the
/// metric `sqrt_info` (r × r, row-major: `‖sqrt_info (b − estimate)‖²` is
/// the χ² of base parameters b), pulled weakly towards `nominal`
/// (standard parameters) where the data leave it free.
pub fn consistent_estimate(
    reg: &Regressor,
    base: &BaseParameters,
    estimate: &[f64],
    sqrt_info: &[f64],
    nominal: &[f64],
) -> Consistent {
    let (n, p, r) = (reg.dof(), reg.columns(), base.rank());
    let links = INERTIAL_PER_LINK * n;
    assert_eq!(sqrt_info.len(), r * r, "information factor size");
    // B (r × p): base parameters of each unit standard parameter.
    let mut bmat = DMatrix::zeros(r, p);
    let mut unit = vec![0.0; p];
    for c in 0..p {
        unit[c] = 1.0;
        for (k, v) in base.from_standard(&unit).into_iter().enumerate() {
            bmat[(k, c)] = v;
        }
        unit[c] = 0.0;
    }
    let rinfo = DMatrix::from_row_slice(r, r, sqrt_info);
    let a = &rinfo * &bmat; // r × p: χ² residual per standard parameter
    let target = &rinfo * DVector::from_column_slice(estimate);
    // The pull towards the nominal: 1e-8 of each parameter's own weight in
    // the χ² (the mean weight where the data give it none), so it decides
    // only among parameter vectors the data cannot tell apart.
    let diag: Vec<f64> = (0..p).map(|c| a.column(c).norm_squared()).collect();
    let mean = diag.iter().sum::<f64>() / p as f64;
    let pull: Vec<f64> = diag
        .iter()
        .map(|d| (1e-8 * d.max(1e-3 * mean)).sqrt())
        .collect();
    let bounds = joint_bounds(reg);
    // The quadratic: f(π) = ‖A π − target‖² + Σ pull² (π − nominal)², its
    // Hessian 2 Q. Its gradient is formed from the residual, not as
    // 2 (Q π − Aᵀ target): near the minimum those two cancel to many
    // digits, and the Newton decrement then never falls below rounding.
    let mut q = a.transpose() * &a;
    for (k, w) in pull.iter().enumerate() {
        q[(k, k)] += w * w;
    }
    let f = |pi: &DVector<f64>| -> f64 {
        let top = &a * pi - &target;
        top.norm_squared()
            + pull
                .iter()
                .enumerate()
                .map(|(k, w)| (w * (pi[k] - nominal[k])).powi(2))
                .sum::<f64>()
    };
    // ∂J/∂π of a link's ten parameters (J is linear in them).
    let units: Vec<Matrix4<f64>> = (0..INERTIAL_PER_LINK)
        .map(|k| {
            let mut e = [0.0; INERTIAL_PER_LINK];
            e[k] = 1.0;
            pseudo_inertia(&e)
        })
        .collect();
    // The barrier φ(π) and whether π is strictly inside.
    let barrier = |pi: &DVector<f64>| -> Option<f64> {
        let mut phi = 0.0;
        for l in 0..n {
            let at = l * INERTIAL_PER_LINK;
            let j = pseudo_inertia(&pi.as_slice()[at..at + INERTIAL_PER_LINK]);
            let chol = j.cholesky()?;
            phi -= 2.0 * chol.l().diagonal().map(f64::ln).sum();
        }
        for (k, &(lo, hi)) in bounds.iter().enumerate() {
            let v = pi[links + k];
            for slack in [v - lo, hi - v] {
                if slack.is_finite() {
                    if slack <= 0.0 {
                        return None;
                    }
                    phi -= slack.ln();
                }
            }
        }
        phi.is_finite().then_some(phi)
    };
    let barrier_terms = (4 * n
        + bounds
            .iter()
            .map(|(lo, hi)| usize::from(lo.is_finite()) + usize::from(hi.is_finite()))
            .sum::<usize>()) as f64;
    // A strictly feasible start: the nominal, or the estimate realised on
    // the nominal (its least change in the standard parameters), whichever
    // fits better, each link's pseudo-inertia moved inside the cone and each
    // joint term inside its bounds.
    let inside = |pi0: &DVector<f64>| -> DVector<f64> {
        let mut x = pi0.clone();
        for l in 0..n {
            let at = l * INERTIAL_PER_LINK;
            let link = projected(&pi0.as_slice()[at..at + INERTIAL_PER_LINK], 1e-6);
            x.rows_mut(at, INERTIAL_PER_LINK).copy_from_slice(&link);
        }
        for (k, &(lo, hi)) in bounds.iter().enumerate() {
            let v = &mut x[links + k];
            let margin = 1e-3 * v.abs().max(1e-2);
            if lo.is_finite() && *v < lo + margin {
                *v = lo + margin;
            }
            if hi.is_finite() && *v > hi - margin {
                *v = hi - margin;
            }
        }
        x
    };
    let nominal_v = DVector::from_column_slice(nominal);
    let realised = {
        // π = nominal + Bᵀ (B Bᵀ)⁻¹ (π̂ − B nominal).
        let miss = DVector::from_column_slice(estimate) - &bmat * &nominal_v;
        let bbt = &bmat * bmat.transpose();
        match bbt.cholesky() {
            Some(ch) => &nominal_v + bmat.transpose() * ch.solve(&miss),
            None => nominal_v.clone(),
        }
    };
    let mut pi = [inside(&nominal_v), inside(&realised)]
        .into_iter()
        .filter(|x| barrier(x).is_some())
        .min_by(|x, y| f(x).total_cmp(&f(y)))
        .unwrap_or_else(|| inside(&nominal_v));
    // t balances the barrier's pull with the χ²'s at the start.
    let mut t = barrier_terms / f(&pi).max(1e-12);
    let mut iterations = 0;
    'path: while iterations < MAX_NEWTON_STEPS {
        // Centring: Newton on t f + φ.
        for _ in 0..CENTRING_STEPS {
            if iterations >= MAX_NEWTON_STEPS {
                break 'path;
            }
            iterations += 1;
            let mut grad = a.transpose() * (&a * &pi - &target) * (2.0 * t);
            for (k, w) in pull.iter().enumerate() {
                grad[k] += 2.0 * t * w * w * (pi[k] - nominal[k]);
            }
            let mut hess = &q * (2.0 * t);
            for l in 0..n {
                let at = l * INERTIAL_PER_LINK;
                let j = pseudo_inertia(&pi.as_slice()[at..at + INERTIAL_PER_LINK]);
                let Some(jinv) = j.try_inverse() else {
                    break 'path;
                };
                let m: Vec<Matrix4<f64>> = units.iter().map(|e| jinv * e).collect();
                for a_ in 0..INERTIAL_PER_LINK {
                    grad[at + a_] -= m[a_].trace();
                    for b_ in 0..=a_ {
                        let h = (m[a_] * m[b_]).trace();
                        hess[(at + a_, at + b_)] += h;
                        if a_ != b_ {
                            hess[(at + b_, at + a_)] += h;
                        }
                    }
                }
            }
            for (k, &(lo, hi)) in bounds.iter().enumerate() {
                let v = pi[links + k];
                for (slack, sign) in [(v - lo, 1.0), (hi - v, -1.0)] {
                    if slack.is_finite() {
                        grad[links + k] -= sign / slack;
                        hess[(links + k, links + k)] += 1.0 / (slack * slack);
                    }
                }
            }
            // Equilibrated solve: the χ² part spans many decades.
            let d = hess.diagonal().map(|v| 1.0 / v.abs().max(1e-300).sqrt());
            let scaled = DMatrix::from_fn(p, p, |i, k| d[i] * hess[(i, k)] * d[k]);
            let rhs = -grad.component_mul(&d);
            let y = match scaled.clone().cholesky() {
                Some(ch) => ch.solve(&rhs),
                None => match scaled.lu().solve(&rhs) {
                    Some(y) => y,
                    None => break 'path,
                },
            };
            let step = y.component_mul(&d);
            let decrement = -grad.dot(&step);
            let phi0 = barrier(&pi).unwrap_or(f64::INFINITY);
            let value = t * f(&pi) + phi0;
            if !(decrement.is_finite() && decrement > 0.0)
                || decrement < 2.0 * CENTRING_TOLERANCE
                || decrement < 1e-13 * value.abs()
            {
                break;
            }
            // Backtracking inside the feasible set (Armijo, α = 0.25).
            let mut s_ = 1.0;
            let mut moved = false;
            for _ in 0..60 {
                let trial = &pi + &step * s_;
                if let Some(phi) = barrier(&trial) {
                    if t * f(&trial) + phi <= value - 0.25 * s_ * decrement {
                        pi = trial;
                        moved = true;
                        break;
                    }
                }
                s_ *= 0.5;
            }
            if !moved {
                break;
            }
        }
        if barrier_terms / t <= GAP_TOLERANCE * f(&pi).max(1.0) {
            break;
        }
        t *= T_FACTOR;
    }
    let pi: Vec<f64> = pi.iter().copied().collect();
    let base_values = base.from_standard(&pi);
    let d: Vec<f64> = base_values
        .iter()
        .zip(estimate)
        .map(|(a, b)| a - b)
        .collect();
    let chi2 = (&rinfo * DVector::from_column_slice(&d)).norm_squared();
    let min_eigenvalues = (0..n)
        .map(|l| {
            pseudo_inertia(&pi[l * INERTIAL_PER_LINK..(l + 1) * INERTIAL_PER_LINK])
                .symmetric_eigenvalues()
                .min()
        })
        .collect();
    Consistent {
        standard: pi,
        base: base_values,
        chi2,
        min_eigenvalues,
        iterations,
    }
}
