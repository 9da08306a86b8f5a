//! The physically consistent estimate (issue 25, `--consistent`): every
//! link's pseudo-inertia positive semidefinite, armature and friction of
//! the right sign, and the validation torque error within 10 % of the
//! unconstrained fit's, on the perturbed PUMA 560 through the lab's
//! encoder noise (the data of `estimate.rs`).

use puma_mpc::identify::{
    consistent_estimate, pseudo_inertia, weighted_least_squares, BaseParameters, FrictionTerms,
    Observations, Processing, Regressor,
};

use super::arms::puma_dh;
use super::estimate::{measured, perturbed, record, trajectory};

/// Tolerances: a pseudo-inertia eigenvalue ≥ −1e-12 of the link's largest
/// (the parametrisation is positive definite; the 4×4 eigen-solver's
/// rounding is ~1e-16 relative), a friction term of the wrong sign by at
/// most 1e-12; the validation error per joint ≤ 1.1 × the unconstrained
/// fit's (measured: within 0.5 %).
#[test]
fn the_consistent_estimate_is_a_body_and_predicts_as_well() {
    let nominal = puma_dh();
    let reg = Regressor::new(&nominal, FrictionTerms::default());
    let base = BaseParameters::of_regressor(&reg, 200, 7);
    let plant = perturbed(&nominal, &reg);
    let rate = 1000.0;
    let processing = Processing::new(5.0, rate);
    let [q, _, _, tau] = record(&plant, &trajectory(1), rate, 20.0);
    let obs =
        Observations::from_measurements(&reg, &base, rate, &measured(&q, 3), &tau, &processing)
            .unwrap();
    let est = weighted_least_squares(&obs, base.names()).unwrap();
    let c = consistent_estimate(
        &reg,
        &base,
        &est.values,
        &est.sqrt_information,
        &reg.standard_parameters(&nominal),
    );
    for l in 0..nominal.dof() {
        let j = pseudo_inertia(&c.standard[10 * l..10 * (l + 1)]);
        let eig = j.symmetric_eigenvalues();
        assert!(
            eig.min() >= -1e-12 * eig.max().abs().max(1e-300),
            "link {}: eigenvalues {eig:?}",
            l + 1
        );
    }
    for (k, name) in reg.names().iter().enumerate() {
        let v = c.standard[k];
        let wrong = match name.trim_end_matches(char::is_numeric) {
            "Ia" | "Fv" | "Fc+" => -v,
            "Fc-" => v,
            _ => 0.0,
        };
        assert!(wrong <= 1e-12, "{name} = {v}");
    }
    let chain = reg.chain_with_parameters(&c.standard);
    chain.validate().unwrap();
    let [q, _, _, tau] = record(&plant, &trajectory(2), rate, 20.0);
    let val =
        Observations::from_measurements(&reg, &base, rate, &measured(&q, 4), &tau, &processing)
            .unwrap();
    let (_, unconstrained) = val.rms_torque_and_error(&est.values);
    let (rms, consistent) = val.rms_torque_and_error(&c.base);
    for j in 0..nominal.dof() {
        eprintln!(
            "joint {}: validation error {:.4} % (unconstrained {:.4} %)",
            j + 1,
            100.0 * consistent[j] / rms[j],
            100.0 * unconstrained[j] / rms[j]
        );
        assert!(
            consistent[j] <= 1.1 * unconstrained[j],
            "joint {}: {} against {}",
            j + 1,
            consistent[j],
            unconstrained[j]
        );
    }
}
