//! Any arm through the binary: `dynamics --robot FILE.urdf --tip LINK` on
//! the Pinocchio fixtures (columns by name, n = 7 for the Panda), `simulate`
//! on the UR5, and the one-line errors of a bad URDF (exit 2, naming the
//! element, nothing written).
//!
//! Tolerance: 1e-9·max(1, |ref|), as tests/robot/urdf/reference.rs (the CLI
//! writes 17 significant digits, so it adds no rounding of its own).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use puma_mpc::io::{read_numeric_table, read_numeric_table_from, TableSpec};
use puma_mpc::robot::batch::{joint_names as names, matrix_names};

fn root(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
}

fn puma(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_puma-mpc"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("binary runs")
}

fn user_error(args: &[&str]) -> String {
    let out = puma(args);
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert_eq!(out.status.code(), Some(2), "stderr: {err}");
    assert!(out.stdout.is_empty());
    assert_eq!(err.lines().count(), 1, "not one line: {err:?}");
    err
}

/// Each quantity of the Panda (to the hand, fingers locked) through the CLI
/// against Pinocchio, columns found by name.
#[test]
fn dynamics_cli_on_the_panda_matches_pinocchio() {
    let n = 7;
    let fixture = root("tests/fixtures/urdf/panda.csv");
    let input = fixture.to_str().unwrap();
    let reference = read_numeric_table(
        &fixture,
        &TableSpec::new()
            .required(names("tau", n))
            .required(matrix_names("M", n))
            .required(names("g", n))
            .required(matrix_names("T", 4)),
    )
    .unwrap();
    for (quantity, columns) in [
        ("torque", names("tau", n)),
        ("inertia", matrix_names("M", n)),
        ("gravity", names("g", n)),
        ("pose", matrix_names("T", 4)),
    ] {
        let mut args = vec![
            "dynamics",
            "--robot",
            "data/robots/panda.urdf",
            "--tip",
            "panda_hand",
            "--input",
            input,
            "--quantity",
            quantity,
        ];
        match quantity {
            "torque" => args.extend(["--friction", "none", "--armature", "off"]),
            "inertia" => args.extend(["--armature", "off"]),
            _ => {}
        }
        let out = puma(&args);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let got = read_numeric_table_from(
            out.stdout.as_slice(),
            "stdout",
            &TableSpec::new().required(columns.clone()),
        )
        .unwrap();
        assert_eq!(got.n_rows(), reference.n_rows());
        for r in 0..got.n_rows() {
            for name in &columns {
                let g = got.column(name).unwrap().nth(r).unwrap();
                let w = reference.column(name).unwrap().nth(r).unwrap();
                assert!(
                    (g - w).abs() <= 1e-9 * w.abs().max(1.0),
                    "{quantity} row {r} {name}: {g} vs {w}"
                );
            }
        }
    }
}

#[test]
fn dynamics_cli_without_a_tip_on_the_panda_names_the_tied_chains() {
    let input = root("tests/fixtures/urdf/panda.csv");
    let err = user_error(&[
        "dynamics",
        "--robot",
        "data/robots/panda.urdf",
        "--input",
        input.to_str().unwrap(),
        "--quantity",
        "gravity",
    ]);
    assert!(err.contains("panda_leftfinger, panda_rightfinger"), "{err}");
    assert!(err.contains("--tip"), "{err}");
}

#[test]
fn bad_urdfs_get_one_line_naming_the_element() {
    let dir = tempfile::tempdir().unwrap();
    let input = root("tests/fixtures/urdf/ur5.csv");
    let input = input.to_str().unwrap();
    let cases = [
        (
            "malformed",
            "<robot name=\"x\"><link name=\"a\">",
            "not a valid URDF",
        ),
        (
            "floating",
            r#"<robot name="x"><link name="a"/><link name="b"><inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>
               <joint name="free" type="floating"><parent link="a"/><child link="b"/></joint>
               <link name="c"><inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>
               <joint name="j" type="revolute"><parent link="b"/><child link="c"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>"#,
            "'free'",
        ),
    ];
    for (name, text, expect) in cases {
        let file = dir.path().join(format!("{name}.urdf"));
        std::fs::write(&file, text).unwrap();
        let out_csv = dir.path().join(format!("{name}.csv"));
        let err = user_error(&[
            "dynamics",
            "--robot",
            file.to_str().unwrap(),
            "--input",
            input,
            "--quantity",
            "gravity",
            "--output",
            out_csv.to_str().unwrap(),
        ]);
        assert!(err.contains(expect), "{name}: {err}");
        assert!(
            err.contains(&format!("{name}.urdf")),
            "{name}: names the file: {err}"
        );
        assert!(!out_csv.exists(), "{name}: nothing written");
    }
    let err = user_error(&[
        "dynamics",
        "--robot",
        "data/robots/ur5.urdf",
        "--tip",
        "no_such_link",
        "--input",
        input,
        "--quantity",
        "gravity",
    ]);
    assert!(err.contains("'no_such_link'"), "{err}");
    let err = user_error(&[
        "dynamics",
        "--robot",
        "data/robots/missing.urdf",
        "--input",
        input,
        "--quantity",
        "gravity",
    ]);
    assert!(err.contains("missing.urdf"), "{err}");
}

/// The UR5 closed loop at the paper's tuning tracks within 5 mrad RMS per
/// joint, and its config.toml records the URDF and its SHA-256.
#[test]
fn simulate_ur5_tracks_and_records_its_urdf() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("ur5");
    let out = puma(&[
        "simulate",
        "--config",
        "experiments/ur5.toml",
        "--out",
        run.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("summary.json")).unwrap()).unwrap();
    let rms = summary["rms_error"]
        .as_array()
        .expect("rms_error per joint");
    assert_eq!(rms.len(), 6);
    for (j, e) in rms.iter().enumerate() {
        let e = e.as_f64().unwrap();
        assert!(e.is_finite() && e <= 5e-3, "joint {}: RMS {e} rad", j + 1);
    }
    let config = std::fs::read_to_string(run.join("config.toml")).unwrap();
    let bytes = std::fs::read(root("data/robots/ur5.urdf")).unwrap();
    let hash = puma_mpc::config::sha256_hex(&bytes);
    assert!(
        config.contains("urdf = \"data/robots/ur5.urdf\""),
        "{config}"
    );
    assert!(
        config.contains(&format!("urdf_sha256 = \"{hash}\"")),
        "{config}"
    );
    // The recorded run reproduces itself (the hash still matches).
    let again = dir.path().join("again");
    let out = puma(&[
        "simulate",
        "--config",
        run.join("config.toml").to_str().unwrap(),
        "--out",
        again.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// A seven-joint arm on a six-joint reference (the default
/// `data/steps.csv`) is refused in one line naming the missing column,
/// before anything is written (the Panda's own closed loop is in
/// tests/loopback/n_joints.rs).
#[test]
fn a_seven_joint_arm_on_a_six_joint_reference_is_refused_in_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("panda");
    let err = user_error(&[
        "simulate",
        "--robot",
        "data/robots/panda.urdf",
        "--tip",
        "panda_hand",
        "--out",
        run.to_str().unwrap(),
    ]);
    assert!(err.contains("q7") && err.contains("missing"), "{err}");
    assert!(!run.exists());
}

/// `dynamics` (on stderr, its stdout being the CSV) and `simulate` (in its
/// summary) name the joints locked off the chain and their values, a mimic
/// joint's from its master (issue 29).
#[test]
fn dynamics_and_simulate_show_the_locked_joints() {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("open.toml");
    let base = std::fs::read_to_string(root("experiments/panda.toml")).unwrap();
    // The [robot] table is the file's last: lock the first finger open.
    assert!(base.trim_end().ends_with("tip = \"panda_hand\""));
    std::fs::write(&config, base + "locked = { panda_finger_joint1 = 0.04 }\n").unwrap();
    let both = "panda_finger_joint1 = 0.04, panda_finger_joint2 = 0.04";
    let out = puma(&[
        "dynamics",
        "--config",
        config.to_str().unwrap(),
        "--input",
        "tests/fixtures/urdf/panda.csv",
        "--quantity",
        "gravity",
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(err.contains(both), "stderr: {err}");
    let run = dir.path().join("run");
    let out = puma(&[
        "simulate",
        "--config",
        config.to_str().unwrap(),
        "--duration",
        "0.05",
        "--out",
        run.to_str().unwrap(),
    ]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.contains(both), "stdout: {text}");
    // The PUMA has none to show.
    let out = puma(&[
        "dynamics",
        "--input",
        "tests/fixtures/dynamics/gravity_reference.csv",
        "--quantity",
        "gravity",
    ]);
    assert!(out.status.success());
    assert!(
        out.stderr.is_empty(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}
