//! The unit tests of `puma_mpc::qp`, moved out of
//! `src/qp/mod.rs` so that `cargo test` compiles the library once.

use puma_mpc::qp::*;

#[test]
fn solver_names_round_trip_and_unknown_names_list_the_valid_ones() {
    for k in SolverKind::ALL {
        assert_eq!(k.as_str().parse::<SolverKind>(), Ok(k));
    }
    let err = "qpoases".parse::<SolverKind>().unwrap_err();
    assert!(err.to_string().contains("active-set, clarabel, osqp"));
}

#[test]
fn dense_rhs_fill_copies_and_has_no_structured_search() {
    let w = [1.0, -2.0, 3.5];
    let rhs = DenseRhs(&w);
    let mut out = [0.0; 3];
    rhs.fill(&mut out);
    assert_eq!(out, w);
    assert_eq!(rhs.value(1), -2.0);
    let mut some = [0.0; 2];
    rhs.values(&[2, 0], &mut some);
    assert_eq!(some, [3.5, 1.0]);
    assert!(rhs.most_violated(0, &[0.0]).is_none());
}
