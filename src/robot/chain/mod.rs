//! A serial chain of 1 to [`MAX_JOINTS`] revolute or prismatic joints as
//! plain data ([`KinematicChain`], [`ChainJoint`]): what a URDF reduces to
//! (see `robot/urdf.rs`) and what a DH table converts to
//! ([`KinematicChain::from_serial_arm`], which is how the built-in PUMA 560
//! is built). The rigid-body algorithms on it live in [`kernels`]; they are
//! the only ones in the crate.
//!
//! Each joint owns a *joint frame*: its origin on the joint axis and its z
//! axis along the axis, so that every joint moves about or along its own z.
//! A joint's `rotation`/`translation` place its frame in the previous joint's
//! frame at q = 0 (the root link's frame for the first joint). The body a
//! joint moves (its child link with everything rigidly attached) has its
//! inertial parameters in that joint frame, constant, so the recursions never
//! re-express them.

pub mod kernels;

use std::fmt;

use nalgebra::{Matrix3, Matrix4, Vector3};

use super::arm::SerialArm;

/// The largest number of joints a chain may have. The kernels keep their
/// per-joint scratch on the stack in arrays of this length.
pub const MAX_JOINTS: usize = 12;

/// How a joint moves its body relative to its parent.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JointKind {
    /// Rotation about the joint frame's z axis by q [rad].
    Revolute,
    /// Translation along the joint frame's z axis by q [m].
    Prismatic,
}

/// One movable joint and the rigid body it moves.
#[derive(Clone, Debug, PartialEq)]
pub struct ChainJoint {
    /// Name (the URDF joint's, or `joint1..` for a DH table).
    pub name: String,
    /// Revolute or prismatic.
    pub kind: JointKind,
    /// Rotation of this joint's frame in the parent joint frame at q = 0.
    pub rotation: Matrix3<f64>,
    /// Origin of this joint's frame in the parent joint frame at q = 0 [m].
    pub translation: Vector3<f64>,
    /// Mass of the moved body [kg].
    pub mass: f64,
    /// Its centre of mass in the joint frame [m].
    pub com: Vector3<f64>,
    /// Its inertia about the centre of mass, joint-frame axes [kg·m²].
    pub inertia: Matrix3<f64>,
    /// Position limits `[lower, upper]` [rad or m]; infinite for a
    /// continuous joint.
    pub limits: [f64; 2],
    /// Effort (torque or force) limit [N·m or N]; infinite when unknown.
    pub effort: f64,
    /// Velocity limit [rad/s or m/s]; infinite when unknown.
    pub velocity: f64,
    /// Joint-side armature (reflected motor inertia) [kg·m² or kg].
    pub armature: f64,
    /// Joint-side viscous friction coefficient.
    pub viscous: f64,
    /// Coulomb level for q̇ > 0 (≥ 0).
    pub coulomb_pos: f64,
    /// Coulomb level for q̇ < 0 (≤ 0, stored negative).
    pub coulomb_neg: f64,
}

/// A fixed-base serial chain: the joints base to tip, the tool frame and
/// gravity.
#[derive(Clone, Debug, PartialEq)]
pub struct KinematicChain {
    /// Robot name.
    pub name: String,
    /// The movable joints, base to tip (1 to [`MAX_JOINTS`]).
    pub joints: Vec<ChainJoint>,
    /// Pose of the tip frame in the last joint's frame (homogeneous 4×4).
    pub tool: Matrix4<f64>,
    /// Gravity in the root frame [m/s²].
    pub gravity: Vector3<f64>,
    /// Name of the root (base) link.
    pub root_link: String,
    /// Name of the tip link.
    pub tip_link: String,
}

/// Why a chain is not usable.
#[derive(Clone, Debug, PartialEq)]
pub struct ChainError {
    /// What is wrong, naming the joint.
    pub reason: String,
}

impl fmt::Display for ChainError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.reason)
    }
}

impl std::error::Error for ChainError {}

impl KinematicChain {
    /// Number of joints n.
    pub fn dof(&self) -> usize {
        self.joints.len()
    }

    /// The chain of a standard-DH table, as the Robotics Toolbox turns a DH
    /// robot into an elementary-transform one: joint frame i is DH frame i−1
    /// turned by the joint offset, reached from the previous joint frame by
    /// `Rx(α_{i−1}) Rz(offset_i)` after `Tz(d_{i−1}) Tx(a_{i−1})`; the base
    /// is folded into the first placement and the last link's
    /// `Tz(d) Tx(a) Rx(α)` and the tool into the tool frame; each link's
    /// inertial parameters move from its distal DH frame into its joint
    /// frame once, here; the motor parameters are referred to the joint side
    /// (`G² Jm`, `G² B`, `|G| Tc±`).
    pub fn from_serial_arm(arm: &SerialArm, name: &str) -> KinematicChain {
        let rx = |alpha: f64| {
            let (sa, ca) = alpha.sin_cos();
            Matrix3::new(1.0, 0.0, 0.0, 0.0, ca, -sa, 0.0, sa, ca)
        };
        let rz = |theta: f64| {
            if theta == 0.0 {
                return Matrix3::identity();
            }
            let (s, c) = theta.sin_cos();
            Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
        };
        let base_rot: Matrix3<f64> = arm.base.fixed_view::<3, 3>(0, 0).into();
        let base_pos: Vector3<f64> = arm.base.fixed_view::<3, 1>(0, 3).into();
        let mut joints = Vec::with_capacity(arm.links.len());
        for (i, l) in arm.links.iter().enumerate() {
            // Joint frame i′ is DH frame i−1 turned by the offset; the link's
            // distal DH frame i is Tz(d) Tx(a) Rx(α) beyond it.
            let (rotation, translation) = if i == 0 {
                (base_rot * rz(l.offset), base_pos)
            } else {
                let p = &arm.links[i - 1];
                (rx(p.alpha) * rz(l.offset), Vector3::new(p.a, 0.0, p.d))
            };
            let r = rx(l.alpha);
            let (cp, cn) = l.joint_coulomb();
            joints.push(ChainJoint {
                name: format!("joint{}", i + 1),
                kind: JointKind::Revolute,
                rotation,
                translation,
                mass: l.mass,
                com: r * l.com + Vector3::new(l.a, 0.0, l.d),
                inertia: r * l.inertia * r.transpose(),
                limits: l.qlim,
                effort: f64::INFINITY,
                velocity: f64::INFINITY,
                armature: l.armature(),
                viscous: l.joint_viscous(),
                coulomb_pos: cp,
                coulomb_neg: cn,
            });
        }
        let last = &arm.links[arm.links.len() - 1];
        let mut distal = Matrix4::identity();
        distal
            .fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&rx(last.alpha));
        distal
            .fixed_view_mut::<3, 1>(0, 3)
            .copy_from(&Vector3::new(last.a, 0.0, last.d));
        KinematicChain {
            name: name.to_string(),
            joints,
            tool: distal * arm.tool,
            gravity: arm.gravity,
            root_link: "base".into(),
            tip_link: "tool".into(),
        }
    }

    /// Checks what the kernels rely on: 1 to [`MAX_JOINTS`] joints, finite
    /// values, rotations that are rotations, masses ≥ 0, inertias symmetric
    /// with non-negative principal moments, friction of the right sign,
    /// ordered limits, and a body beyond every joint (else M(q) is
    /// singular). Errors name the joint.
    pub fn validate(&self) -> Result<(), ChainError> {
        let err = |reason: String| Err(ChainError { reason });
        let n = self.joints.len();
        if n == 0 || n > MAX_JOINTS {
            return err(format!(
                "the chain {} → {} has {n} movable joints; 1 to {MAX_JOINTS} are supported",
                self.root_link, self.tip_link
            ));
        }
        let rigid = |r: &Matrix3<f64>| {
            (r.transpose() * r - Matrix3::identity()).amax() < 1e-9
                && (r.determinant() - 1.0).abs() < 1e-9
        };
        for j in &self.joints {
            let finite = j
                .rotation
                .iter()
                .chain(j.translation.iter())
                .chain(j.com.iter())
                .chain(j.inertia.iter())
                .chain([j.mass, j.armature, j.viscous, j.coulomb_pos, j.coulomb_neg].iter())
                .all(|v| v.is_finite());
            if !finite {
                return err(format!("joint {}: a parameter is not finite", j.name));
            }
            if !rigid(&j.rotation) {
                return err(format!("joint {}: placement is not a rotation", j.name));
            }
            if j.mass < 0.0 || j.armature < 0.0 || j.viscous < 0.0 {
                return err(format!(
                    "joint {}: mass, armature and viscous friction must be >= 0",
                    j.name
                ));
            }
            if j.coulomb_pos < 0.0 || j.coulomb_neg > 0.0 {
                return err(format!(
                    "joint {}: Coulomb friction needs coulomb_pos >= 0 and coulomb_neg <= 0",
                    j.name
                ));
            }
            if j.limits[0].is_nan() || j.limits[1].is_nan() || j.limits[0] > j.limits[1] {
                return err(format!(
                    "joint {}: limits [{}, {}] are not ordered",
                    j.name, j.limits[0], j.limits[1]
                ));
            }
            let scale = j.inertia.amax().max(f64::MIN_POSITIVE);
            if (j.inertia - j.inertia.transpose()).amax() > 1e-12 * scale {
                return err(format!("joint {}: inertia is not symmetric", j.name));
            }
            if j.inertia.symmetric_eigenvalues().min() < -1e-12 * scale {
                return err(format!(
                    "joint {}: inertia has a negative principal moment",
                    j.name
                ));
            }
        }
        // A joint with nothing beyond it has a zero row in M(q).
        let mut carried = 0.0;
        for j in self.joints.iter().rev() {
            carried += j.mass + j.inertia.trace() + j.armature;
            if carried <= 0.0 {
                return err(format!(
                    "joint {} moves no mass or inertia (its link and all after it have none), \
                     so M(q) is singular",
                    j.name
                ));
            }
        }
        if !self.gravity.iter().all(|v| v.is_finite()) {
            return err("gravity is not finite".into());
        }
        let tool_rot: Matrix3<f64> = self.tool.fixed_view::<3, 3>(0, 0).into();
        if !rigid(&tool_rot) || !self.tool.iter().all(|v| v.is_finite()) {
            return err("the tool frame is not a rigid transform".into());
        }
        Ok(())
    }
}
