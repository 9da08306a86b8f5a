//! The PUMA 560 (or any [`SerialArm`]) as the virtual robot's plant: the
//! plant of `simulate` — RK4 sub-steps inside each period with the torque
//! held, the full friction model (viscous plus Coulomb, with the
//! integrator's continuous Coulomb ramp at q̇ = 0), armature, gravity, an
//! optional payload at the flange.
//!
//! The robot's own holding law (ENABLE clear, or after a trip) is a
//! computed-torque PD about the hold pose with the plant's own model,
//! `τ = M(q)(ωₙ²(q_hold − q) − 2ωₙ q̇) + N(q, q̇)`: at rest at `q_hold` it is
//! exactly the gravity compensation, and from motion it brings the arm to
//! rest critically damped (ωₙ = 20 rad/s, fast against the joints' motion
//! yet well inside RK4's and the period's stability at h ≤ 10 ms).

use nalgebra::Vector6;

use super::plant::VirtualPlant;
use crate::robot::{DynamicsOptions, Friction, JointState, Rk4Integrator, SerialArm};

/// Natural frequency of the holding law, rad/s.
const HOLD_OMEGA: f64 = 20.0;

/// A serial arm integrated by RK4.
#[derive(Clone, Debug)]
pub struct ArmPlant {
    arm: SerialArm,
    integrator: Rk4Integrator,
    state: JointState,
    limits: [(f64, f64); 6],
}

impl ArmPlant {
    /// `arm` at rest at `q0`, integrated with sub-steps of at most `substep` s.
    pub fn new(arm: SerialArm, q0: Vector6<f64>, substep: f64) -> Self {
        let (lo, hi) = arm.joint_limits();
        ArmPlant {
            arm,
            integrator: Rk4Integrator::new(substep),
            state: JointState {
                q: q0,
                qd: Vector6::zeros(),
            },
            limits: std::array::from_fn(|j| (lo[j], hi[j])),
        }
    }

    /// The arm.
    pub fn arm(&self) -> &SerialArm {
        &self.arm
    }
}

impl VirtualPlant for ArmPlant {
    fn q(&self) -> Vector6<f64> {
        self.state.q
    }

    fn qd(&self) -> Vector6<f64> {
        self.state.qd
    }

    fn step(&mut self, tau: &Vector6<f64>, h: f64) {
        self.integrator.advance(
            &self.arm,
            &DynamicsOptions::full(),
            &mut self.state,
            tau,
            &Vector6::zeros(),
            h,
        );
    }

    fn hold_torque(&self, q_hold: &Vector6<f64>) -> Vector6<f64> {
        let (q, qd) = (self.state.q, self.state.qd);
        // The plant's own model, with the same Coulomb ramp as its integrator,
        // so that the compensation is exact.
        let viscous = DynamicsOptions {
            friction: Friction::Viscous,
            ..DynamicsOptions::full()
        };
        let (m, mut n) = self.arm.inertia_and_nonlinear(&q, &qd, &viscous);
        for j in 0..6 {
            n[j] += self
                .integrator
                .coulomb
                .torque(self.arm.links[j].joint_coulomb(), qd[j]);
        }
        let w = HOLD_OMEGA;
        m * ((q_hold - q) * (w * w) - qd * (2.0 * w)) + n
    }

    fn halt_at(&mut self, q: &Vector6<f64>) {
        self.state.q = *q;
        self.state.qd = Vector6::zeros();
    }

    fn joint_limits(&self) -> [(f64, f64); 6] {
        self.limits
    }
}
