//! `puma-mpc tune` through the binary: determinism across job counts, shards
//! merged equal to one run, a stopped run resumed with every point once, the
//! paper's point equal to `simulate --config experiments/paper.toml`, and
//! grid errors.
//!
//! Timing columns (QP solve time, deadline misses) measure the machine, not
//! the controller, so comparisons leave them out; every other column must
//! agree bit for bit.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_puma-mpc"));
    c.current_dir(env!("CARGO_MANIFEST_DIR"));
    c
}

fn run(args: &[&str]) -> Output {
    let out = bin().args(args).output().expect("binary runs");
    assert!(
        out.status.success(),
        "{args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

const TIMING: [&str; 5] = [
    "qp_median_us",
    "qp_max_us",
    "deadline_misses",
    "worst_step_estimate_us",
    "deadline_feasible",
];

/// results.csv as rows of (column → value), timing columns dropped (the
/// status is the simulation's alone, so it must agree too).
fn deterministic_rows(path: &Path) -> Vec<Vec<(String, String)>> {
    let mut r = csv::Reader::from_path(path).unwrap();
    let header: Vec<String> = r.headers().unwrap().iter().map(str::to_string).collect();
    r.records()
        .map(|rec| {
            let rec = rec.unwrap();
            header
                .iter()
                .zip(rec.iter())
                .filter(|(h, _)| !TIMING.contains(&h.as_str()))
                .map(|(h, v)| (h.clone(), v.to_string()))
                .collect()
        })
        .collect()
}

/// A small grid on a short run: 2 × 2 points, one of them invalid (p < m).
fn small_grid(dir: &Path) -> PathBuf {
    let g = dir.join("grid.toml");
    std::fs::write(
        &g,
        r#"
[base.run]
h = 0.01
duration = 1.5
[base.mpc]
p = 20
m = 2
uwt = [60.0, 60.0, 60.0, 65.0, 60.0, 60.0]
ywt = [50.0, 50.0, 50.0, 50.0, 50.0, 50.0]
[objective]
weights = { rms_error = 1.0, max_abs_error = 0.1 }
[[axis]]
field = "mpc.ywt"
values = [5.0, 50.0]
[[axis]]
field = "mpc.m"
values = [2, 6, 30]
"#,
    )
    .unwrap();
    g
}

#[test]
fn jobs_shards_and_resume_give_the_same_results() {
    let tmp = tempfile::tempdir().unwrap();
    let grid = small_grid(tmp.path());
    let grid = grid.to_str().unwrap();
    let out = |name: &str| tmp.path().join(name).to_str().unwrap().to_string();

    let one = out("one");
    let stdout = run(&["tune", "--grid", grid, "--out", &one, "--jobs", "1"]).stdout;
    let stdout = String::from_utf8(stdout).unwrap();
    assert!(
        stdout.contains("ran 4, already done 0, invalid 2"),
        "{stdout}"
    );
    for f in [
        "results.csv",
        "best.csv",
        "best.toml",
        "heatmap.png",
        "skipped.csv",
    ] {
        assert!(Path::new(&one).join(f).is_file(), "{f}");
    }
    let reference = deterministic_rows(&Path::new(&one).join("results.csv"));
    assert_eq!(reference.len(), 4);

    let two = out("two");
    run(&["tune", "--grid", grid, "--out", &two, "--jobs", "2"]);
    assert_eq!(
        deterministic_rows(&Path::new(&two).join("results.csv")),
        reference
    );

    let (s0, s1, merged) = (out("s0"), out("s1"), out("merged"));
    run(&["tune", "--grid", grid, "--out", &s0, "--shard", "0/2"]);
    let missing = bin()
        .args(["tune", "merge", &s0, "--out", &merged])
        .output()
        .unwrap();
    assert_eq!(missing.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&missing.stderr).contains("missing (indices 1, 3"));
    run(&["tune", "--grid", grid, "--out", &s1, "--shard", "1/2"]);
    run(&["tune", "merge", &s0, &s1, "--out", &merged]);
    assert_eq!(
        deterministic_rows(&Path::new(&merged).join("results.csv")),
        reference
    );
    // The ranking is by the simulation alone, so the merged shards pick the
    // same winner as the single run, on any machine.
    assert_eq!(
        std::fs::read_to_string(Path::new(&merged).join("best.toml")).unwrap(),
        std::fs::read_to_string(Path::new(&one).join("best.toml")).unwrap()
    );

    let part = out("part");
    let stopped = run(&["tune", "--grid", grid, "--out", &part, "--max-points", "3"]).stdout;
    assert!(String::from_utf8_lossy(&stopped).contains("--resume"));
    let refused = bin()
        .args(["tune", "--grid", grid, "--out", &part])
        .output()
        .unwrap();
    assert_eq!(refused.status.code(), Some(2));
    let resumed = run(&["tune", "--grid", grid, "--out", &part, "--resume"]).stdout;
    assert!(
        String::from_utf8_lossy(&resumed).contains("ran 1, already done 3"),
        "{}",
        String::from_utf8_lossy(&resumed)
    );
    assert_eq!(
        deterministic_rows(&Path::new(&part).join("results.csv")),
        reference
    );
}

#[test]
fn the_paper_point_reports_what_simulate_reports() {
    let tmp = tempfile::tempdir().unwrap();
    let grid = tmp.path().join("grid.toml");
    let paper = Path::new(env!("CARGO_MANIFEST_DIR")).join("experiments/paper.toml");
    std::fs::write(
        &grid,
        format!(
            "base = {:?}\n[[axis]]\nfield = \"mpc.ywt\"\nvalues = [5.0, 50.0]\n",
            paper.to_str().unwrap()
        ),
    )
    .unwrap();
    let tune_dir = tmp.path().join("tune");
    run(&[
        "tune",
        "--grid",
        grid.to_str().unwrap(),
        "--ref",
        "data/steps.csv",
        "--out",
        tune_dir.to_str().unwrap(),
    ]);
    let sim_dir = tmp.path().join("sim");
    run(&[
        "simulate",
        "--config",
        "experiments/paper.toml",
        "--ref",
        "data/steps.csv",
        "--out",
        sim_dir.to_str().unwrap(),
    ]);
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(sim_dir.join("summary.json")).unwrap())
            .unwrap();
    let rows = deterministic_rows(&tune_dir.join("results.csv"));
    let paper_row = &rows[1];
    assert_eq!(paper_row[2], ("mpc.ywt".to_string(), "50".to_string()));
    for metric in [
        "rms_error",
        "max_abs_error",
        "iae",
        "max_abs_u",
        "max_abs_tau",
    ] {
        for j in 0..6 {
            let want = summary[metric][j].as_f64().unwrap();
            let col = format!("{metric}{}", j + 1);
            let got: f64 = paper_row
                .iter()
                .find(|(h, _)| *h == col)
                .unwrap()
                .1
                .parse()
                .unwrap();
            assert_eq!(
                got.to_bits(),
                want.to_bits(),
                "{col}: tune {got} vs simulate {want}"
            );
        }
    }
}

/// A grid whose every point is invalid ranks nothing, so it writes no
/// best.toml and must not say it did.
#[test]
fn a_grid_with_no_valid_point_writes_and_claims_no_best_toml() {
    let tmp = tempfile::tempdir().unwrap();
    let g = tmp.path().join("grid.toml");
    std::fs::write(
        &g,
        "[base.run]\nh = 0.01\nduration = 0.5\n[base.mpc]\np = 20\nm = 2\n\
         [[axis]]\nfield = \"mpc.m\"\nvalues = [30, 40]\n",
    )
    .unwrap();
    let out_dir = tmp.path().join("out");
    let out = run(&[
        "tune",
        "--grid",
        g.to_str().unwrap(),
        "--out",
        out_dir.to_str().unwrap(),
    ]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("0 finished, 2 invalid"), "{stdout}");
    assert!(
        stdout.contains("no point finished, so no best.toml"),
        "{stdout}"
    );
    assert!(!out_dir.join("best.toml").exists());
}

#[test]
fn grid_errors_are_one_line_and_exit_2() {
    let tmp = tempfile::tempdir().unwrap();
    let cases = [
        ("[[axis]]\nfield = \"mpc.pp\"\nvalues = [1]\n", "pp"),
        (
            "[[axis]]\nfield = \"mpc.p\"\nlinspace = [1.0, 2.0, 0]\n",
            "n ≥ 1",
        ),
        (
            "[objective]\nmetric = \"speed\"\n[[axis]]\nfield = \"mpc.p\"\nvalues = [150]\n",
            "unknown metric `speed`",
        ),
        ("[base.mpc]\np = 150\n", "no [[axis]] table"),
        (
            "[[axis]]\nfield = \"mpc.p\"\nvalues = [1]\ncolour = 2\n",
            "colour",
        ),
    ];
    for (k, (text, needle)) in cases.iter().enumerate() {
        let g = tmp.path().join(format!("g{k}.toml"));
        std::fs::write(&g, text).unwrap();
        let out = bin()
            .args(["tune", "--grid", g.to_str().unwrap(), "--out"])
            .arg(tmp.path().join(format!("o{k}")))
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{text}: {err}");
        assert!(err.contains(needle), "{text}: {err}");
        assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    }
    let bad_shard = bin()
        .args(["tune", "--grid", "x.toml", "--shard", "2/2"])
        .output()
        .unwrap();
    assert_eq!(bad_shard.status.code(), Some(2));
}

/// `tune --config A --config B` layers the files over the grid's base as
/// `simulate --config A --config B` layers them (later files field by
/// field, the grid's axes still varying theirs): its results equal those
/// of a grid whose base holds the layered values, bit for bit outside the
/// timing columns. A resume with other files is refused (they are part of
/// the grid.toml it checks), and a missing file is one line, exit 2.
#[test]
fn config_files_layer_over_the_grid_base() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let path = |name: &str| dir.join(name).to_str().unwrap().to_string();
    let grid = |name: &str, base: &str| {
        let g = dir.join(name);
        std::fs::write(
            &g,
            format!(
                "{base}\n[objective]\nweights = {{ rms_error = 1.0 }}\n\
                 [[axis]]\nfield = \"mpc.ywt\"\nvalues = [5.0, 50.0]\n"
            ),
        )
        .unwrap();
        g.to_str().unwrap().to_string()
    };
    let layered = grid(
        "layered.toml",
        "[base.run]\nh = 0.01\nduration = 3.0\n[base.mpc]\np = 20\nm = 2\n",
    );
    let flat = grid(
        "flat.toml",
        "[base.run]\nh = 0.01\nduration = 0.5\n[base.mpc]\np = 25\nm = 2\nuwt = [30.0, 30.0, 30.0, 30.0, 30.0, 30.0]\n",
    );
    std::fs::write(
        dir.join("a.toml"),
        "[mpc]\np = 30\nuwt = [30.0, 30.0, 30.0, 30.0, 30.0, 30.0]\n",
    )
    .unwrap();
    std::fs::write(dir.join("b.toml"), "[run]\nduration = 0.5\n[mpc]\np = 25\n").unwrap();
    let (a, b) = (path("a.toml"), path("b.toml"));
    let (one, two) = (path("one"), path("two"));
    run(&[
        "tune", "--grid", &layered, "--config", &a, "--config", &b, "--out", &one, "--jobs", "1",
    ]);
    run(&["tune", "--grid", &flat, "--out", &two, "--jobs", "1"]);
    assert_eq!(
        deterministic_rows(&dir.join("one/results.csv")),
        deterministic_rows(&dir.join("two/results.csv"))
    );
    let resumed = bin()
        .args([
            "tune", "--grid", &layered, "--config", &a, "--out", &one, "--resume",
        ])
        .output()
        .unwrap();
    assert_eq!(resumed.status.code(), Some(2));
    let err = String::from_utf8_lossy(&resumed.stderr);
    assert!(err.contains("different grid"), "{err}");
    let missing = bin()
        .args([
            "tune",
            "--grid",
            &layered,
            "--config",
            &path("none.toml"),
            "--out",
            &path("three"),
        ])
        .output()
        .unwrap();
    assert_eq!(missing.status.code(), Some(2));
    let err = String::from_utf8_lossy(&missing.stderr);
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("none.toml"), "{err}");
}
