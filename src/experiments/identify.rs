//! The identification drivers behind `puma-mpc excite` and `puma-mpc
//! identify` (issue 25): the experiment's trajectory designed within the
//! configured arm's limits, the fit of run directories written as a model
//! every subcommand loads (`identified.toml`, `identified.urdf`), and the
//! whole procedure against a robot (`identify run`: excite, run under
//! `joint-pd`, fit, validate on a second excitation).
//!
//! The numerics are [`crate::identify`]'s; this module reads the
//! configuration, picks the limits, and writes the files.

use std::io::Write;
use std::path::{Path, PathBuf};

use serde_json::json;

use crate::config::{self, Config, ConfigError, OuterKind, Overrides};
use crate::hw::run_hw::{run_hw, RunHwRequest};
use crate::identify::{
    consistent_estimate, design, fit, read_run, report_json, write_trajectory_csv, Consistent,
    Criterion, Excitation, ExcitationLimits, ExcitationRequest, Fit, FitOptions, FrictionTerms,
    IdentifyError, RunData,
};
use crate::io::write_atomically;
use crate::robot::{chain_to_urdf, Arm, JointKind, KinematicChain};

/// Why identification failed: every variant is one line.
#[derive(Debug, thiserror::Error)]
pub enum IdentifyRunError {
    /// A bad configuration.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// Bad data or a request that cannot be met.
    #[error(transparent)]
    Identify(#[from] IdentifyError),
    /// A run on the robot failed.
    #[error("{0}")]
    Run(String),
    /// A file could not be written.
    #[error("{0}")]
    Output(String),
}

impl IdentifyRunError {
    /// Whether the user can fix it (exit 2) rather than a failure of the
    /// machine (exit 1).
    pub fn is_user_error(&self) -> bool {
        !matches!(self, IdentifyRunError::Output(_))
    }
}

/// `--out` names a directory to write into: an existing file there is the
/// user's mistake (exit 2), said before any work, not an OS error after it.
fn refuse_file_as_out(out: &Path) -> Result<(), IdentifyRunError> {
    if out.exists() && !out.is_dir() {
        return Err(IdentifyError::Input(format!(
            "--out {}: is a file; name a directory to write the model into",
            out.display()
        ))
        .into());
    }
    Ok(())
}

fn output(e: impl std::fmt::Display) -> IdentifyRunError {
    IdentifyRunError::Output(e.to_string())
}

/// The configuration of `files` (layered) with the arm overrides applied,
/// checked, and sized to its arm; and its origin.
pub fn arm_config(
    files: &[PathBuf],
    robot: &Overrides,
) -> Result<(Config, Arm, String), IdentifyRunError> {
    let (mut c, origin) = config::load_layered(files)?;
    robot.apply(&mut c);
    let origin = if robot.robot.is_some() || robot.tip.is_some() {
        format!("{origin} with {}", robot.flags())
    } else {
        origin
    };
    config::validate(&c, &origin)?;
    let c = config::fitted(&c, &origin)?;
    let arm = config::robot(&c, &origin)?;
    Ok((c, arm, origin))
}

/// What `puma-mpc excite` is asked.
#[derive(Clone, Debug)]
pub struct ExciteRequest {
    /// Base frequency f0 [Hz].
    pub base_frequency: f64,
    /// Harmonics.
    pub harmonics: usize,
    /// Length [s], rounded to whole periods (at least one).
    pub duration: f64,
    /// The seed of the search.
    pub seed: u64,
    /// Start pose (default: the middle of each joint's range, 0 where it
    /// has none).
    pub start: Option<Vec<f64>>,
    /// Trajectories the optimisation tries.
    pub evaluations: usize,
    /// Condition number or D-optimal.
    pub criterion: Criterion,
    /// Row spacing of the CSV [s].
    pub step: f64,
}

impl Default for ExciteRequest {
    fn default() -> Self {
        ExciteRequest {
            base_frequency: 0.1,
            harmonics: 5,
            duration: 20.0,
            seed: 0,
            start: None,
            evaluations: 300,
            criterion: Criterion::Condition,
            step: 0.01,
        }
    }
}

/// The excitation's limits for the configured arm: each joint's range less
/// a margin of 0.1 rad (0.02 m prismatic; ±π about the start for a
/// continuous joint), 0.8 × `safety.velocity_limit` (and the URDF's), an
/// acceleration of 4 × that per second, and 0.8 × `saturation.tau_max` on
/// the nominal model's torque: headroom for the feedback of the loop that
/// runs it.
pub fn excitation_limits(c: &Config, arm: &Arm, start: &[f64]) -> ExcitationLimits {
    let n = arm.dof();
    let mut l = ExcitationLimits {
        q_min: vec![0.0; n],
        q_max: vec![0.0; n],
        qd_max: vec![0.0; n],
        qdd_max: vec![0.0; n],
        tau_max: vec![0.0; n],
    };
    for j in 0..n {
        let [lo, hi] = arm.limit(j);
        let margin = match arm.chain().joints[j].kind {
            JointKind::Revolute => 0.1,
            JointKind::Prismatic => 0.02,
        };
        let s = start.get(j).copied().unwrap_or(0.0);
        l.q_min[j] = if lo.is_finite() {
            lo + margin
        } else {
            s - std::f64::consts::PI
        };
        l.q_max[j] = if hi.is_finite() {
            hi - margin
        } else {
            s + std::f64::consts::PI
        };
        let v = c.safety.velocity_limit[j].min(arm.velocity_limit(j));
        l.qd_max[j] = 0.8 * v;
        l.qdd_max[j] = 4.0 * l.qd_max[j];
        l.tau_max[j] = 0.8 * c.saturation.tau_max[j].min(arm.effort(j));
    }
    l
}

/// The middle of each joint's range (0 where it has none).
pub fn middle_pose(arm: &Arm) -> Vec<f64> {
    (0..arm.dof())
        .map(|j| {
            let [lo, hi] = arm.limit(j);
            if lo.is_finite() && hi.is_finite() {
                0.5 * (lo + hi)
            } else {
                0.0
            }
        })
        .collect()
}

/// A designed excitation, written.
#[derive(Clone, Debug)]
pub struct ExciteOutcome {
    /// The design.
    pub excitation: Excitation,
    /// The trajectory CSV.
    pub csv: PathBuf,
    /// The figure (PNG; the SVG beside it).
    pub figure: PathBuf,
    /// The length written [s] (whole periods).
    pub duration: f64,
}

/// Designs the excitation of the configured arm and writes it to `out`
/// (the CSV) and the figure beside it (`<stem>.png`, `.svg`).
pub fn excite(
    c: &Config,
    arm: &Arm,
    request: &ExciteRequest,
    out: &Path,
) -> Result<ExciteOutcome, IdentifyRunError> {
    let start = request.start.clone().unwrap_or_else(|| middle_pose(arm));
    if !(request.duration.is_finite() && request.duration > 0.0) {
        return Err(IdentifyError::Input(format!(
            "--duration {}: must be a positive number of seconds",
            request.duration
        ))
        .into());
    }
    if !(request.base_frequency.is_finite() && request.base_frequency > 0.0) {
        return Err(IdentifyError::Input(format!(
            "--base-frequency {}: must be a positive number of Hz",
            request.base_frequency
        ))
        .into());
    }
    let period = 1.0 / request.base_frequency;
    // Whole periods are written; rounding may move the length by half a
    // period, but never stretch a short request to one huge period (1e-9 Hz
    // would be 1e9 s of rows).
    if period > request.duration {
        return Err(IdentifyError::Input(format!(
            "--base-frequency {} Hz: one period ({period} s) is longer than --duration {} s: \
             give --base-frequency ≥ {} Hz or a longer --duration",
            request.base_frequency,
            request.duration,
            1.0 / request.duration
        ))
        .into());
    }
    if out.is_dir() {
        return Err(IdentifyError::Input(format!(
            "--out {}: is a directory; name the CSV file to write",
            out.display()
        ))
        .into());
    }
    let periods = (request.duration / period).round().max(1.0);
    let duration = periods * period;
    if let Some(parent) = out.parent() {
        // Each row: t and 3n numbers, at most 24 characters each.
        let rows = duration / request.step + 1.0;
        let need = rows * (24.0 * (1 + 3 * arm.dof()) as f64 + 2.0);
        if let Some(free) = crate::io::run_files::free_space(parent) {
            if need > free as f64 {
                return Err(IdentifyError::Input(format!(
                    "--duration {duration} s: its {rows:.0} rows need up to {:.1} GB, and {} has \
                     {:.1} GB free",
                    need / 1e9,
                    parent.display(),
                    free as f64 / 1e9
                ))
                .into());
            }
        }
    }
    if !(request.step.is_finite() && request.step > 0.0)
        || duration / request.step > crate::config::MAX_SAMPLES
    {
        return Err(IdentifyError::Input(format!(
            "--duration {duration} s at a step of {} s: more than the {:e} rows a reference may have",
            request.step,
            crate::config::MAX_SAMPLES
        ))
        .into());
    }
    let limits = excitation_limits(c, arm, &start);
    let req = ExcitationRequest {
        base_frequency: request.base_frequency,
        harmonics: request.harmonics,
        start,
        limits,
        seed: request.seed,
        evaluations: request.evaluations,
        criterion: request.criterion,
        friction: FrictionTerms::default(),
    };
    let excitation = design(arm.chain(), &req)?;
    write_trajectory_csv(out, &excitation.trajectory, duration, request.step)?;
    let figure = out.with_extension("png");
    let tr = &excitation.trajectory;
    let n = tr.dof();
    let samples = 500;
    let (mut q, mut qd, mut qdd) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    let mut qs = vec![Vec::with_capacity(samples + 1); n];
    let mut qds = vec![Vec::with_capacity(samples + 1); n];
    let mut t = Vec::with_capacity(samples + 1);
    for k in 0..=samples {
        let time = tr.period() * k as f64 / samples as f64;
        tr.eval(time, &mut q, &mut qd, &mut qdd);
        t.push(time);
        for j in 0..n {
            qs[j].push(q[j]);
            qds[j].push(qd[j]);
        }
    }
    crate::plot::identify_plots::excitation(&figure, &t, &qs, &qds).map_err(output)?;
    Ok(ExciteOutcome {
        excitation,
        csv: out.to_path_buf(),
        figure,
        duration,
    })
}

/// What `puma-mpc identify fit` is asked.
#[derive(Clone, Debug, Default)]
pub struct FitRequest {
    /// Run directories to fit.
    pub runs: Vec<PathBuf>,
    /// Run directories to validate on.
    pub validate: Vec<PathBuf>,
    /// `--robot`, `--tip` (else the first run's `config.toml` arm, else
    /// the PUMA 560).
    pub robot: Overrides,
    /// `--consistent`: report the physically consistent estimate as the
    /// estimate (the unconstrained one beside it).
    pub consistent: bool,
    /// `--friction` (default viscous, coulomb).
    pub friction: Option<FrictionTerms>,
    /// `--cutoff` [Hz] (default 5).
    pub cutoff: Option<f64>,
    /// `--out`.
    pub out: PathBuf,
}

/// A fit, written.
#[derive(Clone, Debug)]
pub struct FitOutcome {
    /// The unconstrained fit.
    pub fit: Fit,
    /// The consistent estimate.
    pub consistent: Consistent,
    /// The identified arm.
    pub chain: KinematicChain,
    /// `report.json`'s content.
    pub report: serde_json::Value,
    /// The output directory.
    pub dir: PathBuf,
}

/// The arm a run directory was recorded on: its `config.toml`'s `[robot]`
/// table, when it has one that loads.
fn run_arm(dir: &Path) -> Option<Result<Arm, ConfigError>> {
    let path = dir.join("config.toml");
    if !path.exists() {
        return None;
    }
    Some(config::load(&path).and_then(|c| config::robot(&c, &path.display().to_string())))
}

/// The nominal arm of a fit: `--robot`/`--tip`, else the first run's own.
fn nominal_arm(request: &FitRequest) -> Result<Arm, IdentifyRunError> {
    if request.robot.robot.is_some() || request.robot.tip.is_some() {
        let (_, arm, _) = arm_config(&[], &request.robot)?;
        return Ok(arm);
    }
    match request.runs.first().and_then(|d| run_arm(d)) {
        Some(arm) => Ok(arm?),
        None => Ok(Arm::puma560()),
    }
}

/// Reads a run and refuses one recorded on another arm (by its
/// `config.toml`: another name or joint count).
fn read_checked(dir: &Path, arm: &Arm) -> Result<RunData, IdentifyRunError> {
    if let Some(Ok(other)) = run_arm(dir) {
        if other.dof() != arm.dof() || other.name() != arm.name() {
            return Err(IdentifyError::Input(format!(
                "{}: a run of the arm {} ({} joints, by its config.toml), but the arm identified \
                 is {} ({} joints): give --robot, or runs of this arm",
                dir.display(),
                other.name(),
                other.dof(),
                arm.name(),
                arm.dof()
            ))
            .into());
        }
    }
    Ok(read_run(dir, arm.dof())?)
}

fn floats(v: &[f64]) -> String {
    let parts: Vec<String> = v.iter().map(|x| format!("{}", x + 0.0)).collect();
    format!("[{}]", parts.join(", "))
}

/// Writes `identified.urdf` (the chain's geometry, limits and consistent
/// inertials) and `identified.toml` (a `[robot]` table naming it, with its
/// SHA-256 and the identified armature and friction per joint) into
/// `dir`; `shown` is `dir` as the user named it (the table names the URDF
/// by it, relative to the working directory as every configuration path).
pub fn write_model(
    dir: &Path,
    shown: &Path,
    chain: &KinematicChain,
    comment: &str,
) -> Result<(PathBuf, PathBuf), IdentifyRunError> {
    let urdf = chain_to_urdf(chain, comment);
    let urdf_path = dir.join("identified.urdf");
    write_atomically(&urdf_path, |w| w.write_all(urdf.as_bytes())).map_err(output)?;
    let hash = config::sha256_hex(urdf.as_bytes());
    let named = shown.join("identified.urdf").display().to_string();
    let j = &chain.joints;
    let col =
        |f: &dyn Fn(&crate::robot::ChainJoint) -> f64| floats(&j.iter().map(f).collect::<Vec<_>>());
    let mut text = String::new();
    for line in comment.lines() {
        text.push_str(&format!("# {line}\n"));
    }
    text.push_str(
        "# Layer it over a tuning: --config experiments/robust.toml --config THIS_FILE\n",
    );
    text.push_str("[robot]\n");
    text.push_str(&format!("urdf = {}\n", toml::Value::String(named.clone())));
    text.push_str(&format!("urdf_sha256 = \"{hash}\"\n"));
    text.push_str(&format!("armature = {}\n", col(&|j| j.armature)));
    text.push_str(&format!("viscous = {}\n", col(&|j| j.viscous)));
    text.push_str(&format!("coulomb_pos = {}\n", col(&|j| j.coulomb_pos)));
    text.push_str(&format!("coulomb_neg = {}\n", col(&|j| j.coulomb_neg)));
    let toml_path = dir.join("identified.toml");
    // Check before writing that the table loads as the chain written.
    let parsed = config::parse(&text, &toml_path.display().to_string())?;
    let _ = parsed;
    write_atomically(&toml_path, |w| w.write_all(text.as_bytes())).map_err(output)?;
    Ok((toml_path, urdf_path))
}

/// Identifies the arm from `request.runs`, validates on
/// `request.validate`, and writes `identified.toml`, `identified.urdf`,
/// `parameters.csv`, `report.json` and (with validation runs)
/// `validation.png`/`.svg` into `request.out`, which must not hold a model
/// already.
pub fn identify_fit(request: &FitRequest) -> Result<FitOutcome, IdentifyRunError> {
    if request.runs.is_empty() {
        return Err(IdentifyError::Input("no run directory to identify from".into()).into());
    }
    let arm = nominal_arm(request)?;
    let opts = FitOptions {
        friction: request.friction.unwrap_or_default(),
        cutoff: request.cutoff.unwrap_or(FitOptions::default().cutoff),
        ..FitOptions::default()
    };
    if !(opts.cutoff.is_finite() && opts.cutoff > 0.0) {
        return Err(IdentifyError::Input(format!(
            "--cutoff {}: must be a positive number of Hz",
            opts.cutoff
        ))
        .into());
    }
    refuse_file_as_out(&request.out)?;
    let target = request.out.join("identified.toml");
    if target.exists() {
        return Err(IdentifyError::Input(format!(
            "{} exists: --out already holds an identified model (choose another directory)",
            target.display()
        ))
        .into());
    }
    // Validating on a fitted run measures the fit, not the model: the
    // report would call in-sample residuals a validation.
    for v in &request.validate {
        let same = |d: &PathBuf| match (d.canonicalize(), v.canonicalize()) {
            (Ok(a), Ok(b)) => a == b,
            _ => d == v,
        };
        if request.runs.iter().any(same) {
            return Err(IdentifyError::Input(format!(
                "--validate {}: is also a run fitted: validate on a run the fit has not seen \
                 (a second `puma-mpc excite --seed N`)",
                v.display()
            ))
            .into());
        }
    }
    let runs = request
        .runs
        .iter()
        .map(|d| read_checked(d, &arm))
        .collect::<Result<Vec<_>, _>>()?;
    let validate = request
        .validate
        .iter()
        .map(|d| read_checked(d, &arm))
        .collect::<Result<Vec<_>, _>>()?;
    let f = fit(arm.chain(), &runs, &validate, &opts)?;
    let nominal_standard = f.regressor.standard_parameters(arm.chain());
    let cons = consistent_estimate(
        &f.regressor,
        &f.base,
        &f.estimate.values,
        &f.estimate.sqrt_information,
        &nominal_standard,
    );
    let mut chain = f.regressor.chain_with_parameters(&cons.standard);
    chain.name = arm.name().to_string();
    chain
        .validate()
        .map_err(|e| IdentifyError::Input(format!("the consistent estimate: {e}")))?;
    std::fs::create_dir_all(&request.out)
        .map_err(|e| output(format!("{}: cannot create: {e}", request.out.display())))?;
    // Validation of the consistent model on the same runs.
    let validation_consistent = validation_of(&f, &cons.base, &validate, &opts)?;
    let mut report = report_json(&f, &runs, &validate);
    report["consistent"] = json!({
        "chi2_from_unconstrained": cons.chi2,
        "pseudo_inertia_min_eigenvalue": cons.min_eigenvalues,
        "iterations": cons.iterations,
        "validation": validation_consistent.as_ref().map(|(t, e)| json!({
            "rms_torque": t,
            "rms_error": e,
            "relative_error": e.iter().zip(t).map(|(e, t)| if *t > 0.0 { e / t } else { 0.0 })
                .collect::<Vec<_>>(),
        })),
    });
    report["estimate"] = json!(if request.consistent {
        "consistent"
    } else {
        "unconstrained"
    });
    report["model"] = json!({
        "inertials": "consistent",
        "files": ["identified.toml", "identified.urdf"],
    });
    write_parameters(
        &request.out.join("parameters.csv"),
        &f,
        &cons,
        request.consistent,
    )?;
    let report_text = serde_json::to_string_pretty(&report).map_err(output)?;
    write_atomically(&request.out.join("report.json"), |w| {
        w.write_all(report_text.as_bytes())?;
        w.write_all(b"\n")
    })
    .map_err(output)?;
    if let Some(v) = &f.validation {
        let n = arm.dof();
        let rows = v.measured.len() / n;
        let t: Vec<f64> = (0..rows).map(|k| k as f64 * v.spacing).collect();
        let split = |x: &[f64]| -> Vec<Vec<f64>> {
            (0..n)
                .map(|j| (0..rows).map(|k| x[k * n + j]).collect())
                .collect()
        };
        let predicted = if request.consistent {
            predict_first(&f, &cons.base, &validate, &opts)?.unwrap_or_else(|| v.predicted.clone())
        } else {
            v.predicted.clone()
        };
        crate::plot::identify_plots::validation(
            &request.out.join("validation.png"),
            &t,
            &split(&v.measured),
            &split(&predicted),
            if request.consistent {
                "consistent model"
            } else {
                "identified model"
            },
        )
        .map_err(output)?;
    }
    let comment = format!(
        "Identified by puma-mpc identify fit from {} (rank {}, condition number {:.4}); the \
         inertials are the physically consistent estimate.",
        request
            .runs
            .iter()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>()
            .join(", "),
        f.base.rank(),
        f.estimate.condition
    );
    write_model(&request.out, &request.out, &chain, &comment)?;
    Ok(FitOutcome {
        fit: f,
        consistent: cons,
        chain,
        report,
        dir: request.out.clone(),
    })
}

/// RMS torque and RMS error per joint.
type RmsPair = (Vec<f64>, Vec<f64>);

/// Pooled (RMS torque, RMS error) per joint of base parameters `base` on
/// the validation runs, or None without any.
fn validation_of(
    f: &Fit,
    base: &[f64],
    validate: &[RunData],
    opts: &FitOptions,
) -> Result<Option<RmsPair>, IdentifyRunError> {
    if validate.is_empty() {
        return Ok(None);
    }
    let n = f.regressor.dof();
    let (mut t2, mut e2) = (vec![0.0; n], vec![0.0; n]);
    for run in validate {
        let obs = observe(f, run, opts)?;
        let (t, e) = obs.rms_torque_and_error(base);
        for j in 0..n {
            t2[j] += t[j] * t[j] / validate.len() as f64;
            e2[j] += e[j] * e[j] / validate.len() as f64;
        }
    }
    Ok(Some((
        t2.into_iter().map(f64::sqrt).collect(),
        e2.into_iter().map(f64::sqrt).collect(),
    )))
}

fn observe(
    f: &Fit,
    run: &RunData,
    opts: &FitOptions,
) -> Result<crate::identify::Observations, IdentifyRunError> {
    let processing = crate::identify::Processing::new(opts.cutoff, run.rate);
    Ok(crate::identify::Observations::from_measurements(
        &f.regressor,
        &f.base,
        run.rate,
        &run.q,
        &run.tau,
        &processing,
    )?)
}

fn predict_first(
    f: &Fit,
    base: &[f64],
    validate: &[RunData],
    opts: &FitOptions,
) -> Result<Option<Vec<f64>>, IdentifyRunError> {
    match validate.first() {
        None => Ok(None),
        Some(run) => Ok(Some(observe(f, run, opts)?.predict(base))),
    }
}

/// `parameters.csv`: `name,estimate,sigma,sigma_percent,nominal`, then
/// the other estimate beside (`consistent` or `unconstrained`).
fn write_parameters(
    path: &Path,
    f: &Fit,
    cons: &Consistent,
    consistent: bool,
) -> Result<(), IdentifyRunError> {
    let e = &f.estimate;
    let pct = e.sigma_percent();
    let other = if consistent {
        "unconstrained"
    } else {
        "consistent"
    };
    write_atomically(path, |w| {
        writeln!(w, "name,estimate,sigma,sigma_percent,nominal,{other}")?;
        for (k, name) in e.names.iter().enumerate() {
            let (est, beside) = if consistent {
                (cons.base[k], e.values[k])
            } else {
                (e.values[k], cons.base[k])
            };
            let pct = if consistent {
                if est == 0.0 {
                    f64::INFINITY
                } else {
                    100.0 * e.sigma[k] / est.abs()
                }
            } else {
                pct[k]
            };
            writeln!(
                w,
                "\"{name}\",{est},{},{pct},{},{beside}",
                e.sigma[k], f.nominal[k]
            )?;
        }
        Ok(())
    })
    .map_err(output)
}

/// What `puma-mpc identify run` is asked.
#[derive(Clone, Debug)]
pub struct IdentifyRunRequest {
    /// `--robot URL` (`udp://HOST:PORT` or `sim://`).
    pub url: String,
    /// `--config` files (layered).
    pub config_files: Vec<PathBuf>,
    /// `--arm`, `--tip`.
    pub robot: Overrides,
    /// The excitation (its seed; the validation's is seed + 1).
    pub excite: ExciteRequest,
    /// The fit's options.
    pub consistent: bool,
    /// `--friction`.
    pub friction: Option<FrictionTerms>,
    /// `--cutoff`.
    pub cutoff: Option<f64>,
    /// `--out`.
    pub out: PathBuf,
}

/// The steps of `identify run`, as they are reported.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Step {
    /// Designing the excitation and the validation trajectory.
    Design,
    /// Running the excitation under joint-pd.
    Excite,
    /// Running the validation trajectory under joint-pd.
    Validate,
    /// Fitting and writing the model.
    Fit,
}

/// Runs the whole procedure against the robot: two excitations designed
/// (`excite.csv`, `validate.csv`), each run under `joint-pd` by `run-hw`
/// (`excite-run/`, `validate-run/`), the fit of the first validated on the
/// second, and the model written into `out`. `progress` hears of each step
/// as it starts.
pub fn identify_run(
    request: &IdentifyRunRequest,
    progress: &mut dyn FnMut(Step, &str),
) -> Result<FitOutcome, IdentifyRunError> {
    let (c, arm, _) = arm_config(&request.config_files, &request.robot)?;
    refuse_file_as_out(&request.out)?;
    if request.out.join("identified.toml").exists() {
        return Err(IdentifyError::Input(format!(
            "{} exists: --out already holds an identified model (choose another directory)",
            request.out.join("identified.toml").display()
        ))
        .into());
    }
    // The runs' directories are refused later; checked here too, so that
    // nothing (excite.csv, validate.csv) is rewritten beside old runs first.
    for name in ["excite-run", "validate-run"] {
        let dir = request.out.join(name);
        if dir.exists() {
            return Err(IdentifyError::Input(format!(
                "{}: already exists: --out holds an earlier identify run (choose another directory)",
                dir.display()
            ))
            .into());
        }
    }
    std::fs::create_dir_all(&request.out)
        .map_err(|e| output(format!("{}: cannot create: {e}", request.out.display())))?;
    progress(
        Step::Design,
        "designing the excitation and validation trajectories",
    );
    let excite_csv = request.out.join("excite.csv");
    let validate_csv = request.out.join("validate.csv");
    let first = excite(&c, &arm, &request.excite, &excite_csv)?;
    let second_request = ExciteRequest {
        seed: request.excite.seed.wrapping_add(1),
        ..request.excite.clone()
    };
    let second = excite(&c, &arm, &second_request, &validate_csv)?;
    let runs = [
        (Step::Excite, &excite_csv, "excite-run", &first),
        (Step::Validate, &validate_csv, "validate-run", &second),
    ];
    let mut dirs = Vec::new();
    for (step, csv, name, design) in runs {
        let dir = request.out.join(name);
        progress(
            step,
            &format!(
                "running {} under joint-pd on {} ({:.1} s, condition number {:.4})",
                csv.display(),
                request.url,
                design.duration,
                design.excitation.condition
            ),
        );
        let run = RunHwRequest {
            robot: request.url.clone(),
            config_files: request.config_files.clone(),
            overrides: Overrides {
                reference_file: Some(csv.display().to_string()),
                outer: Some(OuterKind::JointPd),
                robot: request.robot.robot.clone(),
                tip: request.robot.tip.clone(),
                ..Overrides::default()
            },
            out: Some(dir.clone()),
            rt: false,
            protocol: None,
            animate: false,
            stop_button_held: false,
        };
        let outcome = run_hw(&run).map_err(|e| IdentifyRunError::Run(e.to_string()))?;
        if outcome.end != crate::hw::realtime::LoopEnd::Completed {
            return Err(IdentifyRunError::Run(format!(
                "the run in {} ended early ({}): the model cannot be fitted from it",
                outcome.dir.display(),
                outcome.end.describe()
            )));
        }
        dirs.push(outcome.dir);
    }
    progress(Step::Fit, "fitting the model and validating it");
    identify_fit(&FitRequest {
        runs: vec![dirs[0].clone()],
        validate: vec![dirs[1].clone()],
        robot: request.robot.clone(),
        consistent: request.consistent,
        friction: request.friction,
        cutoff: request.cutoff,
        out: request.out.clone(),
    })
}

/// The one-line summary of a fit, per joint: the validation error in % of
/// the RMS torque.
pub fn fit_summary(o: &FitOutcome) -> String {
    let mut s = format!(
        "identified {}: {} base parameters of {} (condition number {:.4}), model in {}\n",
        o.chain.name,
        o.fit.base.rank(),
        o.fit.base.standard_count(),
        o.fit.estimate.condition,
        o.dir.join("identified.toml").display()
    );
    // The estimate the model carries (`--consistent` picks the other one):
    // its validation is the one to print.
    let consistent = o.report["estimate"] == "consistent";
    let consistent_errors: Option<Vec<f64>> = o.report["consistent"]["validation"]
        ["relative_error"]
        .as_array()
        .map(|a| a.iter().filter_map(|v| v.as_f64()).collect());
    let relative: Option<Vec<f64>> = match (consistent, consistent_errors) {
        (true, Some(e)) => Some(e),
        _ => o.fit.validation.as_ref().map(|v| {
            v.rms_error
                .iter()
                .zip(&v.rms_torque)
                .map(|(e, t)| if *t > 0.0 { e / t } else { 0.0 })
                .collect()
        }),
    };
    if let Some(rel) = relative {
        s.push_str(&format!(
            "validation torque error ({} estimate), % of each joint's RMS torque:",
            if consistent {
                "consistent"
            } else {
                "unconstrained"
            }
        ));
        for r in rel {
            s.push_str(&format!(" {:.3}", 100.0 * r));
        }
        s.push('\n');
    }
    let poorly = o.report["poorly_identified"]
        .as_array()
        .map_or(0, |a| a.len());
    if poorly > 0 {
        s.push_str(&format!(
            "{poorly} base parameters have σ > 10 % of their value in the unconstrained \
             estimate (report.json names them)\n"
        ));
    }
    s
}
