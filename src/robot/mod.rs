//! The arm: one model, [`Arm`], a serial [`KinematicChain`] of revolute
//! and prismatic joints with inertial, motor and friction parameters, and
//! the one family of rigid-body algorithms on it ([`chain::kernels`]):
//! forward kinematics, recursive Newton–Euler, M(q), g(q), N(q, q̇), forward
//! dynamics, and its integration ([`integrate`]). A chain comes from a URDF
//! ([`urdf`]) or from a standard-DH table ([`arm`]): the built-in PUMA 560
//! is the chain of its DH table.
//!
//! ```
//! use puma_mpc::robot::{puma560, DynamicsOptions, JointVector, QN};
//!
//! let arm = puma560();
//! let q = JointVector::from(QN);
//! let g = arm.gravity_load(&q);
//! // Holding the arm still needs exactly the gravity torque.
//! let qdd = arm.forward_dynamics(&q, &JointVector::zeros(6), &g, &DynamicsOptions::full());
//! assert!(qdd.amax() < 1e-12);
//! ```
//!
//! Conventions: SI units, radians, joint-side torques; see [`chain`] for the
//! joint frames the recursions use. The modules are layered, each using only
//! those below it: [`dynamics`] (what an evaluation includes) and [`arm`]
//! (the DH table) at the bottom, then [`chain`], [`joint_vector`], [`urdf`],
//! [`arm_model`], and [`integrate`] and [`batch`] on top.

pub mod arm;
pub mod arm_model;
pub mod batch;
pub mod chain;
pub mod dynamics;
pub mod integrate;
pub mod joint_vector;
pub mod trajectory;
pub mod urdf;

pub use arm::{ArmError, Link, SerialArm, QN, QR, QS, QZ};
pub use arm_model::{puma560, Arm, JointTerms};
pub use chain::{ChainError, ChainJoint, JointKind, KinematicChain, MAX_JOINTS};
pub use dynamics::{DynamicsOptions, Friction};
pub use integrate::{CoulombModel, JointState, Rk4Integrator};
pub use joint_vector::{BoundedVector, JointMatrix, JointVector};
pub use trajectory::QuinticMove;
pub use urdf::{chain_to_urdf, load_urdf, urdf_from_str, LoadedUrdf, UrdfError, UrdfOptions};
