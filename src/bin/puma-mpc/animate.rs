//! `puma-mpc animate`: arguments and glue for `plot::animate::animate_run`.

use std::path::PathBuf;

use anyhow::anyhow;
use clap::Args;
use puma_mpc::plot::animate::{animate_run, AnimateFlags};

use crate::CliError;

#[derive(Args)]
pub struct AnimateArgs {
    /// A run directory (trajectory.csv and config.toml) of simulate, run-hw
    /// or one scenario of simulate --scenarios.
    #[arg(value_name = "RUN_DIR")]
    run_dir: PathBuf,
    /// The GIF to write [default: RUN_DIR/animation.gif].
    #[arg(long, value_name = "FILE.gif")]
    out: Option<PathBuf>,
    /// Frames per second (at most 50) [default: 25].
    #[arg(long, value_name = "N", allow_hyphen_values = true)]
    fps: Option<String>,
    /// Run seconds per second of playback [default: 1].
    #[arg(long, value_name = "X", allow_hyphen_values = true)]
    speed: Option<String>,
    /// Viewer's azimuth and elevation in degrees (z up, azimuth from +x
    /// towards +y) [default: -60,25].
    #[arg(long, value_name = "AZ,EL", allow_hyphen_values = true)]
    view: Option<String>,
    /// Frame size in pixels [default: 800x600].
    #[arg(long, value_name = "WxH", allow_hyphen_values = true)]
    size: Option<String>,
    /// First run time shown [s] [default: the run's start].
    #[arg(long, value_name = "S", allow_hyphen_values = true)]
    from: Option<String>,
    /// Last run time shown [s] [default: the run's end].
    #[arg(long, value_name = "S", allow_hyphen_values = true)]
    to: Option<String>,
}

pub fn run(args: AnimateArgs) -> Result<(), CliError> {
    let flags = AnimateFlags {
        fps: args.fps.as_deref(),
        speed: args.speed.as_deref(),
        view: args.view.as_deref(),
        size: args.size.as_deref(),
        from: args.from.as_deref(),
        to: args.to.as_deref(),
    };
    let result = flags
        .options()
        .and_then(|opts| animate_run(&args.run_dir, args.out.as_deref(), &opts));
    match result {
        Ok(done) => {
            println!(
                "{} frames, {:.2} MB: {}",
                done.frames,
                done.bytes as f64 / 1e6,
                done.path.display()
            );
            Ok(())
        }
        Err(e) if e.is_user_error() => Err(CliError::User(anyhow!(e))),
        Err(e) => Err(CliError::Internal(anyhow!(e))),
    }
}
