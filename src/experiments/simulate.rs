//! The driver behind `puma-mpc simulate`: configuration and reference in, a
//! run directory out (`trajectory.csv`, `summary.json`, `config.toml`,
//! `tracking.png`, `tracking.svg`, `errors.png`, `effort.png`).
//!
//! Everything the user gives is checked before the run directory is
//! created; the directory is written atomically (see
//! [`crate::io::run_dir`]), so an error at any point leaves no output
//! behind, and an existing directory is never replaced without `force`.

use std::path::{Path, PathBuf};

use crate::config::{self, Config, ConfigError, EffectiveConfig, Overrides};
use crate::io::run_dir::{default_run_dir, RunDir, RunDirError};
use crate::io::run_files::write_run_files;
use crate::plot::{write_run_plots, PlotError};
use crate::reference::ReferenceError;
use crate::sim::closed_loop::{load_reference, run_closed_loop_with_progress, SimError};
use crate::sim::{summarise, RunRecord, Summary};

use super::scenarios::{
    run_scenarios, write_scenarios_csv, ScenarioError, ScenarioRun, ScenarioSet,
};

/// What `simulate` is asked to do.
#[derive(Clone, Debug, Default)]
pub struct SimulateRequest {
    /// `--config`: the configuration file (defaults when absent).
    pub config_file: Option<PathBuf>,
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
    /// The per-sample record.
    pub record: RunRecord,
    /// Its metrics (as written to `summary.json`).
    pub summary: Summary,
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
}

impl SimulateError {
    /// Whether the user can fix it (bad input, existing output): exit code 2.
    pub fn is_user_error(&self) -> bool {
        match self {
            SimulateError::Config(_)
            | SimulateError::Reference(_)
            | SimulateError::Sim(_)
            | SimulateError::Scenario(_)
            | SimulateError::Jobs(_) => true,
            SimulateError::RunDir(e) => matches!(e, RunDirError::Exists(_)),
            SimulateError::Output { .. } | SimulateError::Plot(_) => false,
        }
    }
}

/// Reads the configuration (file or defaults), applies the overrides, checks
/// it, reads the reference it names, and resolves the duration.
pub fn effective_config(
    config_file: Option<&Path>,
    overrides: &Overrides,
) -> Result<(EffectiveConfig, crate::reference::Reference), SimulateError> {
    let (mut config, origin) = match config_file {
        Some(path) => (config::load(path)?, path.display().to_string()),
        None => (Config::default(), "defaults".to_string()),
    };
    overrides.apply(&mut config);
    let origin = if *overrides == Overrides::default() {
        origin
    } else {
        format!("{origin} with command-line overrides")
    };
    config::validate(&config, &origin)?;
    let reference = load_reference(&config)?;
    let effective = EffectiveConfig::new(config, reference.end_time(), &origin)?;
    Ok((effective, reference))
}

/// Runs `simulate`; `progress(k, n)` is called after each sample.
pub fn simulate(
    request: &SimulateRequest,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<SimulateOutcome, SimulateError> {
    let (config, reference) = effective_config(request.config_file.as_deref(), &request.overrides)?;
    let target = match &request.out {
        Some(dir) => dir.clone(),
        None => default_run_dir(Path::new("runs")),
    };
    let dir = RunDir::create(&target, request.force)?;
    let record = run_closed_loop_with_progress(&config, &reference, progress)?;
    let summary = summarise(&record);
    write_run_files(dir.path(), &record, &summary, &config).map_err(|e| SimulateError::Output {
        path: dir.target().display().to_string(),
        reason: e.to_string(),
    })?;
    write_run_plots(dir.path(), &record)?;
    let dir = dir.commit()?;
    Ok(SimulateOutcome {
        dir,
        config,
        record,
        summary,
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
    let (config, reference) = effective_config(request.config_file.as_deref(), &request.overrides)?;
    let set = ScenarioSet::load(scenarios)?;
    let configs = set.effective_configs(&config, &reference)?;
    let target = match &request.out {
        Some(dir) => dir.clone(),
        None => default_run_dir(Path::new("runs")),
    };
    let dir = RunDir::create(&target, request.force)?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs.unwrap_or(0))
        .build()
        .map_err(|e| SimulateError::Jobs(e.to_string()))?;
    let runs = pool.install(|| run_scenarios(&set, &configs, &reference))?;
    let output = |path: &Path, e: &dyn std::fmt::Display| SimulateError::Output {
        path: path.display().to_string(),
        reason: e.to_string(),
    };
    for run in &runs {
        let sub = dir.path().join(&run.name);
        std::fs::create_dir(&sub).map_err(|e| output(&sub, &e))?;
        write_run_files(&sub, &run.record, &run.summary, &run.config)
            .map_err(|e| output(&sub, &e))?;
        write_run_plots(&sub, &run.record)?;
    }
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
    let dir = dir.commit()?;
    Ok(ScenariosOutcome { dir, runs, nominal })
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
        let worst = |v: &[f64; 6]| v.iter().fold(0.0_f64, |a, &b| a.max(b)) * 1e3;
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
    for j in 0..6 {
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
        c.controller.outer,
        c.run.h,
        outcome.record.samples.len()
    ));
    if c.controller.outer == crate::config::OuterKind::Mpc {
        out.push_str(&format!(
            "; QP ({}) solve time median {:.1} µs, max {:.1} µs; {} non-optimal",
            c.controller.solver, s.qp_time_us.median, s.qp_time_us.max, s.non_optimal_steps
        ));
    }
    out.push_str(&format!("; {} deadline misses\n", s.deadline_misses));
    let saturated = outcome
        .record
        .samples
        .iter()
        .filter(|r| r.saturated != 0)
        .count();
    if saturated > 0 {
        out.push_str(&format!("torque saturated on {saturated} samples\n"));
    }
    if let Some(t) = outcome.record.diverged_at {
        out.push_str(&format!(
            "warning: the loop diverged at t = {t} s; the run was stopped there\n"
        ));
    }
    out.push_str(&format!("results in {}\n", outcome.dir.display()));
    out
}
