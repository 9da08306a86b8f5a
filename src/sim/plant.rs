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
// `pub` only for its tests, outside the crate in tests/ (so that
// `cargo test` compiles the library once): not part of the API.
#[doc(hidden)]
pub const MAX_EVENTS_PER_SUBSTEP: usize = 16;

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
    // `pub` only for the tests, outside the crate in tests/ (so that
    // `cargo test` compiles the library once): not part of the API.
    #[doc(hidden)]
    pub smooth: DynamicsOptions,
    /// The Coulomb law, when the plant's friction is full.
    #[doc(hidden)]
    pub coulomb: Option<PlantFriction>,
    /// Largest RK4 step [s].
    substep: f64,
    #[doc(hidden)]
    pub state: JointState,
    /// LuGre bristle deflections [rad] (zero for the other laws).
    bristle: JointVector,
    /// Largest presliding frequency of a LuGre plant [rad/s].
    #[doc(hidden)]
    pub lugre_omega: f64,
    delay: Option<CommandDelay>,
    #[doc(hidden)]
    pub torque_noise: Option<TorqueNoise>,
    /// The integration's approximations so far.
    events: PlantEvents,
    /// [`MAX_EVENTS_PER_SUBSTEP`] (a field so that tests can lower it).
    #[doc(hidden)]
    pub max_events: usize,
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
// `pub` only for its tests, outside the crate in tests/ (so that
// `cargo test` compiles the library once): not part of the API.
#[doc(hidden)]
pub struct TorqueNoise {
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
