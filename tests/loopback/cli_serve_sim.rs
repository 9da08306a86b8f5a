//! `puma-mpc serve-sim` as a process: a session with the library's
//! `UdpRobot` as the controller, counts read back from the JSON line,
//! SIGTERM, the log, and the flag errors. Every process is bounded by
//! `--max-seconds` and killed on drop.

use std::net::UdpSocket;
use std::process::Command;
use std::time::Duration;

use puma_mpc::hw::protocol::{Command as Cmd, Version, FLAG_ENABLE};
use puma_mpc::hw::*;
use puma_mpc::robot::{puma560, JointVector};

use crate::served;
use served::Served;

/// Starts serve-sim on a free port; returns the process and its address.
fn serve(extra: &[&str]) -> (Served, String) {
    let served = Served::start("20", extra);
    let addr = served.addr.clone();
    (served, addr)
}

/// Gravity compensation with a little damping: the arm stays where it is.
fn hold_with_gravity(s: &puma_mpc::hw::State) -> Cmd {
    let tau = puma560().gravity_load(&s.q) - s.qd * 5.0;
    Cmd {
        flags: FLAG_ENABLE,
        seq: s.seq,
        tau,
    }
}

#[test]
fn a_session_with_the_process_balances_its_books() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("robot.csv");
    let (p, addr) = serve(&["--q0", "qn", "--log", log.to_str().unwrap()]);
    let intruder = UdpSocket::bind("127.0.0.1:0").unwrap();
    let mut link = UdpRobot::open(&format!("udp://{addr}"), 6, Version::V1).unwrap();
    let mut s = link.connect(Duration::from_secs(5)).unwrap();
    for k in 0..100 {
        if k % 25 == 0 {
            intruder
                .send_to(&Cmd::stop(s.seq, 6).encode(Version::V1), &addr)
                .unwrap();
        }
        link.send(&hold_with_gravity(&s)).unwrap();
        match link.next_state(Duration::from_secs(1)).unwrap() {
            Wait::State(n) => s = n,
            w => panic!("{w:?}"),
        }
    }
    let last = link
        .stop(Duration::from_secs(1))
        .unwrap()
        .expect("STOPPED State");
    let (code, j) = p.finish();
    assert_eq!(code, 0);
    assert_eq!(j["end"], "stop");
    let l = link.counters();
    let n = |k: &str| j[k].as_u64().unwrap();
    assert_eq!(n("foreign"), 4, "the intruder's STOPs were ignored");
    assert_eq!(
        n("commands_on_time") + n("stale"),
        l.commands_sent + l.hellos_sent - 1
    );
    assert_eq!(n("states_sent"), l.states_accepted + l.stale + l.superseded);
    assert_eq!(n("malformed"), 0);
    assert_eq!(n("watchdog_trips") + n("limit_trips"), 0);
    assert!(last.stopped() && last.qd.as_slice() == [0.0; 6]);
    // Held by gravity compensation: the arm stayed at qn.
    let qn = JointVector::from(puma_mpc::robot::QN);
    assert!((last.q - qn).amax() < 1e-3, "{:?}", last.q);
    // One log row per closed period.
    let rows = std::fs::read_to_string(&log).unwrap();
    let mut lines = rows.lines();
    assert!(lines.next().unwrap().starts_with("seq,t,q1,"));
    assert_eq!(lines.count() as u64, n("periods"));
}

#[test]
fn sigterm_ends_the_session_with_a_last_stopped_state_and_exit_143() {
    let (p, addr) = serve(&["--encoder-only"]);
    let mut link = UdpRobot::open(&format!("udp://{addr}"), 6, Version::V1).unwrap();
    let mut s = link.connect(Duration::from_secs(5)).unwrap();
    let pid = p.pid();
    let mut last = None;
    for k in 0..500 {
        if k == 30 {
            // SAFETY: sending a signal to our own child process.
            unsafe { libc::kill(pid, libc::SIGTERM) };
        }
        link.send(&Cmd {
            flags: 0,
            seq: s.seq,
            tau: JointVector::zeros(6),
        })
        .unwrap();
        match link.next_state(Duration::from_secs(1)).unwrap() {
            Wait::State(n) if n.stopped() => {
                last = Some(n);
                break;
            }
            Wait::State(n) => s = n,
            w => panic!("{w:?}"),
        }
    }
    let last = last.expect("a STOPPED State after SIGTERM");
    assert!(last.qd.iter().all(|v| v.is_nan()), "encoder-only: qd NaN");
    let (code, j) = p.finish();
    assert_eq!(code, 143);
    assert_eq!(j["end"], "signal");
    assert_eq!(j["signal"], 15);
}

#[test]
fn without_a_controller_it_gives_up_after_max_seconds() {
    let out = Command::new(env!("CARGO_BIN_EXE_puma-mpc"))
        .args(["serve-sim", "--bind", "127.0.0.1:0", "--max-seconds", "0.3"])
        .output()
        .unwrap();
    assert!(out.status.success());
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(j["end"], "no-controller");
    assert_eq!(j["states_sent"], 0);
}

#[test]
fn bad_flags_are_one_line_errors_with_exit_2() {
    for (args, needle) in [
        (&["--period", "0"][..], "--period"),
        (&["--drop-state", "1.5"][..], "--drop-state"),
        (&["--dup-state", "-0.1"][..], "--dup-state"),
        (&["--delay-state-ms", "nan"][..], "--delay-state-ms"),
        (&["--watchdog", "0"][..], "--watchdog"),
        (&["--q0", "qx"][..], "--q0"),
        (&["--q0", "0,-1,0,0,0,0"][..], "joint 2"),
        (&["--payload-kg", "-2"][..], "--payload-kg"),
        (&["--noise-std", "-1"][..], "--noise-std"),
        (&["--max-seconds", "0"][..], "--max-seconds"),
        (&["--bind", "[::1]:5"][..], "IPv4"),
    ] {
        let bind: &[&str] = if args.contains(&"--bind") {
            &[]
        } else {
            &["--bind", "127.0.0.1:0"]
        };
        let out = Command::new(env!("CARGO_BIN_EXE_puma-mpc"))
            .arg("serve-sim")
            .args(bind)
            .args(args)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        let errors: Vec<&str> = err.lines().filter(|l| l.starts_with("error")).collect();
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert_eq!(errors.len(), 1, "{args:?}: {err}");
        assert!(
            !err.contains("listening"),
            "validated before binding: {err}"
        );
        assert!(errors[0].contains(needle), "{args:?}: {err}");
    }
}
