//! The physically consistent estimate (issue 25, `--consistent`): every
//! link's pseudo-inertia positive semidefinite, armature and friction of
//! the right sign, and its validation torque error. On the Panda, with
//! armature and friction its nominal model lacks, through encoder noise.
//!
//! The issue asks for the validation error within 10 % of the
//! unconstrained fit's. The truth (the URDF's inertials with the joint
//! terms) is a body, so the consistent fit of these data lands on the
//! unconstrained one: measured, the same validation error to four digits
//! on every joint, χ² 1.8e-4 from the unconstrained estimate after 65
//! Newton steps of the barrier path. (The Levenberg–Marquardt solve on a
//! log-Cholesky parametrisation that this replaced stopped at χ² 1.4e6,
//! 0.16–2.8 % against 0.005–1.7 %: ill-conditioned steps, not a local
//! minimum, as the problem is convex.)
//!
//! Not on the PUMA 560: its published inertias are no bodies (link 1 has
//! only Izz, link 3's Iyy exceeds Ixx + Izz; `SerialArm::validate` says
//! so), so the consistent estimate cannot reach the truth there (its
//! validation error on joint 1 is 1 % against the unconstrained 0.24 %).

use puma_mpc::config::NoiseConfig;
use puma_mpc::identify::{
    consistent_estimate, pseudo_inertia, weighted_least_squares, BaseParameters, FourierTrajectory,
    FrictionTerms, Observations, Processing, Regressor,
};
use puma_mpc::robot::{DynamicsOptions, JointVector, KinematicChain};
use puma_mpc::sim::plant::JointSensor;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::arms::{panda, with_joint_terms};

/// Measured angles (σ 1e-5 rad, 2.5e-5 rad counts, the lab's) and exact
/// torques of `plant` on a seeded Fourier excitation about the middle of
/// the Panda's range: 20 s at 1 kHz, samples × 7 row-major.
fn data(plant: &KinematicChain, seed: u64) -> (Vec<f64>, Vec<f64>) {
    let n = plant.dof();
    let start: Vec<f64> = plant
        .joints
        .iter()
        .map(|j| 0.5 * (j.limits[0] + j.limits[1]))
        .collect();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let free: Vec<Vec<f64>> = (0..n)
        .map(|_| (0..8).map(|_| rng.gen_range(-0.12..0.12)).collect())
        .collect();
    let tr = FourierTrajectory::at_rest(0.1, 5, &start, &free);
    let mut sensor = JointSensor::new(&NoiseConfig {
        seed,
        position_std: JointVector::repeat(n, 1e-5),
        encoder_resolution: JointVector::repeat(n, 2.5e-5),
    });
    let (mut q, mut tau) = (Vec::new(), Vec::new());
    let (mut a, mut b, mut c, mut t) = (vec![0.0; n], vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    for k in 0..20_000 {
        tr.eval(k as f64 / 1000.0, &mut a, &mut b, &mut c);
        plant.rne_into(&a, &b, &c, &DynamicsOptions::full(), &mut t);
        q.extend_from_slice(sensor.measure(&JointVector::from_slice(&a)).as_slice());
        tau.extend_from_slice(&t);
    }
    (q, tau)
}

/// Tolerances: a pseudo-inertia eigenvalue ≥ −1e-12 of the link's largest
/// (the barrier keeps every iterate strictly positive definite; the 4×4
/// eigen-solver's rounding is ~1e-16 relative), a friction term of the
/// wrong sign by at most 1e-12, the validation error per joint ≤ 3 % of its
/// RMS torque (the noisy-data bound) and ≤ 1.1 × the unconstrained
/// fit's (the 10 %). Measured values are printed with
/// `--nocapture`.
#[test]
fn the_consistent_estimate_is_a_body_and_predicts_as_well() {
    let nominal = panda();
    let plant = with_joint_terms(panda());
    let reg = Regressor::new(&nominal, FrictionTerms::default());
    let base = BaseParameters::of_regressor(&reg, 600, 25);
    let processing = Processing::new(5.0, 1000.0);
    let (q, tau) = data(&plant, 1);
    let obs = Observations::from_measurements(&reg, &base, 1000.0, &q, &tau, &processing).unwrap();
    let est = weighted_least_squares(&obs, base.names()).unwrap();
    let c = consistent_estimate(
        &reg,
        &base,
        &est.values,
        &est.sqrt_information,
        &reg.standard_parameters(&nominal),
    );
    eprintln!("{} iterations, χ² {}", c.iterations, c.chi2);
    for l in 0..nominal.dof() {
        let eig = pseudo_inertia(&c.standard[10 * l..10 * (l + 1)]).symmetric_eigenvalues();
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
    reg.chain_with_parameters(&c.standard).validate().unwrap();
    let (q, tau) = data(&plant, 2);
    let val = Observations::from_measurements(&reg, &base, 1000.0, &q, &tau, &processing).unwrap();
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
            "joint {}: {} against the unconstrained {}",
            j + 1,
            consistent[j],
            unconstrained[j]
        );
        assert!(
            consistent[j] <= 0.03 * rms[j],
            "joint {}: {} of RMS {} (unconstrained {})",
            j + 1,
            consistent[j],
            rms[j],
            unconstrained[j]
        );
    }
}
