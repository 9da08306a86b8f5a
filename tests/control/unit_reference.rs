//! The unit tests of `puma_mpc::reference`, moved out of
//! `src/reference/mod.rs` so that `cargo test` compiles the library once.

use puma_mpc::reference::settings::ExtraColumns;
use puma_mpc::reference::settings::ReferenceConfig;
use puma_mpc::reference::*;
use puma_mpc::robot::JointVector;

fn limits() -> JointLimits {
    (JointVector::repeat(6, -2.0), JointVector::repeat(6, 2.0))
}

fn read(text: &str) -> Result<Reference, ReferenceError> {
    Reference::from_csv_text(text, "r.csv", &limits(), &ReferenceConfig::default())
}

const GOOD: &str = "t,q1,q2,q3,q4,q5,q6\n0,0,0,0,0,0,0\n1,0.5,0.1,0,0,0,0\n";

#[test]
fn reads_setpoints_and_filters_them() {
    let r = read(GOOD).unwrap();
    assert_eq!(r.form(), ReferenceForm::Setpoints);
    assert_eq!(r.end_time(), 1.0);
    assert_eq!(r.start(), JointVector::zeros(6));
    let late = r.eval(10.0);
    assert!((late.q[0] - 0.5).abs() < 1e-12);
    let mid = r.eval(1.1);
    assert!(mid.q[0] > 0.0 && mid.q[0] < 0.5 && mid.qd[0] > 0.0);
}

#[test]
fn columns_are_found_by_name_in_any_order_extra_columns_only_when_asked() {
    let text = "note,q6,q5,q4,q3,q2,q1,t\na,6,5,4,3,2,1,0\nb,0,0,0,0,0,0,2\n";
    let lim = (JointVector::repeat(6, -10.0), JointVector::repeat(6, 10.0));
    let e = Reference::from_csv_text(text, "r.csv", &lim, &ReferenceConfig::default())
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with("r.csv:1: column `note`: unknown column"),
        "{e}"
    );
    let ignore = ReferenceConfig {
        extra_columns: ExtraColumns::Ignore,
        ..ReferenceConfig::default()
    };
    let r = Reference::from_csv_text(text, "r.csv", &lim, &ignore).unwrap();
    assert_eq!(r.start(), JointVector::from([1.0, 2.0, 3.0, 4.0, 5.0, 6.0]));
}

/// Issue 32.6: the quintic trajectory with its rate columns renamed
/// `dq1…`, `ddq1…` was read as 200 setpoints and filtered; a six-joint
/// file with a stray `qd7` the same. Both are refused naming the
/// column; a file with some of the rate columns but not all is too.
#[test]
fn a_renamed_or_stray_rate_column_is_refused_not_read_as_setpoints() {
    let lim = (JointVector::repeat(6, -10.0), JointVector::repeat(6, 10.0));
    let read = |text: &str| {
        Reference::from_csv_text(text, "r.csv", &lim, &ReferenceConfig::default())
            .map(|r| r.form())
            .map_err(|e| e.to_string())
    };
    let q = "t,q1,q2,q3,q4,q5,q6";
    let zeros = |n: usize| vec!["0"; n].join(",");
    let renamed = format!(
        "{q},{},{}\n0,{}\n1,{}\n",
        (1..=6)
            .map(|j| format!("dq{j}"))
            .collect::<Vec<_>>()
            .join(","),
        (1..=6)
            .map(|j| format!("ddq{j}"))
            .collect::<Vec<_>>()
            .join(","),
        zeros(18),
        zeros(18)
    );
    let e = read(&renamed).unwrap_err();
    assert!(
        e.starts_with("r.csv:1: column `dq1`: unknown column"),
        "{e}"
    );
    let stray = format!("{q},qd7\n0,{}\n1,{}\n", zeros(7), zeros(7));
    let e = read(&stray).unwrap_err();
    assert!(e.contains("`qd7`"), "{e}");
    let partial = format!("{q},qd1\n0,{}\n1,{}\n", zeros(7), zeros(7));
    let e = read(&partial).unwrap_err();
    assert!(e.contains("missing column"), "{e}");
    let plain = format!("{q}\n0,{}\n1,{}\n", zeros(6), zeros(6));
    assert_eq!(read(&plain), Ok(ReferenceForm::Setpoints));
}

#[test]
fn reads_a_trajectory_and_interpolates() {
    let mut text =
        String::from("t,q1,q2,q3,q4,q5,q6,qd1,qd2,qd3,qd4,qd5,qd6,qdd1,qdd2,qdd3,qdd4,qdd5,qdd6\n");
    text.push_str("0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0\n");
    text.push_str("1,1,1,1,1,1,1,0,0,0,0,0,0,0,0,0,0,0,0\n");
    let r = read(&text).unwrap();
    assert_eq!(r.form(), ReferenceForm::Trajectory);
    // Hermite with zero end slopes: the smoothstep 3s² − 2s³.
    let p = r.eval(0.25);
    assert!((p.q[0] - (3.0 * 0.0625 - 2.0 * 0.015625)).abs() < 1e-15);
}

fn expect_input(text: &str, line: u64, column: &str, needle: &str) {
    match read(text) {
        Err(e) if e.column.is_some() => {
            let msg = e.to_string();
            assert!(
                msg.starts_with(&format!("r.csv:{line}: column `{column}`: ")),
                "{msg}"
            );
            assert!(msg.contains(needle), "{msg}");
            assert!(!msg.contains('\n'));
        }
        other => panic!("expected an input error, got {other:?}"),
    }
}

#[test]
fn bad_values_name_file_line_and_column() {
    expect_input(
        "t,q1,q2,q3,q4,q5,q6\n0,0,0,0,0,0,0\n1,0,x,0,0,0,0\n",
        3,
        "q2",
        "not a number: `x`",
    );
    expect_input(
        "t,q1,q2,q3,q4,q5,q6\n0,0,0,0,0,0,0\n1,0,0,NaN,0,0,0\n",
        3,
        "q3",
        "not a finite",
    );
    expect_input(
        "t,q1,q2,q3,q4,q5,q6\n0,0,0,0,0,0,0\n1,0,0,0,0,0,inf\n",
        3,
        "q6",
        "not a finite",
    );
    expect_input(
        "t,q1,q2,q3,q4,q5,q6\n0,0,0,0,0,0,0\n1,0,0,0,0,0,0\n1,0,0,0,0,0,0\n",
        4,
        "t",
        "strictly increase",
    );
    expect_input(
        "t,q1,q2,q3,q4,q5,q6\n0.5,0,0,0,0,0,0\n1,0,0,0,0,0,0\n",
        2,
        "t",
        "t = 0",
    );
    expect_input(
        "t,q1,q2,q3,q4,q5,q6\n0,0,0,0,0,0,0\n1,0,0,0,2.5,0,0\n",
        3,
        "q4",
        "outside joint 4's limits",
    );
    expect_input("t,q1,q2,q3,q5,q6\n0,0,0,0,0,0\n", 1, "q4", "missing");
    expect_input(
        "t,q1,q2,q3,q4,q5,q6,qd1\n0,0,0,0,0,0,0,0\n1,0,0,0,0,0,0,0\n",
        1,
        "qd2",
        "missing",
    );
}

#[test]
fn table_problems_are_one_line_errors() {
    let e = read("t,q1,q2,q3,q4,q5,q6\n0,0,0,0,0,0,0\n")
        .unwrap_err()
        .to_string();
    assert!(e.starts_with("r.csv: too few rows: 1 data row"), "{e}");
    let e = read("t,q1,q2,q3,q4,q5,q6\n").unwrap_err().to_string();
    assert!(e.contains("too few rows: 0"), "{e}");
    let e = read("").unwrap_err().to_string();
    assert!(e.contains("the file is empty"), "{e}");
    let e = read("t,q1,q2,q3,q4,q5,q6\n0,0,0,0,0,0,0\n1,0,0,0,0,0\n")
        .unwrap_err()
        .to_string();
    assert!(e.starts_with("r.csv:3: expected 7 fields"), "{e}");
}

#[test]
fn sampled_reference_previews_are_slices_of_the_table() {
    let r = read(GOOD).unwrap();
    let s = r.sample(0.01, 300);
    assert_eq!(s.len(), 300);
    assert_eq!(s.at(150), &r.eval(1.5));
    assert_eq!(s.preview(10, 5).len(), 5);
    assert_eq!(s.preview(10, 5)[0], *s.at(11));
    assert_eq!(s.preview(297, 5).len(), 2);
    assert_eq!(s.at(10_000), s.at(299));
    assert!(s.check_limits(&limits(), "r.csv").is_ok());
    let tight = (JointVector::repeat(6, -0.1), JointVector::repeat(6, 0.4));
    let e = s.check_limits(&tight, "r.csv").unwrap_err().to_string();
    assert!(e.contains("joint 1 leaves its limits"), "{e}");
}
