//! What the virtual robot (`serve-sim`, the in-process `SimRobot`) needs of a
//! plant: its state, one zero-order-hold period of integration, the robot's
//! own holding law, and a way to halt it. The PUMA 560 plant of `simulate`
//! is one implementation; a unit double integrator is another, small enough
//! that the session logic can be tested against closed forms.

use crate::robot::JointVector;

/// A plant of n joints the virtual robot drives.
pub trait VirtualPlant {
    /// Joint angles, rad.
    fn q(&self) -> JointVector;
    /// Joint velocities, rad/s.
    fn qd(&self) -> JointVector;
    /// Integrates one period of `h` seconds with `tau` (joint side, N·m) held.
    fn step(&mut self, tau: &JointVector, h: f64);
    /// The robot's own torque for holding still at `q_hold` while the
    /// controller's torques are not applied. At rest at `q_hold` this must be
    /// exactly the gravity compensation, so a resting arm stays at rest.
    fn hold_torque(&self, q_hold: &JointVector) -> JointVector;
    /// Stops the plant dead at `q` (velocity zero), as the limit trip's brake.
    fn halt_at(&mut self, q: &JointVector);
    /// Joint limits `(min, max)`, rad.
    fn joint_limits(&self) -> &[(f64, f64)];
}

/// q̈ = τ per joint (unit inertia, no gravity, no friction), integrated
/// exactly over a period. Holds still with a critically damped PD law.
#[derive(Clone, Debug)]
pub struct DoubleIntegratorPlant {
    q: JointVector,
    qd: JointVector,
    limits: Vec<(f64, f64)>,
    hold_omega: f64,
}

impl DoubleIntegratorPlant {
    /// At rest at `q0`, with the given joint limits. The holding law has a
    /// natural frequency of 10 rad/s (critically damped).
    pub fn new(q0: JointVector, limits: &[(f64, f64)]) -> Self {
        DoubleIntegratorPlant {
            q: q0,
            qd: JointVector::zeros(q0.len()),
            limits: limits.to_vec(),
            hold_omega: 10.0,
        }
    }
}

impl VirtualPlant for DoubleIntegratorPlant {
    fn q(&self) -> JointVector {
        self.q
    }
    fn qd(&self) -> JointVector {
        self.qd
    }
    fn step(&mut self, tau: &JointVector, h: f64) {
        self.q += self.qd * h + tau * (0.5 * h * h);
        self.qd += tau * h;
    }
    fn hold_torque(&self, q_hold: &JointVector) -> JointVector {
        let w = self.hold_omega;
        (q_hold - self.q) * (w * w) - self.qd * (2.0 * w)
    }
    fn halt_at(&mut self, q: &JointVector) {
        self.q = *q;
        self.qd = JointVector::zeros(q.len());
    }
    fn joint_limits(&self) -> &[(f64, f64)] {
        &self.limits
    }
}
