//! The unit tests of `puma_mpc::robot::joint_vector`, moved out of
//! `src/robot/joint_vector.rs` so that `cargo test` compiles the library once.

use puma_mpc::robot::joint_vector::*;

#[test]
fn arithmetic_is_entrywise_over_the_length_and_the_tail_stays_zero() {
    let a = JointVector::from([1.0, 2.0, 3.0]);
    let b = JointVector::from([0.5, -1.0, 4.0]);
    assert_eq!((a + b).as_slice(), &[1.5, 1.0, 7.0]);
    assert_eq!((a - b).as_slice(), &[0.5, 3.0, -1.0]);
    assert_eq!((a * 2.0).as_slice(), &[2.0, 4.0, 6.0]);
    assert_eq!((-a / 2.0).as_slice(), &[-0.5, -1.0, -1.5]);
    assert_eq!(a.dot(&b), 0.5 - 2.0 + 12.0);
    assert_eq!(a.len(), 3);
    // The storage past the length is zero, so equality of storages and
    // of slices agree.
    let c = JointVector::from_fn(3, |j| (j + 1) as f64);
    assert_eq!(a, c);
    assert!(a.storage()[3..].iter().all(|&v| v == 0.0));
    assert_ne!(a, JointVector::from([1.0, 2.0]));
}

#[test]
#[should_panic(expected = "different lengths")]
fn mixing_lengths_is_a_bug_not_a_silent_truncation() {
    let _ = JointVector::zeros(3) + JointVector::zeros(4);
}

#[test]
fn serde_round_trips_as_a_list_and_refuses_more_than_the_capacity() {
    let a = JointVector::from([1.0, -2.5, 3.0, 4.0, 5.0, 6.0, 7.0]);
    let json = serde_json::to_string(&a).unwrap();
    assert_eq!(json, "[1.0,-2.5,3.0,4.0,5.0,6.0,7.0]");
    let back: JointVector = serde_json::from_str(&json).unwrap();
    assert_eq!(back, a);
    let err = serde_json::from_str::<JointVector>(&format!("{:?}", [0.0; 13])).unwrap_err();
    assert!(err.to_string().contains("at most 12"), "{err}");
    // One number is a one-entry vector (repeated per joint by the
    // configuration); anything else is refused.
    let one: JointVector = serde_json::from_str("2.5").unwrap();
    assert_eq!(one.as_slice(), &[2.5]);
    assert!(serde_json::from_str::<JointVector>("\"x\"").is_err());
}

#[test]
fn the_spd_solve_inverts_the_product() {
    // A diagonally dominant SPD 7 × 7 matrix.
    let n = 7;
    let mut m = JointMatrix::zeros(n);
    for r in 0..n {
        for c in 0..n {
            m[(r, c)] = if r == c {
                10.0 + r as f64
            } else {
                1.0 / (1 + r + c) as f64
            };
        }
    }
    let x = JointVector::from_fn(n, |j| (j as f64 * 0.7).sin());
    let b = m.mul_vec(&x);
    let back = m.solve_spd(&b);
    // A condition number near 2 keeps the round-trip error at a few ulps.
    assert!((back - x).amax() < 1e-14);
}
