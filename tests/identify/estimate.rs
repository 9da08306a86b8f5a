//! Identification of a perturbed PUMA: exact data recover its base
//! parameters; angles through the lab's encoder noise and quantisation
//! recover them within their σ and predict a second trajectory's torque.

use puma_mpc::config::NoiseConfig;
use puma_mpc::identify::{
    weighted_least_squares, BaseParameters, FourierTrajectory, FrictionTerms, IdentifyError,
    Observations, Processing, Regressor,
};
use puma_mpc::robot::{DynamicsOptions, JointVector, KinematicChain, QZ};
use puma_mpc::sim::plant::JointSensor;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::arms::puma_dh;

/// The arm identification must find: the nominal PUMA with a 2 kg payload
/// 5 cm beyond the last joint frame's origin along z, Coulomb × 1.5,
/// viscous × 0.7, armature × 1.3.
pub fn perturbed(nominal: &KinematicChain, reg: &Regressor) -> KinematicChain {
    let mut pi = reg.standard_parameters(nominal);
    let n = nominal.dof();
    let (m, c) = (2.0, [0.01, -0.02, 0.05]);
    let last = &mut pi[10 * (n - 1)..10 * n];
    last[0] += m;
    for k in 0..3 {
        last[1 + k] += m * c[k];
    }
    // Point mass about the origin: m (|c|² 1 − c cᵀ), in Ixx, Ixy, Iyy,
    // Ixz, Iyz, Izz order.
    let c2 = c[0] * c[0] + c[1] * c[1] + c[2] * c[2];
    let inertia = [
        c2 - c[0] * c[0],
        -c[0] * c[1],
        c2 - c[1] * c[1],
        -c[0] * c[2],
        -c[1] * c[2],
        c2 - c[2] * c[2],
    ];
    for k in 0..6 {
        last[4 + k] += m * inertia[k];
    }
    let mut chain = reg.chain_with_parameters(&pi);
    for (j, nom) in chain.joints.iter_mut().zip(&nominal.joints) {
        j.coulomb_pos = 1.5 * nom.coulomb_pos;
        j.coulomb_neg = 1.5 * nom.coulomb_neg;
        j.viscous = 0.7 * nom.viscous;
        j.armature = 1.3 * nom.armature;
    }
    chain.validate().unwrap();
    chain
}

/// A Fourier excitation at rest at QZ (f0 = 0.1 Hz, 5 harmonics) with
/// seeded coefficients of up to 0.25 rad/s per harmonic: about ±1 rad and
/// ±1.5 rad/s per joint. Not optimised; random coefficients excite a
/// six-joint arm well enough for these tests.
pub fn trajectory(seed: u64) -> FourierTrajectory {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let free: Vec<Vec<f64>> = (0..6)
        .map(|_| (0..8).map(|_| rng.gen_range(-0.25..0.25)).collect())
        .collect();
    FourierTrajectory::at_rest(0.1, 5, &QZ, &free)
}

/// Samples of a trajectory at `rate` for `duration`: q, q̇, q̈ and the
/// plant's torque (every term), each samples × 6 row-major.
pub fn record(
    plant: &KinematicChain,
    tr: &FourierTrajectory,
    rate: f64,
    duration: f64,
) -> [Vec<f64>; 4] {
    let samples = (duration * rate).round() as usize;
    let mut out = [vec![], vec![], vec![], vec![]];
    let (mut q, mut qd, mut qdd, mut tau) = ([0.0; 6], [0.0; 6], [0.0; 6], [0.0; 6]);
    for k in 0..samples {
        tr.eval(k as f64 / rate, &mut q, &mut qd, &mut qdd);
        plant.rne_into(&q, &qd, &qdd, &DynamicsOptions::full(), &mut tau);
        for (o, v) in out.iter_mut().zip([&q, &qd, &qdd, &tau]) {
            o.extend_from_slice(v);
        }
    }
    out
}

struct Setup {
    reg: Regressor,
    base: BaseParameters,
    truth: Vec<f64>,
    plant: KinematicChain,
}

fn setup() -> Setup {
    let nominal = puma_dh();
    let reg = Regressor::new(&nominal, FrictionTerms::default());
    let base = BaseParameters::of_regressor(&reg, 200, 7);
    let plant = perturbed(&nominal, &reg);
    let truth = base.from_standard(&reg.standard_parameters(&plant));
    Setup {
        reg,
        base,
        truth,
        plant,
    }
}

/// Exact states (one 10 s period at 1 kHz): the estimate is the plant's
/// base parameters to 1e-6 relative (each |error| ≤ 1e-6 |true|, with
/// |true| floored at 1e-6 of the largest, for parameters the PUMA has at
/// zero such as its products of inertia), and a second trajectory's torque
/// is predicted to 1e-6 of its RMS. Only rounding separates them: the data
/// satisfy τ = Y_b π_b exactly.
#[test]
fn noise_free_data_recover_the_base_parameters() {
    let s = setup();
    let [q, qd, qdd, tau] = record(&s.plant, &trajectory(1), 1000.0, 10.0);
    let obs = Observations::from_states(&s.reg, &s.base, &q, &qd, &qdd, &tau).unwrap();
    let est = weighted_least_squares(&obs, s.base.names()).unwrap();
    let largest = s.truth.iter().fold(0.0f64, |a, b| a.max(b.abs()));
    for (k, (e, t)) in est.values.iter().zip(&s.truth).enumerate() {
        assert!(
            (e - t).abs() <= 1e-6 * t.abs().max(1e-6 * largest),
            "{}: estimate {e}, true {t}",
            est.names[k]
        );
    }
    let [q, qd, qdd, tau] = record(&s.plant, &trajectory(2), 1000.0, 10.0);
    let val = Observations::from_states(&s.reg, &s.base, &q, &qd, &qdd, &tau).unwrap();
    let (rms, err) = val.rms_torque_and_error(&est.values);
    for j in 0..6 {
        assert!(
            err[j] <= 1e-6 * rms[j],
            "joint {}: error {} of RMS {}",
            j + 1,
            err[j],
            rms[j]
        );
    }
}

/// The measured angles, through the lab scenario's sensors (σ = 1e-5 rad,
/// 2.5e-5 rad counts: `experiments/scenarios/lab.toml`), each joint's own
/// stream.
pub fn measured(q: &[f64], seed: u64) -> Vec<f64> {
    let noise = NoiseConfig {
        seed,
        position_std: JointVector::repeat(6, 1e-5),
        encoder_resolution: JointVector::repeat(6, 2.5e-5),
    };
    let mut sensor = JointSensor::new(&noise);
    q.chunks_exact(6)
        .flat_map(|s| {
            sensor
                .measure(&JointVector::from_slice(s))
                .as_slice()
                .to_vec()
        })
        .collect()
}

/// With encoder noise and quantisation (20 s at 1 kHz, filtered at 5 Hz,
/// decimated to 12.5 Hz): the validation torque error is ≤ 3 % of each
/// joint's RMS torque, and ≥ 95 % of the true base parameters lie within
/// 3σ of their estimates. Measured (seeded, so fixed): errors 0.24–1.4 %,
/// 56 of 58 within 3σ (the two outside at 3.3σ and 3.8σ: the angle noise
/// enters the regressor, which least squares does not model).
#[test]
fn noisy_angles_give_torques_within_3_percent_and_parameters_within_3_sigma() {
    let s = setup();
    let rate = 1000.0;
    let processing = Processing::new(5.0, rate);
    let [q, _, _, tau] = record(&s.plant, &trajectory(1), rate, 20.0);
    let obs =
        Observations::from_measurements(&s.reg, &s.base, rate, &measured(&q, 3), &tau, &processing)
            .unwrap();
    let est = weighted_least_squares(&obs, s.base.names()).unwrap();
    let [q, _, _, tau] = record(&s.plant, &trajectory(2), rate, 20.0);
    let val =
        Observations::from_measurements(&s.reg, &s.base, rate, &measured(&q, 4), &tau, &processing)
            .unwrap();
    let (rms, err) = val.rms_torque_and_error(&est.values);
    for j in 0..6 {
        eprintln!(
            "joint {}: validation error {:.3} % of RMS {:.3}",
            j + 1,
            100.0 * err[j] / rms[j],
            rms[j]
        );
    }
    let inside = est
        .values
        .iter()
        .zip(&est.sigma)
        .zip(&s.truth)
        .filter(|((e, sg), t)| (*e - *t).abs() <= 3.0 * *sg)
        .count();
    eprintln!(
        "{inside} of {} within 3σ; condition {}",
        est.values.len(),
        est.condition
    );
    for j in 0..6 {
        assert!(
            err[j] <= 0.03 * rms[j],
            "joint {}: error {} of RMS {}",
            j + 1,
            err[j],
            rms[j]
        );
    }
    assert!(
        inside as f64 >= 0.95 * est.values.len() as f64,
        "{inside} of {} within 3σ",
        est.values.len()
    );
}

/// A run that moves only joint 1 is refused with the parameters it cannot
/// identify, and a NaN with its joint and sample.
#[test]
fn bad_data_get_one_line() {
    let s = setup();
    let tr = trajectory(1);
    let mut one_joint = tr.clone();
    for j in 1..6 {
        one_joint.a[j].iter_mut().for_each(|v| *v = 0.0);
        one_joint.b[j].iter_mut().for_each(|v| *v = 0.0);
    }
    let [q, qd, qdd, tau] = record(&s.plant, &one_joint, 100.0, 10.0);
    let obs = Observations::from_states(&s.reg, &s.base, &q, &qd, &qdd, &tau).unwrap();
    let err = weighted_least_squares(&obs, s.base.names()).unwrap_err();
    let msg = err.to_string();
    let IdentifyError::Unexcited { names, .. } = &err else {
        panic!("{msg}")
    };
    // Joint 6 never moves, so its friction never acts.
    assert!(
        names.iter().any(|n| n == "Fv6") && names.iter().any(|n| n == "Fc+6"),
        "{names:?}"
    );
    assert!(
        msg.starts_with("too little excitation: the data identify"),
        "{msg}"
    );
    assert!(!msg.contains('\n') && !msg.contains("singular"), "{msg}");
    let [q, qd, qdd, mut tau] = record(&s.plant, &tr, 100.0, 10.0);
    tau[6 * 17 + 2] = f64::NAN;
    let err = Observations::from_states(&s.reg, &s.base, &q, &qd, &qdd, &tau).unwrap_err();
    assert_eq!(
        err.to_string(),
        "tau of joint 3 at sample 17 is not a finite number"
    );
}
