//! The QP sequence of a real closed-loop run: per sample the controller's
//! state estimate x̂(k|k), u(k−1) and reference preview, which is all the
//! per-sample QP data (q and ω) depends on.

use std::ops::Range;

use faer::{Mat, MatRef};

use super::BenchError;
use crate::assembly::{mpc_settings, run_closed_loop_with_progress};
use crate::config::{Config, EffectiveConfig, EstimatorKind};
use crate::control::{AugState, MpcController, MpcSettings, ReferencePreview};
use crate::qp::QpStatus;
use crate::reference::Reference;
use crate::robot::JointVector;
use crate::sim::plant::JointSensor;
use crate::sim::RunRecord;

/// The reference preview of one sample, as the controller was given it.
#[derive(Clone, Debug, PartialEq)]
pub enum RecordedPreview {
    /// T = 0 (the paper's: z = e should vanish).
    Zero,
    /// A full horizon `T[n(i−1) + j]` (length np).
    Horizon(Vec<f64>),
}

impl RecordedPreview {
    /// As the controller takes it.
    pub fn as_preview(&self) -> ReferencePreview<'_> {
        match self {
            RecordedPreview::Zero => ReferencePreview::Zero,
            RecordedPreview::Horizon(t) => ReferencePreview::Horizon(t),
        }
    }
}

/// One sample's QP inputs.
#[derive(Clone, Debug, PartialEq)]
pub struct QpSample {
    /// x̂(k|k), the state the controller predicted from.
    pub x: AugState,
    /// u(k−1).
    pub u_prev: JointVector,
    /// The reference preview.
    pub preview: RecordedPreview,
}

/// A recorded sequence of one (h, p, m): the samples to replay and where
/// they sit in the run.
#[derive(Clone, Debug)]
pub struct QpSequence {
    /// The controller the run used (its solver is the one that ran the loop).
    pub settings: MpcSettings,
    /// Samples of the whole run.
    pub run_samples: usize,
    /// Index in the run of `samples[0]`.
    pub first_sample: usize,
    /// The replayed samples.
    pub samples: Vec<QpSample>,
    /// The loop's own solution θ of each replayed sample (row-major,
    /// samples × n_var).
    pub loop_theta: Vec<f64>,
    /// Samples of the window whose QP the loop did not solve optimally.
    pub loop_non_optimal: usize,
}

/// Records the QP inputs while a controller runs: call [`Self::before`] and
/// [`Self::after`] around each step of the window.
pub(crate) struct Recorder {
    samples: Vec<QpSample>,
    theta: Vec<f64>,
    non_optimal: usize,
}

impl Recorder {
    pub(crate) fn new(capacity: usize) -> Self {
        Recorder {
            samples: Vec::with_capacity(capacity),
            theta: Vec::new(),
            non_optimal: 0,
        }
    }

    /// u(k−1) as the controller holds it before the step.
    pub(crate) fn before(mpc: &MpcController) -> JointVector {
        *mpc.u_prev()
    }

    pub(crate) fn after(
        &mut self,
        mpc: &MpcController,
        u_prev: JointVector,
        preview: RecordedPreview,
    ) {
        self.samples.push(QpSample {
            x: *mpc.state_estimate(),
            u_prev,
            preview,
        });
        self.theta.extend_from_slice(mpc.last_solution());
        if mpc.last_record().status != QpStatus::Optimal {
            self.non_optimal += 1;
        }
    }

    pub(crate) fn finish(
        self,
        settings: &MpcSettings,
        run_samples: usize,
        first_sample: usize,
    ) -> QpSequence {
        QpSequence {
            settings: settings.clone(),
            run_samples,
            first_sample,
            samples: self.samples,
            loop_theta: self.theta,
            loop_non_optimal: self.non_optimal,
        }
    }
}

/// Where a window of `steps` samples starts in a run of `n` samples whose
/// reference first moves at sample `first_move`: there, so the window holds
/// the transients rather than the rest before them (or as late as fits).
pub fn window_start(n: usize, first_move: usize, steps: usize) -> usize {
    first_move.min(n.saturating_sub(steps))
}

/// A closed-loop run of the engine over the window bench-qp replays.
pub(super) struct RecordedWindow {
    /// The configuration run (its duration cut at the window's end).
    pub config: Config,
    /// The engine's record of the run.
    pub record: RunRecord,
    /// The period h (s).
    pub h: f64,
    /// Samples of the whole run on the reference.
    pub n: usize,
    /// First sample of the window.
    pub k0: usize,
}

/// Runs `config` on `reference` with the engine up to the end of the window
/// of at most `steps` samples from where the reference first moves; refuses
/// the perfect estimator (a recorded run needs the Kalman filter) and a run
/// that diverged. `progress(done, 2·samples)` counts the run as the first of
/// two passes.
pub(super) fn run_window(
    config: &Config,
    origin: &str,
    reference: &Reference,
    steps: usize,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<RecordedWindow, BenchError> {
    if config.controller.estimator == EstimatorKind::Perfect {
        return Err(BenchError::Input(format!(
            "{origin}: `controller.estimator` = \"perfect\" is not supported by bench-qp \
             (the recorded run must use the Kalman filter)"
        )));
    }
    if config.constraints.torque_rate_share.is_some() {
        // Its move bound follows M(q) each sample; the replays rebuild the
        // Δu rows from du_max, so they would not solve the run's QPs.
        return Err(BenchError::Input(format!(
            "{origin}: `constraints.torque_rate_share` is not supported by bench-qp \
             (the replay does not record the move bound it sets each sample)"
        )));
    }
    let full = EffectiveConfig::new(config.clone(), reference.end_time(), origin)?;
    let h = config.run.h;
    let n = full.n_samples();
    // Scanned, not sampled into memory (the run may be long), and only up
    // to the reference's last row: a reference that has not moved by then
    // never does (the filter and the interpolation hold the last row).
    let q0 = reference.eval(0.0).q;
    let last_row = (reference.end_time() / h).ceil() as usize + 2;
    let first_move = (0..n.min(last_row))
        .find(|&k| reference.eval(k as f64 * h).q != q0)
        .unwrap_or(0);
    let k0 = window_start(n, first_move, steps);
    // At least two samples, so that the duration is at least h.
    let n_run = (k0 + steps).min(n).max(2.min(n));
    let mut capped = full.config().clone();
    capped.run.duration = Some((n_run as f64 - 0.5) * h);
    let capped = EffectiveConfig::new(capped, reference.end_time(), origin)?;
    debug_assert_eq!(capped.n_samples(), n_run);
    let total = 2 * n_run;
    let record =
        run_closed_loop_with_progress(&capped, reference, &mut |k, _| progress(k + 1, total))?;
    let c = capped.config().clone();
    if let Some(t) = record.diverged_at {
        return Err(BenchError::Input(format!(
            "{origin}: the closed loop at h = {h}, p = {}, m = {} diverged at t = {t} s",
            c.mpc.p, c.mpc.m
        )));
    }
    Ok(RecordedWindow {
        config: c,
        record,
        h,
        n,
        k0,
    })
}

/// Records the QP sequence of one closed-loop run of `config` on
/// `reference` with the simulation engine ([`run_closed_loop_with_progress`],
/// what `simulate` runs), keeping a window of at most `steps` samples from
/// where the reference first moves.
///
/// The engine does not expose its controller, so the controller's inputs
/// are recovered exactly: a second [`MpcController`] built from the same
/// settings is fed the same measurements (the recorded true angles through
/// an identically seeded [`JointSensor`]), and since a controller is
/// deterministic it retraces the run; its u(k) is checked against the
/// engine's bit for bit on every sample. The run is cut at the window's
/// end. `progress(done, total)` counts samples of both passes.
pub fn record_closed_loop(
    config: &Config,
    origin: &str,
    reference: &Reference,
    steps: usize,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<QpSequence, BenchError> {
    let RecordedWindow {
        config: c,
        record,
        h,
        n,
        k0,
    } = run_window(config, origin, reference, steps, progress)?;
    let c = &c;
    let n_run = record.samples.len();
    let total = 2 * n_run;

    let settings = mpc_settings(c);
    let mut mpc = MpcController::new(&settings).map_err(|e| BenchError::Setup {
        h,
        p: c.mpc.p,
        m: c.mpc.m,
        source: e,
    })?;
    let mut sensor = JointSensor::new(&c.noise);
    let mut rec = Recorder::new(n_run - k0.min(n_run));
    for (k, sample) in record.samples.iter().enumerate() {
        let y = sample.q_ref - sensor.measure(&sample.q);
        let u_prev = Recorder::before(&mpc);
        let u = mpc.step(&y, ReferencePreview::Zero).map_err(|e| {
            BenchError::Internal(format!("re-running the controller at sample {k}: {e}"))
        })?;
        if !u
            .iter()
            .zip(sample.u.iter())
            .all(|(a, b)| a.to_bits() == b.to_bits())
        {
            return Err(BenchError::Internal(format!(
                "re-running the controller departed from the closed loop at sample {k}"
            )));
        }
        if k >= k0 {
            rec.after(&mpc, u_prev, RecordedPreview::Zero);
        }
        progress(n_run + k + 1, total);
    }
    Ok(rec.finish(&settings, n, k0))
}

/// A closed loop without files for unit tests: the nominal linear
/// tracking-error plant (ë = u, sampled exactly) from 0.3 rad of error on
/// every joint at rest, 2 s long, window from the start.
/// QPs recorded step by step: P constant, Ω constant except for a range of
/// rows given per step (the torque rows of a torque-aware controller), q
/// and ω per step, and what they were formed from.
#[derive(Clone, Debug, PartialEq)]
pub struct RecordedQps {
    /// P.
    pub hessian: Mat<f64>,
    /// Ω; its [`Self::dynamic_rows`] hold the last step asked of
    /// [`StepQps::qp`] (after recording: the first step's).
    pub constraints: Mat<f64>,
    /// The rows of Ω given per step (empty: Ω is constant).
    pub dynamic_rows: Range<usize>,
    /// Those rows per step (steps × rows × n_var, row-major).
    pub rows: Vec<f64>,
    /// q per step (steps × n_var).
    pub q: Vec<f64>,
    /// ω per step (steps × n_rows).
    pub omega: Vec<f64>,
    /// The controller's state estimate x̂(k|k) per step (steps × 3n, n joints).
    pub x: Vec<f64>,
    /// u(k−1) per step (steps × n).
    pub u_prev: Vec<f64>,
}

impl RecordedQps {
    /// An empty record for a QP with P `hessian` and Ω `constraints`, whose
    /// rows `dynamic_rows` change per step.
    pub fn new(hessian: Mat<f64>, constraints: Mat<f64>, dynamic_rows: Range<usize>) -> Self {
        RecordedQps {
            hessian,
            constraints,
            dynamic_rows,
            rows: Vec::new(),
            q: Vec::new(),
            omega: Vec::new(),
            x: Vec::new(),
            u_prev: Vec::new(),
        }
    }

    /// Variables.
    pub fn n_var(&self) -> usize {
        self.hessian.nrows()
    }

    /// Rows of Ω.
    pub fn n_rows(&self) -> usize {
        self.constraints.nrows()
    }

    /// Steps recorded.
    pub fn steps(&self) -> usize {
        self.q.len() / self.n_var().max(1)
    }

    /// Appends a step: its dynamic rows (`dynamic_rows.len() × n_var`), q,
    /// ω, x̂ and u(k−1).
    pub fn push(&mut self, rows: MatRef<'_, f64>, q: &[f64], omega: &[f64], x: &[f64], u: &[f64]) {
        for r in 0..rows.nrows() {
            for c in 0..rows.ncols() {
                self.rows.push(rows[(r, c)]);
            }
        }
        self.q.extend_from_slice(q);
        self.omega.extend_from_slice(omega);
        self.x.extend_from_slice(x);
        self.u_prev.extend_from_slice(u);
    }

    /// Writes step `k` (< [`Self::steps`])'s dynamic rows into
    /// [`Self::constraints`].
    pub fn load_rows(&mut self, k: usize) {
        let (n, d) = (self.n_var(), self.dynamic_rows.len());
        let block = &self.rows[k * d * n..(k + 1) * d * n];
        for (i, r) in self.dynamic_rows.clone().enumerate() {
            for c in 0..n {
                self.constraints[(r, c)] = block[i * n + c];
            }
        }
    }
}
