//! The predictive outer loop, one sample at a time (Table 1 of the paper).
//!
//! [`MpcController::step`]: (1) read the measured error y(k) and estimate the
//! augmented state; (2) form the linear term q = −ϑ and the right-hand side ω
//! (φ = P/2 and Ω were formed once at construction); (3) solve the QP;
//! (4) u(k) = u(k−1) + Δû(k|k); (5) store u(k); (6) return it.
//!
//! # Fallback on a non-optimal solve
//! If the solver reports anything but [`QpStatus::Optimal`] (an infeasible
//! hard problem, the iteration limit, a numerical failure) or returns a
//! non-finite move, the step still returns a safe u and flags it in the
//! [`StepRecord`] (`fallback = true`, the solver's status kept; a
//! non-finite move from an "optimal" solve is recorded as
//! [`QpStatus::Numerical`], so a non-optimal status is exactly a fallback).
//! The policy ([`FallbackPolicy`]) is by default the unconstrained optimal
//! first move (precomputed gain) clipped to the Δu bounds and then to the u
//! bounds; when u(k−1) is outside the u bounds by more than one Δu step,
//! the move is that whole step toward them, so u reaches its box.
//! Alternatively hold u(k−1). The output bounds and torque limits are not
//! enforced by a fallback.
//!
//! # Input delay ([`MpcSettings::input_delay`])
//! A robot that applies each command d samples after the measurement it
//! answers (d = 0: the paper's model, the command acting from its own
//! sample) makes the error obey `x(k+1) = A x(k) + B Δu(k−d)`. The
//! controller then plans from `x̂(k+d|k)`: the estimate `x̂(k|k)` stepped
//! d times through the model with the moves already sent but not yet
//! acting, Δu(k−d) … Δu(k−1), kept in a ring buffer preallocated at
//! construction. Its plan's first move acts at k+d, where its prediction
//! starts. The Kalman filter's predictor takes the move that acts now,
//! Δu(k−d), not the one just computed: the delay line's states (the moves
//! in the buffer) are known exactly, so the filter of the model augmented
//! with them has the same gains on x and zero covariance on the line,
//! which is this filter driven by the delayed move, followed by the
//! deterministic prediction above. d = 0 is today's step, operation for
//! operation.
//!
//! # Per-sample move bound ([`MpcController::set_move_bound`])
//! The Δu rows' right-hand side (and the fallback's clip) may be replaced,
//! sample by sample, by a tighter box than `du_max`: the control loop uses
//! it to keep `M(q)·Δu` inside a robot's torque-rate limit. Ω does not
//! change, so no rows are rewritten.
//!
//! # Torque limits
//! With [`MpcSettings::torque`] the QP also bounds the torque of the
//! computed-torque law over the control horizon ([`super::torque`]). Those
//! rows change every sample: the controller is built with the inner loop's
//! model ([`MpcController::with_torque_model`]), each step takes the measured
//! angles and the reference ahead ([`MpcController::step_with_torque`]),
//! rewrites the rows and hands them to the solver
//! ([`QpSolver::update_rows`]) before the solve.

use std::time::{Duration, Instant};

use super::constraints::{ConstraintBlock, ConstraintSpec, MpcConstraints};
use super::discretise::tracking_error_model;
pub use super::error::MpcError;
use super::kalman::{KalmanFilter, KalmanSettings, SteadyStateKalman};
use super::model::{AugState, AugmentedModel};
use super::prediction::{CondensedPrediction, ReferencePreview, UnconstrainedMove};
use super::torque::{TorqueBlock, TorqueConstraints, TorqueInput, TorqueLimits, TorqueModel};
use crate::qp::{
    build_solver, ConstraintRhs, QpData, QpError, QpSettings, QpSolver, QpStatus, SolverKind,
};
use crate::robot::JointVector;

/// The paper's move weights uwt (Section 3.4).
pub const PAPER_UWT: [f64; 6] = [60.0, 60.0, 60.0, 65.0, 60.0, 60.0];

/// The tuning of Section 3.4: period, horizons, weights.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MpcTuning {
    /// Sampling period h (s).
    pub h: f64,
    /// Prediction horizon p (steps).
    pub p: usize,
    /// Control horizon m (moves).
    pub m: usize,
    /// Output weights ywt (Q = diag(ywt) at every step), one per joint.
    pub ywt: JointVector,
    /// Move weights uwt (R = diag(uwt) for every move), one per joint.
    pub uwt: JointVector,
}

impl MpcTuning {
    /// The published tuning (six joints): h = 0.01 s, p = 150, m = 6,
    /// uwt = [60, 60, 60, 65, 60, 60], ywt = 50.
    pub fn paper() -> Self {
        Self {
            h: 0.01,
            p: 150,
            m: 6,
            ywt: JointVector::repeat(6, 50.0),
            uwt: JointVector::from(PAPER_UWT),
        }
    }

    /// A clear error unless h > 0 is finite, p ≥ m ≥ 1 and every weight is
    /// positive and finite.
    pub fn validate(&self) -> Result<(), MpcError> {
        if !(self.h.is_finite() && self.h > 0.0) {
            return Err(MpcError::Tuning(format!(
                "h = {} must be positive and finite",
                self.h
            )));
        }
        if self.m < 1 {
            return Err(MpcError::Tuning(format!(
                "m = {} must be at least 1",
                self.m
            )));
        }
        if self.p < self.m {
            return Err(MpcError::Tuning(format!(
                "p = {} must be at least m = {}",
                self.p, self.m
            )));
        }
        if self.uwt.len() != self.ywt.len() {
            return Err(MpcError::Tuning(format!(
                "ywt has {} values, uwt {}: give one per joint",
                self.ywt.len(),
                self.uwt.len()
            )));
        }
        for (name, w) in [("ywt", &self.ywt), ("uwt", &self.uwt)] {
            if let Some(j) = w.iter().position(|v| !(v.is_finite() && *v > 0.0)) {
                return Err(MpcError::Tuning(format!(
                    "{name}[{j}] = {} must be positive and finite",
                    w[j]
                )));
            }
        }
        Ok(())
    }
}

impl Default for MpcTuning {
    fn default() -> Self {
        Self::paper()
    }
}

/// Where the augmented state comes from.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum StateEstimation {
    /// The steady-state Kalman filter (9) from the measured error only.
    Kalman(KalmanSettings),
    /// "Perfect state": the error rate is measured too
    /// ([`MpcController::step_with_rate`]), x = [x_d(k) − x_d(k−1); e(k)].
    Measured,
}

impl Default for StateEstimation {
    fn default() -> Self {
        StateEstimation::Kalman(KalmanSettings::default())
    }
}

/// What a step returns when the solve was not optimal (module doc).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FallbackPolicy {
    /// The unconstrained first move, clipped to the Δu and u bounds.
    #[default]
    ClippedUnconstrained,
    /// u(k) = u(k−1).
    HoldPrevious,
}

/// Everything a [`MpcController`] is built from.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MpcSettings {
    /// Period, horizons, weights.
    pub tuning: MpcTuning,
    /// Bounds and soft/hard output constraints.
    pub constraints: ConstraintSpec,
    /// State estimation.
    #[serde(default)]
    pub estimation: StateEstimation,
    /// The QP solver.
    #[serde(default)]
    pub solver: SolverKind,
    /// Its settings.
    #[serde(default)]
    pub qp: QpSettings,
    /// The fallback policy.
    #[serde(default)]
    pub fallback: FallbackPolicy,
    /// Actuator torque limits of the computed-torque law (`None`: the
    /// paper's controller, no torque rows).
    #[serde(default)]
    pub torque: Option<TorqueLimits>,
    /// Samples between a measurement and the moment the command answering
    /// it acts (module doc, "Input delay"). Default 0: the paper's model.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub input_delay: usize,
}

fn is_zero(d: &usize) -> bool {
    *d == 0
}

/// The most samples of input delay a controller takes (a ring buffer of
/// that many moves is preallocated).
pub const MAX_INPUT_DELAY: usize = 100;

impl Default for MpcSettings {
    /// The paper's tuning, the reference QPs' bounds with soft output
    /// constraints, the Kalman filter, the default solver.
    fn default() -> Self {
        Self {
            tuning: MpcTuning::paper(),
            constraints: ConstraintSpec::reference(Default::default()),
            estimation: StateEstimation::default(),
            solver: SolverKind::default(),
            qp: QpSettings::default(),
            fallback: FallbackPolicy::default(),
            torque: None,
            input_delay: 0,
        }
    }
}

/// What one step did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepRecord {
    /// Sample index k (0 for the first step after construction/reset).
    pub k: usize,
    /// The solver's status.
    pub status: QpStatus,
    /// Whether u came from the fallback policy instead of the QP.
    pub fallback: bool,
    /// Solver iterations.
    pub iterations: usize,
    /// Active rows at the solution, all blocks.
    pub n_active: usize,
    /// Of those, u and Δu rows.
    pub n_active_input: usize,
    /// Of those, output (z) rows.
    pub n_active_output: usize,
    /// Of those, torque rows (τ_min ≤ τ(k+i) ≤ τ_max): > 0 when the torque
    /// limit, not a bound on u, is what binds.
    pub n_active_torque: usize,
    /// The largest slack of the soft output constraints (0: none used).
    pub slack_max: f64,
    /// The largest slack of soft torque limits [N·m] (0: none used).
    pub torque_slack_max: f64,
    /// Solve time as the solver measured it.
    pub solve_time: Duration,
    /// The whole step: estimation, formation of (q, ω), solve, bookkeeping.
    pub step_time: Duration,
    /// The formation of this sample's QP, timed apart from the solver: the
    /// torque rows (M and N along the control horizon, the rows and their
    /// ω rewritten; torque-aware only), then q and the right-hand side.
    /// Excludes the estimation, [`Self::row_update_time`] and the solve.
    pub formation_time: Duration,
    /// The solver taking this sample's torque rows
    /// ([`QpSolver::update_rows`]; zero without torque limits). With
    /// [`Self::solve_time`] it is the solver's share of the step.
    pub row_update_time: Duration,
    /// The applied move Δu(k).
    pub du: JointVector,
    /// The returned u(k).
    pub u: JointVector,
}

impl Default for StepRecord {
    fn default() -> Self {
        Self {
            k: 0,
            status: QpStatus::Optimal,
            fallback: false,
            iterations: 0,
            n_active: 0,
            n_active_input: 0,
            n_active_output: 0,
            n_active_torque: 0,
            slack_max: 0.0,
            torque_slack_max: 0.0,
            solve_time: Duration::ZERO,
            step_time: Duration::ZERO,
            formation_time: Duration::ZERO,
            row_update_time: Duration::ZERO,
            du: JointVector::default(),
            u: JointVector::default(),
        }
    }
}

// One per controller, inline: its joint vectors are copied per sample.
#[allow(clippy::large_enum_variant)]
enum Estimator {
    Kalman(Box<KalmanFilter>),
    Measured {
        prev: Option<(JointVector, JointVector)>,
    },
}

/// The torque rows and the model they are evaluated with.
struct TorqueAware {
    constraints: TorqueConstraints,
    model: Box<dyn TorqueModel>,
}

/// The predictive outer loop: constant data built once, per-sample work
/// allocation-free (the QP back end aside: Clarabel allocates internally).
pub struct MpcController {
    settings: MpcSettings,
    model: AugmentedModel,
    prediction: CondensedPrediction,
    unconstrained: UnconstrainedMove,
    constraints: MpcConstraints,
    torque: Option<TorqueAware>,
    solver: Box<dyn QpSolver>,
    estimator: Estimator,
    initialised: bool,
    solved_before: bool,
    k: usize,
    /// The state the QP planned from: x̂(k+d|k) (x̂(k|k) without delay).
    x_hat: AugState,
    /// x̂(k|k), the filtered (or measured) state of this sample.
    x_filtered: AugState,
    u_prev: JointVector,
    /// The moves sent but not yet acting, Δu(k−d) … Δu(k−1): d entries,
    /// the oldest at `delay_head`.
    delay_moves: Vec<JointVector>,
    delay_head: usize,
    /// The Δu bound of the next step (`du_max` unless
    /// [`Self::set_move_bound`] tightened it).
    du_bound: JointVector,
    // Workspace (sized at construction).
    vartheta: Vec<f64>,
    q: Vec<f64>,
    theta: Vec<f64>,
    record: StepRecord,
}

impl MpcController {
    /// Builds the model, prediction, constraints, filter and the solver
    /// named in `settings` (without torque limits: see
    /// [`Self::with_torque_model`]).
    pub fn new(settings: &MpcSettings) -> Result<Self, MpcError> {
        let (kind, qp) = (settings.solver, settings.qp.clone());
        Self::with_solver(settings, |data| build_solver(kind, data, &qp))
    }

    /// As [`Self::new`] with the solver made by `build` from the QP data
    /// (for solvers outside [`build_solver`], e.g. in tests).
    pub fn with_solver(
        settings: &MpcSettings,
        build: impl FnOnce(&QpData) -> Result<Box<dyn QpSolver>, QpError>,
    ) -> Result<Self, MpcError> {
        if settings.torque.is_some() {
            return Err(MpcError::TorqueModelRequired);
        }
        Self::build(settings, None, build)
    }

    /// As [`Self::new`], with the model of the computed-torque law that the
    /// torque limits of `settings` are evaluated with (it must be the inner
    /// loop's, so the bounded torque is the applied one). Without torque
    /// limits in `settings` the model is not used.
    pub fn with_torque_model(
        settings: &MpcSettings,
        model: Box<dyn TorqueModel>,
    ) -> Result<Self, MpcError> {
        let (kind, qp) = (settings.solver, settings.qp.clone());
        Self::with_torque_model_and_solver(settings, model, |data| build_solver(kind, data, &qp))
    }

    /// [`Self::with_torque_model`] with the solver made by `build`.
    pub fn with_torque_model_and_solver(
        settings: &MpcSettings,
        model: Box<dyn TorqueModel>,
        build: impl FnOnce(&QpData) -> Result<Box<dyn QpSolver>, QpError>,
    ) -> Result<Self, MpcError> {
        Self::build(settings, Some(model), build)
    }

    fn build(
        settings: &MpcSettings,
        torque_model: Option<Box<dyn TorqueModel>>,
        build: impl FnOnce(&QpData) -> Result<Box<dyn QpSolver>, QpError>,
    ) -> Result<Self, MpcError> {
        let t = &settings.tuning;
        t.validate()?;
        settings.constraints.validate()?;
        if settings.input_delay > MAX_INPUT_DELAY {
            return Err(MpcError::Tuning(format!(
                "input_delay = {} samples: at most {MAX_INPUT_DELAY}",
                settings.input_delay
            )));
        }
        if let Some(limits) = &settings.torque {
            limits.validate()?;
        }
        let n = t.ywt.len();
        if settings.constraints.joints() != n {
            return Err(MpcError::Constraint(format!(
                "the bounds are given for {} joints, the weights for {n}",
                settings.constraints.joints()
            )));
        }
        let model = AugmentedModel::from_discrete(&tracking_error_model(t.h, n)?);
        let prediction = CondensedPrediction::new(&model, t.p, t.m, &t.ywt, &t.uwt)?;
        let unconstrained = UnconstrainedMove::new(&prediction)?;
        let constraints = MpcConstraints::new(&prediction, &settings.constraints)?;
        let torque = match (&settings.torque, torque_model) {
            (Some(limits), Some(tm)) => Some(TorqueAware {
                constraints: TorqueConstraints::new(
                    &constraints,
                    limits,
                    tm.as_ref(),
                    &t.ywt,
                    t.h,
                )?,
                model: tm,
            }),
            _ => None,
        };
        let mut solver = match &torque {
            Some(ta) => build(ta.constraints.qp_data())?,
            None => build(constraints.qp_data())?,
        };
        if let Some(ta) = &torque {
            // Refuses at set-up a solver that cannot take per-sample rows.
            let tc = &ta.constraints;
            solver.update_rows(tc.dynamic_rows().start, tc.dynamic_row_block())?;
        }
        let estimator = match settings.estimation {
            StateEstimation::Kalman(k) => {
                let gains = SteadyStateKalman::new(&model, &k)?;
                Estimator::Kalman(Box::new(KalmanFilter::new(
                    gains,
                    model.clone(),
                    AugState::zeros(3 * n),
                )))
            }
            StateEstimation::Measured => Estimator::Measured { prev: None },
        };
        let n_var = torque
            .as_ref()
            .map_or(constraints.n_var(), |ta| ta.constraints.qp_data().n_var());
        let nu = constraints.n_moves();
        let mut q = vec![0.0; n_var];
        constraints.fill_slack_linear_term(&mut q);
        if let Some(ta) = &torque {
            ta.constraints.fill_slack_linear_term(&mut q);
        }
        Ok(Self {
            settings: settings.clone(),
            model,
            prediction,
            unconstrained,
            constraints,
            torque,
            solver,
            estimator,
            initialised: false,
            solved_before: false,
            k: 0,
            x_hat: AugState::zeros(3 * n),
            x_filtered: AugState::zeros(3 * n),
            u_prev: JointVector::zeros(n),
            delay_moves: vec![JointVector::zeros(n); settings.input_delay],
            delay_head: 0,
            du_bound: settings.constraints.du_max,
            vartheta: vec![0.0; nu],
            q,
            theta: vec![0.0; n_var],
            record: StepRecord::default(),
        })
    }

    /// Back to the state after construction: u(k−1) = 0, the state is
    /// re-initialised from the next measurement, k = 0.
    pub fn reset(&mut self) {
        self.initialised = false;
        self.solved_before = false;
        self.k = 0;
        let n = self.u_prev.len();
        self.x_hat = AugState::zeros(3 * n);
        self.x_filtered = AugState::zeros(3 * n);
        self.u_prev = JointVector::zeros(n);
        self.delay_moves.fill(JointVector::zeros(n));
        self.delay_head = 0;
        self.du_bound = self.settings.constraints.du_max;
        self.record = StepRecord::default();
        if let Estimator::Measured { prev } = &mut self.estimator {
            *prev = None;
        }
        if let Some(ta) = &mut self.torque {
            ta.constraints.reset();
        }
    }

    /// One sample from the measured error y(k) = e(k) (Kalman estimation).
    pub fn step(
        &mut self,
        y: &JointVector,
        preview: ReferencePreview<'_>,
    ) -> Result<JointVector, MpcError> {
        self.step_inner(y, None, preview, None)
    }

    /// One sample from the measured error and its rate; in Kalman mode the
    /// rate is not used.
    pub fn step_with_rate(
        &mut self,
        y: &JointVector,
        y_rate: &JointVector,
        preview: ReferencePreview<'_>,
    ) -> Result<JointVector, MpcError> {
        self.step_inner(y, Some(y_rate), preview, None)
    }

    /// One sample of a controller with torque limits: the measured error
    /// (and its rate in measured-state mode), the target preview, and the
    /// measured angles with the reference ahead for the torque rows. The
    /// torque law's velocity is `q̇_d(k) − ė(k)`, with ė as
    /// [`Self::error_rate`] gives it. Without torque limits `torque` is
    /// ignored.
    pub fn step_with_torque(
        &mut self,
        y: &JointVector,
        y_rate: Option<&JointVector>,
        preview: ReferencePreview<'_>,
        torque: &TorqueInput<'_>,
    ) -> Result<JointVector, MpcError> {
        self.step_inner(y, y_rate, preview, Some(torque))
    }

    fn step_inner(
        &mut self,
        y: &JointVector,
        y_rate: Option<&JointVector>,
        preview: ReferencePreview<'_>,
        torque_input: Option<&TorqueInput<'_>>,
    ) -> Result<JointVector, MpcError> {
        let t0 = Instant::now();
        // Reject bad inputs before any state changes.
        let n = self.u_prev.len();
        let count = |what, got: usize| {
            if got == n {
                Ok(())
            } else {
                Err(MpcError::JointCount {
                    what,
                    expected: n,
                    got,
                })
            }
        };
        count("measured error", y.len())?;
        if let Some(r) = y_rate {
            count("measured error rate", r.len())?;
        }
        if let Some(input) = torque_input {
            count("measured joint angles", input.q.len())?;
            for r in input.reference.iter().take(self.settings.tuning.m) {
                count("reference", r.q.len())?;
                count("reference rate", r.qd.len())?;
                count("reference acceleration", r.qdd.len())?;
            }
        }
        if !y.iter().all(|v| v.is_finite()) {
            return Err(MpcError::NonFinite("measured error"));
        }
        if let Some(r) = y_rate {
            if !r.iter().all(|v| v.is_finite()) {
                return Err(MpcError::NonFinite("measured error rate"));
            }
        }
        self.prediction.check_preview(&preview)?;
        let torque_input = match (&self.torque, torque_input) {
            (None, _) => None,
            (Some(_), None) => return Err(MpcError::TorqueInputRequired),
            (Some(_), Some(input)) => {
                if input.reference.is_empty() {
                    return Err(MpcError::EmptyReference);
                }
                let m = self.settings.tuning.m;
                let finite = input.q.iter().all(|v| v.is_finite())
                    && input.reference[..input.reference.len().min(m)]
                        .iter()
                        .all(|r| r.q.iter().chain(&r.qd).chain(&r.qdd).all(|v| v.is_finite()));
                if !finite {
                    return Err(MpcError::NonFinite("torque input (angles or reference)"));
                }
                Some(input)
            }
        };
        if self.settings.estimation == StateEstimation::Measured && y_rate.is_none() {
            return Err(MpcError::RateRequired);
        }

        // 1. The state estimate x̂(k|k).
        let x_hat = match &mut self.estimator {
            Estimator::Kalman(kf) => {
                if !self.initialised {
                    kf.reset(AugmentedModel::initial_state(y));
                }
                kf.correct(y)
            }
            Estimator::Measured { prev } => {
                let rate = y_rate.ok_or(MpcError::RateRequired)?;
                let (e_prev, r_prev) = prev.unwrap_or((*y, *rate));
                *prev = Some((*y, *rate));
                AugmentedModel::state_from_measurement(y, rate, &e_prev, &r_prev)
            }
        };
        self.initialised = true;
        self.x_filtered = x_hat;
        // 1a. With an input delay, the state the first move will act on.
        let x_hat = self.predict_through_delay(&x_hat);
        self.x_hat = x_hat;

        // 1b. The torque rows of this sample, handed to the solver.
        let t_form = Instant::now();
        let mut formation_time = Duration::ZERO;
        let mut row_update_time = Duration::ZERO;
        if let (Some(ta), Some(input)) = (&mut self.torque, torque_input) {
            let e_dot = match y_rate {
                Some(rate) if self.settings.estimation == StateEstimation::Measured => *rate,
                _ => error_rate(&x_hat, self.settings.tuning.h),
            };
            let nu = self.constraints.n_moves();
            let plan = self.solved_before.then_some(&self.theta[..nu]);
            ta.constraints
                .linearise(ta.model.as_ref(), input, &e_dot, &self.u_prev, plan);
            ta.constraints.write_rows(&self.u_prev);
            let t_update = Instant::now();
            formation_time = t_update - t_form;
            let tc = &ta.constraints;
            self.solver
                .update_rows(tc.dynamic_rows().start, tc.dynamic_row_block())?;
            row_update_time = t_update.elapsed();
        }

        // 2. q = −ϑ (slack part constant), ω lazily through MpcRhs.
        let t_q = Instant::now();
        self.prediction
            .vartheta_into(&x_hat, &preview, &mut self.vartheta);
        for (q, v) in self.q.iter_mut().zip(&self.vartheta) {
            *q = -v;
        }
        if let Some(ta) = &self.torque {
            ta.constraints
                .shift_linear_term(&self.settings.tuning.uwt, &mut self.q);
        }
        let base_rhs = self
            .constraints
            .rhs_with_du_max(&x_hat, &self.u_prev, &self.du_bound);
        formation_time += t_q.elapsed();

        // 3. Solve.
        let info = match &self.torque {
            Some(ta) => {
                let rhs = ta.constraints.rhs(base_rhs);
                self.solver
                    .solve(&self.q, &rhs, self.solved_before, &mut self.theta)
            }
            None => self
                .solver
                .solve(&self.q, &base_rhs, self.solved_before, &mut self.theta),
        };
        let nu = self.constraints.n_moves();
        let optimal =
            info.status == QpStatus::Optimal && self.theta[..nu].iter().all(|v| v.is_finite());

        // 4. u(k) = u(k−1) + Δû(k|k), or the fallback.
        let du = if optimal {
            self.solved_before = true;
            JointVector::from_slice(&self.theta[..n])
        } else {
            self.solved_before = false;
            self.fallback_move(&x_hat, &preview)
        };
        let u = self.u_prev + du;

        let (mut n_in, mut n_out, mut n_tau) = (0, 0, 0);
        let n_base_rows = self.constraints.n_rows();
        let n_base_var = self.constraints.n_var();
        if optimal {
            for &r in self.solver.active_rows() {
                if r >= n_base_rows {
                    if let Some(ta) = &self.torque {
                        if ta.constraints.block_of(r) != TorqueBlock::Slack {
                            n_tau += 1;
                        }
                    }
                    continue;
                }
                match self.constraints.block_of(r) {
                    ConstraintBlock::ZUpper | ConstraintBlock::ZLower => n_out += 1,
                    ConstraintBlock::Slack => {}
                    _ => n_in += 1,
                }
            }
        }
        let (slack_max, torque_slack_max) = if optimal {
            (
                self.constraints.max_slack(&self.theta[..n_base_var]),
                self.torque
                    .as_ref()
                    .map_or(0.0, |ta| ta.constraints.max_slack(&self.theta)),
            )
        } else {
            (0.0, 0.0)
        };

        // A finite status with a non-finite move is a numerical failure:
        // the record's status then says that the fallback ran.
        let status = if !optimal && info.status == QpStatus::Optimal {
            QpStatus::Numerical
        } else {
            info.status
        };

        // 5. Store; predict the next state with the move acting now
        // (Δu(k−d); this one without delay), and queue this one.
        let d = self.delay_moves.len();
        let acting = if d == 0 {
            du
        } else {
            std::mem::replace(&mut self.delay_moves[self.delay_head], du)
        };
        if d > 0 {
            self.delay_head = (self.delay_head + 1) % d;
        }
        if let Estimator::Kalman(kf) = &mut self.estimator {
            let filtered = self.x_filtered;
            kf.predict(&filtered, &acting);
        }
        if let Some(ta) = &mut self.torque {
            ta.constraints.end_sample();
        }
        self.u_prev = u;
        self.record = StepRecord {
            k: self.k,
            status,
            fallback: !optimal,
            iterations: info.iterations,
            n_active: if optimal { info.n_active } else { 0 },
            n_active_input: n_in,
            n_active_output: n_out,
            n_active_torque: n_tau,
            slack_max,
            torque_slack_max,
            solve_time: info.solve_time,
            step_time: t0.elapsed(),
            formation_time,
            row_update_time,
            du,
            u,
        };
        self.k += 1;
        // 6. Write out u(k).
        Ok(u)
    }

    /// x̂(k+d|k): `x` (= x̂(k|k)) stepped through the moves in the delay
    /// buffer, oldest first; `x` itself without delay.
    fn predict_through_delay(&self, x: &AugState) -> AugState {
        let d = self.delay_moves.len();
        let mut x = *x;
        for i in 0..d {
            x = self
                .model
                .step(&x, &self.delay_moves[(self.delay_head + i) % d]);
        }
        x
    }

    /// The state x̂(k+d|k) the next step would plan from, given its
    /// x̂(k|k) = `x` (the moves now in the delay buffer; `x` without
    /// delay). For checking the predictor.
    pub fn predict_delayed_state(&self, x: &AugState) -> AugState {
        self.predict_through_delay(x)
    }

    /// The moves sent but not yet acting, oldest first (Δu(k−d) …
    /// Δu(k−1) for the next step k): d entries.
    pub fn pending_moves(&self) -> impl Iterator<Item = &JointVector> + '_ {
        let d = self.delay_moves.len();
        (0..d).map(move |i| &self.delay_moves[(self.delay_head + i) % d])
    }

    /// Replaces the bound on |Δu| per sample (every move of the horizon)
    /// for the next steps, per joint, by `min(du_max, bound)`: the Δu rows'
    /// right-hand side and the fallback's clip. It holds until the next
    /// call or [`Self::reset`]. `bound` must be positive (a non-positive or
    /// NaN entry keeps `du_max` for that joint); a joint whose `du_max` is
    /// infinite has no Δu rows, so only its fallback clip tightens.
    pub fn set_move_bound(&mut self, bound: &JointVector) {
        let spec = &self.settings.constraints.du_max;
        for j in 0..self.du_bound.len() {
            let b = bound.get(j).copied().unwrap_or(f64::INFINITY);
            self.du_bound[j] = if b > 0.0 { spec[j].min(b) } else { spec[j] };
        }
    }

    /// The bound on |Δu| the next step uses.
    pub fn move_bound(&self) -> &JointVector {
        &self.du_bound
    }

    fn fallback_move(&self, x: &AugState, preview: &ReferencePreview<'_>) -> JointVector {
        let n = self.u_prev.len();
        match self.settings.fallback {
            FallbackPolicy::HoldPrevious => JointVector::zeros(n),
            FallbackPolicy::ClippedUnconstrained => {
                let spec = &self.settings.constraints;
                let du = self.unconstrained.first_move(x, preview);
                JointVector::from_fn(n, |j| {
                    let step = self.du_bound[j];
                    let d = du[j].clamp(-step, step);
                    // Keep u inside its bounds as far as the Δu bound allows.
                    let lo = (spec.u_min[j] - self.u_prev[j]).max(-step);
                    let hi = (spec.u_max[j] - self.u_prev[j]).min(step);
                    if lo <= hi {
                        d.clamp(lo, hi)
                    } else if self.u_prev[j] < spec.u_min[j] {
                        // u(k−1) is below the box by more than one Δu
                        // step: the whole step toward it, so that u
                        // reaches the box instead of staying out for good.
                        step
                    } else {
                        -step
                    }
                })
            }
        }
    }

    /// The record of the last step.
    pub fn last_record(&self) -> &StepRecord {
        &self.record
    }

    /// The settings this controller was built from.
    pub fn settings(&self) -> &MpcSettings {
        &self.settings
    }

    /// The augmented model.
    pub fn model(&self) -> &AugmentedModel {
        &self.model
    }

    /// Ψ, Θ, H.
    pub fn prediction(&self) -> &CondensedPrediction {
        &self.prediction
    }

    /// Ω, P, the row layout.
    pub fn constraints(&self) -> &MpcConstraints {
        &self.constraints
    }

    /// The QP data handed to the solver (with torque limits: the base rows,
    /// then the torque rows as of the last step).
    pub fn qp_data(&self) -> &QpData {
        match &self.torque {
            Some(ta) => ta.constraints.qp_data(),
            None => self.constraints.qp_data(),
        }
    }

    /// The torque rows, if the controller has torque limits.
    pub fn torque_constraints(&self) -> Option<&TorqueConstraints> {
        self.torque.as_ref().map(|ta| &ta.constraints)
    }

    /// The solver's name.
    pub fn solver_name(&self) -> &'static str {
        self.solver.name()
    }

    /// The unconstrained first-move gains.
    pub fn unconstrained_move(&self) -> &UnconstrainedMove {
        &self.unconstrained
    }

    /// The state the last step planned from: x̂(k|k), or with an input
    /// delay d, x̂(k+d|k) (module doc).
    pub fn state_estimate(&self) -> &AugState {
        &self.x_hat
    }

    /// x̂(k|k) of the last step (the filtered or measured state, before
    /// any prediction through an input delay).
    pub fn filtered_estimate(&self) -> &AugState {
        &self.x_filtered
    }

    /// u(k−1) for the next step (the last returned u).
    pub fn u_prev(&self) -> &JointVector {
        &self.u_prev
    }

    /// The full solution θ of the last solve (moves, then slacks).
    pub fn last_solution(&self) -> &[f64] {
        &self.theta
    }

    /// The linear term q of the last solve.
    pub fn last_linear_term(&self) -> &[f64] {
        &self.q
    }

    /// The active rows of the last solve and their multipliers (the solver's
    /// [`QpSolver::active_rows`], [`QpSolver::active_multipliers`]).
    pub fn last_active_set(&self) -> (&[usize], &[f64]) {
        (self.solver.active_rows(), self.solver.active_multipliers())
    }

    /// Writes the right-hand side ω of the last solve into `omega` (length
    /// `qp_data().n_rows()`), for checking a solve against another solver.
    /// Not for the hot path (it re-forms ω).
    pub fn last_rhs(&self, omega: &mut [f64]) {
        let u_before = self.u_prev - self.record.du;
        let base = self
            .constraints
            .rhs_with_du_max(&self.x_hat, &u_before, &self.du_bound);
        match &self.torque {
            Some(ta) => ta.constraints.rhs(base).fill(omega),
            None => base.fill(omega),
        }
    }
}

/// The error rate ė(k) from an augmented state x = [Δe; Δė; e] of the ZOH
/// double integrator: e(k) − e(k−1) = h ė(k−1) + h² a/2 and
/// ė(k) − ė(k−1) = h a give ė(k) = Δe/h + Δė/2.
pub fn error_rate(x: &AugState, h: f64) -> JointVector {
    let n = x.len() / 3;
    JointVector::from_fn(n, |j| x[j] / h + x[n + j] * 0.5)
}
