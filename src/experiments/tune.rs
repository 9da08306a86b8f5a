//! `tune`: runs the points of a [`Grid`] (in parallel, sharded, resumable)
//! into `results.csv`, and merges shard directories into a ranking.
//!
//! A point's row is appended and flushed the moment it finishes, so a killed
//! run loses only the points in flight; `--resume` skips the keys already in
//! the file (a torn last line is cut off first). When the run completes, the
//! file is rewritten in index order, so the same grid gives the same file
//! whatever the number of jobs. Points whose configuration is invalid are
//! listed in `skipped.csv` and never run. Points are prepared one at a
//! time, in index order, as the workers ask for them, so memory does not
//! grow with the size of the grid. Every shard directory holds a copy
//! of the grid (`grid.toml`), so `tune merge` can check that every point of
//! the grid is present exactly once.

use std::collections::{BTreeMap, HashSet};
use std::fs::{self, File, OpenOptions};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use rayon::prelude::*;
use toml::{Table, Value};

use crate::plot::tune_plots::{write_tune_plot, TuneAxis, TunePoint};
use crate::robot::JointVector;
use crate::sim::Summary;

use super::grid::{
    config_key, stable_key, value_label, Aggregate, Grid, GridError, Metric, Objective,
};

/// What one closed-loop run of a point measured: `simulate`'s summary, and
/// whether the loop diverged; on a grid with scenarios, one such per
/// scenario and their aggregate.
#[derive(Debug, Clone, PartialEq)]
pub struct PointMetrics {
    /// The run's metrics, as `simulate` writes them to `summary.json` (with
    /// scenarios: per joint the worst, or the mean, over the scenarios).
    pub summary: Summary,
    /// The loop diverged (non-finite or exploding state) before the end (on
    /// any scenario).
    pub diverged: bool,
    /// Per scenario, in the scenario file's order (empty without scenarios).
    pub scenarios: Vec<PointMetrics>,
    /// Whether the controller would meet its deadline on an unloaded
    /// machine, estimated from the run (see [`DeadlineEstimate`]).
    pub deadline: DeadlineEstimate,
}

/// The controller step's worst case on this machine when nothing else
/// runs, from one run: the fastest step per QP iteration the run saw (a
/// minimum, which a busy machine can only make larger by slowing every
/// sample) times the most iterations a sample needed (deterministic).
/// Ranking uses it only with `--rank-deadline`; the wall-clock
/// `deadline_misses` column stays a record of what happened.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DeadlineEstimate {
    /// Estimated worst controller step [µs].
    pub worst_step_us: f64,
    /// `worst_step_us` within the sample period.
    pub feasible: bool,
}

/// [`DeadlineEstimate`] as the samples come (no record kept).
#[derive(Debug, Clone, Copy)]
pub struct DeadlineTracker {
    h: f64,
    per_iter: f64,
    most: u32,
}

impl DeadlineTracker {
    /// For a run of sample period `h`.
    pub fn new(h: f64) -> Self {
        DeadlineTracker {
            h,
            per_iter: f64::INFINITY,
            most: 0,
        }
    }

    /// Takes one sample.
    pub fn observe(&mut self, s: &crate::sim::SampleRecord) {
        self.per_iter = self.per_iter.min(s.step_us / f64::from(s.qp_iters + 1));
        self.most = self.most.max(s.qp_iters);
    }

    /// The estimate over the samples so far.
    pub fn estimate(&self) -> DeadlineEstimate {
        if !self.per_iter.is_finite() {
            return DeadlineEstimate {
                worst_step_us: 0.0,
                feasible: true,
            };
        }
        let worst_step_us = self.per_iter * f64::from(self.most + 1);
        DeadlineEstimate {
            worst_step_us,
            feasible: worst_step_us <= self.h * 1e6,
        }
    }
}

impl PointMetrics {
    /// One run's metrics.
    pub fn single(summary: Summary, diverged: bool, deadline: DeadlineEstimate) -> Self {
        PointMetrics {
            summary,
            diverged,
            scenarios: Vec::new(),
            deadline,
        }
    }

    /// The metrics of one point over several scenarios: per joint and
    /// metric the worst or the mean (`aggregate`), divergence and
    /// violations if any scenario has them, deadline misses and
    /// non-optimal steps summed, QP times the worst.
    pub fn over_scenarios(runs: Vec<PointMetrics>, aggregate: Aggregate) -> Self {
        let mut summary = runs.first().map(|r| r.summary).unwrap_or_default();
        let joint = |pick: &dyn Fn(&Summary) -> &JointVector| -> JointVector {
            let n = runs.first().map_or(0, |r| pick(&r.summary).len());
            JointVector::from_fn(n, |j| {
                aggregate.of(runs.iter().map(|r| pick(&r.summary)[j]))
            })
        };
        summary.rms_error = joint(&|s| &s.rms_error);
        summary.max_abs_error = joint(&|s| &s.max_abs_error);
        summary.iae = joint(&|s| &s.iae);
        summary.max_abs_u = joint(&|s| &s.max_abs_u);
        summary.max_abs_tau = joint(&|s| &s.max_abs_tau);
        let worst =
            |f: &dyn Fn(&Summary) -> f64| runs.iter().map(|r| f(&r.summary)).fold(0.0, f64::max);
        summary.constraint_violation_max.u = worst(&|s| s.constraint_violation_max.u);
        summary.constraint_violation_max.du = worst(&|s| s.constraint_violation_max.du);
        summary.constraint_violation_max.z = worst(&|s| s.constraint_violation_max.z);
        summary.constraint_violation_samples = runs
            .iter()
            .map(|r| r.summary.constraint_violation_samples)
            .sum();
        summary.qp_time_us.median = worst(&|s| s.qp_time_us.median);
        summary.qp_time_us.p99 = worst(&|s| s.qp_time_us.p99);
        summary.qp_time_us.max = worst(&|s| s.qp_time_us.max);
        summary.deadline_misses = runs.iter().map(|r| r.summary.deadline_misses).sum();
        summary.non_optimal_steps = runs.iter().map(|r| r.summary.non_optimal_steps).sum();
        let deadline = DeadlineEstimate {
            worst_step_us: runs
                .iter()
                .map(|r| r.deadline.worst_step_us)
                .fold(0.0, f64::max),
            feasible: runs.iter().all(|r| r.deadline.feasible),
        };
        PointMetrics {
            summary,
            diverged: runs.iter().any(|r| r.diverged),
            scenarios: runs,
            deadline,
        }
    }

    /// `ok`, or why the point is ranked last: deterministic (from the
    /// simulation alone, never from wall-clock time). A violation is a
    /// sample past a limit the loop applies by more than
    /// [`VIOLATION_TOLERANCE`](crate::sim::record::VIOLATION_TOLERANCE) of
    /// its scale, so the solver's rounding does not rank a point last.
    pub fn status(&self) -> &'static str {
        if self.diverged {
            "diverged"
        } else if self.summary.constraint_violation_samples > 0 {
            "violation"
        } else {
            "ok"
        }
    }

    /// The objective: Σ weight · (metric summed over joints); with
    /// scenarios, each scenario's objective aggregated as the objective says.
    pub fn objective(&self, objective: &Objective) -> f64 {
        if !self.scenarios.is_empty() {
            return objective
                .aggregate
                .of(self.scenarios.iter().map(|s| s.objective(objective)));
        }
        objective
            .terms
            .iter()
            .map(|&(metric, w)| {
                let s = &self.summary;
                let per_joint = match metric {
                    Metric::RmsError => &s.rms_error,
                    Metric::MaxAbsError => &s.max_abs_error,
                    Metric::Iae => &s.iae,
                    Metric::Effort => &s.max_abs_tau,
                };
                w * per_joint.iter().sum::<f64>()
            })
            .sum()
    }
}

/// How a grid point becomes a closed-loop run: the configuration schema and
/// the simulation engine, kept out of this module.
pub trait PointEvaluator: Sync {
    /// A validated configuration.
    type Config: Send + Sync;

    /// Validates a point's configuration tree; gives the configuration and its
    /// effective form as TOML text (what `simulate --config` reads), or why
    /// the point cannot run.
    fn prepare(&self, tree: &Table) -> Result<(Self::Config, String), PointError>;

    /// Runs the closed loop of one point. An error is a run that could not
    /// be completed; it is recorded as `failed`, never stops the grid.
    fn evaluate(&self, config: &Self::Config) -> Result<PointMetrics, String>;

    /// What the points read besides the grid (`tune --ref FILE`), one line:
    /// kept in the output's `inputs.txt`, so that resuming with other
    /// inputs is refused rather than mixed into the same results.
    fn inputs(&self) -> String {
        String::new()
    }
}

/// Why a grid point cannot run.
#[derive(Debug, Clone, PartialEq)]
pub enum PointError {
    /// The point is not a valid configuration (p < m, …): skipped and counted.
    Invalid(String),
    /// The grid itself is wrong (an unknown field, a bad reference file): the
    /// whole run stops with this message.
    Fatal(String),
}

/// Errors of `tune` and `tune merge`.
#[derive(Debug, thiserror::Error)]
pub enum TuneError {
    /// The grid file is wrong.
    #[error(transparent)]
    Grid(#[from] GridError),
    /// A file could not be read or written.
    #[error("{file}: {source}")]
    Io {
        /// The file.
        file: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// Anything else the user must fix (a message naming the file).
    #[error("{0}")]
    Usage(String),
}

fn io_err(file: &Path) -> impl FnOnce(std::io::Error) -> TuneError + '_ {
    move |source| TuneError::Io {
        file: file.to_path_buf(),
        source,
    }
}

/// Which part of the grid this process runs: points with index ≡ `index` (mod `count`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// I in `--shard I/N`.
    pub index: usize,
    /// N in `--shard I/N`.
    pub count: usize,
}

impl Shard {
    /// The whole grid.
    pub const ALL: Shard = Shard { index: 0, count: 1 };

    /// Parses `I/N` with 0 ≤ I < N.
    pub fn parse(s: &str) -> Result<Shard, String> {
        let err = || format!("--shard `{s}`: expected I/N with 0 ≤ I < N, e.g. 0/4");
        let (i, n) = s.split_once('/').ok_or_else(err)?;
        let index: usize = i.trim().parse().map_err(|_| err())?;
        let count: usize = n.trim().parse().map_err(|_| err())?;
        if count == 0 || index >= count {
            return Err(err());
        }
        Ok(Shard { index, count })
    }

    fn owns(self, point: usize) -> bool {
        point % self.count == self.index
    }
}

/// Settings of one `tune` run.
#[derive(Debug, Clone)]
pub struct TuneOptions {
    /// Output directory.
    pub out: PathBuf,
    /// Parallel jobs (≥ 1).
    pub jobs: usize,
    /// The part of the grid to run.
    pub shard: Shard,
    /// Skip points already in `results.csv`.
    pub resume: bool,
    /// Stop after this many points have run (for tests of resuming).
    pub max_points: Option<usize>,
    /// Show a progress bar on stderr.
    pub progress: bool,
}

/// What a `tune` run did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TuneReport {
    /// Points of this shard in the grid.
    pub shard_points: usize,
    /// Points run now.
    pub ran: usize,
    /// Points skipped because already in `results.csv`.
    pub resumed: usize,
    /// Points skipped as invalid configurations.
    pub invalid: usize,
    /// Whether every point of the shard is now in `results.csv` or `skipped.csv`.
    pub complete: bool,
}

const TAIL_COLUMNS: [&str; 9] = [
    "qp_median_us",
    "qp_max_us",
    "deadline_misses",
    "constraint_violation_max",
    "non_optimal_steps",
    "worst_step_estimate_us",
    "deadline_feasible",
    "status",
    "objective",
];

/// The header of `results.csv` for a grid (per-joint columns for its
/// base configuration's arm, [`Grid::joints`]).
pub fn results_header(grid: &Grid) -> Result<Vec<String>, TuneError> {
    let mut h = vec!["index".to_string(), "key".to_string()];
    h.extend(grid.axes.iter().map(|a| a.field.clone()));
    let n = grid.joints().map_err(TuneError::Usage)?;
    for (g, _) in Summary::default().per_joint() {
        h.extend((1..=n).map(|j| format!("{g}{j}")));
    }
    h.extend(TAIL_COLUMNS.iter().map(|s| s.to_string()));
    if let Some(set) = &grid.scenarios {
        h.extend(
            set.scenarios
                .iter()
                .map(|s| format!("objective_{}", s.name)),
        );
    }
    Ok(h)
}

/// The position of column `name` in a `results.csv` header.
pub fn column(header: &[String], name: &str) -> Option<usize> {
    header.iter().position(|h| h == name)
}

fn fmt_f(x: f64) -> String {
    // Shortest round-trip form: bit-for-bit comparable across runs.
    format!("{x:?}")
}

/// One row of `results.csv` for an arm of `n_joints` joints: the same
/// columns as [`results_header`] whether the point ran or failed.
// `pub` only for its tests, outside the crate in tests/ (so that
// `cargo test` compiles the library once): not part of the API.
#[doc(hidden)]
pub fn result_row(
    index: usize,
    key: &str,
    values: &[Value],
    m: &Result<PointMetrics, String>,
    objective: &Objective,
    n_joints: usize,
    n_scenarios: usize,
) -> Vec<String> {
    let mut row = vec![index.to_string(), key.to_string()];
    row.extend(values.iter().map(value_label));
    match m {
        Ok(m) => {
            let s = &m.summary;
            for (_, g) in s.per_joint() {
                row.extend(g.iter().map(|&x| fmt_f(x)));
            }
            let v = &s.constraint_violation_max;
            row.push(fmt_f(s.qp_time_us.median));
            row.push(fmt_f(s.qp_time_us.max));
            row.push(s.deadline_misses.to_string());
            row.push(fmt_f(v.u.max(v.du).max(v.z)));
            row.push(s.non_optimal_steps.to_string());
            row.push(fmt_f(m.deadline.worst_step_us));
            row.push(m.deadline.feasible.to_string());
            row.push(m.status().to_string());
            row.push(fmt_f(m.objective(objective)));
            for s in &m.scenarios {
                row.push(fmt_f(s.objective(objective)));
            }
        }
        Err(_) => {
            // The per-joint groups and the tail before `status`, empty.
            let per_joint = Summary::default().per_joint().len() * n_joints;
            let tail = TAIL_COLUMNS.len() - 2;
            row.extend(std::iter::repeat_n(String::new(), per_joint + tail));
            row.push("failed".to_string());
            row.push(fmt_f(f64::INFINITY));
            row.extend(std::iter::repeat_n(fmt_f(f64::INFINITY), n_scenarios));
        }
    }
    row
}

fn csv_line(fields: &[String]) -> Vec<u8> {
    let mut w = csv::WriterBuilder::new().from_writer(Vec::new());
    // Writing to a Vec cannot fail.
    let _ = w.write_record(fields);
    w.into_inner().unwrap_or_default()
}

/// Reads `results.csv` (or `skipped.csv`) rows. Only a torn last line (one
/// without its newline: each row is written whole with its newline, so that
/// is what a kill mid-write leaves) is cut off, so that a resumed run
/// appends cleanly; a whole line of the wrong width anywhere, the header
/// included, is an error naming the line, and nothing is cut: finished
/// results are never deleted.
// `pub` only for its tests, outside the crate in tests/ (so that
// `cargo test` compiles the library once): not part of the API.
#[doc(hidden)]
pub fn read_rows(path: &Path, n_fields: usize) -> Result<Vec<Vec<String>>, TuneError> {
    let mut file = match OpenOptions::new().read(true).write(true).open(path) {
        Ok(f) => f,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(io_err(path)(e)),
    };
    let mut bytes = Vec::new();
    file.read_to_end(&mut bytes).map_err(io_err(path))?;
    let mut rows = Vec::new();
    let mut good_len = 0usize;
    let mut lines = bytes
        .split_inclusive(|&b| b == b'\n')
        .enumerate()
        .peekable();
    while let Some((i, line)) = lines.next() {
        let last = lines.peek().is_none();
        let whole = line.ends_with(b"\n");
        let rec = csv::ReaderBuilder::new()
            .has_headers(false)
            .from_reader(line)
            .records()
            .next()
            .and_then(Result::ok);
        let fields = rec.as_ref().map_or(0, |r| r.len());
        if whole && fields == n_fields {
            if i > 0 {
                let rec = rec.expect("a record of n_fields fields");
                rows.push(rec.iter().map(str::to_string).collect());
            }
            good_len += line.len();
        } else if last && !whole {
            break;
        } else {
            return Err(TuneError::Usage(format!(
                "{}:{}: {} fields where the header of this grid has {n_fields}; \
                 the file is not this grid's (another arm or axes?) or was edited; \
                 nothing was changed",
                path.display(),
                i + 1,
                fields
            )));
        }
    }
    if good_len < bytes.len() {
        file.set_len(good_len as u64).map_err(io_err(path))?;
    }
    Ok(rows)
}

/// An append-only CSV file that flushes each row whole.
struct RowSink {
    file: File,
}

impl RowSink {
    fn open(path: &Path, header: &[String]) -> Result<RowSink, TuneError> {
        let exists = path.exists() && fs::metadata(path).map(|m| m.len() > 0).unwrap_or(false);
        let mut file = OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
            .map_err(io_err(path))?;
        if !exists {
            file.write_all(&csv_line(header)).map_err(io_err(path))?;
        }
        Ok(RowSink { file })
    }

    fn push(&mut self, row: &[String]) -> std::io::Result<()> {
        // One write of the whole line, then a flush to the OS.
        self.file.write_all(&csv_line(row))?;
        self.file.flush()
    }
}

/// Rewrites a CSV file with its rows sorted by the first column (the index),
/// through a temporary file and a rename.
fn rewrite_sorted(
    path: &Path,
    header: &[String],
    mut rows: Vec<Vec<String>>,
) -> Result<(), TuneError> {
    rows.sort_by_key(|r| r[0].parse::<usize>().unwrap_or(usize::MAX));
    let tmp = path.with_extension("csv.tmp");
    let mut bytes = csv_line(header);
    for r in &rows {
        bytes.extend(csv_line(r));
    }
    fs::write(&tmp, bytes).map_err(io_err(&tmp))?;
    fs::rename(&tmp, path).map_err(io_err(path))
}

fn skipped_header() -> Vec<String> {
    vec!["index".into(), "key".into(), "reason".into()]
}

/// Writes the grid as run (base inline, axes expanded) so a shard directory
/// is self-describing.
fn grid_toml(grid: &Grid) -> String {
    let mut t = Table::new();
    t.insert("base".into(), Value::Table(grid.base.clone()));
    let mut obj = Table::new();
    let mut weights = Table::new();
    for (m, w) in &grid.objective.terms {
        weights.insert(m.name().into(), Value::Float(*w));
    }
    obj.insert("weights".into(), Value::Table(weights));
    obj.insert(
        "aggregate".into(),
        Value::String(grid.objective.aggregate.name().into()),
    );
    t.insert("objective".into(), Value::Table(obj));
    if let Some(set) = &grid.scenarios {
        let entries = set
            .scenarios
            .iter()
            .map(|s| {
                let mut e = s.overlay.clone();
                e.insert("name".into(), Value::String(s.name.clone()));
                e.insert("description".into(), Value::String(s.description.clone()));
                Value::Table(e)
            })
            .collect();
        t.insert("scenario".into(), Value::Array(entries));
    }
    let axes = grid
        .axes
        .iter()
        .map(|a| {
            let mut at = Table::new();
            at.insert("field".into(), Value::String(a.field.clone()));
            at.insert("values".into(), Value::Array(a.values.clone()));
            Value::Table(at)
        })
        .collect();
    t.insert("axis".into(), Value::Array(axes));
    toml::to_string(&t).unwrap_or_default()
}

/// Runs the shard of `grid` selected by `opts` with `eval`, into `opts.out`.
pub fn run_tune<E: PointEvaluator>(
    grid: &Grid,
    eval: &E,
    opts: &TuneOptions,
) -> Result<TuneReport, TuneError> {
    let results_path = opts.out.join("results.csv");
    let skipped_path = opts.out.join("skipped.csv");
    if results_path.exists() && !opts.resume {
        return Err(TuneError::Usage(format!(
            "{}: exists; use --resume to continue that run or --out for a new directory",
            results_path.display()
        )));
    }
    fs::create_dir_all(&opts.out).map_err(io_err(&opts.out))?;
    let grid_path = opts.out.join("grid.toml");
    let grid_text = grid_toml(grid);
    if opts.resume && grid_path.exists() {
        let old = fs::read_to_string(&grid_path).map_err(io_err(&grid_path))?;
        if old != grid_text {
            return Err(TuneError::Usage(format!(
                "{}: the directory holds a different grid; resume it with the same grid file",
                grid_path.display()
            )));
        }
    }
    // The shard and the inputs outside the grid must be the resumed run's
    // too: another shard's points or another reference's results would be
    // mixed into these rows.
    let shard = format!("{}/{}\n", opts.shard.index, opts.shard.count);
    let inputs = format!("{}\n", eval.inputs());
    for (name, text, what) in [
        ("shard.txt", &shard, "--shard"),
        ("inputs.txt", &inputs, "--ref"),
    ] {
        let path = opts.out.join(name);
        if opts.resume {
            match fs::read_to_string(&path) {
                Ok(old) if old != *text => {
                    return Err(TuneError::Usage(format!(
                        "{}: the run being resumed had {what} `{}`, this one `{}`; resume it with the same {what}",
                        path.display(),
                        old.trim(),
                        text.trim()
                    )))
                }
                Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                    return Err(io_err(&path)(e))
                }
                _ => {}
            }
        }
    }
    fs::write(&grid_path, &grid_text).map_err(io_err(&grid_path))?;
    for (name, text) in [("shard.txt", &shard), ("inputs.txt", &inputs)] {
        let path = opts.out.join(name);
        fs::write(&path, text).map_err(io_err(&path))?;
    }

    let header = results_header(grid)?;
    if let Some(set) = &grid.scenarios {
        // Per-joint scenario fields against the grid's arm, before any run.
        let base = grid.base_config().map_err(TuneError::Usage)?;
        set.check_against(&base)
            .map_err(|e| TuneError::Usage(e.to_string()))?;
    }
    let done_rows = read_rows(&results_path, header.len())?;
    // A point is done when its row holds its index and its configuration's
    // key: two points of one configuration (an axis value given twice, or
    // a scalar and its per-joint list) each need their own row.
    let done: HashSet<(String, String)> = done_rows
        .iter()
        .map(|r| (r[0].clone(), r[1].clone()))
        .collect();
    // A row for a point whose configuration now has another key was run
    // on other inputs (an edited URDF or reference, another
    // --ref-extra-columns): mixing it with this run's rows would rank two
    // experiments together and leave the shard over-full for good.
    let done_key: std::collections::HashMap<String, String> = done_rows
        .iter()
        .map(|r| (r[0].clone(), r[1].clone()))
        .collect();
    let skipped_rows = read_rows(&skipped_path, 3)?;
    let already_skipped: HashSet<usize> = skipped_rows
        .iter()
        .filter_map(|r| r[0].parse().ok())
        .collect();

    // The points are prepared lazily, in index order, as the workers ask
    // for them (rayon's `par_bridge` pulls one at a time under a lock), so
    // at most a few prepared points exist at once, whatever the size of the
    // grid: invalid ones are recorded, done ones dropped, the rest run.
    let shard_points = (0..grid.len()).filter(|&i| opts.shard.owns(i));
    let mut report = TuneReport::default();
    let n = grid.len();
    report.shard_points = if opts.shard.index < n {
        (n - 1 - opts.shard.index) / opts.shard.count + 1
    } else {
        0
    };
    let (results_existed, skipped_existed) = (results_path.exists(), skipped_path.exists());
    let skipped_sink = Mutex::new(RowSink::open(&skipped_path, &skipped_header())?);
    let n_scenarios = grid.scenarios.as_ref().map_or(0, |s| s.scenarios.len());
    let n_joints = grid.joints().map_err(TuneError::Usage)?;
    let sink = Mutex::new(RowSink::open(&results_path, &header)?);
    let bar = progress_bar(report.shard_points as u64, opts.progress);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(opts.jobs.max(1))
        .build()
        .map_err(|e| TuneError::Usage(format!("--jobs: {e}")))?;
    let write_error: Mutex<Option<(PathBuf, std::io::Error)>> = Mutex::new(None);
    let keep_error = |path: &Path, e: std::io::Error| {
        if let Ok(mut w) = write_error.lock() {
            w.get_or_insert((path.to_path_buf(), e));
        }
    };
    let mut fatal: Option<String> = None;
    let (mut ran, mut resumed, mut invalid) = (0usize, 0usize, 0usize);
    let todo = shard_points
        .map_while(|index| {
            if fatal.is_some() {
                return None;
            }
            let point = match grid.point(index) {
                Ok(p) => p,
                Err(message) => {
                    fatal = Some(message);
                    return None;
                }
            };
            let item = match eval.prepare(&point.config) {
                Err(PointError::Fatal(message)) => {
                    fatal = Some(message);
                    return None;
                }
                Err(PointError::Invalid(reason)) => {
                    invalid += 1;
                    if !already_skipped.contains(&index) {
                        let row = [index.to_string(), config_key(&point.config), reason];
                        if let Ok(mut s) = skipped_sink.lock() {
                            if let Err(e) = s.push(&row) {
                                keep_error(&skipped_path, e);
                            }
                        }
                    }
                    None
                }
                Ok((config, effective)) => {
                    let key = stable_key(&effective);
                    if let Some(old) = done_key.get(&index.to_string()) {
                        if *old != key && !done.contains(&(index.to_string(), key.clone())) {
                            fatal = Some(format!(
                                "{}: point {index}'s row has key {old}, but its configuration now has key {key}: \
                                 the inputs changed since it ran (a URDF, the reference or its options); \
                                 resume with the same inputs, or use a new --out",
                                results_path.display()
                            ));
                            return None;
                        }
                    }
                    if done.contains(&(index.to_string(), key.clone())) {
                        resumed += 1;
                        None
                    } else if opts.max_points.is_some_and(|k| ran >= k) {
                        None
                    } else {
                        ran += 1;
                        Some((index, key, point.values, config))
                    }
                }
            };
            if item.is_none() {
                bar.inc(1);
            }
            Some(item)
        })
        .flatten();
    pool.install(|| {
        todo.par_bridge().for_each(|(index, key, values, config)| {
            let metrics = eval.evaluate(&config);
            let row = result_row(
                index,
                &key,
                &values,
                &metrics,
                &grid.objective,
                n_joints,
                n_scenarios,
            );
            if let Ok(mut s) = sink.lock() {
                if let Err(e) = s.push(&row) {
                    keep_error(&results_path, e);
                }
            }
            bar.inc(1);
        });
    });
    bar.finish_and_clear();
    if let Some(message) = fatal {
        // Nothing ran before a grid error found at the first point: leave
        // no new results or skipped file behind, as when every point was
        // prepared before any ran (points run before a later one are kept
        // for --resume).
        if ran == 0 {
            drop(sink);
            drop(skipped_sink);
            if !results_existed {
                let _ = fs::remove_file(&results_path);
            }
            if !skipped_existed {
                let _ = fs::remove_file(&skipped_path);
            }
        }
        return Err(TuneError::Usage(message));
    }
    if let Some((path, e)) = write_error.into_inner().ok().flatten() {
        return Err(io_err(&path)(e));
    }
    report.ran = ran;
    report.resumed = resumed;
    report.invalid = invalid;

    let rows = read_rows(&results_path, header.len())?;
    report.complete = rows.len() + report.invalid == report.shard_points;
    if report.complete {
        rewrite_sorted(&results_path, &header, rows)?;
        let skipped = read_rows(&skipped_path, 3)?;
        rewrite_sorted(&skipped_path, &skipped_header(), skipped)?;
    }
    Ok(report)
}

fn progress_bar(len: u64, show: bool) -> indicatif::ProgressBar {
    use std::io::IsTerminal;
    if !show || !std::io::stderr().is_terminal() {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new(len);
    if let Ok(style) =
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} points, {per_sec}, ETA {eta}")
    {
        bar.set_style(style);
    }
    bar
}

/// One ranked row of a merged grid.
#[derive(Debug, Clone, PartialEq)]
pub struct RankedPoint {
    /// The `results.csv` row.
    pub row: Vec<String>,
    /// Its objective (∞ for a failed point).
    pub objective: f64,
    /// Its status (`ok` ranks before everything else).
    pub status: String,
    /// Its estimated deadline feasibility (ranks with `--rank-deadline`).
    pub deadline_feasible: bool,
}

/// What `tune merge` produced.
#[derive(Debug, Clone)]
pub struct MergeReport {
    /// The figure written (`heatmap.png` or `scatter.png`), if any.
    pub figure: Option<PathBuf>,
    /// Points in the grid.
    pub grid_points: usize,
    /// Points with a result.
    pub results: usize,
    /// Points skipped as invalid.
    pub invalid: usize,
    /// All results, best first.
    pub ranked: Vec<RankedPoint>,
    /// The header of the rows.
    pub header: Vec<String>,
}

/// Joins shard directories: checks every point of the grid is present exactly
/// once, ranks them (by status, then objective; with `rank_deadline`,
/// points estimated to miss the deadline after the others of their status),
/// and writes `results.csv` (all, by index), `best.csv` (the
/// top `top`, with a rank column) and `best.toml` (the winner's effective
/// configuration) into `out`.
pub fn merge<E: PointEvaluator>(
    dirs: &[PathBuf],
    out: &Path,
    top: usize,
    eval: &E,
    rank_deadline: bool,
) -> Result<MergeReport, TuneError> {
    let first = dirs
        .first()
        .ok_or_else(|| TuneError::Usage("tune merge: give at least one shard directory".into()))?;
    let grid = Grid::from_file(&first.join("grid.toml"))?;
    let header = results_header(&grid)?;
    let mut by_index: BTreeMap<usize, (PathBuf, Vec<String>)> = BTreeMap::new();
    let mut skipped: BTreeMap<usize, PathBuf> = BTreeMap::new();
    // Shards run on other inputs (another --ref) are other experiments.
    let inputs_of = |dir: &Path| fs::read_to_string(dir.join("inputs.txt")).ok();
    let first_inputs = inputs_of(first);
    for dir in dirs {
        let g = dir.join("grid.toml");
        let text = fs::read_to_string(&g).map_err(io_err(&g))?;
        if text != grid_toml(&grid) {
            return Err(TuneError::Usage(format!(
                "{}: a different grid than {}",
                g.display(),
                first.join("grid.toml").display()
            )));
        }
        let inputs = inputs_of(dir);
        if inputs != first_inputs {
            return Err(TuneError::Usage(format!(
                "{}: ran on `{}`, {} on `{}`; shards on other inputs do not merge",
                dir.join("inputs.txt").display(),
                inputs.as_deref().unwrap_or("(no inputs.txt)").trim(),
                first.display(),
                first_inputs.as_deref().unwrap_or("(no inputs.txt)").trim()
            )));
        }
        for row in read_existing(&dir.join("results.csv"), header.len())? {
            let index: usize = row[0].parse().map_err(|_| {
                TuneError::Usage(format!("{}: bad index `{}`", dir.display(), row[0]))
            })?;
            if let Some((other, _)) = by_index.insert(index, (dir.clone(), row)) {
                return Err(TuneError::Usage(format!(
                    "point {index} is in both {} and {}",
                    other.display(),
                    dir.display()
                )));
            }
        }
        for row in read_existing(&dir.join("skipped.csv"), 3)? {
            if let Ok(index) = row[0].parse::<usize>() {
                skipped.insert(index, dir.clone());
            }
        }
    }
    let missing: Vec<usize> = (0..grid.len())
        .filter(|i| !by_index.contains_key(i) && !skipped.contains_key(i))
        .collect();
    if !missing.is_empty() {
        let shown: Vec<String> = missing.iter().take(20).map(|i| i.to_string()).collect();
        return Err(TuneError::Usage(format!(
            "tune merge: {} of {} points missing (indices {}{})",
            missing.len(),
            grid.len(),
            shown.join(", "),
            if missing.len() > 20 { ", …" } else { "" }
        )));
    }
    fs::create_dir_all(out).map_err(io_err(out))?;
    let rows: Vec<Vec<String>> = by_index.into_values().map(|(_, r)| r).collect();
    rewrite_sorted(&out.join("results.csv"), &header, rows.clone())?;

    let objective_col = column(&header, "objective").unwrap_or(header.len() - 1);
    let status_col = column(&header, "status").unwrap_or(header.len() - 2);
    let feasible_col = column(&header, "deadline_feasible");
    let mut ranked: Vec<RankedPoint> = rows
        .into_iter()
        .map(|row| RankedPoint {
            objective: row[objective_col].parse().unwrap_or(f64::INFINITY),
            status: row[status_col].clone(),
            deadline_feasible: feasible_col.is_none_or(|c| row[c] != "false"),
            row,
        })
        .collect();
    ranked.sort_by(|a, b| {
        (a.status != "ok")
            .cmp(&(b.status != "ok"))
            .then(
                (rank_deadline && !a.deadline_feasible)
                    .cmp(&(rank_deadline && !b.deadline_feasible)),
            )
            .then(a.objective.total_cmp(&b.objective))
            .then(
                a.row[0]
                    .parse::<usize>()
                    .unwrap_or(0)
                    .cmp(&b.row[0].parse::<usize>().unwrap_or(0)),
            )
    });

    let mut best_header = vec!["rank".to_string()];
    best_header.extend(header.iter().cloned());
    let mut bytes = csv_line(&best_header);
    for (r, p) in ranked.iter().take(top).enumerate() {
        let mut row = vec![(r + 1).to_string()];
        row.extend(p.row.iter().cloned());
        bytes.extend(csv_line(&row));
    }
    let best_csv = out.join("best.csv");
    fs::write(&best_csv, bytes).map_err(io_err(&best_csv))?;
    if let Some(best) = ranked.first() {
        let index: usize = best.row[0].parse().unwrap_or(0);
        let point = grid.point(index).map_err(TuneError::Usage)?;
        let (_, effective) = eval.prepare(&point.config).map_err(|e| match e {
            PointError::Invalid(m) | PointError::Fatal(m) => TuneError::Usage(m),
        })?;
        let best_toml = out.join("best.toml");
        fs::write(&best_toml, effective).map_err(io_err(&best_toml))?;
    } else {
        // No winner: a best.toml left from an earlier merge into this
        // directory would be taken for this grid's.
        let best_toml = out.join("best.toml");
        if best_toml.exists() {
            fs::remove_file(&best_toml).map_err(io_err(&best_toml))?;
        }
    }
    let axes: Vec<TuneAxis> = grid
        .axes
        .iter()
        .map(|a| TuneAxis {
            field: a.field.clone(),
            labels: a.values.iter().map(value_label).collect(),
            paper: paper_index(a),
        })
        .collect();
    let points: Vec<TunePoint> = ranked
        .iter()
        .map(|p| TunePoint {
            position: grid.positions(p.row[0].parse().unwrap_or(0)),
            objective: p.objective,
            ok: p.status == "ok",
        })
        .collect();
    let figure = write_tune_plot(out, &axes, &points, &objective_label(&grid.objective))
        .map_err(|e| TuneError::Usage(format!("{}: {e}", out.display())))?;
    Ok(MergeReport {
        figure,
        grid_points: grid.len(),
        results: ranked.len(),
        invalid: skipped.len(),
        ranked,
        header,
    })
}

/// The index of the paper's value on an axis (`experiments/paper.toml`
/// with every other field at its default, the paper's), for the figure to
/// mark; a scalar matches a per-joint vector of that value.
fn paper_index(axis: &super::grid::Axis) -> Option<usize> {
    let paper =
        crate::config::parse(include_str!("../../experiments/paper.toml"), "paper.toml").ok()?;
    let tree = Value::Table(crate::config::to_table(&paper).ok()?);
    let value = axis
        .field
        .split('.')
        .try_fold(&tree, |v, key| v.as_table()?.get(key))?;
    let num = |v: &Value| v.as_float().or_else(|| v.as_integer().map(|i| i as f64));
    let same = |a: &Value, b: &Value| -> bool {
        match (a, b) {
            (Value::Array(x), Value::Array(y)) => {
                x.len() == y.len()
                    && x.iter().zip(y).all(|(p, q)| match (num(p), num(q)) {
                        (Some(p), Some(q)) => p == q,
                        _ => p == q,
                    })
            }
            (x, Value::Array(y)) => num(x).is_some_and(|x| y.iter().all(|q| num(q) == Some(x))),
            (x, y) => match (num(x), num(y)) {
                (Some(p), Some(q)) => p == q,
                _ => x == y,
            },
        }
    };
    axis.values.iter().position(|v| same(v, value))
}

/// The objective as a label, e.g. `rms_error` or `1·rms_error + 0.01·effort`.
pub fn objective_label(objective: &Objective) -> String {
    match objective.terms.as_slice() {
        [(m, w)] if *w == 1.0 => m.name().to_string(),
        terms => terms
            .iter()
            .map(|(m, w)| format!("{w}·{}", m.name()))
            .collect::<Vec<_>>()
            .join(" + "),
    }
}

fn read_existing(path: &Path, n_fields: usize) -> Result<Vec<Vec<String>>, TuneError> {
    if !path.exists() {
        return Ok(Vec::new());
    }
    let mut f = File::open(path).map_err(io_err(path))?;
    f.seek(SeekFrom::Start(0)).map_err(io_err(path))?;
    let mut r = csv::ReaderBuilder::new().from_reader(f);
    let mut rows = Vec::new();
    for (k, rec) in r.records().enumerate() {
        let rec = rec.map_err(|e| TuneError::Usage(format!("{}: {e}", path.display())))?;
        if rec.len() != n_fields {
            return Err(TuneError::Usage(format!(
                "{}:{}: {} fields, expected {n_fields}",
                path.display(),
                k + 2,
                rec.len()
            )));
        }
        rows.push(rec.iter().map(str::to_string).collect());
    }
    Ok(rows)
}
