//! The TOML configuration schema of a run, its documented defaults, and the command-line overrides that give the effective configuration.
//!
//! A run is configured by one [`Config`] (the root of a `config.toml`; every
//! field optional, defaults documented on each field in [`schema`]). The
//! command line overrides the common fields ([`Overrides`]); the result,
//! checked and with the duration resolved against the reference, is an
//! [`EffectiveConfig`]. Written back with [`EffectiveConfig::to_toml`], it
//! reproduces the run bit for bit when read again: floats are written in
//! Rust's shortest round-trip form and every field is written out.

pub mod robot;
pub mod schema;

use std::path::Path;

pub use crate::io::sha256_hex;
pub use robot::{record_urdf_hash, robot};
pub use schema::*;

use crate::io::printable;
use crate::qp::SolverKind;
use crate::robot::MAX_JOINTS;

/// Errors in a configuration file or value. Each prints as one line
/// (control characters quoted from the input are escaped, see
/// [`printable`]).
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("{}: {}", printable(.file), printable(.reason))]
    Io {
        /// The file as given.
        file: String,
        /// What went wrong.
        reason: String,
    },
    /// The file is not valid TOML or does not fit the schema (this includes
    /// unknown keys).
    #[error("{}:{line}:{column}: {}", printable(.file), printable(.reason))]
    Parse {
        /// The file as given.
        file: String,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// What is wrong there.
        reason: String,
    },
    /// A value is out of its range.
    #[error("{}: `{}` {}", printable(.origin), printable(.field), printable(.reason))]
    Invalid {
        /// The file the configuration came from, or `command line`.
        origin: String,
        /// The dotted field name, e.g. `mpc.p`.
        field: String,
        /// What is wrong with it.
        reason: String,
    },
}

/// Reads and parses a configuration file (not yet validated: see
/// [`EffectiveConfig::new`]).
pub fn load(path: &Path) -> Result<Config, ConfigError> {
    let file = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| ConfigError::Io {
        file: file.clone(),
        reason: e.to_string(),
    })?;
    parse(&text, &file)
}

/// Reads configuration files in layers, as `--config A --config B` gives
/// them: each file is parsed on its own first (so an error names its file,
/// line and key), then later files override earlier ones field by field
/// (tables merge key by key, any other value is replaced). A later
/// `[robot]` table that names another arm (another `urdf`, or none where
/// an earlier one had one) replaces the earlier table whole, as `--robot`
/// does: what was said of one arm does not apply to another. The origin
/// errors name is the files joined by ` + `. No file: the defaults.
pub fn load_layered<P: AsRef<Path>>(paths: &[P]) -> Result<(Config, String), ConfigError> {
    match paths {
        [] => return Ok((Config::default(), "defaults".to_string())),
        [one] => {
            let path = one.as_ref();
            return Ok((load(path)?, path.display().to_string()));
        }
        _ => {}
    }
    let mut merged = toml::Table::new();
    let mut names = Vec::with_capacity(paths.len());
    for path in paths {
        layer_file(&mut merged, path.as_ref())?;
        names.push(path.as_ref().display().to_string());
    }
    let origin = names.join(" + ");
    let config = from_table(&merged).map_err(|reason| ConfigError::Io {
        file: origin.clone(),
        reason,
    })?;
    Ok((config, origin))
}

/// The configuration file `path` layered over `merged` (a configuration
/// as a TOML table) as [`load_layered`] layers its files: the file must
/// parse as a configuration by itself (its errors name it, with line and
/// key), then it overrides `merged` field by field, and a `[robot]` naming
/// another arm replaces the earlier table whole. What `tune --config` does
/// to a grid's base.
pub fn layer_file(merged: &mut toml::Table, path: &Path) -> Result<(), ConfigError> {
    let file = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| ConfigError::Io {
        file: file.clone(),
        reason: e.to_string(),
    })?;
    let parsed = parse(&text, &file)?;
    // The file parsed as a Config, so it is a table.
    let table: toml::Table = toml::from_str(&text).map_err(|e| ConfigError::Io {
        file: file.clone(),
        reason: e.message().to_string(),
    })?;
    let earlier_urdf = merged
        .get("robot")
        .and_then(|r| r.get("urdf"))
        .and_then(|u| u.as_str())
        .map(str::to_string);
    if table.contains_key("robot") && parsed.robot.urdf.is_some() {
        let now = parsed.robot.urdf.as_deref().unwrap_or("puma560");
        let same = match &earlier_urdf {
            Some(u) => same_arm(now, Some(u)),
            None => !merged.contains_key("robot"),
        };
        if !same {
            merged.remove("robot");
        }
    }
    merge_tables(merged, table);
    Ok(())
}

/// `over` into `base`: tables key by key, anything else replaced.
fn merge_tables(base: &mut toml::Table, over: toml::Table) {
    for (key, value) in over {
        match (base.get_mut(&key), value) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge_tables(b, o),
            (_, v) => {
                base.insert(key, v);
            }
        }
    }
}

/// Parses configuration text; `file` names it in errors.
pub fn parse(text: &str, file: &str) -> Result<Config, ConfigError> {
    toml::from_str::<Config>(text).map_err(|e| {
        let (line, column) = match e.span() {
            Some(span) => line_column(text, span.start),
            None => (1, 1),
        };
        ConfigError::Parse {
            file: file.to_string(),
            line,
            column,
            // The message may span lines (it lists the valid keys); keep one.
            reason: one_line(e.message()),
        }
    })
}

/// `c` as TOML, every field written out: what [`parse`] reads back. One
/// instance of the serialiser, here, for every caller (tests included), not
/// one per crate that calls `toml::to_string`.
pub fn to_toml(c: &Config) -> String {
    // Serialising plain structs of numbers, strings and enums cannot fail.
    toml::to_string(c).unwrap_or_default()
}

/// `c` as a TOML table (the tree [`to_toml`] writes), for the callers that
/// edit a configuration field by field (scenarios, tune's axes); the error
/// is the serialiser's, in one line.
///
/// Through the text on purpose: the crate then holds one serialiser of
/// [`Config`] (the document one) and one deserialiser (`toml::from_str`'s),
/// not a second pair through `toml::Value` (docs/getting-started.md, "CI").
pub fn to_table(c: &Config) -> Result<toml::Table, String> {
    let text = toml::to_string(c).map_err(|e| one_line(&e.to_string()))?;
    toml::from_str(&text).map_err(|e: toml::de::Error| one_line(e.message()))
}

/// The configuration a TOML table describes (as [`to_table`], through the
/// text). The error names the field in one line; it has no position,
/// because the text is not any file's.
pub fn from_table(t: &toml::Table) -> Result<Config, String> {
    let text = toml::to_string(t).map_err(|e| one_line(&e.to_string()))?;
    toml::from_str::<Config>(&text).map_err(|e| one_line(e.message()))
}

fn one_line(text: &str) -> String {
    text.split_whitespace().collect::<Vec<_>>().join(" ")
}

pub(crate) fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, column)
}

/// The command-line overrides of the common fields. `None` keeps the file's
/// value.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Overrides {
    /// `--ref`: `reference.file`.
    pub reference_file: Option<String>,
    /// `--duration`: `run.duration`.
    pub duration: Option<f64>,
    /// `--h`: `run.h`.
    pub h: Option<f64>,
    /// `--p`: `mpc.p`.
    pub p: Option<usize>,
    /// `--m`: `mpc.m`.
    pub m: Option<usize>,
    /// `--uwt`: `mpc.uwt`.
    pub uwt: Option<JointVector>,
    /// `--ywt`: `mpc.ywt`.
    pub ywt: Option<JointVector>,
    /// `--solver`: `controller.solver`.
    pub solver: Option<SolverKind>,
    /// `--outer`: `controller.outer`.
    pub outer: Option<OuterKind>,
    /// `--robot puma560|FILE.urdf`: `robot.urdf` (`puma560` clears it).
    pub robot: Option<String>,
    /// `--tip LINK`: `robot.tip`.
    pub tip: Option<String>,
    /// `--ref-extra-columns error|ignore`: `reference.extra_columns`.
    pub ref_extra_columns: Option<crate::reference::ExtraColumns>,
}

impl Overrides {
    /// The flags given, as typed (`--ref, --uwt`), for naming the origin of
    /// a configuration in errors.
    pub fn flags(&self) -> String {
        let given = [
            ("--ref", self.reference_file.is_some()),
            ("--duration", self.duration.is_some()),
            ("--h", self.h.is_some()),
            ("--p", self.p.is_some()),
            ("--m", self.m.is_some()),
            ("--uwt", self.uwt.is_some()),
            ("--ywt", self.ywt.is_some()),
            ("--solver", self.solver.is_some()),
            ("--outer", self.outer.is_some()),
            ("--robot", self.robot.is_some()),
            ("--tip", self.tip.is_some()),
            ("--ref-extra-columns", self.ref_extra_columns.is_some()),
        ];
        let names: Vec<&str> = given.iter().filter(|(_, g)| *g).map(|(n, _)| *n).collect();
        if names.is_empty() {
            "no command-line overrides".into()
        } else {
            names.join(", ")
        }
    }

    /// Writes the given overrides into `config`.
    pub fn apply(&self, config: &mut Config) {
        if let Some(f) = &self.reference_file {
            if *f != config.reference.file {
                // Another file: the recorded hash was of the old one.
                config.reference.sha256 = None;
            }
            config.reference.file = f.clone();
        }
        if let Some(d) = self.duration {
            config.run.duration = Some(d);
        }
        if let Some(h) = self.h {
            config.run.h = h;
        }
        if let Some(p) = self.p {
            config.mpc.p = p;
        }
        if let Some(m) = self.m {
            config.mpc.m = m;
        }
        if let Some(w) = self.uwt {
            config.mpc.uwt = w;
        }
        if let Some(w) = self.ywt {
            config.mpc.ywt = w;
        }
        if let Some(s) = self.solver {
            config.controller.solver = s;
        }
        if let Some(o) = self.outer {
            config.controller.outer = o;
        }
        if let Some(r) = &self.robot {
            if !same_arm(r, config.robot.urdf.as_deref()) {
                // Another arm: what was said about the old one does not apply.
                config.robot = RobotConfig::default();
                if r != "puma560" {
                    config.robot.urdf = Some(r.clone());
                }
            }
        }
        if let Some(t) = &self.tip {
            config.robot.tip = Some(t.clone());
        }
        if let Some(x) = self.ref_extra_columns {
            config.reference.extra_columns = x;
        }
    }
}

/// Whether `--robot ARG` names the arm `robot.urdf` already holds (`None`:
/// the built-in PUMA 560): the same file by its canonical path (so
/// `./data/robots/x.urdf` is `data/robots/x.urdf`), as text when either
/// cannot be resolved.
pub fn same_arm(arg: &str, urdf: Option<&str>) -> bool {
    match (arg == "puma560", urdf) {
        (true, None) => true,
        (true, Some(_)) | (false, None) => false,
        (false, Some(u)) => match (std::fs::canonicalize(arg), std::fs::canonicalize(u)) {
            (Ok(a), Ok(b)) => a == b,
            _ => arg == u,
        },
    }
}

/// Parses a per-joint vector as typed on the command line: one
/// comma-separated number per joint, or one number for every joint (a
/// one-entry vector, repeated for every joint by [`fit_to_arm`]).
pub fn parse_joint_vector(s: &str) -> Result<JointVector, String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    let mut values = Vec::with_capacity(parts.len());
    for p in &parts {
        let v: f64 = p.parse().map_err(|_| {
            format!(
                "`{p}` is not a number (expected one number, or one per joint, comma-separated)"
            )
        })?;
        values.push(v);
    }
    JointVector::try_from_slice(&values).ok_or_else(|| {
        format!(
            "{} numbers given; an arm has at most {MAX_JOINTS} joints",
            values.len()
        )
    })
}

/// The per-joint fields of a configuration, by their TOML names.
fn per_joint_fields(c: &mut Config) -> Vec<(&'static str, &mut JointVector)> {
    vec![
        ("mpc.uwt", &mut c.mpc.uwt),
        ("mpc.ywt", &mut c.mpc.ywt),
        ("constraints.u_min", &mut c.constraints.u_min),
        ("constraints.u_max", &mut c.constraints.u_max),
        ("constraints.du_max", &mut c.constraints.du_max),
        ("constraints.z_min", &mut c.constraints.z_min),
        ("constraints.z_max", &mut c.constraints.z_max),
        ("pd.kp", &mut c.pd.kp),
        ("pd.kd", &mut c.pd.kd),
        ("pid.kp", &mut c.pid.kp),
        ("pid.ki", &mut c.pid.ki),
        ("pid.kd", &mut c.pid.kd),
        ("lqr.q_position", &mut c.lqr.q_position),
        ("lqr.q_velocity", &mut c.lqr.q_velocity),
        ("lqr.r", &mut c.lqr.r),
        ("noise.position_std", &mut c.noise.position_std),
        ("noise.encoder_resolution", &mut c.noise.encoder_resolution),
        ("disturbance.torque", &mut c.disturbance.torque),
        ("saturation.tau_max", &mut c.saturation.tau_max),
        ("torque.torque_max", &mut c.torque.torque_max),
        ("torque.torque_min", &mut c.torque.torque_min),
        ("safety.velocity_limit", &mut c.safety.velocity_limit),
        ("safety.torque_limit", &mut c.safety.torque_limit),
        (
            "safety.tracking_error_limit",
            &mut c.safety.tracking_error_limit,
        ),
    ]
}

/// Sizes every per-joint field to the configured arm's n joints:
/// - a field with n values is kept;
/// - one whose values are all equal (every default but `mpc.uwt` and the
///   PUMA 560's torques, or a single number) is that value repeated n times;
/// - `mpc.uwt` still at the paper's six weights becomes 60 (their common
///   value) on every joint, as the paper gives no weights for other arms;
/// - the torque limits still at the PUMA 560's become the URDF's efforts
///   first ([`apply_robot_limits`]);
/// - anything else is an error naming the field.
///
/// The PUMA 560 and six-joint URDFs are left exactly as they were.
pub fn fit_to_arm(c: &mut Config, origin: &str) -> Result<(), ConfigError> {
    let n = robot(c, origin)?.dof();
    let paper_uwt = JointVector::from(crate::control::mpc::PAPER_UWT);
    for (name, field) in per_joint_fields(c) {
        if name == "mpc.uwt" && n != 6 && *field == paper_uwt {
            *field = JointVector::repeat(n, paper_uwt[0]);
            continue;
        }
        *field = crate::control::constraints::resize_uniform(field, n)
            .map_err(|r| invalid(origin, name, r))?;
    }
    for (name, field) in [
        ("plant.coulomb_scale", &mut c.plant.coulomb_scale),
        ("plant.viscous_scale", &mut c.plant.viscous_scale),
        ("plant.torque_noise_std", &mut c.plant.torque_noise_std),
        ("plant.armature_scale", &mut c.plant.armature_scale),
        ("plant.extra_armature", &mut c.plant.extra_armature),
        ("plant.extra_coulomb", &mut c.plant.extra_coulomb),
        ("plant.extra_viscous", &mut c.plant.extra_viscous),
        ("plant.torque_offset", &mut c.plant.torque_offset),
    ] {
        if let PerJoint::Each(v) = field {
            *v = crate::control::constraints::resize_uniform(v, n)
                .map_err(|r| invalid(origin, name, r))?;
        }
    }
    for (name, field) in [
        ("joint_pd.kp", &mut c.joint_pd.kp),
        ("joint_pd.kd", &mut c.joint_pd.kd),
        ("joint_pd.ki", &mut c.joint_pd.ki),
    ] {
        if let Some(v) = field {
            *v = crate::control::constraints::resize_uniform(v, n)
                .map_err(|r| invalid(origin, name, r))?;
        }
    }
    Ok(())
}

/// A checked configuration with the duration resolved: what a run uses and
/// what it writes beside its results.
#[derive(Clone, Debug, PartialEq)]
pub struct EffectiveConfig {
    config: Config,
    warnings: Vec<String>,
}

impl EffectiveConfig {
    /// Checks every field of `config` and fills in `run.duration` (when
    /// absent) as `reference_end + reference.settle_margin`, where
    /// `reference_end` is the last time of the reference file. `origin` names
    /// the source of the configuration in errors.
    pub fn new(mut config: Config, reference_end: f64, origin: &str) -> Result<Self, ConfigError> {
        apply_robot_limits(&mut config, origin)?;
        fit_to_arm(&mut config, origin)?;
        validate(&config, origin)?;
        record_urdf_hash(&mut config, origin)?;
        if config.run.duration.is_none() {
            let d = reference_end + config.reference.settle_margin;
            if !(d.is_finite() && d >= config.run.h) {
                return Err(invalid(
                    origin,
                    "run.duration",
                    format!("resolves to {d} s (reference end + settle margin), shorter than one sample"),
                ));
            }
            check_samples(origin, "run.duration", d, config.run.h)?;
            config.run.duration = Some(d);
        }
        Ok(EffectiveConfig {
            config,
            warnings: Vec::new(),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &Config {
        &self.config
    }

    /// What the inputs of the run make doubtful but not wrong (a reference
    /// that changed since the configuration was written, a reference that
    /// runs past the pinned duration): one line each, for the CLI to print.
    pub fn warnings(&self) -> &[String] {
        &self.warnings
    }

    /// Adds a warning ([`Self::warnings`]).
    pub fn warn(&mut self, warning: String) {
        self.warnings.push(warning);
    }

    /// The simulated time (s).
    pub fn duration(&self) -> f64 {
        // `new` always resolves it.
        self.config.run.duration.unwrap_or(0.0)
    }

    /// The number of control samples: k = 0, 1, …, n − 1 at t = k h, the
    /// last one at or before the duration.
    pub fn n_samples(&self) -> usize {
        let h = self.config.run.h;
        // The small tolerance keeps 10 s / 0.01 s at 1001 samples despite
        // rounding in the division.
        // `new` bounds the quotient by MAX_SAMPLES, so this is exact.
        ((self.duration() / h + 1e-9).floor() as usize).saturating_add(1)
    }

    /// The configuration as TOML, every field written out.
    pub fn to_toml(&self) -> String {
        to_toml(&self.config)
    }
}

/// For a URDF arm, the limits still at the PUMA 560's defaults become the
/// URDF's: `<limit effort>` for the torque saturation, the MPC's torque
/// limits and run-hw's torque limit, `<limit velocity>` for run-hw's
/// velocity limit (where the URDF gives them). A value the configuration set
/// to anything else is kept. For an arm of n ≠ 6 joints a joint whose URDF
/// gives no finite limit takes the largest the URDF gives for another joint
/// (or, with none at all, the PUMA 560's largest), so the defaults have n
/// entries; run `dynamics` to see an arm's limits.
pub fn apply_robot_limits(c: &mut Config, origin: &str) -> Result<(), ConfigError> {
    if c.robot.urdf.is_none() {
        // The built-in arm: the defaults are its own limits.
        return Ok(());
    }
    let arm = robot(c, origin)?;
    let n = arm.dof();
    let limits = |of: &dyn Fn(usize) -> f64, default: &JointVector| {
        let largest = (0..n)
            .map(of)
            .filter(|v| v.is_finite())
            .fold(f64::NAN, f64::max);
        let fill = if largest.is_nan() {
            default.amax()
        } else {
            largest
        };
        JointVector::from_fn(n, |j| {
            let v = of(j);
            if v.is_finite() {
                v
            } else if n == 6 {
                default[j]
            } else {
                fill
            }
        })
    };
    let peak = JointVector::from(PUMA560_PEAK_TORQUE);
    let velocity_default = SafetyConfig::default().velocity_limit;
    let effort = limits(&|j| arm.effort(j), &peak);
    let velocity = limits(&|j| arm.velocity_limit(j), &velocity_default);
    let replace = |field: &mut JointVector, default: &JointVector, from: JointVector| {
        if field == default {
            *field = from;
        }
    };
    replace(&mut c.saturation.tau_max, &peak, effort);
    replace(&mut c.torque.torque_max, &peak, effort);
    replace(&mut c.torque.torque_min, &-peak, -effort);
    replace(&mut c.safety.torque_limit, &peak, effort);
    // A prismatic joint moves in metres: the revolute defaults (0.2 rad of
    // tracking error; a velocity filled in from the other joints' rad/s)
    // would be read as metres, so it gets limits of its own.
    let prismatic: Vec<bool> = arm
        .chain()
        .joints
        .iter()
        .map(|j| j.kind == crate::robot::JointKind::Prismatic)
        .collect();
    let velocity = JointVector::from_fn(n, |j| {
        if prismatic[j] && !arm.velocity_limit(j).is_finite() {
            schema::PRISMATIC_VELOCITY_LIMIT
        } else {
            velocity[j]
        }
    });
    replace(&mut c.safety.velocity_limit, &velocity_default, velocity);
    if prismatic.iter().any(|&p| p) {
        let tracking_default = SafetyConfig::default().tracking_error_limit;
        let tracking = JointVector::from_fn(n, |j| {
            if prismatic[j] {
                schema::PRISMATIC_TRACKING_ERROR_LIMIT
            } else {
                tracking_default[0]
            }
        });
        replace(
            &mut c.safety.tracking_error_limit,
            &tracking_default,
            tracking,
        );
    }
    Ok(())
}

/// The most control samples a run may have (`run.duration / run.h`):
/// 1e9, 11.6 days at 1 kHz. Beyond it the sample count no longer fits the
/// arithmetic of a run (it wrapped to 0 at 1e300 s), and no machine holds
/// the per-sample record of such a run anyway.
pub const MAX_SAMPLES: f64 = 1e9;

/// An error unless `duration / h` is at most [`MAX_SAMPLES`].
fn check_samples(origin: &str, field: &str, duration: f64, h: f64) -> Result<(), ConfigError> {
    let n = duration / h;
    if n <= MAX_SAMPLES {
        return Ok(());
    }
    // Shortest form, in exponent form when large (1e300, not 301 digits).
    let d = if duration.abs() >= 1e15 {
        format!("{duration:e}")
    } else {
        format!("{duration}")
    };
    Err(invalid(
        origin,
        field,
        format!(
            "({d} s) is {n:.3e} samples of h = {h} s, more than the {MAX_SAMPLES:e} a run may have"
        ),
    ))
}

pub(crate) fn invalid(origin: &str, field: &str, reason: String) -> ConfigError {
    ConfigError::Invalid {
        origin: origin.to_string(),
        field: field.to_string(),
        reason,
    }
}

/// `c` with the URDF's limits applied and every per-joint field sized to
/// its arm ([`apply_robot_limits`], [`fit_to_arm`]), as
/// [`EffectiveConfig::new`] makes it: what the controller and plant are
/// built from.
pub fn fitted(c: &Config, origin: &str) -> Result<Config, ConfigError> {
    let mut fitted = c.clone();
    apply_robot_limits(&mut fitted, origin)?;
    fit_to_arm(&mut fitted, origin)?;
    Ok(fitted)
}

/// Checks every field's range (see the field docs in [`schema`]), with the
/// per-joint fields sized to the configured arm as [`EffectiveConfig::new`]
/// sizes them ([`fit_to_arm`]).
pub fn validate(c: &Config, origin: &str) -> Result<(), ConfigError> {
    validate_fitted(&fitted(c, origin)?, origin)
}

fn validate_fitted(c: &Config, origin: &str) -> Result<(), ConfigError> {
    let n = robot(c, origin)?.dof();
    let err = |field: &str, reason: String| Err(invalid(origin, field, reason));
    let positive = |field: &str, v: f64| -> Result<(), ConfigError> {
        if v.is_finite() && v > 0.0 {
            Ok(())
        } else {
            Err(invalid(
                origin,
                field,
                format!("must be a finite number > 0, got {v}"),
            ))
        }
    };
    let non_negative = |field: &str, v: f64| -> Result<(), ConfigError> {
        if v.is_finite() && v >= 0.0 {
            Ok(())
        } else {
            Err(invalid(
                origin,
                field,
                format!("must be a finite number ≥ 0, got {v}"),
            ))
        }
    };
    let finite = |field: &str, v: f64| -> Result<(), ConfigError> {
        if v.is_finite() {
            Ok(())
        } else {
            Err(invalid(origin, field, format!("must be finite, got {v}")))
        }
    };
    let each = |field: &str, vs: &[f64], f: &dyn Fn(&str, f64) -> Result<(), ConfigError>| {
        for (j, &v) in vs.iter().enumerate() {
            f(&format!("{field}[{}]", j + 1), v)?;
        }
        Ok::<(), ConfigError>(())
    };

    positive("run.h", c.run.h)?;
    positive("run.plant_step", c.run.plant_step)?;
    if let Some(d) = c.run.duration {
        positive("run.duration", d)?;
        if d < c.run.h {
            return err(
                "run.duration",
                format!(
                    "({d} s) is shorter than one sample period h = {} s",
                    c.run.h
                ),
            );
        }
        check_samples(origin, "run.duration", d, c.run.h)?;
    }
    if c.reference.file.is_empty() {
        return err("reference.file", "is empty".to_string());
    }
    positive("reference.time_constant", c.reference.time_constant)?;
    // A pinned hash is compared with the file's: one that is not a SHA-256
    // would only ever say "the reference changed".
    if let Some(h) = &c.reference.sha256 {
        if h.len() != 64 || !h.bytes().all(|b| b.is_ascii_hexdigit()) {
            return err(
                "reference.sha256",
                format!(
                    "must be 64 hexadecimal digits (a SHA-256, as a run writes it), got `{}`",
                    printable(h)
                ),
            );
        }
    }
    non_negative("reference.settle_margin", c.reference.settle_margin)?;

    if !c.controller.solver.is_built() {
        return err(
            "controller.solver",
            format!(
                "`{}` is not built in (enable its cargo feature)",
                c.controller.solver
            ),
        );
    }

    if c.mpc.m < 1 {
        return err("mpc.m", "must be ≥ 1".to_string());
    }
    if c.mpc.p < c.mpc.m {
        return err(
            "mpc.p",
            format!("({}) must be ≥ mpc.m ({})", c.mpc.p, c.mpc.m),
        );
    }
    each("mpc.uwt", &c.mpc.uwt, &positive)?;
    each("mpc.ywt", &c.mpc.ywt, &positive)?;

    let k = &c.constraints;
    let bound_pair = |lo_name: &str, hi_name: &str, lo: &JointVector, hi: &JointVector| {
        for j in 0..lo.len().min(hi.len()) {
            // Name the field that holds the bad value: a NaN or a wrong-signed
            // infinity in the upper bound is the upper bound's fault.
            let lo_bad = lo[j].is_nan() || lo[j] == f64::INFINITY;
            let hi_bad = hi[j].is_nan() || hi[j] == f64::NEG_INFINITY;
            if lo_bad || hi_bad {
                let (name, v) = if lo_bad {
                    (lo_name, lo[j])
                } else {
                    (hi_name, hi[j])
                };
                let allowed = if lo_bad { "-inf" } else { "inf" };
                return Err(invalid(
                    origin,
                    &format!("{name}[{}]", j + 1),
                    format!("must be a number or {allowed} for no bound, got {v}"),
                ));
            }
            if lo[j] >= hi[j] {
                return Err(invalid(
                    origin,
                    &format!("{hi_name}[{}]", j + 1),
                    format!("({}) must be > {lo_name} ({})", hi[j], lo[j]),
                ));
            }
        }
        Ok(())
    };
    bound_pair("constraints.u_min", "constraints.u_max", &k.u_min, &k.u_max)?;
    // u is the outer loop's correction to the reference's acceleration: a
    // box without u = 0 forbids tracking the reference itself and forces a
    // constant push (u_min = 0.1 drifted the arm 1.2 rad in 0.5 s).
    for j in 0..k.u_min.len() {
        let (lo, hi) = (k.u_min[j], k.u_max[j]);
        if lo > 0.0 || hi < 0.0 {
            let (field, v) = if lo > 0.0 {
                ("u_min", lo)
            } else {
                ("u_max", hi)
            };
            return err(
                &format!("constraints.{field}[{}]", j + 1),
                format!(
                    "({v}) leaves u = 0 outside the u box: u corrects the reference's \
                     acceleration, and a box without 0 forces a constant push"
                ),
            );
        }
    }
    for (j, &v) in k.du_max.iter().enumerate() {
        if v.is_nan() || v <= 0.0 {
            return err(
                &format!("constraints.du_max[{}]", j + 1),
                format!("must be > 0 (or inf for no bound), got {v}"),
            );
        }
    }
    if let Some(share) = k.torque_rate_share {
        if !(share.is_finite() && share > 0.0 && share <= 1.0) {
            return err(
                "constraints.torque_rate_share",
                format!("must be in (0, 1], got {share}"),
            );
        }
        if c.controller.outer != OuterKind::Mpc {
            return err(
                "constraints.torque_rate_share",
                "bounds the MPC's moves: it needs controller.outer = \"mpc\"".into(),
            );
        }
        if let Some(j) = k.du_max.iter().position(|v| !v.is_finite()) {
            return err(
                &format!("constraints.du_max[{}]", j + 1),
                "is infinite, so the MPC has no Δu rows for constraints.torque_rate_share \
                 to tighten: give a finite bound"
                    .into(),
            );
        }
        if c.safety.torque_rate_limit == Some(0.0) {
            return err(
                "constraints.torque_rate_share",
                "is a share of safety.torque_rate_limit, which is 0 (no limit): leave \
                 one of them out"
                    .into(),
            );
        }
    }
    if let Some(r) = c.safety.torque_rate_limit {
        if !(r.is_finite() && r >= 0.0) {
            return err(
                "safety.torque_rate_limit",
                format!("is {r}: give a finite rate in N·m/s, or 0 for no limit"),
            );
        }
    }
    let delay = c.controller.input_delay;
    if delay > 0 && c.controller.outer != OuterKind::Mpc {
        return err(
            "controller.input_delay",
            "is compensated by the MPC's prediction: it needs controller.outer = \"mpc\"".into(),
        );
    }
    if delay > crate::control::mpc::MAX_INPUT_DELAY {
        return err(
            "controller.input_delay",
            format!(
                "({delay} samples) is over the {} the controller takes",
                crate::control::mpc::MAX_INPUT_DELAY
            ),
        );
    }
    bound_pair("constraints.z_min", "constraints.z_max", &k.z_min, &k.z_max)?;
    // z is the tracking error: a hard box without z = 0 is infeasible at
    // perfect tracking, so every sample would fall back. (Soft output
    // bounds only cost: allowed, the slack carries them.)
    if k.z_hardness == ConstraintHardness::Hard {
        for j in 0..k.z_min.len().min(k.z_max.len()) {
            let (lo, hi) = (k.z_min[j], k.z_max[j]);
            if lo > 0.0 || hi < 0.0 {
                let (field, v) = if lo > 0.0 {
                    ("z_min", lo)
                } else {
                    ("z_max", hi)
                };
                return err(
                    &format!("constraints.{field}[{}]", j + 1),
                    format!(
                        "({v}) leaves z = 0 outside the hard output box: z is the \
                         tracking error, so the QP would be infeasible when tracking \
                         is perfect (use soft output constraints, or a box around 0)"
                    ),
                );
            }
        }
    }
    match (k.slack_linear, k.slack_quadratic) {
        (Some(l), Some(q)) => {
            positive("constraints.slack_linear", l)?;
            positive("constraints.slack_quadratic", q)?;
        }
        (None, None) => {}
        (Some(_), None) => {
            return err(
                "constraints.slack_quadratic",
                "must be given with slack_linear".to_string(),
            )
        }
        (None, Some(_)) => {
            return err(
                "constraints.slack_linear",
                "must be given with slack_quadratic".to_string(),
            )
        }
    }

    positive("kalman.process_std", c.kalman.process_std)?;
    positive("kalman.measurement_std", c.kalman.measurement_std)?;

    each("pd.kp", &c.pd.kp, &non_negative)?;
    each("pd.kd", &c.pd.kd, &non_negative)?;
    each("pid.kp", &c.pid.kp, &non_negative)?;
    each("pid.ki", &c.pid.ki, &non_negative)?;
    each("pid.kd", &c.pid.kd, &non_negative)?;
    each("lqr.q_position", &c.lqr.q_position, &non_negative)?;
    each("lqr.q_velocity", &c.lqr.q_velocity, &non_negative)?;
    each("lqr.r", &c.lqr.r, &positive)?;
    for (name, v) in [
        ("joint_pd.kp", &c.joint_pd.kp),
        ("joint_pd.kd", &c.joint_pd.kd),
        ("joint_pd.ki", &c.joint_pd.ki),
    ] {
        if let Some(v) = v {
            each(name, v, &non_negative)?;
        }
    }

    let pl = &c.plant;
    positive("plant.coulomb_band", pl.coulomb_band)?;
    each(
        "plant.coulomb_scale",
        &pl.coulomb_scale.values(n),
        &non_negative,
    )?;
    each(
        "plant.viscous_scale",
        &pl.viscous_scale.values(n),
        &non_negative,
    )?;
    if !(pl.stiction_ratio.is_finite() && pl.stiction_ratio >= 1.0) {
        return err(
            "plant.stiction_ratio",
            format!("must be a finite number ≥ 1, got {}", pl.stiction_ratio),
        );
    }
    positive("plant.stribeck_velocity", pl.stribeck_velocity)?;
    positive("plant.lugre_presliding", pl.lugre_presliding)?;
    positive("plant.lugre_damping", pl.lugre_damping)?;
    non_negative("plant.input_delay", pl.input_delay)?;
    if pl.input_delay > 100.0 * c.run.h {
        return err(
            "plant.input_delay",
            format!(
                "({} s) is more than 100 sample periods (h = {} s)",
                pl.input_delay, c.run.h
            ),
        );
    }
    each(
        "plant.torque_noise_std",
        &pl.torque_noise_std.values(n),
        &non_negative,
    )?;
    positive("plant.inertia_scale", pl.inertia_scale)?;
    for (name, v) in [
        ("plant.armature_scale", &pl.armature_scale),
        ("plant.extra_armature", &pl.extra_armature),
        ("plant.extra_coulomb", &pl.extra_coulomb),
        ("plant.extra_viscous", &pl.extra_viscous),
    ] {
        each(name, &v.values(n), &non_negative)?;
    }
    each("plant.torque_offset", &pl.torque_offset.values(n), &finite)?;
    non_negative("plant.payload_mass", pl.payload_mass)?;
    each("plant.payload_offset", &pl.payload_offset, &finite)?;
    positive("model.coulomb_band", c.model.coulomb_band)?;
    if !(0.0..=1.0).contains(&c.model.coulomb_gain) {
        return err(
            "model.coulomb_gain",
            format!("must be in [0, 1], got {}", c.model.coulomb_gain),
        );
    }
    positive("model.inertia_scale", c.model.inertia_scale)?;
    non_negative("model.payload_mass", c.model.payload_mass)?;
    each("model.payload_offset", &c.model.payload_offset, &finite)?;

    each("noise.position_std", &c.noise.position_std, &non_negative)?;
    each(
        "noise.encoder_resolution",
        &c.noise.encoder_resolution,
        &non_negative,
    )?;

    each("disturbance.torque", &c.disturbance.torque, &finite)?;
    non_negative("disturbance.start", c.disturbance.start)?;
    each("saturation.tau_max", &c.saturation.tau_max, &positive)?;

    let t = &c.torque;
    bound_pair(
        "torque.torque_min",
        "torque.torque_max",
        &t.torque_min,
        &t.torque_max,
    )?;
    match (t.slack_linear, t.slack_quadratic) {
        (Some(l), Some(q)) => {
            positive("torque.slack_linear", l)?;
            positive("torque.slack_quadratic", q)?;
        }
        (None, None) => {}
        (Some(_), None) => {
            return err(
                "torque.slack_quadratic",
                "must be given with slack_linear".to_string(),
            )
        }
        (None, Some(_)) => {
            return err(
                "torque.slack_linear",
                "must be given with slack_quadratic".to_string(),
            )
        }
    }
    if t.moves == Some(0) {
        return err("torque.moves", "must be ≥ 1".to_string());
    }
    let s = &c.safety;
    non_negative("safety.joint_limit_margin", s.joint_limit_margin)?;
    each("safety.velocity_limit", &s.velocity_limit, &positive)?;
    each("safety.torque_limit", &s.torque_limit, &positive)?;
    each(
        "safety.tracking_error_limit",
        &s.tracking_error_limit,
        &positive,
    )?;
    if s.state_timeout_periods == 0 {
        return err("safety.state_timeout_periods", "must be ≥ 1".to_string());
    }
    if s.not_enabled_periods == 0 {
        return err("safety.not_enabled_periods", "must be ≥ 1".to_string());
    }
    positive("safety.deadline_budget", s.deadline_budget)?;
    positive("safety.handshake_timeout", s.handshake_timeout)?;
    if s.lost_periods_limit > 100 {
        return err(
            "safety.lost_periods_limit",
            format!(
                "{} is more than the 100 periods it counts over (100 never stops)",
                s.lost_periods_limit
            ),
        );
    }
    Ok(())
}
