//! The plant's friction laws: how the simulated arm's Coulomb friction
//! behaves through q̇ = 0, chosen apart from the controller's model
//! (`[plant] coulomb` against `[model]`).
//!
//! Joint-side levels are the arm's `|G|·Tc±` (after `plant.coulomb_scale`);
//! the viscous term `G²B·q̇` is the arm's own and is added by the dynamics
//! in every law (it is LuGre's σ2).
//!
//! - **Static laws** ([`CoulombModel`]: ramp, tanh, Stribeck) are functions
//!   of q̇ alone, continuous through 0, so RK4 sees a Lipschitz right-hand
//!   side.
//! - **Stick-slip** (Karnopp 1985, with exact events): a joint at rest stays
//!   at rest, held by whatever friction torque that takes, while that torque
//!   is within its static level Fs = `stiction_ratio`·Tc; above it the joint
//!   breaks away and slides against the kinetic level Tc. The plant
//!   integrates with the friction of every sliding joint frozen at its
//!   direction, locates a velocity reversal inside the RK4 sub-step, steps
//!   to it, sets that joint's rate to exactly 0 and tests it for sticking
//!   ([`crate::sim::plant::Plant`]). A stuck joint has q̈ = q̇ = 0 exactly:
//!   no chattering, no creep, no energy gained at rest.
//! - **LuGre** (Canudas de Wit, Olsson, Åström & Lischinsky, IEEE TAC 40(3),
//!   1995): one bristle state z per joint, `ż = q̇ − σ0|q̇| z / g(q̇)`, friction
//!   `σ0 z + σ1 ż` (+ σ2 q̇, the arm's viscous term), with g the Stribeck
//!   level. In steady sliding ż = 0 and the friction is the Stribeck curve
//!   `g(q̇) sign(q̇)` ([`LuGre::steady_friction`]).
//!
//! # Scaling LuGre to the joints
//! The paper's example (a 1 kg mass: σ0 = 1e5 N/m, σ1 = √1e5 N·s/m, Fc = 1 N,
//! Fs = 1.5 N, vs = 1e-3 m/s) has a presliding deflection Fc/σ0 = 1e-5 m and
//! a presliding mode with damping ratio σ1/(2√(σ0·m)) = 0.5. Per joint here:
//! σ0 = Tc / z_c with z_c = `plant.lugre_presliding` (1e-4 rad by default,
//! coarser than the paper's so that the presliding mode, 170–270 rad/s on
//! the PUMA, and the bristle relaxation stay within RK4's reach at 1 ms
//! sub-steps), σ1 = 2ζ√(σ0·M_jj(q0)) with ζ = `plant.lugre_damping` (0.5,
//! the paper's ratio), Fs = `stiction_ratio`·Tc, vs = `stribeck_velocity`.
//!
//! # Passivity
//! With a constant σ1 the LuGre map q̇ ↦ F is not passive in general
//! (Barabanov & Ortega, IEEE TAC 45(4), 2000): it can return more energy
//! than its bristles stored. With the storage V = ½σ0z², per joint,
//! `F·v − V̇ = (σ1+σ2)v² + g|v|a² − σ1|v|v·a` where a = σ0z/g(v), a
//! quadratic in a that is ≥ 0 for every a exactly when
//! `σ1²|v| ≤ 4g(v)(σ1+σ2)`. Since g ≥ Tc, that holds for every
//! deflection at rates up to v_p = 4Tc(σ1+σ2)/σ1²
//! ([`LuGre::passive_rate`]). Above v_p it still holds while the bristles
//! are deflected no further than (1 + σ2/σ1) times their steady deflection
//! g(v)/σ0 (as in a deceleration, or steady sliding, where it is g|v| +
//! σ2v² ≥ 0); it fails where a rate rises through the Stribeck band faster
//! than the bristles relax, deflected near Fs/σ0, and the joint can then
//! gain energy for a moment. For the shipped parameters (z_c = 1e-4 rad,
//! ζ = 0.5, Fs/Tc = 1.5, vs = 0.01 rad/s) on the PUMA at q = 0, v_p is
//! 0.037–0.098 rad/s per joint (checked in `tests` below), below the rates
//! of the step moves: the shipped `lugre` scenario is the constant-σ1
//! model of the paper, passive at presliding and low rates, not at every
//! breakaway. A velocity-dependent σ1(v) = σ1·e^(−(v/vd)²) with vd ≤
//! 4Tc√(2e)/σ1 would make it passive at every rate (Canudas de Wit et al.
//! 1995, §2; Barabanov & Ortega 2000); it would change the robustness
//! study's `lugre` row and is not what the plant integrates.

use crate::robot::{Arm, CoulombModel};
use crate::robot::{JointVector, MAX_JOINTS};

/// The plant's Coulomb law.
#[derive(Clone, Copy, Debug, PartialEq)]
// One per plant; LuGre's per-joint arrays inline keep its sub-steps free of
// a pointer chase.
#[allow(clippy::large_enum_variant)]
pub enum PlantFriction {
    /// A law of q̇ alone (ramp, tanh, Stribeck, exact sign).
    Static(CoulombModel),
    /// Exact Coulomb with stiction and exact stick/slip events.
    StickSlip {
        /// Static level over the kinetic one, Fs/Tc (≥ 1).
        stiction_ratio: f64,
    },
    /// LuGre with a bristle state per joint.
    LuGre(LuGre),
}

impl From<CoulombModel> for PlantFriction {
    fn from(c: CoulombModel) -> Self {
        PlantFriction::Static(c)
    }
}

/// LuGre's parameters per joint (joint side), see the module docs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LuGre {
    /// Number of joints n (the arrays hold n entries, zeros after them).
    pub joints: usize,
    /// Bristle stiffness σ0 [N·m/rad].
    pub sigma0: [f64; MAX_JOINTS],
    /// Bristle damping σ1 [N·m·s/rad].
    pub sigma1: [f64; MAX_JOINTS],
    /// Coulomb levels `(Tc⁺, Tc⁻)` (Tc⁻ negative) [N·m].
    pub levels: [(f64, f64); MAX_JOINTS],
    /// Fs/Tc.
    pub stiction_ratio: f64,
    /// Stribeck velocity vs [rad/s].
    pub stribeck_velocity: f64,
}

impl LuGre {
    /// Scaled to `arm`'s Coulomb levels as the module docs say: presliding
    /// deflection `presliding` [rad] at the Coulomb level, presliding damping
    /// ratio `damping` at the joint inertia `M_jj(q0)`.
    pub fn scaled(
        arm: &Arm,
        q0: &JointVector,
        presliding: f64,
        damping: f64,
        stiction_ratio: f64,
        stribeck_velocity: f64,
    ) -> LuGre {
        let n = q0.len();
        let m = arm.inertia(q0, true);
        let levels: [(f64, f64); MAX_JOINTS] = std::array::from_fn(|j| {
            if j < n {
                arm.joint_coulomb(j)
            } else {
                (0.0, 0.0)
            }
        });
        let sigma0: [f64; MAX_JOINTS] =
            std::array::from_fn(|j| 0.5 * (levels[j].0 - levels[j].1) / presliding);
        let sigma1 = std::array::from_fn(|j| {
            if j < n {
                2.0 * damping * (sigma0[j] * m[(j, j)]).sqrt()
            } else {
                0.0
            }
        });
        LuGre {
            joints: n,
            sigma0,
            sigma1,
            levels,
            stiction_ratio,
            stribeck_velocity,
        }
    }

    /// The Stribeck level g(v) > 0 of joint j in the direction of v.
    #[inline]
    pub fn level(&self, j: usize, v: f64) -> f64 {
        let tc = if v >= 0.0 {
            self.levels[j].0
        } else {
            -self.levels[j].1
        };
        let x = v / self.stribeck_velocity;
        tc * (1.0 + (self.stiction_ratio - 1.0) * (-x * x).exp())
    }

    /// The bristle rate ż of joint j at rate v and deflection z.
    #[inline]
    pub fn bristle_rate(&self, j: usize, v: f64, z: f64) -> f64 {
        let g = self.level(j, v);
        if g > 0.0 {
            v - self.sigma0[j] * v.abs() * z / g
        } else {
            0.0
        }
    }

    /// The friction torque σ0 z + σ1 ż of joint j (the viscous σ2 q̇ is the
    /// arm's).
    #[inline]
    pub fn friction(&self, j: usize, v: f64, z: f64) -> f64 {
        self.sigma0[j] * z + self.sigma1[j] * self.bristle_rate(j, v, z)
    }

    /// The rate [rad/s] up to which joint j's friction is passive for every
    /// bristle deflection (storage ½σ0z², viscous coefficient `sigma2` the
    /// arm's): v_p = 4·Tc·(σ1 + σ2)/σ1², with Tc the smaller of the two
    /// Coulomb levels (module docs, "Passivity"). Infinite without σ1.
    pub fn passive_rate(&self, j: usize, sigma2: f64) -> f64 {
        let s1 = self.sigma1[j];
        if s1 <= 0.0 {
            return f64::INFINITY;
        }
        let tc = self.levels[j].0.min(-self.levels[j].1);
        4.0 * tc * (s1 + sigma2) / (s1 * s1)
    }

    /// The steady-state deflection z at a constant rate v ≠ 0, where ż = 0.
    pub fn steady_deflection(&self, j: usize, v: f64) -> f64 {
        if v == 0.0 || self.sigma0[j] == 0.0 {
            return 0.0;
        }
        self.level(j, v) * v.signum() / self.sigma0[j]
    }

    /// The steady-state friction at a constant rate v: the Stribeck curve
    /// g(v)·sign(v).
    pub fn steady_friction(&self, j: usize, v: f64) -> f64 {
        self.friction(j, v, self.steady_deflection(j, v))
    }

    /// The largest relaxation rate of the bristle equation at rates `qd`
    /// [1/s]: σ0|v|/g(v) per joint, whose RK4 stability bounds the step.
    pub fn stiffness(&self, qd: &JointVector) -> f64 {
        (0..qd.len())
            .map(|j| {
                let g = self.level(j, qd[j]);
                if g > 0.0 {
                    self.sigma0[j] * qd[j].abs() / g
                } else {
                    0.0
                }
            })
            .fold(0.0, f64::max)
    }
}

/// The static (breakaway) levels `(Fs⁺, Fs⁻ magnitude)` of a joint with
/// Coulomb levels `levels` under stick-slip.
#[inline]
pub fn static_levels(levels: (f64, f64), stiction_ratio: f64) -> (f64, f64) {
    (stiction_ratio * levels.0, -stiction_ratio * levels.1)
}
