//! The driver behind `puma-mpc run-hw`: the configuration and reference of
//! `simulate`, a robot (`udp://HOST:PORT`, or `sim://` for the in-process
//! virtual robot in lock-step), the real-time loop of [`super::realtime`]
//! around the same [`ControlLoop`] `simulate` runs (built by the same
//! `assembly::Assembly::control_loop`), and the outputs of `simulate`
//! (`trajectory.csv`, `summary.json`, `config.toml`, the plots, by the same
//! writers) plus `timing.csv` and, in `summary.json`, `deadline` and `hw`.
//!
//! Everything the user gives is checked, and the controller built, before
//! the robot is contacted. The run directory is created under its final
//! name, with the free space checked, before the session; `config.toml` is
//! written then, and `trajectory.csv` and `timing.csv` are streamed into it
//! while the session runs ([`super::run_log`]), so that memory does not grow
//! with the duration and the records are in their place whatever happens
//! next. After the session, however it ended, come `summary.json` and the
//! figures; a failure there keeps everything written and says what is
//! missing. A run that never started (no answer, wrong period, bad start
//! pose) leaves nothing.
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
    run_session_into, LoopEnd, LoopError, LoopOutcome, LoopSettings, Measurement, PeriodController,
    StepOutput,
};
use super::run_log::{self, LogSender, SessionRecords};
use super::safety::{BudgetPolicy, SafetyLimits};
use super::session::SessionSettings;
use super::sim_robot::SimRobot;
use super::sys::RtSetup;
use super::timing::DeadlineStats;
use super::timing::TIMING_ROW_BYTES;
use super::udp::UdpRobot;
use crate::assembly::Assembly;
use crate::config::{Config, EffectiveConfig, EstimatorKind, Overrides};
use crate::control::{ControlError, ControlInput, ControlLoop};
use crate::experiments::simulate::{effective_config, SimulateError};
use crate::io::run_dir::{NewRunDir, RunDirError};
use crate::io::run_files::{free_space, human_bytes, summary_json, TRAJECTORY_ROW_BYTES};
use crate::plot::{write_run_plots, PlotError};
use crate::reference::Reference;
use crate::robot::JointVector;
use crate::sim::plant::saturate;
use crate::sim::{RunRecord, SampleRecord, Summary};

/// How far a trajectory reference may start from the robot's pose [rad].
pub const TRAJECTORY_START_TOLERANCE: f64 = 0.02;

/// What `run-hw` is asked to do.
#[derive(Clone, Debug, Default)]
pub struct RunHwRequest {
    /// `--robot`: `udp://HOST:PORT`, or `sim://` for the in-process robot.
    pub robot: String,
    /// `--config`.
    pub config_files: Vec<PathBuf>,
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
    /// The run directory's disk has not the room for the session's records
    /// (checked before the robot is contacted).
    #[error("{0}")]
    Space(String),
    /// The session ran, but writing its results failed: what was written
    /// is kept, and the message says what is missing.
    #[error("{dir}: the session {end}, but {failed}; kept {kept}; missing {missing}")]
    AfterSession {
        /// The run directory.
        dir: String,
        /// How the session ended.
        end: String,
        /// What failed, with the file.
        failed: String,
        /// The files kept.
        kept: String,
        /// The files missing.
        missing: String,
    },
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
            RunHwError::Space(_) => true,
            RunHwError::Output { .. } | RunHwError::Plot(_) | RunHwError::AfterSession { .. } => {
                false
            }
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
    /// The bounded copy of the samples the figures were drawn from (every
    /// sample up to `PLOT_SAMPLES`, decimated beyond; `trajectory.csv` has
    /// them all).
    pub figures: RunRecord,
    /// Samples in `trajectory.csv`.
    pub samples: usize,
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
    let (lo, hi) = Assembly::of_validated(c).plant_arm().joint_limits();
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

/// The `ControlLoop` driven by the real-time loop, handing each sample's
/// record to the log writer as `simulate` records it (q is the measured
/// angle: there is no other).
struct HwController {
    control: ControlLoop,
    /// The reference moved to the robot's start pose, evaluated at each
    /// sample (nothing per sample is kept).
    reference: Option<Reference>,
    log: LogSender,
    h: f64,
    samples: usize,
    perfect: bool,
    saturation: Option<JointVector>,
}

impl PeriodController for HwController {
    fn step(&mut self, k: u64, m: &Measurement) -> Result<StepOutput, &'static str> {
        let reference = self.reference.as_ref().ok_or("no reference")?;
        let k = (k as usize).min(self.samples.saturating_sub(1));
        let r = &reference.eval(k as f64 * self.h);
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
        self.log
            .sample(&SampleRecord {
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
            })
            .map_err(|e| match e {
                run_log::LogRefused::Behind => {
                    "its record could not be kept: the log writer fell behind, the disk too slow"
                }
                run_log::LogRefused::WriterStopped => {
                    "its record could not be kept: writing trajectory.csv failed"
                }
            })?;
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
    assembly: &Assembly,
    reference: &Reference,
    protocol: Option<crate::hw::protocol::Version>,
) -> Result<AnyRobot, RunHwError> {
    if url == "sim://" || url == "sim" {
        let plant = ArmPlant::from_plant(assembly.plant(reference.start()));
        let session = SessionSettings {
            period: assembly.config().run.h,
            watchdog_periods: 5,
            encoder_only: false,
            noise_std: 0.0,
            seed: 0,
        };
        return Ok(AnyRobot::Sim(Box::new(SimRobot::new(plant, session))));
    }
    let n = assembly.arm().dof();
    let version = protocol.unwrap_or(crate::hw::protocol::Version::for_joints(n));
    UdpRobot::open(url, n, version)
        .map(|r| AnyRobot::Udp(Box::new(r)))
        .map_err(RunHwError::Address)
}

/// The files of a complete run directory, in the order they are written.
const RUN_FILES: [&str; 10] = [
    "config.toml",
    "trajectory.csv",
    "timing.csv",
    "summary.json",
    "tracking.png",
    "tracking.svg",
    "errors.png",
    "errors.svg",
    "effort.png",
    "effort.svg",
];

/// Room left for `summary.json` and the figures beyond the two CSV files'
/// estimate when the free space is checked: 20 MB.
const FIGURES_BYTES: f64 = 20e6;

/// Refuses, before the session, a run whose records would not fit in the
/// free space at `dir`: `rows` samples of `trajectory.csv` and `timing.csv`
/// and the figures.
fn check_space(dir: &Path, rows: usize, what: &str) -> Result<(), RunHwError> {
    let need = rows as f64 * (TRAJECTORY_ROW_BYTES + TIMING_ROW_BYTES) as f64 + FIGURES_BYTES;
    match free_space(dir) {
        Some(free) if need > free as f64 => Err(RunHwError::Space(format!(
            "{what}: its records would need about {} (trajectory.csv and timing.csv, {rows} rows each, and the figures), \
             more than the {} free at {}; shorten the duration or write elsewhere with --out",
            human_bytes(need),
            human_bytes(free as f64),
            dir.display()
        ))),
        _ => Ok(()),
    }
}

/// What a session needs before the robot is contacted: checked
/// configuration and reference, the robot's link opened, the controller
/// built.
struct Prepared {
    config: EffectiveConfig,
    reference: Reference,
    robot: AnyRobot,
    control: ControlLoop,
}

fn prepare_session(request: &RunHwRequest) -> Result<Prepared, RunHwError> {
    let (config, reference) = effective_config(&request.config_files, &request.overrides)?;
    let assembly = Assembly::of(&config);
    let robot = open_robot(&request.robot, &assembly, &reference, request.protocol)?;
    let control = assembly
        .control_loop()
        .map_err(|e| SimulateError::Sim(e.into()))?;
    Ok(Prepared {
        config,
        reference,
        robot,
        control,
    })
}

/// A session's outcome and records ([`run_hw_session_into`]).
#[derive(Debug)]
pub struct StreamedSession<T, U> {
    /// How the loop ended, and what it saw (no timing rows: they were
    /// streamed).
    pub outcome: LoopOutcome,
    /// The records: metrics, figures' copy, deadline statistics, the
    /// writers.
    pub records: SessionRecords<T, U>,
}

/// Runs the session of `request` with `trajectory.csv` streamed into
/// `trajectory` and `timing.csv` into `timing`, exactly as [`run_hw`]
/// streams them into the run directory, but without one (its `out` is not
/// used): what `run-hw`'s memory is made of, whatever the writers are
/// (`tests/cli/long_runs.rs` measures it into writers that keep nothing).
pub fn run_hw_session_into<T, U>(
    request: &RunHwRequest,
    trajectory: T,
    timing: U,
) -> Result<StreamedSession<T, U>, RunHwError>
where
    T: std::io::Write + Send + 'static,
    U: std::io::Write + Send + 'static,
{
    stream_session(prepare_session(request)?, request, trajectory, timing)
}

fn stream_session<T, U>(
    mut p: Prepared,
    request: &RunHwRequest,
    trajectory: T,
    timing: U,
) -> Result<StreamedSession<T, U>, RunHwError>
where
    T: std::io::Write + Send + 'static,
    U: std::io::Write + Send + 'static,
{
    let c = p.config.config();
    let h = c.run.h;
    let n = p.config.n_samples();
    let joints = c.constraints.u_min.len();
    let lock_step = matches!(p.robot, AnyRobot::Sim(_));
    let (log, writer) = run_log::start(
        trajectory,
        timing,
        h,
        joints,
        Assembly::of(&p.config).record_bounds(),
        lock_step,
    )
    .map_err(|e| RunHwError::Output {
        path: "trajectory.csv".into(),
        reason: e.to_string(),
    })?;
    let mut hw = HwController {
        control: p.control,
        reference: None,
        log: log.clone(),
        h,
        samples: n,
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
    let reference = &p.reference;
    let arm_limits = Assembly::of(&p.config).arm().joint_limits();
    let prepare = |first: &State| -> Result<Reference, String> {
        if perfect && first.encoder_only() {
            return Err("controller.estimator = \"perfect\" needs measured velocities, and the robot reports none (encoder-only)".into());
        }
        let moved = reference
            .starting_at(&first.q, TRAJECTORY_START_TOLERANCE)
            .map_err(|e| format!("{file}: {e}"))?;
        moved
            .check_sampled_limits(h, n, &arm_limits, &file)
            .map_err(|e| e.to_string())?;
        Ok(moved)
    };
    let install = |hw: &mut HwController, moved: Reference| hw.reference = Some(moved);
    let mut timing = log;
    let session = match &mut p.robot {
        AnyRobot::Udp(r) => run_session_into(
            r.as_mut(),
            &settings,
            &mut hw,
            prepare,
            install,
            &mut timing,
        ),
        AnyRobot::Sim(r) => run_session_into(
            r.as_mut(),
            &settings,
            &mut hw,
            prepare,
            install,
            &mut timing,
        ),
    };
    // The writer ends when the last sender is gone.
    drop((hw, timing));
    match session {
        Ok(mut outcome) => {
            let records = writer.finish(&mut outcome);
            Ok(StreamedSession { outcome, records })
        }
        Err(e) => {
            writer.abandon();
            Err(e.into())
        }
    }
}

/// Runs `run-hw`.
pub fn run_hw(request: &RunHwRequest) -> Result<RunHwOutcome, RunHwError> {
    let prepared = prepare_session(request)?;
    let config = prepared.config.clone();
    let c = config.config();
    let what = format!("a session of {} s at h = {} s", config.duration(), c.run.h);
    let space_at = match &request.out {
        Some(dir) => dir
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .unwrap_or(Path::new(".")),
        None => Path::new("runs"),
    };
    check_space(space_at, config.n_samples(), &what)?;
    // The directory is claimed under its final name before the session.
    let dir = match &request.out {
        Some(dir) => NewRunDir::create(dir)?,
        None => NewRunDir::create_default(Path::new("runs"))?,
    };
    let path = dir.path().to_path_buf();
    let output = |file: &str, e: &dyn std::fmt::Display| RunHwError::Output {
        path: path.join(file).display().to_string(),
        reason: e.to_string(),
    };
    let open = |f: &str| std::fs::File::create(path.join(f)).map_err(|e| output(f, &e));
    let session = std::fs::write(path.join("config.toml"), config.to_toml())
        .map_err(|e| output("config.toml", &e))
        .and_then(|()| {
            stream_session(
                prepared,
                request,
                open("trajectory.csv")?,
                open("timing.csv")?,
            )
        });
    let StreamedSession { outcome, records } = match session {
        Ok(s) => s,
        Err(e) => {
            // Nothing was enabled: nothing worth keeping.
            dir.discard();
            return Err(e);
        }
    };
    let mut failed: Option<String> = records.failure.as_ref().map(|f| {
        format!(
            "writing {} failed after {} rows: {}",
            f.file, records.samples, f.error
        )
    });
    if failed.is_none() {
        if let Err(e) = write_summary(
            &path,
            request,
            &config,
            &records.summary,
            &records.deadline,
            &outcome,
        ) {
            failed = Some(format!("writing summary.json failed: {e}"));
        }
    }
    if failed.is_none() && records.samples >= 2 {
        if let Err(e) = write_run_plots(&path, &records.figures) {
            failed = Some(format!("drawing the figures failed: {e}"));
        }
    }
    // fsync, so that what was written survives a crash after the exit.
    if let Err(e) = dir.sync() {
        failed.get_or_insert(format!("flushing the files to the disk failed: {e}"));
    }
    if let Some(failed) = failed {
        // After a failed figure, which ones are whole is not known: none is
        // counted as kept.
        let figures_failed = failed.starts_with("drawing");
        let (kept, missing): (Vec<&str>, Vec<&str>) = RUN_FILES.iter().partition(|f| {
            path.join(f).is_file()
                && !(figures_failed && (f.ends_with(".png") || f.ends_with(".svg")))
        });
        let list = |v: &[&str]| {
            if v.is_empty() {
                "nothing".to_string()
            } else {
                v.join(", ")
            }
        };
        return Err(RunHwError::AfterSession {
            dir: path.display().to_string(),
            end: outcome.end.describe(),
            failed,
            kept: list(&kept),
            missing: list(&missing),
        });
    }
    Ok(RunHwOutcome {
        dir: path,
        end: outcome.end,
        figures: records.figures,
        samples: records.samples,
        summary: records.summary,
        deadline: records.deadline,
        rt: outcome.realtime,
    })
}

fn write_summary(
    dir: &Path,
    request: &RunHwRequest,
    config: &EffectiveConfig,
    summary: &Summary,
    deadline: &DeadlineStats,
    outcome: &LoopOutcome,
) -> std::io::Result<()> {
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
    std::fs::write(dir.join("summary.json"), text + "\n")
}
