//! The unit tests of `puma_mpc::control::riccati`, moved out of
//! `src/control/riccati.rs` so that `cargo test` compiles the library once.

use nalgebra::DMatrix;
use puma_mpc::control::riccati::*;

#[test]
fn scalar_dare_matches_its_closed_form() {
    // n = m = 1: x = a²x − a²x²b²/(r + b²x) + q  ⇔
    // b²x² + (r − a²r − qb²)x − qr = 0, positive root.
    let (a, b, q, r) = (1.2, 0.5, 2.0, 0.3);
    let sol = solve_dare(
        &DMatrix::from_element(1, 1, a),
        &DMatrix::from_element(1, 1, b),
        &DMatrix::from_element(1, 1, q),
        &DMatrix::from_element(1, 1, r),
    )
    .unwrap();
    let (qa, qb, qc) = (b * b, r - a * a * r - q * b * b, -q * r);
    let want = (-qb + (qb * qb - 4.0 * qa * qc).sqrt()) / (2.0 * qa);
    assert!((sol.x[(0, 0)] - want).abs() < 1e-12 * want);
    assert!((a - b * sol.gain[(0, 0)]).abs() < 1.0);
}

#[test]
fn double_integrator_lqr_is_stabilising_with_a_tiny_residual() {
    // Marginally stable A (eigenvalues on the unit circle) and a rank-
    // deficient Q: the case the controller's models are.
    let h = 0.01;
    let a = DMatrix::from_row_slice(2, 2, &[1.0, h, 0.0, 1.0]);
    let b = DMatrix::from_row_slice(2, 1, &[h * h / 2.0, h]);
    let q = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, 0.0]);
    let r = DMatrix::from_element(1, 1, 1e-2);
    let sol = solve_dare(&a, &b, &q, &r).unwrap();
    assert!(sol.relative_residual < 1e-12, "{}", sol.relative_residual);
    assert!(spectral_radius(&(&a - &b * &sol.gain)) < 1.0);
    assert!(sol.x.symmetric_eigenvalues().iter().all(|&l| l >= -1e-12));
}

#[test]
fn bad_shapes_and_indefinite_r_are_errors() {
    let a = DMatrix::<f64>::identity(2, 2);
    let b = DMatrix::<f64>::zeros(3, 1);
    let q = DMatrix::<f64>::identity(2, 2);
    let r = DMatrix::<f64>::identity(1, 1);
    assert!(matches!(
        solve_dare(&a, &b, &q, &r),
        Err(RiccatiError::Dimension(_))
    ));
    let b = DMatrix::<f64>::zeros(2, 1);
    assert_eq!(
        solve_dare(&a, &b, &q, &(-r)).unwrap_err(),
        RiccatiError::NotPositiveDefinite
    );
}
