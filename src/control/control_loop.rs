//! One sample of the whole controller: estimate → outer loop → computed
//! torque. The same [`ControlLoop`] is driven by `simulate`, `tune`,
//! `bench-qp` and `run-hw`; none of them re-implements a piece of it.
//!
//! Per sample, from the measured joint angles q(k) and the reference
//! (q_d, q̇_d, q̈_d)(k):
//! 1. y = e(k) = q_d − q (measured).
//! 2. The error state. With the Kalman filter (9) on the augmented model
//!    x = [Δe; Δė; e], the rate follows from the increments of the ZOH
//!    double integrator: e(k) − e(k−1) = h ė(k−1) + h²a/2 and
//!    ė(k) − ė(k−1) = h a, so ė(k) = Δe/h + Δė/2. For the MPC the filter is
//!    the controller's own ([`super::mpc::MpcController::state_estimate`]); the other
//!    outer loops get an identical filter here. With perfect state, ė comes
//!    from the measured velocity.
//! 3. u(k) from the outer loop.
//! 4. τ = M(q)(q̈_d − u) + N(q, q̇) with q̇ = q̇_d − ė (friction at q̇ or at
//!    q̇_d, per [`FrictionCompensation`]).
//!
//! An MPC with torque limits ([`MpcSettings::torque`]) bounds this very
//! torque over its control horizon: it is built with a copy of the inner
//! loop's model and gets the measured angles and the reference ahead
//! ([`ControlLoop::step_with_preview`]).
//!
//! The MPC's controlled output is z = e with target 0 (the paper's
//! formulation), so its preview is [`ReferencePreview::Zero`]: the future
//! reference enters through q̈_d of each sample, not through the QP.
//! ([`crate::reference::SampledReference::preview`] gives q_d over a horizon
//! for formulations that need it.)
//!
//! # Input delay (MPC)
//! With [`MpcSettings::input_delay`] = d > 0 the command computed at k acts
//! at k+d. The MPC plans from x̂(k+d|k) (its module doc), and the inner
//! loop evaluates the law for that instant: the feed-forward q̇_d, q̈_d of
//! the reference d samples ahead (`ahead[d]`, the last one given if the
//! slice is shorter), and q̇ = q̇_d(k+d) − ė(k+d) from the predicted
//! error, so that ë = u holds from k+d on, where the prediction has it. M
//! and the rigid-body N are still taken at the measured q: a robot that
//! compensates gravity itself (the Franka link subtracts g at the measured
//! q) then cancels the model's gravity exactly, and q moves by d·h·q̇
//! (~ 3 mrad at 1 rad/s and 3 ms) in between. [`ControlOutput::error`]
//! stays the error at k (x̂(k|k), or the measurement).
//!
//! # Torque-rate-aware moves (MPC)
//! With [`ControlLoopSettings::torque_rate_step`] = r (N·m per sample, per
//! joint) each sample bounds the MPC's moves by a box |Δu_j| ≤ d_j
//! ([`super::mpc::MpcController::set_move_bound`]) such that the torque
//! change the moves cause, M(q)·Δu, stays within r on every joint for
//! any Δu in the box: `Σ_j |M_ij| d_j ≤ r_i` for every i, with
//! `d_j = α r_j / M_jj` and α = min_i r_i / Σ_j |M_ij| r_j / M_jj ≤ 1
//! (α = 1 for a diagonal M). M at the measured q, every sample. What is
//! left of a robot's rate limit over r is for the feed-forward's own
//! change and N's.
//!
//! Nothing here allocates per sample (the QP back end aside: Clarabel
//! allocates inside its solve; the active-set solver does not; checked by
//! `tests/alloc/control_loop_alloc.rs` with a counting allocator).

use std::time::{Duration, Instant};

use super::computed_torque::{ComputedTorque, FrictionCompensation};
use super::discretise::tracking_error_model;
use super::error::MpcError;
use super::kalman::{KalmanFilter, KalmanSettings, SteadyStateKalman};
use super::model::{AugState, AugmentedModel};
use super::mpc::{MpcSettings, StateEstimation};
use super::outer_loops::{ErrorState, OuterLoop, OuterLoopSettings};
use super::prediction::ReferencePreview;
use super::torque::TorqueInput;
use crate::qp::QpStatus;
use crate::reference::RefPoint;
use crate::robot::{Arm, CoulombModel, Friction, JointMatrix, JointVector};

/// Where the controller's error rate comes from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Estimation {
    /// The steady-state Kalman filter from the measured angles only.
    Kalman(KalmanSettings),
    /// The measured joint velocities ([`ControlInput::qd`] must be given).
    Perfect,
    /// Raw measurements, no filter: e as measured, ė by the backward
    /// difference (e(k) − e(k−1))/h (0 at the first sample).
    FiniteDifference,
}

/// Everything a [`ControlLoop`] is built from.
#[derive(Clone, Debug)]
pub struct ControlLoopSettings {
    /// Sample period h (s).
    pub h: f64,
    /// The outer loop. For the MPC, its tuning's h must equal `h`, and its
    /// estimation is set from `estimation`.
    pub outer: OuterLoopSettings,
    /// How the error rate is obtained.
    pub estimation: Estimation,
    /// The controller's model of the arm.
    pub model: Arm,
    /// Which friction the computed torque compensates.
    pub model_friction: Friction,
    /// Its Coulomb treatment through q̇ = 0.
    pub coulomb: CoulombModel,
    /// Which velocity the friction is compensated at, and how much of the
    /// Coulomb level.
    pub friction_compensation: FrictionCompensation,
    /// The torque change per sample [N·m] the MPC's moves may cause on each
    /// joint through M(q) (module doc); `None`: no such bound (other outer
    /// loops ignore it).
    pub torque_rate_step: Option<JointVector>,
}

/// Errors of a control loop: at set-up, or a bad measurement.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ControlError {
    /// The outer loop could not be built or refused a sample.
    #[error(transparent)]
    Mpc(#[from] MpcError),
    /// NaN or infinity in a measurement or reference (named).
    #[error("non-finite value in the {0}")]
    NonFinite(&'static str),
    /// A measurement or reference with a number of joints other than the
    /// model's.
    #[error("the {what} has {got} joints; the controller's model has {expected}")]
    JointCount {
        /// The input.
        what: &'static str,
        /// The model's n.
        expected: usize,
        /// What was given.
        got: usize,
    },
    /// Perfect-state estimation needs the measured velocity.
    #[error("perfect-state estimation needs the measured joint velocities")]
    VelocityRequired,
    /// Settings that do not fit together.
    #[error("control loop settings: {0}")]
    Settings(String),
}

/// One sample's inputs.
#[derive(Clone, Copy, Debug)]
pub struct ControlInput<'a> {
    /// Measured joint angles q(k) (rad).
    pub q: &'a JointVector,
    /// Measured joint velocities (rad/s), for perfect-state estimation.
    pub qd: Option<&'a JointVector>,
    /// The reference at this sample.
    pub reference: &'a RefPoint,
}

/// What the QP of an MPC step did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct QpStepInfo {
    /// How the solve ended.
    pub status: QpStatus,
    /// Whether the fallback move was applied (status not optimal).
    pub fallback: bool,
    /// Solver iterations.
    pub iterations: usize,
    /// Active rows at the solution.
    pub n_active: usize,
    /// Largest slack of the soft output constraints.
    pub slack_max: f64,
    /// Active torque rows: > 0 when the torque limit (not a bound on u)
    /// binds.
    pub n_active_torque: usize,
    /// Largest slack of soft torque limits [N·m].
    pub torque_slack_max: f64,
    /// Solve time.
    pub solve_time: Duration,
}

/// One sample's outputs.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ControlOutput {
    /// The torque command τ(k) (N·m).
    pub tau: JointVector,
    /// The outer loop's u(k) (rad/s²).
    pub u: JointVector,
    /// The error state the outer loop saw (e filtered or measured, ė
    /// estimated or measured).
    pub error: ErrorState,
    /// The QP's report (MPC only).
    pub qp: Option<QpStepInfo>,
    /// Wall time of the whole step.
    pub step_time: Duration,
}

enum RateSource {
    /// The MPC's own filter.
    MpcFilter,
    /// A filter for the other outer loops.
    Kalman {
        filter: Box<KalmanFilter>,
        started: bool,
    },
    /// Measured velocities.
    Perfect,
    /// Backward differences of the measured error.
    FiniteDifference { prev: Option<JointVector> },
}

/// The controller, one sample at a time.
pub struct ControlLoop {
    h: f64,
    n: usize,
    outer: OuterLoop,
    inner: ComputedTorque,
    rate: RateSource,
    u_prev: JointVector,
    torque_rate_step: Option<JointVector>,
    output: ControlOutput,
}

/// The box |Δu_j| ≤ d_j inside which `|M Δu|_i ≤ r_i` on every joint i
/// (module doc: d_j = α r_j / M_jj, α = min_i r_i / Σ_j |M_ij| r_j / M_jj).
/// Entries of r that are not positive and finite give no bound (d_j = ∞,
/// and that joint is left out of α).
pub fn move_bound_for_torque_step(m: &JointMatrix, r: &JointVector) -> JointVector {
    let n = m.dim();
    let usable = |j: usize| r[j].is_finite() && r[j] > 0.0 && m[(j, j)] > 0.0;
    let base = JointVector::from_fn(n, |j| if usable(j) { r[j] / m[(j, j)] } else { 0.0 });
    let mut alpha = 1.0f64;
    for i in (0..n).filter(|&i| usable(i)) {
        let reach: f64 = (0..n).map(|j| m[(i, j)].abs() * base[j]).sum();
        if reach > 0.0 {
            alpha = alpha.min(r[i] / reach);
        }
    }
    JointVector::from_fn(n, |j| {
        if usable(j) {
            alpha * base[j]
        } else {
            f64::INFINITY
        }
    })
}

/// The error state from an augmented estimate x̂(k|k) = [Δe; Δė; e]
/// (module doc): e, and ė = Δe/h + Δė/2.
pub fn error_from_augmented(x: &AugState, h: f64) -> ErrorState {
    let n = x.len() / 3;
    ErrorState {
        e: JointVector::from_slice(&x[2 * n..]),
        e_dot: JointVector::from_fn(n, |j| x[j] / h + x[n + j] * 0.5),
    }
}

/// Perfect-state MPC gets the measured rate; otherwise its own Kalman filter.
fn mpc_estimation(estimation: &Estimation) -> StateEstimation {
    match estimation {
        Estimation::Kalman(k) => StateEstimation::Kalman(*k),
        Estimation::Perfect | Estimation::FiniteDifference => StateEstimation::Measured,
    }
}

impl ControlLoop {
    /// Builds the outer loop (for the MPC: prediction, constraints, filter,
    /// QP solver), the inner loop and the estimator.
    pub fn new(settings: &ControlLoopSettings) -> Result<Self, ControlError> {
        let (h, n) = (settings.h, settings.model.dof());
        let outer_settings = match &settings.outer {
            OuterLoopSettings::Mpc(mpc) => {
                if mpc.tuning.h != h {
                    return Err(ControlError::Settings(format!(
                        "the MPC's period {} differs from the loop's {h}",
                        mpc.tuning.h
                    )));
                }
                let mut mpc: MpcSettings = (**mpc).clone();
                mpc.estimation = mpc_estimation(&settings.estimation);
                OuterLoopSettings::Mpc(Box::new(mpc))
            }
            other => other.clone(),
        };
        let inner = ComputedTorque::new(
            settings.model.clone(),
            settings.model_friction,
            settings.coulomb,
            settings.friction_compensation,
        );
        let outer = OuterLoop::with_torque_model(&outer_settings, h, Box::new(inner.clone()))?;
        let rate = match (&outer, &settings.estimation) {
            (_, Estimation::Perfect) => RateSource::Perfect,
            (_, Estimation::FiniteDifference) => RateSource::FiniteDifference { prev: None },
            // The filter's model is ë = u, which joint-pd (u = 0, its
            // torque added after) does not make true: its estimate would
            // lag the motion, and Kd on a lagging rate destabilises a light
            // joint. Backward differences of the measured error instead.
            (OuterLoop::JointPd(_), Estimation::Kalman(_)) => {
                RateSource::FiniteDifference { prev: None }
            }
            (OuterLoop::Mpc(_), Estimation::Kalman(_)) => RateSource::MpcFilter,
            (_, Estimation::Kalman(k)) => {
                let model = AugmentedModel::from_discrete(
                    &tracking_error_model(h, n).map_err(MpcError::from)?,
                );
                let gains = SteadyStateKalman::new(&model, k)?;
                RateSource::Kalman {
                    filter: Box::new(KalmanFilter::new(gains, model, AugState::zeros(3 * n))),
                    started: false,
                }
            }
        };
        Ok(ControlLoop {
            h,
            n,
            outer,
            inner,
            rate,
            u_prev: JointVector::zeros(n),
            torque_rate_step: settings.torque_rate_step,
            output: ControlOutput::default(),
        })
    }

    /// The outer loop.
    pub fn outer(&self) -> &OuterLoop {
        &self.outer
    }

    /// The inner loop.
    pub fn inner(&self) -> &ComputedTorque {
        &self.inner
    }

    /// The sample period.
    pub fn h(&self) -> f64 {
        self.h
    }

    /// Number of joints n of the controller's model.
    pub fn joints(&self) -> usize {
        self.n
    }

    /// The last step's output.
    pub fn last_output(&self) -> &ControlOutput {
        &self.output
    }

    /// Back to the state after construction (u(k−1) = 0, estimator
    /// re-initialised from the next measurement).
    pub fn reset(&mut self) {
        self.outer.reset();
        match &mut self.rate {
            RateSource::Kalman { started, .. } => *started = false,
            RateSource::FiniteDifference { prev } => *prev = None,
            RateSource::MpcFilter | RateSource::Perfect => {}
        }
        self.u_prev = JointVector::zeros(self.n);
        self.output = ControlOutput::default();
    }

    /// One sample: estimate, outer loop, computed torque. An MPC with torque
    /// limits sees only the current reference here, held over its moves; give
    /// it the reference ahead with [`Self::step_with_preview`].
    pub fn step(&mut self, input: &ControlInput<'_>) -> Result<&ControlOutput, ControlError> {
        self.step_with_preview(input, std::slice::from_ref(input.reference))
    }

    /// As [`Self::step`], with the reference from this sample on
    /// (`ahead[i]` at k+i, `ahead[0]` = `input.reference`; as long as the
    /// MPC's torque rows reach, shorter near the end of a run), which an MPC
    /// with torque limits bounds the torque along. Other outer loops ignore
    /// it.
    pub fn step_with_preview(
        &mut self,
        input: &ControlInput<'_>,
        ahead: &[RefPoint],
    ) -> Result<&ControlOutput, ControlError> {
        let t0 = Instant::now();
        let r = input.reference;
        let n = self.n;
        let count = |what, got: usize| {
            if got == n {
                Ok(())
            } else {
                Err(ControlError::JointCount {
                    what,
                    expected: n,
                    got,
                })
            }
        };
        count("measured joint angles", input.q.len())?;
        count("reference", r.q.len())?;
        count("reference rate", r.qd.len())?;
        count("reference acceleration", r.qdd.len())?;
        if let Some(qd) = input.qd {
            count("measured joint velocities", qd.len())?;
        }
        if !input.q.iter().all(|v| v.is_finite()) {
            return Err(ControlError::NonFinite("measured joint angles"));
        }
        if !(r.q.iter().chain(r.qd.iter()).chain(r.qdd.iter())).all(|v| v.is_finite()) {
            return Err(ControlError::NonFinite("reference"));
        }
        let y = r.q - input.q;
        let measured_rate = match input.qd {
            Some(qd) => {
                if !qd.iter().all(|v| v.is_finite()) {
                    return Err(ControlError::NonFinite("measured joint velocities"));
                }
                Some(r.qd - qd)
            }
            None => None,
        };
        let measured_rate = match &mut self.rate {
            RateSource::FiniteDifference { prev } => {
                let rate = prev.map_or(JointVector::zeros(n), |p| (y - p) / self.h);
                *prev = Some(y);
                Some(rate)
            }
            _ => measured_rate,
        };
        let rate_is_measured = matches!(
            self.rate,
            RateSource::Perfect | RateSource::FiniteDifference { .. }
        );

        // 1–3: estimate and outer loop.
        let mut qp = None;
        // With an input delay: the reference and the error rate the inner
        // loop evaluates the law at (module doc).
        let mut delayed: Option<(&RefPoint, JointVector)> = None;
        let (u, error) = match &mut self.outer {
            OuterLoop::Mpc(mpc) => {
                let d = mpc.settings().input_delay;
                if let Some(step) = &self.torque_rate_step {
                    let m = self.inner.inertia(input.q);
                    mpc.set_move_bound(&move_bound_for_torque_step(&m, step));
                }
                let u = if mpc.torque_constraints().is_some() {
                    let rate = match (rate_is_measured, &measured_rate) {
                        (true, Some(rate)) => Some(rate),
                        (true, None) => return Err(ControlError::VelocityRequired),
                        _ => None,
                    };
                    let torque = TorqueInput {
                        q: input.q,
                        reference: if ahead.is_empty() {
                            std::slice::from_ref(r)
                        } else {
                            &ahead[d.min(ahead.len() - 1)..]
                        },
                    };
                    mpc.step_with_torque(&y, rate, ReferencePreview::Zero, &torque)?
                } else {
                    match (rate_is_measured, measured_rate) {
                        (true, Some(rate)) => {
                            mpc.step_with_rate(&y, &rate, ReferencePreview::Zero)?
                        }
                        (true, None) => return Err(ControlError::VelocityRequired),
                        _ => mpc.step(&y, ReferencePreview::Zero)?,
                    }
                };
                let rec = mpc.last_record();
                qp = Some(QpStepInfo {
                    status: rec.status,
                    fallback: rec.fallback,
                    iterations: rec.iterations,
                    n_active: rec.n_active,
                    slack_max: rec.slack_max,
                    n_active_torque: rec.n_active_torque,
                    torque_slack_max: rec.torque_slack_max,
                    solve_time: rec.solve_time,
                });
                let error = match measured_rate {
                    Some(rate) if rate_is_measured => ErrorState { e: y, e_dot: rate },
                    _ => error_from_augmented(mpc.filtered_estimate(), self.h),
                };
                if d > 0 {
                    let rd = ahead.get(d).or(ahead.last()).unwrap_or(r);
                    let ahead_rate = error_from_augmented(mpc.state_estimate(), self.h).e_dot;
                    delayed = Some((rd, ahead_rate));
                }
                (u, error)
            }
            other => {
                let (error, filtered) = match &mut self.rate {
                    RateSource::Kalman { filter, started } => {
                        if !*started {
                            filter.reset(AugmentedModel::initial_state(&y));
                            *started = true;
                        }
                        let x = filter.correct(&y);
                        (error_from_augmented(&x, self.h), Some(x))
                    }
                    RateSource::Perfect | RateSource::FiniteDifference { .. } => {
                        match measured_rate {
                            Some(rate) => (ErrorState { e: y, e_dot: rate }, None),
                            None => return Err(ControlError::VelocityRequired),
                        }
                    }
                    RateSource::MpcFilter => unreachable!("only the MPC uses its own filter"),
                };
                let u = match other {
                    OuterLoop::JointPd(_) => JointVector::zeros(n),
                    OuterLoop::Pd(pd) => pd.output(&error),
                    OuterLoop::Pid(pid) => pid.output(&error),
                    OuterLoop::Lqr(lqr) => lqr.output(&error),
                    OuterLoop::None => JointVector::zeros(n),
                    OuterLoop::Mpc(_) => unreachable!("handled above"),
                };
                if let (RateSource::Kalman { filter, .. }, Some(x)) = (&mut self.rate, filtered) {
                    filter.predict(&x, &(u - self.u_prev));
                }
                (u, error)
            }
        };

        // 4: computed torque at the measured angles and the estimated rate.
        let mut tau = match delayed {
            None => {
                let qd = r.qd - error.e_dot;
                self.inner.torque(input.q, &qd, &r.qd, &r.qdd, &u)
            }
            Some((rd, e_dot)) => {
                let qd = rd.qd - e_dot;
                self.inner.torque(input.q, &qd, &rd.qd, &rd.qdd, &u)
            }
        };
        if let OuterLoop::JointPd(pd) = &mut self.outer {
            tau += pd.torque(&error);
        }
        self.u_prev = u;
        self.output = ControlOutput {
            tau,
            u,
            error,
            qp,
            step_time: t0.elapsed(),
        };
        Ok(&self.output)
    }
}
