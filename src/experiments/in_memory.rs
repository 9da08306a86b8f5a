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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::run_files::write_trajectory_csv;

    fn three_seconds() -> Config {
        let mut c = Config::default();
        c.reference.file = "data/steps.csv".into();
        c.run.duration = Some(3.0);
        c
    }

    #[test]
    fn an_in_memory_run_equals_the_streamed_simulate_run() {
        let dir = tempfile::tempdir().unwrap();
        let cli = dir.path().join("cli");
        let request = super::super::simulate::SimulateRequest {
            config_files: Vec::new(),
            overrides: Overrides {
                reference_file: Some("data/steps.csv".into()),
                duration: Some(3.0),
                ..Overrides::default()
            },
            out: Some(cli.clone()),
            force: false,
        };
        let streamed = super::super::simulate::simulate(&request, &mut |_, _| {}).unwrap();
        let (config, reference) = resolve(
            Config::default(),
            "defaults".into(),
            &request.overrides,
            None,
        )
        .unwrap();
        assert_eq!(config, streamed.config);
        let run = run_in_memory(&config, &reference, &mut |_| Ok(())).unwrap();
        assert_eq!(run.record.samples.len(), streamed.samples);
        let mut wall = run.summary;
        wall.qp_time_us = streamed.summary.qp_time_us;
        wall.deadline_misses = streamed.summary.deadline_misses;
        assert_eq!(wall, streamed.summary);
        // trajectory.csv equal but for the QP times (column 32).
        let mut ours = Vec::new();
        write_trajectory_csv(&mut ours, &run.record).unwrap();
        let theirs = std::fs::read_to_string(cli.join("trajectory.csv")).unwrap();
        let strip = |text: &str| -> Vec<String> {
            text.lines()
                .map(|l| {
                    let mut f: Vec<&str> = l.split(',').collect();
                    f.remove(31);
                    f.join(",")
                })
                .collect()
        };
        assert_eq!(strip(std::str::from_utf8(&ours).unwrap()), strip(&theirs));

        let saved = save_run(&run, &dir.path().join("saved"), false).unwrap();
        let mut names: Vec<_> = std::fs::read_dir(&saved)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        let mut want: Vec<_> = std::fs::read_dir(&cli)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        names.sort();
        want.sort();
        assert_eq!(names, want);
        assert_eq!(
            std::fs::read(saved.join("config.toml")).unwrap(),
            std::fs::read(cli.join("config.toml")).unwrap()
        );
        // An existing directory needs force.
        assert!(save_run(&run, &saved, false).is_err());
        save_run(&run, &saved, true).unwrap();
    }

    #[test]
    fn a_reference_given_as_text_is_named_by_its_label() {
        let csv = "t,q1,q2,q3,q4,q5,q6\n0,0,0,0,0,0,0\n1,0.1,0,0,0,0,nan\n";
        let e = resolve(
            three_seconds(),
            "defaults".into(),
            &Overrides::default(),
            Some(ReferenceText {
                csv: csv.as_bytes(),
                label: "ref array",
            }),
        )
        .unwrap_err()
        .to_string();
        assert!(e.starts_with("ref array:3:"), "{e}");
        let ok = "t,q1,q2,q3,q4,q5,q6\n0,0,0,0,0,0,0\n1,0.1,0,0,0,0,0\n";
        let (c, r) = resolve(
            three_seconds(),
            "defaults".into(),
            &Overrides::default(),
            Some(ReferenceText {
                csv: ok.as_bytes(),
                label: "ref array",
            }),
        )
        .unwrap();
        assert_eq!(c.config().reference.file, "ref array");
        assert_eq!(r.end_time(), 1.0);
    }

    #[test]
    fn a_hook_error_stops_the_run() {
        let (c, r) = resolve(
            three_seconds(),
            "defaults".into(),
            &Overrides::default(),
            None,
        )
        .unwrap();
        let mut seen = 0;
        let e = run_in_memory(&c, &r, &mut |_| {
            seen += 1;
            if seen == 5 {
                Err(std::io::Error::other("stop"))
            } else {
                Ok(())
            }
        })
        .unwrap_err();
        assert!(stopped_by_hook(&e, "stop"), "{e}");
        assert_eq!(seen, 5);
    }
}
