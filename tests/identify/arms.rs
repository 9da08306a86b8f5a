//! The three arms the identification tests use, and seeded random states.

use std::path::{Path, PathBuf};

use puma_mpc::robot::{load_urdf, KinematicChain, SerialArm, UrdfOptions};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A repository path.
pub fn root(rel: &str) -> PathBuf {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/..")).join(rel)
}

/// The PUMA 560 from its built-in DH table, with armature and friction.
pub fn puma_dh() -> KinematicChain {
    KinematicChain::from_serial_arm(&SerialArm::puma560(), "puma560")
}

/// A shipped URDF reduced to its chain (`tip` as the fixtures use).
pub fn urdf_chain(file: &str, tip: Option<&str>) -> KinematicChain {
    let opts = UrdfOptions {
        tip: tip.map(String::from),
        ..Default::default()
    };
    load_urdf(&root(&format!("data/robots/{file}")), &opts)
        .unwrap()
        .chain
}

/// The UR5 (tip wrist_3_link).
pub fn ur5() -> KinematicChain {
    urdf_chain("ur5.urdf", Some("wrist_3_link"))
}

/// The Panda's 7 arm joints (fingers locked at 0, tip panda_hand).
pub fn panda() -> KinematicChain {
    urdf_chain("panda.urdf", Some("panda_hand"))
}

/// Gives a URDF chain (which has no armature and little friction) joint
/// terms of the size a real arm has, asymmetric Coulomb included, so that
/// every regressor column is exercised.
pub fn with_joint_terms(mut chain: KinematicChain) -> KinematicChain {
    for (i, j) in chain.joints.iter_mut().enumerate() {
        let s = 1.0 + 0.1 * i as f64;
        j.armature = 0.1 * s;
        j.viscous = 0.5 * s;
        j.coulomb_pos = 0.8 * s;
        j.coulomb_neg = -0.6 * s;
    }
    chain
}

/// `count` seeded states: q in ±π, q̇ and q̈ in ±2 (rad, rad/s, rad/s²).
pub fn random_states(n: usize, count: usize, seed: u64) -> Vec<[Vec<f64>; 3]> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..count)
        .map(|_| {
            let q = (0..n)
                .map(|_| rng.gen_range(-std::f64::consts::PI..std::f64::consts::PI))
                .collect();
            let qd = (0..n).map(|_| rng.gen_range(-2.0..2.0)).collect();
            let qdd = (0..n).map(|_| rng.gen_range(-2.0..2.0)).collect();
            [q, qd, qdd]
        })
        .collect()
}
