//! The simulated arm: the nonlinear PUMA 560 integrated with RK4 sub-steps
//! inside each control period under a held torque, with the plant's own
//! friction law ([`super::friction`]), an optional command delay and
//! actuator torque noise; the disturbance torque, the actuator saturation,
//! and the joint sensors (Gaussian noise and encoder quantisation from a
//! seeded ChaCha8 generator).

use std::collections::VecDeque;

use nalgebra::{Matrix6, Vector6};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use super::friction::{static_levels, LuGre, PlantFriction};
use crate::config::{DisturbanceConfig, DisturbanceKind, NoiseConfig};
use crate::robot::dynamics::solve_spd;
use crate::robot::{DynamicsOptions, Friction, JointState, SerialArm};

/// Most velocity-reversal events located inside one RK4 sub-step of a
/// stick-slip plant; past it the sub-step is accepted as integrated (a bound
/// against Zeno sequences, never reached on the shipped runs).
const MAX_EVENTS_PER_SUBSTEP: usize = 16;

/// Most LuGre sub-divisions of one RK4 sub-step.
const MAX_LUGRE_SPLIT: usize = 256;

/// The "true" arm of a simulation.
#[derive(Clone, Debug)]
pub struct Plant {
    arm: SerialArm,
    /// M and the smooth part of N: viscous (or no) friction, armature,
    /// gravity; Coulomb is the law's.
    smooth: DynamicsOptions,
    /// The Coulomb law, when the plant's friction is full.
    coulomb: Option<PlantFriction>,
    /// Largest RK4 step [s].
    substep: f64,
    state: JointState,
    /// LuGre bristle deflections [rad] (zero for the other laws).
    bristle: Vector6<f64>,
    /// Largest presliding frequency of a LuGre plant [rad/s].
    lugre_omega: f64,
    delay: Option<CommandDelay>,
    torque_noise: Option<TorqueNoise>,
}

/// Commands on their way to the actuators.
#[derive(Clone, Debug)]
struct CommandDelay {
    delay: f64,
    /// The plant's time [s].
    now: f64,
    /// The torque acting now.
    acting: Vector6<f64>,
    /// Commands not yet acting, with the time they take effect; sized at
    /// construction for the delay, so pushing never allocates.
    pending: VecDeque<(f64, Vector6<f64>)>,
}

#[derive(Clone, Debug)]
struct TorqueNoise {
    rng: ChaCha8Rng,
    std: Vector6<f64>,
}

/// The stream of the torque noise: the position noise's seed mixed with a
/// constant, so that the two streams are independent.
const TORQUE_NOISE_STREAM: u64 = 0x746f_7271_7565_6e73;

impl Plant {
    /// The arm `arm` with `friction` (Coulomb by `coulomb` when `friction`
    /// is `Full`), armature and gravity, at rest at `q0`, integrated with
    /// RK4 steps of at most `plant_step` seconds.
    pub fn new(
        arm: SerialArm,
        friction: Friction,
        coulomb: impl Into<PlantFriction>,
        plant_step: f64,
        q0: Vector6<f64>,
    ) -> Self {
        let coulomb = coulomb.into();
        let lugre_omega = match &coulomb {
            PlantFriction::LuGre(l) => {
                let m = arm.inertia(&q0, true);
                (0..6)
                    .map(|j| (l.sigma0[j] / m[(j, j)]).sqrt())
                    .fold(0.0, f64::max)
            }
            _ => 0.0,
        };
        Plant {
            arm,
            smooth: DynamicsOptions {
                friction: match friction {
                    Friction::Full => Friction::Viscous,
                    other => other,
                },
                armature: true,
                gravity: true,
            },
            coulomb: (friction == Friction::Full).then_some(coulomb),
            substep: plant_step,
            state: JointState {
                q: q0,
                qd: Vector6::zeros(),
            },
            bristle: Vector6::zeros(),
            lugre_omega,
            delay: None,
            torque_noise: None,
        }
    }

    /// The same plant with each command taking effect `delay` seconds after
    /// its sample (the previous one acting until then; before the first,
    /// the arm's gravity load at rest). `h` is the sample period, which
    /// sizes the queue. A delay of 0 changes nothing.
    pub fn with_input_delay(mut self, delay: f64, h: f64) -> Self {
        if delay > 0.0 {
            let capacity = (delay / h).ceil() as usize + 2;
            self.delay = Some(CommandDelay {
                delay,
                now: 0.0,
                acting: self.arm.gravity_load(&self.state.q),
                pending: VecDeque::with_capacity(capacity),
            });
        }
        self
    }

    /// The same plant with Gaussian actuator noise of standard deviation
    /// `std` [N·m] added to each command (drawn per command and held). All
    /// zeros changes nothing.
    pub fn with_torque_noise(mut self, std: [f64; 6], seed: u64) -> Self {
        if std.iter().any(|&s| s > 0.0) {
            self.torque_noise = Some(TorqueNoise {
                rng: ChaCha8Rng::seed_from_u64(seed ^ TORQUE_NOISE_STREAM),
                std: std.into(),
            });
        }
        self
    }

    /// Joint angles and velocities now.
    pub fn state(&self) -> &JointState {
        &self.state
    }

    /// The LuGre bristle deflections [rad] (zeros for the other laws).
    pub fn bristle(&self) -> &Vector6<f64> {
        &self.bristle
    }

    /// The arm being simulated.
    pub fn arm(&self) -> &SerialArm {
        &self.arm
    }

    /// RK4 sub-steps per period of length `period`.
    pub fn substeps(&self, period: f64) -> usize {
        steps_for(self.substep, period)
    }

    /// Stops the arm dead at `q` (a brake).
    pub fn halt_at(&mut self, q: &Vector6<f64>) {
        self.state.q = *q;
        self.state.qd = Vector6::zeros();
        self.bristle = Vector6::zeros();
    }

    /// The Coulomb torque of the plant's law at rate `qd` for the joints a
    /// static law covers, for a holding law that compensates the plant's
    /// friction (zero for stick-slip and LuGre, whose friction at rest holds
    /// the arm by itself).
    pub fn static_coulomb(&self, qd: &Vector6<f64>) -> Vector6<f64> {
        match &self.coulomb {
            Some(PlantFriction::Static(c)) => {
                Vector6::from_fn(|j, _| c.torque(self.arm.links[j].joint_coulomb(), qd[j]))
            }
            _ => Vector6::zeros(),
        }
    }

    /// Advances by `period` under motor torque `tau` and disturbance
    /// `tau_d` (M q̈ + N + τ_d = τ, Eq. 1), both held (with the command delay
    /// and the torque noise when set). Allocation-free.
    pub fn advance(&mut self, tau: &Vector6<f64>, tau_d: &Vector6<f64>, period: f64) {
        let mut command = *tau;
        if let Some(noise) = &mut self.torque_noise {
            for j in 0..6 {
                let n: f64 = noise.rng.sample(StandardNormal);
                command[j] += noise.std[j] * n;
            }
        }
        let Some(mut delay) = self.delay.take() else {
            self.integrate(&(command - tau_d), period);
            return;
        };
        let end = delay.now + period;
        // Times within this of a boundary are the boundary (delays that are
        // whole periods must not leave sliver segments from rounding).
        let eps = 1e-9 * period;
        delay.pending.push_back((delay.now + delay.delay, command));
        let mut now = delay.now;
        loop {
            while let Some(&(at, c)) = delay.pending.front() {
                if at <= now + eps {
                    delay.acting = c;
                    delay.pending.pop_front();
                } else {
                    break;
                }
            }
            let next = match delay.pending.front() {
                Some(&(at, _)) if at < end - eps => at,
                _ => end,
            };
            self.integrate(&(delay.acting - tau_d), next - now);
            now = next;
            if next >= end {
                break;
            }
        }
        delay.now = end;
        self.delay = Some(delay);
    }

    /// Integrates `dt` seconds under the net torque `net` held.
    fn integrate(&mut self, net: &Vector6<f64>, dt: f64) {
        let steps = steps_for(self.substep, dt);
        if steps == 0 {
            return;
        }
        let h = dt / steps as f64;
        for _ in 0..steps {
            match self.coulomb {
                Some(PlantFriction::StickSlip { stiction_ratio }) => {
                    self.stick_slip_step(net, h, stiction_ratio)
                }
                Some(PlantFriction::LuGre(l)) => {
                    // RK4 is stable on a real eigenvalue −λ for hλ < 2.78;
                    // the bristle relaxes at σ0|q̇|/g plus the presliding
                    // mode. Split so that hλ ≤ 2, with a margin for the
                    // rate growing within the step.
                    let lambda = 1.5 * l.stiffness(&self.state.qd) + self.lugre_omega;
                    let split = ((h * lambda / 2.0).ceil() as usize).clamp(1, MAX_LUGRE_SPLIT);
                    for _ in 0..split {
                        self.lugre_step(net, h / split as f64, &l);
                    }
                }
                _ => self.static_step(net, h),
            }
        }
    }

    /// M(q) and the smooth part of N(q, q̇).
    #[inline]
    fn smooth_terms(&self, q: &Vector6<f64>, qd: &Vector6<f64>) -> (Matrix6<f64>, Vector6<f64>) {
        self.arm.inertia_and_nonlinear(q, qd, &self.smooth)
    }

    /// q̈ under a static law.
    #[inline]
    fn static_acceleration(
        &self,
        q: &Vector6<f64>,
        qd: &Vector6<f64>,
        net: &Vector6<f64>,
    ) -> Vector6<f64> {
        let (m, mut n) = self.smooth_terms(q, qd);
        if let Some(PlantFriction::Static(c)) = &self.coulomb {
            for j in 0..6 {
                n[j] += c.torque(self.arm.links[j].joint_coulomb(), qd[j]);
            }
        }
        solve_spd(m, net - n)
    }

    fn static_step(&mut self, net: &Vector6<f64>, h: f64) {
        let (q, qd) = (self.state.q, self.state.qd);
        let a1 = self.static_acceleration(&q, &qd, net);
        let v1 = qd;
        let v2 = qd + a1 * (0.5 * h);
        let a2 = self.static_acceleration(&(q + v1 * (0.5 * h)), &v2, net);
        let v3 = qd + a2 * (0.5 * h);
        let a3 = self.static_acceleration(&(q + v2 * (0.5 * h)), &v3, net);
        let v4 = qd + a3 * h;
        let a4 = self.static_acceleration(&(q + v3 * h), &v4, net);
        self.state.q = q + (v1 + (v2 + v3) * 2.0 + v4) * (h / 6.0);
        self.state.qd = qd + (a1 + (a2 + a3) * 2.0 + a4) * (h / 6.0);
    }

    /// (q̈, ż) of a LuGre plant.
    #[inline]
    fn lugre_derivative(
        &self,
        l: &LuGre,
        q: &Vector6<f64>,
        qd: &Vector6<f64>,
        z: &Vector6<f64>,
        net: &Vector6<f64>,
    ) -> (Vector6<f64>, Vector6<f64>) {
        let (m, mut n) = self.smooth_terms(q, qd);
        let mut zd = Vector6::zeros();
        for j in 0..6 {
            zd[j] = l.bristle_rate(j, qd[j], z[j]);
            n[j] += l.sigma0[j] * z[j] + l.sigma1[j] * zd[j];
        }
        (solve_spd(m, net - n), zd)
    }

    fn lugre_step(&mut self, net: &Vector6<f64>, h: f64, l: &LuGre) {
        let (q, qd, z) = (self.state.q, self.state.qd, self.bristle);
        let (a1, w1) = self.lugre_derivative(l, &q, &qd, &z, net);
        let v1 = qd;
        let v2 = qd + a1 * (0.5 * h);
        let (a2, w2) =
            self.lugre_derivative(l, &(q + v1 * (0.5 * h)), &v2, &(z + w1 * (0.5 * h)), net);
        let v3 = qd + a2 * (0.5 * h);
        let (a3, w3) =
            self.lugre_derivative(l, &(q + v2 * (0.5 * h)), &v3, &(z + w2 * (0.5 * h)), net);
        let v4 = qd + a3 * h;
        let (a4, w4) = self.lugre_derivative(l, &(q + v3 * h), &v4, &(z + w3 * h), net);
        self.state.q = q + (v1 + (v2 + v3) * 2.0 + v4) * (h / 6.0);
        self.state.qd = qd + (a1 + (a2 + a3) * 2.0 + a4) * (h / 6.0);
        self.bristle = z + (w1 + (w2 + w3) * 2.0 + w4) * (h / 6.0);
    }

    /// q̈ of a stick-slip plant with each sliding joint's friction frozen at
    /// the kinetic level of its direction (`dir` ±1) and the stuck joints
    /// (`dir` 0) held: q̈ = 0 there, the rest solved from the remaining rows.
    /// Also returns the friction torque that holds each stuck joint.
    #[inline]
    fn stick_slip_acceleration(
        &self,
        q: &Vector6<f64>,
        qd: &Vector6<f64>,
        net: &Vector6<f64>,
        dir: &[i8; 6],
    ) -> (Vector6<f64>, Vector6<f64>) {
        let (mut m, n) = self.smooth_terms(q, qd);
        let mut rhs = net - n;
        for j in 0..6 {
            let (p, neg) = self.arm.links[j].joint_coulomb();
            match dir[j] {
                1 => rhs[j] -= p,
                -1 => rhs[j] -= neg,
                _ => {}
            }
        }
        let full_m = m;
        for j in 0..6 {
            if dir[j] == 0 {
                for k in 0..6 {
                    m[(j, k)] = 0.0;
                    m[(k, j)] = 0.0;
                }
                m[(j, j)] = 1.0;
            }
        }
        let mut reduced = rhs;
        for j in 0..6 {
            if dir[j] == 0 {
                reduced[j] = 0.0;
            }
        }
        let qdd = solve_spd(m, reduced);
        let mut holding = Vector6::zeros();
        if dir.contains(&0) {
            let mq = full_m * qdd;
            for j in 0..6 {
                if dir[j] == 0 {
                    holding[j] = rhs[j] - mq[j];
                }
            }
        }
        (qdd, holding)
    }

    /// The joint directions for the state now: sliding joints by their
    /// rate; joints at rest stick while the torque that holds them is within
    /// the static level, and the most overloaded one breaks away (in the
    /// direction it is pushed) until the rest hold. `held` joints stay stuck.
    fn stick_slip_modes(
        &self,
        net: &Vector6<f64>,
        stiction_ratio: f64,
        held: &[bool; 6],
    ) -> [i8; 6] {
        let qd = &self.state.qd;
        let mut dir = [0i8; 6];
        for j in 0..6 {
            dir[j] = if held[j] {
                0
            } else if qd[j] > 0.0 {
                1
            } else if qd[j] < 0.0 {
                -1
            } else {
                0
            };
        }
        for _ in 0..6 {
            if !dir.contains(&0) {
                break;
            }
            let (_, holding) = self.stick_slip_acceleration(&self.state.q, qd, net, &dir);
            let mut worst: Option<(usize, f64)> = None;
            for j in 0..6 {
                if dir[j] != 0 || held[j] {
                    continue;
                }
                let (sp, sn) = static_levels(self.arm.links[j].joint_coulomb(), stiction_ratio);
                let f = holding[j];
                let limit = if f > 0.0 { sp } else { sn };
                let ratio = f.abs() / limit.max(f64::MIN_POSITIVE);
                if ratio > 1.0 && worst.is_none_or(|(_, r)| ratio > r) {
                    worst = Some((j, ratio));
                }
            }
            match worst {
                Some((j, _)) => dir[j] = if holding[j] > 0.0 { 1 } else { -1 },
                None => break,
            }
        }
        dir
    }

    /// One RK4 step of `h` with the friction modes frozen.
    fn stick_slip_rk4(
        &self,
        net: &Vector6<f64>,
        dir: &[i8; 6],
        h: f64,
    ) -> (Vector6<f64>, Vector6<f64>) {
        let (q, qd) = (self.state.q, self.state.qd);
        let acc =
            |q: &Vector6<f64>, qd: &Vector6<f64>| self.stick_slip_acceleration(q, qd, net, dir).0;
        let a1 = acc(&q, &qd);
        let v1 = qd;
        let v2 = qd + a1 * (0.5 * h);
        let a2 = acc(&(q + v1 * (0.5 * h)), &v2);
        let v3 = qd + a2 * (0.5 * h);
        let a3 = acc(&(q + v2 * (0.5 * h)), &v3);
        let v4 = qd + a3 * h;
        let a4 = acc(&(q + v3 * h), &v4);
        (
            q + (v1 + (v2 + v3) * 2.0 + v4) * (h / 6.0),
            qd + (a1 + (a2 + a3) * 2.0 + a4) * (h / 6.0),
        )
    }

    /// One sub-step of a stick-slip plant, with its velocity reversals
    /// located: integrate with the modes frozen; if a sliding joint's rate
    /// changed sign, step instead to the (linearly interpolated) crossing,
    /// set its rate to exactly 0, decide the modes again, and go on with the
    /// rest of the sub-step.
    fn stick_slip_step(&mut self, net: &Vector6<f64>, h: f64, stiction_ratio: f64) {
        let mut remaining = h;
        let mut held = [false; 6];
        for _ in 0..MAX_EVENTS_PER_SUBSTEP {
            let dir = self.stick_slip_modes(net, stiction_ratio, &held);
            let (q1, qd1) = self.stick_slip_rk4(net, &dir, remaining);
            let mut first: Option<(usize, f64)> = None;
            for j in 0..6 {
                if dir[j] != 0 && f64::from(dir[j]) * qd1[j] < 0.0 {
                    let v0 = self.state.qd[j];
                    let theta = v0 / (v0 - qd1[j]);
                    if first.is_none_or(|(_, t)| theta < t) {
                        first = Some((j, theta));
                    }
                }
            }
            let Some((j, theta)) = first else {
                self.state.q = q1;
                self.state.qd = qd1;
                return;
            };
            let dt = theta * remaining;
            if dt <= 1e-9 * h {
                // It reverses at once: a joint that broke away but is pulled
                // back by the others. It stays at rest for this sub-step.
                held[j] = true;
                self.state.qd[j] = 0.0;
                continue;
            }
            let (qe, mut qde) = self.stick_slip_rk4(net, &dir, dt);
            qde[j] = 0.0;
            self.state.q = qe;
            self.state.qd = qde;
            remaining -= dt;
        }
        // Too many events: finish the sub-step with the modes as they are.
        let dir = self.stick_slip_modes(net, stiction_ratio, &held);
        let (q1, qd1) = self.stick_slip_rk4(net, &dir, remaining);
        self.state.q = q1;
        self.state.qd = qd1;
    }
}

/// Number of equal RK4 sub-steps of at most `substep` for `period` (0 if
/// `period ≤ 0` or a value is not finite).
fn steps_for(substep: f64, period: f64) -> usize {
    crate::robot::Rk4Integrator::new(substep).steps_for(period)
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
