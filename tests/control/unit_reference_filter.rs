//! The unit tests of `puma_mpc::reference::filter`, moved out of
//! `src/reference/filter.rs` so that `cargo test` compiles the library once.

use puma_mpc::reference::filter::*;
use puma_mpc::robot::JointVector;

fn v(x: f64) -> JointVector {
    JointVector::repeat(6, x)
}

#[test]
fn satisfies_the_filter_ode_and_is_continuous_at_the_steps() {
    let tau = 0.2;
    let omega = 1.0 / tau;
    let f = SetpointFilter::new(
        vec![0.0, 1.0, 1.3, 4.0],
        vec![
            v(0.0),
            v(0.5),
            JointVector::from([-0.3, 0.2, 0.1, 0.0, 1.0, -1.0]),
            v(0.1),
        ],
        tau,
    );
    // The ODE q̈ = ω²(r − q) − 2ωq̇ holds exactly (up to rounding) inside
    // each segment.
    for &(t, r) in &[(0.5, 0.0), (1.2, 0.5), (3.0, f64::NAN), (5.0, 0.1)] {
        let p = f.eval(t);
        let target = if r.is_nan() { f.targets()[2] } else { v(r) };
        for j in 0..6 {
            let rhs = omega * omega * (target[j] - p.q[j]) - 2.0 * omega * p.qd[j];
            assert!((p.qdd[j] - rhs).abs() < 1e-12, "t={t} j={j}");
        }
    }
    // q_d and q̇_d are continuous across a row time; q̈_d jumps by ω²Δr.
    for &ts in &[1.0, 1.3, 4.0] {
        let a = f.eval(ts - 1e-9);
        let b = f.eval(ts);
        assert!((a.q - b.q).amax() < 1e-8);
        assert!((a.qd - b.qd).amax() < 1e-7);
    }
}

#[test]
fn derivatives_agree_with_finite_differences() {
    let f = SetpointFilter::new(vec![0.0, 0.5], vec![v(0.0), v(1.0)], 0.15);
    let dt = 1e-6;
    for &t in &[0.6, 0.8, 1.5] {
        let a = f.eval(t - dt);
        let b = f.eval(t + dt);
        let p = f.eval(t);
        // Central differences: error O(dt²·q'''), far below 1e-6.
        assert!(((b.q - a.q) / (2.0 * dt) - p.qd).amax() < 1e-6);
        assert!(((b.qd - a.qd) / (2.0 * dt) - p.qdd).amax() < 1e-5);
    }
}

#[test]
fn a_step_from_rest_has_the_closed_form_peaks_and_no_overshoot() {
    let tau = 0.2;
    let delta = 0.6;
    let f = SetpointFilter::new(vec![0.0, 1.0], vec![v(0.0), v(delta)], tau);
    // Peak acceleration Δ/τ² right after the step.
    let p = f.eval(1.0);
    assert!((p.qdd[0] - delta / (tau * tau)).abs() < 1e-12);
    // Peak velocity Δ/(eτ) at s = τ.
    let p = f.eval(1.0 + tau);
    assert!((p.qd[0] - delta / (std::f64::consts::E * tau)).abs() < 1e-12);
    let mut last = 0.0;
    for i in 0..1000 {
        let q = f.eval(1.0 + i as f64 * 0.005).q[0];
        assert!(q >= last - 1e-15 && q <= delta);
        last = q;
    }
    // Settled after ten time constants: (1 + 10) e^-10 of the step.
    assert!(
        (f.eval(1.0 + 10.0 * tau).q[0] - delta).abs() < 11.0 * (-10.0f64).exp() * delta + 1e-15
    );
}

#[test]
fn the_first_row_is_the_start_pose_at_rest() {
    let q0 = JointVector::from([0.1, 0.2, 0.3, 0.4, 0.5, 0.6]);
    let f = SetpointFilter::new(vec![0.0, 2.0], vec![q0, v(0.0)], 0.2);
    for t in [-1.0, 0.0, 1.0, 1.999] {
        let p = f.eval(t);
        assert_eq!(p.q, q0);
        assert_eq!(p.qd, JointVector::zeros(6));
        assert_eq!(p.qdd, JointVector::zeros(6));
    }
}
