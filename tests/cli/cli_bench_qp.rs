//! `puma-mpc bench-qp` through the binary: a small case (h = 10 ms,
//! p ∈ {10, 50}, m = 2) writes `bench.csv` with exactly the issue's
//! columns (the loop-like `loop_max_us`, `budget_us`, `margin_us` after the
//! earlier ones), every solver matches the reference to 1e-6, `feasible` is
//! a right answer with `loop_max_us < h − budget_us`; the export reads back bit for bit and its θ is the
//! optimum of its (P, q, Ω, ω) by the KKT conditions; a torque-aware
//! export reads back and re-solves to its recorded θ; `--dense` adds the
//! active-set solver on the exported QP, timed alike; bad flags exit 2 with
//! one line.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use faer::Mat;
use nalgebra::{DMatrix, DVector};
use puma_mpc::control::AugState;
use puma_mpc::experiments::bench_qp::{
    case_settings, load_config, report::quantile, BenchCase, QpFormer, QpSample, RecordedPreview,
    SampleQp, CSV_COLUMNS, OBJECTIVE_TOLERANCE, ROW_TOLERANCE,
};
use puma_mpc::io::npy::read_f64;
use puma_mpc::qp::{
    ActiveSetSettings, ActiveSetSolver, DenseRhs, QpData, QpSolver, QpStatus, SolverKind,
};
use puma_mpc::robot::JointVector;

fn repo(path: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(path)
}

/// Runs `bench-qp` in `cwd` with the shipped reference and configuration.
fn run_in(cwd: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_puma-mpc"))
        .current_dir(cwd)
        .arg("bench-qp")
        .arg("--ref")
        .arg(repo("data/steps.csv"))
        .arg("--config")
        .arg(repo("experiments/paper.toml"))
        .args(args)
        .output()
        .expect("binary runs")
}

/// Reads bench.csv as (header, rows of fields).
fn read_csv(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let mut r = csv::Reader::from_path(path).unwrap();
    let header = r.headers().unwrap().iter().map(String::from).collect();
    let rows = r
        .records()
        .map(|rec| rec.unwrap().iter().map(String::from).collect())
        .collect();
    (header, rows)
}

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

/// Lawson–Hanson non-negative least squares: λ ≥ 0 minimising ‖Aλ − b‖.
fn nnls(a: &DMatrix<f64>, b: &DVector<f64>) -> DVector<f64> {
    let n = a.ncols();
    let mut x = DVector::zeros(n);
    let mut passive = vec![false; n];
    for _ in 0..3 * n + 10 {
        let w = a.transpose() * (b - a * &x);
        let candidate = (0..n)
            .filter(|&j| !passive[j] && w[j] > 1e-12 * (1.0 + w.amax()))
            .max_by(|&i, &j| w[i].total_cmp(&w[j]));
        let Some(j) = candidate else { break };
        passive[j] = true;
        loop {
            let idx: Vec<usize> = (0..n).filter(|&i| passive[i]).collect();
            let ap = a.select_columns(&idx);
            let z = ap.clone().svd(true, true).solve(b, 1e-14).unwrap();
            if z.iter().all(|&v| v > 0.0) {
                x.fill(0.0);
                for (k, &i) in idx.iter().enumerate() {
                    x[i] = z[k];
                }
                break;
            }
            // Step back to the boundary and drop the variables that hit it.
            let mut alpha = 1.0f64;
            for (k, &i) in idx.iter().enumerate() {
                if z[k] <= 0.0 {
                    alpha = alpha.min(x[i] / (x[i] - z[k]));
                }
            }
            for (k, &i) in idx.iter().enumerate() {
                x[i] += alpha * (z[k] - x[i]);
                if x[i] <= 1e-15 {
                    x[i] = 0.0;
                    passive[i] = false;
                }
            }
        }
    }
    x
}

#[test]
fn a_small_case_is_measured_checked_and_exported() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let qps = tmp.path().join("qps");
    let steps = 30;
    let result = run_in(
        tmp.path(),
        &[
            "--h",
            "0.01",
            "--p",
            "10,50",
            "--m",
            "2",
            "--steps",
            &steps.to_string(),
            "--out",
            out.to_str().unwrap(),
            "--export",
            qps.to_str().unwrap(),
        ],
    );
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert!(result.status.success(), "bench-qp failed: {stderr}");
    let stdout = String::from_utf8_lossy(&result.stdout);
    for column in [
        "intrinsic median [µs]",
        "intrinsic max [µs]",
        "loop max [µs]",
        "margin [µs]",
        "meets h",
        "loop max < h − 200 µs",
    ] {
        assert!(stdout.contains(column), "{column}: {stdout}");
    }

    // bench.csv: the columns exactly, one row per (case, solver); the
    // columns of earlier versions first, in their order.
    let (header, rows) = read_csv(&out.join("bench.csv"));
    assert_eq!(header, CSV_COLUMNS);
    assert_eq!(
        header[..20].join(","),
        "solver,h,p,m,n_var,n_rows,steps,setup_us,median_us,p99_us,max_us,mean_iters,max_dev,\
         feasible,skipped,verdict,wrong_by,judged_steps,objective_excess,row_violation"
    );
    assert_eq!(header[20..23], ["loop_max_us", "budget_us", "margin_us"]);
    // Then the torque-aware step's split (issue 28), empty for the paper's
    // controller.
    let split = [
        "formation_median_us",
        "formation_max_us",
        "solve_median_us",
        "solve_max_us",
        "solve_only_median_us",
        "solve_only_p99_us",
        "solve_only_max_us",
        "solve_only_max_dev",
    ];
    assert_eq!(header[23..], split);
    // The default solver set, not every solver built: OSQP only when named.
    let solvers = SolverKind::bench_defaults();
    assert_eq!(rows.len(), 2 * solvers.len());
    let col = |name: &str| header.iter().position(|h| h == name).unwrap();
    for row in &rows {
        for name in split {
            assert_eq!(row[col(name)], "", "{name} of a plain row");
        }
    }
    for row in &rows {
        let num = |name: &str| row[col(name)].parse::<f64>().unwrap();
        let h = num("h");
        let (p, m) = (num("p") as usize, num("m") as usize);
        assert_eq!((h, m), (0.01, 2));
        assert!(p == 10 || p == 50);
        // n_var: 6m moves and 12 slacks (soft z bounds on every joint and
        // side); rows: u and Δu both sides (4·6m), z both sides (2·6p),
        // one per slack.
        assert_eq!(num("n_var") as usize, 6 * m + 12);
        assert_eq!(num("n_rows") as usize, 24 * m + 12 * p + 12);
        assert_eq!(num("steps") as usize, steps);
        assert_eq!(row[col("skipped")], "");
        let max_dev = num("max_dev");
        assert!(
            max_dev <= 1e-6,
            "{} at p = {p}: max_dev {max_dev}",
            row[col("solver")]
        );
        let (median, p99, max) = (num("median_us"), num("p99_us"), num("max_us"));
        assert!(0.0 < median && median <= p99 && p99 <= max);
        let feasible: bool = row[col("feasible")].parse().unwrap();
        let (loop_max, budget) = (num("loop_max_us"), num("budget_us"));
        assert!(loop_max > 0.0);
        assert_eq!(budget, 200.0, "the default budget");
        assert_eq!(num("margin_us"), h * 1e6 - budget - loop_max);
        assert_eq!(
            feasible,
            row[col("verdict")] == "ok" && loop_max < h * 1e6 - budget,
            "feasible must be a right answer with loop_max_us < h − budget_us"
        );
        // The reference run is apart: every row is a timed solver.
        assert_ne!(row[col("verdict")], "reference");
        assert!(num("setup_us") > 0.0 && num("mean_iters") >= 0.0);
    }
    let names: Vec<&str> = rows.iter().map(|r| r[col("solver")].as_str()).collect();
    for s in &solvers {
        assert_eq!(names.iter().filter(|n| **n == s.as_str()).count(), 2);
    }

    // bench.json: the rows, the machine, the command line.
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("bench.json")).unwrap()).unwrap();
    assert_eq!(json["rows"].as_array().unwrap().len(), rows.len());
    assert!(json["machine"]["cpu"]
        .as_str()
        .is_some_and(|s| !s.is_empty()));
    assert!(json["machine"]["logical_cores"].as_u64().unwrap() >= 1);
    assert!(json["machine"]["rustc"]
        .as_str()
        .unwrap()
        .starts_with("rustc"));
    assert!(json["machine"]["git_commit"].as_str().is_some());
    let cmd: Vec<&str> = json["command_line"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    assert!(cmd.contains(&"bench-qp") && cmd.contains(&"10,50"));
    for f in ["feasibility.png", "feasibility.svg"] {
        let bytes = std::fs::read(out.join(f)).unwrap();
        assert!(bytes.len() > 1000, "{f} is empty");
    }
    assert_eq!(
        &std::fs::read(out.join("feasibility.png")).unwrap()[..4],
        b"\x89PNG"
    );

    // The export.
    let mut active_anywhere = 0;
    let base = load_config(&repo("experiments/paper.toml"), &repo("data/steps.csv")).unwrap();
    for p in [10, 50] {
        let case = BenchCase { h: 0.01, p, m: 2 };
        let dir = qps.join(case.dir_name());
        let index: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("index.json")).unwrap())
                .unwrap();
        assert_eq!(index["form"], "min ½θᵀPθ + qᵀθ s.t. Ωθ ≤ ω");
        assert!(index["variables"]["slack_note"]
            .as_str()
            .unwrap()
            .contains("leading 12 × 12 block of P is 2H"));

        // P and Ω: bit for bit what the controller builds for this case.
        let mut former = QpFormer::new(&case_settings(&base, &case)).unwrap();
        let data = former.constraints().qp_data().clone();
        let (n, nr) = (data.n_var(), data.n_rows());
        let big_p = read_f64(&dir.join("P.npy")).unwrap();
        let big_omega = read_f64(&dir.join("Omega.npy")).unwrap();
        assert_eq!(big_p.shape, vec![n as u64, n as u64]);
        assert_eq!(big_omega.shape, vec![nr as u64, n as u64]);
        let row_major = |m: &faer::Mat<f64>| -> Vec<f64> {
            (0..m.nrows())
                .flat_map(|r| (0..m.ncols()).map(move |c| m[(r, c)]))
                .collect()
        };
        assert_eq!(bits(&big_p.data), bits(&row_major(&data.hessian)));
        assert_eq!(bits(&big_omega.data), bits(&row_major(&data.constraints)));

        // q and ω: bit for bit what the controller forms from the recorded
        // x̂ and u(k−1).
        let x = read_f64(&dir.join("x.npy")).unwrap();
        let u_prev = read_f64(&dir.join("u_prev.npy")).unwrap();
        let q = read_f64(&dir.join("q.npy")).unwrap();
        let omega = read_f64(&dir.join("omega.npy")).unwrap();
        let theta = read_f64(&dir.join("theta.npy")).unwrap();
        assert_eq!(q.shape, vec![steps as u64, n as u64]);
        assert_eq!(omega.shape, vec![steps as u64, nr as u64]);
        assert_eq!(theta.shape, vec![steps as u64, n as u64]);
        let (mut qk, mut wk) = (vec![0.0; n], vec![0.0; nr]);
        let pm = DMatrix::from_row_slice(n, n, &big_p.data);
        let om = DMatrix::from_row_slice(nr, n, &big_omega.data);
        let mut active_steps = 0;
        for k in 0..steps {
            let sample = QpSample {
                x: AugState::from_slice(&x.data[18 * k..18 * (k + 1)]),
                u_prev: JointVector::from_fn(6, |j| u_prev.data[6 * k + j]),
                preview: RecordedPreview::Zero,
            };
            former.form(&sample, &mut qk, &mut wk);
            assert_eq!(bits(&qk), bits(&q.data[n * k..n * (k + 1)]), "q, step {k}");
            assert_eq!(
                bits(&wk),
                bits(&omega.data[nr * k..nr * (k + 1)]),
                "ω, step {k}"
            );

            // θ feasible within 1e-9 and optimal: with the rows active at θ
            // (slack ≤ 1e-7, far below the next-smallest slack of a
            // well-separated active set), the non-negative multipliers that
            // best satisfy Pθ + q + Ω_Aᵀλ = 0 leave a residual of at most
            // 1e-6 relative to ‖q‖ (Clarabel stops at gap and residuals of
            // 1e-9 of its scaled data).
            let th = DVector::from_column_slice(&theta.data[n * k..n * (k + 1)]);
            let w = DVector::from_column_slice(&wk);
            let slack = &w - &om * &th;
            assert!(slack.min() >= -1e-9, "step {k}: Ωθ − ω = {}", -slack.min());
            let active: Vec<usize> = (0..nr)
                .filter(|&r| slack[r] <= 1e-7 * (1.0 + w[r].abs()))
                .collect();
            // The last 12 rows are −s ≤ 0, active whenever a slack is unused.
            if active.iter().any(|&r| r < nr - 12) {
                active_steps += 1;
            }
            let g = &pm * &th + DVector::from_column_slice(&qk);
            let a = om.select_rows(&active).transpose();
            let lambda = nnls(&a, &(-&g));
            let residual = (&g + &a * &lambda).amax();
            let scale = DVector::from_column_slice(&qk).amax().max(1.0);
            assert!(
                residual <= 1e-6 * scale,
                "p = {p}, step {k}: stationarity residual {residual} (‖q‖ = {scale}, {} active)",
                active.len()
            );
        }
        eprintln!("p = {p}: {active_steps} of {steps} steps with active u, Δu or z rows");
        active_anywhere += active_steps;

        // Step times: what bench.csv summarises.
        for s in &solvers {
            let t = read_f64(&dir.join(format!("step_us_{}.npy", s.as_str()))).unwrap();
            assert_eq!(t.shape, vec![steps as u64]);
            let mut sorted = t.data.clone();
            sorted.sort_by(f64::total_cmp);
            let row = rows
                .iter()
                .find(|r| r[col("solver")] == s.as_str() && r[col("p")] == p.to_string())
                .unwrap();
            let get = |name: &str| row[col(name)].parse::<f64>().unwrap();
            assert_eq!(quantile(&sorted, 0.5).to_bits(), get("median_us").to_bits());
            assert_eq!(sorted[steps - 1].to_bits(), get("max_us").to_bits());
        }
    }
    // The KKT check saw active bounds, not only interior solutions.
    assert!(active_anywhere > 0);
}

/// Runs with a bad argument: exit code 2, one line on stderr starting with
/// `needle`, nothing written.
fn assert_user_error(args: &[&str], needle: &str) {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let mut all = args.to_vec();
    all.extend(["--out", out.to_str().unwrap()]);
    let result = run_in(tmp.path(), &all);
    assert_eq!(result.status.code(), Some(2), "{args:?}");
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert_eq!(stderr.lines().count(), 1, "{args:?}: {stderr}");
    assert!(
        stderr.starts_with(&format!("error: {needle}")),
        "{args:?}: {stderr:?} should start with {needle:?}"
    );
    assert!(!out.exists(), "{args:?}: output written");
    assert_eq!(
        std::fs::read_dir(tmp.path()).unwrap().count(),
        0,
        "{args:?}: leftovers"
    );
}

#[test]
fn bad_flag_values_are_one_line_errors_with_exit_code_2() {
    assert_user_error(&["--h", "0.01,0"], "--h: `0` must be a positive number");
    assert_user_error(&["--h", "fast"], "--h: `fast` must be a positive number");
    assert_user_error(&["--p", "10,x"], "--p: `x` must be a whole number");
    assert_user_error(
        &["--p", "4", "--m", "6"],
        "--p: p = 4 is shorter than m = 6",
    );
    assert_user_error(&["--m", "0"], "--m: `0` must be a whole number");
    assert_user_error(
        &["--solver", "clarabel,daqp"],
        "--solver: unknown QP solver `daqp` (valid: active-set, clarabel, osqp)",
    );
    assert_user_error(&["--steps", "-3"], "--steps: `-3` must be a whole number");
    assert_user_error(
        &["--lookahead", "1.5", "--p", "10"],
        "--lookahead: sets p from h",
    );
    assert_user_error(&["--lookahead", "0"], "--lookahead: `0` must be a positive");
    assert_user_error(
        &["--budget-us", "-5"],
        "--budget-us: `-5` must be a number of microseconds",
    );
    assert_user_error(
        &["--budget-us", "nan"],
        "--budget-us: `nan` must be a number of microseconds",
    );
    // Nothing left of the shortest period (1 ms by default) for the QP.
    assert_user_error(
        &["--budget-us", "1000"],
        "--budget-us: `1000` µs leaves nothing of h = 1000 µs for the QP",
    );
    assert_user_error(
        &["--h", "0.01", "--budget-us", "25000"],
        "--budget-us: `25000` µs leaves nothing of h = 10000 µs",
    );
}

#[test]
fn dense_is_refused_with_one_line_on_a_torque_aware_configuration() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let result = Command::new(env!("CARGO_BIN_EXE_puma-mpc"))
        .current_dir(tmp.path())
        .arg("bench-qp")
        .arg("--ref")
        .arg(repo("data/steps_aggressive.csv"))
        .arg("--config")
        .arg(repo("experiments/torque_limits.toml"))
        .args([
            "--h", "0.01", "--p", "10", "--m", "2", "--steps", "2", "--dense",
        ])
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(result.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    assert!(stderr.starts_with("error: --dense: "), "{stderr}");
    assert!(!out.exists());
}

/// `--dense`: one more row per case, the active-set solver on the dense QP
/// of the export, timed by the same rules and judged against the same
/// reference; the export's `index.json` says what the structured time
/// includes and writes the dense times beside it.
#[test]
fn dense_adds_the_active_set_solver_on_the_exported_qp() {
    let tmp = tempfile::tempdir().unwrap();
    let (out, qps) = (tmp.path().join("out"), tmp.path().join("qps"));
    let steps = 8;
    let result = run_in(
        tmp.path(),
        &[
            "--h",
            "0.01",
            "--p",
            "10",
            "--m",
            "2",
            "--solver",
            "active-set",
            "--dense",
            "--steps",
            &steps.to_string(),
            "--out",
            out.to_str().unwrap(),
            "--export",
            qps.to_str().unwrap(),
        ],
    );
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert!(result.status.success(), "bench-qp failed: {stderr}");
    let stdout = String::from_utf8_lossy(&result.stdout);
    assert!(stdout.contains("active-set-dense"), "{stdout}");
    let (header, rows) = read_csv(&out.join("bench.csv"));
    assert_eq!(header, CSV_COLUMNS);
    let col = |name: &str| header.iter().position(|h| h == name).unwrap();
    let names: Vec<&str> = rows.iter().map(|r| r[col("solver")].as_str()).collect();
    assert_eq!(names, ["active-set", "active-set-dense"]);
    for row in &rows {
        let num = |name: &str| row[col(name)].parse::<f64>().unwrap();
        assert_eq!(row[col("verdict")], "ok", "{row:?}");
        assert!(num("max_dev") <= 1e-6);
        assert_eq!(num("steps") as usize, steps);
        assert!(num("loop_max_us") > 0.0);
        assert_eq!(
            num("margin_us"),
            0.01 * 1e6 - num("budget_us") - num("loop_max_us")
        );
        assert_eq!(
            row[col("feasible")] == "true",
            num("loop_max_us") < 0.01 * 1e6 - num("budget_us")
        );
    }
    // The same timing rules: the same passes for both rows.
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("bench.json")).unwrap()).unwrap();
    let passes: Vec<u64> = json["rows"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["passes"].as_u64().unwrap())
        .collect();
    assert_eq!(passes, [json["max_passes"].as_u64().unwrap(); 2]);
    // Two lines in the figure, not the dense one folded into active-set's
    // (their labels share a prefix).
    let svg = std::fs::read_to_string(out.join("feasibility.svg")).unwrap();
    assert!(svg.contains("active-set-dense"), "no line of its own");

    let dir = qps.join(
        BenchCase {
            h: 0.01,
            p: 10,
            m: 2,
        }
        .dir_name(),
    );
    let t = read_f64(&dir.join("step_us_active-set-dense.npy")).unwrap();
    assert_eq!(t.shape, vec![steps as u64]);
    let index: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("index.json")).unwrap()).unwrap();
    let note = index["timing_note"].as_str().unwrap();
    assert!(
        note.contains("never forms the whole ω") && note.contains("lazily"),
        "{note}"
    );
    assert!(note.contains("step_us_active-set-dense"), "{note}");
    assert!(index["files"]["step_us"]["step_us_active-set-dense.npy"].is_string());
}

#[test]
fn bad_files_and_existing_directories_are_refused_before_any_work() {
    let tmp = tempfile::tempdir().unwrap();
    let missing = tmp.path().join("nope.csv");
    let result = Command::new(env!("CARGO_BIN_EXE_puma-mpc"))
        .current_dir(tmp.path())
        .args(["bench-qp", "--ref", missing.to_str().unwrap()])
        .args(["--config", repo("experiments/paper.toml").to_str().unwrap()])
        .args(["--out", tmp.path().join("out").to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(result.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    assert!(stderr.contains("nope.csv"), "{stderr}");
    assert!(!tmp.path().join("out").exists());

    let existing = tmp.path().join("old");
    std::fs::create_dir(&existing).unwrap();
    std::fs::write(existing.join("keep.txt"), "mine").unwrap();
    let result = run_in(
        tmp.path(),
        &[
            "--h",
            "0.01",
            "--p",
            "10",
            "--m",
            "2",
            "--steps",
            "2",
            "--out",
            existing.to_str().unwrap(),
        ],
    );
    assert_eq!(result.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert!(stderr.contains("already exists"), "{stderr}");
    assert_eq!(
        std::fs::read_to_string(existing.join("keep.txt")).unwrap(),
        "mine"
    );
    assert_eq!(std::fs::read_dir(&existing).unwrap().count(), 1);
}

#[test]
fn a_torque_aware_configuration_is_benchmarked_on_its_coupled_qp() {
    // experiments/torque_limits.toml: u, Δu and z unbounded, torque rows on
    // moves 0..m−2 with one slack per joint and side. The window starts
    // where the aggressive reference first moves, where the torque limits
    // bind.
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let (m, steps) = (3, 25);
    let result = Command::new(env!("CARGO_BIN_EXE_puma-mpc"))
        .current_dir(tmp.path())
        .arg("bench-qp")
        .arg("--ref")
        .arg(repo("data/steps_aggressive.csv"))
        .arg("--config")
        .arg(repo("experiments/torque_limits.toml"))
        .args(["--h", "0.01", "--p", "150", "--m", &m.to_string()])
        .args([
            "--solver",
            "active-set,clarabel",
            "--steps",
            &steps.to_string(),
            "--budget-us",
            "9990",
        ])
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert!(result.status.success(), "bench-qp failed: {stderr}");
    let (header, rows) = read_csv(&out.join("bench.csv"));
    let col = |name: &str| header.iter().position(|h| h == name).unwrap();
    assert_eq!(rows.len(), 2);
    for row in &rows {
        let num = |name: &str| row[col(name)].parse::<f64>().unwrap();
        // 6m moves and 12 torque slacks; 2·6 torque rows per bounded move
        // (m − 1 of them) and one row per slack.
        assert_eq!(num("n_var") as usize, 6 * m + 12);
        assert_eq!(num("n_rows") as usize, 12 * (m - 1) + 12);
        assert_eq!(num("steps") as usize, steps);
        assert_eq!(row[col("skipped")], "");
        let (median, max) = (num("median_us"), num("max_us"));
        assert!(0.0 < median && median <= max);
        // All but 10 µs of the 10 ms given to the rest of the loop.
        assert_eq!(num("budget_us"), 9990.0);
        let margin = num("margin_us");
        assert_eq!(margin, 0.01 * 1e6 - 9990.0 - num("loop_max_us"));
        assert_eq!(
            row[col("feasible")] == "true",
            row[col("verdict")] == "ok" && margin > 0.0
        );
    }
    // The active-set solver's controller retraces the reference's (Clarabel
    // at 1e-13, see TORQUE_REFERENCE_TOLERANCE): its moves agree to the
    // report's own 1e-6, and the row says so.
    let active_set = rows
        .iter()
        .find(|r| r[col("solver")] == "active-set")
        .unwrap();
    let dev: f64 = active_set[col("max_dev")].parse().unwrap();
    assert!(dev <= 1e-6, "max_dev {dev}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("bench.json")).unwrap()).unwrap();
    let case = &json["cases"][0];
    assert!(
        case["max_active"].as_u64().unwrap() > 0,
        "no torque row bound in the window: {case}"
    );

    // The judge columns: within 1e-6 nothing is judged.
    assert_eq!(active_set[col("verdict")], "ok");
    assert_eq!(active_set[col("wrong_by")], "");
    assert_eq!(active_set[col("judged_steps")], "0");

    // The split, in new columns after the old ones (never reordered):
    // formation and solve are parts of the step, so each is below the
    // step's time at the same sample; medians and maxima are ordered.
    // The solve-only replay solves the reference's recorded QPs, so the
    // active-set solver agrees with the reference's θ of them to the
    // report's 1e-6.
    assert_eq!(header[..23], CSV_COLUMNS[..23]);
    assert_eq!(header[23], "formation_median_us");
    assert_eq!(header.len(), CSV_COLUMNS.len());
    for row in &rows {
        let num = |name: &str| row[col(name)].parse::<f64>().unwrap();
        for (median, max) in [
            ("formation_median_us", "formation_max_us"),
            ("solve_median_us", "solve_max_us"),
            ("solve_only_median_us", "solve_only_max_us"),
        ] {
            assert!(0.0 < num(median) && num(median) <= num(max), "{row:?}");
        }
        assert!(num("solve_only_p99_us") <= num("solve_only_max_us"));
        // Both are timed inside the step, so each sample's minimum over
        // the passes is at most the step's, and so are the medians.
        assert!(num("formation_median_us") <= num("median_us"), "{row:?}");
        assert!(num("solve_median_us") <= num("median_us"), "{row:?}");
    }
    let dev: f64 = active_set[col("solve_only_max_dev")].parse().unwrap();
    assert!(dev <= 1e-6, "solve-only max_dev {dev}");
    let json_row = &json["rows"][0];
    assert!(json_row["solve_only_median_us"].as_f64().unwrap() > 0.0);
    assert!(json_row["formation_median_us"].as_f64().unwrap() > 0.0);
}

#[test]
fn a_torque_aware_export_reads_back_and_solves_to_the_recorded_solution() {
    // experiments/torque_limits.toml on the aggressive reference, where the
    // torque rows bind (checked below): --export writes the reference
    // controller's QPs with their per-sample torque rows.
    let tmp = tempfile::tempdir().unwrap();
    let (out, qps) = (tmp.path().join("out"), tmp.path().join("qps"));
    let (m, steps) = (3, 25);
    let result = Command::new(env!("CARGO_BIN_EXE_puma-mpc"))
        .current_dir(tmp.path())
        .arg("bench-qp")
        .arg("--ref")
        .arg(repo("data/steps_aggressive.csv"))
        .arg("--config")
        .arg(repo("experiments/torque_limits.toml"))
        .args(["--h", "0.01", "--p", "150", "--m", &m.to_string()])
        .args(["--solver", "active-set", "--steps", &steps.to_string()])
        .arg("--out")
        .arg(&out)
        .arg("--export")
        .arg(&qps)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert!(result.status.success(), "bench-qp failed: {stderr}");
    let dir = qps.join(BenchCase { h: 0.01, p: 150, m }.dir_name());
    let index: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("index.json")).unwrap()).unwrap();
    assert_eq!(index["torque_aware"], true);
    let (n, nr) = (
        index["n_var"].as_u64().unwrap() as usize,
        index["n_rows"].as_u64().unwrap() as usize,
    );
    let first = index["torque_rows"]["first_row"].as_u64().unwrap() as usize;
    let n_dyn = index["torque_rows"]["rows"].as_u64().unwrap() as usize;
    // 2·6 torque rows on each of the m − 1 bounded moves, then one −s ≤ 0
    // row per torque slack (u, Δu and z are unbounded in this file).
    assert_eq!((n, nr), (6 * m + 12, 12 * (m - 1) + 12));
    assert_eq!((first, n_dyn), (0, 12 * (m - 1)));
    let blocks: Vec<&str> = index["rows"]
        .as_array()
        .unwrap()
        .iter()
        .map(|b| b["block"].as_str().unwrap())
        .collect();
    assert!(
        blocks.ends_with(&["tau_up", "tau_lo", "tau_slack"]),
        "{blocks:?}"
    );
    // The solve-only times beside the step times, one per sample, each
    // described in index.json, and the same figures as bench.csv's.
    let step_us = read_f64(&dir.join("step_us_active-set.npy")).unwrap();
    let solve_us = read_f64(&dir.join("solve_us_active-set.npy")).unwrap();
    assert_eq!(step_us.shape, vec![steps as u64]);
    assert_eq!(solve_us.shape, vec![steps as u64]);
    assert!(solve_us.data.iter().all(|&t| t > 0.0 && t.is_finite()));
    let what = index["files"]["solve_us"]["solve_us_active-set.npy"]
        .as_str()
        .unwrap();
    assert!(what.contains("warm-started"), "{what}");
    assert!(index["timing_note"]
        .as_str()
        .unwrap()
        .contains("solve_us_<solver>"));
    let (header, csv_rows) = read_csv(&out.join("bench.csv"));
    let col = |name: &str| header.iter().position(|h| h == name).unwrap();
    let mut sorted = solve_us.data.clone();
    sorted.sort_by(f64::total_cmp);
    let csv_max: f64 = csv_rows[0][col("solve_only_max_us")].parse().unwrap();
    assert_eq!(csv_max, *sorted.last().unwrap());

    let big_p = read_f64(&dir.join("P.npy")).unwrap();
    let big_omega = read_f64(&dir.join("Omega.npy")).unwrap();
    let rows = read_f64(&dir.join("Omega_torque.npy")).unwrap();
    let q = read_f64(&dir.join("q.npy")).unwrap();
    let omega = read_f64(&dir.join("omega.npy")).unwrap();
    let theta = read_f64(&dir.join("theta.npy")).unwrap();
    assert_eq!(big_p.shape, vec![n as u64, n as u64]);
    assert_eq!(big_omega.shape, vec![nr as u64, n as u64]);
    assert_eq!(rows.shape, vec![steps as u64, n_dyn as u64, n as u64]);
    assert_eq!(q.shape, vec![steps as u64, n as u64]);
    assert_eq!(omega.shape, vec![steps as u64, nr as u64]);
    assert_eq!(theta.shape, vec![steps as u64, n as u64]);
    // Omega.npy holds the first sample's torque rows.
    assert_eq!(
        bits(&big_omega.data[first * n..(first + n_dyn) * n]),
        bits(&rows.data[..n_dyn * n])
    );

    // Solve every exported QP afresh with the active-set solver (cold) and
    // compare with the recorded reference θ (Clarabel at 1e-13, within
    // ~1e-8 of the KKT-exact solutions: TORQUE_REFERENCE_TOLERANCE). The
    // bound is the benchmark's own 1e-6; the solution also holds every row
    // to 1e-8 and its objective is no worse than the recorded one's by more
    // than 1e-9 relative (the judge's tolerances).
    let mk = |data: &[f64], r: usize, c: usize| Mat::from_fn(r, c, |i, j| data[i * c + j]);
    let mut omega_k = mk(&big_omega.data, nr, n);
    let hessian = mk(&big_p.data, n, n);
    let (mut worst, mut moved_rows, mut active_torque) = (0.0f64, 0, 0);
    for k in 0..steps {
        let block = &rows.data[k * n_dyn * n..(k + 1) * n_dyn * n];
        for r in 0..n_dyn {
            for c in 0..n {
                omega_k[(first + r, c)] = block[r * n + c];
            }
        }
        if k > 0 && block != &rows.data[..n_dyn * n] {
            moved_rows += 1;
        }
        let data = QpData {
            hessian: hessian.clone(),
            constraints: omega_k.clone(),
            row_groups: vec![],
        };
        let mut solver = ActiveSetSolver::new(&data, ActiveSetSettings::default()).unwrap();
        let (qk, wk) = (
            &q.data[k * n..(k + 1) * n],
            &omega.data[k * nr..(k + 1) * nr],
        );
        let mut th = vec![0.0; n];
        let info = solver.solve(qk, &DenseRhs(wk), false, &mut th);
        assert_eq!(info.status, QpStatus::Optimal, "step {k}");
        active_torque += solver
            .active_rows()
            .iter()
            .filter(|&&r| r < first + n_dyn)
            .count();
        let recorded = &theta.data[k * n..(k + 1) * n];
        let dev = th
            .iter()
            .zip(recorded)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        worst = worst.max(dev);
        let qp = SampleQp {
            hessian: hessian.as_ref(),
            constraints: omega_k.as_ref(),
            q: qk,
            omega: wk,
        };
        assert!(qp.max_violation(&th) <= ROW_TOLERANCE, "step {k}");
        let (quad, lin) = qp.objective_terms(recorded);
        let scale = (quad.abs() + lin.abs()).max(1.0);
        assert!(
            (qp.objective(&th) - qp.objective(recorded)) / scale <= OBJECTIVE_TOLERANCE,
            "step {k}"
        );
    }
    eprintln!(
        "torque export: max |θ − θ_recorded| = {worst:.1e}, {active_torque} active torque rows"
    );
    assert!(worst <= 1e-6, "max |θ − θ_recorded| = {worst}");
    // The rows do change per sample, and they bind somewhere in the window.
    assert!(moved_rows > 0 && active_torque > 0);
}

/// Exports a 5-step Panda case (h = 10 ms, p = 10, m = 2) of `config` and
/// checks that its `index.json` describes the arrays as they are for 7
/// joints: the state 21 wide, u(k−1) 7, the moves θ[7i + j]. Returns the
/// index.
fn check_seven_joint_export(config: &std::path::Path, tmp: &std::path::Path) -> serde_json::Value {
    let qps = tmp.join("qps");
    let result = Command::new(env!("CARGO_BIN_EXE_puma-mpc"))
        .current_dir(repo(""))
        .arg("bench-qp")
        .arg("--config")
        .arg(config)
        .args(["--ref", "data/panda_steps.csv"])
        .args(["--h", "0.01", "--p", "10", "--m", "2", "--steps", "5"])
        .args(["--solver", "active-set"])
        .arg("--out")
        .arg(tmp.join("out"))
        .arg("--export")
        .arg(&qps)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert!(result.status.success(), "bench-qp failed: {stderr}");
    let dir = qps.join(
        BenchCase {
            h: 0.01,
            p: 10,
            m: 2,
        }
        .dir_name(),
    );
    let index: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("index.json")).unwrap()).unwrap();
    let files = &index["files"];
    assert_eq!(read_f64(&dir.join("x.npy")).unwrap().shape[1], 21);
    assert_eq!(read_f64(&dir.join("u_prev.npy")).unwrap().shape[1], 7);
    assert!(
        files["x.npy"].as_str().unwrap().ends_with("× 21"),
        "{files}"
    );
    assert!(
        files["u_prev.npy"].as_str().unwrap().ends_with("× 7"),
        "{files}"
    );
    let moves = index["variables"]["moves"].as_str().unwrap();
    assert!(
        moves.starts_with("θ[7i + j]") && moves.contains("j = 0..6"),
        "{moves}"
    );
    assert!(index["predictions"]
        .as_str()
        .unwrap()
        .contains("row 7(i−1) + j"));
    index
}

/// `index.json` describes the arrays as they are for the arm's n joints: on
/// the Panda (7) the state is 21 wide, u(k−1) 7, and the moves θ[7i + j].
#[test]
fn the_export_index_describes_a_seven_joint_arm() {
    let tmp = tempfile::tempdir().unwrap();
    let index = check_seven_joint_export(&repo("experiments/panda.toml"), tmp.path());
    assert_ne!(index["torque_aware"], true);
}

/// The torque-aware export's `index.json` is written by its own code path:
/// on a 7-joint arm it too describes x as 21 wide, u(k−1) as 7 and the
/// moves as θ[7i + j] (issue 33.6).
#[test]
fn the_torque_aware_export_index_describes_a_seven_joint_arm() {
    let tmp = tempfile::tempdir().unwrap();
    let config = tmp.path().join("panda_torque.toml");
    // experiments/panda.toml with the Panda's datasheet torque limits.
    std::fs::write(
        &config,
        format!(
            "[run]\nh = 0.01\n[controller]\nouter = \"mpc\"\nsolver = \"active-set\"\n\
             [mpc]\np = 10\nm = 2\nuwt = [60.0, 60.0, 60.0, 60.0, 60.0, 60.0, 60.0]\n\
             ywt = [50.0, 50.0, 50.0, 50.0, 50.0, 50.0, 50.0]\n\
             [robot]\nurdf = {:?}\ntip = \"panda_hand\"\n\
             [torque]\nenabled = true\n\
             torque_max = [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0]\n\
             torque_min = [-87.0, -87.0, -87.0, -87.0, -12.0, -12.0, -12.0]\n",
            repo("data/robots/panda.urdf").to_str().unwrap()
        ),
    )
    .unwrap();
    let index = check_seven_joint_export(&config, tmp.path());
    assert_eq!(index["torque_aware"], true, "not the torque export");
}
