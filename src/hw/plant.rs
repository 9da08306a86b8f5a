//! What the virtual robot (`serve-sim`, the in-process `SimRobot`) needs of a
//! plant: its state, one zero-order-hold period of integration, the robot's
//! own holding law, and a way to halt it. The PUMA 560 plant of `simulate`
//! is one implementation; a unit double integrator is another, small enough
//! that the session logic can be tested against closed forms.

use nalgebra::Vector6;

/// A six-joint plant the virtual robot drives.
pub trait VirtualPlant {
    /// Joint angles, rad.
    fn q(&self) -> Vector6<f64>;
    /// Joint velocities, rad/s.
    fn qd(&self) -> Vector6<f64>;
    /// Integrates one period of `h` seconds with `tau` (joint side, N·m) held.
    fn step(&mut self, tau: &Vector6<f64>, h: f64);
    /// The robot's own torque for holding still at `q_hold` while the
    /// controller's torques are not applied. At rest at `q_hold` this must be
    /// exactly the gravity compensation, so a resting arm stays at rest.
    fn hold_torque(&self, q_hold: &Vector6<f64>) -> Vector6<f64>;
    /// Stops the plant dead at `q` (velocity zero), as the limit trip's brake.
    fn halt_at(&mut self, q: &Vector6<f64>);
    /// Joint limits `(min, max)`, rad.
    fn joint_limits(&self) -> [(f64, f64); 6];
}

/// q̈ = τ per joint (unit inertia, no gravity, no friction), integrated
/// exactly over a period. Holds still with a critically damped PD law.
#[derive(Clone, Debug)]
pub struct DoubleIntegratorPlant {
    q: Vector6<f64>,
    qd: Vector6<f64>,
    limits: [(f64, f64); 6],
    hold_omega: f64,
}

impl DoubleIntegratorPlant {
    /// At rest at `q0`, with the given joint limits. The holding law has a
    /// natural frequency of 10 rad/s (critically damped).
    pub fn new(q0: Vector6<f64>, limits: [(f64, f64); 6]) -> Self {
        DoubleIntegratorPlant {
            q: q0,
            qd: Vector6::zeros(),
            limits,
            hold_omega: 10.0,
        }
    }
}

impl VirtualPlant for DoubleIntegratorPlant {
    fn q(&self) -> Vector6<f64> {
        self.q
    }
    fn qd(&self) -> Vector6<f64> {
        self.qd
    }
    fn step(&mut self, tau: &Vector6<f64>, h: f64) {
        self.q += self.qd * h + tau * (0.5 * h * h);
        self.qd += tau * h;
    }
    fn hold_torque(&self, q_hold: &Vector6<f64>) -> Vector6<f64> {
        let w = self.hold_omega;
        (q_hold - self.q) * (w * w) - self.qd * (2.0 * w)
    }
    fn halt_at(&mut self, q: &Vector6<f64>) {
        self.q = *q;
        self.qd = Vector6::zeros();
    }
    fn joint_limits(&self) -> [(f64, f64); 6] {
        self.limits
    }
}
