//! `bench-qp`: which horizons and QP solvers meet the sample period, on the
//! QP sequence of a real closed-loop run.
//!
//! # Method
//! For each (h, p, m):
//! 1. The closed loop of the configuration (with that h, p, m and the MPC
//!    outer loop; its own solver runs the loop) runs once on the reference
//!    in the simulation engine, and the controller's per-sample QP inputs
//!    are recorded: x̂(k|k), u(k−1), the reference preview
//!    ([`sequence::record_closed_loop`]). A window of at most `steps`
//!    consecutive samples is kept, starting where the reference first
//!    moves; the run stops at the window's end.
//! 2. That sequence is replayed through the reference solver
//!    ([`REFERENCE_SOLVER`] at [`REFERENCE_TOLERANCE`]) first, a run of its
//!    own that is not reported as a timing, then through each solver in
//!    order at its configured settings (the reference solver included, at
//!    the configuration's tolerance; [`replay::replay`]): the one-time
//!    set-up timed apart, a warm-up of a few untimed steps, then every
//!    sample timed with a monotonic clock from a cold start, warm-started
//!    after each optimal solve as in the real loop. The timed step is the
//!    controller's per-sample QP work: form q, evaluate the constraint
//!    bounds the solver asks for, solve, form u(k) (the active-set solver
//!    never forms the whole ω: its rows are evaluated lazily, through the
//!    closed-form and quadratic-tail searches of the output rows). With
//!    `--dense` the active-set solver also replays the dense QP of
//!    `--export` ([`replay::replay_dense`]: Ω one unstructured block, q and
//!    the whole ω formed before the timer starts), the figure an external
//!    solver timed on the export compares with. Every solver replays the
//!    sequence the same number of times back to back
//!    ([`ReplaySettings::max_passes`], no time cap)
//!    and a step's *intrinsic* time is its minimum over the passes, which
//!    removes interference from other processes, not work of the solver.
//!    Then one *loop-like* pass times each sample once after 32 MiB of
//!    other memory is touched and a sleep of h ([`replay::LoopConditions`]),
//!    as a real loop finds the caches; a solver meets h when its verdict is
//!    right and that pass's worst step is under h minus the budget left for
//!    the rest of the loop (`--budget-us`).
//! 3. Every solution is compared with the reference's. A solver not optimal
//!    on some step has failed. A step more than [`DEVIATION_TOLERANCE`] off
//!    is judged on its QP ([`judge`]): the solver is wrong there if its
//!    objective is worse than the reference's by more than
//!    [`OBJECTIVE_TOLERANCE`] (relative) or it violates a row by more than
//!    [`ROW_TOLERANCE`], and the report says which. A non-reference solver
//!    whose warm-up steps take more than 100·h on average is skipped, with
//!    the reason.
//!
//! A torque-aware configuration (`[torque] enabled = true`) is recorded as
//! its measurements instead and replayed through a whole controller per
//! solver, because its torque rows depend on the previous sample's plan
//! ([`torque_replay`]): the timed step is then the controller's whole step.
//! Each replay records the QPs its controller posed; `--export` writes the
//! reference's, with the per-sample torque rows ([`export`]).
//!
//! Everything runs on one thread.

pub mod export;
pub mod judge;
pub mod plan;
pub mod replay;
pub mod report;
pub mod sequence;
pub mod solve_only;
pub mod torque_replay;

use std::path::{Path, PathBuf};
use std::time::Instant;

pub use judge::{
    Judgement, NoQps, PlainQps, SampleQp, StepQps, DEVIATION_TOLERANCE, OBJECTIVE_TOLERANCE,
    ROW_TOLERANCE,
};
pub use plan::{BenchCase, BenchFlags, BenchPlan, FlagError, Horizons};
pub use replay::{
    QpFormer, ReplayController, ReplaySettings, SolverRun, REFERENCE_SOLVER, REFERENCE_TOLERANCE,
};
pub use report::{BenchReport, BenchRow, CaseInfo, CSV_COLUMNS};
pub use sequence::{QpSample, QpSequence, RecordedPreview, RecordedQps};
pub use solve_only::{replay_solve_only, SolveOnlyReplay, SolveOnlyRun};
pub use torque_replay::{
    record_torque_loop, replay_torque, replay_torque_split, StepSplit, TorqueSequence,
    TorqueStepper,
};

use crate::assembly::{load_reference, mpc_settings};
use crate::config::{self, Config, ConfigError, OuterKind, Overrides};
use crate::control::{MpcError, MpcSettings, OuterLoop};
use crate::experiments::machine::MachineInfo;
use crate::io::run_dir::{default_dir_named, RunDir, RunDirError};
use crate::plot::{
    self,
    feasibility::{FeasibilityLine, FeasibilityPoint},
};
use crate::qp::SolverKind;
use crate::reference::ReferenceError;
use crate::sim::SimError;

/// What `bench-qp` is asked to do.
#[derive(Clone, Debug)]
pub struct BenchRequest {
    /// Cases, solvers, step cap.
    pub plan: BenchPlan,
    /// `--ref`: the reference trajectory of the closed loop.
    pub reference: PathBuf,
    /// `--config`: the closed loop's configuration (its h, p, m are set per
    /// case, its outer loop to `mpc`; its solver runs the recorded loop):
    /// one file, or several layered ([`config::load_layered`]).
    pub config: Vec<PathBuf>,
    /// `--out`: the results directory (default `runs/bench-qp-<UTC time>`).
    pub out: Option<PathBuf>,
    /// `--export`: where to write the QPs.
    pub export: Option<PathBuf>,
    /// The command line, for `bench.json`.
    pub command_line: Vec<String>,
    /// Warm-up and skip rule.
    pub replay: ReplaySettings,
    /// `--robot`, `--tip`: the arm (over the configuration's `[robot]`).
    pub robot: Overrides,
}

/// Why `bench-qp` failed.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    /// A bad flag value.
    #[error(transparent)]
    Flag(#[from] FlagError),
    /// The configuration file is unusable.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The reference file is unusable.
    #[error(transparent)]
    Reference(#[from] ReferenceError),
    /// The closed loop could not be set up.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// Inputs that do not fit together.
    #[error("{0}")]
    Input(String),
    /// An output directory exists already.
    #[error("{0}: already exists (bench-qp never overwrites a directory)")]
    Exists(String),
    /// The controller could not be built for a case.
    #[error("h = {h}, p = {p}, m = {m}: {source}")]
    Setup {
        /// Period.
        h: f64,
        /// Prediction horizon.
        p: usize,
        /// Control horizon.
        m: usize,
        /// What failed.
        source: MpcError,
    },
    /// A bug: something that must hold did not.
    #[error("internal error: {0}")]
    Internal(String),
    /// Writing results failed.
    #[error("{path}: {reason}")]
    Output {
        /// The file or directory.
        path: String,
        /// What went wrong.
        reason: String,
    },
}

impl BenchError {
    /// Whether the user can fix it (exit code 2).
    pub fn is_user_error(&self) -> bool {
        !matches!(self, BenchError::Output { .. } | BenchError::Internal(_))
    }
}

fn output_error(path: &Path, e: impl std::fmt::Display) -> BenchError {
    BenchError::Output {
        path: path.display().to_string(),
        reason: e.to_string(),
    }
}

/// What a finished benchmark produced.
#[derive(Clone, Debug)]
pub struct BenchOutcome {
    /// The results directory.
    pub dir: PathBuf,
    /// The export directory, if asked for.
    pub export: Option<PathBuf>,
    /// Everything in `bench.json`.
    pub report: BenchReport,
    /// The table printed on stdout.
    pub table: String,
}

/// Progress of a running benchmark, in work units (about the cost of one
/// reference-solver row per step).
#[derive(Clone, Debug)]
pub struct Progress {
    /// Units done.
    pub done: u64,
    /// Units in all.
    pub total: u64,
    /// What is running.
    pub message: String,
}

fn rows_estimate(case: &BenchCase) -> u64 {
    (24 * case.m + 12 * case.p + 12) as u64
}

fn unit_cost(kind: SolverKind, case: &BenchCase) -> u64 {
    match kind {
        SolverKind::Clarabel => rows_estimate(case),
        _ => 10,
    }
}

/// [`unit_cost`] of a replay: the dense one scans Ω's rows, about a
/// hundredth of Clarabel's cost per step.
fn replay_cost(replayed: Replayed, case: &BenchCase) -> u64 {
    match replayed {
        Replayed::Solver(kind) => unit_cost(kind, case),
        Replayed::Dense => (rows_estimate(case) / 100).max(10),
    }
}

/// The default results directory: `runs/bench-qp-<YYYYMMDD-HHMMSS>` (UTC),
/// with `-2`, `-3`, … appended if that exists.
pub fn default_out_dir(root: &Path) -> PathBuf {
    default_dir_named(root, "bench-qp-")
}

fn run_dir_error(e: RunDirError) -> BenchError {
    match e {
        RunDirError::Exists(p) => BenchError::Exists(p),
        RunDirError::NotADirectory(path) => BenchError::Output {
            path,
            reason: "exists and is not a directory".into(),
        },
        RunDirError::Io { path, reason } => BenchError::Output { path, reason },
    }
}

/// A results directory: written under a temporary name, published whole.
fn create_dir(target: &Path) -> Result<RunDir, BenchError> {
    RunDir::create(target, false).map_err(run_dir_error)
}

fn inside(a: &Path, b: &Path) -> bool {
    let norm = |p: &Path| -> PathBuf {
        std::path::absolute(p)
            .unwrap_or_else(|_| p.to_path_buf())
            .components()
            .collect()
    };
    norm(a).starts_with(norm(b))
}

/// The closed loop's configuration for `config_file`, with `reference`
/// as its reference file.
pub fn load_config(config_file: &Path, reference: &Path) -> Result<Config, BenchError> {
    load_layered_config(&[config_file], reference).map(|(c, _)| c)
}

/// As [`load_config`] for configuration files layered
/// ([`config::load_layered`]), with the origin errors name.
pub fn load_layered_config(
    config_files: &[impl AsRef<Path>],
    reference: &Path,
) -> Result<(Config, String), BenchError> {
    let (mut config, origin) = config::load_layered(config_files)?;
    config.reference.file = reference.display().to_string();
    Ok((config, origin))
}

/// The configuration of a case: h, p, m set, the outer loop the MPC.
pub fn case_config(config: &Config, case: &BenchCase) -> Config {
    let mut c = config.clone();
    c.run.h = case.h;
    c.mpc.p = case.p;
    c.mpc.m = case.m;
    c.controller.outer = OuterKind::Mpc;
    c
}

/// The controller settings of a case, as the closed loop builds them.
pub fn case_settings(config: &Config, case: &BenchCase) -> MpcSettings {
    mpc_settings(&case_config(config, case))
}

/// Runs the benchmark. `progress` is called as work completes.
pub fn run_bench_qp(
    request: &BenchRequest,
    progress: &mut dyn FnMut(&Progress),
) -> Result<BenchOutcome, BenchError> {
    let wall = Instant::now();
    let (mut base, config_origin) = load_layered_config(&request.config, &request.reference)?;
    request.robot.apply(&mut base);
    let base = config::fitted(&base, &config_origin)?;
    let reference = load_reference(&base)?;
    // Every case's configuration is checked before any work.
    for case in request.plan.cases() {
        let c = case_config(&base, &case);
        config::EffectiveConfig::new(c, reference.end_time(), &config_origin)?;
    }
    let target = match &request.out {
        Some(d) => d.clone(),
        None => default_out_dir(Path::new("runs")),
    };
    let torque_aware = base.torque.enabled;
    if torque_aware && request.plan.dense {
        return Err(BenchError::Input(
            "--dense: a torque-aware configuration's Ω changes every sample (its torque rows), \
             so there is no one dense QP to replay; --dense is for the plain controller"
                .into(),
        ));
    }
    if let Some(export) = &request.export {
        if inside(export, &target) || inside(&target, export) {
            return Err(BenchError::Input(format!(
                "--export {} and --out {} must be separate directories",
                export.display(),
                target.display()
            )));
        }
        if export.exists() {
            return Err(BenchError::Exists(export.display().to_string()));
        }
    }
    let out = create_dir(&target)?;
    let export = request.export.as_deref().map(create_dir).transpose()?;

    let plan = &request.plan;
    let cases = plan.cases();
    let loop_cost = |c: &BenchCase| 30 + unit_cost(base.controller.solver, c);
    // The reference run first (untimed for the report), then every solver
    // timed at its configured settings, the reference solver included.
    // With --dense, the active-set solver on the dense QP comes last.
    let order: Vec<(Replayed, bool)> = std::iter::once((Replayed::Solver(REFERENCE_SOLVER), true))
        .chain(plan.solvers.iter().map(|&k| (Replayed::Solver(k), false)))
        .chain(plan.dense.then_some((Replayed::Dense, false)))
        .collect();
    let per_solver_steps = (plan.steps + request.replay.warmup_steps.min(plan.steps)) as u64;
    let total: u64 = cases
        .iter()
        .map(|c| {
            // The loop runs up to the end of the window: about 2 windows.
            2 * plan.steps as u64 * loop_cost(c)
                + order
                    .iter()
                    .map(|&(r, _)| per_solver_steps * replay_cost(r, c))
                    .sum::<u64>()
        })
        .sum();
    let mut done = 0u64;

    let mut rows = Vec::new();
    let mut infos = Vec::new();
    for (ci, case) in cases.iter().enumerate() {
        let case_cfg = case_config(&base, case);
        let settings = mpc_settings(&case_cfg);
        let setup_err = |source: MpcError| BenchError::Setup {
            h: case.h,
            p: case.p,
            m: case.m,
            source,
        };
        let label = format!(
            "case {}/{}: h = {} ms, p = {}, m = {}",
            ci + 1,
            cases.len(),
            case.h * 1e3,
            case.p,
            case.m
        );
        progress(&Progress {
            done,
            total,
            message: format!("{label}: closed loop"),
        });
        let before = done;
        let cost = loop_cost(case);
        let mut loop_progress = |k: usize, _: usize| {
            progress(&Progress {
                done: before + k as u64 * cost,
                total,
                message: format!("{label}: closed loop"),
            })
        };
        let recorded = if torque_aware {
            Recorded::Torque(Box::new(torque_replay::record_torque_loop(
                &case_cfg,
                &config_origin,
                &reference,
                plan.steps,
                &mut loop_progress,
            )?))
        } else {
            Recorded::Plain(Box::new(sequence::record_closed_loop(
                &case_cfg,
                &config_origin,
                &reference,
                plan.steps,
                &mut loop_progress,
            )?))
        };
        done = before + 2 * plan.steps as u64 * cost;
        let mut runs: Vec<SolverRun> = Vec::with_capacity(order.len());
        let mut splits: Vec<Option<StepSplit>> = Vec::with_capacity(order.len());
        for &(replayed, is_reference) in &order {
            let kind = replayed.kind();
            let cost = replay_cost(replayed, case);
            let msg = if is_reference {
                format!("{label}: reference ({kind} at its reference tolerance)")
            } else if replayed == Replayed::Dense {
                format!("{label}: {kind} on the dense QP")
            } else {
                format!("{label}: {kind}")
            };
            let mut step_progress = |k: usize| {
                done += k as u64 * cost;
                progress(&Progress {
                    done,
                    total,
                    message: msg.clone(),
                });
            };
            let (run, split) = match &recorded {
                Recorded::Plain(seq) if replayed == Replayed::Dense => (
                    replay::replay_dense(seq, &request.replay, &mut step_progress)
                        .map_err(setup_err)?,
                    None,
                ),
                Recorded::Plain(seq) => (
                    replay::replay(seq, kind, is_reference, &request.replay, &mut step_progress)
                        .map_err(setup_err)?,
                    None,
                ),
                Recorded::Torque(seq) => {
                    let (run, split) = torque_replay::replay_torque_split(
                        seq,
                        kind,
                        is_reference,
                        &request.replay,
                        &mut step_progress,
                    )?;
                    (run, Some(split))
                }
            };
            runs.push(run);
            splits.push(split);
        }
        let (n_var, n_rows) = match &recorded {
            Recorded::Plain(_) => {
                let former = QpFormer::new(&settings).map_err(setup_err)?;
                let sizes = (former.constraints().n_var(), former.constraints().n_rows());
                sizes
            }
            Recorded::Torque(seq) => (seq.n_var, seq.n_rows),
        };
        // The QPs a run is judged on: the recorded ones, or (torque-aware)
        // each run's own.
        let mut own_qps: Vec<Option<Box<RecordedQps>>> =
            runs.iter_mut().map(|r| r.recorded.take()).collect();
        // The solve-only replay of the reference's recorded QPs (the
        // sequence --export writes), per solver of the plan, same minute.
        let mut solve_only: Vec<Option<SolveOnlyRun>> = vec![None; runs.len()];
        if let (Recorded::Torque(seq), Some(reference_qps)) = (&recorded, own_qps[0].as_deref_mut())
        {
            if reference_qps.steps() > 0 {
                reference_qps.load_rows(0);
            }
            let control = torque_replay::reference_loop(seq)?;
            let OuterLoop::Mpc(mpc) = control.outer() else {
                return Err(BenchError::Internal("the outer loop is not the MPC".into()));
            };
            let groups = mpc.qp_data().groups();
            for (i, run) in runs.iter().enumerate().skip(1) {
                if run.skipped.is_some() {
                    continue;
                }
                progress(&Progress {
                    done,
                    total,
                    message: format!("{label}: {} solve-only", run.solver),
                });
                let only = replay_solve_only(
                    reference_qps,
                    &groups,
                    run.solver,
                    &settings.qp,
                    request.replay.max_passes,
                )
                .map_err(|e| BenchError::Setup {
                    h: case.h,
                    p: case.p,
                    m: case.m,
                    source: MpcError::from(e),
                })?;
                solve_only[i] = Some(only);
            }
        }
        // runs[0] is the reference run, runs[1..] the plan's solvers.
        let reference = &runs[0];
        for i in 1..runs.len() {
            let mut plain;
            let mut none = NoQps;
            let qps: &mut dyn StepQps = match (&recorded, own_qps[i].as_deref_mut()) {
                (Recorded::Plain(seq), _) => {
                    plain = PlainQps::new(QpFormer::new(&settings).map_err(setup_err)?, seq);
                    &mut plain
                }
                (Recorded::Torque(_), Some(own)) => own,
                (Recorded::Torque(_), None) => &mut none,
            };
            rows.push(
                BenchRow::new(
                    case,
                    n_var,
                    n_rows,
                    &runs[i],
                    reference,
                    false,
                    qps,
                    plan.budget_us,
                )
                .with_split(
                    splits[i].as_ref(),
                    solve_only[i].as_ref(),
                    &reference.theta,
                ),
            );
        }
        let (run_samples, first_sample, steps, loop_theta, loop_non_optimal) = match &recorded {
            Recorded::Plain(seq) => (
                seq.run_samples,
                seq.first_sample,
                seq.samples.len(),
                &seq.loop_theta,
                seq.loop_non_optimal,
            ),
            Recorded::Torque(seq) => (
                seq.run_samples,
                seq.first_sample,
                seq.window(),
                &seq.loop_theta,
                seq.loop_non_optimal,
            ),
        };
        let with_active = reference.active.iter().filter(|&&a| a > 0).count();
        infos.push(CaseInfo {
            h: case.h,
            p: case.p,
            m: case.m,
            loop_solver: settings.solver.as_str().to_string(),
            run_samples,
            first_sample,
            steps,
            loop_max_dev: replay::deviation_from_reference(loop_theta, reference, n_var),
            loop_non_optimal,
            active_fraction: if steps > 0 {
                with_active as f64 / steps as f64
            } else {
                0.0
            },
            mean_active: if steps > 0 {
                reference.active.iter().sum::<usize>() as f64 / steps as f64
            } else {
                0.0
            },
            max_active: reference.active.iter().copied().max().unwrap_or(0),
        });
        if let Some(ex) = &export {
            let dir = ex.path().join(case.dir_name());
            std::fs::create_dir(&dir).map_err(|e| output_error(&dir, e))?;
            let listed: Vec<&SolverRun> = runs[1..].iter().collect();
            match &recorded {
                Recorded::Plain(seq) => export::write_case(&dir, case, seq, reference, &listed),
                Recorded::Torque(seq) => {
                    let own = own_qps[0].as_deref().ok_or_else(|| {
                        BenchError::Internal("the reference's QPs were not recorded".into())
                    })?;
                    let only: Vec<&SolveOnlyRun> = solve_only.iter().flatten().collect();
                    export::write_torque_case(&dir, case, seq, own, reference, &listed, &only)
                }
            }
            .map_err(|e| output_error(&dir, e))?;
        }
    }
    progress(&Progress {
        done: total,
        total,
        message: "writing results".into(),
    });

    let report = BenchReport {
        command_line: request.command_line.clone(),
        machine: MachineInfo::current(),
        config: config_origin,
        reference_file: request.reference.display().to_string(),
        reference_solver: REFERENCE_SOLVER.as_str().to_string(),
        deviation_tolerance: DEVIATION_TOLERANCE,
        objective_tolerance: OBJECTIVE_TOLERANCE,
        row_tolerance: ROW_TOLERANCE,
        warmup_steps: request.replay.warmup_steps,
        skip_factor: request.replay.skip_factor,
        max_passes: request.replay.max_passes,
        loop_disturb_bytes: request.replay.disturb_bytes,
        budget_us: plan.budget_us,
        max_steps: plan.steps,
        wall_time_s: wall.elapsed().as_secs_f64(),
        cases: infos,
        rows,
    };
    let csv_path = out.path().join("bench.csv");
    let file = std::fs::File::create(&csv_path).map_err(|e| output_error(&csv_path, e))?;
    report::write_csv(std::io::BufWriter::new(file), &report.rows)
        .map_err(|e| output_error(&csv_path, e))?;
    let json_path = out.path().join("bench.json");
    let text = serde_json::to_string_pretty(&report).map_err(|e| output_error(&json_path, e))?;
    std::fs::write(&json_path, text + "\n").map_err(|e| output_error(&json_path, e))?;

    let table =
        report::table(&report.rows) + &report::legend(&report) + &report::split_table(&report.rows);
    plot::feasibility::write_feasibility_plots(out.path(), &feasibility_lines(&report.rows))
        .map_err(|e| output_error(&target, e))?;
    let export = export
        .map(|d| d.commit().map_err(run_dir_error))
        .transpose()?;
    let dir = out.commit().map_err(run_dir_error)?;
    Ok(BenchOutcome {
        dir,
        export,
        report,
        table,
    })
}

/// What one replay of a case runs.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Replayed {
    /// A solver on the controller's structured QP.
    Solver(SolverKind),
    /// The active-set solver on the dense QP (`--dense`).
    Dense,
}

impl Replayed {
    fn kind(self) -> SolverKind {
        match self {
            Replayed::Solver(k) => k,
            Replayed::Dense => SolverKind::ActiveSet,
        }
    }
}

/// A case's recorded closed loop.
enum Recorded {
    /// Per-sample QP inputs (the paper's controller).
    Plain(Box<QpSequence>),
    /// Per-sample measurements (torque-aware).
    Torque(Box<TorqueSequence>),
}

/// The figure's lines: one per (solver, m) and period, over p; rows not
/// run in full are left out, and a line with a row that is not right says
/// how in its legend: `(wrong)`, `(failed)` or `(unchecked)`, the first
/// such row's verdict.
pub fn feasibility_lines(rows: &[BenchRow]) -> Vec<FeasibilityLine> {
    let several_m = rows.iter().any(|r| r.m != rows[0].m);
    // Each line's own label, kept apart from the legend's marked one: a
    // prefix match would fold `active-set-dense` into `active-set`, `m=1`
    // into `m=10`.
    let mut keys: Vec<(String, f64)> = Vec::new();
    let mut lines: Vec<FeasibilityLine> = Vec::new();
    for r in rows.iter().filter(|r| r.skipped.is_empty()) {
        let label = if several_m {
            format!("{} m={}", r.solver, r.m)
        } else {
            r.solver.clone()
        };
        let mark = (!r.is_correct()).then(|| format!(" ({})", r.verdict_class()));
        let point = FeasibilityPoint {
            p: r.p,
            median_us: r.median_us,
            max_us: r.loop_max_us,
        };
        let at = keys.iter().position(|(l, h)| *l == label && *h == r.h);
        let line = match at {
            Some(i) => &mut lines[i],
            None => {
                keys.push((label.clone(), r.h));
                lines.push(FeasibilityLine {
                    label: label.clone(),
                    h: r.h,
                    points: Vec::new(),
                });
                lines.last_mut().expect("just pushed")
            }
        };
        line.points.push(point);
        if let Some(mark) = mark {
            if line.label == label {
                line.label.push_str(&mark);
            }
        }
    }
    lines
}
