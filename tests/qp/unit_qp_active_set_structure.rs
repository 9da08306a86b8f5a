//! The unit tests of `puma_mpc::qp::active_set::structure`, moved out of
//! `src/qp/active_set/structure.rs` so that `cargo test` compiles the library once.

use faer::Mat;
use puma_mpc::qp::active_set::structure::*;
use puma_mpc::qp::RowGroup;

fn group(rows: &[usize]) -> RowGroup {
    RowGroup {
        rows: rows.to_vec(),
    }
}

#[test]
fn block_diagonal_hessian_with_separate_rows_splits() {
    // Variables {0, 2} and {1, 3}; rows 0–1 on the first, row 2 on the second.
    let p = Mat::from_fn(4, 4, |i, j| {
        if i == j {
            2.0
        } else if i % 2 == j % 2 {
            0.5
        } else {
            0.0
        }
    });
    let omega = Mat::from_fn(3, 4, |r, c| match (r, c) {
        (0, 0) | (1, 2) | (2, 3) => 1.0,
        _ => 0.0,
    });
    let parts = partition(&p, &omega, &[group(&[0, 1]), group(&[2])], true);
    assert_eq!(
        parts,
        vec![
            PartSpec {
                vars: vec![0, 2],
                groups: vec![0]
            },
            PartSpec {
                vars: vec![1, 3],
                groups: vec![1]
            },
        ]
    );
}

#[test]
fn a_group_spanning_two_blocks_merges_them_and_a_coupling_row_too() {
    let p = Mat::<f64>::identity(3, 3);
    let omega = Mat::from_fn(2, 3, |r, c| if r == c { 1.0 } else { 0.0 });
    // One group with rows on variables 0 and 1: they merge; 2 stays alone.
    let parts = partition(&p, &omega, &[group(&[0, 1])], true);
    assert_eq!(parts.len(), 2);
    assert_eq!(parts[0].vars, vec![0, 1]);
    assert_eq!(parts[1].vars, vec![2]);
    assert!(parts[1].groups.is_empty());
    // A single row touching variables 1 and 2 couples them.
    let coupling = Mat::from_fn(1, 3, |_, c| if c == 0 { 0.0 } else { 1.0 });
    let parts = partition(&p, &coupling, &[group(&[0])], true);
    assert_eq!(parts.len(), 2);
    assert_eq!(parts[1].vars, vec![1, 2]);
    assert_eq!(parts[1].groups, vec![0]);
}

#[test]
fn no_split_gives_one_part_and_zero_rows_join_the_first() {
    let p = Mat::<f64>::identity(2, 2);
    let omega = Mat::<f64>::zeros(1, 2);
    let parts = partition(&p, &omega, &[group(&[0])], true);
    assert_eq!(parts.len(), 2);
    assert_eq!(parts[0].groups, vec![0]);
    let parts = partition(&p, &omega, &[group(&[0])], false);
    assert_eq!(parts.len(), 1);
    assert_eq!(parts[0].vars, vec![0, 1]);
}
