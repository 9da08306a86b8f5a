//! A physically consistent arm from an estimate of the base parameters:
//! every link's 4×4 pseudo-inertia `J = [Σ h; hᵀ m]` (Σ = ∫ r rᵀ dm, h =
//! m c) positive semidefinite (Wensing, Kim & Slotine 2017), and armature,
//! viscous and Coulomb friction of the right sign.
//!
//! Each link is parametrised by the log-Cholesky factor of its
//! pseudo-inertia (Rucker & Wensing 2022, "Smooth parameterization of
//! rigid-body inertia"), `J = U Uᵀ` with U upper triangular of positive
//! diagonal, so every parameter vector is a physical body; the joint terms
//! are kept within their bounds by projection. Levenberg–Marquardt then
//! minimises the estimate's own χ², `‖R (B π − π̂_b)‖²` with `RᵀR` the
//! information matrix of the weighted least squares (so this is the
//! consistent least-squares fit of the same data), plus a small pull
//! towards the nominal standard parameters that settles what the data
//! cannot see. The issue asked for an SDP on Clarabel's PSD cone: Clarabel
//! builds its PSD cones only with its `sdp` feature, which links a system
//! BLAS and LAPACK, and the crate builds with the Rust toolchain alone; the
//! parametrisation gives the same constraint set's interior without them.

use nalgebra::{DMatrix, DVector, Matrix4};

use super::base::BaseParameters;
use super::regressor::{Regressor, INERTIAL_PER_LINK};

/// Levenberg–Marquardt iterations at most (each ~1 ms for 7 joints).
const MAX_ITERATIONS: usize = 2000;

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
    /// Levenberg–Marquardt iterations taken.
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

/// θ (α, d1, d2, d3, s12, s23, s13, t1, t2, t3) → the ten parameters.
fn from_log_cholesky(t: &[f64]) -> [f64; 10] {
    let e = t[0].exp();
    let u = Matrix4::new(
        t[1].exp(),
        t[4],
        t[6],
        t[7],
        0.0,
        t[2].exp(),
        t[5],
        t[8],
        0.0,
        0.0,
        t[3].exp(),
        t[9],
        0.0,
        0.0,
        0.0,
        1.0,
    ) * e;
    link_parameters(&(u * u.transpose()))
}

/// The log-Cholesky θ of the nearest positive definite pseudo-inertia to
/// `p`'s (eigenvalues floored at `floor` of the largest).
fn to_log_cholesky(p: &[f64], floor: f64) -> [f64; 10] {
    let j = pseudo_inertia(p);
    let eig = j.symmetric_eigen();
    let top = eig.eigenvalues.max().max(1e-9);
    let clamped = eig.eigenvalues.map(|v| v.max(floor * top));
    let j = eig.eigenvectors * Matrix4::from_diagonal(&clamped) * eig.eigenvectors.transpose();
    // J = U Uᵀ, U upper: the Cholesky factor of J with rows and columns
    // reversed.
    let rev = Matrix4::from_fn(|r, c| j[(3 - r, 3 - c)]);
    let l = match rev.cholesky() {
        Some(c) => c.l(),
        None => Matrix4::identity() * top.sqrt(),
    };
    let u = Matrix4::from_fn(|r, c| l[(3 - r, 3 - c)]);
    let e = u[(3, 3)];
    let un = u / e;
    [
        e.ln(),
        un[(0, 0)].ln(),
        un[(1, 1)].ln(),
        un[(2, 2)].ln(),
        un[(0, 1)],
        un[(1, 2)],
        un[(0, 2)],
        un[(0, 3)],
        un[(1, 3)],
        un[(2, 3)],
    ]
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
    // Variables: θ per link (10 n), then the joint terms as they are.
    // Started from the nominal, each link projected onto the bodies and
    // each joint term onto its bounds. (Starting from the estimate
    // realised with the nominal's dependent parameters starts at a lower
    // cost but ended in a worse minimum on the PUMA 560.)
    let start_from = |pi0: &[f64]| -> Vec<f64> {
        let mut x: Vec<f64> = Vec::with_capacity(p);
        for l in 0..n {
            x.extend(to_log_cholesky(
                &pi0[l * INERTIAL_PER_LINK..(l + 1) * INERTIAL_PER_LINK],
                1e-6,
            ));
        }
        for (k, &(lo, hi)) in bounds.iter().enumerate() {
            x.push(pi0[links + k].clamp(lo, hi));
        }
        x
    };
    let standard = |x: &[f64]| -> Vec<f64> {
        let mut pi = Vec::with_capacity(p);
        for l in 0..n {
            pi.extend(from_log_cholesky(
                &x[l * INERTIAL_PER_LINK..(l + 1) * INERTIAL_PER_LINK],
            ));
        }
        pi.extend_from_slice(&x[links..]);
        pi
    };
    let residual = |pi: &[f64]| -> DVector<f64> {
        let v = DVector::from_column_slice(pi);
        let top = &a * &v - &target;
        let mut res = DVector::zeros(r + p);
        res.rows_mut(0, r).copy_from(&top);
        for (c, w) in pull.iter().enumerate() {
            res[r + c] = w * (pi[c] - nominal[c]);
        }
        res
    };
    let cost = |pi: &[f64]| residual(pi).norm_squared();
    let mut x = start_from(nominal);
    let mut pi = standard(&x);
    let mut f = cost(&pi);
    let mut mu = 1e-3;
    let mut iterations = 0;
    for it in 0..MAX_ITERATIONS {
        iterations = it + 1;
        // dπ/dx: 10 × 10 blocks per link by central differences, identity
        // for the joint terms.
        let mut dpi = DMatrix::zeros(p, p);
        for l in 0..n {
            let at = l * INERTIAL_PER_LINK;
            for k in 0..INERTIAL_PER_LINK {
                let step = 1e-6 * x[at + k].abs().max(1.0);
                let mut t = x[at..at + INERTIAL_PER_LINK].to_vec();
                t[k] += step;
                let plus = from_log_cholesky(&t);
                t[k] -= 2.0 * step;
                let minus = from_log_cholesky(&t);
                for c in 0..INERTIAL_PER_LINK {
                    dpi[(at + c, at + k)] = (plus[c] - minus[c]) / (2.0 * step);
                }
            }
        }
        for k in links..p {
            dpi[(k, k)] = 1.0;
        }
        let mut jac = DMatrix::zeros(r + p, p);
        jac.rows_mut(0, r).copy_from(&(&a * &dpi));
        for (c, w) in pull.iter().enumerate() {
            let row = dpi.row(c) * *w;
            jac.row_mut(r + c).copy_from(&row);
        }
        let res = residual(&pi);
        let grad = jac.transpose() * &res;
        // Joint terms held at a bound the gradient pushes against.
        let free: Vec<bool> = (0..p)
            .map(|k| {
                if k < links {
                    return true;
                }
                let (lo, hi) = bounds[k - links];
                !((x[k] <= lo && grad[k] > 0.0) || (x[k] >= hi && grad[k] < 0.0))
            })
            .collect();
        let jtj = jac.transpose() * &jac;
        let mut improved = false;
        for _ in 0..20 {
            let mut h = jtj.clone();
            let mut g = grad.clone();
            for k in 0..p {
                if free[k] {
                    h[(k, k)] += mu * jtj[(k, k)].max(1e-12);
                } else {
                    h.row_mut(k).fill(0.0);
                    h.column_mut(k).fill(0.0);
                    h[(k, k)] = 1.0;
                    g[k] = 0.0;
                }
            }
            let Some(step) = h.cholesky().map(|c| c.solve(&(-&g))) else {
                mu *= 10.0;
                continue;
            };
            let mut trial = x.clone();
            for k in 0..p {
                trial[k] += step[k];
                if k >= links {
                    let (lo, hi) = bounds[k - links];
                    trial[k] = trial[k].clamp(lo, hi);
                }
            }
            let tpi = standard(&trial);
            let tf = cost(&tpi);
            if tf.is_finite() && tf < f {
                let gain = f - tf;
                x = trial;
                pi = tpi;
                f = tf;
                mu = (mu * 0.3).max(1e-12);
                improved = gain > 1e-12 * f.max(1e-300);
                break;
            }
            mu *= 10.0;
        }
        if !improved {
            break;
        }
    }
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

#[cfg(test)]
mod tests {
    use super::*;

    /// θ → J → θ round-trips, and every θ is a body (J ≻ 0).
    #[test]
    fn log_cholesky_round_trips() {
        let p = [2.0, 0.1, -0.05, 0.3, 0.2, 0.01, 0.25, -0.02, 0.03, 0.1];
        let t = to_log_cholesky(&p, 1e-9);
        let back = from_log_cholesky(&t);
        for (a, b) in p.iter().zip(&back) {
            assert!((a - b).abs() < 1e-12, "{a} vs {b}");
        }
        let q = from_log_cholesky(&[-3.0, 1.0, -2.0, 0.5, 4.0, -1.0, 2.0, 0.3, 0.2, -0.1]);
        assert!(pseudo_inertia(&q).symmetric_eigenvalues().min() > 0.0);
    }
}
