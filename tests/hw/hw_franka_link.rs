//! `FrankaRobot` (src/hw/franka/link.rs) against the fake FCI of
//! tests/common/fake_fci.rs, which can be made to do what franka-sim
//! cannot: a Move accepted whose torque control never shows, bogus
//! message_ids, a response with another request's id, a StopMove never
//! answered. Also the robot URL's parsing.

use std::net::SocketAddr;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use crate::fake_fci::{start, Fake, Script};
use puma_mpc::hw::franka::link::parse_franka_url;
use puma_mpc::hw::franka::{FrankaRobot, FrankaSettings};
use puma_mpc::hw::link::{robot_scheme, RobotScheme};
use puma_mpc::hw::protocol::FLAG_ENABLE;
use puma_mpc::hw::{Command, LinkError, Robot, State, Wait};
use puma_mpc::robot::JointVector;

fn settings() -> FrankaSettings {
    FrankaSettings {
        torque_rate_limit: 1000.0,
        effort_limit: [87.0; 7],
    }
}

fn open(fake: &Fake) -> FrankaRobot {
    FrankaRobot::open(&fake.url, false, settings()).unwrap().0
}

fn next(link: &mut FrankaRobot) -> Result<State, LinkError> {
    let t = Instant::now();
    loop {
        match link.next_state(Duration::from_millis(100))? {
            Wait::State(s) => return Ok(s),
            _ => assert!(t.elapsed() < Duration::from_secs(2), "no State"),
        }
    }
}

fn enabled(seq: u64) -> Command {
    Command {
        flags: FLAG_ENABLE,
        seq,
        tau: JointVector::zeros(7),
    }
}

/// What the fake server has seen by now, once it has had time to see it.
fn stop_moves_seen(fake: &Fake, at_least: u32) -> u32 {
    let t = Instant::now();
    loop {
        let n = fake.shared.stop_moves.load(Ordering::SeqCst);
        if n >= at_least || t.elapsed() > Duration::from_secs(2) {
            return n;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

// ---------------------------------------------------------------------
// Review item 2: STOP after a Move the robot accepted.

/// The robot accepted Move, but torque control never showed within the
/// wait: the motion may be running on its side, and StopMove goes out.
/// Before, stop() saw no motion, sent nothing, and counted a STOP sent.
#[test]
fn a_move_accepted_whose_torque_control_never_shows_is_stopped() {
    let fake = start(Script {
        never_torque: true,
        ..Script::default()
    });
    let mut link = open(&fake);
    link.connect(Duration::from_secs(1)).unwrap();
    let e = link.begin(Duration::from_millis(200)).unwrap_err();
    assert!(
        e.to_string().contains("external torque control to start"),
        "{e}"
    );
    link.stop(Duration::from_millis(500)).unwrap();
    assert_eq!(stop_moves_seen(&fake, 1), 1, "StopMove reached the robot");
    assert_eq!(link.counters().stops_sent, 1);
}

/// The same link dropped without stop() (an error's way out): Drop sends
/// StopMove. Before, Drop too required the motion to have been seen.
#[test]
fn a_link_dropped_after_move_was_accepted_sends_stop_move() {
    let fake = start(Script {
        never_torque: true,
        ..Script::default()
    });
    let mut link = open(&fake);
    link.connect(Duration::from_secs(1)).unwrap();
    assert!(link.begin(Duration::from_millis(200)).is_err());
    drop(link);
    assert_eq!(stop_moves_seen(&fake, 1), 1, "StopMove reached the robot");
}

/// No Move, nothing to stop: nothing sent, and none counted as sent.
#[test]
fn without_a_move_stop_sends_nothing_and_counts_nothing() {
    let fake = start(Script::default());
    let mut link = open(&fake);
    link.connect(Duration::from_secs(1)).unwrap();
    assert!(link.stop(Duration::from_millis(500)).unwrap().is_none());
    assert_eq!(link.counters().stops_sent, 0);
    drop(link);
    std::thread::sleep(Duration::from_millis(50));
    assert_eq!(fake.shared.stop_moves.load(Ordering::SeqCst), 0);
}

/// A motion that runs: StopMove once, counted once.
#[test]
fn a_running_motion_is_stopped_once() {
    let fake = start(Script::default());
    let mut link = open(&fake);
    link.connect(Duration::from_secs(1)).unwrap();
    let s = link.begin(Duration::from_secs(1)).unwrap().unwrap();
    link.send(&enabled(s.seq)).unwrap();
    next(&mut link).unwrap();
    link.stop(Duration::from_millis(500)).unwrap();
    drop(link);
    assert_eq!(stop_moves_seen(&fake, 1), 1);
    std::thread::sleep(Duration::from_millis(50));
    assert_eq!(fake.shared.stop_moves.load(Ordering::SeqCst), 1);
}

// ---------------------------------------------------------------------
// Review item 3: how far a message_id may jump.

/// One bogus message_id 10⁶ ahead mid-motion is ignored and counted; the
/// motion goes on. Before, it was believed and ended the run as "lost
/// cycles" (10⁶ of them in a row), the wrong reason.
#[test]
fn a_bogus_message_id_mid_motion_is_ignored_and_counted() {
    let fake = start(Script {
        bogus: Some((300, 1_000_300)),
        ..Script::default()
    });
    let mut link = open(&fake);
    link.connect(Duration::from_secs(1)).unwrap();
    let mut s = link.begin(Duration::from_secs(1)).unwrap().unwrap();
    let first = s.seq;
    for _ in 0..400 {
        link.send(&enabled(s.seq)).unwrap();
        let n = next(&mut link).unwrap();
        assert!(
            n.seq > s.seq && n.seq - s.seq < 1000,
            "{} after {}",
            n.seq,
            s.seq
        );
        s = n;
    }
    assert!(
        s.seq - first < 1000,
        "seq moved with the bogus id: {}",
        s.seq
    );
    assert_eq!(link.counters().seq_jumps, 1);
    let report = link.franka_report();
    assert!(report.lost_in_a_row_max < 20, "{report:?}");
    link.stop(Duration::from_millis(500)).unwrap();
}

/// Before the motion, a bogus message_id moved seq and t (they follow the
/// id) silently; it is ignored and counted.
#[test]
fn a_bogus_message_id_before_the_motion_moves_neither_seq_nor_t() {
    let fake = start(Script {
        bogus: Some((100, 5_000_000)),
        ..Script::default()
    });
    let mut link = open(&fake);
    let mut s = link.connect(Duration::from_secs(1)).unwrap();
    let t = Instant::now();
    while t.elapsed() < Duration::from_millis(300) {
        let n = next(&mut link).unwrap();
        assert!(n.seq - s.seq < 1000, "{} after {}", n.seq, s.seq);
        assert!(n.t < 10.0, "t = {}", n.t);
        s = n;
    }
    assert_eq!(link.counters().seq_jumps, 1);
}

/// Every message_id from the 100th on jumps (×1000): none is believed,
/// and after a few in a row the session ends naming them.
#[test]
fn message_ids_that_keep_jumping_end_the_session_with_their_reason() {
    let fake = start(Script {
        id: |n| if n < 100 { n } else { n * 1000 },
        ..Script::default()
    });
    let mut link = open(&fake);
    link.connect(Duration::from_secs(1)).unwrap();
    let t = Instant::now();
    let e = loop {
        match link.next_state(Duration::from_millis(100)) {
            Ok(Wait::State(s)) => assert!(s.seq < 1000, "believed: {s:?}"),
            Ok(_) => {}
            Err(e) => break e,
        }
        assert!(t.elapsed() < Duration::from_secs(2), "never refused");
    };
    assert!(matches!(e, LinkError::SeqJumps { .. }), "{e}");
    assert!(e.to_string().contains("States in a row"), "{e}");
}

/// A stream that really moves on (States lost to the network or a full
/// socket buffer) is believed once the next State goes on from the jump.
#[test]
fn a_stream_that_really_jumps_is_followed() {
    let fake = start(Script {
        id: |n| if n < 100 { n } else { n + 500 },
        ..Script::default()
    });
    let mut link = open(&fake);
    let mut s = link.connect(Duration::from_secs(1)).unwrap();
    let t = Instant::now();
    while s.seq < 700 {
        s = next(&mut link).unwrap();
        assert!(t.elapsed() < Duration::from_secs(3), "stuck at {}", s.seq);
    }
    assert_eq!(link.counters().seq_jumps, 0);
}

// ---------------------------------------------------------------------
// Review item 4: responses that are not the one waited for.

/// A Connect response with another request's id is named as such at once.
/// Before, it was skipped, and the link said "no Connect response within
/// 3.0 s".
#[test]
fn a_response_with_another_requests_id_is_named() {
    let fake = start(Script {
        connect_wrong_id: true,
        ..Script::default()
    });
    let t = Instant::now();
    let e = FrankaRobot::open(&fake.url, false, settings())
        .err()
        .expect("refused");
    let said = e.to_string();
    assert!(
        said.contains("Connect (request 0) answered by a Connect response to request 7"),
        "{said}"
    );
    assert!(!said.contains("within"), "{said}");
    assert!(t.elapsed() < Duration::from_secs(2), "{:?}", t.elapsed());
}

/// A StopMove never answered: the wait named is the one it had (100 ms),
/// not the 3 s of a request.
#[test]
fn an_unanswered_stop_move_names_the_wait_it_had() {
    let fake = start(Script {
        silent_stop: true,
        ..Script::default()
    });
    let mut link = open(&fake);
    link.connect(Duration::from_secs(1)).unwrap();
    let s = link.begin(Duration::from_secs(1)).unwrap().unwrap();
    link.send(&enabled(s.seq)).unwrap();
    let e = link.stop(Duration::from_millis(100)).unwrap_err();
    assert!(
        e.to_string().contains("no StopMove response within 100 ms"),
        "{e}"
    );
    assert_eq!(link.counters().stops_sent, 1);
}

// ---------------------------------------------------------------------
// Review item 5: robot URLs.

#[test]
fn bracketed_ipv6_hosts_parse() {
    let a = parse_franka_url("franka://[::1]").unwrap();
    assert_eq!(a.addr, "[::1]:1337".parse::<SocketAddr>().unwrap());
    let a = parse_franka_url("franka://[::1]:1400/").unwrap();
    assert_eq!(a.addr, "[::1]:1400".parse::<SocketAddr>().unwrap());
    let a = parse_franka_url("franka://127.0.0.1:1400").unwrap();
    assert_eq!(a.addr, "127.0.0.1:1400".parse::<SocketAddr>().unwrap());
    for (url, needle) in [
        ("franka://::1", "brackets"),
        ("franka://[::1", "`]`"),
        ("franka://[nope]", "not an IPv6 address"),
        ("franka://[::1]x", "expected :PORT"),
        ("franka://[::1]:0", "not a number in 1..65535"),
        ("franka://127.0.0.1:x", "the port `x`"),
    ] {
        let e = parse_franka_url(url).unwrap_err().to_string();
        assert!(e.contains(needle), "{url}: {e}");
    }
}

#[test]
fn a_url_of_no_robot_kind_is_told_the_kinds_there_are() {
    assert_eq!(robot_scheme("udp://127.0.0.1:5").unwrap(), RobotScheme::Udp);
    assert_eq!(robot_scheme("franka://[::1]").unwrap(), RobotScheme::Franka);
    assert_eq!(robot_scheme("sim://").unwrap(), RobotScheme::Sim);
    for (url, needle) in [
        ("FRANKA://127.0.0.1", "lower case, franka://"),
        ("sim://x", "sim:// takes nothing after it"),
        ("franka:127.0.0.1", "`franka:` needs `//`"),
        ("tcp://127.0.0.1:5", "`tcp://` is not a robot's scheme"),
        ("127.0.0.1", "no scheme"),
    ] {
        let e = robot_scheme(url).unwrap_err().to_string();
        assert!(e.contains(needle), "{url}: {e}");
        for scheme in ["udp://", "franka://", "sim://"] {
            assert!(e.contains(scheme), "{url}: {e}");
        }
    }
}
