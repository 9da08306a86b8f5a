//! Judging a solver's solution that differs from the reference's.
//!
//! Two correct solvers can return points more than [`DEVIATION_TOLERANCE`]
//! apart: where P is ill-conditioned (cond ≈ 2e7 at p = 1500) the objective
//! is nearly flat along some directions, and the reference (an
//! interior-point method stopped at a duality gap) is itself only that close
//! to the optimum along them. The distance alone then cannot say which
//! point is wrong. So a step whose θ is more than [`DEVIATION_TOLERANCE`]
//! from the reference's is judged on that step's QP by what makes a point a
//! solution:
//!
//! - **objective**: `f(θ) = ½θᵀPθ + qᵀθ` no worse than the reference's,
//!   `f(θ) − f(θ_ref) ≤ OBJECTIVE_TOLERANCE · s`, with the scale
//!   `s = max(1, |½θ_refᵀPθ_ref| + |qᵀθ_ref|)` (the size of the terms, so
//!   that an optimum near f = 0 is not judged on rounding);
//! - **feasibility**: every row held, `Ω_rθ − ω_r ≤ ROW_TOLERANCE`.
//!
//! A point that passes both is as good a solution as the reference's; one
//! that fails either is wrong, and the report says which check failed.
//!
//! The QP of a step comes from a [`StepQps`]: for the paper's controller
//! every solver solves the same recorded QPs ([`PlainQps`]); for a
//! torque-aware one each solver's controller follows its own solutions, so
//! its QPs are its own, recorded as it ran ([`RecordedQps`]), and the
//! reference's θ is evaluated on them too.

use faer::MatRef;
use serde::Serialize;

use super::replay::{max_deviation, QpFormer, SolverRun};
use super::sequence::{QpSequence, RecordedQps};
use crate::qp::QpStatus;

/// A solver whose θ is within this of the reference's on every step is
/// correct without further checks; a step further off is judged on its QP
/// by objective and feasibility (this module), and the solver is wrong
/// only if a judged step fails one of them. The solvers stop at 1e-9
/// (primal feasibility, duality gap); 1e-6 in θ leaves room for the
/// conditioning of P (cond ≈ 2e7 at p = 1500), beyond which the distance
/// alone cannot tell a wrong point from an inexact reference.
pub const DEVIATION_TOLERANCE: f64 = 1e-6;

/// How much worse than the reference's a judged point's objective may be,
/// relative to the scale of the objective's terms (module doc). The
/// reference stops at a relative duality gap of 1e-11
/// ([`super::REFERENCE_TOLERANCE`]; 1e-13 for torque-aware QPs) and the
/// objective's rounding is ~1e-15 of that scale, so a correct point is
/// never more than ~1e-11 worse; 1e-9 is the solvers' own stopping
/// tolerance. A wrong active set costs ½δᵀPδ for a deviation δ, far more
/// than 1e-9 of the scale for a δ that matters (δ = 1e-5 rad/s² against
/// P's largest eigenvalues of ~1e6 is ~1e-4).
pub const OBJECTIVE_TOLERANCE: f64 = 1e-9;

/// How far a judged point may violate a row, `Ω_rθ − ω_r`, in the row's
/// units (rad for output rows, rad/s² for u and Δu, N·m for torque rows):
/// ten times the solvers' primal tolerance (1e-9, `qp.tolerance`), which
/// leaves room for the rounding of `Ω_rθ` (~1e-13 here) and nothing for a
/// violated bound.
pub const ROW_TOLERANCE: f64 = 1e-8;

/// One step's QP, `min ½θᵀPθ + qᵀθ s.t. Ωθ ≤ ω`.
#[derive(Clone, Copy, Debug)]
pub struct SampleQp<'a> {
    /// P (n_var × n_var).
    pub hessian: MatRef<'a, f64>,
    /// Ω (n_rows × n_var).
    pub constraints: MatRef<'a, f64>,
    /// q (n_var).
    pub q: &'a [f64],
    /// ω (n_rows).
    pub omega: &'a [f64],
}

impl SampleQp<'_> {
    /// `(½θᵀPθ, qᵀθ)`, the objective's two terms.
    pub fn objective_terms(&self, theta: &[f64]) -> (f64, f64) {
        let n = theta.len();
        let mut quad = 0.0;
        for c in 0..n {
            let col = self.hessian.col(c);
            let mut s = 0.0;
            for r in 0..n {
                s += col[r] * theta[r];
            }
            quad += theta[c] * s;
        }
        let lin: f64 = self.q.iter().zip(theta).map(|(a, b)| a * b).sum();
        (0.5 * quad, lin)
    }

    /// The objective `½θᵀPθ + qᵀθ`.
    pub fn objective(&self, theta: &[f64]) -> f64 {
        let (quad, lin) = self.objective_terms(theta);
        quad + lin
    }

    /// The largest `Ω_rθ − ω_r` over the rows (−∞ without rows; NaN if a
    /// value is not finite).
    pub fn max_violation(&self, theta: &[f64]) -> f64 {
        let om = self.constraints;
        let mut worst = f64::NEG_INFINITY;
        for r in 0..om.nrows() {
            let mut s = 0.0;
            for (c, t) in theta.iter().enumerate() {
                s += om[(r, c)] * t;
            }
            let v = s - self.omega[r];
            if v.is_nan() {
                return f64::NAN;
            }
            worst = worst.max(v);
        }
        worst
    }
}

/// The QPs of a sequence, one per timed step.
pub trait StepQps {
    /// The QP of step `k`, if known (a step without one cannot be judged
    /// and fails both checks).
    fn qp(&mut self, k: usize) -> Option<SampleQp<'_>>;
}

/// The recorded QPs of the paper's controller: P and Ω constant, q and ω
/// formed from each recorded sample as the controller forms them.
pub struct PlainQps<'a> {
    former: QpFormer,
    seq: &'a QpSequence,
    q: Vec<f64>,
    omega: Vec<f64>,
}

impl<'a> PlainQps<'a> {
    /// The QPs of `seq`, formed by `former` (built from `seq.settings`).
    pub fn new(former: QpFormer, seq: &'a QpSequence) -> Self {
        let cons = former.constraints();
        PlainQps {
            q: vec![0.0; cons.n_var()],
            omega: vec![0.0; cons.n_rows()],
            former,
            seq,
        }
    }
}

impl StepQps for PlainQps<'_> {
    fn qp(&mut self, k: usize) -> Option<SampleQp<'_>> {
        self.former
            .form(self.seq.samples.get(k)?, &mut self.q, &mut self.omega);
        let data = self.former.constraints().qp_data();
        Some(SampleQp {
            hessian: data.hessian.as_ref(),
            constraints: data.constraints.as_ref(),
            q: &self.q,
            omega: &self.omega,
        })
    }
}

impl StepQps for RecordedQps {
    fn qp(&mut self, k: usize) -> Option<SampleQp<'_>> {
        if k >= self.steps() {
            return None;
        }
        self.load_rows(k);
        let (n, nr) = (self.n_var(), self.n_rows());
        Some(SampleQp {
            hessian: self.hessian.as_ref(),
            constraints: self.constraints.as_ref(),
            q: &self.q[k * n..(k + 1) * n],
            omega: &self.omega[k * nr..(k + 1) * nr],
        })
    }
}

/// No QPs: every judged step fails both checks (for a run whose QPs were
/// not recorded).
#[derive(Clone, Copy, Debug, Default)]
pub struct NoQps;

impl StepQps for NoQps {
    fn qp(&mut self, _k: usize) -> Option<SampleQp<'_>> {
        None
    }
}

/// What judging a run against the reference found.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Judgement {
    /// Steps whose θ is more than [`DEVIATION_TOLERANCE`] from the
    /// reference's (both optimal), each judged on its QP.
    pub judged_steps: usize,
    /// Judged steps whose objective is worse than the reference's by more
    /// than [`OBJECTIVE_TOLERANCE`] of the scale.
    pub objective_failures: usize,
    /// Judged steps with a row violated by more than [`ROW_TOLERANCE`].
    pub row_failures: usize,
    /// The largest `(f(θ) − f(θ_ref)) / s` over the judged steps (negative:
    /// the solver's point is better); `None` when no step was judged.
    pub objective_excess: Option<f64>,
    /// The largest row violation `max(0, Ω_rθ − ω_r)` over the judged
    /// steps; `None` when no step was judged.
    pub row_violation: Option<f64>,
    /// The first step that failed a check.
    pub first_failure: Option<usize>,
}

impl Judgement {
    /// Which check failed: `""`, `"objective"`, `"feasibility"` or
    /// `"objective+feasibility"`.
    pub fn wrong_by(&self) -> &'static str {
        match (self.objective_failures > 0, self.row_failures > 0) {
            (false, false) => "",
            (true, false) => "objective",
            (false, true) => "feasibility",
            (true, true) => "objective+feasibility",
        }
    }
}

/// Judges `run` (θ per step, steps × n_var) against `reference` on the QPs
/// of `qps`, over the steps both solved optimally (module doc).
pub fn judge(run: &SolverRun, reference: &SolverRun, qps: &mut dyn StepQps) -> Judgement {
    let mut j = Judgement::default();
    let n_steps = run.status.len().min(reference.status.len());
    if n_steps == 0 {
        return j;
    }
    let n_var = run.theta.len() / run.status.len().max(1);
    for k in 0..n_steps {
        if run.status[k] != QpStatus::Optimal || reference.status[k] != QpStatus::Optimal {
            continue;
        }
        let theta = &run.theta[k * n_var..(k + 1) * n_var];
        let theta_ref = &reference.theta[k * n_var..(k + 1) * n_var];
        let dev = max_deviation(theta, theta_ref);
        if dev <= DEVIATION_TOLERANCE {
            continue;
        }
        j.judged_steps += 1;
        let (excess, violation) = match qps.qp(k) {
            Some(qp) => {
                let (quad, lin) = qp.objective_terms(theta_ref);
                let scale = (quad.abs() + lin.abs()).max(1.0);
                let excess = (qp.objective(theta) - (quad + lin)) / scale;
                (excess, qp.max_violation(theta).max(0.0))
            }
            None => (f64::NAN, f64::NAN),
        };
        // NaN (no QP to judge on) counts as bad.
        let bad_objective = excess.is_nan() || excess > OBJECTIVE_TOLERANCE;
        let bad_rows = violation.is_nan() || violation > ROW_TOLERANCE;
        j.objective_failures += usize::from(bad_objective);
        j.row_failures += usize::from(bad_rows);
        if (bad_objective || bad_rows) && j.first_failure.is_none() {
            j.first_failure = Some(k);
        }
        let worse = |old: Option<f64>, new: f64| {
            Some(match old {
                Some(o) if new <= o => o,
                _ => new,
            })
        };
        j.objective_excess = worse(j.objective_excess, excess);
        j.row_violation = worse(j.row_violation, violation);
    }
    j
}
