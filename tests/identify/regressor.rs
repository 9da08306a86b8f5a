//! The regressor: `Y π` is the chain's inverse dynamics, and its rank is
//! Pinocchio's.

use nalgebra::DMatrix;
use puma_mpc::identify::{FrictionTerms, Regressor};
use puma_mpc::robot::{DynamicsOptions, KinematicChain};
use serde_json::Value;

use super::arms::{panda, puma_dh, random_states, root, ur5, urdf_chain, with_joint_terms};

const ALL_TERMS: FrictionTerms = FrictionTerms {
    viscous: true,
    coulomb: true,
    offset: true,
};

/// `Y(q, q̇, q̈) π_standard` against `rne` with every term (armature,
/// viscous, asymmetric Coulomb): the same recursion in another
/// arrangement, so they agree to rounding, 1e-10 of max(1, |τ|) (torques
/// are up to a few hundred N·m, whose rounding is ~1e-13).
fn regressor_is_rne(chain: &KinematicChain, seed: u64) {
    chain.validate().unwrap();
    let reg = Regressor::new(chain, ALL_TERMS);
    let n = chain.dof();
    assert_eq!(reg.columns(), 15 * n);
    let pi = reg.standard_parameters(chain);
    let mut y = vec![0.0; n * reg.columns()];
    let mut tau = vec![0.0; n];
    for [q, qd, qdd] in random_states(n, 50, seed) {
        reg.rows_into(&q, &qd, &qdd, &mut y);
        chain.rne_into(&q, &qd, &qdd, &DynamicsOptions::full(), &mut tau);
        for j in 0..n {
            let row = &y[j * reg.columns()..(j + 1) * reg.columns()];
            let got: f64 = row.iter().zip(&pi).map(|(a, b)| a * b).sum();
            let err = (got - tau[j]).abs() / tau[j].abs().max(1.0);
            assert!(
                err <= 1e-10,
                "{}: joint {j}: Y π = {got}, rne = {}",
                chain.name,
                tau[j]
            );
        }
    }
}

#[test]
fn regressor_times_standard_parameters_is_rne_on_the_puma() {
    regressor_is_rne(&puma_dh(), 1);
}

#[test]
fn regressor_times_standard_parameters_is_rne_on_the_ur5() {
    regressor_is_rne(&with_joint_terms(ur5()), 2);
}

#[test]
fn regressor_times_standard_parameters_is_rne_on_the_panda() {
    regressor_is_rne(&with_joint_terms(panda()), 3);
}

/// A prismatic joint in the chain: the UR5 with its second joint turned
/// into a slide along the same axis (only the kind changes), so both joint
/// kinds of the recursion are checked against `rne`.
#[test]
fn regressor_is_rne_with_a_prismatic_joint() {
    let mut chain = with_joint_terms(ur5());
    chain.joints[1].kind = puma_mpc::robot::JointKind::Prismatic;
    regressor_is_rne(&chain, 4);
}

/// The parameter vector round-trips through a chain: π → chain → π.
#[test]
fn standard_parameters_round_trip_through_a_chain() {
    let chain = with_joint_terms(panda());
    let reg = Regressor::new(&chain, FrictionTerms::default());
    let pi = reg.standard_parameters(&chain);
    let back = reg.standard_parameters(&reg.chain_with_parameters(&pi));
    for (k, (a, b)) in pi.iter().zip(&back).enumerate() {
        assert!(
            (a - b).abs() <= 1e-12 * a.abs().max(1.0),
            "{}: {a} vs {b}",
            reg.names()[k]
        );
    }
    assert_eq!(reg.names()[0], "m1");
    assert_eq!(reg.names()[9], "Izz1");
    assert_eq!(reg.names()[70], "Ia1");
    assert_eq!(reg.names()[73], "Fc-1");
}

fn matrix(v: &Value) -> Vec<Vec<f64>> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|r| {
            r.as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect()
        })
        .collect()
}

/// The rigid-body part of our regressor (10 n columns) stacked over the
/// fixture's states has the rank of Pinocchio's `computeJointTorqueRegressor`
/// on the same states. Both are in different frames per link (an
/// invertible map), so the ranks must be equal; numpy's rule (σ > σ_max ·
/// max(rows, cols) · ε) is used for both, and the fixture records that
/// Pinocchio's gap is ~14 orders wide, so the rule is not on a knife edge.
#[test]
fn regressor_rank_equals_pinocchios() {
    let text =
        std::fs::read_to_string(root("tests/fixtures/identify/regressor_rank.json")).unwrap();
    let fixture: Value = serde_json::from_str(&text).unwrap();
    let arms = [
        ("puma560", urdf_chain("puma560.urdf", None)),
        ("ur5", ur5()),
        ("panda", panda()),
    ];
    for (name, chain) in arms {
        let f = &fixture[name];
        let n = chain.dof();
        assert_eq!(f["n"].as_u64().unwrap() as usize, n, "{name}");
        let (q, qd, qdd) = (matrix(&f["q"]), matrix(&f["qd"]), matrix(&f["qdd"]));
        let reg = Regressor::new(&chain, FrictionTerms::default());
        let p = reg.columns();
        let stacked = reg.stacked(&q, &qd, &qdd);
        let rigid = reg.inertial_columns();
        let rows = q.len() * n;
        let y = DMatrix::from_fn(rows, rigid, |r, c| stacked[r * p + c]);
        let sv = y.singular_values();
        let max = sv.max();
        let tol = max * rows.max(rigid) as f64 * f64::EPSILON;
        let rank = sv.iter().filter(|s| **s > tol).count();
        let want = f["rank"].as_u64().unwrap() as usize;
        assert!(f["sv_next_over_max"].as_f64().unwrap() < 1e-12);
        assert!(f["sv_rank_over_max"].as_f64().unwrap() > 1e-4);
        assert_eq!(rank, want, "{name}: our rank {rank}, Pinocchio's {want}");
        // Our own gap is as clear as Pinocchio's.
        let mut s: Vec<f64> = sv.iter().copied().collect();
        s.sort_by(|a, b| b.partial_cmp(a).unwrap());
        assert!(s[rank - 1] / max > 1e-6 && (rank == s.len() || s[rank] / max < 1e-12));
    }
}
