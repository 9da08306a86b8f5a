//! Actuator torque limits inside the predictive controller: the rows
//! `τ_min ≤ τ(k+i) ≤ τ_max`, i = 0..m−1, of the computed-torque law, as
//! linear constraints on the moves ΔU.
//!
//! # The rows
//! The law (7) `τ = M(q)(q̈_d − u) + N(q, q̇)` is affine in u for a given
//! state, and over the control horizon `u(k+i) = u(k−1) + Σ_{l≤i} Δu(k+l)`.
//! With `M_i`, `N_i` the inertia and the nonlinear torques at the state
//! expected at k+i, `τ(k+i) ≤ τ_max` becomes
//!
//! ```text
//! −M_i Σ_{l≤i} Δu(k+l)  (− s_up,j)  ≤  τ_max − M_i (q̈_d(k+i) − u(k−1)) − N_i
//!  M_i Σ_{l≤i} Δu(k+l)  (− s_lo,j)  ≤ −τ_min + M_i (q̈_d(k+i) − u(k−1)) + N_i
//! ```
//!
//! one row per move i and joint j with a finite bound. M is full, so each
//! row touches every joint's moves: the QP no longer splits into per-joint
//! parts, and the rows change every sample (Ω's entries through M_i, ω through
//! M_i, N_i, q̈_d). [`TorqueConstraints`] appends them to the constant rows
//! of [`MpcConstraints`] and rewrites them in place per sample; the solver
//! takes them with [`QpSolver::update_rows`](crate::qp::QpSolver::update_rows).
//!
//! # Where M_i and N_i are evaluated ([`TorqueLinearisation`])
//! Row i = 0 is exact in both modes: M and N at the measured angles q(k) and
//! the velocity the computed torque uses, q̇(k) = q̇_d(k) − ė(k), so the torque
//! the inner loop applies at k is the one the QP bounded.
//! - `held-state`: M_0, N_0 held over the horizon (only q̈_d(k+i) moves). One
//!   evaluation of M and N per sample. For i ≥ 1 the bound is exact only as
//!   far as the arm stays near q(k) within m samples (60 ms at the paper's
//!   tuning): at high speed N's Coriolis and friction terms change fastest.
//! - `predicted-trajectory`: M_i, N_i at `q_d(k+i) − e(k+i)`,
//!   `q̇_d(k+i) − ė(k+i)`, with (e, ė) propagated by the tracking-error model
//!   ë = u from the error the inner loop sees now under the previous sample's
//!   plan shifted by one move (the last move 0); the first sample, or after a
//!   fallback, holds u(k−1). m evaluations of M and N per sample (each a
//!   composite-rigid-body pass plus a Newton–Euler pass), so its cost grows
//!   with m; in return the rows for i ≥ 1 follow the motion the controller
//!   intends.
//!
//! # Soft or hard ([`TorqueConstraintKind`])
//! Soft by default, as the output constraints: one slack per joint and
//! direction shared by the m rows, with the exact ℓ1 + ℓ2 penalty of
//! [`SoftPenalty`] (Maciejowski 2002, §3.4), so the QP stays feasible even
//! when hard u or Δu bounds leave no admissible torque; the slack is zero
//! whenever the hard problem is feasible and ρ₁ exceeds the multipliers.
//! The default ρ₁ is the weight-only `1000·max(ywt)·p`
//! ([`SoftPenalty::default_for`]), checked to be exact on the shipped
//! aggressive reference in the tests. (The output constraints need more at
//! small h because the first move reaches the predicted error only through
//! h²/2; it reaches the torque through M, O(1) kg·m², so the torque rows'
//! multipliers stay near `2·uwt·Δu_max/M_jj`, far below this default.) `hard` is an
//! option: an infeasible QP is then reported, never silently relaxed.
//!
//! # Decision vector and rows
//! θ = [ΔU; s_z; s_τ]: the base controller's variables, then one torque slack
//! per joint and direction with a finite bound (upper slacks first). Rows
//! after the base ones: `tau_up` (6m, time-major over joints with a finite
//! τ_max), `tau_lo`, then one `−s ≤ 0` row per torque slack. One row group
//! per (block, joint), rows `first_row + stride·t` with t the move index.

use faer::{Mat, MatRef};

use super::computed_torque::ComputedTorque;
use super::constraints::{MpcConstraints, MpcRhs, SoftPenalty};
use super::error::MpcError;
use crate::qp::{ConstraintRhs, QpData, RowGroup};
use crate::reference::RefPoint;
use crate::robot::{Arm, DynamicsOptions, JointMatrix, JointVector, MAX_JOINTS};

/// Maximum joint torques of the PUMA 560 [N·m], joint side: B. Armstrong,
/// O. Khatib, J. Burdick, "The explicit dynamic model and inertial parameters
/// of the PUMA 560 arm", Proc. IEEE ICRA 1986, pp. 510–518, the table of
/// maximum torques (as quoted throughout the literature on time-optimal PUMA
/// trajectories; the same values as the simulator's actuator saturation).
/// They are not part of the Corke & Armstrong-Hélouvry (1994) parameter set
/// the plant uses. The default limits are `±` these.
pub const PUMA560_MAX_TORQUE: [f64; 6] = [97.6, 186.4, 89.4, 24.2, 20.1, 21.3];

/// Where the rows' M_i and N_i are evaluated (module doc).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TorqueLinearisation {
    /// Along the trajectory predicted from the previous plan (the default).
    #[default]
    PredictedTrajectory,
    /// At the current state, held over the horizon.
    HeldState,
}

/// How the torque rows enter the QP (module doc).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TorqueConstraintKind {
    /// With slack variables and an exact penalty (`None`: the documented
    /// default for the tuning), so the QP is always feasible. The default.
    Soft(Option<SoftPenalty>),
    /// As hard rows: the QP may be infeasible (reported, never clipped).
    Hard,
}

impl Default for TorqueConstraintKind {
    fn default() -> Self {
        TorqueConstraintKind::Soft(None)
    }
}

/// Per-joint actuator torque limits of the computed-torque law, constant
/// over the horizon. An infinite bound is absent and emits no rows.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TorqueLimits {
    /// Lower bound of τ [N·m].
    pub torque_min: JointVector,
    /// Upper bound of τ [N·m].
    pub torque_max: JointVector,
    /// Soft (default) or hard.
    #[serde(default)]
    pub kind: TorqueConstraintKind,
    /// Where M and N are evaluated over the horizon.
    #[serde(default)]
    pub linearisation: TorqueLinearisation,
    /// Moves i = 0..moves−1 that get torque rows. `None` (the default):
    /// all but the last, m − 1 (m = 1: that one move); more than m means m.
    /// The last move stands for the whole tail (Δu = 0 after it), so a bound
    /// it gets from one instant's torque need would be held over the
    /// remaining p − m steps in the prediction (module doc).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub moves: Option<usize>,
    /// Penalise `Δu − Δf` instead of `Δu` over those moves, f being the
    /// correction the reference's own feed-forward torque needs to be
    /// feasible (module doc). Default true.
    #[serde(default = "yes")]
    pub feasibility_feedforward: bool,
}

fn yes() -> bool {
    true
}

impl TorqueLimits {
    /// ±[`PUMA560_MAX_TORQUE`], soft, along the predicted trajectory.
    pub fn puma560() -> Self {
        Self::symmetric(&PUMA560_MAX_TORQUE)
    }

    /// `±tau_max`, soft, along the predicted trajectory.
    pub fn symmetric(tau_max: &[f64]) -> Self {
        let tau_max = JointVector::from_slice(tau_max);
        Self {
            torque_min: -tau_max,
            torque_max: tau_max,
            kind: TorqueConstraintKind::default(),
            linearisation: TorqueLinearisation::default(),
            moves: None,
            feasibility_feedforward: true,
        }
    }

    /// A clear error unless every pair is usable: no NaN, a finite bound
    /// below its partner, no bound infinite on the wrong side, a soft penalty
    /// (if given) positive and finite.
    pub fn validate(&self) -> Result<(), MpcError> {
        if self.torque_min.len() != self.torque_max.len() {
            return Err(MpcError::Constraint(format!(
                "torque_min has {} values, torque_max {}: give one per joint",
                self.torque_min.len(),
                self.torque_max.len()
            )));
        }
        for j in 0..self.torque_max.len() {
            let (lo, hi) = (self.torque_min[j], self.torque_max[j]);
            let bad = |field: &str, why: String| {
                Err(MpcError::Constraint(format!("{field}[{j}]: {why}")))
            };
            if lo.is_nan() {
                return bad("torque_min", "is NaN".into());
            }
            if hi.is_nan() {
                return bad("torque_max", "is NaN".into());
            }
            if lo == f64::INFINITY {
                return bad("torque_min", "is +inf (use -inf for no lower bound)".into());
            }
            if hi == f64::NEG_INFINITY {
                return bad("torque_max", "is -inf (use +inf for no upper bound)".into());
            }
            if lo >= hi {
                return bad(
                    "torque_min",
                    format!("{lo} must be below torque_max = {hi}"),
                );
            }
        }
        if self.moves == Some(0) {
            return Err(MpcError::Constraint(
                "torque limits: moves must be at least 1".into(),
            ));
        }
        if let TorqueConstraintKind::Soft(Some(pen)) = self.kind {
            for (name, v) in [("linear", pen.linear), ("quadratic", pen.quadratic)] {
                if !(v.is_finite() && v > 0.0) {
                    return Err(MpcError::Constraint(format!(
                        "torque soft penalty {name} = {v} must be positive and finite"
                    )));
                }
            }
        }
        Ok(())
    }
}

impl Default for TorqueLimits {
    fn default() -> Self {
        Self::puma560()
    }
}

/// The controller's model of the torque law: M(q) and N(q, q̇) exactly as the
/// computed-torque inner loop evaluates them (same arm, friction, armature),
/// so the bounded torque is the applied one.
pub trait TorqueModel: Send {
    /// M(q) and N(q, q̇) at the desired rate `qd_desired` (which the
    /// inner loop's friction compensation may be evaluated at).
    fn inertia_and_nonlinear(
        &self,
        q: &JointVector,
        qd: &JointVector,
        qd_desired: &JointVector,
    ) -> (JointMatrix, JointVector);
}

impl TorqueModel for ComputedTorque {
    fn inertia_and_nonlinear(
        &self,
        q: &JointVector,
        qd: &JointVector,
        qd_desired: &JointVector,
    ) -> (JointMatrix, JointVector) {
        ComputedTorque::inertia_and_nonlinear(self, q, qd, qd_desired)
    }
}

/// A [`Arm`] with the dynamics options the inner loop uses.
#[derive(Clone, Debug)]
pub struct ArmTorqueModel {
    /// The controller's arm.
    pub arm: Arm,
    /// Which terms M and N have.
    pub options: DynamicsOptions,
}

impl TorqueModel for ArmTorqueModel {
    fn inertia_and_nonlinear(
        &self,
        q: &JointVector,
        qd: &JointVector,
        _qd_desired: &JointVector,
    ) -> (JointMatrix, JointVector) {
        self.arm.inertia_and_nonlinear(q, qd, &self.options)
    }
}

/// What a torque-aware step needs beyond the measured error.
#[derive(Clone, Copy, Debug)]
pub struct TorqueInput<'a> {
    /// The measured joint angles q(k), as the inner loop uses them.
    pub q: &'a JointVector,
    /// The reference from k on: `reference[i]` at k+i. Moves beyond its end
    /// use its last point; at least one point.
    pub reference: &'a [RefPoint],
}

/// The rows of the torque blocks.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum TorqueBlock {
    /// τ(k+i) (− s) ≤ τ_max.
    Upper,
    /// −τ(k+i) (− s) ≤ −τ_min.
    Lower,
    /// −s ≤ 0 of a torque slack.
    Slack,
}

/// One row group of the torque rows (see [`super::constraints::GroupInfo`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TorqueGroupInfo {
    /// The block.
    pub block: TorqueBlock,
    /// The joint whose torque the rows bound.
    pub joint: usize,
    /// First row (in the whole QP).
    pub first_row: usize,
    /// Distance between consecutive rows.
    pub stride: usize,
    /// Number of rows.
    pub len: usize,
}

/// The base constraints with the torque rows appended: the whole QP of a
/// torque-aware controller, rewritten in place per sample.
///
/// Holds its own copy of the base Ω (the QP data handed to the solver
/// includes the base rows); per sample only the 2·6m dynamic rows and their
/// ω change, allocation-free.
#[derive(Clone, Debug)]
pub struct TorqueConstraints {
    limits: TorqueLimits,
    penalty: Option<SoftPenalty>,
    n: usize,
    m: usize,
    h: f64,
    n_base_rows: usize,
    n_base_var: usize,
    n_base_groups: usize,
    up_joints: Vec<usize>,
    lo_joints: Vec<usize>,
    /// Slack column of (direction 0 = upper / 1 = lower, joint).
    slack_col: [[Option<usize>; MAX_JOINTS]; 2],
    n_slack: usize,
    groups: Vec<TorqueGroupInfo>,
    qp: QpData,
    /// ω of the torque rows (dynamic rows, then the slack rows' zeros).
    omega: Vec<f64>,
    // Workspace, length m.
    inertia: Vec<JointMatrix>,
    nonlinear: Vec<JointVector>,
    qdd_desired: Vec<JointVector>,
    /// f_i: the correction that makes the feed-forward torque feasible.
    feasibility: Vec<JointVector>,
    /// f_0 of the previous sample.
    feasibility_prev: JointVector,
}

/// A generic pose at which the rows of set-up are evaluated: an entry of M
/// that is zero there is zero everywhere for any physical arm, so the rows'
/// sparsity pattern at set-up holds every later sample's (solvers that fix
/// a pattern at set-up rely on it).
const PATTERN_POSE: [f64; MAX_JOINTS] = [
    0.31, -0.47, 0.53, -0.61, 0.73, -0.89, 0.37, -0.41, 0.59, -0.67, 0.79, -0.83,
];

impl TorqueConstraints {
    /// The base QP of `base` with the torque rows of `limits` appended
    /// (validated here), their pattern evaluated with `model` at a generic
    /// pose. `ywt` and `p` give the default soft penalty; `h` is the period.
    pub fn new(
        base: &MpcConstraints,
        limits: &TorqueLimits,
        model: &dyn TorqueModel,
        ywt: &[f64],
        h: f64,
    ) -> Result<Self, MpcError> {
        limits.validate()?;
        let (n, p) = (base.joints(), base.p());
        if limits.torque_max.len() != n {
            return Err(MpcError::Constraint(format!(
                "torque limits are given for {} joints; the arm has {n}",
                limits.torque_max.len()
            )));
        }
        let m = limits
            .moves
            .map_or(base.m().saturating_sub(1).max(1), |k| k.min(base.m()));
        let penalty = match limits.kind {
            TorqueConstraintKind::Soft(pen) => {
                Some(pen.unwrap_or_else(|| SoftPenalty::default_for(ywt, p)))
            }
            TorqueConstraintKind::Hard => None,
        };
        let finite =
            |b: &JointVector| -> Vec<usize> { (0..n).filter(|&j| b[j].is_finite()).collect() };
        let up_joints = finite(&limits.torque_max);
        let lo_joints = finite(&limits.torque_min);
        let base_qp = base.qp_data();
        let (n_base_rows, n_base_var) = (base_qp.n_rows(), base_qp.n_var());
        let mut slack_col = [[None; MAX_JOINTS]; 2];
        let mut n_slack = 0;
        if penalty.is_some() {
            for (dir, js) in [&up_joints, &lo_joints].into_iter().enumerate() {
                for &j in js {
                    slack_col[dir][j] = Some(n_base_var + n_slack);
                    n_slack += 1;
                }
            }
        }
        let n_var = n_base_var + n_slack;
        let n_dyn = m * (up_joints.len() + lo_joints.len());
        let n_rows = n_base_rows + n_dyn + n_slack;

        let mut groups = Vec::new();
        let mut start = n_base_rows;
        for (block, js) in [
            (TorqueBlock::Upper, &up_joints),
            (TorqueBlock::Lower, &lo_joints),
        ] {
            for (t, &j) in js.iter().enumerate() {
                groups.push(TorqueGroupInfo {
                    block,
                    joint: j,
                    first_row: start + t,
                    stride: js.len(),
                    len: m,
                });
            }
            start += m * js.len();
        }
        for cols in &slack_col {
            for (j, col) in cols.iter().enumerate() {
                if col.is_some() {
                    groups.push(TorqueGroupInfo {
                        block: TorqueBlock::Slack,
                        joint: j,
                        first_row: start,
                        stride: 1,
                        len: 1,
                    });
                    start += 1;
                }
            }
        }

        // P = blockdiag(P_base, 2ρ₂ I); Ω = [Ω_base 0; torque rows].
        let rho2 = penalty.map_or(0.0, |pen| pen.quadratic);
        let hessian = Mat::<f64>::from_fn(n_var, n_var, |r, c| {
            if r < n_base_var && c < n_base_var {
                base_qp.hessian[(r, c)]
            } else if r == c {
                2.0 * rho2
            } else {
                0.0
            }
        });
        let mut omega = Mat::<f64>::zeros(n_rows, n_var);
        for c in 0..n_base_var {
            for r in 0..n_base_rows {
                omega[(r, c)] = base_qp.constraints[(r, c)];
            }
        }
        let mut row_groups = base_qp.groups();
        let n_base_groups = row_groups.len();
        row_groups.extend(groups.iter().map(|g| RowGroup {
            rows: (0..g.len).map(|t| g.first_row + g.stride * t).collect(),
        }));
        let mut this = Self {
            limits: limits.clone(),
            penalty,
            n,
            m,
            h,
            n_base_rows,
            n_base_var,
            n_base_groups,
            up_joints,
            lo_joints,
            slack_col,
            n_slack,
            groups,
            qp: QpData {
                hessian,
                constraints: omega,
                row_groups,
            },
            omega: vec![0.0; n_dyn + n_slack],
            inertia: vec![JointMatrix::zeros(n); m],
            nonlinear: vec![JointVector::zeros(n); m],
            qdd_desired: vec![JointVector::zeros(n); m],
            feasibility: vec![JointVector::zeros(n); m],
            feasibility_prev: JointVector::zeros(n),
        };
        // Slack rows −s ≤ 0 (constant), then the dynamic rows at the
        // pattern pose.
        let mut r = n_base_rows + n_dyn;
        for cols in &slack_col {
            for col in cols.iter().flatten() {
                this.qp.constraints[(r, *col)] = -1.0;
                r += 1;
            }
        }
        let zero = JointVector::zeros(n);
        let (mp, np) =
            model.inertia_and_nonlinear(&JointVector::from_slice(&PATTERN_POSE[..n]), &zero, &zero);
        this.inertia.fill(mp);
        this.nonlinear.fill(np);
        this.write_rows(&zero);
        crate::qp::check_qp_data(&this.qp)?;
        Ok(this)
    }

    /// The limits these rows enforce.
    pub fn limits(&self) -> &TorqueLimits {
        &self.limits
    }

    /// The slack penalty in force (`None`: hard).
    pub fn penalty(&self) -> Option<SoftPenalty> {
        self.penalty
    }

    /// The whole QP: base rows, then the torque rows.
    pub fn qp_data(&self) -> &QpData {
        &self.qp
    }

    /// Rows of the base controller (the torque rows start here).
    pub fn n_base_rows(&self) -> usize {
        self.n_base_rows
    }

    /// Variables of the base controller (the torque slacks start here).
    pub fn n_base_var(&self) -> usize {
        self.n_base_var
    }

    /// Number of torque slack variables.
    pub fn n_slack(&self) -> usize {
        self.n_slack
    }

    /// The rows that change every sample (`tau_up`, `tau_lo`).
    pub fn dynamic_rows(&self) -> std::ops::Range<usize> {
        let n_dyn = self.m * (self.up_joints.len() + self.lo_joints.len());
        self.n_base_rows..self.n_base_rows + n_dyn
    }

    /// The current dynamic rows, as handed to
    /// [`QpSolver::update_rows`](crate::qp::QpSolver::update_rows).
    pub fn dynamic_row_block(&self) -> MatRef<'_, f64> {
        let rows = self.dynamic_rows();
        self.qp
            .constraints
            .as_ref()
            .subrows(rows.start, rows.end - rows.start)
    }

    /// The torque row groups (they follow the base groups in
    /// `qp_data().row_groups`).
    pub fn groups(&self) -> &[TorqueGroupInfo] {
        &self.groups
    }

    /// The block of a row at or after [`Self::n_base_rows`].
    pub fn block_of(&self, row: usize) -> TorqueBlock {
        let dyn_rows = self.dynamic_rows();
        let n_up = self.m * self.up_joints.len();
        if row >= dyn_rows.end {
            TorqueBlock::Slack
        } else if row < dyn_rows.start + n_up {
            TorqueBlock::Upper
        } else {
            TorqueBlock::Lower
        }
    }

    /// Column of θ of the torque slack of `joint` (upper or lower bound).
    pub fn slack_column(&self, joint: usize, upper: bool) -> Option<usize> {
        self.slack_col[usize::from(!upper)][joint]
    }

    /// Writes the torque slacks' linear term `ρ₁` into `q` (length n_var).
    pub fn fill_slack_linear_term(&self, q: &mut [f64]) {
        let rho1 = self.penalty.map_or(0.0, |pen| pen.linear);
        q[self.n_base_var..].fill(rho1);
    }

    /// The largest torque slack in θ (0 without slacks) [N·m].
    pub fn max_slack(&self, theta: &[f64]) -> f64 {
        theta[self.n_base_var..].iter().copied().fold(0.0, f64::max)
    }

    /// M_i and N_i of the last [`Self::linearise`] (i = 0..m−1).
    pub fn linearisation(&self) -> (&[JointMatrix], &[JointVector]) {
        (&self.inertia, &self.nonlinear)
    }

    /// Evaluates M_i, N_i (module doc) for this sample. `e_dot` is the error
    /// rate the inner loop uses now (q̇ = q̇_d(k) − ė), `u_prev` is u(k−1),
    /// `plan` the previous sample's moves (length 6m; `None`: hold u(k−1)).
    /// Allocation-free.
    pub fn linearise(
        &mut self,
        model: &dyn TorqueModel,
        input: &TorqueInput<'_>,
        e_dot: &JointVector,
        u_prev: &JointVector,
        plan: Option<&[f64]>,
    ) {
        let reference = |i: usize| &input.reference[i.min(input.reference.len() - 1)];
        let r0 = reference(0);
        let qd0 = r0.qd - e_dot;
        let (m0, n0) = model.inertia_and_nonlinear(input.q, &qd0, &r0.qd);
        self.inertia[0] = m0;
        self.nonlinear[0] = n0;
        for i in 0..self.m {
            self.qdd_desired[i] = reference(i).qdd;
        }
        match self.limits.linearisation {
            TorqueLinearisation::HeldState => {
                for i in 1..self.m {
                    self.inertia[i] = m0;
                    self.nonlinear[i] = n0;
                }
            }
            TorqueLinearisation::PredictedTrajectory => {
                // ë = u from (e(k), ė(k)) under u(k+i) = u(k−1) + Σ planned
                // moves, the plan being the previous one shifted by a move.
                let h = self.h;
                let mut e = r0.q - input.q;
                let mut ed = *e_dot;
                let mut u = *u_prev;
                for i in 1..self.m {
                    if let Some(plan) = plan {
                        // Move i−1 of this sample is move i of the last plan.
                        let l = self.n * i;
                        u += JointVector::from_slice(&plan[l..l + self.n]);
                    }
                    e += ed * h + u * (0.5 * h * h);
                    ed += u * h;
                    let r = reference(i);
                    let (mi, ni) = model.inertia_and_nonlinear(&(r.q - e), &(r.qd - ed), &r.qd);
                    self.inertia[i] = mi;
                    self.nonlinear[i] = ni;
                }
            }
        }
    }

    /// The feasibility corrections f_i (i over the moves with torque rows)
    /// of the last [`Self::write_rows`]: `f_i = M_i⁻¹ (τ_ff − sat(τ_ff))`
    /// with `τ_ff = M_i q̈_d(k+i) + N_i` the reference's own feed-forward
    /// torque, i.e. the smallest-effort correction (in the sense of clipping
    /// the feed-forward) that makes it feasible; exactly 0 where τ_ff is
    /// within the limits.
    pub fn feasibility_corrections(&self) -> &[JointVector] {
        &self.feasibility
    }

    /// With [`TorqueLimits::feasibility_feedforward`], turns the move
    /// penalty `Σ‖Δu‖²_R` into `Σ‖Δu − Δf‖²_R` over the moves with torque
    /// rows, adding `−2R Δf_i` to the moves' part of the linear term `q`
    /// (P is unchanged); Δf_0 is taken against the previous sample's f_0.
    /// Without it, or where no feed-forward torque exceeds a limit, `q` is
    /// untouched. Allocation-free.
    pub fn shift_linear_term(&self, uwt: &[f64], q: &mut [f64]) {
        if !self.limits.feasibility_feedforward {
            return;
        }
        for i in 0..self.m {
            let prev = if i == 0 {
                &self.feasibility_prev
            } else {
                &self.feasibility[i - 1]
            };
            let df = self.feasibility[i] - prev;
            for j in 0..self.n {
                if df[j] != 0.0 {
                    q[self.n * i + j] -= 2.0 * uwt[j] * df[j];
                }
            }
        }
    }

    /// Ends a sample: its f_0 becomes the next sample's reference for Δf_0.
    pub fn end_sample(&mut self) {
        self.feasibility_prev = self.feasibility[0];
    }

    /// Back to the state after construction.
    pub fn reset(&mut self) {
        self.feasibility_prev = JointVector::zeros(self.n);
    }

    fn compute_feasibility(&mut self) {
        let lo = &self.limits.torque_min;
        let hi = &self.limits.torque_max;
        for i in 0..self.m {
            let tau = self.inertia[i].mul_vec(&self.qdd_desired[i]) + self.nonlinear[i];
            let excess = JointVector::from_fn(self.n, |j| tau[j] - tau[j].clamp(lo[j], hi[j]));
            self.feasibility[i] = if excess.iter().all(|&x| x == 0.0) {
                JointVector::zeros(self.n)
            } else {
                // M is positive definite for a physical arm; a failed
                // factorisation (NaN) leaves no correction.
                let f = self.inertia[i].solve_spd(&excess);
                if f.is_finite() {
                    f
                } else {
                    JointVector::zeros(self.n)
                }
            };
        }
    }

    /// Rewrites the dynamic rows of Ω and their ω, and the feasibility
    /// corrections, from the last [`Self::linearise`] and u(k−1).
    /// Allocation-free.
    pub fn write_rows(&mut self, u_prev: &JointVector) {
        self.compute_feasibility();
        let n = self.n;
        let first = self.n_base_rows;
        let omega = &mut self.qp.constraints;
        let mut r = first;
        let mut w = 0;
        for (sign, joints, dir) in [(-1.0, &self.up_joints, 0), (1.0, &self.lo_joints, 1)] {
            for i in 0..self.m {
                let mi = &self.inertia[i];
                // τ_i at ΔU = 0: M_i (q̈_d(k+i) − u(k−1)) + N_i.
                let tau_free = mi.mul_vec(&(self.qdd_desired[i] - u_prev)) + self.nonlinear[i];
                for &j in joints.iter() {
                    for l in 0..=i {
                        for c in 0..n {
                            omega[(r, n * l + c)] = sign * mi[(j, c)];
                        }
                    }
                    if let Some(col) = self.slack_col[dir][j] {
                        omega[(r, col)] = -1.0;
                    }
                    self.omega[w] = if dir == 0 {
                        self.limits.torque_max[j] - tau_free[j]
                    } else {
                        -self.limits.torque_min[j] + tau_free[j]
                    };
                    r += 1;
                    w += 1;
                }
            }
        }
    }

    /// The right-hand side of the whole QP: the base rows from `base`, the
    /// torque rows from the last [`Self::write_rows`].
    pub fn rhs<'a>(&'a self, base: MpcRhs<'a>) -> TorqueAwareRhs<'a> {
        TorqueAwareRhs { base, torque: self }
    }

    /// The applied torque τ(k+i) = M_i (q̈_d(k+i) − u(k+i)) + N_i of moves
    /// `du` (length ≥ 6m) from u(k−1), by the rows' own model (for checks).
    pub fn predicted_torque(&self, i: usize, u_prev: &JointVector, du: &[f64]) -> JointVector {
        let n = self.n;
        let mut u = *u_prev;
        for l in 0..=i {
            u += JointVector::from_slice(&du[n * l..n * (l + 1)]);
        }
        self.inertia[i].mul_vec(&(self.qdd_desired[i] - u)) + self.nonlinear[i]
    }

    /// Number of base row groups (the torque groups follow).
    pub fn n_base_groups(&self) -> usize {
        self.n_base_groups
    }
}

/// ω of a torque-aware sample: the base rows through [`MpcRhs`] (including
/// its structured searches), the torque rows from [`TorqueConstraints`].
#[derive(Clone, Copy, Debug)]
pub struct TorqueAwareRhs<'a> {
    base: MpcRhs<'a>,
    torque: &'a TorqueConstraints,
}

impl ConstraintRhs for TorqueAwareRhs<'_> {
    fn value(&self, row: usize) -> f64 {
        let nb = self.torque.n_base_rows;
        if row < nb {
            self.base.value(row)
        } else {
            self.torque.omega[row - nb]
        }
    }

    fn fill(&self, omega: &mut [f64]) {
        let nb = self.torque.n_base_rows;
        self.base.fill(&mut omega[..nb]);
        omega[nb..].copy_from_slice(&self.torque.omega);
    }

    fn most_violated(&self, group: usize, theta: &[f64]) -> Option<(usize, f64)> {
        if group < self.torque.n_base_groups {
            self.base.most_violated(group, theta)
        } else {
            None
        }
    }

    fn most_violated_in(&self, groups: &[usize], theta: &[f64], out: &mut [Option<(usize, f64)>]) {
        // The base groups come first in a part; they keep the base's shared
        // searches, the torque groups are scanned.
        let split = groups
            .iter()
            .position(|&g| g >= self.torque.n_base_groups)
            .unwrap_or(groups.len());
        self.base
            .most_violated_in(&groups[..split], theta, &mut out[..split]);
        for (o, &g) in out[split..].iter_mut().zip(&groups[split..]) {
            *o = self.most_violated(g, theta);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::constraints::{ConstraintSpec, OutputConstraints};
    use crate::control::discretise::tracking_error_model;
    use crate::control::model::{AugState, AugmentedModel};
    use crate::control::prediction::CondensedPrediction;
    use crate::robot::JointVector;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    const H: f64 = 0.01;

    fn prediction(p: usize, m: usize) -> CondensedPrediction {
        let aug = AugmentedModel::from_discrete(&tracking_error_model(H, 6).unwrap());
        CondensedPrediction::new(&aug, p, m, &[50.0; 6], &[60.0; 6]).unwrap()
    }

    fn model() -> ArmTorqueModel {
        ArmTorqueModel {
            arm: crate::robot::Arm::puma560(),
            options: DynamicsOptions::full(),
        }
    }

    fn random6(rng: &mut ChaCha8Rng, a: f64) -> JointVector {
        JointVector::from_fn(6, |_| rng.gen_range(-a..a))
    }

    /// Every torque row's `Ω_rθ − ω_r` is the torque of the law at move i
    /// minus its bound (minus the slack), with M and N evaluated where the
    /// module doc says: for the predicted trajectory, at the errors the
    /// condensed prediction Z = Ψx + ΘΔU gives for the shifted plan (an
    /// independent path to the same model), ė from its differences.
    fn check_rows(limits: &TorqueLimits, seed: u64) {
        let (p, m_control) = (20, 4);
        let m = limits.moves.map_or(m_control - 1, |k| k.min(m_control));
        let pred = prediction(p, m_control);
        let base = MpcConstraints::new(
            &pred,
            &ConstraintSpec::reference(OutputConstraints::Soft(None)),
        )
        .unwrap();
        let model = model();
        let mut tc = TorqueConstraints::new(&base, limits, &model, &[50.0; 6], H).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let q = random6(&mut rng, 1.0);
        let reference: Vec<RefPoint> = (0..m)
            .map(|_| RefPoint {
                q: q + random6(&mut rng, 0.05),
                qd: random6(&mut rng, 1.0),
                qdd: random6(&mut rng, 20.0),
            })
            .collect();
        let e_dot = random6(&mut rng, 0.5);
        let u_prev = random6(&mut rng, 5.0);
        let plan: Vec<f64> = (0..6 * m_control)
            .map(|_| rng.gen_range(-3.0..3.0))
            .collect();
        let input = TorqueInput {
            q: &q,
            reference: &reference,
        };
        tc.linearise(&model, &input, &e_dot, &u_prev, Some(&plan));
        tc.write_rows(&u_prev);
        let n_var = tc.qp_data().n_var();
        let theta: Vec<f64> = (0..n_var).map(|_| rng.gen_range(-2.0..2.0)).collect();

        // Where the rows should have evaluated M and N.
        let e0 = reference[0].q - q;
        let mut x = AugState::zeros(18);
        let ed_prev = e_dot - u_prev * H;
        x[..6].copy_from_slice(&(ed_prev * H + u_prev * (0.5 * H * H)));
        x[6..12].copy_from_slice(&(u_prev * H));
        x[12..].copy_from_slice(&e0);
        let mut shifted = vec![0.0; 6 * m_control];
        shifted[..6 * (m_control - 1)].copy_from_slice(&plan[6..]);
        let mut z = vec![0.0; 6 * p];
        pred.predict(&x, &shifted, &mut z);
        let e_at = |i: usize| {
            if i == 0 {
                e0
            } else {
                JointVector::from_fn(6, |j| z[6 * (i - 1) + j])
            }
        };
        let points: Vec<(JointVector, JointVector)> = (0..m)
            .map(|i| match (i, limits.linearisation) {
                (0, _) | (_, TorqueLinearisation::HeldState) => (q, reference[0].qd - e_dot),
                (_, TorqueLinearisation::PredictedTrajectory) => {
                    let u_i = u_prev
                        + (0..=i).fold(JointVector::zeros(6), |s, l| {
                            s + JointVector::from_fn(6, |j| shifted[6 * l + j])
                        });
                    let ed = (e_at(i + 1) - e_at(i)) / H - u_i * (0.5 * H);
                    (reference[i].q - e_at(i), reference[i].qd - ed)
                }
            })
            .collect();

        let data = tc.qp_data();
        let rows = tc.dynamic_rows();
        let mut rhs_all = vec![0.0; data.n_rows()];
        let base_rhs = base.rhs(&x, &u_prev);
        tc.rhs(base_rhs).fill(&mut rhs_all);
        let mut u = u_prev;
        let mut expected = Vec::new();
        let mut lower = Vec::new();
        for i in 0..m {
            u += JointVector::from_fn(6, |j| theta[6 * i + j]);
            let (qi, qdi) = points[i];
            let (mi, ni) = model.inertia_and_nonlinear(&qi, &qdi, &reference[i].qd);
            let tau = mi * (reference[i].qdd - u) + ni;
            for j in 0..6 {
                if limits.torque_max[j].is_finite() {
                    let s = tc.slack_column(j, true).map_or(0.0, |c| theta[c]);
                    expected.push(tau[j] - limits.torque_max[j] - s);
                }
            }
            for j in 0..6 {
                if limits.torque_min[j].is_finite() {
                    let s = tc.slack_column(j, false).map_or(0.0, |c| theta[c]);
                    lower.push(limits.torque_min[j] - tau[j] - s);
                }
            }
        }
        expected.extend(lower);
        assert_eq!(expected.len(), rows.len());
        for (r, want) in rows.clone().zip(&expected) {
            let lhs: f64 = (0..n_var)
                .map(|c| data.constraints[(r, c)] * theta[c])
                .sum();
            let got = lhs - rhs_all[r];
            assert!(
                (got - want).abs() <= 1e-9 * want.abs().max(1.0),
                "row {r}: {got} vs {want}"
            );
            let blk = tc.block_of(r);
            assert_ne!(blk, TorqueBlock::Slack);
        }
        // Slack rows −s ≤ 0, then nothing else.
        for (k, r) in (rows.end..data.n_rows()).enumerate() {
            assert_eq!(tc.block_of(r), TorqueBlock::Slack);
            let col = tc.n_base_var() + k;
            let lhs: f64 = (0..n_var)
                .map(|c| data.constraints[(r, c)] * theta[c])
                .sum();
            assert_eq!(lhs, -theta[col]);
            assert_eq!(rhs_all[r], 0.0);
        }
        // The base rows, P's base block and the base ω are the base QP's.
        let b = base.qp_data();
        let mut base_omega = vec![0.0; b.n_rows()];
        base.rhs(&x, &u_prev).fill(&mut base_omega);
        assert_eq!(&rhs_all[..b.n_rows()], &base_omega[..]);
        for c in 0..n_var {
            for r in 0..b.n_rows() {
                let want = if c < b.n_var() {
                    b.constraints[(r, c)]
                } else {
                    0.0
                };
                assert_eq!(data.constraints[(r, c)], want);
            }
            for r in 0..n_var {
                if r < b.n_var() && c < b.n_var() {
                    assert_eq!(data.hessian[(r, c)], b.hessian[(r, c)]);
                }
            }
        }
        // Groups: the base ones, then the torque ones, a partition.
        crate::qp::check_qp_data(data).unwrap();
        assert_eq!(tc.n_base_groups(), b.groups().len());
        for (g, info) in tc.groups().iter().enumerate() {
            let rows = &data.row_groups[tc.n_base_groups() + g].rows;
            assert_eq!(rows.len(), info.len);
            for (t, &r) in rows.iter().enumerate() {
                assert_eq!(r, info.first_row + info.stride * t);
                assert_eq!(tc.block_of(r), info.block);
            }
        }
    }

    #[test]
    fn rows_bound_the_law_s_torque_at_every_move() {
        let mut limits = TorqueLimits::puma560();
        // The default (m − 1 moves), every move, more than m (= m).
        check_rows(&limits, 21);
        limits.moves = Some(9);
        check_rows(&limits, 22);
        limits.moves = Some(4);
        for (seed, lin) in [
            (1, TorqueLinearisation::PredictedTrajectory),
            (2, TorqueLinearisation::HeldState),
        ] {
            limits.linearisation = lin;
            check_rows(&limits, seed);
            limits.kind = TorqueConstraintKind::Hard;
            check_rows(&limits, seed + 10);
            limits.kind = TorqueConstraintKind::default();
        }
        // Some joints without bounds, asymmetric ones elsewhere.
        limits.torque_max[1] = f64::INFINITY;
        limits.torque_min[4] = f64::NEG_INFINITY;
        limits.torque_min[0] = -10.0;
        limits.torque_max[0] = 40.0;
        check_rows(&limits, 5);
    }

    #[test]
    fn the_pattern_of_set_up_holds_every_pose_s_non_zeros() {
        let pred = prediction(10, 3);
        let base = MpcConstraints::new(&pred, &ConstraintSpec::unconstrained()).unwrap();
        let model = model();
        let mut tc =
            TorqueConstraints::new(&base, &TorqueLimits::puma560(), &model, &[50.0; 6], H).unwrap();
        let pattern = tc.dynamic_row_block().to_owned();
        let n_base_var = tc.n_base_var();
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        for _ in 0..50 {
            let q = random6(&mut rng, 3.0);
            let reference = [RefPoint {
                q,
                qd: random6(&mut rng, 2.0),
                qdd: random6(&mut rng, 50.0),
            }];
            let input = TorqueInput {
                q: &q,
                reference: &reference,
            };
            tc.linearise(
                &model,
                &input,
                &random6(&mut rng, 1.0),
                &JointVector::zeros(6),
                None,
            );
            tc.write_rows(&JointVector::from([0.0; 6]));
            let rows = tc.dynamic_row_block();
            for c in 0..rows.ncols() {
                for r in 0..rows.nrows() {
                    if rows[(r, c)] != 0.0 {
                        assert_ne!(pattern[(r, c)], 0.0, "entry ({r}, {c}) outside the pattern");
                    }
                }
            }
        }
        // Each row touches every joint's moves up to its own: M is full.
        // Default: torque rows on m − 1 = 2 of the 3 moves.
        let moves = 2;
        assert_eq!(pattern.nrows(), 2 * 6 * moves);
        for r in 0..pattern.nrows() {
            let i = (r % (6 * moves)) / 6;
            for c in 0..n_base_var {
                assert_eq!(pattern[(r, c)] != 0.0, c < 6 * (i + 1), "({r}, {c})");
            }
        }
    }

    #[test]
    fn feasibility_corrections_are_what_the_feed_forward_needs_and_shift_the_move_penalty() {
        let pred = prediction(10, 4);
        let base = MpcConstraints::new(&pred, &ConstraintSpec::unconstrained()).unwrap();
        let model = model();
        let mut limits = TorqueLimits::puma560();
        limits.linearisation = TorqueLinearisation::HeldState;
        let mut tc = TorqueConstraints::new(&base, &limits, &model, &[50.0; 6], H).unwrap();
        let q = JointVector::from([0.1, 0.4, -0.6, 0.2, 0.5, -0.3]);
        let qd = JointVector::from([0.5, -0.2, 0.3, 0.0, 0.1, 0.2]);
        // Feasible: a gentle reference needs no correction, exactly.
        let gentle = [RefPoint {
            q,
            qd,
            qdd: JointVector::repeat(6, 0.5),
        }];
        let input = TorqueInput {
            q: &q,
            reference: &gentle,
        };
        tc.linearise(
            &model,
            &input,
            &JointVector::zeros(6),
            &JointVector::zeros(6),
            None,
        );
        tc.write_rows(&JointVector::from([0.0; 6]));
        assert!(tc
            .feasibility_corrections()
            .iter()
            .all(|f| f.iter().all(|&v| v == 0.0)));
        let uwt = [60.0, 60.0, 60.0, 65.0, 60.0, 60.0];
        let mut q_lin = vec![1.5; tc.qp_data().n_var()];
        let before = q_lin.clone();
        tc.shift_linear_term(&uwt, &mut q_lin);
        assert_eq!(q_lin, before);

        // Infeasible on joints 1 and 4 at the later moves.
        let steep: Vec<RefPoint> = (0..3)
            .map(|i| RefPoint {
                q,
                qd,
                qdd: JointVector::from([100.0 * i as f64, 1.0, 0.0, -150.0 * i as f64, 0.0, 2.0]),
            })
            .collect();
        let input = TorqueInput {
            q: &q,
            reference: &steep,
        };
        tc.linearise(
            &model,
            &input,
            &JointVector::zeros(6),
            &JointVector::zeros(6),
            None,
        );
        tc.write_rows(&JointVector::from([0.0; 6]));
        let (mq, nq) = model.inertia_and_nonlinear(&q, &qd, &qd);
        let f = tc.feasibility_corrections().to_vec();
        assert_eq!(f.len(), 3);
        for (i, fi) in f.iter().enumerate() {
            let tau = mq * steep[i].qdd + nq;
            let excess = JointVector::from_fn(6, |j| {
                tau[j] - tau[j].clamp(limits.torque_min[j], limits.torque_max[j])
            });
            // M f = τ_ff − sat(τ_ff) (to the rounding of a 6 × 6 solve).
            assert!(
                (mq * fi - excess).amax() <= 1e-9 * excess.amax().max(1.0),
                "move {i}"
            );
            // And the corrected feed-forward is within the limits.
            let corrected = mq * (steep[i].qdd - fi) + nq;
            for j in 0..6 {
                assert!(corrected[j] <= limits.torque_max[j] + 1e-9);
                assert!(corrected[j] >= limits.torque_min[j] - 1e-9);
            }
        }
        assert_eq!(f[0], JointVector::zeros(6));
        assert!(f[2][0] > 0.0 && f[2][3] < 0.0);
        // q_i −= 2 R (f_i − f_{i−1}), f_{−1} = 0 at the first sample.
        let mut q_lin = vec![0.0; tc.qp_data().n_var()];
        tc.shift_linear_term(&uwt, &mut q_lin);
        for i in 0..3 {
            let prev = if i == 0 {
                JointVector::zeros(6)
            } else {
                f[i - 1]
            };
            for j in 0..6 {
                let want = -2.0 * uwt[j] * (f[i][j] - prev[j]);
                assert_eq!(q_lin[6 * i + j], want, "move {i} joint {j}");
            }
        }
        assert!(q_lin[18..].iter().all(|&v| v == 0.0));
        // Next sample: Δf_0 is taken against this sample's f_0; without the
        // option nothing changes.
        tc.end_sample();
        limits.feasibility_feedforward = false;
        let off = TorqueConstraints::new(&base, &limits, &model, &[50.0; 6], H).unwrap();
        let mut q_off = vec![0.25; off.qp_data().n_var()];
        off.shift_linear_term(&uwt, &mut q_off);
        assert!(q_off.iter().all(|&v| v == 0.25));
    }

    #[test]
    fn unusable_torque_limits_are_clear_errors() {
        let base = TorqueLimits::puma560();
        assert!(base.validate().is_ok());
        assert_eq!(base.torque_max, JointVector::from(PUMA560_MAX_TORQUE));
        assert_eq!(base.torque_min[1], -186.4);
        let mut cases = Vec::new();
        let mut l = base.clone();
        l.torque_min[2] = f64::NAN;
        cases.push((l, "torque_min[2]: is NaN"));
        let mut l = base.clone();
        l.torque_max[3] = -30.0;
        cases.push((l, "torque_min[3]: -24.2 must be below torque_max = -30"));
        let mut l = base.clone();
        l.torque_min[0] = f64::INFINITY;
        cases.push((l, "+inf"));
        let mut l = base.clone();
        l.torque_max[5] = f64::NEG_INFINITY;
        cases.push((l, "-inf"));
        let mut l = base.clone();
        l.kind = TorqueConstraintKind::Soft(Some(SoftPenalty {
            linear: 1.0,
            quadratic: 0.0,
        }));
        cases.push((l, "quadratic = 0"));
        for (limits, needle) in cases {
            let err = limits.validate().unwrap_err().to_string();
            assert!(err.contains(needle), "{err:?} should mention {needle:?}");
        }
    }

    #[test]
    fn limits_read_from_toml_with_defaults() {
        let l: TorqueLimits = toml::from_str(
            "torque_min = [-1, -2, -3, -4, -5, -6]\ntorque_max = [1, 2, 3, 4, 5, 6]\nkind = \"hard\"\nlinearisation = \"held-state\"\n",
        )
        .unwrap();
        assert_eq!(l.kind, TorqueConstraintKind::Hard);
        assert_eq!(l.linearisation, TorqueLinearisation::HeldState);
        let l: TorqueLimits = toml::from_str(
            "torque_min = [-1, -2, -3, -4, -5, -6]\ntorque_max = [1, 2, 3, 4, 5, 6]\n",
        )
        .unwrap();
        assert_eq!(l.kind, TorqueConstraintKind::Soft(None));
        assert_eq!(l.linearisation, TorqueLinearisation::PredictedTrajectory);
        assert!(toml::from_str::<TorqueLimits>(
            "torque_min = [0,0,0,0,0,0]\ntorque_max = [1,1,1,1,1,1]\ntypo = 1\n"
        )
        .is_err());
    }
}
