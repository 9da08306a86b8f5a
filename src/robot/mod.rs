//! The arm as data (a serial link table of DH, inertial, motor and friction
//! parameters) and the rigid-body algorithms that work on any such table:
//! forward kinematics, recursive Newton–Euler, M(q), g(q), N(q, q̇), forward
//! dynamics and its integration. `Puma560` is one instance.
//!
//! ```
//! use nalgebra::Vector6;
//! use puma_mpc::robot::{puma560, DynamicsOptions, QN};
//!
//! let arm = puma560();
//! let q = Vector6::from(QN);
//! let g = arm.gravity_load(&q);
//! // Holding the arm still needs exactly the gravity torque.
//! let qdd = arm.forward_dynamics(&q, &Vector6::zeros(), &g, &DynamicsOptions::full());
//! assert!(qdd.amax() < 1e-12);
//! ```
//!
//! Conventions: SI units, radians, joint-side torques; standard DH; see
//! [`arm`] for the parameter table and [`dynamics`] for the frames the
//! recursions use.

pub mod arm;
pub mod arm_model;
pub mod batch;
pub mod chain;
pub mod dynamics;
pub mod integrate;
pub mod joint_vector;
pub mod trajectory;
pub mod urdf;

pub use arm::{puma560, ArmError, Link, SerialArm, QN, QR, QS, QZ};
pub use arm_model::Arm;
pub use chain::{ChainError, ChainJoint, JointKind, KinematicChain, MAX_JOINTS};
pub use dynamics::{DynamicsOptions, Friction};
pub use integrate::{CoulombModel, JointState, Rk4Integrator};
pub use joint_vector::{BoundedVector, JointMatrix, JointVector};
pub use trajectory::QuinticMove;
pub use urdf::{load_urdf, urdf_from_str, LoadedUrdf, UrdfError, UrdfOptions};
