//! `puma-mpc bench-qp`: arguments and glue for
//! `experiments::bench_qp::run_bench_qp`, with a progress bar on stderr.

use std::io::IsTerminal;
use std::path::PathBuf;

use clap::Args;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use puma_mpc::experiments::bench_qp::{
    run_bench_qp, BenchFlags, BenchPlan, BenchRequest, ReplaySettings,
};

use crate::CliError;

#[derive(Args)]
pub struct BenchQpArgs {
    /// Sample periods h [s], comma-separated [default: 0.01,0.001].
    #[arg(long, value_name = "LIST", allow_hyphen_values = true)]
    h: Option<String>,
    /// Prediction horizons p [samples], comma-separated
    /// [default: 10,50,150,500,1500].
    #[arg(long, value_name = "LIST", allow_hyphen_values = true)]
    p: Option<String>,
    /// Control horizons m [moves], comma-separated [default: 6].
    #[arg(long, value_name = "LIST", allow_hyphen_values = true)]
    m: Option<String>,
    /// Set p = SECONDS / h for each h instead of a p list.
    #[arg(long, value_name = "SECONDS", allow_hyphen_values = true)]
    lookahead: Option<String>,
    /// QP solvers, comma-separated [default: active-set,clarabel; osqp when named].
    #[arg(long, value_name = "LIST")]
    solver: Option<String>,
    /// Reference trajectory of the closed loop.
    #[arg(long = "ref", value_name = "FILE", default_value = "data/steps.csv")]
    reference: PathBuf,
    /// Closed-loop configuration (TOML); h, p, m are set per case
    /// [default: experiments/paper.toml]. Repeatable: later files override
    /// earlier ones field by field.
    #[arg(long, value_name = "FILE")]
    config: Vec<PathBuf>,
    /// At most this many replayed samples per case [default: 200].
    #[arg(long, value_name = "N", allow_hyphen_values = true)]
    steps: Option<String>,
    /// Time left for the rest of the loop (estimator, computed torque, I/O)
    /// [µs]: a solver meets h when its loop-like worst case is under
    /// h minus this [default: 200, run-hw's p99 compute time here].
    #[arg(long = "budget-us", value_name = "US", allow_hyphen_values = true)]
    budget_us: Option<String>,
    /// Also time the active-set solver on the dense QP that --export
    /// writes (Ω as one unstructured block, the whole ω formed before the
    /// timer starts): the figure to compare an external solver on the
    /// export with (row `active-set-dense`).
    #[arg(long)]
    dense: bool,
    /// Results directory (never overwritten) [default: runs/bench-qp-<UTC time>].
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Also write every case's QPs as NumPy files under DIR.
    #[arg(long, value_name = "DIR")]
    export: Option<PathBuf>,
    #[command(flatten)]
    robot: crate::RobotArgs,
}

pub fn run(args: BenchQpArgs) -> Result<(), CliError> {
    let flags = BenchFlags {
        h: args.h,
        p: args.p,
        m: args.m,
        lookahead: args.lookahead,
        solver: args.solver,
        steps: args.steps,
        budget_us: args.budget_us,
        dense: args.dense,
    };
    let plan = BenchPlan::from_flags(&flags).map_err(|e| CliError::User(e.into()))?;
    let request = BenchRequest {
        plan,
        reference: args.reference,
        config: if args.config.is_empty() {
            vec![PathBuf::from("experiments/paper.toml")]
        } else {
            args.config
        },
        out: args.out,
        export: args.export,
        command_line: std::env::args().collect(),
        replay: ReplaySettings::default(),
        robot: puma_mpc::config::Overrides {
            robot: args.robot.robot,
            tip: args.robot.tip,
            ..Default::default()
        },
    };
    let bar = if std::io::stderr().is_terminal() {
        ProgressBar::with_draw_target(Some(1), ProgressDrawTarget::stderr())
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {percent:>3}%  ETA {eta}  {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let result = run_bench_qp(&request, &mut |p| {
        bar.set_length(p.total.max(1));
        bar.set_position(p.done);
        bar.set_message(p.message.clone());
    });
    bar.finish_and_clear();
    let outcome = result.map_err(|e| {
        if e.is_user_error() {
            CliError::User(e.into())
        } else {
            CliError::Internal(e.into())
        }
    })?;
    print!("{}", outcome.table);
    println!("results: {}", outcome.dir.display());
    if let Some(dir) = &outcome.export {
        println!("QPs: {}", dir.display());
    }
    Ok(())
}
