//! `puma-mpc excite` and `puma-mpc identify fit` through the binary: the
//! files they write, and every bad input as one line and exit code 2 (a
//! run without τ, another arm's run, a NaN, too little excitation, an
//! infeasible excitation request).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const BIN: &str = env!("CARGO_BIN_EXE_puma-mpc");

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn run(args: &[&str]) -> Output {
    Command::new(BIN)
        .args(args)
        .current_dir(repo())
        .output()
        .expect("run puma-mpc")
}

fn p(path: &Path) -> &str {
    path.to_str().expect("utf-8 temp path")
}

/// Exit 2 and one line on stderr containing every word of `words`.
fn refused(o: &Output, words: &[&str]) {
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "stderr: {err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    for w in words {
        assert!(err.contains(w), "{err} should say {w}");
    }
}

/// A designed excitation is a trajectory CSV that simulate takes as --ref,
/// starting and ending at rest at --start, with its figure, and the run it
/// gives under joint-pd is one identify fit reads.
#[test]
fn excite_writes_a_reference_and_its_figure() {
    let tmp = tempfile::tempdir().unwrap();
    let csv = tmp.path().join("excite.csv");
    let o = run(&[
        "excite",
        "--out",
        p(&csv),
        "--duration",
        "10",
        "--evaluations",
        "40",
        "--start",
        "qr",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("condition number"), "{out}");
    assert!(tmp.path().join("excite.png").exists());
    assert!(tmp.path().join("excite.svg").exists());
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap();
    assert!(header.starts_with("t,q1,q2,q3,q4,q5,q6,qd1,"), "{header}");
    assert!(header.ends_with(",qdd6"));
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 1001, "10 s every 10 ms");
    let qr = [
        0.0,
        std::f64::consts::FRAC_PI_2,
        -std::f64::consts::FRAC_PI_2,
        0.0,
        0.0,
        0.0,
    ];
    for row in [&rows[0], &rows[1000]] {
        for j in 0..6 {
            assert!((row[1 + j] - qr[j]).abs() < 1e-9, "{row:?}");
            assert!(
                row[7 + j].abs() < 1e-9 && row[13 + j].abs() < 1e-9,
                "{row:?}"
            );
        }
    }
    let dir = tmp.path().join("run");
    let o = run(&[
        "simulate",
        "--ref",
        p(&csv),
        "--outer",
        "joint-pd",
        "--duration",
        "10",
        "--out",
        p(&dir),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let model = tmp.path().join("model");
    let o = run(&["identify", "fit", p(&dir), "--out", p(&model)]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let toml = std::fs::read_to_string(model.join("identified.toml")).unwrap();
    assert!(
        toml.contains("[robot]") && toml.contains("urdf_sha256"),
        "{toml}"
    );
    // The same --out again: refused, the model already there kept.
    let o = run(&["identify", "fit", p(&dir), "--out", p(&model)]);
    refused(&o, &["already holds an identified model"]);
    assert_eq!(
        std::fs::read_to_string(model.join("identified.toml")).unwrap(),
        toml
    );
}

#[test]
fn an_infeasible_excitation_is_refused_in_one_line() {
    let tmp = tempfile::tempdir().unwrap();
    let csv = tmp.path().join("e.csv");
    // Joint 2 of the PUMA 560 ends at 3.93 rad.
    let o = run(&["excite", "--out", p(&csv), "--start", "0,4,0,0,0,0"]);
    refused(&o, &["infeasible excitation", "joint 2"]);
    let o = run(&["excite", "--out", p(&csv), "--harmonics", "1"]);
    refused(&o, &["--harmonics 1"]);
    // One period of 1e9 s is not stretched into a 1e9 s run (it filled
    // the disk), and a directory as --out is said before the design.
    let o = run(&["excite", "--out", p(&csv), "--base-frequency", "1e-9"]);
    refused(
        &o,
        &["--base-frequency 0.000000001 Hz", "longer than --duration"],
    );
    let o = run(&["excite", "--out", p(tmp.path())]);
    refused(&o, &["--out", "is a directory"]);
    assert!(!csv.exists());
    assert_eq!(std::fs::read_dir(tmp.path()).unwrap().count(), 0);
}

/// simulate's trajectory.csv header (`io::run_files::trajectory_columns`).
fn columns(n: usize) -> String {
    puma_mpc::io::run_files::trajectory_columns(n).join(",")
}

#[test]
fn bad_runs_are_refused_in_one_line() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    // No torques.
    let no_tau = tmp.path().join("no-tau");
    std::fs::create_dir_all(&no_tau).unwrap();
    std::fs::write(
        no_tau.join("trajectory.csv"),
        "t,q1,q2,q3,q4,q5,q6\n0,0,0,0,0,0,0\n",
    )
    .unwrap();
    let o = run(&["identify", "fit", p(&no_tau), "--out", p(&out)]);
    refused(&o, &["no applied torques", "trajectory.csv"]);
    // A NaN torque.
    let nan = tmp.path().join("nan");
    std::fs::create_dir_all(&nan).unwrap();
    let mut text = columns(6) + "\n";
    for k in 0..10 {
        let tau = if k == 3 { "NaN" } else { "1" };
        text += &format!(
            "{k}{}{},0,0,0,none\n",
            ",0".repeat(24),
            format!(",{tau}").repeat(6)
        );
    }
    std::fs::write(nan.join("trajectory.csv"), text).unwrap();
    let o = run(&["identify", "fit", p(&nan), "--out", p(&out)]);
    refused(&o, &["trajectory.csv:5", "not a finite number"]);
    // Standing still: too little excitation, said with the parameters.
    let still = tmp.path().join("still");
    std::fs::create_dir_all(&still).unwrap();
    let mut text = columns(6) + "\n";
    for k in 0..6000 {
        text += &format!(
            "{}{}{},0,0,0,none\n",
            k as f64 * 0.001,
            ",0".repeat(24),
            ",1".repeat(6)
        );
    }
    std::fs::write(still.join("trajectory.csv"), text).unwrap();
    let o = run(&["identify", "fit", p(&still), "--out", p(&out)]);
    refused(&o, &["too little excitation", "not identifiable"]);
    // Validating on the run fitted, named another way.
    let again = tmp.path().join(".").join("still");
    let o = run(&[
        "identify",
        "fit",
        p(&still),
        "--validate",
        p(&again),
        "--out",
        p(&out),
    ]);
    refused(&o, &["--validate", "is also a run fitted"]);
    // A file as --out.
    let file = tmp.path().join("a-file");
    std::fs::write(&file, "").unwrap();
    let o = run(&["identify", "fit", p(&still), "--out", p(&file)]);
    refused(&o, &["--out", "is a file"]);
    // A run of another arm (its config.toml names the UR5).
    std::fs::write(
        still.join("config.toml"),
        "[robot]\nurdf = \"data/robots/ur5.urdf\"\n",
    )
    .unwrap();
    let o = run(&[
        "identify",
        "fit",
        p(&still),
        "--robot",
        "puma560",
        "--out",
        p(&out),
    ]);
    refused(&o, &["a run of the arm", "puma560"]);
    assert!(!out.join("identified.toml").exists());
}

/// `--config` is repeatable: a later file overrides an earlier one field
/// by field, and an error names the file it is in.
#[test]
fn later_configs_override_earlier_ones_field_by_field() {
    let tmp = tempfile::tempdir().unwrap();
    let a = tmp.path().join("a.toml");
    let b = tmp.path().join("b.toml");
    std::fs::write(
        &a,
        "[run]\nh = 0.01\nduration = 0.5\n[mpc]\np = 40\nm = 2\n",
    )
    .unwrap();
    std::fs::write(&b, "[mpc]\nm = 3\n").unwrap();
    let dir = tmp.path().join("run");
    let o = run(&[
        "simulate",
        "--config",
        p(&a),
        "--config",
        p(&b),
        "--out",
        p(&dir),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let c = puma_mpc::config::load(&dir.join("config.toml")).unwrap();
    assert_eq!((c.mpc.p, c.mpc.m, c.run.duration), (40, 3, Some(0.5)));
    std::fs::write(&b, "[mpc]\nm = \"three\"\n").unwrap();
    let o = run(&[
        "simulate",
        "--config",
        p(&a),
        "--config",
        p(&b),
        "--out",
        p(&dir),
    ]);
    refused(&o, &["b.toml:2:"]);
}
