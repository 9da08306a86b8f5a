//! `simulate` without a run directory, for embedders (the Python package,
//! `python/`): the configuration resolved as `simulate` resolves it, the
//! same engine, the run kept in memory, and its run directory written later
//! with the same files `simulate` writes.
//!
//! Bit for bit: [`resolve`] is what [`super::simulate::effective_config`]
//! does (both are [`Assembly::resolve`]), [`run_in_memory`] feeds the same engine
//! ([`run_closed_loop_into`]) into the same [`SummaryAccumulator`] that
//! `simulate` streams into, and [`save_run`] writes `trajectory.csv`,
//! `summary.json` and `config.toml` with the writers of
//! [`crate::io::run_files`] and the figures from the same
//! [`DecimatedRecord`]. Only the wall-clock fields differ between two runs
//! (`qp_us`, the QP time statistics, `deadline_misses`).

use std::path::{Path, PathBuf};

use crate::assembly::{record_bounds, run_closed_loop_into, Assembly, ReferenceText};
use crate::config::{Config, EffectiveConfig, Overrides};
use crate::io::run_dir::RunDir;
use crate::io::run_files::{check_free_space, write_run_files};
use crate::plot::write_run_plots;
use crate::reference::Reference;
use crate::robot::JointVector;
use crate::sim::record::{
    DecimatedRecord, RunEnd, RunRecord, SampleRecord, SampleSink, SummaryAccumulator, PLOT_SAMPLES,
};
use crate::sim::SimError;
use crate::sim::Summary;

use super::simulate::SimulateError;

/// The effective configuration and reference of `config` (read from
/// `origin`, which errors name) with `overrides` applied, exactly as
/// `simulate` resolves them ([`Assembly::resolve`]).
pub fn resolve(
    config: Config,
    origin: String,
    overrides: &Overrides,
    reference: Option<ReferenceText<'_>>,
) -> Result<(EffectiveConfig, Reference), SimulateError> {
    Ok(Assembly::resolve(config, origin, overrides, reference)?)
}

/// A finished run held in memory.
#[derive(Clone, Debug)]
pub struct RunInMemory {
    /// The effective configuration (as `config.toml` holds it).
    pub config: EffectiveConfig,
    /// Every sample (`trajectory.csv`'s rows).
    pub record: RunRecord,
    /// Its metrics (as `summary.json` holds them).
    pub summary: Summary,
    /// Samples on which the saturation clipped a torque.
    pub saturated_samples: usize,
}

/// Keeps every sample and the metrics, and asks `hook` after each sample
/// whether to go on.
struct Kept<'a> {
    record: RunRecord,
    summary: SummaryAccumulator,
    hook: &'a mut dyn FnMut(&SampleRecord) -> std::io::Result<()>,
}

impl SampleSink for Kept<'_> {
    fn push(&mut self, sample: &SampleRecord) -> std::io::Result<()> {
        self.record.samples.push(*sample);
        self.summary.add(sample);
        (self.hook)(sample)
    }
}

/// Runs `config` on `reference` keeping every sample (about 800 bytes a
/// sample: a [`SampleRecord`] holds its joint vectors at 12 joints). `hook` is called after each sample; an error from it stops the
/// run with [`SimError::Output`] carrying its message (an embedder's
/// interrupt).
pub fn run_in_memory(
    config: &EffectiveConfig,
    reference: &Reference,
    hook: &mut dyn FnMut(&SampleRecord) -> std::io::Result<()>,
) -> Result<RunInMemory, SimulateError> {
    let c = config.config();
    let n = c.constraints.u_min.len();
    let mut kept = Kept {
        record: RunRecord {
            h: c.run.h,
            bounds: record_bounds(c),
            u_initial: JointVector::zeros(n),
            samples: Vec::with_capacity(config.n_samples().min(1 << 16)),
            diverged_at: None,
            divergence: None,
        },
        summary: SummaryAccumulator::new(c.run.h, record_bounds(c), JointVector::zeros(n)),
        hook,
    };
    let end = run_closed_loop_into(config, reference, &mut kept, &mut |_, _| {})?;
    kept.record.diverged_at = end.diverged_at;
    kept.record.divergence = end.cause;
    Ok(RunInMemory {
        config: config.clone(),
        saturated_samples: kept.summary.saturated_samples(),
        summary: kept.summary.summary().with_plant_events(end.plant),
        record: kept.record,
    })
}

/// Writes `run`'s run directory at `target` as `simulate` writes one
/// (`trajectory.csv`, `summary.json`, `config.toml`, `tracking.png`,
/// `tracking.svg`, `errors.png`, `effort.png`), atomically; an existing
/// directory is replaced only with `force`. Gives the directory.
pub fn save_run(run: &RunInMemory, target: &Path, force: bool) -> Result<PathBuf, SimulateError> {
    let parent = match target.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let c = run.config.config();
    let what = format!("a run of {} s at h = {} s", run.config.duration(), c.run.h);
    let joints = c.constraints.u_min.len();
    check_free_space(parent, run.record.samples.len(), joints, &what)
        .map_err(SimulateError::Space)?;
    let dir = RunDir::create(target, force)?;
    let output = |e: &dyn std::fmt::Display| SimulateError::Output {
        path: dir.target().display().to_string(),
        reason: e.to_string(),
    };
    write_run_files(dir.path(), &run.record, &run.summary, &run.config).map_err(|e| output(&e))?;
    let mut figures = DecimatedRecord::new(c.run.h, record_bounds(c), PLOT_SAMPLES);
    for s in &run.record.samples {
        figures.add(s);
    }
    write_run_plots(dir.path(), &figures.finish(&RunEnd::of_record(&run.record)))?;
    Ok(dir.commit()?)
}

/// Whether `e` is the [`SimError::Output`] a [`run_in_memory`] hook's
/// error became, with that message.
pub fn stopped_by_hook(e: &SimulateError, message: &str) -> bool {
    matches!(e, SimulateError::Sim(SimError::Output(m)) if m == message)
}
