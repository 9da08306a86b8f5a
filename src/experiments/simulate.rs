//! The driver behind `puma-mpc simulate`: configuration and reference in, a
//! run directory out (`trajectory.csv`, `summary.json`, `config.toml`,
//! `tracking.png`, `tracking.svg`, `errors.png`, `effort.png`).
//!
//! `trajectory.csv` is streamed to disk as the run goes, the metrics are
//! accumulated sample by sample and the figures drawn from a bounded,
//! decimated copy, so a run's memory does not depend on its duration; a
//! run whose output would not fit on the disk is refused first.
//!
//! Everything the user gives is checked before the run directory is
//! created; the directory is written atomically (see
//! [`crate::io::run_dir`]), so an error at any point leaves no output
//! behind, and an existing directory is never replaced without `force`.

use std::path::{Path, PathBuf};

use crate::assembly::{record_bounds, run_closed_loop_into, Assembly, AssemblyError};
use crate::config::{ConfigError, EffectiveConfig, Overrides};
use crate::io::run_dir::{RunDir, RunDirError};
use crate::io::run_files::{check_free_space, write_summary_files, TrajectoryCsv};
use crate::plot::{write_run_plots, PlotError};
use crate::reference::{Reference, ReferenceError};
use crate::robot::JointVector;
use crate::sim::record::{
    DecimatedRecord, RunEnd, SampleRecord, SampleSink, SummaryAccumulator, PLOT_SAMPLES,
};
use crate::sim::SimError;
use crate::sim::{RunRecord, Summary};

use rayon::prelude::*;

#[cfg(doc)]
use super::scenarios::max_abs_error_from;
use super::scenarios::{
    write_scenarios_csv, ScenarioError, ScenarioRun, ScenarioSet, SETTLE_AFTER,
};

/// What `simulate` is asked to do.
#[derive(Clone, Debug, Default)]
pub struct SimulateRequest {
    /// `--config`, repeatable: the configuration files, later ones
    /// overriding earlier ones field by field (the defaults when none).
    pub config_files: Vec<PathBuf>,
    /// The command-line overrides.
    pub overrides: Overrides,
    /// `--out`: the run directory (default `runs/<timestamp>`).
    pub out: Option<PathBuf>,
    /// `--force`: replace an existing run directory.
    pub force: bool,
}

/// What a finished `simulate` produced.
#[derive(Clone, Debug)]
pub struct SimulateOutcome {
    /// The run directory.
    pub dir: PathBuf,
    /// The effective configuration (as written to `config.toml`).
    pub config: EffectiveConfig,
    /// The bounded copy of the run the figures were drawn from: every
    /// sample up to [`PLOT_SAMPLES`], decimated beyond
    /// ([`DecimatedRecord`]); `trajectory.csv` has every sample.
    pub figures: RunRecord,
    /// Samples in `trajectory.csv`.
    pub samples: usize,
    /// Samples on which the saturation clipped a torque.
    pub saturated_samples: usize,
    /// Its metrics (as written to `summary.json`).
    pub summary: Summary,
    /// How it ended (`summary.json`'s `end`): a diverged run's files are
    /// kept, and the CLI exits 1 after writing them.
    pub end: RunEnd,
}

/// The sinks of a streamed run: `trajectory.csv` row by row, the metrics,
/// and the decimated copy for the figures.
struct Streamed<W: std::io::Write> {
    csv: TrajectoryCsv<W>,
    summary: SummaryAccumulator,
    figures: DecimatedRecord,
    /// From when (s) the settled error is taken, and its running maximum
    /// (as [`max_abs_error_from`], NaN while no sample is that late).
    settle_from: f64,
    settled: f64,
}

impl<W: std::io::Write> SampleSink for Streamed<W> {
    fn push(&mut self, sample: &SampleRecord) -> std::io::Result<()> {
        if crate::signals::pending_signal().is_some() {
            // Ends the run; the run directory's temporary is removed.
            return Err(std::io::ErrorKind::Interrupted.into());
        }
        self.csv.push(sample)?;
        self.summary.add(sample);
        self.figures.add(sample);
        if sample.t >= self.settle_from - 1e-9 {
            for &e in sample.e.iter() {
                self.settled = if self.settled.is_nan() {
                    e.abs()
                } else {
                    self.settled.max(e.abs())
                };
            }
        }
        Ok(())
    }
}

/// A streamed run's results.
pub struct StreamedRun {
    /// The bounded copy of the run the figures are drawn from.
    pub figures: RunRecord,
    /// Samples streamed.
    pub samples: usize,
    /// Samples on which the saturation clipped a torque.
    pub saturated_samples: usize,
    /// The run's metrics, accumulated sample by sample.
    pub summary: Summary,
    /// The largest |e| from `settle_from` on (NaN when no sample is that late).
    pub settled_max_abs_error: f64,
    /// How the run ended.
    pub end: RunEnd,
}

/// Runs `config` on `reference` with every sample streamed as a
/// `trajectory.csv` row into `csv`, the metrics accumulated and the
/// figures' bounded copy kept, exactly as `simulate` does, but without a
/// run directory: what `simulate`'s memory is made of, whatever `csv` is
/// (`tests/cli/long_runs.rs` measures it into `std::io::sink()`).
pub fn stream_run_into<W: std::io::Write>(
    config: &EffectiveConfig,
    reference: &Reference,
    csv: W,
    settle_from: f64,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<(StreamedRun, W), SimulateError> {
    let output = |e: &dyn std::fmt::Display| SimulateError::Output {
        path: "trajectory.csv".to_string(),
        reason: e.to_string(),
    };
    let c = config.config();
    let mut sinks = Streamed {
        csv: TrajectoryCsv::new(csv, c.constraints.u_min.len()).map_err(|e| output(&e))?,
        summary: SummaryAccumulator::new(
            c.run.h,
            record_bounds(c),
            JointVector::zeros(c.constraints.u_min.len()),
        ),
        figures: DecimatedRecord::new(c.run.h, record_bounds(c), PLOT_SAMPLES),
        settle_from,
        settled: f64::NAN,
    };
    let end = match run_closed_loop_into(config, reference, &mut sinks, progress) {
        Err(SimError::Output(e)) => {
            return Err(match crate::signals::pending_signal() {
                // The sink refused the sample because of the signal.
                Some(sig) => SimulateError::Interrupted(sig),
                _ => output(&e),
            });
        }
        other => other?,
    };
    let Streamed {
        csv,
        summary,
        figures,
        settled,
        ..
    } = sinks;
    let csv = csv.finish().map_err(|e| output(&e))?;
    let run = StreamedRun {
        figures: figures.finish(&end),
        samples: end.samples,
        saturated_samples: summary.saturated_samples(),
        summary: summary.summary().with_plant_events(end.plant),
        settled_max_abs_error: settled,
        end,
    };
    Ok((run, csv))
}

/// Runs `config` on `reference` into the run directory `dir` (existing):
/// `trajectory.csv` streamed, then `summary.json`, `config.toml` and the
/// figures; `target` names the directory in errors.
fn stream_run(
    config: &EffectiveConfig,
    reference: &Reference,
    dir: &Path,
    target: &Path,
    settle_from: f64,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<StreamedRun, SimulateError> {
    let output = |e: &dyn std::fmt::Display| SimulateError::Output {
        path: target.display().to_string(),
        reason: e.to_string(),
    };
    let file = std::fs::File::create(dir.join("trajectory.csv")).map_err(|e| output(&e))?;
    let (run, _) =
        stream_run_into(config, reference, file, settle_from, progress).map_err(|e| match e {
            SimulateError::Output { reason, .. } => output(&reason),
            other => other,
        })?;
    write_summary_files(dir, &run.summary, &run.end, config).map_err(|e| output(&e))?;
    write_run_plots(dir, &run.figures)?;
    interrupted()?;
    Ok(run)
}

/// Every `step`-th sample of `record` and its last, at most about `cap`.
fn thin(mut record: RunRecord, cap: usize) -> RunRecord {
    let n = record.samples.len();
    if n > cap {
        let step = n.div_ceil(cap.max(1));
        let last = record.samples[n - 1];
        record.samples = record.samples.into_iter().step_by(step).collect();
        if (n - 1) % step != 0 {
            record.samples.push(last);
        }
    }
    record
}

/// Samples per scenario kept for `scenarios.png` once its own figures are
/// drawn.
const SCENARIO_CURVE_SAMPLES: usize = 4096;

/// Refuses a run whose `trajectory.csv` files (`runs` of them) would not
/// fit in the free space beside `target`.
fn check_space(target: &Path, config: &EffectiveConfig, runs: usize) -> Result<(), SimulateError> {
    let parent = match target.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let c = config.config();
    let rows = config.n_samples().saturating_mul(runs);
    let what = if runs == 1 {
        format!("a run of {} s at h = {} s", config.duration(), c.run.h)
    } else {
        format!(
            "{runs} runs of {} s at h = {} s",
            config.duration(),
            c.run.h
        )
    };
    let joints = c.constraints.u_min.len();
    check_free_space(parent, rows, joints, &what).map_err(SimulateError::Space)
}

/// Why `simulate` failed.
#[derive(Debug, thiserror::Error)]
pub enum SimulateError {
    /// A bad configuration file or value.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// A bad reference file.
    #[error(transparent)]
    Reference(#[from] ReferenceError),
    /// The run directory exists or cannot be made.
    #[error(transparent)]
    RunDir(#[from] RunDirError),
    /// The closed loop could not be set up.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// Writing the results failed.
    #[error("{path}: {reason}")]
    Output {
        /// The file.
        path: String,
        /// What went wrong.
        reason: String,
    },
    /// Drawing a figure failed.
    #[error(transparent)]
    Plot(#[from] PlotError),
    /// A bad scenario file or scenario.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// The thread pool for `--jobs` could not be built.
    #[error("--jobs: {0}")]
    Jobs(String),
    /// The output would not fit on the disk (checked before the run).
    #[error("{0}")]
    Space(String),
    /// A stop signal (`crate::signals`) ended the run; nothing was written.
    #[error("interrupted by {}; nothing written", crate::signals::signal_name(*.0))]
    Interrupted(i32),
}

/// [`SimulateError::Interrupted`] if a stop signal has come.
fn interrupted() -> Result<(), SimulateError> {
    match crate::signals::pending_signal() {
        Some(sig) => Err(SimulateError::Interrupted(sig)),
        None => Ok(()),
    }
}

impl From<AssemblyError> for SimulateError {
    fn from(e: AssemblyError) -> Self {
        match e {
            AssemblyError::Config(e) => SimulateError::Config(e),
            AssemblyError::Reference(e) => SimulateError::Reference(e),
        }
    }
}

impl SimulateError {
    /// Whether the user can fix it (bad input, existing output): exit code 2.
    pub fn is_user_error(&self) -> bool {
        match self {
            SimulateError::Config(_)
            | SimulateError::Reference(_)
            | SimulateError::Sim(_)
            | SimulateError::Scenario(_)
            | SimulateError::Jobs(_)
            | SimulateError::Space(_) => true,
            SimulateError::RunDir(e) => e.is_user_error(),
            SimulateError::Output { .. }
            | SimulateError::Plot(_)
            | SimulateError::Interrupted(_) => false,
        }
    }
}

/// Reads the configuration (file or defaults), applies the overrides, checks
/// it, reads the reference it names, and resolves the duration.
pub fn effective_config(
    config_files: &[PathBuf],
    overrides: &Overrides,
) -> Result<(EffectiveConfig, crate::reference::Reference), SimulateError> {
    Ok(Assembly::load(config_files, overrides)?)
}

/// Runs `simulate`; `progress(k, n)` is called after each sample.
///
/// `trajectory.csv` is written as the run goes and the metrics are
/// accumulated sample by sample, so memory does not grow with the duration
/// (the figures are drawn from a [`DecimatedRecord`]); a run whose
/// `trajectory.csv` would not fit in the free space is refused before it
/// starts ([`check_free_space`]).
pub fn simulate(
    request: &SimulateRequest,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<SimulateOutcome, SimulateError> {
    let (config, reference) = effective_config(&request.config_files, &request.overrides)?;
    // The default name is claimed now, before the run (as run-hw claims
    // its own), so that nothing started meanwhile can take it.
    let dir = match &request.out {
        Some(dir) => {
            check_space(dir, &config, 1)?;
            RunDir::create(dir, request.force)?
        }
        None => {
            check_space(&Path::new("runs").join("run"), &config, 1)?;
            RunDir::create_default(Path::new("runs"))?
        }
    };
    let run = stream_run(
        &config,
        &reference,
        dir.path(),
        dir.target(),
        f64::INFINITY,
        progress,
    )?;
    let dir = dir.commit()?;
    Ok(SimulateOutcome {
        dir,
        config,
        figures: run.figures,
        samples: run.samples,
        saturated_samples: run.saturated_samples,
        summary: run.summary,
        end: run.end,
    })
}

/// What a finished `simulate --scenarios` produced.
#[derive(Clone, Debug)]
pub struct ScenariosOutcome {
    /// The output directory (one run directory per scenario inside, plus
    /// `scenarios.csv` and `scenarios.png`).
    pub dir: PathBuf,
    /// The scenarios' runs, in file order.
    pub runs: Vec<ScenarioRun>,
    /// The nominal scenario's index.
    pub nominal: usize,
    /// The base configuration's warnings
    /// ([`EffectiveConfig::warnings`]), which every scenario shares.
    pub warnings: Vec<String>,
}

/// Runs `simulate --scenarios FILE`: the request's configuration on every
/// scenario of `scenarios`, `jobs` at a time (`None`: one per core). The
/// output directory is written atomically, as for a single run; its
/// contents do not depend on `jobs` (timings aside).
pub fn simulate_scenarios(
    request: &SimulateRequest,
    scenarios: &Path,
    jobs: Option<usize>,
) -> Result<ScenariosOutcome, SimulateError> {
    let (config, reference) = effective_config(&request.config_files, &request.overrides)?;
    let set = ScenarioSet::load(scenarios)?;
    let configs = set.effective_configs(&config, &reference)?;
    let dir = match &request.out {
        Some(dir) => {
            check_space(dir, &config, configs.len())?;
            RunDir::create(dir, request.force)?
        }
        None => {
            check_space(&Path::new("runs").join("run"), &config, configs.len())?;
            RunDir::create_default(Path::new("runs"))?
        }
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs.unwrap_or(0))
        .build()
        .map_err(|e| SimulateError::Jobs(e.to_string()))?;
    let output = |path: &Path, e: &dyn std::fmt::Display| SimulateError::Output {
        path: path.display().to_string(),
        reason: e.to_string(),
    };
    // Each scenario streams into its own run directory as it runs; only
    // its metrics and a thinned copy for scenarios.png are kept.
    let settle_from = reference.end_time() + SETTLE_AFTER;
    let runs = pool.install(|| {
        set.scenarios
            .par_iter()
            .zip(configs.par_iter())
            .map(|(s, c)| {
                let sub = dir.path().join(&s.name);
                std::fs::create_dir(&sub).map_err(|e| output(&sub, &e))?;
                let run = stream_run(c, &reference, &sub, &sub, settle_from, &mut |_, _| {})?;
                Ok(ScenarioRun {
                    name: s.name.clone(),
                    config: c.clone(),
                    record: thin(run.figures, SCENARIO_CURVE_SAMPLES),
                    summary: run.summary,
                    settled_max_abs_error: run.settled_max_abs_error,
                })
            })
            .collect::<Result<Vec<_>, SimulateError>>()
    })?;
    let csv_path = dir.path().join("scenarios.csv");
    let file = std::fs::File::create(&csv_path).map_err(|e| output(&csv_path, &e))?;
    write_scenarios_csv(std::io::BufWriter::new(file), &runs).map_err(|e| output(&csv_path, &e))?;
    let nominal = set.nominal();
    let curves: Vec<(&str, &RunRecord)> =
        runs.iter().map(|r| (r.name.as_str(), &r.record)).collect();
    crate::plot::scenario_plots::write_scenarios_plot(
        &dir.path().join("scenarios.png"),
        &curves,
        nominal,
    )?;
    interrupted()?;
    let dir = dir.commit()?;
    Ok(ScenariosOutcome {
        dir,
        runs,
        nominal,
        warnings: config.warnings().to_vec(),
    })
}

/// The table `simulate --scenarios` prints: per scenario the worst joint's
/// RMS error, the settled error and whether the loop diverged.
pub fn scenarios_table(outcome: &ScenariosOutcome) -> String {
    let width = outcome
        .runs
        .iter()
        .map(|r| r.name.len())
        .max()
        .unwrap_or(8)
        .max(8);
    let mut out = format!(
        "{:<width$}   worst rms e [mrad]   max |e| [mrad]   settled max |e| [mrad]\n",
        "scenario"
    );
    for (i, r) in outcome.runs.iter().enumerate() {
        let s = &r.summary;
        let worst = |v: &[f64]| v.iter().fold(0.0_f64, |a, &b| a.max(b)) * 1e3;
        out.push_str(&format!(
            "{:<width$}   {:>18.3}   {:>14.3}   {:>22.3}{}{}\n",
            r.name,
            worst(&s.rms_error),
            worst(&s.max_abs_error),
            r.settled_max_abs_error * 1e3,
            if i == outcome.nominal {
                "  (nominal)"
            } else {
                ""
            },
            if r.record.diverged_at.is_some() {
                "  DIVERGED"
            } else {
                ""
            },
        ));
    }
    out.push_str(&format!("results in {}\n", outcome.dir.display()));
    out
}

/// The short table `simulate` prints: per-joint RMS and max |e|, and the QP
/// solve times.
pub fn summary_table(outcome: &SimulateOutcome) -> String {
    let s = &outcome.summary;
    let mut out = String::new();
    out.push_str("joint   rms error [rad]   max |error| [rad]\n");
    for j in 0..s.rms_error.len() {
        out.push_str(&format!(
            "{:>5}   {:>15.3e}   {:>17.3e}\n",
            j + 1,
            s.rms_error[j],
            s.max_abs_error[j]
        ));
    }
    let c = outcome.config.config();
    out.push_str(&format!(
        "outer loop {}, h = {} s, {} samples",
        c.controller.outer, c.run.h, outcome.samples
    ));
    if c.controller.outer == crate::config::OuterKind::Mpc {
        out.push_str(&format!(
            "; QP ({}) solve time median {:.1} µs, max {:.1} µs; {} non-optimal",
            c.controller.solver, s.qp_time_us.median, s.qp_time_us.max, s.non_optimal_steps
        ));
    }
    out.push_str(&format!("; {} deadline misses\n", s.deadline_misses));
    // A URDF arm's joints held off the chain (the load is cached).
    if let Some(line) = crate::config::robot::load_arm(&c.robot, "config.toml")
        .ok()
        .and_then(|l| crate::config::robot::locked_line(&l.locked))
    {
        out.push_str(&line);
        out.push('\n');
    }
    if s.stick_slip_fallbacks > 0 || s.lugre_split_capped > 0 {
        out.push_str(&format!(
            "plant: {} stick-slip sub-steps finished with the friction frozen (too many \
             reversals), {} LuGre sub-steps split at the cap (summary.json)\n",
            s.stick_slip_fallbacks, s.lugre_split_capped
        ));
    }
    let saturated = outcome.saturated_samples;
    if saturated > 0 {
        out.push_str(&format!("torque saturated on {saturated} samples\n"));
    }
    out.push_str(&format!("results in {}\n", outcome.dir.display()));
    out
}
