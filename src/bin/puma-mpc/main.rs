//! The `puma-mpc` command line: parses arguments, calls one library function
//! per subcommand, and maps errors to a one-line message and an exit code.
//!
//! Exit codes: 0 success, 1 internal failure (a bug), 2 the user's input or
//! arguments (clap's own usage errors also exit with 2).

mod animate;
mod bench_qp;
mod dynamics;
mod excite;
mod identify;
mod run_hw;
mod serve_sim;
mod simulate;
mod study;
mod tune;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "puma-mpc",
    version,
    about = "Predictive computed-torque control of a PUMA 560"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Torque, inertia, gravity load or pose of the PUMA 560 along a
    /// trajectory CSV (like the Robotics Toolbox's rne/inertia/gravload/fkine).
    Dynamics(dynamics::DynamicsArgs),
    /// Predictive computed-torque control of the simulated PUMA 560 on a
    /// reference CSV: trajectory.csv, summary.json, config.toml and plots.
    Simulate(simulate::SimulateArgs),
    /// Grid search over the controller's weights and horizons by closed-loop
    /// simulation: parallel, resumable, shardable across machines.
    Tune(tune::TuneArgs),
    /// The studies of experiments/README.md (torque limits, model mismatch,
    /// offset-free tracking, sampling and horizon, noise, robustness):
    /// tables and figures.
    Study(study::StudyArgs),
    /// Which horizons and QP solvers meet the sample period, on the QP
    /// sequence of a real closed-loop run.
    BenchQp(bench_qp::BenchQpArgs),
    /// A virtual PUMA 560 behind the UDP robot protocol (docs/protocol.md),
    /// paced by the wall clock: the partner for run-hw dry runs and tests.
    ServeSim(serve_sim::ServeSimArgs),
    /// The controller of simulate driving a robot in real time over UDP
    /// (docs/protocol.md): the outputs of simulate plus timing.csv.
    RunHw(run_hw::RunHwArgs),
    /// An animated GIF of a run directory: the arm in 3D with its reference,
    /// the tool's trail, and a strip chart of the errors.
    Animate(animate::AnimateArgs),
    /// An excitation trajectory for identification: periodic Fourier series
    /// optimised for the base regressor's condition number within the
    /// arm's limits, as a trajectory CSV for --ref, with its figure.
    Excite(excite::ExciteArgs),
    /// Identify the arm's base parameters, armature and friction from its
    /// own runs (fit), or run the whole experiment on a robot (run); writes
    /// identified.toml for every subcommand's --config.
    Identify(identify::IdentifyArgs),
}

/// The arm, on every subcommand: `--robot puma560|FILE.urdf`, `--tip LINK`
/// (the config's `[robot]` table; see `docs` in README "Any arm").
#[derive(clap::Args, Clone, Debug, Default)]
pub struct RobotArgs {
    /// The arm: `puma560` (built in) or a URDF file [default: the config's
    /// robot.urdf, else puma560].
    #[arg(long, value_name = "puma560|FILE.urdf")]
    pub robot: Option<String>,
    /// With a URDF: the link that ends the chain [default: the end of the
    /// longest chain of movable joints].
    #[arg(long, value_name = "LINK")]
    pub tip: Option<String>,
}

/// A failed subcommand, classified for the exit code.
pub enum CliError {
    /// Something the user can fix (bad file, bad flag combination): exit 2.
    User(anyhow::Error),
    /// Anything else: exit 1.
    Internal(anyhow::Error),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Dynamics(args) => dynamics::run(args),
        Command::Simulate(args) => simulate::run(args),
        Command::Tune(args) => tune::run(args),
        Command::Study(args) => study::run(args),
        Command::BenchQp(args) => bench_qp::run(args),
        Command::ServeSim(args) => serve_sim::run(args),
        Command::RunHw(args) => run_hw::run(args),
        Command::Animate(args) => animate::run(args),
        Command::Excite(args) => excite::run(args),
        Command::Identify(args) => identify::run(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(CliError::User(e)) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
        Err(CliError::Internal(e)) => {
            eprintln!("error: {e}");
            ExitCode::from(1)
        }
    }
}
