//! Tuning grids: a base configuration plus axes, expanded into points.
//!
//! A grid file is TOML:
//!
//! ```toml
//! base = "paper.toml"            # a path (relative to the grid file), or an inline [base] table
//! [objective]
//! metric = "rms_error"          # or: weights = { rms_error = 1.0, effort = 0.01 }
//! [[axis]]
//! field = "mpc.uwt"             # a dotted path into the configuration schema
//! values = [6.0, 60.0, 600.0]   # a list, or linspace = [a, b, n], or logspace = [a, b, n]
//! ```
//!
//! The grid is the cartesian product of the axes, in file order, the last axis
//! varying fastest; a point's index is its position in that order, so it does
//! not depend on how many jobs or machines run the grid. Expansion works on
//! the TOML tree, so it needs to know only the dotted paths; whether a point is
//! a valid configuration is decided by the configuration schema itself.

use std::path::{Path, PathBuf};

use serde::Deserialize;
use toml::{Table, Value};

use super::scenarios::ScenarioSet;
use crate::io::printable;

/// Errors of reading or expanding a grid file. Each prints as one line
/// (control characters quoted from the file are escaped, see
/// [`printable`]).
#[derive(Debug, thiserror::Error)]
pub enum GridError {
    /// The file could not be read.
    #[error("{}: {source}", printable(&.file.display().to_string()))]
    Io {
        /// The grid file (or the base configuration it names).
        file: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The file is not valid TOML of the grid schema.
    #[error("{}: {}", .file.display(), printable(.message))]
    Parse {
        /// The grid file.
        file: PathBuf,
        /// What is wrong, with TOML's line and column.
        message: String,
    },
    /// An axis is malformed.
    #[error("{}: axis `{}`: {}", .file.display(), printable(.field), printable(.reason))]
    Axis {
        /// The grid file.
        file: PathBuf,
        /// The axis field path.
        field: String,
        /// What is wrong.
        reason: String,
    },
}

/// One axis as written in the file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct AxisSpec {
    field: String,
    values: Option<Vec<Value>>,
    linspace: Option<(f64, f64, usize)>,
    logspace: Option<(f64, f64, usize)>,
}

/// Where the base configuration comes from.
#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
enum BaseSpec {
    Path(PathBuf),
    Inline(Table),
}

/// The objective as written in the file.
#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct ObjectiveSpec {
    metric: Option<String>,
    weights: Option<Table>,
    aggregate: Option<String>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct GridFile {
    base: Option<BaseSpec>,
    #[serde(default)]
    objective: ObjectiveSpec,
    #[serde(default)]
    axis: Vec<AxisSpec>,
    /// A scenario file, relative to the grid file.
    scenarios: Option<PathBuf>,
    /// Inline scenarios (what a run directory's grid.toml holds).
    scenario: Option<Vec<Table>>,
}

/// A metric the objective can weigh, each summed over the six joints.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Metric {
    /// RMS tracking error (rad).
    RmsError,
    /// Largest absolute tracking error (rad).
    MaxAbsError,
    /// Integral of the absolute error (rad·s).
    Iae,
    /// Control effort: the largest absolute joint torque (N·m).
    Effort,
}

impl Metric {
    /// Every metric, by the name used in grid files.
    pub const ALL: [(&'static str, Metric); 4] = [
        ("rms_error", Metric::RmsError),
        ("max_abs_error", Metric::MaxAbsError),
        ("iae", Metric::Iae),
        ("effort", Metric::Effort),
    ];

    fn parse(name: &str) -> Option<Metric> {
        Self::ALL.iter().find(|(n, _)| *n == name).map(|(_, m)| *m)
    }

    /// The name used in grid files.
    pub fn name(self) -> &'static str {
        Self::ALL
            .iter()
            .find(|(_, m)| *m == self)
            .map(|(n, _)| *n)
            .unwrap_or("")
    }
}

/// How a point's objectives on several scenarios become one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Aggregate {
    /// The largest (the default: a tuning is as good as its worst plant).
    #[default]
    Worst,
    /// The mean.
    Mean,
}

impl Aggregate {
    /// The name in grid files and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Aggregate::Worst => "worst",
            Aggregate::Mean => "mean",
        }
    }

    /// From its name.
    pub fn parse(name: &str) -> Result<Aggregate, String> {
        match name {
            "worst" => Ok(Aggregate::Worst),
            "mean" => Ok(Aggregate::Mean),
            other => Err(format!("unknown aggregate `{other}` (valid: worst, mean)")),
        }
    }

    /// The aggregate of `values` (NaN counts as the worst).
    pub fn of(self, values: impl Iterator<Item = f64>) -> f64 {
        let (mut n, mut sum, mut worst) = (0usize, 0.0, f64::NEG_INFINITY);
        for v in values {
            let v = if v.is_nan() { f64::INFINITY } else { v };
            n += 1;
            sum += v;
            worst = worst.max(v);
        }
        match self {
            Aggregate::Worst => worst,
            Aggregate::Mean => sum / n.max(1) as f64,
        }
    }
}

/// The objective to minimise: a weighted sum of metrics, aggregated over
/// the scenarios when the grid has some.
#[derive(Debug, Clone, PartialEq)]
pub struct Objective {
    /// (metric, weight) pairs; the objective is Σ weight · metric.
    pub terms: Vec<(Metric, f64)>,
    /// How the scenarios' objectives combine.
    pub aggregate: Aggregate,
}

impl Default for Objective {
    fn default() -> Self {
        Objective {
            terms: vec![(Metric::RmsError, 1.0)],
            aggregate: Aggregate::Worst,
        }
    }
}

/// One axis of the grid, its values expanded.
#[derive(Debug, Clone, PartialEq)]
pub struct Axis {
    /// Dotted path of the configuration field.
    pub field: String,
    /// The values the field takes.
    pub values: Vec<Value>,
}

/// A parsed grid: base configuration, axes, objective.
#[derive(Debug, Clone)]
pub struct Grid {
    /// The base configuration as a TOML table.
    pub base: Table,
    /// The axes in file order.
    pub axes: Vec<Axis>,
    /// What to minimise.
    pub objective: Objective,
    /// The plants every point runs on (none: the base configuration's own).
    pub scenarios: Option<ScenarioSet>,
}

/// One point of the grid: its index and its configuration tree.
#[derive(Debug, Clone)]
pub struct GridPoint {
    /// Position in the cartesian product (last axis fastest).
    pub index: usize,
    /// The value of each axis at this point, in axis order.
    pub values: Vec<Value>,
    /// The base configuration with the axis values applied.
    pub config: Table,
}

impl Grid {
    /// The base configuration, parsed (not yet validated: an axis may be
    /// what makes it valid).
    pub fn base_config(&self) -> Result<crate::config::Config, String> {
        let text = toml::to_string(&self.base).map_err(|e| format!("grid base: {e}"))?;
        crate::config::parse(&text, "grid base").map_err(|e| e.to_string())
    }

    /// The number of joints of the base configuration's arm, which every
    /// point's columns are sized by. An arm that cannot be loaded (a URDF
    /// path that does not resolve from the working directory, where
    /// configuration paths are read from) is an error for the whole run,
    /// never a fallback: a header sized for another arm would not match the
    /// results of a run being resumed.
    pub fn joints(&self) -> Result<usize, String> {
        let c = self.base_config()?;
        crate::config::robot(&c, "grid base")
            .map(|arm| arm.dof())
            .map_err(|e| {
                format!(
                    "{e} (the grid's arm; configuration paths are relative to the working directory {})",
                    std::env::current_dir().map_or_else(|_| "?".into(), |d| d.display().to_string())
                )
            })
    }

    /// Reads a grid file; a `base` path is resolved relative to the file.
    pub fn from_file(path: &Path) -> Result<Grid, GridError> {
        let text = std::fs::read_to_string(path).map_err(|source| GridError::Io {
            file: path.to_path_buf(),
            source,
        })?;
        let dir = path.parent().unwrap_or_else(|| Path::new("."));
        Grid::from_str(&text, path, dir)
    }

    /// Parses a grid from its text; `file` names it in errors and `dir`
    /// resolves a relative base path.
    pub fn from_str(text: &str, file: &Path, dir: &Path) -> Result<Grid, GridError> {
        let parse_err = |message: String| GridError::Parse {
            file: file.to_path_buf(),
            message,
        };
        let spec: GridFile =
            toml::from_str(text).map_err(|e| parse_err(one_line(&e.to_string())))?;
        let base = match spec.base {
            None => Table::new(),
            Some(BaseSpec::Inline(t)) => t,
            Some(BaseSpec::Path(p)) => {
                let p = if p.is_absolute() { p } else { dir.join(p) };
                let text = std::fs::read_to_string(&p).map_err(|source| GridError::Io {
                    file: p.clone(),
                    source,
                })?;
                toml::from_str(&text).map_err(|e| GridError::Parse {
                    file: p.clone(),
                    message: one_line(&e.to_string()),
                })?
            }
        };
        let mut objective = parse_objective(&spec.objective).map_err(parse_err)?;
        if let Some(a) = &spec.objective.aggregate {
            objective.aggregate = Aggregate::parse(a).map_err(&parse_err)?;
        }
        let scenarios = match (spec.scenarios, spec.scenario) {
            (Some(_), Some(_)) => {
                return Err(parse_err(
                    "give `scenarios = FILE` or inline [[scenario]] tables, not both".into(),
                ))
            }
            (Some(p), None) => {
                let p = if p.is_absolute() { p } else { dir.join(p) };
                Some(ScenarioSet::load(&p).map_err(|e| GridError::Parse {
                    file: p.clone(),
                    message: e.to_string(),
                })?)
            }
            (None, Some(inline)) => {
                let mut t = Table::new();
                t.insert(
                    "scenario".into(),
                    Value::Array(inline.into_iter().map(Value::Table).collect()),
                );
                let text = toml::to_string(&t).map_err(|e| parse_err(e.to_string()))?;
                Some(
                    ScenarioSet::parse(&text, &file.display().to_string())
                        .map_err(|e| parse_err(e.to_string()))?,
                )
            }
            (None, None) => None,
        };
        let mut axes = Vec::with_capacity(spec.axis.len());
        for a in spec.axis {
            let axis_err = |reason: String| GridError::Axis {
                file: file.to_path_buf(),
                field: a.field.clone(),
                reason,
            };
            let values = expand_axis(&a).map_err(axis_err)?;
            if axes.iter().any(|b: &Axis| b.field == a.field) {
                return Err(axis_err("appears twice".into()));
            }
            axes.push(Axis {
                field: a.field.clone(),
                values,
            });
        }
        // No axis would be a one-point "search" of the base configuration,
        // which `simulate` runs; almost always a misspelt `[[axis]]`.
        if axes.is_empty() {
            return Err(parse_err(
                "no [[axis]] table: a grid searches at least one field \
                 (run the base configuration alone with `simulate`)"
                    .into(),
            ));
        }
        if axes
            .iter()
            .try_fold(1usize, |n, a| n.checked_mul(a.values.len()))
            .is_none()
        {
            return Err(parse_err(format!(
                "the axes make more than {} points, which cannot be indexed",
                usize::MAX
            )));
        }
        Ok(Grid {
            base,
            axes,
            objective,
            scenarios,
        })
    }

    /// Number of points in the cartesian product (valid or not).
    pub fn len(&self) -> usize {
        self.axes.iter().map(|a| a.values.len()).product()
    }

    /// Whether the grid has no point (an axis with no values).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The position along each axis of the point at `index`.
    pub fn positions(&self, index: usize) -> Vec<usize> {
        let mut rest = index;
        let mut positions = vec![0; self.axes.len()];
        for (k, axis) in self.axes.iter().enumerate().rev() {
            let n = axis.values.len();
            positions[k] = rest % n;
            rest /= n;
        }
        positions
    }

    /// The point at `index` (< `len()`).
    pub fn point(&self, index: usize) -> Result<GridPoint, String> {
        let values: Vec<Value> = self
            .positions(index)
            .into_iter()
            .zip(&self.axes)
            .map(|(k, axis)| axis.values[k].clone())
            .collect();
        let mut config = self.base.clone();
        for (axis, value) in self.axes.iter().zip(&values) {
            set_path(&mut config, &axis.field, value.clone())?;
        }
        Ok(GridPoint {
            index,
            values,
            config,
        })
    }
}

fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

fn parse_objective(spec: &ObjectiveSpec) -> Result<Objective, String> {
    let unknown = |name: &str| {
        let valid: Vec<_> = Metric::ALL.iter().map(|(n, _)| *n).collect();
        format!(
            "objective: unknown metric `{name}` (valid: {})",
            valid.join(", ")
        )
    };
    match (&spec.metric, &spec.weights) {
        (Some(_), Some(_)) => Err("objective: give `metric` or `weights`, not both".into()),
        (None, None) => Ok(Objective::default()),
        (Some(name), None) => Ok(Objective {
            terms: vec![(Metric::parse(name).ok_or_else(|| unknown(name))?, 1.0)],
            aggregate: Aggregate::Worst,
        }),
        (None, Some(weights)) => {
            let mut terms = Vec::new();
            for (name, w) in weights {
                let metric = Metric::parse(name).ok_or_else(|| unknown(name))?;
                let w = w
                    .as_float()
                    .or_else(|| w.as_integer().map(|i| i as f64))
                    .filter(|w| w.is_finite() && *w >= 0.0)
                    .ok_or_else(|| format!("objective: weight of `{name}` must be a number ≥ 0"))?;
                terms.push((metric, w));
            }
            if terms.is_empty() {
                return Err("objective: `weights` is empty".into());
            }
            Ok(Objective {
                terms,
                aggregate: Aggregate::Worst,
            })
        }
    }
}

fn expand_axis(a: &AxisSpec) -> Result<Vec<Value>, String> {
    let given = [
        a.values.is_some(),
        a.linspace.is_some(),
        a.logspace.is_some(),
    ];
    if given.iter().filter(|g| **g).count() != 1 {
        return Err("give exactly one of `values`, `linspace`, `logspace`".into());
    }
    if a.field.is_empty() || a.field.split('.').any(str::is_empty) {
        return Err("field must be a dotted path such as `mpc.uwt`".into());
    }
    let values = if let Some(v) = &a.values {
        v.clone()
    } else if let Some((lo, hi, n)) = a.linspace {
        check_range(lo, hi, n)?;
        spaced(n, |t| lo + (hi - lo) * t)
    } else {
        let (lo, hi, n) = a.logspace.unwrap_or_default();
        check_range(lo, hi, n)?;
        if lo <= 0.0 || hi <= 0.0 {
            return Err("logspace endpoints must be > 0 (they are values, not exponents)".into());
        }
        let (l0, l1) = (lo.ln(), hi.ln());
        spaced(n, |t| (l0 + (l1 - l0) * t).exp())
    };
    if values.is_empty() {
        return Err("has no values".into());
    }
    Ok(values)
}

/// Most values a `linspace` or `logspace` axis may generate: an axis is
/// held in memory and written out in full to the run's `grid.toml` (a
/// grid's size comes from several axes, whose points are made one at a
/// time).
pub const MAX_AXIS_VALUES: usize = 100_000;

fn check_range(lo: f64, hi: f64, n: usize) -> Result<(), String> {
    if !lo.is_finite() || !hi.is_finite() {
        return Err("range endpoints must be finite".into());
    }
    if n == 0 {
        return Err("range needs n ≥ 1".into());
    }
    if n > MAX_AXIS_VALUES {
        return Err(format!(
            "range of {n} values; an axis takes at most {MAX_AXIS_VALUES} (it is held in memory \
             and written to grid.toml): use fewer values or several axes"
        ));
    }
    Ok(())
}

/// n values f(t) at t = 0, 1/(n−1), …, 1 (endpoints exact).
fn spaced(n: usize, f: impl Fn(f64) -> f64) -> Vec<Value> {
    (0..n)
        .map(|i| {
            let t = if n == 1 {
                0.0
            } else {
                i as f64 / (n - 1) as f64
            };
            Value::Float(f(t))
        })
        .collect()
}

/// Sets a dotted path in a TOML tree, creating tables on the way. A scalar
/// number set where the base holds an array of numbers is broadcast to every
/// element (per-joint vectors given as one value for all joints).
pub fn set_path(table: &mut Table, path: &str, value: Value) -> Result<(), String> {
    let mut parts = path.split('.').peekable();
    let mut current = table;
    while let Some(key) = parts.next() {
        if parts.peek().is_none() {
            let value = match (current.get(key), &value) {
                (Some(Value::Array(old)), Value::Float(_) | Value::Integer(_)) => {
                    Value::Array(vec![value.clone(); old.len()])
                }
                _ => value,
            };
            current.insert(key.to_string(), value);
            return Ok(());
        }
        let entry = current
            .entry(key.to_string())
            .or_insert_with(|| Value::Table(Table::new()));
        current = match entry {
            Value::Table(t) => t,
            _ => return Err(format!("`{path}`: `{key}` is not a table")),
        };
    }
    Ok(())
}

/// A stable 64-bit key of a configuration tree: FNV-1a of its canonical TOML
/// text. The same configuration gives the same key on every machine and run.
pub fn config_key(config: &Table) -> String {
    stable_key(&toml::to_string(config).unwrap_or_default())
}

/// A stable 64-bit key of a text (FNV-1a, 16 hex digits).
pub fn stable_key(text: &str) -> String {
    use std::hash::Hasher;
    let mut h = fnv::FnvHasher::default();
    h.write(text.as_bytes());
    format!("{:016x}", h.finish())
}

/// Renders an axis value for a CSV column (vectors as `a;b;c`).
pub fn value_label(v: &Value) -> String {
    match v {
        Value::Array(items) => items.iter().map(value_label).collect::<Vec<_>>().join(";"),
        Value::String(s) => s.clone(),
        Value::Float(f) => format!("{f}"),
        other => other.to_string(),
    }
}
