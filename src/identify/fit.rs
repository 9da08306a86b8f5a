//! Identification from run directories: reading the measured angles and
//! applied torques of `simulate` and `run-hw` runs (`trajectory.csv`, see
//! [`crate::io::run_files`]), the fit over several runs with validation on
//! others, and its `parameters.csv` and `report.json`.

use std::io::Write;
use std::path::Path;

use serde_json::json;

use super::base::BaseParameters;
use super::estimate::{weighted_least_squares, Estimate, Observations, Processing};
use super::regressor::{FrictionTerms, Regressor};
use super::IdentifyError;
use crate::io::{read_numeric_table, run_files::trajectory_columns, write_atomically, TableSpec};
use crate::robot::KinematicChain;

/// One run's measurements: angles and torques at a uniform rate.
#[derive(Clone, Debug, PartialEq)]
pub struct RunData {
    /// Where it came from (the run directory as given).
    pub source: String,
    /// Joints.
    pub n: usize,
    /// Sample rate [Hz].
    pub rate: f64,
    /// Time of the first sample [s].
    pub t0: f64,
    /// Measured angles, samples × n row-major.
    pub q: Vec<f64>,
    /// Applied torques, samples × n row-major.
    pub tau: Vec<f64>,
    /// The columns `tau` was read from: `tau` (what the controller
    /// commanded) or `tau_J` (what the robot measured, where it reports it).
    pub torque: &'static str,
}

impl RunData {
    /// Number of samples.
    pub fn samples(&self) -> usize {
        self.q.len() / self.n.max(1)
    }
}

/// Reads `DIR/trajectory.csv` of a run of an arm of `n` joints: columns
/// `t`, `q1..qn`, and the torques: `tau_J1..tau_Jn`, the robot's measured
/// joint torques, where the run has them (a Franka's), else `tau1..taun`,
/// the commanded ones (the others are not used). Refuses, in one line
/// naming the file, a run without torques, a run of an arm with another
/// joint count, a non-finite value, a time column that is not uniformly
/// sampled, and a `run-hw` run whose `timing.csv` shows lost States.
pub fn read_run(dir: &Path, n: usize) -> Result<RunData, IdentifyError> {
    let path = dir.join("trajectory.csv");
    let file = path.display().to_string();
    let input = |e: crate::io::InputError| IdentifyError::Input(e.to_string());
    let q_names: Vec<String> = (1..=n).map(|j| format!("q{j}")).collect();
    let commanded: Vec<String> = (1..=n).map(|j| format!("tau{j}")).collect();
    let measured = crate::io::run_files::measured_torque_columns(n);
    // The header alone first: a missing τ or another arm's columns are said
    // as such, not as a missing column.
    let header = std::fs::read_to_string(&path)
        .map_err(|e| IdentifyError::Input(format!("{file}: cannot read: {e}")))?;
    let header = header.lines().next().unwrap_or("");
    let cols: Vec<&str> = header.split(',').map(str::trim).collect();
    let joints_in_file = (1..)
        .take_while(|j| cols.contains(&format!("q{j}").as_str()))
        .count();
    if joints_in_file != n {
        return Err(IdentifyError::Input(format!(
            "{file}: a run of an arm of {joints_in_file} joints, but the arm identified has {n}"
        )));
    }
    if !cols.contains(&"tau1") {
        return Err(IdentifyError::Input(format!(
            "{file}: no applied torques (columns tau1..tau{n}): identification needs a run of \
             `simulate` or `run-hw`"
        )));
    }
    // The controller's τ is what it asked for, before the robot's own rate
    // limiter and clamp; a robot that measures its joint torques says what
    // it applied, and that is what moved the arm.
    let (torque, tau_names) = if measured.iter().all(|c| cols.contains(&c.as_str())) {
        ("tau_J", measured.clone())
    } else {
        ("tau", commanded.clone())
    };
    let known: Vec<String> = trajectory_columns(n)
        .into_iter()
        .chain(measured)
        .filter(|c| c != "t" && !q_names.contains(c) && !tau_names.contains(c))
        .collect();
    let spec = TableSpec::new()
        .required(
            std::iter::once("t".to_string())
                .chain(q_names.clone())
                .chain(tau_names.clone()),
        )
        .ignored(known);
    let table = read_numeric_table(&path, &spec).map_err(input)?;
    let rows = table.n_rows();
    if rows < 3 {
        return Err(IdentifyError::Input(format!(
            "{file}: {rows} samples are too few to identify from"
        )));
    }
    let t: Vec<f64> = table.column("t").map(|c| c.collect()).unwrap_or_default();
    // The median step, not the mean: one gap or duplicate moves the mean
    // off every step, and the first row would be blamed instead of the bad one.
    let mut steps: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
    steps.sort_by(f64::total_cmp);
    let h = steps[steps.len() / 2];
    if h.is_nan() || h <= 0.0 {
        return Err(IdentifyError::Input(format!(
            "{file}: the time column does not increase"
        )));
    }
    if let Some(k) = (1..rows).find(|&k| ((t[k] - t[k - 1]) - h).abs() > 1e-6 * h) {
        return Err(IdentifyError::Input(format!(
            "{file}:{}: column `t`: not uniformly sampled (step {} s, the run's usual step is {h} s)",
            table.line(k),
            t[k] - t[k - 1]
        )));
    }
    check_no_lost_states(dir, rows)?;
    let qi: Vec<usize> = q_names
        .iter()
        .map(|c| table.column_index(c).unwrap())
        .collect();
    let ti: Vec<usize> = tau_names
        .iter()
        .map(|c| table.column_index(c).unwrap())
        .collect();
    let mut q = Vec::with_capacity(rows * n);
    let mut tau = Vec::with_capacity(rows * n);
    for r in 0..rows {
        let row = table.row(r);
        q.extend(qi.iter().map(|&i| row[i]));
        tau.extend(ti.iter().map(|&i| row[i]));
    }
    Ok(RunData {
        source: dir.display().to_string(),
        n,
        rate: 1.0 / h,
        t0: t[0],
        q,
        tau,
        torque,
    })
}

/// A `run-hw` run numbers its rows by the States answered, not by the
/// robot's clock (a lost State is not a sample: the reference waits), so
/// trajectory.csv's `t` is even where the motion was not. Its `timing.csv`
/// has the robot's `seq` per row: over the rows identified it must rise by
/// one a row. A run without `timing.csv` (`simulate`'s) is even by
/// construction.
fn check_no_lost_states(dir: &Path, rows: usize) -> Result<(), IdentifyError> {
    let path = dir.join("timing.csv");
    if !path.is_file() {
        return Ok(());
    }
    let file = path.display().to_string();
    let spec = TableSpec::new().required(["seq".to_string()]).ignored(
        crate::hw::timing::TIMING_COLUMNS
            .iter()
            .filter(|&&c| c != "seq")
            .map(|c| c.to_string()),
    );
    let table =
        read_numeric_table(&path, &spec).map_err(|e| IdentifyError::Input(e.to_string()))?;
    let seq: Vec<f64> = table.column("seq").map(|c| c.collect()).unwrap_or_default();
    // A timing.csv cut short (run-hw's `outputs.truncated`) cannot vouch
    // for the rows it lacks.
    if seq.len() < rows {
        return Err(IdentifyError::Input(format!(
            "{file}: {} rows for trajectory.csv's {rows}: truncated, so the run's lost States \
             cannot be checked; identify from a run whose records are whole",
            seq.len()
        )));
    }
    let used = rows;
    if let Some(k) = (1..used).find(|&k| seq[k] != seq[k - 1] + 1.0) {
        return Err(IdentifyError::Input(format!(
            "{file}:{}: seq {} follows {}: the robot's States between were lost, so the run is \
             not evenly sampled in the robot's time; identify from a run without lost States \
             (summary.json: hw.unanswered_periods = 0)",
            table.line(k),
            seq[k],
            seq[k - 1]
        )));
    }
    Ok(())
}

/// What a fit uses beyond the data.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FitOptions {
    /// Friction terms of the model.
    pub friction: FrictionTerms,
    /// Low-pass cut-off of the angles and of the parallel filter [Hz].
    pub cutoff: f64,
    /// The fitted runs' rows of a joint slower than this fraction of its
    /// fastest are left out ([`Processing::slow_fraction`]).
    pub slow_fraction: f64,
}

impl Default for FitOptions {
    /// Viscous and Coulomb friction, 5 Hz, rows slower than 10 % of a
    /// joint's fastest left out of the fit.
    fn default() -> Self {
        FitOptions {
            friction: FrictionTerms::default(),
            cutoff: 5.0,
            slow_fraction: 0.1,
        }
    }
}

/// A fit's validation on runs it did not use.
#[derive(Clone, Debug, PartialEq)]
pub struct Validation {
    /// RMS of the (filtered) measured torque per joint.
    pub rms_torque: Vec<f64>,
    /// RMS of predicted − measured per joint.
    pub rms_error: Vec<f64>,
    /// Measured and predicted torque, rows × n, of the first validation run
    /// (for the figure), and its sample spacing [s] after decimation.
    pub measured: Vec<f64>,
    /// Predicted torque, as `measured`.
    pub predicted: Vec<f64>,
    /// Spacing of those samples [s].
    pub spacing: f64,
}

/// The result of [`fit`].
#[derive(Clone, Debug)]
pub struct Fit {
    /// The regressor of the arm.
    pub regressor: Regressor,
    /// Its base parameters.
    pub base: BaseParameters,
    /// The estimate.
    pub estimate: Estimate,
    /// The nominal arm's base parameters (what the model had before).
    pub nominal: Vec<f64>,
    /// Validation, when validation runs were given.
    pub validation: Option<Validation>,
}

/// Identifies `chain`'s base parameters from `runs`, validated on
/// `validate`. All runs must be of the chain's joint count and have the
/// same sample rate.
pub fn fit(
    chain: &KinematicChain,
    runs: &[RunData],
    validate: &[RunData],
    opts: &FitOptions,
) -> Result<Fit, IdentifyError> {
    let Some(first) = runs.first() else {
        return Err(IdentifyError::Input(
            "no run directory to identify from".into(),
        ));
    };
    let reg = Regressor::new(chain, opts.friction);
    let base = BaseParameters::of_regressor(&reg, 40 * reg.columns() / reg.dof() + 20, 25);
    let processing = Processing::new(opts.cutoff, first.rate);
    let training = Processing {
        slow_fraction: opts.slow_fraction,
        ..processing
    };
    let observe_with = |run: &RunData, processing: &Processing| {
        if run.n != chain.dof() {
            return Err(IdentifyError::Input(format!(
                "{}: a run of {} joints, the arm has {}",
                run.source,
                run.n,
                chain.dof()
            )));
        }
        if (run.rate - first.rate).abs() > 1e-6 * first.rate {
            return Err(IdentifyError::Input(format!(
                "{}: sampled at {} Hz, the first run at {} Hz: give runs of one rate",
                run.source, run.rate, first.rate
            )));
        }
        Observations::from_measurements(&reg, &base, run.rate, &run.q, &run.tau, processing)
            .map_err(|e| match e {
                IdentifyError::Input(m) => IdentifyError::Input(format!("{}: {m}", run.source)),
                other => other,
            })
    };
    let observe = |run: &RunData| observe_with(run, &processing);
    let mut obs = Observations::empty(chain.dof(), base.rank());
    for run in runs {
        obs.append(&observe_with(run, &training)?);
    }
    let estimate = weighted_least_squares(&obs, base.names())?;
    let mut validation = None;
    for (k, run) in validate.iter().enumerate() {
        let v = observe(run)?;
        let (rms_torque, rms_error) = v.rms_torque_and_error(&estimate.values);
        let entry = validation.get_or_insert_with(|| Validation {
            rms_torque: vec![0.0; chain.dof()],
            rms_error: vec![0.0; chain.dof()],
            measured: v.torques().to_vec(),
            predicted: v.predict(&estimate.values),
            spacing: processing.decimation as f64 / run.rate,
        });
        // Pooled over the validation runs (mean square, equal weights).
        let count = (k + 1) as f64;
        for j in 0..chain.dof() {
            let pool = |old: f64, new: f64| ((old * old * k as f64 + new * new) / count).sqrt();
            entry.rms_torque[j] = pool(entry.rms_torque[j], rms_torque[j]);
            entry.rms_error[j] = pool(entry.rms_error[j], rms_error[j]);
        }
    }
    let nominal = base.from_standard(&reg.standard_parameters(chain));
    Ok(Fit {
        regressor: reg,
        base,
        estimate,
        nominal,
        validation,
    })
}

/// Writes `parameters.csv`: `name,estimate,sigma,sigma_percent,nominal`,
/// one base parameter a row (the name quoted: it holds spaces and signs).
pub fn write_parameters_csv(path: &Path, f: &Fit) -> Result<(), IdentifyError> {
    let e = &f.estimate;
    let pct = e.sigma_percent();
    write_atomically(path, |w| {
        writeln!(w, "name,estimate,sigma,sigma_percent,nominal")?;
        for (k, name) in e.names.iter().enumerate() {
            writeln!(
                w,
                "\"{name}\",{},{},{},{}",
                e.values[k], e.sigma[k], pct[k], f.nominal[k]
            )?;
        }
        Ok(())
    })
    .map_err(|e| IdentifyError::Input(e.to_string()))
}

/// The report: condition number, rank, standard parameters with no effect,
/// residual RMS per joint, and the validation.
pub fn report_json(f: &Fit, runs: &[RunData], validate: &[RunData]) -> serde_json::Value {
    let e = &f.estimate;
    let poorly: Vec<&str> = e
        .sigma_percent()
        .iter()
        .zip(&e.names)
        .filter(|(p, _)| **p > 10.0)
        .map(|(_, n)| n.as_str())
        .collect();
    json!({
        "arm": f.regressor.chain().name,
        "joints": f.regressor.dof(),
        "standard_parameters": f.base.standard_count(),
        "rank": f.base.rank(),
        "no_effect": f.base.no_effect(),
        "condition_number": e.condition,
        "rows": e.rows,
        "runs": runs.iter().map(|r| r.source.clone()).collect::<Vec<_>>(),
        "torques": runs.iter().map(|r| r.torque).collect::<Vec<_>>(),
        "residual_rms": e.residual_rms,
        "joint_sigma": e.joint_sigma,
        "poorly_identified": poorly,
        "validation": f.validation.as_ref().map(|v| json!({
            "runs": validate.iter().map(|r| r.source.clone()).collect::<Vec<_>>(),
            "rms_torque": v.rms_torque,
            "rms_error": v.rms_error,
            "relative_error": v.rms_error.iter().zip(&v.rms_torque)
                .map(|(e, t)| if *t > 0.0 { e / t } else { 0.0 }).collect::<Vec<_>>(),
        })),
    })
}
