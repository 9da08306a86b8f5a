//! The base parameters: the combinations of standard parameters that the
//! regressor can identify at all (Gautier 1990, "Numerical calculation of
//! the base inertial parameters of robots").
//!
//! Some columns of Y never act (a base joint's mass), others only act in
//! combinations (the first joint's armature and its link's `Izz`). QR with
//! column pivoting of Y stacked over random states splits the columns into
//! `r` independent ones `π_b` and dependent ones `π_d` with
//! `Y_d = Y_b β`, so `Y π = Y_b (π_b + β π_d)`: the base parameters are
//! `π_b + β π_d`, and their regressor is Y's independent columns.

use faer::linalg::solvers::SolveLstsq;
use faer::Mat;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::regressor::Regressor;
use crate::robot::JointKind;

/// A coefficient of β below this, relative to the largest of its row (or
/// to one), is rounding, not a combination: it is dropped from the names
/// and set to zero.
const BETA_ZERO: f64 = 1e-9;

/// The pivot tolerance on the column-normalised regressor: a pivot below
/// `√ε` of the first is a dependent column. Random states put the
/// structural gap at ~1e-15 against ~1e-2 for the weakest independent
/// column (see `tests/fixtures/identify/`), so the threshold is far from
/// both.
const PIVOT_TOL: f64 = 1.5e-8;

/// The base parameters of a regressor: which standard parameters are
/// independent, and how the others fold into them.
#[derive(Clone, Debug)]
pub struct BaseParameters {
    /// Standard-parameter columns that are base parameters, ascending.
    independent: Vec<usize>,
    /// Standard-parameter columns folded into the base ones.
    dependent: Vec<usize>,
    /// `β`, r × d row-major: base k = π[independent[k]] + Σ_e β[k][e]
    /// π[dependent[e]].
    beta: Vec<f64>,
    /// One name per base parameter: the standard ones it combines.
    names: Vec<String>,
    /// Standard parameters with no effect on any torque.
    no_effect: Vec<usize>,
    /// The standard parameter names (the regressor's).
    standard_names: Vec<String>,
}

/// A coefficient for a name: 6 significant digits, no trailing zeros.
// `pub` only for its tests, outside the crate in tests/ (so that
// `cargo test` compiles the library once): not part of the API.
#[doc(hidden)]
pub fn coefficient(v: f64) -> String {
    let s = format!("{:.6e}", v.abs());
    let (mant, exp) = s.split_once('e').unwrap_or((&s, "0"));
    let exp: i32 = exp.parse().unwrap_or(0);
    if (-3..=4).contains(&exp) {
        let digits = (5 - exp).max(0) as usize;
        let t = format!("{:.*}", digits, v.abs());
        let t = if t.contains('.') {
            t.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            t
        };
        return t;
    }
    let mant = mant.trim_end_matches('0').trim_end_matches('.');
    format!("{mant}e{exp}")
}

impl BaseParameters {
    /// The base parameters of `reg`, from Y stacked over `samples` random
    /// states (seeded; q within the joint limits, or ±π where they are
    /// infinite; q̇, q̈ within ±2 so that Coulomb sees both signs).
    pub fn of_regressor(reg: &Regressor, samples: usize, seed: u64) -> Self {
        let n = reg.dof();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut q = Vec::with_capacity(samples);
        let mut qd = Vec::with_capacity(samples);
        let mut qdd = Vec::with_capacity(samples);
        for _ in 0..samples {
            let mut draw = |j: usize| {
                let joint = &reg.chain().joints[j];
                let [lo, hi] = joint.limits;
                let (lo, hi) = match (lo.is_finite() && hi.is_finite() && lo < hi, joint.kind) {
                    (true, _) => (lo, hi),
                    (false, JointKind::Revolute) => (-std::f64::consts::PI, std::f64::consts::PI),
                    (false, JointKind::Prismatic) => (-1.0, 1.0),
                };
                rng.gen_range(lo..=hi)
            };
            q.push((0..n).map(&mut draw).collect::<Vec<_>>());
            qd.push((0..n).map(|_| rng.gen_range(-2.0..2.0)).collect::<Vec<_>>());
            qdd.push((0..n).map(|_| rng.gen_range(-2.0..2.0)).collect::<Vec<_>>());
        }
        let y = reg.stacked(&q, &qd, &qdd);
        Self::of_matrix(&y, samples * n, reg.names())
    }

    /// The base parameters of a stacked regressor `y` (`rows` × names,
    /// row-major) whose columns are the standard parameters `names`.
    pub fn of_matrix(y: &[f64], rows: usize, names: &[String]) -> Self {
        let p = names.len();
        assert_eq!(y.len(), rows * p, "regressor size");
        // Unit-norm columns, so the pivots compare directions, not units.
        let norms: Vec<f64> = (0..p)
            .map(|c| (0..rows).map(|r| y[r * p + c].powi(2)).sum::<f64>().sqrt())
            .collect();
        let scale = norms
            .iter()
            .fold(0.0f64, |a, b| a.max(*b))
            .max(f64::MIN_POSITIVE);
        let live: Vec<usize> = (0..p).filter(|&c| norms[c] > 1e-13 * scale).collect();
        let no_effect: Vec<usize> = (0..p).filter(|c| !live.contains(c)).collect();
        let a = Mat::<f64>::from_fn(rows, live.len(), |r, k| y[r * p + live[k]] / norms[live[k]]);
        let qr = a.col_piv_qr();
        let r_factor = qr.thin_R();
        let (order, _) = qr.P().arrays();
        let first = r_factor[(0, 0)].abs();
        let rank = (0..live.len().min(rows))
            .take_while(|&k| r_factor[(k, k)].abs() > PIVOT_TOL * first)
            .count();
        // In column order (link by link), not pivot order: the pivot order
        // means nothing to a reader of the names.
        let mut independent: Vec<usize> = order[..rank].iter().map(|&k| live[k]).collect();
        independent.sort_unstable();
        let mut dependent: Vec<usize> = order[rank..].iter().map(|&k| live[k]).collect();
        dependent.extend(&no_effect);
        dependent.sort_unstable();
        // β from least squares Y_b β = Y_d (exact up to rounding: Y_d lies in
        // the span of Y_b by construction).
        let yb = Mat::<f64>::from_fn(rows, rank, |r, k| y[r * p + independent[k]]);
        let yd = Mat::<f64>::from_fn(rows, dependent.len(), |r, e| y[r * p + dependent[e]]);
        let beta_mat = if rank > 0 && !dependent.is_empty() {
            yb.qr().solve_lstsq(&yd)
        } else {
            Mat::zeros(rank, dependent.len())
        };
        let d = dependent.len();
        let mut beta = vec![0.0; rank * d];
        let mut base_names = Vec::with_capacity(rank);
        for k in 0..rank {
            let row_max = (0..d).fold(1.0f64, |a, e| a.max(beta_mat[(k, e)].abs()));
            let mut name = names[independent[k]].clone();
            for e in 0..d {
                let b = beta_mat[(k, e)];
                if b.abs() <= BETA_ZERO * row_max {
                    continue;
                }
                beta[k * d + e] = b;
                let sign = if b < 0.0 { " - " } else { " + " };
                let c = coefficient(b);
                if c == "1" {
                    name.push_str(&format!("{sign}{}", names[dependent[e]]));
                } else {
                    name.push_str(&format!("{sign}{c} {}", names[dependent[e]]));
                }
            }
            base_names.push(name);
        }
        BaseParameters {
            independent,
            dependent,
            beta,
            names: base_names,
            no_effect,
            standard_names: names.to_vec(),
        }
    }

    /// Number of base parameters (the rank of the regressor).
    pub fn rank(&self) -> usize {
        self.independent.len()
    }

    /// Number of standard parameters.
    pub fn standard_count(&self) -> usize {
        self.standard_names.len()
    }

    /// The name of each base parameter, saying which standard parameters
    /// it combines: `"Izz1 + Ia1 + 0.1 mx2 - …"`.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// The standard-parameter column of each base parameter's leading term
    /// (its column of Y is the base regressor's column).
    pub fn independent(&self) -> &[usize] {
        &self.independent
    }

    /// Standard parameters that act on no torque at all (zero columns).
    pub fn no_effect(&self) -> Vec<&str> {
        self.no_effect
            .iter()
            .map(|&c| self.standard_names[c].as_str())
            .collect()
    }

    /// The base parameters of a standard parameter vector: `π_b + β π_d`.
    pub fn from_standard(&self, pi: &[f64]) -> Vec<f64> {
        assert_eq!(pi.len(), self.standard_count(), "standard parameter count");
        let d = self.dependent.len();
        self.independent
            .iter()
            .enumerate()
            .map(|(k, &c)| {
                pi[c]
                    + self
                        .dependent
                        .iter()
                        .enumerate()
                        .map(|(e, &dc)| self.beta[k * d + e] * pi[dc])
                        .sum::<f64>()
            })
            .collect()
    }

    /// A standard parameter vector with these base parameters: the
    /// dependent ones at `reference`'s values (e.g. a nominal model), the
    /// independent ones solved so that [`Self::from_standard`] gives `base`.
    pub fn to_standard(&self, base: &[f64], reference: &[f64]) -> Vec<f64> {
        assert_eq!(base.len(), self.rank(), "base parameter count");
        let mut pi = reference.to_vec();
        let now = self.from_standard(reference);
        for (k, &c) in self.independent.iter().enumerate() {
            pi[c] += base[k] - now[k];
        }
        pi
    }

    /// The base regressor's rows from Y's rows (`rows` × standard,
    /// row-major): its independent columns, into `out` (`rows` × rank).
    pub fn select_columns(&self, y: &[f64], rows: usize, out: &mut [f64]) {
        let (p, r) = (self.standard_count(), self.rank());
        assert_eq!(y.len(), rows * p, "regressor size");
        assert_eq!(out.len(), rows * r, "base regressor size");
        for (src, dst) in y.chunks_exact(p).zip(out.chunks_exact_mut(r)) {
            for (d, &c) in dst.iter_mut().zip(&self.independent) {
                *d = src[c];
            }
        }
    }
}

/// The base parameters that a stacked base regressor `yb` (`rows` × r,
/// row-major) cannot identify, by name: empty when its columns are
/// independent. Pivoted QR on the normalised columns; the columns left
/// after the rank are the ones the data do not separate from the others.
pub fn unexcited(yb: &[f64], rows: usize, names: &[String]) -> Vec<String> {
    let r = names.len();
    assert_eq!(yb.len(), rows * r, "base regressor size");
    let norms: Vec<f64> = (0..r)
        .map(|c| (0..rows).map(|k| yb[k * r + c].powi(2)).sum::<f64>().sqrt())
        .collect();
    let scale = norms.iter().fold(0.0f64, |a, b| a.max(*b));
    if scale == 0.0 || !scale.is_finite() {
        return names.to_vec();
    }
    let mut missing: Vec<usize> = (0..r).filter(|&c| norms[c] <= 1e-13 * scale).collect();
    let live: Vec<usize> = (0..r).filter(|c| !missing.contains(c)).collect();
    let a = Mat::<f64>::from_fn(rows, live.len(), |k, c| {
        yb[k * r + live[c]] / norms[live[c]]
    });
    let qr = a.col_piv_qr();
    let rf = qr.thin_R();
    let (order, _) = qr.P().arrays();
    let size = live.len().min(rows);
    let first = if size > 0 { rf[(0, 0)].abs() } else { 0.0 };
    let rank = (0..size)
        .take_while(|&k| rf[(k, k)].abs() > PIVOT_TOL * first)
        .count();
    missing.extend(order[rank..].iter().map(|&k| live[k]));
    missing.sort_unstable();
    missing.into_iter().map(|c| names[c].clone()).collect()
}
