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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::JointVector;

    /// Simulates ë = u exactly (ZOH double integrator per joint) from e(0) = e0.
    fn run(
        mut law: impl FnMut(&ErrorState) -> JointVector,
        h: f64,
        steps: usize,
        e0: f64,
    ) -> Vec<ErrorState> {
        let mut x = ErrorState {
            e: JointVector::repeat(6, e0),
            e_dot: JointVector::zeros(6),
        };
        let mut out = vec![x];
        for _ in 0..steps {
            let u = law(&x);
            x.e += x.e_dot * h + u * (0.5 * h * h);
            x.e_dot += u * h;
            out.push(x);
        }
        out
    }

    #[test]
    fn pd_with_critical_gains_decays_without_overshoot() {
        let pd = PdLoop::new(&[100.0; 6], &[20.0; 6]);
        let xs = run(|x| pd.output(x), 0.001, 2000, 0.5);
        // Continuous closed loop (s + 10)²: e(t) = e0 (1 + 10t) e^{−10t};
        // at t = 1 s, 11 e^{-10} e0 = 2.5e-4. The 1 ms ZOH changes it little.
        let e1 = xs[1000].e[0];
        let exact = 0.5 * 11.0 * (-10.0f64).exp();
        assert!((e1 - exact).abs() < 0.05 * exact, "{e1} vs {exact}");
        assert!(xs.iter().all(|x| x.e[0] > -1e-6), "no overshoot");
    }

    #[test]
    fn pid_removes_a_constant_acceleration_disturbance() {
        let mut pid = PidLoop::new(&[300.0; 6], &[1000.0; 6], &[30.0; 6], 0.001);
        let zero = ErrorState {
            e: JointVector::zeros(6),
            e_dot: JointVector::zeros(6),
        };
        let mut x = zero;
        let w = 2.0; // ë = u + w
        for _ in 0..5000 {
            let u = pid.output(&x);
            x.e += x.e_dot * 0.001 + (u + JointVector::repeat(6, w)) * 0.5e-6;
            x.e_dot += (u + JointVector::repeat(6, w)) * 0.001;
        }
        assert!(x.e.amax() < 1e-6, "{}", x.e.amax());
        // The PD alone would leave e = w / Kp.
        let pd = PdLoop::new(&[300.0; 6], &[30.0; 6]);
        let mut y = zero;
        for _ in 0..5000 {
            let u = pd.output(&y) + JointVector::repeat(6, w);
            y.e += y.e_dot * 0.001 + u * 0.5e-6;
            y.e_dot += u * 0.001;
        }
        assert!((y.e[0] - w / 300.0).abs() < 1e-6);
    }

    #[test]
    fn lqr_gain_is_stabilising_and_matches_the_scalar_riccati_solution() {
        let h = 0.01;
        let lqr = LqrLoop::new(h, &[1e4; 6], &[0.0; 6], &[1.0; 6]).unwrap();
        let k = lqr.gain();
        // Decoupled joints: K = [k_e I, k_v I].
        for i in 0..6 {
            for j in 0..6 {
                if i != j {
                    assert!(k[(i, j)].abs() < 1e-9 && k[(i, 6 + j)].abs() < 1e-9);
                }
            }
        }
        let (ke, kv) = (k[(0, 0)], k[(0, 6)]);
        // Check against an independent scalar DARE by fixed-point iteration
        // on one joint's 2×2 problem.
        let a = nalgebra::Matrix2::new(1.0, h, 0.0, 1.0);
        let b = nalgebra::Vector2::new(0.5 * h * h, h);
        let q = nalgebra::Matrix2::new(1e4, 0.0, 0.0, 0.0);
        let mut x = q;
        for _ in 0..20_000 {
            let s = 1.0 + (b.transpose() * x * b)[0];
            let kk = (b.transpose() * x * a) / s;
            x = a.transpose() * x * a - (a.transpose() * x * b) * kk + q;
        }
        let s = 1.0 + (b.transpose() * x * b)[0];
        let kk = (b.transpose() * x * a) / s;
        assert!((ke - kk[0]).abs() < 1e-6 * kk[0].abs(), "{ke} vs {}", kk[0]);
        assert!((kv - kk[1]).abs() < 1e-6 * kk[1].abs());
        // Closed loop A − BK stable.
        let acl = a - b * nalgebra::RowVector2::new(ke, kv);
        let ev = acl.complex_eigenvalues();
        assert!(ev.iter().all(|z| z.norm() < 1.0));
        let xs = run(|x| lqr.output(x), h, 300, 0.5);
        assert!(xs[300].e.amax() < 1e-3);
    }

    #[test]
    fn none_is_zero_and_names_are_the_cli_names() {
        let lp = OuterLoop::new(&OuterLoopSettings::None, 0.01).unwrap();
        assert_eq!(lp.name(), "none");
        let lp = OuterLoop::new(
            &OuterLoopSettings::Pd {
                kp: JointVector::repeat(6, 1.0),
                kd: JointVector::repeat(6, 1.0),
            },
            0.01,
        )
        .unwrap();
        assert_eq!(lp.name(), "pd");
    }
}
