//! The robot's session rules (docs/protocol.md) on the in-process robot with
//! a unit double-integrator plant, whose motion over a period has a closed
//! form: q(h) = q + q̇h + τh²/2, q̇(h) = q̇ + τh. Tolerance 1e-12 (a few
//! roundings of numbers of order 1).

use std::time::Duration;

use puma_mpc::hw::protocol::*;
use puma_mpc::hw::*;
use puma_mpc::robot::JointVector;

const H: f64 = 0.01;
const T: Duration = Duration::from_millis(10);

fn limits() -> [(f64, f64); 6] {
    [(-1.0, 1.0); 6]
}

fn settings() -> SessionSettings {
    SessionSettings {
        period: H,
        watchdog_periods: 5,
        encoder_only: false,
        noise_std: 0.0,
        seed: 1,
    }
}

fn robot() -> SimRobot<DoubleIntegratorPlant> {
    let q0 = JointVector::from([0.1, -0.2, 0.3, -0.4, 0.5, -0.6]);
    SimRobot::new(DoubleIntegratorPlant::new(q0, &limits()), settings())
}

fn next(r: &mut impl Robot) -> State {
    match r.next_state(T).unwrap() {
        Wait::State(s) => s,
        w => panic!("expected a State, got {w:?}"),
    }
}

fn enable(seq: u64, tau: [f64; 6]) -> Command {
    Command {
        flags: FLAG_ENABLE,
        seq,
        tau: JointVector::from(tau),
    }
}

fn close(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() <= 1e-12)
}

#[test]
fn states_carry_seq_time_and_the_closed_form_motion() {
    let mut r = robot();
    let s1 = r.connect(T).unwrap();
    assert_eq!((s1.seq, s1.t, s1.status), (1, 0.0, 0));
    assert_eq!(s1.qd.as_slice(), &[0.0; 6]);
    let tau = [1.0, -2.0, 3.0, -4.0, 5.0, -6.0];
    r.send(&enable(1, tau)).unwrap();
    let s2 = next(&mut r);
    assert_eq!(s2.seq, 2);
    assert!((s2.t - H).abs() < 1e-15);
    assert_eq!(s2.status, STATUS_ENABLED);
    let q2: [f64; 6] = std::array::from_fn(|j| s1.q[j] + 0.5 * tau[j] * H * H);
    let qd2: [f64; 6] = std::array::from_fn(|j| tau[j] * H);
    assert!(close(&s2.q, &q2) && close(&s2.qd, &qd2), "{s2:?}");
    // A second period with the same torque from the moving state.
    r.send(&enable(2, tau)).unwrap();
    let s3 = next(&mut r);
    let q3: [f64; 6] = std::array::from_fn(|j| q2[j] + qd2[j] * H + 0.5 * tau[j] * H * H);
    assert!(close(&s3.q, &q3));
    assert!((s3.t - 2.0 * H).abs() < 1e-15);
    assert_eq!(r.robot_counters().commands_on_time, 2);
    assert_eq!(r.robot_counters().deadline_misses, 0);
}

#[test]
fn enable_clear_holds_still_and_is_not_reported_enabled() {
    let mut r = robot();
    let s1 = r.connect(T).unwrap();
    let mut s = s1;
    for _ in 0..50 {
        r.send(&Command {
            flags: 0,
            seq: s.seq,
            tau: JointVector::repeat(6, 100.0),
        })
        .unwrap();
        s = next(&mut r);
        assert_eq!(s.status & STATUS_ENABLED, 0);
    }
    // Holding at rest at the hold pose: the holding law's torque is exactly 0.
    assert_eq!(s.q, s1.q);
    assert_eq!(s.qd.as_slice(), &[0.0; 6]);
}

#[test]
fn a_missed_deadline_holds_the_last_torque_and_is_counted() {
    let mut r = robot();
    let s1 = r.connect(T).unwrap();
    let tau = [0.5; 6];
    r.send(&enable(1, tau)).unwrap();
    let s2 = next(&mut r);
    let s3 = next(&mut r); // no command for State 2
    assert_eq!(r.robot_counters().deadline_misses, 1);
    assert_eq!(s3.status, STATUS_ENABLED);
    let q3: [f64; 6] = std::array::from_fn(|j| s1.q[j] + 0.5 * tau[j] * (2.0 * H) * (2.0 * H));
    assert!(close(&s3.q, &q3), "{:?} vs {:?}", s3.q, q3);
    assert_eq!(s2.seq + 1, s3.seq);
}

#[test]
fn the_watchdog_arms_at_the_first_enabled_command_and_trips_after_n_misses() {
    let mut r = robot();
    let mut s = r.connect(T).unwrap();
    // Unarmed: misses before any enabled command never trip it.
    for _ in 0..20 {
        s = next(&mut r);
    }
    assert_eq!(s.status, 0);
    assert_eq!(r.robot_counters().deadline_misses, 20);
    r.send(&enable(s.seq, [0.0; 6])).unwrap();
    // The answered period closes, then four misses, then a valid command:
    // the count restarts.
    for _ in 0..5 {
        s = next(&mut r);
        assert_eq!(s.status & STATUS_WATCHDOG_TRIPPED, 0);
    }
    r.send(&enable(s.seq, [0.0; 6])).unwrap();
    // The first call closes the answered period; the next four are misses 1–4.
    for i in 1..=5 {
        s = next(&mut r);
        assert_eq!(s.status & STATUS_WATCHDOG_TRIPPED, 0, "call {i}");
    }
    // The fifth consecutive miss trips it; the State after it says so.
    s = next(&mut r);
    assert_ne!(s.status & STATUS_WATCHDOG_TRIPPED, 0, "{s:?}");
    assert_eq!(s.status & STATUS_ENABLED, 0);
    assert_eq!(r.robot_counters().watchdog_trips, 1);
    // Torques are now ignored: the arm holds still where it was.
    let held = s.q;
    for _ in 0..30 {
        r.send(&enable(s.seq, [50.0; 6])).unwrap();
        s = next(&mut r);
    }
    assert!(close(&s.q, &held), "{:?} vs {held:?}", s.q);
    assert_ne!(s.status & STATUS_WATCHDOG_TRIPPED, 0);
    assert_eq!(r.robot_counters().watchdog_trips, 1);
}

#[test]
fn leaving_a_joint_limit_stops_there_and_ignores_torques() {
    let mut r = robot();
    let mut s = r.connect(T).unwrap();
    let mut tau = [0.0; 6];
    tau[2] = 200.0; // joint 3 from 0.3 rad towards its 1.0 rad limit
    let mut periods = 0;
    while s.status & STATUS_LIMIT_TRIPPED == 0 {
        r.send(&enable(s.seq, tau)).unwrap();
        s = next(&mut r);
        periods += 1;
        assert!(periods < 100, "never reached the limit");
    }
    assert_eq!(s.q[2], 1.0, "stopped at the limit");
    assert_eq!(s.qd.as_slice(), &[0.0; 6]);
    assert_eq!(s.status & STATUS_ENABLED, 0);
    // q3 = 0.3 + ½·200·(n h)² = 0.3 + 0.01 n² exceeds 1 first at n = 9.
    assert_eq!(periods, 9);
    for _ in 0..10 {
        r.send(&enable(s.seq, [-200.0; 6])).unwrap();
        s = next(&mut r);
    }
    assert_eq!(s.q[2], 1.0);
    assert_ne!(s.status & STATUS_LIMIT_TRIPPED, 0);
    assert_eq!(r.robot_counters().limit_trips, 1);
}

#[test]
fn stop_ends_the_session_whatever_its_seq_and_torques() {
    let mut r = robot();
    let s1 = r.connect(T).unwrap();
    r.send(&enable(1, [1.0; 6])).unwrap();
    let s2 = next(&mut r);
    r.send(&Command {
        flags: FLAG_STOP | FLAG_ENABLE,
        seq: 999,
        tau: JointVector::repeat(6, f64::NAN),
    })
    .unwrap();
    let last = next(&mut r);
    assert!(last.stopped());
    assert_eq!(last.seq, s2.seq + 1);
    assert_eq!(last.q, s2.q, "q unchanged");
    assert_eq!(last.qd.as_slice(), &[0.0; 6]);
    assert_eq!(last.status & STATUS_ENABLED, 0);
    assert_eq!(r.next_state(T).unwrap(), Wait::Timeout);
    let _ = s1;
}

#[test]
fn stale_and_malformed_commands_are_counted_and_not_applied() {
    let q0 = JointVector::zeros(6);
    let mut session = RobotSession::new(DoubleIntegratorPlant::new(q0, &limits()), settings());
    let s1 = session.begin_period();
    assert_eq!(s1.seq, 1);
    let big = [9.0; 6];
    assert_eq!(
        session.on_controller_datagram(&enable(0, big).encode(Version::V1)),
        CommandOutcome::Stale
    );
    assert_eq!(
        session.on_controller_datagram(&enable(2, big).encode(Version::V1)),
        CommandOutcome::Stale
    );
    assert!(matches!(
        // A real command cut short, so that only the size is wrong (the
        // codec checks the magic first, then the size).
        session.on_controller_datagram(&enable(1, big).encode(Version::V1)[..63]),
        CommandOutcome::Malformed(DecodeError::WrongSize { .. })
    ));
    let mut bad_magic = enable(1, big).encode(Version::V1);
    bad_magic.as_mut_bytes()[0] = b'X';
    assert!(matches!(
        session.on_controller_datagram(&bad_magic),
        CommandOutcome::Malformed(DecodeError::BadMagic { .. })
    ));
    let mut nan = enable(1, [0.0; 6]);
    nan.tau[3] = f64::NAN;
    assert!(matches!(
        session.on_controller_datagram(&nan.encode(Version::V1)),
        CommandOutcome::Malformed(DecodeError::NonFinite { .. })
    ));
    assert!(!session.period_closed());
    let tau = [0.25; 6];
    assert_eq!(
        session.on_controller_datagram(&enable(1, tau).encode(Version::V1)),
        CommandOutcome::OnTime
    );
    assert!(session.period_closed());
    // A duplicate of the on-time command is stale.
    assert_eq!(
        session.on_controller_datagram(&enable(1, big).encode(Version::V1)),
        CommandOutcome::Stale
    );
    let c = session.counters();
    assert_eq!((c.stale, c.malformed, c.commands_on_time), (3, 3, 1));
    let s2 = session.begin_period();
    assert!(close(&s2.q, &[0.5 * 0.25 * H * H; 6]));
}

#[test]
fn encoder_only_reports_nan_velocity_and_noise_is_seeded_gaussian() {
    let mut st = settings();
    st.encoder_only = true;
    st.noise_std = 1e-3;
    let q0 = JointVector::from([0.1, 0.2, 0.3, 0.4, 0.5, 0.6]);
    let mut a = RobotSession::new(DoubleIntegratorPlant::new(q0, &limits()), st.clone());
    let mut b = RobotSession::new(DoubleIntegratorPlant::new(q0, &limits()), st);
    let n = 4000;
    let (mut sum, mut sum2) = (0.0, 0.0);
    for _ in 0..n {
        let sa = a.begin_period();
        let sb = b.begin_period();
        assert!(sa.qd.iter().all(|v| v.is_nan()));
        assert_eq!(sa.q, sb.q, "same seed, same noise");
        for j in 0..6 {
            let e = sa.q[j] - q0[j];
            sum += e;
            sum2 += e * e;
        }
    }
    let m = (6 * n) as f64;
    let mean = sum / m;
    let std = (sum2 / m - mean * mean).sqrt();
    // Standard errors: mean σ/√m ≈ 6.5e-6, std σ/√(2m) ≈ 4.6e-6; allow 5 of them.
    assert!(mean.abs() < 5.0 * 1e-3 / m.sqrt(), "mean {mean}");
    assert!(
        (std - 1e-3).abs() < 5.0 * 1e-3 / (2.0 * m).sqrt(),
        "std {std}"
    );
    let last = a.stop_state();
    assert!(last.stopped() && last.qd.iter().all(|v| v.is_nan()));
}

/// The period a STOP answers ends the session; it is not a deadline miss.
/// serve-sim closes the open period at its deadline before sending its
/// last State, and counted that period as missed: one miss on every clean
/// run, in the count docs/run-hw.md calls the final word.
#[test]
fn the_period_a_stop_answers_is_not_a_deadline_miss() {
    let q0 = JointVector::from([0.1, -0.2, 0.3, -0.4, 0.5, -0.6]);
    let mut s = RobotSession::new(DoubleIntegratorPlant::new(q0, &limits()), settings());
    s.register(&Command::hello(6).encode(Version::V1)).unwrap();
    let st = s.begin_period();
    let answer = enable(st.seq, [0.0; 6]).encode(Version::V1);
    assert_eq!(s.on_controller_datagram(&answer), CommandOutcome::OnTime);
    s.integrate();
    let st = s.begin_period();
    let stop = Command::stop(st.seq, 6).encode(Version::V1);
    assert_eq!(s.on_controller_datagram(&stop), CommandOutcome::Stop);
    // What serve-sim does when the deadline passes after the STOP came.
    s.close_period();
    s.integrate();
    assert!(s.stop_state().stopped());
    let c = s.counters();
    assert_eq!(c.deadline_misses, 0, "{c:?}");
    assert_eq!(c.periods, c.commands_on_time, "{c:?}");
}
