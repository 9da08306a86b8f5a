//! Identification: the whole fit of 20 s at 1 kHz of the 7-joint Panda
//! (angles filtered and differentiated, the regressor formed at every
//! sample and parallel filtered, decimated, weighted least squares), and
//! its parts: the regressor at one state and the base parameters; and the
//! excitation optimisation of `puma-mpc excite` on the Panda.
//!
//! `cargo bench --bench identify -- --warm-up-time 1 --measurement-time 5`
//! Target (issue 25): the fit ≤ 2 s. Measured on this shared 2-core machine
//! under load: fit 0.80 s, regressor 4.3 µs a state, base parameters 88 ms.

use std::hint::black_box;
use std::path::Path;

use criterion::{criterion_group, criterion_main, Criterion};
use puma_mpc::identify::{
    design, weighted_least_squares, BaseParameters, Criterion as Objective, ExcitationRequest,
    FourierTrajectory, FrictionTerms, Observations, Processing, Regressor,
};
use puma_mpc::robot::{load_urdf, DynamicsOptions, UrdfOptions};

fn identify(c: &mut Criterion) {
    let opts = UrdfOptions {
        tip: Some("panda_hand".into()),
        ..Default::default()
    };
    let path = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/..")).join("data/robots/panda.urdf");
    let mut chain = load_urdf(&path, &opts).unwrap().chain;
    for j in chain.joints.iter_mut() {
        j.armature = 0.1;
        j.viscous = 0.2;
        j.coulomb_pos = 0.5;
        j.coulomb_neg = -0.5;
    }
    let n = chain.dof();
    let reg = Regressor::new(&chain, FrictionTerms::default());
    let base = BaseParameters::of_regressor(&reg, 600, 25);
    // A deterministic excitation about the middle of the Panda's range.
    let start = [0.0, 0.0, 0.0, -1.5, 0.0, 1.8, 0.0];
    let free: Vec<Vec<f64>> = (0..n)
        .map(|j| {
            (0..8)
                .map(|k| 0.05 * (((j * 8 + k) as f64) * 1.7).sin())
                .collect()
        })
        .collect();
    let tr = FourierTrajectory::at_rest(0.1, 5, &start, &free);
    let rate = 1000.0;
    let samples = 20_000;
    let (mut q, mut tau) = (Vec::new(), Vec::new());
    let (mut a, mut b, mut cc, mut t) = (vec![0.0; n], vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    for k in 0..samples {
        tr.eval(k as f64 / rate, &mut a, &mut b, &mut cc);
        chain.rne_into(&a, &b, &cc, &DynamicsOptions::full(), &mut t);
        q.extend_from_slice(&a);
        tau.extend_from_slice(&t);
    }
    let processing = Processing::new(5.0, rate);

    c.bench_function("identify/fit_20s_1kHz_panda", |bch| {
        bch.iter(|| {
            let obs = Observations::from_measurements(
                &reg,
                &base,
                rate,
                black_box(&q),
                black_box(&tau),
                &processing,
            )
            .unwrap();
            weighted_least_squares(&obs, base.names()).unwrap()
        })
    });
    let mut y = vec![0.0; n * reg.columns()];
    c.bench_function("identify/regressor_panda", |bch| {
        bch.iter(|| reg.rows_into(black_box(&q[..n]), &tau[..n], &tau[n..2 * n], &mut y))
    });
    c.bench_function("identify/base_parameters_panda", |bch| {
        bch.iter(|| BaseParameters::of_regressor(black_box(&reg), 600, 25))
    });
    // The excitation optimisation as `puma-mpc excite` runs it on the
    // Panda: 300 trajectories, each at its largest feasible amplitude
    // (limits as experiments::identify::excitation_limits gives them).
    // The configuration names its URDF relative to the repository's root, as
    // a user runs `puma-mpc excite` there; cargo runs a bench in its own
    // package's directory (benches/).
    let root = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."));
    std::env::set_current_dir(root).expect("the repository's root");
    let (config, arm, _) = puma_mpc::experiments::identify::arm_config(
        &[root.join("experiments/panda-light-wrist.toml")],
        &puma_mpc::config::Overrides::default(),
    )
    .unwrap();
    let start = puma_mpc::experiments::identify::middle_pose(&arm);
    let request = ExcitationRequest {
        base_frequency: 0.1,
        harmonics: 5,
        limits: puma_mpc::experiments::identify::excitation_limits(&config, &arm, &start),
        start,
        seed: 0,
        evaluations: 300,
        criterion: Objective::Condition,
        friction: FrictionTerms::default(),
    };
    c.bench_function("identify/excite_panda_300", |bch| {
        bch.iter(|| design(arm.chain(), black_box(&request)).unwrap())
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = identify
}
criterion_main!(benches);
