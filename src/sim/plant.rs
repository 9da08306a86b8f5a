//! The simulated arm: the nonlinear PUMA 560 integrated with RK4 sub-steps
//! inside each control period under a held torque, with the plant's own
//! friction law ([`super::friction`]), an optional command delay and
//! actuator torque noise; the disturbance torque, the actuator saturation,
//! and the joint sensors (Gaussian noise and encoder quantisation from a
//! seeded ChaCha8 generator).

use std::collections::VecDeque;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use super::friction::{static_levels, LuGre, PlantFriction};
use crate::config::{DisturbanceConfig, DisturbanceKind, NoiseConfig};
use crate::robot::{
    Arm, DynamicsOptions, Friction, JointMatrix, JointState, JointVector, MAX_JOINTS,
};

/// Most velocity-reversal events located inside one RK4 sub-step of a
/// stick-slip plant; past it the rest of the sub-step is integrated with
/// the friction modes frozen as they are (a bound against Zeno sequences),
/// and counted ([`PlantEvents::stick_slip_fallbacks`]).
const MAX_EVENTS_PER_SUBSTEP: usize = 16;

/// Most LuGre sub-divisions of one RK4 sub-step; a sub-step that would
/// need more is integrated with this many, and counted
/// ([`PlantEvents::lugre_split_capped`]).
const MAX_LUGRE_SPLIT: usize = 256;

/// What the plant's integration had to approximate over a run (all zero on
/// the shipped runs; `summary.json` reports them).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PlantEvents {
    /// Stick-slip sub-steps that met more than [`MAX_EVENTS_PER_SUBSTEP`]
    /// velocity reversals and finished with the friction modes frozen.
    pub stick_slip_fallbacks: u64,
    /// LuGre sub-steps whose stability split (h·λ ≤ 2) asked for more than
    /// [`MAX_LUGRE_SPLIT`] divisions and got that many.
    pub lugre_split_capped: u64,
}

/// The "true" arm of a simulation.
#[derive(Clone, Debug)]
pub struct Plant {
    arm: Arm,
    /// M and the smooth part of N: viscous (or no) friction, armature,
    /// gravity; Coulomb is the law's.
    smooth: DynamicsOptions,
    /// The Coulomb law, when the plant's friction is full.
    coulomb: Option<PlantFriction>,
    /// Largest RK4 step [s].
    substep: f64,
    state: JointState,
    /// LuGre bristle deflections [rad] (zero for the other laws).
    bristle: JointVector,
    /// Largest presliding frequency of a LuGre plant [rad/s].
    lugre_omega: f64,
    delay: Option<CommandDelay>,
    torque_noise: Option<TorqueNoise>,
    /// The integration's approximations so far.
    events: PlantEvents,
    /// [`MAX_EVENTS_PER_SUBSTEP`] (a field so that tests can lower it).
    max_events: usize,
    /// A constant torque the joints need beyond their dynamics.
    torque_offset: Option<JointVector>,
}

/// Commands on their way to the actuators.
#[derive(Clone, Debug)]
struct CommandDelay {
    delay: f64,
    /// The plant's time [s].
    now: f64,
    /// The torque acting now.
    acting: JointVector,
    /// Commands not yet acting, with the time they take effect; sized at
    /// construction for the delay, so pushing never allocates.
    pending: VecDeque<(f64, JointVector)>,
}

#[derive(Clone, Debug)]
struct TorqueNoise {
    rng: ChaCha8Rng,
    std: JointVector,
}

/// The stream of the torque noise: the position noise's seed mixed with a
/// constant, so that the two streams are independent.
const TORQUE_NOISE_STREAM: u64 = 0x746f_7271_7565_6e73;

impl Plant {
    /// The arm `arm` with `friction` (Coulomb by `coulomb` when `friction`
    /// is `Full`), armature and gravity, at rest at `q0`, integrated with
    /// RK4 steps of at most `plant_step` seconds.
    pub fn new(
        arm: Arm,
        friction: Friction,
        coulomb: impl Into<PlantFriction>,
        plant_step: f64,
        q0: JointVector,
    ) -> Self {
        let coulomb = coulomb.into();
        let lugre_omega = match &coulomb {
            PlantFriction::LuGre(l) => lugre_frequency(&arm, &q0, l),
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
                qd: JointVector::zeros(q0.len()),
            },
            bristle: JointVector::zeros(q0.len()),
            lugre_omega,
            delay: None,
            torque_noise: None,
            events: PlantEvents::default(),
            max_events: MAX_EVENTS_PER_SUBSTEP,
            torque_offset: None,
        }
    }

    /// What the integration had to approximate so far.
    pub fn events(&self) -> PlantEvents {
        self.events
    }

    /// The same plant needing a constant `offset` beyond its dynamics
    /// (M q̈ + N + offset = τ: a motor's torque offset, which identification
    /// finds as its `off` parameter). All zeros changes nothing.
    pub fn with_torque_offset(mut self, offset: &[f64]) -> Self {
        if offset.iter().any(|&o| o != 0.0) {
            self.torque_offset = Some(offset.into());
        }
        self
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
    pub fn with_torque_noise(mut self, std: &[f64], seed: u64) -> Self {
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
    pub fn bristle(&self) -> &JointVector {
        &self.bristle
    }

    /// The arm being simulated.
    pub fn arm(&self) -> &Arm {
        &self.arm
    }

    /// RK4 sub-steps per period of length `period`.
    pub fn substeps(&self, period: f64) -> usize {
        steps_for(self.substep, period)
    }

    /// Stops the arm dead at `q` (a brake).
    pub fn halt_at(&mut self, q: &JointVector) {
        self.state.q = *q;
        self.state.qd = JointVector::zeros(q.len());
        self.bristle = JointVector::zeros(q.len());
    }

    /// The Coulomb torque of the plant's law at rate `qd` for the joints a
    /// static law covers, for a holding law that compensates the plant's
    /// friction (zero for stick-slip and LuGre, whose friction at rest holds
    /// the arm by itself).
    pub fn static_coulomb(&self, qd: &JointVector) -> JointVector {
        match &self.coulomb {
            Some(PlantFriction::Static(c)) => {
                JointVector::from_fn(qd.len(), |j| c.torque(self.arm.joint_coulomb(j), qd[j]))
            }
            _ => JointVector::zeros(qd.len()),
        }
    }

    /// Advances by `period` under motor torque `tau` and disturbance
    /// `tau_d` (M q̈ + N + τ_d = τ, Eq. 1), both held (with the command delay
    /// and the torque noise when set). Allocation-free.
    pub fn advance(&mut self, tau: &JointVector, tau_d: &JointVector, period: f64) {
        let mut command = *tau;
        if let Some(offset) = &self.torque_offset {
            command -= *offset;
        }
        if let Some(noise) = &mut self.torque_noise {
            for j in 0..command.len() {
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
    fn integrate(&mut self, net: &JointVector, dt: f64) {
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
                    let wanted = (h * lambda / 2.0).ceil();
                    if wanted > MAX_LUGRE_SPLIT as f64 {
                        self.events.lugre_split_capped += 1;
                    }
                    let split = (wanted as usize).clamp(1, MAX_LUGRE_SPLIT);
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
    fn smooth_terms(&self, q: &JointVector, qd: &JointVector) -> (JointMatrix, JointVector) {
        self.arm.inertia_and_nonlinear(q, qd, &self.smooth)
    }

    /// q̈ under a static law.
    #[inline]
    fn static_acceleration(
        &self,
        q: &JointVector,
        qd: &JointVector,
        net: &JointVector,
    ) -> JointVector {
        let (m, mut n) = self.smooth_terms(q, qd);
        if let Some(PlantFriction::Static(c)) = &self.coulomb {
            for j in 0..n.len() {
                n[j] += c.torque(self.arm.joint_coulomb(j), qd[j]);
            }
        }
        m.solve_spd(&(net - n))
    }

    fn static_step(&mut self, net: &JointVector, h: f64) {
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
        q: &JointVector,
        qd: &JointVector,
        z: &JointVector,
        net: &JointVector,
    ) -> (JointVector, JointVector) {
        let (m, mut n) = self.smooth_terms(q, qd);
        let mut zd = JointVector::zeros(qd.len());
        for j in 0..qd.len() {
            zd[j] = l.bristle_rate(j, qd[j], z[j]);
            n[j] += l.sigma0[j] * z[j] + l.sigma1[j] * zd[j];
        }
        (m.solve_spd(&(net - n)), zd)
    }

    fn lugre_step(&mut self, net: &JointVector, h: f64, l: &LuGre) {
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
        q: &JointVector,
        qd: &JointVector,
        net: &JointVector,
        dir: &[i8; MAX_JOINTS],
    ) -> (JointVector, JointVector) {
        let (mut m, n) = self.smooth_terms(q, qd);
        let mut rhs = net - n;
        let n = q.len();
        for j in 0..n {
            let (p, neg) = self.arm.joint_coulomb(j);
            match dir[j] {
                1 => rhs[j] -= p,
                -1 => rhs[j] -= neg,
                _ => {}
            }
        }
        let full_m = m;
        for j in 0..n {
            if dir[j] == 0 {
                for k in 0..n {
                    m[(j, k)] = 0.0;
                    m[(k, j)] = 0.0;
                }
                m[(j, j)] = 1.0;
            }
        }
        let mut reduced = rhs;
        for j in 0..n {
            if dir[j] == 0 {
                reduced[j] = 0.0;
            }
        }
        let qdd = m.solve_spd(&reduced);
        let mut holding = JointVector::zeros(n);
        if dir[..n].contains(&0) {
            let mq = full_m.mul_vec(&qdd);
            for j in 0..n {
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
        net: &JointVector,
        stiction_ratio: f64,
        held: &[bool; MAX_JOINTS],
    ) -> [i8; MAX_JOINTS] {
        let qd = &self.state.qd;
        let n = qd.len();
        let mut dir = [0i8; MAX_JOINTS];
        for j in 0..n {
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
        for _ in 0..n {
            if !dir[..n].contains(&0) {
                break;
            }
            let (_, holding) = self.stick_slip_acceleration(&self.state.q, qd, net, &dir);
            let mut worst: Option<(usize, f64)> = None;
            for j in 0..n {
                if dir[j] != 0 || held[j] {
                    continue;
                }
                let (sp, sn) = static_levels(self.arm.joint_coulomb(j), stiction_ratio);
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
        net: &JointVector,
        dir: &[i8; MAX_JOINTS],
        h: f64,
    ) -> (JointVector, JointVector) {
        let (q, qd) = (self.state.q, self.state.qd);
        let acc =
            |q: &JointVector, qd: &JointVector| self.stick_slip_acceleration(q, qd, net, dir).0;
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
    fn stick_slip_step(&mut self, net: &JointVector, h: f64, stiction_ratio: f64) {
        let mut remaining = h;
        let mut held = [false; MAX_JOINTS];
        for _ in 0..self.max_events {
            let dir = self.stick_slip_modes(net, stiction_ratio, &held);
            let (q1, qd1) = self.stick_slip_rk4(net, &dir, remaining);
            let mut first: Option<(usize, f64)> = None;
            for j in 0..qd1.len() {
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
        self.events.stick_slip_fallbacks += 1;
        let dir = self.stick_slip_modes(net, stiction_ratio, &held);
        let (q1, qd1) = self.stick_slip_rk4(net, &dir, remaining);
        self.state.q = q1;
        self.state.qd = qd1;
    }
}

/// The largest presliding frequency of a LuGre plant at `q0`, √(σ0_j
/// (M⁻¹)_jj) over the joints j [rad/s]: joint j's bristle spring against
/// the inertia it sees with the other joints free, (M⁻¹)_jj ≥ 1/M_jj (the
/// frequency with the others held, which it bounds from above).
fn lugre_frequency(arm: &Arm, q0: &JointVector, l: &LuGre) -> f64 {
    let m = arm.inertia(q0, true);
    let n = q0.len();
    (0..n)
        .map(|j| {
            let mut e = JointVector::zeros(n);
            e[j] = 1.0;
            let minv_jj = m.solve_spd(&e)[j];
            (l.sigma0[j] * minv_jj).sqrt()
        })
        .fold(0.0, f64::max)
}

/// Number of equal RK4 sub-steps of at most `substep` for `period` (0 if
/// `period ≤ 0` or a value is not finite).
fn steps_for(substep: f64, period: f64) -> usize {
    crate::robot::Rk4Integrator::new(substep).steps_for(period)
}

/// The disturbance torque τ_d(t), held over each period from its start.
#[derive(Clone, Debug, PartialEq)]
pub struct Disturbance {
    torque: JointVector,
    start: f64,
}

impl Disturbance {
    /// From the configuration, for `n` joints: none → 0, constant → from
    /// t = 0, step → from `start` (applied from the first sample at or after
    /// it). The configured torque has n entries (the configuration checks).
    pub fn new(c: &DisturbanceConfig, n: usize) -> Self {
        match c.kind {
            DisturbanceKind::None => Disturbance {
                torque: JointVector::zeros(n),
                start: 0.0,
            },
            DisturbanceKind::Constant => Disturbance {
                torque: c.torque,
                start: 0.0,
            },
            DisturbanceKind::Step => Disturbance {
                torque: c.torque,
                start: c.start,
            },
        }
    }

    /// τ_d over the period starting at t.
    pub fn at(&self, t: f64) -> JointVector {
        if t >= self.start {
            self.torque
        } else {
            JointVector::zeros(self.torque.len())
        }
    }
}

/// Clips τ to ±limit per joint; bit j of the returned mask is set when
/// joint j was clipped.
pub fn saturate(tau: &JointVector, limit: &JointVector) -> (JointVector, u16) {
    let mut out = *tau;
    let mut mask = 0u16;
    for j in 0..tau.len() {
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
    std: JointVector,
    resolution: JointVector,
    noisy: bool,
}

impl JointSensor {
    /// From the configuration.
    pub fn new(c: &NoiseConfig) -> Self {
        JointSensor {
            rng: ChaCha8Rng::seed_from_u64(c.seed),
            std: c.position_std,
            resolution: c.encoder_resolution,
            noisy: c.position_std.iter().any(|&s| s > 0.0),
        }
    }

    /// The measurement of the true angles q.
    pub fn measure(&mut self, q: &JointVector) -> JointVector {
        let mut y = *q;
        if self.noisy {
            for j in 0..y.len() {
                // One draw per joint and sample whatever the σ, so the
                // stream of a joint does not depend on the others' settings.
                let n: f64 = self.rng.sample(StandardNormal);
                y[j] += self.std[j] * n;
            }
        }
        for j in 0..y.len() {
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
    use crate::robot::JointVector;
    use crate::robot::{CoulombModel, QZ};

    #[test]
    fn holding_gravity_keeps_the_arm_still() {
        let arm = crate::robot::Arm::puma560();
        let q0 = JointVector::from([0.1, 0.5, -0.7, 0.2, 0.3, 0.0]);
        let mut plant = Plant::new(arm.clone(), Friction::Full, CoulombModel::DEFAULT, 1e-3, q0);
        let g = arm.gravity_load(&q0);
        for _ in 0..100 {
            plant.advance(&g, &JointVector::zeros(6), 0.01);
        }
        assert!((plant.state().q - q0).amax() < 1e-12);
        assert!(plant.state().qd.amax() < 1e-12);
    }

    #[test]
    fn a_disturbance_acts_against_the_motors() {
        // τ = g + τ_d: the disturbance cancels the extra torque exactly.
        let arm = crate::robot::Arm::puma560();
        let q0 = JointVector::from(QZ);
        let td = JointVector::from([5.0, -3.0, 2.0, 0.5, -0.5, 0.2]);
        let mut plant = Plant::new(arm.clone(), Friction::Full, CoulombModel::DEFAULT, 1e-3, q0);
        plant.advance(&(arm.gravity_load(&q0) + td), &td, 0.5);
        assert!((plant.state().q - q0).amax() < 1e-12);
        let d = Disturbance::new(
            &DisturbanceConfig {
                kind: DisturbanceKind::Step,
                torque: td,
                start: 1.0,
            },
            6,
        );
        assert_eq!(d.at(0.99), JointVector::zeros(6));
        assert_eq!(d.at(1.0), td);
    }

    #[test]
    fn the_plant_step_converges_at_fourth_order() {
        // Issue 29: measured, not assumed. A torque-driven motion from rest
        // (0.2 s, smooth: viscous friction only) at steps h and h/2 against
        // h/64: RK4's global error ∝ h⁴, so halving the step divides it by
        // 2⁴ = 16, within 20 % (the h⁵ term and the reference's own error,
        // 64⁴ times smaller, move it by a few %).
        let arm = crate::robot::Arm::puma560();
        let q0 = JointVector::from(QZ);
        let tau = arm.gravity_load(&q0) + JointVector::from([20.0, 30.0, 10.0, 2.0, 2.0, 1.0]);
        let run = |step: f64| {
            let mut p = Plant::new(
                arm.clone(),
                Friction::Viscous,
                CoulombModel::DEFAULT,
                step,
                q0,
            );
            p.advance(&tau, &JointVector::zeros(6), 0.2);
            p.state().q
        };
        let coarsest = 0.02;
        let reference = run(coarsest / 64.0);
        let error = |h: f64| (run(h) - reference).amax();
        for h in [coarsest, coarsest / 2.0] {
            let (e1, e2) = (error(h), error(h / 2.0));
            let ratio = e1 / e2;
            assert!(
                (ratio - 16.0).abs() <= 0.2 * 16.0,
                "h = {h}: errors {e1:.3e} and {e2:.3e}, ratio {ratio:.2}"
            );
            // Well above rounding, so the ratio is the method's.
            assert!(e2 > 1e-11, "{e2}");
        }
        // The default 1 ms step is then within a microradian over 1 s.
        let mut fine = Plant::new(
            arm.clone(),
            Friction::Viscous,
            CoulombModel::DEFAULT,
            1e-4,
            q0,
        );
        let mut coarse = Plant::new(
            arm.clone(),
            Friction::Viscous,
            CoulombModel::DEFAULT,
            1e-3,
            q0,
        );
        for _ in 0..100 {
            fine.advance(&tau, &JointVector::zeros(6), 0.01);
            coarse.advance(&tau, &JointVector::zeros(6), 0.01);
        }
        let d = (fine.state().q - coarse.state().q).amax();
        assert!(d < 1e-6, "{d}");
        assert!(fine.state().q.amax() > 0.1, "the arm did move");
    }

    #[test]
    fn saturation_clips_and_flags_each_joint() {
        let lim = JointVector::repeat(6, 10.0);
        let (t, m) = saturate(
            &JointVector::from([11.0, -12.0, 3.0, 10.0, -10.0, 0.0]),
            &lim,
        );
        assert_eq!(t, JointVector::from([10.0, -10.0, 3.0, 10.0, -10.0, 0.0]));
        assert_eq!(m, 0b11);
    }

    #[test]
    fn sensors_are_seeded_and_quantised() {
        let c = NoiseConfig {
            seed: 42,
            position_std: JointVector::from([1e-3; 6]),
            encoder_resolution: JointVector::from([1e-4; 6]),
        };
        let q = JointVector::repeat(6, 0.3);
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

    fn laws() -> Vec<(&'static str, PlantFriction)> {
        laws_for(&crate::robot::Arm::puma560(), &JointVector::from(QZ))
    }

    /// Every law, LuGre scaled to `arm` at `q0`.
    fn laws_for(arm: &Arm, q0: &JointVector) -> Vec<(&'static str, PlantFriction)> {
        vec![
            ("ramp", CoulombModel::DEFAULT.into()),
            (
                "tanh",
                CoulombModel::Tanh {
                    velocity_band: 0.01,
                }
                .into(),
            ),
            (
                "stribeck",
                CoulombModel::Stribeck {
                    velocity_band: 0.01,
                    stiction_ratio: 1.5,
                    stribeck_velocity: 0.01,
                }
                .into(),
            ),
            (
                "stick-slip",
                PlantFriction::StickSlip {
                    stiction_ratio: 1.5,
                },
            ),
            (
                "lugre",
                PlantFriction::LuGre(LuGre::scaled(arm, q0, 1e-4, 0.5, 1.5, 0.01)),
            ),
        ]
    }

    /// A shipped URDF arm with Coulomb (2 N·m), viscous (0.5 N·m·s/rad)
    /// friction and armature (0.1 kg·m²) on every joint: the files have
    /// little or none, and every law needs a level to act on.
    fn urdf_arm(file: &str, tip: Option<&str>) -> Arm {
        let opts = crate::robot::UrdfOptions {
            tip: tip.map(Into::into),
            ..Default::default()
        };
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("data/robots")
            .join(file);
        let mut chain = crate::robot::load_urdf(&path, &opts).unwrap().chain;
        for j in &mut chain.joints {
            (j.coulomb_pos, j.coulomb_neg, j.viscous, j.armature) = (2.0, -2.0, 0.5, 0.1);
        }
        Arm::from(chain)
    }

    /// ½q̇ᵀM(q)q̇, plus the bristles' ½σ0z² under LuGre (its springs).
    fn stored_energy(p: &Plant) -> f64 {
        let qd = p.state().qd;
        let mut e = 0.5 * qd.dot(&(p.arm().inertia(&p.state().q, true) * qd));
        if let Some(PlantFriction::LuGre(l)) = &p.coulomb {
            for j in 0..qd.len() {
                e += 0.5 * l.sigma0[j] * p.bristle()[j].powi(2);
            }
        }
        e
    }

    #[test]
    fn every_law_dissipates_a_moving_arm_under_exact_gravity_compensation() {
        // Issue 29: from a moving start, gravity compensated exactly (the
        // plant's gravity off: τ = g(q(t)) at every instant) and no other
        // torque, the stored energy never rises from one 1 ms sub-step to
        // the next, under each friction law and on three arms: kinetic
        // energy, plus the bristles' under LuGre, whose springs hand back
        // what they stored (the kinetic energy alone then rises, at the
        // presliding oscillation). 1e-9 of the starting energy per step
        // allows RK4's own error on the conservative part (the frictionless
        // arm drifts by less; checked below), far below any friction power.
        let arms = [
            (
                "puma560",
                crate::robot::Arm::puma560(),
                vec![0.1, 0.5, -0.7, 0.2, 0.3, 0.0],
            ),
            (
                "ur5",
                urdf_arm("ur5.urdf", None),
                vec![0.0, -1.2, 1.5, -1.9, -1.57, 0.0],
            ),
            (
                "panda",
                urdf_arm("panda.urdf", Some("panda_hand")),
                vec![0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785],
            ),
        ];
        let rates = [1.0, -0.8, 0.6, -1.2, 0.9, -0.7, 0.5];
        for (arm_name, arm, q0) in arms {
            let n = arm.dof();
            let q0 = JointVector::from_slice(&q0);
            let z = JointVector::zeros(n);
            let mut cases: Vec<(String, Friction, PlantFriction)> = laws_for(&arm, &q0)
                .into_iter()
                .map(|(name, law)| (name.to_string(), Friction::Full, law))
                .collect();
            cases.push((
                "viscous".into(),
                Friction::Viscous,
                CoulombModel::DEFAULT.into(),
            ));
            cases.push(("none".into(), Friction::None, CoulombModel::DEFAULT.into()));
            for (name, friction, law) in cases {
                let mut plant = Plant::new(arm.clone(), friction, law, 1e-3, q0);
                plant.smooth.gravity = false;
                plant.state.qd = JointVector::from_slice(&rates[..n]);
                let e0 = stored_energy(&plant);
                let (mut last, mut rise) = (e0, 0.0f64);
                for _ in 0..1500 {
                    plant.advance(&z, &z, 1e-3);
                    let e = stored_energy(&plant);
                    rise = rise.max(e - last);
                    last = e;
                }
                let what = format!("{arm_name}, {name}");
                if friction == Friction::None {
                    // Conservative: RK4 keeps the energy to 1e-6 over 1.5 s.
                    assert!((last - e0).abs() <= 1e-6 * e0, "{what}: {e0} → {last}");
                } else {
                    assert!(rise <= 1e-9 * e0, "{what}: rose by {rise:.3e} of {e0:.3e}");
                    assert!(last < 0.5 * e0, "{what}: dissipated only to {last} of {e0}");
                }
            }
        }
    }

    #[test]
    fn lugre_splits_at_the_coupled_frequency_and_counts_its_cap() {
        // Issue 29: joint j's bristle spring sees (M⁻¹)_jj with the other
        // joints free, ≥ 1/M_jj; the split used the smaller.
        let arm = crate::robot::Arm::puma560();
        let q0 = JointVector::from([0.1, 0.5, -0.7, 0.2, 0.3, 0.0]);
        let l = LuGre::scaled(&arm, &q0, 1e-4, 0.5, 1.5, 0.01);
        let plant = Plant::new(
            arm.clone(),
            Friction::Full,
            PlantFriction::LuGre(l),
            1e-3,
            q0,
        );
        let m = arm.inertia(&q0, true);
        let (mut coupled, mut diagonal) = (0.0f64, 0.0f64);
        for j in 0..6 {
            let mut e = JointVector::zeros(6);
            e[j] = 1.0;
            coupled = coupled.max((l.sigma0[j] * m.solve_spd(&e)[j]).sqrt());
            diagonal = diagonal.max((l.sigma0[j] / m[(j, j)]).sqrt());
        }
        assert!((plant.lugre_omega - coupled).abs() <= 1e-12 * coupled);
        assert!(coupled > 1.01 * diagonal, "{coupled} vs {diagonal}");
        assert_eq!(plant.events(), PlantEvents::default());
        // Bristles 10⁸ times stiffer: the split wants ~10⁴ divisions of a
        // 1 ms sub-step, gets 256, and says so, once per sub-step.
        let stiff = LuGre::scaled(&arm, &q0, 1e-12, 0.5, 1.5, 0.01);
        let mut plant = Plant::new(
            arm.clone(),
            Friction::Full,
            PlantFriction::LuGre(stiff),
            1e-3,
            q0,
        );
        plant.advance(&arm.gravity_load(&q0), &JointVector::zeros(6), 1e-3);
        assert_eq!(plant.events().lugre_split_capped, 1);
        assert_eq!(plant.events().stick_slip_fallbacks, 0);
    }

    #[test]
    fn stick_slip_counts_the_sub_steps_it_finishes_with_frozen_friction() {
        // Joint 4 braked to a stop by its friction (one velocity reversal
        // located): within the event bound, nothing counted; with the bound
        // lowered to that one event, the stopping sub-step is counted.
        let arm = crate::robot::Arm::puma560();
        let q0 = JointVector::from(QZ);
        let law = PlantFriction::StickSlip {
            stiction_ratio: 1.5,
        };
        let g = arm.gravity_load(&q0);
        for (max_events, counted) in [(MAX_EVENTS_PER_SUBSTEP, false), (1, true)] {
            let mut plant = Plant::new(arm.clone(), Friction::Full, law, 1e-3, q0);
            plant.max_events = max_events;
            plant.state.qd[3] = 0.5;
            for _ in 0..200 {
                plant.advance(&g, &JointVector::zeros(6), 0.01);
            }
            assert_eq!(plant.state().qd[3], 0.0, "stopped");
            let n = plant.events().stick_slip_fallbacks;
            assert_eq!(n > 0, counted, "bound {max_events}: {n}");
        }
    }

    #[test]
    fn static_laws_reach_their_levels_and_are_continuous_through_zero() {
        let levels = (2.0, -3.0);
        let laws = [
            CoulombModel::DEFAULT,
            CoulombModel::Tanh {
                velocity_band: 0.01,
            },
            CoulombModel::Stribeck {
                velocity_band: 0.01,
                stiction_ratio: 1.5,
                stribeck_velocity: 0.01,
            },
        ];
        for law in laws {
            // Far from 0: the Coulomb level of each side (tanh(100) = 1 to
            // 1e-15; the Stribeck hump has decayed by e^-10000).
            assert!((law.torque(levels, 1.0) - 2.0).abs() < 1e-12, "{law:?}");
            assert!((law.torque(levels, -1.0) + 3.0).abs() < 1e-12, "{law:?}");
            // Through 0: no jump. |τ(±ε)| ≤ 1.5·level·ε/δ.
            for eps in [1e-9, 1e-12] {
                assert!(law.torque(levels, eps).abs() <= 1.5 * 3.0 * eps / 0.01 + 1e-15);
                assert!(law.torque(levels, -eps).abs() <= 1.5 * 3.0 * eps / 0.01 + 1e-15);
            }
            assert_eq!(law.torque(levels, 0.0), 0.0);
            // Lipschitz: no step between neighbouring rates larger than the
            // steepest slope (1.5·3/δ) allows.
            let mut last = law.torque(levels, -0.05);
            for i in 1..=10_000 {
                let v = -0.05 + i as f64 * 1e-5;
                let t = law.torque(levels, v);
                assert!(
                    (t - last).abs() <= 1.5 * 3.0 / 0.01 * 1e-5 * 1.01,
                    "{law:?} at {v}"
                );
                last = t;
            }
        }
        // The Stribeck law starts at the static level just outside the ramp.
        let s = CoulombModel::Stribeck {
            velocity_band: 1e-6,
            stiction_ratio: 1.5,
            stribeck_velocity: 0.01,
        };
        assert!((s.torque(levels, 1e-6) - 3.0).abs() < 1e-6);
    }

    #[test]
    fn stick_slip_holds_below_the_static_level_and_breaks_away_above_it() {
        // Gravity held plus 0.9 (then 1.1) of joint 2's static level
        // 1.5·|G|Tc⁺ on joint 2, nothing else: held for 1 s exactly, then
        // released in the direction of the push.
        let arm = crate::robot::Arm::puma560();
        let q0 = JointVector::from([0.1, 0.5, -0.7, 0.2, 0.3, 0.0]);
        let law = PlantFriction::StickSlip {
            stiction_ratio: 1.5,
        };
        let fs = 1.5 * arm.joint_coulomb(1).0;
        let push = |k: f64| {
            let mut tau = arm.gravity_load(&q0);
            tau[1] += k * fs;
            tau
        };
        let mut held = Plant::new(arm.clone(), Friction::Full, law, 1e-3, q0);
        for _ in 0..100 {
            held.advance(&push(0.9), &JointVector::zeros(6), 0.01);
        }
        assert!((held.state().q - q0).amax() < 1e-12);
        assert_eq!(held.state().qd, JointVector::zeros(6));
        let mut freed = Plant::new(arm.clone(), Friction::Full, law, 1e-3, q0);
        freed.advance(&push(1.1), &JointVector::zeros(6), 0.1);
        assert!(freed.state().q[1] - q0[1] > 1e-5, "joint 2 moved forward");
        assert!(freed.state().qd[1] > 0.0);
    }

    #[test]
    fn stick_slip_stops_a_sliding_joint_exactly_and_keeps_it_stopped() {
        // Joint 4 spun up at 0.5 rad/s with gravity held: kinetic friction
        // brakes it; at the located reversal it sticks (|G|Tc < Fs) and stays
        // stopped, its rate exactly 0, with no chatter afterwards.
        let arm = crate::robot::Arm::puma560();
        let q0 = JointVector::from(QZ);
        let law = PlantFriction::StickSlip {
            stiction_ratio: 1.5,
        };
        let mut plant = Plant::new(arm.clone(), Friction::Full, law, 1e-3, q0);
        plant.state.qd[3] = 0.5;
        let g = arm.gravity_load(&q0);
        let mut stopped_at = None;
        for k in 0..200 {
            plant.advance(&g, &JointVector::zeros(6), 0.01);
            if stopped_at.is_none() && plant.state().qd.amax() == 0.0 {
                stopped_at = Some((k, plant.state().q));
            }
        }
        let (_, q_stop) = stopped_at.expect("the joint stopped");
        assert_eq!(plant.state().qd, JointVector::zeros(6));
        assert_eq!(plant.state().q, q_stop, "no creep after sticking");
    }

    #[test]
    fn every_law_keeps_a_resting_arm_at_rest_without_gaining_energy() {
        // Gravity held exactly, the arm at rest: kinetic energy must stay at
        // rounding level for 2 s under each law (a law that chatters or
        // creeps at rest would show up here).
        let arm = crate::robot::Arm::puma560();
        let q0 = JointVector::from([0.1, 0.5, -0.7, 0.2, 0.3, 0.0]);
        for (name, law) in laws() {
            for h in [0.01, 0.001] {
                let law = match law {
                    PlantFriction::LuGre(_) => {
                        PlantFriction::LuGre(LuGre::scaled(&arm, &q0, 1e-4, 0.5, 1.5, 0.01))
                    }
                    other => other,
                };
                let mut plant = Plant::new(arm.clone(), Friction::Full, law, 1e-3, q0);
                let g = arm.gravity_load(&q0);
                for _ in 0..(2.0 / h) as usize {
                    plant.advance(&g, &JointVector::zeros(6), h);
                }
                let qd = plant.state().qd;
                let energy = 0.5 * qd.dot(&(arm.inertia(&plant.state().q, true) * qd));
                assert!(energy < 1e-20, "{name} at h = {h}: {energy}");
                assert!((plant.state().q - q0).amax() < 1e-9, "{name}");
            }
        }
    }

    #[test]
    fn lugre_slides_at_the_stribeck_level() {
        // Joint 1 pushed at 3·|G|Tc⁺ beyond gravity for 0.5 s: once it
        // slides the bristles sit at their steady deflection, so the friction
        // is the Stribeck curve at the joint's rate (1 % allows the
        // relaxation still going on as the rate grows).
        let arm = crate::robot::Arm::puma560();
        let q0 = JointVector::from(QZ);
        let l = LuGre::scaled(&arm, &q0, 1e-4, 0.5, 1.5, 0.01);
        let mut plant = Plant::new(
            arm.clone(),
            Friction::Full,
            PlantFriction::LuGre(l),
            1e-3,
            q0,
        );
        let mut tau = arm.gravity_load(&q0);
        tau[0] += 3.0 * arm.joint_coulomb(0).0;
        for _ in 0..50 {
            plant.advance(&tau, &JointVector::zeros(6), 0.01);
        }
        let v = plant.state().qd[0];
        assert!(v > 0.1, "sliding: {v}");
        let f = l.friction(0, v, plant.bristle()[0]);
        let want = l.steady_friction(0, v);
        assert!((f - want).abs() < 0.01 * want, "{f} vs {want}");
    }

    #[test]
    fn a_delayed_command_acts_from_its_time_on() {
        // With a 3 ms delay at h = 10 ms the plant sees the previous torque
        // for 3 ms, then the new one: the same as an undelayed plant driven
        // by the two torques over 3 ms and 7 ms (rounding: 1e-12 rad).
        let arm = crate::robot::Arm::puma560();
        let q0 = JointVector::from(QZ);
        let g = arm.gravity_load(&q0);
        let kick = g + JointVector::from([20.0, 0.0, 5.0, 0.0, 0.0, 1.0]);
        let mut delayed = Plant::new(arm.clone(), Friction::Full, CoulombModel::DEFAULT, 1e-3, q0)
            .with_input_delay(0.003, 0.01);
        let mut split = Plant::new(arm.clone(), Friction::Full, CoulombModel::DEFAULT, 1e-3, q0);
        let z = JointVector::zeros(6);
        delayed.advance(&kick, &z, 0.01);
        delayed.advance(&g, &z, 0.01);
        split.advance(&g, &z, 0.003);
        split.advance(&kick, &z, 0.007);
        split.advance(&kick, &z, 0.003);
        split.advance(&g, &z, 0.007);
        assert!((delayed.state().q - split.state().q).amax() < 1e-12);
        assert!(delayed.state().q[0] > q0[0] + 1e-5, "the kick acted");
        // A zero delay is no delay: bit for bit.
        let mut a = Plant::new(arm.clone(), Friction::Full, CoulombModel::DEFAULT, 1e-3, q0)
            .with_input_delay(0.0, 0.01);
        let mut b = Plant::new(arm.clone(), Friction::Full, CoulombModel::DEFAULT, 1e-3, q0);
        a.advance(&kick, &z, 0.01);
        b.advance(&kick, &z, 0.01);
        assert_eq!(a.state(), b.state());
    }

    #[test]
    fn torque_noise_is_seeded_and_of_its_size() {
        let arm = crate::robot::Arm::puma560();
        let q0 = JointVector::from(QZ);
        let make = |seed| {
            Plant::new(
                arm.clone(),
                Friction::Viscous,
                CoulombModel::DEFAULT,
                1e-3,
                q0,
            )
            .with_torque_noise(&[0.5; 6], seed)
        };
        let g = arm.gravity_load(&q0);
        let (mut a, mut b, mut c) = (make(1), make(1), make(2));
        for _ in 0..10 {
            a.advance(&g, &JointVector::zeros(6), 0.01);
            b.advance(&g, &JointVector::zeros(6), 0.01);
            c.advance(&g, &JointVector::zeros(6), 0.01);
        }
        assert_eq!(a.state(), b.state());
        assert_ne!(a.state(), c.state());
        assert!(a.state().qd.amax() > 0.0, "the noise moved the arm");
        let quiet = Plant::new(
            arm.clone(),
            Friction::Viscous,
            CoulombModel::DEFAULT,
            1e-3,
            q0,
        )
        .with_torque_noise(&[0.0; 6], 1);
        assert!(quiet.torque_noise.is_none());
    }
}
