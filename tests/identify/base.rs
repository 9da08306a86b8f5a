//! The base parameters of the three arms: their regressor reproduces the
//! full one, their names say what they combine.

use puma_mpc::identify::{unexcited, BaseParameters, FrictionTerms, Regressor};
use puma_mpc::robot::KinematicChain;

use super::arms::{panda, puma_dh, random_states, ur5, with_joint_terms};

/// `Y π = Y_b π_base` on states the base set was not computed from, to
/// 1e-10 of max(1, |τ|): β solves Y_d = Y_b β exactly up to rounding.
fn base_regressor_reproduces_the_full_one(chain: &KinematicChain, rigid_rank: usize) {
    let terms = FrictionTerms::default();
    let reg = Regressor::new(chain, terms);
    let base = BaseParameters::of_regressor(&reg, 200, 7);
    let n = chain.dof();
    // The rigid part has the rank Pinocchio's has (the fixture's numbers);
    // each joint adds Fv, Fc+ and Fc-, and the armature except where it
    // only acts with a link inertia: Ia1 with Izz1 (a fixed axis), and Ia2
    // with Izz2, because on all three arms axis 2 is perpendicular to axis
    // 1, so link 2's spin about its own axis is q̇2 alone, exactly what the
    // armature sees (Khalil & Dombre 2002, §12.3).
    assert_eq!(base.rank(), rigid_rank + 3 * n + (n - 2), "{}", chain.name);
    let pi = reg.standard_parameters(chain);
    let pb = base.from_standard(&pi);
    let states = random_states(n, 40, 99);
    let (q, qd, qdd): (Vec<_>, Vec<_>, Vec<_>) = states
        .into_iter()
        .map(|[a, b, c]| (a, b, c))
        .fold((vec![], vec![], vec![]), |mut acc, (a, b, c)| {
            acc.0.push(a);
            acc.1.push(b);
            acc.2.push(c);
            acc
        });
    let y = reg.stacked(&q, &qd, &qdd);
    let rows = q.len() * n;
    let mut yb = vec![0.0; rows * base.rank()];
    base.select_columns(&y, rows, &mut yb);
    for r in 0..rows {
        let full: f64 = y[r * reg.columns()..(r + 1) * reg.columns()]
            .iter()
            .zip(&pi)
            .map(|(a, b)| a * b)
            .sum();
        let reduced: f64 = yb[r * base.rank()..(r + 1) * base.rank()]
            .iter()
            .zip(&pb)
            .map(|(a, b)| a * b)
            .sum();
        assert!(
            (full - reduced).abs() <= 1e-10 * full.abs().max(1.0),
            "{} row {r}: {full} vs {reduced}",
            chain.name
        );
    }
    // A standard vector rebuilt from the base set has the same base set.
    let back = base.from_standard(&base.to_standard(&pb, &vec![0.0; pi.len()]));
    for (a, b) in pb.iter().zip(&back) {
        assert!((a - b).abs() <= 1e-12 * a.abs().max(1.0));
    }
    // The data the base set came from excite every base parameter.
    assert!(unexcited(&yb, rows, base.names()).is_empty());
}

#[test]
fn base_parameters_of_the_puma() {
    base_regressor_reproduces_the_full_one(&puma_dh(), 36);
}

#[test]
fn base_parameters_of_the_ur5() {
    base_regressor_reproduces_the_full_one(&with_joint_terms(ur5()), 36);
}

#[test]
fn base_parameters_of_the_panda() {
    base_regressor_reproduces_the_full_one(&with_joint_terms(panda()), 43);
}

/// The names say what combines: the PUMA's first joint turns about the
/// vertical, so its mass and first moments act on nothing, and its armature
/// acts only together with Izz1.
#[test]
fn base_names_say_what_they_combine() {
    let chain = puma_dh();
    let reg = Regressor::new(&chain, FrictionTerms::default());
    let base = BaseParameters::of_regressor(&reg, 200, 7);
    let none = base.no_effect();
    for p in ["m1", "mx1", "my1", "mz1", "Ixx1", "Iyy1", "Ixy1"] {
        assert!(none.contains(&p), "{p} should act on nothing: {none:?}");
    }
    for (izz, ia) in [("Izz1", "Ia1"), ("Izz2", "Ia2")] {
        let joined = base
            .names()
            .iter()
            .find(|n| n.split(' ').any(|w| w == izz || w == ia))
            .unwrap();
        let words: Vec<&str> = joined.split(' ').collect();
        assert!(words.contains(&izz) && words.contains(&ia), "{joined}");
    }
    // The shoulder offset a2 = 0.4318 m of the DH table is in the names.
    assert!(base.names().iter().any(|n| n.contains("0.4318 m")));
}

/// Data that move only the first joint cannot separate the other joints'
/// parameters: they are named, not a singular matrix.
#[test]
fn too_little_excitation_names_the_parameters() {
    let chain = puma_dh();
    let reg = Regressor::new(&chain, FrictionTerms::default());
    let base = BaseParameters::of_regressor(&reg, 200, 7);
    let n = chain.dof();
    let mut q = vec![];
    let mut qd = vec![];
    let mut qdd = vec![];
    for k in 0..200 {
        let t = k as f64 * 0.01;
        let mut a = vec![0.0, -0.5, 0.5, 0.0, 0.3, 0.0];
        a[0] = t.sin();
        q.push(a);
        qd.push(vec![t.cos(), 0.0, 0.0, 0.0, 0.0, 0.0]);
        qdd.push(vec![-t.sin(), 0.0, 0.0, 0.0, 0.0, 0.0]);
    }
    let y = reg.stacked(&q, &qd, &qdd);
    let rows = q.len() * n;
    let mut yb = vec![0.0; rows * base.rank()];
    base.select_columns(&y, rows, &mut yb);
    let missing = unexcited(&yb, rows, base.names());
    // Joint 6's friction never acts when it never moves.
    assert!(missing.iter().any(|m| m.starts_with("Fv6")), "{missing:?}");
    assert!(missing.iter().any(|m| m.starts_with("Fc+6")), "{missing:?}");
    assert!(missing.len() > base.rank() / 2, "{missing:?}");
}
