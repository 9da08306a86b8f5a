//! The closed-loop run: an effective configuration and a reference in, one
//! [`SampleRecord`] per sample out. This is the engine behind `simulate`,
//! and what `tune` runs per grid point (no files, no plots), so both report
//! the same metrics bit for bit.
//!
//! [`run_closed_loop_into`] is the engine: it gives each sample to a
//! [`SampleSink`] as it is made, so a run's memory does not depend on its
//! duration unless the sink keeps the samples ([`run_closed_loop`] keeps
//! them in a [`RunRecord`]; [`run_closed_loop_summary`] only the metrics).
//!
//! Per sample k (t = k h):
//! 1. the sensors read the plant's angles (noise, quantisation);
//! 2. the [`ControlLoop`] computes τ(k) from them and the reference at k;
//! 3. τ is clipped if saturation is enabled;
//! 4. the sample is given to the sink (true angles, e = q_d − q with the
//!    true q);
//! 5. the plant advances by h under τ(k) and τ_d(t) (RK4 sub-steps).
//!
//! A run stops early, with [`RunRecord::diverged_at`] set, when the plant's
//! state is no longer finite or a tracking error exceeds
//! [`DIVERGENCE_ERROR`]: the loop has lost the arm, and continuing would
//! only integrate nonsense.

use nalgebra::Vector3;

use super::friction::{LuGre, PlantFriction};
use super::plant::{saturate, Disturbance, JointSensor, Plant};
use super::record::{
    RecordBounds, RunRecord, SampleRecord, SampleSink, Summary, SummaryAccumulator,
};
use crate::config::{
    Config, ConstraintHardness, CoulombLaw, EffectiveConfig, EstimatorKind, FallbackKind,
    FrictionSetting, OuterKind,
};
use crate::control::computed_torque::FrictionCompensation;
use crate::control::constraints::{ConstraintSpec, OutputConstraints, SoftPenalty};
use crate::control::control_loop::{
    ControlError, ControlInput, ControlLoop, ControlLoopSettings, Estimation,
};
use crate::control::kalman::KalmanSettings;
use crate::control::mpc::{FallbackPolicy, MpcSettings, MpcTuning, StateEstimation};
use crate::control::outer_loops::OuterLoopSettings;
use crate::control::torque::{TorqueConstraintKind, TorqueLimits};
use crate::qp::QpSettings;
use crate::reference::{Reference, ReferenceError};
use crate::robot::{Arm, CoulombModel, Friction, JointVector};

/// A tracking error beyond this (rad) on any joint ends a run as diverged.
pub const DIVERGENCE_ERROR: f64 = std::f64::consts::PI;

/// Errors of a closed-loop run (all at set-up: a run that goes wrong
/// numerically ends as diverged instead).
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SimError {
    /// The reference does not fit the run (e.g. it leaves the joint limits).
    #[error(transparent)]
    Reference(#[from] ReferenceError),
    /// The controller could not be built.
    #[error(transparent)]
    Control(#[from] ControlError),
    /// The sink could not take a sample (e.g. `trajectory.csv` could not
    /// be written): the run was stopped there.
    #[error("{0}")]
    Output(String),
}

fn friction(f: FrictionSetting) -> Friction {
    match f {
        FrictionSetting::Full => Friction::Full,
        FrictionSetting::Viscous => Friction::Viscous,
        FrictionSetting::None => Friction::None,
    }
}

/// The controller's Coulomb treatment (its ramp through q̇ = 0).
fn model_coulomb(c: &Config) -> CoulombModel {
    CoulombModel::Ramp {
        velocity_band: c.model.coulomb_band,
    }
}

/// The arm of a configuration's `[robot]` table (the PUMA 560 by default).
///
/// `config::validate` loads it first (and caches a URDF's chain), so for a
/// validated configuration this cannot fail; an unvalidated one with an
/// unreadable URDF is a caller's bug.
pub fn configured_arm(c: &Config) -> Arm {
    crate::config::robot(c, "configuration")
        .unwrap_or_else(|e| panic!("the configuration was not validated: {e}"))
}

/// The simulated arm: the configured arm (the PUMA 560 by default) with the plant's inertia scale, friction
/// scales and payload.
pub fn plant_arm(c: &Config) -> Arm {
    let p = &c.plant;
    let arm = configured_arm(c);
    let n = arm.dof();
    arm.with_scaled_inertia(p.inertia_scale)
        .with_scaled_friction(&p.coulomb_scale.values(n), &p.viscous_scale.values(n))
        .with_payload(p.payload_mass, Vector3::from(p.payload_offset))
}

/// The plant's Coulomb law of a configuration, scaled to `arm` at rest at
/// `q0` (LuGre's σ0 and σ1 depend on both).
pub fn plant_friction(c: &Config, arm: &Arm, q0: &JointVector) -> PlantFriction {
    let p = &c.plant;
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

/// The plant of a configuration at rest at `q0`: arm, friction law, RK4
/// step, command delay and actuator noise.
pub fn build_plant(c: &Config, q0: JointVector) -> Plant {
    let arm = plant_arm(c);
    let law = plant_friction(c, &arm, &q0);
    let noise = c.plant.torque_noise_std.values(q0.len());
    Plant::new(arm, friction(c.plant.friction), law, c.run.plant_step, q0)
        .with_input_delay(c.plant.input_delay, c.run.h)
        .with_torque_noise(&noise, c.noise.seed)
}

/// The controller's model: the PUMA 560 with scaled inertia and the payload
/// the controller believes in.
pub fn model_arm(c: &Config) -> Arm {
    configured_arm(c)
        .with_scaled_inertia(c.model.inertia_scale)
        .with_payload(c.model.payload_mass, Vector3::from(c.model.payload_offset))
}

/// The MPC settings of a configuration.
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
    }
}

/// The MPC's torque limits of a configuration (`None` unless enabled).
pub fn torque_limits(c: &Config) -> Option<TorqueLimits> {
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

fn kalman_settings(c: &Config) -> KalmanSettings {
    KalmanSettings {
        process_std: c.kalman.process_std,
        measurement_std: c.kalman.measurement_std,
    }
}

/// The control-loop settings of a configuration (what `run-hw` builds its
/// loop from too).
pub fn control_loop_settings(c: &Config) -> ControlLoopSettings {
    let outer = match c.controller.outer {
        OuterKind::Mpc => OuterLoopSettings::Mpc(Box::new(mpc_settings(c))),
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
    };
    ControlLoopSettings {
        h: c.run.h,
        outer,
        estimation: match c.controller.estimator {
            EstimatorKind::Kalman => Estimation::Kalman(kalman_settings(c)),
            EstimatorKind::Perfect => Estimation::Perfect,
            EstimatorKind::Raw => Estimation::FiniteDifference,
        },
        model: model_arm(c),
        model_friction: friction(c.model.friction),
        coulomb: model_coulomb(c),
        friction_compensation: FrictionCompensation {
            velocity: c.model.friction_velocity,
            coulomb_gain: c.model.coulomb_gain,
        },
    }
}

/// Builds the controller of a configuration.
pub fn build_control_loop(c: &Config) -> Result<ControlLoop, SimError> {
    Ok(ControlLoop::new(&control_loop_settings(c))?)
}

/// The hard bounds a run is checked against: u and Δu always (for every
/// outer loop, so PD and LQR runs show what the MPC's constraints would
/// have cut), z only when the output constraints are hard.
pub fn record_bounds(c: &Config) -> RecordBounds {
    let k = &c.constraints;
    let hard_z = k.z_hardness == ConstraintHardness::Hard;
    RecordBounds {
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

/// Reads the configuration's reference file, checked against the configured
/// arm's joint limits (which give its number of joints).
pub fn load_reference(c: &Config) -> Result<Reference, ReferenceError> {
    Reference::from_csv(
        std::path::Path::new(&c.reference.file),
        &configured_arm(c).joint_limits(),
        &c.reference,
    )
}

/// Runs the closed loop of `config` on `reference`, keeping every sample
/// (memory grows with the duration: about 300 bytes per sample; `simulate`
/// streams instead, with [`run_closed_loop_into`]).
pub fn run_closed_loop(
    config: &EffectiveConfig,
    reference: &Reference,
) -> Result<RunRecord, SimError> {
    run_closed_loop_with_progress(config, reference, &mut |_, _| {})
}

/// As [`run_closed_loop`], calling `progress(k, n)` after each sample k of n.
pub fn run_closed_loop_with_progress(
    config: &EffectiveConfig,
    reference: &Reference,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<RunRecord, SimError> {
    let c = config.config();
    let mut record = RunRecord {
        h: c.run.h,
        bounds: record_bounds(c),
        u_initial: JointVector::zeros(c.constraints.u_min.len()),
        samples: Vec::with_capacity(config.n_samples()),
        diverged_at: None,
    };
    record.diverged_at =
        run_closed_loop_into(config, reference, &mut record, progress)?.diverged_at;
    Ok(record)
}

/// The metrics of the closed loop of `config` on `reference` without
/// keeping its samples (what `tune` needs of a point): equal, bit for bit,
/// to [`summarise`](super::record::summarise) of [`run_closed_loop`]'s
/// record, the QP times aside (wall clock). Also gives the divergence time.
pub fn run_closed_loop_summary(
    config: &EffectiveConfig,
    reference: &Reference,
) -> Result<(Summary, Option<f64>), SimError> {
    let c = config.config();
    let n = c.constraints.u_min.len();
    let mut acc = SummaryAccumulator::new(c.run.h, record_bounds(c), JointVector::zeros(n));
    let end = run_closed_loop_into(config, reference, &mut acc, &mut |_, _| {})?;
    Ok((acc.summary(), end.diverged_at))
}

/// How a run fed to a [`SampleSink`] ended.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RunEnd {
    /// Samples given to the sink.
    pub samples: usize,
    /// The time at which the run was stopped because the loop had lost the
    /// arm, if it was (as [`RunRecord::diverged_at`]).
    pub diverged_at: Option<f64>,
}

/// Samples of the reference evaluated at a time, beyond the look-ahead the
/// controller reads (a window of the run's reference, refilled as the run
/// goes, so memory does not grow with the duration).
const REFERENCE_CHUNK: usize = 4096;

/// The engine: runs the closed loop of `config` on `reference`, giving each
/// sample to `sink` as it is made and calling `progress(k, n)` after each
/// sample k of n. Memory does not grow with the duration: the reference is
/// sampled in windows of [`REFERENCE_CHUNK`] samples (checked against the
/// joint limits over the whole run first), and nothing is allocated per
/// sample here. A sink's error ends the run with [`SimError::Output`].
pub fn run_closed_loop_into(
    config: &EffectiveConfig,
    reference: &Reference,
    sink: &mut dyn SampleSink,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<RunEnd, SimError> {
    let c = config.config();
    let h = c.run.h;
    let n = config.n_samples();
    reference.check_sampled_limits(h, n, &configured_arm(c).joint_limits(), &c.reference.file)?;

    let mut control = build_control_loop(c)?;
    let mut plant = build_plant(c, reference.start());
    let mut sensor = JointSensor::new(&c.noise);
    let disturbance = Disturbance::new(&c.disturbance, control.joints());
    let tau_max = c.saturation.tau_max;
    let perfect = c.controller.estimator == EstimatorKind::Perfect;
    let preview_len = c.mpc.m.max(1);
    let mut sampled = reference.window(h, n, REFERENCE_CHUNK, preview_len);

    let mut end = RunEnd {
        samples: 0,
        diverged_at: None,
    };
    for k in 0..n {
        let t = k as f64 * h;
        let state = *plant.state();
        // The reference from k on, for the torque rows over the moves.
        let ahead = sampled.ahead(k);
        let r = &ahead[0];
        let e = r.q - state.q;
        if !(state.q.iter().chain(state.qd.iter()).all(|v| v.is_finite()))
            || e.amax() > DIVERGENCE_ERROR
        {
            end.diverged_at = Some(t);
            break;
        }
        let q_meas = sensor.measure(&state.q);
        let input = ControlInput {
            q: &q_meas,
            qd: if perfect { Some(&state.qd) } else { None },
            reference: r,
        };
        let out = match control.step_with_preview(&input, ahead) {
            Ok(out) => *out,
            Err(ControlError::NonFinite(_)) => {
                end.diverged_at = Some(t);
                break;
            }
            Err(other) => return Err(other.into()),
        };
        let (tau, saturated) = if c.saturation.enabled {
            saturate(&out.tau, &tau_max)
        } else {
            (out.tau, 0)
        };
        let qp = out.qp;
        sink.push(&SampleRecord {
            t,
            q_ref: r.q,
            q: state.q,
            e,
            u: out.u,
            tau,
            qp_us: qp.map_or(0.0, |i| i.solve_time.as_secs_f64() * 1e6),
            qp_iters: qp.map_or(0, |i| i.iterations as u32),
            qp_active: qp.map_or(0, |i| i.n_active as u32),
            qp_status: qp.map(|i| i.status),
            slack: qp.map_or(0.0, |i| i.slack_max),
            step_us: out.step_time.as_secs_f64() * 1e6,
            saturated,
            torque_active: qp.map_or(0, |i| i.n_active_torque as u32),
        })
        .map_err(|e| SimError::Output(e.to_string()))?;
        end.samples += 1;
        plant.advance(&tau, &disturbance.at(t), h);
        progress(k, n);
    }
    Ok(end)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::record::summarise;

    fn paper_run(duration: f64) -> (EffectiveConfig, Reference) {
        let mut c = Config::default();
        c.reference.file = "data/steps.csv".into();
        c.run.duration = Some(duration);
        let reference = load_reference(&c).unwrap();
        let e = EffectiveConfig::new(c, reference.end_time(), "test").unwrap();
        (e, reference)
    }

    /// The wall-clock fields zeroed, for bit-for-bit comparison.
    fn deterministic(mut s: Summary) -> Summary {
        s.qp_time_us = Default::default();
        s.deadline_misses = 0;
        s
    }

    #[test]
    fn the_summary_run_equals_summarise_of_the_recorded_run() {
        let (c, r) = paper_run(3.0);
        let record = run_closed_loop(&c, &r).unwrap();
        assert_eq!(record.samples.len(), 301);
        let (summary, diverged) = run_closed_loop_summary(&c, &r).unwrap();
        assert_eq!(diverged, None);
        let want = deterministic(summarise(&record));
        let got = deterministic(summary);
        // Bit for bit, not within a tolerance.
        assert_eq!(
            format!(
                "{:?}",
                got.rms_error
                    .iter()
                    .map(|v| v.to_bits())
                    .collect::<Vec<_>>()
            ),
            format!(
                "{:?}",
                want.rms_error
                    .iter()
                    .map(|v| v.to_bits())
                    .collect::<Vec<_>>()
            )
        );
        assert_eq!(got, want);
        assert!(summary.qp_time_us.max > 0.0);
    }

    #[test]
    fn the_reference_window_reads_what_sample_holds() {
        let (c, r) = paper_run(3.0);
        let n = c.n_samples();
        let whole = r.sample(0.01, n);
        // A small chunk forces many refills, including near the end.
        let mut w = r.window(0.01, n, 7, 6);
        for k in 0..n {
            let ahead = w.ahead(k);
            let want = &whole.points()[k..(k + 6).min(n)];
            assert_eq!(ahead, want, "sample {k}");
        }
    }
}
