//! `puma-mpc dynamics`: arguments and glue for `robot::batch::run_dynamics`.

use std::path::PathBuf;

use anyhow::anyhow;
use clap::{Args, ValueEnum};
use puma_mpc::config::{Config, Overrides, RobotConfig};
use puma_mpc::robot::batch::{run_dynamics, Quantity};
use puma_mpc::robot::{DynamicsOptions, Friction};

use crate::CliError;

#[derive(Args)]
pub struct DynamicsArgs {
    /// Trajectory CSV with a header: q1..qn, plus qd1..qdn and qdd1..qddn
    /// for torque (n: the arm's joints); other columns (e.g. t) are copied
    /// to the output first.
    #[arg(long)]
    input: PathBuf,
    /// Output CSV (written atomically); stdout when absent.
    #[arg(long)]
    output: Option<PathBuf>,
    /// What to compute at each row.
    #[arg(long, value_enum)]
    quantity: QuantityArg,
    /// Friction terms in the torque [default: full].
    #[arg(long, value_enum)]
    friction: Option<FrictionArg>,
    /// Motor armature G²Jm in the torque and the inertia [default: on].
    #[arg(long, value_enum)]
    armature: Option<OnOff>,
    /// Gravity in the torque [default: on].
    #[arg(long, value_enum)]
    gravity: Option<OnOff>,
    /// Configuration TOML whose [robot] table gives the arm (URDF, tip,
    /// locked joints, armature and friction) [default: the PUMA 560].
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    #[command(flatten)]
    robot: crate::RobotArgs,
}

#[derive(Clone, Copy, ValueEnum)]
enum QuantityArg {
    /// τ(q, q̇, q̈): tau1..taun
    Torque,
    /// M(q) row-major: M11..Mnn
    Inertia,
    /// g(q): g1..gn
    Gravity,
    /// end-effector pose row-major: T11..T44
    Pose,
}

#[derive(Clone, Copy, ValueEnum)]
enum FrictionArg {
    Full,
    Viscous,
    None,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum OnOff {
    On,
    Off,
}

pub fn run(args: DynamicsArgs) -> Result<(), CliError> {
    let quantity = match args.quantity {
        QuantityArg::Torque => Quantity::Torque,
        QuantityArg::Inertia => Quantity::Inertia,
        QuantityArg::Gravity => Quantity::Gravity,
        QuantityArg::Pose => Quantity::Pose,
    };
    // A flag that cannot change the result is a misunderstanding; say so.
    let name = args
        .quantity
        .to_possible_value()
        .map(|v| v.get_name().to_string())
        .unwrap_or_default();
    let reject =
        |flag: &str| CliError::User(anyhow!("--{flag} does not apply to --quantity {name}"));
    if quantity != Quantity::Torque {
        if args.friction.is_some() {
            return Err(reject("friction"));
        }
        if args.gravity.is_some() {
            return Err(reject("gravity"));
        }
        if args.armature.is_some() && quantity != Quantity::Inertia {
            return Err(reject("armature"));
        }
    }
    let opts = DynamicsOptions {
        friction: match args.friction.unwrap_or(FrictionArg::Full) {
            FrictionArg::Full => Friction::Full,
            FrictionArg::Viscous => Friction::Viscous,
            FrictionArg::None => Friction::None,
        },
        armature: args.armature.unwrap_or(OnOff::On) == OnOff::On,
        gravity: args.gravity.unwrap_or(OnOff::On) == OnOff::On,
    };
    let user = |e: puma_mpc::config::ConfigError| CliError::User(anyhow!(e));
    let (mut config, origin) = match &args.config {
        Some(path) => (
            puma_mpc::config::load(path).map_err(user)?,
            path.display().to_string(),
        ),
        None => (Config::default(), "command line".to_string()),
    };
    Overrides {
        robot: args.robot.robot,
        tip: args.robot.tip,
        ..Overrides::default()
    }
    .apply(&mut config);
    let robot: RobotConfig = config.robot;
    let loaded = puma_mpc::config::robot::load_arm(&robot, &origin).map_err(user)?;
    let arm = loaded.arm;
    // Stdout is the CSV: what the URDF's reduction held fixed goes to stderr.
    if let Some(line) = puma_mpc::config::robot::locked_line(&loaded.locked) {
        eprintln!("{line}");
    }
    let stdout = std::io::stdout().lock();
    run_dynamics(
        &arm,
        &args.input,
        args.output.as_deref(),
        std::io::BufWriter::new(stdout),
        quantity,
        &opts,
    )
    .map(|_| ())
    .map_err(|e| CliError::User(e.into()))
}
