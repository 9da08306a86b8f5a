//! The unit tests of `puma_mpc::control::discretise`, moved out of
//! `src/control/discretise.rs` so that `cargo test` compiles the library once.

use nalgebra::DMatrix;
use puma_mpc::control::discretise::*;

fn max_abs_diff(a: &DMatrix<f64>, b: &DMatrix<f64>) -> f64 {
    (a - b).iter().map(|v| v.abs()).fold(0.0, f64::max)
}

#[test]
fn zoh_of_the_tracking_error_dynamics_is_the_closed_form_double_integrator() {
    for h in [1e-3, 1e-2, 0.1] {
        let m = tracking_error_model(h, 6).unwrap();
        for r in 0..12 {
            for c in 0..12 {
                let want = if r == c {
                    1.0
                } else if c == r + 6 {
                    h
                } else {
                    0.0
                };
                assert!((m.a[(r, c)] - want).abs() <= 1e-14, "A[{r},{c}] at h={h}");
            }
            for c in 0..6 {
                let want = if r == c {
                    h * h / 2.0
                } else if r == c + 6 {
                    h
                } else {
                    0.0
                };
                assert!((m.b[(r, c)] - want).abs() <= 1e-14, "B[{r},{c}] at h={h}");
            }
        }
    }
}

#[test]
fn expm_of_a_rotation_generator_is_the_rotation_even_when_scaled() {
    // exp([[0, w], [-w, 0]]) = [[cos w, sin w], [-sin w, cos w]]; w = 40
    // forces several squarings.
    for w in [0.3, 2.0, 40.0] {
        let a = DMatrix::from_row_slice(2, 2, &[0.0, w, -w, 0.0]);
        let e = expm(&a);
        let want = DMatrix::from_row_slice(2, 2, &[w.cos(), w.sin(), -w.sin(), w.cos()]);
        // Rounding grows with the number of squarings (≈ log2(w/θ₁₃)).
        assert!(max_abs_diff(&e, &want) < 1e-13, "w = {w}");
    }
}

#[test]
fn zoh_of_a_first_order_lag_matches_its_closed_form() {
    // ẋ = −a x + b u: A_d = e^{−ah}, B_d = b (1 − e^{−ah}) / a.
    let (a, b, h) = (3.0, 2.0, 0.05);
    let (ad, bd) = zoh(
        &DMatrix::from_element(1, 1, -a),
        &DMatrix::from_element(1, 1, b),
        h,
    )
    .unwrap();
    assert!((ad[(0, 0)] - (-a * h).exp()).abs() < 1e-15);
    assert!((bd[(0, 0)] - b * (1.0 - (-a * h).exp()) / a).abs() < 1e-15);
}

#[test]
fn zoh_rejects_bad_periods_and_shapes() {
    let (a, b) = tracking_error_continuous(6);
    assert_eq!(zoh(&a, &b, 0.0), Err(DiscretiseError::BadPeriod(0.0)));
    assert!(zoh(&a, &b, f64::NAN).is_err());
    let bad_b = DMatrix::<f64>::zeros(3, 1);
    assert!(matches!(
        zoh(&a, &bad_b, 0.01),
        Err(DiscretiseError::Dimension(_))
    ));
}
