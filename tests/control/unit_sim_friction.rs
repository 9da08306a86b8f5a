//! The unit tests of `puma_mpc::sim::friction`, moved out of
//! `src/sim/friction.rs` so that `cargo test` compiles the library once.

use puma_mpc::robot::CoulombModel;
use puma_mpc::robot::JointVector;
use puma_mpc::robot::QZ;
use puma_mpc::sim::friction::*;

fn lugre() -> LuGre {
    let arm = puma_mpc::robot::Arm::puma560();
    LuGre::scaled(&arm, &JointVector::from(QZ), 1e-4, 0.5, 1.5, 0.01)
}

#[test]
fn lugre_steady_state_is_the_stribeck_curve() {
    // At ż = 0 the force is σ0·z_ss = g(v)·sign(v) in exact arithmetic;
    // 1e-6 relative to the level allows the rounding of z_ss = g/σ0.
    let l = lugre();
    let arm = puma_mpc::robot::Arm::puma560();
    for j in 0..6 {
        for &v in &[-1.0, -0.05, -0.01, -1e-3, 1e-4, 2e-3, 0.01, 0.3, 2.0] {
            let stribeck = CoulombModel::Stribeck {
                velocity_band: 1e-300,
                stiction_ratio: 1.5,
                stribeck_velocity: 0.01,
            }
            .torque(arm.joint_coulomb(j), v);
            let f = l.steady_friction(j, v);
            let scale = l.level(j, v);
            assert!(
                (f - stribeck).abs() <= 1e-6 * scale,
                "joint {j} v {v}: {f} vs {stribeck}"
            );
            assert!((l.bristle_rate(j, v, l.steady_deflection(j, v))).abs() < 1e-9);
        }
    }
}

#[test]
fn the_stribeck_level_falls_from_fs_to_tc() {
    let l = lugre();
    let (tcp, tcn) = l.levels[0];
    assert!((l.level(0, 0.0) - 1.5 * tcp).abs() < 1e-12);
    assert!((l.level(0, -1e-9) + 1.5 * tcn).abs() < 1e-9);
    assert!((l.level(0, 1.0) - tcp).abs() < 1e-12 * tcp);
    // Monotone decay in |v|.
    let mut last = f64::INFINITY;
    for i in 0..50 {
        let g = l.level(0, i as f64 * 1e-3);
        assert!(g <= last);
        last = g;
    }
}

/// `F·v − d/dt(½σ0z²)` of joint j at rate v and deflection z, with
/// viscous coefficient σ2: the power the friction absorbs beyond what
/// its bristles store.
fn absorbed(l: &LuGre, j: usize, v: f64, z: f64, sigma2: f64) -> f64 {
    let zd = l.bristle_rate(j, v, z);
    (l.friction(j, v, z) + sigma2 * v) * v - l.sigma0[j] * z * zd
}

#[test]
fn lugre_is_passive_up_to_its_passive_rate_and_not_beyond() {
    // Issue 29: the shipped parameters on the PUMA at q = 0. On a grid
    // of rates up to v_p and of deflections over the invariant set
    // |σ0 z| ≤ Fs, the friction absorbs power (≥ −1e-9 of its scale
    // F_s·v, rounding); a little above v_p (1.05–3.05 v_p here) some
    // deflection inside the set gives power back (constant σ1 is not
    // passive: Barabanov & Ortega 2000); in steady sliding it absorbs at
    // every rate.
    let arm = puma_mpc::robot::Arm::puma560();
    let l = lugre();
    let mut rates = Vec::new();
    for j in 0..6 {
        let sigma2 = arm.chain().joints[j].viscous;
        let vp = l.passive_rate(j, sigma2);
        rates.push(vp);
        let fs = 1.5 * l.levels[j].0.max(-l.levels[j].1);
        let zmax = fs / l.sigma0[j];
        for sign in [1.0, -1.0] {
            for iv in 1..=40 {
                let v = sign * vp * iv as f64 / 40.0;
                for iz in -50..=50 {
                    let z = zmax * iz as f64 / 50.0;
                    let p = absorbed(&l, j, v, z, sigma2);
                    assert!(p >= -1e-9 * fs * v.abs(), "joint {j} v {v} z {z}: {p}");
                }
            }
            // Above v_p (g falls to Tc within the Stribeck band, so the
            // first rate that gives power back can be a few v_p out).
            let gives_back = (1..=200).find(|k| {
                let v = sign * vp * (1.0 + 0.05 * *k as f64);
                (-50..=50).any(|iz| absorbed(&l, j, v, zmax * iz as f64 / 50.0, sigma2) < 0.0)
            });
            assert!(gives_back.is_some(), "joint {j}: passive up to 11 v_p");
            for &v in &[0.01, 0.1, 1.0, 3.0] {
                let v = sign * v;
                let p = absorbed(&l, j, v, l.steady_deflection(j, v), sigma2);
                assert!(p >= 0.0, "joint {j} sliding at {v}: {p}");
            }
        }
    }
    // The module docs' range, 0.037–0.098 rad/s.
    let (lo, hi) = rates
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(a, b), &v| (a.min(v), b.max(v)));
    assert!(
        lo >= 0.037 && hi <= 0.099,
        "v_p from {lo} to {hi}: {rates:?}"
    );
}

#[test]
fn lugre_is_scaled_to_each_joint() {
    // σ0·z_c is the mean Coulomb level; the presliding mode's damping
    // ratio σ1 / (2√(σ0 M_jj)) is the one asked for.
    let arm = puma_mpc::robot::Arm::puma560();
    let l = lugre();
    let m = arm.inertia(&JointVector::from(QZ), true);
    for j in 0..6 {
        let (p, n) = arm.joint_coulomb(j);
        assert!((l.sigma0[j] * 1e-4 - 0.5 * (p - n)).abs() < 1e-9);
        let zeta = l.sigma1[j] / (2.0 * (l.sigma0[j] * m[(j, j)]).sqrt());
        assert!((zeta - 0.5).abs() < 1e-12);
    }
}
