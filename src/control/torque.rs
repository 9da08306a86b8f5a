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
