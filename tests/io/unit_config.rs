//! The unit tests of `puma_mpc::config`, moved out of
//! `src/config/mod.rs` so that `cargo test` compiles the library once.

use puma_mpc::config::schema::*;
use puma_mpc::config::*;
use std::path::Path;

/// `to_table`/`from_table` (the one serialiser and deserialiser pair)
/// give back the configuration they were given, shipped files and all;
/// a table that is no configuration is an error in one line.
#[test]
fn a_configuration_goes_through_its_table_unchanged() {
    for file in [
        "paper.toml",
        "torque_limits.toml",
        "fr3.toml",
        "fr3-mpc.toml",
        "robust-fast.toml",
    ] {
        let path = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
            .join("experiments")
            .join(file);
        let c = load(&path).unwrap();
        let back = from_table(&to_table(&c).unwrap()).unwrap();
        assert_eq!(to_toml(&back), to_toml(&c), "{file}");
    }
    let mut t = to_table(&Config::default()).unwrap();
    t["run"]
        .as_table_mut()
        .unwrap()
        .insert("h".into(), toml::Value::String("fast".into()));
    let e = from_table(&t).unwrap_err();
    assert!(e.contains("fast") && !e.contains('\n'), "{e}");
}

/// Issue 30, item 7: a prismatic joint got the revolute defaults (a
/// 0.2 rad tracking limit, taken as 0.2 m). The Panda to its left
/// finger: seven revolute joints, then the finger's prismatic one.
#[test]
fn a_prismatic_joint_gets_safety_limits_in_metres() {
    let mut c = Config::default();
    c.robot.urdf = Some(
        concat!(
            concat!(env!("CARGO_MANIFEST_DIR"), "/.."),
            "/data/robots/panda.urdf"
        )
        .to_string(),
    );
    c.robot.tip = Some("panda_leftfinger".into());
    // The right finger mimics the left, which moves on this chain: it
    // is locked by hand (issue 29).
    c.robot.locked.insert("panda_finger_joint2".into(), 0.0);
    let e = EffectiveConfig::new(c, 1.0, "t").unwrap();
    let s = &e.config().safety;
    assert_eq!(s.tracking_error_limit.len(), 8);
    assert_eq!(
        s.tracking_error_limit[7],
        schema::PRISMATIC_TRACKING_ERROR_LIMIT
    );
    assert!(s.tracking_error_limit.iter().take(7).all(|&v| v == 0.2));
    // The URDF's own finger velocity (m/s), not a revolute joint's.
    assert_eq!(s.velocity_limit[7], 0.2);
}

#[test]
fn robot_naming_the_same_file_otherwise_keeps_the_robot_table() {
    // Tests run from the repository's root (common/run_from_root.rs),
    // where the shipped URDFs are.
    let mut c = Config::default();
    c.robot.urdf = Some("data/robots/puma560.urdf".into());
    c.robot.armature = Some(JointValues::All(0.5));
    for same in [
        "./data/robots/puma560.urdf",
        "data/robots/../robots/puma560.urdf",
    ] {
        let mut k = c.clone();
        Overrides {
            robot: Some(same.into()),
            ..Overrides::default()
        }
        .apply(&mut k);
        assert_eq!(k.robot, c.robot, "--robot {same}");
    }
    // Another file, or the built-in arm: the table is reset.
    for other in ["data/robots/ur5.urdf", "puma560"] {
        let mut k = c.clone();
        Overrides {
            robot: Some(other.into()),
            ..Overrides::default()
        }
        .apply(&mut k);
        assert_eq!(k.robot.armature, None, "--robot {other}");
    }
    let mut k = Config::default();
    Overrides {
        robot: Some("puma560".into()),
        ..Overrides::default()
    }
    .apply(&mut k);
    assert_eq!(k.robot, RobotConfig::default());
}

#[test]
fn an_empty_file_gives_the_documented_defaults() {
    let c = parse("", "x.toml").unwrap();
    assert_eq!(c, Config::default());
    assert_eq!(c.run.h, 0.01);
    assert_eq!(c.mpc.p, 150);
    assert_eq!(c.mpc.m, 6);
    assert_eq!(
        c.mpc.uwt,
        JointVector::from([60.0, 60.0, 60.0, 65.0, 60.0, 60.0])
    );
    assert_eq!(c.mpc.ywt, JointVector::from([50.0; 6]));
    assert_eq!(c.controller.outer, OuterKind::Mpc);
    assert!(!c.saturation.enabled);
}

#[test]
fn unknown_keys_are_errors_naming_line_and_key() {
    let text = "[run]\nh = 0.01\nhh = 0.02\n";
    let e = parse(text, "cfg.toml").unwrap_err();
    let msg = e.to_string();
    assert!(msg.starts_with("cfg.toml:3:1: "), "{msg}");
    assert!(msg.contains("unknown field `hh`"), "{msg}");
    assert!(!msg.contains('\n'), "{msg}");
    let e = parse("[mcp]\np = 3\n", "cfg.toml").unwrap_err().to_string();
    assert!(e.contains("unknown field `mcp`"), "{e}");
}

#[test]
fn wrong_types_are_errors_with_position() {
    let e = parse("[mpc]\np = \"many\"\n", "c.toml")
        .unwrap_err()
        .to_string();
    assert!(e.starts_with("c.toml:2:"), "{e}");
    let e = parse("[mpc]\nuwt = [\"a\", 2]\n", "c.toml")
        .unwrap_err()
        .to_string();
    assert!(e.starts_with("c.toml:2:"), "{e}");
    // A list of another length is read (an arm may have any number of
    // joints) and refused by validation, naming the field.
    let c = parse("[mpc]\nuwt = [1, 2]\n", "c.toml").unwrap();
    let e = validate(&c, "c.toml").unwrap_err().to_string();
    assert!(e.contains("mpc.uwt") && e.contains("6 joints"), "{e}");
}

#[test]
fn effective_config_round_trips_bit_for_bit() {
    let mut c = Config::default();
    c.run.h = 0.1 + 0.2; // not representable as a short decimal
    c.mpc.uwt = JointVector::from([1.0 / 3.0, 1e-300, 7e22, 60.0, 0.1, 5e-324]);
    c.disturbance.torque = JointVector::from([-0.0, 1.5, -2.25, 0.0, 1e-9, 3.0]);
    c.constraints.du_max = JointVector::from([f64::INFINITY, 1.0, 2.0, 3.0, 4.0, 5.0]);
    c.constraints.z_min = JointVector::from([f64::NEG_INFINITY; 6]);
    c.noise.seed = u64::MAX >> 1;
    let e = EffectiveConfig::new(c, 3.0, "test").unwrap();
    let text = e.to_toml();
    let back = parse(&text, "back.toml").unwrap();
    let e2 = EffectiveConfig::new(back, 99.0, "back").unwrap();
    assert_eq!(e, e2);
    for (a, b) in e.config().mpc.uwt.iter().zip(e2.config().mpc.uwt.iter()) {
        assert_eq!(a.to_bits(), b.to_bits());
    }
    assert_eq!(
        e.config().disturbance.torque[0].to_bits(),
        e2.config().disturbance.torque[0].to_bits()
    );
    assert_eq!(e.config().run.h.to_bits(), e2.config().run.h.to_bits());
    // The duration was resolved once and is kept.
    assert_eq!(e2.duration(), 3.0 + 2.0);
}

#[test]
fn infinite_bounds_survive_a_round_trip() {
    let mut c = Config::default();
    c.constraints.z_min = JointVector::from([f64::NEG_INFINITY; 6]);
    c.constraints.z_max = JointVector::from([f64::INFINITY; 6]);
    let e = EffectiveConfig::new(c, 1.0, "t").unwrap();
    let back = parse(&e.to_toml(), "b").unwrap();
    assert_eq!(
        back.constraints.z_max,
        JointVector::from([f64::INFINITY; 6])
    );
    assert_eq!(
        back.constraints.z_min,
        JointVector::from([f64::NEG_INFINITY; 6])
    );
    assert_eq!(back.constraints.u_min, JointVector::from([-50.0; 6]));
    assert_eq!(back.constraints.slack_linear, None);
}

#[test]
fn validation_names_the_field() {
    type Mutation = Box<dyn Fn(&mut Config)>;
    let cases: Vec<(Mutation, &str)> = vec![
        (Box::new(|c| c.run.h = 0.0), "run.h"),
        (Box::new(|c| c.run.h = f64::NAN), "run.h"),
        (Box::new(|c| c.mpc.m = 0), "mpc.m"),
        (Box::new(|c| c.mpc.p = 5), "mpc.p"),
        (Box::new(|c| c.mpc.uwt[3] = -1.0), "mpc.uwt[4]"),
        (Box::new(|c| c.mpc.ywt[0] = f64::INFINITY), "mpc.ywt[1]"),
        (
            Box::new(|c| c.constraints.u_min = JointVector::from([60.0; 6])),
            "constraints.u_max[1]",
        ),
        (
            Box::new(|c| c.constraints.du_max = JointVector::from([0.0; 6])),
            "constraints.du_max[1]",
        ),
        (
            Box::new(|c| c.constraints.u_min[2] = 0.1),
            "constraints.u_min[3]",
        ),
        (
            Box::new(|c| c.constraints.u_max[5] = -0.1),
            "constraints.u_max[6]",
        ),
        (
            Box::new(|c| c.constraints.z_max[2] = f64::NEG_INFINITY),
            "constraints.z_max[3]",
        ),
        // The field holding the NaN is the one named, upper or lower.
        (
            Box::new(|c| c.constraints.z_max[1] = f64::NAN),
            "constraints.z_max[2]",
        ),
        (
            Box::new(|c| c.constraints.u_min[0] = f64::NAN),
            "constraints.u_min[1]",
        ),
        // A hard output box that excludes perfect tracking.
        (
            Box::new(|c| {
                c.constraints.z_hardness = ConstraintHardness::Hard;
                c.constraints.z_min[3] = 0.01;
            }),
            "constraints.z_min[4]",
        ),
        (
            Box::new(|c| {
                c.constraints.z_hardness = ConstraintHardness::Hard;
                c.constraints.z_max[0] = -0.01;
            }),
            "constraints.z_max[1]",
        ),
        (
            Box::new(|c| c.kalman.measurement_std = 0.0),
            "kalman.measurement_std",
        ),
        (
            Box::new(|c| c.constraints.slack_linear = Some(1.0)),
            "constraints.slack_quadratic",
        ),
        (
            Box::new(|c| c.plant.coulomb_band = 0.0),
            "plant.coulomb_band",
        ),
        (Box::new(|c| c.lqr.r[5] = 0.0), "lqr.r[6]"),
        (
            Box::new(|c| c.model.inertia_scale = 0.0),
            "model.inertia_scale",
        ),
        (Box::new(|c| c.run.duration = Some(0.001)), "run.duration"),
        (
            Box::new(|c| c.reference.time_constant = -1.0),
            "reference.time_constant",
        ),
        (
            Box::new(|c| c.reference.sha256 = Some("not-a-hash".into())),
            "reference.sha256",
        ),
        (
            Box::new(|c| c.reference.sha256 = Some("ab".repeat(31) + "zz")),
            "reference.sha256",
        ),
    ];
    for (mutate, field) in cases {
        let mut c = Config::default();
        mutate(&mut c);
        let e = EffectiveConfig::new(c, 1.0, "f.toml").unwrap_err();
        match &e {
            ConfigError::Invalid {
                field: f, origin, ..
            } => {
                assert_eq!(f, field, "{e}");
                assert_eq!(origin, "f.toml");
            }
            other => panic!("expected Invalid for {field}, got {other:?}"),
        }
    }
}

#[test]
fn overrides_replace_only_what_they_name() {
    let mut c = Config::default();
    let o = Overrides {
        p: Some(300),
        uwt: Some(JointVector::from([1.0; 6])),
        outer: Some(OuterKind::Lqr),
        ..Default::default()
    };
    o.apply(&mut c);
    assert_eq!(c.mpc.p, 300);
    assert_eq!(c.mpc.m, 6);
    assert_eq!(c.mpc.uwt, JointVector::from([1.0; 6]));
    assert_eq!(c.controller.outer, OuterKind::Lqr);
    assert_eq!(c.run.h, 0.01);
}

#[test]
fn joint_vectors_parse_from_one_or_one_per_joint_number() {
    // One number is a one-entry vector, which fit_to_arm repeats.
    assert_eq!(parse_joint_vector("50").unwrap(), JointVector::from([50.0]));
    let mut c = Config::default();
    c.mpc.ywt = parse_joint_vector("50").unwrap();
    fit_to_arm(&mut c, "cli").unwrap();
    assert_eq!(c.mpc.ywt, JointVector::from([50.0; 6]));
    assert_eq!(
        parse_joint_vector("60,60,60,65,60,60").unwrap(),
        JointVector::from([60.0, 60.0, 60.0, 65.0, 60.0, 60.0])
    );
    assert_eq!(parse_joint_vector("1,2").unwrap().len(), 2);
    let thirteen = vec!["1"; 13].join(",");
    assert!(parse_joint_vector(&thirteen)
        .unwrap_err()
        .contains("at most 12"));
    assert!(parse_joint_vector("1,x,3,4,5,6")
        .unwrap_err()
        .contains("`x`"));
}

#[test]
fn sample_counts_include_both_ends() {
    let mut c = Config::default();
    c.run.duration = Some(10.0);
    let e = EffectiveConfig::new(c.clone(), 0.0, "t").unwrap();
    assert_eq!(e.n_samples(), 1001);
    c.run.h = 0.001;
    let e = EffectiveConfig::new(c.clone(), 0.0, "t").unwrap();
    assert_eq!(e.n_samples(), 10001);
    // 1e9 samples are allowed; 1e300 s at 10 ms (a count that wrapped
    // to 0) are refused, given or resolved from the reference.
    c.run.duration = Some(1e6);
    assert_eq!(
        EffectiveConfig::new(c.clone(), 0.0, "t")
            .unwrap()
            .n_samples(),
        1_000_000_001
    );
    c.run.h = 0.01;
    c.run.duration = Some(1e300);
    let e = EffectiveConfig::new(c.clone(), 0.0, "t")
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with("t: `run.duration` (1e300 s) is 1.000e302 samples"),
        "{e}"
    );
    c.run.duration = None;
    let e = EffectiveConfig::new(c, 1e300, "t").unwrap_err().to_string();
    assert!(e.contains("more than the 1e9 a run may have"), "{e}");
}

#[test]
fn shipped_experiment_files_hold_the_published_tunings() {
    let paper = parse(include_str!("../../experiments/paper.toml"), "paper.toml").unwrap();
    assert_eq!(paper.run.h, 0.01);
    assert_eq!((paper.mpc.p, paper.mpc.m), (150, 6));
    assert_eq!(
        paper.mpc.uwt,
        JointVector::from([60.0, 60.0, 60.0, 65.0, 60.0, 60.0])
    );
    assert_eq!(paper.mpc.ywt, JointVector::from([50.0; 6]));
    assert_eq!(paper.controller.outer, OuterKind::Mpc);
    let fast = parse(include_str!("../../experiments/fast.toml"), "fast.toml").unwrap();
    assert_eq!(fast.run.h, 0.001);
    assert_eq!((fast.mpc.p, fast.mpc.m), (1500, 6));
    // The same 1.5 s look-ahead.
    assert!((fast.run.h * fast.mpc.p as f64 - paper.run.h * paper.mpc.p as f64).abs() < 1e-12);
    assert_eq!(fast.mpc.uwt, paper.mpc.uwt);
    let payload = parse(
        include_str!("../../experiments/paper-payload.toml"),
        "p.toml",
    )
    .unwrap();
    assert_eq!(payload.plant.payload_mass, 2.0);
    assert_eq!(payload.mpc, paper.mpc);
    for c in [paper, fast, payload] {
        validate(&c, "shipped").unwrap();
    }
}
