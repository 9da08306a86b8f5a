//! UDP v1 on loopback: the library's `serve_sim` (in a thread, unit
//! double-integrator plant) against `UdpRobot`, with every fault injected
//! and the counts checked on both sides. Wall-clock tests: they assert
//! counts and correctness, never speed, and a late answer on a busy machine
//! is accounted for (on time + stale = sent) rather than assumed away.

use std::net::{SocketAddr, UdpSocket};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use puma_mpc::hw::protocol::*;
use puma_mpc::hw::serve_sim::{
    serve_sim, FaultSettings, ServeReport, ServeSimSettings, SessionEnd,
};
use puma_mpc::hw::*;
use puma_mpc::robot::JointVector;

const H: f64 = 0.005;

fn settings(faults: FaultSettings) -> ServeSimSettings {
    ServeSimSettings {
        session: SessionSettings {
            period: H,
            // Only the watchdog test wants it tight; elsewhere a busy machine
            // must not trip it.
            watchdog_periods: 1000,
            encoder_only: false,
            noise_std: 0.0,
            seed: 3,
        },
        // A bound on every test's length, should the controller side fail.
        max_seconds: Some(20.0),
        faults,
        log: None,
    }
}

fn start_robot_on(socket: UdpSocket, s: ServeSimSettings) -> JoinHandle<ServeReport> {
    std::thread::spawn(move || {
        let plant = DoubleIntegratorPlant::new(JointVector::repeat(6, 0.1), &[(-3.0, 3.0); 6]);
        serve_sim(socket, plant, &s).expect("serve_sim")
    })
}

fn start_robot(s: ServeSimSettings) -> (SocketAddr, JoinHandle<ServeReport>) {
    let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
    let addr = socket.local_addr().unwrap();
    (addr, start_robot_on(socket, s))
}

/// A PD law towards 0.3 rad on the double integrator, enabled.
fn pd(s: &State) -> Command {
    Command {
        flags: FLAG_ENABLE,
        seq: s.seq,
        tau: JointVector::from_fn(6, |j| 400.0 * (0.3 - s.q[j]) - 40.0 * s.qd[j]),
    }
}

struct Run {
    link: LinkCounters,
    states: Vec<State>,
    last: Option<State>,
    robot: ServeReport,
}

/// Answers `periods` States with `law`, then stops the session.
fn run(
    addr: SocketAddr,
    robot: JoinHandle<ServeReport>,
    periods: usize,
    mut law: impl FnMut(&State) -> Option<Command>,
) -> Run {
    let mut link = UdpRobot::open(&format!("udp://{addr}"), 6, Version::V1).unwrap();
    let mut s = link.connect(Duration::from_secs(2)).unwrap();
    let mut states = vec![s];
    while states.len() < periods {
        if let Some(c) = law(&s) {
            link.send(&c).unwrap();
        }
        match link.next_state(Duration::from_secs(1)).unwrap() {
            Wait::State(n) => {
                assert!(n.seq > s.seq, "seq must increase");
                s = n;
                states.push(s);
            }
            w => panic!("no State: {w:?}"),
        }
    }
    let last = link.stop(Duration::from_secs(1)).unwrap();
    let robot = robot.join().unwrap();
    Run {
        link: link.counters().clone(),
        states,
        last,
        robot,
    }
}

/// The accounting every session must satisfy, faults or not.
fn check_books(r: &Run) {
    let (l, c, f) = (&r.link, &r.robot.counters, &r.robot.faults);
    assert_eq!(r.robot.end, SessionEnd::Stop);
    let last = r.last.expect("the last STOPPED State");
    assert!(last.stopped());
    // Every command the controller sent reached the robot (loopback) and was
    // either on time or stale; hellos after the first are stale too.
    assert_eq!(
        c.commands_on_time + c.stale,
        l.commands_sent + l.hellos_sent - 1,
        "{l:?} {c:?}"
    );
    assert_eq!(c.malformed, 0);
    assert_eq!(c.periods, c.commands_on_time + c.deadline_misses);
    // Every State datagram sent was received and either accepted or ignored.
    assert_eq!(
        c.states_sent,
        l.states_accepted + l.stale + l.superseded,
        "{l:?} {c:?}"
    );
    // Seqs the controller never saw are exactly the dropped ones, and those
    // still queued (delayed) when the session ended.
    assert_eq!(l.missing, f.dropped_states + f.unsent_at_end, "{l:?} {f:?}");
    assert_eq!(l.wrong_size, f.garbage_wrong_size);
    assert_eq!(l.bad_magic, f.garbage_bad_magic);
    assert_eq!(l.non_finite, f.garbage_non_finite);
    assert_eq!(l.foreign, f.garbage_spoofed);
    assert!(last.seq > r.states.last().unwrap().seq);
}

#[test]
fn a_clean_session_balances_on_both_sides() {
    let (addr, robot) = start_robot(settings(FaultSettings::default()));
    let r = run(addr, robot, 200, |s| Some(pd(s)));
    check_books(&r);
    assert_eq!(r.link.hellos_sent, 1);
    // Nothing but (under load) superseded or stale States may be ignored.
    assert_eq!(
        r.link.ignored(),
        r.link.stale + r.link.superseded,
        "{:?}",
        r.link
    );
    assert_eq!(r.robot.faults, Default::default());
    // Times are (seq − 1)·h exactly as the robot computes them.
    for s in &r.states {
        assert_eq!(s.t, (s.seq - 1) as f64 * H);
    }
    // The PD law converged towards 0.3 on the robot: the commands were applied.
    let q = r.states.last().unwrap().q;
    assert!(q.iter().all(|v| (v - 0.3).abs() < 0.02), "{q:?}");
}

#[test]
fn dropped_states_are_skipped_and_the_newest_is_answered() {
    let (addr, robot) = start_robot(settings(FaultSettings {
        drop_state: 0.05,
        ..Default::default()
    }));
    let r = run(addr, robot, 400, |s| Some(pd(s)));
    check_books(&r);
    let dropped = r.robot.faults.dropped_states;
    assert!(dropped >= 5, "5 % of 400 States: {dropped}");
    // Each dropped State cost the robot one period without a command.
    assert!(r.robot.counters.deadline_misses >= dropped);
    assert_eq!(r.robot.counters.watchdog_trips, 0);
    // Seqs skipped by the controller: the dropped ones, and (busy machine)
    // those it found superseded by a newer State already waiting.
    let gaps: u64 = r.states.windows(2).map(|w| w[1].seq - w[0].seq - 1).sum();
    assert_eq!(gaps, dropped + r.link.superseded);
}

#[test]
fn duplicated_states_are_ignored_as_stale() {
    let (addr, robot) = start_robot(settings(FaultSettings {
        dup_state: 0.2,
        ..Default::default()
    }));
    let r = run(addr, robot, 300, |s| Some(pd(s)));
    check_books(&r);
    let dup = r.robot.faults.duplicated_states;
    assert!(dup >= 20, "{dup}");
    // A repeated seq is stale wherever it is read; superseded only counts
    // distinct newer States queued together (a busy controller).
    assert_eq!(r.link.stale, dup);
    assert_eq!(r.link.missing, 0);
}

#[test]
fn garbage_and_a_spoofing_sender_are_ignored_and_counted_by_kind() {
    let (addr, robot) = start_robot(settings(FaultSettings {
        garbage_every: 3,
        ..Default::default()
    }));
    let r = run(addr, robot, 300, |s| Some(pd(s)));
    check_books(&r);
    let f = &r.robot.faults;
    let total =
        f.garbage_wrong_size + f.garbage_bad_magic + f.garbage_non_finite + f.garbage_spoofed;
    assert!(total >= 90, "{f:?}");
    assert!(f.garbage_spoofed >= 20 && f.garbage_non_finite >= 20);
    // None of the spoofed far-future seqs was accepted.
    assert!(r.states.iter().all(|s| s.seq < 1_000_000));
    let gaps: u64 = r.states.windows(2).map(|w| w[1].seq - w[0].seq - 1).sum();
    assert_eq!(gaps, r.link.superseded);
}

#[test]
fn delayed_states_still_get_answers_in_time() {
    let (addr, robot) = start_robot(settings(FaultSettings {
        delay_state_ms: 1.5,
        ..Default::default()
    }));
    let r = run(addr, robot, 200, |s| Some(pd(s)));
    check_books(&r);
    // Every State but the last STOPPED one went out late.
    assert_eq!(
        r.robot.faults.delayed_states,
        r.robot.counters.states_sent - 1
    );
}

#[test]
fn states_delayed_past_the_deadline_get_stale_answers_and_no_torque() {
    // 6 ms after the tick, with the deadline at 4.5 ms: every answer is late.
    let (addr, robot) = start_robot(settings(FaultSettings {
        delay_state_ms: 6.0,
        ..Default::default()
    }));
    let r = run(addr, robot, 100, |s| Some(pd(s)));
    check_books(&r);
    assert_eq!(r.robot.counters.commands_on_time, 0);
    assert_eq!(r.robot.counters.stale, r.link.commands_sent);
    // Never enabled, so the watchdog never armed, and the arm held still.
    assert_eq!(r.robot.counters.watchdog_trips, 0);
    assert!(r
        .states
        .iter()
        .all(|s| s.status & STATUS_ENABLED == 0 && s.q.as_slice() == [0.1; 6]));
}

#[test]
fn commands_from_a_second_sender_are_foreign_and_not_applied() {
    let (addr, robot) = start_robot(settings(FaultSettings::default()));
    let intruder = UdpSocket::bind("127.0.0.1:0").unwrap();
    let mut sent = 0;
    let mut calls = 0;
    let r = run(addr, robot, 200, |s| {
        calls += 1;
        if calls % 20 == 0 {
            // A valid, enabled command for the open period, plus junk.
            let cmd = Command {
                flags: FLAG_ENABLE | FLAG_STOP,
                seq: s.seq,
                tau: JointVector::repeat(6, 1e3),
            };
            intruder.send_to(&cmd.encode(Version::V1), addr).unwrap();
            intruder.send_to(b"junk", addr).unwrap();
            sent += 2;
        }
        // The controller holds still (ENABLE clear).
        Some(Command {
            flags: 0,
            seq: s.seq,
            tau: JointVector::zeros(6),
        })
    });
    check_books(&r);
    assert_eq!(r.robot.counters.foreign, sent);
    assert!(sent >= 18);
    assert!(
        r.states.iter().all(|s| s.q.as_slice() == [0.1; 6]),
        "intruder's torque applied"
    );
}

#[test]
fn the_hello_is_resent_until_a_late_robot_answers() {
    let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
    let addr = socket.local_addr().unwrap();
    let starter = std::thread::spawn(move || {
        // The robot's port exists but nobody reads it for 350 ms: the hellos queue up.
        std::thread::sleep(Duration::from_millis(350));
        start_robot_on(socket, settings(FaultSettings::default()))
    });
    let mut link = UdpRobot::open(&format!("udp://{addr}"), 6, Version::V1).unwrap();
    let t = Instant::now();
    let first = link.connect(Duration::from_secs(3)).unwrap();
    assert!(t.elapsed() >= Duration::from_millis(300));
    assert_eq!(first.seq, 1);
    let hellos = link.counters().hellos_sent;
    assert!((4..=6).contains(&hellos), "one per 100 ms: {hellos}");
    link.send(&pd(&first)).unwrap();
    let robot = starter.join().unwrap();
    link.stop(Duration::from_secs(1)).unwrap();
    let report = robot.join().unwrap();
    // The first hello registered; the others were stale.
    assert_eq!(report.counters.stale, hellos - 1);
    assert_eq!(report.unregistered, 0);
}

#[test]
fn a_robot_that_never_answers_is_a_clear_error_after_the_timeout() {
    let silent = UdpSocket::bind("127.0.0.1:0").unwrap();
    let addr = silent.local_addr().unwrap();
    let mut link = UdpRobot::open(&format!("udp://{addr}"), 6, Version::V1).unwrap();
    let t = Instant::now();
    let err = link.connect(Duration::from_millis(350)).unwrap_err();
    let waited = t.elapsed();
    assert!(waited >= Duration::from_millis(350) && waited < Duration::from_secs(3));
    match &err {
        LinkError::NoAnswer { hellos, .. } => assert!((4..=5).contains(hellos), "{hellos}"),
        e => panic!("{e}"),
    }
    assert!(err.to_string().contains(&addr.to_string()));
    // The hellos did go out, each a 64-byte seq-0 command.
    silent.set_nonblocking(true).unwrap();
    let mut buf = [0u8; 256];
    let mut n_hellos = 0;
    while let Ok((n, _)) = silent.recv_from(&mut buf) {
        assert_eq!(Command::decode(&buf[..n]).unwrap(), Command::hello(6));
        n_hellos += 1;
    }
    assert_eq!(n_hellos, link.counters().hellos_sent);
}

#[test]
fn a_controller_that_goes_quiet_trips_the_watchdog() {
    let mut s = settings(FaultSettings::default());
    s.session.watchdog_periods = 5;
    let (addr, robot) = start_robot(s);
    let mut answered = 0;
    let r = run(addr, robot, 60, |s| {
        answered += 1;
        (answered <= 10).then(|| pd(s))
    });
    check_books(&r);
    assert_eq!(r.robot.counters.watchdog_trips, 1);
    let first_trip = r
        .states
        .iter()
        .position(|s| s.status & STATUS_WATCHDOG_TRIPPED != 0)
        .unwrap();
    // Ten answers, the last to State s10, then 5 missed periods: State
    // s10 + 6 carries the trip (s10 = 10 unless a busy controller skipped
    // superseded States). Were some of the ten answers late, it tripped no
    // later: earlier if the late ones were the last, at s10 + 6 if the last
    // was on time.
    let trip_seq = r.states[first_trip].seq;
    let s10 = r.states[9].seq;
    if r.robot.counters.commands_on_time == 10 {
        // The State before the first tripped one seen came before s10 + 6
        // (States in between may have been superseded on a busy machine).
        let before = r.states[first_trip - 1].seq;
        assert!(
            before < s10 + 6 && s10 + 6 <= trip_seq,
            "{before} {s10} {trip_seq}"
        );
        if r.link.superseded == 0 {
            assert_eq!(trip_seq, s10 + 6);
        }
    } else {
        assert!(trip_seq <= s10 + 6 && trip_seq > 1, "{trip_seq} {s10}");
    }
    assert!(r.states[first_trip..]
        .iter()
        .all(|s| s.status & STATUS_ENABLED == 0));
}

#[test]
fn bad_robot_addresses_are_refused_with_a_reason() {
    for (url, why) in [
        ("tcp://127.0.0.1:5", "scheme"),
        ("udp://127.0.0.1", "port"),
        ("udp://:5", "host"),
        ("udp://127.0.0.1:http", "port"),
        ("udp://127.0.0.1:0", "port 0"),
        ("udp://[::1]:5", "IPv4"),
    ] {
        match UdpRobot::open(url, 6, Version::V1) {
            Err(e @ LinkError::BadAddress { .. }) => {
                let m = e.to_string();
                assert!(m.contains(url) && m.contains(why), "{m}");
            }
            Err(e) => panic!("{url}: {e:?}"),
            Ok(_) => panic!("{url} accepted"),
        }
    }
}
