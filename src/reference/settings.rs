//! The `[reference]` table: which file, and how its rows become a reference
//! (the setpoint filter's time constant, the trajectory interpolation). It
//! lives with the reference, below the configuration that embeds it, so that
//! reading a reference needs nothing of `config`.

use serde::{Deserialize, Serialize};

/// How a trajectory file is interpolated to the sample times.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Interpolation {
    /// Cubic Hermite: q from (q, q̇) at the knots, q̇ from (q̇, q̈), q̈ linear.
    /// Exact for cubic q(t) and consistent between q, q̇ and q̈ when the file
    /// is. The default.
    #[default]
    Cubic,
    /// Piecewise linear in each column separately.
    Linear,
}

/// What to do with a reference column that is none of `t`, `q1..qn`,
/// `qd1..qdn`, `qdd1..qdn`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ExtraColumns {
    /// Refuse the file, naming the column: a renamed rate column (`dq1`)
    /// would otherwise turn a trajectory into setpoints without a word. The
    /// default.
    #[default]
    Error,
    /// Read past it (a file with notes or other data beside the reference).
    Ignore,
}

impl std::str::FromStr for ExtraColumns {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "error" => Ok(ExtraColumns::Error),
            "ignore" => Ok(ExtraColumns::Ignore),
            other => Err(format!("`{other}`: expected `error` or `ignore`")),
        }
    }
}

/// The reference file and the reference filter.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReferenceConfig {
    /// The reference CSV (setpoints `t,q1..q6` or trajectory
    /// `t,q1..q6,qd1..qd6,qdd1..qdd6`), relative to the working directory.
    /// `--ref` overrides it. Default `data/steps.csv`.
    pub file: String,
    /// Time constant τ (s) of the critically damped setpoint filter
    /// 1/(τs + 1)² on each joint. Default 0.2 s: a step of Δ rad then asks for
    /// at most Δ/τ² = 25·Δ rad/s² and Δ/(e·τ) = 1.84·Δ rad/s, which for the
    /// steps of `data/steps.csv` (≤ 0.6 rad) keeps the computed torque under
    /// the PUMA 560's peak joint torques (see `PUMA560_PEAK_TORQUE`; a test
    /// checks it on the shipped file).
    pub time_constant: f64,
    /// Time added after the reference's last row when `run.duration` is not
    /// given (s). Default 2 s (ten filter time constants).
    pub settle_margin: f64,
    /// Interpolation of trajectory files. Default `cubic`.
    pub interpolation: Interpolation,
    /// A column the reader does not know: `error` (the default) or
    /// `ignore`. `--ref-extra-columns` overrides it.
    pub extra_columns: ExtraColumns,
    /// SHA-256 of the file, hex. A run writes it; when given and the file
    /// now has another, the run warns (the configuration was written for
    /// other reference data) and records the new one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sha256: Option<String>,
}

impl Default for ReferenceConfig {
    fn default() -> Self {
        ReferenceConfig {
            file: "data/steps.csv".to_string(),
            time_constant: 0.2,
            settle_margin: 2.0,
            interpolation: Interpolation::Cubic,
            extra_columns: ExtraColumns::Error,
            sha256: None,
        }
    }
}
