//! The unit tests of `puma_mpc::control::outer_loops`, moved out of
//! `src/control/outer_loops.rs` so that `cargo test` compiles the library once.

use puma_mpc::control::outer_loops::*;
use puma_mpc::robot::JointVector;

/// Simulates ë = u exactly (ZOH double integrator per joint) from e(0) = e0.
fn run(
    mut law: impl FnMut(&ErrorState) -> JointVector,
    h: f64,
    steps: usize,
    e0: f64,
) -> Vec<ErrorState> {
    let mut x = ErrorState {
        e: JointVector::repeat(6, e0),
        e_dot: JointVector::zeros(6),
    };
    let mut out = vec![x];
    for _ in 0..steps {
        let u = law(&x);
        x.e += x.e_dot * h + u * (0.5 * h * h);
        x.e_dot += u * h;
        out.push(x);
    }
    out
}

#[test]
fn pd_with_critical_gains_decays_without_overshoot() {
    let pd = PdLoop::new(&[100.0; 6], &[20.0; 6]);
    let xs = run(|x| pd.output(x), 0.001, 2000, 0.5);
    // Continuous closed loop (s + 10)²: e(t) = e0 (1 + 10t) e^{−10t};
    // at t = 1 s, 11 e^{-10} e0 = 2.5e-4. The 1 ms ZOH changes it little.
    let e1 = xs[1000].e[0];
    let exact = 0.5 * 11.0 * (-10.0f64).exp();
    assert!((e1 - exact).abs() < 0.05 * exact, "{e1} vs {exact}");
    assert!(xs.iter().all(|x| x.e[0] > -1e-6), "no overshoot");
}

#[test]
fn pid_removes_a_constant_acceleration_disturbance() {
    let mut pid = PidLoop::new(&[300.0; 6], &[1000.0; 6], &[30.0; 6], 0.001);
    let zero = ErrorState {
        e: JointVector::zeros(6),
        e_dot: JointVector::zeros(6),
    };
    let mut x = zero;
    let w = 2.0; // ë = u + w
    for _ in 0..5000 {
        let u = pid.output(&x);
        x.e += x.e_dot * 0.001 + (u + JointVector::repeat(6, w)) * 0.5e-6;
        x.e_dot += (u + JointVector::repeat(6, w)) * 0.001;
    }
    assert!(x.e.amax() < 1e-6, "{}", x.e.amax());
    // The PD alone would leave e = w / Kp.
    let pd = PdLoop::new(&[300.0; 6], &[30.0; 6]);
    let mut y = zero;
    for _ in 0..5000 {
        let u = pd.output(&y) + JointVector::repeat(6, w);
        y.e += y.e_dot * 0.001 + u * 0.5e-6;
        y.e_dot += u * 0.001;
    }
    assert!((y.e[0] - w / 300.0).abs() < 1e-6);
}

#[test]
fn lqr_gain_is_stabilising_and_matches_the_scalar_riccati_solution() {
    let h = 0.01;
    let lqr = LqrLoop::new(h, &[1e4; 6], &[0.0; 6], &[1.0; 6]).unwrap();
    let k = lqr.gain();
    // Decoupled joints: K = [k_e I, k_v I].
    for i in 0..6 {
        for j in 0..6 {
            if i != j {
                assert!(k[(i, j)].abs() < 1e-9 && k[(i, 6 + j)].abs() < 1e-9);
            }
        }
    }
    let (ke, kv) = (k[(0, 0)], k[(0, 6)]);
    // Check against an independent scalar DARE by fixed-point iteration
    // on one joint's 2×2 problem.
    let a = nalgebra::Matrix2::new(1.0, h, 0.0, 1.0);
    let b = nalgebra::Vector2::new(0.5 * h * h, h);
    let q = nalgebra::Matrix2::new(1e4, 0.0, 0.0, 0.0);
    let mut x = q;
    for _ in 0..20_000 {
        let s = 1.0 + (b.transpose() * x * b)[0];
        let kk = (b.transpose() * x * a) / s;
        x = a.transpose() * x * a - (a.transpose() * x * b) * kk + q;
    }
    let s = 1.0 + (b.transpose() * x * b)[0];
    let kk = (b.transpose() * x * a) / s;
    assert!((ke - kk[0]).abs() < 1e-6 * kk[0].abs(), "{ke} vs {}", kk[0]);
    assert!((kv - kk[1]).abs() < 1e-6 * kk[1].abs());
    // Closed loop A − BK stable.
    let acl = a - b * nalgebra::RowVector2::new(ke, kv);
    let ev = acl.complex_eigenvalues();
    assert!(ev.iter().all(|z| z.norm() < 1.0));
    let xs = run(|x| lqr.output(x), h, 300, 0.5);
    assert!(xs[300].e.amax() < 1e-3);
}

#[test]
fn none_is_zero_and_names_are_the_cli_names() {
    let lp = OuterLoop::new(&OuterLoopSettings::None, 0.01).unwrap();
    assert_eq!(lp.name(), "none");
    let lp = OuterLoop::new(
        &OuterLoopSettings::Pd {
            kp: JointVector::repeat(6, 1.0),
            kd: JointVector::repeat(6, 1.0),
        },
        0.01,
    )
    .unwrap();
    assert_eq!(lp.name(), "pd");
}
