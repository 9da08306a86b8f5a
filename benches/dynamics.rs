//! Rigid-body dynamics of the PUMA 560 through the `Arm` a run holds (the
//! chain of its DH table): fkine, RNE, M(q), g(q), N(q, q̇), forward
//! dynamics, and one 10 ms control period of RK4 with 0.1 ms sub-steps;
//! then the chain kernels themselves, on slices and with every term
//! (`chain/…`), on the UR5, the Panda (to panda_hand, fingers locked) and
//! the PUMA 560.
//!
//! `cargo bench --bench dynamics -- --warm-up-time 1 --measurement-time 3`
//! Targets (this 2-core machine, release): RNE ≤ 1 µs, M(q) ≤ 1.5 µs,
//! forward dynamics ≤ 2.5 µs.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use puma_mpc::robot::{
    load_urdf, puma560, DynamicsOptions, JointState, JointVector, KinematicChain, Rk4Integrator,
    UrdfOptions, QN,
};

/// One state of `n` joints (spread-out values), the same for the `Arm`
/// benches and the chain kernels on slices, so that on the PUMA the two
/// differ only by the `Arm`'s joint-vector wrapping, not by the trigonometry
/// of different angles.
fn bench_state(n: usize) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    (
        (0..n).map(|j| 0.3 - 0.17 * j as f64).collect(),
        (0..n).map(|j| 0.5 - 0.21 * j as f64).collect(),
        (0..n).map(|j| 1.0 - 0.6 * j as f64).collect(),
    )
}

fn dynamics(c: &mut Criterion) {
    let arm = puma560();
    let opts = DynamicsOptions::full();
    let (q, qd, qdd) = bench_state(arm.dof());
    let (q, qd, qdd) = (
        JointVector::from_slice(&q),
        JointVector::from_slice(&qd),
        JointVector::from_slice(&qdd),
    );
    let tau = arm.rne(&q, &qd, &qdd, &opts);

    c.bench_function("fkine", |b| b.iter(|| arm.fkine(black_box(&q))));
    c.bench_function("rne", |b| {
        b.iter(|| arm.rne(black_box(&q), black_box(&qd), black_box(&qdd), &opts))
    });
    c.bench_function("inertia", |b| b.iter(|| arm.inertia(black_box(&q), true)));
    c.bench_function("gravity_load", |b| {
        b.iter(|| arm.gravity_load(black_box(&q)))
    });
    c.bench_function("nonlinear_torque", |b| {
        b.iter(|| arm.nonlinear_torque(black_box(&q), black_box(&qd), &opts))
    });
    c.bench_function("forward_dynamics", |b| {
        b.iter(|| arm.forward_dynamics(black_box(&q), black_box(&qd), black_box(&tau), &opts))
    });
    let start = JointState {
        q: JointVector::from(QN),
        qd,
    };
    let hold = arm.gravity_load(&JointVector::from(QN));
    let zero = JointVector::zeros(6);
    let mut rk4 = Rk4Integrator::new(1e-4);
    c.bench_function("rk4_period_10ms_100_substeps", |b| {
        b.iter(|| {
            let mut s = black_box(start);
            rk4.advance(&arm, &opts, &mut s, black_box(&hold), &zero, 0.01);
            s
        })
    });
}

/// The chain kernels on slices at [`bench_state`], with every term (as the
/// `Arm` benches above).
fn bench_chain(c: &mut Criterion, label: &str, chain: &KinematicChain) {
    let n = chain.dof();
    let (q, qd, qdd) = bench_state(n);
    let opts = DynamicsOptions::full();
    let mut tau = vec![0.0; n];
    chain.rne_into(&q, &qd, &qdd, &opts, &mut tau);
    let mut out = vec![0.0; n];
    let mut m = vec![0.0; n * n];
    c.bench_function(&format!("chain/{label}/rne"), |b| {
        b.iter(|| {
            chain.rne_into(
                black_box(&q),
                black_box(&qd),
                black_box(&qdd),
                &opts,
                &mut out,
            )
        })
    });
    c.bench_function(&format!("chain/{label}/inertia"), |b| {
        b.iter(|| chain.inertia_into(black_box(&q), true, &mut m))
    });
    c.bench_function(&format!("chain/{label}/forward_dynamics"), |b| {
        b.iter(|| {
            chain.forward_dynamics_into(
                black_box(&q),
                black_box(&qd),
                black_box(&tau),
                &opts,
                &mut out,
            )
        })
    });
}

fn chains(c: &mut Criterion) {
    let load = |file: &str, tip: Option<&str>| {
        let opts = UrdfOptions {
            tip: tip.map(str::to_string),
            ..UrdfOptions::default()
        };
        let path = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/..")).join(file);
        load_urdf(&path, &opts).expect("shipped URDF").chain
    };
    bench_chain(
        c,
        "panda",
        &load("data/robots/panda.urdf", Some("panda_hand")),
    );
    bench_chain(c, "ur5", &load("data/robots/ur5.urdf", None));
    bench_chain(c, "puma560", puma560().chain());
}

criterion_group!(benches, dynamics, chains);
criterion_main!(benches);
