//! The unit tests of `puma_mpc::control::model`, moved out of
//! `src/control/model.rs` so that `cargo test` compiles the library once.

use puma_mpc::control::discretise::tracking_error_model;
use puma_mpc::control::model::*;
use puma_mpc::robot::JointVector;

#[test]
fn augmented_model_tracks_the_discrete_model_it_was_built_from() {
    // Drive (24) and (26) with the same inputs u / Δu from the paper's
    // initial state: y must agree and the increments must be those of x_d.
    for n in [6, 7, 1] {
        let d = tracking_error_model(0.01, n).unwrap();
        let aug = AugmentedModel::from_discrete(&d);
        let y0 = JointVector::from_fn(n, |j| [0.5, -0.2, 0.1, 0.0, 0.3, -0.4, 0.25][j % 7]);
        let mut xd = nalgebra::DVector::<f64>::zeros(2 * n);
        xd.rows_mut(0, n).copy_from_slice(&y0);
        let mut x = AugmentedModel::initial_state(&y0);
        let mut u_prev = JointVector::zeros(n);
        for k in 0..200 {
            let u = JointVector::from_fn(n, |j| ((k * (j + 1)) as f64 * 0.07).sin() * 3.0);
            let xd_next = &d.a * &xd + &d.b * nalgebra::DVector::from_column_slice(&u);
            x = aug.step(&x, &(u - u_prev));
            let dx = &xd_next - &xd;
            for r in 0..2 * n {
                assert!((x[r] - dx[r]).abs() < 1e-12, "Δx_d[{r}] at k={k}");
            }
            let y = aug.output(&x);
            for j in 0..n {
                assert!((y[j] - xd_next[j]).abs() < 1e-12, "y[{j}] at k={k}");
            }
            xd = xd_next;
            u_prev = u;
        }
    }
}
