//! Replaying a recorded QP sequence through one solver, timed.
//!
//! [`ReplayController`] is the predictive controller's step without its
//! state estimator: from the recorded x̂(k|k), u(k−1) and preview it forms
//! q = −ϑ and ω exactly as [`crate::control::MpcController`] does (the same
//! [`CondensedPrediction`] and [`MpcConstraints`] code), solves warm-started
//! as the real loop does (warm after an optimal solve, cold after a failure)
//! and forms u(k) = u(k−1) + Δû(k|k). That whole step is what is timed.
//!
//! What that step includes for the active-set solver: it never forms the
//! whole ω. q is formed (6m entries), and ω's rows are evaluated lazily,
//! only those the solver asks for: the u and Δu rows directly, the 2·6p
//! output rows through the closed-form and quadratic-tail searches of
//! [`MpcConstraints`]'s right-hand side, which find the most violated row
//! of a joint's sequence without scanning it. An external solver timed on
//! `--export`'s dense (P, Ω, q, ω) gets the whole ω formed for it and
//! scans Ω. [`ReplayController::new_dense`] is that comparison: the same
//! active-set solver on the dense QP (Ω as one group of rows, ω given as a
//! vector), with q and the whole ω formed before the timer starts
//! ([`ReplayController::prepare`]), so that its time is the solve alone, as
//! an external solver's on the export would be.

use std::time::{Duration, Instant};

use super::sequence::RecordedQps;
use super::sequence::{QpSample, QpSequence};
use crate::control::discretise::tracking_error_model;
use crate::control::{
    AugmentedModel, CondensedPrediction, ConstraintBlock, MpcConstraints, MpcError, MpcSettings,
};
use crate::qp::{
    build_solver, ClarabelSettings, ClarabelSolver, ConstraintRhs, DenseRhs, QpData, QpError,
    QpSolver, QpStatus, SolverKind,
};
use crate::robot::JointVector;

/// The per-sample QP data of a tuning: q and ω from a recorded sample,
/// formed exactly as [`crate::control::MpcController`] forms them.
pub struct QpFormer {
    prediction: CondensedPrediction,
    constraints: MpcConstraints,
    vartheta: Vec<f64>,
}

impl QpFormer {
    /// Builds the model, Ψ/Θ/H and Ω/P of `settings`.
    pub fn new(settings: &MpcSettings) -> Result<Self, MpcError> {
        let t = &settings.tuning;
        t.validate()?;
        let model = AugmentedModel::from_discrete(&tracking_error_model(t.h, t.ywt.len())?);
        let prediction = CondensedPrediction::new(&model, t.p, t.m, &t.ywt, &t.uwt)?;
        let constraints = MpcConstraints::new(&prediction, &settings.constraints)?;
        Ok(QpFormer {
            vartheta: vec![0.0; constraints.n_moves()],
            prediction,
            constraints,
        })
    }

    /// The constraints (Ω, P, row layout).
    pub fn constraints(&self) -> &MpcConstraints {
        &self.constraints
    }

    /// The condensed prediction (Ψ, Θ, H).
    pub fn prediction(&self) -> &CondensedPrediction {
        &self.prediction
    }

    /// Writes the move part of q = −ϑ into `q[..6m]`; the slack part is left
    /// alone (it is constant). Allocation-free.
    pub fn linear_term_into(&mut self, s: &QpSample, q: &mut [f64]) {
        self.prediction
            .vartheta_into(&s.x, &s.preview.as_preview(), &mut self.vartheta);
        for (q, v) in q.iter_mut().zip(&self.vartheta) {
            *q = -v;
        }
    }

    /// Writes the whole q (length n_var) and ω (length n_rows) of a sample.
    pub fn form(&mut self, s: &QpSample, q: &mut [f64], omega: &mut [f64]) {
        self.constraints.fill_slack_linear_term(q);
        self.linear_term_into(s, q);
        self.constraints.rhs(&s.x, &s.u_prev).fill(omega);
    }
}

/// The controller step of one solver on recorded states.
pub struct ReplayController {
    former: QpFormer,
    solver: Box<dyn QpSolver>,
    q: Vec<f64>,
    theta: Vec<f64>,
    solved_before: bool,
    /// The dense replay's whole ω, formed by [`Self::prepare`]; `None` for
    /// the structured step.
    dense_omega: Option<Vec<f64>>,
}

/// What one replayed step gave.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReplayStep {
    /// u(k).
    pub u: JointVector,
    /// The solver's status (`numerical` for an "optimal" non-finite move).
    pub status: QpStatus,
    /// Its iterations.
    pub iterations: usize,
    /// Rows active at its solution, as the solver counts them.
    pub n_active: usize,
}

impl ReplayController {
    /// Builds what [`crate::control::MpcController::new`] builds for the
    /// QP (model, Ψ/Θ/H, Ω/P, the solver's set-up) with solver `kind`.
    pub fn new(settings: &MpcSettings, kind: SolverKind) -> Result<Self, MpcError> {
        Self::with_solver(settings, |data| build_solver(kind, data, &settings.qp))
    }

    /// As [`Self::new`] with the solver made by `build` from the QP data.
    pub fn with_solver(
        settings: &MpcSettings,
        build: impl FnOnce(&QpData) -> Result<Box<dyn QpSolver>, QpError>,
    ) -> Result<Self, MpcError> {
        let former = QpFormer::new(settings)?;
        let solver = build(former.constraints.qp_data())?;
        let n_var = former.constraints.n_var();
        let mut q = vec![0.0; n_var];
        former.constraints.fill_slack_linear_term(&mut q);
        Ok(ReplayController {
            former,
            solver,
            q,
            theta: vec![0.0; n_var],
            solved_before: false,
            dense_omega: None,
        })
    }

    /// The active-set solver (at the configured settings) on the dense QP
    /// of `--export`: P and Ω as exported, Ω one group of rows (no
    /// structure), ω a plain vector formed whole by [`Self::prepare`]
    /// before each [`Self::step`].
    pub fn new_dense(settings: &MpcSettings) -> Result<Self, MpcError> {
        let mut ctl = Self::with_solver(settings, |data| {
            let dense = QpData {
                hessian: data.hessian.clone(),
                constraints: data.constraints.clone(),
                row_groups: Vec::new(),
            };
            build_solver(SolverKind::ActiveSet, &dense, &settings.qp)
        })?;
        ctl.dense_omega = Some(vec![0.0; ctl.former.constraints.n_rows()]);
        Ok(ctl)
    }

    /// Whether this is the dense replay ([`Self::new_dense`]).
    pub fn is_dense(&self) -> bool {
        self.dense_omega.is_some()
    }

    /// Untimed work before a step: for the dense replay, forms q and the
    /// whole ω of `s` (what an external solver is handed); nothing for the
    /// structured step, which forms q and evaluates ω's rows in its timed
    /// step.
    pub fn prepare(&mut self, s: &QpSample) {
        if let Some(omega) = &mut self.dense_omega {
            self.former.form(s, &mut self.q, omega);
        }
    }

    /// The next step starts cold, as after construction.
    pub fn reset(&mut self) {
        self.solved_before = false;
    }

    /// The constraints (Ω, P, row layout).
    pub fn constraints(&self) -> &MpcConstraints {
        &self.former.constraints
    }

    /// The solution θ of the last step.
    pub fn solution(&self) -> &[f64] {
        &self.theta
    }

    /// The solver (its active rows and multipliers at the last solution).
    pub fn solver(&self) -> &dyn QpSolver {
        self.solver.as_ref()
    }

    /// Rows of u, Δu and z bounds active at the last solution (the slack
    /// rows −s ≤ 0, active whenever a slack is unused, are not counted).
    pub fn active_bound_rows(&self) -> usize {
        let cons = &self.former.constraints;
        self.solver
            .active_rows()
            .iter()
            .filter(|&&r| cons.block_of(r) != ConstraintBlock::Slack)
            .count()
    }

    /// The linear term q of the last step.
    pub fn linear_term(&self) -> &[f64] {
        &self.q
    }

    /// One controller step on a recorded sample: q, ω, the solve
    /// (warm-started after an optimal one), u(k). Allocation-free (the
    /// solver aside).
    /// The dense replay ([`Self::new_dense`]) solves the q and ω of the
    /// last [`Self::prepare`] instead.
    pub fn step(&mut self, s: &QpSample) -> ReplayStep {
        let info = if let Some(omega) = &self.dense_omega {
            self.solver.solve(
                &self.q,
                &DenseRhs(omega),
                self.solved_before,
                &mut self.theta,
            )
        } else {
            self.former.linear_term_into(s, &mut self.q);
            let rhs = self.former.constraints.rhs(&s.x, &s.u_prev);
            self.solver
                .solve(&self.q, &rhs, self.solved_before, &mut self.theta)
        };
        let nu = self.former.constraints.n_moves();
        let optimal =
            info.status == QpStatus::Optimal && self.theta[..nu].iter().all(|v| v.is_finite());
        self.solved_before = optimal;
        let u = JointVector::from_fn(s.u_prev.len(), |j| s.u_prev[j] + self.theta[j]);
        ReplayStep {
            u,
            status: if optimal || info.status != QpStatus::Optimal {
                info.status
            } else {
                QpStatus::Numerical
            },
            iterations: info.iterations,
            n_active: info.n_active,
        }
    }
}

/// The solver every other one is compared with: Clarabel, an interior-point
/// method, so its answer does not depend on an active-set guess or on the
/// warm start.
pub const REFERENCE_SOLVER: SolverKind = SolverKind::Clarabel;

/// The reference solver's tolerance (duality gap, absolute and relative,
/// and feasibility), tighter than the controller's 1e-9: the soft-constraint
/// penalty ρ₁ (7.5e6 at p = 150 when this was measured; 5.2e7 at the
/// paper's tuning since the default became exact, issue 31) makes a
/// relative 1e-9 worth up to ~1e-6 in θ, while 1e-11 keeps the reference
/// within ~4e-8 of the exact optimum on the recorded sequences (checked
/// against KKT-exact active-set solutions; with the larger ρ₁, `bench-qp
/// --h 0.01,0.001 --p 150 --steps 300` still agrees to 2.3e-8).
/// The same tolerance the active-set solver's tests use for Clarabel.
pub const REFERENCE_TOLERANCE: f64 = 1e-11;

/// Sets up the reference solver for `data`.
pub fn reference_solver(data: &QpData) -> Result<Box<dyn QpSolver>, QpError> {
    let settings = ClarabelSettings {
        tolerance: REFERENCE_TOLERANCE,
        ..ClarabelSettings::default()
    };
    Ok(Box::new(ClarabelSolver::new(data, &settings)?))
}

/// How a solver is run on a sequence.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReplaySettings {
    /// Steps replayed untimed first (caches, lazy allocations), at most the
    /// sequence's length; their times decide [`Self::skip_factor`].
    pub warmup_steps: usize,
    /// A solver whose mean warm-up step exceeds `skip_factor · h` is not
    /// run further (the reference solver always is).
    pub skip_factor: f64,
    /// Timed passes over the sequence, back to back, each from a cold
    /// start: the same number for every solver, with no time cap (a cap
    /// gave a slow solver one pass and a fast one five, so their figures
    /// were not alike). A step's intrinsic time is its minimum over them.
    pub max_passes: usize,
    /// Bytes of other memory written before each step of the loop-like
    /// pass (one pass after the timed ones: each step after this much
    /// other memory is touched and a sleep of h, as in a real loop, where
    /// the period's idle time and other processes leave the caches cold).
    pub disturb_bytes: usize,
}

/// Other memory the loop-like pass touches between samples: 32 MiB, more
/// than the last-level cache of the machines this runs on.
pub const DISTURB_BYTES: usize = 32 << 20;

impl Default for ReplaySettings {
    /// 10 warm-up steps, skip beyond 100·h, 3 timed passes, 32 MiB of
    /// other memory touched before each loop-like step.
    fn default() -> Self {
        ReplaySettings {
            warmup_steps: 10,
            skip_factor: 100.0,
            max_passes: 3,
            disturb_bytes: DISTURB_BYTES,
        }
    }
}

/// What the loop-like pass does between samples: writes one byte of every
/// 64-byte line of a buffer of other memory (evicting the solver's data
/// from the caches), then sleeps the period h.
pub struct LoopConditions {
    other: Vec<u8>,
    period: Duration,
}

impl LoopConditions {
    /// `bytes` of other memory, a sleep of `h` seconds.
    pub fn new(bytes: usize, h: f64) -> Self {
        LoopConditions {
            other: vec![1; bytes],
            period: Duration::from_secs_f64(h.max(0.0)),
        }
    }

    /// Disturbs the caches, then sleeps h (untimed: call it before the
    /// timed step).
    pub fn before_sample(&mut self) {
        for b in self.other.iter_mut().step_by(64) {
            *b = b.wrapping_add(1);
        }
        std::hint::black_box(&mut self.other);
        std::thread::sleep(self.period);
    }
}

/// One solver's replay of a sequence.
#[derive(Clone, Debug, PartialEq)]
pub struct SolverRun {
    /// The solver.
    pub solver: SolverKind,
    /// The dense replay: the active-set solver on `--export`'s dense QP,
    /// timed on the solve alone ([`ReplayController::new_dense`]).
    pub dense: bool,
    /// The one-time set-up (model, Ψ/Θ/H, Ω/P, the solver's factorisations).
    pub setup: Duration,
    /// The timed steps, in order: each the minimum over the passes (the
    /// warm-up steps when skipped).
    pub step_times: Vec<Duration>,
    /// Timed passes over the sequence.
    pub passes: usize,
    /// The longest single step seen in any timed pass (back to back, hot
    /// caches), interference included.
    pub max_single: Duration,
    /// Every step of the loop-like pass ([`LoopConditions`]), in order;
    /// empty when it did not run (the reference run, a skipped solver).
    pub loop_times: Vec<Duration>,
    /// Iterations per timed step.
    pub iterations: Vec<usize>,
    /// Active u, Δu and z rows per timed step (slack rows not counted).
    pub active: Vec<usize>,
    /// Status per timed step.
    pub status: Vec<QpStatus>,
    /// θ of every timed step (row-major, steps × n_var).
    pub theta: Vec<f64>,
    /// Why the solver was not run over the whole sequence, if it was not.
    pub skipped: Option<String>,
    /// The QPs of the timed steps as this solver's controller posed them,
    /// where they are its own (torque-aware replays); `None` where every
    /// solver solves the recorded sequence's QPs.
    pub recorded: Option<Box<RecordedQps>>,
}

/// The name of the dense replay's rows in `bench.csv` and of its
/// `step_us_<name>.npy`.
pub const DENSE_NAME: &str = "active-set-dense";

impl SolverRun {
    /// The row's name: the solver's, or [`DENSE_NAME`] for the dense replay.
    pub fn name(&self) -> &'static str {
        if self.dense {
            DENSE_NAME
        } else {
            self.solver.as_str()
        }
    }

    /// Number of timed steps.
    pub fn steps(&self) -> usize {
        self.step_times.len()
    }
}

/// Replays `seq` through `kind` at its configured settings: set-up
/// (timed), warm-up, then [`ReplaySettings::max_passes`] passes with every
/// sample timed from a cold start, then the loop-like pass. With
/// `is_reference` the solver is the reference ([`reference_solver`], `kind`
/// must be [`REFERENCE_SOLVER`]): one pass, never skipped, no loop-like
/// pass; its times are not reported. `progress` is called after every step
/// of the first pass with the step count.
pub fn replay(
    seq: &QpSequence,
    kind: SolverKind,
    is_reference: bool,
    settings: &ReplaySettings,
    progress: &mut dyn FnMut(usize),
) -> Result<SolverRun, MpcError> {
    let t0 = Instant::now();
    let ctl = if is_reference {
        debug_assert_eq!(kind, REFERENCE_SOLVER);
        ReplayController::with_solver(&seq.settings, reference_solver)?
    } else {
        ReplayController::new(&seq.settings, kind)?
    };
    replay_with(seq, ctl, t0, kind, is_reference, settings, progress)
}

/// Replays `seq` through the active-set solver on the dense QP
/// ([`ReplayController::new_dense`]), timed exactly as [`replay`] times
/// every solver (the same warm-up, skip rule, passes and loop-like pass),
/// each step's q and whole ω formed before its timer starts: the time an
/// external solver on `--export`'s files would be compared with.
pub fn replay_dense(
    seq: &QpSequence,
    settings: &ReplaySettings,
    progress: &mut dyn FnMut(usize),
) -> Result<SolverRun, MpcError> {
    let t0 = Instant::now();
    let ctl = ReplayController::new_dense(&seq.settings)?;
    replay_with(
        seq,
        ctl,
        t0,
        SolverKind::ActiveSet,
        false,
        settings,
        progress,
    )
}

fn replay_with(
    seq: &QpSequence,
    mut ctl: ReplayController,
    t0: Instant,
    kind: SolverKind,
    is_reference: bool,
    settings: &ReplaySettings,
    progress: &mut dyn FnMut(usize),
) -> Result<SolverRun, MpcError> {
    let setup = t0.elapsed();
    let n_var = ctl.constraints().n_var();
    let h = seq.settings.tuning.h;
    let n = seq.samples.len();
    let mut run = SolverRun {
        solver: kind,
        dense: ctl.is_dense(),
        setup,
        step_times: Vec::with_capacity(n),
        iterations: Vec::with_capacity(n),
        active: Vec::with_capacity(n),
        status: Vec::with_capacity(n),
        theta: Vec::with_capacity(n * n_var),
        passes: 0,
        max_single: Duration::ZERO,
        loop_times: Vec::new(),
        skipped: None,
        recorded: None,
    };
    let warmup = settings.warmup_steps.min(n);
    let record = |run: &mut SolverRun, ctl: &ReplayController, t: Duration, s: ReplayStep| {
        run.step_times.push(t);
        run.iterations.push(s.iterations);
        run.active.push(ctl.active_bound_rows());
        run.status.push(s.status);
        run.theta.extend_from_slice(ctl.solution());
    };
    for s in &seq.samples[..warmup] {
        ctl.prepare(s);
        let t = Instant::now();
        let out = ctl.step(s);
        let dt = t.elapsed();
        record(&mut run, &ctl, dt, out);
        progress(1);
    }
    let limit = settings.skip_factor * h;
    let mean = if warmup > 0 {
        run.step_times
            .iter()
            .map(Duration::as_secs_f64)
            .sum::<f64>()
            / warmup as f64
    } else {
        0.0
    };
    run.max_single = run.step_times.iter().copied().max().unwrap_or_default();
    if !is_reference && mean > limit {
        run.skipped = Some(format!(
            "{:.3} ms per step on the first {warmup} steps > {}·h = {:.3} ms",
            mean * 1e3,
            settings.skip_factor,
            limit * 1e3
        ));
        progress(n);
        return Ok(run);
    }
    run.step_times.clear();
    run.iterations.clear();
    run.active.clear();
    run.status.clear();
    run.theta.clear();
    run.max_single = Duration::ZERO;
    // The first pass records everything; later ones only their times. The
    // solver is deterministic, so every pass solves the same QPs the same
    // way; the minimum over passes removes what other processes on a shared
    // machine add (preemption, cache eviction), not the solver's own work.
    let passes = if is_reference {
        1
    } else {
        settings.max_passes.max(1)
    };
    while run.passes < passes {
        ctl.reset();
        for (k, s) in seq.samples.iter().enumerate() {
            ctl.prepare(s);
            let t = Instant::now();
            let out = ctl.step(s);
            let dt = t.elapsed();
            run.max_single = run.max_single.max(dt);
            if run.passes == 0 {
                record(&mut run, &ctl, dt, out);
                progress(1);
            } else {
                run.step_times[k] = run.step_times[k].min(dt);
            }
        }
        run.passes += 1;
    }
    if !is_reference {
        let mut conditions = LoopConditions::new(settings.disturb_bytes, h);
        ctl.reset();
        for s in &seq.samples {
            conditions.before_sample();
            ctl.prepare(s);
            let t = Instant::now();
            std::hint::black_box(ctl.step(s));
            run.loop_times.push(t.elapsed());
        }
    }
    Ok(run)
}

/// The largest |θ_k − θ_ref,k| over the steps both have and every
/// component; infinite if a solution is not finite.
pub fn max_deviation(theta: &[f64], reference: &[f64]) -> f64 {
    let mut worst = 0.0f64;
    for (a, b) in theta.iter().zip(reference) {
        let d = (a - b).abs();
        if !d.is_finite() {
            return f64::INFINITY;
        }
        worst = worst.max(d);
    }
    worst
}

/// [`max_deviation`] of `theta` (steps × n_var) from the reference run's
/// solutions, over the steps the reference solved optimally (a reference
/// failure is reported on the reference's own row).
pub fn deviation_from_reference(theta: &[f64], reference: &SolverRun, n_var: usize) -> f64 {
    let mut worst = 0.0f64;
    for (k, (a, b)) in theta
        .chunks(n_var)
        .zip(reference.theta.chunks(n_var))
        .enumerate()
    {
        if reference.status[k] == QpStatus::Optimal {
            worst = worst.max(max_deviation(a, b));
        }
    }
    worst
}
