//! `puma-mpc identify fit|run`: arguments and glue for
//! `experiments::identify`.

use std::io::Write;
use std::path::PathBuf;

use anyhow::anyhow;
use clap::{Args, Subcommand};
use puma_mpc::config::Overrides;
use puma_mpc::experiments::identify::{
    fit_summary, identify_fit, identify_run, ExciteRequest, FitRequest, IdentifyRunRequest,
};
use puma_mpc::identify::FrictionTerms;

use crate::excite::{identify_error, parse_start};
use crate::CliError;

#[derive(Args)]
pub struct IdentifyArgs {
    #[command(subcommand)]
    command: IdentifyCommand,
}

#[derive(Subcommand)]
enum IdentifyCommand {
    /// Fit the arm's base parameters, armature and friction from run
    /// directories of simulate or run-hw: identified.toml, identified.urdf,
    /// parameters.csv, report.json, validation.png.
    Fit(FitArgs),
    /// The whole procedure against a robot: excite, run under joint-pd,
    /// fit, validate on a second excitation, write the model.
    Run(RunArgs),
}

#[derive(Args)]
struct FitOptionsArgs {
    /// Report the physically consistent estimate (every link's
    /// pseudo-inertia PSD, armature and friction of the right sign) as the
    /// estimate, the unconstrained one beside it.
    #[arg(long)]
    consistent: bool,
    /// Friction terms: a comma-separated list of viscous, coulomb, offset
    /// (or none) [default: viscous,coulomb].
    #[arg(long, value_name = "LIST", value_parser = FrictionTerms::parse)]
    friction: Option<FrictionTerms>,
    /// Cut-off of the zero-phase low-pass on q and τ [Hz] [default: 5].
    #[arg(long, value_name = "HZ", allow_negative_numbers = true)]
    cutoff: Option<f64>,
    /// Output directory (created; must not hold an identified model).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
}

#[derive(Args)]
struct FitArgs {
    /// Run directories to fit (each with trajectory.csv: t, q, tau).
    #[arg(value_name = "RUN_DIR", required = true)]
    runs: Vec<PathBuf>,
    /// Run directories to validate on (not fitted).
    #[arg(long, value_name = "RUN_DIR", num_args = 1..)]
    validate: Vec<PathBuf>,
    #[command(flatten)]
    options: FitOptionsArgs,
    #[command(flatten)]
    robot: crate::RobotArgs,
}

#[derive(Args)]
struct RunArgs {
    /// The robot: udp://HOST:PORT, or sim:// for the in-process one.
    #[arg(long, value_name = "URL")]
    robot: String,
    /// The arm: puma560 or a URDF file [default: the config's, else puma560].
    #[arg(long, value_name = "puma560|FILE.urdf")]
    arm: Option<String>,
    /// With a URDF: the link that ends the chain.
    #[arg(long, value_name = "LINK")]
    tip: Option<String>,
    /// Configuration TOML of the runs (repeatable, layered); the outer loop
    /// is set to joint-pd.
    #[arg(long, value_name = "FILE")]
    config: Vec<PathBuf>,
    /// Length of each excitation [s], whole periods.
    #[arg(
        long,
        value_name = "S",
        default_value_t = 20.0,
        allow_negative_numbers = true
    )]
    duration: f64,
    /// Harmonics per joint.
    #[arg(long, value_name = "N", default_value_t = 5)]
    harmonics: usize,
    /// Base frequency [Hz].
    #[arg(
        long,
        value_name = "HZ",
        default_value_t = 0.1,
        allow_negative_numbers = true
    )]
    base_frequency: f64,
    /// Seed of the excitation (the validation's is seed + 1).
    #[arg(long, value_name = "N", default_value_t = 0)]
    seed: u64,
    /// Start and end pose (the robot must be there) [default: the middle
    /// of each joint's range].
    #[arg(long, value_name = "POSE", allow_hyphen_values = true)]
    start: Option<String>,
    #[command(flatten)]
    options: FitOptionsArgs,
}

pub fn run(args: IdentifyArgs) -> Result<(), CliError> {
    let outcome = match args.command {
        IdentifyCommand::Fit(a) => identify_fit(&FitRequest {
            runs: a.runs,
            validate: a.validate,
            robot: Overrides {
                robot: a.robot.robot,
                tip: a.robot.tip,
                ..Overrides::default()
            },
            consistent: a.options.consistent,
            friction: a.options.friction,
            cutoff: a.options.cutoff,
            out: a.options.out,
        }),
        IdentifyCommand::Run(a) => {
            puma_mpc::signals::install_stop_signals()
                .map_err(|e| CliError::Internal(anyhow!("installing signal handlers: {e}")))?;
            let start = a.start.as_deref().map(parse_start).transpose()?;
            let request = IdentifyRunRequest {
                url: a.robot,
                config_files: a.config,
                robot: Overrides {
                    robot: a.arm,
                    tip: a.tip,
                    ..Overrides::default()
                },
                excite: ExciteRequest {
                    duration: a.duration,
                    harmonics: a.harmonics,
                    base_frequency: a.base_frequency,
                    seed: a.seed,
                    start,
                    ..ExciteRequest::default()
                },
                consistent: a.options.consistent,
                friction: a.options.friction,
                cutoff: a.options.cutoff,
                out: a.options.out,
            };
            let mut step = 0;
            identify_run(&request, &mut |_, what| {
                step += 1;
                let _ = writeln!(std::io::stderr(), "identify run [{step}/4]: {what}");
            })
        }
    };
    let outcome = outcome.map_err(identify_error)?;
    print!("{}", fit_summary(&outcome));
    Ok(())
}
