//! The simulated arm: the nonlinear PUMA 560 integrated with RK4 sub-steps
//! inside each control period under a held torque, the disturbance torque,
//! the actuator saturation, and the joint sensors (Gaussian noise and encoder
//! quantisation from a seeded ChaCha8 generator).

use nalgebra::Vector6;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use crate::config::{DisturbanceConfig, DisturbanceKind, NoiseConfig};
use crate::robot::{CoulombModel, DynamicsOptions, Friction, JointState, Rk4Integrator, SerialArm};

/// The "true" arm of a simulation.
#[derive(Clone, Debug)]
pub struct Plant {
    arm: SerialArm,
    options: DynamicsOptions,
    integrator: Rk4Integrator,
    state: JointState,
}

impl Plant {
    /// The arm `arm` with `friction` (Coulomb by `coulomb`), armature and
    /// gravity, at rest at `q0`, integrated with RK4 steps of at most
    /// `plant_step` seconds.
    pub fn new(
        arm: SerialArm,
        friction: Friction,
        coulomb: CoulombModel,
        plant_step: f64,
        q0: Vector6<f64>,
    ) -> Self {
        Plant {
            arm,
            options: DynamicsOptions {
                friction,
                armature: true,
                gravity: true,
            },
            integrator: Rk4Integrator {
                substep: plant_step,
                coulomb,
            },
            state: JointState {
                q: q0,
                qd: Vector6::zeros(),
            },
        }
    }

    /// Joint angles and velocities now.
    pub fn state(&self) -> &JointState {
        &self.state
    }

    /// RK4 sub-steps per period of length `period`.
    pub fn substeps(&self, period: f64) -> usize {
        self.integrator.steps_for(period)
    }

    /// Advances by `period` under motor torque `tau` and disturbance
    /// `tau_d` (M q̈ + N + τ_d = τ, Eq. 1), both held. Allocation-free.
    pub fn advance(&mut self, tau: &Vector6<f64>, tau_d: &Vector6<f64>, period: f64) {
        self.integrator.advance(
            &self.arm,
            &self.options,
            &mut self.state,
            tau,
            tau_d,
            period,
        );
    }
}

/// The disturbance torque τ_d(t), held over each period from its start.
#[derive(Clone, Debug, PartialEq)]
pub struct Disturbance {
    torque: Vector6<f64>,
    start: f64,
}

impl Disturbance {
    /// From the configuration: none → 0, constant → from t = 0, step → from
    /// `start` (applied from the first sample at or after it).
    pub fn new(c: &DisturbanceConfig) -> Self {
        match c.kind {
            DisturbanceKind::None => Disturbance {
                torque: Vector6::zeros(),
                start: 0.0,
            },
            DisturbanceKind::Constant => Disturbance {
                torque: c.torque.into(),
                start: 0.0,
            },
            DisturbanceKind::Step => Disturbance {
                torque: c.torque.into(),
                start: c.start,
            },
        }
    }

    /// τ_d over the period starting at t.
    pub fn at(&self, t: f64) -> Vector6<f64> {
        if t >= self.start {
            self.torque
        } else {
            Vector6::zeros()
        }
    }
}

/// Clips τ to ±limit per joint; bit j of the returned mask is set when
/// joint j was clipped.
pub fn saturate(tau: &Vector6<f64>, limit: &Vector6<f64>) -> (Vector6<f64>, u8) {
    let mut out = *tau;
    let mut mask = 0u8;
    for j in 0..6 {
        if tau[j] > limit[j] {
            out[j] = limit[j];
            mask |= 1 << j;
        } else if tau[j] < -limit[j] {
            out[j] = -limit[j];
            mask |= 1 << j;
        }
    }
    (out, mask)
}

/// The joint-angle sensors: q + σ·n (n standard normal, drawn from a
/// ChaCha8 stream seeded by `noise.seed`), then rounded to a multiple of the
/// encoder resolution when it is > 0.
#[derive(Clone, Debug)]
pub struct JointSensor {
    rng: ChaCha8Rng,
    std: Vector6<f64>,
    resolution: Vector6<f64>,
    noisy: bool,
}

impl JointSensor {
    /// From the configuration.
    pub fn new(c: &NoiseConfig) -> Self {
        JointSensor {
            rng: ChaCha8Rng::seed_from_u64(c.seed),
            std: c.position_std.into(),
            resolution: c.encoder_resolution.into(),
            noisy: c.position_std.iter().any(|&s| s > 0.0),
        }
    }

    /// The measurement of the true angles q.
    pub fn measure(&mut self, q: &Vector6<f64>) -> Vector6<f64> {
        let mut y = *q;
        if self.noisy {
            for j in 0..6 {
                // Six draws per sample whatever the σ, so the stream of a
                // joint does not depend on the others' settings.
                let n: f64 = self.rng.sample(StandardNormal);
                y[j] += self.std[j] * n;
            }
        }
        for j in 0..6 {
            let r = self.resolution[j];
            if r > 0.0 {
                y[j] = (y[j] / r).round() * r;
            }
        }
        y
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::{puma560, QZ};

    #[test]
    fn holding_gravity_keeps_the_arm_still() {
        let arm = puma560();
        let q0 = Vector6::new(0.1, 0.5, -0.7, 0.2, 0.3, 0.0);
        let mut plant = Plant::new(arm, Friction::Full, CoulombModel::DEFAULT, 1e-3, q0);
        let g = arm.gravity_load(&q0);
        for _ in 0..100 {
            plant.advance(&g, &Vector6::zeros(), 0.01);
        }
        assert!((plant.state().q - q0).amax() < 1e-12);
        assert!(plant.state().qd.amax() < 1e-12);
    }

    #[test]
    fn a_disturbance_acts_against_the_motors() {
        // τ = g + τ_d: the disturbance cancels the extra torque exactly.
        let arm = puma560();
        let q0 = Vector6::from(QZ);
        let td = Vector6::new(5.0, -3.0, 2.0, 0.5, -0.5, 0.2);
        let mut plant = Plant::new(arm, Friction::Full, CoulombModel::DEFAULT, 1e-3, q0);
        plant.advance(&(arm.gravity_load(&q0) + td), &td, 0.5);
        assert!((plant.state().q - q0).amax() < 1e-12);
        let d = Disturbance::new(&DisturbanceConfig {
            kind: DisturbanceKind::Step,
            torque: td.into(),
            start: 1.0,
        });
        assert_eq!(d.at(0.99), Vector6::zeros());
        assert_eq!(d.at(1.0), td);
    }

    #[test]
    fn the_plant_step_converges_at_fourth_order() {
        // One second of a torque-driven motion with the default 1 ms step
        // against 0.1 ms: RK4 with error ∝ step⁴ agrees to well under a
        // microradian, which justifies the default plant step.
        let arm = puma560();
        let q0 = Vector6::from(QZ);
        let tau = arm.gravity_load(&q0) + Vector6::new(20.0, 30.0, 10.0, 2.0, 2.0, 1.0);
        let mut fine = Plant::new(arm, Friction::Viscous, CoulombModel::DEFAULT, 1e-4, q0);
        let mut coarse = Plant::new(arm, Friction::Viscous, CoulombModel::DEFAULT, 1e-3, q0);
        for _ in 0..100 {
            fine.advance(&tau, &Vector6::zeros(), 0.01);
            coarse.advance(&tau, &Vector6::zeros(), 0.01);
        }
        let d = (fine.state().q - coarse.state().q).amax();
        assert!(d < 1e-6, "{d}");
        assert!(fine.state().q.amax() > 0.1, "the arm did move");
    }

    #[test]
    fn saturation_clips_and_flags_each_joint() {
        let lim = Vector6::from_element(10.0);
        let (t, m) = saturate(&Vector6::new(11.0, -12.0, 3.0, 10.0, -10.0, 0.0), &lim);
        assert_eq!(t, Vector6::new(10.0, -10.0, 3.0, 10.0, -10.0, 0.0));
        assert_eq!(m, 0b11);
    }

    #[test]
    fn sensors_are_seeded_and_quantised() {
        let c = NoiseConfig {
            seed: 42,
            position_std: [1e-3; 6],
            encoder_resolution: [1e-4; 6],
        };
        let q = Vector6::from_element(0.3);
        let mut a = JointSensor::new(&c);
        let mut b = JointSensor::new(&c);
        let ya: Vec<_> = (0..100).map(|_| a.measure(&q)).collect();
        let yb: Vec<_> = (0..100).map(|_| b.measure(&q)).collect();
        assert_eq!(ya, yb, "same seed, same stream");
        for y in &ya {
            for j in 0..6 {
                let counts = y[j] / 1e-4;
                assert!((counts - counts.round()).abs() < 1e-6);
            }
        }
        // The sample standard deviation of 600 draws is within 20 % of σ.
        let n = 600.0;
        let var: f64 = ya
            .iter()
            .flat_map(|y| y.iter().map(|v| (v - 0.3).powi(2)))
            .sum::<f64>()
            / n;
        assert!((var.sqrt() - 1e-3).abs() < 2e-4, "{}", var.sqrt());
        let mut c2 = c.clone();
        c2.seed = 43;
        let mut d = JointSensor::new(&c2);
        assert_ne!(d.measure(&q), ya[0]);
        let mut clean = JointSensor::new(&NoiseConfig::default());
        assert_eq!(clean.measure(&q), q);
    }
}
