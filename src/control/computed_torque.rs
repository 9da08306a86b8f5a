//! The computed-torque inner loop (7): τ = M(q)(q̈_d − u) + N(q, q̇), with
//! the controller's model of the arm.
//!
//! The outer loop's u is an acceleration *correction that is subtracted*
//! from the required acceleration (the paper, Section 3.3), so with a perfect
//! model the tracking error obeys ë = u (NOTES.md, "Signs").
//!
//! Coulomb friction in N is taken with a continuous ramp through q̇ = 0
//! ([`CoulombModel`]) rather than the sign function: with an estimated
//! velocity that hovers around zero, a sign function would make the
//! commanded torque chatter by the full breakaway torque.
//!
//! # Friction compensation ([`FrictionCompensation`])
//! The law as written evaluates the friction at the estimated rate
//! q̇ = q̇_d − ė̂. Near rest that is positive feedback: the compensation
//! pushes the arm the way the estimate says it moves, and a plant whose
//! friction curve differs from the model's inside the ramp (tanh, stiction,
//! LuGre) limit-cycles. [`FrictionVelocity::Desired`] evaluates viscous and
//! Coulomb friction at q̇_d instead (feed-forward only: the outer loop alone
//! corrects the rest), and `coulomb_gain` < 1 compensates only part of the
//! Coulomb level. Coriolis and centripetal terms always use the estimate.

use serde::{Deserialize, Serialize};

use crate::robot::{Arm, CoulombModel, DynamicsOptions, Friction, JointMatrix, JointVector};

/// Which velocity the friction compensation is evaluated at.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FrictionVelocity {
    /// The estimated velocity q̇_d − ė̂ (the computed-torque law as written).
    #[default]
    Estimated,
    /// The desired velocity q̇_d: friction as feed-forward only, with no
    /// feedback through the velocity estimate.
    Desired,
}

/// How the inner loop compensates the model's friction.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrictionCompensation {
    /// The velocity viscous and Coulomb friction are evaluated at.
    pub velocity: FrictionVelocity,
    /// Fraction of the Coulomb level compensated, in [0, 1].
    pub coulomb_gain: f64,
}

impl Default for FrictionCompensation {
    /// The law as written: estimated velocity, the whole Coulomb level.
    fn default() -> Self {
        FrictionCompensation {
            velocity: FrictionVelocity::Estimated,
            coulomb_gain: 1.0,
        }
    }
}

/// The inner loop: the controller's arm model and which of its terms it
/// compensates.
#[derive(Clone, Debug)]
pub struct ComputedTorque {
    arm: Arm,
    /// Options for M and the rigid-body part of N (friction apart).
    options: DynamicsOptions,
    /// Viscous friction, if the model has it.
    viscous: bool,
    /// Coulomb compensation, if the model has it.
    coulomb: Option<CoulombModel>,
    compensation: FrictionCompensation,
}

impl ComputedTorque {
    /// The law for the model `arm` compensating `friction` (Coulomb by
    /// `coulomb` when `friction` is `Full`) as `compensation` says, with
    /// armature and gravity.
    pub fn new(
        arm: Arm,
        friction: Friction,
        coulomb: CoulombModel,
        compensation: FrictionCompensation,
    ) -> Self {
        ComputedTorque {
            arm,
            options: DynamicsOptions {
                friction: Friction::None,
                armature: true,
                gravity: true,
            },
            viscous: friction != Friction::None,
            coulomb: (friction == Friction::Full).then_some(coulomb),
            compensation,
        }
    }

    /// The controller's model.
    pub fn arm(&self) -> &Arm {
        &self.arm
    }

    /// How it compensates friction.
    pub fn compensation(&self) -> &FrictionCompensation {
        &self.compensation
    }

    /// N(q, q̇) of the model: Coriolis/centripetal and gravity at q̇, and the
    /// compensated friction at q̇ or at `qd_desired` (per the compensation).
    pub fn nonlinear(
        &self,
        q: &JointVector,
        qd: &JointVector,
        qd_desired: &JointVector,
    ) -> JointVector {
        let mut n = self.arm.nonlinear_torque(q, qd, &self.options);
        self.add_friction(qd, qd_desired, &mut n);
        n
    }

    fn add_friction(&self, qd: &JointVector, qd_desired: &JointVector, n: &mut JointVector) {
        let v = match self.compensation.velocity {
            FrictionVelocity::Estimated => qd,
            FrictionVelocity::Desired => qd_desired,
        };
        if self.viscous {
            *n += self.arm.friction_torque(v, Friction::Viscous);
        }
        if let Some(c) = &self.coulomb {
            let gain = self.compensation.coulomb_gain;
            for j in 0..n.len() {
                n[j] += gain * c.torque(self.arm.joint_coulomb(j), v[j]);
            }
        }
    }

    /// M(q) and N(q, q̇) of the model, exactly as [`Self::torque`] uses them
    /// (for the MPC's torque limits, which must bound this law's torque).
    pub fn inertia_and_nonlinear(
        &self,
        q: &JointVector,
        qd: &JointVector,
        qd_desired: &JointVector,
    ) -> (JointMatrix, JointVector) {
        let (m, mut n) = self.arm.inertia_and_nonlinear(q, qd, &self.options);
        self.add_friction(qd, qd_desired, &mut n);
        (m, n)
    }

    /// M(q) of the model, as [`Self::torque`] uses it (with armature).
    pub fn inertia(&self, q: &JointVector) -> JointMatrix {
        self.arm.inertia(q, self.options.armature)
    }

    /// τ = M(q)(q̈_d − u) + N(q, q̇), friction per the compensation.
    /// Allocation-free.
    pub fn torque(
        &self,
        q: &JointVector,
        qd: &JointVector,
        qd_desired: &JointVector,
        qdd_desired: &JointVector,
        u: &JointVector,
    ) -> JointVector {
        let (m, n) = self.inertia_and_nonlinear(q, qd, qd_desired);
        m.mul_vec(&(qdd_desired - u)) + n
    }
}
