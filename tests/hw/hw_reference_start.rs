//! `Reference::starting_at`: a setpoint reference moved to the robot's pose
//! through the filter (closed form of the critically damped filter), a
//! trajectory refused unless it starts at the robot.

use puma_mpc::reference::Reference;
use puma_mpc::robot::JointVector;

#[test]
fn setpoints_start_at_rest_at_the_robot_and_move_through_the_filter() {
    let tc = 0.2;
    let r = Reference::from_setpoints(
        vec![0.0, 1.0],
        vec![JointVector::zeros(6), JointVector::repeat(6, 0.5)],
        tc,
    );
    let q0 = JointVector::repeat(6, 0.1);
    let m = r.starting_at(&q0, 0.02).unwrap();
    let p0 = m.eval(0.0);
    assert_eq!(p0.q, q0);
    assert_eq!(p0.qd, JointVector::zeros(6));
    // From rest at x0 = 0.1 towards 0: x(s) = x0 (1 + ω s) e^(−ω s), ω = 1/τ.
    let w = 1.0 / tc;
    for s in [0.05, 0.3, 0.99] {
        let x = 0.1 * (1.0 + w * s) * (-w * s).exp();
        assert!((m.eval(s).q[3] - x).abs() < 1e-12, "{s}");
    }
    // Started at its own start pose, the reference is unchanged.
    let same = r.starting_at(&r.start(), 0.0).unwrap();
    for t in [0.0, 0.4, 1.0, 1.7, 5.0] {
        assert_eq!(same.eval(t), r.eval(t));
    }
}

#[test]
fn a_trajectory_must_start_at_the_robot() {
    let csv = "t,q1,q2,q3,q4,q5,q6,qd1,qd2,qd3,qd4,qd5,qd6,qdd1,qdd2,qdd3,qdd4,qdd5,qdd6\n\
               0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0\n\
               1,0.1,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0\n";
    let limits = puma_mpc::robot::Arm::puma560().joint_limits();
    let r = Reference::from_csv_text(csv, "traj.csv", &limits, &Default::default()).unwrap();
    let near = JointVector::from([0.0, 0.0, 0.01, 0.0, 0.0, 0.0]);
    assert_eq!(r.starting_at(&near, 0.02).unwrap().eval(0.5), r.eval(0.5));
    let far = JointVector::from([0.0, 0.0, 0.05, 0.0, 0.0, 0.0]);
    let e = r.starting_at(&far, 0.02).unwrap_err();
    assert!(
        e.contains("q3") && e.contains("0.0500 rad from the robot"),
        "{e}"
    );
}
