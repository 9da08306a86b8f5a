//! URDF arms against Pinocchio: UR5 (`buildModelFromUrdf`) and the Panda to
//! `panda_hand` with its fingers locked (`buildReducedModel`), from the
//! fixtures that `tests/fixtures/urdf/generate.py` wrote (provenance in its
//! README), and a revolute–prismatic–revolute test arm
//! (`tests/fixtures/urdf/rp_arm.urdf`, fixture by `generate_rp.py`). Each
//! fixture row is a random state within the joint limits.
//!
//! Tolerances: `|x − ref| ≤ 1e-9 · max(1, |ref|)` for torques, inertias,
//! gravity and accelerations (the fixtures carry 17 significant digits and
//! Pinocchio's own identities hold to 3e-12 on them: what is left beyond
//! 1e-9 is a modelling difference, not round-off). Poses (unit rotations,
//! positions under 1.5 m) at 1e-12 absolute.

use std::path::{Path, PathBuf};

use puma_mpc::io::{read_numeric_table, NumericTable, TableSpec};
use puma_mpc::robot::batch::{joint_names as names, matrix_names};
use puma_mpc::robot::{load_urdf, DynamicsOptions, KinematicChain, UrdfOptions};

fn root(rel: &str) -> PathBuf {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/..")).join(rel)
}

struct Fixture {
    chain: KinematicChain,
    table: NumericTable,
    meta: serde_json::Value,
}

fn fixture(arm: &str, tip: Option<&str>, locked: &[&str]) -> Fixture {
    let meta: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(root(&format!("tests/fixtures/urdf/{arm}.json"))).unwrap(),
    )
    .unwrap();
    let opts = UrdfOptions {
        tip: tip.map(str::to_string),
        locked: locked.iter().map(|j| (j.to_string(), 0.0)).collect(),
    };
    let loaded = load_urdf(&root(&format!("data/robots/{arm}.urdf")), &opts).unwrap();
    let n = loaded.chain.dof();
    let columns = [
        names("q", n),
        names("qd", n),
        names("qdd", n),
        names("tau", n),
        matrix_names("M", n),
        names("g", n),
        matrix_names("T", 4),
        names("tau_fd", n),
        names("qdd_fd", n),
    ];
    let spec = TableSpec::new().required(columns.iter().flatten().cloned());
    let table =
        read_numeric_table(&root(&format!("tests/fixtures/urdf/{arm}.csv")), &spec).unwrap();
    assert!(
        table.n_rows() >= 40,
        "{arm}: the issue asks for 40 states or more"
    );
    Fixture {
        chain: loaded.chain,
        table,
        meta,
    }
}

fn assert_close(what: &str, got: &[f64], want: &[f64], tol: f64, relative: bool) {
    assert_eq!(got.len(), want.len());
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        let scale = if relative { w.abs().max(1.0) } else { 1.0 };
        assert!(
            (g - w).abs() <= tol * scale,
            "{what}[{i}]: got {g:e}, want {w:e}, diff {:e}",
            (g - w).abs()
        );
    }
}

fn check(arm: &str, f: &Fixture) {
    let chain = &f.chain;
    let joint_names: Vec<&str> = chain.joints.iter().map(|j| j.name.as_str()).collect();
    let want: Vec<&str> = f.meta["joint_names"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    assert_eq!(joint_names, want, "{arm}: joint order");
    // <limit> and <dynamics> as Pinocchio read them, exactly (both parse
    // the same decimal text).
    let list = |key: &str| -> Vec<f64> {
        f.meta[key]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect()
    };
    let of = |get: fn(&puma_mpc::robot::ChainJoint) -> f64| -> Vec<f64> {
        chain.joints.iter().map(get).collect()
    };
    assert_eq!(
        of(|j| j.limits[0]),
        list("lower_position_limit"),
        "{arm}: lower"
    );
    assert_eq!(
        of(|j| j.limits[1]),
        list("upper_position_limit"),
        "{arm}: upper"
    );
    assert_eq!(of(|j| j.effort), list("effort_limit"), "{arm}: effort");
    assert_eq!(
        of(|j| j.velocity),
        list("velocity_limit"),
        "{arm}: velocity"
    );
    assert_eq!(of(|j| j.viscous), list("urdf_damping"), "{arm}: damping");
    assert_eq!(
        of(|j| j.coulomb_pos),
        list("urdf_friction"),
        "{arm}: friction"
    );
    check_rows(arm, chain, &f.table);
}

/// Every row of `table` (the fixtures' columns) against `chain`.
fn check_rows(arm: &str, chain: &KinematicChain, table: &NumericTable) {
    let n = chain.dof();
    let opts = DynamicsOptions::rigid_body();
    for r in 0..table.n_rows() {
        let row = table.row(r);
        let at = |k: usize| &row[k * n..(k + 1) * n];
        let (q, qd, qdd) = (at(0), at(1), at(2));
        let mut tau = vec![0.0; n];
        chain.rne_into(q, qd, qdd, &opts, &mut tau);
        assert_close(&format!("{arm} row {r} tau"), &tau, at(3), 1e-9, true);
        let mut m = vec![0.0; n * n];
        chain.inertia_into(q, false, &mut m);
        let m_ref = &row[4 * n..4 * n + n * n];
        assert_close(&format!("{arm} row {r} M"), &m, m_ref, 1e-9, true);
        let after_m = 4 * n + n * n;
        let mut g = vec![0.0; n];
        chain.gravity_into(q, &mut g);
        assert_close(
            &format!("{arm} row {r} g"),
            &g,
            &row[after_m..after_m + n],
            1e-9,
            true,
        );
        let t = chain.fkine(q);
        let t_row: Vec<f64> = (0..16).map(|k| t[(k / 4, k % 4)]).collect();
        let t_ref = &row[after_m + n..after_m + n + 16];
        assert_close(&format!("{arm} row {r} pose"), &t_row, t_ref, 1e-12, false);
        let fd = after_m + n + 16;
        let mut qdd_fd = vec![0.0; n];
        chain.forward_dynamics_into(q, qd, &row[fd..fd + n], &opts, &mut qdd_fd);
        assert_close(
            &format!("{arm} row {r} forward dynamics"),
            &qdd_fd,
            &row[fd + n..fd + 2 * n],
            1e-9,
            true,
        );
    }
}

#[test]
fn ur5_matches_pinocchio() {
    let f = fixture("ur5", None, &[]);
    assert_eq!(f.chain.dof(), 6);
    assert_eq!(
        f.chain.tip_link, "wrist_3_link",
        "default tip: end of the longest chain"
    );
    check("ur5", &f);
}

#[test]
fn panda_to_the_hand_with_locked_fingers_matches_pinocchio() {
    let f = fixture("panda", Some("panda_hand"), &[]);
    assert_eq!(f.chain.dof(), 7);
    check("panda", &f);
    // The fingers' mass is merged into the last body, not lost: the moving
    // bodies weigh what Pinocchio's computeTotalMass gives (1e-12 kg: a sum
    // of a dozen masses given to 6 digits).
    let mass: f64 = f.chain.joints.iter().map(|j| j.mass).sum();
    let want = f.meta["total_mass"].as_f64().unwrap();
    assert!((mass - want).abs() < 1e-12, "moving mass {mass} vs {want}");
}

#[test]
fn panda_locking_the_fingers_by_name_at_zero_is_the_default() {
    let by_name = fixture("panda", Some("panda_hand"), &["panda_finger_joint1"]);
    let default = fixture("panda", Some("panda_hand"), &[]);
    assert_eq!(by_name.chain, default.chain);
}

#[test]
fn a_revolute_prismatic_chain_matches_pinocchio() {
    // Issue 29: the other prismatic test is a one-joint vertical slide, whose
    // velocity terms vanish. Here the slide is radial to the turning base
    // (2ω×ḋ on the slider, ω×(ω×d) back on the base) and tilted, under a
    // wrist, with off-centre masses and full inertia tensors.
    let loaded = load_urdf(
        &root("tests/fixtures/urdf/rp_arm.urdf"),
        &UrdfOptions::default(),
    )
    .unwrap();
    let chain = loaded.chain;
    assert_eq!(chain.dof(), 3);
    assert_eq!(chain.joints[1].kind, puma_mpc::robot::JointKind::Prismatic);
    let n = 3;
    let columns = [
        names("q", n),
        names("qd", n),
        names("qdd", n),
        names("tau", n),
        matrix_names("M", n),
        names("g", n),
        matrix_names("T", 4),
        names("tau_fd", n),
        names("qdd_fd", n),
    ];
    let spec = TableSpec::new().required(columns.iter().flatten().cloned());
    let table = read_numeric_table(&root("tests/fixtures/urdf/rp_arm.csv"), &spec).unwrap();
    assert_eq!(table.n_rows(), 40);
    // The velocity terms are there to be checked: τ(q, q̇, 0) − g(q) is
    // large on some row.
    let opts = DynamicsOptions::rigid_body();
    let mut velocity_terms = 0.0f64;
    for r in 0..table.n_rows() {
        let row = table.row(r);
        let (mut h, mut g) = (vec![0.0; n], vec![0.0; n]);
        chain.rne_into(&row[..n], &row[n..2 * n], &[0.0; 3], &opts, &mut h);
        chain.gravity_into(&row[..n], &mut g);
        velocity_terms = h
            .iter()
            .zip(&g)
            .fold(velocity_terms, |m, (a, b)| m.max((a - b).abs()));
    }
    assert!(velocity_terms > 1.0, "{velocity_terms}");
    check_rows("rp_arm", &chain, &table);
}
