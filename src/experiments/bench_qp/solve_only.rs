//! The solve-only replay of a torque-aware export: the recorded QPs, one
//! per sample, handed to a solver exactly as an external solver is handed
//! `--export`'s files, and only the solver's work timed.
//!
//! Per sample k the solver is given rows `dynamic_rows` of Ω as recorded
//! (`Omega_torque[k]`, [`QpSolver::update_rows`]), then solves for the
//! recorded q and ω ([`DenseRhs`]), warm-started from the previous sample
//! whenever that one was optimal (as the controller warm-starts); the first
//! sample of every pass starts cold. q, ω and the rows are laid out before
//! the timer starts; the timed interval is the row update and the solve,
//! which is what DAQP's internal solve time plus its own A update cover
//! (the DAQP script in `experiments/daqp_head_to_head.py` times DAQP's
//! solve alone, so the comparison is, if anything, in DAQP's favour).
//!
//! The same number of passes as the controller's replay
//! ([`super::ReplaySettings::max_passes`]), each from a cold start, and a
//! sample's time is its minimum over them (the *intrinsic* time, as every
//! other bench-qp time).

use std::time::{Duration, Instant};

use faer::MatRef;

use super::sequence::RecordedQps;
use crate::qp::{
    build_solver, DenseRhs, QpData, QpError, QpSettings, QpStatus, RowGroup, SolverKind,
};

/// One solver's solve-only replay of a recorded sequence.
#[derive(Clone, Debug, PartialEq)]
pub struct SolveOnlyRun {
    /// The solver.
    pub solver: SolverKind,
    /// Per sample, the intrinsic time of the row update and the solve: the
    /// minimum over [`Self::passes`].
    pub times: Vec<Duration>,
    /// Per sample, the status of the first pass.
    pub status: Vec<QpStatus>,
    /// Per sample, the solver's iterations in the first pass.
    pub iterations: Vec<usize>,
    /// θ of every sample of the first pass (samples × n_var, row-major).
    pub theta: Vec<f64>,
    /// Timed passes.
    pub passes: usize,
}

/// A solver set up on a recorded sequence, stepping through its samples
/// (what [`replay_solve_only`] and the criterion bench `benches/mpc.rs`
/// time).
pub struct SolveOnlyReplay<'a> {
    recorded: &'a RecordedQps,
    solver: Box<dyn crate::qp::QpSolver>,
    theta: Vec<f64>,
    warm: bool,
}

impl<'a> SolveOnlyReplay<'a> {
    /// Sets `kind` up at `settings` on `recorded` (its Ω as of
    /// [`RecordedQps::load_rows`]'s last step, normally the first), with
    /// the controller's row groups `row_groups`.
    pub fn new(
        recorded: &'a RecordedQps,
        row_groups: &[RowGroup],
        kind: SolverKind,
        settings: &QpSettings,
    ) -> Result<Self, QpError> {
        let data = QpData {
            hessian: recorded.hessian.clone(),
            constraints: recorded.constraints.clone(),
            row_groups: row_groups.to_vec(),
        };
        let solver = build_solver(kind, &data, settings)?;
        Ok(SolveOnlyReplay {
            recorded,
            solver,
            theta: vec![0.0; recorded.n_var()],
            warm: false,
        })
    }

    /// The next solve starts cold (the first sample of a pass).
    pub fn reset(&mut self) {
        self.warm = false;
    }

    /// Number of recorded samples.
    pub fn steps(&self) -> usize {
        self.recorded.steps()
    }

    /// Sample `k`'s rows and solve, warm-started after an optimal solve:
    /// its status, iterations and the time of the row update and the solve.
    pub fn step(&mut self, k: usize) -> Result<(QpStatus, usize, Duration), QpError> {
        let rec = self.recorded;
        let (n, d, n_rows) = (rec.n_var(), rec.dynamic_rows.len(), rec.n_rows());
        let rows = MatRef::from_row_major_slice(&rec.rows[k * d * n..(k + 1) * d * n], d, n);
        let q = &rec.q[k * n..(k + 1) * n];
        let rhs = DenseRhs(&rec.omega[k * n_rows..(k + 1) * n_rows]);
        let t = Instant::now();
        if d > 0 {
            self.solver.update_rows(rec.dynamic_rows.start, rows)?;
        }
        let info = self.solver.solve(q, &rhs, self.warm, &mut self.theta);
        let dt = t.elapsed();
        self.warm = info.status == QpStatus::Optimal;
        Ok((info.status, info.iterations, dt))
    }

    /// θ of the last step.
    pub fn solution(&self) -> &[f64] {
        &self.theta
    }
}

/// Replays every sample of `recorded` through `kind` (module doc):
/// `passes` (at least one) timed passes from a cold start each.
pub fn replay_solve_only(
    recorded: &RecordedQps,
    row_groups: &[RowGroup],
    kind: SolverKind,
    settings: &QpSettings,
    passes: usize,
) -> Result<SolveOnlyRun, QpError> {
    let mut replay = SolveOnlyReplay::new(recorded, row_groups, kind, settings)?;
    let steps = replay.steps();
    let mut run = SolveOnlyRun {
        solver: kind,
        times: Vec::with_capacity(steps),
        status: Vec::with_capacity(steps),
        iterations: Vec::with_capacity(steps),
        theta: Vec::with_capacity(steps * recorded.n_var()),
        passes: 0,
    };
    for pass in 0..passes.max(1) {
        replay.reset();
        for k in 0..steps {
            let (status, iterations, dt) = replay.step(k)?;
            if pass == 0 {
                run.times.push(dt);
                run.status.push(status);
                run.iterations.push(iterations);
                run.theta.extend_from_slice(replay.solution());
            } else {
                run.times[k] = run.times[k].min(dt);
            }
        }
        run.passes += 1;
    }
    Ok(run)
}
