//! What a configuration runs: the one place that turns a configuration into
//! the arm, the reference, the control loop and the plant (or, for a robot
//! link, the loop and the arm the robot is checked against).
//!
//! Every entry point builds an [`Assembly`]: `simulate`, `tune`, `study`,
//! `bench-qp`, `run-hw`, `serve-sim` and the Python package. It reads the
//! configuration's tables once, here, and hands out built objects;
//! [`crate::sim::closed_loop`] then only runs the loop on what it is given
//! ([`ClosedLoop`]), and reads no configuration itself.
//!
//! ```no_run
//! use puma_mpc::assembly::Assembly;
//! use puma_mpc::config::{Config, Overrides};
//!
//! let (effective, reference) =
//!     Assembly::resolve(Config::default(), "defaults".into(), &Overrides::default(), None)?;
//! let record = Assembly::of(&effective).run(&effective, &reference)?;
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use std::path::Path;

use nalgebra::Vector3;

use crate::config::{
    self, Config, ConfigError, ConstraintHardness, CoulombLaw, EffectiveConfig, EstimatorKind,
    FallbackKind, FrictionSetting, OuterKind, Overrides,
};
use crate::control::computed_torque::FrictionCompensation;
use crate::control::constraints::{ConstraintSpec, OutputConstraints, SoftPenalty};
use crate::control::control_loop::{ControlError, ControlLoop, ControlLoopSettings, Estimation};
use crate::control::kalman::KalmanSettings;
use crate::control::mpc::{FallbackPolicy, MpcSettings, MpcTuning, StateEstimation};
use crate::control::outer_loops::OuterLoopSettings;
use crate::control::torque::{TorqueConstraintKind, TorqueLimits};
use crate::qp::QpSettings;
use crate::reference::{Reference, ReferenceError};
use crate::robot::{Arm, CoulombModel, Friction, JointTerms, JointVector};
use crate::sim::closed_loop::{run_loop, ClosedLoop, SimError};
use crate::sim::friction::{LuGre, PlantFriction};
use crate::sim::plant::{Disturbance, JointSensor, Plant};
use crate::sim::record::{
    JudgedLimits, RecordBounds, RunEnd, RunRecord, SampleSink, Summary, SummaryAccumulator,
};

/// A reference given as CSV bytes rather than a file (e.g. built from an
/// array): `label` stands for the file in errors and becomes
/// `reference.file` of the effective configuration.
#[derive(Clone, Copy, Debug)]
pub struct ReferenceText<'a> {
    /// The CSV, header first, in either form of [`crate::reference`].
    pub csv: &'a [u8],
    /// What errors call it.
    pub label: &'a str,
}

/// Why a configuration could not be assembled.
#[derive(Debug, thiserror::Error)]
pub enum AssemblyError {
    /// A bad configuration file or value.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// A bad reference file.
    #[error(transparent)]
    Reference(#[from] ReferenceError),
}

/// A validated configuration with its arm loaded: everything a run builds
/// comes from here.
#[derive(Clone, Debug)]
pub struct Assembly {
    config: Config,
    arm: Arm,
}

impl Assembly {
    /// The assembly of `config`, loading its arm (the `[robot]` table; a
    /// URDF is read once per process and cached).
    pub fn new(config: &Config, origin: &str) -> Result<Assembly, ConfigError> {
        Ok(Assembly {
            arm: config::robot(config, origin)?,
            config: config.clone(),
        })
    }

    /// The assembly of a configuration already validated (an
    /// [`EffectiveConfig`], whose arm `config::validate` loaded): this
    /// cannot fail for one, and an unvalidated configuration with an
    /// unreadable URDF is a caller's bug.
    pub fn of(config: &EffectiveConfig) -> Assembly {
        Assembly::of_validated(config.config())
    }

    /// As [`Assembly::of`], for a bare [`Config`] that the caller validated.
    pub fn of_validated(config: &Config) -> Assembly {
        Assembly::new(config, "configuration")
            .unwrap_or_else(|e| panic!("the configuration was not validated: {e}"))
    }

    /// The effective configuration and reference of `config` (read from
    /// `origin`, which errors name) with `overrides` applied: validated, the
    /// reference read (from `reference` when given, else the file the
    /// configuration names) and the duration resolved. What `simulate`,
    /// `tune`'s base, and the Python `simulate` start from.
    pub fn resolve(
        mut config: Config,
        origin: String,
        overrides: &Overrides,
        reference: Option<ReferenceText<'_>>,
    ) -> Result<(EffectiveConfig, Reference), AssemblyError> {
        overrides.apply(&mut config);
        if let Some(text) = &reference {
            config.reference.file = text.label.to_string();
        }
        let origin = if *overrides == Overrides::default() {
            origin
        } else {
            format!("{origin} with {}", overrides.flags())
        };
        config::validate(&config, &origin)?;
        let assembly = Assembly::of_validated(&config);
        let reference = match reference {
            None => assembly.reference()?,
            Some(text) => Reference::from_csv_bytes(
                text.csv,
                text.label,
                &assembly.arm.joint_limits(),
                &config.reference,
            )?,
        };
        let mut warnings = Vec::new();
        let hash = reference.sha256();
        if !hash.is_empty() {
            if let Some(want) = &config.reference.sha256 {
                if !want.eq_ignore_ascii_case(hash) {
                    warnings.push(format!(
                        "{}: the reference changed since {origin} was written \
                         (reference.sha256 {want}, the file now {hash}); the run reads it as it is now",
                        config.reference.file
                    ));
                }
            }
            config.reference.sha256 = Some(hash.to_string());
        }
        match config.run.duration {
            // A duration given on the command line is meant; one pinned in
            // a file (a run's config.toml) may be older than the reference.
            Some(d) if overrides.duration.is_none() && reference.end_time() > d => {
                warnings.push(format!(
                    "{}: the reference runs to t = {} s, past run.duration = {d} s of {origin}; \
                     the run stops at {d} s (--duration sets another)",
                    config.reference.file,
                    reference.end_time()
                ))
            }
            _ => {}
        }
        let mut effective = EffectiveConfig::new(config, reference.end_time(), &origin)?;
        for w in warnings {
            effective.warn(w);
        }
        Ok((effective, reference))
    }

    /// [`Assembly::resolve`] of configuration files layered
    /// ([`config::load_layered`]: later ones override earlier ones field by
    /// field; none, the defaults), as `simulate --config A --config B`
    /// reads them.
    pub fn load(
        config_files: &[impl AsRef<Path>],
        overrides: &Overrides,
    ) -> Result<(EffectiveConfig, Reference), AssemblyError> {
        let (config, origin) = config::load_layered(config_files)?;
        Assembly::resolve(config, origin, overrides, None)
    }

    /// The configuration.
    pub fn config(&self) -> &Config {
        &self.config
    }

    /// The configured arm, as the `[robot]` table gives it (no plant or
    /// model perturbation).
    pub fn arm(&self) -> &Arm {
        &self.arm
    }

    /// The reference file the configuration names, checked against the
    /// arm's joint limits.
    pub fn reference(&self) -> Result<Reference, ReferenceError> {
        Reference::from_csv(
            Path::new(&self.config.reference.file),
            &self.arm.joint_limits(),
            &self.config.reference,
        )
    }

    /// The simulated arm: the configured arm with the plant's inertia
    /// scale, friction scales, payload, and the armature and friction it
    /// has beyond the configured arm's (`plant.armature_scale`,
    /// `extra_armature`, `extra_coulomb`, `extra_viscous`).
    pub fn plant_arm(&self) -> Arm {
        let p = &self.config.plant;
        let n = self.arm.dof();
        let (scale, armature, coulomb, viscous) = (
            p.armature_scale.values(n),
            p.extra_armature.values(n),
            p.extra_coulomb.values(n),
            p.extra_viscous.values(n),
        );
        self.arm
            .with_scaled_inertia(p.inertia_scale)
            .with_scaled_friction(&p.coulomb_scale.values(n), &p.viscous_scale.values(n))
            .with_payload(p.payload_mass, Vector3::from(p.payload_offset))
            .with_joint_terms(&JointTerms {
                armature_scale: &scale,
                armature: &armature,
                coulomb: &coulomb,
                viscous: &viscous,
            })
    }

    /// The plant's Coulomb law, scaled to `arm` at rest at `q0` (LuGre's
    /// σ0 and σ1 depend on both).
    pub fn plant_friction(&self, arm: &Arm, q0: &JointVector) -> PlantFriction {
        let p = &self.config.plant;
        let band = p.coulomb_band;
        match p.coulomb {
            CoulombLaw::Ramp => CoulombModel::Ramp {
                velocity_band: band,
            }
            .into(),
            CoulombLaw::Tanh => CoulombModel::Tanh {
                velocity_band: band,
            }
            .into(),
            CoulombLaw::Stribeck => CoulombModel::Stribeck {
                velocity_band: band,
                stiction_ratio: p.stiction_ratio,
                stribeck_velocity: p.stribeck_velocity,
            }
            .into(),
            CoulombLaw::StickSlip => PlantFriction::StickSlip {
                stiction_ratio: p.stiction_ratio,
            },
            CoulombLaw::Lugre => PlantFriction::LuGre(LuGre::scaled(
                arm,
                q0,
                p.lugre_presliding,
                p.lugre_damping,
                p.stiction_ratio,
                p.stribeck_velocity,
            )),
        }
    }

    /// The plant at rest at `q0`: arm, friction law, RK4 step, command
    /// delay and actuator noise.
    pub fn plant(&self, q0: JointVector) -> Plant {
        let c = &self.config;
        let arm = self.plant_arm();
        let law = self.plant_friction(&arm, &q0);
        let noise = c.plant.torque_noise_std.values(q0.len());
        let offset = c.plant.torque_offset.values(q0.len());
        Plant::new(arm, friction(c.plant.friction), law, c.run.plant_step, q0)
            .with_input_delay(c.plant.input_delay, c.run.h)
            .with_torque_noise(&noise, c.noise.seed)
            .with_torque_offset(&offset)
    }

    /// The controller's model of the arm: the configured arm with the
    /// model's inertia scale and payload.
    pub fn model_arm(&self) -> Arm {
        let m = &self.config.model;
        self.arm
            .with_scaled_inertia(m.inertia_scale)
            .with_payload(m.payload_mass, Vector3::from(m.payload_offset))
    }

    /// The MPC's settings (`[mpc]`, `[constraints]`, `[kalman]`,
    /// `[torque]`, the solver and the fallback).
    pub fn mpc_settings(&self) -> MpcSettings {
        mpc_settings(&self.config)
    }

    /// The control loop's settings: the outer loop, the estimator and the
    /// computed-torque model.
    pub fn control_loop_settings(&self) -> ControlLoopSettings {
        let c = &self.config;
        let outer = match c.controller.outer {
            OuterKind::Mpc => OuterLoopSettings::Mpc(Box::new(self.mpc_settings())),
            OuterKind::Pd => OuterLoopSettings::Pd {
                kp: c.pd.kp,
                kd: c.pd.kd,
            },
            OuterKind::Pid => OuterLoopSettings::Pid {
                kp: c.pid.kp,
                ki: c.pid.ki,
                kd: c.pid.kd,
            },
            OuterKind::Lqr => OuterLoopSettings::Lqr {
                q_position: c.lqr.q_position,
                q_velocity: c.lqr.q_velocity,
                r: c.lqr.r,
            },
            OuterKind::None => OuterLoopSettings::None,
            OuterKind::JointPd => {
                let (kp, kd, ki) = self.joint_pd_gains();
                OuterLoopSettings::JointPd { kp, kd, ki }
            }
        };
        ControlLoopSettings {
            h: c.run.h,
            outer,
            estimation: match c.controller.estimator {
                EstimatorKind::Kalman => Estimation::Kalman(kalman_settings(c)),
                EstimatorKind::Perfect => Estimation::Perfect,
                EstimatorKind::Raw => Estimation::FiniteDifference,
            },
            model: self.model_arm(),
            model_friction: friction(c.model.friction),
            // The controller's Coulomb treatment: its ramp through q̇ = 0.
            coulomb: CoulombModel::Ramp {
                velocity_band: c.model.coulomb_band,
            },
            friction_compensation: FrictionCompensation {
                velocity: c.model.friction_velocity,
                coulomb_gain: c.model.coulomb_gain,
            },
            torque_rate_step: torque_rate_step(c),
        }
    }

    /// The `joint-pd` gains (Kp, Kd, Ki) in torque units: the `[joint_pd]`
    /// table's, and where it gives none, derived per joint from the effort
    /// limit E (`saturation.tau_max`) and the reference's half-range A:
    /// Kp = E / max(0.1 A, 0.05 rad), Kd = min(0.05 s, 2 h) · Kp (a
    /// shorter derivative time at a longer period, which the rate's
    /// backward difference lags by h/2), Ki = 0. The
    /// reference is the configured file; one that cannot be read counts as
    /// A = 0 (the floor).
    pub fn joint_pd_gains(&self) -> (JointVector, JointVector, JointVector) {
        let c = &self.config;
        let n = self.arm.dof();
        let given = |v: &Option<JointVector>| {
            v.map(|v| crate::control::constraints::resize_uniform(&v, n).unwrap_or(v))
        };
        let (kp, kd, ki) = (
            given(&c.joint_pd.kp),
            given(&c.joint_pd.kd),
            given(&c.joint_pd.ki),
        );
        let kp = kp.unwrap_or_else(|| {
            let half_range = self
                .reference()
                .map(|r| r.half_range())
                .unwrap_or_else(|_| JointVector::zeros(n));
            let effort = crate::control::constraints::resize_uniform(&c.saturation.tau_max, n)
                .unwrap_or(c.saturation.tau_max);
            JointVector::from_fn(n, |j| {
                let a = half_range.get(j).copied().unwrap_or(0.0);
                effort[j] / (0.1 * a).max(0.05)
            })
        });
        let kd = kd.unwrap_or_else(|| kp * (2.0 * c.run.h).min(0.05));
        let ki = ki.unwrap_or_else(|| JointVector::zeros(n));
        (kp, kd, ki)
    }

    /// The control loop (estimate → outer loop → computed torque), set up.
    pub fn control_loop(&self) -> Result<ControlLoop, ControlError> {
        ControlLoop::new(&self.control_loop_settings())
    }

    /// The bounds a run's record is judged against.
    pub fn record_bounds(&self) -> RecordBounds {
        record_bounds(&self.config)
    }

    /// Everything the closed loop runs for `n` samples of `reference`: the
    /// control loop, the plant at the reference's start, the sensors, the
    /// disturbance and the saturation. The reference is checked against
    /// the joint limits at every sample first.
    pub fn closed_loop<'r>(
        &self,
        reference: &'r Reference,
        n: usize,
    ) -> Result<ClosedLoop<'r>, SimError> {
        let c = &self.config;
        reference.check_sampled_limits(c.run.h, n, &self.arm.joint_limits(), &c.reference.file)?;
        let control = self.control_loop()?;
        let joints = control.joints();
        Ok(ClosedLoop {
            control,
            plant: self.plant(reference.start()),
            sensor: JointSensor::new(&c.noise),
            disturbance: Disturbance::new(&c.disturbance, joints),
            saturation: c.saturation.enabled.then_some(c.saturation.tau_max),
            perfect_velocity: c.controller.estimator == EstimatorKind::Perfect,
            reference,
            h: c.run.h,
            samples: n,
            // The torque rows' m moves, which start d samples ahead under
            // an input delay d, and the feed-forward d ahead: m + d points.
            preview: c.mpc.m + c.controller.input_delay,
        })
    }

    /// Runs the closed loop of `config` (whose assembly this is) on
    /// `reference`, giving each sample to `sink`; `progress(k, n)` after
    /// each.
    pub fn run_into(
        &self,
        config: &EffectiveConfig,
        reference: &Reference,
        sink: &mut dyn SampleSink,
        progress: &mut dyn FnMut(usize, usize),
    ) -> Result<RunEnd, SimError> {
        run_loop(
            self.closed_loop(reference, config.n_samples())?,
            sink,
            progress,
        )
    }

    /// Runs the closed loop keeping every sample (about 300 bytes each).
    pub fn run(
        &self,
        config: &EffectiveConfig,
        reference: &Reference,
    ) -> Result<RunRecord, SimError> {
        self.run_with_progress(config, reference, &mut |_, _| {})
    }

    /// As [`Assembly::run`], calling `progress(k, n)` after each sample.
    pub fn run_with_progress(
        &self,
        config: &EffectiveConfig,
        reference: &Reference,
        progress: &mut dyn FnMut(usize, usize),
    ) -> Result<RunRecord, SimError> {
        let c = &self.config;
        let mut record = RunRecord {
            h: c.run.h,
            bounds: self.record_bounds(),
            u_initial: JointVector::zeros(self.arm.dof()),
            samples: Vec::with_capacity(config.n_samples()),
            diverged_at: None,
            divergence: None,
        };
        let end = self.run_into(config, reference, &mut record, progress)?;
        record.diverged_at = end.diverged_at;
        record.divergence = end.cause;
        Ok(record)
    }

    /// Runs the closed loop keeping only the metrics (what `tune` runs per
    /// point), and when it diverged.
    pub fn run_summary(
        &self,
        config: &EffectiveConfig,
        reference: &Reference,
    ) -> Result<(Summary, Option<f64>), SimError> {
        let mut acc = SummaryAccumulator::new(
            self.config.run.h,
            self.record_bounds(),
            JointVector::zeros(self.arm.dof()),
        );
        let end = self.run_into(config, reference, &mut acc, &mut |_, _| {})?;
        Ok((acc.summary().with_plant_events(end.plant), end.diverged_at))
    }
}

fn friction(f: FrictionSetting) -> Friction {
    match f {
        FrictionSetting::Full => Friction::Full,
        FrictionSetting::Viscous => Friction::Viscous,
        FrictionSetting::None => Friction::None,
    }
}

fn kalman_settings(c: &Config) -> KalmanSettings {
    KalmanSettings {
        process_std: c.kalman.process_std,
        measurement_std: c.kalman.measurement_std,
    }
}

/// The MPC's settings of a configuration (it needs no arm: what
/// `bench-qp` forms its QPs from).
pub fn mpc_settings(c: &Config) -> MpcSettings {
    let k = &c.constraints;
    let output = match k.z_hardness {
        ConstraintHardness::Hard => OutputConstraints::Hard,
        ConstraintHardness::Soft => {
            OutputConstraints::Soft(match (k.slack_linear, k.slack_quadratic) {
                (Some(linear), Some(quadratic)) => Some(SoftPenalty { linear, quadratic }),
                _ => None,
            })
        }
    };
    MpcSettings {
        tuning: MpcTuning {
            h: c.run.h,
            p: c.mpc.p,
            m: c.mpc.m,
            ywt: c.mpc.ywt,
            uwt: c.mpc.uwt,
        },
        constraints: ConstraintSpec {
            u_min: k.u_min,
            u_max: k.u_max,
            du_max: k.du_max,
            z_min: k.z_min,
            z_max: k.z_max,
            output,
        },
        estimation: StateEstimation::Kalman(kalman_settings(c)),
        solver: c.controller.solver,
        qp: QpSettings::default(),
        fallback: match c.controller.fallback {
            FallbackKind::ClippedUnconstrained => FallbackPolicy::ClippedUnconstrained,
            FallbackKind::HoldPrevious => FallbackPolicy::HoldPrevious,
        },
        torque: torque_limits(c),
        input_delay: c.controller.input_delay,
    }
}

/// The torque change per sample the MPC's moves may cause through M(q)
/// (`constraints.torque_rate_share` of `safety.torque_rate_limit` × h, the
/// limit's default the Franka's 1000 N·m/s), for outer = "mpc" when the
/// share is given.
fn torque_rate_step(c: &Config) -> Option<JointVector> {
    let share = c.constraints.torque_rate_share?;
    if c.controller.outer != OuterKind::Mpc {
        return None;
    }
    let rate = c
        .safety
        .torque_rate_limit
        .unwrap_or(crate::config::DEFAULT_TORQUE_RATE_LIMIT);
    let n = c.constraints.du_max.len();
    Some(JointVector::repeat(n, share * rate * c.run.h))
}

/// The torque limits inside the MPC (`[torque]`), when enabled.
fn torque_limits(c: &Config) -> Option<TorqueLimits> {
    let t = &c.torque;
    t.enabled.then_some(TorqueLimits {
        torque_min: t.torque_min,
        torque_max: t.torque_max,
        kind: match t.hardness {
            ConstraintHardness::Hard => TorqueConstraintKind::Hard,
            ConstraintHardness::Soft => {
                TorqueConstraintKind::Soft(match (t.slack_linear, t.slack_quadratic) {
                    (Some(linear), Some(quadratic)) => Some(SoftPenalty { linear, quadratic }),
                    _ => None,
                })
            }
        },
        linearisation: t.linearisation,
        moves: t.moves,
        feasibility_feedforward: t.feasibility_feedforward,
    })
}

/// The bounds a run's record is judged against: for the predictive
/// controller the u box, Δu, and the z bounds when they are hard; for any
/// other outer loop none ([`JudgedLimits`]).
pub fn record_bounds(c: &Config) -> RecordBounds {
    let k = &c.constraints;
    // Only the predictive controller applies [constraints]: a PD, PID, LQR
    // or feed-forward loop is judged by no input or output bound.
    if c.controller.outer != OuterKind::Mpc {
        return RecordBounds::none(k.u_min.len());
    }
    let hard_z = k.z_hardness == ConstraintHardness::Hard;
    RecordBounds {
        judged: JudgedLimits {
            u: true,
            du: true,
            z: hard_z,
        },
        u_min: k.u_min,
        u_max: k.u_max,
        du_max: k.du_max,
        z_min: if hard_z {
            k.z_min
        } else {
            JointVector::repeat(k.z_min.len(), f64::NEG_INFINITY)
        },
        z_max: if hard_z {
            k.z_max
        } else {
            JointVector::repeat(k.z_max.len(), f64::INFINITY)
        },
    }
}

/// The reference of a validated configuration ([`Assembly::reference`]).
pub fn load_reference(c: &Config) -> Result<Reference, ReferenceError> {
    Assembly::of_validated(c).reference()
}

/// Runs `config` on `reference`, keeping every sample ([`Assembly::run`]).
pub fn run_closed_loop(
    config: &EffectiveConfig,
    reference: &Reference,
) -> Result<RunRecord, SimError> {
    Assembly::of(config).run(config, reference)
}

/// As [`run_closed_loop`], calling `progress(k, n)` after each sample.
pub fn run_closed_loop_with_progress(
    config: &EffectiveConfig,
    reference: &Reference,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<RunRecord, SimError> {
    Assembly::of(config).run_with_progress(config, reference, progress)
}

/// Runs `config` on `reference` into `sink` ([`Assembly::run_into`]).
pub fn run_closed_loop_into(
    config: &EffectiveConfig,
    reference: &Reference,
    sink: &mut dyn SampleSink,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<RunEnd, SimError> {
    Assembly::of(config).run_into(config, reference, sink, progress)
}

/// Runs `config` on `reference` keeping only the metrics
/// ([`Assembly::run_summary`]).
pub fn run_closed_loop_summary(
    config: &EffectiveConfig,
    reference: &Reference,
) -> Result<(Summary, Option<f64>), SimError> {
    Assembly::of(config).run_summary(config, reference)
}
