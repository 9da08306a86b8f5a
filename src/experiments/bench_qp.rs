//! `bench-qp`: which horizons and QP solvers meet the sample period, on the
//! QP sequence of a real closed-loop run.
//!
//! # Method
//! For each (h, p, m):
//! 1. The closed loop runs once on the reference, as configured (the
//!    configuration's solver runs the loop), and the controller's per-sample
//!    QP inputs are recorded: x̂(k|k), u(k−1), the reference preview
//!    ([`sequence`]). A window of at most `steps` consecutive samples is
//!    kept, starting where the reference first moves.
//! 2. That sequence is replayed through the reference solver (Clarabel)
//!    first, then through each solver in order ([`replay`]): one-time set-up
//!    timed apart, a warm-up of a few untimed steps, then every sample timed
//!    with a monotonic clock from a cold start, warm-started after each
//!    optimal solve as in the real loop. The timed step is the controller's
//!    whole per-sample QP work: form q and ω, solve, form u(k).
//! 3. Every solution is compared with the reference's; a solver off by more
//!    than [`report::DEVIATION_TOLERANCE`] or not optimal on some step is
//!    reported as wrong or failed. A non-reference solver whose warm-up steps
//!    take more than 100·h on average is skipped, with the reason.
//!
//! Everything runs on one thread.

pub mod export;
pub mod plan;
pub mod replay;
pub mod report;
pub mod sequence;

use std::path::{Path, PathBuf};
use std::time::Instant;

pub use plan::{BenchCase, BenchFlags, BenchPlan, FlagError, Horizons};
pub use replay::{QpFormer, ReplayController, ReplaySettings, SolverRun};
pub use report::{BenchReport, BenchRow, CaseInfo, CSV_COLUMNS, DEVIATION_TOLERANCE};
pub use sequence::{QpSample, QpSequence, RecordedPreview};

use crate::control::{MpcError, MpcSettings, MpcTuning};
use crate::experiments::machine::MachineInfo;
use crate::qp::SolverKind;

/// The solver every other one is compared with: Clarabel, an interior-point
/// method that does not depend on an active-set guess, solved to 1e-9.
pub const REFERENCE_SOLVER: SolverKind = SolverKind::Clarabel;

/// What `bench-qp` is asked to do.
#[derive(Clone, Debug)]
pub struct BenchRequest {
    /// Cases, solvers, step cap.
    pub plan: BenchPlan,
    /// `--ref`: the reference trajectory of the closed loop.
    pub reference: PathBuf,
    /// `--config`: the controller's configuration.
    pub config: Option<PathBuf>,
    /// `--out`: the results directory (default `runs/bench-qp-<UTC time>`).
    pub out: Option<PathBuf>,
    /// `--export`: where to write the QPs.
    pub export: Option<PathBuf>,
    /// The command line, for `bench.json`.
    pub command_line: Vec<String>,
    /// Warm-up and skip rule.
    pub replay: ReplaySettings,
}

/// Why `bench-qp` failed.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    /// A bad flag value.
    #[error(transparent)]
    Flag(#[from] FlagError),
    /// The configuration or reference file is unusable.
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
        !matches!(self, BenchError::Output { .. })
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

/// The controller settings of a case: the base settings with (h, p, m).
pub fn case_settings(base: &MpcSettings, case: &BenchCase) -> MpcSettings {
    MpcSettings {
        tuning: MpcTuning {
            h: case.h,
            p: case.p,
            m: case.m,
            ..base.tuning.clone()
        },
        ..base.clone()
    }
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

/// The default results directory: `runs/bench-qp-<YYYYMMDD-HHMMSS>` (UTC),
/// with `-2`, `-3`, … appended if that exists.
pub fn default_out_dir(root: &Path) -> PathBuf {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let stamp = format!("bench-qp-{}", utc_timestamp(secs));
    let first = root.join(&stamp);
    if !first.exists() {
        return first;
    }
    (2..)
        .map(|i| root.join(format!("{stamp}-{i}")))
        .find(|p| !p.exists())
        .unwrap_or(first)
}

/// Seconds since the Unix epoch as `YYYYMMDD-HHMMSS` (UTC; Howard
/// Hinnant's days-to-civil algorithm).
pub fn utc_timestamp(secs: u64) -> String {
    let days = (secs / 86_400) as i64;
    let rem = secs % 86_400;
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}{m:02}{d:02}-{:02}{:02}{:02}",
        rem / 3600,
        (rem / 60) % 60,
        rem % 60
    )
}

/// A directory written under a temporary name beside its target and
/// renamed into place when complete; removed if dropped before.
struct StagedDir {
    target: PathBuf,
    temp: PathBuf,
    done: bool,
}

impl StagedDir {
    fn create(target: &Path) -> Result<StagedDir, BenchError> {
        if target.exists() {
            return Err(BenchError::Exists(target.display().to_string()));
        }
        let parent = match target.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        std::fs::create_dir_all(&parent).map_err(|e| output_error(&parent, e))?;
        let name = target
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "out".into());
        let temp = parent.join(format!(".{name}.tmp-{}", std::process::id()));
        std::fs::create_dir(&temp).map_err(|e| output_error(&temp, e))?;
        Ok(StagedDir {
            target: target.to_path_buf(),
            temp,
            done: false,
        })
    }

    fn path(&self) -> &Path {
        &self.temp
    }

    fn commit(mut self) -> Result<PathBuf, BenchError> {
        if self.target.exists() {
            return Err(BenchError::Exists(self.target.display().to_string()));
        }
        std::fs::rename(&self.temp, &self.target).map_err(|e| output_error(&self.target, e))?;
        self.done = true;
        Ok(self.target.clone())
    }
}

impl Drop for StagedDir {
    fn drop(&mut self) {
        if !self.done {
            let _ = std::fs::remove_dir_all(&self.temp);
        }
    }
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

/// The controller every case starts from: until the configuration schema
/// lands, the paper's tuning with the reference QPs' bounds (soft output
/// constraints) and the Kalman filter, looped by the reference solver.
fn base_settings(request: &BenchRequest) -> Result<(MpcSettings, String), BenchError> {
    if let Some(path) = &request.config {
        return Err(BenchError::Input(format!(
            "{}: --config is not supported by this build yet",
            path.display()
        )));
    }
    let settings = MpcSettings {
        solver: REFERENCE_SOLVER,
        ..MpcSettings::default()
    };
    Ok((settings, "built-in paper tuning".to_string()))
}

/// Records one case's QP sequence: the single place the closed loop is
/// run.
fn record_case(settings: &MpcSettings, steps: usize) -> Result<QpSequence, MpcError> {
    sequence::record_linear_loop(settings, steps)
}

/// Runs the benchmark. `progress` is called as work completes.
pub fn run_bench_qp(
    request: &BenchRequest,
    progress: &mut dyn FnMut(&Progress),
) -> Result<BenchOutcome, BenchError> {
    let wall = Instant::now();
    let (base, config_origin) = base_settings(request)?;
    let target = match &request.out {
        Some(d) => d.clone(),
        None => default_out_dir(Path::new("runs")),
    };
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
    let out = StagedDir::create(&target)?;
    let export = request
        .export
        .as_deref()
        .map(StagedDir::create)
        .transpose()?;

    let plan = &request.plan;
    let cases = plan.cases();
    let loop_cost = |c: &BenchCase| 30 + unit_cost(base.solver, c);
    let solvers_run = |kinds: &[SolverKind]| -> Vec<SolverKind> {
        let mut v = vec![REFERENCE_SOLVER];
        v.extend(kinds.iter().copied().filter(|k| *k != REFERENCE_SOLVER));
        v
    };
    let order = solvers_run(&plan.solvers);
    let per_solver_steps = (plan.steps + request.replay.warmup_steps.min(plan.steps)) as u64;
    let total: u64 = cases
        .iter()
        .map(|c| {
            // The loop runs up to the end of the window: about 2 windows.
            2 * plan.steps as u64 * loop_cost(c)
                + order
                    .iter()
                    .map(|&k| per_solver_steps * unit_cost(k, c))
                    .sum::<u64>()
        })
        .sum();
    let mut done = 0u64;

    let mut rows = Vec::new();
    let mut infos = Vec::new();
    for (ci, case) in cases.iter().enumerate() {
        let settings = case_settings(&base, case);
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
        let seq = record_case(&settings, plan.steps).map_err(setup_err)?;
        done += 2 * plan.steps as u64 * loop_cost(case);
        let mut runs: Vec<SolverRun> = Vec::with_capacity(order.len());
        for &kind in &order {
            let cost = unit_cost(kind, case);
            let msg = format!("{label}: {kind}");
            let mut step_progress = |k: usize| {
                done += k as u64 * cost;
                progress(&Progress {
                    done,
                    total,
                    message: msg.clone(),
                });
            };
            let run = replay::replay(
                &seq,
                kind,
                kind == REFERENCE_SOLVER,
                &request.replay,
                &mut step_progress,
            )
            .map_err(setup_err)?;
            runs.push(run);
        }
        let former = QpFormer::new(&settings).map_err(setup_err)?;
        let (n_var, n_rows) = (former.constraints().n_var(), former.constraints().n_rows());
        drop(former);
        let reference = &runs[0];
        for &kind in &plan.solvers {
            let run = runs
                .iter()
                .find(|r| r.solver == kind)
                .expect("every solver ran");
            rows.push(BenchRow::new(
                case,
                n_var,
                n_rows,
                run,
                &reference.theta,
                kind == REFERENCE_SOLVER,
            ));
        }
        let steps = seq.samples.len();
        let with_active = reference.active.iter().filter(|&&a| a > 0).count();
        infos.push(CaseInfo {
            h: case.h,
            p: case.p,
            m: case.m,
            loop_solver: seq.settings.solver.as_str().to_string(),
            run_samples: seq.run_samples,
            first_sample: seq.first_sample,
            steps,
            loop_max_dev: replay::max_deviation(&seq.loop_theta, &reference.theta),
            loop_non_optimal: seq.loop_non_optimal,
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
            let listed: Vec<&SolverRun> = plan
                .solvers
                .iter()
                .filter_map(|k| runs.iter().find(|r| r.solver == *k))
                .collect();
            export::write_case(&dir, case, &seq, reference, &listed)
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
        warmup_steps: request.replay.warmup_steps,
        skip_factor: request.replay.skip_factor,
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

    let table = report::table(&report.rows);
    let export = export.map(StagedDir::commit).transpose()?;
    let dir = out.commit()?;
    Ok(BenchOutcome {
        dir,
        export,
        report,
        table,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timestamps_match_known_dates() {
        assert_eq!(utc_timestamp(0), "19700101-000000");
        assert_eq!(utc_timestamp(951_827_696), "20000229-123456");
        assert_eq!(utc_timestamp(1_735_689_599), "20241231-235959");
    }
}
