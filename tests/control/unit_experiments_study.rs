//! The unit tests of `puma_mpc::experiments::study`, moved out of
//! `src/experiments/study/mod.rs` so that `cargo test` compiles the library once.

use puma_mpc::config::Config;
use puma_mpc::experiments::study::*;
use puma_mpc::robot::JointVector;
use puma_mpc::sim::Summary;

#[test]
fn a_study_too_long_to_hold_is_refused_before_it_runs() {
    let mut c = Config::default();
    c.reference.file = "data/steps.csv".into();
    c.run.duration = Some(1e6);
    let started = std::time::Instant::now();
    let e = run_variants(vec![("a".into(), c.clone()), ("b".into(), c)]).unwrap_err();
    assert!(matches!(e, StudyError::TooLong(_)) && e.is_user_error());
    let msg = e.to_string();
    assert!(msg.contains("200000002 samples in all"), "{msg}");
    assert!(!msg.contains('\n'));
    assert!(started.elapsed().as_secs_f64() < 5.0);
}

#[test]
fn forcing_a_study_keeps_what_it_does_not_rebuild() {
    // Issue 32.7: `study all --force` deleted the committed
    // robustness/scenarios-*.csv, which only simulate --scenarios writes.
    let tmp = tempfile::tempdir().unwrap();
    let (old, new) = (tmp.path().join("old"), tmp.path().join("new"));
    std::fs::create_dir_all(old.join("extra/a")).unwrap();
    std::fs::create_dir_all(old.join("runs/a")).unwrap();
    std::fs::write(old.join("runs/a/stale.csv"), "the study's own").unwrap();
    std::fs::create_dir_all(&new).unwrap();
    std::fs::write(old.join("scenarios-paper.csv"), "kept").unwrap();
    std::fs::write(old.join("extra/a/x.csv"), "kept too").unwrap();
    std::fs::write(old.join("table.md"), "old table").unwrap();
    std::fs::write(new.join("table.md"), "new table").unwrap();
    keep_what_is_not_rebuilt(&old, &new).unwrap();
    let read = |p: &str| std::fs::read_to_string(new.join(p)).unwrap();
    assert_eq!(read("scenarios-paper.csv"), "kept");
    assert_eq!(read("extra/a/x.csv"), "kept too");
    // runs/ is the study's own output (--runs): never carried over stale.
    assert!(!new.join("runs").exists());
    assert_eq!(read("table.md"), "new table", "what the study writes wins");
    keep_what_is_not_rebuilt(&tmp.path().join("absent"), &new).unwrap();
}

#[test]
fn the_overall_rms_is_over_the_arms_joints() {
    // Every joint at 1 mrad RMS is 1 mrad over all samples, whatever n
    // (dividing by six gave √(7/6) mrad on the Panda).
    for n in [1, 6, 7, 12] {
        let s = Summary {
            rms_error: JointVector::repeat(n, 1e-3),
            ..Summary::default()
        };
        assert!((overall_rms(&s) - 1e-3).abs() < 1e-18, "{n} joints");
    }
    // Unequal joints: √((1² + 2² + 2²)/3) = √3.
    let s = Summary {
        rms_error: JointVector::from_slice(&[1.0, 2.0, 2.0]),
        ..Summary::default()
    };
    assert!((overall_rms(&s) - 3f64.sqrt()).abs() < 1e-15);
    assert_eq!(joint_range("e", 7, ""), "e1…e7");
    assert_eq!(joint_range("|e", 6, "|"), "|e1|…|e6|");
}

#[test]
fn study_names_round_trip() {
    for k in StudyKind::ALL {
        assert_eq!(k.as_str().parse::<StudyKind>(), Ok(k));
    }
    assert!("torque"
        .parse::<StudyKind>()
        .unwrap_err()
        .contains("valid: torque-limits"));
}

#[test]
fn three_significant_digits() {
    assert_eq!(sig3(0.0), "0");
    assert_eq!(sig3(1.23456), "1.23");
    assert_eq!(sig3(12.3456), "12.3");
    assert_eq!(sig3(123.456), "123");
    assert_eq!(sig3(-0.0123456), "-0.0123");
    assert_eq!(sig3(123456.0), "1.23e5");
    assert_eq!(
        joints_mrad(&[0.001, 0.0, 0.0, 0.0, 0.0, 0.0]),
        "1.00 / 0 / 0 / 0 / 0 / 0"
    );
}
