//! The setpoint filter: piecewise-constant joint targets through a critically
//! damped second-order filter per joint, evaluated in closed form.
//!
//! Each joint follows q̈_d = ω²(r − q_d) − 2ω q̇_d, ω = 1/τ, i.e. the transfer
//! function 1/(τs + 1)², with r the target of the current row. Between two
//! rows r is constant and the solution is exact:
//! with x = q_d − r, c = q̇_d(t₀) + ω x(t₀) and s = t − t₀,
//!
//! ```text
//! x(s)  = (x₀ + c s) e^(−ωs)
//! ẋ(s)  = (v₀ − ω c s) e^(−ωs)
//! ẍ(s)  = (ω² c s − ω c − ω v₀) e^(−ωs)
//! ```
//!
//! so q_d, q̇_d, q̈_d are known exactly at any time (no discretisation error, any
//! sample period, any preview), and the state at each row's time is carried
//! over from the previous segment once, at construction.
//!
//! A step of Δ from rest asks for at most |Δ|/τ² rad/s² (at the step) and
//! |Δ|/(eτ) rad/s (at s = τ), and never overshoots.

use super::RefPoint;
use crate::robot::JointVector;

/// Critically damped second-order setpoint filter over a table of
/// piecewise-constant targets.
#[derive(Clone, Debug)]
pub struct SetpointFilter {
    omega: f64,
    /// Row times, strictly increasing, the first 0.
    times: Vec<f64>,
    /// Target of each row.
    targets: Vec<JointVector>,
    /// Filter state (q_d, q̇_d) at each row's time, before its target applies.
    states: Vec<(JointVector, JointVector)>,
}

impl SetpointFilter {
    /// Builds the filter for rows `(times[i], targets[i])`; the filter starts
    /// at rest at `targets[0]`. `times` must be strictly increasing starting
    /// at 0 and `time_constant` > 0 (the CSV reader checks both).
    pub fn new(times: Vec<f64>, targets: Vec<JointVector>, time_constant: f64) -> Self {
        let start = targets[0];
        Self::build(1.0 / time_constant, times, targets, start)
    }

    /// The same rows, the filter starting at rest at `q0` instead of the
    /// first row's target: from `q0` the filter moves to the first target,
    /// then on as before (`run-hw`: the robot's first State is the start
    /// pose).
    pub fn starting_at(&self, q0: &JointVector) -> Self {
        Self::build(self.omega, self.times.clone(), self.targets.clone(), *q0)
    }

    fn build(omega: f64, times: Vec<f64>, targets: Vec<JointVector>, start: JointVector) -> Self {
        let mut states = Vec::with_capacity(times.len());
        let mut q = start;
        let mut v = JointVector::zeros(start.len());
        for i in 0..times.len() {
            states.push((q, v));
            if i + 1 < times.len() {
                let p = segment(omega, &q, &v, &targets[i], times[i + 1] - times[i]);
                q = p.q;
                v = p.qd;
            }
        }
        SetpointFilter {
            omega,
            times,
            targets,
            states,
        }
    }

    /// q_d, q̇_d, q̈_d at time t (t < 0 is the start pose at rest).
    pub fn eval(&self, t: f64) -> RefPoint {
        if t <= 0.0 {
            return segment(
                self.omega,
                &self.states[0].0,
                &self.states[0].1,
                &self.targets[0],
                0.0,
            );
        }
        // The last row whose time is ≤ t.
        let i = self.times.partition_point(|&ti| ti <= t) - 1;
        let (q0, v0) = &self.states[i];
        segment(self.omega, q0, v0, &self.targets[i], t - self.times[i])
    }

    /// The row times.
    pub fn times(&self) -> &[f64] {
        &self.times
    }

    /// The row targets.
    pub fn targets(&self) -> &[JointVector] {
        &self.targets
    }
}

/// The exact solution after time s from (q0, v0) towards the constant target r.
fn segment(omega: f64, q0: &JointVector, v0: &JointVector, r: &JointVector, s: f64) -> RefPoint {
    let decay = (-omega * s).exp();
    let mut p = RefPoint::zeros(q0.len());
    for j in 0..q0.len() {
        let x0 = q0[j] - r[j];
        let c = v0[j] + omega * x0;
        p.q[j] = r[j] + (x0 + c * s) * decay;
        p.qd[j] = (v0[j] - omega * c * s) * decay;
        p.qdd[j] = (omega * omega * c * s - omega * c - omega * v0[j]) * decay;
    }
    p
}
