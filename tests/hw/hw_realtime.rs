//! The `run-hw` loop (`run_session`) over the `Robot` trait: against the
//! in-process robot (lock-step, double-integrator plant) for every safety
//! trip, and against `serve_sim` / a hand-written fake robot on loopback for
//! the trips that need a network (silence, late answers, robot statuses).

use std::net::UdpSocket;
use std::time::{Duration, Instant};

use puma_mpc::hw::protocol::*;
use puma_mpc::hw::realtime::*;
use puma_mpc::hw::safety::*;
use puma_mpc::hw::serve_sim::{serve_sim, FaultSettings, ServeSimSettings, SessionEnd};
use puma_mpc::hw::*;
use puma_mpc::robot::JointVector;

const H: f64 = 0.01;

fn limits() -> SafetyLimits {
    SafetyLimits {
        joint_limits: vec![(-1.0, 1.0); 6],
        joint_limit_margin: 0.05,
        velocity_limit: JointVector::repeat(6, 5.0),
        torque_limit: JointVector::repeat(6, 500.0),
        tracking_error_limit: JointVector::repeat(6, 1.0),
        // Generous: a busy machine must not look like a silent robot.
        state_timeout_periods: 50,
        not_enabled_periods: 10,
        deadline_budget: 0.8,
        budget_policy: BudgetPolicy::Count,
        lost_periods_limit: 20,
    }
}

fn settings(samples: u64) -> LoopSettings {
    LoopSettings {
        period: H,
        samples,
        handshake_timeout: Duration::from_secs(2),
        realtime: false,
        limits: limits(),
    }
}

fn sim_robot(period: f64) -> SimRobot<DoubleIntegratorPlant> {
    SimRobot::new(
        DoubleIntegratorPlant::new(JointVector::repeat(6, 0.1), &[(-1.0, 1.0); 6]),
        SessionSettings {
            period,
            watchdog_periods: 5,
            encoder_only: false,
            noise_std: 0.0,
            seed: 0,
        },
    )
}

/// PD towards a fixed target on the double integrator.
#[derive(Debug)]
struct Pd {
    target: f64,
    kp: f64,
    kd: f64,
    steps: u64,
    spin: Duration,
}

impl Pd {
    fn new(target: f64) -> Self {
        Pd {
            target,
            kp: 100.0,
            kd: 20.0,
            steps: 0,
            spin: Duration::ZERO,
        }
    }
}

impl PeriodController for Pd {
    fn step(&mut self, _k: u64, m: &Measurement) -> Result<StepOutput, &'static str> {
        self.steps += 1;
        let t = Instant::now();
        while t.elapsed() < self.spin {}
        let qd = m.qd.unwrap_or(JointVector::zeros(6));
        Ok(StepOutput {
            tau: JointVector::from_fn(6, |j| self.kp * (self.target - m.q[j]) - self.kd * qd[j]),
            q_ref: JointVector::repeat(6, self.target),
            qd_estimate: qd,
        })
    }
}

/// Runs a session with a ready controller and nothing to prepare.
fn run<C: PeriodController>(
    robot: &mut impl Robot,
    s: &LoopSettings,
    mut c: C,
) -> Result<(LoopOutcome, C), LoopError> {
    run_session(robot, s, &mut c, |_| Ok(()), |_, ()| {}).map(|o| (o, c))
}

fn tripped(end: &LoopEnd) -> TripReason {
    match end {
        LoopEnd::Tripped { reason } => *reason,
        e => panic!("expected a trip, got {e:?}"),
    }
}

#[test]
fn a_session_runs_its_samples_then_stops() {
    let mut robot = sim_robot(H);
    let mut pd = Pd::new(0.3);
    let mut seen = None;
    let out = run_session(
        &mut robot,
        &settings(300),
        &mut pd,
        |s0| Ok(s0.q),
        |_, q0| seen = Some(q0),
    )
    .unwrap();
    assert_eq!(
        seen,
        Some(JointVector::repeat(6, 0.1)),
        "prepared for the robot's start pose"
    );
    assert_eq!(out.end, LoopEnd::Completed);
    assert_eq!(out.end.exit_code(), 0);
    assert_eq!(pd.steps, 300);
    assert_eq!(out.timing.len(), 300);
    assert!(out.hold_periods >= 1, "at least State 1 answered holding");
    assert_eq!(out.robot_period, H);
    // Every State was answered on time in lock-step; the last one is STOPPED.
    let c = robot.robot_counters();
    assert_eq!(c.commands_on_time, 300 + out.hold_periods);
    assert_eq!(c.deadline_misses, 0);
    assert!(out.last_state.unwrap().stopped());
    // k and seq advance together; the PD law converged on the plant.
    assert!(out.timing.windows(2).all(|w| w[1].seq == w[0].seq + 1));
    let q = robot.session().plant().q();
    assert!(q.iter().all(|v| (v - 0.3).abs() < 1e-3), "{q:?}");
}

#[test]
fn a_robot_with_another_period_is_refused_before_anything_is_enabled() {
    let mut robot = sim_robot(0.004);
    let err = run(&mut robot, &settings(100), Pd::new(0.3)).unwrap_err();
    match err {
        LoopError::PeriodMismatch { robot: r, config } => {
            assert!((r - 0.004).abs() < 1e-12 && config == H);
        }
        e => panic!("{e}"),
    }
    assert!(robot.session().is_stopped(), "STOP sent");
    assert_eq!(
        robot.session().plant().q(),
        JointVector::repeat(6, 0.1),
        "nothing moved"
    );
    assert_eq!(
        robot.counters().commands_sent,
        robot.robot_counters().commands_on_time
    );
}

#[test]
fn a_joint_approaching_its_limit_is_stopped_before_the_robot_trips() {
    let mut robot = sim_robot(H);
    // Target 0.97, inside the robot's 1.0 limit but inside the 0.05 margin.
    let (out, _) = run(&mut robot, &settings(500), Pd::new(0.97)).unwrap();
    match tripped(&out.end) {
        TripReason::JointLimit {
            joint,
            q,
            limit,
            margin,
        } => {
            assert_eq!((joint, limit, margin), (1, 1.0, 0.05));
            assert!(q > 0.95 && q < 1.0);
        }
        r => panic!("{r}"),
    }
    assert_eq!(out.end.exit_code(), 1);
    assert_eq!(robot.robot_counters().limit_trips, 0);
    assert!(out.last_state.unwrap().stopped());
}

#[test]
fn too_much_torque_is_never_sent() {
    let mut robot = sim_robot(H);
    let mut s = settings(100);
    s.limits.torque_limit = JointVector::repeat(6, 10.0); // the first step asks for 100·0.2 = 20 N·m
    let (out, _) = run(&mut robot, &s, Pd::new(0.3)).unwrap();
    match tripped(&out.end) {
        TripReason::Torque { joint, tau, limit } => {
            assert_eq!((joint, limit), (1, 10.0));
            assert!((tau - 20.0).abs() < 1e-12, "{tau}");
        }
        r => panic!("{r}"),
    }
    // Only the hold commands reached the robot; nothing was ever enabled.
    assert_eq!(robot.robot_counters().commands_on_time, out.hold_periods);
    assert_eq!(robot.session().plant().q(), JointVector::repeat(6, 0.1));
}

#[test]
fn a_large_tracking_error_stops_the_session() {
    let mut robot = sim_robot(H);
    let mut s = settings(100);
    s.limits.tracking_error_limit = JointVector::repeat(6, 0.1);
    let (out, pd) = run(&mut robot, &s, Pd::new(0.3)).unwrap();
    match tripped(&out.end) {
        TripReason::TrackingError {
            joint,
            error,
            limit,
        } => {
            assert_eq!((joint, limit), (1, 0.1));
            assert!((error - 0.2).abs() < 1e-12);
        }
        r => panic!("{r}"),
    }
    assert_eq!(pd.steps, 1);
}

#[test]
fn too_fast_a_joint_stops_the_session() {
    let mut robot = sim_robot(H);
    let mut s = settings(300);
    s.limits.velocity_limit = JointVector::repeat(6, 0.5); // the PD move peaks at about 0.2·10/e ≈ 0.74 rad/s
    let (out, _) = run(&mut robot, &s, Pd::new(0.3)).unwrap();
    match tripped(&out.end) {
        TripReason::Velocity { joint, qd, limit } => {
            assert_eq!((joint, limit), (1, 0.5));
            assert!(qd > 0.5 && qd < 0.6, "{qd}");
        }
        r => panic!("{r}"),
    }
    let line = out.end.describe();
    assert!(
        line.starts_with("stopped: joint 1 velocity") && !line.contains('\n'),
        "{line}"
    );
}

#[test]
fn the_deadline_budget_counts_or_stops_after_k_in_a_row() {
    // 3 ms steps against a budget of 0.2·10 ms = 2 ms.
    for policy in [BudgetPolicy::Count, BudgetPolicy::StopAfter(3)] {
        let mut robot = sim_robot(H);
        let mut s = settings(20);
        s.limits.deadline_budget = 0.2;
        s.limits.budget_policy = policy;
        let mut pd = Pd::new(0.3);
        pd.spin = Duration::from_millis(3);
        let (out, pd) = run(&mut robot, &s, pd).unwrap();
        match policy {
            BudgetPolicy::Count => {
                assert_eq!(out.end, LoopEnd::Completed);
                assert_eq!(out.budget_overruns, 20);
            }
            BudgetPolicy::StopAfter(_) => {
                assert!(matches!(
                    tripped(&out.end),
                    TripReason::DeadlineBudget { in_a_row: 3, .. }
                ));
                assert_eq!(pd.steps, 3);
            }
        }
        assert!(out.timing.iter().all(|r| r.compute_us >= 3000.0));
    }
}

#[test]
fn the_start_pose_is_prepared_while_the_robot_holds_still() {
    let mut robot = sim_robot(H);
    let mut pd = Pd::new(0.3);
    let out = run_session(
        &mut robot,
        &settings(10),
        &mut pd,
        |_| {
            std::thread::sleep(Duration::from_millis(50));
            Ok(())
        },
        |_, ()| {},
    )
    .unwrap();
    assert_eq!(out.end, LoopEnd::Completed);
    // Lock-step: the hold phase answered as many States as it took.
    assert!(out.hold_periods >= 2);
    let err = run_session(
        &mut sim_robot(H),
        &settings(10),
        &mut Pd::new(0.3),
        |_| Err::<(), _>("bad tuning".to_string()),
        |_, ()| {},
    )
    .unwrap_err();
    assert!(err.to_string().contains("bad tuning") && err.to_string().contains("STOP sent"));
}

fn serve(
    faults: FaultSettings,
    max_seconds: Option<f64>,
) -> (
    String,
    std::thread::JoinHandle<puma_mpc::hw::serve_sim::ServeReport>,
) {
    let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
    let url = format!("udp://{}", socket.local_addr().unwrap());
    let s = ServeSimSettings {
        session: SessionSettings {
            period: H,
            watchdog_periods: 100_000,
            encoder_only: true,
            noise_std: 0.0,
            seed: 0,
        },
        max_seconds: Some(max_seconds.unwrap_or(20.0)),
        faults,
        log: None,
    };
    let handle = std::thread::spawn(move || {
        let plant = DoubleIntegratorPlant::new(JointVector::repeat(6, 0.1), &[(-1.0, 1.0); 6]);
        serve_sim(socket, plant, &s).unwrap()
    });
    (url, handle)
}

#[test]
fn over_udp_a_session_completes_with_the_books_balanced() {
    let (url, handle) = serve(FaultSettings::default(), None);
    let mut robot = UdpRobot::open(&url, 6, Version::V1).unwrap();
    let mut s = settings(100);
    // A busy machine may make answers late for a while: not this test's subject.
    s.limits.not_enabled_periods = 1000;
    let (out, _) = run(&mut robot, &s, Pd::new(0.3)).unwrap();
    let report = handle.join().unwrap();
    assert_eq!(out.end, LoopEnd::Completed);
    assert_eq!(report.end, SessionEnd::Stop);
    let c = &report.counters;
    assert_eq!(
        c.commands_on_time + c.stale,
        out.link.commands_sent + out.link.hellos_sent - 1
    );
    // Slack estimates exist and are below 0.9·h.
    assert!(out.timing.iter().all(|r| r.slack_us <= 9000.0 + 1.0));
}

#[test]
fn a_robot_that_ends_the_session_itself_stops_the_loop() {
    let (url, handle) = serve(FaultSettings::default(), Some(0.3));
    let mut robot = UdpRobot::open(&url, 6, Version::V1).unwrap();
    let (out, _) = run(&mut robot, &settings(1000), Pd::new(0.3)).unwrap();
    let report = handle.join().unwrap();
    assert_eq!(report.end, SessionEnd::MaxSeconds);
    assert!(matches!(tripped(&out.end), TripReason::RobotStopped { .. }));
    assert!(out.last_state.unwrap().stopped());
}

#[test]
fn answers_that_always_arrive_late_are_noticed_as_torques_not_applied() {
    // States leave 9.5 ms after their tick; the deadline is 9 ms after it.
    let (url, handle) = serve(
        FaultSettings {
            delay_state_ms: 9.5,
            ..Default::default()
        },
        None,
    );
    let mut robot = UdpRobot::open(&url, 6, Version::V1).unwrap();
    let (out, _) = run(&mut robot, &settings(1000), Pd::new(0.3)).unwrap();
    let report = handle.join().unwrap();
    assert_eq!(
        tripped(&out.end),
        TripReason::RobotNotEnabled { periods: 10 }
    );
    assert_eq!(report.counters.commands_on_time, 0);
    assert_eq!(report.counters.watchdog_trips, 0);
    // Every command, hold or enabled, reached the robot late (stale). (A
    // constant delay is invisible to the controller's own slack estimate.)
    assert_eq!(
        report.counters.stale,
        out.link.commands_sent + out.link.hellos_sent - 1
    );
}

#[test]
fn a_robot_that_goes_silent_is_stopped_with_the_reason() {
    // A hand-written robot: answers the handshake, sends 30 States, then nothing.
    let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
    let url = format!("udp://{}", socket.local_addr().unwrap());
    let fake = std::thread::spawn(move || {
        let mut buf = [0u8; 256];
        let (_, ctrl) = socket.recv_from(&mut buf).unwrap();
        let t0 = Instant::now();
        for k in 1..=30u64 {
            let due = Duration::from_secs_f64((k - 1) as f64 * H);
            std::thread::sleep(due.saturating_sub(t0.elapsed()));
            let s = State {
                status: if k > 3 { STATUS_ENABLED } else { 0 },
                seq: k,
                t: (k - 1) as f64 * H,
                q: JointVector::repeat(6, 0.1),
                qd: JointVector::zeros(6),
            };
            socket.send_to(&s.encode(Version::V1), ctrl).unwrap();
        }
        // Then only listen, and report what came: the STOP must come.
        socket
            .set_read_timeout(Some(Duration::from_secs(2)))
            .unwrap();
        loop {
            let (n, _) = socket.recv_from(&mut buf).expect("STOP never came");
            let c = Command::decode_frame(&buf[..n]).unwrap();
            if c.stop_requested() {
                return (t0.elapsed(), c);
            }
        }
    });
    let mut robot = UdpRobot::open(&url, 6, Version::V1).unwrap();
    let mut s = settings(1000);
    s.limits.state_timeout_periods = 20;
    let (out, _) = run(&mut robot, &s, Pd::new(0.3)).unwrap();
    let (_, stop) = fake.join().unwrap();
    assert_eq!(
        tripped(&out.end),
        TripReason::NoState {
            periods: 20,
            last_seq: 30
        }
    );
    assert_eq!(stop.seq, 30);
    assert!(out
        .end
        .describe()
        .contains("no State from the robot for 20 periods"));
}
