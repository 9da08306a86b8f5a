//! `puma-mpc simulate` through the binary: the files and their contracts,
//! tracking on a matched and a mismatched model, hard constraints read back
//! from `trajectory.csv`, bit-for-bit reproduction from `config.toml`, and
//! every bad-input case (exit code 2, a one-line message naming the file,
//! line and column, and no output directory left behind).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const BIN: &str = env!("CARGO_BIN_EXE_puma-mpc");

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn simulate(args: &[&str]) -> Output {
    Command::new(BIN)
        .arg("simulate")
        .args(args)
        .current_dir(repo())
        .output()
        .expect("run puma-mpc")
}

fn path_str(p: &Path) -> &str {
    p.to_str().expect("utf-8 temp path")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn assert_ok(o: &Output) {
    assert!(
        o.status.success(),
        "exit {:?}\nstdout:\n{}\nstderr:\n{}",
        o.status.code(),
        String::from_utf8_lossy(&o.stdout),
        stderr(o)
    );
}

/// trajectory.csv as (header, rows of numbers, status column).
struct Trajectory {
    header: Vec<String>,
    rows: Vec<Vec<f64>>,
    status: Vec<String>,
}

impl Trajectory {
    fn read(dir: &Path) -> Self {
        let mut r = csv::Reader::from_path(dir.join("trajectory.csv")).expect("trajectory.csv");
        let header: Vec<String> = r.headers().unwrap().iter().map(String::from).collect();
        let mut rows = Vec::new();
        let mut status = Vec::new();
        for rec in r.records() {
            let rec = rec.unwrap();
            let n = rec.len();
            rows.push(
                rec.iter()
                    .take(n - 1)
                    .map(|v| v.parse::<f64>().unwrap())
                    .collect(),
            );
            status.push(rec[n - 1].to_string());
        }
        Trajectory {
            header,
            rows,
            status,
        }
    }

    fn col(&self, name: &str) -> usize {
        self.header
            .iter()
            .position(|h| h == name)
            .unwrap_or_else(|| panic!("no column {name}"))
    }
}

fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

fn floats(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

fn contract_columns() -> Vec<String> {
    let mut c = vec!["t".to_string()];
    for name in ["qref", "q", "e", "u", "tau"] {
        c.extend((1..=6).map(|j| format!("{name}{j}")));
    }
    c.extend(["qp_us", "qp_iters", "qp_active", "qp_status"].map(String::from));
    c
}

#[test]
fn paper_run_on_steps_writes_every_file_and_tracks_closely() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let o = simulate(&[
        "--ref",
        "data/steps.csv",
        "--config",
        "experiments/paper.toml",
        "--out",
        path_str(&out),
    ]);
    assert_ok(&o);
    for f in [
        "trajectory.csv",
        "summary.json",
        "config.toml",
        "tracking.png",
        "tracking.svg",
        "errors.png",
        "effort.png",
    ] {
        assert!(out.join(f).is_file(), "missing {f}");
    }
    let tr = Trajectory::read(&out);
    assert_eq!(tr.header, contract_columns());
    // data/steps.csv ends at 8 s; + 2 s settle margin at h = 10 ms.
    assert_eq!(tr.rows.len(), 1001);
    assert!(tr.status.iter().all(|s| s == "optimal"), "every QP optimal");
    let t_col = tr.col("t");
    assert!((tr.rows[1000][t_col] - 10.0).abs() < 1e-12);

    let s = summary(&out);
    let mut keys: Vec<&str> = s.as_object().unwrap().keys().map(String::as_str).collect();
    keys.sort();
    assert_eq!(
        keys,
        [
            "config",
            "constraint_violation_max",
            "constraint_violation_samples",
            "deadline_misses",
            "end",
            "iae",
            "judged_limits",
            "lugre_split_capped",
            "max_abs_error",
            "max_abs_tau",
            "max_abs_u",
            "non_optimal_steps",
            "qp_time_us",
            "rms_error",
            "stick_slip_fallbacks",
        ]
    );
    assert_eq!(s["config"]["mpc"]["p"], 150);
    assert_eq!(s["non_optimal_steps"], 0);

    // e = qref − q, recomputed from the file's own columns.
    for row in &tr.rows {
        for j in 1..=6 {
            let e = row[tr.col(&format!("qref{j}"))] - row[tr.col(&format!("q{j}"))];
            assert_eq!(e, row[tr.col(&format!("e{j}"))]);
        }
    }
    // The summary's RMS error is that of the e columns.
    let rms = floats(&s["rms_error"]);
    for j in 1..=6 {
        let c = tr.col(&format!("e{j}"));
        let r = (tr.rows.iter().map(|r| r[c] * r[c]).sum::<f64>() / tr.rows.len() as f64).sqrt();
        assert!((r - rms[j - 1]).abs() <= 1e-15 * r.max(1e-300));
    }
    // Matched model: the RMS error of every joint is below 5 mrad (0.3°,
    // under 1 % of the largest step of 0.6 rad), and at most a fifth of what
    // the feed-forward alone leaves (outer = none: 36–122 mrad on this
    // reference, as Coulomb friction and the held torque make the arm drift
    // without feedback), so the bound fails if the outer loop does not act.
    let ff = tmp.path().join("feedforward");
    assert_ok(&simulate(&["--outer", "none", "--out", path_str(&ff)]));
    let rms_ff = floats(&summary(&ff)["rms_error"]);
    for j in 0..6 {
        assert!(rms[j] < 5e-3, "joint {}: rms {}", j + 1, rms[j]);
        assert!(
            rms[j] < rms_ff[j] / 5.0,
            "joint {}: {} vs feed-forward {}",
            j + 1,
            rms[j],
            rms_ff[j]
        );
    }
    // The stdout table names every joint.
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("rms error"));
    assert!(
        stdout
            .lines()
            .filter(|l| l.trim_start().starts_with(char::is_numeric))
            .count()
            >= 6
    );
}

#[test]
fn hard_constraints_hold_at_every_sample() {
    // Tight input bounds so that they bind on the steps.
    let tmp = tempfile::tempdir().unwrap();
    let cfg = tmp.path().join("tight.toml");
    std::fs::write(
        &cfg,
        "[run]\nh = 0.01\n[mpc]\np = 50\n[constraints]\nu_min = [-0.5, -0.5, -0.5, -0.5, -0.5, -0.5]\n\
         u_max = [0.5, 0.5, 0.5, 0.5, 0.5, 0.5]\ndu_max = [0.05, 0.05, 0.05, 0.05, 0.05, 0.05]\n\
         [plant]\npayload_mass = 2.0\n",
    )
    .unwrap();
    let out = tmp.path().join("run");
    let o = simulate(&[
        "--config",
        path_str(&cfg),
        "--out",
        path_str(&out),
        "--duration",
        "5",
    ]);
    assert_ok(&o);
    let tr = Trajectory::read(&out);
    let tol = 1e-6; // the QP solver's accuracy
    let mut u_prev = [0.0; 6];
    let mut binding = 0;
    for row in &tr.rows {
        for j in 0..6 {
            let u = row[tr.col(&format!("u{}", j + 1))];
            assert!(u.abs() <= 0.5 + tol, "u{} = {u}", j + 1);
            assert!(
                (u - u_prev[j]).abs() <= 0.05 + tol,
                "Δu{} = {}",
                j + 1,
                u - u_prev[j]
            );
            if (u.abs() - 0.5).abs() < 1e-4 || ((u - u_prev[j]).abs() - 0.05).abs() < 1e-4 {
                binding += 1;
            }
            u_prev[j] = u;
        }
    }
    assert!(binding > 10, "the bounds did bind ({binding} times)");
    assert!(tr.rows.iter().any(|r| r[tr.col("qp_active")] > 0.0));
    let s = summary(&out);
    assert!(s["constraint_violation_max"]["u"].as_f64().unwrap() <= tol);
    assert!(s["constraint_violation_max"]["du"].as_f64().unwrap() <= tol);
}

#[test]
fn a_2kg_payload_the_controller_does_not_know_grows_the_error_but_stays_stable() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = tmp.path().join("payload.toml");
    std::fs::write(
        &cfg,
        "[plant]\npayload_mass = 2.0\npayload_offset = [0.0, 0.0, 0.05]\n",
    )
    .unwrap();
    let (a, b) = (tmp.path().join("matched"), tmp.path().join("payload"));
    // 16 s: the last step (at 8 s) has time to settle with the payload.
    assert_ok(&simulate(&["--out", path_str(&a), "--duration", "16"]));
    assert_ok(&simulate(&[
        "--config",
        path_str(&cfg),
        "--out",
        path_str(&b),
        "--duration",
        "16",
    ]));
    let (sa, sb) = (summary(&a), summary(&b));
    let (ra, rb) = (floats(&sa["rms_error"]), floats(&sb["rms_error"]));
    // Joints 2 and 3 carry the payload's weight: their error grows.
    assert!(rb[1] > 1.5 * ra[1], "{} vs {}", rb[1], ra[1]);
    assert!(rb[2] > 1.5 * ra[2], "{} vs {}", rb[2], ra[2]);
    // Stable: bounded by the soft output bound (0.05 rad, held up to the
    // one-sample prediction error), and settled at the end (the incremental
    // model and the Kalman filter's disturbance estimate remove the
    // payload's gravity error).
    let tr = Trajectory::read(&b);
    assert_eq!(tr.rows.len(), 1601, "not stopped as diverged");
    assert!(
        floats(&sb["max_abs_error"]).iter().all(|&e| e < 0.051),
        "{:?}",
        sb["max_abs_error"]
    );
    let last = tr.rows.last().unwrap();
    for j in 1..=6 {
        assert!(
            last[tr.col(&format!("e{j}"))].abs() < 1e-3,
            "joint {j} settled"
        );
    }
}

#[test]
fn config_toml_reproduces_the_run_bit_for_bit() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = tmp.path().join("noisy.toml");
    // Noise, quantisation, a disturbance step and overrides: everything that
    // could escape the written configuration.
    std::fs::write(
        &cfg,
        "[noise]\nseed = 7\nposition_std = [1e-4, 1e-4, 1e-4, 1e-4, 1e-4, 1e-4]\n\
         encoder_resolution = [1e-5, 1e-5, 1e-5, 1e-5, 1e-5, 1e-5]\n\
         [disturbance]\nkind = \"step\"\ntorque = [2.0, -3.0, 1.0, 0.1, 0.1, 0.1]\nstart = 1.5\n",
    )
    .unwrap();
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    assert_ok(&simulate(&[
        "--config",
        path_str(&cfg),
        "--out",
        path_str(&a),
        "--duration",
        "3",
        "--p",
        "60",
        "--uwt",
        "30",
    ]));
    // No --ref, no overrides: all of it is in config.toml.
    assert_ok(&simulate(&[
        "--config",
        path_str(&a.join("config.toml")),
        "--out",
        path_str(&b),
    ]));
    let (ta, tb) = (Trajectory::read(&a), Trajectory::read(&b));
    assert_eq!(ta.rows.len(), 301);
    assert_eq!(ta.rows.len(), tb.rows.len());
    let qp_us = ta.col("qp_us");
    for (ra, rb) in ta.rows.iter().zip(&tb.rows) {
        for c in 0..ra.len() {
            if c != qp_us {
                assert_eq!(ra[c].to_bits(), rb[c].to_bits(), "column {}", ta.header[c]);
            }
        }
    }
    assert_eq!(ta.status, tb.status);
    assert_eq!(
        std::fs::read_to_string(a.join("config.toml")).unwrap(),
        std::fs::read_to_string(b.join("config.toml")).unwrap()
    );
    let c = std::fs::read_to_string(a.join("config.toml")).unwrap();
    assert!(c.contains("p = 60") && c.contains("duration = 3.0"), "{c}");
}

#[test]
fn classical_outer_loops_run_through_the_same_engine() {
    let tmp = tempfile::tempdir().unwrap();
    for outer in ["pd", "pid", "lqr", "none"] {
        let out = tmp.path().join(outer);
        assert_ok(&simulate(&[
            "--outer",
            outer,
            "--out",
            path_str(&out),
            "--duration",
            "4",
        ]));
        let tr = Trajectory::read(&out);
        assert!(tr.status.iter().all(|s| s == "none"), "{outer}: no QP");
        let s = summary(&out);
        assert_eq!(s["config"]["controller"]["outer"], outer);
        assert_eq!(s["qp_time_us"]["max"].as_f64(), Some(0.0));
        let rms = floats(&s["rms_error"]);
        if outer == "none" {
            assert!(tr
                .rows
                .iter()
                .all(|r| (1..=6).all(|j| r[tr.col(&format!("u{j}"))] == 0.0)));
            // Without feedback the arm drifts off (friction, held torque).
            assert!(rms.iter().any(|&r| r > 0.01), "{rms:?}");
        } else {
            // Feedback at ωn ≈ 10 rad/s keeps every joint within 2 mrad RMS.
            assert!(rms.iter().all(|&r| r < 2e-3), "{outer}: {rms:?}");
        }
    }
}

#[test]
fn a_trajectory_file_is_interpolated_and_tracked() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    assert_ok(&simulate(&[
        "--ref",
        "data/quintic_qz_qn.csv",
        "--out",
        path_str(&out),
        "--p",
        "50",
    ]));
    let tr = Trajectory::read(&out);
    // The quintic ends at qn after 2 s; with the 2 s margin, 401 samples.
    assert_eq!(tr.rows.len(), 401);
    let last = tr.rows.last().unwrap();
    assert!((last[tr.col("qref3")] + std::f64::consts::PI).abs() < 1e-12);
    assert!(floats(&summary(&out)["max_abs_error"])
        .iter()
        .all(|&e| e < 0.01));
}

#[test]
fn an_existing_run_directory_is_kept_unless_forced() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    std::fs::create_dir(&out).unwrap();
    std::fs::write(out.join("keep.txt"), "mine").unwrap();
    let o = simulate(&["--out", path_str(&out), "--duration", "0.5"]);
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(e.contains("already exists (use --force"), "{e}");
    assert_eq!(e.lines().count(), 1);
    assert_eq!(
        std::fs::read_to_string(out.join("keep.txt")).unwrap(),
        "mine"
    );
    assert_eq!(
        std::fs::read_dir(tmp.path()).unwrap().count(),
        1,
        "no temp dir left"
    );
    assert_ok(&simulate(&[
        "--out",
        path_str(&out),
        "--duration",
        "0.5",
        "--force",
    ]));
    assert!(!out.join("keep.txt").exists());
    assert!(out.join("trajectory.csv").exists());
    assert_eq!(std::fs::read_dir(tmp.path()).unwrap().count(), 1);
}

/// Runs simulate on a bad input; checks exit 2, one line on stderr
/// containing every `needles`, and that nothing was created under `tmp`
/// except what the test put there.
fn expect_user_error(tmp: &Path, args: &[&str], needles: &[&str]) {
    expect_error(tmp, args, needles, true)
}

/// A flag clap itself rejects: clap adds a "For more information" hint
/// after its one-line error.
fn expect_flag_error(tmp: &Path, args: &[&str], needles: &[&str]) {
    expect_error(tmp, args, needles, false)
}

fn expect_error(tmp: &Path, args: &[&str], needles: &[&str], one_line: bool) {
    let before: Vec<_> = std::fs::read_dir(tmp)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    let out = tmp.join("out");
    let mut all: Vec<&str> = args.to_vec();
    all.extend(["--out", path_str(&out)]);
    let o = simulate(&all);
    assert_eq!(
        o.status.code(),
        Some(2),
        "args {args:?}: stderr {}",
        stderr(&o)
    );
    let all_err = stderr(&o);
    if one_line {
        assert_eq!(all_err.trim_end().lines().count(), 1, "one line: {all_err}");
    }
    let e = all_err.lines().next().unwrap_or("").to_string();
    assert!(e.starts_with("error: "), "{all_err}");
    for n in needles {
        assert!(e.contains(n), "stderr lacks `{n}`: {e}");
    }
    assert!(!out.exists(), "no output directory");
    let after: Vec<_> = std::fs::read_dir(tmp)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(
        before.len(),
        after.len(),
        "nothing half-written beside it: {after:?}"
    );
}

#[test]
fn bad_reference_files_exit_2_naming_file_line_and_column() {
    let tmp = tempfile::tempdir().unwrap();
    let head = "t,q1,q2,q3,q4,q5,q6\n";
    let cases: &[(&str, String, &[&str])] = &[
        (
            "nonincreasing.csv",
            format!("{head}0,0,0,0,0,0,0\n1,0.1,0,0,0,0,0\n1,0.2,0,0,0,0,0\n"),
            &[":4: column `t`:", "strictly increase"],
        ),
        (
            "nan.csv",
            format!("{head}0,0,0,0,0,0,0\n1,0.1,NaN,0,0,0,0\n"),
            &[":3: column `q2`:", "finite"],
        ),
        (
            "inf.csv",
            format!("{head}0,0,0,0,0,0,0\n1,0.1,0,0,0,0,inf\n"),
            &[":3: column `q6`:", "finite"],
        ),
        (
            "limits.csv",
            format!("{head}0,0,0,0,0,0,0\n1,0,0,0,0,2.0,0\n"),
            &[":3: column `q5`:", "outside joint 5's limits"],
        ),
        (
            "few.csv",
            format!("{head}0,0,0,0,0,0,0\n"),
            &["few.csv", "too few rows"],
        ),
        ("empty.csv", String::new(), &["empty.csv"]),
        (
            "missing.csv",
            "t,q1,q2,q3,q4,q5\n0,0,0,0,0,0\n1,0,0,0,0,0\n".to_string(),
            &[":1: column `q6`:", "missing"],
        ),
        (
            "text.csv",
            format!("{head}0,0,0,0,0,0,0\n1,0,zero,0,0,0,0\n"),
            &[":3: column `q2`:"],
        ),
        (
            "fields.csv",
            format!("{head}0,0,0,0,0,0,0\n1,0,0,0,0,0\n"),
            &[":3:"],
        ),
    ];
    for (name, text, needles) in cases {
        let f = tmp.path().join(name);
        std::fs::write(&f, text).unwrap();
        let mut n: Vec<&str> = vec![name];
        n.extend(needles.iter());
        expect_user_error(tmp.path(), &["--ref", path_str(&f)], &n);
    }
    expect_user_error(
        tmp.path(),
        &["--ref", "no/such/file.csv"],
        &["no/such/file.csv"],
    );
}

#[test]
fn bad_configurations_and_flags_exit_2() {
    let tmp = tempfile::tempdir().unwrap();
    let typo = tmp.path().join("typo.toml");
    std::fs::write(&typo, "[mpc]\np = 150\nmm = 6\n").unwrap();
    expect_user_error(
        tmp.path(),
        &["--config", path_str(&typo)],
        &["typo.toml:3:1:", "unknown field `mm`"],
    );
    let section = tmp.path().join("section.toml");
    std::fs::write(&section, "[mcp]\np = 150\n").unwrap();
    expect_user_error(
        tmp.path(),
        &["--config", path_str(&section)],
        &["section.toml:1:", "unknown field `mcp`"],
    );
    let range = tmp.path().join("range.toml");
    std::fs::write(&range, "[mpc]\np = 4\nm = 6\n").unwrap();
    expect_user_error(
        tmp.path(),
        &["--config", path_str(&range)],
        &["range.toml", "`mpc.p`"],
    );
    expect_user_error(tmp.path(), &["--h", "-0.01"], &["`run.h`"]);
    expect_user_error(tmp.path(), &["--m", "0"], &["`mpc.m`"]);
    expect_flag_error(tmp.path(), &["--uwt", "1,2"], &["--uwt"]);
    expect_user_error(tmp.path(), &["--ywt", "0"], &["`mpc.ywt[1]`"]);
    expect_flag_error(tmp.path(), &["--solver", "qpoases"], &["qpoases"]);
    expect_flag_error(tmp.path(), &["--outer", "pi"], &["pi"]);
    expect_user_error(tmp.path(), &["--duration", "nan"], &["`run.duration`"]);
    expect_user_error(tmp.path(), &["--config", "no/such.toml"], &["no/such.toml"]);
}

#[test]
fn the_fast_tuning_runs_at_1_ms_with_the_full_horizon() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("fast");
    assert_ok(&simulate(&[
        "--config",
        "experiments/fast.toml",
        "--out",
        path_str(&out),
        "--duration",
        "2",
    ]));
    let tr = Trajectory::read(&out);
    assert_eq!(tr.rows.len(), 2001);
    assert!(tr.status.iter().all(|s| s == "optimal"));
    let s = summary(&out);
    assert_eq!(s["config"]["mpc"]["p"], 1500);
    assert_eq!(s["config"]["run"]["h"], 0.001);
    // The first step (0.5 s–2 s) with a 1 ms period: well under the 10 ms
    // period's error (the paper tuning's bound above is 5 mrad).
    assert!(
        floats(&s["rms_error"]).iter().all(|&r| r < 5e-4),
        "{:?}",
        s["rms_error"]
    );
}

/// Issue 30, item 6: SIGINT or SIGTERM left `.NAME.tmp-PID-N` behind (22 MB
/// after 1 s). Now the signal ends the run, the temporary is removed, and
/// the exit code is 128 + the signal.
#[test]
fn a_stop_signal_mid_run_leaves_nothing_behind() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    for (sig, code) in [(libc::SIGTERM, 143), (libc::SIGINT, 130)] {
        let child = Command::new(BIN)
            .args([
                "simulate",
                "--ref",
                "data/steps.csv",
                "--h",
                "0.001",
                "--outer",
                "pd",
            ])
            .args(["--duration", "3000", "--out"])
            .arg(&out)
            .current_dir(repo())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        // Until the temporary directory is there and growing.
        let started = std::time::Instant::now();
        while std::fs::read_dir(tmp.path()).unwrap().count() == 0 {
            assert!(started.elapsed().as_secs() < 10, "no temporary directory");
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
        std::thread::sleep(std::time::Duration::from_millis(300));
        // SAFETY: signalling our own child.
        unsafe { libc::kill(child.id() as i32, sig) };
        let o = child.wait_with_output().unwrap();
        assert_eq!(o.status.code(), Some(code), "{}", stderr(&o));
        assert!(stderr(&o).contains("interrupted by"), "{}", stderr(&o));
        let left: Vec<_> = std::fs::read_dir(tmp.path()).unwrap().collect();
        assert!(left.is_empty(), "left behind: {left:?}");
    }
}

/// Issue 30, item 6: `--force` over an existing file failed with "Not a
/// directory" after the whole run, the new run already in place and
/// `.NAME.old` left, and every later `--force` failed the same way. Now the
/// target's kind is checked before the run: a one-line error, exit 2, the
/// file untouched, nothing else written.
#[test]
fn force_over_a_file_is_refused_before_the_run() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    std::fs::write(&out, "mine").unwrap();
    let o = simulate(&[
        "--ref",
        "data/steps.csv",
        "--duration",
        "0.5",
        "--force",
        "--out",
        path_str(&out),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert_eq!(stderr(&o).trim_end().lines().count(), 1, "{}", stderr(&o));
    assert!(stderr(&o).contains("is not a directory"), "{}", stderr(&o));
    assert_eq!(std::fs::read_to_string(&out).unwrap(), "mine");
    assert_eq!(std::fs::read_dir(tmp.path()).unwrap().count(), 1);
}

/// Review of issue 30: `simulate` without `--out` picked `runs/<timestamp>`
/// without claiming it, so a `run-hw` started in the same second could take
/// the name and simulate lost its finished run. Now the name is claimed (an
/// empty directory) as the run starts, its files appear in it whole at the
/// end, and a `run-hw` started meanwhile gets the next name: both runs are
/// kept.
#[test]
fn simulate_claims_its_default_directory_before_the_run() {
    let tmp = tempfile::tempdir().unwrap();
    let steps = repo().join("data/steps.csv");
    let mut sim = Command::new(BIN)
        .args(["simulate", "--ref"])
        .arg(&steps)
        // Long enough to be seen running (60 000 samples, about 2 s), and
        // run-hw's 0.2 s run to start beside it.
        .args(["--h", "0.001", "--outer", "pd", "--duration", "60"])
        .current_dir(tmp.path())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let runs = tmp.path().join("runs");
    let visible = || -> Vec<PathBuf> {
        std::fs::read_dir(&runs)
            .map(|d| {
                d.map(|e| e.unwrap().path())
                    .filter(|p| !p.file_name().unwrap().to_string_lossy().starts_with('.'))
                    .collect()
            })
            .unwrap_or_default()
    };
    let started = std::time::Instant::now();
    let claimed = loop {
        if let Some(dir) = visible().pop() {
            break dir;
        }
        assert!(
            sim.try_wait().unwrap().is_none(),
            "simulate ended before its directory was seen"
        );
        assert!(started.elapsed().as_secs() < 20, "no run directory");
        std::thread::sleep(std::time::Duration::from_millis(5));
    };
    assert!(sim.try_wait().unwrap().is_none(), "still running");
    assert_eq!(
        std::fs::read_dir(&claimed).unwrap().count(),
        0,
        "claimed, empty until the run is whole"
    );
    let hw = Command::new(BIN)
        .args(["run-hw", "--robot", "sim://", "--ref"])
        .arg(&steps)
        .args(["--duration", "0.2"])
        .current_dir(tmp.path())
        .output()
        .unwrap();
    assert!(hw.status.success(), "{}", stderr(&hw));
    let o = sim.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let dirs = visible();
    assert_eq!(dirs.len(), 2, "{dirs:?}");
    assert!(claimed.join("trajectory.csv").is_file());
    for d in &dirs {
        assert!(d.join("summary.json").is_file(), "{}", d.display());
    }
    assert!(
        dirs.iter().any(|d| d.join("timing.csv").is_file()),
        "run-hw's run kept"
    );
    assert_eq!(
        std::fs::read_dir(&runs).unwrap().count(),
        2,
        "nothing hidden left"
    );
}
