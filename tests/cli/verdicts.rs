//! What a run is judged by, through the binary: a bound met to the solver's
//! rounding is met (`tune` ranks by the objective, not by 1e-16 "violations"),
//! a PD loop is not judged by the predictive controller's limits, and a
//! diverged `simulate` says so in `summary.json` and in its exit code.

use std::path::Path;
use std::process::{Command, Output};

fn bin(dir: &Path) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_puma-mpc"));
    c.current_dir(dir);
    c
}

fn repo(file: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join(file)
        .display()
        .to_string()
}

fn ok(out: Output, what: &str) -> Output {
    assert!(
        out.status.success(),
        "{what} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// (index, status, objective) of `best.csv`, in rank order.
fn ranking(dir: &Path) -> Vec<(usize, String, f64)> {
    let mut r = csv::Reader::from_path(dir.join("best.csv")).unwrap();
    let h = r.headers().unwrap().clone();
    let col = |name: &str| h.iter().position(|c| c == name).unwrap();
    let (i, s, o) = (col("index"), col("status"), col("objective"));
    r.records()
        .map(|rec| {
            let rec = rec.unwrap();
            (
                rec[i].parse().unwrap(),
                rec[s].to_string(),
                rec[o].parse().unwrap(),
            )
        })
        .collect()
}

fn results_column(dir: &Path, name: &str) -> Vec<f64> {
    let mut r = csv::Reader::from_path(dir.join("results.csv")).unwrap();
    let c = r.headers().unwrap().iter().position(|c| c == name).unwrap();
    r.records()
        .map(|rec| rec.unwrap()[c].parse().unwrap())
        .collect()
}

/// Issue 31.1: the paper's tuning with the u box at ±2.9 and Δu ≤ 1 meets
/// its bounds to rounding (the ywt = 500 point exceeds one by 2.2e-16). That
/// point has the lower objective and must rank first, both `ok`; before the
/// tolerance it was a `violation` ranked after the other.
#[test]
fn rounding_past_a_bound_is_not_a_violation() {
    let tmp = tempfile::tempdir().unwrap();
    let grid = tmp.path().join("grid.toml");
    std::fs::write(
        &grid,
        format!(
            "base = {:?}\n[objective]\nmetric = \"rms_error\"\n\
             [[axis]]\nfield = \"constraints.du_max\"\nvalues = [1.0]\n\
             [[axis]]\nfield = \"constraints.u_max\"\nvalues = [2.9]\n\
             [[axis]]\nfield = \"constraints.u_min\"\nvalues = [-2.9]\n\
             [[axis]]\nfield = \"mpc.ywt\"\nvalues = [50.0, 500.0]\n",
            repo("experiments/paper.toml")
        ),
    )
    .unwrap();
    let steps = repo("data/steps.csv");
    ok(
        bin(tmp.path())
            .args(["tune", "--grid", "grid.toml", "--ref", &steps, "--out", "t"])
            .args(["--jobs", "1"])
            .output()
            .unwrap(),
        "tune",
    );
    let out = tmp.path().join("t");
    // The raw excess is still reported as measured, however small …
    let viol = results_column(&out, "constraint_violation_max");
    assert!(
        viol.iter().any(|&v| v > 0.0 && v < 1e-12),
        "the grid no longer reproduces a rounding-sized excess: {viol:?}"
    );
    // … but it is no verdict: the ranking is by the objective.
    let ranked = ranking(&out);
    assert_eq!(ranked.len(), 2);
    assert!(ranked.iter().all(|(_, s, _)| s == "ok"), "{ranked:?}");
    assert!(ranked[0].2 < ranked[1].2, "{ranked:?}");
    assert_eq!(ranked[0].0, 1, "ywt = 500 has the lower objective");
}

/// Issue 32.2: a PD loop applies none of `[constraints]`, so its grid ranks
/// by the objective alone. Before, the stiffest point (kp 1e4, kd 200),
/// the best by objective, was a "violation" of du_max = 10 ranked last.
#[test]
fn a_pd_grid_is_not_judged_by_the_mpc_limits() {
    let tmp = tempfile::tempdir().unwrap();
    std::fs::write(
        tmp.path().join("grid.toml"),
        "[base.controller]\nouter = \"pd\"\n[base.run]\nduration = 3.0\n\
         [base.constraints]\ndu_max = [10.0, 10.0, 10.0, 10.0, 10.0, 10.0]\n\
         [objective]\nmetric = \"rms_error\"\n\
         [[axis]]\nfield = \"pd.kp\"\nvalues = [100.0, 10000.0]\n\
         [[axis]]\nfield = \"pd.kd\"\nvalues = [20.0, 200.0]\n",
    )
    .unwrap();
    let steps = repo("data/steps.csv");
    ok(
        bin(tmp.path())
            .args(["tune", "--grid", "grid.toml", "--ref", &steps, "--out", "t"])
            .args(["--jobs", "1"])
            .output()
            .unwrap(),
        "tune",
    );
    let out = tmp.path().join("t");
    let ranked = ranking(&out);
    assert!(ranked[..3].iter().all(|(_, s, _)| s == "ok"), "{ranked:?}");
    assert_eq!(ranked[0].0, 3, "kp 1e4, kd 200 is the best: {ranked:?}");
    assert_eq!(
        ranked[3].1, "diverged",
        "kp 1e4, kd 20 loses the arm: {ranked:?}"
    );
    // No limit is judged, so no excess is reported (the old reading put the
    // stiff points' Δu against du_max = 10).
    let viol = results_column(&out, "constraint_violation_max");
    assert!(viol.iter().all(|&v| v == 0.0), "{viol:?}");

    // And simulate says which limits it judged: none for PD; u and Δu for
    // the paper's MPC (its output bounds are soft, so not judged).
    let sim = |args: &[&str], dir: &str| {
        ok(
            bin(tmp.path())
                .args(["simulate", "--ref", &steps, "--duration", "1", "--out", dir])
                .args(args)
                .output()
                .unwrap(),
            "simulate",
        );
        let text = std::fs::read_to_string(tmp.path().join(dir).join("summary.json")).unwrap();
        serde_json::from_str::<serde_json::Value>(&text).unwrap()
    };
    let pd = sim(&["--outer", "pd"], "pd");
    assert_eq!(pd["judged_limits"], serde_json::json!([]));
    assert_eq!(pd["constraint_violation_samples"], 0);
    let mpc = sim(&["--config", &repo("experiments/paper.toml")], "mpc");
    assert_eq!(mpc["judged_limits"], serde_json::json!(["u", "du"]));
}

/// Issue 32.5: a PD loop with kp 4e4 at h = 10 ms loses the arm in under a
/// second. `summary.json` says so (`end.status`, the time, the reason and
/// the samples run of those planned), the files are kept, and the exit is 1.
#[test]
fn a_diverged_simulate_says_so_and_exits_non_zero() {
    let tmp = tempfile::tempdir().unwrap();
    std::fs::write(
        tmp.path().join("stiff.toml"),
        "[controller]\nouter = \"pd\"\n[pd]\nkp = [4e4, 4e4, 4e4, 4e4, 4e4, 4e4]\n\
         kd = [20.0, 20.0, 20.0, 20.0, 20.0, 20.0]\n",
    )
    .unwrap();
    let out = bin(tmp.path())
        .args(["simulate", "--ref", &repo("data/steps.csv"), "--config"])
        .args(["stiff.toml", "--out", "run"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("did not complete") && stderr.contains("diverged at t ="));
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
    let dir = tmp.path().join("run");
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    let end = &v["end"];
    assert_eq!(end["status"], "diverged", "{end}");
    let t = end["diverged_at"].as_f64().unwrap();
    assert!(t > 0.0 && t < 10.0, "{end}");
    let samples = end["samples"].as_u64().unwrap();
    assert_eq!(end["samples_planned"], 1001);
    assert!(
        samples < 1001 && samples == (t / 0.01).round() as u64,
        "{end}"
    );
    assert!(!end["reason"].as_str().unwrap().is_empty());
    let rows = std::fs::read_to_string(dir.join("trajectory.csv"))
        .unwrap()
        .lines()
        .count();
    assert_eq!(rows as u64, samples + 1, "header + one row per sample");

    // A completed run says so too.
    let out = bin(tmp.path())
        .args([
            "simulate",
            "--ref",
            &repo("data/steps.csv"),
            "--duration",
            "0.5",
        ])
        .args(["--out", "fine"])
        .output()
        .unwrap();
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(tmp.path().join("fine/summary.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(v["end"]["status"], "completed");
    assert_eq!(v["end"]["samples"], v["end"]["samples_planned"]);
}

/// Issue 32.4: a scenario's per-joint list is checked against the arm it
/// runs on. On the Panda (7 joints), `coulomb_scale` with 7 values runs and
/// with 6 is refused naming the 7 joints; before, the 7 were refused at load
/// against the default PUMA's 6.
#[test]
fn scenarios_are_checked_against_the_arm_they_run_on() {
    let tmp = tempfile::tempdir().unwrap();
    let scen = |name: &str, values: &str| {
        let f = tmp.path().join(format!("{name}.toml"));
        std::fs::write(
            &f,
            format!(
                "[[scenario]]\nname = \"nominal\"\n[[scenario]]\nname = \"{name}\"\n\
                 plant = {{ coulomb = \"tanh\", coulomb_scale = [{values}] }}\n"
            ),
        )
        .unwrap();
        f
    };
    let seven = scen("seven", "0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 1.1");
    let six = scen("six", "0.5, 0.6, 0.7, 0.8, 0.9, 1.0");
    // From the repository: panda.toml's robot.urdf is relative to it.
    let run = |file: &Path, out: &str| {
        bin(Path::new(env!("CARGO_MANIFEST_DIR")))
            .args(["simulate", "--config", &repo("experiments/panda.toml")])
            .args(["--duration", "0.2", "--jobs", "1", "--scenarios"])
            .arg(file)
            .arg("--out")
            .arg(tmp.path().join(out))
            .output()
            .unwrap()
    };
    ok(run(&seven, "seven"), "7 values on the Panda");
    let csv = std::fs::read_to_string(tmp.path().join("seven/scenarios.csv")).unwrap();
    assert_eq!(csv.lines().count(), 3, "{csv}");
    let out = run(&six, "six");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("six") && stderr.contains("coulomb_scale") && stderr.contains('7'),
        "{stderr}"
    );
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
    assert!(!tmp.path().join("six").exists());
}

fn tune_in(dir: &Path, args: &[&str]) -> Output {
    bin(dir)
        .arg("tune")
        .args(args)
        .args(["--jobs", "1"])
        .output()
        .unwrap()
}

/// Issue 31.3: a Panda grid (a relative `robot.urdf`) resumed from another
/// working directory used to fall back to six joints, truncate
/// `results.csv` to its header and call every point invalid. Now the
/// unloadable arm stops the run with one line, and the finished rows stay.
#[test]
fn resuming_where_the_arm_cannot_be_read_keeps_the_results() {
    let tmp = tempfile::tempdir().unwrap();
    let work = tmp.path().join("work");
    std::fs::create_dir_all(work.join("data/robots")).unwrap();
    std::fs::copy(
        repo("data/robots/panda.urdf"),
        work.join("data/robots/panda.urdf"),
    )
    .unwrap();
    std::fs::write(
        work.join("grid.toml"),
        "[base.robot]\nurdf = \"data/robots/panda.urdf\"\ntip = \"panda_hand\"\n\
         [base.run]\nduration = 0.3\n[base.mpc]\np = 20\nm = 2\n\
         [[axis]]\nfield = \"mpc.ywt\"\nvalues = [5.0, 50.0]\n",
    )
    .unwrap();
    let steps = repo("data/panda_steps.csv");
    ok(
        tune_in(
            &work,
            &["--grid", "grid.toml", "--ref", &steps, "--out", "t"],
        ),
        "the first run",
    );
    let results = work.join("t/results.csv");
    let before = std::fs::read(&results).unwrap();
    assert_eq!(String::from_utf8_lossy(&before).lines().count(), 3);
    // Resumed from elsewhere: data/robots/panda.urdf does not resolve there.
    let elsewhere = tmp.path();
    let grid = work.join("grid.toml").display().to_string();
    let out_dir = work.join("t").display().to_string();
    let out = tune_in(
        elsewhere,
        &[
            "--grid", &grid, "--ref", &steps, "--out", &out_dir, "--resume",
        ],
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{stderr}");
    assert!(stderr.contains("panda.urdf"), "{stderr}");
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
    assert_eq!(
        std::fs::read(&results).unwrap(),
        before,
        "results untouched"
    );
    assert!(
        !work.join("t/skipped.csv").exists() || {
            let s = std::fs::read_to_string(work.join("t/skipped.csv")).unwrap();
            s.lines().count() <= 1
        }
    );
}

/// Issue 31.4: with `mpc.ywt = [50, 50, 5]` and point 1's row lost (as a
/// kill leaves it), resume used to say "already done" for it (point 0 has
/// the same key) and never finish. Points are now done by index and key.
/// A resume with another --ref or --shard is refused.
#[test]
fn a_resume_runs_a_repeated_point_and_refuses_other_inputs() {
    let tmp = tempfile::tempdir().unwrap();
    std::fs::write(
        tmp.path().join("grid.toml"),
        "[base.run]\nduration = 0.3\n[base.mpc]\np = 20\nm = 2\n\
         [[axis]]\nfield = \"mpc.ywt\"\nvalues = [50.0, 50, 5.0]\n",
    )
    .unwrap();
    let steps = repo("data/steps.csv");
    let args = ["--grid", "grid.toml", "--ref", steps.as_str(), "--out", "t"];
    ok(tune_in(tmp.path(), &args), "the first run");
    let results = tmp.path().join("t/results.csv");
    let text = std::fs::read_to_string(&results).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 4, "{text}");
    let key = |l: &str| l.split(',').nth(1).unwrap().to_string();
    assert_eq!(key(lines[1]), key(lines[2]), "points 0 and 1 share a key");
    // Lose point 1's row.
    let kept = format!("{}\n{}\n{}\n", lines[0], lines[1], lines[3]);
    std::fs::write(&results, &kept).unwrap();
    let mut resumed = args.to_vec();
    resumed.push("--resume");
    ok(tune_in(tmp.path(), &resumed), "the resume");
    // The resume ran point 1 again (rows in index order; the timing
    // columns measure the machine, so only the rest must agree).
    let deterministic = |text: &str| -> Vec<String> {
        let mut r = csv::Reader::from_reader(text.as_bytes());
        let h = r.headers().unwrap().clone();
        r.records()
            .map(|rec| {
                let rec = rec.unwrap();
                h.iter()
                    .zip(rec.iter())
                    .filter(|(c, _)| !c.contains("_us") && !c.starts_with("deadline"))
                    .map(|(_, v)| v)
                    .collect::<Vec<_>>()
                    .join(",")
            })
            .collect()
    };
    let again = std::fs::read_to_string(&results).unwrap();
    assert_eq!(deterministic(&again), deterministic(&text));
    let text = again;

    // Other inputs are refused, and nothing is changed.
    let other = repo("data/quintic_qz_qn.csv");
    let mut with_other_ref = resumed.clone();
    with_other_ref[3] = other.as_str();
    let out = tune_in(tmp.path(), &with_other_ref);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("inputs.txt") && stderr.contains("--ref"),
        "{stderr}"
    );
    let mut with_shard = resumed.clone();
    with_shard.extend(["--shard", "1/2"]);
    let out = tune_in(tmp.path(), &with_shard);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("shard.txt"), "{stderr}");
    assert_eq!(std::fs::read_to_string(&results).unwrap(), text);
}

/// Issue 32.6 through the CLI: the quintic trajectory with its rate columns
/// renamed is refused with one line naming the first unknown column (it was
/// read as setpoints: q3 at t = 1 s was −0.64 rad instead of −1.57), and
/// `--ref-extra-columns ignore` reads it, as setpoints, on request.
#[test]
fn a_reference_with_unknown_columns_is_refused_unless_asked() {
    let tmp = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(repo("data/quintic_qz_qn.csv")).unwrap();
    let (header, rest) = text.split_once('\n').unwrap();
    let renamed = header
        .split(',')
        .map(|c| match c.strip_prefix("qdd") {
            Some(j) => format!("ddq{j}"),
            None => match c.strip_prefix("qd") {
                Some(j) => format!("dq{j}"),
                None => c.to_string(),
            },
        })
        .collect::<Vec<_>>()
        .join(",");
    std::fs::write(tmp.path().join("renamed.csv"), format!("{renamed}\n{rest}")).unwrap();
    let sim = |extra: &[&str], out: &str| {
        bin(tmp.path())
            .args(["simulate", "--ref", "renamed.csv", "--duration", "0.1"])
            .args(["--out", out])
            .args(extra)
            .output()
            .unwrap()
    };
    let out = sim(&[], "refused");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("renamed.csv:1: column `dq1`: unknown column"),
        "{stderr}"
    );
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
    assert!(!tmp.path().join("refused").exists());
    ok(sim(&["--ref-extra-columns", "ignore"], "ignored"), "ignore");
    let out = sim(&["--ref-extra-columns", "maybe"], "bad");
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("maybe"));
}

/// Issue 32.7: a run's config.toml pins the duration it resolved and now the
/// reference's SHA-256. Replayed after the reference grew a later row, the
/// run warns twice (the file changed; it runs past the pinned duration)
/// rather than stop silently at the old end. A u box without 0 is refused.
#[test]
fn a_replay_warns_when_the_reference_changed_or_outruns_the_duration() {
    let tmp = tempfile::tempdir().unwrap();
    let steps = std::fs::read_to_string(repo("data/steps.csv")).unwrap();
    std::fs::write(tmp.path().join("ref.csv"), &steps).unwrap();
    let first = bin(tmp.path())
        .args(["simulate", "--ref", "ref.csv", "--out", "first"])
        .output()
        .unwrap();
    let first = ok(first, "the first run");
    assert!(
        !String::from_utf8_lossy(&first.stderr).contains("warning"),
        "{}",
        String::from_utf8_lossy(&first.stderr)
    );
    let pinned = std::fs::read_to_string(tmp.path().join("first/config.toml")).unwrap();
    assert!(pinned.contains("sha256"), "{pinned}");
    // The same file again: no warning.
    let again = bin(tmp.path())
        .args([
            "simulate",
            "--config",
            "first/config.toml",
            "--out",
            "again",
        ])
        .output()
        .unwrap();
    assert!(!String::from_utf8_lossy(&ok(again, "replay").stderr).contains("warning"));
    // One more row, later than the pinned duration.
    let last = steps.trim_end().lines().last().unwrap().to_string();
    let (_, pose) = last.split_once(',').unwrap();
    std::fs::write(
        tmp.path().join("ref.csv"),
        format!("{}\n60,{pose}\n", steps.trim_end()),
    )
    .unwrap();
    let out = bin(tmp.path())
        .args([
            "simulate",
            "--config",
            "first/config.toml",
            "--out",
            "grown",
        ])
        .output()
        .unwrap();
    let out = ok(out, "the replay");
    let stderr = String::from_utf8_lossy(&out.stderr);
    let warnings: Vec<&str> = stderr
        .lines()
        .filter(|l| l.starts_with("warning:"))
        .collect();
    assert_eq!(warnings.len(), 2, "{stderr}");
    assert!(
        warnings.iter().any(|w| w.contains("changed since")),
        "{stderr}"
    );
    assert!(warnings.iter().any(|w| w.contains("t = 60 s")), "{stderr}");
    // An explicit --duration is meant: no warning about it.
    let out = bin(tmp.path())
        .args([
            "simulate",
            "--config",
            "first/config.toml",
            "--out",
            "short",
        ])
        .args(["--duration", "1"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&ok(out, "short").stderr).to_string();
    assert!(!stderr.contains("t = 60 s"), "{stderr}");

    std::fs::write(
        tmp.path().join("push.toml"),
        "[constraints]\nu_min = [0.1, -50.0, -50.0, -50.0, -50.0, -50.0]\n",
    )
    .unwrap();
    let out = bin(tmp.path())
        .args(["simulate", "--config", "push.toml", "--out", "push"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("constraints.u_min[1]"), "{stderr}");
}

/// Review of issue 31: a resume whose points now have other keys (here the
/// reference's contents changed under the same name) is refused with
/// nothing changed, rather than appending rows that leave the shard
/// over-full for good; `--ref-extra-columns` is one of the inputs; and
/// shards run on different references do not merge.
#[test]
fn a_resume_or_merge_on_other_inputs_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let steps = std::fs::read_to_string(repo("data/steps.csv")).unwrap();
    std::fs::write(tmp.path().join("ref.csv"), &steps).unwrap();
    std::fs::write(
        tmp.path().join("grid.toml"),
        "[base.run]\nduration = 0.3\n[base.mpc]\np = 20\nm = 2\n\
         [[axis]]\nfield = \"mpc.ywt\"\nvalues = [50.0, 5.0]\n",
    )
    .unwrap();
    let args = ["--grid", "grid.toml", "--ref", "ref.csv", "--out", "t"];
    ok(tune_in(tmp.path(), &args), "the first run");
    let results = tmp.path().join("t/results.csv");
    let text = std::fs::read_to_string(&results).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    std::fs::write(&results, format!("{}\n{}\n", lines[0], lines[1])).unwrap();
    let kept = std::fs::read_to_string(&results).unwrap();
    // The same file name, other contents.
    std::fs::write(tmp.path().join("ref.csv"), steps.replacen("0.5", "0.4", 1)).unwrap();
    let mut resumed = args.to_vec();
    resumed.push("--resume");
    let out = tune_in(tmp.path(), &resumed);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("inputs changed"), "{stderr}");
    assert_eq!(std::fs::read_to_string(&results).unwrap(), kept);
    let mut with_ignore = resumed.clone();
    with_ignore.extend(["--ref-extra-columns", "ignore"]);
    let out = tune_in(tmp.path(), &with_ignore);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("inputs.txt"));

    let steps_path = repo("data/steps.csv");
    let aggressive = repo("data/steps_aggressive.csv");
    for (shard, reference, out) in [("0/2", &steps_path, "s0"), ("1/2", &aggressive, "s1")] {
        let a = [
            "--grid",
            "grid.toml",
            "--ref",
            reference,
            "--shard",
            shard,
            "--out",
            out,
        ];
        ok(tune_in(tmp.path(), &a), "a shard");
    }
    let out = bin(tmp.path())
        .args(["tune", "merge", "s0", "s1", "--out", "m"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("do not merge"), "{stderr}");
}
