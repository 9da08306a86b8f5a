//! `puma-mpc run-hw`: arguments and glue for `hw::run_hw::run_hw`.

use std::io::Write;
use std::path::PathBuf;

use anyhow::anyhow;
use clap::Args;
use puma_mpc::config::Overrides;
use puma_mpc::hw::realtime::LoopEnd;
use puma_mpc::hw::run_hw::{run_hw, RunHwRequest};
use puma_mpc::hw::sys;
use puma_mpc::signals;

use crate::CliError;

#[derive(Args)]
pub struct RunHwArgs {
    /// The robot: udp://HOST:PORT (docs/protocol.md), franka://HOST for a
    /// Franka over the FCI (docs/franka.md), or sim:// for the in-process
    /// virtual robot in lock-step (a dry run without a network).
    #[arg(long, value_name = "URL")]
    robot: String,
    /// Reference CSV (as for simulate); a setpoint reference is moved to the
    /// robot's start pose through the reference filter.
    #[arg(long = "ref", value_name = "FILE")]
    reference: Option<PathBuf>,
    /// Configuration TOML (as for simulate, plus its [safety] table).
    /// Repeatable: later files override earlier ones field by field.
    #[arg(long, value_name = "FILE")]
    config: Vec<PathBuf>,
    /// Run time [s] [default: the reference's last time + 2 s].
    #[arg(long, value_name = "S", allow_hyphen_values = true)]
    duration: Option<f64>,
    /// Run directory [default: runs/<UTC timestamp>]; never overwritten.
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Lock memory, pin to a core and use SCHED_FIFO where permitted (warns
    /// and carries on where not).
    #[arg(long)]
    rt: bool,
    /// The arm the controller models: `puma560` or a URDF file (what the
    /// other subcommands call --robot; here --robot is the link's URL)
    /// [default: the config's robot.urdf, else puma560].
    #[arg(long, value_name = "puma560|FILE.urdf")]
    arm: Option<String>,
    /// With a URDF: the link that ends the chain.
    #[arg(long, value_name = "LINK")]
    tip: Option<String>,
    /// Also write animation.gif into the run directory when the run
    /// completes (`puma-mpc animate`'s defaults).
    #[arg(long)]
    animate: bool,
    /// Wire protocol version (docs/protocol.md): v1 carries six joints, v2
    /// any number [default: v1 for a six-joint arm, v2 otherwise].
    #[arg(long, value_name = "v1|v2")]
    protocol: Option<puma_mpc::hw::protocol::Version>,
    /// A person holds the robot's stop button, within reach, for the whole
    /// run: without it, a Franka (franka://HOST) is driven only on this
    /// machine's loopback addresses (a simulator). docs/franka.md.
    #[arg(long)]
    stop_button_held: bool,
}

pub fn run(args: RunHwArgs) -> Result<(), CliError> {
    let request = RunHwRequest {
        robot: args.robot,
        config_files: args.config,
        overrides: Overrides {
            reference_file: args.reference.map(|p| p.display().to_string()),
            duration: args.duration,
            robot: args.arm,
            tip: args.tip,
            ..Overrides::default()
        },
        out: args.out,
        rt: args.rt,
        protocol: args.protocol,
        animate: args.animate,
        stop_button_held: args.stop_button_held,
    };
    signals::install_stop_signals()
        .map_err(|e| CliError::Internal(anyhow!("installing signal handlers: {e}")))?;
    sys::tighten_timer_slack();
    let outcome = match run_hw(&request) {
        Ok(outcome) => outcome,
        Err(e) => match e.exit_code() {
            2 => return Err(CliError::User(anyhow!(e))),
            1 => return Err(CliError::Internal(anyhow!(e))),
            code => {
                eprintln!("error: {e}");
                std::process::exit(code);
            }
        },
    };
    let mut err = std::io::stderr();
    if let Some(rt) = &outcome.rt {
        for w in &rt.warnings {
            let _ = writeln!(err, "warning: {w}");
        }
    }
    let d = &outcome.deadline;
    let s = &outcome.summary;
    let mut out = std::io::stdout();
    let _ = writeln!(out, "joint   rms error [rad]   max |error| [rad]");
    for j in 0..s.rms_error.len() {
        let _ = writeln!(
            out,
            "{:>5}   {:>15.3e}   {:>17.3e}",
            j + 1,
            s.rms_error[j],
            s.max_abs_error[j]
        );
    }
    let _ = writeln!(
        out,
        "{} periods; compute median {:.1} µs (controller {:.1}, send {:.1}), p99 {:.1} µs, max {:.1} µs; late answers {} ({:.2} % of periods, {} certain; robot clock offset moved {:.0} µs); robot's STATUS: {}; lost States {}, ignored datagrams {}",
        d.periods,
        d.compute_us.median,
        d.control_us.median,
        d.send_us.median,
        d.compute_us.p99,
        d.compute_us.max,
        d.late_answers,
        100.0 * d.late_answers as f64 / d.periods.max(1) as f64,
        d.late_answers_certain,
        d.clock_offset_span_us,
        d.robot_verdict.describe(),
        d.states_missing,
        d.ignored.ignored()
    );
    if let Some(link) = &outcome.link {
        if link.get("kind").and_then(|k| k.as_str()) == Some("franka") {
            let num = |k: &str| link.get(k).map_or("-".to_string(), |v| v.to_string());
            let _ = writeln!(
                out,
                "franka: control success rate min {} last {} (the robot's); lost cycles {} (most in a row {}); rate-limited commands {}, effort-clamped {}",
                num("success_rate_min"),
                num("success_rate_last"),
                num("lost_cycles"),
                num("lost_in_a_row_max"),
                num("rate_limited"),
                num("effort_clamped"),
            );
        }
    }
    let _ = writeln!(out, "results in {}", outcome.dir.display());
    if outcome.animation {
        let _ = writeln!(
            out,
            "animation in {}",
            outcome.dir.join("animation.gif").display()
        );
    }
    // A stop signal after summary.json was written (one before it is in
    // the summary, and run_hw returned it as an error): nothing was left
    // to stop or skip, so it is said, not swallowed, but the process exits
    // with the code summary.json states, which a script reads as the
    // process's own.
    if let Some(sig) = signals::pending_signal() {
        let _ = writeln!(
            err,
            "warning: {} came after everything was written (in {}); the run's own exit code stands",
            signals::signal_name(sig),
            outcome.dir.display()
        );
    }
    match outcome.end {
        LoopEnd::Completed => Ok(()),
        end => {
            let stop = if outcome.stop_sent {
                "STOP sent"
            } else {
                "no STOP needed"
            };
            let _ = writeln!(
                err,
                "error: run-hw {} ({stop}; logs in {})",
                end.describe(),
                outcome.dir.display()
            );
            std::process::exit(end.exit_code());
        }
    }
}
