//! The closed-loop simulation as `tune`'s point evaluator: a grid point's
//! configuration tree is read with `simulate`'s schema (unknown fields are
//! an error for the whole grid), checked (an out-of-range point is skipped),
//! and run with `simulate`'s engine, without plots and keeping only the
//! metrics of a run (not its samples).

use std::path::PathBuf;

use toml::Table;

use crate::assembly::{load_reference, record_bounds, run_closed_loop_into};
use crate::config::{self, ConfigError, EffectiveConfig};
use crate::reference::Reference;
use crate::robot::JointVector;
use crate::sim::record::{SampleSink, SummaryAccumulator};
use crate::sim::SampleRecord;

use super::grid::Aggregate;
use super::scenarios::ScenarioSet;
use super::tune::{DeadlineTracker, PointError, PointEvaluator, PointMetrics};

/// Runs grid points as `simulate` runs them: on the base configuration's
/// plant, or on every scenario of the grid (one after the other within a
/// point, so the parallelism is over points).
#[derive(Debug, Clone, Default)]
pub struct SimulationPoints {
    /// `--ref`: the reference file for every point (else the base
    /// configuration's `reference.file`).
    pub reference_file: Option<PathBuf>,
    /// `--ref-extra-columns`: `reference.extra_columns` for every point.
    pub ref_extra_columns: Option<crate::reference::ExtraColumns>,
    /// Where the grid came from, for error messages.
    pub origin: String,
    /// The grid's scenarios and how their objectives combine.
    pub scenarios: Option<(ScenarioSet, Aggregate)>,
}

/// A prepared point: its configuration (one per scenario when the grid has
/// scenarios) and the reference.
pub type PreparedPoint = (Vec<EffectiveConfig>, Reference);

impl PointEvaluator for SimulationPoints {
    type Config = PreparedPoint;

    fn prepare(&self, tree: &Table) -> Result<(Self::Config, String), PointError> {
        let origin = if self.origin.is_empty() {
            "grid"
        } else {
            &self.origin
        };
        let text =
            toml::to_string(tree).map_err(|e| PointError::Fatal(format!("{origin}: {e}")))?;
        let mut config = config::parse(&text, origin).map_err(|e| match e {
            // The tree is the grid's own text: name the field, not a line
            // of a file the user never wrote.
            ConfigError::Parse { reason, .. } => PointError::Fatal(format!("{origin}: {reason}")),
            other => PointError::Fatal(other.to_string()),
        })?;
        if let Some(file) = &self.reference_file {
            config.reference.file = file.display().to_string();
        }
        if let Some(x) = self.ref_extra_columns {
            config.reference.extra_columns = x;
        }
        config::validate(&config, origin).map_err(|e| match e {
            // A file that cannot be read (a URDF) is no property of the
            // point: it stops the run rather than skip every point.
            ConfigError::Io { .. } => PointError::Fatal(e.to_string()),
            other => PointError::Invalid(other.to_string()),
        })?;
        let reference = load_reference(&config).map_err(|e| PointError::Fatal(e.to_string()))?;
        // The reference's contents are part of the point (its key and
        // best.toml), as the URDF's are.
        config.reference.sha256 = Some(reference.sha256().to_string());
        let effective = EffectiveConfig::new(config, reference.end_time(), origin)
            .map_err(|e| PointError::Invalid(e.to_string()))?;
        let text = effective.to_toml();
        let configs = match &self.scenarios {
            None => vec![effective],
            Some((set, _)) => set
                .effective_configs(&effective, &reference)
                .map_err(|e| PointError::Invalid(e.to_string()))?,
        };
        Ok(((configs, reference), text))
    }

    fn inputs(&self) -> String {
        let reference = match &self.reference_file {
            Some(f) => format!("reference {}", f.display()),
            None => "reference: the grid's".to_string(),
        };
        match self.ref_extra_columns {
            Some(x) => format!("{reference}, extra columns {x:?}"),
            None => reference,
        }
    }

    fn evaluate(&self, (configs, reference): &Self::Config) -> Result<PointMetrics, String> {
        let runs = configs
            .iter()
            .map(|c| {
                // Only the metrics: no per-sample record is kept.
                let cfg = c.config();
                let mut sink = PointSink {
                    summary: SummaryAccumulator::new(
                        cfg.run.h,
                        record_bounds(cfg),
                        JointVector::zeros(cfg.constraints.u_min.len()),
                    ),
                    deadline: DeadlineTracker::new(cfg.run.h),
                };
                let end = run_closed_loop_into(c, reference, &mut sink, &mut |_, _| {})
                    .map_err(|e| e.to_string())?;
                Ok(PointMetrics::single(
                    sink.summary.summary(),
                    end.diverged_at.is_some(),
                    sink.deadline.estimate(),
                ))
            })
            .collect::<Result<Vec<_>, String>>()?;
        match &self.scenarios {
            None => Ok(runs.into_iter().next().ok_or("no run")?),
            Some((_, aggregate)) => Ok(PointMetrics::over_scenarios(runs, *aggregate)),
        }
    }
}

/// What a point keeps of a run: its metrics and its deadline estimate.
struct PointSink {
    summary: SummaryAccumulator,
    deadline: DeadlineTracker,
}

impl SampleSink for PointSink {
    fn push(&mut self, sample: &SampleRecord) -> std::io::Result<()> {
        self.deadline.observe(sample);
        self.summary.push(sample)
    }
}
