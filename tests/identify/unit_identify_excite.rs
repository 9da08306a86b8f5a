//! The unit tests of `puma_mpc::identify::excite`, moved out of
//! `src/identify/excite.rs` so that `cargo test` compiles the library once.

use puma_mpc::identify::excite::*;

/// At rest at the start pose at t = 0 and after a period, and q̇, q̈
/// are q's derivatives (central differences at 1e-5 s agree to 1e-6).
#[test]
fn starts_and_ends_at_rest_and_differentiates() {
    let free = vec![
        vec![0.3, -0.2, 0.1, 0.4, -0.1, 0.2],
        vec![-0.5, 0.1, 0.2, 0.0, 0.3, -0.2],
    ];
    let tr = FourierTrajectory::at_rest(0.2, 4, &[0.1, -0.7], &free);
    let (mut q, mut qd, mut qdd) = ([0.0; 2], [0.0; 2], [0.0; 2]);
    for t in [0.0, tr.period()] {
        tr.eval(t, &mut q, &mut qd, &mut qdd);
        assert!((q[0] - 0.1).abs() < 1e-12 && (q[1] + 0.7).abs() < 1e-12);
        assert!(qd.iter().chain(&qdd).all(|v| v.abs() < 1e-12));
    }
    let h = 1e-5;
    let (mut qm, mut qp) = ([0.0; 2], [0.0; 2]);
    let (mut d, mut dd) = ([0.0; 2], [0.0; 2]);
    tr.eval(1.3 - h, &mut qm, &mut d, &mut dd);
    tr.eval(1.3 + h, &mut qp, &mut d, &mut dd);
    tr.eval(1.3, &mut q, &mut qd, &mut qdd);
    for j in 0..2 {
        assert!(((qp[j] - qm[j]) / (2.0 * h) - qd[j]).abs() < 1e-6);
        assert!(((qp[j] - 2.0 * q[j] + qm[j]) / (h * h) - qdd[j]).abs() < 1e-3);
    }
}
