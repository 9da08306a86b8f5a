//! `puma-mpc study`: arguments and glue for `experiments::study`.

use std::path::PathBuf;

use anyhow::anyhow;
use clap::Args;
use puma_mpc::experiments::study::{run_study, StudyKind, StudyRequest};

use crate::CliError;

#[derive(Args)]
pub struct StudyArgs {
    /// The study: torque-limits, mismatch, offset-free, sampling, noise, or
    /// `all` (each with its default base configuration).
    #[arg(value_name = "STUDY")]
    name: String,
    /// Base configuration [default: the study's, e.g.
    /// experiments/torque_limits.toml; see experiments/README.md]. Not with
    /// `all`. Repeatable: later files override earlier ones field by field.
    #[arg(long, value_name = "FILE")]
    config: Vec<PathBuf>,
    /// Parent directory: the study writes DIR/<study>/.
    #[arg(long, value_name = "DIR", default_value = "experiments/results")]
    out: PathBuf,
    /// Replace an existing study directory.
    #[arg(long)]
    force: bool,
    /// Also write every variant's run files (trajectory.csv, summary.json,
    /// config.toml) under DIR/<study>/runs/<variant>/.
    #[arg(long)]
    runs: bool,
    #[command(flatten)]
    robot: crate::RobotArgs,
}

pub fn run(args: StudyArgs) -> Result<(), CliError> {
    let kinds: Vec<StudyKind> = if args.name == "all" {
        if !args.config.is_empty() {
            return Err(CliError::User(anyhow!(
                "--config names one study's base configuration; it cannot be used with `all`"
            )));
        }
        StudyKind::ALL.to_vec()
    } else {
        vec![args
            .name
            .parse()
            .map_err(|e: String| CliError::User(anyhow!(e)))?]
    };
    for kind in kinds {
        let request = StudyRequest {
            kind,
            config_files: args.config.clone(),
            robot: puma_mpc::config::Overrides {
                robot: args.robot.robot.clone(),
                tip: args.robot.tip.clone(),
                ..Default::default()
            },
            out: args.out.clone(),
            force: args.force,
            keep_runs: args.runs,
        };
        let started = std::time::Instant::now();
        match run_study(&request) {
            Ok(outcome) => println!(
                "{kind}: {} runs in {:.1} s, results in {}",
                outcome.result.runs.len(),
                started.elapsed().as_secs_f64(),
                outcome.dir.display()
            ),
            Err(e) if e.is_user_error() => return Err(CliError::User(anyhow!(e))),
            Err(e) => return Err(CliError::Internal(anyhow!(e))),
        }
    }
    Ok(())
}
