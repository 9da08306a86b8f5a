//! The per-sample record of a closed-loop run and the metrics computed from it.
//!
//! Everything in a [`RunRecord`] except the wall-clock times (`qp_us`,
//! `step_us`) is a deterministic function of the effective configuration and
//! the reference; [`summarise`] derives [`Summary`] from the record alone, so
//! `simulate`, `tune` and `run-hw` report the same metrics the same way.

use serde::Serialize;

use crate::qp::QpStatus;

/// One control sample.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SampleRecord {
    /// Sample time t = k h (s).
    pub t: f64,
    /// The filtered reference q_d(t) (rad).
    pub q_ref: [f64; 6],
    /// The plant's true joint angles at t (rad) (not the noisy measurement).
    pub q: [f64; 6],
    /// The tracking error e = q_ref − q (rad).
    pub e: [f64; 6],
    /// The outer loop's output u (rad/s²).
    pub u: [f64; 6],
    /// The torque applied to the plant over [t, t + h) (N·m), after
    /// saturation when it is enabled.
    pub tau: [f64; 6],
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
    pub saturated: u8,
    /// Active torque-limit rows of the MPC's QP (`[torque]`): > 0 when the
    /// torque limit, not a bound on u, binds.
    pub torque_active: u32,
}

/// The hard bounds a run's record is checked against (per joint; ±inf when
/// absent).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct RecordBounds {
    /// Lower bound on u.
    pub u_min: [f64; 6],
    /// Upper bound on u.
    pub u_max: [f64; 6],
    /// Bound on |Δu|.
    pub du_max: [f64; 6],
    /// Lower bound on e, if the output constraints are hard.
    pub z_min: [f64; 6],
    /// Upper bound on e, if the output constraints are hard.
    pub z_max: [f64; 6],
}

impl RecordBounds {
    /// No bounds at all.
    pub fn none() -> Self {
        RecordBounds {
            u_min: [f64::NEG_INFINITY; 6],
            u_max: [f64::INFINITY; 6],
            du_max: [f64::INFINITY; 6],
            z_min: [f64::NEG_INFINITY; 6],
            z_max: [f64::INFINITY; 6],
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
    pub u_initial: [f64; 6],
    /// The samples, k = 0, 1, ….
    pub samples: Vec<SampleRecord>,
    /// The time at which the run was stopped because the loop had lost the
    /// arm (non-finite state or a huge error), if it was.
    pub diverged_at: Option<f64>,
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
    pub rms_error: [f64; 6],
    /// max |e| per joint (rad).
    pub max_abs_error: [f64; 6],
    /// Integral of |e| per joint, Σ|e_k| h (rad·s).
    pub iae: [f64; 6],
    /// max |u| per joint (rad/s²).
    pub max_abs_u: [f64; 6],
    /// max |τ| per joint (N·m).
    pub max_abs_tau: [f64; 6],
    /// Largest hard-constraint violation per group.
    pub constraint_violation_max: ViolationMax,
    /// QP solve times (µs) (all 0 without a QP).
    pub qp_time_us: TimeStats,
    /// Samples whose controller step took longer than h.
    pub deadline_misses: usize,
    /// Samples whose QP did not end optimal.
    pub non_optimal_steps: usize,
}

impl Summary {
    /// The per-joint metrics with their column-name stems, in the order of
    /// the per-joint columns of `results.csv` and `scenarios.csv`
    /// (`rms_error1..6`, `max_abs_error1..6`, …).
    pub fn per_joint(&self) -> [(&'static str, &[f64; 6]); 5] {
        [
            ("rms_error", &self.rms_error),
            ("max_abs_error", &self.max_abs_error),
            ("iae", &self.iae),
            ("max_abs_u", &self.max_abs_u),
            ("max_abs_tau", &self.max_abs_tau),
        ]
    }
}

/// The metrics of a run.
pub fn summarise(record: &RunRecord) -> Summary {
    let mut s = Summary::default();
    let n = record.samples.len();
    if n == 0 {
        return s;
    }
    let b = &record.bounds;
    let mut sum_sq = [0.0f64; 6];
    let mut u_prev = record.u_initial;
    let mut viol = ViolationMax::default();
    let mut qp_times = Vec::with_capacity(n);
    let mut has_qp = false;
    for r in &record.samples {
        for j in 0..6 {
            let e = r.e[j];
            sum_sq[j] += e * e;
            s.max_abs_error[j] = s.max_abs_error[j].max(e.abs());
            s.iae[j] += e.abs() * record.h;
            s.max_abs_u[j] = s.max_abs_u[j].max(r.u[j].abs());
            s.max_abs_tau[j] = s.max_abs_tau[j].max(r.tau[j].abs());
            viol.u = viol.u.max(b.u_min[j] - r.u[j]).max(r.u[j] - b.u_max[j]);
            viol.du = viol.du.max((r.u[j] - u_prev[j]).abs() - b.du_max[j]);
            viol.z = viol.z.max(b.z_min[j] - e).max(e - b.z_max[j]);
        }
        u_prev = r.u;
        if let Some(status) = r.qp_status {
            has_qp = true;
            qp_times.push(r.qp_us);
            if status != QpStatus::Optimal {
                s.non_optimal_steps += 1;
            }
        }
        if r.step_us > record.h * 1e6 {
            s.deadline_misses += 1;
        }
    }
    for (rms, sq) in s.rms_error.iter_mut().zip(&sum_sq) {
        *rms = (sq / n as f64).sqrt();
    }
    s.constraint_violation_max = viol;
    if has_qp {
        s.qp_time_us = TimeStats::of(&qp_times);
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(errors: &[f64], us: &[f64]) -> RunRecord {
        RunRecord {
            h: 0.01,
            bounds: RecordBounds {
                u_min: [-1.0; 6],
                u_max: [1.0; 6],
                du_max: [0.5; 6],
                z_min: [f64::NEG_INFINITY; 6],
                z_max: [f64::INFINITY; 6],
            },
            u_initial: [0.0; 6],
            diverged_at: None,
            samples: errors
                .iter()
                .zip(us)
                .enumerate()
                .map(|(k, (&e, &u))| SampleRecord {
                    t: k as f64 * 0.01,
                    e: [e; 6],
                    u: [u; 6],
                    tau: [-2.0 * u; 6],
                    qp_status: Some(if k == 1 {
                        QpStatus::IterationLimit
                    } else {
                        QpStatus::Optimal
                    }),
                    qp_us: k as f64,
                    step_us: if k == 2 { 20_000.0 } else { 10.0 },
                    ..Default::default()
                })
                .collect(),
        }
    }

    #[test]
    fn metrics_match_hand_computed_values() {
        let r = record(&[0.3, -0.4, 0.0, 0.0], &[0.2, 0.9, 1.25, 0.0]);
        let s = summarise(&r);
        // RMS = sqrt((0.09 + 0.16) / 4) = 0.25.
        assert!((s.rms_error[0] - 0.25).abs() < 1e-15);
        assert_eq!(s.max_abs_error[3], 0.4);
        assert!((s.iae[5] - 0.7 * 0.01).abs() < 1e-15);
        assert_eq!(s.max_abs_u[0], 1.25);
        assert_eq!(s.max_abs_tau[0], 2.5);
        // u = 1.25 exceeds 1 by 0.25; Δu: 0.7 − 0.5 = 0.2 and |0 − 1.25| − 0.5 = 0.75.
        assert!((s.constraint_violation_max.u - 0.25).abs() < 1e-15);
        assert!((s.constraint_violation_max.du - 0.75).abs() < 1e-15);
        assert_eq!(s.constraint_violation_max.z, 0.0);
        assert_eq!(s.non_optimal_steps, 1);
        assert_eq!(s.deadline_misses, 1);
        assert_eq!(s.qp_time_us.max, 3.0);
        assert_eq!(s.qp_time_us.median, 1.5);
    }

    #[test]
    fn no_violation_is_exactly_zero() {
        let r = record(&[0.0, 0.0], &[0.1, 0.2]);
        let s = summarise(&r);
        assert_eq!(s.constraint_violation_max, ViolationMax::default());
    }

    #[test]
    fn percentiles_use_nearest_rank() {
        let v: Vec<f64> = (1..=200).map(f64::from).collect();
        let t = TimeStats::of(&v);
        assert_eq!(t.median, 100.5);
        assert_eq!(t.p99, 198.0);
        assert_eq!(t.max, 200.0);
        assert_eq!(TimeStats::of(&[]), TimeStats::default());
    }
}
