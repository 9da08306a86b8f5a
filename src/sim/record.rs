//! The per-sample record of a closed-loop run and the metrics computed from it.
//!
//! Everything in a [`RunRecord`] except the wall-clock times (`qp_us`,
//! `step_us`) is a deterministic function of the effective configuration and
//! the reference; [`summarise`] derives [`Summary`] from the record alone, so
//! `simulate`, `tune` and `run-hw` report the same metrics the same way.
//! [`SummaryAccumulator`] computes the same metrics sample by sample, for
//! runs that do not keep their record ([`SampleSink`]).

use serde::Serialize;

use crate::control::control_loop::ControlOutput;
use crate::qp::QpStatus;
use crate::robot::JointVector;

/// One control sample.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SampleRecord {
    /// Sample time t = k h (s).
    pub t: f64,
    /// The filtered reference q_d(t) (rad).
    pub q_ref: JointVector,
    /// The plant's true joint angles at t (rad) (not the noisy measurement).
    pub q: JointVector,
    /// The tracking error e = q_ref − q (rad).
    pub e: JointVector,
    /// The outer loop's output u (rad/s²).
    pub u: JointVector,
    /// The torque applied to the plant over [t, t + h) (N·m), after
    /// saturation when it is enabled.
    pub tau: JointVector,
    /// Solve time of the QP (µs) (0 without a QP).
    pub qp_us: f64,
    /// Solver iterations.
    pub qp_iters: u32,
    /// Active constraint rows at the solution.
    pub qp_active: u32,
    /// How the QP ended; `None` for outer loops without a QP.
    pub qp_status: Option<QpStatus>,
    /// Largest soft-constraint slack used by the QP (0 when none).
    pub slack: f64,
    /// Wall time of the whole controller step (estimate, outer, inner) (µs).
    pub step_us: f64,
    /// Bit j set: joint j's torque was clipped by the saturation.
    pub saturated: u16,
    /// Active torque-limit rows of the MPC's QP (`[torque]`): > 0 when the
    /// torque limit, not a bound on u, binds.
    pub torque_active: u32,
    /// The joint torques the robot measured at t (N·m), for a robot that
    /// reports them (`run-hw` on a Franka: τ_J); `None` in simulation.
    pub tau_measured: Option<JointVector>,
    /// The plant's true joint velocities at t (rad/s), what the
    /// perfect-state estimator measures, for a run that knows them
    /// (simulation); `None` from a robot. In memory only: `trajectory.csv`
    /// has no column for them (the Python `Run.velocities` reads them, to
    /// replay a perfect-state run through `Controller`).
    pub qd: Option<JointVector>,
}

impl SampleRecord {
    /// A sample at t = 0 with every joint value 0, for n joints.
    pub fn zeros(n: usize) -> Self {
        let z = JointVector::zeros(n);
        SampleRecord {
            q_ref: z,
            q: z,
            e: z,
            u: z,
            tau: z,
            ..SampleRecord::default()
        }
    }

    /// The record of one control step at time `t`: the reference and the
    /// true (or measured) angles, the error e = q_d − q, the step's u and
    /// QP report, and the torque `tau` as applied (after any saturation,
    /// which clipped `saturated` joints).
    pub fn of_step(
        t: f64,
        q_ref: JointVector,
        q: JointVector,
        out: &ControlOutput,
        tau: JointVector,
        saturated: u16,
    ) -> Self {
        let qp = out.qp;
        SampleRecord {
            t,
            q_ref,
            q,
            e: q_ref - q,
            u: out.u,
            tau,
            qp_us: qp.map_or(0.0, |i| i.solve_time.as_secs_f64() * 1e6),
            qp_iters: qp.map_or(0, |i| i.iterations as u32),
            qp_active: qp.map_or(0, |i| i.n_active as u32),
            qp_status: qp.map(|i| i.status),
            slack: qp.map_or(0.0, |i| i.slack_max),
            step_us: out.step_time.as_secs_f64() * 1e6,
            saturated,
            torque_active: qp.map_or(0, |i| i.n_active_torque as u32),
            tau_measured: None,
            qd: None,
        }
    }
}

/// How far past a bound a sample may be and still count as meeting it,
/// relative to the bound's scale: a bound b is exceeded when the excess is
/// more than `VIOLATION_TOLERANCE · max(1, |b|)`.
///
/// Why 1e-6: the QP solvers meet their rows to their tolerance (1e-9 by
/// default, [`crate::qp::QpSettings`]) on a problem whose rows are sums
/// of up to p·m terms, so rounding alone leaves excesses of 1e-13 to 1e-9
/// (a grid on the paper's tuning showed 9.1e-13); 1e-6 is a thousand times
/// the solver's tolerance, and a millionth of a bound, far below anything
/// the arm could feel (u is in rad/s², its bounds ~1–10).
pub const VIOLATION_TOLERANCE: f64 = 1e-6;

/// Which limits a run is judged by: the ones its outer loop applies (the
/// predictive controller's u, Δu and, when hard, output bounds; a PD, PID,
/// LQR or feed-forward loop applies none of them). The plant's own limit,
/// the torque saturation, clips τ itself and so is never exceeded; its
/// count is the run's saturated samples.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct JudgedLimits {
    /// u against [u_min, u_max].
    pub u: bool,
    /// |Δu| against du_max.
    pub du: bool,
    /// e against [z_min, z_max].
    pub z: bool,
}

impl JudgedLimits {
    /// The judged groups' names (`u`, `du`, `z`), as `summary.json` lists them.
    pub fn names(&self) -> Vec<&'static str> {
        [(self.u, "u"), (self.du, "du"), (self.z, "z")]
            .into_iter()
            .filter_map(|(on, name)| on.then_some(name))
            .collect()
    }
}

impl Serialize for JudgedLimits {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        self.names().serialize(s)
    }
}

/// The hard bounds a run's record is checked against (per joint; ±inf when
/// absent or not judged).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct RecordBounds {
    /// Lower bound on u.
    pub u_min: JointVector,
    /// Upper bound on u.
    pub u_max: JointVector,
    /// Bound on |Δu|.
    pub du_max: JointVector,
    /// Lower bound on e, if the output constraints are hard.
    pub z_min: JointVector,
    /// Upper bound on e, if the output constraints are hard.
    pub z_max: JointVector,
    /// Which of the groups are judged (the others are ±inf).
    pub judged: JudgedLimits,
}

impl RecordBounds {
    /// No bounds at all, for n joints.
    pub fn none(n: usize) -> Self {
        let inf = JointVector::repeat(n, f64::INFINITY);
        RecordBounds {
            u_min: -inf,
            u_max: inf,
            du_max: inf,
            z_min: -inf,
            z_max: inf,
            judged: JudgedLimits::default(),
        }
    }

    /// Number of joints n.
    pub fn joints(&self) -> usize {
        self.u_min.len()
    }
}

/// A tracking error beyond this (rad) on any joint ends a run as diverged.
pub const DIVERGENCE_ERROR: f64 = std::f64::consts::PI;

/// Why the loop was judged to have lost the arm.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum DivergenceCause {
    /// The plant's q or q̇ is no longer finite.
    NonFiniteState,
    /// A tracking error exceeds [`DIVERGENCE_ERROR`].
    ErrorBeyondLimit {
        /// The joint (1-based).
        joint: usize,
        /// Its error e = q_d − q (rad).
        error: f64,
    },
    /// The controller's output is no longer finite.
    NonFiniteControl,
}

impl std::fmt::Display for DivergenceCause {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            DivergenceCause::NonFiniteState => write!(f, "the arm's state is no longer finite"),
            DivergenceCause::ErrorBeyondLimit { joint, error } => write!(
                f,
                "joint {joint}'s tracking error {error:.3} rad exceeds {DIVERGENCE_ERROR:.3} rad"
            ),
            DivergenceCause::NonFiniteControl => {
                write!(f, "the controller's output is no longer finite")
            }
        }
    }
}

/// How a run fed to a [`SampleSink`] ended.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RunEnd {
    /// Samples given to the sink.
    pub samples: usize,
    /// The time at which the run was stopped because the loop had lost the
    /// arm, if it was (as [`RunRecord::diverged_at`]).
    pub diverged_at: Option<f64>,
    /// Why it was stopped then.
    pub cause: Option<DivergenceCause>,
    /// What the plant's integration had to approximate.
    pub plant: crate::sim::PlantEvents,
}

impl RunEnd {
    /// A run that ran all its `samples`.
    pub fn completed(samples: usize) -> Self {
        RunEnd {
            samples,
            diverged_at: None,
            cause: None,
            plant: Default::default(),
        }
    }

    /// How the run of `record` ended (its samples and its divergence; a
    /// record keeps no plant events).
    pub fn of_record(record: &RunRecord) -> Self {
        RunEnd {
            samples: record.samples.len(),
            diverged_at: record.diverged_at,
            cause: record.divergence,
            plant: Default::default(),
        }
    }
}

/// A whole run, one [`SampleRecord`] per control sample.
#[derive(Clone, Debug, PartialEq)]
pub struct RunRecord {
    /// Sample period (s).
    pub h: f64,
    /// The hard bounds of the controller (for [`Summary::constraint_violation_max`]).
    pub bounds: RecordBounds,
    /// u(−1), the input before the first sample (for Δu at k = 0).
    pub u_initial: JointVector,
    /// The samples, k = 0, 1, ….
    pub samples: Vec<SampleRecord>,
    /// The time at which the run was stopped because the loop had lost the
    /// arm (non-finite state or a huge error), if it was.
    pub diverged_at: Option<f64>,
    /// Why, if it was.
    pub divergence: Option<DivergenceCause>,
}

/// Wall-time statistics (µs).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct TimeStats {
    /// Median.
    pub median: f64,
    /// 99th percentile (nearest rank).
    pub p99: f64,
    /// Largest.
    pub max: f64,
}

impl TimeStats {
    /// The statistics of `values` (all 0 when empty).
    pub fn of(values: &[f64]) -> Self {
        if values.is_empty() {
            return TimeStats::default();
        }
        let mut v = values.to_vec();
        v.sort_by(f64::total_cmp);
        let n = v.len();
        let median = if n % 2 == 1 {
            v[n / 2]
        } else {
            0.5 * (v[n / 2 - 1] + v[n / 2])
        };
        // Nearest rank: the smallest value with at least 99 % of the values
        // at or below it.
        let rank = ((0.99 * n as f64).ceil() as usize).clamp(1, n);
        TimeStats {
            median,
            p99: v[rank - 1],
            max: v[n - 1],
        }
    }
}

/// The largest violation of each hard constraint group over a run (0 when
/// none): u against [u_min, u_max], Δu against du_max, and e against
/// [z_min, z_max] when the output constraints are hard.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct ViolationMax {
    /// Input bounds (rad/s²).
    pub u: f64,
    /// Input-rate bounds [rad/s² per sample].
    pub du: f64,
    /// Output bounds (rad) (0 unless hard).
    pub z: f64,
}

/// The metrics of a run (what `summary.json` holds besides the configuration).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Summary {
    /// RMS of e per joint over the samples (rad).
    pub rms_error: JointVector,
    /// max |e| per joint (rad).
    pub max_abs_error: JointVector,
    /// Integral of |e| per joint, Σ|e_k| h (rad·s).
    pub iae: JointVector,
    /// max |u| per joint (rad/s²).
    pub max_abs_u: JointVector,
    /// max |τ| per joint (N·m).
    pub max_abs_tau: JointVector,
    /// Largest hard-constraint violation per group (the raw excess, however
    /// small).
    pub constraint_violation_max: ViolationMax,
    /// Samples on which some judged bound is exceeded by more than
    /// [`VIOLATION_TOLERANCE`] of its scale: the run's verdict (0: the run
    /// met its limits).
    pub constraint_violation_samples: usize,
    /// The limits the run was judged by.
    pub judged_limits: JudgedLimits,
    /// QP solve times (µs) (all 0 without a QP).
    pub qp_time_us: TimeStats,
    /// Samples whose controller step took longer than h.
    pub deadline_misses: usize,
    /// Samples whose QP did not end optimal: the samples on which the
    /// controller's fallback move ran instead of the QP's
    /// ([`crate::control::mpc::FallbackPolicy`]).
    pub non_optimal_steps: usize,
    /// Stick-slip plant sub-steps that met more velocity reversals than
    /// the plant locates and finished with the friction modes frozen
    /// ([`crate::sim::PlantEvents`]; 0 for the other laws).
    pub stick_slip_fallbacks: u64,
    /// LuGre plant sub-steps whose stability split was capped (0 for the
    /// other laws).
    pub lugre_split_capped: u64,
}

impl Summary {
    /// The same metrics with the plant's integration counts of a run.
    pub fn with_plant_events(mut self, events: crate::sim::PlantEvents) -> Self {
        self.stick_slip_fallbacks = events.stick_slip_fallbacks;
        self.lugre_split_capped = events.lugre_split_capped;
        self
    }

    /// The per-joint metrics with their column-name stems, in the order of
    /// the per-joint columns of `results.csv` and `scenarios.csv`
    /// (`rms_error1..n`, `max_abs_error1..n`, …).
    pub fn per_joint(&self) -> [(&'static str, &[f64]); 5] {
        [
            ("rms_error", &self.rms_error),
            ("max_abs_error", &self.max_abs_error),
            ("iae", &self.iae),
            ("max_abs_u", &self.max_abs_u),
            ("max_abs_tau", &self.max_abs_tau),
        ]
    }
}

/// Where the engine puts each sample of a run as it is made
/// ([`crate::sim::closed_loop::run_loop`]): a [`RunRecord`]
/// keeps them all in memory, a [`SummaryAccumulator`] only the metrics,
/// [`DecimatedRecord`] a bounded copy for figures, and `simulate` streams
/// them to `trajectory.csv` ([`crate::io::run_files::TrajectoryCsv`]).
pub trait SampleSink {
    /// Takes sample k (called for k = 0, 1, … in order). An error ends the
    /// run.
    fn push(&mut self, sample: &SampleRecord) -> std::io::Result<()>;
}

impl SampleSink for RunRecord {
    fn push(&mut self, sample: &SampleRecord) -> std::io::Result<()> {
        self.samples.push(*sample);
        Ok(())
    }
}

/// QP solve times kept exactly while there are at most this many; beyond,
/// they go into [`QpTimes`]' histogram (8 MB of exact times).
pub const EXACT_QP_TIMES: usize = 1 << 20;

/// Bins per factor of ten of the QP-time histogram: bin edges 10^(i/1000)
/// µs apart, so a percentile read from the histogram is within 0.12 % of
/// the exact one.
const HIST_BINS_PER_DECADE: f64 = 1000.0;
/// The histogram covers 10⁻³ µs to 10⁹ µs (values outside fall in its end
/// bins); 12 000 bins, 96 kB.
const HIST_LOG_MIN: f64 = -3.0;
const HIST_DECADES: f64 = 12.0;

/// The QP solve times of a run, for [`TimeStats`] in bounded memory: the
/// exact values up to [`EXACT_QP_TIMES`] of them (then the statistics are
/// exactly [`TimeStats::of`]); past that, a log-spaced histogram (the
/// median and p99 are then the geometric centre of the bin holding the
/// nearest-rank value, within 0.12 % of the exact value; the max stays
/// exact). These are wall-clock times, which differ between runs anyway.
#[derive(Clone, Debug)]
pub struct QpTimes {
    exact: Vec<f64>,
    exact_limit: usize,
    histogram: Vec<u64>,
    count: usize,
    max: f64,
}

impl Default for QpTimes {
    fn default() -> Self {
        QpTimes::with_exact_limit(EXACT_QP_TIMES)
    }
}

impl QpTimes {
    /// Times kept exactly up to `limit` of them, then binned (the default
    /// is [`EXACT_QP_TIMES`]; `run-hw`, which keeps several such series,
    /// bins sooner so that its memory stays small).
    pub fn with_exact_limit(limit: usize) -> Self {
        QpTimes {
            exact: Vec::new(),
            exact_limit: limit,
            histogram: Vec::new(),
            count: 0,
            max: 0.0,
        }
    }

    fn bin(v: f64) -> usize {
        let n = (HIST_BINS_PER_DECADE * HIST_DECADES) as usize;
        let x = (v.max(f64::MIN_POSITIVE).log10() - HIST_LOG_MIN) * HIST_BINS_PER_DECADE;
        // NaN and values below the range go to bin 0.
        if x >= 0.0 {
            (x as usize).min(n - 1)
        } else {
            0
        }
    }

    fn centre(bin: usize) -> f64 {
        10f64.powf(HIST_LOG_MIN + (bin as f64 + 0.5) / HIST_BINS_PER_DECADE)
    }

    /// Adds one time (µs).
    pub fn push(&mut self, v: f64) {
        self.count += 1;
        self.max = if self.count == 1 { v } else { self.max.max(v) };
        if self.histogram.is_empty() {
            if self.exact.len() < self.exact_limit {
                self.exact.push(v);
                return;
            }
            self.histogram = vec![0; (HIST_BINS_PER_DECADE * HIST_DECADES) as usize];
            for x in std::mem::take(&mut self.exact) {
                self.histogram[Self::bin(x)] += 1;
            }
        }
        self.histogram[Self::bin(v)] += 1;
    }

    /// Whether the times went into the histogram (more than the exact
    /// limit, [`EXACT_QP_TIMES`] by default).
    pub fn is_binned(&self) -> bool {
        !self.histogram.is_empty()
    }

    /// Median, p99 (nearest rank) and max, as [`TimeStats::of`].
    pub fn stats(&self) -> TimeStats {
        if !self.is_binned() {
            return TimeStats::of(&self.exact);
        }
        let n = self.count;
        // The value of 1-based rank r, read from the histogram.
        let at_rank = |r: usize| -> f64 {
            let mut seen = 0u64;
            for (i, &c) in self.histogram.iter().enumerate() {
                seen += c;
                if seen >= r as u64 {
                    return Self::centre(i);
                }
            }
            self.max
        };
        let median = if n % 2 == 1 {
            at_rank(n / 2 + 1)
        } else {
            0.5 * (at_rank(n / 2) + at_rank(n / 2 + 1))
        };
        let rank = ((0.99 * n as f64).ceil() as usize).clamp(1, n);
        TimeStats {
            median: median.min(self.max),
            p99: at_rank(rank).min(self.max),
            max: self.max,
        }
    }
}

/// The metrics of a run computed sample by sample, in bounded memory:
/// [`summarise`] is this over a [`RunRecord`]'s samples, so a streamed run
/// and a recorded one give the same [`Summary`] bit for bit (the QP times'
/// median and p99 aside past [`EXACT_QP_TIMES`] samples, see [`QpTimes`]).
#[derive(Clone, Debug)]
pub struct SummaryAccumulator {
    h: f64,
    bounds: RecordBounds,
    u_prev: JointVector,
    n: usize,
    sum_sq: JointVector,
    s: Summary,
    viol: ViolationMax,
    qp_times: QpTimes,
    has_qp: bool,
    saturated: usize,
}

impl SummaryAccumulator {
    /// An empty accumulator for a run with period `h`, checked against
    /// `bounds`, whose input before the first sample was `u_initial`.
    pub fn new(h: f64, bounds: RecordBounds, u_initial: JointVector) -> Self {
        let z = JointVector::zeros(u_initial.len());
        SummaryAccumulator {
            h,
            bounds,
            u_prev: u_initial,
            n: 0,
            sum_sq: z,
            s: Summary {
                rms_error: z,
                max_abs_error: z,
                iae: z,
                max_abs_u: z,
                max_abs_tau: z,
                judged_limits: bounds.judged,
                ..Summary::default()
            },
            viol: ViolationMax::default(),
            qp_times: QpTimes::default(),
            has_qp: false,
            saturated: 0,
        }
    }

    /// Adds one sample.
    pub fn add(&mut self, r: &SampleRecord) {
        let b = &self.bounds;
        let s = &mut self.s;
        let viol = &mut self.viol;
        // An infinite bound gets an infinite tolerance: never exceeded.
        let tol = |bound: f64| VIOLATION_TOLERANCE * bound.abs().max(1.0);
        let mut violated = false;
        for j in 0..self.u_prev.len() {
            let du = (r.u[j] - self.u_prev[j]).abs();
            violated |= b.u_min[j] - r.u[j] > tol(b.u_min[j])
                || r.u[j] - b.u_max[j] > tol(b.u_max[j])
                || du - b.du_max[j] > tol(b.du_max[j])
                || b.z_min[j] - r.e[j] > tol(b.z_min[j])
                || r.e[j] - b.z_max[j] > tol(b.z_max[j]);
            let e = r.e[j];
            self.sum_sq[j] += e * e;
            s.max_abs_error[j] = s.max_abs_error[j].max(e.abs());
            s.iae[j] += e.abs() * self.h;
            s.max_abs_u[j] = s.max_abs_u[j].max(r.u[j].abs());
            s.max_abs_tau[j] = s.max_abs_tau[j].max(r.tau[j].abs());
            viol.u = viol.u.max(b.u_min[j] - r.u[j]).max(r.u[j] - b.u_max[j]);
            viol.du = viol.du.max((r.u[j] - self.u_prev[j]).abs() - b.du_max[j]);
            viol.z = viol.z.max(b.z_min[j] - e).max(e - b.z_max[j]);
        }
        s.constraint_violation_samples += usize::from(violated);
        self.u_prev = r.u;
        if let Some(status) = r.qp_status {
            self.has_qp = true;
            self.qp_times.push(r.qp_us);
            if status != QpStatus::Optimal {
                s.non_optimal_steps += 1;
            }
        }
        if r.step_us > self.h * 1e6 {
            s.deadline_misses += 1;
        }
        if r.saturated != 0 {
            self.saturated += 1;
        }
        self.n += 1;
    }

    /// Samples added so far.
    pub fn samples(&self) -> usize {
        self.n
    }

    /// Samples on which the saturation clipped a torque.
    pub fn saturated_samples(&self) -> usize {
        self.saturated
    }

    /// The metrics of the samples added so far (all 0 when none).
    pub fn summary(&self) -> Summary {
        if self.n == 0 {
            return self.s;
        }
        let mut s = self.s;
        for (rms, sq) in s.rms_error.iter_mut().zip(self.sum_sq.iter()) {
            *rms = (sq / self.n as f64).sqrt();
        }
        s.constraint_violation_max = self.viol;
        if self.has_qp {
            s.qp_time_us = self.qp_times.stats();
        }
        s
    }
}

impl SampleSink for SummaryAccumulator {
    fn push(&mut self, sample: &SampleRecord) -> std::io::Result<()> {
        self.add(sample);
        Ok(())
    }
}

/// A bounded, decimated copy of a run for its figures: every sample while
/// there are at most `capacity`; then every 2nd, 4th, … (the stride doubles
/// each time the copy fills), always with the run's last sample. A run of
/// at most `capacity` samples is copied whole, so its figures are those of
/// the full record.
#[derive(Clone, Debug)]
pub struct DecimatedRecord {
    record: RunRecord,
    capacity: usize,
    stride: usize,
    seen: usize,
    last: Option<SampleRecord>,
}

/// The samples [`DecimatedRecord`] keeps for `simulate`'s figures (17 MB);
/// a 12 s run at h = 1 ms is drawn from every sample.
pub const PLOT_SAMPLES: usize = 1 << 15;

impl DecimatedRecord {
    /// An empty copy of at most `capacity` (≥ 2) samples (plus the last)
    /// of a run with period `h` and `bounds`.
    pub fn new(h: f64, bounds: RecordBounds, capacity: usize) -> Self {
        let capacity = capacity.max(2);
        DecimatedRecord {
            record: RunRecord {
                h,
                bounds,
                u_initial: JointVector::zeros(bounds.joints()),
                samples: Vec::with_capacity(capacity + 1),
                diverged_at: None,
                divergence: None,
            },
            capacity,
            stride: 1,
            seen: 0,
            last: None,
        }
    }

    /// Adds one sample.
    pub fn add(&mut self, sample: &SampleRecord) {
        if self.seen % self.stride == 0 {
            if self.record.samples.len() == self.capacity {
                // Keep the samples at multiples of the doubled stride.
                let mut i = 0;
                self.record.samples.retain(|_| {
                    i += 1;
                    (i - 1) % 2 == 0
                });
                self.stride *= 2;
            }
            if self.seen % self.stride == 0 {
                self.record.samples.push(*sample);
            }
        }
        self.seen += 1;
        self.last = Some(*sample);
    }

    /// The kept samples as a record (the last sample appended when it was
    /// decimated away), with how the run ended.
    pub fn finish(mut self, end: &RunEnd) -> RunRecord {
        if let Some(last) = self.last {
            if (self.seen - 1) % self.stride != 0 {
                self.record.samples.push(last);
            }
        }
        self.record.diverged_at = end.diverged_at;
        self.record.divergence = end.cause;
        self.record
    }
}

impl SampleSink for DecimatedRecord {
    fn push(&mut self, sample: &SampleRecord) -> std::io::Result<()> {
        self.add(sample);
        Ok(())
    }
}

/// The metrics of a run.
pub fn summarise(record: &RunRecord) -> Summary {
    let mut acc = SummaryAccumulator::new(record.h, record.bounds, record.u_initial);
    for r in &record.samples {
        acc.add(r);
    }
    acc.summary()
}
