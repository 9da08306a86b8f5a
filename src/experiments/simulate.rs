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
}

impl SimulateError {
    /// Whether the user can fix it (bad input, existing output): exit code 2.
    pub fn is_user_error(&self) -> bool {
        match self {
            SimulateError::Config(_) | SimulateError::Reference(_) | SimulateError::Sim(_) => true,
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
