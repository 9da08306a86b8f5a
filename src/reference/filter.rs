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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::JointVector;

    fn v(x: f64) -> JointVector {
        JointVector::repeat(6, x)
    }

    #[test]
    fn satisfies_the_filter_ode_and_is_continuous_at_the_steps() {
        let tau = 0.2;
        let omega = 1.0 / tau;
        let f = SetpointFilter::new(
            vec![0.0, 1.0, 1.3, 4.0],
            vec![
                v(0.0),
                v(0.5),
                JointVector::from([-0.3, 0.2, 0.1, 0.0, 1.0, -1.0]),
                v(0.1),
            ],
            tau,
        );
        // The ODE q̈ = ω²(r − q) − 2ωq̇ holds exactly (up to rounding) inside
        // each segment.
        for &(t, r) in &[(0.5, 0.0), (1.2, 0.5), (3.0, f64::NAN), (5.0, 0.1)] {
            let p = f.eval(t);
            let target = if r.is_nan() { f.targets()[2] } else { v(r) };
            for j in 0..6 {
                let rhs = omega * omega * (target[j] - p.q[j]) - 2.0 * omega * p.qd[j];
                assert!((p.qdd[j] - rhs).abs() < 1e-12, "t={t} j={j}");
            }
        }
        // q_d and q̇_d are continuous across a row time; q̈_d jumps by ω²Δr.
        for &ts in &[1.0, 1.3, 4.0] {
            let a = f.eval(ts - 1e-9);
            let b = f.eval(ts);
            assert!((a.q - b.q).amax() < 1e-8);
            assert!((a.qd - b.qd).amax() < 1e-7);
        }
    }

    #[test]
    fn derivatives_agree_with_finite_differences() {
        let f = SetpointFilter::new(vec![0.0, 0.5], vec![v(0.0), v(1.0)], 0.15);
        let dt = 1e-6;
        for &t in &[0.6, 0.8, 1.5] {
            let a = f.eval(t - dt);
            let b = f.eval(t + dt);
            let p = f.eval(t);
            // Central differences: error O(dt²·q'''), far below 1e-6.
            assert!(((b.q - a.q) / (2.0 * dt) - p.qd).amax() < 1e-6);
            assert!(((b.qd - a.qd) / (2.0 * dt) - p.qdd).amax() < 1e-5);
        }
    }

    #[test]
    fn a_step_from_rest_has_the_closed_form_peaks_and_no_overshoot() {
        let tau = 0.2;
        let delta = 0.6;
        let f = SetpointFilter::new(vec![0.0, 1.0], vec![v(0.0), v(delta)], tau);
        // Peak acceleration Δ/τ² right after the step.
        let p = f.eval(1.0);
        assert!((p.qdd[0] - delta / (tau * tau)).abs() < 1e-12);
        // Peak velocity Δ/(eτ) at s = τ.
        let p = f.eval(1.0 + tau);
        assert!((p.qd[0] - delta / (std::f64::consts::E * tau)).abs() < 1e-12);
        let mut last = 0.0;
        for i in 0..1000 {
            let q = f.eval(1.0 + i as f64 * 0.005).q[0];
            assert!(q >= last - 1e-15 && q <= delta);
            last = q;
        }
        // Settled after ten time constants: (1 + 10) e^-10 of the step.
        assert!(
            (f.eval(1.0 + 10.0 * tau).q[0] - delta).abs() < 11.0 * (-10.0f64).exp() * delta + 1e-15
        );
    }

    #[test]
    fn the_first_row_is_the_start_pose_at_rest() {
        let q0 = JointVector::from([0.1, 0.2, 0.3, 0.4, 0.5, 0.6]);
        let f = SetpointFilter::new(vec![0.0, 2.0], vec![q0, v(0.0)], 0.2);
        for t in [-1.0, 0.0, 1.0, 1.999] {
            let p = f.eval(t);
            assert_eq!(p.q, q0);
            assert_eq!(p.qd, JointVector::zeros(6));
            assert_eq!(p.qdd, JointVector::zeros(6));
        }
    }
}
