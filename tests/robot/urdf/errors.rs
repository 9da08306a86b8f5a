//! A URDF the suite cannot use gets one line naming the file and the
//! element, never a panic: mimic and floating joints on the chain, mimics of
//! moving joints, unknown or cyclic mimics, a missing
//! tip, a chain end without inertia, malformed XML, too many joints, tied
//! chains, xacro, bad `robot.locked` names.

use puma_mpc::robot::{urdf_from_str, UrdfOptions, MAX_JOINTS};

const INERTIAL: &str = r#"<inertial><mass value="1"/><origin xyz="0 0 0.1"/>
  <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>"#;

fn link(name: &str, inertial: bool) -> String {
    if inertial {
        format!(r#"<link name="{name}">{INERTIAL}</link>"#)
    } else {
        format!(r#"<link name="{name}"/>"#)
    }
}

fn joint(name: &str, kind: &str, parent: &str, child: &str, extra: &str) -> String {
    format!(
        r#"<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>
        <origin xyz="0 0 0.2" rpy="0 0 0"/><axis xyz="0 1 0"/>
        <limit lower="-1" upper="1" effort="10" velocity="2"/>{extra}</joint>"#
    )
}

/// A chain of `n` revolute joints `j1..jn` over links `l0..ln`, plus `more`.
fn chain_urdf(n: usize, more: &str) -> String {
    let mut s = String::from(r#"<?xml version="1.0"?><robot name="test">"#);
    s += &link("l0", false);
    for i in 1..=n {
        s += &link(&format!("l{i}"), true);
        s += &joint(
            &format!("j{i}"),
            "revolute",
            &format!("l{}", i - 1),
            &format!("l{i}"),
            "",
        );
    }
    s + more + "</robot>"
}

fn error(text: &str, opts: &UrdfOptions) -> String {
    let e = urdf_from_str(text, "arm.urdf", opts).expect_err("must be rejected");
    let msg = e.to_string();
    assert!(!msg.contains('\n'), "one line: {msg}");
    assert!(msg.starts_with("arm.urdf: "), "names the file: {msg}");
    msg
}

fn tip(name: &str) -> UrdfOptions {
    UrdfOptions {
        tip: Some(name.into()),
        ..UrdfOptions::default()
    }
}

#[test]
fn a_plain_chain_loads() {
    let loaded = urdf_from_str(&chain_urdf(3, ""), "arm.urdf", &UrdfOptions::default()).unwrap();
    assert_eq!(loaded.chain.dof(), 3);
    assert_eq!(loaded.chain.tip_link, "l3");
}

#[test]
fn mimic_joint_on_the_chain_is_named() {
    let more = link("l4", true)
        + &joint(
            "j4",
            "revolute",
            "l3",
            "l4",
            r#"<mimic joint="j3" multiplier="1"/>"#,
        );
    let msg = error(&chain_urdf(3, &more), &UrdfOptions::default());
    assert!(msg.contains("'j4'") && msg.contains("mimic"), "{msg}");
}

/// l0..l3 by j1..j3, then l3 → l4 → l5 by j4, j5 (the chain to l5), and
/// `more` hanging off it.
fn five_joints(more: &str) -> String {
    let rest = link("l4", true)
        + &joint("j4", "revolute", "l3", "l4", "")
        + &link("l5", true)
        + &joint("j5", "revolute", "l4", "l5", "");
    chain_urdf(3, &(rest + more))
}

fn locked(pairs: &[(&str, f64)]) -> UrdfOptions {
    UrdfOptions {
        tip: Some("l5".into()),
        locked: pairs.iter().map(|(k, v)| (k.to_string(), *v)).collect(),
    }
}

#[test]
fn a_mimic_of_a_moving_chain_joint_is_refused_unless_locked() {
    // Issue 29: f1 was locked at its own default 0 while j3, which it
    // mimics, moves on the chain; now one line names both joints.
    let text = five_joints(
        &(link("finger", true)
            + &joint("f1", "prismatic", "l3", "finger", r#"<mimic joint="j3"/>"#)),
    );
    let msg = error(&text, &locked(&[]));
    assert!(
        msg.contains("'f1'") && msg.contains("'j3'") && msg.contains("mimic"),
        "{msg}"
    );
    // Locked explicitly: held where the user says.
    let loaded = urdf_from_str(&text, "arm.urdf", &locked(&[("f1", 0.02)])).unwrap();
    assert_eq!(loaded.chain.dof(), 5);
    assert_eq!(loaded.locked, vec![("f1".to_string(), 0.02)]);
    // The locked finger's kilogram rides on l3's body.
    assert!((loaded.chain.joints[2].mass - 2.0).abs() < 1e-15);
}

#[test]
fn a_locked_mimic_takes_the_value_its_masters_lock_implies() {
    // f1 = 2·f0 + 0.1, and f2 (on f1's link) = −f1: a mimic of a mimic.
    let text = five_joints(
        &(link("a", true)
            + &joint("f0", "prismatic", "l3", "a", "")
            + &link("b", true)
            + &joint(
                "f1",
                "prismatic",
                "l3",
                "b",
                r#"<mimic joint="f0" multiplier="2" offset="0.1"/>"#,
            )
            + &link("c", true)
            + &joint(
                "f2",
                "revolute",
                "b",
                "c",
                r#"<mimic joint="f1" multiplier="-1"/>"#,
            )),
    );
    let sorted = |mut v: Vec<(String, f64)>| {
        v.sort_by(|a, b| a.0.cmp(&b.0));
        v
    };
    for f0 in [0.0, 0.3] {
        let f1 = 2.0 * f0 + 0.1;
        let f2 = -f1;
        let implied = urdf_from_str(&text, "arm.urdf", &locked(&[("f0", f0)])).unwrap();
        assert_eq!(
            sorted(implied.locked.clone()),
            [("f0", f0), ("f1", f1), ("f2", f2)].map(|(k, v)| (k.to_string(), v)),
            "f0 = {f0}"
        );
        // The same arm as every joint locked by hand at those values.
        let explicit = urdf_from_str(
            &text,
            "arm.urdf",
            &locked(&[("f0", f0), ("f1", f1), ("f2", f2)]),
        )
        .unwrap();
        assert_eq!(implied.chain, explicit.chain, "f0 = {f0}");
    }
    // A hand-set value the mimic contradicts names both joints.
    let msg = error(&text, &locked(&[("f0", 0.3), ("f1", 0.5)]));
    assert!(
        msg.contains("'f1'") && msg.contains("'f0'") && msg.contains("0.7"),
        "{msg}"
    );
}

#[test]
fn a_mimic_of_an_unknown_joint_or_a_mimic_cycle_is_named() {
    let unknown = five_joints(
        &(link("a", true) + &joint("f0", "prismatic", "l3", "a", r#"<mimic joint="ghost"/>"#)),
    );
    let msg = error(&unknown, &locked(&[]));
    assert!(msg.contains("'f0'") && msg.contains("'ghost'"), "{msg}");
    let cycle = five_joints(
        &(link("a", true)
            + &joint("f0", "prismatic", "l3", "a", r#"<mimic joint="f1"/>"#)
            + &link("b", true)
            + &joint("f1", "prismatic", "l3", "b", r#"<mimic joint="f0"/>"#)),
    );
    let msg = error(&cycle, &locked(&[]));
    assert!(
        msg.contains("'f0'") && msg.contains("'f1'") && msg.contains("cycle"),
        "{msg}"
    );
}

#[test]
fn the_pandas_second_finger_follows_the_first() {
    // panda_finger_joint2 mimics panda_finger_joint1: opening the first
    // to 0.04 m opens both (issue 29: the second stayed at 0).
    let text = std::fs::read_to_string(concat!(
        concat!(env!("CARGO_MANIFEST_DIR"), "/.."),
        "/data/robots/panda.urdf"
    ))
    .unwrap();
    let opts = |pairs: &[(&str, f64)]| UrdfOptions {
        tip: Some("panda_hand".into()),
        locked: pairs.iter().map(|(k, v)| (k.to_string(), *v)).collect(),
    };
    let one = urdf_from_str(&text, "panda.urdf", &opts(&[("panda_finger_joint1", 0.04)])).unwrap();
    assert!(
        one.locked
            .contains(&("panda_finger_joint2".to_string(), 0.04)),
        "{:?}",
        one.locked
    );
    let both = urdf_from_str(
        &text,
        "panda.urdf",
        &opts(&[("panda_finger_joint1", 0.04), ("panda_finger_joint2", 0.04)]),
    )
    .unwrap();
    assert_eq!(one.chain, both.chain);
    // Closed (the default): both at 0, the fixtures' arm.
    let closed = urdf_from_str(&text, "panda.urdf", &opts(&[])).unwrap();
    let mut values = closed.locked.clone();
    values.sort_by(|a, b| a.0.cmp(&b.0));
    assert_eq!(
        values,
        [("panda_finger_joint1", 0.0), ("panda_finger_joint2", 0.0)]
            .map(|(k, v)| (k.to_string(), v))
    );
    assert_ne!(
        closed.chain, one.chain,
        "open fingers move the hand's inertia"
    );
}

#[test]
fn floating_joint_on_the_chain_is_named() {
    let more = link("l4", true) + &joint("free", "floating", "l3", "l4", "");
    let msg = error(&chain_urdf(3, &more), &tip("l4"));
    assert!(msg.contains("'free'") && msg.contains("floating"), "{msg}");
}

#[test]
fn planar_joint_is_named() {
    let more = link("l4", true) + &joint("slide", "planar", "l3", "l4", "");
    let msg = error(&chain_urdf(3, &more), &tip("l4"));
    assert!(msg.contains("'slide'") && msg.contains("planar"), "{msg}");
}

#[test]
fn missing_tip_is_named() {
    let msg = error(&chain_urdf(3, ""), &tip("hand"));
    assert!(msg.contains("'hand'") && msg.contains("tip"), "{msg}");
}

#[test]
fn chain_end_without_inertia_is_named() {
    let more = link("l4", false) + &joint("j4", "revolute", "l3", "l4", "");
    let msg = error(&chain_urdf(3, &more), &UrdfOptions::default());
    assert!(msg.contains("'l4'") && msg.contains("<inertial>"), "{msg}");
}

#[test]
fn a_massless_link_between_two_joints_is_fine() {
    let more = link("l4", false)
        + &joint("j4", "revolute", "l3", "l4", "")
        + &link("l5", true)
        + &joint("j5", "revolute", "l4", "l5", "");
    let loaded = urdf_from_str(&chain_urdf(3, &more), "arm.urdf", &UrdfOptions::default()).unwrap();
    assert_eq!(loaded.chain.dof(), 5);
}

#[test]
fn malformed_xml_is_one_line() {
    let msg = error(
        "<robot name=\"x\"><link name=\"a\"></robot",
        &UrdfOptions::default(),
    );
    assert!(msg.contains("not a valid URDF"), "{msg}");
    let msg = error("not xml at all", &UrdfOptions::default());
    assert!(msg.contains("not a valid URDF"), "{msg}");
}

#[test]
fn unknown_joint_type_is_rejected() {
    let more = link("l4", true) + &joint("ball", "ball", "l3", "l4", "");
    let msg = error(&chain_urdf(3, &more), &UrdfOptions::default());
    assert!(msg.contains("not a valid URDF"), "{msg}");
}

#[test]
fn more_than_twelve_joints_is_rejected() {
    let msg = error(&chain_urdf(MAX_JOINTS + 1, ""), &UrdfOptions::default());
    assert!(
        msg.contains("13 movable joints") && msg.contains("12"),
        "{msg}"
    );
    assert!(urdf_from_str(&chain_urdf(MAX_JOINTS, ""), "a", &UrdfOptions::default()).is_ok());
}

#[test]
fn tied_chains_are_named() {
    let more = link("a", true)
        + &joint("ja", "revolute", "l2", "a", "")
        + &link("b", true)
        + &joint("jb", "revolute", "l2", "b", "");
    let msg = error(&chain_urdf(2, &more), &UrdfOptions::default());
    assert!(
        msg.contains("tie") && msg.contains("a, b") && msg.contains("--tip"),
        "{msg}"
    );
}

#[test]
fn xacro_is_refused_with_a_hint() {
    let text = r#"<robot xmlns:xacro="http://ros.org/wiki/xacro" name="x"><xacro:include filename="a.xacro"/></robot>"#;
    let msg = error(text, &UrdfOptions::default());
    assert!(msg.contains("xacro"), "{msg}");
}

#[test]
fn locked_names_must_be_joints_off_the_chain() {
    let mut opts = UrdfOptions::default();
    opts.locked.insert("nope".into(), 0.1);
    let msg = error(&chain_urdf(3, ""), &opts);
    assert!(msg.contains("'nope'"), "{msg}");
    let mut opts = UrdfOptions::default();
    opts.locked.insert("j2".into(), 0.1);
    let msg = error(&chain_urdf(3, ""), &opts);
    assert!(
        msg.contains("'j2'") && msg.contains("on the chain"),
        "{msg}"
    );
}

#[test]
fn a_tree_with_two_parents_is_refused() {
    let more = joint("again", "fixed", "l1", "l3", "");
    let msg = error(&chain_urdf(3, &more), &UrdfOptions::default());
    assert!(msg.contains("'l3'") && msg.contains("tree"), "{msg}");
}
