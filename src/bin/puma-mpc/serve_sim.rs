//! `puma-mpc serve-sim`: arguments and glue for `hw::serve_sim`.

use std::io::{self, Write};
use std::net::{SocketAddr, UdpSocket};
use std::path::PathBuf;

use anyhow::anyhow;
use clap::Args;
use puma_mpc::hw::serve_sim::{
    parse_pose, puma_plant, serve_sim, FaultSettings, ServeSimSettings, SessionEnd,
};
use puma_mpc::hw::SessionSettings;
use puma_mpc::signals;

use crate::CliError;

#[derive(Args)]
pub struct ServeSimArgs {
    /// UDP address to listen on (IPv4).
    #[arg(long, default_value = "127.0.0.1:50560")]
    bind: SocketAddr,
    /// Period h [s]: one State per period.
    #[arg(long, default_value_t = 0.01, allow_negative_numbers = true)]
    period: f64,
    /// Start pose: qz, qr, qs, qn (PUMA 560 poses) or one comma-separated angle per joint [rad].
    #[arg(long, default_value = "qz", allow_hyphen_values = true)]
    q0: String,
    /// Point mass at the flange [kg].
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    payload_kg: f64,
    /// A configuration TOML whose [plant] table (Coulomb law, friction and
    /// inertia scales, payload, delay, torque noise) and run.plant_step
    /// describe the virtual arm, as `simulate` builds it (e.g. a file with
    /// `[plant] coulomb = "tanh"`).
    #[arg(long, value_name = "FILE")]
    plant: Option<PathBuf>,
    /// Standard deviation of the Gaussian noise on each reported angle [rad].
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    noise_std: f64,
    /// Report no velocities (qd = NaN), as a robot with encoders only.
    #[arg(long)]
    encoder_only: bool,
    /// Consecutive periods without a valid command that trip the watchdog.
    #[arg(long, default_value_t = 5)]
    watchdog: u32,
    /// End the session after this many seconds (and wait no longer for a controller).
    #[arg(long, allow_negative_numbers = true)]
    max_seconds: Option<f64>,
    /// Per-period CSV log (seq, t, q, qd, tau, on_time, status).
    #[arg(long)]
    log: Option<PathBuf>,
    /// Fault injection: probability of not sending a State.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    drop_state: f64,
    /// Fault injection: probability of sending a State twice.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    dup_state: f64,
    /// Fault injection: send every State this many ms after its tick.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    delay_state_ms: f64,
    /// Fault injection: a garbage datagram after every N-th State (wrong
    /// size, wrong magic, NaN angle, spoofed sender, in turn).
    #[arg(long, default_value_t = 0)]
    garbage_every: u64,
    #[command(flatten)]
    robot: crate::RobotArgs,
}

pub fn run(args: ServeSimArgs) -> Result<(), CliError> {
    let user = |e: puma_mpc::hw::serve_sim::ServeSimError| CliError::User(anyhow!(e));
    if !args.bind.is_ipv4() {
        return Err(CliError::User(anyhow!(
            "--bind {}: the protocol is IPv4",
            args.bind
        )));
    }
    let q0 = parse_pose(&args.q0).map_err(user)?;
    let plant_config = match (
        &args.plant,
        args.robot.robot.is_some() || args.robot.tip.is_some(),
    ) {
        (None, false) => None,
        (path, _) => {
            let (mut c, origin) = match path {
                Some(path) => (
                    puma_mpc::config::load(path).map_err(|e| CliError::User(anyhow!(e)))?,
                    path.display().to_string(),
                ),
                None => (
                    puma_mpc::config::Config::default(),
                    "command line".to_string(),
                ),
            };
            puma_mpc::config::Overrides {
                robot: args.robot.robot.clone(),
                tip: args.robot.tip.clone(),
                ..Default::default()
            }
            .apply(&mut c);
            puma_mpc::config::validate(&c, &origin).map_err(|e| CliError::User(anyhow!(e)))?;
            Some(c)
        }
    };
    let plant = puma_plant(q0, args.payload_kg, plant_config.as_ref()).map_err(user)?;
    let settings = ServeSimSettings {
        session: SessionSettings {
            period: args.period,
            watchdog_periods: args.watchdog,
            encoder_only: args.encoder_only,
            noise_std: args.noise_std,
            seed: puma_mpc::hw::serve_sim::FAULT_SEED ^ 0x4e01,
        },
        max_seconds: args.max_seconds,
        faults: FaultSettings {
            drop_state: args.drop_state,
            dup_state: args.dup_state,
            delay_state_ms: args.delay_state_ms,
            garbage_every: args.garbage_every,
        },
        log: args.log,
    };
    settings.validate().map_err(user)?;
    signals::install_stop_signals()
        .map_err(|e| CliError::Internal(anyhow!("installing signal handlers: {e}")))?;
    let socket = UdpSocket::bind(args.bind)
        .map_err(|e| CliError::User(anyhow!("--bind {}: {e}", args.bind)))?;
    let local = socket
        .local_addr()
        .map_err(|e| CliError::Internal(anyhow!(e)))?;
    // Never panic on a closed stderr/stdout (a supervisor that went away):
    // the session's rules matter more than its messages.
    let _ = writeln!(
        io::stderr(),
        "serve-sim: listening on {local} (period {} s)",
        args.period
    );
    let report = serve_sim(socket, plant, &settings).map_err(|e| match e {
        puma_mpc::hw::serve_sim::ServeSimError::Setting(_) => user(e),
        e => CliError::Internal(anyhow!(e)),
    })?;
    let _ = writeln!(io::stdout(), "{}", report.to_json_line());
    if let (SessionEnd::Signal, Some(sig)) = (report.end, report.signal) {
        let _ = writeln!(
            io::stderr(),
            "serve-sim: stopped by {}",
            signals::signal_name(sig)
        );
        std::process::exit(signals::signal_exit_code(sig));
    }
    Ok(())
}
