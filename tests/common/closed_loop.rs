//! A closed-loop QP sequence of the predictive controller on the linear
//! error model, where output constraints become active: shared by
//! tests/qp/qp_closed_loop.rs and benches/qp.rs (included by path).
//!
//! Plant: per joint the exact sampled double integrator of the tracking
//! error, `ë = u + w`, with `w` a disturbance the controller does not know:
//! the acceleration of filtered reference steps that the inner loop does not
//! cancel (a critically damped second-order filter, time constant 0.1 s,
//! step amplitudes 0.15–0.5 rad per joint, alternating in sign: at 0.1 s and
//! at 1.1 s). Unchecked, the steps would carry the error to 0.15–0.5 rad;
//! the controller holds it inside z ∈ [−0.05, 0.05] rad with the help of the
//! (soft) output constraints, which become active on the way. Perfect state
//! measurement; the reference's bounds (u ∈ [−50, 50] rad/s²,
//! |Δu| ≤ 10 rad/s², z ∈ [−0.05, 0.05] rad); the paper's weights.
#![allow(dead_code)]

use puma_mpc::control::{
    AugState, ConstraintSpec, MpcController, MpcSettings, MpcTuning, OutputConstraints,
    ReferencePreview, StateEstimation,
};
use puma_mpc::qp::{QpStatus, SolverKind};
use puma_mpc::robot::JointVector;

/// One sample's QP data: the state estimate and u(k−1) it was formed from.
#[derive(Clone, Copy, Debug)]
pub struct QpSample {
    pub x: AugState,
    pub u_prev: JointVector,
    /// Active rows (all, and output rows) and status of the controller's own
    /// solve (active set).
    pub n_active: usize,
    pub n_active_output: usize,
    pub status: QpStatus,
}

/// The scenario's length in seconds.
pub const DURATION: f64 = 2.0;

const STEP_AMPLITUDE: [f64; 6] = [0.2, 0.35, 0.5, 0.15, 0.3, 0.25];
const FILTER_TAU: f64 = 0.1;
const STEP_TIMES: [(f64, f64); 2] = [(0.1, 1.0), (1.1, -1.0)];

/// The disturbance acceleration w_j(t): the second derivative of
/// `Σ s·A_j (1 − (1 + τ'/τ) e^{−τ'/τ})`, τ' = t − t_step ≥ 0.
pub fn disturbance(t: f64) -> JointVector {
    let mut a = 0.0;
    for (t0, sign) in STEP_TIMES {
        let s = t - t0;
        if s >= 0.0 {
            a +=
                sign * (1.0 - s / FILTER_TAU) * (-s / FILTER_TAU).exp() / (FILTER_TAU * FILTER_TAU);
        }
    }
    JointVector::from_fn(6, |j| STEP_AMPLITUDE[j] * a)
}

/// The settings of the scenario at (h, p, m), with solver `solver`.
pub fn settings(h: f64, p: usize, m: usize, solver: SolverKind) -> MpcSettings {
    MpcSettings {
        tuning: MpcTuning {
            h,
            p,
            m,
            ..MpcTuning::paper()
        },
        constraints: ConstraintSpec::reference(OutputConstraints::Soft(None)),
        estimation: StateEstimation::Measured,
        solver,
        ..MpcSettings::default()
    }
}

/// Runs the scenario with the active-set controller and returns the
/// controller (its QP data and solver set up) and every sample's QP data.
pub fn run(h: f64, p: usize, m: usize) -> (MpcController, Vec<QpSample>) {
    let mut mpc = MpcController::new(&settings(h, p, m, SolverKind::ActiveSet)).expect("tuning");
    let n = (DURATION / h).round() as usize;
    let (mut e, mut e_dot) = (JointVector::zeros(6), JointVector::zeros(6));
    let mut samples = Vec::with_capacity(n);
    for k in 0..n {
        let u_prev = *mpc.u_prev();
        let u = mpc
            .step_with_rate(&e, &e_dot, ReferencePreview::Zero)
            .expect("finite measurements");
        let rec = mpc.last_record();
        samples.push(QpSample {
            x: *mpc.state_estimate(),
            u_prev,
            n_active: rec.n_active,
            n_active_output: rec.n_active_output,
            status: rec.status,
        });
        // Exact ZOH of ë = u + w over one period, w sampled at the period's start.
        let a = u + disturbance(k as f64 * h);
        e += e_dot * h + a * (h * h / 2.0);
        e_dot += a * h;
    }
    (mpc, samples)
}
