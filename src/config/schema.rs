//! The configuration schema: every parameter of a closed-loop run, its
//! documented default, and nothing else.
//!
//! Each table is a struct with `#[serde(deny_unknown_fields, default)]`, so a
//! file may give any subset of fields (the rest take the defaults written on
//! each field) and a misspelt key is an error. Per-joint vectors are
//! lists of one value per joint ([`JointVector`]), joint 1 first; the
//! defaults are the PUMA 560's six, and a uniform list (or one value) is
//! repeated for an arm of another number of joints (`config::fit_to_arm`).
//! Units SI, radians.

use serde::{Deserialize, Serialize};

pub use crate::control::computed_torque::FrictionVelocity;
use crate::control::torque::{TorqueLinearisation, PUMA560_MAX_TORQUE};
use crate::qp::SolverKind;
pub use crate::reference::{Interpolation, ReferenceConfig};
pub use crate::robot::JointVector;

/// The solver used when none is named: the real-time dual active-set solver
/// (Clarabel stays available as the reference).
pub const DEFAULT_SOLVER: SolverKind = SolverKind::ActiveSet;

/// Peak joint torques of the PUMA 560 [N·m] (joint side): Armstrong, Khatib
/// & Burdick (ICRA 1986), as cited on [`PUMA560_MAX_TORQUE`] (one source for
/// both the actuator saturation and the controller's torque limits). They
/// are not part of the Corke & Armstrong-Hélouvry parameter set; they are
/// used for the optional torque saturation, the default torque limits of the
/// MPC, and to check that the default reference filter asks for torques the
/// arm can give.
pub const PUMA560_PEAK_TORQUE: [f64; 6] = PUMA560_MAX_TORQUE;

/// A whole run: the root of a `config.toml`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// Sampling, duration and plant integration.
    pub run: RunConfig,
    /// The reference file and the reference filter.
    pub reference: ReferenceConfig,
    /// Which outer loop, which QP solver, which state estimate.
    pub controller: ControllerConfig,
    /// The predictive controller's tuning (outer = "mpc").
    pub mpc: MpcConfig,
    /// The MPC constraints (21): bounds on u, Δu and z = e.
    pub constraints: ConstraintsConfig,
    /// The Kalman filter on the augmented model.
    pub kalman: KalmanConfig,
    /// PD outer loop gains (outer = "pd").
    pub pd: PdConfig,
    /// PID outer loop gains (outer = "pid").
    pub pid: PidConfig,
    /// LQR outer loop weights (outer = "lqr").
    pub lqr: LqrConfig,
    /// Joint-space PD gains in torque units (outer = "joint-pd").
    pub joint_pd: JointPdConfig,
    /// The simulated arm (the "true" robot).
    pub plant: PlantConfig,
    /// The controller's model of the arm (mismatch settings).
    pub model: ModelConfig,
    /// Measurement noise and encoder quantisation.
    pub noise: NoiseConfig,
    /// Disturbance torque τ_d acting on the plant.
    pub disturbance: DisturbanceConfig,
    /// Actuator torque saturation.
    pub saturation: SaturationConfig,
    /// Actuator torque limits inside the predictive controller.
    pub torque: TorqueConfig,
    /// `run-hw`'s own safety limits (not used by `simulate`).
    pub safety: SafetyConfig,
    /// The arm: the built-in PUMA 560 or a URDF.
    pub robot: RobotConfig,
}

/// The arm a run drives (`--robot puma560|FILE.urdf`, `--tip LINK`).
///
/// Without `urdf` it is the built-in PUMA 560 (its own motor table; the
/// per-joint keys below then do not apply). With `urdf`, the chain runs from
/// the root link to `tip` (default: the end of the longest chain of movable
/// joints); movable joints off the chain are locked at `locked` (default 0).
/// URDF has no armature, gear or asymmetric Coulomb friction: `armature`,
/// `viscous`, `coulomb_pos`, `coulomb_neg` (joint side, per joint: a scalar
/// for all or a list of n) default to 0, `<dynamics damping>`, and
/// ±`<dynamics friction>`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotConfig {
    /// The URDF file (relative to the working directory); absent for the
    /// built-in PUMA 560.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub urdf: Option<String>,
    /// SHA-256 of the URDF, hex. A run writes it; when given, the file must
    /// still have it (so a run's config.toml reproduces the same arm).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub urdf_sha256: Option<String>,
    /// The link that ends the chain.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tip: Option<String>,
    /// Values of the movable joints off the chain [rad or m].
    #[serde(skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub locked: std::collections::BTreeMap<String, f64>,
    /// Joint-side armature (reflected motor inertia) [kg·m² or kg].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub armature: Option<JointValues>,
    /// Joint-side viscous friction [N·m·s/rad or N·s/m].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub viscous: Option<JointValues>,
    /// Coulomb level for q̇ > 0 (≥ 0) [N·m or N].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub coulomb_pos: Option<JointValues>,
    /// Coulomb level for q̇ < 0 (≤ 0) [N·m or N].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub coulomb_neg: Option<JointValues>,
}

/// One value for every joint, or a list of one per joint, for an arm of any
/// joint count: TOML `x = 0.1` or `x = [0.1, 0.2, 0.1]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum JointValues {
    /// The same value on every joint.
    All(f64),
    /// One value per joint.
    Each(Vec<f64>),
}

impl JointValues {
    /// The values for `n` joints, or the count that did not match.
    pub fn for_joints(&self, n: usize) -> Result<Vec<f64>, usize> {
        match self {
            JointValues::All(v) => Ok(vec![*v; n]),
            JointValues::Each(v) if v.len() == n => Ok(v.clone()),
            JointValues::Each(v) => Err(v.len()),
        }
    }
}

/// Sampling, duration and plant integration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RunConfig {
    /// Sample period h (s). Default 0.01 (the paper's).
    pub h: f64,
    /// Simulated time (s). Default: absent, meaning the reference's last time
    /// plus `reference.settle_margin`; the effective configuration written
    /// beside a run always holds the resolved value.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub duration: Option<f64>,
    /// Largest RK4 step of the plant (s); each period is cut into
    /// ceil(h / plant_step) equal sub-steps with the torque held. Default
    /// 1e-3 s (10 sub-steps at h = 10 ms, 1 at h = 1 ms).
    pub plant_step: f64,
}

impl Default for RunConfig {
    fn default() -> Self {
        RunConfig {
            h: 0.01,
            duration: None,
            plant_step: 1e-3,
        }
    }
}

/// The outer loop of the computed-torque law.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum OuterKind {
    /// Constrained predictive control (the paper's). The default.
    #[default]
    Mpc,
    /// u = −Kp e − Kd ė.
    Pd,
    /// u = −Kp e − Ki ∫e − Kd ė.
    Pid,
    /// u = −K x_d with K from the discrete algebraic Riccati equation.
    Lqr,
    /// u = 0: pure feed-forward computed torque.
    None,
    /// Decentralised PD(+I) in torque units that does not trust M:
    /// τ = Kp e + Kd ė (+ Ki ∫e) + the nominal computed torque at u = 0
    /// (ĝ(q) and the feed-forward M̂ q̈_d + N̂); the `[joint_pd]` table.
    JointPd,
}

impl OuterKind {
    /// Every outer loop.
    pub const ALL: [OuterKind; 6] = [
        OuterKind::Mpc,
        OuterKind::Pd,
        OuterKind::Pid,
        OuterKind::Lqr,
        OuterKind::None,
        OuterKind::JointPd,
    ];

    /// The name users type.
    pub fn as_str(self) -> &'static str {
        match self {
            OuterKind::Mpc => "mpc",
            OuterKind::Pd => "pd",
            OuterKind::Pid => "pid",
            OuterKind::Lqr => "lqr",
            OuterKind::None => "none",
            OuterKind::JointPd => "joint-pd",
        }
    }
}

impl std::fmt::Display for OuterKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl std::str::FromStr for OuterKind {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::ALL
            .into_iter()
            .find(|k| k.as_str() == s)
            .ok_or_else(|| {
                format!("unknown outer loop `{s}` (valid: mpc, pd, pid, lqr, none, joint-pd)")
            })
    }
}

/// Where the controller's state estimate comes from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum EstimatorKind {
    /// The steady-state Kalman filter (9) on the augmented model, fed with the
    /// measured joint angles only. The default (the paper's).
    #[default]
    Kalman,
    /// The plant's true joint velocities and the measured angles: an upper
    /// bound on what estimation can give, for comparisons.
    Perfect,
    /// Raw measurements, no filter: the measured error and its backward
    /// difference as the rate (for the noise study).
    Raw,
}

/// Which outer loop, which QP solver, which state estimate.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerConfig {
    /// Outer loop: `mpc` (default), `pd`, `pid`, `lqr`, `none`, `joint-pd`.
    pub outer: OuterKind,
    /// QP solver of the MPC: `active-set`, `clarabel`, `osqp`. Default
    /// [`DEFAULT_SOLVER`].
    pub solver: SolverKind,
    /// State estimate: `kalman` (default), `perfect` or `raw`.
    pub estimator: EstimatorKind,
    /// What the MPC applies when a QP does not end optimal:
    /// `clipped-unconstrained` (default: the unconstrained first move clipped
    /// to the Δu and u bounds) or `hold-previous` (u(k) = u(k−1)).
    pub fallback: FallbackKind,
    /// Samples between a measurement and the moment the command answering
    /// it acts on the robot (outer = "mpc" only). The MPC then plans from
    /// the state predicted that far ahead through the commands already
    /// sent, its Kalman filter takes the command that acts now, and the
    /// computed torque uses the reference that far ahead
    /// (src/control/mpc.rs, control_loop.rs). Default 0: the command acts
    /// from its own sample (the paper's model), as before this key.
    #[serde(skip_serializing_if = "is_zero")]
    pub input_delay: usize,
}

fn is_zero(v: &usize) -> bool {
    *v == 0
}

/// The MPC's move when a QP does not end optimal.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FallbackKind {
    /// The unconstrained first move, clipped to the Δu and u bounds.
    #[default]
    ClippedUnconstrained,
    /// u(k) = u(k−1).
    HoldPrevious,
}

impl Default for ControllerConfig {
    fn default() -> Self {
        ControllerConfig {
            outer: OuterKind::Mpc,
            solver: DEFAULT_SOLVER,
            estimator: EstimatorKind::Kalman,
            fallback: FallbackKind::ClippedUnconstrained,
            input_delay: 0,
        }
    }
}

/// The predictive controller's tuning. Defaults: the paper's (Section 3.4).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MpcConfig {
    /// Prediction horizon p (samples). Default 150.
    pub p: usize,
    /// Control horizon m (moves). Default 6.
    pub m: usize,
    /// Input-move weights R = diag(uwt). Default [60, 60, 60, 65, 60, 60].
    pub uwt: JointVector,
    /// Output weights Q = diag(ywt). Default [50; 6].
    pub ywt: JointVector,
}

impl Default for MpcConfig {
    fn default() -> Self {
        MpcConfig {
            p: 150,
            m: 6,
            uwt: JointVector::from(crate::control::mpc::PAPER_UWT),
            ywt: JointVector::repeat(6, 50.0),
        }
    }
}

/// Whether the output (z = e) constraints may be violated at a price.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ConstraintHardness {
    /// With slack variables and an exact penalty, so the QP is always
    /// feasible. The default for output constraints.
    #[default]
    Soft,
    /// As stated; an infeasible QP is reported, never silently relaxed.
    Hard,
}

/// The MPC constraints (21), constant over the horizon, per joint. A bound
/// of ±inf (TOML `inf`, `-inf`) on a joint emits no rows for it. The
/// defaults are the bounds of the project's reference QPs
/// (`tests/fixtures/qp/`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ConstraintsConfig {
    /// Lower bound on u (rad/s²). Default −50.
    pub u_min: JointVector,
    /// Upper bound on u (rad/s²). Default 50: twice the largest feed-forward
    /// acceleration the default reference filter asks for on a 1 rad step
    /// (25 rad/s²), so the correction can match the feed-forward.
    pub u_max: JointVector,
    /// Bound on |Δu| per sample [rad/s² per sample]. Default 10.
    pub du_max: JointVector,
    /// Lower bound on the predicted error z = e (rad). Default −0.05.
    pub z_min: JointVector,
    /// Upper bound on the predicted error z = e (rad). Default 0.05 rad
    /// (≈ 3°): keep the arm near its reference.
    pub z_max: JointVector,
    /// `soft` (default) or `hard` output constraints.
    pub z_hardness: ConstraintHardness,
    /// ℓ1 weight ρ₁ of the soft-constraint penalty ρ₁Σs + ρ₂Σs². Default:
    /// absent, meaning max(1000·max(ywt)·p, 4·max_j uwt_j·du_max_j/(h²/2))
    /// (5.2e7 at the paper's tuning, 5.2e9 at h = 1 ms): twice a bound on
    /// the hard problem's output multipliers that holds while the first move
    /// is inside its own bounds, so the slack is zero whenever the hard
    /// problem is feasible short of its edge (src/control/constraints.rs
    /// derives the bound).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub slack_linear: Option<f64>,
    /// ℓ2 weight ρ₂. Default: absent, meaning max(ywt)·p. Give both or
    /// neither.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub slack_quadratic: Option<f64>,
    /// Bound the moves, every sample, so that the torque change they cause
    /// through the model's M(q) stays within this share of the robot's
    /// torque-rate limit (`safety.torque_rate_limit` × h) on every joint:
    /// |Δu_j| ≤ d_j with Σ_j |M_ij| d_j ≤ share · rate · h (and never above
    /// `du_max`, which must then be finite). In (0, 1]; the rest of the
    /// limit is left for the feed-forward's change. Default: absent, no
    /// such bound (outer = "mpc" only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub torque_rate_share: Option<f64>,
}

impl Default for ConstraintsConfig {
    fn default() -> Self {
        ConstraintsConfig {
            u_min: JointVector::repeat(6, -50.0),
            u_max: JointVector::repeat(6, 50.0),
            du_max: JointVector::repeat(6, 10.0),
            z_min: JointVector::repeat(6, -0.05),
            z_max: JointVector::repeat(6, 0.05),
            z_hardness: ConstraintHardness::Soft,
            slack_linear: None,
            slack_quadratic: None,
            torque_rate_share: None,
        }
    }
}

/// The steady-state Kalman filter (9) on the augmented model (26)-(27).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct KalmanConfig {
    /// σ_w: standard deviation of the per-sample change of the acceleration
    /// disturbance w of (6) [rad/s²]: how much the linearised error dynamics
    /// ë = u are trusted. Default 1.
    pub process_std: f64,
    /// σ_v: standard deviation of the measured joint angles (rad). Default
    /// 1e-4 (about one encoder count of a PUMA joint).
    pub measurement_std: f64,
}

impl Default for KalmanConfig {
    fn default() -> Self {
        KalmanConfig {
            process_std: 1.0,
            measurement_std: 1e-4,
        }
    }
}

/// PD outer loop: u = −Kp e − Kd ė.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PdConfig {
    /// Kp (1/s²). Default 100 (ωn = 10 rad/s).
    pub kp: JointVector,
    /// Kd (1/s). Default 20 (critically damped).
    pub kd: JointVector,
}

impl Default for PdConfig {
    fn default() -> Self {
        PdConfig {
            kp: JointVector::repeat(6, 100.0),
            kd: JointVector::repeat(6, 20.0),
        }
    }
}

/// The `joint-pd` outer loop: τ = Kp e + Kd ė + Ki ∫e dt + the nominal
/// computed torque at u = 0, gains in torque units per joint, so that a
/// poor M(q) scales nothing (what runs the identification experiment).
///
/// A gain left out is derived per joint from its effort limit E_j
/// (`saturation.tau_max`: the URDF's `<limit effort>`, or the PUMA 560's
/// peak torques) and the reference's half-range A_j: Kp = E_j / max(0.1 A_j,
/// 0.05 rad), full effort at an error of a tenth of the motion; Kd =
/// min(0.05 s, 2 h) · Kp; Ki = 0. Its rate is the backward difference of
/// the measured error unless `controller.estimator` is `perfect` (the
/// robot's own q̇): the Kalman filter's model ë = u does not hold for it.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct JointPdConfig {
    /// Kp [N·m/rad or N/m]: one value, or one per joint.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub kp: Option<JointVector>,
    /// Kd [N·m·s/rad or N·s/m].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub kd: Option<JointVector>,
    /// Ki [N·m/(rad·s) or N/(m·s)]. Default 0 (no integral action).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ki: Option<JointVector>,
}

/// PID outer loop: u = −Kp e − Ki ∫e dt − Kd ė.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PidConfig {
    /// Kp (1/s²). Default 300.
    pub kp: JointVector,
    /// Ki (1/s³). Default 1000.
    pub ki: JointVector,
    /// Kd (1/s). Default 30 (with the others: a triple pole at −10 rad/s).
    pub kd: JointVector,
}

impl Default for PidConfig {
    fn default() -> Self {
        PidConfig {
            kp: JointVector::repeat(6, 300.0),
            ki: JointVector::repeat(6, 1000.0),
            kd: JointVector::repeat(6, 30.0),
        }
    }
}

/// LQR outer loop: u = −K [e; ė], K from the DARE of the discretised error
/// model (24) with cost Σ eᵀQ_e e + ėᵀQ_v ė + uᵀRu.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LqrConfig {
    /// Diagonal of Q_e (1/rad²). Default 1e4.
    pub q_position: JointVector,
    /// Diagonal of Q_v (s²/rad²). Default 0.
    pub q_velocity: JointVector,
    /// Diagonal of R [s⁴/rad²]. Default 1 (with Q_e = 1e4: about
    /// ωn = 10 rad/s, ζ = 0.71 in continuous time).
    pub r: JointVector,
}

impl Default for LqrConfig {
    fn default() -> Self {
        LqrConfig {
            q_position: JointVector::repeat(6, 1e4),
            q_velocity: JointVector::repeat(6, 0.0),
            r: JointVector::repeat(6, 1.0),
        }
    }
}

/// Which friction terms a model has.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FrictionSetting {
    /// Viscous and Coulomb. The default.
    #[default]
    Full,
    /// Viscous only.
    Viscous,
    /// None.
    None,
}

/// A scalar for every joint, or one value per joint (joint 1 first): TOML
/// `x = 1.3` or `x = [1, 1, 1.3, 1, 1, 1]`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum PerJoint {
    /// The same value on every joint.
    All(f64),
    /// One value per joint.
    Each(JointVector),
}

impl PerJoint {
    /// The values for `n` joints (a list is used as given: the
    /// configuration checks its length).
    pub fn values(&self, n: usize) -> JointVector {
        match *self {
            PerJoint::All(v) => JointVector::repeat(n, v),
            PerJoint::Each(v) => v,
        }
    }
}

/// How the plant's Coulomb friction behaves through q̇ = 0
/// (`crate::sim::friction` documents each law).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CoulombLaw {
    /// Saturated linear ramp over ±`coulomb_band` (the default; the
    /// controller's own model).
    #[default]
    Ramp,
    /// |G|Tc± · tanh(q̇/`coulomb_band`).
    Tanh,
    /// Exact Coulomb with stiction (Karnopp): a joint at rest stays at rest
    /// while the torque on it is within `stiction_ratio`·Tc, kinetic level Tc
    /// once it slides; velocity reversals are located inside the RK4 steps.
    StickSlip,
    /// Stribeck curve (Tc + (Fs − Tc)·exp(−(q̇/vs)²)) with Fs =
    /// `stiction_ratio`·Tc and vs = `stribeck_velocity`, through zero on the
    /// ramp of `coulomb_band`.
    Stribeck,
    /// LuGre: one bristle state per joint, integrated with the plant; its
    /// steady state is the Stribeck curve.
    Lugre,
}

impl CoulombLaw {
    /// Every law.
    pub const ALL: [CoulombLaw; 5] = [
        CoulombLaw::Ramp,
        CoulombLaw::Tanh,
        CoulombLaw::StickSlip,
        CoulombLaw::Stribeck,
        CoulombLaw::Lugre,
    ];

    /// The name in configuration files.
    pub fn as_str(self) -> &'static str {
        match self {
            CoulombLaw::Ramp => "ramp",
            CoulombLaw::Tanh => "tanh",
            CoulombLaw::StickSlip => "stick-slip",
            CoulombLaw::Stribeck => "stribeck",
            CoulombLaw::Lugre => "lugre",
        }
    }
}

/// The simulated arm: the PUMA 560 of Corke & Armstrong-Hélouvry, and how it
/// may differ from the controller's model. Every mismatch field's default
/// changes nothing.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlantConfig {
    /// Friction of the plant. Default `full`.
    pub friction: FrictionSetting,
    /// How Coulomb friction passes through q̇ = 0: `ramp` (default),
    /// `tanh`, `stick-slip`, `stribeck` or `lugre`.
    pub coulomb: CoulombLaw,
    /// Half-width δ of the velocity band of the `ramp`, `tanh` and
    /// `stribeck` laws (rad/s). Default 0.01: RK4 at the default plant step
    /// stays stable (h·λ_max(M⁻¹·|G|Tc/δ) ≈ 1 < 2.78 at 1 ms) and outside the
    /// band the ramp is the toolbox's friction exactly.
    pub coulomb_band: f64,
    /// Factor on the plant's Coulomb levels Tc± (scalar or per joint).
    /// Default 1.
    pub coulomb_scale: PerJoint,
    /// Factor on the plant's viscous coefficients B (scalar or per joint).
    /// Default 1.
    pub viscous_scale: PerJoint,
    /// Static (breakaway) level over the Coulomb level, Fs/Tc, of the
    /// `stick-slip`, `stribeck` and `lugre` laws. Default 1.5 (the ratio of
    /// Canudas de Wit et al. 1995's example).
    pub stiction_ratio: f64,
    /// Stribeck velocity vs of the `stribeck` and `lugre` laws (rad/s).
    /// Default 0.01 (the upper end of 1e-3–1e-2 rad/s reported for geared
    /// joints, Armstrong-Hélouvry et al. 1994).
    pub stribeck_velocity: f64,
    /// LuGre: bristle deflection at the Coulomb level, z_c = Tc/σ0 (rad),
    /// which sets σ0 = Tc/z_c per joint. Default 1e-4 rad.
    pub lugre_presliding: f64,
    /// LuGre: damping ratio ζ of the presliding mode, which sets
    /// σ1 = 2ζ√(σ0·M_jj(q0)). Default 0.5 (Canudas de Wit et al.'s σ1 = √σ0
    /// for a unit mass). σ2 is the plant's viscous coefficient.
    pub lugre_damping: f64,
    /// The command takes effect this long after its sample (s); the previous
    /// torque acts until then. Default 0 (the paper's loop).
    pub input_delay: f64,
    /// Standard deviation of a Gaussian actuator torque noise, drawn per
    /// sample and held (N·m; scalar or per joint). Default 0.
    pub torque_noise_std: PerJoint,
    /// Factor on every link mass and inertia of the plant (the controller's
    /// is `model.inertia_scale`). Default 1.
    pub inertia_scale: f64,
    /// Point-mass payload at the tip (kg), unknown to the controller unless
    /// `model.payload_mass` says so. Default 0.
    pub payload_mass: f64,
    /// Payload position in the tip frame (m), the frame `dynamics
    /// --quantity pose` gives: the PUMA 560's flange (its link-6 DH frame),
    /// a URDF arm's tip link (`robot.tip`). Default [0, 0, 0].
    pub payload_offset: [f64; 3],
    /// Factor on the plant's joint-side armature (scalar or per joint).
    /// Default 1.
    pub armature_scale: PerJoint,
    /// Armature added to the plant's (after the scale), unknown to the
    /// controller [kg·m² or kg; scalar or per joint]. Default 0.
    pub extra_armature: PerJoint,
    /// Coulomb level added to the plant's, both directions (Tc⁺ += c, Tc⁻
    /// −= c), unknown to the controller [N·m or N]. Default 0.
    pub extra_coulomb: PerJoint,
    /// Viscous coefficient added to the plant's [N·m·s/rad or N·s/m].
    /// Default 0.
    pub extra_viscous: PerJoint,
    /// A constant torque the plant's joints need beyond their dynamics
    /// (M q̈ + N + offset = τ) [N·m or N]. Default 0.
    pub torque_offset: PerJoint,
}

impl Default for PlantConfig {
    fn default() -> Self {
        PlantConfig {
            friction: FrictionSetting::Full,
            coulomb: CoulombLaw::Ramp,
            coulomb_band: 0.01,
            coulomb_scale: PerJoint::All(1.0),
            viscous_scale: PerJoint::All(1.0),
            stiction_ratio: 1.5,
            stribeck_velocity: 0.01,
            lugre_presliding: 1e-4,
            lugre_damping: 0.5,
            input_delay: 0.0,
            torque_noise_std: PerJoint::All(0.0),
            inertia_scale: 1.0,
            payload_mass: 0.0,
            payload_offset: [0.0; 3],
            armature_scale: PerJoint::All(1.0),
            extra_armature: PerJoint::All(0.0),
            extra_coulomb: PerJoint::All(0.0),
            extra_viscous: PerJoint::All(0.0),
            torque_offset: PerJoint::All(0.0),
        }
    }
}

/// The controller's model of the arm: the PUMA 560 with optional mismatch,
/// and how it compensates friction.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ModelConfig {
    /// Friction the controller compensates. Default `full` (matched).
    pub friction: FrictionSetting,
    /// Half-width δ of the ramp through q̇ = 0 of the compensated Coulomb
    /// friction (rad/s). Default 0.01 (the plant's default).
    pub coulomb_band: f64,
    /// Velocity the friction compensation is evaluated at: `estimated`
    /// (default) or `desired`.
    pub friction_velocity: FrictionVelocity,
    /// Fraction of the Coulomb level compensated, in [0, 1]. Default 1.
    pub coulomb_gain: f64,
    /// Factor on every link mass and inertia of the controller's model.
    /// Default 1 (matched).
    pub inertia_scale: f64,
    /// Payload the controller believes is at the tip (kg). Default 0.
    pub payload_mass: f64,
    /// Its position in the tip frame (m), as `plant.payload_offset`.
    /// Default [0, 0, 0].
    pub payload_offset: [f64; 3],
}

impl Default for ModelConfig {
    fn default() -> Self {
        ModelConfig {
            friction: FrictionSetting::Full,
            coulomb_band: 0.01,
            friction_velocity: FrictionVelocity::Estimated,
            coulomb_gain: 1.0,
            inertia_scale: 1.0,
            payload_mass: 0.0,
            payload_offset: [0.0; 3],
        }
    }
}

/// Measurement noise and encoder quantisation of the joint angles.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NoiseConfig {
    /// Seed of the ChaCha8 generator of the noise. Default 0.
    pub seed: u64,
    /// Standard deviation of Gaussian noise on each measured angle (rad).
    /// Default 0 (none).
    pub position_std: JointVector,
    /// Encoder resolution [rad per count]; the measurement is rounded to a
    /// multiple of it (after the noise). 0 = no quantisation (default).
    pub encoder_resolution: JointVector,
}

impl Default for NoiseConfig {
    fn default() -> Self {
        NoiseConfig {
            seed: 0,
            position_std: JointVector::repeat(6, 0.0),
            encoder_resolution: JointVector::repeat(6, 0.0),
        }
    }
}

/// The time profile of the disturbance torque.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DisturbanceKind {
    /// No disturbance (default).
    #[default]
    None,
    /// τ_d from t = 0.
    Constant,
    /// τ_d from t = `start` on.
    Step,
}

/// Disturbance torque τ_d in M q̈ + N + τ_d = τ (1).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DisturbanceConfig {
    /// `none` (default), `constant` or `step`.
    pub kind: DisturbanceKind,
    /// τ_d (N·m). Default zeros.
    pub torque: JointVector,
    /// Onset of a `step` (s). Default 0.
    pub start: f64,
}

impl Default for DisturbanceConfig {
    fn default() -> Self {
        DisturbanceConfig {
            kind: DisturbanceKind::None,
            torque: JointVector::repeat(6, 0.0),
            start: 0.0,
        }
    }
}

/// Actuator torque saturation: the commanded torque is clipped to ±tau_max
/// before it reaches the plant, and the clipping is recorded.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SaturationConfig {
    /// Clip or not. Default false (none, as in the paper).
    pub enabled: bool,
    /// Limits (N·m). Default [`PUMA560_PEAK_TORQUE`].
    pub tau_max: JointVector,
}

impl Default for SaturationConfig {
    fn default() -> Self {
        SaturationConfig {
            enabled: false,
            tau_max: JointVector::from(PUMA560_PEAK_TORQUE),
        }
    }
}

/// Actuator torque limits inside the predictive controller: the MPC bounds
/// the torque of the computed-torque law over its control horizon
/// (`crate::control::torque`), instead of the amplifier clipping it after the
/// fact (`[saturation]`). Used by `outer = "mpc"` only.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TorqueConfig {
    /// Bound the torque in the QP. Default false (the paper's controller).
    pub enabled: bool,
    /// Upper torque limit per joint [N·m]. Default [`PUMA560_PEAK_TORQUE`].
    /// `inf` on a joint: no upper bound there.
    pub torque_max: JointVector,
    /// Lower torque limit per joint [N·m]. Default −[`PUMA560_PEAK_TORQUE`].
    pub torque_min: JointVector,
    /// `soft` (default: one slack per joint and direction with an exact
    /// penalty, so the QP stays feasible; the slack is zero whenever the hard
    /// problem is feasible) or `hard`.
    pub hardness: ConstraintHardness,
    /// ℓ1 weight ρ₁ of the soft penalty. Default: absent, meaning
    /// 1000·max(ywt)·p (the output constraints' floor; the torque rows'
    /// multipliers stay well below it). Give both or neither.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub slack_linear: Option<f64>,
    /// ℓ2 weight ρ₂. Default: absent, meaning max(ywt)·p.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub slack_quadratic: Option<f64>,
    /// Where M(q) and N(q, q̇) of the rows are evaluated:
    /// `predicted-trajectory` (default: along the motion the previous plan
    /// predicts; m evaluations per sample) or `held-state` (at the current
    /// state for every move; one evaluation).
    pub linearisation: TorqueLinearisation,
    /// Moves that get torque rows, i = 0..moves−1. Default: absent, meaning
    /// m − 1 (the last move stands for the held tail of the prediction).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub moves: Option<usize>,
    /// Penalise the change of u minus the correction the reference's own
    /// feed-forward torque needs to be feasible, rather than of u. Default
    /// true (identical to the paper's penalty whenever the feed-forward is
    /// feasible).
    pub feasibility_feedforward: bool,
}

impl Default for TorqueConfig {
    fn default() -> Self {
        TorqueConfig {
            enabled: false,
            torque_max: JointVector::from(PUMA560_PEAK_TORQUE),
            torque_min: -JointVector::from(PUMA560_PEAK_TORQUE),
            hardness: ConstraintHardness::Soft,
            slack_linear: None,
            slack_quadratic: None,
            linearisation: TorqueLinearisation::PredictedTrajectory,
            moves: None,
            feasibility_feedforward: true,
        }
    }
}

/// `run-hw`'s own safety monitor (src/hw/safety.rs): any limit crossed sends
/// STOP and ends the run with a one-line reason and a non-zero exit code.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SafetyConfig {
    /// Stop when a joint comes within this distance of its limit (the
    /// PUMA 560's qlim) [rad]. Default 0.05 (≈ 2.9°).
    pub joint_limit_margin: f64,
    /// |q̇| per joint [rad/s] (measured, or the controller's estimate for an
    /// encoder-only robot). Default 3.0 each: the parameter set has no
    /// velocity limits; 3 rad/s is twice what the shipped references ask.
    pub velocity_limit: JointVector,
    /// |τ| commanded per joint [N·m] (the command is not sent). Default
    /// [`PUMA560_PEAK_TORQUE`].
    pub torque_limit: JointVector,
    /// |q_ref − q| per joint [rad; m for a prismatic joint]. Default 0.2
    /// rad ([`PRISMATIC_TRACKING_ERROR_LIMIT`] for a prismatic joint).
    pub tracking_error_limit: JointVector,
    /// Stop when no State came for this many periods. Default 5.
    pub state_timeout_periods: u32,
    /// Stop when ENABLE has been sent for this many periods and the robot
    /// still does not report ENABLED. Default 10.
    pub not_enabled_periods: u32,
    /// A controller step (State received → Command sent) longer than this
    /// fraction of h overruns its budget. Default 0.8 (the robot waits 0.9·h).
    pub deadline_budget: f64,
    /// Stop after this many overruns in a row; 0 only counts them. Default 5
    /// (the robot's own default watchdog).
    pub overruns_to_stop: u32,
    /// How long the hello is resent before giving up on the robot [s].
    /// Default 2.
    pub handshake_timeout: f64,
    /// Stop when more than this many of the last 100 periods went
    /// unanswered (their States lost, or skipped for a newer one), however
    /// spread. Default 20; at most 100 (100 never stops).
    pub lost_periods_limit: u32,
    /// The largest change of the commanded torque the Franka link lets
    /// leave, N·m/s (libfranka's `limitRate`); 0 lets any step through
    /// (libfranka's `limit_rate = false`). Absent: 1000, the robot's own
    /// limit. Only the Franka link uses it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub torque_rate_limit: Option<f64>,
}

/// The default of `safety.torque_rate_limit`, N·m/s: libfranka's
/// `kMaxTorqueRate` (`limitRate`), the Franka's own limit.
pub const DEFAULT_TORQUE_RATE_LIMIT: f64 = 1000.0;

/// The tracking-error limit of a prismatic joint [m]: 0.05, what the
/// revolute default of 0.2 rad is at a quarter-metre lever.
pub const PRISMATIC_TRACKING_ERROR_LIMIT: f64 = 0.05;

/// The velocity limit of a prismatic joint whose URDF gives none [m/s]:
/// 0.5, as 3 rad/s (the revolute default) is at a sixth of a metre.
pub const PRISMATIC_VELOCITY_LIMIT: f64 = 0.5;

impl Default for SafetyConfig {
    fn default() -> Self {
        SafetyConfig {
            joint_limit_margin: 0.05,
            velocity_limit: JointVector::repeat(6, 3.0),
            torque_limit: JointVector::from(PUMA560_PEAK_TORQUE),
            tracking_error_limit: JointVector::repeat(6, 0.2),
            state_timeout_periods: 5,
            not_enabled_periods: 10,
            deadline_budget: 0.8,
            overruns_to_stop: 5,
            handshake_timeout: 2.0,
            lost_periods_limit: 20,
            torque_rate_limit: None,
        }
    }
}
