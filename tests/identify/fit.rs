//! Identification from run directories: `trajectory.csv` files as
//! `simulate` writes them, of the perturbed PUMA through the lab's sensors.

use std::io::Write;
use std::path::Path;

use puma_mpc::identify::{
    fit, read_run, report_json, write_parameters_csv, FitOptions, FrictionTerms, IdentifyError,
    Regressor,
};
use puma_mpc::io::run_files::trajectory_columns;

use super::arms::puma_dh;
use super::estimate::{measured, perturbed, record, trajectory};

/// Writes `dir/trajectory.csv` with every column `simulate` writes: the
/// measured q, the applied τ, q_ref = q and zeros elsewhere.
fn write_run(dir: &Path, q: &[f64], tau: &[f64], rate: f64) {
    std::fs::create_dir_all(dir).unwrap();
    let mut f = std::io::BufWriter::new(std::fs::File::create(dir.join("trajectory.csv")).unwrap());
    writeln!(f, "{}", trajectory_columns(6).join(",")).unwrap();
    for (k, (qs, ts)) in q.chunks_exact(6).zip(tau.chunks_exact(6)).enumerate() {
        write!(f, "{}", k as f64 / rate).unwrap();
        for block in [qs, qs, &[0.0; 6], &[0.0; 6], ts] {
            for v in block {
                write!(f, ",{v}").unwrap();
            }
        }
        writeln!(f, ",0,0,0,none").unwrap();
    }
}

fn runs(tmp: &Path) -> (std::path::PathBuf, std::path::PathBuf) {
    let nominal = puma_dh();
    let reg = Regressor::new(&nominal, FrictionTerms::default());
    let plant = perturbed(&nominal, &reg);
    let rate = 1000.0;
    let [q, _, _, tau] = record(&plant, &trajectory(1), rate, 20.0);
    let a = tmp.join("excite");
    write_run(&a, &measured(&q, 3), &tau, rate);
    let [q, _, _, tau] = record(&plant, &trajectory(2), rate, 10.0);
    let b = tmp.join("validate");
    write_run(&b, &measured(&q, 4), &tau, rate);
    (a, b)
}

/// A fit of one run, validated on another: within 3 % of each joint's RMS
/// torque, and its parameters.csv and report.json say the same numbers.
#[test]
fn fit_of_run_directories_predicts_the_validation_run() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b) = runs(tmp.path());
    let chain = puma_dh();
    let train = [read_run(&a, 6).unwrap()];
    let val = [read_run(&b, 6).unwrap()];
    assert!((train[0].rate - 1000.0).abs() < 1e-6);
    let f = fit(&chain, &train, &val, &FitOptions::default()).unwrap();
    let v = f.validation.as_ref().unwrap();
    for j in 0..6 {
        assert!(
            v.rms_error[j] <= 0.03 * v.rms_torque[j],
            "joint {}: {} of {}",
            j + 1,
            v.rms_error[j],
            v.rms_torque[j]
        );
    }
    let csv = tmp.path().join("parameters.csv");
    write_parameters_csv(&csv, &f).unwrap();
    let text = std::fs::read_to_string(&csv).unwrap();
    assert_eq!(text.lines().count(), 1 + f.base.rank());
    assert!(text.starts_with("name,estimate,sigma,sigma_percent,nominal\n"));
    let report = report_json(&f, &train, &val);
    assert_eq!(report["rank"], f.base.rank());
    assert!(report["condition_number"].as_f64().unwrap() >= 1.0);
    let rel = report["validation"]["relative_error"].as_array().unwrap();
    assert!(rel.iter().all(|x| x.as_f64().unwrap() <= 0.03));
}

/// Bad runs get one line naming the file: no torques, another arm's run, a
/// NaN, a late sample, too little excitation.
#[test]
fn bad_runs_are_refused_in_one_line() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("no-tau");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(
        dir.join("trajectory.csv"),
        "t,q1,q2,q3,q4,q5,q6\n0,0,0,0,0,0,0\n",
    )
    .unwrap();
    let msg = read_run(&dir, 6).unwrap_err().to_string();
    assert!(
        msg.contains("no applied torques") && msg.contains("trajectory.csv"),
        "{msg}"
    );

    let dir = tmp.path().join("seven");
    std::fs::create_dir_all(&dir).unwrap();
    let mut text = trajectory_columns(7).join(",") + "\n";
    for k in 0..10 {
        text += &format!("{k}");
        for _ in 0..35 {
            text += ",0";
        }
        text += ",0,0,0,none\n";
    }
    std::fs::write(dir.join("trajectory.csv"), text).unwrap();
    let msg = read_run(&dir, 6).unwrap_err().to_string();
    assert!(
        msg.contains("an arm of 7 joints, but the arm identified has 6"),
        "{msg}"
    );

    let dir = tmp.path().join("nan");
    let mut text = trajectory_columns(6).join(",") + "\n";
    for k in 0..10 {
        let tau3 = if k == 4 { "NaN" } else { "1" };
        text += &format!(
            "{k},0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,1,1,{tau3},1,1,1,0,0,0,none\n"
        );
    }
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("trajectory.csv"), text).unwrap();
    let msg = read_run(&dir, 6).unwrap_err().to_string();
    assert!(
        msg.ends_with("trajectory.csv:6: column `tau3`: not a finite number"),
        "{msg}"
    );

    // One late sample: the line of that sample is named, not the first
    // (whose step is right), and the step the run otherwise keeps is said.
    let dir = tmp.path().join("gap");
    let mut text = trajectory_columns(6).join(",") + "\n";
    for k in 0..10 {
        let t = k as f64 * 1e-3 + if k >= 7 { 5e-4 } else { 0.0 };
        text += &format!(
            "{t},0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,1,1,1,1,1,1,0,0,0,none\n"
        );
    }
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("trajectory.csv"), text).unwrap();
    let msg = read_run(&dir, 6).unwrap_err().to_string();
    assert!(
        msg.contains("trajectory.csv:9: column `t`: not uniformly sampled")
            && msg.contains("(step 0.00149999"),
        "{msg}"
    );

    // A run-hw run that lost States: trajectory.csv's t is even (a lost
    // State is not a sample), timing.csv's seq shows the gap.
    let dir = tmp.path().join("lost");
    let n = 10;
    write_run(&dir, &vec![0.0; 6 * n], &vec![1.0; 6 * n], 1000.0);
    let mut timing = puma_mpc::hw::timing::TIMING_COLUMNS.join(",") + "\n";
    for k in 0..n {
        let seq = k + 2 + usize::from(k >= 6);
        timing += &format!("{seq},{},0,1,0,900,0,1,1,1\n", seq as f64 * 1e-3);
    }
    std::fs::write(dir.join("timing.csv"), timing).unwrap();
    let msg = read_run(&dir, 6).unwrap_err().to_string();
    assert!(
        msg.contains("timing.csv:8: seq 9 follows 7") && msg.contains("lost"),
        "{msg}"
    );
    // A timing.csv cut short cannot vouch for the rows it lacks.
    let timing = std::fs::read_to_string(dir.join("timing.csv")).unwrap();
    let short: Vec<&str> = timing.lines().take(5).collect();
    std::fs::write(dir.join("timing.csv"), short.join("\n") + "\n").unwrap();
    let msg = read_run(&dir, 6).unwrap_err().to_string();
    assert!(
        msg.contains("4 rows for trajectory.csv's 10: truncated"),
        "{msg}"
    );

    // A run standing still (holding QZ's gravity torque) excites nothing
    // but the gravity parameters.
    let dir = tmp.path().join("still");
    let n = 6000;
    write_run(&dir, &vec![0.0; 6 * n], &vec![1.0; 6 * n], 1000.0);
    let run = read_run(&dir, 6).unwrap();
    let err = fit(&puma_dh(), &[run], &[], &FitOptions::default()).unwrap_err();
    assert!(matches!(err, IdentifyError::Unexcited { .. }), "{err}");
    assert!(!err.to_string().contains('\n'));
}

/// A run whose robot measured its joint torques (a Franka's `tau_J`
/// columns) is identified from those, not from the controller's τ, which
/// the robot's rate limiter and clamp may have changed.
#[test]
fn measured_joint_torques_are_fitted_where_the_run_has_them() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("franka");
    std::fs::create_dir_all(&dir).unwrap();
    let mut cols = trajectory_columns(6);
    cols.extend(puma_mpc::io::run_files::measured_torque_columns(6));
    let mut text = cols.join(",") + "\n";
    for k in 0..10 {
        text += &format!("{}", k as f64 * 1e-3);
        text += &",0".repeat(24);
        text += &(1..=6).map(|j| format!(",{j}")).collect::<String>();
        text += ",0,0,0,none";
        text += &(1..=6)
            .map(|j| format!(",{}", 10 * j + k))
            .collect::<String>();
        text += "\n";
    }
    std::fs::write(dir.join("trajectory.csv"), text).unwrap();
    let run = read_run(&dir, 6).unwrap();
    assert_eq!(run.torque, "tau_J");
    assert_eq!(&run.tau[..6], &[10.0, 20.0, 30.0, 40.0, 50.0, 60.0]);
    assert_eq!(run.tau[6 * 9 + 5], 69.0);
}
