//! What a dynamics evaluation includes ([`DynamicsOptions`], [`Friction`])
//! and the per-joint formulas every model path shares: the Coulomb sign rule
//! and the parallel-axis inertia of a point mass. The algorithms themselves
//! (RNE, M(q), g(q), N(q, q̇), forward dynamics) are the chain kernels
//! (`robot/chain/kernels.rs`), for every arm.
//!
//! This is the bottom of `robot/`: it uses nothing else in it, and the
//! kernels, the integrator, the URDF reader and the arm's model variants all
//! use it.

use nalgebra::{Matrix3, Vector3};

/// Which friction terms an evaluation includes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Friction {
    /// Viscous `G² B q̇` and Coulomb `|G| Tc±` (Tc⁺ for q̇ > 0, Tc⁻ for
    /// q̇ < 0, none at exactly q̇ = 0, as the Robotics Toolbox does).
    #[default]
    Full,
    /// Viscous `G² B q̇` only.
    Viscous,
    /// No friction.
    None,
}

/// Which terms of the model an evaluation includes. The controller's model
/// and the plant usually differ, so every term is switchable.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DynamicsOptions {
    /// Friction terms.
    pub friction: Friction,
    /// Motor armature `G² Jm` on the diagonal of M(q).
    pub armature: bool,
    /// Gravity load.
    pub gravity: bool,
}

impl DynamicsOptions {
    /// Everything: full friction, armature, gravity (the toolbox's `rne`).
    pub const fn full() -> Self {
        DynamicsOptions {
            friction: Friction::Full,
            armature: true,
            gravity: true,
        }
    }

    /// Rigid body and gravity only: no armature, no friction.
    pub const fn rigid_body() -> Self {
        DynamicsOptions {
            friction: Friction::None,
            armature: false,
            gravity: true,
        }
    }
}

impl Default for DynamicsOptions {
    fn default() -> Self {
        Self::full()
    }
}

/// Coulomb friction of one joint, joint side: `|G| Tc⁺` for q̇ > 0,
/// `|G| Tc⁻` for q̇ < 0, 0 at exactly q̇ = 0.
#[inline]
pub(crate) fn coulomb_exact(coulomb: (f64, f64), qd: f64) -> f64 {
    if qd > 0.0 {
        coulomb.0
    } else if qd < 0.0 {
        coulomb.1
    } else {
        0.0
    }
}

/// `m (|c|² 1 − c cᵀ)`: the inertia of a point mass m at c about the origin.
#[inline]
pub(crate) fn parallel_axis(m: f64, c: &Vector3<f64>) -> Matrix3<f64> {
    (Matrix3::from_diagonal_element(c.dot(c)) - c * c.transpose()) * m
}
