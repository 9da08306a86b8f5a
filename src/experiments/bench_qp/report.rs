//! The results of `bench-qp`: one row per (solver, case), as `bench.csv`,
//! `bench.json` and a table for the terminal.

use std::io::Write;

use serde::Serialize;

use super::judge::{
    judge, Judgement, StepQps, DEVIATION_TOLERANCE, OBJECTIVE_TOLERANCE, ROW_TOLERANCE,
};
use super::plan::BenchCase;
use super::replay::{deviation_from_reference, SolverRun};
use crate::experiments::machine::MachineInfo;
use crate::qp::QpStatus;

/// The columns of `bench.csv`, exactly. `verdict` to `row_violation` say
/// how a row was judged: `verdict` (`reference`, `ok`, `wrong`, `failed`,
/// `unchecked` (the reference itself not optimal on some step, so that
/// step's answer is compared with nothing) or `skipped`),
/// `wrong_by` (which check of [`super::judge`] failed: `objective`,
/// `feasibility`, `objective+feasibility`, or empty), `judged_steps` (steps
/// more than [`DEVIATION_TOLERANCE`] from the reference, judged on their
/// QP), `objective_excess` and `row_violation` (the worst of those steps,
/// empty when none was judged). The last three, added after them (the
/// columns are only ever added, never renamed or reordered), are the
/// loop-like worst case `loop_max_us`, the `budget_us` left for the rest
/// of the loop, and `margin_us` = h − budget − loop_max_us; `feasible` is
/// judged on them. `median_us`, `p99_us` and `max_us` are the solver's
/// intrinsic time: each sample's minimum over the timed passes.
///
/// The eight after them split a torque-aware step (empty for the paper's
/// controller, whose formation is timed by `--dense` instead):
/// `formation_median_us` and `formation_max_us` are the QP's formation
/// (M and N along the control horizon, the torque rows and their ω, q and
/// the right-hand side), `solve_median_us` and `solve_max_us` the solver's
/// share (taking the torque rows and solving), both inside the controller's
/// step; `solve_only_median_us`, `solve_only_p99_us`, `solve_only_max_us`
/// are the solve-only replay of the reference's recorded QPs (the sequence
/// `--export` writes, [`super::solve_only`]), and `solve_only_max_dev` its
/// largest |θ − θ_ref| on them. All intrinsic (minimum over the passes).
pub const CSV_COLUMNS: [&str; 31] = [
    "solver",
    "h",
    "p",
    "m",
    "n_var",
    "n_rows",
    "steps",
    "setup_us",
    "median_us",
    "p99_us",
    "max_us",
    "mean_iters",
    "max_dev",
    "feasible",
    "skipped",
    "verdict",
    "wrong_by",
    "judged_steps",
    "objective_excess",
    "row_violation",
    "loop_max_us",
    "budget_us",
    "margin_us",
    "formation_median_us",
    "formation_max_us",
    "solve_median_us",
    "solve_max_us",
    "solve_only_median_us",
    "solve_only_p99_us",
    "solve_only_max_us",
    "solve_only_max_dev",
];

/// One row of the results.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BenchRow {
    /// Solver name.
    pub solver: String,
    /// Sample period [s].
    pub h: f64,
    /// Prediction horizon.
    pub p: usize,
    /// Control horizon.
    pub m: usize,
    /// Decision variables (6m moves, then the slacks).
    pub n_var: usize,
    /// Rows of Ω.
    pub n_rows: usize,
    /// Timed steps.
    pub steps: usize,
    /// One-time set-up [µs].
    pub setup_us: f64,
    /// Median of the intrinsic step times (each sample's minimum over the
    /// timed passes) [µs].
    pub median_us: f64,
    /// 99th percentile of the intrinsic step times [µs].
    pub p99_us: f64,
    /// Worst intrinsic step time [µs].
    pub max_us: f64,
    /// Mean solver iterations per step.
    pub mean_iters: f64,
    /// Largest |θ − θ_ref| over the steps and components (infinite, written
    /// `inf` in the CSV and `null` in the JSON, when a solution is not
    /// finite).
    pub max_dev: f64,
    /// Meets h: the verdict is `ok` or `reference` and the loop-like worst
    /// case fits what the rest of the loop leaves,
    /// `loop_max_us < h − budget_us` (a positive `margin_us`).
    pub feasible: bool,
    /// Why the solver was not run over the whole sequence, or empty.
    pub skipped: String,
    /// `reference`, `ok`, `ok: …` (off the reference, but judged as good a
    /// solution), `wrong: …`, `failed: …` or `skipped`.
    pub verdict: String,
    /// Which check failed on a judged step: `objective`, `feasibility`,
    /// `objective+feasibility`, or empty ([`Judgement::wrong_by`]).
    pub wrong_by: String,
    /// Steps more than [`DEVIATION_TOLERANCE`] from the reference, judged
    /// on their QP.
    pub judged_steps: usize,
    /// The largest relative objective excess over the reference on a
    /// judged step (negative: better; `None`: no step judged).
    pub objective_excess: Option<f64>,
    /// The largest row violation on a judged step (`None`: no step judged).
    pub row_violation: Option<f64>,
    /// Steps whose solve did not end optimal.
    pub non_optimal_steps: usize,
    /// Mean u, Δu and z rows active at the solver's solutions (slack rows
    /// not counted).
    pub mean_active: f64,
    /// Most rows active at one solution.
    pub max_active: usize,
    /// Timed passes over the sequence (a step's time is its minimum).
    pub passes: usize,
    /// The longest single step of any timed pass [µs], interference
    /// included.
    pub max_single_us: f64,
    /// The worst step of the loop-like pass [µs]: one pass, each sample
    /// after other memory is touched and a sleep of h (NaN, `null` in the
    /// JSON, when it did not run: a skipped solver).
    pub loop_max_us: f64,
    /// The time left for the rest of the loop (estimator, computed torque,
    /// I/O) [µs], `--budget-us`.
    pub budget_us: f64,
    /// h − `budget_us` − `loop_max_us` [µs]: negative when it does not fit.
    pub margin_us: f64,
    /// Median formation time inside the controller's step [µs]
    /// (torque-aware rows only; `None` otherwise): M and N along the
    /// control horizon, the torque rows and their ω, q and the right-hand
    /// side ([`crate::control::StepRecord::formation_time`]).
    pub formation_median_us: Option<f64>,
    /// Worst formation time [µs] (see [`Self::formation_median_us`]).
    pub formation_max_us: Option<f64>,
    /// Median solver time inside the controller's step [µs]: the torque
    /// rows taken and the solve (torque-aware rows only).
    pub solve_median_us: Option<f64>,
    /// Worst solver time inside the step [µs].
    pub solve_max_us: Option<f64>,
    /// Median of the solve-only replay of the reference's recorded QPs
    /// [µs] ([`super::solve_only`]; torque-aware rows only): the figure an
    /// external solver on `--export`'s files is compared with.
    pub solve_only_median_us: Option<f64>,
    /// 99th percentile of the solve-only replay [µs].
    pub solve_only_p99_us: Option<f64>,
    /// Worst step of the solve-only replay [µs].
    pub solve_only_max_us: Option<f64>,
    /// Largest |θ − θ_ref| of the solve-only replay over its samples and
    /// components, against the reference's solutions of those QPs
    /// (infinite when a solution is not finite or a solve not optimal).
    pub solve_only_max_dev: Option<f64>,
}

/// (median, p99, max) of durations, in µs.
fn summary(times: &[std::time::Duration]) -> (f64, f64, f64) {
    let mut t: Vec<f64> = times.iter().map(micros).collect();
    t.sort_by(f64::total_cmp);
    (
        quantile(&t, 0.5),
        quantile(&t, 0.99),
        t.last().copied().unwrap_or(f64::NAN),
    )
}

/// A duration in µs, exact for whole nanoseconds (n / 1000 is correctly
/// rounded; seconds · 1e6 is not).
pub fn micros(d: &std::time::Duration) -> f64 {
    d.as_nanos() as f64 / 1e3
}

/// The q-quantile (0 ≤ q ≤ 1) of ascending `sorted` with linear
/// interpolation between order statistics (NumPy's default); NaN if empty.
pub fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let pos = q * (sorted.len() - 1) as f64;
    let lo = pos.floor() as usize;
    let hi = (lo + 1).min(sorted.len() - 1);
    sorted[lo] + (pos - lo as f64) * (sorted[hi] - sorted[lo])
}

impl BenchRow {
    /// The row of `run` on `case`, compared with the reference run (the
    /// reference's own row has `is_reference`); steps off the reference by
    /// more than [`DEVIATION_TOLERANCE`] are judged on their QPs from `qps`.
    /// `budget_us` is left for the rest of the loop.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        case: &BenchCase,
        n_var: usize,
        n_rows: usize,
        run: &SolverRun,
        reference: &SolverRun,
        is_reference: bool,
        qps: &mut dyn StepQps,
        budget_us: f64,
    ) -> BenchRow {
        let (median_us, p99_us, max_us) = summary(&run.step_times);
        let steps = run.step_times.len();
        let non_optimal = not_optimal(&run.status);
        // Steps the reference did not solve: nothing to compare with.
        let unchecked = not_optimal(&reference.status[..steps.min(reference.status.len())]);
        let max_dev = if is_reference {
            0.0
        } else {
            deviation_from_reference(&run.theta, reference, n_var)
        };
        let mut judgement = Judgement::default();
        let verdict = if run.skipped.is_some() {
            "skipped".to_string()
        } else if let Some((k, s)) = non_optimal.first() {
            format!(
                "failed: {} of {steps} steps not optimal (first: step {k}, {s})",
                non_optimal.len()
            )
        } else if is_reference {
            "reference".to_string()
        } else if let Some((k, s)) = unchecked.first() {
            // Never "ok" on steps nothing checked: the deviation and the
            // judge both pass over a step the reference did not solve.
            format!(
                "unchecked: the reference run was not optimal on {} of {steps} steps \
                 (first: step {k}, {s}), which are compared with nothing",
                unchecked.len()
            )
        } else if max_dev.is_nan() || max_dev > DEVIATION_TOLERANCE {
            judgement = judge(run, reference, qps);
            judged_verdict(max_dev, &judgement)
        } else {
            "ok".to_string()
        };
        let correct = matches!(verdict_class(&verdict), "ok" | "reference");
        let loop_max_us = run
            .loop_times
            .iter()
            .map(micros)
            .max_by(f64::total_cmp)
            .unwrap_or(f64::NAN);
        // Both sides in µs: h [s] · 1e6.
        let margin_us = case.h * 1e6 - budget_us - loop_max_us;
        let mean = |v: &[usize]| {
            if v.is_empty() {
                0.0
            } else {
                v.iter().sum::<usize>() as f64 / v.len() as f64
            }
        };
        BenchRow {
            solver: run.name().to_string(),
            h: case.h,
            p: case.p,
            m: case.m,
            n_var,
            n_rows,
            steps,
            setup_us: micros(&run.setup),
            median_us,
            p99_us,
            max_us,
            mean_iters: mean(&run.iterations),
            max_dev,
            // A wrong or failed answer is never in time, however fast; NaN
            // (no loop-like pass) never fits.
            feasible: correct && margin_us > 0.0,
            skipped: run.skipped.clone().unwrap_or_default(),
            verdict,
            wrong_by: judgement.wrong_by().to_string(),
            judged_steps: judgement.judged_steps,
            objective_excess: judgement.objective_excess,
            row_violation: judgement.row_violation,
            non_optimal_steps: non_optimal.len(),
            mean_active: mean(&run.active),
            max_active: run.active.iter().copied().max().unwrap_or(0),
            passes: run.passes,
            max_single_us: micros(&run.max_single),
            loop_max_us,
            budget_us,
            margin_us,
            formation_median_us: None,
            formation_max_us: None,
            solve_median_us: None,
            solve_max_us: None,
            solve_only_median_us: None,
            solve_only_p99_us: None,
            solve_only_max_us: None,
            solve_only_max_dev: None,
        }
    }

    /// The row with a torque-aware step's split (`split`, from the
    /// controller's replay) and the solve-only replay (`solve_only`,
    /// compared with the reference's θ of the same QPs, `reference_theta`,
    /// samples × n_var) filled in; empty ones leave their columns empty.
    pub fn with_split(
        mut self,
        split: Option<&super::torque_replay::StepSplit>,
        solve_only: Option<&super::solve_only::SolveOnlyRun>,
        reference_theta: &[f64],
    ) -> BenchRow {
        if let Some(s) = split.filter(|s| !s.formation.is_empty()) {
            let (fm, _, fx) = summary(&s.formation);
            let (sm, _, sx) = summary(&s.solve);
            self.formation_median_us = Some(fm);
            self.formation_max_us = Some(fx);
            self.solve_median_us = Some(sm);
            self.solve_max_us = Some(sx);
        }
        if let Some(run) = solve_only.filter(|r| !r.times.is_empty()) {
            let (m, p, x) = summary(&run.times);
            self.solve_only_median_us = Some(m);
            self.solve_only_p99_us = Some(p);
            self.solve_only_max_us = Some(x);
            let all_optimal = run.status.iter().all(|&s| s == QpStatus::Optimal);
            let dev = super::replay::max_deviation(&run.theta, reference_theta);
            self.solve_only_max_dev =
                Some(if all_optimal && run.theta.len() == reference_theta.len() {
                    dev
                } else {
                    f64::INFINITY
                });
        }
        self
    }

    /// Whether the solver solved every step and matched the reference
    /// (within [`DEVIATION_TOLERANCE`], or as judged by objective and rows).
    pub fn is_correct(&self) -> bool {
        matches!(self.verdict_class(), "ok" | "reference")
    }

    /// The verdict's first word: `reference`, `ok`, `wrong`, `failed`,
    /// `unchecked` or `skipped` (the CSV's `verdict` column).
    pub fn verdict_class(&self) -> &str {
        verdict_class(&self.verdict)
    }
}

/// The steps (index and status) that are not optimal.
fn not_optimal(status: &[QpStatus]) -> Vec<(usize, QpStatus)> {
    status
        .iter()
        .enumerate()
        .filter(|(_, s)| **s != QpStatus::Optimal)
        .map(|(k, s)| (k, *s))
        .collect()
}

/// A verdict's first word.
fn verdict_class(verdict: &str) -> &str {
    verdict.split(':').next().unwrap_or("")
}

/// The verdict of a run off the reference by `max_dev`, from its
/// judgement.
fn judged_verdict(max_dev: f64, j: &Judgement) -> String {
    let off = format!(
        "max_dev {max_dev:.1e} > {DEVIATION_TOLERANCE:.0e} on {} step(s)",
        j.judged_steps
    );
    let excess = j.objective_excess.unwrap_or(f64::NAN);
    let violation = j.row_violation.unwrap_or(f64::NAN);
    if j.wrong_by().is_empty() {
        return format!(
            "ok: {off}, judged as good: objective {excess:+.1e} relative to the reference's \
             (≤ {OBJECTIVE_TOLERANCE:.0e}), rows held within {violation:.1e} (≤ {ROW_TOLERANCE:.0e})"
        );
    }
    let mut what = Vec::new();
    if j.objective_failures > 0 {
        what.push(format!(
            "objective worse than the reference's by {excess:.1e} relative (> {OBJECTIVE_TOLERANCE:.0e}) on {} step(s)",
            j.objective_failures
        ));
    }
    if j.row_failures > 0 {
        what.push(format!(
            "a row violated by {violation:.1e} (> {ROW_TOLERANCE:.0e}) on {} step(s)",
            j.row_failures
        ));
    }
    format!(
        "wrong: {off}, first failing step {}: {}",
        j.first_failure.unwrap_or(0),
        what.join("; ")
    )
}

/// A number as written to `bench.csv`: the shortest text that reads back
/// to the same f64, in exponent form for very small or large magnitudes.
pub fn csv_number(x: f64) -> String {
    let a = x.abs();
    if x == 0.0 || !x.is_finite() || (1e-4..1e15).contains(&a) {
        format!("{x}")
    } else {
        format!("{x:e}")
    }
}

/// Writes `bench.csv`.
pub fn write_csv<W: Write>(out: W, rows: &[BenchRow]) -> std::io::Result<()> {
    let mut w = csv::Writer::from_writer(out);
    let io = |e: csv::Error| std::io::Error::other(e.to_string());
    w.write_record(CSV_COLUMNS).map_err(io)?;
    for r in rows {
        w.write_record([
            r.solver.clone(),
            csv_number(r.h),
            r.p.to_string(),
            r.m.to_string(),
            r.n_var.to_string(),
            r.n_rows.to_string(),
            r.steps.to_string(),
            csv_number(r.setup_us),
            csv_number(r.median_us),
            csv_number(r.p99_us),
            csv_number(r.max_us),
            csv_number(r.mean_iters),
            csv_number(r.max_dev),
            r.feasible.to_string(),
            r.skipped.clone(),
            r.verdict_class().to_string(),
            r.wrong_by.clone(),
            r.judged_steps.to_string(),
            r.objective_excess.map(csv_number).unwrap_or_default(),
            r.row_violation.map(csv_number).unwrap_or_default(),
            csv_number(r.loop_max_us),
            csv_number(r.budget_us),
            csv_number(r.margin_us),
            r.formation_median_us.map(csv_number).unwrap_or_default(),
            r.formation_max_us.map(csv_number).unwrap_or_default(),
            r.solve_median_us.map(csv_number).unwrap_or_default(),
            r.solve_max_us.map(csv_number).unwrap_or_default(),
            r.solve_only_median_us.map(csv_number).unwrap_or_default(),
            r.solve_only_p99_us.map(csv_number).unwrap_or_default(),
            r.solve_only_max_us.map(csv_number).unwrap_or_default(),
            r.solve_only_max_dev.map(csv_number).unwrap_or_default(),
        ])
        .map_err(io)?;
    }
    w.flush()
}

/// Per case, what the recorded sequence was.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CaseInfo {
    /// Sample period [s].
    pub h: f64,
    /// Prediction horizon.
    pub p: usize,
    /// Control horizon.
    pub m: usize,
    /// The solver that ran the recorded loop.
    pub loop_solver: String,
    /// Samples of the whole closed-loop run.
    pub run_samples: usize,
    /// First replayed sample (index into the run).
    pub first_sample: usize,
    /// Replayed samples.
    pub steps: usize,
    /// Largest |θ_loop − θ_ref| over the replayed samples: how far the
    /// loop's own solutions were from the reference's.
    pub loop_max_dev: f64,
    /// Replayed samples whose QP the loop did not solve optimally.
    pub loop_non_optimal: usize,
    /// Fraction of replayed samples with an active row at the reference
    /// solution.
    pub active_fraction: f64,
    /// Mean and largest number of active rows at the reference solution.
    pub mean_active: f64,
    /// Largest number of active rows at the reference solution.
    pub max_active: usize,
}

/// Everything `bench.json` holds.
#[derive(Clone, Debug, Serialize)]
pub struct BenchReport {
    /// The command line, as typed.
    pub command_line: Vec<String>,
    /// The machine and build.
    pub machine: MachineInfo,
    /// Where the controller's settings came from.
    pub config: String,
    /// The reference trajectory file.
    pub reference_file: String,
    /// The solver every other one is compared with.
    pub reference_solver: String,
    /// [`DEVIATION_TOLERANCE`].
    pub deviation_tolerance: f64,
    /// [`OBJECTIVE_TOLERANCE`]: the judge's relative objective tolerance.
    pub objective_tolerance: f64,
    /// [`ROW_TOLERANCE`]: the judge's row tolerance.
    pub row_tolerance: f64,
    /// Untimed steps before the timed pass.
    pub warmup_steps: usize,
    /// The skip rule's factor on h.
    pub skip_factor: f64,
    /// The cap on replayed samples per case.
    pub max_steps: usize,
    /// Timed passes per solver and case, the same for every solver.
    pub max_passes: usize,
    /// Bytes of other memory touched before each step of the loop-like
    /// pass.
    pub loop_disturb_bytes: usize,
    /// The time left for the rest of the loop [µs] (`--budget-us`).
    pub budget_us: f64,
    /// Wall time of the whole benchmark [s].
    pub wall_time_s: f64,
    /// The recorded sequences.
    pub cases: Vec<CaseInfo>,
    /// The results, one per (solver, case).
    pub rows: Vec<BenchRow>,
}

fn ms(h: f64) -> String {
    let v = h * 1e3;
    if v == v.round() {
        format!("{v:.0}")
    } else {
        format!("{v}")
    }
}

fn us(x: f64) -> String {
    if !x.is_finite() {
        "-".to_string()
    } else if x >= 100.0 {
        format!("{x:.0}")
    } else {
        format!("{x:.1}")
    }
}

fn margin(x: f64) -> String {
    if !x.is_finite() {
        "-".to_string()
    } else {
        format!("{x:.0}")
    }
}

/// What the table's time columns mean, for the lines under it.
pub fn legend(report: &BenchReport) -> String {
    format!(
        "intrinsic: each sample's minimum over {passes} back-to-back passes (hot caches); \
         loop max: the worst sample of one pass, each sample after {mb} MiB of other memory \
         is touched and a sleep of h; meets h: verdict ok and loop max < h − {budget} µs \
         (--budget-us, the rest of the loop); margin = h − {budget} µs − loop max\n",
        passes = report.max_passes,
        mb = report.loop_disturb_bytes >> 20,
        budget = report.budget_us,
    )
}

/// The split of the torque-aware rows, one line each (empty when no row has
/// one): formation and solve inside the controller's step, and the
/// solve-only replay of the recorded QPs.
pub fn split_table(rows: &[BenchRow]) -> String {
    let mut out = String::new();
    let o = |v: Option<f64>| v.map_or_else(|| "-".to_string(), us);
    for r in rows.iter().filter(|r| r.formation_median_us.is_some()) {
        if out.is_empty() {
            out.push_str(
                "split of the torque-aware step (intrinsic, µs: median / max), and the solve-only \
                 replay of the reference's recorded QPs (median / p99 / max, max |θ − θ_ref|):\n",
            );
        }
        out.push_str(&format!(
            "  {} h = {} ms p = {}: formation {} / {}, solve {} / {}; solve-only {} / {} / {}, max_dev {}\n",
            r.solver,
            ms(r.h),
            r.p,
            o(r.formation_median_us),
            o(r.formation_max_us),
            o(r.solve_median_us),
            o(r.solve_max_us),
            o(r.solve_only_median_us),
            o(r.solve_only_p99_us),
            o(r.solve_only_max_us),
            r.solve_only_max_dev
                .map_or_else(|| "-".to_string(), |d| format!("{d:.1e}")),
        ));
    }
    out
}

/// The results as an aligned text table (one line per row).
pub fn table(rows: &[BenchRow]) -> String {
    let header = [
        "solver",
        "h [ms]",
        "p",
        "m",
        "n_var",
        "n_rows",
        "steps",
        "setup [ms]",
        "intrinsic median [µs]",
        "intrinsic p99 [µs]",
        "intrinsic max [µs]",
        "loop max [µs]",
        "margin [µs]",
        "iters",
        "max_dev",
        "meets h",
        "note",
    ];
    let mut lines: Vec<Vec<String>> = vec![header.iter().map(|s| s.to_string()).collect()];
    for r in rows {
        let note = if r.skipped.is_empty() {
            r.verdict.clone()
        } else {
            format!("skipped: {}", r.skipped)
        };
        lines.push(vec![
            r.solver.clone(),
            ms(r.h),
            r.p.to_string(),
            r.m.to_string(),
            r.n_var.to_string(),
            r.n_rows.to_string(),
            r.steps.to_string(),
            format!("{:.2}", r.setup_us / 1e3),
            us(r.median_us),
            us(r.p99_us),
            us(r.max_us),
            us(r.loop_max_us),
            margin(r.margin_us),
            format!("{:.1}", r.mean_iters),
            if r.max_dev.is_finite() {
                format!("{:.1e}", r.max_dev)
            } else {
                "inf".to_string()
            },
            if r.feasible { "yes" } else { "no" }.to_string(),
            note,
        ]);
    }
    let n_cols = header.len();
    let widths: Vec<usize> = (0..n_cols)
        .map(|c| {
            lines
                .iter()
                .map(|l| l[c].chars().count())
                .max()
                .unwrap_or(0)
        })
        .collect();
    let mut out = String::new();
    for l in &lines {
        let mut line = String::new();
        for (c, cell) in l.iter().enumerate() {
            let pad = widths[c] - cell.chars().count();
            // Names and notes left-aligned, numbers right-aligned.
            if c == 0 || c == n_cols - 1 || c == n_cols - 2 {
                line.push_str(cell);
                if c != n_cols - 1 {
                    line.push_str(&" ".repeat(pad));
                }
            } else {
                line.push_str(&" ".repeat(pad));
                line.push_str(cell);
            }
            if c != n_cols - 1 {
                line.push_str("  ");
            }
        }
        out.push_str(line.trim_end());
        out.push('\n');
    }
    out
}
