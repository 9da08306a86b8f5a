//! The unit tests of `puma_mpc::control::kalman`, moved out of
//! `src/control/kalman.rs` so that `cargo test` compiles the library once.

use nalgebra::DMatrix;
use puma_mpc::control::discretise::tracking_error_model;
use puma_mpc::control::kalman::*;
use puma_mpc::control::model::AugState;
use puma_mpc::control::model::AugmentedModel;
use puma_mpc::control::riccati::dare_residual;
use puma_mpc::control::riccati::spectral_radius;
use puma_mpc::robot::JointVector;

fn model(h: f64) -> AugmentedModel {
    AugmentedModel::from_discrete(&tracking_error_model(h, 6).unwrap())
}

#[test]
fn steady_state_gain_solves_the_filter_dare_and_is_stabilising() {
    for h in [0.01, 0.001] {
        for settings in [
            KalmanSettings::default(),
            KalmanSettings {
                process_std: 50.0,
                measurement_std: 1e-3,
            },
        ] {
            let m = model(h);
            let k = SteadyStateKalman::new(&m, &settings).unwrap();
            // Independent residual of the filter DARE, relative to ‖X‖_F.
            let (a, b, c) = (m.a.clone(), m.b.clone(), m.c.clone());
            let w = &b * b.transpose() * settings.process_std.powi(2);
            let v = DMatrix::<f64>::identity(6, 6) * settings.measurement_std.powi(2);
            let x = k.covariance.clone();
            let res = dare_residual(&a.transpose(), &c.transpose(), &w, &v, &x);
            let rel = res.norm() / x.norm();
            assert!(rel < 1e-9, "h = {h}: relative DARE residual {rel:e}");
            // L = AK stabilises the predictor error A − LC.
            let l = k.predictor_gain.clone();
            let rho = spectral_radius(&(&a - &l * &c));
            assert!(rho < 1.0, "h = {h}: ρ(A − LC) = {rho}");
            assert!((rho - k.spectral_radius).abs() < 1e-12);
        }
    }
}

#[test]
fn estimate_error_decays_from_a_wrong_initial_state() {
    let m = model(0.01);
    let gains = SteadyStateKalman::new(&m, &KalmanSettings::default()).unwrap();
    // True plant starts moving; the filter starts at rest.
    let mut x_true = AugState::zeros(18);
    x_true[6] = 0.02;
    x_true[12] = 0.3;
    let mut kf = KalmanFilter::new(gains, m.clone(), AugState::zeros(18));
    let e0 = (x_true - *kf.predicted()).norm();
    for k in 0..300 {
        let du = JointVector::from_fn(6, |j| ((k + j) as f64 * 0.1).sin());
        let y = m.output(&x_true);
        let xf = kf.correct(&y);
        kf.predict(&xf, &du);
        x_true = m.step(&x_true, &du);
    }
    let e1 = (x_true - *kf.predicted()).norm();
    assert!(e1 < 1e-6 * e0, "estimate error {e0} → {e1}");
}

#[test]
fn non_positive_noise_levels_are_rejected() {
    let m = model(0.01);
    for (sw, sv) in [(0.0, 1e-4), (1.0, -1.0), (f64::NAN, 1e-4)] {
        let s = KalmanSettings {
            process_std: sw,
            measurement_std: sv,
        };
        assert!(SteadyStateKalman::new(&m, &s).is_err());
    }
}
