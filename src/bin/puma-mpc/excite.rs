//! `puma-mpc excite`: arguments and glue for `experiments::identify::excite`.

use std::path::PathBuf;

use anyhow::anyhow;
use clap::Args;
use puma_mpc::config::Overrides;
use puma_mpc::experiments::identify::{arm_config, excite, ExciteRequest, IdentifyRunError};
use puma_mpc::identify::Criterion;

use crate::CliError;

#[derive(Args)]
pub struct ExciteArgs {
    /// Configuration TOML whose limits bound the excitation
    /// (safety.velocity_limit, saturation.tau_max) and whose [robot] is
    /// the arm. Repeatable: later files override earlier ones.
    #[arg(long, value_name = "FILE")]
    config: Vec<PathBuf>,
    /// The trajectory CSV to write (t, q, qd, qdd), and the figure beside
    /// it (same stem, .png and .svg).
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
    /// Length [s], rounded to whole periods of the base frequency.
    #[arg(
        long,
        value_name = "S",
        default_value_t = 20.0,
        allow_negative_numbers = true
    )]
    duration: f64,
    /// Harmonics of the Fourier series per joint (≥ 2).
    #[arg(long, value_name = "N", default_value_t = 5)]
    harmonics: usize,
    /// Base frequency f0 [Hz]: the trajectory repeats every 1/f0 s.
    #[arg(
        long,
        value_name = "HZ",
        default_value_t = 0.1,
        allow_negative_numbers = true
    )]
    base_frequency: f64,
    /// Seed of the optimisation's random search.
    #[arg(long, value_name = "N", default_value_t = 0)]
    seed: u64,
    /// Start and end pose, at rest: qz, qr, qs, qn (PUMA 560 poses) or one
    /// comma-separated angle per joint [default: the middle of each joint's
    /// range].
    #[arg(long, value_name = "POSE", allow_hyphen_values = true)]
    start: Option<String>,
    /// Optimise log det(YᵀY) (D-optimal) instead of the condition number.
    #[arg(long)]
    d_optimal: bool,
    /// Trajectories the optimisation tries.
    #[arg(long, value_name = "N", default_value_t = 300)]
    evaluations: usize,
    #[command(flatten)]
    robot: crate::RobotArgs,
}

/// The exit of a failed identification step.
pub fn identify_error(e: IdentifyRunError) -> CliError {
    if e.is_user_error() {
        CliError::User(anyhow!(e))
    } else {
        CliError::Internal(anyhow!(e))
    }
}

/// `--start`: a named PUMA pose or one angle per joint.
pub fn parse_start(text: &str) -> Result<Vec<f64>, CliError> {
    puma_mpc::hw::serve_sim::parse_pose(text)
        .map(|q| q.as_slice().to_vec())
        .map_err(|e| CliError::User(anyhow!(e.to_string().replace("--q0", "--start"))))
}

pub fn run(args: ExciteArgs) -> Result<(), CliError> {
    let overrides = Overrides {
        robot: args.robot.robot,
        tip: args.robot.tip,
        ..Overrides::default()
    };
    let (c, arm, _) = arm_config(&args.config, &overrides).map_err(identify_error)?;
    let start = args.start.as_deref().map(parse_start).transpose()?;
    let request = ExciteRequest {
        base_frequency: args.base_frequency,
        harmonics: args.harmonics,
        duration: args.duration,
        seed: args.seed,
        start,
        evaluations: args.evaluations,
        criterion: if args.d_optimal {
            Criterion::LogDet
        } else {
            Criterion::Condition
        },
        ..ExciteRequest::default()
    };
    // A stop signal ends the CSV's writing; its temporary is removed.
    puma_mpc::signals::install_stop_signals()
        .map_err(|e| CliError::Internal(anyhow!("installing signal handlers: {e}")))?;
    let o = match excite(&c, &arm, &request, &args.out) {
        Ok(o) => o,
        Err(e) => {
            if let Some(sig) = puma_mpc::signals::pending_signal() {
                eprintln!(
                    "error: {}: interrupted by {}; nothing written",
                    args.out.display(),
                    puma_mpc::signals::signal_name(sig)
                );
                std::process::exit(puma_mpc::signals::signal_exit_code(sig));
            }
            return Err(identify_error(e));
        }
    };
    let e = &o.excitation;
    println!(
        "excitation of {} ({} joints, {} base parameters): condition number {:.4} (the first \
         random trajectory: {:.4}), log det {:.4}; amplitude bound by joint {}'s {} limit",
        arm.name(),
        arm.dof(),
        e.rank,
        e.condition,
        e.initial_condition,
        e.log_det,
        e.binding.1,
        e.binding.0
    );
    println!(
        "wrote {} ({:.1} s, period {:.1} s) and {}",
        o.csv.display(),
        o.duration,
        e.trajectory.period(),
        o.figure.display()
    );
    Ok(())
}
