//! Time integration of the arm: classical fixed-step RK4 on `[q, q̇]` under a
//! torque held constant over one control period (zero-order hold), split into
//! sub-steps.
//!
//! # Coulomb friction at q̇ = 0
//! Coulomb friction jumps from Tc⁻ to Tc⁺ at q̇ = 0. A fixed-step integrator
//! fed that discontinuity chatters around zero velocity (each sub-step
//! overshoots the sign change) and loses its fourth order. The plant
//! therefore uses, by default, a *saturated linear ramp*
//! ([`CoulombModel::Ramp`]):
//!
//! ```text
//! τc(q̇) = |G| Tc⁺ · min(q̇/δ, 1)    for q̇ ≥ 0
//! τc(q̇) = |G| Tc⁻ · min(−q̇/δ, 1)   for q̇ < 0
//! ```
//!
//! Outside the band |q̇| < δ it is exactly the model of
//! [`Arm::rne`]; inside it acts as a
//! viscous damper of slope `|G| Tc / δ`, so a joint pushed by less than the
//! breakaway torque does not stick but creeps, with speed below
//! `δ · |τ| / (|G| Tc)` (at most δ). The ramp is continuous, so RK4 sees a
//! Lipschitz right-hand side. Stability of RK4 needs
//! `h · λ_max(M⁻¹ D) ≲ 2.78` with `D = diag(|G| Tc / δ)`; for the PUMA 560
//! with h = 0.1 ms that holds for δ down to about 1e-3 rad/s, and the default
//! δ = 1e-2 rad/s keeps a wide margin. [`CoulombModel::Exact`] keeps the
//! sign function (for comparisons; expect chatter at rest).

use super::arm_model::Arm;
use super::dynamics::{coulomb_exact, DynamicsOptions, Friction};
use super::joint_vector::JointVector;

/// Joint positions and velocities.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct JointState {
    /// Joint angles [rad].
    pub q: JointVector,
    /// Joint rates [rad/s].
    pub qd: JointVector,
}

/// A static Coulomb law: friction as a function of the joint rate alone,
/// continuous through q̇ = 0 except for [`CoulombModel::Exact`] (used only
/// when the options ask for [`Friction::Full`]). See the module docs; the
/// plant's laws with state (stick-slip, LuGre) are in `crate::sim::friction`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum CoulombModel {
    /// The sign function of the reference model: Tc⁺, Tc⁻, 0 at exactly 0.
    Exact,
    /// Saturated linear ramp over the velocity band `|q̇| < velocity_band`
    /// [rad/s] (must be > 0).
    Ramp {
        /// Half-width δ of the band [rad/s].
        velocity_band: f64,
    },
    /// `Tc± · tanh(q̇/δ)`: the same slope at 0 as the ramp of the same δ,
    /// reaching the Coulomb level only asymptotically (76 % at |q̇| = δ).
    Tanh {
        /// Velocity scale δ [rad/s].
        velocity_band: f64,
    },
    /// The Stribeck curve `g(q̇) = Tc + (Fs − Tc)·exp(−(q̇/vs)²)`,
    /// Fs = `stiction_ratio`·Tc, taken through zero on the ramp
    /// `clamp(q̇/δ, −1, 1)·g(q̇)`.
    Stribeck {
        /// Half-width δ of the ramp through 0 [rad/s].
        velocity_band: f64,
        /// Fs/Tc (≥ 1).
        stiction_ratio: f64,
        /// vs [rad/s].
        stribeck_velocity: f64,
    },
}

impl CoulombModel {
    /// The default plant treatment: a ramp with δ = 0.01 rad/s.
    pub const DEFAULT: CoulombModel = CoulombModel::Ramp {
        velocity_band: 0.01,
    };

    /// Coulomb torque for joint-side levels `(Tc⁺, Tc⁻)` at rate `qd`.
    #[inline]
    pub fn torque(&self, levels: (f64, f64), qd: f64) -> f64 {
        // Tc⁻ is stored negative, so `level · x` has the sign of x on both
        // sides once the level is taken by magnitude.
        let level = if qd >= 0.0 { levels.0 } else { -levels.1 };
        match *self {
            CoulombModel::Exact => coulomb_exact(levels, qd),
            CoulombModel::Ramp { velocity_band } => level * (qd / velocity_band).clamp(-1.0, 1.0),
            CoulombModel::Tanh { velocity_band } => level * (qd / velocity_band).tanh(),
            CoulombModel::Stribeck {
                velocity_band,
                stiction_ratio,
                stribeck_velocity,
            } => {
                let v = qd / stribeck_velocity;
                let g = level * (1.0 + (stiction_ratio - 1.0) * (-v * v).exp());
                g * (qd / velocity_band).clamp(-1.0, 1.0)
            }
        }
    }
}

impl Default for CoulombModel {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// Classical fixed-step RK4 on `[q, q̇]` with the applied torque held over a
/// control period.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rk4Integrator {
    /// Largest sub-step [s]; a period is split into `ceil(period / substep)`
    /// equal steps.
    pub substep: f64,
    /// Treatment of Coulomb friction when the options include it.
    pub coulomb: CoulombModel,
}

impl Rk4Integrator {
    /// An integrator with sub-step `substep` [s] and the default Coulomb ramp.
    pub fn new(substep: f64) -> Self {
        Rk4Integrator {
            substep,
            coulomb: CoulombModel::DEFAULT,
        }
    }

    /// Number of equal sub-steps used for `period` (0 if `period ≤ 0` or a
    /// value is not finite).
    pub fn steps_for(&self, period: f64) -> usize {
        if !(period > 0.0 && self.substep > 0.0 && period.is_finite()) {
            return 0;
        }
        // A period that is a whole number of sub-steps up to rounding must
        // not gain an extra tiny step.
        (period / self.substep * (1.0 - 1e-12)).ceil().max(1.0) as usize
    }

    /// The state derivative's acceleration part:
    /// `q̈ = M⁻¹ (τ − τ_d − N(q, q̇))`, with Coulomb friction (if
    /// `opts.friction` is `Full`) by [`Self::coulomb`].
    #[inline]
    pub fn acceleration(
        &self,
        arm: &Arm,
        opts: &DynamicsOptions,
        q: &JointVector,
        qd: &JointVector,
        net_tau: &JointVector,
    ) -> JointVector {
        let smooth = DynamicsOptions {
            friction: match opts.friction {
                Friction::Full => Friction::Viscous,
                other => other,
            },
            ..*opts
        };
        let (m, mut n) = arm.inertia_and_nonlinear(q, qd, &smooth);
        if opts.friction == Friction::Full {
            for j in 0..n.len() {
                n[j] += self.coulomb.torque(arm.joint_coulomb(j), qd[j]);
            }
        }
        m.solve_spd(&(net_tau - n))
    }

    /// Advances `state` by `period` seconds under motor torque `tau` and a
    /// disturbance torque `tau_disturbance` (acting against the motors:
    /// the arm sees `tau − tau_disturbance`), both held constant. Does
    /// nothing for a non-positive period. Allocation-free.
    #[allow(clippy::too_many_arguments)]
    pub fn advance(
        &mut self,
        arm: &Arm,
        opts: &DynamicsOptions,
        state: &mut JointState,
        tau: &JointVector,
        tau_disturbance: &JointVector,
        period: f64,
    ) {
        let steps = self.steps_for(period);
        if steps == 0 {
            return;
        }
        let h = period / steps as f64;
        let net = tau - tau_disturbance;
        let (mut q, mut qd) = (state.q, state.qd);
        for _ in 0..steps {
            let a1 = self.acceleration(arm, opts, &q, &qd, &net);
            let v1 = qd;
            let v2 = qd + a1 * (0.5 * h);
            let a2 = self.acceleration(arm, opts, &(q + v1 * (0.5 * h)), &v2, &net);
            let v3 = qd + a2 * (0.5 * h);
            let a3 = self.acceleration(arm, opts, &(q + v2 * (0.5 * h)), &v3, &net);
            let v4 = qd + a3 * h;
            let a4 = self.acceleration(arm, opts, &(q + v3 * h), &v4, &net);
            q += (v1 + (v2 + v3) * 2.0 + v4) * (h / 6.0);
            qd += (a1 + (a2 + a3) * 2.0 + a4) * (h / 6.0);
        }
        state.q = q;
        state.qd = qd;
    }
}
