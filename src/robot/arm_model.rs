//! [`Arm`]: the arm a run uses, a [`KinematicChain`] shared behind an
//! `Arc`: the built-in PUMA 560 (its DH table converted once, see
//! [`Arm::puma560`]) or a chain from a URDF. There is one kernel family, the
//! chain's ([`super::chain::kernels`]); everything above `robot/` holds an
//! `Arm`, never a chain directly, so an arm is a value chosen at run time.
//!
//! Two views of the same kernels, both for any n: slices (`*_into`) for the
//! batch tools, and [`JointVector`]s (`rne`, `inertia`, …) for the
//! controller and the plant, which pass joint vectors by value. The model
//! variants (payload, scaled inertia or friction) a study or a mismatched
//! plant needs are built here, at set-up.

use std::sync::{Arc, OnceLock};

use nalgebra::{Matrix3, Matrix4, Vector3};

use super::arm::SerialArm;
use super::chain::KinematicChain;
use super::dynamics::{parallel_axis, DynamicsOptions, Friction};
use super::joint_vector::{JointMatrix, JointVector};

/// The arm: a chain of 1 to [`super::MAX_JOINTS`] joints, shared (cloning an
/// `Arm` clones a pointer).
#[derive(Clone, Debug, PartialEq)]
pub struct Arm {
    chain: Arc<KinematicChain>,
}

/// The built-in PUMA 560 (see [`Arm::puma560`]).
pub fn puma560() -> Arm {
    Arm::puma560()
}

impl Arm {
    /// The built-in PUMA 560: the chain of its DH table
    /// ([`SerialArm::puma560`], the Robotics Toolbox's parameters), built
    /// once per process and shared.
    pub fn puma560() -> Arm {
        static PUMA560: OnceLock<Arc<KinematicChain>> = OnceLock::new();
        let chain = PUMA560
            .get_or_init(|| {
                Arc::new(KinematicChain::from_serial_arm(
                    &SerialArm::puma560(),
                    "puma560",
                ))
            })
            .clone();
        Arm { chain }
    }

    /// Number of joints n.
    pub fn dof(&self) -> usize {
        self.chain.dof()
    }

    /// Short name: `puma560`, or the URDF's robot name.
    pub fn name(&self) -> &str {
        &self.chain.name
    }

    /// Position limits `[lower, upper]` of joint j.
    pub fn limit(&self, j: usize) -> [f64; 2] {
        self.chain.joints[j].limits
    }

    /// Effort limit of joint j (infinite when the model has none: the
    /// PUMA's DH table carries no torque limits, the configuration does).
    pub fn effort(&self, j: usize) -> f64 {
        self.chain.joints[j].effort
    }

    /// Velocity limit of joint j (infinite when unknown).
    pub fn velocity_limit(&self, j: usize) -> f64 {
        self.chain.joints[j].velocity
    }

    /// Joint-side Coulomb levels `(Tc⁺, Tc⁻)` of joint j (Tc⁻ ≤ 0).
    pub fn joint_coulomb(&self, j: usize) -> (f64, f64) {
        let joint = &self.chain.joints[j];
        (joint.coulomb_pos, joint.coulomb_neg)
    }

    /// Joint-side viscous coefficient of joint j.
    pub fn joint_viscous(&self, j: usize) -> f64 {
        self.chain.joints[j].viscous
    }

    /// The chain: for the tools that draw or walk any arm the same way.
    pub fn chain(&self) -> &KinematicChain {
        &self.chain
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
        self.chain.rne_into(q, qd, qdd, opts, tau)
    }

    /// M(q) into `m` (n², row-major).
    pub fn inertia_into(&self, q: &[f64], armature: bool, m: &mut [f64]) {
        self.chain.inertia_into(q, armature, m)
    }

    /// g(q) into `g`.
    pub fn gravity_into(&self, q: &[f64], g: &mut [f64]) {
        self.chain.gravity_into(q, g)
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
        self.chain.forward_dynamics_into(q, qd, tau, opts, qdd)
    }

    /// Tip pose at q (homogeneous 4×4).
    pub fn fkine_slice(&self, q: &[f64]) -> Matrix4<f64> {
        self.chain.fkine(q)
    }

    // ---- any n: joint vectors -------------------------------------------

    /// Inverse dynamics.
    pub fn rne(
        &self,
        q: &JointVector,
        qd: &JointVector,
        qdd: &JointVector,
        opts: &DynamicsOptions,
    ) -> JointVector {
        let mut t = JointVector::zeros(q.len());
        self.chain.rne_into(q, qd, qdd, opts, &mut t);
        t
    }

    /// M(q).
    pub fn inertia(&self, q: &JointVector, armature: bool) -> JointMatrix {
        let mut m = JointMatrix::zeros(q.len());
        self.chain.inertia_into(q, armature, m.as_mut_slice());
        m
    }

    /// g(q).
    pub fn gravity_load(&self, q: &JointVector) -> JointVector {
        let mut g = JointVector::zeros(q.len());
        self.chain.gravity_into(q, &mut g);
        g
    }

    /// N(q, q̇).
    pub fn nonlinear_torque(
        &self,
        q: &JointVector,
        qd: &JointVector,
        opts: &DynamicsOptions,
    ) -> JointVector {
        let mut n = JointVector::zeros(q.len());
        self.chain.nonlinear_into(q, qd, opts, &mut n);
        n
    }

    /// M(q) and N(q, q̇) together.
    pub fn inertia_and_nonlinear(
        &self,
        q: &JointVector,
        qd: &JointVector,
        opts: &DynamicsOptions,
    ) -> (JointMatrix, JointVector) {
        let mut m = JointMatrix::zeros(q.len());
        let mut n = JointVector::zeros(q.len());
        self.chain
            .inertia_and_nonlinear_into(q, qd, opts, m.as_mut_slice(), &mut n);
        (m, n)
    }

    /// Forward dynamics.
    pub fn forward_dynamics(
        &self,
        q: &JointVector,
        qd: &JointVector,
        tau: &JointVector,
        opts: &DynamicsOptions,
    ) -> JointVector {
        let mut a = JointVector::zeros(q.len());
        self.chain.forward_dynamics_into(q, qd, tau, opts, &mut a);
        a
    }

    /// Joint-side friction torque of the chosen terms.
    pub fn friction_torque(&self, qd: &JointVector, friction: Friction) -> JointVector {
        let mut t = JointVector::zeros(qd.len());
        self.chain.add_friction(qd, friction, &mut t);
        t
    }

    /// Tip pose.
    pub fn fkine(&self, q: &[f64]) -> Matrix4<f64> {
        self.chain.fkine(q)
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
        JointVector::from_fn(self.dof(), |j| self.chain.joints[j].armature)
    }

    // ---- variants ---------------------------------------------------------

    /// The same arm carrying a point mass `mass_kg` at `offset` (metres, in
    /// the tip frame: the PUMA's flange, frame 6), merged into the last
    /// body: combined mass, combined centre of mass, and the inertia about
    /// it by the parallel-axis theorem. A zero payload, or a non-positive
    /// or non-finite combined mass (nothing to merge), leaves the arm as it
    /// is.
    pub fn with_payload(&self, mass_kg: f64, offset: Vector3<f64>) -> Arm {
        if mass_kg == 0.0 {
            return self.clone();
        }
        let mut chain = (*self.chain).clone();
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
        Arm::from(chain)
    }

    /// Every body's mass and inertia multiplied by `factor` (centres of
    /// mass, geometry, motors and friction unchanged): the rigid-body part
    /// of M(q), C(q, q̇) and g(q) scales by `factor`.
    pub fn with_scaled_inertia(&self, factor: f64) -> Arm {
        if factor == 1.0 {
            return self.clone();
        }
        let mut chain = (*self.chain).clone();
        for j in &mut chain.joints {
            j.mass *= factor;
            j.inertia *= factor;
        }
        Arm::from(chain)
    }

    /// Coulomb levels scaled by `coulomb[j]`, viscous by `viscous[j]`.
    /// Missing factors (past the slices' ends) are 1.
    pub fn with_scaled_friction(&self, coulomb: &[f64], viscous: &[f64]) -> Arm {
        let factor = |s: &[f64], j: usize| s.get(j).copied().unwrap_or(1.0);
        if coulomb.iter().chain(viscous).all(|&f| f == 1.0) {
            return self.clone();
        }
        let mut chain = (*self.chain).clone();
        for (j, joint) in chain.joints.iter_mut().enumerate() {
            let (fc, fv) = (factor(coulomb, j), factor(viscous, j));
            joint.coulomb_pos *= fc;
            joint.coulomb_neg *= fc;
            joint.viscous *= fv;
        }
        Arm::from(chain)
    }
}

/// What a plant adds to an arm's joints that its model may not know
/// (issue 25): per joint, a factor on the armature, then armature, Coulomb
/// (both directions) and viscous friction added. Slices shorter than n
/// leave the joints past their ends as they are.
#[derive(Clone, Copy, Debug, Default)]
pub struct JointTerms<'a> {
    /// Factor on the armature.
    pub armature_scale: &'a [f64],
    /// Armature added [kg·m² or kg].
    pub armature: &'a [f64],
    /// Coulomb level added: Tc⁺ += c, Tc⁻ −= c [N·m or N].
    pub coulomb: &'a [f64],
    /// Viscous coefficient added.
    pub viscous: &'a [f64],
}

impl Arm {
    /// The arm with `terms` applied to its joints (none given: the same
    /// arm, shared).
    pub fn with_joint_terms(&self, terms: &JointTerms<'_>) -> Arm {
        let scale = |j: usize| terms.armature_scale.get(j).copied().unwrap_or(1.0);
        let add = |s: &[f64], j: usize| s.get(j).copied().unwrap_or(0.0);
        let n = self.dof();
        let unchanged = (0..n).all(|j| {
            scale(j) == 1.0
                && add(terms.armature, j) == 0.0
                && add(terms.coulomb, j) == 0.0
                && add(terms.viscous, j) == 0.0
        });
        if unchanged {
            return self.clone();
        }
        let mut chain = (*self.chain).clone();
        for (j, joint) in chain.joints.iter_mut().enumerate() {
            joint.armature = joint.armature * scale(j) + add(terms.armature, j);
            joint.coulomb_pos += add(terms.coulomb, j);
            joint.coulomb_neg -= add(terms.coulomb, j);
            joint.viscous += add(terms.viscous, j);
        }
        Arm::from(chain)
    }
}

impl From<KinematicChain> for Arm {
    fn from(chain: KinematicChain) -> Arm {
        Arm {
            chain: Arc::new(chain),
        }
    }
}

/// A body `(mass, com, inertia about com)` with a point mass `m` at `at`
/// added (same frame): combined mass, combined centre of mass, and the
/// inertia about it by the parallel-axis theorem. The caller ensures the
/// combined mass is positive.
fn add_point_mass(
    mass: f64,
    com: Vector3<f64>,
    inertia: Matrix3<f64>,
    m: f64,
    at: Vector3<f64>,
) -> (f64, Vector3<f64>, Matrix3<f64>) {
    let total = mass + m;
    let c = (com * mass + at * m) / total;
    // Parallel axis: I_about_c = I_own + m (|d|² 1 − d dᵀ), d = own − c.
    (
        total,
        c,
        inertia + parallel_axis(mass, &(com - c)) + parallel_axis(m, &(at - c)),
    )
}
