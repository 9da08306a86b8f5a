//! The constraints (21) of the predictive controller as `Ωθ ≤ ω`: the
//! constant Ω (and the Hessian with the slack block) in a [`QpData`] built
//! once, and per sample the right-hand side [`MpcRhs`], affine in x and
//! u(k−1).
//!
//! # Decision vector
//! `θ = [ΔU; s]`: the 6m moves (`θ[6i + j] = Δu_j(k+i)`), then, for soft
//! output constraints, one slack per joint and direction that has a finite
//! output bound (upper slacks of joints 0..5 first, then lower ones; a joint
//! without a bound has no slack). So the leading 6m × 6m block of P is 2H.
//!
//! # Rows, in block order (each block time-major, joint fastest, over the
//! joints whose bound is finite; an infinite bound emits no rows)
//! | block | rows | Ω | ω |
//! |---|---|---|---|
//! | u_up | 6m | L | u_max − u(k−1) |
//! | u_lo | 6m | −L | −u_min + u(k−1) |
//! | du_up | 6m | I | Δu_max |
//! | du_lo | 6m | −I | Δu_max |
//! | z_up | 6p | Θ (− s_up,j) | z_max − Ψx |
//! | z_lo | 6p | −Θ (− s_lo,j) | −z_min + Ψx |
//! | slack | n_s | −I on s | 0 |
//!
//! (L is the block lower triangle of 6 × 6 identities:
//! `u(k+i) = u(k−1) + Σ_{l≤i} Δu(k+l)`.) Same order and signs as the
//! reference QPs (tests/fixtures/qp/README.md) with hard output constraints.
//!
//! # Soft output constraints (Maciejowski 2002, §3.4)
//! The penalty added to the paper's cost is `ρ₁ Σs + ρ₂ Σs²` (ℓ1 + ℓ2), i.e.
//! `q_s = ρ₁`, `P_ss = 2ρ₂` in solver form. The ℓ1 part makes it exact: at a
//! solution with s = 0, stationarity in s_g reads `ρ₁ = Σ_{r∈g} λ_r + μ_g`
//! (μ_g ≥ 0 the multiplier of `−s_g ≤ 0`), so whenever the hard problem is
//! feasible and `ρ₁` exceeds the sum of the hard problem's multipliers of the
//! rows sharing the slack, the soft problem has the same solution with s = 0.
//! No finite ρ₁ is exact for every feasible state (the multipliers grow
//! without bound as the hard problem approaches infeasibility), so the
//! default is sized from the problem data, [`SoftPenalty::default_for_outputs`]:
//! the multipliers are set by the first move, not by the output weight.
//! Stationarity in the first move Δu_j(k) of the joint whose upper bound is
//! active reads `Σ_i λ_i Θ_i = −∂J/∂Δu_j(k)` ± (multipliers of that move's
//! Δu rows and of joint j's u rows, all of which contain it), with
//! Θ_i ≥ Θ₁ > 0 its gain on the predicted error
//! `i` steps ahead (Θ₁ = h²/2 for ë = u). Of the cost gradient, the tracking
//! part pulls the same way as the active bound (it too wants the error
//! smaller), so what the bound must balance is the move penalty
//! `2·uwt_j·|Δu_j(k)| ≤ 2·uwt_j·Δu_max,j`: `Σλ ≲ 2·uwt_j·Δu_max,j / Θ₁`
//! while those Δu and u rows are inactive. That is 2.6e7 at the
//! paper's tuning and 2.6e9 at 1 ms — h⁻², whereas the former default
//! `1000·max(ywt)·p` (7.5e6 at p = 150) does not grow as h shrinks; from
//! feasible fast approaches to the bound the hard multipliers reach 8.0e6
//! (10 ms) and 1.6e7 (1 ms), and it bought slacks of 1.1e-4 and 7.4e-4 rad
//! (tests/control/soft_exactness.rs).
//! The default takes twice that bound (a margin for the tracking term where
//! the predicted error changes sign and for coupled joints), and never less
//! than the former `1000·max(ywt)·p`, which covers the tunings whose
//! tracking term dominates (ywt/uwt ≫ 1) and keeps every configuration that
//! was exact exact. Where a Δu or u row of joint j is active as well, its
//! multiplier adds to what the output rows must carry, without limit as the
//! hard problem nears infeasibility: there a slack can still appear, at the
//! edge of feasibility only. ρ₂ (default
//! `max(ywt) · p`) only keeps P positive definite and spreads an
//! unavoidable violation smoothly.

use std::ops::Range;

use faer::Mat;

use super::error::MpcError;
use super::joint_search::{CallExtremes, JointSearches, PredictedErrorSearch};
use super::model::AugState;
use super::prediction::CondensedPrediction;
use crate::qp::{ConstraintRhs, QpData, RowGroup};
use crate::robot::{JointVector, MAX_JOINTS};

/// Bounds of the outer loop, constant over the horizon, per joint. An
/// infinite bound (`±f64::INFINITY`) is absent and emits no rows.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConstraintSpec {
    /// Lower bound of u (rad/s²).
    pub u_min: JointVector,
    /// Upper bound of u (rad/s²).
    pub u_max: JointVector,
    /// Bound of |Δu| per sample (rad/s²).
    pub du_max: JointVector,
    /// Lower bound of z = e (rad).
    pub z_min: JointVector,
    /// Upper bound of z = e (rad).
    pub z_max: JointVector,
    /// Whether the output bounds are soft (default) or hard.
    #[serde(default)]
    pub output: OutputConstraints,
}

/// How the output (z) bounds enter the QP.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum OutputConstraints {
    /// With slack variables and an exact penalty (`None`: the documented
    /// default penalty for the tuning), so the QP is always feasible.
    Soft(Option<SoftPenalty>),
    /// As hard rows: the QP may be infeasible (reported, never clipped).
    Hard,
}

impl Default for OutputConstraints {
    fn default() -> Self {
        OutputConstraints::Soft(None)
    }
}

/// The slack penalty `ρ₁ Σs + ρ₂ Σs²` in the units of the paper's cost.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SoftPenalty {
    /// ρ₁, the exact (ℓ1) weight; must exceed the multipliers (module doc).
    pub linear: f64,
    /// ρ₂ > 0, the quadratic weight.
    pub quadratic: f64,
}

impl SoftPenalty {
    /// The weight-only rule for output weights `ywt` and horizon p:
    /// ρ₁ = 1000·max(ywt)·p, ρ₂ = max(ywt)·p. The torque rows' default; for
    /// the output rows it is only the floor of [`Self::default_for_outputs`].
    pub fn default_for(ywt: &[f64], p: usize) -> Self {
        let w = ywt.iter().copied().fold(0.0, f64::max) * p as f64;
        Self {
            linear: 1000.0 * w,
            quadratic: w,
        }
    }

    /// The default of the soft output constraints of `pred` under `spec`
    /// (module doc): ρ₁ = max(1000·max(ywt)·p, 2 · max_j 2·uwt_j·Δ_j/Θ₁,j)
    /// over the joints with an output bound, where Θ₁,j is the first move's
    /// gain on the first predicted error of joint j and Δ_j its largest
    /// first move (Δu_max, else the width of the u bounds; a joint with
    /// neither has moves bounded by the cost alone and adds nothing).
    /// ρ₂ = max(ywt)·p. Computed once, when the QP is built.
    pub fn default_for_outputs(pred: &CondensedPrediction, spec: &ConstraintSpec) -> Self {
        /// Over the bound: covers the tracking term where the predicted
        /// error changes sign, and cross-coupling. (The bound alone is 3.2×
        /// the largest multiplier sum of tests/control/soft_exactness.rs at
        /// 10 ms and 160× at 1 ms, where the active rows lie further out and
        /// reach the first move through Θ_i ≫ Θ₁; 2 more keeps Clarabel and
        /// the active-set solver at 1e-10 agreement with the hard QP there.)
        const MARGIN: f64 = 2.0;
        let floor = Self::default_for(pred.ywt(), pred.p());
        let (n, theta) = (pred.joints(), pred.theta());
        let mut bound = 0.0f64;
        for j in 0..n {
            if !(spec.z_max[j].is_finite() || spec.z_min[j].is_finite()) {
                continue;
            }
            let reach = if spec.du_max[j].is_finite() {
                spec.du_max[j]
            } else {
                spec.u_max[j] - spec.u_min[j]
            };
            // The first step on which joint j's first move shows (one for
            // ë = u; later for a model with delay): the smallest gain of a
            // monotone step response, so the one that bounds Σλ.
            let gain = (0..pred.p())
                .map(|i| theta[(n * i + j, j)].abs())
                .find(|&g| g > 0.0);
            if let (true, Some(gain)) = (reach.is_finite(), gain) {
                bound = bound.max(2.0 * pred.uwt()[j] * reach / gain);
            }
        }
        Self {
            linear: floor.linear.max(MARGIN * bound),
            quadratic: floor.quadratic,
        }
    }
}

impl ConstraintSpec {
    /// No bounds at all, for six joints (see [`Self::for_joints`]).
    pub fn unconstrained() -> Self {
        let inf = JointVector::repeat(6, f64::INFINITY);
        Self {
            u_min: -inf,
            u_max: inf,
            du_max: inf,
            z_min: -inf,
            z_max: inf,
            output: OutputConstraints::default(),
        }
    }

    /// The bounds of the reference QPs, for six joints: u ∈ [−50, 50]
    /// rad/s², |Δu| ≤ 10 rad/s² per step, z ∈ [−0.05, 0.05] rad, with
    /// `output` as given (see [`Self::for_joints`]).
    pub fn reference(output: OutputConstraints) -> Self {
        Self {
            u_min: JointVector::repeat(6, -50.0),
            u_max: JointVector::repeat(6, 50.0),
            du_max: JointVector::repeat(6, 10.0),
            z_min: JointVector::repeat(6, -0.05),
            z_max: JointVector::repeat(6, 0.05),
            output,
        }
    }

    /// The number of joints the bounds are given for (that of `u_min`;
    /// [`Self::validate`] checks that the others agree).
    pub fn joints(&self) -> usize {
        self.u_min.len()
    }

    /// The same bounds for `n` joints: every field whose joints all share
    /// one value (as the defaults do) is repeated n times; a field with
    /// per-joint values must already have n of them.
    pub fn for_joints(&self, n: usize) -> Result<Self, MpcError> {
        let mut out = self.clone();
        for (name, field) in [
            ("u_min", &mut out.u_min),
            ("u_max", &mut out.u_max),
            ("du_max", &mut out.du_max),
            ("z_min", &mut out.z_min),
            ("z_max", &mut out.z_max),
        ] {
            *field = resize_uniform(field, n)
                .map_err(|r| MpcError::Constraint(format!("{name} {r}")))?;
        }
        Ok(out)
    }

    /// A clear error unless every bound pair is usable: no NaN, a finite
    /// bound is below its partner, `du_max > 0`, no bound infinite on the
    /// wrong side, and a soft penalty (if given) positive and finite.
    pub fn validate(&self) -> Result<(), MpcError> {
        let bad = |field: &str, j: usize, why: String| {
            Err(MpcError::Constraint(format!("{field}[{j}]: {why}")))
        };
        let n = self.joints();
        for (name, field) in [
            ("u_max", &self.u_max),
            ("du_max", &self.du_max),
            ("z_min", &self.z_min),
            ("z_max", &self.z_max),
        ] {
            if field.len() != n {
                return Err(MpcError::Constraint(format!(
                    "{name} has {} values but u_min has {n}: give one per joint",
                    field.len()
                )));
            }
        }
        for j in 0..n {
            for (lo_name, hi_name, lo, hi) in [
                ("u_min", "u_max", self.u_min[j], self.u_max[j]),
                ("z_min", "z_max", self.z_min[j], self.z_max[j]),
            ] {
                if lo.is_nan() {
                    return bad(lo_name, j, "is NaN".into());
                }
                if hi.is_nan() {
                    return bad(hi_name, j, "is NaN".into());
                }
                if lo == f64::INFINITY {
                    return bad(lo_name, j, "is +inf (use -inf for no lower bound)".into());
                }
                if hi == f64::NEG_INFINITY {
                    return bad(hi_name, j, "is -inf (use +inf for no upper bound)".into());
                }
                if lo >= hi {
                    return bad(lo_name, j, format!("{lo} must be below {hi_name} = {hi}"));
                }
            }
            let d = self.du_max[j];
            if d.is_nan() || d <= 0.0 {
                return bad(
                    "du_max",
                    j,
                    format!("{d} must be positive (+inf: no bound)"),
                );
            }
        }
        if let OutputConstraints::Soft(Some(pen)) = self.output {
            if !(pen.linear.is_finite() && pen.linear > 0.0) {
                return Err(MpcError::Constraint(format!(
                    "soft penalty linear = {} must be positive and finite",
                    pen.linear
                )));
            }
            if !(pen.quadratic.is_finite() && pen.quadratic > 0.0) {
                return Err(MpcError::Constraint(format!(
                    "soft penalty quadratic = {} must be positive and finite",
                    pen.quadratic
                )));
            }
        }
        Ok(())
    }
}

/// `values` for `n` joints: itself if it has n entries, else its one
/// shared value repeated n times; `Err` (to be prefixed with the field's
/// name) if its entries differ.
pub fn resize_uniform(values: &JointVector, n: usize) -> Result<JointVector, String> {
    if values.len() == n {
        return Ok(*values);
    }
    match values.first() {
        Some(&v) if values.iter().all(|&w| w == v || (w.is_nan() && v.is_nan())) => {
            Ok(JointVector::repeat(n, v))
        }
        _ => Err(format!(
            "has {} per-joint values; the arm has {n} joints: give {n} (or one for all)",
            values.len()
        )),
    }
}

/// The constraint blocks, in row order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ConstraintBlock {
    /// u(k+i) ≤ u_max, i = 0..m−1.
    UUpper,
    /// −u(k+i) ≤ −u_min.
    ULower,
    /// Δu(k+i) ≤ Δu_max.
    DuUpper,
    /// −Δu(k+i) ≤ Δu_max.
    DuLower,
    /// z(k+i) (− s) ≤ z_max, i = 1..p.
    ZUpper,
    /// −z(k+i) (− s) ≤ −z_min.
    ZLower,
    /// −s ≤ 0.
    Slack,
}

impl ConstraintBlock {
    /// All blocks, in row order.
    pub const ALL: [ConstraintBlock; 7] = [
        ConstraintBlock::UUpper,
        ConstraintBlock::ULower,
        ConstraintBlock::DuUpper,
        ConstraintBlock::DuLower,
        ConstraintBlock::ZUpper,
        ConstraintBlock::ZLower,
        ConstraintBlock::Slack,
    ];

    fn index(self) -> usize {
        self as usize
    }
}

/// One row group of Ω: the rows of one block for one joint (or the single
/// row of one slack). Its rows are `first_row + stride·t`, t = 0..len, where
/// t is the move index i (u, Δu blocks), the step index i − 1 (z blocks), or
/// 0 (slack).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct GroupInfo {
    /// The block.
    pub block: ConstraintBlock,
    /// The joint (for a slack group: the joint of the slack).
    pub joint: usize,
    /// First row.
    pub first_row: usize,
    /// Distance between consecutive rows.
    pub stride: usize,
    /// Number of rows.
    pub len: usize,
    /// Column of θ of the slack in these rows, if any.
    pub slack: Option<usize>,
}

#[derive(Clone, Copy, Debug)]
// `pub` only for its tests, outside the crate in tests/ (so that
// `cargo test` compiles the library once): not part of the API.
#[doc(hidden)]
pub struct RowInfo {
    block: ConstraintBlock,
    /// Move index i (u, Δu), prediction row 6(i−1)+j (z), slack column (slack).
    index: usize,
    #[doc(hidden)]
    pub joint: usize,
}

/// The built constraints of one tuning: Ω and P in a [`QpData`], the row
/// layout, and what [`MpcRhs`] needs per sample.
#[derive(Clone, Debug)]
pub struct MpcConstraints {
    spec: ConstraintSpec,
    penalty: Option<SoftPenalty>,
    n: usize,
    p: usize,
    m: usize,
    n_slack: usize,
    /// Slack column of (direction 0 = upper / 1 = lower, joint).
    slack_col: [[Option<usize>; MAX_JOINTS]; 2],
    // `pub` only for the tests, outside the crate in tests/ (so that
    // `cargo test` compiles the library once): not part of the API.
    #[doc(hidden)]
    pub rows: Vec<RowInfo>,
    blocks: [Range<usize>; 7],
    groups: Vec<GroupInfo>,
    /// Ψ row-major (6p × 18), for [`MpcConstraints::psi_row`].
    psi_rows: Vec<f64>,
    /// The exact most-violated-row searches of the u, Δu and output groups,
    /// per joint.
    searches: JointSearches,
    /// Ψ's nonzeros row by row (CSR: row r has `psi_nz[psi_ptr[r]..psi_ptr[r+1]]`
    /// as (column, value)): Ψ = C Aⁱ is sparse whenever the joints are
    /// decoupled (3 of 18 entries per row for the tracking error), and a row
    /// of Ψx costs only its nonzeros.
    psi_ptr: Vec<usize>,
    psi_nz: Vec<(usize, f64)>,
    qp: QpData,
}

impl MpcConstraints {
    /// Builds Ω, P = blockdiag(2H, 2ρ₂ I) and the row groups for a
    /// prediction and a constraint spec (validated here).
    pub fn new(pred: &CondensedPrediction, spec: &ConstraintSpec) -> Result<Self, MpcError> {
        spec.validate()?;
        let (n, p, m) = (pred.joints(), pred.p(), pred.m());
        if spec.joints() != n {
            return Err(MpcError::Constraint(format!(
                "the bounds are given for {} joints; the arm has {n}",
                spec.joints()
            )));
        }
        let nu = n * m;
        let penalty = match spec.output {
            OutputConstraints::Soft(pen) => {
                Some(pen.unwrap_or_else(|| SoftPenalty::default_for_outputs(pred, spec)))
            }
            OutputConstraints::Hard => None,
        };
        let finite_joints =
            |b: &JointVector| -> Vec<usize> { (0..n).filter(|&j| b[j].is_finite()).collect() };
        let ju_up = finite_joints(&spec.u_max);
        let ju_lo = finite_joints(&spec.u_min);
        let jdu = finite_joints(&spec.du_max);
        let jz_up = finite_joints(&spec.z_max);
        let jz_lo = finite_joints(&spec.z_min);

        let mut slack_col = [[None; MAX_JOINTS]; 2];
        let mut n_slack = 0;
        if penalty.is_some() {
            for (dir, js) in [&jz_up, &jz_lo].into_iter().enumerate() {
                for &j in js {
                    slack_col[dir][j] = Some(nu + n_slack);
                    n_slack += 1;
                }
            }
        }
        let n_var = nu + n_slack;

        let mut rows = Vec::new();
        let mut groups = Vec::new();
        let mut blocks: [Range<usize>; 7] = Default::default();
        let mut push_block = |block: ConstraintBlock,
                              joints: &[usize],
                              steps: usize,
                              index_of: &dyn Fn(usize, usize) -> usize,
                              slack_of: &dyn Fn(usize) -> Option<usize>,
                              rows: &mut Vec<RowInfo>| {
            let start = rows.len();
            for (t, &j) in joints.iter().enumerate() {
                groups.push(GroupInfo {
                    block,
                    joint: j,
                    first_row: start + t,
                    stride: joints.len(),
                    len: steps,
                    slack: slack_of(j),
                });
            }
            for s in 0..steps {
                for &j in joints {
                    rows.push(RowInfo {
                        block,
                        index: index_of(s, j),
                        joint: j,
                    });
                }
            }
            blocks[block.index()] = start..rows.len();
        };
        let mv = |i: usize, _j: usize| i;
        let zrow = |i: usize, j: usize| n * i + j;
        let none = |_j: usize| None;
        use ConstraintBlock as B;
        push_block(B::UUpper, &ju_up, m, &mv, &none, &mut rows);
        push_block(B::ULower, &ju_lo, m, &mv, &none, &mut rows);
        push_block(B::DuUpper, &jdu, m, &mv, &none, &mut rows);
        push_block(B::DuLower, &jdu, m, &mv, &none, &mut rows);
        push_block(B::ZUpper, &jz_up, p, &zrow, &|j| slack_col[0][j], &mut rows);
        push_block(B::ZLower, &jz_lo, p, &zrow, &|j| slack_col[1][j], &mut rows);
        // One row −s ≤ 0 per slack, in slack order.
        let start = rows.len();
        for cols in &slack_col {
            for (j, col) in cols.iter().enumerate() {
                if let Some(col) = *col {
                    groups.push(GroupInfo {
                        block: B::Slack,
                        joint: j,
                        first_row: rows.len(),
                        stride: 1,
                        len: 1,
                        slack: Some(col),
                    });
                    rows.push(RowInfo {
                        block: B::Slack,
                        index: col,
                        joint: j,
                    });
                }
            }
        }
        blocks[B::Slack.index()] = start..rows.len();

        // Ω.
        let theta = pred.theta();
        let mut omega = Mat::<f64>::zeros(rows.len(), n_var);
        for (r, info) in rows.iter().enumerate() {
            let j = info.joint;
            match info.block {
                B::UUpper | B::ULower => {
                    let sign = if info.block == B::UUpper { 1.0 } else { -1.0 };
                    for l in 0..=info.index {
                        omega[(r, n * l + j)] = sign;
                    }
                }
                B::DuUpper => omega[(r, n * info.index + j)] = 1.0,
                B::DuLower => omega[(r, n * info.index + j)] = -1.0,
                B::ZUpper | B::ZLower => {
                    let (sign, dir) = if info.block == B::ZUpper {
                        (1.0, 0)
                    } else {
                        (-1.0, 1)
                    };
                    for c in 0..nu {
                        omega[(r, c)] = sign * theta[(info.index, c)];
                    }
                    if let Some(col) = slack_col[dir][j] {
                        omega[(r, col)] = -1.0;
                    }
                }
                B::Slack => omega[(r, info.index)] = -1.0,
            }
        }

        // P = blockdiag(2H, 2ρ₂ I).
        let h = pred.hessian();
        let rho2 = penalty.map_or(0.0, |pen| pen.quadratic);
        let hessian = Mat::<f64>::from_fn(n_var, n_var, |r, c| {
            if r < nu && c < nu {
                2.0 * h[(r, c)]
            } else if r == c {
                2.0 * rho2
            } else {
                0.0
            }
        });
        let row_groups = groups
            .iter()
            .map(|g| RowGroup {
                rows: (0..g.len).map(|t| g.first_row + g.stride * t).collect(),
            })
            .collect();

        let psi = pred.psi();
        let n_aug = psi.ncols();
        let mut psi_rows = vec![0.0; psi.nrows() * n_aug];
        for r in 0..psi.nrows() {
            for c in 0..n_aug {
                psi_rows[n_aug * r + c] = psi[(r, c)];
            }
        }
        // Both output groups of a joint bound the same rows of Θ and Ψ (the
        // upper group's rows of Ω are exactly +Θ, the lower's −Θ, each with
        // its slack's −1): one search of z serves both.
        let output_search = (0..n)
            .map(|j| {
                if !(spec.z_max[j].is_finite() || spec.z_min[j].is_finite()) {
                    return None;
                }
                let zrow = |t: usize| n * t + j;
                PredictedErrorSearch::new(
                    p,
                    m,
                    nu,
                    |t, c| theta[(zrow(t), c)],
                    n_aug,
                    |t, c| psi_rows[n_aug * zrow(t) + c],
                )
            })
            .collect();
        let searches = JointSearches::new(m, output_search);
        let mut psi_ptr = Vec::with_capacity(psi.nrows() + 1);
        let mut psi_nz = Vec::new();
        psi_ptr.push(0);
        for r in 0..psi.nrows() {
            for c in 0..n_aug {
                if psi[(r, c)] != 0.0 {
                    psi_nz.push((c, psi[(r, c)]));
                }
            }
            psi_ptr.push(psi_nz.len());
        }
        Ok(Self {
            spec: spec.clone(),
            penalty,
            n,
            p,
            m,
            n_slack,
            slack_col,
            rows,
            blocks,
            groups,
            psi_rows,
            searches,
            psi_ptr,
            psi_nz,
            qp: QpData {
                hessian,
                constraints: omega,
                row_groups,
            },
        })
    }

    /// P, Ω and the row groups, for the solver's constructor.
    pub fn qp_data(&self) -> &QpData {
        &self.qp
    }

    /// The spec these constraints were built from.
    pub fn spec(&self) -> &ConstraintSpec {
        &self.spec
    }

    /// The slack penalty in force (`None`: hard output constraints).
    pub fn penalty(&self) -> Option<SoftPenalty> {
        self.penalty
    }

    /// Prediction horizon p.
    pub fn p(&self) -> usize {
        self.p
    }

    /// Control horizon m.
    pub fn m(&self) -> usize {
        self.m
    }

    /// Number of joints n.
    pub fn joints(&self) -> usize {
        self.n
    }

    /// Number of moves nm (the slacks start there).
    pub fn n_moves(&self) -> usize {
        self.n * self.m
    }

    /// Number of slack variables.
    pub fn n_slack(&self) -> usize {
        self.n_slack
    }

    /// Number of decision variables 6m + n_slack.
    pub fn n_var(&self) -> usize {
        self.n_moves() + self.n_slack
    }

    /// Number of rows of Ω.
    pub fn n_rows(&self) -> usize {
        self.rows.len()
    }

    /// The rows of one block.
    pub fn block_rows(&self, block: ConstraintBlock) -> Range<usize> {
        self.blocks[block.index()].clone()
    }

    /// The block a row belongs to.
    pub fn block_of(&self, row: usize) -> ConstraintBlock {
        self.rows[row].block
    }

    /// The row groups, parallel to `qp_data().row_groups`.
    pub fn groups(&self) -> &[GroupInfo] {
        &self.groups
    }

    /// Column of θ of the slack of `joint` for the upper (`upper = true`) or
    /// lower output bound, if it has one.
    pub fn slack_column(&self, joint: usize, upper: bool) -> Option<usize> {
        self.slack_col[usize::from(!upper)][joint]
    }

    /// Row `r` of Ψ (3n entries): prediction row `r = n(i−1) + j`.
    pub fn psi_row(&self, r: usize) -> &[f64] {
        let w = 3 * self.n;
        &self.psi_rows[w * r..w * (r + 1)]
    }

    /// Writes the slack part of the linear term, `q_s = ρ₁`, into
    /// `q[6m..]` (length n_var); the move part is left alone.
    pub fn fill_slack_linear_term(&self, q: &mut [f64]) {
        let rho1 = self.penalty.map_or(0.0, |pen| pen.linear);
        q[self.n_moves()..].fill(rho1);
    }

    /// The largest slack in θ (0 without slacks).
    pub fn max_slack(&self, theta: &[f64]) -> f64 {
        theta[self.n_moves()..].iter().copied().fold(0.0, f64::max)
    }

    /// The per-sample right-hand side for state x and the last input
    /// u(k−1).
    pub fn rhs(&self, x: &AugState, u_prev: &JointVector) -> MpcRhs<'_> {
        self.rhs_with_du_max(x, u_prev, &self.spec.du_max)
    }

    /// As [`Self::rhs`], with the Δu rows bounded by `du_max` for this
    /// sample instead of the spec's (Ω is the same: only ω changes). A
    /// joint whose spec bound is infinite has no Δu rows, so its entry is
    /// not used.
    pub fn rhs_with_du_max(
        &self,
        x: &AugState,
        u_prev: &JointVector,
        du_max: &JointVector,
    ) -> MpcRhs<'_> {
        MpcRhs {
            constraints: self,
            x: *x,
            u_prev: *u_prev,
            du_max: *du_max,
        }
    }
}

/// ω of one sample: affine in the state x and u(k−1), evaluated row by row
/// (18 multiply-adds for a z row, a lookup otherwise) or all at once.
#[derive(Clone, Copy, Debug)]
pub struct MpcRhs<'a> {
    constraints: &'a MpcConstraints,
    x: AugState,
    u_prev: JointVector,
    du_max: JointVector,
}

impl<'a> MpcRhs<'a> {
    /// The constraints (layout, Ψ rows, bounds) this right-hand side is of.
    pub fn constraints(&self) -> &'a MpcConstraints {
        self.constraints
    }

    /// The state x of this sample.
    pub fn state(&self) -> &[f64] {
        &self.x
    }

    /// u(k−1) of this sample.
    pub fn u_prev(&self) -> &[f64] {
        &self.u_prev
    }

    /// `(Ψx)_r`, the free response of prediction row `r = 6(i−1) + j`.
    #[inline]
    pub fn free_response(&self, r: usize) -> f64 {
        let c = self.constraints;
        c.psi_nz[c.psi_ptr[r]..c.psi_ptr[r + 1]]
            .iter()
            .map(|&(k, a)| a * self.x[k])
            .sum()
    }
}

impl MpcRhs<'_> {
    #[inline]
    fn row_value(&self, info: &RowInfo) -> f64 {
        let spec = &self.constraints.spec;
        let j = info.joint;
        match info.block {
            ConstraintBlock::UUpper => spec.u_max[j] - self.u_prev[j],
            ConstraintBlock::ULower => -spec.u_min[j] + self.u_prev[j],
            ConstraintBlock::DuUpper | ConstraintBlock::DuLower => self.du_max[j],
            ConstraintBlock::ZUpper => spec.z_max[j] - self.free_response(info.index),
            ConstraintBlock::ZLower => -spec.z_min[j] + self.free_response(info.index),
            ConstraintBlock::Slack => 0.0,
        }
    }

    /// [`ConstraintRhs::most_violated`] of one group, with the extremes
    /// already found in this call.
    fn group_most_violated(
        &self,
        group: usize,
        theta: &[f64],
        call: &mut CallExtremes,
    ) -> Option<(usize, f64)> {
        let c = self.constraints;
        let g = c.groups.get(group)?;
        let j = g.joint;
        let spec = &c.spec;
        let slack = || g.slack.map_or(0.0, |s| theta[s]);
        // Upper rows bound a sequence's largest value, lower rows (negated)
        // its smallest.
        let (upper, sign) = match g.block {
            ConstraintBlock::UUpper | ConstraintBlock::DuUpper | ConstraintBlock::ZUpper => {
                (true, 1.0)
            }
            _ => (false, -1.0),
        };
        let (t, v) = match g.block {
            ConstraintBlock::UUpper | ConstraintBlock::ULower => {
                let (t, sum) = c
                    .searches
                    .input_extremes(call, j, theta, |(sums, _)| sums.end(upper))?;
                let omega = if upper {
                    spec.u_max[j] - self.u_prev[j]
                } else {
                    -spec.u_min[j] + self.u_prev[j]
                };
                (t, sign * sum - omega)
            }
            ConstraintBlock::DuUpper | ConstraintBlock::DuLower => {
                let (t, mv) = c
                    .searches
                    .input_extremes(call, j, theta, |(_, moves)| moves.end(upper))?;
                (t, sign * mv - self.du_max[j])
            }
            ConstraintBlock::ZUpper | ConstraintBlock::ZLower => {
                let (t, z) = c
                    .searches
                    .output_extremes(call, j, theta, &self.x, |z| z.end(upper))?;
                let bound = if upper { spec.z_max[j] } else { -spec.z_min[j] };
                (t, sign * z - slack() - bound)
            }
            ConstraintBlock::Slack => return None,
        };
        Some((g.first_row + g.stride * t, v))
    }
}

impl ConstraintRhs for MpcRhs<'_> {
    fn value(&self, row: usize) -> f64 {
        self.row_value(&self.constraints.rows[row])
    }

    /// Output groups: the exact closed-form search of the joint's predicted
    /// error; u and Δu groups: the running sum over the joint's m moves, and
    /// the moves (their rows of Ω are exactly ±1 on the moves up to i, or on
    /// move i alone); slack groups: `None` (the solver scans them). The upper
    /// and lower group of a block and joint share one search (module
    /// `joint_search`).
    fn most_violated(&self, group: usize, theta: &[f64]) -> Option<(usize, f64)> {
        self.group_most_violated(group, theta, &mut CallExtremes::new())
    }

    /// The groups of a joint share one search of each of its sequences.
    fn most_violated_in(&self, groups: &[usize], theta: &[f64], out: &mut [Option<(usize, f64)>]) {
        let mut call = CallExtremes::new();
        for (o, &g) in out.iter_mut().zip(groups) {
            *o = self.group_most_violated(g, theta, &mut call);
        }
    }

    /// Block by block: the z blocks of joints that all have a bound are
    /// `±bound ∓ Ψx` in the order of Z, so Ψx is formed once (over Ψ's
    /// nonzeros) straight into the z_lo slice and reused for z_up; the other
    /// rows are cheap lookups.
    fn fill(&self, omega: &mut [f64]) {
        let c = self.constraints;
        assert_eq!(omega.len(), c.n_rows());
        let (n, nz) = (c.n, c.n * c.p);
        let zu = c.block_rows(ConstraintBlock::ZUpper);
        let zl = c.block_rows(ConstraintBlock::ZLower);
        if zu.len() == nz && zl.len() == nz {
            let (head, tail) = omega.split_at_mut(zl.start);
            let free = &mut tail[..nz];
            for (r, f) in free.iter_mut().enumerate() {
                *f = self.free_response(r);
            }
            let up = &mut head[zu.clone()];
            for (w6, f6) in up.chunks_exact_mut(n).zip(free.chunks_exact_mut(n)) {
                for j in 0..n {
                    w6[j] = c.spec.z_max[j] - f6[j];
                    f6[j] -= c.spec.z_min[j];
                }
            }
            for r in (0..zu.start).chain(zl.end..omega.len()) {
                omega[r] = self.row_value(&c.rows[r]);
            }
        } else {
            for (w, info) in omega.iter_mut().zip(&c.rows) {
                *w = self.row_value(info);
            }
        }
    }
}

impl MpcConstraints {
    /// The joints whose output rows have a closed-form most-violated-row
    /// search (the others are scanned). A hook for the tests
    /// (tests/control/), which moved out of the crate: nothing else needs it.
    #[doc(hidden)]
    pub fn output_searches(&self) -> usize {
        self.searches.output_searches()
    }
}
