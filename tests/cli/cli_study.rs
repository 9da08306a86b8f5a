//! `puma-mpc study` through the binary, and the acceptance checks of the
//! torque-aware controller on the shipped aggressive reference
//! (`experiments/torque_limits.toml`, `data/steps_aggressive.csv`), read back
//! from the runs' `trajectory.csv` files.

use std::path::Path;
use std::process::Command;

use puma_mpc::config::{self, Config};
use puma_mpc::robot::JointVector;

fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_puma-mpc"));
    c.current_dir(env!("CARGO_MANIFEST_DIR"));
    c
}

fn run_ok(args: &[&str]) -> String {
    let out = bin().args(args).output().unwrap();
    assert!(
        out.status.success(),
        "{args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// The named columns of a trajectory.csv, as numbers, one Vec per row.
fn columns(path: &Path, names: &[String]) -> Vec<Vec<f64>> {
    let mut r = csv::Reader::from_path(path).unwrap();
    let header = r.headers().unwrap().clone();
    let idx: Vec<usize> = names
        .iter()
        .map(|n| {
            header
                .iter()
                .position(|h| h == n)
                .unwrap_or_else(|| panic!("no column {n}"))
        })
        .collect();
    r.records()
        .map(|rec| {
            let rec = rec.unwrap();
            idx.iter()
                .map(|&i| rec[i].parse::<f64>().unwrap())
                .collect()
        })
        .collect()
}

fn joint_columns(prefix: &str) -> Vec<String> {
    (1..=6).map(|j| format!("{prefix}{j}")).collect()
}

/// RMS of e over all joints and samples [rad], from trajectory.csv.
fn rms_error(path: &Path) -> f64 {
    let rows = columns(path, &joint_columns("e"));
    let n = (rows.len() * 6) as f64;
    (rows.iter().flatten().map(|e| e * e).sum::<f64>() / n).sqrt()
}

fn base() -> Config {
    config::load(Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/experiments/torque_limits.toml"
    )))
    .unwrap()
}

#[test]
fn torque_aware_mpc_stays_within_the_limits_and_tracks_better_than_clipping() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().to_str().unwrap();
    let stdout = run_ok(&["study", "torque-limits", "--out", out, "--runs"]);
    assert!(stdout.contains("torque-limits: 9 runs"), "{stdout}");
    let dir = tmp.path().join("torque-limits");
    for f in [
        "table.md",
        "torque_limits.csv",
        "torque_limits.png",
        "torque_limits.svg",
    ] {
        assert!(dir.join(f).is_file(), "{f} missing");
    }
    let c = base();
    let (lo, hi) = (c.torque.torque_min, c.torque.torque_max);
    let traj = |v: &str| dir.join("runs").join(v).join("trajectory.csv");

    // (c) ran without the amplifier's clipping, so its recorded torque is
    // the commanded one; it has the limits.
    let c_config = config::load(&dir.join("runs/c-torque-aware/config.toml")).unwrap();
    assert!(c_config.torque.enabled && !c_config.saturation.enabled);
    let b_config = config::load(&dir.join("runs/b-clipped/config.toml")).unwrap();
    assert!(!b_config.torque.enabled && b_config.saturation.enabled);
    assert_eq!(b_config.saturation.tau_max, hi);

    // The reference needs more than the limits: (a) exceeds them.
    let over = |path: &Path, tol: f64| {
        columns(path, &joint_columns("tau"))
            .iter()
            .filter(|t| (0..6).any(|j| t[j] > hi[j] + tol || t[j] < lo[j] - tol))
            .count()
    };
    assert!(over(&traj("a-no-limit"), 1.0) > 10);
    // (c) never does, at any sample (1e-6 N·m: the QP's primal tolerance
    // 1e-9 times the rows' scale, with a margin for rounding in τ).
    let taus = columns(&traj("c-torque-aware"), &joint_columns("tau"));
    assert_eq!(taus.len(), 681);
    for (k, t) in taus.iter().enumerate() {
        for j in 0..6 {
            assert!(
                t[j] <= hi[j] + 1e-6 && t[j] >= lo[j] - 1e-6,
                "sample {k}: τ{} = {} outside [{}, {}]",
                j + 1,
                t[j],
                lo[j],
                hi[j]
            );
        }
    }
    // The limits were what bound it, not nothing: some torque sits at its
    // limit.
    let at_limit = taus
        .iter()
        .filter(|t| (0..6).any(|j| (t[j] - hi[j]).abs() < 1e-6 || (t[j] - lo[j]).abs() < 1e-6))
        .count();
    assert!(at_limit > 10, "only {at_limit} samples at a limit");
    // Tracking: (c) better than (b).
    let (rms_b, rms_c) = (
        rms_error(&traj("b-clipped")),
        rms_error(&traj("c-torque-aware")),
    );
    assert!(rms_c < rms_b, "RMS (c) {rms_c} vs (b) {rms_b}");
    // The table carries the same numbers (RMS in mrad, 3 digits).
    let table = std::fs::read_to_string(dir.join("torque_limits.csv")).unwrap();
    let c_row = table
        .lines()
        .find(|l| l.contains("`c-torque-aware`"))
        .unwrap();
    let cells: Vec<&str> = c_row.split(',').collect();
    let rms_cell: f64 = cells[1].parse().unwrap();
    assert!(
        (rms_cell - rms_c * 1e3).abs() <= 0.005 * rms_cell,
        "{rms_cell} vs {rms_c}"
    );
}

#[test]
fn wide_torque_limits_reproduce_the_plain_controller() {
    let tmp = tempfile::tempdir().unwrap();
    let write = |name: &str, c: &Config| {
        let p = tmp.path().join(name);
        std::fs::write(&p, puma_mpc::config::to_toml(c)).unwrap();
        p
    };
    let mut plain = base();
    plain.torque.enabled = false;
    let mut wide = base();
    wide.torque.torque_max = JointVector::repeat(6, 1e5);
    wide.torque.torque_min = JointVector::repeat(6, -1e5);
    let (pp, pw) = (write("plain.toml", &plain), write("wide.toml", &wide));
    let (op, ow) = (tmp.path().join("plain"), tmp.path().join("wide"));
    for (cfg, out) in [(&pp, &op), (&pw, &ow)] {
        run_ok(&[
            "simulate",
            "--config",
            cfg.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
    }
    // The torque rows never bind: the QPs have the same solution, the
    // coupled part of the torque-aware QP differing from the six per-joint
    // parts of the plain one only by rounding (1e-9 rad, 1e-9 rad/s² … the
    // loop is stable, so rounding does not grow).
    let mut names = joint_columns("q");
    names.extend(joint_columns("u"));
    let (a, b) = (
        columns(&op.join("trajectory.csv"), &names),
        columns(&ow.join("trajectory.csv"), &names),
    );
    assert_eq!(a.len(), b.len());
    let mut worst: f64 = 0.0;
    for (ra, rb) in a.iter().zip(&b) {
        for (x, y) in ra.iter().zip(rb) {
            worst = worst.max((x - y).abs());
        }
    }
    assert!(worst <= 1e-9, "trajectories differ by {worst}");
    // And the two runs did solve different QPs: the plain one has no rows
    // at all (u, Δu, z unbounded), the torque-aware one has torque rows and
    // their slacks (the rows −s ≤ 0 of unused slacks are active).
    let active = |dir: &Path| columns(&dir.join("trajectory.csv"), &["qp_active".to_string()]);
    assert!(active(&op).iter().all(|r| r[0] == 0.0));
    assert!(active(&ow).iter().all(|r| r[0] > 0.0));
}

#[test]
fn study_usage_errors_are_one_line_and_exit_2() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().to_str().unwrap();
    let cases: [(&[&str], &str); 3] = [
        (&["study", "bogus", "--out", out], "unknown study `bogus`"),
        (
            &[
                "study",
                "torque-limits",
                "--config",
                "experiments/paper.toml",
                "--out",
                out,
            ],
            "set [torque] enabled = true",
        ),
        (
            &[
                "study",
                "all",
                "--config",
                "experiments/paper.toml",
                "--out",
                out,
            ],
            "cannot be used with `all`",
        ),
    ];
    for (args, needle) in cases {
        let o = bin().args(args).output().unwrap();
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(err.contains(needle), "{err}");
    }
    // Nothing was left behind by the failed runs.
    assert_eq!(std::fs::read_dir(tmp.path()).unwrap().count(), 0);
}
