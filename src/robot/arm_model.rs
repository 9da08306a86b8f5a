//! [`Arm`]: the arm a run uses, either the built-in DH table (the PUMA 560,
//! with its own fixed-size kernels, unchanged) or a [`KinematicChain`]
//! (from a URDF). Everything above `robot/` holds an `Arm`, never a
//! `SerialArm` or a chain directly, so an arm is a value chosen at run time.
//!
//! Two views of the same kernels, both for any n: slices (`*_into`) for the
//! batch tools, and [`JointVector`]s (`rne`, `inertia`, …) for the
//! controller and the plant, which pass joint vectors by value.

use std::sync::Arc;

use nalgebra::{Matrix3, Matrix4, Vector3, Vector6};

use super::arm::{add_point_mass, SerialArm};
use super::chain::KinematicChain;
use super::dynamics::{DynamicsOptions, Friction};
use super::joint_vector::{JointMatrix, JointVector};

/// The arm: the built-in DH table or a chain from a URDF.
// The DH table stays inline: the built-in arm's kernels run without a
// pointer chase, and an `Arm` is cloned only when a run is set up.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug, PartialEq)]
pub enum Arm {
    /// A six-joint standard-DH table (the built-in PUMA 560).
    Dh(SerialArm),
    /// A chain of 1 to [`super::MAX_JOINTS`] joints, shared (it is not `Copy`).
    Chain(Arc<KinematicChain>),
}

impl Arm {
    /// The built-in PUMA 560.
    pub fn puma560() -> Arm {
        Arm::Dh(SerialArm::puma560())
    }

    /// Number of joints n.
    pub fn dof(&self) -> usize {
        match self {
            Arm::Dh(arm) => arm.links.len(),
            Arm::Chain(c) => c.dof(),
        }
    }

    /// Short name: `puma560`, or the URDF's robot name.
    pub fn name(&self) -> &str {
        match self {
            Arm::Dh(_) => "puma560",
            Arm::Chain(c) => &c.name,
        }
    }

    /// Position limits `[lower, upper]` of joint j.
    pub fn limit(&self, j: usize) -> [f64; 2] {
        match self {
            Arm::Dh(arm) => arm.links[j].qlim,
            Arm::Chain(c) => c.joints[j].limits,
        }
    }

    /// Effort limit of joint j (infinite when the model has none: the DH
    /// table carries no torque limits, the configuration does).
    pub fn effort(&self, j: usize) -> f64 {
        match self {
            Arm::Dh(_) => f64::INFINITY,
            Arm::Chain(c) => c.joints[j].effort,
        }
    }

    /// Velocity limit of joint j (infinite when unknown).
    pub fn velocity_limit(&self, j: usize) -> f64 {
        match self {
            Arm::Dh(_) => f64::INFINITY,
            Arm::Chain(c) => c.joints[j].velocity,
        }
    }

    /// Joint-side Coulomb levels `(Tc⁺, Tc⁻)` of joint j (Tc⁻ ≤ 0).
    pub fn joint_coulomb(&self, j: usize) -> (f64, f64) {
        match self {
            Arm::Dh(arm) => arm.links[j].joint_coulomb(),
            Arm::Chain(c) => (c.joints[j].coulomb_pos, c.joints[j].coulomb_neg),
        }
    }

    /// Joint-side viscous coefficient of joint j.
    pub fn joint_viscous(&self, j: usize) -> f64 {
        match self {
            Arm::Dh(arm) => arm.links[j].joint_viscous(),
            Arm::Chain(c) => c.joints[j].viscous,
        }
    }

    /// The arm as a chain: itself for a URDF arm, the DH table converted
    /// (same kinematics and dynamics to rounding) for the built-in one. For
    /// the tools that draw or walk any arm the same way.
    pub fn to_chain(&self) -> KinematicChain {
        match self {
            Arm::Dh(arm) => KinematicChain::from_serial_arm(arm, "puma560"),
            Arm::Chain(c) => (**c).clone(),
        }
    }

    /// The chain, when the arm is one.
    pub fn chain(&self) -> Option<&KinematicChain> {
        match self {
            Arm::Dh(_) => None,
            Arm::Chain(c) => Some(c),
        }
    }

    // ---- any n: slices --------------------------------------------------

    /// Inverse dynamics into `tau` (length n).
    pub fn rne_into(
        &self,
        q: &[f64],
        qd: &[f64],
        qdd: &[f64],
        opts: &DynamicsOptions,
        tau: &mut [f64],
    ) {
        match self {
            Arm::Dh(arm) => {
                let t = arm.rne(&v6(q), &v6(qd), &v6(qdd), opts);
                tau.copy_from_slice(t.as_slice());
            }
            Arm::Chain(c) => c.rne_into(q, qd, qdd, opts, tau),
        }
    }

    /// M(q) into `m` (n², row-major).
    pub fn inertia_into(&self, q: &[f64], armature: bool, m: &mut [f64]) {
        match self {
            Arm::Dh(arm) => {
                let mm = arm.inertia(&v6(q), armature);
                for (k, v) in m.iter_mut().enumerate() {
                    *v = mm[(k / 6, k % 6)];
                }
            }
            Arm::Chain(c) => c.inertia_into(q, armature, m),
        }
    }

    /// g(q) into `g`.
    pub fn gravity_into(&self, q: &[f64], g: &mut [f64]) {
        match self {
            Arm::Dh(arm) => g.copy_from_slice(arm.gravity_load(&v6(q)).as_slice()),
            Arm::Chain(c) => c.gravity_into(q, g),
        }
    }

    /// Forward dynamics into `qdd`.
    pub fn forward_dynamics_into(
        &self,
        q: &[f64],
        qd: &[f64],
        tau: &[f64],
        opts: &DynamicsOptions,
        qdd: &mut [f64],
    ) {
        match self {
            Arm::Dh(arm) => {
                let a = arm.forward_dynamics(&v6(q), &v6(qd), &v6(tau), opts);
                qdd.copy_from_slice(a.as_slice());
            }
            Arm::Chain(c) => c.forward_dynamics_into(q, qd, tau, opts, qdd),
        }
    }

    /// Tip pose at q (homogeneous 4×4).
    pub fn fkine_slice(&self, q: &[f64]) -> Matrix4<f64> {
        match self {
            Arm::Dh(arm) => arm.fkine(&v6(q)),
            Arm::Chain(c) => c.fkine(q),
        }
    }

    // ---- any n: joint vectors -------------------------------------------
    // The controller and the plant work on `JointVector`s; the built-in
    // arm's DH kernels take `Vector6`, so its branch copies in and out
    // (twelve loads and stores, against a kernel of several hundred flops).

    /// Inverse dynamics.
    pub fn rne(
        &self,
        q: &JointVector,
        qd: &JointVector,
        qdd: &JointVector,
        opts: &DynamicsOptions,
    ) -> JointVector {
        match self {
            Arm::Dh(arm) => arm
                .rne(&q.to_vector6(), &qd.to_vector6(), &qdd.to_vector6(), opts)
                .into(),
            Arm::Chain(c) => {
                let mut t = JointVector::zeros(q.len());
                c.rne_into(q, qd, qdd, opts, &mut t);
                t
            }
        }
    }

    /// M(q).
    pub fn inertia(&self, q: &JointVector, armature: bool) -> JointMatrix {
        match self {
            Arm::Dh(arm) => arm.inertia(&q.to_vector6(), armature).into(),
            Arm::Chain(c) => {
                let mut m = JointMatrix::zeros(q.len());
                c.inertia_into(q, armature, m.as_mut_slice());
                m
            }
        }
    }

    /// g(q).
    pub fn gravity_load(&self, q: &JointVector) -> JointVector {
        match self {
            Arm::Dh(arm) => arm.gravity_load(&q.to_vector6()).into(),
            Arm::Chain(c) => {
                let mut g = JointVector::zeros(q.len());
                c.gravity_into(q, &mut g);
                g
            }
        }
    }

    /// N(q, q̇).
    pub fn nonlinear_torque(
        &self,
        q: &JointVector,
        qd: &JointVector,
        opts: &DynamicsOptions,
    ) -> JointVector {
        match self {
            Arm::Dh(arm) => arm
                .nonlinear_torque(&q.to_vector6(), &qd.to_vector6(), opts)
                .into(),
            Arm::Chain(c) => {
                let mut n = JointVector::zeros(q.len());
                c.nonlinear_into(q, qd, opts, &mut n);
                n
            }
        }
    }

    /// M(q) and N(q, q̇) together.
    pub fn inertia_and_nonlinear(
        &self,
        q: &JointVector,
        qd: &JointVector,
        opts: &DynamicsOptions,
    ) -> (JointMatrix, JointVector) {
        match self {
            Arm::Dh(arm) => {
                let (m, n) = arm.inertia_and_nonlinear(&q.to_vector6(), &qd.to_vector6(), opts);
                (m.into(), n.into())
            }
            Arm::Chain(c) => {
                let mut m = JointMatrix::zeros(q.len());
                let mut n = JointVector::zeros(q.len());
                c.inertia_and_nonlinear_into(q, qd, opts, m.as_mut_slice(), &mut n);
                (m, n)
            }
        }
    }

    /// Forward dynamics.
    pub fn forward_dynamics(
        &self,
        q: &JointVector,
        qd: &JointVector,
        tau: &JointVector,
        opts: &DynamicsOptions,
    ) -> JointVector {
        match self {
            Arm::Dh(arm) => arm
                .forward_dynamics(&q.to_vector6(), &qd.to_vector6(), &tau.to_vector6(), opts)
                .into(),
            Arm::Chain(c) => {
                let mut a = JointVector::zeros(q.len());
                c.forward_dynamics_into(q, qd, tau, opts, &mut a);
                a
            }
        }
    }

    /// Joint-side friction torque of the chosen terms.
    pub fn friction_torque(&self, qd: &JointVector, friction: Friction) -> JointVector {
        match self {
            Arm::Dh(arm) => arm.friction_torque(&qd.to_vector6(), friction).into(),
            Arm::Chain(c) => {
                let mut t = JointVector::zeros(qd.len());
                c.add_friction(qd, friction, &mut t);
                t
            }
        }
    }

    /// Tip pose.
    pub fn fkine(&self, q: &[f64]) -> Matrix4<f64> {
        self.fkine_slice(q)
    }

    /// Position limits as `(lower, upper)` vectors.
    pub fn joint_limits(&self) -> (JointVector, JointVector) {
        let n = self.dof();
        (
            JointVector::from_fn(n, |j| self.limit(j)[0]),
            JointVector::from_fn(n, |j| self.limit(j)[1]),
        )
    }

    /// Joint-side armature per joint.
    pub fn armature(&self) -> JointVector {
        match self {
            Arm::Dh(arm) => arm.armature().into(),
            Arm::Chain(c) => JointVector::from_fn(c.dof(), |j| c.joints[j].armature),
        }
    }

    // ---- variants ---------------------------------------------------------

    /// The same arm carrying a point mass at `offset` in the tip frame,
    /// merged into the last body.
    pub fn with_payload(&self, mass_kg: f64, offset: Vector3<f64>) -> Arm {
        match self {
            Arm::Dh(arm) => Arm::Dh(arm.with_payload(mass_kg, offset)),
            Arm::Chain(c) => {
                if mass_kg == 0.0 {
                    return self.clone();
                }
                let mut chain = (**c).clone();
                let tool_rot: Matrix3<f64> = chain.tool.fixed_view::<3, 3>(0, 0).into();
                let tool_pos: Vector3<f64> = chain.tool.fixed_view::<3, 1>(0, 3).into();
                let at = tool_pos + tool_rot * offset;
                let last = chain.joints.last_mut().expect("a chain has a joint");
                let total = last.mass + mass_kg;
                if total <= 0.0 || !total.is_finite() {
                    return self.clone();
                }
                (last.mass, last.com, last.inertia) =
                    add_point_mass(last.mass, last.com, last.inertia, mass_kg, at);
                Arm::Chain(Arc::new(chain))
            }
        }
    }

    /// Every body's mass and inertia multiplied by `factor`.
    pub fn with_scaled_inertia(&self, factor: f64) -> Arm {
        match self {
            Arm::Dh(arm) => Arm::Dh(arm.with_scaled_inertia(factor)),
            Arm::Chain(c) => {
                if factor == 1.0 {
                    return self.clone();
                }
                let mut chain = (**c).clone();
                for j in &mut chain.joints {
                    j.mass *= factor;
                    j.inertia *= factor;
                }
                Arm::Chain(Arc::new(chain))
            }
        }
    }

    /// Coulomb levels scaled by `coulomb[j]`, viscous by `viscous[j]`.
    /// Missing factors (past the slices' ends) are 1.
    pub fn with_scaled_friction(&self, coulomb: &[f64], viscous: &[f64]) -> Arm {
        let factor = |s: &[f64], j: usize| s.get(j).copied().unwrap_or(1.0);
        match self {
            Arm::Dh(arm) => Arm::Dh(arm.with_scaled_friction(
                std::array::from_fn(|j| factor(coulomb, j)),
                std::array::from_fn(|j| factor(viscous, j)),
            )),
            Arm::Chain(c) => {
                if coulomb.iter().chain(viscous).all(|&f| f == 1.0) {
                    return self.clone();
                }
                let mut chain = (**c).clone();
                for (j, joint) in chain.joints.iter_mut().enumerate() {
                    let (fc, fv) = (factor(coulomb, j), factor(viscous, j));
                    joint.coulomb_pos *= fc;
                    joint.coulomb_neg *= fc;
                    joint.viscous *= fv;
                }
                Arm::Chain(Arc::new(chain))
            }
        }
    }
}

impl From<SerialArm> for Arm {
    fn from(arm: SerialArm) -> Arm {
        Arm::Dh(arm)
    }
}

impl From<KinematicChain> for Arm {
    fn from(chain: KinematicChain) -> Arm {
        Arm::Chain(Arc::new(chain))
    }
}

fn v6(s: &[f64]) -> Vector6<f64> {
    assert_eq!(
        s.len(),
        6,
        "a six-joint arm takes six values, got {}",
        s.len()
    );
    Vector6::from_column_slice(s)
}
