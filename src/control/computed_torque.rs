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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::JointVector;
    use crate::robot::{Rk4Integrator, QN};

    fn state(seed: u64) -> (JointVector, JointVector, JointVector, JointVector) {
        // A small deterministic generator (splitmix64) for test states.
        let mut s = seed;
        let mut next = || {
            s = s.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = s;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            ((z ^ (z >> 31)) as f64 / u64::MAX as f64) * 2.0 - 1.0
        };
        let q = JointVector::from_fn(6, |_| next());
        let qd = JointVector::from_fn(6, |_| next());
        let qdd = JointVector::from_fn(6, |_| 3.0 * next());
        let u = JointVector::from_fn(6, |_| next());
        (q, qd, qdd, u)
    }

    #[test]
    fn with_a_matched_model_the_arm_accelerates_at_qdd_d_minus_u() {
        // The plant's own acceleration under τ is M⁻¹(τ − N) with the same
        // Coulomb ramp; it must equal q̈_d − u (relative rounding 1e-9).
        let arm = crate::robot::Arm::puma560();
        let ctc = ComputedTorque::new(
            arm.clone(),
            Friction::Full,
            CoulombModel::DEFAULT,
            FrictionCompensation::default(),
        );
        let rk4 = Rk4Integrator::new(1e-3);
        for seed in 0..50 {
            let (q, qd, qdd_d, u) = state(seed);
            let tau = ctc.torque(&q, &qd, &qd, &qdd_d, &u);
            let qdd = rk4.acceleration(
                &crate::robot::Arm::puma560(),
                &DynamicsOptions::full(),
                &q,
                &qd,
                &tau,
            );
            let want = qdd_d - u;
            assert!(
                (qdd - want).amax() < 1e-9 * (1.0 + want.amax()),
                "seed {seed}"
            );
        }
    }

    #[test]
    fn at_rest_with_no_demand_it_holds_gravity() {
        let arm = crate::robot::Arm::puma560();
        let ctc = ComputedTorque::new(
            arm.clone(),
            Friction::Full,
            CoulombModel::DEFAULT,
            FrictionCompensation::default(),
        );
        let q = JointVector::from(QN);
        let z = JointVector::zeros(6);
        let tau = ctc.torque(&q, &z, &z, &z, &z);
        assert!((tau - arm.gravity_load(&q)).amax() < 1e-12);
    }

    #[test]
    fn the_correction_is_subtracted_through_the_inertia() {
        // τ(u) − τ(0) = −M(q) u exactly (the law is affine in u).
        let arm = crate::robot::Arm::puma560();
        let ctc = ComputedTorque::new(
            arm.clone(),
            Friction::Viscous,
            CoulombModel::DEFAULT,
            FrictionCompensation::default(),
        );
        let (q, qd, qdd_d, u) = state(7);
        let d = ctc.torque(&q, &qd, &qd, &qdd_d, &u)
            - ctc.torque(&q, &qd, &qd, &qdd_d, &JointVector::zeros(6));
        let want = -(arm.inertia(&q, true) * u);
        assert!((d - want).amax() < 1e-12);
    }

    #[test]
    fn friction_settings_change_only_the_friction_term() {
        let arm = crate::robot::Arm::puma560();
        let (q, qd, _, _) = state(3);
        let none = ComputedTorque::new(
            arm.clone(),
            Friction::None,
            CoulombModel::DEFAULT,
            FrictionCompensation::default(),
        )
        .nonlinear(&q, &qd, &qd);
        let visc = ComputedTorque::new(
            arm.clone(),
            Friction::Viscous,
            CoulombModel::DEFAULT,
            FrictionCompensation::default(),
        )
        .nonlinear(&q, &qd, &qd);
        let expected = JointVector::from_fn(6, |j| arm.joint_viscous(j) * qd[j]);
        assert!((visc - none - expected).amax() < 1e-12);
    }

    #[test]
    fn desired_velocity_compensation_takes_friction_at_qd_desired_only() {
        // Coriolis and gravity at the estimate, viscous and Coulomb at q̇_d:
        // N_desired(q, q̇, q̇_d) = N_none(q, q̇) + B q̇_d + Tc(q̇_d), to
        // rounding (1e-12 relative to the torques, about 1e2 N·m).
        let arm = crate::robot::Arm::puma560();
        let none = ComputedTorque::new(
            arm.clone(),
            Friction::None,
            CoulombModel::DEFAULT,
            FrictionCompensation::default(),
        );
        let desired = ComputedTorque::new(
            arm.clone(),
            Friction::Full,
            CoulombModel::DEFAULT,
            FrictionCompensation {
                velocity: FrictionVelocity::Desired,
                coulomb_gain: 1.0,
            },
        );
        for seed in 0..20 {
            let (q, qd, qd_d, _) = state(seed);
            let qd_d = qd_d * 0.01; // inside and outside the ramp
            let want = none.nonlinear(&q, &qd, &qd_d)
                + arm.friction_torque(&qd_d, Friction::Viscous)
                + JointVector::from_fn(6, |j| {
                    CoulombModel::DEFAULT.torque(arm.joint_coulomb(j), qd_d[j])
                });
            let got = desired.nonlinear(&q, &qd, &qd_d);
            assert!((got - want).amax() < 1e-12 * 1e2, "seed {seed}");
            // and not at the estimate: the two differ where q̇ ≠ q̇_d.
            let at_estimate = desired.nonlinear(&q, &qd, &qd);
            assert!((got - at_estimate).amax() > 1e-3, "seed {seed}");
        }
    }

    #[test]
    fn the_coulomb_gain_scales_only_the_coulomb_part() {
        let arm = crate::robot::Arm::puma560();
        let with_gain = |gain: f64| {
            ComputedTorque::new(
                arm.clone(),
                Friction::Full,
                CoulombModel::DEFAULT,
                FrictionCompensation {
                    velocity: FrictionVelocity::Estimated,
                    coulomb_gain: gain,
                },
            )
        };
        let (q, qd, _, _) = state(3);
        let full = with_gain(1.0).nonlinear(&q, &qd, &qd);
        let half = with_gain(0.5).nonlinear(&q, &qd, &qd);
        let zero = with_gain(0.0).nonlinear(&q, &qd, &qd);
        let coulomb = full - zero;
        assert!(coulomb.amax() > 1.0, "the state has Coulomb friction");
        assert!((half - zero - coulomb * 0.5).amax() < 1e-12 * 1e2);
    }
}
