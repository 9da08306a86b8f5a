//! `controller.estimator = "raw"`: the outer loop sees the measured error
//! and its backward difference (e(k) − e(k−1))/h, 0 at the first sample and
//! after a reset; a PD outer loop then applies exactly u = −(Kp e + Kd ė)
//! to it (the error dynamics are ë = u).

use puma_mpc::assembly::Assembly;
use puma_mpc::config::{Config, EstimatorKind, OuterKind};
use puma_mpc::control::ControlInput;
use puma_mpc::reference::RefPoint;
use puma_mpc::robot::JointVector;

#[test]
fn raw_measurements_give_the_backward_difference_of_the_error() {
    let mut c = Config::default();
    c.controller.outer = OuterKind::Pd;
    c.controller.estimator = EstimatorKind::Raw;
    let h = c.run.h;
    let mut control = Assembly::of_validated(&c).control_loop().unwrap();
    let reference = RefPoint::at_rest(JointVector::from([0.1, 0.2, -0.3, 0.4, -0.5, 0.6]));
    let angles = [
        JointVector::from([0.0, 0.1, -0.2, 0.3, -0.4, 0.5]),
        JointVector::from([0.01, 0.12, -0.25, 0.31, -0.38, 0.52]),
        JointVector::from([0.03, 0.11, -0.27, 0.35, -0.41, 0.55]),
    ];
    let mut e_prev: Option<JointVector> = None;
    for (k, q) in angles.iter().enumerate() {
        let input = ControlInput {
            q,
            qd: None,
            reference: &reference,
        };
        let out = *control.step(&input).unwrap();
        let e = reference.q - q;
        let rate = e_prev.map_or(JointVector::zeros(6), |p| (e - p) / h);
        // Exact up to the rounding of one subtraction and division.
        assert!((out.error.e - e).amax() == 0.0, "sample {k}");
        assert!((out.error.e_dot - rate).amax() <= 1e-12 / h, "sample {k}");
        let pd = JointVector::from_fn(6, |j| -(c.pd.kp[j] * e[j] + c.pd.kd[j] * rate[j]));
        assert!(
            (out.u - pd).amax() <= 1e-9 * pd.amax().max(1.0),
            "sample {k}: u {:?}",
            out.u
        );
        e_prev = Some(e);
    }
    // After a reset the first difference is 0 again.
    control.reset();
    let input = ControlInput {
        q: &angles[0],
        qd: None,
        reference: &reference,
    };
    assert_eq!(
        control.step(&input).unwrap().error.e_dot,
        JointVector::zeros(6)
    );
}
