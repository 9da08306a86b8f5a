//! The QP sequence of a real closed-loop run: per sample the controller's
//! state estimate x̂(k|k), u(k−1) and reference preview, which is all the
//! per-sample QP data (q and ω) depends on.

use nalgebra::Vector6;

use crate::control::{AugState, MpcController, MpcSettings, ReferencePreview, N_JOINTS};
use crate::qp::QpStatus;

/// The reference preview of one sample, as the controller was given it.
#[derive(Clone, Debug, PartialEq)]
pub enum RecordedPreview {
    /// T = 0 (the paper's: z = e should vanish).
    Zero,
    /// A full horizon `T[6(i−1) + j]` (length 6p).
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
    pub u_prev: [f64; N_JOINTS],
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
    pub(crate) fn before(mpc: &MpcController) -> [f64; N_JOINTS] {
        (*mpc.u_prev()).into()
    }

    pub(crate) fn after(
        &mut self,
        mpc: &MpcController,
        u_prev: [f64; N_JOINTS],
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

/// Interim closed loop until the simulation engine lands: the nominal
/// linear tracking-error plant (what computed torque leaves with a perfect
/// model, ë = u, sampled exactly) from 0.3 rad of error on every joint at
/// rest, 2 s long.
pub fn record_linear_loop(
    settings: &MpcSettings,
    steps: usize,
) -> Result<QpSequence, crate::control::MpcError> {
    let h = settings.tuning.h;
    let n = (2.0 / h).round() as usize;
    let mut mpc = MpcController::new(settings)?;
    let (mut e, mut e_dot) = (Vector6::repeat(0.3), Vector6::<f64>::zeros());
    let k0 = window_start(n, 0, steps);
    let mut rec = Recorder::new(steps.min(n));
    for k in 0..(k0 + steps).min(n) {
        let u_prev = Recorder::before(&mpc);
        let u = mpc.step(&e, ReferencePreview::Zero)?;
        if k >= k0 {
            rec.after(&mpc, u_prev, RecordedPreview::Zero);
        }
        e += e_dot * h + u * (h * h / 2.0);
        e_dot += u * h;
    }
    Ok(rec.finish(settings, n, k0))
}
