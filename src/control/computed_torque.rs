//! The computed-torque inner loop (7): τ = M(q)(q̈_d − u) + N(q, q̇), with
//! the controller's model of the arm.
//!
//! The outer loop's u is an acceleration *correction that is subtracted*
//! from the required acceleration (the paper, Section 3.3), so with a perfect
//! model the tracking error obeys ë = u (NOTES.md, "Signs").
//!
//! Coulomb friction in N is taken with the same continuous ramp through
//! q̇ = 0 as the plant ([`CoulombModel`]) rather than the sign function: with
//! an estimated velocity that hovers around zero, a sign function would make
//! the commanded torque chatter by the full breakaway torque.

use nalgebra::Vector6;

use crate::robot::{CoulombModel, DynamicsOptions, Friction, SerialArm};

/// The inner loop: the controller's arm model and which of its terms it
/// compensates.
#[derive(Clone, Debug)]
pub struct ComputedTorque {
    arm: SerialArm,
    /// Options for M and the smooth part of N (Coulomb handled apart).
    options: DynamicsOptions,
    /// Coulomb compensation, if the model has it.
    coulomb: Option<CoulombModel>,
}

impl ComputedTorque {
    /// The law for the model `arm` compensating `friction` (Coulomb by
    /// `coulomb` when `friction` is `Full`), with armature and gravity.
    pub fn new(arm: SerialArm, friction: Friction, coulomb: CoulombModel) -> Self {
        let (smooth, coulomb) = match friction {
            Friction::Full => (Friction::Viscous, Some(coulomb)),
            other => (other, None),
        };
        ComputedTorque {
            arm,
            options: DynamicsOptions {
                friction: smooth,
                armature: true,
                gravity: true,
            },
            coulomb,
        }
    }

    /// The controller's model.
    pub fn arm(&self) -> &SerialArm {
        &self.arm
    }

    /// N(q, q̇) of the model: Coriolis/centripetal, gravity and the
    /// compensated friction.
    pub fn nonlinear(&self, q: &Vector6<f64>, qd: &Vector6<f64>) -> Vector6<f64> {
        let mut n = self.arm.nonlinear_torque(q, qd, &self.options);
        self.add_coulomb(qd, &mut n);
        n
    }

    fn add_coulomb(&self, qd: &Vector6<f64>, n: &mut Vector6<f64>) {
        if let Some(c) = &self.coulomb {
            for j in 0..6 {
                n[j] += c.torque(self.arm.links[j].joint_coulomb(), qd[j]);
            }
        }
    }

    /// M(q) and N(q, q̇) of the model, exactly as [`Self::torque`] uses them
    /// (for the MPC's torque limits, which must bound this law's torque).
    pub fn inertia_and_nonlinear(
        &self,
        q: &Vector6<f64>,
        qd: &Vector6<f64>,
    ) -> (nalgebra::Matrix6<f64>, Vector6<f64>) {
        let (m, mut n) = self.arm.inertia_and_nonlinear(q, qd, &self.options);
        self.add_coulomb(qd, &mut n);
        (m, n)
    }

    /// τ = M(q)(q̈_d − u) + N(q, q̇). Allocation-free.
    pub fn torque(
        &self,
        q: &Vector6<f64>,
        qd: &Vector6<f64>,
        qdd_desired: &Vector6<f64>,
        u: &Vector6<f64>,
    ) -> Vector6<f64> {
        let (m, n) = self.inertia_and_nonlinear(q, qd);
        m * (qdd_desired - u) + n
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::{puma560, Rk4Integrator, QN};

    fn state(seed: u64) -> (Vector6<f64>, Vector6<f64>, Vector6<f64>, Vector6<f64>) {
        // A small deterministic generator (splitmix64) for test states.
        let mut s = seed;
        let mut next = || {
            s = s.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = s;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            ((z ^ (z >> 31)) as f64 / u64::MAX as f64) * 2.0 - 1.0
        };
        let q = Vector6::from_fn(|_, _| next());
        let qd = Vector6::from_fn(|_, _| next());
        let qdd = Vector6::from_fn(|_, _| 3.0 * next());
        let u = Vector6::from_fn(|_, _| next());
        (q, qd, qdd, u)
    }

    #[test]
    fn with_a_matched_model_the_arm_accelerates_at_qdd_d_minus_u() {
        // The plant's own acceleration under τ is M⁻¹(τ − N) with the same
        // Coulomb ramp; it must equal q̈_d − u (relative rounding 1e-9).
        let arm = puma560();
        let ctc = ComputedTorque::new(arm, Friction::Full, CoulombModel::DEFAULT);
        let rk4 = Rk4Integrator::new(1e-3);
        for seed in 0..50 {
            let (q, qd, qdd_d, u) = state(seed);
            let tau = ctc.torque(&q, &qd, &qdd_d, &u);
            let qdd = rk4.acceleration(&arm, &DynamicsOptions::full(), &q, &qd, &tau);
            let want = qdd_d - u;
            assert!(
                (qdd - want).amax() < 1e-9 * (1.0 + want.amax()),
                "seed {seed}"
            );
        }
    }

    #[test]
    fn at_rest_with_no_demand_it_holds_gravity() {
        let arm = puma560();
        let ctc = ComputedTorque::new(arm, Friction::Full, CoulombModel::DEFAULT);
        let q = Vector6::from(QN);
        let z = Vector6::zeros();
        let tau = ctc.torque(&q, &z, &z, &z);
        assert!((tau - arm.gravity_load(&q)).amax() < 1e-12);
    }

    #[test]
    fn the_correction_is_subtracted_through_the_inertia() {
        // τ(u) − τ(0) = −M(q) u exactly (the law is affine in u).
        let arm = puma560();
        let ctc = ComputedTorque::new(arm, Friction::Viscous, CoulombModel::DEFAULT);
        let (q, qd, qdd_d, u) = state(7);
        let d = ctc.torque(&q, &qd, &qdd_d, &u) - ctc.torque(&q, &qd, &qdd_d, &Vector6::zeros());
        let want = -(arm.inertia(&q, true) * u);
        assert!((d - want).amax() < 1e-12);
    }

    #[test]
    fn friction_settings_change_only_the_friction_term() {
        let arm = puma560();
        let (q, qd, _, _) = state(3);
        let none =
            ComputedTorque::new(arm, Friction::None, CoulombModel::DEFAULT).nonlinear(&q, &qd);
        let visc =
            ComputedTorque::new(arm, Friction::Viscous, CoulombModel::DEFAULT).nonlinear(&q, &qd);
        let expected = Vector6::from_fn(|j, _| arm.links[j].joint_viscous() * qd[j]);
        assert!((visc - none - expected).amax() < 1e-12);
    }
}
