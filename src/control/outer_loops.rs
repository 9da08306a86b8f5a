//! The outer loops of the computed-torque law: the predictive controller and
//! the classical alternatives the paper names (PD, PID, LQR), plus "none".
//!
//! Every outer loop maps the tracking-error state to the acceleration
//! correction u of τ = M(q)(q̈_d − u) + N (7), so that with a perfect model
//! ë = u. Hence the classical laws carry a minus sign:
//! - PD: u = −Kp e − Kd ė, closed loop s² + Kd s + Kp per joint;
//! - PID: u = −Kp e − Ki ∫e dt − Kd ė, with ∫e dt ≈ h Σᵢ₌₀ᵏ e(i);
//! - LQR: u = −K [e; ė] with K from the discrete algebraic Riccati equation
//!   of the same ZOH error model (24) the MPC uses
//!   ([`tracking_error_model`], [`solve_dare`]);
//! - none: u = 0 (pure feed-forward computed torque);
//! - joint-pd: u = 0 and a torque τ_pd = Kp e + Kd ė + Ki ∫e dt added to
//!   the computed torque, gains in torque units per joint: the model's
//!   M(q) scales nothing of the feedback, so a model that is wrong (an arm
//!   not yet identified) cannot make it 50× too weak or too strong.

use nalgebra::DMatrix;

use super::discretise::tracking_error_model;
use super::error::MpcError;
use super::mpc::{MpcController, MpcSettings};
use super::riccati::solve_dare;
use super::torque::TorqueModel;
use crate::robot::JointVector;

/// The tracking-error state x_d = [e; ė] an outer loop acts on.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ErrorState {
    /// e = q_d − q (rad).
    pub e: JointVector,
    /// ė = q̇_d − q̇ (rad/s).
    pub e_dot: JointVector,
}

/// u = −Kp e − Kd ė.
#[derive(Clone, Debug, PartialEq)]
pub struct PdLoop {
    kp: JointVector,
    kd: JointVector,
}

impl PdLoop {
    /// Per-joint gains Kp (1/s²), Kd (1/s).
    pub fn new(kp: &[f64], kd: &[f64]) -> Self {
        PdLoop {
            kp: kp.into(),
            kd: kd.into(),
        }
    }

    /// u for the error state x.
    pub fn output(&self, x: &ErrorState) -> JointVector {
        JointVector::from_fn(x.e.len(), |j| {
            -(self.kp[j] * x.e[j] + self.kd[j] * x.e_dot[j])
        })
    }
}

/// u = −Kp e − Ki ∫e dt − Kd ė.
#[derive(Clone, Debug, PartialEq)]
pub struct PidLoop {
    kp: JointVector,
    ki: JointVector,
    kd: JointVector,
    h: f64,
    integral: JointVector,
}

impl PidLoop {
    /// Per-joint gains and the sample period h of the integral.
    pub fn new(kp: &[f64], ki: &[f64], kd: &[f64], h: f64) -> Self {
        PidLoop {
            kp: kp.into(),
            ki: ki.into(),
            kd: kd.into(),
            h,
            integral: JointVector::zeros(kp.len()),
        }
    }

    /// Adds h·e(k) to the integral and returns u(k).
    pub fn output(&mut self, x: &ErrorState) -> JointVector {
        self.integral += x.e * self.h;
        JointVector::from_fn(x.e.len(), |j| {
            -(self.kp[j] * x.e[j] + self.ki[j] * self.integral[j] + self.kd[j] * x.e_dot[j])
        })
    }

    /// Clears the integral.
    pub fn reset(&mut self) {
        self.integral = JointVector::zeros(self.kp.len());
    }
}

/// τ_pd = Kp e + Kd ė + Ki ∫e dt in torque units (N·m per rad, per
/// rad/s, per rad·s), with ∫e dt ≈ h Σᵢ₌₀ᵏ e(i).
#[derive(Clone, Debug, PartialEq)]
pub struct JointPdLoop {
    kp: JointVector,
    kd: JointVector,
    ki: JointVector,
    h: f64,
    integral: JointVector,
}

impl JointPdLoop {
    /// Per-joint gains in torque units and the sample period h.
    pub fn new(kp: &[f64], kd: &[f64], ki: &[f64], h: f64) -> Self {
        JointPdLoop {
            kp: kp.into(),
            kd: kd.into(),
            ki: ki.into(),
            h,
            integral: JointVector::zeros(kp.len()),
        }
    }

    /// Adds h·e(k) to the integral (when Ki is set) and returns τ_pd(k).
    pub fn torque(&mut self, x: &ErrorState) -> JointVector {
        self.integral += x.e * self.h;
        JointVector::from_fn(x.e.len(), |j| {
            self.kp[j] * x.e[j] + self.kd[j] * x.e_dot[j] + self.ki[j] * self.integral[j]
        })
    }

    /// The gains (Kp, Kd, Ki).
    pub fn gains(&self) -> (&JointVector, &JointVector, &JointVector) {
        (&self.kp, &self.kd, &self.ki)
    }

    /// Clears the integral.
    pub fn reset(&mut self) {
        self.integral = JointVector::zeros(self.kp.len());
    }
}

/// u = −K [e; ė], K the discrete LQR gain.
#[derive(Clone, Debug, PartialEq)]
pub struct LqrLoop {
    gain: DMatrix<f64>,
}

impl LqrLoop {
    /// Solves the DARE of the ZOH error model with period h for the cost
    /// Σ eᵀ diag(q_position) e + ėᵀ diag(q_velocity) ė + uᵀ diag(r) u.
    pub fn new(
        h: f64,
        q_position: &[f64],
        q_velocity: &[f64],
        r: &[f64],
    ) -> Result<Self, MpcError> {
        let n = q_position.len();
        if q_velocity.len() != n || r.len() != n {
            return Err(MpcError::Tuning(format!(
                "lqr weights: q_position has {n} values, q_velocity {}, r {}: give one per joint",
                q_velocity.len(),
                r.len()
            )));
        }
        let model = tracking_error_model(h, n)?;
        let mut q = DMatrix::zeros(2 * n, 2 * n);
        for j in 0..n {
            q[(j, j)] = q_position[j];
            q[(n + j, n + j)] = q_velocity[j];
        }
        let r = DMatrix::from_diagonal(&nalgebra::DVector::from_row_slice(r));
        let sol = solve_dare(&model.a, &model.b, &q, &r)?;
        Ok(LqrLoop { gain: sol.gain })
    }

    /// The gain K (n × 2n), acting on [e; ė].
    pub fn gain(&self) -> &DMatrix<f64> {
        &self.gain
    }

    /// u for the error state x.
    pub fn output(&self, x: &ErrorState) -> JointVector {
        let (k, n) = (&self.gain, x.e.len());
        JointVector::from_fn(n, |i| {
            -(0..n)
                .map(|j| k[(i, j)] * x.e[j] + k[(i, n + j)] * x.e_dot[j])
                .sum::<f64>()
        })
    }
}

/// Which outer loop, with its settings: what [`OuterLoop::new`] builds.
#[derive(Clone, Debug, PartialEq)]
pub enum OuterLoopSettings {
    /// The predictive controller (with its own Kalman filter and QP solver).
    Mpc(Box<MpcSettings>),
    /// PD gains.
    Pd {
        /// Kp (1/s²).
        kp: JointVector,
        /// Kd (1/s).
        kd: JointVector,
    },
    /// PID gains.
    Pid {
        /// Kp (1/s²).
        kp: JointVector,
        /// Ki (1/s³).
        ki: JointVector,
        /// Kd (1/s).
        kd: JointVector,
    },
    /// LQR weights.
    Lqr {
        /// Diagonal of the weight on e.
        q_position: JointVector,
        /// Diagonal of the weight on ė.
        q_velocity: JointVector,
        /// Diagonal of the weight on u.
        r: JointVector,
    },
    /// u = 0.
    None,
    /// Joint-space PD(+I) in torque units.
    JointPd {
        /// Kp [N·m/rad].
        kp: JointVector,
        /// Kd [N·m·s/rad].
        kd: JointVector,
        /// Ki [N·m/(rad·s)].
        ki: JointVector,
    },
}

/// An outer loop, ready to run: mpc | pd | pid | lqr | none.
// One per control loop, so the gains inline cost nothing and save an
// indirection per sample.
#[allow(clippy::large_enum_variant)]
pub enum OuterLoop {
    /// The predictive controller.
    Mpc(Box<MpcController>),
    /// PD.
    Pd(PdLoop),
    /// PID.
    Pid(PidLoop),
    /// LQR.
    Lqr(LqrLoop),
    /// u = 0.
    None,
    /// Joint-space PD(+I) in torque units, added to the computed torque.
    JointPd(JointPdLoop),
}

impl OuterLoop {
    /// Builds the loop for period h (the MPC takes h from its own tuning).
    pub fn new(settings: &OuterLoopSettings, h: f64) -> Result<Self, MpcError> {
        Ok(match settings {
            OuterLoopSettings::Mpc(s) => OuterLoop::Mpc(Box::new(MpcController::new(s)?)),
            OuterLoopSettings::Pd { kp, kd } => OuterLoop::Pd(PdLoop::new(kp, kd)),
            OuterLoopSettings::Pid { kp, ki, kd } => OuterLoop::Pid(PidLoop::new(kp, ki, kd, h)),
            OuterLoopSettings::Lqr {
                q_position,
                q_velocity,
                r,
            } => OuterLoop::Lqr(LqrLoop::new(h, q_position, q_velocity, r)?),
            OuterLoopSettings::None => OuterLoop::None,
            OuterLoopSettings::JointPd { kp, kd, ki } => {
                OuterLoop::JointPd(JointPdLoop::new(kp, kd, ki, h))
            }
        })
    }

    /// As [`Self::new`], giving an MPC with torque limits the inner loop's
    /// model of the torque law (other outer loops ignore it).
    pub fn with_torque_model(
        settings: &OuterLoopSettings,
        h: f64,
        model: Box<dyn TorqueModel>,
    ) -> Result<Self, MpcError> {
        match settings {
            OuterLoopSettings::Mpc(s) if s.torque.is_some() => Ok(OuterLoop::Mpc(Box::new(
                MpcController::with_torque_model(s, model)?,
            ))),
            other => Self::new(other, h),
        }
    }

    /// The name users type.
    pub fn name(&self) -> &'static str {
        match self {
            OuterLoop::Mpc(_) => "mpc",
            OuterLoop::Pd(_) => "pd",
            OuterLoop::Pid(_) => "pid",
            OuterLoop::Lqr(_) => "lqr",
            OuterLoop::None => "none",
            OuterLoop::JointPd(_) => "joint-pd",
        }
    }

    /// Back to the state after construction.
    pub fn reset(&mut self) {
        match self {
            OuterLoop::Mpc(m) => m.reset(),
            OuterLoop::Pid(p) => p.reset(),
            OuterLoop::JointPd(p) => p.reset(),
            OuterLoop::Pd(_) | OuterLoop::Lqr(_) | OuterLoop::None => {}
        }
    }
}
