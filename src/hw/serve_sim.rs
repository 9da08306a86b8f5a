//! `serve-sim`: a virtual robot behind UDP v1, paced by the wall clock.
//!
//! The session rules live in [`RobotSession`]; this file adds the clock (State
//! k leaves at the absolute time `t0 + (k−1)·h`, the deadline is `0.9·h` after
//! it), the socket (registration, sender filtering), fault injection for
//! tests, an optional per-period log written by a separate thread, and the
//! end-of-session counters as one JSON line.
//!
//! While a period is open the robot does not wait on the socket: it sleeps
//! until the deadline (or a queued datagram is due) and then judges each
//! command by the kernel's arrival stamp. The plant is integrated at the
//! deadline too. A robot that woke on the command would, on a core shared
//! with the controller (a dry run on one machine), preempt the controller
//! inside its send and charge the robot's own work (up to 100 µs of plant
//! integration at h = 10 ms) to the controller's compute time.
//!
//! Fault injection is seeded with the fixed [`FAULT_SEED`], so a given set of
//! flags gives the same faults in the same periods every run:
//! - `drop_state` P: each State (but the last STOPPED one) is not sent, with
//!   probability P;
//! - `dup_state` P: each State sent is sent twice, with probability P;
//! - `delay_state_ms` D: every State leaves D ms after its tick (the deadline
//!   stays `0.9·h` after the tick, so the controller's budget shrinks by D);
//! - `garbage_every` N: after every N-th State one extra datagram, of four
//!   kinds in turn: wrong size, wrong magic, a State with a NaN joint angle,
//!   and a well-formed State with a far-future seq sent from a second socket
//!   (another port): a spoofer the controller must filter by sender.

use std::collections::VecDeque;
use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::net::{SocketAddr, UdpSocket};
use std::path::PathBuf;
use std::sync::mpsc::{sync_channel, Receiver, SyncSender, TrySendError};
use std::thread::JoinHandle;
use std::time::Duration;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use super::arm_plant::ArmPlant;
use super::plant::VirtualPlant;
use super::protocol::StateFrame;
use super::session::{CommandOutcome, RobotCounters, RobotSession, SessionSettings};
use super::sys;
use crate::assembly::Assembly;
use crate::robot::JointVector;
use crate::signals;

/// The seed of the fault-injection generator.
pub const FAULT_SEED: u64 = 0x5EED_0008;

/// Fault injection settings (all off by default).
#[derive(Clone, Debug, Default)]
pub struct FaultSettings {
    /// Probability of not sending a State.
    pub drop_state: f64,
    /// Probability of sending a State twice.
    pub dup_state: f64,
    /// Delay of every State after its tick, ms.
    pub delay_state_ms: f64,
    /// One garbage datagram after every N-th State (0: never).
    pub garbage_every: u64,
}

/// `serve-sim`'s settings.
#[derive(Clone, Debug)]
pub struct ServeSimSettings {
    /// The session rules' settings (period, watchdog, sensors).
    pub session: SessionSettings,
    /// End the session after this many seconds of robot time (and give up
    /// waiting for a controller after as long).
    pub max_seconds: Option<f64>,
    /// Fault injection.
    pub faults: FaultSettings,
    /// Per-period CSV log.
    pub log: Option<PathBuf>,
}

/// Errors of `serve-sim` a user can hit.
#[derive(Debug, thiserror::Error)]
pub enum ServeSimError {
    /// A setting is out of range.
    #[error("{0}")]
    Setting(String),
    /// A socket error.
    #[error("serve-sim: {0}")]
    Io(#[from] io::Error),
    /// The log file.
    #[error("{path}: {source}")]
    Log {
        /// The log file.
        path: String,
        /// The error.
        source: io::Error,
    },
}

/// The faults actually injected.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize)]
pub struct InjectedFaults {
    /// States not sent.
    pub dropped_states: u64,
    /// Extra copies of States sent.
    pub duplicated_states: u64,
    /// States sent late by `delay_state_ms`.
    pub delayed_states: u64,
    /// Datagrams still waiting to be sent when the session ended (not sent).
    pub unsent_at_end: u64,
    /// Garbage of the wrong size sent.
    pub garbage_wrong_size: u64,
    /// Garbage with the wrong magic sent.
    pub garbage_bad_magic: u64,
    /// States with a NaN joint angle sent.
    pub garbage_non_finite: u64,
    /// Well-formed States sent from another port.
    pub garbage_spoofed: u64,
}

/// How a session ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum SessionEnd {
    /// The controller sent STOP.
    Stop,
    /// `max_seconds` of robot time passed.
    MaxSeconds,
    /// SIGINT or SIGTERM.
    Signal,
    /// No controller registered within `max_seconds`.
    NoController,
}

/// What `serve-sim` prints when the session ends (one JSON line).
#[derive(Clone, Debug, Serialize)]
pub struct ServeReport {
    /// How the session ended.
    pub end: SessionEnd,
    /// The signal, if one ended it.
    pub signal: Option<i32>,
    /// The registered controller's address.
    pub controller: Option<String>,
    /// The period h, s.
    pub period: f64,
    /// The protocol's counters.
    #[serde(flatten)]
    pub counters: RobotCounters,
    /// Datagrams received before any controller registered (wrong size or magic).
    pub unregistered: u64,
    /// The faults injected.
    pub faults: InjectedFaults,
    /// Log rows lost because the log writer fell behind.
    pub log_rows_dropped: u64,
    /// Largest lateness of a State tick, µs (how well the wall clock was kept).
    pub max_tick_late_us: f64,
}

#[derive(Clone, Copy)]
enum Outgoing {
    State(StateFrame),
    WrongSize,
    BadMagic(StateFrame),
    NonFinite(StateFrame),
    Spoof(StateFrame),
}

#[derive(Clone, Copy)]
struct LogRow {
    seq: u64,
    t: f64,
    q: JointVector,
    qd: JointVector,
    tau: JointVector,
    on_time: bool,
    status: u32,
}

fn spawn_log_writer(
    path: PathBuf,
    joints: usize,
) -> Result<(SyncSender<LogRow>, JoinHandle<io::Result<()>>), ServeSimError> {
    let file = File::create(&path).map_err(|source| ServeSimError::Log {
        path: path.display().to_string(),
        source,
    })?;
    let (tx, rx): (SyncSender<LogRow>, Receiver<LogRow>) = sync_channel(8192);
    let handle = std::thread::spawn(move || -> io::Result<()> {
        let mut w = BufWriter::new(file);
        write!(w, "seq,t")?;
        for p in ["q", "qd", "tau"] {
            for j in 1..=joints {
                write!(w, ",{p}{j}")?;
            }
        }
        writeln!(w, ",on_time,status")?;
        for r in rx {
            write!(w, "{},{}", r.seq, r.t)?;
            for v in r.q.iter().chain(&r.qd).chain(&r.tau) {
                write!(w, ",{v}")?;
            }
            writeln!(w, ",{},{}", u8::from(r.on_time), r.status)?;
        }
        w.flush()
    });
    Ok((tx, handle))
}

impl ServeSimSettings {
    /// Checks every setting's range (one-line errors naming the flag).
    pub fn validate(&self) -> Result<(), ServeSimError> {
        validate(self)
    }
}

fn validate(s: &ServeSimSettings) -> Result<(), ServeSimError> {
    let bad = |m: String| Err(ServeSimError::Setting(m));
    let h = s.session.period;
    if !(h.is_finite() && h > 0.0 && h <= 1.0) {
        return bad(format!("--period {h}: must be in (0, 1] s"));
    }
    if s.session.watchdog_periods == 0 {
        return bad("--watchdog 0: must be at least 1 period".into());
    }
    if !(s.session.noise_std.is_finite() && s.session.noise_std >= 0.0) {
        return bad(format!(
            "--noise-std {}: must be finite and ≥ 0",
            s.session.noise_std
        ));
    }
    for (name, p) in [
        ("--drop-state", s.faults.drop_state),
        ("--dup-state", s.faults.dup_state),
    ] {
        if !(0.0..=1.0).contains(&p) {
            return bad(format!("{name} {p}: must be a probability in [0, 1]"));
        }
    }
    let d = s.faults.delay_state_ms;
    if !(d.is_finite() && d >= 0.0) {
        return bad(format!("--delay-state-ms {d}: must be finite and ≥ 0"));
    }
    if let Some(m) = s.max_seconds {
        if !(m.is_finite() && m > 0.0) {
            return bad(format!("--max-seconds {m}: must be positive"));
        }
    }
    Ok(())
}

/// Serves one session on `socket` (already bound) with `plant`, until STOP,
/// the time limit or a signal (if [`signals::install_stop_signals`] was called).
pub fn serve_sim<P: VirtualPlant>(
    socket: UdpSocket,
    plant: P,
    settings: &ServeSimSettings,
) -> Result<ServeReport, ServeSimError> {
    validate(settings)?;
    sys::tighten_timer_slack();
    socket.set_nonblocking(true)?;
    sys::enable_arrival_stamps(&socket)?;
    let local = socket.local_addr()?;
    let spoofer = UdpSocket::bind(SocketAddr::new(local.ip(), 0))?;
    let h = settings.session.period;
    let h_ns = (h * 1e9).round() as u64;
    let deadline_ns = (0.9 * h * 1e9).round() as u64;
    let delay_ns = (settings.faults.delay_state_ms * 1e6).round() as u64;
    let limit_ns = settings.max_seconds.map(|m| (m * 1e9).round() as u64);
    let mut rng = ChaCha8Rng::seed_from_u64(FAULT_SEED);
    let mut buf = [0u8; 2048];
    let mut report = ServeReport {
        end: SessionEnd::NoController,
        signal: None,
        controller: None,
        period: h,
        counters: RobotCounters::default(),
        unregistered: 0,
        faults: InjectedFaults::default(),
        log_rows_dropped: 0,
        max_tick_late_us: 0.0,
    };
    let log = match &settings.log {
        Some(p) => Some(spawn_log_writer(p.clone(), plant.q().len())?),
        None => None,
    };

    // Registration: the first datagram of the right size and magic (of
    // either version) for this plant's joints; its version is the session's.
    let mut session = RobotSession::new(plant, settings.session.clone());
    let mut warned = false;
    let start = sys::now_ns();
    let (controller, first_stop) = loop {
        if let Some(sig) = signals::pending_signal() {
            report.end = SessionEnd::Signal;
            report.signal = Some(sig);
            return finish_log(report, log);
        }
        let now = sys::now_ns();
        if limit_ns.is_some_and(|l| now - start >= l) {
            return finish_log(report, log);
        }
        match socket.recv_from(&mut buf) {
            Ok((n, from)) => match session.register(&buf[..n]) {
                Ok(()) => {
                    let stop = crate::hw::protocol::Command::decode_frame(&buf[..n])
                        .is_ok_and(|c| c.stop_requested());
                    break (from, stop);
                }
                Err(e) => {
                    report.unregistered += 1;
                    if let (crate::hw::protocol::DecodeError::JointMismatch { .. }, false) =
                        (e, warned)
                    {
                        warned = true;
                        eprintln!(
                            "serve-sim: ignoring a hello from {from}: {e} \
                             (a six-joint v1 controller cannot drive this arm: use protocol v2)"
                        );
                    }
                }
            },
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => {
                let _ = sys::wait_readable(&socket, Duration::from_millis(50));
            }
            Err(e)
                if matches!(
                    e.kind(),
                    io::ErrorKind::Interrupted | io::ErrorKind::ConnectionRefused
                ) => {}
            Err(e) => return Err(e.into()),
        }
    };
    report.controller = Some(controller.to_string());
    let version = session.version();
    let t0 = sys::now_ns();
    let mut queue: VecDeque<(u64, Outgoing)> = VecDeque::with_capacity(1024);
    let mut garbage_kind = 0u32;
    let mut end = if first_stop {
        Some(SessionEnd::Stop)
    } else {
        None
    };
    let mut log_dropped = 0u64;
    let log_tx = log.as_ref().map(|(tx, _)| tx.clone());
    let push_log = |session: &RobotSession<P>, dropped: &mut u64| {
        if let Some(tx) = &log_tx {
            let (tau, on_time) = session.last_period();
            let p = session.plant();
            let row = LogRow {
                seq: session.seq(),
                t: (session.seq() - 1) as f64 * h,
                q: p.q(),
                qd: p.qd(),
                tau,
                on_time,
                status: session.status(),
            };
            if let Err(TrySendError::Full(_)) = tx.try_send(row) {
                *dropped += 1;
            }
        }
    };

    let mut k: u64 = 0;
    while end.is_none() {
        k += 1;
        let tick = t0 + (k - 1) * h_ns;
        if limit_ns.is_some_and(|l| (k - 1) * h_ns >= l) {
            end = Some(SessionEnd::MaxSeconds);
            break;
        }
        let state = session.begin_period();
        let late = sys::now_ns().saturating_sub(tick);
        report.max_tick_late_us = report.max_tick_late_us.max(late as f64 / 1e3);
        let f = &settings.faults;
        if f.drop_state > 0.0 && rng.gen::<f64>() < f.drop_state {
            report.faults.dropped_states += 1;
        } else {
            let bytes = state.encode(version);
            if delay_ns > 0 {
                report.faults.delayed_states += 1;
            }
            queue.push_back((tick + delay_ns, Outgoing::State(bytes)));
            if f.dup_state > 0.0 && rng.gen::<f64>() < f.dup_state {
                report.faults.duplicated_states += 1;
                queue.push_back((tick + delay_ns, Outgoing::State(bytes)));
            }
        }
        if f.garbage_every > 0 && k % f.garbage_every == 0 {
            let out = match garbage_kind % 4 {
                0 => Outgoing::WrongSize,
                1 => {
                    let mut b = state.encode(version);
                    b.as_mut_bytes()[..4].copy_from_slice(b"XXXX");
                    Outgoing::BadMagic(b)
                }
                2 => {
                    let mut s = state;
                    s.q[0] = f64::NAN;
                    Outgoing::NonFinite(s.encode(version))
                }
                _ => {
                    let mut s = state;
                    s.seq += 1_000_000;
                    Outgoing::Spoof(s.encode(version))
                }
            };
            garbage_kind += 1;
            queue.push_back((tick + delay_ns, out));
        }
        let deadline = tick + deadline_ns;
        let next_tick = tick + h_ns;
        loop {
            let now = sys::now_ns();
            while let Some(&(due, out)) = queue.front() {
                if due > now {
                    break;
                }
                queue.pop_front();
                send_out(
                    &socket,
                    &spoofer,
                    controller,
                    out,
                    &mut session,
                    &mut report.faults,
                )?;
            }
            // Each command is judged on its arrival (the kernel's stamp; the
            // time it is read if there is none), whenever it is read.
            loop {
                match sys::recv_stamped(&socket, &mut buf) {
                    Ok(r) => {
                        if r.from != controller {
                            session.on_foreign_datagram();
                            continue;
                        }
                        if r.arrived_ns.unwrap_or_else(sys::now_ns) > deadline {
                            session.close_period();
                        }
                        match session.on_controller_datagram(&buf[..r.len]) {
                            CommandOutcome::OnTime => {}
                            CommandOutcome::Stop => {
                                end = Some(SessionEnd::Stop);
                                break;
                            }
                            CommandOutcome::Stale | CommandOutcome::Malformed(_) => {}
                        }
                    }
                    Err(e) if e.kind() == io::ErrorKind::WouldBlock => break,
                    Err(e)
                        if matches!(
                            e.kind(),
                            io::ErrorKind::Interrupted | io::ErrorKind::ConnectionRefused
                        ) => {}
                    Err(e) => return Err(e.into()),
                }
            }
            // The plant is integrated (and the period logged) at the
            // deadline, not on the command's arrival.
            if now >= deadline {
                session.close_period();
                if session.integrate() {
                    push_log(&session, &mut log_dropped);
                }
            }
            if end.is_some() {
                break;
            }
            if let Some(sig) = signals::pending_signal() {
                report.signal = Some(sig);
                end = Some(SessionEnd::Signal);
                break;
            }
            if now >= next_tick && session.period_closed() && !session.integration_pending() {
                break;
            }
            let mut wake = next_tick;
            if !session.period_closed() || session.integration_pending() {
                wake = wake.min(deadline);
            }
            if let Some(&(due, _)) = queue.front() {
                wake = wake.min(due);
            }
            let now = sys::now_ns();
            if wake > now {
                let left = Duration::from_nanos(wake - now);
                if session.period_closed() {
                    match sys::wait_readable(&socket, left) {
                        Ok(_) => {}
                        Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                        Err(e) => return Err(e.into()),
                    }
                } else {
                    // Not listening while the period is open: the command
                    // is judged by its arrival stamp at the deadline, and a
                    // robot woken by it would run on the controller's time
                    // when the two share a core (the wake-up preempts the
                    // sender inside its send).
                    std::thread::sleep(left);
                }
            }
        }
    }
    report.faults.unsent_at_end = queue.len() as u64;
    if session.integrate() {
        push_log(&session, &mut log_dropped);
    }
    let last = session.stop_state();
    socket.send_to(&last.encode(version), controller)?;
    session.count_state_sent();
    report.end = end.unwrap_or(SessionEnd::Stop);
    report.counters = session.counters().clone();
    report.log_rows_dropped = log_dropped;
    drop(log_tx);
    finish_log(report, log)
}

fn send_out(
    socket: &UdpSocket,
    spoofer: &UdpSocket,
    to: SocketAddr,
    out: Outgoing,
    session: &mut RobotSession<impl VirtualPlant>,
    faults: &mut InjectedFaults,
) -> io::Result<()> {
    match out {
        Outgoing::State(b) => {
            socket.send_to(&b, to)?;
            session.count_state_sent();
        }
        Outgoing::WrongSize => {
            socket.send_to(b"garbage", to)?;
            faults.garbage_wrong_size += 1;
        }
        Outgoing::BadMagic(b) => {
            socket.send_to(&b, to)?;
            faults.garbage_bad_magic += 1;
        }
        Outgoing::NonFinite(b) => {
            socket.send_to(&b, to)?;
            faults.garbage_non_finite += 1;
        }
        Outgoing::Spoof(b) => {
            spoofer.send_to(&b, to)?;
            faults.garbage_spoofed += 1;
        }
    }
    Ok(())
}

fn finish_log(
    report: ServeReport,
    log: Option<(SyncSender<LogRow>, JoinHandle<io::Result<()>>)>,
) -> Result<ServeReport, ServeSimError> {
    if let Some((tx, handle)) = log {
        drop(tx);
        match handle.join() {
            Ok(Ok(())) => {}
            Ok(Err(source)) => {
                return Err(ServeSimError::Log {
                    path: "serve-sim log".into(),
                    source,
                })
            }
            Err(_) => {
                return Err(ServeSimError::Setting(
                    "serve-sim log writer panicked".into(),
                ))
            }
        }
    }
    Ok(report)
}

impl ServeReport {
    /// The report as one JSON line.
    pub fn to_json_line(&self) -> String {
        serde_json::to_string(self).unwrap_or_else(|e| format!("{{\"error\":\"{e}\"}}"))
    }
}

/// The sub-step of the virtual PUMA's RK4 integration, s (the plant
/// sub-step `simulate` uses by default).
pub const PUMA_SUBSTEP: f64 = 1e-3;

/// Parses a start pose: a named pose of the PUMA 560 (`qz`, `qr`, `qs`,
/// `qn`) or one comma-separated angle in rad per joint (at most 12; the
/// plant checks the count against its arm).
pub fn parse_pose(text: &str) -> Result<JointVector, ServeSimError> {
    use crate::robot::{QN, QR, QS, QZ};
    let named = match text {
        "qz" => Some(QZ),
        "qr" => Some(QR),
        "qs" => Some(QS),
        "qn" => Some(QN),
        _ => None,
    };
    if let Some(q) = named {
        return Ok(JointVector::from(q));
    }
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    if parts.len() > crate::robot::MAX_JOINTS {
        return Err(ServeSimError::Setting(format!(
            "--q0 `{text}`: expected qz, qr, qs, qn or one comma-separated angle in rad per joint"
        )));
    }
    let mut q = JointVector::zeros(parts.len());
    for (j, p) in parts.iter().enumerate() {
        q[j] = p
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| {
                ServeSimError::Setting(format!(
                    "--q0 `{text}`: angle {} `{p}` is not a finite number",
                    j + 1
                ))
            })?;
    }
    Ok(q)
}

/// The virtual PUMA 560: the arm of `robot::puma560` (with `payload_kg` at
/// the flange) at rest at `q0`, which must be inside the joint limits; with
/// `plant`, the plant of that configuration's `[plant]` table (friction law,
/// scales, payload, delay, torque noise) and `run.plant_step`, as
/// `simulate` builds it.
pub fn puma_plant(
    q0: JointVector,
    payload_kg: f64,
    plant: Option<&crate::config::Config>,
) -> Result<ArmPlant, ServeSimError> {
    if !(payload_kg.is_finite() && payload_kg >= 0.0) {
        return Err(ServeSimError::Setting(format!(
            "--payload-kg {payload_kg}: must be finite and ≥ 0"
        )));
    }
    let arm = match plant {
        Some(c) => Assembly::new(c, "--plant")
            .map_err(|e| ServeSimError::Setting(e.to_string()))?
            .plant_arm(),
        None => crate::robot::Arm::puma560().with_payload(payload_kg, nalgebra::Vector3::zeros()),
    };
    let (lo, hi) = arm.joint_limits();
    if q0.len() != arm.dof() {
        return Err(ServeSimError::Setting(format!(
            "--q0: {} angles given; the arm ({}) has {} joints",
            q0.len(),
            arm.name(),
            arm.dof()
        )));
    }
    for j in 0..q0.len() {
        if q0[j] < lo[j] || q0[j] > hi[j] {
            return Err(ServeSimError::Setting(format!(
                "--q0: joint {} at {} rad is outside its limits [{}, {}] rad",
                j + 1,
                q0[j],
                lo[j],
                hi[j]
            )));
        }
    }
    if let Some(c) = plant {
        if payload_kg > 0.0 {
            return Err(ServeSimError::Setting(
                "--payload-kg: give the payload in the --plant file's [plant] table instead"
                    .to_string(),
            ));
        }
        return Ok(ArmPlant::from_plant(Assembly::of_validated(c).plant(q0)));
    }
    Ok(ArmPlant::new(arm, q0, PUMA_SUBSTEP))
}
