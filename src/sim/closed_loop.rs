//! The closed-loop run: the built parts of a run in ([`ClosedLoop`], which
//! [`crate::assembly::Assembly::closed_loop`] makes from a configuration),
//! one [`SampleRecord`] per sample out. This is the engine behind
//! `simulate`, and what `tune` runs per grid point (no files, no plots), so
//! both report the same metrics bit for bit. It reads no configuration.
//!
//! [`run_loop`] gives each sample to a [`SampleSink`] as it is made, so a
//! run's memory does not depend on its duration unless the sink keeps the
//! samples (a [`crate::sim::RunRecord`] keeps them; a
//! [`crate::sim::SummaryAccumulator`] only the metrics).
//!
//! Per sample k (t = k h):
//! 1. the sensors read the plant's angles (noise, quantisation);
//! 2. the [`ControlLoop`] computes τ(k) from them and the reference at k;
//! 3. τ is clipped if saturation is enabled;
//! 4. the sample is given to the sink (true angles, e = q_d − q with the
//!    true q);
//! 5. the plant advances by h under τ(k) and τ_d(t) (RK4 sub-steps).
//!
//! A run stops early, with [`RunRecord::diverged_at`] set, when the plant's
//! state is no longer finite or a tracking error exceeds
//! [`DIVERGENCE_ERROR`](super::record::DIVERGENCE_ERROR): the loop has lost the arm, and continuing would
//! only integrate nonsense.

use super::plant::{saturate, Disturbance, JointSensor, Plant};
use super::record::{DivergenceCause, RunEnd, SampleRecord, SampleSink, DIVERGENCE_ERROR};
use crate::control::control_loop::{ControlError, ControlInput, ControlLoop};
use crate::reference::{Reference, ReferenceError};
use crate::robot::JointVector;

/// Errors of a closed-loop run (all at set-up: a run that goes wrong
/// numerically ends as diverged instead).
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SimError {
    /// The reference does not fit the run (e.g. it leaves the joint limits).
    #[error(transparent)]
    Reference(#[from] ReferenceError),
    /// The controller could not be built.
    #[error(transparent)]
    Control(#[from] ControlError),
    /// The sink could not take a sample (e.g. `trajectory.csv` could not
    /// be written): the run was stopped there.
    #[error("{0}")]
    Output(String),
}

/// The built parts of one closed-loop run.
pub struct ClosedLoop<'r> {
    /// The controller (estimate → outer loop → computed torque).
    pub control: ControlLoop,
    /// The simulated arm, at rest at the reference's start.
    pub plant: Plant,
    /// The joint sensors (noise, quantisation).
    pub sensor: JointSensor,
    /// The disturbance torque τ_d(t).
    pub disturbance: Disturbance,
    /// The amplifiers' torque limits, when the saturation clips τ.
    pub saturation: Option<JointVector>,
    /// Whether the controller is given the plant's true q̇ (the perfect
    /// estimator) rather than estimating it.
    pub perfect_velocity: bool,
    /// The reference.
    pub reference: &'r Reference,
    /// The sample period h [s].
    pub h: f64,
    /// Samples to run.
    pub samples: usize,
    /// Reference samples the controller is given ahead (its moves m, ≥ 1).
    pub preview: usize,
}

/// Samples of the reference evaluated at a time, beyond the look-ahead the
/// controller reads (a window of the run's reference, refilled as the run
/// goes, so memory does not grow with the duration).
const REFERENCE_CHUNK: usize = 4096;

/// The engine: runs `parts` for their samples, giving each sample to `sink`
/// as it is made and calling `progress(k, n)` after each sample k of n.
/// Memory does not grow with the duration: the reference is sampled in
/// windows of [`REFERENCE_CHUNK`] samples (the assembly checked it against
/// the joint limits over the whole run), and nothing is allocated per
/// sample here. A sink's error ends the run with [`SimError::Output`].
pub fn run_loop(
    parts: ClosedLoop<'_>,
    sink: &mut dyn SampleSink,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<RunEnd, SimError> {
    let ClosedLoop {
        mut control,
        mut plant,
        mut sensor,
        disturbance,
        saturation,
        perfect_velocity: perfect,
        reference,
        h,
        samples: n,
        preview,
    } = parts;
    let mut sampled = reference.window(h, n, REFERENCE_CHUNK, preview);

    let mut end = RunEnd::completed(0);
    for k in 0..n {
        let t = k as f64 * h;
        let state = *plant.state();
        // The reference from k on, for the torque rows over the moves.
        let ahead = sampled.ahead(k);
        let r = &ahead[0];
        let e = r.q - state.q;
        let cause = if !(state.q.iter().chain(state.qd.iter()).all(|v| v.is_finite())) {
            Some(DivergenceCause::NonFiniteState)
        } else {
            (0..e.len())
                .find(|&j| e[j].abs() > DIVERGENCE_ERROR)
                .map(|j| DivergenceCause::ErrorBeyondLimit {
                    joint: j + 1,
                    error: e[j],
                })
        };
        if cause.is_some() {
            end.diverged_at = Some(t);
            end.cause = cause;
            break;
        }
        let q_meas = sensor.measure(&state.q);
        let input = ControlInput {
            q: &q_meas,
            qd: if perfect { Some(&state.qd) } else { None },
            reference: r,
        };
        let out = match control.step_with_preview(&input, ahead) {
            Ok(out) => *out,
            Err(ControlError::NonFinite(_)) => {
                end.diverged_at = Some(t);
                end.cause = Some(DivergenceCause::NonFiniteControl);
                break;
            }
            Err(other) => return Err(other.into()),
        };
        let (tau, saturated) = match &saturation {
            Some(tau_max) => saturate(&out.tau, tau_max),
            None => (out.tau, 0),
        };
        let mut record = SampleRecord::of_step(t, r.q, state.q, &out, tau, saturated);
        record.qd = Some(state.qd);
        sink.push(&record)
            .map_err(|e| SimError::Output(e.to_string()))?;
        end.samples += 1;
        plant.advance(&tau, &disturbance.at(t), h);
        progress(k, n);
    }
    end.plant = plant.events();
    Ok(end)
}
