//! The virtual PUMA 560's plant and its holding law, through the session
//! rules: a resting arm held still stays exactly at rest (the holding law is
//! the plant's own gravity compensation there), and an arm released while
//! moving is brought back to rest at the hold pose.

use std::time::Duration;

use puma_mpc::hw::protocol::*;
use puma_mpc::hw::serve_sim::{parse_pose, puma_plant};
use puma_mpc::hw::*;
use puma_mpc::robot::{puma560, JointVector, QN};

const H: f64 = 0.01;

fn robot(q0: JointVector) -> SimRobot<ArmPlant> {
    SimRobot::new(
        puma_plant(q0, 0.0, None).unwrap(),
        SessionSettings {
            period: H,
            watchdog_periods: 5,
            encoder_only: false,
            noise_std: 0.0,
            seed: 0,
        },
    )
}

fn next(r: &mut impl Robot) -> State {
    match r.next_state(Duration::ZERO).unwrap() {
        Wait::State(s) => s,
        w => panic!("{w:?}"),
    }
}

#[test]
fn held_at_rest_the_arm_does_not_move() {
    let q0 = JointVector::from(QN);
    let mut r = robot(q0);
    let mut s = r.connect(Duration::ZERO).unwrap();
    for _ in 0..200 {
        r.send(&Command {
            flags: 0,
            seq: s.seq,
            tau: JointVector::zeros(6),
        })
        .unwrap();
        s = next(&mut r);
    }
    // Gravity is balanced to rounding (M⁻¹ of ~1e-14 N·m residuals over 2 s).
    let dq = (s.q - q0).amax();
    assert!(dq < 1e-9, "drifted {dq}");
    assert!(s.qd.amax() < 1e-9);
}

#[test]
fn gravity_torque_enabled_also_holds_still_and_is_reported_enabled() {
    let q0 = JointVector::from(QN);
    let g = puma560().gravity_load(&q0);
    let mut r = robot(q0);
    let mut s = r.connect(Duration::ZERO).unwrap();
    for _ in 0..100 {
        r.send(&Command {
            flags: FLAG_ENABLE,
            seq: s.seq,
            tau: g,
        })
        .unwrap();
        s = next(&mut r);
        assert_eq!(s.status, STATUS_ENABLED);
    }
    assert!((s.q - q0).amax() < 1e-9);
}

#[test]
fn released_while_moving_it_returns_to_rest_at_the_hold_pose() {
    let q0 = JointVector::from(QN);
    let g = puma560().gravity_load(&q0);
    let mut r = robot(q0);
    let mut s = r.connect(Duration::ZERO).unwrap();
    let mut push = g;
    push[0] += 20.0;
    push[1] += 20.0;
    for _ in 0..20 {
        r.send(&Command {
            flags: FLAG_ENABLE,
            seq: s.seq,
            tau: push,
        })
        .unwrap();
        s = next(&mut r);
    }
    let moving = s.qd;
    assert!(moving.amax() > 0.05, "{moving:?}");
    let q_release = r.session().plant().q();
    for _ in 0..300 {
        r.send(&Command {
            flags: 0,
            seq: s.seq,
            tau: JointVector::zeros(6),
        })
        .unwrap();
        s = next(&mut r);
    }
    assert!(s.qd.amax() < 1e-3, "{:?}", s.qd);
    assert!(
        (s.q - q_release).amax() < 1e-3,
        "{:?} vs {q_release:?}",
        s.q
    );
}

#[test]
fn start_poses_parse_and_are_checked_against_the_limits() {
    assert_eq!(parse_pose("qn").unwrap(), JointVector::from(QN));
    assert_eq!(
        parse_pose("0.1, -0.2,0.3,0,0,-1e-3").unwrap(),
        JointVector::from([0.1, -0.2, 0.3, 0.0, 0.0, -1e-3])
    );
    for bad in [
        "",
        "qq",
        "1,2,3,4,5,x",
        "1,2,3,4,5,nan",
        "1,2,3,4,5,6,7,8,9,10,11,12,13",
    ] {
        assert!(parse_pose(bad).is_err(), "{bad}");
    }
    // A pose of another number of joints parses (arms have 1 to 12) and is
    // refused by the PUMA 560's plant, naming the count.
    for other in ["1,2,3", "0,0,0,0,0,0,0"] {
        let q = parse_pose(other).unwrap();
        let e = puma_plant(q, 0.0, None).unwrap_err().to_string();
        assert!(e.contains("has 6 joints"), "{other}: {e}");
    }
    let e = puma_plant(
        JointVector::from([0.0, -1.0, 0.0, 0.0, 0.0, 0.0]),
        0.0,
        None,
    )
    .unwrap_err();
    assert!(e.to_string().contains("joint 2"), "{e}");
    assert!(puma_plant(JointVector::zeros(6), -1.0, None).is_err());
    assert!(puma_plant(JointVector::zeros(6), 2.0, None).is_ok());
}
