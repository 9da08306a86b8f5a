//! `puma-mpc dynamics` through the binary: results against the reference
//! fixtures (same tolerances as tests/robot/dynamics_reference.rs), round-trip
//! formatting, pass-through columns, and every error path a user can hit.

use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use nalgebra::Vector6;
use puma_mpc::io::{read_numeric_table_from, TableSpec};
use puma_mpc::robot::{puma560, DynamicsOptions, JointVector};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/dynamics")
        .join(name)
}

fn run(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_puma-mpc"))
        .arg("dynamics")
        .args(args)
        .output()
        .expect("binary runs")
}

fn stdout(out: &Output) -> String {
    assert!(
        out.status.success(),
        "failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout.clone()).unwrap()
}

/// Runs with bad input and returns the one stderr line (exit code 2, no stdout).
fn user_error(args: &[&str]) -> String {
    let out = run(args);
    assert_eq!(
        out.status.code(),
        Some(2),
        "stderr: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.stdout.is_empty());
    let err = String::from_utf8(out.stderr).unwrap();
    assert_eq!(err.lines().count(), 1, "not one line: {err:?}");
    assert!(err.starts_with("error: "), "{err}");
    err.trim_end().to_string()
}

fn names(prefix: &str, n: usize) -> Vec<String> {
    (1..=n).map(|j| format!("{prefix}{j}")).collect()
}

fn matrix_names(prefix: &str, n: usize) -> Vec<String> {
    (1..=n)
        .flat_map(|i| (1..=n).map(move |j| format!("{prefix}{i}{j}")))
        .collect()
}

/// Compares a column set of the CLI output with the same columns of a fixture.
fn compare(output: &str, fixture_name: &str, columns: &[String], tol: f64, relative: bool) {
    let spec = TableSpec::new().required(columns.iter().cloned());
    let got = read_numeric_table_from(output.as_bytes(), "stdout", &spec).unwrap();
    let want_text = fs::read_to_string(fixture(fixture_name)).unwrap();
    let want = read_numeric_table_from(want_text.as_bytes(), fixture_name, &spec).unwrap();
    assert_eq!(got.n_rows(), want.n_rows());
    for r in 0..got.n_rows() {
        for (g, w) in got.row(r).iter().zip(want.row(r)) {
            let scale = if relative { w.abs().max(1.0) } else { 1.0 };
            assert!(
                (g - w).abs() <= tol * scale,
                "{fixture_name} row {r}: {g} vs {w}"
            );
        }
    }
}

fn path_str(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn torque_variants_match_the_references() {
    let tau = names("tau", 6);
    for (file, flags) in [
        ("rne_reference.csv", vec![]),
        ("rne_nocoulomb.csv", vec!["--friction", "viscous"]),
        ("rne_nofriction.csv", vec!["--friction", "none"]),
        (
            "rne_nogravity_nofriction.csv",
            vec!["--friction", "none", "--gravity", "off"],
        ),
        (
            "rne_rigidbody.csv",
            vec!["--friction", "none", "--armature", "off"],
        ),
    ] {
        let input = fixture(file);
        let mut args = vec!["--input", path_str(&input), "--quantity", "torque"];
        args.extend(flags);
        let out = stdout(&run(&args));
        // The fixture's own tau columns are replaced, not passed through.
        assert_eq!(out.lines().next().unwrap(), "tau1,tau2,tau3,tau4,tau5,tau6");
        compare(&out, file, &tau, 1e-9, true);
    }
}

#[test]
fn inertia_gravity_and_pose_match_the_references() {
    let m = matrix_names("M", 6);
    let input = fixture("inertia_reference.csv");
    let out = stdout(&run(&[
        "--input",
        path_str(&input),
        "--quantity",
        "inertia",
    ]));
    compare(&out, "inertia_reference.csv", &m, 1e-9, true);
    let input = fixture("inertia_noarmature.csv");
    let out = stdout(&run(&[
        "--input",
        path_str(&input),
        "--quantity",
        "inertia",
        "--armature",
        "off",
    ]));
    compare(&out, "inertia_noarmature.csv", &m, 1e-9, true);
    let input = fixture("gravity_reference.csv");
    let out = stdout(&run(&[
        "--input",
        path_str(&input),
        "--quantity",
        "gravity",
    ]));
    compare(&out, "gravity_reference.csv", &names("g", 6), 1e-9, true);
    let input = fixture("fkine_reference.csv");
    let out = stdout(&run(&["--input", path_str(&input), "--quantity", "pose"]));
    compare(
        &out,
        "fkine_reference.csv",
        &matrix_names("T", 4),
        1e-12,
        false,
    );
}

#[test]
fn passes_other_columns_through_first_and_numbers_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("traj.csv");
    let q = "0.1,-0.7,0.3,1.1,0.2,-2";
    let qd = "0.5,0.25,-1,0.125,3,-0.1";
    let qdd = "1,2,3,-4,5,-6";
    fs::write(
        &input,
        format!(
            "t,q1,q2,q3,q4,q5,q6,label,qd1,qd2,qd3,qd4,qd5,qd6,qdd1,qdd2,qdd3,qdd4,qdd5,qdd6\n\
             0.010,{q},\"a, b\",{qd},{qdd}\n 7 ,{q},x,{qd},{qdd}\n"
        ),
    )
    .unwrap();
    let out = stdout(&run(&["--input", path_str(&input), "--quantity", "torque"]));
    let mut lines = out.lines();
    assert_eq!(
        lines.next().unwrap(),
        "t,label,tau1,tau2,tau3,tau4,tau5,tau6"
    );
    let parse = |s: &str| {
        let v: Vec<f64> = s.split(',').map(|v| v.parse::<f64>().unwrap()).collect();
        JointVector::from_slice(&v)
    };
    let want = puma560().rne(&parse(q), &parse(qd), &parse(qdd), &DynamicsOptions::full());
    let row1 = lines.next().unwrap();
    assert!(row1.starts_with("0.010,\"a, b\","), "{row1}");
    let row2 = lines.next().unwrap();
    assert!(row2.starts_with(" 7 ,x,"), "{row2}");
    for row in [row1, row2] {
        let fields: Vec<&str> = row.rsplitn(7, ',').collect();
        let tau =
            Vector6::from_iterator(fields[..6].iter().rev().map(|v| v.parse::<f64>().unwrap()));
        // Bit-identical: 17 significant digits round-trip.
        assert_eq!(tau.as_slice(), want.as_slice());
    }
    assert!(lines.next().is_none());
}

#[test]
fn writes_to_output_file() {
    let dir = tempfile::tempdir().unwrap();
    let out_path = dir.path().join("g.csv");
    let input = fixture("gravity_reference.csv");
    let out = run(&[
        "--input",
        path_str(&input),
        "--quantity",
        "gravity",
        "--output",
        path_str(&out_path),
    ]);
    assert!(stdout(&out).is_empty());
    let text = fs::read_to_string(&out_path).unwrap();
    compare(&text, "gravity_reference.csv", &names("g", 6), 1e-9, true);
    // No temporary left behind.
    assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 1);
}

#[test]
fn header_only_input_gives_header_only_output() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("empty.csv");
    fs::write(&input, "t,q1,q2,q3,q4,q5,q6\n").unwrap();
    let out = stdout(&run(&[
        "--input",
        path_str(&input),
        "--quantity",
        "gravity",
    ]));
    assert_eq!(out, "t,g1,g2,g3,g4,g5,g6\n");
}

fn write_input(dir: &Path, text: &str) -> PathBuf {
    let p = dir.join("bad.csv");
    fs::write(&p, text).unwrap();
    p
}

#[test]
fn bad_input_is_one_line_naming_file_line_column_with_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    let header = "q1,q2,q3,q4,q5,q6";
    let cases = [
        // (file contents, quantity, expected message after "error: <path>")
        (
            "q1,q2,q4,q5,q6\n1,2,3,4,5\n".to_string(),
            "pose",
            ":1: column `q3`: missing column",
        ),
        (
            format!("{header}\n0,0,0,0,0,0\n0,0,abc,0,0,0\n"),
            "gravity",
            ":3: column `q3`: not a number: `abc`",
        ),
        (
            format!("{header}\n0,0,0,0,0,0\n0,0,0,0,0,NaN\n"),
            "inertia",
            ":3: column `q6`: not a finite number",
        ),
        (
            format!("{header}\n0,0,0,0,inf,0\n"),
            "pose",
            ":2: column `q5`: not a finite number",
        ),
        (
            format!("{header}\n0,0,0,,0,0\n"),
            "pose",
            ":2: column `q4`: empty value",
        ),
        (
            format!("{header}\n0,0,0,0,0,0\n\n0,0,0,0,0\n"),
            "pose",
            ":4: expected 6 fields (as in the header), found 5",
        ),
        (
            format!("{header},q1\n"),
            "pose",
            ":1: column `q1`: duplicate column name",
        ),
        (
            format!("{header}\n"),
            "torque",
            ":1: column `qd1`: missing column",
        ),
        (
            String::new(),
            "pose",
            ":1: no header line (the file is empty)",
        ),
    ];
    for (text, quantity, want) in cases {
        let input = write_input(dir.path(), &text);
        let err = user_error(&["--input", path_str(&input), "--quantity", quantity]);
        assert_eq!(err, format!("error: {}{want}", input.display()));
    }
}

#[test]
fn unusable_files_and_flags_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("nope.csv");
    let err = user_error(&["--input", path_str(&missing), "--quantity", "pose"]);
    assert!(
        err.starts_with(&format!("error: {}: cannot open", missing.display())),
        "{err}"
    );

    let input = fixture("gravity_reference.csv");
    let err = user_error(&[
        "--input",
        path_str(&input),
        "--quantity",
        "gravity",
        "--friction",
        "none",
    ]);
    assert_eq!(
        err,
        "error: --friction does not apply to --quantity gravity"
    );
    let err = user_error(&[
        "--input",
        path_str(&input),
        "--quantity",
        "pose",
        "--armature",
        "off",
    ]);
    assert_eq!(err, "error: --armature does not apply to --quantity pose");
    let err = user_error(&[
        "--input",
        path_str(&input),
        "--quantity",
        "inertia",
        "--gravity",
        "off",
    ]);
    assert_eq!(err, "error: --gravity does not apply to --quantity inertia");

    let out_path = dir.path().join("no-such-dir").join("out.csv");
    let err = user_error(&[
        "--input",
        path_str(&input),
        "--quantity",
        "gravity",
        "--output",
        path_str(&out_path),
    ]);
    assert!(err.contains("cannot create"), "{err}");

    // clap's usage errors also exit 2.
    let out = run(&["--input", path_str(&input), "--quantity", "speed"]);
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn failed_run_keeps_the_previous_output() {
    let dir = tempfile::tempdir().unwrap();
    let out_path = dir.path().join("out.csv");
    fs::write(&out_path, "previous result\n").unwrap();
    let input = write_input(dir.path(), "q1,q2,q3,q4,q5,q6\n0,0,0,0,0,x\n");
    user_error(&[
        "--input",
        path_str(&input),
        "--quantity",
        "pose",
        "--output",
        path_str(&out_path),
    ]);
    assert_eq!(fs::read_to_string(&out_path).unwrap(), "previous result\n");
}

#[test]
fn readme_first_command_runs_on_the_shipped_trajectory() {
    let input = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/quintic_qz_qn.csv");
    let out = stdout(&run(&["--input", path_str(&input), "--quantity", "torque"]));
    let mut lines = out.lines();
    assert_eq!(lines.next().unwrap(), "t,tau1,tau2,tau3,tau4,tau5,tau6");
    assert_eq!(lines.count(), 201);
}
