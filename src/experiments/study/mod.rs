//! The studies behind `puma-mpc study`: each one a set of closed-loop runs
//! derived from one base configuration, summarised in tables and figures.
//!
//! | study | question | base configuration |
//! |---|---|---|
//! | `torque-limits` | no limit vs clipped torque vs torque-aware MPC | `experiments/torque_limits.toml` |
//! | `mismatch` | payload, inertia and friction unknown to the controller; MPC vs PD/PID/LQR | `experiments/paper.toml` |
//! | `offset-free` | a constant disturbance torque: does the error go to 0? | `experiments/offset_free.toml` |
//! | `sampling` | h ∈ {10, 5, 2, 1} ms at a fixed 1.5 s look-ahead | `experiments/paper.toml` |
//! | `noise` | measurement noise and encoder quantisation, Kalman filter vs raw measurements | `experiments/paper.toml` |
//! | `robustness` | PD, PID, LQR, the paper's MPC and the robust MPC on the lab scenario set | `experiments/robust.toml` |
//!
//! A study writes `<out>/<study>/`: `table.md` (every table, with the
//! question and notes), one CSV per table, its figures (PNG; the headline
//! figure also as SVG), and with `keep_runs` every variant's run files
//! (`runs/<variant>/trajectory.csv`, `summary.json`, `config.toml`). The
//! directory is written atomically, like a `simulate` run directory. The
//! variants of a study run in parallel (rayon); each run is deterministic,
//! so the tables do not depend on the machine except for the timing columns.

pub mod mismatch;
pub mod noise;
pub mod offset_free;
pub mod robustness;
pub mod sampling;
mod table;
pub mod torque_limits;

use std::fmt;
use std::path::{Path, PathBuf};
use std::str::FromStr;

use rayon::prelude::*;

pub use table::Table;

use crate::assembly::{load_reference, run_closed_loop};
use crate::config::{self, Config, ConfigError, EffectiveConfig};
use crate::io::run_dir::{RunDir, RunDirError};
use crate::io::run_files::write_run_files;
use crate::plot::study_plots::{write_panels, Panel};
use crate::plot::PlotError;
use crate::reference::ReferenceError;
use crate::sim::SimError;
use crate::sim::{summarise, RunRecord, Summary};

/// The studies, by the names users type.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum StudyKind {
    /// (a) no torque limit, (b) clipping, (c) torque-aware MPC.
    TorqueLimits,
    /// Model mismatch for MPC, PD, PID and LQR.
    Mismatch,
    /// Offset-free tracking under a constant disturbance torque.
    OffsetFree,
    /// Sampling period and horizon at a fixed look-ahead.
    Sampling,
    /// Measurement noise and quantisation, Kalman vs raw.
    Noise,
    /// Every outer loop on the lab scenario set.
    Robustness,
}

impl StudyKind {
    /// Every study, in the order `all` runs them.
    pub const ALL: [StudyKind; 6] = [
        StudyKind::TorqueLimits,
        StudyKind::Mismatch,
        StudyKind::OffsetFree,
        StudyKind::Sampling,
        StudyKind::Noise,
        StudyKind::Robustness,
    ];

    /// The name users type (and the study's directory name).
    pub fn as_str(self) -> &'static str {
        match self {
            StudyKind::TorqueLimits => "torque-limits",
            StudyKind::Mismatch => "mismatch",
            StudyKind::OffsetFree => "offset-free",
            StudyKind::Sampling => "sampling",
            StudyKind::Noise => "noise",
            StudyKind::Robustness => "robustness",
        }
    }

    /// The base configuration used when none is given.
    pub fn default_config(self) -> &'static str {
        match self {
            StudyKind::TorqueLimits => "experiments/torque_limits.toml",
            StudyKind::OffsetFree => "experiments/offset_free.toml",
            StudyKind::Robustness => "experiments/robust.toml",
            StudyKind::Mismatch | StudyKind::Sampling | StudyKind::Noise => {
                "experiments/paper.toml"
            }
        }
    }
}

impl fmt::Display for StudyKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for StudyKind {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::ALL
            .into_iter()
            .find(|k| k.as_str() == s)
            .ok_or_else(|| {
                format!(
                    "unknown study `{s}` (valid: torque-limits, mismatch, offset-free, sampling, noise, robustness)"
                )
            })
    }
}

/// What `study` is asked to do.
#[derive(Clone, Debug)]
pub struct StudyRequest {
    /// The study.
    pub kind: StudyKind,
    /// The base configuration (default: [`StudyKind::default_config`]).
    pub config_files: Vec<PathBuf>,
    /// `--robot`, `--tip`: the arm (over the base configuration's `[robot]`).
    pub robot: config::Overrides,
    /// The parent directory; the study writes `<out>/<study>/`.
    pub out: PathBuf,
    /// Replace an existing study directory.
    pub force: bool,
    /// Also write every variant's run files under `runs/<variant>/`.
    pub keep_runs: bool,
}

/// Why a study failed.
#[derive(Debug, thiserror::Error)]
pub enum StudyError {
    /// A bad configuration file or value.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// A bad reference file.
    #[error(transparent)]
    Reference(#[from] ReferenceError),
    /// The study directory exists or cannot be made.
    #[error(transparent)]
    RunDir(#[from] RunDirError),
    /// A closed loop could not be set up.
    #[error("variant `{variant}`: {source}")]
    Sim {
        /// The variant's label.
        variant: String,
        /// What went wrong.
        source: SimError,
    },
    /// The base configuration does not suit the study.
    #[error("{origin}: {reason}")]
    Unsuitable {
        /// The configuration file.
        origin: String,
        /// Why.
        reason: String,
    },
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
    /// The runs would hold too many samples ([`STUDY_MAX_SAMPLES`]).
    #[error("{0}")]
    TooLong(String),
}

impl StudyError {
    /// Whether the user can fix it: exit code 2.
    pub fn is_user_error(&self) -> bool {
        match self {
            StudyError::Config(_)
            | StudyError::Reference(_)
            | StudyError::Sim { .. }
            | StudyError::Unsuitable { .. }
            | StudyError::TooLong(_) => true,
            StudyError::RunDir(e) => matches!(e, RunDirError::Exists(_)),
            StudyError::Output { .. } | StudyError::Plot(_) => false,
        }
    }
}

/// One closed-loop run of a study.
#[derive(Clone, Debug)]
pub struct VariantRun {
    /// Its label (also its run directory's name under `runs/`).
    pub label: String,
    /// Its effective configuration.
    pub config: EffectiveConfig,
    /// The per-sample record.
    pub record: RunRecord,
    /// Its metrics.
    pub summary: Summary,
}

/// A figure a study draws: file stem, panels, height per panel. It is
/// written as `<name>.png` and `<name>.svg`.
#[derive(Clone, Debug)]
pub struct Figure {
    /// File name without extension.
    pub name: String,
    /// The panels, top to bottom.
    pub panels: Vec<Panel>,
    /// Pixels per panel.
    pub panel_height: u32,
}

/// What a study computed.
#[derive(Clone, Debug)]
pub struct StudyResult {
    /// The question the study answers (first line of `table.md`).
    pub question: String,
    /// Its tables.
    pub tables: Vec<Table>,
    /// Its figures.
    pub figures: Vec<Figure>,
    /// Every run.
    pub runs: Vec<VariantRun>,
}

/// What a finished study wrote.
#[derive(Clone, Debug)]
pub struct StudyOutcome {
    /// The study directory.
    pub dir: PathBuf,
    /// What it computed.
    pub result: StudyResult,
}

/// A study's base configuration: the file, read and checked.
pub fn base_config(request: &StudyRequest) -> Result<(Config, String), StudyError> {
    let files = if request.config_files.is_empty() {
        vec![PathBuf::from(request.kind.default_config())]
    } else {
        request.config_files.clone()
    };
    let (mut c, origin) = config::load_layered(&files)?;
    request.robot.apply(&mut c);
    config::validate(&c, &origin)?;
    // Sized to the arm, so variants that edit a per-joint field edit n.
    let c = config::fitted(&c, &origin)?;
    Ok((c, origin))
}

/// Most samples a study's runs may have in all: a study keeps every run's
/// record in memory for its tables and figures (about 800 bytes a sample
/// at up to 12 joints, so at most 400 MB); the shipped studies need under
/// 100 000.
pub const STUDY_MAX_SAMPLES: usize = 500_000;

/// Runs the closed loop of every `(label, config)` in parallel, in order.
/// Every configuration and reference is checked first, and a study whose
/// runs would hold more than [`STUDY_MAX_SAMPLES`] samples in all is
/// refused before any runs.
pub fn run_variants(variants: Vec<(String, Config)>) -> Result<Vec<VariantRun>, StudyError> {
    let prepared = variants
        .into_iter()
        .map(|(label, c)| {
            config::validate(&c, &label)?;
            let reference = load_reference(&c)?;
            let config = EffectiveConfig::new(c, reference.end_time(), &label)?;
            Ok((label, config, reference))
        })
        .collect::<Result<Vec<_>, StudyError>>()?;
    let total = prepared
        .iter()
        .fold(0usize, |n, (_, c, _)| n.saturating_add(c.n_samples()));
    if total > STUDY_MAX_SAMPLES {
        let (label, c, _) = &prepared[0];
        return Err(StudyError::TooLong(format!(
            "the study's {} runs (the first, `{label}`, {} s at h = {} s) have {total} samples in all; \
             a study keeps every run's record in memory and takes at most {STUDY_MAX_SAMPLES}: \
             shorten run.duration in the base configuration",
            prepared.len(),
            c.duration(),
            c.config().run.h
        )));
    }
    prepared
        .into_par_iter()
        .map(|(label, config, reference)| {
            let record =
                run_closed_loop(&config, &reference).map_err(|source| StudyError::Sim {
                    variant: label.clone(),
                    source,
                })?;
            let summary = summarise(&record);
            Ok(VariantRun {
                label,
                config,
                record,
                summary,
            })
        })
        .collect()
}

/// Runs one study and writes its directory.
pub fn run_study(request: &StudyRequest) -> Result<StudyOutcome, StudyError> {
    let (base, origin) = base_config(request)?;
    let target = request.out.join(request.kind.as_str());
    let dir = RunDir::create(&target, request.force)?;
    let result = match request.kind {
        StudyKind::TorqueLimits => torque_limits::study(&base, &origin)?,
        StudyKind::Mismatch => mismatch::study(&base)?,
        StudyKind::OffsetFree => offset_free::study(&base)?,
        StudyKind::Sampling => sampling::study(&base)?,
        StudyKind::Noise => noise::study(&base)?,
        StudyKind::Robustness => robustness::study(&base, Path::new(robustness::LAB_SCENARIOS))?,
    };
    write_result(dir.path(), request, &origin, &result)?;
    // `--force` replaces what the study writes, not the rest of the
    // directory: files it does not rebuild (the committed
    // `robustness/scenarios-*.csv`, which `simulate --scenarios` makes) are
    // carried into the new directory before it replaces the old one.
    keep_what_is_not_rebuilt(&target, dir.path())?;
    let dir = dir.commit()?;
    Ok(StudyOutcome { dir, result })
}

/// Copies every file and directory of `old` that `new` does not have into
/// `new` (nothing when `old` does not exist).
// `pub` only for its tests, outside the crate in tests/ (so that
// `cargo test` compiles the library once): not part of the API.
#[doc(hidden)]
pub fn keep_what_is_not_rebuilt(old: &Path, new: &Path) -> Result<(), StudyError> {
    let entries = match std::fs::read_dir(old) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(e) => return Err(output_err(old)(e)),
    };
    for entry in entries {
        let entry = entry.map_err(output_err(old))?;
        let (from, to) = (entry.path(), new.join(entry.file_name()));
        // `runs/` is the study's own (with --runs): never carried over stale.
        if std::fs::symlink_metadata(&to).is_ok() || entry.file_name() == "runs" {
            continue;
        }
        let kind = entry.file_type().map_err(output_err(&from))?;
        if kind.is_dir() {
            std::fs::create_dir(&to).map_err(output_err(&to))?;
            keep_what_is_not_rebuilt(&from, &to)?;
        } else if kind.is_file() {
            std::fs::copy(&from, &to).map_err(output_err(&to))?;
        }
    }
    Ok(())
}

fn output_err(path: &Path) -> impl FnOnce(std::io::Error) -> StudyError + '_ {
    move |e| StudyError::Output {
        path: path.display().to_string(),
        reason: e.to_string(),
    }
}

fn write_result(
    dir: &Path,
    request: &StudyRequest,
    origin: &str,
    result: &StudyResult,
) -> Result<(), StudyError> {
    let mut md = format!(
        "# Study `{}`\n\n{}\n\nBase configuration: `{origin}`. Regenerate with \
         `puma-mpc study {} --config {origin}`.\n",
        request.kind, result.question, request.kind
    );
    for table in &result.tables {
        md.push('\n');
        md.push_str(&table.to_markdown());
        let csv = dir.join(format!("{}.csv", table.name));
        std::fs::write(&csv, table.to_csv()).map_err(output_err(&csv))?;
    }
    let md_path = dir.join("table.md");
    std::fs::write(&md_path, md).map_err(output_err(&md_path))?;
    for fig in &result.figures {
        let png = dir.join(format!("{}.png", fig.name));
        write_panels(&png, &fig.panels, fig.panel_height)?;
    }
    if request.keep_runs {
        for run in &result.runs {
            let d = dir.join("runs").join(&run.label);
            std::fs::create_dir_all(&d).map_err(output_err(&d))?;
            write_run_files(&d, &run.record, &run.summary, &run.config).map_err(output_err(&d))?;
        }
    }
    Ok(())
}

/// RMS over the arm's n joints of the per-joint RMS errors (the RMS of all
/// samples of all joints) [rad].
pub fn overall_rms(s: &Summary) -> f64 {
    let n = s.rms_error.len().max(1) as f64;
    (s.rms_error.iter().map(|v| v * v).sum::<f64>() / n).sqrt()
}

/// The joints of the runs' arm in a column head: `"e"` and 7 give
/// `e1…e7`, `"|e"`, `"|"` give `|e1|…|e7|`.
pub fn joint_range(prefix: &str, n: usize, suffix: &str) -> String {
    format!("{prefix}1{suffix}…{prefix}{n}{suffix}")
}

/// The number of joints of the runs (6 when there are none).
pub fn runs_joints(runs: &[VariantRun]) -> usize {
    runs.first().map_or(6, |r| r.summary.rms_error.len())
}

/// The largest of the per-joint max |e| [rad].
pub fn overall_max(s: &Summary) -> f64 {
    s.max_abs_error.iter().copied().fold(0.0, f64::max)
}

/// Six values in mrad, `a / b / c / d / e / f`, 3 significant digits.
pub fn joints_mrad(v: &[f64]) -> String {
    v.iter()
        .map(|x| sig3(x * 1e3))
        .collect::<Vec<_>>()
        .join(" / ")
}

/// A number with 3 significant digits (plain notation for 1e-3 ≤ |x| < 1e5).
pub fn sig3(x: f64) -> String {
    if x == 0.0 {
        return "0".to_string();
    }
    if !x.is_finite() {
        return x.to_string();
    }
    let a = x.abs();
    if !(1e-3..1e5).contains(&a) {
        return format!("{x:.2e}");
    }
    let digits = (2 - a.log10().floor() as i32).max(0) as usize;
    format!("{x:.digits$}")
}

/// The error of joint j over time [mrad] as plot points.
pub fn error_curve(run: &VariantRun, j: usize) -> Vec<(f64, f64)> {
    run.record
        .samples
        .iter()
        .map(|s| (s.t, s.e[j] * 1e3))
        .collect()
}
