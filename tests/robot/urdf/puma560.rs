//! The PUMA 560 through its URDF (`data/robots/puma560.urdf`, motor table in
//! `experiments/puma560-urdf.toml`, both written by
//! `examples/write_puma560_urdf.rs`) against the Robotics Toolbox reference
//! rows of tests/fixtures/dynamics and against the built-in arm (the chain
//! of the DH table).
//!
//! Tolerances: 1e-10·max(1, |ref|) for torques, inertias and accelerations
//! (the bound; the reference files carry 17 digits, and the two
//! chains differ only in the rounding of their placements and inertias,
//! 1e-13 here); 1e-12 for poses.

use std::path::{Path, PathBuf};

use puma_mpc::config::{self, Config};
use puma_mpc::io::{read_numeric_table, TableSpec};
use puma_mpc::robot::batch::joint_names as names;
use puma_mpc::robot::{puma560, Arm, DynamicsOptions, Friction, JointVector};

fn root(rel: &str) -> PathBuf {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/..")).join(rel)
}

fn urdf_arm() -> Arm {
    let mut c: Config = config::load(&root("experiments/puma560-urdf.toml")).unwrap();
    c.robot.urdf = Some(root("data/robots/puma560.urdf").display().to_string());
    config::robot(&c, "experiments/puma560-urdf.toml").unwrap()
}

fn close(what: &str, got: &[f64], want: &[f64], tol: f64) {
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        assert!(
            (g - w).abs() <= tol * w.abs().max(1.0),
            "{what}[{i}]: got {g:e}, want {w:e}"
        );
    }
}

#[test]
fn urdf_puma_reproduces_the_reference_rne_with_every_term() {
    let arm = urdf_arm();
    assert_eq!(arm.dof(), 6);
    let cases = [
        ("rne_reference.csv", DynamicsOptions::full()),
        (
            "rne_nocoulomb.csv",
            DynamicsOptions {
                friction: Friction::Viscous,
                ..DynamicsOptions::full()
            },
        ),
        (
            "rne_nofriction.csv",
            DynamicsOptions {
                friction: Friction::None,
                ..DynamicsOptions::full()
            },
        ),
        ("rne_rigidbody.csv", DynamicsOptions::rigid_body()),
    ];
    for (file, opts) in cases {
        let cols: Vec<String> = ["q", "qd", "qdd", "tau"]
            .iter()
            .flat_map(|p| names(p, 6))
            .collect();
        let table = read_numeric_table(
            &root(&format!("tests/fixtures/dynamics/{file}")),
            &TableSpec::new().required(cols),
        )
        .unwrap();
        assert!(table.n_rows() >= 10);
        for r in 0..table.n_rows() {
            let row = table.row(r);
            let mut tau = [0.0; 6];
            arm.rne_into(&row[0..6], &row[6..12], &row[12..18], &opts, &mut tau);
            close(&format!("{file} row {r}"), &tau, &row[18..24], 1e-10);
        }
    }
}

#[test]
fn urdf_puma_matches_the_built_in_inertia_forward_dynamics_and_pose() {
    let arm = urdf_arm();
    let dh = puma560();
    let table = read_numeric_table(
        &root("tests/fixtures/dynamics/rne_reference.csv"),
        &TableSpec::new().required(["q", "qd", "qdd"].iter().flat_map(|p| names(p, 6))),
    )
    .unwrap();
    for r in 0..table.n_rows() {
        let row = table.row(r);
        let q = JointVector::from_slice(&row[0..6]);
        let qd = JointVector::from_slice(&row[6..12]);
        let m = arm.inertia(&q, true);
        let want = dh.inertia(&q, true);
        close(&format!("M row {r}"), m.as_slice(), want.as_slice(), 1e-10);
        let tau = dh.gravity_load(&q) + JointVector::from_slice(&row[12..18]);
        for opts in [DynamicsOptions::full(), DynamicsOptions::rigid_body()] {
            let a = arm.forward_dynamics(&q, &qd, &tau, &opts);
            let want = dh.forward_dynamics(&q, &qd, &tau, &opts);
            close(
                &format!("qdd row {r}"),
                a.as_slice(),
                want.as_slice(),
                1e-10,
            );
        }
        let t = arm.fkine(&q);
        assert!((t - dh.fkine(&q)).amax() <= 1e-12, "pose row {r}");
    }
}

/// The committed URDF is what the generator writes from today's DH table:
/// read back, it is the built-in chain (joint names aside) to rounding.
#[test]
fn the_committed_urdf_is_the_built_in_table() {
    let urdf = urdf_arm();
    let puma = puma560();
    let (urdf, built_in) = (urdf.chain(), puma.chain());
    for (a, b) in urdf.joints.iter().zip(&built_in.joints) {
        assert!((a.rotation - b.rotation).amax() < 1e-15, "{}", a.name);
        assert!((a.translation - b.translation).amax() < 1e-15, "{}", a.name);
        // A massless body's centre of mass is arbitrary (link 1 has none).
        if b.mass > 0.0 {
            assert!((a.com - b.com).amax() < 1e-15, "{}", a.name);
        }
        assert!((a.inertia - b.inertia).amax() < 1e-15, "{}", a.name);
        assert_eq!(a.mass, b.mass);
        assert_eq!(a.limits, b.limits);
        assert_eq!(
            (a.armature, a.viscous, a.coulomb_pos, a.coulomb_neg),
            (b.armature, b.viscous, b.coulomb_pos, b.coulomb_neg),
            "{}: motor table",
            a.name
        );
    }
}
