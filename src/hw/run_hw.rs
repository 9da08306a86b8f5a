//! The driver behind `puma-mpc run-hw`: the configuration and reference of
//! `simulate`, a robot (`udp://HOST:PORT`, `franka://HOST` for a Franka
//! over the Franka Control Interface, or `sim://` for the in-process
//! virtual robot in lock-step), the real-time loop of [`super::realtime`]
//! around the same [`ControlLoop`] `simulate` runs (built by the same
//! `assembly::Assembly::control_loop`), and the outputs of `simulate`
//! (`trajectory.csv`, `summary.json`, `config.toml`, the plots, by the same
//! writers) plus `timing.csv` and, in `summary.json`, `deadline` and `hw`.
//!
//! Everything the user gives is checked, and the controller built, before
//! the robot is contacted, except for a Franka, which serves the URDF the
//! controller's arm is built from: its command channel is opened first
//! (version check, `GetRobotModel`), nothing moving. The run directory is created under its final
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
use super::franka::{FrankaRobot, FrankaSettings};
use super::link::{robot_scheme, LinkError, RobotScheme};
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
use super::timing::{timing_row_bytes, DeadlineStats};
use super::udp::{parse_robot_url, UdpRobot};
use crate::assembly::Assembly;
use crate::config::{Config, EffectiveConfig, EstimatorKind, Overrides};
use crate::control::{ControlError, ControlInput, ControlLoop};
use crate::experiments::simulate::{effective_config, SimulateError};
use crate::io::run_dir::{NewRunDir, RunDirError};
use crate::io::run_files::{
    estimated_run_bytes, free_space, human_bytes, summary_json, trajectory_row_bytes,
};
use crate::plot::animate::{animate_run, AnimateOptions};
use crate::plot::{write_run_plots_while, PlotError};
use crate::reference::{RefPoint, Reference};
use crate::robot::JointVector;
use crate::signals;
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
    /// `--animate`: also write `animation.gif` when the session completes
    /// (before `summary.json`, which says whether it was).
    pub animate: bool,
    /// `--stop-button-held`: a person holds the robot's stop button, so a
    /// Franka outside the loopback range may be driven.
    pub stop_button_held: bool,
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
    #[error("{0}")]
    AfterSession(Box<AfterSession>),
}

/// The session ran, but writing its results failed ([`RunHwError::AfterSession`]).
#[derive(Debug)]
pub struct AfterSession {
    /// The run directory.
    pub dir: String,
    /// How the session ended.
    pub end: String,
    /// What failed, with the file.
    pub failed: String,
    /// The files kept whole.
    pub kept: String,
    /// The files cut short, with the rows they hold.
    pub truncated: Option<String>,
    /// The files missing.
    pub missing: String,
    /// The process exit code (as `summary.json` says): the session's own
    /// when it did not complete, 128 + a stop signal that came after it, 1
    /// otherwise.
    pub exit_code: i32,
}

impl std::fmt::Display for AfterSession {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{}: the session {}, but {}; kept {}",
            self.dir, self.end, self.failed, self.kept
        )?;
        if let Some(t) = &self.truncated {
            write!(f, "; truncated {t}")?;
        }
        write!(f, "; missing {}", self.missing)
    }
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
            RunHwError::Output { .. } | RunHwError::Plot(_) | RunHwError::AfterSession(_) => false,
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
            RunHwError::AfterSession(a) => a.exit_code,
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
    /// Whether STOP was sent (false when the robot ended the session).
    pub stop_sent: bool,
    /// Whether `animation.gif` was written.
    pub animation: bool,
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
    /// What the link said of the session (`summary.json`'s `hw.link`).
    pub link: Option<serde_json::Value>,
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
        lost_periods_limit: s.lost_periods_limit,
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
    /// The record of the last step, kept until its Command has left.
    pending: Option<SampleRecord>,
    /// The reference from this sample on, `mpc.m` + `controller.input_delay`
    /// points (preallocated), for an MPC that compensates an input delay
    /// (its feed-forward and torque rows that far ahead); empty without
    /// delay.
    ahead: Vec<RefPoint>,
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
        let stepped = if self.ahead.is_empty() {
            self.control.step(&input)
        } else {
            let last = self.samples.saturating_sub(1);
            for (i, a) in self.ahead.iter_mut().enumerate() {
                *a = reference.eval((k + i).min(last) as f64 * self.h);
            }
            self.control.step_with_preview(&input, &self.ahead)
        };
        let out = *stepped.map_err(|e| match e {
            ControlError::NonFinite(what) => what,
            ControlError::VelocityRequired => "perfect-state estimation needs measured velocities",
            _ => "the outer loop refused the sample",
        })?;
        let (tau, saturated) = match &self.saturation {
            Some(max) => saturate(&out.tau, max),
            None => (out.tau, 0),
        };
        // Recorded once the Command has left ([`Self::sent`]): a torque the
        // loop refuses is never logged as applied.
        let mut record = SampleRecord::of_step(k as f64 * self.h, r.q, q, &out, tau, saturated);
        record.tau_measured = m.tau_measured;
        self.pending = Some(record);
        Ok(StepOutput {
            tau,
            q_ref: r.q,
            qd_estimate: r.qd - out.error.e_dot,
        })
    }

    fn sent(&mut self, _k: u64) -> Result<(), &'static str> {
        match self.pending.take() {
            Some(s) => self.log.sample(&s).map_err(run_log::LogRefused::what),
            None => Ok(()),
        }
    }
}

/// The `hw` section of `summary.json`.
#[derive(Serialize)]
struct HwSummary<'a> {
    robot: &'a str,
    /// How the session ended.
    end: &'a LoopEnd,
    /// One line: how the session ended and, if something after it failed,
    /// what.
    reason: String,
    /// The process's exit code.
    exit_code: i32,
    /// Samples the run was to take, and States answered (equal when it
    /// completed).
    samples: u64,
    answered: u64,
    /// Periods of the enabled loop the robot had no answer for (States
    /// lost or skipped).
    unanswered_periods: u64,
    robot_period: f64,
    start_pose: JointVector,
    hold_periods: u64,
    /// Whether STOP was sent (false when the robot ended the session).
    stop_sent: bool,
    /// When the enabled loop ended (STOP sent right after), UNIX time on
    /// the wall clock, s: how fast the loop stopped is measured against it
    /// (the logs and the figures written after it are not the loop).
    stopped_unix_s: f64,
    last_state_stopped: Option<bool>,
    rt: Option<RtSummary>,
    /// What the run directory holds.
    outputs: &'a OutputsSummary,
    /// What the link said of the session (a Franka's success rate, lost
    /// cycles, rate limiting).
    #[serde(skip_serializing_if = "Option::is_none")]
    link: Option<&'a serde_json::Value>,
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
    Franka(Box<FrankaRobot>),
}

/// Whether `url` names a Franka.
fn is_franka(url: &str) -> bool {
    matches!(robot_scheme(url), Ok(RobotScheme::Franka))
}

/// The libfranka torque-rate limit, N·m/s (`franka::kMaxTorqueRate`), the
/// default of `safety.torque_rate_limit`.
pub const FRANKA_TORQUE_RATE_LIMIT: f64 = crate::config::DEFAULT_TORQUE_RATE_LIMIT;

/// Opens a Franka's command channel and writes the URDF it serves to a
/// file named by the text's hash in the temporary directory, which the
/// configuration's `robot.urdf` then names (the run's `config.toml`
/// records it with its hash, and `robot.urdf` in the run directory is a
/// copy). The link's settings are completed once the configuration is.
fn open_franka(request: &RunHwRequest) -> Result<(FrankaRobot, PathBuf), RunHwError> {
    let settings = FrankaSettings {
        torque_rate_limit: FRANKA_TORQUE_RATE_LIMIT,
        effort_limit: [f64::INFINITY; 7],
    };
    let (robot, urdf) = FrankaRobot::open(&request.robot, request.stop_button_held, settings)
        .map_err(RunHwError::Address)?;
    use sha2::Digest;
    let hash = sha2::Sha256::digest(urdf.as_bytes());
    let name: String = hash[..8].iter().map(|b| format!("{b:02x}")).collect();
    let path = std::env::temp_dir().join(format!("puma-mpc-franka-{name}.urdf"));
    std::fs::write(&path, urdf.as_bytes()).map_err(|e| RunHwError::Output {
        path: path.display().to_string(),
        reason: format!("writing the robot's URDF: {e}"),
    })?;
    Ok((robot, path))
}

fn open_robot(
    url: &str,
    assembly: &Assembly,
    reference: &Reference,
    protocol: Option<crate::hw::protocol::Version>,
) -> Result<AnyRobot, RunHwError> {
    if robot_scheme(url).map_err(RunHwError::Address)? == RobotScheme::Sim {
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

/// The files of a complete run directory, in the order they are listed
/// (`animation.gif` only with `--animate`).
const RUN_FILES: [&str; 11] = [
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
    "animation.gif",
];

/// The bytes a session of `rows` periods of `h` s on `joints` joints is
/// assumed to write: `trajectory.csv` and the figures as for `simulate`
/// ([`estimated_run_bytes`]), and `timing.csv` ([`timing_row_bytes`]).
pub fn estimated_session_bytes(rows: usize, joints: usize, h: f64) -> f64 {
    estimated_run_bytes(rows, joints) + rows as f64 * timing_row_bytes(rows as u64, h) as f64
}

/// Refuses, before the session, a run whose records would not fit in the
/// free space at `dir` ([`estimated_session_bytes`]).
fn check_space(
    dir: &Path,
    rows: usize,
    joints: usize,
    h: f64,
    what: &str,
) -> Result<(), RunHwError> {
    let need = estimated_session_bytes(rows, joints, h);
    match free_space(dir) {
        Some(free) if need > free as f64 => Err(RunHwError::Space(format!(
            "{what}: its records would need about {} (trajectory.csv and timing.csv, {rows} rows each at about {} and {} bytes, and the figures), \
             more than the {} free at {}; shorten the duration or write elsewhere with --out",
            human_bytes(need),
            trajectory_row_bytes(joints),
            timing_row_bytes(rows as u64, h),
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
    // The URL before the configuration: a mistyped robot is named as such,
    // not as the configuration error its mistaken kind leads to (fr3.toml
    // completes the URDF a Franka serves, and reads as incomplete without).
    match robot_scheme(&request.robot).map_err(RunHwError::Address)? {
        RobotScheme::Franka => return prepare_franka(request),
        RobotScheme::Udp => {
            parse_robot_url(&request.robot).map_err(RunHwError::Address)?;
        }
        RobotScheme::Sim => {}
    }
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

/// [`prepare_session`] for a Franka: the command channel first, for the
/// URDF (unless `--arm` names one), then the configuration on that arm,
/// and the link told the controller's gravity model, the torque-rate
/// limit and the effort limits.
fn prepare_franka(request: &RunHwRequest) -> Result<Prepared, RunHwError> {
    if request.protocol.is_some() {
        return Err(RunHwError::Address(LinkError::BadFrankaAddress {
            url: request.robot.clone(),
            reason: "--protocol is the UDP link's; a Franka speaks the FCI".into(),
        }));
    }
    let (mut robot, urdf) = open_franka(request)?;
    // The served URDF as the first configuration layer, so that the
    // user's files complete its [robot] table (tip, armature, friction)
    // field by field, and a robot.urdf or --arm of theirs still wins.
    // (--arm's override would reset the table: it names another arm.)
    let mut config_files = request.config_files.clone();
    if request.overrides.robot.is_none() {
        let layer = urdf.with_extension("toml");
        let text = format!(
            "[robot]\nurdf = {}\n",
            toml::Value::String(urdf.display().to_string())
        );
        std::fs::write(&layer, text).map_err(|e| RunHwError::Output {
            path: layer.display().to_string(),
            reason: format!("writing the robot's configuration layer: {e}"),
        })?;
        config_files.insert(0, layer);
    }
    let (config, reference) = effective_config(&config_files, &request.overrides)?;
    let assembly = Assembly::of(&config);
    let arm = assembly.arm();
    if arm.dof() != super::franka::link::JOINTS {
        return Err(RunHwError::Address(LinkError::Franka {
            robot: request.robot.clone(),
            what: format!("the arm has {} joints; a Franka has 7", arm.dof()),
        }));
    }
    let c = config.config();
    if (c.run.h - super::franka::link::FRANKA_PERIOD).abs() > 1e-9 {
        return Err(RunHwError::Session(LoopError::PeriodMismatch {
            robot: super::franka::link::FRANKA_PERIOD,
            config: c.run.h,
        }));
    }
    robot.set_settings(FrankaSettings {
        torque_rate_limit: c
            .safety
            .torque_rate_limit
            .unwrap_or(FRANKA_TORQUE_RATE_LIMIT),
        effort_limit: std::array::from_fn(|j| arm.effort(j)),
    });
    robot.set_model(assembly.model_arm());
    let control = assembly
        .control_loop()
        .map_err(|e| SimulateError::Sim(e.into()))?;
    Ok(Prepared {
        config,
        reference,
        robot: AnyRobot::Franka(Box::new(robot)),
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
    let measured_torque = matches!(p.robot, AnyRobot::Franka(_));
    let (log, writer) = run_log::start(
        trajectory,
        timing,
        h,
        joints,
        Assembly::of(&p.config).record_bounds(),
        lock_step,
        measured_torque,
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
        pending: None,
        ahead: match c.controller.input_delay {
            0 => Vec::new(),
            // As simulate's preview (assembly): the torque rows' m moves
            // from d ahead, and the feed-forward d ahead.
            d => vec![RefPoint::default(); c.mpc.m + d],
        },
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
        AnyRobot::Franka(r) => run_session_into(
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
    let joints = c.constraints.u_min.len();
    check_space(space_at, config.n_samples(), joints, c.run.h, &what)?;
    // The directory is claimed under its final name before the session.
    let dir = match &request.out {
        Some(dir) => NewRunDir::create(dir)?,
        None => NewRunDir::create_default(Path::new("runs"))?,
    };
    let path = dir.path().to_path_buf();
    if is_franka(&request.robot) {
        // The URDF the robot served, beside the run (config.toml names its
        // copy in the temporary directory, with its hash).
        if let Some(urdf) = &c.robot.urdf {
            let _ = std::fs::copy(urdf, path.join("robot.urdf"));
        }
    }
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
    if let LoopEnd::Signal { .. } = outcome.end {
        // The signal that ended the session is answered; a later one skips
        // what is left to write.
        signals::take_pending_signal();
    }
    let after = write_after_session(&dir, request, &config, &outcome, &records);
    if let Some(failed) = after {
        return Err(failed);
    }
    Ok(RunHwOutcome {
        dir: path,
        end: outcome.end,
        stop_sent: outcome.stop_sent,
        figures: records.figures,
        samples: records.samples,
        summary: records.summary,
        deadline: records.deadline,
        rt: outcome.realtime,
        link: outcome.link_report,
        animation: request.animate && outcome.end == LoopEnd::Completed,
    })
}

/// What the run directory holds after the session, file by file.
#[derive(Serialize)]
struct OutputsSummary {
    /// Whether every file is there, whole.
    complete: bool,
    /// What failed, one phrase each.
    failed: Vec<String>,
    /// Files cut short, with the rows they hold.
    truncated: Vec<String>,
    /// Files not there.
    missing: Vec<String>,
}

/// Writes what comes after the session: the figures (each atomically),
/// the animation if asked for, then `summary.json` (atomically, last, so
/// that it says what really happened: its `hw.exit_code` is the process's,
/// and `hw.outputs` lists what failed), all flushed to the disk. A failure
/// keeps everything written and is the [`RunHwError::AfterSession`]
/// returned, naming what is truncated and missing; a stop signal (which
/// the session no longer answers) skips what is left, and is said so.
fn write_after_session<T, U>(
    dir: &NewRunDir,
    request: &RunHwRequest,
    config: &EffectiveConfig,
    outcome: &LoopOutcome,
    records: &SessionRecords<T, U>,
) -> Option<RunHwError> {
    let path = dir.path();
    let mut failed: Vec<String> = Vec::new();
    let mut truncated: Vec<String> = Vec::new();
    let rows = outcome.answered;
    for f in [&records.trajectory, &records.timing] {
        if let Some(e) = &f.error {
            failed.push(format!(
                "writing {} failed with {} of its {rows} rows on the disk: {e}",
                f.file, f.rows_landed
            ));
        } else if f.rows_landed != rows {
            // Records the loop could not hand over (the queue full).
            failed.push(format!(
                "{} holds {} of the {rows} periods answered",
                f.file, f.rows_landed
            ));
        } else {
            continue;
        }
        truncated.push(format!("{} ({} of {rows} rows)", f.file, f.rows_landed));
    }
    let mut interrupted = None;
    let mut step = |what: &str, failed: &mut Vec<String>| -> bool {
        if interrupted.is_none() {
            interrupted = signals::pending_signal();
            if let Some(sig) = interrupted {
                failed.push(format!(
                    "{} came after the session, before {what}: it and what follows not written",
                    signals::signal_name(sig)
                ));
            }
        }
        interrupted.is_none()
    };
    if records.samples >= 2 {
        // Checked before each figure, not once before all: a long run's
        // figures take seconds each, and a signal among them must skip
        // the rest rather than wait for them.
        let drawn =
            write_run_plots_while(path, &records.figures, |figure| step(figure, &mut failed));
        if let Err(e) = drawn {
            failed.push(format!("drawing the figures failed: {}", e.0));
        }
    }
    let animate = request.animate && outcome.end == LoopEnd::Completed;
    if animate && failed.is_empty() && step("the animation", &mut failed) {
        if let Err(e) = animate_run(path, None, &AnimateOptions::default()) {
            failed.push(format!("drawing the animation failed: {e}"));
        }
    }
    // fsync the records and figures before the summary says they are there.
    if let Err(e) = dir.sync() {
        failed.push(format!("flushing the files to the disk failed: {e}"));
    }
    // Once more right before the summary, which is still written (it is
    // the record of what happened) but then names the signal and carries
    // its exit code: the one the process exits with. A signal after the
    // summary is written changes neither (the binary says so and exits
    // with the summary's code).
    if interrupted.is_none() {
        interrupted = signals::pending_signal();
        if let Some(sig) = interrupted {
            failed.push(format!(
                "{} came after the session, before summary.json (written, naming it)",
                signals::signal_name(sig)
            ));
        }
    }
    let expected = |f: &str| -> bool {
        match f {
            "animation.gif" => animate,
            f if f.ends_with(".png") || f.ends_with(".svg") => records.samples >= 2,
            _ => true,
        }
    };
    let is_truncated = |f: &str| truncated.iter().any(|t| t.starts_with(f));
    let whole = |f: &str| path.join(f).is_file() && !is_truncated(f);
    let missing_now = |summary_written: bool| -> Vec<String> {
        RUN_FILES
            .iter()
            .copied()
            .filter(|&f| expected(f))
            .filter(|&f| !(whole(f) || is_truncated(f) || (f == "summary.json" && summary_written)))
            .map(String::from)
            .collect()
    };
    let exit_code = if failed.is_empty() {
        outcome.end.exit_code()
    } else if let Some(sig) = interrupted {
        signals::signal_exit_code(sig)
    } else {
        match outcome.end {
            LoopEnd::Completed => 1,
            end => end.exit_code(),
        }
    };
    let outputs = OutputsSummary {
        complete: failed.is_empty(),
        failed: failed.clone(),
        truncated: truncated.clone(),
        missing: missing_now(true),
    };
    if let Err(e) = write_summary(path, request, config, records, outcome, exit_code, &outputs) {
        failed.push(format!("writing summary.json failed: {e}"));
    } else if let Err(e) = dir.sync() {
        failed.push(format!("flushing summary.json to the disk failed: {e}"));
    }
    if failed.is_empty() {
        return None;
    }
    let summary_written = path.join("summary.json").is_file();
    let kept: Vec<String> = RUN_FILES
        .iter()
        .copied()
        .filter(|&f| expected(f) && whole(f))
        .map(String::from)
        .collect();
    let list = |v: &[String]| {
        if v.is_empty() {
            "nothing".to_string()
        } else {
            v.join(", ")
        }
    };
    Some(RunHwError::AfterSession(Box::new(AfterSession {
        dir: path.display().to_string(),
        end: outcome.end.describe(),
        failed: failed.join("; "),
        kept: list(&kept),
        truncated: (!truncated.is_empty()).then(|| list(&truncated)),
        missing: list(&missing_now(summary_written)),
        exit_code,
    })))
}

fn write_summary<T, U>(
    dir: &Path,
    request: &RunHwRequest,
    config: &EffectiveConfig,
    records: &SessionRecords<T, U>,
    outcome: &LoopOutcome,
    exit_code: i32,
    outputs: &OutputsSummary,
) -> Result<(), String> {
    let mut json = summary_json(&records.summary, config);
    let reason = if outputs.complete {
        outcome.end.describe()
    } else {
        format!(
            "{}, but {}",
            outcome.end.describe(),
            outputs.failed.join("; ")
        )
    };
    let hw = HwSummary {
        robot: &request.robot,
        end: &outcome.end,
        reason,
        exit_code,
        samples: config.n_samples() as u64,
        answered: outcome.answered,
        unanswered_periods: outcome.unanswered,
        robot_period: outcome.robot_period,
        start_pose: outcome.first_state.q,
        hold_periods: outcome.hold_periods,
        stop_sent: outcome.stop_sent,
        stopped_unix_s: outcome.stopped_unix_s,
        last_state_stopped: outcome.last_state.map(|s| s.stopped()),
        rt: outcome.realtime.as_ref().map(|r| RtSummary {
            memory_locked: r.memory_locked,
            pinned_core: r.pinned_core,
            fifo_priority: r.fifo_priority,
            warnings: r.warnings.clone(),
        }),
        outputs,
        link: outcome.link_report.as_ref(),
    };
    if let serde_json::Value::Object(map) = &mut json {
        map.insert(
            "deadline".into(),
            serde_json::to_value(&records.deadline).map_err(|e| e.to_string())?,
        );
        map.insert(
            "hw".into(),
            serde_json::to_value(&hw).map_err(|e| e.to_string())?,
        );
    }
    let text = serde_json::to_string_pretty(&json).map_err(|e| e.to_string())?;
    crate::io::write_atomically(&dir.join("summary.json"), |w| {
        std::io::Write::write_all(w, (text + "\n").as_bytes())
    })
    .map(|_| ())
    .map_err(|e| e.reason)
}
