//! `bench-qp` on a torque-aware configuration (`[torque] enabled = true`).
//!
//! The QP of a torque-aware sample depends on more than x̂(k|k) and u(k−1):
//! its torque rows are M(q) and N(q, q̇) along the previous sample's plan,
//! so they carry the controller's history. The sequence is therefore
//! recorded as the *measurements* of a closed-loop run (the measured angles
//! and the reference ahead, [`record_torque_loop`]) and replayed through a
//! whole controller ([`ControlLoop`]) built with each solver
//! ([`replay_torque`]): every pass runs the run from its first sample (the
//! samples before the window untimed), and the timed step is the
//! controller's whole per-sample work — Kalman filter, M and N along the
//! control horizon, the rows rewritten in the solver, q and ω, the coupled
//! solve, the computed torque. Each solver's controller follows its own
//! solutions, so a solver that agrees with the reference to its tolerance
//! retraces the same states to that tolerance.

use std::time::{Duration, Instant};

use super::replay::{LoopConditions, ReplaySettings, SolverRun, REFERENCE_SOLVER};
use super::sequence::RecordedQps;
use super::sequence::{run_window, RecordedWindow};
use super::BenchError;
use crate::assembly::Assembly;
use crate::config::Config;
use crate::control::{ControlInput, ControlLoop, MpcController, OuterLoop, OuterLoopSettings};
use crate::qp::{ConstraintRhs, QpStatus, SolverKind};
use crate::reference::{RefPoint, Reference};
use crate::robot::JointVector;
use crate::sim::plant::JointSensor;
use crate::sim::SimError;

/// The reference solver's tolerance on torque-aware QPs, tighter than the
/// [`super::REFERENCE_TOLERANCE`] of the paper's QPs: with the light move
/// weights of `experiments/torque_limits.toml` (uwt = 0.3) and the large
/// linear terms of the feasibility feed-forward, a duality gap of 1e-11
/// leaves Clarabel up to ~1e-4 from the optimum in θ on
/// `data/steps_aggressive.csv`; at 1e-13 it agrees with the KKT-exact
/// active-set solutions to ~1e-8 (1e-12: ~1e-6).
pub const TORQUE_REFERENCE_TOLERANCE: f64 = 1e-13;

/// The measurements of one torque-aware closed-loop run, up to the end of
/// the timed window.
#[derive(Clone, Debug)]
pub struct TorqueSequence {
    /// The run's configuration (h, p, m of the case; its duration cut at
    /// the window's end).
    pub config: Config,
    /// Samples of the whole (uncut) run.
    pub run_samples: usize,
    /// Index of the first timed sample.
    pub first_sample: usize,
    /// Measured angles of every sample from 0 to the window's end.
    pub measured: Vec<JointVector>,
    /// The sampled reference of the cut run.
    pub reference: Vec<RefPoint>,
    /// How many reference points ahead the controller is given (m).
    pub preview_len: usize,
    /// The loop's own solution θ of each window sample (samples × n_var).
    pub loop_theta: Vec<f64>,
    /// Window samples whose QP the loop did not solve optimally.
    pub loop_non_optimal: usize,
    /// Variables and rows of the torque-aware QP.
    pub n_var: usize,
    /// See [`Self::n_var`].
    pub n_rows: usize,
}

impl TorqueSequence {
    /// Number of timed samples.
    pub fn window(&self) -> usize {
        self.measured.len() - self.first_sample
    }
}

fn control_err(e: crate::control::ControlError) -> BenchError {
    BenchError::Sim(SimError::from(e))
}

/// Builds the controller of `config` with solver `kind` (Clarabel at
/// [`TORQUE_REFERENCE_TOLERANCE`] when `is_reference`).
fn build_loop(
    config: &Config,
    kind: SolverKind,
    is_reference: bool,
) -> Result<ControlLoop, BenchError> {
    let mut settings = Assembly::of_validated(config).control_loop_settings();
    if let OuterLoopSettings::Mpc(mpc) = &mut settings.outer {
        mpc.solver = kind;
        if is_reference {
            mpc.qp.tolerance = TORQUE_REFERENCE_TOLERANCE;
        }
    }
    ControlLoop::new(&settings).map_err(control_err)
}

/// The controller of the reference's replay of `seq` (Clarabel at
/// [`TORQUE_REFERENCE_TOLERANCE`]), as built before its first step: its
/// constraints give the layout of the QPs it records.
pub fn reference_loop(seq: &TorqueSequence) -> Result<ControlLoop, BenchError> {
    build_loop(&seq.config, REFERENCE_SOLVER, true)
}

fn mpc_of(control: &ControlLoop) -> Result<&crate::control::MpcController, BenchError> {
    match control.outer() {
        OuterLoop::Mpc(mpc) => Ok(mpc),
        _ => Err(BenchError::Internal("the outer loop is not the MPC".into())),
    }
}

/// One controller step of sample `k` of `seq`.
fn step(
    control: &mut ControlLoop,
    seq: &TorqueSequence,
    k: usize,
) -> Result<JointVector, BenchError> {
    let n = seq.reference.len();
    let input = ControlInput {
        q: &seq.measured[k],
        qd: None,
        reference: &seq.reference[k],
    };
    let ahead = &seq.reference[k..(k + seq.preview_len).min(n)];
    let out = control
        .step_with_preview(&input, ahead)
        .map_err(|e| BenchError::Internal(format!("replaying sample {k}: {e}")))?;
    Ok(out.u)
}

/// Records the measurements of one closed-loop run of the torque-aware
/// `config` on `reference` with the simulation engine, cut at the end of a
/// window of at most `steps` samples from where the reference first moves
/// (as [`super::sequence::record_closed_loop`]). A second controller fed
/// the same measurements retraces the run, checked bit for bit on u.
pub fn record_torque_loop(
    config: &Config,
    origin: &str,
    reference: &Reference,
    steps: usize,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<TorqueSequence, BenchError> {
    let RecordedWindow {
        config: c,
        record,
        h,
        n,
        k0,
    } = run_window(config, origin, reference, steps, progress)?;
    let n_run = record.samples.len();
    let total = 2 * n_run;
    let mut sensor = JointSensor::new(&c.noise);
    let measured: Vec<JointVector> = record
        .samples
        .iter()
        .map(|s| sensor.measure(&s.q))
        .collect();
    let mut seq = TorqueSequence {
        preview_len: c.mpc.m.max(1),
        config: c,
        run_samples: n,
        first_sample: k0.min(n_run),
        measured,
        reference: reference.sample(h, n_run).points().to_vec(),
        loop_theta: Vec::new(),
        loop_non_optimal: 0,
        n_var: 0,
        n_rows: 0,
    };
    let mut control = build_loop(&seq.config, seq.config.controller.solver, false)?;
    {
        let mpc = mpc_of(&control)?;
        if mpc.torque_constraints().is_none() {
            return Err(BenchError::Internal(
                "no torque rows in a torque-aware configuration".into(),
            ));
        }
        seq.n_var = mpc.qp_data().n_var();
        seq.n_rows = mpc.qp_data().n_rows();
    }
    for (k, sample) in record.samples.iter().enumerate() {
        let u = step(&mut control, &seq, k)?;
        if !u
            .iter()
            .zip(sample.u.iter())
            .all(|(a, b)| a.to_bits() == b.to_bits())
        {
            return Err(BenchError::Internal(format!(
                "re-running the controller departed from the closed loop at sample {k}"
            )));
        }
        if k >= seq.first_sample {
            let mpc = mpc_of(&control)?;
            seq.loop_theta.extend_from_slice(mpc.last_solution());
            if mpc.last_record().status != QpStatus::Optimal {
                seq.loop_non_optimal += 1;
            }
        }
        progress(n_run + k + 1, total);
    }
    Ok(seq)
}

/// Replays `seq` through a controller with solver `kind` (the reference,
/// [`REFERENCE_SOLVER`] at [`TORQUE_REFERENCE_TOLERANCE`], with `is_reference`;
/// never skipped): set-up timed, a warm-up pass over the first
/// `warmup_steps` window samples decides the skip rule, then timed passes
/// (each from the run's first sample; a step's time is its minimum over the
/// passes) and the loop-like pass as [`super::replay::replay`] (the
/// reference: one pass, no loop-like pass). `active` counts the u, Δu, z and
/// torque rows active at each solution (not the slack rows). The first
/// timed pass records the QPs this controller posed
/// ([`SolverRun::recorded`]): they are this solver's own, since its
/// controller follows its own solutions.
pub fn replay_torque(
    seq: &TorqueSequence,
    kind: SolverKind,
    is_reference: bool,
    settings: &ReplaySettings,
    progress: &mut dyn FnMut(usize),
) -> Result<SolverRun, BenchError> {
    replay_torque_split(seq, kind, is_reference, settings, progress).map(|(run, _)| run)
}

/// The split of each timed step of a torque-aware replay into the QP's
/// formation and the solver's work ([`crate::control::StepRecord`]'s
/// `formation_time`, and `row_update_time + solve_time`), each sample's
/// minimum over the timed passes, as the step times. Empty when the solver
/// was skipped.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StepSplit {
    /// M and N along the control horizon, the torque rows and their ω, q
    /// and the right-hand side, per timed step.
    pub formation: Vec<Duration>,
    /// The solver taking the torque rows and solving, per timed step.
    pub solve: Vec<Duration>,
}

/// [`replay_torque`], with the split of every timed step into formation
/// and solve ([`StepSplit`]).
pub fn replay_torque_split(
    seq: &TorqueSequence,
    kind: SolverKind,
    is_reference: bool,
    settings: &ReplaySettings,
    progress: &mut dyn FnMut(usize),
) -> Result<(SolverRun, StepSplit), BenchError> {
    let mut split = StepSplit::default();
    debug_assert!(!is_reference || kind == REFERENCE_SOLVER);
    let t0 = Instant::now();
    let mut control = build_loop(&seq.config, kind, is_reference)?;
    let setup = t0.elapsed();
    let k0 = seq.first_sample;
    let n_run = seq.measured.len();
    let n = seq.window();
    let h = seq.config.run.h;
    let mut run = SolverRun {
        solver: kind,
        dense: false,
        setup,
        step_times: Vec::with_capacity(n),
        iterations: Vec::with_capacity(n),
        active: Vec::with_capacity(n),
        status: Vec::with_capacity(n),
        theta: Vec::with_capacity(n * seq.n_var),
        passes: 0,
        max_single: Duration::ZERO,
        loop_times: Vec::new(),
        skipped: None,
        recorded: None,
    };
    let warmup = settings.warmup_steps.min(n);
    let mut warm_times = Vec::with_capacity(warmup);
    for k in 0..k0 + warmup {
        let t = Instant::now();
        step(&mut control, seq, k)?;
        if k >= k0 {
            warm_times.push(t.elapsed());
        }
    }
    progress(warmup);
    let mean = if warmup > 0 {
        warm_times.iter().map(Duration::as_secs_f64).sum::<f64>() / warmup as f64
    } else {
        0.0
    };
    let limit = settings.skip_factor * h;
    if !is_reference && mean > limit {
        let mpc = mpc_of(&control)?;
        for t in warm_times {
            run.step_times.push(t);
            run.iterations.push(0);
            run.active.push(0);
            run.status.push(mpc.last_record().status);
            run.theta.extend_from_slice(mpc.last_solution());
        }
        run.max_single = run.step_times.iter().copied().max().unwrap_or_default();
        run.skipped = Some(format!(
            "{:.3} ms per step on the first {warmup} steps > {}·h = {:.3} ms",
            mean * 1e3,
            settings.skip_factor,
            limit * 1e3
        ));
        progress(n);
        return Ok((run, split));
    }
    let mut recorded = {
        let mpc = mpc_of(&control)?;
        let data = mpc.qp_data();
        let rows = mpc
            .torque_constraints()
            .map_or(0..0, |tc| tc.dynamic_rows());
        RecordedQps::new(data.hessian.clone(), data.constraints.clone(), rows)
    };
    let mut omega = vec![0.0; recorded.n_rows()];
    let passes = if is_reference {
        1
    } else {
        settings.max_passes.max(1)
    };
    while run.passes < passes {
        control.reset();
        for k in 0..n_run {
            // u(k−1) as the step will use it, for the record (untimed).
            let u_before = *mpc_of(&control)?.u_prev();
            let t = Instant::now();
            step(&mut control, seq, k)?;
            let dt = t.elapsed();
            if k < k0 {
                continue;
            }
            run.max_single = run.max_single.max(dt);
            let (formation, solve) = {
                let rec = mpc_of(&control)?.last_record();
                (rec.formation_time, rec.row_update_time + rec.solve_time)
            };
            if run.passes == 0 {
                split.formation.push(formation);
                split.solve.push(solve);
                let mpc = mpc_of(&control)?;
                record_qp(mpc, &u_before, &mut omega, &mut recorded)?;
                let rec = mpc.last_record();
                run.step_times.push(dt);
                run.iterations.push(rec.iterations);
                run.active
                    .push(rec.n_active_input + rec.n_active_output + rec.n_active_torque);
                run.status
                    .push(if rec.fallback && rec.status == QpStatus::Optimal {
                        QpStatus::Numerical
                    } else {
                        rec.status
                    });
                run.theta.extend_from_slice(mpc.last_solution());
                progress(1);
            } else {
                let i = k - k0;
                run.step_times[i] = run.step_times[i].min(dt);
                split.formation[i] = split.formation[i].min(formation);
                split.solve[i] = split.solve[i].min(solve);
            }
        }
        run.passes += 1;
    }
    if !is_reference {
        // The loop-like pass: the samples before the window untimed and
        // undisturbed, each window sample after other memory is touched
        // and a sleep of h.
        let mut conditions = LoopConditions::new(settings.disturb_bytes, h);
        control.reset();
        for k in 0..n_run {
            if k >= k0 {
                conditions.before_sample();
            }
            let t = Instant::now();
            step(&mut control, seq, k)?;
            let dt = t.elapsed();
            if k >= k0 {
                run.loop_times.push(dt);
            }
        }
    }
    if recorded.steps() > 0 {
        recorded.load_rows(0);
    }
    run.recorded = Some(Box::new(recorded));
    Ok((run, split))
}

/// Appends the QP `mpc` has just solved (from u(k−1) = `u_before`) to
/// `recorded`: its torque rows, q, ω (formed again from x̂ and u(k−1), as
/// the solver was handed it), x̂ and u(k−1). `omega` is a workspace of
/// length n_rows.
fn record_qp(
    mpc: &MpcController,
    u_before: &JointVector,
    omega: &mut [f64],
    recorded: &mut RecordedQps,
) -> Result<(), BenchError> {
    let tc = mpc
        .torque_constraints()
        .ok_or_else(|| BenchError::Internal("no torque rows in a torque-aware replay".into()))?;
    let x = mpc.state_estimate();
    tc.rhs(mpc.constraints().rhs(x, u_before)).fill(omega);
    recorded.push(
        tc.dynamic_row_block(),
        mpc.last_linear_term(),
        omega,
        x.as_slice(),
        u_before,
    );
    Ok(())
}

/// A controller with solver `kind` stepping through the window of a
/// recorded torque-aware sequence, sample after sample, the samples before
/// the window replayed untimed whenever it starts over: what the criterion
/// bench (`benches/mpc.rs`, group `torque_aware`) times.
pub struct TorqueStepper<'a> {
    seq: &'a TorqueSequence,
    control: ControlLoop,
    next: usize,
}

impl<'a> TorqueStepper<'a> {
    /// The controller of `seq`'s configuration with solver `kind`, before
    /// its first step.
    pub fn new(seq: &'a TorqueSequence, kind: SolverKind) -> Result<Self, BenchError> {
        Ok(TorqueStepper {
            seq,
            control: build_loop(&seq.config, kind, false)?,
            next: 0,
        })
    }

    /// Steps the next window sample (after the window's end: the first
    /// again, from a reset controller): the whole step's time, and its
    /// record (formation, row update and solve times among them).
    pub fn step_window(&mut self) -> Result<(Duration, crate::control::StepRecord), BenchError> {
        if self.next == 0 || self.next >= self.seq.measured.len() {
            self.control.reset();
            for k in 0..self.seq.first_sample {
                step(&mut self.control, self.seq, k)?;
            }
            self.next = self.seq.first_sample;
        }
        let t = Instant::now();
        step(&mut self.control, self.seq, self.next)?;
        let dt = t.elapsed();
        self.next += 1;
        Ok((dt, *mpc_of(&self.control)?.last_record()))
    }
}
