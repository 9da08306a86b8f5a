//! The unit tests of `puma_mpc::qp::active_set::dense`, moved out of
//! `src/qp/active_set/dense.rs` so that `cargo test` compiles the library once.

use puma_mpc::qp::active_set::dense::*;

#[test]
fn inverse_factor_times_its_transpose_inverts_the_matrix() {
    // A = M Mᵀ + I for a fixed M: J₀ J₀ᵀ A must be I to rounding.
    let n = 5;
    let m: Vec<f64> = (0..n * n)
        .map(|k| ((k * 7 % 11) as f64 - 5.0) / 3.0)
        .collect();
    let mut a = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..n {
            let mut s = if i == j { 1.0 } else { 0.0 };
            for k in 0..n {
                s += m[at(n, i, k)] * m[at(n, j, k)];
            }
            a[at(n, i, j)] = s;
        }
    }
    let mut l = a.clone();
    cholesky_in_place(&mut l, n).expect("A is positive definite");
    let j0 = inverse_transposed_factor(&l, n);
    for i in 0..n {
        for j in 0..n {
            let mut s = 0.0;
            for k in 0..n {
                let mut jj = 0.0;
                for c in 0..n {
                    jj += j0[at(n, i, c)] * j0[at(n, k, c)];
                }
                s += jj * a[at(n, k, j)];
            }
            let expect = if i == j { 1.0 } else { 0.0 };
            assert!((s - expect).abs() < 1e-12, "({i},{j}): {s}");
        }
    }
}

#[test]
fn cholesky_rejects_an_indefinite_matrix() {
    let mut a = vec![1.0, 2.0, 2.0, 1.0];
    assert!(cholesky_in_place(&mut a, 2).is_none());
}

#[test]
fn givens_zeroes_the_second_entry_and_keeps_the_norm() {
    let g = Givens::zeroing(3.0, -4.0).expect("b is non-zero");
    let (mut x, mut y) = ([3.0], [-4.0]);
    g.rotate(&mut x, &mut y);
    assert!((x[0] - 5.0).abs() < 1e-15 && y[0].abs() < 1e-15);
    assert!((g.h - 5.0).abs() < 1e-15);
}
