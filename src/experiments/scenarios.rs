//! Scenario sets: named plant variants that a configuration is run, tuned or
//! judged on (`simulate --scenarios`, `tune --scenarios`, `study
//! robustness`).
//!
//! A scenario file holds `[[scenario]]` entries, each a `name`, an optional
//! `description` and partial `[plant]`, `[noise]` and `[disturbance]` tables
//! that replace those fields of the run's configuration (the controller's
//! tables are the run's own: a scenario changes the arm, never the
//! controller). Every scenario is checked against the configuration schema
//! when the file is read, so a misspelt key is an error naming the scenario
//! and the key.
//!
//! ```toml
//! [[scenario]]
//! name = "tanh"
//! description = "Coulomb friction through a tanh instead of the ramp"
//! plant = { coulomb = "tanh" }
//! ```

use std::path::Path;

use rayon::prelude::*;
use serde::Deserialize;
use toml::{Table, Value};

use crate::assembly::run_closed_loop;
use crate::config::{self, Config, ConfigError, EffectiveConfig};
use crate::io::printable;
use crate::reference::Reference;
use crate::sim::{summarise, RunRecord, SimError, Summary};

/// The tables a scenario may change.
pub const SCENARIO_TABLES: [&str; 3] = ["plant", "noise", "disturbance"];

/// Time after the reference's last row from which a run counts as settled
/// [s] (the `settled_max_abs_error` of `scenarios.csv`).
pub const SETTLE_AFTER: f64 = 2.0;

/// One plant variant.
#[derive(Clone, Debug, PartialEq)]
pub struct Scenario {
    /// Its name (a directory name under `--out`).
    pub name: String,
    /// What it models.
    pub description: String,
    /// The partial tables, keyed by table name (`plant`, `noise`,
    /// `disturbance`).
    pub overlay: Table,
}

/// The scenarios of one file.
#[derive(Clone, Debug, PartialEq)]
pub struct ScenarioSet {
    /// The file as given.
    pub file: String,
    /// The scenarios, in file order.
    pub scenarios: Vec<Scenario>,
}

/// Why a scenario file or a scenario is wrong. Each prints as one line.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ScenarioError {
    /// The file could not be read or is not valid TOML of the expected
    /// shape.
    #[error(transparent)]
    File(#[from] ConfigError),
    /// A scenario is wrong (its name, or a field of its tables). Names and
    /// values quoted from the file are escaped (a name may hold a newline).
    #[error("{}: scenario `{}`: {}", printable(.file), printable(.scenario), printable(.reason))]
    Scenario {
        /// The file.
        file: String,
        /// The scenario's name (or its 1-based position when it has none).
        scenario: String,
        /// What is wrong.
        reason: String,
    },
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileShape {
    scenario: Vec<EntryShape>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct EntryShape {
    name: String,
    #[serde(default)]
    description: String,
    #[serde(default)]
    plant: Option<Table>,
    #[serde(default)]
    noise: Option<Table>,
    #[serde(default)]
    disturbance: Option<Table>,
}

fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

impl ScenarioSet {
    /// Reads and checks a scenario file.
    pub fn load(path: &Path) -> Result<ScenarioSet, ScenarioError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError::Io {
            file: file.clone(),
            reason: e.to_string(),
        })?;
        Self::parse(&text, &file)
    }

    /// Parses and checks scenario text; `file` names it in errors.
    pub fn parse(text: &str, file: &str) -> Result<ScenarioSet, ScenarioError> {
        let shape: FileShape = toml::from_str(text).map_err(|e| {
            let (line, column) = match e.span() {
                Some(span) => config::line_column(text, span.start),
                None => (1, 1),
            };
            ConfigError::Parse {
                file: file.to_string(),
                line,
                column,
                reason: one_line(e.message()),
            }
        })?;
        if shape.scenario.is_empty() {
            return Err(ConfigError::Invalid {
                origin: file.to_string(),
                field: "scenario".to_string(),
                reason: "has no entries".to_string(),
            }
            .into());
        }
        let mut scenarios: Vec<Scenario> = Vec::with_capacity(shape.scenario.len());
        for (i, entry) in shape.scenario.into_iter().enumerate() {
            let bad = |scenario: &str, reason: String| ScenarioError::Scenario {
                file: file.to_string(),
                scenario: scenario.to_string(),
                reason,
            };
            let name = entry.name;
            let valid_name = !name.is_empty()
                && name.len() <= 64
                && name
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))
                && !name.starts_with('.');
            if !valid_name {
                return Err(bad(
                    &format!("#{}", i + 1),
                    format!(
                        "name `{name}` must be 1–64 of A–Z, a–z, 0–9, `-`, `_`, `.` (it names a directory)"
                    ),
                ));
            }
            if scenarios.iter().any(|s| s.name == name) {
                return Err(bad(&name, "appears twice".to_string()));
            }
            let mut overlay = Table::new();
            for (key, table) in [
                ("plant", entry.plant),
                ("noise", entry.noise),
                ("disturbance", entry.disturbance),
            ] {
                if let Some(t) = table {
                    overlay.insert(key.to_string(), Value::Table(t));
                }
            }
            let scenario = Scenario {
                name,
                description: entry.description,
                overlay,
            };
            // Checked against the schema now, so that a bad key or type
            // fails before any run. The ranges and per-joint lengths depend
            // on the arm, which the file does not know: they are checked
            // against the configuration it runs on ([`Self::check_against`]).
            if let Err(e) = scenario.apply(&Config::default()) {
                return Err(bad(&scenario.name, scenario_reason(e)));
            }
            scenarios.push(scenario);
        }
        Ok(ScenarioSet {
            file: file.to_string(),
            scenarios,
        })
    }

    /// The scenarios' names, in order.
    pub fn names(&self) -> Vec<String> {
        self.scenarios.iter().map(|s| s.name.clone()).collect()
    }

    /// The index of the nominal scenario: the one named `nominal`, else the
    /// first.
    pub fn nominal(&self) -> usize {
        self.scenarios
            .iter()
            .position(|s| s.name == "nominal")
            .unwrap_or(0)
    }

    /// Checks every scenario on `base`, the configuration it will run on
    /// (its arm's joints, its ranges): what [`Self::effective_configs`]
    /// checks, for callers that learn the reference later (a grid).
    pub fn check_against(&self, base: &Config) -> Result<(), ScenarioError> {
        for s in &self.scenarios {
            let c = s.apply(base).map_err(|e| self.bad(s, e))?;
            config::validate(&c, "scenario").map_err(|e| self.bad(s, e))?;
        }
        Ok(())
    }

    fn bad(&self, s: &Scenario, e: ConfigError) -> ScenarioError {
        ScenarioError::Scenario {
            file: self.file.clone(),
            scenario: s.name.clone(),
            reason: scenario_reason(e),
        }
    }

    /// `base` on every scenario, each validated and resolved against
    /// `reference` (as `simulate` resolves a run).
    pub fn effective_configs(
        &self,
        base: &EffectiveConfig,
        reference: &Reference,
    ) -> Result<Vec<EffectiveConfig>, ScenarioError> {
        self.scenarios
            .iter()
            .map(|s| {
                let bad = |e: ConfigError| self.bad(s, e);
                let c = s.apply(base.config()).map_err(bad)?;
                config::validate(&c, "scenario").map_err(bad)?;
                EffectiveConfig::new(c, reference.end_time(), "scenario").map_err(bad)
            })
            .collect()
    }
}

/// A configuration error inside a scenario, without the origin the
/// scenario error names anyway.
fn scenario_reason(e: ConfigError) -> String {
    match e {
        ConfigError::Parse { reason, .. } => reason,
        ConfigError::Invalid { field, reason, .. } => format!("`{field}` {reason}"),
        ConfigError::Io { reason, .. } => reason,
    }
}

impl Scenario {
    /// `base` with this scenario's fields replaced.
    pub fn apply(&self, base: &Config) -> Result<Config, ConfigError> {
        let invalid = |reason: String| ConfigError::Parse {
            file: "scenario".to_string(),
            line: 1,
            column: 1,
            reason,
        };
        let mut root = crate::config::to_table(base).map_err(invalid)?;
        for (table, fields) in &self.overlay {
            let Value::Table(fields) = fields else {
                continue;
            };
            let target = root
                .entry(table.clone())
                .or_insert_with(|| Value::Table(Table::new()));
            if let Value::Table(target) = target {
                for (k, v) in fields {
                    target.insert(k.clone(), v.clone());
                }
            }
        }
        crate::config::from_table(&root).map_err(invalid)
    }
}

/// One scenario's run.
#[derive(Clone, Debug)]
pub struct ScenarioRun {
    /// The scenario's name.
    pub name: String,
    /// Its effective configuration.
    pub config: EffectiveConfig,
    /// The per-sample record: every sample from [`run_scenarios`]; from
    /// `simulate --scenarios`, which streams each scenario's
    /// `trajectory.csv`, a bounded copy thinned for `scenarios.png`.
    pub record: RunRecord,
    /// Its metrics.
    pub summary: Summary,
    /// The largest |e| over the joints from [`SETTLE_AFTER`] after the
    /// reference's last row to the end of the run [rad] (NaN when the run
    /// is shorter).
    pub settled_max_abs_error: f64,
}

/// The largest |e| of `record` from time `from` on (NaN when no sample is
/// that late).
pub fn max_abs_error_from(record: &RunRecord, from: f64) -> f64 {
    let mut worst = f64::NAN;
    for s in record.samples.iter().filter(|s| s.t >= from - 1e-9) {
        for &e in s.e.iter() {
            worst = if worst.is_nan() {
                e.abs()
            } else {
                worst.max(e.abs())
            };
        }
    }
    worst
}

/// Runs every configuration of `configs` (one per scenario of `set`) on
/// `reference`, in parallel on the current rayon pool; results in scenario
/// order, so the output does not depend on the number of threads.
pub fn run_scenarios(
    set: &ScenarioSet,
    configs: &[EffectiveConfig],
    reference: &Reference,
) -> Result<Vec<ScenarioRun>, SimError> {
    let settle_from = reference.end_time() + SETTLE_AFTER;
    set.scenarios
        .par_iter()
        .zip(configs.par_iter())
        .map(|(s, c)| {
            let record = run_closed_loop(c, reference)?;
            let summary = summarise(&record);
            let settled_max_abs_error = max_abs_error_from(&record, settle_from);
            Ok(ScenarioRun {
                name: s.name.clone(),
                config: c.clone(),
                record,
                summary,
                settled_max_abs_error,
            })
        })
        .collect()
}

/// The columns of `scenarios.csv` for an arm of `n` joints.
pub fn scenarios_csv_header(n: usize) -> Vec<String> {
    let mut h = vec!["scenario".to_string(), "diverged".to_string()];
    for (g, _) in Summary::default().per_joint() {
        h.extend((1..=n).map(|j| format!("{g}{j}")));
    }
    for c in [
        "worst_rms_error",
        "settled_max_abs_error",
        "constraint_violation_max",
        "non_optimal_steps",
        "qp_time_median_us",
        "qp_time_p99_us",
        "qp_time_max_us",
        "deadline_misses",
    ] {
        h.push(c.to_string());
    }
    h
}

/// Columns of `scenarios.csv` that are wall-clock measurements (they differ
/// between runs; everything else is deterministic).
pub const TIMING_COLUMNS: [&str; 4] = [
    "qp_time_median_us",
    "qp_time_p99_us",
    "qp_time_max_us",
    "deadline_misses",
];

/// Writes `scenarios.csv` (floats in shortest round-trip form).
pub fn write_scenarios_csv<W: std::io::Write>(out: W, runs: &[ScenarioRun]) -> csv::Result<()> {
    let mut w = csv::Writer::from_writer(out);
    let n = runs.first().map_or(6, |r| r.summary.rms_error.len());
    w.write_record(scenarios_csv_header(n))?;
    for r in runs {
        let s = &r.summary;
        let mut row = vec![r.name.clone(), r.record.diverged_at.is_some().to_string()];
        for (_, g) in s.per_joint() {
            row.extend(g.iter().map(|x| format!("{x:?}")));
        }
        let v = &s.constraint_violation_max;
        row.push(format!(
            "{:?}",
            s.rms_error.iter().fold(0.0_f64, |a, &b| a.max(b))
        ));
        row.push(format!("{:?}", r.settled_max_abs_error));
        row.push(format!("{:?}", v.u.max(v.du).max(v.z)));
        row.push(s.non_optimal_steps.to_string());
        row.push(format!("{:?}", s.qp_time_us.median));
        row.push(format!("{:?}", s.qp_time_us.p99));
        row.push(format!("{:?}", s.qp_time_us.max));
        row.push(s.deadline_misses.to_string());
        w.write_record(&row)?;
    }
    w.flush()?;
    Ok(())
}
