//! The PUMA 560 (or any [`Arm`]) as the virtual robot's plant: the
//! plant of `simulate` ([`crate::sim::plant::Plant`]) — RK4 sub-steps inside
//! each period with the torque held, viscous friction and the plant's
//! Coulomb law (the ramp by default, or any `[plant] coulomb`), armature,
//! gravity, an optional payload at the flange, delay and torque noise.
//!
//! The robot's own holding law (ENABLE clear, or after a trip) is a
//! computed-torque PD about the hold pose with the plant's own model,
//! `τ = M(q)(ωₙ²(q_hold − q) − 2ωₙ q̇) + N(q, q̇)`: at rest at `q_hold` it is
//! exactly the gravity compensation, and from motion it brings the arm to
//! rest critically damped (ωₙ = 20 rad/s, fast against the joints' motion
//! yet well inside RK4's and the period's stability at h ≤ 10 ms).

use super::plant::VirtualPlant;
use crate::robot::{Arm, CoulombModel, DynamicsOptions, Friction, JointVector};
use crate::sim::plant::Plant;

/// Natural frequency of the holding law, rad/s.
const HOLD_OMEGA: f64 = 20.0;

/// A serial arm integrated as `simulate`'s plant.
#[derive(Clone, Debug)]
pub struct ArmPlant {
    plant: Plant,
    limits: Vec<(f64, f64)>,
}

impl ArmPlant {
    /// `arm` at rest at `q0` with the full friction model and the default
    /// Coulomb ramp, integrated with sub-steps of at most `substep` s.
    pub fn new(arm: Arm, q0: JointVector, substep: f64) -> Self {
        Self::from_plant(Plant::new(
            arm,
            Friction::Full,
            CoulombModel::DEFAULT,
            substep,
            q0,
        ))
    }

    /// Any plant of `simulate` (its friction law, delay and noise included;
    /// see `assembly::Assembly::plant`).
    pub fn from_plant(plant: Plant) -> Self {
        let (lo, hi) = plant.arm().joint_limits();
        ArmPlant {
            plant,
            limits: lo.iter().zip(hi.iter()).map(|(&l, &h)| (l, h)).collect(),
        }
    }

    /// The arm.
    pub fn arm(&self) -> &Arm {
        self.plant.arm()
    }
}

impl VirtualPlant for ArmPlant {
    fn q(&self) -> JointVector {
        self.plant.state().q
    }

    fn qd(&self) -> JointVector {
        self.plant.state().qd
    }

    fn step(&mut self, tau: &JointVector, h: f64) {
        self.plant.advance(tau, &JointVector::zeros(tau.len()), h);
    }

    fn hold_torque(&self, q_hold: &JointVector) -> JointVector {
        let state = self.plant.state();
        let (q, qd) = (state.q, state.qd);
        // The plant's own model, with its own static Coulomb law, so that
        // the compensation is exact (stick-slip and LuGre hold the arm at
        // rest by themselves).
        let viscous = DynamicsOptions {
            friction: Friction::Viscous,
            ..DynamicsOptions::full()
        };
        let (m, n) = self.arm().inertia_and_nonlinear(&q, &qd, &viscous);
        let n = n + self.plant.static_coulomb(&qd);
        let w = HOLD_OMEGA;
        m.mul_vec(&((q_hold - q) * (w * w) - qd * (2.0 * w))) + n
    }

    fn halt_at(&mut self, q: &JointVector) {
        self.plant.halt_at(q);
    }

    fn joint_limits(&self) -> &[(f64, f64)] {
        &self.limits
    }
}
