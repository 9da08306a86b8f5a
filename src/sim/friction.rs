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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::JointVector;
    use crate::robot::QZ;

    fn lugre() -> LuGre {
        let arm = crate::robot::Arm::puma560();
        LuGre::scaled(&arm, &JointVector::from(QZ), 1e-4, 0.5, 1.5, 0.01)
    }

    #[test]
    fn lugre_steady_state_is_the_stribeck_curve() {
        // At ż = 0 the force is σ0·z_ss = g(v)·sign(v) in exact arithmetic;
        // 1e-6 relative to the level allows the rounding of z_ss = g/σ0.
        let l = lugre();
        let arm = crate::robot::Arm::puma560();
        for j in 0..6 {
            for &v in &[-1.0, -0.05, -0.01, -1e-3, 1e-4, 2e-3, 0.01, 0.3, 2.0] {
                let stribeck = CoulombModel::Stribeck {
                    velocity_band: 1e-300,
                    stiction_ratio: 1.5,
                    stribeck_velocity: 0.01,
                }
                .torque(arm.joint_coulomb(j), v);
                let f = l.steady_friction(j, v);
                let scale = l.level(j, v);
                assert!(
                    (f - stribeck).abs() <= 1e-6 * scale,
                    "joint {j} v {v}: {f} vs {stribeck}"
                );
                assert!((l.bristle_rate(j, v, l.steady_deflection(j, v))).abs() < 1e-9);
            }
        }
    }

    #[test]
    fn the_stribeck_level_falls_from_fs_to_tc() {
        let l = lugre();
        let (tcp, tcn) = l.levels[0];
        assert!((l.level(0, 0.0) - 1.5 * tcp).abs() < 1e-12);
        assert!((l.level(0, -1e-9) + 1.5 * tcn).abs() < 1e-9);
        assert!((l.level(0, 1.0) - tcp).abs() < 1e-12 * tcp);
        // Monotone decay in |v|.
        let mut last = f64::INFINITY;
        for i in 0..50 {
            let g = l.level(0, i as f64 * 1e-3);
            assert!(g <= last);
            last = g;
        }
    }

    /// `F·v − d/dt(½σ0z²)` of joint j at rate v and deflection z, with
    /// viscous coefficient σ2: the power the friction absorbs beyond what
    /// its bristles store.
    fn absorbed(l: &LuGre, j: usize, v: f64, z: f64, sigma2: f64) -> f64 {
        let zd = l.bristle_rate(j, v, z);
        (l.friction(j, v, z) + sigma2 * v) * v - l.sigma0[j] * z * zd
    }

    #[test]
    fn lugre_is_passive_up_to_its_passive_rate_and_not_beyond() {
        // Issue 29: the shipped parameters on the PUMA at q = 0. On a grid
        // of rates up to v_p and of deflections over the invariant set
        // |σ0 z| ≤ Fs, the friction absorbs power (≥ −1e-9 of its scale
        // F_s·v, rounding); a little above v_p (1.05–3.05 v_p here) some
        // deflection inside the set gives power back (constant σ1 is not
        // passive: Barabanov & Ortega 2000); in steady sliding it absorbs at
        // every rate.
        let arm = crate::robot::Arm::puma560();
        let l = lugre();
        let mut rates = Vec::new();
        for j in 0..6 {
            let sigma2 = arm.chain().joints[j].viscous;
            let vp = l.passive_rate(j, sigma2);
            rates.push(vp);
            let fs = 1.5 * l.levels[j].0.max(-l.levels[j].1);
            let zmax = fs / l.sigma0[j];
            for sign in [1.0, -1.0] {
                for iv in 1..=40 {
                    let v = sign * vp * iv as f64 / 40.0;
                    for iz in -50..=50 {
                        let z = zmax * iz as f64 / 50.0;
                        let p = absorbed(&l, j, v, z, sigma2);
                        assert!(p >= -1e-9 * fs * v.abs(), "joint {j} v {v} z {z}: {p}");
                    }
                }
                // Above v_p (g falls to Tc within the Stribeck band, so the
                // first rate that gives power back can be a few v_p out).
                let gives_back = (1..=200).find(|k| {
                    let v = sign * vp * (1.0 + 0.05 * *k as f64);
                    (-50..=50).any(|iz| absorbed(&l, j, v, zmax * iz as f64 / 50.0, sigma2) < 0.0)
                });
                assert!(gives_back.is_some(), "joint {j}: passive up to 11 v_p");
                for &v in &[0.01, 0.1, 1.0, 3.0] {
                    let v = sign * v;
                    let p = absorbed(&l, j, v, l.steady_deflection(j, v), sigma2);
                    assert!(p >= 0.0, "joint {j} sliding at {v}: {p}");
                }
            }
        }
        // The module docs' range, 0.037–0.098 rad/s.
        let (lo, hi) = rates
            .iter()
            .fold((f64::INFINITY, 0.0f64), |(a, b), &v| (a.min(v), b.max(v)));
        assert!(
            lo >= 0.037 && hi <= 0.099,
            "v_p from {lo} to {hi}: {rates:?}"
        );
    }

    #[test]
    fn lugre_is_scaled_to_each_joint() {
        // σ0·z_c is the mean Coulomb level; the presliding mode's damping
        // ratio σ1 / (2√(σ0 M_jj)) is the one asked for.
        let arm = crate::robot::Arm::puma560();
        let l = lugre();
        let m = arm.inertia(&JointVector::from(QZ), true);
        for j in 0..6 {
            let (p, n) = arm.joint_coulomb(j);
            assert!((l.sigma0[j] * 1e-4 - 0.5 * (p - n)).abs() < 1e-9);
            let zeta = l.sigma1[j] / (2.0 * (l.sigma0[j] * m[(j, j)]).sqrt());
            assert!((zeta - 0.5).abs() < 1e-12);
        }
    }
}
