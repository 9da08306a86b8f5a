//! The unit tests of `puma_mpc::reference::trajectory`, moved out of
//! `src/reference/trajectory.rs` so that `cargo test` compiles the library once.

use puma_mpc::reference::settings::Interpolation;
use puma_mpc::reference::trajectory::*;
use puma_mpc::reference::RefPoint;
use puma_mpc::robot::JointVector;

/// q(t) = c0 + c1 t + c2 t² + c3 t³ per joint.
fn cubic(t: f64, j: usize) -> (f64, f64, f64) {
    let c = [0.1 * j as f64, -0.3, 0.7, 0.05 * (j as f64 - 2.0)];
    (
        c[0] + c[1] * t + c[2] * t * t + c[3] * t * t * t,
        c[1] + 2.0 * c[2] * t + 3.0 * c[3] * t * t,
        2.0 * c[2] + 6.0 * c[3] * t,
    )
}

fn table(times: &[f64], interpolation: Interpolation) -> TrajectoryTable {
    let points = times
        .iter()
        .map(|&t| {
            let mut p = RefPoint::zeros(6);
            for j in 0..6 {
                let (q, qd, qdd) = cubic(t, j);
                p.q[j] = q;
                p.qd[j] = qd;
                p.qdd[j] = qdd;
            }
            p
        })
        .collect();
    TrajectoryTable::new(times.to_vec(), points, interpolation)
}

#[test]
fn cubic_hermite_reproduces_a_cubic_exactly() {
    let tab = table(&[0.0, 0.3, 1.0, 1.7, 2.0], Interpolation::Cubic);
    for i in 0..=200 {
        let t = i as f64 * 0.01;
        let p = tab.eval(t);
        for j in 0..6 {
            let (q, qd, qdd) = cubic(t, j);
            // Exact in exact arithmetic; rounding of O(10) operations on
            // O(1) numbers.
            assert!((p.q[j] - q).abs() < 1e-13, "t={t}");
            assert!((p.qd[j] - qd).abs() < 1e-13);
            assert!((p.qdd[j] - qdd).abs() < 1e-13);
        }
    }
}

#[test]
fn linear_interpolates_midpoints_and_hits_knots() {
    let tab = table(&[0.0, 1.0, 2.0], Interpolation::Linear);
    let p = tab.eval(0.5);
    let (q0, _, _) = cubic(0.0, 1);
    let (q1, _, _) = cubic(1.0, 1);
    assert!((p.q[1] - 0.5 * (q0 + q1)).abs() < 1e-15);
    let p = tab.eval(1.0);
    assert_eq!(p.q[1], q1);
}

#[test]
fn holds_at_rest_after_the_end() {
    let tab = table(&[0.0, 1.0], Interpolation::Cubic);
    let p = tab.eval(3.0);
    assert_eq!(p.q[2], cubic(1.0, 2).0);
    assert_eq!(p.qd, JointVector::zeros(6));
    assert_eq!(p.qdd, JointVector::zeros(6));
}
