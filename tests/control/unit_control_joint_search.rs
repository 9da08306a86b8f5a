//! The unit tests of `puma_mpc::control::joint_search`, moved out of
//! `src/control/joint_search.rs` so that `cargo test` compiles the library once.

use puma_mpc::control::joint_search::*;
use puma_mpc::qp::row_search::is_quadratic_tail;

/// Issue 31.7: f(t) = −1e-4 (t − 700)² + 5e-9 (t − 700)³ over 1500
/// positions passes the third-difference check (its third difference
/// 3e-8 is under 1e-9 of the rows' size, 64), and the quadratic through
/// three nodes puts the maximum at t = 714, where it is at 700, 0.0196
/// below. The measured fit rejects it, so the solver scans those rows.
#[test]
fn a_tail_that_only_looks_quadratic_gets_no_search() {
    let f = |t: usize| {
        let s = t as f64 - 700.0;
        -1e-4 * s * s + 5e-9 * s * s * s
    };
    let passes_the_old_check = is_quadratic_tail(1500, 5, 1, QUADRATIC_TAIL_TOL, |t, _| f(t));
    assert!(passes_the_old_check);
    let search = PredictedErrorSearch::new(1500, 6, 1, |t, _| f(t), 0, |_, _| 0.0);
    assert!(
        search.is_none(),
        "the cubic tail must fall back to scanning"
    );
    // An exact quadratic of the same size keeps its search, and finds the
    // maximum where a scan does.
    let g = |t: usize| -1e-4 * (t as f64 - 700.0).powi(2);
    let search = PredictedErrorSearch::new(1500, 6, 1, |t, _| g(t), 0, |_, _| 0.0)
        .expect("an exact quadratic tail is searched");
    let ext = search.extremes(&[1.0], &[]).unwrap();
    assert_eq!(ext.max.0, 700);
}
