//! The unit tests of `puma_mpc::experiments::bench_qp::report`, moved out of
//! `src/experiments/bench_qp/report.rs` so that `cargo test` compiles the library once.

use faer::Mat;
use puma_mpc::experiments::bench_qp::judge::DEVIATION_TOLERANCE;
use puma_mpc::experiments::bench_qp::plan::BenchCase;
use puma_mpc::experiments::bench_qp::replay::SolverRun;
use puma_mpc::experiments::bench_qp::report::*;
use puma_mpc::experiments::bench_qp::sequence::RecordedQps;
use puma_mpc::qp::QpStatus;
use puma_mpc::qp::SolverKind;
use std::time::Duration;

fn run(times_us: &[u64], status: Vec<QpStatus>, theta: Vec<f64>) -> SolverRun {
    SolverRun {
        solver: SolverKind::ActiveSet,
        dense: false,
        setup: Duration::from_micros(5),
        step_times: times_us.iter().map(|&t| Duration::from_micros(t)).collect(),
        iterations: vec![1; times_us.len()],
        active: vec![0; times_us.len()],
        status,
        theta,
        passes: 1,
        max_single: Duration::from_micros(times_us.iter().copied().max().unwrap_or(0)),
        loop_times: times_us.iter().map(|&t| Duration::from_micros(t)).collect(),
        skipped: None,
        recorded: None,
    }
}

/// `steps` copies of min ½(θ₀² + θ₁²) − θ₀ s.t. θ₀ ≤ 0.5 (optimum
/// (0.5, 0), objective −0.375).
fn qps(steps: usize) -> RecordedQps {
    let mut qps = RecordedQps::new(
        Mat::from_fn(2, 2, |r, c| if r == c { 1.0 } else { 0.0 }),
        Mat::from_fn(1, 2, |_, c| if c == 0 { 1.0 } else { 0.0 }),
        0..0,
    );
    for _ in 0..steps {
        qps.push(
            Mat::<f64>::zeros(0, 2).as_ref(),
            &[-1.0, 0.0],
            &[0.5],
            &[],
            &[],
        );
    }
    qps
}

/// The row of a solver whose θ is `theta` at both of two steps, against
/// a reference at `reference` on [`qps`], and the last five fields of
/// its CSV line (how it was judged).
fn judged_row(theta: [f64; 2], reference: [f64; 2]) -> (BenchRow, Vec<String>) {
    let case = BenchCase {
        h: 0.01,
        p: 1500,
        m: 2,
    };
    let twice = |v: [f64; 2]| [v, v].concat();
    let ok = vec![QpStatus::Optimal; 2];
    let run_ = run(&[1, 1], ok.clone(), twice(theta));
    let reference = run(&[1, 1], ok, twice(reference));
    let row = BenchRow::new(&case, 2, 1, &run_, &reference, false, &mut qps(2), 0.0);
    let mut csv = Vec::new();
    write_csv(&mut csv, std::slice::from_ref(&row)).unwrap();
    let mut reader = csv::Reader::from_reader(csv.as_slice());
    assert_eq!(reader.headers().unwrap(), CSV_COLUMNS.as_slice());
    let record = reader.records().next().unwrap().unwrap();
    let judged = record.iter().skip(15).map(String::from).collect();
    (row, judged)
}

#[test]
fn a_solver_off_the_reference_but_better_and_feasible_is_not_wrong() {
    // The reference 1e-4 short of the optimum (as an interior-point
    // method may be along a flat direction), the solver at it.
    let (row, csv) = judged_row([0.5, 0.0], [0.4999, 0.0]);
    assert!(row.max_dev > DEVIATION_TOLERANCE);
    assert!(
        row.verdict.starts_with("ok: max_dev 1.0e-4"),
        "{}",
        row.verdict
    );
    assert!(row.is_correct());
    assert_eq!((row.verdict_class(), row.wrong_by.as_str()), ("ok", ""));
    assert_eq!(row.judged_steps, 2);
    assert!(row.objective_excess.unwrap() < 0.0);
    assert_eq!(row.row_violation, Some(0.0));
    assert_eq!(csv[..3], ["ok", "", "2"]);
    // ½(0.5001² − 0.5²) = 5.0005e-5 better, on a scale of 1.
    let excess: f64 = csv[3].parse().unwrap();
    assert!((excess + 5.0005e-5).abs() < 1e-12, "{excess}");
    assert_eq!(csv[4], "0");
}

#[test]
fn a_solver_off_the_reference_that_breaks_a_row_is_wrong_by_feasibility() {
    // Lower objective than the reference's, but θ₀ ≤ 0.5 broken by 2e-6.
    let (row, csv) = judged_row([0.5 + 2e-6, 0.0], [0.5, 0.0]);
    assert!(row.verdict.starts_with("wrong: "), "{}", row.verdict);
    assert!(
        row.verdict.contains("a row violated by 2.0e-6"),
        "{}",
        row.verdict
    );
    assert!(!row.verdict.contains("objective worse"), "{}", row.verdict);
    assert!(!row.is_correct());
    assert_eq!(row.wrong_by, "feasibility");
    assert_eq!(csv[..3], ["wrong", "feasibility", "2"]);
    let violation: f64 = csv[4].parse().unwrap();
    assert!((violation - 2e-6).abs() < 1e-15, "{violation}");
}

#[test]
fn a_solver_off_the_reference_with_a_worse_objective_is_wrong_by_objective() {
    // Feasible, but θ₁ = 1e-3 costs ½·1e-6 more than the optimum.
    let (row, csv) = judged_row([0.5, 1e-3], [0.5, 0.0]);
    assert!(
        row.verdict
            .contains("objective worse than the reference's by 5.0e-7"),
        "{}",
        row.verdict
    );
    assert!(!row.is_correct());
    assert_eq!(row.wrong_by, "objective");
    assert_eq!(csv[..3], ["wrong", "objective", "2"]);
    // Both at once: θ₀ gains 1e-6, θ₁ = 2e-3 costs 2e-6.
    let (row, _) = judged_row([0.5 + 2e-6, 2e-3], [0.5, 0.0]);
    assert_eq!(row.wrong_by, "objective+feasibility");
}

#[test]
fn quantiles_interpolate_like_numpy() {
    let v = [1.0, 2.0, 3.0, 4.0];
    assert_eq!(quantile(&v, 0.5), 2.5);
    assert_eq!(quantile(&v, 1.0), 4.0);
    assert_eq!(quantile(&v, 0.0), 1.0);
    // numpy.percentile([1, 2, 3, 4], 99) = 3.97
    assert!((quantile(&v, 0.99) - 3.97).abs() < 1e-12);
    assert!(quantile(&[], 0.5).is_nan());
}

#[test]
fn feasibility_compares_microseconds_with_the_period_in_seconds() {
    let case = BenchCase {
        h: 0.001,
        p: 10,
        m: 2,
    };
    let ok = run(&[10, 999], vec![QpStatus::Optimal; 2], vec![0.0; 4]);
    let reference = run(&[1, 1], vec![QpStatus::Optimal; 2], vec![0.0; 4]);
    let row = BenchRow::new(&case, 2, 1, &ok, &reference, false, &mut qps(2), 0.0);
    assert_eq!(row.max_us, 999.0);
    assert!(row.feasible);
    assert_eq!(row.verdict, "ok");
    let late = run(&[10, 1000], vec![QpStatus::Optimal; 2], vec![0.0; 4]);
    assert!(!BenchRow::new(&case, 2, 1, &late, &reference, false, &mut qps(2), 0.0).feasible);
}

#[test]
fn meets_h_is_judged_on_the_loop_like_worst_case_less_the_budget() {
    let case = BenchCase {
        h: 0.001,
        p: 10,
        m: 2,
    };
    let reference = run(&[1, 1], vec![QpStatus::Optimal; 2], vec![0.0; 4]);
    // Intrinsic 10 µs, but 950 µs once in the loop-like pass.
    let mut cold = run(&[10, 10], vec![QpStatus::Optimal; 2], vec![0.0; 4]);
    cold.loop_times = vec![Duration::from_micros(20), Duration::from_micros(950)];
    let row = BenchRow::new(&case, 2, 1, &cold, &reference, false, &mut qps(2), 0.0);
    assert_eq!((row.max_us, row.loop_max_us), (10.0, 950.0));
    assert!(row.feasible);
    assert_eq!(row.margin_us, 50.0);
    // With 100 µs for the rest of the loop it does not fit.
    let row = BenchRow::new(&case, 2, 1, &cold, &reference, false, &mut qps(2), 100.0);
    assert!(!row.feasible);
    assert_eq!((row.budget_us, row.margin_us), (100.0, -50.0));
    // The CSV carries them after the existing columns.
    let mut csv = Vec::new();
    write_csv(&mut csv, std::slice::from_ref(&row)).unwrap();
    let text = String::from_utf8(csv).unwrap();
    let mut lines = text.lines();
    assert!(lines
        .next()
        .unwrap()
        .contains(",row_violation,loop_max_us,budget_us,margin_us,formation_median_us,"));
    assert!(
        lines.next().unwrap().ends_with(",950,100,-50,,,,,,,,"),
        "{text}"
    );
    // No loop-like pass (a skipped solver): never meets h.
    cold.loop_times.clear();
    let row = BenchRow::new(&case, 2, 1, &cold, &reference, false, &mut qps(2), 0.0);
    assert!(row.loop_max_us.is_nan() && !row.feasible);
    let table = table(std::slice::from_ref(&row));
    for column in [
        "intrinsic max [µs]",
        "loop max [µs]",
        "margin [µs]",
        "meets h",
    ] {
        assert!(table.contains(column), "{table}");
    }
}

#[test]
fn deviating_and_failing_solvers_are_never_just_fast() {
    let case = BenchCase {
        h: 0.01,
        p: 10,
        m: 2,
    };
    let reference = run(
        &[1, 1],
        vec![QpStatus::Optimal; 2],
        vec![0.5, 0.0, 0.5, 0.0],
    );
    let wrong = run(
        &[1, 1],
        vec![QpStatus::Optimal; 2],
        vec![0.5, 0.0, 0.5 + 2e-6, 0.0],
    );
    let row = BenchRow::new(&case, 2, 1, &wrong, &reference, false, &mut qps(2), 0.0);
    assert!(row.verdict.starts_with("wrong"), "{}", row.verdict);
    assert!(!row.is_correct());
    // 1 µs against 10 ms, but a wrong answer never meets h.
    assert!(!row.feasible, "a wrong solver meets h");
    let failed = run(
        &[1, 1],
        vec![QpStatus::Optimal, QpStatus::IterationLimit],
        vec![0.5, 0.0, f64::NAN, 0.0],
    );
    let row = BenchRow::new(&case, 2, 1, &failed, &reference, false, &mut qps(2), 0.0);
    assert!(row.verdict.starts_with("failed: 1 of 2"), "{}", row.verdict);
    assert_eq!(row.max_dev, f64::INFINITY);
    assert!(!row.feasible, "a failed solver meets h");
    let mut csv = Vec::new();
    write_csv(&mut csv, &[row]).unwrap();
    let text = String::from_utf8(csv).unwrap();
    assert_eq!(text.lines().next().unwrap(), CSV_COLUMNS.join(","));
    assert!(text.lines().nth(1).unwrap().contains(",inf,"), "{text}");
}

#[test]
fn csv_numbers_read_back_exactly() {
    for x in [0.01, 0.001, 3.2e-10, 12.345, 1e20, 0.0, 123456.789] {
        assert_eq!(csv_number(x).parse::<f64>().unwrap(), x);
    }
}
