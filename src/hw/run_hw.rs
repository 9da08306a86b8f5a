//! The driver behind `puma-mpc run-hw`: the configuration and reference of
//! `simulate`, a robot (`udp://HOST:PORT`, or `sim://` for the in-process
//! virtual robot in lock-step), the real-time loop of [`super::realtime`]
//! around the same [`ControlLoop`] `simulate` runs (built by the same
//! `sim::closed_loop::build_control_loop`), and the outputs of `simulate`
//! (`trajectory.csv`, `summary.json`, `config.toml`, the plots, by the same
//! writers) plus `timing.csv` and, in `summary.json`, `deadline` and `hw`.
//!
//! Everything the user gives is checked, and the controller built, before
//! the robot is contacted. The run directory is written (atomically) after
//! the session has ended, however it ended: a tripped or interrupted run
//! still leaves complete logs; a run that never started leaves nothing.
//!
//! The start pose is the robot's first State. A setpoint reference is moved
//! to it through the reference filter (the filter starts at rest there and
//! moves to the first row's target); a trajectory reference is used as
//! given, so it is refused unless it starts within
//! [`TRAJECTORY_START_TOLERANCE`] of the robot.

use std::path::{Path, PathBuf};
use std::time::Duration;

use serde::Serialize;

use super::arm_plant::ArmPlant;
use super::link::LinkError;
use super::protocol::State;
use super::realtime::{
    run_session, LoopEnd, LoopError, LoopOutcome, LoopSettings, Measurement, PeriodController,
    StepOutput,
};
use super::safety::{BudgetPolicy, SafetyLimits};
use super::session::SessionSettings;
use super::sim_robot::SimRobot;
use super::sys::RtSetup;
use super::timing::{write_timing_csv, DeadlineStats};
use super::udp::UdpRobot;
use crate::config::{Config, EffectiveConfig, EstimatorKind, Overrides};
use crate::control::{ControlError, ControlInput, ControlLoop};
use crate::experiments::simulate::{effective_config, SimulateError};
use crate::io::run_dir::{default_run_dir, RunDir, RunDirError};
use crate::io::run_files::{summary_json, write_trajectory_csv};
use crate::plot::{write_run_plots, PlotError};
use crate::reference::{Reference, SampledReference};
use crate::robot::JointVector;
use crate::sim::closed_loop::{build_control_loop, build_plant, plant_arm, record_bounds};
use crate::sim::plant::saturate;
use crate::sim::record::TimeStats;
use crate::sim::{summarise, RunRecord, SampleRecord, Summary};

/// How far a trajectory reference may start from the robot's pose [rad].
pub const TRAJECTORY_START_TOLERANCE: f64 = 0.02;

/// What `run-hw` is asked to do.
#[derive(Clone, Debug, Default)]
pub struct RunHwRequest {
    /// `--robot`: `udp://HOST:PORT`, or `sim://` for the in-process robot.
    pub robot: String,
    /// `--config`.
    pub config_file: Option<PathBuf>,
    /// `--ref` and `--duration`.
    pub overrides: Overrides,
    /// `--out` (default `runs/<timestamp>`); never overwritten.
    pub out: Option<PathBuf>,
    /// `--rt`.
    pub rt: bool,
    /// `--protocol`: the wire version (default: v1 for six joints, v2
    /// otherwise).
    pub protocol: Option<crate::hw::protocol::Version>,
}

/// Why `run-hw` could not run (a trip is not an error: see [`RunHwOutcome::end`]).
#[derive(Debug, thiserror::Error)]
pub enum RunHwError {
    /// Configuration or reference (as for `simulate`).
    #[error(transparent)]
    Setup(#[from] SimulateError),
    /// The run directory. run-hw never replaces one (a hardware run cannot
    /// be repeated at will), so the hint is another `--out`, not `--force`.
    #[error("{}", match .0 {
        RunDirError::Exists(dir) => format!("{dir}: already exists (run-hw never replaces a run; choose another --out)"),
        other => other.to_string(),
    })]
    RunDir(#[from] RunDirError),
    /// The robot address.
    #[error(transparent)]
    Address(LinkError),
    /// The session could not start (no answer, wrong period, bad start pose…).
    #[error(transparent)]
    Session(#[from] LoopError),
    /// Writing the results.
    #[error("{path}: {reason}")]
    Output {
        /// The file.
        path: String,
        /// What went wrong.
        reason: String,
    },
    /// Drawing a figure.
    #[error(transparent)]
    Plot(#[from] PlotError),
}

impl RunHwError {
    /// Whether the user can fix it (exit code 2) rather than the robot or
    /// the machine (exit code 1).
    pub fn is_user_error(&self) -> bool {
        match self {
            RunHwError::Setup(e) => e.is_user_error(),
            RunHwError::RunDir(e) => matches!(e, RunDirError::Exists(_)),
            RunHwError::Address(_) => true,
            RunHwError::Session(e) => matches!(
                e,
                LoopError::PeriodMismatch { .. } | LoopError::Controller(_)
            ),
            RunHwError::Output { .. } | RunHwError::Plot(_) => false,
        }
    }

    /// The process exit code: 128 + the signal for a stop signal before
    /// anything was enabled (as for one during the run), 2 for what the
    /// user can fix, 1 otherwise.
    pub fn exit_code(&self) -> i32 {
        match self {
            RunHwError::Session(LoopError::Interrupted(sig)) => {
                crate::signals::signal_exit_code(*sig)
            }
            e if e.is_user_error() => 2,
            _ => 1,
        }
    }
}

/// What a finished `run-hw` produced.
#[derive(Debug)]
pub struct RunHwOutcome {
    /// The run directory.
    pub dir: PathBuf,
    /// How the session ended (its exit code and one-line reason).
    pub end: LoopEnd,
    /// The per-sample record (as in `trajectory.csv`).
    pub record: RunRecord,
    /// Its metrics.
    pub summary: Summary,
    /// The deadline statistics.
    pub deadline: DeadlineStats,
    /// What `--rt` obtained.
    pub rt: Option<RtSetup>,
}

/// The loop's safety limits from the configuration and the PUMA 560's
/// joint limits.
pub fn safety_limits(c: &Config) -> SafetyLimits {
    let s = &c.safety;
    let (lo, hi) = plant_arm(c).joint_limits();
    SafetyLimits {
        joint_limits: lo.iter().zip(hi.iter()).map(|(&l, &h)| (l, h)).collect(),
        joint_limit_margin: s.joint_limit_margin,
        velocity_limit: s.velocity_limit,
        torque_limit: s.torque_limit,
        tracking_error_limit: s.tracking_error_limit,
        state_timeout_periods: s.state_timeout_periods,
        not_enabled_periods: s.not_enabled_periods,
        deadline_budget: s.deadline_budget,
        budget_policy: match s.overruns_to_stop {
            0 => BudgetPolicy::Count,
            k => BudgetPolicy::StopAfter(k),
        },
    }
}

/// The `ControlLoop` driven by the real-time loop, recording each sample as
/// `simulate` does (q is the measured angle: there is no other).
struct HwController {
    control: ControlLoop,
    reference: Option<SampledReference>,
    record: RunRecord,
    h: f64,
    perfect: bool,
    saturation: Option<JointVector>,
}

impl PeriodController for HwController {
    fn step(&mut self, k: u64, m: &Measurement) -> Result<StepOutput, &'static str> {
        let reference = self.reference.as_ref().ok_or("no reference")?;
        let k = (k as usize).min(reference.len() - 1);
        let r = reference.at(k);
        let q = m.q;
        let qd = m.qd;
        let input = ControlInput {
            q: &q,
            qd: if self.perfect { qd.as_ref() } else { None },
            reference: r,
        };
        let out = *self.control.step(&input).map_err(|e| match e {
            ControlError::NonFinite(what) => what,
            ControlError::VelocityRequired => "perfect-state estimation needs measured velocities",
            _ => "the outer loop refused the sample",
        })?;
        let (tau, saturated) = match &self.saturation {
            Some(max) => saturate(&out.tau, max),
            None => (out.tau, 0),
        };
        let qp = out.qp;
        if self.record.samples.len() < self.record.samples.capacity() {
            self.record.samples.push(SampleRecord {
                t: k as f64 * self.h,
                q_ref: r.q,
                q: m.q,
                e: r.q - q,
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
            });
        }
        Ok(StepOutput {
            tau,
            q_ref: r.q,
            qd_estimate: r.qd - out.error.e_dot,
        })
    }
}

/// The `hw` section of `summary.json`.
#[derive(Serialize)]
struct HwSummary<'a> {
    robot: &'a str,
    end: &'a LoopEnd,
    reason: String,
    exit_code: i32,
    robot_period: f64,
    start_pose: JointVector,
    hold_periods: u64,
    last_state_stopped: Option<bool>,
    rt: Option<RtSummary>,
}

#[derive(Serialize)]
struct RtSummary {
    memory_locked: bool,
    pinned_core: Option<usize>,
    fifo_priority: Option<i32>,
    warnings: Vec<String>,
}

enum AnyRobot {
    Udp(Box<UdpRobot>),
    Sim(Box<SimRobot<ArmPlant>>),
}

fn open_robot(
    url: &str,
    c: &Config,
    reference: &Reference,
    protocol: Option<crate::hw::protocol::Version>,
) -> Result<AnyRobot, RunHwError> {
    if url == "sim://" || url == "sim" {
        let plant = ArmPlant::from_plant(build_plant(c, reference.start()));
        let session = SessionSettings {
            period: c.run.h,
            watchdog_periods: 5,
            encoder_only: false,
            noise_std: 0.0,
            seed: 0,
        };
        return Ok(AnyRobot::Sim(Box::new(SimRobot::new(plant, session))));
    }
    let n = crate::sim::closed_loop::configured_arm(c).dof();
    let version = protocol.unwrap_or(crate::hw::protocol::Version::for_joints(n));
    UdpRobot::open(url, n, version)
        .map(|r| AnyRobot::Udp(Box::new(r)))
        .map_err(RunHwError::Address)
}

/// Runs `run-hw`.
pub fn run_hw(request: &RunHwRequest) -> Result<RunHwOutcome, RunHwError> {
    let (config, reference) = effective_config(request.config_file.as_deref(), &request.overrides)?;
    let c = config.config();
    let h = c.run.h;
    let n = config.n_samples();
    let target = match &request.out {
        Some(dir) => dir.clone(),
        None => default_run_dir(Path::new("runs")),
    };
    let mut robot = open_robot(&request.robot, c, &reference, request.protocol)?;
    let control = build_control_loop(c).map_err(SimulateError::Sim)?;
    let dir = RunDir::create(&target, false)?;
    let mut hw = HwController {
        control,
        reference: None,
        record: RunRecord {
            h,
            bounds: record_bounds(c),
            u_initial: JointVector::zeros(c.constraints.u_min.len()),
            samples: Vec::with_capacity(n),
            diverged_at: None,
        },
        h,
        perfect: c.controller.estimator == EstimatorKind::Perfect,
        saturation: c.saturation.enabled.then_some(c.saturation.tau_max),
    };
    let settings = LoopSettings {
        period: h,
        samples: n as u64,
        handshake_timeout: Duration::from_secs_f64(c.safety.handshake_timeout),
        limits: safety_limits(c),
        realtime: request.rt,
    };
    let file = c.reference.file.clone();
    let perfect = hw.perfect;
    let prepare = |first: &State| -> Result<SampledReference, String> {
        if perfect && first.encoder_only() {
            return Err("controller.estimator = \"perfect\" needs measured velocities, and the robot reports none (encoder-only)".into());
        }
        let moved = reference
            .starting_at(&first.q, TRAJECTORY_START_TOLERANCE)
            .map_err(|e| format!("{file}: {e}"))?;
        let sampled = moved.sample(h, n);
        sampled
            .check_limits(
                &crate::sim::closed_loop::configured_arm(c).joint_limits(),
                &file,
            )
            .map_err(|e| e.to_string())?;
        Ok(sampled)
    };
    let install = |hw: &mut HwController, sampled: SampledReference| hw.reference = Some(sampled);
    let outcome = match &mut robot {
        AnyRobot::Udp(r) => run_session(r.as_mut(), &settings, &mut hw, prepare, install)?,
        AnyRobot::Sim(r) => run_session(r.as_mut(), &settings, &mut hw, prepare, install)?,
    };
    let record = hw.record;
    let summary = summarise(&record);
    let mut deadline = DeadlineStats::of(&outcome, h);
    let steps: Vec<f64> = record.samples.iter().map(|r| r.step_us).collect();
    deadline.controller_step_us = TimeStats::of(&steps);
    write_outputs(
        dir.path(),
        request,
        &config,
        &record,
        &summary,
        &deadline,
        &outcome,
    )
    .map_err(|e| RunHwError::Output {
        path: dir.target().display().to_string(),
        reason: e.to_string(),
    })?;
    if record.samples.len() >= 2 {
        write_run_plots(dir.path(), &record)?;
    }
    let dir = dir.commit()?;
    Ok(RunHwOutcome {
        dir,
        end: outcome.end,
        record,
        summary,
        deadline,
        rt: outcome.realtime,
    })
}

fn write_outputs(
    dir: &Path,
    request: &RunHwRequest,
    config: &EffectiveConfig,
    record: &RunRecord,
    summary: &Summary,
    deadline: &DeadlineStats,
    outcome: &LoopOutcome,
) -> std::io::Result<()> {
    write_trajectory_csv(std::fs::File::create(dir.join("trajectory.csv"))?, record)?;
    write_timing_csv(&dir.join("timing.csv"), &outcome.timing)?;
    let mut json = summary_json(summary, config);
    let hw = HwSummary {
        robot: &request.robot,
        end: &outcome.end,
        reason: outcome.end.describe(),
        exit_code: outcome.end.exit_code(),
        robot_period: outcome.robot_period,
        start_pose: outcome.first_state.q,
        hold_periods: outcome.hold_periods,
        last_state_stopped: outcome.last_state.map(|s| s.stopped()),
        rt: outcome.realtime.as_ref().map(|r| RtSummary {
            memory_locked: r.memory_locked,
            pinned_core: r.pinned_core,
            fifo_priority: r.fifo_priority,
            warnings: r.warnings.clone(),
        }),
    };
    if let serde_json::Value::Object(map) = &mut json {
        map.insert(
            "deadline".into(),
            serde_json::to_value(deadline).map_err(std::io::Error::other)?,
        );
        map.insert(
            "hw".into(),
            serde_json::to_value(&hw).map_err(std::io::Error::other)?,
        );
    }
    let text = serde_json::to_string_pretty(&json).map_err(std::io::Error::other)?;
    std::fs::write(dir.join("summary.json"), text + "\n")?;
    std::fs::write(dir.join("config.toml"), config.to_toml())?;
    Ok(())
}
