//! The unit tests of `puma_mpc::config::robot`, moved out of
//! `src/config/robot.rs` so that `cargo test` compiles the library once.

use puma_mpc::config::robot::*;
use puma_mpc::config::JointValues;
use puma_mpc::config::RobotConfig;

fn ur5() -> RobotConfig {
    RobotConfig {
        urdf: Some(format!(
            "{}/data/robots/ur5.urdf",
            concat!(env!("CARGO_MANIFEST_DIR"), "/..")
        )),
        ..RobotConfig::default()
    }
}

fn error(rc: &RobotConfig) -> String {
    let e = load(rc, "c.toml")
        .expect_err("must be rejected")
        .to_string();
    assert!(!e.contains('\n'), "{e}");
    e
}

#[test]
fn the_table_sets_the_motor_parameters_per_joint() {
    let rc = RobotConfig {
        armature: Some(JointValues::All(0.25)),
        coulomb_neg: Some(JointValues::Each(vec![-1.0, -2.0, -3.0, -4.0, -5.0, -6.0])),
        ..ur5()
    };
    let (arm, hash) = load(&rc, "c.toml").unwrap();
    assert_eq!(hash.len(), 64);
    let chain = arm.chain();
    assert!(chain.joints.iter().all(|j| j.armature == 0.25));
    assert_eq!(chain.joints[2].coulomb_neg, -3.0);
    // Not given: the URDF's (UR5 has no <dynamics>).
    assert!(chain.joints.iter().all(|j| j.viscous == 0.0));
}

#[test]
fn a_wrong_count_names_the_field_and_both_counts() {
    let rc = RobotConfig {
        viscous: Some(JointValues::Each(vec![0.1, 0.2])),
        ..ur5()
    };
    let e = error(&rc);
    assert!(
        e.contains("robot.viscous") && e.contains("2 values for the 6 joints"),
        "{e}"
    );
}

#[test]
fn urdf_keys_without_a_urdf_are_refused() {
    let rc = RobotConfig {
        tip: Some("hand".into()),
        ..RobotConfig::default()
    };
    assert!(error(&rc).contains("robot.tip"));
}

#[test]
fn a_changed_urdf_is_refused_by_its_recorded_hash() {
    let rc = RobotConfig {
        urdf_sha256: Some("00".repeat(32)),
        ..ur5()
    };
    let e = error(&rc);
    assert!(
        e.contains("robot.urdf_sha256") && e.contains("changed"),
        "{e}"
    );
    let (_, hash) = load(&ur5(), "c.toml").unwrap();
    let rc = RobotConfig {
        urdf_sha256: Some(hash),
        ..ur5()
    };
    assert!(load(&rc, "c.toml").is_ok());
}

#[test]
fn negative_friction_from_the_table_is_refused() {
    let rc = RobotConfig {
        coulomb_pos: Some(JointValues::All(-1.0)),
        ..ur5()
    };
    assert!(error(&rc).contains("Coulomb"));
}
