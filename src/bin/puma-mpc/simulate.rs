//! `puma-mpc simulate`: arguments and glue for `experiments::simulate::simulate`.

use std::io::IsTerminal;
use std::path::PathBuf;

use anyhow::anyhow;
use clap::Args;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use puma_mpc::config::{parse_joint_vector, OuterKind, Overrides};
use puma_mpc::experiments::simulate::{
    scenarios_table, simulate, simulate_scenarios, summary_table, SimulateRequest,
};
use puma_mpc::plot::animate::{animate_run, AnimateOptions};
use puma_mpc::qp::SolverKind;

use crate::CliError;
use puma_mpc::experiments::simulate::SimulateError;

#[derive(Args)]
pub struct SimulateArgs {
    /// Reference CSV: setpoints `t,q1..q6` (filtered) or a trajectory
    /// `t,q1..q6,qd1..qd6,qdd1..qdd6` [default: the config's
    /// reference.file, data/steps.csv].
    #[arg(long = "ref", value_name = "FILE")]
    reference: Option<PathBuf>,
    /// A reference column that is none of t, q1..qn, qd1..qdn, qdd1..qdn:
    /// `error` (refuse the file, naming it) or `ignore` [default: the
    /// config's reference.extra_columns, error].
    #[arg(long, value_name = "error|ignore")]
    ref_extra_columns: Option<puma_mpc::reference::ExtraColumns>,
    /// Configuration TOML (e.g. experiments/paper.toml or a run's
    /// config.toml) [default: the documented defaults]. Repeatable: later
    /// files override earlier ones field by field (`--config
    /// experiments/robust.toml --config DIR/identified.toml`).
    #[arg(long, value_name = "FILE")]
    config: Vec<PathBuf>,
    /// Run directory [default: runs/<UTC timestamp>].
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Replace an existing run directory.
    #[arg(long)]
    force: bool,
    /// Simulated time [s] [default: the reference's last time + 2 s].
    #[arg(long, value_name = "S", allow_hyphen_values = true)]
    duration: Option<f64>,
    /// Sample period h [s].
    #[arg(long, value_name = "S", allow_hyphen_values = true)]
    h: Option<f64>,
    /// Prediction horizon p.
    #[arg(long)]
    p: Option<usize>,
    /// Control horizon m.
    #[arg(long)]
    m: Option<usize>,
    /// Move weights: one number, or one per joint, comma-separated.
    #[arg(long, value_parser = parse_joint_vector, allow_hyphen_values = true)]
    uwt: Option<puma_mpc::robot::JointVector>,
    /// Output weights: one number, or one per joint, comma-separated.
    #[arg(long, value_parser = parse_joint_vector, allow_hyphen_values = true)]
    ywt: Option<puma_mpc::robot::JointVector>,
    /// QP solver: active-set, clarabel, osqp.
    #[arg(long)]
    solver: Option<SolverKind>,
    /// Outer loop: mpc, pd, pid, lqr, none.
    #[arg(long)]
    outer: Option<OuterKind>,
    /// Scenario file (e.g. experiments/scenarios/lab.toml): run the
    /// configuration on every scenario, one run directory each under --out,
    /// plus scenarios.csv and scenarios.png.
    #[arg(long, value_name = "FILE")]
    scenarios: Option<PathBuf>,
    /// Scenarios run at once with --scenarios [default: one per core].
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..=1024))]
    jobs: Option<u64>,
    /// Also write animation.gif into the run directory (each scenario's,
    /// with --scenarios): `puma-mpc animate`'s defaults.
    #[arg(long)]
    animate: bool,
    #[command(flatten)]
    robot: crate::RobotArgs,
}

pub fn run(args: SimulateArgs) -> Result<(), CliError> {
    let request = SimulateRequest {
        config_files: args.config,
        overrides: Overrides {
            reference_file: args.reference.map(|p| p.display().to_string()),
            duration: args.duration,
            h: args.h,
            p: args.p,
            m: args.m,
            uwt: args.uwt,
            ywt: args.ywt,
            solver: args.solver,
            outer: args.outer,
            robot: args.robot.robot,
            tip: args.robot.tip,
            ref_extra_columns: args.ref_extra_columns,
        },
        out: args.out,
        force: args.force,
    };
    // A stop signal ends the run with its temporary directory removed
    // (rather than killing the process and leaving it behind).
    puma_mpc::signals::install_stop_signals()
        .map_err(|e| CliError::Internal(anyhow!("installing signal handlers: {e}")))?;
    if let Some(file) = &args.scenarios {
        return match simulate_scenarios(&request, file, args.jobs.map(|j| j as usize)) {
            Ok(outcome) => {
                for w in &outcome.warnings {
                    eprintln!("warning: {w}");
                }
                print!("{}", scenarios_table(&outcome));
                if args.animate {
                    for run in &outcome.runs {
                        animate(&outcome.dir.join(&run.name))?;
                    }
                }
                Ok(())
            }
            Err(e) => Err(cli_error(e)),
        };
    }
    if args.jobs.is_some() {
        return Err(CliError::User(anyhow!("--jobs needs --scenarios")));
    }
    // A progress bar for runs that take more than a second, only on a
    // terminal.
    let bar = ProgressBar::with_draw_target(None, ProgressDrawTarget::hidden());
    let show = std::io::stderr().is_terminal();
    let started = std::time::Instant::now();
    let mut progress = |k: usize, n: usize| {
        if show && bar.is_hidden() && started.elapsed().as_secs_f64() > 1.0 {
            bar.set_length(n as u64);
            bar.set_style(
                ProgressStyle::with_template("{bar:40} {pos}/{len} samples, eta {eta}")
                    .unwrap_or_else(|_| ProgressStyle::default_bar()),
            );
            bar.set_draw_target(ProgressDrawTarget::stderr());
        }
        if k % 64 == 0 || k + 1 == n {
            bar.set_position(k as u64 + 1);
        }
    };
    let outcome = simulate(&request, &mut progress);
    bar.finish_and_clear();
    match outcome {
        Ok(outcome) => {
            for w in outcome.config.warnings() {
                eprintln!("warning: {w}");
            }
            print!("{}", summary_table(&outcome));
            if args.animate {
                animate(&outcome.dir)?;
            }
            match (outcome.end.diverged_at, outcome.end.cause) {
                // The files are written (summary.json's `end` says so); the
                // exit says the run did not do what was asked.
                (Some(t), cause) => Err(CliError::Internal(anyhow!(
                    "the run did not complete: the loop diverged at t = {t} s ({}), after {} of {} samples; its files are in {}",
                    cause.map_or_else(|| "no cause recorded".to_string(), |c| c.to_string()),
                    outcome.end.samples,
                    outcome.config.n_samples(),
                    outcome.dir.display()
                ))),
                (None, _) => Ok(()),
            }
        }
        Err(e) => Err(cli_error(e)),
    }
}

/// The exit of a failed simulate: 128 + the signal for a stop signal
/// (after the temporary directory is gone), else 2 or 1.
fn cli_error(e: SimulateError) -> CliError {
    if let SimulateError::Interrupted(sig) = e {
        eprintln!("error: {e}");
        std::process::exit(puma_mpc::signals::signal_exit_code(sig));
    }
    if e.is_user_error() {
        CliError::User(anyhow!(e))
    } else {
        CliError::Internal(anyhow!(e))
    }
}

/// `--animate`: the run's animation.gif, with `animate`'s defaults.
fn animate(dir: &std::path::Path) -> Result<(), CliError> {
    match animate_run(dir, None, &AnimateOptions::default()) {
        Ok(done) => {
            println!("animation in {}", done.path.display());
            Ok(())
        }
        Err(e) if e.is_user_error() => Err(CliError::User(anyhow!(e))),
        Err(e) => Err(CliError::Internal(anyhow!(e))),
    }
}
